"""Step 4 of the generative family: the linear marker map from the labelled pairs, its settings chosen by a batched
leave-one-out, the maps of the best settings averaged, and the variance calibration.

Model, in the marker PCA coordinates u = (x − x̄)V (``marker_pca``: p components, normalised variances v_j):
u = a + Bz + ε, ε ~ N(0, σ² I), one ridge regression per component j with penalty λ / v_j and a free intercept
(``fit_linear_map``, solved in dual form on the centred labels).  In marker space x ≈ W z + b, W = V B,
b = x̄ + V a; with every marker observed the likelihood in u and in x differ by a constant only.

Selection (``loo_select``): for every (σ², λ) of the grid and every labelled pair i, the map is refitted without
pair i in closed form (the dual ridge on the other pairs: one eigendecomposition per left-out pair, batched, shared
by every λ) and pose i is solved from its markers as the bounded MAP of that map (one batched box QP per left-out
pair over the whole grid); the score is the mean squared (channel-weighted) standardised error over the pairs.
``fit_map`` averages the maps of the ``N_AVERAGED`` best settings, weights ∝ exp(−(score − min) / (0.05·min)),
each refitted on every label, and calibrates the Laplace variance per channel against the leave-one-out errors of
the averaged prediction (``variance_scale``).  It also keeps what the per-frame variance of the maps' own
uncertainty needs (the labelled regressors and each map's penalties; ``leverage``, ``target_map.map_variance``),
added with the fixed weight ``MAP_WEIGHT`` and the same per-channel scale.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular

from ..box_qp import solve_box_qp
from .init import MarkerPCA, pca_penalty_scale
from .prior import PosePrior

__all__ = ["LinearMap", "MapEnsemble", "as_ensemble", "fit_linear_map", "loo_select", "loo_predictions", "fit_map",
           "variance_scale", "leverage", "map_variance_terms", "MAP_WEIGHT", "DEFAULT_NOISE_GRID", "DEFAULT_TAU_GRID", "N_AVERAGED", "AVERAGING_TEMPERATURE"]

log = logging.getLogger("usdretarget.model.generative")

#: σ² candidates relative to the largest mocap principal variance: a noise std of 0.069 to 2.2 times the largest
#: principal std in seven log steps (on the accuracy protocol's ICT-face markers about 0.5 mm to 1.6 cm).
DEFAULT_NOISE_GRID = tuple((0.0688 * np.logspace(0.0, 1.5, 7)) ** 2)
#: ridge penalty λ candidates (marker PCA component j gets λ / v_j, v_j its normalised variance)
DEFAULT_TAU_GRID = tuple(np.logspace(-3.0, 1.0, 9))
N_AVERAGED = 8  # settings averaged: the best by leave-one-out score
AVERAGING_TEMPERATURE = 0.05  # weights exp(−(score − min) / (AVERAGING_TEMPERATURE · min))
LOO_BATCH = 128  # box-QP problems solved in one batch by the leave-one-out (whole left-out pairs)
CALIBRATION_PRIOR_PAIRS = 10.0  # per-channel variance scales shrink (in log) towards the pooled one with this weight


@dataclass
class LinearMap:
    """x ≈ W z + b: W (dx, d) scene units per standardised unit, b (dx,), noise variance σ² (scene units²) and the
    ridge penalty λ it was fitted with (``tau``)."""

    W: np.ndarray
    b: np.ndarray
    noise: float
    tau: float


@dataclass
class MapEnsemble:
    """The averaged maps: maps (K LinearMaps, best first), weights (K,) summing to 1, scale (d,) the per-channel
    calibration of the total variance (1: uncalibrated); design / penalties / map_weight: what the per-frame
    variance of the map's own uncertainty needs (``map_variance``; None / 0: the Laplace variance alone);
    loo_poses: the averaged leave-one-out poses of the labelled pairs, kept from the fit for the blend step (not
    saved; None after loading).  W / b are the weighted mean map (the expected markers), noise / tau those of the
    best setting."""

    maps: list
    weights: np.ndarray
    scale: np.ndarray
    design: np.ndarray | None = None  # (l, d) the labelled regressors z Fᵀ every map was fitted on (None: no map term)
    penalties: np.ndarray | None = None  # (K, p) each map's ridge penalties λ / v_j
    map_weight: float = 0.0  # α: weight of the map's own (ridge posterior) variance in the total
    features: np.ndarray | None = None  # (d, d) F of the regressors z Fᵀ (None: identity)
    loo_poses: np.ndarray | None = None  # (l, d) averaged leave-one-out poses (standardised), from the fit only

    @property
    def W(self) -> np.ndarray:
        return np.einsum("k,kxd->xd", self.weights, np.stack([m.W for m in self.maps]))

    @property
    def b(self) -> np.ndarray:
        return np.einsum("k,kx->x", self.weights, np.stack([m.b for m in self.maps]))

    @property
    def noise(self) -> float:
        return self.maps[0].noise

    @property
    def tau(self) -> float:
        return self.maps[0].tau

    def mean_map(self) -> LinearMap:
        """The weighted mean map (W, b) with the best setting's noise and penalty."""
        return LinearMap(W=self.W, b=self.b, noise=self.noise, tau=self.tau)


