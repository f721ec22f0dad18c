"""Export the sets' sections, resampled, as CSV and JSON (the paper's Sec. 7.3 hand-over).

Each section is resampled to ``n_points`` points equally spaced by arc length (the engine's
``resample_polyline``); within a set, sections follow the set's trajectory order (``order``)
when it has one, and each is aligned to the previous one: same direction and, when closed,
the start point nearest the previous start. That is what a CAD loft through the points wants
(equal counts, even spacing, points of neighbouring sections along common iso-parameter
lines).

CSV columns: ``set_id, section_id, point_index, x, y, z``. JSON::

    {"format": "freecad-pcs-sections", "version": 1, "n_points": n,
     "sets": [{"id", "kind", "material",
               "sections": [{"id", "closed", "points": [[x, y, z], ...]}]}]}

The source is a PcsAnalysis object (its chosen sets) or a result dict (``result.json``).
"""

from __future__ import annotations

import csv
import json

import numpy as np

from freecad_pcs.cad import objects


def _source(analysis_or_result) -> tuple[list, list]:
    if isinstance(analysis_or_result, dict):
        doc = analysis_or_result
        return doc.get("sections", []), doc.get("sets", [])
    if hasattr(analysis_or_result, "to_dict"):  # a PcsResult
        doc = analysis_or_result.to_dict(include_timings=False)
        return doc["sections"], doc["sets"]
    return (objects.result_dict(analysis_or_result).get("sections", []),
            objects.active_sets(analysis_or_result))


def _align(points: np.ndarray, previous: np.ndarray | None, closed: bool) -> np.ndarray:
    """Orient (and, closed, roll) a resampled section to best match ``previous``."""
    if previous is None or len(previous) != len(points):
        return points
    best, best_cost = points, np.inf
    for cand in (points, points[::-1]):
        if closed:
            shift = int(np.argmin(np.linalg.norm(cand - previous[0], axis=1)))
            cand = np.roll(cand, -shift, axis=0)
        cost = float(np.sum((cand - previous) ** 2))
        if cost < best_cost:
            best, best_cost = cand, cost
    return best


def resampled_sections(analysis_or_result, n_points: int = 100, set_ids=None,
                       align: bool = True) -> list[dict]:
    """Return ``[{"id", "kind", "material", "sections": [{"id", "closed", "points"}]}]``.

    ``points`` are ``(n_points, 3)`` arrays. ``set_ids`` (default all) selects sets.
    """
    from freecad_pcs.engine.similarity import resample_polyline

    if int(n_points) < 2:
        raise ValueError(f"n_points must be >= 2, got {n_points}")
    sections, sets = _source(analysis_or_result)
    wanted = None if set_ids is None else {int(i) for i in set_ids}
    out = []
    for st in sets:
        if wanted is not None and int(st["id"]) not in wanted:
            continue
        order = [i for i in (st.get("order") or []) if i in set(st.get("section_ids", []))]
        ids = order or list(st.get("section_ids", []))
        rows, previous = [], None
        for sid in ids:
            if not 0 <= sid < len(sections):
                continue
            s = sections[sid]
            pts = np.asarray(s.get("points") or [], dtype=np.float64).reshape(-1, 3)
            if len(pts) < 2:
                continue
            closed = bool(s.get("closed"))
            r = resample_polyline(pts, int(n_points), closed)
            if align:
                r = _align(r, previous, closed)
                previous = r
            rows.append({"id": int(sid), "closed": closed, "points": r})
        out.append({"id": int(st["id"]), "kind": st.get("kind", "unknown"),
                    "material": st.get("material", "unknown"), "sections": rows})
    return out


def export_csv(path, analysis_or_result, n_points: int = 100, set_ids=None,
               align: bool = True) -> int:
    """Write the resampled sections as CSV; return the number of point rows written."""
    count = 0
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["set_id", "section_id", "point_index", "x", "y", "z"])
        for st in resampled_sections(analysis_or_result, n_points, set_ids, align):
            for sec in st["sections"]:
                for k, p in enumerate(sec["points"]):
                    w.writerow([st["id"], sec["id"], k] + [f"{float(c):.9g}" for c in p])
                    count += 1
    return count


def export_json(path, analysis_or_result, n_points: int = 100, set_ids=None,
                align: bool = True) -> dict:
    """Write the resampled sections as JSON; return the document written."""
    sets = resampled_sections(analysis_or_result, n_points, set_ids, align)
    doc = {"format": "freecad-pcs-sections", "version": 1, "n_points": int(n_points),
           "sets": [{**st, "sections": [{"id": s["id"], "closed": s["closed"],
                                         "points": np.round(s["points"], 9).tolist()}
                                        for s in st["sections"]]} for st in sets]}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")
    return doc
