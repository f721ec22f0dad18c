"""PcsAnalysis and PcsSet in a document: the real engine, recompute rules, save and reopen,
alternatives, export, deviation, and the headless job.

The engine runs on the generated 'cylinder' sample (r=10, length 100 along +z), once per class
where the test does not need its own run (``make_analysis(..., result=...)`` stores a result
without running the engine).
"""

import csv
import json
import math
import os
import shutil
import tempfile
import time
import unittest

import FreeCAD
import Mesh
import numpy as np
from pcs_testing import DocumentTestCase, with_alternative
from test_cad_build import cylinder_set, stepped_shaft_sets

from freecad_pcs.cad import build, deviation, export, make, objects
from freecad_pcs.cad.transaction import transaction
from freecad_pcs.engine.samples import make_sample

SEEDS = 80


def sample_mesh_feature(doc, name="cylinder"):
    """A Mesh::Feature of an engine sample, made with Mesh.Mesh from the triangles' points."""
    sample = make_sample(name)
    tri = np.asarray(sample.mesh.vertices)[np.asarray(sample.mesh.faces)]
    feature = doc.addObject("Mesh::Feature", "Mesh")
    feature.Mesh = Mesh.Mesh([tuple(map(float, p)) for p in tri.reshape(-1, 3)])
    feature.Label = name
    return feature, sample


class EngineResult:
    """One engine result of the cylinder sample, computed once for the tests that reuse it."""

    _cached = None

    @classmethod
    def get(cls):
        if cls._cached is None:
            doc = FreeCAD.newDocument("PcsEngineOnce")
            try:
                mesh_obj, _ = sample_mesh_feature(doc)
                analysis = make.make_analysis(doc, mesh_obj, {"Seeds": SEEDS})
                cls._cached = objects.result_to_json(analysis.ResultJson)
            finally:
                FreeCAD.closeDocument(doc.Name)
        return cls._cached


