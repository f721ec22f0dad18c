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
    n = n_points
    closed = np.array([bool(s.closed) for s in sections], dtype=bool)
    if N == 0:
        e = np.zeros((0, 3))
        return SectionDescriptors(e, e, np.zeros(0), np.zeros(0), closed,
                                  np.zeros((0, 4, n), complex), np.zeros((0, 4, n), complex),
                                  np.zeros((0, n, 3)))
    # all sections resampled at once: one arc-length axis through every polyline (each
    # shifted past the previous one), so a single interpolation serves them all; the same
    # points as resample_polyline gives each
    pts = [np.asarray(s.points, dtype=np.float64) for s in sections]
    if any(len(p) < 2 for p in pts):
        raise ValueError("every section needs at least 2 points")
    loops = [np.vstack([p, p[:1]]) if c else p for p, c in zip(pts, closed)]
    counts = np.array([len(p) for p in loops])
    allp = np.vstack(loops)
    ends = np.cumsum(counts)
    first = ends - counts
    seg = np.linalg.norm(np.diff(allp, axis=0), axis=1)
    seg[ends[:-1] - 1] = 0.0  # no segment between one polyline and the next
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s0 = cum[first]
    total = cum[ends - 1] - s0
    shift = np.cumsum(np.concatenate([[0.0], total[:-1] + 1.0]))  # 1.0 apart
    axis_s = cum - np.repeat(s0 - shift, counts)
    frac = np.where(closed[:, None], np.arange(n)[None, :] / n,
                    np.linspace(0.0, 1.0, n)[None, :])
    t = shift[:, None] + frac * total[:, None]
    res = np.stack([np.interp(t.ravel(), axis_s, allp[:, k]) for k in range(3)], axis=1)
    res = res.reshape(N, n, 3)
    res[total <= 0] = allp[first[total <= 0]][:, None, :]
    cent = res.mean(axis=1)
    q = res - cent[:, None, :]
    size = np.sqrt((q ** 2).sum(axis=(1, 2)) / n)
    nrm = np.array([s.normal for s in sections], dtype=np.float64)
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    # plane_basis of every normal at once
    helper = np.where((np.abs(nrm[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(nrm, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(nrm, u)
    zz = np.einsum("inj,ij->in", q, u) + 1j * np.einsum("inj,ij->in", q, v)
    norm = np.linalg.norm(zz, axis=1)
    zz = zz / np.where(norm > 0, norm, 1.0)[:, None]
    z = np.stack([zz, np.conj(zz), zz[:, ::-1], np.conj(zz[:, ::-1])], axis=1)
    # material side: do the surface normals point away from the centroid (mean over points)
    raw = np.repeat(np.arange(N), [len(p) for p in pts])
    allraw = np.vstack(pts)
    alln = np.vstack([np.asarray(s.normals, dtype=np.float64) for s in sections])
    out = np.einsum("ij,ij->i", allraw - cent[raw], alln)
    num = np.bincount(raw, weights=out, minlength=N)
    den = np.maximum(np.bincount(raw, weights=np.abs(out), minlength=N), 1e-300)
    rel = num / den
    material = np.where(rel > 0.3, 1.0, np.where(rel < -0.3, -1.0, 0.0))
    fz = np.fft.fft(z, axis=2)
    return SectionDescriptors(cent, nrm, size, material, closed, z, fz, res)


def pair_vectors(desc: SectionDescriptors, i: np.ndarray, j: np.ndarray,
                 params: SimilarityParams, chunk: int = 8192) -> np.ndarray:
    """Normalised V_ij for pairs (i[k], j[k]), (P, 5) float: (T, R, S, D, M).

    M is 1 when one section has the material inside and the other outside (a shaft and the
    bore around it have the same shape, size and direction), else 0. It is our addition to
    the paper's four terms: without it a bored hole and its boss merge into one sweep.
    """
    out = _cheap_terms(desc, i, j, params)
    out[:, 3] = _shape_term(desc, i, j, params, chunk)
    return out


def _cheap_terms(desc: SectionDescriptors, i, j, params: SimilarityParams) -> np.ndarray:
    """V_ij with every term but the shape D (column 3 left 0): a lower bound of |V_ij|."""
    ii = np.asarray(i, dtype=np.int64)
    jj = np.asarray(j, dtype=np.int64)
    out = np.zeros((len(ii), 5))
    si, sj = np.maximum(desc.size[ii], 1e-300), np.maximum(desc.size[jj], 1e-300)
    out[:, 0] = (np.linalg.norm(desc.centroids[ii] - desc.centroids[jj], axis=1)
                 / (0.5 * (si + sj) * 2.0) / params.t_scale)
    cosn = np.abs(np.einsum("ij,ij->i", desc.normals[ii], desc.normals[jj]))
    out[:, 1] = np.arccos(np.clip(cosn, 0.0, 1.0)) / (0.5 * np.pi) / params.r_scale
    out[:, 2] = np.abs(np.log2(si / sj)) / params.s_scale
    mi, mj = desc.material[ii], desc.material[jj]
    out[:, 4] = ((mi * mj) < 0).astype(np.float64) * params.m_scale
    return out


def _shape_term(desc: SectionDescriptors, i, j, params: SimilarityParams,
                chunk: int = 8192) -> np.ndarray:
    """The aligned Procrustes shape distance D / d_scale of pairs (i[k], j[k]), (P,) float."""
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    out = np.zeros(len(i))
    for a in range(0, len(i), chunk):
        ii, jj = i[a:a + chunk], j[a:a + chunk]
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
        out[a:a + chunk] = np.clip(1.0 - best ** 2, 0.0, 1.0) / params.d_scale
    return out


def similarity_graph(sections: list[Section], params: SimilarityParams | None = None,
                     desc: SectionDescriptors | None = None) -> SimilarityGraph:
    """k nearest neighbours of every section under |V_ij| (self excluded by index).

    The candidates are the sections with the nearest centroids. The shape term (an FFT per
    pair) is computed only where it can change the answer: |V| without it is a lower bound,
    so after the k candidates of smallest bound are complete, only candidates whose bound is
    within the k-th distance found so far need it. The result equals computing every pair.
    """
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
    V = _cheap_terms(desc, ii, jj, params).reshape(N, kc, -1)
    bound = np.linalg.norm(V, axis=2)
    bound[cand == np.arange(N)[:, None]] = np.inf  # self, by index (duplicates stay)
    done = np.zeros((N, kc), dtype=bool)
    first = np.argsort(bound, axis=1, kind="stable")[:, :k]
    rows = np.arange(N)[:, None]
    done[rows, first] = True
    done &= np.isfinite(bound)
    have = np.zeros_like(done)
    for _ in range(2):  # the second pass only completes what the first one's k-th admits
        r, c = np.nonzero(done & ~have)
        V[r, c, 3] = _shape_term(desc, r, cand[r, c], params)
        have |= done
        dist = np.where(done, np.linalg.norm(V, axis=2), np.inf)
        kth = np.sort(dist, axis=1)[:, k - 1]
        more = ~done & np.isfinite(bound) & (bound <= kth[:, None])
        if not more.any():
            break
        done |= more
    dist = np.where(done, np.linalg.norm(V, axis=2), np.inf)
    # self last among equals (a row of only infinite distances must not list itself)
    is_self = (cand == np.arange(N)[:, None]).astype(np.int8)
    order = np.lexsort((is_self, dist), axis=1)[:, :k]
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
    # the shape term only for pairs that coincide in everything else (|V| without it < eps)
    V = _cheap_terms(desc, ii, jj, params)
    close = np.linalg.norm(V, axis=1) < eps
    V[close, 3] = _shape_term(desc, ii[close], jj[close], params)
    close[close] = np.linalg.norm(V[close], axis=1) < eps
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
