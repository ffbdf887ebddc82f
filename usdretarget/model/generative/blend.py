"""Optional step 4b of the generative family: a nonlinear regressor from markers to standardised poses, stacked
per channel with the generative poses by leave-one-out.

Regressor (``fit_kernel_ridge``): kernel ridge regression on the marker PCA coordinates of the family
(``marker_pca``), normalised the paper's way (centred, divided by one scalar: the root mean principal variance of
all mocap frames), kernel k(u, u') = exp(−‖u − u'‖² / (2ℓ²)) + 1 (the constant is an intercept with a penalty).
Its length scale ℓ (a multiple of the median distance between labelled frames) and penalty λ are chosen by the
closed-form leave-one-out of kernel ridge, e_i = r_i / (1 − H_ii) with H = K (K + λI)⁻¹: one eigendecomposition of
K per length scale, shared by every λ.  The score is the family's channel-weighted mean squared error.

Stacking (``stacking_weights``): per channel c the weight α_c ∈ [0, 1] of the regressor that minimises the
leave-one-out squared error of (1 − α) ẑ_gen + α ẑ_reg over the labelled pairs (closed form), shrunk towards 0 by
l / (l + ``STACK_PRIOR_PAIRS``) so that few labels cannot overfit it.  The pose of a frame is
clip((1 − α) ẑ_gen + α ẑ_reg) to the seen range (``blend_poses``).

The regressor needs every marker: a frame with a hidden marker coordinate gets its hidden coordinates filled from
the generative reconstruction W ẑ_gen + b first (hidden="fill", the default: measured better on the occluded
frames) or α = 0 (hidden="off").  The posterior variance of
a blended frame is the generative one scaled per channel by the ratio of the blend's leave-one-out mean squared
error to the generative one's (``variance_ratio``), so the calibration keeps its meaning.

Conventions: rows are frames/poses; markers X[t, 3m + c] in scene units; poses in standardised target units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .init import MarkerPCA

__all__ = ["KernelRidge", "BlendStep", "fit_kernel_ridge", "stacking_weights", "variance_ratio", "fit_blend",
           "blend_poses", "blended_frames", "generative_loo_poses", "blend_to_arrays",
           "blend_from_arrays", "BLEND_MIN_LABELS", "LENGTH_SCALES", "PENALTIES", "STACK_PRIOR_PAIRS", "BLEND_HIDDEN"]

BLEND_MIN_LABELS = 3  # the stacking weights are chosen by leave-one-out: fewer pairs leave nothing to score

#: length scale candidates, multiples of the median distance between the labelled frames' normalised coordinates
LENGTH_SCALES = (0.5, 1.0, 2.0, 4.0)
#: penalty candidates λ of the kernel ridge (kernel values are in [0, 2])
PENALTIES = tuple(np.logspace(-4.0, 1.0, 11))
#: the stacking weights shrink towards 0 by l / (l + STACK_PRIOR_PAIRS)
STACK_PRIOR_PAIRS = 20.0
BLEND_HIDDEN = ("off", "fill")


@dataclass
class KernelRidge:
    """ẑ(x) = k(u(x), U)ᵀ A, u(x) = (x − mean) V / scale: U (l, p) the labelled frames' normalised PCA coordinates,
    A (l, d) dual coefficients, mean (dx,), V (dx, p), scale (scalar), length ℓ and penalty λ (chosen)."""

    U: np.ndarray
    A: np.ndarray
    mean: np.ndarray
    components: np.ndarray
    scale: float
    length: float
    penalty: float
    Kinv: np.ndarray | None = None

    def confidence(self, X: np.ndarray) -> np.ndarray:
        """f(x) (T,) in [0, 1]: 1 − the GP posterior variance of the regressor at the frames X (kernel above,
        noise variance λ), clipped: 1 at a labelled frame, about 0 far from every labelled frame."""
        k = _kernel(self.coords(X), self.U, self.length)
        return np.clip(1.0 - (2.0 - np.einsum("tl,tl->t", k @ self.Kinv, k)), 0.0, 1.0)

    def coords(self, X: np.ndarray) -> np.ndarray:
        return ((np.asarray(X, dtype=np.float64) - self.mean) @ self.components) / self.scale

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Standardised poses (T, d) for complete mocap frames X (T, dx) scene units."""
        return _kernel(self.coords(X), self.U, self.length) @ self.A


@dataclass
class BlendStep:
    """The fitted blend: regressor (KernelRidge), alpha (d,) stacking weights, var_ratio (d,) the variance scale of
    blended frames, hidden ("off" or "fill"), loo_scores (nℓ, nλ) of the regressor (None when loaded)."""

    regressor: KernelRidge
    alpha: np.ndarray
    var_ratio: np.ndarray
    hidden: str = "fill"
    loo_scores: np.ndarray | None = None


def _sq_dist(A, B):
    d = (A**2).sum(1)[:, None] + (B**2).sum(1)[None, :] - 2.0 * A @ B.T
    return np.maximum(d, 0.0)


