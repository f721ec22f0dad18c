"""Helix features (threads) built as PartDesign AdditiveHelix / SubtractiveHelix and in Part mode.

The MODEL dicts are written by hand in the layout of the engine's compose stage: a Revolution
core of radius 3 along the sketch's v axis, 20 long, then a triangular tooth (u in [2.9, 3.5],
1 wide along v) screwed round it with pitch 1.5 over a height of 15 (10 turns).

The convention is checked here with its own frame, not body.py's: ``e_u`` = xdir, ``e_v`` =
normal x xdir, ``e_w`` = e_v x e_u (counter-clockwise about +v); the point at angle ``theta``
is ``u cos(theta) e_u + u sin(theta) e_w + v e_v``, and ``left_handed`` False (a right-hand
thread) means the thread advances ``+pitch *
theta / 2 pi`` along ``+v``. Volumes are Pappus's: a profile in a meridian plane screwed
round the axis sweeps (area x 2 pi x centroid radius) per turn, whatever the pitch; the part
of the tooth inside the core adds nothing.
"""

import math

import FreeCAD
import numpy as np
from pcs_testing import DocumentTestCase

from freecad_pcs.cad import body

CORE_R, CORE_L = 3.0, 20.0
TOOTH = [(2.9, 2.0), (3.5, 2.5), (2.9, 3.0)]  # (u, v): drawn where the thread starts
PITCH, HEIGHT = 1.5, 15.0
PROBE = (3.2, 2.5)  # inside the tooth, outside the core; the tooth is 0.5 wide along v here

STANDARD = {"origin": [0.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0], "xdir": [1.0, 0.0, 0.0]}
_N = np.array([1.0, 2.0, 2.0]) / 3.0
TURNED = {"origin": [5.0, -7.0, 11.0], "normal": _N.tolist(),
          "xdir": (np.cross(_N, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(_N, [0, 0, 1.0])))
          .tolist()}


def frame(plane):
    eu = np.asarray(plane["xdir"], float)
    ev = np.cross(np.asarray(plane["normal"], float), eu)
    return np.asarray(plane["origin"], float), eu, ev, np.cross(ev, eu)


def point(plane, u, theta_deg, v):
    """The model point at (u, theta, v) of the unscaled part; ``plane["scale"]`` (default 1)
    scales it with the part (:func:`scaled`)."""
    o, eu, ev, ew = frame(plane)
    k = plane.get("scale", 1.0)
    u, v = k * u, k * v
    t = math.radians(theta_deg)
    return FreeCAD.Vector(*(o + u * math.cos(t) * eu + u * math.sin(t) * ew + v * ev))


def poly_loop(points):
    return {"points2d": [list(map(float, p)) for p in points], "primitive": None}


def core(plane=STANDARD, r=CORE_R, fid=0):
    return {"id": fid, "name": "Revolution core", "type": "revolve", "role": "add",
            "plane": plane, "loops": [poly_loop([(0, 0), (r, 0), (r, CORE_L), (0, CORE_L)])],
            "angle": 360.0, "gain": 0.5, "source": "test"}


def helix(plane=STANDARD, tooth=TOOTH, pitch=PITCH, height=HEIGHT, left=False, role="add",
          fid=1, name="Helix thread"):
    return {"id": fid, "name": name, "type": "helix", "role": role, "plane": plane,
            "loops": [poly_loop(tooth)], "pitch": pitch, "height": height,
            "left_handed": left, "gain": 0.1, "source": "test"}


def groove(plane=STANDARD, fid=2):
    """A ring groove 1 deep and 2 high near the far end of the core (clear of the thread)."""
    return {"id": fid, "name": "Groove ring", "type": "revolve", "role": "cut", "plane": plane,
            "loops": [poly_loop([(2.0, 18.5), (3.0, 18.5), (3.0, 19.5), (2.0, 19.5)])],
            "angle": 360.0, "gain": 0.1, "source": "test"}


GROOVE_VOLUME = math.pi * (3.0 ** 2 - 2.0 ** 2) * 1.0


def scaled(feature, s):
    """A FEATURE with every length multiplied by ``s`` (the part in metres or in microns)."""
    out = {**feature, "plane": {**feature["plane"],
                                "origin": [s * x for x in feature["plane"]["origin"]]},
           "loops": [poly_loop([(s * u, s * v) for u, v in lp["points2d"]])
                     for lp in feature["loops"]]}
    for key in ("pitch", "height"):
        if key in feature:
            out[key] = s * feature[key]
    return out


