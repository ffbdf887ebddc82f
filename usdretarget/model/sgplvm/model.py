"""The trained shared GPLVM: latents, the data each GP sees, the kernel parameters (ALGORITHM.md "Training").

``train()`` (train.py) returns a :class:`SharedGPLVM`; the mappers (source_map, target_map, posing) read it.
Latent order everywhere: ``[labelled | X-only | Y-only]`` (N = n_labeled + n_x + n_y rows of ``Z``).
The X-GP sees latents ``Z[x_rows]`` with data ``X`` = normalised ``[X_l; X_u]``; the Y-GP sees ``Z[y_rows]``
with ``Y`` = normalised ``[Y_l; Y_u]``.  All values are in the normalised units of each space.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["SharedGPLVM", "latent_rows"]


def latent_rows(n_labeled: int, n_x: int, n_y: int) -> tuple[np.ndarray, np.ndarray]:
    """Row indices into Z of the latents each GP sees: x_rows = [0..l) + [l..l+m), y_rows = [0..l) + [l+m..N)."""
    l, m, n = int(n_labeled), int(n_x), int(n_y)
    x_rows = np.arange(l + m, dtype=np.intp)
    y_rows = np.concatenate([np.arange(l, dtype=np.intp), np.arange(l + m, l + m + n, dtype=np.intp)])
    return x_rows, y_rows


@dataclass(eq=False)
class SharedGPLVM:
    """A trained shared GPLVM.

    Z         (N, dz) latent points, rows in the order [labelled | X-only | Y-only].
    n_labeled l labelled pairs; n_x m X-only (unlabelled source) rows; n_y n Y-only (unlabelled target) rows.
    x_rows    (l+m,) int rows of Z the X-GP sees; y_rows (l+n,) int rows of Z the Y-GP sees.
    X         (l+m, dx_a) normalised [X_l; X_u] (active columns only); Y (l+n, dy_a) normalised [Y_l; Y_u].
    theta_x   (3,) X-GP kernel parameters (θ1, θ2, θ3) in natural units; theta_y (3,) likewise.
    energy    final training energy E (NLL_X + NLL_Y + latent prior); n_iter optimiser iterations.
    history   optional per-iteration energies; info optional optimiser details (message, converged, ...).

    ``gp_x`` / ``gp_y`` are cached :class:`~usdretarget.model.gp.GPMap` objects (Cholesky factor computed once).
    Treat the arrays as read-only: the caches are not invalidated if they change.
    """

    Z: np.ndarray
    n_labeled: int
    n_x: int
    n_y: int
    x_rows: np.ndarray
    y_rows: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    theta_x: np.ndarray
    theta_y: np.ndarray
    energy: float = float("nan")
    n_iter: int = 0
    history: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        self.Z = np.asarray(self.Z, dtype=np.float64)
        self.X = np.asarray(self.X, dtype=np.float64)
        self.Y = np.asarray(self.Y, dtype=np.float64)
        self.x_rows = np.asarray(self.x_rows, dtype=np.intp)
        self.y_rows = np.asarray(self.y_rows, dtype=np.intp)
        self.theta_x = np.asarray(self.theta_x, dtype=np.float64).reshape(3)
        self.theta_y = np.asarray(self.theta_y, dtype=np.float64).reshape(3)
        self.n_labeled, self.n_x, self.n_y = int(self.n_labeled), int(self.n_x), int(self.n_y)
        if self.Z.ndim != 2 or self.Z.shape[0] != self.n_labeled + self.n_x + self.n_y:
            N = self.n_labeled + self.n_x + self.n_y
            raise ValueError(f"Z must have n_labeled + n_x + n_y = {N} rows, got shape {self.Z.shape}")
        if self.X.shape[0] != self.x_rows.shape[0]:
            raise ValueError(f"X has {self.X.shape[0]} rows but x_rows has {self.x_rows.shape[0]}")
        if self.Y.shape[0] != self.y_rows.shape[0]:
            raise ValueError(f"Y has {self.Y.shape[0]} rows but y_rows has {self.y_rows.shape[0]}")

    @property
    def latent_dim(self) -> int:
        return int(self.Z.shape[1])

    @property
    def n_latent(self) -> int:
        return int(self.Z.shape[0])

    @cached_property
    def gp_x(self):
        """GPMap of the X-GP: latents Z[x_rows], data X, parameters theta_x."""
        from .gp import GPMap

        return GPMap(self.Z[self.x_rows], self.X, self.theta_x)

    @cached_property
    def gp_y(self):
        """GPMap of the Y-GP: latents Z[y_rows], data Y, parameters theta_y."""
        from .gp import GPMap

        return GPMap(self.Z[self.y_rows], self.Y, self.theta_y)
