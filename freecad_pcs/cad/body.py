"""The MODEL block (``docs``: model.md, version 1) built as FreeCAD features a designer edits.

``build_model(doc, model)`` makes, for every body of the model:

``mode="body"`` (default)
    one ``PartDesign::Body``; per FEATURE, in order, a sketch inside the Body placed on the
    feature's plane (``MapMode`` Deactivated, ``Placement`` = the plane) holding all its loops
    (an outline and its holes are one sketch, as a designer draws them for one Pad), then
    ``PartDesign::Pad`` / ``Pocket`` (extrude, add / cut), ``PartDesign::Revolution`` /
    ``Groove`` (revolve about the sketch's V axis, by less than a turn from ``e_u`` towards
    ``e_w``, below, checked after the recompute and ``Reversed`` if a version turns the other
    way), ``PartDesign::AdditiveHelix`` / ``SubtractiveHelix`` (helix: a thread or a coil, the
    profile screwed along the sketch's V axis), ``PartDesign::AdditivePipe`` /
    ``SubtractivePipe`` (pipe: along its path, a sketch in the Body when planar, else a bound
    3D curve) or ``PartDesign::AdditiveLoft`` / ``SubtractiveLoft`` (loft: a sketch per
    section), see :mod:`freecad_pcs.cad.pipeloft`.
    Features are labelled by the model's ``name`` (``Pad base``, ``Pocket hole``), sketches
    ``Sketch <name>``.
``mode="part"``
    the Part workbench: the same sketches, ``Part::Extrusion`` (Solid, FaceMakerBullseye, so
    holes are holes) / ``Part::Revolution`` / ``Part::Sweep`` along a ``Part::Helix`` (Frenet)
    or along the path / ``Part::Loft``, then ``Part::Fuse`` / ``Part::Cut`` in order; one
    result object per body.

The MODEL's extrude solid is the region swept from the plane along ``+normal`` by ``length``,
for cuts as well: a Pocket cuts opposite to its sketch's normal unless ``Reversed``, so pockets
are made ``Reversed`` and every extruded feature's added/removed shape is checked to lie on
the ``+normal`` side (flipped otherwise, whatever the FreeCAD version does).

A helix (``pitch``, ``height``, ``left_handed``) uses the revolve's sketch frame: ``e_u`` =
xdir (radius), ``e_v`` = normal x xdir (the axis, the sketch's V axis), ``e_w`` = e_v x e_u
(= minus the normal). A point at angle ``theta`` is ``u cos(theta) e_u + u sin(theta) e_w +
v e_v``: ``theta`` turns counter-clockwise about ``+v``. ``left_handed`` False (a right-hand
thread, the right-hand rule) means the thread advances ``+pitch * theta / 2 pi`` along
``+v``, True ``-pitch * theta / 2 pi``; it runs ``height`` along ``+v`` from the profile. That
is FreeCAD's ``LeftHanded`` as it is (measured on 0.20.2 and 1.0.0 alike); the added shape is
checked against the convention after the recompute and ``LeftHanded`` / ``Reversed`` flipped
if a version disagrees.

Nothing crashes and nothing fails silently: every loop is checked before OCC sees it (at
least 3 distinct points, an area, no self-intersection, not crossing or repeating another loop
of the feature, revolve loops in ``u >= 0``, helix loops in ``u > 0``) and left out with a
warning, and a helix's tooth must be narrower along the axis than its pitch; after each
feature's recompute the solid must be valid, one solid, and have grown (add) or shrunk (cut).
A feature that fails is removed again with its sketch, and the Body's Tip stays on the last
good feature. A Body holds one solid: a Pad whose loops would add separate pieces is rebuilt
from the outlines (with their holes) that touch the Body (the largest alone for a first
feature), the others reported in the feature's ``warnings``; the Part mode keeps them all.
Every tolerance is relative to the loop's or feature's size (metres or mm).

Redesign handles: the sketches' named constraints (``Radius``, ``Width``, ``Height``, see
:mod:`freecad_pcs.cad.sketch`) and the features' ``Length`` / ``Angle`` / ``Pitch`` / ``Height``.
"""

from __future__ import annotations

import math

import FreeCAD
import numpy as np
import Part

from freecad_pcs.cad import geometry, pipeloft, sketch
from freecad_pcs.engine.slices import _crossings, _orient, loops_cross, self_intersects  # noqa: F401

#: Relative size (of the loop) under which a coordinate counts as zero; also point merging.
LOOP_TOLERANCE = 1e-9

#: Loops of more points than this are not tested for self-intersection (cost O(n^2)).
MAX_INTERSECTION_POINTS = 4000

#: Smallest relative change of volume an added / cut feature must make to count as done.
VOLUME_TOLERANCE = 1e-9

#: FreeCAD 0.20 refuses a PartDesign feature that makes several solids; 1.0 keeps one silently.
_KEEPS_ONE_PIECE = tuple(int(v) for v in FreeCAD.Version()[:2]) >= (0, 21)

#: Largest distance into u < 0 (relative to the loop) moved onto the axis of a revolve.
AXIS_SNAP = 0.02

_KINDS = {
    ("extrude", "add"): ("PartDesign::Pad", "Pad"),
    ("extrude", "cut"): ("PartDesign::Pocket", "Pocket"),
    ("revolve", "add"): ("PartDesign::Revolution", "Revolution"),
    ("revolve", "cut"): ("PartDesign::Groove", "Groove"),
    ("helix", "add"): ("PartDesign::AdditiveHelix", "AdditiveHelix"),
    ("helix", "cut"): ("PartDesign::SubtractiveHelix", "SubtractiveHelix"),
    ("pipe", "add"): ("PartDesign::AdditivePipe", "AdditivePipe"),
    ("pipe", "cut"): ("PartDesign::SubtractivePipe", "SubtractivePipe"),
    ("loft", "add"): ("PartDesign::AdditiveLoft", "AdditiveLoft"),
    ("loft", "cut"): ("PartDesign::SubtractiveLoft", "SubtractiveLoft"),
}

#: Most turns a helix may make: OCC sweeps every turn as B-spline faces (a few ms a turn
#: alone, but each boolean with the Body grows with them), so a pitch far below the height
#: is an engine error, not a thread (an M3 bolt 100 long has 200 turns).
MAX_HELIX_TURNS = 2000

#: Least gap between a helix's turns, relative to the pitch (see :func:`check_helix_profile`).
HELIX_GAP = 1e-3


class FeatureError(ValueError):
    """A feature that cannot be built; the message says why."""


# -- loops: what gets drawn, and whether OCC may see it -------------------------------------


