"""PCS on analytic shapes with known cross-sections (issue 2)."""

import numpy as np
import pytest
import trimesh

from freecad_pcs.engine import meshprep, sections as sc
from freecad_pcs.engine.seeds import select_seeds
from freecad_pcs.engine.similarity import resample_polyline


def _run(mesh, n_seeds=120, random_state=0, **kw):
    m = meshprep.from_trimesh(mesh, **kw)
    seeds = select_seeds(m, n_seeds, random_state)
    return m, sc.compute_sections(m, seeds)


def _angle(a, b):
    c = abs(float(np.dot(a, b)) / np.linalg.norm(a) / np.linalg.norm(b))
    return np.degrees(np.arccos(min(1.0, c)))


@pytest.mark.parametrize("noise,max_deg,rad_tol", [(0.0, 1.0, 0.005), (0.002, 3.0, 0.02)])
def test_cylinder_sections_are_circles(sample_cache, noise, max_deg, rad_tol):
    s = sample_cache("cylinder", noise=noise)
    comp = s.components[0].params
    axis, origin = np.asarray(comp["axis"]), np.asarray(comp["origin"])
    r, length = comp["radius"], comp["length"]
    m, secs = _run(s.mesh)
    checked = 0
    for sec in secs:
        t = float((m.vertices[sec.seed_vertex] - origin) @ axis)
        if t < 2 * r or t > length - 2 * r:
            continue
        checked += 1
        assert sec.closed, f"seed at t={t:.1f} gave a partial section"
        assert _angle(sec.normal, axis) < max_deg
        q = sec.points - origin
        radial = q - np.outer(q @ axis, axis)
        mean_r = np.linalg.norm(radial, axis=1).mean()
        assert abs(mean_r - r) / r < rad_tol
    assert checked >= 40


def test_cad_box_sections_are_rectangles(sample_cache):
    s = sample_cache("box", cad_triangles=True)
    assert len(s.mesh.faces) == 12
    m, secs = _run(s.mesh)
    assert m.refined
    checked = 0
    for sec in secs:
        z = m.vertices[sec.seed_vertex, 2]
        on_long_face = abs(abs(m.vertex_normals[sec.seed_vertex, 2])) < 0.1
        if not on_long_face or abs(z - 50) > 40:
            continue
        checked += 1
        assert sec.closed
        assert _angle(sec.normal, [0, 0, 1]) < 0.5
        ext = sec.points.max(axis=0) - sec.points.min(axis=0)
        assert ext[0] == pytest.approx(40, rel=0.01)
        assert ext[1] == pytest.approx(20, rel=0.01)
        assert sec.length == pytest.approx(120, rel=0.01)
    assert checked >= 40


def test_torus_sections_are_meridian_circles(sample_cache):
    s = sample_cache("torus")
    p = s.components[0].params
    R, r = p["major_radius"], p["minor_radius"]
    m, secs = _run(s.mesh)
    assert len(secs) >= 100
    for sec in secs:
        assert sec.closed
        # the plane contains the axis (z through the origin)
        assert abs(sec.normal[2]) < np.sin(np.radians(1.0))
        assert abs(sec.normal @ sec.origin) < 0.01 * R
        c = sec.centroid  # arc-length weighted: crossing points are denser on the inner side
        assert np.hypot(c[0], c[1]) == pytest.approx(R, rel=0.01)
        rad = np.linalg.norm(resample_polyline(sec.points, 200, True) - c, axis=1).mean()
        assert rad == pytest.approx(r, rel=0.01)


def test_cone_frustum_normals_follow_axis(sample_cache):
    s = sample_cache("cone_frustum")
    p = s.components[0].params
    axis, origin, length = np.asarray(p["axis"]), np.asarray(p["origin"]), p["length"]
    m, secs = _run(s.mesh)
    checked = 0
    for sec in secs:
        t = float((m.vertices[sec.seed_vertex] - origin) @ axis)
        lab = s.component_of(m.vertices[sec.seed_vertex][None])[0]
        if lab != 0 or t < 8 or t > length - 8:
            continue
        checked += 1
        assert sec.closed
        assert _angle(sec.normal, axis) < 3.0
    assert checked >= 40


