"""Pipe, Loft and partial Revolution features of a MODEL (a set's sweep, loft or arc) built as
PartDesign AdditivePipe / SubtractivePipe / AdditiveLoft / Revolution and in Part mode.

The MODEL dicts are written by hand in the layout of the engine's ``setcands`` stage. Volumes
are the closed forms: a tube is its section times its path's length (Pappus), a loft between
two parallel circles a cone frustum, a revolution by ``a`` radians ``a x area x centroid
radius``. A partial revolution turns from the sketch's ``xdir`` (``e_u``) towards ``e_w = e_v
x e_u`` (``e_v = normal x xdir``, the sketch's V axis): probed at half its angle.
"""

import math

import FreeCAD
import numpy as np
from pcs_testing import DocumentTestCase

from freecad_pcs.cad import body

R = 3.0  # the tube's radius


def circle(r=R, c=(0.0, 0.0)):
    pts = [(c[0] + r * math.cos(t), c[1] + r * math.sin(t))
           for t in np.linspace(0, 2 * math.pi, 48, endpoint=False)]
    return {"points2d": [list(p) for p in pts],
            "primitive": {"type": "circle", "center2d": list(c), "radius": r}}


def smooth_circle(r, n=32):
    pts = [(r * math.cos(t), r * math.sin(t)) for t in np.linspace(0, 2 * math.pi, n,
                                                                   endpoint=False)]
    return {"points2d": [list(p) for p in pts], "primitive": None, "smooth": True}


def arc_path(bend=20.0, straight=30.0, z=0.0, lift=0.0, n=40):
    """A line along +x from the origin, then a quarter circle of radius ``bend`` turning to +y
    (rising by ``lift`` along z over the quarter: a 3D path when > 0)."""
    pts = [(x, 0.0, z) for x in np.linspace(0.0, straight, 8)]
    for t in np.linspace(0.0, math.pi / 2, n)[1:]:
        pts.append((straight + bend * math.sin(t), bend * (1 - math.cos(t)),
                    z + lift * t / (math.pi / 2)))
    return [list(map(float, p)) for p in pts]


def path_length(path):
    p = np.asarray(path)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def pipe(path, role="add", r=R, fid=0, name="Pipe body"):
    # the profile's plane at the path's start, its normal the path's first direction
    p = np.asarray(path)
    t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    x = np.cross(t, [0.0, 0.0, 1.0])
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    return {"id": fid, "name": name, "type": "pipe", "role": role,
            "plane": {"origin": list(p[0]), "normal": t.tolist(), "xdir": x.tolist()},
            "loops": [circle(r)], "path": path, "gain": 0.5, "source": "test"}


def loft(r0=10.0, r1=5.0, h=20.0, fid=0, smooth=False):
    lp = (lambda r: smooth_circle(r)) if smooth else (lambda r: circle(r))
    plane = lambda z: {"origin": [0.0, 0.0, z], "normal": [0.0, 0.0, 1.0],  # noqa: E731
                       "xdir": [1.0, 0.0, 0.0]}
    return {"id": fid, "name": "Loft body", "type": "loft", "role": "add", "plane": plane(0.0),
            "loops": [lp(r0)], "sections": [{"plane": plane(h), "loops": [lp(r1)]}],
            "ruled": False, "gain": 0.5, "source": "test"}


def frustum(h, r0, r1):
    return math.pi * h / 3.0 * (r0 * r0 + r0 * r1 + r1 * r1)


def block(size=(60.0, 40.0, 10.0), z=-5.0, fid=0):
    a, b, _ = size
    pts = [(-10.0, -10.0), (a - 10.0, -10.0), (a - 10.0, b - 10.0), (-10.0, b - 10.0)]
    return {"id": fid, "name": "Pad base", "type": "extrude", "role": "add",
            "plane": {"origin": [0.0, 0.0, z], "normal": [0.0, 0.0, 1.0],
                      "xdir": [1.0, 0.0, 0.0]},
            "loops": [{"points2d": [list(p) for p in pts], "primitive": None}],
            "length": size[2], "gain": 0.5, "source": "test"}


ARC_PLANE = {"origin": [0.0, 0.0, 0.0], "normal": [0.0, -1.0, 0.0], "xdir": [1.0, 0.0, 0.0]}
ARC_PROFILE = [(10.0, 0.0), (20.0, 0.0), (20.0, 5.0), (10.0, 5.0)]  # (u, v), v along +z


