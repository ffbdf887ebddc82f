"""Shared dense linear algebra of the model layer: ONE jittered Cholesky, the inverse from its factor, and the
single-threaded BLAS decorator.

Matrices are symmetric (n, n) float64 (kernel matrices, Hessians).  Never ``inv``: inverses come from the Cholesky
factor (LAPACK ``potri``).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.linalg.lapack as lapack
from threadpoolctl import threadpool_limits

__all__ = ["jitter_cholesky", "inverse_from_cholesky", "single_thread", "JITTER_START", "JITTER_TRIES"]

log = logging.getLogger("usdretarget.model.linalg")

JITTER_START = 1e-10  # first jitter, relative to mean(diag K)
JITTER_TRIES = 10  # retries, the jitter growing ×10 each (GPy's jitchol scheme): up to 1e-1 · mean(diag K)

#: [C] BLAS limited to one thread: the model's small dense products were many times slower multi-threaded on a
#: 2-core machine shared with other work.  Use as a decorator (``@single_thread``).
single_thread = threadpool_limits.wrap(limits=1)


def jitter_cholesky(K: np.ndarray, *, max_tries: int = JITTER_TRIES) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor L of the symmetric matrix K (n, n) (upper triangle zero), with jitter retries.

    Tries K itself, then (GPy style) K + j·I with j = 1e-10 · mean(diag K), ×10 per retry, ``max_tries`` times.
    Returns (L, jitter added: 0.0 when none was needed).  Raises ``np.linalg.LinAlgError`` when K is not finite,
    has a non-positive diagonal, or stays indefinite.  K is not modified.
    """
    K = np.asarray(K, dtype=np.float64)
    c, info = lapack.dpotrf(K, lower=1, clean=1, overwrite_a=0)
    if info == 0:
        if not np.all(np.isfinite(np.diag(c))):  # potrf passes NaN through without complaint
            raise np.linalg.LinAlgError("matrix is not finite: Cholesky impossible")
        return c, 0.0
    diag = np.diag(K)
    if not np.all(np.isfinite(K)) or np.any(diag <= 0):
        raise np.linalg.LinAlgError("matrix is not finite or has a non-positive diagonal: not positive definite")
    jitter = JITTER_START * float(np.mean(diag))
    for _ in range(max_tries):
        Kj = K.copy()
        Kj[np.diag_indices_from(Kj)] += jitter
        c, info = lapack.dpotrf(Kj, lower=1, clean=1, overwrite_a=1)
        if info == 0:
            log.warning("matrix needed %.3g jitter on its diagonal for the Cholesky factor", jitter)
            return c, jitter
        jitter *= 10.0
    raise np.linalg.LinAlgError(f"matrix not positive definite even with jitter {jitter / 10:.3g}")


def inverse_from_cholesky(c: np.ndarray, *, overwrite: bool = False) -> np.ndarray:
    """K⁻¹ (symmetric, full) from the lower Cholesky factor c of K (LAPACK potri); c's upper triangle must be 0."""
    Kinv, info = lapack.dpotri(c, lower=1, overwrite_c=int(overwrite))
    if info != 0:  # pragma: no cover - potri only fails on a singular factor, which potrf excludes
        raise np.linalg.LinAlgError(f"dpotri failed (info={info})")
    diag = Kinv.diagonal().copy()
    Kinv += Kinv.T  # the upper triangle is zero: lower + its transpose, diagonal counted twice
    Kinv[np.diag_indices_from(Kinv)] = diag
    return Kinv