def test_spring_normals_follow_helix(sample_cache):
    s = sample_cache("spring")
    p = s.components[0].params
    R, pitch = p["coil_radius"], p["pitch"]
    m, secs = _run(s.mesh, n_seeds=150)
    checked = 0
    for sec in secs:
        seed = m.vertices[sec.seed_vertex]
        if s.component_of(seed[None])[0] != 0:
            continue
        c = sec.points.mean(axis=0)
        z_turn = c[2] / pitch * 2 * np.pi
        if z_turn < 0.6 or z_turn > 2 * np.pi * p["turns"] - 0.6:  # leave the capped ends
            continue
        th = np.arctan2(c[1], c[0])
        tangent = np.array([-R * np.sin(th), R * np.cos(th), pitch / (2 * np.pi)])
        checked += 1
        assert _angle(sec.normal, tangent) < 3.0, (c, sec.normal)
    assert checked >= 50


def test_tee_sections_next_to_junction_are_partial_and_end_at_crease(sample_cache):
    s = sample_cache("tee")
    main, branch = s.components[0].params, s.components[1].params
    rm, rb = main["radius"], branch["radius"]
    m = meshprep.from_trimesh(s.mesh)
    h = m.mean_edge_length
    v = m.vertices
    # seeds on the main cylinder whose circle is cut by the branch (|x| < rb), branch side up
    roi = np.flatnonzero((s.component_of(v) == 0) & (np.abs(v[:, 0]) < rb - 2 * h)
                         & (v[:, 2] > 2))
    seeds = select_seeds(m, 12, 0, roi_vertices=roi)
    secs = sc.compute_sections(m, seeds)
    checked = 0
    for sec in secs:
        if _angle(sec.normal, [1, 0, 0]) > 5:
            continue
        checked += 1
        assert not sec.closed
        for end in (sec.points[0], sec.points[-1]):
            d_main = abs(np.hypot(end[1], end[2]) - rm)
            d_branch = abs(np.hypot(end[0], end[1]) - rb)
            assert d_main < 2.5 * h and d_branch < 2.5 * h, (sec.seed_vertex, end)
    assert checked >= 3


