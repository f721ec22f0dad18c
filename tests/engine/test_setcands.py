"""The PCS sets as whole-part candidates (engine/setcands.py and its use in compose)."""

import math

import numpy as np
import pytest
import trimesh

from freecad_pcs.engine import setcands as SC
from freecad_pcs.engine.compose import ComposeParams
from freecad_pcs.engine.pipeline import AnalysisParams, analyze_mesh
from freecad_pcs.engine.samples import make_sample


def _grid(lo, hi, step):
    axes = [np.arange(a + step / 2, b, step) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _analyse(mesh, set_features=True):
    r, _ = analyze_mesh(mesh, AnalysisParams(
        compose_params=ComposeParams(set_features=set_features)))
    return r


def _features(r):
    return [f for b in r.model["bodies"] for f in b["features"]]


# -- the inside tests --------------------------------------------------------------------------


def test_straight_tube_holds_its_box():
    """A square profile 4 x 2 carried 10 along x: the points in the box and no others."""
    P = np.stack([np.linspace(0, 10, 41), np.zeros(41), np.zeros(41)], axis=1)
    T, X, Y = SC._transport(P, np.array([0.0, 1.0, 0.0]))
    assert np.allclose(T, [1, 0, 0]) and np.allclose(X, [0, 1, 0]) and np.allclose(Y, [0, 0, 1])
    sq = np.array([[-2.0, -1.0], [2.0, -1.0], [2.0, 1.0], [-2.0, 1.0]])
    tube = SC.Tube(P, T, X, Y, SC._halves(P), sq)
    pts = _grid([-3, -3, -3], [13, 3, 3], 0.25)
    want = (pts[:, 0] >= 0) & (pts[:, 0] <= 10) & (np.abs(pts[:, 1]) < 2) & (np.abs(pts[:, 2]) < 1)
    got = tube.inside(pts)
    assert np.count_nonzero(got != want) <= 0.002 * want.sum()
    ins, where = tube.inside(pts, stations=True)
    assert np.array_equal(ins, got) and np.all(where[ins] >= 0) and np.all(where[~ins] == -1)


def test_a_bent_tube_holds_its_outer_side():
    """A square 8 x 8 profile carried round a quarter circle of radius 20 (r / R = 0.2):
    the station planes fan out on the outer side, and the points there are inside too
    (without the slab widening 2-3 % of the volume was missed there)."""
    R, h = 20.0, 4.0
    t = np.linspace(0, math.pi / 2, 91)
    P = np.stack([R * np.cos(t), R * np.sin(t), np.zeros_like(t)], axis=1)
    T, X, Y = SC._transport(P, np.array([0.0, 0.0, 1.0]))
    sq = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    tube = SC.Tube(P, T, X, Y, SC._halves(P), sq)
    pts = _grid([-1, -1, -5], [26, 26, 5], 0.25)
    rho = np.hypot(pts[:, 0], pts[:, 1])
    want = (np.abs(rho - R) < h) & (np.abs(pts[:, 2]) < h) & (pts[:, 0] >= 0) & \
        (pts[:, 1] >= 0)
    got = tube.inside(pts)
    assert np.count_nonzero(got & ~want) <= 0.003 * want.sum()
    assert np.count_nonzero(want & ~got) <= 0.003 * want.sum()


def test_transport_on_a_planar_arc_keeps_the_binormal():
    """Rotation-minimising frames on a plane curve: X starting along the plane's normal stays
    there (no twist), and the frames stay orthonormal."""
    t = np.linspace(0, math.pi, 200)
    P = np.stack([30 * np.cos(t), 30 * np.sin(t), np.zeros_like(t)], axis=1)
    T, X, Y = SC._transport(P, np.array([0.0, 0.0, 1.0]))
    assert np.allclose(X, [0, 0, 1], atol=1e-9)
    assert np.allclose(np.einsum("ij,ij->i", T, X), 0, atol=1e-9)
    assert np.allclose(np.linalg.norm(Y, axis=1), 1)


def test_tilted_sections_find_their_station():
    """A loft whose sections lean 20 degrees from its axis: a point far out along the lean
    is in the station whose plane holds it, not in the nearest centre's."""
    n = np.array([math.sin(math.radians(20)), 0.0, math.cos(math.radians(20))])
    x = np.cross([0.0, 1.0, 0.0], n)
    sq = [[-20, -2], [20, -2], [20, 2], [-20, 2]]
    profs = [{"plane": {"origin": [0, 0, z], "normal": n.tolist(), "xdir": x.tolist()},
              "closed": True, "points2d": sq} for z in (0.0, 50.0)]
    tube = SC.loft_tube({"profiles": profs}, 0.5)
    # a slab leaning 20 degrees: points 15 out along x at the leaning height
    probe = np.array([[15 * x[0], 0.0, 25 + 15 * x[2]], [-15 * x[0], 0.0, 25 - 15 * x[2]]])
    assert tube.inside(probe).all()
    assert not tube.inside(np.array([[0.0, 3.0, 25.0]])).any()


def test_revolve_arc_inside():
    """A half disc 10..20 in radius, -5..5 in height, revolved 90 degrees from +x to +y."""
    arc = SC.ArcRevolve([0, 0, 0], [0, 0, 1], [1, 0, 0], 0.0, math.pi / 2,
                        [[10, -5], [20, -5], [20, 5], [10, 5]])
    c45 = math.cos(math.pi / 4)
    pts = np.array([[15 * c45, 15 * c45, 0], [15, 0.1, 4], [0.1, 15, -4], [-15, 1, 0],
                    [15 * c45, -15 * c45, 0], [5, 5, 0], [15, 1, 6]])
    assert [bool(v) for v in arc.inside(pts)] == [True, True, True, False, False, False, False]


def test_centred_moves_the_area_centroid():
    q = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]]) + 7.0
    c = SC._centred(q)
    assert np.allclose(c.mean(axis=0), 0) and np.allclose(np.ptp(c, axis=0), [4, 2])


