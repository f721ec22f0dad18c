"""Commands of the PCS workbench, registered with FreeCADGui when this module is imported.

``InitGui.py`` imports this module inside ``PcsWorkbench.Initialize`` and puts :data:`COMMANDS`
on the workbench's toolbar and menu, in that order.

Each command that changes the document is one undo step and leaves the document as it was when
it fails or is cancelled; errors are one line in the report view, never a dialog. The work of the
commands without a task panel is in plain functions (:func:`build`, :func:`deviation`,
:func:`export_sections`) that scripts and tests call too.
"""

from __future__ import annotations

import os
import time

import FreeCAD
import FreeCADGui

import freecad_pcs
from freecad_pcs.gui import common
from freecad_pcs.gui.common import ICON_DIR, icon_path  # noqa: F401 - part of this module's API


def _panel_open() -> bool:
    try:
        return bool(FreeCADGui.Control.activeDialog())
    except (AttributeError, RuntimeError):
        return False


# -- the work of the commands ---------------------------------------------------------------

BUILD_UNDO = "PCS Build features"
DEVIATION_UNDO = "PCS Deviation"
EXPORT_NAME = "PCS Export sections"


def build(doc=None, analysis=None, fuse: bool = True):
    """Build features from the enabled sets in one undo step; return build_features' result.

    Sets of ``analysis`` only when given (default: every enabled set of ``doc``). A set that
    fails is reported in one line and skipped; when no set at all could be built, nothing is
    kept and None is returned.
    """
    from freecad_pcs.cad.build import build_features

    doc = doc or common.active_document()
    sets = common.enabled_sets(doc, analysis) if doc is not None else []
    if not sets:
        common.report_warning(BUILD_UNDO, "no enabled PCS sets: run PCS Analyze (and enable "
                                          "sets in PCS Choose sets) first")
        return None
    began = time.perf_counter()
    try:
        with common.wait_cursor(), common.undo_step(doc, BUILD_UNDO):
            result = build_features(doc, sets, fuse=fuse)
            built = [k for k, e in result.items() if k != "fused" and e.get("feature")]
            if not built:
                raise ValueError(f"none of the {len(sets)} enabled sets could be built "
                                 "(see the lines above)")
            doc.recompute()
            # hide the meshes and every set of the analyses built from, the disabled ones too
            analyses = {s.Analysis.Name: s.Analysis for s in sets if s.Analysis is not None}
            _hide_inputs(doc, analyses.values(), sets)
    except Exception as exc:  # noqa: BLE001 - the transaction was aborted; one line
        common.report_error(BUILD_UNDO, exc)
        return None
    part = result.get("fused")
    shape = part.Shape if part is not None else None
    volume = f", part {part.Label} volume {shape.Volume:.6g}" if shape is not None else ""
    failed = len(sets) - len(built)
    common.report_message(BUILD_UNDO, f"{len(built)} features from {len(sets)} sets"
                                      f"{f' ({failed} not built)' if failed else ''}{volume} "
                                      f"in {time.perf_counter() - began:.1f} s")
    common.fit_view(doc)
    return result


def _hide_inputs(doc, analyses, sets=()) -> None:
    """Hide the meshes and every set of ``analyses`` (and ``sets``), as a build does."""
    from freecad_pcs.cad.objects import sets_of

    analyses = [a for a in analyses if a is not None]
    meshes = {a.Mesh.Name: a.Mesh for a in analyses if getattr(a, "Mesh", None) is not None}
    all_sets = {o.Name: o for a in analyses for o in sets_of(a)}
    all_sets.update({o.Name: o for o in sets})
    for obj in [*meshes.values(), *all_sets.values()]:
        common.set_visible(obj, False)


