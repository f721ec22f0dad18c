"""Whole-part composition: which features make the part, adding or cutting, in which order.

The paper stops at sets of sections and builds the part by hand in CATIA (its Sec. 7.3 and
Fig. 26: "the features are not automatically merged ... the user can interact directly").
This stage does that step by the part's agreement with the mesh.

1. **Bodies.** The mesh's connected shells are grouped into bodies (a shell inside another's
   box belongs to it: a bore exported as its own shell); each body is composed on its own.
2. **Occupancy.** The mesh's inside on a grid of sample points (:mod:`occupancy`: winding
   numbers by signed ray crossings, three axes voting), once per body.
3. **Directions.** Extrusion directions are the axes of great circles of face normals (paper
   Sec. 3): the axes of the largest clusters of face normals (caps: a plate's faces), the
   axis of the whole normal distribution's great circle (walls: a shaft), and the directions
   of the PCS sets (extrusion directions, revolve axes): the sets are evidence, not the answer.
4. **Candidates per direction.** Breakpoints along the direction are the heights of its cap
   faces; each slab between breakpoints is sliced whole (:class:`slices.MeshSlicer`: every loop
   in the plane, outline and holes); a slab whose slices differ (a chamfer, a taper, a scan) is
   split until they agree or a depth limit. Each slab gives an *add* candidate (its whole
   region), each outline an *add* candidate over every slab its outline persists through, and
   each hole a *cut* candidate over every slab it stays empty through (a through-hole spans the
   part; a pocket only its depth).
5. **Revolutions.** Where a direction's loops are concentric circles, the mesh is cut by a
   plane through that axis; the half-profile ``u >= 0`` (radius, height) is an *add* revolve
   candidate (a tapered cup or a stepped shaft in one feature).
6. **Selection.** Greedy forward selection over (candidate, role): each step takes the largest
   gain in IoU; a feature must gain more than ``feature_cost`` (a minimum-description-length
   view: a part does not become a pile of slivers); then a backward pass drops features whose
   removal costs less than that. The selection order is the build order (a later add may fill
   part of an earlier cut, as it would in the CAD tool).
7. **Designer form.** Through-cuts that lie inside the base outline become holes of the base
   sketch (one Pad with its holes, as a designer draws it), and cuts of equal depth in one plane
   are one Pocket with several loops (the same region by construction: a through-cut inside
   the outline, touched by no other add).

Everything is relative to the body's size, so metres, inches and millimetres behave the same.
The output is the MODEL block of ``docs/result-schema.md``.
"""

from __future__ import annotations

import copy
import logging
import time
from dataclasses import asdict, dataclass, replace
from functools import partial

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from freecad_pcs.engine import occupancy
from freecad_pcs.engine.accel import numba_kernels
from freecad_pcs.engine.parallel import fork_map
from freecad_pcs.engine.slices import (MeshSlicer, Raster, contour_loops, frame_of, loop_area,
                                       self_intersects, to_2d)

log = logging.getLogger(__name__)


@dataclass
class ComposeParams:
    """Parameters of the composition (all written to result.json)."""

    n_cells: int = 250_000
    feature_cost: float = 0.004
    max_features: int = 40
    max_directions: int = 4
    raster_cells: int = 320
    level_tol: float = 1e-3
    same_region: float = 0.97
    max_split_depth: int = 4
    min_body_share: float = 0.002
    circle_tol: float = 0.01
    snap: bool = True
    snap_tol: float = 2e-5
    #: A loop that is not lines and arcs (a scan, a free-form part) is simplified to within
    #: this fraction of a grid cell: finer than the agreement can see, and each edge is a face
    #: of the solid (the rocker arm's 200-400 point loops cost about 4 s of OCC per Pad).
    free_simplify: float = 0.25
    #: The PCS sets of kind sweep, loft, helical and partial revolve are candidates too
    #: (:mod:`setcands`): a bent tube is one Pipe, not a stack of Pads.
    set_features: bool = True
    #: A body modelled as a stack of this many Pads or more along one direction (a free-form
    #: part: busted's 14 slabs) is offered a loft through that direction's slices instead
    #: (:meth:`_Direction.loft_candidate`); 0 turns it off.
    loft_stack: int = 4
    #: Slices the loft goes through (fewer where the grid sees no difference).
    loft_sections: int = 12

    def as_dict(self) -> dict:
        return asdict(self)


# --------------------------------------------------------------------------------------------
# bodies
# --------------------------------------------------------------------------------------------


def face_components(faces: np.ndarray, n_vertices: int) -> list[np.ndarray]:
    """Face index arrays of the connected components (faces sharing a vertex), largest first."""
    f = np.asarray(faces, dtype=np.int64)
    m = len(f)
    # faces sharing a vertex are connected (robust to non-manifold seams): the components of
    # the graph of the faces' edges on the vertices
    graph = sparse.coo_matrix((np.ones(2 * m), (f[:, :2].ravel(), f[:, 1:].ravel())),
                              shape=(n_vertices, n_vertices))
    ncomp, vlab = csgraph.connected_components(graph, directed=False)
    flab = vlab[f[:, 0]]
    order = np.argsort(flab, kind="stable")
    cuts = np.searchsorted(flab[order], np.arange(ncomp + 1))
    comps = [order[cuts[c]:cuts[c + 1]] for c in range(ncomp)]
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


# --------------------------------------------------------------------------------------------
# directions
# --------------------------------------------------------------------------------------------


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def candidate_directions(normals, areas, extra=(), max_directions: int = 4,
                         max_extra: int = 4, memo: dict | None = None) -> list[dict]:
    """Extrusion / revolution directions, best first: ``[{"d": (3,), "score", "source"}]``.

    The ``max_directions`` best of the mesh's own evidence (the largest clusters of face
    normals, up to sign: caps; the axis of the normals' great circle: walls), then up to
    ``max_extra`` of ``extra`` (``(direction, source)`` pairs: the PCS sets' extrusion
    directions and revolve axes, the sections of a residual region) that are new.
    Score = share of the area whose normals are along ``d`` (caps) or across it (walls).

    ``memo``: a dict kept for the same ``normals`` and ``areas`` (a body over the residual
    rounds): the mesh's own directions are found once (2.7 s a call at 2M faces), only the
    ``extra`` ones are added at each call (the same list as without it).
    """
    key = ("own directions", int(max_directions))
    if memo is not None and key in memo:
        n, a, total, own_out = memo[key]
    else:
        n, a, total, own_out = _own_directions(normals, areas, max_directions)
        if memo is not None:
            memo[key] = (n, a, total, own_out)
    out = [dict(o) for o in own_out]  # the extras may add to a source
    added = 0
    for d, src in extra:
        if added >= max_extra:
            break
        added += int(_add_direction(out, np.asarray(d, dtype=float), src, n, a, total))
    return out


def _direction_score(d, n, a, total) -> float:
    c = np.abs(n @ d)
    return float(a[(c > np.cos(np.radians(3))) | (c < np.sin(np.radians(3)))].sum() / total)


def _add_direction(out, d, src, n, a, total) -> bool:
    """Append ``d`` (from ``src``) to ``out`` unless it is within 4 degrees of one there (then
    ``src`` joins that one's source); True when appended."""
    d = _unit(d)
    if not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
        return False
    d = _canonical_sign(d)
    dup = [o for o in out if abs(o["d"] @ d) > np.cos(np.radians(4))]
    if dup:
        if src not in dup[0]["source"]:
            dup[0]["source"] += ", " + src
        return False
    out.append({"d": d, "score": _direction_score(d, n, a, total), "source": src})
    return True


def _own_directions(normals, areas, max_directions: int):
    """``(normals, areas, total area, directions)``: the finite normals of positive area and
    the mesh's own directions of :func:`candidate_directions` (before any extra)."""
    n = np.asarray(normals, dtype=np.float64)
    a = np.asarray(areas, dtype=np.float64)
    ok = np.isfinite(n).all(axis=1) & (a > 0)
    n, a = n[ok], a[ok]
    total = a.sum()
    cands = []
    # largest clusters of face normals (up to sign): caps
    rest = np.ones(len(n), dtype=bool)
    pool_idx = np.argsort(a)[::-1][:150]
    for _ in range(6):
        idx = pool_idx[rest[pool_idx]]
        if len(idx) == 0:
            break
        c = n[idx]
        score = _cluster_scores(c, n[rest], a[rest])
        best = int(np.argmax(score))
        if score[best] < 0.02 * total:
            break
        d = c[best]
        member = rest & (np.abs(n @ d) > np.cos(np.radians(3)))
        d = _robust_mean_axis(n[member], a[member])
        cands.append((d, "normals"))
        rest &= ~member
    # great circle of all normals: walls of a shaft or a revolved part
    scatter = (n * a[:, None]).T @ n
    w, vecs = np.linalg.eigh(scatter)
    cands.append((vecs[:, 0], "great circle"))
    # the great circle's axis always gets a place: a cone's or a taper's walls make one angle
    # with it, not a right angle, so the score (along / across) undervalues it
    great = cands.pop()
    own = []
    for d, src in cands:
        _add_direction(own, d, src, n, a, total)
    own.sort(key=lambda o: -o["score"])
    out = own[:max(1, max_directions - 1)]
    _add_direction(out, *great, n, a, total)
    return n, a, total, out


def _cluster_scores(c, n, a, block: int = 250_000) -> np.ndarray:
    """Area of the normals ``n`` within 3 degrees of each of ``c`` (up to sign): (len(c),).

    In blocks of ``block`` normals, so a 2M-face mesh does not make a (150, 2M) matrix (2.4 GB);
    a mesh of up to ``block`` faces is one block (the same sums as the single product).
    """
    cos3 = np.cos(np.radians(3))
    if len(n) <= block:
        return (np.abs(c @ n.T) > cos3) @ a
    score = np.zeros(len(c))
    for s in range(0, len(n), block):
        score += (np.abs(c @ n[s:s + block].T) > cos3) @ a[s:s + block]
    return score


def set_directions(sets) -> list[tuple[np.ndarray, str]]:
    """``(direction, "set <id>")`` of the extrusion sets and the revolve / helix axes, the
    sets with more sections first."""
    out = []
    for st in sorted(sets or [], key=lambda s: -int(s.get("n_sections", 0))):
        p = st.get("params") or {}
        d = p.get("direction") or p.get("axis_direction")
        if d is not None and st.get("kind") in ("extrusion", "revolve", "helical"):
            out.append((np.asarray(d, dtype=float), f"set {st.get('id')}"))
    return out


def _robust_mean_axis(n, a):
    s = (n * a[:, None]).T @ n
    w, vecs = np.linalg.eigh(s)
    return vecs[:, -1]


#: A direction within this angle of a world axis is that axis (design intent: a PCS set's
#: direction of a tee's branch came 0.012 degrees off z).
AXIS_SNAP_DEG = 0.25


def _canonical_sign(d):
    k = int(np.argmax(np.abs(d)))
    d = d if d[k] > 0 else -d
    if d[k] >= np.cos(np.radians(AXIS_SNAP_DEG)):
        e = np.zeros(3)
        e[k] = 1.0
        return e
    return d


# --------------------------------------------------------------------------------------------
# candidates
# --------------------------------------------------------------------------------------------


@dataclass
class Candidate:
    kind: str  # "extrude" | "revolve" | "set" (a set's solid or a stack's loft: ``sweep``)
    role: str  # "add" | "cut"
    what: str  # "layer" | "outline" | "hole" | "revolution"
    direction: int  # index into the direction list
    t0: float
    t1: float
    loops2d: list  # (k, 2) arrays in the direction's frame (u, v) or (r, z)
    raster: Raster
    idx: np.ndarray  # grid points inside
    source: str = ""
    axis_point: np.ndarray | None = None
    # a cut that opens into air at its top (t1) only: the sketch goes on that face, into it
    opens_top: bool = False
    face_t: float | None = None
    # a threaded revolution's helix: {"loops2d", "pitch", "height", "left_handed"}
    helix: dict | None = None
    # kind "set": a PCS set's solid, the FEATURE geometry (:func:`setcands.set_solids`)
    sweep: dict | None = None

    def __getstate__(self):
        # sent back from the compose workers by the hundred: the grid indices as int32
        state = dict(self.__dict__)
        if state["idx"] is not None and len(state["idx"]) and \
                int(state["idx"].max()) < 2 ** 31:
            state["idx"] = state["idx"].astype(np.int32)
        return state

    def __setstate__(self, state):
        if state["idx"] is not None:
            state["idx"] = np.asarray(state["idx"], dtype=np.int64)
        self.__dict__.update(state)


def _nesting(loops2d) -> list[int]:
    """Depth of each loop: how many other loops contain its first point (even = outline)."""
    L = len(loops2d)
    if L <= 1:
        return [0] * L
    p = np.vstack(loops2d)
    q = np.vstack([np.roll(lp, -1, axis=0) for lp in loops2d])
    owner = np.repeat(np.arange(L), [len(lp) for lp in loops2d])
    test = np.array([lp[0] for lp in loops2d])  # (L, 2)
    x, y = test[:, :1], test[:, 1:2]
    y0, y1 = p[None, :, 1], q[None, :, 1]
    cond = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = p[None, :, 0] + (y - y0) / (y1 - y0) * (q[None, :, 0] - p[None, :, 0])
    hit = cond & (xs > x)  # (L tests, edges)
    counts = np.zeros((L, L), dtype=np.int64)
    for k in range(L):
        counts[k] = np.bincount(owner[hit[k]], minlength=L)
    inside = (counts % 2 == 1)
    np.fill_diagonal(inside, False)
    return inside.sum(axis=1).astype(int).tolist()


def simplify_loop(p, tol: float) -> np.ndarray:
    """Ramer-Douglas-Peucker on a closed 2D loop (keeps the two farthest-apart points)."""
    p = np.asarray(p, dtype=np.float64)
    if len(p) <= 4:
        return p
    # drop repeated points
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-12 * (np.ptp(p, axis=0).max() + 1)
    p = p[keep]
    i0 = 0
    i1 = int(np.argmax(np.linalg.norm(p - p[0], axis=1)))
    if i1 == 0:
        return p

    def rdp(q):
        if len(q) < 3:
            return [0, len(q) - 1]
        a, b = q[0], q[-1]
        ab = b - a
        L = np.linalg.norm(ab)
        if L == 0:
            dist = np.linalg.norm(q - a, axis=1)
        else:
            dist = np.abs(ab[0] * (q[:, 1] - a[1]) - ab[1] * (q[:, 0] - a[0])) / L
        k = int(np.argmax(dist))
        if dist[k] <= tol:
            return [0, len(q) - 1]
        left = rdp(q[: k + 1])
        right = rdp(q[k:])
        return left[:-1] + [k + j for j in right]

    first = p[i0: i1 + 1]
    second = np.vstack([p[i1:], p[:1]])
    ia = rdp(first)
    ib = rdp(second)
    idx = [i0 + j for j in ia[:-1]] + [i1 + j for j in ib[:-1]]
    out = p[idx]
    return out if len(out) >= 3 else p


#: Meridian half-planes a revolution candidate tries (every 360 / MERIDIANS degrees).
MERIDIANS = 6
#: Meridians whose grid regions overlap the typical one's by this IoU are alike; the largest
#: of them is the profile (see ``revolve_candidates``).
MERIDIAN_LIKE = 0.94
#: Mean offset of the section circles' centres from the axis, in radii, from which they
#: orbit it (a thread: the counter's screws 0.16, a CAD shaft's 1e-4) and the majority
#: profile is offered beside the meridian's.
ORBIT = 0.03

#: Span classes of a direction's face index (:meth:`_Direction._index_spans`): each class's
#: spans are up to this many times the previous class's.
SPAN_CLASS_RATIO = 4.0


def shared_counts(index_sets, n: int) -> np.ndarray:
    """(k, k) int: how many indices each pair of the ``k`` sets of distinct indices in
    ``0..n-1`` share (``len(np.intersect1d(a, b, assume_unique=True))``), by one membership
    mask per set instead of a sort per pair (the counter's meridians: 0.75 s of sorts)."""
    k = len(index_sets)
    member = np.zeros((k, n), dtype=bool)
    for a, idx in enumerate(index_sets):
        member[a, idx] = True
    out = np.zeros((k, k), dtype=np.int64)
    for a in range(k):
        out[a, a] = len(index_sets[a])
        for b in range(a + 1, k):
            out[a, b] = out[b, a] = np.count_nonzero(member[a] & member[b])
    return out


