"""Profile sketches: a PROFILE dict drawn as a Sketcher::SketchObject a designer can edit.

A ``circle`` primitive becomes one circle with a ``Radius`` constraint and a fixed centre
(``CenterX``/``CenterY`` distances from the sketch origin, or coincidence with an axis when a
coordinate is zero). A ``polygon`` primitive becomes lines and arcs joined by ``Coincident``
constraints (``Tangent`` where a line runs smoothly into an arc, as in a slot),
``Horizontal``/``Vertical`` lines where they are, ``Parallel`` / ``Perpendicular`` between
turned lines that are (in polygons without arcs), one ``Radius<k>`` per distinct arc radius
(``Radius`` when there is one) with ``Equal`` for the other arcs of that radius (a rounded
rectangle's four corners change together); a ``rectangle`` gets ``Width`` and ``Height``
distance constraints (and perpendicular sides when it is turned in its plane), so it is fully
constrained. With ``complete`` the vertices are placed by coordinates from the origin, the
horizontal and vertical sides' positions first: a corner radius changed then stays inside the
outline. Anything else is one B-spline: the engine's poles/knots/multiplicities when they fit
the profile's points, otherwise a cubic interpolation of ``points2d``.

Named constraints are the redesign handles: ``sketch.setDatum("Radius", 12.0)`` then
``doc.recompute()`` changes the solid built on the sketch.

Constraints are added one at a time and each is kept only if the sketch still solves without
moving away from the measured profile: a constraint made redundant by the others (the second
horizontal side of a slot with equal radii) or contradicting noisy data is left out, never the
geometry. The dynamic property ``PcsProfile`` records what was drawn.

Several closed loops can share one sketch (a plate's outline with its holes, for one Pad):
:func:`add_loop` draws a loop after the geometry already in the sketch (its constraints refer
to the new geometry by the index offset) and gives its dimensions unique names (``Radius``,
``Radius_2``, ...); a circle of the same radius as an earlier one gets ``Equal`` instead of a
second radius (one value for equal holes). With ``complete=True`` lines get lengths and
the remaining free vertices coordinates, each kept only if it is neither redundant nor
conflicting, so the sketch becomes fully constrained where the geometry allows;
:func:`sketch_status` reports it.
"""

from __future__ import annotations

import math

import FreeCAD
import numpy as np
import Part
import Sketcher

from freecad_pcs.cad import geometry
from freecad_pcs.cad.geometry import vec

#: Largest gap between consecutive polygon segments accepted, as a fraction of profile size.
CHAIN_TOLERANCE = 0.05

#: Largest move of a vertex by the solver accepted, as a fraction of profile size.
SOLVER_TOLERANCE = 0.01

_Z = FreeCAD.Vector(0, 0, 1)

#: A loop without primitive of at most this many points gets joins, lengths and coordinates;
#: a longer one is drawn as lines each fixed by a ``Block`` constraint (rigid, one solve).
#: Lines, not a B-spline: measured on the counter mesh's 200-400 point loops, an interpolating
#: or approximating B-spline left the loop (area off up to 6x) and each Pad took > 30 s to fuse.
POLYLINE_MAX_POINTS = 40

#: A sketch with more geometry than this gets its joins only (coincident / tangent, in batches),
#: no dimensions or completion: every solve costs the whole sketch, and a designer would not
#: dimension a ring of 60 polyline holes one by one either.
MAX_DIMENSIONED_GEOMETRY = 120

#: Most solver runs one sketch may spend on trying dimensions and completion constraints (each
#: run costs the whole sketch); past it the rest are left out, the joins are always tried.
MAX_SOLVES_PER_SKETCH = 300

_SOLVES: dict = {}


def reset_budget(sk) -> None:
    """A new sketch starts with a full solver budget (names are reused after deletions)."""
    _SOLVES.pop((sk.Document.Name if sk.Document else "", sk.Name), None)


def _spend(sk) -> bool:
    """Count one solver run against ``sk``'s budget; False once it is used up."""
    key = (sk.Document.Name if sk.Document else "", sk.Name)
    left = _SOLVES.get(key, MAX_SOLVES_PER_SKETCH)
    _SOLVES[key] = left - 1
    if len(_SOLVES) > 2000:
        _SOLVES.clear()
    return left > 0

#: Positions of geometry indices in the arguments of each constraint kind (for offsets).
_GEO_ARGS = {
    "Coincident": (0, 2), "Tangent": (0, 2), "PointOnObject": (0, 2),
    "DistanceX": (0, 2), "DistanceY": (0, 2),
    "Horizontal": (0,), "Vertical": (0,), "Radius": (0,), "Diameter": (0,), "Block": (0,),
    "Perpendicular": (0, 1), "Parallel": (0, 1), "Equal": (0, 1),
    "Symmetric": (0, 2, 4),
}


def make_profile_sketch(doc, profile: dict, name: str = "Profile", constrain: bool = True,
                        complete: bool = True):
    """Create a sketch of a PROFILE on its plane; return the SketchObject.

    Parameters
    ----------
    doc : FreeCAD document
    profile : dict
        ``plane``, ``closed``, ``points2d``, ``bspline``, ``primitive`` (``docs/result-schema.md``).
    name : str
        Object name (FreeCAD makes it unique) and label.
    constrain : bool
        Add constraints and dimensions to primitives (True) or draw bare geometry.
    complete : bool
        Also add lengths and vertex coordinates until the sketch is fully constrained where
        the solver accepts them (see :func:`add_loop`).

    Raises
    ------
    ValueError
        The profile has no plane, or neither a usable primitive nor B-spline nor points.
    """
    if not isinstance(profile, dict) or not profile.get("plane"):
        raise ValueError("profile has no plane")
    placement = geometry.plane_placement(profile["plane"])
    sk = doc.addObject("Sketcher::SketchObject", name)
    reset_budget(sk)
    try:
        sk.Label = name
        sk.Placement = placement
        drawn = fill_sketch(sk, profile, constrain, complete)
        sk.addProperty("App::PropertyString", "PcsProfile", "PCS",
                       "What the profile was drawn as (freecad-pcs)")
        sk.PcsProfile = drawn
        sk.setEditorMode("PcsProfile", 1)
    except BaseException:
        doc.removeObject(sk.Name)
        raise
    return sk