# -- the composition on swept parts ----------------------------------------------------------


@pytest.fixture(scope="module")
def swept():
    out = {}
    for name in ("curved_sweep", "spring", "torus_arc", "airfoil"):
        s = make_sample(name)
        out[name] = (s, _analyse(s.mesh))
    return out


def test_a_bent_tube_is_one_pipe(swept):
    _, r = swept["curved_sweep"]
    feats = _features(r)
    assert feats[0]["type"] == "pipe" and feats[0]["name"] == "Pipe body"
    assert len(feats) <= 2 and r.model["iou"] >= 0.93
    prim = feats[0]["loops"][0]["primitive"]
    assert prim["type"] == "circle" and abs(prim["radius"] - 5.0) < 0.1  # the sample's tube
    path = np.asarray(feats[0]["path"])
    assert np.allclose(path[0], feats[0]["plane"]["origin"])
    assert 143 < np.linalg.norm(np.diff(path, axis=0), axis=1).sum() < 155  # 150 long


def test_a_spring_is_one_helix_of_its_pitch_and_hand(swept):
    s, r = swept["spring"]
    feats = _features(r)
    hx = feats[0]
    assert hx["type"] == "helix" and len(feats) <= 2 and r.model["iou"] >= 0.95
    assert abs(hx["pitch"] - 12.0) < 0.01 and hx["left_handed"] is False
    assert abs(hx["height"] - 36.0) < 1.0  # 3 turns
    # the meridian section of a 3 mm wire: about 6 wide radially, on the coil's radius
    q = np.asarray(hx["loops"][0]["points2d"])
    assert abs(np.ptp(q[:, 0]) - 6.0) < 0.5 and abs(q[:, 0].mean() - 20.0) < 0.3
    # the axis (sketch V = normal x xdir) is the coil's: z, either way
    n, x = np.asarray(hx["plane"]["normal"]), np.asarray(hx["plane"]["xdir"])
    assert abs(abs(np.cross(n, x)[2]) - 1.0) < 1e-3


def test_a_mirrored_spring_is_left_handed():
    s = make_sample("spring")
    m = s.mesh.copy()
    m.vertices[:, 0] *= -1
    m.faces = m.faces[:, ::-1]
    assert trimesh.Trimesh(m.vertices, m.faces).volume > 0
    hx = _features(_analyse(m))[0]
    assert hx["type"] == "helix" and hx["left_handed"] is True
    assert abs(hx["pitch"] - 12.0) < 0.01


def test_a_half_torus_is_one_partial_revolution(swept):
    _, r = swept["torus_arc"]
    feats = _features(r)
    assert len(feats) == 1 and feats[0]["type"] == "revolve" and r.model["iou"] >= 0.99
    assert abs(feats[0]["angle"] - 180.0) < 3.0
    q = np.asarray(feats[0]["loops"][0]["points2d"])
    assert q[:, 0].min() > 0  # off the axis


