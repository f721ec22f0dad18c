"""The FreeCAD App layer: sketches, Part features and document objects.

Imports FreeCAD, Part and Sketcher, never FreeCADGui or Qt, so everything here runs in
``freecadcmd``. The exception is :mod:`freecad_pcs.cad.env`, which imports no FreeCAD module at
all: the command line uses it from plain Python to find ``freecadcmd``.
"""