def _kernel(A, B, length):
    return np.exp(-_sq_dist(A, B) / (2.0 * length**2)) + 1.0


def _weighted_mse(E, channel_weights, axis):
    sq = E**2 if channel_weights is None else E**2 * channel_weights
    return np.mean(sq, axis=axis)


def fit_kernel_ridge(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, *, channel_weights=None,
                     length_scales=LENGTH_SCALES, penalties=PENALTIES):
    """The kernel ridge regressor of the labelled pairs X_l (l, dx), Yn_l (l, d) with (ℓ, λ) chosen by closed-form
    leave-one-out.  Returns (KernelRidge, LOO predictions (l, d) of the chosen setting, scores (nℓ, nλ))."""
    scale = float(np.sqrt(np.mean(pca.variances)))
    U = ((X_l - pca.mean) @ pca.components) / scale
    D2 = _sq_dist(U, U)
    iu = np.triu_indices(U.shape[0], 1)
    med = float(np.sqrt(np.median(D2[iu]))) if iu[0].size else 1.0
    med = med if med > 0 else 1.0
    lengths = med * np.asarray(length_scales, dtype=np.float64)
    lams = np.asarray(penalties, dtype=np.float64)
    scores = np.empty((lengths.size, lams.size))
    best = (np.inf, None, None, None)
    for a, ell in enumerate(lengths):
        e, Q = np.linalg.eigh(np.exp(-D2 / (2.0 * ell**2)) + 1.0)
        e = np.maximum(e, 0.0)
        QY = Q.T @ Yn_l
        for b, lam in enumerate(lams):
            s = e / (e + lam)
            fitted = Q @ (s[:, None] * QY)
            h = np.einsum("ij,j,ij->i", Q, s, Q)
            loo = Yn_l - (Yn_l - fitted) / np.maximum(1.0 - h, 1e-12)[:, None]
            scores[a, b] = _weighted_mse(loo - Yn_l, channel_weights, None)
            if scores[a, b] < best[0]:
                best = (scores[a, b], a, b, loo, np.clip(1.0 - lam * h / np.maximum(1.0 - h, 1e-12), 0.0, 1.0))
    _, a, b, loo, conf = best
    e, Q = np.linalg.eigh(np.exp(-D2 / (2.0 * lengths[a] ** 2)) + 1.0)
    inv = 1.0 / (np.maximum(e, 0.0) + lams[b])
    A = Q @ ((Q.T @ Yn_l) * inv[:, None])
    reg = KernelRidge(U=U, A=A, mean=pca.mean, components=pca.components, scale=scale, length=float(lengths[a]),
                      penalty=float(lams[b]), Kinv=(Q * inv) @ Q.T)
    return reg, loo, scores, conf


def stacking_weights(Yn_l, Z_gen, Z_reg, prior_pairs: float = STACK_PRIOR_PAIRS, conf=None) -> np.ndarray:
    """Per-channel α (d,) in [0, 1] minimising Σ_i (y − (1 − α) g − α r)² over the left-out poses (l, d) of the
    generative model (Z_gen) and the regressor (Z_reg), shrunk towards 0 by l / (l + prior_pairs)."""
    l = Yn_l.shape[0]
    dg, dr = Yn_l - Z_gen, Z_reg - Z_gen
    if conf is not None:
        dr = dr * conf[:, None]
    alpha = np.clip((dg * dr).sum(0) / np.maximum((dr**2).sum(0), 1e-300), 0.0, 1.0)
    return alpha * (l / (l + prior_pairs))


def variance_ratio(Yn_l, Z_gen, Z_blend, prior_pairs: float = STACK_PRIOR_PAIRS) -> np.ndarray:
    """Per-channel ratio (d,) of the blend's leave-one-out mean squared error to the generative one's, shrunk in log
    towards the pooled ratio with weight prior_pairs (as the family's variance calibration)."""
    l = Yn_l.shape[0]
    eg, eb = ((Z_gen - Yn_l) ** 2).sum(0), ((Z_blend - Yn_l) ** 2).sum(0)
    pooled = max(float(eb.sum() / max(eg.sum(), 1e-300)), 1e-12)
    per = np.maximum(eb / np.maximum(eg, 1e-300), 1e-2 * pooled)
    per = np.where(eg > 0, per, 1.0)  # the generative pose is exact there: so is the blend (α = 0)
    return np.exp((l * np.log(per) + prior_pairs * np.log(pooled)) / (l + prior_pairs))


def blend_poses(step: BlendStep, Z_gen, X_full, lo, hi, alpha_rows=None) -> np.ndarray:
    """clip((1 − α) Z_gen + α ẑ_reg(X_full)) to [lo, hi]: Z_gen (T, d) generative poses, X_full (T, dx) complete
    markers (scene units), alpha_rows (T,) bool or None: frames blended (others keep Z_gen)."""
    Z_gen = np.asarray(Z_gen, dtype=np.float64)
    f = step.regressor.confidence(X_full)[:, None]
    Z = np.clip(Z_gen + step.alpha * f * (step.regressor.predict(X_full) - Z_gen), lo, hi)
    return Z if alpha_rows is None else np.where(np.asarray(alpha_rows, dtype=bool)[:, None], Z, Z_gen)


