"""Tests of freecad_pcs.engine.embedding (LLE from similarity vectors)."""

import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import subspace_angles
from scipy.optimize import nnls
from scipy.spatial import cKDTree
from scipy.stats import spearmanr

from freecad_pcs.engine.embedding import (
    EmbeddingResult,
    barycenter_weights,
    lle_from_vectors,
    weight_matrix,
)


def sections_from_features(features, k):
    """k-NN lists and similarity vectors of synthetic sections.

    Each section is described by 4 features (position along the sweep, orientation, scale,
    shape); the similarity vector of two sections is the component-wise absolute difference,
    non-negative and zero for identical sections, like V_ij = (T, R, S, D).
    """
    _, nb = cKDTree(features).query(features, k + 1)
    nb = nb[:, 1:]
    return nb, np.abs(features[:, None, :] - features[nb])


def chain_features(n, rng, noise=0.01, offset=0.0):
    t = np.arange(n) * 0.05
    return np.c_[t + offset, noise * rng.rand(n), 0.5 * noise * rng.rand(n), np.zeros(n)]


def backward_steps(y, tol):
    """Steps of y against its overall direction larger than tol."""
    dy = np.diff(y)
    return int(np.count_nonzero(dy * np.sign(y[-1] - y[0]) < -tol))


# ------------------------------------------------------------------ barycenter weights
@pytest.mark.parametrize("nonnegative", [False, True])
def test_weights_of_identical_sections_are_uniform(nonnegative):
    # All neighbours identical to the section: C = 0, the trace floor must keep it solvable.
    v = np.zeros((6, 5, 4))
    w = barycenter_weights(v, reg=1e-3, nonnegative=nonnegative)
    assert np.all(np.isfinite(w))
    assert_allclose(w.sum(axis=1), 1.0)
    assert_allclose(w, 0.2)


@pytest.mark.parametrize("nonnegative", [False, True])
def test_weights_sum_to_one_and_are_finite(nonnegative):
    rng = np.random.RandomState(0)
    v = np.abs(rng.randn(50, 10, 4)) * rng.rand(50, 1, 4)
    v[::7] = 0.0  # some sections identical to all their neighbours
    v[3, :, 1:] = 0.0  # rank-1 Gram matrix
    w = barycenter_weights(v, nonnegative=nonnegative)
    assert np.all(np.isfinite(w))
    assert_allclose(w.sum(axis=1), 1.0, rtol=1e-12)
    if nonnegative:
        assert w.min() >= 0.0


def test_weights_match_scikit_learn():
    # The regularisation must be scikit-learn's: reg * trace(C) on the diagonal.
    locally_linear = pytest.importorskip("sklearn.manifold._locally_linear")
    rng = np.random.RandomState(1)
    n, k, d = 30, 8, 4
    v = np.abs(rng.randn(n, k, d))
    x = np.zeros((n, d))
    pool = v.reshape(n * k, d)
    ind = np.arange(n * k).reshape(n, k)
    expected = locally_linear.barycenter_weights(x, pool, ind, reg=1e-3)
    assert_allclose(barycenter_weights(v, reg=1e-3), expected, rtol=1e-8, atol=1e-10)


def test_nonnegative_weights_solve_the_constrained_problem():
    rng = np.random.RandomState(2)
    n, k = 40, 10
    v = np.abs(rng.randn(n, k, 4)) * rng.rand(n, 1, 4)
    w = barycenter_weights(v, reg=1e-3, nonnegative=True)
    for i in range(n):
        c = v[i] @ v[i].T
        c = c / np.trace(c) + 1e-3 * np.eye(k)
        chol = np.linalg.cholesky(c)
        x, _ = nnls(chol.T, np.linalg.solve(chol, np.ones(k)))
        assert_allclose(w[i], x / x.sum(), atol=1e-9)


def test_nonnegative_weights_equal_paper_weights_when_those_are_positive():
    rng = np.random.RandomState(3)
    v = np.abs(rng.randn(40, 6, 4))
    paper = barycenter_weights(v, reg=10.0)
    nonneg = barycenter_weights(v, reg=10.0, nonnegative=True)
    positive = (paper > 0).all(axis=1)
    assert positive.sum() > 10
    assert_allclose(nonneg[positive], paper[positive], rtol=1e-10, atol=1e-12)


