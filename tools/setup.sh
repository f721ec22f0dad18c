#!/usr/bin/env bash
# make setup: install what a fresh Debian 12/13 machine lacks, idempotently and quickly.
#  - system: FreeCAD (0.20.2 on Debian 12, 1.0.x on Debian 13), python3-sklearn (numpy, scipy
#    come with it), python3-venv, python3-matplotlib, Xvfb; only when something is missing;
#  - .venv: made from /usr/bin/python3 with --system-site-packages (so FreeCAD's Python and the
#    venv see the same numpy/scipy/sklearn); trimesh, manifold3d and pytest pip-installed there.
#    FreeCAD gets .venv's site-packages on PYTHONPATH (tests/*/run.sh, freecad_pcs.headless).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"

need_apt=()
command -v freecadcmd >/dev/null 2>&1 || need_apt+=(freecad)
command -v xvfb-run >/dev/null 2>&1 || need_apt+=(xvfb)
/usr/bin/python3 -c "import sklearn" >/dev/null 2>&1 || need_apt+=(python3-sklearn)
/usr/bin/python3 -c "import matplotlib" >/dev/null 2>&1 || need_apt+=(python3-matplotlib)
/usr/bin/python3 -c "import ensurepip, venv" >/dev/null 2>&1 || need_apt+=(python3-venv)
# software OpenGL for the GUI tier under Xvfb, and xauth for xvfb-run (both only Recommends)
dpkg -s libgl1-mesa-dri >/dev/null 2>&1 || need_apt+=(libgl1-mesa-dri)
command -v xauth >/dev/null 2>&1 || need_apt+=(xauth)
if [ ${#need_apt[@]} -gt 0 ]; then
    echo "setup: installing ${need_apt[*]} (apt)"
    SUDO=""
    if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi
    export DEBIAN_FRONTEND=noninteractive
    $SUDO apt-get update -q
    $SUDO apt-get install -y -q --no-install-recommends "${need_apt[@]}"
fi

if [ ! -x .venv/bin/python ]; then
    echo "setup: creating .venv (system site packages)"
    /usr/bin/python3 -m venv --system-site-packages .venv
fi
# manifold3d makes the built-in samples (tests, demo): its 4.0 tessellates them otherwise (the
# mug's handle came out different and two pipeline tests failed), so it stays below 4 until
# the samples are checked against it
if ! .venv/bin/python -c "import trimesh, manifold3d, pytest, sys, importlib.metadata as m
sys.exit(int(m.version('manifold3d').split('.')[0]) >= 4)" >/dev/null 2>&1; then
    echo "setup: pip install trimesh manifold3d pytest"
    .venv/bin/python -m pip install -q --disable-pip-version-check \
        "trimesh>=4" "manifold3d>=2.5,<4" "pytest>=7"
fi
# numba: the optional compiled kernels (freecad_pcs/engine/accel.py); the engine runs its numpy
# code without it (PCS_NO_NUMBA=1 forces that), and the tests run both
if ! .venv/bin/python -c "import numba" >/dev/null 2>&1; then
    echo "setup: pip install numba"
    .venv/bin/python -m pip install -q --disable-pip-version-check "numba>=0.59"
fi
# compile the kernels once here (cached beside them), not at a user's first Analyze; again
# only when the kernels' source is newer than their cache
if [ -z "$(find freecad_pcs/engine/__pycache__ -name '_kernels._slice_batch-*.nbi' \
        -newer freecad_pcs/engine/_kernels.py 2>/dev/null)" ]; then
    echo "setup: compiling the numba kernels (once)"
    .venv/bin/python -c "from freecad_pcs.engine.accel import warm_up; warm_up()" \
        || echo "setup: numba kernels not compiled (the numpy code runs instead)"
fi
.venv/bin/python - <<'PY'
import importlib.metadata, numpy, scipy, sklearn, trimesh, matplotlib, numba
print(f"setup: ok (numpy {numpy.__version__}, scipy {scipy.__version__}, "
      f"scikit-learn {sklearn.__version__}, trimesh {trimesh.__version__}, "
      f"manifold3d {importlib.metadata.version('manifold3d')}, numba {numba.__version__})")
PY
