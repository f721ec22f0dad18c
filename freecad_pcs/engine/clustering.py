"""Adaptive affinity propagation (AAP) of the embedded sections into sweep components.

Section 6 of the seed paper clusters the LLE points with AAP (Wang et al. 2007,
arXiv:0805.1096), a scan over the preference of affinity propagation (Frey & Dueck 2007) that
records every stable solution and keeps the one with the best mean Silhouette; the others are
the alternative "design intents" a user may pick from.

Choices, and where they differ from a literal reading of the paper:

* Similarity ``s(i, k) = -|y_i - y_k|^2``. The paper's Eq. 16 writes the positive distance;
  AP maximises similarity, so fed literally it would prefer the *farthest* exemplar.
* Messages as in Frey & Dueck, with damping, vectorised over row blocks of the N x N arrays
  (S, R, A and one scratch array: 4 N^2 numbers), the blocks processed by a small thread pool
  (numpy releases the GIL). The block split depends on N only, so results do not depend on
  the number of threads.
* The scan, following Wang et al.: start at ``p = median(s) / 2``; when the exemplar set has
  not changed for ``convergence_iter`` iterations the solution is recorded and ``p`` is
  lowered by ``b * 0.01 * median(s) / (0.1 sqrt(K + 50))``, keeping the messages. Wang's ``b``
  grows by one per consecutive step; here it doubles while K does not change (reset when it
  does) and a step is capped at a quarter of ``|p|``. The preference needed to merge two
  large clusters grows with their size, so a linear ``b`` needs O(sqrt(N)) steps per K where
  this needs O(log N); a solution that is stable over a wide range of ``p`` is still hit.
  After a step the next one waits at least ``step_delay`` iterations.
* Oscillation: over the last ``oscillation_window`` iterations at fixed parameters, K going
  both up and down repeatedly, or no stable state for a long time, raises the damping by
  ``damping_step`` up to ``max_damping``; at the cap an extra preference step is taken instead.
  The scan stops once a solution with K <= 2 is recorded, or at ``max_iter``.
* Scoring: clusters with fewer than ``min_cluster_size`` members are dissolved and their
  members given to the nearest remaining exemplar (rather than discarding the whole solution,
  which would throw away a good partition because of one stray section); then the mean
  Silhouette (as ``sklearn.metrics.silhouette_score``, Euclidean, on Y) ranks the solutions.
  One solution per cluster count is kept, the best-scoring one.
"""

from __future__ import annotations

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

_CHUNK_MIN_ROWS = 256
_N_CHUNKS = 4
_MIN_RATIO = 1.5  # a preference step lowers p by at least this factor (beyond Wang's step)
_MAX_RATIO = 4.0  # ... and at most by this factor
_MARGIN = 0.02  # aim this much past the predicted next change of K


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


