"""The run-time steps of the generative model family that ``usdretarget.model.generative`` does not expose as
functions: source mapping with the three modes, the Laplace posterior covariance of the per-frame MAP, marker
reconstruction and posing completion.  They only chain ``generative``'s public functions on a fitted
:class:`~usdretarget.model.generative.GenerativeRetargeter` (``gen``); the ``Retargeter`` and the graph nodes call them.

Conventions: rows are frames; markers X[t, 3m + c] in scene units; Yn (T, d) are standardised active target
channels (the generative family's latent); times are seconds.

Modes (the ``Retargeter``'s ``mode`` option):
  "online"       each frame its own bounded MAP; a hidden marker coordinate counts as its last observed value with
                 a variance growing with the time since it was seen (``hidden_marker_weights``): causal, it only
                 reads past frames.
  "independent"  each frame alone: hidden coordinates are dropped (the frames can be mapped in any order).
  "offline"      as "online", then the whole shot is solved jointly with the temporal term
                 ‖yₙ,t − yₙ,t−1‖² / (2 (σ_t Δt)²) (``smooth_frames``), σ_t = ``temporal_sigma`` in standardised
                 target units per second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from .gen_qp import solve_box_qp
from .generative import GenerativeRetargeter, hidden_marker_weights, smooth_frames, solve_frames

__all__ = [
    "GENERATIVE_MODES",
    "GenerativeSourceMap",
    "generative_map_source",
    "reconstruct_markers",
    "posterior_covariance",
    "complete_pose_generative",
    "assemble_generative",
]

GENERATIVE_MODES = ("online", "offline", "independent")


@dataclass
class GenerativeSourceMap:
    """Result of :func:`generative_map_source`: Z (T, d) standardised poses (bounded MAP), X (T, dx) the model's
    markers W Z + b (scene units; observed ones denoised, hidden ones filled), weights (T, dx) the relative
    precision each marker coordinate had in the solve (1 observed, 0 unused, in between a hidden coordinate's
    pseudo-observation)."""

    Z: np.ndarray
    X: np.ndarray
    weights: np.ndarray


def _fitted(gen):
    if not isinstance(gen, GenerativeRetargeter) or not hasattr(gen, "map_"):
        raise ValueError("gen must be a fitted GenerativeRetargeter")
    return gen


def reconstruct_markers(gen: GenerativeRetargeter, Z: np.ndarray) -> np.ndarray:
    """Markers the linear map gives for standardised poses Z (T, d): (T, dx) scene units."""
    lm = _fitted(gen).map_
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    if Z.shape[1] != lm.W.shape[1]:
        raise ValueError(f"Z must have {lm.W.shape[1]} column(s) (the active target channels), got shape {Z.shape}")
    return Z @ lm.W.T + lm.b


def generative_map_source(gen: GenerativeRetargeter, X: np.ndarray, observed: np.ndarray, *, times_s: np.ndarray,
                          mode: str = "online", temporal_sigma: float = 30.0) -> GenerativeSourceMap:
    """Bounded MAP poses of a shot.  X (T, dx) scene units (values where ~observed are never read), observed
    (T, dx) bool, times_s (T,) strictly increasing seconds, mode in GENERATIVE_MODES (see the module doc),
    temporal_sigma σ_t (standardised target units per second, "offline" only; inf = no temporal term)."""
    gen = _fitted(gen)
    if mode not in GENERATIVE_MODES:
        raise ValueError(f"mode must be one of {GENERATIVE_MODES}, got {mode!r}")
    observed = np.asarray(observed, dtype=bool)
    Xf = np.where(observed, X, 0.0)
    T = Xf.shape[0]
    obs = None if observed.all() else observed
    weights = None
    if obs is not None and mode != "independent" and T > 1:
        Xf, weights = hidden_marker_weights(Xf, obs, times_s, gen.map_.noise, gen.marker_var_)
    lo, hi = gen.lower_, gen.upper_
    Z = solve_frames(Xf, obs, gen.map_, gen.prior_, lo, hi, weights=weights)
    if mode == "offline" and np.isfinite(temporal_sigma):
        if not temporal_sigma > 0:
            raise ValueError(f"temporal_sigma must be > 0, got {temporal_sigma!r}")
        Z = smooth_frames(Xf, obs, gen.map_, gen.prior_, lo, hi, times_s=times_s,
                          temporal_sigma=float(temporal_sigma), Y0=Z, weights=weights)
    if weights is None:
        weights = observed.astype(np.float64)
    return GenerativeSourceMap(Z=Z, X=reconstruct_markers(gen, Z), weights=weights)


def posterior_covariance(gen: GenerativeRetargeter, weights: np.ndarray | None = None) -> np.ndarray:
    """Laplace (Gauss-Newton) posterior covariance of the per-frame MAP, standardised target units.

    The per-frame objective is quadratic, so its Hessian H = Wᵀ diag(w) W / σ² + P (P the pose prior's precision)
    is exact and does not depend on the pose: cov = H⁻¹.  weights (T, dx) relative precisions of the marker
    coordinates (``GenerativeSourceMap.weights``), or None: every marker observed.  Approximations: the bounds
    are ignored (a channel held at the edge of its seen range keeps its unconstrained variance) and so is the
    temporal term of "offline" (an upper bound of the smoother's Laplace variance).
    Returns (d, d) for weights=None, else (T, d, d).
    """
    gen = _fitted(gen)
    W, noise, P = gen.map_.W, gen.map_.noise, gen.prior_.precision
    eye = np.eye(W.shape[1])

    def inv(w):
        H = (W.T * w) @ W / noise + P
        return cho_solve(cho_factor(0.5 * (H + H.T)), eye)

    if weights is None:
        return inv(np.ones(W.shape[0]))
    weights = np.asarray(weights, dtype=np.float64)
    patterns, inverse = np.unique(weights, axis=0, return_inverse=True)
    covs = np.stack([inv(w) for w in patterns])
    return covs[np.asarray(inverse).reshape(-1)]


def complete_pose_generative(gen: GenerativeRetargeter, values_n: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Posing completion with the Gaussian pose prior: values_n (d,) standardised (read only where known), known
    (d,) bool -> yₙ (d,).  The unknown channels are the prior conditioned on the known ones, mean
    m_u − P_uu⁻¹ P_uk (y_k − m_k) (closed form), solved as a box QP inside their seen range (the closed form when
    it lies inside); the known values are returned exactly."""
    gen = _fitted(gen)
    m, P = gen.prior_.mean, gen.prior_.precision
    values_n = np.asarray(values_n, dtype=np.float64)
    known = np.asarray(known, dtype=bool)
    y = np.where(known, values_n, m)
    u = ~known
    if not u.any():
        return y
    Puu = P[np.ix_(u, u)]
    g = Puu @ m[u] - P[np.ix_(u, known)] @ (values_n[known] - m[known])
    y[u] = solve_box_qp(Puu, g[None, :], gen.lower_[u], gen.upper_[u])[0]
    return y


def assemble_generative(*, standardizer, prior, lower, upper, pca, marker_var, relevance, linear_map,
                        loo_scores=None, **hyper) -> GenerativeRetargeter:
    """A fitted GenerativeRetargeter from the results of its fit steps (the attributes ``fit`` sets), for graphs
    that run the steps one node each.  ``hyper``: its constructor keywords (prior_shrinkage, prior_weight, ...)."""
    gen = GenerativeRetargeter(**hyper)
    gen.standardizer_, gen.prior_ = standardizer, prior
    gen.lower_, gen.upper_ = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    gen.pca_, gen.marker_var_, gen.relevance_ = pca, np.asarray(marker_var, dtype=np.float64), relevance
    gen.map_, gen.noise_, gen.tau_, gen.loo_scores_ = linear_map, linear_map.noise, linear_map.tau, loo_scores
    gen.n_features_in_, gen.n_targets_ = int(linear_map.W.shape[0]), int(standardizer.mean.shape[0])
    return gen
