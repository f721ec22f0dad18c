"""A pipe's path fitted to the mesh as lines and arcs (pathfit.refine_path) and snapped to
its designed values (segment.snap_path), on a bent rod tessellated as a CAD export is."""

import math

import numpy as np
import pytest

from freecad_pcs.engine import pathfit
from freecad_pcs.engine.segment import snap_path
from freecad_pcs.engine.snap import Snapper

R_TUBE, BEND, L1, L2 = 8.0, 39.0, 45.0, 20.0


def centre_line(s):
    """Point and tangent at arc length ``s`` of the rod's centre line (in z = 8): a line
    along +x from the origin, a quarter turn of radius BEND to +y, a line along +y."""
    arc = BEND * math.pi / 2
    if s <= L1:
        return np.array([s, 0.0]), np.array([1.0, 0.0])
    if s <= L1 + arc:
        t = (s - L1) / BEND
        return (np.array([L1 + BEND * math.sin(t), BEND * (1 - math.cos(t))]),
                np.array([math.cos(t), math.sin(t)]))
    return np.array([L1 + BEND, BEND + (s - L1 - arc)]), np.array([0.0, 1.0])


def bent_rod(ring=24, bend_steps=9):
    """The rod as a CAD export tessellates it: rings at the ends of the straight legs and
    every 10 degrees round the bend, every vertex on the exact surface, fan caps."""
    arc = BEND * math.pi / 2
    stations = [0.0] + list(L1 + np.linspace(0, arc, bend_steps + 1)) + [L1 + arc + L2]
    verts, faces = [], []
    z0 = 8.0
    for s in stations:
        c, t = centre_line(s)
        nrm = np.array([-t[1], t[0], 0.0])
        for k in range(ring):
            a = 2 * math.pi * k / ring
            verts.append([c[0], c[1], z0] + R_TUBE * (math.cos(a) * nrm
                                                      + math.sin(a) * np.array([0, 0, 1.0])))
    n = len(stations)
    for i in range(n - 1):
        for k in range(ring):
            a, b = i * ring + k, i * ring + (k + 1) % ring
            c, d = a + ring, b + ring
            faces += [[a, c, b], [b, c, d]]
    for i, sign in ((0, -1), (n - 1, 1)):
        c, _ = centre_line(stations[i])
        verts.append([c[0], c[1], z0])
        centre = len(verts) - 1
        for k in range(ring):
            a, b = i * ring + k, i * ring + (k + 1) % ring
            faces.append([centre, b, a] if sign < 0 else [centre, a, b])
    return np.asarray(verts), np.asarray(faces)


def rod_faces():
    """The rod's vertices and its faces' normals, centroids and areas."""
    v, f = bent_rod()
    tri = v[f]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    fa = 0.5 * np.linalg.norm(cr, axis=1)
    return v, cr / (2 * fa)[:, None], tri.mean(axis=1), fa


def centroid_path(inward=0.3, short=0.6):
    """What the sections give: the centre line sampled, biased towards the bend's centre by
    up to ``inward`` round the bend, and stopping ``short`` of each cap."""
    arc = BEND * math.pi / 2
    out = []
    for s in np.linspace(short, L1 + arc + L2 - short, 40):
        c, t = centre_line(s)
        if L1 < s < L1 + arc:
            c = c + inward * math.sin(math.pi * (s - L1) / arc) * np.array([-t[1], t[0]])
        out.append([c[0], c[1], 8.0])
    return np.asarray(out)


def lengths_and_radii(segs):
    out = []
    for sg in segs:
        if sg["type"] == "line":
            out.append(("line", float(np.linalg.norm(np.subtract(sg["end"], sg["start"])))))
        else:
            out.append(("arc", float(sg["radius"])))
    return out


