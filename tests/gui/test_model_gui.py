"""The composed model in the real GUI, on the 'tee' sample: the Build features panel (the
composed model as a PartDesign Body by default, Part features, one feature per set; features
left out; Cancel), the Gain column of Choose sets, and Deviation's agreement figures with the
unexplained facets as a red mesh that PCS Analyze takes as its region of interest.

Screenshots (``$PCS_SCREENSHOT_DIR``, default ``<repo>/out/gui``): ``panel_build.png`` (the
panel), ``build_body.png`` (the Body with the model tree), ``agreement.png`` (the deviation
colours with the unexplained facets in red, the boss left out), ``tree_body.png``.
"""

import json
import re

import FreeCADGui
from gui_testing import GuiDocumentTestCase, process_events
from test_commands import (ReportWatch, add_sample_mesh, analysis_with_sets, click_task_button,
                           colour_stats, is_active, object_names, save_tree, save_view,
                           save_widget)

from freecad_pcs.cad import make, model, objects

WORKBENCH = "PcsWorkbench"


def setUpModule():
    FreeCADGui.activateWorkbench(WORKBENCH)
    process_events()


class ModelTestCase(GuiDocumentTestCase):
    def setUp(self):
        super().setUp()
        self.mesh_obj = add_sample_mesh(self.doc)
        self.analysis, self.sets = analysis_with_sets(self.doc, self.mesh_obj)
        self.doc.clearUndos()
        self.features = model.model_features(self.analysis)
        self.assertGreaterEqual(len(self.features), 2, "the tee's model: base and boss")

    def open_panel(self):
        from freecad_pcs.gui.task_build import open_build

        panel = open_build(self.analysis)
        self.assertIsNotNone(panel)
        process_events()
        return panel

    def bodies(self):
        return [o for o in self.doc.Objects if o.TypeId == "PartDesign::Body"]