class TestAnalysis(DocumentTestCase):
    def test_make_analysis_runs_engine_and_makes_sets(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        runs = objects.engine_runs()
        began = time.perf_counter()
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS, "random_seed": 3})
        took = time.perf_counter() - began
        self.assertEqual(objects.engine_runs(), runs + 1)
        self.assertTrue(objects.is_analysis(analysis))
        self.assertEqual(analysis.TypeId, "App::FeaturePython")
        self.assertIs(analysis.Mesh, mesh_obj)
        self.assertEqual((analysis.Seeds, analysis.RandomSeed), (SEEDS, 3))
        self.assertTrue(analysis.Status.startswith("ok"), analysis.Status)
        self.assertGreaterEqual(analysis.SetCount, 1)
        self.assertEqual(len(analysis.InputHash), 64)
        result = objects.result_of(analysis)
        self.assertEqual(result.params["n_seeds"], SEEDS)
        self.assertEqual(result.params["random_state"], 3)
        self.assertEqual(len(result.sets), analysis.SetCount)
        sets = make.make_sets(self.doc, analysis)
        self.assertEqual(len(sets), analysis.SetCount)
        group = make.sets_group(self.doc, analysis, create=False)
        self.assertEqual(group.Label, "PcsSets")
        self.assertEqual({o.Name for o in group.Group}, {s.Name for s in sets})
        for obj, st in zip(sets, result.sets):
            self.assertTrue(objects.is_set(obj))
            self.assertEqual(obj.TypeId, "Part::FeaturePython")
            self.assertEqual(obj.SetId, st["id"])
            self.assertEqual(obj.SectionCount, len(st["section_ids"]))
            self.assertEqual(len(obj.Shape.Wires), len(st["section_ids"]))
            self.assertRegex(obj.Color, r"^#[0-9a-f]{6}$")
            self.assertIn(obj.Kind, objects.KINDS)
            self.assertIs(obj.Analysis, analysis)
        # sections of the cylinder's main set lie on the cylinder
        pts = np.array([[v.X, v.Y, v.Z] for v in sets[0].Shape.Vertexes])
        radius = np.hypot(pts[:, 0], pts[:, 1])
        self.assertLess(np.median(np.abs(radius - 10.0)), 0.1)
        # whatever kinds the engine gives, building them is safe
        out = build.build_features(self.doc, sets, fuse=True)
        # every enabled set has an entry (built, failed or skipped); disabled ones none
        self.assertEqual(set(out) - {"fused"}, {s.SetId for s in sets if s.Enabled})
        if sets[0].Kind == "extrusion":  # the cylinder, rebuilt as a dimensioned extrusion
            feature = out[sets[0].SetId]["feature"]
            self.assertEqual(feature.TypeId, "Part::Extrusion")
            self.assertEqual(out[sets[0].SetId]["sketches"][0].PcsProfile, "circle")
            self.assertLess(abs(feature.Shape.Volume / (math.pi * 100 * 100) - 1), 0.01)
        print(f"\n    engine on cylinder ({SEEDS} seeds): {took:.2f} s; "
              f"kinds {[s.Kind for s in sets]}", end=" ")

    def test_stored_result_text_is_kept_and_parsed_once(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        text = EngineResult.get()
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS}, result=text + "\n")
        self.assertEqual(analysis.ResultJson, text)  # compact text stored as it came
        doc = objects.result_dict(analysis)
        self.assertEqual(doc, json.loads(text))
        self.assertIs(objects.result_dict(analysis), doc)  # from the cache, not parsed again
        # indented text is stored compact; NaN (which the engine never writes) is refused
        pretty = json.dumps(json.loads(text), indent=1)
        self.assertEqual(objects.result_to_json(pretty), text)
        with self.assertRaises(ValueError):
            objects.result_to_json(
                text.replace('"gauss_fit_error":', '"gauss_fit_error":NaN,"x":', 1))

    def test_recompute_reruns_only_on_changed_input(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS},
                                      result=EngineResult.get())
        runs = objects.engine_runs()
        self.doc.recompute()
        analysis.touch()
        self.doc.recompute()
        self.assertEqual(objects.engine_runs(), runs)
        text = analysis.ResultJson
        analysis.Seeds = 60
        self.doc.recompute()
        self.assertEqual(objects.engine_runs(), runs + 1)
        self.assertNotEqual(analysis.ResultJson, text)
        self.assertEqual(objects.result_dict(analysis)["params"]["n_seeds"], 60)
        self.doc.recompute()
        self.assertEqual(objects.engine_runs(), runs + 1)

    def test_stored_result_is_not_rerun(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        runs = objects.engine_runs()
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS},
                                      result=EngineResult.get())
        self.doc.recompute()
        self.assertEqual(objects.engine_runs(), runs)
        self.assertEqual(analysis.ResultJson, EngineResult.get())

    def test_bad_parameters(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        with self.assertRaises(ValueError):
            make.make_analysis(self.doc, mesh_obj, {"Seedz": 10})
        with self.assertRaises(ValueError):
            make.make_analysis(self.doc, mesh_obj, {"Seeds": 0})
        with self.assertRaises(ValueError):
            make.make_analysis(self.doc, mesh_obj, {"MinSetPercent": 150})
        self.assertEqual([o.Name for o in self.doc.Objects], [mesh_obj.Name])

    def test_smallest_set_percent_reaches_the_engine(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS},
                                      result=EngineResult.get())
        self.assertEqual(analysis.MinSetPercent, 2.5)
        self.assertAlmostEqual(objects.analysis_params(analysis).min_set_share, 0.025)
        key = objects.input_key(analysis)
        analysis.MinSetPercent = 1.0
        self.assertAlmostEqual(objects.analysis_params(analysis).min_set_share, 0.01)
        self.assertNotEqual(objects.input_key(analysis), key)  # the engine must run again
        analysis.MinSetPercent = 2.5
        self.assertEqual(objects.input_key(analysis), key)
        self.assertEqual(objects.normalise_params({"min_set_percent": "1.5"}),
                         {"MinSetPercent": 1.5})

    def test_alternative_clustering(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        alt = with_alternative(EngineResult.get())
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS}, result=alt)
        best = make.make_sets(self.doc, analysis)
        text = analysis.ResultJson
        index = len(alt["alternatives"]) - 1
        sets = make.apply_alternative(analysis, index)
        self.assertEqual(len(sets), 1)
        self.assertEqual(analysis.Alternative, index)
        self.assertEqual(analysis.SetCount, 1)
        self.assertEqual(analysis.ResultJson, text)  # the engine's result is kept
        n_kept = sum(1 for s in alt["sections"] if not s["outlier"])
        self.assertEqual(sets[0].SectionCount, n_kept)
        self.assertEqual(objects.sets_of(analysis), sets)
        back = make.apply_alternative(analysis, -1)
        self.assertEqual(len(back), len(best))
        self.assertEqual(analysis.Alternative, -1)
        with self.assertRaises(ValueError):
            make.apply_alternative(analysis, index + 5)
        self.assertEqual(len(objects.sets_of(analysis)), len(best))


