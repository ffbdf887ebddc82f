"""Posing completion of both families (``Retargeter().complete_pose``): the given values kept exactly, every other
parameter inside the range seen in training, even for given values far outside anything seen."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget.model.retargeter import Retargeter

DX, DY = 12, 6


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(3)
    Z = rng.normal(size=(160, 2))
    Y = np.tanh(Z @ rng.normal(size=(2, DY))) * 0.5 + 0.5  # weights in (0, 1), nonlinear in the latent
    X = Z @ rng.normal(size=(2, DX)) + 0.01 * rng.normal(size=(160, DX))
    return X, Y


@pytest.fixture(scope="module", params=["generative", "sgplvm"])
def fitted(request, data):
    X, Y = data
    r = Retargeter() if request.param == "generative" else Retargeter(config="sgplvm")
    r.fit(X[:20], Y[:20], X_unlabeled=X[20:80], Y_unlabeled=Y[80:])
    return r


def _seen(fitted, data):
    Y = data[1]
    Y_train = np.vstack([Y[:20], Y[80:]])
    return Y_train.min(0), Y_train.max(0)


@pytest.mark.parametrize("given", [[0], [1, 4], [0, 2, 5]])
def test_given_exact_others_inside_seen_range(fitted, data, given):
    Y = data[1]
    lo, hi = _seen(fitted, data)
    known = np.zeros(DY, bool)
    known[given] = True
    for y in (Y[5], Y[100], np.where(known, 7.5, 0.0), np.where(known, -3.0, 0.0)):
        out = fitted.complete_pose(y, known)
        np.testing.assert_array_equal(out[known], y[known])
        free = ~known
        tol = 1e-6 * (hi - lo)[free]
        assert np.all(out[free] >= lo[free] - tol) and np.all(out[free] <= hi[free] + tol), out


def test_completion_follows_the_given_values(fitted, data):
    """Given two parameters of held-out poses, the completion beats the mean pose on the others."""
    Y = data[1]
    known = np.zeros(DY, bool)
    known[[0, 3]] = True
    test = Y[20:80]
    pred = np.array([fitted.complete_pose(y, known) for y in test])
    mean = np.vstack([Y[:20], Y[80:]]).mean(0)
    err = np.sqrt(np.mean((pred[:, ~known] - test[:, ~known]) ** 2))
    err_mean = np.sqrt(np.mean((mean[~known] - test[:, ~known]) ** 2))
    assert err < 0.8 * err_mean
