"""The PCS Choose sets task panel: every set of an analysis in a table, the clusterings to
choose from, and an Enabled check box per set.

Changes are applied to the document as they are made, so the 3D view shows them (a disabled
set is drawn thin and faded; another clustering replaces the sets), all inside one undo
transaction that the panel opens at the first change: OK commits it (one Undo step), Cancel
aborts it and the document is as it was. Selecting rows selects those sets in the 3D view.

Scripts and tests::

    panel = ChooseSetsPanel(analysis)
    panel.set_enabled(2, False)          # the check box of set 2
    panel.choose_alternative(0)          # alternative clustering 0 (-1: the engine's best)
    panel.select_rows([0])
    panel.accept()                       # or panel.reject()
"""

from __future__ import annotations

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

from freecad_pcs.gui import common

#: Name of the undo step of the panel's changes.
UNDO_NAME = "PCS Choose sets"

#: Table columns. The first holds the Enabled check box, the colour swatch and the set id
#: (a task panel is narrow).
COLUMNS = ("Set", "Kind", "Sect.", "Fit err.", "Material", "Ambig.", "Gain")
COLUMN_TIPS = ("Check to build a feature from the set; its colour in the 3D view; its id",
               "Sweep kind found by the engine",
               "Number of cross-sections in the set",
               "Mean Gauss-map fit error of the set's sections (lower: cleaner sections)",
               "Whether the sweep adds material or removes it (a hole, a groove)",
               "Sets that claim part of the same region: usually only one of them is wanted",
               "Volumetric IoU with the mesh gained by the composed model's features that came "
               "from this set (-: the model credits no feature to it)")
COL_SET, COL_KIND, COL_SECTIONS, COL_FIT, COL_MATERIAL, COL_AMBIGUOUS, COL_GAIN = \
    range(len(COLUMNS))
COL_ENABLED = COL_COLOUR = COL_SET


def _checked(state) -> bool:
    return state == QtCore.Qt.Checked


def swatch(color: str, size: int = 16) -> QtGui.QIcon:
    """Return a square icon filled with ``color`` (``'#rrggbb'``), with a dark border."""
    pixmap = QtGui.QPixmap(size, size)
    pixmap.fill(QtGui.QColor(color))
    painter = QtGui.QPainter(pixmap)
    painter.setPen(QtGui.QColor("#2e3640"))
    painter.drawRect(0, 0, size - 1, size - 1)
    painter.end()
    return QtGui.QIcon(pixmap)