class _Direction:
    """Slices and layers of one body along one direction."""

    def __init__(self, index, d, body, params: ComposeParams, evidence: str = ""):
        self.index = index
        self.evidence = evidence
        self.e1, self.e2, self.d = frame_of(d)
        self.body = body
        self.params = params
        v = body.v
        self.t_all = v @ self.d
        self.tmin, self.tmax = float(self.t_all.min()), float(self.t_all.max())
        uv = np.stack([v @ self.e1, v @ self.e2], axis=1)
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        pad = 0.02 * (hi - lo).max()
        self.frame = Raster.frame(lo - pad, hi + pad, params.raster_cells)
        self.size = float((hi - lo).max())
        self.layers = []  # (t0, t1, loops2d, depth, raster)
        # the faces' spans along d, so a slice looks only at the faces it can cross: short
        # faces by a window on their sorted lower ends, the few long ones (CAD) every time
        ft = self.t_all[body.f]
        self._fmin, self._fmax = ft.min(axis=1), ft.max(axis=1)
        # "short": up to the 99th percentile of the spans, so the window is a few faces wide
        span = self._fmax - self._fmin
        self._index_spans(max(float(np.quantile(span, 0.99)), 1e-9 * (self.tmax - self.tmin),
                              1e-300))

    def __getstate__(self):
        # sent back from a compose worker (:func:`_direction_job`) without its body, which
        # the parent holds; :func:`_direction_jobs` puts it back
        state = dict(self.__dict__)
        state["body"] = None
        for key in ("_order", "_t_sorted", "_cell"):  # inside()'s index, made again on demand
            state.pop(key, None)
        return state

    def _index_spans(self, short: float) -> None:
        """Index the faces by span class: spans up to ``short``, then up to 4, 16, ...
        times it (``_long``: the faces beyond ``short``), each class sorted by its lower end,
        so a slice looks at a window a span wide in every class. (All faces beyond ``short``
        every time, as before, was 20,000 a slice at 2M faces: 3.5 s of the stage.)"""
        self._short = short
        span = self._fmax - self._fmin
        self._long = np.flatnonzero(span > short)
        cls = np.zeros(len(span), dtype=np.int64)
        if len(self._long):
            cls[self._long] = 1 + np.floor(
                np.log(span[self._long] / short) / np.log(SPAN_CLASS_RATIO)).astype(np.int64)
        self._classes = []
        for k in np.unique(cls):
            members = np.flatnonzero(cls == k)
            by_min = members[np.argsort(self._fmin[members], kind="stable")]
            # the class's widest span (all of its faces are within it)
            width = float(span[members].max())
            self._classes.append((width, by_min, self._fmin[by_min]))

    def _crossing_faces(self, t) -> np.ndarray:
        """Increasing indices of the faces the plane at ``t`` crosses (``fmin < t <= fmax``)."""
        parts = []
        for width, by_min, min_sorted in self._classes:
            i0, i1 = np.searchsorted(min_sorted, [t - 2 * width, t], side="left")
            parts.append(by_min[i0:i1])
        cand = np.concatenate(parts) if len(parts) != 1 else parts[0]
        cand = cand[(self._fmin[cand] < t) & (self._fmax[cand] >= t)]
        cand.sort()
        return cand

    def slice_at(self, t):
        loops, chains = self.body.slicer.loops_from_distances(self.t_all, level=t,
                                                              faces=self._crossing_faces(t))
        # an open mesh leaves a loop as a chain: closed when its ends nearly meet
        for ch in chains:
            if len(ch) >= 3 and np.linalg.norm(ch[0] - ch[-1]) <= 0.02 * self.size:
                loops.append(ch)
        loops2d = [to_2d(p, np.zeros(3), self.e1, self.e2) for p in loops]
        size = self.size
        loops2d = [q for q in loops2d if abs(loop_area(q)) > 1e-8 * size * size]
        return loops2d, self.frame.filled(loops2d)

    def build_layers(self):
        p = self.params
        body = self.body
        ext = self.tmax - self.tmin
        tol = p.level_tol * ext
        cap = np.abs(body.fn @ self.d) > 0.999
        levels = [self.tmin, self.tmax]
        if cap.any():
            tc = body.fc[cap] @ self.d
            w = body.fa[cap]
            order = np.argsort(tc)
            tc, w = tc[order], w[order]
            groups = np.split(np.arange(len(tc)), np.flatnonzero(np.diff(tc) > tol) + 1)
            for g in groups:
                if w[g].sum() > 1e-4 * body.area:
                    levels.append(float(np.average(tc[g], weights=w[g])))
        # the cap heights as measured (area-weighted means): near-duplicates merge below
        levels = np.clip(np.unique(np.sort(levels)), self.tmin, self.tmax)
        merged = [levels[0]]
        for lv in levels[1:]:
            if lv - merged[-1] > 2 * tol:
                merged.append(lv)
        merged[-1] = self.tmax
        merged[0] = self.tmin
        slabs = []
        for a, b in zip(merged[:-1], merged[1:]):
            slabs += self._split(a, b, 0)
        # merge consecutive layers with the same region
        layers = []
        for lay in slabs:
            if layers and layers[-1][4].iou(lay[4]) >= p.same_region:
                prev = layers[-1]
                keep = prev if prev[1] - prev[0] >= lay[1] - lay[0] else lay
                layers[-1] = (prev[0], lay[1], keep[2], keep[3], keep[4])
            else:
                layers.append(lay)
        self.layers = [lay for lay in layers if lay[4].mask.any()]

    def _split(self, a, b, depth):
        p = self.params
        h = b - a
        probes = [a + 0.15 * h, a + 0.5 * h, a + 0.85 * h]
        sl = [self.slice_at(t) for t in probes]
        same = min(sl[0][1].iou(sl[1][1]), sl[1][1].iou(sl[2][1]))
        if same >= p.same_region or depth >= p.max_split_depth or \
                h < 4 * p.level_tol * (self.tmax - self.tmin):
            loops, ras = sl[1]
            return [(a, b, loops, _nesting(loops), ras)]
        mid = 0.5 * (a + b)
        return self._split(a, mid, depth + 1) + self._split(mid, b, depth + 1)

    def loft_candidate(self, params: ComposeParams) -> "Candidate | None":
        """A loft through the body's slices along this direction, as a candidate of kind
        ``set`` (its FEATURE a ``loft``, as a loft set's, :mod:`setcands`):
        ``params.loft_sections`` slices at equal steps over the body's extent (the ends half
        a step in), their starts matched (:func:`setcands.loft_tube`), through fewer of them
        where the grid sees no difference (:data:`setcands.THIN_LOSS`), the end sections
        moved out straight to the mesh's ends (:meth:`_loft_inside`). None when a slice is
        not one loop (a part with holes or branches along it is its Pads and Pockets), has
        machined corners (:func:`_corners`), when half the neighbouring slices or more are
        the same region (a stack of prisms), or when the loft cannot be made."""
        from freecad_pcs.engine import profiles as pf
        from freecad_pcs.engine.setcands import MIN_POINTS, THIN_LOSS, loft_loops, loft_tube

        body = self.body
        k = int(params.loft_sections)
        if k < 2:
            return None
        ext = self.tmax - self.tmin
        profs, rasters, corners = [], [], []
        for t in self.tmin + ext * (0.5 + np.arange(k)) / k:
            loops, ras = self.slice_at(float(t))
            rasters.append(ras)
            if len(loops) != 1 or len(loops[0]) < 4:
                return None
            q = pf.resample_closed(np.asarray(loops[0], dtype=float), 64)
            corners.append(_corners(q))
            profs.append({"closed": True, "points2d": q.tolist(),
                          "plane": {"origin": (float(t) * self.d).tolist(),
                                    "normal": self.d.tolist(), "xdir": self.e1.tolist()}})
        if float(np.median(corners)) > LOFT_MAX_CORNERS:
            # a machined outline (corners a resampled loft would round off differently in
            # every section: a wavy side, the fandisk's) is its Pads
            return None
        # a stack of prisms (the slices alike within a step, jumps between: a cam stack, a
        # stepped plate) is its Pads: most neighbouring slices must differ
        same = sum(rasters[i].iou(rasters[i + 1]) >= params.same_region for i in range(k - 1))
        if same >= (k - 1) / 2:
            return None
        cell = float(np.min(body.grid.step))
        best = None
        try:
            with np.errstate(all="ignore"):
                for thin in (0.0, 0.5 * cell):
                    tube = loft_tube({"profiles": profs}, cell, (0.0, 0.0), thin=thin)
                    if tube is None or (best is not None
                                        and len(tube.sections) >= len(best[1])):
                        continue
                    secs = [(float(np.asarray(pl["origin"]) @ self.d), np.asarray(q))
                            for pl, q in tube.sections]
                    idx, secs = self._loft_inside(secs, cell)
                    ins = np.zeros(len(body.occ), dtype=bool)
                    ins[idx] = True
                    iou = occupancy.iou(ins, body.occ)
                    if best is None or iou >= best[0] - THIN_LOSS:
                        best = (iou, secs, idx, tube.corner)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError):
            return None
        if best is None or len(best[2]) < MIN_POINTS:
            return None
        _, secs, idx, corner = best
        loops = loft_loops([q for _, q in secs])
        if loops is None:
            return None
        planes = [{"origin": (t * self.d).tolist(), "normal": self.d.tolist(),
                   "xdir": self.e1.tolist()} for t, _ in secs]
        sweep = {"type": "loft", "plane": planes[0], "loop2d": loops[0],
                 "sections": [{"plane": pl, "loop2d": q} for pl, q in zip(planes[1:],
                                                                          loops[1:])],
                 "corner": bool(corner), "ruled": True}
        c = Candidate("set", "add", "loft", self.index, secs[0][0], secs[-1][0],
                      [loops[0]], None, idx,
                      f"loft through {len(secs)} slices along ({self.d[0]:.3g}, "
                      f"{self.d[1]:.3g}, {self.d[2]:.3g}) from {self.evidence}")
        c.sweep = sweep
        return c

    def _loft_inside(self, secs, cell: float):
        """``(grid indices inside, sections)`` of a loft through ``secs`` (``(t, (n, 2) loop)``
        in this direction's frame, increasing t, points matched): between two sections the
        loop blends linearly, sampled every half grid cell along the direction, each sample's
        loop rastered in the direction's frame. The end sections move out straight, a cell at
        a time, while most of the grid points the move adds are inside the mesh (as a loft
        set's ends, :func:`setcands._grow`; at most to the body's extent); the sections come
        back so moved."""
        occ = self.body.occ
        h = 0.5 * cell
        parts = []
        for (ta, qa), (tb, qb) in zip(secs[:-1], secs[1:]):
            m = max(1, int(np.ceil((tb - ta) / h)))
            for j in range(m):
                w = (j + 0.5) / m
                q = (1 - w) * qa + w * qb
                parts.append(self.inside(ta + j * (tb - ta) / m, ta + (j + 1) * (tb - ta) / m,
                                         self.frame.filled([q])))
        ends = []
        for side in (0, 1):
            t_end, q = secs[0] if side == 0 else secs[-1]
            ras = self.frame.filled([q])
            room = (t_end - self.tmin) if side == 0 else (self.tmax - t_end)
            grown = 0.0
            while grown + cell <= room + 1e-12:
                a, b = ((t_end - grown - cell, t_end - grown) if side == 0
                        else (t_end + grown, t_end + grown + cell))
                got = self.inside(a, b, ras)
                if not len(got) or occ[got].mean() < 0.5:
                    break
                parts.append(got)
                grown += cell
            ends.append(grown)
        secs = list(secs)
        secs[0] = (secs[0][0] - ends[0], secs[0][1])
        secs[-1] = (secs[-1][0] + ends[1], secs[-1][1])
        idx = np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)
        return idx, secs

    # occupancy of an extrusion candidate on the body's grid points
    def _prepare_points(self):
        pts = self.body.points
        t = pts @ self.d
        self._order = np.argsort(t, kind="stable")
        self._t_sorted = t[self._order]
        fr = self.frame
        i = np.floor(((pts @ self.e1) - fr.lo[0]) / fr.step[0]).astype(np.int64)
        j = np.floor(((pts @ self.e2) - fr.lo[1]) / fr.step[1]).astype(np.int64)
        nu, nv = fr.mask.shape
        ok = (i >= 0) & (i < nu) & (j >= 0) & (j < nv)
        self._cell = np.where(ok, i * nv + j, -1)

    def inside(self, t0, t1, raster: Raster) -> np.ndarray:
        """Grid points inside the extrusion of ``raster`` (this direction's frame) over t0..t1."""
        if not hasattr(self, "_order"):
            self._prepare_points()
        a = np.searchsorted(self._t_sorted, t0, side="left")
        b = np.searchsorted(self._t_sorted, t1, side="right")
        sel = self._order[a:b]
        cell = self._cell[sel]
        flat = np.append(raster.mask.ravel(), False)
        got = sel[flat[cell]]
        n = len(self._order)
        if len(got) * 16 < n:
            return np.sort(got).astype(np.int64)
        # many points: their increasing order by a mask over all (the same indices, no sort)
        mark = np.zeros(n, dtype=bool)
        mark[got] = True
        return np.flatnonzero(mark).astype(np.int64)

    def candidates(self) -> list[Candidate]:
        p = self.params
        out = []
        layers = self.layers
        outline_fill = []
        for t0, t1, loops, depth, ras in layers:
            outer = [q for q, k in zip(loops, depth) if k % 2 == 0 and k == 0]
            outline_fill.append(self.frame.filled(outer))
        seen = set()
        for j, (t0, t1, loops, depth, ras) in enumerate(layers):
            # the direction's own evidence goes with it ("normals, set 2"): the Choose sets
            # panel credits a set with the gain of the features its direction gave
            src = (f"slice along ({self.d[0]:.3g}, {self.d[1]:.3g}, {self.d[2]:.3g}) "
                   f"from {self.evidence}")
            out.append(Candidate("extrude", "add", "layer", self.index, t0, t1, loops, ras,
                                 self.inside(t0, t1, ras), src))
            for q, k in zip(loops, depth):
                fill = self.frame.filled([q])
                area = fill.mask.sum()
                if area == 0:
                    continue
                if k == 0:
                    lo, hi = j, j
                    while lo > 0 and outline_fill[lo - 1].mask[fill.mask].mean() >= p.same_region:
                        lo -= 1
                    while hi < len(layers) - 1 and \
                            outline_fill[hi + 1].mask[fill.mask].mean() >= p.same_region:
                        hi += 1
                    role, what = "add", "outline"
                elif k % 2 == 1:
                    empty = 1 - p.same_region

                    def is_hole(i):
                        return (layers[i][4].mask[fill.mask].mean() <= empty
                                and outline_fill[i].mask[fill.mask].mean() >= p.same_region)

                    def is_air(i):
                        return i < 0 or i >= len(layers) or \
                            layers[i][4].mask[fill.mask].mean() <= empty
                    lo, hi = j, j
                    while lo > 0 and is_hole(lo - 1):
                        lo -= 1
                    while hi < len(layers) - 1 and is_hole(hi + 1):
                        hi += 1
                    role, what = "cut", "hole"
                else:
                    continue
                ta, tb = layers[lo][0], layers[hi][1]
                opens_top, face_t = False, None
                if what == "hole":
                    # run out through the faces where the hole opens into air (clean cuts);
                    # a pocket open at its top only is sketched on that face, as a designer
                    # does (Pocket of its depth), see _designer_form
                    pad = 0.01 * (self.tmax - self.tmin)
                    air_lo, air_hi = is_air(lo - 1), is_air(hi + 1)
                    if air_hi and not air_lo:
                        opens_top, face_t = True, tb
                    ta = ta - pad if air_lo else ta
                    tb = tb + pad if air_hi else tb
                c = q.mean(axis=0)
                key = (what, round(ta / (1e-6 + self.tmax - self.tmin), 3),
                       round(tb / (1e-6 + self.tmax - self.tmin), 3), int(area),
                       tuple(np.round(c / max(self.frame.step), 0).astype(int)))
                if key in seen:
                    continue
                seen.add(key)
                out.append(Candidate("extrude", role, what, self.index, ta, tb, [q], fill,
                                     self.inside(ta, tb, fill), src, opens_top=opens_top,
                                     face_t=face_t))
        return out + self._patterns(out)

    def _patterns(self, cands) -> list[Candidate]:
        """Equal holes (or bosses) over one range as one candidate: a designer's pattern of
        holes is one sketch, and each hole alone may explain too little to earn its place."""
        groups: dict = {}
        for c in cands:
            if c.what not in ("hole", "outline") or len(c.loops2d) != 1:
                continue
            area = abs(loop_area(c.loops2d[0]))
            if area <= 0:
                continue
            key = (c.what, round(c.t0 / self.size, 4), round(c.t1 / self.size, 4),
                   round(float(np.log(area)) / 0.03))
            groups.setdefault(key, []).append(c)
        out = []
        for members in groups.values():
            if len(members) < 2:
                continue
            first = members[0]
            mask = np.zeros_like(first.raster.mask)
            for c in members:
                mask |= c.raster.mask
            ras = Raster(first.raster.lo, first.raster.step, mask)
            loops = [c.loops2d[0] for c in members]
            out.append(Candidate("extrude", first.role, first.what + "s", self.index, first.t0,
                                 first.t1, loops, ras, self.inside(first.t0, first.t1, ras),
                                 first.source + f", {len(members)} equal",
                                 opens_top=first.opens_top, face_t=first.face_t))
        return out

    def revolve_candidates(self, params: ComposeParams) -> list[Candidate]:
        """Revolutions about an axis along this direction, if the loops are concentric circles:
        the largest meridian alike to the typical one of eight (see the comment below), and,
        where the circles orbit the axis (a thread), the majority profile
        (:meth:`_majority_revolve`) and the threaded revolution (:meth:`_thread_candidate`).

        The axis goes through the centre of the best-fitting circles (each layer loop's circle
        fit weighted by its perimeter times thickness over its relative residual). A loop counts
        as concentric when its centre is within ``max(1 % of the body, 25 % of its radius)``
        of that axis: a thread's sections are circles (residual < 1 %) whose centres orbit the
        axis by part of the thread depth (a 1/4-20 screw's: 0.43 mm at radius 2.76), which a
        mean over them with a 1 %-of-the-body tolerance refused. At least half of the loops
        (same weights, without the fit factor) must be concentric circles.
        """
        total = 0.0
        items = []
        for t0, t1, loops, depth, ras in self.layers:
            for q in loops:
                per = float(np.linalg.norm(np.diff(np.vstack([q, q[:1]]), axis=0), axis=1).sum())
                total += per * (t1 - t0)
                items.append((per * (t1 - t0), q))
        items.sort(key=lambda it: -it[0])
        fits = []
        for weight, q in items[:60]:
            if len(q) < 8:
                continue
            c, r, rms = _kasa(q)
            if np.isfinite(rms) and rms <= params.circle_tol * r:
                fits.append((c, r, weight, rms / r))
        if total <= 0 or not fits:
            return []
        cs = np.array([c for c, _, _, _ in fits])
        rs = np.array([r for _, r, _, _ in fits])
        ws = np.array([w for _, _, w, _ in fits])
        sharp = ws / (np.array([e for _, _, _, e in fits]) + 1e-3)
        c = np.average(cs, axis=0, weights=sharp)
        size = self.size
        near = np.linalg.norm(cs - c, axis=1) <= np.maximum(0.01 * size, 0.25 * rs)
        if ws[near].sum() < 0.5 * total:
            return []
        axis_point = c[0] * self.e1 + c[1] * self.e2
        pts = self.body.points
        rel = pts - axis_point
        z = rel @ self.d
        r = np.linalg.norm(rel - z[:, None] * self.d, axis=1)
        rz_pts = np.stack([r, z], axis=1)
        # meridians: half-planes about the axis every 60 degrees and the one through the
        # vertex farthest from it; the profile of largest area wins among those like the
        # typical one (below). On a CAD tessellation
        # the vertices lie on the part and its chords inside, so the meridian through them is
        # the designed profile (a 10-sided 6 mm shaft: r = 6.000 there, 5.96 at 60 degrees),
        # and a meridian through a bolt hole or a slot loses area. (The grid's agreement
        # prefers the facets' mid-angle instead, for the faceted mesh it measures.)
        far = self.body.v[np.argmax(np.linalg.norm(
            (self.body.v - axis_point) - np.outer((self.body.v - axis_point) @ self.d, self.d),
            axis=1))] - axis_point
        thetas = [np.pi * k / (MERIDIANS // 2) for k in range(MERIDIANS // 2)]
        thetas.append(float(np.arctan2(far @ self.e2, far @ self.e1)))
        tried = []
        for th in thetas:
            e1 = np.cos(th) * self.e1 + np.sin(th) * self.e2
            e2 = -np.sin(th) * self.e1 + np.cos(th) * self.e2
            loops, _ = self.body.slicer.loops(axis_point, e2)
            for side in (1.0, -1.0):
                half = []
                for q in loops:
                    q2 = np.stack([side * ((q - axis_point) @ e1), q @ self.d], axis=1)
                    h = _clip_half_plane(q2)
                    if h is not None and abs(loop_area(h)) > 0:
                        half.append(h if side > 0 else h[::-1])
                if not half:
                    continue
                rz = np.vstack(half)
                lo = np.array([0.0, self.tmin])
                hi = np.array([rz[:, 0].max(), self.tmax])
                pad = 0.02 * (hi - lo).max()
                ras = Raster.frame(lo - pad, hi + pad, params.raster_cells).filled(half)
                idx = np.flatnonzero(ras.contains(rz_pts))
                tried.append((ras.area, half, ras, idx))
        if not tried:
            return []
        # the typical meridian (the one most like the others, on the grid; ties: the larger),
        # then the largest of those like it: a meridian through a boss, a lug or a hole is
        # unlike the others (the tee's boss: 0.72; a flange's bolt hole: 0.87) and the ones
        # through a tessellation's vertices are like the ones between them (a 10-sided shaft:
        # 0.95) but larger
        n_t = len(tried)
        like = np.eye(n_t)
        shared = shared_counts([t[3] for t in tried], len(rz_pts))
        for a in range(n_t):
            for b in range(a + 1, n_t):
                ia, ib = tried[a][3], tried[b][3]
                inter = int(shared[a, b])
                like[a, b] = like[b, a] = inter / max(len(ia) + len(ib) - inter, 1)
        typical = max(range(n_t), key=lambda k: (round(float(like[k].sum()), 9), tried[k][0]))
        fair = [tried[k] for k in range(n_t) if like[typical, k] >= MERIDIAN_LIKE]
        _, half, ras, idx = max(fair, key=lambda t: t[0])
        cand = Candidate("revolve", "add", "revolution", self.index, self.tmin, self.tmax, half,
                         ras, idx, f"concentric circles about an axis from {self.evidence}")
        cand.axis_point = axis_point
        out = [cand]
        # sections that are circles orbiting the axis (a thread): the majority profile too
        orbit = float(np.average(np.linalg.norm(cs[near] - c, axis=1) / rs[near],
                                 weights=ws[near]))
        if orbit >= ORBIT:
            share = self._axial_share(r, z, half)
            major = self._majority_revolve(axis_point, r, z, share)
            if major is not None and \
                    self._wrong_cells(major, cand) < 0.85 * self._wrong_cells(cand, major):
                out.append(major)
                thread = self._thread_candidate(axis_point, r, z, share, params)
                if thread is not None:
                    out.append(thread)
        return out

    def _wrong_cells(self, cand, other) -> int:
        """Grid cells ``cand`` gets wrong among those either candidate holds."""
        occ = self.body.occ
        both = np.union1d(cand.idx, other.idx)
        mine = np.isin(both, cand.idx, assume_unique=True)
        return int(np.count_nonzero(mine != occ[both]))

    def _axial_share(self, r, z, half) -> tuple[Raster, np.ndarray, np.ndarray]:
        """``(frame, count, share)``: the body's grid points binned by (radius, height) in
        cells of about the grid's size (so that each ring holds grid points; the ones at the
        axis hold a few), and the share of each cell inside the mesh; a cell without points
        takes the meridian's value (``half``)."""
        occ = self.body.occ
        h = float(np.min(self.body.grid.step))
        pad = 2 * h
        lo = np.array([0.0, self.tmin - pad])  # the axis on a cell side: profile at r = 0
        hi = np.array([float(r[occ].max()) + pad if occ.any() else pad, self.tmax + pad])
        frame = Raster.frame(lo, hi, max(8, int(np.ceil((hi - lo).max() / h))))
        nu, nv = frame.mask.shape
        i = np.floor((r - lo[0]) / frame.step[0]).astype(np.int64)
        j = np.floor((z - lo[1]) / frame.step[1]).astype(np.int64)
        ok = (i >= 0) & (i < nu) & (j >= 0) & (j < nv)
        flat = i[ok] * nv + j[ok]
        cnt = np.bincount(flat, minlength=nu * nv).reshape(nu, nv)
        ins = np.bincount(flat, weights=occ[ok], minlength=nu * nv).reshape(nu, nv)
        meridian = frame.filled(half).mask.astype(np.float64)
        return frame, cnt, np.where(cnt > 0, ins / np.maximum(cnt, 1), meridian)

    def _majority_revolve(self, axis_point, r, z, share) -> Candidate | None:
        """The revolution whose profile holds the (radius, height) cells that are inside the
        mesh over at least half of the turn (None when there is no such cell). The caller
        offers it only for sections that orbit the axis and where it gets clearly fewer
        grid cells wrong than the meridian's (by 15 %): on a turned part the meridian is exact
        and its sketch is lines and arcs, while this one is a grid-cell contour, simplified,
        and agrees better with a coarse tessellation's facets than with the part.

        One meridian is the profile of a turned part, but not of a thread or a knurl (its
        teeth are rings in the revolved solid, half of them where the mesh has none: a screw
        agreed at 0.79) nor of a noisy scan. Counting every grid cell by its radius and height
        (:meth:`_axial_share`) gives the solid of revolution that agrees best with the mesh, a
        designer's plain shank for a threaded one.
        """
        frame, _, share = share
        loops = _profile_loops(share, frame)
        if not loops:
            return None
        ras = frame.filled(loops)
        idx = np.flatnonzero(ras.contains(np.stack([r, z], axis=1)))
        cand = Candidate("revolve", "add", "revolution", self.index, self.tmin, self.tmax,
                         loops, ras, idx, f"cells inside over half a turn about an axis from "
                         f"{self.evidence}")
        cand.axis_point = axis_point
        return cand

    def _thread_candidate(self, axis_point, r, z, share, params) -> Candidate | None:
        """A threaded revolution: a core (the majority profile without the thread) and a helix
        of the thread's tooth, as one candidate; None where no pitch makes the sections crisp.

        The thread zone is where cells are partly inside over the turn (share 0.15-0.85). Its
        grid points are unwound along trial helices: at the right pitch and hand, the phase
        ``w = z - s p theta / 2 pi (mod p)`` puts every point of the same tooth position in one
        (r, w) cell, so the cells' inside shares are near 0 or 1 (crisp); at a wrong one they
        blur to the turn's average. Trial pitches from 3 grid cells to half the zone, 1 %
        apart, both hands; the smallest pitch within 5 % of the crispest (its multiples are as
        crisp), refined to 0.01 %. The tooth is the 1/2 level of the unwound shares over one
        period less a tenth (a tooth as wide as the pitch would meet itself), reaching two
        cells into the core so the helix and the core overlap.
        Angles are measured from the sketch's u axis (``e1``) towards its normal (``-e2``),
        clockwise about ``+d``; the builder's run counter-clockwise, hence ``left_handed`` is
        ``sign > 0`` below. ``share``: :meth:`_axial_share`.
        """
        frame, cnt, share = share
        hr, hz = float(frame.step[0]), float(frame.step[1])
        partial = (cnt > 0) & (share > 0.15) & (share < 0.85)
        # the thread's band of radii: the rows partly inside over the most heights; its
        # heights: the longest run of columns partly inside over most of the band (a screw's
        # countersunk head and cross recess are partial too, at other radii or only some)
        per_row = partial.sum(axis=1)
        if per_row.max() < 6:
            return None
        rows = np.flatnonzero(per_row >= 0.5 * per_row.max())
        i_in, i_out = int(rows[0]), int(rows[-1]) + 1
        if i_out - i_in < 2:
            return None
        cols = np.flatnonzero(partial[i_in:i_out].mean(axis=0) >= 0.5)
        if len(cols) < 6:
            return None
        runs = np.split(cols, np.flatnonzero(np.diff(cols) > 3) + 1)
        run = max(runs, key=len)
        j0, j1 = int(run[0]), int(run[-1]) + 1
        if j1 - j0 < 6:
            return None
        r_in, r_out = frame.lo[0] + i_in * hr, frame.lo[0] + i_out * hr
        z_a, z_b = frame.lo[1] + j0 * hz, frame.lo[1] + j1 * hz
        rel = self.body.points - axis_point
        theta = np.mod(np.arctan2(rel @ (-self.e2), rel @ self.e1), 2 * np.pi)
        occ = self.body.occ
        zone = np.flatnonzero((r >= r_in - 2 * hr) & (r < r_out + hr) & (z >= z_a) & (z < z_b))
        if len(zone) < 200:
            return None
        rs, zs, ts, os_ = r[zone], z[zone], theta[zone] / (2 * np.pi), occ[zone]
        ri = np.floor((rs - (r_in - 2 * hr)) / hr).astype(np.int64)
        nr = int(ri.max()) + 1

        def unwound(p, sign):
            nw = max(12, int(round(2 * p / hz)))  # phase cells: every point of the zone
            # falls in one, many to a cell
            w = np.mod(zs - sign * p * ts, p)
            wi = np.minimum((w / p * nw).astype(np.int64), nw - 1)
            flat = ri * nw + wi
            c = np.bincount(flat, minlength=nr * nw)
            n = np.bincount(flat, weights=os_, minlength=nr * nw)
            sh = n / np.maximum(c, 1)
            crisp = float(np.sum(c * (2 * sh - 1) ** 2) / max(c.sum(), 1))
            return crisp, sh.reshape(nr, nw), nw

        span = z_b - z_a
        lo_p, hi_p = 3 * hz, 0.5 * span
        if hi_p <= lo_p:
            return None
        trial = np.exp(np.arange(np.log(lo_p), np.log(hi_p), np.log(1.01)))
        scores = np.array([[unwound(p, sg)[0] for p in trial] for sg in (1.0, -1.0)])
        base = float(np.sum(cnt[i_in:i_out, j0:j1] * (2 * share[i_in:i_out, j0:j1] - 1) ** 2)
                     / max(cnt[i_in:i_out, j0:j1].sum(), 1))
        best = float(scores.max())
        if best < 0.6 or best < base + 0.25:
            return None
        crisp_enough = np.argwhere(scores >= 0.95 * best)  # (hand, pitch index) pairs
        k_s, k_p = crisp_enough[np.argmin(crisp_enough[:, 1])]  # the smallest such pitch
        sign = 1.0 if k_s == 0 else -1.0
        pitch = float(trial[k_p])
        for span_rel, step in ((0.02, 0.001), (0.001, 0.0001)):
            fine = pitch * (1 + np.arange(-span_rel, span_rel + step / 2, step))
            pitch = float(fine[np.argmax([unwound(p, sign)[0] for p in fine])])
        _, sh, nw = unwound(pitch, sign)
        # the tooth in the middle of the period, a tenth of it left empty
        profile = sh[2:].sum(axis=0)
        kern = np.ones(3) / 3
        sm = np.convolve(np.concatenate([profile[-1:], profile, profile[:1]]), kern, "valid")
        shift = int(np.argmax(sm)) - nw // 2
        sh = np.roll(sh, -shift, axis=1)
        dw = pitch / nw
        keep = np.abs((np.arange(nw) + 0.5) * dw - 0.5 * pitch) <= 0.42 * pitch
        field = np.where(keep[None, :], sh, 0.0)
        loops = contour_loops(field, np.array([r_in - 1.5 * hr, (shift + 0.5) * dw]),
                              np.array([hr, dw]))
        loops = [simplify_loop(q, 0.5 * max(hr, dw)) for q in loops]
        loops = [q for q in loops if len(q) >= 3 and loop_area(q) > 0]
        if not loops:
            return None
        tooth = max(loops, key=loop_area)
        if tooth[:, 0].min() <= 0 or np.ptp(tooth[:, 1]) >= pitch:
            return None
        # placed at the thread's start: its lowest point at or above z_a
        tooth = tooth + np.array([0.0, np.ceil((z_a - tooth[:, 1].min()) / pitch) * pitch])
        v0 = float(tooth[:, 1].min())
        height = float(z_b - tooth[:, 1].max())
        if height < pitch:
            return None
        # the core: the majority profile with the thread zone's partial cells taken out
        core_share = share.copy()
        core_share[i_in:, j0:j1] = 0.0
        core = _profile_loops(core_share, frame)
        if not core:
            return None
        core_ras = frame.filled(core)
        in_core = core_ras.contains(np.stack([r, z], axis=1))
        # the helix's grid points: phase phi = s theta (mod one turn) plus whole turns
        tr = Raster.frame(tooth.min(axis=0) - hr, tooth.max(axis=0) + hr,
                          params.raster_cells).filled([tooth])
        turn = np.mod(sign * theta / (2 * np.pi), 1.0)
        k = np.floor((z - pitch * turn - v0) / pitch)
        v = z - pitch * (turn + k)
        phi = turn + k  # in turns
        in_helix = (k >= 0) & (phi <= height / pitch) & tr.contains(np.stack([r, v], axis=1))
        idx = np.flatnonzero(in_core | in_helix)
        cand = Candidate("revolve", "add", "threaded revolution", self.index, self.tmin,
                         self.tmax, core, core_ras, idx,
                         f"a core and a {pitch:.4g} pitch thread about an axis from "
                         f"{self.evidence}")
        cand.axis_point = axis_point
        # ``sign`` > 0: z grows with theta, measured from e1 towards -e2, i.e. clockwise
        # about +d: a left-handed thread (right-handed: counter-clockwise, the right-hand rule)
        cand.helix = {"loops2d": [tooth], "pitch": pitch, "height": height,
                      "left_handed": bool(sign > 0)}
        return cand


def _profile_loops(share: np.ndarray, frame: Raster) -> list[np.ndarray]:
    """The 1/2 level of a (r, z) share field (cells of ``frame``), between cell centres, as
    half-profile loops: a mirrored column at r < 0 so the profile runs along the axis, then
    cut there; simplified to half a cell."""
    field = np.vstack([share[:1], share])
    loops = []
    for q in contour_loops(field, frame.lo + np.array([-0.5, 0.5]) * frame.step, frame.step):
        q = _clip_half_plane(q)
        if q is not None and len(q) >= 3:
            q = simplify_loop(q, 0.5 * float(frame.step.max()))
            if len(q) >= 3 and abs(loop_area(q)) > 0:
                loops.append(q)
    return loops


def _kasa(q) -> tuple[np.ndarray, float, float]:
    """Algebraic circle fit: centre (2,), radius, RMS radial residual."""
    x, y = q[:, 0] - q[:, 0].mean(), q[:, 1] - q[:, 1].mean()
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    b = x * x + y * y
    try:
        sol = np.linalg.solve(A.T @ A, A.T @ b)
    except np.linalg.LinAlgError:
        return np.zeros(2), 0.0, float("inf")
    cx, cy = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + cx * cx + cy * cy
    if not r2 > 0:
        return np.zeros(2), 0.0, float("inf")
    r = float(np.sqrt(r2))
    res = np.hypot(x - cx, y - cy) - r
    c = np.array([cx + q[:, 0].mean(), cy + q[:, 1].mean()])
    return c, r, float(np.sqrt(np.mean(res * res)))


def _clip_half_plane(q) -> np.ndarray | None:
    """Sutherland-Hodgman clip of a closed 2D loop to u >= 0; None if nothing is left."""
    out = []
    n = len(q)
    for i in range(n):
        a, b = q[i], q[(i + 1) % n]
        ina, inb = a[0] >= 0, b[0] >= 0
        if ina:
            out.append(a)
        if ina != inb:
            s = a[0] / (a[0] - b[0])
            x = a + s * (b - a)
            x[0] = 0.0
            out.append(x)
    if len(out) < 3:
        return None
    return np.array(out)


# --------------------------------------------------------------------------------------------
# selection
# --------------------------------------------------------------------------------------------


def _evaluate(sequence, cands, occ, n):
    state = np.zeros(n, dtype=bool)
    for ci, role in sequence:
        idx = cands[ci].idx
        state[idx] = role == "add"
    return state


def _feature_costs(v, f, groups, params: ComposeParams) -> list[float]:
    """The parsimony cost of a feature in each body: ``feature_cost``, times
    ``sqrt(largest body's volume / this one's)`` up to :data:`SMALL_BODY_COST` times.

    A feature's gain is measured within its body; in a body a thousandth of the part (one of
    counter.unitsmm's screws) a 1 % correction is 1e-5 of the part, and its thin side Pads of
    150-edge outlines cost 6-10 s of OCC each on the threaded screw for nothing a designer
    would keep. The first feature of a body always passes (its gain is most of the body).
    """
    vols = []
    for shells in groups:
        tri = v[f[np.concatenate(shells)]]
        vols.append(abs(float(np.einsum("ij,ij->i", tri[:, 0],
                                        np.cross(tri[:, 1], tri[:, 2])).sum())) / 6.0)
    top = max(vols) if vols else 0.0
    return [params.feature_cost * float(np.clip(np.sqrt(top / vb) if vb > 0 else 1.0, 1.0,
                                                SMALL_BODY_COST)) for vb in vols]


#: Most a small body's feature cost is raised (:func:`_feature_costs`).
SMALL_BODY_COST = 10.0
#: Above this many faces (all bodies) the compose stage runs in one process. At 2M faces two
#: workers leave the run's peak memory where it was (2.67 against 2.69 GB of PSS: the peak is
#: at the end of the stage, in the parent) and save a quarter of the stage.
PARALLEL_MAX_FACES = 2_500_000


class _Block:
    """A run of candidates' grid points by point: ``columns`` (candidates x grid points, a 1
    per point inside, CSC: a point's candidates are its column) and each candidate's points
    inside the mesh (``in_mesh``) and in all (``sizes``)."""

    def __init__(self, cands, occ_f):
        self.idx = [c.idx for c in cands]  # kept: the memo checks they are the same arrays
        self.sizes = np.array([len(i) for i in self.idx], dtype=np.int64)
        member = sparse.csr_matrix(
            (np.ones(int(self.sizes.sum()), dtype=np.float32),
             np.concatenate([np.asarray(i, dtype=np.int32) for i in self.idx])
             if len(self.idx) else np.zeros(0, dtype=np.int32),
             np.concatenate([[0], np.cumsum(self.sizes)])), shape=(len(self.idx), len(occ_f)))
        self.in_mesh = np.rint(member @ occ_f).astype(np.int64)  # sums of ones below 2**24
        self.columns = member.tocsc()

    def holds(self, cands) -> bool:
        return len(cands) == len(self.idx) and all(c.idx is i for c, i in zip(cands, self.idx))


def _blocks(cands, occ_f, runs, memo):
    """``[(first candidate, _Block)]`` covering ``cands``: ``runs`` is ``[(key or None,
    count)]`` of consecutive candidates (a direction's, kept over the residual rounds); a
    keyed run's block is made once per ``memo`` (the rocker arm's selections rebuilt the
    same 7.5M memberships five times: 0.5 s)."""
    runs = list(runs or [])
    covered = sum(k for _, k in runs)
    if covered < len(cands):
        runs.append((None, len(cands) - covered))
    out, start = [], 0
    for key, count in runs:
        part = cands[start:start + count]
        block = memo.get(key) if (memo is not None and key is not None) else None
        if block is None or not block.holds(part):
            block = _Block(part, occ_f)
            if memo is not None and key is not None:
                memo[key] = block
        out.append((start, block))
        start += count
    return out


def select_features(cands, occ, params: ComposeParams, cost: float | None = None,
                    runs=None, memo: dict | None = None):
    """Greedy forward + backward selection; returns [(candidate index, role, gain)], IoU.

    ``cost``: the parsimony cost a feature must gain (default ``params.feature_cost``).
    ``runs`` and ``memo``: see :func:`_blocks` (the same selection, less work when the same
    candidates come again).
    """
    cost = params.feature_cost if cost is None else float(cost)
    n = len(occ)
    state = np.zeros(n, dtype=bool)
    m_total = int(occ.sum())
    inter, union = 0, m_total
    seq = []
    # every candidate's counts by sparse products: its grid points (a 1 per point inside)
    # times the points outside the model so far, of the mesh and not (the same integers as
    # counting candidate by candidate: the rocker arm's 1,545 candidates, 7.5M memberships,
    # took 0.42 s a selection that way)
    occ_f = occ.astype(np.float32)
    blocks = _blocks(cands, occ_f, runs, memo)
    sizes = np.concatenate([b.sizes for _, b in blocks]) if blocks else np.zeros(0, np.int64)
    in_mesh = np.concatenate([b.in_mesh for _, b in blocks]) if blocks else \
        np.zeros(0, np.int64)
    out_mesh = sizes - in_mesh
    is_add = np.array([c.role == "add" for c in cands], dtype=bool)
    open_ = sizes > 0
    # of the mesh and not, outside the model: every point is outside at first; after each
    # choice only the points that changed side are counted again, through the candidates'
    # columns (the same integers as the whole product each round: sums of +-1 below 2**24)
    a = in_mesh.copy()
    b = out_mesh.copy()
    for _ in range(params.max_features):
        cur = inter / union if union else 1.0
        ni = np.where(is_add, inter + a, inter - (in_mesh - a))
        nu = np.where(is_add, union + b, union - (out_mesh - b))
        with np.errstate(divide="ignore", invalid="ignore"):
            gain = np.where(nu != 0, ni / np.where(nu != 0, nu, 1), 1.0) - cur
        ok = open_ & (is_add | bool(seq))
        if not ok.any():
            break
        gain = np.where(ok, gain, -np.inf)
        ci = int(np.argmax(gain))  # the first of the best, as the loop over candidates took
        if not gain[ci] > cost:
            break
        inter, union = int(ni[ci]), int(nu[ci])
        c = cands[ci]
        idx = np.asarray(c.idx, dtype=np.int64)
        before = state[idx]
        state[idx] = c.role == "add"
        moved = np.unique(idx[before != state[idx]])
        if len(moved):
            sign = np.where(state[moved], -1.0, 1.0).astype(np.float32)  # covered: no longer free
            w_in = occ_f[moved] * sign
            w_out = (1.0 - occ_f[moved]) * sign
            for start, block in blocks:
                sub = block.columns[:, moved]
                stop = start + len(block.sizes)
                a[start:stop] += np.rint(sub @ w_in).astype(np.int64)
                b[start:stop] += np.rint(sub @ w_out).astype(np.int64)
        seq.append([ci, c.role, float(gain[ci])])
        open_[ci] = False
    # backward: drop features that do not earn their place in the final model
    changed = True
    while changed and len(seq) > 1:
        changed = False
        full = occupancy.iou(_evaluate([(s[0], s[1]) for s in seq], cands, occ, n), occ)
        for k in range(len(seq)):
            rest = [(s[0], s[1]) for j, s in enumerate(seq) if j != k]
            if not rest or cands[rest[0][0]].role != "add":
                continue
            without = occupancy.iou(_evaluate(rest, cands, occ, n), occ)
            if full - without < cost:
                seq.pop(k)
                changed = True
                break
    final = _evaluate([(s[0], s[1]) for s in seq], cands, occ, n)
    return seq, occupancy.iou(final, occ), final


# --------------------------------------------------------------------------------------------
# the stage
# --------------------------------------------------------------------------------------------


def _submesh(v, f, comps):
    """The vertices a body's faces use, in order, and its faces on them (np.unique's answer,
    no sort)."""
    sub = f[np.concatenate(comps)]
    mask = np.zeros(len(v), dtype=bool)
    mask[sub.ravel()] = True
    return v[mask], (np.cumsum(mask) - 1)[sub]


#: Congruent bodies: their vertices moved onto each other within this share of the body's
#: size (plus float32 rounding of the coordinates, :func:`_rigid_map`).
CONGRUENT_TOL = 1e-6


def _rigid_map(a, b):
    """``(R, t)`` with ``a @ R.T + t == b`` (a rotation, no mirror) within
    :data:`CONGRUENT_TOL`, or None: Kabsch on the vertices in their order."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    rot = vt.T @ u.T
    if np.linalg.det(rot) < 0:
        return None  # a mirror image is not the same part
    move = cb - rot @ ca
    size = float(np.linalg.norm(np.ptp(a, axis=0)))
    tol = CONGRUENT_TOL * size + 4 * float(np.finfo(np.float32).eps) * float(
        max(np.abs(a).max(), np.abs(b).max()))
    if float(np.abs(a @ rot.T + move - b).max()) > tol:
        return None
    return rot, move


def _congruent_bodies(v, f, groups, cache) -> dict:
    """``{body: (earlier body, R, t)}`` for bodies whose triangles are an earlier body's,
    moved: the same faces on the same vertices in the same order (a CAD export of one part
    placed several times), the vertices mapped by one rotation and translation."""
    key = ("congruent", len(groups))
    if key in cache:
        return cache[key]
    out: dict = {}
    masters: list = []  # (body, local v, local f), numbered by first use
    for bi, comps in enumerate(groups):
        lv, lf = _first_use(*_submesh(v, f, comps))
        for mi, mv, mf in masters:
            if mv.shape == lv.shape and mf.shape == lf.shape and np.array_equal(mf, lf):
                got = _rigid_map(mv, lv)
                if got is not None:
                    out[bi] = (mi, *got)
                    break
        else:
            masters.append((bi, lv, lf))
    cache[key] = out
    return out


def _first_use(lv, lf):
    """The vertices renumbered in the order the faces first use them (the input's numbering
    follows the vertices' positions, which differ between moved copies)."""
    flat = lf.ravel()
    _, first = np.unique(flat, return_index=True)
    order = flat[np.sort(first)]  # vertex ids by first use
    new = np.empty(len(lv), dtype=np.int64)
    new[order] = np.arange(len(order))
    return lv[order], new[lf]


def _moved_plane(plane: dict, rot, move) -> dict:
    return {**plane, "origin": (rot @ np.asarray(plane["origin"], dtype=float) + move).tolist(),
            "normal": (rot @ np.asarray(plane["normal"], dtype=float)).tolist(),
            "xdir": (rot @ np.asarray(plane["xdir"], dtype=float)).tolist()}


def _moved_feature(ft: dict, rot, move) -> dict:
    """A FEATURE moved rigidly: its planes (sketch, loft sections, path sketch) and path; its
    loops are in those planes and stay as they are."""
    out = copy.deepcopy(ft)
    out["plane"] = _moved_plane(ft["plane"], rot, move)
    if "path" in ft:
        out["path"] = (np.asarray(ft["path"], dtype=float) @ rot.T + move).tolist()
    for sec in out.get("sections") or []:
        sec["plane"] = _moved_plane(sec["plane"], rot, move)
    if out.get("path_sketch"):
        out["path_sketch"]["plane"] = _moved_plane(ft["path_sketch"]["plane"], rot, move)
    return out


def _copied_body(master: dict, bi: int, rot, move, fid: int) -> tuple[dict, int]:
    """The out entry of body ``bi``, congruent to ``master`` (its out entry): the master's
    features moved, ``copy_of`` its id, ``transform`` the move; and the next feature id."""
    feats = []
    for ft in master["features"]:
        moved = _moved_feature(ft, rot, move)
        moved["id"] = fid
        moved["source"] = f"body {master['id']} moved: {ft.get('source', '')}"
        fid += 1
        feats.append(moved)
    entry = {"id": bi, "features": feats, "iou": master["iou"], "copy_of": master["id"],
             "transform": {"rotation": rot.tolist(), "translation": move.tolist()},
             "directions": [], "candidates": 0,
             "design_intent": copy.deepcopy(master.get("design_intent")),
             "grid": copy.deepcopy(master.get("grid"))}
    if master.get("note"):
        entry["note"] = master["note"]
    if master.get("alternative"):
        alt = []
        for ft in master["alternative"]["features"]:
            moved = _moved_feature(ft, rot, move)
            moved["id"] = fid
            fid += 1
            alt.append(moved)
        entry["alternative"] = {"features": alt, "iou": master["alternative"]["iou"]}
    return entry, fid


class _Body:
    def __init__(self, v, f, comps, params):
        self.v, self.f = _submesh(v, f, comps)
        v = self.v
        tri = v[self.f]
        cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        self.fa = 0.5 * np.linalg.norm(cr, axis=1)
        self.fn = cr / np.maximum(2 * self.fa, 1e-300)[:, None]
        self.fc = tri.mean(axis=1)
        self.area = float(self.fa.sum())
        self.lo, self.hi = self.v.min(axis=0), self.v.max(axis=0)
        self.diag = float(np.linalg.norm(self.hi - self.lo))
        self.grid = occupancy.make_grid(self.lo, self.hi, params.n_cells)
        self.points = self.grid.points()
        # local face indices per shell for the parity rule
        offs = np.cumsum([0] + [len(c) for c in comps])
        shells = [np.arange(offs[i], offs[i + 1]) for i in range(len(comps))]
        self.occ = occupancy.mesh_occupancy(v, self.f, self.grid, shells)
        self.slicer = MeshSlicer(v, self.f)


def prepare_for_compose(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """Validated, cleaned, consistently wound arrays of the *input* mesh (no refinement: the
    exact vertices of a CAD export are what the slices should run through)."""
    from freecad_pcs.engine import meshprep

    v, f = meshprep.validate_arrays(vertices, faces)
    v, f, _, _, _ = meshprep.clean_and_orient(v, f)
    return v, f


def compose(vertices, faces, sets=None, params: ComposeParams | None = None,
            cancel=None, extra_directions=(), residual: list | None = None,
            cache: dict | None = None, workers: int = 1, ahead: dict | None = None) -> dict:
    """Compose the mesh's bodies from extrusion and revolution features; the MODEL block.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
        Consistently wound per shell (:func:`prepare_for_compose`).
    sets : list of SET dicts, optional (their directions join the candidate directions)
    params : ComposeParams, optional
    cancel : callable() -> bool, optional; checked between bodies and directions
    extra_directions : iterable of ``(direction (3,), source str[, points (k, 3)])``, optional
        More candidate directions (the sections of a residual region); with points (where
        its sections are), only for the bodies whose box holds one of them.
    residual : list, optional
        Filled with one ``(k, 3)`` array per body: the grid points where the model and the
        mesh disagree (for a residual round of sections).
    cache : dict, optional
        Kept between calls on the same mesh and params (the residual rounds): each body's
        grid and inside, and each direction's layers and candidates, are computed once; a
        round then costs only its new directions and the selection (the rocker arm's three
        calls spent two thirds of the stage recomputing directions already seen).
    workers : int
        Processes for the directions' layers and candidates (:func:`_direction_jobs`); the
        result is the same for any number.
    ahead : dict, optional
        :func:`own_direction_jobs`' answer for this mesh and params, computed before (the
        pipeline's work ahead): those directions are not computed again.

    Raises
    ------
    Cancelled
        When ``cancel()`` returns True.
    """
    from freecad_pcs.engine.types import Cancelled

    def check():
        if cancel is not None and cancel():
            raise Cancelled("cancelled while composing")

    params = params or ComposeParams()
    t_start = time.perf_counter()
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        raise ValueError("mesh has no faces")
    cache = {} if cache is None else cache
    if "groups" not in cache:  # the same mesh in every round
        comps = face_components(f, len(v))
        cache["groups"] = (comps, group_bodies(v, f, comps, params.min_body_share))
    comps, groups = cache["groups"]
    bodies_out = []
    fid = 0
    total_inter, total_union = 0, 0
    costs = _feature_costs(v, f, groups, params)
    # first every body's candidate directions, then their layers and candidates (the bulk of
    # the stage) as independent jobs over the workers, then each body's selection
    plan = []
    # a body that is another one moved (five screws of one CAD part, their triangles alike)
    # is not composed again: it gets that one's features, moved (``copy_of``)
    copies = _congruent_bodies(v, f, groups, cache)
    for bi, shells in enumerate(groups):
        check()
        if bi in copies:
            plan.append((None, None))
            continue
        body_key = ("body", bi)
        if body_key not in cache:
            cache[body_key] = _Body(v, f, shells, params)
        body = cache[body_key]
        dirs = None
        if body.occ.any():
            # a residual round's own directions first: they are why the round runs; each
            # only for the bodies its sections lie in (when it says where they are)
            extra = [e[:2] for e in (extra_directions or ()) if _near_body(e, body)] + \
                set_directions(sets)
            dirs = candidate_directions(body.fn, body.fa, extra, params.max_directions,
                                        memo=cache.setdefault(("directions memo", bi), {}))
        plan.append((body, dirs))
    _take_ahead(plan, cache, ahead)
    _direction_jobs(plan, sets, params, cache, workers, check)
    done: dict = {}  # body -> (its out entry, inter and union volumes, residual points)
    for bi, (body, dirs) in enumerate(plan):
        check()
        if bi in copies:
            mi, rot, move = copies[bi]
            m_entry, inter, union, res_pts = done[mi]
            entry, fid = _copied_body(m_entry, bi, rot, move, fid)
            bodies_out.append(entry)
            total_inter += inter
            total_union += union
            if residual is not None:
                residual.append(res_pts @ rot.T + move)
            continue
        if dirs is None:
            log.info("body %d: no inside found (open shell?)", bi)
            if residual is not None:
                residual.append(np.zeros((0, 3)))
            bodies_out.append({"id": bi, "features": [], "iou": 0.0,
                               "note": "no enclosed volume found"})
            done[bi] = (bodies_out[-1], 0, 0, np.zeros((0, 3)))
            continue
        cands = []
        dir_objs = []
        for k, dd in enumerate(dirs):
            D, own = cache[_direction_key(bi, dd)]
            D.index = k
            own = [replace(c, direction=k) for c in own]
            dir_objs.append(D)
            cands += own
        own = list(cache[("sets", bi)])
        # the candidates' memberships by direction, kept over the rounds
        runs = [(_direction_key(bi, dd), len(cache[_direction_key(bi, dd)][1]))
                for dd in dirs] + [(("sets", bi), len(own))]
        members = cache.setdefault(("members", bi), {})
        seq, score, state = select_features(cands + own, body.occ, params, costs[bi],
                                            runs, members)
        lofts = _stack_lofts(bi, seq, cands, dirs, dir_objs, params, cache)
        if lofts:
            # a stack of Pads along one direction (a free-form part) against a loft through
            # its slices: the better by agreement less the cost of its features
            own += lofts
            got = select_features(cands + own, body.occ, params, costs[bi], runs, members)
            if _net(got, costs[bi]) > _net((seq, score), costs[bi]):
                seq, score, state = got
        alt = None
        if own and any(cands_k >= len(cands) for cands_k, _, _ in seq):
            # the greedy selection takes a set's solid first when it gains most, and may be
            # stuck with it. The selection without the sets too: the better one by agreement
            # less the cost of its features is the model, the other (when it has no set) is
            # kept as the body's alternative, for the builder should OCC refuse a sweep (a
            # noisy scan's loft through crossing sections)
            alt = select_features(cands, body.occ, params, costs[bi], runs[:-1], members)
            if _net(alt, costs[bi]) > _net((seq, score), costs[bi]):
                seq, score, state = alt
                alt = None
        cands += own
        if residual is not None:
            residual.append(body.points[state != body.occ])
        memo = cache.setdefault("loops", {})
        _prefill_loops(seq, cands, dir_objs, body, params, memo, workers)
        feats = _designer_form(seq, cands, dir_objs, body, params, memo)
        intent = snap_features(feats, body.diag, params.snap_tol) if params.snap else None
        feats_iou = score
        # by volume: every body has its own grid of about n_cells cells
        cv = body.grid.cell_volume
        inter = cv * int(np.count_nonzero(state & body.occ))
        union = cv * int(np.count_nonzero(state | body.occ))
        total_inter += inter
        total_union += union
        for ft in feats:
            ft["id"] = fid
            fid += 1
        bodies_out.append({"id": bi, "features": feats, "iou": float(feats_iou),
                           "directions": [{"d": dd["d"].tolist(), "score": dd["score"],
                                           "source": dd["source"]} for dd in dirs],
                           "candidates": len(cands), "design_intent": intent,
                           "grid": list(body.grid.shape)})
        if alt is not None and alt[0]:
            _prefill_loops(alt[0], cands, dir_objs, body, params, memo, workers)
            alt_feats = _designer_form(alt[0], cands, dir_objs, body, params, memo)
            if params.snap:
                snap_features(alt_feats, body.diag, params.snap_tol)
            for ft in alt_feats:
                ft["id"] = fid
                fid += 1
            bodies_out[-1]["alternative"] = {"features": alt_feats, "iou": float(alt[1])}
        done[bi] = (bodies_out[-1], inter, union, body.points[state != body.occ])
    return {"version": 1, "bodies": bodies_out,
            "iou": float(total_inter / total_union) if total_union else 0.0,
            "params": params.as_dict(), "seconds": time.perf_counter() - t_start}


#: A slice resampled to 64 points turns by this much (degrees) over two neighbouring points
#: at a corner (:func:`_corners`); slices with more than :data:`LOFT_MAX_CORNERS` corners
#: (the median over a loft's slices) are a machined outline, not a free-form one (busted's
#: slices: median 1, at most 3; the fandisk's: medians 5-11; a rectangle 4), and get no loft
#: (:meth:`_Direction.loft_candidate`).
LOFT_CORNER_DEG = 60.0
LOFT_MAX_CORNERS = 2


def _corners(q) -> int:
    """Corners of a closed polygon: where it turns by :data:`LOFT_CORNER_DEG` or more over two
    consecutive points (a corner between two samples turns half at each), counted once."""
    from freecad_pcs.engine.setcands import turns

    ang = turns(q)
    two = np.abs(ang + np.roll(ang, -1))
    peak = (two >= np.radians(LOFT_CORNER_DEG)) & (two >= np.roll(two, 1)) & (
        two > np.roll(two, -1))
    return int(np.count_nonzero(peak))


def _net(selection, cost: float) -> float:
    """A selection's agreement less the cost of its features (``(seq, IoU, ...)``)."""
    return float(selection[1]) - cost * len(selection[0])


def _stack_lofts(bi, seq, cands, dirs, dir_objs, params, cache) -> list:
    """Loft candidates (:meth:`_Direction.loft_candidate`) along each direction in which the
    selection ``seq`` adds ``params.loft_stack`` or more extrusions (computed once per body
    and direction, in ``cache``)."""
    if params.loft_stack <= 0:
        return []
    count: dict = {}
    for ci, role, _ in seq:
        c = cands[ci] if ci < len(cands) else None
        if c is not None and c.kind == "extrude" and role == "add":
            count[c.direction] = count.get(c.direction, 0) + 1
    out = []
    for k, n in sorted(count.items()):
        if n < params.loft_stack:
            continue
        key = ("loft",) + _direction_key(bi, dirs[k])
        if key not in cache:
            cache[key] = dir_objs[k].loft_candidate(params)
        c = cache[key]
        if c is not None:
            out.append(replace(c, direction=k))
    return out


def own_direction_jobs(vertices, faces, params: ComposeParams | None = None,
                       prepare: bool = False) -> dict:
    """The first jobs of :func:`compose`, computed ahead (the pipeline's work in a forked
    child while the sections are found): each body's own directions' ``(_Direction,
    candidates)`` by direction key, as :func:`_direction_jobs` makes them. They depend on the
    mesh alone (the sets only add directions and their evidence). ``prepare``: the arrays are
    the raw input (:func:`prepare_for_compose` first), else the prepared mesh."""
    params = params or ComposeParams()
    v, f = prepare_for_compose(vertices, faces) if prepare else (vertices, faces)
    v = np.asarray(v, dtype=np.float64)
    f = np.asarray(f, dtype=np.int64)
    comps = face_components(f, len(v))
    groups = group_bodies(v, f, comps, params.min_body_share)
    copies = _congruent_bodies(v, f, groups, {})
    out = {}
    for bi, shells in enumerate(groups):
        if bi in copies:
            continue
        body = _Body(v, f, shells, params)
        if not body.occ.any():
            continue
        for dd in candidate_directions(body.fn, body.fa, (), params.max_directions):
            out[_direction_key(bi, dd)] = _direction_candidates(dd, body, params)
    return out


def _take_ahead(plan, cache: dict, ahead: dict | None) -> None:
    """Put :func:`own_direction_jobs`' answer where :func:`_direction_jobs` would put its
    own: each direction with its body and, when a set found it too, the evidence it has now
    ("normals, set 2") in the candidates' sources."""
    if not ahead:
        return
    for bi, (body, dirs) in enumerate(plan):
        for dd in dirs or ():
            key = _direction_key(bi, dd)
            if key in cache or key not in ahead:
                continue
            D, own = ahead[key]
            if D.evidence != dd["source"]:
                old, new = f"from {D.evidence}", f"from {dd['source']}"
                for c in own:
                    c.source = c.source.replace(old, new, 1)
                D.evidence = dd["source"]
            D.body = body
            cache[key] = (D, own)


def _direction_key(bi: int, dd: dict) -> tuple:
    return ("direction", bi, tuple(np.asarray(dd["d"], dtype=float).round(12)))


def _direction_job(jobs, plan, sets, params, i: int):
    """Job ``i`` of :func:`_direction_jobs`: one direction's ``(_Direction, candidates)``, or a
    body's set candidates. (Bound to its arguments by ``functools.partial``: the forked
    workers inherit them, nothing module-wide that another run could change.)"""
    what, bi, dd = jobs[i]
    body = plan[bi][0]
    if what == "sets":
        return _set_candidates(body, sets) if params.set_features else []
    return _direction_candidates(dd, body, params)


def _direction_candidates(dd: dict, body, params: ComposeParams):
    """``(_Direction, candidates)`` of one candidate direction ``dd`` of ``body``: its layers,
    their extrusions and holes, and its revolutions."""
    D = _Direction(0, dd["d"], body, params, dd["source"])
    D.build_layers()
    own = D.candidates()
    own += D.revolve_candidates(params)
    return D, own


def _direction_jobs(plan, sets, params, cache: dict, workers: int, check) -> None:
    """Fill ``cache`` with every body's directions' layers and candidates and its set
    candidates (those not there yet), over ``workers`` forked processes
    (:func:`parallel.fork_map`): the jobs are independent, so the result is the same as one
    after the other. The bodies stay in the parent: a direction comes back without its body
    and gets it back here."""
    from freecad_pcs.engine.types import Cancelled

    jobs, keys = [], []
    for bi, (body, dirs) in enumerate(plan):
        if dirs is None:
            continue
        for dd in dirs:
            key = _direction_key(bi, dd)
            if key not in cache and key not in keys:
                jobs.append(("direction", bi, dd))
                keys.append(key)
        if ("sets", bi) not in cache:
            jobs.append(("sets", bi, None))
            keys.append(("sets", bi))
    if not jobs:
        return
    # a very big mesh stays in one process: the workers' own arrays would add to the peak
    if sum(len(body.f) for body, _ in plan if body is not None) > PARALLEL_MAX_FACES:
        workers = 1
    kernels = numba_kernels()
    if kernels is not None and workers > 1:
        for body, _ in plan:  # the slicers' kernel arrays, shared by the workers
            if body is not None:
                kernels.slicer_arrays(body.slicer)

    def cancelled() -> bool:
        try:
            check()
        except Cancelled:
            return True
        return False

    out = fork_map(partial(_direction_job, jobs, plan, sets, params), len(jobs), workers,
                   cancel=cancelled)
    for key, (what, bi, _), res in zip(keys, jobs, out):
        if what == "direction":
            res[0].body = plan[bi][0]
        cache[key] = res


def _near_body(item, body) -> bool:
    """Whether an extra direction ``(d, source[, points (k, 3)])`` concerns ``body``: no
    points given, or one of them within 2 % of its diagonal of its box."""
    if len(item) < 3 or item[2] is None or not len(item[2]):
        return True
    pad = 0.02 * body.diag
    pts = np.asarray(item[2], dtype=np.float64).reshape(-1, 3)
    return bool(np.any(np.all((pts >= body.lo - pad) & (pts <= body.hi + pad), axis=1)))


def _set_candidates(body, sets) -> list[Candidate]:
    """The PCS sets' solids on the body's grid as candidates (:mod:`setcands`)."""
    from freecad_pcs.engine.setcands import set_solids

    out = []
    for s in set_solids(sets, body.points, float(np.min(body.grid.step)), body.occ,
                          body.slicer, (body.fn, body.fc, body.fa)):
        c = Candidate("set", s["role"], s["kind"], -1, 0.0, 0.0, [s["sweep"]["loop2d"]], None,
                      s["idx"], f"set {s['set']} ({s['kind']})")
        c.sweep = s["sweep"]
        out.append(c)
    return out


def _designer_form(seq, cands, dirs, body, params, memo: dict | None = None) -> list[dict]:
    """FEATURE dicts in build order; through-holes into the base sketch, equal pockets joined.

    ``memo`` keeps each loop's simplified points and primitive between calls (the residual
    rounds select mostly the same loops again; their segmentation was a third of the stage).
    """
    items = []
    for ci, role, gain in seq:
        c = cands[ci]
        items.append({"c": c, "role": role, "gain": gain, "loops": [np.asarray(q) for q in
                                                                    c.loops2d]})
    # through-holes of the base: a cut after the base whose range covers it, along its direction,
    # inside its outline, and not touched by any other add
    if items and items[0]["c"].kind == "extrude":
        base = items[0]
        bc = base["c"]
        others_add = np.zeros(len(body.occ), dtype=bool)
        for it in items[1:]:
            if it["role"] == "add":
                others_add[it["c"].idx] = True
        keep = [base]
        for it in items[1:]:
            c = it["c"]
            if (it["role"] == "cut" and c.kind == "extrude" and c.direction == bc.direction
                    and c.t0 <= bc.t0 + 1e-9 and c.t1 >= bc.t1 - 1e-9
                    and not others_add[c.idx].any()
                    and bc.raster.mask[c.raster.mask].mean() >= 0.98 and bc.what != "layer"):
                base["loops"] += it["loops"]
                base["gain"] += it["gain"]
                continue
            keep.append(it)
        items = keep
    # pockets of equal range in one direction become one feature (consecutive in the order)
    joined = []
    for it in items:
        prev = joined[-1] if joined else None
        c = it["c"]
        if (prev is not None and it["role"] == "cut" and prev["role"] == "cut"
                and c.kind == "extrude" and prev["c"].kind == "extrude"
                and c.direction == prev["c"].direction and abs(c.t0 - prev["c"].t0) < 1e-9
                and abs(c.t1 - prev["c"].t1) < 1e-9):
            prev["loops"] += it["loops"]
            prev["gain"] += it["gain"]
            continue
        joined.append(it)
    feats = []
    n_pad = n_pocket = 0
    free_tol = params.free_simplify * float(np.min(body.grid.step))
    for k, it in enumerate(joined):
        c = it["c"]
        if c.kind == "set":
            feats.append(_set_feature(c, it, k, body, free_tol, memo))
            continue
        D = dirs[c.direction]
        size = D.size
        loops = _designer_loops(it["loops"], size, free_tol, memo)
        if c.kind == "extrude":
            origin = c.t0 * D.d
            plane = {"origin": origin.tolist(), "normal": D.d.tolist(), "xdir": D.e1.tolist()}
            length = float(c.t1 - c.t0)
            if it["role"] == "cut" and c.opens_top and c.face_t is not None:
                # on the face it opens from, cutting into the part: v flips with the normal
                plane = {"origin": (c.face_t * D.d).tolist(), "normal": (-D.d).tolist(),
                         "xdir": D.e1.tolist()}
                length = float(c.face_t - c.t0)
                loops = _flip_v(loops)
            if it["role"] == "add":
                name = "Pad base" if k == 0 else f"Pad {_shape_word(loops, 'add')}"
                n_pad += 1
            else:
                name = f"Pocket {_shape_word(loops)}"
                n_pocket += 1
            feat = {"name": name, "type": "extrude", "role": it["role"], "plane": plane,
                    "loops": loops, "length": length}
        else:
            plane = {"origin": c.axis_point.tolist(), "normal": (-D.e2).tolist(),
                     "xdir": D.e1.tolist()}
            name = ("Revolution body" if k == 0 else "Revolution") if it["role"] == "add" \
                else "Groove"
            feat = {"name": name, "type": "revolve", "role": it["role"], "plane": plane,
                    "loops": loops, "angle": 360.0}
            _fit_revolved_lines(feat, body)
        feat["gain"] = float(it["gain"])
        feat["source"] = f"{c.what}, {c.source}"
        feats.append(feat)
        if c.helix is not None:
            hx = c.helix
            feats.append({"name": "Helix thread", "type": "helix", "role": "add",
                          "plane": dict(feat["plane"]),
                          "loops": _designer_loops([np.asarray(q) for q in hx["loops2d"]],
                                                   size, free_tol, memo),
                          "pitch": float(hx["pitch"]), "height": float(hx["height"]),
                          "left_handed": bool(hx["left_handed"]), "gain": 0.0,
                          "source": f"the thread of {name}, {c.source}"})
    # unique names
    count = {}
    for ft in feats:
        count[ft["name"]] = count.get(ft["name"], 0) + 1
    seen = {}
    for ft in feats:
        if count[ft["name"]] > 1:
            seen[ft["name"]] = seen.get(ft["name"], 0) + 1
            ft["name"] = f"{ft['name']} {seen[ft['name']]}"
    return feats


#: FEATURE names of a set's solid: (type, role) -> name
_SET_NAMES = {("pipe", "add"): "Pipe", ("pipe", "cut"): "Subtractive pipe",
              ("loft", "add"): "Loft", ("loft", "cut"): "Subtractive loft",
              ("revolve", "add"): "Revolution", ("revolve", "cut"): "Groove",
              ("helix", "add"): "Helix", ("helix", "cut"): "Subtractive helix"}


def _set_feature(c, it, k, body, free_tol, memo) -> dict:
    """The FEATURE of a set's solid (:func:`_set_candidates`): its profile as designer loops
    (a loft's sections as smooth loops of matching points, so the loft does not twist)."""
    sw = c.sweep
    kind = sw["type"]
    q = np.asarray(sw["loop2d"], dtype=float)
    size = float(np.ptp(q, axis=0).max())
    name = _SET_NAMES[(kind, it["role"])] + (" body" if k == 0 and it["role"] == "add" else "")
    feat = {"name": name, "type": kind, "role": it["role"], "plane": dict(sw["plane"])}
    if kind == "loft":
        corner = bool(sw.get("corner"))
        feat["loops"] = [_smooth_loop(q, corner)]
        feat["sections"] = [{"plane": dict(s["plane"]),
                             "loops": [_smooth_loop(s["loop2d"], corner)]}
                            for s in sw["sections"]]
        feat["ruled"] = bool(sw.get("ruled", False))
        _fit_loft_caps(feat, body)
    else:
        feat["loops"] = _designer_loops([q], size, min(free_tol, 0.01 * size), memo)
    if kind == "pipe":
        feat["path"] = [list(map(float, p)) for p in sw["path"]]
        _fit_pipe_path(feat, body, sw.get("fit"))
    elif kind == "revolve":
        feat["angle"] = float(sw["angle"])
        _fit_revolved_circle(feat, body)
    elif kind == "helix":
        feat.update(pitch=float(sw["pitch"]), height=float(sw["height"]),
                    left_handed=bool(sw["left_handed"]))
        _fit_helix_circle(feat, body)
    feat["gain"] = float(it["gain"])
    feat["source"] = c.source
    return feat


#: A loft's end section moves onto a flat cap of the mesh (:func:`_fit_loft_caps`) whose
#: normal is within this (degrees) of the loft's axis there.
LOFT_CAP_DEG = 15.0


def _facing(body) -> float:
    """+1 when the body's face normals point out of it (its signed volume is positive), -1
    when they point in."""
    tri = np.asarray(body.v, dtype=float)[np.asarray(body.f)]
    vol = float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum())
    return 1.0 if vol > 0 else -1.0


def _fit_loft_caps(feat: dict, body) -> None:
    """A loft's first and last sections moved onto the mesh's flat end faces, in place.

    A loft set's sections lie square to its path (a wing's, tilted with its sweep: 2.6
    degrees) and stop short of the part's ends, so the loft is grown straight there and its
    end section is the set's, a millimetre inside and tilted. Where the mesh has a flat cap
    beyond an end section (facets facing out along the loft's axis within
    :data:`LOFT_CAP_DEG`, at one offset, within the section's reach and up to a quarter of the
    loft's length beyond it, their area at least 30 % of the section's), that section is the
    cap's: its plane the facets' (area-weighted normal and centre), its loop the mesh's slice
    just inside it (a thousandth of the part's size), resampled to as many points as the
    section had (from its sharpest point for a section with a corner), turning the same way
    and started where it matches the section it replaces. A loft through such caps is the
    designer's (a wing lofted from its root face to its tip face)."""
    from freecad_pcs.engine import profiles as pf
    from freecad_pcs.engine.setcands import _plane as plane_frame
    from freecad_pcs.engine.setcands import _sharpest, matched_shift

    secs = [feat] + list(feat.get("sections") or [])
    if len(secs) < 2 or any(len(sc.get("loops") or []) != 1 for sc in secs):
        return
    if any(sc["loops"][0].get("smooth") not in (True, "corner") for sc in secs):
        return
    frames = [plane_frame(sc) for sc in secs]
    qs = [np.asarray(sc["loops"][0]["points2d"], dtype=float) for sc in secs]
    cents = [o + q.mean(axis=0) @ np.stack([x, y]) for (o, x, y, _), q in zip(frames, qs)]
    axis = cents[-1] - cents[0]
    length = float(np.linalg.norm(axis))
    if not length > 0:
        return
    axis = axis / length
    fn, fc, fa = (np.asarray(a, dtype=float) for a in (body.fn, body.fc, body.fa))
    facing = _facing(body)
    size = float(np.linalg.norm(np.ptp(np.asarray(body.v), axis=0)))
    for end in (0, len(secs) - 1):
        out = -axis if end == 0 else axis
        (o, x, _, n), q = frames[end], qs[end]
        c = cents[end]
        reach = 1.2 * 0.5 * float(np.ptp(q, axis=0).max())
        rel = fc - c
        ahead = rel @ out
        lateral = np.linalg.norm(rel - np.outer(ahead, out), axis=1)
        cand = ((facing * (fn @ out) >= np.cos(np.radians(LOFT_CAP_DEG)))
                & (ahead >= -1e-3 * size) & (ahead <= 0.25 * length) & (lateral <= reach))
        if not cand.any():
            continue
        # the flat cap: the candidates in one plane (their mean normal, at the area-weighted
        # median offset along it; the cap may lean from the axis, so not the offset along it)
        i = np.flatnonzero(cand)
        nref = (facing * fn[i] * fa[i][:, None]).sum(axis=0)
        nref = nref / np.linalg.norm(nref)
        off = fc[i] @ nref
        mid = _weighted_median(off, fa[i])
        cap = i[(np.abs(off - mid) <= 1e-3 * size)
                & (facing * (fn[i] @ nref) >= np.cos(np.radians(1.0)))]
        area = float(fa[cap].sum())
        if area < 0.3 * abs(loop_area(q)):
            continue
        cn = (facing * fn[cap] * fa[cap][:, None]).sum(axis=0)
        cn = cn / np.linalg.norm(cn)
        cp = (fc[cap] * fa[cap][:, None]).sum(axis=0) / area
        if float(cn @ out) < np.cos(np.radians(LOFT_CAP_DEG)):
            continue
        nn = cn if cn @ n > 0 else -cn
        x2 = x - (x @ nn) * nn
        if not np.linalg.norm(x2) > 1e-9:
            continue
        x2 = x2 / np.linalg.norm(x2)
        y2 = np.cross(nn, x2)
        origin = o + ((cp - o) @ nn) * nn  # the section's origin moved onto the cap's plane
        loops3, _ = body.slicer.loops(cp - 1e-3 * size * cn, cn)
        best = None
        for lp in loops3:
            uv = np.stack([(lp - origin) @ x2, (lp - origin) @ y2], axis=1)
            if len(uv) < 4:
                continue
            dist = float(np.linalg.norm(uv.mean(axis=0) - (c - origin) @ np.stack([x2, y2]).T))
            if best is None or dist < best[0]:
                best = (dist, uv)
        if best is None or best[0] > 0.5 * reach:
            continue
        uv = best[1]
        if np.sign(loop_area(uv)) != np.sign(loop_area(q)):
            uv = uv[::-1]
        if secs[end]["loops"][0].get("smooth") == "corner":
            # resampled from its sharpest point (the B-spline's corner there)
            uv = np.roll(uv, -_sharpest(uv)[0], axis=0)
        r = pf.resample_closed(uv, len(q))
        # started where it matches the section it replaces (an ellipse's two ends are as
        # sharp: starting at the other one twisted the loft inside out)
        r = np.roll(r, -matched_shift(q, r), axis=0)
        if abs(loop_area(r)) < 0.5 * abs(loop_area(q)) or abs(loop_area(r)) > 2 * abs(
                loop_area(q)) or self_intersects(r):
            continue
        sc = secs[end]
        sc["plane"] = {"origin": origin.tolist(), "normal": nn.tolist(), "xdir": x2.tolist()}
        sc["loops"][0]["points2d"] = r.tolist()


#: A revolve's angle (degrees) snaps to a round value within this (see snap_features).
ANGLE_SNAP_DEG = 1e-3

#: A revolved circle's refit to the mesh vertices: the vertices within this share of its
#: radius of the circle (in the half-plane of distance from the axis and height along it).
TORUS_BAND = 0.15


def _fit_revolved_circle(feat: dict, body) -> None:
    """A revolved circle (an elbow, a ring) and its axis fitted again to the mesh's vertices,
    in place.

    The set's profile is a section's circle, through points on the tessellation's facets: the
    chords of a bend sit inside its surface (an elbow's 8 mm tube came back 7.96, 0.5 % small),
    and its axis is the sections' (a few hundredths of a degree off). A CAD export's vertices
    lie on the torus itself. The vertices near the tube (within :data:`TORUS_BAND` of its
    radius, at their distance from the axis and height along it) are fitted with a torus by
    least squares: axis (point and direction), the circle's distance from it and height
    along it, its radius. An axis within :data:`AXIS_SNAP_DEG` of a world axis is that axis
    (then fitted again about it), and so is the sketch's x direction then. The fit replaces the
    section's when the circle moves by little (3 % of its radius) and fits the vertices better
    than the section's points fit it (its RMS is the fit error, the design-intent snap's
    uncertainty)."""
    from scipy.optimize import least_squares

    from freecad_pcs.engine.setcands import _plane as plane_frame

    loops = feat.get("loops") or []
    prim = (loops[0].get("primitive") or {}) if len(loops) == 1 else {}
    if prim.get("type") != "circle" or float(prim["center2d"][0]) <= 0:
        return
    pl = feat["plane"]
    o, x, y, n = plane_frame(feat)
    c0, r0 = np.asarray(prim["center2d"], dtype=float), float(prim["radius"])
    d = np.asarray(body.v, dtype=float) - o
    h = d @ y
    rho = np.linalg.norm(d - h[:, None] * y, axis=1)
    near = np.abs(np.hypot(rho - c0[0], h - c0[1]) - r0) <= TORUS_BAND * r0
    angle = float(feat.get("angle", 360.0))
    if angle < 360.0:
        # only the sector the revolve sweeps (5 degrees either side): what it joins (a mug's
        # wall at the handle's ends) must not pull the axis
        th0 = np.degrees(np.arctan2(d @ np.cross(y, x), d @ x)) % 360.0
        near &= (th0 <= angle + 5.0) | (th0 >= 355.0)
    if int(near.sum()) < 12:
        return
    p = d[near]

    def unpack(q, axis):
        a = q[0] * x + q[1] * n
        if axis is None:
            axis = y + q[5] * x + q[6] * n
            axis = axis / np.linalg.norm(axis)
        return a, axis

    def residuals(q, axis=None):
        a, ax = unpack(q, axis)
        e = p - a
        hh = e @ ax
        rr = np.linalg.norm(e - hh[:, None] * ax, axis=1)
        return np.hypot(rr - q[2], hh - q[3]) - q[4]

    try:
        sol = least_squares(residuals, [0.0, 0.0, c0[0], c0[1], r0, 0.0, 0.0], method="lm")
        q = sol.x
        a, ax = unpack(q, None)
        snapped = _canonical_sign(ax)
        aligned = bool(np.max(np.abs(snapped)) == 1.0)
        if aligned:
            ax = snapped if snapped @ y > 0 else -snapped
            sol = least_squares(residuals, q[:5], method="lm", args=(ax,))
            q = sol.x
            a, _ = unpack(q, ax)
    except (ValueError, np.linalg.LinAlgError):
        return
    rms = float(np.sqrt(np.mean(sol.fun ** 2)))
    big_r, z0, r = float(q[2]), float(q[3]), abs(float(q[4]))
    fit_error = prim.get("fit_error")
    if not (all(np.isfinite([big_r, z0, r, rms])) and np.all(np.isfinite(a))
            and np.all(np.isfinite(ax))):
        return
    if (abs(r - r0) > 0.03 * r0 or np.hypot(big_r - c0[0], z0 - c0[1]) > 0.03 * r0
            or float(ax @ y) < np.cos(np.radians(2.0)) or float(np.linalg.norm(a)) > r0
            or (fit_error is not None and not rms < float(fit_error))):
        return
    x1 = x - (x @ ax) * ax
    x1 /= np.linalg.norm(x1)
    if aligned:
        x2 = _canonical_sign(x1)
        if np.max(np.abs(x2)) == 1.0 and abs(float(x2 @ ax)) < 1e-12:
            x1 = x2 if x2 @ x1 > 0 else -x2
    sweep = angle
    if angle < 360.0:
        # the sweep from the same vertices: their angles about the axis from the sketch plane
        # (turning towards axis x xdir, as the builder's Revolution does) span it; the fit is
        # taken only when the profile's plane is at the start within 0.05 degrees and the
        # sweep within half a degree of the set's (else the start face would turn off the
        # mesh's cap, with nothing left to correct it)
        e = p - a
        th = np.sort(np.arctan2(e @ np.cross(ax, x1), e @ x1))
        gaps = np.diff(np.concatenate([th, th[:1] + 2 * np.pi]))
        k = int(np.argmax(gaps))
        lo, hi = th[(k + 1) % len(th)], th[k]
        sweep = float(np.degrees((hi - lo) % (2 * np.pi)))
        if abs(sweep - angle) > 0.5 or abs(lo) > np.radians(0.05):
            return
    normal = np.cross(x1, ax)
    if not (np.all(np.isfinite(x1)) and np.all(np.isfinite(normal))):
        return
    pl["origin"] = (o + a).tolist()
    pl["xdir"] = x1.tolist()
    pl["normal"] = normal.tolist()
    feat["angle"] = sweep
    prim["center2d"] = [big_r, z0]
    prim["radius"] = r
    prim["fit_error"] = rms
    t = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    loops[0]["points2d"] = np.column_stack([big_r + r * np.cos(t), z0 + r * np.sin(t)]).tolist()


#: A revolve profile's line is fitted again to the vertices of the facets along it: those
#: whose centres lie within this many grid cells of it (at their distance from the axis and
#: height along it) and whose normals turn less than :data:`REVOLVE_LINE_DEG` from its normal.
REVOLVE_LINE_BAND = 1.5
REVOLVE_LINE_DEG = 20.0
#: ... and a line drawn (or fitted) within this (degrees) of the sketch's u or v axis keeps to
#: that axis; one within four times this too, when the axis fits its vertices about as well.
REVOLVE_AXIS_DEG = 0.5


def _weighted_median(x, w) -> float:
    i = np.argsort(x)
    cw = np.cumsum(w[i])
    return float(x[i][min(int(np.searchsorted(cw, 0.5 * cw[-1])), len(x) - 1)])


def _weighted_line(q, w):
    """``(centre, unit direction)`` of the weighted total-least-squares line through ``q``."""
    c = (q * w[:, None]).sum(axis=0) / w.sum()
    e = (q - c) * np.sqrt(w)[:, None]
    _, _, vt = np.linalg.svd(e, full_matrices=False)
    return c, vt[0]


def _fit_revolved_lines(feat: dict, body) -> None:
    """A full revolve's straight profile edges (a shaft's steps, a flange's bore, a cup's
    cone) fitted again to the mesh's vertices, in place; the corners are where the fitted
    lines meet.

    The profile comes from the occupancy grid and the slices through the facets: the chords
    of a turned surface sit inside it (a flange's 28 mm bore came back 27.82, a 110 mm rim
    109.65), and a cone's edge comes as a few lines with kinks. A CAD export's vertices lie on
    the surface itself. For each line of the profile the facets along it (centre within
    :data:`REVOLVE_LINE_BAND` grid cells, normal within :data:`REVOLVE_LINE_DEG` of the line's
    and facing the line's side: out of the material, into the void for a Groove) give their
    vertices as (distance from the axis, height along it), each weighted by a third of the
    area of its facets; a line within :data:`REVOLVE_AXIS_DEG` of the sketch's u or v axis
    takes that direction and the vertices' weighted median offset (within four times that,
    when the axis fits about as well as a free line), any other is fitted by weighted total
    least squares (weights clipped, trimmed once). A fit is taken when it moves the line by
    at most the band and half the facets' area lies within a tenth of the band of it (one
    surface, not two). Consecutive lines that come out as one line (a cone's pieces) become
    one. Only lines between two lines are refitted (an arc's ends stay); nearly parallel
    neighbours keep their drawn corner, moved onto the refitted line. The profile is kept as
    it was when a corner moves by more than twice the band, an edge vanishes or runs the other
    way, the outline crosses itself or its area changes sign. The primitive's ``fit_error``
    becomes the vertices' RMS distance to their lines when every line along facets was
    refitted (what the design-intent snap then trusts)."""
    from freecad_pcs.engine.setcands import _plane as plane_frame

    if feat.get("type") != "revolve" or float(feat.get("angle", 360.0)) < 360.0:
        return
    o, x, y, n = plane_frame(feat)
    band = REVOLVE_LINE_BAND * float(np.max(body.grid.step))
    d = np.asarray(body.fc, dtype=float) - o
    hc = d @ y
    rad = d - hc[:, None] * y
    rc = np.linalg.norm(rad, axis=1)
    rdir = rad / np.maximum(rc, 1e-300)[:, None]
    fn = np.asarray(body.fn, dtype=float)
    nr, nh = (fn * rdir).sum(axis=1), fn @ y
    dv = np.asarray(body.v, dtype=float) - o
    hv = dv @ y
    rv = np.linalg.norm(dv - hv[:, None] * y, axis=1)
    faces = np.asarray(body.f)
    fa = np.asarray(body.fa, dtype=float)
    cos_tol = np.cos(np.radians(REVOLVE_LINE_DEG))
    sin_axis = np.sin(np.radians(REVOLVE_AXIS_DEG))
    sin_axis_loose = np.sin(np.radians(4 * REVOLVE_AXIS_DEG))
    # the facets' normals face out of the solid when the mesh's signed volume is positive:
    # then a line takes only the facets facing its own side (a thin wall's other face, a
    # band away, faces the other way)
    facing = _facing(body)
    if feat.get("role") == "cut":
        facing = -facing  # a Groove's profile is the void: its edges face into it

    def med_res(q, w, line):
        c, tt = line
        return _weighted_median(np.abs((q - c) @ np.array([-tt[1], tt[0]])), w)

    def fit(q, w, t):
        """``(centre, direction)`` of the line through ``q`` (weights ``w``: the vertices'
        facet areas) near direction ``t``, or None: along the sketch's u or v axis when it is
        drawn within :data:`REVOLVE_AXIS_DEG` of it or its own fit is, or the axis fits the
        vertices as well as a free line does (a scan's noise tilts the free one). The offset
        along an axis is the area-weighted median; the free line's weights are clipped at
        three times their median (a disc's centre vertex holds a third of its fan's area and
        would tilt the line through its own noise)."""
        wc = np.minimum(w, 3.0 * float(np.median(w)))
        along = None
        if min(abs(t[0]), abs(t[1])) <= sin_axis_loose:
            k = int(np.argmax(np.abs(t)))  # the coordinate the line runs along
            tt = np.zeros(2)
            tt[k] = np.sign(t[k])
            c = np.zeros(2)
            c[1 - k] = _weighted_median(q[:, 1 - k], w)
            c[k] = float(np.average(q[:, k], weights=w))
            along = (c, tt)
            if min(abs(t[0]), abs(t[1])) <= sin_axis:
                return along
        c, tt = _weighted_line(q, wc)
        keep = np.abs((q - c) @ np.array([-tt[1], tt[0]])) <= 0.25 * band
        if keep.sum() >= 3 and wc[keep].sum() > 0:
            c, tt = _weighted_line(q[keep], wc[keep])
        tt = tt if tt @ t >= 0 else -tt
        if not np.all(np.isfinite(c)):
            return along
        if along is not None and (min(abs(tt[0]), abs(tt[1])) <= sin_axis
                                  or med_res(q, wc, along) <= 1.25 * med_res(q, wc, (c, tt))):
            return along
        if float(tt @ t) < cos_tol:
            return along
        return c, tt

    def on_line(q, w, line):
        c, tt = line
        r = (q - c) @ np.array([-tt[1], tt[0]])
        return r, _weighted_median(np.abs(r), w) <= 0.1 * band

    for lp in feat.get("loops") or []:
        prim = lp.get("primitive") or {}
        segs = prim.get("segments") or []
        if prim.get("type") != "polygon" or len(segs) < 3:
            continue
        m = len(segs)
        ccw = 1.0 if loop_area(np.array([sg["start"] for sg in segs], dtype=float)) > 0 else -1.0
        # per segment: its line (point, direction), refitted or as drawn, and the vertices
        # that refitted it; None for an arc
        lines, data = [], []
        tried = set()  # lines with facets along them (the axis has none)
        for i, sg in enumerate(segs):
            lines.append(None)
            data.append(None)
            if sg.get("type") != "line":
                continue
            a = np.asarray(sg["start"], dtype=float)
            e = np.asarray(sg["end"], dtype=float)
            L = float(np.linalg.norm(e - a))
            if not L > 0:
                continue
            t = (e - a) / L
            lines[i] = (a, t)
            if segs[i - 1].get("type") != "line" or segs[(i + 1) % m].get("type") != "line":
                continue
            nu = np.array([-t[1], t[0]])
            s_ = (rc - a[0]) * t[0] + (hc - a[1]) * t[1]
            off = (rc - a[0]) * nu[0] + (hc - a[1]) * nu[1]
            sel = ((np.abs(off) <= band) & (s_ >= -band) & (s_ <= L + band)
                   & (-facing * ccw * (nr * nu[0] + nh * nu[1]) >= cos_tol))
            fi = np.flatnonzero(sel)
            if len(fi) < 2:
                continue
            tried.add(i)
            # the facets' vertices, each weighted by a third of its facet's area (a long
            # facet of a cylinder outweighs a groove's few beside it)
            vi, inv = np.unique(faces[fi].ravel(), return_inverse=True)
            w = np.bincount(inv.ravel(), weights=np.repeat(fa[fi] / 3.0, 3), minlength=len(vi))
            q = np.column_stack([rv[vi], hv[vi]])
            if not w.sum() > 0:
                continue
            line = fit(q, w, t)
            if line is None or abs(float((line[0] - a) @ nu)) > band:
                continue
            _, ok = on_line(q, w, line)
            if ok:
                lines[i] = line
                data[i] = (q, w)
        if not any(dt is not None for dt in data):
            continue
        # consecutive refitted lines that are one line (a cone drawn as a few) become one
        groups = [[i] for i in range(m)]
        merged = True
        while merged and len(groups) > 3:
            merged = False
            for gi in range(len(groups)):
                g, h = groups[gi], groups[(gi + 1) % len(groups)]
                if g is h or data[g[0]] is None or data[h[0]] is None:
                    continue
                t1, t2 = lines[g[0]][1], lines[h[0]][1]
                if float(t1 @ t2) < np.cos(np.radians(1.0)):
                    continue
                q = np.concatenate([data[g[0]][0], data[h[0]][0]])
                w = np.concatenate([data[g[0]][1], data[h[0]][1]])
                line = fit(q, w, t1)
                if line is None:
                    continue
                _, ok = on_line(q, w, line)
                if not ok:
                    continue
                g += h
                for j in g:
                    lines[j], data[j] = line, (q, w)
                groups.pop((gi + 1) % len(groups))
                merged = True
                break
        starts = [g[0] for g in groups]
        corners, ok = [], True
        for gi, g in enumerate(groups):
            old = np.asarray(segs[g[0]]["start"], dtype=float)
            la, lb = lines[groups[gi - 1][-1]], lines[g[0]]
            if la is None or lb is None or segs[g[0]].get("type") != "line" \
                    or segs[groups[gi - 1][-1]].get("type") != "line":
                corners.append(old)
                continue
            (p1, d1), (p2, d2) = la, lb
            det = -d1[0] * d2[1] + d1[1] * d2[0]
            if abs(det) < np.sin(np.radians(2.0)):
                # (nearly) one line: a piece that was not refitted beside one that was meets
                # it far away; the corner stays where it was drawn, moved onto the refitted one
                ref = lb if data[g[0]] is not None else la
                corners.append(ref[0] + ((old - ref[0]) @ ref[1]) * ref[1])
            else:
                rhs = p2 - p1
                u = (-rhs[0] * d2[1] + rhs[1] * d2[0]) / det
                corners.append(p1 + u * d1)
            if not (np.all(np.isfinite(corners[-1]))
                    and np.linalg.norm(corners[-1] - old) <= 2 * band):
                ok = False
                break
        if not ok:
            continue
        pts = np.array(corners)
        old_pts = np.array([segs[i]["start"] for i in starts], dtype=float)
        all_pts = np.array([sg["start"] for sg in segs], dtype=float)
        if (loop_area(pts) * loop_area(all_pts) <= 0
                or np.min(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1))
                <= 1e-6 * float(np.ptp(all_pts, axis=0).max())):
            continue
        # every line still runs the way it was drawn, and the outline does not cross itself
        flipped = False
        for gi, g in enumerate(groups):
            if segs[g[0]].get("type") != "line":
                continue
            drawn = (np.asarray(segs[g[-1]]["end"], dtype=float)
                     - np.asarray(segs[g[0]]["start"], dtype=float))
            if float((pts[(gi + 1) % len(groups)] - pts[gi]) @ drawn) <= 0:
                flipped = True
        if flipped or (all(segs[g[0]].get("type") == "line" for g in groups)
                       and self_intersects(pts)):
            continue
        # a corner on the axis stays on it (the profile of a solid of revolution)
        pts[np.abs(old_pts[:, 0]) <= 1e-12, 0] = 0.0
        new = []
        for gi, g in enumerate(groups):
            sg = dict(segs[g[0]])
            if len(g) > 1:  # one line for the group: its last piece's join with the next
                sg["tangent"] = segs[g[-1]].get("tangent", False)
            if sg.get("type") == "line":
                sg["start"] = pts[gi].tolist()
                sg["end"] = pts[(gi + 1) % len(groups)].tolist()
            new.append(sg)
        # an arc between two groups keeps its own ends (its neighbours were not refitted)
        prim["segments"] = new
        if prim.get("name") == "rectangle":
            _rectangle_sizes(prim, pts)
        resid = []
        for g in groups:
            if data[g[0]] is not None:
                r, _ = on_line(*data[g[0]], lines[g[0]])
                resid.append(r[np.abs(r) <= 0.25 * band])
        resid = np.concatenate(resid) if resid else np.zeros(0)
        every = all(data[g[0]] is not None for g in groups
                    if segs[g[0]].get("type") == "line" and any(j in tried for j in g))
        if len(resid) and every:
            # only when every line along facets is the vertices' (a line left as drawn keeps
            # the loop's own uncertainty for the snap; the axis has no facets)
            prim["fit_error"] = float(np.sqrt(np.mean(resid ** 2)))
        if all(sg.get("type") == "line" for sg in new):
            lp["points2d"] = pts.tolist()


#: A helical profile becomes the circle fitted to the wire's vertices when their RMS is below
#: this share of its radius (a CAD export's, on the coil's surface) and below the profile's.
HELIX_CIRCLE_RMS = 0.01


def _fit_helix_circle(feat: dict, body) -> None:
    """A coil's profile as the circle of its wire, fitted to the mesh's vertices, in place.

    A helix set's profile is its sections' mean, whose points wobble (a FreeCAD-made spring's:
    3 % of the wire's radius, 40 lines in the sketch). Unwound along the helix (each vertex's
    height less the pitch times its turn about the axis, modulo the pitch, beside the profile),
    the vertices of a wire swept along it lie on its profile. The vertices within half the
    profile's size of its centre are fitted with a circle (``fit_circle_2d``) in the half-plane
    of distance from the axis and unwound height; when that fits them within
    :data:`HELIX_CIRCLE_RMS` of its radius, and better than the profile fits its own points,
    the loop is that circle (the builder draws a circle with its Radius and centre). A wire
    swept square to the helix is an ellipse in that half-plane, longer along the axis by
    1 / cos of the lead angle: when an ellipse along the axes fits the vertices better, within
    that ratio, the circle's radius is its extent from the axis, the wire's."""
    from freecad_pcs.engine.profiles import fit_circle_2d
    from freecad_pcs.engine.setcands import _plane as plane_frame

    loops = feat.get("loops") or []
    if len(loops) != 1 or len(loops[0].get("points2d") or []) < 8:
        return
    q = np.asarray(loops[0]["points2d"], dtype=float)
    c_prof, r_prof, rms_prof = fit_circle_2d(q)
    if not (np.isfinite(r_prof) and c_prof[0] > 0):
        return
    o, x, y, _ = plane_frame(feat)
    w = np.cross(y, x)
    pitch = float(feat["pitch"])
    d = np.asarray(body.v, dtype=float) - o
    h = d @ y
    rho = np.hypot(d @ x, d @ w)
    theta = np.arctan2(d @ w, d @ x)
    reach = 0.5 * float(np.ptp(q, axis=0).max())
    best = None
    for sense in (1.0, -1.0):  # the hand: the one the wire's vertices lie on
        hu = h - sense * pitch * theta / (2 * np.pi)
        hu = c_prof[1] + (hu - c_prof[1] + 0.5 * pitch) % pitch - 0.5 * pitch
        near = np.hypot(rho - c_prof[0], hu - c_prof[1]) <= 1.5 * reach
        if int(near.sum()) < 12:
            continue
        pts = np.column_stack([rho[near], hu[near]])
        c, r, rms = fit_circle_2d(pts)
        if np.isfinite(rms) and (best is None or rms < best[2]):
            best = (c, r, rms, pts)
    if best is None:
        return
    c, r, rms, pts = best
    if not (rms <= HELIX_CIRCLE_RMS * r and rms < rms_prof
            and abs(r - r_prof) <= 0.1 * r_prof and np.linalg.norm(c - c_prof) <= 0.1 * r_prof):
        return
    # a wire swept square to the helix (a spring made so) is, in the axial plane, an ellipse
    # longer along the axis by 1 / cos of the helix's lead angle; its extent from the axis is
    # the wire's radius (the circle fitted to it is between the two: 3.005 for a 3 mm wire)
    e = pts - c
    A = e ** 2
    try:
        (ia, ib), *_ = np.linalg.lstsq(A, np.ones(len(e)), rcond=None)
    except np.linalg.LinAlgError:
        ia = ib = -1.0
    if ia > 0 and ib > 0:
        a, b = 1.0 / np.sqrt(ia), 1.0 / np.sqrt(ib)
        lead = np.hypot(1.0, pitch / (2 * np.pi * max(float(c[0]), 1e-300)))
        res_e = np.sqrt((e[:, 0] / a) ** 2 + (e[:, 1] / b) ** 2) - 1.0
        rms_e = float(np.sqrt(np.mean(res_e ** 2))) * a
        if (rms_e < rms and a <= r <= b and b / a <= lead * (1 + 1e-3)
                and np.isfinite(a) and np.isfinite(b)):
            r, rms = float(a), rms_e
    t = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    loops[0]["points2d"] = np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)]).tolist()
    loops[0]["primitive"] = {"type": "circle", "center2d": [float(c[0]), float(c[1])],
                             "radius": float(r), "fit_error": float(rms)}


