"""The PCS sets as whole-part candidates: a swept, lofted, partly revolved or helical solid.

The composition's own candidates are extrusions and full revolutions read off the mesh along a
few directions (:mod:`compose`); a bent tube, a spring, a wing or a mug's handle is a stack of
thin Pads there (a curved tube: 19 Pads, IoU 0.86). The paper's sets are exactly these
features: this module turns each enabled set of kind ``sweep``, ``loft``, ``helical`` or
``revolve`` (less than a full turn: a full one is the composition's own) into a candidate
solid on the body's grid, with the FEATURE the designer form emits for it:

- ``sweep``: its profile along its path (``type`` ``"pipe"``, the path's points);
- ``loft``: its closed profiles (``"loft"``, each section a plane and a loop);
- ``revolve`` by less than a turn: the profile about the axis (``"revolve"`` with ``angle``);
- ``helical``: the coil's meridian section screwed about the axis (``"helix"``: pitch,
  height, hand), which is the Helix a designer draws.

**Inside test.** A sweep or a loft is a tube of *stations*: points along its path at a
quarter of a grid cell, each with its frame (tangent ``T``, ``X``, ``Y``) and its section
polygon in ``(X, Y)``. A grid point belongs to its nearest station (the foot of its
perpendicular on the path, for a profile smaller than the path's radius of curvature) and is
inside when it lies within half a station step along ``T`` (the ends are flat caps) and in
that station's polygon. The frames are carried along the path by rotation-minimising
transport (double reflection), as FreeCAD's Pipe in its standard mode does. A partial
revolution is tested exactly: angle in range and (radius, height) in the profile.

Everything here is numpy and scipy; no FreeCAD.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from freecad_pcs.engine import profiles as pf
from freecad_pcs.engine.slices import Raster, contour_loops, loop_area, self_intersects

#: A set revolves by less than this (degrees) to be a candidate here (a full one is
#: :meth:`compose._Direction.revolve_candidates`'s).
FULL_TURN_DEG = 359.0

#: Stations per grid cell along a path (a quarter of a cell apart).
STATIONS_PER_CELL = 4

#: Most stations of one tube (a long path on a fine grid is sampled more coarsely).
MAX_STATIONS = 4000

#: Fewest grid points inside for a candidate to be offered.
MIN_POINTS = 50

#: A loft's sections start at their sharpest point; turning by this much (degrees) it is a
#: corner, where the section's B-spline starts and ends.
CORNER_DEG = 30.0

#: Agreement a loft may lose when it goes through fewer of its sections (IoU on the grid):
#: the composition's cost of a feature (ComposeParams.feature_cost), each section a sketch.
THIN_LOSS = 0.004

#: Points of each loft section's loop (an interpolated closed B-spline through them).
LOFT_POINTS = 32


class Tube:
    """Stations of a swept solid: ``centres`` (S, 3), unit ``T``, ``X``, ``Y`` (S, 3), ``half``
    (S,) half the step along ``T``, and one polygon (k, 2) or one per station."""

    def __init__(self, centres, T, X, Y, half, polys):
        self.centres = np.asarray(centres, dtype=np.float64)
        self.T, self.X, self.Y = (np.asarray(a, dtype=np.float64) for a in (T, X, Y))
        self.half = np.asarray(half, dtype=np.float64)
        self.polys = polys if isinstance(polys, list) else [np.asarray(polys, dtype=float)]
        self.reach = max(float(np.linalg.norm(p, axis=1).max()) for p in self.polys)
        self.n_pre = 0  # stations added before the set's own start (:func:`_grow`)
        self.n_post = 0  # and after its end
        self.sections = None  # a loft's: [(plane, (k, 2) points)] per section
        self.corner = False  # a loft's sections start at a sharp corner
        self.helix = None  # a coil's frame (:func:`helix_tube`)

    def _widening(self) -> np.ndarray:
        """Per station: 1 + reach x the path's curvature there (the larger of its two
        neighbouring steps'), the slab half-width factor of :meth:`inside`."""
        S = len(self.centres)
        if S < 2:
            return np.ones(S)
        step = np.linalg.norm(np.diff(self.centres, axis=0), axis=1)
        turn = np.linalg.norm(np.diff(self.T, axis=0), axis=1)
        kappa = turn / np.maximum(step, 1e-300)
        k = np.maximum(np.concatenate([kappa[:1], kappa]), np.concatenate([kappa, kappa[-1:]]))
        return 1.0 + self.reach * k

    def inside(self, pts: np.ndarray, stations: bool = False):
        """(k,) bool: which of ``pts`` (k, 3) lie in the tube; with ``stations``, also each
        point's station (-1 outside)."""
        pts = np.asarray(pts, dtype=np.float64)
        out = np.zeros(len(pts), dtype=bool)
        where = np.full(len(pts), -1, dtype=np.int64)
        pad = self.reach + float(self.half.max())
        lo, hi = self.centres.min(axis=0) - pad, self.centres.max(axis=0) + pad
        cand = np.flatnonzero(np.all((pts >= lo) & (pts <= hi), axis=1))
        if not len(cand):
            return (out, where) if stations else out
        bound = math.hypot(self.reach, float(self.half.max())) * 1.001
        _, s = cKDTree(self.centres).query(pts[cand], distance_upper_bound=bound)
        ok = s < len(self.centres)
        cand, s = cand[ok], s[ok]
        # the nearest centre is the station whose plane holds the point only where the
        # planes are square to the path: step along it by the offset along T (a loft's
        # tilted sections: a point 20 mm out on a 3 degree tilt is four stations away)
        S = len(self.centres)
        g = np.einsum("ij,ij->i", np.diff(self.centres, axis=0), self.T[:-1]) if S > 1 \
            else np.ones(1)
        g = np.where(np.abs(g) > 1e-12, g, 1e-12)
        g = np.concatenate([g, g[-1:]])
        for _ in range(4):
            a = np.einsum("ij,ij->i", pts[cand] - self.centres[s], self.T[s])
            move = np.rint(a / g[s]).astype(np.int64)
            s2 = np.clip(s + move, 0, S - 1)
            if np.array_equal(s2, s):
                break
            s = s2
        rel = pts[cand] - self.centres[s]
        a = np.einsum("ij,ij->i", rel, self.T[s])
        # where the path bends, the station planes fan out: a point on the outer side, a
        # profile's reach from the centre line, lies up to (1 + reach * curvature) half-steps
        # from its nearest plane (a quarter bend, r / R = 0.2, missed 4.9 % of its volume)
        near = np.abs(a) <= self.half[s] * self._widening()[s] * (1 + 1e-9)
        # flat caps at the first and last stations (not half a step beyond them)
        tiny = 1e-9 * float(self.half.max())
        near &= ~((s == 0) & (a * np.sign(g[0]) < -tiny))
        near &= ~((s == S - 1) & (a * np.sign(g[-1]) > tiny))
        cand, s, rel = cand[near], s[near], rel[near]
        uv = np.stack([np.einsum("ij,ij->i", rel, self.X[s]),
                       np.einsum("ij,ij->i", rel, self.Y[s])], axis=1)
        if len(self.polys) == 1:
            out[cand] = _in_polygon(uv, self.polys[0])
        else:
            order = np.argsort(s, kind="stable")
            cuts = np.flatnonzero(np.diff(s[order])) + 1
            for grp in np.split(order, cuts):
                if len(grp):
                    out[cand[grp]] = _in_polygon(uv[grp], self.polys[int(s[grp[0]])])
        if stations:
            where[cand[out[cand]]] = s[out[cand]]
            return out, where
        return out


