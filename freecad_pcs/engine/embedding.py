"""Locally Linear Embedding (LLE) of prominent cross-sections from their similarity vectors.

Section 5 of the seed paper: every section P_i becomes a point of R^d such that each point is
reconstructed from its K nearest neighbours with the same weights as in "similarity space".
The twist of the paper is that the local difference vectors are not coordinates minus
coordinates but the similarity vectors V_ij = (T, R, S, D) themselves, so the local Gram matrix
of section i is ``C = V_i V_i^T`` with ``V_i`` the (K, D) stack of its K vectors (Eq. 12).

The steps, and where they deviate from a plain reading of the paper:

1. Weights (:func:`barycenter_weights`). ``C`` has rank at most D = 4, so it is singular for
   K > 4. As scikit-learn's ``barycenter_weights`` does, ``reg * trace(C)`` is added to its
   diagonal (``reg`` alone when the trace is 0, i.e. all K neighbours identical to the section),
   ``C w = 1`` is solved and ``w`` is normalised to sum 1 (Eq. 13 plus the sum-to-one
   constraint). **Deviation:** by default the same regularised least-squares problem is solved
   with ``w >= 0`` (``weighting="nonnegative"``), because with unsigned similarity vectors the
   unconstrained weights turn negative and let an oscillation along a sweep cost nothing
   (worked out in :func:`lle_from_vectors`); ``weighting="paper"`` keeps Eq. 13 as it is.
2. ``W`` from the weights, plus a small share ``connect`` spread uniformly over each section's
   neighbours in the symmetrised k-NN graph (**deviation**, see :func:`lle_from_vectors`), and
   ``M = (I - W)^T (I - W)`` as a sparse matrix (Eq. 15).
3. Connected components of the symmetrised k-NN graph. A disconnected graph gives one zero
   eigenvalue of M per component, so "skip the bottom eigenvector" would keep component
   indicators instead of coordinates. Each component is therefore embedded on its own.
4. Eigenvectors 2..d+1 of each component's M: dense ``scipy.linalg.eigh`` with
   ``subset_by_index`` up to ``dense_limit`` sections; beyond it ARPACK in shift-invert mode
   around a small *negative* shift (``M - sigma I`` is then positive definite, whereas the
   classic ``sigma = 0`` factorises a singular matrix), falling back to the dense solver if
   ARPACK fails.
5. Scale and placement. Each component's coordinates are centred and every coordinate is scaled
   to unit RMS (the unit-covariance constraint of the paper, per component), so neighbour
   distances are comparable between components. Components are then translated along the
   first axis so that the gap between any two of them is ``component_separation`` (3) times the
   largest component diameter. Components too small to hold d coordinates (fewer than d + 2
   sections, possible only when K < d + 1) get all their points at their own centre.
"""

from __future__ import annotations

import logging
import numbers
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigsh

__all__ = ["EmbeddingResult", "barycenter_weights", "lle_from_vectors", "weight_matrix"]

logger = logging.getLogger(__name__)

#: Largest connected component solved with the dense eigensolver (about 1.3 s at 3000).
DENSE_LIMIT = 3000


@dataclass(frozen=True)
class EmbeddingResult:
    """Output of :func:`lle_from_vectors`.

    Attributes
    ----------
    Y : (N, d) float
        One point per section. Within a graph component the coordinates are centred with unit
        RMS per axis; components are translated apart along axis 0.
    eigenvalues : (n_graph_components, d + 1) float
        Ascending eigenvalues of each component's M, the first being the discarded (near zero)
        one. Rows of components too small to embed are NaN.
    n_graph_components : int
        Number of connected components of the symmetrised k-NN graph.
    component_labels : (N,) int
        Graph component of each section, numbered by the order of their smallest section index
        (component 0 contains section 0).
    """

    Y: np.ndarray
    eigenvalues: np.ndarray
    n_graph_components: int
    component_labels: np.ndarray


