"""Segmentation of closed loops into lines, arcs and circles (issue 11)."""

import math

import numpy as np
import pytest

from freecad_pcs.engine import profiles as pf
from freecad_pcs.engine.segment import segment_loop

# ---------------------------------------------------------------------------- shapes


def circle(r=10.0, chords=16, centre=(3.0, -2.0), phase=0.3):
    t = phase + np.arange(chords) / chords * 2 * math.pi
    return np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])


def _arc_points(c, r, a0, a1, chords):
    """Vertices of ``chords`` equal chords from angle a0 to a1 (inclusive)."""
    t = np.linspace(a0, a1, chords + 1)
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


def rounded_rectangle(w, h, r, chords=4, centre=(0.0, 0.0)):
    """CCW; each fillet of ``chords`` chords; straight sides single edges."""
    cx, cy = centre
    corners = [((cx + w / 2 - r, cy - h / 2 + r), -90), ((cx + w / 2 - r, cy + h / 2 - r), 0),
               ((cx - w / 2 + r, cy + h / 2 - r), 90), ((cx - w / 2 + r, cy - h / 2 + r), 180)]
    pts = [_arc_points(c, r, math.radians(a), math.radians(a + 90), chords) for c, a in corners]
    return np.vstack(pts)


def slot(length, r, chords=8):
    right = _arc_points((length / 2, 0.0), r, -math.pi / 2, math.pi / 2, chords)
    left = _arc_points((-length / 2, 0.0), r, math.pi / 2, 3 * math.pi / 2, chords)
    return np.vstack([right, left])


def hexagon(s=10.0, phase=0.1):
    t = phase + np.arange(6) / 6 * 2 * math.pi
    return s * np.column_stack([np.cos(t), np.sin(t)])


def rectangle(w, h):
    return np.array([[0, 0], [w, 0], [w, h], [0, h]], float)


def l_shape(r=5.0, chords=3):
    """60 x 50 L, legs 15 thick, the inner corner filleted with radius ``r`` (clockwise arc)."""
    c = (15 + r, 15 + r)
    arc = _arc_points(c, r, -math.pi / 2, -math.pi, chords)  # (20, 15) -> (15, 20), clockwise
    return np.vstack([[[0, 0], [60, 0], [60, 15]], arc, [[15, 50], [0, 50]]])


def chamfered_rectangle(w, h, c):
    return np.array([[c, 0], [w - c, 0], [w, c], [w, h - c], [w - c, h], [c, h], [0, h - c],
                     [0, c]], float)


def plate(chords=6):
    """A plate outline: a 10 mm fillet, bottom line, a 3 mm chamfer, right side, a convex top
    arc (not tangent to the sides), left side: 6 segments (4 lines, 2 arcs)."""
    # top arc from (100, 40) to (0, 40) centred on (50, -40)
    top = _arc_points((50.0, -40.0), math.hypot(50, 80), math.atan2(80, 50),
                      math.atan2(80, -50), chords)
    fil = _arc_points((10.0, 10.0), 10.0, math.pi, 1.5 * math.pi, 3)  # (0, 10) -> (10, 0)
    return np.vstack([fil[1:], [[97.0, 0.0], [100.0, 3.0]], top, fil[:1]])


def densify_lines(p, per_edge=3, seed=0):
    """Insert collinear points on each edge, as a slice crossing triangle diagonals does."""
    rng = np.random.default_rng(seed)
    out = []
    for a, b in zip(p, np.roll(p, -1, axis=0)):
        out.append(a)
        for t in np.sort(rng.uniform(0.05, 0.95, per_edge)):
            out.append(a + t * (b - a))
    return np.array(out)


def noisy(p_fine, n=500, sigma=0.003, seed=0):
    """``n`` points equally spaced along a finely tessellated loop plus normal noise of
    ``sigma`` times the loop's size (largest extent)."""
    rng = np.random.default_rng(seed)
    q = pf.resample_closed(p_fine, n, start=rng.uniform(0, 1))
    size = float(np.max(q.max(axis=0) - q.min(axis=0)))
    return q + rng.normal(scale=sigma * size, size=q.shape)