def loop_outline(loop: dict, arc_step: float = math.radians(5.0)) -> np.ndarray:
    """Return the ``(n, 2)`` closed polyline a LOOP is drawn as (no repeated end point).

    A circle primitive is sampled every ``arc_step``; a polygon primitive gives its segment
    starts plus points along its arcs; otherwise the loop's ``points2d`` (deduplicated).
    Raises ValueError (KeyError, TypeError) when the primitive is malformed.
    """
    prim = loop.get("primitive") or None
    if prim and prim.get("type") == "circle":
        c = np.asarray(prim["center2d"], dtype=np.float64).reshape(2)
        r = float(prim["radius"])
        if not (r > 0 and math.isfinite(r)):
            raise ValueError(f"circle radius must be > 0, got {r}")
        t = np.arange(int(math.ceil(2 * math.pi / arc_step))) * arc_step
        return c + r * np.column_stack([np.cos(t), np.sin(t)])
    if prim and prim.get("type") == "polygon":
        out = []
        for s in prim.get("segments") or []:
            start = np.asarray(s["start"], dtype=np.float64).reshape(2)
            out.append(start)
            if s.get("type") == "arc":
                center = np.asarray(s["center"], dtype=np.float64).reshape(2)
                a0, a1, rev = geometry.arc_angles(center, start, s["end"], bool(s.get("ccw",
                                                                                      True)))
                r = float(np.linalg.norm(start - center))
                k = max(2, int(math.ceil((a1 - a0) / arc_step)))
                t = np.linspace(a0, a1, k + 1)[1:-1]
                if rev:
                    t = t[::-1]
                out.extend(center + r * np.column_stack([np.cos(t), np.sin(t)]))
        if len(out) < 2:
            raise ValueError("polygon has no segments")
        return geometry.dedupe(np.array(out), closed=True)
    pts = loop.get("points2d")
    if pts is None or len(pts) == 0:
        return np.zeros((0, 2))
    return geometry.dedupe(geometry.as_array(pts, 2), closed=True)


def signed_area(p: np.ndarray) -> float:
    """Shoelace area of the closed polyline ``p`` ((n, 2)); > 0 counter-clockwise."""
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def check_loop(p: np.ndarray) -> str | None:
    """Return why the closed polyline ``p`` ((n, 2)) cannot be a face boundary, or None."""
    if len(p) < 3:
        return f"fewer than 3 distinct points ({len(p)})"
    if not np.all(np.isfinite(p)):
        return "non-finite coordinates"
    size = float(np.linalg.norm(np.ptp(p, axis=0)))
    if not size > 0:
        return "all points coincide"
    edges = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    if edges.min() <= LOOP_TOLERANCE * size:
        return "a zero-length edge"
    if len(p) <= MAX_INTERSECTION_POINTS and self_intersects(p):
        return "self-intersecting"
    if abs(signed_area(p)) <= 1e-8 * size * size:
        return "zero area"
    return None


def _same_loop(p: np.ndarray, q: np.ndarray, tol: float) -> bool:
    """True if two closed polylines enclose the same place (same bounds, area, centroid)."""
    if np.abs(p.min(axis=0) - q.min(axis=0)).max() > tol:
        return False
    if np.abs(p.max(axis=0) - q.max(axis=0)).max() > tol:
        return False
    size = float(np.linalg.norm(np.ptp(p, axis=0)))
    return abs(abs(signed_area(p)) - abs(signed_area(q))) <= tol * size


def clean_loops(feature: dict) -> tuple[list[dict], list[str]]:
    """Return ``(loops to draw, warnings)`` of a FEATURE: invalid loops left out.

    A loop is left out when its outline (:func:`loop_outline`) fails :func:`check_loop`, when
    it repeats an earlier loop (two equal loops would cancel under the even-odd rule) or
    crosses one, and (revolve) when it reaches into ``u < 0`` or (helix) to ``u <= 0``; a
    primitive-less revolve loop within :data:`AXIS_SNAP` of the axis is moved onto it, and a
    primitive that is malformed or crosses the axis falls back to the loop's points.
    """
    kept, outlines, warnings = [], [], []
    revolve = feature.get("type") == "revolve"
    helix = feature.get("type") == "helix"
    for k, loop in enumerate(feature.get("loops") or []):
        if not isinstance(loop, dict):
            warnings.append(f"loop {k}: not a dict")
            continue
        try:
            outline = loop_outline(loop)
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            warnings.append(f"loop {k}: primitive unusable ({exc}); using its points")
            loop = {**loop, "primitive": None}
            try:
                outline = loop_outline(loop)
            except (ValueError, TypeError) as exc2:
                warnings.append(f"loop {k}: {exc2}")
                continue
        if revolve and len(outline):
            size = float(np.linalg.norm(np.ptp(outline, axis=0)))
            if outline[:, 0].min() < -LOOP_TOLERANCE * size and loop.get("primitive"):
                warnings.append(f"loop {k}: primitive crosses the axis; using its points")
                loop = {**loop, "primitive": None}
                outline = loop_outline(loop)
            if len(outline) and outline[:, 0].min() < 0:
                if outline[:, 0].min() < -AXIS_SNAP * size:
                    warnings.append(f"loop {k}: crosses the revolve axis (u < 0)")
                    continue
                outline = geometry.dedupe(np.column_stack(
                    [np.maximum(outline[:, 0], 0.0), outline[:, 1]]), closed=True)
                loop = {**loop, "points2d": outline.tolist(), "primitive": None}
        if helix and len(outline):
            # a helix profile on the axis sweeps a degenerate (self-touching) surface: no snap
            size = float(np.linalg.norm(np.ptp(outline, axis=0)))
            if outline[:, 0].min() <= LOOP_TOLERANCE * size:
                warnings.append(f"loop {k}: reaches or crosses the helix axis (u <= 0)")
                continue
        why = check_loop(outline)
        if why is not None and loop.get("primitive") and loop.get("points2d"):
            # the primitive's segments may cross where its points do not (a fit across a
            # narrow neck): the points then
            plain = {**loop, "primitive": None}
            try:
                plain_outline = loop_outline(plain)
            except (ValueError, TypeError):
                plain_outline = None
            if plain_outline is not None and check_loop(plain_outline) is None:
                warnings.append(f"loop {k}: primitive {why}; using its points")
                loop, outline, why = plain, plain_outline, None
        if why is not None:
            warnings.append(f"loop {k}: {why}")
            continue
        size = float(np.linalg.norm(np.ptp(outline, axis=0)))
        clash = None
        for j, other in outlines:
            if _same_loop(outline, other, 1e-6 * size):
                clash = f"repeats loop {j}"
            elif loops_cross(outline, other):
                clash = f"crosses loop {j}"
            if clash:
                break
        if clash:
            warnings.append(f"loop {k}: {clash}")
            continue
        kept.append(loop)
        outlines.append((k, outline))
    return kept, warnings


def check_feature(feature) -> None:
    """Raise :class:`FeatureError` unless ``feature`` is a buildable FEATURE dict."""
    if not isinstance(feature, dict):
        raise FeatureError(f"feature is not a dict: {feature!r}")
    kind, role = feature.get("type"), feature.get("role")
    if (kind, role) not in _KINDS:
        raise FeatureError(f"unknown type/role {kind!r}/{role!r}")
    plane = feature.get("plane")
    if not isinstance(plane, dict):
        raise FeatureError("feature has no plane")
    try:
        geometry.plane_frame(plane)
    except (ValueError, TypeError) as exc:
        raise FeatureError(f"bad plane: {exc}") from exc
    if kind == "extrude":
        length = _number(feature.get("length"))
        if not (length > 0 and math.isfinite(length)):
            raise FeatureError(f"extrude length must be > 0, got {feature.get('length')!r}")
    elif kind == "helix":
        pitch, height = _number(feature.get("pitch")), _number(feature.get("height"))
        if not (pitch > 0 and math.isfinite(pitch)):
            raise FeatureError(f"helix pitch must be > 0, got {feature.get('pitch')!r}")
        if not (height > 0 and math.isfinite(height)):
            raise FeatureError(f"helix height must be > 0, got {feature.get('height')!r}")
        if height / pitch > MAX_HELIX_TURNS:
            raise FeatureError(f"helix of {height / pitch:.0f} turns (height {height:g} / "
                               f"pitch {pitch:g}); at most {MAX_HELIX_TURNS}")
        if not isinstance(feature.get("left_handed", False), bool):
            raise FeatureError(
                f"helix left_handed must be true or false, got {feature.get('left_handed')!r}")
        n = len(feature.get("loops") or [])
        if n != 1:
            raise FeatureError(f"a helix has one profile loop (the tooth), got {n}")
    elif kind in ("pipe", "loft"):
        try:
            (pipeloft.check_pipe if kind == "pipe" else pipeloft.check_loft)(feature)
        except pipeloft.PipeLoftError as exc:
            raise FeatureError(str(exc)) from exc
    else:
        angle = _number(feature.get("angle", 360.0))
        if not (0 < angle <= 360.0 + 1e-9):
            raise FeatureError(f"revolve angle must be in (0, 360], got {angle!r}")


