"""The baselines' two normalisations: the paper's (one scalar per space, statistics over every frame of the
space) and the former per-column standardisation on the labels."""

import numpy as np
import pytest

pytest.importorskip("sklearn")

from usdretarget.model.baselines import (  # noqa: E402
    GPRBaseline,
    RidgeBaseline,
    SupervisedSGPLVM,
    SVRBaseline,
)


def _data(seed=0, l=15, u=60):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(l + u + 40, 3))
    X = Z @ rng.normal(size=(3, 8)) * np.r_[np.ones(6), 0.01, 0.01]  # two near-static coordinates
    X += rng.normal(scale=0.01, size=X.shape)
    Y = np.tanh(Z @ rng.normal(size=(3, 4)) * 0.5) * np.r_[1.0, 1.0, 30.0, 0.5]
    return X[:l], Y[:l], X[l:l + u], Y[l:l + u], X[l + u:], Y[l + u:]


def test_paper_statistics_come_from_every_frame_of_each_space_with_one_scalar():
    Xl, Yl, Xu, Yu, _, _ = _data()
    b = RidgeBaseline().fit(Xl, Yl, Xu, Yu)
    assert b.normalization == "paper"
    Xa, Ya = np.vstack([Xl, Xu]), np.vstack([Yl, Yu])
    np.testing.assert_allclose(b.x_scaler_.mean, Xa.mean(axis=0))
    np.testing.assert_allclose(b.x_scaler_.scale, Xa.std(axis=0).max())
    np.testing.assert_allclose(b.y_normalizer_.mean, Ya.mean(axis=0))
    np.testing.assert_allclose(b.y_normalizer_.scale, Ya.std(axis=0).max())


def test_unlabelled_frames_only_enter_the_statistics():
    """Ridge in the paper's form = ridge on the labelled pairs normalised by hand with the all-frame statistics."""
    from sklearn.linear_model import RidgeCV

    Xl, Yl, Xu, Yu, Xt, _ = _data()
    b = RidgeBaseline().fit(Xl, Yl, Xu, Yu)
    Xa, Ya = np.vstack([Xl, Xu]), np.vstack([Yl, Yu])
    mx, sx, my, sy = Xa.mean(0), Xa.std(0).max(), Ya.mean(0), Ya.std(0).max()
    r = RidgeCV(alphas=np.logspace(-4, 4, 17)).fit((Xl - mx) / sx, (Yl - my) / sy)
    np.testing.assert_allclose(b.predict(Xt), r.predict((Xt - mx) / sx) * sy + my, atol=1e-10)
    # statistics matter: without the unlabelled frames the fit is a different one
    assert not np.allclose(RidgeBaseline().fit(Xl, Yl).x_scaler_.mean, b.x_scaler_.mean)


def test_standardize_is_the_former_per_column_form():
    from sklearn.linear_model import RidgeCV
    from sklearn.preprocessing import StandardScaler

    Xl, Yl, Xu, Yu, Xt, _ = _data()
    b = RidgeBaseline(normalization="standardize").fit(Xl, Yl, Xu, Yu)  # unlabelled ignored
    sc = StandardScaler().fit(Xl)
    r = RidgeCV(alphas=np.logspace(-4, 4, 17)).fit(sc.transform(Xl), Yl)
    np.testing.assert_allclose(b.predict(Xt), r.predict(sc.transform(Xt)), atol=1e-10)


@pytest.mark.parametrize("cls", [RidgeBaseline, GPRBaseline, SVRBaseline])
def test_paper_form_predicts_sensibly_and_keeps_constant_targets(cls):
    """Two coordinates barely move: standardising them on few labels amplifies their noise; the paper's single
    scalar keeps them small.  Both forms predict sensibly; shapes and constant target columns hold."""
    Xl, Yl, Xu, Yu, Xt, Yt = _data(l=12)
    Yl = np.c_[Yl, np.full(len(Yl), 2.5)]
    Yu = np.c_[Yu, np.full(len(Yu), 2.5)]
    kw = {"cv": 3} if cls is SVRBaseline else {}
    P = cls(**kw).fit(Xl, Yl, Xu, Yu).predict(Xt)
    assert P.shape == (len(Xt), 5)
    np.testing.assert_allclose(P[:, -1], 2.5)
    spread = Yt.std(axis=0)
    assert np.all(np.sqrt(np.mean((P[:, :4] - Yt) ** 2, axis=0)) < 1.2 * spread)


def test_supervised_sgplvm_paper_statistics_and_no_unlabelled_training():
    Xl, Yl, Xu, Yu, Xt, _ = _data()
    s = SupervisedSGPLVM(latent_dim=2, mode="independent", random_state=0, max_iter=30).fit(Xl, Yl, Xu, Yu)
    assert s.normalization == "paper" and s.model_.n_x == 0 and s.model_.n_y == 0
    Xa = np.vstack([Xl, Xu])
    np.testing.assert_allclose(s.normalizer_x_.mean, Xa.mean(axis=0))
    np.testing.assert_allclose(s.normalizer_x_.scale, Xa.std(axis=0).max())
    old = SupervisedSGPLVM(latent_dim=2, mode="independent", random_state=0, max_iter=30,
                           normalization="standardize").fit(Xl, Yl, Xu, Yu)
    np.testing.assert_allclose(old.normalizer_x_.mean, Xl.mean(axis=0))
    assert s.predict(Xt).shape == (len(Xt), Yl.shape[1])


@pytest.mark.parametrize("cls", [RidgeBaseline, GPRBaseline, SVRBaseline, SupervisedSGPLVM])
def test_bad_normalization_and_unlabelled_width(cls):
    Xl, Yl, Xu, Yu, _, _ = _data()
    kw = {"latent_dim": 2} if cls is SupervisedSGPLVM else {}
    with pytest.raises(ValueError, match="normalization"):
        cls(normalization="zscore", **kw).fit(Xl, Yl)
    with pytest.raises(ValueError, match="X_unlabeled"):
        cls(**kw).fit(Xl, Yl, Xu[:, :-1], Yu)