def test_sections_agree_with_trimesh_oracle(sample_cache):
    s = sample_cache("tee")
    m, secs = _run(s.mesh, n_seeds=40)
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    for sec in secs[:20]:
        segs = trimesh.intersections.mesh_plane(tm, sec.normal, sec.origin)
        a, b = segs[:, 0], segs[:, 1]
        ab = b - a
        for q in sec.points[:: max(1, len(sec.points) // 25)]:
            t = np.clip(((q - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-30), 0, 1)
            d = np.linalg.norm(a + t[:, None] * ab - q, axis=1).min()
            assert d < 1e-6 * m.bbox_diagonal


def test_section_fields(sample_cache):
    s = sample_cache("cylinder")
    m, secs = _run(s.mesh, n_seeds=10)
    for sec in secs:
        assert sec.points.shape[1] == 3 and sec.normals.shape == sec.points.shape
        np.testing.assert_allclose(np.linalg.norm(sec.normals, axis=1), 1, atol=1e-9)
        assert np.linalg.norm(sec.normal) == pytest.approx(1)
        assert sec.gauss_fit_error >= 0 and sec.iterations >= 1
        assert sec.start_plane in ("kmax", "kmin")
        # the plane passes through the seed, the points lie on it
        assert np.abs((sec.points - sec.origin) @ sec.normal).max() < 1e-9 * m.bbox_diagonal


def test_seeds_deterministic_and_roi(sample_cache):
    s = sample_cache("tee")
    m = meshprep.from_trimesh(s.mesh)
    a = select_seeds(m, 50, random_state=3)
    b = select_seeds(m, 50, random_state=3)
    np.testing.assert_array_equal(a, b)
    assert len(a) == 50
    # region of interest: the branch faces only
    lab = s.component_of(s.mesh.triangles_center)
    roi = np.flatnonzero(lab == 1)
    c = select_seeds(m, 30, random_state=0, roi_faces=roi)
    assert np.all(s.component_of(m.vertices[c], tol=0.5) == 1)
    with pytest.raises(ValueError):
        select_seeds(m, 0)


def test_seeds_are_spread(sample_cache):
    s = sample_cache("cylinder")
    m = meshprep.from_trimesh(s.mesh)
    seeds = select_seeds(m, 100, 0)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(m.vertices[seeds]).query(m.vertices[seeds], k=2)
    nn = d[:, 1]
    # uniform: no clumps (nearest-seed distances within a factor ~4 of each other)
    assert nn.min() > 0.25 * np.median(nn)


def _planes(m, k, random_state=0):
    """k planes through points near (not on) seed vertices, start normals slightly tilted."""
    r = np.random.default_rng(random_state)
    seeds = select_seeds(m, k, random_state)
    p = m.vertices[seeds] + 1e-4 * m.mean_edge_length * r.normal(size=(len(seeds), 3))
    n = np.cross(m.kmax[seeds], m.vertex_normals[seeds]) + 0.2 * r.normal(size=(len(seeds), 3))
    return p, n / np.linalg.norm(n, axis=1)[:, None]


@pytest.mark.parametrize("name", ["tee", "mug"])
def test_slice_batch_matches_slice_chain(sample_cache, name):
    # the lock-step slicer returns, plane by plane, the chain the per-plane slicer returns
    m = meshprep.from_trimesh(sample_cache(name, noise=0.001).mesh)
    index = sc.SlicingIndex(m)
    p, n = _planes(m, 150)
    pts, nrm, ptr, start, closed, odd = sc.slice_batch(index, p, n)
    assert not odd.any()
    dev, jump = np.radians(10.0), np.radians(150.0)
    fit = sc.cut_and_fit_batch(pts, nrm, ptr, start, closed, n, dev, jump)
    n_fit = 0
    for b in range(len(p)):
        one = sc.slice_chain(index, p[b], n[b])
        if one is None:
            assert ptr[b + 1] == ptr[b]
            continue
        np.testing.assert_allclose(pts[ptr[b]:ptr[b + 1]], one[0], atol=1e-12 * m.bbox_diagonal)
        np.testing.assert_allclose(nrm[ptr[b]:ptr[b + 1]], one[1], atol=1e-9)
        assert start[b] == one[3] and closed[b] == one[4]
        f = sc._cut_and_fit(one[0], one[1], one[3], one[4], n[b], dev, jump)
        assert fit.ok[b] == (f is not None)
        if f is None:
            continue
        n_fit += 1
        np.testing.assert_allclose(pts[fit.nodes[b]], f[0])
        assert fit.closed[b] == f[2] and fit.count[b] == len(f[0])
        assert fit.length[b] == pytest.approx(float(f[3].sum()), rel=1e-9)
        assert fit.spread[b] == pytest.approx(f[5], rel=1e-6, abs=1e-12)
        assert fit.error[b] == pytest.approx(f[7], rel=1e-6, abs=1e-12)
        if f[5] > 1e-6:
            assert float(fit.n_new[b] @ f[4]) > 1 - 1e-9
    assert n_fit > 100


def test_batched_sections_match_seed_by_seed(sample_cache):
    # the default (lock step) and the seed-by-seed loop find the same sections; they may only
    # differ where a vertex lies on a plane to rounding (the two round its distance apart)
    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    seeds = select_seeds(m, 150, 0)
    a = sc.compute_sections(m, seeds)
    b = sc.compute_sections(m, seeds, batched=False)
    assert abs(len(a) - len(b)) <= 2
    bs = {s.seed_vertex: s for s in b}
    same = sum(1 for s in a if s.seed_vertex in bs
               and abs(float(s.normal @ bs[s.seed_vertex].normal)) > np.cos(np.radians(0.1))
               and s.closed == bs[s.seed_vertex].closed
               and len(s.points) == len(bs[s.seed_vertex].points))
    assert same >= 0.95 * len(b)


def test_two_worker_processes_give_the_same_sections(sample_cache):
    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    seeds = select_seeds(m, 200, 0)
    one = sc.compute_sections(m, seeds)
    seen = []
    two = sc.compute_sections(m, seeds, workers=2, progress=lambda d, t: seen.append(d / t))
    assert [s.id for s in two] == list(range(len(two)))
    assert len(one) == len(two)
    for a, b in zip(one, two):
        assert a.seed_vertex == b.seed_vertex
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.normal, b.normal)
        assert a.closed == b.closed and a.start_plane == b.start_plane
    assert seen and seen[-1] == 1.0 and all(0 <= x <= 1 for x in seen)


def test_cancel_ends_the_worker_processes(sample_cache):
    import multiprocessing

    from freecad_pcs.engine.types import Cancelled

    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    seeds = select_seeds(m, 200, 0)
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 2

    with pytest.raises(Cancelled):
        sc.compute_sections(m, seeds, workers=2, cancel=cancel)
    assert not multiprocessing.active_children()


def test_slicing_index_is_built_once_and_shared_without_changing_sections(sample_cache):
    # the sections stage, the compose stage's residual rounds and a loft's cap search share
    # the model's index: a second batch of seeds through the used index gives what a fresh
    # index gives, and the index is rebuilt for another cell size or swapped arrays
    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    idx = sc.slicing_index(m)
    assert sc.slicing_index(m) is idx and sc.slicing_index(m, 2.0) is idx
    assert sc.slicing_index(m, 3.0) is not idx
    sc.compute_sections(m, select_seeds(m, 120, 0))  # uses (and dirties) the shared index
    assert m.derived[("slicing_index", 2.0)] is idx
    seeds = select_seeds(m, 90, 7)
    for workers in (1, 2):
        shared = sc.compute_sections(m, seeds, workers=workers)
        fresh = sc.compute_sections(m, seeds, index=sc.SlicingIndex(m), workers=workers)
        assert len(shared) == len(fresh) > 0
        for a, b in zip(shared, fresh):
            np.testing.assert_array_equal(a.points, b.points)
            np.testing.assert_array_equal(a.normal, b.normal)
            assert a.closed == b.closed
    from dataclasses import replace

    moved = replace(m, vertices=m.vertices + 1.0, derived=m.derived)
    assert sc.slicing_index(moved) is not idx
    np.testing.assert_array_equal(sc.slicing_index(moved).vertices, m.vertices + 1.0)


def _nonmanifold_tee(sample_cache):
    """The tee with fins glued on 60 edges: edges of three faces (odd planes)."""
    mesh = sample_cache("tee", noise=0.001).mesh
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    rows = np.arange(0, len(f), max(1, len(f) // 60))[:60]
    a, b = f[rows, 0], f[rows, 1]
    tip = 0.5 * (v[a] + v[b]) + np.asarray(mesh.face_normals)[rows] * 0.05 * mesh.scale
    ids = len(v) + np.arange(len(rows))
    return meshprep.prepare_arrays(np.vstack([v, tip]),
                                   np.vstack([f, np.stack([a, b, ids], axis=1)]))


@pytest.mark.parametrize("name", ["tee", "mug", "box_cylinders", "nonmanifold"])
def test_compiled_slice_batch_gives_the_numpy_arrays(sample_cache, name):
    # the numba kernel and the numpy code return the same six arrays, bit for bit, for planes
    # near seeds (one tilted far), planes missing the mesh and planes through its vertices
    from freecad_pcs.engine.accel import numba_kernels

    assert numba_kernels() is not None, "numba is installed by make setup"
    if name == "nonmanifold":
        m = _nonmanifold_tee(sample_cache)
    else:
        m = meshprep.from_trimesh(sample_cache(name, noise=0.001).mesh)
    index = sc.SlicingIndex(m)
    p, n = _planes(m, 200)
    lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
    p = np.vstack([p, hi + (hi - lo), m.vertices[:30]])  # outside; exactly on vertices
    n = np.vstack([n, (hi - lo) / np.linalg.norm(hi - lo), n[:30]])
    a = sc.slice_batch(index, p, n, compiled=False)
    b = sc.slice_batch(index, p, n, compiled=True)
    for x, y in zip(a, b):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)

    ptr, odd = a[2], a[5]
    assert ptr[-1] > 1000 and ptr[len(p) - 31] == ptr[len(p) - 30]  # the outside plane: empty
    assert odd.any() == (name == "nonmanifold")


def test_sections_without_numba_are_the_same(sample_cache, monkeypatch):
    # the sections stage with the kernel and with PCS_NO_NUMBA=1 (the numpy path)
    from freecad_pcs.engine.accel import numba_kernels

    m = meshprep.from_trimesh(sample_cache("box_cylinders", noise=0.001).mesh)
    seeds = select_seeds(m, 120, 0)
    assert numba_kernels() is not None
    fast = sc.compute_sections(m, seeds)
    monkeypatch.setenv("PCS_NO_NUMBA", "1")
    assert numba_kernels() is None
    slow = sc.compute_sections(m, seeds)
    assert len(fast) == len(slow) > 100
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.normals, b.normals)
        np.testing.assert_array_equal(a.normal, b.normal)
        assert a.closed == b.closed and a.iterations == b.iterations


def _open_mug(sample_cache):
    """The mug with a band of faces taken out: open chains."""
    mesh = sample_cache("mug", noise=0.002).mesh
    c = np.asarray(mesh.triangles_center)
    keep = np.abs(c[:, 0] - np.median(c[:, 0])) > 0.05 * mesh.scale
    return meshprep.prepare_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces)[keep])


