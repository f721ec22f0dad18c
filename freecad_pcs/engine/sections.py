"""Prominent cross-sections (PCS): the sectional Gauss map iteration (paper Sec. 4.1, Alg. 1).

For each seed vertex ``p`` two start planes are tried, with normals ``Kmax x N`` and
``Kmin x N``. Each is iterated:

1. slice the mesh with the plane through ``p``; keep the connected chain of crossing points
   through the seed (:class:`SlicingIndex` makes one slice cost what the plane's intersection
   costs, not the whole mesh);
2. interpolate the (ring-smoothed) vertex normals at the crossing points;
3. cut the chain where the surface stops being the same sweep: where the normal leaves the
   section's Gauss-map circle (its angle to the plane changes by more than ``dev_tol``) or jumps
   by more than ``jump_tol`` between neighbours: what is left is a full (closed) or partial PCS;
4. fit a plane to the normals on the Gauss map (through the origin for a great circle, centred
   for a small circle, chosen by the spread); its normal is the new sweep direction;
5. stop when the direction moves less than ``tol_deg``; keep the best iterate.

The start plane whose result has the lower Gauss-map fit residual wins (paper); when both are
exact (a clean box or a capped cylinder can be cut cleanly in two directions), the shorter
section wins, which is the cross-section of an elongated body.

:func:`compute_sections` runs this for all seeds at once (:func:`iterate_planes`): every round
slices, cuts and fits all planes still iterating in one numpy pass (:func:`slice_batch`,
:func:`cut_and_fit_batch`), so a slice's cost is its faces, not a few hundred numpy calls;
``batched=False`` runs the per-plane functions seed by seed, with the same results.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from freecad_pcs.engine.accel import numba_kernels
from freecad_pcs.engine.meshprep import MeshModel
from freecad_pcs.engine.types import Section

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SectionParams:
    """Parameters of the PCS stage (all recorded in result.json)."""

    max_iterations: int = 20
    tol_deg: float = 0.5
    dev_tol_deg: float = 10.0
    jump_tol_deg: float = 150.0
    min_points: int = 6
    min_spread: float = 0.01
    tie_error: float = 2e-4
    cell_edges: float = 2.0
    patience: int = 3

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def slicing_index(model: MeshModel, cell_edges: float = 2.0) -> "SlicingIndex":
    """The model's :class:`SlicingIndex` for ``cell_edges``, built once and kept on the model.

    The sections stage, the residual rounds of the compose stage and a loft's cap search all
    slice the same working mesh; building the index (and its batch grid) for each of them cost
    seconds at 2M faces. The index holds only what the mesh gives (its scratch arrays are
    checked, not trusted, by every slice), so sharing it changes no section.
    """
    key = ("slicing_index", float(cell_edges))
    idx = model.derived.get(key)
    if (idx is None or idx.vertices is not model.vertices or idx.faces is not model.faces
            or idx.normals is not model.smooth_normals):
        idx = SlicingIndex(model, cell_edges)
        model.derived[key] = idx
    return idx


class SlicingIndex:
    """Faces bucketed in a uniform grid of cells, so a plane only touches the cells it crosses.

    Each face goes into the cell of its centroid; a face can only cross a plane if its cell
    centre lies within the cell's reach (the farthest any of its faces extends from the centre)
    of it, and then only if its own centroid lies within its radius. The cells a plane selects
    hold the faces along its intersection curve, so the cost of a slice grows with the length
    of the intersection, not with the mesh size.
    """

    def __init__(self, model: MeshModel, cell_edges: float = 2.0):
        v, f = model.vertices, model.faces
        self.vertices = v
        self.faces = f
        self.normals = model.smooth_normals
        self.face_edges = model.face_edges
        cent = v[f].mean(axis=1)
        size = max(cell_edges * model.mean_edge_length, 1e-12)
        lo = v.min(axis=0) - 1e-9
        key = np.floor((cent - lo) / size).astype(np.int64)
        dims = key.max(axis=0) + 1
        flat = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]
        ucell, inv = np.unique(flat, return_inverse=True)
        inv = inv.reshape(-1)
        order = np.argsort(inv, kind="stable")
        self.cell_faces = order
        counts = np.bincount(inv, minlength=len(ucell))
        self.cell_ptr = np.concatenate([[0], np.cumsum(counts)])
        kz = ucell % dims[2]
        ky = (ucell // dims[2]) % dims[1]
        kx = ucell // (dims[1] * dims[2])
        self.cell_centers = lo + (np.stack([kx, ky, kz], axis=1) + 0.5) * size
        # per-face centroid and radius for a cheap second filter
        self.face_centroids = cent
        self.face_radius = np.linalg.norm(v[f] - cent[:, None, :], axis=2).max(axis=1) * (1 + 1e-9)
        self.cell_size = size
        # per-cell reach: the farthest any of its faces extends from the cell centre
        reach = np.linalg.norm(cent - self.cell_centers[inv], axis=1) + self.face_radius
        self.cell_reach = np.zeros(len(ucell))
        np.maximum.at(self.cell_reach, inv, reach)
        self.cell_reach += 1e-9 * model.bbox_diagonal
        # scratch array mapping a mesh edge to a local node (reused by every slice)
        self._edge_slot = np.zeros(len(model.edges), dtype=np.int64)
        self._mean_edge = float(model.mean_edge_length)
        self._grid = None
        self._link_scratch = None
        # position of each face in the order candidate_faces lists faces (cell, then face id)
        self.face_rank = np.empty(len(f), dtype=np.int64)
        self.face_rank[order] = np.arange(len(f))

    def batch_grid(self) -> "_BatchGrid":
        """The two-level grid :func:`slice_batch` uses (built on first use)."""
        if self._grid is None:
            self._grid = _BatchGrid(self.vertices, self.faces, self._mean_edge)
        return self._grid

    def slice(self, p: np.ndarray, n: np.ndarray):
        """The chain through ``p`` of the plane (p, n): see :func:`slice_chain`."""
        return slice_chain(self, p, n)

    def candidate_faces(self, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """Faces that may cross the plane (p, n), (m,) int."""
        dc = (self.cell_centers - p) @ n
        sel = np.flatnonzero(np.abs(dc) <= self.cell_reach)
        if len(sel) == 0:
            return np.zeros(0, dtype=np.int64)
        starts = self.cell_ptr[sel]
        counts = self.cell_ptr[sel + 1] - starts
        total = int(counts.sum())
        offs = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
        return self.cell_faces[offs + np.arange(total)]


class _BatchGrid:
    """Faces in fine cells (about one edge wide) grouped in coarse cells (``group`` fine cells
    wide), each with the bounding box of its faces; face data stored in cell order.

    A plane keeps a coarse cell when it crosses its box, then the fine cells of that coarse
    cell whose boxes it crosses, then their faces: a few faces per crossed face, without testing
    every cell of the mesh at fine resolution.
    """

    def __init__(self, v, f, mean_edge, fine_edges: float = 1.0, group: int = 4):
        size = max(fine_edges * mean_edge, 1e-12)
        tri = v[f]  # (m, 3, 3)
        cent = tri.mean(axis=1)
        lo = v.min(axis=0) - 1e-9
        key = np.floor((cent - lo) / size).astype(np.int64)
        ck = key // group
        cdims = ck.max(axis=0) + 1
        cflat = (ck[:, 0] * cdims[1] + ck[:, 1]) * cdims[2] + ck[:, 2]
        fine_in = key - ck * group  # position of the fine cell inside its coarse cell
        fflat = cflat * group ** 3 + (fine_in[:, 0] * group + fine_in[:, 1]) * group \
            + fine_in[:, 2]
        order = np.argsort(fflat, kind="stable")  # coarse, fine, face id
        self.face = order  # slot -> face id
        cs, fs = cflat[order], fflat[order]
        newf = np.ones(len(order), dtype=bool)
        newf[1:] = (fs[1:] != fs[:-1]) | (cs[1:] != cs[:-1])
        fstart = np.flatnonzero(newf)
        self.fine_ptr = np.append(fstart, len(order))  # fine cell -> face slots
        fc = cs[fstart]  # coarse id of each fine cell
        newc = np.ones(len(fstart), dtype=bool)
        newc[1:] = fc[1:] != fc[:-1]
        cstart = np.flatnonzero(newc)
        self.coarse_ptr = np.append(cstart, len(fstart))  # coarse cell -> fine cells
        tri = tri[order]
        tlo = tri.min(axis=1)
        thi = tri.max(axis=1)
        flo = np.minimum.reduceat(tlo, fstart, axis=0)
        fhi = np.maximum.reduceat(thi, fstart, axis=0)
        pad = 1e-9 * max(float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))), 1e-300)
        self.fine_c = 0.5 * (flo + fhi)
        self.fine_h = 0.5 * (fhi - flo) + pad
        clo = np.minimum.reduceat(flo, cstart, axis=0)
        chi = np.maximum.reduceat(fhi, cstart, axis=0)
        self.coarse_c = 0.5 * (clo + chi)
        self.coarse_h = 0.5 * (chi - clo) + pad
        self.fv = f[order]  # (m, 3) vertex ids in slot order
        self.xyz = tri.reshape(len(f), 9)
        self.centroid = cent[order]


# lookup for crossing patterns c01 + 2*c12 + 4*c20 -> the two crossed face-edge slots
_SLOT_A = np.array([-1, -1, -1, 0, -1, 2, 1, -1])
_SLOT_B = np.array([-1, -1, -1, 1, -1, 0, 2, -1])


def _follow(nxt: list, start: int, limit: int):
    """Nodes after ``start`` along a successor list; returns (nodes, came back to start)."""
    out = []
    cur = nxt[start]
    while cur != -1 and cur != start and len(out) < limit:
        out.append(cur)
        cur = nxt[cur]
    return out, cur == start


def slice_chain(index: SlicingIndex, p: np.ndarray, n: np.ndarray):
    """The connected chain of plane/mesh crossing points through the point nearest ``p``.

    Returns
    -------
    points : (k, 3) float, ordered along the chain
    normals : (k, 3) float, unit interpolated vertex normals
    edges : (k,) int, the crossed mesh edge of each point
    start : int, position of the point nearest ``p`` in the chain
    closed : bool, True when the chain is a cycle
    Returns None when the plane crosses nothing.
    """
    faces = index.candidate_faces(p, n)
    if len(faces) == 0:
        return None
    # signed distances of the candidate faces' vertices, measured from p, so the seed vertex
    # (on every one of its planes) is at exactly 0 and always on the positive side, whatever
    # the rounding of n; written out per coordinate as slice_batch computes them, so both give
    # the same bits for vertices on the plane
    fv = index.faces[faces]
    X = index.vertices[fv]  # (m, 3, 3)
    d = ((X[:, :, 0] - p[0]) * n[0] + (X[:, :, 1] - p[1]) * n[1]
         + (X[:, :, 2] - p[2]) * n[2])  # (m, 3)
    sg = d >= 0.0
    c01 = sg[:, 0] != sg[:, 1]
    c12 = sg[:, 1] != sg[:, 2]
    c20 = sg[:, 2] != sg[:, 0]
    code = c01.astype(np.int64) + 2 * c12 + 4 * c20
    cf = np.flatnonzero(code)
    if len(cf) == 0:
        return None
    code = code[cf]
    sa = _SLOT_A[code]
    sb = _SLOT_B[code]
    # Faces are consistently wound, so in every crossed face one crossed edge goes from the
    # positive to the negative side ("exit") and the other back ("entry"). The exit edge of a
    # face is the entry edge of the next face along the chain, so faces link into paths/cycles.
    exit_a = sg[cf, sa] & ~sg[cf, (sa + 1) % 3]
    sx = np.where(exit_a, sa, sb)  # exit slot
    se = np.where(exit_a, sb, sa)  # entry slot
    fe = index.face_edges[faces[cf]]
    rng = np.arange(len(cf))
    ex_edge = fe[rng, sx]
    en_edge = fe[rng, se]
    m = len(cf)
    scratch = index._edge_slot
    scratch[en_edge] = rng
    nxt = np.minimum(scratch[ex_edge], m - 1)
    nxt = np.where(en_edge[nxt] == ex_edge, nxt, -1)
    scratch[ex_edge] = rng
    prv = np.minimum(scratch[en_edge], m - 1)
    prv = np.where(ex_edge[prv] == en_edge, prv, -1)
    cent = index.face_centroids[faces[cf]]
    start = int(np.argmin(((cent - p) ** 2).sum(axis=1)))
    side1, closed = _follow(nxt.tolist(), start, m)
    if closed:
        order = np.asarray([start] + side1, dtype=np.int64)
        pos = 0
    else:
        side2, _ = _follow(prv.tolist(), start, m)
        order = np.asarray(side2[::-1] + [start] + side1, dtype=np.int64)
        pos = len(side2)
    # geometry only for the chain: the exit point of each face (plus the first entry if open)
    rows = cf[order]
    slots = sx[order]
    edges = ex_edge[order]
    if not closed:
        rows = np.concatenate([rows[:1], rows])
        slots = np.concatenate([se[order[:1]], slots])
        edges = np.concatenate([en_edge[order[:1]], edges])
        pos += 1
    sb2 = (slots + 1) % 3
    va = fv[rows, slots]
    vb = fv[rows, sb2]
    da = d[rows, slots]
    db = d[rows, sb2]
    t = (da / (da - db))[:, None]
    pa = index.vertices[va]
    pts = pa + t * (index.vertices[vb] - pa)
    na = index.normals[va]
    nr = na + t * (index.normals[vb] - na)
    nr /= np.maximum(np.linalg.norm(nr, axis=1), 1e-300)[:, None]
    return pts, nr, edges, pos, closed


def _cut_chain(points, normals, start, closed, n, dev_tol, jump_tol,
               crease_step=np.radians(3.0), crease_turn=np.radians(20.0)):
    """Keep the part of the chain around ``start`` that stays on one Gauss-map circle.

    Returns (points, normals, start, closed, cut, whole_ok) for the kept part; ``whole_ok`` says
    the whole loop would stay closed without the crease cuts.
    """
    k = len(points)
    dev = np.arcsin(np.clip(normals @ n, -1.0, 1.0))
    if closed:
        win = (start + np.arange(-2, 3)) % k
    else:
        win = np.arange(max(0, start - 2), min(k, start + 3))
    ref = float(np.sort(dev[win])[len(win) // 2])
    bad = np.abs(dev - ref) > dev_tol
    cosj = np.einsum("ij,ij->i", normals[:-1], normals[1:])
    jump = cosj < np.cos(jump_tol)  # jump between i and i+1
    # a crease where the angle to the plane steps: the normal turns sharply across a few points
    # and the mean angle to the plane differs on the two sides (another sweep begins; a box
    # corner turns as sharply but keeps the angle, so it stays one section)
    if k >= 8:
        w = 3
        if closed:
            dv = np.concatenate([dev[-w:], dev, dev[:w + 1]])
            nv = np.concatenate([normals[-w:], normals, normals[:w + 1]])
        else:
            dv = np.concatenate([np.repeat(dev[:1], w), dev, np.repeat(dev[-1:], w + 1)])
            nv = np.concatenate([np.repeat(normals[:1], w, 0), normals,
                                 np.repeat(normals[-1:], w + 1, 0)])
        cs = np.concatenate([[0.0], np.cumsum(dv)])
        # boundary between i and i+1 (i = 0..k-1): left window dev[i-w+1..i], right [i+1..i+w]
        i = np.arange(k)
        left = (cs[i + w + 1] - cs[i + 1]) / w
        right = (cs[i + 2 * w + 1] - cs[i + w + 1]) / w
        turn = np.einsum("ij,ij->i", nv[i + 1], nv[i + 2 * w])
        # the step must also stand out of the point-to-point jitter of the angle (scan noise)
        ad = np.abs(np.diff(dev))
        jitter = 1.4826 * float(np.partition(ad, len(ad) // 2)[len(ad) // 2]) / np.sqrt(2.0)
        step_tol = max(crease_step, 4.0 * np.sqrt(2.0 / w) * jitter)
        crease = (np.abs(right - left) > step_tol) & (turn < np.cos(crease_turn))
    else:
        crease = np.zeros(k, dtype=bool)
    whole_ok = bool(closed and not bad.any() and not jump.any()
                    and float(normals[-1] @ normals[0]) >= np.cos(jump_tol))
    if not closed:
        jump = jump | crease[:-1]
    if closed:
        cosw = float(normals[-1] @ normals[0])
        jump = np.concatenate((jump, [cosw < np.cos(jump_tol)])) | crease
        # blocked[i]: cannot step i -> i+1 (mod k)
        blocked = jump | np.concatenate((bad[1:], bad[:1]))
        if not blocked.any() and not bad.any():
            return points, normals, start, True, False, True
        r = (np.arange(k) + start) % k  # r[0] = start
        bl = blocked[r]  # bl[i]: step r[i] -> r[i+1] blocked
        fstop = np.flatnonzero(bl)
        f = int(fstop[0])  # last forward position reachable from start
        # backward from position 0 to k-1, k-2, ...: step r[i] -> r[i-1] is blocked when bl[i-1]
        # positions k-1 .. f+1 reachable backwards while bl[i] is False for i = k-1, k-2, ...
        tail = bl[f + 1:][::-1]  # bl[k-1], bl[k-2], ..., bl[f+1]
        tb = np.flatnonzero(tail)
        nback = int(tb[0]) if len(tb) else len(tail)
        if nback:
            order = np.concatenate([r[k - nback:], r[: f + 1]])
        else:
            order = r[: f + 1]
        return points[order], normals[order], nback, False, True, whole_ok
    blocked = jump | bad[1:]  # step i -> i+1
    blocked_back = jump | bad[:-1]  # step i+1 -> i
    fwd = np.flatnonzero(blocked[start:])
    end = start + int(fwd[0]) if len(fwd) else k - 1
    bwd = np.flatnonzero(blocked_back[:start][::-1])
    beg = start - int(bwd[0]) if len(bwd) else 0
    cut = beg > 0 or end < k - 1
    return points[beg:end + 1], normals[beg:end + 1], start - beg, False, cut, False


def _segment_weights(points, closed):
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    w = np.zeros(len(points))
    w[:-1] += 0.5 * seg
    w[1:] += 0.5 * seg
    if closed and len(points) > 2:
        last = float(np.linalg.norm(points[0] - points[-1]))
        w[0] += 0.5 * last
        w[-1] += 0.5 * last
    return w


def gauss_fit(normals: np.ndarray, weights: np.ndarray, current_n: np.ndarray):
    """Fit the plane of the section's normals on the Gauss map.

    Returns
    -------
    n_new : (3,) float, unit, oriented like ``current_n``
    error : float, weighted mean squared distance of the normals to the fitted plane
    spread : float, second eigenvalue (how much direction evidence the normals carry)
    centred : bool, whether the small-circle (centred) fit was used
    """
    w = weights / max(float(weights.sum()), 1e-300)
    s = (normals * w[:, None]).T @ normals
    mu = w @ normals
    c = s - np.outer(mu, mu)
    ce, cv = np.linalg.eigh(c)
    tr = max(float(ce.sum()), 1e-300)
    if ce[1] > 0.05 * tr and float(mu @ mu) > 1e-6:
        evals, evecs, centred = ce, cv, True
    else:
        evals, evecs = np.linalg.eigh(s)
        centred = False
    spread = float(max(evals[1], 0.0))
    if spread < 1e-6:
        # all normals (nearly) identical: no evidence, keep the plane but make it contain them
        m = evecs[:, 2]
        nn = current_n - (current_n @ m) * m
        ln = np.linalg.norm(nn)
        n_new = nn / ln if ln > 1e-12 else current_n
        return n_new, float(max(evals[0], 0.0)), spread, centred
    n_new = evecs[:, 0]
    if n_new @ current_n < 0:
        n_new = -n_new
    return n_new, float(max(evals[0], 0.0)), spread, centred


@dataclass
class _Iterate:
    n: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    closed: bool
    error: float
    spread: float
    iterations: int
    length: float


def _score(it: _Iterate) -> float:
    return (it.error + 1e-9) / (it.spread + 1e-9)


def iterate_plane(index: SlicingIndex, p: np.ndarray, n0: np.ndarray,
                  params: SectionParams, known: _Iterate | None = None) -> _Iterate | None:
    """Run the sectional Gauss map iteration from one start plane.

    ``known`` is the other start plane's result: once this run reaches the same plane it would
    repeat the same iterations, so it stops and returns ``known``.
    """
    n = n0 / np.linalg.norm(n0)
    best = None
    dev_tol = np.radians(params.dev_tol_deg)
    jump_tol = np.radians(params.jump_tol_deg)
    cos_tol = np.cos(np.radians(params.tol_deg))
    seen = []
    since_best = 0
    for it in range(1, params.max_iterations + 1):
        res = index.slice(p, n)
        if res is None:
            break
        pts, nrm, _edges, start, closed = res
        f = _cut_and_fit(pts, nrm, start, closed, n, dev_tol, jump_tol)
        if f is None or len(f[0]) < params.min_points:
            break
        # err: residual of the normals about the *cutting* plane: the section returned is the
        # one cut by n, so it is judged against n (the fitted n_new would flatter a tilted cut)
        pts, nrm, closed, _w, n_new, spread, _centred, err, length = f
        cur = _Iterate(n=n, points=pts, normals=nrm, closed=closed, error=err, spread=spread,
                       iterations=it, length=length)
        if best is None or _score(cur) < _score(best):
            best = cur
            since_best = 0
        else:
            since_best += 1
        if float(n_new @ n) >= cos_tol:
            if best is cur and float(n_new @ n) < np.cos(np.radians(0.2)):
                # polish: one more slice at the fixed point, kept unless clearly worse
                pol = _polish(index, p, n_new, params, dev_tol, jump_tol, it + 1)
                if pol is not None and _score(pol) <= 1.5 * _score(best) + 1e-9:
                    best = pol
            break
        # a cycle (n_new repeats an earlier plane) or no progress for a while: stop
        seen.append(n)
        if since_best >= params.patience or any(
                abs(float(n_new @ q)) >= cos_tol for q in seen[:-1]):
            break
        if known is not None and abs(float(n_new @ known.n)) >= cos_tol:
            return known if _score(known) <= _score(best) else best
        n = n_new
    return best


def _cut_and_fit(pts, nrm, start, closed, n, dev_tol, jump_tol):
    """Cut the chain, fit the Gauss map; returns None or (pts, nrm, closed, w, n_new, spread,
    centred, err).

    A loop cut only at creases (a sharp trailing edge, a box-like corner where the angle to the
    plane steps) is also fitted whole: when the whole loop fits the Gauss map nearly as well
    (error below 3x the cut one plus 1e-4) it is one full section of a loft or extrusion, not
    two sweeps meeting; at a real junction the other sweep's normals spoil the fit.
    """
    def fit(c_pts, c_nrm, c_closed):
        if len(c_pts) < 3:
            return None
        # the fit of cut_and_fit_batch, on one group: both paths give the same bits
        ok, n_new, spread, err, length, centred = _fit_groups(
            c_pts, c_nrm, np.arange(len(c_pts)), np.array([0, len(c_pts)]),
            np.array([bool(c_closed)]), n[None, :])
        if not ok[0]:
            return None
        return (c_pts, c_nrm, c_closed, _segment_weights(c_pts, c_closed), n_new[0],
                float(spread[0]), bool(centred[0]), float(err[0]), float(length[0]))

    a = _cut_chain(pts, nrm, start, closed, n, dev_tol, jump_tol)
    fa = fit(a[0], a[1], a[3])
    if closed and a[4] and a[5]:  # cut only at creases: try the whole loop
        fb = fit(pts, nrm, True)
        if fb is not None and (fa is None or fb[7] <= 3.0 * fa[7] + 1e-4):
            return fb
    return fa


def _polish(index, p, n, params, dev_tol, jump_tol, it):
    res = index.slice(p, n)
    if res is None:
        return None
    pts, nrm, _edges, start, closed = res
    f = _cut_and_fit(pts, nrm, start, closed, n, dev_tol, jump_tol)
    if f is None or len(f[0]) < params.min_points:
        return None
    pts, nrm, closed, _w, _n_new, spread, _centred, err, length = f
    return _Iterate(n=n, points=pts, normals=nrm, closed=closed, error=err, spread=spread,
                    iterations=it, length=length)


def _cut_error(nrm, w, n, centred):
    wn = w / w.sum()
    dots = nrm @ n
    if centred:
        return float(wn @ (dots - wn @ dots) ** 2)
    return float(wn @ dots ** 2)


def _choose(a: _Iterate | None, b: _Iterate | None, params: SectionParams):
    if a is None:
        return b, "kmin"
    if b is None:
        return a, "kmax"
    va, vb = a.spread >= params.min_spread, b.spread >= params.min_spread
    if va and vb and a.error < params.tie_error and b.error < params.tie_error:
        return (a, "kmax") if a.length <= b.length else (b, "kmin")
    if va != vb:
        return (a, "kmax") if va else (b, "kmin")
    return (a, "kmax") if _score(a) <= _score(b) else (b, "kmin")


def _dedupe(points, normals, eps):
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(points, axis=0), axis=1) > eps
    return points[keep], normals[keep]


def compute_section(index: SlicingIndex, model: MeshModel, seed: int,
                    params: SectionParams, section_id: int = 0) -> Section | None:
    """The PCS of one seed vertex, or None when neither start plane gives a section."""
    p = model.vertices[seed]
    nrm = model.vertex_normals[seed]
    n1 = np.cross(model.kmax[seed], nrm)
    n2 = np.cross(model.kmin[seed], nrm)
    a = iterate_plane(index, p, n1, params)
    b = iterate_plane(index, p, n2, params, known=a)
    best, which = _choose(a, b, params)
    if best is None or best.spread < params.min_spread * 0.1:
        return None
    pts, nr = _dedupe(best.points, best.normals, 1e-9 * model.bbox_diagonal)
    if len(pts) < 3:
        return None
    return Section(id=section_id, seed_vertex=int(seed), origin=p.copy(), normal=best.n.copy(),
                   points=pts, normals=nr, closed=bool(best.closed),
                   gauss_fit_error=float(best.error), iterations=int(best.iterations),
                   start_plane=which)


def compute_sections(model: MeshModel, seeds, params: SectionParams | None = None,
                     progress=None, cancel=None, index=None, batched: bool = True,
                     workers: int = 1) -> list[Section]:
    """PCS for every seed (Algorithm 1). Seeds that give no section are skipped.

    Parameters
    ----------
    progress : callable(done: int, total: int), optional
    cancel : callable() -> bool, optional; checked every few seeds, raises ``Cancelled``.
    index : object with ``slice(p, n)``, optional; default a :class:`SlicingIndex` (the
        benchmark passes a whole-mesh trimesh slicer here to compare against).
    batched : bool
        With a :class:`SlicingIndex`, iterate all seeds' planes in lock step
        (:func:`iterate_planes`, the default); False runs :func:`compute_section` seed by seed
        (the same sections, at a few hundred numpy calls per slice).
    workers : int
        Processes for the batched iteration (:func:`_sections_forked`): the seeds are split
        in contiguous parts, one iterated here and the others in forked children, and the
        sections come back in seed order, the same as with one. Only where ``fork`` exists and
        the caller is a plain process (the command line, not FreeCAD's GUI, whose threads a
        fork would copy half-way); 1 (the default) forks nothing.
    """
    from freecad_pcs.engine.types import Cancelled

    params = params or SectionParams()
    seeds = np.asarray(seeds, dtype=np.int64)
    if index is None:
        index = slicing_index(model, params.cell_edges)
    out: list[Section] = []
    t0 = time.perf_counter()
    if isinstance(index, SlicingIndex) and batched:
        if workers > 1 and len(seeds) >= FORK_MIN_SEEDS and _can_fork():
            out = _sections_forked(index, model, seeds, params, progress, cancel, workers)
        else:
            out = _sections_batched(index, model, seeds, params, progress, cancel)
        log.info("%d sections from %d seeds in %.2f s", len(out), len(seeds),
                 time.perf_counter() - t0)
        return out
    for k, s in enumerate(seeds.tolist()):
        if cancel is not None and k % 16 == 0 and cancel():
            raise Cancelled("cancelled during sections")
        sec = compute_section(index, model, s, params, section_id=len(out))
        if sec is not None:
            out.append(sec)
        if progress is not None and (k % 32 == 0 or k == len(seeds) - 1):
            progress(k + 1, len(seeds))
    log.info("%d sections from %d seeds in %.2f s", len(out), len(seeds),
             time.perf_counter() - t0)
    return out


# ----------------------------------------------------------------------------- batched iteration
#
# The per-plane functions above cost a few hundred numpy calls per slice, whatever the size of
# the section: on a 20k-face part that overhead, not the geometry, is the whole cost. The
# functions below run the same iteration for many planes at once, one numpy pass per step over
# all of them (slice, chain walk, cut, Gauss-map fit), so the per-call overhead is paid once per
# round instead of once per plane. They compute what the per-plane functions compute.


def _seg_first(flag: np.ndarray, key: np.ndarray, ptr: np.ndarray, big: int) -> np.ndarray:
    """Per segment (``ptr``): the smallest ``key`` where ``flag``, else ``big``. (B,) int."""
    return np.minimum.reduceat(np.where(flag, key, big), ptr[:-1])


def _walk(nxt: np.ndarray, start: np.ndarray, limit: np.ndarray):
    """Follow ``nxt`` from every ``start`` at once (the vectorised :func:`_follow`).

    Returns
    -------
    plane, node, step : (t,) int
        The nodes visited after each start, with their plane (position in ``start``) and step.
    back : (B,) bool
        The walk came back to its start.
    count : (B,) int
        Nodes visited.
    """
    b = len(start)
    act = np.arange(b)
    st = start
    lim = limit
    cur = nxt[start]
    count = np.zeros(b, dtype=np.int64)
    back = np.zeros(b, dtype=bool)
    planes, nodes = [], []
    step = 0
    while b:
        stop = (cur < 0) | (cur == st) | (lim <= step)
        if stop.any():
            ia = act[stop]
            back[ia] = cur[stop] == st[stop]
            count[ia] = step
            keep = ~stop
            act, cur, st, lim = act[keep], cur[keep], st[keep], lim[keep]
            if not len(act):
                break
        planes.append(act)
        nodes.append(cur)
        cur = nxt[cur]
        step += 1
    if planes:
        lens = np.fromiter((len(x) for x in planes), dtype=np.int64, count=len(planes))
        return (np.concatenate(planes), np.concatenate(nodes),
                np.repeat(np.arange(len(planes)), lens), back, count)
    z = np.zeros(0, dtype=np.int64)
    return z, z, z, back, count


def slice_batch(index: SlicingIndex, P: np.ndarray, N: np.ndarray, chunk_cells: int = 4_000_000,
                compiled: bool = True):
    """:func:`slice_chain` for many planes at once.

    With ``compiled`` (the default) and numba installed, the compiled kernel
    (:func:`freecad_pcs.engine._kernels.slice_batch`: the same arrays, plane by plane, touching
    only the cells and faces each plane crosses) runs instead of the numpy code below.

    Parameters
    ----------
    P, N : (B, 3) float
        A point and a unit normal per plane.

    Returns
    -------
    pts, nrm : (T, 3) float
        The chains one after the other, each ordered as :func:`slice_chain` orders it.
    ptr : (B + 1,) int
        Chain ``b`` is ``pts[ptr[b]:ptr[b + 1]]`` (empty where the plane crosses nothing).
    start : (B,) int
        Position of the point nearest ``P[b]`` in its chain.
    closed : (B,) bool
    odd : (B,) bool
        Planes whose crossed faces do not link one-to-one (non-manifold edges, inconsistent
        winding): their chain is left empty, the caller slices them one by one.
    """
    kernels = numba_kernels() if compiled else None
    if kernels is not None:
        return kernels.slice_batch(index, P, N)
    B = len(P)
    pn = np.einsum("ij,ij->i", P, N)
    g = index.batch_grid()
    # coarse cells whose box the plane crosses, (planes x coarse cells) in chunks
    ncc = len(g.coarse_c)
    per = max(1, chunk_cells // max(ncc, 1))
    pls, ccs = [], []
    an = np.abs(N)
    for s in range(0, B, per):
        dc = np.abs(N[s:s + per] @ g.coarse_c.T - pn[s:s + per, None])
        pl, cc = np.nonzero(dc <= an[s:s + per] @ g.coarse_h.T)
        pls.append(pl + s)
        ccs.append(cc)
    pl = np.concatenate(pls)
    cc = np.concatenate(ccs)
    # their fine cells, tested the same way
    fine = _ranges(g.coarse_ptr[cc], g.coarse_ptr[cc + 1] - g.coarse_ptr[cc])
    pl = np.repeat(pl, g.coarse_ptr[cc + 1] - g.coarse_ptr[cc])
    nn = N[pl]
    df = np.abs(np.einsum("ij,ij->i", g.fine_c[fine], nn) - pn[pl])
    keep = df <= np.einsum("ij,ij->i", g.fine_h[fine], np.abs(nn))
    fine, pl = fine[keep], pl[keep]
    # their faces (slots): signed distances of the three vertices
    cnt = g.fine_ptr[fine + 1] - g.fine_ptr[fine]
    slot = _ranges(g.fine_ptr[fine], cnt)
    pl = np.repeat(pl, cnt)
    X = g.xyz[slot]
    # measured from P as slice_chain measures them: a vertex at P is at exactly 0
    Pp = P[pl]
    d = ((X[:, 0::3] - Pp[:, 0:1]) * N[pl, 0:1] + (X[:, 1::3] - Pp[:, 1:2]) * N[pl, 1:2]
         + (X[:, 2::3] - Pp[:, 2:3]) * N[pl, 2:3])
    sg = d >= 0.0
    code = ((sg[:, 0] != sg[:, 1]).astype(np.int64) + 2 * (sg[:, 1] != sg[:, 2])
            + 4 * (sg[:, 2] != sg[:, 0]))
    cf = np.flatnonzero(code)
    # still plane-major: every step above kept the (plane, cell) order of the coarse test
    code, slot, pl, d, sg = code[cf], slot[cf], pl[cf], d[cf], sg[cf]
    face = g.face[slot]
    fv = g.fv[slot]
    m = len(code)
    mcount = np.bincount(pl, minlength=B)
    cptr = np.concatenate([[0], np.cumsum(mcount)])
    sa = _SLOT_A[code]
    sb = _SLOT_B[code]
    rng = np.arange(m)
    exit_a = sg[rng, sa] & ~sg[rng, (sa + 1) % 3]
    sx = np.where(exit_a, sa, sb)
    se = np.where(exit_a, sb, sa)
    fe = index.face_edges[face]
    ex_edge = fe[rng, sx]
    en_edge = fe[rng, se]
    # successor: the (last, as slice_chain's scratch array keeps the last write) face whose
    # entry edge is this face's exit edge, in the same plane; predecessor likewise
    nxt, prv = _link(index, pl, cptr, ex_edge, en_edge)
    has_n = nxt >= 0
    has_p = prv >= 0
    bad = np.zeros(m, dtype=bool)
    bad[has_n] = prv[nxt[has_n]] != rng[has_n]
    bad[has_p] |= nxt[prv[has_p]] != rng[has_p]
    odd = np.zeros(B, dtype=bool)
    odd[pl[bad]] = True
    # start: the crossed face whose centroid is nearest P; on ties the one slice_chain takes
    # (the first in its candidate order, ``index.face_rank``)
    empty = mcount == 0
    s_node = np.full(B, -1, dtype=np.int64)
    if m:
        dist = ((g.centroid[slot] - P[pl]) ** 2).sum(axis=1)
        ne_ptr = cptr[:-1][~empty]
        dmin = np.full(B, np.inf)
        dmin[~empty] = np.minimum.reduceat(dist, ne_ptr)
        tie = dist == dmin[pl]
        rank = index.face_rank[face]
        big = np.int64(len(index.faces))
        rmin = np.full(B, big)
        rmin[~empty] = np.minimum.reduceat(np.where(tie, rank, big), ne_ptr)
        s_node[~empty] = np.minimum.reduceat(np.where(tie & (rank == rmin[pl]), rng, m),
                                             ne_ptr)
    live = ~empty & ~odd
    lp = np.flatnonzero(live)
    s_live = s_node[lp]
    f_pl, f_node, f_step, back, _ = _walk(nxt, s_live, mcount[lp])
    closed = np.zeros(B, dtype=bool)
    closed[lp] = back
    opn = ~back
    o_idx = np.flatnonzero(opn)
    b_pl, b_node, b_step, _, b_cnt = _walk(prv, s_live[o_idx], mcount[lp][o_idx])
    b_pl = o_idx[b_pl]
    nback = np.zeros(len(lp), dtype=np.int64)
    nback[o_idx] = b_cnt
    # one chain per live plane: [entry of the first face if open] + backward (reversed) +
    # start + forward; the key orders them: plane, then position
    L = len(lp)
    node = np.concatenate([b_node, s_live, f_node])
    plane = np.concatenate([b_pl, np.arange(L), f_pl])
    pos = np.concatenate([nback[b_pl] - 1 - b_step, nback, nback[f_pl] + 1 + f_step])
    slot = sx[node]
    # the first face of an open chain also gives its entry point, before everything else
    first_of_open = np.full(L, -1, dtype=np.int64)
    # the first face is the deepest backward node, or the start when there is none
    first_of_open[o_idx] = s_live[o_idx]
    if len(b_pl):
        last = b_step == nback[b_pl] - 1
        first_of_open[b_pl[last]] = b_node[last]
    node = np.concatenate([first_of_open[o_idx], node])
    plane = np.concatenate([o_idx, plane])
    pos = np.concatenate([np.full(len(o_idx), -1), pos])
    slot = np.concatenate([se[first_of_open[o_idx]], slot])
    pos = pos + opn[plane]  # open chains: the entry point is position 0
    order = np.lexsort((pos, plane))
    node, plane, slot = node[order], plane[order], slot[order]
    ln = np.bincount(plane, minlength=L)
    ptr = np.zeros(B + 1, dtype=np.int64)
    lens = np.zeros(B, dtype=np.int64)
    lens[lp] = ln
    ptr[1:] = np.cumsum(lens)
    start = np.zeros(B, dtype=np.int64)
    start[lp] = nback + opn
    sb2 = (slot + 1) % 3
    va = fv[node, slot]
    vb = fv[node, sb2]
    da = d[node, slot]
    db = d[node, sb2]
    t = (da / (da - db))[:, None]
    pa = index.vertices[va]
    pts = pa + t * (index.vertices[vb] - pa)
    na = index.normals[va]
    nr = na + t * (index.normals[vb] - na)
    nr /= np.maximum(np.linalg.norm(nr, axis=1), 1e-300)[:, None]
    return pts, nr, ptr, start, closed, odd


def _link(index, pl, cptr, ex_edge, en_edge, budget: int = 1 << 22):
    """Successor and predecessor of every crossed face of a batch, (m,) int each (-1: none).

    A scratch array indexed by (plane, edge) holds the last face entering through each edge, as
    :func:`slice_chain`'s does for one plane; planes go in groups small enough for the
    scratch to stay within ``budget`` entries. Stale entries are rejected by checking them.
    """
    m = len(pl)
    nxt = np.full(m, -1, dtype=np.int64)
    prv = np.full(m, -1, dtype=np.int64)
    if not m:
        return nxt, prv
    ne = len(index._edge_slot)
    if getattr(index, "_link_scratch", None) is None:
        index._link_scratch = np.zeros(max(budget, ne), dtype=np.int64)
    scratch = index._link_scratch
    per = max(1, len(scratch) // ne)
    B = len(cptr) - 1
    for s in range(0, B, per):
        lo, hi = int(cptr[s]), int(cptr[min(B, s + per)])
        if hi == lo:
            continue
        off = (pl[lo:hi] - s) * ne
        kex = off + ex_edge[lo:hi]
        ken = off + en_edge[lo:hi]
        r = np.arange(lo, hi)
        scratch[ken] = r
        c = scratch[kex]
        ok = (c >= lo) & (c < hi)
        c = np.where(ok, c, lo)
        ok &= en_edge[c] == ex_edge[lo:hi]
        ok &= pl[c] == pl[lo:hi]
        nxt[lo:hi] = np.where(ok, c, -1)
        scratch[kex] = r
        c = scratch[ken]
        ok = (c >= lo) & (c < hi)
        c = np.where(ok, c, lo)
        ok &= ex_edge[c] == en_edge[lo:hi]
        ok &= pl[c] == pl[lo:hi]
        prv[lo:hi] = np.where(ok, c, -1)
    return nxt, prv


@dataclass
class _BatchFit:
    """The cut and fitted chains of one batch of planes (see :func:`cut_and_fit_batch`)."""

    ok: np.ndarray  # (B,) bool: a fitted section (the per-plane fit did not return None)
    nodes: list  # per plane: indices into the batch's pts/nrm, in chain order (or None)
    closed: np.ndarray  # (B,) bool
    n_new: np.ndarray  # (B, 3)
    spread: np.ndarray  # (B,)
    error: np.ndarray  # (B,)
    length: np.ndarray  # (B,)
    count: np.ndarray  # (B,) int, points kept


def _fit_groups(pts, nrm, sel, gptr, gclosed, gn):
    """Gauss-map fit of node groups (``sel[gptr[g]:gptr[g+1]]``): :func:`gauss_fit` with the
    segment weights of :func:`_segment_weights` and the residual of :func:`_cut_error`, for
    all groups at once (the per-plane path calls it with one group).

    Parameters
    ----------
    pts, nrm : (T, 3) float
    sel : (S,) int, indices into pts/nrm, group after group
    gptr : (G + 1,) int
    gclosed : (G,) bool
    gn : (G, 3) float, the cutting plane normal of each group

    Returns
    -------
    ok : (G,) bool, at least 3 points and a positive length
    n_new : (G, 3) float
    spread, error, length : (G,) float
    centred : (G,) bool, the small-circle fit was used
    """
    G = len(gclosed)
    glen = np.diff(gptr)
    ok = glen >= 3
    n_new = np.array(gn, dtype=np.float64, copy=True)
    spread = np.zeros(G)
    err = np.zeros(G)
    length = np.zeros(G)
    if not ok.any() or not len(sel):
        return ok, n_new, spread, err, length, np.zeros(G, dtype=bool)
    gid = np.repeat(np.arange(G), glen)
    p = pts[sel]
    q = nrm[sel]
    seg = np.linalg.norm(p[1:] - p[:-1], axis=1)
    last_in = np.zeros(len(sel), dtype=bool)
    last_in[gptr[1:] - 1] = True
    seg = np.where(last_in[:-1], 0.0, seg)
    w = np.zeros(len(sel))
    w[:-1] += 0.5 * seg
    w[1:] += 0.5 * seg
    wrap = gclosed & (glen > 2)
    gw = np.flatnonzero(wrap)
    if len(gw):
        a, b = gptr[gw], gptr[gw + 1] - 1
        lst = 0.5 * np.linalg.norm(p[a] - p[b], axis=1)
        w[a] += lst
        w[b] += lst
    nz = glen > 0
    wsum = np.zeros(G)
    wsum[nz] = np.add.reduceat(w, gptr[:-1][nz])
    ok &= wsum > 0
    wn = w / np.maximum(wsum, 1e-300)[gid]
    prod = np.stack([q[:, 0] * q[:, 0], q[:, 1] * q[:, 1], q[:, 2] * q[:, 2],
                     q[:, 0] * q[:, 1], q[:, 0] * q[:, 2], q[:, 1] * q[:, 2],
                     q[:, 0], q[:, 1], q[:, 2]], axis=1) * wn[:, None]
    acc = np.zeros((G, 9))
    acc[nz] = np.add.reduceat(prod, gptr[:-1][nz], axis=0)
    S = np.empty((G, 3, 3))
    S[:, 0, 0], S[:, 1, 1], S[:, 2, 2] = acc[:, 0], acc[:, 1], acc[:, 2]
    S[:, 0, 1] = S[:, 1, 0] = acc[:, 3]
    S[:, 0, 2] = S[:, 2, 0] = acc[:, 4]
    S[:, 1, 2] = S[:, 2, 1] = acc[:, 5]
    mu = acc[:, 6:9]
    ce, cv = np.linalg.eigh(S - mu[:, :, None] * mu[:, None, :])
    tr = np.maximum(ce.sum(axis=1), 1e-300)
    centred = (ce[:, 1] > 0.05 * tr) & ((mu * mu).sum(axis=1) > 1e-6)
    se, sv = np.linalg.eigh(S)
    evals = np.where(centred[:, None], ce, se)
    evecs = np.where(centred[:, None, None], cv, sv)
    spread = np.maximum(evals[:, 1], 0.0)
    # no evidence (all normals alike): keep the plane, made to contain them
    m3 = evecs[:, :, 2]
    nn = gn - (gn * m3).sum(axis=1)[:, None] * m3
    ln = np.linalg.norm(nn, axis=1)
    flat = np.where((ln > 1e-12)[:, None], nn / np.maximum(ln, 1e-300)[:, None], gn)
    e0 = evecs[:, :, 0]
    e0 = np.where(((e0 * gn).sum(axis=1) < 0)[:, None], -e0, e0)
    n_new = np.where((spread < 1e-6)[:, None], flat, e0)
    # the residual about the cutting plane (see _cut_error)
    wn2 = w / np.where(wsum > 0, wsum, 1.0)[gid]
    dots = (q * gn[gid]).sum(axis=1)
    mean = np.zeros(G)
    mean[nz] = np.add.reduceat(wn2 * dots, gptr[:-1][nz])
    r = np.where(centred[gid], dots - mean[gid], dots)
    err[nz] = np.add.reduceat(wn2 * r * r, gptr[:-1][nz])
    length = wsum
    return ok, n_new, spread, err, length, centred


def _cut_chains_numpy(R, dev, node, cid, k, s, cl, dev_tol, jump_tol, crease_step,
                      crease_turn):
    """The cut of :func:`cut_and_fit_batch` in numpy (what
    :func:`freecad_pcs.engine._kernels.cut_chains` computes): the kept nodes in their order,
    per-chain pointers, whether each loop is kept whole and closed, whether it could be fitted
    whole, and whether an open chain was cut."""
    C = len(k)
    T = len(node)
    q = node - np.repeat(node[np.cumsum(k) - k], k)  # position in the chain
    kk = k[cid]
    clc = cl[cid]
    # reference angle: the median of the (up to) five points around the start
    o = s[:, None] + np.arange(-2, 3)[None, :]
    wval = np.where(cl[:, None], True, (o >= 0) & (o < k[:, None]))
    oi = np.where(cl[:, None], o % k[:, None], np.clip(o, 0, k[:, None] - 1))
    vals = np.where(wval, dev[(np.cumsum(k) - k)[:, None] + oi], np.inf)
    vals.sort(axis=1)
    ref = vals[np.arange(C), wval.sum(axis=1) // 2]
    bad = np.abs(dev - ref[cid]) > dev_tol
    cj = np.cos(jump_tol)
    notlast = q < kk - 1
    cosj = np.zeros(T)
    cosj[:-1] = (R[:-1] * R[1:]).sum(axis=1)
    jump = notlast & (cosj < cj)
    first = np.cumsum(k) - k
    lastn = first + k - 1
    cosw = (R[lastn] * R[first]).sum(axis=1)
    # crease: the angle to the plane steps across a few points while the normal turns
    base = (first)[cid]

    def at(off):
        j = q + off
        j = np.where(clc, j % kk, np.clip(j, 0, kk - 1))
        return base + j

    left = (dev[at(-2)] + dev[at(-1)] + dev) / 3.0
    right = (dev[at(1)] + dev[at(2)] + dev[at(3)]) / 3.0
    turn = (R[at(-2)] * R[at(3)]).sum(axis=1)
    ad = np.abs(dev[1:] - dev[:-1])
    nl = np.flatnonzero(notlast[:-1])
    adv = ad[nl]
    adc = cid[nl]
    order = np.lexsort((adv, adc))
    km1 = k - 1
    aoff = np.cumsum(km1) - km1
    pick = aoff + km1 // 2
    jit = np.zeros(C)
    has = km1 > 0
    jit[has] = adv[order][pick[has]]
    jitter = 1.4826 * jit / np.sqrt(2.0)
    step_tol = np.maximum(crease_step, 4.0 * np.sqrt(2.0 / 3.0) * jitter)
    crease = ((kk >= 8) & (np.abs(right - left) > step_tol[cid])
              & (turn < np.cos(crease_turn)))
    any_bad = np.add.reduceat(bad.astype(np.int64), first) > 0
    any_jump = np.add.reduceat(jump.astype(np.int64), first) > 0
    whole_ok = cl & ~any_bad & ~any_jump & (cosw >= cj)
    big = np.int64(1 << 40)
    # open chains: stop at the first blocked step on either side of the start
    jo = jump | (crease & notlast)
    nxt_bad = np.zeros(T, dtype=bool)
    nxt_bad[:-1] = bad[1:]
    blocked_o = notlast & (jo | nxt_bad)
    blocked_b = notlast & (jo | bad)
    sc = s[cid]
    first_ptr = np.append(first, T)
    end = np.minimum(_seg_first(blocked_o & (q >= sc), q, first_ptr, big), k - 1)
    beg = -_seg_first(blocked_b & (q < sc), -q, first_ptr, big)  # max q < s, or -big
    beg = np.where(beg < 0, 0, beg + 1)
    # closed chains: the run of unblocked steps through the start
    wrapj = np.zeros(T, dtype=bool)
    wrapj[lastn] = cosw < cj
    jc = np.where(notlast, jump, wrapj) | crease
    nb = bad[base + (q + 1) % kk]
    blocked_c = jc | nb
    rel = (q - sc) % kk
    fst = _seg_first(blocked_c, rel, first_ptr, big)
    lst = -_seg_first(blocked_c, -rel, first_ptr, big)
    whole = cl & (fst >= big) & ~any_bad  # nothing blocked: the whole loop, closed
    nback = np.where(fst >= big, 0, k - 1 - lst)
    ocut = ~cl & ((beg > 0) | (end < k - 1))
    # kept nodes and their order
    keep_open = ~clc & (q >= beg[cid]) & (q <= end[cid])
    keep_cl = clc & (whole[cid] | (rel <= fst[cid]) | (rel > lst[cid]))
    keep = keep_open | keep_cl
    okey = np.where(clc & ~whole[cid], (rel + nback[cid]) % kk, q)
    ki = np.flatnonzero(keep)
    ko = ki[np.lexsort((okey[ki], cid[ki]))]
    glen = np.bincount(cid[ko], minlength=C)
    gptr = np.concatenate([[0], np.cumsum(glen)])
    return node[ko], gptr, whole, whole_ok, ocut


def cut_and_fit_batch(pts, nrm, ptr, start, closed, N, dev_tol, jump_tol,
                      crease_step=np.radians(3.0), crease_turn=np.radians(20.0),
                      compiled: bool = True) -> _BatchFit:
    """:func:`_cut_and_fit` (with :func:`_cut_chain`) for every chain of a batch at once.

    With ``compiled`` and numba installed, the cut (which nodes of each chain are kept, in
    which order) runs as a compiled kernel (:func:`freecad_pcs.engine._kernels.cut_chains`:
    the same nodes); the angles and the Gauss-map fits stay numpy.

    Parameters
    ----------
    pts, nrm, ptr, start, closed
        The chains, as :func:`slice_batch` returns them.
    N : (B, 3) float
        The cutting plane normals.
    dev_tol, jump_tol, crease_step, crease_turn : float
        Radians, as in :func:`_cut_chain`.

    Returns
    -------
    _BatchFit
        Per plane: whether a section was fitted, its points (indices into ``pts``) in chain
        order, closed flag, the fitted normal, spread, residual about the cutting plane and
        length.
    """
    B = len(start)
    lens = np.diff(ptr)
    ok = np.zeros(B, dtype=bool)
    out = _BatchFit(ok=ok, nodes=[None] * B, closed=np.zeros(B, dtype=bool),
                    n_new=np.array(N, dtype=np.float64, copy=True), spread=np.zeros(B),
                    error=np.zeros(B), length=np.zeros(B), count=np.zeros(B, dtype=np.int64))
    live = np.flatnonzero(lens > 0)
    if not len(live):
        return out
    C = len(live)
    k = lens[live]
    cp = ptr[live]
    s = start[live]
    cl = closed[live]
    n = N[live]
    T = int(k.sum())
    cid = np.repeat(np.arange(C), k)
    node = np.repeat(cp, k) + (np.arange(T) - np.repeat(np.cumsum(k) - k, k))
    R = nrm[node]
    dev = np.arcsin(np.clip((R * n[cid]).sum(axis=1), -1.0, 1.0))
    kernels = numba_kernels() if compiled else None
    if kernels is not None:  # the same kept nodes, in the same order
        sel, gptr, whole, whole_ok, ocut = kernels.cut_chains(
            dev, nrm, cp, k, s, cl, dev_tol, np.cos(jump_tol), np.cos(crease_turn), crease_step,
            4.0 * np.sqrt(2.0 / 3.0))
    else:
        sel, gptr, whole, whole_ok, ocut = _cut_chains_numpy(
            R, dev, node, cid, k, s, cl, dev_tol, jump_tol, crease_step, crease_turn)
    first = np.cumsum(k) - k
    glen = np.diff(gptr)
    gclosed = whole.copy()
    a_ok, a_n, a_sp, a_err, a_len, _ = _fit_groups(pts, nrm, sel, gptr, gclosed, n)
    # a loop cut only at creases is also fitted whole
    cut = (cl & ~whole) | ocut
    tw = np.flatnonzero(cl & cut & whole_ok)
    use_b = np.zeros(C, dtype=bool)
    if len(tw):
        bsel = node[_ranges(first[tw], k[tw])]
        bptr = np.concatenate([[0], np.cumsum(k[tw])])
        b_ok, b_n, b_sp, b_err, b_len, _ = _fit_groups(pts, nrm, bsel, bptr,
                                                    np.ones(len(tw), dtype=bool), n[tw])
        take = b_ok & (~a_ok[tw] | (b_err <= 3.0 * a_err[tw] + 1e-4))
        tt = tw[take]
        use_b[tt] = True
        a_ok[tt] = True
        a_n[tt], a_sp[tt], a_err[tt], a_len[tt] = b_n[take], b_sp[take], b_err[take], b_len[take]
        gclosed[tt] = True
        bstarts = bptr[:-1][take]
        for c, b0 in zip(tt.tolist(), bstarts.tolist()):
            out.nodes[live[c]] = bsel[b0:b0 + int(k[c])]
    ok[live] = a_ok
    out.closed[live] = gclosed
    out.n_new[live] = a_n
    out.spread[live] = a_sp
    out.error[live] = a_err
    out.length[live] = a_len
    cnt = np.where(use_b, k, glen)
    out.count[live] = cnt
    for c in np.flatnonzero(a_ok & ~use_b).tolist():
        out.nodes[live[c]] = sel[gptr[c]:gptr[c + 1]]
    return out


def _ranges(starts, lens):
    """Concatenated ``arange(starts[i], starts[i] + lens[i])``."""
    total = int(lens.sum())
    return np.repeat(starts - (np.cumsum(lens) - lens), lens) + np.arange(total)


class _PlaneRun:
    """State of one start plane's iteration (the locals of :func:`iterate_plane`)."""

    __slots__ = ("n", "best", "best_score", "since", "seen", "it", "polish", "known")

    def __init__(self, n, known):
        self.n = n
        self.best = None
        self.best_score = np.inf
        self.since = 0
        self.seen = []
        self.it = 0
        self.polish = False
        self.known = known


