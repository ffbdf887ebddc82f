import numpy as np
import pytest
import scipy.sparse as sp

from usdretarget.model.sgplvm.prior import LLEPrior, build_lle_prior, lle_weights, nearest_neighbors, select_unlabeled


def _reference_weights(U, k, reg):
    """Independent reference: brute-force neighbours + the KKT system of the constrained least squares."""
    n = U.shape[0]
    W = np.zeros((n, n))
    for i in range(n):
        d = np.sqrt(((U - U[i]) ** 2).sum(axis=1))
        d[i] = np.inf
        nb = np.lexsort((np.arange(n), d))[:k]
        Dif = U[nb] - U[i]
        G = Dif @ Dif.T
        R = reg * np.trace(G) if np.trace(G) > 0 else reg
        # min ||Dif^T w||^2 + R ||w||^2  s.t. 1^T w = 1
        KKT = np.zeros((k + 1, k + 1))
        KKT[:k, :k] = 2 * (G + R * np.eye(k))
        KKT[:k, k] = 1
        KKT[k, :k] = 1
        rhs = np.zeros(k + 1)
        rhs[k] = 1
        sol = np.linalg.lstsq(KKT, rhs, rcond=None)[0]
        W[i, nb] = sol[:k]
    return W


def test_weights_match_scikit_learn():
    skl = pytest.importorskip("sklearn.manifold._locally_linear")
    rng = np.random.default_rng(0)
    U = rng.normal(size=(80, 6))
    C = lle_weights(U, n_neighbors=8, reg=1e-3)
    R = skl.barycenter_kneighbors_graph(U, 8, reg=1e-3)
    assert sp.issparse(C) and C.format == "csr" and C.shape == (80, 80)
    assert abs(C - R).max() < 1e-10


def test_weights_match_kkt_reference_with_duplicate_rows():
    rng = np.random.default_rng(1)
    base = rng.normal(size=(30, 4))
    # 6 copies of one point: for those rows every neighbour among the first 5 is a duplicate (tr G = 0)
    U = np.vstack([base, np.repeat(base[:1], 6, axis=0)])
    C = lle_weights(U, n_neighbors=5, reg=1e-3).toarray()
    W = _reference_weights(U, 5, 1e-3)
    assert np.allclose(C, W, atol=1e-9)
    assert np.allclose(C.sum(axis=1), 1.0)
    assert np.all(np.diag(C) == 0)
    # a row whose neighbours are all exact copies gets the plain regulariser: equal weights
    assert np.allclose(C[30][C[30] != 0], 0.2)


def test_weights_reconstruct_points_on_a_plane():
    rng = np.random.default_rng(2)
    P = rng.normal(size=(60, 2))
    U = np.c_[P, P @ [0.5, -1.0]]  # a plane in 3-D: exact local reconstruction possible
    C = lle_weights(U, n_neighbors=6, reg=1e-6)
    assert np.abs(U - C @ U).max() < 1e-3


def test_too_few_rows_and_bad_arguments():
    with pytest.raises(ValueError, match="U has 8 row.*n_neighbors=8 needs at least 9"):
        lle_weights(np.random.default_rng(0).normal(size=(8, 3)), n_neighbors=8)
    with pytest.raises(ValueError, match="U contains"):
        lle_weights(np.full((20, 2), np.nan))
    with pytest.raises(ValueError, match="reg"):
        lle_weights(np.random.default_rng(0).normal(size=(20, 3)), reg=0.0)
    with pytest.raises(ValueError, match="n_neighbors"):
        lle_weights(np.random.default_rng(0).normal(size=(20, 3)), n_neighbors=0)


def test_nearest_neighbors_excludes_self_keeps_duplicates():
    U = np.array([[0.0], [0.0], [1.0], [3.0]])
    nb = nearest_neighbors(U, 2)
    assert nb[0].tolist() == [1, 2] and nb[1].tolist() == [0, 2] and nb[3].tolist() == [2, 0]


# ---------------------------------------------------------------------------------------------- selection
def _shot(T=300, d=5, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(T, d)), axis=0)


def test_select_removes_labelled_window_and_duplicates():
    U = _shot()
    U[200] = U[100]  # a duplicate of the labelled frame 100 elsewhere in the shot
    U[250] = U[50]  # a duplicate pair among candidates: 50 is kept, 250 dropped
    U[251] = U[50] + 1e-10  # within dedupe_tol
    exclude = [10, 100]
    idx = select_unlabeled(U, n_samples=1000, exclude=exclude, window=2, reference=U[exclude])
    gone = {8, 9, 10, 11, 12, 98, 99, 100, 101, 102, 200, 250, 251}
    assert gone.isdisjoint(idx.tolist())
    assert set(range(300)) - gone == set(idx.tolist())
    assert np.all(np.diff(idx) > 0)


