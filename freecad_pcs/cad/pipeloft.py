"""Pipe and Loft features of a MODEL (a set's sweep or loft, ``docs/result-schema.md``).

A ``pipe`` FEATURE is its profile sketch (``plane``, ``loops``: the plane at the path's start,
its normal the path's tangent) swept along ``path`` (3D points from that start). A ``loft``
FEATURE is its first section (``plane``, ``loops``) and its further ``sections`` (each a
``plane`` and one loop), joined in order.

In a Body (``mode="body"``):

- the path is a sketch in the Body when it lies in a plane (within 1e-6 of its size): a
  B-spline through its points, blocked, ``Sketch path <name>``, which a designer edits like
  any sketch; a 3D path is a ``Part::Feature`` ``Path <name>`` outside the Body, brought in
  by a ``PartDesign::SubShapeBinder`` (a PartDesign feature may not link out of its Body);
- ``PartDesign::AdditivePipe`` / ``SubtractivePipe`` (mode Standard: the profile is carried
  along the path without twisting, as the engine measured it);
- ``PartDesign::AdditiveLoft`` / ``SubtractiveLoft``: a sketch per section in the Body, each
  one loop (a B-spline through points that correspond from section to section, so the loft
  does not twist), ``Sections`` in order, not ruled.

In the Part workbench the same sketches and path, ``Part::Sweep`` (Solid, Frenet off) and
``Part::Loft`` (Solid, Ruled off).
"""

from __future__ import annotations


import numpy as np
import Part

from freecad_pcs.cad import geometry
from freecad_pcs.engine.pathfit import PLANAR

#: A path lies in a plane when no point is farther from it than this, relative to its size
#: (the engine's paths are fits through section centres: a bent rod's, drawn in a plane,
#: came 2e-4 mm off it, 1.5e-6 of its size); it is drawn in that plane. The engine's value,
#: so a path it fitted as lines and arcs in its plane is drawn in that plane here.
PLANAR_TOLERANCE = PLANAR


class PipeLoftError(ValueError):
    """A pipe or loft FEATURE that cannot be built; the message says why."""