def iterate_planes(index: SlicingIndex, P: np.ndarray, N0: np.ndarray, params: SectionParams,
                   known: list | None = None, max_batch: int = 4096,
                   progress=None, cancel=None) -> list:
    """:func:`iterate_plane` for many start planes at once, in lock step.

    Every round slices all planes still iterating (:func:`slice_batch`), cuts and fits them
    (:func:`cut_and_fit_batch`), then applies the per-plane rules of :func:`iterate_plane`
    (best iterate, patience, cycles, the polish slice, the ``known`` shortcut).

    Parameters
    ----------
    P, N0 : (B, 3) float
        Seed points and start plane normals.
    known : list of (_Iterate or None), optional
        Per plane, the other start plane's result (see :func:`iterate_plane`).

    Returns
    -------
    list of (_Iterate or None), one per plane.
    """
    from freecad_pcs.engine.types import Cancelled

    B = len(P)
    dev_tol = np.radians(params.dev_tol_deg)
    jump_tol = np.radians(params.jump_tol_deg)
    cos_tol = np.cos(np.radians(params.tol_deg))
    cos_pol = np.cos(np.radians(0.2))
    N0 = N0 / np.linalg.norm(N0, axis=1)[:, None]
    runs = [_PlaneRun(N0[i], None if known is None else known[i]) for i in range(B)]
    result = [None] * B
    active = list(range(B))
    rounds = 0
    while active:
        if cancel is not None and cancel():
            raise Cancelled("cancelled during sections")
        rounds += 1
        nxt_active = []
        for s0 in range(0, len(active), max_batch):
            act = active[s0:s0 + max_batch]
            ia = np.asarray(act, dtype=np.int64)
            Pa = P[ia]
            Na = np.array([runs[i].n for i in act])
            pts, nrm, ptr, start, closed, odd = slice_batch(index, Pa, Na)
            fit = cut_and_fit_batch(pts, nrm, ptr, start, closed, Na, dev_tol, jump_tol)
            odd_l = odd.tolist()
            ok_l = fit.ok.tolist()
            cnt_l = fit.count.tolist()
            err_l = fit.error.tolist()
            spr_l = fit.spread.tolist()
            len_l = fit.length.tolist()
            cl_l = fit.closed.tolist()
            for j, i in enumerate(act):
                r = runs[i]
                n = Na[j]
                if odd_l[j]:  # faces that do not link one-to-one: the per-plane slice
                    one = index.slice(Pa[j], n)
                    f = None if one is None else _cut_and_fit(one[0], one[1], one[3], one[4],
                                                              n, dev_tol, jump_tol)
                    if f is None or len(f[0]) < params.min_points:
                        good = False
                    else:
                        good = True
                        c_pts, c_nrm, c_closed, _w, n_new, spread, _c, err, length = f
                        npts = None
                else:
                    good = ok_l[j] and cnt_l[j] >= params.min_points
                    if good:
                        err, spread, length, c_closed = err_l[j], spr_l[j], len_l[j], cl_l[j]
                        n_new = fit.n_new[j]
                        npts = fit.nodes[j]
                if r.polish:
                    # the polish slice at the fixed point, kept unless clearly worse
                    if good:
                        sc = (err + 1e-9) / (spread + 1e-9)
                        if sc <= 1.5 * r.best_score + 1e-9:
                            r.best = _Iterate(
                                n=n, points=pts[npts] if npts is not None else c_pts,
                                normals=nrm[npts] if npts is not None else c_nrm,
                                closed=bool(c_closed), error=float(err), spread=float(spread),
                                iterations=r.it + 1, length=float(length))
                    result[i] = r.best
                    continue
                r.it += 1
                if not good:
                    result[i] = r.best
                    continue
                sc = (err + 1e-9) / (spread + 1e-9)
                is_best = r.best is None or sc < r.best_score
                if is_best:
                    r.best = _Iterate(
                        n=n, points=pts[npts] if npts is not None else c_pts,
                        normals=nrm[npts] if npts is not None else c_nrm,
                        closed=bool(c_closed), error=float(err), spread=float(spread),
                        iterations=r.it, length=float(length))
                    r.best_score = sc
                    r.since = 0
                else:
                    r.since += 1
                dot = float(n_new @ n)
                if dot >= cos_tol:
                    if is_best and dot < cos_pol:
                        r.polish = True
                        r.n = n_new
                        nxt_active.append(i)
                    else:
                        result[i] = r.best
                    continue
                r.seen.append(n)
                if r.since >= params.patience or any(
                        abs(float(n_new @ qq)) >= cos_tol for qq in r.seen[:-1]):
                    result[i] = r.best
                    continue
                kn = r.known
                if kn is not None and abs(float(n_new @ kn.n)) >= cos_tol:
                    result[i] = kn if _score(kn) <= r.best_score else r.best
                    continue
                if r.it >= params.max_iterations:
                    result[i] = r.best
                    continue
                r.n = n_new
                nxt_active.append(i)
        active = nxt_active
        if progress is not None:
            progress(B - len(active), B)
    log.debug("%d planes iterated in %d rounds", B, rounds)
    return result


