"""Inside / outside of a triangle mesh on a grid, and the agreement of a model with it.

The whole-part composition (:mod:`freecad_pcs.engine.compose`) decides between candidate
features by how well their union and differences agree with the mesh's volume. That needs the
mesh's occupancy once, robustly (real CAD exports and scans are often not watertight), and
cheaply; the features' own occupancy is then tested analytically at the same points.

Representation: the centres of a regular grid over the part's box (about ``n_cells`` cells;
never fewer than ``min_cells`` across the thinnest side, so a 3 mm tray of 356 mm still gets
cells through its thickness). Inside-ness is the winding number along rays, counted exactly by
signed ray crossings: for each of the three axis directions, every triangle is rasterised into
the grid's columns along that axis (a point-in-triangle test of the column's centre), each hit
adds the sign of the triangle's normal component to the cells above it, and a cumulative sum
gives the winding number of every cell on that axis. On a closed, consistently oriented mesh
the three counts agree and equal the generalised winding number (Jacobson et al. 2013) at the
cell centres; where a mesh has holes the counts of the three axes differ near them, and the
median of the three votes is the answer (a single missing triangle spoils one ray, not three).
Cost: O(faces + hits) with numpy, no per-point loop over triangles; about 0.1-0.3 s for 400k
cells and 100k faces here.

Separate shells: each connected component is oriented outward on its own, so the winding
numbers of nested shells (the bore of a cup exported as its own shell) add up to 2 inside
both; shells are therefore combined by parity inside one body (odd = material) and by union
between bodies that do not contain each other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def cell_box(grid: Grid, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """Index range ``[i0, i1)`` per axis of the grid's points inside the box ``lo .. hi``."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    shape = np.asarray(grid.shape)
    i0 = np.ceil((lo - grid.lo) / grid.step - _JITTER).astype(np.int64)
    i1 = np.floor((hi - grid.lo) / grid.step - _JITTER).astype(np.int64) + 1
    return np.clip(i0, 0, shape), np.clip(i1, 0, shape)


