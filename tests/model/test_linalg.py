"""The one jittered Cholesky of the model layer (GPy-style retries) and the inverse from its factor."""

import logging

import numpy as np
import pytest

from usdretarget.model.linalg import inverse_from_cholesky, jitter_cholesky


def test_no_jitter_when_positive_definite():
    A = np.random.default_rng(0).normal(size=(5, 5))
    K = A @ A.T + 5 * np.eye(5)
    L, jitter = jitter_cholesky(K)
    assert jitter == 0.0 and np.all(np.triu(L, 1) == 0)
    np.testing.assert_allclose(L @ L.T, K, atol=1e-12)
    np.testing.assert_allclose(inverse_from_cholesky(L) @ K, np.eye(5), atol=1e-10)


@pytest.mark.parametrize("rank", [1, 2])
def test_jitter_rescues_a_singular_matrix(rank, caplog):
    A = np.random.default_rng(rank).normal(size=(6, rank))
    K = A @ A.T  # rank-deficient: not positive definite
    with caplog.at_level(logging.WARNING, logger="usdretarget.model.linalg"):
        L, jitter = jitter_cholesky(K)
    assert jitter > 0 and "jitter" in caplog.text
    # the jitter is the smallest of the ×10 ladder that works, relative to the diagonal
    rel = jitter / np.mean(np.diag(K))
    assert any(rel == pytest.approx(10.0**-k, rel=1e-9) for k in range(1, 11))
    np.testing.assert_allclose(L @ L.T, K + jitter * np.eye(6), atol=1e-8)


def test_hopeless_matrices_raise():
    with pytest.raises(np.linalg.LinAlgError, match="non-positive diagonal"):
        jitter_cholesky(-np.eye(2))
    with pytest.raises(np.linalg.LinAlgError):
        jitter_cholesky(np.full((3, 3), np.nan))
    with pytest.raises(np.linalg.LinAlgError, match="even with jitter"):
        jitter_cholesky(np.array([[1.0, 2.0], [2.0, 1.0]]), max_tries=2)  # eigenvalue −1: tiny jitter cannot help
