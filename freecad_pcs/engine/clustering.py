"""Adaptive affinity propagation (AAP) of the embedded sections into sweep components.

Section 6 of the seed paper clusters the LLE points with AAP (Wang et al. 2007,
arXiv:0805.1096): a scan over the preference of affinity propagation (Frey & Dueck 2007) that
records every stable solution and keeps the one with the best mean Silhouette; the others are
the alternative "design intents" a user may pick from.

Choices, and where they differ from a literal reading of the paper and of Wang et al.:

* Similarity ``s(i, k) = -|y_i - y_k|^2``. The paper's Eq. 16 writes the positive distance;
  AP maximises similarity, so fed literally it would prefer the *farthest* exemplar.
* Messages as in Frey & Dueck, with damping, on four arrays (S, R, A and one scratch array)
  updated in place over row blocks; the blocks run on a small thread pool (numpy releases the
  GIL). The block split depends on the data size only, so the result does not depend on the
  number of threads. The exemplar test ``a(k,k) + r(k,k) > 0`` and the stability check cost
  O(N) per iteration.
* Exemplar candidates. With ``max_candidates`` (default 500) smaller than N, only that many
  points, spread over the data by farthest-point sampling, may become exemplars: the arrays are
  N x M instead of N x N (the sparse AP of Frey & Dueck with ``s = -inf`` to non-candidates).
  Every point is still clustered and scored; exemplars are then refined to the member nearest
  each cluster's mean. ``max_candidates=None`` is exact AP on all points.
* The scan, after Wang et al.: start at ``p = median(s) / 2``; once the exemplar set has not
  changed for ``convergence_iter`` iterations (and at least ``step_delay`` iterations after the
  last step) the solution is recorded and ``p`` is lowered, keeping the messages. A cluster
  count already recorded is passed through after ``step_delay`` stable iterations. Wang's step
  ``b * 0.01 * median(s) / (0.1 sqrt(K + 50))`` is the *smallest* step taken (``b`` doubling
  while K does not change, where Wang adds one). **Deviation, for speed:** the step aims 10 %
  past the preference at which the AP objective predicts the next exemplar to go (see
  :func:`_step`); above 8 clusters it aims past the ``(floor(K / 5) + 1)``-th such threshold,
  so a scan from K = 40 does not pay ``convergence_iter`` iterations for every K. A step is
  capped at 3 |p|. With Wang's fixed steps the preference that merges two large clusters (it
  grows with their size) takes hundreds of steps; here each K <= 8 is reached in one or two,
  and each recorded solution costs little more than ``convergence_iter`` iterations.
* Oscillation: over the last ``oscillation_window`` iterations at fixed parameters (checked
  from half a window on), K going both up and down at least ``window / 8`` times, or no stable
  state for ``4 convergence_iter + window`` iterations, raises the damping by
  ``damping_step`` up to ``max_damping``; at the cap an extra preference step is taken instead.
  The scan stops once a solution with K <= 2 is recorded, or at ``max_iter``.
* Scoring: clusters with fewer than ``min_cluster_size`` members are dissolved and their
  members given to the nearest remaining exemplar (rather than discarding the whole solution,
  which would throw away a good partition because of one stray section); then the mean
  Silhouette (as ``sklearn.metrics.silhouette_score``, Euclidean, on Y) ranks the solutions.
  One solution per cluster count is kept, the best-scoring one.
"""

from __future__ import annotations

import itertools
import logging
import numbers
import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.exceptions import ConvergenceWarning

__all__ = ["AdaptiveAffinityPropagation", "mean_silhouette"]

logger = logging.getLogger(__name__)

_BLOCK = 1 << 20  # elements per block when computing distances blockwise
_THREAD_MIN_ELEMENTS = 1 << 18  # below this N * M, one block in the calling thread
_N_CHUNKS = 4
_MAX_RATIO = 4.0  # a preference step changes p by at most (_MAX_RATIO - 1) |p|
_MARGIN = 0.1  # aim this much past the predicted threshold
_FINE_K = 8  # up to this many clusters, aim at the very next K
_SKIP_FRACTION = 0.2  # above, aim past the (floor(K * fraction) + 1)-th threshold
_MEDIAN_PAIRS = 4_000_000  # exact median of s up to this many pairs (N = 2000) ...
_MEDIAN_SAMPLE = 1_000_000  # ... above, the median of this many random pairs


