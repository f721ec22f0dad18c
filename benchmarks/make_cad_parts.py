"""Write FreeCAD-made CAD parts (issue 9's generated real parts) as STL + BREP + JSON.

Every kind of ``freecad_pcs.cad.partgen`` at every seed, exported with FreeCAD's own
tessellation at coarse CAD export settings (``MeshPart.meshFromShape``, linear deflection 0.25 %
of the bounding-box diagonal, angular 0.5 rad, absolute), the exact solid next to it as ``.brep``
and its true dimensions, volume and bounding box in ``.json``; plus ``index.json`` listing them.

Run (freecadcmd passes no argv to a script reliably, so the arguments are environment variables;
the script first, ``-M`` after it)::

    PYTHONPATH=$PWD:$PWD/.venv/lib/python3.11/site-packages \\
    PCS_PARTS_OUT=/work/cadparts PCS_PARTS_SEEDS=0,1,2 \\
        freecadcmd benchmarks/make_cad_parts.py -M .

Environment:

- ``PCS_PARTS_OUT``: output folder (default ``out/cadparts`` in the repository; never commit it);
- ``PCS_PARTS_SEEDS``: comma-separated seeds, or a range ``0-9`` (default ``0,1,2``);
- ``PCS_PARTS_KINDS``: comma-separated kinds (default all of ``partgen.KINDS``);
- ``PCS_PARTS_DEFLECTION``: linear deflection as a fraction of the bounding-box diagonal
  (default 0.0025);
- ``PCS_PARTS_ANGULAR``: angular deflection in radians (default 0.5);
- ``PCS_PARTS_METHOD``: ``meshpart`` (default) or ``tessellate`` (``Mesh.Mesh(shape.tessellate)``).

Prints one line per part (kind, seed, STL faces, solid and STL volume) and ends with
``os._exit`` (0, or 1 if a part failed).
"""

import json
import os
import sys
import time
import traceback

HERE = os.path.dirname(os.path.abspath(globals().get("__file__") or sys.argv[0]))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def _out(text):
    sys.__stdout__.write("\n" + text + "\n")  # FreeCAD's progress bars end without a newline
    sys.__stdout__.flush()


def _seeds(text):
    seeds = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        if "-" in item:
            lo, hi = item.split("-", 1)
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(item))
    return seeds


def main():
    from freecad_pcs.cad import partgen

    folder = os.path.abspath(os.environ.get("PCS_PARTS_OUT") or os.path.join(ROOT, "out",
                                                                             "cadparts"))
    seeds = _seeds(os.environ.get("PCS_PARTS_SEEDS", "0,1,2"))
    kinds = [k.strip() for k in os.environ.get("PCS_PARTS_KINDS", "").split(",") if k.strip()]
    kinds = kinds or list(partgen.KINDS)
    fraction = float(os.environ.get("PCS_PARTS_DEFLECTION", "0.0025"))
    angular = float(os.environ.get("PCS_PARTS_ANGULAR", "0.5"))
    method = os.environ.get("PCS_PARTS_METHOD", "meshpart")
    os.makedirs(folder, exist_ok=True)
    _out(f"make_cad_parts: {len(kinds)} kinds x {len(seeds)} seeds -> {folder} "
         f"(deflection {fraction:g} x diagonal, angular {angular:g} rad, {method})")
    _out(f"{'part':<18} {'units':>5} {'STL faces':>9} {'solid volume':>14} {'STL volume':>14} "
         f"{'diff %':>7} {'s':>5}")
    index = {"format": "freecad-pcs-cadparts", "version": 1, "deflection_fraction": fraction,
             "angular": angular, "method": method, "parts": []}
    failed = 0
    for kind in kinds:
        for seed in seeds:
            began = time.perf_counter()
            try:
                shape, info = partgen.make_part(kind, seed)
                deflection = fraction * shape.BoundBox.DiagonalLength
                doc = partgen.export_part(shape, info, folder, deflection, angular, method)
            except Exception:  # noqa: BLE001 - report the part and go on with the others
                failed += 1
                _out(f"{kind}_{seed}: FAILED")
                _out(traceback.format_exc())
                continue
            diff = 100.0 * (doc["stl_volume"] - doc["volume"]) / doc["volume"]
            _out(f"{kind + '_' + str(seed):<18} {doc['units']:>5} {doc['stl_faces']:>9} "
                 f"{doc['volume']:>14.6g} {doc['stl_volume']:>14.6g} {diff:>7.3f} "
                 f"{time.perf_counter() - began:>5.2f}")
            index["parts"].append({key: doc[key] for key in (
                "kind", "seed", "units", "stl", "brep", "stl_faces", "volume", "stl_volume",
                "bbox", "deflection")})
    with open(os.path.join(folder, "index.json"), "w", encoding="utf-8") as handle:
        json.dump(index, handle, indent=2)
    _out(f"make_cad_parts: {len(index['parts'])} parts written, {failed} failed")
    return 1 if failed else 0


try:
    code = main()
except Exception:  # noqa: BLE001 - freecadcmd exits 0 on an exception; say it and exit 1
    traceback.print_exc(file=sys.__stdout__)
    code = 1
os._exit(code)
