"""The CAD part generator (issue 9): valid solids of the true volume, seeded, exported closed.

The volumes are recomputed here from ``info["dims"]`` by hand (not taken from the generator's
own ``volume_analytic``), so a part whose recorded dimensions do not match its solid fails.
"""

import json
import math
import os
import shutil
import tempfile
import unittest

import Mesh

from freecad_pcs.cad import partgen

SEEDS = (0, 1)
REL = 1e-6


def _circle(d):
    return math.pi * (d / 2.0) ** 2


def _frustum(h, r0, r1):
    return math.pi * h / 3.0 * (r0 * r0 + r0 * r1 + r1 * r1)


def volume_from_dims(kind, d):
    """The part's volume from its recorded dimensions, by hand (None where there is no form)."""
    if kind == "plate_holes":
        area = d["length"] * d["width"] - sum(_circle(h["diameter"]) for h in d["holes"])
        area -= (4 - math.pi) * d["corner_radius"] ** 2
        if d["slot"]:
            area -= d["slot"]["length"] * d["slot"]["width"] + _circle(d["slot"]["width"])
        return area * d["thickness"]
    if kind == "plate_pocket":
        p = d["pocket"]
        r = p["corner_radius"]
        pocket = (p["size"][0] * p["size"][1] - (4 - math.pi) * r * r) * p["depth"]
        holes = sum(_circle(h["diameter"]) for h in d["holes"]) * d["thickness"]
        return d["length"] * d["width"] * d["thickness"] - pocket - holes
    if kind == "block_bore":
        e = d["edge_size"]
        corner = e * e / 2.0 if d["edge"] == "chamfer" else (1 - math.pi / 4.0) * e * e
        along = d["height"] if d["bore_axis"] == "z" else d["width"]
        return ((d["length"] * d["width"] - 4 * corner) * d["height"]
                - _circle(d["bore_diameter"]) * along)
    if kind == "boss_plate":
        v = d["length"] * d["width"] * d["thickness"] + _circle(d["boss_diameter"]) * d[
            "boss_height"]
        if d["hole_diameter"]:
            v -= _circle(d["hole_diameter"]) * (d["thickness"] + d["boss_height"])
        return v
    if kind == "stepped_shaft":
        return sum(_circle(s["diameter"]) * s["length"] for s in d["steps"])
    if kind == "grooved_shaft":
        D = d["diameter"]
        v = _circle(D) * d["length"]
        for g in d["grooves"]:
            v -= (_circle(D) - _circle(D - 2 * g["depth"])) * g["width"]
        return v
    if kind == "tapered_cup":
        R0, R1, H = d["bottom_radius"], d["top_radius"], d["height"]
        t, b = d["wall"], d["bottom"]
        return _frustum(H, R0, R1) - _frustum(H - b, R0 + (R1 - R0) * b / H - t, R1 - t)
    if kind in ("hex_nut", "hex_nut_m"):
        s, r, c = d["across_flats"], d["bore_diameter"] / 2.0, d["bore_chamfer"]
        v = (math.sqrt(3.0) / 2.0 * s * s - math.pi * r * r) * d["thickness"]
        return v - 2 * math.pi * (r + c / 3.0) * c * c  # two chamfers, by Pappus
    if kind == "flange":
        T = d["thickness"]
        hub = d["hub"]
        height = T + (hub["height"] if hub else 0.0)
        v = _circle(d["diameter"]) * T - _circle(d["bore_diameter"]) * height
        v -= d["n_holes"] * _circle(d["hole_diameter"]) * T
        if hub:
            v += _circle(hub["diameter"]) * hub["height"]
        return v
    if kind == "elbow":
        return _circle(2 * d["tube_radius"]) * d["bend_radius"] * math.radians(d["angle"])
    if kind == "bent_tube":
        return _circle(2 * d["tube_radius"]) * (d["length_x"] + d["length_y"]
                                                + d["bend_radius"] * math.pi / 2.0)
    if kind == "spring":  # a tube's volume is its section times its path's length
        return _circle(2 * d["wire_radius"]) * d["turns"] * math.hypot(
            2 * math.pi * d["coil_radius"], d["pitch"])
    if kind == "wing":  # an oblique elliptic cone frustum
        k = d["taper"]
        return math.pi * d["chord"] * d["thickness"] / 4.0 * d["span"] / 3.0 * (1 + k + k * k)
    if kind == "l_bracket":
        t, f = d["thickness"], d["inner_fillet"]
        area = d["leg_x"] * t + (d["leg_z"] - t) * t + (1 - math.pi / 4.0) * f * f
        holes = d["holes_bottom"] + d["holes_side"]
        return area * d["width"] - sum(_circle(h["diameter"]) for h in holes) * t
    return None


