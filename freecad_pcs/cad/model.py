"""The analysis's composed model (the MODEL block) in the document, and its agreement with the mesh.

The engine's ``compose`` stage stores its MODEL in the analysis's result (``result["model"]``,
see docs/model.md); :func:`build_composed` builds it with :func:`freecad_pcs.cad.body.build_model`
in one undo step, :func:`model_agreement` measures the built shape against the mesh
(:func:`freecad_pcs.engine.occupancy.agreement`). :func:`model_features` and :func:`set_gains`
are what the GUI panels list.

The objects that hold a built body (the ``PartDesign::Body`` or the last Part boolean) carry
the string property ``PcsModelOf`` (the analysis's name) and ``PcsModelMode``, so the GUI finds
them again (:func:`model_objects`).
"""

from __future__ import annotations

import re

from freecad_pcs.cad import objects
from freecad_pcs.cad.transaction import transaction

#: Undo step name of :func:`build_composed` (the GUI's Build features command uses it too).
UNDO_NAME = "PCS Build features"

#: Build modes of the composed model (``body.build_model``'s ``mode``).
MODES = ("body", "part")

_SET_REF = re.compile(r"\bset\s+(\d+)")


def analysis_model(analysis) -> dict | None:
    """Return the analysis's MODEL dict (``result["model"]``), or None when it has none.

    None for results made before the compose stage existed, or a model without a feature.
    """
    if not objects.is_analysis(analysis):
        raise ValueError(f"not a PcsAnalysis: {getattr(analysis, 'Label', analysis)!r}")
    model = objects.result_dict(analysis).get("model")
    if not isinstance(model, dict) or not isinstance(model.get("bodies"), list):
        return None
    if not any((b or {}).get("features") for b in model["bodies"] if isinstance(b, dict)):
        return None
    return model


def model_features(analysis) -> list[dict]:
    """The features of the analysis's model in build order, each with its body's ``"body"``.

    Returns ``[]`` when the analysis has no model. The dicts are copies (the caller may keep
    them); ``"id"`` is unique over the model.
    """
    model = analysis_model(analysis)
    out = []
    for bi, bdata in enumerate((model or {}).get("bodies", [])):
        if not isinstance(bdata, dict):
            continue
        for feature in bdata.get("features") or []:
            if isinstance(feature, dict):
                out.append({**feature, "body": bdata.get("id", bi)})
    return out


def feature_sets(feature: dict) -> set[int]:
    """The set ids a feature's ``source`` names (``"set 2"`` -> {2}); empty if none."""
    return {int(m) for m in _SET_REF.findall(str((feature or {}).get("source") or ""))}


def set_gains(analysis) -> dict[int, float]:
    """``{set id: summed gain}`` of the model's features whose ``source`` names that set.

    A feature's ``source`` is free text (``"set 2"``, ``"outline, slice along (0, 0, 1)"``);
    every ``set N`` in it credits set N with the feature's ``gain`` (IoU gained). Sets the
    model does not credit are absent.
    """
    gains: dict[int, float] = {}
    for feature in model_features(analysis):
        try:
            gain = float(feature.get("gain") or 0.0)
        except (TypeError, ValueError):
            gain = 0.0
        for sid in feature_sets(feature):
            gains[sid] = gains.get(sid, 0.0) + gain
    return gains


def _without(model: dict, exclude) -> dict:
    drop = {int(i) for i in exclude or ()}
    if not drop:
        return model
    return {**model, "bodies": [
        {**bd, "features": [ft for ft in bd.get("features") or []
                            if int(ft.get("id", -1)) not in drop]}
        for bd in model["bodies"] if isinstance(bd, dict)]}


def build_composed(doc, analysis, mode: str = "body", exclude=(), name: str = "PcsPart",
                   undo_name: str = UNDO_NAME, after=None) -> dict:
    """Build the analysis's composed model into ``doc`` as one undo step; return what was made.

    Parameters
    ----------
    doc : FreeCAD document
    analysis : PcsAnalysis
        Its result's ``"model"`` is built.
    mode : {"body", "part"}
        PartDesign Bodies (default) or Part features with booleans.
    exclude : iterable of int
        Feature ids (the model's ``"id"``) left out.
    name : str
        Label of each body's result (``build_model``'s ``name``).
    undo_name : str
        Name of the undo transaction.
    after : callable(result), optional
        Called inside the transaction once something was built (the GUI hides the mesh and
        the sets there, so that is part of the same undo step).

    Returns
    -------
    dict
        ``build_model``'s ``{"bodies", "features", "shape"}``; a feature left out by the
        builder has ``ok`` False and its reason in ``error``; the excluded ones are not listed.

    Raises
    ------
    ValueError
        ``mode`` is unknown; the analysis has no model (a document made before the compose
        stage: analyse again); every feature is excluded; or no feature could be built. In
        each case the document is as it was.
    """
    from freecad_pcs.cad.body import build_model

    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    model = analysis_model(analysis)
    if model is None:
        raise ValueError(f"{analysis.Label} has no composed model (its result was made before "
                         "the compose stage): run PCS Analyze again")
    model = _without(model, exclude)
    n_features = sum(len(b.get("features") or []) for b in model["bodies"])
    if n_features == 0:
        raise ValueError(f"{analysis.Label}: every feature of the model is left out")
    with transaction(doc, undo_name):
        out = build_model(doc, model, mode=mode, name=name)
        built = [e for e in out["features"] if e.get("ok")]
        if not built or out["shape"].isNull() or not out["shape"].Solids:
            reasons = "; ".join(f"{e['name']}: {e.get('error')}" for e in out["features"]
                                if not e.get("ok"))
            raise ValueError(f"{analysis.Label}: none of the {n_features} features of the "
                             f"model could be built ({reasons or 'no solid'})")
        for obj in out["bodies"]:
            if obj is not None:
                _tag(obj, analysis.Name, mode)
        doc.recompute()
        if after is not None:
            after(out)
    return out


