"""Segmentation of a closed planar loop into lines, circular arcs and full circles (issue 11).

:func:`segment_loop` turns the loop of a planar mesh slice into the ``primitive`` block of the
MODEL (``docs/result-schema.md``, brief ``model.md``): a ``circle``, or a ``polygon`` of
``line`` / ``arc`` segments forming a closed chain, each segment with a ``tangent`` flag for
its join with the next one, and the chain's ``fit_error``.

Two methods; the exact one wins when it gives a small chain:

* **Vertices (CAD tessellation).** A slice of a CAD mesh has exact vertices: a straight edge is
  one long chord (plus collinear points where the slice crosses triangle diagonals, removed
  first, also float32 ones a hair off the chord), an arc or a circle is a run of chords of
  *equal length* and *equal turning*. Runs of such chords (turning at most
  :data:`MAX_CHORD_TURN_DEG` each; two chords only as a fillet, tangent at an end) whose
  vertices lie on one circle become arcs with their end points at the original vertices (a
  fillet's tangent points); best runs first (chords plus tangent ends), so a fillet's
  chord-line-chord neighbour never steals its chords. Neighbouring arcs (or an odd chord) on one
  circle are merged (a circle tessellated as two edges). The other edges are lines; a loop that
  is one run of at least :data:`MIN_CIRCLE_CHORDS` chords is a circle. Works on the original
  vertices, never resampled, so a 2-chord fillet or an 8-chord hole is recognised exactly.
* **Dense points (scans, or exact loops of too many edges).** The loop (decimated to at most
  400 points, long edges subdivided) is cut into the fewest pieces each fitted by a line or a
  circle within an RMS tolerance: :data:`DENSE_TOL` of the size for exact data, else a
  chi-square bound of the estimated noise (:func:`normal_noise`) for the piece's point count,
  tighter for long pieces. An exact dynamic programme over all cut points (from
  :data:`DP_STARTS` start points), each piece's line / algebraic (Kasa) circle fit in O(1) from
  prefix sums. The carriers are refitted (line SVD, geometric circle), an arc between two lines
  refitted as a fillet tangent to both, points reassigned to their nearest segment and refitted
  while the fit improves, and the carriers joined at their intersections (at the tangent point
  where a line runs smoothly into an arc).

Every tolerance is relative to the loop's size (or given in the loop's units), so a loop scaled
by any factor gives the same segments, scaled. The module imports only numpy.
"""

from __future__ import annotations

import math

import numpy as np

from freecad_pcs.engine.profiles import (
    _circle_circle,
    _line_circle,
    _name_polygon,
    _project_circle,
    _segment_distances,
    fit_circle_2d,
    profile_size,
    resample_closed,
    signed_area,
)

#: Most segments of a chain (a designer's sketch).
MAX_SEGMENTS = 24
#: A chain from exact vertices may have up to this many segments when no shorter chain fits.
MAX_SEGMENTS_EXACT = 40
#: Points closer than this share of the size are one point.
DUPLICATE_TOL = 1e-6
#: A vertex closer than this share of the size to the chord of its neighbours is dropped.
COLLINEAR_TOL = 1e-6
#: A vertex turning by less than this (degrees) is dropped too: float32 meshes far from their
#: origin put slice points a few 1e-9 off a chord, more than COLLINEAR_TOL of a small hole.
COLLINEAR_DEG = 0.1
#: A polygon of lines turning by at most this on average (degrees) may be a sparse scan of a
#: smooth loop (a chamfered rectangle's 45 degree corners are not).
SMOOTH_MEAN_DEG = 30.0
#: Largest turning (degrees) between two chords of one arc (8 chords make a circle).
MAX_CHORD_TURN_DEG = 46.0
#: Fewest chords of a full circle; a closed run of fewer equal chords is a regular polygon.
MIN_CIRCLE_CHORDS = 8
#: Chords of one arc: lengths equal within this share of the longer one.
CHORD_LENGTH_TOL = 0.15
#: Arcs of 2 or 3 chords: chord lengths equal within this share.
SHORT_RUN_LENGTH_TOL = 0.02
#: Arcs of unequal chords (see _grow_arcs): fewest chords unless tangent at both ends.
MIN_GROWN_CHORDS = 4
#: Chords of one arc: turnings equal within this share of the larger one (plus 0.5 degree).
CHORD_TURN_TOL = 0.15
#: Vertex method: largest distance of a run's vertices from its circle, share of the size.
VERTEX_TOL = 1e-4
#: Dense method: RMS tolerance of a piece, share of the size (floor of the noise tolerance).
DENSE_TOL = 1e-3
#: Dense method: a loop noisier than this share of its size gets no noise tolerance.
MAX_NOISE = 0.05
#: Dense method: share of the largest chord distances (corners) left out of the noise estimate.
NOISE_TRIM = 0.1
#: E[x^2 | |x| < z] / sigma^2 for a normal x and z its two-sided (1 - NOISE_TRIM) quantile.
_TRIMMED_SECOND_MOMENT = 0.6230154841346838
#: Dense method: a piece of k points with noise sigma is within RMS
#: ``sigma sqrt(1 + CHI_K sqrt(2 / k))`` (chi-square test at CHI_K standard deviations).
CHI_K = 3.0
#: Dense method: points of the resampled loop (clipped to this range from the input count).
DENSE_POINTS = (120, 400)
#: Dense method: a circle within this RMS (and max) share of its radius, whatever the tolerance.
CIRCLE_RMS_TOL = 0.01
CIRCLE_MAX_TOL = 0.025
#: Dense method: score of one piece, in noise variances of squared error (BIC-like: about
#: 4 parameters times log of 400 points; 8 over-cuts scans, 18-50 give the same figures).
PIECE_PENALTY = 25.0
#: Dense method: dynamic programmes from this many start points (the best is kept).
DP_STARTS = 3
#: Dense method: fewest points of one piece.
MIN_PIECE_POINTS = 5
#: Dense method: a line is fitted to its piece without 1 / LINE_TRIM of the points at each end.
LINE_TRIM = 10
#: Dense method: an arc between two lines meeting it within this angle (degrees) is refitted
#: as a fillet tangent to both, kept when its RMS is within FILLET_RMS times the tolerance.
FILLET_DEG = 90.0
FILLET_RMS = 1.3
#: Dense method: rounds of reassigning points to their nearest segment and refitting.
REFINE_ROUNDS = 3
#: An arc whose radius exceeds this multiple of the size is a line.
MAX_ARC_RADIUS = 20.0
#: Joins within this angle (degrees) are tangent (G1): exact vertices, dense points.
TANGENT_DEG = (1.5, 8.0)


# --------------------------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------------------------


def _cross(a: np.ndarray, b: np.ndarray):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _direction(seg: dict, at_end: bool) -> np.ndarray:
    """Unit direction of travel of a line / arc segment at its start or end point."""
    start, end = np.asarray(seg["start"], float), np.asarray(seg["end"], float)
    if seg["type"] == "line":
        d = end - start
    else:
        rho = (end if at_end else start) - np.asarray(seg["center"], float)
        d = np.array([-rho[1], rho[0]]) * (1.0 if seg["ccw"] else -1.0)
    return d / max(float(np.linalg.norm(d)), 1e-300)


def _join_angle(a: dict, b: dict) -> float:
    """Angle (degrees) between the end direction of ``a`` and the start direction of ``b``."""
    da, db = _direction(a, True), _direction(b, False)
    return math.degrees(math.atan2(abs(float(_cross(da, db))), float(da @ db)))


