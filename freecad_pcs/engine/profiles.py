"""Planar profiles of a sweep: frames, resampling, start-point alignment, B-splines, primitives.

A *profile* is one section curve written in 2D coordinates of its own plane (``origin``,
``normal``, ``xdir``; ``ydir = normal x xdir``), as in the PROFILE block of
``docs/result-schema.md``. This module works on those 2D curves only; the set-level logic
(which sections, which frames, which kind) is in :mod:`freecad_pcs.engine.sweeps`.

* :func:`resample_closed` / :func:`resample_open` put ``n`` points equally spaced along the arc
  length, a closed curve from a (fractional) start arc length.
* :func:`align_closed` gives a closed profile the same direction (counter-clockwise in its
  frame) and the start point that best matches a reference profile: the peak of the circular
  cross-correlation ``ifft(fft(z) * conj(fft(z_ref)))`` of the curves as complex numbers (the
  same trick as :mod:`~freecad_pcs.engine.similarity`), refined to a fraction of a sample, so
  iso-parameter lines of a loft line up (paper Sec. 7.3).
* :func:`fit_bspline_profiles` fits cubic B-splines with one knot vector shared by all the
  profiles of a set and returns them in FreeCAD's ``(poles, mults, knots)`` form
  (see :func:`bspline_to_scipy` for the exact convention).
* :func:`fit_primitive` recognises a circle, or a closed chain of lines and arcs (rectangle,
  slot, polygon) so the CAD layer can build a dimensioned sketch.

The module imports only numpy and scipy.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import BSpline

#: Points per stored profile (``points2d``), as the paper resamples every PCS to one count.
N_PROFILE_POINTS = 100
#: Points of the fine resampling used for alignment, means and primitive recognition.
N_FINE_POINTS = 256
#: Candidate pole counts of a closed profile's periodic B-spline, smallest first.
POLE_COUNTS = (8, 12, 16, 24, 32, 48, 64)
#: Accepted RMS B-spline fit error, relative to the profile size (RMS radius).
BSPLINE_TOL = 0.002
#: Circle primitive: largest RMS radial residual relative to the radius.
CIRCLE_TOL = 0.01
#: Circle primitive: largest single radial residual relative to the radius.
CIRCLE_MAX_TOL = 0.04
#: Turning over a baseline of 2 % of the perimeter that makes a corner (degrees).
CORNER_DEG = 30.0
#: A corner is concentrated: turning at the baseline >= this share of it at twice the baseline.
CORNER_CONCENTRATION = 0.7
#: Line/arc piece of a polygon: largest deviation relative to the profile size.
PIECE_TOL = 0.012
#: Piece tolerance is at least this multiple of the profile's noise (:func:`noise_level`).
NOISE_FACTOR = 4.0
#: Whole polygon: largest RMS deviation relative to the profile size.
POLYGON_RMS_TOL = 0.006
#: Most segments a polygon primitive may have.
MAX_SEGMENTS = 12
#: Angle tolerance for "perpendicular" / "parallel" when naming rectangles and slots (deg).
RIGHT_ANGLE_TOL = 3.0
#: An arc whose radius exceeds this multiple of the profile size is treated as a line.
MAX_ARC_RADIUS = 20.0


# --------------------------------------------------------------------------------------------
# frames and resampling
# --------------------------------------------------------------------------------------------


def unit(v) -> np.ndarray:
    """``v / |v|`` for a (3,) or (2,) vector; raises ``ValueError`` for a zero vector."""
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if not n > 0:
        raise ValueError(f"cannot normalise the zero vector {v}")
    return v / n


def default_xdir(normal) -> np.ndarray:
    """A unit vector perpendicular to ``normal``: the world axis least aligned with it, projected.

    Parameters
    ----------
    normal : (3,) float

    Returns
    -------
    (3,) float
    """
    n = unit(normal)
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    return unit(axis - (axis @ n) * n)


def rotation_minimizing_frames(points, tangents, normal0) -> np.ndarray:
    """Normals (m, 3) of rotation-minimising frames by double reflection (Wang et al. 2008):
    ``normal0`` made perpendicular to the first tangent and carried along the polyline
    ``points`` (m, 3) with its ``tangents`` (m, 3) (the samples' tubes, the composition's
    swept candidates)."""
    x = np.asarray(points, dtype=np.float64)
    t = _unit_rows(np.asarray(tangents, dtype=np.float64))
    r = np.empty_like(x)
    n0 = np.asarray(normal0, dtype=np.float64).reshape(3)
    r[0] = _unit_rows(n0 - (n0 @ t[0]) * t[0])
    for i in range(len(x) - 1):
        v1 = x[i + 1] - x[i]
        c1 = v1 @ v1
        if c1 < 1e-300:
            r[i + 1] = r[i]
            continue
        rl = r[i] - (2.0 / c1) * (v1 @ r[i]) * v1
        tl = t[i] - (2.0 / c1) * (v1 @ t[i]) * v1
        v2 = t[i + 1] - tl
        c2 = v2 @ v2
        ri = rl - (2.0 / c2) * (v2 @ rl) * v2 if c2 > 1e-300 else rl
        ri = ri - (ri @ t[i + 1]) * t[i + 1]
        r[i + 1] = _unit_rows(ri)
    return r


def _unit_rows(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def to_plane(points, origin, normal, xdir) -> np.ndarray:
    """2D coordinates of 3D points in the plane frame (``ydir = normal x xdir``).

    Parameters
    ----------
    points : (k, 3) float
    origin, normal, xdir : (3,) float
        ``normal`` and ``xdir`` unit and perpendicular.

    Returns
    -------
    (k, 2) float
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(origin, dtype=float)
    xdir = np.asarray(xdir, dtype=np.float64)
    ydir = np.cross(normal, xdir)
    return np.column_stack([p @ xdir, p @ ydir])