def _axis_winding(tri: np.ndarray, grid: Grid, axis: int, box=None) -> np.ndarray:
    """Winding number of every cell counted along rays in +``axis``.

    ``box`` = ``(i0, i1)``: only the cells of that index range (shape ``i1 - i0``), exactly as
    the whole grid would give them there (every triangle must lie in the box's cells' span).
    Default: the whole grid (shape = grid.shape).
    """
    a, b = [k for k in range(3) if k != axis]
    if box is None:
        i0, i1 = np.zeros(3, dtype=np.int64), np.asarray(grid.shape, dtype=np.int64)
    else:
        i0, i1 = (np.asarray(x, dtype=np.int64) for x in box)
    na, nb, nc = (int(i1[k] - i0[k]) for k in (a, b, axis))
    order = np.argsort([a, b, axis])  # back to (x, y, z) order
    empty = np.zeros((na, nb, nc), dtype=np.int32)
    if min(na, nb, nc) <= 0 or len(tri) == 0:
        return np.transpose(empty, order)
    ta, tb = tri[:, :, a], tri[:, :, b]
    # signed doubled area in the (a, b) projection = normal component along the axis
    cross = ((ta[:, 1] - ta[:, 0]) * (tb[:, 2] - tb[:, 0])
             - (ta[:, 2] - ta[:, 0]) * (tb[:, 1] - tb[:, 0]))
    ja, jb = _JITTER[a], _JITTER[b]
    amin = np.minimum(np.minimum(ta[:, 0], ta[:, 1]), ta[:, 2])
    amax = np.maximum(np.maximum(ta[:, 0], ta[:, 1]), ta[:, 2])
    bmin = np.minimum(np.minimum(tb[:, 0], tb[:, 1]), tb[:, 2])
    bmax = np.maximum(np.maximum(tb[:, 0], tb[:, 1]), tb[:, 2])
    lo_a = np.maximum(np.ceil((amin - grid.lo[a]) / grid.step[a] - ja).astype(np.int64), i0[a])
    hi_a = np.minimum(np.floor((amax - grid.lo[a]) / grid.step[a] - ja).astype(np.int64),
                      i1[a] - 1)
    lo_b = np.maximum(np.ceil((bmin - grid.lo[b]) / grid.step[b] - jb).astype(np.int64), i0[b])
    hi_b = np.minimum(np.floor((bmax - grid.lo[b]) / grid.step[b] - jb).astype(np.int64),
                      i1[b] - 1)
    ca = hi_a - lo_a + 1
    cb = hi_b - lo_b + 1
    keep = np.flatnonzero((ca > 0) & (cb > 0) & (cross != 0))
    if len(keep) == 0:
        return np.transpose(empty, order)
    t, cross, lo_a, lo_b, ca = tri[keep], cross[keep], lo_a[keep], lo_b[keep], ca[keep]
    cb = cb[keep]
    count = ca * cb
    size = na * nb * (nc + 1)
    acc = None
    # process in chunks so the hit arrays stay bounded in memory
    bounds = np.cumsum(count)
    chunk = 4_000_000
    start = 0
    while start < len(t):
        base = bounds[start - 1] if start else 0
        stop = int(np.searchsorted(bounds, base + chunk, side="right"))
        stop = max(stop, start + 1)
        cnt = count[start:stop]
        if len(cnt) and int(cnt.max()) == 1:  # the common case: one column per triangle
            tid = np.arange(start, stop)
            ia, ib = lo_a[tid], lo_b[tid]
        else:
            tid, ia, ib = _row_spans(t, start, stop, lo_a, ca, lo_b, cb, grid, a, b)
        xa = grid.lo[a] + (ia + ja) * grid.step[a]
        xb = grid.lo[b] + (ib + jb) * grid.step[b]
        tt = t[tid]
        # barycentric coordinates in the projection
        d = cross[tid]
        w0 = ((tt[:, 1, a] - xa) * (tt[:, 2, b] - xb) - (tt[:, 2, a] - xa) * (tt[:, 1, b] - xb)) / d
        w1 = ((tt[:, 2, a] - xa) * (tt[:, 0, b] - xb) - (tt[:, 0, a] - xa) * (tt[:, 2, b] - xb)) / d
        w2 = 1.0 - w0 - w1
        inside = np.flatnonzero((w0 >= 0) & (w1 >= 0) & (w2 >= 0))
        if len(inside):
            tid, ia, ib, tt = tid[inside], ia[inside], ib[inside], tt[inside]
            zc = (w0[inside] * tt[:, 0, axis] + w1[inside] * tt[:, 1, axis]
                  + w2[inside] * tt[:, 2, axis])
            k = np.ceil((zc - grid.lo[axis]) / grid.step[axis] - _JITTER[axis]).astype(np.int64)
            # below the box: counts for all of its cells; above it: for none of them
            k = np.clip(k - i0[axis], 0, nc)
            # entering the solid (normal against the ray) counts +1 for the cells above
            sign = np.where(cross[tid] < 0, 1.0, -1.0)
            if axis == 1:  # (a, b) = (0, 2): the projection's orientation is reversed
                sign = -sign
            flat = ((ia - i0[a]) * nb + (ib - i0[b])) * (nc + 1) + k
            hits = np.bincount(flat, weights=sign, minlength=size)  # sums of +-1: exact
            acc = hits if acc is None else acc + hits
        start = stop
    if acc is None:
        return np.transpose(empty, order)
    acc = acc.astype(np.int32).reshape(na, nb, nc + 1)
    w = np.cumsum(acc[:, :, :nc], axis=2, dtype=np.int32)
    return np.transpose(w, order)


def _ranges_of(counts: np.ndarray) -> np.ndarray:
    """``0..counts[k]-1`` for every k, concatenated."""
    return np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)


