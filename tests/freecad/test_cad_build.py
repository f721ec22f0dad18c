"""Builders on hand-made sets: every kind gives a valid closed solid of the analytic volume.

The sets are written by hand in the layout of ``docs/result-schema.md`` (the engine's sweeps
stage fills the same keys), so these tests pin the contract between engine and CAD layer. Also
here: the fused part, redesign by editing a dimension, undo, and the transaction helper.
"""

import math
import time

import FreeCAD
import numpy as np
import Part
from pcs_testing import DocumentTestCase

from freecad_pcs.cad import build, make, objects
from freecad_pcs.cad.transaction import transaction

# -- hand-made set data (docs/result-schema.md) ---------------------------------------------


def plane(origin=(0, 0, 0), normal=(0, 0, 1), xdir=(1, 0, 0)):
    return {"origin": list(map(float, origin)), "normal": list(map(float, normal)),
            "xdir": list(map(float, xdir))}


def circle_points(r, center=(0.0, 0.0), n=64):
    t = np.arange(n) * 2 * np.pi / n
    return np.column_stack([center[0] + r * np.cos(t), center[1] + r * np.sin(t)]).tolist()


def circle_profile(pl, r, center=(0.0, 0.0)):
    return {"plane": pl, "closed": True, "points2d": circle_points(r, center),
            "bspline": None,
            "primitive": {"type": "circle", "center2d": list(center), "radius": float(r),
                          "fit_error": 0.0}}


def rectangle_profile(pl, width, height, corner=(0.0, 0.0)):
    x0, y0 = corner
    c = [(x0, y0), (x0 + width, y0), (x0 + width, y0 + height), (x0, y0 + height)]
    segs = [{"type": "line", "start": list(c[i]), "end": list(c[(i + 1) % 4])} for i in range(4)]
    return {"plane": pl, "closed": True, "points2d": [list(p) for p in c],
            "primitive": {"type": "polygon", "segments": segs, "name": "rectangle",
                          "width": float(width), "height": float(height), "fit_error": 0.0}}


def slot_profile(pl, length, r):
    """Two half circles of radius r whose centres are ``length`` apart, joined by lines."""
    h = length / 2.0
    segs = [
        {"type": "line", "start": [-h, -r], "end": [h, -r]},
        {"type": "arc", "start": [h, -r], "end": [h, r], "center": [h, 0.0], "radius": r,
         "ccw": True},
        {"type": "line", "start": [h, r], "end": [-h, r]},
        {"type": "arc", "start": [-h, r], "end": [-h, -r], "center": [-h, 0.0], "radius": r,
         "ccw": True},
    ]
    return {"plane": pl, "closed": True, "points2d": [],
            "primitive": {"type": "polygon", "segments": segs, "name": "slot",
                          "fit_error": 0.0}}


def ellipse_points(a, b, n=72):
    t = np.arange(n) * 2 * np.pi / n
    return np.column_stack([a * np.cos(t), b * np.sin(t)]).tolist()


def bspline_profile(pl, points2d, with_poles=False):
    prof = {"plane": pl, "closed": True, "points2d": points2d, "primitive": None,
            "bspline": None}
    if with_poles:  # the OCC form the engine writes: distinct knots + multiplicities
        c = Part.BSplineCurve()
        c.interpolate(Points=[FreeCAD.Vector(u, v, 0) for u, v in points2d], PeriodicFlag=True)
        prof["bspline"] = {"degree": c.Degree, "poles2d": [[p.x, p.y] for p in c.getPoles()],
                           "knots": list(c.getKnots()), "mults": list(c.getMultiplicities()),
                           "periodic": bool(c.isPeriodic()), "fit_error": 0.0}
    return prof


def extrusion_set(sid, profile, direction, length, material="added"):
    return {"id": sid, "kind": "extrusion", "material": material,
            "params": {"direction": list(direction), "start": profile["plane"]["origin"],
                       "length": float(length), "profile": profile}}


def cylinder_set(sid=0, r=10.0, length=100.0, z0=0.0, material="added"):
    return extrusion_set(sid, circle_profile(plane((0, 0, z0)), r), (0, 0, 1), length, material)


def torus_arc_set(sid=0, big_r=30.0, r=5.0, angle=90.0):
    # the profile plane holds the z axis: sketch x = model x, sketch y = model z
    pl = plane((0, 0, 0), (0, -1, 0), (1, 0, 0))
    return {"id": sid, "kind": "revolve", "material": "added",
            "params": {"axis_point": [0, 0, 0], "axis_direction": [0, 0, 1], "start_angle": 0.0,
                       "angle": angle, "profile": circle_profile(pl, r, (big_r, 0.0))}}


