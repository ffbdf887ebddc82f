"""Retargeter: exact chaining of the step functions, determinism, semi- vs supervised, defaults, errors."""

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.model import (
    align_init,
    build_lle_prior,
    map_source,
    map_target,
    normalize,
    select_unlabeled,
    train,
)
from usdretarget.model.retargeter import DEFAULT_SIGMA_T_N
from usdretarget.model.sgplvm import estimator as retargeter_module
from usdretarget.model.baselines import SupervisedSGPLVM


def loop_problem(seed=0, n_lab=10, dx=30, dy=10, noise=0.01, n_test=100):
    """Data on a closed 1-D loop: X and Y are different periodic functions of one angle.  A few labels cannot
    pin the loop down; the unlabelled performance (in temporal order) and unlabelled poses can."""
    rng = np.random.default_rng(seed)
    fxf, fxp = rng.integers(1, 3, dx), rng.uniform(0, 2 * np.pi, dx)
    fyf, fyp = rng.integers(1, 4, dy), rng.uniform(0, 2 * np.pi, dy)
    fx = lambda th: np.sin(th[:, None] * fxf + fxp)  # noqa: E731
    fy = lambda th: np.sin(th[:, None] * fyf + fyp)  # noqa: E731
    th_seq = np.cumsum(rng.uniform(0.02, 0.06, 400)) % (2 * np.pi)
    Xu = fx(th_seq) + noise * rng.normal(size=(400, dx))
    Yu = fy(rng.uniform(0, 2 * np.pi, 300))
    th_l = rng.uniform(0, 2 * np.pi, n_lab)
    Xl = fx(th_l) + noise * rng.normal(size=(n_lab, dx))
    Yl = fy(th_l)
    th_t = np.cumsum(np.full(n_test, 0.04))
    return Xl, Yl, Xu, Yu, fx(th_t) + noise * rng.normal(size=(n_test, dx)), fy(th_t)


@pytest.fixture(scope="module")
def data():
    return loop_problem()


@pytest.fixture(scope="module")
def fitted(data):
    Xl, Yl, Xu, Yu, _, _ = data
    return Retargeter(config="sgplvm", latent_dim=2, random_state=0).fit(Xl, Yl, Xu, Yu)


def test_fit_equals_the_steps_chained_by_hand(data, fitted):
    Xl, Yl, Xu, Yu, Xt, _ = data
    l = Xl.shape[0]
    seeds = [int(s) for s in np.random.default_rng(0).integers(0, 2**31 - 1, size=4)]
    Xn_pool, nx = normalize(np.vstack([Xl, Xu]))
    Yn_pool, ny = normalize(np.vstack([Yl, Yu]))
    ix = select_unlabeled(Xn_pool[l:], n_samples=100, reference=Xn_pool[:l], random_state=seeds[0])
    iy = select_unlabeled(Yn_pool[l:], n_samples=100, reference=Yn_pool[:l], random_state=seeds[1])
    Xn_all = np.vstack([Xn_pool[:l], Xn_pool[l:][ix]])
    Yn_all = np.vstack([Yn_pool[:l], Yn_pool[l:][iy]])
    prior = build_lle_prior(Xn_all, Yn_all, l, n_neighbors=8)
    Z0 = align_init(prior, 2, random_state=seeds[2])
    model = train(Xn_all, Yn_all, Z0, n_labeled=l, prior=prior, theta3_max=1e4)
    np.testing.assert_array_equal(fitted.unlabeled_index_x_, ix)
    np.testing.assert_array_equal(fitted.unlabeled_index_y_, iy)
    np.testing.assert_array_equal(fitted.Z0_, Z0)
    np.testing.assert_array_equal(fitted.model_.Z, model.Z)
    np.testing.assert_array_equal(fitted.model_.theta_x, model.theta_x)
    np.testing.assert_array_equal(fitted.model_.theta_y, model.theta_y)
    # predict = map_source -> map_target -> inverse normalisation, with the documented defaults
    r = map_source(model, nx.transform(Xt), mode="online", sigma_c=np.sqrt(1 / model.theta_x[2]),
                   sigma_t=DEFAULT_SIGMA_T_N)
    np.testing.assert_array_equal(fitted.predict(Xt), ny.inverse_transform(map_target(model, r.Z)))