def _arc(start, end, center, radius: float, ccw: bool) -> dict:
    return {"type": "arc", "start": [float(x) for x in start], "end": [float(x) for x in end],
            "center": [float(x) for x in center], "radius": float(radius), "ccw": bool(ccw)}


def _line(start, end) -> dict:
    return {"type": "line", "start": [float(x) for x in start], "end": [float(x) for x in end]}


def _clean(p: np.ndarray, size: float) -> np.ndarray:
    """Drop repeated points and vertices on the chord of their neighbours (cyclic): closer
    than :data:`COLLINEAR_TOL` of the size to it, or turning by less than
    :data:`COLLINEAR_DEG`; never two neighbours in one pass, so an arc is not eroded."""
    keep = np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1) > DUPLICATE_TOL * size
    p = p[keep] if keep.any() else p[:1]
    while len(p) > 3:
        a, b = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
        ab = b - a
        lab = np.linalg.norm(ab, axis=1)
        dev = np.where(lab > 0, np.abs(_cross(ab, p - a)) / np.maximum(lab, 1e-300),
                       np.linalg.norm(p - a, axis=1))
        # a vertex on the chord between its neighbours (not a spike back along it)
        t = ((p - a) * ab).sum(axis=1) / np.maximum(lab ** 2, 1e-300)
        ea, eb = p - a, b - p
        turn = np.abs(np.arctan2(_cross(ea, eb), (ea * eb).sum(axis=1)))
        flat = (dev <= COLLINEAR_TOL * size) | (turn <= math.radians(COLLINEAR_DEG))
        drop = flat & (t > 0) & (t < 1)
        if not drop.any():
            break
        # never drop two neighbours in one pass
        idx = np.flatnonzero(drop)
        chosen = []
        for i in idx:
            if not chosen or i - chosen[-1] > 1:
                chosen.append(i)
        if len(chosen) > 1 and chosen[0] == 0 and chosen[-1] == len(p) - 1:
            chosen.pop()
        p = np.delete(p, chosen, axis=0)
    return p


def _finish(segments: list, points: np.ndarray, tangent_deg: float) -> dict:
    """Tangent flags, name and fit error of a closed chain."""
    m = len(segments)
    for i, s in enumerate(segments):
        nxt = segments[(i + 1) % m]
        s["tangent"] = bool(_join_angle(s, nxt) <= tangent_deg)
    err = float(np.sqrt(np.mean(_segment_distances(points, segments) ** 2)))
    out = {"type": "polygon", "segments": segments}
    out.update(_name_polygon(segments))
    out["fit_error"] = err
    return out


def _circle(center, radius: float, points: np.ndarray) -> dict:
    res = np.linalg.norm(points - center, axis=1) - radius
    return {"type": "circle", "center2d": [float(x) for x in center], "radius": float(radius),
            "fit_error": float(np.sqrt(np.mean(res ** 2)))}


# --------------------------------------------------------------------------------------------
# method 1: exact vertices (CAD tessellation)
# --------------------------------------------------------------------------------------------


def _chord_links(v: np.ndarray):
    """Edge lengths, turnings and which vertices join two chords of one arc."""
    e = np.roll(v, -1, axis=0) - v  # e[i] = v[i+1] - v[i]
    length = np.linalg.norm(e, axis=1)
    prev = np.roll(e, 1, axis=0)
    turn = np.arctan2(_cross(prev, e), (prev * e).sum(axis=1))  # at vertex i
    lp = np.roll(length, 1)
    equal = np.abs(lp - length) <= CHORD_LENGTH_TOL * np.maximum(lp, length)
    small = (np.abs(turn) > 1e-9) & (np.abs(turn) <= math.radians(MAX_CHORD_TURN_DEG))
    return length, turn, equal & small