def helix_set(sid=0, big_r=10.0, r=2.0, pitch=10.0, turns=2.0, handedness="right"):
    sign = 1.0 if handedness == "right" else -1.0
    tangent = np.array([0.0, sign * big_r, pitch / (2 * np.pi)])
    tangent /= np.linalg.norm(tangent)
    pl = plane((big_r, 0, 0), tangent, (1, 0, 0))
    return {"id": sid, "kind": "helical", "material": "added",
            "params": {"axis_point": [0, 0, 0], "axis_direction": [0, 0, 1], "radius": big_r,
                       "pitch": pitch, "turns": turns, "handedness": handedness,
                       "start": [big_r, 0, 0], "profile": circle_profile(pl, r)}}


def loft_set(sid=0, radii=(10.0, 7.5, 5.0), height=50.0):
    zs = np.linspace(0.0, height, len(radii))
    return {"id": sid, "kind": "loft", "material": "added",
            "params": {"profiles": [circle_profile(plane((0, 0, z)), r)
                                    for z, r in zip(zs, radii)], "ruled": False}}


def arc_sweep_set(sid=0, bend=50.0, r=3.0, n=25):
    t = np.linspace(0.0, np.pi / 2, n)
    path = np.column_stack([bend * (1 - np.cos(t)), np.zeros(n), bend * np.sin(t)])
    pl = plane(path[0], (0, 0, 1), (1, 0, 0))
    return {"id": sid, "kind": "sweep", "material": "added",
            "params": {"path": path.tolist(), "profile": circle_profile(pl, r)}}


def stepped_shaft_sets(hole=False):
    sets = [cylinder_set(0, 10.0, 40.0, 0.0), cylinder_set(1, 15.0, 20.0, 40.0),
            cylinder_set(2, 8.0, 30.0, 60.0)]
    if hole:
        sets.append(cylinder_set(3, 3.0, 90.0, 0.0, material="removed"))
    return sets


# -- checks ---------------------------------------------------------------------------------


class BuildCase(DocumentTestCase):
    def assertClosedSolid(self, shape, volume, rel=0.01):
        self.assertFalse(shape.isNull())
        self.assertTrue(shape.isValid())
        self.assertEqual(len(shape.Solids), 1, shape.ShapeType)
        solid = shape.Solids[0]
        self.assertTrue(all(sh.isClosed() for sh in solid.Shells))
        self.assertGreater(solid.Volume, 0.0)
        self.assertLess(abs(solid.Volume - volume) / volume, rel,
                        f"volume {solid.Volume:.6g}, expected {volume:.6g}")

    def build_one(self, st, **kw):
        out = build.build_features(self.doc, [st], **kw)
        entry = out[st["id"]]
        self.assertIsNone(entry["error"])
        self.assertIsNotNone(entry["feature"])
        return entry


# -- one test per kind ----------------------------------------------------------------------