def _fit_pipe_path(feat: dict, body, fit: dict | bool | None = None) -> None:
    """A planar pipe path as lines and arcs fitted to the mesh (:func:`pathfit.refine_path`;
    ``fit``: the one the candidate's tube was made along, :func:`setcands._fitted`; False:
    that one was tried and agreed less, so the path stays; None: fitted here), in
    place: ``feat["path_sketch"]`` (the chain and its plane, for the path's sketch), the
    path along that chain, the profile's origin on its start, and a circular profile's
    radius the tube's fitted one (when within 2 % of it). Left as it is when the path is 3D,
    straight, or no chain fits the mesh."""
    from freecad_pcs.engine.pathfit import refine_path

    loop = feat["loops"][0] if feat["loops"] else None
    if loop is None:
        return
    prim = loop.get("primitive") or {}
    pts = np.asarray(loop["points2d"], dtype=float)
    r0 = float(prim["radius"]) if prim.get("type") == "circle" else \
        0.5 * float(np.ptp(pts, axis=0).max())
    if fit is False:
        return  # the candidate's tube along the fitted path agreed less: the centroids' path
    if fit is None:
        try:
            fit = refine_path(feat["path"], r0, body.v, body.fn, body.fc, body.fa)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            fit = None
    if fit is None:
        return
    feat["path"] = copy.deepcopy(fit["path"])
    feat["plane"]["origin"] = list(fit["path"][0])
    feat["path_sketch"] = {k: copy.deepcopy(fit[k]) for k in (
        "plane", "segments", "points2d", "sigma", "radius", "caps", "vertices")}
    if prim.get("type") == "circle" and abs(fit["radius"] - r0) <= 0.02 * r0:
        # the tube's radius from its vertices, the circle on the path
        c = np.asarray(prim["center2d"], dtype=float)
        prim["radius"] = float(fit["radius"])
        prim["fit_error"] = float(fit["sigma"])
        prim["center2d"] = [0.0, 0.0]
        loop["points2d"] = (pts - c).tolist()


