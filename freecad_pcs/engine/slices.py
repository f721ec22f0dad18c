"""Whole planar slices of a mesh as closed loops, and planar regions as rasters.

A PCS is the connected piece of a plane's cut through its seed; the whole-part composition
needs the *whole* cut (every loop in the plane: a plate's outline and each of its holes), as
the extrusion profile of a prismatic part is that whole loop set (paper Sec. 3: a great circle
of normals, the direction an extrusion runs).

* :class:`MeshSlicer` keeps a mesh's edge topology and cuts it by any plane: the crossed edges
  are the loop points, each crossed face joins its two crossed edges, and following those joins
  gives closed loops (and open chains where the mesh has holes). Signed distances ``d = 0``
  count as positive, so a vertex on the plane is no special case.
* :class:`Raster` is a region of a plane (even-odd rule over loops: an outline with its holes)
  filled on a regular 2D grid by scanlines, for containment tests of many points and for
  comparing regions (2D IoU).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from freecad_pcs.engine.accel import numba_kernels


def frame_of(direction) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An orthonormal frame ``(e1, e2, n)`` with ``n`` the unit ``direction``, e1 x e2 = n.

    ``e1`` is the world axis least aligned with ``n`` projected on the plane, so a plane across
    a world axis gets world axes as its sketch axes.
    """
    n = np.asarray(direction, dtype=np.float64)
    norm = np.linalg.norm(n)
    if not norm > 0:
        raise ValueError(f"zero direction {direction!r}")
    n = n / norm
    axes = np.eye(3)
    k = int(np.argmin(np.abs(axes @ n)))
    # prefer x, then y, as the sketch's u axis when they are (nearly) across n
    for cand in (0, 1, 2):
        if abs(n[cand]) < 0.9:
            k = cand
            break
    e1 = axes[k] - (axes[k] @ n) * n
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    return e1, e2, n


