"""Step 7 of the generative family: posing completion with the Gaussian pose prior.

From the given values alone (``complete_pose``): the unknown channels are the prior conditioned on the known ones,
mean m_u − P_uu⁻¹ P_uk (y_k − m_k) (closed form), solved as a box QP inside their seen range (the closed form when
it lies inside); the known values are kept.

With the capture at the pose's frame (``complete_pose_with_capture``): the retargeting MAP of that frame (the
markers through the fitted map, as the source mapping solves it) with the known channels fixed, i.e. the bounded
MAP with lo = hi = the given values on the known channels; with averaged maps, each map's MAP weighted as the
source mapping weights them.
"""

from __future__ import annotations

import numpy as np

from ..box_qp import solve_box_qp
from .fit import as_ensemble

__all__ = ["complete_pose", "complete_pose_with_capture"]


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


def complete_pose_with_capture(gen, values_n: np.ndarray, known: np.ndarray, x: np.ndarray,
                               weights: np.ndarray) -> np.ndarray:
    """The bounded MAP pose of one captured frame with the known channels fixed: values_n (d,) standardised (read
    only where known), known (d,) bool, x (dx,) the frame's markers (scene units, the model's source columns; read
    only where weights > 0), weights (dx,) the relative precision of each coordinate as the source mapping gives
    it (1 observed, 0 unused, in between a hidden marker's last value) -> yₙ (d,) on the fitted model ``gen``."""
    m, P = gen.prior_.mean, gen.prior_.precision
    values_n = np.asarray(values_n, dtype=np.float64)
    known = np.asarray(known, dtype=bool)
    x = np.asarray(x, dtype=np.float64)
    rel = np.asarray(weights, dtype=np.float64)
    y = np.where(known, values_n, m)
    u = ~known
    if not u.any():
        return y
    ens = as_ensemble(gen.map_)
    free = np.zeros(int(u.sum()))
    for lmap, wk in zip(ens.maps, ens.weights):  # as the source mapping: each averaged map solved, then weighted
        w = rel / lmap.noise
        r = np.where(w > 0, x - lmap.b, 0.0)
        H = (lmap.W.T * w) @ lmap.W + P  # the per-frame MAP system of the source mapping
        g = (w * r) @ lmap.W + P @ m
        Huu = 0.5 * (H[np.ix_(u, u)] + H[np.ix_(u, u)].T)
        gu = g[u] - H[np.ix_(u, known)] @ values_n[known]
        free += wk * solve_box_qp(Huu, gu[None, :], gen.lower_[u], gen.upper_[u])[0]
    y[u] = free
    return y