def check_helix_profile(feature: dict, loops: list[dict]) -> None:
    """Raise :class:`FeatureError` when a helix's cleaned profile would meet its next turn.

    One turn later the profile is the same loop moved by ``pitch`` along ``v``: a tooth wider
    than that along ``v`` overlaps it, and one as wide touches it along an edge, where OCC
    fails: the boolean with the Body (``NCollection_IndexedDataMap::FindFromKey`` on 0.20.2,
    "Tool shape is not valid for boolean operation" on 1.0.0, where a first feature's helix
    is an invalid shape). Measured: a gap of 1e-5 of the pitch builds on 0.20.2, not on
    1.0.0; 1e-4 builds on both. So the tooth must be narrower than the pitch by
    :data:`HELIX_GAP` (1e-3, ten times that). The extent along ``v`` is a sufficient test (a
    slanted tooth wider than the pitch might just miss its neighbour: refused all the same,
    since a designer draws a thread's tooth within one pitch and lets the core carry the
    root).
    """
    if len(loops) != 1:
        raise FeatureError(f"a helix has one profile loop (the tooth), got {len(loops)}")
    outline = loop_outline(loops[0])
    width = float(np.ptp(outline[:, 1]))
    pitch = float(feature["pitch"])
    if width >= pitch * (1.0 - HELIX_GAP):
        raise FeatureError(f"helix tooth {width:.6g} wide along the axis, not less than the "
                           f"pitch {pitch:.6g}: its turns would touch or intersect each other")


def helix_point(plane: dict, u: float, theta: float, v: float) -> np.ndarray:
    """The model point at radius ``u``, angle ``theta`` (radians), height ``v`` of a helix's
    frame (see the module's docstring: ``theta`` turns from ``e_u`` towards ``e_w`` = ``e_v x
    e_u``, counter-clockwise about ``+v``)."""
    origin, xdir, ydir, _ = geometry.plane_frame(plane)
    ew = np.cross(ydir, xdir)
    return origin + u * math.cos(theta) * xdir + u * math.sin(theta) * ew + v * ydir


def _loop_inner_point(outline: np.ndarray) -> np.ndarray | None:
    """A point well inside the closed polyline: the middle of the widest chord along ``u``
    through the middle of its ``v`` extent (a centroid may lie outside a hooked tooth)."""
    v = float(outline[:, 1].min() + outline[:, 1].max()) / 2.0
    a, b = outline, np.roll(outline, -1, axis=0)
    straddle = (a[:, 1] > v) != (b[:, 1] > v)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = np.sort((a[:, 0] + (v - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1]))[
            straddle])
    if len(xs) < 2 or len(xs) % 2:
        return None
    pairs = xs.reshape(-1, 2)  # inside between crossings 0-1, 2-3, ...
    k = int(np.argmax(pairs[:, 1] - pairs[:, 0]))
    return np.array([float(pairs[k].mean()), v])


def _helix_sense(obj, feature: dict, loops: list[dict]) -> tuple[bool, bool | None] | None:
    """``(advances, handed)`` of a built helix feature's added / cut shape, or None.

    A point inside the profile, turned by ``phi`` (a quarter turn, less on a short helix)
    about the axis, is inside the shape at ``v + pitch * phi / 2 pi`` when the helix grows
    along ``+v`` with the FEATURE's hand (the module's convention, mirrored for
    ``left_handed``); at ``-phi`` when it grows along ``+v`` with the other hand; at ``-phi``
    and ``v - pitch * phi / 2 pi``, or ``+phi`` and ``v - ...``, when it grows the wrong way.
    ``advances``: a probe along ``+v`` is inside and none along ``-v`` (False: the other way
    round); ``handed`` (only when it advances, else None): the feature's hand is inside and
    the other not, None when both are. None when probes on both sides, or none, are inside
    (or there is no shape, no inner point): then nothing is flipped. Four point probes
    (about 25 ms each on a thread) where the centre of mass took 0.4 s.
    """
    try:
        shape = obj.AddSubShape.copy()
        if shape.isNull() or not shape.Solids:
            return None
        shape.Placement = obj.Placement.multiply(shape.Placement)
        outline = loop_outline(loops[0])
        inner = _loop_inner_point(outline)
        if inner is None:
            return None
        plane = feature["plane"]
        pitch, height = float(feature["pitch"]), float(feature["height"])
        sign = -1.0 if feature.get("left_handed", False) else 1.0
        phi = min(math.pi / 2.0, math.pi * height / pitch)
        dv = pitch * phi / (2.0 * math.pi)
        tol = 1e-9 * shape.BoundBox.DiagonalLength
        u, v = float(inner[0]), float(inner[1])

        def inside(turn, rise):
            return bool(shape.isInside(geometry.vec(helix_point(plane, u, turn, v + rise)),
                                       tol, False))

        right, mirrored = inside(sign * phi, dv), inside(-sign * phi, dv)
        down = inside(-sign * phi, -dv) or inside(sign * phi, -dv)
        if (right or mirrored) == down:
            return None  # inside on both sides or on neither: the probe tells nothing
        if down:
            return False, None
    except (RuntimeError, Part.OCCError, ValueError):
        return None
    return True, (None if right == mirrored else right)


