import numpy as np
import pytest

from usdretarget.model.kernel import rbf_from_sq_dists, rbf_kernel, sq_dists


def test_sq_dists_matches_direct():
    rng = np.random.default_rng(0)
    A, B = rng.normal(size=(7, 3)), rng.normal(size=(5, 3))
    direct = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    assert np.allclose(sq_dists(A, B), direct, atol=1e-12)
    S = sq_dists(A)
    assert np.all(np.diag(S) == 0) and np.array_equal(S, S.T) and np.all(S >= 0)


def test_rbf_kernel_values_and_noise_only_on_training_diagonal():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(6, 2))
    theta = (2.0, 0.5, 40.0)
    K = rbf_kernel(A, theta=theta)
    r2 = ((A[:, None] - A[None]) ** 2).sum(-1)
    expected = 2.0 * np.exp(-0.25 * r2) + np.eye(6) / 40.0
    assert np.allclose(K, expected)
    Kc = rbf_kernel(A, A, theta)
    assert np.allclose(Kc, 2.0 * np.exp(-0.25 * r2))  # cross kernel: no noise even for the same points
    assert np.allclose(rbf_kernel(A, A, theta, noise=True), expected)
    assert np.allclose(rbf_kernel(A, theta=theta, noise=False), Kc)
    np.testing.assert_array_equal(rbf_from_sq_dists(sq_dists(A), theta), rbf_kernel(A, theta=theta, noise=False))  # the one RBF formula
    with pytest.raises(ValueError, match="square"):
        rbf_kernel(A, A[:3], theta, noise=True)
