"""Frames to label next: ``suggest_frames`` ranks pool frames by how much their labels would help (no I/O).

The criterion is the expected reduction of posterior variance of a linear map from the marker principal
components to the pose (greedy, transductive "V-optimal" design):

* Features: the marker PCA of every frame given (labelled + unlabelled + pool), the space the generative family's
  linear map lives in; the leading components that explain ``VARIANCE_KEPT`` of the motion (at most ``MAX_COMPONENTS``),
  whitened so every kept axis counts alike.  Hidden coordinates (NaN) take the column mean of the observed values.
* Model: pose = βᵀ z + ε with β ~ N(0, I/λ) per pose channel and unit noise; the posterior covariance of β is
  Σ = (λ I + Σ_labelled z zᵀ)⁻¹, the current labels counted as already chosen.
* Score of a candidate c: the total reduction of predictive variance over the target frames t (pool + unlabelled)
  when c is labelled, Σ_t (z_tᵀ Σ z_c)² / (1 + z_cᵀ Σ z_c) = z_cᵀ Σ G Σ z_c / (1 + z_cᵀ Σ z_c) with G = Σ_t z_t z_tᵀ.
  It favours frames that are both uncertain (far from the labelled ones) and representative of many frames
  (diversity follows: once c is labelled, Σ shrinks around it, so its neighbours score low).
* Greedy: the best candidate is chosen, Σ updated (Sherman–Morrison), repeated ``n`` times: the ranks are nested
  (the first k of ``suggest_frames(..., n)`` are ``suggest_frames(..., k)``).

Exact ties are broken by a random permutation drawn from ``random_state``, so the result is deterministic for a
given random_state.  Y_labeled / Y_unlabeled are validated against X but do not change the ranking: the model's own
per-frame uncertainty (``Retargeter().predict_std``) is the same for every frame (measured on the real-data protocol:
its spread over the pool's frames is 0), because the generative family's pose posterior given a frame is
linear-Gaussian with a frame-independent covariance; what labels change is the map's uncertainty, which depends only
on where the labelled frames lie.  Measured on the accuracy protocol (benchmarks/suggest.py) against random labels
and a greedy D-optimal design (``criterion="dopt"``: each frame's own variance, no representativeness).
"""

from __future__ import annotations

import numpy as np

from .validation import check_matrix, check_positive_int, check_random_state

__all__ = ["suggest_frames", "suggestion_scores", "VARIANCE_KEPT", "MAX_COMPONENTS", "PRIOR_PRECISION"]

#: fraction of the marker variance the kept principal components explain
VARIANCE_KEPT = 0.99
#: at most this many principal components are used as features
MAX_COMPONENTS = 40
#: λ: prior precision of the map's coefficients per whitened component (relative to unit noise)
PRIOR_PRECISION = 1.0
#: share of the unlabelled frames in the target frames' second moment (the rest: the pool's)
UNLABELED_WEIGHT = 0.5


def _frames(X, name: str, n_cols: int | None = None, min_rows: int = 1) -> np.ndarray:
    """Frames (rows) × marker coordinates (columns), NaN allowed (hidden); ±inf and all-NaN rows refused."""
    try:
        X = check_matrix(X, name, finite=False, min_rows=min_rows, n_cols=n_cols)
    except ValueError as exc:
        raise ValueError(str(exc)) from None
    if np.isinf(X).any():
        t, c = (int(i) for i in np.argwhere(np.isinf(X))[0])
        raise ValueError(f"{name} contains inf (frame {t}, column {c}); hidden coordinates must be NaN")
    empty = np.isnan(X).all(axis=1)
    if empty.any():
        raise ValueError(f"{name}: frame {int(np.flatnonzero(empty)[0])} has no observed coordinate (all NaN)")
    return X