class TestMeshArrays(DocumentTestCase):
    """``objects.mesh_arrays`` reads a mesh through FreeCAD's binary PLY writer and trimesh's
    reader: the same arrays as ``Mesh.Topology``, and ``Topology`` itself where the writer
    would round."""

    @staticmethod
    def _topology(mesh):
        points, facets = mesh.Topology
        return (np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64).reshape(-1, 3),
                np.array(facets, dtype=np.int64).reshape(-1, 3))

    def _feature(self, mesh):
        obj = self.doc.addObject("Mesh::Feature", "M")
        obj.Mesh = mesh
        return obj

    def test_same_arrays_as_topology(self):
        sample = make_sample("tee", noise=0.002)
        mesh = Mesh.Mesh()
        mesh.addFacets([[list(map(float, sample.mesh.vertices[i])) for i in tri]
                        for tri in sample.mesh.faces])
        for m in (mesh, Mesh.createSphere(3.7, 40), Mesh.createBox(1e-3, 2e3, 0.5)):
            obj = self._feature(m)
            fast = objects._arrays_by_ply(obj.Mesh)
            self.assertIsNotNone(fast)
            got = objects.mesh_arrays(obj)
            want = self._topology(obj.Mesh)
            self.assertGreater(len(want[1]), 10)
            for a, b in zip(got, want):
                self.assertEqual(a.dtype, b.dtype)
                np.testing.assert_array_equal(a, b)

    def test_placed_or_empty_mesh_read_through_topology(self):
        m = Mesh.createBox(1, 2, 3)
        m.Placement = FreeCAD.Placement(FreeCAD.Vector(0.1, 0.2, 0.3),
                                        FreeCAD.Rotation(10, 20, 30))
        obj = self._feature(m)
        self.assertIsNone(objects._arrays_by_ply(obj.Mesh))  # the writer would round it
        got = objects.mesh_arrays(obj)
        want = self._topology(obj.Mesh)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        empty = objects.mesh_arrays(self._feature(Mesh.Mesh()))
        self.assertEqual(empty[0].shape, (0, 3))
        self.assertEqual(empty[1].shape, (0, 3))


