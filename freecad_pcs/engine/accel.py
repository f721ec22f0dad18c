"""Optional compiled kernels (numba), each with the numpy code it replaces kept and tested.

The Addon Manager installs only its allowed Python packages, so numba is an extra: ``make
setup`` installs it, and without it (or with ``PCS_NO_NUMBA=1`` in the environment) every
caller runs its numpy path. A kernel gives the same arrays as that path, bit for bit, which
the tests check on both paths.

The kernels are compiled once (about 14 s for all; ``make setup`` does it through
:func:`warm_up`) and cached beside them, or in numba's user cache folder where this folder is
read-only. Importing numba costs about 0.25 s and loading the kernels about 0.1 s; both happen
when a kernel is first asked for.
"""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)

_STATE: dict = {}


def numba_kernels():
    """The compiled kernels module (:mod:`freecad_pcs.engine._kernels`), or None where numba
    is missing, fails to load, or ``PCS_NO_NUMBA`` is set (checked at every call)."""
    if os.environ.get("PCS_NO_NUMBA", "").strip() not in ("", "0"):
        return None
    if "mod" not in _STATE:
        try:
            from freecad_pcs.engine import _kernels
        except Exception as exc:  # noqa: BLE001 - any numba / llvmlite problem: numpy path
            log.info("numba kernels not available (%s: %s): numpy path", type(exc).__name__,
                     exc)
            _STATE["mod"] = None
        else:
            _STATE["mod"] = _kernels
    return _STATE["mod"]


def warm_up() -> bool:
    """Compile (or load from the cache) every kernel on a small sphere; True when the kernels
    are available. ``make setup`` runs it, so that a machine's first Analyze does not pay the
    compilation (about 14 s for all kernels)."""
    kernels = numba_kernels()
    if kernels is None:
        return False
    import numpy as np
    import trimesh

    from freecad_pcs.engine import meshprep
    from freecad_pcs.engine.sections import compute_sections
    from freecad_pcs.engine.slices import MeshSlicer, Raster

    sphere = trimesh.creation.icosphere(subdivisions=3)
    model = meshprep.from_trimesh(sphere)
    compute_sections(model, np.arange(0, model.n_vertices, max(1, model.n_vertices // 8)))
    slicer = MeshSlicer(model.vertices, model.faces)
    loops, _ = slicer.loops_from_distances(model.vertices[:, 2], faces=np.arange(model.n_faces),
                                           level=0.1)
    Raster.frame(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), cells=16).filled(
        [p[:, :2] for p in loops])
    return True
