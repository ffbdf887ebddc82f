"""Source mapping: gradients, missing-marker recovery, modes, temporal handling and input errors."""

import numpy as np
import pytest

from usdretarget.model.sgplvm import SharedGPLVM, latent_rows
from usdretarget.model.sgplvm.source_map import (
    _curvature,
    _OfflineProblem,
    solve_frames,
    _temporal_precision,
    _terms_one,
    frame_links,
    frame_objective,
    map_source,
    offline_energy,
)


def _mean_jacobian(gp, Zs, Ks):
    """∂μ_d(z_t)/∂z_t (T, d, dz) written out: αᵀ times ∂k_j/∂z = −θ2·k_j·(z − Z_j)."""
    Jk = -gp.theta[1] * Ks[:, :, None] * (Zs[:, None, :] - gp.Z[None, :, :])
    return np.einsum("nd,tne->tde", gp.alpha, Jk)


def _problem(seed=0, dz=2, dx=45, noise=0.01, theta3=None):
    """A hand-built model with known latents: X = sin(Z W + b) on 2-D latents, 180 training rows."""
    rng = np.random.default_rng(seed)
    Wx = rng.normal(size=(dz, dx))
    bx = rng.uniform(0, 2 * np.pi, dx)
    fx = lambda Z: np.sin(Z @ Wx + bx)  # noqa: E731
    l, m, n = 40, 140, 20
    xr, yr = latent_rows(l, m, n)
    Z = rng.normal(size=(l + m + n, dz))
    X = fx(Z[xr]) + noise * rng.normal(size=(xr.size, dx))
    Y = np.tanh(Z[yr] @ rng.normal(size=(dz, 5)))
    t3 = 1.0 / noise**2 / 4 if theta3 is None else theta3
    model = SharedGPLVM(Z=Z, n_labeled=l, n_x=m, n_y=n, x_rows=xr, y_rows=yr, X=X, Y=Y,
                        theta_x=(0.5, 1.0, t3), theta_y=(0.5, 1.0, t3))
    return model, fx, rng


def _shot(fx, rng, T=120, noise=0.02):
    t = np.linspace(0, 4, T)
    Zt = 1.2 * np.c_[np.sin(t), np.cos(1.3 * t)]
    Xc = fx(Zt)
    return Xc, Xc + noise * rng.normal(size=Xc.shape)


def _fd(f, Z, eps):
    g = np.zeros_like(Z)
    for idx in np.ndindex(*Z.shape):
        dZ = np.zeros_like(Z)
        dZ[idx] = eps
        g[idx] = (f(Z + dZ) - f(Z - dZ)) / (2 * eps)
    return g


