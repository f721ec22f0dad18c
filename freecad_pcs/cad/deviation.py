"""Deviation of the built part from the mesh: distances from mesh points to the solids.

Two methods:

``"tessellation"`` (default)
    The shape is tessellated finely (chord tolerance ``tolerance``, default 1e-3 of its size,
    1e-2 with free-form faces)
    and each point's distance to the triangles is computed exactly with numpy, the candidate
    triangles found through a k-d tree of surface samples with a bound that proves no other
    triangle is nearer. Every point is measured: 10k mesh points take about a second. The
    only error is the tessellation's (its triangles lie within ``tolerance`` of the surface).
``"exact"``
    ``Shape.distToShape`` for each point: exact, 0.3 ms (planes, cylinders) to a few ms
    (B-spline faces) a point, so used on a random sample of at most ``max_points`` (default
    2000).

Distances are unsigned (inside and outside alike). :func:`deviation_colors` maps them to
colours for a per-point picture.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import Part

from freecad_pcs.cad import geometry

#: Sample size of the ``"exact"`` method when ``max_points`` is not given.
EXACT_MAX_POINTS = 2000


@dataclass
class Deviation:
    """Distances from (a sample of) mesh points to a shape.

    Attributes
    ----------
    distances : (k,) float, the distance of each measured point
    indices : (k,) int, which input points were measured (all of them unless sampled)
    rms, max, mean : float
    n_points : int, the number of input points
    method : str
    seconds : float
    """

    distances: np.ndarray
    indices: np.ndarray
    rms: float
    max: float
    mean: float
    n_points: int
    method: str
    seconds: float

    def summary(self) -> dict:
        """Return the scalar results (JSON-ready)."""
        return {"rms": self.rms, "max": self.max, "mean": self.mean,
                "measured": int(len(self.distances)), "points": int(self.n_points),
                "method": self.method, "seconds": round(self.seconds, 3)}

    def per_point(self, fill: float = np.nan) -> np.ndarray:
        """Return ``(n_points,)`` distances, ``fill`` where a point was not measured."""
        out = np.full(self.n_points, fill, dtype=np.float64)
        out[self.indices] = self.distances
        return out


def _points_of(points_or_mesh) -> np.ndarray:
    if hasattr(points_or_mesh, "Mesh"):
        from freecad_pcs.cad.objects import mesh_arrays

        return mesh_arrays(points_or_mesh)[0]
    if hasattr(points_or_mesh, "Topology"):
        pts = points_or_mesh.Topology[0]
        return np.array([(p.x, p.y, p.z) for p in pts], dtype=np.float64).reshape(-1, 3)
    return geometry.as_array(points_or_mesh, 3)


def mesh_deviation(points_or_mesh, shape, method: str = "tessellation",
                   max_points: int | None = None, tolerance: float | None = None,
                   random_state: int = 0) -> Deviation:
    """Measure the distance from mesh points to ``shape``.

    Parameters
    ----------
    points_or_mesh : (n, 3) float, a Mesh::Feature or a Mesh.Mesh
    shape : Part.Shape (a solid, a compound of solids...)
    method : ``"tessellation"`` or ``"exact"`` (see the module docstring)
    max_points : int, optional
        Measure a random sample of at most this many points (default: all for
        ``"tessellation"``, :data:`EXACT_MAX_POINTS` for ``"exact"``).
    tolerance : float, optional
        Tessellation chord tolerance; default :func:`default_tolerance` (1e-3 of the shape's
        bounding-box diagonal, 1e-2 when it has B-spline faces).
    random_state : int
        Seed of the sample.

    Returns
    -------
    Deviation
    """
    began = time.perf_counter()
    pts = _points_of(points_or_mesh)
    if shape is None or shape.isNull():
        raise ValueError("no shape to measure the deviation from")
    if method not in ("tessellation", "exact"):
        raise ValueError(f"method must be 'tessellation' or 'exact', got {method!r}")
    n = len(pts)
    limit = max_points if max_points is not None else (
        EXACT_MAX_POINTS if method == "exact" else n)
    idx = np.arange(n)
    if n > limit:
        rng = np.random.default_rng(random_state)
        idx = np.sort(rng.choice(n, size=int(limit), replace=False))
    sample = pts[idx]
    if method == "exact":
        d = np.array([shape.distToShape(Part.Vertex(*map(float, p)))[0] for p in sample],
                     dtype=np.float64)
    else:
        d = _tessellation_distances(sample, shape, tolerance)
    if len(d) == 0:
        rms = mx = mean = 0.0
    else:
        rms, mx, mean = float(np.sqrt(np.mean(d * d))), float(d.max()), float(d.mean())
    return Deviation(distances=d, indices=idx, rms=rms, max=mx, mean=mean, n_points=n,
                     method=method, seconds=time.perf_counter() - began)


#: Default chord tolerance (fraction of the bounding-box diagonal) for shapes made only of
#: planes, cylinders, cones, spheres and tori, and for shapes with free-form faces: OCC's
#: tessellation of lofted B-spline faces at 1e-3 took 49 s (886k triangles) on the rocker
#: arm's part, 0.5 s at 1e-2.
TOL_ANALYTIC = 1e-3
TOL_FREEFORM = 1e-2


def default_tolerance(shape) -> float:
    """Chord tolerance for ``shape``: finer when all its faces are analytic."""
    diag = float(geometry.shape_box(shape).DiagonalLength) or 1.0
    free = any("BSpline" in type(f.Surface).__name__ or "Bezier" in type(f.Surface).__name__
               for f in shape.Faces)
    return (TOL_FREEFORM if free else TOL_ANALYTIC) * diag


def shape_triangles(shape, tolerance: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices (n, 3), faces (m, 3))`` of the shape's tessellation.

    ``MeshPart.meshFromShape`` with an absolute deflection and a 0.1 rad angular one:
    ``Shape.tessellate`` is about 1000x slower on a part modelled in metres (its angular
    deflection is fixed and fine: a 6 mm nut in metres took 20-46 s, in mm 0.01 s).
    """
    tol = float(tolerance) if tolerance else default_tolerance(shape)
    try:
        import MeshPart

        mesh = MeshPart.meshFromShape(Shape=shape, LinearDeflection=tol,
                                      AngularDeflection=0.1, Relative=False)
        points, facets = mesh.Topology
    except Exception:  # noqa: BLE001 - old FreeCAD or a shape MeshPart refuses
        points, facets = shape.tessellate(tol)
    v = np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64).reshape(-1, 3)
    f = np.array(facets, dtype=np.int64).reshape(-1, 3)
    return v, f