def _number(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


# -- the sketch -----------------------------------------------------------------------------


def make_feature_sketch(doc, feature: dict, loops: list[dict], container=None,
                        complete: bool = True):
    """Create ``Sketch <name>`` on the feature's plane with all ``loops``; return it and info.

    Parameters
    ----------
    doc : FreeCAD document
    feature : dict
        FEATURE (``plane``, ``name``).
    loops : list of dict
        Loops already checked (:func:`clean_loops`).
    container : PartDesign::Body or None
        Where the sketch goes (``container.newObject``); None: the document.
    complete : bool
        Constrain fully where the solver allows (see :func:`sketch.add_loop`).

    Returns
    -------
    (sketch, dict)
        ``{"drawn": [kind per loop], "solve": code, "fully_constrained": bool or None}``.
    """
    name = str(feature.get("name") or f"Feature {feature.get('id', '')}").strip()
    if container is not None:
        sk = container.newObject("Sketcher::SketchObject", "Sketch")
    else:
        sk = doc.addObject("Sketcher::SketchObject", "Sketch")
    sketch.reset_budget(sk)
    try:
        sk.Label = f"Sketch {name}"
        sk.Placement = geometry.plane_placement(feature["plane"])
        drawn = sketch.add_loops(sk, loops, complete=complete)
        info = {"drawn": drawn, **sketch.settled_status(sk)}
        sk.addProperty("App::PropertyString", "PcsProfile", "PCS",
                       "What the loops were drawn as (freecad-pcs)")
        sk.PcsProfile = ", ".join(drawn)
        sk.setEditorMode("PcsProfile", 1)
    except BaseException:
        _remove(doc, [sk], container)
        raise
    return sk, info


# -- checks after recompute -----------------------------------------------------------------


def _solid_volume(shape) -> float:
    return float(sum(s.Volume for s in shape.Solids))


def _result_error(obj, before: float, role: str, single: bool,
                  check_valid: bool = True, measured: dict | None = None) -> str | None:
    """Why ``obj`` did not recompute to a good solid (volume changed by ``role``), or None.

    ``check_valid=False`` leaves out OCC's full shape check (``Shape.isValid``), which costs
    more than the boolean itself on a many-faced solid (3.4 s a feature on the rocker arm):
    a Body checks its tip once at the end instead (:func:`_drop_invalid`). ``measured``, when
    given, receives the shape's ``"volume"`` (OCC integrates it anew at every call: 50 ms
    on the rocker arm's Body, three times a feature before).
    """
    if not obj.isValid():
        status = obj.getStatusString() if hasattr(obj, "getStatusString") else "invalid"
        return f"recompute failed: {status}"
    try:
        shape = obj.Shape
        if shape.isNull():
            return "empty shape"
        if check_valid and not shape.isValid():
            return "invalid shape"
        if not shape.Solids:
            return "no solid"
        if single and len(shape.Solids) != 1:
            return f"{len(shape.Solids)} solids"
        vols = [float(s.Volume) for s in shape.Solids]
        if any(v <= 0 for v in vols):
            return "a solid of volume <= 0 (inside out)"
        after = sum(vols)
    except (RuntimeError, Part.OCCError) as exc:
        return f"shape error: {exc}"
    if measured is not None:
        measured["volume"] = after
    tol = VOLUME_TOLERANCE * max(before, after)
    if role == "add" and not after > before + tol:
        return "adds no volume"
    if role == "cut" and not after < before - tol:
        return "removes no volume"
    return None


def _interior_point(solid):
    """A point well inside ``solid``: its centre of mass when inside, else just under a face.

    None when neither is found (then nothing is concluded about the solid).
    """
    size = geometry.shape_box(solid).DiagonalLength
    tol = 1e-9 * size
    centre = solid.CenterOfMass
    if solid.isInside(centre, tol, False):
        return centre
    eps = 1e-4 * size
    for face in solid.Faces[:8]:
        points, triangles = face.tessellate(0.05 * size)
        for tri in triangles[:4]:
            c = (points[tri[0]] + points[tri[1]] + points[tri[2]]) * (1.0 / 3.0)
            n = face.normalAt(*face.Surface.parameter(c))
            for q in (c - n * eps, c + n * eps):
                if solid.isInside(q, tol, False):
                    return q
    return None


def _pieces_error(obj, tip, role: str, before: float, after: float) -> str | None:
    """Why ``obj``'s result lost pieces (FreeCAD >= 0.21), or None.

    FreeCAD 0.20 refuses a PartDesign feature whose result has several solids ("Result has
    multiple solids"); FreeCAD 1.0 keeps one of them without a word (a far boss, an island in a
    hole, a Pocket splitting the Body simply vanish). Reported here as ``"... solids"`` like
    0.20's refusal, so the same fallback (keep the loops that touch the Body) runs:

    - add, first feature: the tool's own solids (several are separate pieces);
    - add: the result is one connected piece of Body and tool, so it holds all of them only if
      an inner point of every solid of the tool (and of the Body, unless the volumes tell) is
      inside it (no boolean);
    - cut: ``Body.cut(tool)`` done with Part, its solids counted (no cheaper exact test).

    ``before`` / ``after`` are the Body's volumes before and after ``obj``. ``AddSubShape`` is
    in the frame of the feature's ``Placement`` (0.20.2 and 1.0.0 alike). None when it cannot
    tell (no tool shape, OCC fails).
    """
    if not _KEEPS_ONE_PIECE:
        return None
    try:
        tool = obj.AddSubShape.copy()
        if tool.isNull() or not tool.Solids:
            return None
        tool.Placement = obj.Placement.multiply(tool.Placement)
        base = tip.Shape if tip is not None else None
        if base is None or base.isNull() or not base.Solids:
            n = len(tool.Solids) if role == "add" else 0
            return f"{n} solids" if n > 1 else None
        if role != "add":
            n = len(base.cut(tool).Solids)
            return f"{n} solids" if n > 1 else None
        result = obj.Shape
        tol = 1e-9 * result.BoundBox.DiagonalLength
        pieces = list(tool.Solids)
        # the result holds the Body iff it is no smaller, when the Body outweighs the whole
        # tool (a result without the Body is a piece of the tool); else the Body is classified
        v_tool = _solid_volume(tool)
        v_tol = VOLUME_TOLERANCE * max(before, after)
        if before <= v_tool + v_tol:
            pieces += list(base.Solids)
        elif after < before - v_tol:
            return "separate solids: the Body's solid is not in the result"
        inner = [_interior_point(s) for s in pieces]
        lost = sum(1 for p in inner if p is not None and not result.isInside(p, tol, False))
    except (RuntimeError, Part.OCCError):
        return None
    if lost:
        return f"separate solids: {lost} piece(s) of the tool or Body not in the result"
    return None


def _on_plus_side(obj, plane: dict) -> bool | None:
    """True if the shape a PartDesign feature adds or cuts lies on the ``+normal`` side.

    ``AddSubShape`` is stored in the frame of the feature's ``Placement`` on FreeCAD 0.20 (the
    Body's first feature's placement), which may differ between versions: the frame taken is
    the one (feature placement, else identity) in which the shape starts on the sketch plane.
    None when neither does or there is no shape.
    """
    try:
        shape = getattr(obj, "AddSubShape", None)
        if shape is None or shape.isNull():
            return None
        bb = geometry.shape_box(shape)
    except (RuntimeError, Part.OCCError):
        return None
    origin, _, _, normal = geometry.plane_frame(plane)
    corners = [FreeCAD.Vector(x, y, z) for x in (bb.XMin, bb.XMax) for y in (bb.YMin, bb.YMax)
               for z in (bb.ZMin, bb.ZMax)]
    for frame in (obj.Placement, FreeCAD.Placement()):
        d = np.array([float((np.array(tuple(frame.multVec(c))) - origin) @ normal)
                      for c in corners])
        lo, hi = float(d.min()), float(d.max())
        tol = 1e-6 * max(hi - lo, 1e-300)
        if abs(lo) <= tol or abs(hi) <= tol:
            return hi > -lo
    return None


def _recompute(doc) -> None:
    doc.recompute()


def _remove(doc, objs, body=None) -> None:
    for obj in objs:
        if obj is None:
            continue
        try:
            name = obj.Name
        except (RuntimeError, ReferenceError):
            continue  # already deleted
        try:
            if body is not None and obj in body.Group:
                body.removeObject(obj)
            doc.removeObject(name)
        except Exception:  # noqa: BLE001 - already gone
            pass


# -- mode "body" ----------------------------------------------------------------------------


def _body_feature(doc, body, feature, loops, entry, volume, tip):
    """Build one feature in ``body``; return the body's volume after it (entry filled)."""
    kind, role = feature["type"], feature["role"]
    type_id, base = _KINDS[(kind, role)]
    sk, info = make_feature_sketch(doc, feature, loops, container=body)
    entry.update(sketch=sk, **info)
    aux = _aux_objects(doc, feature, entry, body)
    obj = body.newObject(type_id, base)
    entry["object"] = obj
    obj.Label = entry["name"]
    obj.Profile = sk
    if kind == "pipe":
        pipeloft.set_pipe(obj, sk, *aux)
    elif kind == "loft":
        pipeloft.set_loft(obj, sk, aux, bool(feature.get("ruled", False)))
    elif kind == "extrude":
        obj.Type = "Length"
        obj.Length = float(feature["length"])
        obj.Reversed = role == "cut"  # a Pocket cuts against its sketch's normal by default
    elif kind == "helix":
        _set_helix(obj, sk, feature)
    else:
        obj.ReferenceAxis = (sk, ["V_Axis"])
        obj.Angle = float(feature.get("angle", 360.0))
    _recompute(doc)
    if not sk.isValid() and sketch.settle_redundant(sk):
        # the solver found a constraint redundant only now (a near-redundant one: its rank
        # test sits on the tolerance, and FreeCAD's solver is not bit-for-bit repeatable);
        # a sketch with redundant constraints builds no shape, so drop it and recompute
        entry["solve"] = sketch.sketch_status(sk)["solve"]
        entry.setdefault("warnings", []).append("a redundant constraint was removed")
        _recompute(doc)
    if kind == "extrude" and obj.isValid():
        side = _on_plus_side(obj, feature["plane"])
        if side is False:
            obj.Reversed = not obj.Reversed
            _recompute(doc)
    if kind == "helix" and obj.isValid():
        _orient_helix(doc, obj, feature, loops, entry)
    if kind == "revolve" and obj.isValid() and float(feature.get("angle", 360.0)) < 360.0:
        _orient_revolve(doc, obj, "Reversed", feature, loops, entry)
    measured = {}
    error = _result_error(obj, volume, role, single=True, check_valid=False, measured=measured)
    after = None
    if error is None:
        after = measured["volume"]
        error = _pieces_error(obj, tip, role, volume, after)
    if error is None:
        for o in [sk] + [a for a in entry.get("made", []) if a.TypeId.startswith("Sketcher")]:
            o.Visibility = False
        entry["ok"] = True
        return after
    error += _sketch_state(sk)
    _remove(doc, [obj, sk] + entry.get("made", []), body)
    entry.update(object=None, sketch=None, error=error)
    body.Tip = tip
    _recompute(doc)
    return volume


def _aux_objects(doc, feature, entry, body=None):
    """What a pipe or a loft needs besides its profile sketch: ``(spine, sub-elements)`` of a
    pipe's path, a loft's further section sketches; ``()`` otherwise. Everything made is
    listed in ``entry["made"]`` (removed with the feature if it fails)."""
    kind = feature["type"]
    entry["made"] = []
    if kind == "pipe":
        spine, subs, made = pipeloft.make_spine(doc, feature, entry["name"], body)
        entry["made"] = made
        return spine, subs
    if kind == "loft":
        out = []
        for k, (sec, loops) in enumerate(zip(feature["sections"], entry["section_loops"])):
            sk, _ = make_feature_sketch(doc, {"name": f"{entry['name']} {k + 2}",
                                              "plane": sec["plane"]}, loops, container=body)
            entry["made"].append(sk)
            out.append(sk)
        return out
    return ()


def _arc_sense(shape, feature: dict, loops: list[dict]) -> bool | None:
    """Whether a revolution by ``angle`` < 360 turned the MODEL's way (from ``e_u`` towards
    ``e_w``, counter-clockwise about ``+v``): a point inside the profile turned by ``phi`` =
    half of ``min(angle, 360 - angle)`` is in ``shape`` and not when turned by ``-phi`` (past
    180 degrees, half the angle is inside turned either way); None when the probe tells
    nothing (both or neither, no inner point)."""
    try:
        inner = _loop_inner_point(loop_outline(loops[0]))
        if inner is None or shape.isNull() or not shape.Solids:
            return None
        angle = float(feature.get("angle", 360.0))
        half = math.radians(min(angle, 360.0 - angle)) / 2.0
        tol = 1e-9 * shape.BoundBox.DiagonalLength
        plane = feature["plane"]
        u, v = float(inner[0]), float(inner[1])
        right = shape.isInside(geometry.vec(helix_point(plane, u, half, v)), tol, False)
        mirrored = shape.isInside(geometry.vec(helix_point(plane, u, -half, v)), tol, False)
    except (RuntimeError, Part.OCCError, ValueError):
        return None
    return None if right == mirrored else right


def _orient_revolve(doc, obj, prop, feature, loops, entry) -> None:
    """Turn a partial revolution the MODEL's way (:func:`_arc_sense`): flip ``prop``
    (a PartDesign ``Reversed``) or negate a Part revolution's ``Angle``; reported in the
    feature's ``warnings`` only when the probe still disagrees."""
    def shape_of():
        if hasattr(obj, "AddSubShape"):
            shape = obj.AddSubShape.copy()
            shape.Placement = obj.Placement.multiply(shape.Placement)
            return shape
        return obj.Shape
    if _arc_sense(shape_of(), feature, loops) is not False:
        return
    if prop == "Angle":
        obj.Angle = -float(obj.Angle)
    else:
        setattr(obj, prop, not getattr(obj, prop))
    _recompute(doc)
    if obj.isValid() and _arc_sense(shape_of(), feature, loops) is False:
        entry.setdefault("warnings", []).append("revolution turned the other way either way")


def _orient_helix(doc, obj, feature, loops, entry) -> None:
    """Flip ``Reversed`` / ``LeftHanded`` of a built helix until its shape follows the MODEL's
    convention (:func:`_helix_sense`), whatever the FreeCAD version does; a flip is reported
    in the feature's ``warnings`` (0.20.2 and 1.0.0 need none)."""
    flipped = set()
    while obj.isValid():
        sense = _helix_sense(obj, feature, loops)
        if sense is None or (sense[0] and sense[1] is not False):
            return
        prop = "Reversed" if not sense[0] else "LeftHanded"
        if prop in flipped:
            return  # each once: the probe does not settle; the checks after judge the shape
        flipped.add(prop)
        setattr(obj, prop, not getattr(obj, prop))
        _recompute(doc)
        entry.setdefault("warnings", []).append(
            f"helix built the other way; flipped {prop} to {getattr(obj, prop)}")


def _set_helix(obj, sk, feature: dict) -> None:
    """Set a PartDesign helix to the FEATURE's pitch, height and hand (module docstring).

    Mode "pitch-height-angle": the designer's handles are Pitch and Height (Turns follows,
    set here too so the property view agrees before a recompute); Angle 0 (a cylindrical
    thread) and Growth 0. ``LeftHanded`` is the feature's ``left_handed``: both are the
    physical hand.
    """
    pitch, height = float(feature["pitch"]), float(feature["height"])
    obj.ReferenceAxis = (sk, ["V_Axis"])
    obj.Mode = "pitch-height-angle"
    obj.Pitch = pitch
    obj.Height = height
    obj.Turns = height / pitch
    obj.Angle = 0.0
    for prop, value in (("Growth", 0.0), ("Outside", False), ("Midplane", False)):
        if hasattr(obj, prop):
            setattr(obj, prop, value)
    obj.Reversed = False
    obj.LeftHanded = bool(feature.get("left_handed", False))


def _sketch_state(sk) -> str:
    """``"; sketch: ..."``: what the failed feature's sketch looked like (for the report)."""
    try:
        status = sketch.sketch_status(sk)
        wires = sk.Shape.Wires
        open_ = sum(1 for w in wires if not w.isClosed())
        return (f"; sketch: solve {status['solve']}, {len(wires)} wires"
                + (f", {open_} open" if open_ else "")
                + (", recompute failed" if not sk.isValid() else ""))
    except Exception as exc:  # noqa: BLE001 - a diagnosis only
        return f"; sketch: {type(exc).__name__}"


def _notify(on_feature, event, entry, feature):
    if on_feature is not None:
        on_feature(event, entry["body"], {"id": entry["id"], "name": entry["name"],
                                          "ok": entry.get("ok")})


def _build_body(doc, label, entries, on_feature=None, checks: list | None = None):
    """The Body of ``entries``; ``checks`` (optional) gets whether its final shape passed
    OCC's check (:func:`_drop_invalid`)."""
    body = doc.addObject("PartDesign::Body", "Body")
    body.Label = label
    volume, tip = 0.0, None
    for feature, entry, loops in entries:
        if loops is None:
            continue
        _notify(on_feature, "start", entry, feature)
        volume = _try_body_feature(doc, body, feature, loops, entry, volume, tip)
        if not entry["ok"] and "solids" in (entry["error"] or "") and len(loops) > 1:
            # a Body holds one solid: keep the outlines (with their holes) that touch it
            keep = _touching_loops(feature, loops, body.Shape if tip is not None else None)
            if keep and len(keep) < len(loops):
                left = [k for k in range(len(loops)) if k not in keep]
                first_error = entry["error"]
                entry.update(error=None, drawn=[], solve=None, fully_constrained=None)
                volume = _try_body_feature(doc, body, feature, [loops[k] for k in keep],
                                           entry, volume, tip)
                entry["warnings"].append(
                    f"{first_error}: built only loops {keep}, left out loops {left}")
        if entry["ok"]:
            tip = entry["object"]
        _notify(on_feature, "end", entry, feature)
    valid = _drop_invalid(doc, body, [e for _, e, _ in entries])
    if checks is not None:
        checks.append(valid)
    return body


def _drop_invalid(doc, body, entries) -> bool:
    """Check the Body's result once; while it is not a valid shape, remove the first built
    feature whose shape is invalid (the Body relinks the next one) and recompute. True when
    the Body's shape was found valid (or empty), False when that is not known."""
    for _ in range(len(entries)):
        tip = body.Tip
        try:
            if tip is None or tip.Shape.isNull() or tip.Shape.isValid():
                return True
        except (RuntimeError, Part.OCCError):
            pass
        built = [e for e in entries if e.get("ok") and e.get("object") is not None]
        bad = None
        for e in built:
            try:
                valid = e["object"].Shape.isValid()
            except (RuntimeError, Part.OCCError):
                valid = False
            if not valid:
                bad = e
                break
        if bad is None:
            return False
        FreeCAD.Console.PrintWarning(f"PCS model: {bad['name']}: invalid shape; left out\n")
        _remove(doc, [bad["object"], bad["sketch"], *bad.get("made", [])], body)
        bad.update(object=None, sketch=None, ok=False, error="invalid shape")
        _recompute(doc)
    return False


def _try_body_feature(doc, body, feature, loops, entry, volume, tip):
    try:
        return _body_feature(doc, body, feature, loops, entry, volume, tip)
    except Exception as exc:  # noqa: BLE001 - one feature failing must not stop the rest
        _remove(doc, [entry.get("object"), entry.get("sketch"), *entry.get("made", [])], body)
        entry.update(object=None, sketch=None, made=[], ok=False,
                     error=f"{type(exc).__name__}: {exc}")
        body.Tip = tip
        _recompute(doc)
        return volume


def _inside(point, poly: np.ndarray) -> bool:
    """True if ``point`` (2,) is inside the closed polyline ``poly`` ((n, 2)), by ray casting."""
    x, y = float(point[0]), float(point[1])
    a, b = poly, np.roll(poly, -1, axis=0)
    straddle = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(straddle & (xs > x)) % 2)


