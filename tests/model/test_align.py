import numpy as np
import pytest
from scipy.stats import spearmanr

import usdretarget.model.sgplvm.init as align_mod
from usdretarget.model.sgplvm.init import align_init, check_connected
from usdretarget.model.sgplvm.prior import build_lle_prior


def _one_d(seed=0, l=10, m=80, n=80):
    rng = np.random.default_rng(seed)
    tl, tx, ty = np.linspace(0, 3, l), rng.uniform(0, 3, m), rng.uniform(0, 3, n)

    def ex(t):  # source: a helix-like curve in 4-D
        return np.c_[np.cos(2 * t), np.sin(2 * t), t, np.cos(t) * t]

    def ey(t):  # target: a different curve in 3-D
        return np.c_[t**2, np.sin(3 * t), np.cos(3 * t)]

    prior = build_lle_prior(ex(np.r_[tl, tx]), ey(np.r_[tl, ty]), l, n_neighbors=6)
    return prior, np.r_[tl, tx, ty]


def test_recovers_a_shared_1d_parameter():
    prior, t = _one_d()
    Z = align_init(prior, 2)
    assert Z.shape == (prior.n_latent, 2)
    assert abs(spearmanr(Z[:, 0], t)[0]) > 0.99  # both spaces' points ordered along the true parameter
    assert np.allclose(Z.mean(axis=0), 0, atol=1e-10) and np.allclose(Z.std(axis=0), 1)
    assert np.allclose(align_init(prior, 2, scale=0.25), 0.25 * Z)


def test_recovers_a_shared_2d_parameter():
    rng = np.random.default_rng(0)

    def ex(t):
        u, v = t.T
        return np.c_[u, v, np.sin(2 * u), np.cos(2 * v), u * v]

    def ey(t):
        u, v = t.T
        return np.c_[np.exp(u / 2), v**3 + v, np.sin(u + v)]

    tl, tx, ty = (rng.uniform(0, 1.5, (k, 2)) for k in (15, 120, 120))
    prior = build_lle_prior(ex(np.r_[tl, tx]), ey(np.r_[tl, ty]), 15, n_neighbors=10)
    Z = align_init(prior, 4)
    t = np.r_[tl, tx, ty]
    A = np.c_[Z, np.ones(len(Z))]
    for j in range(2):  # each true coordinate is (nearly) a linear function of the latents
        coef = np.linalg.lstsq(A, t[:, j], rcond=None)[0]
        r2 = 1 - np.var(t[:, j] - A @ coef) / np.var(t[:, j])
        assert r2 > 0.95


def test_deterministic_and_sign_fixed():
    prior, _ = _one_d()
    a, b = align_init(prior, 3, random_state=0), align_init(prior, 3, random_state=1)
    assert np.array_equal(a, b)  # the dense path does not use randomness
    big = np.argmax(np.abs(a), axis=0)
    assert np.all(a[big, np.arange(3)] > 0)


def test_sparse_eigensolver_spans_the_same_subspace(monkeypatch):
    prior, t = _one_d()
    dense = align_init(prior, 3)
    monkeypatch.setattr(align_mod, "DENSE_MAX", 10)
    sparse = align_init(prior, 3, random_state=0)
    qd, _ = np.linalg.qr(dense)
    qs, _ = np.linalg.qr(sparse)
    cosines = np.linalg.svd(qd.T @ qs, compute_uv=False)
    assert cosines.min() > 0.999
    assert abs(spearmanr(sparse[:, 0], t)[0]) > 0.99


def test_disconnected_group_is_named():
    rng = np.random.default_rng(5)
    l, m, n = 8, 40, 30
    X = rng.normal(size=(l + m, 3))
    X[l + 30 : l + 40] += 1000.0  # X_u rows 30..39: a far cluster whose neighbours are only each other
    Y = rng.normal(size=(l + n, 2))
    prior = build_lle_prior(X, Y, l, n_neighbors=5)
    with pytest.raises(ValueError, match=r"10 unlabelled latent\(s\) in 1 group.*X_u rows 30-39.*n_neighbors"):
        check_connected(prior)
    with pytest.raises(ValueError, match="X_u rows 30-39"):
        align_init(prior, 2)


def test_connected_prior_passes_and_arguments_checked():
    prior, _ = _one_d()
    assert check_connected(prior) == 1
    with pytest.raises(ValueError, match="latent_dim"):
        align_init(prior, 0)
    with pytest.raises(ValueError, match="needs at least"):
        align_init(prior, prior.n_latent)
    with pytest.raises(ValueError, match="scale"):
        align_init(prior, 2, scale=0.0)
    with pytest.raises(ValueError, match="prior must be an LLEPrior"):
        align_init(np.eye(3), 2)