# ---------------------------------------------------------------------------- checks


def check_chain(prim):
    """Closed chain: each end is the next start exactly; arcs' ends on their circles."""
    assert prim["type"] == "polygon"
    segs = prim["segments"]
    for i, s in enumerate(segs):
        assert s["end"] == segs[(i + 1) % len(segs)]["start"], (i, s, segs[(i + 1) % len(segs)])
        assert isinstance(s["tangent"], bool)
        if s["type"] == "arc":
            c = np.asarray(s["center"])
            for key in ("start", "end"):
                assert abs(np.linalg.norm(np.asarray(s[key]) - c) - s["radius"]) <= (
                    2e-3 * s["radius"])
    assert np.isfinite(prim["fit_error"]) and prim["fit_error"] >= 0
    return [s["type"] for s in segs]


def kinds(prim):
    return sorted(s["type"] for s in prim["segments"])


def extent(prim, n=2000):
    """Bounding box size of the chain (arcs sampled)."""
    pts = []
    for s in prim["segments"]:
        a, b = np.asarray(s["start"]), np.asarray(s["end"])
        if s["type"] == "line":
            pts += [a, b]
        else:
            c, r = np.asarray(s["center"]), s["radius"]
            a0 = math.atan2(*(a - c)[::-1])
            a1 = math.atan2(*(b - c)[::-1])
            sweep = (a1 - a0) % (2 * math.pi) if s["ccw"] else -((a0 - a1) % (2 * math.pi))
            t = a0 + np.linspace(0, 1, 200) * sweep
            pts += list(np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)]))
    pts = np.array(pts)
    return pts.max(axis=0) - pts.min(axis=0)


# ---------------------------------------------------------------------------- CAD tessellation


@pytest.mark.parametrize("chords", [8, 16, 32, 64])
@pytest.mark.parametrize("r", [0.003, 10.0, 450.0])
def test_circle_of_equal_chords(chords, r):
    prim = segment_loop(circle(r=r, chords=chords, centre=(3 * r, -r)))
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], r, rtol=1e-6)
    np.testing.assert_allclose(prim["center2d"], [3 * r, -r], atol=1e-6 * r)


def test_circle_sliced_mid_height_has_points_inside_its_chords():
    # a cylinder's quads cut through their diagonals: extra points on each chord
    p = densify_lines(circle(r=5.0, chords=24), per_edge=1)
    prim = segment_loop(p)
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], 5.0, rtol=1e-6)
    # fit_error is measured on the input points: those inside the chords are off the circle
    res = np.linalg.norm(p - prim["center2d"], axis=1) - prim["radius"]
    np.testing.assert_allclose(prim["fit_error"], np.sqrt(np.mean(res ** 2)), rtol=1e-9)
    assert prim["fit_error"] > 1e-3


@pytest.mark.parametrize("split, first, second", [(2.0, 8, 12), (2.0, 5, 16),
                                                   (2 * math.pi - 0.1, 24, 1)])
def test_circle_tessellated_as_two_edges(split, first, second):
    # a seam splits the circle in two edges of different chord counts (or one odd chord)
    a = _arc_points((1.0, 2.0), 7.0, 0.0, split, first)
    b = _arc_points((1.0, 2.0), 7.0, split, 2 * math.pi, second)
    prim = segment_loop(np.vstack([a[:-1], b[:-1]]))
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], 7.0, rtol=1e-9)