class TestBuildPanel(ModelTestCase):
    def test_default_builds_a_body_with_pads(self):
        from freecad_pcs.gui.task_build import COL_FEATURE, COL_GAIN, COL_ROLE, COLUMNS

        before = object_names(self.doc)
        self.assertTrue(is_active("PCS_BuildFeatures"))
        panel = self.open_panel()
        self.assertEqual(panel.mode(), "body")
        self.assertEqual(panel.combo.count(), 3)
        self.assertEqual(panel.table.columnCount(), len(COLUMNS))
        self.assertEqual(panel.table.rowCount(), len(self.features))
        for row, ft in enumerate(self.features):
            self.assertEqual(panel.table.item(row, COL_FEATURE).text(), ft["name"])
            self.assertEqual(panel.table.item(row, COL_ROLE).text(), ft["role"])
            self.assertAlmostEqual(float(panel.table.item(row, COL_GAIN).text()), ft["gain"],
                                   places=3)
        self.assertEqual(panel.excluded(), [])
        self.assertEqual(object_names(self.doc), before)  # nothing happens before OK
        save_widget(panel.form, "panel_build.png")
        watch = ReportWatch()
        click_task_button("Ok")
        self.assertFalse(FreeCADGui.Control.activeDialog())
        bodies = self.bodies()
        self.assertEqual(len(bodies), 1, watch.lines())
        body = bodies[0]
        pads = [o for o in body.Group if o.TypeId == "PartDesign::Pad"]
        self.assertGreaterEqual(len(pads), 1)
        self.assertEqual(len(pads) + len([o for o in body.Group if o.TypeId in (
            "PartDesign::Pocket", "PartDesign::Revolution", "PartDesign::Groove")]),
            len(self.features))
        self.assertEqual({p.Label for p in pads} <= {f["name"] for f in self.features}, True)
        self.assertTrue(body.Shape.isValid())
        self.assertEqual(len(body.Shape.Solids), 1)
        volume = abs(self.mesh_obj.Mesh.Volume)
        self.assertAlmostEqual(body.Shape.Volume / volume, 1.0, delta=0.05)
        self.assertTrue(body.Visibility)
        self.assertFalse(self.mesh_obj.Visibility)
        self.assertFalse(any(o.Visibility for o in self.sets))
        self.assertEqual(self.doc.UndoCount, 1)
        self.assertEqual(self.doc.UndoNames[0], "PCS Build features")
        lines = [line for line in watch.lines() if "PCS Build features" in line]
        self.assertEqual(len(lines), 1, watch.lines())
        self.assertIn("PartDesign Body", lines[0])
        self.assertTrue(is_active("PCS_Deviation"))
        path = save_view(self.doc, "build_body.png")
        self.assertGreater(colour_stats(path)[0], 0.05)
        save_tree("tree_body.png")
        self.doc.undo()
        process_events()
        self.assertEqual(object_names(self.doc), before)
        self.assertTrue(self.mesh_obj.Visibility)

    def test_leaving_a_feature_out_builds_one_fewer(self):
        panel = self.open_panel()
        left = self.features[-1]
        panel.set_included(left["id"], False)
        self.assertEqual(panel.excluded(), [left["id"]])
        self.assertIn(f"{len(self.features) - 1} of {len(self.features)}", panel.info.text())
        click_task_button("Ok")
        self.assertIsNotNone(panel.result)
        built = [e for e in panel.result["features"] if e["ok"]]
        self.assertEqual(len(built), len(self.features) - 1)
        self.assertNotIn(left["name"], {e["name"] for e in built})
        body = self.bodies()[0]
        features = [o for o in body.Group if o.TypeId.startswith("PartDesign::")
                    and o.TypeId != "PartDesign::Body" and "Sketch" not in o.TypeId]
        self.assertEqual(len(features), len(self.features) - 1)

    def test_cancel_leaves_the_document_unchanged(self):
        before = object_names(self.doc)
        visible = {o.Name: o.Visibility for o in self.doc.Objects}
        panel = self.open_panel()
        panel.set_mode("part")
        panel.set_included(self.features[0]["id"], False)
        click_task_button("Cancel")
        self.assertFalse(FreeCADGui.Control.activeDialog())
        self.assertIsNone(panel.result)
        self.assertEqual(object_names(self.doc), before)
        self.assertEqual({o.Name: o.Visibility for o in self.doc.Objects}, visible)
        self.assertEqual(self.doc.UndoCount, 0)

    def test_part_features_and_one_per_set(self):
        panel = self.open_panel()
        panel.set_mode("part")
        self.assertTrue(panel.table.isEnabled())
        click_task_button("Ok")
        objs = model.model_objects(self.doc)
        self.assertEqual(len(objs), 1)
        self.assertTrue(objs[0].TypeId.startswith("Part::"), objs[0].TypeId)
        self.assertFalse(self.bodies())
        self.assertEqual(len(objs[0].Shape.Solids), 1)
        self.doc.undo()
        process_events()
        panel = self.open_panel()
        panel.set_mode("sets")
        self.assertFalse(panel.table.isEnabled())
        click_task_button("Ok")
        from freecad_pcs.gui import common

        self.assertTrue(common.feature_groups(self.doc))
        self.assertFalse(model.model_objects(self.doc))

    def test_an_analysis_without_a_model_builds_sets(self):
        result = json.loads(self.analysis.ResultJson)
        result.pop("model", None)
        old = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": 300},
                                 result=json.dumps(result))
        make.make_sets(self.doc, old)
        self.doc.recompute()
        from freecad_pcs.gui.task_build import BuildPanel

        panel = BuildPanel(old)
        self.assertEqual(panel.mode(), "sets")
        self.assertEqual(panel.table.rowCount(), 0)
        self.assertIn("no composed model", panel.info.text())
        with self.assertRaises(ValueError):
            panel.set_mode("body")
        panel.reject()

    def test_gain_column_of_choose_sets(self):
        from freecad_pcs.gui.task_sets import COL_GAIN, COLUMNS, ChooseSetsPanel

        result = json.loads(self.analysis.ResultJson)
        sid = self.sets[0].SetId
        feats = result["model"]["bodies"][0]["features"]
        # only feature 0 credits a set here (the engine credits the sets that gave directions)
        for ft in feats:
            ft["source"] = "outline, slice along (0, 0, 1) from normals"
        feats[0]["source"] = f"outline, set {sid}"
        credited = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": 300},
                                      result=json.dumps(result))
        make.make_sets(self.doc, credited)
        self.doc.recompute()
        panel = ChooseSetsPanel(credited)
        self.assertEqual(panel.table.columnCount(), len(COLUMNS))
        for row, obj in enumerate(panel._row_sets):
            text = panel.table.item(row, COL_GAIN).text()
            if obj.SetId == sid:
                self.assertAlmostEqual(float(text), feats[0]["gain"], places=3)
            else:
                self.assertEqual(text, "-")
        panel.reject()
        # the Build panel leaves out, by default, a feature credited only to disabled sets
        from freecad_pcs.gui.task_build import BuildPanel

        own = [o for o in objects.sets_of(credited) if o.SetId == sid][0]
        own.Enabled = False
        build_panel = BuildPanel(credited)
        self.assertEqual(build_panel.excluded(), [feats[0]["id"]])
        build_panel.reject()

    def test_a_failed_build_keeps_the_panel_open_and_changes_nothing(self):
        result = json.loads(self.analysis.ResultJson)
        for bd in result["model"]["bodies"]:
            for ft in bd["features"]:
                ft["length"] = 0.0  # every feature fails its check before OCC sees it
        broken = make.make_analysis(self.doc, self.mesh_obj, {"Seeds": 300},
                                    result=json.dumps(result))
        self.doc.recompute()
        self.doc.clearUndos()
        before = object_names(self.doc)
        from freecad_pcs.gui.task_build import open_build

        panel = open_build(broken)
        watch = ReportWatch()
        click_task_button("Ok")
        self.assertTrue(FreeCADGui.Control.activeDialog(), "the panel closed on a failure")
        self.assertIsNone(panel.result)
        self.assertIn("could be built", panel.error)
        errors = [line for line in watch.lines() if "PCS Build features" in line]
        self.assertEqual(len(errors), 1, watch.lines())
        self.assertEqual(object_names(self.doc), before)
        self.assertEqual(self.doc.UndoCount, 0)
        click_task_button("Cancel")
        self.assertFalse(FreeCADGui.Control.activeDialog())