def build_model(doc, analysis, mode: str = "body", exclude=()):
    """Build the analysis's composed model in one undo step; return ``(result, error)``.

    ``mode`` ``"body"`` (PartDesign Body) or ``"part"`` (Part features with booleans);
    ``exclude``: feature ids left out. The mesh and the analysis's sets are hidden in the
    same undo step. On failure nothing is kept, ``result`` is None and ``error`` is the one
    line written to the report view.
    """
    from freecad_pcs.cad.model import build_composed

    began = time.perf_counter()
    try:
        with common.wait_cursor():
            out = build_composed(doc, analysis, mode=mode, exclude=exclude,
                                 undo_name=BUILD_UNDO,
                                 after=lambda _out: _hide_inputs(doc, [analysis]))
    except Exception as exc:  # noqa: BLE001 - the transaction was aborted; one line
        common.report_error(BUILD_UNDO, exc)
        return None, common.one_line(exc)
    ok = [e for e in out["features"] if e.get("ok") and e.get("type") != "link"]
    links = [e for e in out["features"] if e.get("ok") and e.get("type") == "link"]
    failed = [e for e in out["features"] if not e.get("ok")]
    what = "PartDesign Body" if mode == "body" else "Part features"
    bodies = [b for b in out["bodies"] if b is not None]
    shape = out["shape"]
    left = f", {len(exclude)} left out by you" if exclude else ""
    linked = (f" ({len(links)} of them Links to a Body, the same part placed again)"
              if links else "")
    not_built = (f", not built: {', '.join(e['name'] for e in failed)}" if failed else "")
    common.report_message(
        BUILD_UNDO, f"{analysis.Label}: composed model as {what}: {len(ok)} features in "
                    f"{len(bodies)} bodies{linked}{left}{not_built}; volume "
                    f"{shape.Volume:.6g} in {time.perf_counter() - began:.1f} s")
    common.fit_view(doc)
    return out, None


UNEXPLAINED_NAME = "PcsUnexplained"


def _previous_deviation(doc):
    return [o for o in doc.Objects if "DeviationRMS" in o.PropertiesList
            or ("PcsSourceFaces" in o.PropertiesList and o.Label.startswith(UNEXPLAINED_NAME))]


def _pct(side: dict | None) -> str:
    if not side:
        return "-"
    return (f"RMS {side['rms']:.4g} ({side['rms_pct']:.2f} %), max {side['max']:.4g} "
            f"({side['max_pct']:.2f} %)")


def agreement_line(agree: dict, unexplained=None) -> str:
    """The report line of an agreement dict (``cad.model.model_agreement``)."""
    faces = len(agree.get("unexplained_faces") or [])
    where = (f" ({faces} facets, red in {unexplained.Label}: select them and run PCS Analyze "
             "to analyse those regions again)" if unexplained is not None else "")
    return (f"volumetric IoU {agree['iou']:.3f}; mesh to model {_pct(agree.get('mesh_to_model'))}"
            f"; model to mesh {_pct(agree.get('model_to_mesh'))} (% of the diagonal "
            f"{agree.get('diagonal', 0.0):.4g}); not explained: "
            f"{100.0 * agree.get('unexplained_share', 0.0):.1f} % of the surface{where}")


def deviation(doc=None, analysis=None):
    """Measure the mesh against the built part; show it coloured; return ``(obj, dev, agree)``.

    One undo step: the coloured mesh copy ``PcsDeviation`` (a previous one is replaced), the
    mesh's facets the part does not explain as a red mesh ``PcsUnexplained`` (when there are
    any; selecting it, or facets of it, and running PCS Analyze analyses the mesh there), the
    part and the mesh hidden. Distances (RMS, max), the volumetric IoU, both deviations (also
    in % of the diagonal) and the unexplained share go to the report view. Returns None on
    failure.
    """
    from freecad_pcs.cad.deviation import make_deviation_mesh, mesh_deviation
    from freecad_pcs.cad.model import make_unexplained_mesh, model_agreement

    doc = doc or common.active_document()
    shape = common.built_shape(doc) if doc is not None else None
    if shape is None:
        common.report_warning(DEVIATION_UNDO, "no built part: run PCS Build features first")
        return None
    if analysis is None:
        # the analysis the latest composed model was built from, else the current one
        built_from = [getattr(o, "PcsModelOf", "") for o in common.built_objects(doc)]
        analysis = (doc.getObject(built_from[-1]) if built_from and built_from[-1] else None) \
            or common.current_analysis(doc)
    mesh_obj = getattr(analysis, "Mesh", None) if analysis is not None else None
    if mesh_obj is None:
        mesh_obj = common.selected_mesh()
    if mesh_obj is None or not common.is_mesh_feature(mesh_obj):
        common.report_warning(DEVIATION_UNDO, "no mesh to compare with: the analysis has no "
                                              "mesh and none is selected")
        return None
    unexplained = None
    try:
        with common.wait_cursor():
            dev = mesh_deviation(mesh_obj, shape)
            agree = model_agreement(mesh_obj, shape)
        with common.undo_step(doc, DEVIATION_UNDO):
            for old in _previous_deviation(doc):
                doc.removeObject(old.Name)
            obj = make_deviation_mesh(doc, mesh_obj, dev)
            faces = agree.get("unexplained_faces") or []
            if len(faces):
                unexplained = make_unexplained_mesh(doc, mesh_obj, faces, UNEXPLAINED_NAME)
                for prop, value, tip in (
                        ("IoU", agree["iou"], "Volumetric IoU of the part with the mesh"),
                        ("UnexplainedShare", agree["unexplained_share"],
                         "Share of the mesh's area farther from the part than the tolerance")):
                    unexplained.addProperty("App::PropertyFloat", prop, "Agreement", tip)
                    setattr(unexplained, prop, float(value))
            doc.recompute()
            common.set_visible(mesh_obj, False)
            for item in common.built_objects(doc):
                common.set_visible(item, False)
    except Exception as exc:  # noqa: BLE001 - the transaction was aborted; one line
        common.report_error(DEVIATION_UNDO, exc)
        return None
    vobj = getattr(obj, "ViewObject", None)
    if vobj is not None:
        try:
            vobj.Coloring = True
            vobj.Lighting = "Two side"
        except (AttributeError, ValueError):
            pass
    uvobj = getattr(unexplained, "ViewObject", None)
    if uvobj is not None:
        try:
            uvobj.ShapeColor = (0.9, 0.05, 0.05)
            uvobj.Lighting = "Two side"
        except (AttributeError, ValueError):
            pass
    common.report_message(
        DEVIATION_UNDO, f"{mesh_obj.Label} to the part: RMS {dev.rms:.4g}, max {dev.max:.4g}, "
                        f"mean {dev.mean:.4g} ({len(dev.distances)} of {dev.n_points} points, "
                        f"{dev.seconds:.1f} s); colours blue 0 to red {dev.max:.4g}; "
                        + agreement_line(agree, unexplained))
    common.fit_view(doc)
    return obj, dev, agree


