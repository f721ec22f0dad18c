"""Shared helpers of the Gui layer: icons, report-view lines, selection, undo steps, views.

Nothing here creates document objects. Everything is cheap enough for a command's ``IsActive``
unless its docstring says otherwise.
"""

from __future__ import annotations

import contextlib
import os
import re

import FreeCAD
import FreeCADGui

import freecad_pcs

#: Folder of the SVG icons (``resources/icons`` beside the package).
ICON_DIR = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(freecad_pcs.__file__))), "resources", "icons"
)


def icon_path(name: str) -> str:
    """Return the absolute path of icon ``name`` (``"PCS_About"`` or ``"PCS_About.svg"``)."""
    if not name.endswith(".svg"):
        name += ".svg"
    return os.path.join(ICON_DIR, name)


# -- report view ----------------------------------------------------------------------------


def one_line(text) -> str:
    """Return ``text`` (a message or an exception) as one line without trailing spaces."""
    if isinstance(text, BaseException):
        message = str(text).strip() or type(text).__name__
        text = message if isinstance(text, ValueError) else f"{type(text).__name__}: {message}"
    return re.sub(r"\s*\n\s*", "; ", str(text)).strip()


def report_error(context: str, text) -> None:
    """Write ``context: text`` as one line to the report view, as an error."""
    FreeCAD.Console.PrintError(f"{context}: {one_line(text)}\n")


def report_warning(context: str, text) -> None:
    """Write ``context: text`` as one line to the report view, as a warning."""
    FreeCAD.Console.PrintWarning(f"{context}: {one_line(text)}\n")


def report_message(context: str, text) -> None:
    """Write ``context: text`` as one line to the report view."""
    FreeCAD.Console.PrintMessage(f"{context}: {one_line(text)}\n")


# -- Qt -------------------------------------------------------------------------------------


def standard_buttons(*names: str) -> int:
    """Return the ``QDialogButtonBox`` flags ``names`` (``"Ok"``, ``"Cancel"``...) as an int.

    PySide2's flags convert with ``int``; PySide6's are Python enums with ``.value``.
    """
    from PySide import QtGui

    value = 0
    for name in names:
        flag = getattr(QtGui.QDialogButtonBox, name)
        try:
            value |= int(flag)
        except TypeError:
            value |= int(flag.value)
    return value


@contextlib.contextmanager
def wait_cursor():
    """Show the busy cursor for the block."""
    from PySide import QtCore, QtGui

    QtGui.QApplication.setOverrideCursor(QtGui.QCursor(QtCore.Qt.WaitCursor))
    try:
        yield
    finally:
        QtGui.QApplication.restoreOverrideCursor()


# -- undo -----------------------------------------------------------------------------------


def undo_step(doc, name: str):
    """One undo transaction ``name`` around the block: ``cad.transaction.transaction`` (which
    also closes the application's pending name when the block changed nothing)."""
    from freecad_pcs.cad.transaction import transaction

    return transaction(doc, name)


def close_pending_transaction(doc, name: str) -> None:
    """Close the application's active transaction ``name`` if ``doc`` recorded nothing in it."""
    from freecad_pcs.cad.transaction import close_pending_transaction as close

    close(doc, name)


# -- documents and selection ----------------------------------------------------------------


def active_document():
    """Return the active App document or None."""
    return FreeCAD.ActiveDocument


def is_mesh_feature(obj) -> bool:
    """True if ``obj`` is a ``Mesh::Feature`` (or derived)."""
    try:
        return bool(obj is not None and obj.isDerivedFrom("Mesh::Feature"))
    except (AttributeError, ReferenceError, RuntimeError):
        return False


def selected_objects() -> list:
    """Return the selected document objects of the active document."""
    try:
        return list(FreeCADGui.Selection.getSelection())
    except (AttributeError, RuntimeError):
        return []


def selected_mesh():
    """Return the first selected Mesh::Feature with facets, or None."""
    for obj in selected_objects():
        if is_mesh_feature(obj) and obj.Mesh.CountFacets > 0:
            return obj
    return None