class TestAgreement(ModelTestCase):
    def build(self, exclude=()):
        panel = self.open_panel()
        for fid in exclude:
            panel.set_included(fid, False)
        click_task_button("Ok")
        self.assertIsNotNone(panel.result, panel.error)
        self.doc.clearUndos()
        return panel.result

    def run_deviation(self):
        watch = ReportWatch()
        self.assertTrue(is_active("PCS_Deviation"))
        FreeCADGui.runCommand("PCS_Deviation")
        process_events()
        lines = [line for line in watch.lines() if "PCS Deviation" in line]
        self.assertEqual(len(lines), 1, watch.lines())
        return lines[0]

    def figures(self, line):
        iou = float(re.search(r"volumetric IoU ([0-9.]+)", line).group(1))
        share = float(re.search(r"not explained: ([0-9.]+) %", line).group(1))
        self.assertRegex(line, r"mesh to model RMS [0-9.e-]+ \([0-9.]+ %\), max [0-9.e-]+ "
                               r"\([0-9.]+ %\)")
        self.assertRegex(line, r"model to mesh RMS [0-9.e-]+ \([0-9.]+ %\), max")
        return iou, share

    def test_whole_model_agrees(self):
        out = self.build()
        line = self.run_deviation()
        iou, share = self.figures(line)
        expect = model.model_agreement(self.mesh_obj, out["shape"])
        self.assertAlmostEqual(iou, expect["iou"], places=2)
        self.assertGreater(iou, 0.95)
        self.assertLess(share, 5.0)
        self.assertEqual(self.doc.UndoCount, 1)

    def test_unexplained_facets_are_red_and_a_region_of_interest(self):
        from freecad_pcs.gui.task_analyze import open_analyze

        boss = [f for f in self.features if f["role"] == "add"][-1]
        self.build(exclude=[boss["id"]])
        line = self.run_deviation()
        iou, share = self.figures(line)
        self.assertLess(iou, 0.95)
        self.assertGreater(share, 2.0)
        found = [o for o in self.doc.Objects if "PcsSourceFaces" in o.PropertiesList]
        self.assertEqual(len(found), 1, line)
        red = found[0]
        self.assertIn(red.Label, line)
        self.assertEqual(red.PcsSourceMesh, self.mesh_obj)
        self.assertGreater(red.Mesh.CountFacets, 0)
        self.assertAlmostEqual(red.UnexplainedShare * 100, share, delta=0.06)
        self.assertGreater(red.ViewObject.ShapeColor[0], 0.8)
        self.assertLess(red.ViewObject.ShapeColor[1], 0.2)
        self.assertTrue(red.Visibility)
        # the red facets are where the boss was: above the base's top
        self.assertGreater(red.Mesh.BoundBox.ZMax, self.mesh_obj.Mesh.BoundBox.ZMax - 1e-6 -
                           0.01 * self.mesh_obj.Mesh.BoundBox.DiagonalLength)
        path = save_view(self.doc, "agreement.png")
        self.assertGreater(colour_stats(path)[0], 0.05)
        # select the red mesh, run Analyze: the source mesh, the red facets as the region
        FreeCADGui.Selection.clearSelection()
        FreeCADGui.Selection.addSelection(red)
        self.assertTrue(is_active("PCS_Analyze"))
        panel = open_analyze()
        self.assertIsNotNone(panel)
        self.assertEqual(panel.mesh_name, self.mesh_obj.Name)
        self.assertEqual(panel.region, sorted(red.PcsSourceFaces))
        self.assertTrue(panel.region_box.isChecked())
        FreeCADGui.Control.closeDialog()
        process_events()
        # a few facets picked on the red mesh: those of the source
        FreeCADGui.Selection.clearSelection()
        for index in (0, 2):
            FreeCADGui.Selection.addSelection(self.doc.Name, red.Name, f"Facet{index + 1}")
        panel = open_analyze()
        self.assertEqual(panel.region, sorted(list(red.PcsSourceFaces)[i] for i in (0, 2)))
        FreeCADGui.Control.closeDialog()
        process_events()
        # Deviation again replaces both meshes; undo removes them
        self.run_deviation()
        self.assertEqual(len([o for o in self.doc.Objects
                              if "PcsSourceFaces" in o.PropertiesList]), 1)
        self.doc.undo()
        self.doc.undo()
        process_events()
        self.assertFalse([o for o in self.doc.Objects if "PcsSourceFaces" in o.PropertiesList
                          or "DeviationRMS" in o.PropertiesList])


