"""The agreement measure as it was before the issue-10 speed work (commit b360641), kept as the
same-run baseline of ``bench_agreement.py``: ``occupancy.agreement`` with the whole-grid winding
per shell, ``np.add.at``, the two-sort ``edge_topology`` and the vertex-incidence-product
``face_components``. Not used by the workbench.
"""

from __future__ import annotations


from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

#: Irrational fractions of a cell by which the sample points sit off the cell centres, so that
#: round CAD coordinates (a face at z = 10.0 exactly) never fall on a sample point or column.
_JITTER = np.array([0.5 + 0.0137 * np.sqrt(2.0), 0.5 + 0.0113 * np.sqrt(3.0),
                    0.5 + 0.0091 * np.sqrt(5.0)])


@dataclass(frozen=True)
class Grid:
    """Sample points on a regular grid: point (i, j, k) = ``lo + (index + jitter) * step``.

    Attributes
    ----------
    lo : (3,) float
    step : (3,) float
    shape : (3,) int
    """

    lo: np.ndarray
    step: np.ndarray
    shape: tuple

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.step))

    def axis_coords(self, axis: int) -> np.ndarray:
        return self.lo[axis] + (np.arange(self.shape[axis]) + _JITTER[axis]) * self.step[axis]

    def points(self) -> np.ndarray:
        """(size, 3) float: every sample point, C order (x slowest)."""
        x, y, z = (self.axis_coords(a) for a in range(3))
        g = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1)
        return g.reshape(-1, 3)


