"""Design intent: measured values snapped to the round numbers a designer typed.

A CAD export's vertices are exact to float32 (a 10 mm hole comes back as 9.99999 or 10.00002);
a scan's to its noise. A value is replaced by the coarsest round number within its own
uncertainty: candidates are multiples of 1, 0.5, 0.1, 0.05, 0.01 and 0.005 of the part's unit
step (``unit_step``: 1 for a part 1 to 10,000 across, 0.001 for one under 1, so a part modelled
in metres snaps to 0.1 mm exactly as the same part in mm does), tried coarsest first. A value
farther than its uncertainty from every candidate is kept as measured: snapping never moves
geometry by more than the data can tell.

Many parts are designed in inches and exported in mm (a 1/4-20 screw: 6.35 mm, pitch
1.5875 mm), in inches or in metres. Their values are multiples of 1/64 in or 0.01 in, which
the metric steps turn into wrong round millimetres (1.5875 -> 1.59) or leave alone. Which
system a part was designed in is read off its values (:func:`choose_system`): a value that lies
on a coarse lattice (a multiple of 1/2 in) is strong evidence, one on a lattice finer than its
uncertainty none at all, and inch must explain several values clearly better than metric does
before the part is taken for inches. An inch part's values then try the inch steps first
(:data:`INCH_STEPS`), the metric ones after (a metric bolt in an inch part).

Repeated values (equal holes, equal pads) are first made one value: values within their
uncertainty of each other are replaced by their mean (:func:`unify`), then snapped once.
"""

from __future__ import annotations

import math

import numpy as np

#: Round steps tried, coarsest first, in units of :func:`unit_step`.
STEPS = (1.0, 0.5, 0.1, 0.05, 0.01, 0.005)

#: Round steps of a part designed in inches, in inches, coarsest first: fractions down to 1/64
#: and decimal inches (0.1, 0.01).
INCH_STEPS = (1.0, 0.5, 0.25, 0.125, 0.1, 1 / 16, 1 / 32, 1 / 64, 0.01)

#: One inch in the mesh's length unit: a mesh in mm, in inches, in metres.
INCH_SCALES = (25.4, 1.0, 0.0254)

#: Evidence (natural log of a likelihood ratio) by which inch must beat metric: 1000 to 1.
#: Random values reach a likelihood ratio of K by chance in at most 1/K of parts (Markov: its
#: mean is 1), so with the three scales tried at most 0.3 % of random parts are taken for inch.
INCH_MARGIN = math.log(1000.0)

#: Distinct values inch must explain clearly better than metric (by INCH_FAVOUR to 1 each),
#: among at least INCH_MIN_DISTINCT: one or two values (a 12.7 mm plate) prove nothing,
#: metric designers use 25.4 too.
INCH_MIN_VALUES = 2
INCH_MIN_DISTINCT = 3

#: ... and at least this share of the distinct values: a random value favours inch 8 to 1 by
#: chance about once in 30-40 (it lands on 1/64 in at a 2e-5 tolerance), so among 40 values
#: of which most are random positions two such hits are no proof.
INCH_MIN_SHARE = 0.1

#: Sizes (in inches) a part taken for inches may have: a mesh 14 units across is 14 in or
#: 14 mm, not 14 m (551 in); the scales that make it one are not tried.
INCH_SIZES = (0.1, 200.0)

#: The likelihood ratio by which a value must favour inch to count for INCH_MIN_VALUES.
INCH_FAVOUR = 8.0


def unit_step(size: float) -> float:
    """The part's round unit: 1 for a part 1 to 10,000 across (mm), 0.001 below (a part in
    metres: 0.1 mm steps), 1000 above."""
    size = abs(float(size))
    if not size > 0 or not math.isfinite(size):
        return 1.0
    if size < 1.0:
        return 1e-3
    return 1.0 if size < 1e4 else 1e3


def _digits(step: float, extra: int) -> int:
    """Decimals that keep a multiple of ``step`` exact (0.1 * 3 is 0.30000000000000004)."""
    return max(0, -int(math.floor(math.log10(step))) + extra)


def _candidates(unit: float, inch: float | None) -> list[tuple[float, int]]:
    """``(step, decimals)`` in the order tried: inch steps first for an inch part.

    Metric steps keep one decimal below the step (their multiples have no more); inch steps
    six (1/64 in is 0.396875 mm, 0.015625 in, 0.000396875 m).
    """
    out = [(s * inch, _digits(s * inch, 6)) for s in INCH_STEPS] if inch else []
    return out + [(s * unit, _digits(s * unit, 1)) for s in STEPS]


def snap_value(x: float, unit: float, tol: float, inch: float | None = None) -> float:
    """``x`` moved to the coarsest multiple of ``STEPS * unit`` within ``tol``, else ``x``.

    With ``inch`` (one inch in the mesh's unit) the multiples of ``INCH_STEPS * inch`` are
    tried first.
    """
    x = float(x)
    if not math.isfinite(x) or not tol > 0:
        return x
    for step, digits in _candidates(unit, inch):
        r = round(x / step) * step
        if abs(r - x) <= tol:
            return round(r, digits)
    return x