def _row_spans(t, start, stop, lo_a, ca, lo_b, cb, grid: Grid, a: int, b: int):
    """Candidate columns ``(triangle, ia, ib)`` of triangles ``start:stop``: per grid row
    ``ia`` only the ``ib`` where the row's line meets the triangle (one column wider each
    side), not the triangle's whole bounding box.

    A CAD export's long thin triangles lie across their boxes: on the tray (a 355 mm plate,
    4,520 faces) the boxes held about 20 times the columns the triangles cover. The
    barycentric test after this decides as before, so the winding numbers are the same.
    """
    tr = np.arange(start, stop)
    rc = ca[tr]
    rt = np.repeat(tr, rc)  # each row's triangle
    ria = lo_a[rt] + _ranges_of(rc)
    xa = grid.lo[a] + (ria + _JITTER[a]) * grid.step[a]
    P = t[rt]
    bl = np.full(len(rt), np.inf)
    bh = np.full(len(rt), -np.inf)
    for e0, e1 in ((0, 1), (1, 2), (2, 0)):
        pa, qa, pb, qb = P[:, e0, a], P[:, e1, a], P[:, e0, b], P[:, e1, b]
        da = qa - pa
        with np.errstate(divide="ignore", invalid="ignore"):
            u = (xa - pa) / da
        ok = (da != 0) & (u >= 0.0) & (u <= 1.0)
        bx = pb + np.where(ok, u, 0.0) * (qb - pb)
        bl = np.where(ok, np.minimum(bl, bx), bl)
        bh = np.where(ok, np.maximum(bh, bx), bh)
    found = np.isfinite(bl) & np.isfinite(bh)
    jb = _JITTER[b]
    j0 = np.ceil((np.where(found, bl, 0.0) - grid.lo[b]) / grid.step[b] - jb).astype(np.int64) - 1
    j1 = np.floor((np.where(found, bh, 0.0) - grid.lo[b]) / grid.step[b] - jb).astype(np.int64) + 1
    first, last = lo_b[rt], lo_b[rt] + cb[rt] - 1
    j0 = np.where(found, np.maximum(j0, first), first)  # no crossing found: the whole box row
    j1 = np.where(found, np.minimum(j1, last), last)
    n = np.maximum(j1 - j0 + 1, 0)
    return np.repeat(rt, n), np.repeat(ria, n), np.repeat(j0, n) + _ranges_of(n)


def winding_votes(vertices, faces, grid: Grid, box=None) -> np.ndarray:
    """Integer winding numbers of the grid's points along x, y and z rays: (3,) + grid.shape.

    ``box`` = ``(i0, i1)`` (see :func:`cell_box`; it must hold the faces' bounding box): the
    votes of that index range only, (3,) + ``i1 - i0``, the same numbers as the whole grid's
    there.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"need (n, 3) vertices and (m, 3) faces, got {v.shape}, {f.shape}")
    return _votes(v[f], grid, box)


def _votes(tri: np.ndarray, grid: Grid, box=None) -> np.ndarray:
    return np.stack([_axis_winding(tri, grid, ax, box) for ax in range(3)])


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

    Each shell is counted on the cells of its own bounding box only: outside it a point is off
    the box along some axis, so the rays of the two other axes miss the shell and at most one
    of the three votes can be inside (the same answer as counting on the whole grid, holes or
    not).
    """
    if rule not in ("parity", "nonzero"):
        raise ValueError(f"rule must be 'parity' or 'nonzero', got {rule!r}")
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if components is None or rule == "nonzero":
        components = [np.arange(len(f))]
    occ = np.zeros(grid.shape, dtype=bool)
    for comp in components:
        if len(comp) == 0:
            continue
        tri = v[f[comp]]
        used = np.zeros(len(v), dtype=bool)
        used[f[comp].ravel()] = True
        corners = v[used]
        i0, i1 = cell_box(grid, corners.min(axis=0), corners.max(axis=0))
        if np.any(i1 <= i0):
            continue
        inside = np.zeros(tuple(i1 - i0), dtype=np.uint8)
        for ax in range(3):
            w = _axis_winding(tri, grid, ax, (i0, i1))
            # odd winding (parity) or winding >= 1 (nonzero) along this axis
            inside += ((w & 1) if rule == "parity" else (w >= 1)).astype(np.uint8)
        occ[i0[0]:i1[0], i0[1]:i1[1], i0[2]:i1[2]] ^= inside >= 2  # two of three rays agree
    return occ.ravel()


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean occupancies (1.0 when both are empty)."""
    a = np.asarray(a, dtype=bool)
    b = np.asarray(b, dtype=bool)
    union = int(np.count_nonzero(a | b))
    if union == 0:
        return 1.0
    return int(np.count_nonzero(a & b)) / union


def _triangles(vertices, faces):
    """``(tri (m, 3, 3), area (m,))`` of a mesh."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    return tri, area


