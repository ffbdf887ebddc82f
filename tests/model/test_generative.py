"""Generative linear retargeting (usdretarget.model.generative) and its batched box QP (box_qp): synthetic data."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from usdretarget.model.box_qp import kkt_residual, solve_box_qp
from usdretarget.model.generative import (
    GenerativeRetargeter,
    LinearMap,
    PosePrior,
    fit_linear_map,
    fit_pose_prior,
    loo_select,
    marker_pca,
    seen_bounds,
    smooth_frames,
    solve_frames,
    standardize_targets,
)


def _spd(rng, d, cond=100.0):
    Q, _ = np.linalg.qr(rng.normal(size=(d, d)))
    return (Q * np.logspace(0, np.log10(cond), d)) @ Q.T


def _exact_box_qp(H, g, lo, hi):
    R = np.linalg.cholesky(H).T
    return lsq_linear(R, np.linalg.solve(R.T, g), bounds=(lo, hi), method="bvls", tol=1e-14).x


# ----------------------------------------------------------------------------------------------- box QP
def test_box_qp_matches_exact_solver_and_kkt():
    rng = np.random.default_rng(0)
    d, K = 12, 40
    H = _spd(rng, d)
    g = rng.normal(scale=5.0, size=(K, d))
    lo, hi = -np.ones(d), np.ones(d)
    Y = solve_box_qp(H, g, lo, hi)
    assert np.all(Y >= lo - 1e-12) and np.all(Y <= hi + 1e-12)
    assert kkt_residual(H, g, Y, lo, hi).max() < 1e-9
    for k in range(5):
        np.testing.assert_allclose(Y[k], _exact_box_qp(H, g[k], lo, hi), atol=1e-7)
    assert np.any(np.isclose(Y, 1.0)) and np.any(np.isclose(Y, -1.0)), "test should exercise active bounds"


def test_box_qp_per_problem_hessians_and_unbounded():
    rng = np.random.default_rng(1)
    d, K = 6, 10
    Hs = np.stack([_spd(rng, d, 20.0) for _ in range(K)])
    g = rng.normal(size=(K, d))
    np.testing.assert_allclose(solve_box_qp(Hs, g), np.linalg.solve(Hs, g[:, :, None])[:, :, 0], atol=1e-10)
    lo = np.full(d, -0.1)
    hi = np.full(d, np.inf)
    Y = solve_box_qp(Hs, g, lo, hi)
    assert kkt_residual(Hs, g, Y, lo, hi).max() < 1e-9


def test_box_qp_optimality_against_feasible_perturbations():
    rng = np.random.default_rng(2)
    d = 8
    H = _spd(rng, d, 1e3)
    g = rng.normal(scale=3.0, size=(1, d))
    lo, hi = np.zeros(d), np.full(d, 0.5)
    y = solve_box_qp(H, g, lo, hi)[0]
    f = lambda v: 0.5 * v @ H @ v - g[0] @ v  # noqa: E731
    for _ in range(200):
        v = np.clip(y + rng.normal(scale=0.05, size=d), lo, hi)
        assert f(v) >= f(y) - 1e-12


def test_box_qp_rejects_crossed_bounds():
    with pytest.raises(ValueError, match="lo must be <= hi"):
        solve_box_qp(np.eye(2), np.zeros((1, 2)), np.ones(2), np.zeros(2))


# ----------------------------------------------------------------------------------------------- steps
def _problem(seed=0, n=400, dy=6, n_markers=10, noise=0.01):
    """Markers linear in bounded weights: X = Y A + b + noise."""
    rng = np.random.default_rng(seed)
    Y = np.clip(rng.gamma(0.6, 0.3, size=(n, dy)), 0.0, 1.0)
    A = rng.normal(size=(dy, 3 * n_markers))
    X = Y @ A + rng.normal(size=3 * n_markers) + noise * rng.normal(size=(n, 3 * n_markers))
    return X, Y


def test_standardizer_roundtrip_and_constant_channel():
    rng = np.random.default_rng(3)
    Y = rng.normal(size=(50, 4))
    Y[:, 2] = 0.7
    std = standardize_targets(Y)
    assert std.constant.tolist() == [False, False, True, False]
    Yn = std.transform(Y)
    assert Yn.shape == (50, 3)
    np.testing.assert_allclose(Yn.std(axis=0), 1.0)
    np.testing.assert_allclose(std.inverse_transform(Yn), Y, atol=1e-12)
    with pytest.raises(ValueError, match="constant"):
        standardize_targets(np.ones((5, 3)))


def test_pose_prior_shrinkage_and_precision():
    rng = np.random.default_rng(4)
    Yn = rng.normal(size=(30, 5)) @ rng.normal(size=(5, 5))
    pr = fit_pose_prior(Yn, shrinkage=0.2)
    np.testing.assert_allclose(pr.precision @ pr.cov, np.eye(5), atol=1e-8)
    assert np.linalg.eigvalsh(pr.cov).min() >= 0.2 - 1e-12
    with pytest.raises(ValueError, match="shrinkage"):
        fit_pose_prior(Yn, shrinkage=1.5)


def test_linear_map_recovers_exact_map_with_weak_prior():
    X, Y = _problem(noise=0.0)
    std = standardize_targets(Y)
    Yn = std.transform(Y)
    pca = marker_pca(X)
    lm = fit_linear_map(X[:60], Yn[:60], pca, noise=1e-10 * pca.variances[0], tau=1e-10)
    np.testing.assert_allclose(Yn[60:] @ lm.W.T + lm.b, X[60:], atol=1e-5)


def test_solve_frames_is_the_bounded_map_optimum():
    """Gradient/optimality check of the per-frame MAP objective, by finite differences and the KKT conditions."""
    rng = np.random.default_rng(5)
    X, Y = _problem()
    std = standardize_targets(Y)
    Yn = std.transform(Y)
    pca = marker_pca(X)
    lm = fit_linear_map(X[:20], Yn[:20], pca, noise=1e-3 * pca.variances[0], tau=1.0)
    prior = fit_pose_prior(Yn[20:120])
    lo, hi = seen_bounds(Yn[:12])  # narrow: some test frames must sit on a bound
    out = solve_frames(X[200:210], None, lm, prior, lo, hi)

    def energy(y, x):
        r = x - lm.W @ y - lm.b
        dy = y - prior.mean
        return r @ r / (2 * lm.noise) + 0.5 * dy @ prior.precision @ dy

    def gradient(y, x):
        return lm.W.T @ (lm.W @ y + lm.b - x) / lm.noise + prior.precision @ (y - prior.mean)

    n_active = 0
    for y, x in zip(out, X[200:210]):
        y_any = y + rng.normal(scale=0.3, size=y.size)  # the analytic gradient, checked away from the optimum
        grad_fd = np.array([(energy(y_any + h, x) - energy(y_any - h, x)) / 2e-5 for h in 1e-5 * np.eye(y.size)])
        scale = np.abs(grad_fd).max()
        np.testing.assert_allclose(gradient(y_any, x), grad_fd, rtol=1e-5, atol=1e-6 * scale)
        grad = gradient(y, x)  # KKT at the solution: zero on free variables, pointing outwards on active ones
        free = (y > lo + 1e-9) & (y < hi - 1e-9)
        n_active += int((~free).sum())
        assert np.all(np.abs(grad[free]) <= 1e-7 * scale)
        assert np.all(grad[np.isclose(y, lo)] >= -1e-7 * scale)
        assert np.all(grad[np.isclose(y, hi)] <= 1e-7 * scale)
        for _ in range(20):
            v = np.clip(y + rng.normal(scale=0.05, size=y.size), lo, hi)
            assert energy(v, x) >= energy(y, x) - 1e-9
    assert n_active > 0, "the test should exercise active bounds"


def test_missing_markers_drop_rows_of_the_map():
    X, Y = _problem(seed=6)
    std = standardize_targets(Y)
    Yn = std.transform(Y)
    pca = marker_pca(X)
    lm = fit_linear_map(X[:30], Yn[:30], pca, noise=1e-3 * pca.variances[0], tau=1.0)
    prior = fit_pose_prior(Yn[30:130])
    lo, hi = seen_bounds(Yn[:130])
    obs = np.ones((5, X.shape[1]), dtype=bool)
    obs[:, 3:9] = False  # markers 1 and 2 hidden
    got = solve_frames(X[300:305], obs, lm, prior, lo, hi)
    keep = obs[0]
    lm_o = LinearMap(W=lm.W[keep], b=lm.b[keep], noise=lm.noise, tau=lm.tau)
    want = solve_frames(X[300:305][:, keep], None, lm_o, prior, lo, hi)
    np.testing.assert_allclose(got, want, atol=1e-10)


def test_loo_select_picks_from_grid_and_is_finite():
    X, Y = _problem(seed=7)
    std = standardize_targets(Y)
    Yn = std.transform(Y)
    pca = marker_pca(X[:100])
    prior = fit_pose_prior(Yn[:100])
    lo, hi = seen_bounds(Yn[:100])
    noise, tau, scores = loo_select(X[:12], Yn[:12], pca, prior, lo, hi, noise_grid=(1e-6, 1e-3, 1e-1),
                                    tau_grid=(0.1, 10.0))
    assert scores.shape == (3, 2) and np.all(np.isfinite(scores))
    a, b = np.unravel_index(np.argmin(scores), scores.shape)
    assert noise == pytest.approx((1e-6, 1e-3, 1e-1)[a] * pca.variances[0]) and tau == (0.1, 10.0)[b]
    assert scores[a, b] < 0.5  # standardised units: far better than predicting the mean (about 1)
    with pytest.raises(ValueError, match="at least 3"):
        loo_select(X[:2], Yn[:2], pca, prior, lo, hi)


# ----------------------------------------------------------------------------------------------- estimator
def test_estimator_beats_mean_and_stays_in_range():
    X, Y = _problem(seed=8, noise=0.02)
    m = GenerativeRetargeter().fit(X[:15], Y[:15], X[100:200], Y[200:300])
    P = m.predict(X[300:])
    rms = np.sqrt(np.mean((P - Y[300:]) ** 2))
    rms_mean = np.sqrt(np.mean((Y[:15].mean(axis=0) - Y[300:]) ** 2))
    assert rms < 0.3 * rms_mean
    Y_seen = np.vstack([Y[:15], Y[200:300]])
    assert np.all(P >= Y_seen.min(axis=0) - 1e-9) and np.all(P <= Y_seen.max(axis=0) + 1e-9)
    assert m.noise_ > 0 and m.tau_ > 0 and m.loo_scores_ is not None


def test_estimator_missing_markers_never_read_and_degrade_gracefully():
    X, Y = _problem(seed=9, noise=0.02)
    m = GenerativeRetargeter().fit(X[:20], Y[:20], X[100:200], Y[200:300])
    Xt = X[300:360].copy()
    obs = np.ones_like(Xt, dtype=bool)
    obs[10:40, :9] = False
    garbage = Xt.copy()
    garbage[~obs] = 1e6
    with_nan = Xt.copy()
    with_nan[~obs] = np.nan
    a = m.predict(garbage, observed=obs)
    b = m.predict(with_nan)  # observed=None means ~isnan(X)
    np.testing.assert_allclose(a, b, atol=1e-12)
    full = m.predict(Xt)
    rms_full = np.sqrt(np.mean((full - Y[300:360]) ** 2))
    rms_occ = np.sqrt(np.mean((a - Y[300:360]) ** 2))
    assert rms_occ < 2.0 * rms_full + 0.02
    nothing = np.zeros_like(obs)
    P0 = m.predict(Xt[:3], observed=nothing[:3])
    np.testing.assert_allclose(P0[0], P0[1])  # the prior's bounded mode


def test_estimator_input_errors():
    X, Y = _problem(seed=10)
    bad = X[:10].copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="X_l"):
        GenerativeRetargeter().fit(bad, Y[:10])
    with pytest.raises(ValueError, match="noise and tau"):
        GenerativeRetargeter(noise=1e-3).fit(X[:10], Y[:10])
    m = GenerativeRetargeter(noise=1e-4, tau=1.0).fit(X[:10], Y[:10], X[50:90], Y[90:130])
    assert m.loo_scores_ is None
    with pytest.raises(ValueError, match="observed"):
        m.predict(np.where(np.eye(3, X.shape[1], dtype=bool), np.nan, X[:3]), observed=np.ones((3, X.shape[1]), bool))
    with pytest.raises(ValueError, match="not fitted"):
        GenerativeRetargeter().predict(X[:2])


def test_temporal_smoothing_objective_and_limits():
    X, Y = _problem(seed=11, noise=0.05)
    m = GenerativeRetargeter(noise=1e-3, tau=1.0, blend=False).fit(X[:20], Y[:20], X[100:200], Y[200:300])
    Xt = X[300:340]
    per_frame = m.predict(Xt)
    loose = GenerativeRetargeter(noise=1e-3, tau=1.0, temporal_sigma=1e6, blend=False).fit(X[:20], Y[:20], X[100:200], Y[200:300])
    np.testing.assert_allclose(loose.predict(Xt), per_frame, atol=1e-5)
    stiff = GenerativeRetargeter(noise=1e-3, tau=1.0, temporal_sigma=0.1, blend=False).fit(
        X[:20], Y[:20], X[100:200], Y[200:300])
    sm = stiff.predict(Xt)
    assert np.abs(np.diff(sm, axis=0)).sum() < 0.5 * np.abs(np.diff(per_frame, axis=0)).sum()
    # the smoothed solution is a local optimum of the joint objective: no feasible perturbation lowers it
    Xs = stiff._check_X(Xt, None)[0]
    Yn = stiff.standardizer_.transform(sm)
    lm, pr = stiff.map_, stiff.prior_
    t = np.arange(Xt.shape[0]) / 30.0

    def energy(Yv):
        R = Xs - Yv @ lm.W.T - lm.b
        D = Yv - pr.mean
        V = np.diff(Yv, axis=0) / (0.1 * np.diff(t))[:, None]
        return (R**2).sum() / (2 * lm.noise) + 0.5 * np.einsum("ti,ij,tj->", D, pr.precision, D) + 0.5 * (V**2).sum()

    rng = np.random.default_rng(0)
    e0 = energy(Yn)
    for _ in range(10):
        pert = np.clip(Yn + 1e-3 * rng.normal(size=Yn.shape), stiff.lower_, stiff.upper_)
        assert energy(pert) >= e0 - 1e-6 * abs(e0)
    again = smooth_frames(Xs, None, lm, pr, stiff.lower_, stiff.upper_, times_s=t, temporal_sigma=0.1)
    np.testing.assert_allclose(again, Yn, atol=1e-4)
    with pytest.raises(ValueError, match="increasing"):
        smooth_frames(Xs[:3], None, lm, pr, stiff.lower_, stiff.upper_, times_s=np.zeros(3), temporal_sigma=1.0)


def test_prior_type():
    """The pose prior is the sample Gaussian shrunk towards I, its precision the weighted inverse covariance."""
    Y = np.random.default_rng(0).normal(size=(20, 3)) @ np.diag([1.0, 0.5, 2.0])
    pr = fit_pose_prior(Y, shrinkage=0.2, weight=0.5)
    assert isinstance(pr, PosePrior)
    np.testing.assert_allclose(pr.mean, Y.mean(axis=0), atol=1e-14)
    S = np.cov(Y.T, bias=True)
    np.testing.assert_allclose(pr.cov, 0.8 * S + 0.2 * np.eye(3), atol=1e-12)
    np.testing.assert_allclose(pr.precision @ pr.cov, 0.5 * np.eye(3), atol=1e-10)
    np.testing.assert_array_equal(pr.precision, pr.precision.T)
    np.testing.assert_allclose(fit_pose_prior(Y, shrinkage=1.0).cov, np.eye(3), atol=1e-14)
    with pytest.raises(ValueError, match="shrinkage"):
        fit_pose_prior(Y, shrinkage=1.5)
    with pytest.raises(ValueError, match="weight"):
        fit_pose_prior(Y, weight=0.0)


def test_to_arrays_roundtrip_through_npz(tmp_path):
    X, Y = _problem(seed=12, noise=0.02)
    m = GenerativeRetargeter(temporal_sigma=None).fit(X[:15], Y[:15], X[100:200], Y[200:300])
    path = tmp_path / "gen.npz"
    np.savez(path, **m.to_arrays())
    with np.load(path, allow_pickle=False) as z:
        m2 = GenerativeRetargeter.from_arrays({k: z[k] for k in z.files})
    Xt = X[300:340].copy()
    Xt[5:20, :6] = np.nan
    np.testing.assert_allclose(m2.predict(Xt), m.predict(Xt), atol=1e-12)
    with pytest.raises(ValueError, match="not a generative"):
        GenerativeRetargeter.from_arrays({"format_version": 2})