class TestKinds(BuildCase):
    def test_cylinder_extrusion(self):
        entry = self.build_one(cylinder_set(r=10.0, length=100.0))
        ext, (sk,) = entry["feature"], entry["sketches"]
        self.assertEqual(ext.TypeId, "Part::Extrusion")
        self.assertIs(ext.Base, sk)
        self.assertEqual(ext.DirMode, "Custom")
        self.assertAlmostEqual(ext.LengthFwd.Value, 100.0)
        self.assertTrue(ext.Solid)
        self.assertEqual(sk.TypeId, "Sketcher::SketchObject")
        self.assertEqual(sk.PcsProfile, "circle")
        names = [c.Name for c in sk.Constraints]
        self.assertIn("Radius", names)
        self.assertEqual(sk.solve(), 0)
        self.assertClosedSolid(ext.Shape, math.pi * 100 * 100)
        grp = entry["group"]
        self.assertEqual(grp.Name, "Features_set0")
        self.assertEqual(grp.PcsSetId, 0)
        self.assertEqual({o.Name for o in grp.Group}, {sk.Name, ext.Name})

    def test_offset_circle_centre_is_fixed(self):
        prof = circle_profile(plane((5, -3, 2)), 4.0, center=(-2.5, 1.5))
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 10.0))
        sk = entry["sketches"][0]
        self.assertEqual(sk.PcsProfile, "circle")
        names = {c.Name for c in sk.Constraints}
        self.assertTrue({"Radius", "CenterX", "CenterY"} <= names, names)
        centre = sk.Placement.multVec(sk.Geometry[0].Center)
        self.assertLess((centre - FreeCAD.Vector(2.5, -1.5, 2)).Length, 1e-9)
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 16 * 10)

    def test_rectangle_extrusion(self):
        # profile in the y-z plane, extruded along x
        prof = rectangle_profile(plane((0, 0, 0), (1, 0, 0), (0, 1, 0)), 20.0, 30.0, (-10, -15))
        entry = self.build_one(extrusion_set(0, prof, (1, 0, 0), 50.0))
        sk = entry["sketches"][0]
        self.assertEqual(sk.PcsProfile, "rectangle")
        kinds = [c.Type for c in sk.Constraints]
        self.assertEqual(kinds.count("Coincident"), 4)
        self.assertEqual(kinds.count("Horizontal"), 2)
        self.assertEqual(kinds.count("Vertical"), 2)
        names = {c.Name for c in sk.Constraints}
        self.assertTrue({"Width", "Height"} <= names, names)
        self.assertClosedSolid(entry["feature"].Shape, 20 * 30 * 50)
        bb = entry["feature"].Shape.BoundBox
        self.assertAlmostEqual(bb.XLength, 50.0, places=6)
        self.assertAlmostEqual(bb.YMin, -10.0, places=6)
        self.assertAlmostEqual(bb.ZMax, 15.0, places=6)

    def test_turned_rectangle(self):
        a = math.radians(30)
        c, s = math.cos(a), math.sin(a)
        w, h = 12.0, 5.0
        corners = [(0, 0), (w * c, w * s), (w * c - h * s, w * s + h * c), (-h * s, h * c)]
        segs = [{"type": "line", "start": list(corners[i]), "end": list(corners[(i + 1) % 4])}
                for i in range(4)]
        prof = {"plane": plane(), "closed": True, "points2d": [list(p) for p in corners],
                "primitive": {"type": "polygon", "segments": segs, "name": "rectangle",
                              "width": w, "height": h}}
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 10.0))
        sk = entry["sketches"][0]
        self.assertEqual(sk.PcsProfile, "rectangle")
        self.assertEqual([c.Type for c in sk.Constraints].count("Perpendicular"), 3)
        self.assertClosedSolid(entry["feature"].Shape, w * h * 10)

    def test_slot_lines_and_arcs(self):
        entry = self.build_one(extrusion_set(0, slot_profile(plane(), 40.0, 5.0), (0, 0, 1),
                                             10.0))
        sk = entry["sketches"][0]
        self.assertEqual(sk.PcsProfile, "slot")
        kinds = [c.Type for c in sk.Constraints]
        self.assertEqual(kinds.count("Tangent"), 4)  # smooth line-arc joins
        # the two ends share one radius (Radius, the other end Equal to it; with both sides
        # horizontal that Equal is redundant and left out): Radius drives the slot's width
        self.assertIn("Radius", {c.Name for c in sk.Constraints})
        self.assertEqual(kinds.count("Radius"), 1)
        self.assertClosedSolid(entry["feature"].Shape, (40 * 10 + math.pi * 25) * 10)
        sk.setDatum("Radius", 6.0)
        self.doc.recompute()
        self.assertClosedSolid(entry["feature"].Shape, (40 * 12 + math.pi * 36) * 10, 1e-6)

    def test_clockwise_arcs(self):
        prof = slot_profile(plane(), 40.0, 5.0)
        segs = prof["primitive"]["segments"]
        reversed_segs = []
        for s in reversed(segs):
            r = {**s, "start": s["end"], "end": s["start"]}
            if s["type"] == "arc":
                r["ccw"] = False
            reversed_segs.append(r)
        prof["primitive"]["segments"] = reversed_segs
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 10.0))
        self.assertEqual(entry["sketches"][0].PcsProfile, "slot")
        self.assertClosedSolid(entry["feature"].Shape, (40 * 10 + math.pi * 25) * 10)

    def test_revolve_torus_arc(self):
        entry = self.build_one(torus_arc_set(big_r=30.0, r=5.0, angle=90.0))
        rev = entry["feature"]
        self.assertEqual(rev.TypeId, "Part::Revolution")
        self.assertAlmostEqual(rev.Angle, 90.0)
        self.assertClosedSolid(rev.Shape, math.pi * 25 * 30 * math.pi / 2)
        bb = rev.Shape.BoundBox  # +90 degrees about +z: from +x to +y
        self.assertGreater(bb.YMax, 30.0)
        self.assertGreater(bb.XMin, -1e-6)

    def test_full_revolve_torus(self):
        entry = self.build_one(torus_arc_set(big_r=30.0, r=5.0, angle=360.0))
        self.assertClosedSolid(entry["feature"].Shape, 2 * math.pi ** 2 * 30 * 25)

    def test_helix_sweep(self):
        big_r, r, pitch, turns = 10.0, 2.0, 10.0, 2.0
        entry = self.build_one(helix_set(big_r=big_r, r=r, pitch=pitch, turns=turns))
        sweep = entry["feature"]
        self.assertEqual(sweep.TypeId, "Part::Sweep")
        self.assertTrue(sweep.Frenet)
        helix = sweep.Spine[0]
        self.assertEqual(helix.TypeId, "Part::Helix")
        self.assertAlmostEqual(helix.Height.Value, pitch * turns)
        # the helix starts at the profile centre
        start = helix.Shape.Edges[0].valueAt(helix.Shape.Edges[0].FirstParameter)
        self.assertLess((start - FreeCAD.Vector(big_r, 0, 0)).Length, 1e-6)
        length = turns * math.hypot(2 * math.pi * big_r, pitch)
        self.assertClosedSolid(sweep.Shape, math.pi * r * r * length)

    def test_left_handed_helix(self):
        entry = self.build_one(helix_set(handedness="left"))
        self.assertClosedSolid(entry["feature"].Shape,
                               math.pi * 4 * 2 * math.hypot(2 * math.pi * 10, 10))
        edge = entry["feature"].Spine[0].Shape.Edges[0]
        tangent = edge.tangentAt(edge.FirstParameter)
        self.assertLess(tangent.y, 0.0)  # left-handed about +z: starts towards -y

    def test_loft_of_three_circles(self):
        entry = self.build_one(loft_set(radii=(10.0, 7.5, 5.0), height=50.0))
        loft = entry["feature"]
        self.assertEqual(loft.TypeId, "Part::Loft")
        self.assertEqual(len(loft.Sections), 3)
        self.assertFalse(loft.Ruled)
        self.assertEqual(len(entry["sketches"]), 3)
        self.assertClosedSolid(loft.Shape, math.pi * 50 / 3 * (100 + 50 + 25))  # frustum

    def test_sweep_along_path(self):
        entry = self.build_one(arc_sweep_set(bend=50.0, r=3.0))
        sweep = entry["feature"]
        self.assertEqual(sweep.Spine[0].TypeId, "Part::Feature")
        self.assertClosedSolid(sweep.Shape, math.pi * 9 * math.pi / 2 * 50)

    def test_swept_blend(self):
        path = [[0, 0, z] for z in np.linspace(0.0, 50.0, 11)]
        st = {"id": 0, "kind": "swept_blend", "material": "added",
              "params": {"path": path, "profiles": [circle_profile(plane((0, 0, 0)), 10.0),
                                                    circle_profile(plane((0, 0, 50)), 10.0)]}}
        entry = self.build_one(st)
        self.assertEqual(entry["built_as"], "swept_blend")
        self.assertEqual(len(entry["feature"].Sections), 2)
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 100 * 50)

    def test_swept_blend_falls_back_to_loft(self):
        def refuse(*args):
            raise build.BuildError("OCC refused")

        saved = build.BUILDERS["swept_blend"]
        build.BUILDERS["swept_blend"] = refuse
        try:
            st = {"id": 0, "kind": "swept_blend", "material": "added",
                  "params": {"path": [[0, 0, 0], [0, 0, 50]],
                             "profiles": loft_set()["params"]["profiles"]}}
            entry = self.build_one(st)
        finally:
            build.BUILDERS["swept_blend"] = saved
        self.assertEqual(entry["built_as"], "loft")
        self.assertEqual(entry["feature"].TypeId, "Part::Loft")
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 50 / 3 * (100 + 50 + 25))

    def test_loft_of_mixed_profiles_uses_bsplines(self):
        st = loft_set(radii=(10.0, 10.0))
        st["params"]["profiles"][1] = rectangle_profile(plane((0, 0, 50)), 16.0, 16.0,
                                                        (-8.0, -8.0))
        entry = self.build_one(st)
        self.assertEqual([s.PcsProfile for s in entry["sketches"]],
                         ["bspline-interpolated"] * 2)
        self.assertTrue(entry["feature"].Shape.isValid())
        self.assertEqual(len(entry["feature"].Shape.Solids), 1)

    def test_bspline_profile_interpolated(self):
        prof = bspline_profile(plane(), ellipse_points(20.0, 10.0))
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 30.0))
        self.assertEqual(entry["sketches"][0].PcsProfile, "bspline-interpolated")
        self.assertEqual(entry["sketches"][0].Geometry[0].TypeId, "Part::GeomBSplineCurve")
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 20 * 10 * 30)

    def test_bspline_profile_from_poles(self):
        prof = bspline_profile(plane((0, 0, 5), (0, 0, -1), (1, 0, 0)), ellipse_points(20, 10),
                               with_poles=True)
        entry = self.build_one(extrusion_set(0, prof, (0, 0, -1), 30.0))
        self.assertEqual(entry["sketches"][0].PcsProfile, "bspline")
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 20 * 10 * 30)
        self.assertAlmostEqual(entry["feature"].Shape.BoundBox.ZMin, -25.0, places=6)

    def test_bad_primitive_falls_back_to_bspline(self):
        prof = circle_profile(plane(), 10.0)
        prof["primitive"]["radius"] = -1.0
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 10.0))
        self.assertEqual(entry["sketches"][0].PcsProfile, "bspline-interpolated")
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 100 * 10)