def make_grid(lo, hi, n_cells: int = 300_000, min_cells: int = 12, pad: float = 0.02) -> Grid:
    """A grid over the box ``lo .. hi`` (padded by ``pad`` of each extent) of about n_cells.

    Parameters
    ----------
    lo, hi : (3,) float
    n_cells : int
        Target number of cells (the product of the three counts stays within 1.6x of it).
    min_cells : int
        Fewest cells along any axis (thin plates).
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    ext = hi - lo
    if not np.all(np.isfinite(ext)) or ext.max() <= 0:
        raise ValueError(f"empty box {lo} .. {hi}")
    ext = np.maximum(ext, 1e-9 * ext.max())
    lo = lo - pad * ext
    ext = ext * (1 + 2 * pad)
    h = (np.prod(ext) / n_cells) ** (1.0 / 3.0)
    for _ in range(60):
        counts = np.maximum(np.ceil(ext / h), min_cells).astype(np.int64)
        if np.prod(counts) <= 1.6 * n_cells:
            break
        h *= 1.08
    step = ext / counts
    return Grid(lo=lo, step=step, shape=tuple(int(c) for c in counts))


def _axis_winding(tri: np.ndarray, grid: Grid, axis: int) -> np.ndarray:
    """Winding number of every cell counted along rays in +``axis`` (shape = grid.shape)."""
    a, b = [k for k in range(3) if k != axis]
    na, nb, nc = grid.shape[a], grid.shape[b], grid.shape[axis]
    acc = np.zeros((na, nb, nc + 1), dtype=np.int32)
    p0, p1, p2 = tri[:, 0], tri[:, 1], tri[:, 2]
    # signed doubled area in the (a, b) projection = normal component along the axis
    cross = ((p1[:, a] - p0[:, a]) * (p2[:, b] - p0[:, b])
             - (p2[:, a] - p0[:, a]) * (p1[:, b] - p0[:, b]))
    ok = cross != 0
    t = tri[ok]
    cross = cross[ok]
    order = np.argsort([a, b, axis])  # back to (x, y, z) order
    if len(t) == 0:
        return np.transpose(acc[:, :, :nc], order)
    ja, jb = _JITTER[a], _JITTER[b]
    lo_a = np.ceil((t[:, :, a].min(axis=1) - grid.lo[a]) / grid.step[a] - ja).astype(np.int64)
    hi_a = np.floor((t[:, :, a].max(axis=1) - grid.lo[a]) / grid.step[a] - ja).astype(np.int64)
    lo_b = np.ceil((t[:, :, b].min(axis=1) - grid.lo[b]) / grid.step[b] - jb).astype(np.int64)
    hi_b = np.floor((t[:, :, b].max(axis=1) - grid.lo[b]) / grid.step[b] - jb).astype(np.int64)
    lo_a, lo_b = np.maximum(lo_a, 0), np.maximum(lo_b, 0)
    hi_a, hi_b = np.minimum(hi_a, na - 1), np.minimum(hi_b, nb - 1)
    ca = np.maximum(hi_a - lo_a + 1, 0)
    cb = np.maximum(hi_b - lo_b + 1, 0)
    count = ca * cb
    keep = count > 0
    if not keep.any():
        return np.transpose(acc[:, :, :nc], order)
    t, cross, lo_a, lo_b, ca, count = t[keep], cross[keep], lo_a[keep], lo_b[keep], ca[keep], \
        count[keep]
    # process in chunks so the hit arrays stay bounded in memory
    bounds = np.cumsum(count)
    chunk = 4_000_000
    start = 0
    while start < len(t):
        base = bounds[start - 1] if start else 0
        stop = int(np.searchsorted(bounds, base + chunk, side="right"))
        stop = max(stop, start + 1)
        sl = slice(start, stop)
        cnt = count[sl]
        tid = np.repeat(np.arange(start, stop), cnt)
        local = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ia = lo_a[tid] + local % ca[tid]
        ib = lo_b[tid] + local // ca[tid]
        xa = grid.lo[a] + (ia + ja) * grid.step[a]
        xb = grid.lo[b] + (ib + jb) * grid.step[b]
        tt = t[tid]
        # barycentric coordinates in the projection
        d = cross[tid]
        w0 = ((tt[:, 1, a] - xa) * (tt[:, 2, b] - xb) - (tt[:, 2, a] - xa) * (tt[:, 1, b] - xb)) / d
        w1 = ((tt[:, 2, a] - xa) * (tt[:, 0, b] - xb) - (tt[:, 0, a] - xa) * (tt[:, 2, b] - xb)) / d
        w2 = 1.0 - w0 - w1
        inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
        if inside.any():
            tid, ia, ib = tid[inside], ia[inside], ib[inside]
            zc = (w0[inside] * tt[inside, 0, axis] + w1[inside] * tt[inside, 1, axis]
                  + w2[inside] * tt[inside, 2, axis])
            k = np.ceil((zc - grid.lo[axis]) / grid.step[axis] - _JITTER[axis]).astype(np.int64)
            k = np.clip(k, 0, nc)
            # entering the solid (normal against the ray) counts +1 for the cells above
            sign = np.where(cross[tid] < 0, 1, -1).astype(np.int32)
            if axis == 1:  # (a, b) = (0, 2): the projection's orientation is reversed
                sign = -sign
            np.add.at(acc, (ia, ib, k), sign)
        start = stop
    w = np.cumsum(acc[:, :, :nc], axis=2)
    return np.transpose(w, order)


def winding_votes(vertices, faces, grid: Grid) -> np.ndarray:
    """Integer winding numbers of the grid's points along x, y and z rays: (3,) + grid.shape."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"need (n, 3) vertices and (m, 3) faces, got {v.shape}, {f.shape}")
    tri = v[f]
    return np.stack([_axis_winding(tri, grid, ax) for ax in range(3)])


