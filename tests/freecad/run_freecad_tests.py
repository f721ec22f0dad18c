"""Tier 2 runner: the tests of this folder inside ``freecadcmd`` (no GUI).

Run by ``tests/freecad/run.sh``; by hand (the script first, ``-M`` after it)::

    PCS_TEST_RESULT=out/tests/freecad.json freecadcmd tests/freecad/run_freecad_tests.py -M .

FreeCAD imports this file as a module and, if the import raises, runs it a second time as
``__main__``; so it works at import time, catches everything and always ends in ``os._exit``.
"""

import os
import sys

# Whether Init.py ran (it imports freecad_pcs.cad.env) before this script: test_import checks it.
os.environ["PCS_INIT_RAN"] = "1" if "freecad_pcs.cad.env" in sys.modules else "0"
_HERE = os.path.dirname(os.path.abspath(globals().get("__file__") or sys.argv[0]))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

try:
    import pcs_testing

    pcs_testing.prepare_repo_path()
    pcs_testing.finish(pcs_testing.run_tests(_HERE, "freecad"))
except Exception:  # noqa: BLE001 - a runner reports every failure and exits non-zero
    if "pcs_testing" in sys.modules:
        sys.modules["pcs_testing"].crash("freecad")
    import traceback

    traceback.print_exc(file=sys.__stdout__)
    print("\n0 passed, 1 failed", file=sys.__stdout__, flush=True)
    os._exit(2)
