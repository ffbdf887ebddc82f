"""The generative family's batched leave-one-out (usdretarget.model.generative.fit): every left-out pair and every
(σ², λ) at once must equal refitting the map without that pair and solving its bounded MAP, one by one."""

import numpy as np
import pytest

from usdretarget.model.generative import (fit_linear_map, fit_map, fit_pose_prior, loo_predictions, loo_select,
                                          marker_pca, seen_bounds, solve_frames, standardize_targets)
from usdretarget.model.generative.fit import averaging_weights
from usdretarget.model.generative.init import channel_weights


def _problem(seed=0, n=300, dy=7, n_markers=12, noise=0.02):
    """Markers linear in bounded weights plus noise; 40 markers-worth of coordinates, 7 channels."""
    rng = np.random.default_rng(seed)
    Y = np.clip(rng.gamma(0.6, 0.3, size=(n, dy)), 0.0, 1.0)
    A = rng.normal(size=(dy, 3 * n_markers))
    X = Y @ A + rng.normal(size=3 * n_markers) + noise * rng.normal(size=(n, 3 * n_markers))
    return X, Y


def _setup(seed, l, weighting="range"):
    X, Y = _problem(seed)
    std = standardize_targets(Y)
    Yn = std.transform(Y)
    prior = fit_pose_prior(Yn[100:], shrinkage=1e-3)
    lo, hi = seen_bounds(Yn)
    pca = marker_pca(X[:l + 100].copy(), n_components=20)
    _, F, cw = channel_weights(Yn, weighting)
    return X[:l], Yn[:l], pca, prior, lo, hi, F, cw


@pytest.mark.parametrize("weighting", ["range", "none"])
def test_batched_loo_equals_refits_without_each_pair(weighting):
    X_l, Yn_l, pca, prior, lo, hi, F, _ = _setup(1, 9, weighting)
    noises = pca.variances[0] * np.array([1e-4, 1e-2, 0.3])
    taus = np.array([1e-3, 0.1, 3.0])
    Zhat, Var = loo_predictions(X_l, Yn_l, pca, prior, lo, hi, noises, taus, features=F, with_variance=True)
    assert Zhat.shape == (9, 3, 3, Yn_l.shape[1])
    clipped = 0
    for i in range(X_l.shape[0]):
        keep = np.arange(X_l.shape[0]) != i
        for a, nz in enumerate(noises):
            for b, tau in enumerate(taus):
                lm = fit_linear_map(X_l[keep], Yn_l[keep], pca, noise=nz, tau=tau, features=F)
                z = solve_frames(X_l[i:i + 1], None, lm, prior, lo, hi)[0]
                np.testing.assert_allclose(Zhat[i, a, b], z, rtol=0, atol=1e-8)
                H = lm.W.T @ lm.W / nz + prior.precision
                np.testing.assert_allclose(Var[i, a, b], np.diag(np.linalg.solve(H, np.eye(H.shape[0]))),
                                           rtol=1e-8, atol=1e-12)
                clipped += int(np.any((z <= lo + 1e-12) | (z >= hi - 1e-12)))
    assert clipped > 0  # the bounds are active somewhere: the box QP, not just the linear solve, is checked


def test_loo_select_scores_are_the_mean_squared_left_out_errors():
    X_l, Yn_l, pca, prior, lo, hi, F, cw = _setup(2, 8)
    grid_n, grid_t = (1e-4, 1e-2), (0.01, 1.0)
    noise, tau, scores = loo_select(X_l, Yn_l, pca, prior, lo, hi, noise_grid=grid_n, tau_grid=grid_t,
                                    channel_weights=cw, features=F)
    Zhat = loo_predictions(X_l, Yn_l, pca, prior, lo, hi, pca.variances[0] * np.array(grid_n), np.array(grid_t),
                           features=F)
    expect = np.mean((Zhat - Yn_l[:, None, None]) ** 2 * cw, axis=(0, 3))
    np.testing.assert_allclose(scores, expect, rtol=1e-12)
    a, b = np.unravel_index(np.argmin(scores), scores.shape)
    assert (noise, tau) == (pytest.approx(grid_n[a] * pca.variances[0]), grid_t[b])


def test_model_averaging_weights_and_maps():
    scores = np.array([[3.0, 1.0], [1.02, 2.0]])
    order, w = averaging_weights(scores, n=3, temperature=0.05)
    assert order.tolist() == [1, 2, 3]  # best first: 1.0, 1.02, 2.0
    np.testing.assert_allclose(w, np.exp([0.0, -0.4, -20.0]) / np.exp([0.0, -0.4, -20.0]).sum())
    X_l, Yn_l, pca, prior, lo, hi, F, cw = _setup(3, 12)
    ens, sc = fit_map(X_l, Yn_l, pca, prior, lo, hi, features=F, channel_weights=cw, noise_grid=(1e-4, 1e-2, 0.3),
                      tau_grid=(1e-3, 0.1, 3.0), n_averaged=4)
    order, w = averaging_weights(sc, n=4)
    np.testing.assert_allclose(ens.weights, w)
    nz = pca.variances[0] * np.array((1e-4, 1e-2, 0.3))
    taus = (1e-3, 0.1, 3.0)
    for k, m in zip(order, ens.maps):
        ref = fit_linear_map(X_l, Yn_l, pca, noise=nz[k // 3], tau=taus[k % 3], features=F)
        np.testing.assert_array_equal(m.W, ref.W)
        assert (m.noise, m.tau) == (ref.noise, ref.tau)
    np.testing.assert_allclose(ens.W, sum(wk * m.W for wk, m in zip(ens.weights, ens.maps)), atol=1e-14)