def blended_frames(step: BlendStep, weights) -> np.ndarray | None:
    """Frames (T,) bool that are blended given the marker precisions of the solve (T, dx) (1 observed), or None
    for every frame (hidden="fill", or weights None: every marker observed)."""
    if weights is None or step.hidden == "fill":
        return None
    return np.asarray(weights, dtype=np.float64).min(axis=1) >= 1.0


def fit_blend(X_l, Yn_l, pca: MarkerPCA, Z_gen_loo, lo, hi, *, channel_weights=None, hidden: str = "fill",
              length_scales=None, penalties=None, prior_pairs: float | None = None) -> BlendStep:
    """The blend step from the labelled pairs X_l (l, dx), Yn_l (l, d), the family's PCA and the generative
    leave-one-out poses Z_gen_loo (l, d) (the averaged maps' bounded MAPs of the left-out pairs); lo / hi (d,) the
    seen range; length_scales / penalties / prior_pairs None: LENGTH_SCALES / PENALTIES / STACK_PRIOR_PAIRS."""
    length_scales = LENGTH_SCALES if length_scales is None else length_scales
    penalties = PENALTIES if penalties is None else penalties
    prior_pairs = STACK_PRIOR_PAIRS if prior_pairs is None else float(prior_pairs)
    if hidden not in BLEND_HIDDEN:
        raise ValueError(f"blend_hidden must be one of {BLEND_HIDDEN}, got {hidden!r}")
    reg, Z_reg, scores, conf = fit_kernel_ridge(X_l, Yn_l, pca, channel_weights=channel_weights,
                                          length_scales=length_scales, penalties=penalties)
    Z_reg = np.clip(Z_reg, lo, hi)
    alpha = stacking_weights(Yn_l, Z_gen_loo, Z_reg, prior_pairs, conf)
    Z_blend = np.clip(Z_gen_loo + alpha * conf[:, None] * (Z_reg - Z_gen_loo), lo, hi)
    return BlendStep(regressor=reg, alpha=alpha, var_ratio=variance_ratio(Yn_l, Z_gen_loo, Z_blend, prior_pairs),
                     hidden=hidden, loo_scores=scores)


def generative_loo_poses(gen, X_l, Yn_l) -> np.ndarray:
    """The averaged maps' leave-one-out poses (l, d) of a fitted GenerativeRetargeter ``gen`` on its labelled pairs
    X_l (l, dx), Yn_l (l, d): each averaged setting's bounded MAP of every left-out pair (``loo_predictions``),
    mixed with the averaging weights.  A model fitted in this process kept them from its fit
    (``MapEnsemble.loo_poses``); a loaded one recomputes them."""
    from .fit import loo_predictions

    kept = getattr(gen.map_, "loo_poses", None)
    if kept is not None and kept.shape == Yn_l.shape:
        return kept

    features = np.diag(gen.relevance_) if gen.channel_weighting == "range" else None
    maps = gen.map_.maps
    noises = np.unique([m.noise for m in maps])
    taus = np.unique([m.tau for m in maps])  # one batched solve over the settings' (σ², λ) grid: shared systems
    Zhat = loo_predictions(X_l, Yn_l, gen.pca_, gen.prior_, gen.lower_, gen.upper_, noises, taus, features=features)
    Z = 0.0
    for lm, wk in zip(maps, gen.map_.weights):
        Z = Z + wk * Zhat[:, np.searchsorted(noises, lm.noise), np.searchsorted(taus, lm.tau)]
    return Z


def blend_to_arrays(step: BlendStep) -> dict:
    """The fitted blend as flat arrays (keys without prefix); ``blend_from_arrays`` inverts it."""
    r = step.regressor
    return {"U": r.U, "A": r.A, "mean": r.mean, "components": r.components, "scale": float(r.scale),
            "length": float(r.length), "penalty": float(r.penalty), "Kinv": r.Kinv, "alpha": step.alpha,
            "var_ratio": step.var_ratio, "hidden": step.hidden}


def blend_from_arrays(d: dict) -> BlendStep:
    reg = KernelRidge(U=np.asarray(d["U"]), A=np.asarray(d["A"]), mean=np.asarray(d["mean"]),
                      components=np.asarray(d["components"]), scale=float(d["scale"]), length=float(d["length"]),
                      penalty=float(d["penalty"]), Kinv=np.asarray(d["Kinv"]))
    return BlendStep(regressor=reg, alpha=np.asarray(d["alpha"]), var_ratio=np.asarray(d["var_ratio"]),
                     hidden=str(d["hidden"]))
