"""Generated sample parts whose sweep components are known exactly.

Every sample is a closed, outward-wound triangle mesh of a small CAD-like part together with the
analytic description of the sweeps it was made of (:class:`Component`). Tests, the demo and the
benchmarks use them as ground truth: :meth:`Sample.component_of` labels any point (a mesh vertex,
a section point) by the component whose analytic *lateral* surface it lies on, from the geometry
alone, never from how the mesh was built.

Meshes are built as ring-by-ring grids (surfaces of revolution, tubes along paths, lofts) with
roughly equilateral triangles of edge length ``resolution`` (in model units, millimetres), with
vertices exactly on the analytic surfaces; parts made of several solids are united with
manifold3d. ``cad_triangles=True`` instead imitates a CAD export: flat faces and straight rulings
are not subdivided (long thin triangles), circles get a fixed angular step.

>>> sample = make_sample("tee")
>>> labels = sample.component_of(sample.mesh.vertices)   # (n,) index into sample.components

The module imports only numpy, scipy and trimesh; manifold3d is imported when a sample needs a
boolean union.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy import integrate
from scipy.interpolate import BSpline
from scipy.spatial import Delaunay, cKDTree

from freecad_pcs.engine.profiles import rotation_minimizing_frames

__all__ = [
    "KINDS",
    "SAMPLES",
    "Component",
    "Sample",
    "make_benchmark_mesh",
    "make_sample",
]

KINDS = ("extrusion", "revolve", "helical", "sweep", "loft", "swept_blend")

#: Labelling tolerance as a fraction of the part's bounding-box diagonal.
LABEL_TOLERANCE = 0.02

_SQRT3_2 = math.sqrt(3.0) / 2.0
#: Fewest segments around a tube's circular section (keeps its volume within ~1 %).
_MIN_TUBE_SEGMENTS = 24
#: Segments of a full circle with ``cad_triangles=True`` (10 degree angular step).
_CAD_SEGMENTS = 36


# --------------------------------------------------------------------------------------------
# Data types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Component:
    """One sweep the sample part was made of, described analytically.

    Attributes
    ----------
    name : str
        Identifier, e.g. ``"main_cylinder"``.
    kind : str
        One of :data:`KINDS` (the paper's Table 1): ``"extrusion"``, ``"revolve"``,
        ``"helical"``, ``"sweep"``, ``"loft"`` or ``"swept_blend"``.
    params : dict
        JSON-friendly analytic description (lists and floats). ``params["surface"]`` names the
        lateral surface type and fixes the other keys:

        - ``"cylinder"``: ``origin`` (3,), ``axis`` (3,) unit, ``radius``, ``length``; the
          surface runs from ``origin`` to ``origin + length * axis``.
        - ``"cone"``: ``origin``, ``axis``, ``radius0`` (at origin), ``radius1``, ``length``.
        - ``"prism"``: ``origin``, ``axis``, ``e1`` (3,) profile x direction, ``profile``
          (k, 2) closed counter-clockwise polygon in (e1, axis x e1), ``length``; the side walls
          of the extruded polygon.
        - ``"torus"``: ``center``, ``axis``, ``start`` (3,) unit direction of the first section,
          ``major_radius``, ``minor_radius``, ``angle`` (degrees swept about ``axis``, 360 for
          a full torus).
        - ``"helix"``: ``origin`` (on the coil axis), ``axis``, ``start`` (3,) unit direction
          from the axis to the path start, ``coil_radius``, ``pitch``, ``turns``,
          ``tube_radius`` (right-handed about ``axis``).
        - ``"bspline_tube"``: ``control_points`` (k, 3), ``knots``, ``degree``, ``radius``,
          ``path_length``.
        - ``"naca_loft"``: ``code`` (NACA 4-digit), ``origin``, ``axis`` (span), ``e1`` (chord
          direction), ``chord0``, ``chord1``, ``span``, ``twist`` (degrees, linear along the
          span), ``pivot`` (chord fraction of the twist axis).

        Kind-specific entries (``radius``, ``length``, ``angle``, ``pitch``...) use the names of
        the result document's set parameters.
    material : str
        ``"added"`` or ``"removed"`` (a bore).
    """

    name: str
    kind: str
    params: dict = field(hash=False)
    material: str = "added"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"unknown sweep kind {self.kind!r}; expected one of {KINDS}")
        if self.params.get("surface") not in _SURFACES:
            raise ValueError(f"unknown surface type {self.params.get('surface')!r}")

    def distance(self, points) -> np.ndarray:
        """Distance from points to this component's analytic lateral surface.

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        (n,) float
            Euclidean distance (for ``"naca_loft"`` the distance within the section plane,
            which overestimates the true distance by a few per cent on the tapered surface).
        """
        p = _as_points(points)
        return _SURFACES[self.params["surface"]][0](p, self.params)

    def surface_points(self, n: int, random_state=0) -> np.ndarray:
        """Random points on the analytic lateral surface (uniform in its parameters).

        Parameters
        ----------
        n : int
        random_state : int or numpy.random.Generator

        Returns
        -------
        (n, 3) float
        """
        rng = np.random.default_rng(random_state)
        return _SURFACES[self.params["surface"]][1](int(n), self.params, rng)


@dataclass
class Sample:
    """A generated part: its mesh and the sweeps it is known to consist of.

    Attributes
    ----------
    name : str
    mesh : trimesh.Trimesh
        Watertight, consistently wound, outward normals (``mesh.volume > 0``).
    components : list of Component
    volume : float or None
        Analytic volume of the ideal solid where it is known in closed form (the mesh, with
        vertices on the surface, is slightly smaller).
    description : str
    options : dict
        The arguments it was built with (``resolution``, ``noise``, ``random_state``,
        ``cad_triangles``).
    size : float
        Bounding-box diagonal of the noise-free mesh.
    build_seconds : float
    caps : list of dict
        The flat faces that are no swept surface (end caps, shoulders, the plate's top and
        bottom), as ``{"surface": "disc", "center", "normal", "radius", "inner_radius"}`` or
        ``{"surface": "polygon", "origin", "normal", "e1", "profile" (k, 2)}``. A point nearer
        to a cap than to every lateral surface is labelled -1.
    """

    name: str
    mesh: trimesh.Trimesh
    components: list
    volume: float | None = None
    description: str = ""
    options: dict = field(default_factory=dict)
    size: float = 0.0
    build_seconds: float = 0.0
    caps: list = field(default_factory=list)

    @property
    def tolerance(self) -> float:
        """Default labelling tolerance, :data:`LABEL_TOLERANCE` times :attr:`size`."""
        size = self.size if self.size > 0 else float(np.linalg.norm(self.mesh.extents))
        return LABEL_TOLERANCE * size

    @property
    def component_names(self) -> list:
        """Names of :attr:`components`, in order."""
        return [c.name for c in self.components]

    def component_index(self, name: str) -> int:
        """Index of the component called ``name``."""
        for i, comp in enumerate(self.components):
            if comp.name == name:
                return i
        raise KeyError(f"{self.name} has no component {name!r}; it has {self.component_names}")

    def component_distances(self, points) -> np.ndarray:
        """Distance of each point to each component's lateral surface.

        Parameters
        ----------
        points : (n, 3) float

        Returns
        -------
        (n, c) float
            Column ``j`` is ``components[j].distance(points)``.
        """
        p = _as_points(points)
        if not self.components:
            return np.empty((len(p), 0))
        return np.column_stack([c.distance(p) for c in self.components])

    def cap_distances(self, points) -> np.ndarray:
        """Distance of each point to each flat cap of :attr:`caps`, (n, k) float."""
        p = _as_points(points)
        if not self.caps:
            return np.empty((len(p), 0))
        return np.column_stack([_CAPS[c["surface"]](p, c) for c in self.caps])

    def component_of(self, points, tol: float | None = None) -> np.ndarray:
        """Label points by the component whose analytic lateral surface they lie on.

        Parameters
        ----------
        points : (n, 3) float
            Any points: mesh vertices, face centres, section points.
        tol : float, optional
            Largest accepted distance; default :attr:`tolerance` (2 % of the part size).

        Returns
        -------
        (n,) int
            Index into :attr:`components` of the nearest lateral surface within ``tol``;
            -1 where there is none (points far from the part) or where a flat cap of
            :attr:`caps` is nearer still (end caps, shoulders, faces that are no swept
            surface; points on a rim, at equal distance, keep the lateral label).
        """
        tol = self.tolerance if tol is None else float(tol)
        if not (tol >= 0):
            raise ValueError(f"tol must be >= 0, got {tol}")
        p = _as_points(points)
        d = self.component_distances(p)
        if d.shape[1] == 0:
            return np.full(len(d), -1, dtype=np.int64)
        best = np.argmin(d, axis=1)
        nearest = d[np.arange(len(d)), best]
        labels = best.astype(np.int64)
        labels[nearest > tol] = -1
        margin = 1e-9 * max(self.size, 1.0)
        for cap in self.caps:
            # a cap is no nearer than its plane: test only the points that plane is near
            near = np.flatnonzero((labels >= 0) & (_cap_plane_distance(p, cap) < nearest))
            if len(near):
                d_cap = _CAPS[cap["surface"]](p[near], cap)
                labels[near[d_cap < nearest[near] - margin]] = -1
        return labels

    def vertex_labels(self, tol: float | None = None) -> np.ndarray:
        """:meth:`component_of` the mesh vertices, (n_vertices,) int."""
        return self.component_of(self.mesh.vertices, tol)

    def face_labels(self, tol: float | None = None) -> np.ndarray:
        """:meth:`component_of` the face centroids, (n_faces,) int."""
        return self.component_of(self.mesh.triangles_center, tol)


SAMPLES: dict[str, Callable[..., Sample]] = {}


# --------------------------------------------------------------------------------------------
# Public entry points
# --------------------------------------------------------------------------------------------


def make_sample(name: str, resolution: float | None = None, noise: float = 0.0,
                random_state=0, cad_triangles: bool = False) -> Sample:
    """Build one sample part by name.

    Parameters
    ----------
    name : str
        A key of :data:`SAMPLES`.
    resolution : float, optional
        Target triangle edge length in model units (mm); smaller means more triangles (faces
        grow as ``1 / resolution**2``). Default: the sample's own, giving 5k-20k faces.
    noise : float
        Standard deviation of an isotropic Gaussian displacement of every vertex, as a fraction
        of the bounding-box diagonal (0 = exact).
    random_state : int or numpy.random.Generator
        Seed of the noise; same arguments give identical vertices.
    cad_triangles : bool
        Imitate a CAD export: no subdivision of flat faces and straight rulings (long slivers),
        a fixed 10 degree step around circles. ``make_sample("box", cad_triangles=True)`` has
        the minimal 12 triangles.

    Returns
    -------
    Sample
    """
    try:
        factory = SAMPLES[name]
    except KeyError:
        raise ValueError(f"unknown sample {name!r}; known: {sorted(SAMPLES)}") from None
    return factory(resolution=resolution, noise=noise, random_state=random_state,
                   cad_triangles=cad_triangles)


def make_benchmark_mesh(n_faces_target: int, random_state=0, noise: float = 0.0,
                        sample: str = "box_cylinders") -> trimesh.Trimesh:
    """A generated part with about ``n_faces_target`` well-shaped triangles.

    The part (by default the paper's Fig. 20 cube crossed by two cylinders) is rebuilt at the
    edge length that gives the requested face count, usually within 5 %.

    Parameters
    ----------
    n_faces_target : int
        Wanted number of faces, e.g. 10_000, 50_000 or 200_000.
    random_state : int or numpy.random.Generator
        Seed of the optional noise.
    noise : float
        Vertex noise as in :func:`make_sample`.
    sample : str
        Which sample part to refine.

    Returns
    -------
    trimesh.Trimesh
    """
    target = int(n_faces_target)
    if target < 500 or target > 5_000_000:
        raise ValueError(f"n_faces_target must be within 500..5000000, got {n_faces_target}")
    factory = SAMPLES.get(sample)
    if factory is None:
        raise ValueError(f"unknown sample {sample!r}; known: {sorted(SAMPLES)}")
    h = factory.default_resolution
    best = None
    for _ in range(4):
        s = factory(resolution=h, noise=0.0)
        n = len(s.mesh.faces)
        if best is None or abs(n - target) < abs(len(best.mesh.faces) - target):
            best = s
        if abs(n - target) <= 0.03 * target:
            break
        h *= math.sqrt(n / target)
    mesh = best.mesh
    if noise:
        mesh = _add_noise(mesh, noise, random_state)
    return mesh


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------


def _as_points(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be an (n, 3) array, got shape {p.shape}")
    return p


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _vec(v) -> np.ndarray:
    return np.asarray(v, dtype=np.float64).reshape(3)


def _frame(axis, e1_hint=None):
    """Orthonormal (e1, e2) with ``e1 x e2 = axis``."""
    a = _unit(_vec(axis))
    if e1_hint is None:
        e1_hint = [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]
    e1 = _vec(e1_hint)
    e1 = _unit(e1 - (e1 @ a) * a)
    return e1, np.cross(a, e1)


def _perpendicular(t: np.ndarray) -> np.ndarray:
    """Some unit vectors perpendicular to each row of ``t`` (n, 3)."""
    helper = np.where(np.abs(t[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    return _unit(np.cross(t, helper))


def _tolist(v):
    return np.asarray(v, dtype=np.float64).tolist()


def _add_noise(mesh: trimesh.Trimesh, noise: float, random_state) -> trimesh.Trimesh:
    """Copy of ``mesh`` with Gaussian vertex noise, sigma = noise * bbox diagonal."""
    sigma = float(noise) * float(np.linalg.norm(mesh.extents))
    rng = np.random.default_rng(random_state)
    v = mesh.vertices + rng.normal(0.0, sigma, size=mesh.vertices.shape)
    return trimesh.Trimesh(v, mesh.faces.copy(), process=False)


def _ring_params(n: int, phase: float = 0.0) -> np.ndarray:
    """Parameters (n,) in [0, 1), ascending, of ``n`` equally spaced ring points."""
    return (np.arange(n) + (phase % 1.0)) / n


def _ring_count(length: float, h: float, minimum: int = 3) -> int:
    return max(int(minimum), round(float(length / h)))


def _segments(length: float, step: float) -> int:
    return max(1, round(float(length / step)))


# --------------------------------------------------------------------------------------------
# Mesh construction: ring stacks, caps, boxes, unions
# --------------------------------------------------------------------------------------------


def _zip_rings(ia: np.ndarray, ta: np.ndarray, ib: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Triangles joining two closed rings with possibly different point counts.

    Parameters
    ----------
    ia, ib : (na,), (nb,) int
        Vertex indices of the rings, in ring order (counter-clockwise about the stack
        direction, which runs from ring a to ring b).
    ta, tb : (na,), (nb,) float
        Ascending ring parameters in [0, 1) (angle / 2 pi). A ring of one point is a pole.

    Returns
    -------
    (na + nb, 3) int, minus degenerate triangles at poles
        Wound so the normal is ``ring direction x stack direction``.
    """
    na, nb = len(ia), len(ib)
    j0 = int(np.argmin(np.abs(((tb - ta[0]) + 0.5) % 1.0 - 0.5)))
    off = tb[j0] - ta[0]
    shift = -1.0 if off > 0.5 else (1.0 if off < -0.5 else 0.0)
    ka = np.arange(1, na + 1)
    kb = np.arange(1, nb + 1)
    ua = ta[ka % na] + ka // na
    ub = tb[(j0 + kb) % nb] + (j0 + kb) // nb + shift
    order = np.argsort(np.concatenate([ua, ub]), kind="stable")
    is_a = order < na
    i = np.cumsum(is_a) - is_a
    j = np.cumsum(~is_a) - (~is_a)
    a0 = ia[i % na]
    a1 = ia[(i + 1) % na]
    b0 = ib[(j0 + j) % nb]
    b1 = ib[(j0 + j + 1) % nb]
    tri = np.where(is_a[:, None], np.column_stack([a0, a1, b0]), np.column_stack([a0, b1, b0]))
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    return tri[keep]


def _stack(rings: list, periodic: bool = False):
    """Vertices and faces of a surface made of consecutive closed rings.

    Parameters
    ----------
    rings : list of ((n_i, 3) float, (n_i,) float)
        Ring points and their parameters; a ring of one point is a pole (closes the surface).
    periodic : bool
        Join the last ring to the first (a torus).

    Returns
    -------
    vertices : (v, 3) float
    faces : (f, 3) int
    starts : (len(rings) + 1,) int
        Index of the first vertex of each ring.
    """
    counts = [len(r[0]) for r in rings]
    starts = np.concatenate([[0], np.cumsum(counts)])
    verts = np.concatenate([np.asarray(r[0], dtype=np.float64) for r in rings])
    faces = []
    pairs = list(itertools.pairwise(range(len(rings))))
    if periodic:
        pairs.append((len(rings) - 1, 0))
    for a, b in pairs:
        ia = np.arange(starts[a], starts[a + 1])
        ib = np.arange(starts[b], starts[b + 1])
        faces.append(_zip_rings(ia, rings[a][1], ib, rings[b][1]))
    return verts, np.concatenate(faces), starts


def _segment_distance_2d(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (q, k) from points p (q, 2) to segments a-b (k, 2)."""
    ab = b - a
    ap = p[:, None, :] - a[None, :, :]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-300), 0.0, 1.0)
    d = ap - t[..., None] * ab
    return np.sqrt((d * d).sum(-1))


def _inside_polygon(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd test of points p (q, 2) against a closed polygon (k, 2)."""
    x, y = p[:, :1], p[:, 1:2]
    x0, y0 = poly[:, 0], poly[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return (crosses & (x < xi)).sum(axis=1) % 2 == 1


def _cap(boundary: np.ndarray, h: float, fan: bool = False):
    """Triangulate a flat cap bounded by a closed counter-clockwise polygon.

    Parameters
    ----------
    boundary : (k, 2) float
        The cap's rim (a ring of the adjoining surface), counter-clockwise, convex or nearly.
    h : float
        Target edge length of the interior points (a hexagonal lattice).
    fan : bool
        No interior points: a fan from boundary point 0 (a CAD export's cap).

    Returns
    -------
    interior : (q, 2) float
    faces : (f, 3) int
        Counter-clockwise triangles indexing ``concatenate([boundary, interior])``.
    """
    k = len(boundary)
    if fan:
        i = np.arange(1, k - 1)
        return np.empty((0, 2)), np.column_stack([np.zeros_like(i), i, i + 1])
    lo, hi = boundary.min(axis=0), boundary.max(axis=0)
    centre = 0.5 * (lo + hi)
    dy = h * _SQRT3_2
    nj = math.ceil((hi[1] - lo[1]) / (2 * dy)) + 1
    ni = math.ceil((hi[0] - lo[0]) / (2 * h)) + 1
    jj, ii = np.meshgrid(np.arange(-nj, nj + 1), np.arange(-ni, ni + 1), indexing="ij")
    lattice = np.column_stack([(ii + 0.5 * (jj % 2)).ravel() * h, jj.ravel() * dy]) + centre
    lattice = lattice[_inside_polygon(lattice, boundary)]
    if len(lattice):
        seg = _segment_distance_2d(lattice, boundary, np.roll(boundary, -1, axis=0))
        lattice = lattice[seg.min(axis=1) > 0.6 * h]
    pts = np.concatenate([boundary, lattice])
    tri = Delaunay(pts).simplices
    centroid = pts[tri].mean(axis=1)
    tri = tri[_inside_polygon(centroid, boundary)]
    e1 = pts[tri[:, 1]] - pts[tri[:, 0]]
    e2 = pts[tri[:, 2]] - pts[tri[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    tri[cw] = tri[cw][:, ::-1]
    # Every rim edge must be used exactly once, and nothing else may be a boundary.
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    rim = np.sort(np.column_stack([np.arange(k), (np.arange(k) + 1) % k]), axis=1)
    open_edges = uniq[count == 1]
    if len(open_edges) != k or not np.array_equal(
            np.unique(rim, axis=0), open_edges) or (count > 2).any():
        raise RuntimeError("cap triangulation failed (non-convex rim?)")
    return lattice, tri


def _tube_rings(centres, tangents, normals, profile_fn, counts, phases):
    """Rings of a swept profile.

    Parameters
    ----------
    centres, tangents, normals : (m, 3) float
        Path points, unit tangents and unit normals (the profile's u axis); the profile's v
        axis is ``tangent x normal``.
    profile_fn : callable
        ``profile_fn(i, t) -> (len(t), 2)`` profile points of ring ``i`` at parameters ``t``,
        counter-clockwise in (u, v).
    counts : (m,) int
    phases : (m,) float

    Returns
    -------
    list of ((n_i, 3) float, (n_i,) float)
    """
    rings = []
    for i in range(len(centres)):
        t = _ring_params(int(counts[i]), phases[i])
        uv = profile_fn(i, t)
        b = np.cross(tangents[i], normals[i])
        pts = centres[i] + uv[:, :1] * normals[i] + uv[:, 1:2] * b
        rings.append((pts, t))
    return rings


def _capped_tube(rings, frames_start, frames_end, h: float, fan: bool) -> trimesh.Trimesh:
    """A tube from its rings plus flat caps on the first and the last ring.

    Parameters
    ----------
    rings : list of ((n_i, 3) float, (n_i,) float)
    frames_start, frames_end : tuple of (3,) float
        ``(centre, tangent, normal)`` of the first and last ring's plane.
    h : float
    fan : bool

    Returns
    -------
    trimesh.Trimesh
    """
    verts, faces, starts = _stack(rings)
    parts_v = [verts]
    parts_f = [faces]
    n_v = len(verts)
    for which, (c, t, nrm) in ((0, frames_start), (len(rings) - 1, frames_end)):
        ids = np.arange(starts[which], starts[which + 1])
        b = np.cross(t, nrm)
        rim3 = verts[ids] - c
        rim = np.column_stack([rim3 @ nrm, rim3 @ b])
        interior, tri = _cap(rim, h, fan=fan)
        index = np.concatenate([ids, n_v + np.arange(len(interior))])
        tri = index[tri]
        if which == 0:
            tri = tri[:, ::-1]
        parts_v.append(c + interior[:, :1] * nrm + interior[:, 1:2] * b)
        parts_f.append(tri)
        n_v += len(interior)
    return _trimesh(np.concatenate(parts_v), np.concatenate(parts_f))


def _trimesh(vertices, faces) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.asarray(vertices, dtype=np.float64),
                           np.asarray(faces, dtype=np.int64), process=False)


def _resample_polyline(points: np.ndarray, step: float, cad: bool) -> np.ndarray:
    """Points along an open polyline (m, d), corners kept, segments split to about ``step``."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = 1 if cad else _segments(float(np.linalg.norm(b - a)), step)
        s = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + s * (b - a))
    return np.concatenate(out)


def _lathe(profile_rz, h: float, origin=(0, 0, 0), axis=(0, 0, 1), e1=None,
           cad: bool = False) -> trimesh.Trimesh:
    """Surface of revolution of a polyline profile, with uniform triangles.

    Parameters
    ----------
    profile_rz : (m, 2) float
        (radius, height) corners from the axis (radius 0) round to the axis again,
        counter-clockwise in the (r, z) half-plane: out along the bottom, up the outside,
        back in along the top (the material is on the left).
    h : float
        Target edge length; every ring gets ``round(2 pi r / h)`` points, rings are
        ``h * sqrt(3) / 2`` apart and staggered by half a step (equilateral triangles).
    origin, axis, e1 : (3,) float
        Where the profile's z axis goes; ``e1`` is the direction of angle 0.
    cad : bool
        No splitting of profile segments; every ring 36 points, no stagger.

    Returns
    -------
    trimesh.Trimesh
    """
    prof = _resample_polyline(np.asarray(profile_rz, dtype=np.float64), h * _SQRT3_2, cad)
    o, a = _vec(origin), _unit(_vec(axis))
    u, v = _frame(a, e1)
    rings = []
    for k, (r, z) in enumerate(prof):
        if r < 1e-9:
            rings.append((o[None, :] + z * a, np.zeros(1)))
            continue
        n = _CAD_SEGMENTS if cad else _ring_count(2 * math.pi * r, h)
        t = _ring_params(n, 0.0 if cad else 0.5 * k)
        ang = 2 * math.pi * t
        pts = o + z * a + r * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
        rings.append((pts, t))
    verts, faces, _ = _stack(rings)
    return _trimesh(verts, faces)


def _box_grid(lo, hi, h: float, cad: bool = False) -> trimesh.Trimesh:
    """Axis-aligned box with a uniform grid of right triangles on every face.

    Parameters
    ----------
    lo, hi : (3,) float
        Opposite corners.
    h : float
        Target grid step; ``cad=True`` gives the 12-triangle box.

    Returns
    -------
    trimesh.Trimesh
    """
    lo, hi = _vec(lo), _vec(hi)
    n = [1, 1, 1] if cad else [_segments(float(hi[k] - lo[k]), h) for k in range(3)]
    axes = [np.linspace(lo[k], hi[k], n[k] + 1) for k in range(3)]
    index = -np.ones([m + 1 for m in n], dtype=np.int64)
    grid = np.stack(np.meshgrid(*[np.arange(m + 1) for m in n], indexing="ij"), axis=-1)
    surface = ((grid == 0) | (grid == np.array(n))).any(axis=-1)
    index[surface] = np.arange(int(surface.sum()))
    ijk = grid[surface]
    verts = np.column_stack([axes[k][ijk[:, k]] for k in range(3)])
    faces = []
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        for side in (0, n[a]):
            sl = [slice(None)] * 3
            sl[a] = side
            ids = index[tuple(sl)]  # axes (b, c) in increasing order of axis number
            if b > c:
                ids = ids.T  # now ids[i_b, i_c]
            i, j = np.meshgrid(np.arange(n[b]), np.arange(n[c]), indexing="ij")
            i, j = i.ravel(), j.ravel()
            q00, q10 = ids[i, j], ids[i + 1, j]
            q11, q01 = ids[i + 1, j + 1], ids[i, j + 1]
            alt = (i + j) % 2 == 1
            t1 = np.where(alt[:, None], np.column_stack([q00, q10, q01]),
                          np.column_stack([q00, q10, q11]))
            t2 = np.where(alt[:, None], np.column_stack([q10, q11, q01]),
                          np.column_stack([q00, q11, q01]))
            tri = np.concatenate([t1, t2])  # counter-clockwise in (b, c): normal +a
            if side == 0:
                tri = tri[:, ::-1]
            faces.append(tri)
    return _trimesh(verts, np.concatenate(faces))


def _union(meshes: list) -> trimesh.Trimesh:
    """Boolean union with manifold3d (float64 when the installed version has ``Mesh64``)."""
    try:
        import manifold3d
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("this sample needs manifold3d for its boolean union: "
                          "pip install manifold3d") from exc
    mesh64 = getattr(manifold3d, "Mesh64", None)
    solids = []
    for m in meshes:
        v = np.ascontiguousarray(m.vertices, dtype=np.float64)
        f = np.ascontiguousarray(m.faces)
        if mesh64 is not None:
            mm = mesh64(vert_properties=v, tri_verts=f.astype(np.uint64))
        else:
            mm = manifold3d.Mesh(vert_properties=v.astype(np.float32),
                                 tri_verts=f.astype(np.uint32))
        solid = manifold3d.Manifold(mm)
        if solid.status() != manifold3d.Error.NoError:
            raise RuntimeError(f"manifold3d rejected an input mesh: {solid.status()}")
        solids.append(solid)
    result = solids[0]
    for s in solids[1:]:
        result = result + s
    out = result.to_mesh64() if mesh64 is not None else result.to_mesh()
    v = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    f = np.asarray(out.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(v, f, process=True)


@dataclass
class _Solid:
    """A primitive solid about to enter a union: its mesh plus the analytic geometry that lets
    vertices slide along its surface (see :func:`_repel`).

    Attributes
    ----------
    mesh : trimesh.Trimesh
    phi : callable
        ``phi(points (n, 3)) -> (n,)`` signed implicit function, < 0 inside.
    slide : callable
        ``slide(points (n, 3), patch (n,)) -> (projected (n, 3), normals (n, 3))``: closest
        points on the patch's analytic surface and the unit normals there.
    patch : (v,) int
        Smooth patch of each vertex; 0 for vertices on sharp edges, which never move.
    """

    mesh: trimesh.Trimesh
    phi: Callable
    slide: Callable
    patch: np.ndarray


def _cylinder_solid(r, length, h, cad, origin=(0, 0, 0), axis=(0, 0, 1), e1=None,
                    mesh=None, phi=None) -> _Solid:
    """A capped cylinder (or another lathe ``mesh`` whose outer wall is that cylinder)."""
    o, a = _vec(origin), _unit(_vec(axis))
    if mesh is None:
        mesh = _lathe([[0, 0], [r, 0], [r, length], [0, length]], h, o, a, e1, cad)

    def local(p):
        q = p - o
        t = q @ a
        radial = q - t[:, None] * a
        return t, radial, np.linalg.norm(radial, axis=1)

    def phi_cylinder(p):
        t, _, rho = local(p)
        return np.maximum(rho - r, np.maximum(-t, t - length))

    def slide(p, patch):
        t, radial, rho = local(p)
        out, nrm = p.copy(), np.zeros_like(p)
        side = patch == 1
        u = radial[side] / np.maximum(rho[side], 1e-300)[:, None]
        out[side] = o + t[side, None] * a + r * u
        nrm[side] = u
        for k, level, sign in ((2, 0.0, -1.0), (3, length, 1.0)):
            cap = patch == k
            out[cap] = p[cap] - (t[cap] - level)[:, None] * a
            nrm[cap] = sign * a
        return out, nrm

    t, _, rho = local(mesh.vertices)
    eps = 1e-7 * max(r, length)
    patch = np.zeros(len(t), dtype=np.int64)
    patch[(np.abs(rho - r) < eps) & (t > eps) & (t < length - eps)] = 1
    patch[(np.abs(t) < eps) & (rho < r - eps)] = 2
    patch[(np.abs(t - length) < eps) & (rho < r - eps)] = 3
    return _Solid(mesh, phi_cylinder if phi is None else phi, slide, patch)


def _box_solid(lo, hi, h, cad) -> _Solid:
    lo, hi = _vec(lo), _vec(hi)
    mesh = _box_grid(lo, hi, h, cad)

    def phi(p):
        return np.maximum(lo - p, p - hi).max(axis=1)

    def slide(p, patch):
        out, nrm = p.copy(), np.zeros_like(p)
        for k in range(6):
            sel = patch == k + 1
            axis, level = k // 2, (lo, hi)[k % 2][k // 2]
            out[sel, axis] = level
            nrm[sel, axis] = 1.0 if k % 2 else -1.0
        return out, nrm

    v = mesh.vertices
    eps = 1e-7 * float(np.max(hi - lo))
    at = np.stack([np.abs(v - lo) < eps, np.abs(v - hi) < eps], axis=-1)  # (n, 3, 2)
    patch = np.zeros(len(v), dtype=np.int64)
    single = at.reshape(len(v), 6).sum(axis=1) == 1
    face = np.argmax(at.reshape(len(v), 6), axis=1)  # 2 * axis + (0 at lo, 1 at hi)
    patch[single] = face[single] + 1
    return _Solid(mesh, phi, slide, patch)


def _torus_solid(prm, h, cad) -> _Solid:
    mesh = _torus_tube(prm, h, cad)
    c, a, s = _vec(prm["center"]), _unit(_vec(prm["axis"])), _unit(_vec(prm["start"]))
    w = np.cross(a, s)
    big, small = float(prm["major_radius"]), float(prm["minor_radius"])
    angle = math.radians(float(prm["angle"]))

    def centre_of(p):
        q = p - c
        plane = q - (q @ a)[:, None] * a
        rho = np.maximum(np.linalg.norm(plane, axis=1), 1e-300)
        return c + big * plane / rho[:, None]

    def phi(p):
        return np.linalg.norm(p - centre_of(p), axis=1) - small

    def slide(p, patch):
        cp = centre_of(p)
        nrm = _unit(p - cp)
        return cp + small * nrm, nrm

    v = mesh.vertices
    q = v - c
    ang = np.arctan2(q @ w, q @ s) % (2 * math.pi)
    eps = 1e-7 * big
    patch = (np.abs(phi(v)) < 1e-6 * small).astype(np.int64)
    if angle < 2 * math.pi - 1e-9:
        patch[(ang < eps) | (ang > angle - eps)] = 0
    return _Solid(mesh, phi, slide, patch)


def _repel(solid: _Solid, phi_other: Callable, delta: float, max_move: float) -> None:
    """Slide the vertices of ``solid`` that lie within ``delta`` of another solid's surface
    along their own analytic surface until they are ``delta`` away from it.

    Done before a boolean union, it keeps the cut curve off the vertices, so the union has no
    sliver triangles along the intersection (the shape is unchanged: the vertices stay on
    their surface).
    """
    v0 = solid.mesh.vertices
    ids = np.flatnonzero(solid.patch > 0)
    if len(ids):
        ids = ids[np.abs(phi_other(v0[ids])) < delta]
    if not len(ids):
        return
    start, patch = v0[ids], solid.patch[ids]
    p = start.copy()
    sign = np.where(phi_other(p) >= 0, 1.0, -1.0)
    eps = 1e-4 * delta
    for _ in range(6):
        f = phi_other(p)
        grad = np.column_stack([(phi_other(p + eps * e) - phi_other(p - eps * e)) / (2 * eps)
                                for e in np.eye(3)])
        _, nrm = solid.slide(p, patch)
        gt = grad - (grad * nrm).sum(axis=1)[:, None] * nrm
        gn = np.linalg.norm(gt, axis=1)
        ok = gn > 0.2
        step = np.where(ok, (sign * delta - f) / np.maximum(gn, 1e-12), 0.0)
        p = solid.slide(p + (step / np.maximum(gn, 1e-12))[:, None] * gt, patch)[0]
        move = p - start
        dist = np.linalg.norm(move, axis=1)
        far = dist > max_move
        if far.any():
            p[far] = solid.slide(start[far] + move[far] * (max_move / dist[far])[:, None],
                                 patch[far])[0]
    vertices = v0.copy()
    vertices[ids] = p
    solid.mesh = _trimesh(vertices, solid.mesh.faces)


def _union_solids(solids: list, h: float, cad: bool) -> trimesh.Trimesh:
    """Union of primitive solids; without ``cad`` the vertices near every intersection curve
    are first slid 0.3 h away from it (no slivers along the curve)."""
    if not cad:
        for i, si in enumerate(solids):
            for j, sj in enumerate(solids):
                if i != j:
                    _repel(si, sj.phi, 0.3 * h, 0.45 * h)
    mesh = _union([s.mesh for s in solids])
    return mesh if cad else _collapse_short_edges(mesh, 0.2 * h)


def _collapse_short_edges(mesh: trimesh.Trimesh, min_length: float) -> trimesh.Trimesh:
    """Collapse edges shorter than ``min_length`` to their midpoints, shortest first.

    A boolean union cuts the two surfaces along their intersection polyline, whose vertices
    (crossings of either mesh's edges) can be arbitrarily close; the triangles on such short
    pieces are slivers. An edge is collapsed only when that keeps the surface a 2-manifold
    (link condition) and turns no neighbouring triangle by more than 60 degrees.
    """
    v = mesh.vertices.copy()
    f = mesh.faces.copy()
    edges = mesh.edges_unique
    length = np.linalg.norm(v[edges[:, 0]] - v[edges[:, 1]], axis=1)
    short = np.flatnonzero(length < min_length)
    if not len(short):
        return mesh
    vertex_faces = [set() for _ in range(len(v))]
    for k, tri in enumerate(f):
        for x in tri:
            vertex_faces[x].add(k)
    alive = np.ones(len(f), dtype=bool)
    gone = np.zeros(len(v), dtype=bool)

    def normals(ids, verts):
        t = verts[f[ids]]
        return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])

    for e in short[np.argsort(length[short], kind="stable")]:
        a, b = (int(x) for x in edges[e])
        if gone[a] or gone[b] or np.linalg.norm(v[a] - v[b]) >= min_length:
            continue
        shared = vertex_faces[a] & vertex_faces[b]
        if len(shared) != 2:
            continue
        ring_a = {int(x) for k in vertex_faces[a] for x in f[k]} - {a}
        ring_b = {int(x) for k in vertex_faces[b] for x in f[k]} - {b}
        opposite = {int(x) for k in shared for x in f[k]} - {a, b}
        if (ring_a & ring_b) != opposite:
            continue
        others = np.array(sorted((vertex_faces[a] | vertex_faces[b]) - shared), dtype=np.int64)
        before = normals(others, v)
        old_a, old_b = v[a].copy(), v[b].copy()
        v[a] = v[b] = 0.5 * (old_a + old_b)
        after = normals(others, v)
        cos = (before * after).sum(1) / np.maximum(
            np.linalg.norm(before, axis=1) * np.linalg.norm(after, axis=1), 1e-300)
        if (cos < 0.5).any():
            v[a], v[b] = old_a, old_b
            continue
        for k in shared:
            alive[k] = False
            for x in f[k]:
                vertex_faces[x].discard(k)
        for k in vertex_faces[b]:
            f[k][f[k] == b] = a
            vertex_faces[a].add(k)
        vertex_faces[b] = set()
        gone[b] = True
    out = trimesh.Trimesh(v, f[alive], process=False)
    out.remove_unreferenced_vertices()
    return out


def _checked(mesh: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """Fail loudly unless the mesh is a closed, consistently and outward wound solid."""
    if not mesh.is_watertight or not mesh.is_winding_consistent:
        raise RuntimeError(f"sample {name!r}: mesh is not a closed consistently wound surface")
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.volume > 0:
        raise RuntimeError(f"sample {name!r}: mesh volume {mesh.volume} is not positive")
    return mesh


# --------------------------------------------------------------------------------------------
# Curves and frames
# --------------------------------------------------------------------------------------------


def _helix_curve(prm: dict, theta: np.ndarray):
    """Points and unit tangents (n, 3) of the helix centre line at angles ``theta`` (n,)."""
    o, a, s = _vec(prm["origin"]), _unit(_vec(prm["axis"])), _unit(_vec(prm["start"]))
    w = np.cross(a, s)
    rc, c = float(prm["coil_radius"]), float(prm["pitch"]) / (2 * math.pi)
    ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
    pts = o + rc * (ct * s + st * w) + (c * theta)[:, None] * a
    tan = _unit(rc * (-st * s + ct * w) + c * a)
    return pts, tan


def _bspline(prm: dict) -> BSpline:
    return BSpline(np.asarray(prm["knots"], dtype=np.float64),
                   np.asarray(prm["control_points"], dtype=np.float64), int(prm["degree"]))


@functools.lru_cache(maxsize=32)
def _bspline_table(key: tuple):
    """Dense arc-length table of a B-spline: (params (N,), points (N, 3), cumulative (N,))."""
    knots, ctrl, degree = key
    spl = BSpline(np.asarray(knots), np.asarray(ctrl).reshape(-1, 3), degree)
    u = np.linspace(knots[degree], knots[-degree - 1], 8001)
    pts = spl(u)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return u, pts, s


def _bspline_key(prm: dict) -> tuple:
    return (tuple(float(k) for k in prm["knots"]),
            tuple(float(c) for c in np.asarray(prm["control_points"]).ravel()),
            int(prm["degree"]))


def _torus_curve(prm: dict, phi: np.ndarray):
    """Centre-circle points, unit tangents and outward radial unit vectors at angles phi."""
    c, a, s = _vec(prm["center"]), _unit(_vec(prm["axis"])), _unit(_vec(prm["start"]))
    w = np.cross(a, s)
    cp, sp = np.cos(phi)[:, None], np.sin(phi)[:, None]
    radial = cp * s + sp * w
    return c + float(prm["major_radius"]) * radial, -sp * s + cp * w, radial


# --------------------------------------------------------------------------------------------
# NACA profile
# --------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _naca4(code: str, n: int = 801) -> np.ndarray:
    """Closed NACA 4-digit profile of unit chord, (2n - 2, 2), counter-clockwise from the
    trailing edge (closed trailing-edge thickness formula), leading edge at x = 0."""
    if len(code) != 4 or not code.isdigit():
        raise ValueError(f"NACA code must be 4 digits, got {code!r}")
    m, p, t = int(code[0]) / 100.0, int(code[1]) / 10.0, int(code[2:]) / 100.0
    beta = np.linspace(0.0, math.pi, n)
    x = 0.5 * (1.0 - np.cos(beta))
    yt = 5 * t * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                  - 0.1036 * x**4)
    yc = np.zeros_like(x)
    dyc = np.zeros_like(x)
    if m > 0 and p > 0:
        fore = x < p
        yc[fore] = m / p**2 * (2 * p * x[fore] - x[fore] ** 2)
        dyc[fore] = 2 * m / p**2 * (p - x[fore])
        aft = ~fore
        yc[aft] = m / (1 - p) ** 2 * ((1 - 2 * p) + 2 * p * x[aft] - x[aft] ** 2)
        dyc[aft] = 2 * m / (1 - p) ** 2 * (p - x[aft])
    th = np.arctan(dyc)
    upper = np.column_stack([x - yt * np.sin(th), yc + yt * np.cos(th)])
    lower = np.column_stack([x + yt * np.sin(th), yc - yt * np.cos(th)])
    return np.concatenate([upper[::-1], lower[1:-1]])


@functools.lru_cache(maxsize=8)
def _naca4_parameterisation(code: str, turn_weight: float = 0.03):
    """Ring parameter of each dense profile point: arc length plus some turning angle.

    Returns ``(profile (k, 2), t (k + 1,))`` with ``t`` ascending from 0 to 1 over the unit
    profile closed back to its first point, ``dt ~ ds + turn_weight * dtheta``: equal steps
    in ``t`` are equal arc lengths except round the leading edge, where points come about
    three times closer (its radius is 1.6 % of the chord).
    """
    prof = _naca4(code)
    closed = np.concatenate([prof, prof[:1]])
    seg = np.diff(closed, axis=0)
    ds = np.linalg.norm(seg, axis=1)
    ang = np.arctan2(seg[:, 1], seg[:, 0])
    turn = np.abs((np.diff(ang) + math.pi) % (2 * math.pi) - math.pi)
    turn = np.concatenate([[0.0], turn])  # the trailing-edge corner gets no extra points
    t = np.concatenate([[0.0], np.cumsum(ds + turn_weight * turn)])
    return prof, t / t[-1]


def _naca4_at(code: str, t: np.ndarray) -> np.ndarray:
    """Unit-chord profile points (len(t), 2) at ring parameters t in [0, 1)."""
    prof, tt = _naca4_parameterisation(code)
    closed = np.concatenate([prof, prof[:1]])
    return np.column_stack([np.interp(t, tt, closed[:, 0]), np.interp(t, tt, closed[:, 1])])


# --------------------------------------------------------------------------------------------
# Analytic distances and surface samplers
# --------------------------------------------------------------------------------------------


def _polyline_nearest(p: np.ndarray, line: np.ndarray, tree: cKDTree | None = None):
    """Nearest points on an open polyline (m, d) to points p (n, d).

    Returns ``(distance (n,), segment (n,) int, fraction (n,) unclamped)``.
    """
    if tree is None:
        tree = cKDTree(line)
    _, idx = tree.query(p)
    m = len(line)
    best_d = np.full(len(p), np.inf)
    best_s = np.zeros(len(p), dtype=np.int64)
    best_u = np.zeros(len(p))
    for off in (-1, 0):
        s = np.clip(idx + off, 0, m - 2)
        a, b = line[s], line[s + 1]
        ab = b - a
        u = ((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300)
        q = a + np.clip(u, 0.0, 1.0)[:, None] * ab
        d = np.linalg.norm(p - q, axis=1)
        better = d < best_d
        best_d[better], best_s[better], best_u[better] = d[better], s[better], u[better]
    return best_d, best_s, best_u


def _tube_distance(p: np.ndarray, radius: float, u_dense: np.ndarray, curve) -> np.ndarray:
    """Distance to the lateral surface of a finite tube of ``radius`` round a curve.

    Parameters
    ----------
    p : (n, 3) float
    radius : float
    u_dense : (m,) float
        Ascending curve parameters, dense enough that the polyline through them starts the
        Newton refinement of the nearest curve point in the right place.
    curve : callable
        ``curve(u (k,), order) -> (k, 3)``: point (order 0) or derivative (1, 2).

    Returns
    -------
    (n,) float
        ``| |p - C(u*)| - radius |`` at the nearest curve parameter ``u*``; past an end of
        the curve, the distance to that end's rim circle.
    """
    _, seg, frac = _polyline_nearest(p, curve(u_dense, 0))
    lo, hi = u_dense[0], u_dense[-1]
    u = u_dense[seg] + np.clip(frac, 0.0, 1.0) * (u_dense[seg + 1] - u_dense[seg])
    for _ in range(4):
        r, d1, d2 = curve(u, 0) - p, curve(u, 1), curve(u, 2)
        g = (r * d1).sum(axis=1)
        gp = (d1 * d1).sum(axis=1) + (r * d2).sum(axis=1)
        u = np.clip(u - g / np.where(gp > 1e-12, gp, np.inf), lo, hi)
    c = curve(u, 0)
    t = _unit(curve(u, 1))
    w = p - c
    along = (w * t).sum(axis=1)
    rho = np.linalg.norm(w - along[:, None] * t, axis=1)
    past = ((u <= lo) & (along < 0)) | ((u >= hi) & (along > 0))
    return np.where(past, np.hypot(rho - radius, along), np.abs(np.linalg.norm(w, axis=1) - radius))


def _axial(p, prm):
    o, a = _vec(prm["origin"]), _unit(_vec(prm["axis"]))
    q = p - o
    t = q @ a
    return q, t, a


def _dist_cylinder(p, prm):
    q, t, a = _axial(p, prm)
    rho = np.linalg.norm(q - t[:, None] * a, axis=1)
    dt = np.maximum(0.0, np.maximum(-t, t - float(prm["length"])))
    return np.hypot(rho - float(prm["radius"]), dt)


def _pts_cylinder(n, prm, rng):
    a = _unit(_vec(prm["axis"]))
    e1, e2 = _frame(a)
    ang = rng.uniform(0, 2 * math.pi, n)[:, None]
    t = rng.uniform(0, float(prm["length"]), n)[:, None]
    r = float(prm["radius"])
    return _vec(prm["origin"]) + t * a + r * (np.cos(ang) * e1 + np.sin(ang) * e2)


def _dist_cone(p, prm):
    q, t, a = _axial(p, prm)
    rho = np.linalg.norm(q - t[:, None] * a, axis=1)
    r0, r1, length = float(prm["radius0"]), float(prm["radius1"]), float(prm["length"])
    seg = _segment_distance_2d(np.column_stack([rho, t]), np.array([[r0, 0.0]]),
                               np.array([[r1, length]]))
    return seg[:, 0]


def _pts_cone(n, prm, rng):
    a = _unit(_vec(prm["axis"]))
    e1, e2 = _frame(a)
    r0, r1, length = float(prm["radius0"]), float(prm["radius1"]), float(prm["length"])
    ang = rng.uniform(0, 2 * math.pi, n)[:, None]
    f = rng.uniform(0, 1, n)[:, None]
    r = r0 + (r1 - r0) * f
    return _vec(prm["origin"]) + f * length * a + r * (np.cos(ang) * e1 + np.sin(ang) * e2)


def _prism_frame(prm):
    a = _unit(_vec(prm["axis"]))
    e1, e2 = _frame(a, prm["e1"])
    return a, e1, e2, np.asarray(prm["profile"], dtype=np.float64)


def _dist_prism(p, prm):
    a, e1, e2, poly = _prism_frame(prm)
    q = p - _vec(prm["origin"])
    t = q @ a
    uv = np.column_stack([q @ e1, q @ e2])
    d2 = _segment_distance_2d(uv, poly, np.roll(poly, -1, axis=0)).min(axis=1)
    dt = np.maximum(0.0, np.maximum(-t, t - float(prm["length"])))
    return np.hypot(d2, dt)


def _pts_prism(n, prm, rng):
    a, e1, e2, poly = _prism_frame(prm)
    closed = np.concatenate([poly, poly[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))])
    w = rng.uniform(0, s[-1], n)
    uv = np.column_stack([np.interp(w, s, closed[:, 0]), np.interp(w, s, closed[:, 1])])
    t = rng.uniform(0, float(prm["length"]), n)[:, None]
    return _vec(prm["origin"]) + t * a + uv[:, :1] * e1 + uv[:, 1:] * e2


def _dist_torus(p, prm):
    c, a, s = _vec(prm["center"]), _unit(_vec(prm["axis"])), _unit(_vec(prm["start"]))
    w = np.cross(a, s)
    big, small = float(prm["major_radius"]), float(prm["minor_radius"])
    angle = math.radians(float(prm["angle"]))
    q = p - c
    z = q @ a
    x, y = q @ s, q @ w
    rho = np.hypot(x, y)
    out = np.abs(np.hypot(rho - big, z) - small)
    if angle < 2 * math.pi - 1e-9:
        phi = np.arctan2(y, x) % (2 * math.pi)
        outside = phi > angle
        if outside.any():
            ends = []
            for phi_e in (0.0, angle):
                centre, tangent, _ = _torus_curve(prm, np.array([phi_e]))
                v = p[outside] - centre[0]
                along = v @ tangent[0]
                rr = np.linalg.norm(v - along[:, None] * tangent[0], axis=1)
                ends.append(np.hypot(rr - small, along))
            out[outside] = np.minimum(*ends)
    return out


def _pts_torus(n, prm, rng):
    a = _unit(_vec(prm["axis"]))
    phi = rng.uniform(0, math.radians(float(prm["angle"])), n)
    psi = rng.uniform(0, 2 * math.pi, n)[:, None]
    centre, _, radial = _torus_curve(prm, phi)
    r = float(prm["minor_radius"])
    return centre + r * (np.cos(psi) * radial + np.sin(psi) * a)


def _helix_derivatives(prm):
    """``curve(theta, order)`` of the helix centre line (see :func:`_tube_distance`)."""
    o, a, s0 = _vec(prm["origin"]), _unit(_vec(prm["axis"])), _unit(_vec(prm["start"]))
    w = np.cross(a, s0)
    rc, c = float(prm["coil_radius"]), float(prm["pitch"]) / (2 * math.pi)

    def curve(theta, order):
        ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
        if order == 0:
            return o + rc * (ct * s0 + st * w) + (c * theta)[:, None] * a
        if order == 1:
            return rc * (-st * s0 + ct * w) + c * a
        return -rc * (ct * s0 + st * w)

    return curve


def _dist_helix(p, prm):
    theta = np.linspace(0.0, 2 * math.pi * float(prm["turns"]),
                        int(64 * float(prm["turns"])) + 1)
    return _tube_distance(p, float(prm["tube_radius"]), theta, _helix_derivatives(prm))


def _pts_tube(centres, tangents, r, rng):
    n1 = _perpendicular(tangents)
    n2 = np.cross(tangents, n1)
    psi = rng.uniform(0, 2 * math.pi, len(centres))[:, None]
    return centres + r * (np.cos(psi) * n1 + np.sin(psi) * n2)


def _pts_helix(n, prm, rng):
    theta = rng.uniform(0, 2 * math.pi * float(prm["turns"]), n)
    centres, tangents = _helix_curve(prm, theta)
    return _pts_tube(centres, tangents, float(prm["tube_radius"]), rng)


def _dist_bspline_tube(p, prm):
    spl = _bspline(prm)
    derivs = (spl, spl.derivative(1), spl.derivative(2))
    u, _, _ = _bspline_table(_bspline_key(prm))
    return _tube_distance(p, float(prm["radius"]), u[::16],
                          lambda x, order: derivs[order](x))


def _pts_bspline_tube(n, prm, rng):
    u_tab, _, s = _bspline_table(_bspline_key(prm))
    spl = _bspline(prm)
    u = np.interp(rng.uniform(0, s[-1], n), s, u_tab)
    return _pts_tube(spl(u), _unit(spl.derivative()(u)), float(prm["radius"]), rng)


def _loft_frame(prm):
    a = _unit(_vec(prm["axis"]))
    e1, e2 = _frame(a, prm["e1"])
    return _vec(prm["origin"]), a, e1, e2


def _loft_section(prm, f):
    """Chord (n,) and twist angle (n,) radians at span fractions f (n,)."""
    c0, c1 = float(prm["chord0"]), float(prm["chord1"])
    return c0 + (c1 - c0) * f, math.radians(float(prm["twist"])) * f


def _dist_naca_loft(p, prm):
    o, a, e1, e2 = _loft_frame(prm)
    q = p - o
    z, u, v = q @ a, q @ e1, q @ e2
    span = float(prm["span"])
    f = np.clip(z / span, 0.0, 1.0)
    chord, th = _loft_section(prm, f)
    cs, sn = np.cos(th), np.sin(th)
    uu = (cs * u + sn * v) / chord + float(prm["pivot"])
    vv = (-sn * u + cs * v) / chord
    prof = _naca4(str(prm["code"]))
    closed = np.concatenate([prof, prof[:1]])
    d2, _, _ = _polyline_nearest(np.column_stack([uu, vv]), closed)
    dt = np.maximum(0.0, np.maximum(-z, z - span))
    return np.hypot(d2 * chord, dt)


def _pts_naca_loft(n, prm, rng):
    o, a, e1, e2 = _loft_frame(prm)
    f = rng.uniform(0, 1, n)
    chord, th = _loft_section(prm, f)
    uv = _naca4_at(str(prm["code"]), rng.uniform(0, 1, n))
    x = (uv[:, 0] - float(prm["pivot"])) * chord
    y = uv[:, 1] * chord
    cs, sn = np.cos(th), np.sin(th)
    u, v = cs * x - sn * y, sn * x + cs * y
    return o + (f * float(prm["span"]))[:, None] * a + u[:, None] * e1 + v[:, None] * e2


_SURFACES = {
    "cylinder": (_dist_cylinder, _pts_cylinder),
    "cone": (_dist_cone, _pts_cone),
    "prism": (_dist_prism, _pts_prism),
    "torus": (_dist_torus, _pts_torus),
    "helix": (_dist_helix, _pts_helix),
    "bspline_tube": (_dist_bspline_tube, _pts_bspline_tube),
    "naca_loft": (_dist_naca_loft, _pts_naca_loft),
}



def _dist_disc(p, cap):
    c, n = _vec(cap["center"]), _unit(_vec(cap["normal"]))
    q = p - c
    h = q @ n
    rho = np.linalg.norm(q - h[:, None] * n, axis=1)
    out = np.maximum(0.0, np.maximum(rho - float(cap["radius"]),
                                     float(cap.get("inner_radius", 0.0)) - rho))
    return np.hypot(h, out)


def _dist_polygon(p, cap):
    n = _unit(_vec(cap["normal"]))
    e1, e2 = _frame(n, cap["e1"])
    q = p - _vec(cap["origin"])
    h = q @ n
    uv = np.column_stack([q @ e1, q @ e2])
    poly = np.asarray(cap["profile"], dtype=np.float64)
    d2, _, _ = _polyline_nearest(uv, np.concatenate([poly, poly[:1]]))
    return np.hypot(h, np.where(_inside_polygon(uv, poly), 0.0, d2))


_CAPS = {"disc": _dist_disc, "polygon": _dist_polygon}


def _cap_plane_distance(p, cap):
    origin = cap["center"] if cap["surface"] == "disc" else cap["origin"]
    return np.abs((p - _vec(origin)) @ _unit(_vec(cap["normal"])))


def _disc(center, normal, radius, inner_radius=0.0) -> dict:
    return {"surface": "disc", "center": _tolist(center), "normal": _tolist(_unit(_vec(normal))),
            "radius": float(radius), "inner_radius": float(inner_radius)}


def _polygon(origin, normal, e1, profile) -> dict:
    return {"surface": "polygon", "origin": _tolist(origin),
            "normal": _tolist(_unit(_vec(normal))), "e1": _tolist(e1),
            "profile": _tolist(profile)}


def _cylinder_caps(comp: Component, which=(0, 1)) -> list:
    """End discs of a ``"cylinder"`` component (``which``: 0 = at origin, 1 = far end)."""
    prm = comp.params
    o, a = _vec(prm["origin"]), _vec(prm["axis"])
    ends = (o, o + float(prm["length"]) * a)
    return [_disc(ends[k], a, prm["radius"]) for k in which]


def _prism_caps(comp: Component) -> list:
    prm = comp.params
    o, a = _vec(prm["origin"]), _vec(prm["axis"])
    return [_polygon(o + k * float(prm["length"]) * a, a, prm["e1"], prm["profile"])
            for k in (0, 1)]


def _cylinder(name, origin, axis, radius, length, material="added"):
    return Component(name, "extrusion", {
        "surface": "cylinder", "origin": _tolist(origin), "axis": _tolist(_unit(_vec(axis))),
        "radius": float(radius), "length": float(length), "profile_shape": "circle"},
        material)


def _rectangle_prism(name, origin, axis, e1, width, depth, length):
    w, d = 0.5 * width, 0.5 * depth
    return Component(name, "extrusion", {
        "surface": "prism", "origin": _tolist(origin), "axis": _tolist(_unit(_vec(axis))),
        "e1": _tolist(e1), "profile": [[-w, -d], [w, -d], [w, d], [-w, d]],
        "length": float(length), "width": float(width), "depth": float(depth),
        "profile_shape": "rectangle"})


# --------------------------------------------------------------------------------------------
# The samples
# --------------------------------------------------------------------------------------------


def _register(name: str, default_resolution: float):
    """Register ``build(h, cad) -> Sample`` as the factory ``SAMPLES[name]``."""

    def decorate(build):
        @functools.wraps(build)
        def factory(resolution: float | None = None, noise: float = 0.0, random_state=0,
                    cad_triangles: bool = False) -> Sample:
            h = default_resolution if resolution is None else float(resolution)
            if not (math.isfinite(h) and h > 0):
                raise ValueError(f"resolution must be a positive edge length, got {resolution}")
            if h < default_resolution / 30:
                raise ValueError(f"resolution {h} would give far too many faces for {name!r} "
                                 f"(default {default_resolution}, smallest "
                                 f"{default_resolution / 30:.4g})")
            noise = float(noise)
            if not (math.isfinite(noise) and 0 <= noise < 0.1):
                raise ValueError(f"noise must be within [0, 0.1), got {noise}")
            start = time.perf_counter()
            sample = build(h, bool(cad_triangles))
            sample.mesh = _checked(sample.mesh, name)
            sample.size = float(np.linalg.norm(sample.mesh.extents))
            if noise > 0:
                sample.mesh = _add_noise(sample.mesh, noise, random_state)
            seed = int(random_state) if isinstance(random_state, (int, np.integer)) else None
            sample.options = {"resolution": h, "noise": noise, "random_state": seed,
                              "cad_triangles": bool(cad_triangles)}
            sample.build_seconds = time.perf_counter() - start
            return sample

        factory.default_resolution = default_resolution
        SAMPLES[name] = factory
        return factory

    return decorate


def _circle_profile(radius):
    def fn(_i, t):
        ang = 2 * math.pi * t
        return radius * np.column_stack([np.cos(ang), np.sin(ang)])
    return fn


def _tube_along(centres, tangents, normals, radius, h, cad, periodic=False):
    """Closed tube of circular section along sampled path points."""
    n = _CAD_SEGMENTS if cad else max(_MIN_TUBE_SEGMENTS,
                                      _ring_count(2 * math.pi * radius, h))
    m = len(centres)
    phases = np.zeros(m) if cad else 0.5 * np.arange(m)
    rings = _tube_rings(centres, tangents, normals, _circle_profile(radius), np.full(m, n),
                        phases)
    if periodic:
        verts, faces, _ = _stack(rings, periodic=True)
        return _trimesh(verts, faces)
    h_cap = min(h, 2 * math.pi * radius / n * 1.05)
    return _capped_tube(rings, (centres[0], tangents[0], normals[0]),
                        (centres[-1], tangents[-1], normals[-1]), h_cap, cad)


def _path_samples(length, h, cad, total_turning, radius):
    """Number of path intervals of a tube of ``radius``.

    About ``h * sqrt(3) / 2`` apart, but at most twice the spacing round the section (which
    has at least 24 points) so thin tubes get no long triangles; for ``cad`` a 10 degree
    turning step.
    """
    if cad:
        return max(1, math.ceil(total_turning / math.radians(10.0)))
    n = max(_MIN_TUBE_SEGMENTS, _ring_count(2 * math.pi * radius, h))
    return _segments(length, min(h, 2.0 * 2 * math.pi * radius / n) * _SQRT3_2)


def _torus_tube(prm, h, cad):
    angle = math.radians(float(prm["angle"]))
    full = angle >= 2 * math.pi - 1e-9
    big, small = float(prm["major_radius"]), float(prm["minor_radius"])
    # sample along the mean circumference so inner and outer triangles balance
    m = _path_samples(big * angle, h, cad, angle, small)
    phi = (np.arange(m) / m if full else np.arange(m + 1) / m) * angle
    centres, tangents, radial = _torus_curve(prm, phi)
    return _tube_along(centres, tangents, radial, small, h, cad, periodic=full)


@_register("cylinder", 1.4)
def _sample_cylinder(h, cad):
    r, length = 10.0, 100.0
    mesh = _lathe([[0, 0], [r, 0], [r, length], [0, length]], h, cad=cad)
    comp = _cylinder("main_cylinder", (0, 0, 0), (0, 0, 1), r, length)
    return Sample("cylinder", mesh, [comp], caps=_cylinder_caps(comp),
                  volume=math.pi * r * r * length,
                  description="capped cylinder r=10, length 100 along +z from the origin")


@_register("box", 1.6)
def _sample_box(h, cad):
    size = np.array([40.0, 20.0, 100.0])
    lo = np.array([-20.0, -10.0, 0.0])
    mesh = _box_grid(lo, lo + size, h, cad)
    comp = _rectangle_prism("box", (0, 0, 0), (0, 0, 1), (1, 0, 0), 40.0, 20.0, 100.0)
    return Sample("box", mesh, [comp], caps=_prism_caps(comp), volume=float(np.prod(size)),
                  description="box 40 x 20 x 100, long axis +z from the origin (an extrusion "
                              "of a 40 x 20 rectangle; the z faces are caps)")


def _torus_params(center, axis, start, big, small, angle):
    return {"surface": "torus", "center": _tolist(center), "axis": _tolist(_unit(_vec(axis))),
            "start": _tolist(_unit(_vec(start))), "major_radius": float(big),
            "minor_radius": float(small), "radius": float(small), "angle": float(angle),
            "axis_point": _tolist(center), "axis_direction": _tolist(_unit(_vec(axis)))}


def _torus_caps(prm) -> list:
    phi = np.array([0.0, math.radians(float(prm["angle"]))])
    centres, tangents, _ = _torus_curve(prm, phi)
    return [_disc(centres[k], tangents[k], prm["minor_radius"]) for k in (0, 1)]


@_register("torus", 1.5)
def _sample_torus(h, cad):
    prm = _torus_params((0, 0, 0), (0, 0, 1), (1, 0, 0), 30.0, 8.0, 360.0)
    mesh = _torus_tube(prm, h, cad)
    return Sample("torus", mesh, [Component("torus", "revolve", prm)],
                  volume=2 * math.pi**2 * 30.0 * 8.0**2,
                  description="full torus R=30, r=8 about +z (a circle revolved 360 degrees)")


@_register("torus_arc", 1.1)
def _sample_torus_arc(h, cad):
    prm = _torus_params((0, 0, 0), (0, 0, 1), (1, 0, 0), 30.0, 8.0, 180.0)
    mesh = _torus_tube(prm, h, cad)
    return Sample("torus_arc", mesh, [Component("torus_arc", "revolve", prm)],
                  caps=_torus_caps(prm), volume=math.pi**2 * 30.0 * 8.0**2,
                  description="half torus R=30, r=8 about +z from +x to -x, flat capped ends "
                              "(a circle revolved 180 degrees)")


@_register("cone_frustum", 1.3)
def _sample_cone(h, cad):
    r0, r1, length = 15.0, 7.0, 60.0
    mesh = _lathe([[0, 0], [r0, 0], [r1, length], [0, length]], h, cad=cad)
    comp = Component("frustum", "loft", {
        "surface": "cone", "origin": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
        "radius0": r0, "radius1": r1, "length": length, "profile_shape": "circle"})
    caps = [_disc((0, 0, 0), (0, 0, 1), r0), _disc((0, 0, length), (0, 0, 1), r1)]
    return Sample("cone_frustum", mesh, [comp], caps=caps,
                  volume=math.pi * length / 3 * (r0 * r0 + r0 * r1 + r1 * r1),
                  description="capped cone frustum, radius 15 at z=0 to 7 at z=60 (a loft of "
                              "two circles)")


@_register("spring", 1.3)
def _sample_spring(h, cad):
    prm = {"surface": "helix", "origin": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
           "start": [1.0, 0.0, 0.0], "coil_radius": 20.0, "pitch": 12.0, "turns": 3.0,
           "tube_radius": 3.0, "radius": 3.0, "handedness": "right"}
    total = 2 * math.pi * prm["turns"]
    c = prm["pitch"] / (2 * math.pi)
    length = total * math.hypot(prm["coil_radius"], c)
    curvature = prm["coil_radius"] / (prm["coil_radius"] ** 2 + c * c)
    m = _path_samples(length, h, cad, curvature * length, prm["tube_radius"])
    theta = np.linspace(0.0, total, m + 1)
    centres, tangents = _helix_curve(prm, theta)
    normals = rotation_minimizing_frames(centres, tangents, [1.0, 0.0, 0.0])
    mesh = _tube_along(centres, tangents, normals, prm["tube_radius"], h, cad)
    prm["length"] = length
    caps = [_disc(centres[k], tangents[k], prm["tube_radius"]) for k in (0, -1)]
    return Sample("spring", mesh, [Component("coil", "helical", prm)], caps=caps,
                  volume=math.pi * prm["tube_radius"] ** 2 * length,
                  description="helical tube: coil radius 20 about +z, pitch 12, 3 turns, tube "
                              "radius 3, flat capped ends")


@_register("tee", 1.4)
def _sample_tee(h, cad):
    r1, l1, r2, l2 = 10.0, 120.0, 8.0, 60.0
    main = _cylinder_solid(r1, l1, h, cad, origin=(-l1 / 2, 0, 0), axis=(1, 0, 0), e1=(0, 0, 1))
    branch = _cylinder_solid(r2, l2, h, cad)
    mesh = _union_solids([main, branch], h, cad)
    # overlap of the branch with the main cylinder: the part of x^2 + y^2 <= r2^2 below
    # z = sqrt(r1^2 - y^2)
    overlap = integrate.quad(lambda y: 2 * math.sqrt(r2 * r2 - y * y) * math.sqrt(r1 * r1 - y * y),
                             -r2, r2)[0]
    volume = math.pi * (r1 * r1 * l1 + r2 * r2 * l2) - overlap
    comps = [_cylinder("main_cylinder", (-l1 / 2, 0, 0), (1, 0, 0), r1, l1),
             _cylinder("branch_cylinder", (0, 0, 0), (0, 0, 1), r2, l2)]
    caps = _cylinder_caps(comps[0]) + _cylinder_caps(comps[1], which=(1,))
    return Sample("tee", mesh, comps, caps=caps, volume=volume,
                  description="tee: cylinder r=10 length 120 along x centred on the origin, "
                              "united with cylinder r=8 length 60 along +z from the origin")


@_register("stepped_shaft", 1.5)
def _sample_stepped_shaft(h, cad):
    steps = [(15.0, 40.0), (10.0, 50.0), (6.0, 30.0)]
    profile = [[0.0, 0.0]]
    z = 0.0
    comps = []
    for r, length in steps:
        profile += [[r, z], [r, z + length]]
        comps.append(_cylinder(f"step_r{r:g}", (0, 0, z), (0, 0, 1), r, length))
        z += length
    profile.append([0.0, z])
    mesh = _lathe(profile, h, cad=cad)
    caps = [_disc((0, 0, 0), (0, 0, 1), steps[0][0]), _disc((0, 0, z), (0, 0, 1), steps[-1][0])]
    caps += [_disc((0, 0, sum(s[1] for s in steps[:k + 1])), (0, 0, 1), steps[k][0],
                   steps[k + 1][0]) for k in range(len(steps) - 1)]
    return Sample("stepped_shaft", mesh, comps, caps=caps,
                  volume=math.pi * sum(r * r * length for r, length in steps),
                  description="coaxial cylinders along +z: r=15 (z 0-40), r=10 (40-90), "
                              "r=6 (90-120); the shoulders are flat caps")


@_register("plate_boss", 1.8)
def _sample_plate_boss(h, cad):
    plate = _box_solid((-50, -30, 0), (50, 30, 10), h, cad)
    boss_xy = (20.0, 0.0)
    r, top, z_start = 12.0, 40.0, 5.0  # the boss solid starts inside the plate
    boss = _cylinder_solid(r, top - z_start, h, cad, origin=(boss_xy[0], boss_xy[1], z_start))
    mesh = _union_solids([plate, boss], h, cad)
    comps = [_rectangle_prism("plate", (0, 0, 0), (0, 0, 1), (1, 0, 0), 100.0, 60.0, 10.0),
             _cylinder("boss", (boss_xy[0], boss_xy[1], 10.0), (0, 0, 1), r, top - 10.0)]
    caps = _prism_caps(comps[0]) + _cylinder_caps(comps[1], which=(1,))
    return Sample("plate_boss", mesh, comps, caps=caps,
                  volume=100 * 60 * 10 + math.pi * r * r * 30,
                  description="plate 100 x 60 x 10 (z 0-10, centred on the origin; an "
                              "extrusion along z) with a boss r=12 from z=10 to 40 at x=20")


@_register("box_cylinders", 2.1)
def _sample_box_cylinders(h, cad):
    half, r, length = 30.0, 12.0, 140.0
    cube = _box_solid((-half,) * 3, (half,) * 3, h, cad)
    cx = _cylinder_solid(r, length, h, cad, origin=(-length / 2, 0, 0), axis=(1, 0, 0),
                         e1=(0, 0, 1))
    cy = _cylinder_solid(r, length, h, cad, origin=(0, -length / 2, 0), axis=(0, 1, 0),
                         e1=(0, 0, 1))
    mesh = _union_solids([cube, cx, cy], h, cad)
    comps = [_rectangle_prism("cube", (0, 0, -half), (0, 0, 1), (1, 0, 0), 2 * half, 2 * half,
                              2 * half),
             _cylinder("cylinder_x", (-length / 2, 0, 0), (1, 0, 0), r, length),
             _cylinder("cylinder_y", (0, -length / 2, 0), (0, 1, 0), r, length)]
    outside = length - 2 * half
    caps = _prism_caps(comps[0]) + _cylinder_caps(comps[1]) + _cylinder_caps(comps[2])
    return Sample("box_cylinders", mesh, comps, caps=caps,
                  volume=(2 * half) ** 3 + 2 * math.pi * r * r * outside,
                  description="paper Fig. 20: cube 60 centred on the origin (an extrusion along "
                              "z; its z faces are caps) crossed by cylinders r=12 length 140 "
                              "along x and along y")


@_register("mug", 2.1)
def _sample_mug(h, cad):
    r_out, r_in, height, floor = 30.0, 26.0, 80.0, 6.0
    body_mesh = _lathe([[0, 0], [r_out, 0], [r_out, height], [r_in, height], [r_in, floor],
                        [0, floor]], h, cad=cad)

    def body_phi(p):
        rho = np.hypot(p[:, 0], p[:, 1])
        outer = np.maximum(rho - r_out, np.maximum(-p[:, 2], p[:, 2] - height))
        return np.maximum(outer, -np.maximum(rho - r_in, floor - p[:, 2]))

    body = _cylinder_solid(r_out, height, h, cad, mesh=body_mesh, phi=body_phi)
    body.patch[body.patch != 1] = 0  # only the outer wall meets the handle
    centre_x = 28.0  # handle ends inside the wall (r 26-30)
    prm = _torus_params((centre_x, 0.0, height / 2), (0, -1, 0), (0, 0, -1), 22.0, 4.0, 180.0)
    handle = _torus_solid(prm, h, cad)
    mesh = _union_solids([body, handle], h, cad)
    comps = [_cylinder("body", (0, 0, 0), (0, 0, 1), r_out, height),
             _cylinder("bore", (0, 0, floor), (0, 0, 1), r_in, height - floor, "removed"),
             Component("handle", "revolve", prm)]
    caps = [_disc((0, 0, 0), (0, 0, 1), r_out), _disc((0, 0, height), (0, 0, 1), r_out, r_in),
            _disc((0, 0, floor), (0, 0, 1), r_in)]
    return Sample("mug", mesh, comps, caps=caps, volume=None,
                  description="mug: body r=30 height 80 on z=0 with a bore r=26 from the top "
                              "down to z=6 (material removed), and a handle: tube r=4 along a "
                              "half circle R=22 in the xz plane centred at (28, 0, 40)")


_AIRFOIL = {"code": "2412", "chord0": 40.0, "chord1": 20.0, "span": 120.0, "twist": 30.0,
            "pivot": 0.25}


@_register("airfoil", 1.2)
def _sample_airfoil(h, cad):
    prm = {"surface": "naca_loft", "origin": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
           "e1": [1.0, 0.0, 0.0], **_AIRFOIL, "length": _AIRFOIL["span"]}
    code, span = prm["code"], prm["span"]
    unit = _naca4(code)
    closed = np.concatenate([unit, unit[:1]])
    perimeter = float(np.linalg.norm(np.diff(closed, axis=0), axis=1).sum())
    area = 0.5 * abs(float(np.dot(unit[:, 0], np.roll(unit[:, 1], -1))
                           - np.dot(unit[:, 1], np.roll(unit[:, 0], -1))))
    m = 6 if cad else _segments(span, h * _SQRT3_2)
    f = np.arange(m + 1) / m
    chord, twist = _loft_section(prm, f)
    counts = np.array([40 if cad else _ring_count(perimeter * c, h, 12) for c in chord])

    def profile(i, t):
        xy = _naca4_at(code, t) - [prm["pivot"], 0.0]
        xy = xy * chord[i]
        cs, sn = math.cos(twist[i]), math.sin(twist[i])
        return np.column_stack([cs * xy[:, 0] - sn * xy[:, 1], sn * xy[:, 0] + cs * xy[:, 1]])

    z = np.column_stack([np.zeros(m + 1), np.zeros(m + 1), f * span])
    tangents = np.tile([0.0, 0.0, 1.0], (m + 1, 1))
    normals = np.tile([1.0, 0.0, 0.0], (m + 1, 1))
    rings = _tube_rings(z, tangents, normals, profile, counts, np.zeros(m + 1))
    mesh = _capped_tube(rings, (z[0], tangents[0], normals[0]),
                        (z[-1], tangents[-1], normals[-1]), h, cad)
    c0, c1 = prm["chord0"], prm["chord1"]
    volume = area * span * (c0 * c0 + c0 * c1 + c1 * c1) / 3
    caps = []
    for k in (0, -1):
        xy = (unit[::4] - [prm["pivot"], 0.0]) * chord[k]
        cs, sn = math.cos(twist[k]), math.sin(twist[k])
        xy = np.column_stack([cs * xy[:, 0] - sn * xy[:, 1], sn * xy[:, 0] + cs * xy[:, 1]])
        caps.append(_polygon(z[k], (0, 0, 1), (1, 0, 0), xy))
    return Sample("airfoil", mesh, [Component("airfoil", "loft", prm)], caps=caps,
                  volume=volume,
                  description="lofted NACA 2412 wing along +z: chord 40 at z=0 tapering to 20 "
                              "at z=120, twisted 30 degrees about the quarter-chord line, flat "
                              "capped ends")


def _curved_sweep_params():
    ctrl = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [55.0, 25.0, 8.0], [80.0, 30.0, 20.0],
                     [100.0, 5.0, 25.0], [125.0, -10.0, 15.0], [150.0, 0.0, 10.0]])
    degree = 3
    inner = np.linspace(0, 1, len(ctrl) - degree + 1)[1:-1]
    knots = np.concatenate([np.zeros(degree + 1), inner, np.ones(degree + 1)])
    prm = {"surface": "bspline_tube", "control_points": ctrl.tolist(), "knots": knots.tolist(),
           "degree": degree, "radius": 5.0}
    _, _, s = _bspline_table(_bspline_key(prm))
    scale = 150.0 / s[-1]
    prm["control_points"] = (ctrl * scale).tolist()
    _, _, s = _bspline_table(_bspline_key(prm))
    prm["path_length"] = prm["length"] = float(s[-1])
    return prm


@_register("curved_sweep", 1.0)
def _sample_curved_sweep(h, cad):
    prm = _curved_sweep_params()
    u_tab, _, s_tab = _bspline_table(_bspline_key(prm))
    length = float(s_tab[-1])
    spl = _bspline(prm)
    d1, d2 = spl.derivative(1), spl.derivative(2)
    uu = u_tab[::10]
    k = np.linalg.norm(np.cross(d1(uu), d2(uu)), axis=1) / np.linalg.norm(d1(uu), axis=1) ** 3
    turning = float(np.sum(0.5 * (k[1:] + k[:-1]) * np.diff(s_tab[::10])))
    m = _path_samples(length, h, cad, turning, prm["radius"])
    u = np.interp(np.linspace(0.0, length, m + 1), s_tab, u_tab)
    centres = spl(u)
    tangents = _unit(d1(u))
    normals = rotation_minimizing_frames(centres, tangents, _perpendicular(tangents[:1])[0])
    mesh = _tube_along(centres, tangents, normals, prm["radius"], h, cad)
    caps = [_disc(centres[k], tangents[k], prm["radius"]) for k in (0, -1)]
    return Sample("curved_sweep", mesh, [Component("sweep", "sweep", prm)], caps=caps,
                  volume=math.pi * prm["radius"] ** 2 * length,
                  description="circle r=5 swept along a non-planar cubic B-spline path of "
                              "length 150, flat capped ends")