def _smooth_loop(q, corner: bool = False) -> dict:
    """A closed loop drawn as one interpolated B-spline through its points (from its first
    point round to it again, a sharp corner there, when ``corner``)."""
    return {"points2d": np.asarray(q, dtype=float).tolist(), "primitive": None,
            "smooth": "corner" if corner else True}


def _designer_loops(qs_in, size, free_tol, memo) -> list[dict]:
    """``{"points2d", "primitive"}`` per loop: lines, arcs and circles where the loop is
    made of them (:func:`segment_loop`), else a fitted primitive of the (thinned) points."""
    loops = []
    for q in qs_in:
        key = _loop_key(q, size, free_tol)
        if memo is not None and key in memo:
            loops.append(copy.deepcopy(memo[key]))
            continue
        loops.append(_designer_loop(q, size, free_tol))
        if memo is not None:
            memo[key] = copy.deepcopy(loops[-1])
    return loops


def _loop_key(q, size, free_tol) -> tuple:
    q = np.asarray(q)
    return (q.shape, q.tobytes(), size, free_tol)


def _designer_loop(q, size, free_tol) -> dict:
    """One loop of :func:`_designer_loops` (no memo)."""
    from freecad_pcs.engine.profiles import fit_primitive
    from freecad_pcs.engine.segment import segment_loop

    q = np.asarray(q)
    qs = simplify_loop(q, 2e-4 * size)
    prim = None
    try:
        # lines, arcs and circles from the raw slice loop (its exact CAD vertices)
        prim = segment_loop(q)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError):
        prim = None
    loose = prim is None and free_tol > 2e-4 * size
    if loose:
        # no chain within the loop's own noise (a scan's outline wobbles more than its
        # point-to-point noise says): lines and arcs within what the thinning below accepts
        try:
            prim = segment_loop(q, tol=free_tol, dense_only=True)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            prim = None
    if loose:
        # the points thinned as well (what the builder draws if the chain will not solve)
        thin = simplify_loop(q, free_tol)
        # thinning may cut across a narrow neck: keep the finer loop then
        if not self_intersects(thin) or self_intersects(qs):
            qs = thin
    if prim is None:
        try:
            prim = fit_primitive(qs, closed=True)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            prim = None
    return {"points2d": qs.tolist(), "primitive": prim}