@pytest.mark.parametrize("kind", ["finite", "inf", "mixed", "mean-only"])
def test_frame_objective_gradient(kind):
    model, _, rng = _problem(theta3=100.0)
    gp = model.gp_x
    T, d = 3, gp.d
    Z = 0.8 * rng.normal(size=(T, 2))
    C = 0.5 * rng.normal(size=(T, d))
    Q = {"finite": rng.uniform(0.5, 50, (T, d)), "inf": np.full((T, d), np.inf),
         "mixed": np.where(rng.random((T, d)) < 0.5, 0.0, 400.0), "mean-only": rng.uniform(0, 50, (T, d))}[kind]
    use_var = kind != "mean-only"
    F, g, H = frame_objective(gp, Z, C, Q, 0.5 * d, want=2, use_var=use_var)
    fd = np.stack([_fd(lambda z: frame_objective(gp, z[None], C[t:t + 1], Q[t:t + 1], 0.5 * d, want=0,
                                                 use_var=use_var)[0], Z[t], 1e-5) for t in range(T)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())
    # the Newton matrix is symmetric positive definite (eigenvalues >= 0.1); without the second-order term >= I
    np.testing.assert_allclose(H, H.transpose(0, 2, 1), atol=1e-8 * np.abs(H).max())
    assert np.all(np.linalg.eigvalsh(H) >= 0.1 - 1e-9)
    _, _, H1 = frame_objective(gp, Z, C, Q, 0.5 * d, want=2, use_var=use_var, second_order=False)
    assert np.all(np.linalg.eigvalsh(H1) >= 1 - 1e-9)
    if not use_var:
        return
    # the lean single-frame version used by the online filter agrees
    with np.errstate(divide="ignore"):
        vq = 1.0 / Q[0]
    F1, g1, Hs = _terms_one(gp, Z[0], C[0], vq, 0.5 * d, bool(np.all(vq == vq[0])), 2)
    assert F1 == pytest.approx(F[0], rel=1e-9)
    np.testing.assert_allclose(g1, g[0], rtol=1e-6, atol=1e-7 * np.abs(g).max())
    np.testing.assert_allclose(Hs, H[0], rtol=1e-6, atol=1e-7 * np.abs(H).max())


@pytest.mark.parametrize("kind", ["mean-only", "finite", "inf"])
def test_newton_matrix_is_the_exact_hessian_near_a_minimum(kind):
    """Near a minimum (where no eigenvalue needs fixing) H is the exact Hessian: mean and variance terms."""
    model, fx, rng = _problem(theta3=100.0)
    gp = model.gp_x
    z_true = np.array([[0.3, -0.5]])
    C = fx(z_true) + 0.05 * rng.normal(size=(1, gp.d))
    Q = np.where(rng.random(C.shape) < 0.3, 0.0, 50.0)  # some coordinates missing: exercises the low-rank path
    if kind == "inf":
        Q[Q > 0] = np.inf
    use_var = kind != "mean-only"
    a = 0.5 * gp.d if use_var else 0.0
    z, _, _ = solve_frames(gp, z_true + 0.05, C, Q, a, use_var=use_var)
    _, _, H = frame_objective(gp, z, C, Q, a, want=2, use_var=use_var)
    eps = 1e-5
    fd = np.zeros((2, 2))
    for e in range(2):
        dz = np.zeros(2)
        dz[e] = eps
        gp_ = frame_objective(gp, z + dz, C, Q, a, want=1, use_var=use_var)[1][0]
        gm_ = frame_objective(gp, z - dz, C, Q, a, want=1, use_var=use_var)[1][0]
        fd[:, e] = (gp_ - gm_) / (2 * eps)
    assert np.linalg.eigvalsh(fd).min() > 0.1
    np.testing.assert_allclose(H[0], fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max())


def test_curvature_low_rank_correction_matches_the_dense_jacobian():
    model, _, rng = _problem(theta3=100.0)
    gp = model.gp_x
    Z = rng.normal(size=(300, 2))  # more than one block of frames
    om = np.where(rng.random((300, gp.d)) < 0.1, rng.uniform(0, 5, (300, gp.d)), 20.0)
    om[:50] = 20.0
    Ks = gp.cross_kernel(Z)
    J = _mean_jacobian(gp, Z, Ks)
    ref = np.einsum("tde,td,tdf->tef", J, om, J)
    np.testing.assert_allclose(_curvature(gp, Z, Ks, om, None, second_order=False), ref, rtol=1e-9,
                               atol=1e-10 * np.abs(ref).max())


def test_frame_objective_is_the_profile_over_x():
    """F(z) equals min_x of the unreduced energy (closed-form x), for finite precisions."""
    model, _, rng = _problem(theta3=100.0)
    gp = model.gp_x
    z = rng.normal(size=(1, 2))
    c = rng.normal(size=(1, gp.d))
    q = rng.uniform(0.1, 30, (1, gp.d))
    a = 0.5 * gp.d
    mu, s, _, _ = gp.mean_var(z)
    x = (mu + s[:, None] * q * c) / (1 + s[:, None] * q)
    E = a * np.log(s[0]) + ((x - mu) ** 2).sum() / (2 * s[0]) + (q * (x - c) ** 2).sum() / 2 + (z**2).sum() / 2
    assert frame_objective(gp, z, c, q, a, want=0)[0] == pytest.approx(E, rel=1e-12)


def test_offline_energy_gradient_and_profile():
    model, fx, rng = _problem(theta3=100.0)
    Xc, Xn = _shot(fx, rng, T=7)
    obs = np.ones_like(Xn, dtype=bool)
    obs[2, :9] = False
    obs[4] = False
    Z = 0.8 * rng.normal(size=(7, 2))
    E, g = offline_energy(model, Z, Xn, obs, sigma_c=0.05, sigma_t=1.5)
    fd = _fd(lambda z: offline_energy(model, z, Xn, obs, sigma_c=0.05, sigma_t=1.5)[0], Z, 1e-5)
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())
    # the profiled x is the exact minimiser: the x-gradient of the unreduced energy vanishes
    gp = model.gp_x
    u = frame_links(7)
    tp = _temporal_precision(1.5, gp.d)
    P = obs / 0.05**2
    prob = _OfflineProblem(gp, np.where(obs, Xn, 0), P, 0.5 * gp.d, u, tp)
    x, s = prob.x_and_var(Z)
    mu = gp.mean(Z)
    gx = (x - mu) / s[:, None] + P * (x - np.where(obs, Xn, 0))
    dX = np.diff(x, axis=0) * u[:, None] * tp
    gx[1:] += dX
    gx[:-1] -= dX
    assert np.abs(gx).max() < 1e-8 * np.abs(P * x).max()