class ChooseSetsPanel(common.TaskPanel):
    """Task panel of PCS_ChooseSets for one PcsAnalysis (``form``, ``accept``, ``reject``)."""

    def __init__(self, analysis):
        from freecad_pcs.cad import objects

        if not objects.is_analysis(analysis):
            raise ValueError(f"not a PcsAnalysis: {getattr(analysis, 'Label', analysis)!r}")
        self.doc = analysis.Document
        self.analysis = analysis
        self.shown = False
        self._closed = False
        self._txn = None  # (name, id) of the open transaction, once something changed
        self._row_sets: list = []
        self._filling = False
        self.form = self._build_form()
        self.refresh()

    # -- the form ---------------------------------------------------------------------------

    def _build_form(self):
        form, layout = common.task_form("PcsChooseSetsPanel", "PCS Choose sets", "PCS_ChooseSets")

        self.info = QtGui.QLabel()
        self.info.setWordWrap(True)
        layout.addWidget(self.info)

        line = QtGui.QHBoxLayout()
        line.addWidget(QtGui.QLabel("Clustering:"))
        self.combo = QtGui.QComboBox()
        self.combo.setObjectName("clustering")
        self.combo.setToolTip("The engine's best clustering, or one of the alternatives it "
                              "found (number of sets, silhouette: higher is better separated)")
        self._fill_combo()
        self.combo.currentIndexChanged.connect(self._on_combo)
        line.addWidget(self.combo, 1)
        layout.addLayout(line)

        self.table = common.table_widget("sets", COLUMNS, COLUMN_TIPS, 180)
        header = self.table.horizontalHeader()
        header.setMinimumSectionSize(24)
        self.table.itemChanged.connect(self._on_item_changed)
        self.table.itemSelectionChanged.connect(self._on_selection)
        layout.addWidget(self.table, 1)

        buttons = QtGui.QHBoxLayout()
        for text, value in (("Enable all", True), ("Disable all", False)):
            button = QtGui.QPushButton(text)
            button.clicked.connect(lambda _checked=False, v=value: self.set_all(v))
            buttons.addWidget(button)
        buttons.addStretch(1)
        layout.addLayout(buttons)
        return form

    def _fill_combo(self):
        from freecad_pcs.cad import objects

        result = objects.result_dict(self.analysis)
        best = len(result.get("sets", []))
        sil = (result.get("summary") or {}).get("silhouette")
        self.combo.blockSignals(True)
        self.combo.clear()
        self.combo.addItem(f"Engine's best: {best} sets{_silhouette(sil)}", -1)
        for k, alt in enumerate(result.get("alternatives", []) or []):
            self.combo.addItem(f"Alternative {k}: {alt.get('n_sets', '?')} sets"
                               f"{_silhouette(alt.get('silhouette'))}", k)
        current = self.combo.findData(int(self.analysis.Alternative))
        self.combo.setCurrentIndex(max(current, 0))
        self.combo.setEnabled(self.combo.count() > 1)
        self.combo.blockSignals(False)

    def refresh(self) -> None:
        """Fill the table from the analysis's current PcsSet objects."""
        from freecad_pcs.cad import model, objects

        self._row_sets = objects.sets_of(self.analysis)
        gains = model.set_gains(self.analysis)
        self._filling = True
        try:
            self.table.setRowCount(len(self._row_sets))
            for row, obj in enumerate(self._row_sets):
                ambiguous = ", ".join(str(i) for i in obj.AmbiguousWith) or "-"
                gain = gains.get(int(obj.SetId))
                cells = (str(obj.SetId), obj.Kind, str(obj.SectionCount),
                         f"{obj.FitError:.2g}", str(obj.Material), ambiguous,
                         f"{gain:.3f}" if gain is not None else "-")
                for col, text in enumerate(cells):
                    item = QtGui.QTableWidgetItem(text)
                    item.setFlags(QtCore.Qt.ItemIsSelectable | QtCore.Qt.ItemIsEnabled)
                    if col == COL_SET:
                        item.setFlags(item.flags() | QtCore.Qt.ItemIsUserCheckable)
                        item.setCheckState(QtCore.Qt.Checked if obj.Enabled
                                           else QtCore.Qt.Unchecked)
                        item.setIcon(swatch(obj.Color))
                        item.setToolTip(f"{obj.Label}: colour {obj.Color}; checked: built")
                    elif col in (COL_SECTIONS, COL_FIT, COL_GAIN):
                        item.setTextAlignment(_align_right())
                    self.table.setItem(row, col, item)
        finally:
            self._filling = False
        self._fit_width()
        self._update_info()

    def _fit_width(self):
        """Size the columns to their contents and make the table wide enough for all of them
        (the task view widens), within reason."""
        if self._closed:
            return
        try:
            self.table.resizeColumnsToContents()
            header = self.table.horizontalHeader()
            wanted = sum(header.sectionSize(c) for c in range(len(COLUMNS)))
            wanted += 2 * self.table.frameWidth()
            wanted += self.table.verticalScrollBar().sizeHint().width()
            self.table.setMinimumWidth(min(wanted + 8, 600))
        except RuntimeError:  # the widgets went with the closed task dialog
            pass

    def _update_info(self):
        enabled = sum(1 for o in self._row_sets if o.Enabled)
        text = (f"<b>{self.analysis.Label}</b> of {getattr(self.analysis.Mesh, 'Label', '?')}: "
                f"{len(self._row_sets)} sets, {enabled} enabled. "
                "Uncheck a set to leave it out of the features built.")
        if not self._row_sets:
            text += " This clustering has no sets."
        self.info.setText(text)

    # -- actions (the widgets' slots call these; so can scripts) ----------------------------

    def set_enabled(self, set_id: int, enabled: bool) -> None:
        """Check or uncheck the Enabled box of set ``set_id`` (applied at once)."""
        for row, obj in enumerate(self._row_sets):
            if obj.SetId == int(set_id):
                self.table.item(row, COL_ENABLED).setCheckState(
                    QtCore.Qt.Checked if enabled else QtCore.Qt.Unchecked)
                return
        raise KeyError(f"{self.analysis.Label} has no set {set_id}")

    def set_all(self, enabled: bool) -> None:
        """Check or uncheck every set."""
        for obj in list(self._row_sets):
            self.set_enabled(obj.SetId, enabled)

    def choose_alternative(self, index: int) -> None:
        """Switch to alternative clustering ``index`` (-1: the engine's best)."""
        position = self.combo.findData(int(index))
        if position < 0:
            raise KeyError(f"{self.analysis.Label} has no alternative {index}")
        self.combo.setCurrentIndex(position)

    def select_rows(self, rows) -> None:
        """Select table rows (and so their sets in the 3D view)."""
        self.table.clearSelection()
        mode = QtCore.QItemSelectionModel.Select | QtCore.QItemSelectionModel.Rows
        model = self.table.selectionModel()
        for row in rows:
            model.select(self.table.model().index(int(row), 0), mode)

    def selected_sets(self) -> list:
        """Return the PcsSet objects of the selected rows."""
        rows = sorted({index.row() for index in self.table.selectionModel().selectedRows()})
        return [self._row_sets[r] for r in rows if r < len(self._row_sets)]

    # -- slots ------------------------------------------------------------------------------

    def _begin(self) -> None:
        """Open the panel's undo transaction before its first change."""
        if self._txn is None:
            self.doc.openTransaction(UNDO_NAME)
            active = FreeCAD.getActiveTransaction() if hasattr(
                FreeCAD, "getActiveTransaction") else None
            self._txn = active or (UNDO_NAME, 0)

    def _on_item_changed(self, item):
        if self._filling or item.column() != COL_ENABLED:
            return
        row = item.row()
        if row >= len(self._row_sets):
            return
        obj = self._row_sets[row]
        enabled = _checked(item.checkState())
        if bool(obj.Enabled) != enabled:
            self._begin()
            obj.Enabled = enabled
        self._update_info()

    def _on_selection(self):
        try:
            FreeCADGui.Selection.clearSelection()
            for obj in self.selected_sets():
                FreeCADGui.Selection.addSelection(obj)
        except (RuntimeError, ReferenceError) as exc:
            common.report_warning(UNDO_NAME, f"cannot select the set: {exc}")

    def _on_combo(self, position):
        from freecad_pcs.cad.make import apply_alternative

        index = self.combo.itemData(position)
        if index is None or int(index) == int(self.analysis.Alternative):
            return
        self._begin()
        try:
            with common.wait_cursor():
                FreeCADGui.Selection.clearSelection()
                sets = apply_alternative(self.analysis, int(index))  # views: make's hook
                self.doc.recompute()
        except Exception as exc:  # noqa: BLE001 - one line; the panel's changes are undone
            common.report_error(UNDO_NAME, f"clustering {index}: {exc}; the changes made in "
                                           "this panel were undone")
            self._abort()
            self._fill_combo()
        else:
            common.report_message(UNDO_NAME, f"{self.analysis.Label}: clustering {index}: "
                                             f"{len(sets)} sets")
        self.refresh()

    # -- task dialog protocol ---------------------------------------------------------------

    def show(self) -> None:
        super().show()
        QtCore.QTimer.singleShot(0, self._fit_width)  # the real fonts and style, once shown

    def accept(self):
        """OK: commit the panel's changes as one undo step."""
        if self._txn is not None:
            try:
                self.doc.recompute()
            finally:
                self.doc.commitTransaction()
                common.close_pending_transaction(self.doc, self._txn[0])
                self._txn = None
            enabled = sum(1 for o in self._row_sets if o.Enabled)
            common.report_message(UNDO_NAME, f"{self.analysis.Label}: {enabled} of "
                                             f"{len(self._row_sets)} sets enabled")
        self._close()
        return True

    def reject(self):
        """Cancel: undo every change made in the panel."""
        self._abort()
        self._close()
        return True

    def _abort(self):
        if self._txn is None:
            return
        from freecad_pcs.gui import viewproviders

        self.doc.abortTransaction()
        common.close_pending_transaction(self.doc, self._txn[0])
        self._txn = None
        viewproviders.attach_all(self.doc)

    def _close(self):
        if self._closed:
            return
        self._closed = True
        try:
            FreeCADGui.Selection.clearSelection()
        except RuntimeError:
            pass
        if self.shown:
            self.shown = False
            FreeCADGui.Control.closeDialog()


def _silhouette(value) -> str:
    if isinstance(value, (int, float)) and value == value:  # not NaN
        return f", silhouette {value:.2f}"
    return ""


def _align_right():
    """Right and vertically centred, as ``setTextAlignment`` wants it (int on PySide2)."""
    flags = QtCore.Qt.AlignRight | QtCore.Qt.AlignVCenter
    try:
        return int(flags)
    except TypeError:  # PySide6: a Python enum flag
        return flags


def open_choose_sets(analysis=None):
    """Open the Choose sets panel for ``analysis`` (default: the current one); return it."""
    if analysis is None:
        analysis = common.current_analysis()
    if analysis is None:
        common.report_warning(UNDO_NAME, "no PCS analysis in the active document: run "
                                         "PCS Analyze first")
        return None
    if FreeCADGui.Control.activeDialog():
        common.report_warning(UNDO_NAME, "close the open task panel first")
        return None
    panel = ChooseSetsPanel(analysis)
    panel.show()
    return panel
