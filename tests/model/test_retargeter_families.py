"""Retargeter's two model families behind one API: the generative default and the shared GPLVM by name."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget.model.generative import GenerativeRetargeter
from usdretarget.model.generative import map_source, posterior_covariance
from usdretarget.model.generative.target_map import map_variance
from usdretarget.model.retargeter import DEFAULT_CONFIG, PAPER_CONFIG, Retargeter
from usdretarget.model.sgplvm import SharedGPLVM

DY, DX, N = 5, 18, 90


def _data(seed=0):
    """A smooth shot: weights in [0, 1] (one constant channel), markers linear in them plus a little noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / 30.0
    phase = rng.uniform(0, 2 * np.pi, DY)
    Y = 0.5 + 0.45 * np.sin(2 * np.pi * (0.3 + 0.2 * np.arange(DY)) * t[:, None] + phase)
    Y[:, 3] = 0.25  # constant channel
    A = rng.normal(size=(DY, DX))
    X = Y @ A + 0.002 * rng.normal(size=(N, DX))
    return X, Y


@pytest.fixture(scope="module")
def data():
    return _data()


def _fit(config, data, **kw):
    X, Y = data
    extra = {"max_iter": 40} if config in ("sgplvm", "paper") else {}
    return Retargeter(config=config, random_state=0, **extra, **kw).fit(
        X[::9][:8], Y[::9][:8], X, Y[::2], target_names=[f"w{i}" for i in range(DY)])


@pytest.fixture(scope="module", params=["generative", "sgplvm"])
def fitted(request, data):
    return _fit(request.param, data)


def _shot(data):
    X = data[0][20:60].copy()
    X[5:12, :6] = np.nan  # two markers hidden for a while
    X[15] = np.nan  # a fully-missing frame
    return X


def test_default_is_generative(data):
    assert DEFAULT_CONFIG == "generative"
    r = Retargeter(random_state=0).fit(data[0][:8], data[1][:8], data[0], data[1])
    assert r.family_ == "generative" and isinstance(r.model_, GenerativeRetargeter)
    assert "generative" in Retargeter.__doc__ and "DEFAULT_CONFIG" in Retargeter.__doc__


@pytest.mark.parametrize("config", ["paper", "sgplvm", {"base": "sgplvm", "latent_dim": 3}])
def test_named_gplvm_configs(config, data):
    r = _fit(config, data)
    assert r.family_ == "sgplvm" and isinstance(r.model_, SharedGPLVM)
    if config == "paper":
        assert r.settings_["n_neighbors"] == PAPER_CONFIG["n_neighbors"]
        assert r.settings_["theta3_max"] == PAPER_CONFIG["theta3_max"]
    if isinstance(config, dict):
        assert r.latent_dim_ == 3


def test_foreign_settings_raise(data):
    X, Y = data
    with pytest.raises(ValueError, match="latent_dim=4.*config='sgplvm'"):
        Retargeter(latent_dim=4).fit(X[:8], Y[:8])
    with pytest.raises(ValueError, match="pose_prior_weight"):
        Retargeter(config="sgplvm", pose_prior_weight=2.0).fit(X[:8], Y[:8])
    with pytest.raises(ValueError, match="config"):
        Retargeter(config="nope").fit(X[:8], Y[:8])
    with pytest.raises(ValueError, match="unknown"):
        Retargeter(config={"base": "generative", "bogus": 1}).fit(X[:8], Y[:8])


def test_generative_dict_overrides(data):
    X, Y = data
    r = Retargeter(config={"noise": 1e-4, "tau": 10.0}).fit(X[:8], Y[:8], X, Y)
    assert r.model_.noise_ == 1e-4 and r.model_.tau_ == 10.0


