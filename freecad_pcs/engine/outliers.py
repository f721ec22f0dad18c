"""Outlier removal by neighbourhood frequency (paper Sec. 4.3).

A good section is locally similar to its neighbours along the sweep, so it appears in many of
their k-NN lists; a spurious one (a wrong orientation, the ragged end of a sweep) appears in
few. ``f_j`` counts how many *other* sections list ``j``; ``j`` is an outlier when
``f_j < threshold``. Self is excluded by index, not by position, since sections of adjacent
seeds can coincide exactly (zero distance).
"""

from __future__ import annotations

import numpy as np


def neighbourhood_frequency(neighbors) -> np.ndarray:
    """How often each section appears in the other sections' neighbour lists.

    Parameters
    ----------
    neighbors : (N, K) int
    Returns
    -------
    (N,) int
    """
    nb = np.asarray(neighbors)
    if nb.ndim != 2:
        raise ValueError(f"neighbors must be (N, K), got shape {nb.shape}")
    N = nb.shape[0]
    not_self = nb != np.arange(N)[:, None]
    return np.bincount(nb[not_self & (nb >= 0)].ravel(), minlength=N)


def find_outliers(neighbors, threshold: float) -> np.ndarray:
    """Boolean mask of outliers: frequency below ``threshold``.

    Parameters
    ----------
    neighbors : (N, K) int
    threshold : float, e.g. 0.6 * K (the paper uses about 6 for K = 10)
    """
    if threshold < 0:
        raise ValueError(f"threshold must be >= 0, got {threshold}")
    return neighbourhood_frequency(neighbors) < threshold