def as_ensemble(lmap) -> MapEnsemble:
    """A MapEnsemble as is; a LinearMap as the ensemble of that one map (uncalibrated)."""
    if isinstance(lmap, MapEnsemble):
        return lmap
    return MapEnsemble(maps=[lmap], weights=np.ones(1), scale=np.ones(lmap.W.shape[1]))


def _features(Z, features):
    return Z if features is None else Z @ features.T


def fit_linear_map(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, *, noise: float, tau: float,
                   features: np.ndarray | None = None) -> LinearMap:
    """The ridge map from the labelled pairs X_l (l, dx), Yn_l (l, d): penalty tau / v_j on marker PCA component j
    (``pca_penalty_scale``), free intercept.  noise: σ² in scene units² (recorded; the ridge does not depend on
    it); features F (d, d) or None (identity): the regression runs on z Fᵀ (e.g. diag(channel_relevance))."""
    U = (X_l - pca.mean) @ pca.components
    Zf = _features(Yn_l, features)
    zm, um = Zf.mean(axis=0), U.mean(axis=0)
    Zc = Zf - zm
    e, Q = np.linalg.eigh(Zc @ Zc.T)
    pen = tau * pca_penalty_scale(pca)
    B = ((Zc.T @ Q) @ ((Q.T @ (U - um)) / (np.maximum(e, 0.0)[:, None] + pen[None, :]))).T  # (p, d)
    a = um - B @ zm
    if features is not None:
        B = B @ features
    return LinearMap(W=pca.components @ B, b=pca.mean + pca.components @ a, noise=float(noise), tau=float(tau))


def _loo_maps(U, Zf, pen_grid, features):
    """Closed-form leave-one-out ridge maps: U (l, p) PC coordinates, Zf (l, d) regressors, pen_grid (nλ, p).
    Returns B (l, nλ, p, d) and a (l, nλ, p): the map fitted without pair i, for every i and λ."""
    l = U.shape[0]
    rest = np.array([np.delete(np.arange(l), i) for i in range(l)])  # (l, l−1)
    Zr, Ur = Zf[rest], U[rest]  # (l, l−1, d), (l, l−1, p)
    zm, um = Zr.mean(axis=1), Ur.mean(axis=1)
    Zc, Uc = Zr - zm[:, None], Ur - um[:, None]
    e, Q = np.linalg.eigh(np.einsum("ikd,imd->ikm", Zc, Zc))  # batched, shared by every λ
    e = np.maximum(e, 0.0)
    A = np.einsum("ikd,ikm->idm", Zc, Q)  # (l, d, l−1)
    QU = np.einsum("ikm,ikp->imp", Q, Uc)  # (l, l−1, p)
    B = np.einsum("idm,ilmp->ilpd", A, QU[:, None] / (e[:, None, :, None] + pen_grid[None, :, None, :]))
    a = um[:, None] - np.einsum("ilpd,id->ilp", B, zm)
    if features is not None:
        B = B @ features
    return B, a