def fill_sketch(sk, profile: dict, constrain: bool = True, complete: bool = False) -> str:
    """Draw ``profile`` into a sketch (after any geometry already there); return what was drawn.

    One of ``"circle"``, ``"rectangle"``, ``"slot"``, ``"polygon"``, ``"bspline"``
    (poles used) or ``"bspline-interpolated"``; ``"+free"`` is appended when the solver
    rejected the dimensions and only coincidences were kept.
    """
    prim = profile.get("primitive") or {}
    closed = bool(profile.get("closed", True))
    size = geometry.profile_size(profile)
    kind = prim.get("type")
    if kind in ("circle", "polygon"):
        try:
            plan = _circle_plan(prim) if kind == "circle" else _polygon_plan(prim, closed, size)
        except (ValueError, KeyError, TypeError, IndexError) as exc:
            FreeCAD.Console.PrintWarning(
                f"{sk.Label}: {kind} primitive unusable ({exc}); drawing a B-spline\n")
        else:
            return _draw(sk, plan, size, constrain, complete)
    curve, how = geometry.profile_bspline(profile)
    geo = sk.addGeometry(curve, False)
    if constrain and complete:
        _try(sk, (None, "Block", geo), _endpoints(sk), size)
    return "bspline" if how == "poles" else "bspline-interpolated"


def add_loop(sk, loop: dict, constrain: bool = True, complete: bool = True,
             circles: list | None = None) -> str:
    """Draw one closed LOOP of a MODEL feature into ``sk``, after its existing geometry.

    Parameters
    ----------
    sk : Sketcher::SketchObject
    loop : dict
        ``points2d`` ((n, 2) closed polyline, no repeated end point) and ``primitive``
        (PRIMITIVE dict or None), in the sketch's 2D frame.
    constrain, complete : bool
        As in :func:`make_profile_sketch`.
    circles : list or None
        ``(geometry index, radius)`` of the circles drawn so far into this sketch; a circle of
        the same radius (within 1e-9 relative) is made ``Equal`` to the first of them instead
        of getting its own radius. The new circle is appended.

    Returns
    -------
    str
        What was drawn: as :func:`fill_sketch`, or ``"polyline"`` (lines through the points).
    """
    pts = loop.get("points2d") or []
    prim = loop.get("primitive") or None
    profile = {"closed": True, "points2d": pts, "primitive": prim, "bspline": None}
    size = geometry.profile_size(profile)
    if loop.get("smooth") and prim is None and len(pts) >= 3:
        # one closed B-spline through the points (a loft's section: its points correspond
        # to the next section's, from the same start); "corner": the start is a sharp corner
        # (an airfoil's tail), so the curve starts and ends there, not smooth through it (a
        # periodic one rings about the corner, and the loft between such sections waved by
        # 3 mm on a 120 mm wing)
        if loop["smooth"] != "corner":
            return fill_sketch(sk, profile, constrain, complete)
        p = geometry.dedupe(geometry.as_array(pts, 2), closed=True)
        curve = geometry.interpolate_bspline(np.vstack([p, p[:1]]), closed=False)
        geo = sk.addGeometry(curve, False)
        if constrain and complete:
            _try(sk, (None, "Block", geo), _endpoints(sk), size)
        return "bspline-interpolated"
    if prim is None or prim.get("type") not in ("circle", "polygon"):
        p = geometry.dedupe(geometry.as_array(pts, 2), closed=True) if len(pts) else []
        if 3 <= len(p) <= POLYLINE_MAX_POINTS:
            return _draw(sk, _polyline_plan(p, size), size, constrain, complete)
        if len(p) >= 3:
            return _draw_long_polyline(sk, p, constrain, complete)
        return fill_sketch(sk, {**profile, "primitive": None}, constrain, complete)
    if prim.get("type") == "circle" and circles is not None:
        try:
            plan = _circle_plan(prim)
        except (ValueError, KeyError, TypeError) as exc:
            FreeCAD.Console.PrintWarning(
                f"{sk.Label}: circle primitive unusable ({exc}); drawing a B-spline\n")
            return fill_sketch(sk, {**profile, "primitive": None}, constrain, complete)
        r = float(prim["radius"])
        same = [g for g, r0 in circles if abs(r0 - r) <= 1e-9 * max(r0, r)]
        if same:
            plan.equal_to = same[0]
        circles.append((len(sk.Geometry), r))
        return _draw(sk, plan, size, constrain, complete)
    n_geo = len(sk.Geometry)
    drawn = fill_sketch(sk, profile, constrain, complete)
    if drawn.endswith("+free") and len(pts) >= 3:
        # the solver would not join the primitive's segments: its wire would stay open
        for k in reversed(range(n_geo, len(sk.Geometry))):
            sk.delGeometry(k)
        sk.solve()
        return add_loop(sk, {"points2d": pts, "primitive": None}, constrain, complete)
    return drawn