def mesh_occupancy(vertices, faces, grid: Grid, components=None,
                   rule: str = "parity") -> np.ndarray:
    """Boolean occupancy of the grid's points (flat, C order) by the mesh.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    components : list of (k,) int arrays of face indices, optional
        Shells to count separately; nested shells combine by parity, the others by union.
        Default: all faces as one shell.
    rule : "parity" or "nonzero"
        ``parity`` (a mesh from a file: each shell consistently wound, inward or outward,
        odd winding = inside) or ``nonzero`` (a CAD tessellation, outward by construction,
        whose faces need not share vertices: winding >= 1 = inside, overlapping solids too).
    """
    if rule not in ("parity", "nonzero"):
        raise ValueError(f"rule must be 'parity' or 'nonzero', got {rule!r}")
    if components is None or rule == "nonzero":
        components = [np.arange(len(faces))]
    occ = np.zeros(grid.shape, dtype=bool)
    for comp in components:
        votes = winding_votes(vertices, np.asarray(faces)[comp], grid)
        if rule == "parity":
            inside = (np.abs(votes) % 2 == 1).sum(axis=0) >= 2  # two of three rays agree
        else:
            inside = (votes >= 1).sum(axis=0) >= 2
        occ ^= inside
    return occ.ravel()


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean occupancies (1.0 when both are empty)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    union = int(np.count_nonzero(a | b))
    if union == 0:
        return 1.0
    return int(np.count_nonzero(a & b)) / union


def surface_samples(vertices, faces, n: int = 20_000, seed: int = 0,
                    centroids: bool = True):
    """Area-uniform random points on a triangle mesh: ``(points (k, 3), face index (k,))``.

    With ``centroids`` every face also gets its centroid, so small faces are never missed.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = area.sum()
    if not total > 0:
        raise ValueError("mesh has no area")
    rng = np.random.RandomState(seed)
    count = rng.multinomial(n, area / total)
    fid = np.repeat(np.arange(len(f)), count)
    r1, r2 = rng.random_sample(len(fid)), rng.random_sample(len(fid))
    s = np.sqrt(r1)
    w0, w1, w2 = 1 - s, s * (1 - r2), s * r2
    pts = w0[:, None] * tri[fid, 0] + w1[:, None] * tri[fid, 1] + w2[:, None] * tri[fid, 2]
    if not centroids:
        return pts, fid
    cen = tri.mean(axis=1)
    return np.vstack([pts, cen]), np.concatenate([fid, np.arange(len(f))])


def point_mesh_distance(points, vertices, faces, k: int = 4) -> np.ndarray:
    """Distance of each point to a triangle mesh.

    Exact point-triangle distances to the triangles of the ``k`` nearest dense surface samples
    (a KD-tree, no loop over points) and to their edge neighbours: a point on a big CAD
    triangle whose nearest samples all fell on the next triangle of the same face still finds
    its own.
    """
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    p = np.asarray(points, dtype=np.float64)
    samples, fid = surface_samples(v, f, n=int(min(max(3 * len(f), 40_000), 300_000)), seed=1,
                                   centroids=False)
    tree = cKDTree(samples)
    k = min(k, len(samples))
    _, idx = tree.query(p, k=k)
    idx = np.atleast_2d(idx).reshape(len(p), k)
    _, face_edges, edge_faces, _ = edge_topology(f, len(v))
    # the (up to 3) faces across each face's edges
    ef = edge_faces[face_edges]  # (m, 3, 2)
    own = np.arange(len(f))[:, None, None]
    nbr = np.where(ef[:, :, 0:1] == own, ef[:, :, 1:2], ef[:, :, 0:1])[:, :, 0]  # (m, 3)
    best = np.full(len(p), np.inf)
    tri = v[f]
    for j in range(k):
        base = fid[idx[:, j]]
        for cand in (base, nbr[base, 0], nbr[base, 1], nbr[base, 2]):
            ok = cand >= 0
            if not ok.any():
                continue
            t = tri[cand[ok]]
            d = _point_triangle_distance(p[ok], t[:, 0], t[:, 1], t[:, 2])
            best[ok] = np.minimum(best[ok], d)
    return best


def _point_triangle_distance(p, a, b, c) -> np.ndarray:
    """Vectorised exact distance from points p to triangles (a, b, c), all (k, 3)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
    closest = a + v[:, None] * ab + w[:, None] * ac  # inside the face
    # regions (Ericson, Real-Time Collision Detection 5.1.5)
    m = (d1 <= 0) & (d2 <= 0)
    closest[m] = a[m]
    m2 = (d3 >= 0) & (d4 <= d3)
    closest[m2] = b[m2]
    m3 = (d6 >= 0) & (d5 <= d6)
    closest[m3] = c[m3]
    with np.errstate(divide="ignore", invalid="ignore"):
        m4 = (vc <= 0) & (d1 >= 0) & (d3 <= 0) & ~(m | m2 | m3)
        t4 = d1 / (d1 - d3)
        closest[m4] = a[m4] + t4[m4, None] * ab[m4]
        m5 = (vb <= 0) & (d2 >= 0) & (d6 <= 0) & ~(m | m2 | m3 | m4)
        t5 = d2 / (d2 - d6)
        closest[m5] = a[m5] + t5[m5, None] * ac[m5]
        m6 = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0) & ~(m | m2 | m3 | m4 | m5)
        t6 = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        closest[m6] = b[m6] + t6[m6, None] * (c[m6] - b[m6])
    bad = ~np.isfinite(closest).all(axis=1)
    if bad.any():  # degenerate triangles: nearest vertex
        dd = np.stack([np.linalg.norm(p[bad] - x[bad], axis=1) for x in (a, b, c)])
        closest[bad] = np.stack([a[bad], b[bad], c[bad]])[np.argmin(dd, axis=0),
                                                           np.arange(bad.sum())]
    return np.linalg.norm(p - closest, axis=1)


