"""Design intent: values snapped to round numbers within their uncertainty (engine/snap.py)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from freecad_pcs.engine import snap


@pytest.mark.parametrize("size, unit", [(100.0, 1.0), (356.0, 1.0), (12.0, 1.0), (5.0, 1.0),
                                        (0.04, 1e-3), (0.23, 1e-3), (5000.0, 1.0),
                                        (50000.0, 1000.0)])
def test_unit_step_follows_the_scale(size, unit):
    assert snap.unit_step(size) == pytest.approx(unit)


@pytest.mark.parametrize("x, tol, want", [
    (9.99999, 1e-3, 10.0),       # float32 noise of a 10 mm hole
    (10.00002, 1e-3, 10.0),
    (4.4998, 1e-3, 4.5),          # half units
    (12.34, 1e-4, 12.34),         # a designer's own value: kept, not rounded to 12.3
    (12.3449, 1e-3, 12.345),      # 0.005 steps
    (89.7, 0.01, 89.7),           # farther than its uncertainty from 90: kept
    (89.99, 0.05, 90.0),
])
def test_snap_value(x, tol, want):
    assert snap.snap_value(x, 1.0, tol) == pytest.approx(want, abs=1e-12)


def test_metres_snap_like_millimetres():
    unit = snap.unit_step(0.04)
    assert snap.snap_value(0.0059999, unit, 2e-7) == pytest.approx(0.006, abs=1e-15)
    assert snap.snap_value(5.9999, snap.unit_step(40.0), 2e-4) == pytest.approx(6.0)


def test_unify_makes_equal_holes_one_value():
    r = snap.unify([3.999, 4.001, 4.0005, 6.0], 0.01)
    assert_allclose(r[:3], [4.000166666] * 3, rtol=1e-6)
    assert r[3] == 6.0
    # values farther apart than the tolerance stay apart
    assert list(snap.unify([4.0, 4.5], 0.01)) == [4.0, 4.5]


def test_snapper_counts():
    s = snap.Snapper(100.0, 1e-3)
    assert s(9.9999) == 10.0 and s(12.3437) == 12.3437
    out = s.summary()
    assert out["snapped"] == 1 and out["kept"] == 1
    assert out["max_change"] == pytest.approx(1e-4)


# --- the unit system: inch parts (issue 11) -------------------------------------------------

#: A 12 in disc 1/2 in thick with 1/4-20 screws, in mm: 1/2, 1/4, 1/8, 1, 12 and 1/16 in.
INCH_MM = [12.7, 6.35, 3.175, 25.4, 304.8, 1.5875]
METRIC_MM = [10.0, 20.0, 2.5, 7.0, 15.3, 42.0]


def _f32(values) -> list[float]:
    """The values as a float32 export stores them (9.99999 for 10)."""
    return [float(x) for x in np.asarray(values, dtype=np.float32)]


def _snap_all(values, size, rel_tol=2e-5):
    tol = rel_tol * size
    sn = snap.Snapper(size, tol, values)
    return [sn(x) for x in values], sn.summary()


@pytest.mark.parametrize("scale, size", [(1.0, 431.0), (1 / 25.4, 431.0 / 25.4),
                                         (1e-3, 0.431)])
def test_an_inch_part_snaps_to_inch_values(scale, size):
    want = [x * scale for x in INCH_MM]
    measured = _f32(want)
    assert measured != want  # float32 noise is there to remove
    got, rep = _snap_all(measured, size)
    assert rep["system"] == "inch"
    assert rep["inch"] == pytest.approx(25.4 * scale)
    assert got == pytest.approx(want, rel=1e-12, abs=1e-15)
    # 1.5875 (1/16 in) is exactly that, not the rounded 1.59 the metric steps give
    assert got[5] == pytest.approx(1.5875 * scale, rel=1e-12)
    if scale == 1.0:
        assert snap.snap_value(measured[5], 1.0, 2e-5 * size) == 1.59


def test_a_metric_part_stays_metric_and_snaps_as_before():
    measured = _f32(METRIC_MM)
    size = 60.0
    got, rep = _snap_all(measured, size)
    assert rep["system"] == "metric" and rep["inch"] is None
    assert got == METRIC_MM
    assert got == [snap.snap_value(x, 1.0, 2e-5 * size) for x in measured]


@pytest.mark.parametrize("values", [[12.7], [25.4], [12.7, 25.4], [6.35, 3.175], [1.5875, 304.8]])
def test_one_or_two_values_never_make_a_part_inch(values):
    got, rep = _snap_all(_f32(values), 300.0)
    assert rep["system"] == "metric"
    # and they snap as metric would (12.7 is a round mm value too)
    assert got == [snap.snap_value(x, 1.0, 6e-3) for x in _f32(values)]


def test_random_values_stay_metric_and_as_measured():
    """Random values are metric but for rare coincidences: inch must lead 1000 to 1, which
    chance does in under 1 % of parts (two in 300 in this sample: one has a 126.997 and an
    88.899, 5 in and 3 1/2 in to 0.003, beside a 1/64 in)."""
    rng = np.random.default_rng(11)
    flipped = 0
    for _ in range(300):
        size = float(rng.uniform(10.0, 600.0))
        v = list(rng.uniform(0.5, size, int(rng.integers(3, 40))))
        flipped += snap.choose_system(v, 2e-5 * size, size)["system"] == "inch"
    assert flipped <= 3
    # with an uncertainty far below the finest step nothing moves
    v = list(rng.uniform(0.5, 300.0, 30))
    got, rep = _snap_all(v, 300.0, rel_tol=1e-9)
    assert rep["system"] == "metric" and got == v


def test_quarter_millimetres_do_not_make_a_metric_part_inch():
    """M8 and M12 pitches (1.25, 1.75), 0.75 mm fine pitch, 3.75 and 6.25 mm: multiples of
    1/4 that a part in an inch mesh would have too. Together they favour inch (the total
    lead is past the margin), but none by INCH_FAVOUR to 1, so the part stays metric."""
    values = _f32([1.25, 1.75, 0.75, 6.25, 3.75, 2.25, 8.0, 12.0])
    rep = snap.choose_system(values, 2e-5 * 50.0, 50.0)
    assert rep["evidence"] > snap.INCH_MARGIN
    assert rep["system"] == "metric" and rep["inch_values"] == 0


def test_coarse_lattices_are_stronger_evidence():
    tol = 1e-3
    half_inch = snap.lattice_evidence(12.7, tol, [s * 25.4 for s in snap.INCH_STEPS])
    sixty_fourth = snap.lattice_evidence(13 * 0.396875, tol, [s * 25.4 for s in snap.INCH_STEPS])
    assert half_inch > 10 * sixty_fourth > 0
    # a step finer than the uncertainty is no evidence
    assert snap.lattice_evidence(1.5875, 0.5, [s * 25.4 for s in snap.INCH_STEPS]) == 0.0


def test_snap_features_decides_the_system_from_all_values():
    """A plate 1/2 in thick with 1/4 in and 1/8 in holes at round inch positions, in mm: the
    radii and centres snap to inches, the thickness (a length noted as evidence) stays 12.7."""
    from freecad_pcs.engine.compose import snap_features

    def circle(r, c):
        return {"primitive": {"type": "circle", "radius": r, "center2d": c, "fit_error": 0.0}}

    plane = {"normal": [0.0, 0.0, 1.0], "xdir": [1.0, 0.0, 0.0], "origin": [0.0, 0.0, 0.0]}
    loops = [circle(3.1750002, [25.400001, 12.699999]), circle(1.5874999, [50.799999, 19.05]),
             circle(1.5875001, [76.200003, 19.050001])]
    feats = [{"type": "extrude", "plane": plane, "length": 12.700001, "loops": loops}]
    rep = snap_features(feats, 100.0)
    assert rep["system"] == "inch" and rep["inch"] == 25.4
    prims = [lp["primitive"] for lp in feats[0]["loops"]]
    assert [p["radius"] for p in prims] == [3.175, 1.5875, 1.5875]
    assert [p["center2d"] for p in prims] == [[25.4, 12.7], [50.8, 19.05], [76.2, 19.05]]
    assert feats[0]["length"] == pytest.approx(12.7, abs=1e-12)
    # one such hole in a metric plate is metric: 1.5875 is 0.0025 from 1.59, farther than its
    # uncertainty (0.002), and is kept as measured
    feats_m = [{"type": "extrude", "plane": dict(plane), "length": 12.700001,
                "loops": [circle(1.5874999, [50.000001, 20.0])]}]
    rep_m = snap_features(feats_m, 100.0)
    assert rep_m["system"] == "metric"
    prim = feats_m[0]["loops"][0]["primitive"]
    assert prim["radius"] == 1.5874999 and prim["center2d"] == [50.0, 20.0]