def model_of(features):
    return {"version": 1, "iou": 0.9, "bodies": [{"id": 0, "features": features, "iou": 0.9}]}


def clip(points, u_min=None, u_max=None):
    """The polygon ``points`` cut to ``u >= u_min`` or ``u <= u_max`` (Sutherland-Hodgman)."""
    keep = (lambda q: q[0] >= u_min) if u_min is not None else (lambda q: q[0] <= u_max)
    edge = u_min if u_min is not None else u_max
    out = []
    for a, b in zip(points, points[1:] + points[:1]):
        if keep(a):
            out.append(a)
        if keep(a) != keep(b):
            t = (edge - a[0]) / (b[0] - a[0])
            out.append((edge, a[1] + t * (b[1] - a[1])))
    return out


def pappus(points, turns):
    """Volume the polygon ``points`` ((u, v)) sweeps when screwed ``turns`` times round u = 0."""
    p = np.asarray(points, float)
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area = 0.5 * cross.sum()
    cu = ((p[:, 0] + q[:, 0]) * cross).sum() / (6.0 * area)
    return abs(area) * 2.0 * math.pi * cu * turns


CORE_VOLUME = math.pi * CORE_R ** 2 * CORE_L
THREAD_VOLUME = pappus(clip(TOOTH, u_min=CORE_R), HEIGHT / PITCH)


class HelixCase(DocumentTestCase):
    def build(self, features, mode="body"):
        return body.build_model(self.doc, model_of(features), mode=mode)

    def volume(self, shape):
        self.assertFalse(shape.isNull())
        self.assertTrue(shape.isValid())
        self.assertEqual(len(shape.Solids), 1)
        return sum(s.Volume for s in shape.Solids)

    def assertNear(self, value, expected, rel, what):
        self.assertLess(abs(value - expected), rel * abs(expected),
                        f"{what}: {value:.6g}, expected {expected:.6g}")

    def assertHand(self, shape, plane, left, inside_tooth=True):
        """The tooth (or the groove, ``inside_tooth`` False) at angle phi is at ``v + p phi /
        2 pi`` (right-handed) or ``v - p phi / 2 pi`` (left-handed); probed two turns in."""
        u, v = PROBE if inside_tooth else (3.15, 2.5)
        v += 2 * PITCH
        sign = -1.0 if left else 1.0

        def inside(theta, dv):
            return shape.isInside(point(plane, u, theta, v + dv),
                                  1e-7 * plane.get("scale", 1.0), False)

        want = inside_tooth
        for theta in (0, 90, 180, 270, -90):
            shift = sign * PITCH * theta / 360.0
            with self.subTest(theta=theta, left=left):
                self.assertEqual(inside(theta, shift), want)
                if theta % 180:
                    self.assertEqual(inside(theta, -shift), not want, "the other hand")
                self.assertEqual(inside(theta, shift + PITCH / 2.0), not want, "between turns")


