"""Realistic CAD parts made with FreeCAD's Part module, random dimensions from a seed (issue 9).

Ground truth for measuring ``reconstruct`` on parts the way CAD users hand them over: each part
is an exact solid built from round millimetre dimensions (plates with holes, slots and pockets,
blocks with bores and chamfered or filleted edges, bosses, stepped and grooved shafts, tapered
cups, hex nuts, flanges with bolt circles, L-brackets), exported as STL with FreeCAD's own
tessellation at coarse export settings, next to the exact solid (``.brep``) and its true
dimensions (``.json``).

``make_part(kind, seed)`` draws every dimension from ``numpy.random.RandomState(seed)``; the same
kind and seed give the same part on every run. ``info["dims"]`` holds the true round values,
``info["volume_analytic"]`` the volume computed from them by hand (``None`` where there is no
simple closed form), ``info["units"]`` is ``"mm"`` or ``"m"`` (``hex_nut_m`` is a nut modelled in
metres, 0.006 across flats, like the shared real part that was built as 8 separate solids).

All parts sit in the positive octant with a corner (prismatic parts) or their axis (turned
parts, along +z from z = 0) at the origin.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

import FreeCAD
import Part

V = FreeCAD.Vector
Z = V(0, 0, 1)

HOLE_DIAMETERS = (4, 5, 6, 8, 10, 12)
# Nominal metric nuts: (thread diameter, across flats, thickness), ISO 4032 rounded.
NUT_SIZES = ((5, 8, 4), (6, 10, 5), (8, 13, 6), (10, 16, 8), (12, 18, 10), (16, 24, 13))
WALL = 3.0  # minimal material between a hole and an edge or another hole (mm)


# -- helpers ---------------------------------------------------------------------------------


def _pick(rng, values):
    """One of ``values`` (a Python scalar, not a numpy one)."""
    return values[int(rng.randint(len(values)))]


def _step(rng, lo, hi, step=1):
    """A round value in ``[lo, hi]`` on a grid of ``step`` (a float)."""
    n = int(round((hi - lo) / step))
    return float(lo + step * int(rng.randint(n + 1)))


def _cyl(r, h, x=0.0, y=0.0, z=0.0, direction=Z):
    return Part.makeCylinder(r, h, V(x, y, z), direction)


def _solid(shape):
    """The single solid of ``shape`` (a cut's result may come wrapped in a compound)."""
    shape = shape.removeSplitter()
    solids = shape.Solids
    if len(solids) != 1:
        raise ValueError(f"part has {len(solids)} solids, expected 1")
    return solids[0]


def _cut(shape, tools):
    for tool in tools:
        shape = shape.cut(tool)
    return shape


def _fuse(shape, tools):
    for tool in tools:
        shape = shape.fuse(tool)
    return shape


def _place_holes(rng, n, diameters, box, taken=(), wall=WALL, grid=1.0, tries=400):
    """Up to ``n`` hole centres in the rectangle ``box`` without overlap.

    Parameters
    ----------
    rng : numpy.random.RandomState
    n : int
        Number of holes wanted.
    diameters : sequence of float
        Diameters to draw from.
    box : tuple (x0, y0, x1, y1)
        Rectangle of material; every hole keeps ``wall`` to its edges.
    taken : sequence of (x, y, r)
        Circles (or circles bounding other features) the holes keep ``wall`` away from.

    Returns
    -------
    list of (x, y, d)
        Centres on a ``grid`` mm grid and diameters; fewer than ``n`` if no room was found.
    """
    x0, y0, x1, y1 = box
    holes = []
    circles = list(taken)
    for _ in range(tries):
        if len(holes) == n:
            break
        d = float(_pick(rng, diameters))
        r = d / 2.0
        lo_x, hi_x = x0 + r + wall, x1 - r - wall
        lo_y, hi_y = y0 + r + wall, y1 - r - wall
        if lo_x > hi_x or lo_y > hi_y:
            continue
        x = _step(rng, math.ceil(lo_x / grid) * grid, math.floor(hi_x / grid) * grid, grid)
        y = _step(rng, math.ceil(lo_y / grid) * grid, math.floor(hi_y / grid) * grid, grid)
        if all(math.hypot(x - cx, y - cy) >= r + cr + wall for cx, cy, cr in circles):
            holes.append((x, y, d))
            circles.append((x, y, r))
    return holes


def _hole_area(holes):
    return sum(math.pi * (d / 2.0) ** 2 for _, _, d in holes)


def _stadium(length, width, x, y, along_x, height, z=0.0):
    """A slot solid: two half circles of diameter ``width``, centres ``length`` apart."""
    r = width / 2.0
    if along_x:
        box = Part.makeBox(length, width, height, V(x - length / 2.0, y - r, z))
        ends = [_cyl(r, height, x - length / 2.0, y, z), _cyl(r, height, x + length / 2.0, y, z)]
    else:
        box = Part.makeBox(width, length, height, V(x - r, y - length / 2.0, z))
        ends = [_cyl(r, height, x, y - length / 2.0, z), _cyl(r, height, x, y + length / 2.0, z)]
    return _fuse(box, ends)


def _vertical_edges(shape):
    """The straight edges of ``shape`` parallel to z."""
    edges = []
    for edge in shape.Edges:
        if not isinstance(edge.Curve, Part.Line):
            continue
        a, b = edge.Vertexes[0].Point, edge.Vertexes[-1].Point
        if abs(a.x - b.x) < 1e-9 and abs(a.y - b.y) < 1e-9:
            edges.append(edge)
    return edges


# -- part kinds ------------------------------------------------------------------------------


def make_plate_holes(rng):
    """Rectangular plate with 2-6 through holes, maybe a through slot and rounded corners."""
    L = _step(rng, 60, 160, 5)
    W = _step(rng, 40, 120, 5)
    T = _step(rng, 4, 12)
    plate = Part.makeBox(L, W, T)
    corner = float(_pick(rng, (3, 5, 8, 10))) if rng.rand() < 0.5 else 0.0
    if corner:
        plate = plate.makeFillet(corner, _vertical_edges(plate))
    taken = []
    slot = None
    if rng.rand() < 0.5:
        along_x = bool(rng.rand() < 0.5)
        sw = float(_pick(rng, (6, 8, 10, 12)))
        span = (L if along_x else W) - sw - 2 * WALL
        sl = _step(rng, 10, max(10.0, min(40.0, span * 0.5)), 5)
        sx, sy = L / 2.0, W / 2.0
        slot = {"length": sl, "width": sw, "center": [sx, sy], "along": "x" if along_x else "y"}
        # The slot's bounding circle keeps the holes away from it.
        taken.append((sx, sy, sl / 2.0 + sw / 2.0))
    n = int(rng.randint(2, 7))
    # A wall of at least the corner radius keeps the holes clear of the rounded corners.
    holes = _place_holes(rng, n, HOLE_DIAMETERS, (0, 0, L, W), taken, wall=max(WALL, corner))
    tools = [_cyl(d / 2.0, T, x, y) for x, y, d in holes]
    area = L * W - (4 - math.pi) * corner ** 2 - _hole_area(holes)
    if slot is not None:
        tools.append(_stadium(slot["length"], slot["width"], slot["center"][0],
                              slot["center"][1], slot["along"] == "x", T))
        area -= slot["length"] * slot["width"] + math.pi * (slot["width"] / 2.0) ** 2
    shape = _solid(_cut(plate, tools))
    dims = {"length": L, "width": W, "thickness": T, "corner_radius": corner,
            "holes": [{"center": [x, y], "diameter": d} for x, y, d in holes], "slot": slot}
    return shape, {"kind": "plate_holes", "units": "mm", "dims": dims,
                   "volume_analytic": area * T}


def make_plate_pocket(rng):
    """Plate with a rectangular or rounded pocket from the top and through holes around it."""
    L = _step(rng, 80, 160, 5)
    W = _step(rng, 60, 120, 5)
    T = _step(rng, 6, 16)
    depth = _step(rng, 2, T - 2)
    pw = _step(rng, 20, L - 40, 5)
    ph = _step(rng, 15, W - 40, 5)
    px, py = (L - pw) / 2.0, (W - ph) / 2.0
    radius = float(_pick(rng, (0, 3, 5))) if rng.rand() < 0.7 else 0.0
    radius = min(radius, min(pw, ph) / 2.0 - 1.0) if radius else 0.0
    pocket = Part.makeBox(pw, ph, depth, V(px, py, T - depth))
    if radius > 0:
        pocket = pocket.makeFillet(radius, _vertical_edges(pocket))
    # Holes in the frame around the pocket (at least 20 mm wide): in 2 or 4 of its corners.
    d = float(_pick(rng, (4, 5, 6, 8)))
    mx, my = px / 2.0, py / 2.0
    corners = [(mx, my), (L - mx, my), (L - mx, W - my), (mx, W - my)]
    n = 4 if rng.rand() < 0.6 else 2
    holes = [(float(round(x)), float(round(y)), d) for x, y in corners[:: 4 // n]]
    tools = [pocket] + [_cyl(dd / 2.0, T, x, y) for x, y, dd in holes]
    shape = _solid(_cut(Part.makeBox(L, W, T), tools))
    pocket_area = pw * ph - (4 - math.pi) * radius ** 2
    volume = L * W * T - pocket_area * depth - _hole_area(holes) * T
    dims = {"length": L, "width": W, "thickness": T,
            "pocket": {"corner": [px, py], "size": [pw, ph], "depth": depth,
                       "corner_radius": radius},
            "holes": [{"center": [x, y], "diameter": dd} for x, y, dd in holes]}
    return shape, {"kind": "plate_pocket", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_block_bore(rng):
    """Block with a through bore (vertical or horizontal) and chamfered or filleted vertical edges.
    """
    L = _step(rng, 40, 100, 5)
    W = _step(rng, 30, 80, 5)
    H = _step(rng, 20, 60, 5)
    edge = "chamfer" if rng.rand() < 0.5 else "fillet"
    e = float(_pick(rng, (2, 3, 4, 5)))
    axis = "z" if rng.rand() < 0.5 else "y"
    if axis == "z":
        limit = min(L, W) / 2.0 - WALL - e
        along = H
    else:
        limit = min(L / 2.0 - WALL - e, H / 2.0 - WALL)
        along = W
    bores = [b for b in (8, 10, 12, 16, 20, 25, 30) if b / 2.0 <= limit]
    bd = float(_pick(rng, bores))
    block = Part.makeBox(L, W, H)
    edges = _vertical_edges(block)
    if edge == "chamfer":
        block = block.makeChamfer(e, edges)
        corner = e * e / 2.0
    else:
        block = block.makeFillet(e, edges)
        corner = (1 - math.pi / 4.0) * e * e
    if axis == "z":
        bore = _cyl(bd / 2.0, H, L / 2.0, W / 2.0)
    else:
        bore = _cyl(bd / 2.0, W, L / 2.0, 0.0, H / 2.0, V(0, 1, 0))
    shape = _solid(block.cut(bore))
    volume = (L * W - 4 * corner) * H - math.pi * (bd / 2.0) ** 2 * along
    dims = {"length": L, "width": W, "height": H, "edge": edge, "edge_size": e,
            "bore_diameter": bd, "bore_axis": axis}
    return shape, {"kind": "block_bore", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_boss_plate(rng):
    """Plate with a cylindrical boss on top; half of the time a hole through boss and plate."""
    L = _step(rng, 60, 140, 5)
    W = _step(rng, 40, 100, 5)
    T = _step(rng, 4, 12)
    bosses = [b for b in (16, 20, 24, 30, 36, 40) if b <= min(L, W) - 2 * WALL - 10]
    bd = float(_pick(rng, bosses))
    bh = _step(rng, 5, 25)
    r = bd / 2.0
    bx = _step(rng, math.ceil(r + 5), math.floor(L - r - 5))
    by = _step(rng, math.ceil(r + 5), math.floor(W - r - 5))
    hole = None
    if rng.rand() < 0.5:
        hole = float(_pick(rng, [d for d in HOLE_DIAMETERS if d <= bd - 2 * WALL]))
    shape = Part.makeBox(L, W, T).fuse(_cyl(r, bh, bx, by, T))
    if hole:
        shape = shape.cut(_cyl(hole / 2.0, T + bh, bx, by))
    shape = _solid(shape)
    volume = L * W * T + math.pi * r * r * bh
    if hole:
        volume -= math.pi * (hole / 2.0) ** 2 * (T + bh)
    dims = {"length": L, "width": W, "thickness": T, "boss_diameter": bd, "boss_height": bh,
            "boss_center": [bx, by], "hole_diameter": hole}
    return shape, {"kind": "boss_plate", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_stepped_shaft(rng):
    """2-4 coaxial cylinders along z, each step a different diameter."""
    n = int(rng.randint(2, 5))
    diameters = rng.choice(np.arange(10, 62, 2), size=n, replace=False)
    steps = []
    z = 0.0
    shape = None
    for d in diameters:
        d = float(d)
        length = _step(rng, 10, 60, 5)
        cyl = _cyl(d / 2.0, length, z=z)
        shape = cyl if shape is None else shape.fuse(cyl)
        steps.append({"diameter": d, "length": length, "z0": z})
        z += length
    shape = _solid(shape)
    volume = sum(math.pi * (s["diameter"] / 2.0) ** 2 * s["length"] for s in steps)
    dims = {"steps": steps, "length": z}
    return shape, {"kind": "stepped_shaft", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_grooved_shaft(rng):
    """Shaft along z with 1-2 rectangular ring grooves (retaining-ring grooves)."""
    D = float(_pick(rng, (12, 16, 20, 25, 30, 40, 50)))
    L = _step(rng, 50, 150, 5)
    gd = float(_pick(rng, (1, 1.5, 2, 3)))
    gd = min(gd, D / 8.0)
    gw = float(_pick(rng, (1.5, 2, 3, 4)))
    n = int(rng.randint(1, 3))
    shape = _cyl(D / 2.0, L)
    grooves = []
    for i in range(n):
        # Grooves in the first and the last third, kept clear of the ends.
        lo, hi = (5.0, L / 3.0) if i == 0 else (2 * L / 3.0, L - 5.0 - gw)
        z0 = _step(rng, math.ceil(lo), math.floor(hi))
        ring = _cyl(D / 2.0, gw, z=z0).cut(_cyl(D / 2.0 - gd, gw, z=z0))
        shape = shape.cut(ring)
        grooves.append({"z0": z0, "width": gw, "depth": gd})
    shape = _solid(shape)
    ring_area = math.pi * ((D / 2.0) ** 2 - (D / 2.0 - gd) ** 2)
    volume = math.pi * (D / 2.0) ** 2 * L - n * ring_area * gw
    dims = {"diameter": D, "length": L, "grooves": grooves}
    return shape, {"kind": "grooved_shaft", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_tapered_cup(rng):
    """Thin-walled tapered cup, closed bottom: a revolved (r, z) profile, wider at the top."""
    R0 = _step(rng, 15, 40)
    R1 = R0 + _step(rng, 3, 15)
    H = _step(rng, 30, 90, 5)
    t = float(_pick(rng, (1, 1.5, 2, 2.5, 3)))
    b = float(_pick(rng, (2, 3, 4, 5)))
    # The inner wall is the outer wall moved inwards by t horizontally.
    ra = R0 + (R1 - R0) * b / H - t
    rb = R1 - t
    pts = [V(0, 0, 0), V(R0, 0, 0), V(R1, 0, H), V(rb, 0, H), V(ra, 0, b), V(0, 0, b)]
    face = Part.Face(Part.makePolygon(pts + [pts[0]]))
    shape = _solid(face.revolve(V(0, 0, 0), Z, 360))
    volume = (math.pi * H / 3.0 * (R0 * R0 + R0 * R1 + R1 * R1)
              - math.pi * (H - b) / 3.0 * (ra * ra + ra * rb + rb * rb))
    dims = {"bottom_radius": R0, "top_radius": R1, "height": H, "wall": t, "bottom": b}
    return shape, {"kind": "tapered_cup", "units": "mm", "dims": dims, "volume_analytic": volume}


def _nut(s, m, d, c):
    """Hex prism, across flats ``s``, thickness ``m``, bore ``d``, bore edges chamfered by ``c``."""
    R = s / math.sqrt(3.0)  # corner radius
    pts = [V(R * math.cos(k * math.pi / 3), R * math.sin(k * math.pi / 3), 0) for k in range(6)]
    prism = Part.Face(Part.makePolygon(pts + [pts[0]])).extrude(V(0, 0, m))
    shape = prism.cut(_cyl(d / 2.0, m))
    if c > 0:
        circles = [e for e in shape.Edges if isinstance(e.Curve, Part.Circle)]
        shape = shape.makeChamfer(c, circles)
    shape = _solid(shape)
    r = d / 2.0
    volume = (math.sqrt(3.0) / 2.0 * s * s - math.pi * r * r) * m
    # Each chamfer removes a right triangle of legs c revolved about the axis (Pappus).
    volume -= 2 * (2 * math.pi * (r + c / 3.0) * c * c / 2.0)
    return shape, volume


def make_hex_nut(rng):
    """Metric hex nut (ISO sizes): hexagonal prism with a bore, the bore edges maybe chamfered."""
    d, s, m = (float(v) for v in NUT_SIZES[int(rng.randint(len(NUT_SIZES)))])
    c = float(_pick(rng, (0.5, 0.8, 1.0))) if rng.rand() < 0.6 else 0.0
    shape, volume = _nut(s, m, d, c)
    dims = {"across_flats": s, "thickness": m, "bore_diameter": d, "bore_chamfer": c}
    return shape, {"kind": "hex_nut", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_hex_nut_m(rng):
    """A small hex nut modelled in metres: 0.006 across flats (the shared real part's scale)."""
    s = 0.006
    m = float(_pick(rng, (0.0024, 0.003)))
    d = float(_pick(rng, (0.003, 0.0032)))
    c = float(_pick(rng, (0.0002, 0.0003))) if rng.rand() < 0.6 else 0.0
    shape, volume = _nut(s, m, d, c)
    dims = {"across_flats": s, "thickness": m, "bore_diameter": d, "bore_chamfer": c}
    return shape, {"kind": "hex_nut_m", "units": "m", "dims": dims, "volume_analytic": volume}


def make_flange(rng):
    """Disc with a central bore and a bolt circle of 4-8 holes; half of the time a hub on top."""
    D = _step(rng, 60, 160, 10)
    T = _step(rng, 6, 16)
    bore = _step(rng, 10, D / 3.0, 2)
    hub = None
    if rng.rand() < 0.5:
        hub_d = _step(rng, bore + 8, min(bore + 30, D / 2.0), 2)
        hub = {"diameter": hub_d, "height": _step(rng, 5, 25)}
    inner = hub["diameter"] if hub else bore
    ring = (D - inner) / 2.0  # radial width of the disc around the hub or the bore
    hd = float(_pick(rng, [h for h in HOLE_DIAMETERS if h <= ring - 2 * WALL] or [4]))
    # Bolt circle half-way between the hub (or bore) and the rim, rounded to 2 mm.
    pcd = 2.0 * round((D + inner) / 4.0)
    n = int(_pick(rng, (4, 6, 8)))
    while n > 4 and math.pi * pcd / n < hd + WALL:
        n -= 2
    shape = _cyl(D / 2.0, T)
    if hub:
        shape = shape.fuse(_cyl(hub["diameter"] / 2.0, hub["height"], z=T))
    height = T + (hub["height"] if hub else 0.0)
    tools = [_cyl(bore / 2.0, height)]
    for k in range(n):
        a = 2 * math.pi * k / n
        tools.append(_cyl(hd / 2.0, T, pcd / 2.0 * math.cos(a), pcd / 2.0 * math.sin(a)))
    shape = _solid(_cut(shape, tools))
    volume = (math.pi * (D / 2.0) ** 2 * T - math.pi * (bore / 2.0) ** 2 * height
              - n * math.pi * (hd / 2.0) ** 2 * T)
    if hub:
        volume += math.pi * (hub["diameter"] / 2.0) ** 2 * hub["height"]
    dims = {"diameter": D, "thickness": T, "bore_diameter": bore, "hub": hub,
            "bolt_circle_diameter": pcd, "n_holes": n, "hole_diameter": hd}
    return shape, {"kind": "flange", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_l_bracket(rng):
    """L-shaped extrusion (profile in xz, extruded along y) with 1-2 holes in each leg."""
    A = _step(rng, 30, 100, 5)  # horizontal leg length (x)
    B = _step(rng, 30, 90, 5)  # vertical leg height (z)
    W = _step(rng, 20, 80, 5)  # extrusion width (y)
    t = _step(rng, 3, 10)
    fillet = float(_pick(rng, (0, 2, 3, 5))) if rng.rand() < 0.5 else 0.0
    fillet = min(fillet, t)
    pts = [V(0, 0, 0), V(A, 0, 0), V(A, 0, t), V(t, 0, t), V(t, 0, B), V(0, 0, B)]
    face = Part.Face(Part.makePolygon(pts + [pts[0]]))
    shape = face.extrude(V(0, W, 0))
    if fillet:
        inner = [e for e in shape.Edges if isinstance(e.Curve, Part.Line)
                 and all(abs(v.Point.x - t) < 1e-9 and abs(v.Point.z - t) < 1e-9
                         for v in e.Vertexes)]
        shape = shape.makeFillet(fillet, inner)
    start = t + fillet  # holes keep clear of the bend and its fillet
    tools = []
    horizontal = _place_holes(rng, int(rng.randint(1, 3)), (4, 5, 6, 8, 10),
                              (start, 0, A, W))
    for x, y, d in horizontal:
        tools.append(_cyl(d / 2.0, t, x, y, 0.0))
    vertical = _place_holes(rng, int(rng.randint(1, 3)), (4, 5, 6, 8, 10), (start, 0, B, W))
    for z, y, d in vertical:
        tools.append(_cyl(d / 2.0, t, 0.0, y, z, V(1, 0, 0)))
    shape = _solid(_cut(shape, tools))
    area = A * t + (B - t) * t + (1 - math.pi / 4.0) * fillet ** 2
    volume = area * W - (_hole_area(horizontal) + _hole_area(vertical)) * t
    dims = {"leg_x": A, "leg_z": B, "width": W, "thickness": t, "inner_fillet": fillet,
            "holes_bottom": [{"center": [x, y], "diameter": d} for x, y, d in horizontal],
            "holes_side": [{"center": [z, y], "diameter": d} for z, y, d in vertical]}
    return shape, {"kind": "l_bracket", "units": "mm", "dims": dims, "volume_analytic": volume}


# -- swept parts (a pipe, a partial revolution, a helical sweep, a loft) ---------------------


def make_elbow(rng):
    """A 90 degree elbow: a circle of radius ``tube_radius`` revolved a quarter turn about z at
    ``bend_radius`` (from +x towards +y), the tube's centre line in the plane z = 0."""
    r = float(_pick(rng, (3, 4, 5, 6, 8, 10)))
    R = _step(rng, 3 * r, 6 * r, 1)
    circle = Part.Face(Part.Wire(Part.makeCircle(r, V(R, 0, 0), V(0, 1, 0))))
    shape = _solid(circle.revolve(V(0, 0, 0), Z, 90))
    shape.translate(V(0, 0, r))
    volume = math.pi * r * r * R * math.pi / 2.0
    dims = {"tube_radius": r, "bend_radius": R, "angle": 90.0}
    return shape, {"kind": "elbow", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_bent_tube(rng):
    """A rod bent once: a circle swept along a line along +x, a quarter arc turning to +y and
    a line along +y (a PartDesign Pipe's path of lines and an arc)."""
    r = float(_pick(rng, (3, 4, 5, 6, 8)))
    R = _step(rng, 3 * r, 5 * r, 1)
    L1, L2 = _step(rng, 20, 80, 5), _step(rng, 20, 80, 5)
    a = Part.LineSegment(V(0, 0, 0), V(L1, 0, 0)).toShape()
    arc = Part.ArcOfCircle(Part.Circle(V(L1, R, 0), Z, R), -math.pi / 2, 0.0).toShape()
    b = Part.LineSegment(V(L1 + R, R, 0), V(L1 + R, R + L2, 0)).toShape()
    path = Part.Wire([a, arc, b])
    profile = Part.Wire(Part.makeCircle(r, V(0, 0, 0), V(1, 0, 0)))
    shape = _solid(path.makePipeShell([profile], True, False))
    shape.translate(V(0, r, r))
    volume = math.pi * r * r * (L1 + L2 + R * math.pi / 2.0)
    dims = {"tube_radius": r, "bend_radius": R, "length_x": L1, "length_y": L2}
    return shape, {"kind": "bent_tube", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_spring(rng):
    """A coil spring: a circle of radius ``wire_radius`` swept along a right-handed helix
    (``coil_radius``, ``pitch``, whole ``turns``) about z."""
    r = float(_pick(rng, (1, 1.5, 2, 2.5, 3)))
    Rc = _step(rng, 5 * r, 10 * r, 1)
    p = _step(rng, 2 * r + 2, 2 * r + 8, 1)
    n = int(rng.randint(3, 7))
    helix = Part.makeHelix(p, n * p, Rc)
    t = helix.Edges[0].tangentAt(helix.Edges[0].FirstParameter)
    profile = Part.Wire(Part.makeCircle(r, V(Rc, 0, 0), t))
    shape = _solid(Part.Wire(helix.Edges).makePipeShell([profile], True, True))
    shape.translate(V(Rc + r, Rc + r, r))
    volume = math.pi * r * r * n * math.hypot(2 * math.pi * Rc, p)
    dims = {"wire_radius": r, "coil_radius": Rc, "pitch": p, "turns": n}
    return shape, {"kind": "spring", "units": "mm", "dims": dims, "volume_analytic": volume}


def make_wing(rng):
    """A tapered elliptic wing: a loft from an ellipse (semi-axes ``chord``/2 along x,
    ``thickness``/2 along y) at z = 0 to the same ellipse scaled by ``taper`` at z = ``span``,
    its centre moved back by ``sweep`` along x (an oblique elliptic cone frustum)."""
    c = _step(rng, 30, 80, 5)
    t = _step(rng, 0.12 * c, 0.25 * c, 1)
    H = _step(rng, 60, 150, 5)
    k = round(_step(rng, 0.4, 0.8, 0.1), 1)
    sx = _step(rng, 0, 0.5 * c * (1 - k) + 5, 1)
    e0 = Part.Ellipse(V(0, 0, 0), c / 2.0, t / 2.0)
    e1 = Part.Ellipse(V(sx, 0, H), k * c / 2.0, k * t / 2.0)
    shape = _solid(Part.makeLoft([Part.Wire(e0.toShape()), Part.Wire(e1.toShape())], True,
                                 True))
    shape.translate(V(c / 2.0, t / 2.0, 0))
    volume = math.pi * (c / 2.0) * (t / 2.0) * H / 3.0 * (1 + k + k * k)
    dims = {"chord": c, "thickness": t, "span": H, "taper": k, "sweep": sx}
    return shape, {"kind": "wing", "units": "mm", "dims": dims, "volume_analytic": volume}


MAKERS = {
    "plate_holes": make_plate_holes,
    "plate_pocket": make_plate_pocket,
    "block_bore": make_block_bore,
    "boss_plate": make_boss_plate,
    "stepped_shaft": make_stepped_shaft,
    "grooved_shaft": make_grooved_shaft,
    "tapered_cup": make_tapered_cup,
    "hex_nut": make_hex_nut,
    "hex_nut_m": make_hex_nut_m,
    "flange": make_flange,
    "l_bracket": make_l_bracket,
    "elbow": make_elbow,
    "bent_tube": make_bent_tube,
    "spring": make_spring,
    "wing": make_wing,
}
KINDS = tuple(MAKERS)


# -- API -------------------------------------------------------------------------------------


def _bbox(shape):
    # the tight box: a swept face's BoundBox is its poles' (a bent tube's reached 4 mm below
    # its lowest point)
    try:
        b = shape.optimalBoundingBox()
    except (AttributeError, RuntimeError, Part.OCCError):
        b = shape.BoundBox
    return [b.XMin, b.YMin, b.ZMin, b.XMax, b.YMax, b.ZMax]


def make_part(kind: str, seed: int):
    """Build the part ``kind`` with dimensions drawn from ``RandomState(seed)``.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    seed : int
        Seed of ``numpy.random.RandomState``; the same seed gives the same part.

    Returns
    -------
    shape : Part.Solid
        One valid closed solid.
    info : dict
        ``kind``, ``seed``, ``units`` (``"mm"`` or ``"m"``), ``dims`` (the true round
        dimensions), ``volume_analytic`` (float or None), ``volume`` (the solid's), ``bbox``
        (``[xmin, ymin, zmin, xmax, ymax, zmax]``) and ``n_faces_brep``.
    """
    if kind not in MAKERS:
        raise ValueError(f"unknown part kind {kind!r}; expected one of {', '.join(KINDS)}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    shape, info = MAKERS[kind](np.random.RandomState(seed))
    if not shape.isValid() or shape.ShapeType != "Solid" or shape.Volume <= 0:
        raise ValueError(f"{kind} seed {seed}: not a valid solid ({shape.ShapeType})")
    info = {"kind": kind, "seed": seed, **{k: v for k, v in info.items() if k != "kind"}}
    info["volume"] = float(shape.Volume)
    info["bbox"] = _bbox(shape)
    info["n_faces_brep"] = len(shape.Faces)
    return shape, info


def default_deflection(shape) -> float:
    """Linear deflection of a coarse CAD export: 0.25 % of the bounding-box diagonal."""
    return 0.0025 * shape.BoundBox.DiagonalLength


def tessellate(shape, deflection=None, angular=0.5, method="meshpart"):
    """FreeCAD's own tessellation of ``shape`` as a ``Mesh.Mesh``.

    Parameters
    ----------
    shape : Part.Shape
    deflection : float, optional
        Linear deflection in the part's units (absolute); default :func:`default_deflection`.
    angular : float
        Angular deflection in radians (``meshpart`` only).
    method : {"meshpart", "tessellate"}
        ``MeshPart.meshFromShape(..., Relative=False)`` (what the STL export uses) or
        ``Mesh.Mesh(shape.tessellate(deflection))``.
    """
    import Mesh

    if deflection is None:
        deflection = default_deflection(shape)
    if not deflection > 0:
        raise ValueError(f"deflection must be > 0, got {deflection}")
    # A copy without the triangulation a previous tessellation left on the faces: the mesh then
    # depends only on the arguments, and the shape's BoundBox stays exact (OCC takes it from
    # the triangulation when there is one).
    shape = shape.cleaned() if hasattr(shape, "cleaned") else shape.copy()
    if method == "meshpart":
        import MeshPart

        return MeshPart.meshFromShape(Shape=shape, LinearDeflection=float(deflection),
                                      AngularDeflection=float(angular), Relative=False)
    if method == "tessellate":
        points, triangles = shape.tessellate(float(deflection))
        return Mesh.Mesh([[points[i] for i in tri] for tri in triangles])
    raise ValueError(f"unknown tessellation method {method!r}; expected meshpart or tessellate")


def export_part(shape, info: dict, folder: str, deflection=None, angular=0.5,
                method="meshpart") -> dict:
    """Write ``<kind>_<seed>.stl``, ``.brep`` and ``.json`` into ``folder``; return the JSON dict.

    The JSON holds ``info`` plus ``stl``/``brep`` (file names), ``deflection``, ``angular``,
    ``method``, ``stl_faces``, ``stl_points`` and ``stl_volume`` (the mesh's volume) next to the
    solid's ``volume`` and ``bbox``.
    """
    os.makedirs(folder, exist_ok=True)
    if deflection is None:
        deflection = default_deflection(shape)
    mesh = tessellate(shape, deflection, angular, method)
    stem = f"{info['kind']}_{info['seed']}"
    stl = os.path.join(folder, stem + ".stl")
    brep = os.path.join(folder, stem + ".brep")
    mesh.write(stl)
    shape.exportBrep(brep)
    doc = dict(info)
    if "volume" not in doc:
        doc["volume"] = float(shape.Volume)
        doc["bbox"] = _bbox(shape)
    doc.update({"stl": stem + ".stl", "brep": stem + ".brep", "deflection": float(deflection),
                "angular": float(angular), "method": method, "stl_faces": int(mesh.CountFacets),
                "stl_points": int(mesh.CountPoints), "stl_volume": float(mesh.Volume)})
    with open(os.path.join(folder, stem + ".json"), "w", encoding="utf-8") as handle:
        json.dump(doc, handle, indent=2)
    return doc
