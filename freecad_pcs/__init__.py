"""freecad-pcs: mesh to parametric sweep features by prominent cross-sections.

The package has three rooms and data flows forward only:

* :mod:`freecad_pcs.engine` -- pure numpy/scipy/scikit-learn/trimesh, never imports FreeCAD;
* :mod:`freecad_pcs.cad` -- FreeCAD App layer (Part, Sketcher), runs in ``freecadcmd``;
* :mod:`freecad_pcs.gui` -- FreeCADGui and Qt.

Importing this package imports nothing heavy.
"""

__version__ = "0.1.0"
