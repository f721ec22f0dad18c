"""Outlier removal by neighbourhood frequency (paper Sec. 4.3).

A good section is locally similar to its neighbours along the sweep, so it appears in many of
their k-NN lists; a spurious one (a wrong orientation, the ragged end of a sweep) appears in
few. ``f_j`` counts how many *other* sections list ``j``; ``j`` is an outlier when
``f_j < threshold``. Self is excluded by index, not by position, since sections of adjacent
seeds can coincide exactly (zero distance).
"""

from __future__ import annotations

import numpy as np


def neighbourhood_frequency(neighbors, copies=None) -> np.ndarray:
    """How often each section appears in the other sections' neighbour lists.

    Parameters
    ----------
    neighbors : (N, K) int
    copies : (N,) int, optional
        How many coinciding sections each row stands for (the pipeline groups copies of one
        section found from several seeds and keeps one). A section's own m - 1 copies list it
        (they are its nearest), and each of the m copies of a row lists that row's first
        K - (m - 1) neighbours (the rest of its K slots are taken by its own copies). This
        approximates the graph with the copies kept; it is not that graph exactly, which
        would also give each listed neighbour as many slots as it has copies (and so reach
        fewer distinct neighbours). A review measured that exact count at about twice as many
        outliers on plate_boss and five times on the mug; it was not adopted (nor evaluated
        against the quality bar). Without ``copies`` every row is one section.
    Returns
    -------
    (N,) int
    """
    nb = np.asarray(neighbors)
    if nb.ndim != 2:
        raise ValueError(f"neighbors must be (N, K), got shape {nb.shape}")
    N = nb.shape[0]
    not_self = (nb != np.arange(N)[:, None]) & (nb >= 0)
    if copies is None:
        return np.bincount(nb[not_self].ravel(), minlength=N)
    m = np.asarray(copies, dtype=np.int64)
    if m.shape != (N,) or (m < 1).any():
        raise ValueError(f"copies must be (N,) positive counts, got shape {m.shape}")
    K = nb.shape[1]
    slot = np.cumsum(not_self, axis=1)  # 1-based rank among the row's real neighbours
    listed = not_self & (slot <= np.maximum(K - (m[:, None] - 1), 0))
    w = np.broadcast_to(m[:, None], nb.shape)[listed]
    return np.bincount(nb[listed].ravel(), weights=w, minlength=N).astype(np.int64) + m - 1


def find_outliers(neighbors, threshold: float, copies=None) -> np.ndarray:
    """Boolean mask of outliers: frequency below ``threshold``.

    Parameters
    ----------
    neighbors : (N, K) int
    threshold : float, e.g. 0.6 * K (the paper uses about 6 for K = 10)
    copies : (N,) int, optional, see :func:`neighbourhood_frequency`
    """
    if threshold < 0:
        raise ValueError(f"threshold must be >= 0, got {threshold}")
    return neighbourhood_frequency(neighbors, copies) < threshold
