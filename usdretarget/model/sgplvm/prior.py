"""The LLE prior over the shared latents (ALGORITHM.md, "LLE prior over the latents" [P, layout R]).

Latent order everywhere: [labelled | X-only | Y-only], N = l + m + n.  The X-GP sees latents
``x_rows = [0..l) + [l..l+m)`` with data [X_l; X_u]; the Y-GP sees ``y_rows = [0..l) + [l+m..N)`` with [Y_l; Y_u].

Inside each space separately, row i is reconstructed from its k nearest neighbours (Euclidean, in normalised
units) with weights summing to 1 (LLE, Roweis & Saul 2000).  A_X = I − C_X, A_Y = I − C_Y,
M = [A_X S_X; A_Y S_Y] (S selects the latents a space sees), L = MᵀM + I and −log P(Z) = ½ tr(ZᵀLZ) + const.
M and L are scipy.sparse CSR matrices.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..kernel import sq_dists
from ..linalg import single_thread
from ..validation import check_matrix, check_positive_int, check_random_state
from .model import latent_rows

__all__ = ["lle_weights", "select_unlabeled", "select_training_rows", "LLEPrior", "build_lle_prior",
           "nearest_neighbors"]

log = logging.getLogger("usdretarget.model.lle")

_BLOCK = 512  # rows per block of the pairwise-distance computations (memory: _BLOCK x n doubles)


def nearest_neighbors(U: np.ndarray, n_neighbors: int) -> np.ndarray:
    """(n, k) indices of the k nearest other rows of U (n, d), nearest first; ties broken by lower index.

    A row is never its own neighbour; an exact duplicate of it is (at distance 0).
    """
    n = U.shape[0]
    out = np.empty((n, n_neighbors), dtype=np.intp)
    cols = np.arange(n)
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        R2 = sq_dists(U[start:stop], U)
        R2[np.arange(stop - start), cols[start:stop]] = np.inf
        # kk <= n - 1, so the kk smallest never include the row itself (set to inf).  The expansion in sq_dists
        # rounds (duplicates come out at ~1e-16, not 0): screen 2k candidates, then rank them by exact distances.
        kk = min(n - 1, 2 * n_neighbors)
        part = np.argpartition(R2, kk - 1, axis=1)[:, :kk]
        d = ((U[part] - U[start:stop, None, :]) ** 2).sum(axis=2)
        order = np.lexsort((part, d), axis=1)  # by exact distance, then index: deterministic
        out[start:stop] = np.take_along_axis(part, order, axis=1)[:, :n_neighbors]
    return out


@single_thread
def lle_weights(U, n_neighbors: int = 8, reg: float = 1e-3) -> sp.csr_matrix:
    """LLE reconstruction weights C (n, n), CSR: row i holds the weights of its k neighbours, summing to 1.

    U            (n, d) rows of one space (normalised units), complete.
    n_neighbors  k [P: 8]; needs n >= k + 1 rows.
    reg          [C] regulariser: the local Gram G_i gets reg·tr(G_i)·I, or a plain reg·I where tr(G_i) = 0
                 (all neighbours are duplicates of row i); then G_i w = 1 is solved and w normalised.
    The diagonal is zero (a row is never its own neighbour).
    """
    U = check_matrix(U, "U")
    k = check_positive_int(n_neighbors, "n_neighbors")
    n = U.shape[0]
    if n < k + 1:
        raise ValueError(f"U has {n} row(s); n_neighbors={k} needs at least {k + 1}")
    if not np.isfinite(reg) or reg <= 0:
        raise ValueError(f"reg must be finite and > 0, got {reg!r}")
    nbrs = nearest_neighbors(U, k)  # (n, k)
    W = np.empty((n, k))
    for start in range(0, n, _BLOCK):
        stop = min(start + _BLOCK, n)
        Dif = U[nbrs[start:stop]] - U[start:stop, None, :]  # (b, k, d)
        G = np.einsum("bkd,bjd->bkj", Dif, Dif)  # local Gram matrices (b, k, k)
        tr = np.trace(G, axis1=1, axis2=2)
        R = np.where(tr > 0, reg * tr, reg)
        G[:, np.arange(k), np.arange(k)] += R[:, None]
        w = np.linalg.solve(G, np.ones((stop - start, k, 1)))[..., 0]
        W[start:stop] = w / w.sum(axis=1, keepdims=True)
    indptr = np.arange(0, n * k + 1, k)
    C = sp.csr_matrix((W.ravel(), nbrs.ravel(), indptr), shape=(n, n))
    C.sort_indices()
    return C


def _duplicate_of(U: np.ndarray, rows: np.ndarray, ref: np.ndarray, tol: float) -> np.ndarray:
    """bool over ``rows``: U[row] lies within Euclidean distance ``tol`` of some row of ``ref`` (exactly checked)."""
    hit = np.zeros(rows.shape[0], dtype=bool)
    if ref.shape[0] == 0 or rows.shape[0] == 0:
        return hit
    r2 = np.einsum("ij,ij->i", ref, ref)
    for start in range(0, rows.shape[0], _BLOCK):
        blk = U[rows[start : start + _BLOCK]]
        R2 = sq_dists(blk, ref)
        b2 = np.einsum("ij,ij->i", blk, blk)
        # the expansion |a|²+|b|²-2ab loses ~1e-15·(|a|²+|b|²): screen loosely, then verify candidates exactly
        slack = tol * tol + 1e-12 * (b2[:, None] + r2[None, :])
        ii, jj = np.nonzero(R2 <= slack)
        if ii.size:
            exact = np.sqrt(((blk[ii] - ref[jj]) ** 2).sum(axis=1)) <= tol
            hit[start + ii[exact]] = True
    return hit


@single_thread
def select_unlabeled(
    U,
    *,
    n_samples: int = 100,
    exclude=None,
    window: int = 2,
    reference=None,
    dedupe_tol: float = 1e-8,
    method: str = "random",
    random_state=None,
) -> np.ndarray:
    """Choose the unlabelled rows of one space.  Returns sorted int row indices into U.

    U           (T, d) candidate frames/poses (e.g. the whole shot), complete.
    exclude     indices (or a (T,) bool mask) of rows of U that are labelled frames; they and their ± ``window``
                neighbours in time (row order) are removed [P: sequential mocap frames are near-duplicates].
    reference   (l, d) labelled rows: candidates within ``dedupe_tol`` (Euclidean, U's units) of one are removed.
    dedupe_tol  no two selected rows lie within this distance of each other either.
    n_samples   how many to keep [P: 100]; every remaining distinct row when fewer remain (logged).
    method      [C] "random" (default): a uniform draw without replacement (follows the data's density);
                "farthest": farthest-point sampling, started from the row farthest from ``reference`` (or from
                the mean) — spreads the samples evenly over the space, outliers first.
    random_state  int/Generator; the selection is a deterministic function of (U, arguments, random_state).

    Duplicates among the candidates are resolved lazily, in the order of the draw (a candidate is skipped when it
    duplicates one already taken), so the cost is O(n_samples · T · d) rather than O(T² · d); when every
    remaining row is taken, the earliest row of each group of duplicates is the one kept.
    """
    U = check_matrix(U, "U")
    T = U.shape[0]
    n_samples = check_positive_int(n_samples, "n_samples")
    window = check_positive_int(window, "window", minimum=0)
    if method not in ("random", "farthest"):
        raise ValueError(f"method must be 'random' or 'farthest', got {method!r}")
    if not (np.isfinite(dedupe_tol) and dedupe_tol >= 0):
        raise ValueError(f"dedupe_tol must be finite and >= 0, got {dedupe_tol!r}")
    keep = np.ones(T, dtype=bool)
    if exclude is not None:
        ex = np.asarray(exclude)
        if ex.dtype == bool:
            if ex.shape != (T,):
                raise ValueError(f"exclude as a mask must have shape ({T},), got {ex.shape}")
            ex = np.flatnonzero(ex)
        ex = ex.astype(np.intp).ravel()
        if ex.size and (ex.min() < 0 or ex.max() >= T):
            raise ValueError(f"exclude holds row indices outside [0, {T}) of U")
        for off in range(-window, window + 1):
            idx = ex + off
            keep[idx[(idx >= 0) & (idx < T)]] = False
    rows = np.flatnonzero(keep)
    ref = None
    if reference is not None:
        ref = check_matrix(reference, "reference", n_cols=U.shape[1], min_rows=0)
        rows = rows[~_duplicate_of(U, rows, ref, dedupe_tol)]
    if rows.size == 0:
        raise ValueError("U: no unlabelled rows remain after removing labelled frames (± window) and duplicates")
    if method == "farthest":
        chosen = _farthest_points(U, rows, n_samples, ref, dedupe_tol)
    else:
        order = rows if rows.size <= n_samples else check_random_state(random_state).permutation(rows)
        chosen = _take_distinct(U, order, n_samples, dedupe_tol)
    if chosen.size < n_samples:
        log.info("only %d distinct unlabelled row(s) available (n_samples=%d): using them all", chosen.size,
                 n_samples)
    return np.sort(chosen)


def _take_distinct(U: np.ndarray, order: np.ndarray, n_samples: int, tol: float) -> np.ndarray:
    """The first ``n_samples`` rows of ``order`` none of which duplicates an earlier taken one (within tol)."""
    taken: list[np.ndarray] = []
    n_taken = 0
    pos = 0
    while n_taken < n_samples and pos < order.size:
        blk = order[pos : pos + min(max(n_samples - n_taken, 64), 2048)]  # bounded memory per block
        pos += blk.size
        ok = np.ones(blk.size, dtype=bool)
        if n_taken:
            ok &= ~_duplicate_of(U, blk, U[np.concatenate(taken)], tol)
        # within the block: drop a row that duplicates an earlier row of the block
        within = _pairs_within(U[blk], tol)
        for i, j in within:  # i < j; few pairs (only real duplicates)
            if ok[i]:
                ok[j] = False
        good = blk[ok][: n_samples - n_taken]
        taken.append(good)
        n_taken += good.size
    return np.concatenate(taken) if taken else np.empty(0, dtype=np.intp)


def _pairs_within(P: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """Pairs (i, j), i < j, of rows of P within Euclidean distance tol (screened, then checked exactly)."""
    R2 = sq_dists(P, P)
    p2 = np.einsum("ij,ij->i", P, P)
    slack = tol * tol + 1e-12 * (p2[:, None] + p2[None, :])
    ii, jj = np.nonzero(np.triu(R2 <= slack, k=1))
    if ii.size == 0:
        return []
    exact = np.sqrt(((P[ii] - P[jj]) ** 2).sum(axis=1)) <= tol
    return sorted(zip(ii[exact].tolist(), jj[exact].tolist()))


def _farthest_points(U: np.ndarray, rows: np.ndarray, n_samples: int, reference, tol: float) -> np.ndarray:
    """Greedy farthest-point sampling of ``rows``; stops early when every remaining row is within tol of a pick."""
    P = U[rows]
    if reference is not None and len(reference):
        dmin = sq_dists(P, reference).min(axis=1)
    else:
        dmin = sq_dists(P, P.mean(axis=0, keepdims=True))[:, 0]
    p2 = np.einsum("ij,ij->i", P, P)
    chosen = []
    for _ in range(min(n_samples, rows.size)):
        j = int(np.argmax(dmin))
        if chosen and dmin[j] <= tol * tol + 1e-12 * 2.0 * p2[j]:
            break  # everything left duplicates a pick
        chosen.append(j)
        np.minimum(dmin, sq_dists(P, P[j : j + 1])[:, 0], out=dmin)
        dmin[j] = -1.0  # never again
    return rows[np.asarray(chosen, dtype=np.intp)]


@dataclass
class LLEPrior:
    """The sparse LLE prior over N = l + m + n latents in the order [labelled | X-only | Y-only].

    M        (r, N) CSR, r = (l+m) + (l+n): one row per reconstruction constraint, M = [A_X S_X; A_Y S_Y].
    L        (N, N) CSR, MᵀM + I; −log P(Z) = ½ tr(ZᵀLZ) + const, gradient L Z.
    x_rows   (l+m,) int, the latents the X-GP sees; y_rows (l+n,) int, the latents the Y-GP sees.
    """

    M: sp.csr_matrix
    L: sp.csr_matrix
    n_labeled: int
    n_x: int
    n_y: int
    x_rows: np.ndarray
    y_rows: np.ndarray
    n_neighbors: int = 8
    reg: float = 1e-3

    @property
    def n_latent(self) -> int:
        """N = l + m + n."""
        return self.n_labeled + self.n_x + self.n_y

    @property
    def H(self) -> sp.csr_matrix:
        """The joint alignment matrix MᵀM (N, N), CSR (L − I)."""
        return (self.M.T @ self.M).tocsr()

    def energy(self, Z: np.ndarray) -> float:
        """½ tr(ZᵀLZ) for Z (N, dz)."""
        return 0.5 * float(np.sum(Z * (self.L @ Z)))

    def grad(self, Z: np.ndarray) -> np.ndarray:
        """∂/∂Z of ½ tr(ZᵀLZ) = L Z (L is symmetric), (N, dz)."""
        return np.asarray(self.L @ Z)


@single_thread
def build_lle_prior(Xn_all, Yn_all, n_labeled: int, *, n_neighbors: int = 8, reg: float = 1e-3) -> LLEPrior:
    """Build M and L from the two spaces.

    Xn_all  (l+m, dx) = [X_l; X_u], normalised source rows (labelled first).
    Yn_all  (l+n, dy) = [Y_l; Y_u], normalised target rows (labelled first).
    n_labeled  l >= 1, the number of labelled pairs (the first l rows of both arrays).
    """
    Xn_all = check_matrix(Xn_all, "Xn_all")
    Yn_all = check_matrix(Yn_all, "Yn_all")
    l = _check_n_labeled(n_labeled, Xn_all.shape[0], Yn_all.shape[0])
    k = check_positive_int(n_neighbors, "n_neighbors")
    for arr, name in ((Xn_all, "Xn_all"), (Yn_all, "Yn_all")):
        if arr.shape[0] < k + 1:
            raise ValueError(f"{name} has {arr.shape[0]} row(s); n_neighbors={k} needs at least {k + 1}")
    m = Xn_all.shape[0] - l
    n = Yn_all.shape[0] - l
    N = l + m + n
    x_rows, y_rows = latent_rows(l, m, n)
    blocks = []
    for U, rows in ((Xn_all, x_rows), (Yn_all, y_rows)):
        C = lle_weights(U, n_neighbors=k, reg=reg)
        A = (sp.identity(U.shape[0], format="csr") - C).tocoo()
        blocks.append(sp.csr_matrix((A.data, (A.row, rows[A.col])), shape=(U.shape[0], N)))
    M = sp.vstack(blocks, format="csr")
    L = (M.T @ M + sp.identity(N, format="csr")).tocsr()
    L.sum_duplicates()
    L.sort_indices()
    return LLEPrior(M=M, L=L, n_labeled=l, n_x=m, n_y=n, x_rows=x_rows, y_rows=y_rows, n_neighbors=k, reg=reg)


def _check_n_labeled(n_labeled, n_rows_x: int, n_rows_y: int) -> int:
    if isinstance(n_labeled, bool) or not isinstance(n_labeled, (int, np.integer)):
        raise ValueError(f"n_labeled must be an integer, got {n_labeled!r}")
    l = int(n_labeled)
    if l < 1:
        raise ValueError(f"n_labeled must be >= 1 (no labelled pairs), got {l}")
    if l > n_rows_x or l > n_rows_y:
        raise ValueError(
            f"n_labeled={l} exceeds the rows of Xn_all ({n_rows_x}) or Yn_all ({n_rows_y}); "
            "the first n_labeled rows of both must be the labelled pairs"
        )
    return l


def select_training_rows(Xn_pool, Yn_pool, n_labeled: int, *, n_unlabeled: int = 100, labeled_index_x=None,
                         labeled_index_y=None, seeds=(None, None)):
    """The rows the GPs train on: the labelled rows of each normalised pool plus ``select_unlabeled`` draws from its
    unlabelled rows (labelled frames named by labeled_index_x / _y and their neighbours excluded).

    Xn_pool (l+m0, dx_a), Yn_pool (l+n0, dy_a) labelled rows first; seeds: the two draws' random states (X, Y).
    Returns (Xn_all (l+m, dx_a), Yn_all (l+n, dy_a), ix (m,), iy (n,)): ix / iy index the unlabelled rows."""
    l = int(n_labeled)
    picked = []
    for pool, exclude, seed in ((Xn_pool, labeled_index_x, seeds[0]), (Yn_pool, labeled_index_y, seeds[1])):
        if pool.shape[0] > l:
            idx = select_unlabeled(pool[l:], n_samples=n_unlabeled, exclude=exclude, reference=pool[:l],
                                   random_state=seed)
        else:
            idx = np.zeros(0, dtype=np.intp)
        picked.append((np.vstack([pool[:l], pool[l:][idx]]), idx))
    (Xn_all, ix), (Yn_all, iy) = picked
    return Xn_all, Yn_all, ix, iy
