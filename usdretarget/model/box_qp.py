"""Batched box-constrained quadratic programmes (the per-frame MAP solve of the generative model).

Each problem k is   minimise  1/2 yᵀ H_k y − g_kᵀ y   subject to  lo ≤ y ≤ hi
with H_k (d, d) symmetric positive definite.  Problems are rows: ``H`` is (d, d) shared by every row or (K, d, d)
one per row, ``g`` is (K, d), ``lo``/``hi`` are (d,) (shared) with −inf/+inf meaning unbounded.

The solver is the primal-dual active-set method (Hintermüller, Ito & Kunisch 2003), vectorised over problems: guess
the active sets, solve the equality-constrained system on the free variables of every problem at once, update the
sets from the multipliers, stop when no set changes.  It usually ends in a handful of iterations.  Rows that have not
converged after ``max_iter`` are solved one by one with ``scipy.optimize.lsq_linear`` (bounded-variable least
squares on the Cholesky factor), so the result always satisfies the KKT conditions to ``tol``.
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.linalg import cholesky, solve_triangular
from scipy.optimize import lsq_linear

__all__ = ["solve_box_qp", "kkt_residual"]

log = logging.getLogger("usdretarget.model.box_qp")


def _as_stack(H: np.ndarray, n: int) -> np.ndarray:
    H = np.asarray(H, dtype=np.float64)
    if H.ndim == 2:
        return np.broadcast_to(H, (n,) + H.shape)
    if H.ndim != 3 or H.shape[0] != n:
        raise ValueError(f"H must be (d, d) or ({n}, d, d), got shape {H.shape}")
    return H


def kkt_residual(H, g, y, lo, hi) -> np.ndarray:
    """Per-problem KKT violation (K,): max over variables of the projected-gradient norm |y − clip(y − ∇, lo, hi)|.

    Zero exactly at the optimum of the box QP (∇ = H y − g); used by the solver's convergence test and by tests.
    """
    y = np.asarray(y, dtype=np.float64)
    Hs = _as_stack(H, y.shape[0])
    if Hs.shape[0] and Hs.strides[0] == 0:  # shared H: one product
        grad = y @ Hs[0].T - g
    else:
        grad = np.einsum("kij,kj->ki", Hs, y) - g
    proj = np.clip(y - grad, lo, hi)
    return np.max(np.abs(y - proj), axis=1) if y.shape[1] else np.zeros(y.shape[0])


def _fallback(H, g, lo, hi):
    """One problem exactly: min ‖R y − R⁻ᵀ g‖² over the box (R the upper Cholesky factor of H)."""
    R = cholesky(H, lower=False)
    c = solve_triangular(R, g, trans="T", lower=False)
    res = lsq_linear(R, c, bounds=(lo, hi), method="bvls", tol=1e-12)
    return res.x


def solve_box_qp(H, g, lo=None, hi=None, *, max_iter: int = 30, tol: float = 1e-9, chunk: int = 2048,
                 y0: np.ndarray | None = None, Hinv: np.ndarray | None = None) -> np.ndarray:
    """Minimise 1/2 yᵀ H_k y − g_kᵀ y inside [lo, hi] for every row k of ``g`` (K, d); returns Y (K, d).

    H: (d, d) or (K, d, d) symmetric positive definite.  lo, hi: (d,) or None (unbounded); lo ≤ hi required.
    ``tol`` is the KKT tolerance relative to max(1, |y|∞); rows failing it after ``max_iter`` active-set iterations
    are re-solved exactly one by one (logged at debug level).  ``chunk`` bounds the memory of the batched solves.
    y0 (K, d): optional guess (e.g. a similar problem's solution): its bounds at lo / hi are the first active sets
    instead of the unconstrained optimum's (fewer iterations; the same optimum).  Hinv: optional H⁻¹ of the same
    shape as H when the caller has it cheaper (e.g. by a low-rank update); else it is computed.
    """
    g = np.atleast_2d(np.asarray(g, dtype=np.float64))
    K, d = g.shape
    lo = np.full(d, -np.inf) if lo is None else np.broadcast_to(np.asarray(lo, dtype=np.float64), (d,))
    hi = np.full(d, np.inf) if hi is None else np.broadcast_to(np.asarray(hi, dtype=np.float64), (d,))
    if np.any(lo > hi):
        raise ValueError("lo must be <= hi in every coordinate")
    Hs_all = _as_stack(H, K)
    if Hs_all.shape[1:] != (d, d):
        raise ValueError(f"H must be ({d}, {d}) per problem, got {Hs_all.shape[1:]}")
    Hinv_all = None if Hinv is None else _as_stack(Hinv, K)
    out = np.empty((K, d))
    for start in range(0, K, chunk):
        sl = slice(start, min(K, start + chunk))
        out[sl] = _solve_chunk(Hs_all[sl], g[sl], lo, hi, max_iter, tol,
                               None if y0 is None else np.asarray(y0, dtype=np.float64)[sl],
                               None if Hinv_all is None else Hinv_all[sl])
    return out


def _inverse_stack(Hs):
    """H⁻¹ of every problem (K, d, d): one inverse when H is shared (a broadcast stack), else batched."""
    if Hs.shape[0] and Hs.strides[0] == 0:
        return np.broadcast_to(np.linalg.inv(Hs[0]), Hs.shape)
    return np.linalg.inv(Hs)


def _solve_active(Hinv, y_u, y_fixed, act):
    """The equality-constrained optimum with the active variables fixed, through H⁻¹: y = y_u + H⁻¹[:, A] μ_A with
    H⁻¹[A, A] μ_A = y_A − y_u,A (μ = H y − g, zero on the free variables).  Only the |A| × |A| systems are solved
    (padded to the largest |A| of the batch with identity rows).  Returns (y, μ) (K, d) each."""
    K, d = y_u.shape
    m = int(act.sum(axis=1).max()) if K else 0
    if m == 0:
        return y_u.copy(), np.zeros_like(y_u)
    order = np.argsort(~act, axis=1, kind="stable")[:, :m]  # the active indices first, padded by free ones
    valid = np.take_along_axis(act, order, axis=1)  # (K, m)
    if Hinv.strides[0] == 0:  # shared H⁻¹ (symmetric): gather its rows
        Hr = Hinv[0][order]
    else:
        Hr = Hinv[np.arange(K)[:, None], order]  # (K, m, d) rows H⁻¹[A, :]
    S = np.take_along_axis(Hr, order[:, None, :], axis=2)  # (K, m, m) = H⁻¹[A, A]
    S = np.where(valid[:, :, None] & valid[:, None, :], S, 0.0)
    idx = np.arange(m)
    S[:, idx, idx] += ~valid
    rhs = np.where(valid, np.take_along_axis(y_fixed - y_u, order, axis=1), 0.0)
    mu = np.linalg.solve(S, rhs[:, :, None])[:, :, 0]
    y = y_u + np.einsum("kmd,km->kd", Hr, mu)
    lam = np.zeros_like(y_u)
    np.put_along_axis(lam, order, np.where(valid, mu, 0.0), axis=1)
    return y, lam


def _solve_chunk(Hs, g, lo, hi, max_iter, tol, y0=None, Hinv=None):
    K, d = g.shape
    if d == 0:
        return np.zeros((K, 0))
    shared = Hs.strides[0] == 0
    c = float(np.mean(np.abs(np.diagonal(Hs[:1] if shared else Hs, axis1=1, axis2=2)))) or 1.0
    if Hinv is None:
        Hinv = _inverse_stack(Hs)
    if Hinv.strides[0] == 0:  # the unconstrained optimum of every problem
        y_u = g @ Hinv[0]
    else:
        y_u = np.einsum("kij,kj->ki", Hinv, g)
    if y0 is None:
        # Start from the unconstrained optimum; its violated bounds are the first active-set guess.
        y = y_u.copy()
        at_lo = y < lo
        at_hi = y > hi
    else:  # the guess's bounds
        y = np.array(y0, dtype=np.float64)
        at_lo = y <= lo
        at_hi = (y >= hi) & ~at_lo
    lam = np.zeros_like(y)  # lam = H y − g (gradient); ≥ 0 at an active lower bound, ≤ 0 at an active upper bound
    done = np.zeros(K, dtype=bool)
    for _ in range(max_iter):
        y_fixed = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
        act = at_lo | at_hi
        todo = np.flatnonzero(~done)
        if todo.size == K:
            y, lam = _solve_active(Hinv, y_u, y_fixed, act)
        else:
            Hi = np.broadcast_to(Hinv[0], (todo.size, d, d)) if shared else Hinv[todo]
            y[todo], lam[todo] = _solve_active(Hi, y_u[todo], y_fixed[todo], act[todo])
        new_lo = (lam - c * (y - lo)) > 0  # lower multiplier lam ≥ 0
        new_hi = (-lam - c * (hi - y)) > 0  # upper multiplier −lam ≥ 0
        new_lo &= np.isfinite(lo)
        new_hi &= np.isfinite(hi)
        unchanged = np.all((new_lo == at_lo) & (new_hi == at_hi), axis=1)
        at_lo, at_hi = new_lo, new_hi
        done |= unchanged
        if done.all():
            break
    y = np.clip(y, lo, hi)
    scale = np.maximum(1.0, np.max(np.abs(y), axis=1))
    bad = np.flatnonzero(kkt_residual(Hs, g, y, lo, hi) > tol * scale)
    if bad.size:
        log.debug("box QP: %d of %d problem(s) re-solved exactly", bad.size, K)
        for k in bad:
            y[k] = _fallback(Hs[k], g[k], lo, hi)
    return y