def test_fixed_random_state_is_reproducible(data, fitted):
    Xl, Yl, Xu, Yu, Xt, _ = data
    again = Retargeter(config="sgplvm", latent_dim=2, random_state=0).fit(Xl, Yl, Xu, Yu)
    np.testing.assert_array_equal(again.model_.Z, fitted.model_.Z)
    np.testing.assert_array_equal(again.predict(Xt), fitted.predict(Xt))


def test_semi_supervised_beats_supervised_with_few_labels():
    for seed in (0, 3):
        Xl, Yl, Xu, Yu, Xt, Yt = loop_problem(seed=seed, n_lab=10)
        semi = Retargeter(config="sgplvm", latent_dim=2, mode="independent", random_state=0).fit(Xl, Yl, Xu, Yu)
        sup = SupervisedSGPLVM(latent_dim=2, mode="independent", random_state=0).fit(Xl, Yl)
        e_semi = np.sqrt(np.mean((semi.predict(Xt) - Yt) ** 2))
        e_sup = np.sqrt(np.mean((sup.predict(Xt) - Yt) ** 2))
        assert e_semi < 0.5 * e_sup, (seed, e_semi, e_sup)


def test_modes_missing_markers_and_outputs(data, fitted):
    _, _, _, _, Xt, Yt = data
    obs = np.ones_like(Xt, dtype=bool)
    obs[20:40, :6] = False
    obs[50] = False  # one frame lost entirely
    Xm = np.where(obs, Xt, np.nan)
    for mode in ("online", "offline"):
        r = Retargeter(**{**fitted.get_params(), "mode": mode})
        fitted.set_params(mode=mode)
        Y = fitted.predict(Xm)
        assert Y.shape == Yt.shape and np.all(np.isfinite(Y))
        assert np.sqrt(np.mean((Y - Yt) ** 2)) < 0.1
        Z, Xc = fitted.map_source(Xm)
        assert Z.shape == (Xt.shape[0], 2) and Xc.shape == Xt.shape
        assert np.sqrt(np.mean((Xc - Xt)[~obs] ** 2)) < 0.1
        assert r.mode == mode
    fitted.set_params(mode="online")
    Y, var, std = fitted.map_target(Z, return_var=True, return_std=True)
    assert var.shape == (Xt.shape[0],) and std.shape == Yt.shape
    np.testing.assert_allclose(std, np.sqrt(var)[:, None] * fitted.normalizer_y_.scale[None, :])
    Y2, std2 = fitted.predict(Xm, return_std=True)
    np.testing.assert_array_equal(std2, fitted.predict_std(Xm))


def test_constant_columns_are_predicted_as_their_constant():
    Xl, Yl, Xu, Yu, Xt, _ = loop_problem(seed=1, n_test=20)
    add_const = lambda A, c: np.hstack([A, np.full((A.shape[0], 1), c)])  # noqa: E731
    r = Retargeter(config="sgplvm", latent_dim=2, per_column_y=True, random_state=0).fit(
        add_const(Xl, 0.5), add_const(Yl, 7.0), add_const(Xu, 0.5), add_const(Yu, 7.0)
    )
    assert r.normalizer_x_.constant[-1] and r.normalizer_y_.constant[-1]
    Y, std = r.predict(add_const(Xt, 0.5), return_std=True)
    assert np.all(Y[:, -1] == 7.0) and np.all(std[:, -1] == 0)
    assert np.all(np.std(std[:, :-1], axis=1) > 0)  # per-column scaling gives a per-parameter std
    Z, Xc = r.map_source(add_const(Xt, 0.5))
    assert np.all(Xc[:, -1] == 0.5)


def test_complete_pose_keeps_values(data, fitted):
    _, Yl, _, _, _, _ = data
    known = np.zeros(Yl.shape[1], dtype=bool)
    known[[0, 3, 7]] = True
    values = np.where(known, Yl[2], np.nan)
    y = fitted.complete_pose(values, known)
    np.testing.assert_array_equal(y[known], values[known])
    assert np.sqrt(np.mean((y - Yl[2]) ** 2)) < 0.2


