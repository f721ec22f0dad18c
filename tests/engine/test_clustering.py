"""Tests of freecad_pcs.engine.clustering (adaptive affinity propagation)."""

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial import cKDTree
from sklearn.base import clone
from sklearn.cluster import AffinityPropagation
from sklearn.datasets import make_blobs
from sklearn.exceptions import ConvergenceWarning
from sklearn.metrics import adjusted_rand_score, silhouette_score

from freecad_pcs.engine import clustering
from freecad_pcs.engine.clustering import AdaptiveAffinityPropagation, mean_silhouette
from freecad_pcs.engine.embedding import lle_from_vectors


def blobs(n_centers, n=240, seed=0):
    return make_blobs(
        n_samples=n, centers=n_centers, cluster_std=0.6, center_box=(-25, 25), random_state=seed
    )


def plain_ap_converges(x, preference, damping=0.5, max_iter=2000, convergence_iter=50):
    """Frey & Dueck's AP at fixed damping and preference, without noise: iterations or None."""
    n = len(x)
    s = -((x[:, None] - x[None]) ** 2).sum(-1)
    s[np.diag_indices(n)] = preference
    r = np.zeros((n, n))
    a = np.zeros((n, n))
    rows = np.arange(n)
    prev, stable = None, 0
    for it in range(max_iter):
        a_s = a + s
        best = a_s.argmax(axis=1)
        first = a_s[rows, best]
        a_s[rows, best] = -np.inf
        second = a_s.max(axis=1)
        r_new = s - first[:, None]
        r_new[rows, best] = s[rows, best] - second
        r = damping * r + (1 - damping) * r_new
        rp = np.maximum(r, 0)
        rp[rows, rows] = r[rows, rows]
        a_new = rp.sum(axis=0)[None, :] - rp
        diag = a_new[rows, rows].copy()
        a_new = np.minimum(a_new, 0)
        a_new[rows, rows] = diag
        a = damping * a + (1 - damping) * a_new
        e = (np.diag(a) + np.diag(r)) > 0
        if prev is not None and np.array_equal(e, prev):
            stable += 1
            if stable >= convergence_iter:
                return it + 1
        else:
            prev, stable = e, 0
    return None


def noisy_line(n=100):
    # Sections along one straight sweep: a dense chain of points. Plain AP at the median
    # preference oscillates on it forever.
    rng = np.random.RandomState(0)
    x = np.c_[np.linspace(0.0, 10.0, n), 0.1 * rng.randn(n)]
    s = -((x[:, None] - x[None]) ** 2).sum(-1)
    return x, float(np.median(s[~np.eye(n, dtype=bool)]))


# ------------------------------------------------------------------ clustering quality
@pytest.mark.parametrize("n_centers", [3, 4, 6])
def test_finds_the_blobs(n_centers):
    # Regression guard for Eq. 16: with the positive distance fed to AP as a similarity the
    # clusters would be mixed, and this fails.
    x, truth = blobs(n_centers, seed=n_centers)
    model = AdaptiveAffinityPropagation().fit(x)
    assert model.n_clusters_ == n_centers
    assert adjusted_rand_score(truth, model.labels_) > 0.95
    assert model.silhouette_ > 0.7
    assert model.silhouette_ == pytest.approx(silhouette_score(x, model.labels_), abs=1e-9)
    assert model.converged_ and model.scan_complete_
    assert model.labels_.shape == (len(x),)
    assert model.cluster_centers_indices_.shape == (n_centers,)
    assert_array_equal(model.labels_[model.cluster_centers_indices_], np.arange(n_centers))
    assert_allclose(model.cluster_centers_, x[model.cluster_centers_indices_])


def test_alternatives_hold_several_cluster_counts_best_first():
    x, _ = blobs(6, seed=6)
    model = AdaptiveAffinityPropagation().fit(x)
    alts = model.alternatives_
    counts = [a["n_sets"] for a in alts]
    assert len(set(counts)) == len(counts) >= 3
    sils = [a["silhouette"] for a in alts]
    assert sils == sorted(sils, reverse=True)
    assert alts[0]["n_sets"] == model.n_clusters_
    assert alts[0]["labels"] == model.labels_.tolist()
    for a in alts:
        assert set(a) >= {"n_sets", "silhouette", "labels", "preference"}
        assert all(isinstance(v, int) for v in a["labels"])
        assert len(set(a["labels"])) == a["n_sets"]
        assert a["silhouette"] == pytest.approx(silhouette_score(x, a["labels"]), abs=1e-9)


