"""Where the engine's Python packages and FreeCAD's command-line binary are.

FreeCAD runs the system Python, which on Debian has numpy, scipy and scikit-learn but not
trimesh. The project keeps trimesh in a virtual environment made with
``--system-site-packages``; :func:`ensure_engine_path` puts that environment's site-packages on
``sys.path`` when FreeCAD was started without it on ``PYTHONPATH``.

:func:`find_freecadcmd` is for the command line, which runs headless FreeCAD jobs from plain
Python. This module imports no FreeCAD module, so both work inside and outside FreeCAD.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import os
import shutil
import sys

log = logging.getLogger(__name__)

#: Modules the engine needs; if one is missing, a virtual environment is looked for.
ENGINE_MODULES = ("numpy", "scipy", "sklearn", "trimesh")

#: Environment variable naming extra site-packages folders (``os.pathsep``-separated).
SITE_PACKAGES_ENV = "PCS_SITE_PACKAGES"

#: Environment variable naming a FreeCAD command-line binary to use before searching.
FREECADCMD_ENV = "PCS_FREECADCMD"

#: Names FreeCAD's command-line binary has across Debian, upstream AppImages, Windows, snap
#: and the daily PPA.
FREECADCMD_NAMES = ("freecadcmd", "FreeCADCmd", "freecad.cmd", "freecadcmd-daily")

#: Folders searched when none of :data:`FREECADCMD_NAMES` is on ``PATH``.
FREECADCMD_DIRS = (
    "/usr/bin",
    "/usr/local/bin",
    "/usr/lib/freecad/bin",
    "/usr/lib/freecad-daily/bin",
    "/snap/bin",
    "/Applications/FreeCAD.app/Contents/Resources/bin",
)


def repo_root() -> str:
    """Return the folder that holds the ``freecad_pcs`` package (the repository root)."""
    package_dir = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return os.path.dirname(package_dir)


def missing_engine_modules() -> list[str]:
    """Return the names in :data:`ENGINE_MODULES` that cannot be imported, without importing."""
    missing = []
    for name in ENGINE_MODULES:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is None:
            missing.append(name)
    return missing


def candidate_site_packages(root: str | None = None) -> list[str]:
    """Return existing site-packages folders to try, best first.

    First every folder in ``$PCS_SITE_PACKAGES``, then ``<root>/.venv/lib/pythonX.Y/site-packages``
    for the running interpreter's X.Y (a folder built for another Python version would load
    compiled extensions that do not fit, so it is never offered).
    """
    root = repo_root() if root is None else root
    found = []
    for entry in os.environ.get(SITE_PACKAGES_ENV, "").split(os.pathsep):
        if entry and os.path.isdir(entry):
            found.append(os.path.abspath(entry))
    version = f"python{sys.version_info.major}.{sys.version_info.minor}"
    for lib in ("lib", "lib64"):
        venv_site = os.path.join(root, ".venv", lib, version, "site-packages")
        if os.path.isdir(venv_site):
            found.append(os.path.abspath(venv_site))
    windows_site = os.path.join(root, ".venv", "Lib", "site-packages")
    if os.name == "nt" and os.path.isdir(windows_site):
        found.append(os.path.abspath(windows_site))
    unique, seen = [], set()
    for path in found:
        real = os.path.realpath(path)  # lib64 is often a symlink to lib
        if real not in seen:
            seen.add(real)
            unique.append(path)
    return unique


def ensure_engine_path(root: str | None = None) -> list[str]:
    """Make the engine's packages importable, appending a venv's site-packages if needed.

    Nothing is changed when :data:`ENGINE_MODULES` are all importable already. Otherwise the
    folders of :func:`candidate_site_packages` are appended to ``sys.path`` (appended, so the
    system's own numpy stays first) until nothing is missing.

    Parameters
    ----------
    root : str, optional
        Repository root whose ``.venv`` is searched; defaults to :func:`repo_root`.

    Returns
    -------
    list of str
        The modules still missing afterwards (empty when the engine can be imported).
    """
    missing = missing_engine_modules()
    if not missing:
        return []
    for path in candidate_site_packages(root):
        if path in sys.path:
            continue
        sys.path.append(path)
        importlib.invalidate_caches()
        log.debug("appended %s to sys.path for %s", path, ", ".join(missing))
        missing = missing_engine_modules()
        if not missing:
            break
    if missing:
        log.info(
            "engine modules not importable: %s (set %s or create %s)",
            ", ".join(missing),
            SITE_PACKAGES_ENV,
            os.path.join(repo_root() if root is None else root, ".venv"),
        )
    return missing


def find_freecadcmd() -> str | None:
    """Return the path of FreeCAD's command-line binary, or None when none is installed.

    ``$PCS_FREECADCMD`` wins when it names an executable file; then each name of
    :data:`FREECADCMD_NAMES` is looked up on ``PATH``; then in :data:`FREECADCMD_DIRS`.
    """
    override = os.environ.get(FREECADCMD_ENV)
    if override:
        resolved = shutil.which(override)
        if resolved:
            return resolved
        log.warning("%s=%s is not an executable file; searching", FREECADCMD_ENV, override)
    for name in FREECADCMD_NAMES:
        resolved = shutil.which(name)
        if resolved:
            return resolved
    for folder in FREECADCMD_DIRS:
        for name in FREECADCMD_NAMES:
            resolved = shutil.which(os.path.join(folder, name))
            if resolved:
                return resolved
    return None