def loop_groups(loops: list[dict]) -> list[list[int]]:
    """Loops as faces: ``[[outline, its holes...], ...]``, the largest outline first.

    Loops are nested by the even-odd rule (checked, non-crossing loops): a loop inside an even
    number of others is an outline, and its holes are the loops directly inside it.
    """
    outlines = [loop_outline(lp) for lp in loops]
    areas = [abs(signed_area(p)) for p in outlines]
    n = len(loops)
    inside = [{j for j in range(n) if j != i and areas[j] > areas[i]
               and _inside(outlines[i][0], outlines[j])} for i in range(n)]
    parent = [max(inside[i], key=lambda j: len(inside[j])) if inside[i] else None
              for i in range(n)]
    groups = [[i] + [k for k in range(n) if parent[k] == i]
              for i in range(n) if len(inside[i]) % 2 == 0]
    return sorted(groups, key=lambda g: -areas[g[0]])


def largest_group(loops: list[dict]) -> list[int]:
    """Indices of the largest outline and of its holes (see :func:`loop_groups`)."""
    groups = loop_groups(loops)
    return groups[0] if groups else list(range(len(loops)))


def _touching_loops(feature: dict, loops: list[dict], solid) -> list[int]:
    """Indices of the loops whose faces' solid touches ``solid`` (the largest face if None).

    Each outline is extruded (or revolved) by itself with Part and kept when its distance to
    ``solid`` is within 1e-7 of the feature's size: a separate piece would make the Body hold
    two solids.
    """
    groups = loop_groups(loops)
    if not groups:
        return []
    if solid is None or solid.isNull() or not solid.Solids or feature["type"] in ("pipe",
                                                                                 "loft"):
        return sorted(groups[0])
    pl = geometry.plane_placement(feature["plane"])
    origin, _, ydir, normal = geometry.plane_frame(feature["plane"])
    keep = []
    size = 0.0
    pieces = []
    for g in groups:
        p = loop_outline(loops[g[0]])
        size = max(size, float(np.linalg.norm(np.ptp(p, axis=0))))
        wire = Part.makePolygon([geometry.vec(q) for q in p] + [geometry.vec(p[0])])
        face = Part.Face(wire)
        face.Placement = pl
        if feature["type"] == "extrude":
            piece = face.extrude(geometry.vec(normal * float(feature["length"])))
        else:
            piece = face.revolve(geometry.vec(origin), geometry.vec(ydir),
                                 float(feature.get("angle", 360.0)))
        pieces.append((g, piece))
    for g, piece in pieces:
        try:
            if piece.distToShape(solid)[0] <= 1e-7 * size:
                keep.extend(g)
        except (RuntimeError, Part.OCCError):
            continue
    return sorted(keep)