def _vertex_piece_bound(turn: np.ndarray) -> int:
    """A lower bound on the pieces :func:`_segment_vertices` can give a loop of these turnings.

    Every arc it makes (a run of links, a merge, a grown run, a whole circle) turns the same
    way, by at most :data:`MAX_CHORD_TURN_DEG`, at each of its inner vertices. So a vertex
    that turns by more, or not at all, ends a piece, and of two neighbouring vertices that
    turn opposite ways one at least does: a run of L such neighbour pairs holds
    ``ceil(L / 2)`` piece ends. A scan's outline turns either way from vertex to vertex, and
    above :data:`MAX_SEGMENTS_EXACT` pieces the vertex method's chain is never taken (the
    rocker arm's loops: 0.1 s each for nothing).
    """
    m = len(turn)
    if m == 0:
        return 0
    can = (turn != 0) & (np.abs(turn) <= math.radians(MAX_CHORD_TURN_DEG))
    sign = np.sign(turn)
    conflict = can & np.roll(can, -1) & (sign != np.roll(sign, -1))  # vertices k and k + 1
    bound = int(np.count_nonzero(~can))
    if conflict.all():
        return bound + m // 2
    c = np.roll(conflict, -(int(np.flatnonzero(~conflict)[0]) + 1)).astype(np.int8)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], c, [0]])))
    runs = edges[1::2] - edges[::2]
    return bound + int(np.sum((runs + 1) // 2))


def _similar_turn(a: float, b: float) -> bool:
    return a * b > 0 and abs(a - b) <= CHORD_TURN_TOL * max(abs(a), abs(b)) + math.radians(0.5)


def _segment_vertices(v: np.ndarray, tol: float, size: float) -> dict | None:
    """Lines and arcs through the exact vertices of a counter-clockwise loop, or None."""
    m = len(v)
    length, turn, link = _chord_links(v)
    if link.all():
        same = all(_similar_turn(turn[i], turn[(i + 1) % m]) for i in range(m))
        if same and m >= MIN_CIRCLE_CHORDS:
            c, r, _ = fit_circle_2d(v)
            if np.isfinite(r) and np.abs(np.linalg.norm(v - c, axis=1) - r).max() <= tol:
                return _circle(c, r, v)
        if same:  # a regular polygon of a few chords: lines
            link = np.zeros(m, dtype=bool)
    if link.all():
        # every vertex joins two equal chords, with changing turning (fillets whose lines are
        # as long as their chords): cut where the turning changes, runs may start at vertex 0
        change = ~np.array([_similar_turn(turn[i - 1], turn[i]) for i in range(m)])
        s0, first = int(np.flatnonzero(change)[0]), 0
    else:
        # vertex 0 is not a link: runs never wrap
        s0, first = int(np.flatnonzero(~link)[0]), 1
    v, turn, link = np.roll(v, -s0, axis=0), np.roll(turn, -s0), np.roll(link, -s0)
    length = np.roll(length, -s0)

    def runs_of(avail):
        """Maximal runs (i, j) of available links i..j with similar turning."""
        out, i = [], first
        while i < m:
            if not avail[i]:
                i += 1
                continue
            j = i
            while j + 1 < m and avail[j + 1] and _similar_turn(turn[j], turn[j + 1]):
                j += 1
            out.append((i, j))
            i = j + 1
        return out

    def tangent_ends(i, j) -> int:
        """Ends of the run of links i..j where the turning is half the arc's (a fillet)."""
        th = float(np.mean(turn[i:j + 1]))
        return sum(abs(turn[k % m] - 0.5 * th) <= 0.1 * abs(th) + math.radians(0.5)
                   for k in (i - 1, j + 1))

    def fit_run(i, j):
        """Circle of the chords from vertex i - 1 to vertex j + 1, or None."""
        a, b = i - 1, j + 1
        pts = v[np.arange(a, b + 1) % m]
        chords = length[np.arange(a, b) % m]
        if b - a <= 3 and np.ptp(chords) > SHORT_RUN_LENGTH_TOL * chords.max():
            return None  # a short arc has chords of one length (tessellation)
        if b - a == 2 and tangent_ends(i, j) == 0:
            return None  # two chords: only as a fillet, tangent at one end at least
        c, r, _ = fit_circle_2d(pts)
        if not (np.isfinite(r) and r < MAX_ARC_RADIUS * size):
            return None
        if np.abs(np.linalg.norm(pts - c, axis=1) - r).max() > tol:
            return None
        return b, c, r, bool(turn[i] > 0)

    # best runs first (chords + tangent ends: a fillet's chord-line-chord neighbour is a
    # worse run); an accepted run owns its chords, so the links at its end vertices are no
    # longer available; a failed run loses an end link
    arcs = {}
    avail = link.copy()
    while True:
        runs = sorted(runs_of(avail), key=lambda ij: -(ij[1] - ij[0] + 2 + tangent_ends(*ij)))
        if not runs:
            break
        i, j = runs[0]
        got = fit_run(i, j)
        if got is None and j > i:
            for i2, j2 in ((i + 1, j), (i, j - 1)):
                got = fit_run(i2, j2)
                if got is not None:
                    i, j = i2, j2
                    break
        if got is None:
            avail[i] = avail[j] = False
            continue
        arcs[(i - 1) % m] = got
        avail[np.arange(i - 1, j + 2) % m] = False
    # pieces (kind, first vertex, chords), then neighbours merged where one circle fits
    pieces = []
    k = m - 1 if (m - 1) in arcs else 0
    stop = k + m
    while k < stop:
        if k % m in arcs:
            n_ch = (arcs[k % m][0] - k) % m or m
            pieces.append(["arc", k, n_ch, arcs[k % m][1:]])
            k += n_ch
        else:
            pieces.append(["line", k, 1, None])
            k += 1
    pieces = _merge_arcs(pieces, v, turn, tol, size)
    pieces = _merge_arcs(_grow_arcs(pieces, v, turn, tol, size), v, turn, tol, size)
    if len(pieces) == 1:
        c, r, _ = pieces[0][3]
        return _circle(c, r, v) if m >= MIN_CIRCLE_CHORDS else None
    segments = []
    for kind, k, n_ch, fit in pieces:
        a, b = v[k % m], v[(k + n_ch) % m]
        segments.append(_line(a, b) if kind == "line" else _arc(a, b, *fit))
    if len(segments) < 2:
        return None
    # the chain shares end points exactly
    for i in range(len(segments)):
        segments[i]["end"] = list(segments[(i + 1) % len(segments)]["start"])
    return {"segments": segments}


def _merge_arcs(pieces: list, v: np.ndarray, turn: np.ndarray, tol: float, size: float):
    """Merge an arc with its neighbour (arc, or a single chord) when all their vertices lie on
    one circle within ``tol`` and turn the same way by at most a chord's turning: a circle
    split in two tessellated edges (a seam), an odd chord at the end of an arc."""
    m = len(v)
    changed = True
    while changed and len(pieces) > 1:
        changed = False
        for i in range(len(pieces)):
            a, b = pieces[i], pieces[(i + 1) % len(pieces)]
            if "arc" not in (a[0], b[0]) or (a[0] == "line" and a[2] > 1) or (
                    b[0] == "line" and b[2] > 1):
                continue
            n_ch = a[2] + b[2]
            if n_ch > m:
                continue
            idx = (a[1] + np.arange(n_ch + 1)) % m
            inner = turn[idx[1:-1]] if n_ch < m else turn[idx[:-1]]
            ccw = bool(np.mean(inner) > 0)
            if not (np.all(inner > 0) if ccw else np.all(inner < 0)):
                continue
            if np.abs(inner).max() > math.radians(MAX_CHORD_TURN_DEG):
                continue
            pts = v[idx[:-1]] if n_ch == m else v[idx]
            c, r, _ = fit_circle_2d(pts)
            if not (np.isfinite(r) and r < MAX_ARC_RADIUS * size):
                continue
            if np.abs(np.linalg.norm(pts - c, axis=1) - r).max() > tol:
                continue
            merged = ["arc", a[1], n_ch, (c, r, ccw)]
            if i + 1 < len(pieces):
                pieces[i:i + 2] = [merged]
            else:  # the last piece with the first
                pieces = [merged] + pieces[1:-1]
            changed = True
            break
    return pieces


def _circumcircle(a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Centre and radius of the circle through three points (radius inf if collinear)."""
    ab, ac = b - a, c - a
    d = 2.0 * float(_cross(ab, ac))
    if d == 0.0:
        return a, math.inf
    sa, sc = float(ab @ ab), float(ac @ ac)
    off = np.array([ac[1] * sa - ab[1] * sc, ab[0] * sc - ac[0] * sa]) / d
    return a + off, float(np.linalg.norm(off))


def _grow_arcs(pieces: list, v: np.ndarray, turn: np.ndarray, tol: float, size: float):
    """Arcs of *unequal* chords: runs of single-chord lines whose vertices lie on one circle
    within ``tol``, turning the same way by at most a chord's turning; at least
    :data:`MIN_GROWN_CHORDS` chords, or 2-3 chords tangent at both ends (a fillet). A loop
    simplified by Douglas-Peucker keeps a subset of the exact vertices, so its arcs are such
    runs."""
    m = len(v)
    max_turn = math.radians(MAX_CHORD_TURN_DEG)

    def chord(pc):
        return pc[0] == "line" and pc[2] == 1

    def tangent_at(c, ccw, k, incoming: bool) -> bool:
        rho = v[k % m] - c
        t = np.array([-rho[1], rho[0]]) * (1.0 if ccw else -1.0)
        e = v[k % m] - v[(k - 1) % m] if incoming else v[(k + 1) % m] - v[k % m]
        ang = math.atan2(abs(float(_cross(t, e))), float(t @ e))
        return math.degrees(ang) <= TANGENT_DEG[0]

    out, i, n_p = [], 0, len(pieces)
    while i < n_p:
        found = None
        if chord(pieces[i]):
            j = i + 1
            while j < n_p and chord(pieces[j]) and j - i + 1 <= m - 1:
                k0, n_ch = pieces[i][1], j - i + 1
                idx = (k0 + np.arange(n_ch + 1)) % m
                inner = turn[idx[1:-1]]
                if not (np.all(inner > 0) or np.all(inner < 0)) or np.abs(inner).max() > max_turn:
                    break
                pts = v[idx]
                c, r = _circumcircle(pts[0], pts[len(pts) // 2], pts[-1])
                if not (r < MAX_ARC_RADIUS * size) or np.abs(
                        np.linalg.norm(pts - c, axis=1) - r).max() > tol:
                    break  # (a quick exact test first: scans stop here at once)
                if len(pts) > 3:
                    c, r, _ = fit_circle_2d(pts)
                    if not (np.isfinite(r) and r < MAX_ARC_RADIUS * size) or np.abs(
                            np.linalg.norm(pts - c, axis=1) - r).max() > tol:
                        break
                ccw = bool(inner[0] > 0)
                if n_ch >= MIN_GROWN_CHORDS or (tangent_at(c, ccw, idx[0], True)
                                                and tangent_at(c, ccw, idx[-1], False)):
                    found = (j, ["arc", k0, n_ch, (c, r, ccw)])
                j += 1
        if found is not None:
            out.append(found[1])
            i = found[0] + 1
        else:
            out.append(pieces[i])
            i += 1
    return out


# --------------------------------------------------------------------------------------------
# method 2: dense points (scans)
# --------------------------------------------------------------------------------------------


def _prefix(q: np.ndarray) -> np.ndarray:
    """Prefix sums of the moments used by the line and circle fits, (len + 1, 10)."""
    x, y = q[:, 0], q[:, 1]
    z = x * x + y * y
    cols = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y, z * x, z * y, z, z * z])
    return np.vstack([np.zeros((1, 10)), np.cumsum(cols, axis=0)])


def _piece_costs(sums: np.ndarray, max_radius: float):
    """RMS of the best line and of the best (algebraic) circle of pieces from moment sums.

    Parameters
    ----------
    sums : (10, ...) float
        Moment sums of each piece (see :func:`_prefix`), moment first.
    max_radius : float

    Returns
    -------
    line_rms, arc_rms : (...) float
        ``inf`` where the fit is degenerate or the radius exceeds ``max_radius``.
    """
    n, sx, sy, sxx, sxy, syy, szx, szy, sz, szz = sums
    with np.errstate(divide="ignore", invalid="ignore"):
        mx, my = sx / n, sy / n
        cxx, cxy, cyy = sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my
        lam = 0.5 * (cxx + cyy - np.sqrt((cxx - cyy) ** 2 + 4 * cxy * cxy))
        line_rms = np.sqrt(np.maximum(lam, 0.0))
        # Kasa: x^2 + y^2 = A x + B y + C in least squares; normal equations by Cramer's rule
        # (symmetric [[sxx, sxy, sx], [sxy, syy, sy], [sx, sy, n]], right side [szx, szy, sz])
        c00, c01, c02 = syy * n - sy * sy, sy * sx - sxy * n, sxy * sy - sx * syy
        c11, c12, c22 = sxx * n - sx * sx, sxy * sx - sxx * sy, sxx * syy - sxy * sxy
        det = sxx * c00 + sxy * c01 + sx * c02
        ok = np.abs(det) > 1e-14 * np.maximum(n, 1.0) ** 3
        inv = 1.0 / np.where(ok, det, 1.0)
        s0 = (c00 * szx + c01 * szy + c02 * sz) * inv
        s1 = (c01 * szx + c11 * szy + c12 * sz) * inv
        s2 = (c02 * szx + c12 * szy + c22 * sz) * inv
        sse = np.maximum(szz - (s0 * szx + s1 * szy + s2 * sz), 0.0)
        a, b = 0.5 * s0, 0.5 * s1
        r2 = s2 + a * a + b * b
        r = np.sqrt(np.maximum(r2, 0.0))
        arc_rms = np.sqrt(sse / n) / (2 * r)
    arc_rms = np.where(ok & (r2 > 0) & (r < max_radius) & np.isfinite(arc_rms), arc_rms, np.inf)
    line_rms = np.where(np.isfinite(line_rms), line_rms, np.inf)
    return line_rms, arc_rms


def _cost_table(pre: np.ndarray, n: int, tol: float, max_radius: float, sigma: float):
    """Which pieces fit, as a line or not, and their squared error, for every piece.

    Piece ``(a, k)`` holds the ``k + 1`` points ``a .. a + k`` (modulo ``n``) of the loop.

    Returns
    -------
    is_line, valid : (n, n + 1) bool
    sse : (n, n + 1) float
        ``count * rms^2`` of the chosen fit (0 where not valid).
    """
    k = np.arange(n + 1)[None, :]
    pre_t = np.ascontiguousarray(pre.T)  # (10, 2n + 2)
    ends = np.lib.stride_tricks.sliding_window_view(pre_t[:, 1:], n + 1, axis=1)[:, :n]
    sums = ends - pre_t[:, :n, None]  # (10, n, n + 1): moments of points a .. a + k
    line_rms, arc_rms = _piece_costs(sums, max_radius)
    tol = np.maximum(tol, _chi_tol(sigma, k + 1))
    is_line = line_rms <= tol
    cost = np.where(is_line, line_rms, arc_rms)
    valid = (cost <= tol) & (k >= MIN_PIECE_POINTS - 1)
    sse = np.where(valid, cost, 0.0) ** 2 * (k + 1)
    return is_line, valid, sse


def _dp_cuts(table, n: int, start: int, unit2: float):
    """Pieces covering the loop from ``start`` round to ``start`` with the least
    ``PIECE_PENALTY * count + squared error / unit2`` (a BIC-like score: a cut must pay for
    itself by a clear drop of the error, in units of the noise variance ``unit2``).

    Returns
    -------
    list of (i, j, kind) or None
        Pieces as point indices ``i < j`` of the loop unrolled from ``start`` (``i, j`` in
        ``0..n``; points ``i..j`` inclusive), ``kind`` ``"line"`` or ``"arc"``.
    score : float (inf when nothing fits)
    """
    is_line, valid, sse = table
    score = np.full(n + 1, np.inf)
    prev = np.full(n + 1, -1)
    score[0] = 0.0
    for j in range(1, n + 1):
        i = np.arange(j)
        a, k = (start + i) % n, j - i
        ok = valid[a, k] & np.isfinite(score[:j])
        if not ok.any():
            continue
        cand = np.flatnonzero(ok)
        total = score[cand] + PIECE_PENALTY + sse[a[cand], k[cand]] / unit2
        best = int(np.argmin(total))
        score[j], prev[j] = total[best], cand[best]
    if not np.isfinite(score[n]):
        return None, math.inf
    pieces, j = [], n
    while j > 0:
        i = int(prev[j])
        pieces.append((i, j, "line" if is_line[(start + i) % n, j - i] else "arc"))
        j = i
    return pieces[::-1], float(score[n])


def _turning(q: np.ndarray, w: int) -> np.ndarray:
    back = q - np.roll(q, w, axis=0)
    fwd = np.roll(q, -w, axis=0) - q
    return np.abs(np.arctan2(_cross(back, fwd), (back * fwd).sum(axis=1)))


def _carrier(kind: str, pts: np.ndarray):
    if kind == "line":
        # the ends of a piece may belong to a neighbouring fillet: fit the middle
        k = len(pts) // LINE_TRIM if len(pts) >= 3 * LINE_TRIM else 0
        core = pts[k:len(pts) - k]
        c = core.mean(axis=0)
        _, _, vt = np.linalg.svd(core - c, full_matrices=False)
        d = vt[0] if vt[0] @ (pts[-1] - pts[0]) >= 0 else -vt[0]
        return ("line", c, d, pts)
    c, r, _ = fit_circle_2d(pts)
    mid = pts[len(pts) // 2]
    ccw = bool(_cross(mid - pts[0], pts[-1] - mid) > 0)
    return ("arc", c, r, pts, ccw)


def _junction(a, b, size: float, tangent_deg: float) -> np.ndarray:
    near = 0.5 * (a[3][-1] + b[3][0])
    x = None
    if a[0] == "line" and b[0] == "line":
        det = float(_cross(a[2], b[2]))
        if abs(det) > 1e-9:
            x = a[1] + float(_cross(b[1] - a[1], b[2])) / det * a[2]
    elif a[0] == "line" or b[0] == "line":
        ln, ar = (a, b) if a[0] == "line" else (b, a)
        foot = ln[1] + ((ar[1] - ln[1]) @ ln[2]) * ln[2]
        dist = float(np.linalg.norm(foot - ar[1]))
        # smooth join: the line meets the circle at (nearly) its tangent point
        # (the line crosses the circle at acos(dist / r) to its tangent)
        if dist >= ar[2] * math.cos(math.radians(tangent_deg)):
            x = _project_circle(foot, ar[1], ar[2]) if dist > 0 else None
        else:
            x = _line_circle(ln[1], ln[2], ar[1], ar[2], near)
    else:
        x = _circle_circle(a[1], a[2], b[1], b[2], near)
        if x is None:
            x = _project_circle(near, a[1], a[2])
    if x is None or not np.all(np.isfinite(x)) or np.linalg.norm(x - near) > 0.25 * size:
        x = near
    return np.asarray(x, dtype=float)


def _chain(carriers: list, size: float, tangent_deg: float) -> list:
    m = len(carriers)
    junctions = [_junction(carriers[i], carriers[(i + 1) % m], size, tangent_deg)
                 for i in range(m)]
    segments = []
    for i, car in enumerate(carriers):
        start, end = junctions[i - 1], junctions[i]
        if car[0] == "line":
            segments.append(_line(start, end))
        else:
            segments.append(_arc(start, end, car[1], car[2], car[4]))
    for i in range(m):
        segments[i]["end"] = list(segments[(i + 1) % m]["start"])
    return segments


#: Consecutive carriers that do not meet (two circles apart, a line missing a circle) farther
#: than this share of the size get a short line between them (see :func:`_bridged`); a
#: smaller gap is closed by the sketch's coincidence or tangency (half the builder's solver
#: tolerance, ``cad.sketch.SOLVER_TOLERANCE``).
BRIDGE_TOL = 1e-2


def _bridged(carriers: list, segments: list, size: float) -> list:
    """The closed chain of :func:`_chain` with every segment ending on its own carrier.

    Where two carriers do not meet (two circles apart, a line missing a circle: a loose fit
    of a scan), their junction lies on neither, and an arc from it is not on its circle (the
    Sketcher's coincidences then pull the arc off its fit, farther than the solver check
    accepts, and the loop was drawn as a polyline). Where the two projections of the junction
    on the carriers are more than :data:`BRIDGE_TOL` apart, each segment ends at its own and
    a short line joins the two ends."""
    m = len(segments)
    segments = [dict(sg) for sg in segments]
    out = []
    for i in range(m):
        out.append(segments[i])
        x = np.asarray(segments[i]["end"], dtype=float)
        e = _on_carrier(carriers[i], x)
        b = _on_carrier(carriers[(i + 1) % m], x)
        if float(np.linalg.norm(e - b)) > BRIDGE_TOL * size:
            segments[i]["end"] = [float(t) for t in e]
            segments[(i + 1) % m]["start"] = [float(t) for t in b]
            out.append(_line(e, b))
    if len(out) == m:
        return out
    n = len(out)
    for i in range(n):
        out[i]["end"] = list(out[(i + 1) % n]["start"])
    return out


def normal_noise(p: np.ndarray) -> float:
    """Robust standard deviation of a closed polyline's points across the curve.

    The distance ``d`` of each point from the chord of its two neighbours is, on a smooth
    curve, its noise across the curve minus the mean of the neighbours' (variance
    ``1.5 sigma^2``). The largest :data:`NOISE_TRIM` share of ``d`` (corners) is dropped and
    the mean square of the rest rescaled by the truncated normal's second moment.

    Parameters
    ----------
    p : (n, 2) float

    Returns
    -------
    float
    """
    p = np.asarray(p, dtype=np.float64)
    if len(p) < 5:
        return 0.0
    a, b = np.roll(p, 1, axis=0), np.roll(p, -1, axis=0)
    ab = b - a
    lab = np.linalg.norm(ab, axis=1)
    ok = lab > 0
    dev = np.sort(np.abs(_cross(ab[ok], (p - a)[ok])) / lab[ok])
    keep = dev[:max(1, int(len(dev) * (1.0 - NOISE_TRIM)))]
    return float(np.sqrt(np.mean(keep ** 2) / (1.5 * _TRIMMED_SECOND_MOMENT)))


def _dense_points(v: np.ndarray, target: tuple) -> np.ndarray:
    """The loop's points, decimated (never interpolated) to at most ``target[1]`` points, with
    points inserted on edges longer than the perimeter over ``target[0]`` (CAD edges)."""
    if len(v) > target[1]:
        v = v[np.round(np.linspace(0, len(v), target[1], endpoint=False)).astype(int)]
    e = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(e, axis=1)
    step = length.sum() / target[0]
    out = []
    for a, d, ln in zip(v, e, length):
        k = max(1, int(math.ceil(ln / step)))
        out.append(a + np.outer(np.arange(k) / k, d))
    return np.vstack(out)


def _segment_dense(p: np.ndarray, tol: float | None, size: float, noisy: bool = True):
    """Fewest lines / arcs of a counter-clockwise loop: within ``tol`` if given, else within
    the floor :data:`DENSE_TOL` of the size (exact data), else (``noisy``) within the noise
    tolerance."""
    q = _dense_points(p, DENSE_POINTS)
    if tol is not None:
        return _dense_pieces(p, q, tol, size)
    floor = DENSE_TOL * size
    sigma = normal_noise(q) if noisy else 0.0
    if sigma > MAX_NOISE * size:
        noisy, sigma = False, 0.0  # a scribble, not a noisy curve: no tolerance that large
    if not _chi_tol(sigma, len(q)) > 2 * floor:  # noise well below the floor (or not asked)
        got = _dense_pieces(p, q, floor, size)
        if not noisy or got is not None and (got.get("type") == "circle"
                                             or len(got["segments"]) <= MAX_SEGMENTS):
            return got
        if not _chi_tol(sigma, len(q)) > floor:
            return got
    return _dense_pieces(p, q, floor, size, sigma)


def _chi_tol(sigma: float, count) -> float:
    """RMS a piece of ``count`` points with noise ``sigma`` stays below (chi-square test)."""
    return sigma * np.sqrt(1.0 + CHI_K * np.sqrt(2.0 / np.maximum(count, 1)))


def _dense_pieces(p: np.ndarray, q: np.ndarray, rms_tol: float, size: float,
                  sigma: float = 0.0):
    """The dense method at one RMS tolerance ``max(rms_tol, chi-square bound of sigma)``:
    circle, ``{"segments": [...]}`` or None."""
    n = len(q)
    c, r, rms = fit_circle_2d(q)
    if np.isfinite(rms) and r < MAX_ARC_RADIUS * size:
        # a coarse tessellation (chords between slice points) is a tolerance of its own
        worst = np.abs(np.linalg.norm(q - c, axis=1) - r).max()
        tol_all = max(rms_tol, _chi_tol(sigma, n))
        if rms <= max(tol_all, CIRCLE_RMS_TOL * r) and worst <= max(
                4 * tol_all, CIRCLE_MAX_TOL * r):
            return _circle(c, r, p)
    # work in a centred, unit-size frame: the moment sums stay well conditioned
    mu = q.mean(axis=0)
    qn = (q - mu) / size
    pre = _prefix(np.vstack([qn, qn, qn[:1]]))
    table = _cost_table(pre, n, rms_tol / size, MAX_ARC_RADIUS, sigma / size)
    unit2 = max(sigma, rms_tol) ** 2 / size ** 2
    w = max(2, n // 50)
    starts = [int(np.argmax(_turning(q, w)))]
    best = None
    tried = set()
    while starts and len(tried) < DP_STARTS:
        start = starts.pop(0)
        if start in tried:
            continue
        tried.add(start)
        pieces, score = _dp_cuts(table, n, start, unit2)
        if pieces is None:
            continue
        if len(pieces) > 2:
            # the forced cut at the start may split one primitive: merge across it
            (i0, _, _), (_, j1, _) = pieces[-1], pieces[0]
            a, k = (start + i0) % n, n - i0 + j1
            if k <= n and table[1][a, k]:
                kind = "line" if table[0][a, k] else "arc"
                # unrolled from the new start a (old index i0): old x -> x - i0 + n
                start, pieces = a, [(0, k, kind)] + [(i - i0 + n, j - i0 + n, kd)
                                                    for i, j, kd in pieces[1:-1]]
                score -= PIECE_PENALTY  # (error of the joined piece: within its tolerance)
        if best is None or score < best[1]:
            best = ((start, pieces), score)
        # again from cuts of this solution: true joins, so no primitive is cut in two
        cuts = [(start + i) % n for i, _, _ in pieces[1:]]
        starts += [cuts[len(cuts) * f // 3] for f in (1, 2)] if cuts else []
    if best is None:
        return None
    start, pieces = best[0]
    if len(pieces) > MAX_SEGMENTS:
        return None
    carriers = []
    for i, j, kind in pieces:
        pts = q[(start + np.arange(i, j + 1)) % n]
        carriers.append(_carrier(kind, pts))
    if len(carriers) == 1:
        car = carriers[0]
        if car[0] == "arc":
            return _circle(car[1], car[2], p)
        return None
    def tol_of(count):
        return max(rms_tol, float(_chi_tol(sigma, count)))

    carriers, segments = _with_fillets(carriers, size, tol_of)
    err = _rms(q, segments)
    # refinement: each point to its nearest segment, carriers refitted, while the fit improves
    for _ in range(REFINE_ROUNDS):
        dist = np.stack([_segment_distances(q, [s]) for s in segments], axis=1)
        owner = np.argmin(dist, axis=1)
        refit = []
        for k, car in enumerate(carriers):
            pts = q[owner == k]
            if len(pts) < MIN_PIECE_POINTS:
                break
            if car[0] == "line":
                c = pts.mean(axis=0)
                _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
                d = vt[0] if vt[0] @ car[2] >= 0 else -vt[0]
                refit.append(("line", c, d, pts[np.argsort((pts - c) @ d)]))
            else:
                cc, rr, _ = fit_circle_2d(pts)
                if not (np.isfinite(rr) and rr < MAX_ARC_RADIUS * size):
                    break
                ang = np.arctan2(pts[:, 1] - cc[1], pts[:, 0] - cc[0])
                # order along the arc: angles unwrapped from the one opposite the largest gap
                order = np.argsort(ang)
                gaps = np.diff(np.concatenate([ang[order], ang[order[:1]] + 2 * math.pi]))
                order = np.roll(order, -(int(np.argmax(gaps)) + 1))
                if not car[4]:
                    order = order[::-1]
                refit.append(("arc", cc, rr, pts[order], car[4]))
        if len(refit) != len(carriers):
            break
        new_carriers, new_segments = _with_fillets(refit, size, tol_of)
        new_err = _rms(q, new_segments)
        if not new_err < err:
            break
        carriers, segments, err = new_carriers, new_segments, new_err
    return {"segments": _bridged(carriers, segments, size)}


def _rms(q: np.ndarray, segments: list) -> float:
    return float(np.sqrt(np.mean(_segment_distances(q, segments) ** 2)))


def _with_fillets(carriers: list, size: float, tol_of) -> tuple:
    """Chain of carriers, with each arc between two lines refitted tangent to them (a fillet)
    when that keeps its RMS within FILLET_RMS times ``tol_of(point count)``."""
    carriers = list(carriers)
    segments = _chain(carriers, size, TANGENT_DEG[1])
    m = len(carriers)
    changed = False
    for k, car in enumerate(carriers):
        a, b = carriers[k - 1], carriers[(k + 1) % m]
        if car[0] != "arc" or a[0] != "line" or b[0] != "line" or m < 3:
            continue
        if max(_join_angle(segments[k - 1], segments[k]),
               _join_angle(segments[k], segments[(k + 1) % m])) > FILLET_DEG:
            continue
        got = _fillet(a, b, car[3], car[2])
        if got is not None and np.sqrt(np.mean((np.linalg.norm(car[3] - got[0], axis=1)
                                                 - got[1]) ** 2)) <= FILLET_RMS * tol_of(
                                                     len(car[3])):
            carriers[k] = ("arc", got[0], got[1], car[3], car[4])
            changed = True
    if changed:
        segments = _chain(carriers, size, TANGENT_DEG[1])
    return carriers, segments


def _fillet(a, b, pts: np.ndarray, r0: float):
    """Circle tangent to lines ``a`` (before) and ``b`` (after) fitted to ``pts``: (c, r)."""
    d1, d2 = a[2], b[2]
    cosang = float(d1 @ d2)
    if cosang < -0.999:  # antiparallel sides (a slot's end): centre on the mid-line
        nrm = np.array([-d1[1], d1[0]])
        off = float((b[1] - a[1]) @ nrm)
        r = 0.5 * abs(off)
        mid = a[1] + 0.5 * off * nrm
        c0, _, _ = fit_circle_2d(pts)
        t = float((c0 - mid) @ d1)
        for _ in range(20):  # Gauss-Newton on the centre's place t along the mid-line
            dv = pts - (mid + t * d1)
            dist = np.maximum(np.linalg.norm(dv, axis=1), 1e-300)
            jac = -(dv @ d1) / dist
            den = float(jac @ jac)
            if not den > 0:
                break
            step = -float(jac @ (dist - r)) / den
            t += step
            if abs(step) < 1e-12 * max(r, 1e-300):
                break
        return mid + t * d1, r
    det = float(_cross(d1, d2))
    if abs(det) < 1e-9:
        return None
    x = a[1] + float(_cross(b[1] - a[1], d2)) / det * d1
    bis = d2 - d1
    bis = bis / np.linalg.norm(bis)
    half = 0.5 * math.acos(float(np.clip(-cosang, -1.0, 1.0)))  # half the inner angle
    if not math.sin(half) > 1e-6:
        return None
    k = 1.0 / math.sin(half)
    r = r0
    for _ in range(20):  # Gauss-Newton on r: residual |p - c(r)| - r, c(r) = x + bis k r
        dv = pts - (x + bis * k * r)
        dist = np.maximum(np.linalg.norm(dv, axis=1), 1e-300)
        res = dist - r
        jac = -(dv @ bis) * k / dist - 1.0
        step = -float(jac @ res) / float(jac @ jac)
        r += step
        if abs(step) < 1e-12 * max(abs(r), 1e-300):
            break
    if not (np.isfinite(r) and r > 0):
        return None
    return x + bis * k * r, r


def _smooth_polygon(vertex: dict | None) -> bool:
    """A chain of many lines and no arc that never turns by a corner: a sparse scan of a smooth
    loop (worth the dense method) rather than a CAD polygon."""
    if vertex is None:
        return False
    segs = vertex["segments"]
    if len(segs) < MIN_CIRCLE_CHORDS or any(s["type"] != "line" for s in segs):
        return False
    m = len(segs)
    angles = [_join_angle(segs[i], segs[(i + 1) % m]) for i in range(m)]
    return max(angles) <= MAX_CHORD_TURN_DEG and float(np.mean(angles)) <= SMOOTH_MEAN_DEG


# --------------------------------------------------------------------------------------------
# public
# --------------------------------------------------------------------------------------------


def segment_loop(points2d, closed: bool = True, tol: float | None = None,
                 dense_only: bool = False) -> dict | None:
    """Lines, arcs or a circle fitted to a closed planar loop (CAD tessellation or scan).

    1. Repeated points and vertices on the chord of their neighbours are dropped; the loop is
       oriented counter-clockwise (the chain runs counter-clockwise).
    2. *Vertex method* (see the module docstring): runs of equal chords whose vertices lie on
       one circle within ``tol`` (default :data:`VERTEX_TOL` of the size) become arcs, the
       other edges lines; a loop that is one run of >= :data:`MIN_CIRCLE_CHORDS` chords is a
       circle. Taken when it gives at most :data:`MAX_SEGMENTS` segments (unless it is a
       polygon of many lines without a corner: a sparse scan of a smooth loop).
    3. *Dense method*: fewest lines / arcs each within an RMS tolerance ``tol`` (default
       :data:`DENSE_TOL` of the size, or for long noisy loops a chi-square bound of the
       estimated noise) of the loop's points; taken when shorter than the vertex chain.
    4. Else the vertex chain if it has at most :data:`MAX_SEGMENTS_EXACT` segments; else
       ``None``.

    Parameters
    ----------
    points2d : (k, 2) float
        The loop in its plane frame, the last point not repeating the first (a repeated one is
        dropped).
    closed : bool
        Open curves get no primitive (``None``).
    tol : float, optional
        Fit tolerance in the loop's units (vertex residual for the vertex method, RMS of a
        piece for the dense method); default relative to the size as above.
    dense_only : bool
        Skip the vertex method (step 2): for a loop known not to be an exact tessellation (a
        scan's outline, tried again at a looser ``tol``), where it costs most of the time and
        gives no chain.

    Returns
    -------
    dict or None
        ``{"type": "circle", "center2d", "radius", "fit_error"}`` or ``{"type": "polygon",
        "segments": [SEG, ...], "name": "rectangle" | "slot" | "polygon", ..., "fit_error"}``
        where each SEG is ``{"type": "line", "start", "end", "tangent"}`` or ``{"type": "arc",
        "start", "end", "center", "radius", "ccw", "tangent"}``, ``seg[i]["end"] ==
        seg[i + 1]["start"]`` exactly (closed chain), ``tangent`` True when segment ``i``
        runs smoothly (G1, within :data:`TANGENT_DEG`) into segment ``i + 1``, and
        ``fit_error`` the RMS distance of the input points to the chain (mesh units; for a
        coarse tessellation it includes the chords' sagitta). The chain runs
        counter-clockwise whatever the input's direction. ``None`` when fewer than 3 distinct
        points, zero area, or no small chain fits.

    Raises
    ------
    ValueError
        ``points2d`` not of shape (k, 2), or not finite, or ``tol`` not > 0.
    """
    p = np.asarray(points2d, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points2d must have shape (k, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points2d has non-finite coordinates")
    if tol is not None and not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol}")
    if not closed or len(p) < 3:
        return None
    span = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if not span > 0:
        return None
    v = _clean(p, span)
    if len(v) < 3:
        return None
    area = signed_area(v)
    if not abs(area) > 1e-9 * span * span:
        return None
    if area < 0:
        v, p = v[::-1].copy(), p[::-1].copy()
    size = profile_size(resample_closed(v, 256))
    if dense_only:
        dense = _segment_dense(v, tol, size)
        if dense is not None and dense.get("type") == "circle":
            return _circle(np.asarray(dense["center2d"]), dense["radius"], p)
        if dense is not None and len(dense["segments"]) <= MAX_SEGMENTS:
            return _finish(dense["segments"], p, TANGENT_DEG[1])
        return None
    vertex = None
    if _vertex_piece_bound(_chord_links(v)[1]) <= MAX_SEGMENTS_EXACT:
        vertex = _segment_vertices(v, tol if tol is not None else VERTEX_TOL * size, size)
    if vertex is not None and vertex.get("type") == "circle":
        return _circle(np.asarray(vertex["center2d"]), vertex["radius"], p)
    n_vertex = len(vertex["segments"]) if vertex is not None else math.inf
    if n_vertex <= MAX_SEGMENTS and not _smooth_polygon(vertex):
        return _finish(vertex["segments"], p, TANGENT_DEG[0])
    # a short exact chain is the truth: no noise tolerance (corners would inflate it)
    dense = _segment_dense(v, tol, size, noisy=n_vertex > MAX_SEGMENTS_EXACT)
    if dense is not None and dense.get("type") == "circle":
        return _circle(np.asarray(dense["center2d"]), dense["radius"], p)
    n_dense = len(dense["segments"]) if dense is not None else math.inf
    if n_vertex <= MAX_SEGMENTS and n_vertex <= n_dense:
        return _finish(vertex["segments"], p, TANGENT_DEG[0])
    if dense is not None and n_dense <= MAX_SEGMENTS:
        return _finish(dense["segments"], p, TANGENT_DEG[1])
    if n_vertex <= MAX_SEGMENTS_EXACT:
        return _finish(vertex["segments"], p, TANGENT_DEG[0])
    return None


def segment_path(points2d, tol: float) -> dict | None:
    """Lines and arcs fitted to an open planar path (a pipe's): ``{"type": "polygon",
    "segments": [SEG, ...], "name": "path", "fit_error"}`` as :func:`segment_loop`'s, the chain
    open (its first segment starts at the path's start, projected, and its last ends at its
    end), or None when no chain of at most :data:`MAX_SEGMENTS` pieces is within ``tol``
    (RMS) of every piece.

    The dense method without the wrap: the fewest pieces by dynamic programming over the
    path's points (each piece a line or an arc within ``tol``), carriers fitted to each, joined
    where consecutive carriers meet (a line into an arc at its tangent point when they meet
    within :data:`TANGENT_DEG`).
    """
    p = np.asarray(points2d, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.all(np.isfinite(p)):
        return None
    size = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if not size > 0 or not tol > 0:
        return None
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(min(400, max(2 * MIN_PIECE_POINTS, round(cum[-1] / (0.005 * size)))))
    s = np.linspace(0.0, cum[-1], n)
    q = np.stack([np.interp(s, cum, p[:, 0]), np.interp(s, cum, p[:, 1])], axis=1)
    mu = q.mean(axis=0)
    qn = (q - mu) / size
    pre = _prefix(qn)
    # pieces (a, k): points a .. a + k, a + k <= n - 1
    a_idx = np.arange(n)[:, None]
    k_idx = np.arange(n)[None, :]
    ok = a_idx + k_idx <= n - 1
    lo = np.broadcast_to(a_idx, (n, n))
    hi = np.minimum(a_idx + k_idx + 1, n)
    sums = pre.T[:, hi] - pre.T[:, lo]
    line_rms, arc_rms = _piece_costs(sums, MAX_ARC_RADIUS)
    t = tol / size
    is_line = line_rms <= t
    cost = np.where(is_line, line_rms, arc_rms)
    valid = ok & (cost <= t) & (k_idx >= MIN_PIECE_POINTS - 1)
    sse = np.where(valid, cost, 0.0) ** 2 * (k_idx + 1)
    unit2 = t * t
    score = np.full(n, np.inf)
    prev = np.full(n, -1)
    score[0] = 0.0
    for j in range(1, n):
        i = np.arange(j)
        good = valid[i, j - i] & np.isfinite(score[:j])
        if not good.any():
            continue
        cand = np.flatnonzero(good)
        total = score[cand] + PIECE_PENALTY + sse[cand, j - cand] / unit2
        b = int(np.argmin(total))
        score[j], prev[j] = total[b], cand[b]
    if not np.isfinite(score[n - 1]):
        return None
    pieces, j = [], n - 1
    while j > 0:
        i = int(prev[j])
        pieces.append((i, j, "line" if is_line[i, j - i] else "arc"))
        j = i
    pieces = pieces[::-1]
    if len(pieces) > MAX_SEGMENTS:
        return None
    carriers = [_carrier(kind, q[i:j + 1]) for i, j, kind in pieces]
    joins = [_junction(carriers[k], carriers[k + 1], size, TANGENT_DEG[1])
             for k in range(len(carriers) - 1)]
    if any(x is None or not np.all(np.isfinite(x)) for x in joins):
        return None
    ends = [_on_carrier(carriers[0], q[0]), _on_carrier(carriers[-1], q[-1])]
    points = [ends[0]] + [np.asarray(x, dtype=float) for x in joins] + [ends[1]]
    segments = []
    for k, car in enumerate(carriers):
        a, b = points[k], points[k + 1]
        if np.linalg.norm(b - a) <= 1e-9 * size:
            return None
        segments.append(_line(a, b) if car[0] == "line" else _arc(a, b, car[1], car[2],
                                                                     car[4]))
    for k in range(len(segments) - 1):
        segments[k]["end"] = list(segments[k + 1]["start"])
        segments[k]["tangent"] = bool(_join_angle(segments[k], segments[k + 1])
                                      <= TANGENT_DEG[1])
    segments[-1]["tangent"] = False
    err = float(np.sqrt(np.mean(_segment_distances(q, segments) ** 2)))
    if err > 2 * tol:
        return None
    return {"type": "polygon", "segments": segments, "name": "path", "fit_error": err}


def _on_carrier(car, x) -> np.ndarray:
    """``x`` projected on a carrier (its line, or its circle)."""
    x = np.asarray(x, dtype=float)
    if car[0] == "line":
        return car[1] + ((x - car[1]) @ car[2]) * car[2]
    d = x - car[1]
    r = float(np.linalg.norm(d))
    return car[1] + d * (car[2] / r) if r > 0 else x


#: A snapped path may lie this many times farther (max distance) from its points than the
#: fitted one, plus :data:`PATH_SNAP_SLACK` of the noise (see :func:`snap_path`).
PATH_SNAP_GROWTH = 2.0
PATH_SNAP_SLACK = 3.0


def _rotate(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _arc_sweep(seg: dict) -> float:
    """An arc's sweep (radians, positive) from its start to its end in its sense."""
    cc = np.asarray(seg["center"], dtype=float)
    a0 = math.atan2(seg["start"][1] - cc[1], seg["start"][0] - cc[0])
    a1 = math.atan2(seg["end"][1] - cc[1], seg["end"][0] - cc[0])
    return (a1 - a0) % (2 * math.pi) if seg["ccw"] else (a0 - a1) % (2 * math.pi)


def snap_path(prim: dict, points2d, snap, base_tol: float = 0.0,
              sigma: float | None = None) -> tuple[dict, dict]:
    """A pipe path's lines and arcs (:func:`segment_path`) with their values as designed:
    ``(primitive, report)``.

    The chain is walked again from its start, in its first direction: each line's length,
    each arc's radius and sweep (degrees), and each corner's turn, snapped by ``snap(value,
    tol)`` (an :class:`~freecad_pcs.engine.snap.Snapper`, or any callable), angles to whole,
    half, tenth ... degrees (:func:`~freecad_pcs.engine.snap.snap_value` in degrees), then
    the next piece starts where
    the snapped one ends, tangent where the fitted chain was. So a bent rod's path comes back
    as 30 / R 39 / 90 deg / 45, not 29.65 / 38.99 / 89.7 / 45.3.

    Uncertainties, from ``sigma`` (the fit's residual RMS; default: the points' RMS
    distance to the fitted chain), ``n = 3 sigma``, at least ``base_tol``: a radius ``n``; a
    line's length ``sqrt(2 R n)`` next to a tangent arc of radius ``R`` (where a line runs
    into an arc, a sag of ``n`` hides a shift of the tangent point by that much), else
    ``n``; an arc's sweep or a corner's turn that length over the radius (or ``n`` over the
    line's length), in degrees.

    The snapped chain is kept only when its points' largest distance to it is at most
    :data:`PATH_SNAP_GROWTH` times the fitted one's plus :data:`PATH_SNAP_SLACK` sigma: else
    the fitted chain comes back unchanged (``report["kept"]`` True); ``sigma`` there is the
    points' own. ``report``: the values ``(what, before, after)``, ``sigma``, the largest
    distances before and after.
    """
    from freecad_pcs.engine.snap import snap_value

    def degrees(x, tol):
        return snap_value(x, 1.0, tol)

    segs = prim["segments"]
    q = np.asarray(points2d, dtype=float)
    d0 = _segment_distances(q, segs)
    spread = float(np.sqrt(np.mean(d0 ** 2)))
    sigma = spread if sigma is None else float(sigma)
    n = max(float(base_tol), PATH_SNAP_SLACK * sigma)
    report = {"sigma": sigma, "max_before": float(d0.max()), "values": [], "kept": True}
    if not n > 0:
        return prim, report

    def radius_of(k):
        return float(segs[k]["radius"]) if 0 <= k < len(segs) and \
            segs[k]["type"] == "arc" else None

    pos = np.asarray(segs[0]["start"], dtype=float)
    dirn = _direction(segs[0], False)
    out = []
    for k, sg in enumerate(segs):
        if k > 0 and not segs[k - 1].get("tangent"):
            a, b = _direction(segs[k - 1], True), _direction(sg, False)
            turn = math.atan2(float(_cross(a, b)), float(a @ b))
            span = min(float(np.linalg.norm(np.subtract(sg["end"], sg["start"]))),
                       float(np.linalg.norm(np.subtract(segs[k - 1]["end"],
                                                        segs[k - 1]["start"]))))
            tol_deg = math.degrees(n / max(span, 1e-300))
            turn_s = math.copysign(math.radians(degrees(math.degrees(abs(turn)), tol_deg)),
                                   turn)
            report["values"].append(("turn", math.degrees(abs(turn)),
                                     math.degrees(abs(turn_s))))
            dirn = _rotate(dirn, turn_s)
        if sg["type"] == "line":
            length = float(np.linalg.norm(np.subtract(sg["end"], sg["start"])))
            tol = n
            for j in (k - 1, k + 1):
                r = radius_of(j)
                tangent = segs[min(j, k)].get("tangent")
                if r is not None and tangent:
                    tol = max(tol, math.sqrt(2.0 * r * n))
            length_s = snap(length, tol)
            report["values"].append(("length", length, length_s))
            end = pos + dirn * length_s
            seg = _line(pos, end)
        else:
            r = float(sg["radius"])
            r_s = snap(r, n)
            sweep = _arc_sweep(sg)
            tol_deg = math.degrees(max(n, math.sqrt(2.0 * r * n)) / max(r, 1e-300))
            sweep_s = math.radians(degrees(math.degrees(sweep), tol_deg))
            report["values"] += [("radius", r, r_s),
                                 ("sweep", math.degrees(sweep), math.degrees(sweep_s))]
            side = 1.0 if sg["ccw"] else -1.0
            centre = pos + side * r_s * np.array([-dirn[1], dirn[0]])
            end = centre + _rotate(pos - centre, side * sweep_s)
            seg = _arc(pos, end, centre, r_s, sg["ccw"])
            dirn = _rotate(dirn, side * sweep_s)
        seg["tangent"] = bool(sg.get("tangent"))
        out.append(seg)
        pos = np.asarray(seg["end"], dtype=float)
    d1 = _segment_distances(q, out)
    report["max_after"] = float(d1.max())
    if not d1.max() <= PATH_SNAP_GROWTH * d0.max() + PATH_SNAP_SLACK * spread:
        return prim, report
    report["kept"] = False
    snapped = dict(prim)
    snapped["segments"] = out
    snapped["fit_error"] = float(np.sqrt(np.mean(d1 ** 2)))
    return snapped, report
