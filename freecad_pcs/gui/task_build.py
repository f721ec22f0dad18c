"""The PCS Build features task panel: what to build, and which of the model's features.

Three ways to build, in a combo box:

- **PartDesign Body (composed)** (the default): the analysis's composed model (the engine's
  compose stage: the features that make the part agree best with the mesh, in order, each
  adding or cutting material) as a PartDesign Body of sketches, Pads, Pockets, Revolutions and
  Grooves;
- **Part features (composed)**: the same model as Part-workbench features with booleans;
- **One feature per set (no composition)**: the older way, one feature per enabled set,
  fused.

The table lists the model's features (name, add or cut, IoU gained, where it came from) with a
check box each: an unchecked feature is left out. Nothing changes in the document until OK,
which builds in one undo step (the mesh and the sets are hidden then); Cancel leaves the
document as it was. An analysis made before the compose stage has no model: only the third
choice is offered.

Scripts and tests::

    panel = BuildPanel(analysis)
    panel.set_mode("part")               # "body", "part" or "sets"
    panel.set_included(feature_id, False)
    panel.accept()                       # or panel.reject()
    panel.result                         # what was built (None until built)
"""

from __future__ import annotations

import FreeCADGui
from PySide import QtCore, QtGui

from freecad_pcs.gui import common

#: Name of the panel (and of its undo step, the Build features command's).
UNDO_NAME = "PCS Build features"

#: ``(mode, combo text, tooltip)`` in combo order; the first is the default.
MODES = (
    ("body", "PartDesign Body (composed)",
     "The composed model as a PartDesign Body: sketches with Pad / Pocket / Revolution / "
     "Groove / Helix / Pipe / Loft, in the order the composition chose (edit it like a "
     "designed part)"),
    ("part", "Part features (composed)",
     "The composed model as Part-workbench extrusions, revolutions, sweeps and lofts "
     "joined by booleans"),
    ("sets", "One feature per set (no composition)",
     "One feature for each enabled set (see Choose sets), fused into one part"),
)

COLUMNS = ("Feature", "Role", "Gain", "Source")
COLUMN_TIPS = ("Check to build the feature; its name in the model tree",
               "add: adds material (Pad, Revolution); cut: removes it (Pocket, Groove)",
               "Volumetric IoU with the mesh gained when the feature was added",
               "Where the feature's profile came from")
COL_FEATURE, COL_ROLE, COL_GAIN, COL_SOURCE = range(len(COLUMNS))