def _prefill_loops(seq, cands, dirs, body, params, memo: dict, workers: int) -> None:
    """Segment the selected features' loops (:func:`_designer_loop`) over ``workers``
    processes into ``memo``, before :func:`_designer_form` reads them: the loops are
    independent, and their segmentation was a third of the rocker arm's compose stage. The
    same calls as :func:`_designer_form` makes (a loop it asks for that is not here is
    computed there)."""
    if workers <= 1 or len(body.f) > PARALLEL_MAX_FACES:
        return
    free_tol = params.free_simplify * float(np.min(body.grid.step))
    tasks = {}
    for ci, _, _ in seq:
        c = cands[ci]
        if c.kind == "set":
            if c.sweep["type"] != "loft":
                q = np.asarray(c.sweep["loop2d"], dtype=float)
                size = float(np.ptp(q, axis=0).max())
                tasks.setdefault(_loop_key(q, size, min(free_tol, 0.01 * size)),
                                 (q, size, min(free_tol, 0.01 * size)))
            continue
        size = dirs[c.direction].size
        loops = [np.asarray(q) for q in c.loops2d]
        if c.helix is not None:
            loops += [np.asarray(q) for q in c.helix["loops2d"]]
        for q in loops:
            tasks.setdefault(_loop_key(q, size, free_tol), (q, size, free_tol))
    todo = [(k, t) for k, t in tasks.items() if k not in memo]
    if len(todo) < 2:
        return
    out = fork_map(partial(_loop_job, [t for _, t in todo]), len(todo), workers)
    for (key, _), loop in zip(todo, out):
        memo[key] = loop


