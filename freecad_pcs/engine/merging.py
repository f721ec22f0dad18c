"""Merging of adjacent sets that continue one sweep (after the clustering).

Affinity propagation in the LLE embedding cuts a long sweep into pieces: along a chain of
sections the embedding is a curve, and AP with a squared-distance similarity tiles a curve into
segments at any preference (the paper saw sweeps broken into several sets too). Two pieces of
one sweep meet where consecutive sections are as similar as anywhere inside the sweep; two
different sweeps meet at an intersection, where the sections change shape, size or direction
(partial sections). So two sets are merged when they are neighbours in the k-NN graph (at
least ``min_edges`` links between them) and across those links the sections change (in
rotation, scale, shape and material side: V without its translation term) no more than inside
the sets. V is normalised so that 1 means "clearly different" (90 degrees, twice the size, a
Procrustes disparity of ``d_scale``, the other material side).
"""

from __future__ import annotations

import numpy as np


def merge_adjacent_sets(labels, neighbors, vectors, tol: float = 0.25,
                        min_edges: int = 3, ratio: float = 2.5, cap: float = 0.6) -> np.ndarray:
    """Union sets linked by enough k-NN edges of small |V|.

    Parameters
    ----------
    labels : (N,) int, -1 for unassigned
    neighbors : (N, K) int, k-NN indices into the same N sections
    vectors : (N, K, D) float, the similarity vectors V_ij of those links, translation first;
        only the change of the section itself (rotation, scale, shape, material: columns 1..)
        is compared, since along a sweep consecutive sections move but hardly change, while
        across an intersection or a step they change at once
    tol : float, a median change between two sets below which they always merge
    ratio : float, they also merge when the median change between them is at most ``ratio``
        times the smaller of their internal median changes, but never above ``cap`` (sparse seeds make every
        link long; a change of sweep makes the links across it many times longer)
    min_edges : int, fewest links between two sets for them to count as adjacent

    Returns
    -------
    (N,) int, merged labels renumbered 0..M-1 in order of first appearance, -1 kept
    """
    lab = np.asarray(labels, dtype=np.int64)
    nb = np.asarray(neighbors)
    vec = np.asarray(vectors, dtype=np.float64)
    if vec.ndim != 3 or vec.shape[:2] != nb.shape or nb.shape[0] != lab.shape[0]:
        raise ValueError(f"shapes differ: labels {lab.shape}, neighbors {nb.shape}, "
                         f"vectors {vec.shape}")
    dist = np.linalg.norm(vec[:, :, 1:], axis=2)
    if lab.size == 0 or lab.max() < 0:
        return lab.copy()
    a = np.repeat(lab, nb.shape[1])
    b = lab[nb.ravel()]
    d = dist.ravel()
    ok = (a >= 0) & (b >= 0) & (a != b) & np.isfinite(d)
    a, b, d = np.minimum(a[ok], b[ok]), np.maximum(a[ok], b[ok]), d[ok]
    n_sets = int(lab.max()) + 1
    key = a * n_sets + b
    order = np.argsort(key, kind="stable")
    key, d = key[order], d[order]
    uk, start, count = np.unique(key, return_index=True, return_counts=True)
    med = np.array([np.median(d[s:s + c]) for s, c in zip(start, count)])
    # internal median link length of each set
    same = (lab[:, None] == lab[nb]) & (lab[:, None] >= 0)
    intra = np.zeros(n_sets)
    for c in range(n_sets):
        sel = dist[same & (lab[:, None] == c)]
        intra[c] = np.median(sel) if sel.size else np.inf
    parent = list(range(n_sets))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for idx in np.argsort(med, kind="stable"):
        sa, sb = int(uk[idx] // n_sets), int(uk[idx] % n_sets)
        # relative to the *tighter* of the two sets (a heterogeneous set must not pull its
        # neighbours in), and never above 1: V is normalised so that 1 is "clearly different"
        base = min(intra[sa], intra[sb])
        limit = min(max(tol, ratio * base), cap) if np.isfinite(base) else tol
        if med[idx] > limit or count[idx] < min_edges:
            continue
        ra, rb = find(sa), find(sb)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(x) for x in range(n_sets)])
    merged = np.where(lab >= 0, roots[np.maximum(lab, 0)], -1)
    # renumber
    out = np.full_like(merged, -1)
    seen = {}
    for i, v in enumerate(merged.tolist()):
        if v >= 0:
            out[i] = seen.setdefault(v, len(seen))
    return out


def dissolve_small_sets(labels, min_size: int) -> np.ndarray:
    """Sets with fewer than ``min_size`` sections become unassigned (-1); renumbered."""
    lab = np.asarray(labels, dtype=np.int64).copy()
    if lab.size == 0 or lab.max() < 0:
        return lab
    counts = np.bincount(lab[lab >= 0], minlength=int(lab.max()) + 1)
    small = counts < min_size
    lab[(lab >= 0) & small[np.maximum(lab, 0)]] = -1
    out = np.full_like(lab, -1)
    seen = {}
    for i, v in enumerate(lab.tolist()):
        if v >= 0:
            out[i] = seen.setdefault(v, len(seen))
    return out