def test_the_fit_to_the_vertices_recovers_the_designed_rod():
    v, fn, fc, fa = rod_faces()
    fit = pathfit.refine_path(centroid_path(), 7.9, v, fn, fc, fa)
    assert fit is not None
    got = lengths_and_radii(fit["segments"])
    assert [k for k, _ in got] == ["line", "arc", "line"]
    for (_, value), want in zip(got, [L1, BEND, L2]):
        assert value == pytest.approx(want, abs=1e-4)  # 0.3 and 0.6 off before the fit
    assert fit["caps"] == [True, True]
    assert fit["radius"] == pytest.approx(R_TUBE, abs=1e-6)
    assert fit["sigma"] < 1e-6
    assert [sg["tangent"] for sg in fit["segments"]] == [True, True, False]
    # the sketch's frame: the path starts at its origin, along +x, at the cap (x = 0)
    np.testing.assert_allclose(fit["segments"][0]["start"], [0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(fit["plane"]["origin"], [0.0, 0.0, 8.0], atol=1e-4)
    np.testing.assert_allclose(np.abs(fit["plane"]["xdir"]), [1.0, 0.0, 0.0], atol=1e-6)
    p = np.asarray(fit["path"])
    np.testing.assert_allclose(p[-1], [L1 + BEND, BEND + L2, 8.0], atol=1e-4)


def test_without_the_fit_the_centroids_are_off():
    """The reason for the fit: the centroid path itself, cut into lines and arcs, gives
    neither the bend's radius nor the legs' lengths."""
    from freecad_pcs.engine.segment import segment_path

    p = centroid_path()
    prim = segment_path(p[:, :2], 3e-3 * 100)
    got = dict((k, v) for k, v in lengths_and_radii(prim["segments"]) if k == "arc")
    assert abs(got["arc"] - BEND) > 0.05


def test_a_free_form_or_3d_path_is_not_refined():
    v, fn, fc, fa = rod_faces()
    p = centroid_path()
    lifted = p + np.outer(np.linspace(0, 10, len(p)), [0, 0, 1.0])  # leaves the plane
    assert pathfit.refine_path(lifted, 7.9, v, fn, fc, fa) is None
    straight = np.stack([np.linspace(0, 40, 10), np.zeros(10), np.full(10, 8.0)], axis=1)
    assert pathfit.refine_path(straight, 7.9, v, fn, fc, fa) is None


def chain(l1, r, sweep_deg, l2):
    """A tangent line-arc-line chain from the origin along +x, turning left."""
    sw = math.radians(sweep_deg)
    a = np.array([l1, 0.0])
    c = np.array([l1, r])
    b = c + r * np.array([math.sin(sw), -math.cos(sw)])
    d = np.array([math.cos(sw), math.sin(sw)])
    return [{"type": "line", "start": [0.0, 0.0], "end": a.tolist(), "tangent": True},
            {"type": "arc", "start": a.tolist(), "end": b.tolist(), "center": c.tolist(),
             "radius": r, "ccw": True, "tangent": True},
            {"type": "line", "start": b.tolist(), "end": (b + l2 * d).tolist(),
             "tangent": False}]


def test_snap_path_gives_the_designed_values():
    measured = chain(29.8, 38.97, 89.8, 45.2)
    truth = chain(30.0, 39.0, 90.0, 45.0)
    from freecad_pcs.engine.pathfit import _sample

    pts = _sample(truth, 1.0) + np.random.default_rng(0).normal(0, 0.05, (1, 2))
    snapped, rep = snap_path({"type": "polygon", "segments": measured}, pts,
                             Snapper(150.0, 3e-3), sigma=0.05)
    assert not rep["kept"]
    values = {k: b for k, _, b in rep["values"][:2]}
    assert values == {"length": 30.0, "radius": 39.0}
    assert [round(b, 9) for _, _, b in rep["values"]] == [30.0, 39.0, 90.0, 45.0]
    got = lengths_and_radii(snapped["segments"])
    for (_, value), want in zip(got, [30.0, 39.0, 45.0]):
        assert value == pytest.approx(want, abs=1e-9)
    # tangent by construction: the arc starts where the line ends, along it
    np.testing.assert_allclose(snapped["segments"][1]["center"], [30.0, 39.0], atol=1e-9)


def test_snap_path_keeps_a_chain_the_snapping_would_move_off_its_points():
    """Measured values far from round ones, the points tight on them: the snapped chain
    would leave the points, so the fitted one comes back."""
    measured = chain(29.6, 38.6, 89.0, 45.4)
    from freecad_pcs.engine.pathfit import _sample

    pts = _sample(measured, 1.0)
    out, rep = snap_path({"type": "polygon", "segments": measured}, pts,
                         Snapper(150.0, 3e-3), sigma=0.2)
    assert rep["kept"] and out["segments"] is measured
    assert rep["max_after"] > rep["max_before"]


def test_a_corner_s_turn_snaps_to_whole_degrees():
    segs = [{"type": "line", "start": [0.0, 0.0], "end": [50.0, 0.0], "tangent": False}]
    t = math.radians(90.3)
    end = np.array([50.0, 0.0]) + 40.0 * np.array([math.cos(t), math.sin(t)])
    segs.append({"type": "line", "start": [50.0, 0.0], "end": end.tolist(), "tangent": False})
    from freecad_pcs.engine.pathfit import _sample

    square = [segs[0], {**segs[1], "end": [50.0, 40.0]}]
    pts = _sample(square, 1.0) + np.random.default_rng(1).normal(0, 0.05, (1, 2))
    out, rep = snap_path({"type": "polygon", "segments": segs}, pts, Snapper(90.0, 1e-3),
                         sigma=0.1)
    assert not rep["kept"]
    turn = [b for k, _, b in rep["values"] if k == "turn"]
    assert turn == [pytest.approx(90.0)]
    d = np.subtract(out["segments"][1]["end"], out["segments"][1]["start"])
    assert abs(d[0]) < 1e-9 and d[1] == pytest.approx(40.0)


def test_the_whole_engine_gives_the_rod_s_designed_path():
    """Analyse the tessellated rod: its Pipe's path is the line, arc and line it was made
    of, snapped: 20 / R 39 / 90 degrees / 45 (its ends on the caps), the profile's circle of
    the tube's fitted radius."""
    from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh

    v, f = bent_rod(ring=32)
    res, _ = analyze_mesh((v, f), AnalysisParams(n_seeds=300, random_state=0))
    pipes = [ft for b in res.model["bodies"] for ft in b["features"] if ft["type"] == "pipe"]
    assert len(pipes) == 1
    ps = pipes[0]["path_sketch"]
    assert ps["snapped"] and ps["caps"] == [True, True]
    assert [(k, b) for k, _, b in ps["values"]] == [("length", 20.0), ("radius", 39.0),
                                                   ("sweep", 90.0), ("length", 45.0)]
    assert all(abs(a - b) < 1e-4 for _, a, b in ps["values"])  # fitted, not just rounded
    assert pipes[0]["loops"][0]["primitive"]["radius"] == pytest.approx(R_TUBE)
    ends = np.asarray(pipes[0]["path"])[[0, -1]]
    want = {(0.0, 0.0), (L1 + BEND, BEND + L2)}
    assert {tuple(np.round(e[:2], 6)) for e in ends} == want