def add_loops(sk, loops: list, constrain: bool = True, complete: bool = True) -> list:
    """Draw several closed LOOPs into ``sk`` (:func:`add_loop` each); return what each became.

    Each loop after the first is constrained alone in a scratch sketch, as :func:`add_loop`
    does; here its constraints are carried over without solving the whole sketch after each
    loop, and the sketch is solved once at the end (the loops share no constraint but
    ``Equal`` radii, so the whole solves iff the loops do). A solve after every loop cost the
    whole, growing sketch each time: 2.9 of 4.1 s for the octagonal pocket's 14 loops. If the
    one solve fails or moves a point (more than :data:`SOLVER_TOLERANCE` of a loop's size),
    the loops are drawn again one at a time, each checked, as before.
    """
    key = id(sk)
    _SOLVED.pop(key, None)  # an earlier sketch's, whose id this one may have
    if len(loops) < 2 or not constrain:
        circles: list = []
        return [add_loop(sk, lp, constrain, complete, circles) for lp in loops]
    n_geo, n_con = len(sk.Geometry), len(sk.Constraints)
    _DEFERRED[key] = []
    try:
        circles = []
        drawn = [add_loop(sk, lp, constrain, complete, circles) for lp in loops]
        checks = _DEFERRED[key]
    finally:
        _DEFERRED.pop(key, None)
    if not checks:
        return drawn
    before = _endpoints(sk)
    if sk.solve() == 0:
        after = _endpoints(sk)
        if after.shape == before.shape:
            moved = np.abs(after - before).max(axis=1) if len(before) else np.zeros(0)
            ok = all(float(moved[a:b].max(initial=0.0)) <= tol for a, b, tol in checks)
            if ok:
                _SOLVED[id(sk)] = _counts(sk)
                return drawn
    FreeCAD.Console.PrintLog(f"{sk.Label}: the loops did not solve together; "
                             "drawing them one at a time\n")
    _truncate(sk, n_geo, n_con)
    circles = []
    return [add_loop(sk, lp, constrain, complete, circles) for lp in loops]


def _truncate(sk, n_geo: int, n_con: int) -> None:
    """Delete the constraints from ``n_con`` on and the geometry from ``n_geo`` on; solve."""
    for k in reversed(range(n_con, len(sk.Constraints))):
        sk.delConstraint(k)
    for k in reversed(range(n_geo, len(sk.Geometry))):
        sk.delGeometry(k)
    sk.solve()


#: Sketches whose loops are being carried over without a solve each (:func:`add_loops`):
#: id -> [(first endpoint row, end row, tolerance) of each carried-over loop].
_DEFERRED: dict = {}

#: Sketches :func:`add_loops` has just solved (code 0): id -> their (geometry, constraint)
#: counts then; :func:`settled_status` takes that solve instead of solving again.
_SOLVED: dict = {}


def _counts(sk) -> tuple:
    return (len(sk.Geometry), len(sk.Constraints))


def _draw_long_polyline(sk, p: np.ndarray, constrain: bool, complete: bool) -> str:
    """Lines through the closed polyline ``p`` ((n, 2)); ``Block`` each (or join them)."""
    n = len(p)
    first = len(sk.Geometry)
    sk.addGeometry([Part.LineSegment(vec(p[i]), vec(p[(i + 1) % n])) for i in range(n)], False)
    if not constrain:
        return "polyline"
    n_before = len(sk.Constraints)
    if complete:  # blocked lines: their shared ends need no coincidence (it would be redundant)
        cons = [Sketcher.Constraint("Block", first + i) for i in range(n)]
    else:
        cons = [Sketcher.Constraint("Coincident", first + i, 2, first + (i + 1) % n, 1)
                for i in range(n)]
    sk.addConstraint(cons)
    if sk.solve() != 0:
        FreeCAD.Console.PrintWarning(
            f"{sk.Label}: the solver rejected the constraints of a {n}-line polyline; "
            "keeping it unconstrained\n")
        for i in reversed(range(n_before, len(sk.Constraints))):
            sk.delConstraint(i)
        sk.solve()
        return "polyline+free"
    return "polyline"


def settle_redundant(sk) -> int:
    """Remove the constraints the solver now finds redundant, until it solves; return how many.

    The last safety net for a sketch that says -2 after it was built (a constraint accepted
    as independent, whose redundancy test sits on the solver's tolerance). The solver names
    the later constraints in order, so completion coordinates go before dimensions.
    """
    return _settle(sk, int(sk.solve()))[1]


def _settle(sk, code: int) -> tuple[int, int]:
    """From a solve that said ``code``: while it says -2 (redundant), let the solver remove
    the redundant constraints and solve again. Returns ``(last code, constraints removed)``."""
    removed = 0
    for _ in range(MAX_REDUNDANCY_ROUNDS):
        if code != -2:
            break
        n = len(sk.Constraints)
        sk.autoRemoveRedundants(True)
        if len(sk.Constraints) == n:
            break
        removed += n - len(sk.Constraints)
        code = int(sk.solve())
    return code, removed


def settled_status(sk) -> dict:
    """:func:`settle_redundant` then :func:`sketch_status`, with one solve where they took
    two or three: the solve that ended :func:`add_loops` counts when the sketch has not changed
    since (a whole sketch of 14 loops solves in about 0.18 s)."""
    code = 0 if _SOLVED.pop(id(sk), None) == _counts(sk) else int(sk.solve())
    code, _ = _settle(sk, code)
    return _status(sk, code)


def sketch_status(sk) -> dict:
    """Return ``{"solve": code, "fully_constrained": bool or None}`` of a sketch.

    ``solve`` is :meth:`solve`'s code (0: solved; -2 redundant, -3 conflicting, -4
    over-constrained); ``fully_constrained`` is the sketch's ``FullyConstrained`` flag, which
    ``solve()`` updates on FreeCAD 0.20.2 and 1.0 (None where the property does not exist).
    """
    return _status(sk, int(sk.solve()))


def _status(sk, code: int) -> dict:
    flag = getattr(sk, "FullyConstrained", None)
    return {"solve": code, "fully_constrained": None if flag is None else bool(flag)}


# -- plans: geometry plus the constraints that describe it ----------------------------------


class _Plan:
    """Geometry to add and constraints in two levels: joins (always) and dimensions."""

    def __init__(self, name):
        self.name = name
        self.geometry = []  # Part geometries, sketch coordinates
        self.ends = []  # (start_pos, end_pos) of each geometry in the segment's direction
        self.points = []  # (start (2,), end (2,)) of each segment, for the chaining
        self.joins = []  # Sketcher.Constraint factories: (kind, args...)
        self.dims = []  # (name or None, kind, args...)
        self.fixed = None  # (geo, pos, (u, v)) point fixed to the origin by distances
        self.equal_to = None  # absolute index of a circle whose radius this circle shares

    def shift(self, offset: int) -> None:
        """Make the plan's geometry indices absolute: add ``offset`` to every index >= 0."""
        if not offset:
            return
        self.joins = [tuple(_shifted(c, offset) if c is not None else None for c in pair)
                      for pair in self.joins]
        self.dims = [(d[0], *_shifted(d[1:], offset)) for d in self.dims]
        if self.fixed is not None:
            self.fixed = (self.fixed[0] + offset, *self.fixed[1:])


