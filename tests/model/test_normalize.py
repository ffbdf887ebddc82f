import logging

import numpy as np
import pytest

from usdretarget.model.normalize import Normalizer, normalize


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 4)) * [1.0, 10.0, 0.1, 3.0] + [5.0, -2.0, 0.0, 1.0]
    return X


def test_shared_scale_is_sqrt_of_largest_column_variance(data):
    Xn, nz = normalize(data)
    assert np.allclose(Xn.mean(axis=0), 0, atol=1e-12)
    assert np.isclose(Xn.var(axis=0).max(), 1.0)
    assert np.allclose(nz.scale, nz.scale[0])  # one scale: the geometry between columns is kept
    assert np.isclose(nz.scale[0], data.std(axis=0).max())
    assert np.allclose(nz.inverse_transform(Xn), data)


def test_per_column_scale(data):
    Xn, nz = normalize(data, per_column=True)
    assert np.allclose(Xn.std(axis=0), 1.0)
    assert np.allclose(nz.scale, data.std(axis=0))
    assert np.allclose(nz.inverse_transform(nz.transform(data)), data)


def test_constant_columns_set_aside_with_named_warning(data, caplog):
    X = np.hstack([data[:, :2], np.full((50, 1), 7.5), data[:, 2:]])
    names = ["a", "b", "jawLocked", "c", "d"]
    with caplog.at_level(logging.WARNING, logger="usdretarget.model.normalize"):
        Xn, nz = normalize(X, names=names)
    assert "jawLocked" in caplog.text and "a," not in caplog.text
    assert Xn.shape == (50, 4) and nz.n_active == 4
    assert nz.constant.tolist() == [False, False, True, False, False]
    assert nz.active_names == ("a", "b", "c", "d")
    back = nz.inverse_transform(Xn)
    assert back.shape == X.shape and np.allclose(back, X)
    assert np.all(back[:, 2] == 7.5)
    std = nz.inverse_transform_std(np.ones((3, 4)))
    assert std.shape == (3, 5) and np.all(std[:, 2] == 0) and np.allclose(std[:, 0], nz.scale[0])


def test_every_column_constant_is_an_error():
    with pytest.raises(ValueError, match="every one of its 3 column"):
        normalize(np.ones((10, 3)))


def test_nan_is_an_error_naming_x(data):
    data[3, 1] = np.nan
    with pytest.raises(ValueError, match="X contains"):
        normalize(data)


def test_transform_noise_units(data):
    _, nz = normalize(data)
    s = nz.transform_noise(0.5)
    assert s.shape == (4,) and np.allclose(s, 0.5 / nz.scale[0])
    assert np.allclose(nz.transform_noise(np.full(4, 0.5)), s)
    with pytest.raises(ValueError, match="sigma"):
        nz.transform_noise(np.ones(3))


def test_transform_passes_nan_and_checks_width(data):
    _, nz = normalize(data)
    Xq = data[:2].copy()
    Xq[0, 0] = np.nan
    out = nz.transform(Xq)
    assert np.isnan(out[0, 0]) and np.isfinite(out[1]).all()
    assert nz.transform(data[0]).shape == (4,)
    with pytest.raises(ValueError, match="X must have 4 column"):
        nz.transform(data[:, :3])
    with pytest.raises(ValueError, match="Xn must have 4 column"):
        nz.inverse_transform(np.zeros((2, 5)))


def test_names_length_and_dataclass_checks(data):
    with pytest.raises(ValueError, match="names must have 4"):
        normalize(data, names=["a"])
    with pytest.raises(ValueError, match="scale"):
        Normalizer(mean=np.zeros(2), scale=np.array([1.0, 0.0]), constant=np.zeros(2, bool))
