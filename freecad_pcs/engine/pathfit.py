"""A pipe's planar path as lines and arcs fitted to the mesh itself, its ends on the caps.

The path of a pipe set is a chain of its sections' centroids (:mod:`setcands`). On a CAD
tessellation those centroids are biased where the tube bends (the facets are chords of the
bend, so a section's centroid sits inside the true centre line: a bend of R 30 came back as
29.65), and the ends stop where the grid says the mesh ends (half a cell off). A designer's
path is lines and arcs with round values, so here:

1. the centroid path is cut into lines and arcs (:func:`segment.segment_path`, loosely);
2. each piece's carrier is fitted again to the mesh vertices round it, as the surface the
   piece sweeps: a cylinder about a line in the path's plane, a torus about an arc (the
   vertices of a CAD export lie on those surfaces exactly; a scan's average out);
3. consecutive carriers meet at their tangent point (or corner), and each end is moved onto
   the flat cap the mesh has there (faces square to the path), if it has one.

:func:`refine_path` returns the chain in the path's plane (SEG dicts as
:func:`segment.segment_path`'s), the plane, the path as points along the chain, and the fit
residuals, which give the values' uncertainty for snapping (:func:`segment.snap_path`).
Pure numpy / scipy.
"""

from __future__ import annotations

import math

import numpy as np

from freecad_pcs.engine.profiles import _segment_distances
from freecad_pcs.engine.segment import (TANGENT_DEG, _direction, _join_angle, _junction,
                                        _on_carrier, segment_path)

#: Out-of-plane tolerance of a planar path, in its size (as the builder's).
PLANAR = 1e-3
#: Tolerance of the first, loose cut into pieces, in the path's size: the pieces are fitted
#: to the mesh afterwards, so they only need the right kinds and rough extents.
SEGMENT_TOL = 3e-3
#: Vertices within this many tube radii of the path are the tube's.
NEAR = 1.4
#: A vertex is fitted when its distance to the first carrier is within this share of the
#: radius of the tube's radius (not a cap's, nor a neighbour's).
ON_TUBE = 0.25
#: Fewest vertices a piece is fitted to; fewer keep the centroids' carrier.
MIN_VERTICES = 8
#: A cap: faces whose normal is within acos(CAP_COS) of the path's end tangent.
CAP_COS = 0.999
#: Largest RMS of the fitted surfaces' residuals, in tube radii, for the refit to be used.
MAX_RMS = 0.05


def path_frame(p) -> tuple | None:
    """``(origin, xdir, ydir, normal)`` of a planar path (``(k, 3)`` points): origin its first
    point (in the plane), xdir its chord; None when it is 3D (out of its plane by more than
    :data:`PLANAR` of its size) or a straight line (any plane holds it). The builder's
    ``pipeloft.path_plane`` is this."""
    p = np.asarray(p, dtype=np.float64)
    size = float(np.linalg.norm(np.ptp(p, axis=0)))
    if not size > 0:
        return None
    c = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - c, full_matrices=False)
    if float(np.abs((p - c) @ vt[1]).max()) <= PLANAR * size:
        return None
    n = vt[2]
    if float(np.abs((p - c) @ n).max()) > PLANAR * size:
        return None
    o = p[0] - float((p[0] - c) @ n) * n
    x = p[-1] - p[0]
    x = x - (x @ n) * n
    if np.linalg.norm(x) <= 1e-9 * size:
        x = vt[0]
    x = x / np.linalg.norm(x)
    return o, x, np.cross(n, x), n


def _fit_piece(kind, car, uvw: np.ndarray, r0: float):
    """A piece's carrier and tube radius fitted to vertices ``uvw`` (plane coordinates):
    ``(carrier, w0, r, residuals)`` or None."""
    from scipy.optimize import least_squares

    uv, w = uvw[:, :2], uvw[:, 2]
    if kind == "line":
        d = car[2]
        nrm = np.array([-d[1], d[0]])
        x0 = [math.atan2(d[1], d[0]), float(car[1] @ nrm), 0.0, r0]

        def res(x):
            nn = np.array([-math.sin(x[0]), math.cos(x[0])])
            return np.hypot(uv @ nn - x[1], w - x[2]) - x[3]
    else:
        x0 = [float(car[1][0]), float(car[1][1]), float(car[2]), 0.0, r0]

        def res(x):
            rho = np.hypot(uv[:, 0] - x[0], uv[:, 1] - x[1])
            return np.hypot(rho - x[2], w - x[3]) - x[4]
    try:
        sol = least_squares(res, x0, method="lm")
    except (ValueError, np.linalg.LinAlgError):
        return None
    x = sol.x
    if not np.all(np.isfinite(x)):
        return None
    if kind == "line":
        # the line {P: P . nn = c}; its point: the old carrier's projected onto it
        nn = np.array([-math.sin(x[0]), math.cos(x[0])])
        point = car[1] - (float(car[1] @ nn) - x[1]) * nn
        d_new = np.array([math.cos(x[0]), math.sin(x[0])])
        if d_new @ car[2] < 0:
            d_new = -d_new
        return ("line", point, d_new, car[3]), float(x[2]), abs(float(x[3])), sol.fun
    return (("arc", np.array([x[0], x[1]]), abs(float(x[2])), car[3], car[4]), float(x[3]),
            abs(float(x[4])), sol.fun)