def _loo_system(X_l, Yn_l, pca: MarkerPCA, taus, features):
    """The left-out pairs' MAP systems without the noise: G (l, nλ, d, d) = BᵀB and r (l, nλ, d) = Bᵀ(u_i − a) of
    the map fitted without pair i, for every λ (``_loo_maps``)."""
    U = (X_l - pca.mean) @ pca.components
    B, a = _loo_maps(U, _features(Yn_l, features), taus[:, None] * pca_penalty_scale(pca)[None, :], features)
    G = np.swapaxes(B, -1, -2) @ B
    G = 0.5 * (G + np.swapaxes(G, -1, -2))
    return G, (np.swapaxes(B, -1, -2) @ (U[:, None, :] - a)[..., None])[..., 0]


def _loo_hessians(G_i, noises, prior):
    return G_i[None] / noises[:, None, None, None] + prior.precision  # (nσ, nλ, d, d), symmetric


def loo_predictions(X_l, Yn_l, pca: MarkerPCA, prior: PosePrior, lo, hi, noises, taus, *, features=None,
                    with_variance=False, progress=None, system=None):
    """Bounded MAP of every left-out pose under every (σ², λ): noises (nσ,) scene units², taus (nλ,) penalties.
    Returns Zhat (l, nσ, nλ, d) standardised poses (and, with_variance, the Laplace variances diag H⁻¹ of the same
    shape).  Batched box QPs over the whole grid and ``LOO_BATCH`` problems' worth of left-out pairs at a time;
    progress: optional ``progress(done, l)`` after each batch of pairs (observes only).  system: ``_loo_system`` output when already computed."""
    l, d = Yn_l.shape
    noises, taus = np.asarray(noises, dtype=np.float64), np.asarray(taus, dtype=np.float64)
    G, r = _loo_system(X_l, Yn_l, pca, taus, features) if system is None else system
    Pm = prior.precision @ prior.mean
    n = noises.size * taus.size
    Zhat = np.empty((l, noises.size, taus.size, d))
    Var = np.empty_like(Zhat) if with_variance else None
    step = max(1, -(-LOO_BATCH // n))  # left-out pairs per batched box QP
    for start in range(0, l, step):
        rows = np.arange(start, min(l, start + step))
        H = np.concatenate([_loo_hessians(G[i], noises, prior).reshape(n, d, d) for i in rows])
        g = np.concatenate([(r[i][None] / noises[:, None, None] + Pm).reshape(n, d) for i in rows])
        Zhat[rows] = solve_box_qp(H, g, lo, hi).reshape(rows.size, noises.size, taus.size, d)
        if with_variance:
            Var[rows] = _inverse_diagonal(H).reshape(rows.size, noises.size, taus.size, d)
        if progress is not None:
            progress(int(rows[-1]) + 1, l)
    return (Zhat, Var) if with_variance else Zhat


def _inverse_diagonal(Hs: np.ndarray) -> np.ndarray:
    """diag(H⁻¹) (K, d) of SPD matrices Hs (K, d, d) from their Cholesky factors (Σ_m (L⁻¹)_mj²)."""
    L = np.linalg.cholesky(Hs)
    eye = np.eye(Hs.shape[-1])
    return np.stack([(solve_triangular(Lk, eye, lower=True) ** 2).sum(axis=0) for Lk in L])


def _grid(pca, noise_grid, tau_grid):
    return float(pca.variances[0]) * np.asarray(noise_grid, dtype=np.float64), np.asarray(tau_grid, dtype=np.float64)


def _scores(Zhat, Yn_l, channel_weights):
    sq = (Zhat - Yn_l[:, None, None, :]) ** 2
    return np.mean(sq if channel_weights is None else sq * channel_weights, axis=(0, 3))


def loo_select(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, prior: PosePrior, lo, hi, *,
               noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, channel_weights=None, features=None,
               progress=None):
    """Score every (σ², λ) by leave-one-out over the labelled pairs (``loo_predictions``): the mean over pairs of
    the channel-weighted mean squared standardised error.  ``noise_grid`` is relative to the largest mocap
    principal variance, ``tau_grid`` the ridge penalties λ; channel_weights (d,) or None (equal).  progress:
    optional ``progress(done, l)`` after each left-out pair.  Returns (noise, tau, scores (nσ, nλ)) with the best
    setting (noise in scene units²)."""
    l = Yn_l.shape[0]
    if l < 3:
        raise ValueError(f"X_l: leave-one-out needs at least 3 labelled pairs, got {l}")
    noises, taus = _grid(pca, noise_grid, tau_grid)
    Zhat = loo_predictions(X_l, Yn_l, pca, prior, lo, hi, noises, taus, features=features, progress=progress)
    scores = _scores(Zhat, Yn_l, channel_weights)
    a, b = np.unravel_index(np.argmin(scores), scores.shape)
    if a in (0, noises.size - 1) or b in (0, taus.size - 1):
        log.debug("leave-one-out optimum on the edge of the grid (noise index %d, tau index %d)", a, b)
    return float(noises[a]), float(taus[b]), scores


def averaging_weights(scores: np.ndarray, n: int = N_AVERAGED, temperature: float = AVERAGING_TEMPERATURE):
    """The n best cells of ``scores`` (flat indices, best first; ties by index) and their weights ∝
    exp(−(score − min) / (temperature · min)), summing to 1."""
    flat = np.asarray(scores, dtype=np.float64).ravel()
    order = np.argsort(flat, kind="stable")[:max(1, min(n, flat.size))]
    best = flat[order[0]]
    w = np.exp(-(flat[order] - best) / (temperature * max(best, 1e-300)))
    return order, w / w.sum()


def variance_scale(residuals: np.ndarray, variances: np.ndarray, prior_pairs: float = CALIBRATION_PRIOR_PAIRS):
    """Per-channel calibration of the Laplace variance from leave-one-out: residuals (l, d) of the averaged
    prediction, variances (l, d) its Laplace variances.  c_j = Σ r² / Σ var per channel, shrunk in log towards the
    pooled ratio with weight ``prior_pairs`` (few labels: mostly pooled), floored at 1 % of the pooled ratio."""
    l = residuals.shape[0]
    pooled = float(np.sum(residuals**2) / max(np.sum(variances), 1e-300))
    pooled = max(pooled, 1e-12)
    per = np.sum(residuals**2, axis=0) / np.maximum(np.sum(variances, axis=0), 1e-300)
    per = np.maximum(per, 1e-2 * pooled)
    return np.exp((l * np.log(per) + prior_pairs * np.log(pooled)) / (l + prior_pairs))

#: weight α of the maps' own variance in the total, tuned on the facial take's coverage (the leave-one-out pairs,
#: drawn from the labelled take, cannot see how far a performance lies from it: choosing α on them over-shrank
#: the scale and lowered the coverage there)
MAP_WEIGHT = 0.005


def leverage(design: np.ndarray, Zf: np.ndarray, penalties: np.ndarray) -> np.ndarray:
    """Ridge leverages h (T, K, p) of regressors Zf (T, d) under a design (n, d) with penalties (K, p): per marker
    PCA component j, 1/n + (z − z̄)ᵀ (Dᵀ D + pen_kj I)⁻¹ (z − z̄), D the centred design (the free intercept's and
    the slope's share of the fitted value's variance, in units of the noise variance).  Large far from the
    labelled poses."""
    zm = design.mean(axis=0)
    Dc = design - zm
    _, S, Rt = np.linalg.svd(Dc, full_matrices=False)
    keep = S > 1e-10 * max(S.max(initial=0.0), 1e-300)
    S, Rt = S[keep], Rt[keep]
    Zc = Zf - zm
    q2 = (Zc @ Rt.T) ** 2  # (T, r)
    rest = np.maximum(np.sum(Zc**2, axis=1) - q2.sum(axis=1), 0.0)  # outside the design's span
    pens = np.asarray(penalties, dtype=np.float64)
    h = np.einsum("tr,rkp->tkp", q2, 1.0 / (S[:, None, None] ** 2 + pens[None]))
    return 1.0 / design.shape[0] + h + rest[:, None, None] / pens[None]


def map_variance_terms(Hinv: np.ndarray, BT: np.ndarray, noise: float) -> np.ndarray:
    """(M ∘ M) / σ² (d, p), M = H⁻¹ Bᵀ (Bᵀ = Wᵀ diag(w) V, the pose's sensitivity to marker PCA coordinate j):
    the per-channel pose variance a unit leverage of component j adds (``leverage``)."""
    M = Hinv @ BT
    return M**2 / noise


def fit_map(X_l, Yn_l, pca: MarkerPCA, prior: PosePrior, lo, hi, *, features=None, channel_weights=None,
            noise: float | None = None, tau: float | None = None, noise_grid=DEFAULT_NOISE_GRID,
            tau_grid=DEFAULT_TAU_GRID, n_averaged: int = N_AVERAGED, progress=None):
    """The fitted MapEnsemble and the leave-one-out scores (nσ, nλ) (None when σ², λ are given).

    Selecting: ``loo_select``, then the ``n_averaged`` best settings refitted on every label (``fit_linear_map``)
    and averaged.  Given noise (scene units²) and tau (λ): one map.  Either way, with at least 3 labels, the
    variance scale from the leave-one-out errors of the (averaged) prediction (``variance_scale``), else ones.
    features / channel_weights from ``init.channel_weights``.  progress: optional ``progress(done, total)`` over
    the leave-one-out pairs (one call (1, 1) when fewer than 3 labels)."""
    if (noise is None) != (tau is None):
        raise ValueError("noise and tau must be given together (or both left None to select them)")
    l, d = Yn_l.shape
    if noise is None:
        if l < 3:
            raise ValueError(f"X_l: leave-one-out needs at least 3 labelled pairs, got {l}")
        noises, taus = _grid(pca, noise_grid, tau_grid)
    else:
        noises, taus = np.array([float(noise)]), np.array([float(tau)])
    scores, w, Zsel, Vsel = None, np.ones(1), None, None
    settings = [(0, 0)]
    if l >= 3:
        system = _loo_system(X_l, Yn_l, pca, taus, features)
        Zhat = loo_predictions(X_l, Yn_l, pca, prior, lo, hi, noises, taus, features=features,
                               progress=progress if noise is None else None, system=system)
        if noise is None:
            scores = _scores(Zhat, Yn_l, channel_weights)
            order, w = averaging_weights(scores, n_averaged)
            settings = [divmod(int(k), taus.size) for k in order]
        # the Laplace variances of the left-out poses under the averaged settings (one Cholesky per pair and map)
        Zsel = np.stack([Zhat[:, a, b] for a, b in settings])  # (K, l, d)
        P = prior.precision
        Vsel = np.stack([_inverse_diagonal(system[0][:, b] / noises[a] + P) for a, b in settings])
    if progress is not None and noise is not None:
        progress(1, 1)
    maps = [fit_linear_map(X_l, Yn_l, pca, noise=noises[a], tau=taus[b], features=features) for a, b in settings]
    scale, alpha, loo_poses = np.ones(d), 0.0, None
    pens = np.stack([taus[b] * pca_penalty_scale(pca) for _, b in settings])  # (K, p)
    if Zsel is not None:
        loo_poses = np.einsum("k,kid->id", w, Zsel)
        scale = variance_scale(loo_poses - Yn_l, np.einsum("k,kid->id", w, Vsel))
        alpha = MAP_WEIGHT
    log.debug("generative fit: l=%d, %d PCs, %d map(s), best noise=%.3g, tau=%.3g", l, pca.variances.size,
              len(maps), maps[0].noise, maps[0].tau)
    return MapEnsemble(maps=maps, weights=np.asarray(w, dtype=np.float64), scale=scale,
                       design=_features(Yn_l, features), penalties=pens, map_weight=alpha,
                       features=None if features is None else np.asarray(features, dtype=np.float64),
                       loo_poses=loo_poses), scores
