"""MODEL blocks built as PartDesign Bodies (and as Part features): volumes, redesign, checks.

The MODEL dicts are written by hand in the layout of the engine's compose stage (version 1):
a plate (a Pad of an outline with two holes in one sketch, then a Pocket from the top), a cup
(a Revolution of an (r, z) polygon, then a Groove), each at scale 1, 1e-3 (metres) and 1e3;
volumes are compared with the analytic values.
"""

import math
import os
import tempfile

import FreeCAD
import numpy as np
from pcs_testing import DocumentTestCase

from freecad_pcs.cad import body

# -- hand-made MODEL data -------------------------------------------------------------------

PLATE = {"W": 120.0, "H": 80.0, "T": 10.0, "r": 5.0, "holes": [(20.0, 20.0), (100.0, 20.0)],
         "pocket": (40.0, 40.0, 40.0, 30.0), "depth": 4.0}


def plane(origin=(0, 0, 0), normal=(0, 0, 1), xdir=(1, 0, 0), s=1.0):
    return {"origin": [s * float(x) for x in origin], "normal": list(map(float, normal)),
            "xdir": list(map(float, xdir))}


def rect_loop(x0, y0, w, h):
    c = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + h), (x0, y0 + h)]
    segs = [{"type": "line", "start": list(c[i]), "end": list(c[(i + 1) % 4])} for i in range(4)]
    return {"points2d": [list(p) for p in c],
            "primitive": {"type": "polygon", "segments": segs, "name": "rectangle",
                          "width": float(w), "height": float(h)}}


def circle_loop(center, r, n=48):
    t = np.arange(n) * 2 * np.pi / n
    pts = np.column_stack([center[0] + r * np.cos(t), center[1] + r * np.sin(t)])
    return {"points2d": pts.tolist(),
            "primitive": {"type": "circle", "center2d": [float(x) for x in center],
                          "radius": float(r)}}


def rounded_rect_loop(W, H, rc):
    """A W x H rectangle from the origin with corner radius rc: lines and tangent arcs."""
    corners = [((W - rc, rc), (W - rc, 0), (W, rc)), ((W - rc, H - rc), (W, H - rc), (W - rc, H)),
               ((rc, H - rc), (rc, H), (0, H - rc)), ((rc, rc), (0, rc), (rc, 0))]
    segs = []
    for k, (c, a, b) in enumerate(corners):
        prev_end = corners[k - 1][2]
        segs.append({"type": "line", "start": list(prev_end), "end": list(a)})
        segs.append({"type": "arc", "start": list(a), "end": list(b), "center": list(c),
                     "radius": float(rc), "ccw": True})
    pts = [s["start"] for s in segs]
    return {"points2d": pts,
            "primitive": {"type": "polygon", "segments": segs, "name": "polygon"}}


def slot_loop(center, length, r):
    cx, cy = center
    h = length / 2.0
    segs = [
        {"type": "line", "start": [cx - h, cy - r], "end": [cx + h, cy - r]},
        {"type": "arc", "start": [cx + h, cy - r], "end": [cx + h, cy + r],
         "center": [cx + h, cy], "radius": r, "ccw": True},
        {"type": "line", "start": [cx + h, cy + r], "end": [cx - h, cy + r]},
        {"type": "arc", "start": [cx - h, cy + r], "end": [cx - h, cy - r],
         "center": [cx - h, cy], "radius": r, "ccw": True},
    ]
    return {"points2d": [s["start"] for s in segs],
            "primitive": {"type": "polygon", "segments": segs, "name": "slot"}}


def poly_loop(points):
    return {"points2d": [list(map(float, p)) for p in points], "primitive": None}


def extrude(fid, name, role, pl, loops, length):
    return {"id": fid, "name": name, "type": "extrude", "role": role, "plane": pl,
            "loops": loops, "length": float(length), "gain": 0.1, "source": "test"}


def revolve(fid, name, role, pl, loops, angle=360.0):
    return {"id": fid, "name": name, "type": "revolve", "role": role, "plane": pl,
            "loops": loops, "angle": float(angle), "gain": 0.1, "source": "test"}


def model_of(*features_per_body):
    return {"version": 1, "iou": 0.9,
            "bodies": [{"id": k, "features": list(f), "iou": 0.9}
                       for k, f in enumerate(features_per_body)]}


def plate_features(s=1.0, p=PLATE):
    W, H, T, r = (s * p[k] for k in ("W", "H", "T", "r"))
    loops = [rect_loop(0.0, 0.0, W, H)] + [circle_loop((s * x, s * y), r) for x, y in p["holes"]]
    base = extrude(0, "Pad base", "add", plane(s=s), loops, T)
    px, py, pw, ph = (s * v for v in p["pocket"])
    # from the top face into the plate: normal -z, so the sketch's v axis is -y
    top = plane((0, 0, p["T"]), (0, 0, -1), (1, 0, 0), s=s)
    pocket = extrude(1, "Pocket top", "cut", top, [rect_loop(px, -py - ph, pw, ph)],
                     s * p["depth"])
    return [base, pocket]


def plate_volume(s=1.0, p=PLATE, W=None, r=None, T=None, depth=None):
    W = p["W"] if W is None else W
    r = p["r"] if r is None else r
    T = p["T"] if T is None else T
    depth = p["depth"] if depth is None else depth
    v = W * p["H"] * T - len(p["holes"]) * math.pi * r * r * T
    v -= p["pocket"][2] * p["pocket"][3] * depth
    return v * s ** 3