def test_fillet_of_two_tessellated_edges_is_one_arc():
    fil = np.vstack([_arc_points((40.0, 20.0), 10.0, 0.0, 0.6, 2)[:-1],
                     _arc_points((40.0, 20.0), 10.0, 0.6, math.pi / 2, 5)])
    p = np.vstack([[[0.0, 0.0], [50.0, 0.0]], fil, [[0.0, 30.0]]])
    prim = segment_loop(p)
    assert check_chain(prim) == ["line", "line", "arc", "line", "line"]
    np.testing.assert_allclose(prim["segments"][2]["radius"], 10.0, rtol=1e-9)


@pytest.mark.parametrize("drop", [(2, 5), (1, 3, 6), (4,)])
def test_fillets_of_unequal_chords(drop):
    # a loop simplified by Douglas-Peucker keeps a subset of the exact vertices: the fillets'
    # chords are no longer equal, their vertices still on the circle
    p = rounded_rectangle(60.0, 40.0, 5.0, 8)  # 9 vertices per fillet
    keep = [i for i in range(len(p)) if i % 9 not in drop]
    prim = segment_loop(p[keep])
    types = check_chain(prim)
    assert types.count("arc") == 4 and types.count("line") == 4
    np.testing.assert_allclose([s["radius"] for s in prim["segments"] if s["type"] == "arc"],
                               5.0, rtol=1e-9)
    assert all(s["tangent"] for s in prim["segments"])


def test_hexagon_is_six_equal_lines():
    prim = segment_loop(hexagon(10.0))
    assert check_chain(prim) == ["line"] * 6
    lengths = [np.linalg.norm(np.subtract(s["end"], s["start"])) for s in prim["segments"]]
    np.testing.assert_allclose(lengths, 10.0, rtol=1e-9)
    assert not any(s["tangent"] for s in prim["segments"])


def test_slice_point_next_to_a_corner_is_no_segment():
    # a slice passing 1e-8 from a mesh vertex gives two points that close at the corner
    p = rectangle(40.0, 25.0)
    p = np.insert(p, 2, p[2] + [-3e-7, 2e-7], axis=0)
    prim = segment_loop(p)
    assert check_chain(prim) == ["line"] * 4
    assert prim["name"] == "rectangle"


def test_rectangle_is_named_with_its_size():
    prim = segment_loop(densify_lines(rectangle(40.0, 25.0)))
    assert check_chain(prim) == ["line"] * 4
    assert prim["name"] == "rectangle"
    np.testing.assert_allclose([prim["width"], prim["height"]], [40.0, 25.0], rtol=1e-9)


@pytest.mark.parametrize("chords", [2, 3, 4, 8])
@pytest.mark.parametrize("w, h, r", [(80.0, 50.0, 6.0), (30.0, 30.0, 12.0)])
def test_rounded_rectangle(chords, w, h, r):
    prim = segment_loop(densify_lines(rounded_rectangle(w, h, r, chords), per_edge=1))
    types = check_chain(prim)
    assert len(types) == 8 and types.count("arc") == 4
    assert all(types[i] != types[(i + 1) % 8] for i in range(8))
    for s in prim["segments"]:
        if s["type"] == "arc":
            np.testing.assert_allclose(s["radius"], r, rtol=5e-3)
            assert s["ccw"]
    np.testing.assert_allclose(extent(prim), [w, h], rtol=5e-3)
    assert all(s["tangent"] for s in prim["segments"])


@pytest.mark.parametrize("chords", [4, 8, 16])
def test_slot(chords):
    prim = segment_loop(slot(30.0, 6.0, chords))
    assert sorted(check_chain(prim)) == ["arc", "arc", "line", "line"]
    assert prim["name"] == "slot"
    np.testing.assert_allclose([prim["width"], prim["height"], prim["radius"]],
                               [42.0, 12.0, 6.0], rtol=5e-3)
    assert all(s["tangent"] for s in prim["segments"])