def lattice_evidence(x: float, tol: float, steps) -> float:
    """How much likelier ``x`` is as a designer's round number on ``steps`` than at random.

    A value drawn from the multiples of a step ``s`` (each step equally likely) and measured to
    within ``tol`` lands in a window of ``2 tol`` around one of them; a random value does so
    with chance ``2 tol / s``. The ratio summed over the steps ``x`` lies on, ``s / (2 tol)``
    each, divided by the number of steps (a system with more steps explains more by chance).
    Steps finer than ``4 tol`` are left out: every value lies on them.
    """
    x = abs(float(x))
    if not tol > 0 or not math.isfinite(x):
        return 0.0
    r = 0.0
    for s in steps:
        if s >= 4 * tol and abs(x - round(x / s) * s) <= tol:
            r += s / (2 * tol)
    return r / len(steps)


def choose_system(values, tols, size: float) -> dict:
    """The part's unit system read off its values: metric, or inch at one of three scales.

    Every distinct non-zero value (repeats are one design decision, zero lies on every
    lattice) scores ``log((1 + R_inch) / (1 + R_metric))`` with ``R`` the
    :func:`lattice_evidence` (the 1 is the value being random). Inch at the best of
    :data:`INCH_SCALES` (those that make the part :data:`INCH_SIZES` inches across) wins when
    its total beats metric by :data:`INCH_MARGIN`, there are :data:`INCH_MIN_DISTINCT`
    distinct values and at least :data:`INCH_MIN_VALUES` of them (and :data:`INCH_MIN_SHARE`)
    favour inch by :data:`INCH_FAVOUR` to 1 each (a quarter-mm value, 1.25, favours
    inches-in-an-inch-mesh only 5 to 1: metric pitches must not make a mm part inch).
    Returns ``{"system", "inch", "evidence", "inch_values"}`` (``inch``: one inch in the
    mesh's unit, or None).
    """
    unit = unit_step(size)
    v = np.abs(np.asarray(values, dtype=np.float64).ravel())
    t = np.broadcast_to(np.asarray(tols, dtype=np.float64), v.shape)
    keep = np.isfinite(v) & (t > 0) & (v > t)
    v, t = v[keep], t[keep]
    # distinct values: sorted, a new one where the gap exceeds the larger tolerance
    order = np.argsort(v)
    v, t = v[order], t[order]
    if len(v):
        new = np.concatenate([[True], np.diff(v) > np.maximum(t[1:], t[:-1])])
        v, t = v[new], t[new]
    metric = [1.0 + lattice_evidence(x, tx, [s * unit for s in STEPS]) for x, tx in zip(v, t)]
    best = {"system": "metric", "inch": None, "evidence": 0.0, "inch_values": 0}
    for inch in INCH_SCALES:
        if not INCH_SIZES[0] <= size / inch <= INCH_SIZES[1]:
            continue
        ratio = np.array([(1.0 + lattice_evidence(x, tx, [s * inch for s in INCH_STEPS])) / m
                          for x, tx, m in zip(v, t, metric)])
        if not len(ratio):
            break
        ev = float(np.sum(np.log(ratio)))
        n = int(np.count_nonzero(ratio >= INCH_FAVOUR))
        if ev > best["evidence"]:
            best.update(evidence=ev, inch_values=n, inch=inch)
    if (best["evidence"] >= INCH_MARGIN
            and best["inch_values"] >= max(INCH_MIN_VALUES, INCH_MIN_SHARE * len(v))
            and len(v) >= INCH_MIN_DISTINCT):
        best["system"] = "inch"
    else:
        best["inch"] = None
    best["evidence"] = round(best["evidence"], 2)
    return best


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


class Recorder:
    """A first pass standing in for :class:`Snapper`: returns every value unchanged and keeps
    it with its tolerance, so the unit system can be chosen from all of them before any
    snaps."""

    def __init__(self, tol: float):
        self.tol = float(tol)
        self.values: list[float] = []
        self.tols: list[float] = []

    def __call__(self, x: float, tol: float | None = None) -> float:
        self.note(x, tol)
        return x

    def note(self, x: float, tol: float | None = None) -> None:
        """Keep ``x`` as evidence only (a length that follows from two snapped ends)."""
        self.values.append(float(x))
        self.tols.append(self.tol if tol is None else float(tol))


class Snapper:
    """Snaps the values of one model; counts what it changed (for the report).

    ``values`` / ``tols`` (a :class:`Recorder`'s) choose the unit system; without them the
    part is metric.
    """

    def __init__(self, size: float, tol: float, values=None, tols=None):
        self.unit = unit_step(size)
        self.tol = float(tol)
        self.system = {"system": "metric", "inch": None, "evidence": 0.0, "inch_values": 0}
        if values is not None and len(values):
            self.system = choose_system(values, self.tol if tols is None else tols, size)
        self.inch = self.system["inch"]
        self.snapped = 0
        self.kept = 0
        self.max_change = 0.0

    def __call__(self, x: float, tol: float | None = None) -> float:
        t = self.tol if tol is None else float(tol)
        y = snap_value(x, self.unit, t, self.inch)
        if y != x:
            self.snapped += 1
            self.max_change = max(self.max_change, abs(y - float(x)))
        else:
            self.kept += 1
        return y

    def note(self, x: float, tol: float | None = None) -> None:
        """Evidence for the unit system only (see :class:`Recorder`): nothing to snap."""

    def summary(self) -> dict:
        """``unit``: the metric round unit; ``system``: "metric" or "inch"; ``inch``: one inch
        in the mesh's unit (None for metric); ``evidence``: the log-likelihood lead of inch
        over metric; ``inch_values``: the distinct values favouring inch."""
        return {"unit": self.unit, "system": self.system["system"], "inch": self.inch,
                "evidence": self.system["evidence"], "inch_values": self.system["inch_values"],
                "tolerance": self.tol, "snapped": self.snapped, "kept": self.kept,
                "max_change": self.max_change}
