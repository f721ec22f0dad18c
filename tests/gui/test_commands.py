"""The workbench's commands in the real GUI, on the 'tee' sample: Analyze (synchronous, on a
worker thread with progress, cancelled, region of interest), Choose sets, Build features,
Deviation, Export sections, the view providers (save and reopen), undo, and bad selections.

Screenshots for a person to look at go to ``$PCS_SCREENSHOT_DIR`` (default ``<repo>/out/gui``):
``analyze_sets.png`` (the sets in colour on the transparent mesh), ``tree_analyze.png``
(the model tree: the analysis with its sets under it), ``build_part.png`` (the
built part), ``deviation.png`` (the mesh coloured by its distance to the part) and one PNG per
task panel (``panel_analyze.png``, ``panel_analyze_running.png``, ``panel_choose_sets.png``).
"""

import csv
import json
import os
import shutil
import tempfile
import time
import unittest

import FreeCAD
import FreeCADGui
import Mesh
import numpy as np
from gui_testing import GuiDocumentTestCase, process_events, screenshot_dir
from pcs_testing import with_alternative
from PySide import QtCore, QtGui

from freecad_pcs.cad import make, objects

WORKBENCH = "PcsWorkbench"
SAMPLE = "tee"
SEEDS = 300  # enough for the tee's two cylinders, fast (about 3 s)
SCREEN_SIZE = (1000, 750)


def setUpModule():
    FreeCADGui.activateWorkbench(WORKBENCH)
    process_events()


def wait_for(predicate, timeout=60.0, during=None):
    """Run the event loop until ``predicate()`` is true; return the longest loop gap (s).

    With ``during``, only gaps that end while ``during()`` is true count (the engine's run,
    not the document work after it).
    """
    end = time.perf_counter() + timeout
    last = time.perf_counter()
    longest = 0.0
    while not predicate():
        if time.perf_counter() > end:
            raise AssertionError(f"not done within {timeout:.0f} s")
        QtGui.QApplication.processEvents()
        time.sleep(0.005)
        now = time.perf_counter()
        if during is None or during():
            longest = max(longest, now - last)
        last = now
    process_events()
    return longest


_MESH_CACHE = {}


def sample_triangles():
    if SAMPLE not in _MESH_CACHE:
        from freecad_pcs.engine.samples import make_sample

        sample = make_sample(SAMPLE)
        tri = np.asarray(sample.mesh.vertices)[np.asarray(sample.mesh.faces)]
        _MESH_CACHE[SAMPLE] = [tuple(map(float, p)) for p in tri.reshape(-1, 3)]
    return _MESH_CACHE[SAMPLE]


def add_sample_mesh(doc, name="Mesh"):
    """A Mesh::Feature of the tee sample (engine samples -> Mesh.Mesh -> Mesh::Feature)."""
    feature = doc.addObject("Mesh::Feature", name)
    feature.Mesh = Mesh.Mesh(sample_triangles())
    feature.Label = SAMPLE
    doc.recompute()
    return feature


def object_names(doc):
    return sorted(o.Name for o in doc.Objects)


def report_text():
    """The report view's text (FreeCAD.Console lines land there)."""
    process_events()
    window = FreeCADGui.getMainWindow()
    return "\n".join(w.toPlainText() for w in window.findChildren(QtGui.QTextEdit))


class ReportWatch:
    """The report view lines written since this was made."""

    def __init__(self):
        self._start = len(report_text())

    def lines(self):
        return report_text()[self._start:].strip().splitlines()


def is_active(name):
    """IsActive of a registered PCS command (through its Python object)."""
    from freecad_pcs.gui import commands

    classes = {"PCS_Analyze": commands.AnalyzeCommand, "PCS_ChooseSets": commands.ChooseSetsCommand,
               "PCS_BuildFeatures": commands.BuildFeaturesCommand,
               "PCS_Deviation": commands.DeviationCommand,
               "PCS_ExportSections": commands.ExportSectionsCommand}
    return bool(classes[name]().IsActive())


def click_task_button(name):
    """Click the task view's standard button ``name`` (``"Ok"``, ``"Cancel"``), as a user does."""
    kind = getattr(QtGui.QDialogButtonBox, name)
    process_events()  # the combo view switches to its Tasks tab
    for box in FreeCADGui.getMainWindow().findChildren(QtGui.QDialogButtonBox):
        button = box.button(kind)
        if button is not None and button.isVisible():
            button.click()
            process_events()
            return
    raise AssertionError(f"no visible {name} button in the task view")


def save_view(doc, name):
    """Save the fitted 3D view of ``doc`` as ``name`` in the screenshot folder; return path."""
    process_events()
    view = FreeCADGui.getDocument(doc.Name).ActiveView
    view.viewIsometric()
    view.fitAll()
    process_events()
    path = os.path.join(screenshot_dir(), name)
    if os.path.exists(path):
        os.remove(path)
    view.saveImage(path, SCREEN_SIZE[0], SCREEN_SIZE[1], "White")
    FreeCAD.Console.PrintMessage(f"screenshot: {path}\n")
    return path


