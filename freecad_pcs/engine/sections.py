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
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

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
    pn = float(p @ n)
    # signed distances of all vertices at once (one matrix-vector product), then gathered per
    # candidate face: cheaper than filtering by centroid first and gathering 3x3 coordinates
    dv = index.vertices @ n - pn
    fv = index.faces[faces]
    d = dv[fv]  # (m,3)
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
        pts, nrm, closed, w, n_new, spread, centred, err = f
        cur = _Iterate(n=n, points=pts, normals=nrm, closed=closed, error=err, spread=spread,
                       iterations=it, length=float(w.sum()))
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
        w = _segment_weights(c_pts, c_closed)
        if w.sum() <= 0:
            return None
        n_new, _e, spread, centred = gauss_fit(c_nrm, w, n)
        return (c_pts, c_nrm, c_closed, w, n_new, spread, centred,
                _cut_error(c_nrm, w, n, centred))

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
    pts, nrm, closed, w, _n_new, spread, centred, err = f
    return _Iterate(n=n, points=pts, normals=nrm, closed=closed, error=err, spread=spread,
                    iterations=it, length=float(w.sum()))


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
                     progress=None, cancel=None, index=None) -> list[Section]:
    """PCS for every seed (Algorithm 1). Seeds that give no section are skipped.

    Parameters
    ----------
    progress : callable(done: int, total: int), optional
    cancel : callable() -> bool, optional; checked every few seeds, raises ``Cancelled``.
    index : object with ``slice(p, n)``, optional; default a :class:`SlicingIndex` (the
        benchmark passes a whole-mesh trimesh slicer here to compare against).
    """
    from freecad_pcs.engine.types import Cancelled

    params = params or SectionParams()
    seeds = np.asarray(seeds, dtype=np.int64)
    if index is None:
        index = SlicingIndex(model, params.cell_edges)
    out: list[Section] = []
    t0 = time.perf_counter()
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