def check_pipe(feature: dict) -> None:
    """Raise :class:`PipeLoftError` unless ``feature["path"]`` is a usable path."""
    try:
        p = np.asarray(feature.get("path"), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PipeLoftError(f"pipe path is not a list of points: {exc}") from exc
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise PipeLoftError(f"pipe path must be >= 2 points (x, y, z), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise PipeLoftError("pipe path has non-finite coordinates")
    if float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) <= 0:
        raise PipeLoftError("pipe path has no length")


def check_loft(feature: dict) -> None:
    """Raise :class:`PipeLoftError` unless ``feature`` has one loop and >= 1 further
    section, each a plane and one loop."""
    n = len(feature.get("loops") or [])
    if n != 1:
        raise PipeLoftError(f"a loft section has one loop, got {n} in the first")
    secs = feature.get("sections")
    if not isinstance(secs, list) or not secs:
        raise PipeLoftError("a loft needs at least one further section")
    for k, sec in enumerate(secs):
        if not isinstance(sec, dict) or not isinstance(sec.get("plane"), dict):
            raise PipeLoftError(f"loft section {k + 1}: no plane")
        try:
            geometry.plane_frame(sec["plane"])
        except (ValueError, TypeError) as exc:
            raise PipeLoftError(f"loft section {k + 1}: bad plane: {exc}") from exc
        m = len(sec.get("loops") or [])
        if m != 1:
            raise PipeLoftError(f"loft section {k + 1}: one loop expected, got {m}")


#: A pipe's profile plane is turned square to its path's start when within this angle of it
#: (degrees); farther off, it is left as drawn.
SQUARE_DEG = 10.0


def squared(feature: dict) -> tuple[dict, list]:
    """``(plane, loops)`` of a pipe's profile, its normal the path's own start tangent (the
    B-spline's the spine will be), origin on the path's first point; where the path lies in
    a plane and the loops are circles, ``xdir`` the normal of that plane (the circles'
    centres turned with it); else ``xdir`` kept, in the new plane.

    OCC's pipe refused ("BRep_API: command not done") a bent rod in the plane z = 6 whose
    circle had its seam at 22 or 45 degrees from the path's plane, and built it with the seam
    at 0 or 90 degrees (measured, FreeCAD 0.20.2); the engine's plane is the tube's first
    station's, its ``xdir`` wherever the transport put it.
    """
    plane, loops = feature["plane"], feature["loops"]
    pts = geometry.dedupe(geometry.as_array(feature["path"], 3), closed=False)
    if len(pts) < 2:
        return plane, loops
    curve = geometry.path_bspline(pts)
    t = np.array(tuple(curve.tangent(curve.FirstParameter)[0]), dtype=np.float64)
    pp = path_plane(pts)
    if pp is not None:  # drawn in its plane: the tangent too
        t = t - (t @ np.asarray(pp["normal"], dtype=np.float64)) * np.asarray(pp["normal"])
    t = t / np.linalg.norm(t)
    _, x, y, n = geometry.plane_frame(plane)
    if float(t @ n) < np.cos(np.radians(SQUARE_DEG)):
        return plane, loops
    x_new = x - (x @ t) * t
    circles = all((lp.get("primitive") or {}).get("type") == "circle" for lp in loops)
    if pp is not None and circles:
        m = np.asarray(pp["normal"], dtype=np.float64)
        m = m - (m @ t) * t
        if np.linalg.norm(m) > 0.5:
            x_new = m
    x_new = x_new / np.linalg.norm(x_new)
    new = {"origin": pts[0].tolist(), "normal": t.tolist(), "xdir": x_new.tolist()}
    if circles:
        # the same circles in the new frame: their centres' model points re-expressed
        o_new = pts[0]
        y_new = np.cross(t, x_new)
        o_old = np.asarray(plane["origin"], dtype=np.float64)
        out = []
        for lp in loops:
            prim = dict(lp["primitive"])
            c = o_old + prim["center2d"][0] * x + prim["center2d"][1] * y - o_new
            prim["center2d"] = [float(c @ x_new), float(c @ y_new)]
            q = np.asarray(lp.get("points2d") or [], dtype=np.float64).reshape(-1, 2)
            P = o_old + q[:, :1] * x + q[:, 1:2] * y - o_new
            out.append({**lp, "primitive": prim,
                        "points2d": np.stack([P @ x_new, P @ y_new], axis=1).tolist()})
        return new, out
    return new, loops


def path_plane(points) -> dict | None:
    """The plane a path lies in (PROFILE plane: origin its first point, xdir its chord),
    or None for a 3D path or a straight one (any plane holds a line: its own sketch is
    placed on the plane through it and the profile's x direction, see :func:`make_spine`).
    The engine's :func:`freecad_pcs.engine.pathfit.path_frame`, as a PROFILE plane."""
    from freecad_pcs.engine.pathfit import path_frame

    fr = path_frame(geometry.as_array(points, 3))
    if fr is None:
        return None
    o, x, _, n = fr
    return {"origin": o.tolist(), "normal": n.tolist(), "xdir": x.tolist()}


def make_spine(doc, feature: dict, name: str, body=None):
    """The path of a pipe as an object: ``(object, sub-element names, objects made)``.

    A planar (or straight) path: a sketch (in ``body`` if given) holding one blocked
    B-spline (a line for two points); else a hidden ``Part::Feature`` and, in a Body, a
    ``PartDesign::SubShapeBinder`` of it.
    """
    pts = geometry.dedupe(geometry.as_array(feature["path"], 3), closed=False)
    if len(pts) < 2:
        raise PipeLoftError("pipe path has fewer than 2 distinct points")
    plane = path_plane(pts)
    if plane is None and _is_line(pts):
        # a straight path: the plane through it and the profile's x direction
        _, x_p, _, _ = geometry.plane_frame(feature["plane"])
        d = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
        n = np.cross(d, x_p)
        if np.linalg.norm(n) < 1e-9:
            n = geometry.perpendicular(d)
        plane = {"origin": pts[0].tolist(), "normal": (n / np.linalg.norm(n)).tolist(),
                 "xdir": d.tolist()}
    made = []
    try:
        return _spine(doc, feature, name, body, pts, plane, made)
    except BaseException:
        for obj in reversed(made):  # nothing half-made is left in the document
            try:
                if body is not None and obj in body.Group:
                    body.removeObject(obj)
                doc.removeObject(obj.Name)
            except Exception:  # noqa: BLE001 - already gone
                pass
        raise


def _spine(doc, feature, name, body, pts, plane, made):
    """:func:`make_spine`'s work; every object it makes goes into ``made`` at once.

    A path the engine fitted to the mesh as lines and arcs (``feature["path_sketch"]``,
    :func:`freecad_pcs.engine.pathfit.refine_path`, its values snapped) is drawn as that
    chain in its plane; another planar path is cut into lines and arcs here
    (:func:`_draw_segmented`)."""
    chain = feature.get("path_sketch")
    if plane is not None and chain and chain.get("segments"):
        plane = chain["plane"]
    else:
        chain = None
    if plane is not None:
        sk = (body.newObject("Sketcher::SketchObject", "Sketch") if body is not None
              else doc.addObject("Sketcher::SketchObject", "Sketch"))
        made.append(sk)
        sk.Label = f"Sketch path {name}"
        sk.Placement = geometry.plane_placement(plane)
        o, x, y, _ = geometry.plane_frame(plane)
        q = np.stack([(pts - o) @ x, (pts - o) @ y], axis=1)
        if len(q) == 2 or _is_line(pts):
            geo = sk.addGeometry(Part.LineSegment(geometry.vec(q[0]), geometry.vec(q[-1])),
                                 False)
        else:
            drawn = _draw_segmented(sk, q, None if chain is None else
                                    {"type": "polygon", "name": "path",
                                     "segments": chain["segments"]})
            if drawn:
                return sk, [f"Edge{k + 1}" for k in range(len(sk.Shape.Edges))], made
            geo = sk.addGeometry(geometry.interpolate_bspline(q, closed=False), False)
        try:
            import Sketcher

            sk.addConstraint(Sketcher.Constraint("Block", geo))
        except Exception:  # noqa: BLE001 - an unblocked path is still a path
            pass
        return sk, ["Edge1"], made
    path = doc.addObject("Part::Feature", "Path")
    made.append(path)
    path.Label = f"Path {name}"
    path.Shape = Part.Wire([geometry.path_bspline(pts).toShape()])
    path.Visibility = False
    if body is None:
        return path, ["Edge1"], made
    binder = body.newObject("PartDesign::SubShapeBinder", "Binder")
    made.append(binder)
    binder.Label = f"Path {name} (bound)"
    binder.Support = [(path, ("Edge1",))]
    doc.recompute()
    return binder, ["Edge1"], made


#: RMS a path's lines and arcs may leave, relative to its size (:func:`_draw_segmented`).
PATH_TOLERANCE = 1e-3


def _draw_segmented(sk, q: np.ndarray, prim: dict | None = None) -> bool:
    """Draw a planar path as lines and arcs (``prim``, else ``segment.segment_path`` of the
    points ``q``), tangent where they run smoothly, with their lengths and radii as the
    sketch's dimensions, as a designer draws a bent rod's path; False (nothing drawn) when
    no short chain fits or the solver refuses it."""
    from freecad_pcs.cad import sketch
    from freecad_pcs.engine.segment import segment_path

    size = float(np.linalg.norm(np.ptp(q, axis=0)))
    given = prim is not None  # the engine's fitted chain: one arc is a path too
    if prim is None:
        prim = segment_path(q, PATH_TOLERANCE * size)
    if prim is None or len(prim["segments"]) < (1 if given else 2):
        return False
    n_geo = len(sk.Geometry)
    try:
        drawn = sketch.fill_sketch(sk, {"closed": False, "points2d": q.tolist(),
                                        "primitive": prim, "bspline": None},
                                   constrain=True, complete=True)
    except Exception:  # noqa: BLE001 - the B-spline then
        drawn = "failed"
    if drawn != "failed" and not drawn.endswith("+free"):
        # the legs' lengths: the dimensions left free by the chain's own constraints
        names = iter(["Length", "Length 2", "Length 3", "Length 4"])
        for k in range(n_geo, len(sk.Geometry)):
            if sketch.sketch_status(sk)["fully_constrained"]:
                break
            g = sk.Geometry[k]
            if type(g).__name__ == "LineSegment":
                sketch.try_constraint(sk, next(names, None), "Distance", k,
                                      float(g.length()), size=size)
        sk.recompute()
        if len(sk.Shape.Wires) == 1 and not sk.Shape.Wires[0].isClosed():
            return True
    for k in reversed(range(n_geo, len(sk.Geometry))):
        sk.delGeometry(k)
    return False


def _is_line(pts: np.ndarray) -> bool:
    size = float(np.linalg.norm(pts[-1] - pts[0]))
    if size <= 0:
        return False
    d = (pts[-1] - pts[0]) / size
    rel = pts - pts[0]
    off = rel - np.outer(rel @ d, d)
    return float(np.linalg.norm(off, axis=1).max()) <= PLANAR_TOLERANCE * size


def set_pipe(obj, sk, spine, subs) -> None:
    """A PartDesign pipe (or a ``Part::Sweep``) of ``sk`` along ``spine``."""
    if obj.TypeId == "Part::Sweep":
        obj.Sections = [sk]
        obj.Spine = (spine, subs)
        obj.Solid = True
        obj.Frenet = False
        return
    obj.Profile = sk
    obj.Spine = (spine, subs)
    obj.Mode = "Standard"
    if hasattr(obj, "Transition"):
        obj.Transition = "Transformed"


def set_loft(obj, sk, sections, ruled: bool = False) -> None:
    """A PartDesign loft (or a ``Part::Loft``) from ``sk`` through ``sections`` (sketches);
    ``ruled``: straight between consecutive sections (the FEATURE's ``ruled``)."""
    if obj.TypeId == "Part::Loft":
        obj.Sections = [sk] + list(sections)
        obj.Solid = True
        obj.Ruled = bool(ruled)
        obj.Closed = False
        return
    obj.Profile = sk
    obj.Sections = list(sections)
    obj.Ruled = bool(ruled)
    obj.Closed = False
