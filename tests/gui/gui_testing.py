"""Helpers every GUI test file shares (the GUI runner puts tests/gui on sys.path)."""

import os

import FreeCADGui
from pcs_testing import repo_root
from PySide import QtGui


def screenshot_dir():
    """Folder for the tier's screenshots: ``$PCS_SCREENSHOT_DIR`` or ``out/gui``."""
    path = os.environ.get("PCS_SCREENSHOT_DIR") or os.path.join(repo_root(), "out", "gui")
    os.makedirs(path, exist_ok=True)
    return path


def process_events():
    """Let FreeCAD and Qt handle what is queued (redraws, timers, deferred calls)."""
    FreeCADGui.updateGui()
    QtGui.QApplication.processEvents()
