import numpy as np
import pytest

from usdretarget.model.sgplvm.init import align_init
from usdretarget.model.sgplvm.prior import build_lle_prior
from usdretarget.model.sgplvm import SharedGPLVM
from usdretarget.model.sgplvm.init import pca_init
from usdretarget.model.sgplvm.train import (
    GPData,
    gp_nll,
    gp_nll_grad,
    shared_energy,
    train,
)

RTOL = 1e-5


def _rel_err(num, ana):
    return np.linalg.norm(np.ravel(num) - np.ravel(ana)) / max(np.linalg.norm(np.ravel(num)), 1e-300)


def _fd(f, x, h=1e-6):
    x = np.asarray(x, dtype=np.float64)
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        g.flat[i] = (f(x + e) - f(x - e)) / (2 * h)
    return g


@pytest.fixture
def gp_case():
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(15, 3))
    return Z, rng.normal(size=(15, 6)), rng.normal(size=(15, 40)), np.array([1.3, 0.7, 50.0])


def test_nll_matches_the_direct_formula(gp_case):
    Z, D, _, theta = gp_case
    r2 = ((Z[:, None] - Z[None]) ** 2).sum(-1)
    K = theta[0] * np.exp(-0.5 * theta[1] * r2) + np.eye(len(Z)) / theta[2]
    d = D.shape[1]
    direct = 0.5 * d * np.linalg.slogdet(K)[1] + 0.5 * np.trace(np.linalg.solve(K, D @ D.T))
    assert np.isclose(gp_nll(Z, theta, D=D), direct, rtol=1e-12)
    assert np.isclose(gp_nll(Z, theta, DDt=D @ D.T, d=d), direct, rtol=1e-12)


@pytest.mark.parametrize("wide", [False, True])
def test_gp_gradients_by_finite_differences(gp_case, wide):
    Z, Dn, Dw, theta = gp_case
    D = Dw if wide else Dn  # wide: d > N, the Gram path
    nll, dZ, dlog = gp_nll_grad(Z, theta, D=D)
    num_Z = _fd(lambda z: gp_nll(z, theta, D=D), Z)
    num_t = _fd(lambda lt: gp_nll(Z, np.exp(lt), D=D), np.log(theta))
    assert _rel_err(num_Z, dZ) < RTOL
    for j in range(3):
        assert abs(num_t[j] - dlog[j]) / abs(num_t[j]) < RTOL
    # the Gram form gives the same values
    nll2, dZ2, dlog2 = gp_nll_grad(Z, theta, DDt=D @ D.T, d=D.shape[1])
    assert np.isclose(nll, nll2) and np.allclose(dZ, dZ2) and np.allclose(dlog, dlog2)


def test_wide_data_keeps_only_the_gram_matrix(gp_case):
    _, Dn, Dw, _ = gp_case
    gw, gn = GPData.from_data(Dw), GPData.from_data(Dn)
    assert gw.F.shape == (15, 15) and gw.d == 40 and np.allclose(gw.gram, Dw @ Dw.T)
    assert gn.F.shape == (15, 6) and gn.d == 6 and np.array_equal(gn.F, Dn)


def _problem(l=6, m=10, n=9, dx=30, dy=4, seed=1):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 3, l + m + n)
    tx, ty = np.r_[t[:l], t[l : l + m]], np.r_[t[:l], t[l + m :]]
    Wx, Wy = rng.normal(size=(3, dx)), rng.normal(size=(3, dy))
    X = np.c_[np.sin(tx), np.cos(tx), tx] @ Wx + 0.05 * rng.normal(size=(l + m, dx))
    Y = np.c_[np.sin(2 * ty), ty**2, ty] @ Wy + 0.05 * rng.normal(size=(l + n, dy))
    X = (X - X.mean(0)) / X.std(0).max()
    Y = (Y - Y.mean(0)) / Y.std(0).max()
    return X, Y, l, t


@pytest.mark.parametrize("with_prior", [True, False])
def test_total_energy_gradients_by_finite_differences(with_prior):
    X, Y, l, _ = _problem()
    prior = build_lle_prior(X, Y, l, n_neighbors=4) if with_prior else None
    rng = np.random.default_rng(2)
    Z = rng.normal(size=(X.shape[0] + Y.shape[0] - l, 2))
    tx, ty = np.array([1.2, 0.8, 30.0]), np.array([0.9, 1.4, 60.0])

    def E(z, a, b):
        return shared_energy(z, a, b, X, Y, n_labeled=l, prior=prior)[0]

    e, dZ, dtx, dty, parts = shared_energy(Z, tx, ty, X, Y, n_labeled=l, prior=prior)
    assert np.isclose(e, sum(parts))
    assert _rel_err(_fd(lambda z: E(z, tx, ty), Z), dZ) < RTOL
    assert _rel_err(_fd(lambda lt: E(Z, np.exp(lt), ty), np.log(tx)), dtx) < RTOL
    assert _rel_err(_fd(lambda lt: E(Z, tx, np.exp(lt)), np.log(ty)), dty) < RTOL
    expected_prior = 0.5 * np.sum(Z * (prior.L @ Z)) if with_prior else 0.5 * np.sum(Z**2)
    assert np.isclose(parts[2], expected_prior)


