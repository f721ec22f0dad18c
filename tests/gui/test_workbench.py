"""The real GUI: the workbench loads from the repository, its toolbar and commands work, and a
Part cylinder can be shown and saved as a screenshot for a person to look at.

Screenshots go to ``$PCS_SCREENSHOT_DIR`` (default ``<repo>/out/gui``).
"""

import os
import unittest

import FreeCAD
import FreeCADGui
from gui_testing import process_events, screenshot_dir
from pcs_testing import DocumentTestCase, repo_root
from PySide import QtGui

WORKBENCH = "PcsWorkbench"


def non_white_fraction(image, step=4):
    """Fraction of sampled pixels of a QImage that are not (nearly) white."""
    total = coloured = 0
    for y in range(0, image.height(), step):
        for x in range(0, image.width(), step):
            colour = image.pixelColor(x, y)
            total += 1
            if min(colour.red(), colour.green(), colour.blue()) < 235:
                coloured += 1
    return coloured / max(total, 1)


class TestWorkbench(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        FreeCADGui.activateWorkbench(WORKBENCH)
        process_events()
        from freecad_pcs.gui import commands

        cls.commands = commands

    def test_registered_from_repo(self):
        self.assertIn(WORKBENCH, FreeCADGui.listWorkbenches())
        workbench = FreeCADGui.getWorkbench(WORKBENCH)
        self.assertEqual(workbench.MenuText, "PCS Reverse")
        self.assertTrue(os.path.isfile(workbench.Icon), workbench.Icon)
        self.assertEqual(os.environ.get("PCS_INIT_RAN"), "1")  # Init.py of the repo ran

    def test_active(self):
        self.assertEqual(FreeCADGui.activeWorkbench().name(), WORKBENCH)

    def test_commands_registered(self):
        self.assertIn("PCS_About", self.commands.COMMANDS)
        registered = FreeCADGui.listCommands()
        for name in self.commands.COMMANDS:
            with self.subTest(command=name):
                self.assertIn(name, registered)

    def test_toolbar_and_menu(self):
        workbench = FreeCADGui.getWorkbench(WORKBENCH)
        self.assertIn("PCS", workbench.listToolbars())
        self.assertIn("PCS", workbench.listMenus())
        self.assertEqual(workbench.getToolbarItems()["PCS"], self.commands.COMMANDS)
        toolbar = FreeCADGui.getMainWindow().findChild(QtGui.QToolBar, "PCS")
        self.assertIsNotNone(toolbar)
        self.assertTrue(toolbar.isVisible())
        actions = [a for a in toolbar.actions() if not a.isSeparator()]
        self.assertEqual(len(actions), len(self.commands.COMMANDS))
        for action in actions:
            with self.subTest(action=action.text()):
                self.assertFalse(action.icon().isNull())
        # the workflow commands are inactive without a mesh or analysis; PCS_About always works
        about = [a for a in actions if a.text() == "About PCS Reverse"]
        self.assertEqual(len(about), 1)
        self.assertTrue(about[0].isEnabled())

    def test_icons_load(self):
        folder = os.path.join(repo_root(), "resources", "icons")
        names = sorted(n for n in os.listdir(folder) if n.endswith(".svg"))
        self.assertIn("PCS_Workbench.svg", names)
        for name in names:
            with self.subTest(icon=name):
                image = QtGui.QImage(os.path.join(folder, name))
                self.assertFalse(image.isNull())
                self.assertGreater(non_white_fraction(image.scaled(64, 64), step=2), 0.1)

    def test_about_reports_version(self):
        import freecad_pcs

        FreeCADGui.runCommand("PCS_About")
        process_events()
        expected = f"freecad-pcs {freecad_pcs.__version__}"
        texts = [w.toPlainText() for w in FreeCADGui.getMainWindow().findChildren(QtGui.QTextEdit)]
        self.assertTrue(any(expected in text for text in texts), "PCS_About wrote nothing")

    def test_main_window_screenshot(self):
        path = os.path.join(screenshot_dir(), "main_window.png")
        self.assertTrue(FreeCADGui.getMainWindow().grab().save(path))
        self.assertGreater(os.path.getsize(path), 1000)


class TestCylinderView(DocumentTestCase):
    def test_cylinder_screenshot(self):
        cylinder = self.doc.addObject("Part::Cylinder", "Cylinder")
        cylinder.Radius, cylinder.Height = 10.0, 30.0
        self.doc.recompute()
        self.assertTrue(cylinder.Shape.isValid())
        process_events()
        view = FreeCADGui.getDocument(self.doc.Name).ActiveView
        view.viewIsometric()
        view.fitAll()
        process_events()
        path = os.path.join(screenshot_dir(), "cylinder.png")
        if os.path.exists(path):
            os.remove(path)
        view.saveImage(path, 800, 600, "White")
        self.assertTrue(os.path.isfile(path), path)
        image = QtGui.QImage(path)
        self.assertEqual((image.width(), image.height()), (800, 600))
        # The cylinder fills a good part of the fitted view, and the centre is not background.
        self.assertGreater(non_white_fraction(image), 0.05)
        centre = image.pixelColor(400, 300)
        self.assertLess(min(centre.red(), centre.green(), centre.blue()), 235)
        FreeCAD.Console.PrintMessage(f"screenshot: {path}\n")
