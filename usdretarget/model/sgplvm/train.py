"""Training of the shared GPLVM (ALGORITHM.md, "Kernel and GP likelihood" and "Training" [P]).

Minimises over Z (N, dz), log Φ_X and log Φ_Y:

    E = NLL_X(Z[x_rows]) + NLL_Y(Z[y_rows]) + λ·½ tr(ZᵀLZ)      (λ = prior_weight, 1 in the paper [P])

with NLL(Z, D) = d/2·log|K| + ½·tr(K⁻¹DDᵀ) (the constant N·d/2·log 2π omitted), K = K_f + I/θ3 the RBF +
white-noise kernel of :mod:`usdretarget.model.kernel`, and L = MᵀM + I the LLE prior (:mod:`.lle`);
``prior=None`` is the supervised shared GPLVM with the plain ‖Z‖²/2 prior (L = I).

Exact GP: Cholesky with jitter retries, the inverse formed from the factor (LAPACK potri), never ``inv``.
When d > N the optimiser only ever sees the N×N matrix DDᵀ, computed once (as a square-root factor F, FFᵀ = DDᵀ,
see :class:`GPData`).  Gradients (ALGORITHM.md):
G = ∂NLL/∂K = ½(d·K⁻¹ − K⁻¹DDᵀK⁻¹), P = G∘K_f,
∂/∂Z = −2θ2·(diag(P𝟙)·Z − P·Z), ∂/∂log θ1 = ΣP, ∂/∂log θ2 = −θ2/2·Σ(P∘R²), ∂/∂log θ3 = −tr(G)/θ3.
The optimiser is L-BFGS-B over [Z, log Φ_X, log Φ_Y] with log θ3 ≤ log theta3_max [C], run with BLAS limited to
one thread (these N×N operations were 10–30× slower with multi-threaded BLAS on a 2-core machine); with
``parallel`` the Y-GP is evaluated in a second thread beside the X-GP instead.
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from ..kernel import rbf_from_sq_dists, sq_dists
from ..linalg import inverse_from_cholesky, jitter_cholesky, single_thread
from ..validation import check_matrix, check_positive_int, check_vector
from .model import SharedGPLVM, latent_rows
from .prior import LLEPrior

__all__ = [
    "train",
    "gp_nll",
    "gp_nll_grad",
    "shared_energy",
    "GPData",
    "resolve_prior_weight",
    "THETA_INIT",
    "MAX_ITER",
]

log = logging.getLogger("usdretarget.model.train")

THETA_INIT = (1.0, 1.0, 100.0)  # [P] (θ1, θ2, θ3) for both GPs
MAX_ITER = 200  # [C] L-BFGS-B iterations. Facedata protocol, 40 labels, 8 draws: RMS 0.1210 / 0.1213 / 0.1217 at
# 150 / 250 / 400 iterations (flat: the draw dominates), and 200 keeps the paper-size fit well inside 0.5 s.
# [C] box on log θ beyond the θ3 cap: keeps exp() finite and K well defined; far outside any sensible value
_LOG_THETA_MIN = np.log([1e-6, 1e-6, 1e-2])
_LOG_THETA_MAX = np.log([1e6, 1e6, np.inf])


# ------------------------------------------------------------------------------------------------ exact GP NLL
@dataclass
class GPData:
    """What the likelihood needs of a GP's data D (N, d): d, and a factor F (N, r) with F Fᵀ = D Dᵀ.

    ``GPData.from_data(D)`` uses F = D when d <= N; when d > N it forms the N×N matrix DDᵀ once and keeps
    its symmetric square-root factor (eigh, r = N) [R: the NLL depends on D only through DDᵀ], so the optimiser
    never touches D again and every product is N×N.  ``from_gram(DDt, d)`` starts from DDᵀ directly.
    """

    d: int
    F: np.ndarray

    @classmethod
    def from_data(cls, D: np.ndarray) -> "GPData":
        D = np.asarray(D, dtype=np.float64)
        N, d = D.shape
        if d > N:
            return cls.from_gram(D @ D.T, d)
        return cls(d=d, F=np.ascontiguousarray(D))

    @classmethod
    def from_gram(cls, DDt: np.ndarray, d: int) -> "GPData":
        S = np.asarray(DDt, dtype=np.float64)
        w, V = np.linalg.eigh(0.5 * (S + S.T))
        F = V * np.sqrt(np.clip(w, 0.0, None))
        return cls(d=int(d), F=np.ascontiguousarray(F))

    @property
    def n(self) -> int:
        return int(self.F.shape[0])

    @property
    def gram(self) -> np.ndarray:
        """D Dᵀ (N, N)."""
        return self.F @ self.F.T


def _nll_core(Z: np.ndarray, theta: np.ndarray, data: GPData, want_grad: bool = True):
    """(nll, dZ (N, dz), dlogθ (3,)) of one GP; see the module docstring for the formulas."""
    t1, t2, t3 = theta
    diag = np.diag_indices(Z.shape[0])
    R2 = sq_dists(Z, symmetrize=False)
    Kf = rbf_from_sq_dists(R2, theta)  # the kernel of kernel.py, RBF part
    K = Kf.copy()
    K[diag] += 1.0 / t3
    c, _ = jitter_cholesky(K)
    logdet = 2.0 * float(np.sum(np.log(c[diag])))
    Kinv = inverse_from_cholesky(c, overwrite=True)
    d = data.d
    alpha = Kinv @ data.F  # K⁻¹F: ααᵀ = K⁻¹DDᵀK⁻¹
    quad = float(np.vdot(alpha, data.F))  # tr(K⁻¹DDᵀ)
    aaT = alpha @ alpha.T if want_grad else None  # symmetric rank-r update (syrk)
    nll = 0.5 * d * logdet + 0.5 * quad
    if not want_grad:
        return nll, None, None
    G = Kinv
    G *= 0.5 * d
    aaT *= 0.5
    G -= aaT  # G = ½(d K⁻¹ − ααᵀ)
    trG = float(np.trace(G))
    P = G
    P *= Kf  # P = G∘K_f
    rowsum = P.sum(axis=1)
    dZ = P @ Z
    dZ -= rowsum[:, None] * Z
    dZ *= 2.0 * t2
    dlog = np.array([float(rowsum.sum()), -0.5 * t2 * float(np.vdot(P, R2)), -trG / t3])
    return nll, dZ, dlog


def _gp_data(D=None, DDt=None, d=None) -> GPData:
    if (D is None) == (DDt is None):
        raise ValueError("give exactly one of D (N, d) or DDt (N, N) with d")
    if D is not None:
        return GPData.from_data(check_matrix(D, "D"))
    if d is None:
        raise ValueError("d (the number of data columns) is required with DDt")
    return GPData.from_gram(check_matrix(DDt, "DDt"), check_positive_int(d, "d"))


@single_thread
def gp_nll_grad(Z, theta, *, D=None, DDt=None, d=None):
    """NLL of one GP and its gradients: returns (nll, dZ (N, dz), dlogθ (3,)).

    Z      (N, dz) latents; theta (θ1, θ2, θ3) natural units.
    D      (N, d) data, or DDt (N, N) = D Dᵀ together with d.
    nll = d/2·log|K| + ½·tr(K⁻¹DDᵀ) (without the constant N·d/2·log 2π); the gradient is with respect to Z and
    to log θ (the optimiser's variables).
    """
    Z = check_matrix(Z, "Z")
    theta = check_vector(theta, "theta", size=3)
    data = _gp_data(D, DDt, d)
    if data.n != Z.shape[0]:
        raise ValueError(f"Z has {Z.shape[0]} rows but the data has {data.n}")
    return _nll_core(Z, theta, data)


@single_thread
def gp_nll(Z, theta, *, D=None, DDt=None, d=None) -> float:
    """The NLL alone (see :func:`gp_nll_grad`)."""
    Z = check_matrix(Z, "Z")
    theta = check_vector(theta, "theta", size=3)
    return _nll_core(Z, theta, _gp_data(D, DDt, d), want_grad=False)[0]


# ------------------------------------------------------------------------------------------------ total energy
class _Energy:
    """E and ∂E over the packed vector p = [Z.ravel(), log Φ_X, log Φ_Y]."""

    def __init__(self, data_x: GPData, data_y: GPData, x_rows, y_rows, N: int, dz: int, L, executor=None,
                 prior_weight: float = 1.0):
        self.data_x, self.data_y = data_x, data_y
        self.x_rows, self.y_rows = x_rows, y_rows
        self.N, self.dz = N, dz
        self.L = L  # sparse (N, N) or None for the identity
        self.w = float(prior_weight)
        self.executor = executor  # optional 1-worker pool: the Y-GP runs beside the X-GP (LAPACK releases the GIL)
        self.n_eval = 0

    def unpack(self, p):
        nz = self.N * self.dz
        return p[:nz].reshape(self.N, self.dz), np.exp(p[nz : nz + 3]), np.exp(p[nz + 3 : nz + 6])

    def parts(self, Z, theta_x, theta_y):
        if self.executor is not None:
            fut = self.executor.submit(_nll_core, Z[self.y_rows], theta_y, self.data_y)
            ex, gzx, gtx = _nll_core(Z[self.x_rows], theta_x, self.data_x)
            ey, gzy, gty = fut.result()
        else:
            ex, gzx, gtx = _nll_core(Z[self.x_rows], theta_x, self.data_x)
            ey, gzy, gty = _nll_core(Z[self.y_rows], theta_y, self.data_y)
        LZ = Z.copy() if self.L is None else np.asarray(self.L @ Z)
        if self.w != 1.0:
            LZ *= self.w
        ep = 0.5 * float(np.sum(Z * LZ))
        gZ = LZ
        gZ[self.x_rows] += gzx
        gZ[self.y_rows] += gzy
        return ex + ey + ep, gZ, gtx, gty, (ex, ey, ep)

    def __call__(self, p):
        self.n_eval += 1
        Z, tx, ty = self.unpack(p)
        try:
            E, gZ, gtx, gty, _ = self.parts(Z, tx, ty)
        except np.linalg.LinAlgError:
            return np.inf, np.zeros_like(p)
        if not np.isfinite(E):
            return np.inf, np.zeros_like(p)
        return E, np.concatenate([gZ.ravel(), gtx, gty])


@single_thread
def shared_energy(Z, theta_x, theta_y, Xn_all, Yn_all, *, n_labeled: int, prior: LLEPrior | None = None,
                  prior_weight=1.0):
    """The training energy and its gradients: (E, dZ (N, dz), dlogΦ_X (3,), dlogΦ_Y (3,), (NLL_X, NLL_Y, prior)).

    Same arguments as :func:`train` (with Z in place of Z0 and Φ in natural units); the prior part is weighted.
    """
    Xn_all, Yn_all, Z, l, m, n, x_rows, y_rows = _check_train_inputs(Xn_all, Yn_all, Z, n_labeled, prior, "Z")
    theta_x = check_vector(theta_x, "theta_x", size=3)
    theta_y = check_vector(theta_y, "theta_y", size=3)
    w = resolve_prior_weight(prior_weight, Xn_all.shape[1], Yn_all.shape[1])
    f = _Energy(GPData.from_data(Xn_all), GPData.from_data(Yn_all), x_rows, y_rows, Z.shape[0], Z.shape[1],
                None if prior is None else prior.L, prior_weight=w)
    return f.parts(Z, theta_x, theta_y)


def resolve_prior_weight(prior_weight, dx: int, dy: int) -> float:
    """The weight λ of the latent prior: a number > 0, or "auto" = dx + dy (the number of data columns) [C]."""
    if isinstance(prior_weight, str):
        if prior_weight != "auto":
            raise ValueError(f"prior_weight must be a number > 0 or 'auto', got {prior_weight!r}")
        return float(dx + dy)
    try:
        w = float(prior_weight)
    except (TypeError, ValueError):
        raise ValueError(f"prior_weight must be a number > 0 or 'auto', got {prior_weight!r}") from None
    if not (np.isfinite(w) and w > 0):
        raise ValueError(f"prior_weight must be finite and > 0, got {prior_weight!r}")
    return w


def _check_train_inputs(Xn_all, Yn_all, Z0, n_labeled, prior, z_name="Z0"):
    Xn_all = check_matrix(Xn_all, "Xn_all")
    Yn_all = check_matrix(Yn_all, "Yn_all")
    Z0 = check_matrix(Z0, z_name)
    if isinstance(n_labeled, bool) or not isinstance(n_labeled, (int, np.integer)):
        raise ValueError(f"n_labeled must be an integer, got {n_labeled!r}")
    l = int(n_labeled)
    if l < 1:
        raise ValueError(f"n_labeled must be >= 1 (no labelled pairs), got {l}")
    if l > Xn_all.shape[0] or l > Yn_all.shape[0]:
        raise ValueError(
            f"n_labeled={l} exceeds the rows of Xn_all ({Xn_all.shape[0]}) or Yn_all ({Yn_all.shape[0]})"
        )
    m, n = Xn_all.shape[0] - l, Yn_all.shape[0] - l
    N = l + m + n
    if Z0.shape[0] != N:
        raise ValueError(
            f"{z_name} must have n_labeled + (rows of Xn_all - n_labeled) + (rows of Yn_all - n_labeled) = {N} rows "
            f"in the order [labelled | X-only | Y-only], got {Z0.shape[0]}"
        )
    if prior is not None:
        if not isinstance(prior, LLEPrior):
            raise ValueError(f"prior must be an LLEPrior or None, got {type(prior).__name__}")
        if (prior.n_labeled, prior.n_x, prior.n_y) != (l, m, n):
            raise ValueError(
                f"prior was built for (n_labeled, n_x, n_y) = {(prior.n_labeled, prior.n_x, prior.n_y)} but the "
                f"data give {(l, m, n)}"
            )
    x_rows, y_rows = latent_rows(l, m, n)
    return Xn_all, Yn_all, Z0, l, m, n, x_rows, y_rows


# ------------------------------------------------------------------------------------------------ training
def train(
    Xn_all,
    Yn_all,
    Z0,
    *,
    n_labeled: int,
    prior: LLEPrior | None = None,
    theta_init=THETA_INIT,
    theta_x_init=None,
    theta_y_init=None,
    theta3_max: float = 1e4,
    max_iter: int = MAX_ITER,
    ftol: float = 1e-9,
    gtol: float = 1e-5,
    callback=None,
    parallel: bool | None = None,
    prior_weight=1.0,
) -> SharedGPLVM:
    """Fit the shared GPLVM.  Returns a :class:`~usdretarget.model.sgplvm.SharedGPLVM`.

    Xn_all   (l+m, dx) normalised [X_l; X_u]; Yn_all (l+n, dy) normalised [Y_l; Y_u] (labelled rows first).
    Z0       (N, dz) initial latents, N = l+m+n, order [labelled | X-only | Y-only] (``align_init`` or
             ``pca_init``).
    n_labeled  l >= 1.
    prior    the LLEPrior (default model, [P]); None -> supervised shared GPLVM with prior ‖Z‖²/2.
    theta_init  (θ1, θ2, θ3) for both GPs [P: (1, 1, 100)]; theta_x_init / theta_y_init override per GP.
    theta3_max  [C] upper bound of each GP's noise precision θ3 (normalised units); left free it runs away and
             makes the mappings stiff.
    max_iter, ftol, gtol  L-BFGS-B iterations and its tolerances (scipy's ``maxiter``, ``ftol``, ``gtol``) [C].
    callback optional ``callback(iteration, energy)`` after every iteration; returning True stops training.
    prior_weight  λ in E = NLL_X + NLL_Y + λ·½ tr(ZᵀLZ) (for prior=None: λ·‖Z‖²/2).  1 is the paper's energy
             [P]; "auto" = dx + dy [C] balances the prior against the likelihoods, which grow with the number of
             data columns.  On the facedata protocol (dx 324, dy 52, 6 paired draws, RMS of 52 weights, independent
             mapping) "auto" (376) lowered the error against λ = 1 by 10 / 4 / 9 % at 10 / 20 / 40 labels
             (0.135→0.122, 0.123→0.119, 0.123→0.112) and put the semi-supervised model 11 / 7 / 7 % below the
             supervised one (at λ = 1: 1.5 / 3 / −2 %); λ = 300–1000 did about as well.  Through the online
             filter on 400-frame blocks (4 draws, noisier) the effect was mixed: +4 / +1 / −5 %.
    parallel evaluate the Y-GP in a second thread beside the X-GP (both single-threaded BLAS) [C]; None = when
             the machine has at least 2 CPUs.  The arithmetic is the same either way (identical results).

    The returned model holds X = Xn_all and Y = Yn_all, the final energy, the iteration count, the
    per-iteration energies in ``history`` and optimiser details in ``info`` (message, converged, n_eval,
    seconds, energy parts nll_x / nll_y / prior).
    """
    Xn_all, Yn_all, Z0, l, m, n, x_rows, y_rows = _check_train_inputs(Xn_all, Yn_all, Z0, n_labeled, prior)
    max_iter = check_positive_int(max_iter, "max_iter")
    if not (np.isfinite(theta3_max) and theta3_max > 0):
        raise ValueError(f"theta3_max must be finite and > 0, got {theta3_max!r}")
    tx0 = _theta0(theta_init if theta_x_init is None else theta_x_init, "theta_x_init", theta3_max)
    ty0 = _theta0(theta_init if theta_y_init is None else theta_y_init, "theta_y_init", theta3_max)
    N, dz = Z0.shape
    t_start = time.perf_counter()
    weight = resolve_prior_weight(prior_weight, Xn_all.shape[1], Yn_all.shape[1])
    if parallel is None:
        parallel = (os.cpu_count() or 1) >= 2
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="usdretarget-train") if parallel else None
    with threadpool_limits(limits=1):  # even the one-off N×N eigh is many times slower multi-threaded here
        data_x, data_y = GPData.from_data(Xn_all), GPData.from_data(Yn_all)
    f = _Energy(data_x, data_y, x_rows, y_rows, N, dz, None if prior is None else prior.L, executor=pool,
                prior_weight=weight)
    p0 = np.concatenate([Z0.ravel(), np.log(tx0), np.log(ty0)])
    with threadpool_limits(limits=1), (pool if pool is not None else nullcontext()):
        E0, res, history = _minimise(f, p0, _bounds(N * dz, theta3_max), max_iter, ftol, gtol, callback)
        Z, tx, ty = f.unpack(res.x)
        E, _, _, _, (ex, ey, ep) = f.parts(Z, tx, ty)
    seconds = time.perf_counter() - t_start
    log.info("trained shared GPLVM: N=%d dz=%d, %d iterations, E %.6g -> %.6g (%s) in %.3f s",
             N, dz, res.nit, E0, E, res.message, seconds)
    info = {
        "message": str(res.message),
        "converged": bool(res.success),
        "n_eval": int(f.n_eval),
        "seconds": seconds,
        "energy_init": float(E0),
        "nll_x": float(ex),
        "nll_y": float(ey),
        "prior": float(ep),
        "supervised": prior is None,
        "theta3_max": float(theta3_max),
        "parallel": bool(parallel),
        "prior_weight": weight,
    }
    return SharedGPLVM(
        Z=Z.copy(), n_labeled=l, n_x=m, n_y=n, x_rows=x_rows, y_rows=y_rows, X=Xn_all, Y=Yn_all,
        theta_x=tx, theta_y=ty, energy=float(E), n_iter=int(res.nit), history=history, info=info,
    )


def _bounds(n_latent_values: int, theta3_max: float) -> list:
    """L-BFGS-B bounds of p = [Z.ravel(), log Φ_X, log Φ_Y]: Z free, log θ in its box with log θ3 ≤ log theta3_max."""
    lo = np.minimum(_LOG_THETA_MIN, np.log(theta3_max))
    hi = np.minimum(_LOG_THETA_MAX, [np.inf, np.inf, np.log(theta3_max)])
    theta_bounds = [(float(a), float(b) if np.isfinite(b) else None) for a, b in zip(lo, hi)]
    return [(None, None)] * n_latent_values + theta_bounds * 2


def _minimise(f, p0, bounds, max_iter, ftol, gtol, callback):
    """L-BFGS-B on the energy ``f`` from p0: (initial energy, scipy result, per-iteration energies).
    ``callback(iteration, energy)`` returning True stops the optimiser."""
    history: list[float] = []

    def _cb(intermediate_result):
        history.append(float(intermediate_result.fun))
        if callback is not None and callback(len(history), history[-1]) is True:
            raise StopIteration

    E0 = f(p0)[0]
    if not np.isfinite(E0):
        raise ValueError("Z0 / theta_init give a non-finite training energy (kernel matrix not positive definite)")
    res = minimize(f, p0, jac=True, method="L-BFGS-B", bounds=bounds, callback=_cb,
                   options={"maxiter": max_iter, "ftol": ftol, "gtol": gtol, "maxcor": 10})
    return E0, res, history


def _theta0(theta, name, theta3_max):
    theta = check_vector(theta, name, size=3).copy()
    if np.any(theta <= 0):
        raise ValueError(f"{name} must be > 0, got {tuple(theta)}")
    if theta[2] > theta3_max:
        log.info("%s: θ3=%g above theta3_max=%g, clipped", name, theta[2], theta3_max)
        theta[2] = theta3_max
    return theta
