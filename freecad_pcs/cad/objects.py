"""Document object proxies: ``PcsAnalysis`` and ``PcsSet``.

The module path ``freecad_pcs.cad.objects`` and the class names are written into every saved
.FCStd file (FreeCAD stores the proxy's module and class and imports them when the file is
opened): never rename or move them without leaving an alias behind.

``PcsAnalysis`` (``App::FeaturePython``)
    Links the source ``Mesh::Feature`` (``Mesh``), holds the engine parameters as properties and
    the whole result JSON (``ResultJson``), so reopening a file never recomputes. Its
    ``execute`` reruns the engine only when an input changed: a SHA-256 of the mesh geometry
    and the parameters is kept in ``InputHash``.

``PcsSet`` (``Part::FeaturePython``)
    One set (a sweep component) of the result: ``Shape`` is a compound of its section
    polylines; properties ``SetId``, ``Kind``, ``SectionCount``, ``FitError``,
    ``AmbiguousWith``, ``Enabled``, ``Material``, ``Color`` (``'#rrggbb'``) and ``ParamsJson``
    (the set's ``params`` block of ``docs/result-schema.md``).

Objects are created only by :mod:`freecad_pcs.cad.make`; this module holds the proxies and the
read-only helpers on them (:func:`result_dict`, :func:`active_sets`, :func:`sets_of`...).
Properties are added by one idempotent helper, :func:`add_missing_properties`, called from
``__init__`` and ``onDocumentRestored``, so files written by an older version gain new
properties when opened.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections import OrderedDict
from dataclasses import dataclass

import FreeCAD
import numpy as np

from freecad_pcs.cad import geometry


def QT_TRANSLATE_NOOP(context, text):  # noqa: N802 - the name Qt's translation tools look for
    """Mark ``text`` for translation in ``context``; returns it unchanged (no Qt import here)."""
    return text


# App::PropertyType flags, the ``attr`` argument of ``addProperty``, except PROP_READONLY:
# as an ``attr`` flag it also refuses assignments from Python (FreeCAD 0.20), so
# add_missing_properties turns it into editor mode 1 (read-only in the property editor only).
PROP_READONLY = 1  #: not editable in the property editor
PROP_TRANSIENT = 2  #: not saved
PROP_HIDDEN = 4  #: not shown in the property editor
PROP_OUTPUT = 8  #: a change does not touch (mark for recompute) the object

#: Material of a set: what the sweep does to the part.
MATERIALS = ["added", "removed", "unknown"]

#: The engine's set kinds (``docs/result-schema.md``).
KINDS = ["extrusion", "revolve", "helical", "sweep", "loft", "swept_blend", "unknown"]


@dataclass(frozen=True)
class PropertySpec:
    """One property of a proxy: FreeCAD type, name, group, tooltip, default and flags."""

    type: str
    name: str
    group: str
    tooltip: str
    default: object = None
    flags: int = 0
    enum: tuple | None = None


def add_missing_properties(obj, specs) -> list[str]:
    """Add every property of ``specs`` that ``obj`` lacks, with its default; return their names.

    Idempotent: existing properties (and their values) are left alone, so this is called both
    from a proxy's ``__init__`` and from ``onDocumentRestored`` (files saved by an older version
    gain the properties added since).
    """
    added = []
    present = set(obj.PropertiesList)
    for spec in specs:
        if spec.name not in present:
            obj.addProperty(spec.type, spec.name, spec.group, spec.tooltip,
                            spec.flags & ~PROP_READONLY)
            if spec.enum is not None:
                setattr(obj, spec.name, list(spec.enum))
            if spec.default is not None:
                setattr(obj, spec.name, spec.default)
            added.append(spec.name)
        if spec.flags & PROP_READONLY:
            set_read_only(obj, spec.name)
    return added


def set_read_only(obj, name: str) -> None:
    """Make property ``name`` read-only in the property editor (Python may still set it)."""
    mode = 1 | (2 if "Hidden" in obj.getEditorMode(name) else 0)
    obj.setEditorMode(name, mode)


def proxy_type(obj) -> str | None:
    """Return ``obj.Proxy.Type`` (``"PcsAnalysis"``, ``"PcsSet"``) or None for other objects."""
    return getattr(getattr(obj, "Proxy", None), "Type", None)


def is_analysis(obj) -> bool:
    """True if ``obj`` is a ``PcsAnalysis``."""
    return proxy_type(obj) == "PcsAnalysis"


def is_set(obj) -> bool:
    """True if ``obj`` is a ``PcsSet``."""
    return proxy_type(obj) == "PcsSet"


# -- PcsAnalysis ----------------------------------------------------------------------------

_TR = "App::Property"

#: Default of ``MinSetPercent`` (the engine's ``min_set_share`` 0.025).
DEFAULT_MIN_SET_PERCENT = 2.5

ANALYSIS_PROPERTIES = (
    PropertySpec("App::PropertyLink", "Mesh", "Input",
                 QT_TRANSLATE_NOOP(_TR, "The Mesh::Feature whose mesh is analysed")),
    PropertySpec("App::PropertyInteger", "Seeds", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Number of seed vertices: one cross-section (PCS) is "
                                        "grown from each"), 500),
    PropertySpec("App::PropertyInteger", "Neighbors", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "K of the k-nearest-neighbour graph of sections "
                                        "(similarity, outliers and LLE)"), 10),
    PropertySpec("App::PropertyInteger", "Dimension", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Dimension of the LLE embedding the sets are "
                                        "clustered in"), 5),
    PropertySpec("App::PropertyFloat", "OutlierThreshold", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Neighbourhood-frequency threshold under which a "
                                        "section is an outlier; 0: automatic (0.4 x "
                                        "Neighbors)"), 0.0),
    PropertySpec("App::PropertyInteger", "RandomSeed", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Random seed of the seed selection and the "
                                        "clustering: equal inputs give equal results"), 0),
    PropertySpec("App::PropertyIntegerList", "RegionFaces", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Facet indices of the region of interest the seeds "
                                        "are chosen in; empty: the whole mesh"), []),
    PropertySpec("App::PropertyFloat", "MaxEdge", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Split mesh edges longer than this before the "
                                        "analysis; 0: automatic"), 0.0),
    PropertySpec("App::PropertyFloat", "MinSetPercent", "Parameters",
                 QT_TRANSLATE_NOOP(_TR, "Smallest set kept, in percent of all sections "
                                        "(smaller ones are fragments and stay unassigned); "
                                        "lower it to see small features of a large part"),
                 DEFAULT_MIN_SET_PERCENT),
    PropertySpec("App::PropertyString", "Status", "Result",
                 QT_TRANSLATE_NOOP(_TR, "Outcome of the last engine run"), "not run",
                 PROP_OUTPUT | PROP_READONLY),
    PropertySpec("App::PropertyInteger", "SetCount", "Result",
                 QT_TRANSLATE_NOOP(_TR, "Number of sets (sweep components) found"), 0,
                 PROP_OUTPUT | PROP_READONLY),
    PropertySpec("App::PropertyInteger", "Alternative", "Result",
                 QT_TRANSLATE_NOOP(_TR, "Clustering the sets come from: -1 the engine's best, "
                                        "k its alternative k (see apply_alternative)"), -1,
                 PROP_OUTPUT | PROP_READONLY),
    PropertySpec("App::PropertyString", "ResultJson", "Result",
                 QT_TRANSLATE_NOOP(_TR, "The engine's whole result (result.json, schema "
                                        "version 1)"), "",
                 PROP_OUTPUT | PROP_HIDDEN),
    PropertySpec("App::PropertyString", "AlternativeSetsJson", "Result",
                 QT_TRANSLATE_NOOP(_TR, "Sets of the chosen alternative clustering (JSON "
                                        "list); empty for the engine's best"), "",
                 PROP_OUTPUT | PROP_HIDDEN),
    PropertySpec("App::PropertyString", "InputHash", "Result",
                 QT_TRANSLATE_NOOP(_TR, "SHA-256 of the mesh and parameters ResultJson was "
                                        "computed from"), "",
                 PROP_OUTPUT | PROP_HIDDEN),
)

#: Parameter names accepted by :func:`normalise_params` (and ``make_analysis``): property names
#: and the engine's / command line's names, mapped to property names.
PARAM_ALIASES = {
    "Seeds": "Seeds", "seeds": "Seeds", "n_seeds": "Seeds",
    "Neighbors": "Neighbors", "neighbors": "Neighbors", "neighbours": "Neighbors",
    "Dimension": "Dimension", "dimension": "Dimension", "dim": "Dimension",
    "OutlierThreshold": "OutlierThreshold", "outlier_threshold": "OutlierThreshold",
    "RandomSeed": "RandomSeed", "random_seed": "RandomSeed", "random_state": "RandomSeed",
    "RegionFaces": "RegionFaces", "region_faces": "RegionFaces", "roi_faces": "RegionFaces",
    "MaxEdge": "MaxEdge", "max_edge": "MaxEdge",
    "MinSetPercent": "MinSetPercent", "min_set_percent": "MinSetPercent",
}

#: The properties that are engine inputs (their values enter :func:`input_key`).
INPUT_PROPERTIES = ("Seeds", "Neighbors", "Dimension", "OutlierThreshold", "RandomSeed",
                    "RegionFaces", "MaxEdge", "MinSetPercent")


def normalise_params(params: dict | None) -> dict:
    """Return ``params`` keyed by property name; ValueError on an unknown key or a bad value."""
    out = {}
    for key, value in (params or {}).items():
        name = PARAM_ALIASES.get(key)
        if name is None:
            raise ValueError(f"unknown analysis parameter {key!r}; known: "
                             f"{sorted(set(PARAM_ALIASES))}")
        if value is None:
            value = [] if name == "RegionFaces" else 0.0 if name in (
                "OutlierThreshold", "MaxEdge") else DEFAULT_MIN_SET_PERCENT if (
                name == "MinSetPercent") else None
            if value is None:
                continue
        if name == "RegionFaces":
            value = [int(x) for x in value]
        elif name in ("OutlierThreshold", "MaxEdge", "MinSetPercent"):
            value = float(value)
        else:
            value = int(value)
        if name in ("Seeds", "Neighbors", "Dimension") and value < 1:
            raise ValueError(f"{name} must be >= 1, got {value}")
        if name == "MinSetPercent" and not 0.0 <= value <= 100.0:
            raise ValueError(f"MinSetPercent must be within 0..100, got {value}")
        out[name] = value
    return out


def mesh_arrays(mesh_obj) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(vertices (n, 3) float, faces (m, 3) int)`` of a Mesh::Feature (placed)."""
    mesh = getattr(mesh_obj, "Mesh", None)
    if mesh is None:
        raise ValueError(f"{getattr(mesh_obj, 'Label', mesh_obj)!r} is not a mesh feature")
    return arrays_of_mesh(mesh)


