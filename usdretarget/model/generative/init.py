"""Step 3 of the generative family: what shapes the linear map before it sees a label — the principal axes of all
mocap frames (``marker_pca``, the map's prior) and each target channel's unit-free relevance
(``channel_relevance``, ``channel_weights``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MarkerPCA", "marker_pca", "pca_penalty_scale", "N_COMPONENTS", "channel_relevance", "channel_weights", "CHANNEL_WEIGHTINGS"]

CHANNEL_WEIGHTINGS = ("range", "none")
N_COMPONENTS = 30  # marker principal components the map works in
VARIANCE_FLOOR = 1e-3  # normalised variances are floored at this fraction of the largest


@dataclass
class MarkerPCA:
    """Principal axes of the mocap frames: mean (dx,), components (dx, r) orthonormal columns, variances (r,)."""

    mean: np.ndarray
    components: np.ndarray
    variances: np.ndarray


def marker_pca(X_all: np.ndarray, *, n_components: int | None = N_COMPONENTS, rel_tol: float = 1e-10) -> MarkerPCA:
    """PCA (1/n covariance) of all mocap frames X_all (n, dx): the ``n_components`` largest axes (None: all), axes
    with variance ≤ rel_tol × the largest dropped."""
    mean = X_all.mean(axis=0)
    D = X_all - mean
    if D.shape[0] < D.shape[1]:  # fewer frames than coordinates: the (n, n) Gram matrix's eigenvectors
        e, Q = np.linalg.eigh(D @ D.T)
        e, Q = e[::-1], Q[:, ::-1]
        ok = e > 0
        e = np.where(ok, e, 0.0)
        Vt = ((D.T @ Q[:, ok]) / np.sqrt(e[ok])).T
        var = e[ok] / max(1, X_all.shape[0])
    else:  # the (dx, dx) scatter matrix's
        e, Q = np.linalg.eigh(D.T @ D)
        e, Vt = np.maximum(e[::-1], 0.0), Q[:, ::-1].T
        var = e / max(1, X_all.shape[0])
    if var.size == 0 or var[0] <= 0:
        raise ValueError("X: the mocap frames do not move (zero variance)")
    keep = var > rel_tol * var[0]
    if n_components is not None:
        keep &= np.arange(var.size) < n_components
    return MarkerPCA(mean=mean, components=Vt[keep].T.copy(), variances=var[keep])


def pca_penalty_scale(pca: MarkerPCA) -> np.ndarray:
    """1 / v_j (p,): component j's share of the ridge penalty, v_j = max(s_j, VARIANCE_FLOOR · s_1) / mean(s) its
    normalised variance (s the principal variances)."""
    s = np.asarray(pca.variances, dtype=np.float64)
    v = np.maximum(s, VARIANCE_FLOOR * s[0]) / s.mean()
    return 1.0 / v


def channel_relevance(Yn_all: np.ndarray) -> np.ndarray:
    """Unit-free relevance of each standardised channel, r_j = std_j / seen range_j (max 1): how much of its range
    a channel typically uses.  A channel that is rarely far from rest (small r) gets a smaller a-priori share of
    the marker motion and a smaller weight in the leave-one-out score; for blend-shape weights (ranges about 1)
    this equals measuring every channel in the same weight units, for mixed units it stays unit-free."""
    width = Yn_all.max(axis=0) - Yn_all.min(axis=0)  # standardised: std is 1, so r = 1 / width
    r = 1.0 / np.maximum(width, 1e-12)
    return r / r.max()


def channel_weights(Yn_all: np.ndarray, weighting: str = "range"):
    """The channel weighting of the map's prior and of the leave-one-out score: (relevance (d,), F (d, d) or None,
    score weights (d,) or None).  "range": F = diag(relevance), score weights relevance² / mean(relevance²);
    "none": every standardised channel alike (relevance 1, F and score weights None)."""
    if weighting not in CHANNEL_WEIGHTINGS:
        raise ValueError(f"channel_weighting must be 'range' or 'none', got {weighting!r}")
    if weighting == "none":
        return np.ones(Yn_all.shape[1]), None, None
    rel = channel_relevance(Yn_all)
    return rel, np.diag(rel), rel**2 / np.mean(rel**2)