def save_widget(widget, name):
    process_events()
    path = os.path.join(screenshot_dir(), name)
    if os.path.exists(path):
        os.remove(path)
    assert widget.grab().save(path), path
    FreeCAD.Console.PrintMessage(f"screenshot: {path}\n")
    return path


def save_tree(name):
    """Save the model tree (every item expanded) as ``name``; return the path.

    The tree is FreeCAD's ``Gui::TreeWidget``: its top item is "Application" in FreeCAD 0.20,
    the documents themselves in 1.0.
    """
    trees = [t for t in FreeCADGui.getMainWindow().findChildren(QtGui.QTreeWidget)
             if t.isVisible() and t.topLevelItemCount()
             and t.metaObject().className() == "Gui::TreeWidget"]
    assert trees, "no model tree"
    trees[0].expandAll()
    return save_widget(trees[0], name)


def colour_stats(path):
    """(fraction of non-white pixels, number of distinct saturated hues) of an image."""
    image = QtGui.QImage(path)
    total = coloured = 0
    hues = set()
    for y in range(0, image.height(), 3):
        for x in range(0, image.width(), 3):
            colour = image.pixelColor(x, y)
            total += 1
            if min(colour.red(), colour.green(), colour.blue()) < 235:
                coloured += 1
            if colour.saturation() > 120 and colour.value() > 80:
                hues.add(colour.hue() // 20)
    return coloured / max(total, 1), hues


def check_set_style(case, obj):
    """The set's lines: its colour and full width when enabled, faded and thin when not."""
    from freecad_pcs.cad.geometry import rgb
    from freecad_pcs.gui import viewproviders

    expect = np.array(rgb(obj.Color))
    width = viewproviders.SET_LINE_WIDTH
    if not obj.Enabled:
        fade = viewproviders.DISABLED_FADE
        expect = expect * (1 - fade) + np.array(viewproviders._GREY) * fade
        width = viewproviders.DISABLED_LINE_WIDTH
    np.testing.assert_allclose(obj.ViewObject.LineColor[:3], expect, atol=0.01,
                               err_msg=f"{obj.Label} enabled={obj.Enabled}")
    case.assertEqual(obj.ViewObject.LineWidth, width, obj.Label)


class EngineResult:
    """The tee's engine result, computed once (by the first test that needs it)."""

    json = None


def analysis_with_sets(doc, mesh_obj, alternative=False):
    """A PcsAnalysis of ``mesh_obj`` (from the cached result) and its sets, with views.

    ``alternative`` adds a made-up alternative clustering (the engine finds some or none
    depending on the mesh), so the clustering combo box always has something to switch to.
    """
    from freecad_pcs.gui import viewproviders
    from freecad_pcs.gui.task_analyze import AnalyzePanel

    if EngineResult.json is None:
        panel = AnalyzePanel(mesh_obj)
        panel.set_values(seeds=SEEDS)
        analysis = panel.run(sync=True)
        assert analysis is not None, panel.error
        EngineResult.json = analysis.ResultJson
        if not alternative:
            return analysis, objects.sets_of(analysis)
        doc.removeObject(make.sets_group(doc, analysis).Name)
        make.remove_sets(doc, analysis)
        doc.removeObject(analysis.Name)
    result = with_alternative(EngineResult.json) if alternative else EngineResult.json
    analysis = make.make_analysis(doc, mesh_obj, {"Seeds": SEEDS}, result=result)
    sets = make.make_sets(doc, analysis)
    doc.recompute()
    for obj in [analysis, *sets]:
        viewproviders.attach(obj)
    return analysis, sets


class TestAnalyze(GuiDocumentTestCase):
    def test_sync_run_makes_coloured_sets_and_undo_restores(self):
        from freecad_pcs.gui import viewproviders
        from freecad_pcs.gui.task_analyze import open_analyze

        mesh_obj = add_sample_mesh(self.doc)
        before = object_names(self.doc)
        FreeCADGui.Selection.addSelection(mesh_obj)
        self.assertTrue(is_active("PCS_Analyze"))
        self.assertFalse(is_active("PCS_ChooseSets"))
        FreeCADGui.runCommand("PCS_Analyze")
        process_events()
        self.assertTrue(FreeCADGui.Control.activeDialog())  # the command's panel
        FreeCADGui.Control.closeDialog()
        process_events()

        panel = open_analyze(mesh_obj)
        self.assertIsNotNone(panel)
        defaults = {k: b.value() for k, b in panel.inputs.items()}
        self.assertEqual(defaults, {"seeds": 500, "neighbors": 10, "dim": 5,
                                    "outlier_threshold": 0.0, "random_seed": 0,
                                    "min_set_percent": 2.5})
        self.assertEqual(panel.inputs["outlier_threshold"].specialValueText(), "auto")
        self.assertEqual(panel.inputs["min_set_percent"].specialValueText(), "")  # 0 is 0 %
        panel.set_values(min_set_percent=1.5)
        self.assertEqual(panel.values()["MinSetPercent"], 1.5)
        panel.set_values(seeds=SEEDS, neighbors=10, dim=5, random_seed=0, min_set_percent=2.5)
        save_widget(panel.form, "panel_analyze.png")
        undo_before = self.doc.UndoCount
        watch = ReportWatch()
        began = time.perf_counter()
        analysis = panel.run(sync=True)
        took = time.perf_counter() - began
        self.assertIsNotNone(analysis, panel.error)
        EngineResult.json = EngineResult.json or analysis.ResultJson
        self.assertEqual(panel.outcome, "ok")
        self.assertFalse(FreeCADGui.Control.activeDialog(), "the panel did not close")
        self.assertEqual((analysis.Seeds, analysis.Neighbors, analysis.Dimension),
                         (SEEDS, 10, 5))
        self.assertTrue(analysis.Status.startswith("ok"), analysis.Status)
        sets = objects.sets_of(analysis)
        self.assertGreaterEqual(len(sets), 2)
        self.assertTrue(panel.progress_log, "no progress reported")
        self.assertEqual(self.doc.UndoCount, undo_before + 1)
        self.assertEqual(self.doc.UndoNames[0], "PCS Analyze")
        self.assertTrue(any("PCS Analyze" in line and "sets" in line for line in watch.lines()))
        # view providers: icons, colours, widths
        self.assertIsInstance(analysis.ViewObject.Proxy, viewproviders.ViewProviderPcsAnalysis)
        colours = set()
        for obj in sets:
            self.assertIsInstance(obj.ViewObject.Proxy, viewproviders.ViewProviderPcsSet)
            check_set_style(self, obj)
            colours.add(obj.Color)
        self.assertEqual(len(colours), len(sets), "sets share a colour")
        self.assertGreaterEqual(mesh_obj.ViewObject.Transparency, 50)

        path = save_view(self.doc, "analyze_sets.png")
        save_tree("tree_analyze.png")  # the analysis, its sets under it, their icons
        fraction, hues = colour_stats(path)
        self.assertGreater(fraction, 0.05)
        self.assertGreaterEqual(len(hues), min(len(sets), 2), "sets not coloured distinctly")
        FreeCAD.Console.PrintMessage(f"analysis (sync) {took:.1f} s, {len(sets)} sets\n")

        self.doc.undo()
        process_events()
        self.assertEqual(object_names(self.doc), before)

    def test_worker_thread_with_progress(self):
        from freecad_pcs.gui.task_analyze import open_analyze

        mesh_obj = add_sample_mesh(self.doc)
        FreeCADGui.Selection.addSelection(mesh_obj)
        panel = open_analyze()
        self.assertIsNotNone(panel)
        panel.set_values(seeds=SEEDS)
        ticks = []
        timer = QtCore.QTimer()
        timer.timeout.connect(lambda: ticks.append(time.perf_counter()))
        timer.start(20)
        began = time.perf_counter()
        click_task_button("Ok")  # the task view's OK: the engine starts, the panel stays open
        self.assertTrue(panel.running)
        self.assertTrue(FreeCADGui.Control.activeDialog())
        self.assertEqual(object_names(self.doc), [mesh_obj.Name])  # nothing until done
        wait_for(lambda: len(panel.progress_log) >= 3, timeout=60)
        save_widget(panel.form, "panel_analyze_running.png")
        self.assertFalse(panel.accept())  # a second OK while running is ignored
        longest_gap = wait_for(lambda: panel.finished, timeout=90,
                               during=lambda: panel.running)
        took = time.perf_counter() - began
        timer.stop()
        self.assertEqual(panel.outcome, "ok", panel.error)
        self.assertFalse(FreeCADGui.Control.activeDialog())
        self.assertIsNotNone(panel.analysis)
        stages = [stage for stage, _f, _m in panel.progress_log]
        for stage in ("load", "sections", "clustering", "done"):
            self.assertIn(stage, stages)
        fractions = [f for _s, f, _m in panel.progress_log]
        self.assertEqual(fractions[-1], 1.0)
        self.assertLess(longest_gap, 0.5, "the GUI was blocked while the engine ran")
        self.assertGreater(len(ticks), took / 0.02 * 0.3, "timers did not run during the run")
        self.assertGreaterEqual(len(objects.sets_of(panel.analysis)), 2)
        FreeCAD.Console.PrintMessage(
            f"analysis (thread) {took:.1f} s, {len(panel.progress_log)} progress messages, "
            f"longest GUI gap {longest_gap * 1000:.0f} ms\n")

    def test_cancel_leaves_document_unchanged(self):
        from freecad_pcs.gui.task_analyze import open_analyze

        mesh_obj = add_sample_mesh(self.doc)
        before = object_names(self.doc)
        undo_before = self.doc.UndoCount
        FreeCADGui.Selection.addSelection(mesh_obj)
        for how in ("stop", "reject"):
            with self.subTest(how=how):
                panel = open_analyze()
                panel.set_values(seeds=2000)
                watch = ReportWatch()
                panel.accept()
                wait_for(lambda p=panel: any(s == "sections" for s, _f, _m in p.progress_log))
                if how == "stop":
                    panel.cancel()  # the Stop button: the panel stays open
                else:
                    click_task_button("Cancel")  # the panel closes at once
                    self.assertFalse(FreeCADGui.Control.activeDialog())
                wait_for(lambda p=panel: p.finished, timeout=60)
                self.assertEqual(panel.outcome, "cancelled")
                self.assertEqual(object_names(self.doc), before)
                self.assertEqual(self.doc.UndoCount, undo_before)
                lines = [line for line in watch.lines() if "PCS Analyze" in line]
                self.assertTrue(any("cancelled" in line for line in lines), lines)
                self.assertFalse(any("Traceback" in line for line in watch.lines()))
                if how == "stop":
                    self.assertTrue(FreeCADGui.Control.activeDialog())
                    self.assertTrue(panel.params_group.isEnabled())
                    FreeCADGui.Control.closeDialog()
                    process_events()

    def test_region_of_interest_from_selected_facets(self):
        from freecad_pcs.gui.task_analyze import open_analyze

        mesh_obj = add_sample_mesh(self.doc)
        picked = list(range(0, mesh_obj.Mesh.CountFacets, 7))[:400]
        for index in picked:  # sub-element names count from 1, as a pick writes them
            FreeCADGui.Selection.addSelection(self.doc.Name, mesh_obj.Name, f"Facet{index + 1}")
        FreeCADGui.Selection.addSelection(self.doc.Name, mesh_obj.Name, "Facet0")  # no such
        self.assertTrue(is_active("PCS_Analyze"))
        panel = open_analyze()
        self.assertEqual(panel.region, sorted(picked))
        self.assertTrue(panel.region_box.isChecked())
        panel.set_values(seeds=60)
        analysis = panel.run(sync=True)
        self.assertIsNotNone(analysis, panel.error)
        self.assertEqual(list(analysis.RegionFaces), sorted(picked))

    def test_engine_failure_is_one_line_and_changes_nothing(self):
        from freecad_pcs.engine import pipeline
        from freecad_pcs.gui.task_analyze import AnalyzePanel

        mesh_obj = add_sample_mesh(self.doc)
        before = object_names(self.doc)
        original = pipeline.analyze_mesh

        def broken(*args, **kwargs):
            raise RuntimeError("boom\nsecond line")

        panel = AnalyzePanel(mesh_obj)
        watch = ReportWatch()
        pipeline.analyze_mesh = broken
        try:
            self.assertIsNone(panel.run(sync=True))
        finally:
            pipeline.analyze_mesh = original
        self.assertEqual(panel.outcome, "failed")
        self.assertEqual(object_names(self.doc), before)
        errors = [line for line in watch.lines() if "PCS Analyze:" in line]
        self.assertEqual(len(errors), 1, watch.lines())
        self.assertIn("boom; second line", errors[0])
        self.assertFalse(any("Traceback" in line for line in watch.lines()))
        self.assertTrue(panel.params_group.isEnabled())  # the user may change and retry

    def test_mesh_removed_during_the_run(self):
        from freecad_pcs.gui.task_analyze import AnalyzePanel

        mesh_obj = add_sample_mesh(self.doc)
        keep = self.doc.addObject("Part::Box", "Box")
        self.doc.recompute()
        panel = AnalyzePanel(mesh_obj)
        panel.set_values(seeds=SEEDS)
        panel.run()
        self.doc.removeObject(mesh_obj.Name)  # on the GUI thread, while the engine runs
        wait_for(lambda: panel.finished, timeout=60)
        self.assertEqual(panel.outcome, "failed")
        self.assertIn("removed", panel.error)
        self.assertEqual(object_names(self.doc), [keep.Name])

    def test_mesh_changed_during_the_run(self):
        from freecad_pcs.gui.task_analyze import AnalyzePanel

        mesh_obj = add_sample_mesh(self.doc)
        before = object_names(self.doc)
        panel = AnalyzePanel(mesh_obj)
        panel.set_values(seeds=SEEDS)
        panel.run()
        # moved while the engine runs: the result would belong to the old position
        mesh_obj.Placement = FreeCAD.Placement(FreeCAD.Vector(5, 0, 0), FreeCAD.Rotation())
        wait_for(lambda: panel.finished, timeout=60)
        self.assertEqual(panel.outcome, "failed")
        self.assertIn("changed during the analysis", panel.error)
        self.assertEqual(object_names(self.doc), before)

    def test_a_one_triangle_mesh(self):
        from freecad_pcs.gui.task_analyze import AnalyzePanel

        tiny = self.doc.addObject("Mesh::Feature", "Tiny")
        tiny.Mesh = Mesh.Mesh([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)])
        self.doc.recompute()
        panel = AnalyzePanel(tiny)
        panel.set_values(seeds=10)
        watch = ReportWatch()
        analysis = panel.run(sync=True)
        lines = [line for line in watch.lines() if "PCS Analyze:" in line]
        self.assertEqual(len(lines), 1, watch.lines())  # an analysis without sets, or a reason
        if analysis is None:
            self.assertEqual(object_names(self.doc), ["Tiny"])
        else:
            self.assertEqual(objects.sets_of(analysis), [])

    def test_bad_selection_is_inactive_and_explained(self):
        from freecad_pcs.gui import commands
        from freecad_pcs.gui.task_analyze import open_analyze

        box = self.doc.addObject("Part::Box", "Box")
        empty = self.doc.addObject("Mesh::Feature", "Empty")
        self.doc.recompute()
        before = object_names(self.doc)
        for selection in ([], [box], [empty]):
            with self.subTest(selection=[o.Name for o in selection]):
                FreeCADGui.Selection.clearSelection()
                for obj in selection:
                    FreeCADGui.Selection.addSelection(obj)
                self.assertFalse(is_active("PCS_Analyze"))
                watch = ReportWatch()
                commands.AnalyzeCommand().Activated()  # run anyway: explains, changes nothing
                self.assertFalse(FreeCADGui.Control.activeDialog())
                lines = watch.lines()
                self.assertEqual(len(lines), 1, lines)
                self.assertIn("PCS Analyze", lines[0])
                self.assertEqual(object_names(self.doc), before)
        self.assertIsNone(open_analyze(empty))
        for name in ("PCS_ChooseSets", "PCS_BuildFeatures", "PCS_Deviation",
                     "PCS_ExportSections"):
            self.assertFalse(is_active(name), name)
        for func in (commands.build, commands.deviation, commands.export_sections):
            watch = ReportWatch()
            self.assertIsNone(func())
            self.assertEqual(len(watch.lines()), 1, watch.lines())
        self.assertEqual(object_names(self.doc), before)