def from_plane(points2d, origin, normal, xdir) -> np.ndarray:
    """3D points of 2D plane coordinates, the inverse of :func:`to_plane`, (k, 3) float."""
    q = np.asarray(points2d, dtype=np.float64).reshape(-1, 2)
    xdir = np.asarray(xdir, dtype=np.float64)
    ydir = np.cross(normal, xdir)
    return np.asarray(origin, dtype=np.float64) + np.outer(q[:, 0], xdir) + np.outer(q[:, 1],
                                                                                     ydir)


def _arclength(p: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray]:
    q = np.vstack([p, p[:1]]) if closed else p
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    return q, np.concatenate([[0.0], np.cumsum(seg)])


def resample_closed(points, n: int = N_PROFILE_POINTS, start: float = 0.0) -> np.ndarray:
    """``n`` points equally spaced along a closed polyline, the first at arc length ``start``.

    Parameters
    ----------
    points : (k, d) float
        The polyline, last point not repeating the first.
    n : int
    start : float
        Arc length (any real; taken modulo the perimeter) of the first output point.

    Returns
    -------
    (n, d) float
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError(f"need at least 2 points of shape (k, d), got {p.shape}")
    q, s = _arclength(p, True)
    total = s[-1]
    if not total > 0:
        return np.repeat(p[:1], n, axis=0)
    t = np.mod(start + np.arange(n) * (total / n), total)
    return np.stack([np.interp(t, s, q[:, k]) for k in range(p.shape[1])], axis=1)


def resample_open(points, n: int = N_PROFILE_POINTS) -> np.ndarray:
    """``n`` points equally spaced along an open polyline, both ends kept, (n, d) float."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError(f"need at least 2 points of shape (k, d), got {p.shape}")
    q, s = _arclength(p, False)
    if not s[-1] > 0:
        return np.repeat(p[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, q[:, k]) for k in range(p.shape[1])], axis=1)


def signed_area(points2d) -> float:
    """Shoelace area of a closed 2D polygon, positive when counter-clockwise."""
    p = np.asarray(points2d, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def profile_size(points2d) -> float:
    """RMS distance of equally spaced profile points from their mean: the profile's size."""
    p = np.asarray(points2d, dtype=np.float64)
    return float(np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1).mean()))


# --------------------------------------------------------------------------------------------
# alignment
# --------------------------------------------------------------------------------------------


def canonical_start(points2d) -> float:
    """Arc length of the point where the ray from the centroid along +x leaves a closed profile.

    Parameters
    ----------
    points2d : (k, 2) float
        Closed, counter-clockwise polyline.

    Returns
    -------
    float
        Arc length from ``points2d[0]``.
    """
    p = np.asarray(points2d, dtype=np.float64)
    q, s = _arclength(p, True)
    c = resample_closed(p, N_FINE_POINTS).mean(axis=0)
    a, b = q[:-1] - c, q[1:] - c
    # segments crossing the +x ray: y changes sign and the crossing has x > 0
    cross = (a[:, 1] <= 0) & (b[:, 1] > 0) | (a[:, 1] > 0) & (b[:, 1] <= 0)
    best, best_x = 0.0, -np.inf
    for k in np.flatnonzero(cross):
        f = a[k, 1] / (a[k, 1] - b[k, 1])
        x = a[k, 0] + f * (b[k, 0] - a[k, 0])
        if x > best_x:
            best_x, best = x, s[k] + f * (s[k + 1] - s[k])
    return float(best)


def align_closed(points2d, reference=None, n: int = N_FINE_POINTS) -> np.ndarray:
    """Resample a closed profile counter-clockwise with its start matched to ``reference``.

    The best cyclic shift maximises ``Re sum z_k conj(r_k)`` over the centred curves as complex
    numbers (both already in a common, transported frame, so no rotation is allowed); all shifts
    come from one FFT cross-correlation, and the peak is refined by a parabola to a fraction of
    a sample before the final resampling.

    Parameters
    ----------
    points2d : (k, 2) float
        Closed polyline in its plane frame.
    reference : (n, 2) float, optional
        An aligned profile of the same count; without it the start is
        :func:`canonical_start` (the +x ray from the centroid).
    n : int

    Returns
    -------
    (n, 2) float
    """
    p = np.asarray(points2d, dtype=np.float64)
    if signed_area(p) < 0:
        p = p[::-1]
    if reference is None:
        return resample_closed(p, n, canonical_start(p))
    ref = np.asarray(reference, dtype=np.float64)
    if ref.shape != (n, 2):
        raise ValueError(f"reference must have shape ({n}, 2), got {ref.shape}")
    r = resample_closed(p, n)
    z = (r[:, 0] - r[:, 0].mean()) + 1j * (r[:, 1] - r[:, 1].mean())
    zr = (ref[:, 0] - ref[:, 0].mean()) + 1j * (ref[:, 1] - ref[:, 1].mean())
    # corr[s] = sum_k z[k + s] conj(zr[k])
    corr = np.fft.ifft(np.fft.fft(z) * np.conj(np.fft.fft(zr))).real
    k = int(np.argmax(corr))
    y0, y1, y2 = corr[(k - 1) % n], corr[k], corr[(k + 1) % n]
    den = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    perim = _arclength(p, True)[1][-1]
    return resample_closed(p, n, (k + float(np.clip(frac, -0.5, 0.5))) * perim / n)