def test_paper_weights_are_negative_on_a_uniform_chain():
    # The reason for weighting="nonnegative": unsigned vectors force negative far weights.
    n = 60
    feats = np.c_[np.arange(n) * 0.05, np.zeros((n, 3))]
    _, v = sections_from_features(feats, 10)
    w = barycenter_weights(v)
    assert w[n // 2].min() < -0.1
    assert barycenter_weights(v, nonnegative=True).min() >= 0.0


def test_weight_matrix_rows():
    nb = np.array([[1, 2], [0, 2], [0, 1]])
    w = np.array([[0.25, 0.75], [0.5, 0.5], [1.0, 0.0]])
    mat = weight_matrix(nb, w).toarray()
    assert_allclose(mat, [[0.0, 0.25, 0.75], [0.5, 0.0, 0.5], [1.0, 0.0, 0.0]])


# ------------------------------------------------------------------ the embedding
def test_two_separate_chains_are_placed_apart():
    rng = np.random.RandomState(4)
    a = chain_features(120, rng)
    b = chain_features(80, rng, offset=100.0)  # neighbour lists never cross
    feats = np.vstack([a, b])
    nb, v = sections_from_features(feats, 10)
    assert not np.isin(nb[:120], np.arange(120, 200)).any()
    res = lle_from_vectors(nb, v, n_components=5)
    assert isinstance(res, EmbeddingResult)
    assert res.Y.shape == (200, 5)
    assert res.n_graph_components == 2
    assert_allclose(res.component_labels, np.r_[np.zeros(120), np.ones(80)])
    ya, yb = res.Y[:120], res.Y[120:]
    inter = np.sqrt(((ya[:, None] - yb[None]) ** 2).sum(-1)).min()
    intra = np.linalg.norm(res.Y[:, None] - res.Y[nb], axis=-1).max()
    assert inter > intra
    spread = max(np.ptp(ya, axis=0).max(), np.ptp(yb, axis=0).max())
    assert inter > 2.0 * spread
    # Each component embedded on its own: a near-zero bottom eigenvalue, then positive ones.
    assert np.all(np.abs(res.eigenvalues[:, 0]) < 1e-12)
    assert np.all(res.eigenvalues[:, 1] > 1e-12)


def test_coordinates_have_unit_rms_per_component():
    rng = np.random.RandomState(5)
    feats = np.vstack([chain_features(90, rng), chain_features(60, rng, offset=50.0)])
    nb, v = sections_from_features(feats, 8)
    res = lle_from_vectors(nb, v, n_components=3)
    for c in range(res.n_graph_components):
        y = res.Y[res.component_labels == c]
        y = y - y.mean(axis=0)
        assert_allclose(np.sqrt((y**2).mean(axis=0)), 1.0, rtol=1e-10)


def test_connected_chain_keeps_its_order():
    rng = np.random.RandomState(6)
    feats = chain_features(300, rng)
    nb, v = sections_from_features(feats, 10)
    res = lle_from_vectors(nb, v)
    assert res.n_graph_components == 1
    y = res.Y[:, 0]
    assert abs(spearmanr(y, np.arange(300)).correlation) > 0.999
    assert backward_steps(y, 1e-3 * np.ptp(y)) == 0


def test_paper_weighting_folds_a_straight_chain():
    # Regression guard for the default: with the paper's weights the first coordinate of a
    # straight chain oscillates (a wave of period ~8.7 sections is reconstructed exactly).
    rng = np.random.RandomState(6)
    feats = chain_features(300, rng)
    nb, v = sections_from_features(feats, 10)
    res = lle_from_vectors(nb, v, weighting="paper")
    y = res.Y[:, 0]
    assert backward_steps(y, 1e-3 * np.ptp(y)) > 10


def test_closed_groups_inside_one_component_do_not_degenerate():
    # Irregular spacing: the directed k-NN graph has groups pointing only into themselves.
    # Without the "connect" share each adds a zero eigenvalue of M.
    rng = np.random.RandomState(0)
    feats = np.c_[np.sort(rng.rand(300)) * 10, np.zeros((300, 3))]
    nb, v = sections_from_features(feats, 6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        bare = lle_from_vectors(nb, v, connect=0.0)
    assert bare.eigenvalues[0, 2] < 1e-14  # several null vectors: the order is lost
    assert abs(spearmanr(bare.Y[:, 0], feats[:, 0]).correlation) < 0.9
    res = lle_from_vectors(nb, v)
    assert res.n_graph_components == 1
    assert res.eigenvalues[0, 1] > 10 * abs(res.eigenvalues[0, 0])
    assert abs(spearmanr(res.Y[:, 0], feats[:, 0]).correlation) > 0.999


def test_sparse_eigensolver_matches_dense():
    rng = np.random.RandomState(7)
    s = np.arange(500) * 0.05
    a = np.c_[s, 0.3 * np.abs(np.sin(s / 3)), 0.02 * rng.rand(500), 0.01 * rng.rand(500)]
    b = chain_features(150, rng, offset=500.0)
    nb, v = sections_from_features(np.vstack([a, b]), 10)
    dense = lle_from_vectors(nb, v, dense_limit=10_000)
    sparse = lle_from_vectors(nb, v, dense_limit=0)
    assert sparse.n_graph_components == dense.n_graph_components == 2
    assert_allclose(sparse.eigenvalues, dense.eigenvalues, rtol=1e-6, atol=1e-13)
    for c in range(2):
        sel = dense.component_labels == c
        assert subspace_angles(dense.Y[sel], sparse.Y[sel]).max() < 1e-6


def test_tiny_component_sits_at_its_centre_apart_from_the_rest():
    rng = np.random.RandomState(8)
    big = chain_features(40, rng)
    tiny = np.array([[90.0, 0, 0, 0], [90.05, 0, 0, 0], [90.1, 0, 0, 0]])
    nb, v = sections_from_features(np.vstack([big, tiny]), 2)
    res = lle_from_vectors(nb, v, n_components=5)
    comp = res.component_labels
    tiny_label = comp[40]
    assert np.all(comp[40:] == tiny_label)
    assert np.all(np.isnan(res.eigenvalues[tiny_label]))
    yt = res.Y[40:]
    assert_allclose(yt, np.repeat(yt[:1], 3, axis=0))
    others = res.Y[comp != tiny_label]
    assert np.sqrt(((others - yt[0]) ** 2).sum(axis=1)).min() > 1.0


def test_component_numbering_and_determinism():
    rng = np.random.RandomState(9)
    feats = np.vstack([chain_features(50, rng, offset=30.0), chain_features(50, rng)])
    nb, v = sections_from_features(feats, 6)
    first = lle_from_vectors(nb, v, n_components=3)
    second = lle_from_vectors(nb, v, n_components=3)
    assert first.component_labels[0] == 0
    assert_allclose(first.Y, second.Y)
    assert_allclose(first.eigenvalues, second.eigenvalues)


# ------------------------------------------------------------------ bad input
def _good():
    rng = np.random.RandomState(10)
    return sections_from_features(chain_features(30, rng), 5)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda nb, v: (nb.astype(float), v), "integer"),
        (lambda nb, v: (nb[:, :, None], v), "shape"),
        (lambda nb, v: (np.where(np.arange(30)[:, None] == 3, 3, nb), v), "itself"),
        (lambda nb, v: (np.where(nb == nb[0, 0], 99, nb), v), r"\[0, 30\)"),
        (lambda nb, v: (np.c_[nb[:, :1], nb[:, :-1]], v), "more than once"),
        (lambda nb, v: (nb, v[:, :-1]), "matching"),
        (lambda nb, v: (nb, np.where(v == v[2, 1, 0], np.nan, v)), "finite"),
        (lambda nb, v: (nb, v[..., 0]), "shape"),
    ],
)
def test_bad_arrays_raise(change, match):
    nb, v = change(*_good())
    with pytest.raises(ValueError, match=match):
        lle_from_vectors(nb, v)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_components": 0}, "n_components"),
        ({"n_components": 2.5}, "n_components"),
        ({"reg": 0.0}, "reg"),
        ({"reg": -1.0}, "reg"),
        ({"weighting": "signed"}, "weighting"),
        ({"connect": 1.0}, "connect"),
        ({"connect": -0.1}, "connect"),
        ({"component_separation": 0.0}, "component_separation"),
    ],
)
def test_bad_parameters_raise(kwargs, match):
    nb, v = _good()
    with pytest.raises(ValueError, match=match):
        lle_from_vectors(nb, v, **kwargs)


def test_weight_matrix_shape_mismatch_raises():
    nb, _ = _good()
    with pytest.raises(ValueError, match="shape"):
        weight_matrix(nb, np.ones((30, 4)))