# -- mode "part" ----------------------------------------------------------------------------


def _part_tool(doc, feature, loops, entry):
    sk, info = make_feature_sketch(doc, feature, loops)
    entry.update(sketch=sk, **info)
    origin, _, ydir, normal = geometry.plane_frame(feature["plane"])
    if feature["type"] == "extrude":
        tool = doc.addObject("Part::Extrusion", "Extrude")
        tool.Base = sk
        tool.DirMode = "Custom"
        tool.Dir = geometry.vec(normal)
        tool.LengthFwd = float(feature["length"])
        tool.LengthRev = 0.0
        tool.Symmetric = False
    elif feature["type"] == "helix":
        tool = _part_helix(doc, feature, loops, sk, entry)
    elif feature["type"] in ("pipe", "loft"):
        aux = _aux_objects(doc, feature, entry)
        entry["aux"] = entry.pop("made")
        if feature["type"] == "pipe":
            tool = doc.addObject("Part::Sweep", "Sweep")
            pipeloft.set_pipe(tool, sk, *aux)
        else:
            tool = doc.addObject("Part::Loft", "Loft")
            pipeloft.set_loft(tool, sk, aux, bool(feature.get("ruled", False)))
    else:
        tool = doc.addObject("Part::Revolution", "Revolve")
        tool.Source = sk
        tool.Base = geometry.vec(origin)
        tool.Axis = geometry.vec(ydir)
        tool.Angle = float(feature.get("angle", 360.0))
    tool.Solid = True
    if hasattr(tool, "FaceMakerClass"):
        tool.FaceMakerClass = "Part::FaceMakerBullseye"
    tool.Label = entry["name"]
    entry["tool"] = tool
    return sk, tool


