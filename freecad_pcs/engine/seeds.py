"""Uniformly spread seed vertices: area-weighted k-means over the working mesh vertices."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from freecad_pcs.engine.meshprep import MeshModel


def roi_vertex_mask(model: MeshModel, roi_faces=None, roi_vertices=None) -> np.ndarray:
    """Vertices allowed as seeds: all, or those of a region of interest.

    ``roi_faces`` are indices of the *input* mesh faces (what a user selected in FreeCAD);
    they are mapped through ``model.face_map`` to the working faces.
    ``roi_vertices`` are working-mesh vertex indices.
    """
    n = model.n_vertices
    if roi_faces is None and roi_vertices is None:
        return np.ones(n, dtype=bool)
    mask = np.zeros(n, dtype=bool)
    if roi_faces is not None:
        rf = np.asarray(roi_faces, dtype=np.int64).ravel()
        if rf.size and (rf.min() < 0 or rf.max() >= model.input_faces):
            raise ValueError(
                f"region of interest face index out of range 0..{model.input_faces - 1}: "
                f"{rf.min()}..{rf.max()}"
            )
        sel = np.isin(model.face_map, rf)
        mask[model.faces[sel].ravel()] = True
    if roi_vertices is not None:
        rv = np.asarray(roi_vertices, dtype=np.int64).ravel()
        if rv.size and (rv.min() < 0 or rv.max() >= n):
            raise ValueError(f"region of interest vertex index out of range 0..{n - 1}")
        mask[rv] = True
    if not mask.any():
        raise ValueError("the region of interest is empty")
    return mask


def select_seeds(model: MeshModel, n_seeds: int, random_state: int = 0, roi_faces=None,
                 roi_vertices=None, max_iter: int = 30) -> np.ndarray:
    """Pick ``n_seeds`` uniformly spread vertices.

    k-means over vertex positions weighted by vertex area (dense fillets do not attract all the
    seeds); each centroid is snapped to the nearest vertex *of its own cluster*, so a seed never
    jumps across a thin wall. MiniBatchKMeans keeps it fast on big meshes; the result is
    deterministic for a given ``random_state``.

    Returns
    -------
    seeds : (k,) int
        Sorted unique working-mesh vertex indices, ``k <= n_seeds``.
    """
    from sklearn.cluster import MiniBatchKMeans

    if int(n_seeds) < 1:
        raise ValueError(f"n_seeds must be >= 1, got {n_seeds}")
    mask = roi_vertex_mask(model, roi_faces, roi_vertices)
    idx = np.flatnonzero(mask)
    pts = model.vertices[idx]
    w = model.vertex_areas[idx]
    k = min(int(n_seeds), len(idx))
    if k == len(idx):
        return np.sort(idx)
    km = MiniBatchKMeans(n_clusters=k, random_state=random_state, n_init=1,
                         batch_size=max(1024, 3 * k), max_iter=max_iter, reassignment_ratio=0.01)
    # one thread: on small machines OpenMP threads fighting a busy core cost up to 30x
    # (measured here: 0.58 s with one thread, 0.83 s with two, several seconds under load)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - ships with scikit-learn
        labels = km.fit_predict(pts, sample_weight=w)
    else:
        with threadpool_limits(1):
            labels = km.fit_predict(pts, sample_weight=w)
    centers = km.cluster_centers_
    # nearest member of each cluster to its centre
    d = np.linalg.norm(pts - centers[labels], axis=1)
    order = np.lexsort((d, labels))
    first = np.ones(len(order), dtype=bool)
    first[1:] = labels[order][1:] != labels[order][:-1]
    chosen = idx[order[first]]
    # empty clusters (rare) -> fill with farthest-point picks so the count is honoured
    if len(chosen) < k:
        tree = cKDTree(model.vertices[chosen])
        dist, _ = tree.query(pts)
        extra = idx[np.argsort(-dist)[: k - len(chosen)]]
        chosen = np.concatenate([chosen, extra])
    return np.unique(chosen)