_FACET = re.compile(r"^Facet(\d+)$")


def selected_facets(mesh_obj) -> list[int]:
    """Return the sorted 0-based facet indices selected on ``mesh_obj``.

    Sub-element names count from 1, as FreeCAD's mesh view provider writes them when a facet
    is picked (``'Facet12'`` is facet index 11; it maps a name back with ``index - 1``), like
    Part's ``Face1``. Names outside the mesh (or ``Facet0``) are dropped.
    """
    found = set()
    count = mesh_obj.Mesh.CountFacets
    try:
        selection = FreeCADGui.Selection.getSelectionEx()
    except (AttributeError, RuntimeError):
        return []
    for item in selection:
        if item.ObjectName != mesh_obj.Name or item.DocumentName != mesh_obj.Document.Name:
            continue
        for name in item.SubElementNames:
            match = _FACET.match(name.split(".")[-1])
            if match and 1 <= int(match.group(1)) <= count:
                found.add(int(match.group(1)) - 1)
    return sorted(found)


def pcs_objects(doc, kind: str) -> list:
    """Return the objects of ``doc`` whose proxy type is ``kind`` (``"PcsAnalysis"``...)."""
    if doc is None:
        return []
    out = []
    for obj in doc.Objects:
        if getattr(getattr(obj, "Proxy", None), "Type", None) == kind:
            out.append(obj)
    return out


def current_analysis(doc=None):
    """Return the PcsAnalysis the user means, or None.

    The selected analysis; else the analysis of a selected set; else the analysis of the
    selected mesh; else the last analysis of the document.
    """
    doc = doc or active_document()
    if doc is None:
        return None
    analyses = pcs_objects(doc, "PcsAnalysis")
    if not analyses:
        return None
    for obj in selected_objects():
        kind = getattr(getattr(obj, "Proxy", None), "Type", None)
        if kind == "PcsAnalysis" and obj.Document == doc:
            return obj
        if kind == "PcsSet" and getattr(obj, "Analysis", None) is not None:
            return obj.Analysis
        if is_mesh_feature(obj):
            for analysis in reversed(analyses):
                if analysis.Mesh == obj:
                    return analysis
    return analyses[-1]


def enabled_sets(doc, analysis=None) -> list:
    """Return the enabled PcsSet objects of ``doc`` (of ``analysis`` only, when given)."""
    out = []
    for obj in pcs_objects(doc, "PcsSet"):
        if not obj.Enabled:
            continue
        if analysis is not None and obj.Analysis != analysis:
            continue
        out.append(obj)
    return sorted(out, key=lambda o: o.SetId)


def feature_groups(doc) -> list:
    """Return the ``Features_set<N>`` groups made by ``build_features``."""
    if doc is None:
        return []
    return [o for o in doc.Objects
            if o.TypeId == "App::DocumentObjectGroup" and "PcsSetId" in o.PropertiesList]


def built_part(doc):
    """Return the fused part made by ``build_features`` (label ``PcsPart``), or None."""
    if doc is None:
        return None
    parts = [o for o in doc.Objects
             if o.Label.startswith("PcsPart") and hasattr(o, "Shape") and not o.Shape.isNull()]
    return parts[-1] if parts else None


def built_features(doc) -> list:
    """Return the solid features inside the ``Features_set<N>`` groups."""
    out = []
    for group in feature_groups(doc):
        for obj in group.Group:
            shape = getattr(obj, "Shape", None)
            if shape is not None and not shape.isNull() and shape.Solids:
                out.append(obj)
    return out


def model_objects(doc) -> list:
    """Return the bodies built from a composed model (``cad.model.build_composed``)."""
    from freecad_pcs.cad.model import model_objects as found

    return found(doc)


def has_model(doc) -> bool:
    """True when an analysis of ``doc`` has a composed model to build."""
    from freecad_pcs.cad.model import analysis_model

    for analysis in pcs_objects(doc, "PcsAnalysis"):
        try:
            if analysis_model(analysis) is not None:
                return True
        except (ValueError, RuntimeError):
            continue
    return False


