"""Normalisation of one space (ALGORITHM.md, "Normalisation" [P]).

Rows are frames/poses, columns parameters.  The default follows the paper: centre every column, then divide the
whole space by ONE scalar, sqrt of the largest per-column variance [R], so the geometry between columns is kept.
``per_column=True`` [C] divides each column by its own standard deviation instead — real rigs mix units (degrees
next to 0..1 weights) and one scale lets the largest channel drown the rest.

Constant columns (untouched controls, rigid markers) are set aside [C]: the models never see them, and
``inverse_transform`` restores them as their constant value.  A logging warning names them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .validation import check_matrix

__all__ = ["Normalizer", "normalize"]

log = logging.getLogger("usdretarget.model.normalize")


@dataclass
class Normalizer:
    """Affine map between scene units and the normalised units the model works in.

    mean      (d,) column means (the constant value for constant columns), scene units.
    scale     (d,) divisor per column, scene units per normalised unit; all active entries are equal for the
              paper's shared scalar scale.  1.0 on constant columns.
    constant  (d,) bool, columns set aside (never seen by the model).
    names     tuple of d column names, or None.

    ``transform`` keeps only the active columns: (T, d) -> (T, d_active).  NaN entries pass through unchanged
    (masked values are the caller's business).
    """

    mean: np.ndarray
    scale: np.ndarray
    constant: np.ndarray
    names: tuple | None = None

    def __post_init__(self):
        self.mean = np.asarray(self.mean, dtype=np.float64)
        self.scale = np.asarray(self.scale, dtype=np.float64)
        self.constant = np.asarray(self.constant, dtype=bool)
        d = self.mean.shape[0]
        if self.mean.ndim != 1 or self.scale.shape != (d,) or self.constant.shape != (d,):
            raise ValueError(
                f"mean, scale and constant must all have shape (d,), got {self.mean.shape}, "
                f"{self.scale.shape}, {self.constant.shape}"
            )
        if not np.all(np.isfinite(self.scale)) or np.any(self.scale <= 0):
            raise ValueError("scale must be finite and > 0")
        if self.names is not None:
            self.names = tuple(str(n) for n in self.names)
            if len(self.names) != d:
                raise ValueError(f"names must have {d} entries, got {len(self.names)}")

    # -- shape information -------------------------------------------------------------------------------------
    @property
    def n_features(self) -> int:
        """d, the number of columns in scene units."""
        return int(self.mean.shape[0])

    @property
    def active(self) -> np.ndarray:
        """(d,) bool, the columns the model sees."""
        return ~self.constant

    @property
    def n_active(self) -> int:
        return int(self.active.sum())

    @property
    def active_names(self) -> tuple | None:
        if self.names is None:
            return None
        return tuple(n for n, a in zip(self.names, self.active) if a)

    # -- maps --------------------------------------------------------------------------------------------------
    def _check_width(self, X: np.ndarray, width: int, name: str) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 0 or X.shape[-1] != width:
            raise ValueError(f"{name} must have {width} column(s), got shape {X.shape}")
        return X

    def transform(self, X) -> np.ndarray:
        """Scene units (T, d) or (d,) -> normalised active columns (T, d_active) or (d_active,)."""
        X = self._check_width(X, self.n_features, "X")
        a = self.active
        return (X[..., a] - self.mean[a]) / self.scale[a]

    def inverse_transform(self, Xn) -> np.ndarray:
        """Normalised active columns (T, d_active) or (d_active,) -> scene units (T, d), constants restored."""
        Xn = self._check_width(Xn, self.n_active, "Xn")
        out = np.empty(Xn.shape[:-1] + (self.n_features,), dtype=np.float64)
        out[...] = self.mean
        a = self.active
        out[..., a] = Xn * self.scale[a] + self.mean[a]
        return out

    def transform_noise(self, sigma) -> np.ndarray:
        """A noise standard deviation in scene units -> normalised units, (d_active,).

        ``sigma`` is a scalar, a (d,) vector over all columns, or a (d_active,) vector over the active ones.
        """
        s = np.asarray(sigma, dtype=np.float64)
        a = self.active
        if s.ndim == 0:
            s = np.full(self.n_active, float(s))
        elif s.shape == (self.n_features,):
            s = s[a]
        elif s.shape != (self.n_active,):
            raise ValueError(
                f"sigma must be a scalar or have {self.n_features} (all) or {self.n_active} (active) entries, "
                f"got shape {s.shape}"
            )
        return s / self.scale[a]

    def inverse_transform_std(self, std_n) -> np.ndarray:
        """A standard deviation in normalised units (..., d_active) -> scene units (..., d); constant columns 0."""
        std_n = self._check_width(std_n, self.n_active, "std_n")
        out = np.zeros(std_n.shape[:-1] + (self.n_features,), dtype=np.float64)
        out[..., self.active] = std_n * self.scale[self.active]
        return out


def normalize(X, *, per_column: bool = False, names=None, constant_tol: float = 1e-10):
    """Centre and scale one space.  Returns ``(Xn (T, d_active), Normalizer)``.

    X             (T, d) complete training data (NaN/inf -> ValueError naming ``X``), scene units.
    per_column    False: one shared scale, sqrt(max column variance) [P/R]; True: each column by its std [C].
    names         optional d column names (used in the warning about constant columns).
    constant_tol  a column is constant when its std <= constant_tol * max(1, |mean|) [C].
    """
    X = check_matrix(X, "X")
    if names is not None and len(names) != X.shape[1]:
        raise ValueError(f"names must have {X.shape[1]} entries (one per column of X), got {len(names)}")
    mean = X.mean(axis=0)
    std = X.std(axis=0)
    constant = std <= constant_tol * np.maximum(1.0, np.abs(mean))
    if constant.all():
        raise ValueError(f"X: every one of its {X.shape[1]} column(s) is constant; nothing to learn")
    if constant.any():
        idx = np.flatnonzero(constant)
        labels = [str(names[i]) if names is not None else str(i) for i in idx]
        shown = ", ".join(labels[:20]) + (f", ... ({len(labels)} in all)" if len(labels) > 20 else "")
        log.warning("constant column(s) set aside and predicted as their constant: %s", shown)
    scale = np.ones_like(mean)
    if per_column:
        scale[~constant] = std[~constant]
    else:
        scale[~constant] = float(std[~constant].max())
    nz = Normalizer(mean=mean, scale=scale, constant=constant, names=None if names is None else tuple(names))
    return nz.transform(X), nz
