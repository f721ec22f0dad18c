"""The agreement measure's fast paths against the previous exact computations (occupancy.py).

The speed work of issue 10 changed how the figures are computed, not what they are: each shell's
winding numbers on the cells of its own box instead of the whole grid, each (point, triangle)
pair measured once, one sort in ``edge_topology``, the vertex graph in ``face_components``.
Each test here computes the previous way (written out in the test) and asks for the same answer,
bit for bit where the arithmetic is the same.
"""

import numpy as np
import pytest
import trimesh
from scipy import sparse
from scipy.sparse import csgraph

from freecad_pcs.engine import compose, meshprep, occupancy


def plate_with_shells():
    """A plate, an overlapping boss and a bore exported as its own shell; one face missing."""
    plate = trimesh.creation.box((40, 30, 8))
    boss = trimesh.creation.cylinder(6, 10, sections=40)
    boss.apply_translation((8, 0, 8))
    bore = trimesh.creation.cylinder(3, 8, sections=24)
    bore.apply_translation((-10, 0, 0))
    v = np.vstack([plate.vertices, boss.vertices, bore.vertices])
    n1, n2 = len(plate.vertices), len(plate.vertices) + len(boss.vertices)
    f = np.vstack([plate.faces, boss.faces + n1, bore.faces + n2])[1:]
    return v, f


def model_soup():
    """A 40 x 30 x 8.6 box whose triangles share no vertices (a CAD tessellation)."""
    model = trimesh.creation.box((40, 30, 8.6)).subdivide()
    tri = model.vertices[model.faces]
    return tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3)


def whole_grid_occupancy(v, f, grid, shells, rule):
    """The previous mesh_occupancy: every shell's votes on the whole grid."""
    occ = np.zeros(grid.size, dtype=bool)
    for comp in shells:
        votes = occupancy.winding_votes(v, f[comp], grid)
        if rule == "parity":
            occ ^= ((np.abs(votes) % 2 == 1).sum(axis=0) >= 2).ravel()
        else:
            occ ^= ((votes >= 1).sum(axis=0) >= 2).ravel()
    return occ


@pytest.mark.parametrize("rule", ["parity", "nonzero"])
def test_shell_box_occupancy_equals_the_whole_grid(rule):
    v, f = plate_with_shells()
    shells = compose.face_components(f, len(v))
    assert len(shells) == 3
    grid = occupancy.make_grid(v.min(axis=0) - 3, v.max(axis=0) + 2, 150_000)
    fast = occupancy.mesh_occupancy(v, f, grid, shells, rule=rule)
    slow = whole_grid_occupancy(v, f, grid, shells if rule == "parity" else [np.arange(len(f))],
                                rule)
    assert fast.any()
    assert np.array_equal(fast, slow)


def test_box_votes_equal_the_whole_grid_votes():
    v, f = plate_with_shells()
    grid = occupancy.make_grid(v.min(axis=0) - 3, v.max(axis=0) + 2, 80_000)
    whole = occupancy.winding_votes(v, f, grid)
    i0, i1 = occupancy.cell_box(grid, v.min(axis=0), v.max(axis=0))
    box = occupancy.winding_votes(v, f, grid, (i0, i1))
    assert np.array_equal(box, whole[:, i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]])


def test_point_mesh_distance_equals_brute_force(rng):
    v, f = model_soup()
    p = rng.uniform(-25, 25, size=(600, 3))
    w = rng.dirichlet([1, 1, 1], size=300)
    on = np.einsum("ij,ijk->ik", w, v[f[rng.randint(len(f), size=300)]])
    p[:300] = on + rng.normal(scale=0.3, size=(300, 3))  # near the surface
    d = occupancy.point_mesh_distance(p, v, f)
    tri = v[f]
    pp = np.repeat(p, len(f), axis=0)
    tt = np.tile(tri, (len(p), 1, 1))
    brute = occupancy._point_triangle_distance(pp, tt[:, 0], tt[:, 1], tt[:, 2])
    brute = brute.reshape(len(p), len(f)).min(axis=1)
    near = slice(0, 300)
    assert np.array_equal(d[near], brute[near])
    # far from the surface the nearest samples' triangles need not hold the nearest one
    assert np.all(d >= brute) and np.percentile(d / brute, 90) < 1.01


def test_agreement_equals_the_previous_implementation():
    # figures of occupancy.agreement at commit b360641 (whole-grid winding per shell, every
    # candidate pair measured k times), same inputs
    v, f = plate_with_shells()
    sv, sf = model_soup()
    r = occupancy.agreement(v, f, sv, sf)
    assert r["iou"] == pytest.approx(0.8339441539349813, abs=1e-15)
    assert r["unexplained_share"] == pytest.approx(0.73795, abs=1e-15)
    assert r["mesh_to_model"]["rms"] == pytest.approx(2.1014061077600013, rel=1e-13)
    assert r["mesh_to_model"]["max"] == pytest.approx(8.700049164429545, rel=1e-13)
    assert r["model_to_mesh"]["rms"] == pytest.approx(0.35304316376013967, rel=1e-13)
    assert r["model_to_mesh"]["max"] == pytest.approx(3.332843156110817, rel=1e-13)
    assert len(r["unexplained_faces"]) == 260


def _without_seconds(r):
    return {k: val for k, val in r.items() if k != "seconds"}