def _in_polygon(uv: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points (k, 2) against a closed polygon (n, 2)."""
    if not len(uv):
        return np.zeros(0, dtype=bool)
    if len(uv) > 64:
        # a raster of the polygon at a 1/400 of its size: one look-up per point
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        ras = Raster.frame(lo - 1e-9, hi + 1e-9, 400).filled([poly])
        return ras.contains(uv)
    p, q = poly, np.roll(poly, -1, axis=0)
    x, y = uv[:, :1], uv[:, 1:2]
    cond = (p[None, :, 1] > y) != (q[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = p[None, :, 0] + (y - p[None, :, 1]) / (q[None, :, 1] - p[None, :, 1]) * (
            q[None, :, 0] - p[None, :, 0])
    return (np.count_nonzero(cond & (xs > x), axis=1) % 2).astype(bool)


def _centred(q) -> np.ndarray:
    """The polygon moved so its area centroid is at the origin: the sets' paths run through
    their sections' centroids (a spring's mean profile came 0.18 mm off its helix, 6 % of
    the wire's radius, and a tenth of the coil's grid points fell on the wrong side)."""
    q = np.asarray(q, dtype=np.float64)
    return q - _centroid(q)


def turns(q: np.ndarray) -> np.ndarray:
    """Signed turning angle (radians) of a closed polygon at each of its points."""
    a = q - np.roll(q, 1, axis=0)
    b = np.roll(q, -1, axis=0) - q
    return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))


def _sharpest(q: np.ndarray) -> tuple[int, float]:
    """Index of the polygon's point of largest turning angle, and the angle (radians)."""
    ang = np.abs(turns(q))
    k = int(np.argmax(ang))
    return k, float(ang[k])


def matched_shift(ref: np.ndarray, ring: np.ndarray) -> int:
    """The roll of ``ring`` (k, d) whose points best match ``ref``'s (same k), about their
    centres by least squares: a loft joins its sections point by point from the start."""
    a = ref - ref.mean(axis=0)
    b = ring - ring.mean(axis=0)
    return int(np.argmax([np.einsum("ij,ij->", a, np.roll(b, -k, axis=0))
                          for k in range(len(b))]))