@pytest.mark.parametrize("mode", ["online", "offline", "independent"])
def test_missing_marker_recovery_and_noise_correction(mode):
    model, fx, rng = _problem()
    Xc, Xn = _shot(fx, rng)
    obs = np.ones_like(Xn, dtype=bool)
    obs[30:60, :12] = False  # four markers lost for a second
    obs[80:85, 20:29] = False
    Xm = np.where(obs, Xn, np.nan)
    r = map_source(model, Xm, mode=mode, sigma_c=0.02, sigma_t=2.0)
    assert r.Z.shape == (Xn.shape[0], 2) and r.X.shape == Xn.shape and r.var.shape == (Xn.shape[0],)
    err_missing = np.sqrt(np.mean((r.X - Xc)[~obs] ** 2))
    err_all = np.sqrt(np.mean((r.X - Xc) ** 2))
    raw = np.sqrt(np.mean((Xn - Xc)[obs] ** 2))
    assert err_missing < 0.05  # data amplitude ~1: missing coordinates recovered within 5 %
    assert err_all < raw  # noise corrected, not just copied


def test_single_fully_missing_frame_is_carried():
    model, fx, rng = _problem()
    Xc, Xn = _shot(fx, rng, T=60)
    Xn[25] = np.nan
    for mode in ("online", "offline"):
        r = map_source(model, Xn, mode=mode, sigma_c=0.02, sigma_t=2.0)
        assert np.all(np.isfinite(r.Z)) and np.all(np.isfinite(r.X))
        assert np.sqrt(np.mean((r.X[25] - Xc[25]) ** 2)) < 0.1
    r = map_source(model, Xn, mode="independent", sigma_c=0.02)
    assert np.all(np.isfinite(r.X))


def test_offline_smoother_is_at_least_as_good_as_the_filter_on_its_energy():
    model, fx, rng = _problem()
    Xc, Xn = _shot(fx, rng, T=80, noise=0.05)
    kw = dict(sigma_c=0.05, sigma_t=1.0)
    on = map_source(model, Xn, mode="online", **kw)
    off = map_source(model, Xn, mode="offline", **kw)
    E_on, _ = offline_energy(model, on.Z, Xn, None, **kw)
    E_off, g_off = offline_energy(model, off.Z, Xn, None, **kw)
    assert E_off <= E_on + 1e-6 * abs(E_on)
    assert off.energy == pytest.approx(E_off, rel=1e-10)


def test_independent_frames_are_stationary_points():
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=20)
    r = map_source(model, Xn, mode="independent", sigma_c=0.02)
    P = np.full(Xn.shape, 1 / 0.02**2)
    F, g, H = frame_objective(model.gp_x, r.Z, Xn, P, 0.5 * Xn.shape[1], want=2)
    newton = np.linalg.solve(H, g[:, :, None])[:, :, 0]
    assert np.abs(newton).max() < 1e-5  # a (Gauss-)Newton step from the solution moves < 1e-5 latent units
    for t in range(3):  # and no nearby point is lower
        for dz in 1e-3 * np.random.default_rng(t).normal(size=(5, 2)):
            assert frame_objective(model.gp_x, r.Z[t:t + 1] + dz, Xn[t:t + 1], P[t:t + 1], 0.5 * Xn.shape[1],
                                   want=0)[0] >= F[t] - 1e-9 * abs(F[t])


