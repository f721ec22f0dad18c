"""The one result object (:class:`PcsResult`) and its versioned JSON document.

``result.json`` (schema_version 1) holds the blocks named in DESIGN.md: ``mesh``, ``params``,
``sections``, ``sets``, ``alternatives``, ``timings``; plus ``summary``. Everything the FreeCAD
layer needs is in it, so reopening a document never recomputes the engine.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from freecad_pcs.engine.types import Section

SCHEMA_VERSION = 1


@dataclass
class PcsResult:
    """Everything the engine found for one mesh.

    Attributes
    ----------
    sections : list of Section
    outlier : (N,) bool, one flag per section
    labels : (N,) int, the set of each section, -1 for outliers / unassigned
    sets : list of dict, one per set (``id``, ``section_ids``, ``kind``, ``params``,
        ``material``, ``ambiguous_with``, ``color``...)
    alternatives : list of dict (``n_sets``, ``silhouette``, ``labels``)
    model : dict or None
        The whole-part composition (MODEL block: bodies of ordered add / cut features), or
        None when the compose stage did not run.
    """

    mesh: dict
    params: dict
    sections: list
    outlier: np.ndarray | None = None
    labels: np.ndarray | None = None
    sets: list = field(default_factory=list)
    alternatives: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    model: dict | None = None

    def __post_init__(self):
        n = len(self.sections)
        if self.outlier is None:
            self.outlier = np.zeros(n, dtype=bool)
        if self.labels is None:
            self.labels = np.full(n, -1, dtype=np.int64)
        self.outlier = np.asarray(self.outlier, dtype=bool)
        self.labels = np.asarray(self.labels, dtype=np.int64)

    # -- JSON ---------------------------------------------------------------------------
    def to_dict(self, include_timings: bool = True, sections: bool = True) -> dict:
        """The result as plain JSON types; ``sections=False`` leaves ``[]`` in their place."""
        doc = {
            "schema_version": SCHEMA_VERSION,
            "mesh": _clean(self.mesh),
            "params": _clean(self.params),
            "sections": [
                section_to_dict(s, bool(self.outlier[i]), int(self.labels[i]))
                for i, s in enumerate(self.sections)
            ] if sections else [],
            "sets": _clean(self.sets),
            "alternatives": _clean(self.alternatives),
            "summary": _clean(self.summary),
        }
        if self.model is not None:
            doc["model"] = _clean(self.model)
        if include_timings:
            doc["timings"] = {k: round(float(v), 4) for k, v in self.timings.items()}
        return doc

    def to_json(self, path=None, include_timings: bool = True, indent: int | None = 1) -> str:
        """The result as JSON text (written to ``path`` if given).

        ``indent=None`` writes it compactly, about 3x faster (Python's C encoder works only
        without indentation): for files read by programs, such as the engine's result that
        ``reconstruct`` hands to freecadcmd.
        """
        if indent is None:
            text = self._compact_json(include_timings)
        else:
            text = json.dumps(self.to_dict(include_timings), indent=indent, allow_nan=False)
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.write("\n")
        return text

    def _compact_json(self, include_timings: bool) -> str:
        """``json.dumps(self.to_dict(...), separators=(",", ":"))`` with the same numbers, the
        sections' point rows written as text in one pass instead of parsed back into floats
        and encoded again (a refined CAD part's 500 sections hold 400k rows: 1.2 -> 0.4 s).
        """
        doc = self.to_dict(include_timings, sections=False)
        keys = list(doc)
        at = keys.index("sections")
        head = {k: doc[k] for k in keys[:at]}
        tail = {k: doc[k] for k in keys[at + 1:]}
        secs = ",".join(section_json(s, bool(self.outlier[i]), int(self.labels[i]))
                        for i, s in enumerate(self.sections))
        text = _dumps(head)[:-1] + ',"sections":[' + secs + "]"
        return text + ("," + _dumps(tail)[1:] if tail else "}")

    @classmethod
    def from_dict(cls, doc: dict) -> PcsResult:
        ver = doc.get("schema_version")
        if ver != SCHEMA_VERSION:
            raise ValueError(f"unsupported result schema_version {ver!r} (expected 1)")
        secs, outl, labs = [], [], []
        for d in doc.get("sections", []):
            secs.append(section_from_dict(d))
            outl.append(bool(d.get("outlier", False)))
            labs.append(int(d.get("set", -1)))
        return cls(mesh=doc.get("mesh", {}), params=doc.get("params", {}), sections=secs,
                   outlier=np.array(outl, dtype=bool), labels=np.array(labs, dtype=np.int64),
                   sets=doc.get("sets", []), alternatives=doc.get("alternatives", []),
                   timings=doc.get("timings", {}), summary=doc.get("summary", {}),
                   model=doc.get("model"))

    @classmethod
    def from_json(cls, text_or_path: str) -> PcsResult:
        text = text_or_path
        if not text_or_path.lstrip().startswith("{"):
            with open(text_or_path, encoding="utf-8") as fh:
                text = fh.read()
        return cls.from_dict(json.loads(text))


def section_to_dict(s: Section, outlier: bool = False, set_id: int = -1,
                    rows: bool = True) -> dict:
    """A section as plain JSON types; ``rows=False`` leaves out ``points`` and ``normals``."""
    doc = {
        "id": int(s.id),
        "seed_vertex": int(s.seed_vertex),
        "origin": _vec(s.origin),
        "normal": _vec(s.normal),
        "closed": bool(s.closed),
        "gauss_fit_error": _num(s.gauss_fit_error),
        "iterations": int(s.iterations),
        "start_plane": s.start_plane,
        "outlier": bool(outlier),
        "set": int(set_id),
    }
    if rows:
        doc["points"] = _rows(s.points, 8)
        doc["normals"] = _rows(s.normals, 5)
    return doc


def _dumps(obj) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def section_json(s: Section, outlier: bool = False, set_id: int = -1) -> str:
    """``_dumps(section_to_dict(s, outlier, set_id))``, its rows formatted as text directly."""
    meta = section_to_dict(s, outlier, set_id, rows=False)
    return (_dumps(meta)[:-1] + ',"points":' + _rows_json(s.points, 8)
            + ',"normals":' + _rows_json(s.normals, 5) + "}")


def _rows_json(a, digits: int) -> str:
    """The JSON text of ``_rows(a, digits)``: the same numbers (``%g`` text is valid JSON for
    finite values; an integral value reads back as an int, equal to its float)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or not len(a) or not a.shape[1] or not np.isfinite(a).all():
        return _dumps(_rows(a, digits))
    row = "[" + ",".join([f"%.{digits}g"] * a.shape[1]) + "]"
    return "[" + (",".join([row] * len(a)) % tuple(a.ravel().tolist())) + "]"


def _rows(a, digits: int) -> list:
    """``[_vec(row, digits) for row in a]`` for a (n, k) array, formatted in one pass.

    The same numbers (``%g`` text parsed back, as :func:`_num` does one by one) at about a
    third of the cost: section points are most of a result file.
    """
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or not len(a) or not np.isfinite(a).all():
        return [_vec(p, digits) for p in a]
    flat = a.ravel().tolist()
    text = (f"%.{digits}g " * len(flat)) % tuple(flat)
    return np.array(text.split(), dtype=np.float64).reshape(a.shape).tolist()


def section_from_dict(d: dict) -> Section:
    pts = np.asarray(d["points"], dtype=np.float64).reshape(-1, 3)
    nrm = d.get("normals")
    nrm = np.asarray(nrm, dtype=np.float64).reshape(-1, 3) if nrm else np.zeros_like(pts)
    return Section(id=int(d["id"]), seed_vertex=int(d["seed_vertex"]),
                   origin=np.asarray(d["origin"], dtype=np.float64),
                   normal=np.asarray(d["normal"], dtype=np.float64), points=pts, normals=nrm,
                   closed=bool(d["closed"]), gauss_fit_error=float(d["gauss_fit_error"]),
                   iterations=int(d.get("iterations", 0)),
                   start_plane=str(d.get("start_plane", "kmax")))


def _num(x, digits: int = 9):
    x = float(x)
    if not math.isfinite(x):
        return None
    return float(f"{x:.{digits}g}")


def _vec(v, digits: int = 9):
    return [_num(x, digits) for x in np.asarray(v, dtype=np.float64).ravel()]


def _clean(obj):
    """numpy scalars/arrays -> plain JSON types, recursively; NaN -> None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _num(obj)
    return obj