def _neg_sq_distances(y: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Minus the squared Euclidean distances, written into ``out`` (N, N) block by block.

    The diagonal is exactly 0 and every entry is <= 0. Computed in float64 whatever the dtype
    of ``out``; only a block of rows is held in float64 at a time.
    """
    n = y.shape[0]
    sq = np.einsum("ij,ij->i", y, y)
    step = max(1, (1 << 20) // max(n, 1))
    for lo in range(0, n, step):
        hi = min(n, lo + step)
        block = y[lo:hi] @ y.T
        block *= 2.0
        block -= sq[lo:hi, None]
        block -= sq[None, :]
        np.minimum(block, 0.0, out=block)
        block[np.arange(hi - lo), np.arange(lo, hi)] = 0.0
        out[lo:hi] = block
    return out


def _silhouettes(dist: np.ndarray, labels: np.ndarray) -> float:
    """Mean Silhouette of ``labels`` given the (N, N) distance matrix ``dist``.

    Same definition as ``sklearn.metrics.silhouette_score``: ``a`` is the mean distance to the
    other members of the own cluster, ``b`` the smallest mean distance to another cluster,
    ``s = (b - a) / max(a, b)`` and ``s = 0`` for members of singleton clusters. Returns 0.0
    when there is a single cluster.
    """
    n = labels.size
    k = int(labels.max()) + 1
    if k < 2:
        return 0.0
    onehot = np.zeros((n, k), dtype=dist.dtype)
    onehot[np.arange(n), labels] = 1.0
    sums = dist @ onehot  # (N, K): sum of distances from each point to each cluster
    counts = onehot.sum(axis=0)
    own = counts[labels]
    a = sums[np.arange(n), labels] / np.maximum(own - 1.0, 1.0)
    mean_other = sums / counts[None, :]
    mean_other[np.arange(n), labels] = np.inf
    b = mean_other.min(axis=1)
    denom = np.maximum(a, b)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(denom > 0, (b - a) / denom, 0.0)
    s[own <= 1] = 0.0
    return float(np.mean(s))


def mean_silhouette(Y, labels) -> float:
    """Mean Silhouette of a labelling, 0.0 for a single cluster.

    Parameters
    ----------
    Y : (N, d) float
        Points.
    labels : (N,) int
        Cluster of each point, numbered 0..K-1.

    Returns
    -------
    float
        The value ``sklearn.metrics.silhouette_score(Y, labels)`` would give for
        ``2 <= K <= N - 1``; 0.0 for ``K == 1`` or ``K == N``.
    """
    y = _check_Y(Y)
    lab = np.asarray(labels)
    if lab.shape != (y.shape[0],) or not np.issubdtype(lab.dtype, np.integer):
        raise ValueError(f"labels must be (N,) int with N = {y.shape[0]}, got {lab.shape}")
    _, lab = np.unique(lab, return_inverse=True)
    dist = _neg_sq_distances(y, np.empty((y.shape[0], y.shape[0])))
    np.negative(dist, out=dist)
    np.sqrt(dist, out=dist)
    return _silhouettes(dist, lab.reshape(-1))


class _Messages:
    """Affinity propagation messages over row blocks of S, R, A (and a scratch array T).

    One call of :meth:`iterate` completes the availability update of the previous iteration
    and does the responsibility update of the new one, block by block, so each block's rows
    are touched once per iteration; the column sums of ``max(R, 0)`` that the next
    availability update needs are accumulated on the way.
    """

    def __init__(self, s: np.ndarray, n_jobs: int):
        n = s.shape[0]
        self.n = n
        self.S = s
        self.R = np.zeros_like(s)
        self.A = np.zeros_like(s)
        self.T = np.zeros_like(s)  # holds max(R, 0) (diagonal R) between iterations
        self.colsum = np.zeros(n, dtype=s.dtype)
        n_chunks = 1 if n < 2 * _CHUNK_MIN_ROWS else _N_CHUNKS
        bounds = np.linspace(0, n, n_chunks + 1).astype(int)
        self.chunks = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]
        self._local = [np.arange(hi - lo) for lo, hi in self.chunks]
        self._diag = [np.arange(lo, hi) for lo, hi in self.chunks]
        workers = max(1, min(n_jobs, len(self.chunks)))
        self.pool = ThreadPoolExecutor(workers) if workers > 1 else None
        self.prev_damping = 0.5

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)
            self.pool = None

    def set_preference(self, p: float) -> None:
        self.S.flat[:: self.n + 1] = p

    def _block(self, c: int, damping: float, prev_damping: float) -> np.ndarray:
        lo, hi = self.chunks[c]
        r, dg = self._local[c], self._diag[c]
        sb, rb, ab, tb = self.S[lo:hi], self.R[lo:hi], self.A[lo:hi], self.T[lo:hi]
        # Availabilities of the previous iteration: tb holds max(R, 0) with R's diagonal.
        np.subtract(self.colsum, tb, out=tb)
        da = tb[r, dg].copy()
        np.minimum(tb, 0.0, out=tb)
        tb[r, dg] = da
        tb *= 1.0 - prev_damping
        ab *= prev_damping
        ab += tb
        # Responsibilities.
        np.add(ab, sb, out=tb)
        best = np.argmax(tb, axis=1)
        first = tb[r, best].copy()
        tb[r, best] = -np.inf
        second = np.max(tb, axis=1)
        np.subtract(sb, first[:, None], out=tb)
        tb[r, best] = sb[r, best] - second
        tb *= 1.0 - damping
        rb *= damping
        rb += tb
        # Column sums for the next availability update.
        np.maximum(rb, 0.0, out=tb)
        tb[r, dg] = rb[r, dg]
        return tb.sum(axis=0)

    def iterate(self, damping: float) -> np.ndarray:
        """One AP iteration; returns the exemplar mask ``diag(A + R) > 0``, shape (N,)."""
        prev = self.prev_damping
        if self.pool is None:
            parts = [self._block(c, damping, prev) for c in range(len(self.chunks))]
        else:
            futures = [
                self.pool.submit(self._block, c, damping, prev) for c in range(len(self.chunks))
            ]
            parts = [f.result() for f in futures]
        colsum = parts[0]
        for part in parts[1:]:
            colsum += part
        self.colsum = colsum
        self.prev_damping = damping
        diag_r = self.R.diagonal()
        # diag(A) of this iteration, without touching the full matrix: a(k,k) = colsum - r(k,k)
        diag_a = damping * self.A.diagonal() + (1.0 - damping) * (colsum - diag_r)
        return (diag_a + diag_r) > 0


def _off_diagonal_median(s: np.ndarray) -> float:
    """Median of the off-diagonal entries of a square array (a strided view, one copy)."""
    n = s.shape[0]
    off = s.reshape(-1)[1:].reshape(n - 1, n + 1)[:, :-1]
    return float(np.median(off))


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_float(name: str, value, lo: float, hi: float, lo_open=False, hi_open=False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    ok = np.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must be in {lb}{lo}, {hi}{rb}, got {value!r}")
    return v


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
        Damping increase on each detected oscillation, > 0.
    convergence_iter : int, default 50
        Iterations without a change of the exemplar set for a solution to count as stable.
    max_iter : int, default 5000
        Cap on message-passing iterations for the whole scan.
    oscillation_window : int, default 40
        Iterations of K looked at to detect an oscillation.
    min_cluster_size : int, default 3
        Clusters with fewer members are merged into the nearest remaining exemplar.
    preference : float or None, default None
        Starting preference; ``None`` means ``median(s) / 2`` over the off-diagonal
        similarities (the mean if that median is 0, i.e. more than half the pairs coincide).
    random_state : int or None, default 0
        Seed of the tiny noise added to the similarities to break ties.
    step_delay : int, default 10
        Minimum iterations between two preference steps.
    n_jobs : int or None, default None
        Threads for the message updates (``None`` or -1: all CPUs, at most 4). The result
        does not depend on it.
    dtype : {numpy.float64, numpy.float32}, default numpy.float64
        Precision of the N x N arrays. float32 halves memory and is about twice as fast.

    Attributes
    ----------
    labels_ : (N,) int
        Cluster of each point, numbered in the order of ``cluster_centers_indices_``.
    cluster_centers_indices_ : (K,) int
        Exemplar of each cluster, ascending.
    cluster_centers_ : (K, d) float
        ``Y[cluster_centers_indices_]``.
    n_clusters_ : int
        K.
    silhouette_ : float
        Mean Silhouette of ``labels_`` (0.0 for a single cluster).
    alternatives_ : list of dict
        One entry per cluster count found, best Silhouette first (the first is the chosen
        solution): ``{"n_sets": int, "silhouette": float, "labels": list[int],
        "preference": float, "n_exemplars": int, "n_merged": int}``, where ``n_exemplars`` is
        the exemplar count of the raw AP solution and ``n_merged`` the number of points moved
        out of too small clusters.
    converged_ : bool
        True when ``labels_`` come from a stable message-passing state (always for the trivial
        inputs below). False only when no stable state was reached before ``max_iter``; then
        a ``ConvergenceWarning`` is issued and the last exemplar set is used.
    scan_complete_ : bool
        True when the preference scan reached K <= 2 (or had nothing to scan).
    n_iter_ : int
        Message-passing iterations done.
    preference_ : float
        Starting preference used.
    damping_ : float
        Damping at the end of the scan.

    Notes
    -----
    Memory: four N x N arrays of ``dtype`` (S, R, A, scratch), plus the scoring pass that
    reuses them. Inputs with fewer than ``max(2 * min_cluster_size, 3)`` points, or whose
    points all coincide, give one cluster without message passing.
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
        n_jobs: int | None = None,
        dtype=np.float64,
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
        p["damping_step"] = _check_float(
            "damping_step", self.damping_step, 0.0, 0.5, lo_open=True
        )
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
        if self.n_jobs is None or self.n_jobs == -1:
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

    # ------------------------------------------------------------------ results
    def _set_single(self, y: np.ndarray, n_iter: int = 0, converged: bool = True) -> None:
        n = y.shape[0]
        center = int(np.argmin(((y - y.mean(axis=0)) ** 2).sum(axis=1)))
        self.labels_ = np.zeros(n, dtype=np.intp)
        self.cluster_centers_indices_ = np.array([center], dtype=np.intp)
        self.cluster_centers_ = y[self.cluster_centers_indices_].copy()
        self.n_clusters_ = 1
        self.silhouette_ = 0.0
        self.alternatives_ = [
            {
                "n_sets": 1,
                "silhouette": 0.0,
                "labels": [0] * n,
                "preference": float("nan") if self.preference_ is None else self.preference_,
                "n_exemplars": 1,
                "n_merged": 0,
            }
        ]
        self.converged_ = converged
        self.n_iter_ = n_iter

    def _labels_for(
        self, s: np.ndarray, exemplars: np.ndarray, min_size: int
    ) -> tuple[np.ndarray, np.ndarray, int] | None:
        """Labels for an exemplar set: assign, refine exemplars, merge tiny clusters."""
        n = s.shape[0]
        ex = np.asarray(exemplars, dtype=np.intp)
        c = np.argmax(s[:, ex], axis=1)
        c[ex] = np.arange(ex.size)
        # Refine: each cluster's exemplar becomes the member most similar to the others.
        for k in range(ex.size):
            ii = np.flatnonzero(c == k)
            if ii.size > 1:
                ex[k] = ii[np.argmax(s[np.ix_(ii, ii)].sum(axis=0))]
        c = np.argmax(s[:, ex], axis=1)
        c[ex] = np.arange(ex.size)
        sizes = np.bincount(c, minlength=ex.size)
        big = np.flatnonzero(sizes >= min_size)
        if big.size < 2:
            return None
        n_merged = int(sizes[sizes < min_size].sum())
        ex = np.sort(ex[big])
        c = np.argmax(s[:, ex], axis=1)
        c[ex] = np.arange(ex.size)
        if n_merged:
            # A point moved out of a tiny cluster can make another cluster tiny only if it
            # was an exemplar; the exemplars themselves stay, so sizes here are >= 1.
            sizes = np.bincount(c, minlength=ex.size)
            if np.any(sizes < min_size):
                keep = np.flatnonzero(sizes >= min_size)
                if keep.size < 2:
                    return None
                ex = ex[keep]
                c = np.argmax(s[:, ex], axis=1)
                c[ex] = np.arange(ex.size)
        del n
        return c.astype(np.intp), ex, n_merged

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
            For a non-2-D or non-finite ``Y`` or a parameter out of range.
        """
        prm = self._validated()
        pts = _check_Y(Y)
        n = pts.shape[0]
        self.n_features_in_ = pts.shape[1]
        self.preference_ = prm["preference"]
        self.damping_ = prm["damping"]
        self.scan_complete_ = True
        min_size = prm["min_cluster_size"]
        spread = float(np.max(np.ptp(pts, axis=0)))
        if n < max(2 * min_size, 3) or spread <= 1e-12 * max(1.0, float(np.abs(pts).max())):
            self._set_single(pts)
            return self

        dtype = prm["dtype"]
        s = _neg_sq_distances(pts, np.empty((n, n), dtype=dtype))
        p_median = _off_diagonal_median(s)
        if p_median >= 0.0:
            p_median = float(s.sum(dtype=np.float64)) / (n * (n - 1))
        p = 0.5 * p_median if prm["preference"] is None else prm["preference"]
        self.preference_ = float(p)
        rng = np.random.RandomState(self.random_state)
        eps, tiny = np.finfo(dtype).eps, np.finfo(dtype).tiny
        rows = max(1, (1 << 18) // n)
        for lo in range(0, n, rows):
            blk = s[lo : lo + rows]
            noise = rng.standard_normal(blk.shape).astype(dtype, copy=False)
            blk += (eps * blk + 100.0 * tiny) * noise
        diag_noise = rng.standard_normal(n)

        msgs = _Messages(s, prm["n_jobs"])

        def set_p(value: float) -> None:
            msgs.set_preference(value * (1.0 + eps * diag_noise) + 100.0 * tiny * diag_noise)

        try:
            found, n_iter, complete, last_e = self._scan(msgs, p, p_median, prm, set_p)
        finally:
            msgs.close()
        self.n_iter_ = n_iter
        self.scan_complete_ = complete
        set_p(0.0)  # the preference does not enter the scoring; keep the diagonal neutral

        converged = bool(found)
        if not found:
            warnings.warn(
                f"adaptive affinity propagation reached no stable state in {n_iter} "
                "iterations; using the last exemplar set",
                ConvergenceWarning,
                stacklevel=2,
            )
            if last_e is not None and last_e.any():
                found = [(np.flatnonzero(last_e), float("nan"))]

        # Scoring: distances into the scratch array (R and A are no longer needed).
        msgs.R = msgs.A = None
        dist = msgs.T
        np.negative(_neg_sq_distances(pts, dist), out=dist)
        np.sqrt(dist, out=dist)
        best_by_k: dict[int, dict] = {}
        seen: set[bytes] = set()
        for exemplars, pref in found:
            res = self._labels_for(s, exemplars, min_size)
            if res is None:
                continue
            labels, ex, n_merged = res
            key = labels.astype(np.int32).tobytes()
            if key in seen:
                continue
            seen.add(key)
            sil = _silhouettes(dist, labels)
            entry = {
                "n_sets": int(ex.size),
                "silhouette": sil,
                "labels": labels,
                "centers": ex,
                "preference": float(pref),
                "n_exemplars": int(np.asarray(exemplars).size),
                "n_merged": n_merged,
            }
            old = best_by_k.get(entry["n_sets"])
            if old is None or sil > old["silhouette"]:
                best_by_k[entry["n_sets"]] = entry
        del dist, msgs
        if not best_by_k:
            self._set_single(pts, n_iter=n_iter, converged=converged)
            self.scan_complete_ = complete
            return self
        ranked = sorted(best_by_k.values(), key=lambda e: (-e["silhouette"], e["n_sets"]))
        best = ranked[0]
        self.labels_ = best["labels"]
        self.cluster_centers_indices_ = best["centers"].astype(np.intp)
        self.cluster_centers_ = pts[self.cluster_centers_indices_].copy()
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

    def _scan(self, msgs: _Messages, p: float, p_median: float, prm: dict, set_p):
        """The preference scan. Returns (solutions, iterations, complete, last mask)."""
        conv_iter = prm["convergence_iter"]
        window = prm["oscillation_window"]
        delay = prm["step_delay"]
        damping = prm["damping"]
        patience = 4 * conv_iter + window
        base = abs(0.01 * p_median)
        set_p(p)
        found: list[tuple[np.ndarray, float]] = []
        recorded: set[bytes] = set()
        ks = np.zeros(max(patience, window) + 1, dtype=np.intp)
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
            if since_event < ks.size:
                ks[since_event] = k
            since_event += 1
            if stable >= conv_iter and k > 0 and since_step >= delay:
                ex = np.flatnonzero(e)
                key = e.tobytes()
                if key not in recorded:
                    recorded.add(key)
                    found.append((ex, float(p)))
                    logger.debug("AAP: stable K=%d at p=%.6g, iteration %d", k, p, it)
                if k <= 2:
                    complete = True
                    break
                mult = min(2.0 * mult, 2.0**20) if k == last_k else 1.0
                last_k = k
                p -= self._step(msgs.S, ex, p, base * mult / (0.1 * np.sqrt(k + 50.0)))
                set_p(p)
                since_step = 0
                since_event = 0
                continue
            half = window // 2
            if since_event >= half and stable < conv_iter:
                recent = ks[max(0, min(since_event, ks.size) - window) : min(since_event, ks.size)]
                d = np.diff(recent)
                ups, downs = int(np.count_nonzero(d > 0)), int(np.count_nonzero(d < 0))
                oscillating = min(ups, downs) >= max(2, recent.size // 8)
                if oscillating or since_event >= patience:
                    if damping < prm["max_damping"]:
                        damping = min(prm["max_damping"], damping + prm["damping_step"])
                        logger.debug("AAP: damping -> %.2f at iteration %d", damping, it)
                    else:
                        p -= base / (0.1 * np.sqrt(k + 50.0))
                        set_p(p)
                        logger.debug("AAP: escape step, p -> %.6g at iteration %d", p, it)
                    since_event = 0
                    mult = 1.0
        self.damping_ = damping
        return found, it, complete, e_prev

    @staticmethod
    def _step(s: np.ndarray, ex: np.ndarray, p: float, min_step: float) -> float:
        """How much to lower the preference after a stable state with exemplars ``ex``.

        The AP objective is ``sum_i s(i, c_i) + p K``. Dropping exemplar k sends its members
        to their second-best exemplar, and k itself to its nearest other exemplar; that pays
        off once ``-p`` exceeds ``L_k = sum (best - second) + |s(k, nearest)|``. The step
        aims just past ``min_k L_k`` (the next K change), but is at least ``min_step``
        (Wang's step, doubled while K does not change) and at most ``_MAX_RATIO - 1`` times
        ``|p|``.
        """
        n = s.shape[0]
        scale = max(abs(p), min_step)
        lo = max(min_step, (_MIN_RATIO - 1.0) * scale)
        hi = max(lo, (_MAX_RATIO - 1.0) * scale)
        if ex.size < 2:
            return lo
        sub = s[:, ex].astype(np.float64)
        sub[ex, np.arange(ex.size)] = -np.inf  # an exemplar's own column is not a choice
        order = np.argsort(sub, axis=1)
        rows = np.arange(n)
        best = sub[rows, order[:, -1]]
        second = sub[rows, order[:, -2]]
        assigned = order[:, -1]
        assigned[ex] = np.arange(ex.size)
        gain = np.where(np.isin(rows, ex), 0.0, best - second)
        loss = np.bincount(assigned, weights=gain, minlength=ex.size)
        loss += -best[ex]  # the exemplar joins its nearest other exemplar
        target = float(loss.min()) * (1.0 + _MARGIN)
        return float(np.clip(target + p, lo, hi))