def test_a_wing_is_one_loft_of_matching_sections(swept):
    _, r = swept["airfoil"]
    feats = _features(r)
    lf = feats[0]
    assert lf["type"] == "loft" and r.model["iou"] >= 0.95 and len(feats) <= 3
    # the loft set's solid (not a loft through the composition's own slices)
    assert lf["source"].startswith("set ") and lf["ruled"] is False
    assert len(lf["sections"]) >= 2
    loops = [lf["loops"][0]] + [s["loops"][0] for s in lf["sections"]]
    assert len({len(lp["points2d"]) for lp in loops}) == 1  # points correspond
    assert all(lp["smooth"] == "corner" for lp in loops)  # the tail is a corner


def test_set_features_off_gives_the_old_stack(swept):
    s, _ = swept["curved_sweep"]
    r = _analyse(s.mesh, set_features=False)
    assert all(f["type"] != "pipe" for f in _features(r))


def test_unknown_material_and_disabled_sets_are_left_out(swept):
    _, r = swept["torus_arc"]
    sets = [dict(st) for st in r.sets]
    assert SC.set_solids(sets, swept["torus_arc"][0].mesh.vertices, 1.0)  # as they are: one
    pts = np.zeros((10, 3))
    for st in sets:
        st["material"] = "unknown"
    assert SC.set_solids(sets, pts, 1.0) == []
    for st in sets:
        st["material"], st["enabled"] = "added", False
    assert SC.set_solids(sets, pts, 1.0) == []


def test_fewest_sections_keeps_what_a_blend_cannot_make():
    """Rings of a linear taper reduce to its two ends; a ring pushed aside stays."""
    t = np.linspace(0, 2 * math.pi, 32, endpoint=False)
    ring = lambda r, z, dx=0.0: np.stack([dx + r * np.cos(t), r * np.sin(t),  # noqa: E731
                                          np.full_like(t, z)], axis=1)
    taper = [ring(10 - z / 10, z) for z in np.linspace(0, 50, 6)]
    assert SC._fewest_sections(taper, 0.01) == [0, 5]
    bent = [ring(10, z, dx=(3.0 if k == 3 else 0.0)) for k, z in enumerate(np.linspace(0, 50, 6))]
    keep = SC._fewest_sections(bent, 0.01)
    assert 3 in keep and keep[0] == 0 and keep[-1] == 5 and len(keep) < 6


def test_the_pipe_path_runs_on_the_tube_centre_line(swept):
    """The sets' path is a smoothing spline through section centroids; the pipe's is moved
    onto the mesh's own section centroids: closer to the sample's true centre line."""
    from scipy.interpolate import BSpline
    from scipy.spatial import cKDTree

    s, r = swept["curved_sweep"]
    (comp,) = s.components
    pr = comp.params
    true = BSpline(np.asarray(pr["knots"]), np.asarray(pr["control_points"]), pr["degree"])(
        np.linspace(0, 1, 20000))
    tree = cKDTree(true)
    pipe_path = np.asarray(_features(r)[0]["path"])
    set_path = np.asarray(r.sets[0]["params"]["path"])
    d_pipe, _ = tree.query(pipe_path[1:-1])  # the ends are prolonged straight
    d_set, _ = tree.query(set_path)
    # (measured: 0.059 against 0.090 here; on FreeCAD's bent rod, 0.04 against 0.23)
    assert np.median(d_pipe) < 0.75 * np.median(d_set)
    assert np.median(d_pipe) < 0.02 * pr["radius"]


def test_a_model_with_a_sweep_carries_its_alternative(swept):
    """Where the model uses a set's solid, the selection without the sets is kept beside it
    (the builder's fallback), itself without sets, and worse by the objective."""
    _, r = swept["curved_sweep"]
    b = r.model["bodies"][0]
    alt = b["alternative"]
    assert alt["features"] and all(f["type"] in ("extrude", "revolve") for f in alt["features"])
    cost = ComposeParams().feature_cost
    assert alt["iou"] - cost * len(alt["features"]) < b["iou"] - cost * len(b["features"])
    ids = [f["id"] for f in b["features"]] + [f["id"] for f in alt["features"]]
    assert len(set(ids)) == len(ids)
    # the half torus uses its set too; the tee, whose sets are extrusions, has none
    _, r2 = swept["torus_arc"]
    assert "alternative" in r2.model["bodies"][0]
    s = make_sample("tee")
    r3 = _analyse(s.mesh)
    assert all("alternative" not in bd for bd in r3.model["bodies"])