def test_whole_api(fitted, data):
    r = fitted
    X = _shot(data)
    T = X.shape[0]
    Y = r.predict(X)
    assert Y.shape == (T, DY) and np.all(np.isfinite(Y))
    np.testing.assert_allclose(Y[:, 3], 0.25)
    Y2, S = r.predict(X, return_std=True)
    np.testing.assert_array_equal(Y, Y2)
    assert S.shape == (T, DY) and np.all(S >= 0) and np.all(S[:, 3] == 0) and np.all(S[:, [0, 1, 2, 4]] > 0)
    Z, Xc = r.map_source(X)
    assert Z.shape == (T, r.latent_dim_) and Xc.shape == X.shape and np.all(np.isfinite(Xc))
    Ym, var = r.map_target(Z, return_var=True)
    assert var.shape == (T,) and np.all(var > 0)
    np.testing.assert_allclose(Ym, Y, atol=1e-12)
    # observed= and a NaN mask mean the same; masked values are never read
    O = ~np.isnan(X)
    np.testing.assert_array_equal(r.predict(np.where(O, X, 1e30), observed=O), Y)
    times = np.arange(T) / 30.0
    # the GPLVM's iterative filter converges to its tolerance either way; the generative MAP is exact
    np.testing.assert_allclose(r.predict(X, times=times), Y, atol=1e-12 if r.family_ == "generative" else 1e-3)
    with pytest.raises(ValueError):
        r.predict(X[:, :-1])
    with pytest.raises(ValueError):
        r.predict(np.full_like(X, np.nan))


def test_modes(fitted, data):
    """online is causal, independent maps each frame alone, offline smooths the whole shot."""
    X = _shot(data)
    pred = {}
    try:
        for mode in ("online", "offline", "independent"):
            fitted.set_params(mode=mode)
            pred[mode] = fitted.predict(X)
            assert pred[mode].shape == (X.shape[0], DY) and np.all(np.isfinite(pred[mode]))
        clean = data[0][20:60]
        later = clean.copy()
        later[25:] = clean[25:][::-1]  # change the future only
        fitted.set_params(mode="online")
        np.testing.assert_allclose(fitted.predict(later)[:25], fitted.predict(clean)[:25], rtol=0, atol=1e-9)
        fitted.set_params(mode="independent")
        rows = np.array([3, 30, 16, 22])  # observed frames, any order
        tol = 1e-9 if fitted.family_ == "generative" else 1e-4  # the GPLVM: batched solver tolerance
        np.testing.assert_allclose(fitted.predict(X[rows]), pred["independent"][rows], rtol=0, atol=tol)
        fitted.set_params(mode="offline")
        if fitted.family_ == "generative":  # σ_t: inf is no temporal term at all, a small one smooths hard
            fitted.set_params(temporal_sigma=np.inf)
            np.testing.assert_array_equal(fitted.predict(X), pred["online"])
            fitted.set_params(temporal_sigma=0.3)
            pred["offline"] = fitted.predict(X)
    finally:
        fitted.set_params(mode="online")
        if fitted.family_ == "generative":
            fitted.set_params(temporal_sigma=30.0)
    rough = {m: np.sum(np.diff(pred[m], axis=0) ** 2) for m in pred}
    assert rough["offline"] < 0.95 * rough["online"]


def test_accuracy_on_clean_frames(fitted, data):
    X, Y = data
    err = np.sqrt(np.mean((fitted.predict(X[30:60]) - Y[30:60]) ** 2))
    assert err < 0.5 * np.std(Y[:, [0, 1, 2, 4]])


def test_complete_pose_keeps_given(fitted, data):
    y = data[1][40]
    known = np.array([True, False, False, True, False])
    out = fitted.complete_pose(y, known)
    assert out.shape == (DY,)
    np.testing.assert_array_equal(out[known], y[known])
    assert np.all(np.isfinite(out))
    out_all = fitted.complete_pose(y, np.ones(DY, bool))
    np.testing.assert_array_equal(out_all, y)


def test_generative_complete_pose_is_gaussian_conditional(data):
    r = _fit("generative", data)
    st, pr = r.model_.standardizer_, r.model_.prior_
    y = data[1][40]
    known = np.array([True, False, False, True, False])
    out = r.complete_pose(y, known)
    zk = st.transform(y[None])[0]
    ka = known[st.active]
    C = pr.cov
    u, k = ~ka, ka
    cond = pr.mean[u] + C[np.ix_(u, k)] @ np.linalg.solve(C[np.ix_(k, k)], zk[k] - pr.mean[k])
    lo, hi = r.model_.lower_[u], r.model_.upper_[u]
    assert np.all((cond > lo) & (cond < hi)), "test pose should condition inside the seen range"
    z = zk.copy()
    z[u] = cond
    np.testing.assert_allclose(out, st.inverse_transform(z[None])[0], atol=1e-9)
    # far outside: the completion stays inside the seen range of every channel
    far = np.where(known, 50.0, 0.0)
    out_far = r.complete_pose(far, known)
    lo_y, hi_y = (st.inverse_transform(b[None])[0] for b in (r.model_.lower_, r.model_.upper_))
    assert np.all(out_far[~known] >= lo_y[~known] - 1e-9) and np.all(out_far[~known] <= hi_y[~known] + 1e-9)