def test_masked_values_never_read_and_determinism():
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=40)
    obs = np.ones_like(Xn, dtype=bool)
    obs[10:20, 3:9] = False
    A = np.where(obs, Xn, np.nan)
    B = np.where(obs, Xn, 1e300)
    B[12, 4] = np.inf
    for mode in ("online", "offline", "independent"):
        ra = map_source(model, A, mode=mode, sigma_c=0.02)
        rb = map_source(model, B, obs, mode=mode, sigma_c=0.02)
        np.testing.assert_array_equal(ra.Z, rb.Z)
        np.testing.assert_array_equal(ra.X, rb.X)


def test_sigma_t_is_per_second():
    """Scaling every interval by c and sigma_t by 1/c leaves the result unchanged (σt·Δt is what counts)."""
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=50, noise=0.05)
    a = map_source(model, Xn, mode="online", sigma_c=0.05, sigma_t=2.0, frame_rate=30.0)
    b = map_source(model, Xn, mode="online", sigma_c=0.05, sigma_t=8.0, times_s=np.arange(50) / 120.0)
    np.testing.assert_allclose(a.Z, b.Z, atol=1e-5)


def test_gaps_reset_the_temporal_term():
    t = np.r_[np.arange(10) / 30.0, 5.0 + np.arange(10) / 30.0]
    u = frame_links(20, t)
    assert u[9] == 0 and np.all(u[np.arange(19) != 9] == pytest.approx(900.0))
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=20, noise=0.05)
    # after a gap the online filter forgets the past: frames 10.. equal a fresh run on them alone
    full = map_source(model, Xn, mode="online", sigma_c=0.05, sigma_t=1.0, times_s=t)
    tail = map_source(model, Xn[10:], mode="online", sigma_c=0.05, sigma_t=1.0, times_s=t[10:])
    np.testing.assert_allclose(full.X[10:], tail.X, atol=1e-6)


def test_input_errors():
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=10)
    with pytest.raises(ValueError, match="Xn"):
        map_source(model, Xn[:, :-1])
    obs = np.ones_like(Xn, dtype=bool)
    bad = Xn.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="Xn"):
        map_source(model, bad, obs)
    bad[3, 4] = np.inf
    with pytest.raises(ValueError, match="Xn"):
        map_source(model, bad)
    with pytest.raises(ValueError, match="observed"):
        map_source(model, Xn, obs[:, :-1])
    with pytest.raises(ValueError, match="observed"):
        map_source(model, np.full_like(Xn, np.nan))
    with pytest.raises(ValueError, match="times_s"):
        map_source(model, Xn, times_s=np.r_[0.0, np.arange(9) / 30.0][::-1])
    with pytest.raises(ValueError, match="times_s"):
        map_source(model, Xn, times_s=np.arange(9.0))
    with pytest.raises(ValueError, match="mode"):
        map_source(model, Xn, mode="smooth")
    with pytest.raises(ValueError, match="sigma_c"):
        map_source(model, Xn, sigma_c=-1.0)
    with pytest.raises(ValueError, match="sigma_t"):
        map_source(model, Xn, sigma_t=0.0)


def test_blas_is_single_threaded_inside_the_mapping(monkeypatch):
    """Small dense operations are ~10x slower multi-threaded on a small machine: the mapping limits BLAS to one
    thread around its loops."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import usdretarget.model.sgplvm.source_map as sm

    seen = []
    real = sm._warm_start

    def spy(*args, **kwargs):
        seen.extend(i["num_threads"] for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas")
        return real(*args, **kwargs)

    monkeypatch.setattr(sm, "_warm_start", spy)
    model, fx, rng = _problem()
    _, Xn = _shot(fx, rng, T=5)
    map_source(model, Xn, sigma_c=0.02)
    assert seen and all(n == 1 for n in seen)