def surface_samples(vertices, faces, n: int = 20_000, seed: int = 0,
                    centroids: bool = True, _tri=None):
    """Area-uniform random points on a triangle mesh: ``(points (k, 3), face index (k,))``.

    With ``centroids`` every face also gets its centroid, so small faces are never missed.
    """
    tri, area = _triangles(vertices, faces) if _tri is None else _tri
    total = area.sum()
    if not total > 0:
        raise ValueError("mesh has no area")
    rng = np.random.RandomState(seed)
    count = rng.multinomial(n, area / total)
    fid = np.repeat(np.arange(len(tri)), count)
    r1, r2 = rng.random_sample(len(fid)), rng.random_sample(len(fid))
    s = np.sqrt(r1)
    w0, w1, w2 = 1 - s, s * (1 - r2), s * r2
    pts = w0[:, None] * tri[fid, 0] + w1[:, None] * tri[fid, 1] + w2[:, None] * tri[fid, 2]
    if not centroids:
        return pts, fid
    cen = tri.mean(axis=1)
    return np.vstack([pts, cen]), np.concatenate([fid, np.arange(len(tri))])


def point_mesh_distance(points, vertices, faces, k: int = 4, _tri=None) -> np.ndarray:
    """Distance of each point to a triangle mesh.

    Exact point-triangle distances to the triangles of the ``k`` nearest dense surface samples
    (a KD-tree, no loop over points) and to their edge neighbours: a point on a big CAD
    triangle whose nearest samples all fell on the next triangle of the same face still finds
    its own. Each (point, triangle) pair is measured once, however many of the point's
    samples name it.
    """
    return _DistanceTarget(vertices, faces, _tri).distance(points, k)


class _DistanceTarget:
    """A mesh prepared for :func:`point_mesh_distance`: its dense samples, their KD-tree and
    each face's edge neighbours (made once, queried by any number of points)."""

    def __init__(self, vertices, faces, _tri=None):
        from scipy.spatial import cKDTree

        from freecad_pcs.engine.meshprep import edge_topology

        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        self.tri_area = _triangles(v, f) if _tri is None else _tri
        samples, self.fid = surface_samples(v, f, n=int(min(max(3 * len(f), 40_000), 300_000)),
                                            seed=1, centroids=False, _tri=self.tri_area)
        self.n_samples = len(samples)
        # the sliding-midpoint tree builds in half the time and answers the same (exact)
        # queries
        self.tree = cKDTree(samples, balanced_tree=False, compact_nodes=False)
        _, face_edges, edge_faces, _ = edge_topology(f, len(v))
        # the (up to 3) faces across each face's edges
        ef = edge_faces[face_edges]  # (m, 3, 2)
        own = np.arange(len(f))[:, None, None]
        self.nbr = np.where(ef[:, :, 0:1] == own, ef[:, :, 1:2], ef[:, :, 0:1])[:, :, 0]

    def distance(self, points, k: int = 4) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        k = min(k, self.n_samples)
        _, idx = self.tree.query(p, k=k)
        idx = np.atleast_2d(idx).reshape(len(p), k)
        base = self.fid[idx]  # (n, k)
        cand = np.concatenate([base[:, :, None], self.nbr[base]], axis=2).reshape(len(p), 4 * k)
        cand.sort(axis=1)
        new = np.ones(cand.shape, dtype=bool)
        new[:, 1:] = cand[:, 1:] != cand[:, :-1]
        new &= cand >= 0
        row, col = np.nonzero(new)  # row-major: every point's pairs together, each has its base
        t = self.tri_area[0][cand[row, col]]
        d = _point_triangle_distance(p[row], t[:, 0], t[:, 1], t[:, 2])
        starts = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
        return np.minimum.reduceat(d, starts)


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


