"""Step 5 of the generative family: source mapping — the bounded MAP pose of every frame of a shot.

Each frame is the pose argmin ‖x_o − W_o yₙ − b_o‖²/(2σ²) + (yₙ − m)ᵀC⁻¹(yₙ − m)/2 inside the seen range, over the
observed marker coordinates o only (``solve_frames``; frames sharing an observation pattern share one Hessian and
one batched box QP, :mod:`usdretarget.model.box_qp`); an optional temporal term ‖yₙ,t − yₙ,t−1‖² / (2 (σ_t Δt)²)
solves a whole shot jointly (``smooth_frames``).

Conventions: rows are frames; markers X[t, 3m + c] in scene units; Yn (T, d) are standardised active target
channels (the family's latent); times are seconds.

Modes (the ``Retargeter``'s ``mode`` option):
  "online"       each frame its own bounded MAP; a hidden marker coordinate counts as its last observed value with
                 a variance growing with the time since it was seen (``hidden_marker_weights``): causal, it only
                 reads past frames.
  "independent"  each frame alone: hidden coordinates are dropped (the frames can be mapped in any order).
  "offline"      as "online", then the whole shot is solved jointly with the temporal term
                 ‖yₙ,t − yₙ,t−1‖² / (2 (σ_t Δt)²) (``smooth_frames``), σ_t = ``temporal_sigma`` in standardised
                 target units per second.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..box_qp import solve_box_qp
from ..estimator import MODES
from .fit import LinearMap
from .prior import PosePrior
from .target_map import reconstruct_markers

__all__ = [
    "GENERATIVE_MODES",
    "GenerativeSourceMap",
    "map_source",
    "solve_shot",
    "solve_frames",
    "smooth_frames",
    "hidden_marker_weights",
]

GENERATIVE_MODES = MODES  # the same three names as the shared GPLVM's, meaning the same for a user
SMOOTH_MAX_ITER = 500  # iteration cap of the offline smoother's L-BFGS-B


@dataclass
class GenerativeSourceMap:
    """Result of :func:`map_source`: Z (T, d) standardised poses (bounded MAP), X (T, dx) the model's markers
    W Z + b (scene units; observed ones denoised, hidden ones filled), weights (T, dx) the relative precision each
    marker coordinate had in the solve (1 observed, 0 unused, in between a hidden coordinate's pseudo-observation)."""

    Z: np.ndarray
    X: np.ndarray
    weights: np.ndarray


def _map_system(W_o: np.ndarray, r_o: np.ndarray, noise: float, prior: PosePrior):
    """Hessian (d, d) and linear terms (T, d) of the per-frame MAP objective given observed rows W_o (k, d) and
    observed residual targets r_o = x_o − b_o (T, k)."""
    H = W_o.T @ W_o / noise + prior.precision
    g = r_o @ W_o / noise + prior.precision @ prior.mean
    return 0.5 * (H + H.T), g


def _frame_groups(X, observed, weights, lmap: LinearMap, prior: PosePrior):
    """Yield (rows, H, g, H⁻¹ or None) of the per-frame MAP systems (H⁻¹ given for per-frame Hessians).  weights (T, dx) relative precisions of each coordinate
    (1 observed, 0 unobserved, in between a pseudo-observation) or None (then ``observed`` or everything)."""
    T = X.shape[0]
    if weights is None and observed is None:
        H, g = _map_system(lmap.W, X - lmap.b, lmap.noise, prior)
        yield np.arange(T), H, g, None
        return
    if weights is None:
        weights = observed.astype(np.float64)
    binary = np.all((weights == 0.0) | (weights == 1.0), axis=1)
    rows_b = np.flatnonzero(binary)
    if rows_b.size:
        seen = weights[rows_b] > 0
        packed = np.ascontiguousarray(np.packbits(seen, axis=1))  # one byte string per observation pattern
        _, first, inverse = np.unique(packed.view(np.dtype((np.void, packed.shape[1]))).ravel(), return_index=True,
                                      return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        for p, f in enumerate(first):
            rows = rows_b[inverse == p]
            cols = np.flatnonzero(seen[f])
            H, g = _map_system(lmap.W[cols], X[np.ix_(rows, cols)] - lmap.b[cols], lmap.noise, prior)
            yield rows, H, g, None
    rows_w = np.flatnonzero(~binary)
    if rows_w.size:
        H_all, _ = _map_system(lmap.W, X[:0] - lmap.b, lmap.noise, prior)
        A = np.linalg.inv(H_all)
        Pm = prior.precision @ prior.mean
        # group by the coordinates below full weight: only they change the Hessian (a few per hidden marker)
        for rows_p, cols in _patterns(weights[rows_w] < 1.0, rows_w):
            Wc = lmap.W[cols]
            G = Wc @ A  # (c, d)
            M = G @ Wc.T
            for start in range(0, rows_p.size, 256):
                rows = rows_p[start:start + 256]
                w = weights[rows]  # (k, dx)
                s_t = (1.0 - w[:, cols]) / lmap.noise  # (k, c) > 0
                H = H_all - (Wc.T[None] * s_t[:, None, :]) @ Wc
                g = (w / lmap.noise * (X[rows] - lmap.b)) @ lmap.W + Pm
                # H⁻¹ by Woodbury from H_all⁻¹: A + Gᵀ (diag(1/s) − M)⁻¹ G (only c × c systems)
                Kc = np.linalg.inv(np.eye(cols.size)[None] / s_t[:, :, None] - M[None])
                Hinv = A + (G.T[None] @ Kc) @ G
                yield rows, 0.5 * (H + np.swapaxes(H, 1, 2)), g, 0.5 * (Hinv + np.swapaxes(Hinv, 1, 2))


def _patterns(mask: np.ndarray, rows: np.ndarray):
    """Rows grouped by their boolean pattern: mask (k, dx) for ``rows`` (k,) -> [(rows of a pattern, its columns)]."""
    packed = np.ascontiguousarray(np.packbits(mask, axis=1))
    _, first, inverse = np.unique(packed.view(np.dtype((np.void, packed.shape[1]))).ravel(), return_index=True,
                                  return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    return [(rows[inverse == p], np.flatnonzero(mask[f])) for p, f in enumerate(first)]


def solve_frames(X: np.ndarray, observed: np.ndarray | None, lmap: LinearMap, prior: PosePrior, lo, hi, *,
                 weights: np.ndarray | None = None, progress=None, Y0: np.ndarray | None = None) -> np.ndarray:
    """Bounded MAP pose of every frame: X (T, dx) scene units, observed (T, dx) bool or None (all) -> Yn (T, d).

    Unobserved coordinates are never read (their rows of the map are dropped).  ``weights`` (T, dx), when given,
    replaces ``observed``: the precision of each coordinate relative to 1/σ² (0 = unobserved).  Frames sharing an
    observation pattern share one Hessian; a frame with nothing observed gets the prior's bounded mode.
    progress: optional ``progress(done, T)`` after each group of frames solved (observes only).  Y0 (T, d):
    optional guess of the poses (e.g. another averaged map's), only to start the box QP's active sets.
    """
    out = np.empty((X.shape[0], lmap.W.shape[1]))
    done = 0
    for rows, H, g, Hinv in _frame_groups(X, observed, weights, lmap, prior):
        out[rows] = solve_box_qp(H, g, lo, hi, y0=None if Y0 is None else Y0[rows], Hinv=Hinv)
        done += rows.size
        if progress is not None:
            progress(done, X.shape[0])
    return out


def _frame_terms(X, observed, lmap, prior, weights=None):
    """Per-frame (H_t, g_t) stacks for the joint (smoothed) objective."""
    T, d = X.shape[0], lmap.W.shape[1]
    Hs = np.empty((T, d, d))
    gs = np.empty((T, d))
    for rows, H, g, _ in _frame_groups(X, observed, weights, lmap, prior):
        Hs[rows] = H
        gs[rows] = g
    return Hs, gs


def hidden_marker_weights(X: np.ndarray, observed: np.ndarray, times_s: np.ndarray, noise: float,
                          marker_var: np.ndarray):
    """Pseudo-observations for hidden marker coordinates: the last observed value, trusted less the longer ago it
    was seen (a random walk): variance σ² + min(q_j · gap_s, v_j), q_j the mean squared velocity of coordinate j
    over the observed consecutive frames (scene units² per second), v_j its variance over the training frames.

    X (T, dx) with hidden entries arbitrary (never read), observed (T, dx) bool, times_s (T,) increasing.
    Returns (X_filled (T, dx), weights (T, dx) relative precisions: 1 observed, 0 never seen before, else < 1).
    """
    return _walk_weights(_walk(X, observed, times_s, marker_var), observed, noise)


def _walk(X, observed, times_s, marker_var):
    """The noise-free part of ``hidden_marker_weights``: (X_filled, seen (T, dx) bool, drift (T, dx) the variance
    min(q_j · gap_s, v_j) of each pseudo-observation), shared by every averaged map."""
    T = X.shape[0]
    idx = np.where(observed, np.arange(T)[:, None], -1)
    np.maximum.accumulate(idx, axis=0, out=idx)
    seen = idx >= 0
    last = np.where(seen, idx, 0)
    X_filled = np.where(observed, X, np.take_along_axis(np.where(observed, X, 0.0), last, axis=0))
    dt = np.diff(times_s)
    both = observed[1:] & observed[:-1]
    inc = np.where(both, (np.diff(np.where(observed, X, 0.0), axis=0) ** 2) / dt[:, None], 0.0)
    q = inc.sum(axis=0) / np.maximum(both.sum(axis=0), 1)
    gap = times_s[:, None] - times_s[last]
    return X_filled, seen, np.minimum(q[None, :] * gap, marker_var[None, :])


def _walk_weights(walk, observed, noise):
    X_filled, seen, drift = walk
    var = noise + drift
    return X_filled, np.where(observed, 1.0, np.where(seen, noise / var, 0.0))


def smooth_frames(X, observed, lmap: LinearMap, prior: PosePrior, lo, hi, *, times_s: np.ndarray,
                  temporal_sigma: float, Y0: np.ndarray | None = None, max_iter: int = SMOOTH_MAX_ITER,
                  weights: np.ndarray | None = None, progress=None) -> np.ndarray:
    """Whole-shot bounded MAP with the temporal term Σ_t ‖y_t − y_{t−1}‖² / (2 (σ_t Δt_t)²).

    temporal_sigma: σ_t, standardised target units per second.  times_s (T,) increasing seconds.  Solved with
    L-BFGS-B (exact gradient, bounds native) from Y0 (default: the per-frame solution).  progress: optional
    ``progress(iteration, max_iter)`` after each L-BFGS iteration, then ``(max_iter, max_iter)`` (observes only).
    """
    T, d = X.shape[0], lmap.W.shape[1]
    if Y0 is None:
        Y0 = solve_frames(X, observed, lmap, prior, lo, hi, weights=weights)
    if T < 2:
        return Y0
    dt = np.diff(times_s)
    if np.any(dt <= 0):
        raise ValueError("times must be strictly increasing")
    wts = 1.0 / (temporal_sigma * dt) ** 2  # (T-1,)
    Hs, gs = _frame_terms(X, observed, lmap, prior, weights)

    def fun(v):
        Y = v.reshape(T, d)
        HY = np.einsum("tij,tj->ti", Hs, Y)
        D = np.diff(Y, axis=0)
        f = 0.5 * np.sum(Y * HY) - np.sum(gs * Y) + 0.5 * np.sum(wts[:, None] * D**2)
        G = HY - gs
        WD = wts[:, None] * D
        G[1:] += WD
        G[:-1] -= WD
        return f, G.ravel()

    bounds = np.column_stack([np.tile(lo, T), np.tile(hi, T)])
    iterations = [0]

    def step(_xk):
        iterations[0] += 1
        progress(min(iterations[0], max_iter), max_iter)

    res = minimize(fun, np.clip(Y0, lo, hi).ravel(), jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": max_iter, "ftol": 1e-13, "gtol": 1e-9},
                   callback=None if progress is None else step)
    if progress is not None:
        progress(max_iter, max_iter)
    return res.x.reshape(T, d)


def _ensemble_progress(progress, k: int, K: int):
    """Map k of K's ``progress(done, T)`` as a share of the whole shot's (increasing, ends at (T, T))."""
    if progress is None:
        return None
    last = [-1]

    def report(done, total):
        v = (k * total + done) // K
        if v > last[0] or (k == K - 1 and done == total):
            last[0] = v
            progress(v, total)

    return report


def solve_shot(gen, X: np.ndarray, observed: np.ndarray, times_s: np.ndarray, *, walk: bool = True,
               temporal_sigma: float | None = None, progress=None) -> GenerativeSourceMap:
    """The bounded MAP poses of a shot on a fitted model ``gen`` (``GenerativeRetargeter``), averaged over its maps
    (``gen.map_.maps`` with ``gen.map_.weights``: each map's own solve, then the weighted mean pose).  X (T, dx)
    scene units (values where ~observed never read), observed (T, dx) bool, times_s (T,) increasing seconds.
    walk: hidden coordinates as pseudo-observations (``hidden_marker_weights``, with each map's noise), else
    dropped; temporal_sigma: None (frames alone) or σ_t of the whole-shot smoothing (``smooth_frames``, per map).
    progress: optional ``progress(done, total)`` (observes only): frames solved (total T) or, when smoothing, the
    smoother's L-BFGS iterations (total its iteration cap), over all maps; the last call is (total, total).
    The returned weights are those of the best map (the first)."""
    observed = np.asarray(observed, dtype=bool)
    X0 = np.where(observed, X, 0.0)
    obs = None if observed.all() else observed
    lo, hi = gen.lower_, gen.upper_
    smooth = temporal_sigma is not None and X0.shape[0] > 1
    ens = gen.map_
    Z, first_weights, Zk = 0.0, None, None
    walking = obs is not None and walk and X0.shape[0] > 1
    state = _walk(X0, obs, times_s, gen.marker_var_) if walking else None  # shared by every map
    for k, (lmap, wk) in enumerate(zip(ens.maps, ens.weights)):
        Xf, weights = X0, None
        if walking:
            Xf, weights = _walk_weights(state, obs, lmap.noise)
        bar = _ensemble_progress(progress, k, len(ens.maps))
        Zk = solve_frames(Xf, obs, lmap, gen.prior_, lo, hi, weights=weights, progress=None if smooth else bar,
                          Y0=Zk)  # the previous map's poses start the active sets
        if smooth:
            Zk = smooth_frames(Xf, obs, lmap, gen.prior_, lo, hi, times_s=times_s,
                               temporal_sigma=float(temporal_sigma), Y0=Zk, weights=weights, progress=bar)
        Z = Z + wk * Zk
        if k == 0:
            first_weights = weights
    if first_weights is None:
        first_weights = observed.astype(np.float64)
    return GenerativeSourceMap(Z=Z, X=reconstruct_markers(gen, Z), weights=first_weights)


def map_source(gen, X: np.ndarray, observed: np.ndarray, *, times_s: np.ndarray, mode: str = "online",
               temporal_sigma: float = 30.0, progress=None) -> GenerativeSourceMap:
    """Bounded MAP poses of a shot.  X (T, dx) scene units (values where ~observed are never read), observed
    (T, dx) bool, times_s (T,) strictly increasing seconds, mode in GENERATIVE_MODES (see the module doc),
    temporal_sigma σ_t (standardised target units per second, "offline" only; inf = no temporal term).
    progress: optional ``progress(done, total)``, increasing, ending at (total, total) (see ``solve_shot``)."""
    if mode not in GENERATIVE_MODES:
        raise ValueError(f"mode must be one of {GENERATIVE_MODES}, got {mode!r}")
    smooth = None
    if mode == "offline" and np.isfinite(temporal_sigma):
        if not temporal_sigma > 0:
            raise ValueError(f"temporal_sigma must be > 0, got {temporal_sigma!r}")
        smooth = float(temporal_sigma)
    return solve_shot(_fitted(gen), X, observed, times_s, walk=mode != "independent", temporal_sigma=smooth,
                      progress=progress)


def _fitted(gen):
    if not hasattr(gen, "map_") or not hasattr(gen, "prior_"):
        raise ValueError("gen must be a fitted GenerativeRetargeter")
    return gen