def export_sections(analysis=None, path: str | None = None, n_points: int = 100):
    """Write the analysis's sets' sections as CSV and JSON; return ``(csv, json)`` paths.

    ``path`` names either file (its extension is replaced); without it a file dialog asks.
    Returns None when cancelled or on failure (one line in the report view).
    """
    from freecad_pcs.cad.export import export_csv, export_json

    analysis = analysis or common.current_analysis()
    if analysis is None:
        common.report_warning(EXPORT_NAME, "no PCS analysis in the active document")
        return None
    if path is None:
        path = _ask_path(analysis)
        if not path:
            return None
    base = os.path.splitext(str(path))[0]
    csv_path, json_path = base + ".csv", base + ".json"
    try:
        with common.wait_cursor():
            rows = export_csv(csv_path, analysis, n_points=n_points)
            doc = export_json(json_path, analysis, n_points=n_points)
    except (OSError, ValueError) as exc:
        common.report_error(EXPORT_NAME, f"{base}: {exc}")
        return None
    sections = sum(len(s["sections"]) for s in doc["sets"])
    common.report_message(EXPORT_NAME, f"{len(doc['sets'])} sets, {sections} sections, "
                                       f"{rows} points -> {csv_path}, {json_path}")
    return csv_path, json_path


def _ask_path(analysis):
    from PySide import QtGui

    folder = os.path.dirname(getattr(analysis.Document, "FileName", "") or "") or \
        os.path.expanduser("~")
    default = os.path.join(folder, f"{analysis.Mesh.Label if analysis.Mesh else 'pcs'}"
                                   "_sections.csv")
    answer = QtGui.QFileDialog.getSaveFileName(
        FreeCADGui.getMainWindow(), "Export sections (CSV and JSON)", default,
        "CSV and JSON (*.csv *.json);;All files (*)")
    return answer[0] if isinstance(answer, tuple) else answer


# -- the commands ---------------------------------------------------------------------------


class AboutCommand:
    """PCS_About: write the workbench's version and its engine's state to the report view."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_About"),
            "MenuText": "About PCS Reverse",
            "ToolTip": "Show the freecad-pcs version and whether the engine's packages load",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        return True

    def Activated(self):  # noqa: N802 - FreeCAD's name
        from freecad_pcs.cad.env import missing_engine_modules

        version = ".".join(FreeCAD.Version()[:3])
        missing = missing_engine_modules()
        engine = "engine packages: ok" if not missing else "missing: " + ", ".join(missing)
        FreeCAD.Console.PrintMessage(
            f"freecad-pcs {freecad_pcs.__version__} on FreeCAD {version}; {engine}\n"
        )


class AnalyzeCommand:
    """PCS_Analyze: find the prominent cross-sections of the selected mesh and their sets."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_Analyze"),
            "MenuText": "Analyze mesh",
            "ToolTip": "Find the prominent cross-sections of the selected mesh and group them "
                       "into sweep sets (selected facets: only there)",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        return common.active_document() is not None and not _panel_open() and \
            common.selected_mesh() is not None

    def Activated(self):  # noqa: N802 - FreeCAD's name
        from freecad_pcs.gui.task_analyze import open_analyze

        open_analyze()