class TestSaveReopen(DocumentTestCase):
    def setUp(self):
        super().setUp()
        self.tmp = tempfile.mkdtemp(prefix="pcs-fcstd-")

    def tearDown(self):
        super().tearDown()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def test_save_close_reopen(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS, "Neighbors": 9},
                                      result=EngineResult.get())
        sets = make.make_sets(self.doc, analysis)
        sets[0].Color = "#123456"
        sets[0].Enabled = False
        sets[0].Material = "removed"
        hand = make.make_set(self.doc, cylinder_set(7))
        out = build.build_features(self.doc, [hand], fuse=False)
        self.doc.recompute()
        names = sorted(o.Name for o in self.doc.Objects)
        volume = out[7]["feature"].Shape.Volume
        n_wires = len(sets[0].Shape.Wires)
        result_text = analysis.ResultJson
        path = os.path.join(self.tmp, "part.FCStd")
        keep = {"analysis": analysis.Name, "set0": sets[0].Name, "mesh": mesh_obj.Name,
                "ext": out[7]["feature"].Name, "sketch": out[7]["sketches"][0].Name}
        n_sets = len(sets)
        self.doc.saveAs(path)
        FreeCAD.closeDocument(self.doc.Name)
        runs = objects.engine_runs()

        self.doc = FreeCAD.openDocument(path)
        doc = self.doc
        self.assertEqual(sorted(o.Name for o in doc.Objects), names)
        analysis = doc.getObject(keep["analysis"])
        self.assertIsInstance(analysis.Proxy, objects.PcsAnalysis)
        self.assertEqual(analysis.Proxy.Type, "PcsAnalysis")
        self.assertEqual(analysis.ResultJson, result_text)
        self.assertEqual((analysis.Seeds, analysis.Neighbors), (SEEDS, 9))
        self.assertEqual(analysis.Mesh.Name, keep["mesh"])
        self.assertIn("ReadOnly", analysis.getEditorMode("Status"))
        set0 = doc.getObject(keep["set0"])
        self.assertIsInstance(set0.Proxy, objects.PcsSet)
        self.assertEqual(set0.Color, "#123456")
        self.assertFalse(set0.Enabled)
        self.assertEqual(set0.Material, "removed")
        self.assertEqual(len(set0.Shape.Wires), n_wires)  # the saved shape, no recompute
        # the proxies work: recomputing everything does not rerun the engine
        for obj in doc.Objects:
            obj.touch()
        doc.recompute()
        self.assertEqual(objects.engine_runs(), runs)
        self.assertEqual(len(set0.Shape.Wires), n_wires)
        self.assertEqual(analysis.ResultJson, result_text)
        self.assertEqual(len(objects.sets_of(analysis)), n_sets)
        # the restored sketch is still a redesign handle
        ext = doc.getObject(keep["ext"])
        self.assertAlmostEqual(ext.Shape.Volume, volume, places=6)
        sketch = doc.getObject(keep["sketch"])
        sketch.setDatum("Radius", 5.0)
        doc.recompute()
        self.assertAlmostEqual(ext.Shape.Volume, math.pi * 25 * 100, places=6)
        # changing an input after reopening does rerun
        analysis.Seeds = SEEDS + 1
        doc.recompute()
        self.assertEqual(objects.engine_runs(), runs + 1)

    def test_upgrade_adds_missing_properties(self):
        analysis = make.make_analysis(self.doc, sample_mesh_feature(self.doc)[0], {},
                                      result=EngineResult.get())
        analysis.removeProperty("MaxEdge")
        name = analysis.Name
        path = os.path.join(self.tmp, "old.FCStd")
        self.doc.saveAs(path)
        FreeCAD.closeDocument(self.doc.Name)
        self.doc = FreeCAD.openDocument(path)
        analysis = self.doc.getObject(name)
        self.assertIn("MaxEdge", analysis.PropertiesList)
        self.assertEqual(analysis.MaxEdge, 0.0)


