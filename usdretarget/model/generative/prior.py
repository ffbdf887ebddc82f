"""Step 2 of the generative family: the Gaussian pose prior yₙ ~ N(m, C) over standardised poses (fitted to the
unlabelled poses with the labelled ones) and the seen range of each channel that bounds every solved pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PosePrior", "fit_pose_prior", "seen_bounds", "pose_bounds"]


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


def pose_bounds(Yn_all: np.ndarray, margin: float | None):
    """The box every pose stays in: ``seen_bounds`` widened by ``margin``, or (−inf, +inf) when margin is None."""
    if margin is None:
        d = Yn_all.shape[1]
        return np.full(d, -np.inf), np.full(d, np.inf)
    return seen_bounds(Yn_all, margin=margin)