class TestChooseSets(GuiDocumentTestCase):
    def setUp(self):
        super().setUp()
        self.mesh_obj = add_sample_mesh(self.doc)
        self.analysis, self.sets = analysis_with_sets(self.doc, self.mesh_obj, alternative=True)
        self.doc.clearUndos()
        self.assertGreaterEqual(len(self.sets), 2)
        self.assertTrue(any(o.Enabled for o in self.sets))

    def test_toggle_a_set_off_and_accept(self):
        from freecad_pcs.gui import viewproviders
        from freecad_pcs.gui.task_sets import (COL_ENABLED, COL_KIND, COL_SECTIONS, COL_SET,
                                               COLUMNS, open_choose_sets)

        self.assertTrue(is_active("PCS_ChooseSets"))
        FreeCADGui.runCommand("PCS_ChooseSets")
        process_events()
        self.assertTrue(FreeCADGui.Control.activeDialog())
        FreeCADGui.Control.closeDialog()
        process_events()

        panel = open_choose_sets(self.analysis)
        self.assertEqual(panel.table.rowCount(), len(self.sets))
        self.assertEqual(panel.table.columnCount(), len(COLUMNS))
        for row, obj in enumerate(self.sets):
            self.assertEqual(panel.table.item(row, COL_SET).text(), str(obj.SetId))
            self.assertEqual(panel.table.item(row, COL_KIND).text(), obj.Kind)
            self.assertEqual(panel.table.item(row, COL_SECTIONS).text(), str(obj.SectionCount))
            self.assertFalse(panel.table.item(row, COL_SET).icon().isNull())
            state = panel.table.item(row, COL_ENABLED).checkState()
            self.assertEqual(state == QtCore.Qt.Checked, bool(obj.Enabled))
        save_widget(panel.form, "panel_choose_sets.png")
        initial = {o.Name: bool(o.Enabled) for o in self.sets}
        target = next(o for o in self.sets if o.Enabled)
        row = self.sets.index(target)
        panel.table.item(row, COL_ENABLED).setCheckState(QtCore.Qt.Unchecked)  # as a click does
        self.assertFalse(target.Enabled)  # applied at once, for the 3D view
        check_set_style(self, target)
        self.assertEqual(target.ViewObject.LineWidth, viewproviders.DISABLED_LINE_WIDTH)
        self.assertTrue(panel.accept())
        process_events()
        self.assertFalse(FreeCADGui.Control.activeDialog())
        expected = {**initial, target.Name: False}
        self.assertEqual({o.Name: bool(o.Enabled) for o in self.sets}, expected)
        self.assertEqual(self.doc.UndoCount, 1)
        self.assertEqual(self.doc.UndoNames[0], "PCS Choose sets")
        self.assertIsNone(FreeCAD.getActiveTransaction())
        self.doc.undo()
        process_events()
        self.assertEqual({o.Name: bool(o.Enabled) for o in self.sets}, initial)

    def test_reject_restores(self):
        from freecad_pcs.gui.task_sets import ChooseSetsPanel

        names = [o.Name for o in self.sets]
        initial = {o.Name: bool(o.Enabled) for o in self.sets}
        panel = ChooseSetsPanel(self.analysis)
        panel.show()
        panel.set_all(False)
        self.assertFalse(any(o.Enabled for o in self.sets))
        last = len(objects.result_dict(self.analysis)["alternatives"]) - 1
        panel.choose_alternative(last)
        self.assertEqual(self.analysis.Alternative, last)
        self.assertEqual(len(objects.sets_of(self.analysis)), 1)
        self.assertTrue(panel.reject())
        process_events()
        self.assertFalse(FreeCADGui.Control.activeDialog())
        now = objects.sets_of(self.analysis)
        self.assertEqual([o.Name for o in now], names)
        self.assertEqual({o.Name: bool(o.Enabled) for o in now}, initial)
        from freecad_pcs.gui import viewproviders

        for obj in now:
            self.assertTrue(viewproviders.has_view_provider(obj), obj.Label)
            check_set_style(self, obj)
        self.assertEqual(self.analysis.Alternative, -1)
        self.assertEqual(self.doc.UndoCount, 0)
        self.assertIsNone(FreeCAD.getActiveTransaction())

    def test_alternative_clustering_is_applied(self):
        from freecad_pcs.gui import viewproviders
        from freecad_pcs.gui.task_sets import ChooseSetsPanel

        alternatives = objects.result_dict(self.analysis)["alternatives"]
        panel = ChooseSetsPanel(self.analysis)
        panel.show()
        self.assertEqual(panel.combo.count(), 1 + len(alternatives))
        last = len(alternatives) - 1  # the made-up one: every section in one set
        panel.choose_alternative(last)
        now = objects.sets_of(self.analysis)
        self.assertEqual(len(now), 1)
        self.assertEqual(panel.table.rowCount(), 1)
        for obj in now:
            self.assertTrue(viewproviders.has_view_provider(obj))
        panel.choose_alternative(-1)  # back to the engine's best
        self.assertEqual(len(objects.sets_of(self.analysis)), len(self.sets))
        panel.choose_alternative(last)
        panel.accept()
        self.assertEqual(self.analysis.Alternative, last)
        self.assertEqual(self.doc.UndoCount, 1)
        self.doc.undo()
        process_events()
        self.assertEqual(self.analysis.Alternative, -1)
        self.assertEqual(len(objects.sets_of(self.analysis)), len(self.sets))

    def test_selecting_a_row_selects_the_set(self):
        from freecad_pcs.gui.task_sets import ChooseSetsPanel

        panel = ChooseSetsPanel(self.analysis)
        panel.show()
        panel.select_rows([1])
        process_events()
        selected = [o.Name for o in FreeCADGui.Selection.getSelection()]
        self.assertEqual(selected, [self.sets[1].Name])
        panel.reject()

    def test_double_click_opens_the_panel(self):
        vobj = self.analysis.ViewObject
        self.assertTrue(vobj.Proxy.doubleClicked(vobj))
        process_events()
        self.assertTrue(FreeCADGui.Control.activeDialog())
        self.assertFalse(is_active("PCS_ChooseSets"))  # one panel at a time
        FreeCADGui.Control.closeDialog()
        process_events()
        group = make.sets_group(self.doc, self.analysis, create=False)
        self.assertEqual([o.Name for o in vobj.Proxy.claimChildren()], [group.Name])