def arrays_of_mesh(mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices, faces)`` of a ``Mesh.Mesh`` (its placement applied), as
    :func:`mesh_arrays` reads them."""
    fast = _arrays_by_ply(mesh)
    if fast is not None:
        return fast
    points, facets = mesh.Topology
    v = np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64).reshape(-1, 3)
    f = np.array(facets, dtype=np.int64).reshape(-1, 3)
    return v, f


def _arrays_by_ply(mesh) -> tuple[np.ndarray, np.ndarray] | None:
    """``mesh``'s arrays through FreeCAD's own binary PLY writer and trimesh's reader, or None.

    ``mesh.Topology`` makes a ``Vector`` per point and a tuple per facet, then each is read
    back one at a time: 2.3 s for a 2M-face scan, and a reconstruct reads its mesh more than
    once. The writer copies the kernel's arrays to a file in 0.2 s and trimesh reads them back
    in order in 0.1 s. The kernel holds its points in single precision, which the file keeps
    exactly, so the arrays are the same as ``Topology``'s (tested). None, and the caller reads
    ``Topology``, when the mesh is placed (the writer would apply the placement in single
    precision), or when the file does not give back as many points and triangles.
    """
    import os
    import tempfile

    try:
        import trimesh

        if mesh.Matrix != FreeCAD.Matrix():
            return None
        n, m = int(mesh.CountPoints), int(mesh.CountFacets)
        with tempfile.TemporaryDirectory(prefix="pcs-mesh-") as tmp:
            path = os.path.join(tmp, "mesh.ply")
            mesh.write(path, "PLY")
            got = trimesh.load(path, file_type="ply", process=False, maintain_order=True)
        v = np.asarray(got.vertices, dtype=np.float64).reshape(-1, 3)
        f = np.asarray(got.faces, dtype=np.int64).reshape(-1, 3)
    except Exception:  # noqa: BLE001 - no trimesh, an old FreeCAD, no temporary folder
        return None
    if len(v) != n or len(f) != m:
        return None
    return v, f


def _input_values(obj) -> dict:
    values = {name: getattr(obj, name) for name in INPUT_PROPERTIES if hasattr(obj, name)}
    # left out at its default: documents saved before the property existed keep their key
    if values.get("MinSetPercent", DEFAULT_MIN_SET_PERCENT) == DEFAULT_MIN_SET_PERCENT:
        values.pop("MinSetPercent", None)
    return values


def input_key(obj, arrays=None) -> str:
    """Return the SHA-256 of ``obj``'s mesh geometry and engine parameters (hex string).

    ``arrays`` (``(vertices, faces)``) saves reading the mesh again when the caller has it.
    """
    if obj.Mesh is None:
        raise ValueError(f"{obj.Label}: no mesh linked")
    v, f = mesh_arrays(obj.Mesh) if arrays is None else arrays
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(v, dtype=np.float64).tobytes())
    h.update(b"|")
    h.update(np.ascontiguousarray(f, dtype=np.int64).tobytes())
    h.update(json.dumps(_input_values(obj), sort_keys=True).encode("utf-8"))
    return h.hexdigest()


def analysis_params(obj):
    """Return the engine's ``AnalysisParams`` from a PcsAnalysis's properties."""
    from freecad_pcs.engine.pipeline import AnalysisParams

    return AnalysisParams(
        n_seeds=int(obj.Seeds),
        random_state=int(obj.RandomSeed),
        neighbors=int(obj.Neighbors),
        dim=int(obj.Dimension),
        outlier_threshold=float(obj.OutlierThreshold) if obj.OutlierThreshold > 0 else None,
        max_edge=float(obj.MaxEdge) if obj.MaxEdge > 0 else None,
        roi_faces=list(obj.RegionFaces) or None,
        min_set_share=float(getattr(obj, "MinSetPercent", DEFAULT_MIN_SET_PERCENT)) / 100.0,
    )


_ENGINE_RUNS = [0]


def engine_runs() -> int:
    """Return how many times the engine ran in this process (tests check reopening skips it)."""
    return _ENGINE_RUNS[0]


def run_engine(obj, progress=None, cancel=None):
    """Run the engine on ``obj``'s mesh and parameters, store the result; return it and the model.

    Parameters
    ----------
    obj : PcsAnalysis document object
    progress : callable(stage: str, fraction: float, message: str), optional
    cancel : callable() -> bool, optional; the engine raises ``Cancelled`` when it returns True

    Returns
    -------
    (PcsResult, MeshModel)
        The model is the engine's working mesh (for plots); it is not kept in the document.
    """
    from freecad_pcs.engine.pipeline import analyze_mesh

    if obj.Mesh is None:
        raise ValueError(f"{obj.Label}: no mesh linked")
    arrays = mesh_arrays(obj.Mesh)
    if len(arrays[1]) == 0:
        raise ValueError(f"{obj.Label}: mesh {obj.Mesh.Label!r} has no facets")
    key = input_key(obj, arrays)
    _ENGINE_RUNS[0] += 1
    result, model = analyze_mesh(arrays, analysis_params(obj), progress=progress, cancel=cancel,
                                 path=getattr(obj.Mesh, "Label", ""))
    store_result(obj, result, key)
    remember_model(obj, model, key)
    return result, model


_MODELS: dict = {}


def remember_model(obj, model, key: str | None = None) -> None:
    """Keep ``model`` (the engine's working mesh of ``obj``'s last run) for this session.

    :func:`working_model` then returns it while the inputs (``key``, :func:`input_key`) are
    unchanged, instead of preparing the mesh again.
    """
    if key is None:
        key = input_key(obj)
    _MODELS[_model_key(obj)] = (key, model)
    while len(_MODELS) > _CACHE_SIZE:
        _MODELS.pop(next(iter(_MODELS)))


def _model_key(obj):
    return (obj.Document.Name, obj.Name)


def working_model(obj):
    """Return the engine's working mesh (``MeshModel``) of a PcsAnalysis.

    Kept from the last engine run in this session when the inputs are unchanged; otherwise
    prepared again from the linked mesh (curvatures and all: a few seconds on a large mesh).
    Plots and the alternative clusterings need it; the document does not store it.
    """
    from freecad_pcs.engine import meshprep

    if obj.Mesh is None:
        raise ValueError(f"{obj.Label}: no mesh linked")
    arrays = mesh_arrays(obj.Mesh)
    key = input_key(obj, arrays)
    hit = _MODELS.get(_model_key(obj))
    if hit is not None and hit[0] == key:
        return hit[1]
    model = meshprep.prepare_arrays(*arrays, path=obj.Mesh.Label,
                                    max_edge=analysis_params(obj).max_edge)
    remember_model(obj, model, key)
    return model


def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def _parsed_json(result) -> tuple[str, dict]:
    """``(compact JSON text, its parsed document)`` of a PcsResult, a result dict or JSON text.

    Text that is already on one line (the engine's compact result) is kept as it is and parsed
    once: a refined CAD part's result is about 10 MB, and parsing it again and encoding it
    anew cost more than a second in freecadcmd. One-line text from elsewhere is kept as it is
    too (with whatever separators it has). NaN and Infinity are refused, as the encoder
    refuses them; a number too large for a float (``1e999``) is not caught here.
    """
    if isinstance(result, str):
        doc = json.loads(result, parse_constant=_no_constant)
        text = result.strip()
        if "\n" in text:
            text = json.dumps(doc, separators=(",", ":"), allow_nan=False)
        return text, doc
    if isinstance(result, dict):
        text = json.dumps(result, separators=(",", ":"), allow_nan=False)
    else:
        text = result.to_json(indent=None)
    return text, json.loads(text)


def result_to_json(result) -> str:
    """Return compact JSON text of a PcsResult, a result dict or JSON text."""
    return _parsed_json(result)[0]


def store_result(obj, result, key: str | None = None) -> None:
    """Store ``result`` (PcsResult, dict or JSON) in ``obj``: ResultJson, SetCount, Status.

    ``key`` is the :func:`input_key` it was computed from (computed now when None and a mesh
    is linked). The chosen alternative is reset to the engine's best.
    """
    text, doc = _parsed_json(result)
    _remember_parsed(text, doc)
    if key is None and obj.Mesh is not None:
        key = input_key(obj)
    obj.ResultJson = text
    obj.InputHash = key or ""
    obj.Alternative = -1
    obj.AlternativeSetsJson = ""
    obj.SetCount = len(doc.get("sets", []))
    summary = doc.get("summary", {})
    total = doc.get("timings", {}).get("total")
    took = f" in {total:.1f} s" if isinstance(total, (int, float)) else ""
    obj.Status = (f"ok: {summary.get('sections', len(doc.get('sections', [])))} sections, "
                  f"{summary.get('outliers', 0)} outliers, {obj.SetCount} sets{took}")


_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 6


def _digest(text: str) -> str:
    return hashlib.sha1(text.encode("utf-8")).hexdigest()


def _remember_parsed(text: str, doc: dict) -> None:
    _CACHE[_digest(text)] = doc
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)


def result_dict(obj) -> dict:
    """Return the parsed ``ResultJson`` of a PcsAnalysis (cached; do not modify it)."""
    text = obj.ResultJson
    if not text:
        return {}
    digest = _digest(text)
    hit = _CACHE.get(digest)
    if hit is None:
        hit = json.loads(text)
        _remember_parsed(text, hit)
    else:
        _CACHE.move_to_end(digest)
    return hit


def result_of(obj):
    """Return the ``PcsResult`` stored in a PcsAnalysis, or None when it has none."""
    from freecad_pcs.engine.resultio import PcsResult

    doc = result_dict(obj)
    return PcsResult.from_dict(doc) if doc else None


def active_sets(obj) -> list[dict]:
    """Return the set dicts in use: the chosen alternative's, else the engine's best."""
    if getattr(obj, "AlternativeSetsJson", ""):
        return json.loads(obj.AlternativeSetsJson)
    return list(result_dict(obj).get("sets", []))


def sets_of(analysis) -> list:
    """Return the PcsSet objects linked to ``analysis``, ordered by SetId."""
    found = [o for o in analysis.InList if is_set(o) and o.Analysis == analysis]
    return sorted(found, key=lambda o: o.SetId)


class _Proxy:
    """What both proxies share: their properties, added again to files saved without some
    (``onDocumentRestored``), and the saved state (``Type``, a version)."""

    Type = ""
    PROPERTIES: tuple = ()

    def __init__(self, obj):
        self.Type = type(self).Type
        add_missing_properties(obj, self.PROPERTIES)
        obj.Proxy = self

    def onDocumentRestored(self, obj):  # noqa: N802 - FreeCAD's name
        add_missing_properties(obj, self.PROPERTIES)

    # FreeCAD 0.21+ calls dumps/loads; 0.20 calls __getstate__/__setstate__.
    def dumps(self):
        return {"Type": self.Type, "version": 1}

    def loads(self, state):
        if isinstance(state, dict):
            self.Type = state.get("Type", type(self).Type)

    def __getstate__(self):
        return self.dumps()

    def __setstate__(self, state):
        self.loads(state)


class PcsAnalysis(_Proxy):
    """Proxy of an ``App::FeaturePython``: the engine's analysis of one mesh."""

    Type = "PcsAnalysis"
    PROPERTIES = ANALYSIS_PROPERTIES

    def execute(self, obj):
        """Rerun the engine only if the mesh or a parameter changed since ``ResultJson``."""
        if obj.Mesh is None:
            obj.Status = "no mesh linked"
            return
        try:
            key = input_key(obj)
        except (ValueError, RuntimeError) as exc:
            obj.Status = f"error: {exc}"
            FreeCAD.Console.PrintError(f"{obj.Label}: {exc}\n")
            return
        if obj.ResultJson and key == obj.InputHash:
            return
        began = time.perf_counter()
        try:
            run_engine(obj)
        except Exception as exc:  # noqa: BLE001 - reported on the object, never a dialog
            obj.Status = f"error: {type(exc).__name__}: {exc}"
            FreeCAD.Console.PrintError(f"{obj.Label}: engine failed: {exc}\n")
            return
        FreeCAD.Console.PrintMessage(
            f"{obj.Label}: engine rerun ({time.perf_counter() - began:.1f} s); "
            f"{obj.SetCount} sets: re-create the sets to see them\n")



# -- PcsSet ---------------------------------------------------------------------------------

SET_PROPERTIES = (
    PropertySpec("App::PropertyLink", "Analysis", "Base",
                 QT_TRANSLATE_NOOP(_TR, "The PcsAnalysis this set comes from")),
    PropertySpec("App::PropertyInteger", "SetId", "Set",
                 QT_TRANSLATE_NOOP(_TR, "Id of the set in the analysis result"), 0,
                 PROP_READONLY),
    PropertySpec("App::PropertyString", "Kind", "Set",
                 QT_TRANSLATE_NOOP(_TR, "Sweep kind: extrusion, revolve, helical, sweep, loft, "
                                        "swept_blend or unknown"), "unknown"),
    PropertySpec("App::PropertyEnumeration", "Material", "Set",
                 QT_TRANSLATE_NOOP(_TR, "Whether the sweep adds material to the part or "
                                        "removes it (a hole, a groove)"), "unknown", 0,
                 tuple(MATERIALS)),
    PropertySpec("App::PropertyBool", "Enabled", "Set",
                 QT_TRANSLATE_NOOP(_TR, "Build a feature from this set"), True),
    PropertySpec("App::PropertyString", "Color", "Set",
                 QT_TRANSLATE_NOOP(_TR, "Display colour of the set, '#rrggbb'"), "#808080"),
    PropertySpec("App::PropertyInteger", "SectionCount", "Sections",
                 QT_TRANSLATE_NOOP(_TR, "Number of cross-sections in the set"), 0,
                 PROP_READONLY),
    PropertySpec("App::PropertyIntegerList", "SectionIds", "Sections",
                 QT_TRANSLATE_NOOP(_TR, "Ids of the set's sections in the analysis result"),
                 [], PROP_READONLY),
    PropertySpec("App::PropertyIntegerList", "Order", "Sections",
                 QT_TRANSLATE_NOOP(_TR, "Section ids in trajectory order (empty: unordered)"),
                 [], PROP_READONLY),
    PropertySpec("App::PropertyFloat", "FitError", "Sections",
                 QT_TRANSLATE_NOOP(_TR, "Mean Gauss-map fit error of the set's sections"), 0.0,
                 PROP_READONLY),
    PropertySpec("App::PropertyIntegerList", "AmbiguousWith", "Ambiguity",
                 QT_TRANSLATE_NOOP(_TR, "Ids of the sets that claim part of the same region"),
                 [], PROP_READONLY),
    PropertySpec("App::PropertyFloat", "AmbiguityScore", "Ambiguity",
                 QT_TRANSLATE_NOOP(_TR, "Share of the set's region another set also claims "
                                        "(0..1)"), 0.0, PROP_READONLY),
    PropertySpec("App::PropertyString", "ParamsJson", "Sweep",
                 QT_TRANSLATE_NOOP(_TR, "The sweep's parameters and profiles (JSON, see "
                                        "docs/result-schema.md)"), "{}"),
)


def set_dict(obj) -> dict:
    """Return the SET dict (``docs/result-schema.md``) a PcsSet stands for, from its properties.

    This is what the builders read: edit ``Kind``, ``Material``, ``ParamsJson`` to change
    what gets built.
    """
    try:
        params = json.loads(obj.ParamsJson or "{}")
    except ValueError as exc:
        raise ValueError(f"{obj.Label}: ParamsJson is not valid JSON: {exc}") from None
    return {
        "id": int(obj.SetId),
        "kind": str(obj.Kind or "unknown"),
        "material": str(obj.Material),
        "params": params,
        "section_ids": list(obj.SectionIds),
        "order": list(obj.Order),
        "n_sections": int(obj.SectionCount),
        "ambiguous_with": list(obj.AmbiguousWith),
        "color": str(obj.Color),
        "enabled": bool(obj.Enabled),
    }


def apply_set_properties(obj, st: dict) -> None:
    """Copy a SET dict onto a PcsSet's properties (the inverse of :func:`set_dict`)."""
    obj.SetId = int(st.get("id", 0))
    obj.Kind = str(st.get("kind") or "unknown")
    material = st.get("material") or "unknown"
    obj.Material = material if material in MATERIALS else "unknown"
    ids = [int(i) for i in st.get("section_ids", [])]
    obj.SectionIds = ids
    obj.Order = [int(i) for i in st.get("order") or []]
    obj.SectionCount = int(st.get("n_sections", len(ids)))
    fit = st.get("mean_fit_error", st.get("fit_error"))
    obj.FitError = float(fit) if isinstance(fit, (int, float)) else 0.0
    obj.AmbiguousWith = [int(i) for i in st.get("ambiguous_with") or []]
    score = st.get("ambiguity_score")
    obj.AmbiguityScore = float(score) if isinstance(score, (int, float)) else 0.0
    if st.get("color"):
        obj.Color = str(st["color"])
    obj.ParamsJson = json.dumps(st.get("params") or {}, separators=(",", ":"))
    if "enabled" in st:
        obj.Enabled = bool(st["enabled"])


def profiles_of(params: dict) -> list[dict]:
    """Return the PROFILE dicts of a set's params (``profile`` and/or ``profiles``)."""
    out = []
    if isinstance(params.get("profile"), dict):
        out.append(params["profile"])
    out.extend(p for p in params.get("profiles") or [] if isinstance(p, dict))
    return out


def set_shape(obj):
    """Return the compound of a PcsSet's section polylines (its profiles' when it has none)."""
    wires = []
    analysis = obj.Analysis
    if analysis is not None and obj.SectionIds:
        sections = result_dict(analysis).get("sections", [])
        for sid in obj.SectionIds:
            if 0 <= sid < len(sections):
                s = sections[sid]
                pts = geometry.as_array(s.get("points", []), 3)
                if len(pts) > 24:
                    # for the eye: within 0.2 % of the section's size (a CAD section of a
                    # refined mesh has thousands of points; the document stays small)
                    size = float(np.ptp(pts, axis=0).max())
                    pts = geometry.simplify_polyline(pts, bool(s.get("closed")), 2e-3 * size)
                wires.append(geometry.polyline_wire(pts, bool(s.get("closed"))))
    if not any(w is not None for w in wires):
        params = json.loads(obj.ParamsJson or "{}")
        for prof in profiles_of(params):
            pts = prof.get("points2d") or []
            if len(pts) >= 2 and prof.get("plane"):
                wires.append(geometry.polyline_wire(geometry.to_3d(prof["plane"], pts),
                                                    bool(prof.get("closed", True))))
    return geometry.compound(wires)


def apply_color(obj) -> None:
    """Colour a PcsSet's view (lines and faces) from its ``Color``, when the GUI is up."""
    if not FreeCAD.GuiUp:
        return
    view = getattr(obj, "ViewObject", None)
    if view is None:
        return
    try:
        color = geometry.rgb(obj.Color)
    except ValueError as exc:
        FreeCAD.Console.PrintWarning(f"{obj.Label}: {exc}\n")
        return
    for name in ("LineColor", "PointColor", "ShapeColor"):
        if hasattr(view, name):
            try:
                setattr(view, name, color)
            except (TypeError, ValueError, AttributeError):
                pass


class PcsSet(_Proxy):
    """Proxy of a ``Part::FeaturePython``: one set of sections (a sweep component)."""

    Type = "PcsSet"
    PROPERTIES = SET_PROPERTIES

    def onChanged(self, obj, prop):  # noqa: N802 - FreeCAD's name
        if prop == "Color" and "Restore" not in getattr(obj, "State", []):
            apply_color(obj)

    def execute(self, obj):
        try:
            obj.Shape = set_shape(obj)
        except Exception as exc:  # noqa: BLE001 - reported on the object, never a dialog
            FreeCAD.Console.PrintError(f"{obj.Label}: cannot draw the sections: {exc}\n")

