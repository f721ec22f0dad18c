"""The FreeCAD Gui layer: commands, task panels, colours, choosing sets, progress.

The only package that imports FreeCADGui or Qt (through FreeCAD's ``PySide`` shim, which maps to
PySide2 on FreeCAD 0.20 and PySide6 on 1.0). Importing this package itself imports neither.
"""