def _sections_batched(index, model, seeds, params, progress, cancel) -> list[Section]:
    """:func:`compute_section` for every seed, both start planes iterated in lock step."""
    if not len(seeds):
        return []
    p = model.vertices[seeds]
    vn = model.vertex_normals[seeds]
    n1 = np.cross(model.kmax[seeds], vn)
    n2 = np.cross(model.kmin[seeds], vn)
    total = 2 * len(seeds)

    def sub(offset):
        if progress is None:
            return None
        return lambda done, _n: progress(offset + done, total)

    a = iterate_planes(index, p, n1, params, progress=sub(0), cancel=cancel)
    b = iterate_planes(index, p, n2, params, known=a, progress=sub(len(seeds)), cancel=cancel)
    out = []
    eps = 1e-9 * model.bbox_diagonal
    for k, s in enumerate(seeds.tolist()):
        best, which = _choose(a[k], b[k], params)
        if best is None or best.spread < params.min_spread * 0.1:
            continue
        pts, nr = _dedupe(best.points, best.normals, eps)
        if len(pts) < 3:
            continue
        out.append(Section(id=len(out), seed_vertex=int(s), origin=p[k].copy(),
                           normal=best.n.copy(), points=pts, normals=nr,
                           closed=bool(best.closed), gauss_fit_error=float(best.error),
                           iterations=int(best.iterations), start_plane=which))
    return out