class TestBuildDeviationExport(GuiDocumentTestCase):
    def setUp(self):
        super().setUp()
        self.mesh_obj = add_sample_mesh(self.doc)
        self.analysis, self.sets = analysis_with_sets(self.doc, self.mesh_obj)
        self.doc.clearUndos()
        self.buildable = [o for o in self.sets if o.Enabled]
        self.assertTrue(self.buildable, "the engine enabled no set of the tee")

    def build(self):
        """PCS_BuildFeatures as a user runs it: the panel opens, OK builds its default (the
        composed model as a PartDesign Body)."""
        self.assertTrue(is_active("PCS_BuildFeatures"))
        FreeCADGui.runCommand("PCS_BuildFeatures")
        process_events()
        self.assertTrue(FreeCADGui.Control.activeDialog(), "no Build panel")
        click_task_button("Ok")
        self.assertFalse(FreeCADGui.Control.activeDialog(), "the Build panel stayed open")
        from freecad_pcs.gui import common

        return common.built_part(self.doc)

    def test_build_features_makes_a_valid_solid(self):
        before = object_names(self.doc)
        self.assertFalse(is_active("PCS_Deviation"))
        watch = ReportWatch()
        began = time.perf_counter()
        part = self.build()
        took = time.perf_counter() - began
        self.assertIsNotNone(part, watch.lines())
        self.assertTrue(part.Shape.isValid())
        self.assertEqual(len(part.Shape.Solids), 1)
        self.assertGreater(part.Shape.Volume, 0)
        self.assertTrue(part.Visibility)
        self.assertFalse(self.mesh_obj.Visibility)
        self.assertEqual(self.doc.UndoCount, 1)
        self.assertEqual(self.doc.UndoNames[0], "PCS Build features")
        self.assertTrue(any("PCS Build features" in line for line in watch.lines()))
        self.assertTrue(is_active("PCS_Deviation"))
        path = save_view(self.doc, "build_part.png")
        fraction, _hues = colour_stats(path)
        self.assertGreater(fraction, 0.05)
        FreeCAD.Console.PrintMessage(f"build {took:.1f} s, volume {part.Shape.Volume:.1f}\n")
        self.doc.undo()
        process_events()
        self.assertEqual(object_names(self.doc), before)

    def test_no_enabled_set_is_inactive(self):
        from freecad_pcs.gui import commands

        for obj in self.sets:
            obj.Enabled = False
        # an analysis made before the compose stage: no model to build either
        result = json.loads(self.analysis.ResultJson)
        result.pop("model", None)
        self.analysis.ResultJson = json.dumps(result)
        self.doc.recompute()
        self.doc.clearUndos()
        before = object_names(self.doc)
        self.assertFalse(is_active("PCS_BuildFeatures"))
        self.assertIsNone(commands.build(self.doc))
        self.assertEqual(object_names(self.doc), before)
        self.assertEqual(self.doc.UndoCount, 0)

    def test_only_enabled_sets_are_built(self):
        from freecad_pcs.gui import commands

        buildable = self.buildable
        if len(buildable) < 2:
            self.skipTest("the engine enabled only one set of the tee")
        buildable[-1].Enabled = False
        self.doc.recompute()
        result = commands.build(self.doc)
        self.assertIsNotNone(result)
        built = {k for k, e in result.items() if k != "fused" and e.get("feature")}
        self.assertNotIn(buildable[-1].SetId, built)
        self.assertIn(buildable[0].SetId, built)

    def test_deviation_prints_numbers_and_colours_the_mesh(self):
        part = self.build()
        self.assertIsNotNone(part)
        self.doc.clearUndos()
        watch = ReportWatch()
        self.assertTrue(is_active("PCS_Deviation"))
        FreeCADGui.runCommand("PCS_Deviation")
        process_events()
        found = [o for o in self.doc.Objects if "DeviationRMS" in o.PropertiesList]
        self.assertEqual(len(found), 1, watch.lines())
        dev = found[0]
        self.assertEqual(len(dev.VertexColors), self.mesh_obj.Mesh.CountPoints)
        self.assertEqual(len(dev.Distances), self.mesh_obj.Mesh.CountPoints)
        diagonal = self.mesh_obj.Mesh.BoundBox.DiagonalLength
        self.assertLess(dev.DeviationRMS, 0.02 * diagonal)
        self.assertGreaterEqual(dev.DeviationMax, dev.DeviationRMS)
        self.assertTrue(dev.ViewObject.Coloring)
        lines = [line for line in watch.lines() if "PCS Deviation" in line]
        self.assertEqual(len(lines), 1, watch.lines())
        self.assertIn(f"RMS {dev.DeviationRMS:.4g}", lines[0])
        self.assertIn(f"max {dev.DeviationMax:.4g}", lines[0])
        self.assertEqual(self.doc.UndoCount, 1)
        self.assertEqual(self.doc.UndoNames[0], "PCS Deviation")
        save_view(self.doc, "deviation.png")
        FreeCADGui.runCommand("PCS_Deviation")  # again: replaces, does not add
        process_events()
        self.assertEqual(len([o for o in self.doc.Objects
                              if "DeviationRMS" in o.PropertiesList]), 1)
        self.doc.undo()
        self.doc.undo()
        process_events()
        self.assertFalse([o for o in self.doc.Objects if "DeviationRMS" in o.PropertiesList])

    def test_export_writes_csv_and_json(self):
        from freecad_pcs.gui import commands

        self.assertTrue(is_active("PCS_ExportSections"))
        folder = tempfile.mkdtemp(prefix="pcs-gui-export-")
        try:
            undo = self.doc.UndoCount
            paths = commands.export_sections(self.analysis, os.path.join(folder, "tee.csv"))
            self.assertIsNotNone(paths)
            csv_path, json_path = paths
            with open(csv_path, encoding="utf-8") as handle:
                rows = list(csv.reader(handle))
            self.assertEqual(rows[0], ["set_id", "section_id", "point_index", "x", "y", "z"])
            self.assertGreater(len(rows), 100)
            with open(json_path, encoding="utf-8") as handle:
                doc = json.load(handle)
            self.assertEqual(doc["format"], "freecad-pcs-sections")
            self.assertEqual({s["id"] for s in doc["sets"]}, {o.SetId for o in self.sets})
            self.assertEqual(self.doc.UndoCount, undo)  # writing files changes no document
            bad = commands.export_sections(self.analysis,
                                           os.path.join(folder, "missing", "dir", "x.csv"))
            self.assertIsNone(bad)
        finally:
            shutil.rmtree(folder, ignore_errors=True)


