"""The PCS Analyze task panel: engine parameters, a progress bar, cancel.

OK copies the mesh out of the document and runs :func:`freecad_pcs.engine.pipeline.analyze_mesh`
on a worker thread; the engine's progress callback feeds a thread-safe queue that a ``QTimer``
drains on the GUI thread. Only the GUI thread touches the document: when the engine is done it
creates the ``PcsAnalysis`` and its ``PcsSet`` objects in one undo transaction and closes the
panel. Cancel (during a run) sets the engine's cancel flag; a cancelled or failed run leaves the
document unchanged and says so in one line of the report view.

Scripts and tests drive the panel without clicking::

    panel = AnalyzePanel(mesh_obj)
    panel.set_values(seeds=300, random_seed=1)
    analysis = panel.run(sync=True)      # the engine on this thread: deterministic
    panel.run()                          # or on a worker thread; poll panel.finished
"""

from __future__ import annotations

import queue
import threading
import time
import types

import FreeCAD
import FreeCADGui
from PySide import QtCore, QtGui

from freecad_pcs.gui import common

#: Name of the undo step an analysis is.
UNDO_NAME = "PCS Analyze"

#: The panel's spin boxes: (key, label, PcsAnalysis property, default, minimum, maximum, tip).
FIELDS = (
    ("seeds", "Seeds", "Seeds", 500, 3, 100000,
     "Number of seed vertices: one prominent cross-section is grown from each"),
    ("neighbors", "Neighbours K", "Neighbors", 10, 2, 200,
     "K of the k-nearest-neighbour graph of sections (similarity, outliers, LLE)"),
    ("dim", "Dimension d", "Dimension", 5, 1, 50,
     "Dimension of the LLE embedding the sets are clustered in"),
    ("outlier_threshold", "Outlier threshold", "OutlierThreshold", 0.0, 0.0, 1000.0,
     ("Neighbourhood-frequency threshold under which a section is an outlier; "
      "0: automatic (0.4 x K)")),
    ("random_seed", "Random seed", "RandomSeed", 0, 0, 2147483647,
     "Seed of the seed selection and the clustering: equal inputs give equal results"),
    ("min_set_percent", "Smallest set %", "MinSetPercent", 2.5, 0.0, 100.0,
     ("Smallest set kept, in percent of all sections; smaller ones stay unassigned. Lower it "
      "to see small features of a large part")),
)

#: Poll interval of the progress queue, in milliseconds.
POLL_MS = 40

#: Panels whose worker thread still runs (kept alive here until it reports).
_RUNNING: set = set()


