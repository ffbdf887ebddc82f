"""Step 3 of the generative family: what shapes the linear map before it sees a label — the principal axes of all
mocap frames (``marker_pca``, the map's prior) and each target channel's unit-free relevance
(``channel_relevance``, ``channel_weights``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MarkerPCA", "marker_pca", "channel_relevance", "channel_weights", "CHANNEL_WEIGHTINGS"]

CHANNEL_WEIGHTINGS = ("range", "none")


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