def test_weighted_prior_energy_and_gradient():
    X, Y, l, _ = _problem()
    prior = build_lle_prior(X, Y, l, n_neighbors=4)
    rng = np.random.default_rng(5)
    Z = rng.normal(size=(prior.n_latent, 2))
    tx, ty = np.array([1.2, 0.8, 30.0]), np.array([0.9, 1.4, 60.0])
    e1, g1, *_ , p1 = shared_energy(Z, tx, ty, X, Y, n_labeled=l, prior=prior)
    e7, g7, *_ , p7 = shared_energy(Z, tx, ty, X, Y, n_labeled=l, prior=prior, prior_weight=7.0)
    assert np.isclose(p7[2], 7.0 * p1[2]) and np.isclose(e7 - e1, 6.0 * p1[2])
    assert np.allclose(g7 - g1, 6.0 * (prior.L @ Z))
    num = _fd(lambda z: shared_energy(z, tx, ty, X, Y, n_labeled=l, prior=prior, prior_weight=7.0)[0], Z)
    assert _rel_err(num, g7) < RTOL
    ea = shared_energy(Z, tx, ty, X, Y, n_labeled=l, prior=prior, prior_weight="auto")[4][2]
    assert np.isclose(ea, (X.shape[1] + Y.shape[1]) * p1[2])


def test_train_records_the_prior_weight_and_checks_it():
    X, Y, l, _ = _problem(l=8, m=30, n=30)
    p = build_lle_prior(X, Y, l, n_neighbors=6)
    Z0 = align_init(p, 2)
    m = train(X, Y, Z0, n_labeled=l, prior=p, max_iter=20, prior_weight="auto")
    assert m.info["prior_weight"] == X.shape[1] + Y.shape[1]
    assert np.isclose(m.energy, shared_energy(m.Z, m.theta_x, m.theta_y, X, Y, n_labeled=l, prior=p,
                                              prior_weight="auto")[0])
    for bad in (0.0, -1.0, np.inf, "heavy", None):
        with pytest.raises(ValueError, match="prior_weight"):
            train(X, Y, Z0, n_labeled=l, prior=p, max_iter=5, prior_weight=bad)


def test_lle_prior_gradient_by_finite_differences():
    X, Y, l, _ = _problem()
    prior = build_lle_prior(X, Y, l, n_neighbors=4)
    Z = np.random.default_rng(3).normal(size=(prior.n_latent, 3))
    assert _rel_err(_fd(prior.energy, Z), prior.grad(Z)) < RTOL


def _trained(max_iter=60, prior=True, callback=None, seed=0):
    X, Y, l, t = _problem(l=8, m=30, n=30, seed=seed)
    p = build_lle_prior(X, Y, l, n_neighbors=6)
    Z0 = align_init(p, 2)
    model = train(X, Y, Z0, n_labeled=l, prior=p if prior else None, max_iter=max_iter, callback=callback)
    return model, X, Y, l, t, Z0, p


def test_train_returns_a_fitted_shared_gplvm():
    model, X, Y, l, t, Z0, p = _trained()
    assert isinstance(model, SharedGPLVM)
    assert model.Z.shape == Z0.shape and model.n_labeled == l and model.n_x == 30 and model.n_y == 30
    assert np.array_equal(model.x_rows, p.x_rows) and np.array_equal(model.y_rows, p.y_rows)
    assert model.X is not None and np.array_equal(model.X, X) and np.array_equal(model.Y, Y)
    E0 = shared_energy(Z0, [1, 1, 100], [1, 1, 100], X, Y, n_labeled=l, prior=p)[0]
    assert model.energy < E0 - 1.0 and np.isclose(model.info["energy_init"], E0)
    assert np.isclose(model.energy, shared_energy(model.Z, model.theta_x, model.theta_y, X, Y,
                                                  n_labeled=l, prior=p)[0])
    assert 0 < model.n_iter <= 60 and len(model.history) == model.n_iter
    assert np.all(np.diff(model.history) <= 1e-9)  # L-BFGS-B iterates never go uphill
    # the Y-GP reproduces its training targets at the learnt latents (small noise)
    Zy = model.Z[model.y_rows]
    r2 = ((Zy[:, None] - Zy[None]) ** 2).sum(-1)
    t1, t2, t3 = model.theta_y
    Kf = t1 * np.exp(-0.5 * t2 * r2)
    mean = Kf @ np.linalg.solve(Kf + np.eye(len(Zy)) / t3, Y)
    assert np.sqrt(np.mean((mean - Y) ** 2)) < 0.1