def align_open(points2d, reference=None, n: int = N_FINE_POINTS) -> np.ndarray:
    """Resample an open profile, reversed when that matches ``reference`` (or +x) better.

    Parameters
    ----------
    points2d : (k, 2) float
    reference : (n, 2) float, optional
    n : int

    Returns
    -------
    (n, 2) float
    """
    r = resample_open(points2d, n)
    if reference is None:
        return r if r[-1, 0] - r[0, 0] >= 0 else r[::-1].copy()
    ref = np.asarray(reference, dtype=np.float64)
    fwd = np.sum((r - r.mean(0)) * (ref - ref.mean(0)))
    rev = np.sum((r[::-1] - r.mean(0)) * (ref - ref.mean(0)))
    return r if fwd >= rev else r[::-1].copy()


def procrustes_2d(a, b) -> tuple[float, float, float]:
    """Procrustes comparison of two profiles with known point correspondence.

    Parameters
    ----------
    a, b : (n, 2) float
        Corresponding points (aligned profiles).

    Returns
    -------
    disparity : float
        ``1 - (sum of singular values)^2`` of the centred, unit-size curves (0 = same shape),
        reflections not allowed; as ``scipy.spatial.procrustes``.
    angle_deg : float
        Rotation taking ``a`` onto ``b`` (counter-clockwise, degrees).
    scale : float
        Size of ``b`` over size of ``a``.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    za = (a[:, 0] - a[:, 0].mean()) + 1j * (a[:, 1] - a[:, 1].mean())
    zb = (b[:, 0] - b[:, 0].mean()) + 1j * (b[:, 1] - b[:, 1].mean())
    na, nb = np.linalg.norm(za), np.linalg.norm(zb)
    if not (na > 0 and nb > 0):
        return 1.0, 0.0, 1.0
    # for planar rotations the best fit is the argument of sum conj(za) zb
    h = np.vdot(za, zb) / (na * nb)
    return (float(np.clip(1.0 - abs(h) ** 2, 0.0, 1.0)), float(np.degrees(np.angle(h))),
            float(nb / na))


# --------------------------------------------------------------------------------------------
# B-splines in FreeCAD's (poles, mults, knots) form
# --------------------------------------------------------------------------------------------


def periodic_design_matrix(t, n_poles: int, degree: int = 3) -> np.ndarray:
    """Basis of the uniform periodic B-spline with ``n_poles`` poles on [0, 1), (m, n_poles).

    Parameters
    ----------
    t : (m,) float
        Parameters, taken modulo 1.
    n_poles : int
    degree : int

    Returns
    -------
    (m, n_poles) float
        Row ``i`` holds the weights of the poles at ``t[i]`` (see :func:`bspline_to_scipy`).
    """
    if n_poles < degree + 1:
        raise ValueError(f"a periodic B-spline of degree {degree} needs at least {degree + 1} "
                         f"poles, got {n_poles}")
    t = np.mod(np.asarray(t, dtype=np.float64), 1.0)
    knots = np.arange(-degree, n_poles + degree + 1) / n_poles
    full = BSpline.design_matrix(t, knots, degree).toarray()  # (m, n_poles + degree)
    out = full[:, :n_poles].copy()
    out[:, :degree] += full[:, n_poles:]
    return out


def bspline_dict(poles, knots, mults, degree: int, periodic: bool,
                 fit_error: float | None = None, key: str = "poles2d") -> dict:
    """The schema's ``bspline`` block from poles and FreeCAD-style knots/mults."""
    d = {"degree": int(degree), key: np.asarray(poles, dtype=float).tolist(),
         "knots": [float(k) for k in knots], "mults": [int(m) for m in mults],
         "periodic": bool(periodic)}
    if fit_error is not None:
        d["fit_error"] = float(fit_error)
    return d


