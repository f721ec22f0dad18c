"""Turned parts of FreeCAD's own tessellation come back with their designed sizes (issue 11).

A flange, a stepped shaft and a thin-walled tapered cup are made by the part generator and
tessellated as its STL export does (``MeshPart``, 0.25 % of the diagonal, 0.5 rad): the
chords of their turned faces sit inside them, so a profile read off the facets is small (the
flange's 28 mm bore came back 27.82, the cup's cone as four kinked lines). The engine's
revolve profile, refitted to the vertices (``compose._fit_revolved_lines``) and snapped, must
hold every designed radius and height exactly, as one line per turned face.
"""

import unittest

import numpy as np

from freecad_pcs.cad import partgen
from freecad_pcs.engine import compose


def _composed(kind, seed):
    shape, info = partgen.make_part(kind, seed)
    mesh = partgen.tessellate(shape)
    v = np.array([[p.x, p.y, p.z] for p in mesh.Points], dtype=float)
    f = np.array([list(t) for t in mesh.Topology[1]], dtype=np.int64)
    v, f = compose.prepare_for_compose(v, f)
    return compose.compose(v, f), info


def _profile(model):
    """The revolve features' profile corners (r, z) in world units, the sketch's frame."""
    (body,) = model["bodies"]
    revs = [ft for ft in body["features"] if ft["type"] == "revolve"]
    assert len(revs) == 1, [ft["name"] for ft in body["features"]]
    (lp,) = revs[0]["loops"]
    segs = lp["primitive"]["segments"]
    assert all(sg["type"] == "line" for sg in segs)
    return np.array([sg["start"] for sg in segs]), revs[0]


class TurnedDims(unittest.TestCase):
    def assertCorner(self, pts, r, z):
        d = np.hypot(pts[:, 0] - r, np.abs(pts[:, 1]) - z)
        self.assertLess(float(d.min()), 1e-5, f"no corner at r={r}, z={z} in {pts.tolist()}")

    def test_flange_bore_hub_and_rim(self):
        model, info = _composed("flange", 1)
        d = info["dims"]
        self.assertEqual(d["hub"], {"diameter": 36.0, "height": 21.0})  # the seed's part
        pts, rev = _profile(model)
        T, H = d["thickness"], d["thickness"] + d["hub"]["height"]
        self.assertEqual(len(pts), 6)
        for r, z in [(d["diameter"] / 2, 0.0), (d["diameter"] / 2, T), (18.0, T), (18.0, H),
                     (d["bore_diameter"] / 2, H), (d["bore_diameter"] / 2, 0.0)]:
            self.assertCorner(pts, r, z)

    def test_stepped_shaft_steps(self):
        model, info = _composed("stepped_shaft", 0)
        pts, _ = _profile(model)
        for step in info["dims"]["steps"]:
            r = step["diameter"] / 2
            self.assertCorner(pts, r, step["z0"])
            self.assertCorner(pts, r, step["z0"] + step["length"])

    def test_thin_tapered_cup_is_two_cones(self):
        # wall 1 mm: the outer cone's facets and the inner one's lie within a band of each
        # other; only those facing the line's own side count
        model, info = _composed("tapered_cup", 1)
        d = info["dims"]
        self.assertEqual(d["wall"], 1.0)
        pts, _ = _profile(model)
        self.assertEqual(len(pts), 6)  # bottom, outer cone, rim, inner cone, floor, axis
        self.assertCorner(pts, d["bottom_radius"], 0.0)
        self.assertCorner(pts, d["top_radius"], d["height"])
        self.assertCorner(pts, d["top_radius"] - d["wall"], d["height"])
        slope = (d["top_radius"] - d["bottom_radius"]) / d["height"]
        ra = d["bottom_radius"] + slope * d["bottom"] - d["wall"]
        d_in = np.hypot(pts[:, 0] - ra, np.abs(pts[:, 1]) - d["bottom"]).min()
        self.assertLess(float(d_in), 1e-5)  # 19.7778: not a round value, the cone's own


if __name__ == "__main__":
    unittest.main()
