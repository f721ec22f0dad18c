"""The FreeCAD App layer: sketches, Part features and document objects.

Imports FreeCAD, Part and Sketcher, never FreeCADGui or Qt, so everything here runs in
``freecadcmd``. The exception is :mod:`freecad_pcs.cad.env`, which imports no FreeCAD module at
all: the command line uses it from plain Python to find ``freecadcmd``.

Modules (creation goes through ``make`` and ``build`` only):

- ``objects``: the ``PcsAnalysis`` and ``PcsSet`` proxies (module path stored in .FCStd files:
  never rename) and read helpers (``result_dict``, ``active_sets``, ``sets_of``, ``set_dict``);
- ``make``: ``make_analysis``, ``make_set``, ``make_sets``, ``apply_alternative``;
- ``build``: ``build_features`` (sketches + Part features per set, optional fused part);
- ``sketch``: ``make_profile_sketch`` (constrained, dimensioned profile sketches);
- ``geometry``: the one adapter from engine data to FreeCAD vectors, placements, curves;
- ``deviation``: distances from mesh points to the built solids;
- ``export``: resampled section points as CSV / JSON;
- ``transaction``: ``transaction(doc, name)``, one undo step, aborted on any exception.
"""
