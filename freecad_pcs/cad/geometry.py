"""The one adapter between the engine's plain data and FreeCAD geometry.

Everything here converts: JSON-style lists and numpy arrays (the engine's result, see
``docs/result-schema.md``) into ``FreeCAD.Vector``, ``FreeCAD.Placement``, ``Part`` curves and
wires, and back. No document object is created here (that is :mod:`freecad_pcs.cad.make` and
:mod:`freecad_pcs.cad.build`).

A PROFILE's 2D frame is ``plane = {"origin", "normal", "xdir"}`` with ``ydir = normal x xdir``;
:func:`plane_placement` gives the placement that maps sketch coordinates ``(u, v, 0)`` to model
coordinates ``origin + u * xdir + v * ydir``.
"""

from __future__ import annotations

import math

import FreeCAD
import numpy as np
import Part

#: Relative tolerance (of a profile's size) under which a line counts as horizontal/vertical.
AXIS_TOLERANCE = 1e-3


def vec(v) -> FreeCAD.Vector:
    """Return ``FreeCAD.Vector`` of a length-2 or length-3 sequence (2D gets z = 0)."""
    a = [float(x) for x in v]
    if len(a) == 2:
        a.append(0.0)
    if len(a) != 3:
        raise ValueError(f"expected 2 or 3 coordinates, got {len(a)}: {v!r}")
    return FreeCAD.Vector(*a)


def as_array(points, dim: int = 3) -> np.ndarray:
    """Return ``(n, dim)`` float array of points (lists, arrays or ``FreeCAD.Vector``)."""
    if len(points) and isinstance(points[0], FreeCAD.Vector):
        points = [(p.x, p.y, p.z)[:dim] for p in points]
    a = np.asarray(points, dtype=np.float64)
    if a.size == 0:
        return a.reshape(0, dim)
    if a.ndim != 2 or a.shape[1] != dim:
        raise ValueError(f"expected ({dim}) points, got shape {a.shape}")
    return a


