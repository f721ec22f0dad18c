"""Design intent: measured values snapped to the round numbers a designer typed.

A CAD export's vertices are exact to float32 (a 10 mm hole comes back as 9.99999 or 10.00002);
a scan's to its noise. A value is replaced by the coarsest round number within its own
uncertainty: candidates are multiples of 1, 0.5, 0.1, 0.05, 0.01 and 0.005 of the part's unit
step (``unit_step``: 1 for a part 1 to 10,000 across, 0.001 for one under 1, so a part modelled
in metres snaps to 0.1 mm exactly as the same part in mm does), tried coarsest first. A value
farther than its uncertainty from every candidate is kept as measured: snapping never moves
geometry by more than the data can tell.

Repeated values (equal holes, equal pads) are first made one value: values within their
uncertainty of each other are replaced by their mean (:func:`unify`), then snapped once.
"""

from __future__ import annotations

import math

import numpy as np

#: Round steps tried, coarsest first, in units of :func:`unit_step`.
STEPS = (1.0, 0.5, 0.1, 0.05, 0.01, 0.005)


def unit_step(size: float) -> float:
    """The part's round unit: 1 for a part 1 to 10,000 across (mm), 0.001 below (a part in
    metres: 0.1 mm steps), 1000 above."""
    size = abs(float(size))
    if not size > 0 or not math.isfinite(size):
        return 1.0
    if size < 1.0:
        return 1e-3
    return 1.0 if size < 1e4 else 1e3


def snap_value(x: float, unit: float, tol: float) -> float:
    """``x`` moved to the coarsest multiple of ``STEPS * unit`` within ``tol``, else ``x``."""
    x = float(x)
    if not math.isfinite(x) or not tol > 0:
        return x
    for s in STEPS:
        step = s * unit
        r = round(x / step) * step
        if abs(r - x) <= tol:
            # keep the round value's digits (0.1 * 3 is 0.30000000000000004)
            digits = max(0, -int(math.floor(math.log10(step))) + 1)
            return round(r, digits)
    return x


def unify(values, tol: float) -> np.ndarray:
    """Values within ``tol`` of each other (chained, sorted) replaced by their group's mean."""
    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2:
        return v.copy()
    order = np.argsort(v)
    out = v.copy()
    groups = np.split(order, np.flatnonzero(np.diff(v[order]) > tol) + 1)
    for g in groups:
        if len(g) > 1 and np.ptp(v[g]) <= 2 * tol:
            out[g] = v[g].mean()
    return out


class Snapper:
    """Snaps the values of one model; counts what it changed (for the report)."""

    def __init__(self, size: float, tol: float):
        self.unit = unit_step(size)
        self.tol = float(tol)
        self.snapped = 0
        self.kept = 0
        self.max_change = 0.0

    def __call__(self, x: float, tol: float | None = None) -> float:
        t = self.tol if tol is None else float(tol)
        y = snap_value(x, self.unit, t)
        if y != x:
            self.snapped += 1
            self.max_change = max(self.max_change, abs(y - float(x)))
        else:
            self.kept += 1
        return y

    def summary(self) -> dict:
        return {"unit": self.unit, "tolerance": self.tol, "snapped": self.snapped,
                "kept": self.kept, "max_change": self.max_change}