def _loop_job(loops, i: int) -> dict:
    return _designer_loop(*loops[i])


def _flip_v(loops: list[dict]) -> list[dict]:
    """LOOPs mirrored v -> -v (the sketch frame of the opposite normal, same xdir)."""
    def fp(p):
        return [float(p[0]), -float(p[1])]

    out = []
    for lp in loops:
        prim = lp.get("primitive")
        if prim is not None:
            prim = dict(prim)
            if prim.get("type") == "circle":
                prim["center2d"] = fp(prim["center2d"])
            elif prim.get("type") == "polygon":
                segs = []
                for sg in prim.get("segments", []):
                    sg = dict(sg)
                    sg["start"], sg["end"] = fp(sg["start"]), fp(sg["end"])
                    if "center" in sg:
                        sg["center"] = fp(sg["center"])
                    if "ccw" in sg:
                        sg["ccw"] = not sg["ccw"]
                    segs.append(sg)
                prim["segments"] = segs
                for key in ("center2d",):
                    if key in prim:
                        prim[key] = fp(prim[key])
                if "angle" in prim and isinstance(prim["angle"], (int, float)):
                    prim["angle"] = -prim["angle"]
        out.append({"points2d": [fp(p) for p in lp["points2d"]], "primitive": prim})
    return out


