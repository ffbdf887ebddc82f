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

from ..estimator import MODES
from ..validation import check_array, check_frames, check_mask
from .gp import GPMap

__all__ = ["map_source", "source_frames", "resolve_noise", "SourceMapResult", "MODES", "DEFAULT_SIGMA_T_N",
           "frame_links", "frame_objective", "offline_energy"]

log = logging.getLogger("usdretarget.model.source_map")

DEFAULT_SIGMA_T_N = 3.0  # [C] temporal smoothness when sigma_t=None: normalised units per second
GAP_FACTOR = 1.5  # an interval longer than GAP_FACTOR x the median interval is a gap [C]
OFFLINE_FTOL = 1e-9  # relative energy change at which the offline L-BFGS stops
OFFLINE_MAXCOR = 10
WARM_ITER = 8  # Gauss-Newton iterations of the mean-only warm start
WARM_TOL = 3e-2
WARM_FTOL = 1e-6
OFFLINE_PREPOLISH = 3  # batched Newton iterations on each frame's own objective before the joint smoother
PROGRESS_FRAMES = 100  # the online filter reports progress every this many frames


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


def source_frames(normalizer, X, observed=None):
    """Scene-unit frames -> what :func:`map_source` takes.  X (T, dx) scene units (NaN where unobserved),
    observed (T, dx) bool or None (= ~isnan(X)), normalizer the source space's ``Normalizer``.
    Returns (Xn (T, dx_a) normalised active columns, masked values at the column mean; observed (T, dx_a))."""
    X, O = check_frames(X, observed, normalizer.n_features)
    Oa = O[:, normalizer.active]
    if not Oa.any():
        raise ValueError("observed: nothing is observed in the shot (no active source column has a value)")
    return normalizer.transform(np.where(O, X, normalizer.mean)), Oa


def resolve_noise(normalizer, model, sigma_c=None, sigma_t=None):
    """The mapping's noise settings in normalised units per active source column: (sigma_c (dx_a,), sigma_t (dx_a,)).

    sigma_c  marker noise std, scene units (scalar, (dx,) or (dx_a,)); None: the X-GP's own noise sqrt(1/θ3_X).
    sigma_t  temporal smoothness, scene units per second; None: DEFAULT_SIGMA_T_N normalised units per second;
             inf: no temporal term.
    """
    n = normalizer.n_active
    sc = (np.full(n, float(np.sqrt(1.0 / model.theta_x[2]))) if sigma_c is None
          else normalizer.transform_noise(sigma_c))
    st = np.full(n, DEFAULT_SIGMA_T_N) if sigma_t is None else normalizer.transform_noise(sigma_t)
    if np.any(~(sc > 0)) or np.any(~np.isfinite(sc)):
        raise ValueError("sigma_c must be finite and > 0")
    if np.any(~(st > 0)):
        raise ValueError("sigma_t must be > 0 (inf: no temporal term)")
    return sc, st


