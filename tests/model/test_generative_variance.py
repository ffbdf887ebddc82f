"""The per-frame std of the generative family: the averaged maps' own uncertainty (their ridge posteriors given the
labels, through the leverage of the frame's pose) is added to the Laplace variance, so on fully observed frames the
std differs from frame to frame, is larger for frames unlike the labelled ones, still covers about 68 % / 95 % on a
seeded synthetic problem, and survives persistence (older model dictionaries load without it)."""

import numpy as np
import pytest

from usdretarget.model.generative import GenerativeRetargeter
from usdretarget.model.generative.fit import leverage
from usdretarget.model.generative.target_map import map_variance
from usdretarget.model.retargeter import Retargeter


def _capture(seed=0, n=1200, dy=8, n_markers=15, noise=0.03):
    rng = np.random.default_rng(seed)
    E = rng.gamma(0.8, 0.4, size=(n, 3))
    Y = np.clip(E @ rng.uniform(0.0, 0.8, size=(3, dy)) + 0.1 * rng.normal(size=(n, dy)), 0.0, 1.0)
    A = rng.normal(size=(dy, 3 * n_markers))
    X = Y @ A + 0.2 * np.tanh(Y @ rng.normal(size=(dy, 3 * n_markers))) + noise * rng.normal(size=(n, 3 * n_markers))
    return X, Y


@pytest.fixture(scope="module")
def fitted():
    X, Y = _capture()
    est = Retargeter().fit(X[:30], Y[:30], X[100:300], Y[300:500])
    return est, X[500:], Y[500:]


def test_leverage_grows_away_from_the_design():
    rng = np.random.default_rng(1)
    D = rng.normal(size=(20, 4))
    pens = np.array([[0.1, 1.0]])
    near, far = D.mean(axis=0)[None], D.mean(axis=0)[None] + 10.0
    h_near, h_far = leverage(D, near, pens)[0, 0], leverage(D, far, pens)[0, 0]
    assert np.allclose(h_near, 1.0 / 20)  # at the design's mean only the intercept's share
    assert np.all(h_far > 10 * h_near)
    # the closed form equals the explicit ridge leverage 1/n + zᵀ(DᵀD + λI)⁻¹z
    Dc = D - D.mean(axis=0)
    z = far[0] - D.mean(axis=0)
    explicit = [1 / 20 + z @ np.linalg.solve(Dc.T @ Dc + lam * np.eye(4), z) for lam in pens[0]]
    assert np.allclose(h_far, explicit, rtol=1e-10)


def test_std_differs_between_fully_observed_frames(fitted):
    est, X, _ = fitted
    _, S = est.predict(X, return_std=True)
    per_frame = S.mean(axis=1)
    assert per_frame.max() > 1.001 * per_frame.min()  # (the Laplace variance alone: one value for all)


def test_frames_unlike_the_labels_get_a_larger_std():
    X, Y = _capture(seed=3)
    act = Y.sum(axis=1)
    order = np.argsort(act)
    calm = order[: order.size // 2]  # labels only from the calmer half of the poses
    rng = np.random.default_rng(0)
    lab = rng.choice(calm, 30, replace=False)
    est = Retargeter().fit(X[lab], Y[lab], X, Y)
    _, S_calm = est.predict(X[order[:100]], return_std=True)
    _, S_wild = est.predict(X[order[-100:]], return_std=True)
    assert np.all(S_wild.mean(axis=0) > S_calm.mean(axis=0))  # every channel
    # the map term is what makes the difference (the Laplace part is the same on every full frame): far larger
    gen = est.model_
    m_calm = map_variance(gen, est.map_source(X[order[:100]]).Z)
    m_wild = map_variance(gen, est.map_source(X[order[-100:]]).Z)
    assert np.all(m_calm >= 0.0) and m_wild.mean() > 3.0 * m_calm.mean()


def test_coverage_stays_near_nominal(fitted):
    est, X, Y = fitted
    P, S = est.predict(X, return_std=True)
    z = np.abs(P - Y) / np.maximum(S, 1e-300)
    c1, c2 = float(np.mean(z <= 1.0)), float(np.mean(z <= 2.0))
    assert abs(c1 - 0.683) <= 0.07 and abs(c2 - 0.954) <= 0.05, (c1, c2)


def test_persistence_keeps_the_per_frame_std_and_old_dicts_load(fitted):
    est, X, _ = fitted
    gen = est.model_
    d = gen.to_arrays()
    assert {"calib_design", "calib_penalties", "calib_map_weight"} <= set(d)
    again = GenerativeRetargeter.from_arrays(d)
    from usdretarget.model.generative.target_map import map_target

    Z = est.map_source(X[:50]).Z
    _, s1 = map_target(gen, Z, return_std=True)
    _, s2 = map_target(again, Z, return_std=True)
    assert np.allclose(s1, s2, rtol=1e-12, atol=0)
    old = {k: v for k, v in d.items() if k not in ("calib_design", "calib_penalties", "calib_map_weight",
                                                   "calib_features")}
    legacy = GenerativeRetargeter.from_arrays(old)
    _, s3 = map_target(legacy, Z, return_std=True)
    assert np.allclose(s3, s3[0])  # without the map term: one std for every fully observed frame
    assert np.all(s3 <= s1 + 1e-15)