# ---------------------------------------------------------------------------- helpers
def _check_Y(Y) -> np.ndarray:
    y = np.asarray(Y, dtype=np.float64)
    if y.ndim == 1:
        raise ValueError(
            f"Y must be a 2-D array (n_samples, n_features), got shape {y.shape}; "
            "use Y.reshape(-1, 1) for a single feature"
        )
    if y.ndim != 2 or y.shape[0] < 1 or y.shape[1] < 1:
        raise ValueError(f"Y must have shape (n_samples, n_features) >= (1, 1), got {y.shape}")
    if not np.all(np.isfinite(y)):
        bad = np.argwhere(~np.isfinite(y))[0]
        raise ValueError(f"Y must be finite, got {y[tuple(bad)]!r} at index {tuple(bad)}")
    return y


def _check_int(name: str, value, minimum: int) -> int:
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not ok or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_float(name: str, value, lo: float, hi: float, lo_open=False, hi_open=False) -> float:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    v = float(value) if ok else float("nan")
    ok = ok and np.isfinite(v)
    ok = ok and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must be in {lb}{lo}, {hi}{rb}, got {value!r}")
    return v


def _sq_dist_rows(y: np.ndarray, lo: int, hi: int, cols: np.ndarray) -> np.ndarray:
    """Squared distances from points ``lo:hi`` to points ``cols``: (hi - lo, len(cols))."""
    a = y[lo:hi]
    b = y[cols]
    d = a @ b.T
    d *= -2.0
    d += np.einsum("ij,ij->i", a, a)[:, None]
    d += np.einsum("ij,ij->i", b, b)[None, :]
    np.maximum(d, 0.0, out=d)
    return d