# -- several sets, the part, redesign -------------------------------------------------------


class TestPart(BuildCase):
    def test_stepped_shaft_fused(self):
        out = build.build_features(self.doc, stepped_shaft_sets(), fuse=True)
        fused = out["fused"]
        self.assertEqual(fused.TypeId, "Part::MultiFuse")
        self.assertEqual(fused.Label, "PcsPart")
        self.assertEqual(len(fused.Shapes), 3)
        self.assertClosedSolid(fused.Shape, math.pi * (100 * 40 + 225 * 20 + 64 * 30), 1e-6)
        for sid in (0, 1, 2):
            self.assertFalse(out[sid]["feature"].Visibility)
        self.assertTrue(fused.Visibility)

    def test_removed_set_is_cut(self):
        out = build.build_features(self.doc, stepped_shaft_sets(hole=True), fuse=True)
        part = out["fused"]
        self.assertEqual(part.TypeId, "Part::Cut")
        self.assertEqual(part.Tool, out[3]["feature"])
        expected = math.pi * (100 * 40 + 225 * 20 + 64 * 30 - 9 * 90)
        self.assertClosedSolid(part.Shape, expected, 1e-6)

    def test_pcs_set_objects_and_disabled_sets(self):
        group = self.doc.addObject("App::DocumentObjectGroup", "PcsSets")
        sets = [make.make_set(self.doc, st, group=group) for st in stepped_shaft_sets()]
        sets[2].Enabled = False
        out = build.build_features(self.doc, sets, fuse=True)
        self.assertNotIn(2, out)
        self.assertClosedSolid(out["fused"].Shape, math.pi * (100 * 40 + 225 * 20), 1e-6)
        # a set without an analysis draws its profile
        self.assertEqual(len(sets[0].Shape.Wires), 1)

    def test_single_set_fused_is_the_feature(self):
        out = build.build_features(self.doc, [cylinder_set()], fuse=True)
        self.assertIs(out["fused"], out[0]["feature"])

    def test_redesign_extrusion_length(self):
        entry = self.build_one(cylinder_set(r=10.0, length=100.0))
        ext = entry["feature"]
        v0 = ext.Shape.Volume
        ext.LengthFwd = 150.0
        self.doc.recompute()
        self.assertAlmostEqual(ext.Shape.Volume - v0, math.pi * 100 * 50, delta=1e-6 * v0)

    def test_redesign_sketch_radius(self):
        out = build.build_features(self.doc, stepped_shaft_sets(), fuse=True)
        sk = out[0]["sketches"][0]
        v0 = out["fused"].Shape.Volume
        sk.setDatum("Radius", FreeCAD.Units.Quantity(12.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertEqual(sk.solve(), 0)
        self.assertAlmostEqual(out[0]["feature"].Shape.Volume, math.pi * 144 * 40, places=6)
        self.assertAlmostEqual(out["fused"].Shape.Volume - v0, math.pi * (144 - 100) * 40,
                               delta=1e-6 * v0)
        self.assertTrue(out["fused"].Shape.isValid())

    def test_redesign_rectangle_width(self):
        prof = rectangle_profile(plane(), 20.0, 30.0)
        entry = self.build_one(extrusion_set(0, prof, (0, 0, 1), 10.0))
        entry["sketches"][0].setDatum("Width", 25.0)
        self.doc.recompute()
        self.assertClosedSolid(entry["feature"].Shape, 25 * 30 * 10, 1e-9)

    def test_redesign_revolve_angle(self):
        entry = self.build_one(torus_arc_set(angle=90.0))
        entry["feature"].Angle = 180.0
        self.doc.recompute()
        self.assertClosedSolid(entry["feature"].Shape, math.pi * 25 * 30 * math.pi)

    def test_failing_set_is_reported_and_skipped(self):
        bad = cylinder_set(1)
        bad["params"]["direction"] = [0, 0, 0]
        unknown = {"id": 2, "kind": "unknown", "params": {}}
        out = build.build_features(self.doc, [cylinder_set(0), bad, unknown], fuse=True)
        self.assertIsNotNone(out[0]["feature"])
        self.assertIsNone(out[1]["feature"])
        self.assertIn("direction", out[1]["error"])
        self.assertIsNone(out[2]["feature"])
        self.assertIs(out["fused"], out[0]["feature"])
        names = [o.Name for o in self.doc.Objects]
        self.assertFalse([n for n in names if n.endswith("set1") or "_set1" in n], names)

    def test_timing_of_six_sets(self):
        began = time.perf_counter()
        sets = [cylinder_set(0), torus_arc_set(1), helix_set(2), loft_set(3), arc_sweep_set(4),
                extrusion_set(5, bspline_profile(plane(), ellipse_points(20, 10)), (0, 0, 1), 5)]
        out = build.build_features(self.doc, sets)
        self.assertTrue(all(out[i]["feature"] is not None for i in range(6)))
        self.assertLess(time.perf_counter() - began, 30.0)


# -- undo and transactions ------------------------------------------------------------------


class TestTransactions(BuildCase):
    def test_undo_after_build(self):
        self.doc.UndoMode = 1
        before = [o.Name for o in self.doc.Objects]
        with transaction(self.doc, "Build features"):
            build.build_features(self.doc, stepped_shaft_sets(hole=True), fuse=True)
            self.doc.recompute()
        self.assertGreater(len(self.doc.Objects), 10)
        self.assertEqual(self.doc.UndoCount, 1)
        self.doc.undo()
        self.assertEqual([o.Name for o in self.doc.Objects], before)
        self.doc.redo()
        self.assertGreater(len(self.doc.Objects), 10)

    def test_failing_build_leaves_document_unchanged(self):
        box = self.doc.addObject("Part::Box", "Box")
        self.doc.recompute()
        before = [o.Name for o in self.doc.Objects]
        bad = cylinder_set(1)
        bad["params"]["length"] = 0.0
        with self.assertRaises(build.BuildError):
            with transaction(self.doc, "Build features"):
                box.Length = 99.0
                build.build_features(self.doc, [cylinder_set(0), bad], strict=True)
        self.assertEqual([o.Name for o in self.doc.Objects], before)
        self.assertAlmostEqual(box.Length.Value, 10.0)
        self.assertEqual(self.doc.UndoMode, 0)  # restored

    def test_failure_inside_undo_mode(self):
        self.doc.UndoMode = 1
        with transaction(self.doc, "Sets"):
            make.make_set(self.doc, cylinder_set(0))
        before = [o.Name for o in self.doc.Objects]
        with self.assertRaises(RuntimeError):
            with transaction(self.doc, "Fail"):
                build.build_features(self.doc, [cylinder_set(0)], fuse=True)
                raise RuntimeError("cancelled")
        self.assertEqual([o.Name for o in self.doc.Objects], before)
        self.assertEqual(self.doc.UndoCount, 1)

    def test_set_objects_are_pcs_sets(self):
        s = make.make_set(self.doc, cylinder_set(4))
        self.assertTrue(objects.is_set(s))
        self.assertEqual(s.SetId, 4)
        self.assertEqual(s.Kind, "extrusion")
        self.assertEqual(s.Material, "added")
        st = objects.set_dict(s)
        self.assertEqual(st["params"]["length"], 100.0)