def _shifted(constraint: tuple, offset: int) -> tuple:
    """``(kind, args...)`` with the geometry indices (>= 0) of ``args`` moved by ``offset``."""
    kind, args = constraint[0], list(constraint[1:])
    for k in _GEO_ARGS.get(kind, (0,)):
        if k < len(args) and isinstance(args[k], int) and args[k] >= 0:
            args[k] += offset
    if kind == "Distance" and len(args) == 5 and args[2] >= 0:  # point-to-point distance
        args[2] += offset
    return (kind, *args)


def _circle_plan(prim: dict) -> _Plan:
    c = [float(x) for x in prim["center2d"]]
    r = float(prim["radius"])
    if not (r > 0 and math.isfinite(r)):
        raise ValueError(f"circle radius must be > 0, got {r}")
    plan = _Plan("circle")
    plan.geometry.append(Part.Circle(vec(c), _Z, r))
    plan.ends.append((3, 3))
    plan.dims.append(("Radius", "Radius", 0, r))
    plan.fixed = (0, 3, c)
    return plan


def _polygon_plan(prim: dict, closed: bool, size: float) -> _Plan:
    segs = prim.get("segments") or []
    if not segs:
        raise ValueError("polygon has no segments")
    plan = _Plan(str(prim.get("name") or "polygon"))
    lines, arcs = [], []
    for i, s in enumerate(segs):
        start = np.asarray(s["start"], dtype=np.float64).reshape(2)
        end = np.asarray(s["end"], dtype=np.float64).reshape(2)
        if s.get("type") == "line":
            if np.linalg.norm(end - start) <= 1e-9 * size:
                raise ValueError(f"segment {i} is a zero-length line")
            plan.geometry.append(Part.LineSegment(vec(start), vec(end)))
            plan.ends.append((1, 2))
            d = end - start
            length = float(np.linalg.norm(d))
            if abs(d[1]) <= geometry.AXIS_TOLERANCE * length:
                plan.dims.append((None, "Horizontal", i))
            elif abs(d[0]) <= geometry.AXIS_TOLERANCE * length:
                plan.dims.append((None, "Vertical", i))
            lines.append((i, length, d / length))
        elif s.get("type") == "arc":
            center = np.asarray(s["center"], dtype=np.float64).reshape(2)
            r = float(s.get("radius") or np.linalg.norm(start - center))
            if not r > 0:
                raise ValueError(f"segment {i}: arc radius must be > 0, got {r}")
            a0, a1, rev = geometry.arc_angles(center, start, end, bool(s.get("ccw", True)))
            plan.geometry.append(Part.ArcOfCircle(Part.Circle(vec(center), _Z, r), a0, a1))
            plan.ends.append((2, 1) if rev else (1, 2))
            arcs.append((i, r))
        else:
            raise ValueError(f"segment {i}: unknown type {s.get('type')!r}")
        plan.points.append((start, end))
    count = len(segs)
    pairs = [(i, i + 1) for i in range(count - 1)]
    if closed and count > 1:
        pairs.append((count - 1, 0))
    for i, j in pairs:
        gap = float(np.linalg.norm(plan.points[i][1] - plan.points[j][0]))
        if gap > CHAIN_TOLERANCE * size:
            raise ValueError(f"segments {i} and {j} do not meet (gap {gap:.4g})")
        join = (i, plan.ends[i][1], j, plan.ends[j][0])
        smooth = "arc" in (segs[i].get("type"), segs[j].get("type")) and _tangent_join(
            segs[i], segs[j])
        plan.joins.append((("Tangent",) + join if smooth else None, ("Coincident",) + join))
    plan.dims += _arc_dims(arcs)
    if plan.name == "rectangle" and len(lines) == 4 and count == 4:
        _rectangle_dims(plan, prim, lines)
    elif not arcs:
        # only where no arc is tangent to the lines: there the tangencies and the arcs'
        # centres already set the lines' directions, and a Parallel on top was found
        # redundant in 1 of 4 runs (the tray's chamfers: its rank test sits on the tolerance)
        plan.dims += _line_relations(lines, pairs, segs)
    _symmetries(plan, size)
    plan.fixed = (0, plan.ends[0][0], [float(x) for x in plan.points[0][0]])
    return plan


#: Radii (or lengths) within this relative difference are one value (design intent has
#: already made equal values equal; this only absorbs rounding).
EQUAL_TOLERANCE = 1e-9


def _arc_dims(arcs: list) -> list:
    """One ``Radius`` per distinct radius, ``Equal`` for the arcs that share it.

    A rounded rectangle's four corners get one ``Radius`` and three ``Equal``: the designer
    changes them together, as they were drawn. Names: ``Radius`` when there is one value,
    else ``Radius1``, ``Radius2``, ... in the order the values first occur.
    """
    groups: list = []  # [(first arc index, radius)]
    out = []
    values = []
    for i, r in arcs:
        for first, r0 in groups:
            if abs(r - r0) <= EQUAL_TOLERANCE * max(r, r0):
                out.append((None, "Equal", first, i))
                break
        else:
            groups.append((i, r))
            values.append((i, r))
    named = [("Radius" if len(values) == 1 else f"Radius{k + 1}", "Radius", i, r)
             for k, (i, r) in enumerate(values)]
    return named + out