class TestViewProvidersSaveReopen(GuiDocumentTestCase):
    def test_view_providers_survive_save_and_reopen(self):
        from freecad_pcs.gui import viewproviders

        mesh_obj = add_sample_mesh(self.doc)
        analysis, sets = analysis_with_sets(self.doc, mesh_obj)
        sets[-1].Enabled = not sets[-1].Enabled
        # a set made from a script gets its view provider through make's hook
        scripted = make.make_set(self.doc, {"id": 98, "kind": "unknown", "params": {}},
                                 analysis=analysis)
        self.assertTrue(viewproviders.has_view_provider(scripted))
        # one set saved without its view provider (as freecadcmd would): adopted on reopen
        make.remove_view_hook(viewproviders.attach)
        try:
            bare = make.make_set(self.doc, {"id": 99, "kind": "unknown", "params": {},
                                            "section_ids": list(sets[0].SectionIds[:3]),
                                            "color": "#ff00ff"}, analysis=analysis)
        finally:
            make.add_view_hook(viewproviders.attach)
        self.doc.recompute()
        self.assertFalse(viewproviders.has_view_provider(bare))
        folder = tempfile.mkdtemp(prefix="pcs-gui-save-")
        try:
            path = os.path.join(folder, "tee.FCStd")
            self.doc.saveAs(path)
            expected = {o.Name: (o.Color, o.Enabled) for o in sets + [bare]}
            analysis_name = analysis.Name
            name = self.doc.Name
            FreeCAD.closeDocument(name)
            process_events()
            self.doc = FreeCAD.openDocument(path)
            wait_for(lambda: all(viewproviders.has_view_provider(self.doc.getObject(n))
                                 for n in expected), timeout=10)
            again = self.doc.getObject(analysis_name)
            self.assertIsInstance(again.ViewObject.Proxy, viewproviders.ViewProviderPcsAnalysis)
            for obj_name, (color, enabled) in expected.items():
                obj = self.doc.getObject(obj_name)
                self.assertIsInstance(obj.ViewObject.Proxy, viewproviders.ViewProviderPcsSet)
                self.assertEqual((obj.Color, obj.Enabled), (color, enabled))
                check_set_style(self, obj)
        finally:
            shutil.rmtree(folder, ignore_errors=True)


