"""Issue 5 end to end, inside freecadcmd: the real engine on generated parts -> sets ->
features (default selection) -> a valid closed solid whose volume matches the part; reopen;
redesign by a length and by a sketch radius; undo.
"""

import math
import os
import tempfile

import numpy as np

import FreeCAD
from pcs_testing import DocumentTestCase
from test_cad_document import sample_mesh_feature

from freecad_pcs.cad import build, make, objects
from freecad_pcs.cad.transaction import transaction

SEEDS = 300


def analyse_and_build(doc, name, seeds=SEEDS):
    mesh_obj, sample = sample_mesh_feature(doc, name)
    analysis = make.make_analysis(doc, mesh_obj, {"Seeds": seeds})
    sets = make.make_sets(doc, analysis)
    enabled = [s for s in sets if s.Enabled]
    built = build.build_features(doc, enabled, fuse=True)
    doc.recompute()
    return sample, analysis, sets, built


def features(built):
    return {k: v for k, v in built.items() if k != "fused" and v.get("feature") is not None}


class TestPartsEndToEnd(DocumentTestCase):
    def check_part(self, name, rel_tol):
        sample, analysis, sets, built = analyse_and_build(self.doc, name)
        self.assertGreaterEqual(len(sets), len(sample.components))
        feats = features(built)
        self.assertTrue(feats, "no feature was built")
        for sid, entry in feats.items():
            shape = entry["feature"].Shape
            self.assertTrue(shape.isValid(), f"set {sid}")
            self.assertTrue(shape.Solids and shape.isClosed(), f"set {sid} not a closed solid")
        part = built["fused"]
        self.assertIsNotNone(part)
        shape = part.Shape
        self.assertTrue(shape.isValid() and shape.Solids)
        mesh_volume = abs(sample.mesh.volume)
        if rel_tol is not None:
            self.assertAlmostEqual(shape.Volume / mesh_volume, 1.0, delta=rel_tol,
                                   msg=f"{name}: part {shape.Volume:.1f} mesh {mesh_volume:.1f}")
        return sample, analysis, sets, built

    def test_stepped_shaft(self):
        _, _, _, built = self.check_part("stepped_shaft", 0.03)
        kinds = {e["feature"].TypeId for e in features(built).values()}
        self.assertEqual(kinds, {"Part::Extrusion"})
        self.assertEqual(len(features(built)), 3)

    def test_tee(self):
        self.check_part("tee", 0.03)

    def test_airfoil_is_a_loft_reaching_its_caps(self):
        # the loft is extended to the mesh's caps (sweeps._loft_to_caps); before, it ended at
        # the outermost sections and was about 7% short
        sample, _, _, built = self.check_part("airfoil", 0.03)
        kinds = {e["feature"].TypeId for e in features(built).values()}
        self.assertIn("Part::Loft", kinds)
        z = [v.Point.z for v in built["fused"].Shape.Vertexes]
        span = np.ptp(np.asarray(sample.mesh.vertices)[:, 2])
        self.assertAlmostEqual(max(z) - min(z), span, delta=0.02 * span)


class TestRedesignAndReopen(DocumentTestCase):
    def test_reopen_then_redesign_length_and_radius(self):
        sample, analysis, sets, built = analyse_and_build(self.doc, "stepped_shaft")
        colours = {s.Name: s.Color for s in sets}
        path = os.path.join(tempfile.mkdtemp(), "shaft.FCStd")
        self.doc.saveAs(path)
        name, an_name = self.doc.Name, analysis.Name
        FreeCAD.closeDocument(name)
        runs = objects.engine_runs()
        self.doc = FreeCAD.openDocument(path)
        an = self.doc.getObject(an_name)
        self.assertEqual(objects.engine_runs(), runs)  # reopening never recomputes the engine
        self.assertEqual({s.Name: s.Color for s in objects.sets_of(an)}, colours)
        ext = [o for o in self.doc.Objects if o.TypeId == "Part::Extrusion"]
        self.assertEqual(len(ext), 3)
        part = [o for o in self.doc.Objects if o.Label.startswith("PcsPart")][0]
        v0 = part.Shape.Volume
        # the r=6 step: longer by 10 -> volume grows by pi r^2 10 (its far end is free)
        sk_of = {e.Name: e.Base for e in ext}
        radius = {e.Name: [c for c in sk_of[e.Name].Constraints if c.Name == "Radius"][0]
                  .Value for e in ext}
        small = min(ext, key=lambda e: radius[e.Name])
        r = radius[small.Name]
        self.assertAlmostEqual(r, 6.0, delta=0.15)
        small.LengthFwd = small.LengthFwd.Value + 10.0
        self.doc.recompute()
        v1 = part.Shape.Volume
        self.assertAlmostEqual(v1 - v0, math.pi * r * r * 10.0, delta=0.02 * math.pi * r * r * 10)
        # the r=15 step's sketch radius 15 -> 16: its extrusion grows by pi (16^2 - r^2) L
        big = max(ext, key=lambda e: radius[e.Name])
        rb, length = radius[big.Name], big.LengthFwd.Value
        sk_of[big.Name].setDatum("Radius", FreeCAD.Units.Quantity(rb + 1.0,
                                                                  FreeCAD.Units.Length))
        self.doc.recompute()
        v2 = part.Shape.Volume
        expect = math.pi * ((rb + 1.0) ** 2 - rb ** 2) * length
        self.assertAlmostEqual(v2 - v1, expect, delta=0.03 * expect)

    def test_undo_build_restores_document(self):
        mesh_obj, _ = sample_mesh_feature(self.doc, "tee")
        analysis = make.make_analysis(self.doc, mesh_obj, {"Seeds": SEEDS})
        sets = make.make_sets(self.doc, analysis)
        self.doc.recompute()
        before = sorted(o.Name for o in self.doc.Objects)
        self.doc.UndoMode = 1
        with transaction(self.doc, "Build"):
            build.build_features(self.doc, [s for s in sets if s.Enabled], fuse=True)
            self.doc.recompute()
        self.assertGreater(len(self.doc.Objects), len(before))
        self.doc.undo()
        self.assertEqual(sorted(o.Name for o in self.doc.Objects), before)