@pytest.mark.parametrize("chords", [2, 3, 6])
def test_l_shape_with_one_fillet(chords):
    prim = segment_loop(l_shape(5.0, chords))
    types = check_chain(prim)
    assert types.count("line") == 6 and types.count("arc") == 1
    arc = next(s for s in prim["segments"] if s["type"] == "arc")
    np.testing.assert_allclose(arc["radius"], 5.0, rtol=5e-3)
    np.testing.assert_allclose(arc["center"], [20.0, 20.0], atol=5e-3 * 5)
    assert not arc["ccw"]  # concave corner of a counter-clockwise chain
    tangent = [s["tangent"] for s in prim["segments"]]
    assert sum(tangent) == 2  # line -> fillet, fillet -> line
    np.testing.assert_allclose(extent(prim), [60.0, 50.0], rtol=1e-9)


def test_chamfered_rectangle_is_eight_lines():
    prim = segment_loop(chamfered_rectangle(50.0, 30.0, 4.0))
    assert check_chain(prim) == ["line"] * 8
    lengths = sorted(np.linalg.norm(np.subtract(s["end"], s["start"])) for s in prim["segments"])
    np.testing.assert_allclose(lengths[:4], 4.0 * math.sqrt(2), rtol=1e-9)
    assert not any(s["tangent"] for s in prim["segments"])


@pytest.mark.parametrize("chords", [3, 6, 12])
def test_plate_outline_of_lines_and_arcs(chords):
    prim = segment_loop(densify_lines(plate(chords), per_edge=2))
    types = check_chain(prim)
    assert types.count("line") == 4 and types.count("arc") == 2, types
    radii = sorted(s["radius"] for s in prim["segments"] if s["type"] == "arc")
    np.testing.assert_allclose(radii, [10.0, math.hypot(50, 80)], rtol=5e-3)
    # the fillet is tangent on both sides, the top arc meets the sides at corners
    assert sum(s["tangent"] for s in prim["segments"]) == 2


def test_float32_slice_points_near_chords_are_dropped():
    # a small hole far from the mesh origin, sliced from a float32 mesh: chords cut into
    # pieces whose points sit ~1e-9 off the chord (1e-5 of the hole), turning by 0.01 degree
    p = circle(r=2e-4, chords=36, centre=(-3.5e-3, -1.955e-2))
    p = densify_lines(p, per_edge=2, seed=1).astype(np.float32).astype(np.float64)
    prim = segment_loop(p)
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], 2e-4, rtol=1e-4)


def test_fine_tessellation_is_still_a_circle():
    prim = segment_loop(circle(r=3.0, chords=720))
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], 3.0, rtol=1e-6)


def test_octagonal_plate_with_sixteen_segments_keeps_its_small_fillets():
    # 8 lines and 8 fillets of 5 chords, the fillets 1 % of the plate: exact, so all kept
    corners, pts = [], []
    for k in range(8):
        a = math.pi / 8 + k * math.pi / 4
        corners.append(180.0 * np.array([math.cos(a), math.sin(a)]))
    r = 4.0
    for k, c in enumerate(corners):
        a = math.pi / 8 + k * math.pi / 4
        centre = c - (r / math.cos(math.pi / 8)) * np.array([math.cos(a), math.sin(a)])
        pts.append(_arc_points(centre, r, a - math.pi / 8, a + math.pi / 8, 5))
    prim = segment_loop(np.vstack(pts))
    types = check_chain(prim)
    assert types.count("arc") == 8 and types.count("line") == 8
    np.testing.assert_allclose([s["radius"] for s in prim["segments"] if s["type"] == "arc"],
                               r, rtol=1e-9)
    assert all(s["tangent"] for s in prim["segments"])


def test_many_exact_lines_are_kept():
    # a plate section with 7 rectangular notches: 32 exact lines, more than a noisy loop may
    # have, are the truth (no noise tolerance rounding the notches off)
    pts = [[0.0, 0.0], [80.0, 0.0], [80.0, 10.0]]
    for k in range(7):
        x = 75.0 - 10.0 * k
        pts += [[x, 10.0], [x, 7.0], [x - 4.0, 7.0], [x - 4.0, 10.0]]
    pts += [[0.0, 10.0]]
    prim = segment_loop(np.array(pts))
    assert check_chain(prim) == ["line"] * 32
    assert prim["fit_error"] < 1e-9