def _line_relations(lines: list, pairs: list, segs: list) -> list:
    """``Parallel`` between lines of one direction, ``Perpendicular`` at square corners.

    Only for lines that are neither horizontal nor vertical (those have their own
    constraint, which implies these): a hexagon turned in its plane keeps its opposite sides
    parallel, an L-bracket turned by 30 degrees its square corners.
    """
    tol = geometry.AXIS_TOLERANCE
    skew = [(i, u) for i, _, u in lines if abs(u[0]) > tol and abs(u[1]) > tol]
    out = []
    taken = set()
    for a in range(len(skew)):
        i, u = skew[a]
        if i in taken:
            continue
        for b in range(a + 1, len(skew)):
            j, w = skew[b]
            if j not in taken and abs(u[0] * w[1] - u[1] * w[0]) <= tol:
                out.append((None, "Parallel", i, j))
                taken.add(j)
    direction = {i: u for i, _, u in lines}
    for i, j in pairs:
        if i in direction and j in direction and (i in dict(skew) or j in dict(skew)):
            u, w = direction[i], direction[j]
            if abs(float(u @ w)) <= tol:
                out.append((None, "Perpendicular", i, j))
    return out


def _polyline_plan(points: np.ndarray, size: float) -> _Plan:
    """Lines through the closed polyline ``points`` ((n, 2), n >= 3), joined end to start."""
    n = len(points)
    segs = [{"type": "line", "start": points[i], "end": points[(i + 1) % n]} for i in range(n)]
    plan = _polygon_plan({"segments": segs, "name": "polyline"}, True, size)
    return plan


def _direction(seg: dict, at_end: bool) -> np.ndarray:
    """Unit direction of travel of a segment at its start or end point."""
    start = np.asarray(seg["start"], dtype=np.float64)
    end = np.asarray(seg["end"], dtype=np.float64)
    if seg.get("type") == "line":
        d = end - start
    else:
        rho = (end if at_end else start) - np.asarray(seg["center"], dtype=np.float64)
        d = np.array([-rho[1], rho[0]]) * (1.0 if seg.get("ccw", True) else -1.0)
    return d / max(float(np.linalg.norm(d)), 1e-300)


def _tangent_join(a: dict, b: dict, max_degrees: float = 1.0) -> bool:
    """True if segment ``a`` runs into ``b`` without a corner (G1 within ``max_degrees``)."""
    da, db = _direction(a, True), _direction(b, False)
    return float(da @ db) > math.cos(math.radians(max_degrees))


def _rectangle_dims(plan: _Plan, prim: dict, lines) -> None:
    axis_aligned = sum(1 for d in plan.dims if d[1] in ("Horizontal", "Vertical")) == 4
    if not axis_aligned:
        plan.dims = [d for d in plan.dims if d[1] not in ("Horizontal", "Vertical")]
        plan.dims += [(None, "Perpendicular", k, k + 1) for k in range(3)]
    (i0, l0, _), (i1, l1, _) = lines[0], lines[1]
    width, height = prim.get("width"), prim.get("height")
    names = ("Width", "Height")
    if isinstance(width, (int, float)) and isinstance(height, (int, float)):
        if abs(l0 - float(height)) < abs(l0 - float(width)):
            names = ("Height", "Width")
        wanted = {"Width": float(width), "Height": float(height)}
        v0, v1 = wanted[names[0]], wanted[names[1]]
        if abs(v0 - l0) > 0.05 * l0 or abs(v1 - l1) > 0.05 * l1:
            v0, v1 = l0, l1  # the stated sizes do not fit the drawn sides: keep the drawing
    else:
        v0, v1 = l0, l1
    plan.dims.append((names[0], "Distance", i0, v0))
    plan.dims.append((names[1], "Distance", i1, v1))


# -- drawing --------------------------------------------------------------------------------


def _fixed_point_constraints(geo: int, pos: int, point, size: float) -> list:
    u, v = (float(x) for x in point)
    eps = 1e-9 * size
    if abs(u) <= eps and abs(v) <= eps:
        return [(None, "Coincident", geo, pos, -1, 1)]
    out = []
    for axis_name, value, axis_geo, label in (("DistanceX", u, -2, "X"), ("DistanceY", v, -1,
                                                                           "Y")):
        if abs(value) <= eps:
            out.append((None, "PointOnObject", geo, pos, axis_geo))
        elif value > 0:
            out.append((label, axis_name, -1, 1, geo, pos, value))
        else:  # a positive distance from the point to the origin
            out.append((label, axis_name, geo, pos, -1, 1, -value))
    return out


def _endpoints(sk) -> np.ndarray:
    pts = []
    for g in sk.Geometry:
        if hasattr(g, "StartPoint"):
            pts += [g.StartPoint, g.EndPoint]
        if hasattr(g, "Center"):
            pts.append(g.Center)
    return np.array([(p.x, p.y) for p in pts], dtype=np.float64).reshape(-1, 2)


def _try(sk, entry, before, size, record: list | None = None) -> bool:
    """Add one constraint; keep it if the sketch still solves without moving. Return kept.

    A kept ``entry`` is appended to ``record`` when given.
    """
    name, kind, args = entry[0], entry[1], entry[2:]
    index = sk.addConstraint(Sketcher.Constraint(kind, *args))
    status = sk.solve()
    if status == 0 and _shift(sk, before) <= SOLVER_TOLERANCE * size:
        if name:
            sk.renameConstraint(index, _unique_name(sk, name))
        if record is not None:
            record.append(entry)
        return True
    sk.delConstraint(index)
    sk.solve()
    return False


def try_constraint(sk, name, kind, *args, size: float) -> bool:
    """Add one constraint (named ``name`` if given) and keep it only if the sketch still
    solves without moving (:func:`_try`); True when kept."""
    return _try(sk, (name, kind, *args), _endpoints(sk), size)


def _try_batch(sk, entries, before, size, record: list | None = None) -> bool:
    """All of ``entries`` or none: True when they were kept together (then recorded)."""
    if len(entries) == 1:
        return _try(sk, entries[0], before, size, record)
    first = len(sk.Constraints)
    made = sk.addConstraint([Sketcher.Constraint(e[1], *e[2:]) for e in entries])
    indices = list(made) if isinstance(made, (list, tuple)) else list(
        range(first, len(sk.Constraints)))
    if sk.solve() == 0 and _shift(sk, before) <= SOLVER_TOLERANCE * size:
        if record is not None:
            record.extend(entries)
        return True
    for index in sorted(indices, reverse=True):
        sk.delConstraint(index)
    sk.solve()
    return False


