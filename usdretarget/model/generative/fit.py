"""Step 4 of the generative family: the linear map x = W yₙ + b + ε from the labelled pairs under the PCA-shaped
prior (``fit_linear_map``), its two hyper-parameters (σ², τ) chosen by leave-one-out scored with the bounded MAP
solve (``loo_select``); ``fit_map`` chains the two as ``fit`` does.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..box_qp import solve_box_qp
from .init import MarkerPCA
from .prior import PosePrior

__all__ = ["LinearMap", "fit_linear_map", "loo_select", "fit_map", "DEFAULT_NOISE_GRID", "DEFAULT_TAU_GRID"]

log = logging.getLogger("usdretarget.model.generative")

DEFAULT_NOISE_GRID = tuple(np.logspace(-7.0, -1.0, 13))  # σ² relative to the largest mocap principal variance
DEFAULT_TAU_GRID = tuple(np.logspace(-2.0, 4.0, 13))  # prior scale of the map relative to the mocap variance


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


def loo_select(X_l: np.ndarray, Yn_l: np.ndarray, pca: MarkerPCA, prior: PosePrior, lo, hi, *,
               noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, channel_weights=None, features=None,
               progress=None):
    """Choose (σ², τ) by leave-one-out over the labelled pairs.

    For every grid point and left-out pair i, the map is fitted on the other pairs and pose i is predicted by the
    bounded MAP solve from its markers; the score is the mean squared standardised error.  ``noise_grid`` is
    relative to the largest mocap principal variance; channel_weights (d,) weight each channel's squared error
    (None: equal, i.e. standardised units).  progress: optional ``progress(done, total)`` called after each
    left-out pair (done = pairs scored so far, total = l); it only observes.  Returns (noise, tau, scores
    (len(noise), len(tau))).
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
        if progress is not None:
            progress(i + 1, l)
    a, b = np.unravel_index(np.argmin(scores), scores.shape)
    if a in (0, noises.size - 1) or b in (0, taus.size - 1):
        log.debug("leave-one-out optimum on the edge of the grid (noise index %d, tau index %d)", a, b)
    return float(noises[a]), float(taus[b]), scores


def fit_map(X_l, Yn_l, pca: MarkerPCA, prior: PosePrior, lo, hi, *, features=None, channel_weights=None,
            noise: float | None = None, tau: float | None = None, noise_grid=DEFAULT_NOISE_GRID,
            tau_grid=DEFAULT_TAU_GRID, progress=None):
    """(σ², τ) by ``loo_select`` unless both are given, then ``fit_linear_map``: returns (LinearMap, loo scores or
    None).  features / channel_weights from ``init.channel_weights``; noise in scene units².  progress: optional
    ``progress(done, total)`` over the leave-one-out pairs (see ``loo_select``; one call (1, 1) when σ², τ are
    given)."""
    if (noise is None) != (tau is None):
        raise ValueError("noise and tau must be given together (or both left None to select them)")
    if noise is None:
        noise, tau, scores = loo_select(X_l, Yn_l, pca, prior, lo, hi, noise_grid=noise_grid, tau_grid=tau_grid,
                                        channel_weights=channel_weights, features=features, progress=progress)
    else:
        noise, tau, scores = float(noise), float(tau), None
    lmap = fit_linear_map(X_l, Yn_l, pca, noise=noise, tau=tau, features=features)
    if progress is not None and scores is None:
        progress(1, 1)
    log.debug("generative fit: l=%d, %d PCs, noise=%.3g, tau=%.3g", X_l.shape[0], pca.variances.size, noise, tau)
    return lmap, scores