CUP = [(0, 0), (30, 0), (30, 50), (25, 50), (25, 5), (0, 5)]  # (r, z): a cup, wall and floor 5
GROOVE = (28.0, 20.0, 4.0, 10.0)  # u0, v0, du, dv: a ring groove round the outside


def cup_features(s=1.0):
    pl = plane((0, 0, 0), (0, -1, 0), (1, 0, 0), s=s)  # sketch x = model x, sketch y = model z
    base = revolve(0, "Revolution cup", "add", pl, [poly_loop([(s * u, s * v) for u, v in CUP])])
    u0, v0, du, dv = (s * x for x in GROOVE)
    groove = revolve(1, "Groove ring", "cut", pl, [rect_loop(u0, v0, du, dv)])
    return [base, groove]


def cup_volume(s=1.0):
    v = math.pi * (30 ** 2 * 50 - 25 ** 2 * 45)
    v -= math.pi * (30 ** 2 - GROOVE[0] ** 2) * GROOVE[3]
    return v * s ** 3


def _scaled(prim, s):
    """A PRIMITIVE with every coordinate and radius multiplied by ``s``."""
    if isinstance(prim, dict):
        return {k: (v * s if k in ("radius", "width", "height") else _scaled(v, s))
                for k, v in prim.items()}
    if isinstance(prim, list):
        return [_scaled(v, s) for v in prim]
    if isinstance(prim, float):
        return prim * s
    return prim


BOW_TIE = [(60, 50), (70, 60), (70, 50), (60, 60)]


# -- checks ---------------------------------------------------------------------------------


class ModelCase(DocumentTestCase):
    def assertVolume(self, shape, expected, rel=1e-6):
        self.assertFalse(shape.isNull())
        self.assertTrue(shape.isValid())
        self.assertTrue(shape.Solids)
        volume = sum(s.Volume for s in shape.Solids)
        self.assertLess(abs(volume - expected) / expected, rel,
                        f"volume {volume:.9g}, expected {expected:.9g}")

    def assertBodyGood(self, result, n_features):
        bodies = result["bodies"]
        self.assertEqual(len(bodies), 1)
        b = bodies[0]
        self.assertEqual(b.TypeId, "PartDesign::Body")
        self.assertTrue(b.Shape.isValid())
        self.assertEqual(len(b.Shape.Solids), 1)
        feats = result["features"]
        self.assertEqual(len(feats), n_features)
        good = [f for f in feats if f["ok"]]
        self.assertIs(b.Tip, good[-1]["object"])
        for f in good:
            self.assertIsNone(f["error"])
            self.assertIn(f["object"], b.Group)
            self.assertIn(f["sketch"], b.Group)
            self.assertEqual(f["object"].Label, f["name"])
            self.assertEqual(f["sketch"].Label, f"Sketch {f['name']}")
            self.assertEqual(f["solve"], 0)
        return b

    def build(self, features, mode="body", fresh=False):
        """Build a one-body model; ``fresh``: in a new document (labels are unique per one)."""
        if fresh:
            FreeCAD.closeDocument(self.doc.Name)
            self.setUp()
        return body.build_model(self.doc, model_of(features), mode=mode)


# -- the tests ------------------------------------------------------------------------------


class TestLoopChecks(ModelCase):
    def test_check_loop(self):
        square = np.array([(0, 0), (1, 0), (1, 1), (0, 1)], dtype=float)
        self.assertIsNone(body.check_loop(square))
        self.assertIn("self-intersecting", body.check_loop(np.array(BOW_TIE, dtype=float)))
        self.assertIn("zero area", body.check_loop(np.array([(0, 0), (1, 0), (2, 0)], float)))
        self.assertIn("fewer", body.check_loop(square[:2]))
        for s in (1e-3, 1e3):  # relative tolerances
            self.assertIsNone(body.check_loop(square * s))
            self.assertIsNotNone(body.check_loop(np.array(BOW_TIE, dtype=float) * s))

    def test_clean_loops_drops_repeated_and_crossing_loops(self):
        loops = [rect_loop(0, 0, 10, 10), rect_loop(0, 0, 10, 10), rect_loop(5, 5, 10, 10),
                 circle_loop((5, 5), 2), poly_loop([(0, 0), (1, 1)])]
        kept, warnings = body.clean_loops(extrude(0, "Pad", "add", plane(), loops, 1.0))
        self.assertEqual(len(kept), 2)
        self.assertEqual(len(warnings), 3)
        text = " ".join(warnings)
        for word in ("repeats loop 0", "crosses loop 0", "fewer"):
            self.assertIn(word, text)

    def test_a_crossing_primitive_falls_back_to_its_points(self):
        # the points are a square; the primitive's lines cross (a bow tie)
        corners = [(0, 0), (10, 10), (10, 0), (0, 10)]
        segs = [{"type": "line", "start": list(corners[i]), "end": list(corners[(i + 1) % 4])}
                for i in range(4)]
        loop = {"points2d": [[0, 0], [10, 0], [10, 10], [0, 10]],
                "primitive": {"type": "polygon", "segments": segs, "name": "polygon"}}
        kept, warnings = body.clean_loops(extrude(0, "Pad", "add", plane(), [loop], 1.0))
        self.assertEqual(len(kept), 1)
        self.assertIsNone(kept[0]["primitive"])
        self.assertIn("self-intersecting; using its points", warnings[0])