class MeshSlicer:
    """Cut one mesh by many planes.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    """

    def __init__(self, vertices, faces):
        from freecad_pcs.engine.meshprep import edge_topology

        self.v = np.asarray(vertices, dtype=np.float64)
        self.f = np.asarray(faces, dtype=np.int64)
        self.edges, self.face_edges, _, _ = edge_topology(self.f, len(self.v))

    def loops(self, origin, normal, min_points: int = 3) -> tuple[list, list]:
        """Closed loops and open chains of the cut by the plane through ``origin``.

        On a consistently wound mesh each crossed face leads from the edge where its winding
        leaves the positive side to the edge where it comes back, so every loop point has one
        successor and the loops are the cycles of that map (all loops run the same way round).

        Returns
        -------
        loops : list of (k, 3) float (closed, last point not repeated)
        chains : list of (k, 3) float (open: the mesh has a boundary or a seam there)
        """
        n = np.asarray(normal, dtype=np.float64)
        d = (self.v - np.asarray(origin, dtype=np.float64)) @ n
        return self.loops_from_distances(d, min_points)

    def loops_from_distances(self, d, min_points: int = 3, faces=None,
                             level: float = 0.0, compiled: bool = True) -> tuple[list, list]:
        """As :meth:`loops`, given every vertex's signed distance ``d - level`` to the plane.

        ``faces``: indices of faces that include every face the plane crosses (a face is
        crossed when its vertices' ``d - level >= 0`` differ), increasing; only those are
        looked at (the same loops as the whole mesh gives, at the cost of the candidates).
        With ``faces``, ``compiled`` and numba installed, a compiled kernel gives the same
        loops (:func:`freecad_pcs.engine._kernels.loops_from_faces`).
        """
        if faces is not None and compiled:
            kernels = numba_kernels()
            if kernels is not None:
                got = kernels.loops_from_faces(self, d, level, faces, min_points)
                if got is not None:
                    return got
        ea, eb = self.edges[:, 0], self.edges[:, 1]
        fe = self.face_edges
        if faces is None:
            if level:
                d, level = d - level, 0.0
            pos = d >= 0
            crossed = pos[ea] != pos[eb]
            if not crossed.any():
                return [], []
            P = pos[self.f]
            down = P & ~np.roll(P, -1, axis=1)  # edge k runs from vertex k (+) to k+1 (-)
            up = ~P & np.roll(P, -1, axis=1)
            hit = down.any(axis=1)
            if not hit.any():
                return [], []
            ids = np.flatnonzero(crossed)
            rows = np.flatnonzero(hit)
            e_down = fe[rows, np.argmax(down[rows], axis=1)]
            e_up = fe[rows, np.argmax(up[rows], axis=1)]
            src = np.searchsorted(ids, e_down)
            dst = np.searchsorted(ids, e_up)
        else:
            faces = np.asarray(faces, dtype=np.int64)
            P = (d[self.f[faces]] - level) >= 0
            down = P & ~np.roll(P, -1, axis=1)
            up = ~P & np.roll(P, -1, axis=1)
            hit = np.flatnonzero(down.any(axis=1))
            if len(hit) == 0:
                return [], []
            rows = faces[hit]
            e_down = fe[rows, np.argmax(down[hit], axis=1)]
            e_up = fe[rows, np.argmax(up[hit], axis=1)]
            # the crossed edges are the down and up edges of the crossed faces
            ids = np.unique(np.concatenate([e_down, e_up]))
            src = np.searchsorted(ids, e_down)
            dst = np.searchsorted(ids, e_up)
        da, db = d[ea[ids]] - level, d[eb[ids]] - level
        t = da / (da - db)
        pts = self.v[ea[ids]] + t[:, None] * (self.v[eb[ids]] - self.v[ea[ids]])
        m = len(ids)
        nxt = np.full(m, -1, dtype=np.int64)
        nxt[src] = dst
        indeg = np.bincount(dst, minlength=m)
        outdeg = np.bincount(src, minlength=m)
        if indeg.max(initial=0) > 1 or outdeg.max(initial=0) > 1:
            return self._loops_undirected(src, dst, pts, min_points)
        nx = nxt.tolist()
        seen = bytearray(m)
        loops, chains = [], []
        # chains first: start where nothing leads in
        starts = np.flatnonzero((indeg == 0) & (outdeg == 1)).tolist()
        for s0 in starts + list(range(m)):
            if seen[s0]:
                continue
            path = []
            cur = s0
            while cur >= 0 and not seen[cur]:
                seen[cur] = 1
                path.append(cur)
                cur = nx[cur]
            if len(path) < min_points:
                continue
            closed = cur == s0
            (loops if closed else chains).append(pts[path])
        return loops, chains

    @staticmethod
    def _loops_undirected(a, b, pts, min_points):
        """Fallback for inconsistently wound or non-manifold meshes: follow joins either way."""
        m = len(pts)
        adj = sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m)).tocsr()
        adj = adj + adj.T
        deg = np.asarray((adj > 0).sum(axis=1)).ravel()
        ncomp, comp = csgraph.connected_components(adj, directed=False)
        nbr = [[] for _ in range(m)]
        for x, y in zip(a.tolist(), b.tolist()):
            nbr[x].append(y)
            nbr[y].append(x)
        loops, chains = [], []
        order = np.argsort(comp, kind="stable")
        starts = np.searchsorted(comp[order], np.arange(ncomp + 1))
        for c in range(ncomp):
            members = order[starts[c]:starts[c + 1]]
            if len(members) < min_points:
                continue
            ends = members[deg[members] == 1]
            closed = len(ends) == 0 and np.all(deg[members] == 2)
            start = int(ends[0]) if len(ends) else int(members[0])
            path = [start]
            prev, cur = -1, start
            seen = {start}
            while True:
                nxt = [y for y in nbr[cur] if y != prev and y not in seen]
                if not nxt:
                    break
                prev, cur = cur, nxt[0]
                seen.add(cur)
                path.append(cur)
            if len(path) < min_points:
                continue
            (loops if closed and len(path) == len(members) else chains).append(pts[path])
        return loops, chains


def to_2d(points, origin, e1, e2) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    return np.stack([p @ e1, p @ e2], axis=1)