class AnalyzePanel(common.TaskPanel):
    """Task panel of PCS_Analyze for one mesh (``form``, ``accept``, ``reject``)."""

    def __init__(self, mesh_obj, region=None):
        if not common.is_mesh_feature(mesh_obj):
            raise ValueError(f"not a mesh feature: {getattr(mesh_obj, 'Label', mesh_obj)!r}")
        self.doc = mesh_obj.Document
        self.doc_name = self.doc.Name
        self.mesh_name = mesh_obj.Name
        self.mesh_label = mesh_obj.Label
        self.region = sorted({int(i) for i in (region or [])})
        #: "ok", "cancelled" or "failed" once a run ended; None before.
        self.outcome = None
        #: The PcsAnalysis made by the last successful run.
        self.analysis = None
        #: The one-line reason of the last failure.
        self.error = None
        #: (stage, fraction, message) tuples the engine reported (for tests and the bar).
        self.progress_log: list = []
        self.shown = False
        self._closed = False
        self._queue: queue.Queue = queue.Queue()
        self._cancel = threading.Event()
        self._thread = None
        self._params = None
        self._started = 0.0
        self._timer = QtCore.QTimer()
        self._timer.setInterval(POLL_MS)
        self._timer.timeout.connect(self._poll)
        self.form = self._build_form(mesh_obj)

    # -- the form ---------------------------------------------------------------------------

    def _build_form(self, mesh_obj):
        form, layout = common.task_form("PcsAnalyzePanel", "PCS Analyze", "PCS_Analyze")

        facets = mesh_obj.Mesh.CountFacets
        info = QtGui.QLabel(f"Mesh: <b>{mesh_obj.Label}</b> ({facets} facets, "
                            f"{mesh_obj.Mesh.CountPoints} points)")
        info.setWordWrap(True)
        layout.addWidget(info)

        self.region_box = QtGui.QCheckBox(
            f"Only the {len(self.region)} selected facets (region of interest)"
            if self.region else "Region of interest: the whole mesh (select facets to limit)")
        self.region_box.setObjectName("region")
        self.region_box.setChecked(bool(self.region))
        self.region_box.setEnabled(bool(self.region))
        self.region_box.setToolTip("Seeds are chosen among the vertices of these facets only")
        layout.addWidget(self.region_box)

        group = QtGui.QGroupBox("Parameters")
        grid = QtGui.QFormLayout(group)
        self.inputs = {}
        for key, label, _prop, default, low, high, tip in FIELDS:
            if isinstance(default, float):
                box = QtGui.QDoubleSpinBox()
                box.setDecimals(2)
                box.setSingleStep(0.5)
                if key == "outlier_threshold":  # 0 means automatic there, a value elsewhere
                    box.setSpecialValueText("auto")
            else:
                box = QtGui.QSpinBox()
            box.setObjectName(key)
            box.setRange(low, high)
            box.setValue(default)
            box.setToolTip(tip)
            grid.addRow(label, box)
            self.inputs[key] = box
        self.params_group = group
        layout.addWidget(group)

        progress = QtGui.QGroupBox("Progress")
        row = QtGui.QVBoxLayout(progress)
        self.bar = QtGui.QProgressBar()
        self.bar.setObjectName("progress")
        self.bar.setRange(0, 1000)
        self.bar.setValue(0)
        self.bar.setFormat("%p%")
        row.addWidget(self.bar)
        line = QtGui.QHBoxLayout()
        self.status = QtGui.QLabel("Press OK to analyse the mesh.")
        self.status.setObjectName("status")
        self.status.setWordWrap(True)
        line.addWidget(self.status, 1)
        self.stop_button = QtGui.QPushButton("Stop")
        self.stop_button.setObjectName("stop")
        self.stop_button.setToolTip("Cancel the running analysis; the document stays unchanged")
        self.stop_button.setEnabled(False)
        self.stop_button.clicked.connect(self.cancel)
        line.addWidget(self.stop_button)
        row.addLayout(line)
        layout.addWidget(progress)
        layout.addStretch(1)
        return form

    def set_values(self, **values) -> None:
        """Set spin boxes by key (``seeds``, ``neighbors``, ``dim``, ``outlier_threshold``,
        ``random_seed``, ``min_set_percent``) or ``region=False`` to analyse the whole mesh."""
        for key, value in values.items():
            if key == "region":
                self.region_box.setChecked(bool(value) and bool(self.region))
            elif key in self.inputs:
                self.inputs[key].setValue(value)
            else:
                raise KeyError(f"no field {key!r}; fields: {sorted(self.inputs)} and 'region'")

    def values(self) -> dict:
        """Return the analysis parameters by PcsAnalysis property name."""
        params = {prop: self.inputs[key].value() for key, _l, prop, *_ in FIELDS}
        params["OutlierThreshold"] = float(params["OutlierThreshold"])
        params["MinSetPercent"] = float(params["MinSetPercent"])
        params["RegionFaces"] = list(self.region) if self.region_box.isChecked() else []
        params["MaxEdge"] = 0.0
        return params

    # -- task dialog protocol ---------------------------------------------------------------

    def accept(self):
        """OK: start the analysis on a worker thread; the panel closes when it is done."""
        if not self.running:
            self.run(sync=False)
        return False  # stays open; _end closes it when the engine is done

    def reject(self):
        """Cancel: stop a running analysis (nothing is kept) and close the panel."""
        if self.running:
            self._cancel.set()  # the worker's end reports the cancel, in one line
        self._close()
        return True

    @property
    def running(self) -> bool:
        return self._thread is not None

    @property
    def finished(self) -> bool:
        """True once a run has ended (ok, cancelled or failed)."""
        return self.outcome is not None and not self.running

    def cancel(self) -> None:
        """Stop the running analysis and keep the panel open (the Stop button)."""
        if self.running:
            self._cancel.set()
            self._ui(lambda: self.status.setText("Cancelling..."))

    # -- running ----------------------------------------------------------------------------

    def _mesh(self):
        doc = FreeCAD.listDocuments().get(self.doc_name)
        return doc.getObject(self.mesh_name) if doc is not None else None

    def _inputs(self):
        """Copy the mesh and parameters out of the document (GUI thread); ValueError if bad."""
        from freecad_pcs.cad import objects

        mesh_obj = self._mesh()
        if mesh_obj is None:
            raise ValueError(f"the mesh {self.mesh_label!r} is no longer in the document")
        params = objects.normalise_params(self.values())
        v, f = objects.mesh_arrays(mesh_obj)
        if len(f) == 0:
            raise ValueError(f"the mesh {mesh_obj.Label!r} has no facets")
        if params["RegionFaces"] and max(params["RegionFaces"]) >= len(f):
            raise ValueError("the region of interest names facets the mesh does not have")
        engine_params = objects.analysis_params(types.SimpleNamespace(**params))
        return (v, f), params, engine_params, mesh_obj.Label

    def run(self, sync: bool = False):
        """Run the analysis; with ``sync`` on this thread, returning the PcsAnalysis or None.

        Without ``sync`` the engine runs on a worker thread and this returns None at once;
        :attr:`finished`, :attr:`outcome` and :attr:`analysis` tell how it ended.
        """
        if self.running:
            return None
        self.outcome = self.analysis = self.error = None
        self.progress_log = []
        self._cancel.clear()
        try:
            arrays, params, engine_params, label = self._inputs()
        except ValueError as exc:
            self._end("failed", exc)
            return None
        self._params = params
        self._arrays = arrays  # what the engine sees: the result must belong to this mesh
        self._started = time.perf_counter()
        self._set_running(True)
        if sync:
            try:
                result = self._compute(arrays, engine_params, label)
            except Exception as exc:  # noqa: BLE001 - reported in one line, never a dialog
                self._set_running(False)
                self._end(_kind_of(exc), exc)
                return None
            self._set_running(False)
            self._drain()
            self._end("ok", result)
            return self.analysis
        self._thread = threading.Thread(target=self._work, args=(arrays, engine_params, label),
                                        name="pcs-analyze", daemon=True)
        _RUNNING.add(self)
        self._timer.start()
        self._thread.start()
        return None

    def _compute(self, arrays, engine_params, label):
        from freecad_pcs.engine.pipeline import analyze_mesh

        result, model = analyze_mesh(arrays, engine_params, progress=self._progress,
                                     cancel=self._cancel.is_set, path=label)
        if self._cancel.is_set():
            from freecad_pcs.engine.types import Cancelled

            raise Cancelled("cancelled")
        return result, model

    def _progress(self, stage, fraction, message):
        """The engine's progress callback: any thread; only puts on the queue."""
        self._queue.put(("progress", (str(stage), float(fraction), str(message))))

    def _work(self, arrays, engine_params, label):
        """Worker thread: the engine only (no FreeCAD document access here)."""
        try:
            result = self._compute(arrays, engine_params, label)
        except Exception as exc:  # noqa: BLE001 - handed to the GUI thread
            self._queue.put((_kind_of(exc), exc))
        else:
            self._queue.put(("ok", result))

    def _drain(self):
        """Handle queued messages; return the terminal one ``(kind, payload)`` if any."""
        end = None
        while True:
            try:
                kind, payload = self._queue.get_nowait()
            except queue.Empty:
                return end
            if kind == "progress":
                self.progress_log.append(payload)
                _stage, fraction, message = payload
                self._ui(lambda f=fraction, m=message: (
                    self.bar.setValue(int(round(max(0.0, min(1.0, f)) * 1000))),
                    self.status.setText(m)))
            else:
                end = (kind, payload)

    def _poll(self):
        """QTimer slot on the GUI thread: progress, and the end of the run."""
        end = self._drain()
        if end is None:
            return
        self._timer.stop()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._thread = None
        _RUNNING.discard(self)
        self._set_running(False)
        kind, payload = end
        if kind == "ok" and (self._cancel.is_set() or self._closed):
            kind, payload = "cancelled", None
        self._end(kind, payload)

    def _end(self, kind, payload):
        """GUI thread: commit a result, or report a cancel / failure in one line."""
        if kind == "ok":
            try:
                self.analysis = self._commit(payload)
            except Exception as exc:  # noqa: BLE001 - the transaction was aborted
                kind, payload = "failed", exc
            else:
                self.outcome = "ok"
                self._close()
                return
        self.outcome = kind
        if kind == "cancelled":
            common.report_warning(UNDO_NAME, f"{self.mesh_label}: cancelled; nothing changed")
            self._ui(lambda: (self.status.setText("Cancelled."), self.bar.setValue(0)))
        else:
            self.error = common.one_line(payload)
            common.report_error(UNDO_NAME, f"{self.mesh_label}: {self.error}")
            self._ui(lambda: self.status.setText(f"Failed: {self.error}"))

    def _commit(self, result):
        """Create the analysis and its sets in one undo step; return the analysis."""
        from freecad_pcs.cad.make import make_analysis, make_sets

        mesh_obj = self._mesh()
        if mesh_obj is None:
            raise ValueError(f"the mesh {self.mesh_label!r} was removed during the analysis")
        used = getattr(self, "_arrays", None)
        if used is not None:
            import numpy as np

            from freecad_pcs.cad import objects

            now = objects.mesh_arrays(mesh_obj)
            if not (np.array_equal(now[0], used[0]) and np.array_equal(now[1], used[1])):
                raise ValueError(f"the mesh {self.mesh_label!r} changed during the analysis; "
                                 "run it again")
        doc = mesh_obj.Document
        result, model = result
        with common.undo_step(doc, UNDO_NAME):
            # view providers come from the workbench's make hook (viewproviders.attach)
            analysis = make_analysis(doc, mesh_obj, self._params, result=result, model=model)
            sets = make_sets(doc, analysis)
            doc.recompute()
        show_sets(doc, mesh_obj)
        took = time.perf_counter() - self._started
        summary = getattr(result, "summary", {}) or {}
        line = (f"{mesh_obj.Label}: {len(sets)} sets from {summary.get('sections', '?')} "
                f"sections ({summary.get('outliers', 0)} outliers) in {took:.1f} s")
        if sets:
            common.report_message(UNDO_NAME, line)
        else:
            note = summary.get("note") or "try more seeds or another region"
            common.report_warning(UNDO_NAME, f"{line}: {note}")
        return analysis

    # -- widgets ----------------------------------------------------------------------------

    def _set_running(self, running: bool):
        def apply():
            self.params_group.setEnabled(not running)
            self.region_box.setEnabled(not running and bool(self.region))
            self.stop_button.setEnabled(running)
            if running:
                self.bar.setValue(0)
                self.status.setText("Starting...")
        self._ui(apply)

    def _ui(self, fn):
        """Run ``fn`` on the form unless the panel was closed (its widgets may be gone)."""
        if self._closed:
            return
        try:
            fn()
        except RuntimeError:  # the C++ widgets were deleted with the task dialog
            self._closed = True


