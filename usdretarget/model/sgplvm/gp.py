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

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import cho_solve

from ..kernel import rbf_kernel
from ..linalg import jitter_cholesky

__all__ = ["GPMap"]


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
    def chol(self) -> np.ndarray:
        """Lower Cholesky factor of K = K(Z, Z) + 1/θ3·I (+ jitter if one was needed, ``linalg.jitter_cholesky``)."""
        return jitter_cholesky(rbf_kernel(self.Z, None, self.theta))[0]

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