def _try_many(sk, entries, before, size, record: list | None = None,
              solved: bool = False) -> list:
    """Add constraints together; keep them when the sketch still solves without moving,
    else split the batch in halves and try each (a few solves for a whole loop, instead of one
    per constraint). Return the entries left out.

    ``solved``: the sketch has been solved since its geometry was last added, so its
    ``FullyConstrained`` flag describes it (the flag changes only when it is solved: a sketch
    solved empty says True, and stays so while geometry is added).
    """
    if not entries:
        return []
    if not _spend(sk) or (solved and _fully_constrained(sk)):
        # a fully constrained sketch takes no further independent constraint: each would be
        # refused as redundant or conflicting (the octagonal pocket's loops, their junctions
        # fixed by half the completion coordinates, bisected the other half: 19 solves a loop)
        return list(entries)
    entries = _at_current_points(sk, entries, SOLVER_TOLERANCE * size)
    if len(entries) == 1:
        return [] if _try(sk, entries[0], before, size, record) else list(entries)
    first = len(sk.Constraints)
    made = sk.addConstraint([Sketcher.Constraint(e[1], *e[2:]) for e in entries])
    indices = list(made) if isinstance(made, (list, tuple)) else list(
        range(first, len(sk.Constraints)))
    status = sk.solve()
    if status == 0 and _shift(sk, before) <= SOLVER_TOLERANCE * size:
        for index, e in zip(indices, entries):
            if e[0]:
                sk.renameConstraint(index, _unique_name(sk, e[0]))
        if record is not None:
            record.extend(entries)
        return []
    if status in (-2, -4) and indices == list(range(first, first + len(entries))):
        kept = _drop_redundant(sk, first, len(entries))
        if kept is not None:
            if _shift(sk, before) <= SOLVER_TOLERANCE * size:
                for index, k in enumerate(kept, start=first):
                    if entries[k][0]:
                        sk.renameConstraint(index, _unique_name(sk, entries[k][0]))
                if record is not None:
                    record.extend(entries[k] for k in kept)
                left = set(kept)
                return [e for k, e in enumerate(entries) if k not in left]
        indices = list(range(first, len(sk.Constraints)))
    for index in sorted(indices, reverse=True):
        sk.delConstraint(index)
    sk.solve()
    half = len(entries) // 2  # solved just above: the halves may trust the flag
    return (_try_many(sk, entries[:half], before, size, record, True)
            + _try_many(sk, entries[half:], before, size, record, True))


def _fully_constrained(sk) -> bool:
    """The sketch's ``FullyConstrained`` flag, which its last :meth:`solve` set; False where
    the flag does not exist. Trusted only where no geometry came since (``solved``)."""
    return bool(getattr(sk, "FullyConstrained", False))


def _at_current_points(sk, entries, tol: float) -> list:
    """Coordinates from the origin (``DistanceX`` / ``DistanceY`` to the root point) set to
    where the solver has put their point, when that is within ``tol`` of the planned value.

    The plan's coordinates are the measured junctions; joins and dimensions move them a
    little. A coordinate the others already imply is then *redundant* at its current value
    but *conflicting* at the measured one, and only redundancy is cheap to sort out
    (:func:`_drop_redundant`).
    """
    out = []
    for e in entries:
        kind, args = e[1], e[2:]
        if kind in ("DistanceX", "DistanceY") and len(args) == 5:
            k = 0 if kind == "DistanceX" else 1
            try:
                if args[0] == -1 and args[1] == 1:
                    value = float(sk.getPoint(args[2], args[3])[k])
                elif args[2] == -1 and args[3] == 1:
                    value = -float(sk.getPoint(args[0], args[1])[k])
                else:
                    value = None
            except (ValueError, IndexError, RuntimeError):
                value = None
            if value is not None and value > 0 and abs(value - args[4]) <= tol:
                e = (e[0], kind, *args[:4], value)
        out.append(e)
    return out


#: Most rounds of :func:`_drop_redundant` (each is one solve; two were enough in every case seen).
MAX_REDUNDANCY_ROUNDS = 8


def _signature(c) -> tuple:
    return (c.Type, c.First, c.FirstPos, c.Second, c.SecondPos, c.Third, c.ThirdPos,
            round(float(c.Value), 12), c.Name)


def _drop_redundant(sk, first: int, count: int) -> list | None:
    """Let the solver remove the redundant ones among the last ``count`` constraints.

    Called after ``sk.solve()`` said -2 (redundant) for the batch at ``first``. The solver
    names redundant constraints, the later ones in order, so the batch's order is its
    priority (dimensions before completion coordinates); ``autoRemoveRedundants`` deletes
    them and the next solve may name more, until the sketch solves. This replaces bisection
    (about two solves per redundant candidate: measured 1,638 solves, 12.8 s, for the
    octagonal pocket's 14 loops) with a few solves per batch.

    Returns
    -------
    list of int or None
        Positions (into the batch) of the constraints left in ``sk``, in order; None when the
        solver removed a constraint from before the batch or does not settle: then ``sk``
        holds the earlier constraints as they were and whatever of the batch is left, and the
        caller deletes the batch's remainder (from ``first`` on).
    """
    saved = sk.Constraints
    before = [_signature(c) for c in saved]
    status = -2
    head = before[:first]
    for _ in range(MAX_REDUNDANCY_ROUNDS):
        sk.autoRemoveRedundants(True)
        now = [_signature(c) for c in sk.Constraints]
        if now[:first] != head:
            # an earlier constraint went (not seen so far): put the earlier ones back as
            # they were, without the batch
            FreeCAD.Console.PrintLog(f"{sk.Label}: the solver dropped an earlier "
                                     "constraint; trying the batch by halves\n")
            for index in reversed(range(len(now))):
                sk.delConstraint(index)
            if first:
                sk.addConstraint(saved[:first])
            return None
        status = sk.solve()
        if status != -2:
            break
    if status != 0:
        return None
    # the batch's survivors, a subsequence of the batch
    kept, k = [], 0
    for sig in now[first:]:
        while k < count and before[first + k] != sig:
            k += 1
        if k == count:
            return None
        kept.append(k)
        k += 1
    return kept