def _cap(end3d: np.ndarray, t_out: np.ndarray, r: float, fn, fc, fa) -> float | None:
    """How far along ``t_out`` the flat cap at a path end lies (area-weighted), or None
    (no faces square to the path within the tube's reach)."""
    square = np.abs(fn @ t_out) >= CAP_COS
    if not square.any():
        return None
    rel = fc[square] - end3d
    along = rel @ t_out
    across = np.linalg.norm(rel - np.outer(along, t_out), axis=1)
    near = (across <= 1.05 * r) & (np.abs(along) <= 2.0 * r)
    if not near.any():
        return None
    a = fa[square][near]
    return float(np.average(along[near], weights=a))


def refine_path(path, r0: float, v, fn, fc, fa) -> dict | None:
    """A pipe path (``(k, 3)`` points) as lines and arcs fitted to the mesh; None when it is
    not planar, is straight, or the mesh does not fit lines and arcs (a free-form path).

    ``r0``: the tube's radius (half its profile's size); ``v``: the mesh vertices; ``fn`` /
    ``fc`` / ``fa``: its face normals, centroids, areas (for the caps).

    Returns ``{"plane": {"origin", "normal", "xdir"}, "segments": [SEG, ...], "points2d": the
    centroid path in that plane, "path": (m, 3) points along the chain, "sigma": RMS of the
    fitted surfaces' residuals, "radius": the tube's fitted radius, "caps": [start, end]
    (whether each end is on a cap), "vertices": fitted}``.
    """
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 3 or not r0 > 0:
        return None
    fr = path_frame(p)
    if fr is None:
        return None
    o, x, y, n = fr
    size = float(np.linalg.norm(np.ptp(p, axis=0)))
    q = np.stack([(p - o) @ x, (p - o) @ y], axis=1)
    prim = segment_path(q, SEGMENT_TOL * size)
    if prim is None:
        return None
    segs = prim["segments"]
    # the vertices round the tube, in plane coordinates
    lo, hi = p.min(axis=0) - NEAR * r0, p.max(axis=0) + NEAR * r0
    vv = np.asarray(v, dtype=np.float64)
    box = np.all((vv >= lo) & (vv <= hi), axis=1)
    rel = vv[box] - o
    uvw = np.stack([rel @ x, rel @ y, rel @ n], axis=1)
    dist = np.stack([_segment_distances(uvw[:, :2], [sg]) for sg in segs], axis=1)
    owner = np.argmin(dist, axis=1)
    d3 = np.hypot(dist[np.arange(len(owner)), owner], uvw[:, 2])
    on = np.abs(d3 - r0) <= ON_TUBE * r0
    # the pieces' first carriers (from the centroids), as segment_path found them
    cars = []
    for sg in segs:
        a, b = np.asarray(sg["start"]), np.asarray(sg["end"])
        pts = np.stack([a, b])
        if sg["type"] == "line":
            d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-300)
            cars.append(("line", a, d, pts))
        else:
            cars.append(("arc", np.asarray(sg["center"], dtype=float), float(sg["radius"]),
                         pts, bool(sg["ccw"])))
    new, w0s, radii, resid, used = [], [], [], [], 0
    for k, (sg, car) in enumerate(zip(segs, cars)):
        sel = on & (owner == k)
        fit = _fit_piece(sg["type"], car, uvw[sel], r0) if sel.sum() >= MIN_VERTICES else None
        if fit is None:
            new.append(car)
            continue
        new.append(fit[0])
        w0s.append(fit[1])
        radii.append(fit[2])
        resid.append(fit[3])
        used += int(sel.sum())
    if not resid:
        return None
    res_all = np.concatenate(resid)
    sigma = float(np.sqrt(np.mean(res_all ** 2)))
    radius = float(np.median(radii))
    if not sigma <= MAX_RMS * radius:
        return None
    # the chain: consecutive carriers joined, the ends projected, then moved onto the caps
    joins = [_junction(new[k], new[k + 1], size, TANGENT_DEG[1]) for k in range(len(new) - 1)]
    if any(j is None or not np.all(np.isfinite(j)) for j in joins):
        return None
    ends = [_on_carrier(new[0], q[0]), _on_carrier(new[-1], q[-1])]
    w0 = float(np.mean(w0s))
    o3 = o + w0 * n
    caps = [False, False]

    def to3(u):
        return o3 + u[0] * x + u[1] * y

    out = []
    points = [ends[0]] + [np.asarray(j, dtype=float) for j in joins] + [ends[1]]
    for k, car in enumerate(new):
        a, b = points[k], points[k + 1]
        if np.linalg.norm(b - a) <= 1e-9 * size:
            return None
        out.append({"type": "line", "start": a.tolist(), "end": b.tolist()} if car[0] == "line"
                   else {"type": "arc", "start": a.tolist(), "end": b.tolist(),
                         "center": np.asarray(car[1]).tolist(), "radius": float(car[2]),
                         "ccw": bool(car[4])})
    for side in (0, 1):
        sg = out[0] if side == 0 else out[-1]
        end2 = np.asarray(sg["start"] if side == 0 else sg["end"], dtype=float)
        if sg["type"] != "line":
            continue  # a cap on an arc's end would turn it: left where the grid put it
        d2 = np.subtract(sg["end"], sg["start"])
        d2 = d2 / np.linalg.norm(d2)
        t2 = -d2 if side == 0 else d2
        t3 = t2[0] * x + t2[1] * y
        shift = _cap(to3(end2), t3, radius, fn, fc, fa)
        if shift is None or abs(shift) > 2.0 * radius:
            continue
        moved = end2 + shift * t2
        length = float(np.linalg.norm(np.subtract(sg["end"], sg["start"])))
        if (shift < 0 and -shift >= 0.9 * length):
            continue
        sg["start" if side == 0 else "end"] = moved.tolist()
        caps[side] = True
    for k in range(len(out) - 1):
        out[k]["tangent"] = bool(_join_angle(out[k], out[k + 1]) <= TANGENT_DEG[1])
    out[-1]["tangent"] = False
    # the centroids must not be far from the new chain (a wrong cut into pieces)
    if float(_segment_distances(q, out).max()) > 0.5 * radius:
        return None
    # the sketch a designer draws: the path starts at the origin, along +x
    start = np.asarray(out[0]["start"], dtype=float)
    d = _direction(out[0], False)
    rot = np.array([[d[0], d[1]], [-d[1], d[0]]])  # turns d onto +x

    def moved(u):
        return (rot @ (np.asarray(u, dtype=float) - start)).tolist()

    for sg in out:
        for key in ("start", "end", "center"):
            if key in sg:
                sg[key] = moved(sg[key])
    q = np.array([moved(u) for u in q])
    x_new = d[0] * x + d[1] * y
    plane = {"origin": to3(start).tolist(), "normal": n.tolist(), "xdir": x_new.tolist()}
    return {"plane": plane, "segments": out, "points2d": q.tolist(),
            "path": chain_points(out, plane, 0.5 * radius), "sigma": sigma,
            "radius": radius, "caps": caps, "vertices": used}


