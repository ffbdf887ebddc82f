"""Input checks shared by the model layer (scikit-learn ``check_array`` style).

Every helper takes the *name* of the argument it checks and raises a plain ``ValueError`` whose message names it,
so a caller several layers up can tell which input was at fault.  Arrays come back as C-contiguous float64 copies
only when a conversion is needed (``np.asarray`` semantics otherwise).
"""

from __future__ import annotations

from numbers import Integral

import numpy as np

__all__ = [
    "check_array",
    "check_finite",
    "check_matrix",
    "check_vector",
    "check_same_rows",
    "check_positive_int",
    "check_mask",
    "check_frames",
    "drop_rows",
    "check_random_state",
]


def check_finite(a: np.ndarray, name: str) -> None:
    """Raise ``ValueError`` naming ``name`` (and the first bad row/column) if ``a`` holds NaN or inf."""
    bad = ~np.isfinite(a)
    if bad.any():
        where = tuple(int(i) for i in np.argwhere(bad)[0])
        kind = "NaN" if np.isnan(a[where]) else "inf"
        n_bad = int(bad.sum())
        raise ValueError(f"{name} contains {n_bad} non-finite value(s) ({kind} first at index {where})")


def check_array(
    a,
    name: str,
    *,
    ndim: int | None = 2,
    finite: bool = True,
    min_rows: int | None = None,
    n_cols: int | None = None,
    dtype=np.float64,
) -> np.ndarray:
    """Convert ``a`` to an array of ``dtype`` and check it.

    ndim      required number of dimensions (None: any).
    finite    NaN/inf is an error.
    min_rows  required minimum length of axis 0.
    n_cols    required length of axis 1 (2-D arrays).
    """
    try:
        arr = np.asarray(a, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} could not be converted to a {np.dtype(dtype).name} array: {exc}") from None
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if min_rows is not None and (arr.ndim == 0 or arr.shape[0] < min_rows):
        n = 0 if arr.ndim == 0 else arr.shape[0]
        raise ValueError(f"{name} needs at least {min_rows} row(s), got {n}")
    if n_cols is not None and (arr.ndim < 2 or arr.shape[1] != n_cols):
        raise ValueError(f"{name} must have {n_cols} column(s), got shape {arr.shape}")
    if finite and np.issubdtype(arr.dtype, np.floating):
        check_finite(arr, name)
    return arr


def check_matrix(a, name: str, *, finite: bool = True, min_rows: int | None = 1, n_cols: int | None = None):
    """2-D float64 array (rows are frames/poses, columns parameters) with at least ``min_rows`` rows and 1 column."""
    arr = check_array(a, name, ndim=2, finite=finite, min_rows=min_rows, n_cols=n_cols)
    if arr.shape[1] == 0:
        raise ValueError(f"{name} has no columns (shape {arr.shape})")
    return arr


def check_vector(a, name: str, *, size: int | None = None, finite: bool = True) -> np.ndarray:
    """1-D float64 array, optionally of length ``size``."""
    arr = check_array(a, name, ndim=1, finite=finite)
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have length {size}, got {arr.shape[0]}")
    return arr


def check_same_rows(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    """Raise ``ValueError`` naming both arguments if their row counts differ."""
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{name_a} and {name_b} must have the same number of rows, got {a.shape[0]} and {b.shape[0]}")


def check_positive_int(value, name: str, *, minimum: int = 1) -> int:
    """An integer ``>= minimum`` (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_mask(mask, name: str, shape: tuple[int, ...]) -> np.ndarray:
    """Boolean array of exactly ``shape`` (e.g. an ``observed`` mask)."""
    arr = np.asarray(mask)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    if arr.dtype != bool:
        if not (np.issubdtype(arr.dtype, np.integer) and np.isin(arr, (0, 1)).all()):
            raise ValueError(f"{name} must be a boolean mask, got dtype {arr.dtype}")
        arr = arr.astype(bool)
    return arr


def check_frames(X, observed, n_features: int, name: str = "X"):
    """Frames of a shot: X (T, n_features) float64 with NaN allowed where unobserved, observed (T, n_features) bool
    or None (= ~isnan(X)).  Returns (X, observed); NaN/inf where observed -> ValueError naming frame and column."""
    X = check_matrix(X, name, finite=False)
    if X.shape[1] != n_features:
        raise ValueError(f"{name} must have {n_features} column(s) (the training source width), got shape {X.shape}")
    O = ~np.isnan(X) if observed is None else check_mask(observed, "observed", X.shape)
    bad = O & ~np.isfinite(X)
    if bad.any():
        t, c = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite value(s) where observed (first at frame {t}, column {c})"
        )
    return X, O


def check_random_state(random_state) -> np.random.Generator:
    """``None`` / int seed / ``Generator`` -> ``np.random.Generator`` (a fixed int gives reproducible results)."""
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None or (isinstance(random_state, Integral) and not isinstance(random_state, bool)):
        return np.random.default_rng(random_state)
    if isinstance(random_state, np.random.RandomState):
        return np.random.default_rng(random_state.randint(0, 2**31 - 1))
    raise ValueError(f"random_state must be None, an int or a numpy Generator, got {random_state!r}")


def drop_rows(U, index, name: str):
    """U (n, d) without the rows ``index`` (e.g. the labelled frames inside the unlabelled data): returns (the kept
    rows, or None when nothing is left or U is None; the kept row indices (k,)).  Indices outside [0, n) -> ValueError
    naming ``name``."""
    if U is None:
        return None, np.zeros(0, dtype=np.intp)
    keep = np.ones(U.shape[0], dtype=bool)
    if index is not None:
        idx = np.asarray(index).reshape(-1)
        if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= U.shape[0]):
            raise ValueError(f"{name} must hold row indices in [0, {U.shape[0]})")
        keep[idx] = False
    kept = np.flatnonzero(keep)
    return (U[kept] if kept.size else None), kept
