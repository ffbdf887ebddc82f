"""GPMap: posterior against a direct reference, gradients against finite differences, jitter retries."""

import logging

import numpy as np
import pytest

from usdretarget.model.sgplvm.gp import GPMap
from usdretarget.model.sgplvm import SharedGPLVM, latent_rows


def _mean_jacobian(gp, Zs, Ks):
    """∂μ_d(z_t)/∂z_t (T, d, dz) written out: αᵀ times ∂k_j/∂z = −θ2·k_j·(z − Z_j)."""
    Jk = -gp.theta[1] * Ks[:, :, None] * (Zs[:, None, :] - gp.Z[None, :, :])
    return np.einsum("nd,tne->tde", gp.alpha, Jk)


def _gp(seed=0, n=25, dz=3, d=4, theta=(0.8, 1.3, 50.0)):
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, dz))
    D = np.sin(Z @ rng.normal(size=(dz, d)))
    return GPMap(Z, D, theta), rng


def _k(A, B, theta):
    d2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    return theta[0] * np.exp(-0.5 * theta[1] * d2)


def test_posterior_matches_direct_formula():
    gp, rng = _gp()
    th = gp.theta
    Zs = rng.normal(size=(6, 3))
    K = _k(gp.Z, gp.Z, th) + np.eye(gp.n) / th[2]
    ks = _k(Zs, gp.Z, th)
    mu_ref = ks @ np.linalg.solve(K, gp.D)
    var_ref = th[0] + 1 / th[2] - np.einsum("ij,ji->i", ks, np.linalg.solve(K, ks.T))
    np.testing.assert_allclose(gp.mean(Zs), mu_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(gp.var(Zs), var_ref, rtol=1e-9, atol=1e-12)
    mu, var, Ks, KsKi = gp.mean_var(Zs)
    np.testing.assert_allclose(mu, mu_ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(var, var_ref, rtol=1e-9, atol=1e-12)


def test_variance_limits():
    gp, _ = _gp()
    far = np.full((1, 3), 50.0)
    assert gp.var(far)[0] == pytest.approx(gp.prior_var)
    assert np.all(gp.var(gp.Z) < 0.1 * gp.prior_var)


def _fd(f, Zs, eps=1e-6):
    out = []
    for e in range(Zs.shape[1]):
        dz = np.zeros(Zs.shape[1])
        dz[e] = eps
        out.append((f(Zs + dz) - f(Zs - dz)) / (2 * eps))
    return np.stack(out, axis=-1)


def test_gradients_match_finite_differences():
    gp, rng = _gp(seed=1)
    Zs = rng.normal(size=(5, 3))
    Ks = gp.cross_kernel(Zs)
    J = _mean_jacobian(gp, Zs, Ks)
    np.testing.assert_allclose(J, _fd(gp.mean, Zs), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(gp.var_grad(Zs, Ks), _fd(gp.var, Zs), rtol=1e-6, atol=1e-8)
    W = rng.normal(size=(5, gp.d))
    np.testing.assert_allclose(gp.mean_vjp(Zs, Ks, W), np.einsum("td,tde->te", W, J), rtol=1e-10, atol=1e-12)
    B = rng.normal(size=(5, gp.n))
    fd = _fd(lambda Z: np.einsum("tj,tj->t", B, gp.cross_kernel(Z)), Zs)
    np.testing.assert_allclose(gp.kernel_vjp(Zs, Ks, B), fd, rtol=1e-6, atol=1e-8)


def test_duplicate_latents_with_large_precision_still_factor():
    Z = np.zeros((4, 2))
    gp = GPMap(Z, np.ones((4, 1)), (1.0, 1.0, 1e12))
    assert np.all(np.isfinite(gp.mean(np.ones((1, 2)))))


def test_bad_inputs():
    with pytest.raises(ValueError, match="theta"):
        GPMap(np.zeros((3, 2)), np.zeros((3, 1)), (1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="same rows"):
        GPMap(np.zeros((3, 2)), np.zeros((4, 1)), (1.0, 1.0, 1.0))


def test_shared_gplvm_gps_see_their_rows():
    rng = np.random.default_rng(3)
    l, m, n = 3, 4, 5
    xr, yr = latent_rows(l, m, n)
    Z = rng.normal(size=(l + m + n, 2))
    model = SharedGPLVM(Z=Z, n_labeled=l, n_x=m, n_y=n, x_rows=xr, y_rows=yr, X=rng.normal(size=(l + m, 6)),
                        Y=rng.normal(size=(l + n, 2)), theta_x=(1, 1, 100), theta_y=(1, 2, 100))
    np.testing.assert_array_equal(model.gp_x.Z, Z[:l + m])
    np.testing.assert_array_equal(model.gp_y.Z, np.vstack([Z[:l], Z[l + m:]]))
    assert model.gp_x is model.gp_x  # cached
    with pytest.raises(ValueError, match="rows"):
        SharedGPLVM(Z=Z[:-1], n_labeled=l, n_x=m, n_y=n, x_rows=xr, y_rows=yr, X=np.zeros((l + m, 1)),
                    Y=np.zeros((l + n, 1)), theta_x=(1, 1, 1), theta_y=(1, 1, 1))