def chain_points(segments, plane: dict, step: float) -> list:
    """Points along a chain of SEGs in ``plane`` (3D, as :func:`refine_path`'s ``path``)."""
    o = np.asarray(plane["origin"], dtype=float)
    n = np.asarray(plane["normal"], dtype=float)
    x = np.asarray(plane["xdir"], dtype=float)
    y = np.cross(n, x)
    return [(o + u[0] * x + u[1] * y).tolist() for u in _sample(segments, step)]


def _sample(segments, step: float) -> np.ndarray:
    """2D points along the chain: each line's ends, an arc every few degrees."""
    out = [np.asarray(segments[0]["start"], dtype=float)]
    for sg in segments:
        a, b = np.asarray(sg["start"], dtype=float), np.asarray(sg["end"], dtype=float)
        if sg["type"] == "line":
            k = max(1, int(math.ceil(np.linalg.norm(b - a) / max(step, 1e-300))))
            for t in np.linspace(0.0, 1.0, k + 1)[1:]:
                out.append(a + t * (b - a))
            continue
        c = np.asarray(sg["center"], dtype=float)
        a0 = math.atan2(a[1] - c[1], a[0] - c[0])
        a1 = math.atan2(b[1] - c[1], b[0] - c[0])
        sweep = (a1 - a0) % (2 * math.pi) if sg["ccw"] else -((a0 - a1) % (2 * math.pi))
        k = max(4, int(math.ceil(abs(math.degrees(sweep)) / 5.0)))
        r = float(sg["radius"])
        for t in np.linspace(0.0, 1.0, k + 1)[1:]:
            ang = a0 + t * sweep
            out.append(c + r * np.array([math.cos(ang), math.sin(ang)]))
        out[-1] = b
    return np.asarray(out)