def extents_from_dims(kind, d):
    """The bounding box's size (x, y, z) from the dimensions, or None."""
    if kind in ("plate_holes", "plate_pocket"):
        return d["length"], d["width"], d["thickness"]
    if kind == "block_bore":
        return d["length"], d["width"], d["height"]
    if kind == "boss_plate":
        return d["length"], d["width"], d["thickness"] + d["boss_height"]
    if kind == "stepped_shaft":
        D = max(s["diameter"] for s in d["steps"])
        return D, D, d["length"]
    if kind == "grooved_shaft":
        return d["diameter"], d["diameter"], d["length"]
    if kind == "tapered_cup":
        return 2 * d["top_radius"], 2 * d["top_radius"], d["height"]
    if kind in ("hex_nut", "hex_nut_m"):
        s = d["across_flats"]
        return 2 * s / math.sqrt(3.0), s, d["thickness"]
    if kind == "flange":
        hub = d["hub"]
        return d["diameter"], d["diameter"], d["thickness"] + (hub["height"] if hub else 0.0)
    if kind == "l_bracket":
        return d["leg_x"], d["width"], d["leg_z"]
    if kind == "elbow":
        r, R = d["tube_radius"], d["bend_radius"]
        return R + r, R + r, 2 * r
    if kind == "bent_tube":
        r, R = d["tube_radius"], d["bend_radius"]
        return d["length_x"] + R + r, R + d["length_y"] + r, 2 * r
    if kind == "wing":
        a0, k, sx = d["chord"] / 2.0, d["taper"], d["sweep"]
        x = max(a0, sx + k * a0) - min(-a0, sx - k * a0)
        return x, d["thickness"], d["span"]
    return None  # the spring: its tilted end faces'

#: Volume agreement (relative) of the solid with its dimensions: OCC sweeps a helix as a
#: B-spline surface (measured 1.3e-6 off), the rest is exact to rounding.
VOLUME_REL = {"spring": 1e-5}

#: Most triangles of a coarse export: a spring's 3-6 turns of a thin wire take more.
MAX_EXPORT_FACETS = {"spring": 20000}

#: How far a coarse export's volume may be from the solid's: a 1-3 mm wire drawn at 0.25 % of
#: a 70 mm part's diagonal is a 12-sided prism, 7-8 % smaller (measured); 3 % for the rest.
MESH_VOLUME_DELTA = {"spring": 0.1}


class PartGenTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.parts = {(k, s): partgen.make_part(k, s) for k in partgen.KINDS for s in SEEDS}
        cls.tmp = tempfile.mkdtemp(prefix="pcs-partgen-")

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.tmp, ignore_errors=True)

    def test_kinds(self):
        for kind in ("plate_holes", "plate_pocket", "block_bore", "boss_plate", "stepped_shaft",
                     "grooved_shaft", "tapered_cup", "hex_nut", "hex_nut_m", "flange",
                     "l_bracket", "elbow", "bent_tube", "spring", "wing"):
            self.assertIn(kind, partgen.KINDS)

    def test_one_valid_solid_of_the_true_volume(self):
        for (kind, seed), (shape, info) in self.parts.items():
            with self.subTest(kind=kind, seed=seed):
                self.assertTrue(shape.isValid())
                self.assertEqual(shape.ShapeType, "Solid")
                self.assertEqual(len(shape.Solids), 1)
                self.assertTrue(shape.isClosed())
                self.assertEqual(len(shape.Shells), 1)
                self.assertGreater(shape.Volume, 0)
                self.assertEqual(info["kind"], kind)
                self.assertEqual(info["seed"], seed)
                expected = volume_from_dims(kind, info["dims"])
                rel = VOLUME_REL.get(kind, REL)
                self.assertAlmostEqual(shape.Volume / expected, 1.0, delta=rel)
                self.assertAlmostEqual(info["volume_analytic"] / expected, 1.0, delta=REL)
                size = extents_from_dims(kind, info["dims"])
                if size is None:
                    self.assertEqual(kind, "spring")
                    continue
                b = shape.optimalBoundingBox()
                scale = max(size)
                for got, want in zip((b.XLength, b.YLength, b.ZLength), size):
                    self.assertAlmostEqual(got / scale, want / scale, delta=1e-6)

    def test_round_millimetre_dimensions(self):
        def numbers(value):
            if isinstance(value, dict):
                for item in value.values():
                    yield from numbers(item)
            elif isinstance(value, (list, tuple)):
                for item in value:
                    yield from numbers(item)
            elif isinstance(value, (int, float)) and not isinstance(value, bool):
                yield value

        for (kind, seed), (_, info) in self.parts.items():
            step = 0.1 if info["units"] == "mm" else 0.0001
            with self.subTest(kind=kind, seed=seed):
                values = list(numbers(info["dims"]))
                self.assertTrue(values)
                for value in values:
                    self.assertAlmostEqual(value / step, round(value / step), places=6)

    def test_different_seeds_different_dims(self):
        for kind in partgen.KINDS:
            with self.subTest(kind=kind):
                a = self.parts[(kind, SEEDS[0])][1]["dims"]
                b = self.parts[(kind, SEEDS[1])][1]["dims"]
                self.assertNotEqual(a, b)

    def test_same_seed_same_part_and_files(self):
        for kind in partgen.KINDS:
            with self.subTest(kind=kind):
                shape, info = partgen.make_part(kind, SEEDS[0])
                self.assertEqual(info, self.parts[(kind, SEEDS[0])][1])
                self.assertEqual(shape.Volume, self.parts[(kind, SEEDS[0])][0].Volume)
                first = os.path.join(self.tmp, "same_a")
                second = os.path.join(self.tmp, "same_b")
                partgen.export_part(shape, info, first)
                partgen.export_part(*self.parts[(kind, SEEDS[0])], second)
                name = f"{kind}_{SEEDS[0]}.stl"
                with open(os.path.join(first, name), "rb") as a, \
                        open(os.path.join(second, name), "rb") as b:
                    self.assertEqual(a.read(), b.read())

    def _check_mesh_file(self, path, volume, bbox, delta=0.03):
        mesh = Mesh.Mesh(path)
        self.assertGreater(mesh.CountFacets, 0)
        self.assertTrue(mesh.isSolid())
        self.assertFalse(mesh.hasNonManifolds())
        self.assertAlmostEqual(mesh.Volume / volume, 1.0, delta=delta)
        b = mesh.BoundBox
        diag = math.dist(bbox[:3], bbox[3:])
        for got, want in zip((b.XMin, b.YMin, b.ZMin, b.XMax, b.YMax, b.ZMax), bbox):
            self.assertLess(abs(got - want), 0.01 * diag)
        try:
            import trimesh
        except ImportError:
            return mesh
        tm = trimesh.load(path, force="mesh")
        self.assertTrue(tm.is_watertight)
        self.assertAlmostEqual(abs(tm.volume) / volume, 1.0, delta=delta)
        return mesh

    def test_export_reloads_closed_of_the_solid_volume(self):
        folder = os.path.join(self.tmp, "export")
        for (kind, seed), (shape, info) in self.parts.items():
            # shape.tessellate on the part in metres takes ~20-40 s (and ~10k triangles, where
            # meshFromShape gives ~130) on FreeCAD 0.20.2: tried on the millimetre parts only.
            methods = ("meshpart", "tessellate") if info["units"] == "mm" else ("meshpart",)
            for method in methods:
                with self.subTest(kind=kind, seed=seed, method=method):
                    doc = partgen.export_part(shape, info, os.path.join(folder, method),
                                              method=method)
                    stem = os.path.join(folder, method, f"{kind}_{seed}")
                    for ext in (".stl", ".brep", ".json"):
                        self.assertTrue(os.path.isfile(stem + ext), stem + ext)
                    with open(stem + ".json", encoding="utf-8") as handle:
                        self.assertEqual(json.load(handle), json.loads(json.dumps(doc)))
                    self.assertEqual(doc["volume"], shape.Volume)
                    self.assertEqual(doc["units"], info["units"])
                    mesh = self._check_mesh_file(stem + ".stl", shape.Volume, doc["bbox"],
                                                 MESH_VOLUME_DELTA.get(kind, 0.03))
                    self.assertEqual(doc["stl_faces"], mesh.CountFacets)
                    if method == "meshpart":  # coarse: an export, not a fine mesh
                        self.assertLess(mesh.CountFacets, MAX_EXPORT_FACETS.get(kind, 3000))
                    import Part

                    brep = Part.Shape()
                    brep.read(stem + ".brep")
                    self.assertAlmostEqual(brep.Volume / shape.Volume, 1.0, delta=1e-9)

    def test_deflection_sets_the_coarseness(self):
        shape, _ = self.parts[("tapered_cup", 0)]
        diag = shape.BoundBox.DiagonalLength
        coarse = partgen.tessellate(shape, 0.005 * diag)
        fine = partgen.tessellate(shape, 0.001 * diag)
        self.assertGreater(fine.CountFacets, coarse.CountFacets)
        self.assertLess(abs(fine.Volume - shape.Volume), abs(coarse.Volume - shape.Volume))

    def test_metre_nut_is_six_millimetres_across(self):
        for seed in SEEDS:
            shape, info = self.parts[("hex_nut_m", seed)]
            with self.subTest(seed=seed):
                self.assertEqual(info["units"], "m")
                b = shape.BoundBox
                self.assertAlmostEqual(b.YLength, 0.006, delta=1e-9)
                self.assertAlmostEqual(b.XLength, 0.012 / math.sqrt(3.0), delta=1e-9)
                self.assertLess(b.ZLength, 0.004)
                doc = partgen.export_part(shape, info, os.path.join(self.tmp, "metre"))
                mesh = Mesh.Mesh(os.path.join(self.tmp, "metre", doc["stl"]))
                self.assertAlmostEqual(mesh.BoundBox.YLength, 0.006, delta=1e-5)
                self.assertTrue(mesh.isSolid())
        mm = self.parts[("hex_nut", SEEDS[0])][0].BoundBox.YLength
        self.assertGreater(mm, 5.0)

    def test_bad_arguments(self):
        with self.assertRaises(ValueError):
            partgen.make_part("gear", 0)
        with self.assertRaises(ValueError):
            partgen.make_part("flange", -1)
        shape = self.parts[("flange", 0)][0]
        with self.assertRaises(ValueError):
            partgen.tessellate(shape, 0.0)
        with self.assertRaises(ValueError):
            partgen.tessellate(shape, 0.1, method="fine")


if __name__ == "__main__":
    unittest.main()