def _unique_name(sk, name: str) -> str:
    """``name``, or ``name_2``, ``name_3``... if the sketch already has a constraint so named."""
    taken = {c.Name for c in sk.Constraints}
    if name not in taken:
        return name
    k = 2
    while f"{name}_{k}" in taken:
        k += 1
    return f"{name}_{k}"


def _shift(sk, before) -> float:
    after = _endpoints(sk)
    if after.shape != before.shape:
        return float("inf")
    return float(np.abs(after - before).max()) if len(before) else 0.0


def _draw(sk, plan: _Plan, size: float, constrain: bool, complete: bool = False) -> str:
    """Add the plan's geometry after what ``sk`` holds, with the constraints the solver accepts.

    The first loop of a sketch is constrained in place (:func:`_draw_here`). A further loop is
    constrained alone in a scratch sketch (every trial solve then sees only that loop, not the
    whole sketch: an 18-loop sketch took 78 s in place) and the kept constraints are added to
    ``sk`` in one go, shifted by the index offset; if ``sk`` then does not solve unmoved, the
    loop is constrained in place after all.
    """
    offset = len(sk.Geometry)
    doc = getattr(sk, "Document", None)
    if not constrain or offset == 0 or doc is None:
        return _draw_here(sk, plan, size, constrain, complete)
    equal_to, plan.equal_to = plan.equal_to, None
    record: list = []
    scratch = doc.addObject("Sketcher::SketchObject", "PcsScratch")
    scratch.Label = f"{sk.Label} (scratch)"
    reset_budget(scratch)
    try:
        drawn = _draw_here(scratch, plan, size, constrain, complete, record)
    finally:
        doc.removeObject(scratch.Name)
    entries = []
    for e in record:
        if equal_to is not None and e[1] == "Radius" and plan.name == "circle":
            entries.append((None, "Equal", equal_to, offset + e[2]))
        else:
            entries.append((e[0], *_shifted(e[1:], offset)))
    n_geo, n_con = len(sk.Geometry), len(sk.Constraints)
    rows = len(_endpoints(sk))
    for g in plan.geometry:
        sk.addGeometry(g, False)
    before = _endpoints(sk)
    if entries:
        sk.addConstraint([Sketcher.Constraint(e[1], *e[2:]) for e in entries])
        for k, e in enumerate(entries):
            if e[0]:
                sk.renameConstraint(n_con + k, _unique_name(sk, e[0]))
    deferred = _DEFERRED.get(id(sk))
    if deferred is not None:  # checked by add_loops with one solve of the whole sketch
        deferred.append((rows, len(before), SOLVER_TOLERANCE * size))
        return drawn
    if sk.solve() == 0 and _shift(sk, before) <= SOLVER_TOLERANCE * size:
        return drawn
    FreeCAD.Console.PrintLog(f"{sk.Label}: a loop's constraints did not carry over; "
                             "constraining it in place\n")
    _truncate(sk, n_geo, n_con)
    plan.equal_to = equal_to
    return _draw_here(sk, plan, size, constrain, complete)


def _draw_here(sk, plan: _Plan, size: float, constrain: bool, complete: bool = False,
               record: list | None = None) -> str:
    """Add the plan's geometry and, one by one, the constraints the solver accepts.

    The geometry goes after what the sketch already holds (the plan's indices are shifted).
    Joins first (tangent where the profile is smooth there, else coincident), then the
    dimensions and orientations, then the fixed point, then (``complete``) line lengths and
    vertex coordinates. A constraint that makes the sketch redundant, conflicting or moves it
    (more than :data:`SOLVER_TOLERANCE`) is dropped; a dropped join leaves the loop with its
    bare geometry (``"+free"``).
    """
    offset = len(sk.Geometry)
    plan.shift(offset)
    if plan.equal_to is not None:
        plan.dims = [(None, "Equal", plan.equal_to, d[2]) if d[1] == "Radius" else d
                     for d in plan.dims]
    for g in plan.geometry:
        sk.addGeometry(g, False)
    if not constrain:
        return plan.name
    n_before = len(sk.Constraints)
    before = _endpoints(sk)
    joined = True
    # all joins of the loop in one solve (the usual case), else one by one with fallbacks
    first = [(None, *(primary if primary is not None else fallback))
             for primary, fallback in plan.joins]
    if first and not _try_batch(sk, first, before, size, record):
        for primary, fallback in plan.joins:
            if primary is not None and _try(sk, (None, *primary), before, size, record):
                continue
            joined &= _try(sk, (None, *fallback), before, size, record)
    if not joined:
        FreeCAD.Console.PrintWarning(
            f"{sk.Label}: the solver rejected the joins of the {plan.name}; "
            "keeping its geometry unconstrained\n")
        for i in reversed(range(n_before, len(sk.Constraints))):
            sk.delConstraint(i)
        sk.solve()
        if record is not None:
            record.clear()
        return plan.name + "+free"
    fixed = []
    if plan.fixed is not None:
        geo, pos, point = plan.fixed
        prefix = "Center" if plan.name == "circle" else None
        fixed = [((prefix + f[0]) if prefix and f[0] else None, *f[1:])
                 for f in _fixed_point_constraints(geo, pos, point, size)]
    if len(sk.Geometry) > MAX_DIMENSIONED_GEOMETRY:
        return plan.name
    extra = _completion(plan, offset, size) if complete else []
    if extra and plan.name != "circle":
        # the completion fixes the first vertex too, in its order of preference (the sides'
        # positions first): fixing it here would pin a corner's tangent point instead
        fixed = []
    # the joins were solved with the loop's geometry in; without joins (a circle) the last
    # solve may be from before it was added
    solved = bool(plan.joins)
    dropped = _try_many(sk, plan.dims + fixed, before, size, record, solved)
    # the dimensions' batch ends in a solve unless the flag already said fully constrained
    _try_many(sk, extra, before, size, record, solved or bool(plan.dims + fixed))
    if dropped:
        FreeCAD.Console.PrintLog(
            f"{sk.Label}: {len(dropped)} redundant or conflicting constraints left out: "
            f"{', '.join(e[1] for e in dropped)}\n")
    return plan.name


