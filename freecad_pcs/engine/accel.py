"""Optional compiled kernels (numba), each with the numpy code it replaces kept and tested.

The Addon Manager installs only its allowed Python packages, so numba is an extra: ``make
setup`` installs it, and without it (or with ``PCS_NO_NUMBA=1`` in the environment) every
caller runs its numpy path. A kernel gives the same arrays as that path, bit for bit, which
the tests check on both paths.

The kernels are compiled on their first call and cached beside this file (or in numba's
user cache folder where this folder is read-only), so only a machine's first run pays the
compilation (a few seconds); importing numba costs about 0.25 s, and it is imported only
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
