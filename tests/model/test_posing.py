"""Posing completion: gradient, recovery of a hidden pose, given values kept exactly, errors."""

import numpy as np
import pytest

from usdretarget.model.sgplvm.posing import complete_pose, posing_objective
from usdretarget.model.sgplvm import SharedGPLVM, latent_rows


def _problem(seed=0, theta3=2500.0):
    rng = np.random.default_rng(seed)
    Wy = rng.normal(size=(2, 24))
    by = rng.uniform(0, 2 * np.pi, 24)
    fy = lambda Z: np.sin(Z @ Wy + by)  # noqa: E731
    l, m, n = 30, 10, 150
    xr, yr = latent_rows(l, m, n)
    Z = rng.normal(size=(l + m + n, 2))
    model = SharedGPLVM(Z=Z, n_labeled=l, n_x=m, n_y=n, x_rows=xr, y_rows=yr, X=rng.normal(size=(l + m, 3)),
                        Y=fy(Z[yr]) + 0.01 * rng.normal(size=(yr.size, 24)), theta_x=(1, 1, 100),
                        theta_y=(0.5, 1.0, theta3))
    return model, fy, rng


@pytest.mark.parametrize("w", [0.0, 1.0, 2.5])
def test_posing_gradient(w):
    model, fy, rng = _problem(theta3=100.0)
    known = np.zeros(24, dtype=bool)
    known[[1, 4, 9, 15]] = True
    values = np.where(known, fy(rng.normal(size=(1, 2)))[0], np.nan)
    Z = rng.normal(size=(3, 2))
    F, g = posing_objective(model, Z, values, known, logvar_weight=w)
    eps = 1e-5
    fd = np.zeros_like(Z)
    for e in range(2):
        dz = np.zeros(2)
        dz[e] = eps
        fd[:, e] = (posing_objective(model, Z + dz, values, known, logvar_weight=w, want=0)
                    - posing_objective(model, Z - dz, values, known, logvar_weight=w, want=0)) / (2 * eps)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())


def test_completion_recovers_a_hidden_pose_and_keeps_given_values():
    model, fy, rng = _problem()
    errs = []
    for _ in range(5):
        z_true = rng.uniform(-1.2, 1.2, 2)
        y_true = fy(z_true[None])[0]
        known = np.zeros(24, dtype=bool)
        known[rng.choice(24, 6, replace=False)] = True
        values = np.where(known, y_true, np.nan)
        pc = complete_pose(model, values, known)
        np.testing.assert_array_equal(pc.y[known], values[known])  # exactly as given
        errs.append(np.sqrt(np.mean((pc.y - y_true)[~known] ** 2)))
        assert pc.z.shape == (2,) and pc.var > 0
    assert np.median(errs) < 0.05  # y spans [-1, 1]: the free parameters follow the pose


def test_nothing_known_gives_a_plausible_pose():
    model, fy, _ = _problem()
    pc = complete_pose(model, np.full(24, np.nan), np.zeros(24, dtype=bool))
    assert np.all(np.isfinite(pc.y)) and pc.var < 0.5 * (model.theta_y[0] + 1 / model.theta_y[2])


def test_errors():
    model, _, _ = _problem()
    known = np.zeros(24, dtype=bool)
    known[0] = True
    with pytest.raises(ValueError, match="values_n"):
        complete_pose(model, np.zeros(23), known)
    with pytest.raises(ValueError, match="known"):
        complete_pose(model, np.zeros(24), known[:-1])
    with pytest.raises(ValueError, match="values_n"):
        complete_pose(model, np.full(24, np.nan), known)
    with pytest.raises(ValueError, match="logvar_weight"):
        complete_pose(model, np.zeros(24), known, logvar_weight=-1.0)
