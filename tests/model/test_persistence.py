"""Save/load of a fitted Retargeter: flat arrays, npz, identical predictions after the round trip."""

import json

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.model.baselines import SupervisedSGPLVM
from usdretarget.model.retargeter import FORMAT_VERSION


def _data(seed=0):
    rng = np.random.default_rng(seed)
    W, V = rng.normal(size=(2, 12)), rng.normal(size=(2, 5))
    th = np.cumsum(rng.uniform(0.02, 0.06, 200))
    Z = np.c_[np.sin(th), np.cos(0.6 * th)]
    X = np.sin(Z @ W) + 0.01 * rng.normal(size=(200, 12))
    Y = np.tanh(Z @ V)
    Yu = np.tanh(rng.normal(size=(120, 2)) @ V)
    lab = np.arange(5, 200, 20)
    return X[lab], Y[lab], X, Yu, X[::3]


@pytest.fixture(scope="module")
def fitted():
    Xl, Yl, Xu, Yu, _ = _data()
    names_x = [f"m{i // 3}.{'xyz'[i % 3]}" for i in range(12)]
    return Retargeter(config="sgplvm", latent_dim=2, sigma_t=np.inf, random_state=0).fit(
        Xl, Yl, Xu, Yu, source_names=names_x, target_names=list("abcde"), labeled_index_x=np.arange(5, 200, 20)
    )


def test_to_arrays_is_flat_and_json_friendly(fitted):
    d = fitted.to_arrays()
    assert d["format_version"] == FORMAT_VERSION
    for k, v in d.items():
        assert isinstance(k, str)
        assert isinstance(v, (np.ndarray, float, int, str)), (k, type(v))
        if isinstance(v, np.ndarray):
            assert v.dtype != object, k
    assert json.loads(d["params_json"])["latent_dim"] == 2
    assert tuple(d["norm_y.names"]) == tuple("abcde")


@pytest.mark.parametrize("mode", ["online", "offline", "independent"])
def test_round_trip_gives_identical_predictions(fitted, tmp_path, mode):
    *_, Xt = _data()
    Xt = Xt.copy()
    Xt[10:15, :3] = np.nan
    fitted.set_params(mode=mode)
    try:
        ref = fitted.predict(Xt)
        ref_std = fitted.predict_std(Xt)
        back = Retargeter.from_arrays(fitted.to_arrays())
        np.testing.assert_array_equal(back.predict(Xt), ref)
        path = fitted.save(tmp_path / "model")
        assert path.suffix == ".npz" and path.exists()
        loaded = Retargeter.load(path)
        np.testing.assert_array_equal(loaded.predict(Xt), ref)
        np.testing.assert_array_equal(loaded.predict_std(Xt), ref_std)
        assert loaded.normalizer_x_.names == fitted.normalizer_x_.names
        assert loaded.mode == mode and np.all(np.isinf(loaded.sigma_t_))
        known = np.array([True, False, False, True, False])
        np.testing.assert_array_equal(loaded.complete_pose(np.array([0.2, 0, 0, -0.1, 0]), known),
                                      fitted.complete_pose(np.array([0.2, 0, 0, -0.1, 0]), known))
    finally:
        fitted.set_params(mode="online")


def test_supervised_round_trip(tmp_path):
    Xl, Yl, _, _, Xt = _data(1)
    s = SupervisedSGPLVM(latent_dim=2, mode="independent", random_state=0).fit(Xl, Yl)
    loaded = SupervisedSGPLVM.load(s.save(tmp_path / "sup.npz"))
    assert isinstance(loaded, SupervisedSGPLVM)
    np.testing.assert_array_equal(loaded.predict(Xt), s.predict(Xt))


def test_bad_files(fitted, tmp_path):
    d = fitted.to_arrays()
    d["format_version"] = FORMAT_VERSION + 1
    with pytest.raises(ValueError, match="format_version"):
        Retargeter.from_arrays(d)
    with pytest.raises(ValueError, match="format_version"):
        Retargeter.from_arrays({"model.Z": np.zeros((2, 2))})
    with pytest.raises(ValueError, match="does not exist"):
        Retargeter.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="not fitted"):
        Retargeter().to_arrays()