def _check_positive_float(name: str, value, allow_zero: bool = False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    v = float(value) if ok else float("nan")
    if not (ok and np.isfinite(v) and (v > 0 or (v == 0 and allow_zero))):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return v


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _check_vectors(vectors) -> np.ndarray:
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 3 or v.shape[0] < 1 or v.shape[1] < 1 or v.shape[2] < 1:
        raise ValueError(f"vectors must have shape (N, K, D) with N, K, D >= 1, got {v.shape}")
    if not np.all(np.isfinite(v)):
        bad = np.argwhere(~np.isfinite(v))[0]
        raise ValueError(f"vectors must be finite, got {v[tuple(bad)]!r} at index {tuple(bad)}")
    return v


def _check_neighbors(neighbors, n: int | None = None) -> np.ndarray:
    nb = np.asarray(neighbors)
    if nb.ndim != 2 or nb.shape[0] < 1 or nb.shape[1] < 1:
        raise ValueError(f"neighbors must have shape (N, K) with N, K >= 1, got {nb.shape}")
    if not np.issubdtype(nb.dtype, np.integer):
        raise ValueError(f"neighbors must be an integer array, got dtype {nb.dtype}")
    n = nb.shape[0] if n is None else n
    nb = nb.astype(np.intp, copy=False)
    if nb.min() < 0 or nb.max() >= n:
        bad = nb.min() if nb.min() < 0 else nb.max()
        raise ValueError(f"neighbors must be indices in [0, {n}), got {bad}")
    rows = np.arange(nb.shape[0])
    selfs = np.nonzero((nb == rows[:, None]).any(axis=1))[0]
    if selfs.size:
        raise ValueError(f"section {selfs[0]} lists itself among its neighbors")
    srt = np.sort(nb, axis=1)
    dup = np.nonzero((srt[:, 1:] == srt[:, :-1]).any(axis=1))[0]
    if dup.size:
        i = dup[0]
        j = srt[i, 1:][srt[i, 1:] == srt[i, :-1]][0]
        raise ValueError(f"section {i} lists neighbour {j} more than once")
    return nb


def _nonnegative_solve(gram: np.ndarray, max_outer: int | None = None) -> np.ndarray:
    """Batched Lawson-Hanson active set for ``min x^T G x - 2 1^T x`` subject to ``x >= 0``.

    Parameters
    ----------
    gram : (N, K, K) float
        Symmetric positive definite matrices G.
    max_outer : int, optional
        Cap on the outer (index adding) iterations; ``3 K`` by default.

    Returns
    -------
    x : (N, K) float
        Non-negative minimisers; every row has at least one positive entry.

    Notes
    -----
    Normalising ``x`` to sum 1 solves ``min w^T G w`` over the probability simplex (the KKT
    conditions of the two problems coincide), the non-negative analogue of "solve G w = 1,
    normalise". All rows iterate in lockstep; finished rows are masked out.
    """
    n, k, _ = gram.shape
    max_outer = 3 * k if max_outer is None else max_outer
    tol = 1e-12
    x = np.zeros((n, k))
    passive = np.zeros((n, k), dtype=bool)
    active = np.ones(n, dtype=bool)
    diag = np.arange(k)

    def solve_on(rows: np.ndarray, mask: np.ndarray) -> np.ndarray:
        g = gram[rows] * (mask[:, :, None] & mask[:, None, :])
        g[:, diag, diag] = np.where(mask, g[:, diag, diag], 1.0)
        return np.linalg.solve(g, mask.astype(np.float64)[:, :, None])[:, :, 0]

    for _ in range(max_outer):
        rows = np.nonzero(active)[0]
        if rows.size == 0:
            break
        grad = 1.0 - np.einsum("nij,nj->ni", gram[rows], x[rows])
        grad[passive[rows]] = -np.inf
        j = np.argmax(grad, axis=1)
        done = grad[np.arange(rows.size), j] <= tol
        active[rows[done]] = False
        rows, j = rows[~done], j[~done]
        if rows.size == 0:
            break
        passive[rows, j] = True
        for _ in range(k + 1):
            z = solve_on(rows, passive[rows])
            bad = passive[rows] & (z <= tol)
            has_bad = bad.any(axis=1)
            x[rows[~has_bad]] = z[~has_bad]
            if not has_bad.any():
                break
            rows, z, bad = rows[has_bad], z[has_bad], bad[has_bad]
            xb = x[rows]
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(bad, xb / (xb - z), np.inf)
            step = ratio.min(axis=1)
            xb = xb + step[:, None] * (z - xb)
            keep = passive[rows] & (xb > tol)
            xb[~keep] = 0.0
            x[rows] = xb
            passive[rows] = keep
    return x


def barycenter_weights(vectors, reg: float = 1e-3, nonnegative: bool = False) -> np.ndarray:
    """Reconstruction weights of each section from its neighbours' similarity vectors.

    For section i with the (K, D) stack ``V_i`` of its similarity vectors, the Gram matrix is
    ``C = V_i V_i^T`` (paper Eq. 12). It is regularised as in scikit-learn's
    ``barycenter_weights``: ``reg * trace(C)`` is added to the diagonal, or ``reg`` when the
    trace is 0 (all neighbours identical to the section, where the weights become uniform).
    Then ``C w = 1`` is solved (Eq. 13) and ``w`` is normalised to sum 1. Internally C is
    divided by its trace first, which gives the same weights without under- or overflow.

    Parameters
    ----------
    vectors : (N, K, D) float
        Similarity vectors V_ij of each section to its K neighbours.
    reg : float, default 1e-3
        Regularisation relative to the trace of C; must be > 0.
    nonnegative : bool, default False
        Minimise the same regularised reconstruction error ``w^T (C + reg tr(C) I) w`` with
        the extra constraint ``w >= 0`` (see :func:`lle_from_vectors` for why). When the
        unconstrained weights are already non-negative both answers are the same.

    Returns
    -------
    weights : (N, K) float
        Finite weights, each row summing to 1.

    Raises
    ------
    ValueError
        For a wrong shape, a non-finite vector or a ``reg`` that is not > 0.
    """
    v = _check_vectors(vectors)
    reg = _check_positive_float("reg", reg)
    n, k, _ = v.shape
    gram = v @ v.transpose(0, 2, 1)  # (N, K, K)
    trace = np.trace(gram, axis1=1, axis2=2)
    scale = np.where(trace > np.finfo(np.float64).tiny, trace, 1.0)
    gram /= scale[:, None, None]
    diag = np.arange(k)
    gram[:, diag, diag] += reg
    if nonnegative:
        w = _nonnegative_solve(gram)
    else:
        w = np.linalg.solve(gram, np.ones((n, k, 1)))[:, :, 0]
    w /= w.sum(axis=1, keepdims=True)
    return w


def weight_matrix(neighbors, weights) -> sp.csr_matrix:
    """Sparse reconstruction matrix W with ``W[i, neighbors[i, j]] = weights[i, j]``.

    Parameters
    ----------
    neighbors : (N, K) int
        Neighbour indices (validated: in range, never the row itself, no repeats).
    weights : (N, K) float
        Weights from :func:`barycenter_weights`.

    Returns
    -------
    W : (N, N) scipy.sparse.csr_matrix
    """
    nb = _check_neighbors(neighbors)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != nb.shape:
        raise ValueError(f"weights must have the shape of neighbors {nb.shape}, got {w.shape}")
    n, k = nb.shape
    indptr = np.arange(0, n * k + 1, k)
    return sp.csr_matrix((w.ravel(), nb.ravel(), indptr), shape=(n, n))


def _knn_graph(nb: np.ndarray) -> sp.csr_matrix:
    """Directed k-NN adjacency, ``G[i, j] = 1`` for ``j`` in ``neighbors[i]``."""
    n, k = nb.shape
    return sp.csr_matrix((np.ones(n * k), nb.ravel(), np.arange(0, n * k + 1, k)), shape=(n, n))


def _component_order(graph: sp.csr_matrix) -> tuple[int, np.ndarray]:
    """Weakly connected components of the k-NN graph, numbered by smallest member."""
    n = graph.shape[0]
    n_comp, labels = connected_components(graph, directed=True, connection="weak")
    first = np.full(n_comp, n, dtype=np.intp)
    np.minimum.at(first, labels, np.arange(n))
    rank = np.empty(n_comp, dtype=np.intp)
    rank[np.argsort(first, kind="stable")] = np.arange(n_comp)
    return int(n_comp), rank[labels]


def _fix_signs(vecs: np.ndarray) -> np.ndarray:
    """Make the largest-magnitude entry of every column positive (deterministic output)."""
    idx = np.argmax(np.abs(vecs), axis=0)
    signs = np.sign(vecs[idx, np.arange(vecs.shape[1])])
    signs[signs == 0] = 1.0
    return vecs * signs


def _bottom_eigenpairs(
    m: sp.csr_matrix, n_eig: int, dense_limit: int, random_state: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """The ``n_eig`` smallest eigenpairs of the symmetric PSD sparse matrix ``m``."""
    n = m.shape[0]
    if n <= dense_limit:
        vals, vecs = scipy.linalg.eigh(m.toarray(), subset_by_index=[0, n_eig - 1])
        return vals, vecs
    # Shift-invert around a small negative shift: M - sigma I is positive definite (M itself
    # is singular, which is what makes sigma = 0 fragile), and the wanted eigenvalues are
    # still the ones nearest sigma. The shift must be small: along a chain of n sections the
    # bottom eigenvalues of M fall like n^-4 (1e-15 and below for long weakly joined chains),
    # and with sigma far below them they all map to about 1 / |sigma| and ARPACK crawls (35 s
    # instead of 0.2 s at n = 5000 for sigma = -1e-9).
    scale = float(m.diagonal().mean()) or 1.0
    v0 = np.random.RandomState(random_state).uniform(-1.0, 1.0, n)
    mc = m.tocsc()
    for sigma in (-1e-11 * scale, -1e-8 * scale):
        try:
            vals, vecs = eigsh(mc, k=n_eig, sigma=sigma, which="LM", v0=v0, maxiter=1000)
        except (ArpackNoConvergence, ArpackError, RuntimeError) as exc:
            logger.debug("eigsh with sigma=%g failed: %s", sigma, exc)
            continue
        order = np.argsort(vals)
        return vals[order], vecs[:, order]
    logger.warning("ARPACK failed on a %d x %d LLE matrix; using the dense solver", n, n)
    vals, vecs = scipy.linalg.eigh(m.toarray(), subset_by_index=[0, n_eig - 1])
    return vals, vecs


def lle_from_vectors(
    neighbors,
    vectors,
    n_components: int = 5,
    reg: float = 1e-3,
    random_state: int | None = 0,
    *,
    weighting: str = "nonnegative",
    connect: float = 0.05,
    dense_limit: int = DENSE_LIMIT,
    component_separation: float = 3.0,
) -> EmbeddingResult:
    """Embed N sections in R^d by LLE built from their similarity vectors (paper Sec. 5).

    See the module docstring for the method and its choices. In short: barycenter weights from
    the Gram matrix of the similarity vectors, ``M = (I - W)^T (I - W)``, the bottom
    eigenvectors 2..d+1 of M per connected component of the symmetrised k-NN graph, unit RMS
    per axis within a component, components placed apart along axis 0.

    Parameters
    ----------
    neighbors : (N, K) int
        Indices of each section's K nearest neighbours by ``|V_ij|``; never the section
        itself, no index twice in a row.
    vectors : (N, K, D) float
        ``vectors[i, j]`` is the similarity vector between section i and ``neighbors[i, j]``.
    n_components : int, default 5
        Output dimension d.
    reg : float, default 1e-3
        Regularisation of the local Gram matrices, relative to their trace.
    random_state : int or None, default 0
        Seed of ARPACK's start vector (sparse path only).
    weighting : {"nonnegative", "paper"}, default "nonnegative"
        ``"paper"``: the weights of Eq. 13 as scikit-learn computes them (they may be
        negative). ``"nonnegative"``: the same regularised objective with ``w >= 0``.
    connect : float in [0, 1), default 0.05
        Fraction of every row of W given uniformly to the section's neighbours in the
        *symmetrised* k-NN graph. ``0`` keeps the weights exactly as computed.
    dense_limit : int, default 3000
        Components with at most this many sections use the dense eigensolver.
    component_separation : float, default 3.0
        Gap between graph components, in units of the largest component diameter.

    Returns
    -------
    EmbeddingResult
        ``Y (N, d)``, ``eigenvalues (n_graph_components, d + 1)``, ``n_graph_components`` and
        ``component_labels (N,)``.

    Raises
    ------
    ValueError
        For inconsistent shapes, out-of-range, self or repeated neighbour indices, non-finite
        vectors, or parameters out of range.

    Notes
    -----
    Why not the paper's weights as they stand. The V_ij are unsigned (T is a distance, R an
    angle...), so a section's neighbours on either side of it along a sweep have the same
    kind of vector and ``sum_j w_j V_ij = 0`` can only be met with negative weights on the
    far neighbours. Those weights reproduce a linear coordinate, but also an oscillation: on
    a uniform chain with K = 10 the interior weights are about (0.40, 0.25, 0.10, -0.05,
    -0.20) at distances 1..5 on each side, and ``1 - 2 sum_m w_m cos(m omega)`` vanishes at
    omega = 0.72, so a wave of period about 8.7 sections costs (almost) nothing and mixes into
    the bottom eigenvectors: the first coordinate of a straight chain is then not monotone.
    With ``w >= 0`` W is an averaging operator, its low modes are smooth and the chain order
    is kept.

    Why ``connect``. Non-negative weights are sparse (often one to three neighbours), and the
    k-NN graph is directed, so a component can contain groups that only point into
    themselves; each such closed group adds a zero eigenvalue of M, the same failure as a
    disconnected graph. A small uniform share over the symmetrised graph makes W irreducible,
    and since it is also non-negative with rows summing to 1, the constant vector is then the
    only null vector of M in each component (Perron-Frobenius). With ``weighting="paper"``
    that argument does not hold, and a ``RuntimeWarning`` is issued when a component's second
    eigenvalue is numerically zero.
    """
    nb = _check_neighbors(neighbors)
    v = _check_vectors(vectors)
    if v.shape[:2] != nb.shape:
        raise ValueError(
            f"vectors must have shape (N, K, D) matching neighbors {nb.shape}, got {v.shape}"
        )
    if not _is_int(n_components) or n_components < 1:
        raise ValueError(f"n_components must be an integer >= 1, got {n_components!r}")
    if weighting not in ("nonnegative", "paper"):
        raise ValueError(f"weighting must be 'nonnegative' or 'paper', got {weighting!r}")
    connect = _check_positive_float("connect", connect, allow_zero=True)
    if connect >= 1.0:
        raise ValueError(f"connect must be in [0, 1), got {connect!r}")
    if not _is_int(dense_limit) or dense_limit < 0:
        raise ValueError(f"dense_limit must be an integer >= 0, got {dense_limit!r}")
    separation = _check_positive_float("component_separation", component_separation)
    d = int(n_components)
    n = nb.shape[0]

    weights = barycenter_weights(v, reg=reg, nonnegative=weighting == "nonnegative")
    knn = _knn_graph(nb)
    w_all = weight_matrix(nb, weights)
    if connect > 0.0:
        sym = ((knn + knn.T) > 0).astype(np.float64)
        deg = np.asarray(sym.sum(axis=1)).ravel()
        w_all = (1.0 - connect) * w_all + connect * sp.diags(1.0 / deg) @ sym
    w_all = w_all.tocsr()
    n_comp, comp = _component_order(knn)
    y = np.zeros((n, d))
    eigenvalues = np.full((n_comp, d + 1), np.nan)
    members = [np.nonzero(comp == c)[0] for c in range(n_comp)]

    for c, idx in enumerate(members):
        n_c = idx.size
        if n_c < d + 2:
            continue  # trivial component: all its points at its centre
        w_c = w_all[idx][:, idx]
        i_w = (sp.identity(n_c, format="csr") - w_c).tocsr()
        m = (i_w.T @ i_w).tocsr()
        vals, vecs = _bottom_eigenpairs(m, d + 1, int(dense_limit), random_state)
        eigenvalues[c] = vals
        if weighting == "paper" or connect == 0.0:
            tol = 100.0 * np.finfo(np.float64).eps * max(1.0, float(m.diagonal().max()))
            if vals[1] <= tol:
                warnings.warn(
                    f"graph component {c} ({n_c} sections) has a second zero LLE eigenvalue "
                    f"({vals[1]:.3g}): its embedding may mix parts of it",
                    RuntimeWarning,
                    stacklevel=2,
                )
        coords = vecs[:, 1:]
        coords = coords - coords.mean(axis=0)
        rms = np.sqrt(np.mean(coords**2, axis=0))
        rms[rms == 0] = 1.0
        y[idx] = _fix_signs(coords / rms)

    if n_comp > 1:
        radius = np.array([np.sqrt((y[idx] ** 2).sum(axis=1)).max() for idx in members])
        gap = separation * 2.0 * float(radius.max())
        if gap == 0.0:
            gap = separation
        offset = 0.0
        for c, idx in enumerate(members):
            if c > 0:
                offset += radius[c - 1] + gap + radius[c]
            y[idx, 0] += offset

    return EmbeddingResult(
        Y=y, eigenvalues=eigenvalues, n_graph_components=n_comp, component_labels=comp
    )