@pytest.mark.parametrize("angle", [0.3, 1.1, 2.5])
def test_rotated_and_moved_shapes(angle):
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    p = rounded_rectangle(70.0, 40.0, 9.0, 3) @ rot.T + [1e3, -2e3]
    prim = segment_loop(p)
    assert kinds(prim) == ["arc"] * 4 + ["line"] * 4
    for s in prim["segments"]:
        if s["type"] == "arc":
            np.testing.assert_allclose(s["radius"], 9.0, rtol=1e-6)


def test_start_point_and_direction_do_not_matter():
    p = rounded_rectangle(60.0, 40.0, 8.0, 3)
    ref = segment_loop(p)
    for q in (np.roll(p, 5, axis=0), p[::-1], np.roll(p[::-1], 2, axis=0)):
        prim = segment_loop(q)
        assert kinds(prim) == kinds(ref)
        np.testing.assert_allclose(sorted(s["radius"] for s in prim["segments"]
                                          if s["type"] == "arc"), 8.0, rtol=1e-6)
        np.testing.assert_allclose(prim["fit_error"], ref["fit_error"], rtol=1e-6, atol=1e-9)


# ---------------------------------------------------------------------------- scale


def _scaled_equal(a, b, k):
    assert a["type"] == b["type"]
    if a["type"] == "circle":
        np.testing.assert_allclose(b["radius"], k * a["radius"], rtol=1e-6)
        np.testing.assert_allclose(b["center2d"], np.multiply(k, a["center2d"]), rtol=1e-6,
                                   atol=1e-9 * k)
        return
    # a closed chain has no first segment: start b where a starts (scaled)
    segs_b = b["segments"]
    j = int(np.argmin([np.linalg.norm(np.subtract(s["start"], np.multiply(k, a["segments"][0][
        "start"]))) for s in segs_b]))
    segs_b = segs_b[j:] + segs_b[:j]
    assert [s["type"] for s in a["segments"]] == [s["type"] for s in segs_b]
    for sa, sb in zip(a["segments"], segs_b):
        assert sa["tangent"] == sb["tangent"]
        np.testing.assert_allclose(sb["start"], np.multiply(k, sa["start"]), rtol=1e-6,
                                   atol=1e-6 * k)
        if sa["type"] == "arc":
            np.testing.assert_allclose(sb["radius"], k * sa["radius"], rtol=1e-6)
    np.testing.assert_allclose(b["fit_error"], k * a["fit_error"], rtol=1e-4, atol=1e-9 * k)


@pytest.mark.parametrize("k", [1e-3, 1e3])
@pytest.mark.parametrize("make", [
    lambda: circle(8.0, 12),
    lambda: rounded_rectangle(80.0, 50.0, 6.0, 2),
    lambda: slot(30.0, 6.0, 8),
    lambda: l_shape(5.0, 3),
    lambda: noisy(rounded_rectangle(80.0, 50.0, 12.0, 32), seed=3),
    lambda: noisy(slot(30.0, 6.0, 64), seed=4),
], ids=["circle", "rounded", "slot", "L", "noisy-rounded", "noisy-slot"])
def test_scale_invariance(make, k):
    p = make()
    _scaled_equal(segment_loop(p), segment_loop(p * k), k)


