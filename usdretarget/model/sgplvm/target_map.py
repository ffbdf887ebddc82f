"""Target mapping: latent points -> normalised character parameters (ALGORITHM.md "Target mapping" [P, eq 18]).

y*(z) = Yᵀ K_Y⁻¹ k_Y(z) (the Y-GP posterior mean); the per-frame predictive variance
σ_Y²(z) = θ1 + 1/θ3 − k_Y(z)ᵀ K_Y⁻¹ k_Y(z) (normalised units², shared by every parameter of the frame) [C].
Undoing the normalisation (and turning the variance into a per-parameter standard deviation in parameter units) is
the caller's job (``Normalizer.inverse_transform`` / ``inverse_transform_std``; ``Retargeter.map_target`` does it).
"""

from __future__ import annotations

import numpy as np

from ..validation import check_array
from .gp import GPMap

__all__ = ["map_target"]


def map_target(model, Z, return_var: bool = False):
    """Normalised target parameters at latents Z.

    model       a trained :class:`~usdretarget.model.sgplvm.SharedGPLVM` (uses ``model.gp_y``) or a GPMap.
    Z           (T, dz) latent points (or (dz,) for one frame).
    return_var  also return the normalised predictive variance (T,).
    Returns Yn (T, dy_a) [, var (T,)]; a 1-D Z gives Yn (dy_a,) [, var scalar].
    """
    gp = model if isinstance(model, GPMap) else model.gp_y
    single = np.ndim(Z) == 1
    Z = check_array(np.atleast_2d(Z), "Z", ndim=2)
    if Z.shape[1] != gp.latent_dim:
        raise ValueError(f"Z must have {gp.latent_dim} column(s) (the latent dimension), got shape {Z.shape}")
    Ks = gp.cross_kernel(Z)
    Yn = Ks @ gp.alpha
    if not return_var:
        return Yn[0] if single else Yn
    var = gp.var_from_kernel(Ks)
    return (Yn[0], float(var[0])) if single else (Yn, var)
