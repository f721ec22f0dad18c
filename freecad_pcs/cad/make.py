"""The only creators of PcsAnalysis and PcsSet objects (Draft's ``draftmake/make_*.py`` habit).

::

    analysis = make_analysis(doc, mesh_obj, {"Seeds": 300})   # runs the engine
    sets = make_sets(doc, analysis)                           # one PcsSet per result set
    sets = apply_alternative(analysis, 0)                     # switch to alternative clustering 0

None of these opens an undo transaction: the caller (a GUI command, a script) wraps the user's
action in :func:`freecad_pcs.cad.transaction.transaction`. None recomputes the whole document
either; the objects they create are recomputed (drawn) before they return.

Every object they create is handed to the functions registered with :func:`add_view_hook`: the
workbench registers one that gives the object its view provider, so objects made from a script
or the Python console look like those the commands make (this module never imports the GUI).
"""

from __future__ import annotations

import json

import FreeCAD
import numpy as np

from freecad_pcs.cad import objects
from freecad_pcs.cad.objects import PcsAnalysis, PcsSet

#: Label of the group the sets of an analysis are put in.
SETS_GROUP_LABEL = "PcsSets"

_VIEW_HOOKS: list = []


def add_view_hook(hook) -> None:
    """Call ``hook(obj)`` for every PcsAnalysis and PcsSet created from now on (once each)."""
    if hook not in _VIEW_HOOKS:
        _VIEW_HOOKS.append(hook)


def remove_view_hook(hook) -> None:
    if hook in _VIEW_HOOKS:
        _VIEW_HOOKS.remove(hook)


def _created(obj) -> None:
    for hook in list(_VIEW_HOOKS):
        try:
            hook(obj)
        except Exception as exc:  # noqa: BLE001 - a view must never undo a created object
            FreeCAD.Console.PrintWarning(f"{obj.Label}: view hook failed: {exc}\n")


def make_analysis(doc, mesh_obj, params: dict | None = None, result=None, name="PcsAnalysis",
                  progress=None, cancel=None, model=None, arrays=None):
    """Create a ``PcsAnalysis`` of ``mesh_obj`` and give it a result.

    Parameters
    ----------
    doc : FreeCAD document
    mesh_obj : Mesh::Feature
        The mesh analysed (its placed points and facets, ``mesh_obj.Mesh.Topology``).
    params : dict, optional
        Engine parameters by property name (``Seeds``, ``Neighbors``, ``Dimension``,
        ``OutlierThreshold``, ``RandomSeed``, ``RegionFaces``, ``MaxEdge``) or the engine's
        names (``n_seeds``, ``neighbors``, ``dim``, ``outlier_threshold``, ``random_state``,
        ``roi_faces``, ``max_edge``). Missing ones keep their defaults.
    result : PcsResult, dict or JSON text, optional
        An engine result already computed for this mesh and these parameters: stored as is,
        the engine does not run. Without it :func:`freecad_pcs.engine.pipeline.analyze_mesh`
        runs now.
    progress, cancel : callables passed to the engine (see ``objects.run_engine``)
    model : MeshModel, optional
        The engine's working mesh that came with ``result`` (``analyze_mesh`` returns both):
        kept for this session so plots and alternatives need not prepare the mesh again.
    arrays : (vertices, faces), optional
        ``objects.mesh_arrays(mesh_obj)`` when the caller has them (the input key is computed
        from them instead of reading the mesh again).

    Returns
    -------
    The PcsAnalysis document object (``Status``, ``SetCount``, ``ResultJson`` set).

    Raises
    ------
    ValueError
        Bad parameters or a mesh without facets (nothing is created).
    freecad_pcs.engine.types.Cancelled, MeshError
        From the engine; the half-made object is removed again.
    """
    values = objects.normalise_params(params)
    if mesh_obj is None or not hasattr(mesh_obj, "Mesh"):
        raise ValueError(f"not a mesh feature: {mesh_obj!r}")
    obj = doc.addObject("App::FeaturePython", name)
    PcsAnalysis(obj)
    try:
        obj.Label = name
        obj.Mesh = mesh_obj
        for key, value in values.items():
            setattr(obj, key, value)
        if result is None:
            objects.run_engine(obj, progress=progress, cancel=cancel)
        else:
            objects.store_result(obj, result, None if arrays is None
                                 else objects.input_key(obj, arrays))
            if model is not None:
                objects.remember_model(obj, model, obj.InputHash or None)
        obj.purgeTouched()
    except BaseException:
        doc.removeObject(obj.Name)
        raise
    _created(obj)
    return obj


