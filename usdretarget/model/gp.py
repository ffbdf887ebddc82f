"""One conditioned GP of the shared GPLVM: latents Z (n, dz), data D (n, d), kernel parameters θ (3,).

The posterior at test latents Zs (T, dz) (ALGORITHM.md "Source mapping", [R]):
    μ(z)  = Dᵀ K⁻¹ k(z)                       (T, d)
    σ²(z) = θ1 + 1/θ3 − k(z)ᵀ K⁻¹ k(z)         (T,)   (includes the white-noise variance)
with K = K(Z, Z) + 1/θ3·I and k(z) = K(Z, z) (RBF part only, kernel.py).  The Cholesky factor of K is computed
once (jitter retries when K is numerically indefinite) and cached with α = K⁻¹D and K⁻¹ (from the factor).

Gradients wrt test latents are expressed through :meth:`GPMap.kernel_vjp`: for coefficients B (T, n) on the
kernel values, it returns Σ_j B_tj ∂k_j(z_t)/∂z_t (T, dz), using ∂k_j/∂z = −θ2·k_j·(z − Z_j).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import cho_solve, cholesky

from .kernel import rbf_kernel, sq_dists

__all__ = ["GPMap", "robust_cholesky"]

log = logging.getLogger("usdretarget.model.gp")


def robust_cholesky(K: np.ndarray, *, max_tries: int = 8) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of the symmetric matrix K, adding jitter·mean(diag)·I (1e-10, ×10 per retry) on failure.

    Returns (L, jitter added).  Raises ``np.linalg.LinAlgError`` when K stays indefinite.
    """
    K = np.asarray(K, dtype=np.float64)
    try:
        return cholesky(K, lower=True, check_finite=False), 0.0
    except np.linalg.LinAlgError:
        pass
    scale = float(np.mean(np.diag(K))) if K.size else 1.0
    if not np.isfinite(scale) or scale <= 0:
        scale = 1.0
    jitter = 1e-10 * scale
    for _ in range(max_tries):
        try:
            L = cholesky(K + jitter * np.eye(K.shape[0]), lower=True, check_finite=False)
            log.warning("kernel matrix needed %.3g jitter on its diagonal for the Cholesky factor", jitter)
            return L, jitter
        except np.linalg.LinAlgError:
            jitter *= 10.0
    raise np.linalg.LinAlgError(f"kernel matrix not positive definite even with {jitter / 10:.3g} jitter")