@pytest.mark.parametrize("name", ["tee", "box_cylinders", "nonmanifold", "open"])
def test_compiled_cut_gives_the_numpy_fit(sample_cache, name):
    # the compiled cut keeps the same nodes in the same order as the numpy code, so every
    # field of the fit is the same: loose and tight tolerances (whole loops, loops cut at
    # creases, open chains cut on both sides)
    if name == "nonmanifold":
        m = _nonmanifold_tee(sample_cache)
    elif name == "open":
        m = _open_mug(sample_cache)
    else:
        m = meshprep.from_trimesh(sample_cache(name, noise=0.002).mesh)
    index = sc.SlicingIndex(m)
    p, n = _planes(m, 250, random_state=3)
    chains = sc.slice_batch(index, p, n, compiled=False)
    kinds = set()
    for dev, jump in ((np.radians(10.0), np.radians(150.0)), (np.radians(2.0), np.radians(30.0))):
        a = sc.cut_and_fit_batch(*chains[:5], n, dev, jump, compiled=False)
        b = sc.cut_and_fit_batch(*chains[:5], n, dev, jump, compiled=True)
        for field in ("ok", "closed", "n_new", "spread", "error", "length", "count"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        for x, y in zip(a.nodes, b.nodes):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x, y)
        lens = np.diff(chains[2])
        for j in np.flatnonzero(a.ok):
            kinds.add((bool(chains[4][j]), bool(a.closed[j]), int(a.count[j]) == int(lens[j])))
    # whole loops and loops opened at a crease; on the open mug, open chains cut too
    assert {(True, True, True), (True, False, False)} <= kinds
    if name == "open":
        assert (False, False, False) in kinds
