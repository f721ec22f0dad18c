"""Commands of the PCS workbench, registered with FreeCADGui when this module is imported.

``InitGui.py`` imports this module inside ``PcsWorkbench.Initialize`` and puts :data:`COMMANDS`
on the workbench's toolbar and menu, in that order.
"""

from __future__ import annotations

import os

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


class AboutCommand:
    """PCS_About: write the workbench's version and its engine's state to the report view."""

    def GetResources(self):
        return {
            "Pixmap": icon_path("PCS_About"),
            "MenuText": "About PCS Reverse",
            "ToolTip": "Show the freecad-pcs version and whether the engine's packages load",
        }

    def IsActive(self):
        return True

    def Activated(self):
        from freecad_pcs.cad.env import missing_engine_modules

        version = ".".join(FreeCAD.Version()[:3])
        missing = missing_engine_modules()
        engine = "engine packages: ok" if not missing else "missing: " + ", ".join(missing)
        FreeCAD.Console.PrintMessage(
            f"freecad-pcs {freecad_pcs.__version__} on FreeCAD {version}; {engine}\n"
        )


def _register(name: str, command) -> None:
    if name not in FreeCADGui.listCommands():
        FreeCADGui.addCommand(name, command)


_register("PCS_About", AboutCommand())

#: Command names in toolbar and menu order; workflow commands go before PCS_About.
COMMANDS = ["PCS_About"]
