"""map_target: the Y-GP posterior mean and per-frame variance."""

import numpy as np
import pytest

from usdretarget.model.sgplvm import SharedGPLVM, latent_rows
from usdretarget.model.sgplvm.target_map import map_target


def _model(seed=0):
    rng = np.random.default_rng(seed)
    l, m, n = 5, 6, 7
    xr, yr = latent_rows(l, m, n)
    Z = rng.normal(size=(l + m + n, 2))
    Y = np.cos(Z[yr] @ rng.normal(size=(2, 3)))
    return SharedGPLVM(Z=Z, n_labeled=l, n_x=m, n_y=n, x_rows=xr, y_rows=yr, X=rng.normal(size=(l + m, 4)), Y=Y,
                       theta_x=(1, 1, 100), theta_y=(0.7, 1.5, 200)), rng


def test_mean_and_variance_follow_the_y_gp():
    model, rng = _model()
    Z = rng.normal(size=(9, 2))
    Y, var = map_target(model, Z, return_var=True)
    gp = model.gp_y
    th = model.theta_y
    d2 = ((Z[:, None] - gp.Z[None]) ** 2).sum(-1)
    ks = th[0] * np.exp(-0.5 * th[1] * d2)
    d2t = ((gp.Z[:, None] - gp.Z[None]) ** 2).sum(-1)
    K = th[0] * np.exp(-0.5 * th[1] * d2t) + np.eye(gp.n) / th[2]
    np.testing.assert_allclose(Y, ks @ np.linalg.solve(K, model.Y), rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(var, th[0] + 1 / th[2] - np.einsum("ij,ji->i", ks, np.linalg.solve(K, ks.T)),
                               rtol=1e-9, atol=1e-12)
    assert var.shape == (9,) and np.all(var > 0)
    np.testing.assert_array_equal(map_target(model, Z), Y)


def test_training_latents_reproduce_training_poses():
    model, _ = _model()
    Y = map_target(model, model.Z[model.y_rows])
    assert np.sqrt(np.mean((Y - model.Y) ** 2)) < 0.05


def test_single_frame_and_errors():
    model, rng = _model()
    z = rng.normal(size=2)
    y, v = map_target(model, z, return_var=True)
    assert y.shape == (3,) and isinstance(v, float)
    with pytest.raises(ValueError, match="Z"):
        map_target(model, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="Z"):
        map_target(model, np.array([[np.nan, 0.0]]))