def _neg_sq_distances(y: np.ndarray, cols: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[i, j] = -|y_i - y_cols[j]|^2`` for all points i, blockwise; 0 where i == cols[j]."""
    n, m = out.shape
    step = max(1, _BLOCK // max(m, 1))
    where = np.full(n, -1, dtype=np.intp)
    where[cols] = np.arange(m)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        d = _sq_dist_rows(y, lo, hi, cols)
        np.negative(d, out=d)
        loc = np.flatnonzero(where[lo:hi] >= 0)
        d[loc, where[lo:hi][loc]] = 0.0
        out[lo:hi] = d
    return out


def _farthest_points(y: np.ndarray, m: int) -> np.ndarray:
    """``m`` indices spread over ``y`` by farthest-point sampling, ascending.

    Starts from the point nearest the mean; deterministic (ties go to the lowest index).
    """
    start = int(np.argmin(((y - y.mean(axis=0)) ** 2).sum(axis=1)))
    chosen = np.empty(m, dtype=np.intp)
    chosen[0] = start
    dmin = ((y - y[start]) ** 2).sum(axis=1)
    for j in range(1, m):
        nxt = int(np.argmax(dmin))
        chosen[j] = nxt
        np.minimum(dmin, ((y - y[nxt]) ** 2).sum(axis=1), out=dmin)
    return np.sort(chosen)


def _assign(y: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Index (into ``centers``) of the nearest center of every point; centers get their own."""
    n = y.shape[0]
    labels = np.empty(n, dtype=np.intp)
    step = max(1, _BLOCK // max(centers.size, 1))
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        labels[lo:hi] = np.argmin(_sq_dist_rows(y, lo, hi, centers), axis=1)
    labels[centers] = np.arange(centers.size)
    return labels


def _partition(
    y: np.ndarray, exemplars: np.ndarray, min_size: int
) -> tuple[np.ndarray, np.ndarray, int] | None:
    """Labels for an exemplar set: assign, refine, dissolve clusters under ``min_size``.

    Returns ``(labels (N,), centers (K,) ascending, n_merged)`` with clusters numbered in the
    order of their centers, or None when fewer than two clusters of ``min_size`` remain.
    """
    ex = np.unique(np.asarray(exemplars, dtype=np.intp))
    lab = _assign(y, ex)
    # Refinement: the member maximising the summed similarity -|y_i - y_k|^2 to the others
    # is the member nearest the cluster mean.
    for k in range(ex.size):
        members = np.flatnonzero(lab == k)
        centre = y[members].mean(axis=0)
        ex[k] = members[np.argmin(((y[members] - centre) ** 2).sum(axis=1))]
    order = np.argsort(ex)
    ex = ex[order]
    lab = _assign(y, ex)
    before = ex[lab]
    while True:
        sizes = np.bincount(lab, minlength=ex.size)
        small = sizes < min_size
        if np.count_nonzero(~small) < 2:
            return None
        if not small.any():
            break
        ex = ex[~small]
        lab = _assign(y, ex)
    n_merged = int(np.count_nonzero(ex[lab] != before))
    return lab, ex, n_merged


def _silhouette_scores(y: np.ndarray, label_sets: list[np.ndarray]) -> list[float]:
    """Mean Silhouette of several labellings of ``y`` in one blockwise pass over distances.

    Same definition as ``sklearn.metrics.silhouette_score`` (Euclidean): ``a`` is the mean
    distance to the other members of the own cluster, ``b`` the smallest mean distance to
    another cluster, ``s = (b - a) / max(a, b)``, and ``s = 0`` for a singleton cluster.
    A labelling with a single cluster scores 0.0.
    """
    n = y.shape[0]
    if not label_sets:
        return []
    ks = [int(lab.max()) + 1 for lab in label_sets]
    offsets = np.concatenate([[0], np.cumsum(ks)])
    onehot = np.zeros((n, int(offsets[-1])))
    rows = np.arange(n)
    for lab, off in zip(label_sets, offsets[:-1], strict=True):
        onehot[rows, off + lab] = 1.0
    sums = np.empty_like(onehot)
    everyone = np.arange(n)
    step = max(1, _BLOCK // n)
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        d = _sq_dist_rows(y, lo, hi, everyone)
        d[np.arange(hi - lo), np.arange(lo, hi)] = 0.0
        np.sqrt(d, out=d)
        sums[lo:hi] = d @ onehot
    scores = []
    for lab, k, off in zip(label_sets, ks, offsets[:-1], strict=True):
        if k < 2:
            scores.append(0.0)
            continue
        sub = sums[:, off : off + k]
        counts = np.bincount(lab, minlength=k).astype(np.float64)
        own = counts[lab]
        a = sub[rows, lab] / np.maximum(own - 1.0, 1.0)
        other = sub / counts[None, :]
        other[rows, lab] = np.inf
        b = other.min(axis=1)
        denom = np.maximum(a, b)
        s = np.zeros(n)
        ok = (denom > 0) & (own > 1)
        s[ok] = (b[ok] - a[ok]) / denom[ok]
        scores.append(float(s.mean()))
    return scores


def mean_silhouette(Y, labels) -> float:
    """Mean Silhouette of a labelling, 0.0 for a single cluster.

    Parameters
    ----------
    Y : (N, d) float
        Points.
    labels : (N,) int
        Cluster of each point (any integer values).

    Returns
    -------
    float
        The value ``sklearn.metrics.silhouette_score(Y, labels)`` gives for
        ``2 <= K <= N - 1``; 0.0 for ``K == 1`` or ``K == N``.

    Raises
    ------
    ValueError
        For a bad ``Y`` or labels of the wrong shape or type.
    """
    y = _check_Y(Y)
    lab = np.asarray(labels)
    if lab.shape != (y.shape[0],) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(
            f"labels must be an (N,) integer array with N = {y.shape[0]}, "
            f"got shape {lab.shape} and dtype {lab.dtype}"
        )
    _, lab = np.unique(lab, return_inverse=True)
    return _silhouette_scores(y, [lab.reshape(-1)])[0]


# ---------------------------------------------------------------------------- messages
class _Messages:
    """Affinity propagation messages on N x M arrays S, R, A (and a scratch array T).

    Column j is candidate exemplar ``self_rows[j]``; its self-similarity (the preference)
    sits at ``S[self_rows[j], j]``. With M = N and ``self_rows = arange(N)`` this is plain AP.

    One call of :meth:`iterate` completes the availability update of the previous iteration
    and then does the responsibility update of the new one, block of rows by block of rows, so
    each block is touched once per iteration; the column sums of ``max(R, 0)`` that the next
    availability update needs are accumulated on the way, and T keeps ``max(R, 0)`` between
    iterations.
    """

    def __init__(self, s: np.ndarray, self_rows: np.ndarray, n_jobs: int, diag_noise=None):
        n, m = s.shape
        self.n, self.m = n, m
        self.S = s
        self.R = np.zeros_like(s)
        self.A = np.zeros_like(s)
        self.T = np.zeros_like(s)
        self.colsum = np.zeros(m, dtype=s.dtype)
        self.self_rows = np.asarray(self_rows, dtype=np.intp)
        self.self_cols = np.arange(m)
        n_chunks = 1 if n * m < _THREAD_MIN_ELEMENTS else _N_CHUNKS
        bounds = np.linspace(0, n, n_chunks + 1).astype(int)
        self.chunks = []
        for lo, hi in itertools.pairwise(bounds):
            inside = np.flatnonzero((self.self_rows >= lo) & (self.self_rows < hi))
            self.chunks.append(
                (int(lo), int(hi), np.arange(hi - lo), self.self_rows[inside] - lo, inside)
            )
        workers = max(1, min(n_jobs, len(self.chunks)))
        self.pool = ThreadPoolExecutor(workers) if workers > 1 else None
        self.prev_damping = 0.5
        self.diag_noise = np.zeros(m) if diag_noise is None else np.asarray(diag_noise)
        self.eps = float(np.finfo(s.dtype).eps)
        self.tiny = float(np.finfo(s.dtype).tiny)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None

    def set_preference(self, p: float) -> None:
        """Put preference ``p`` (with a relative jitter of one ulp or so) on the self entries."""
        z = self.diag_noise
        self.S[self.self_rows, self.self_cols] = p * (1.0 + self.eps * z) + 100.0 * self.tiny * z

    def _block(self, c: int, damping: float, prev_damping: float) -> np.ndarray:
        lo, hi, r, sr, sc = self.chunks[c]
        sb, rb, ab, tb = self.S[lo:hi], self.R[lo:hi], self.A[lo:hi], self.T[lo:hi]
        # Availabilities of the previous iteration; tb holds max(R, 0) with R's self entries.
        np.subtract(self.colsum, tb, out=tb)
        da = tb[sr, sc]
        np.minimum(tb, 0.0, out=tb)
        tb[sr, sc] = da
        tb *= 1.0 - prev_damping
        ab *= prev_damping
        ab += tb
        # Responsibilities.
        np.add(ab, sb, out=tb)
        best = np.argmax(tb, axis=1)
        first = tb[r, best]
        tb[r, best] = -np.inf
        second = np.max(tb, axis=1)
        np.subtract(sb, first[:, None], out=tb)
        tb[r, best] = sb[r, best] - second
        tb *= 1.0 - damping
        rb *= damping
        rb += tb
        # Column sums for the next availability update.
        np.maximum(rb, 0.0, out=tb)
        tb[sr, sc] = rb[sr, sc]
        return tb.sum(axis=0)

    def iterate(self, damping: float) -> np.ndarray:
        """One AP iteration; returns the exemplar mask over the M candidates, shape (M,)."""
        prev = self.prev_damping
        n_chunks = len(self.chunks)
        if self.pool is None:
            parts = [self._block(c, damping, prev) for c in range(n_chunks)]
        else:
            futures = [self.pool.submit(self._block, c, damping, prev) for c in range(n_chunks)]
            parts = [f.result() for f in futures]
        colsum = parts[0]
        for part in parts[1:]:
            colsum += part
        self.colsum = colsum
        self.prev_damping = damping
        diag_r = self.R[self.self_rows, self.self_cols]
        diag_a = damping * self.A[self.self_rows, self.self_cols]
        diag_a += (1.0 - damping) * (colsum - diag_r)
        return (diag_a + diag_r) > 0


def _median_similarity(y: np.ndarray, random_state) -> float:
    """Median of ``-|y_i - y_k|^2`` over pairs i != k (over a fixed sample of pairs if many)."""
    n = y.shape[0]
    if n * (n - 1) <= _MEDIAN_PAIRS:
        d = np.empty((n, n))
        _neg_sq_distances(y, np.arange(n), d)
        off = d.reshape(-1)[1:].reshape(n - 1, n + 1)[:, :-1]
        return float(np.median(off))
    rng = np.random.RandomState(random_state)
    values = np.empty(_MEDIAN_SAMPLE)
    step = 1 << 16
    for lo in range(0, _MEDIAN_SAMPLE, step):
        hi = min(_MEDIAN_SAMPLE, lo + step)
        i = rng.randint(0, n, hi - lo)
        j = rng.randint(0, n - 1, hi - lo)
        j[j >= i] += 1
        values[lo:hi] = -((y[i] - y[j]) ** 2).sum(axis=1)
    return float(np.median(values))


# ---------------------------------------------------------------------------- estimator
class AdaptiveAffinityPropagation(ClusterMixin, BaseEstimator):
    """Adaptive affinity propagation (Wang et al. 2007) on points, scikit-learn style.

    See the module docstring for the method and the choices made.

    Parameters
    ----------
    damping : float, default 0.5
        Initial damping of the messages, in [0.5, 1).
    max_damping : float, default 0.85
        Damping is never raised above this, in [damping, 1).
    damping_step : float, default 0.05
        Damping increase on each detected oscillation, in (0, 0.5].
    convergence_iter : int, default 50
        Iterations without a change of the exemplar set for a solution to count as stable.
    max_iter : int, default 5000
        Cap on message-passing iterations for the whole scan.
    oscillation_window : int, default 40
        Iterations of K looked at to detect an oscillation, >= 4.
    min_cluster_size : int, default 3
        Clusters with fewer members are merged into the nearest remaining exemplar.
    preference : float or None, default None
        Starting preference; ``None`` means ``median(s) / 2`` over all pairs i != k (the mean
        if that median is 0, i.e. more than half the pairs coincide).
    random_state : int or None, default 0
        Seed of the tiny noise added to the similarities to break ties (and of the pair sample
        for the median when N > 2000).
    step_delay : int, default 10
        Minimum iterations between two preference steps.
    max_candidates : int or None, default 500
        At most this many points may be exemplars (chosen by farthest-point sampling);
        ``None`` lets every point be one (exact AP, N x N arrays).
    n_jobs : int or None, default None
        Threads for the message updates (``None`` or -1: the CPU count, at most 4). The result
        does not depend on it.
    dtype : {numpy.float32, numpy.float64}, default numpy.float32
        Precision of the N x M message arrays. float32 halves memory and time; labels,
        refinement and scores are always computed in float64 from ``Y``.

    Attributes
    ----------
    labels_ : (N,) int
        Cluster of each point, clusters numbered in the order of ``cluster_centers_indices_``.
    cluster_centers_indices_ : (K,) int
        Exemplar of each cluster (the member nearest the cluster mean), ascending.
    cluster_centers_ : (K, d) float
        ``Y[cluster_centers_indices_]``.
    n_clusters_ : int
        K.
    silhouette_ : float
        Mean Silhouette of ``labels_`` (0.0 for a single cluster).
    alternatives_ : list of dict
        One entry per cluster count found, best Silhouette first (the first is the chosen
        solution): ``{"n_sets": int, "silhouette": float, "labels": list[int],
        "preference": float or None, "n_exemplars": int, "n_merged": int}``, where
        ``n_exemplars`` is the exemplar count of the raw AP solution and ``n_merged`` the
        number of points that ended up in another cluster because theirs was too small.
    converged_ : bool
        True when ``labels_`` come from a stable message-passing state (always for the trivial
        inputs below). False only when no stable state was reached before ``max_iter``: a
        ``ConvergenceWarning`` is then issued and the last exemplar set is used.
    scan_complete_ : bool
        True when the preference scan reached K <= 2 (or there was nothing to scan).
    n_iter_ : int
        Message-passing iterations done.
    preference_ : float or None
        Starting preference used (None when no message passing was needed).
    damping_ : float
        Damping at the end of the scan.
    candidates_ : (M,) int
        Points that were allowed to be exemplars.

    Notes
    -----
    Memory: four N x M arrays of ``dtype`` (S, R, A, scratch), M = min(N, max_candidates);
    scoring works blockwise. Inputs with fewer than ``max(2 * min_cluster_size, 3)`` points,
    or whose points all coincide, give one cluster without message passing.
    """

    def __init__(
        self,
        damping: float = 0.5,
        max_damping: float = 0.85,
        damping_step: float = 0.05,
        convergence_iter: int = 50,
        max_iter: int = 5000,
        oscillation_window: int = 40,
        min_cluster_size: int = 3,
        preference: float | None = None,
        random_state: int | None = 0,
        step_delay: int = 10,
        max_candidates: int | None = 500,
        n_jobs: int | None = None,
        dtype=np.float32,
    ):
        self.damping = damping
        self.max_damping = max_damping
        self.damping_step = damping_step
        self.convergence_iter = convergence_iter
        self.max_iter = max_iter
        self.oscillation_window = oscillation_window
        self.min_cluster_size = min_cluster_size
        self.preference = preference
        self.random_state = random_state
        self.step_delay = step_delay
        self.max_candidates = max_candidates
        self.n_jobs = n_jobs
        self.dtype = dtype

    # ------------------------------------------------------------------ validation
    def _validated(self) -> dict:
        p = {}
        p["damping"] = _check_float("damping", self.damping, 0.5, 1.0, hi_open=True)
        p["max_damping"] = _check_float("max_damping", self.max_damping, 0.5, 1.0, hi_open=True)
        if p["max_damping"] < p["damping"]:
            raise ValueError(
                f"max_damping must be >= damping ({p['damping']}), got {self.max_damping!r}"
            )
        p["damping_step"] = _check_float("damping_step", self.damping_step, 0.0, 0.5, lo_open=True)
        p["convergence_iter"] = _check_int("convergence_iter", self.convergence_iter, 1)
        p["max_iter"] = _check_int("max_iter", self.max_iter, 1)
        p["oscillation_window"] = _check_int("oscillation_window", self.oscillation_window, 4)
        p["min_cluster_size"] = _check_int("min_cluster_size", self.min_cluster_size, 1)
        p["step_delay"] = _check_int("step_delay", self.step_delay, 1)
        if self.preference is None:
            p["preference"] = None
        else:
            p["preference"] = _check_float("preference", self.preference, -np.inf, np.inf)
        if self.random_state is not None:
            _check_int("random_state", self.random_state, 0)
        if self.max_candidates is None:
            p["max_candidates"] = None
        else:
            p["max_candidates"] = _check_int("max_candidates", self.max_candidates, 2)
        if self.n_jobs is None or (self.n_jobs == -1 and not isinstance(self.n_jobs, bool)):
            p["n_jobs"] = min(os.cpu_count() or 1, _N_CHUNKS)
        else:
            p["n_jobs"] = _check_int("n_jobs", self.n_jobs, 1)
        try:
            dtype = np.dtype(self.dtype)
        except TypeError as exc:
            raise ValueError(f"dtype must be float64 or float32, got {self.dtype!r}") from exc
        if dtype not in (np.dtype(np.float64), np.dtype(np.float32)):
            raise ValueError(f"dtype must be float64 or float32, got {self.dtype!r}")
        p["dtype"] = dtype
        return p

    # ------------------------------------------------------------------ fit
    def fit(self, Y, y=None):
        """Cluster the points ``Y``.

        Parameters
        ----------
        Y : (N, d) float
            Points (for the pipeline: the LLE embedding of the sections).
        y : None
            Ignored (scikit-learn API).

        Returns
        -------
        self : AdaptiveAffinityPropagation

        Raises
        ------
        ValueError
            For a non-2-D, empty or non-finite ``Y`` or a parameter out of range.
        """
        prm = self._validated()
        pts = _check_Y(Y)
        n = pts.shape[0]
        self.n_features_in_ = pts.shape[1]
        self.preference_ = None
        self.damping_ = prm["damping"]
        self.scan_complete_ = True
        self.n_iter_ = 0
        self.candidates_ = np.arange(n)
        min_size = prm["min_cluster_size"]
        spread = float(np.max(np.ptp(pts, axis=0)))
        if n < max(2 * min_size, 3) or spread <= 1e-12 * max(1.0, float(np.abs(pts).max())):
            self._set_single(pts)
            return self

        dtype = prm["dtype"]
        work = pts - pts.mean(axis=0)  # centred: distances via dot products lose less
        p_median = _median_similarity(work, self.random_state)
        if p_median >= 0.0:  # more than half of the pairs coincide
            total = sum(
                float(_sq_dist_rows(work, lo, min(n, lo + 256), np.arange(n)).sum())
                for lo in range(0, n, 256)
            )
            p_median = -total / (n * (n - 1))
        p = 0.5 * p_median if prm["preference"] is None else prm["preference"]
        self.preference_ = float(p)

        m = n if prm["max_candidates"] is None else min(n, prm["max_candidates"])
        cand = np.arange(n) if m == n else _farthest_points(work, m)
        self.candidates_ = cand
        s = _neg_sq_distances(work, cand, np.empty((n, m), dtype=dtype))
        rng = np.random.RandomState(self.random_state)
        eps, tiny = float(np.finfo(dtype).eps), float(np.finfo(dtype).tiny)
        # As scikit-learn: noise of relative size eps (plus a tiny absolute floor) breaks ties.
        rows = max(1, (1 << 18) // m)
        for lo in range(0, n, rows):
            blk = s[lo : lo + rows]
            noise = rng.standard_normal(blk.shape).astype(dtype, copy=False)
            noise *= eps * blk + 100.0 * tiny
            blk += noise
        diag_noise = rng.standard_normal(m)

        msgs = _Messages(s, cand, prm["n_jobs"], diag_noise)
        try:
            found, n_iter, complete, last_e, damping = self._scan(msgs, p, p_median, prm)
        finally:
            msgs.close()
        self.n_iter_ = n_iter
        self.scan_complete_ = complete
        self.damping_ = damping
        msgs = s = None  # release the message arrays before scoring

        converged = bool(found)
        if not found:
            warnings.warn(
                f"adaptive affinity propagation reached no stable state in {n_iter} "
                "iterations; using the last exemplar set",
                ConvergenceWarning,
                stacklevel=2,
            )
            if last_e is not None and last_e.any():
                found = [(cand[np.flatnonzero(last_e)], float(p))]

        entries, seen = [], set()
        for exemplars, pref in found:
            res = _partition(work, exemplars, min_size)
            if res is None:
                continue
            labels, centers, n_merged = res
            key = labels.astype(np.int32).tobytes()
            if key in seen:
                continue
            seen.add(key)
            entries.append(
                {
                    "n_sets": int(centers.size),
                    "labels": labels,
                    "centers": centers,
                    "preference": float(pref),
                    "n_exemplars": len(exemplars),
                    "n_merged": n_merged,
                }
            )
        scores = _silhouette_scores(work, [e["labels"] for e in entries])
        for entry, sil in zip(entries, scores, strict=True):
            entry["silhouette"] = sil
        best_by_k: dict[int, dict] = {}
        for entry in entries:
            old = best_by_k.get(entry["n_sets"])
            if old is None or entry["silhouette"] > old["silhouette"]:
                best_by_k[entry["n_sets"]] = entry
        if not best_by_k:
            self._set_single(pts, converged=converged)
            return self
        ranked = sorted(best_by_k.values(), key=lambda e: (-e["silhouette"], e["n_sets"]))
        best = ranked[0]
        self.labels_ = best["labels"]
        self.cluster_centers_indices_ = best["centers"]
        self.cluster_centers_ = pts[best["centers"]].copy()
        self.n_clusters_ = int(best["n_sets"])
        self.silhouette_ = float(best["silhouette"])
        self.alternatives_ = [
            {
                "n_sets": e["n_sets"],
                "silhouette": float(e["silhouette"]),
                "labels": [int(v) for v in e["labels"]],
                "preference": e["preference"],
                "n_exemplars": e["n_exemplars"],
                "n_merged": e["n_merged"],
            }
            for e in ranked
        ]
        self.converged_ = converged
        return self

    def _set_single(self, y: np.ndarray, converged: bool = True) -> None:
        n = y.shape[0]
        center = int(np.argmin(((y - y.mean(axis=0)) ** 2).sum(axis=1)))
        self.labels_ = np.zeros(n, dtype=np.intp)
        self.cluster_centers_indices_ = np.array([center], dtype=np.intp)
        self.cluster_centers_ = y[self.cluster_centers_indices_].copy()
        self.n_clusters_ = 1
        self.silhouette_ = 0.0
        pref = None if self.preference_ is None else float(self.preference_)
        self.alternatives_ = [
            {
                "n_sets": 1,
                "silhouette": 0.0,
                "labels": [0] * n,
                "preference": pref,
                "n_exemplars": 1,
                "n_merged": 0,
            }
        ]
        self.converged_ = converged

    # ------------------------------------------------------------------ the scan
    def _scan(self, msgs: _Messages, p: float, p_median: float, prm: dict):
        """The preference scan.

        Returns
        -------
        found : list of ((K,) int exemplar indices, preference)
        n_iter : int
        complete : bool
        last_mask : (M,) bool or None
        damping : float
        """
        conv_iter = prm["convergence_iter"]
        window = prm["oscillation_window"]
        delay = prm["step_delay"]
        damping = prm["damping"]
        patience = 4 * conv_iter + window
        base = abs(0.01 * p_median)
        msgs.set_preference(p)
        found: list[tuple[np.ndarray, float]] = []
        recorded: set[bytes] = set()
        recorded_k: set[int] = set()
        ks = np.zeros(window, dtype=np.intp)  # ring buffer of K since the last event
        e_prev = None
        stable = 0
        since_step = delay
        since_event = 0
        mult = 1.0
        last_k = -1
        complete = False
        it = 0
        for it in range(1, prm["max_iter"] + 1):
            e = msgs.iterate(damping)
            k = int(np.count_nonzero(e))
            if e_prev is not None and np.array_equal(e, e_prev):
                stable += 1
            else:
                stable = 0
                e_prev = e
            since_step += 1
            ks[since_event % window] = k
            since_event += 1
            # A K already recorded is only passed through: it needs ``step_delay`` stable
            # iterations before the next step, not ``convergence_iter``.
            needed = delay if k in recorded_k else conv_iter
            if stable >= needed and k > 0 and since_step >= delay:
                cols = np.flatnonzero(e)
                key = e.tobytes()
                if stable >= conv_iter and key not in recorded:
                    recorded.add(key)
                    recorded_k.add(k)
                    found.append((msgs.self_rows[cols], float(p)))
                    logger.debug("AAP: stable K=%d at p=%.6g, iteration %d", k, p, it)
                if k <= 2:
                    complete = True
                    break
                mult = min(2.0 * mult, 2.0**20) if k == last_k else 1.0
                last_k = k
                wang = base * mult / (0.1 * np.sqrt(k + 50.0))
                p -= _step(msgs.S, msgs.self_rows, cols, p, wang)
                msgs.set_preference(p)
                since_step = 0
                since_event = 0
                continue
            if k == 0 and stable >= conv_iter:
                break  # no exemplar at all, stably: lowering p cannot bring one back
            if since_event >= window // 2 and stable < conv_iter:
                count = min(since_event, window)
                recent = np.roll(ks, -(since_event % window))[window - count :]
                d = np.diff(recent)
                ups, downs = int(np.count_nonzero(d > 0)), int(np.count_nonzero(d < 0))
                oscillating = min(ups, downs) >= max(2, window // 8)
                if oscillating or since_event >= patience:
                    if damping < prm["max_damping"]:
                        damping = min(prm["max_damping"], damping + prm["damping_step"])
                        logger.debug("AAP: damping -> %.2f at iteration %d", damping, it)
                    else:
                        p -= base / (0.1 * np.sqrt(k + 50.0))
                        msgs.set_preference(p)
                        logger.debug("AAP: escape step, p -> %.6g at iteration %d", p, it)
                    since_event = 0
                    mult = 1.0
        return found, it, complete, e_prev, damping


def _step(s: np.ndarray, self_rows: np.ndarray, cols: np.ndarray, p: float, min_step: float):
    """How much to lower the preference after a stable state with exemplar columns ``cols``.

    The AP objective is ``sum_i s(i, c_i) + p K``. Dropping exemplar k sends its members to
    their second-best exemplar and k itself to its nearest other exemplar, which pays off once
    ``-p`` exceeds ``L_k = sum_members (best - second) + |s(k, nearest other)|``. The step
    aims ``_MARGIN`` past the ``j``-th smallest ``L_k`` (``j = 1`` up to ``_FINE_K``
    clusters, ``floor(K * _SKIP_FRACTION) + 1`` above), is at least ``min_step`` and at most
    ``(_MAX_RATIO - 1) |p|``. The thresholds are estimates (AP also moves exemplars), which
    is why K is checked again after each step.

    Parameters
    ----------
    s : (N, M) float
        Similarities to the candidates (preference at the self entries).
    self_rows : (M,) int
        Point index of each candidate column.
    cols : (K,) int
        Exemplar columns of the stable state.
    p : float
        Current preference.
    min_step : float
        Smallest step, > 0.

    Returns
    -------
    float
        The amount (> 0) to subtract from ``p``.
    """
    k = cols.size
    lo = min_step
    hi = max(lo, (_MAX_RATIO - 1.0) * abs(p))
    if k < 2:
        return lo
    sub = s[:, cols].astype(np.float64)
    ex_rows = self_rows[cols]
    sub[ex_rows, np.arange(k)] = -np.inf  # an exemplar's own column is not a choice
    top2 = np.argpartition(sub, k - 2, axis=1)[:, k - 2 :]
    rows = np.arange(sub.shape[0])
    v0, v1 = sub[rows, top2[:, 0]], sub[rows, top2[:, 1]]
    first = np.where(v1 >= v0, top2[:, 1], top2[:, 0])
    best, second = np.maximum(v0, v1), np.minimum(v0, v1)
    gain = best - second
    first[ex_rows] = np.arange(k)
    gain[ex_rows] = 0.0
    loss = np.bincount(first, weights=gain, minlength=k)
    loss -= best[ex_rows]  # the exemplar itself joins its nearest other exemplar
    j = 0 if k <= _FINE_K else min(k - 1, int(k * _SKIP_FRACTION))
    target = float(np.partition(loss, j)[j]) * (1.0 + _MARGIN)
    return float(np.clip(target + p, lo, hi))