def test_noise_precision_is_bounded():
    X, Y, l, _ = _problem(l=8, m=30, n=30)
    p = build_lle_prior(X, Y, l, n_neighbors=6)
    model = train(X, Y, align_init(p, 2), n_labeled=l, prior=p, theta3_max=20.0, max_iter=40)
    assert model.theta_x[2] <= 20.0 * (1 + 1e-12) and model.theta_y[2] <= 20.0 * (1 + 1e-12)


def test_train_is_deterministic():
    a = _trained(max_iter=30)[0]
    b = _trained(max_iter=30)[0]
    assert np.array_equal(a.Z, b.Z) and np.array_equal(a.theta_x, b.theta_x) and a.energy == b.energy


def test_parallel_evaluation_gives_identical_results():
    X, Y, l, _ = _problem(l=8, m=30, n=30)
    p = build_lle_prior(X, Y, l, n_neighbors=6)
    Z0 = align_init(p, 2)
    a = train(X, Y, Z0, n_labeled=l, prior=p, max_iter=30, parallel=True)
    b = train(X, Y, Z0, n_labeled=l, prior=p, max_iter=30, parallel=False)
    assert a.info["parallel"] and not b.info["parallel"]
    assert np.array_equal(a.Z, b.Z) and np.array_equal(a.theta_y, b.theta_y) and a.energy == b.energy


def test_callback_reports_and_can_stop():
    calls = []

    def cb(i, e):
        calls.append((i, e))
        return i >= 5

    model = _trained(max_iter=100, callback=cb)[0]
    assert [c[0] for c in calls] == [1, 2, 3, 4, 5]
    assert model.history == [c[1] for c in calls]


def test_supervised_shared_gplvm_with_pca_init():
    X, Y, l, t = _problem(l=20, m=0, n=0, seed=4)
    Z0 = pca_init(X, Y, 2)
    assert Z0.shape == (20, 2) and np.allclose(Z0.std(axis=0), 1)
    model = train(X, Y, Z0, n_labeled=20, prior=None, max_iter=50)
    assert model.n_x == 0 and model.n_y == 0 and model.info["supervised"]
    assert model.energy < model.info["energy_init"]


def test_pca_init_pads_beyond_the_rank_and_is_deterministic():
    X, Y, l, _ = _problem(l=5, m=0, n=0)
    Z = pca_init(X, Y, 8, random_state=0)
    assert Z.shape == (5, 8)
    assert np.allclose(Z[:, :4].std(axis=0), 1)  # 5 centred rows: rank 4
    assert 0 < np.abs(Z[:, 4:]).max() < 0.1
    assert np.array_equal(Z, pca_init(X, Y, 8, random_state=0))
    with pytest.raises(ValueError, match="Xn and Yn must have the same number of rows"):
        pca_init(X, Y[:4], 2)


def test_train_input_errors():
    X, Y, l, _ = _problem()
    N = X.shape[0] + Y.shape[0] - l
    Z0 = np.zeros((N, 2)) + np.arange(N)[:, None] * 0.1
    with pytest.raises(ValueError, match="Z0 must have .* = 25 rows"):
        train(X, Y, Z0[:-1], n_labeled=l)
    with pytest.raises(ValueError, match="no labelled pairs"):
        train(X, Y, Z0, n_labeled=0)
    Xb = X.copy()
    Xb[1, 1] = np.nan
    with pytest.raises(ValueError, match="Xn_all contains"):
        train(Xb, Y, Z0, n_labeled=l)
    other = build_lle_prior(X[:-1], Y, l, n_neighbors=4)
    with pytest.raises(ValueError, match="prior was built for"):
        train(X, Y, Z0, n_labeled=l, prior=other)
    with pytest.raises(ValueError, match="theta_x_init must be > 0"):
        train(X, Y, Z0, n_labeled=l, theta_x_init=(1, -1, 100))
    with pytest.raises(ValueError, match="theta3_max"):
        train(X, Y, Z0, n_labeled=l, theta3_max=0)
    with pytest.raises(ValueError, match="give exactly one of D"):
        gp_nll(Z0, [1, 1, 100])
