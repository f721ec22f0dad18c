"""Inside freecadcmd: the package, its engine and its dependencies load; Part works.

These guard the set-up every other FreeCAD test relies on: ``-M <repo>`` ran ``Init.py``, the
virtual environment's trimesh is reachable from FreeCAD's system Python, every engine module
imports, and a Part solid can be built and checked.
"""

import ast
import importlib
import os
import pkgutil
import sys
import tempfile
import unittest

import FreeCAD
from pcs_testing import DocumentTestCase, repo_root

import freecad_pcs
from freecad_pcs.cad import env


class TestPackage(unittest.TestCase):
    def test_package_imported_from_repo(self):
        package_dir = os.path.dirname(os.path.abspath(freecad_pcs.__file__))
        self.assertEqual(
            os.path.realpath(package_dir),
            os.path.realpath(os.path.join(repo_root(), "freecad_pcs")),
        )

    def test_init_py_ran(self):
        # Init.py imports freecad_pcs.cad.env before any script runs; "0" means FreeCAD did not
        # load the repository as a module folder (-M given before the script, or not at all).
        self.assertEqual(os.environ.get("PCS_INIT_RAN"), "1")

    def test_no_gui_in_freecadcmd(self):
        self.assertFalse(FreeCAD.GuiUp)

    def test_version_matches_package_xml(self):
        meta = FreeCAD.Metadata(os.path.join(repo_root(), "package.xml"))
        self.assertEqual(meta.Name, "freecad-pcs")
        self.assertEqual(meta.Version, freecad_pcs.__version__)
        workbenches = meta.Content.get("workbench", [])
        self.assertEqual([w.Classname for w in workbenches], ["PcsWorkbench"])
        icon = os.path.join(repo_root(), workbenches[0].Subdirectory, workbenches[0].Icon)
        self.assertTrue(os.path.isfile(icon), icon)


class TestEngineImports(unittest.TestCase):
    def test_dependencies_importable(self):
        self.assertEqual(env.ensure_engine_path(), [])
        for name in env.ENGINE_MODULES:
            with self.subTest(module=name):
                module = importlib.import_module(name)
                self.assertTrue(getattr(module, "__version__", ""), name)

    def test_engine_modules_import(self):
        from freecad_pcs import engine

        names = [info.name for info in pkgutil.iter_modules(engine.__path__)]
        self.assertIn("types", names)
        for name in names:
            with self.subTest(module=name):
                importlib.import_module(f"freecad_pcs.engine.{name}")

    def test_cad_modules_import(self):
        from freecad_pcs import cad

        for info in pkgutil.iter_modules(cad.__path__):
            with self.subTest(module=info.name):
                importlib.import_module(f"freecad_pcs.cad.{info.name}")
        self.assertNotIn("FreeCADGui", sys.modules)


def _imported_roots(path):
    with open(path, encoding="utf-8") as handle:
        tree = ast.parse(handle.read(), path)
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


#: DESIGN.md: the engine never imports FreeCAD; cad never imports FreeCADGui or Qt.
QT_MODULES = {"PySide", "PySide2", "PySide6", "shiboken2", "shiboken6"}
FORBIDDEN_IMPORTS = {
    "engine": {"FreeCAD", "FreeCADGui", "Part", "Sketcher", "Mesh", "freecad"} | QT_MODULES,
    "cad": {"FreeCADGui"} | QT_MODULES,
}


class TestLayering(unittest.TestCase):
    def test_layers(self):
        package_dir = os.path.dirname(os.path.abspath(freecad_pcs.__file__))
        for layer, forbidden in FORBIDDEN_IMPORTS.items():
            for folder, _, files in os.walk(os.path.join(package_dir, layer)):
                for name in sorted(f for f in files if f.endswith(".py")):
                    path = os.path.join(folder, name)
                    with self.subTest(file=os.path.relpath(path, package_dir)):
                        self.assertEqual(_imported_roots(path) & forbidden, set())


class TestEnv(unittest.TestCase):
    def test_find_freecadcmd(self):
        path = env.find_freecadcmd()
        self.assertIsNotNone(path)
        self.assertTrue(os.access(path, os.X_OK), path)

    def test_ensure_engine_path_appends_venv(self):
        # A fake repository whose .venv holds a module nothing else provides.
        version = f"python{sys.version_info.major}.{sys.version_info.minor}"
        saved_modules, saved_path = env.ENGINE_MODULES, list(sys.path)
        with tempfile.TemporaryDirectory() as root:
            site = os.path.join(root, ".venv", "lib", version, "site-packages")
            os.makedirs(os.path.join(site, "pcs_fake_engine_dep"))
            open(os.path.join(site, "pcs_fake_engine_dep", "__init__.py"), "w").close()
            try:
                env.ENGINE_MODULES = ("pcs_fake_engine_dep",)
                self.assertEqual(env.missing_engine_modules(), ["pcs_fake_engine_dep"])
                self.assertEqual(env.ensure_engine_path(root=root), [])
                self.assertIn(site, sys.path)
                self.assertEqual(sys.path[-1], site)  # appended: system packages stay first
            finally:
                env.ENGINE_MODULES = saved_modules
                sys.path[:] = saved_path


class TestPart(DocumentTestCase):
    def test_box_is_valid(self):
        box = self.doc.addObject("Part::Box", "Box")
        box.Length, box.Width, box.Height = 10.0, 20.0, 30.0
        self.doc.recompute()
        self.assertTrue(box.isValid())
        self.assertTrue(box.Shape.isValid())
        self.assertEqual(len(box.Shape.Solids), 1)
        self.assertAlmostEqual(box.Shape.Volume, 6000.0, places=6)

    def test_document_is_fresh(self):
        self.assertEqual(self.doc.Objects, [])
        self.assertEqual(FreeCAD.ActiveDocument.Name, self.doc.Name)