def bspline_to_scipy(bspline: dict) -> BSpline:
    """A ``scipy.interpolate.BSpline`` equal to a schema ``bspline`` block.

    The block uses the convention of FreeCAD's (OpenCASCADE's)
    ``Part.BSplineCurve.buildFromPolesMultsKnots(poles, mults, knots, periodic, degree)``:

    * ``knots`` are the *distinct* knot values, increasing; ``mults`` their multiplicities.
    * Non-periodic (clamped) curve: ``mults[0] = mults[-1] = degree + 1`` and
      ``len(poles) = sum(mults) - degree - 1``. The flat knot vector ``repeat(knots, mults)``
      is exactly scipy's ``t`` and the poles are scipy's ``c``.
    * Periodic curve: ``knots[0]`` and ``knots[-1]`` bound one period ``T`` and have equal
      multiplicities; ``len(poles) = sum(mults[:-1])`` (here always ``mults = [1] * len(knots)``
      and ``len(poles) = len(knots) - 1``). OpenCASCADE extends the flat knots by ``degree``
      period-shifted knots at each end (``BSplCLib::KnotSequence``) and takes, on the span
      ``[knots[i], knots[i+1]]``, poles ``i .. i + degree`` modulo ``len(poles)``
      (``BSplCLib::PoleIndex`` and ``BuildEval``). So the curve is the clamped-free scipy
      B-spline with ``t = [knots[-1-degree:-1] - T, flat knots, knots[1:1+degree] + T]`` and
      ``c = poles + poles[:degree]``, evaluated on ``[knots[0], knots[-1]]``.

    Parameters
    ----------
    bspline : dict
        ``degree``, ``knots``, ``mults``, ``periodic`` and ``poles2d`` (2D) or ``poles`` (3D).

    Returns
    -------
    scipy.interpolate.BSpline
        Vector valued (poles' dimension); call it with parameters in
        ``[knots[0], knots[-1]]``.
    """
    k = int(bspline["degree"])
    knots = np.asarray(bspline["knots"], dtype=np.float64)
    mults = np.asarray(bspline["mults"], dtype=np.int64)
    poles = np.asarray(bspline["poles2d"] if "poles2d" in bspline else bspline["poles"],
                       dtype=np.float64)
    if len(knots) != len(mults) or len(knots) < 2:
        raise ValueError(f"knots and mults must be equal-length lists (>= 2), got {len(knots)} "
                         f"and {len(mults)}")
    if not bspline.get("periodic", False):
        t = np.repeat(knots, mults)
        if len(t) - k - 1 != len(poles):
            raise ValueError(f"{len(poles)} poles do not match {len(t)} flat knots of degree {k}")
        return BSpline(t, poles, k)
    if mults[0] != mults[-1]:
        raise ValueError(f"periodic knots need equal end multiplicities, got {mults.tolist()}")
    n = int(mults[:-1].sum())
    if n != len(poles):
        raise ValueError(f"periodic: {len(poles)} poles but sum(mults[:-1]) = {n}")
    period = knots[-1] - knots[0]
    flat = np.repeat(knots, mults)
    inner = np.repeat(knots[:-1], mults[:-1])  # one period of flat knots
    m1 = k + 1 - int(mults[0])
    lower = inner[len(inner) - m1:] - period if m1 > 0 else np.empty(0)
    upper = inner[int(mults[0]):int(mults[0]) + m1] + period if m1 > 0 else np.empty(0)
    t = np.concatenate([lower, flat, upper])
    c = np.concatenate([poles, poles[:len(t) - k - 1 - len(poles)]])
    return BSpline(t, c, k)


def tck_to_bspline(t, c, k: int, periodic: bool, key: str = "poles") -> dict:
    """Convert a scipy/FITPACK B-spline (``splprep`` output) into the schema's block.

    Parameters
    ----------
    t : (nt,) float
        Flat knots. Non-periodic: clamped (``k + 1`` equal end knots, as FITPACK gives).
        Periodic (``splprep(per=1)``): ``t[k:nt-k]`` is one period of knots, the rest its
        periodic extension.
    c : (d, nc) or (nc, d) float
        Coefficients (``splprep`` gives a list of d arrays); for periodic curves the last ``k``
        repeat the first ``k``.
    k : int
    periodic : bool

    Returns
    -------
    dict
        ``degree``, ``poles`` (or ``key``), ``knots``, ``mults``, ``periodic``.
    """
    t = np.asarray(t, dtype=np.float64)
    c = np.asarray(c, dtype=np.float64)
    if c.ndim == 2 and c.shape[0] < c.shape[1] and c.shape[0] <= 3:
        c = c.T
    nc = len(t) - k - 1
    c = c[:nc]
    if periodic:
        base = t[k:len(t) - k]
        knots, mults = np.unique(base, return_counts=True)
        n = int(mults[:-1].sum())
        return bspline_dict(c[:n], knots, mults, k, True, key=key)
    knots, mults = np.unique(t, return_counts=True)
    return bspline_dict(c, knots, mults, k, False, key=key)


def closed_parameters(n: int) -> np.ndarray:
    """Parameters of ``n`` equally spaced points of a closed profile: ``arange(n) / n``."""
    return np.arange(n) / n