def agreement(mesh_v, mesh_f, model_v, model_f, n_cells: int = 1_000_000,
              n_samples: int = 20_000, tol_share: float = 0.005) -> dict:
    """How well a model (its tessellation) agrees with a mesh: the figures a user reads.

    Parameters
    ----------
    mesh_v, mesh_f : the mesh (any orientation per shell)
    model_v, model_f : the model's tessellation (closed, outward solids; faces need not
        share vertices: counted by the non-zero winding rule)
    tol_share : float
        Mesh surface farther than ``tol_share`` x the mesh's box diagonal from the model is
        "not explained".

    Returns
    -------
    dict
        ``iou`` (volumetric, on a grid of about ``n_cells`` points over both boxes),
        ``mesh_to_model`` / ``model_to_mesh``: ``{"rms", "max", "rms_pct", "max_pct"}``
        (distances; ``_pct`` = % of the mesh's box diagonal), ``unexplained_share`` (share of
        the mesh's area farther than the tolerance), ``tolerance``, ``diagonal``,
        ``unexplained_faces`` (mesh face ids, for colouring), ``seconds``.
    """
    import time as _time

    t0 = _time.perf_counter()
    mv = np.asarray(mesh_v, dtype=np.float64)
    mf = np.asarray(mesh_f, dtype=np.int64)
    sv = np.asarray(model_v, dtype=np.float64)
    sf = np.asarray(model_f, dtype=np.int64)
    diag = float(np.linalg.norm(mv.max(axis=0) - mv.min(axis=0)))
    out = {"diagonal": diag, "tolerance": tol_share * diag}
    if len(sf) == 0:
        out.update({"iou": 0.0, "mesh_to_model": None, "model_to_mesh": None,
                    "unexplained_share": 1.0, "unexplained_faces": list(range(len(mf))),
                    "seconds": _time.perf_counter() - t0})
        return out
    lo = np.minimum(mv.min(axis=0), sv.min(axis=0))
    hi = np.maximum(mv.max(axis=0), sv.max(axis=0))
    grid = make_grid(lo, hi, n_cells)
    a = np.zeros(grid.size, dtype=bool)
    for shells in _bodies(mv, mf):  # parity inside a body, union between bodies
        a |= mesh_occupancy(mv, mf, grid, shells)
    b = mesh_occupancy(sv, sf, grid, rule="nonzero")
    out["iou"] = iou(a, b)
    ps, _ = surface_samples(mv, mf, n_samples, seed=0, centroids=False)
    d1 = point_mesh_distance(ps, sv, sf)
    qs, _ = surface_samples(sv, sf, n_samples, seed=0, centroids=False)
    d2 = point_mesh_distance(qs, mv, mf)

    def stats(d):
        rms, mx = float(np.sqrt(np.mean(d * d))), float(d.max())
        return {"rms": rms, "max": mx, "rms_pct": 100 * rms / diag, "max_pct": 100 * mx / diag}

    out["mesh_to_model"] = stats(d1)
    out["model_to_mesh"] = stats(d2)
    far = d1 > out["tolerance"]
    # samples are area-uniform: the share of far samples is the share of unexplained area
    out["unexplained_share"] = float(far.mean())
    # a face is unexplained when the sample nearest its centroid is
    from scipy.spatial import cKDTree

    _, near = cKDTree(ps).query(mv[mf].mean(axis=1))
    out["unexplained_faces"] = np.flatnonzero(far[near]).tolist()
    out["seconds"] = _time.perf_counter() - t0
    return out


