# freecad-pcs, App side: runs in freecadcmd and the GUI. Keep it a few lines long.
# The engine's packages (trimesh) may live in the repository's .venv: put it on sys.path.
import FreeCAD

try:
    from freecad_pcs.cad.env import ensure_engine_path

    _missing = ensure_engine_path()
    if _missing:  # PCS_About and the commands say so too; the log tab is enough here
        FreeCAD.Console.PrintLog(f"freecad-pcs: not importable: {', '.join(_missing)}\n")
except (ImportError, OSError) as exc:  # never break FreeCAD's start-up
    FreeCAD.Console.PrintWarning(f"freecad-pcs: engine path not set up: {exc}\n")