def _part_helix(doc, feature, loops, sk, entry):
    """A ``Part::Sweep`` of the sketch along a ``Part::Helix`` (Frenet: the profile is carried
    by the screw motion, as PartDesign's helix does); the spine goes in ``entry["aux"]``.

    The spine starts in the sketch plane at the profile's inner point (radius and height),
    its local frame x = ``e_u``, z = ``e_v``, so y = ``e_w``: Part::Helix's right-handed
    turns from ``e_u`` towards ``e_w`` as the MODEL's angle does, so ``left_handed`` False is
    ``LocalCoord`` "Right-handed".
    """
    origin, xdir, ydir, _ = geometry.plane_frame(feature["plane"])
    outline = loop_outline(loops[0])
    inner = _loop_inner_point(outline)
    if inner is None:
        inner = outline.mean(axis=0)
    spine = doc.addObject("Part::Helix", "Helix")
    entry["aux"] = [spine]
    spine.Label = f"Helix {entry['name']}"
    spine.Pitch = float(feature["pitch"])
    spine.Height = float(feature["height"])
    spine.Radius = float(inner[0])
    spine.Angle = 0.0
    if "New style" in spine.getEnumerationsOfProperty("Style"):
        spine.Style = "New style"  # "Old style" is kept for old files only
    spine.LocalCoord = "Left-handed" if feature.get("left_handed", False) else "Right-handed"
    spine.Placement = geometry.frame_placement(origin + float(inner[1]) * ydir, xdir,
                                               np.cross(ydir, xdir), ydir)
    tool = doc.addObject("Part::Sweep", "Sweep")
    tool.Sections = [sk]
    tool.Spine = (spine, [])
    tool.Frenet = True
    return tool


def _part_feature(doc, feature, loops, entry, current, volume):
    """Build one feature as a Part tool and its boolean; return ``(current, volume)``."""
    role = feature["role"]
    sk, tool = _part_tool(doc, feature, loops, entry)
    made = [tool, sk] + entry.get("aux", [])
    if current is None:
        if role == "cut":
            _remove(doc, made)
            entry.update(sketch=None, tool=None, error="nothing to cut from yet")
            return current, volume
        result = tool
    else:
        result = doc.addObject("Part::Fuse" if role == "add" else "Part::Cut",
                               "Fuse" if role == "add" else "Cut")
        made.insert(0, result)
        result.Base = current
        result.Tool = tool
        if hasattr(result, "Refine"):
            result.Refine = True
        result.Label = f"{'Fuse' if role == 'add' else 'Cut'} {entry['name']}"
    _recompute(doc)
    if feature["type"] == "revolve" and float(feature.get("angle", 360.0)) < 360.0 \
            and tool.isValid():
        _orient_revolve(doc, tool, "Angle", feature, loops, entry)
    error = _result_error(tool, 0.0, "add", single=False)
    if error is not None:
        error = f"tool: {error}"
    else:
        measured = {}
        error = _result_error(result, volume, role, single=False, measured=measured)
    if error is None:
        entry.update(object=result, ok=True)
        for obj in (sk, tool, current, *entry.get("aux", [])):
            if obj is not None and obj is not result:
                obj.Visibility = False
        return result, measured["volume"]
    _remove(doc, made)
    entry.update(sketch=None, tool=None, aux=[], object=None, error=error)
    if current is not None:
        current.Visibility = True
    _recompute(doc)
    return current, volume


def _build_part(doc, label, entries, on_feature=None):
    current, volume = None, 0.0
    for feature, entry, loops in entries:
        if loops is None:
            continue
        _notify(on_feature, "start", entry, feature)
        try:
            current, volume = _part_feature(doc, feature, loops, entry, current, volume)
        except Exception as exc:  # noqa: BLE001 - one feature failing must not stop the rest
            _remove(doc, [entry.get("object"), entry.get("tool"), entry.get("sketch"),
                          *entry.get("aux", []), *entry.get("made", [])])
            entry.update(object=None, sketch=None, tool=None, aux=[], made=[], ok=False,
                         error=f"{type(exc).__name__}: {exc}")
            _recompute(doc)
        _notify(on_feature, "end", entry, feature)
    if current is not None and current.Label != label:
        if current.TypeId in ("Part::Fuse", "Part::Cut"):
            current.Label = label
    return current


# -- the model ------------------------------------------------------------------------------