class TestHeadlessFileOpens(GuiDocumentTestCase):
    def test_a_reconstructed_file_opens_with_its_part_shown(self):
        """`freecad-pcs reconstruct` saves without the GUI: no view data, and FreeCAD's GUI
        opens every object of such a file hidden. The workbench adopts its PCS objects and
        shows the built part (``PcsShowOnOpen``), its sets hidden."""
        import subprocess

        from freecad_pcs.engine.samples import make_sample
        from freecad_pcs.gui import viewproviders

        repo = os.environ.get("PCS_REPO") or os.path.dirname(os.path.dirname(
            os.path.dirname(os.path.abspath(__file__))))
        py = os.path.join(repo, ".venv", "bin", "python")
        folder = tempfile.mkdtemp(prefix="pcs-gui-headless-")
        try:
            stl = os.path.join(folder, "tee.stl")
            make_sample("tee").mesh.export(stl)
            out = os.path.join(folder, "tee.FCStd")
            done = subprocess.run([py if os.path.exists(py) else "python3", "-m", "freecad_pcs",
                                   "reconstruct", stl, "--out", out, "--seeds", "200"],
                                  cwd=repo, capture_output=True, text=True, timeout=600)
            self.assertEqual(done.returncode, 0, done.stderr[-2000:])
            FreeCAD.closeDocument(self.doc.Name)
            process_events()
            self.doc = FreeCAD.openDocument(out)
            body = [o for o in self.doc.Objects if o.TypeId == "PartDesign::Body"]
            sets = [o for o in self.doc.Objects if getattr(getattr(o, "Proxy", None), "Type",
                                                           None) == "PcsSet"]
            self.assertTrue(body and sets)
            wait_for(lambda: body[0].ViewObject.Visibility, timeout=10)
            self.assertTrue(all(b.ViewObject.Visibility for b in body))
            self.assertTrue(all(b.Tip.ViewObject.Visibility for b in body))
            self.assertFalse(any(s.ViewObject.Visibility for s in sets))
            self.assertTrue(all(viewproviders.has_view_provider(s) for s in sets))
            FreeCADGui.ActiveDocument.ActiveView.viewIsometric()
            FreeCADGui.SendMsgToActiveView("ViewFit")
            process_events()
            FreeCADGui.ActiveDocument.ActiveView.saveImage(
                os.path.join(screenshot_dir(), "headless_file_opened.png"), 800, 600, "White")
        finally:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    unittest.main()