class BuildPanel(common.TaskPanel):
    """Task panel of PCS_BuildFeatures for one PcsAnalysis (``form``, ``accept``, ``reject``).

    ``sets_scope``: the analysis whose enabled sets the "one feature per set" mode builds
    (None: every enabled set of the document, as the command did before the panel).
    """

    def __init__(self, analysis, sets_scope=None):
        from freecad_pcs.cad import model, objects

        if not objects.is_analysis(analysis):
            raise ValueError(f"not a PcsAnalysis: {getattr(analysis, 'Label', analysis)!r}")
        self.doc = analysis.Document
        self.analysis = analysis
        self.sets_scope = sets_scope
        self.features = model.model_features(analysis)
        self.result = None
        self.error = None
        self.shown = False
        self._closed = False
        self.form = self._build_form()
        self._fill_table()
        self.set_mode("body" if self.features else "sets")

    # -- the form ---------------------------------------------------------------------------

    def _build_form(self):
        form, layout = common.task_form("PcsBuildPanel", "PCS Build features", "PCS_BuildFeatures")

        self.info = QtGui.QLabel()
        self.info.setWordWrap(True)
        layout.addWidget(self.info)

        line = QtGui.QHBoxLayout()
        line.addWidget(QtGui.QLabel("Build:"))
        self.combo = QtGui.QComboBox()
        self.combo.setObjectName("mode")
        for k, (mode, text, tip) in enumerate(MODES):
            self.combo.addItem(text, mode)
            self.combo.setItemData(k, tip, QtCore.Qt.ToolTipRole)
        self.combo.currentIndexChanged.connect(self._on_combo)
        line.addWidget(self.combo, 1)
        layout.addLayout(line)

        self.table = common.table_widget("features", COLUMNS, COLUMN_TIPS, 150)
        self.table.itemChanged.connect(lambda _item: self._update_info())
        layout.addWidget(self.table, 1)
        return form

    def _fill_table(self):
        from freecad_pcs.cad import model, objects

        disabled = {o.SetId for o in objects.sets_of(self.analysis) if not o.Enabled}
        bodies = {f["body"] for f in self.features}
        self.table.blockSignals(True)
        try:
            self.table.setRowCount(len(self.features))
            for row, ft in enumerate(self.features):
                name = str(ft.get("name") or f"Feature {ft.get('id')}")
                if len(bodies) > 1:
                    name = f"{name} (body {ft['body']})"
                gain = ft.get("gain")
                cells = (name, str(ft.get("role", "?")),
                         f"{float(gain):.3f}" if isinstance(gain, (int, float)) else "-",
                         str(ft.get("source") or "-"))
                for col, text in enumerate(cells):
                    item = QtGui.QTableWidgetItem(text)
                    item.setFlags(QtCore.Qt.ItemIsSelectable | QtCore.Qt.ItemIsEnabled)
                    if col == COL_FEATURE:
                        # a feature credited only to sets the user disabled starts unchecked
                        refs = model.feature_sets(ft)
                        keep = not (refs and refs <= disabled)
                        item.setFlags(item.flags() | QtCore.Qt.ItemIsUserCheckable)
                        item.setCheckState(QtCore.Qt.Checked if keep else QtCore.Qt.Unchecked)
                        item.setToolTip(f"{ft.get('type', '?')} feature {ft.get('id')}; "
                                        "checked: built")
                    elif col == COL_GAIN:
                        item.setTextAlignment(_align_right())
                    elif col == COL_SOURCE:
                        item.setToolTip(text)
                    self.table.setItem(row, col, item)
            self.table.resizeColumnsToContents()
        finally:
            self.table.blockSignals(False)

    def _update_info(self):
        mode = self.mode()
        if not self.features:
            text = (f"<b>{self.analysis.Label}</b> has no composed model (it was analysed by "
                    "an older version): run PCS Analyze again for one. Building one feature "
                    "per enabled set.")
        elif mode == "sets":
            n = len(common.enabled_sets(self.doc, self.sets_scope))
            text = (f"One feature for each of the {n} enabled sets, fused; the composed model "
                    "below is not used.")
        else:
            kept = len(self.features) - len(self.excluded())
            iou = (self._model_iou() or 0.0)
            text = (f"<b>{self.analysis.Label}</b>: the composed model, {kept} of "
                    f"{len(self.features)} features (model IoU with the mesh {iou:.3f}). "
                    "Uncheck a feature to leave it out.")
        self.info.setText(text)

    def _model_iou(self):
        from freecad_pcs.cad import model

        value = (model.analysis_model(self.analysis) or {}).get("iou")
        return float(value) if isinstance(value, (int, float)) else None

    # -- actions ----------------------------------------------------------------------------

    def mode(self) -> str:
        """The chosen mode: ``"body"``, ``"part"`` or ``"sets"``."""
        return str(self.combo.itemData(self.combo.currentIndex()))

    def set_mode(self, mode: str) -> None:
        """Choose ``"body"``, ``"part"`` or ``"sets"`` (the composed ones need a model)."""
        position = self.combo.findData(mode)
        if position < 0:
            raise KeyError(f"no build mode {mode!r}; modes: {[m for m, _, _ in MODES]}")
        if mode != "sets" and not self.features:
            raise ValueError(f"{self.analysis.Label} has no composed model to build as {mode}")
        self.combo.setCurrentIndex(position)
        self._on_combo(position)

    def set_included(self, feature_id: int, included: bool) -> None:
        """Check or uncheck the feature ``feature_id`` (the model's ``id``)."""
        for row, ft in enumerate(self.features):
            if int(ft.get("id", -1)) == int(feature_id):
                self.table.item(row, COL_FEATURE).setCheckState(
                    QtCore.Qt.Checked if included else QtCore.Qt.Unchecked)
                return
        raise KeyError(f"the model of {self.analysis.Label} has no feature {feature_id}")

    def excluded(self) -> list[int]:
        """Ids of the unchecked features."""
        return [int(ft.get("id", -1)) for row, ft in enumerate(self.features)
                if self.table.item(row, COL_FEATURE).checkState() != QtCore.Qt.Checked]

    def _on_combo(self, position):
        model_item = self.combo.model()
        for k, (mode, _, _) in enumerate(MODES):
            item = model_item.item(k) if hasattr(model_item, "item") else None
            if item is not None and mode != "sets":
                item.setEnabled(bool(self.features))
        self.table.setEnabled(self.mode() != "sets" and bool(self.features))
        self._update_info()

    def build(self):
        """Build as chosen; return the result (None on failure, the reason in ``error``)."""
        from freecad_pcs.gui import commands

        mode = self.mode()
        if mode == "sets":
            self.result = commands.build(self.doc, self.sets_scope)
            self.error = None if self.result is not None else "no feature could be built"
        else:
            self.result, self.error = commands.build_model(self.doc, self.analysis, mode,
                                                           self.excluded())
        return self.result

    # -- task dialog protocol ---------------------------------------------------------------

    def accept(self):
        """OK: build; the panel stays open when nothing could be built (see the report)."""
        if self.build() is None:
            return False
        self._close()
        return True

    def reject(self):
        """Cancel: nothing was changed."""
        self._close()
        return True


def _align_right():
    flags = QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter
    try:
        return int(flags)
    except TypeError:  # PySide6: a Python enum flag
        return flags


def open_build(analysis=None, sets_scope=None):
    """Open the Build features panel for ``analysis`` (default: the current one); return it."""
    if analysis is None:
        analysis = sets_scope or common.current_analysis()
    if analysis is None:
        common.report_warning(UNDO_NAME, "no PCS analysis in the active document: run "
                                         "PCS Analyze first")
        return None
    if FreeCADGui.Control.activeDialog():
        common.report_warning(UNDO_NAME, "close the open task panel first")
        return None
    panel = BuildPanel(analysis, sets_scope)
    panel.show()
    return panel