def loft_loops(loops) -> list | None:
    """The loft's section loops resampled to :data:`LOFT_POINTS` from their matched starts (so
    the sections' points correspond), or to half as many where a noisy section would cross
    itself at that many (a scanned airfoil's thin tail); None when it still does."""
    for n_pts in (LOFT_POINTS, LOFT_POINTS // 2):
        out = [pf.resample_closed(np.asarray(q, dtype=np.float64), n_pts) for q in loops]
        if not any(self_intersects(q) for q in out):
            return out
    return None


def _plane(block: dict):
    """``(origin, x, y, normal)`` of a PROFILE block's plane (y = normal x x)."""
    pl = block["plane"]
    o = np.asarray(pl["origin"], dtype=np.float64)
    n = np.asarray(pl["normal"], dtype=np.float64)
    n = n / np.linalg.norm(n)
    x = np.asarray(pl["xdir"], dtype=np.float64)
    x = x - (x @ n) * n
    x = x / np.linalg.norm(x)
    return o, x, np.cross(n, x), n


def _resample_path(path: np.ndarray, step: float) -> np.ndarray:
    """The path resampled at about ``step`` (at most :data:`MAX_STATIONS` points)."""
    total = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    if total <= 0:
        return path[:1]
    return pf.resample_open(path, int(min(MAX_STATIONS, max(2, math.ceil(total / step) + 1))))


def _transport(P: np.ndarray, x0: np.ndarray):
    """Tangents and rotation-minimising frames along the polyline ``P``, starting from
    ``x0``: ``(T, X, Y)`` (:func:`profiles.rotation_minimizing_frames`)."""
    d = np.gradient(P, axis=0)
    T = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    X = pf.rotation_minimizing_frames(P, T, x0)
    return T, X, np.cross(T, X)


def _halves(P: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    if not len(seg):
        return np.zeros(1)
    h = np.empty(len(P))
    h[0], h[-1] = 0.5 * seg[0], 0.5 * seg[-1]
    h[1:-1] = 0.5 * np.maximum(seg[:-1], seg[1:])
    return h


def _extended(P, T, X, Y, polys, ext, step) -> Tube:
    """A tube of stations ``P`` with frames, prolonged straight by ``ext = (before, after)``
    (lengths) at its ends in stations ``step`` apart, each end's frame and polygon kept."""
    polys = polys if isinstance(polys, list) else [polys]
    n0, n1 = (int(round(e / step)) for e in ext)
    parts = [[], [], [], [], []]
    if n0:
        u = P[1] - P[0] if len(P) > 1 else T[0]
        u = u / np.linalg.norm(u)
        j = np.arange(n0, 0, -1)[:, None]
        for lst, a in zip(parts[:4], (P[0] - j * step * u, *(np.repeat(v[:1], n0, axis=0)
                                                          for v in (T, X, Y)))):
            lst.append(a)
    for lst, a in zip(parts[:4], (P, T, X, Y)):
        lst.append(a)
    if n1:
        u = P[-1] - P[-2] if len(P) > 1 else T[-1]
        u = u / np.linalg.norm(u)
        j = np.arange(1, n1 + 1)[:, None]
        for lst, a in zip(parts[:4], (P[-1] + j * step * u, *(np.repeat(v[-1:], n1, axis=0)
                                                           for v in (T, X, Y)))):
            lst.append(a)
    Pn, Tn, Xn, Yn = (np.vstack(lst) for lst in parts[:4])
    if len(polys) > 1:
        polys = [polys[0]] * n0 + polys + [polys[-1]] * n1
    tube = Tube(Pn, Tn, Xn, Yn, _halves(Pn), polys)
    tube.n_pre, tube.n_post = n0, n1
    return tube


def sweep_tube(params: dict, cell: float, ext=(0.0, 0.0)) -> Tube | None:
    """The tube of a ``sweep`` set: its profile carried along its path (prolonged straight by
    ``ext`` at its ends)."""
    path = np.asarray(params.get("path") or [], dtype=np.float64)
    prof = params.get("profile") or {}
    if len(path) < 2 or not prof.get("closed"):
        return None
    o, x, _, _ = _plane(prof)
    poly = _centred(prof["points2d"])
    # the profile's plane is at the path's start (the sweeps stage's): run from there
    if np.linalg.norm(path[-1] - o) < np.linalg.norm(path[0] - o):
        path = path[::-1]
    P = _resample_path(path, cell / STATIONS_PER_CELL)
    T, X, Y = _transport(P, x)
    return _extended(P, T, X, Y, poly, ext, cell / STATIONS_PER_CELL)


def loft_tube(params: dict, cell: float, ext=(0.0, 0.0), thin: float = 0.0) -> Tube | None:
    """The tube of a ``loft`` set: its closed profiles, each ring interpolated linearly to the
    next, the starts matched; prolonged straight by ``ext`` at its ends, where its first and
    last sections move (``tube.sections``: (plane, (k, 2) points) per profile); ``thin`` > 0:
    only the sections :func:`_fewest_sections` keeps within ``thin``."""
    profs = [p for p in params.get("profiles") or [] if p.get("closed")]
    if len(profs) < 2 or len(profs) != len(params.get("profiles") or []):
        return None
    # every plane's normal along the loft (a section's normal the other way round makes its
    # counter-clockwise loop a clockwise one for its neighbours: an inside-out loft)
    frames = [_plane(pr) for pr in profs]
    starts = [np.asarray(pr["points2d"], dtype=np.float64) for pr in profs]
    along = (frames[-1][0] + starts[-1].mean(axis=0) @ np.stack(frames[-1][1:3])) - (
        frames[0][0] + starts[0].mean(axis=0) @ np.stack(frames[0][1:3]))
    for k, (o, x, y, n) in enumerate(frames):
        if n @ along < 0:
            frames[k] = (o, x, -y, -n)
            starts[k] = starts[k] * np.array([1.0, -1.0])
    rings, flat = [], []
    for (o, x, y, _), q in zip(frames, starts):
        if loop_area(q) < 0:  # counter-clockwise in its plane, as every other
            q = q[::-1]
        if not rings:
            # start at the sharpest corner (an airfoil's tail), where a B-spline through the
            # resampled points would otherwise cut the corner differently in every section
            k, turn = _sharpest(q)
            q = np.roll(q, -k, axis=0)
            corner = turn >= math.radians(CORNER_DEG)
        ring = pf.from_plane(q, o, np.cross(x, y), x)
        if rings and len(ring) == len(rings[-1]):
            # the start that matches the previous profile's
            shift = matched_shift(rings[-1], ring)
            ring, q = np.roll(ring, -shift, axis=0), np.roll(q, -shift, axis=0)
        rings.append(ring)
        flat.append(q)
    keep = _fewest_sections(rings, thin) if thin > 0 else list(range(len(rings)))
    rings, flat, frames = ([a[k] for k in keep] for a in (rings, flat, frames))
    centres, Ts, Xs, Ys, polys = [], [], [], [], []
    for k in range(len(rings) - 1):
        gap = float(np.linalg.norm(rings[k + 1].mean(axis=0) - rings[k].mean(axis=0)))
        m = int(min(MAX_STATIONS // len(rings), max(1, math.ceil(gap / (cell / 2)))))
        last = k == len(rings) - 2
        for w in np.linspace(0.0, 1.0, m + 1 if last else m, endpoint=last):
            ring = (1 - w) * rings[k] + w * rings[k + 1]
            c = ring.mean(axis=0)
            n = (1 - w) * frames[k][3] + w * frames[k + 1][3]
            n = n / np.linalg.norm(n)
            x = (1 - w) * frames[k][1] + w * frames[k + 1][1]
            x = x - (x @ n) * n
            x = x / np.linalg.norm(x)
            y = np.cross(n, x)
            rel = ring - c
            centres.append(c)
            Ts.append(n)
            Xs.append(x)
            Ys.append(y)
            polys.append(np.stack([rel @ x, rel @ y], axis=1))
    P = np.array(centres)
    step = cell / STATIONS_PER_CELL
    tube = _extended(P, np.array(Ts), np.array(Xs), np.array(Ys), polys, ext, step)
    secs = [[f[0].copy(), f[3], f[1], q] for f, q in zip(frames, flat)]
    if tube.n_pre:
        secs[0][0] = tube.centres[0] + (secs[0][0] - P[0])
    if tube.n_post:
        secs[-1][0] = tube.centres[-1] + (secs[-1][0] - P[-1])
    tube.sections = [(_plane_dict(o, n, x), q) for o, n, x, q in secs]
    tube.corner = corner
    return tube


def _fewest_sections(rings: list, tol: float) -> list[int]:
    """Indices of the sections to keep: an inner section goes while every section between its
    kept neighbours lies within ``tol`` of their linear blend (point against point, at its
    distance between their centres), the closest first. A wing that tapers linearly keeps its two
    ends. Fewer sections are what a designer lofts through, and OCC's volume of a loft through
    many is wrong: through eight, the surface is of degree 7 across them and
    ``Shape.Volume`` came out 14 % low (its tessellation's was right)."""
    def worst(i0, i1):  # the farthest of the sections between i0 and i1 from their blend
        a, b = rings[i0], rings[i1]
        ca, cb = a.mean(axis=0), b.mean(axis=0)
        out = 0.0
        for m in rings[i0 + 1:i1]:
            w = float(np.clip((m.mean(axis=0) - ca) @ (cb - ca)
                              / max((cb - ca) @ (cb - ca), 1e-300), 0, 1))
            out = max(out, float(np.linalg.norm((1 - w) * a + w * b - m, axis=1).max()))
        return out

    keep = list(range(len(rings)))
    while len(keep) > 2:
        dev, j = min((worst(keep[j - 1], keep[j + 1]), j) for j in range(1, len(keep) - 1))
        if dev > tol:
            break
        keep.pop(j)
    return keep


def helix_tube(params: dict, cell: float, ext=(0.0, 0.0)) -> Tube | None:
    """The tube of a ``helical`` set: its profile along the helix, its frame turning with it
    (``X`` the radial direction, as the sweeps stage measured the profile).

    The helix: ``C(t) = axis_point + r (cos t ref + sin t ref2) + k t d``, ``ref`` the radial
    direction of ``start``, ``ref2 = d x ref`` (``t`` counter-clockwise about ``d``), ``k =
    +pitch / 2 pi`` right-handed, ``-pitch / 2 pi`` left-handed; ``t`` runs from 0 by ``2 pi
    turns`` the way the profile's normal points (``w`` = +1 or -1), prolonged along the helix
    by ``ext`` (path lengths) at its ends.
    """
    prof = params.get("profile") or {}
    if not prof.get("closed"):
        return None
    a = np.asarray(params["axis_point"], dtype=np.float64)
    d = np.asarray(params["axis_direction"], dtype=np.float64)
    d = d / np.linalg.norm(d)
    start = np.asarray(params["start"], dtype=np.float64)
    r, pitch, turns = float(params["radius"]), float(params["pitch"]), float(params["turns"])
    if not (r > 0 and pitch > 0 and turns > 0):
        return None
    ap = a + ((start - a) @ d) * d  # the axis point at the start's height
    ref = start - ap
    ref = ref / np.linalg.norm(ref)
    ref2 = np.cross(d, ref)
    _, x_p, _, n = _plane(prof)
    k = (1.0 if params.get("handedness", "right") == "right" else -1.0) * pitch / (2 * math.pi)
    w = 1.0 if n @ (r * ref2 + k * d) >= 0 else -1.0
    per = math.hypot(r, k)  # path length per radian
    length = 2 * math.pi * turns * per
    m = int(min(MAX_STATIONS, max(8, math.ceil(length / (cell / STATIONS_PER_CELL)))))
    dth = (cell / STATIONS_PER_CELL) / per
    n0, n1 = (int(round(e / (dth * per))) for e in ext)
    th = w * np.concatenate([-dth * np.arange(n0, 0, -1), np.linspace(0.0, 2 * math.pi * turns, m),
                             2 * math.pi * turns + dth * np.arange(1, n1 + 1)])
    radial = np.cos(th)[:, None] * ref + np.sin(th)[:, None] * ref2
    C = ap + r * radial + (k * th)[:, None] * d
    T = w * (r * (-np.sin(th)[:, None] * ref + np.cos(th)[:, None] * ref2) + k * d)
    T = T / np.linalg.norm(T, axis=1, keepdims=True)
    X = radial - np.einsum("ij,ij->i", radial, T)[:, None] * T
    X = X / np.linalg.norm(X, axis=1, keepdims=True)
    Y = np.cross(T, X)
    # the stored profile's x at the start, at its angle to the radial frame there
    c0, s0 = float(x_p @ X[0]), float(x_p @ Y[0])
    Xr = c0 * X + s0 * Y
    Xr = Xr / np.linalg.norm(Xr, axis=1, keepdims=True)
    tube = Tube(C, T, Xr, np.cross(T, Xr), _halves(C), _centred(prof["points2d"]))
    tube.n_pre, tube.n_post = n0, n1
    # the helix from its new start: its radial direction and axis point there
    t0 = float(th[0])
    ref0 = math.cos(t0) * ref + math.sin(t0) * ref2
    tube.helix = {"axis_point": ap + k * t0 * d, "d": d, "ref": ref0,
                  "climb": float(np.sign(k * w)), "pitch": pitch,
                  "turns": turns + (n0 + n1) * dth / (2 * math.pi),
                  "left_handed": params.get("handedness", "right") != "right"}
    return tube


class ArcRevolve:
    """A profile revolved about an axis from ``lo`` by ``span`` radians (counter-clockwise
    about ``d`` from ``ref``); ``loop`` (k, 2) in (radius, height along ``d``)."""

    def __init__(self, a, d, ref, lo, span, loop):
        self.a, self.d = np.asarray(a, dtype=float), np.asarray(d, dtype=float)
        self.ref = np.asarray(ref, dtype=float)
        self.ref2 = np.cross(self.d, self.ref)
        self.lo, self.span = float(lo), float(span)
        self.loop = np.asarray(loop, dtype=float)

    def inside(self, pts: np.ndarray) -> np.ndarray:
        rel = np.asarray(pts, dtype=np.float64) - self.a
        z = rel @ self.d
        rad = rel - z[:, None] * self.d
        r = np.linalg.norm(rad, axis=1)
        th = np.arctan2(rad @ self.ref2, rad @ self.ref)
        ang = np.mod(th - self.lo, 2 * math.pi)
        out = ang <= self.span
        idx = np.flatnonzero(out)
        out[idx] = _in_polygon(np.stack([r[idx], z[idx]], axis=1), self.loop)
        return out


def revolve_arc(params: dict) -> ArcRevolve | None:
    """The partial revolution of a ``revolve`` set (None for a full turn or an open profile)."""
    angle = float(params.get("angle", 360.0))
    prof = params.get("profile") or {}
    if angle >= FULL_TURN_DEG or not prof.get("closed") or angle <= 0:
        return None
    a = np.asarray(params["axis_point"], dtype=np.float64)
    d = np.asarray(params["axis_direction"], dtype=np.float64)
    d = d / np.linalg.norm(d)
    ref = np.asarray(params["reference_direction"], dtype=np.float64)
    ref = ref - (ref @ d) * d
    ref = ref / np.linalg.norm(ref)
    o, x, _, n = _plane(prof)
    rel = pf.from_plane(prof["points2d"], o, n, x) - a
    z = rel @ d
    r = np.linalg.norm(rel - z[:, None] * d, axis=1)
    loop = np.stack([r, z], axis=1)
    if loop_area(loop) < 0:
        loop = loop[::-1]
    return ArcRevolve(a, d, ref, math.radians(float(params.get("start_angle", 0.0))),
                      math.radians(angle), loop)


def helix_meridian(tube: Tube, cell: float) -> dict | None:
    """The coil's section by the half-plane through the axis and the helix's start, for a
    Helix feature: ``{"plane", "loop" (k, 2) in (radius, height), "pitch", "height",
    "left_handed"}``. The section is taken one turn in, where it is whole, and moved back
    by a pitch. The Helix's axis (the sketch's V) points the way the coil climbs; its hand is
    the set's (a hand does not depend on which way the axis points).
    """
    hx = tube.helix
    ap, ref, pitch, turns = hx["axis_point"], hx["ref"], hx["pitch"], hx["turns"]
    if turns < 1.5:
        return None
    axis = hx["climb"] * hx["d"]
    r0 = float(np.linalg.norm(tube.centres[0] - ap - ((tube.centres[0] - ap) @ axis) * axis))
    reach = 1.6 * tube.reach
    lo = np.array([max(r0 - reach, 0.0), pitch - reach])
    hi = np.array([r0 + reach, pitch + reach])
    h = min(cell / 4, float((hi - lo).max()) / 40)
    nu, nv = (np.ceil((hi - lo) / h).astype(int) + 1)
    U, V = np.meshgrid(lo[0] + np.arange(nu) * h, lo[1] + np.arange(nv) * h, indexing="ij")
    pts = ap + U.reshape(-1, 1) * ref + V.reshape(-1, 1) * axis
    field = tube.inside(pts).reshape(nu, nv).astype(np.float64)
    loops = [q for q in contour_loops(field, lo, np.array([h, h])) if loop_area(q) > 0]
    if not loops:
        return None
    q = max(loops, key=loop_area) - np.array([0.0, pitch])
    if q[:, 0].min() <= 0 or np.ptp(q[:, 1]) >= pitch:
        return None
    # e_u = ref, e_v = axis: normal = e_u x e_v (the builder's frame, cad/body.py)
    plane = {"origin": ap.tolist(), "normal": np.cross(ref, axis).tolist(),
             "xdir": ref.tolist()}
    return {"plane": plane, "loop": q, "pitch": float(pitch), "height": float(pitch * turns),
            "left_handed": bool(hx["left_handed"])}


def set_solids(sets, points: np.ndarray, cell: float, occ: np.ndarray | None = None,
               slicer=None, faces=None) -> list[dict]:
    """Each usable set's solid on the grid ``points`` (k, 3) of a body (``cell``: its step;
    ``occ``: which points are inside the mesh, to prolong a sweep, loft or helix to its ends:
    the sets' sections stop short of the caps, by half a section step or more; ``slicer``: a
    :class:`slices.MeshSlicer` of the body, to move a sweep's path onto the mesh's section
    centroids, :func:`_recentred`; ``faces``: the body's face normals, centroids and areas,
    to fit a sweep's path to the mesh, :func:`_fitted`).

    Returns ``[{"set", "kind", "role", "idx", "sweep"}]``: the set's id and kind, ``"add"``
    or ``"cut"`` by its material, the indices of the points inside, and the FEATURE
    geometry (``type`` pipe / loft / revolve / helix, its ``plane`` and ``loop2d``, the
    ``path`` of a pipe, the ``sections`` of a loft, ``angle`` of a revolve, ``pitch`` /
    ``height`` / ``left_handed`` of a helix). Sets that are not enabled, whose material is
    unknown, that lie outside the body or whose solid cannot be made are left out.
    """
    out = []
    for st in sets or []:
        kind = st.get("kind")
        role = {"added": "add", "removed": "cut"}.get(st.get("material"))
        if role is None or not st.get("enabled", True):
            continue
        p = st.get("params") or {}
        try:
            solid, sweep = _solid(kind, p, cell, points, occ, slicer, faces)
        except (KeyError, TypeError, ValueError, ZeroDivisionError, FloatingPointError):
            solid, sweep = None, None
        if solid is None or sweep is None:
            continue
        with np.errstate(all="ignore"):
            idx = np.flatnonzero(solid.inside(points))
        if len(idx) < MIN_POINTS:
            continue
        out.append({"set": st.get("id"), "kind": kind, "role": role, "idx": idx,
                    "sweep": sweep})
    return out


def _iou(solid, points, occ) -> float:
    ins = solid.inside(points)
    union = np.count_nonzero(ins | occ)
    return np.count_nonzero(ins & occ) / union if union else 0.0


def _grow(make, points, occ, cell):
    """The tube ``make(ext)`` prolonged at each end, a grid cell at a time, while the cell's
    points in the prolongation are mostly inside the mesh (at most 1.5 profile sizes plus two
    cells); ``make((0, 0))`` without ``occ``."""
    tube = make((0.0, 0.0))
    if tube is None or occ is None:
        return tube
    most = 1.5 * 2 * tube.reach + 2 * cell
    big = make((most, most))
    ins, where = big.inside(points, stations=True)
    ext = []
    S = len(big.centres)
    for side in (0, 1):
        n = big.n_pre if side == 0 else big.n_post
        # station j cells out: j = 0 next to the set's own end
        sel = where >= 0
        st = where[sel]
        dist = (big.n_pre - 1 - st) if side == 0 else (st - (S - big.n_post))
        ok = (dist >= 0) & (dist < n)
        bins = dist[ok] // STATIONS_PER_CELL
        inside = occ[np.flatnonzero(sel)[ok]]
        nb = int(math.ceil(n / STATIONS_PER_CELL))
        cnt = np.bincount(bins, minlength=nb)[:nb]
        hit = np.bincount(bins, weights=inside, minlength=nb)[:nb]
        good = 0
        for b in range(nb):
            if cnt[b] == 0 or hit[b] < 0.5 * cnt[b]:
                break
            good = b + 1
        ext.append(min(good * cell, most))
    return make(tuple(ext))


def _recentred(p: dict, slicer, cell: float) -> dict:
    """A sweep set's params with its path moved onto the mesh's section centroids.

    The set's path is a smoothing spline through its sections' centroids; on a bent rod it ran
    0.2 mm (median) to 0.5 mm off the rod's centre line (r = 8), and the Pipe left slivers
    for Pads to fill. Here the mesh is cut across the path every profile size; the loop
    round each path point gives its area centroid, taken where the loop is the profile's
    (area within 20 %) and moves the point by less than a quarter of the profile's size (not
    at a junction with other material), half a profile size or more from the ends (a cut
    there took in the cap: the sample tube's pipe rippled at its end, IoU 0.944, 0.976 without);
    the path is the points moved by those offsets.
    """
    path = np.asarray(p.get("path") or [], dtype=np.float64)
    prof = p.get("profile") or {}
    if len(path) < 3 or not prof.get("closed"):
        return p
    q = np.asarray(prof["points2d"], dtype=np.float64)
    area = abs(loop_area(q))
    size = float(np.ptp(q, axis=0).max())
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    n = int(min(200, max(3, round(cum[-1] / max(0.5 * size, cell)) + 1)))
    s_at = np.linspace(0.0, cum[-1], n)
    P = np.stack([np.interp(s_at, cum, path[:, k]) for k in range(3)], axis=1)
    T = np.gradient(P, axis=0)
    T = T / np.maximum(np.linalg.norm(T, axis=1, keepdims=True), 1e-300)
    off = np.zeros_like(P)
    moved = 0
    for i in range(n):
        if s_at[i] < 0.5 * size or s_at[i] > cum[-1] - 0.5 * size:
            continue  # near an end a cut may take in the cap
        loops, _ = slicer.loops(P[i], T[i])
        x = np.cross(T[i], [1.0, 0.0, 0.0])
        if np.linalg.norm(x) < 0.5:
            x = np.cross(T[i], [0.0, 1.0, 0.0])
        x = x / np.linalg.norm(x)
        y = np.cross(T[i], x)
        best = None
        for lp in loops:
            uv = np.stack([(lp - P[i]) @ x, (lp - P[i]) @ y], axis=1)
            a = loop_area(uv)
            if abs(a) < 0.8 * area or abs(a) > 1.2 * area or not _in_polygon(
                    np.zeros((1, 2)), uv)[0]:
                continue
            c = _centroid(uv)
            if best is None or np.linalg.norm(c) < np.linalg.norm(best):
                best = c
        if best is not None and np.linalg.norm(best) < 0.25 * size:
            off[i] = best[0] * x + best[1] * y
            moved += 1
    if moved < 0.5 * n:
        return p
    return {**p, "path": (P + off).tolist()}


def _centroid(q: np.ndarray) -> np.ndarray:
    """Area centroid of a closed polygon (its points' mean when it has no area)."""
    x, y = q[:, 0], q[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = 0.5 * cr.sum()
    if abs(a) <= 1e-300:
        return q.mean(axis=0)
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * a)


#: A sweep's tube along its path fitted to the mesh (:func:`_fitted`) is kept unless it
#: agrees with the grid by this much less than the centroids' tube.
FIT_LOSS = 0.002


def _fitted(p: dict, tube, cell: float, points, occ, slicer, faces):
    """``(tube, fit)``: the sweep's tube along its path fitted to the mesh as lines and arcs
    (:func:`pathfit.refine_path`; its ends on the caps, where the mesh has them, else grown
    as before), when that agrees with the grid at least as well (to :data:`FIT_LOSS`); else
    the tube as it was and None (no fit) or False (a fit that agreed less). So the
    selection weighs the Pipe the builder will make
    (a bent rod's tube along its centroids missed slivers that Pads then filled)."""
    from freecad_pcs.engine.pathfit import refine_path

    r0 = 0.5 * float(np.ptp(np.asarray(tube.polys[0]), axis=0).max())
    fn, fc, fa = faces
    try:
        fit = refine_path(tube.centres, r0, slicer.v, fn, fc, fa)
    except (ValueError, np.linalg.LinAlgError, FloatingPointError):
        fit = None
    if fit is None:
        return tube, None
    p2 = dict(p, path=fit["path"])
    if all(fit["caps"]):
        new = sweep_tube(p2, cell, (0.0, 0.0))
    else:
        new = _grow(lambda e: sweep_tube(p2, cell, e), points, occ, cell)
    if new is None or _iou(new, points, occ) < _iou(tube, points, occ) - FIT_LOSS:
        return tube, False
    return new, fit


def _solid(kind, p, cell, points=None, occ=None, slicer=None, faces=None):
    if kind == "sweep":
        if slicer is not None:
            p = _recentred(p, slicer, cell)
        tube = _grow(lambda e: sweep_tube(p, cell, e), points, occ, cell)
        if tube is None:
            return None, None
        fit = None
        if slicer is not None and occ is not None and faces is not None:
            tube, fit = _fitted(p, tube, cell, points, occ, slicer, faces)
        # the path's points a profile size apart (at most 60): a B-spline through every
        # station's centre wiggles with their noise, and OCC's pipe then fails ("command not
        # done" on a bent rod whose path points were 2 mm apart, 6 mm thick)
        seg = np.linalg.norm(np.diff(tube.centres, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        gap = max(cum[-1] / 60.0, tube.reach)
        n_pts = max(2, int(round(cum[-1] / gap)) + 1)
        keep = np.unique(np.searchsorted(cum, np.linspace(0.0, cum[-1], n_pts)).clip(
            0, len(cum) - 1))
        path = fit["path"] if fit else tube.centres[keep].tolist()
        return tube, {"type": "pipe", "plane": _plane_dict(tube.centres[0], tube.T[0],
                                                           tube.X[0]),
                      "loop2d": tube.polys[0], "path": path, "fit": fit}
    if kind == "loft":
        tube = _grow(lambda e: loft_tube(p, cell, e), points, occ, cell)
        if tube is not None and occ is not None and len(tube.sections) > 2:
            # through fewer sections where the grid sees no difference (a linear taper: its
            # ends alone; a wing's varying profile keeps its sections)
            thin = _grow(lambda e: loft_tube(p, cell, e, thin=0.5 * cell), points, occ, cell)
            if thin is not None and len(thin.sections) < len(tube.sections) and \
                    _iou(thin, points, occ) >= _iou(tube, points, occ) - THIN_LOSS:
                tube = thin
        if tube is None:
            return None, None
        loops = loft_loops([q for _, q in tube.sections])
        if loops is None:
            return None, None
        secs = [{"plane": plane, "loop2d": q} for (plane, _), q in zip(tube.sections, loops)]
        return tube, {"type": "loft", "plane": secs[0]["plane"], "loop2d": secs[0]["loop2d"],
                      "sections": secs[1:], "corner": tube.corner}
    if kind == "revolve":
        arc = revolve_arc(p)
        if arc is None:
            return None, None
        rh = math.cos(arc.lo) * arc.ref + math.sin(arc.lo) * arc.ref2
        # e_u = rh (radius), e_v = d (axis): normal = e_u x e_v; the angle runs from e_u
        # towards e_w = e_v x e_u = d x rh, counter-clockwise about d, as the set's does
        return arc, {"type": "revolve", "plane": {"origin": arc.a.tolist(),
                                                  "normal": np.cross(rh, arc.d).tolist(),
                                                  "xdir": rh.tolist()},
                     "loop2d": arc.loop, "angle": math.degrees(arc.span)}
    if kind == "helical":
        tube = _grow(lambda e: helix_tube(p, cell, e), points, occ, cell)
        if tube is None:
            return None, None
        mer = helix_meridian(tube, cell)
        if mer is None:
            return None, None
        return tube, {"type": "helix", "plane": mer["plane"], "loop2d": mer["loop"],
                      "pitch": mer["pitch"], "height": mer["height"],
                      "left_handed": mer["left_handed"]}
    return None, None


def _plane_dict(origin, normal, xdir) -> dict:
    return {"origin": np.asarray(origin, dtype=float).tolist(),
            "normal": np.asarray(normal, dtype=float).tolist(),
            "xdir": np.asarray(xdir, dtype=float).tolist()}
