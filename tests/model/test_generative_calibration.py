"""Calibrated uncertainty of the generative family: on a seeded synthetic problem whose truth is known, the ±1σ / ±2σ
intervals of ``predict(return_std=True)`` cover about 68 % / 95 % of the true values (pooled over channels and
frames), the calibration is stored with the model, and a model dictionary written before it still loads."""

import numpy as np
import pytest

from usdretarget.model.generative import GenerativeRetargeter
from usdretarget.model.retargeter import Retargeter


def _capture(seed=0, n=900, dy=8, n_markers=15, noise=0.03):
    """Poses from a few correlated drivers (bounded 0..1), markers linear in them plus a mild nonlinearity and
    noise: the model's assumptions hold only approximately, as on real data."""
    rng = np.random.default_rng(seed)
    E = rng.gamma(0.8, 0.4, size=(n, 3))
    Y = np.clip(E @ rng.uniform(0.0, 0.8, size=(3, dy)) + 0.1 * rng.normal(size=(n, dy)), 0.0, 1.0)
    A = rng.normal(size=(dy, 3 * n_markers))
    X = Y @ A + 0.2 * np.tanh(Y @ rng.normal(size=(dy, 3 * n_markers))) + noise * rng.normal(size=(n, 3 * n_markers))
    return X, Y


def _coverage(est, X, Y):
    P, S = est.predict(X, return_std=True)
    z = np.abs(P - Y) / np.maximum(S, 1e-300)
    return float(np.mean(z <= 1.0)), float(np.mean(z <= 2.0))


@pytest.fixture(scope="module")
def fitted():
    X, Y = _capture()
    est = Retargeter().fit(X[:30], Y[:30], X[100:300], Y[300:500])
    return est, X[500:], Y[500:]


def test_one_and_two_sigma_cover_68_and_95_percent(fitted):
    est, X, Y = fitted
    c1, c2 = _coverage(est, X, Y)
    assert abs(c1 - 0.683) <= 0.05 and abs(c2 - 0.954) <= 0.05, (c1, c2)


def test_calibration_changes_the_uncalibrated_laplace_std(fitted):
    est, X, Y = fitted
    gen = est.model_
    scale = gen.map_.scale
    assert scale.shape == (gen.standardizer_.n_active,) and np.all(scale > 0) and not np.allclose(scale, 1.0)
    raw = Retargeter.from_arrays({**est.to_arrays(), "gen.calib_scale": np.ones_like(scale)})
    _, S = est.predict(X[:50], return_std=True)
    _, S_raw = raw.predict(X[:50], return_std=True)
    ratio = (S / S_raw)[:, ~gen.standardizer_.constant]
    np.testing.assert_allclose(ratio, np.broadcast_to(np.sqrt(scale), ratio.shape), rtol=1e-10)


def test_calibration_roundtrips_and_an_older_model_dict_loads(fitted):
    est, X, _Y = fitted
    d = est.to_arrays()
    again = Retargeter.from_arrays(d)
    P, S = est.predict(X[:40], return_std=True)
    P2, S2 = again.predict(X[:40], return_std=True)
    np.testing.assert_array_equal(P, P2)
    np.testing.assert_array_equal(S, S2)
    # a dictionary written before model averaging and calibration: one map, no ens_* / calib_scale keys
    old = {k: v for k, v in d.items() if not k.startswith(("gen.ens_", "gen.calib_"))}
    one = Retargeter.from_arrays(old)
    gen = one.model_
    assert len(gen.map_.maps) == 1 and np.all(gen.map_.scale == 1.0)
    np.testing.assert_array_equal(gen.map_.W, est.model_.map_.W)  # the stored map: the ensemble's mean map
    P1 = one.predict(X[:40])
    assert P1.shape == P.shape and np.all(np.isfinite(P1))


def test_fixed_settings_are_calibrated_by_their_own_leave_one_out():
    X, Y = _capture(seed=3)
    m = GenerativeRetargeter(noise=1e-3, tau=0.1).fit(X[:20], Y[:20], X[100:200], Y[300:400])
    assert len(m.map_.maps) == 1 and m.loo_scores_ is None and not np.allclose(m.map_.scale, 1.0)
    two = GenerativeRetargeter(noise=1e-3, tau=0.1, blend=False).fit(X[:2], Y[:2], X[100:200], Y[300:400])
    assert np.all(two.map_.scale == 1.0)  # too few labels to leave one out: uncalibrated