class TestAdditiveHelix(HelixCase):
    def check_thread(self, plane, left):
        out = self.build([core(plane), helix(plane, left=left)])
        b = out["bodies"][0]
        feats = out["features"]
        self.assertTrue(all(f["ok"] for f in feats), feats)
        self.assertEqual(b.TypeId, "PartDesign::Body")
        obj = feats[1]["object"]
        self.assertEqual(obj.TypeId, "PartDesign::AdditiveHelix")
        self.assertEqual(obj.Label, "Helix thread")
        self.assertEqual(feats[1]["sketch"].Label, "Sketch Helix thread")
        self.assertIs(b.Tip, obj)
        self.assertEqual(feats[1]["solve"], 0)
        self.assertTrue(feats[1]["fully_constrained"])
        self.assertFalse(feats[1]["warnings"])  # no flip was needed on this version
        self.assertAlmostEqual(obj.Turns, HEIGHT / PITCH, places=9)
        self.assertEqual(obj.Mode, "pitch-height-angle")
        self.assertNear(self.volume(b.Shape) - CORE_VOLUME, THREAD_VOLUME, 0.01, "thread")
        self.assertNear(self.volume(b.Shape), CORE_VOLUME + THREAD_VOLUME, 0.001, "body")
        self.assertHand(b.Shape, plane, left)
        return obj

    def test_right_handed_thread(self):
        obj = self.check_thread(STANDARD, left=False)
        # the MODEL's hand is the physical one, as FreeCAD's
        self.assertFalse(obj.LeftHanded)
        self.assertFalse(obj.Reversed)

    def test_left_handed_thread(self):
        obj = self.check_thread(STANDARD, left=True)
        self.assertTrue(obj.LeftHanded)

    def test_turned_and_moved_plane(self):
        for left in (False, True):
            with self.subTest(left=left):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                self.check_thread(TURNED, left)

    def test_scales(self):
        """In metres the thread comes out 2.7 % (Body) / 3.8 % (Part) too large on 0.20.2 and
        1.0.0 alike (OCC's absolute tolerances against a tooth 6e-4 across: the tool alone
        is 0.2 % off, the rest comes with the boolean), so 5 % there, 1 % else."""
        for s in (1e-3, 1e3):
            for mode in ("body", "part"):
                with self.subTest(scale=s, mode=mode):
                    FreeCAD.closeDocument(self.doc.Name)
                    self.setUp()
                    out = self.build([scaled(core(), s), scaled(helix(), s)], mode=mode)
                    self.assertTrue(all(f["ok"] for f in out["features"]), out["features"])
                    v = self.volume(out["shape"])
                    self.assertNear(v - CORE_VOLUME * s ** 3, THREAD_VOLUME * s ** 3,
                                    0.05 if s < 1 else 0.01, "thread")
                    self.assertHand(out["shape"], {**STANDARD, "scale": s}, left=False)
                    self.assertEqual(out["features"][1]["warnings"], [])

    def test_helix_alone_and_a_short_one(self):
        # the first feature of a Body; and less than a turn (0.4 of one)
        for height in (HEIGHT, 0.6):
            with self.subTest(height=height):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                out = self.build([helix(height=height)])
                self.assertTrue(out["features"][0]["ok"], out["features"])
                expected = pappus(TOOTH, height / PITCH)
                self.assertNear(self.volume(out["bodies"][0].Shape), expected, 0.001, "helix")
                self.assertFalse(out["features"][0]["warnings"])

    def test_redesign_pitch_and_height(self):
        out = self.build([core(), helix()])
        b, obj = out["bodies"][0], out["features"][1]["object"]
        obj.Pitch = 2.0  # 7.5 turns over the same height
        self.doc.recompute()
        self.assertTrue(obj.isValid())
        self.assertAlmostEqual(obj.Turns, 7.5, places=9)
        thread = pappus(clip(TOOTH, u_min=CORE_R), HEIGHT / 2.0)
        self.assertNear(self.volume(b.Shape) - CORE_VOLUME, thread, 0.01, "pitch 2")
        obj.Pitch = PITCH
        obj.Height = 9.0  # 6 turns
        self.doc.recompute()
        self.assertTrue(obj.isValid())
        thread = pappus(clip(TOOTH, u_min=CORE_R), 9.0 / PITCH)
        self.assertNear(self.volume(b.Shape) - CORE_VOLUME, thread, 0.01, "height 9")
        bb = b.Shape.BoundBox  # the axis is model z: the thread now ends at 2 + 9 + 1
        self.assertLess(bb.XMax, 3.5 + 1e-6)
        self.assertFalse(b.Shape.isInside(point(STANDARD, PROBE[0], 0, PROBE[1] + 8 * PITCH),
                                          1e-7, False))

    def test_a_wrong_hand_or_direction_is_flipped(self):
        """Were a FreeCAD version to turn or grow the other way, the probe flips it back."""
        original = body._set_helix
        for prop in ("LeftHanded", "Reversed"):
            def wrong(obj, sk, feature, prop=prop):
                original(obj, sk, feature)
                setattr(obj, prop, not getattr(obj, prop))

            with self.subTest(prop=prop):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                body._set_helix = wrong
                try:
                    out = self.build([core(), helix()])
                finally:
                    body._set_helix = original
                f = out["features"][1]
                self.assertTrue(f["ok"], f)
                self.assertIn(f"flipped {prop}", " ".join(f["warnings"]))
                self.assertHand(out["bodies"][0].Shape, STANDARD, left=False)
                self.assertNear(self.volume(out["bodies"][0].Shape) - CORE_VOLUME,
                                THREAD_VOLUME, 0.01, prop)


class TestSubtractiveHelix(HelixCase):
    def test_cut_thread(self):
        r = 3.2  # the core's surface cuts the tooth: the groove is the tooth's part u <= 3.2
        for left in (False, True):
            with self.subTest(left=left):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                out = self.build([core(r=r), helix(left=left, role="cut")])
                feats = out["features"]
                self.assertTrue(all(f["ok"] for f in feats), feats)
                obj = feats[1]["object"]
                self.assertEqual(obj.TypeId, "PartDesign::SubtractiveHelix")
                self.assertEqual(obj.LeftHanded, left)
                removed = pappus(clip(TOOTH, u_max=r), HEIGHT / PITCH)
                v = self.volume(out["bodies"][0].Shape)
                self.assertNear(math.pi * r * r * CORE_L - v, removed, 0.01, "groove")
                self.assertHand(out["bodies"][0].Shape, STANDARD, left, inside_tooth=False)