def test_oscillating_input_converges():
    x, p = noisy_line()
    # Plain AP at damping 0.5 and this preference never settles: neither a noise-free loop
    # nor scikit-learn's (with its tie-breaking noise).
    assert plain_ap_converges(x, p) is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        ap = AffinityPropagation(
            damping=0.5, preference=p, max_iter=2000, convergence_iter=50, random_state=0
        ).fit(x)
    assert ap.n_iter_ == 2000
    model = AdaptiveAffinityPropagation(preference=p, max_candidates=None).fit(x)
    assert model.converged_
    assert model.damping_ > 0.5  # the oscillation was detected and damped
    assert model.n_iter_ < model.max_iter
    # a stable solution was found at the very preference plain AP oscillates at
    assert any(a["preference"] == p for a in model.alternatives_)
    assert model.n_clusters_ >= 2


def test_lle_then_aap_separates_two_sweeps():
    rng = np.random.RandomState(1)
    t = np.arange(150) * 0.05
    a = np.c_[t, 0.01 * rng.rand(150), np.zeros(150), np.zeros(150)]
    b = np.c_[t[:90] + 100.0, 0.01 * rng.rand(90), np.zeros(90), np.zeros(90)]
    feats = np.vstack([a, b])
    _, nb = cKDTree(feats).query(feats, 11)
    nb = nb[:, 1:]
    emb = lle_from_vectors(nb, np.abs(feats[:, None] - feats[nb]))
    model = AdaptiveAffinityPropagation().fit(emb.Y)
    truth = np.r_[np.zeros(150), np.ones(90)]
    assert model.n_clusters_ == 2
    assert adjusted_rand_score(truth, model.labels_) == 1.0


def test_tiny_clusters_are_merged():
    x, _ = blobs(3, n=150, seed=3)
    x = np.vstack([x, [[60.0, 60.0], [60.2, 60.0], [60.4, 60.0]]])  # an isolated triple
    kept = AdaptiveAffinityPropagation(min_cluster_size=1).fit(x)
    assert kept.n_clusters_ == 4  # AP itself gives the triple its own exemplar
    model = AdaptiveAffinityPropagation(min_cluster_size=4).fit(x)
    assert np.bincount(model.labels_).min() >= 4
    assert model.n_clusters_ == 3
    assert model.alternatives_[0]["n_exemplars"] == 4
    assert model.alternatives_[0]["n_merged"] == 3
    for a in model.alternatives_:
        assert np.bincount(a["labels"]).min() >= 4


def test_candidates_agree_with_exact_ap():
    x, _ = blobs(5, n=500, seed=11)
    exact = AdaptiveAffinityPropagation(max_candidates=None).fit(x)
    few = AdaptiveAffinityPropagation(max_candidates=80).fit(x)
    assert few.candidates_.shape == (80,)
    assert exact.candidates_.shape == (500,)
    assert few.n_clusters_ == exact.n_clusters_ == 5
    assert adjusted_rand_score(exact.labels_, few.labels_) > 0.99


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_both_precisions_find_the_blobs(dtype):
    x, truth = blobs(4, seed=4)
    model = AdaptiveAffinityPropagation(dtype=dtype).fit(x)
    assert model.n_clusters_ == 4
    assert adjusted_rand_score(truth, model.labels_) > 0.95


# ------------------------------------------------------------------ determinism
def test_same_random_state_same_result():
    x, _ = blobs(6, n=300, seed=7)
    first = AdaptiveAffinityPropagation(random_state=3).fit(x)
    second = AdaptiveAffinityPropagation(random_state=3).fit(x)
    assert_array_equal(first.labels_, second.labels_)
    assert first.alternatives_ == second.alternatives_
    assert first.n_iter_ == second.n_iter_


def test_thread_count_does_not_change_the_result(monkeypatch):
    monkeypatch.setattr(clustering, "_THREAD_MIN_ELEMENTS", 1)  # split even small inputs
    x, _ = blobs(4, n=200, seed=8)
    one = AdaptiveAffinityPropagation(n_jobs=1).fit(x)
    two = AdaptiveAffinityPropagation(n_jobs=2).fit(x)
    assert_array_equal(one.labels_, two.labels_)
    assert one.alternatives_ == two.alternatives_
    assert one.n_iter_ == two.n_iter_


