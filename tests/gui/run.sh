#!/usr/bin/env bash
# Tier 3: the tests of tests/gui/ inside the real FreeCAD GUI, on a virtual X server (Xvfb).
#
#   bash tests/gui/run.sh            # from anywhere; exit 0 only if tests ran and all passed
#
# Screenshots for a person to look at go to $PCS_SCREENSHOT_DIR (default out/gui/).
#
# What this relies on (measured on FreeCAD 0.20.2, Debian 12):
# - `freecad SCRIPT -M REPO` loads the workbench straight from the repository: REPO goes on
#   sys.path, and its Init.py and InitGui.py run, so PcsWorkbench is registered before the script's
#   timer fires. -M must come AFTER the script: before it, freecad 0.20.2 (like freecadcmd)
#   crashes at start-up (segfault in Py_EncodeLocale).
#   A symlink REPO -> $HOME/.local/share/FreeCAD/Mod/freecad-pcs works just as well (that is what
#   an Addon Manager install looks like); -M is used because it needs no set-up. Without either,
#   the tests fail (the workbench is not registered), as they should.
# - Run as root, FreeCAD's QtWebEngine (Start page) aborts unless QTWEBENGINE_DISABLE_SANDBOX=1.
# - FreeCAD exits 0 whatever the script did, and imports the script a second time as __main__ if
#   its import raised: the runner ends in os._exit and this wrapper trusts only $PCS_TEST_RESULT.
# - FreeCAD writes ~/.config/FreeCAD (user.cfg: window layout, last workbench), ~/.local/share/
#   FreeCAD and ~/.cache; Qt writes ~/.config/QtProject. HOME is a fresh temporary folder here, so
#   runs are reproducible and never touch the user's settings. (PCS_KEEP_HOME=1 keeps it.)
#
# Environment: PCS_FREECAD (GUI binary), PCS_TEST_RESULT (default out/tests/gui.json),
# PCS_SCREENSHOT_DIR, PCS_SITE_PACKAGES, PCS_TIMEOUT (default 900 s), PCS_GUI_TEST_TIMEOUT
# (watchdog inside FreeCAD, default 600 s).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
export PCS_REPO="$REPO"

FREECAD="${PCS_FREECAD:-}"
if [ -z "$FREECAD" ]; then
    for name in freecad FreeCAD freecad-daily; do
        if command -v "$name" >/dev/null 2>&1; then FREECAD="$(command -v "$name")"; break; fi
    done
fi
if [ -z "$FREECAD" ]; then
    echo "tests/gui: the FreeCAD GUI binary was not found; install FreeCAD (apt-get install freecad)" >&2
    exit 1
fi
if ! command -v xvfb-run >/dev/null 2>&1; then
    echo "tests/gui: xvfb-run not found; apt-get install xvfb xauth" >&2
    exit 1
fi

PY_PATH="$REPO"
for site in "$REPO"/.venv/lib/python3.*/site-packages; do
    if [ -d "$site" ]; then PY_PATH="$PY_PATH:$site"; fi
done
if [ -n "${PCS_SITE_PACKAGES:-}" ]; then PY_PATH="$PY_PATH:$PCS_SITE_PACKAGES"; fi
export PYTHONPATH="$PY_PATH${PYTHONPATH:+:$PYTHONPATH}"

RESULT="${PCS_TEST_RESULT:-$REPO/out/tests/gui.json}"
mkdir -p "$(dirname "$RESULT")"
RESULT="$(cd "$(dirname "$RESULT")" && pwd)/$(basename "$RESULT")"
rm -f "$RESULT"
export PCS_TEST_RESULT="$RESULT"
export PCS_SCREENSHOT_DIR="${PCS_SCREENSHOT_DIR:-$REPO/out/gui}"
mkdir -p "$PCS_SCREENSHOT_DIR"

TMP_HOME="$(mktemp -d "${TMPDIR:-/tmp}/pcs-gui-home.XXXXXX")"
if [ "${PCS_KEEP_HOME:-0}" != 1 ]; then trap 'rm -rf "$TMP_HOME"' EXIT; fi
export HOME="$TMP_HOME"
export XDG_CONFIG_HOME="$TMP_HOME/.config" XDG_DATA_HOME="$TMP_HOME/.local/share"
export XDG_CACHE_HOME="$TMP_HOME/.cache" XDG_RUNTIME_DIR="$TMP_HOME/run"
mkdir -m 700 "$XDG_RUNTIME_DIR"
unset FREECAD_USER_HOME FREECAD_USER_DATA FREECAD_USER_CONFIG
export QTWEBENGINE_DISABLE_SANDBOX=1

echo "tests/gui: $FREECAD under xvfb-run (HOME=$TMP_HOME)"
started=$(date +%s)
set +e
timeout --kill-after=30 "${PCS_TIMEOUT:-900}" \
    xvfb-run -a -s "-screen 0 1280x1024x24" \
    "$FREECAD" "$REPO/tests/gui/run_gui_tests.py" -M "$REPO"
status=$?
set -e
echo "tests/gui: freecad exit $status after $(( $(date +%s) - started )) s;" \
    "screenshots in $PCS_SCREENSHOT_DIR"

python3 - "$RESULT" "$status" <<'PYEOF'
import json, sys

path, status = sys.argv[1], int(sys.argv[2])
if status in (124, 137):
    sys.exit(f"tests/gui: timed out (exit {status})")
try:
    with open(path, encoding="utf-8") as handle:
        summary = json.load(handle)
except (OSError, ValueError) as exc:
    sys.exit(f"tests/gui: no result file ({exc}); freecad exit {status}")
if summary.get("crashed"):
    sys.exit(f"tests/gui: the runner crashed or hung (see above); exit {status}")
if summary.get("total", 0) == 0:
    sys.exit("tests/gui: ran no test")
if summary.get("failed", 1) != 0 or status != 0:
    sys.exit(f"tests/gui: {summary.get('failed')} failed (exit {status}); see {path}")
PYEOF
