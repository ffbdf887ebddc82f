"""Initial latents: semi-supervised manifold alignment (ALGORITHM.md, "Initialisation" [P: Ham, Lee & Saul 2005]).

H = MᵀM (N, N) is the joint alignment matrix of the LLE prior in which each labelled pair is one vertex.  Its
eigenvectors with the smallest eigenvalues, the constant one skipped, give an embedding in which both spaces'
neighbourhoods are preserved and labelled pairs coincide.  Each of the dz columns is then scaled to unit
variance [C] (the scale the GP kernel initialisation θ = (1, 1, 100) expects).  ``pca_init`` is the start of the
supervised shared GPLVM (no LLE prior).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.linalg as sla
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import eigsh

from ..linalg import single_thread
from ..validation import check_matrix, check_positive_int, check_random_state
from .prior import LLEPrior

__all__ = ["align_init", "pca_init", "check_connected", "DENSE_MAX"]

log = logging.getLogger("usdretarget.model.align")

DENSE_MAX = 1500  # [C] up to this many latents a dense eigh is used; above it shift-invert eigsh


def _describe(prior: LLEPrior, idx: np.ndarray) -> str:
    """Name latents by space and row: 'X_u rows 0-4, 7' / 'Y_u rows ...' (rows of the unlabelled arrays)."""
    l, m = prior.n_labeled, prior.n_x
    parts = []
    for name, lo, hi in (("X_u", l, l + m), ("Y_u", l + m, l + m + prior.n_y)):
        rows = idx[(idx >= lo) & (idx < hi)] - lo
        if rows.size:
            parts.append(f"{name} rows {_ranges(rows)}")
    return "; ".join(parts)


def _ranges(rows: np.ndarray, limit: int = 12) -> str:
    rows = np.sort(rows)
    runs, start, prev = [], rows[0], rows[0]
    for r in rows[1:]:
        if r != prev + 1:
            runs.append((start, prev))
            start = r
        prev = r
    runs.append((start, prev))
    txt = [f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:limit]]
    return ", ".join(txt) + (f", ... ({rows.size} rows)" if len(runs) > limit else "")


def check_connected(prior: LLEPrior) -> int:
    """Check that every latent has a path to a labelled one in the sparsity pattern of H = MᵀM.

    Returns the number of connected components (each containing a labelled latent).  A group of unlabelled
    latents with no labelled member -> ValueError naming its rows (raise n_neighbors or add labels).
    """
    H = prior.H
    n_comp, comp = connected_components(H != 0, directed=False)
    labelled = np.zeros(n_comp, dtype=bool)
    labelled[np.unique(comp[: prior.n_labeled])] = True
    orphans = np.flatnonzero(~labelled)
    if orphans.size:
        groups = [np.flatnonzero(comp == c) for c in orphans]
        groups.sort(key=len, reverse=True)
        desc = " | ".join(_describe(prior, g) for g in groups[:3])
        more = f" (and {len(groups) - 3} more group(s))" if len(groups) > 3 else ""
        raise ValueError(
            f"prior: {sum(len(g) for g in groups)} unlabelled latent(s) in {len(groups)} group(s) have no path to a "
            f"labelled pair: {desc}{more}. Raise n_neighbors or add labelled pairs covering these frames."
        )
    if n_comp > 1:
        log.warning("the LLE graph has %d components (each with labelled pairs); the alignment start is coarse",
                    n_comp)
    return int(n_comp)


@single_thread
def align_init(prior: LLEPrior, latent_dim: int = 8, *, scale: float = 1.0, random_state=None) -> np.ndarray:
    """Initial latents Z0 (N, dz) from the alignment matrix of ``prior``.

    The dz+1 eigenvectors of H with the smallest eigenvalues are computed (dense ``eigh`` for N <= DENSE_MAX,
    shift-invert ``eigsh`` above), the constant direction is projected out, and a Rayleigh-Ritz step in the
    remaining dz-dimensional subspace orders the columns by eigenvalue.  Columns have zero mean and standard
    deviation ``scale`` [C: 1, unit variance]; the sign of each is fixed so that its largest-magnitude entry is
    positive (deterministic).  random_state seeds the start vector of the sparse solver only.

    On the facedata protocol a smaller start (scale 0.25–0.5) reached a lower training energy within the default
    iteration budget (the trained latents end near std 0.2–0.4), with an error indistinguishable from the
    unit-variance start over 8 draws.
    """
    if not isinstance(prior, LLEPrior):
        raise ValueError(f"prior must be an LLEPrior, got {type(prior).__name__}")
    dz = check_positive_int(latent_dim, "latent_dim")
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be finite and > 0, got {scale!r}")
    N = prior.n_latent
    if N < dz + 2:
        raise ValueError(f"latent_dim={dz} needs at least {dz + 2} latent points, the prior has {N}")
    check_connected(prior)
    H = prior.H
    k = dz + 1
    if N <= DENSE_MAX:
        _, V = sla.eigh(H.toarray(), subset_by_index=[0, k - 1], driver="evr")
    else:
        rng = check_random_state(random_state)
        diag_mean = float(H.diagonal().mean()) or 1.0
        _, V = eigsh(H.tocsc(), k=k, sigma=-1e-6 * diag_mean, which="LM", v0=rng.standard_normal(N))
    V = V - V.mean(axis=0, keepdims=True)  # remove the constant direction
    U, s, _ = np.linalg.svd(V, full_matrices=False)
    Q = U[:, :dz]  # orthonormal basis of the projected subspace (rank dz)
    HQ = np.asarray(H @ Q)
    w, R = np.linalg.eigh(Q.T @ HQ)
    Z = Q @ R
    Z -= Z.mean(axis=0, keepdims=True)
    std = Z.std(axis=0)
    std[std == 0] = 1.0
    Z *= float(scale) / std
    big = np.argmax(np.abs(Z), axis=0)
    Z *= np.sign(Z[big, np.arange(dz)])
    log.debug("alignment eigenvalues %s", w)
    return np.ascontiguousarray(Z)


@single_thread
def pca_init(Xn, Yn, latent_dim: int = 8, *, random_state=None) -> np.ndarray:
    """Initial latents for the supervised shared GPLVM: PCA of the joined labelled pairs [C].

    Xn (l, dx), Yn (l, dy) normalised labelled rows.  Each space is divided by the square root of its total
    variance first, so both weigh equally however many columns they have; the first dz principal components
    are scaled to unit variance.  When dz exceeds the rank, the missing columns are small random values
    (std 0.01, ``random_state``) so that the optimiser can grow them.  Returns Z0 (l, dz).
    """
    Xn = check_matrix(Xn, "Xn")
    Yn = check_matrix(Yn, "Yn")
    if Xn.shape[0] != Yn.shape[0]:
        raise ValueError(f"Xn and Yn must have the same number of rows, got {Xn.shape[0]} and {Yn.shape[0]}")
    dz = check_positive_int(latent_dim, "latent_dim")
    blocks = []
    for A in (Xn, Yn):
        A = A - A.mean(axis=0)
        tot = float(np.sum(A * A)) / max(A.shape[0], 1)
        blocks.append(A / np.sqrt(tot) if tot > 0 else A)
    J = np.hstack(blocks)
    U, s, _ = np.linalg.svd(J, full_matrices=False)
    rank = int(np.sum(s > 1e-10 * (s[0] if s.size else 1.0)))
    k = min(dz, rank)
    Z = np.zeros((J.shape[0], dz))
    Z[:, :k] = U[:, :k] * s[:k]
    if k:
        big = np.argmax(np.abs(Z[:, :k]), axis=0)
        Z[:, :k] *= np.sign(Z[big, np.arange(k)])
        Z[:, :k] /= Z[:, :k].std(axis=0)
    if k < dz:
        Z[:, k:] = 0.01 * check_random_state(random_state).standard_normal((J.shape[0], dz - k))
    return Z
