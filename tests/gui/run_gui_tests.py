"""Tier 3 runner: the tests of this folder inside the real FreeCAD GUI (under Xvfb in CI).

Run by ``tests/gui/run.sh``; by hand (the script first, ``-M`` after it)::

    xvfb-run -a freecad tests/gui/run_gui_tests.py -M .

FreeCAD imports this file while it starts, before its event loop runs. The tests need the main
window and the event loop, so this only schedules them with a ``QTimer``; they then run one after
another inside that timer's callback (a test calls ``FreeCADGui.updateGui()`` to let the GUI
catch up). A watchdog timer ends the process if a test hangs in a nested event loop (a modal
dialog). As in tier 2 the process always ends in ``os._exit``, with the counts written to
``$PCS_TEST_RESULT``. Shared code is ``tests/freecad/pcs_testing.py``.
"""

import os
import sys

os.environ["PCS_INIT_RAN"] = "1" if "freecad_pcs.cad.env" in sys.modules else "0"
_HERE = os.path.dirname(os.path.abspath(globals().get("__file__") or sys.argv[0]))
_SUPPORT = os.path.join(os.path.dirname(_HERE), "freecad")
for _path in (_SUPPORT, _HERE):
    if _path not in sys.path:
        sys.path.insert(0, _path)

_WAIT_MS = 100  # poll interval while the main window comes up
_WAIT_TRIES = 600  # 60 s
_WATCHDOG_S = float(os.environ.get("PCS_GUI_TEST_TIMEOUT", "600"))


def _fallback_exit():
    import traceback

    traceback.print_exc(file=sys.__stdout__)
    print("\n0 passed, 1 failed", file=sys.__stdout__, flush=True)
    os._exit(2)


def _watchdog():
    import pcs_testing

    sys.__stdout__.write(f"\nGUI tests still running after {_WATCHDOG_S:.0f} s: a modal dialog?\n")
    try:
        raise TimeoutError(f"GUI tests did not finish within {_WATCHDOG_S:.0f} s")
    except TimeoutError:
        pcs_testing.crash("gui")


def _start(attempt=0):
    try:
        import FreeCADGui
        import pcs_testing
        from PySide import QtCore

        window = FreeCADGui.getMainWindow()
        if (window is None or not window.isVisible()) and attempt < _WAIT_TRIES:
            QtCore.QTimer.singleShot(_WAIT_MS, lambda: _start(attempt + 1))
            return
        if window is None or not window.isVisible():
            raise RuntimeError("FreeCAD's main window did not show up")
        QtCore.QTimer.singleShot(int(_WATCHDOG_S * 1000), _watchdog)
        FreeCADGui.updateGui()
        pcs_testing.prepare_repo_path()
        pcs_testing.finish(pcs_testing.run_tests(_HERE, "gui"))
    except Exception:  # noqa: BLE001 - a runner reports every failure and exits non-zero
        if "pcs_testing" in sys.modules:
            sys.modules["pcs_testing"].crash("gui")
        _fallback_exit()


try:
    from PySide import QtCore

    QtCore.QTimer.singleShot(0, _start)
except Exception:  # noqa: BLE001
    _fallback_exit()