def test_generative_semantics(data):
    """Z is the standardised target; X_clean = W Z + b; the std is the Laplace posterior's; modes map onto
    GenerativeRetargeter's options."""
    r = _fit("generative", data, blend=False)  # the generative poses alone (the blend moves Z, not X_clean)
    gen, st = r.model_, r.model_.standardizer_
    X = _shot(data)
    Z, Xc = r.map_source(X)
    assert r.latent_dim_ == int(st.active.sum()) == DY - 1
    np.testing.assert_allclose(Z, st.transform(r.predict(X)), atol=1e-12)
    np.testing.assert_allclose(Xc, Z @ gen.map_.W.T + gen.map_.b, atol=1e-12)
    # observed markers denoised: close to the input where seen
    O = ~np.isnan(X)
    assert np.sqrt(np.mean((Xc[O] - X[O]) ** 2)) < 0.1 * np.std(X[O])
    # std = sqrt(diag(H^-1) + the maps' own variance) x scale, H from the frames' own marker precisions
    res = map_source(gen, np.where(O, X, 0.0), O, times_s=np.arange(X.shape[0]) / 30.0)
    cov = posterior_covariance(gen, res.weights)
    var = np.diagonal(cov, axis1=1, axis2=2) + gen.map_.map_weight * gen.map_.scale * map_variance(gen, res.Z, res.weights)
    _, S = r.predict(X, return_std=True)
    np.testing.assert_allclose(S[:, st.active], np.sqrt(var) * st.scale[st.active])
    assert np.all(S[15, st.active] > S[0, st.active])  # a fully-missing frame is less certain
    # modes vs GenerativeRetargeter's options (same fitted state)
    for mode, opts in (("online", {"hidden": "walk"}), ("independent", {"hidden": "drop"}),
                       ("offline", {"hidden": "walk", "temporal_sigma": r.temporal_sigma})):
        g = GenerativeRetargeter.from_arrays(gen.to_arrays())
        for k, v in opts.items():
            setattr(g, k, v)
        r.set_params(mode=mode)
        np.testing.assert_allclose(r.predict(X), g.predict(X), atol=1e-10)
    r.set_params(mode="online")


def test_determinism(data):
    for config in ("generative", "sgplvm"):
        X = _shot(data)
        a, b = _fit(config, data), _fit(config, data)
        np.testing.assert_array_equal(a.predict(X), b.predict(X))


def test_round_trip(fitted, data, tmp_path):
    X = _shot(data)
    Y, S = fitted.predict(X, return_std=True)
    d = fitted.to_arrays()
    assert d["family"] == fitted.family_
    for r2 in (Retargeter.from_arrays(d), Retargeter.load(fitted.save(tmp_path / "m.npz"))):
        assert r2.family_ == fitted.family_ and type(r2.model_) is type(fitted.model_)
        Y2, S2 = r2.predict(X, return_std=True)
        np.testing.assert_array_equal(Y2, Y)
        np.testing.assert_array_equal(S2, S)
        np.testing.assert_array_equal(r2.complete_pose(data[1][3], np.arange(DY) < 2),
                                      fitted.complete_pose(data[1][3], np.arange(DY) < 2))
        assert r2.normalizer_y_.names == fitted.normalizer_y_.names


def test_usd_model_layer_round_trip(fitted, data, tmp_path):
    pytest.importorskip("pxr")
    from usdretarget.usd.model_io import load_retargeter, save_retargeter

    X = _shot(data)
    path = save_retargeter(tmp_path / "model.usda", fitted, input_hash="0" * 64, meters_per_unit=1.0)
    r2 = load_retargeter(path, meters_per_unit=1.0)
    assert r2.family_ == fitted.family_
    np.testing.assert_array_equal(r2.predict(X), fitted.predict(X))
    np.testing.assert_array_equal(r2.predict_std(X), fitted.predict_std(X))


def test_old_sgplvm_dict_without_family_loads(data):
    r = _fit("sgplvm", data)
    d = r.to_arrays()
    d.pop("family")
    r2 = Retargeter.from_arrays(d)
    np.testing.assert_array_equal(r2.predict(data[0][:10]), r.predict(data[0][:10]))
