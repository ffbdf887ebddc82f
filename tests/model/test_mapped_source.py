"""Source mapping returns one result (MappedSource) that target mapping accepts: map_source then map_target gives
predict's means and variances, also on occluded frames; predict leaves the fitted state alone; the CV folds of
latent_dim="auto" keep labelled frames out of the unlabelled draw."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.model import MappedSource
from usdretarget.model.sgplvm import estimator as sgplvm_estimator


def _data(seed=0, l=12, m=60, n=40, dx=9, dy=4):
    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=(2, dx)), rng.normal(size=(2, dy))

    def latent(k):
        t = np.linspace(0, 4 * np.pi, k)
        return np.column_stack([np.sin(t), np.cos(0.5 * t)]) + 0.05 * rng.normal(size=(k, 2))

    Zl, Zu, Zv, Zt = latent(l), latent(m), latent(n), latent(30)
    X_t = np.tanh(Zt @ A) + 0.01 * rng.normal(size=(30, dx))
    X_t[5:12, 0:3] = np.nan  # one marker hidden for seven frames
    X_t[20, 3:9] = np.nan
    return np.tanh(Zl @ A), 0.5 + 0.4 * np.tanh(Zl @ B), np.tanh(Zu @ A), 0.5 + 0.4 * np.tanh(Zv @ B), X_t


CONFIGS = [{"random_state": 0},
           {"config": "sgplvm", "latent_dim": 3, "n_neighbors": 5, "n_unlabeled": 30, "max_iter": 40, "random_state": 0}]


@pytest.fixture(scope="module", params=CONFIGS, ids=["generative", "sgplvm"])
def fitted(request):
    X_l, Y_l, X_u, Y_u, X_t = _data()
    return Retargeter(**request.param).fit(X_l, Y_l, X_u, Y_u), X_t


@pytest.mark.parametrize("mode", ["online", "offline", "independent"])
def test_two_steps_equal_predict_on_occluded_frames(fitted, mode):
    r, X = fitted
    r.set_params(mode=mode)
    try:
        m = r.map_source(X)
        assert isinstance(m, MappedSource)
        Y2, var2, std2 = r.map_target(m, return_var=True, return_std=True)
        Y, std = r.predict(X, return_std=True)
        np.testing.assert_array_equal(Y2, Y)
        np.testing.assert_array_equal(std2, std)
        Z, X_clean = m  # the documented tuple unpacking still works
        assert Z is m.Z and X_clean is m.X_clean and np.all(np.isfinite(X_clean)) and X_clean.shape == X.shape
        np.testing.assert_array_equal(m.weights[~np.isnan(X)], 1.0)
    finally:
        r.set_params(mode="online")


def test_generative_variance_knows_the_occlusions():
    X_l, Y_l, X_u, Y_u, X = _data()
    r = Retargeter(**CONFIGS[0]).fit(X_l, Y_l, X_u, Y_u)
    m = r.map_source(X)
    _, var = r.map_target(m, return_var=True)
    _, var_all = r.map_target(m.Z, return_var=True)  # a bare Z: every marker taken as seen
    hidden = np.isnan(X).any(axis=1)
    assert np.all(var[hidden] > var_all[hidden] * (1 + 1e-6))  # less certain where markers were hidden
    np.testing.assert_allclose(var[~hidden], var_all[~hidden], rtol=1e-12)
    np.testing.assert_array_equal(r.map_target(m.Z, return_var=True, observed=m.weights)[1], var)
    assert np.all((m.weights[hidden] >= 0) & (m.weights[hidden] <= 1)) and np.any(m.weights[hidden] < 1)


def test_predict_does_not_mutate_the_fitted_state():
    X_l, Y_l, X_u, Y_u, X_t = _data()
    r = Retargeter(**CONFIGS[1]).fit(X_l, Y_l, X_u, Y_u)
    sc, st = r.sigma_c_.copy(), r.sigma_t_.copy()
    Y0 = r.predict(X_t)
    r.set_params(sigma_c=0.5, sigma_t=0.2)
    Y1 = r.predict(X_t)
    np.testing.assert_array_equal(r.sigma_c_, sc)
    np.testing.assert_array_equal(r.sigma_t_, st)
    assert not np.allclose(Y0, Y1)  # the new mapping settings were used, for that call only
    r.set_params(sigma_c=None, sigma_t=None)
    np.testing.assert_array_equal(r.predict(X_t), Y0)


def test_auto_folds_exclude_the_labelled_frames(monkeypatch):
    X_l, Y_l, X_u, Y_u, _ = _data()
    X_u = np.vstack([X_u, X_l])  # the labelled frames are inside the performance
    lix = np.arange(X_u.shape[0] - X_l.shape[0], X_u.shape[0])
    seen = []
    real = sgplvm_estimator.select_training_rows

    def spy(*args, **kwargs):
        seen.append(kwargs["labeled_index_x"])
        return real(*args, **kwargs)

    monkeypatch.setattr(sgplvm_estimator, "select_training_rows", spy)
    monkeypatch.setattr(sgplvm_estimator, "AUTO_LATENT_DIMS", (2, 3))
    r = Retargeter(config="sgplvm", latent_dim="auto", n_neighbors=5, n_unlabeled=30, max_iter=20, random_state=0)
    r.fit(X_l, Y_l, X_u, Y_u, labeled_index_x=lix)
    assert len(seen) == 2 * sgplvm_estimator.AUTO_FOLDS + 1  # every fold of both candidates, then the final fit
    for index in seen:
        np.testing.assert_array_equal(index, lix)
    assert not np.isin(r.unlabeled_index_x_, lix).any()