def _completion(plan: _Plan, offset: int, size: float) -> list:
    """Candidate constraints that fix what the plan leaves free: the junction points.

    Each junction once (the end of a segment is the start of the next, already coincident),
    then arc centres: unnamed ``DistanceX``/``DistanceY`` from the sketch origin (or
    ``PointOnObject`` on an axis). A coordinate that a horizontal / vertical line's other end
    already fixes is left out, so few candidates are redundant (the solver check in
    :func:`_try_many` drops those, a few solves per loop); line lengths follow from the points.
    """
    out = []  # (priority, constraint)
    hv = {d[2]: d[1] for d in plan.dims if d[1] in ("Horizontal", "Vertical")}
    n = len(plan.points)
    for k, g in enumerate(plan.geometry):
        if k >= n:
            break
        start, _ = plan.points[k]
        pos0, _ = plan.ends[k]
        if pos0 in (1, 2):
            cons = _fixed_point_constraints(offset + k, pos0, start, size)
            prev = (k - 1) % n  # the segment ending at this point
            kind = hv.get(prev + offset)
            if kind == "Horizontal":  # its y follows from the previous junction's y
                cons = [c for c in cons if _coordinate(c) != "y"]
            elif kind == "Vertical":
                cons = [c for c in cons if _coordinate(c) != "x"]
            # first the positions of the horizontal / vertical lines through this point (a
            # designer places an outline's sides; a corner radius changed then stays inside
            # them), then arc centres, then the other coordinates
            lines_here = {hv.get(prev + offset), hv.get(k + offset)}
            for c in cons:
                axis = _coordinate(c)
                place = (axis == "y" and "Horizontal" in lines_here) or (
                    axis == "x" and "Vertical" in lines_here)
                out.append((0 if place else 2, c))
        if isinstance(g, Part.ArcOfCircle):
            c = g.Center
            out += [(1, e) for e in _fixed_point_constraints(offset + k, 3, (c.x, c.y), size)]
    out.sort(key=lambda pe: pe[0])
    return [(None, *e[1:]) for _, e in out]


#: Points whose mirror images differ by at most this fraction of the loop's size are
#: symmetric (design intent has snapped the values a designer typed; this absorbs rounding).
SYMMETRY_TOLERANCE = 1e-7


def _symmetries(plan: _Plan, size: float) -> None:
    """``Symmetric`` constraints (added to ``plan.dims``) for the plan's points that mirror
    each other about the sketch's V or H axis: the outline a designer centres on an axis (a
    trapezoid, a slot's or a polygon's outline) stays centred when a corner moves, and one
    constraint replaces two coordinates. Not for rectangles (their Width / Height and sides
    already say it) nor outlines with points mirrored only about the origin (below). A pair
    about an axis that are the two ends of one line perpendicular to it make that line's
    ``Horizontal`` / ``Vertical`` redundant: it goes, as the Sketcher drops it when a designer
    adds the symmetry. The solver drops what else is redundant.
    """
    pts = []
    n = len(plan.points)
    for k, g in enumerate(plan.geometry[:n]):
        pos0 = plan.ends[k][0]
        if pos0 in (1, 2):
            pts.append((k, pos0, np.asarray(plan.points[k][0], dtype=float)))
        if isinstance(g, Part.ArcOfCircle):
            pts.append((k, 3, np.array([g.Center.x, g.Center.y])))
    if len(pts) < 2:
        return
    xy = np.array([p[2] for p in pts])
    tol = SYMMETRY_TOLERANCE * size
    about_origin, about_axis = False, []
    for a in range(len(pts)):
        for b in range(a + 1, len(pts)):
            pa, pb = xy[a], xy[b]
            (ga, qa, _), (gb, qb, _) = pts[a], pts[b]
            # a pair on an axis, mirrored about the origin, mirrors about the other axis too:
            # that is how it counts (a trapezoid standing on the H axis is symmetric about V)
            if abs(pa[0] + pb[0]) <= tol and abs(pa[1] - pb[1]) <= tol and abs(pa[0]) > tol:
                about_axis.append(((None, "Symmetric", ga, qa, gb, qb, -2), "Horizontal"))
            elif abs(pa[1] + pb[1]) <= tol and abs(pa[0] - pb[0]) <= tol and abs(pa[1]) > tol:
                about_axis.append(((None, "Symmetric", ga, qa, gb, qb, -1), "Vertical"))
            elif np.abs(pa + pb).max() <= tol and np.abs(pa).max() > tol:
                about_origin = True
    if about_origin or plan.name == "rectangle":
        # about the origin (a centred rectangle's diagonals) the solver kept coordinates
        # beside the symmetries that then fought a changed Width: left to the coordinates
        return
    implied = set()
    for (_, _, ga, qa, gb, qb, _), kind in about_axis:
        if qa in (1, 2) and qb in (1, 2) and n > 1:
            # the starts of segments k and k + 1 are the two ends of segment k
            for k0, k1 in ((ga, gb), (gb, ga)):
                if (k0 + 1) % n == k1:
                    implied.add((kind, k0))
    plan.dims = [d for d in plan.dims if (d[1], d[2] if len(d) > 2 else None) not in implied]
    plan.dims += [e for e, _ in about_axis]


def _coordinate(c: tuple) -> str:
    """Which coordinate a :func:`_fixed_point_constraints` entry fixes: "x", "y" or "xy"."""
    kind = c[1]
    if kind == "DistanceX":
        return "x"
    if kind == "DistanceY":
        return "y"
    if kind == "PointOnObject":  # on the horizontal axis (-1): y = 0; on the vertical: x = 0
        return "y" if c[-1] == -1 else "x"
    return "xy"
