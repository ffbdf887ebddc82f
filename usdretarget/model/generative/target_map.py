"""Step 6 of the generative family: target mapping — parameters from standardised poses, with the Laplace posterior
of the per-frame MAP as the uncertainty.

The per-frame objective is quadratic, so its Hessian H = Wᵀ diag(w) W / σ² + P (P the pose prior's precision) is
exact and does not depend on the pose: cov = H⁻¹ (from its Cholesky factor).  It depends on which marker
coordinates the pose was solved from, through their relative precisions w (``GenerativeSourceMap.weights``).
Approximations: the bounds are ignored (a channel held at the edge of its seen range keeps its unconstrained
variance) and so is the temporal term of "offline" (an upper bound of the smoother's Laplace variance).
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
    return Z @ lm.W.T + lm.b


def posterior_covariance(gen, weights: np.ndarray | None = None) -> np.ndarray:
    """Laplace posterior covariance of the per-frame MAP, standardised target units (see the module doc).
    weights (T, dx) relative precisions of the marker coordinates, or None: every marker observed.
    Returns (d, d) for weights=None, else (T, d, d)."""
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


def map_target(gen, Z, weights=None, *, return_var: bool = False, return_std: bool = False):
    """Parameters at standardised poses Z (T, d) of the fitted model ``gen``: Y (T, dy) parameter units (constant
    channels as their value).  weights (T, dx): the marker precisions Z was solved from (None: every marker).
    return_var adds the posterior variance (T,) (mean of the covariance diagonal, standardised units); return_std
    the per-parameter std (T, dy), parameter units (0 on constant channels).  Returns Y or (Y[, var][, std])."""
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