def _kind_of(exc) -> str:
    from freecad_pcs.engine.types import Cancelled

    return "cancelled" if isinstance(exc, Cancelled) else "failed"


def show_sets(doc, mesh_obj) -> None:
    """Make the sets stand out: the mesh light and transparent, nothing selected (a selected
    mesh is drawn in the selection colour), the view fitted."""
    try:
        FreeCADGui.Selection.clearSelection()
    except RuntimeError:
        pass
    vobj = getattr(mesh_obj, "ViewObject", None)
    if vobj is not None:
        try:
            vobj.Transparency = 75
            vobj.ShapeColor = (0.85, 0.85, 0.85)
            if vobj.DisplayMode != "Shaded":
                vobj.DisplayMode = "Shaded"
        except (AttributeError, ValueError, TypeError):
            pass
    common.fit_view(doc)


def _source_region(mesh_obj, region):
    """``(source mesh, region)`` when ``mesh_obj`` holds facets copied from another mesh."""
    if mesh_obj is None:
        return None
    from freecad_pcs.cad.model import source_region

    try:
        return source_region(mesh_obj, region)
    except (AttributeError, ReferenceError, RuntimeError):
        return None


def open_analyze(mesh_obj=None, region=None):
    """Open the Analyze panel for ``mesh_obj`` (default: the selected mesh); return it or None.

    Explains itself in one line (and returns None) when there is no usable mesh or another
    task panel is open.
    """
    if mesh_obj is None:
        mesh_obj = common.selected_mesh()
        if mesh_obj is not None and region is None:
            region = common.selected_facets(mesh_obj)
        mapped = _source_region(mesh_obj, region)
        if mapped is not None:
            # PcsUnexplained (PCS Deviation): analyse its source mesh, these facets as region
            mesh_obj, region = mapped
    if mesh_obj is None:
        common.report_warning(UNDO_NAME, "select a mesh (a Mesh feature with facets) first")
        return None
    if not common.is_mesh_feature(mesh_obj) or mesh_obj.Mesh.CountFacets == 0:
        common.report_warning(UNDO_NAME, f"{mesh_obj.Label} is not a mesh with facets")
        return None
    if FreeCADGui.Control.activeDialog():
        common.report_warning(UNDO_NAME, "close the open task panel first")
        return None
    panel = AnalyzePanel(mesh_obj, region)
    panel.show()
    return panel