@dataclass(eq=False)
class GPMap:
    """A GP conditioned on (Z, D) with kernel parameters ``theta`` = (θ1, θ2, θ3), natural units.

    Z (n, dz) training latents, D (n, d) training data (normalised units). Arrays are treated as read-only.
    """

    Z: np.ndarray
    D: np.ndarray
    theta: np.ndarray

    def __post_init__(self):
        self.Z = np.ascontiguousarray(self.Z, dtype=np.float64)
        self.D = np.ascontiguousarray(self.D, dtype=np.float64)
        self.theta = np.asarray(self.theta, dtype=np.float64).reshape(3)
        if self.Z.ndim != 2 or self.D.ndim != 2 or self.Z.shape[0] != self.D.shape[0]:
            raise ValueError(f"Z and D must be 2-D with the same rows, got {self.Z.shape} and {self.D.shape}")
        if not np.all(self.theta > 0):
            raise ValueError(f"theta must be positive, got {self.theta}")

    # ---- cached factorisation -------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return int(self.Z.shape[0])

    @property
    def d(self) -> int:
        return int(self.D.shape[1])

    @property
    def latent_dim(self) -> int:
        return int(self.Z.shape[1])

    @cached_property
    def _factor(self):
        L, jitter = robust_cholesky(rbf_kernel(self.Z, None, self.theta))
        return L, jitter

    @property
    def chol(self) -> np.ndarray:
        """Lower Cholesky factor of K = K(Z, Z) + 1/θ3·I (+ jitter if one was needed)."""
        return self._factor[0]

    @property
    def jitter(self) -> float:
        return self._factor[1]

    @cached_property
    def alpha(self) -> np.ndarray:
        """K⁻¹ D (n, d)."""
        return np.ascontiguousarray(cho_solve((self.chol, True), self.D, check_finite=False))

    @cached_property
    def K_inv(self) -> np.ndarray:
        """K⁻¹ (n, n), symmetric, from the Cholesky factor."""
        Ki = cho_solve((self.chol, True), np.eye(self.n), check_finite=False)
        return np.ascontiguousarray(0.5 * (Ki + Ki.T))

    @cached_property
    def alpha_gram(self) -> np.ndarray:
        """α αᵀ (n, n), α = K⁻¹D: the Gram matrix of the mean's coefficients."""
        return np.ascontiguousarray(self.alpha @ self.alpha.T)

    @cached_property
    def gram_and_inverse(self) -> np.ndarray:
        """[α αᵀ; K⁻¹] stacked (2n, n), for one matrix product with both."""
        return np.ascontiguousarray(np.vstack([self.alpha_gram, self.K_inv]))

    @property
    def prior_var(self) -> float:
        """θ1 + 1/θ3: the predictive variance far from the data."""
        return float(self.theta[0] + 1.0 / self.theta[2])

    @cached_property
    def Z_sqnorm(self) -> np.ndarray:
        return np.einsum("ij,ij->i", self.Z, self.Z)

    # ---- posterior -------------------------------------------------------------------------------------------
    def cross_kernel(self, Zs: np.ndarray) -> np.ndarray:
        """k(Zs, Z) (T, n), RBF part only."""
        Zs = np.atleast_2d(np.asarray(Zs, dtype=np.float64))
        return rbf_kernel(Zs, self.Z, self.theta, noise=False)

    def mean(self, Zs: np.ndarray) -> np.ndarray:
        """Posterior mean μ (T, d) at test latents Zs (T, dz)."""
        return self.cross_kernel(Zs) @ self.alpha

    def var(self, Zs: np.ndarray) -> np.ndarray:
        """Predictive variance σ² (T,) at Zs, clipped below at 1e-12."""
        Ks = self.cross_kernel(Zs)
        return self.var_from_kernel(Ks)

    def mean_var(self, Zs: np.ndarray):
        """(μ (T, d), σ² (T,), k(Zs, Z) (T, n), k K⁻¹ (T, n)) in one pass."""
        Ks = self.cross_kernel(Zs)
        KsKi = Ks @ self.K_inv
        s = self.prior_var - np.einsum("ij,ij->i", KsKi, Ks)
        return Ks @ self.alpha, np.maximum(s, 1e-12), Ks, KsKi

    def var_from_kernel(self, Ks: np.ndarray, KsKi: np.ndarray | None = None) -> np.ndarray:
        if KsKi is None:
            KsKi = Ks @ self.K_inv
        return np.maximum(self.prior_var - np.einsum("ij,ij->i", KsKi, Ks), 1e-12)

    # ---- gradients wrt the test latents ----------------------------------------------------------------------
    def kernel_vjp(self, Zs: np.ndarray, Ks: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Σ_j B_tj ∂k(z_t, Z_j)/∂z_t (T, dz) for coefficients B (T, n); Ks = k(Zs, Z)."""
        BK = B * Ks
        return -self.theta[1] * (BK.sum(axis=1)[:, None] * Zs - BK @ self.Z)

    def mean_vjp(self, Zs: np.ndarray, Ks: np.ndarray, W: np.ndarray) -> np.ndarray:
        """Σ_d W_td ∂μ_d(z_t)/∂z_t (T, dz) for W (T, d)."""
        return self.kernel_vjp(Zs, Ks, W @ self.alpha.T)

    def var_grad(self, Zs: np.ndarray, Ks: np.ndarray, KsKi: np.ndarray | None = None) -> np.ndarray:
        """∂σ²(z_t)/∂z_t (T, dz) = −2 Σ_j (k K⁻¹)_tj ∂k_j/∂z_t."""
        if KsKi is None:
            KsKi = Ks @ self.K_inv
        return self.kernel_vjp(Zs, Ks, -2.0 * KsKi)

    def kernel_jacobian(self, Zs: np.ndarray, Ks: np.ndarray) -> np.ndarray:
        """∂k(z_t, Z_j)/∂z_t (T, n, dz)."""
        return (-self.theta[1]) * Ks[:, :, None] * (Zs[:, None, :] - self.Z[None, :, :])

    def mean_jacobian(self, Zs: np.ndarray, Ks: np.ndarray) -> np.ndarray:
        """∂μ_d(z_t)/∂z_t (T, d, dz) (one GEMM: αᵀ (d, n) times the kernel Jacobian)."""
        Jk = self.kernel_jacobian(Zs, Ks)  # (T, n, dz)
        T, n, dz = Jk.shape
        J = self.alpha.T @ Jk.transpose(1, 0, 2).reshape(n, T * dz)  # (d, T*dz)
        return J.reshape(self.d, T, dz).transpose(1, 0, 2)

    def sq_dists_to(self, Zs: np.ndarray) -> np.ndarray:
        """Squared distances (T, n) from test latents to the training latents."""
        return sq_dists(np.atleast_2d(Zs), self.Z)
