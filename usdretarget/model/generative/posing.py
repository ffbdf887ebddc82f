"""Step 7 of the generative family: posing completion with the Gaussian pose prior.

The unknown channels are the prior conditioned on the known ones, mean m_u − P_uu⁻¹ P_uk (y_k − m_k) (closed form),
solved as a box QP inside their seen range (the closed form when it lies inside); the known values are kept.
"""

from __future__ import annotations

import numpy as np

from ..box_qp import solve_box_qp

__all__ = ["complete_pose"]


def complete_pose(gen, values_n: np.ndarray, known: np.ndarray) -> np.ndarray:
    """values_n (d,) standardised (read only where known), known (d,) bool -> yₙ (d,) on the fitted model ``gen``."""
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
