"""Design intent: values snapped to round numbers within their uncertainty (engine/snap.py)."""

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
