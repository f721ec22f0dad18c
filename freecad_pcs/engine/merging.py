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


def _union_find(n: int):
    """``find`` and ``union`` over 0..n-1; the smaller id becomes the root."""
    parent = list(range(n))

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    def union(a, b):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    return find, union


def renumber(labels) -> np.ndarray:
    """Labels renumbered 0..M-1 in order of first appearance; -1 stays -1."""
    lab = np.asarray(labels, dtype=np.int64)
    out = np.full_like(lab, -1)
    ok = lab >= 0
    if ok.any():
        _, first, inv = np.unique(lab[ok], return_index=True, return_inverse=True)
        rank = np.empty(len(first), dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(first))
        out[ok] = rank[inv.reshape(-1)]
    return out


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
        times the smaller of their internal median changes, but never above ``cap``
        (sparse seeds make every link long; a change of sweep makes the links across it
        many times longer)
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
    find, union = _union_find(n_sets)

    for idx in np.argsort(med, kind="stable"):
        sa, sb = int(uk[idx] // n_sets), int(uk[idx] % n_sets)
        # relative to the *tighter* of the two sets (a heterogeneous set must not pull its
        # neighbours in), and never above 1: V is normalised so that 1 is "clearly different"
        base = min(intra[sa], intra[sb])
        limit = min(max(tol, ratio * base), cap) if np.isfinite(base) else tol
        if med[idx] > limit or count[idx] < min_edges:
            continue
        union(sa, sb)
    roots = np.array([find(x) for x in range(n_sets)])
    merged = np.where(lab >= 0, roots[np.maximum(lab, 0)], -1)
    return renumber(merged)


def dissolve_small_sets(labels, min_size: int) -> np.ndarray:
    """Sets with fewer than ``min_size`` sections become unassigned (-1); renumbered."""
    lab = np.asarray(labels, dtype=np.int64).copy()
    if lab.size == 0 or lab.max() < 0:
        return lab
    counts = np.bincount(lab[lab >= 0], minlength=int(lab.max()) + 1)
    small = counts < min_size
    lab[(lab >= 0) & small[np.maximum(lab, 0)]] = -1
    return renumber(lab)


def merge_coaxial_sets(labels, desc, params=None, min_size: int = 5, max_angle_deg: float = 3.0,
                       max_offset: float = 0.15, max_scale: float = 0.15,
                       max_shape: float = 0.5, straight_share: float = 60.0,
                       weights=None) -> np.ndarray:
    """Union straight sets that are pieces of one extrusion interrupted by another feature.

    A cylinder running through a cube gives two stubs on either side of it; they are not
    neighbours in the k-NN graph, so :func:`merge_adjacent_sets` cannot join them. Two sets
    are pieces of one extrusion when each is straight (normals parallel, centroids on one line
    along them), their axes coincide (angle below ``max_angle_deg``, the other set's centroid
    within ``max_offset`` section sizes of the axis), and their sections agree in size
    (``|log2|`` ratio below ``max_scale``), shape (normalised D below ``max_shape``) and
    material side. A set counts as straight when ``straight_share`` percent of its sections
    lie within those bounds; ``weights`` (how many sections each row stands for, when copies
    were grouped) weigh that share and the medoid.

    Parameters
    ----------
    labels : (N,) int, -1 unassigned
    desc : SectionDescriptors of the same N sections
    """
    from freecad_pcs.engine.similarity import SimilarityParams, pair_vectors

    params = params or SimilarityParams()
    lab = np.asarray(labels, dtype=np.int64)
    if lab.size == 0 or lab.max() < 1:
        return lab.copy()
    n_sets = int(lab.max()) + 1
    wts = np.ones(len(lab)) if weights is None else np.asarray(weights, dtype=np.float64)
    info = {}
    for c in range(n_sets):
        idx = np.flatnonzero(lab == c)
        if len(idx) < min_size:
            continue
        nrm = desc.normals[idx]
        w = wts[idx]
        # the axis is the medoid normal (the one most parallel to the others): a mean would
        # lean with the odd tilted section, and a set of few representatives has one
        medoid = int(np.argmax(np.abs(nrm @ nrm.T) @ w))
        axis = nrm[medoid] / np.linalg.norm(nrm[medoid])
        # straight: most normals parallel and most centroids on the axis (sections at a
        # junction may lean: a percentile, not the maximum)
        ang = np.degrees(np.arccos(np.clip(np.abs(nrm @ axis), 0, 1)))
        if _weighted_percentile(ang, w, straight_share) > max_angle_deg:
            continue
        cen = desc.centroids[idx]
        mid = np.median(cen, axis=0)
        off = cen - mid
        radial = off - np.outer(off @ axis, axis)
        size = float(np.median(desc.size[idx]))
        if (_weighted_percentile(np.linalg.norm(radial, axis=1), w, straight_share)
                > max_offset * max(size, 1e-300)):
            continue
        # the most central section represents the set's shape
        rep = idx[int(np.argmin(np.linalg.norm(radial, axis=1) + np.abs(off @ axis)))]
        mat = float(np.sign(np.sum(desc.material[idx])))
        info[c] = (axis, mid, size, rep, mat)
    keys = sorted(info)
    find, union = _union_find(n_sets)

    for ai, a in enumerate(keys):
        ax_a, mid_a, size_a, rep_a, mat_a = info[a]
        for b in keys[ai + 1:]:
            ax_b, mid_b, size_b, rep_b, mat_b = info[b]
            if mat_a != mat_b:
                continue
            if np.degrees(np.arccos(min(1.0, abs(float(ax_a @ ax_b))))) > max_angle_deg:
                continue
            d = mid_b - mid_a
            radial = np.linalg.norm(d - (d @ ax_a) * ax_a)
            if radial > max_offset * max(size_a, size_b):
                continue
            v = pair_vectors(desc, np.array([rep_a]), np.array([rep_b]), params)[0]
            if v[2] > max_scale / params.s_scale or v[3] > max_shape:
                continue
            union(a, b)
    roots = np.array([find(x) for x in range(n_sets)])
    merged = np.where(lab >= 0, roots[np.maximum(lab, 0)], -1)
    return renumber(merged)


def _weighted_percentile(values, weights, q: float) -> float:
    """The smallest value with at least ``q`` percent of the weight at or below it."""
    order = np.argsort(values, kind="stable")
    cw = np.cumsum(np.asarray(weights, dtype=np.float64)[order])
    k = int(np.searchsorted(cw, q / 100.0 * cw[-1] - 1e-12 * cw[-1]))
    return float(np.asarray(values)[order][min(k, len(order) - 1)])


def reject_incoherent_sets(labels, neighbors, normals, max_turn_deg: float = 20.0,
                           min_links: int = 3, translations=None) -> tuple[np.ndarray, list]:
    """Unassign sets whose sections do not follow one another like a sweep's.

    Along a sweep, the next section along it has nearly the same plane normal (the trajectory
    turns slowly). A set gathered from sections that only resemble each other (partial loops
    around a junction, cut in all directions) has neighbours whose normals differ wildly. For
    every section we take its in-set k-NN neighbour nearest in space (smallest translation
    term), the next section along a sweep, and the angle between their normals; sets whose
    median angle is above ``max_turn_deg`` are dissolved (the paper too drops sets of "sparse
    and non-uniformly spaced PCS"). Without ``translations`` every in-set link counts, which
    on a tightly bent sweep seeded sparsely (a mug's handle: 8 degrees between consecutive
    sections, links reaching 3 sections on) exceeds the bound although the sweep is smooth.

    Parameters
    ----------
    translations : (N, K) float, optional, the translation term of each k-NN link

    Returns
    -------
    labels : (N,) int, renumbered, rejected sets -> -1
    rejected : list of dict (original id, size, median turn in degrees)
    """
    lab = np.asarray(labels, dtype=np.int64).copy()
    nb = np.asarray(neighbors)
    nrm = np.asarray(normals, dtype=np.float64)
    if lab.size == 0 or lab.max() < 0:
        return lab, []
    same = (lab[:, None] == lab[nb]) & (lab[:, None] >= 0)
    cosang = np.abs(np.einsum("ij,ikj->ik", nrm, nrm[nb]))
    turn = np.degrees(np.arccos(np.clip(cosang, 0.0, 1.0)))
    if translations is not None:
        tr = np.where(same, np.asarray(translations, dtype=np.float64), np.inf)
        nearest = np.argmin(tr, axis=1)
        has = np.isfinite(tr[np.arange(len(lab)), nearest])
        only = np.zeros_like(same)
        only[np.flatnonzero(has), nearest[has]] = True
        same = only
    rejected = []
    for c in range(int(lab.max()) + 1):
        rows = lab == c
        t = turn[rows][same[rows]]
        if t.size < min_links:
            continue
        med = float(np.median(t))
        if med > max_turn_deg:
            rejected.append({"set": c, "sections": int(rows.sum()), "median_turn_deg": med})
            lab[rows] = -1
    return renumber(lab), rejected


def split_by_material(labels, material, min_share: float = 0.15) -> np.ndarray:
    """Split sets that hold sections with the material on both sides.

    A boss and the bore inside it, or a mug's outside and inside wall, have the same shape and
    direction; the clustering can put them in one set although one adds and one removes
    material (paper Fig. 19). A set where both signs hold at least ``min_share`` of the
    sections is split in two by the sign (undecided sections follow the majority).
    """
    lab = np.asarray(labels, dtype=np.int64).copy()
    mat = np.asarray(material)
    if lab.size == 0 or lab.max() < 0:
        return lab
    nxt = int(lab.max()) + 1
    for c in range(nxt):
        rows = np.flatnonzero(lab == c)
        if len(rows) == 0:
            continue
        pos, neg = (mat[rows] > 0).sum(), (mat[rows] < 0).sum()
        if min(pos, neg) >= min_share * len(rows):
            lab[rows[mat[rows] < 0]] = nxt
            nxt += 1
    return renumber(lab)


def split_disconnected(labels, neighbors, vectors, tol: float = 0.35,
                       max_t: float = 2.0) -> np.ndarray:
    """Split each set into the pieces its members connect into through similar neighbours.

    A sweep is a chain of sections each like the next. Two members of one set belong together
    only if a path of k-NN links inside the set joins them on which every step changes the
    section little (rotation, scale, shape, material: ``|V[1:]| <= tol``) and moves it no more
    than ``max_t`` (in section sizes). Clustering in the embedding can lump unrelated sections
    (partial loops of a cube and a cylinder at their junction, say); this takes them apart
    again, and :func:`merge_adjacent_sets` then rejoins the pieces that continue each other.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    lab = np.asarray(labels, dtype=np.int64)
    nb = np.asarray(neighbors)
    vec = np.asarray(vectors, dtype=np.float64)
    N = len(lab)
    if N == 0 or lab.max() < 0:
        return lab.copy()
    change = np.linalg.norm(vec[:, :, 1:], axis=2)
    rows = np.repeat(np.arange(N), nb.shape[1])
    cols = nb.ravel()
    ok = ((lab[rows] == lab[cols]) & (lab[rows] >= 0) & (change.ravel() <= tol)
          & (vec[:, :, 0].ravel() <= max_t))
    g = coo_matrix((np.ones(int(ok.sum())), (rows[ok], cols[ok])), shape=(N, N))
    _, comp = connected_components(g, directed=False)
    out = np.full(N, -1, dtype=np.int64)
    seen = {}
    for i in range(N):
        if lab[i] >= 0:
            out[i] = seen.setdefault((int(lab[i]), int(comp[i])), len(seen))
    return out