def arc_revolve(angle, plane=ARC_PLANE):
    return {"id": 0, "name": "Revolution body", "type": "revolve", "role": "add",
            "plane": plane, "loops": [{"points2d": [list(p) for p in ARC_PROFILE],
                                       "primitive": None}],
            "angle": angle, "gain": 0.5, "source": "test"}


def model_of(features):
    return {"version": 1, "iou": 0.9, "bodies": [{"id": 0, "features": features, "iou": 0.9}]}


class Case(DocumentTestCase):
    def build(self, features, mode="body"):
        return body.build_model(self.doc, model_of(features), mode=mode)

    def solid(self, out):
        shape = out["bodies"][0].Shape
        self.assertFalse(shape.isNull())
        self.assertTrue(shape.isValid())
        self.assertEqual(len(shape.Solids), 1)
        return shape

    def assertNear(self, value, expected, rel, what):
        self.assertLess(abs(value - expected), rel * abs(expected),
                        f"{what}: {value:.6g}, expected {expected:.6g}")


class TestPipe(Case):
    def test_planar_path_is_a_sketch_in_the_body(self):
        path = arc_path()
        out = self.build([pipe(path)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        obj = f["object"]
        self.assertEqual(obj.TypeId, "PartDesign::AdditivePipe")
        self.assertEqual(obj.Label, "Pipe body")
        spine = obj.Spine[0]
        self.assertEqual(spine.TypeId, "Sketcher::SketchObject")
        self.assertEqual(spine.Label, "Sketch path Pipe body")
        self.assertIn(spine, out["bodies"][0].Group)
        self.assertTrue(f["fully_constrained"])
        shape = self.solid(out)
        self.assertNear(shape.Volume, math.pi * R * R * path_length(path), 0.01, "tube")
        # the tube's centre line: the path's end, within the wire radius of its end face
        end = FreeCAD.Vector(*path[-1])
        self.assertLess(shape.distToShape(Part_vertex(end))[0], 1e-6)  # its end face holds it

    def test_a_path_of_a_line_and_an_arc_is_drawn_so(self):
        """The bent rod's path, a line into a quarter circle of radius 20: a sketch of a line
        and an arc, tangent, its Radius a dimension the designer changes (the path follows,
        the tube's volume with it)."""
        path = arc_path(bend=20.0, straight=30.0)
        out = self.build([pipe(path)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        spine = f["object"].Spine[0]
        kinds = [type(g).__name__ for g in spine.Geometry]
        self.assertEqual(kinds, ["LineSegment", "ArcOfCircle"], kinds)
        self.assertTrue(any(c.Type == "Tangent" for c in spine.Constraints))
        (radius,) = [c for c in spine.Constraints if c.Name == "Radius"]
        self.assertAlmostEqual(radius.Value, 20.0, delta=0.05)
        length = 30.0 + 20.0 * math.pi / 2
        self.assertNear(self.solid(out).Volume, math.pi * R * R * length, 0.01, "tube")
        spine.setDatum("Radius", FreeCAD.Units.Quantity(30.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertNear(self.solid(out).Volume, math.pi * R * R * (30.0 + 30.0 * math.pi / 2),
                        0.01, "the bend redesigned")

    def test_the_engine_s_fitted_chain_is_drawn_as_given(self):
        """A path the engine fitted and snapped (``path_sketch``: line 20, arc R 39 by 90
        degrees, line 45, tangent; the sketch starts at its origin along +x): drawn as those
        three pieces with exactly those values as its dimensions, fully constrained; the
        tube's volume is the wire's length times its section; a Length redesigned moves it."""
        from freecad_pcs.engine.pathfit import chain_points

        segs = [{"type": "line", "start": [0.0, 0.0], "end": [20.0, 0.0], "tangent": True},
                {"type": "arc", "start": [20.0, 0.0], "end": [59.0, 39.0],
                 "center": [20.0, 39.0], "radius": 39.0, "ccw": True, "tangent": True},
                {"type": "line", "start": [59.0, 39.0], "end": [59.0, 84.0], "tangent": False}]
        plane = {"origin": [5.0, 6.0, 7.0], "normal": [0.0, 0.0, 1.0], "xdir": [1.0, 0.0, 0.0]}
        path = chain_points(segs, plane, 2.0)
        # the engine's centroid path beside it, off by a little (what the fit corrected)
        ft = pipe([list(np.add(p, [0.0, 0.2, 0.0])) for p in path])
        ft["path"] = path
        ft["plane"]["origin"] = path[0]
        ft["path_sketch"] = {"plane": plane, "segments": segs, "sigma": 0.0, "radius": R}
        out = self.build([ft])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        self.assertTrue(f["fully_constrained"])
        spine = f["object"].Spine[0]
        kinds = [type(g).__name__ for g in spine.Geometry]
        self.assertEqual(kinds, ["LineSegment", "ArcOfCircle", "LineSegment"], kinds)
        named = {c.Name: c.Value for c in spine.Constraints if c.Name}
        self.assertAlmostEqual(named["Radius"], 39.0, places=6)
        lengths = sorted(v for k, v in named.items() if k.startswith("Length"))
        for got, want in zip(lengths, [20.0, 45.0]):
            self.assertAlmostEqual(got, want, places=6)
        self.assertEqual(len(lengths), 2)
        start = spine.Placement.multVec(spine.Geometry[0].StartPoint)
        self.assertLess((start - FreeCAD.Vector(5.0, 6.0, 7.0)).Length, 1e-6)
        wire = 20.0 + 45.0 + 39.0 * math.pi / 2
        self.assertNear(self.solid(out).Volume, math.pi * R * R * wire, 0.002, "tube")
        name = [k for k, v in named.items() if k.startswith("Length") and abs(v - 45.0) < 1e-6]
        spine.setDatum(name[0], FreeCAD.Units.Quantity(60.0, FreeCAD.Units.Length))
        self.doc.recompute()
        self.assertNear(self.solid(out).Volume, math.pi * R * R * (wire + 15.0), 0.002,
                        "the second leg redesigned")

    def test_3d_path_is_bound_into_the_body(self):
        path = arc_path(lift=12.0)
        out = self.build([pipe(path)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        spine = f["object"].Spine[0]
        self.assertEqual(spine.TypeId, "PartDesign::SubShapeBinder")
        self.assertIn(spine, out["bodies"][0].Group)
        shape = self.solid(out)
        self.assertNear(shape.Volume, math.pi * R * R * path_length(path), 0.01, "tube")

    def test_subtractive_pipe_cuts_a_channel(self):
        path = arc_path(bend=15.0, straight=20.0, z=0.0)
        cut = pipe(path, role="cut", r=2.0, fid=1, name="Subtractive pipe")
        out = self.build([block(), cut])
        self.assertTrue(all(f["ok"] for f in out["features"]), out["features"])
        self.assertEqual(out["features"][1]["object"].TypeId, "PartDesign::SubtractivePipe")
        shape = self.solid(out)
        # the block spans x -10..50, y -10..30, z -5..5: the channel (z = 0) is inside it
        self.assertNear(shape.Volume, 60 * 40 * 10 - math.pi * 4 * path_length(path), 0.001,
                        "block less channel")
        self.assertFalse(shape.isInside(FreeCAD.Vector(10.0, 0.0, 0.0), 1e-7, False))
        self.assertTrue(shape.isInside(FreeCAD.Vector(10.0, 0.0, 2.5), 1e-7, False))

    def test_a_leaning_profile_with_its_seam_askew_builds(self):
        """The engine's profile plane is its first station's: a little off the path's start
        tangent, its x axis anywhere round it. OCC refused such a rod (seam 45 degrees from
        the path's plane, 0.4 degrees of lean); squared to the path, seam in or across the
        path's plane, it builds, and the profile stays where it was."""
        path = [[p[0], p[1], 6.0] for p in arc_path(bend=25.0, straight=40.0)]
        ft = pipe(path, r=6.0)
        lean = math.radians(0.4)
        ft["plane"]["normal"] = [math.cos(lean), math.sin(lean), 0.0]
        ft["plane"]["xdir"] = [0.0, math.sqrt(0.5), math.sqrt(0.5)]
        ft["loops"] = [circle(6.0)]
        out = self.build([ft])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        self.assertNear(self.solid(out).Volume, math.pi * 36.0 * path_length(path), 0.01,
                        "tube")
        sk = f["sketch"]
        self.assertLess((sk.Placement.Base - FreeCAD.Vector(*path[0])).Length, 1e-9)
        n = sk.Placement.Rotation.multVec(FreeCAD.Vector(0, 0, 1))
        self.assertLess(n.getAngle(FreeCAD.Vector(1, 0, 0)), 1e-6)  # square to the path

    def test_redesign_the_wire(self):
        path = arc_path()
        out = self.build([pipe(path)])
        f = out["features"][0]
        sk = f["sketch"]
        before = self.solid(out).Volume
        sk.setDatum("Radius", FreeCAD.Units.Quantity(2.0, FreeCAD.Units.Length))
        self.doc.recompute()
        after = self.solid(out).Volume
        self.assertNear(after / before, (2.0 / R) ** 2, 0.01, "volume ratio")

    def test_part_mode(self):
        path = arc_path(lift=5.0)
        out = self.build([pipe(path)], mode="part")
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        self.assertEqual(out["bodies"][0].TypeId, "Part::Sweep")
        self.assertNear(self.solid(out).Volume, math.pi * R * R * path_length(path), 0.01,
                        "tube")

    def test_bad_pipes_are_left_out_and_the_rest_builds(self):
        bad = [pipe(arc_path()) for _ in range(3)]
        bad[0]["path"] = [[0.0, 0.0, 0.0]]
        bad[1]["path"] = [[0.0, 0.0, 0.0], [float("nan"), 0.0, 0.0]]
        bad[2]["path"] = "along x"
        for k, ft in enumerate(bad):
            ft["id"] = k + 1
        out = self.build([block()] + bad)
        feats = out["features"]
        self.assertTrue(feats[0]["ok"])
        for f in feats[1:]:
            self.assertFalse(f["ok"])
            self.assertIn("path", f["error"])
        self.solid(out)


def Part_vertex(v):
    import Part

    return Part.Vertex(v)


class TestLoft(Case):
    def test_loft_of_two_circles_is_a_frustum(self):
        out = self.build([loft()])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        obj = f["object"]
        self.assertEqual(obj.TypeId, "PartDesign::AdditiveLoft")
        self.assertEqual(len(obj.Sections), 1)
        self.assertEqual(f["sketch"].Label, "Sketch Loft body")
        sec = obj.Sections[0]
        sec = sec[0] if isinstance(sec, tuple) else sec
        self.assertEqual(sec.Label, "Sketch Loft body 2")
        self.assertIn(sec, out["bodies"][0].Group)
        self.assertNear(self.solid(out).Volume, frustum(20.0, 10.0, 5.0), 0.005, "frustum")

    def test_smooth_sections_and_redesign(self):
        out = self.build([loft(smooth=True)])
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        self.assertEqual(f["drawn"], ["bspline-interpolated"])
        self.assertNear(self.solid(out).Volume, frustum(20.0, 10.0, 5.0), 0.01, "frustum")
        # the designer moves the top section up: the loft follows
        sec = f["object"].Sections[0]
        sec = sec[0] if isinstance(sec, tuple) else sec
        sec.Placement.Base = FreeCAD.Vector(0, 0, 30.0)
        sec.Placement = sec.Placement
        self.doc.recompute()
        self.assertNear(self.solid(out).Volume, frustum(30.0, 10.0, 5.0), 0.01, "taller")

    def test_a_ruled_loft_is_straight_between_its_sections(self):
        # circles r 10, 5, 10 at z 0, 20, 40 (the composition's loft through a free-form
        # part's slices is ruled): two frustums exactly; smooth, the surface bulges past
        # the middle section
        ft = loft()
        ft["sections"].append({"plane": {"origin": [0.0, 0.0, 40.0], "normal": [0, 0, 1.0],
                                         "xdir": [1.0, 0.0, 0.0]}, "loops": [circle(10.0)]})
        ft["ruled"] = True
        for mode in ("body", "part"):
            with self.subTest(mode=mode):
                out = self.build([ft], mode=mode)
                f = out["features"][0]
                self.assertTrue(f["ok"], f)
                self.assertTrue(f["object"].Ruled if mode == "body"
                                else out["bodies"][0].Ruled)
                self.assertNear(self.solid(out).Volume, 2 * frustum(20.0, 10.0, 5.0), 0.005,
                                "two frustums")

    def test_part_mode(self):
        out = self.build([loft()], mode="part")
        self.assertTrue(out["features"][0]["ok"], out["features"])
        self.assertEqual(out["bodies"][0].TypeId, "Part::Loft")
        self.assertNear(self.solid(out).Volume, frustum(20.0, 10.0, 5.0), 0.005, "frustum")

    def test_bad_lofts_are_left_out(self):
        a, b, c = loft(), loft(), loft()
        del a["sections"]
        b["sections"][0]["loops"] = b["sections"][0]["loops"] * 2
        c["sections"][0]["loops"] = [{"points2d": [[0, 0], [1, 0]], "primitive": None}]
        for k, ft in enumerate((a, b, c)):
            ft["id"] = k
        out = self.build([a, b, c])
        errors = [f["error"] for f in out["features"]]
        self.assertTrue(all(not f["ok"] for f in out["features"]), errors)
        self.assertIn("section", errors[0])
        self.assertIn("one loop", errors[1])
        self.assertIn("section 2", errors[2])


class TestPartialRevolution(Case):
    def check(self, out, angle, plane=ARC_PLANE):
        f = out["features"][0]
        self.assertTrue(f["ok"], f)
        shape = self.solid(out)
        area, cu = 10.0 * 5.0, 15.0
        self.assertNear(shape.Volume, math.radians(angle) * area * cu, 0.001, "volume")
        o = np.asarray(plane["origin"], float)
        eu = np.asarray(plane["xdir"], float)
        ev = np.cross(np.asarray(plane["normal"], float), eu)
        ew = np.cross(ev, eu)

        def at(theta_deg):
            t = math.radians(theta_deg)
            return FreeCAD.Vector(*(o + 15 * math.cos(t) * eu + 15 * math.sin(t) * ew
                                    + 2.5 * ev))

        # inside a little way round towards e_w, not as far round the other way (for an
        # angle over 180 degrees, half of it is inside turned either way)
        phi = min(angle, 360.0 - angle) / 2.0
        self.assertTrue(shape.isInside(at(phi), 1e-7, False), "towards e_w")
        self.assertFalse(shape.isInside(at(-phi), 1e-7, False), "the other way")
        return f

    def test_quarter_turn_towards_e_w(self):
        self.check(self.build([arc_revolve(90.0)]), 90.0)

    def test_turned_plane_and_three_quarters(self):
        n = np.array([2.0, -1.0, 2.0]) / 3.0
        x = np.cross(n, [0.0, 0.0, 1.0])
        plane = {"origin": [4.0, 5.0, -6.0], "normal": n.tolist(),
                 "xdir": (x / np.linalg.norm(x)).tolist()}
        self.check(self.build([arc_revolve(270.0, plane)]), 270.0, plane)

    def test_part_mode(self):
        self.check(self.build([arc_revolve(120.0)], mode="part"), 120.0)


class TestAlternative(Case):
    """A body whose sweeps give no solid is built from its alternative (the composition
    without the sets' features, MODEL ``bodies[i]["alternative"]``)."""

    def model(self):
        bad = loft()
        bad["sections"][0]["loops"] = [{"points2d": [[0, 0], [1, 0]], "primitive": None}]
        alt = block(fid=7)
        return {"version": 1, "bodies": [{"id": 0, "features": [bad], "iou": 0.9,
                                          "alternative": {"features": [alt], "iou": 0.8}}]}

    def check(self, mode):
        out = body.build_model(self.doc, self.model(), mode=mode)
        feats = out["features"]
        self.assertEqual([f["ok"] for f in feats], [False, True], feats)
        self.assertIn("alternative", " ".join(feats[0]["warnings"]))
        self.assertEqual(feats[1]["id"], 7)
        self.assertNear(self.solid(out).Volume, 60 * 40 * 10, 1e-9, "the alternative's block")
        bodies = [o for o in self.doc.Objects if o.TypeId == "PartDesign::Body"]
        self.assertEqual(len(bodies), 1 if mode == "body" else 0)

    def test_body_mode(self):
        self.check("body")

    def test_part_mode(self):
        self.check("part")

    def test_a_good_body_keeps_its_features(self):
        m = self.model()
        m["bodies"][0]["features"] = [loft()]
        out = body.build_model(self.doc, m)
        self.assertEqual([f["ok"] for f in out["features"]], [True])
        self.assertNear(self.solid(out).Volume, frustum(20.0, 10.0, 5.0), 0.005, "the loft")


class TestReportedVolume(Case):
    def test_the_tessellation_corrects_a_low_occ_volume(self):
        from freecad_pcs import headless

        self.assertEqual(headless.reported_volume(100.0, 101.0), (100.0, None))
        self.assertEqual(headless.reported_volume(100.0, 90.0), (100.0, None))  # chords
        self.assertEqual(headless.reported_volume(100.0, None), (100.0, None))
        vol, note = headless.reported_volume(7831.0, 9080.0)
        self.assertEqual(vol, 9080.0)
        self.assertIn("7831", note)

    def test_agreement_measures_the_tessellation_volume(self):
        import Mesh
        import Part

        from freecad_pcs import headless

        box = Part.makeBox(10, 20, 30)
        mesh_obj = self.doc.addObject("Mesh::Feature", "M")
        mesh_obj.Mesh = Mesh.Mesh(box.tessellate(0.1))
        agree, _ = headless._agreement(mesh_obj, box)
        self.assertAlmostEqual(agree["model_volume"], 6000.0, places=6)
        self.assertGreater(agree["iou"], 0.99)