# ---------------------------------------------------------------------------- scans


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_circle(seed):
    p = noisy(circle(10.0, 256, centre=(0.0, 0.0)), seed=seed)
    prim = segment_loop(p)
    assert prim["type"] == "circle"
    np.testing.assert_allclose(prim["radius"], 10.0, rtol=5e-3)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name, make, want", [
    ("rounded", lambda: rounded_rectangle(80.0, 50.0, 12.0, 32), {"line": 4, "arc": 4}),
    ("slot", lambda: slot(30.0, 8.0, 64), {"line": 2, "arc": 2}),
    ("hexagon", lambda: hexagon(10.0), {"line": 6}),
    ("L", lambda: l_shape(8.0, 32), {"line": 6, "arc": 1}),
    ("chamfered", lambda: chamfered_rectangle(50.0, 30.0, 8.0), {"line": 8}),
    ("rectangle", lambda: rectangle(40.0, 25.0), {"line": 4}),
])
def test_noisy_shapes_keep_their_segments(name, make, want, seed):
    exact = make()
    prim = segment_loop(noisy(exact, seed=seed))
    types = check_chain(prim)
    assert {t: types.count(t) for t in set(types)} == want
    np.testing.assert_allclose(extent(prim), np.ptp(exact, axis=0), rtol=0.01)


@pytest.mark.parametrize("seed", [0, 1, 2, 4, 5, 6])
def test_noisy_short_line_between_fillets_is_kept(seed):
    # 25 x 60 with r = 7.5: the short sides' straight part is 10 long, which two larger arcs
    # cover within the noise; fewest pieces would take them, the score pays for the better fit
    prim = segment_loop(noisy(rounded_rectangle(25.0, 60.0, 7.5, 64), seed=seed))
    types = check_chain(prim)
    assert types.count("arc") == 4 and types.count("line") == 4
    np.testing.assert_allclose([s["radius"] for s in prim["segments"] if s["type"] == "arc"],
                               7.5, rtol=0.1)


def test_noisy_rounded_rectangle_dimensions():
    prim = segment_loop(noisy(rounded_rectangle(80.0, 50.0, 12.0, 32), seed=7))
    radii = [s["radius"] for s in prim["segments"] if s["type"] == "arc"]
    np.testing.assert_allclose(radii, 12.0, rtol=0.1)
    assert all(s["tangent"] for s in prim["segments"])
    assert prim["fit_error"] < 0.003 * 80 * 1.5


# ---------------------------------------------------------------------------- degenerate


def test_triangle_of_three_points_is_three_lines():
    prim = segment_loop([[0, 0], [4, 0], [0, 3]])
    assert check_chain(prim) == ["line"] * 3


@pytest.mark.parametrize("pts", [
    [[0, 0], [1, 1], [2, 2]],                      # zero area
    [[0, 0], [1, 0], [2, 0], [3, 0], [1.5, 0]],     # zero area, more points
    [[1, 1], [1, 1], [1, 1], [1, 1]],              # one point repeated
    [[0, 0], [1, 0], [1, 0], [0, 0]],              # duplicates, two distinct points
    [[0, 0], [1, 0]],                              # too few
])
def test_degenerate_loops_give_none(pts):
    assert segment_loop(pts) is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_scribble_is_not_a_circle(seed):
    # 200 random points joined in order: its "noise" is its size, no tolerance may swallow it
    p = np.random.default_rng(seed).normal(size=(200, 2))
    prim = segment_loop(p)
    assert prim is None or prim["type"] == "polygon"


def test_open_curve_gives_none():
    assert segment_loop(hexagon(), closed=False) is None


@pytest.mark.parametrize("pts, match", [
    (np.zeros((5, 3)), "shape"),
    ([[0, 0], [1, np.nan], [0, 1]], "non-finite"),
])
def test_bad_input_raises(pts, match):
    with pytest.raises(ValueError, match=match):
        segment_loop(pts)


def test_bad_tol_raises():
    with pytest.raises(ValueError, match="tol"):
        segment_loop(hexagon(), tol=-1.0)


def test_repeated_end_point_is_dropped():
    p = rounded_rectangle(60.0, 40.0, 8.0, 3)
    a, b = segment_loop(p), segment_loop(np.vstack([p, p[:1]]))
    assert kinds(a) == kinds(b)


