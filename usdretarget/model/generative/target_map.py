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

__all__ = ["map_target", "posterior_covariance", "reconstruct_markers"]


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


def map_target(gen, Z, weights=None, *, return_var: bool = False, return_std: bool = False):
    """Parameters at standardised poses Z (T, d) of the fitted model ``gen``: Y (T, dy) parameter units (constant
    channels as their value).  weights (T, dx): the marker precisions Z was solved from (None: every marker).
    return_var adds the calibrated posterior variance (T,) (mean of the covariance diagonal, standardised units);
    return_std the calibrated per-parameter std (T, dy), parameter units (0 on constant channels).  Returns Y or (Y[, var][, std])."""
    st = gen.standardizer_
    Z = check_matrix(Z, "Z", n_cols=st.n_active, min_rows=0)
    out = [st.inverse_transform(Z)]
    if return_var or return_std:
        T = Z.shape[0]
        if weights is None:
            cov = np.broadcast_to(posterior_covariance(gen), (T, st.n_active, st.n_active))
        else:
            w = np.asarray(weights, dtype=np.float64)
            if w.shape != (T, gen.n_features_in_):
                raise ValueError(f"observed must have shape {(T, gen.n_features_in_)}, got {w.shape}")
            cov = posterior_covariance(gen, w)
        diag = np.diagonal(cov, axis1=1, axis2=2)
        if return_var:
            out.append(diag.mean(axis=1))
        if return_std:
            out.append(st.inverse_transform_std(np.sqrt(diag)))
    return out[0] if len(out) == 1 else tuple(out)