def loop_area(p2) -> float:
    """Signed area of a closed 2D polyline (counter-clockwise positive)."""
    p = np.asarray(p2, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass
class Raster:
    """A planar region sampled on a regular grid of points ``lo + (index + 0.5) * step``.

    Attributes
    ----------
    lo : (2,) float
    step : (2,) float
    mask : (nu, nv) bool
    """

    lo: np.ndarray
    step: np.ndarray
    mask: np.ndarray

    def __getstate__(self):
        # the compose workers send hundreds of rasters back: the mask as bits, 8x smaller
        return {"lo": self.lo, "step": self.step, "shape": self.mask.shape,
                "bits": np.packbits(self.mask, axis=None)}

    def __setstate__(self, state):
        shape = tuple(state["shape"])
        self.lo, self.step = state["lo"], state["step"]
        self.mask = np.unpackbits(state["bits"], count=int(np.prod(shape))).reshape(
            shape).astype(bool)

    @classmethod
    def empty_like(cls, other: "Raster") -> "Raster":
        return cls(other.lo, other.step, np.zeros_like(other.mask))

    @classmethod
    def frame(cls, lo, hi, cells: int = 320) -> "Raster":
        """An empty raster over ``lo .. hi`` with about ``cells`` cells on the longer side."""
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        ext = np.maximum(hi - lo, 1e-12)
        h = ext.max() / cells
        shape = np.maximum(np.ceil(ext / h).astype(int), 4)
        step = ext / shape
        return cls(lo, step, np.zeros(tuple(shape), dtype=bool))

    def filled(self, loops, compiled: bool = True) -> "Raster":
        """A new raster of the same frame: the even-odd region of ``loops`` ((k, 2) arrays).

        With ``compiled`` and numba installed, a compiled kernel fills the loops' window (the
        same cells: :func:`freecad_pcs.engine._kernels.fill_window`)."""
        nu, nv = self.mask.shape
        loops = [np.asarray(p, dtype=np.float64) for p in loops if len(p) >= 3]
        mask = np.zeros((nu, nv), dtype=bool)
        if not loops:
            return Raster(self.lo, self.step, mask)
        allp = np.vstack(loops)
        # only the window of the loops' box is filled (a small hole costs its own size)
        i_lo = max(int(np.floor((allp[:, 0].min() - self.lo[0]) / self.step[0])) - 1, 0)
        i_hi = min(int(np.ceil((allp[:, 0].max() - self.lo[0]) / self.step[0])) + 1, nu)
        j_lo = max(int(np.floor((allp[:, 1].min() - self.lo[1]) / self.step[1])) - 1, 0)
        j_hi = min(int(np.ceil((allp[:, 1].max() - self.lo[1]) / self.step[1])) + 1, nv)
        if i_hi <= i_lo or j_hi <= j_lo:
            return Raster(self.lo, self.step, mask)
        kernels = numba_kernels() if compiled else None
        if kernels is not None:
            mask[i_lo:i_hi, j_lo:j_hi] = kernels.fill_window(loops, self.lo, self.step, i_lo,
                                                             i_hi, j_lo, j_hi)
            return Raster(self.lo, self.step, mask)
        wu, wv = i_hi - i_lo, j_hi - j_lo
        vs = self.lo[1] + (np.arange(j_lo, j_hi) + 0.5) * self.step[1]
        p = allp
        q = np.vstack([np.roll(lp, -1, axis=0) for lp in loops])
        y0, y1 = p[:, 1], q[:, 1]
        lo_y, hi_y = np.minimum(y0, y1), np.maximum(y0, y1)
        # rows whose v lies in [lo_y, hi_y): half-open so shared vertices count once
        j0 = np.ceil((lo_y - self.lo[1]) / self.step[1] - 0.5).astype(np.int64) - j_lo
        j1 = np.ceil((hi_y - self.lo[1]) / self.step[1] - 0.5).astype(np.int64) - 1 - j_lo
        j0 = np.maximum(j0, 0)
        j1 = np.minimum(j1, wv - 1)
        cnt = np.maximum(j1 - j0 + 1, 0)
        if cnt.sum():
            eid = np.repeat(np.arange(len(p)), cnt)
            row = j0[eid] + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
            v = vs[row]
            s = (v - y0[eid]) / (y1[eid] - y0[eid])
            x = p[eid, 0] + s * (q[eid, 0] - p[eid, 0])
            i = np.ceil((x - self.lo[0]) / self.step[0] - 0.5).astype(np.int64) - i_lo
            i = np.clip(i, 0, wu)
            # crossings per cell (np.add.at's counts, by one bincount), their parity summed
            acc = np.bincount(i * wv + row, minlength=(wu + 1) * wv).reshape(wu + 1, wv)
            mask[i_lo:i_hi, j_lo:j_hi] = (np.cumsum(acc[:wu], axis=0) & 1).astype(bool)
        return Raster(self.lo, self.step, mask)

    @property
    def area(self) -> float:
        return float(self.mask.sum() * self.step[0] * self.step[1])

    def contains(self, uv) -> np.ndarray:
        """(k,) bool: whether each (u, v) point lies in the region (nearest raster cell)."""
        uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        i = np.floor((uv[:, 0] - self.lo[0]) / self.step[0]).astype(np.int64)
        j = np.floor((uv[:, 1] - self.lo[1]) / self.step[1]).astype(np.int64)
        nu, nv = self.mask.shape
        ok = (i >= 0) & (i < nu) & (j >= 0) & (j < nv)
        out = np.zeros(len(uv), dtype=bool)
        out[ok] = self.mask[i[ok], j[ok]]
        return out

    def iou(self, other: "Raster") -> float:
        a, b = self.mask, other.mask
        union = np.count_nonzero(a | b)
        return 1.0 if union == 0 else np.count_nonzero(a & b) / union


def _square_table() -> list[list[tuple[int, int]]]:
    """Per marching-squares case (corners a, b, c, d counter-clockwise as bits 1, 2, 4, 8): the
    (from edge, to edge) segments, edges 0-3 = ab, bc, cd, da. Each segment runs from an edge
    the square's boundary leaves the inside through to the next edge it enters it through, so
    the inside is on its left and a saddle joins its two inside corners."""
    table = []
    for code in range(16):
        ins = [(code >> k) & 1 for k in range(4)]
        leave = [k for k in range(4) if ins[k] and not ins[(k + 1) % 4]]
        enter = [k for k in range(4) if not ins[k] and ins[(k + 1) % 4]]
        segs = []
        for e in leave:
            nxt = min(enter, key=lambda x: (x - e) % 4)
            segs.append((e, nxt))
        table.append(segs)
    return table


_SQUARES = _square_table()


def contour_loops(field: np.ndarray, lo, step, level: float = 0.5) -> list[np.ndarray]:
    """Closed loops where the sampled ``field`` crosses ``level`` (marching squares), the
    region ``field >= level`` on their left: outlines counter-clockwise, holes clockwise.

    ``field[i, j]`` is the value at ``lo + (i, j) * step``; outside the array it counts as
    below the level, so every loop closes. Crossings are placed by linear interpolation along
    the sample lattice, a fraction of a cell, where the outline of the thresholded cells would
    be a staircase.
    """
    F = np.pad(np.asarray(field, dtype=np.float64), 1, constant_values=-np.inf)
    nu, nv = F.shape
    b = F >= level
    a_, b_, c_, d_ = b[:-1, :-1], b[1:, :-1], b[1:, 1:], b[:-1, 1:]
    code = a_ * 1 + b_ * 2 + c_ * 4 + d_ * 8
    si, sj = np.nonzero((code > 0) & (code < 15))
    if not len(si):
        return []
    n_h = nu * nv

    def edge_id(i, j, e):
        # 0: (i, j)-(i+1, j); 1: (i+1, j)-(i+1, j+1); 2: (i, j+1)-(i+1, j+1); 3: (i, j)-(i, j+1)
        return np.select([e == 0, e == 1, e == 2],
                         [i * nv + j, n_h + (i + 1) * nv + j, i * nv + j + 1],
                         n_h + i * nv + j)

    starts, ends = [], []
    cs = code[si, sj]
    for k in range(2):
        rows = np.array([t[k] if len(t) > k else (-1, -1) for t in _SQUARES])
        e0, e1 = rows[cs, 0], rows[cs, 1]
        ok = e0 >= 0
        starts.append(edge_id(si[ok], sj[ok], e0[ok]))
        ends.append(edge_id(si[ok], sj[ok], e1[ok]))
    st = np.concatenate(starts)
    en = np.concatenate(ends)
    order = np.argsort(st, kind="stable")
    nxt = order[np.searchsorted(st[order], en)]
    # crossing points of the edges used
    horiz = st < n_h
    idx = np.where(horiz, st, st - n_h)
    i, j = idx // nv, idx % nv
    fa = F[i, j]
    fb = np.where(horiz, F[np.minimum(i + 1, nu - 1), j], F[i, np.minimum(j + 1, nv - 1)])
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(np.isfinite(fa) & np.isfinite(fb), (level - fa) / (fb - fa), 0.5)
    t = np.clip(np.nan_to_num(t, nan=0.5), 0.0, 1.0)
    u = (i - 1) + np.where(horiz, t, 0.0)
    w = (j - 1) + np.where(horiz, 0.0, t)
    xy = np.asarray(lo, dtype=np.float64) + np.stack([u, w], axis=1) * np.asarray(step)
    seen = np.zeros(len(st), dtype=bool)
    loops = []
    for e0 in range(len(st)):
        if seen[e0]:
            continue
        chain = []
        e = e0
        while not seen[e]:
            seen[e] = True
            chain.append(e)
            e = nxt[e]
        if len(chain) >= 3:
            loops.append(xy[chain])
    return loops


# -- loop checks (also used by the FreeCAD builder, cad/body.py) ---------------------------


def _orient(p, q, r) -> np.ndarray:
    """Twice the signed area of triangles ``p, q, r`` (broadcast over leading axes)."""
    return ((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
            - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))


def _crossings(a0, a1, b0, b1, eps: float) -> np.ndarray:
    """``(len(a0), len(b0))`` bool: segment ``a0[i] a1[i]`` properly crosses ``b0[j] b1[j]``.

    Orientations within ``eps`` of zero count as zero (touching is not crossing).
    """
    def sign(x):
        return np.sign(np.where(np.abs(x) > eps, x, 0.0))

    A0, A1 = a0[:, None, :], a1[:, None, :]
    B0, B1 = b0[None, :, :], b1[None, :, :]
    return ((sign(_orient(B0, B1, A0)) * sign(_orient(B0, B1, A1)) < 0)
            & (sign(_orient(A0, A1, B0)) * sign(_orient(A0, A1, B1)) < 0))


def self_intersects(p: np.ndarray, chunk: int = 256) -> bool:
    """True if two non-adjacent edges of the closed polyline ``p`` ((n, 2)) cross."""
    n = len(p)
    if n < 4:
        return False
    size = float(np.linalg.norm(np.ptp(p, axis=0)))
    eps = 1e-12 * size * size
    a0, a1 = p, np.roll(p, -1, axis=0)
    idx = np.arange(n)
    for s in range(0, n, chunk):
        hit = _crossings(a0[s:s + chunk], a1[s:s + chunk], a0, a1, eps)
        i = idx[s:s + chunk, None]
        gap = np.abs(i - idx[None, :])
        hit &= (gap > 1) & (gap < n - 1)
        if hit.any():
            return True
    return False


def loops_cross(p: np.ndarray, q: np.ndarray, chunk: int = 256) -> bool:
    """True if an edge of closed polyline ``p`` crosses an edge of ``q``."""
    lo = np.maximum(p.min(axis=0), q.min(axis=0))
    hi = np.minimum(p.max(axis=0), q.max(axis=0))
    if np.any(lo > hi):
        return False
    size = float(np.linalg.norm(np.ptp(np.vstack([p, q]), axis=0)))
    eps = 1e-12 * size * size
    p1, q1 = np.roll(p, -1, axis=0), np.roll(q, -1, axis=0)
    for s in range(0, len(p), chunk):
        if _crossings(p[s:s + chunk], p1[s:s + chunk], q, q1, eps).any():
            return True
    return False