class TestBadHelix(HelixCase):
    def test_bad_helices_are_left_out_and_the_rest_builds(self):
        cases = {
            "pitch must be > 0": helix(pitch=0.0),
            "height must be > 0": helix(height=-1.0),
            "not less than the pitch": helix(pitch=0.8),  # the tooth is 1.0 wide along v
            "helix axis": helix(tooth=[(-0.2, 2.0), (0.5, 2.5), (-0.2, 3.0)]),
            "left_handed must be": {**helix(), "left_handed": "yes"},
            "one profile loop": {**helix(), "loops": helix()["loops"] * 2},
        }
        for why, bad in cases.items():
            with self.subTest(why=why):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                out = self.build([core(), bad, groove()])
                feats = out["features"]
                self.assertFalse(feats[1]["ok"])
                self.assertIsNone(feats[1]["object"])
                self.assertIn(why, feats[1]["error"])
                self.assertTrue(feats[0]["ok"] and feats[2]["ok"], feats)
                b = out["bodies"][0]
                self.assertIs(b.Tip, feats[2]["object"])
                self.assertNear(self.volume(b.Shape), CORE_VOLUME - GROOVE_VOLUME, 1e-6, why)
                self.assertEqual([o.TypeId for o in b.Group if "Helix" in o.TypeId], [])

    def test_a_tooth_as_wide_as_the_pitch_is_refused(self):
        """Turns that touch fail OCC's boolean; 1e-4 of the pitch apart they build on 0.20.2
        and 1.0.0 (1e-5 only on 0.20.2): the gap asked for is 1e-3, tried at 2e-3. (In
        metres 1.0.0 fails with gaps of 3 % too: test_small_thread_close_turns.)"""
        for s in (1.0, 1e3):
            for pitch, ok in ((1.0, False), (1.0 / (1.0 - 2e-3), True)):  # the tooth is 1 wide
                for first in (False, True):
                    with self.subTest(scale=s, pitch=pitch, first=first):
                        FreeCAD.closeDocument(self.doc.Name)
                        self.setUp()
                        feats = ([] if first else [core()]) + [helix(pitch=pitch)]
                        f = self.build([scaled(x, s) for x in feats])["features"][-1]
                        self.assertEqual(f["ok"], ok, f["error"])
                        if not ok:
                            self.assertIn("not less than the pitch", f["error"])


    def test_small_thread_close_turns(self):
        """In metres, a tooth 2e-3 of the pitch narrower than it builds on 0.20.2 but not on
        1.0.0 (OCC: "Tool shape is not valid for boolean operation"; a first feature's helix
        is an invalid shape): either way the feature is built or reported and left out, and
        the Body stays valid with the core."""
        s = 1e-3
        out = self.build([scaled(core(), s), scaled(helix(pitch=1.0 / (1.0 - 2e-3)), s)])
        f = out["features"][1]
        self.assertTrue(out["features"][0]["ok"])
        b = out["bodies"][0]
        v = self.volume(b.Shape)
        if f["ok"]:
            self.assertGreater(v, CORE_VOLUME * s ** 3 * 1.01)
            self.assertIs(b.Tip, f["object"])
        else:
            self.assertIn("recompute failed", f["error"])
            self.assertIsNone(f["object"])
            self.assertIs(b.Tip, out["features"][0]["object"])
            self.assertNear(v, CORE_VOLUME * s ** 3, 1e-6, "core")


class TestPartMode(HelixCase):
    def test_part_mode_thread(self):
        for left in (False, True):
            with self.subTest(left=left):
                FreeCAD.closeDocument(self.doc.Name)
                self.setUp()
                out = self.build([core(), helix(left=left), groove()], mode="part")
                feats = out["features"]
                self.assertTrue(all(f["ok"] for f in feats), feats)
                result = out["bodies"][0]
                self.assertEqual(result.TypeId, "Part::Cut")
                v = self.volume(result.Shape)
                self.assertNear(v - CORE_VOLUME + GROOVE_VOLUME, THREAD_VOLUME, 0.01, "thread")
                self.assertHand(result.Shape, STANDARD, left)
                types = sorted(o.TypeId for o in self.doc.Objects)
                self.assertIn("Part::Helix", types)
                self.assertIn("Part::Sweep", types)