def choose_pole_count(profile2d, closed: bool, tol: float = BSPLINE_TOL) -> int:
    """Fewest poles of :data:`POLE_COUNTS` fitting a profile within ``tol * size`` (RMS).

    Parameters
    ----------
    profile2d : (n, 2) float
        Equally spaced points.
    closed : bool
    tol : float

    Returns
    -------
    int
    """
    p = np.asarray(profile2d, dtype=np.float64)
    size = max(profile_size(p), 1e-300)
    limit = max(POLE_COUNTS[0], len(p) // 2)
    best = POLE_COUNTS[0]
    for m in POLE_COUNTS:
        if m > limit:
            break
        best = m
        _, err = _fit_bsplines(p[None], closed, m)
        if err[0] <= tol * size:
            return m
    return best


def _open_knots(n_poles: int, degree: int = 3) -> np.ndarray:
    inner = np.linspace(0.0, 1.0, n_poles - degree + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


def _fit_bsplines(profiles: np.ndarray, closed: bool, n_poles: int, degree: int = 3):
    """Least-squares B-splines, one shared knot vector: poles (P, m, 2) and RMS errors (P,)."""
    P, n, _ = profiles.shape
    if closed:
        A = periodic_design_matrix(closed_parameters(n), n_poles, degree)
    else:
        t = _open_knots(n_poles, degree)
        A = BSpline.design_matrix(np.linspace(0.0, 1.0, n), t, degree).toarray()
    rhs = profiles.transpose(1, 0, 2).reshape(n, 2 * P)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    poles = sol.reshape(n_poles, P, 2).transpose(1, 0, 2)
    fit = np.einsum("nm,pmd->pnd", A, poles)
    err = np.sqrt(((fit - profiles) ** 2).sum(axis=2).mean(axis=1))
    return poles, err


def fit_bspline_profiles(profiles, closed: bool, n_poles: int | None = None,
                         degree: int = 3) -> list[dict]:
    """Cubic B-splines of a set's aligned profiles with one shared knot vector.

    Closed profiles get a uniform periodic B-spline over the parameter range [0, 1], point
    ``i`` of ``n`` at parameter ``i / n`` (equal arc-length spacing); open profiles a clamped
    uniform one, point ``i`` at ``i / (n - 1)``. All profiles use the same parameters, so
    iso-parameter lines of a loft join corresponding points.

    Parameters
    ----------
    profiles : (P, n, 2) float
        Aligned, equally spaced profiles (same start point and direction).
    closed : bool
    n_poles : int, optional
        Default: the largest :func:`choose_pole_count` of the profiles.
    degree : int

    Returns
    -------
    list of dict
        One schema ``bspline`` block per profile (``degree``, ``poles2d``, ``knots``,
        ``mults``, ``periodic``, ``fit_error`` = RMS distance of the points to the curve at
        their parameters, in mesh units).
    """
    prof = np.asarray(profiles, dtype=np.float64)
    if prof.ndim != 3 or prof.shape[2] != 2 or prof.shape[1] < degree + 2:
        raise ValueError(f"profiles must have shape (P, n >= {degree + 2}, 2), got {prof.shape}")
    if n_poles is None:
        n_poles = max(choose_pole_count(q, closed) for q in prof)
    n_poles = int(min(n_poles, prof.shape[1] - 1))
    poles, err = _fit_bsplines(prof, closed, n_poles, degree)
    if closed:
        knots = np.arange(n_poles + 1) / n_poles
        mults = np.ones(n_poles + 1, dtype=int)
    else:
        knots = np.linspace(0.0, 1.0, n_poles - degree + 1)
        mults = np.ones(len(knots), dtype=int)
        mults[0] = mults[-1] = degree + 1
    return [bspline_dict(poles[i], knots, mults, degree, closed, float(err[i]))
            for i in range(len(prof))]


# --------------------------------------------------------------------------------------------
# primitives
# --------------------------------------------------------------------------------------------


def fit_circle_2d(points) -> tuple[np.ndarray, float, float]:
    """Circle through 2D points: algebraic (Kasa) fit refined by Gauss-Newton on the distances.

    Parameters
    ----------
    points : (k, 2) float, k >= 3

    Returns
    -------
    center : (2,) float
    radius : float
    rms : float
        RMS of the geometric residuals ``|p - center| - radius``; ``inf`` if degenerate.
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3:
        return p.mean(axis=0), 0.0, math.inf
    mu = p.mean(axis=0)
    q = p - mu
    A = np.column_stack([q, np.ones(len(q))])
    b = (q ** 2).sum(axis=1)
    try:
        sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    except np.linalg.LinAlgError:
        return mu, 0.0, math.inf
    c = 0.5 * sol[:2]
    r2 = sol[2] + c @ c
    if not (r2 > 0 and np.isfinite(r2)):
        return mu, 0.0, math.inf
    r = math.sqrt(r2)
    for _ in range(8):
        d = q - c
        dist = np.linalg.norm(d, axis=1)
        if np.any(dist == 0):
            break
        J = np.column_stack([-d / dist[:, None], -np.ones(len(q))])
        res = dist - r
        step, *_ = np.linalg.lstsq(J, -res, rcond=None)
        c = c + step[:2]
        r = r + step[2]
        if np.linalg.norm(step) < 1e-12 * max(r, 1.0):
            break
    res = np.linalg.norm(q - c, axis=1) - r
    return c + mu, float(abs(r)), float(np.sqrt(np.mean(res ** 2)))


def noise_level(p) -> float:
    """Robust scatter of a closed, equally spaced curve about its local chords.

    The median distance of each point from the midpoint of its neighbours two samples away,
    scaled to a Gaussian standard deviation; smooth curves give nearly 0.

    Parameters
    ----------
    p : (n, 2) float

    Returns
    -------
    float
    """
    p = np.asarray(p, dtype=np.float64)
    mid = 0.5 * (np.roll(p, 2, axis=0) + np.roll(p, -2, axis=0))
    return float(np.median(np.linalg.norm(p - mid, axis=1)) / 0.83)


def _line_fit(q: np.ndarray):
    c = q.mean(axis=0)
    _, _, vt = np.linalg.svd(q - c, full_matrices=False)
    d = vt[0]
    nrm = np.array([-d[1], d[0]])
    dev = np.abs((q - c) @ nrm)
    return c, d, float(dev.max(initial=0.0))


def _arc_fit(q: np.ndarray):
    c, r, _ = fit_circle_2d(q)
    if not np.isfinite(r) or r <= 0:
        return c, r, math.inf
    dev = np.abs(np.linalg.norm(q - c, axis=1) - r)
    return c, r, float(dev.max(initial=0.0))


def _turning(p: np.ndarray, w: int) -> np.ndarray:
    """Unsigned turning angle (degrees) at each point of a closed curve over baseline ``w``."""
    back = p - np.roll(p, w, axis=0)
    fwd = np.roll(p, -w, axis=0) - p
    cross = back[:, 0] * fwd[:, 1] - back[:, 1] * fwd[:, 0]
    dot = (back * fwd).sum(axis=1)
    return np.degrees(np.abs(np.arctan2(cross, dot)))


def find_corners(p, baseline: float = 0.02) -> np.ndarray:
    """Indices of corners of a closed, equally spaced curve.

    A corner turns by more than :data:`CORNER_DEG` over a baseline of ``baseline`` times the
    perimeter, and that turning is concentrated: at twice the baseline it grows by less than
    1 / :data:`CORNER_CONCENTRATION` (on an arc it doubles). Non-maxima within one baseline are
    dropped.

    Parameters
    ----------
    p : (n, 2) float
    baseline : float

    Returns
    -------
    (c,) int, increasing
    """
    p = np.asarray(p, dtype=np.float64)
    n = len(p)
    w = max(2, round(baseline * n))
    t1 = _turning(p, w)
    t2 = _turning(p, 2 * w)
    cand = (t1 > CORNER_DEG) & (t1 >= CORNER_CONCENTRATION * t2)
    idx = np.flatnonzero(cand)
    out = []
    for i in idx[np.argsort(-t1[idx], kind="stable")]:
        if all(min(abs(i - j), n - abs(i - j)) > w for j in out):
            out.append(int(i))
    return np.array(sorted(out), dtype=np.int64)


def _fit_piece(q: np.ndarray, tol: float, size: float, depth: int = 0) -> list:
    """Split a run of points into line and arc pieces within ``tol``: list of (kind, i0, i1)."""
    n = len(q)
    c, d, dev_l = _line_fit(q)
    if dev_l <= tol:
        return [("line", 0, n - 1)]
    cc, r, dev_a = _arc_fit(q)
    if dev_a <= tol and r < MAX_ARC_RADIUS * size:
        return [("arc", 0, n - 1)]
    if n < 8 or depth > 8:
        return [("arc" if dev_a < dev_l and r < MAX_ARC_RADIUS * size else "line", 0, n - 1)]
    # split where the best single primitive deviates most (not at the very ends)
    if dev_a < dev_l:
        dev = np.abs(np.linalg.norm(q - cc, axis=1) - r)
    else:
        dev = np.abs((q - c) @ np.array([-d[1], d[0]]))
    lo, hi = max(2, n // 8), min(n - 3, n - n // 8)
    s = lo + int(np.argmax(dev[lo:hi + 1])) if hi >= lo else n // 2
    left = _fit_piece(q[:s + 1], tol, size, depth + 1)
    right = _fit_piece(q[s:], tol, size, depth + 1)
    return left + [(k, a + s, b + s) for k, a, b in right]


def _merge_pieces(q: np.ndarray, pieces: list, tol: float, size: float) -> list:
    changed = True
    while changed and len(pieces) > 1:
        changed = False
        for i in range(len(pieces) - 1):
            a, b = pieces[i], pieces[i + 1]
            seg = q[a[1]:b[2] + 1]
            if _line_fit(seg)[2] <= tol:
                pieces[i:i + 2] = [("line", a[1], b[2])]
                changed = True
                break
            _, r, dev = _arc_fit(seg)
            if dev <= tol and r < MAX_ARC_RADIUS * size:
                pieces[i:i + 2] = [("arc", a[1], b[2])]
                changed = True
                break
    return pieces


def _line_line(c1, d1, c2, d2):
    A = np.column_stack([d1, -d2])
    if abs(np.linalg.det(A)) < 1e-9:
        return None
    s = np.linalg.solve(A, c2 - c1)
    return c1 + s[0] * d1


def _line_circle(c, d, cc, r, near):
    f = c - cc
    b = f @ d
    disc = b * b - (f @ f - r * r)
    if disc < 0:
        return None
    pts = [c + (-b + sgn * math.sqrt(disc)) * d for sgn in (-1.0, 1.0)]
    return min(pts, key=lambda x: np.linalg.norm(x - near))


def _circle_circle(c1, r1, c2, r2, near):
    dvec = c2 - c1
    dist = float(np.linalg.norm(dvec))
    if dist == 0 or dist > r1 + r2 or dist < abs(r1 - r2):
        return None
    a = (r1 * r1 - r2 * r2 + dist * dist) / (2 * dist)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    m = c1 + a * dvec / dist
    perp = np.array([-dvec[1], dvec[0]]) / dist
    return min((m + h * perp, m - h * perp), key=lambda x: np.linalg.norm(x - near))


def _project_circle(x, cc, r):
    v = x - cc
    nv = np.linalg.norm(v)
    return cc + r * v / nv if nv > 0 else x


def _segment_distances(p: np.ndarray, segments: list) -> np.ndarray:
    best = np.full(len(p), np.inf)
    for seg in segments:
        a, b = np.asarray(seg["start"]), np.asarray(seg["end"])
        if seg["type"] == "line":
            ab = b - a
            t = np.clip(((p - a) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
            d = np.linalg.norm(p - (a + t[:, None] * ab), axis=1)
        else:
            cc, r = np.asarray(seg["center"]), seg["radius"]
            ang = np.arctan2(p[:, 1] - cc[1], p[:, 0] - cc[0])
            a0 = math.atan2(a[1] - cc[1], a[0] - cc[0])
            a1 = math.atan2(b[1] - cc[1], b[0] - cc[0])
            sweep = (a1 - a0) % (2 * math.pi) if seg["ccw"] else (a0 - a1) % (2 * math.pi)
            rel = (ang - a0) % (2 * math.pi) if seg["ccw"] else (a0 - ang) % (2 * math.pi)
            on_arc = rel <= sweep
            d_arc = np.abs(np.linalg.norm(p - cc, axis=1) - r)
            d_end = np.minimum(np.linalg.norm(p - a, axis=1), np.linalg.norm(p - b, axis=1))
            d = np.where(on_arc, d_arc, d_end)
        best = np.minimum(best, d)
    return best


def _name_polygon(segments: list) -> dict:
    """Name a closed chain ``rectangle`` / ``slot`` / ``polygon`` with its dimensions."""
    types = [s["type"] for s in segments]

    def direction(s):
        v = np.asarray(s["end"]) - np.asarray(s["start"])
        return v / max(np.linalg.norm(v), 1e-300)

    def angle(u, v):
        return math.degrees(math.acos(min(1.0, abs(float(u @ v)))))

    if types == ["line"] * 4:
        d = [direction(s) for s in segments]
        perp = all(abs(angle(d[i], d[(i + 1) % 4]) - 90.0) < RIGHT_ANGLE_TOL for i in range(4))
        if perp:
            lengths = [float(np.linalg.norm(np.subtract(s["end"], s["start"]))) for s in segments]
            # width along the side closer to the frame's x axis
            if abs(d[0][0]) >= abs(d[1][0]):
                w, h = 0.5 * (lengths[0] + lengths[2]), 0.5 * (lengths[1] + lengths[3])
                ang = math.degrees(math.atan2(d[0][1], d[0][0]))
            else:
                w, h = 0.5 * (lengths[1] + lengths[3]), 0.5 * (lengths[0] + lengths[2])
                ang = math.degrees(math.atan2(d[1][1], d[1][0]))
            ang = (ang + 90.0) % 180.0 - 90.0
            corners = np.array([s["start"] for s in segments])
            return {"name": "rectangle", "width": w, "height": h,
                    "center2d": corners.mean(axis=0).tolist(), "angle": ang}
    if len(types) == 4 and types in (["line", "arc"] * 2, ["arc", "line"] * 2):
        lines = [s for s in segments if s["type"] == "line"]
        arcs = [s for s in segments if s["type"] == "arc"]
        d0, d1 = direction(lines[0]), direction(lines[1])
        r0, r1 = arcs[0]["radius"], arcs[1]["radius"]
        if angle(d0, d1) < RIGHT_ANGLE_TOL and abs(r0 - r1) < 0.05 * max(r0, r1):
            r = 0.5 * (r0 + r1)
            centres = np.array([arcs[0]["center"], arcs[1]["center"]])
            length = float(np.linalg.norm(centres[1] - centres[0]))
            return {"name": "slot", "width": length + 2 * r, "height": 2 * r, "radius": r,
                    "center2d": centres.mean(axis=0).tolist()}
    return {"name": "polygon"}


def fit_primitive(points2d, closed: bool = True) -> dict | None:
    """Recognise a circle or a closed chain of lines and arcs in a profile.

    1. Corners by concentrated turning (:func:`find_corners`); no corner and a circle fit
       within :data:`CIRCLE_TOL` -> ``circle``.
    2. Otherwise the curve is cut at the corners and each run split recursively into pieces that
       a line or an arc fits within :data:`PIECE_TOL` of the size, then neighbours merged while
       one primitive still fits. Consecutive pieces meet at the intersection of their fitted
       carriers nearest the split point (at a smooth line-arc junction: the foot on the arc), so
       the end of each segment is the start of the next and the chain closes.
    3. Accepted when the RMS distance of the points to the chain is below
       :data:`POLYGON_RMS_TOL` of the size and there are at most :data:`MAX_SEGMENTS`
       segments; named ``rectangle`` (4 perpendicular lines: ``width`` along the side nearer
       the frame's x axis, ``height``, ``center2d``, ``angle``), ``slot`` (two parallel lines,
       two equal arcs: overall ``width``, ``height`` = 2 r, ``radius``) or ``polygon``.

    Parameters
    ----------
    points2d : (k, 2) float
        The profile in its plane frame (any spacing; resampled here).
    closed : bool
        Open profiles get no primitive.

    Returns
    -------
    dict or None
        The schema's ``primitive`` block (``fit_error`` = RMS distance, mesh units).
    """
    p = np.asarray(points2d, dtype=np.float64)
    if not closed or len(p) < 6:
        return None
    if signed_area(p) < 0:
        p = p[::-1]
    q = resample_closed(p, N_FINE_POINTS)
    size = profile_size(q)
    if not size > 0:
        return None
    corners = find_corners(q)
    c, r, rms = fit_circle_2d(q)
    if len(corners) == 0 and np.isfinite(rms) and rms <= CIRCLE_TOL * r:
        dev = np.abs(np.linalg.norm(q - c, axis=1) - r).max()
        if dev <= CIRCLE_MAX_TOL * r:
            return {"type": "circle", "center2d": c.tolist(), "radius": r, "fit_error": rms}
    n = len(q)
    tol = max(PIECE_TOL * size, NOISE_FACTOR * noise_level(q))
    if len(corners) == 0:
        # start the cut where the curve deviates most from a circle: a cut inside a line
        start = int(np.argmax(np.abs(np.linalg.norm(q - c, axis=1) - r)))
        starts, gap = [start], 0
    else:
        starts, gap = list(corners), 1
    pieces = []  # (kind, global start index, global end index), indices modulo n
    for k, s0 in enumerate(starts):
        s1 = starts[(k + 1) % len(starts)]
        length = (s1 - s0) % n or n
        idx = (s0 + np.arange(length + 1)) % n
        core = idx[gap:len(idx) - gap] if len(idx) > 2 * gap + 4 else idx
        if len(core) < 3:
            return None
        run = _merge_pieces(q[core], _fit_piece(q[core], tol, size), tol, size)
        pieces += [(kind, int(core[a]), int(core[b])) for kind, a, b in run]
    if len(corners) == 0 and len(pieces) > 2:
        # the cut at ``start`` may split one primitive in two: merge across it
        a0, b1 = pieces[-1][1], pieces[0][2]
        idx = np.arange(a0, a0 + ((b1 - a0) % n) + 1) % n
        if _line_fit(q[idx])[2] <= tol:
            pieces = [("line", a0, b1), *pieces[1:-1]]
        else:
            _, rr, dev = _arc_fit(q[idx])
            if dev <= tol and rr < MAX_ARC_RADIUS * size:
                pieces = [("arc", a0, b1), *pieces[1:-1]]
    if len(pieces) > MAX_SEGMENTS:
        return None
    # carriers
    carriers = []
    for kind, a, b in pieces:
        idx = np.arange(a, a + ((b - a) % n) + 1) % n
        pts = q[idx]
        if kind == "line":
            lc, ld, _ = _line_fit(pts)
            if ld @ (pts[-1] - pts[0]) < 0:
                ld = -ld
            carriers.append(("line", lc, ld, pts))
        else:
            cc, rr, _ = _arc_fit(pts)
            carriers.append(("arc", cc, rr, pts))
    m = len(carriers)
    if m < 2 and not (m == 1 and carriers[0][0] == "arc"):
        return None
    junctions = []
    for i in range(m):
        a, b = carriers[i], carriers[(i + 1) % m]
        near = 0.5 * (a[3][-1] + b[3][0])
        if a[0] == "line" and b[0] == "line":
            x = _line_line(a[1], a[2], b[1], b[2])
        elif a[0] == "line":
            x = _line_circle(a[1], a[2], b[1], b[2], near)
            x = _project_circle(near, b[1], b[2]) if x is None else x
        elif b[0] == "line":
            x = _line_circle(b[1], b[2], a[1], a[2], near)
            x = _project_circle(near, a[1], a[2]) if x is None else x
        else:
            x = _circle_circle(a[1], a[2], b[1], b[2], near)
            x = _project_circle(near, a[1], a[2]) if x is None else x
        if x is None or np.linalg.norm(x - near) > 0.25 * size:
            x = near
        junctions.append(np.asarray(x, dtype=float))
    segments = []
    for i in range(m):
        start, end = junctions[i - 1], junctions[i]
        kind, cc, rr, pts = carriers[i]
        if kind == "line":
            segments.append({"type": "line", "start": start.tolist(), "end": end.tolist()})
        else:
            mid = pts[len(pts) // 2]
            a0 = math.atan2(start[1] - cc[1], start[0] - cc[0])
            a1 = math.atan2(end[1] - cc[1], end[0] - cc[0])
            am = math.atan2(mid[1] - cc[1], mid[0] - cc[0])
            ccw = ((am - a0) % (2 * math.pi)) <= ((a1 - a0) % (2 * math.pi))
            segments.append({"type": "arc", "start": start.tolist(), "end": end.tolist(),
                             "center": cc.tolist(), "radius": float(rr), "ccw": bool(ccw)})
    err = float(np.sqrt(np.mean(_segment_distances(q, segments) ** 2)))
    if not err <= POLYGON_RMS_TOL * size:
        return None
    out = {"type": "polygon", "segments": segments}
    out.update(_name_polygon(segments))
    out["fit_error"] = err
    return out


def make_profile(points2d, origin, normal, xdir, closed: bool, bspline: dict | None,
                 primitive: dict | None, n: int = N_PROFILE_POINTS) -> dict:
    """The schema's PROFILE block.

    Parameters
    ----------
    points2d : (k, 2) float
        Aligned profile (equally spaced, start point first); resampled to ``n`` points
        unless it has ``n`` already (then stored as given, so a B-spline fitted to it at
        parameters ``i / n`` matches the stored points).
    origin, normal, xdir : (3,) float
    closed : bool
    bspline : dict or None
    primitive : dict or None
    n : int

    Returns
    -------
    dict
    """
    p = np.asarray(points2d, dtype=np.float64)
    pts = p if len(p) == n else (resample_closed(p, n) if closed else resample_open(p, n))
    return {"plane": {"origin": np.asarray(origin, dtype=float).tolist(),
                      "normal": np.asarray(normal, dtype=float).tolist(),
                      "xdir": np.asarray(xdir, dtype=float).tolist()},
            "closed": bool(closed), "points2d": pts.tolist(), "bspline": bspline,
            "primitive": primitive}
