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


@pytest.fixture(scope="module")
def generative(data):
    X, Y = data
    return Retargeter(blend=False).fit(X[:20], Y[:20], X_unlabeled=X[20:80], Y_unlabeled=Y[80:])  # the solve alone


def test_blended_capture_completion_with_nothing_given_is_the_frames_retargeted_pose(data):
    X, Y = data
    r = Retargeter().fit(X[:20], Y[:20], X_unlabeled=X[20:80], Y_unlabeled=Y[80:])
    assert r.model_.blend_ is not None
    none = r.complete_pose(Y[40], np.zeros(DY, bool), markers=X[40])
    np.testing.assert_allclose(none, r.predict(X[40][None])[0], atol=1e-8)


def test_capture_completion_is_the_frames_map_with_the_given_fixed(generative, data):
    """With the frame's markers: the bounded MAP of that frame with lo = hi = the given values on the known
    channels (the source mapping's own solve); with nothing given it is the frame's retargeted pose."""
    from usdretarget.model.generative.source_map import solve_frames

    X, Y = data
    gen, st = generative.model_, generative.model_.standardizer_
    x = X[40].copy()
    x[3] = np.nan  # a hidden coordinate: not read
    known = np.zeros(DY, bool)
    known[[1, 4]] = True
    y = generative.complete_pose(Y[40], known, markers=x)
    np.testing.assert_array_equal(y[known], Y[40][known])
    yn_k = st.transform(Y[40][None])[0]
    lo, hi = gen.lower_.copy(), gen.upper_.copy()
    lo[known[st.active]] = hi[known[st.active]] = yn_k[known[st.active]]
    obs = np.isfinite(x)[None]
    ens = gen.map_  # the averaged maps: each map's bounded MAP, weighted as the source mapping weights them
    zn = sum(wk * solve_frames(np.where(obs, x, 0.0), obs, lm, gen.prior_, lo, hi) for lm, wk in zip(ens.maps, ens.weights))
    expect = st.inverse_transform(zn)[0]
    np.testing.assert_allclose(y[~known], expect[~known], atol=1e-8)
    none = generative.complete_pose(Y[40], np.zeros(DY, bool), markers=X[40])
    frame = sum(wk * solve_frames(X[40][None], None, lm, gen.prior_, gen.lower_, gen.upper_)
                for lm, wk in zip(ens.maps, ens.weights))
    np.testing.assert_allclose(none, st.inverse_transform(frame)[0], atol=1e-8)


def test_capture_completion_uses_the_capture(generative, data):
    """On held-out frames, the capture completion is closer to the truth than the completion from the given
    values alone, and both keep the given values."""
    X, Y = data
    known = np.zeros(DY, bool)
    known[[0]] = True
    test = range(20, 80)
    cap = np.array([generative.complete_pose(Y[t], known, markers=X[t]) for t in test])
    alone = np.array([generative.complete_pose(Y[t], known) for t in test])
    truth = Y[20:80]
    err = lambda p: np.sqrt(np.mean((p[:, ~known] - truth[:, ~known]) ** 2))  # noqa: E731
    assert err(cap) < 0.5 * err(alone)
    with pytest.raises(ValueError, match="markers must have shape"):
        generative.complete_pose(Y[0], known, markers=X[0][:5])