def has_built_features(doc) -> bool:
    """True when ``doc`` holds features built from sets or a composed model's bodies."""
    return bool(feature_groups(doc)) or bool(model_objects(doc))


def _last_index(doc, objs) -> int:
    names = {o.Name for o in objs}
    found = [k for k, o in enumerate(doc.Objects) if o.Name in names]
    return found[-1] if found else -1


def built_objects(doc) -> list:
    """The objects of the latest build: the composed model's bodies, or the fused part (else
    the features) built from sets, whichever was made last."""
    if doc is None:
        return []
    models = model_objects(doc)
    part = built_part(doc)
    from_sets = [part] if part is not None and "PcsModelOf" not in part.PropertiesList \
        else built_features(doc)
    if models and _last_index(doc, models) >= _last_index(doc, from_sets):
        # the bodies of the latest model build (same analysis as the last one made)
        last = models[-1].PcsModelOf
        return [o for o in models if o.PcsModelOf == last]
    return from_sets


def built_shape(doc):
    """Return the shape to compare with the mesh: the latest build's solids (see
    :func:`built_objects`), one solid as is, several as a compound."""
    import Part

    solids = [s for obj in built_objects(doc) for s in obj.Shape.Solids]
    if not solids:
        return None
    return solids[0] if len(solids) == 1 else Part.Compound(solids)


# -- the 3D view ----------------------------------------------------------------------------


def gui_document(doc):
    """Return the Gui document of ``doc`` or None (no GUI, or closed)."""
    try:
        return FreeCADGui.getDocument(doc.Name)
    except (NameError, RuntimeError, AttributeError):
        return None


def fit_view(doc, isometric: bool = True) -> None:
    """Fit the 3D view of ``doc`` to what is visible (isometric first)."""
    gdoc = gui_document(doc)
    view = getattr(gdoc, "ActiveView", None) if gdoc is not None else None
    if view is None or not hasattr(view, "fitAll"):
        return
    try:
        if isometric:
            view.viewIsometric()
        view.fitAll()
    except (RuntimeError, AttributeError):
        pass


def set_visible(obj, visible: bool) -> None:
    """Show or hide ``obj`` (ignores objects already gone)."""
    try:
        obj.Visibility = bool(visible)
    except (AttributeError, ReferenceError, RuntimeError):
        pass


def task_form(object_name: str, title: str, command: str):
    """A task panel's widget with its vertical layout: ``(form, layout)``."""
    from PySide import QtGui

    form = QtGui.QWidget()
    form.setObjectName(object_name)
    form.setWindowTitle(title)
    form.setWindowIcon(QtGui.QIcon(icon_path(command)))
    return form, QtGui.QVBoxLayout(form)


def table_widget(name: str, columns, tips, min_height: int):
    """A read-only, row-selecting table with tooltips on its column headers."""
    from PySide import QtGui

    table = QtGui.QTableWidget(0, len(columns))
    table.setObjectName(name)
    table.setHorizontalHeaderLabels(list(columns))
    for col, tip in enumerate(tips):
        table.horizontalHeaderItem(col).setToolTip(tip)
    table.verticalHeader().setVisible(False)
    table.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
    table.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
    table.setMinimumHeight(min_height)
    table.horizontalHeader().setStretchLastSection(True)
    return table


class TaskPanel:
    """What every PCS task panel shares: OK / Cancel, ``show`` in the task view and a
    ``_close`` that closes it once."""

    shown = False
    _closed = False

    def getStandardButtons(self):  # noqa: N802 - FreeCAD's name
        return standard_buttons("Ok", "Cancel")

    def show(self) -> None:
        """Show this panel in the task view."""
        FreeCADGui.Control.showDialog(self)
        self.shown = True

    def _close(self):
        if self._closed:
            return
        self._closed = True
        if self.shown:
            self.shown = False
            FreeCADGui.Control.closeDialog()
