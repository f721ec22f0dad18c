"""IoU of built parts against their exact solids (FreeCAD-made parts): run in freecadcmd.

``eval_real.py --parts DIR`` runs this once for the parts whose ``.brep`` (the solid the STL
was tessellated from, written by ``make_cad_parts.py``) lies beside them. The mesh a part is
reconstructed from is that solid's coarse tessellation: its chords sit inside curved faces
(a FreeCAD-made spring's mesh holds 92-93 % of the spring's volume), so the IoU against the
mesh rewards a model that follows the chords, and the IoU against the exact solid is the one
that says whether the designed part came back. Both are measured the same way: the engine's
``occupancy.agreement`` between two tessellations (the exact solid's at the agreement's own
fine deflection), not OCC booleans, which fail on coincident faces (the exact result).

Job (``PCS_TRUTH_JOB``, JSON): ``{"pairs": [[name, fcstd, brep], ...], "out": path}``; writes
``{name: iou or null}`` to ``out`` after every part and ends with ``os._exit``. Only
PartDesign Bodies and Links are read (the default ``--features body``).
"""

import json
import os
import sys
import traceback


def built_shape(doc):
    """The compound of the built Bodies' and Links' solids of a reconstructed document."""
    import Part

    solids = []
    for obj in doc.Objects:
        if obj.TypeId not in ("PartDesign::Body", "App::Link"):
            continue
        try:
            solids += list(obj.Shape.Solids)
        except Exception:  # noqa: BLE001 - a Link to nothing
            continue
    return Part.makeCompound(solids) if solids else None


def truth_iou(fcstd: str, brep: str):
    import FreeCAD
    import Part

    from freecad_pcs.cad import deviation
    from freecad_pcs.engine.occupancy import agreement

    truth = Part.Shape()
    truth.read(brep)
    doc = FreeCAD.openDocument(fcstd)
    try:
        shape = built_shape(doc)
        if shape is None:
            return None
        tv, tf = deviation.shape_triangles(truth)
        sv, sf = deviation.shape_triangles(shape)
        return float(agreement(tv, tf, sv, sf)["iou"])
    finally:
        FreeCAD.closeDocument(doc.Name)


def main() -> int:
    with open(os.environ["PCS_TRUTH_JOB"], encoding="utf-8") as fh:
        job = json.load(fh)
    out = {}
    for name, fcstd, brep in job["pairs"]:
        try:
            out[name] = truth_iou(fcstd, brep)
        except Exception:  # noqa: BLE001 - one part failing must not lose the others
            traceback.print_exc()
            out[name] = None
        # written after every part: a hang or a crash on one keeps the ones before it
        with open(job["out"] + ".tmp", "w", encoding="utf-8") as fh:
            json.dump(out, fh)
        os.replace(job["out"] + ".tmp", job["out"])
    return 0


if os.environ.get("PCS_TRUTH_JOB"):  # freecadcmd runs it (as a script, maybe twice)
    code = 1
    try:
        code = main()
    finally:
        sys.stdout.flush()
        os._exit(code)
