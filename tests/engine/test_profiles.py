"""Profile resampling, alignment, B-splines in FreeCAD's form, primitives (issue 4)."""

import math

import numpy as np
import pytest
from scipy.interpolate import splev, splprep

from freecad_pcs.engine import profiles as pf


def _circle(r=10.0, n=100, centre=(3.0, 1.0), phase=0.0):
    t = phase + np.arange(n) / n * 2 * math.pi
    return np.column_stack([centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)])


def _polygon(corners, n=400):
    return pf.resample_closed(np.asarray(corners, dtype=float), n)


def _rectangle(w, h, angle=0.0, n=400):
    c = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    return _polygon(c @ rot.T, n)


def _slot(length, r, n=400):
    th = np.linspace(-math.pi / 2, math.pi / 2, 60)
    right = np.column_stack([length / 2 + r * np.cos(th), r * np.sin(th)])
    left = np.column_stack([-length / 2 - r * np.cos(th), -r * np.sin(th)])
    return pf.resample_closed(np.vstack([right, left]), n)


# ---------------------------------------------------------------------------- resampling


def test_resample_closed_is_equally_spaced_from_start():
    sq = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], float)
    r = pf.resample_closed(sq, 8, start=2.0)
    np.testing.assert_allclose(r[0], [2, 0])
    np.testing.assert_allclose(r[1], [4, 0])
    seg = np.linalg.norm(np.diff(np.vstack([r, r[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(seg[[0, 2, 4, 6]], 2.0)


def test_resample_rejects_a_single_point():
    with pytest.raises(ValueError, match="at least 2 points"):
        pf.resample_closed(np.zeros((1, 2)))


def test_plane_round_trip():
    rng = np.random.default_rng(0)
    n = pf.unit([1.0, 2.0, 2.0])
    x = pf.default_xdir(n)
    assert abs(x @ n) < 1e-12
    o = rng.normal(size=3)
    p2 = rng.normal(size=(20, 2))
    np.testing.assert_allclose(pf.to_plane(pf.from_plane(p2, o, n, x), o, n, x), p2,
                               atol=1e-12)


# ---------------------------------------------------------------------------- alignment


@pytest.mark.parametrize("reverse", [False, True])
def test_align_closed_recovers_start_and_direction(reverse):
    ref = pf.align_closed(_rectangle(40, 20, 0.1))
    # the same curve starting elsewhere (and clockwise): alignment undoes both
    p = np.roll(_rectangle(40, 20, 0.1), 137, axis=0)
    if reverse:
        p = p[::-1]
    a = pf.align_closed(p, ref)
    assert pf.signed_area(a) > 0
    assert np.abs(a - ref).max() < 0.05


def test_align_closed_sub_sample_shift_on_a_scaled_copy():
    # a loft: a smaller profile at a fractional offset still starts at the same angle
    ref = pf.align_closed(_circle(10, 300, (0, 0)))
    small = _circle(6, 300, (0, 0), phase=0.37 * 2 * math.pi / 256)
    a = pf.align_closed(small, ref)
    ang = math.atan2(a[0, 1], a[0, 0]) - math.atan2(ref[0, 1], ref[0, 0])
    assert abs(ang) < 0.2 * 2 * math.pi / 256


def test_canonical_start_is_on_the_plus_x_ray():
    a = pf.align_closed(_circle(5, 77, (2, -1), phase=1.0))
    np.testing.assert_allclose(a[0], [7, -1], atol=0.02)


def test_procrustes_2d_of_similar_profiles():
    a = pf.resample_closed(_rectangle(40, 20), 128)
    ang = math.radians(12)
    rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    b = 2.5 * a @ rot.T + [3, 4]
    d, angle, scale = pf.procrustes_2d(a, b)
    assert d < 1e-12
    assert angle == pytest.approx(12.0)
    assert scale == pytest.approx(2.5)
    d2, _, _ = pf.procrustes_2d(a, pf.resample_closed(_circle(10, 200), 128))
    assert d2 > 0.01


# ---------------------------------------------------------------------------- B-splines


def test_periodic_bspline_in_freecad_form_evaluates_to_the_profile():
    profs = np.stack([pf.align_closed(_circle(10, 200)), pf.align_closed(_circle(6, 200))])
    bss = pf.fit_bspline_profiles(profs, closed=True)
    n = profs.shape[1]
    for bs, prof in zip(bss, profs):
        m = len(bs["poles2d"])
        # FreeCAD convention for periodic curves: m + 1 distinct knots, all multiplicity 1
        assert bs["periodic"] and bs["degree"] == 3
        assert len(bs["knots"]) == m + 1 and bs["mults"] == [1] * (m + 1)
        assert bs["knots"][0] == 0.0 and bs["knots"][-1] == 1.0
        pts = pf.bspline_to_scipy(bs)(np.arange(n) / n)
        err = np.sqrt(((pts - prof) ** 2).sum(1).mean())
        assert err == pytest.approx(bs["fit_error"], rel=1e-6, abs=1e-12)
        assert err < pf.BSPLINE_TOL * pf.profile_size(prof)
    # one knot vector for the set
    assert bss[0]["knots"] == bss[1]["knots"]


def test_periodic_bspline_is_closed_and_smooth_at_the_seam():
    bs = pf.fit_bspline_profiles(pf.align_closed(_rectangle(40, 20))[None], True)[0]
    spl = pf.bspline_to_scipy(bs)
    np.testing.assert_allclose(spl(0.0), spl(1.0), atol=1e-9)
    np.testing.assert_allclose(spl(0.0, 1), spl(1.0, 1), atol=1e-6)
    np.testing.assert_allclose(spl(0.0, 2), spl(1.0, 2), atol=1e-4)


def test_open_bspline_is_clamped():
    prof = pf.resample_open(_circle(10, 200)[:120], 100)
    bs = pf.fit_bspline_profiles(prof[None], closed=False, n_poles=12)[0]
    assert not bs["periodic"]
    assert bs["mults"][0] == bs["mults"][-1] == 4
    assert len(bs["poles2d"]) == sum(bs["mults"]) - 3 - 1 == 12
    spl = pf.bspline_to_scipy(bs)
    np.testing.assert_allclose(spl(0.0), prof[0], atol=0.05)
    np.testing.assert_allclose(spl(1.0), prof[-1], atol=0.05)


@pytest.mark.parametrize("per", [0, 1])
def test_splprep_conversion_round_trip(per):
    pts = _circle(10, 40) + np.random.default_rng(1).normal(0, 0.05, (40, 2))
    data = np.vstack([pts, pts[:1]]) if per else pts
    tck, _ = splprep(data.T, s=0.1, per=per, quiet=2)
    bs = pf.tck_to_bspline(*tck, periodic=bool(per))
    if per:
        assert len(bs["poles"]) == sum(bs["mults"][:-1])
    else:
        assert len(bs["poles"]) == sum(bs["mults"]) - bs["degree"] - 1
    u = np.linspace(0, 1, 101)
    np.testing.assert_allclose(pf.bspline_to_scipy(bs)(u), np.array(splev(u, tck)).T,
                               atol=1e-10)


def test_bspline_to_scipy_rejects_inconsistent_blocks():
    bs = {"degree": 3, "poles2d": [[0, 0]] * 5, "knots": [0, 1], "mults": [4, 4],
          "periodic": False}
    with pytest.raises(ValueError, match="poles do not match"):
        pf.bspline_to_scipy(bs)
    bs = {"degree": 3, "poles2d": [[0, 0]] * 5, "knots": [0, 0.5, 1], "mults": [1, 1, 1],
          "periodic": True}
    with pytest.raises(ValueError, match="periodic"):
        pf.bspline_to_scipy(bs)


def test_fit_bspline_profiles_checks_shape():
    with pytest.raises(ValueError, match="shape"):
        pf.fit_bspline_profiles(np.zeros((10, 2)), True)


# ---------------------------------------------------------------------------- primitives


def test_circle_fit_on_a_short_noisy_arc():
    rng = np.random.default_rng(2)
    t = np.linspace(0, 1.0, 60)
    p = np.column_stack([5 + 20 * np.cos(t), -3 + 20 * np.sin(t)]) + rng.normal(0, 0.02,
                                                                                  (60, 2))
    c, r, rms = pf.fit_circle_2d(p)
    np.testing.assert_allclose(c, [5, -3], atol=0.2)
    assert r == pytest.approx(20, rel=0.01)
    assert rms < 0.03


def test_primitive_circle():
    prim = pf.fit_primitive(_circle(10, 100))
    assert prim["type"] == "circle"
    assert prim["radius"] == pytest.approx(10, rel=0.002)
    np.testing.assert_allclose(prim["center2d"], [3, 1], atol=0.01)


@pytest.mark.parametrize("angle", [0.0, 0.3])
def test_primitive_rectangle(angle):
    prim = pf.fit_primitive(_rectangle(40, 20, angle))
    assert prim["type"] == "polygon" and prim["name"] == "rectangle"
    assert [s["type"] for s in prim["segments"]] == ["line"] * 4
    assert prim["width"] == pytest.approx(40, rel=1e-3)
    assert prim["height"] == pytest.approx(20, rel=1e-3)
    assert prim["angle"] == pytest.approx(math.degrees(angle), abs=0.1)
    segs = prim["segments"]
    for a, b in zip(segs, segs[1:] + segs[:1], strict=True):
        assert a["end"] == b["start"]


def test_primitive_noisy_square():
    p = _rectangle(20, 20) + np.random.default_rng(0).normal(0, 0.05, (400, 2))
    prim = pf.fit_primitive(p)
    assert prim["name"] == "rectangle"
    assert prim["width"] == pytest.approx(20, rel=0.01)
    assert prim["height"] == pytest.approx(20, rel=0.01)


def test_primitive_slot():
    prim = pf.fit_primitive(_slot(30, 5))
    assert prim["name"] == "slot"
    assert sorted(s["type"] for s in prim["segments"]) == ["arc", "arc", "line", "line"]
    assert prim["width"] == pytest.approx(40, rel=0.01)
    assert prim["height"] == pytest.approx(10, rel=0.01)
    for s in prim["segments"]:
        if s["type"] == "arc":
            assert s["radius"] == pytest.approx(5, rel=0.01)
            assert s["ccw"]  # the profile runs counter-clockwise


def test_primitive_l_shape():
    corners = [[0, 0], [30, 0], [30, 10], [10, 10], [10, 25], [0, 25]]
    prim = pf.fit_primitive(_polygon(corners, 300))
    assert prim["name"] == "polygon"
    assert [s["type"] for s in prim["segments"]] == ["line"] * 6
    got = np.array([s["start"] for s in prim["segments"]])
    for c in corners:
        assert np.linalg.norm(got - c, axis=1).min() < 0.05


def test_no_primitive_for_a_free_curve_or_an_open_profile():
    t = np.arange(300) / 300 * 2 * math.pi
    r = 10 + 2 * np.cos(3 * t) + 1.0 * np.sin(5 * t)
    blob = np.column_stack([r * np.cos(t), r * np.sin(t)])
    assert pf.fit_primitive(blob) is None
    assert pf.fit_primitive(_circle(10, 100)[:50], closed=False) is None


def test_make_profile_block():
    prof = pf.align_closed(_circle(10, 100))
    bs = pf.fit_bspline_profiles(prof[None], True)[0]
    block = pf.make_profile(prof, [0, 0, 5], [0, 0, 1], [1, 0, 0], True, bs,
                            pf.fit_primitive(prof))
    assert len(block["points2d"]) == pf.N_PROFILE_POINTS
    assert block["plane"]["normal"] == [0.0, 0.0, 1.0]
    assert block["primitive"]["type"] == "circle"