def _poses(Y, name: str, n_rows: int, x_name: str, n_cols: int | None) -> np.ndarray:
    Y = check_matrix(Y, name, min_rows=0, n_cols=n_cols)
    if Y.shape[0] != n_rows:
        raise ValueError(f"{name} must have one row per frame of {x_name} ({n_rows}), got {Y.shape[0]}")
    return Y


def _validate(X_pool, n, X_labeled, Y_labeled, X_unlabeled, Y_unlabeled):
    Xp = _frames(X_pool, "X_pool")
    n = check_positive_int(n, "n")
    if n > Xp.shape[0]:
        raise ValueError(f"n ({n}) is larger than the pool (X_pool has {Xp.shape[0]} frames)")
    dx = Xp.shape[1]
    Xl = None if X_labeled is None else _frames(X_labeled, "X_labeled", dx, min_rows=0)
    Xu = None if X_unlabeled is None else _frames(X_unlabeled, "X_unlabeled", dx, min_rows=0)
    d = None
    if Y_labeled is not None:
        if Xl is None:
            raise ValueError("Y_labeled given without X_labeled")
        d = _poses(Y_labeled, "Y_labeled", Xl.shape[0], "X_labeled", None).shape[1]
    if Y_unlabeled is not None:
        Yu = check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=d)
        d = Yu.shape[1]
    return Xp, n, Xl, Xu


def _features(Xp: np.ndarray, Xl: np.ndarray | None, Xu: np.ndarray | None, *, variance_kept: float,
              max_components: int, whiten: bool):
    """Whitened PCA coordinates of (pool (n_p, r), labelled (l, r), targets (n_t, r)) from every frame given."""
    parts = [Xp] + [A for A in (Xl, Xu) if A is not None and A.shape[0]]
    X_all = np.vstack(parts)
    mean = np.nanmean(X_all, axis=0)
    mean = np.where(np.isnan(mean), 0.0, mean)  # a coordinate never observed: constant 0

    def fill(A):
        return np.where(np.isnan(A), mean, A) - mean

    D = fill(X_all)
    _, sv, Vt = np.linalg.svd(D, full_matrices=False)
    var = sv**2 / max(1, D.shape[0])
    if var.size == 0 or var[0] <= 0:
        raise ValueError("X_pool: the frames do not move (zero variance); nothing to choose between")
    frac = np.cumsum(var) / var.sum()
    r = int(min(max_components, np.searchsorted(frac, variance_kept) + 1, np.count_nonzero(var > 1e-12 * var[0])))
    scale = 1.0 / np.sqrt(var[:r]) if whiten else 1.0 / np.sqrt(var[0])
    V = Vt[:r].T * scale
    Zp = fill(Xp) @ V
    Zl = fill(Xl) @ V if Xl is not None and Xl.shape[0] else np.zeros((0, r))
    Zu = fill(Xu) @ V if Xu is not None and Xu.shape[0] else np.zeros((0, r))
    return Zp, Zl, Zu


def target_moments(Zp: np.ndarray, Zu: np.ndarray, unlabeled_weight: float) -> np.ndarray:
    """G (r, r): the second moment of the target frames, pool and unlabelled frames mixed
    (1 − w) · mean_pool z zᵀ + w · mean_unlabelled z zᵀ (w = 0 without unlabelled frames)."""
    Gp = Zp.T @ Zp / Zp.shape[0]
    if Zu.shape[0] == 0 or unlabeled_weight <= 0:
        return Gp
    return (1.0 - unlabeled_weight) * Gp + unlabeled_weight * (Zu.T @ Zu / Zu.shape[0])


