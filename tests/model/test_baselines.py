"""Baselines: same fit/predict interface, sensible on problems they should solve."""

import numpy as np
import pytest

pytest.importorskip("sklearn")

from usdretarget.model.baselines import GPRBaseline, RidgeBaseline, SupervisedSGPLVM, SVRBaseline  # noqa: E402


def _smooth(seed=0, n=40, dx=6, dy=3):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, (n + 50, dx))
    W = rng.normal(size=(dx, dy))
    Y = np.sin(X @ W)
    return X[:n], Y[:n], X[n:], Y[n:]


def test_ridge_is_exact_on_a_linear_problem():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(30, 5))
    W = rng.normal(size=(5, 2))
    Y = X @ W + 3.0
    b = RidgeBaseline().fit(X, Y)
    Xt = rng.normal(size=(10, 5))
    np.testing.assert_allclose(b.predict(Xt), Xt @ W + 3.0, atol=1e-2)
    assert b.alpha_ <= 1e-2


@pytest.mark.parametrize("normalization", ["paper", "standardize"])
@pytest.mark.parametrize("cls", [GPRBaseline, SVRBaseline])
def test_nonlinear_baselines_beat_ridge(cls, normalization):
    Xl, Yl, Xt, Yt = _smooth(n=80)
    b = cls(normalization=normalization).fit(Xl, Yl)
    Y = b.predict(Xt)
    assert Y.shape == Yt.shape
    e = np.sqrt(np.mean((Y - Yt) ** 2))
    e_ridge = np.sqrt(np.mean((RidgeBaseline(normalization=normalization).fit(Xl, Yl).predict(Xt) - Yt) ** 2))
    assert e < e_ridge


def test_supervised_sgplvm_uses_no_unlabelled_data_and_no_prior():
    rng = np.random.default_rng(2)
    th = rng.uniform(0, 2 * np.pi, 30)
    X = np.c_[np.cos(th), np.sin(th), np.cos(2 * th)]
    Y = np.c_[np.sin(th + 1), np.cos(3 * th)]
    s = SupervisedSGPLVM(latent_dim=2, mode="independent", random_state=0).fit(X[:20], Y[:20], X, Y)
    assert s.model_.n_x == 0 and s.model_.n_y == 0 and s.prior_ is None
    assert s.model_.info["supervised"] is True
    Yh = s.predict(X[20:])
    assert Yh.shape == (10, 2) and np.sqrt(np.mean((Yh - Y[20:]) ** 2)) < 0.5
    with pytest.raises(ValueError, match="auto"):
        SupervisedSGPLVM(latent_dim="auto").fit(X, Y)


def test_interface_errors():
    Xl, Yl, Xt, _ = _smooth()
    with pytest.raises(ValueError, match="not fitted"):
        RidgeBaseline().predict(Xt)
    b = RidgeBaseline().fit(Xl, Yl)
    with pytest.raises(ValueError, match="X"):
        b.predict(Xt[:, :-1])
    with pytest.raises(ValueError, match="X_l and Y_l"):
        RidgeBaseline().fit(Xl, Yl[:-1])
    with pytest.raises(ValueError, match="X_l"):
        SVRBaseline().fit(np.where(Xl > 0.9, np.nan, Xl), Yl)