class MeshSide:
    """The mesh's half of :func:`agreement`, made before there is a model (the headless
    runner's freecadcmd makes it while the engine runs: 5 s at 2M faces). ``agreement`` with
    it gives the same figures as without: the mesh's occupancy is used when the grid over both
    boxes is the mesh's own (the model within the mesh's box), else counted again."""

    def __init__(self, mesh_v, mesh_f, n_cells: int = 1_000_000, n_samples: int = 20_000):
        from scipy.spatial import cKDTree

        self.v = np.asarray(mesh_v, dtype=np.float64)
        self.f = np.asarray(mesh_f, dtype=np.int64)
        self.n_cells, self.n_samples = int(n_cells), int(n_samples)
        self.lo, self.hi = self.v.min(axis=0), self.v.max(axis=0)
        self.grid = make_grid(self.lo, self.hi, self.n_cells)
        self.occ = _mesh_inside(self.v, self.f, self.grid)
        self.tri = _triangles(self.v, self.f)
        self.samples, _ = surface_samples(self.v, self.f, self.n_samples, seed=0,
                                          centroids=False, _tri=self.tri)
        self.target = _DistanceTarget(self.v, self.f, _tri=self.tri)
        # each face's nearest sample (a face is unexplained when that sample is)
        _, self.near = cKDTree(self.samples, balanced_tree=False, compact_nodes=False).query(
            self.tri[0].mean(axis=1))

    def holds(self, mesh_v, mesh_f, n_cells: int, n_samples: int) -> bool:
        """Whether this was made from these arrays (the same values) and sizes."""
        v, f = np.asarray(mesh_v), np.asarray(mesh_f)
        return (self.n_cells == int(n_cells) and self.n_samples == int(n_samples)
                and v.shape == self.v.shape and f.shape == self.f.shape
                and np.array_equal(v, self.v) and np.array_equal(f, self.f))


def _mesh_inside(mv, mf, grid) -> np.ndarray:
    """The mesh's occupancy of ``grid``: parity inside a body, union between bodies."""
    a = np.zeros(grid.size, dtype=bool)
    for shells in _bodies(mv, mf):
        a |= mesh_occupancy(mv, mf, grid, shells)
    return a


def agreement(mesh_v, mesh_f, model_v, model_f, n_cells: int = 1_000_000,
              n_samples: int = 20_000, tol_share: float = 0.005,
              mesh_side: MeshSide | None = None) -> dict:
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

    ``mesh_side``: the mesh's half made before (:class:`MeshSide`, of these arrays and sizes;
    another is ignored): the same figures, less work.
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
    side = mesh_side if (mesh_side is not None
                         and mesh_side.holds(mv, mf, n_cells, n_samples)) else None
    lo = np.minimum(mv.min(axis=0), sv.min(axis=0))
    hi = np.maximum(mv.max(axis=0), sv.max(axis=0))
    if side is not None and np.array_equal(lo, side.lo) and np.array_equal(hi, side.hi):
        grid, a = side.grid, side.occ  # the model within the mesh's box: the mesh's grid
    else:
        grid = make_grid(lo, hi, n_cells)
        a = _mesh_inside(mv, mf, grid)
    b = mesh_occupancy(sv, sf, grid, rule="nonzero")
    out["iou"] = iou(a, b)
    mesh_tri = side.tri if side is not None else _triangles(mv, mf)
    model_tri = _triangles(sv, sf)
    if side is not None:
        ps = side.samples
    else:
        ps, _ = surface_samples(mv, mf, n_samples, seed=0, centroids=False, _tri=mesh_tri)
    d1 = point_mesh_distance(ps, sv, sf, _tri=model_tri)
    qs, _ = surface_samples(sv, sf, n_samples, seed=0, centroids=False, _tri=model_tri)
    target = side.target if side is not None else _DistanceTarget(mv, mf, _tri=mesh_tri)
    d2 = target.distance(qs)

    def stats(d):
        rms, mx = float(np.sqrt(np.mean(d * d))), float(d.max())
        return {"rms": rms, "max": mx, "rms_pct": 100 * rms / diag, "max_pct": 100 * mx / diag}

    out["mesh_to_model"] = stats(d1)
    out["model_to_mesh"] = stats(d2)
    far = d1 > out["tolerance"]
    # samples are area-uniform: the share of far samples is the share of unexplained area
    out["unexplained_share"] = float(far.mean())
    # a face is unexplained when the sample nearest its centroid is
    if far.all():
        out["unexplained_faces"] = list(range(len(mf)))
    elif far.any():
        if side is not None:
            near = side.near
        else:
            from scipy.spatial import cKDTree

            _, near = cKDTree(ps, balanced_tree=False, compact_nodes=False).query(
                mesh_tri[0].mean(axis=1))
        out["unexplained_faces"] = np.flatnonzero(far[near]).tolist()
    else:
        out["unexplained_faces"] = []
    out["seconds"] = _time.perf_counter() - t0
    return out


def _bodies(vertices, faces):
    """Shells grouped into bodies as the composition groups them (a shell inside another's
    box belongs to it)."""
    from freecad_pcs.engine.compose import face_components, group_bodies

    comps = face_components(faces, len(vertices))
    return group_bodies(vertices, faces, comps, 0.0)