#: Most surface samples the candidate index is built from (the spacing grows to fit).
MAX_SAMPLES = 600_000


def _surface_samples(tri: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample every triangle so each of its points is within ``1.12 * spacing`` of a sample.

    Rows parallel to the longest edge (base), ``spacing`` apart, from the base up, each row
    sampled end to end at most ``spacing`` apart, plus the apex. With the longest edge as
    base the triangle narrows upwards, so a point between two rows projects onto the lower
    one within its ends: distance <= sqrt(1 + 1/4) * spacing. Long thin (CAD) triangles get
    one row, not a grid.

    Returns ``(samples (s, 3), owner (s,))``, ``owner`` the triangle of each sample.
    """
    m = len(tri)
    edges = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)
    k = edges.argmax(axis=1)
    ii = np.arange(m)
    a, b, c = tri[ii, k], tri[ii, (k + 1) % 3], tri[ii, (k + 2) % 3]
    base = b - a
    length = np.maximum(np.linalg.norm(base, axis=1), 1e-300)
    height = np.linalg.norm(np.cross(base, c - a), axis=1) / length
    rows_per = np.maximum(1, np.ceil(height / spacing)).astype(np.int64)
    row_tri = np.repeat(ii, rows_per)
    j = np.arange(len(row_tri)) - np.repeat(np.cumsum(rows_per) - rows_per, rows_per)
    tau = (j / rows_per[row_tri])[:, None]
    start = a[row_tri] + tau * (c - a)[row_tri]
    end = b[row_tri] + tau * (c - b)[row_tri]
    row_len = (1.0 - tau[:, 0]) * length[row_tri]
    per_row = np.maximum(1, np.ceil(row_len / spacing)).astype(np.int64) + 1
    pt_row = np.repeat(np.arange(len(row_tri)), per_row)
    q = np.arange(len(pt_row)) - np.repeat(np.cumsum(per_row) - per_row, per_row)
    frac = (q / (per_row[pt_row] - 1))[:, None]
    samples = start[pt_row] + frac * (end - start)[pt_row]
    return np.concatenate([samples, c]), np.concatenate([row_tri[pt_row], ii])


def _sample_count(tri: np.ndarray, spacing: float) -> int:
    edges = np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2)
    longest = edges.max(axis=1)
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rows = np.maximum(1, np.ceil(area2 / np.maximum(longest, 1e-300) / spacing))
    return int(np.sum(rows * (longest / spacing + 2)) + len(tri))


def _pair_distances(tri, points, rows, tris) -> np.ndarray:
    """Exact distances between ``points[rows]`` and triangles ``tri[tris]``, (pairs,) float."""
    from trimesh.triangles import closest_point

    p = points[rows]
    return np.linalg.norm(closest_point(tri[tris], p) - p, axis=1)


def _tessellation_distances(points, shape, tolerance, k: int = 16,
                            max_pairs: int = 1_000_000) -> np.ndarray:
    """Distances from points to the shape's tessellation, exact to the tessellation.

    Candidate triangles come from a k-d tree of surface samples (:func:`_surface_samples`,
    covering radius ``r``): the triangles owning a point's ``k`` nearest samples give an upper
    bound ``U``; every other triangle is at least ``d_k - r`` away (``d_k`` the k-th sample
    distance), so only points with ``U > d_k - r`` (few: those far from the part) are measured
    again against the triangles of all samples within ``U + r``.
    """
    from scipy.spatial import cKDTree

    v, f = shape_triangles(shape, tolerance)
    if len(f) == 0:
        raise ValueError("the shape has no faces to measure against")
    tri = v[f]
    spacing = float(geometry.shape_box(shape).DiagonalLength or 1.0) / 100.0
    count = _sample_count(tri, spacing)
    if count > MAX_SAMPLES:
        spacing *= float(np.sqrt(count / MAX_SAMPLES)) * 1.05
    samples, owner = _surface_samples(tri, spacing)
    cover = 1.12 * spacing
    tree = cKDTree(samples)
    k = min(k, len(samples))
    points = np.asarray(points, dtype=np.float64)
    n = len(points)
    best = np.empty(n, dtype=np.float64)
    bound = np.empty(n, dtype=np.float64)
    step = max(1, max_pairs // k)
    for lo in range(0, n, step):
        p = points[lo:lo + step]
        dk, near = tree.query(p, k=k)
        dk, near = np.asarray(dk).reshape(len(p), k), np.asarray(near).reshape(len(p), k)
        rows = np.repeat(np.arange(len(p)), k)
        best[lo:lo + len(p)] = _pair_distances(tri, p, rows, owner[near.ravel()]).reshape(
            len(p), k).min(axis=1)
        bound[lo:lo + len(p)] = dk[:, -1] - cover
    if k == len(samples):
        return best
    unsure = np.flatnonzero(best > bound)
    start = 0
    while start < len(unsure):
        idx = unsure[start:start + 512]
        balls = tree.query_ball_point(points[idx], best[idx] + cover)
        sizes = np.fromiter((len(ball) for ball in balls), dtype=np.int64, count=len(balls))
        take = max(1, int(np.searchsorted(np.cumsum(sizes), max_pairs, side="right")))
        idx, balls, sizes = idx[:take], balls[:take], sizes[:take]
        if sizes.sum():
            rows = np.repeat(idx, sizes)
            tris = owner[np.concatenate([np.asarray(ball, dtype=np.int64)
                                         for ball in balls if len(ball)])]
            pairs = np.unique(rows * len(tri) + tris)
            rows, tris = pairs // len(tri), pairs % len(tri)
            np.minimum.at(best, rows, _pair_distances(tri, points, rows, tris))
        start += len(idx)
    return best


def deviation_colors(distances, vmax: float | None = None) -> np.ndarray:
    """Map distances to ``(n, 3)`` RGB in 0..1: blue (0) through green and yellow to red.

    ``vmax`` (default: the largest finite distance) is red; NaN (not measured) is grey.
    """
    d = np.asarray(distances, dtype=np.float64)
    finite = np.isfinite(d)
    top = float(vmax) if vmax else (float(d[finite].max()) if finite.any() else 1.0)
    t = np.clip(np.where(finite, d, 0.0) / max(top, 1e-300), 0.0, 1.0)
    stops = np.array([[0.2, 0.3, 0.9], [0.1, 0.8, 0.3], [0.95, 0.85, 0.1], [0.9, 0.1, 0.1]])
    x = t * (len(stops) - 1)
    i = np.minimum(x.astype(int), len(stops) - 2)
    w = (x - i)[:, None]
    rgb = stops[i] * (1 - w) + stops[i + 1] * w
    rgb[~finite] = 0.6
    return rgb


def make_deviation_mesh(doc, mesh_obj, dev, name: str = "PcsDeviation"):
    """Create a copy of ``mesh_obj`` coloured per vertex by the deviation ``dev``.

    The copy has properties ``VertexColors`` (drawn when its view's ``Coloring`` is on),
    ``Distances`` (per point, -1 where not measured) and ``DeviationRMS/Max/Mean``.
    """
    distances = dev.per_point()
    colors = deviation_colors(distances)
    obj = doc.addObject("Mesh::Feature", name)
    obj.Label = name
    obj.Mesh = mesh_obj.Mesh.copy()
    group = "Deviation"
    obj.addProperty("App::PropertyColorList", "VertexColors", group,
                    "Colour per mesh point: blue (0) through green and yellow to red (max)")
    obj.addProperty("App::PropertyFloatList", "Distances", group,
                    "Distance of each mesh point to the built part; -1: not measured")
    for prop, tip in (("DeviationRMS", "Root mean square distance to the part"),
                      ("DeviationMax", "Largest distance to the part"),
                      ("DeviationMean", "Mean distance to the part")):
        obj.addProperty("App::PropertyFloat", prop, group, tip)
    obj.VertexColors = [tuple(float(c) for c in rgb) for rgb in colors]
    obj.Distances = [float(d) if d == d else -1.0 for d in distances]
    obj.DeviationRMS, obj.DeviationMax, obj.DeviationMean = dev.rms, dev.max, dev.mean
    return obj