def unit(v, name: str = "vector") -> np.ndarray:
    """Return ``v`` normalised, (3,) float; ValueError naming ``name`` if it is zero."""
    a = np.asarray(v, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if not (n > 1e-12) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a non-zero finite 3-vector, got {list(a)}")
    return a / n


def perpendicular(n) -> np.ndarray:
    """Return a unit vector perpendicular to the unit vector ``n``."""
    n = unit(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    return unit(np.cross(n, helper))


def plane_frame(plane: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(origin, xdir, ydir, normal)`` of a PROFILE plane, orthonormalised.

    ``xdir`` is made perpendicular to ``normal`` (Gram-Schmidt); a missing or parallel
    ``xdir`` is replaced by an arbitrary perpendicular.
    """
    origin = np.asarray(plane.get("origin", (0, 0, 0)), dtype=np.float64).reshape(3)
    normal = unit(plane.get("normal", (0, 0, 1)), "plane normal")
    xdir = plane.get("xdir")
    x = perpendicular(normal) if xdir is None else np.asarray(xdir, dtype=np.float64).reshape(3)
    x = x - float(x @ normal) * normal
    if np.linalg.norm(x) < 1e-9:
        x = perpendicular(normal)
    x = unit(x, "plane xdir")
    y = np.cross(normal, x)
    return origin, x, y, normal


def frame_placement(origin, xdir, ydir, zdir) -> FreeCAD.Placement:
    """Return the placement whose local x, y, z axes are the given orthonormal vectors."""
    o, x, y, z = (np.asarray(v, dtype=np.float64).reshape(3) for v in (origin, xdir, ydir, zdir))
    m = FreeCAD.Matrix(
        x[0], y[0], z[0], o[0],
        x[1], y[1], z[1], o[1],
        x[2], y[2], z[2], o[2],
        0.0, 0.0, 0.0, 1.0,
    )
    return FreeCAD.Placement(m)


def plane_placement(plane: dict) -> FreeCAD.Placement:
    """Return the placement of a sketch on a PROFILE plane (sketch x = xdir, normal = z)."""
    return frame_placement(*plane_frame(plane))


def shape_box(shape):
    """The shape's tight bounding box: ``Shape.BoundBox`` is the box of its B-spline poles,
    which a swept surface's lie far outside (a 150 mm pipe: 4 m), and tolerances taken from
    it (a tessellation's, a probe's) were 30 times too coarse."""
    try:
        return shape.optimalBoundingBox()
    except (AttributeError, RuntimeError, Part.OCCError):
        return shape.BoundBox


def solid_measures(shape) -> tuple[float, float]:
    """``(Volume, Area)`` of ``shape``, each solid integrated once for all its placed copies.

    OCC integrates a shape's volume and area anew at every call, and a copy placed elsewhere
    (an App::Link of a repeated body: counter.unitsmm's five threaded screws) is the same
    solid moved: 4.5 s of the counter's report went to integrating the same screw five times
    over. A shape that is not a compound of solids only (loose faces) is measured whole.
    """
    solids = list(shape.Solids)
    if not solids or len(shape.Faces) != sum(len(s.Faces) for s in solids):
        return float(shape.Volume), float(shape.Area)
    seen: list = []  # [(solid, volume, area)], one per distinct solid
    volume = area = 0.0
    for solid in solids:
        for other, v, a in seen:
            # the same solid moved, the same way out (a reversed copy's volume is negative)
            if solid.isPartner(other) and solid.Orientation == other.Orientation:
                break
        else:
            v, a = float(solid.Volume), float(solid.Area)
            seen.append((solid, v, a))
        volume += v
        area += a
    return volume, area


def to_3d(plane: dict, points2d) -> np.ndarray:
    """Map ``(n, 2)`` profile coordinates to ``(n, 3)`` model coordinates."""
    o, x, y, _ = plane_frame(plane)
    p = as_array(points2d, 2)
    return o + p[:, :1] * x + p[:, 1:2] * y


def dedupe(points: np.ndarray, closed: bool, tol: float = 1e-9) -> np.ndarray:
    """Drop consecutive repeated points (and a closing repeat of the first point if closed)."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 2:
        return p
    scale = max(float(np.ptp(p, axis=0).max()), 1.0)
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > tol * scale
    p = p[keep]
    if closed and len(p) > 2 and np.linalg.norm(p[0] - p[-1]) <= tol * scale:
        p = p[:-1]
    return p


def simplify_polyline(points, closed: bool, tol: float) -> np.ndarray:
    """Ramer-Douglas-Peucker on a 3D polyline: the points within ``tol`` of the kept chords
    are dropped (a closed one keeps its first point and the point farthest from it)."""
    p = as_array(points, 3)
    if len(p) <= 3 or not tol > 0:
        return p
    if closed:
        far = int(np.argmax(np.linalg.norm(p - p[0], axis=1)))
        if far == 0:
            return p
        a = simplify_polyline(p[: far + 1], False, tol)
        b = simplify_polyline(np.vstack([p[far:], p[:1]]), False, tol)
        return np.vstack([a[:-1], b[:-1]])
    keep = np.zeros(len(p), dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = p[i], p[j]
        w = p[i + 1:j] - a
        ab = b - a
        L2 = float(ab @ ab)
        # squared distance to the chord's line: |w|^2 - (w . u)^2 (np.cross's overhead was
        # most of the sets' drawing: 1 s for busted.STL's five sets)
        ww = np.einsum("ij,ij->i", w, w)
        d2 = ww if L2 == 0 else ww - (w @ ab) ** 2 / L2
        k = int(np.argmax(d2))
        if d2[k] > tol * tol:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return p[keep]


def polyline_wire(points, closed: bool) -> Part.Wire | None:
    """Return a ``Part.Wire`` polyline through ``(n, 3)`` points, or None if < 2 distinct points."""
    p = dedupe(as_array(points, 3), closed)
    if len(p) < 2 or (closed and len(p) < 3):
        return None
    vs = [vec(q) for q in p]
    if closed:
        vs.append(vs[0])
    return Part.makePolygon(vs)


def compound(shapes) -> Part.Compound:
    """Return a ``Part.Compound`` of the non-None shapes (an empty compound if there are none)."""
    return Part.Compound([s for s in shapes if s is not None])


def profile_size(profile: dict) -> float:
    """Return a length scale of a PROFILE (bounding-box diagonal of its 2D points, >= 1e-9)."""
    pts = profile.get("points2d") or []
    prim = profile.get("primitive") or {}
    if prim.get("type") == "circle":
        return max(2.0 * float(prim.get("radius", 0.0)), 1e-9)
    if len(pts) >= 2:
        a = as_array(pts, 2)
        return max(float(np.linalg.norm(np.ptp(a, axis=0))), 1e-9)
    if prim.get("type") == "polygon":
        ends = [s["start"] for s in prim.get("segments", [])]
        if len(ends) >= 2:
            return max(float(np.linalg.norm(np.ptp(as_array(ends, 2), axis=0))), 1e-9)
    return 1.0


# -- B-splines ----------------------------------------------------------------------------


def compress_knots(knots, mults=None) -> tuple[list[float], list[int]]:
    """Return OCC-style distinct knots and multiplicities.

    Accepts either OCC form (distinct ``knots`` with ``mults``) or a full knot vector with
    repeats (``mults`` None or of another length, as scipy writes it).
    """
    k = [float(x) for x in knots]
    if mults is not None and len(mults) == len(k) and all(
        b > a for a, b in zip(k[:-1], k[1:])
    ):
        return k, [int(m) for m in mults]
    uniq, mult = [], []
    span = max(abs(k[-1] - k[0]), 1e-300) if k else 1.0
    for x in k:
        if uniq and abs(x - uniq[-1]) <= 1e-12 * span:
            mult[-1] += 1
        else:
            uniq.append(x)
            mult.append(1)
    return uniq, mult


def bspline_from_dict(bs: dict) -> Part.BSplineCurve:
    """Return the 2D (z = 0) ``Part.BSplineCurve`` of a PROFILE's ``bspline`` block.

    Raises ValueError (or OCC's Part.OCCError) when the block is inconsistent.
    """
    poles = [vec(p) for p in bs["poles2d"]]
    degree = int(bs.get("degree", 3))
    periodic = bool(bs.get("periodic", False))
    knots, mults = compress_knots(bs["knots"], bs.get("mults"))
    if len(poles) < 2:
        raise ValueError(f"a B-spline needs >= 2 poles, got {len(poles)}")
    curve = Part.BSplineCurve()
    curve.buildFromPolesMultsKnots(poles, mults, knots, periodic, degree)
    return curve


def interpolate_bspline(points, closed: bool) -> Part.BSplineCurve:
    """Return a cubic ``Part.BSplineCurve`` interpolating the points (periodic if closed)."""
    dim = len(points[0]) if len(points) else 3
    p = dedupe(as_array(points, dim), closed)
    need = 3 if closed else 2
    if len(p) < need:
        raise ValueError(f"need >= {need} distinct points to interpolate, got {len(p)}")
    curve = Part.BSplineCurve()
    curve.interpolate(Points=[vec(q) for q in p], PeriodicFlag=bool(closed))
    return curve


def curve_deviation(curve, points2d, samples: int = 24) -> float:
    """Return the largest distance from (up to ``samples``) 2D points to a curve in z = 0."""
    p = as_array(points2d, 2)
    if len(p) == 0:
        return 0.0
    idx = np.unique(np.linspace(0, len(p) - 1, min(samples, len(p))).round().astype(int))
    worst = 0.0
    edge = curve.toShape()
    for i in idx:
        v = Part.Vertex(vec(p[i]))
        worst = max(worst, float(edge.distToShape(v)[0]))
    return worst


def profile_bspline(profile: dict) -> tuple[Part.BSplineCurve, str]:
    """Return ``(curve, how)`` for a PROFILE drawn as one B-spline in its 2D frame.

    ``how`` is ``"poles"`` when the engine's ``bspline`` block was used and fits the profile's
    ``points2d`` (within 5 % of the profile size), else ``"interpolated"`` (through
    ``points2d``).
    """
    closed = bool(profile.get("closed", True))
    pts = profile.get("points2d") or []
    bs = profile.get("bspline")
    if bs and bs.get("poles2d") and bs.get("knots"):
        try:
            curve = bspline_from_dict(bs)
        except (ValueError, TypeError, KeyError, Part.OCCError, RuntimeError):
            curve = None
        if curve is not None and (
            not pts or curve_deviation(curve, pts) <= 0.05 * profile_size(profile)
        ):
            return curve, "poles"
    if not pts:
        raise ValueError("profile has neither a usable bspline nor points2d")
    return interpolate_bspline(pts, closed), "interpolated"


def path_bspline(path) -> Part.BSplineCurve:
    """Return a B-spline interpolating an ordered 3D path (at least 2 distinct points)."""
    p = dedupe(as_array(path, 3), closed=False)
    if len(p) < 2:
        raise ValueError(f"a sweep path needs >= 2 distinct points, got {len(p)}")
    if len(p) == 2:
        return Part.LineSegment(vec(p[0]), vec(p[1])).toBSpline()
    curve = Part.BSplineCurve()
    curve.interpolate(Points=[vec(q) for q in p])
    return curve


# -- 2D arcs ------------------------------------------------------------------------------


def arc_angles(center, start, end, ccw: bool) -> tuple[float, float, bool]:
    """Return ``(a0, a1, reversed)`` of a sketch arc from ``start`` to ``end`` about ``center``.

    FreeCAD arcs run counter-clockwise from ``a0`` to ``a1``: for a clockwise arc the arc is
    built from ``end`` to ``start`` and ``reversed`` is True (its start vertex, position 1, is
    then the segment's end).
    """
    c = np.asarray(center, dtype=np.float64)
    s = np.asarray(start, dtype=np.float64) - c
    e = np.asarray(end, dtype=np.float64) - c
    a_s, a_e = math.atan2(s[1], s[0]), math.atan2(e[1], e[0])
    if ccw:
        a0, a1, rev = a_s, a_e, False
    else:
        a0, a1, rev = a_e, a_s, True
    while a1 <= a0 + 1e-12:
        a1 += 2.0 * math.pi
    return a0, a1, rev


def rgb(color: str) -> tuple[float, float, float]:
    """Return ``(r, g, b)`` floats in 0..1 of ``'#rrggbb'``; ValueError if malformed."""
    h = str(color).strip().lstrip("#")
    if len(h) != 6:
        raise ValueError(f"colour must be '#rrggbb', got {color!r}")
    return tuple(int(h[k:k + 2], 16) / 255.0 for k in (0, 2, 4))