def build_model(doc, model: dict, mode: str = "body", name: str = "PcsPart",
                on_feature=None) -> dict:
    """Build a MODEL (version 1) into ``doc``; return what was made.

    Parameters
    ----------
    doc : FreeCAD document
    model : dict
        ``{"version": 1, "bodies": [{"id", "features": [FEATURE, ...]}, ...]}``.
    mode : {"body", "part"}
        PartDesign Bodies (default) or Part-workbench features with booleans.
    name : str
        Label of the result of each body (``name`` alone for one body, ``name <id>`` else).
    on_feature : callable(event, body_id, {"id", "name", "ok"}), optional
        Called with ``"start"`` before the geometry kernel sees a feature and ``"end"`` after
        (the headless runner logs them so a kernel crash names the feature that caused it).

    Returns
    -------
    dict
        ``{"bodies": [one object per body: the PartDesign::Body, or the last Part result
        (None when nothing of that body was built)], "features": [{"id", "name", "body",
        "object", "sketch", "ok", "error", "drawn", "solve", "fully_constrained",
        "warnings"}], "shape": Part.Compound of the bodies' solids, "valid": every Body's
        shape passed OCC's check (False in part mode: not checked)}``. A feature left out
        has ``ok`` False, ``object``/``sketch`` None and its reason in ``error``. A body that
        is another one moved (``copy_of``) is an ``App::Link`` to that one's Body, with one
        entry of ``"type": "link"`` in ``features``.

    Raises
    ------
    ValueError
        ``mode`` is unknown or ``model`` has no list of bodies.
    """
    if mode not in ("body", "part"):
        raise ValueError(f"mode must be 'body' or 'part', got {mode!r}")
    if not isinstance(model, dict) or not isinstance(model.get("bodies"), list):
        raise ValueError(f"model must be a dict with a list of bodies, got {type(model)}")
    bodies, features, solids = [], [], []
    checks: list = []  # whether each Body's shape passed OCC's check
    n_bodies = len(model["bodies"])
    by_id = {}  # body id -> its built result
    for bi, bdata in enumerate(model["bodies"]):
        bid = bdata.get("id", bi) if isinstance(bdata, dict) else bi
        label = name if n_bodies == 1 else f"{name} {bid}"
        feats = (bdata.get("features") if isinstance(bdata, dict) else None) or []
        master, master_kinds = by_id.get(bdata.get("copy_of"), (None, None)) \
            if isinstance(bdata, dict) else (None, None)
        if mode == "body" and master is not None and _has_solid(master) and \
                _kinds(feats) == master_kinds:
            # (only when the copy has the first one's features: a feature left out of one of
            # them, by the user or after a crash, makes the copy its own Body)
            # the same part again, moved (a screw of five): a Link to the first one's Body,
            # as a designer places one part several times; editing that Body edits all
            link, entry = _link_body(doc, label, master, bdata, bid)
            if link is not None:
                features.append(entry)
                bodies.append(link)
                by_id[bid] = (link, _kinds(feats))
                solids.extend(link.Shape.Solids)
                continue
        entries = [_prepare(feature, k, bid) for k, feature in enumerate(feats)]
        features.extend(e for _, e, _ in entries)
        if mode == "body":
            def build(d, lab, ent, on):
                return _build_body(d, lab, ent, on, checks)
        else:
            build = _build_part
            checks.append(False)
        result = build(doc, label, entries, on_feature)
        alt = (bdata.get("alternative") or {}).get("features") if isinstance(bdata, dict) \
            else None
        if alt and not _has_solid(result):
            # the composition's alternative without the sets' sweeps (model.md): OCC refused
            # them (a noisy scan's loft), the user still gets the part
            _remove_result(doc, result)
            note = (f"the body's features gave no solid; built its alternative of {len(alt)} "
                    "features without sweeps instead")
            for _, e, _ in entries:
                e["warnings"].append(note)
            FreeCAD.Console.PrintWarning(f"PCS model: body {bid}: {note}\n")
            alt_entries = [_prepare(feature, len(feats) + k, bid)
                           for k, feature in enumerate(alt)]
            features.extend(e for _, e, _ in alt_entries)
            result = build(doc, label, alt_entries, on_feature)
            entries = entries + alt_entries
        bodies.append(result)
        by_id[bid] = (result, _kinds(feats))
        for _, entry, _ in entries:
            if entry["error"]:
                FreeCAD.Console.PrintWarning(
                    f"PCS model: body {bid}: {entry['name']}: {entry['error']}; left out\n")
        if result is not None:
            try:
                if not result.Shape.isNull():
                    solids.extend(result.Shape.Solids)
            except (RuntimeError, Part.OCCError):
                pass
    for entry in features:
        for key in ("tool", "aux", "made", "section_loops"):
            entry.pop(key, None)
    # a Link is its Body's shape moved; a Body's shape was checked at its end: the part is
    # valid when every one was (the report then need not check the compound again, 1.1 s on
    # the rocker arm)
    return {"bodies": bodies, "features": features, "shape": Part.Compound(solids),
            "valid": bool(checks) and all(checks)}


def _kinds(feats) -> list:
    """What a body's features are, in order (a copy is linked only when its list is the
    first one's)."""
    return [(f.get("name"), f.get("type"), f.get("role")) for f in feats if isinstance(f, dict)]


def _link_body(doc, label: str, master, bdata: dict, bid):
    """``(App::Link to master placed by bdata["transform"], its report entry)``, or ``(None,
    entry)`` when the link gives no solid (the copy's features are then built instead)."""
    tr = bdata.get("transform") or {}
    entry = {"id": None, "name": f"Link {master.Label}", "body": bid, "type": "link",
             "object": None, "sketch": None, "ok": False, "error": None, "drawn": ["link"],
             "solve": None, "fully_constrained": None, "warnings": [],
             "link_of": bdata.get("copy_of"), "features": len(bdata.get("features") or [])}
    link = None
    try:
        rot = np.asarray(tr["rotation"], dtype=float).reshape(3, 3)
        move = np.asarray(tr["translation"], dtype=float).reshape(3)
        m = FreeCAD.Matrix(*(list(rot[0]) + [move[0]] + list(rot[1]) + [move[1]]
                             + list(rot[2]) + [move[2]] + [0.0, 0.0, 0.0, 1.0]))
        link = doc.addObject("App::Link", "Link")
        link.LinkedObject = master
        link.Placement = FreeCAD.Placement(m).multiply(master.Placement)
        link.Label = f"{label} (link of {master.Label})"
        _recompute(doc)
        if link.Shape.isNull() or not link.Shape.Solids:
            _remove(doc, [link])
            entry["error"] = "the link gave no solid"
            return None, entry
    except (KeyError, TypeError, ValueError, RuntimeError, Part.OCCError) as exc:
        entry["error"] = f"no link: {exc}"
        if link is not None:
            _remove(doc, [link])  # nothing half-made stays
        return None, entry
    entry.update(object=link, ok=True)
    return link, entry


def _has_solid(result) -> bool:
    try:
        return result is not None and not result.Shape.isNull() and bool(result.Shape.Solids)
    except (RuntimeError, Part.OCCError):
        return False


def _remove_result(doc, result) -> None:
    """Remove a body's result: a PartDesign Body with everything in it, or nothing (a Part
    build that made no result has removed its tools already)."""
    if result is None:
        return
    try:
        group = list(getattr(result, "Group", []) or [])
    except (RuntimeError, ReferenceError):
        group = []
    for obj in reversed(group):
        _remove(doc, [obj], result)
    _remove(doc, [result])
    _recompute(doc)


def _prepare(feature, index: int, bid):
    """``(feature, entry, loops or None)``: the feature checked, its loops cleaned."""
    fname = (feature.get("name") if isinstance(feature, dict) else None) or f"Feature {index}"
    entry = {"id": feature.get("id", index) if isinstance(feature, dict) else index,
             "name": str(fname), "body": bid, "object": None, "sketch": None, "ok": False,
             "error": None, "drawn": [], "solve": None, "fully_constrained": None,
             "warnings": []}
    try:
        check_feature(feature)
    except FeatureError as exc:
        entry["error"] = str(exc)
        return feature, entry, None
    loops, warnings = clean_loops(feature)
    entry["warnings"] = warnings
    for w in warnings:
        FreeCAD.Console.PrintWarning(f"PCS model: {entry['name']}: {w}; left out\n")
    if not loops:
        entry["error"] = "no valid loop" + (f" ({'; '.join(warnings)})" if warnings else "")
        return feature, entry, None
    if feature["type"] == "pipe":
        try:
            plane, loops = pipeloft.squared({**feature, "loops": loops})
            feature = {**feature, "plane": plane}
        except (ValueError, KeyError, TypeError, RuntimeError, Part.OCCError) as exc:
            entry["warnings"].append(f"profile plane kept as given ({exc})")
    if feature["type"] == "loft":
        entry["section_loops"] = []
        for k, sec in enumerate(feature["sections"]):
            sl, sw = clean_loops({"type": "loft", "loops": sec["loops"]})
            if not sl:
                entry["error"] = f"loft section {k + 2}: no valid loop ({'; '.join(sw)})"
                return feature, entry, None
            entry["section_loops"].append(sl)
    if feature["type"] == "helix":
        try:
            check_helix_profile(feature, loops)
        except FeatureError as exc:
            entry["error"] = str(exc)
            return feature, entry, None
    return feature, entry, loops