class TestThread(GuiDocumentTestCase):
    """A threaded shank analysed and built from the GUI: its Body holds a Helix thread."""

    def test_a_screw_is_built_with_its_helix(self):
        import manifold3d as mf
        import numpy as np

        # a crude single-start thread: a circle 0.6 off the axis twisted ten turns over 20
        # (pitch 2, right-handed) under a round head (as the engine's compose tests make it)
        circle = mf.CrossSection.circle(3.0, 48).translate([0.6, 0.0])
        shank = mf.Manifold.extrude(circle, 20.0, 320, 360.0 * 10)
        head = mf.Manifold.cylinder(3.0, 5.0, 5.0, 48).translate([0, 0, 20.0])
        m = (shank + head).to_mesh()
        v = np.asarray(m.vert_properties)[:, :3].astype(float)
        names, rows, body, volume = analyse_and_build(self, v[np.asarray(m.tri_verts)],
                                                      "Screw")
        self.assertEqual(names[:2], ["Revolution body", "Helix thread"], names)
        self.assertIn("Helix thread", rows)
        (helix,) = [o for o in body.Group if o.TypeId == "PartDesign::AdditiveHelix"]
        self.assertEqual(helix.Label, "Helix thread")
        self.assertEqual(float(helix.Pitch), 2.0)
        self.assertFalse(helix.LeftHanded)
        self.assertAlmostEqual(body.Shape.Volume / volume, 1.0, delta=0.08)
        save_view(self.doc, "build_helix.png")


