"""Step 6 of the generative family: target mapping — parameters from standardised poses, with a calibrated posterior
variance as the uncertainty.

Each map's per-frame objective is quadratic, so its Hessian H_k = W_kᵀ diag(w) W_k / σ_k² + P (P the pose prior's
precision) is exact and does not depend on the pose: cov_k = H_k⁻¹ (from its Cholesky factor).  The averaged maps'
covariances are mixed with the averaging weights and scaled per channel by the calibration the fit measured by
leave-one-out (the squared errors of the left-out poses against these variances, ``fit.variance_scale``), so the
std means what it says on poses like the labelled ones.  The variance depends on which marker coordinates the
pose was solved from, through their relative precisions w (``GenerativeSourceMap.weights``).  The bounds and the
temporal term of "offline" enter only through the calibration.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from ..validation import check_matrix
from .fit import leverage, map_variance_terms

__all__ = ["map_target", "pose_variance", "posterior_covariance", "map_variance", "reconstruct_markers"]


def reconstruct_markers(gen, Z: np.ndarray) -> np.ndarray:
    """Markers the linear map gives for standardised poses Z (T, d): (T, dx) scene units."""
    lm = gen.map_
    Z = np.atleast_2d(np.asarray(Z, dtype=np.float64))
    if Z.shape[1] != lm.W.shape[1]:
        raise ValueError(f"Z must have {lm.W.shape[1]} column(s) (the active target channels), got shape {Z.shape}")
    return Z @ lm.W.T + lm.b  # the averaged maps' mean map


def posterior_covariance(gen, weights: np.ndarray | None = None, *, calibrated: bool = True) -> np.ndarray:
    """Posterior covariance of the per-frame pose, standardised target units: the Laplace covariances H_k⁻¹ of the
    averaged maps (weights of ``gen.map_``) mixed, then, with ``calibrated``, scaled per channel by the
    leave-one-out calibration c (cov ← D cov D, D = diag(√c)).  weights (T, dx) relative precisions of the marker
    coordinates, or None: every marker observed.  Returns (d, d) for weights=None, else (T, d, d)."""
    ens, P = gen.map_, gen.prior_.precision
    d = P.shape[0]
    eye = np.eye(d)
    D = np.sqrt(ens.scale) if calibrated else np.ones(d)

    def cov(w):
        C = np.zeros((d, d))
        for lm, wk in zip(ens.maps, ens.weights):
            H = (lm.W.T * w) @ lm.W / lm.noise + P
            C += wk * cho_solve(cho_factor(0.5 * (H + H.T)), eye)
        return C * D[:, None] * D[None, :]

    if weights is None:
        return cov(np.ones(gen.n_features_in_))
    weights = np.asarray(weights, dtype=np.float64)
    patterns, inverse = np.unique(weights, axis=0, return_inverse=True)
    covs = np.stack([cov(w) for w in patterns])
    return covs[np.asarray(inverse).reshape(-1)]


def _unique_rows(weights):
    patterns, inverse = np.unique(weights, axis=0, return_inverse=True)
    return patterns, np.asarray(inverse).reshape(-1)


def map_variance(gen, Z: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The pose variance (T, d) from the uncertainty of the averaged maps themselves (their ridge posteriors given
    the labels), uncalibrated, standardised units: per map k, Σ_j (H_k⁻¹ W_kᵀ diag(w) V)_ij² h_kj(z) / σ_k², h the
    ridge leverage of the frame's pose z in the marker PCA component j (``fit.leverage``): it grows for poses unlike
    the labelled ones.  Zero for an ensemble without a design (written before it, or fitted with < 3 labels)."""
    ens, P = gen.map_, gen.prior_.precision
    T, d = Z.shape
    if ens.design is None or ens.penalties is None:
        return np.zeros((T, d))
    Zf = Z if ens.features is None else Z @ ens.features.T
    h = leverage(ens.design, Zf, ens.penalties)  # (T, K, p)
    V = gen.pca_.components  # (dx, p)
    w_all = np.ones((1, gen.n_features_in_)) if weights is None else weights
    patterns, inverse = _unique_rows(w_all)
    out = np.zeros((T, d))
    for pi, w in enumerate(patterns):
        rows = np.arange(T) if weights is None else np.flatnonzero(inverse == pi)
        for k, (lm, wk) in enumerate(zip(ens.maps, ens.weights)):
            H = (lm.W.T * w) @ lm.W / lm.noise + P
            Hinv = cho_solve(cho_factor(0.5 * (H + H.T)), np.eye(d))
            out[rows] += wk * (h[rows, k] @ map_variance_terms(Hinv, (lm.W.T * w) @ V, lm.noise).T)
    return out


def pose_variance(gen, Z: np.ndarray, weights=None) -> np.ndarray:
    """The calibrated posterior variance (T, d) of the poses Z (T, d), standardised units: the Laplace variance of
    the per-frame MAP plus the averaged maps' own uncertainty (``map_variance``), both with the per-channel
    leave-one-out scale.  weights (T, dx): the marker precisions Z was solved from (None: every marker)."""
    T = Z.shape[0]
    d = gen.standardizer_.n_active
    w = None
    if weights is None:
        cov = np.broadcast_to(posterior_covariance(gen), (T, d, d))
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (T, gen.n_features_in_):
            raise ValueError(f"observed must have shape {(T, gen.n_features_in_)}, got {w.shape}")
        cov = posterior_covariance(gen, w)
    diag = np.diagonal(cov, axis1=1, axis2=2)
    ens = gen.map_
    if ens.map_weight > 0.0:  # the map's own uncertainty, calibrated with the same per-channel scale
        diag = diag + ens.map_weight * ens.scale * map_variance(gen, Z, w)
    return diag


def map_target(gen, Z, weights=None, *, return_var: bool = False, return_std: bool = False):
    """Parameters at standardised poses Z (T, d) of the fitted model ``gen``: Y (T, dy) parameter units (constant
    channels as their value).  weights (T, dx): the marker precisions Z was solved from (None: every marker).
    return_var adds the calibrated posterior variance (T,) (mean of the covariance diagonal, standardised units);
    return_std the calibrated per-parameter std (T, dy), parameter units (0 on constant channels).  Returns Y or (Y[, var][, std])."""
    st = gen.standardizer_
    Z = check_matrix(Z, "Z", n_cols=st.n_active, min_rows=0)
    out = [st.inverse_transform(Z)]
    if return_var or return_std:
        diag = pose_variance(gen, Z, weights)
        if return_var:
            out.append(diag.mean(axis=1))
        if return_std:
            out.append(st.inverse_transform_std(np.sqrt(diag)))
    return out[0] if len(out) == 1 else tuple(out)