def test_an_open_path_of_lines_and_an_arc():
    """segment_path: a line 45 along x, a quarter arc of radius 39, a line 20 along y, with
    noise: three pieces, tangent joins, the radius and the legs back; a wiggle no chain fits
    within the tolerance gives None."""
    import math

    from freecad_pcs.engine.segment import segment_path

    rng = np.random.default_rng(0)
    pts = [(x, 0.0) for x in np.linspace(0, 45, 20)]
    pts += [(45 + 39 * math.sin(t), 39 * (1 - math.cos(t)))
            for t in np.linspace(0, math.pi / 2, 30)[1:]]
    pts += [(84.0, 39.0 + y) for y in np.linspace(0, 20, 10)[1:]]
    p = np.array(pts) + rng.normal(0, 0.02, (len(pts), 2))
    r = segment_path(p, 0.1)
    assert [s["type"] for s in r["segments"]] == ["line", "arc", "line"]
    assert [s["tangent"] for s in r["segments"]] == [True, True, False]
    assert abs(r["segments"][1]["radius"] - 39.0) < 0.2
    assert np.allclose(r["segments"][0]["start"], [0, 0], atol=0.1)
    assert np.allclose(r["segments"][-1]["end"], [84, 59], atol=0.1)
    length = np.linalg.norm(np.subtract(r["segments"][0]["end"], r["segments"][0]["start"]))
    assert abs(length - 45.0) < 0.2
    for a, b in zip(r["segments"], r["segments"][1:]):
        assert a["end"] == b["start"]
    t = np.linspace(0, 1, 200)
    wiggle = np.stack([100 * t, 3 * np.sin(40 * t)], axis=1)
    assert segment_path(wiggle, 0.01) is None


def test_carriers_that_do_not_meet_are_bridged():
    """A stadium whose right end circle (r 0.9) misses both straight sides (y = +-1): the
    junctions of _chain lie on only one of the carriers they join, 0.1 off the other (the
    Sketcher's joins pulled such an arc off its fit, were rejected, and the loop was drawn as
    a polyline). _bridged ends each segment on its own carrier and joins the ends with a short
    line; a chain whose carriers meet is left as it is."""
    from freecad_pcs.engine import segment as sg

    def arc_pts(c, r, a0, a1):
        t = np.linspace(a0, a1, 12)
        return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])

    def chain(r_right):
        carriers = [
            ("line", np.array([0.0, -1.0]), np.array([1.0, 0.0]),
             np.column_stack([np.linspace(-1, 1, 12), np.full(12, -1.0)])),
            ("arc", np.array([1.0, 0.0]), r_right,
             arc_pts((1.0, 0.0), r_right, -math.pi / 2, math.pi / 2), True),
            ("line", np.array([0.0, 1.0]), np.array([-1.0, 0.0]),
             np.column_stack([np.linspace(1, -1, 12), np.full(12, 1.0)])),
            ("arc", np.array([-1.0, 0.0]), 1.0,
             arc_pts((-1.0, 0.0), 1.0, math.pi / 2, 3 * math.pi / 2), True),
        ]
        return carriers, sg._chain(carriers, 4.0, sg.TANGENT_DEG[1])

    carriers, segs = chain(0.9)
    # the junction is on the circle (the line's foot projected), 0.1 off the bottom side
    assert abs(segs[0]["end"][1] + 1.0) == pytest.approx(0.1, abs=1e-9)
    out = sg._bridged(carriers, segs, 4.0)
    assert [s["type"] for s in out] == ["line", "line", "arc", "line", "line", "arc"]
    for i, s in enumerate(out):
        assert s["end"] == out[(i + 1) % len(out)]["start"]
        if s["type"] == "arc":
            for key in ("start", "end"):
                d = np.linalg.norm(np.subtract(s[key], s["center"]))
                assert abs(d - s["radius"]) < 1e-12
    bridges = [s for s in out if s["type"] == "line"
               and np.linalg.norm(np.subtract(s["end"], s["start"])) < 0.2]
    assert len(bridges) == 2
    for b in bridges:
        assert np.linalg.norm(np.subtract(b["end"], b["start"])) == pytest.approx(0.1, abs=0.01)
    carriers, segs = chain(1.0)  # the sides touch the circle: nothing to bridge
    assert sg._bridged(carriers, segs, 4.0) == segs


