"""The optional numba kernels give what the numpy code gives, bit for bit (issue 10).

``make setup`` installs numba, so here the kernels must load (a missing numba fails, it does
not skip); each test runs the numpy path (``compiled=False`` or ``PCS_NO_NUMBA=1``) beside.
The lock-step slicer's kernel is tested in test_sections.py.
"""

import numpy as np
import pytest

from freecad_pcs.engine.accel import numba_kernels
from freecad_pcs.engine.slices import MeshSlicer, Raster


def test_kernels_load_and_the_switch_turns_them_off(monkeypatch):
    assert numba_kernels() is not None, "numba is installed by make setup"
    monkeypatch.setenv("PCS_NO_NUMBA", "1")
    assert numba_kernels() is None
    monkeypatch.setenv("PCS_NO_NUMBA", "0")
    assert numba_kernels() is not None


def _same_loops(a, b):
    assert len(a[0]) == len(b[0]) and len(a[1]) == len(b[1])
    for x, y in zip(a[0] + a[1], b[0] + b[1]):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)


def _open_tube(sample_cache):
    """The mug's mesh with a band of faces taken out: loops there become chains."""
    mesh = sample_cache("mug", noise=0.001).mesh
    c = np.asarray(mesh.triangles_center)
    keep = np.abs(c[:, 0] - np.median(c[:, 0])) > 0.05 * mesh.scale
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)[keep]


def _fins(sample_cache):
    """The tee with fins on 30 edges (edges of three faces: the undirected fallback)."""
    mesh = sample_cache("tee", noise=0.001).mesh
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    rows = np.arange(0, len(f), len(f) // 30)[:30]
    tip = 0.5 * (v[f[rows, 0]] + v[f[rows, 1]]) + 0.05 * mesh.scale
    ids = len(v) + np.arange(len(rows))
    return np.vstack([v, tip]), np.vstack([f, np.stack([f[rows, 0], f[rows, 1], ids], axis=1)])


@pytest.mark.parametrize("name", ["tee", "mug", "open", "fins"])
def test_loops_from_faces_kernel_matches_numpy(sample_cache, name):
    if name == "open":
        v, f = _open_tube(sample_cache)
    elif name == "fins":
        v, f = _fins(sample_cache)
    else:
        mesh = sample_cache(name, noise=0.001).mesh
        v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    sl = MeshSlicer(v, f)
    rng = np.random.default_rng(5)
    lo, hi = v.min(axis=0), v.max(axis=0)
    seen_chains = seen_loops = fallbacks = 0
    for k in range(40):
        d_dir = rng.normal(size=3)
        d_dir /= np.linalg.norm(d_dir)
        t_all = v @ d_dir
        level = float(np.quantile(t_all, (k + 0.5) / 40)) if k else float(t_all[7])  # on a vertex
        fmin, fmax = t_all[f].min(axis=1), t_all[f].max(axis=1)
        cand = np.flatnonzero((fmin < level + 1e-12 * (hi - lo).max()) & (fmax >= level))
        for faces in (cand, np.arange(len(f))):  # the candidates, and every face
            a = sl.loops_from_distances(t_all, level=level, faces=faces, compiled=True)
            b = sl.loops_from_distances(t_all, level=level, faces=faces, compiled=False)
            _same_loops(a, b)
        fallbacks += numba_kernels().loops_from_faces(sl, t_all, level, cand, 3) is None
        seen_loops += len(a[0])
        seen_chains += len(a[1])
        _same_loops(sl.loops_from_distances(t_all, level=level, faces=cand[:0]), ([], []))
    assert seen_loops > 20
    assert (fallbacks > 5) == (name == "fins")  # two successors: the numpy fallback ran
    if name == "open":
        assert seen_chains > 5


def test_filled_kernel_matches_numpy():
    # random polygons with holes, edges along the raster rows, vertices on cell centres and
    # loops reaching past the frame
    rng = np.random.default_rng(11)
    frame = Raster.frame(np.array([-1.0, -2.0]), np.array([3.0, 1.5]), cells=120)
    cases = 0
    for k in range(60):
        loops = []
        for _ in range(1 + k % 4):
            c = rng.uniform([-1.5, -2.5], [3.5, 2.0])
            n = int(rng.integers(3, 40))
            ang = np.sort(rng.uniform(0, 2 * np.pi, n))
            r = rng.uniform(0.1, 1.5) * (1 + 0.3 * rng.uniform(-1, 1, n))
            p = c + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
            if k % 5 == 0:  # snap to cell centres: rows through vertices, level edges
                p = frame.lo + (np.round((p - frame.lo) / frame.step - 0.5) + 0.5) * frame.step
            loops.append(p)
        a = frame.filled(loops, compiled=True)
        b = frame.filled(loops, compiled=False)
        np.testing.assert_array_equal(a.mask, b.mask)
        cases += bool(b.mask.any())
    assert cases > 40
    assert not frame.filled([], compiled=True).mask.any()


def test_warm_up_compiles_every_kernel(monkeypatch):
    from freecad_pcs.engine.accel import warm_up

    assert warm_up() is True
    monkeypatch.setenv("PCS_NO_NUMBA", "1")
    assert warm_up() is False