def _all_axis_lines(prim: dict) -> bool:
    """Every segment a line along the sketch's u or v axis (so snapped corners stay square)."""
    segs = prim.get("segments") or []
    if not segs:
        return False
    for sg in segs:
        if sg.get("type") != "line":
            return False
        d = np.abs(np.asarray(sg["end"], dtype=float) - np.asarray(sg["start"], dtype=float))
        if min(d) > 1e-9 * max(max(d), 1e-300):
            return False
    return True


def _rectangle_sizes(prim: dict, pts) -> None:
    """A rectangle primitive's width, height and centre from its (moved) corners ``pts``, in
    place: each size the extent nearer its old value."""
    ext = np.ptp(pts, axis=0)
    if isinstance(prim.get("width"), (int, float)):
        w_first = abs(prim["width"] - ext[0]) <= abs(prim["width"] - ext[1])
        prim["width"], prim["height"] = ((float(ext[0]), float(ext[1])) if w_first
                                         else (float(ext[1]), float(ext[0])))
    prim["center2d"] = (0.5 * (pts.min(axis=0) + pts.max(axis=0))).tolist()


def _axis_aligned(v) -> bool:
    return bool(np.any(np.abs(np.abs(np.asarray(v, dtype=float)) - 1.0) < 1e-12))