def _tag(obj, analysis_name: str, mode: str) -> None:
    for prop, value, tip in (("PcsModelOf", analysis_name,
                              "The PCS analysis whose composed model this was built from"),
                             ("PcsModelMode", mode, "body: PartDesign Body; part: Part "
                                                    "features with booleans")):
        if prop not in obj.PropertiesList:
            obj.addProperty("App::PropertyString", prop, "PCS", tip)
        setattr(obj, prop, value)


def model_objects(doc) -> list:
    """The objects of ``doc`` holding a body built by :func:`build_composed` (with a solid)."""
    if doc is None:
        return []
    out = []
    for obj in doc.Objects:
        if "PcsModelOf" not in obj.PropertiesList:
            continue
        shape = getattr(obj, "Shape", None)
        if shape is not None and not shape.isNull() and shape.Solids:
            out.append(obj)
    return out


def model_agreement(mesh_obj, shape) -> dict:
    """The agreement of ``shape`` with the mesh of ``mesh_obj`` (``occupancy.agreement``).

    Returns the dict of :func:`freecad_pcs.engine.occupancy.agreement`: ``iou``,
    ``mesh_to_model`` / ``model_to_mesh`` (``rms``, ``max``, ``rms_pct``, ``max_pct``),
    ``unexplained_share``, ``unexplained_faces`` (face indices of the mesh), ``tolerance``,
    ``diagonal``, ``seconds``. Raises ValueError when ``shape`` has no solid or the mesh has
    no facets.
    """
    from freecad_pcs.cad.deviation import shape_triangles
    from freecad_pcs.engine.occupancy import agreement

    if shape is None or shape.isNull() or not shape.Solids:
        raise ValueError("the shape to compare with the mesh has no solid")
    mv, mf = objects.mesh_arrays(mesh_obj)
    if len(mf) == 0:
        raise ValueError(f"{getattr(mesh_obj, 'Label', mesh_obj)!r} has no facets")
    sv, sf = shape_triangles(shape)
    return agreement(mv, mf, sv, sf)


def make_unexplained_mesh(doc, mesh_obj, faces, name: str = "PcsUnexplained", lift: float = 5e-4):
    """A mesh of the facets ``faces`` of ``mesh_obj`` (the ones the model does not explain).

    Facet ``i`` of the new mesh is facet ``faces[i]`` of the source, each moved by ``lift`` x
    the mesh's box diagonal along its normal (so it is drawn over a copy of the whole mesh, not
    through it). Properties: ``PcsSourceMesh`` (link to ``mesh_obj``) and ``PcsSourceFaces``
    (the source facet of each facet), which PCS Analyze uses to analyse the source mesh with
    these facets as the region of interest. Returns the new ``Mesh::Feature``.
    """
    import Mesh
    import numpy as np

    mv, mf = objects.mesh_arrays(mesh_obj)
    ids = np.asarray(sorted({int(i) for i in faces}), dtype=np.int64)
    if len(ids) == 0:
        raise ValueError("no facet to put in the unexplained mesh")
    if ids[0] < 0 or ids[-1] >= len(mf):
        raise ValueError(f"facet ids outside 0..{len(mf) - 1}: {ids[0]}..{ids[-1]}")
    tri = mv[mf[ids]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.where(length > 0, normal / np.where(length > 0, length, 1.0), 0.0)
    diag = float(np.linalg.norm(mv.max(axis=0) - mv.min(axis=0))) or 1.0
    tri = tri + (lift * diag) * normal[:, None, :]
    mesh = Mesh.Mesh()
    mesh.addFacets([tuple(tuple(map(float, p)) for p in t) for t in tri])
    obj = doc.addObject("Mesh::Feature", name)
    obj.Label = name
    obj.Mesh = mesh
    obj.addProperty("App::PropertyLink", "PcsSourceMesh", "PCS",
                    "The mesh these facets were taken from")
    obj.addProperty("App::PropertyIntegerList", "PcsSourceFaces", "PCS",
                    "Facet index in the source mesh of each facet of this mesh")
    obj.PcsSourceMesh = mesh_obj
    obj.PcsSourceFaces = [int(i) for i in ids]  # a facet dropped as degenerate: see source_region
    return obj


def source_region(mesh_obj, facets=None):
    """``(source mesh, region facet ids)`` for a mesh made by :func:`make_unexplained_mesh`.

    ``facets``: facet indices selected on ``mesh_obj`` (default or empty: all of them).
    Returns None when ``mesh_obj`` is not such a mesh or its source is gone.
    """
    if "PcsSourceFaces" not in getattr(mesh_obj, "PropertiesList", ()):
        return None
    source = getattr(mesh_obj, "PcsSourceMesh", None)
    ids = list(mesh_obj.PcsSourceFaces)
    if source is None or not ids:
        return None
    count = source.Mesh.CountFacets
    if facets and len(ids) == mesh_obj.Mesh.CountFacets:
        region = {ids[i] for i in facets if 0 <= int(i) < len(ids)}
    else:
        region = set(ids)
    return source, sorted(i for i in region if 0 <= i < count)
