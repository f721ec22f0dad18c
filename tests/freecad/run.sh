#!/usr/bin/env bash
# Tier 2: the tests of tests/freecad/ inside freecadcmd (FreeCAD without its GUI).
#
#   bash tests/freecad/run.sh            # from anywhere; exit 0 only if tests ran and all passed
#
# What this relies on (measured on FreeCAD 0.20.2, Debian 12):
# - `freecadcmd SCRIPT -M REPO` runs SCRIPT with REPO loaded as a module folder (REPO on sys.path,
#   its Init.py run). With `-M REPO` BEFORE the script, freecadcmd 0.20.2 crashes at start-up.
# - freecadcmd exits 0 even when the script raises, and when the import of a script raises it runs
#   the script a second time as __main__. So the runner catches everything, ends in os._exit, and
#   this wrapper trusts only the JSON result file ($PCS_TEST_RESULT), not the exit code.
# - FreeCAD writes ~/.config/FreeCAD, ~/.local/share/FreeCAD and ~/.cache/FreeCAD on every start:
#   HOME is a fresh temporary folder here, so runs are clean and never touch the user's settings.
#   (PCS_KEEP_HOME=1 keeps it for inspection.)
#
# Environment: PCS_FREECADCMD (binary to use), PCS_TEST_RESULT (default out/tests/freecad.json),
# PCS_SITE_PACKAGES (extra site-packages for FreeCAD's Python), PCS_TIMEOUT (default 900 s).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
export PCS_REPO="$REPO"

FREECADCMD="${PCS_FREECADCMD:-}"
if [ -z "$FREECADCMD" ]; then
    for name in freecadcmd FreeCADCmd freecad.cmd freecadcmd-daily; do
        if command -v "$name" >/dev/null 2>&1; then FREECADCMD="$(command -v "$name")"; break; fi
    done
fi
if [ -z "$FREECADCMD" ]; then
    echo "tests/freecad: freecadcmd not found; install FreeCAD (apt-get install freecad)" >&2
    exit 1
fi

# The repository and its virtual environment's site-packages (trimesh) for FreeCAD's Python.
PY_PATH="$REPO"
for site in "$REPO"/.venv/lib/python3.*/site-packages; do
    if [ -d "$site" ]; then PY_PATH="$PY_PATH:$site"; fi
done
if [ -n "${PCS_SITE_PACKAGES:-}" ]; then PY_PATH="$PY_PATH:$PCS_SITE_PACKAGES"; fi
export PYTHONPATH="$PY_PATH${PYTHONPATH:+:$PYTHONPATH}"

RESULT="${PCS_TEST_RESULT:-$REPO/out/tests/freecad.json}"
mkdir -p "$(dirname "$RESULT")"
RESULT="$(cd "$(dirname "$RESULT")" && pwd)/$(basename "$RESULT")"
rm -f "$RESULT"
export PCS_TEST_RESULT="$RESULT"

TMP_HOME="$(mktemp -d "${TMPDIR:-/tmp}/pcs-freecad-home.XXXXXX")"
if [ "${PCS_KEEP_HOME:-0}" != 1 ]; then trap 'rm -rf "$TMP_HOME"' EXIT; fi
export HOME="$TMP_HOME"
export XDG_CONFIG_HOME="$TMP_HOME/.config" XDG_DATA_HOME="$TMP_HOME/.local/share"
export XDG_CACHE_HOME="$TMP_HOME/.cache"
unset FREECAD_USER_HOME FREECAD_USER_DATA FREECAD_USER_CONFIG

echo "tests/freecad: $FREECADCMD (HOME=$TMP_HOME)"
started=$(date +%s)
set +e
timeout --kill-after=30 "${PCS_TIMEOUT:-900}" \
    "$FREECADCMD" "$REPO/tests/freecad/run_freecad_tests.py" -M "$REPO"
status=$?
set -e
echo "tests/freecad: freecadcmd exit $status after $(( $(date +%s) - started )) s"

python3 - "$RESULT" "$status" <<'EOF'
import json, sys

path, status = sys.argv[1], int(sys.argv[2])
if status in (124, 137):
    sys.exit(f"tests/freecad: timed out (exit {status})")
try:
    with open(path, encoding="utf-8") as handle:
        summary = json.load(handle)
except (OSError, ValueError) as exc:
    sys.exit(f"tests/freecad: no result file ({exc}); freecadcmd exit {status}")
if summary.get("crashed"):
    sys.exit(f"tests/freecad: the runner crashed or hung (see above); exit {status}")
if summary.get("total", 0) == 0:
    sys.exit("tests/freecad: ran no test")
if summary.get("failed", 1) != 0 or status != 0:
    sys.exit(f"tests/freecad: {summary.get('failed')} failed (exit {status}); see {path}")
EOF
