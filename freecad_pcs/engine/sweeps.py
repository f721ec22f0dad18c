"""From a set of sections to a sweep feature (ALGORITHMS.md section 9, paper Table 1, Sec. 7.3).

:func:`describe_sets` is the pipeline's last stage: for every set of ``result.sets`` it fills
``kind``, ``params`` (KIND_PARAMS + ``evidence``), ``material``, ``ambiguous_with``,
``ambiguity_score``, ``order`` and ``trajectory``, as ``docs/result-schema.md`` describes.

Per set:

1. **Consistent subset.** Sections whose plane normals agree (within
   :data:`NEIGHBOUR_ANGLE_DEG`) with one of their :data:`NEIGHBOURS` nearest sections (by
   centroid) are linked; the largest linked group is the sweep, the rest are listed in
   ``evidence["rejected"]`` (a box cut in two directions, stray sections of a neighbour).
2. **Order and trajectory.** Centroids of full sections (closed, or open with an end gap below
   :data:`FULL_GAP` of their length) carry the path when there are enough of them. A line fit
   decides "straight": sections are then ordered by their projection on the line. Otherwise
   the diameter path of the centroids' minimum spanning tree orders them (a full loop, as a
   torus, gives the loop opened at its widest gap, and is detected as closed when that gap is
   small); every section gets the arc length of its projection on that path. The trajectory is
   a cubic B-spline (``splprep``, smoothing relative to the section size, periodic for loops)
   through the ordered centroids averaged in at most :data:`N_PATH_BINS` bins. Plane normals
   are oriented along the path tangent.
3. **Evidence** (``params["evidence"]``): residuals of line, circle and helix fits of the
   centroids relative to the set's bounding-box diagonal and to the section size; the angle
   between path tangent and plane normals; how far the planes are from containing one axis;
   the profile variation (size trend end to end, Procrustes disparity of the end profiles,
   total twist, consecutive statistics of the transforms between sections).
4. **Kind** (Table 1): constant profile + line = extrusion, + circle = revolve, + helix =
   helical, + free path = sweep; varying profile + line = loft, + curved path = swept_blend;
   fewer than :data:`MIN_SECTIONS` consistent sections or a path the normals do not follow
   (median tangent angle above :data:`TANGENT_TOL_DEG`) = unknown.
5. **Profiles** (:mod:`~freecad_pcs.engine.profiles`): every section in its own plane, in a
   frame transported along the path (revolve: axis and radial direction; helix: radial
   direction), resampled to one count, counter-clockwise, start points matched by FFT cross
   correlation; constant kinds store the mean profile, lofts :data:`MAX_PROFILES` or fewer
   evenly spaced ones; periodic cubic B-splines with one knot vector per set; primitives.
6. **Extent.** Extrusion length and revolve angle come from the mesh: faces whose vertices
   all lie on the swept surface (their profile-plane coordinates within a tolerance of the
   profile) are projected on the axis (extrusion) or on the angle about the axis (revolve);
   the covered run containing the sections is the extent.
7. **Material** (paper Fig. 19): the mean cosine between the surface normals at the section
   points and the direction from the path point to them: > :data:`MATERIAL_MIN` "added",
   < -:data:`MATERIAL_MIN` "removed" (a bore), else "unknown".
8. **Ambiguity** (paper Sec. 7.1): the region of a set is the mesh area (vertex areas) within
   a set-specific radius of its section points, with vertex normals agreeing with the section
   normals (so the two walls of a thin shell stay apart). Two sets are ``ambiguous_with``
   each other when the shared area is at least :data:`AMBIGUITY_MIN` of the smaller region
   (they explain the same part of the mesh: a box cut in two directions); a set's
   ``ambiguity_score`` is the share of its own region that its ambiguous partners also cover
   (0 when it has none).

Conventions of the parameters (beyond ``docs/result-schema.md``):

* every profile plane's normal is the direction of travel (path tangent);
* extrusion: ``direction`` points from ``start`` to the far end; the profile's ``xdir`` is the
  major axis of the middle section (a rectangle's width runs along it);
* revolve: ``axis_direction`` is oriented so the profile sweeps a *positive* ``angle``;
  ``start_angle`` is the angle of the start profile's radial direction about the axis,
  measured from ``reference_direction`` (the world axis least aligned with the revolve axis,
  made perpendicular to it); the profile plane has ``origin = axis_point``,
  ``xdir = axis_direction``, so its coordinates are (axial offset, distance from the axis);
* helical: ``axis_direction`` is oriented so the path rises along it, ``pitch > 0``, and
  ``handedness`` is intrinsic (right: counter-clockwise seen from the tip of the axis while
  rising); the profile plane is at ``start`` with ``xdir`` pointing away from the axis;
* loft / swept_blend: every profile in its own section plane, ``xdir`` parallel transported
  along the path, same start point and direction, one B-spline knot vector for all;
* ``order`` lists the consistent sections in trajectory order; the others are in
  ``params["evidence"]["rejected"]``;
* ``trajectory`` (a set key the schema does not list yet) is the path as a B-spline block in
  FreeCAD's form (:func:`~freecad_pcs.engine.profiles.bspline_to_scipy`) with 3D ``poles``,
  plus ``closed`` and ``length``: degree 1 from start to end for straight sets.

All tolerances are the named constants below, relative to the set's size.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from scipy import sparse
from scipy.interpolate import splev, splprep
from scipy.optimize import least_squares
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist, squareform

from freecad_pcs.engine import profiles as pf
from freecad_pcs.engine.types import Section, polyline_centroid

log = logging.getLogger(__name__)

#: Fewest consistent sections that make a sweep; fewer give kind "unknown".
MIN_SECTIONS = 3
#: An open section whose end gap is below this share of its length counts as full (closed).
FULL_GAP = 0.1
#: Full sections alone carry the path and the profile when they are at least this share of
#: the consistent ones (and at least MIN_SECTIONS).
MIN_FULL_SHARE = 0.1
#: Neighbours (by centroid) a section is compared with for the consistent subset.
NEIGHBOURS = 8
#: Largest angle between neighbouring plane normals within one sweep (degrees).
NEIGHBOUR_ANGLE_DEG = 25.0
#: Sections closer than this (joint space, in section sizes) are linked whatever their rank.
LINK_RADIUS = 0.5
#: Straight groups of sections with mean normals within this angle may be one extrusion (deg).
COLLINEAR_DEG = 5.0
#: Weight of the plane direction against the position (in section sizes) for neighbours.
DIRECTION_WEIGHT = 3.0
#: Path fits (line, circle, helix): accepted RMS residual, relative to the set's bbox diagonal.
PATH_TOL_DIAG = 0.012
#: ... or relative to the median section size (RMS radius), whichever is larger.
PATH_TOL_SIZE = 0.08
#: Plane normals all within this angle of their mean (90th percentile, degrees) make the
#: path straight even when partial sections scatter the centroids.
PARALLEL_DEG = 2.0
#: A circular path must span at least this angle (degrees), else it is no evidence of a revolve.
MIN_ARC_DEG = 20.0
#: Revolve: median angle between plane normals and the plane perpendicular to the axis (deg).
PLANE_AXIS_TOL_DEG = 8.0
#: Helix: the rise over the sections must exceed this share of the coil radius.
MIN_HELIX_RISE = 0.15
#: Profile constant: end-to-end size ratio of the trend below 1 + this.
SIZE_TOL = 0.05
#: Profile constant: Procrustes disparity between the end profiles below this.
SHAPE_TOL = 0.01
#: Profile constant: total twist of a non-round profile below this (degrees).
TWIST_TOL_DEG = 8.0
#: Open (partial) profiles: constant when the last third lies within this share of the size
#: of the curve drawn by the first third (median distance, in the common frame).
OVERLAY_TOL = 0.03
#: A profile is round (its twist is meaningless) when a circle fits within this share of r.
ROUND_TOL = 0.02
#: A free path is a sweep only if the plane normals follow its tangent within this (median).
TANGENT_TOL_DEG = 25.0
#: Trajectory smoothing: expected scatter of the centroids, relative to the section size.
PATH_SMOOTH = 0.03
#: Largest number of centroids in the minimum spanning tree that orders a curved set.
MAX_TREE_POINTS = 1500
#: At most this many averaged centroids are fitted by the trajectory spline.
N_PATH_BINS = 40
#: Points of the stored path of sweeps.
N_PATH_POINTS = 50
#: A path is a closed loop when its end gap is below this share of its length...
LOOP_GAP = 0.03
#: ... or below this multiple of the 90th percentile step between ordered centroids.
LOOP_STEPS = 4.0
#: Loft / swept blend: most and fewest stored profiles.
MAX_PROFILES = 8
MIN_PROFILES = 3
#: Mesh faces lie on the swept surface within this share of the section size...
SURFACE_TOL = 0.03
#: ... or this multiple of the profile scatter between sections, whichever is larger.
SURFACE_NOISE = 4.0
#: Loft ends: faces a cap profile crosses make at most this sine of angle with its plane
#: (a cap face is parallel to it).
SIDE_FACE_SIN = math.sin(math.radians(30.0))

#: Revolve extent: angular bin (degrees).
ANGLE_BIN_DEG = 0.5
#: Material: |mean cosine| needed for "added" / "removed".
MATERIAL_MIN = 0.3
#: Two sets are ambiguous when they share at least this share of the smaller region.
AMBIGUITY_MIN = 0.5
#: Points per section used for regions (ambiguity).
N_REGION_POINTS = 48
#: Region normals: vertex normal and section point normal agree within acos of this.
REGION_NORMAL_COS = 0.5

KINDS = ("extrusion", "revolve", "helical", "sweep", "loft", "swept_blend", "unknown")


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------


def describe_sets(result, model=None, workers: int = 1) -> None:
    """Fill every set of ``result.sets`` in place with its sweep description.

    Parameters
    ----------
    result : PcsResult
        ``result.sections`` and ``result.sets`` (dicts with ``id`` and ``section_ids``, as
        :func:`freecad_pcs.engine.pipeline.build_sets` makes them).
    model : MeshModel, optional
        The working mesh. Without it extents come from the sections alone and the ambiguity
        regions are made of section points.
    workers : int
        Processes for the sets' descriptions (``parallel.fork_map``, one set a job; the same
        descriptions in the same order for any number): a set's path fits and profiles do
        not depend on the other sets. An error other than the fits' own (which make the set
        ``unknown``) comes back from a worker as ``RuntimeError`` naming its job.

    Returns
    -------
    None
        Each set dict gets ``kind``, ``params`` (with ``evidence``), ``material``,
        ``ambiguous_with``, ``ambiguity_score``, ``order`` and ``trajectory`` (the path as a
        B-spline block with ``poles``, ``closed``, ``length``; ``None`` when unknown).
    """
    from freecad_pcs.engine.parallel import fork_map

    sections = result.sections
    members = []
    for s in result.sets:
        ids = [int(i) for i in s.get("section_ids", [])]
        bad = [i for i in ids if not 0 <= i < len(sections)]
        if bad:
            raise ValueError(f"set {s.get('id')} names sections {bad[:5]} that do not exist "
                             f"(result has {len(sections)})")
        members.append(ids)

    def job(k):
        secs = [sections[i] for i in members[k]]
        try:
            return describe_set(secs, model)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            log.warning("set %s: sweep description failed: %s", result.sets[k].get("id"), exc)
            return _unknown_description(secs, str(exc))

    regions = []
    for s, desc in zip(result.sets, fork_map(job, len(result.sets), workers)):
        regions.append(desc.pop("_region"))
        s.update(desc)
    _ambiguity(result.sets, regions, model)


def describe_set(sections: list[Section], model=None) -> dict:
    """Describe one set of sections as a sweep.

    Parameters
    ----------
    sections : list of Section
        The set's sections, any order.
    model : MeshModel, optional

    Returns
    -------
    dict
        ``kind``, ``params``, ``material``, ``order``, ``trajectory`` and, for
        :func:`describe_sets`, ``_region`` (points, normals and radius of the set's region).
    """
    geo = _SetGeometry(sections)
    if len(geo.inliers) < MIN_SECTIONS:
        return _unknown_description(sections, f"{len(geo.inliers)} consistent sections "
                                    f"(need {MIN_SECTIONS})", geo)
    geo.order_and_path()
    geo.fit_paths()
    geo.measure_profiles()
    kind, why = geo.classify()
    params = geo.kind_params(kind, model)
    if kind == "loft" and model is not None and geo.straight:
        params = _loft_to_caps(geo, sections, model, params)
    params["evidence"] = geo.evidence
    geo.evidence["reason"] = why
    material, score = geo.material()
    geo.evidence["material_score"] = score
    return {"kind": kind, "params": params, "material": material,
            "order": [int(geo.ids[i]) for i in geo.order],
            "trajectory": geo.trajectory_block(kind),
            "_region": geo.region()}


def _loft_to_caps(geo, sections, model, params) -> dict:
    """Loft parameters reaching the mesh's ends: profiles added where the surface stops.

    Seeds rarely fall on the last millimetres of a loft, so its outermost sections stop short
    of the caps (the airfoil's volume was 7% short). Planes across the axis are pushed from
    each outermost full section outwards while the mesh still gives a like chain there (closed
    as that section is, 0.5-2 times its length, centred on the axis, crossing only faces of
    the loft's side); the last one is a cap profile. With both added the set is measured
    again and lofted through them.
    """
    found = _loft_cap_sections(geo, model)
    caps = [c for c, _ in found]
    if not caps:
        geo.evidence["extent"] = {"source": "sections"}
        return params
    ext = _SetGeometry(list(sections) + caps)
    if len(ext.inliers) < MIN_SECTIONS:
        return params
    ext.order_and_path()
    added = {int(ext.ids[i]) for i in ext.inliers if ext.ids[i] < 0}
    if not ext.straight or len(added) != len(caps):
        geo.evidence["extent"] = {"source": "sections", "caps_rejected": len(caps) - len(added)}
        return params
    ext.fit_paths()
    ext.measure_profiles()
    out = ext.kind_params("loft", model)
    # the trajectory block and path length follow the extended loft too
    tt = np.array([ext.s[int(i)] for i in ext.order])
    geo.line_ends = (ext.cbar + tt.min() * ext.e, ext.cbar + tt.max() * ext.e)
    geo.path_length = float(tt.max() - tt.min())
    geo.evidence["path_length"] = geo.path_length
    geo.evidence["extent"] = {"source": "mesh", "cap_offsets": [off for _, off in found]}
    return out


def _loft_cap_sections(geo, model, max_steps: int = 64, bisections: int = 12) -> list:
    """(Section, offset beyond the end section) at each end of a straight loft's surface that
    reaches further than its sections (see :func:`_loft_to_caps`)."""
    from freecad_pcs.engine.sections import slice_chain, slicing_index

    index = slicing_index(model)
    steps = geo.steps[geo.steps > 1e-9 * max(geo.diag, 1e-300)]
    h = 0.5 * max(float(np.median(steps)) if len(steps) else 0.0, 0.05 * geo.size_med)
    if not h > 0:
        return []
    out = []
    full = [i for i in geo.order if geo.full[i] and geo.sections[i].closed]
    ends = (full[0], full[-1]) if full else (geo.order[0], geo.order[-1])
    for end, sgn in ((ends[0], -1.0), (ends[1], 1.0)):
        sec = geo.sections[end]
        # planes across the loft's axis (an end section may lean a few degrees: its plane
        # would touch a cap across the axis with one edge, and stop short by the lean)
        d = sgn * geo.e
        n = d
        pts0 = np.asarray(sec.points, dtype=np.float64)
        c0, length0 = geo.C[end], float(sec.length)

        def like(delta):
            res = slice_chain(index, pts0[0] + delta * d, n)
            if res is None:
                return None
            pts, nrm, edges, _start, closed = res
            if bool(closed) != bool(sec.closed) or len(pts) < 3:
                return None
            # every face the chain crosses is on the loft's side (normal across the plane),
            # none on a cap (normal along it): the face between consecutive crossed edges
            ef = model.edge_faces[edges]
            nxt = np.roll(ef, -1, axis=0) if closed else ef[1:]
            cur = ef if closed else ef[:-1]
            shared = np.where((cur[:, :1] == nxt).any(axis=1), cur[:, 0], cur[:, 1])
            if np.abs(model.face_normals[shared] @ n).max() > SIDE_FACE_SIN:
                return None
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            if closed:
                seg += float(np.linalg.norm(pts[0] - pts[-1]))
            if not 0.5 * length0 <= seg <= 2.0 * length0:
                return None
            centre = polyline_centroid(pts, bool(closed))
            off = centre - (c0 + delta * (d @ n) * n)
            if np.linalg.norm(off - (off @ n) * n) > 0.5 * max(geo.size[end], 1e-300):
                return None
            return pts, nrm, bool(closed)

        lo, hi, best = 0.0, None, None
        for k in range(1, max_steps + 1):
            r = like(k * h)
            if r is None:
                hi = k * h
                break
            lo, best = k * h, r
        if hi is None:
            continue  # no end found within reach: leave this end as it is
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            r = like(mid)
            if r is None:
                hi = mid
            else:
                lo, best = mid, r
        if best is None:
            continue  # the end section is already at the cap
        pts, nrm, closed = best
        out.append((Section(id=-1 - len(out), seed_vertex=-1, origin=pts0[0] + lo * d,
                            normal=n.copy(), points=pts, normals=nrm, closed=closed,
                            gauss_fit_error=0.0), float(lo)))
    return out


def _unknown_description(sections, why: str, geo=None) -> dict:
    if geo is None:
        geo = _SetGeometry(sections) if sections else None
    if geo is None or len(geo.ids) == 0:
        return {"kind": "unknown", "params": {"evidence": {"reason": why, "n_sections": 0}},
                "material": "unknown", "order": [], "trajectory": None,
                "_region": {"points": np.zeros((0, 3)), "normals": np.zeros((0, 3)),
                            "radius": 0.0}}
    idx = geo.inliers if len(geo.inliers) else np.arange(len(geo.ids))
    n0 = geo.N[idx[0]]
    t = geo.C[idx] @ n0
    geo.order = idx[np.argsort(t, kind="stable")]
    geo.origins = geo.C.copy()
    geo.oriented = geo.N.copy()
    material, score = geo.material()
    ev = dict(geo.evidence)
    ev.update({"reason": why, "material_score": score})
    return {"kind": "unknown", "params": {"evidence": ev}, "material": material,
            "order": [int(geo.ids[i]) for i in geo.order], "trajectory": None,
            "_region": geo.region()}


# --------------------------------------------------------------------------------------------
# one set
# --------------------------------------------------------------------------------------------


def _stats(x) -> dict:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"median": None, "max": None, "min": None}
    return {"median": float(np.median(x)), "max": float(x.max()), "min": float(x.min())}


def _angle_deg(a, b) -> np.ndarray:
    """Angle (degrees) between rows of a and b, ignoring sign: 0..90."""
    c = np.abs(np.sum(np.atleast_2d(a) * np.atleast_2d(b), axis=-1))
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


class _SetGeometry:
    """Everything measured on one set; methods run in order (see :func:`describe_set`)."""

    def __init__(self, sections: list[Section]):
        self.sections = list(sections)
        self.ids = np.array([s.id for s in sections], dtype=np.int64)
        k = len(sections)
        self.C = np.zeros((k, 3))
        self.N = np.zeros((k, 3))
        self.full = np.zeros(k, dtype=bool)
        self.size = np.zeros(k)
        self.evidence: dict = {"n_sections": k}
        for i, s in enumerate(sections):
            pts = np.asarray(s.points, dtype=np.float64).reshape(-1, 3)
            n = np.asarray(s.normal, dtype=np.float64)
            nn = np.linalg.norm(n)
            self.N[i] = n / nn if nn > 0 else np.array([0.0, 0.0, 1.0])
            length = s.length
            gap = float(np.linalg.norm(pts[0] - pts[-1])) if len(pts) > 1 else 0.0
            self.full[i] = bool(s.closed) or (len(pts) >= 6 and gap < FULL_GAP * length)
            self.C[i] = polyline_centroid(pts, self.full[i])
            if len(pts) >= 2 and length > 0:
                r = (pf.resample_closed(pts, 64) if self.full[i] else pf.resample_open(pts, 64))
                self.size[i] = float(np.sqrt(((r - r.mean(0)) ** 2).sum(1).mean()))
        self.inliers = self._consistent_subset()
        used = self.inliers
        pts = np.vstack([self.sections[i].points for i in used]) if len(used) else self.C
        self.diag = float(np.linalg.norm(pts.max(0) - pts.min(0))) if len(pts) else 0.0
        n_full = int(self.full[used].sum())
        self.path_idx = (used[self.full[used]]
                         if n_full >= max(MIN_SECTIONS, MIN_FULL_SHARE * len(used)) else used)
        self.size_med = float(np.median(self.size[self.path_idx])) if len(used) else 0.0
        self.evidence.update({
            "n_consistent": len(used), "n_full": n_full,
            "consistency": float(len(used) / max(k, 1)),
            "rejected": [int(self.ids[i]) for i in np.setdiff1d(np.arange(k), used)],
            "bbox_diagonal": self.diag, "section_size": self.size_med})
        self.order = used.copy()
        self.closed_path = False

    # -- 1. consistent subset ----------------------------------------------------------
    def _consistent_subset(self) -> np.ndarray:
        valid = np.flatnonzero(self.size > 0)
        if len(valid) <= 2:
            return valid
        C, N = self.C[valid], self.N[valid]
        # neighbours in a joint space of position (in section sizes) and plane direction
        # (n n^T is sign-free: |n n^T - m m^T| = sqrt(2 (1 - (n.m)^2)))
        scale = max(float(np.median(self.size[valid])), 1e-12)
        outer = np.einsum("ni,nj->nij", N, N)[:, [0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
        outer[:, 3:] *= math.sqrt(2.0)
        X = np.hstack([C / scale, DIRECTION_WEIGHT * outer])
        kk = min(NEIGHBOURS, len(valid) - 1)
        _, nb = cKDTree(X).query(X, kk + 1)
        rows = np.repeat(np.arange(len(valid)), kk + 1)
        cols = np.asarray(nb).ravel()
        pairs = cKDTree(X).query_pairs(LINK_RADIUS, output_type="ndarray")
        if len(pairs):
            rows = np.concatenate([rows, pairs[:, 0]])
            cols = np.concatenate([cols, pairs[:, 1]])
        ok = (rows != cols) & (np.abs(np.sum(N[rows] * N[cols], axis=1))
                               >= math.cos(math.radians(NEIGHBOUR_ANGLE_DEG)))
        g = sparse.coo_matrix((np.ones(int(ok.sum())), (rows[ok], cols[ok])),
                              shape=(len(valid), len(valid)))
        _, lab = connected_components(g, directed=False)
        lab = _merge_collinear(C, N, self.size[valid], lab)
        counts = np.bincount(lab)
        return valid[lab == int(np.argmax(counts))]

    # -- 2. order and trajectory -------------------------------------------------------
    def order_and_path(self) -> None:
        P = self.C[self.path_idx]
        cbar = P.mean(axis=0)
        e = np.linalg.eigh(np.cov((P - cbar).T) if len(P) > 1 else np.eye(3))[1][:, -1]
        mean_n = _robust_axis(self.N[self.inliers])
        extent = float(np.ptp((P - cbar) @ e)) if len(P) > 1 else 0.0
        spread = float(np.percentile(_angle_deg(self.N[self.inliers], mean_n), 90))
        parallel = spread <= PARALLEL_DEG
        if extent < 2.0 * self.size_med or (parallel and _angle_deg(e, mean_n)[0] > spread):
            e = mean_n
        if e @ mean_n < 0:
            e = -e
        dev = (P - cbar) - np.outer((P - cbar) @ e, e)
        rms_line = float(np.sqrt((dev ** 2).sum(1).mean()))
        self.tol = max(PATH_TOL_DIAG * self.diag, PATH_TOL_SIZE * self.size_med, 1e-12)
        self.line = {"rms": rms_line, "rel_diag": rms_line / max(self.diag, 1e-300),
                     "rel_size": rms_line / max(self.size_med, 1e-300),
                     "direction": e.tolist(),
                     "normal_angle_deg": float(_angle_deg(e, mean_n)[0]),
                     "normal_spread_deg": spread,
                     "ok": bool(rms_line <= self.tol or parallel)}
        self.cbar, self.e = cbar, e
        self.straight = self.line["ok"]
        if self.straight:
            s = (self.C[self.inliers] - cbar) @ e
            order = np.argsort(s, kind="stable")
            self.order = self.inliers[order]
            self.s = {int(i): float(x) for i, x in zip(self.inliers, s)}
            t = np.array([self.s[int(i)] for i in self.order])
            self.origins = np.tile(cbar, (len(self.ids), 1))
            self.origins[self.order] = cbar + np.outer(t, e)
            self.tangents = np.tile(e, (len(self.ids), 1))
            self.path_length = float(t[-1] - t[0]) if len(t) else 0.0
            self.tck = None
            for i in self.order:
                o, n = self.origins[i], self.N[i]
                self.origins[i] = o - ((o - self.C[i]) @ n) * n
        else:
            self._curved_order()
        # orient the plane normals along the path
        self.oriented = self.N.copy()
        sgn = np.sign(np.sum(self.N * self.tangents, axis=1))
        sgn[sgn == 0] = 1.0
        self.oriented = self.N * sgn[:, None]
        ang = _angle_deg(self.N[self.order], self.tangents[self.order])
        self.evidence["tangent_angle_deg"] = {"median": float(np.median(ang)),
                                              "p90": float(np.percentile(ang, 90))}
        self.evidence["normal_flips"] = int((sgn[self.order] < 0).sum())
        self.evidence["closed_path"] = bool(self.closed_path)
        self.evidence["path_length"] = self.path_length
        steps = np.linalg.norm(np.diff(self.C[self.order], axis=0), axis=1)
        self.steps = steps

    def _curved_order(self) -> None:
        P = self.C[self.path_idx]
        scale = max(self.diag, 1e-12)
        # the tree needs all pairwise distances: a fixed subsample of a very large set
        Q = P
        if len(P) > MAX_TREE_POINTS:
            keep = np.random.default_rng(0).choice(len(P), MAX_TREE_POINTS, replace=False)
            Q = P[np.sort(keep)]
        D = squareform(pdist(Q)) + 1e-9 * scale  # no zero weights: they are no edges
        np.fill_diagonal(D, 0.0)
        T = minimum_spanning_tree(D)
        T = T + T.T
        d0 = dijkstra(T, indices=0)
        a = int(np.argmax(d0))
        da, pred = dijkstra(T, indices=a, return_predecessors=True)
        b = int(np.argmax(da))
        path = [b]
        while path[-1] != a:
            path.append(int(pred[path[-1]]))
        path = np.array(path[::-1])
        line = Q[path]
        seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        # projection of every consistent section on the diameter polyline
        s_all = self._project_polyline(self.C[self.inliers], line, cum)
        order = np.argsort(s_all, kind="stable")
        self.order = self.inliers[order]
        s_sorted = s_all[order]
        length = float(cum[-1])
        gap = float(np.linalg.norm(line[-1] - line[0]))
        step90 = float(np.percentile(seg, 90)) if len(seg) else 0.0
        self.closed_path = bool(len(path) >= 8 and gap < max(LOOP_GAP * length,
                                                             LOOP_STEPS * step90))
        total = length + (gap if self.closed_path else 0.0)
        # bin the path centroids along s and fit the trajectory spline
        s_path = self._project_polyline(P, line, cum)
        nb = int(min(N_PATH_BINS, max(4, len(P) // 2)))
        edges = np.linspace(s_path.min(), s_path.max() + 1e-12 * scale, nb + 1)
        which = np.clip(np.searchsorted(edges, s_path, side="right") - 1, 0, nb - 1)
        pts, us = [], []
        for j in range(nb):
            m = which == j
            if m.any():
                pts.append(P[m].mean(axis=0))
                us.append(s_path[m].mean())
        pts, us = np.array(pts), np.array(us)
        sigma = max(PATH_SMOOTH * self.size_med, 1e-6 * scale)
        u0, u1 = float(us[0]), float(us[-1]) + (gap if self.closed_path else 0.0)
        span = max(u1 - u0, 1e-12 * scale)
        uu = (us - u0) / span
        k = int(min(3, len(pts) - 1))
        try:
            if self.closed_path:
                tck, _ = splprep(np.vstack([pts, pts[:1]]).T, u=np.append(uu, 1.0),
                                 s=len(pts) * sigma ** 2, k=k, per=1, quiet=2)
            else:
                tck, _ = splprep(pts.T, u=uu, s=len(pts) * sigma ** 2, k=k, quiet=2)
        except (ValueError, TypeError):
            tck = None
        self.tck = tck
        u_all = np.clip((s_sorted - u0) / span, 0.0, 1.0)
        self.u = {int(i): float(x) for i, x in zip(self.order, u_all)}
        self.origins = self.C.copy()
        self.tangents = self.N.copy()
        if tck is not None:
            pos = np.array(splev(u_all, tck)).T
            der = np.array(splev(u_all, tck, der=1)).T
            nrm = np.linalg.norm(der, axis=1)
            good = nrm > 0
            self.tangents[self.order[good]] = der[good] / nrm[good, None]
            self.origins[self.order] = pos
            dense = np.array(splev(np.linspace(0, 1, 400), tck)).T
            self.path_length = float(np.linalg.norm(np.diff(dense, axis=0), axis=1).sum())
        else:
            # tangents from the ordered centroids
            C = self.C[self.order]
            tg = np.gradient(C, axis=0)
            tg /= np.maximum(np.linalg.norm(tg, axis=1), 1e-300)[:, None]
            self.tangents[self.order] = tg
            self.path_length = total
        # origins: the path point, moved into each section's plane
        for i in self.order:
            o, n = self.origins[i], self.N[i]
            self.origins[i] = o - ((o - self.C[i]) @ n) * n

    @staticmethod
    def _project_polyline(X: np.ndarray, line: np.ndarray, cum: np.ndarray) -> np.ndarray:
        if len(line) == 1:
            return np.zeros(len(X))
        a, b = line[:-1], line[1:]
        ab = b - a
        L2 = np.maximum((ab ** 2).sum(1), 1e-300)
        out = np.empty(len(X))
        for lo in range(0, len(X), 256):
            x = X[lo:lo + 256]
            t = np.clip(np.einsum("psk,sk->ps", x[:, None, :] - a[None], ab) / L2, 0.0, 1.0)
            foot = a[None] + t[..., None] * ab[None]
            d = ((x[:, None, :] - foot) ** 2).sum(-1)
            j = np.argmin(d, axis=1)
            out[lo:lo + 256] = cum[j] + t[np.arange(len(x)), j] * np.sqrt(L2[j])
        return out

    # -- 3. circle and helix fits ------------------------------------------------------
    def fit_paths(self) -> None:
        idx = self.order[np.isin(self.order, self.path_idx)]
        C, N = self.C[idx], self.N[idx]
        self.circle = _fit_circle_path(C, N, self.tol)
        if self.straight:
            # a straight path is a line whatever a helix fit says (:meth:`classify`), and
            # the fit (two Levenberg-Marquardt runs) was half of this stage on CAD parts
            self.helix = {"ok": False, "rms": None, "radius": None, "pitch": None,
                          "turns": None, "rise": None, "axis": None, "handedness": None,
                          "skipped": "straight path"}
        else:
            self.helix = _fit_helix_path(C, N, self.tol, self.circle)
        self.evidence["line"] = self.line
        self.evidence["circle"] = {k: v for k, v in self.circle.items() if k != "frame"}
        self.evidence["helix"] = {k: v for k, v in self.helix.items() if k != "frame"}

    # -- 5. profiles -------------------------------------------------------------------
    def _profile_indices(self) -> np.ndarray:
        full = self.order[self.full[self.order]]
        return full if len(full) >= max(MIN_SECTIONS, MIN_FULL_SHARE * len(self.order)) \
            else self.order

    def _frames(self, idx: np.ndarray, mode: str = "transport"):
        """Origins, normals and x directions of the profile planes of sections ``idx``."""
        O = self.origins[idx].copy()
        Nn = self.oriented[idx].copy()
        X = np.zeros_like(Nn)
        if mode == "revolve":
            f = self.circle["frame"]
            a, d = f["center"], f["axis"]
            for j, i in enumerate(idx):
                r = self.C[i] - a
                r = r - (r @ d) * d
                rh = r / max(np.linalg.norm(r), 1e-300)
                Nn[j] = np.cross(d, rh) * f["sense"]
                X[j] = d * f["sense"]
                O[j] = a
            return O, Nn, X
        if mode == "helix":
            f = self.helix["frame"]
            a, d = f["center"], f["axis"]
            for j, i in enumerate(idx):
                r = self.C[i] - a
                r = r - (r @ d) * d
                x = r - (r @ Nn[j]) * Nn[j]
                X[j] = x / max(np.linalg.norm(x), 1e-300)
            return O, Nn, X
        # transported from the middle section
        mid = len(idx) // 2
        pts = self.sections[idx[mid]].points
        q = pts - pts.mean(0)
        q = q - np.outer(q @ Nn[mid], Nn[mid])
        w, v = np.linalg.eigh(q.T @ q)
        x0 = v[:, -1] if w[-1] > 1.1 * max(w[-2], 1e-300) else pf.default_xdir(Nn[mid])
        x0 = x0 - (x0 @ Nn[mid]) * Nn[mid]
        x0 = x0 / np.linalg.norm(x0)
        if x0[int(np.argmax(np.abs(x0)))] < 0:
            x0 = -x0
        X[mid] = x0
        for rng in (range(mid + 1, len(idx)), range(mid - 1, -1, -1)):
            prev = mid
            for j in rng:
                x = X[prev] - (X[prev] @ Nn[j]) * Nn[j]
                nx = np.linalg.norm(x)
                X[j] = x / nx if nx > 1e-9 else pf.default_xdir(Nn[j])
                prev = j
        return O, Nn, X

    def _aligned(self, idx, O, Nn, X, closed: bool) -> np.ndarray:
        """Aligned fine profiles (len(idx), N_FINE_POINTS, 2), chained from the middle."""
        n = len(idx)
        out = np.zeros((n, pf.N_FINE_POINTS, 2))
        mid = n // 2
        align = pf.align_closed if closed else pf.align_open

        def two_d(j):
            return pf.to_plane(self.sections[idx[j]].points, O[j], Nn[j], X[j])

        out[mid] = align(two_d(mid))
        for rng in (range(mid + 1, n), range(mid - 1, -1, -1)):
            prev = mid
            for j in rng:
                out[j] = align(two_d(j), out[prev])
                prev = j
        return out

    def measure_profiles(self) -> None:
        idx = self._profile_indices()
        self.prof_idx = idx
        self.prof_closed = bool(self.full[idx].all())
        O, Nn, X = self._frames(idx)
        self.frames = (O, Nn, X)
        A = self._aligned(idx, O, Nn, X, self.prof_closed)
        self.aligned = A
        sizes = np.array([pf.profile_size(a) for a in A])
        if self.straight:
            u = np.array([self.s[int(i)] for i in idx])
        else:
            u = np.array([self.u[int(i)] for i in idx])
        span = float(u.max() - u.min()) if len(u) > 1 else 0.0
        un = (u - u.min()) / span if span > 0 else np.zeros(len(u))
        D = np.zeros(max(len(idx) - 1, 0))
        ang = np.zeros_like(D)
        sc = np.ones_like(D)
        for j in range(len(idx) - 1):
            D[j], ang[j], sc[j] = pf.procrustes_2d(A[j], A[j + 1])
        if len(idx) >= 3 and span > 0:
            slope = float(np.polyfit(un, np.log(np.maximum(sizes, 1e-300)), 1)[0])
        else:
            slope = 0.0
        # shape change end to end: median disparity between the first and the last profiles
        k = int(min(10, max(1, len(idx) // 10)))
        d_end = float(np.median([pf.procrustes_2d(A[i], A[-1 - j])[0]
                                 for i in range(k) for j in range(k)]))
        ref = A[len(A) // 2]
        if self.prof_closed:
            _, r, rms = pf.fit_circle_2d(ref)
            round_ = bool(np.isfinite(rms) and rms < ROUND_TOL * max(r, 1e-300))
            twist_end = pf.procrustes_2d(A[:k].mean(0), A[-k:].mean(0))[1]
        else:
            # open pieces of one profile need not be the same piece: no twist from them
            round_, twist_end = False, 0.0
        size_ratio = float(math.exp(abs(slope)))
        spread = float(np.percentile(sizes, 95) / max(np.percentile(sizes, 5), 1e-300))
        twist = 0.0 if round_ else float(twist_end)
        overlay = None
        if self.prof_closed:
            varying = bool(size_ratio > 1 + SIZE_TOL or d_end > SHAPE_TOL
                           or abs(twist) > TWIST_TOL_DEG)
        else:
            # partial pieces need not be the same piece of the profile, so their sizes and
            # shapes differ even on an extrusion: ask instead whether the last third of them
            # lies on the curve the first third draws in the common frame
            third = max(1, len(idx) // 3)
            first = A[:third].reshape(-1, 2)
            last = A[-third:].reshape(-1, 2)
            overlay = float(np.median(cKDTree(first).query(last)[0]))
            varying = bool(overlay > OVERLAY_TOL * max(self.size_med, 1e-300))
        self.varying = varying
        self.round = round_
        self.evidence["profile"] = {
            "n_profiles": len(idx), "closed": self.prof_closed, "round": round_,
            "size_ratio": size_ratio, "size_spread": spread, "disparity_end": float(d_end),
            "twist_deg": twist, "overlay": overlay, "varying": varying}
        self.evidence["transforms"] = {
            "step": _stats(np.linalg.norm(np.diff(self.C[idx], axis=0), axis=1)),
            "bend_deg": _stats(_angle_deg(self.N[idx[:-1]], self.N[idx[1:]])),
            "twist_deg": _stats(np.abs(ang) if not round_ else []),
            "scale": _stats(sc), "disparity": _stats(D)}
        # scatter of the profiles about their mean (noise) for the surface tolerance
        mean = A.mean(axis=0)
        self.profile_noise = float(np.sqrt(np.median(((A - mean) ** 2).sum(-1))))

    # -- 4. kind -----------------------------------------------------------------------
    def classify(self) -> tuple[str, str]:
        tang = self.evidence["tangent_angle_deg"]["median"]
        if self.straight:
            path = "line"
        elif self.circle["ok"]:
            path = "circle"
        elif self.helix["ok"]:
            path = "helix"
        else:
            path = "free"
        self.evidence["path"] = path
        if path == "free" and tang > TANGENT_TOL_DEG:
            return "unknown", (f"free path the planes do not follow (median tangent angle "
                               f"{tang:.1f} deg)")
        if self.varying:
            return ("loft" if path == "line" else "swept_blend"), f"varying profile, {path} path"
        kind = {"line": "extrusion", "circle": "revolve", "helix": "helical",
                "free": "sweep"}[path]
        return kind, f"constant profile, {path} path"

    # -- kind parameters ---------------------------------------------------------------
    def _mean_profile(self, mode: str) -> tuple[np.ndarray, np.ndarray]:
        """x directions (P, 3) of the profile frames and the mean aligned profile (n, 2)."""
        if mode == "transport":
            return self.frames[2], self.aligned.mean(axis=0)
        O, Nn, X = self._frames(self.prof_idx, mode)
        return X, self._aligned(self.prof_idx, O, Nn, X, self.prof_closed).mean(axis=0)

    @staticmethod
    def _stored(pts2d: np.ndarray, closed: bool) -> np.ndarray:
        """A fine aligned profile at the stored count, same start (N_PROFILE_POINTS, 2)."""
        n = pf.N_PROFILE_POINTS
        return pf.resample_closed(pts2d, n) if closed else pf.resample_open(pts2d, n)

    def _profile_block(self, pts2d, origin, normal, xdir, closed, bspline=None) -> dict:
        """PROFILE block of a fine aligned profile; B-spline fitted to the stored points."""
        stored = self._stored(pts2d, closed)
        if bspline is None:
            bspline = pf.fit_bspline_profiles(stored[None], closed)[0]
        prim = pf.fit_primitive(pts2d, closed) if closed else None
        return pf.make_profile(stored, origin, normal, xdir, closed, bspline, prim)

    def kind_params(self, kind: str, model) -> dict:
        if kind == "extrusion":
            return self._extrusion(model)
        if kind == "revolve":
            return self._revolve(model)
        if kind == "helical":
            return self._helical()
        if kind == "sweep":
            return self._sweep()
        if kind in ("loft", "swept_blend"):
            return self._loft(kind)
        return {}

    def _surface_tol(self, model) -> float:
        tol = max(SURFACE_TOL * self.size_med, SURFACE_NOISE * self.profile_noise)
        if model is not None:
            tol = max(tol, 0.05 * float(model.mean_edge_length))
        return tol

    def _extrusion(self, model) -> dict:
        X, mean = self._mean_profile("transport")
        idx = self.prof_idx
        e = self.e
        x0 = X[len(X) // 2] - (X[len(X) // 2] @ e) * e
        x0 = x0 / np.linalg.norm(x0)
        t = (self.C[idx] - self.cbar) @ e
        t_all = (self.C[self.order] - self.cbar) @ e
        lo, hi = float(t_all.min()), float(t_all.max())
        step = float(np.median(self.steps)) if len(self.steps) else 0.0
        extent_src = "sections"
        if model is not None:
            grown = _grow_linear(model, self.cbar, e, x0, mean, self.prof_closed, lo, hi,
                                 self._surface_tol(model))
            if grown is not None:
                lo, hi = grown
                extent_src = "mesh"
        if extent_src == "sections":
            lo, hi = lo - 0.5 * step, hi + 0.5 * step
        start = self.cbar + lo * e
        self.evidence["extent"] = {"source": extent_src, "sections": [float(t.min()),
                                                                      float(t.max())]}
        self.line_ends = (start, self.cbar + hi * e)
        return {"direction": e.tolist(), "start": start.tolist(), "length": float(hi - lo),
                "profile": self._profile_block(mean, start, e, x0, self.prof_closed)}

    def _revolve(self, model) -> dict:
        f = self.circle["frame"]
        _, mean = self._mean_profile("revolve")
        a, d = f["center"], f["axis"] * f["sense"]
        th = f["theta"] * f["sense"]  # angles of the path sections about d, unwrapped
        lo, hi = float(th.min()), float(th.max())
        step = float(np.median(np.abs(np.diff(th)))) if len(th) > 1 else 0.0
        src = "sections"
        full = False
        if model is not None:
            grown = _grow_angular(model, a, d, f["ref"], mean, self.prof_closed, lo, hi,
                                  self._surface_tol(model))
            if grown is not None:
                lo, hi, full = grown
                src = "mesh"
        if src == "sections":
            lo, hi = lo - 0.5 * step, hi + 0.5 * step
            full = self.closed_path or hi - lo >= 2 * math.pi - 2 * step
        if full:
            hi = lo + 2 * math.pi
        ref, ref2 = f["ref"], np.cross(d, f["ref"])
        rh = math.cos(lo) * ref + math.sin(lo) * ref2
        normal = np.cross(d, rh)
        self.evidence["extent"] = {"source": src, "full": bool(full)}
        self.arc = (a, d, ref, lo, hi)
        return {"axis_point": a.tolist(), "axis_direction": d.tolist(),
                "start_angle": float(math.degrees(lo)),
                "angle": 360.0 if full else float(math.degrees(hi - lo)),
                "reference_direction": ref.tolist(),
                "profile": self._profile_block(mean, a, normal, d, self.prof_closed)}

    def _helical(self) -> dict:
        f = self.helix["frame"]
        _, mean = self._mean_profile("helix")
        a, d = f["center"], f["axis"]
        th = f["theta"]
        step = float(np.median(np.abs(np.diff(th)))) if len(th) > 1 else 0.0
        lo, hi = float(th.min()) - 0.5 * step, float(th.max()) + 0.5 * step
        r, k = f["radius"], f["k"]
        ref, ref2 = f["ref"], np.cross(d, f["ref"])

        def point(theta):
            return a + r * (math.cos(theta) * ref + math.sin(theta) * ref2) + (
                f["h0"] + k * theta) * d

        start = point(lo)
        axis_point = a + (f["h0"] + k * lo) * d
        tangent = r * (-math.sin(lo) * ref + math.cos(lo) * ref2) + k * d
        tangent = tangent / np.linalg.norm(tangent)
        x = (start - axis_point) - ((start - axis_point) @ tangent) * tangent
        x = x / np.linalg.norm(x)
        return {"axis_point": axis_point.tolist(), "axis_direction": d.tolist(), "radius": r,
                "pitch": float(abs(2 * math.pi * k)), "turns": float((hi - lo) / (2 * math.pi)),
                "handedness": f["handedness"], "start": start.tolist(),
                "profile": self._profile_block(mean, start, tangent, x, self.prof_closed)}

    def _path_points(self, n: int = N_PATH_POINTS) -> np.ndarray:
        if self.tck is not None:
            return np.array(splev(np.linspace(0, 1, n), self.tck)).T
        return self.origins[self.order]

    def _start_frame(self):
        O, Nn, X = self.frames
        if self.tck is not None:
            o = np.array(splev(0.0, self.tck))
            t = np.array(splev(0.0, self.tck, der=1))
            t = t / np.linalg.norm(t)
        else:
            o, t = O[0], Nn[0]
        x = X[0] - (X[0] @ t) * t
        nx = np.linalg.norm(x)
        x = x / nx if nx > 1e-9 else pf.default_xdir(t)
        return o, t, x

    def _sweep(self) -> dict:
        *_, mean = self._mean_profile("transport")
        o, t, x = self._start_frame()
        return {"path": self._path_points().tolist(),
                "profile": self._profile_block(mean, o, t, x, self.prof_closed)}

    def _loft(self, kind: str) -> dict:
        idx = self.prof_idx
        O, Nn, X = self.frames
        A = self.aligned
        if self.straight:
            u = np.array([self.s[int(i)] for i in idx])
        else:
            u = np.array([self.u[int(i)] for i in idx])
        K = int(min(MAX_PROFILES, max(MIN_PROFILES, len(idx) // 4), len(idx)))
        targets = np.linspace(u.min(), u.max(), K)
        tang = _angle_deg(self.N[idx], self.tangents[idx])
        half = 0.5 * (u.max() - u.min()) / max(K - 1, 1)
        picks = []
        for tg in targets:
            near = np.flatnonzero(np.abs(u - tg) <= 0.25 * half + 1e-12)
            if len(near) == 0:
                near = np.array([int(np.argmin(np.abs(u - tg)))])
            j = int(near[np.argmin(tang[near])])
            if j not in picks:
                picks.append(j)
        picks.sort(key=lambda j: u[j])
        P = A[picks]
        bss = pf.fit_bspline_profiles(np.stack([self._stored(q, self.prof_closed) for q in P]),
                                      self.prof_closed)
        profs = [self._profile_block(P[m], O[j], Nn[j], X[j], self.prof_closed, bss[m])
                 for m, j in enumerate(picks)]
        if kind == "loft":
            return {"profiles": profs, "ruled": False}
        return {"path": self._path_points().tolist(), "profiles": profs}

    # -- trajectory block ----------------------------------------------------------------
    def trajectory_block(self, kind: str) -> dict | None:
        if kind == "unknown":
            return None
        if self.tck is not None:
            t, c, k = self.tck
            block = pf.tck_to_bspline(t, np.asarray(c), k, self.closed_path)
        else:
            if hasattr(self, "line_ends"):
                a, b = self.line_ends
            else:
                tt = np.array([self.s[int(i)] for i in self.order])
                a, b = self.cbar + tt.min() * self.e, self.cbar + tt.max() * self.e
            block = pf.bspline_dict([a, b], [0.0, 1.0], [2, 2], 1, False, key="poles")
        block["closed"] = bool(self.closed_path)
        block["length"] = float(self.path_length)
        return block

    # -- 7. material -------------------------------------------------------------------
    def material(self) -> tuple[str, float]:
        scores, weights = [], []
        for i in self.order:
            s = self.sections[i]
            p = np.asarray(s.points, dtype=np.float64)
            nrm = np.asarray(s.normals, dtype=np.float64)
            if len(p) < 2 or nrm.shape != p.shape:
                continue
            v = p - self.origins[i]
            v = v - np.outer(v @ self.oriented[i], self.oriented[i])
            nv = np.linalg.norm(v, axis=1)
            nn = np.linalg.norm(nrm, axis=1)
            ok = (nv > 0) & (nn > 0)
            if not ok.any():
                continue
            cos = np.sum(v[ok] * nrm[ok], axis=1) / (nv[ok] * nn[ok])
            seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
            w = np.concatenate([[0.0], seg]) + np.concatenate([seg, [0.0]])
            w = w[ok]
            if w.sum() <= 0:
                w = np.ones(len(cos))
            scores.append(float((cos * w).sum() / w.sum()))
            weights.append(float(s.length))
        if not scores:
            return "unknown", 0.0
        score = float(np.average(scores, weights=np.maximum(weights, 1e-300)))
        if score > MATERIAL_MIN:
            return "added", score
        if score < -MATERIAL_MIN:
            return "removed", score
        return "unknown", score

    # -- 8. region ---------------------------------------------------------------------
    def region(self) -> dict:
        pts, nrm = [], []
        for i in self.order:
            s = self.sections[i]
            p = np.asarray(s.points, dtype=np.float64)
            n = np.asarray(s.normals, dtype=np.float64)
            if len(p) < 2:
                continue
            if n.shape != p.shape:
                n = np.zeros_like(p)
            both = np.hstack([p, n])
            r = (pf.resample_closed(both, N_REGION_POINTS) if self.full[i]
                 else pf.resample_open(both, N_REGION_POINTS))
            pts.append(r[:, :3])
            nn = np.linalg.norm(r[:, 3:], axis=1)
            nrm.append(r[:, 3:] / np.maximum(nn, 1e-300)[:, None])
        if not pts:
            return {"points": np.zeros((0, 3)), "normals": np.zeros((0, 3)), "radius": 0.0}
        steps = getattr(self, "steps", np.zeros(0))
        step = float(steps.max()) if len(steps) else 0.0
        radius = 0.6 * step
        if self.size_med > 0:
            radius = min(radius, 0.5 * self.size_med)
        return {"points": np.vstack(pts), "normals": np.vstack(nrm), "radius": radius}


def _robust_axis(N: np.ndarray) -> np.ndarray:
    """Principal direction of unit normals (sign-free), trimmed to the closer half twice.

    Parameters
    ----------
    N : (k, 3) float

    Returns
    -------
    (3,) float, unit
    """
    d = np.linalg.eigh(N.T @ N)[1][:, -1]
    for _ in range(2):
        ang = _angle_deg(N, d)
        keep = ang <= max(float(np.median(ang)), 1.0)
        if keep.sum() < 2:
            break
        d = np.linalg.eigh(N[keep].T @ N[keep])[1][:, -1]
    return d


def _merge_collinear(C: np.ndarray, N: np.ndarray, size: np.ndarray, lab: np.ndarray):
    """Join groups of sections that lie on one straight axis with one direction and size.

    An extrusion interrupted by another solid (a cylinder through a cube) leaves two groups of
    sections that no neighbour link joins; they are one sweep when their mean plane normals
    agree within :data:`COLLINEAR_DEG`, each group's centroids lie on its axis and the two axes
    coincide within :data:`PATH_TOL_SIZE` of the section size (medians, over the sections
    within :data:`COLLINEAR_DEG` of the group's direction), and the sizes agree within
    :data:`SIZE_TOL`.

    Parameters
    ----------
    C, N : (k, 3) float
        Centroids and unit plane normals.
    size : (k,) float
    lab : (k,) int
        Group of each section.

    Returns
    -------
    (k,) int
        Merged group labels.
    """
    groups = [np.flatnonzero(lab == g) for g in range(int(lab.max()) + 1)]
    info = []
    for g, idx in enumerate(groups):
        if len(idx) < MIN_SECTIONS:
            continue
        d = _robust_axis(N[idx])
        idx = idx[_angle_deg(N[idx], d) <= COLLINEAR_DEG]  # the straight core of the group
        if len(idx) < MIN_SECTIONS:
            continue
        c = np.median(C[idx], axis=0)
        q = C[idx] - c
        dev = float(np.median(np.linalg.norm(q - np.outer(q @ d, d), axis=1)))
        sz = float(np.median(size[idx]))
        if dev <= PATH_TOL_SIZE * sz:
            info.append((g, d, c, sz))
    parent = list(range(len(groups)))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    cos_tol = math.cos(math.radians(COLLINEAR_DEG))
    for a in range(len(info)):
        for b in range(a + 1, len(info)):
            ga, da, ca, sa = info[a]
            gb, db, cb, sb = info[b]
            if abs(da @ db) < cos_tol or abs(math.log(sa / sb)) > math.log1p(SIZE_TOL):
                continue
            off = cb - ca
            off = off - (off @ da) * da
            if np.linalg.norm(off) <= PATH_TOL_SIZE * min(sa, sb):
                parent[find(gb)] = find(ga)
    roots = np.array([find(g) for g in range(len(groups))])
    return roots[lab]


# --------------------------------------------------------------------------------------------
# path fits
# --------------------------------------------------------------------------------------------


def _circle_in_plane(C: np.ndarray, d: np.ndarray):
    """Circle fit of points projected on the plane perpendicular to d (through their mean)."""
    cbar = C.mean(axis=0)
    ref = pf.default_xdir(d)
    ref2 = np.cross(d, ref)
    q = C - cbar
    uv = np.column_stack([q @ ref, q @ ref2])
    c2, r, _ = pf.fit_circle_2d(uv)
    center = cbar + c2[0] * ref + c2[1] * ref2
    return center, r, ref, ref2


def _smallest_axis(M: np.ndarray) -> np.ndarray:
    return np.linalg.eigh(M)[1][:, 0]


def _fit_circle_path(C: np.ndarray, N: np.ndarray, tol: float) -> dict:
    """Circle through ordered centroids whose planes contain its axis (a revolve path)."""
    out = {"ok": False, "rms": None, "radius": None, "arc_deg": None,
           "plane_axis_angle_deg": None, "plane_axis_distance": None, "axis": None,
           "center": None}
    if len(C) < MIN_SECTIONS:
        return out
    d = _smallest_axis(N.T @ N / len(N))
    q = C - C.mean(axis=0)
    for _ in range(3):
        center, r, ref, ref2 = _circle_in_plane(C, d)
        if not (np.isfinite(r) and r > 0):
            return out
        M = N.T @ N / len(N) + q.T @ q / (len(C) * r * r)
        d = _smallest_axis(M)
    center, r, ref, ref2 = _circle_in_plane(C, d)
    if not (np.isfinite(r) and r > 0):
        return out
    rel = C - center
    h = rel @ d
    radial = rel - np.outer(h, d)
    rho = np.linalg.norm(radial, axis=1)
    res = np.sqrt((rho - r) ** 2 + (h - h.mean()) ** 2)
    rms = float(np.sqrt(np.mean(res ** 2)))
    theta = np.unwrap(np.arctan2(radial @ ref2, radial @ ref))
    arc = float(np.degrees(abs(theta[-1] - theta[0])))
    sense = 1.0 if theta[-1] >= theta[0] else -1.0
    plane_ang = np.degrees(np.arcsin(np.clip(np.abs(N @ d), 0.0, 1.0)))
    plane_dist = np.abs(np.sum(N * (center - C), axis=1))
    center = center + h.mean() * d
    ok = bool(rms <= tol and arc >= MIN_ARC_DEG
              and float(np.median(plane_ang)) <= PLANE_AXIS_TOL_DEG)
    out.update({"ok": ok, "rms": rms, "radius": float(r), "arc_deg": arc,
                "plane_axis_angle_deg": float(np.median(plane_ang)),
                "plane_axis_distance": float(np.median(plane_dist)),
                "axis": d.tolist(), "center": center.tolist(),
                "frame": {"center": center, "axis": d, "ref": ref, "sense": sense,
                          "theta": theta}})
    return out


def _helix_residuals(C: np.ndarray, d: np.ndarray):
    center, r, ref, ref2 = _circle_in_plane(C, d)
    rel = C - center
    h = rel @ d
    radial = rel - np.outer(h, d)
    rho = np.linalg.norm(radial, axis=1)
    theta = np.unwrap(np.arctan2(radial @ ref2, radial @ ref))
    A = np.column_stack([np.ones(len(theta)), theta])
    (h0, k), *_ = np.linalg.lstsq(A, h, rcond=None)
    return np.concatenate([rho - r, h - (h0 + k * theta)]), (center, r, ref, theta, h0, k)


def _fit_helix_path(C: np.ndarray, N: np.ndarray, tol: float, circle: dict) -> dict:
    """Helix through ordered centroids: axis from the normals' small circle, then refined."""
    out = {"ok": False, "rms": None, "radius": None, "pitch": None, "turns": None,
           "rise": None, "axis": None, "handedness": None}
    if len(C) < max(MIN_SECTIONS, 5):
        return out
    Nc = N - N.mean(axis=0)
    d0 = _smallest_axis(Nc.T @ Nc)
    if circle.get("axis") is not None:
        d_alt = np.asarray(circle["axis"])
    else:
        d_alt = d0
    best = None
    # the circle's axis as a second start, unless it is the first (then the same fit twice)
    starts = [d0] if abs(float(np.dot(d_alt, d0))) > 1.0 - 1e-12 else [d0, d_alt]
    for start in starts:
        e1 = pf.default_xdir(start)
        e2 = np.cross(start, e1)

        def axis(x, start=start, e1=e1, e2=e2):
            v = start + x[0] * e1 + x[1] * e2
            return v / np.linalg.norm(v)

        def fun(x, axis=axis):
            res, _ = _helix_residuals(C, axis(x))
            return res if np.all(np.isfinite(res)) else np.full(2 * len(C), 1e6)

        try:
            sol = least_squares(fun, np.zeros(2), method="lm", max_nfev=200)
        except ValueError:
            continue
        cost = float(np.mean(sol.fun ** 2))
        if best is None or cost < best[0]:
            best = (cost, axis(sol.x))
    if best is None:
        return out
    d = best[1]
    res, (center, r, ref, theta, h0, k) = _helix_residuals(C, d)
    if not (np.isfinite(r) and r > 0):
        return out
    rms = float(np.sqrt(np.mean(res[:len(C)] ** 2 + res[len(C):] ** 2)))
    handed = "right" if k > 0 else "left"
    # orient the axis so the path advances along +d (theta then runs with the handedness)
    if k * (theta[-1] - theta[0]) < 0:
        d = -d
        res, (center, r, ref, theta, h0, k) = _helix_residuals(C, d)
    rise = float(abs(k * (theta[-1] - theta[0])))
    turns = float(abs(theta[-1] - theta[0]) / (2 * math.pi))
    ok = bool(rms <= tol and rise >= MIN_HELIX_RISE * r)
    out.update({"ok": ok, "rms": rms, "radius": float(r), "pitch": float(abs(2 * math.pi * k)),
                "turns": turns, "rise": rise, "axis": d.tolist(), "handedness": handed,
                "frame": {"center": center, "axis": d, "ref": ref, "theta": theta,
                          "h0": float(h0), "k": float(k), "radius": float(r),
                          "handedness": handed}})
    return out


# --------------------------------------------------------------------------------------------
# extents from the mesh
# --------------------------------------------------------------------------------------------


def _on_surface_faces(model, coords2d: np.ndarray, profile2d: np.ndarray, closed: bool,
                      tol: float) -> np.ndarray:
    """Faces whose three vertices are within ``tol`` of the profile curve, (m,) bool."""
    dense = pf.resample_closed(profile2d, 2048) if closed else pf.resample_open(profile2d, 2048)
    d, _ = cKDTree(dense).query(coords2d)
    on = d <= tol
    return on[np.asarray(model.faces)].all(axis=1)


def _covered_run(lo_f, hi_f, grid0: float, step: float, nbins: int, seed_lo: float,
                 seed_hi: float, periodic: bool):
    """Run of bins covered by face intervals containing [seed_lo, seed_hi] (bin indices)."""
    i0 = np.floor((lo_f - grid0) / step).astype(np.int64)
    i1 = np.floor((hi_f - grid0) / step).astype(np.int64)
    diff = np.zeros(nbins + 1)
    if periodic:
        i0m, i1m = np.mod(i0, nbins), np.mod(i1, nbins)
        wrap = i1m < i0m
        np.add.at(diff, i0m, 1)
        np.add.at(diff, i1m + 1, -1)
        np.add.at(diff, np.zeros(int(wrap.sum()), dtype=np.int64), 1)
        np.add.at(diff, np.full(int(wrap.sum()), nbins), -1)
    else:
        i0, i1 = np.clip(i0, 0, nbins - 1), np.clip(i1, 0, nbins - 1)
        np.add.at(diff, i0, 1)
        np.add.at(diff, i1 + 1, -1)
    cover = np.cumsum(diff[:nbins]) > 0
    s0 = int(np.clip(np.floor((seed_lo - grid0) / step), 0, nbins - 1)) if not periodic else \
        int(np.mod(np.floor((seed_lo - grid0) / step), nbins))
    s1 = int(np.clip(np.floor((seed_hi - grid0) / step), 0, nbins - 1)) if not periodic else \
        int(np.mod(np.floor((seed_hi - grid0) / step), nbins))
    if cover.all():
        return None, None, True
    # walk outwards from the sections' range while bins are covered
    a = s0
    for _ in range(nbins):
        b = (a - 1) % nbins if periodic else a - 1
        if b < 0 or not cover[b]:
            break
        a = b
    c = s1
    for _ in range(nbins):
        b = (c + 1) % nbins if periodic else c + 1
        if b >= nbins or not cover[b]:
            break
        c = b
    return a, c, False


def _grow_linear(model, cbar, e, xdir, profile2d, closed, lo, hi, tol):
    """Extent [t0, t1] along ``e`` of the mesh faces on the extruded surface, or None."""
    V = np.asarray(model.vertices, dtype=np.float64)
    F = np.asarray(model.faces)
    rel = V - cbar
    t = rel @ e
    uv = pf.to_plane(V, cbar, e, xdir)
    on = _on_surface_faces(model, uv, profile2d, closed, tol)
    if not on.any():
        return None
    tf = t[F[on]]
    lo_f, hi_f = tf.min(axis=1), tf.max(axis=1)
    step = max(0.25 * float(model.mean_edge_length), 1e-4 * max(hi_f.max() - lo_f.min(), 1e-12))
    grid0 = min(float(lo_f.min()), lo) - step
    nbins = math.ceil((max(float(hi_f.max()), hi) + step - grid0) / step) + 1
    if nbins > 2_000_000:
        return None
    a, c, _ = _covered_run(lo_f, hi_f, grid0, step, nbins, lo, hi, False)
    # refine the ends to the exact face extremes inside the run
    t0, t1 = grid0 + a * step, grid0 + (c + 1) * step
    inside = (hi_f >= t0 - 1e-9) & (lo_f <= t1 + 1e-9)
    if not inside.any():
        return None
    return float(max(lo_f[inside].min(), t0)), float(min(hi_f[inside].max(), t1))


def _grow_angular(model, a, d, ref, profile2d, closed, lo, hi, tol):
    """Angular extent (lo, hi, full) about the axis of faces on the revolved surface, or None."""
    V = np.asarray(model.vertices, dtype=np.float64)
    F = np.asarray(model.faces)
    rel = V - a
    ax = rel @ d
    radial = rel - np.outer(ax, d)
    rho = np.linalg.norm(radial, axis=1)
    ref2 = np.cross(d, ref)
    theta = np.arctan2(radial @ ref2, radial @ ref)
    on = _on_surface_faces(model, np.column_stack([ax, rho]), profile2d, closed, tol)
    if not on.any():
        return None
    th = theta[F[on]]
    base = th[:, :1]
    rel_th = np.mod(th - base + math.pi, 2 * math.pi) - math.pi
    lo_f = (base[:, 0] + rel_th.min(axis=1))
    hi_f = (base[:, 0] + rel_th.max(axis=1))
    step = math.radians(ANGLE_BIN_DEG)
    nbins = round(2 * math.pi / step)
    a_i, c_i, full = _covered_run(lo_f, hi_f, -math.pi, step, nbins, lo, hi, True)
    if full:
        return lo, lo + 2 * math.pi, True
    start = -math.pi + a_i * step
    end = -math.pi + (c_i + 1) * step
    # express relative to the sections' range (unwrapped)
    mid = 0.5 * (lo + hi)
    start = mid + (np.mod(start - mid + math.pi, 2 * math.pi) - math.pi)
    end = start + np.mod(end - start, 2 * math.pi)
    if end - start < hi - lo - 1e-6:
        return None
    # refine the ends to the extreme faces inside the run (bins are coarse)
    lo_u = start + np.mod(lo_f - start, 2 * math.pi)
    hi_u = lo_u + (hi_f - lo_f)
    inside = hi_u <= end + 1e-9
    if inside.any():
        start = max(start, float(lo_u[inside].min()))
        end = min(end, float(hi_u[inside].max()))
    return float(start), float(end), False


# --------------------------------------------------------------------------------------------
# ambiguity
# --------------------------------------------------------------------------------------------


def _ambiguity(sets: list, regions: list, model) -> None:
    """Fill ``ambiguous_with`` and ``ambiguity_score`` of every set (see module docstring)."""
    n = len(sets)
    for s in sets:
        s["ambiguous_with"] = []
        s["ambiguity_score"] = 0.0
    if n < 2:
        return
    if model is not None:
        V = np.asarray(model.vertices, dtype=np.float64)
        VN = np.asarray(model.vertex_normals, dtype=np.float64)
        W = np.asarray(model.vertex_areas, dtype=np.float64)
        floor = 1.5 * float(model.mean_edge_length)
    else:
        pts = [r["points"] for r in regions if len(r["points"])]
        if not pts:
            return
        V = np.vstack(pts)
        VN = np.vstack([r["normals"] for r in regions if len(r["points"])])
        W = np.ones(len(V))
        floor = 0.0
    masks = np.zeros((n, len(V)), dtype=bool)
    for k, r in enumerate(regions):
        P, PN = r["points"], r["normals"]
        if len(P) == 0:
            continue
        rad = max(float(r["radius"]), floor, 1e-12)
        if model is None:
            rad = max(rad, 0.5 * _median_spacing(P))
        # every sample point (vertex) joins the region of its nearest section point if it is
        # near enough and faces the same way
        dist, j = cKDTree(P).query(V, k=1, distance_upper_bound=rad)
        near = np.isfinite(dist)
        ok = np.zeros(len(V), dtype=bool)
        ok[near] = np.sum(VN[near] * PN[j[near]], axis=1) >= REGION_NORMAL_COS
        masks[k] = ok
    area = masks.astype(float) @ W
    partners = [[] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            if area[i] <= 0 or area[j] <= 0:
                continue
            shared = float(W[masks[i] & masks[j]].sum())
            if shared >= AMBIGUITY_MIN * min(area[i], area[j]):
                partners[i].append(j)
                partners[j].append(i)
    for i in range(n):
        if not partners[i] or area[i] <= 0:
            continue
        other = masks[partners[i]].any(axis=0)
        sets[i]["ambiguous_with"] = [int(sets[j]["id"]) for j in partners[i]]
        sets[i]["ambiguity_score"] = float(W[masks[i] & other].sum() / area[i])


def _median_spacing(P: np.ndarray) -> float:
    if len(P) < 2:
        return 0.0
    d, _ = cKDTree(P).query(P, 2)
    return float(np.median(d[:, 1]))
