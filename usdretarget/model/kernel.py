"""The RBF + white-noise kernel of both GPs (ALGORITHM.md, "Kernel and GP likelihood" [P]).

k(z, z') = θ1 · exp(−θ2/2 · ‖z − z'‖²)  (+ 1/θ3 on the diagonal of K(Z, Z) only).

θ = (θ1, θ2, θ3) in natural units: θ1 signal variance, θ2 inverse squared length scale, θ3 noise precision
(all in the normalised units of the space).  Latents are rows: ``A`` (n, dz), ``B`` (m, dz).
"""

from __future__ import annotations

import numpy as np

__all__ = ["sq_dists", "rbf_from_sq_dists", "rbf_kernel"]


def sq_dists(A: np.ndarray, B: np.ndarray | None = None, *, symmetrize: bool = True) -> np.ndarray:
    """Squared Euclidean distances (n, m) between the rows of A (n, dz) and B (m, dz); B=None means A.

    Computed as |a|² + |b|² − 2 a·b and clipped at 0; with B=None the diagonal is exactly 0 and, with
    ``symmetrize`` (default), the result exactly symmetric.  Training uses ``symmetrize=False`` (it reads the
    matrix as computed; the trained models of every earlier version were fitted that way, and the optimiser
    amplifies a last-bit difference).
    """
    A = np.asarray(A, dtype=np.float64)
    same = B is None
    B = A if same else np.asarray(B, dtype=np.float64)
    a2 = np.einsum("ij,ij->i", A, A)
    b2 = a2 if same else np.einsum("ij,ij->i", B, B)
    R2 = A @ B.T
    R2 *= -2.0
    R2 += a2[:, None]
    R2 += b2[None, :]
    np.maximum(R2, 0.0, out=R2)
    if same:
        np.fill_diagonal(R2, 0.0)
        if symmetrize:
            R2 = 0.5 * (R2 + R2.T)
    return R2


def rbf_from_sq_dists(R2: np.ndarray, theta) -> np.ndarray:
    """The RBF part θ1 · exp(−θ2/2 · R2) of the kernel from squared distances R2 (n, m) (a new array)."""
    theta1, theta2 = float(theta[0]), float(theta[1])
    K = np.multiply(R2, -0.5 * theta2)
    np.exp(K, out=K)
    K *= theta1
    return K


def rbf_kernel(A: np.ndarray, B: np.ndarray | None = None, theta=(1.0, 1.0, 100.0), *, noise: bool | None = None):
    """Kernel matrix (n, m).

    B=None computes K(A, A) and adds 1/θ3 on the diagonal (the white-noise term is on the diagonal of the
    training covariance only); ``noise`` overrides that (True adds 1/θ3 to the diagonal of a square result,
    False never does).
    """
    same = B is None
    K = rbf_from_sq_dists(sq_dists(A, B), theta)
    add_noise = same if noise is None else noise
    if add_noise:
        if K.shape[0] != K.shape[1]:
            raise ValueError(f"noise=True needs a square kernel, got shape {K.shape}")
        K[np.diag_indices_from(K)] += 1.0 / float(theta[2])
    return K