def analyse_and_build(case, triangles, label):
    """A Mesh::Feature of ``triangles`` ((m, 3, 3)) analysed from the Analyze panel and built
    from the Build panel (OK): ``(model feature names, the panel's feature rows, the one
    PartDesign Body, the mesh's volume)``; the Body is checked one valid solid."""
    import Mesh

    from freecad_pcs.gui.task_analyze import AnalyzePanel
    from freecad_pcs.gui.task_build import COL_FEATURE, open_build

    mesh_obj = case.doc.addObject("Mesh::Feature", label)
    mesh_obj.Mesh = Mesh.Mesh([[tuple(map(float, p)) for p in t] for t in triangles])
    case.doc.recompute()
    panel = AnalyzePanel(mesh_obj)
    panel.set_values(seeds=300)
    analysis = panel.run(sync=True)
    case.assertIsNotNone(analysis, panel.error)
    names = [f["name"] for f in model.model_features(analysis)]
    build = open_build(analysis)
    case.assertIsNotNone(build)
    process_events()
    rows = [build.table.item(r, COL_FEATURE).text() for r in range(build.table.rowCount())]
    click_task_button("Ok")
    case.assertFalse(FreeCADGui.Control.activeDialog())
    (body,) = [o for o in case.doc.Objects if o.TypeId == "PartDesign::Body"]
    case.assertTrue(body.Shape.isValid())
    case.assertEqual(len(body.Shape.Solids), 1)
    return names, rows, body, abs(mesh_obj.Mesh.Volume)


class TestSweptParts(GuiDocumentTestCase):
    """A bent tube and half a torus analysed and built from the GUI: a Pipe along its path
    and a Revolution by half a turn, each one feature of a Body (the PCS sets as features)."""

    def analyse_and_build(self, sample):
        from freecad_pcs.engine.samples import make_sample

        s = make_sample(sample)
        return analyse_and_build(self, s.mesh.vertices[s.mesh.faces], "Part")

    def test_a_bent_tube_is_a_pipe(self):
        names, rows, body, volume = self.analyse_and_build("curved_sweep")
        self.assertEqual(names[0], "Pipe body", names)
        self.assertIn("Pipe body", rows)
        (pipe,) = [o for o in body.Group if o.TypeId == "PartDesign::AdditivePipe"]
        self.assertEqual(pipe.Label, "Pipe body")
        self.assertIn(pipe.Spine[0], body.Group)  # the path is the Body's (bound or sketched)
        self.assertAlmostEqual(body.Shape.Volume / volume, 1.0, delta=0.08)
        save_view(self.doc, "build_pipe.png")

    def test_half_a_torus_is_a_revolution_by_half_a_turn(self):
        names, rows, body, volume = self.analyse_and_build("torus_arc")
        self.assertEqual(names, ["Revolution body"])
        (rev,) = [o for o in body.Group if o.TypeId == "PartDesign::Revolution"]
        self.assertAlmostEqual(float(rev.Angle), 180.0, delta=3.0)
        self.assertAlmostEqual(body.Shape.Volume / volume, 1.0, delta=0.03)