class ChooseSetsCommand:
    """PCS_ChooseSets: the sets of an analysis in a table; enable, disable, re-cluster."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_ChooseSets"),
            "MenuText": "Choose sets",
            "ToolTip": "Review the sets of an analysis: enable or disable them, or pick "
                       "another clustering",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        return not _panel_open() and bool(
            common.pcs_objects(common.active_document(), "PcsAnalysis"))

    def Activated(self):  # noqa: N802 - FreeCAD's name
        from freecad_pcs.gui.task_sets import open_choose_sets

        open_choose_sets()


class BuildFeaturesCommand:
    """PCS_BuildFeatures: the composed model as a PartDesign Body (or Part features, or one
    feature per set), chosen in a task panel."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_BuildFeatures"),
            "MenuText": "Build features",
            "ToolTip": "Build the analysis's composed model as a PartDesign Body of sketches "
                       "and Pad / Pocket / Revolution / Groove / Helix / Pipe / Loft (or as "
                       "Part features, or one "
                       "feature per enabled set); choose the features in the panel",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        if _panel_open():
            return False
        doc = common.active_document()
        return bool(common.enabled_sets(doc)) or common.has_model(doc)

    def Activated(self):  # noqa: N802 - FreeCAD's name
        from freecad_pcs.gui.task_build import open_build

        scope = _selected_analysis()
        open_build(scope or common.current_analysis(), sets_scope=scope)


class DeviationCommand:
    """PCS_Deviation: distances from the mesh to the built part, as colours."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_Deviation"),
            "MenuText": "Deviation",
            "ToolTip": "Measure how far the mesh is from the built part: RMS and maximum in "
                       "the report view, a mesh coloured blue (close) to red (far)",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        return not _panel_open() and common.has_built_features(common.active_document())

    def Activated(self):  # noqa: N802 - FreeCAD's name
        deviation()


class ExportSectionsCommand:
    """PCS_ExportSections: the sets' resampled sections as CSV and JSON files."""

    def GetResources(self):  # noqa: N802 - FreeCAD's name
        return {
            "Pixmap": icon_path("PCS_ExportSections"),
            "MenuText": "Export sections",
            "ToolTip": "Write every set's cross-sections, resampled and aligned, as CSV and "
                       "JSON files (for a loft in another CAD system)",
        }

    def IsActive(self):  # noqa: N802 - FreeCAD's name
        return bool(common.pcs_objects(common.active_document(), "PcsAnalysis"))

    def Activated(self):  # noqa: N802 - FreeCAD's name
        export_sections()


def _selected_analysis():
    """The analysis the selection names (None: every enabled set of the document)."""
    for obj in common.selected_objects():
        kind = getattr(getattr(obj, "Proxy", None), "Type", None)
        if kind in ("PcsAnalysis", "PcsSet"):
            return common.current_analysis(obj.Document)
    return None


def _register(name: str, command) -> None:
    if name not in FreeCADGui.listCommands():
        FreeCADGui.addCommand(name, command)


_register("PCS_Analyze", AnalyzeCommand())
_register("PCS_ChooseSets", ChooseSetsCommand())
_register("PCS_BuildFeatures", BuildFeaturesCommand())
_register("PCS_Deviation", DeviationCommand())
_register("PCS_ExportSections", ExportSectionsCommand())
_register("PCS_About", AboutCommand())

#: Command names in toolbar and menu order; workflow commands go before PCS_About.
COMMANDS = ["PCS_Analyze", "PCS_ChooseSets", "PCS_BuildFeatures", "PCS_Deviation",
            "PCS_ExportSections", "PCS_About"]

try:
    from freecad_pcs.gui import viewproviders as _viewproviders

    from freecad_pcs.cad import make as _make

    _viewproviders.install_restore_observer()
    _make.add_view_hook(_viewproviders.attach)  # every PCS object made, by command or script
    for _doc in FreeCAD.listDocuments().values():  # files opened before the workbench loaded
        if _viewproviders.attach_all(_doc):
            _viewproviders.show_on_open(_doc)
except Exception as _exc:  # noqa: BLE001 - never break the workbench's start-up
    FreeCAD.Console.PrintWarning(f"freecad-pcs: no restore observer: {_exc}\n")
