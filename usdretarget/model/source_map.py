"""Source mapping: motion-capture frames -> latent points and cleaned markers (ALGORITHM.md "Source mapping" [P]).

For frame k with observation x̃_k (normalised units) and observed mask o_k the energy is

    E_k = dx/2·log σ²(z) + ‖x − μ(z)‖²/(2σ²(z)) + Σ_d o_d (x_d − x̃_d)²/(2σc_d²) + temporal + ‖z‖²/2

with μ, σ² the X-GP posterior (:class:`~usdretarget.model.gp.GPMap`).  The temporal term links consecutive
frames: w_k·‖x_k − x_{k−1}‖²/2 with w_k = 1/(σt·Δt_k)², σt in normalised units per second and Δt_k the frame
interval in seconds (so σt·Δt is the standard deviation of one frame's displacement) [C].  Across a gap
(Δt > 1.5 × the median interval) the link is dropped.

Modes:
  "online"       causal filter [P]: frame k uses x*_{k−1}; x has a closed form given z (a precision-weighted mean
                 of μ, x̃ and x*_{k−1}), so each frame is a small problem in z alone.
  "offline"      whole-shot smoother [C]: the temporal term on both sides; one joint L-BFGS over all T latents with
                 x profiled out exactly (per coordinate a tridiagonal SPD system, LAPACK ``dptsv``).
  "independent"  every frame alone (no temporal term); vectorised over the shot.
All modes start from the latent of the training frame nearest to x̃ over observed coordinates, warm-started on the
mean-only term Σ_d o_d (x̃_d − μ_d(z))² (a plain quasi-Newton step from there can leave the basin), then polish the
full objective.  Per-frame problems are solved with damped Fisher-scoring (Gauss-Newton) steps with analytic
gradients and a backtracking line search, batched over frames where the frames are independent.

A frame with nothing observed is carried by the temporal term (and by the model's most probable pose where no
temporal link exists); a shot with nothing observed is a ValueError.  Masked values are never read.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from ._validation import check_array, check_mask
from .gp import GPMap

__all__ = ["map_source", "SourceMapResult", "MODES", "frame_links", "frame_objective", "offline_energy"]

log = logging.getLogger("usdretarget.model.source_map")

MODES = ("online", "offline", "independent")
GAP_FACTOR = 1.5  # an interval longer than GAP_FACTOR x the median interval is a gap [C]


@dataclass
class SourceMapResult:
    """Result of :func:`map_source`.

    Z       (T, dz) latent points.
    X       (T, dx_a) cleaned markers in normalised units (noise corrected, missing coordinates filled).
    var     (T,) X-GP predictive variance σ²(z) at the latents (normalised units²): the mapping's confidence.
    energy  final value of the objective (sum over frames; offline: the joint energy).
    n_iter  optimiser iterations (summed over frames for online).
    mode    the mode used.
    """

    Z: np.ndarray
    X: np.ndarray
    var: np.ndarray
    energy: float
    n_iter: int
    mode: str


# ----------------------------------------------------------------------------------------------------------------
# input handling
# ----------------------------------------------------------------------------------------------------------------
def frame_links(T: int, times_s=None, *, frame_rate: float = 30.0) -> np.ndarray:
    """Temporal link weights u (T−1,) between frames k and k+1: 1/Δt² (Δt in seconds), 0 across gaps.

    The link precision of a coordinate with smoothness σt (normalised units per second) is u/σt², i.e. the
    standard deviation of one frame's displacement is σt·Δt.
    times_s   (T,) strictly increasing times in seconds, or None for consecutive frames at ``frame_rate``.
    A gap is an interval longer than GAP_FACTOR (1.5) times the median interval.
    """
    if times_s is None:
        if not (np.isfinite(frame_rate) and frame_rate > 0):
            raise ValueError(f"frame_rate must be a positive number, got {frame_rate!r}")
        dt = np.full(max(T - 1, 0), 1.0 / float(frame_rate))
    else:
        times_s = check_array(times_s, "times_s", ndim=1)
        if times_s.shape[0] != T:
            raise ValueError(f"times_s must have one entry per frame ({T}), got {times_s.shape[0]}")
        dt = np.diff(times_s)
        if np.any(dt <= 0):
            k = int(np.argmax(dt <= 0))
            raise ValueError(f"times_s must be strictly increasing (frame {k + 1} at {times_s[k + 1]} s)")
    if T < 2:
        return np.zeros(0)
    u = 1.0 / dt**2
    gaps = dt > GAP_FACTOR * np.median(dt)
    u[gaps] = 0.0
    if gaps.any():
        log.info("%d gap(s) in the frame times: temporal smoothing restarts after each", int(gaps.sum()))
    return u


def _temporal_precision(sigma_t, d: int) -> np.ndarray:
    """1/σt² per coordinate (d,); sigma_t None or inf gives 0 (no temporal term)."""
    if sigma_t is None:
        return np.zeros(d)
    st = np.asarray(sigma_t, dtype=np.float64)
    if st.ndim == 0:
        st = np.full(d, float(st))
    if st.shape != (d,):
        raise ValueError(f"sigma_t must be a scalar or have {d} entries, got shape {st.shape}")
    if np.any(np.isnan(st)) or np.any(st <= 0):
        raise ValueError("sigma_t must be > 0 (None or inf: no temporal term)")
    return 1.0 / st**2


def _prepare(model_gp: GPMap, Xn, observed, sigma_c):
    """Validated (X̃ with zeros where unobserved, O bool, P = O/σc² precisions)."""
    d = model_gp.d
    Xn = check_array(Xn, "Xn", ndim=2, finite=False)
    if Xn.shape[1] != d:
        raise ValueError(f"Xn must have {d} column(s) (the model's active source columns), got shape {Xn.shape}")
    if Xn.shape[0] == 0:
        raise ValueError("Xn has no frames")
    if observed is None:
        O = ~np.isnan(Xn)
    else:
        O = check_mask(observed, "observed", Xn.shape)
    Xo = np.where(O, Xn, 0.0)  # masked values never reach the arithmetic
    bad = O & ~np.isfinite(Xo)
    if bad.any():
        t, c = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"Xn contains {int(bad.sum())} non-finite value(s) where observed is True (first at frame {t}, column {c})"
        )
    if not O.any():
        raise ValueError("observed: nothing is observed in the shot (every value of Xn is masked)")
    sc = np.asarray(sigma_c, dtype=np.float64)
    if sc.ndim == 0:
        sc = np.full(d, float(sc))
    if sc.shape != (d,):
        raise ValueError(f"sigma_c must be a scalar or have {d} entries, got shape {sc.shape}")
    if not np.all(sc > 0) or not np.all(np.isfinite(sc)):
        raise ValueError("sigma_c must be finite and > 0")
    P = O / sc**2
    return Xo, O, P


# ----------------------------------------------------------------------------------------------------------------
# the per-frame objective (profiled over x) and its batched Fisher-scoring solver
# ----------------------------------------------------------------------------------------------------------------
def frame_objective(gp: GPMap, Z, C, Q, a, *, want: int = 1, use_var: bool = True):
    """Per-frame objective in z with x profiled out, batched over frames.

        F(z) = a·log σ²(z) + Σ_d q_d (μ_d(z) − c_d)² / (2(1 + σ²(z) q_d)) + ‖z‖²/2

    which is min_x of a·log σ² + ‖x − μ‖²/(2σ²) + Σ_d q_d (x_d − c_d)²/2 + ‖z‖²/2 (q_d = 0: x_d free;
    q_d = inf: x_d = c_d fixed, the term becomes (μ_d − c_d)²/(2σ²), as in posing completion).
    ``use_var=False`` is the mean-only term Σ_d q_d (μ_d − c_d)²/2 + ‖z‖²/2.

    Z (T, dz), C (T, d), Q (T, d) precisions ≥ 0, a (T,) or scalar.
    want 0: F (T,);  1: (F, g (T, dz));  2: (F, g, H (T, dz, dz)) with H the Fisher/Gauss-Newton matrix (⪰ I).
    """
    Z = np.atleast_2d(Z)
    T = Z.shape[0]
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), (T,))
    if use_var:
        mu, s, Ks, KsKi = gp.mean_var(Z)
        with np.errstate(divide="ignore"):
            om = 1.0 / (1.0 / Q + s[:, None])  # q/(1 + σ²q); q = inf gives 1/σ², q = 0 gives 0
    else:
        Ks = gp.cross_kernel(Z)
        mu = Ks @ gp.alpha
        om = Q
    R = mu - C
    omR = om * R
    F = 0.5 * np.einsum("td,td->t", omR, R) + 0.5 * np.einsum("te,te->t", Z, Z)
    if use_var:
        F = F + a * np.log(s)
    if want == 0:
        return F
    Bm = omR @ gp.alpha.T
    if use_var:
        gs = a / s - 0.5 * np.einsum("td,td->t", omR, omR)
        Bm = Bm - 2.0 * gs[:, None] * KsKi
    g = gp.kernel_vjp(Z, Ks, Bm) + Z
    if want == 1:
        return F, g
    J = gp.mean_jacobian(Z, Ks)  # (T, d, dz)
    H = np.matmul((J * om[:, :, None]).transpose(0, 2, 1), J)
    if use_var:
        ds = gp.var_grad(Z, Ks, KsKi)
        nq = np.count_nonzero(Q, axis=1)
        cs = 0.5 * np.einsum("td,td->t", om, om) + np.maximum(a - 0.5 * nq, 0.0) / s**2
        H += cs[:, None, None] * ds[:, :, None] * ds[:, None, :]
    H[:, np.arange(Z.shape[1]), np.arange(Z.shape[1])] += 1.0
    return F, g, H


def _solve_frames(gp, Z0, C, Q, a, *, use_var=True, max_iter=30, tol=1e-7):
    """Minimise :func:`frame_objective` for every frame (independent problems), damped Fisher scoring.

    Returns (Z (T, dz), F (T,), iterations).
    """
    Z = np.array(Z0, dtype=np.float64, copy=True)
    T = Z.shape[0]
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), (T,)).copy()
    active = np.arange(T)
    F = np.empty(T)
    F_act, g, H = frame_objective(gp, Z, C, Q, a, want=2, use_var=use_var)
    F[:] = F_act
    it = 0
    for it in range(1, max_iter + 1):
        p = -np.linalg.solve(H, g[:, :, None])[:, :, 0]
        slope = np.einsum("te,te->t", g, p)
        step = np.ones(active.size)
        Za = Z[active]
        Fa = F[active]
        done = np.zeros(active.size, dtype=bool)
        newZ = Za.copy()
        newF = Fa.copy()
        todo = np.arange(active.size)
        for _ in range(20):
            Zt = Za[todo] + step[todo, None] * p[todo]
            Ft = frame_objective(gp, Zt, C[active[todo]], Q[active[todo]], a[active[todo]], want=0, use_var=use_var)
            ok = Ft <= Fa[todo] + 1e-4 * step[todo] * slope[todo]
            ok &= np.isfinite(Ft)
            newZ[todo[ok]] = Zt[ok]
            newF[todo[ok]] = Ft[ok]
            done[todo[ok]] = True
            todo = todo[~ok]
            if todo.size == 0:
                break
            step[todo] *= 0.3
        moved = np.max(np.abs(step[:, None] * p), axis=1)
        Z[active] = newZ
        F[active] = newF
        converged = (~done) | (moved < tol) | (Fa - newF <= 1e-12 * (1.0 + np.abs(Fa)))
        active = active[~converged]
        if active.size == 0:
            break
        F_act, g, H = frame_objective(gp, Z[active], C[active], Q[active], a[active], want=2, use_var=use_var)
    return Z, F, it


# ----------------------------------------------------------------------------------------------------------------
# starts
# ----------------------------------------------------------------------------------------------------------------
def _nearest_training_latent(gp: GPMap, Xo, O):
    """Latent of the training row nearest to each frame over its observed coordinates (T, dz); NaN rows where
    nothing is observed."""
    D = gp.D
    Of = O.astype(np.float64)
    dist = (Of * Xo * Xo).sum(axis=1)[:, None] - 2.0 * (Of * Xo) @ D.T + Of @ (D * D).T
    j = np.argmin(dist, axis=1)
    Z0 = gp.Z[j].copy()
    Z0[~O.any(axis=1)] = np.nan
    return Z0


def _rest_latent(gp: GPMap, a: float) -> np.ndarray:
    """The model's most probable latent with no data: argmin a·log σ²(z) + ‖z‖²/2, started at the best training
    latent (dz,)."""
    d = gp.d
    C0 = np.zeros((gp.n, d))
    Q0 = np.zeros((gp.n, d))
    F = frame_objective(gp, gp.Z, C0, Q0, a, want=0)
    j = int(np.argmin(F))
    z, _, _ = _solve_frames(gp, gp.Z[j : j + 1], C0[:1], Q0[:1], a)
    return z[0]


def _warm_start(gp: GPMap, Xo, O, P, sigma_c2_floor: float):
    """Nearest training latent, then a few Gauss-Newton steps on the mean-only term (vectorised over frames).
    Frames with nothing observed get NaN."""
    Z0 = _nearest_training_latent(gp, Xo, O)
    obs = O.any(axis=1)
    if obs.any():
        rho = 1.0 / gp.theta[2] + sigma_c2_floor
        Qm = O[obs] / rho
        Zw, _, _ = _solve_frames(gp, Z0[obs], Xo[obs], Qm, 0.0, use_var=False, max_iter=8, tol=1e-4)
        Z0[obs] = Zw
    return Z0


def _clean_x(gp, Z, C, Q):
    """x = (μ + σ² q c)/(1 + σ² q): the closed-form cleaned markers given z, (T, d), and σ² (T,)."""
    mu, s, _, _ = gp.mean_var(Z)
    sq = s[:, None] * Q
    return (mu + sq * C) / (1.0 + sq), s


# ----------------------------------------------------------------------------------------------------------------
# the three modes
# ----------------------------------------------------------------------------------------------------------------
def _independent(gp, Xo, O, P, a, Zw):
    obs = O.any(axis=1)
    T, d = Xo.shape
    Z = np.empty((T, gp.latent_dim))
    F = np.zeros(T)
    it = 0
    if obs.any():
        Z[obs], F[obs], it = _solve_frames(gp, Zw[obs], Xo[obs], P[obs], a)
    if (~obs).any():
        z_rest = _rest_latent(gp, a)
        Z[~obs] = z_rest
        F[~obs] = frame_objective(gp, z_rest[None], np.zeros((1, d)), np.zeros((1, d)), a, want=0)[0]
    X, s = _clean_x(gp, Z, Xo, P)
    return Z, X, s, float(F.sum()), it


def _online(gp, Xo, O, P, a, Zw, u, tp):
    T, d = Xo.shape
    dz = gp.latent_dim
    Z = np.empty((T, dz))
    X = np.empty((T, d))
    S = np.empty(T)
    energy = 0.0
    n_iter = 0
    z_rest = None
    has_t = bool(np.any(tp > 0))
    for k in range(T):
        if k > 0 and has_t and u[k - 1] > 0:
            wk = u[k - 1] * tp
            q = P[k] + wk
            c = np.divide(P[k] * Xo[k] + wk * X[k - 1], q, out=np.zeros(d), where=q > 0)
        else:
            q = P[k]
            c = Xo[k]
        starts = []
        if not np.isnan(Zw[k, 0]):
            starts.append(Zw[k])
        if k > 0:
            starts.append(Z[k - 1])
        if not starts:
            if z_rest is None:
                z_rest = _rest_latent(gp, a)
            starts.append(z_rest)
        q2 = q[None]
        c2 = c[None]
        if len(starts) > 1:
            n = len(starts)
            Fs = frame_objective(gp, np.array(starts), np.repeat(c2, n, 0), np.repeat(q2, n, 0), a, want=0)
            z0 = starts[int(np.argmin(Fs))]
        else:
            z0 = starts[0]
        zk, Fk, it = _solve_frames(gp, z0[None], c2, q2, a)
        n_iter += it
        energy += float(Fk[0])
        xk, sk = _clean_x(gp, zk, c2, q2)
        Z[k] = zk[0]
        X[k] = xk[0]
        S[k] = sk[0]
    return Z, X, S, energy, n_iter


class _OfflineProblem:
    """The whole-shot energy with x profiled out (tridiagonal per coordinate), as a function of all latents.

    E(Z) = min_X Σ_k [a·log σ²_k + ‖x_k − μ_k‖²/(2σ²_k) + Σ_d p_kd (x_kd − x̃_kd)²/2 + ‖z_k‖²/2]
           + Σ_k Σ_d u_k τ_d (x_{k+1,d} − x_{k,d})²/2        (u_k = 1/Δt_k², τ_d = 1/σt_d²)
    """

    def __init__(self, gp: GPMap, Xo, P, a, u, tp):
        self.gp = gp
        self.T, self.d = Xo.shape
        self.a = float(a)
        self.Pt = np.ascontiguousarray(P.T)  # (d, T)
        self.Xt = np.ascontiguousarray(Xo.T)
        self.PXt = self.Pt * self.Xt
        self.u = np.asarray(u, dtype=np.float64)
        self.tp = np.asarray(tp, dtype=np.float64)
        ul = np.zeros(self.T)
        ul[1:] += self.u
        ul[:-1] += self.u
        self.ul = ul
        # coordinates sharing one precision pattern over time (and one σt) share one tridiagonal matrix
        key = np.hstack([self.Pt, self.tp[:, None]])
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        self.groups = []
        for g in range(first.size):
            j = first[g]
            self.groups.append((np.flatnonzero(inverse == g), self.Pt[j] + self.tp[j] * ul, -self.tp[j] * self.u))
        self.alphaT = np.ascontiguousarray(gp.alpha.T)  # (d, n)

    def solve_x(self, s, muT):
        """Cleaned markers (d, T) given σ² (T,) and μ (d, T)."""
        inv_s = 1.0 / s
        rhs = muT * inv_s + self.PXt
        xt = np.empty_like(rhs)
        for cols, base, e in self.groups:
            diag = inv_s + base
            if self.T == 1:
                xt[cols] = rhs[cols] / diag
                continue
            b = np.asfortranarray(rhs[cols].T)
            _, _, x, info = lapack.dptsv(diag, e, b, overwrite_b=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"dptsv failed (info={info})")
            xt[cols] = x.T
        return xt

    def __call__(self, zflat, want_grad=True):
        gp = self.gp
        Z = zflat.reshape(self.T, -1)
        Ks = gp.cross_kernel(Z)
        KsKi = Ks @ gp.K_inv
        s = np.maximum(gp.prior_var - np.einsum("ij,ij->i", KsKi, Ks), 1e-12)
        muT = self.alphaT @ Ks.T  # (d, T)
        xt = self.solve_x(s, muT)
        Rt = xt - muT
        r2 = np.einsum("dt,dt->t", Rt, Rt)
        Dt = xt - self.Xt
        dX = xt[:, 1:] - xt[:, :-1]
        E = (
            self.a * np.log(s).sum()
            + 0.5 * (r2 / s).sum()
            + 0.5 * np.einsum("dt,dt->", self.Pt * Dt, Dt)
            + 0.5 * np.einsum("d,e,de->", self.tp, self.u, dX * dX)
            + 0.5 * np.einsum("te,te->", Z, Z)
        )
        if not want_grad:
            return E
        gs = self.a / s - 0.5 * r2 / s**2
        B = (gp.alpha @ (Rt * (-1.0 / s))).T - 2.0 * gs[:, None] * KsKi
        g = gp.kernel_vjp(Z, Ks, B) + Z
        return E, g.ravel()

    def x_and_var(self, Z):
        Ks = self.gp.cross_kernel(Z)
        s = self.gp.var_from_kernel(Ks)
        return self.solve_x(s, self.alphaT @ Ks.T).T.copy(), s


def offline_energy(model, Z, Xn, observed=None, *, sigma_c, sigma_t, times_s=None, frame_rate: float = 30.0):
    """The offline (smoother) energy and its gradient wrt Z (T, dz); for tests and diagnostics."""
    gp = model if isinstance(model, GPMap) else model.gp_x
    Xo, O, P = _prepare(gp, Xn, observed, sigma_c)
    u = frame_links(Xo.shape[0], times_s, frame_rate=frame_rate)
    prob = _OfflineProblem(gp, Xo, P, 0.5 * gp.d, u, _temporal_precision(sigma_t, gp.d))
    E, g = prob(np.asarray(Z, dtype=np.float64).ravel())
    return E, g.reshape(np.shape(Z))


def _offline(gp, Xo, O, P, a, Zw, u, tp, max_iter):
    T = Xo.shape[0]
    obs = O.any(axis=1)
    Z0 = Zw.copy()
    if (~obs).any():  # fill unobserved frames from the nearest observed frame in time
        idx = np.flatnonzero(obs)
        t = np.arange(T)
        pos = np.clip(np.searchsorted(idx, t), 0, idx.size - 1)
        left = idx[np.maximum(pos - 1, 0)]
        right = idx[pos]
        near = np.where(np.abs(t - left) <= np.abs(right - t), left, right)
        Z0[~obs] = Z0[near[~obs]]
    # polish each frame on its own full objective first (vectorised), then the joint smoother
    Z0[obs], _, _ = _solve_frames(gp, Z0[obs], Xo[obs], P[obs], a, max_iter=6, tol=1e-4)
    prob = _OfflineProblem(gp, Xo, P, a, u, tp)
    res = minimize(
        prob,
        Z0.ravel(),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": int(max_iter), "maxcor": 10, "ftol": 1e-11, "gtol": 1e-6},
    )
    Z = res.x.reshape(T, -1)
    X, s = prob.x_and_var(Z)
    return Z, X, s, float(res.fun), int(res.nit)


# ----------------------------------------------------------------------------------------------------------------
def map_source(
    model,
    Xn,
    observed=None,
    *,
    times_s=None,
    mode: str = "online",
    sigma_c=0.05,
    sigma_t=2.0,
    frame_rate: float = 30.0,
    max_iter: int = 500,
) -> SourceMapResult:
    """Map normalised source frames to latent points and cleaned markers.

    model     a trained :class:`~usdretarget.model.sgplvm.SharedGPLVM` (uses ``model.gp_x``), or a GPMap.
    Xn        (T, dx_a) normalised source frames (active columns), rows in temporal order; NaN allowed where
              not observed.
    observed  (T, dx_a) bool or None (= ~isnan(Xn)).  NaN/inf where observed -> ValueError naming ``Xn``.
    times_s   (T,) frame times in seconds (strictly increasing) or None (consecutive frames at ``frame_rate``).
    mode      "online" | "offline" | "independent" (module docstring).
    sigma_c   marker noise standard deviation, normalised units, scalar or (dx_a,).
    sigma_t   temporal smoothness, normalised units per second, scalar or (dx_a,) (None/inf: no temporal term);
              ignored in "independent" mode.
    max_iter  iteration cap of the offline L-BFGS.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    gp = model if isinstance(model, GPMap) else model.gp_x
    Xo, O, P = _prepare(gp, Xn, observed, sigma_c)
    T, d = Xo.shape
    u = frame_links(T, times_s, frame_rate=frame_rate)
    tp = np.zeros(d) if mode == "independent" else _temporal_precision(sigma_t, d)
    a = 0.5 * d
    sc2 = float(np.median(1.0 / P[O])) if O.any() else 0.0
    with threadpool_limits(1):
        gp.alpha, gp.K_inv  # factor once, outside the loops
        Zw = _warm_start(gp, Xo, O, P, sc2)
        if mode == "independent":
            Z, X, s, E, it = _independent(gp, Xo, O, P, a, Zw)
        elif mode == "online":
            Z, X, s, E, it = _online(gp, Xo, O, P, a, Zw, u, tp)
        else:
            Z, X, s, E, it = _offline(gp, Xo, O, P, a, Zw, u, tp, max_iter)
    return SourceMapResult(Z=Z, X=X, var=s, energy=E, n_iter=it, mode=mode)