# ------------------------------------------------------------------ small and odd inputs
@pytest.mark.parametrize(
    "x",
    [
        np.array([[1.0, 2.0]]),
        np.array([[0.0, 0.0], [1.0, 1.0]]),
        np.arange(10.0).reshape(5, 2),
        np.ones((20, 3)),
    ],
    ids=["one", "two", "five", "identical"],
)
def test_trivial_inputs_give_one_cluster(x):
    model = AdaptiveAffinityPropagation().fit(x)
    assert_array_equal(model.labels_, np.zeros(len(x), dtype=int))
    assert model.n_clusters_ == 1
    assert model.cluster_centers_indices_.shape == (1,)
    assert model.silhouette_ == 0.0
    assert model.converged_
    assert model.alternatives_[0]["n_sets"] == 1
    assert model.alternatives_[0]["labels"] == [0] * len(x)


def test_not_converged_is_reported():
    x, _ = blobs(3, seed=5)
    with pytest.warns(ConvergenceWarning):
        model = AdaptiveAffinityPropagation(max_iter=5).fit(x)
    assert not model.converged_
    assert not model.scan_complete_
    assert model.labels_.shape == (len(x),)


def test_scikit_learn_api():
    x, _ = blobs(3, seed=9)
    model = AdaptiveAffinityPropagation(damping=0.6, min_cluster_size=4)
    params = model.get_params()
    assert params["damping"] == 0.6 and params["min_cluster_size"] == 4
    copy = clone(model)
    assert copy.get_params() == params
    assert_array_equal(copy.fit_predict(x), model.fit(x).labels_)


def test_mean_silhouette_matches_scikit_learn():
    rng = np.random.RandomState(0)
    x = rng.randn(120, 3)
    labels = rng.randint(0, 4, 120)
    labels[7] = 9  # a singleton cluster scores 0
    assert mean_silhouette(x, labels) == pytest.approx(silhouette_score(x, labels), abs=1e-12)
    assert mean_silhouette(x, np.zeros(120, dtype=int)) == 0.0


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    "y, match",
    [
        (np.arange(5.0), "2-D"),
        (np.empty((0, 2)), "shape"),
        (np.array([[0.0, 1.0], [np.nan, 1.0], [2.0, 3.0]]), "finite"),
        (np.array([[0.0, np.inf]]), "finite"),
    ],
)
def test_bad_points_raise(y, match):
    with pytest.raises(ValueError, match=match):
        AdaptiveAffinityPropagation().fit(y)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"damping": 0.4}, "damping"),
        ({"damping": 1.0}, "damping"),
        ({"damping": 0.9, "max_damping": 0.85}, "max_damping"),
        ({"damping_step": 0.0}, "damping_step"),
        ({"convergence_iter": 0}, "convergence_iter"),
        ({"max_iter": 2.5}, "max_iter"),
        ({"oscillation_window": 2}, "oscillation_window"),
        ({"min_cluster_size": 0}, "min_cluster_size"),
        ({"preference": float("nan")}, "preference"),
        ({"preference": "median"}, "preference"),
        ({"max_candidates": 1}, "max_candidates"),
        ({"n_jobs": 0}, "n_jobs"),
        ({"dtype": np.int32}, "dtype"),
        ({"random_state": -1}, "random_state"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    x, _ = blobs(3, n=30)
    with pytest.raises(ValueError, match=match):
        AdaptiveAffinityPropagation(**kwargs).fit(x)


def test_mean_silhouette_bad_labels_raise():
    with pytest.raises(ValueError, match="labels"):
        mean_silhouette(np.zeros((4, 2)), np.zeros(3, dtype=int))
    with pytest.raises(ValueError, match="labels"):
        mean_silhouette(np.zeros((4, 2)), np.zeros(4))


def test_sampled_median_is_close_to_the_exact_one(monkeypatch):
    # Above N = 2000 the starting preference comes from a fixed sample of pairs.
    x = np.random.RandomState(12).randn(300, 4)
    exact = clustering._median_similarity(x, 0)
    d = -((x[:, None] - x[None]) ** 2).sum(-1)
    assert exact == pytest.approx(np.median(d[~np.eye(300, dtype=bool)]), rel=1e-12)
    monkeypatch.setattr(clustering, "_MEDIAN_PAIRS", 1000)
    monkeypatch.setattr(clustering, "_MEDIAN_SAMPLE", 50_000)
    sampled = clustering._median_similarity(x, 0)
    assert sampled == pytest.approx(exact, rel=0.03)
    assert sampled == clustering._median_similarity(x, 0)  # deterministic