# ----------------------------------------------------------------------------- worker processes

#: Fewer seeds than this are iterated in one process (a fork costs about 10-20 ms).
FORK_MIN_SEEDS = 64

_FORK_JOB: dict = {}


def _can_fork() -> bool:
    import multiprocessing

    return "fork" in multiprocessing.get_all_start_methods()


def _fork_child(conn, lo: int, hi: int) -> None:
    """In a forked child: the sections of seeds ``lo:hi`` of the job the parent set up."""
    job = _FORK_JOB
    try:
        out = _sections_batched(job["index"], job["model"], job["seeds"][lo:hi],
                                job["params"], None, None)
        conn.send(("ok", out))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which raises
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _sections_forked(index, model, seeds, params, progress, cancel, workers) -> list[Section]:
    """:func:`_sections_batched` over ``workers`` processes; the same sections, in order.

    Each seed's planes are iterated independently of the others (lock step only shares the
    numpy calls), so splitting the seeds changes nothing but the time. The children inherit
    the mesh and its slicing index by ``fork`` (nothing is pickled but the sections coming
    back); the parent iterates the first part itself, with progress and cancel, and ends the
    children when cancelled.
    """
    import multiprocessing
    import warnings

    from freecad_pcs.engine.types import Cancelled

    ctx = multiprocessing.get_context("fork")
    n = len(seeds)
    workers = int(min(workers, max(1, n // (FORK_MIN_SEEDS // 2))))
    bounds = np.linspace(0, n, workers + 1).round().astype(int)
    index.batch_grid()  # built once here, inherited by the children (each built its own)
    kernels = numba_kernels()
    if kernels is not None:
        kernels.prepare_index(index)
    _FORK_JOB.update(index=index, model=model, seeds=seeds, params=params)
    children = []
    try:
        with warnings.catch_warnings():
            # Python 3.12+ warns on fork in a process with threads (BLAS); the child only
            # runs numpy on its own copy and sends its result back
            warnings.simplefilter("ignore", DeprecationWarning)
            for k in range(1, workers):
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_fork_child, args=(send, int(bounds[k]),
                                                             int(bounds[k + 1])), daemon=True)
                proc.start()
                send.close()
                children.append((proc, recv))
        # the parts run at about the same pace: the first one's progress stands for all
        first = _sections_batched(index, model, seeds[:bounds[1]], params, progress, cancel)
        parts = [first]
        for proc, recv in children:
            while not recv.poll(0.05):
                if cancel is not None and cancel():
                    raise Cancelled("cancelled during sections")
                if not proc.is_alive() and not recv.poll(0):
                    raise RuntimeError(f"a sections worker died (exit {proc.exitcode})")
            status, payload = recv.recv()
            if status != "ok":
                raise RuntimeError(f"a sections worker failed: {payload}")
            parts.append(payload)
    finally:
        _FORK_JOB.clear()
        for proc, recv in children:
            recv.close()
            if proc.is_alive():
                proc.terminate()
            proc.join(1.0)
    from dataclasses import replace

    out = []
    for part_secs in parts:
        for sec in part_secs:
            out.append(sec if sec.id == len(out) else replace(sec, id=len(out)))
    if progress is not None:
        progress(n, n)
    return out
