"""Helpers every GUI test file shares (the GUI runner puts tests/gui on sys.path)."""

import os

import FreeCADGui
from pcs_testing import DocumentTestCase, repo_root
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


class GuiDocumentTestCase(DocumentTestCase):
    """A fresh document, no selection and no task panel open, before and after each test."""

    def setUp(self):
        super().setUp()
        FreeCADGui.Selection.clearSelection()
        self.assertFalse(FreeCADGui.Control.activeDialog(), "a task panel is still open")

    def tearDown(self):
        if FreeCADGui.Control.activeDialog():
            FreeCADGui.Control.closeDialog()
            process_events()
        FreeCADGui.Selection.clearSelection()
        super().tearDown()
        process_events()