def _bodies(vertices, faces):
    """Shells grouped into bodies as the composition groups them (a shell inside another's
    box belongs to it)."""
    comps = face_components(faces, len(vertices))
    return group_bodies(vertices, faces, comps, 0.0)


# -- from meshprep.py and compose.py at b360641 ---------------------------------------------


def edge_topology(faces: np.ndarray, n_vertices: int):
    """Unique edges and the face/edge incidence.

    Returns
    -------
    edges : (e, 2) int
    face_edges : (m, 3) int
    edge_faces : (e, 2) int, -1 where missing
    edge_count : (e,) int  number of faces on each edge (>2 means non-manifold)
    """
    m = len(faces)
    he = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    hs = np.sort(he, axis=1)
    key = hs[:, 0] * np.int64(n_vertices) + hs[:, 1]
    ukey, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    edges = np.stack([ukey // n_vertices, ukey % n_vertices], axis=1)
    face_edges = inverse.reshape(m, 3)
    face_of_he = np.repeat(np.arange(m), 3)
    order = np.argsort(inverse, kind="stable")
    inv_sorted = inverse[order]
    starts = np.searchsorted(inv_sorted, np.arange(len(ukey)))
    edge_faces = np.full((len(ukey), 2), -1, dtype=np.int64)
    edge_faces[:, 0] = face_of_he[order[starts]]
    has2 = counts >= 2
    edge_faces[has2, 1] = face_of_he[order[starts[has2] + 1]]
    return edges, face_edges, edge_faces, counts


def face_components(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Face index arrays of the connected components (faces sharing a vertex), largest first."""
    f = np.asarray(faces, dtype=np.int64)
    m = len(f)
    # faces sharing a vertex are connected (robust to non-manifold seams)
    rows = np.repeat(np.arange(m), 3)
    inc = sparse.coo_matrix((np.ones(3 * m), (rows, f.ravel())), shape=(m, n_vertices)).tocsr()
    vcomp_graph = inc.T @ inc
    ncomp, vlab = csgraph.connected_components(vcomp_graph, directed=False)
    flab = vlab[f[:, 0]]
    comps = [np.flatnonzero(flab == c) for c in range(ncomp)]
    comps.sort(key=len, reverse=True)
    return comps


def group_bodies(vertices, faces, comps, min_share: float) -> list[list[np.ndarray]]:
    """Shells grouped into bodies: a shell whose box lies inside a bigger body's box joins it."""
    v = np.asarray(vertices)
    boxes = []
    for c in comps:
        pts = v[np.unique(faces[c])]
        boxes.append((pts.min(axis=0), pts.max(axis=0)))
    vol = [float(np.prod(np.maximum(hi - lo, 0))) for lo, hi in boxes]
    order = np.argsort(vol)[::-1]
    total = max(sum(vol), 1e-300)
    bodies: list[tuple[np.ndarray, np.ndarray, list]] = []
    diag = float(np.linalg.norm(v.max(axis=0) - v.min(axis=0)))
    eps = 1e-6 * diag
    for k in order:
        lo, hi = boxes[k]
        for blo, bhi, members in bodies:
            if np.all(lo >= blo - eps) and np.all(hi <= bhi + eps):
                members.append(comps[k])
                break
        else:
            if vol[k] >= min_share * total or not bodies:
                bodies.append((lo, hi, [comps[k]]))
    return [members for _, _, members in bodies]