def test_config_paper_and_defaults():
    Xl, Yl, Xu, Yu, _, _ = loop_problem(seed=2)
    r = Retargeter(latent_dim=2, theta3_max=50.0, per_column_y=True, config="paper", random_state=0).fit(Xl, Yl, Xu, Yu)
    assert r.latent_dim_ == 8 and r.settings_["theta3_max"] == 1e8 and not r.normalizer_y_.scale.std() > 0
    assert r.model_.info["theta3_max"] == 1e8
    r2 = Retargeter(config={"base": "sgplvm", "theta3_max": 50.0}, latent_dim=2, random_state=0).fit(Xl, Yl, Xu, Yu)
    assert r2.model_.theta_x[2] <= 50.0 + 1e-9
    doc = Retargeter.__doc__
    for default in ("latent_dim=8", "n_neighbors=8", 'mode="online"', "sigma_c=None", "theta3_max=1e4"):
        assert default in doc
    with pytest.raises(ValueError, match="config"):
        Retargeter(config="fast").fit(Xl, Yl)
    with pytest.raises(ValueError, match="mode"):
        Retargeter(mode="smooth").fit(Xl, Yl)


def test_auto_latent_dim_and_neighbors(monkeypatch):
    monkeypatch.setattr(retargeter_module, "AUTO_LATENT_DIMS", (1, 2))
    monkeypatch.setattr(retargeter_module, "AUTO_NEIGHBORS", (6, 8))
    Xl, Yl, Xu, Yu, Xt, Yt = loop_problem(seed=0, n_lab=12)
    r = Retargeter(config="sgplvm", latent_dim="auto", n_neighbors="auto", n_unlabeled=60, max_iter=80, random_state=0)
    r.fit(Xl, Yl, Xu, Yu)
    res = r.cv_results_
    assert set(res["latent_dim"]) == {1, 2} and set(res["n_neighbors"]) == {6, 8}
    assert r.latent_dim_ == min(res["latent_dim"], key=res["latent_dim"].get)
    assert r.n_neighbors_ == min(res["n_neighbors"], key=res["n_neighbors"].get)
    assert r.model_.Z.shape[1] == r.latent_dim_


def test_input_errors(data, fitted):
    Xl, Yl, Xu, Yu, Xt, _ = data
    bad = Xl.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="X_l"):
        Retargeter().fit(bad, Yl)
    bad = Yl.copy()
    bad[1, 1] = np.inf
    with pytest.raises(ValueError, match="Y_l"):
        Retargeter().fit(Xl, bad)
    with pytest.raises(ValueError, match="X_l and Y_l"):
        Retargeter().fit(Xl, Yl[:-1])
    with pytest.raises(ValueError, match="X_unlabeled"):
        Retargeter().fit(Xl, Yl, Xu[:, :-1])
    with pytest.raises(ValueError, match="Y_unlabeled"):
        Retargeter().fit(Xl, Yl, Xu, Yu[:, :-1])
    with pytest.raises(ValueError, match="n_neighbors"):
        Retargeter(config="sgplvm", latent_dim=2, n_neighbors=20).fit(Xl, Yl)  # 10 labels, no unlabelled data
    with pytest.raises(ValueError, match="not fitted"):
        Retargeter().predict(Xt)
    with pytest.raises(ValueError, match="X must have"):
        fitted.predict(Xt[:, :-1])
    with pytest.raises(ValueError, match="observed"):
        fitted.predict(Xt, np.ones((Xt.shape[0], Xt.shape[1] - 1), dtype=bool))
    with pytest.raises(ValueError, match="observed"):
        fitted.predict(np.full_like(Xt, np.nan))
    bad = Xt.copy()
    bad[5, 5] = np.nan
    with pytest.raises(ValueError, match="X contains"):
        fitted.predict(bad, np.ones_like(Xt, dtype=bool))
    with pytest.raises(ValueError, match="times"):
        fitted.predict(Xt, times=np.zeros(Xt.shape[0]))
    with pytest.raises(ValueError, match="times must have"):
        fitted.predict(Xt, times=np.arange(3.0))