def snap_features(feats: list[dict], size: float, rel_tol: float = 2e-5, _sn=None) -> dict:
    """Snap the features' values to round numbers within their uncertainty (in place).

    Lengths and sketch-plane offsets always; positions (circle centres, the corners of
    all-line outlines, plane offsets) only in sketch frames along world axes, where a round
    coordinate means something. Equal radii are one value first. Uncertainty: ``rel_tol`` x
    the body's size, or a quarter of the primitive's RMS fit error where that is larger (a
    scan). Not more: on a CAD tessellation the fit error is the chords' sag, while the
    vertices lie on the circle (a 0.1 inch rod, r = 2.54 mm in 38 chords, has an RMS of 0.005;
    twice that snapped it to 2.55).
    The unit system (metric or inch) is chosen from all the values first: a pass over a copy
    with a :class:`~freecad_pcs.engine.snap.Recorder` (``_sn``) collects them, extrude lengths
    included as evidence. Returns the :class:`~freecad_pcs.engine.snap.Snapper` summary.
    """
    from freecad_pcs.engine.snap import Recorder, Snapper, snap_value, unify

    base_tol = rel_tol * size
    if _sn is None:
        rec = Recorder(base_tol)
        snap_features(copy.deepcopy(feats), size, rel_tol, rec)
        sn = Snapper(size, base_tol, rec.values, rec.tols)
    else:
        sn = _sn
    circles = [lp["primitive"] for ft in feats for lp in ft["loops"]
               if (lp.get("primitive") or {}).get("type") == "circle"]
    if circles:
        # one tolerance for the merge, from the typical circle (a single loose one must not
        # merge the distinct radii of precise holes)
        tol_c = max(base_tol, 0.25 * float(np.median([float(c.get("fit_error") or 0)
                                                     for c in circles])))
        radii = unify([c["radius"] for c in circles], tol_c)
        for c, r in zip(circles, radii):
            c["radius"] = float(r)
    for ft in feats:
        plane = ft["plane"]
        aligned = _axis_aligned(plane["normal"]) and _axis_aligned(plane["xdir"])
        if ft["type"] == "extrude":
            n = np.asarray(plane["normal"], dtype=float)
            o = np.asarray(plane["origin"], dtype=float)
            t0 = float(o @ n)
            t1 = t0 + float(ft["length"])
            if aligned:
                # the length is what was typed; both ends snap, so it carries their two errors
                sn.note(t1 - t0, 2 * base_tol)
                t0, t1 = sn(t0), sn(t1)
                ft["plane"]["origin"] = (t0 * n).tolist()
                ft["length"] = float(t1 - t0)
            else:
                ft["length"] = sn(float(ft["length"]))
        if ft["type"] == "helix":
            # the pitch as designed (1/4-20: 1.27 mm); the thread's length is its own
            # (to 0.1 % of itself: over ten turns a drift of a hundredth of the pitch, below
            # what the grid resolves; the search steps 0.01 %)
            ft["pitch"] = sn(float(ft["pitch"]), max(base_tol, 1e-3 * float(ft["pitch"])))
            ft["height"] = sn(float(ft["height"]))
        if ft["type"] == "pipe" and ft.get("path_sketch"):
            _snap_pipe_path(ft, sn, base_tol)
        if ft["type"] == "revolve" and float(ft.get("angle", 360.0)) < 360.0:
            # a sweep fitted to a CAD export's vertices (float32: 89.999996); a sweep from the
            # grid is a few hundredths of a degree off and stays as measured
            ft["angle"] = snap_value(float(ft["angle"]), 1.0, ANGLE_SNAP_DEG)
        arc_centres = [np.asarray(sg["center"], dtype=float) for lp in ft["loops"]
                       for sg in (lp.get("primitive") or {}).get("segments", [])
                       if sg.get("type") == "arc"]
        for lp in ft["loops"]:
            prim = lp.get("primitive") or {}
            tol = max(base_tol, 0.25 * float(prim.get("fit_error") or 0))
            if prim.get("type") == "circle":
                prim["radius"] = sn(prim["radius"], tol)
                c = np.asarray(prim["center2d"], dtype=float)
                # a hole concentric with an arc (a lug's end) keeps the arc's centre
                shared = any(np.linalg.norm(c - a) <= 10 * tol for a in arc_centres)
                if aligned and not shared:
                    prim["center2d"] = [sn(x, tol) for x in prim["center2d"]]
                elif (not aligned and ft["type"] in ("revolve", "helix")
                      and prim["center2d"][0] > 0):
                    # its distance from the axis (the sketch's V axis, whatever the plane's
                    # turn about it): a spring's coil radius, an elbow's bend radius
                    prim["center2d"] = [sn(prim["center2d"][0], tol), prim["center2d"][1]]
            elif prim.get("type") == "polygon" and aligned and _all_axis_lines(prim):
                for sg in prim["segments"]:
                    sg["start"] = [sn(x, tol) for x in sg["start"]]
                    sg["end"] = [sn(x, tol) for x in sg["end"]]
                # sizes and centre follow from the snapped corners
                pts = np.array([sg["start"] for sg in prim["segments"]], dtype=float)
                if prim.get("name") == "rectangle":
                    _rectangle_sizes(prim, pts)
    return sn.summary() if _sn is None else {}


def _snap_pipe_path(ft: dict, sn, base_tol: float) -> None:
    """A fitted pipe path's lengths, radii and angles as designed (:func:`segment.snap_path`,
    the uncertainty from the fit's residuals), in place; the path's points follow. The values
    before and after, and whether the snapped chain was kept, go into ``path_sketch``."""
    from freecad_pcs.engine.pathfit import chain_points
    from freecad_pcs.engine.segment import snap_path

    ps = ft["path_sketch"]
    prim, rep = snap_path({"type": "polygon", "segments": ps["segments"]}, ps["points2d"], sn,
                          base_tol, sigma=ps["sigma"])
    ps["snapped"] = not rep["kept"]
    ps["values"] = [[k, float(a), float(b)] for k, a, b in rep["values"]]
    if rep["kept"]:
        return
    ps["segments"] = prim["segments"]
    ft["path"] = chain_points(prim["segments"], ps["plane"], 0.5 * ps["radius"])
    ft["plane"]["origin"] = list(ft["path"][0])


def _shape_word(loops, role: str = "cut") -> str:
    prims = [lp.get("primitive") or {} for lp in loops]
    if prims and all(p.get("type") == "circle" for p in prims):
        if role == "cut":
            return "holes" if len(prims) > 1 else "hole"
        return "bosses" if len(prims) > 1 else "boss"
    names = {p.get("name") for p in prims}
    if names == {"rectangle"}:
        return "rectangle"
    if names == {"slot"}:
        return "slot"
    return "profile"