def test_agreement_with_the_mesh_side_made_before_gives_the_same_figures(monkeypatch):
    # the mesh's half made before the model exists (the headless runner's freecadcmd, while
    # the engine runs): the same figures whether the model lies within the mesh's box (its
    # grid and occupancy used) or not (counted again), and a side of other arrays is ignored
    v, f = plate_with_shells()
    side = occupancy.MeshSide(v, f)
    inner = trimesh.creation.box((0.5 * (v.max(axis=0) - v.min(axis=0))))
    inner.apply_translation(0.5 * (v.max(axis=0) + v.min(axis=0)))
    sv, sf = model_soup()
    assert np.any(sv.min(axis=0) < v.min(axis=0)) or np.any(sv.max(axis=0) > v.max(axis=0))
    counted = []
    real = occupancy._mesh_inside

    def counting(*args):
        counted.append(1)
        return real(*args)

    monkeypatch.setattr(occupancy, "_mesh_inside", counting)
    for mv_, mf_, recount in ((inner.vertices, inner.faces, 0), (sv, sf, 1)):
        plain = occupancy.agreement(v, f, mv_, mf_)
        counted.clear()
        made = occupancy.agreement(v, f, mv_, mf_, mesh_side=side)
        assert len(counted) == recount  # the mesh's occupancy kept only on its own grid
        assert _without_seconds(plain) == _without_seconds(made)
        assert plain["unexplained_faces"]  # the nearest-sample lookup was used
    assert side.holds(v, f, 1_000_000, 20_000)
    moved = v + 1e-3
    assert not side.holds(moved, f, 1_000_000, 20_000)
    assert not side.holds(v, f, 500_000, 20_000)
    other = occupancy.agreement(moved, f, sv, sf, mesh_side=side)
    assert _without_seconds(other) == _without_seconds(occupancy.agreement(moved, f, sv, sf))


def test_agreement_of_a_model_within_tolerance_has_no_unexplained_faces():
    a = trimesh.creation.box((10, 10, 10))
    b = trimesh.creation.box((10, 10, 10.02))
    r = occupancy.agreement(a.vertices, a.faces, b.vertices, b.faces)
    assert r["unexplained_share"] == 0.0 and r["unexplained_faces"] == []


def previous_edge_topology(faces, n_vertices):
    m = len(faces)
    he = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    hs = np.sort(he, axis=1)
    key = hs[:, 0] * np.int64(n_vertices) + hs[:, 1]
    ukey, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    edges = np.stack([ukey // n_vertices, ukey % n_vertices], axis=1)
    face_of_he = np.repeat(np.arange(m), 3)
    order = np.argsort(inverse, kind="stable")
    starts = np.searchsorted(inverse[order], np.arange(len(ukey)))
    edge_faces = np.full((len(ukey), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = face_of_he[order[starts]]
    has2 = counts >= 2
    edge_faces[has2, 1] = face_of_he[order[starts[has2] + 1]]
    return edges, inverse.reshape(m, 3), edge_faces, counts


def test_edge_topology_equals_the_unique_based_one():
    v, f = plate_with_shells()
    f = np.vstack([f, f[:5], f[:2]])  # non-manifold edges too
    for got, want in zip(meshprep.edge_topology(f, len(v)), previous_edge_topology(f, len(v))):
        assert np.array_equal(got, want)


def test_face_components_equal_the_incidence_product():
    v, f = plate_with_shells()
    f = np.vstack([f, [[0, 1, 2]]])
    rows = np.repeat(np.arange(len(f)), 3)
    inc = sparse.coo_matrix((np.ones(f.size), (rows, f.ravel())), shape=(len(f), len(v))).tocsr()
    ncomp, vlab = csgraph.connected_components(inc.T @ inc, directed=False)
    flab = vlab[f[:, 0]]
    want = sorted((np.flatnonzero(flab == c) for c in range(ncomp)), key=len, reverse=True)
    got = compose.face_components(f, len(v))
    assert len(got) == len(want) == 3
    assert all(np.array_equal(g, w) for g, w in zip(got, want))


def _box_spans(t, start, stop, lo_a, ca, lo_b, cb, grid, a, b):
    """The previous candidates: every column of each triangle's bounding box."""
    tr = np.arange(start, stop)
    cnt = ca[tr] * cb[tr]
    tid = np.repeat(tr, cnt)
    local = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return tid, lo_a[tid] + local % ca[tid], lo_b[tid] + local // ca[tid]


@pytest.mark.parametrize("make", [
    # a thin plate of long diagonal triangles (a CAD export's), a turned box, a noisy sphere
    lambda: trimesh.creation.box((355.6, 355.6, 3.2)),
    lambda: trimesh.creation.box((40, 20, 10), transform=trimesh.transformations.rotation_matrix(
        0.4, [1, 2, 3])),
    lambda: trimesh.creation.icosphere(3, radius=5.0),
])
def test_row_spans_give_the_same_winding_as_whole_boxes(make, monkeypatch):
    m = make()
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces)
    if len(f) > 100:
        v = v + np.random.default_rng(0).normal(scale=0.05, size=v.shape)
    grid = occupancy.make_grid(v.min(0), v.max(0), 300_000)
    fast = occupancy.winding_votes(v, f, grid)
    monkeypatch.setattr(occupancy, "_row_spans", _box_spans)
    slow = occupancy.winding_votes(v, f, grid)
    np.testing.assert_array_equal(fast, slow)
    assert np.abs(fast).sum() > 0