def test_subsample_never_returns_duplicates():
    rng = np.random.default_rng(3)
    base = rng.normal(size=(40, 4))
    U = np.vstack([base, base, base[:10] + 1e-11])  # every row three or two times
    ref = base[:5]
    for method in ("random", "farthest"):
        idx = select_unlabeled(U, n_samples=30, reference=ref, method=method, random_state=1)
        assert idx.size == 30
        P = U[idx]
        d = np.sqrt(((P[:, None] - P[None]) ** 2).sum(-1)) + np.eye(30)
        assert d.min() > 1e-6  # pairwise distinct
        assert np.sqrt(((P[:, None] - ref[None]) ** 2).sum(-1)).min() > 1e-6  # no copy of a labelled row
    # asking for more than there are distinct rows returns each distinct row once
    for method in ("random", "farthest"):
        idx = select_unlabeled(U, n_samples=100, reference=ref, method=method, random_state=1)
        assert idx.size == 35


def test_select_is_deterministic_and_sized():
    U = _shot()
    a = select_unlabeled(U, n_samples=40, exclude=[5], random_state=7)
    b = select_unlabeled(U, n_samples=40, exclude=[5], random_state=7)
    c = select_unlabeled(U, n_samples=40, exclude=[5], random_state=8)
    assert a.size == 40 and np.array_equal(a, b) and not np.array_equal(a, c)
    f1 = select_unlabeled(U, n_samples=40, method="farthest", reference=U[:3])
    f2 = select_unlabeled(U, n_samples=40, method="farthest", reference=U[:3])
    assert f1.size == 40 and np.array_equal(f1, f2)


def test_farthest_point_sampling_spreads_out():
    U = _shot(T=400, d=3)
    fps = select_unlabeled(U, n_samples=30, method="farthest")
    rnd = select_unlabeled(U, n_samples=30, method="random", random_state=0)

    def coverage(idx):  # the largest distance from any frame to its nearest sample
        d = ((U[:, None, :] - U[None, idx, :]) ** 2).sum(-1)
        return np.sqrt(d.min(axis=1)).max()

    assert coverage(fps) < coverage(rnd)


def test_select_errors():
    U = _shot(T=10)
    with pytest.raises(ValueError, match="no unlabelled rows remain"):
        select_unlabeled(U, exclude=[2, 7], window=3)
    with pytest.raises(ValueError, match="exclude"):
        select_unlabeled(U, exclude=[10])
    with pytest.raises(ValueError, match="method"):
        select_unlabeled(U, method="kmeans")
    with pytest.raises(ValueError, match="reference must have 5 column"):
        select_unlabeled(U, reference=np.zeros((1, 3)))


# ---------------------------------------------------------------------------------------------- prior
def test_prior_layout():
    rng = np.random.default_rng(3)
    l, m, n = 6, 20, 15
    Xa, Ya = rng.normal(size=(l + m, 7)), rng.normal(size=(l + n, 4))
    p = build_lle_prior(Xa, Ya, l, n_neighbors=5)
    N = l + m + n
    assert isinstance(p, LLEPrior) and p.n_latent == N
    assert p.M.format == "csr" and p.L.format == "csr"
    assert p.M.shape == (l + m + l + n, N) and p.L.shape == (N, N)
    assert p.x_rows.tolist() == list(range(l + m))
    assert p.y_rows.tolist() == list(range(l)) + list(range(l + m, N))
    Cx = lle_weights(Xa, 5).toarray()
    Cy = lle_weights(Ya, 5).toarray()
    Z = rng.normal(size=(N, 3))
    MZ = p.M @ Z
    assert np.allclose(MZ[: l + m], Z[p.x_rows] - Cx @ Z[p.x_rows])
    assert np.allclose(MZ[l + m :], Z[p.y_rows] - Cy @ Z[p.y_rows])
    L = p.L.toarray()
    assert np.allclose(L, p.M.toarray().T @ p.M.toarray() + np.eye(N))
    assert np.allclose(p.H @ np.ones(N), 0, atol=1e-12)  # rows of A sum to zero
    assert np.isclose(p.energy(Z), 0.5 * np.trace(Z.T @ L @ Z))
    assert np.allclose(p.grad(Z), L @ Z)
    assert p.L.nnz < 0.5 * N * N  # kept sparse


def test_prior_errors():
    rng = np.random.default_rng(4)
    Xa, Ya = rng.normal(size=(20, 3)), rng.normal(size=(20, 2))
    with pytest.raises(ValueError, match="no labelled pairs"):
        build_lle_prior(Xa, Ya, 0)
    with pytest.raises(ValueError, match="Yn_all has 8 row.*needs at least 9"):
        build_lle_prior(Xa, Ya[:8], 5)
    with pytest.raises(ValueError, match="n_labeled=30 exceeds"):
        build_lle_prior(Xa, Ya, 30)
    Xa[0, 0] = np.inf
    with pytest.raises(ValueError, match="Xn_all contains"):
        build_lle_prior(Xa, Ya, 5)