def make_set(doc, set_data: dict, analysis=None, group=None, name: str | None = None):
    """Create one ``PcsSet`` from a SET dict (``docs/result-schema.md``).

    Parameters
    ----------
    set_data : dict
        ``id``, ``kind``, ``material``, ``params``, ``section_ids``, ``color``... Missing keys
        keep defaults; hand-made dicts (tests, scripts) need only ``id``, ``kind``, ``params``.
    analysis : PcsAnalysis, optional
        Source of the section polylines drawn; without it the set draws its profiles.
    group : App::DocumentObjectGroup, optional
        Put the set in this group.
    """
    sid = int(set_data.get("id", 0))
    obj = doc.addObject("Part::FeaturePython", name or f"PcsSet{sid:03d}")
    PcsSet(obj)
    obj.Label = name or f"Set {sid} ({set_data.get('kind') or 'unknown'})"
    if analysis is not None:
        obj.Analysis = analysis
    if not set_data.get("color"):
        from freecad_pcs.engine.plot import set_color

        set_data = {**set_data, "color": set_color(sid)}
    objects.apply_set_properties(obj, set_data)
    if group is not None:
        group.addObject(obj)
    obj.recompute()
    # drawn now: not again by the next document recompute (the Body's first feature redrew
    # every set, a second for busted.STL's five)
    obj.purgeTouched()
    objects.apply_color(obj)
    _created(obj)
    return obj


def sets_group(doc, analysis, create: bool = True):
    """Return the group holding ``analysis``'s sets (created if missing and ``create``)."""
    for obj in doc.Objects:
        if (obj.TypeId == "App::DocumentObjectGroup"
                and getattr(obj, "PcsAnalysisName", None) == analysis.Name):
            return obj
    if not create:
        return None
    group = doc.addObject("App::DocumentObjectGroup", SETS_GROUP_LABEL)
    group.Label = SETS_GROUP_LABEL
    group.addProperty("App::PropertyString", "PcsAnalysisName", "PCS",
                      objects.QT_TRANSLATE_NOOP("App::Property",
                                                "Name of the PcsAnalysis whose sets these are"))
    group.PcsAnalysisName = analysis.Name
    objects.set_read_only(group, "PcsAnalysisName")
    return group


def remove_sets(doc, analysis) -> int:
    """Remove ``analysis``'s PcsSet objects (not their group); return how many."""
    found = objects.sets_of(analysis)
    for obj in found:
        doc.removeObject(obj.Name)
    return len(found)


def make_sets(doc, analysis) -> list:
    """Create one ``PcsSet`` per set of the analysis (replacing the ones it had).

    The sets come from the chosen clustering (``analysis.Alternative``; -1 the engine's best)
    and go into an ``App::DocumentObjectGroup`` labelled ``PcsSets``. Returns them ordered by
    set id.
    """
    if not objects.is_analysis(analysis):
        raise ValueError(f"not a PcsAnalysis: {getattr(analysis, 'Label', analysis)!r}")
    remove_sets(doc, analysis)
    group = sets_group(doc, analysis)
    created = [make_set(doc, st, analysis=analysis, group=group)
               for st in objects.active_sets(analysis)]
    analysis.SetCount = len(created)
    return created


def alternative_sets(analysis, index: int) -> list[dict]:
    """Return the SET dicts of alternative clustering ``index`` of an analysis's result.

    The sets are rebuilt from that clustering's labels; their kinds and parameters are filled
    by the engine's sweeps stage when it is available (it needs the mesh, which is prepared
    again: a few seconds), else they stay ``unknown``.
    """
    from freecad_pcs.engine import pipeline

    result = objects.result_of(analysis)
    if result is None:
        raise ValueError(f"{analysis.Label}: no result to choose an alternative from")
    alts = result.alternatives or []
    if not 0 <= index < len(alts):
        raise ValueError(f"{analysis.Label}: alternative {index} does not exist; "
                         f"there are {len(alts)}")
    labels = alts[index]["labels"]
    if len(labels) != len(result.sections):
        raise ValueError(f"{analysis.Label}: alternative {index} labels {len(labels)} "
                         f"sections, the result has {len(result.sections)}")
    result.labels = np.asarray(labels, dtype=np.int64)
    result.sets = pipeline.build_sets(result, result.labels)
    try:
        from freecad_pcs.engine import sweeps
    except ImportError:
        sweeps = None
    if sweeps is not None and analysis.Mesh is not None:
        sweeps.describe_sets(result, objects.working_model(analysis))
    return json.loads(json.dumps(result.to_dict(include_timings=False)["sets"]))


def apply_alternative(analysis, index: int) -> list:
    """Switch ``analysis`` to alternative clustering ``index`` and re-create its sets.

    ``index`` -1 goes back to the engine's best clustering. The engine's result itself is kept
    unchanged (``ResultJson``); the chosen sets are stored in ``AlternativeSetsJson`` and
    ``Alternative``, so the choice survives saving. Returns the new PcsSet objects.
    """
    index = int(index)
    if index < 0:
        analysis.AlternativeSetsJson = ""
        analysis.Alternative = -1
    else:
        sets = alternative_sets(analysis, index)
        analysis.AlternativeSetsJson = json.dumps(sets, separators=(",", ":"))
        analysis.Alternative = index
    FreeCAD.Console.PrintLog(f"{analysis.Label}: clustering {index} chosen\n")
    return make_sets(analysis.Document, analysis)
