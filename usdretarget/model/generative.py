"""Generative linear retargeting with a Gaussian pose prior (issue 6's "generative" variant of the model).

Model, in the per-channel standardised target space yₙ = (y − mean) / std:
- pose prior:   yₙ ~ N(m, C), fitted to the unlabelled target poses together with the labelled ones
  (``fit_pose_prior``); every pose also lies inside the range of values seen for each channel (``seen_bounds``);
- markers:      x = W yₙ + b + ε, ε ~ N(0, σ² I) (scene units), the linear map learnt from the labelled pairs with
  the Gaussian prior  rows of Uᵀ W ~ N(0, τ s_r / d_y · I)  where U, s are the principal axes and variances of all
  mocap frames (labelled + unlabelled, ``marker_pca``): the map can only move markers the way the actor's face
  moves, in proportion to how much it moves that way.  Its posterior mean is a ridge regression with one penalty
  per principal axis, λ_r = σ² d_y / (τ s_r) (``fit_linear_map``);
- the two hyper-parameters (σ², τ) are chosen by leave-one-out over the labelled pairs, scoring each left-out pose
  by the same bounded MAP solve used at run time (``loo_select``);
- each frame is retargeted as the bounded MAP pose  argmin ‖x_o − W_o yₙ − b_o‖²/(2σ²) + (yₙ − m)ᵀC⁻¹(yₙ − m)/2
  inside the seen range, over the observed marker coordinates o only (``solve_frames``); an optional temporal term
  ‖yₙ,t − yₙ,t−1‖² / (2 (σ_t Δt)²) solves a whole shot jointly (``smooth_frames``).

Conventions: rows are frames/poses; markers flatten as X[t, 3m + c] in scene units; times are seconds.
Pure numpy/scipy (no pxr).  ``GenerativeRetargeter`` chains the steps in scikit-learn style.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ._validation import check_mask, check_matrix, check_same_rows
from .gen_qp import solve_box_qp

__all__ = [
    "TargetStandardizer",
    "PosePrior",
    "MarkerPCA",
    "LinearMap",
    "standardize_targets",
    "fit_pose_prior",
    "seen_bounds",
    "marker_pca",
    "channel_relevance",
    "fit_linear_map",
    "loo_select",
    "solve_frames",
    "hidden_marker_weights",
    "smooth_frames",
    "GenerativeRetargeter",
]

log = logging.getLogger("usdretarget.model.generative")

DEFAULT_NOISE_GRID = tuple(np.logspace(-7.0, -1.0, 13))  # σ² relative to the largest mocap principal variance
DEFAULT_TAU_GRID = tuple(np.logspace(-2.0, 4.0, 13))  # prior scale of the map relative to the mocap variance


# ----------------------------------------------------------------------------------------------- target space
@dataclass
class TargetStandardizer:
    """Per-channel standardisation of the target: yₙ = (y − mean) / scale on the active (non-constant) channels."""

    mean: np.ndarray  # (dy,)
    scale: np.ndarray  # (dy,) 1 for constant channels
    constant: np.ndarray  # (dy,) bool

    @property
    def active(self) -> np.ndarray:
        return ~self.constant

    def transform(self, Y: np.ndarray) -> np.ndarray:
        """(T, dy) -> (T, dy_active)."""
        return ((Y - self.mean) / self.scale)[:, self.active]

    def inverse_transform(self, Yn: np.ndarray) -> np.ndarray:
        """(T, dy_active) -> (T, dy); constant channels restored to their value."""
        Y = np.tile(self.mean, (Yn.shape[0], 1))
        Y[:, self.active] += Yn * self.scale[self.active]
        return Y


def standardize_targets(Y_all: np.ndarray, *, constant_tol: float = 1e-10) -> TargetStandardizer:
    """Fit the standardisation on all target poses Y_all (n, dy); channels with std ≤ constant_tol are constant."""
    mean = Y_all.mean(axis=0)
    std = Y_all.std(axis=0)
    constant = std <= constant_tol * max(1.0, float(np.abs(Y_all).max(initial=0.0)))
    if constant.all():
        raise ValueError("Y: every target channel is constant over the labelled and unlabelled poses")
    if constant.any():
        log.warning("target channel(s) %s are constant over the poses and are kept at their value",
                    np.flatnonzero(constant).tolist())
    return TargetStandardizer(mean=mean, scale=np.where(constant, 1.0, std), constant=constant)


@dataclass
class PosePrior:
    """Gaussian over standardised poses: mean (d,), cov (d, d), precision (d, d)."""

    mean: np.ndarray
    cov: np.ndarray
    precision: np.ndarray


def fit_pose_prior(Yn_all: np.ndarray, *, shrinkage: float = 0.05, weight: float = 1.0) -> PosePrior:
    """Gaussian prior over standardised poses Yn_all (n, d): sample mean and covariance (1/n) shrunk towards the
    identity, C = (1 − s)·S + s·I (s = ``shrinkage`` in [0, 1]); ``weight`` multiplies the precision (1 = plain
    Bayes; < 1 trusts the prior less)."""
    if not 0.0 <= shrinkage <= 1.0:
        raise ValueError(f"shrinkage must be in [0, 1], got {shrinkage}")
    if weight <= 0:
        raise ValueError(f"weight must be > 0, got {weight}")
    mean = Yn_all.mean(axis=0)
    D = Yn_all - mean
    S = D.T @ D / max(1, Yn_all.shape[0])
    C = (1.0 - shrinkage) * S + shrinkage * np.eye(S.shape[0])
    w, V = np.linalg.eigh(C)
    w = np.maximum(w, 1e-8 * max(1e-300, w.max()))
    P = (V / w) @ V.T * weight
    return PosePrior(mean=mean, cov=C, precision=0.5 * (P + P.T))


def seen_bounds(Yn_all: np.ndarray, *, margin: float = 0.0):
    """Seen range of each standardised channel, widened by ``margin`` × its width: (lo (d,), hi (d,))."""
    lo, hi = Yn_all.min(axis=0), Yn_all.max(axis=0)
    pad = margin * (hi - lo)
    return lo - pad, hi + pad


# ----------------------------------------------------------------------------------------------- marker space
@dataclass
class MarkerPCA:
    """Principal axes of the mocap frames: mean (dx,), components (dx, r) orthonormal columns, variances (r,)."""

    mean: np.ndarray
    components: np.ndarray
    variances: np.ndarray


def marker_pca(X_all: np.ndarray, *, rel_tol: float = 1e-10) -> MarkerPCA:
    """PCA (1/n covariance) of all mocap frames X_all (n, dx); axes with variance ≤ rel_tol × the largest dropped."""
    mean = X_all.mean(axis=0)
    D = X_all - mean
    _, sv, Vt = np.linalg.svd(D, full_matrices=False)
    var = sv**2 / max(1, X_all.shape[0])
    if var.size == 0 or var[0] <= 0:
        raise ValueError("X: the mocap frames do not move (zero variance)")
    keep = var > rel_tol * var[0]
    return MarkerPCA(mean=mean, components=Vt[keep].T.copy(), variances=var[keep])


@dataclass
class LinearMap:
    """x ≈ W yₙ + b: W (dx, d) scene units per standardised unit, b (dx,), noise variance σ² (scene units²)."""

    W: np.ndarray
    b: np.ndarray
    noise: float
    tau: float


class _DualRidge:
    """Ridge per PC coordinate with unpenalised bias, in dual form: Xp (l, r) PC coordinates, Yn (l, d).
    The eigen-decomposition of the centred Gram matrix is shared by every penalty vector."""

    def __init__(self, Xp: np.ndarray, Yn: np.ndarray):
        self.ym, self.xm = Yn.mean(axis=0), Xp.mean(axis=0)
        self.Yc = Yn - self.ym
        e, Q = np.linalg.eigh(self.Yc @ self.Yc.T)
        self.e, self.A = np.maximum(e, 0.0), self.Yc.T @ Q  # (l,), (d, l)
        self.QX = Q.T @ (Xp - self.xm)  # (l, r)

    def solve(self, penalties: np.ndarray):
        """penalties (r,) -> (Wp (r, d), bp (r,))."""
        Wp = (self.A @ (self.QX / (self.e[:, None] + penalties[None, :]))).T
        return Wp, self.xm - Wp @ self.ym


def _ridge_pc(Xp: np.ndarray, Yn: np.ndarray, penalties: np.ndarray):
    """One ridge fit (see _DualRidge)."""
    return _DualRidge(Xp, Yn).solve(penalties)


def channel_relevance(Yn_all: np.ndarray) -> np.ndarray:
    """Unit-free relevance of each standardised channel, r_j = std_j / seen range_j (max 1): how much of its range
    a channel typically uses.  A channel that is rarely far from rest (small r) gets a smaller a-priori share of
    the marker motion and a smaller weight in the leave-one-out score; for blend-shape weights (ranges about 1)
    this equals measuring every channel in the same weight units, for mixed units it stays unit-free."""
    width = Yn_all.max(axis=0) - Yn_all.min(axis=0)  # standardised: std is 1, so r = 1 / width
    r = 1.0 / np.maximum(width, 1e-12)
    return r / r.max()


def fit_linear_map(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, *, noise: float, tau: float,
                   features: np.ndarray | None = None) -> LinearMap:
    """Posterior-mean linear map from the labelled pairs X_l (l, dx), Yn_l (l, d) under the PCA-shaped prior.

    noise: σ² in scene units²; tau: prior scale (rows of UᵀW ~ N(0, τ s_r/d · F Fᵀ)); features F (d, d) or None
    (identity), e.g. diag(channel_relevance).
    """
    d = Yn_l.shape[1]
    pen = noise * d / (tau * pca.variances)
    Xp = (X_l - pca.mean) @ pca.components
    Wp, bp = _ridge_pc(Xp, Yn_l if features is None else Yn_l @ features.T, pen)
    if features is not None:
        Wp = Wp @ features
    return LinearMap(W=pca.components @ Wp, b=pca.mean + pca.components @ bp, noise=float(noise), tau=float(tau))


# ----------------------------------------------------------------------------------------------- MAP solve
def _map_system(W_o: np.ndarray, r_o: np.ndarray, noise: float, prior: PosePrior):
    """Hessian (d, d) and linear terms (T, d) of the per-frame MAP objective given observed rows W_o (k, d) and
    observed residual targets r_o = x_o − b_o (T, k)."""
    H = W_o.T @ W_o / noise + prior.precision
    g = r_o @ W_o / noise + prior.precision @ prior.mean
    return 0.5 * (H + H.T), g


def _frame_groups(X, observed, weights, lmap: LinearMap, prior: PosePrior):
    """Yield (rows, H, g) of the per-frame MAP systems.  weights (T, dx) relative precisions of each coordinate
    (1 observed, 0 unobserved, in between a pseudo-observation) or None (then ``observed`` or everything)."""
    T = X.shape[0]
    if weights is None and observed is None:
        H, g = _map_system(lmap.W, X - lmap.b, lmap.noise, prior)
        yield np.arange(T), H, g
        return
    if weights is None:
        weights = observed.astype(np.float64)
    binary = np.all((weights == 0.0) | (weights == 1.0), axis=1)
    rows_b = np.flatnonzero(binary)
    if rows_b.size:
        patterns, inverse = np.unique(weights[rows_b] > 0, axis=0, return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        for p, obs in enumerate(patterns):
            rows = rows_b[inverse == p]
            cols = np.flatnonzero(obs)
            H, g = _map_system(lmap.W[cols], X[np.ix_(rows, cols)] - lmap.b[cols], lmap.noise, prior)
            yield rows, H, g
    rows_w = np.flatnonzero(~binary)
    for start in range(0, rows_w.size, 256):
        rows = rows_w[start:start + 256]
        w = weights[rows] / lmap.noise  # (k, dx)
        H = np.einsum("jd,kj,je->kde", lmap.W, w, lmap.W) + prior.precision
        g = (w * (X[rows] - lmap.b)) @ lmap.W + prior.precision @ prior.mean
        yield rows, 0.5 * (H + np.swapaxes(H, 1, 2)), g


def solve_frames(X: np.ndarray, observed: np.ndarray | None, lmap: LinearMap, prior: PosePrior, lo, hi, *,
                 weights: np.ndarray | None = None) -> np.ndarray:
    """Bounded MAP pose of every frame: X (T, dx) scene units, observed (T, dx) bool or None (all) -> Yn (T, d).

    Unobserved coordinates are never read (their rows of the map are dropped).  ``weights`` (T, dx), when given,
    replaces ``observed``: the precision of each coordinate relative to 1/σ² (0 = unobserved).  Frames sharing an
    observation pattern share one Hessian; a frame with nothing observed gets the prior's bounded mode.
    """
    out = np.empty((X.shape[0], lmap.W.shape[1]))
    for rows, H, g in _frame_groups(X, observed, weights, lmap, prior):
        out[rows] = solve_box_qp(H, g, lo, hi)
    return out


def _frame_terms(X, observed, lmap, prior, weights=None):
    """Per-frame (H_t, g_t) stacks for the joint (smoothed) objective."""
    T, d = X.shape[0], lmap.W.shape[1]
    Hs = np.empty((T, d, d))
    gs = np.empty((T, d))
    for rows, H, g in _frame_groups(X, observed, weights, lmap, prior):
        Hs[rows] = H
        gs[rows] = g
    return Hs, gs


def hidden_marker_weights(X: np.ndarray, observed: np.ndarray, times_s: np.ndarray, noise: float,
                          marker_var: np.ndarray):
    """Pseudo-observations for hidden marker coordinates: the last observed value, trusted less the longer ago it
    was seen (a random walk): variance σ² + min(q_j · gap_s, v_j), q_j the mean squared velocity of coordinate j
    over the observed consecutive frames (scene units² per second), v_j its variance over the training frames.

    X (T, dx) with hidden entries arbitrary (never read), observed (T, dx) bool, times_s (T,) increasing.
    Returns (X_filled (T, dx), weights (T, dx) relative precisions: 1 observed, 0 never seen before, else < 1).
    """
    T = X.shape[0]
    idx = np.where(observed, np.arange(T)[:, None], -1)
    np.maximum.accumulate(idx, axis=0, out=idx)
    seen = idx >= 0
    last = np.where(seen, idx, 0)
    X_filled = np.where(observed, X, np.take_along_axis(np.where(observed, X, 0.0), last, axis=0))
    dt = np.diff(times_s)
    both = observed[1:] & observed[:-1]
    inc = np.where(both, (np.diff(np.where(observed, X, 0.0), axis=0) ** 2) / dt[:, None], 0.0)
    q = inc.sum(axis=0) / np.maximum(both.sum(axis=0), 1)
    gap = times_s[:, None] - times_s[last]
    var = noise + np.minimum(q[None, :] * gap, marker_var[None, :])
    weights = np.where(observed, 1.0, np.where(seen, noise / var, 0.0))
    return X_filled, weights


def smooth_frames(X, observed, lmap: LinearMap, prior: PosePrior, lo, hi, *, times_s: np.ndarray,
                  temporal_sigma: float, Y0: np.ndarray | None = None, max_iter: int = 500,
                  weights: np.ndarray | None = None) -> np.ndarray:
    """Whole-shot bounded MAP with the temporal term Σ_t ‖y_t − y_{t−1}‖² / (2 (σ_t Δt_t)²).

    temporal_sigma: σ_t, standardised target units per second.  times_s (T,) increasing seconds.  Solved with
    L-BFGS-B (exact gradient, bounds native) from Y0 (default: the per-frame solution).
    """
    T, d = X.shape[0], lmap.W.shape[1]
    if Y0 is None:
        Y0 = solve_frames(X, observed, lmap, prior, lo, hi, weights=weights)
    if T < 2:
        return Y0
    dt = np.diff(times_s)
    if np.any(dt <= 0):
        raise ValueError("times must be strictly increasing")
    wts = 1.0 / (temporal_sigma * dt) ** 2  # (T-1,)
    Hs, gs = _frame_terms(X, observed, lmap, prior, weights)

    def fun(v):
        Y = v.reshape(T, d)
        HY = np.einsum("tij,tj->ti", Hs, Y)
        D = np.diff(Y, axis=0)
        f = 0.5 * np.sum(Y * HY) - np.sum(gs * Y) + 0.5 * np.sum(wts[:, None] * D**2)
        G = HY - gs
        WD = wts[:, None] * D
        G[1:] += WD
        G[:-1] -= WD
        return f, G.ravel()

    bounds = np.column_stack([np.tile(lo, T), np.tile(hi, T)])
    res = minimize(fun, np.clip(Y0, lo, hi).ravel(), jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": max_iter, "ftol": 1e-13, "gtol": 1e-9})
    return res.x.reshape(T, d)


# ----------------------------------------------------------------------------------------------- selection
def loo_select(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, prior: PosePrior, lo, hi, *,
               noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, channel_weights=None, features=None):
    """Choose (σ², τ) by leave-one-out over the labelled pairs.

    For every grid point and left-out pair i, the map is fitted on the other pairs and pose i is predicted by the
    bounded MAP solve from its markers; the score is the mean squared standardised error.  ``noise_grid`` is
    relative to the largest mocap principal variance; channel_weights (d,) weight each channel's squared error
    (None: equal, i.e. standardised units).  Returns (noise, tau, scores (len(noise), len(tau))).
    """
    l, d = Yn_l.shape
    if l < 3:
        raise ValueError(f"X_l: leave-one-out needs at least 3 labelled pairs, got {l}")
    s1 = float(pca.variances[0])
    noises = s1 * np.asarray(noise_grid, dtype=np.float64)
    taus = np.asarray(tau_grid, dtype=np.float64)
    Xp = (X_l - pca.mean) @ pca.components  # (l, r)
    scores = np.zeros((noises.size, taus.size))
    Pm = prior.precision @ prior.mean
    for i in range(l):
        keep = np.arange(l) != i
        ridge = _DualRidge(Xp[keep], Yn_l[keep] if features is None else Yn_l[keep] @ features.T)
        Hs, gs, combos = [], [], []
        for a, nz in enumerate(noises):
            for b, tau in enumerate(taus):
                Wp, bp = ridge.solve(nz * d / (tau * pca.variances))
                if features is not None:
                    Wp = Wp @ features
                H = Wp.T @ Wp / nz + prior.precision
                Hs.append(0.5 * (H + H.T))
                gs.append((Xp[i] - bp) @ Wp / nz + Pm)
                combos.append((a, b))
        Y = solve_box_qp(np.stack(Hs), np.stack(gs), lo, hi)
        sq = (Y - Yn_l[i]) ** 2
        err = np.mean(sq if channel_weights is None else sq * channel_weights, axis=1)
        for (a, b), e in zip(combos, err):
            scores[a, b] += e / l
    a, b = np.unravel_index(np.argmin(scores), scores.shape)
    if a in (0, noises.size - 1) or b in (0, taus.size - 1):
        log.debug("leave-one-out optimum on the edge of the grid (noise index %d, tau index %d)", a, b)
    return float(noises[a]), float(taus[b]), scores


# ----------------------------------------------------------------------------------------------- estimator
class GenerativeRetargeter:
    """Generative linear retargeting with a Gaussian pose prior and bounded MAP per frame (see module doc).

    Hyper-parameters:
      prior_shrinkage  shrinkage of the pose covariance towards I (standardised units), in [0, 1]
      prior_weight     multiplier of the prior precision
      range_margin     widening of each channel's seen range, as a fraction of its width (None: unbounded)
      noise_grid       σ² candidates relative to the largest mocap principal variance (leave-one-out)
      tau_grid         prior-scale candidates of the map (leave-one-out)
      noise, tau       fix them instead of selecting (both or neither)
      temporal_sigma   None (per-frame, default) or σ_t in standardised target units per second: whole-shot
                       smoothing in predict
      frame_rate       frames per second when predict gets times=None
      hidden           "walk" (default) or "drop": how predict treats hidden markers (see predict)
      channel_weighting "range" (default): the map's prior and the leave-one-out score weight each channel by its
                       unit-free relevance (channel_relevance); "none": every standardised channel alike
    Fitted attributes: standardizer_, prior_, lower_, upper_, pca_, map_ (LinearMap), noise_, tau_, loo_scores_,
    n_features_in_ (dx), n_targets_ (dy).
    """

    def __init__(self, *, prior_shrinkage: float = 0.05, prior_weight: float = 0.5, range_margin: float | None = 0.0,
                 noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, noise: float | None = None,
                 tau: float | None = None, temporal_sigma: float | None = None, frame_rate: float = 30.0,
                 channel_weighting: str = "range", hidden: str = "walk"):
        self.prior_shrinkage = prior_shrinkage
        self.prior_weight = prior_weight
        self.range_margin = range_margin
        self.noise_grid = noise_grid
        self.tau_grid = tau_grid
        self.noise = noise
        self.tau = tau
        self.temporal_sigma = temporal_sigma
        self.frame_rate = frame_rate
        self.channel_weighting = channel_weighting
        self.hidden = hidden

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None) -> "GenerativeRetargeter":
        """X_l (l, dx) labelled mocap frames, Y_l (l, dy) their poses; X_unlabeled (m, dx) more mocap frames
        (shape the map's prior); Y_unlabeled (n, dy) more character poses (shape the pose prior and ranges)."""
        X_l = check_matrix(X_l, "X_l", min_rows=2)
        Y_l = check_matrix(Y_l, "Y_l", min_rows=2)
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        X_all, Y_all = X_l, Y_l
        if X_unlabeled is not None:
            X_u = check_matrix(X_unlabeled, "X_unlabeled", n_cols=X_l.shape[1])
            X_all = np.vstack([X_l, X_u])
        if Y_unlabeled is not None:
            Y_u = check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=Y_l.shape[1])
            Y_all = np.vstack([Y_l, Y_u])
        if (self.noise is None) != (self.tau is None):
            raise ValueError("noise and tau must be given together (or both left None to select them)")
        self.n_features_in_, self.n_targets_ = X_l.shape[1], Y_l.shape[1]
        if self.channel_weighting not in ("range", "none"):
            raise ValueError(f"channel_weighting must be 'range' or 'none', got {self.channel_weighting!r}")
        self.standardizer_ = std = standardize_targets(Y_all)
        Yn_all, Yn_l = std.transform(Y_all), std.transform(Y_l)
        self.prior_ = fit_pose_prior(Yn_all, shrinkage=self.prior_shrinkage, weight=self.prior_weight)
        if self.range_margin is None:
            d = Yn_all.shape[1]
            self.lower_, self.upper_ = np.full(d, -np.inf), np.full(d, np.inf)
        else:
            self.lower_, self.upper_ = seen_bounds(Yn_all, margin=self.range_margin)
        self.pca_ = marker_pca(X_all)
        self.marker_var_ = X_all.var(axis=0)
        if self.channel_weighting == "range":
            self.relevance_ = channel_relevance(Yn_all)
            F, cw = np.diag(self.relevance_), self.relevance_**2 / np.mean(self.relevance_**2)
        else:
            self.relevance_ = np.ones(Yn_all.shape[1])
            F, cw = None, None
        if self.noise is None:
            noise, tau, self.loo_scores_ = loo_select(X_l, Yn_l, self.pca_, self.prior_, self.lower_, self.upper_,
                                                      noise_grid=self.noise_grid, tau_grid=self.tau_grid,
                                                      channel_weights=cw, features=F)
        else:
            noise, tau, self.loo_scores_ = float(self.noise), float(self.tau), None
        self.noise_, self.tau_ = noise, tau
        self.map_ = fit_linear_map(X_l, Yn_l, self.pca_, noise=noise, tau=tau, features=F)
        log.debug("generative fit: l=%d, %d PCs, noise=%.3g, tau=%.3g", X_l.shape[0], self.pca_.variances.size,
                  noise, tau)
        return self

    def _check_X(self, X, observed):
        if not hasattr(self, "map_"):
            raise ValueError("GenerativeRetargeter is not fitted: call fit first")
        X = check_matrix(X, "X", finite=False, n_cols=self.n_features_in_)
        obs = ~np.isnan(X) if observed is None else check_mask(observed, "observed", X.shape)
        if np.any(obs & ~np.isfinite(X)):
            raise ValueError("X holds NaN/inf where observed is True")
        return np.where(obs, X, 0.0), (None if obs.all() else obs)

    def predict(self, X, observed=None, times=None) -> np.ndarray:
        """Target poses (T, dy) for mocap frames X (T, dx) scene units.

        observed (T, dx) bool: coordinates to use (None: ~isnan(X)); masked values are never read.  With
        hidden="walk" (default) a hidden coordinate still counts as its last observed value, with a variance
        growing with the time since (hidden_marker_weights); hidden="drop" ignores it.
        times (T,) seconds (None: consecutive frames at frame_rate): the hidden-marker walk and the temporal term.
        """
        if self.hidden not in ("walk", "drop"):
            raise ValueError(f"hidden must be 'walk' or 'drop', got {self.hidden!r}")
        Xf, obs = self._check_X(X, observed)
        T = Xf.shape[0]
        t = np.arange(T) / self.frame_rate if times is None else np.asarray(times, dtype=np.float64)
        if t.shape != (T,):
            raise ValueError(f"times must have shape ({T},), got {t.shape}")
        weights = None
        if obs is not None and self.hidden == "walk" and T > 1:
            if np.any(np.diff(t) <= 0):
                raise ValueError("times must be strictly increasing")
            Xf, weights = hidden_marker_weights(Xf, obs, t, self.map_.noise, self.marker_var_)
        Yn = solve_frames(Xf, obs, self.map_, self.prior_, self.lower_, self.upper_, weights=weights)
        if self.temporal_sigma is not None:
            Yn = smooth_frames(Xf, obs, self.map_, self.prior_, self.lower_, self.upper_, times_s=t,
                               temporal_sigma=float(self.temporal_sigma), Y0=Yn, weights=weights)
        return self.standardizer_.inverse_transform(Yn)

    def reconstruct_markers(self, Y) -> np.ndarray:
        """Markers the model expects for poses Y (T, dy): (T, dx) scene units (fills missing markers)."""
        Yn = self.standardizer_.transform(np.atleast_2d(np.asarray(Y, dtype=np.float64)))
        return Yn @ self.map_.W.T + self.map_.b

    # ---- persistence (flat arrays, JSON/USD/npz friendly) -------------------------------------------------------
    _HYPER = ("prior_shrinkage", "prior_weight", "range_margin", "noise_grid", "tau_grid", "noise", "tau",
              "temporal_sigma", "frame_rate", "channel_weighting", "hidden")

    def to_arrays(self) -> dict:
        """Fitted state as a flat dict of numpy arrays / scalars / strings (``format_version`` included);
        ``GenerativeRetargeter.from_arrays`` rebuilds a model with identical predictions."""
        if not hasattr(self, "map_"):
            raise ValueError("GenerativeRetargeter is not fitted: call fit first")
        d = {"format_version": 1, "model": "generative"}
        for k in self._HYPER:
            v = getattr(self, k)
            d[f"param_{k}"] = "none" if v is None else (np.asarray(v, dtype=np.float64) if k.endswith("grid") else v)
        std, pr, lm = self.standardizer_, self.prior_, self.map_
        d.update({
            "std_mean": std.mean, "std_scale": std.scale, "std_constant": std.constant,
            "prior_mean": pr.mean, "prior_cov": pr.cov, "prior_precision": pr.precision,
            "lower": self.lower_, "upper": self.upper_,
            "pca_mean": self.pca_.mean, "pca_components": self.pca_.components, "pca_variances": self.pca_.variances,
            "marker_var": self.marker_var_, "relevance": self.relevance_,
            "map_W": lm.W, "map_b": lm.b, "map_noise": lm.noise, "map_tau": lm.tau,
            "n_features_in": self.n_features_in_, "n_targets": self.n_targets_,
        })
        return d

    @classmethod
    def from_arrays(cls, d: dict) -> "GenerativeRetargeter":
        """Inverse of to_arrays."""
        if int(d.get("format_version", 0)) != 1 or str(d.get("model", "")) != "generative":
            raise ValueError("from_arrays: not a generative model (format_version 1) dictionary")

        def param(k):
            v = d[f"param_{k}"]
            if isinstance(v, str) and v == "none" or (isinstance(v, np.ndarray) and v.dtype.kind == "U"
                                                      and str(v) == "none"):
                return None
            if k.endswith("grid"):
                return tuple(np.asarray(v, dtype=np.float64))
            if k in ("channel_weighting", "hidden"):
                return str(v)
            return float(v)

        m = cls(**{k: param(k) for k in cls._HYPER})
        m.standardizer_ = TargetStandardizer(mean=np.asarray(d["std_mean"]), scale=np.asarray(d["std_scale"]),
                                             constant=np.asarray(d["std_constant"], dtype=bool))
        m.prior_ = PosePrior(mean=np.asarray(d["prior_mean"]), cov=np.asarray(d["prior_cov"]),
                             precision=np.asarray(d["prior_precision"]))
        m.lower_, m.upper_ = np.asarray(d["lower"]), np.asarray(d["upper"])
        m.pca_ = MarkerPCA(mean=np.asarray(d["pca_mean"]), components=np.asarray(d["pca_components"]),
                           variances=np.asarray(d["pca_variances"]))
        m.marker_var_, m.relevance_ = np.asarray(d["marker_var"]), np.asarray(d["relevance"])
        m.map_ = LinearMap(W=np.asarray(d["map_W"]), b=np.asarray(d["map_b"]), noise=float(d["map_noise"]),
                           tau=float(d["map_tau"]))
        m.noise_, m.tau_, m.loo_scores_ = m.map_.noise, m.map_.tau, None
        m.n_features_in_, m.n_targets_ = int(d["n_features_in"]), int(d["n_targets"])
        return m