def suggestion_scores(Zp: np.ndarray, Zl: np.ndarray, G: np.ndarray, n: int, *, prior_precision: float,
                      order: np.ndarray, criterion: str = "variance") -> tuple[np.ndarray, np.ndarray]:
    """Greedy design on features: candidates Zp (n_p, r), labelled Zl (l, r), target second moment G (r, r) -> (chosen
    indices into Zp (n,), their scores (n,) at the step they were chosen).  criterion "variance": the reduction of
    the targets' total predictive variance (module doc; scores per target frame); "dopt": the candidate's own
    predictive variance z_cᵀ Σ z_c (greedy D-optimal).  ``order`` (n_p,) a permutation breaking ties."""
    r = Zp.shape[1]
    A = prior_precision * np.eye(r) + Zl.T @ Zl
    S = np.linalg.inv(A)
    S = 0.5 * (S + S.T)
    Zo = Zp[order]
    available = np.ones(Zo.shape[0], dtype=bool)
    chosen, scores = [], []
    for _ in range(n):
        SZ = Zo @ S  # (n_p, r)
        own = np.einsum("ij,ij->i", SZ, Zo)
        if criterion == "dopt":
            score = own
        else:
            score = np.einsum("ij,ij->i", SZ @ G, SZ) / (1.0 + own)
        score = np.where(available, score, -np.inf)
        best = int(np.argmax(score))  # first maximum in the permuted order: ties broken by random_state
        chosen.append(int(order[best]))
        scores.append(float(score[best]))
        available[best] = False
        s = SZ[best]
        S = S - np.outer(s, s) / (1.0 + own[best])
        S = 0.5 * (S + S.T)
    return np.asarray(chosen, dtype=np.intp), np.asarray(scores)


def suggest_frames(X_pool, n, X_labeled=None, Y_labeled=None, X_unlabeled=None, Y_unlabeled=None, random_state=0,
                   *, return_scores: bool = False, criterion: str = "variance", whiten: bool = True,
                   prior_precision: float = PRIOR_PRECISION, variance_kept: float = VARIANCE_KEPT,
                   max_components: int = MAX_COMPONENTS, unlabeled_weight: float = UNLABELED_WEIGHT):
    """Rank the frames of ``X_pool`` whose labels would help the retargeting most.

    X_pool (n_p, dx): candidate frames (rows) × marker coordinates (columns), NaN where a marker is hidden.
    n: how many to return (1 ≤ n ≤ n_p).  X_labeled (l, dx) / Y_labeled (l, d): the frames already labelled
    (counted as chosen; not part of the pool); X_unlabeled (u, dx) / Y_unlabeled (v, d): the unlabelled data the
    model will also see (their frames join the PCA and the target frames whose uncertainty is reduced).
    random_state: None / int / Generator, breaks ties (a fixed value gives the same ranking).
    Returns n distinct indices into X_pool (np.intp), best first; with ``return_scores`` also their scores (the
    expected reduction of the mean predictive variance per target frame, in whitened units, when chosen).
    The keyword-only options select the criterion and features (defaults measured best; see the module doc).
    Bad input -> ValueError naming the argument.
    """
    Xp, n, Xl, Xu = _validate(X_pool, n, X_labeled, Y_labeled, X_unlabeled, Y_unlabeled)
    if criterion not in ("variance", "dopt"):
        raise ValueError(f"criterion must be 'variance' or 'dopt', got {criterion!r}")
    if not (np.isfinite(prior_precision) and prior_precision > 0):
        raise ValueError(f"prior_precision must be > 0, got {prior_precision!r}")
    if not (0.0 < variance_kept <= 1.0):
        raise ValueError(f"variance_kept must be in (0, 1], got {variance_kept!r}")
    if not (0.0 <= unlabeled_weight <= 1.0):
        raise ValueError(f"unlabeled_weight must be in [0, 1], got {unlabeled_weight!r}")
    max_components = check_positive_int(max_components, "max_components")
    rng = check_random_state(random_state)
    Zp, Zl, Zu = _features(Xp, Xl, Xu, variance_kept=variance_kept, max_components=max_components, whiten=whiten)
    order = rng.permutation(Zp.shape[0])
    G = target_moments(Zp, Zu, unlabeled_weight)
    idx, scores = suggestion_scores(Zp, Zl, G, n, prior_precision=prior_precision, order=order,
                                    criterion=criterion)
    return (idx, scores) if return_scores else idx