@pytest.mark.parametrize("seed", range(6))
def test_a_wavy_scan_outline_at_a_loose_tolerance(seed):
    """A smooth wavy outline (three, five and seven lobes) with noise, segmented densely at a
    loose tolerance (compose's second try for a scan's outline): a closed chain of at most
    MAX_SEGMENTS lines and arcs whose arcs end on their circles (within the bridge
    tolerance), within the tolerance of the points."""
    from freecad_pcs.engine import segment as sg

    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 500, endpoint=False)
    r = (30 + 6 * np.cos(3 * t + rng.uniform(0, 6)) + 3 * np.sin(5 * t + rng.uniform(0, 6))
         + 1.5 * np.cos(7 * t))
    p = np.column_stack([r * np.cos(t), r * np.sin(t)]) + rng.normal(0, 0.08, (500, 2))
    size = float(np.ptp(p, axis=0).max())
    prim = segment_loop(p, tol=0.002 * size, dense_only=True)
    assert prim is not None and prim["type"] == "polygon"
    segs = prim["segments"]
    assert len(segs) <= sg.MAX_SEGMENTS
    for i, s in enumerate(segs):
        assert s["end"] == segs[(i + 1) % len(segs)]["start"]
        if s["type"] == "arc":
            for key in ("start", "end"):
                d = np.linalg.norm(np.subtract(s[key], s["center"]))
                assert abs(d - s["radius"]) <= sg.BRIDGE_TOL * size
    assert prim["fit_error"] <= 0.003 * size


def _loops_for_the_bound():
    """Exact tessellations (arcs of equal and unequal chords), a scan's noisy outlines and
    loops between the two."""
    out = [circle(), circle(chords=40), rounded_rectangle(40, 20, 5, chords=6),
           slot(30, 6), hexagon(), l_shape(), chamfered_rectangle(30, 20, 3), plate(),
           densify_lines(rounded_rectangle(40, 20, 5, chords=8), 4)]
    fine = rounded_rectangle(40, 20, 5, chords=64)
    for k, sigma in enumerate((1e-5, 3e-4, 3e-3, 1e-2)):
        out.append(noisy(fine, n=300, sigma=sigma, seed=k))
        out.append(noisy(plate(chords=24), n=120, sigma=sigma, seed=k + 7))
    return out


def test_the_vertex_method_bound_never_exceeds_its_pieces():
    from freecad_pcs.engine import segment as sg

    seen_above = 0
    for p in _loops_for_the_bound():
        v = sg._clean(np.asarray(p, dtype=np.float64), float(np.ptp(p, axis=0).max()))
        if sg.signed_area(v) < 0:
            v = v[::-1].copy()
        size = pf.profile_size(pf.resample_closed(v, 256))
        bound = sg._vertex_piece_bound(sg._chord_links(v)[1])
        got = sg._segment_vertices(v, sg.VERTEX_TOL * size, size)
        pieces = 1 if got is not None and got.get("type") == "circle" else (
            len(got["segments"]) if got is not None else math.inf)
        assert bound <= pieces
        seen_above += bound > sg.MAX_SEGMENTS_EXACT
    assert seen_above >= 4  # the noisy outlines are left to the dense method


def test_segment_loop_is_the_same_with_the_vertex_method_bound(monkeypatch):
    from freecad_pcs.engine import segment as sg

    loops = _loops_for_the_bound()
    with_bound = [segment_loop(p) for p in loops]
    monkeypatch.setattr(sg, "_vertex_piece_bound", lambda turn: 0)
    assert [segment_loop(p) for p in loops] == with_bound