class TestExportAndDeviation(DocumentTestCase):
    def setUp(self):
        super().setUp()
        self.tmp = tempfile.mkdtemp(prefix="pcs-export-")

    def tearDown(self):
        super().tearDown()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def test_export_csv_and_json(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        analysis = make.make_analysis(self.doc, mesh_obj, {}, result=EngineResult.get())
        result = objects.result_dict(analysis)
        n_sections = sum(len(s["section_ids"]) for s in result["sets"])
        path = os.path.join(self.tmp, "sections.csv")
        rows = export.export_csv(path, analysis, n_points=40)
        self.assertEqual(rows, 40 * n_sections)
        with open(path, newline="") as fh:
            table = list(csv.reader(fh))
        self.assertEqual(table[0], ["set_id", "section_id", "point_index", "x", "y", "z"])
        self.assertEqual(len(table), rows + 1)
        doc = export.export_json(os.path.join(self.tmp, "sections.json"), analysis, n_points=40)
        with open(os.path.join(self.tmp, "sections.json")) as fh:
            self.assertEqual(json.load(fh), json.loads(json.dumps(doc)))
        first = doc["sets"][0]["sections"]
        self.assertEqual(len(first[0]["points"]), 40)
        # aligned: consecutive closed sections start near each other (cylinder: same angle)
        closed = [np.array(s["points"]) for s in first if s["closed"]]
        for a, b in zip(closed, closed[1:]):
            start_gap = np.linalg.norm((a[0] - b[0])[:2])
            self.assertLess(start_gap, 2.5, "start points not aligned")

    def test_deviation_of_cylinder(self):
        mesh_obj, sample = sample_mesh_feature(self.doc)
        out = build.build_features(self.doc, [cylinder_set(r=10.0, length=100.0)])
        shape = out[0]["feature"].Shape
        dev = deviation.mesh_deviation(mesh_obj, shape)
        n = len(sample.mesh.vertices)
        self.assertEqual(dev.n_points, n)
        self.assertEqual(len(dev.distances), n)
        self.assertLess(dev.max, 0.05)  # vertices lie on the analytic surface
        exact = deviation.mesh_deviation(mesh_obj, shape, method="exact", max_points=300)
        self.assertEqual(len(exact.distances), 300)
        tess = dev.per_point()[exact.indices]
        np.testing.assert_allclose(tess, exact.distances, atol=0.02)
        # a cylinder 1 mm too thick is 1 mm off everywhere on the lateral surface
        fat = build.build_features(self.doc, [cylinder_set(1, r=11.0, length=100.0)])
        dev = deviation.mesh_deviation(mesh_obj, fat[1]["feature"].Shape)
        lateral = np.abs(np.hypot(*np.asarray(sample.mesh.vertices)[:, :2].T) - 10) < 1e-6
        inner = lateral & (np.asarray(sample.mesh.vertices)[:, 2] > 1) & (
            np.asarray(sample.mesh.vertices)[:, 2] < 99)
        np.testing.assert_allclose(dev.per_point()[inner], 1.0, atol=0.02)
        colors = deviation.deviation_colors(dev.per_point())
        self.assertEqual(colors.shape, (n, 3))
        # the coloured copy the Deviation command shows, made without the GUI
        obj = deviation.make_deviation_mesh(self.doc, mesh_obj, dev)
        self.assertEqual(obj.Mesh.CountPoints, mesh_obj.Mesh.CountPoints)
        self.assertEqual(len(obj.VertexColors), obj.Mesh.CountPoints)
        self.assertEqual(len(obj.Distances), obj.Mesh.CountPoints)
        self.assertAlmostEqual(obj.DeviationRMS, dev.rms)
        self.assertAlmostEqual(obj.DeviationMax, dev.max)
        far = int(np.argmax(dev.per_point()))
        self.assertAlmostEqual(obj.Distances[far], dev.max, places=6)
        red = obj.VertexColors[far]  # the farthest point is the colour scale's red
        self.assertGreater(red[0], 0.85)
        self.assertLess(max(red[1], red[2]), 0.15)


class TestMakeHooksAndTransactions(DocumentTestCase):
    def test_view_hook_sees_every_created_object(self):
        seen = []
        make.add_view_hook(seen.append)
        try:
            mesh_obj, _ = sample_mesh_feature(self.doc)
            analysis = make.make_analysis(self.doc, mesh_obj, {}, result=EngineResult.get())
            sets = make.make_sets(self.doc, analysis)
        finally:
            make.remove_view_hook(seen.append)
        self.assertEqual([o.Name for o in seen], [o.Name for o in [analysis, *sets]])
        make.make_set(self.doc, {"id": 9, "kind": "extrusion", "params": {}})
        self.assertEqual(len(seen), 1 + len(sets))  # removed: not called any more

    def test_failing_view_hook_does_not_undo_the_object(self):
        def broken(obj):
            raise RuntimeError("no view")
        make.add_view_hook(broken)
        try:
            s = make.make_set(self.doc, {"id": 1, "kind": "extrusion", "params": {}})
        finally:
            make.remove_view_hook(broken)
        self.assertIn(s.Name, [o.Name for o in self.doc.Objects])

    def test_model_given_with_result_is_kept(self):
        mesh_obj, _ = sample_mesh_feature(self.doc)
        marker = object()
        analysis = make.make_analysis(self.doc, mesh_obj, {}, result=EngineResult.get(),
                                      model=marker)
        self.assertIs(objects.working_model(analysis), marker)
        analysis.Seeds = analysis.Seeds + 1  # other inputs: the kept model no longer applies
        self.assertIsNot(objects.working_model(analysis), marker)

    def test_empty_transaction_leaves_no_pending_name(self):
        from freecad_pcs.cad.transaction import transaction

        if not hasattr(FreeCAD, "getActiveTransaction"):
            self.fail("FreeCAD.getActiveTransaction missing: the close cannot work")
        self.doc.UndoMode = 1
        with transaction(self.doc, "Nothing"):
            pass
        active = FreeCAD.getActiveTransaction()
        self.assertFalse(active and active[0] == "Nothing", active)
        with transaction(self.doc, "Box"):
            self.doc.addObject("Part::Box", "Box")
        self.assertEqual(self.doc.UndoNames[:1], ["Box"])

    def test_deviation_speed_10k_points(self):
        out = build.build_features(self.doc, stepped_shaft_sets(hole=True), fuse=True)
        shape = out["fused"].Shape
        # 10k scan-like points: on the part's surface, with 0.1 mm noise
        v, f = deviation.shape_triangles(shape, 0.01)
        tri = v[f]
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        rng = np.random.default_rng(0)
        pick = rng.choice(len(tri), size=10000, p=area / area.sum())
        w = rng.dirichlet((1, 1, 1), size=10000)
        pts = np.einsum("nk,nkd->nd", w, tri[pick]) + rng.normal(0, 0.1, (10000, 3))
        began = time.perf_counter()
        dev = deviation.mesh_deviation(pts, shape)
        took = time.perf_counter() - began
        self.assertEqual(len(dev.distances), 10000)
        self.assertLess(took, 3.0)
        self.assertLess(dev.rms, 0.2)
        exact = deviation.mesh_deviation(pts, shape, method="exact", max_points=300)
        # the tessellation (chord tolerance 1e-3 of the size) is the only difference
        tol = 1e-3 * shape.BoundBox.DiagonalLength
        np.testing.assert_allclose(dev.per_point()[exact.indices], exact.distances,
                                   atol=1.2 * tol)
        # points anywhere, far ones included
        far = rng.uniform([-30, -30, -20], [30, 30, 110], size=(1000, 3))
        d_far = deviation.mesh_deviation(far, shape)
        e_far = deviation.mesh_deviation(far, shape, method="exact", max_points=200)
        np.testing.assert_allclose(d_far.per_point()[e_far.indices], e_far.distances,
                                   atol=1.2 * tol)
        print(f"\n    deviation of 10k points: {took:.2f} s (exact: "
              f"{1000 * exact.seconds / 300:.1f} ms a point)", end=" ")


class TestTransactionWithSets(DocumentTestCase):
    def test_undo_make_sets(self):
        self.doc.UndoMode = 1
        mesh_obj, _ = sample_mesh_feature(self.doc)
        analysis = make.make_analysis(self.doc, mesh_obj, {}, result=EngineResult.get())
        self.doc.recompute()
        self.doc.clearUndos()
        before = [o.Name for o in self.doc.Objects]
        with transaction(self.doc, "Make sets"):
            make.make_sets(self.doc, analysis)
        self.assertGreater(len(self.doc.Objects), len(before))
        self.doc.undo()
        self.assertEqual([o.Name for o in self.doc.Objects], before)


class TestHeadless(unittest.TestCase):
    """The reconstruct job, in this process (FreeCAD is imported) and in a freecadcmd child."""

    def setUp(self):
        self.tmp = tempfile.mkdtemp(prefix="pcs-headless-test-")
        self.stl = os.path.join(self.tmp, "cylinder.stl")
        make_sample("cylinder").mesh.export(self.stl)

    def tearDown(self):
        shutil.rmtree(self.tmp, ignore_errors=True)

    def test_reconstruct_in_process(self):
        from freecad_pcs import headless

        out = os.path.join(self.tmp, "part.FCStd")
        report = os.path.join(self.tmp, "report.json")
        docs = set(FreeCAD.listDocuments())
        code = headless.run_reconstruct(self.stl, out, step=os.path.join(self.tmp, "p.step"),
                                        report=report, seeds=SEEDS)
        self.assertEqual(code, 0)
        self.assertTrue(os.path.isfile(out))
        self.assertEqual(set(FreeCAD.listDocuments()), docs)  # its document was closed
        with open(report) as fh:
            rep = json.load(fh)
        self.assertEqual(rep["params"]["n_seeds"], SEEDS)
        self.assertGreaterEqual(len(rep["sets"]), 1)
        for key in ("id", "kind", "material", "n_sections", "params"):
            self.assertIn(key, rep["sets"][0])
        self.assertIn("total", rep["timings"])
        self.assertGreaterEqual(rep["timings"]["report"], 0.0)  # the report's own making
        doc = FreeCAD.openDocument(out)
        try:
            self.assertTrue([o for o in doc.Objects if objects.is_analysis(o)])
        finally:
            FreeCAD.closeDocument(doc.Name)

    def test_bad_input_exit_codes(self):
        from freecad_pcs import headless

        code = headless.run_reconstruct(os.path.join(self.tmp, "missing.stl"),
                                        os.path.join(self.tmp, "x.FCStd"))
        self.assertEqual(code, 2)
        code = headless.run_reconstruct(self.stl, os.path.join(self.tmp, "no", "x.FCStd"))
        self.assertEqual(code, 2)

    def test_reconstruct_in_freecadcmd_child(self):
        from freecad_pcs import headless

        out = os.path.join(self.tmp, "child.FCStd")
        job = {"task": "reconstruct", "mesh": self.stl, "out": out, "step": None,
               "report": os.path.join(self.tmp, "child.json"), "seeds": 40, "random_seed": 0}
        began = time.perf_counter()
        outcome = headless.run_job_in_freecadcmd(job)
        self.assertEqual(outcome["exit"], 0, outcome.get("error"))
        self.assertTrue(os.path.isfile(out))
        self.assertEqual(outcome["report"]["params"]["n_seeds"], 40)
        bad = headless.run_job_in_freecadcmd({**job, "mesh": self.stl + ".missing"})
        self.assertEqual(bad["exit"], 2)
        self.assertIn("not found", bad["error"])
        print(f"\n    freecadcmd child jobs: {time.perf_counter() - began:.1f} s", end=" ")

    def test_mesh_read_early_is_the_mesh_read_by_the_job(self):
        # a prestarted freecadcmd reads the job's mesh and its arrays while the engine runs;
        # the job takes them only while the file is unchanged, and they are what it reads
        import shutil

        from freecad_pcs import headless
        from freecad_pcs.cad import objects

        path = os.path.join(self.tmp, "early_copy.stl")
        shutil.copyfile(self.stl, path)
        headless.preload_mesh(path)
        mesh, arrays, side = headless._take_preloaded(path)
        self.assertIsNotNone(mesh)
        self.assertTrue(side.holds(*arrays, 1_000_000, 20_000))
        doc = FreeCAD.newDocument("PcsPreload")
        try:
            feat = doc.addObject("Mesh::Feature", "Mesh")
            feat.Mesh = mesh
            v, f = objects.mesh_arrays(feat)
            self.assertTrue(np.array_equal(arrays[0], v) and np.array_equal(arrays[1], f))
            self.assertEqual(len(f), Mesh.Mesh(path).CountFacets)
            # the agreement with the mesh's half made early: the same figures as without
            import Part

            bb = mesh.BoundBox
            part = Part.makeBox(0.8 * bb.XLength, 0.8 * bb.YLength, 0.8 * bb.ZLength,
                                FreeCAD.Vector(bb.XMin + 0.1 * bb.XLength,
                                               bb.YMin + 0.1 * bb.YLength,
                                               bb.ZMin + 0.1 * bb.ZLength))
            early, _ = headless._agreement(feat, part, arrays, side)
            plain, _ = headless._agreement(feat, part)
            early.pop("seconds")
            plain.pop("seconds")
            self.assertEqual(early, plain)
            self.assertGreater(len(plain["unexplained_faces"]), 0)
        finally:
            FreeCAD.closeDocument(doc.Name)
        self.assertEqual(headless._take_preloaded(path), (None, None, None))  # taken once
        headless.preload_mesh(path)
        with open(path, "ab") as fh:  # changed since: read again by the job
            fh.write(b" ")
        os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))
        self.assertEqual(headless._take_preloaded(path), (None, None, None))
        headless.preload_mesh(os.path.join(self.tmp, "missing.stl"))  # nothing, no error
        self.assertEqual(headless._PRELOADED, {})

    def test_reconstruct_in_a_freecadcmd_started_early(self):
        from freecad_pcs import headless

        out = os.path.join(self.tmp, "early.FCStd")
        job = {"task": "reconstruct", "mesh": self.stl, "out": out, "step": None,
               "report": os.path.join(self.tmp, "early.json"), "seeds": 40, "random_seed": 0}
        pre = headless._prestart(self.stl)  # reads the mesh while "the engine runs"
        self.assertIsNotNone(pre)
        time.sleep(0.5)  # it is loading FreeCAD and waiting for its job
        self.assertIsNone(pre.proc.poll())
        outcome = headless.run_job_in_freecadcmd(job, pre)
        self.assertEqual(outcome["exit"], 0, outcome.get("error"))
        self.assertTrue(os.path.isfile(out))
        self.assertFalse(os.path.exists(pre.tmp))
        # no job after all (the engine failed): it is ended and leaves nothing behind
        unused = headless._prestart(self.stl)
        unused.discard()
        self.assertIsNotNone(unused.proc.returncode)
        self.assertFalse(os.path.exists(unused.tmp))
