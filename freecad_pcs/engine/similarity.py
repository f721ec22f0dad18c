"""Similarity vector V_ij = (T, R, S, D) between sections (paper Sec. 4.2).

* T: distance between the centroids, relative to the sections' size;
* R: angle between the plane normals, 0..1 for 0..90 degrees (the paper's 0-90 range);
* S: ``|log2(N_i / N_j)|``, the size ratio in doublings (0 for equal sizes: the paper's
  ``trace * N_i / N_j`` is not zero for identical sections, so it cannot be a distance);
* D: the Procrustes shape disparity ``1 - (sum of singular values)^2`` after the best start
  point, direction and mirror alignment, divided by ``d_scale``.

The shape term is computed in each section's own plane with the curve as complex numbers, so
the best cyclic shift (start point) for all shifts at once is the peak of
``ifft(fft(z_i) * conj(fft(z_j)))``; the reversed and mirrored curves are tried too (the paper's
D depends on where each polyline starts). For open sections only the forward/reversed matches
count.

A fifth term M (material side) separates a bore from the shaft it surrounds; see
:func:`pair_vectors`.

Only k nearest neighbours are needed downstream: candidates come from a KD-tree over the
centroids (``n_candidates`` per section), never all N^2 pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from freecad_pcs.engine.types import Section


@dataclass(frozen=True)
class SimilarityParams:
    n_points: int = 100
    k: int = 10
    n_candidates: int = 40
    t_scale: float = 1.0
    d_scale: float = 0.1
    r_scale: float = 1.0
    s_scale: float = 1.0
    m_scale: float = 1.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class SimilarityGraph:
    """The k-NN graph of sections under |V_ij|.

    Attributes
    ----------
    neighbors : (N, K) int, neighbour indices (never the section itself)
    vectors : (N, K, 5) float, normalised V_ij = (T, R, S, D, M) for each neighbour
    distances : (N, K) float, |V_ij|, ascending per row
    """

    neighbors: np.ndarray
    vectors: np.ndarray
    distances: np.ndarray


def resample_polyline(points, n: int = 100, closed: bool = False) -> np.ndarray:
    """``n`` points equally spaced by arc length (Wobbrock's resample, vectorised).

    For a closed curve the spacing is L/n and the end point is not repeated.

    Parameters
    ----------
    points : (k, 3) float
    Returns
    -------
    (n, 3) float
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError(f"need at least 2 points of shape (k, d), got {p.shape}")
    if closed:
        p = np.vstack([p, p[:1]])
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return np.repeat(p[:1], n, axis=0)
    if closed:
        t = np.arange(n) * (total / n)
    else:
        t = np.linspace(0.0, total, n)
    return np.stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def plane_basis(normal) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors u, v with u x v = normal."""
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


@dataclass
class SectionDescriptors:
    """Per-section quantities the similarity needs, computed once.

    Attributes
    ----------
    centroids : (N, 3) float
    normals : (N, 3) float
    size : (N,) float, RMS distance of the resampled points from their centroid
    material : (N,) float, +1 when the surface normals point away from the centroid (material
        inside: a boss, a shaft), -1 when they point towards it (a bore), 0 undecided
    closed : (N,) bool
    fz : (N, 4, n) complex, FFT of the normalised in-plane curve for the variants
        (forward, mirrored, reversed, reversed+mirrored)
    z : (N, 4, n) complex, the variants themselves (used for open curves)
    resampled : (N, n, 3) float
    """

    centroids: np.ndarray
    normals: np.ndarray
    size: np.ndarray
    material: np.ndarray
    closed: np.ndarray
    z: np.ndarray
    fz: np.ndarray
    resampled: np.ndarray


def describe_sections(sections: list[Section], n_points: int = 100) -> SectionDescriptors:
    N = len(sections)
    res = np.zeros((N, n_points, 3))
    z = np.zeros((N, 4, n_points), dtype=np.complex128)
    cent = np.zeros((N, 3))
    nrm = np.zeros((N, 3))
    size = np.zeros(N)
    closed = np.zeros(N, dtype=bool)
    material = np.zeros(N)
    for i, s in enumerate(sections):
        r = resample_polyline(s.points, n_points, s.closed)
        res[i] = r
        c = r.mean(axis=0)
        cent[i] = c
        q = r - c
        rms = float(np.sqrt((q ** 2).sum() / n_points))
        size[i] = rms
        u, v = plane_basis(s.normal)
        zz = (q @ u) + 1j * (q @ v)
        norm = np.linalg.norm(zz)
        zz = zz / norm if norm > 0 else zz
        z[i, 0] = zz
        z[i, 1] = np.conj(zz)
        z[i, 2] = zz[::-1]
        z[i, 3] = np.conj(zz[::-1])
        nrm[i] = s.normal / np.linalg.norm(s.normal)
        closed[i] = s.closed
        out = np.einsum("ij,ij->i", s.points - c, s.normals)
        rel = float(out.mean()) / max(float(np.abs(out).mean()), 1e-300)
        material[i] = 1.0 if rel > 0.3 else (-1.0 if rel < -0.3 else 0.0)
    fz = np.fft.fft(z, axis=2)
    return SectionDescriptors(cent, nrm, size, material, closed, z, fz, res)


def pair_vectors(desc: SectionDescriptors, i: np.ndarray, j: np.ndarray,
                 params: SimilarityParams, chunk: int = 8192) -> np.ndarray:
    """Normalised V_ij for pairs (i[k], j[k]), (P, 5) float: (T, R, S, D, M).

    M is 1 when one section has the material inside and the other outside (a shaft and the
    bore around it have the same shape, size and direction), else 0. It is our addition to
    the paper's four terms: without it a bored hole and its boss merge into one sweep.
    """
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    out = np.zeros((len(i), 5))
    for a in range(0, len(i), chunk):
        ii, jj = i[a:a + chunk], j[a:a + chunk]
        ci, cj = desc.centroids[ii], desc.centroids[jj]
        si, sj = np.maximum(desc.size[ii], 1e-300), np.maximum(desc.size[jj], 1e-300)
        T = np.linalg.norm(ci - cj, axis=1) / (0.5 * (si + sj) * 2.0)
        cosn = np.abs(np.einsum("ij,ij->i", desc.normals[ii], desc.normals[jj]))
        R = np.arccos(np.clip(cosn, 0.0, 1.0)) / (0.5 * np.pi)
        S = np.abs(np.log2(si / sj))
        both_closed = desc.closed[ii] & desc.closed[jj]
        best = np.zeros(len(ii))
        # closed pairs: best over all cyclic shifts via FFT cross-correlation
        if both_closed.any():
            k = np.flatnonzero(both_closed)
            fi = desc.fz[ii[k], 0][:, None, :]  # (p,1,n)
            fj = desc.fz[jj[k]]  # (p,4,n)
            # ifft(F_i conj F_j)[s] = sum_k z_i[k] conj(z_j[k-s]) (numpy's ifft carries the 1/n)
            corr = np.fft.ifft(fi * np.conj(fj), axis=2)
            best[k] = np.abs(corr).max(axis=(1, 2))
        if (~both_closed).any():
            k = np.flatnonzero(~both_closed)
            zi = desc.z[ii[k], 0][:, None, :]
            zj = desc.z[jj[k]]
            best[k] = np.abs((zi * np.conj(zj)).sum(axis=2)).max(axis=1)
        D = np.clip(1.0 - best ** 2, 0.0, 1.0)
        out[a:a + chunk, 0] = T / params.t_scale
        out[a:a + chunk, 1] = R / params.r_scale
        out[a:a + chunk, 2] = S / params.s_scale
        out[a:a + chunk, 3] = D / params.d_scale
        mi, mj = desc.material[ii], desc.material[jj]
        out[a:a + chunk, 4] = ((mi * mj) < 0).astype(np.float64) * params.m_scale
    return out


def similarity_graph(sections: list[Section], params: SimilarityParams | None = None,
                     desc: SectionDescriptors | None = None) -> SimilarityGraph:
    """k nearest neighbours of every section under |V_ij| (self excluded by index)."""
    params = params or SimilarityParams()
    N = len(sections)
    if N < 2:
        raise ValueError(f"need at least 2 sections for a similarity graph, got {N}")
    desc = desc or describe_sections(sections, params.n_points)
    k = min(params.k, N - 1)
    kc = min(N, max(params.n_candidates, 3 * k) + 1)
    tree = cKDTree(desc.centroids)
    _, cand = tree.query(desc.centroids, k=kc)
    cand = np.asarray(cand).reshape(N, kc)
    ii = np.repeat(np.arange(N), kc)
    jj = cand.ravel()
    V = pair_vectors(desc, ii, jj, params).reshape(N, kc, -1)
    dist = np.linalg.norm(V, axis=2)
    dist[cand == np.arange(N)[:, None]] = np.inf  # self, by index (duplicates stay)
    order = np.argsort(dist, axis=1, kind="stable")[:, :k]
    rows = np.arange(N)[:, None]
    return SimilarityGraph(neighbors=cand[rows, order], vectors=V[rows, order],
                           distances=dist[rows, order])


def duplicate_groups(desc: SectionDescriptors, params: SimilarityParams | None = None,
                     eps: float = 0.05) -> np.ndarray:
    """Group sections that are the same cross-section found from several seeds.

    Seeds spread uniformly over a tube land many times on the same ring; their sections
    coincide (|V_ij| ~ 0). Left in, each section's k nearest neighbours are its own copies and
    the k-NN graph falls apart into cliques, one per ring, with no link along the sweep. So
    copies (|V_ij| < ``eps``) are united and only one representative per group goes on.

    Returns
    -------
    (N,) int, the representative (the group's leader, its smallest index) of every section
    """
    params = params or SimilarityParams()
    N = len(desc.size)
    if N < 2:
        return np.arange(N)
    kc = min(N, max(params.n_candidates, 3 * params.k) + 1)
    tree = cKDTree(desc.centroids)
    _, cand = tree.query(desc.centroids, k=kc)
    cand = np.asarray(cand).reshape(N, kc)
    ii = np.repeat(np.arange(N), kc)
    jj = cand.ravel()
    sel = ii < jj
    ii, jj = ii[sel], jj[sel]
    V = pair_vectors(desc, ii, jj, params)
    close = np.linalg.norm(V, axis=1) < eps
    # leader grouping, not connected components: copies within eps of a leader join it, so a
    # chain of sections each slightly apart never collapses into one group
    rep = np.arange(N)
    assigned = np.zeros(N, dtype=bool)
    ii, jj = ii[close], jj[close]
    order = np.argsort(ii, kind="stable")
    ii, jj = ii[order], jj[order]
    starts = np.searchsorted(ii, np.arange(N + 1))
    for i in range(N):
        if assigned[i]:
            continue
        assigned[i] = True
        js = jj[starts[i]:starts[i + 1]]
        js = js[~assigned[js]]
        rep[js] = i
        assigned[js] = True
    return rep