class TestPlate(ModelCase):
    def test_plate_pad_with_holes_and_pocket(self):
        out = self.build(plate_features())
        b = self.assertBodyGood(out, 2)
        pad, pocket = (f["object"] for f in out["features"])
        self.assertEqual(pad.TypeId, "PartDesign::Pad")
        self.assertEqual(pocket.TypeId, "PartDesign::Pocket")
        self.assertVolume(b.Shape, plate_volume())
        self.assertVolume(out["shape"], plate_volume())
        # the pocket opens the top face: its floor is at T - depth
        bb = pocket.AddSubShape.BoundBox
        self.assertAlmostEqual(bb.ZMax, PLATE["T"], places=6)
        self.assertAlmostEqual(bb.ZMin, PLATE["T"] - PLATE["depth"], places=6)
        sk = out["features"][0]["sketch"]
        self.assertEqual(out["features"][0]["drawn"], ["rectangle", "circle", "circle"])
        names = {c.Name for c in sk.Constraints}
        self.assertTrue({"Width", "Height", "Radius"} <= names, names)
        self.assertIn("Equal", [c.Type for c in sk.Constraints])  # equal holes, one value
        for f in out["features"]:
            self.assertTrue(f["fully_constrained"], f["name"])
            self.assertTrue(f["sketch"].FullyConstrained)

    def test_second_pad_away_from_the_origin(self):
        # regression: the side check read the Pad's AddSubShape (feature coordinates) as if it
        # were in world coordinates, so a second Pad whose sketch plane is not the origin's
        # (a layer of a real part, sketch at y = -2.25 going +y) was reversed
        W, H, T = PLATE["W"], PLATE["H"], PLATE["T"]
        base = extrude(0, "Pad base", "add", plane(), [rect_loop(0.0, 0.0, W, H)], T)
        for normal, xdir in (((0, 0, 1), (1, 0, 0)), ((0, 1, 0), (1, 0, 0))):
            with self.subTest(normal=normal):
                if normal == (0, 0, 1):
                    # from mid-height of the plate up through its top: adds 20 x 10 x 6
                    boss = extrude(1, "Pad boss", "add", plane((0, 0, T / 2), normal, xdir),
                                   [rect_loop(10.0, 10.0, 20.0, 10.0)], T / 2 + 6.0)
                    feats, extra = [base, boss], 20.0 * 10.0 * 6.0
                else:
                    # a plate standing in xz (thickness along y), plane at y = 4
                    stand = extrude(0, "Pad base", "add", plane((0, 0, 0), normal, xdir),
                                    [rect_loop(0.0, -H, W, H)], T)
                    lug = extrude(1, "Pad lug", "add", plane((0, 4.0, 0), normal, xdir),
                                  [rect_loop(10.0, -20.0, 20.0, 10.0)], 16.0)
                    feats, extra = [stand, lug], 20.0 * 10.0 * 10.0
                out = self.build(feats, fresh=True)
                b = self.assertBodyGood(out, 2)
                self.assertVolume(b.Shape, W * H * T + extra)

    def test_scales(self):
        for s in (1e-3, 1e3):
            with self.subTest(scale=s):
                out = self.build(plate_features(s), fresh=True)
                b = self.assertBodyGood(out, 2)
                self.assertVolume(b.Shape, plate_volume(s))
                self.assertTrue(all(f["fully_constrained"] for f in out["features"]))

    def test_redesign(self):
        out = self.build(plate_features())
        b = out["bodies"][0]
        pad_entry, pocket_entry = out["features"]
        sk = pad_entry["sketch"]
        sk.setDatum("Radius", FreeCAD.Units.Quantity(6.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertEqual(sk.solve(), 0)
        self.assertVolume(b.Shape, plate_volume(r=6.0))  # both holes: they are Equal
        sk.setDatum("Width", FreeCAD.Units.Quantity(140.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertVolume(b.Shape, plate_volume(r=6.0, W=140.0))
        pocket_entry["object"].Length = 6.0
        self.doc.recompute()
        self.assertVolume(b.Shape, plate_volume(r=6.0, W=140.0, depth=6.0))
        pad_entry["object"].Length = 12.0  # the pocket's sketch stays on z = 10
        self.doc.recompute()
        self.assertTrue(b.Shape.isValid())
        self.assertVolume(b.Shape, plate_volume(r=6.0, W=140.0, depth=6.0, T=12.0))

    def test_invalid_loop_and_zero_length_feature_are_left_out(self):
        feats = plate_features()
        feats[0]["loops"].append(poly_loop(BOW_TIE))
        zero = extrude(5, "Pad zero", "add", plane((0, 0, 10)), [rect_loop(0, 0, 5, 5)], 0.0)
        outside = extrude(6, "Pocket outside", "cut", plane((500, 0, 0)),
                          [rect_loop(0, 0, 5, 5)], 3.0)
        boss = extrude(7, "Pad boss", "add", plane((0, 0, 10)), [circle_loop((60, 20), 8)], 5.0)
        out = self.build([feats[0], zero, feats[1], outside, boss])
        b = self.assertBodyGood(out, 5)
        ok = {f["name"]: f for f in out["features"]}
        self.assertTrue(ok["Pad base"]["ok"])
        self.assertTrue(any("self-intersecting" in w for w in ok["Pad base"]["warnings"]))
        self.assertEqual(ok["Pad base"]["drawn"], ["rectangle", "circle", "circle"])
        self.assertFalse(ok["Pad zero"]["ok"])
        self.assertIn("length", ok["Pad zero"]["error"])
        self.assertFalse(ok["Pocket outside"]["ok"])
        self.assertIsNotNone(ok["Pocket outside"]["error"])
        self.assertIsNone(ok["Pocket outside"]["object"])
        self.assertTrue(ok["Pocket top"]["ok"])
        self.assertTrue(ok["Pad boss"]["ok"])
        self.assertEqual([o.Label for o in b.Group if o.TypeId.startswith("PartDesign::P")],
                         ["Pad base", "Pocket top", "Pad boss"])
        self.assertVolume(b.Shape, plate_volume() + math.pi * 64 * 5)
        self.assertIs(b.Tip, ok["Pad boss"]["object"])

    def test_features_on_a_turned_and_moved_base(self):
        # the Body's features share the first one's placement: directions must still be right
        n = (0.0, 1.0, 0.0)
        feats = [extrude(0, "Pad base", "add", plane((0, -6, 0), n), [rect_loop(-10, -10, 20, 20)],
                         8.0),
                 extrude(1, "Pad boss", "add", plane((0, 2, 0), n), [circle_loop((0, 0), 3)],
                         5.0),
                 extrude(2, "Pocket bore", "cut", plane((0, 7, 0), (0, -1, 0)),
                         [circle_loop((0, 0), 1)], 10.0)]
        expected = 400 * 8 + math.pi * 9 * 5 - math.pi * 1 * 10
        for mode in ("body", "part"):
            with self.subTest(mode=mode):
                out = self.build(feats, mode=mode, fresh=True)
                self.assertTrue(all(f["ok"] for f in out["features"]), out["features"])
                self.assertVolume(out["shape"], expected)
                bb = out["shape"].BoundBox
                self.assertAlmostEqual(bb.YMin, -6.0, places=6)
                self.assertAlmostEqual(bb.YMax, 7.0, places=6)

    def test_failing_last_feature_keeps_tip(self):
        feats = plate_features()
        outside = extrude(6, "Pocket outside", "cut", plane((500, 0, 0)),
                          [rect_loop(0, 0, 5, 5)], 3.0)
        out = self.build(feats + [outside])
        b = self.assertBodyGood(out, 3)
        self.assertIs(b.Tip, out["features"][1]["object"])
        self.assertVolume(b.Shape, plate_volume())

    def test_part_mode_same_volume(self):
        out_body = self.build(plate_features())
        v_body = out_body["bodies"][0].Shape.Volume
        out_part = self.build(plate_features(), mode="part", fresh=True)
        part = out_part["bodies"][0]
        self.assertEqual(part.TypeId, "Part::Cut")
        self.assertEqual(part.Label, "PcsPart")
        self.assertTrue(all(f["ok"] for f in out_part["features"]))
        self.assertVolume(part.Shape, v_body, 1e-9)
        self.assertVolume(out_part["shape"], plate_volume())

    def test_save_and_reopen(self):
        out = self.build(plate_features())
        names = {f["name"]: (f["object"].Name, f["sketch"].Name) for f in out["features"]}
        body_name = out["bodies"][0].Name
        folder = tempfile.mkdtemp(prefix="pcs-body-")
        path = os.path.join(folder, "plate.FCStd")
        self.doc.saveAs(path)
        FreeCAD.closeDocument(self.doc.Name)
        self.doc = FreeCAD.openDocument(path)
        self.doc.recompute()
        b = self.doc.getObject(body_name)
        self.assertTrue(b.Shape.isValid())
        self.assertVolume(b.Shape, plate_volume())
        pad = self.doc.getObject(names["Pad base"][0])
        sk = self.doc.getObject(names["Pad base"][1])
        self.assertEqual(pad.Label, "Pad base")
        self.assertIs(b.Tip, self.doc.getObject(names["Pocket top"][0]))
        sk.setDatum("Radius", 4.0)
        self.doc.recompute()
        self.assertVolume(b.Shape, plate_volume(r=4.0))
        os.remove(path)
        os.rmdir(folder)


class TestRevolve(ModelCase):
    def test_cup_revolution_and_groove(self):
        out = self.build(cup_features())
        b = self.assertBodyGood(out, 2)
        rev, groove = (f["object"] for f in out["features"])
        self.assertEqual(rev.TypeId, "PartDesign::Revolution")
        self.assertEqual(groove.TypeId, "PartDesign::Groove")
        self.assertAlmostEqual(rev.Angle.Value if hasattr(rev.Angle, "Value") else rev.Angle,
                               360.0)
        self.assertVolume(b.Shape, cup_volume())
        self.assertEqual(out["features"][0]["drawn"], ["polyline"])
        self.assertTrue(all(f["fully_constrained"] for f in out["features"]))
        bb = b.Shape.BoundBox  # the axis is model z
        self.assertAlmostEqual(bb.ZMax, 50.0, places=6)
        self.assertAlmostEqual(bb.XMax, 30.0, places=6)

    def test_cup_scales_and_part_mode(self):
        for s in (1e-3, 1.0, 1e3):
            for mode in ("body", "part"):
                with self.subTest(scale=s, mode=mode):
                    out = self.build(cup_features(s), mode=mode, fresh=True)
                    self.assertTrue(all(f["ok"] for f in out["features"]), out["features"])
                    self.assertVolume(out["shape"], cup_volume(s))

    def test_redesign_groove(self):
        out = self.build(cup_features())
        sk = out["features"][1]["sketch"]
        names = {c.Name for c in sk.Constraints}
        self.assertTrue({"Width", "Height"} <= names, names)
        # the groove rectangle: first side along u (its depth), second along v (its height)
        sk.setDatum("Height", 12.0)
        self.doc.recompute()
        b = out["bodies"][0]
        expected = cup_volume() - math.pi * (30 ** 2 - GROOVE[0] ** 2) * 2.0
        self.assertVolume(b.Shape, expected)


class TestOther(ModelCase):
    def test_long_polyline_and_two_bodies(self):
        n = 72
        t = np.arange(n) * 2 * np.pi / n
        ellipse = np.column_stack([20 * np.cos(t), 10 * np.sin(t)])
        first = [extrude(0, "Pad ellipse", "add", plane(), [poly_loop(ellipse)], 5.0)]
        second = [extrude(0, "Pad block", "add", plane((100, 0, 0)), [rect_loop(0, 0, 4, 3)],
                          2.0)]
        out = body.build_model(self.doc, model_of(first, second), name="Part")
        self.assertEqual([b.Label for b in out["bodies"]], ["Part 0", "Part 1"])
        self.assertEqual(out["features"][0]["drawn"], ["polyline"])  # lines, each blocked
        sk = out["features"][0]["sketch"]
        self.assertEqual(len(sk.Geometry), n)
        self.assertEqual({c.Type for c in sk.Constraints}, {"Block"})
        self.assertTrue(all(f["fully_constrained"] for f in out["features"]))
        polygon_area = n / 2 * 20 * 10 * math.sin(2 * math.pi / n)
        self.assertVolume(out["bodies"][0].Shape, polygon_area * 5)
        self.assertEqual(len(out["shape"].Solids), 2)

    def test_fully_constrained_share(self):
        feats = plate_features() + [
            extrude(3, "Pad tab", "add", plane((0, 0, 10)),
                    [poly_loop([(0, 0), (30, 0), (30, 10), (10, 25), (0, 25)])], 3.0)]
        out = self.build(feats)
        self.assertTrue(all(f["ok"] for f in out["features"]))
        self.assertEqual([f["fully_constrained"] for f in out["features"]], [True] * 3)
        for f in out["features"]:
            self.assertEqual(f["sketch"].solve(), 0)

    def test_lines_and_arcs_fully_constrained(self):
        W, H, rc, T = 100.0, 60.0, 8.0, 5.0
        loops = [rounded_rect_loop(W, H, rc), slot_loop((50.0, 30.0), 30.0, 4.0)]
        for s in (1e-3, 1.0, 1e3):
            with self.subTest(scale=s):
                scaled = [{"points2d": (np.array(lp["points2d"]) * s).tolist(),
                           "primitive": _scaled(lp["primitive"], s)} for lp in loops]
                out = self.build([extrude(0, "Pad base", "add", plane(), scaled, s * T)],
                                 fresh=True)
                f = out["features"][0]
                self.assertTrue(f["ok"], f["error"])
                self.assertEqual(f["drawn"], ["polygon", "slot"])
                self.assertTrue(f["fully_constrained"])
                sk = f["sketch"]
                kinds = [c.Type for c in sk.Constraints]
                self.assertEqual(kinds.count("Tangent"), 12)
                self.assertEqual(
                    {g.TypeId for g in sk.Geometry},
                    {"Part::GeomLineSegment", "Part::GeomArcOfCircle"})
                area = W * H - (4 - math.pi) * rc ** 2 - (30.0 * 8.0 + math.pi * 16.0)
                self.assertVolume(out["shape"], area * T * s ** 3)
        # redesign: the slot's radius (the second loop's name is made unique)
        names = {c.Name for c in sk.Constraints}
        slot_radius = sorted(n for n in names if n.startswith("Radius") and "_" in n)
        self.assertTrue(slot_radius, names)
        sk.setDatum(slot_radius[0], 5.0 * 1e3)
        self.doc.recompute()
        self.assertEqual(sk.solve(), 0)
        area = W * H - (4 - math.pi) * rc ** 2 - (30.0 * 10.0 + math.pi * 25.0)
        self.assertVolume(out["bodies"][0].Shape, area * T * 1e9)

    def test_loops_solved_together_equal_loops_solved_one_by_one(self):
        from freecad_pcs.cad import sketch

        loops = [rounded_rect_loop(100.0, 60.0, 8.0), slot_loop((50.0, 30.0), 30.0, 4.0),
                 circle_loop((15.0, 15.0), 3.0), circle_loop((85.0, 15.0), 3.0),
                 poly_loop([(20, 40), (35, 40), (35, 50), (20, 50)])]
        made = []
        for together in (True, False):
            sk = self.doc.addObject("Sketcher::SketchObject", "S")
            if together:
                drawn = sketch.add_loops(sk, loops)
            else:
                circles = []
                drawn = [sketch.add_loop(sk, lp, circles=circles) for lp in loops]
            self.assertEqual(sketch.sketch_status(sk), {"solve": 0, "fully_constrained": True})
            made.append((drawn, sorted((c.Type, c.Name) for c in sk.Constraints),
                         len(sk.Geometry)))
        self.assertEqual(made[0], made[1])
        self.assertIn(("Equal", ""), made[0][1])  # the second hole shares the first's radius

    def test_an_invalid_result_is_found_once_at_the_end(self):
        class Shape:
            def __init__(self, valid):
                self.valid = valid

            def isNull(self):
                return False

            def isValid(self):
                return self.valid

        class Obj:
            def __init__(self, name, valid):
                self.Name, self.Shape = name, Shape(valid)

        class Body:
            def __init__(self, objs):
                self.Group = list(objs)
                self.Tip = objs[-1]

            def removeObject(self, obj):
                self.Group.remove(obj)
                self.Tip = self.Group[-1]
                # the features after the bad one are rebuilt on the good ones: valid again
                for o in self.Group:
                    o.Shape.valid = True

        class Doc:
            removed = []

            def removeObject(self, name):
                self.removed.append(name)

            def recompute(self):
                pass

        objs = [Obj("A", True), Obj("B", False), Obj("C", False)]
        sketches = [Obj(f"S{k}", True) for k in range(3)]
        fake = Body(objs + [])
        entries = [{"name": o.Name, "ok": True, "object": o, "sketch": s}
                   for o, s in zip(objs, sketches)]
        doc = Doc()
        body._drop_invalid(doc, fake, entries)
        self.assertEqual([e["ok"] for e in entries], [True, False, True])
        self.assertEqual(entries[1]["error"], "invalid shape")
        self.assertEqual(doc.removed, ["B", "S1"])
        self.assertIs(fake.Tip, objs[2])

    def test_equal_corners_share_one_radius(self):
        W, H, rc, T = 100.0, 60.0, 8.0, 5.0
        out = self.build([extrude(0, "Pad base", "add", plane(), [rounded_rect_loop(W, H, rc)],
                                  T)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f["error"])
        self.assertTrue(f["fully_constrained"])
        sk = f["sketch"]
        kinds = [c.Type for c in sk.Constraints]
        self.assertEqual(kinds.count("Radius"), 1)
        self.assertEqual(kinds.count("Equal"), 3)
        self.assertIn("Radius", {c.Name for c in sk.Constraints})
        # one change rounds all four corners
        sk.setDatum("Radius", 12.0)
        self.doc.recompute()
        self.assertEqual(sk.solve(), 0)
        self.assertVolume(out["bodies"][0].Shape, (W * H - (4 - math.pi) * 12.0 ** 2) * T)

    def test_turned_hexagon_keeps_its_sides_parallel(self):
        a, s, T = math.radians(15.0), 10.0, 4.0
        corners = [(s * math.cos(a + k * math.pi / 3), s * math.sin(a + k * math.pi / 3))
                   for k in range(6)]
        segs = [{"type": "line", "start": list(corners[k]), "end": list(corners[(k + 1) % 6])}
                for k in range(6)]
        loop = {"points2d": [list(c) for c in corners],
                "primitive": {"type": "polygon", "segments": segs, "name": "polygon"}}
        out = self.build([extrude(0, "Pad hex", "add", plane(), [loop], T)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f["error"])
        self.assertTrue(f["fully_constrained"])
        kinds = [c.Type for c in f["sketch"].Constraints]
        self.assertEqual(kinds.count("Parallel"), 3)
        self.assertVolume(out["shape"], 1.5 * math.sqrt(3) * s * s * T)

    def test_an_outline_symmetric_about_the_v_axis(self):
        # a trapezoid standing on the H axis, centred on the V axis
        corners = [(-30.0, 0.0), (30.0, 0.0), (10.0, 20.0), (-10.0, 20.0)]
        segs = [{"type": "line", "start": list(corners[k]), "end": list(corners[(k + 1) % 4])}
                for k in range(4)]
        loop = {"points2d": [list(c) for c in corners],
                "primitive": {"type": "polygon", "segments": segs, "name": "polygon"}}
        out = self.build([extrude(0, "Pad trapezoid", "add", plane(), [loop], 3.0)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f["error"])
        self.assertTrue(f["fully_constrained"])
        sk = f["sketch"]
        sym = [c for c in sk.Constraints if c.Type == "Symmetric"]
        self.assertEqual(len(sym), 2)
        self.assertTrue(all(c.Third == -2 for c in sym))  # about the V axis
        self.assertVolume(out["shape"], 0.5 * (60.0 + 20.0) * 20.0 * 3.0)
        # moving one top corner moves its mirror image: the top widens on both sides
        (dx,) = [k for k, c in enumerate(sk.Constraints) if c.Type == "DistanceX"
                 and abs(abs(c.Value) - 10.0) < 1e-6]
        sk.setDatum(dx, 15.0)
        self.doc.recompute()
        self.assertEqual(sk.solve(), 0)
        self.assertVolume(out["bodies"][0].Shape, 0.5 * (60.0 + 30.0) * 20.0 * 3.0)
        # an off-centre outline gets none
        out2 = self.build([extrude(0, "Pad base", "add", plane(),
                                   [rect_loop(5.0, 5.0, 20.0, 10.0)], 3.0)])
        kinds = [c.Type for c in out2["features"][0]["sketch"].Constraints]
        self.assertNotIn("Symmetric", kinds)

    def test_a_redundant_constraint_found_late_is_removed(self):
        import Sketcher

        from freecad_pcs.cad import sketch

        sk = self.doc.addObject("Sketcher::SketchObject", "S")
        sketch.add_loops(sk, [rect_loop(0, 0, 40, 20)])
        self.assertEqual(sketch.sketch_status(sk), {"solve": 0, "fully_constrained": True})
        n = len(sk.Constraints)
        sk.addConstraint(Sketcher.Constraint("DistanceX", 2, 1, 2, 2, -40.0))  # a second width
        self.assertEqual(sk.solve(), -2)
        self.assertEqual(sketch.settle_redundant(sk), 1)
        self.assertEqual(len(sk.Constraints), n)
        self.assertEqual(sketch.sketch_status(sk), {"solve": 0, "fully_constrained": True})
        self.assertEqual(sketch.settle_redundant(sk), 0)

    def test_settled_status_takes_the_last_solve_of_add_loops(self):
        import Sketcher

        from freecad_pcs.cad import sketch

        sk = self.doc.addObject("Sketcher::SketchObject", "S")
        sketch.add_loops(sk, [rect_loop(0, 0, 40, 20), rect_loop(50, 0, 10, 10)])
        self.assertIn(id(sk), sketch._SOLVED)  # solved together, nothing changed since
        self.assertEqual(sketch.settled_status(sk), {"solve": 0, "fully_constrained": True})
        self.assertNotIn(id(sk), sketch._SOLVED)
        # a sketch changed after that solve is solved again, its late redundancy removed
        sk2 = self.doc.addObject("Sketcher::SketchObject", "S2")
        sketch.add_loops(sk2, [rect_loop(0, 0, 40, 20), rect_loop(50, 0, 10, 10)])
        n = len(sk2.Constraints)
        sk2.addConstraint(Sketcher.Constraint("DistanceX", 2, 1, 2, 2, -40.0))  # a second width
        self.assertEqual(sketch.settled_status(sk2), {"solve": 0, "fully_constrained": True})
        self.assertEqual(len(sk2.Constraints), n)

    def test_a_circle_drawn_after_a_solve_of_the_empty_sketch_is_constrained(self):
        # the FullyConstrained flag of a sketch solved empty says True until the next solve:
        # the circle's dimensions must still be tried (it has no joins to solve first)
        from freecad_pcs.cad import sketch

        sk = self.doc.addObject("Sketcher::SketchObject", "S")
        self.assertEqual(sk.solve(), 0)
        sketch.add_loops(sk, [circle_loop((5, 5), 3)])
        self.assertIn("Radius", [c.Type for c in sk.Constraints])
        self.assertEqual(sketch.sketch_status(sk), {"solve": 0, "fully_constrained": True})

    def test_a_fully_constrained_sketch_is_offered_no_more_constraints(self):
        import Part

        from freecad_pcs.cad import sketch

        sk = self.doc.addObject("Sketcher::SketchObject", "S")
        sketch.add_loops(sk, [rect_loop(0, 0, 40, 20)])
        self.assertEqual(sketch.sketch_status(sk), {"solve": 0, "fully_constrained": True})

        class Counting:  # the sketch, its solves counted
            solves = 0

            def __getattr__(self, name):
                return getattr(sk, name)

            def solve(self):
                Counting.solves += 1
                return sk.solve()

        n = len(sk.Constraints)
        extra = [(None, "DistanceX", -1, 1, 0, 1, 1.0), (None, "DistanceY", -1, 1, 2, 2, 20.0)]
        # solved just now (sketch_status): the flag is trusted
        left = sketch._try_many(Counting(), extra, sketch._endpoints(sk), 40.0, solved=True)
        self.assertEqual(left, extra)
        self.assertEqual((Counting.solves, len(sk.Constraints)), (0, n))
        # one free point: its coordinates are tried (and kept)
        sk2 = self.doc.addObject("Sketcher::SketchObject", "S2")
        sk2.addGeometry(Part.Point(FreeCAD.Vector(3, 4, 0)))
        sk2.solve()
        left = sketch._try_many(sk2, [(None, "DistanceX", -1, 1, 0, 1, 3.0),
                                      (None, "DistanceY", -1, 1, 0, 1, 4.0)],
                                sketch._endpoints(sk2), 5.0)
        self.assertEqual((left, len(sk2.Constraints)), ([], 2))

    def test_separate_solids_keep_the_largest_outline(self):
        # an island inside a hole and a second outline far away: a Body holds one solid
        loops = [rect_loop(0, 0, 50, 50), rect_loop(10, 10, 30, 30), rect_loop(20, 20, 10, 10),
                 rect_loop(100, 0, 10, 10)]
        out = self.build([extrude(0, "Pad base", "add", plane(), loops, 2.0),
                          extrude(1, "Pad boss", "add", plane((0, 0, 2)),
                                  [circle_loop((5, 5), 3)], 4.0)])
        base, boss = out["features"]
        self.assertTrue(base["ok"], base["error"])
        self.assertTrue(boss["ok"], boss["error"])
        self.assertTrue(any("left out loops [2, 3]" in w for w in base["warnings"]),
                        base["warnings"])
        self.assertEqual(base["drawn"], ["rectangle", "rectangle"])
        self.assertVolume(out["shape"], (2500 - 900) * 2 + math.pi * 9 * 4)
        # later: of three bosses on the plate's top, the one off the plate is left out
        bosses = [circle_loop((10, 40), 3), circle_loop((200, 200), 3), circle_loop((45, 45), 2)]
        out = self.build([extrude(0, "Pad base", "add", plane(), loops[:2], 2.0),
                          extrude(1, "Pad bosses", "add", plane((0, 0, 2)), bosses, 4.0)],
                         fresh=True)
        f = out["features"][1]
        self.assertTrue(f["ok"], f["error"])
        self.assertEqual(f["drawn"], ["circle", "circle"])
        self.assertTrue(any("left out loops [1]" in w for w in f["warnings"]), f["warnings"])
        self.assertVolume(out["shape"], (2500 - 900) * 2 + math.pi * (9 + 4) * 4)
        # the Part workbench keeps every solid (the island and the far square too)
        out = self.build([extrude(0, "Pad base", "add", plane(), loops, 2.0)], mode="part",
                         fresh=True)
        self.assertTrue(out["features"][0]["ok"])
        self.assertVolume(out["shape"], (2500 - 900 + 100 + 100) * 2)

    def test_unjoinable_primitive_falls_back_to_its_points(self):
        # a "polygon" whose segments leave 4 % gaps: the solver refuses to close them, so the
        # loop is drawn through its points instead of as an open wire
        segs = [{"type": "line", "start": [0, 0], "end": [10, 0]},
                {"type": "line", "start": [10, 0.4], "end": [10, 10]},
                {"type": "line", "start": [10, 10], "end": [0, 10]},
                {"type": "line", "start": [0, 10], "end": [0, 0]}]
        loop = {"points2d": [[0, 0], [10, 0], [10, 10], [0, 10]],
                "primitive": {"type": "polygon", "segments": segs, "name": "polygon"}}
        out = self.build([extrude(0, "Pad base", "add", plane(), [loop], 2.0)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f["error"])
        self.assertEqual(f["drawn"], ["polyline"])
        self.assertTrue(f["fully_constrained"])
        self.assertVolume(out["shape"], 200.0)

    def test_drawing_error_leaves_nothing_behind(self):
        from freecad_pcs.cad import sketch

        saved = sketch.add_loop

        def broken(*args, **kwargs):
            raise RuntimeError("OCC refused")

        sketch.add_loop = broken
        try:
            out = self.build(plate_features())
        finally:
            sketch.add_loop = saved
        self.assertEqual([f["ok"] for f in out["features"]], [False, False])
        self.assertIn("OCC refused", out["features"][0]["error"])
        self.assertEqual([o.TypeId for o in self.doc.Objects
                          if o.TypeId.startswith(("Sketcher", "PartDesign::P"))], [])

    def test_bad_model(self):
        with self.assertRaises(ValueError):
            body.build_model(self.doc, {"bodies": None})
        with self.assertRaises(ValueError):
            body.build_model(self.doc, model_of([]), mode="mesh")
        out = body.build_model(self.doc, model_of([{"type": "loft"}, "junk"]))
        self.assertEqual([f["ok"] for f in out["features"]], [False, False])
        self.assertEqual(len(out["shape"].Solids), 0)


def _moved_features(feats, rot, move):
    from freecad_pcs.engine.compose import _moved_feature

    return [_moved_feature(ft, rot, move) for ft in feats]


class TestPlacedAgain(ModelCase):
    """A body the engine found to be another one moved (``copy_of``, ``transform``): an
    App::Link to the first Body, placed; editing the first edits both."""

    def model(self):
        a = math.radians(30.0)
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0],
                        [0, 0, 1.0]])
        move = np.array([300.0, 50.0, 5.0])
        first = plate_features()
        second = _moved_features(first, rot, move)
        for k, ft in enumerate(second):
            ft["id"] = 10 + k
        model = model_of(first, second)
        model["bodies"][1].update(copy_of=0, transform={"rotation": rot.tolist(),
                                                        "translation": move.tolist()})
        return model, rot, move

    def test_a_copy_is_a_link_of_the_first_body(self):
        model, rot, move = self.model()
        out = body.build_model(self.doc, model)
        b0, b1 = out["bodies"]
        self.assertEqual(b0.TypeId, "PartDesign::Body")
        self.assertEqual(b1.TypeId, "App::Link")
        self.assertIs(b1.LinkedObject, b0)
        self.assertIn("link of", b1.Label)
        links = [e for e in out["features"] if e.get("type") == "link"]
        self.assertEqual(len(links), 1)
        self.assertTrue(links[0]["ok"])
        self.assertEqual(links[0]["features"], 2)
        self.assertEqual(len(out["features"]), 3)  # the first body's two features and the link
        self.assertVolume(b1.Shape, plate_volume())
        self.assertEqual(len(out["shape"].Solids), 2)
        # where the moved features would have built it: the first body's box moved
        bb = b1.Shape.BoundBox
        corners = np.array([[x, y, z] for x in (b0.Shape.BoundBox.XMin, b0.Shape.BoundBox.XMax)
                            for y in (b0.Shape.BoundBox.YMin, b0.Shape.BoundBox.YMax)
                            for z in (b0.Shape.BoundBox.ZMin, b0.Shape.BoundBox.ZMax)])
        moved = corners @ rot.T + move
        self.assertAlmostEqual(bb.ZMin, moved[:, 2].min(), places=6)
        self.assertAlmostEqual(bb.ZMax, moved[:, 2].max(), places=6)
        self.assertLess(abs(b1.Shape.CenterOfMass.x - (rot @ np.array(tuple(
            b0.Shape.CenterOfMass)) + move)[0]), 1e-6)
        # one edit, both parts
        out["features"][0]["sketch"].setDatum(
            "Width", FreeCAD.Units.Quantity(140.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertVolume(b0.Shape, plate_volume(W=140.0))
        self.assertVolume(b1.Shape, plate_volume(W=140.0))

    def test_a_copy_missing_a_feature_is_its_own_body(self):
        """The user left the copy's pocket out: the copy is not the first part any more, so
        it is built from its own features (a Body), not linked."""
        model, _, _ = self.model()
        model["bodies"][1]["features"] = model["bodies"][1]["features"][:1]
        out = body.build_model(self.doc, model)
        b0, b1 = out["bodies"]
        self.assertEqual(b1.TypeId, "PartDesign::Body")
        self.assertFalse(any(e.get("type") == "link" for e in out["features"]))
        self.assertGreater(b1.Shape.Volume, b0.Shape.Volume)  # no pocket in it

    def test_part_mode_builds_the_copy_s_features(self):
        model, _, _ = self.model()
        out = body.build_model(self.doc, model, mode="part")
        self.assertEqual(len([e for e in out["features"] if e.get("ok")]), 4)
        self.assertFalse(any(e.get("type") == "link" for e in out["features"]))
        self.assertEqual(len(out["shape"].Solids), 2)
        for b in out["bodies"]:
            self.assertVolume(b.Shape, plate_volume())