# ----------------------------------------------------------------------------------------------------------------
# the per-frame objective (profiled over x) and its batched Fisher-scoring solver
# ----------------------------------------------------------------------------------------------------------------
def frame_objective(gp: GPMap, Z, C, Q, a, *, want: int = 1, use_var: bool = True, second_order: bool = True):
    """Per-frame objective in z with x profiled out, batched over frames.

        F(z) = a·log σ²(z) + Σ_d q_d (μ_d(z) − c_d)² / (2(1 + σ²(z) q_d)) + ‖z‖²/2

    which is min_x of a·log σ² + ‖x − μ‖²/(2σ²) + Σ_d q_d (x_d − c_d)²/2 + ‖z‖²/2 (q_d = 0: x_d free;
    q_d = inf: x_d = c_d fixed, the term becomes (μ_d − c_d)²/(2σ²), as in posing completion).
    ``use_var=False`` is the mean-only term Σ_d q_d (μ_d − c_d)²/2 + ‖z‖²/2.

    Z (T, dz), C (T, d), Q (T, d) precisions ≥ 0, a (T,) or scalar.
    want 0: F (T,);  1: (F, g (T, dz));  2: (F, g, H (T, dz, dz)), H the matrix of the Newton steps: the exact
    Hessian made positive definite (eigenvalues replaced by max(|λ|, 0.1)); ``second_order=False`` gives the
    Gauss-Newton / Fisher approximation instead (positive definite, ⪰ I).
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
    Bmean = omR @ gp.alpha.T  # (T, n): coefficients of the kernel values in the mean term's gradient
    if use_var:
        gs = a / s - 0.5 * np.einsum("td,td->t", omR, omR)
        Bm = Bmean - 2.0 * gs[:, None] * KsKi
    else:
        Bm = Bmean
    g = gp.kernel_vjp(Z, Ks, Bm) + Z
    if want == 1:
        return F, g
    if use_var and second_order:
        # exact Hessian: mean and variance terms with their second derivatives and cross terms
        H = _curvature(gp, Z, Ks, om, Bm, True, gs=gs)
        ds = gp.var_grad(Z, Ks, KsKi)
        om2R = om * omR  # ω² r
        wv = gp.mean_vjp(Z, Ks, om2R)  # Σ_d ω_d² r_d ∇μ_d
        css = -a / s**2 + np.einsum("td,td->t", om2R, omR)
        H += css[:, None, None] * ds[:, :, None] * ds[:, None, :]
        cross = ds[:, :, None] * wv[:, None, :]
        H -= cross + cross.transpose(0, 2, 1)
    else:
        H = _curvature(gp, Z, Ks, om, Bmean, second_order)
        if use_var:  # Fisher information of the variance: positive semi-definite
            ds = gp.var_grad(Z, Ks, KsKi)
            nq = np.count_nonzero(Q, axis=1)
            cs = 0.5 * np.einsum("td,td->t", om, om) + np.maximum(a - 0.5 * nq, 0.0) / s**2
            H += cs[:, None, None] * ds[:, :, None] * ds[:, None, :]
    dz = Z.shape[1]
    H[:, np.arange(dz), np.arange(dz)] += 1.0
    if second_order:
        H = _make_pd(H)
    return F, g, H


def _make_pd(H):
    """Positive-definite version of symmetric (T, dz, dz) matrices: unchanged where already safely positive
    definite, else eigenvalues replaced by max(|λ|, 0.1)."""
    try:
        np.linalg.cholesky(H - 0.1 * np.eye(H.shape[-1]))
        return H
    except np.linalg.LinAlgError:
        pass
    lam, V = np.linalg.eigh(H)
    lam = np.maximum(np.abs(lam), 0.1)
    return np.matmul(V * lam[:, None, :], V.transpose(0, 2, 1))


CHUNK = 256  # frames per block in the batched curvature (keeps the (frames, n, dz) temporaries in cache)


def _curvature(gp: GPMap, Z, Ks, om, B2, second_order=True, gs=None):
    """Σ_d ω_d ∇μ_dᵀ∇μ_d (Gauss-Newton) [+ Σ_j B2_j ∇²k_j] [− 2 gs·Jkᵀ K⁻¹ Jk], (T, dz, dz).

    With B2 = the gradient's kernel coefficients, the second term is the exact second-order part of the mean
    (and, with gs = ∂F/∂σ², of the variance: ∇²σ² = −2(JkᵀK⁻¹Jk + Σ_j (K⁻¹k)_j ∇²k_j)).

    With ∇μ_d = α_dᵀ Jk (Jk the (n, dz) kernel Jacobian) the Gauss-Newton part is w0·Jkᵀ(ααᵀ)Jk for the frame's
    largest weight w0, corrected by Σ_{d: ω_d ≠ w0} (ω_d − w0)(α_dᵀJk)ᵀ(α_dᵀJk) for the few other coordinates
    (missing markers) — the (T, d, dz) Jacobian of the mean is never formed.
    """
    T, dz = Z.shape
    n = gp.n
    th2 = gp.theta[1]
    A = gp.alpha_gram if gs is None else gp.gram_and_inverse
    w0 = om.max(axis=1)
    exc = om != w0[:, None]
    exc_rows = np.flatnonzero(exc.any(axis=1))
    H = np.empty((T, dz, dz))
    diag = np.arange(dz)
    for start in range(0, T, CHUNK):
        stop = min(start + CHUNK, T)
        Tc = stop - start
        Dif = Z[start:stop, None, :] - gp.Z[None, :, :]  # (Tc, n, dz)
        Jk = Dif * (-th2 * Ks[start:stop])[:, :, None]
        AJ = (A @ Jk.transpose(1, 0, 2).reshape(n, Tc * dz)).reshape(-1, Tc, dz).transpose(1, 0, 2)
        JkT = Jk.transpose(0, 2, 1)
        Hc = w0[start:stop, None, None] * np.matmul(JkT, AJ[:, :n])
        if gs is not None:
            Hc -= 2.0 * gs[start:stop, None, None] * np.matmul(JkT, AJ[:, n:])
        if second_order:
            bk = B2[start:stop] * Ks[start:stop]
            Hc += th2**2 * np.matmul((Dif * bk[:, :, None]).transpose(0, 2, 1), Dif)
            Hc[:, diag, diag] -= th2 * bk.sum(axis=1)[:, None]
        for t in exc_rows[(exc_rows >= start) & (exc_rows < stop)]:
            cols = np.flatnonzero(exc[t])
            G = gp.alpha[:, cols].T @ Jk[t - start]  # (m, dz)
            Hc[t - start] += G.T @ ((om[t, cols] - w0[t])[:, None] * G)
        H[start:stop] = Hc
    return H


def solve_frames(gp, Z0, C, Q, a, *, use_var=True, max_iter=30, tol=1e-5, ftol=1e-10, second_order=True,
                 progress=None):
    """Minimise :func:`frame_objective` for every frame (independent problems), batched damped Newton steps
    (Gauss-Newton + the mean's exact second-order term + Fisher term of the variance, made positive definite)
    with a backtracking line search.  A frame stops when its step moves < ``tol`` latent units or its Newton
    decrement is below ``ftol``·(1 + |F|).  progress: optional ``progress(done, T)`` after each iteration, done =
    frames finished so far (observes only; the last call is (T, T)).

    Returns (Z (T, dz), F (T,), iterations).
    """
    Z = np.array(Z0, dtype=np.float64, copy=True)
    T = Z.shape[0]
    a = np.broadcast_to(np.asarray(a, dtype=np.float64), (T,)).copy()
    F, g, H = frame_objective(gp, Z, C, Q, a, want=2, use_var=use_var, second_order=second_order)
    active = np.arange(T)
    it = 0
    for it in range(1, max_iter + 1):
        Fa = F[active]
        p = -np.linalg.solve(H, g[:, :, None])[:, :, 0]
        slope = np.einsum("te,te->t", g, p)
        small = -0.5 * slope <= ftol * (1.0 + np.abs(Fa))
        Ca, Qa, aa = C[active], Q[active], a[active]
        Zt = Z[active] + p
        Ft, gt, Ht = frame_objective(gp, Zt, Ca, Qa, aa, want=2, use_var=use_var, second_order=second_order)
        ok = np.isfinite(Ft) & (Ft <= Fa + 1e-4 * slope)
        step = np.ones(active.size)
        bad = np.flatnonzero(~ok)
        failed = np.zeros(active.size, dtype=bool)
        if bad.size:
            Za = Z[active]
            redo = []
            todo = bad
            for _ in range(20):
                step[todo] *= 0.3
                Zb = Za[todo] + step[todo, None] * p[todo]
                Fb = frame_objective(gp, Zb, Ca[todo], Qa[todo], aa[todo], want=0, use_var=use_var)
                okb = np.isfinite(Fb) & (Fb <= Fa[todo] + 1e-4 * step[todo] * slope[todo])
                Zt[todo[okb]] = Zb[okb]
                Ft[todo[okb]] = Fb[okb]
                redo.append(todo[okb])
                todo = todo[~okb]
                if todo.size == 0:
                    break
            failed[todo] = True
            Zt[todo] = Za[todo]
            Ft[todo] = Fa[todo]
            redo = np.concatenate(redo) if redo else np.zeros(0, dtype=np.intp)
            if redo.size:
                _, gt[redo], Ht[redo] = frame_objective(gp, Zt[redo], Ca[redo], Qa[redo], aa[redo], want=2,
                                                        use_var=use_var, second_order=second_order)
        Z[active] = Zt
        F[active] = Ft
        moved = step * np.max(np.abs(p), axis=1)
        keep = ~(small | failed | (moved < tol))
        active = active[keep]
        if progress is not None and active.size:
            progress(T - active.size, T)
        if active.size == 0:
            break
        g, H = gt[keep], Ht[keep]
    if progress is not None:
        progress(T, T)
    return Z, F, it


def _terms_one(gp: GPMap, z, c, vq, a, uniform: bool, want: int):
    """:func:`frame_objective` for one frame (1-D arrays, lean for the online loop); vq = 1/q."""
    th1, th2, _ = gp.theta
    Dif = z - gp.Z  # (n, dz)
    k = th1 * np.exp(-0.5 * th2 * np.einsum("ij,ij->i", Dif, Dif))
    mu = k @ gp.alpha
    kKi = gp.K_inv @ k
    s = max(gp.prior_var - float(k @ kKi), 1e-12)
    om = 1.0 / (vq + s)
    R = mu - c
    omR = om * R
    F = a * np.log(s) + 0.5 * float(omR @ R) + 0.5 * float(z @ z)
    if want == 0:
        return F
    beta = gp.alpha @ omR
    gs = a / s - 0.5 * float(omR @ omR)
    bk = (beta - 2.0 * gs * kKi) * k
    g = -th2 * (bk.sum() * z - bk @ gp.Z) + z
    Jk = (-th2 * k)[:, None] * Dif
    w0 = om.max()
    H = Jk.T @ ((w0 * gp.alpha_gram - (2.0 * gs) * gp.K_inv) @ Jk)
    if not uniform:
        cols = np.flatnonzero(om != w0)
        G = gp.alpha[:, cols].T @ Jk
        H += G.T @ ((om[cols] - w0)[:, None] * G)
    H += th2**2 * ((Dif * bk[:, None]).T @ Dif)
    bs = -2.0 * kKi * k
    ds = -th2 * (bs.sum() * z - bs @ gp.Z)
    om2R = om * omR
    bw = (gp.alpha @ om2R) * k
    wv = -th2 * (bw.sum() * z - bw @ gp.Z)
    css = -a / s**2 + float(om2R @ omR)
    H += css * np.outer(ds, ds)
    cross = np.outer(ds, wv)
    H -= cross + cross.T
    H.flat[:: H.shape[0] + 1] += 1.0 - th2 * bk.sum()
    lam, V = np.linalg.eigh(H)
    if lam[0] < 0.1:
        H = (V * np.maximum(np.abs(lam), 0.1)) @ V.T
    return F, g, H


def _solve_one(gp, z0, c, q, a, *, max_iter=30, tol=1e-5, ftol=1e-10):
    """Minimise the objective of one frame from z0 (same steps as :func:`solve_frames`).  Returns (z, F, it)."""
    with np.errstate(divide="ignore"):
        vq = 1.0 / q
    uniform = bool(np.all(vq == vq[0]))
    z = np.array(z0, dtype=np.float64)
    F, g, H = _terms_one(gp, z, c, vq, a, uniform, 2)
    it = 0
    for it in range(1, max_iter + 1):
        p = -np.linalg.solve(H, g)
        slope = float(g @ p)
        if -0.5 * slope <= ftol * (1.0 + abs(F)):
            break
        step = 1.0
        zt = z + p
        out = _terms_one(gp, zt, c, vq, a, uniform, 2)
        if not (np.isfinite(out[0]) and out[0] <= F + 1e-4 * slope):
            for _ in range(20):
                step *= 0.3
                zt = z + step * p
                Ft = _terms_one(gp, zt, c, vq, a, uniform, 0)
                if np.isfinite(Ft) and Ft <= F + 1e-4 * step * slope:
                    break
            else:
                break
            out = _terms_one(gp, zt, c, vq, a, uniform, 2)
        z = zt
        F, g, H = out
        if step * np.max(np.abs(p)) < tol:
            break
    return z, F, it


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


def rest_latent(gp: GPMap, a: float) -> np.ndarray:
    """The model's most probable latent with no data: argmin a·log σ²(z) + ‖z‖²/2, started at the best training
    latent (dz,)."""
    d = gp.d
    C0 = np.zeros((gp.n, d))
    Q0 = np.zeros((gp.n, d))
    F = frame_objective(gp, gp.Z, C0, Q0, a, want=0)
    j = int(np.argmin(F))
    z, _, _ = _solve_one(gp, gp.Z[j], C0[0], Q0[0], a, max_iter=10)
    return z


def _warm_start(gp: GPMap, Xo, O, P, sigma_c2_floor: float):
    """Nearest training latent, then a few Gauss-Newton steps on the mean-only term (vectorised over frames).
    Frames with nothing observed get NaN."""
    Z0 = _nearest_training_latent(gp, Xo, O)
    obs = O.any(axis=1)
    if obs.any():
        rho = 1.0 / gp.theta[2] + sigma_c2_floor
        Qm = O[obs] / rho
        Zw, _, _ = solve_frames(gp, Z0[obs], Xo[obs], Qm, 0.0, use_var=False, max_iter=WARM_ITER, tol=WARM_TOL,
                                 ftol=WARM_FTOL)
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
def _independent(gp, Xo, O, P, a, Zw, progress=None):
    obs = O.any(axis=1)
    T, d = Xo.shape
    Z = np.empty((T, gp.latent_dim))
    F = np.zeros(T)
    it = 0
    n_unobserved = int(T - obs.sum())
    if obs.any():
        cb = None if progress is None else (lambda done, _n: progress(n_unobserved + done, T))
        Z[obs], F[obs], it = solve_frames(gp, Zw[obs], Xo[obs], P[obs], a, progress=cb)
    elif progress is not None:
        progress(T, T)
    if (~obs).any():
        z_rest = rest_latent(gp, a)
        Z[~obs] = z_rest
        F[~obs] = frame_objective(gp, z_rest[None], np.zeros((1, d)), np.zeros((1, d)), a, want=0)[0]
    X, s = _clean_x(gp, Z, Xo, P)
    return Z, X, s, float(F.sum()), it


def _online(gp, Xo, O, P, a, Zw, u, tp, progress=None):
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
                z_rest = rest_latent(gp, a)
            starts.append(z_rest)
        q2 = q[None]
        c2 = c[None]
        if len(starts) > 1:
            n = len(starts)
            Fs = frame_objective(gp, np.array(starts), np.repeat(c2, n, 0), np.repeat(q2, n, 0), a, want=0)
            z0 = starts[int(np.argmin(Fs))]
        else:
            z0 = starts[0]
        zk, Fk, it = _solve_one(gp, z0, c, q, a)
        n_iter += it
        energy += float(Fk)
        zk = zk[None]
        xk, sk = _clean_x(gp, zk, c2, q2)
        Z[k] = zk[0]
        X[k] = xk[0]
        S[k] = sk[0]
        if progress is not None and ((k + 1) % PROGRESS_FRAMES == 0 or k + 1 == T):
            progress(k + 1, T)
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
        self.u = np.asarray(u, dtype=np.float64)
        tp = np.asarray(tp, dtype=np.float64)
        ul = np.zeros(self.T)
        ul[1:] += self.u
        ul[:-1] += self.u
        self.ul = ul
        # coordinates sharing one precision pattern over time (and one σt) share one tridiagonal matrix; the
        # coordinates are permuted internally so that every group is a contiguous block of rows
        Pt = P.T
        key = np.hstack([Pt, tp[:, None]])
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        inverse = np.asarray(inverse).reshape(-1)
        self.perm = np.argsort(inverse, kind="stable")
        counts = np.bincount(inverse, minlength=first.size)
        self.groups = []
        start = 0
        for g in range(first.size):
            j = first[g]
            self.groups.append((slice(start, start + counts[g]), Pt[j] + tp[j] * ul, -tp[j] * self.u))
            start += counts[g]
        self.Pt = np.ascontiguousarray(Pt[self.perm])  # (d, T), permuted
        self.Xt = np.ascontiguousarray(Xo.T[self.perm])
        self.PXt = self.Pt * self.Xt
        self.alpha = np.ascontiguousarray(gp.alpha[:, self.perm])  # (n, d), permuted columns
        self.alphaT = np.ascontiguousarray(self.alpha.T)
        self.pxx = float(np.einsum("dt,dt->", self.PXt, self.Xt))

    def solve_x(self, s, muT):
        """Cleaned markers (d, T) in the internal (permuted) coordinate order, given σ² (T,) and μ (d, T)."""
        inv_s = 1.0 / s
        return self._solve(inv_s, muT * inv_s + self.PXt)

    def _solve(self, inv_s, rhs):
        if self.T == 1:
            diag = np.empty(self.d)
            for cols, base, _ in self.groups:
                diag[cols] = inv_s[0] + base[0]
            return rhs / diag[:, None]
        xt = np.empty_like(rhs)
        for cols, base, e in self.groups:
            _, _, x, info = lapack.dptsv(inv_s + base, e, rhs[cols].T)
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
        inv_s = 1.0 / s
        muT = self.alphaT @ Ks.T  # (d, T)
        rhs = muT * inv_s + self.PXt
        xt = self._solve(inv_s, rhs)
        # min over x of ½xᵀAx − bᵀx + c is c − ½ bᵀx*, with c = ½Σμ²/σ² + ½Σp x̃²
        quad = 0.5 * (np.einsum("dt,dt->t", muT, muT) @ inv_s + self.pxx - np.einsum("dt,dt->", rhs, xt))
        E = self.a * np.log(s).sum() + quad + 0.5 * np.einsum("te,te->", Z, Z)
        if not want_grad:
            return E
        Rt = xt - muT
        r2 = np.einsum("dt,dt->t", Rt, Rt)
        gs = self.a * inv_s - 0.5 * r2 * inv_s**2
        Rt *= -inv_s
        B = (self.alpha @ Rt).T - 2.0 * gs[:, None] * KsKi
        g = gp.kernel_vjp(Z, Ks, B) + Z
        return E, g.ravel()

    def x_and_var(self, Z):
        """Cleaned markers (T, d) in the caller's coordinate order and σ² (T,) at latents Z."""
        Ks = self.gp.cross_kernel(Z)
        s = self.gp.var_from_kernel(Ks)
        xt = self.solve_x(s, self.alphaT @ Ks.T)
        X = np.empty((self.T, self.d))
        X[:, self.perm] = xt.T
        return X, s


def offline_energy(model, Z, Xn, observed=None, *, sigma_c, sigma_t, times_s=None, frame_rate: float = 30.0):
    """The offline (smoother) energy and its gradient wrt Z (T, dz); for tests and diagnostics."""
    gp = model if isinstance(model, GPMap) else model.gp_x
    Xo, O, P = _prepare(gp, Xn, observed, sigma_c)
    u = frame_links(Xo.shape[0], times_s, frame_rate=frame_rate)
    prob = _OfflineProblem(gp, Xo, P, 0.5 * gp.d, u, _temporal_precision(sigma_t, gp.d))
    E, g = prob(np.asarray(Z, dtype=np.float64).ravel())
    return E, g.reshape(np.shape(Z))


def _offline(gp, Xo, O, P, a, Zw, u, tp, max_iter, progress=None):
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
    if OFFLINE_PREPOLISH:
        Z0[obs], _, _ = solve_frames(gp, Z0[obs], Xo[obs], P[obs], a, max_iter=OFFLINE_PREPOLISH, tol=1e-3)
    prob = _OfflineProblem(gp, Xo, P, a, u, tp)
    # precondition with each frame's curvature (its neighbours' temporal links counted as observations):
    # z = z0 + L⁻ᵀw with H_k = L Lᵀ, so that L-BFGS sees a problem of roughly unit curvature per frame
    Qh = P + prob.ul[:, None] * tp[None, :]
    _, _, Hp = frame_objective(gp, Z0, Xo, Qh, a, want=2, second_order=False)
    Linv = np.linalg.solve(np.linalg.cholesky(Hp), np.broadcast_to(np.eye(Z0.shape[1]), Hp.shape))

    def fun(w):
        W = w.reshape(T, -1)
        Z = Z0 + np.einsum("tji,tj->ti", Linv, W)
        E, g = prob(Z.ravel())
        return E, np.einsum("tij,tj->ti", Linv, g.reshape(T, -1)).ravel()

    iterations = [0]

    def step(_wk):
        iterations[0] += 1
        progress(min(iterations[0], int(max_iter)), int(max_iter))

    res = minimize(
        fun,
        np.zeros(Z0.size),
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": int(max_iter), "maxcor": OFFLINE_MAXCOR, "ftol": OFFLINE_FTOL, "gtol": 1e-6},
        callback=None if progress is None else step,
    )
    if progress is not None and iterations[0] < int(max_iter):
        progress(int(max_iter), int(max_iter))
    res.x = (Z0 + np.einsum("tji,tj->ti", Linv, res.x.reshape(T, -1))).ravel()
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
    logvar_weight: float = 1.0,
    progress=None,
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
    logvar_weight  weight of the dx/2·log σ²(z) term (1 = the paper; it keeps latents where the X-GP is confident,
              and lowering it made mapping worse in our tests).
    progress  optional ``progress(done, total)``, called with increasing ``done`` from ``(0, total)`` (before the
              warm start) up to ``(total, total)``; it only observes.  online: frames filtered (every
              PROGRESS_FRAMES frames), total T; independent: frames converged, total T; offline: L-BFGS
              iterations, total ``max_iter``.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    gp = model if isinstance(model, GPMap) else model.gp_x
    Xo, O, P = _prepare(gp, Xn, observed, sigma_c)
    T, d = Xo.shape
    u = frame_links(T, times_s, frame_rate=frame_rate)
    tp = np.zeros(d) if mode == "independent" else _temporal_precision(sigma_t, d)
    if not (np.isfinite(logvar_weight) and logvar_weight >= 0):
        raise ValueError(f"logvar_weight must be a finite number >= 0, got {logvar_weight!r}")
    a = float(logvar_weight) * 0.5 * d
    sc2 = float(np.median(1.0 / P[O])) if O.any() else 0.0
    if progress is not None:  # shown at once: the warm start below is a batched solve of its own
        progress(0, int(max_iter) if mode == "offline" else T)
    with threadpool_limits(1):
        gp.alpha, gp.K_inv  # factor once, outside the loops
        Zw = _warm_start(gp, Xo, O, P, sc2)
        if mode == "independent":
            Z, X, s, E, it = _independent(gp, Xo, O, P, a, Zw, progress)
        elif mode == "online":
            Z, X, s, E, it = _online(gp, Xo, O, P, a, Zw, u, tp, progress)
        else:
            Z, X, s, E, it = _offline(gp, Xo, O, P, a, Zw, u, tp, max_iter, progress)
    return SourceMapResult(Z=Z, X=X, var=s, energy=E, n_iter=it, mode=mode)
