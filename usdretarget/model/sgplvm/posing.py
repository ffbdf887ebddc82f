"""Character posing completion (ALGORITHM.md "Character posing completion" [P: Fig. 8; equations C]).

The animator fixes a few target parameters ỹ_O (normalised units); we minimise over z

    w·dy/2·log σ_Y²(z) + Σ_{d∈O} (ỹ_d − μ_{Y,d}(z))² / (2σ_Y²(z)) + ‖z‖²/2

(w = ``logvar_weight``, 1 in the paper's form) from the latents of the Y training rows nearest to ỹ on O (a few
starts, the best kept), with the same damped Fisher-scoring solver as the source mapping.  The output is
μ_Y(z*) for the free parameters, each clipped to the range of its training values (the seen range), and exactly
the given values for the fixed ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from ..validation import check_array, check_mask
from .gp import GPMap
from .source_map import rest_latent, solve_frames, frame_objective

__all__ = ["complete_pose", "PoseCompletion", "posing_objective"]


@dataclass
class PoseCompletion:
    """y (dy_a,) completed normalised pose (given values kept exactly, the others inside their seen range);
    z (dz,) its latent; var σ_Y²(z); energy the objective at z."""

    y: np.ndarray
    z: np.ndarray
    var: float
    energy: float


def _check(gp: GPMap, values_n, known):
    d = gp.d
    values_n = check_array(values_n, "values_n", ndim=1, finite=False)
    if values_n.shape[0] != d:
        raise ValueError(f"values_n must have {d} entries (the model's active target columns), got {values_n.shape[0]}")
    known = check_mask(known, "known", (d,))
    v = np.where(known, values_n, 0.0)
    if not np.all(np.isfinite(v)):
        j = int(np.argmax(~np.isfinite(v)))
        raise ValueError(f"values_n is not finite at known entry {j}")
    return v, known


def posing_objective(model, z, values_n, known, *, logvar_weight: float = 1.0, want: int = 1):
    """The posing objective at latents z (T, dz) (or (dz,)); want 0: F, 1: (F, gradient)."""
    gp = model if isinstance(model, GPMap) else model.gp_y
    v, known = _check(gp, values_n, known)
    Z = np.atleast_2d(np.asarray(z, dtype=np.float64))
    T = Z.shape[0]
    Q = np.where(known, np.inf, 0.0)[None].repeat(T, 0)
    return frame_objective(gp, Z, np.repeat(v[None], T, 0), Q, float(logvar_weight) * 0.5 * gp.d, want=want)


def complete_pose(model, values_n, known, *, logvar_weight: float = 1.0, n_starts: int = 3) -> PoseCompletion:
    """Complete a pose from a few given parameters.

    model          a trained SharedGPLVM (uses ``model.gp_y``) or a GPMap.
    values_n       (dy_a,) normalised target values; only entries where ``known`` is True are read.
    known          (dy_a,) bool, the parameters the animator fixed.  None known gives the model's most probable pose.
    logvar_weight  weight of the dy/2·log σ² term (0 drops it: a pure fit of the given values with the latent prior).
    n_starts       number of nearest training rows (on the known entries) to start from.
    """
    gp = model if isinstance(model, GPMap) else model.gp_y
    v, known = _check(gp, values_n, known)
    if not (np.isfinite(logvar_weight) and logvar_weight >= 0):
        raise ValueError(f"logvar_weight must be a finite number >= 0, got {logvar_weight!r}")
    a = float(logvar_weight) * 0.5 * gp.d
    with threadpool_limits(1):
        if not known.any():
            z = rest_latent(gp, a)
        else:
            dist = ((gp.D[:, known] - v[known]) ** 2).sum(axis=1)
            starts = gp.Z[np.argsort(dist, kind="stable")[: max(1, int(n_starts))]]
            k = starts.shape[0]
            Q = np.repeat(np.where(known, np.inf, 0.0)[None], k, 0)
            C = np.repeat(v[None], k, 0)
            Zs, Fs, _ = solve_frames(gp, starts, C, Q, a)
            z = Zs[int(np.argmin(Fs))]
        mu, s, _, _ = gp.mean_var(z[None])
        F = frame_objective(gp, z[None], v[None], np.where(known, np.inf, 0.0)[None], a, want=0)
    y = np.where(known, v, np.clip(mu[0], gp.D.min(axis=0), gp.D.max(axis=0)))  # free ones: inside the seen range
    return PoseCompletion(y=y, z=z, var=float(s[0]), energy=float(F[0]))
