"""Step 1 of the shared GPLVM: normalise each space over its pool [labelled; unlabelled candidates]
(:func:`usdretarget.model.normalize.normalize`: one shared scale per space [P], or per column [C])."""

from __future__ import annotations

import numpy as np

from ..normalize import Normalizer, normalize

__all__ = ["normalize_pools", "Normalizer", "normalize"]


def normalize_pools(X_l, Y_l, X_u=None, Y_u=None, *, per_column_x: bool = False, per_column_y: bool = False,
                    source_names=None, target_names=None):
    """Normalise both spaces over [labelled; unlabelled] rows (X_u / Y_u may be None or have no rows).

    Returns (Xn_pool (l+m0, dx_a), Yn_pool (l+n0, dy_a), Normalizer X, Normalizer Y); labelled rows first."""
    Xpool = X_l if X_u is None else np.vstack([X_l, X_u])
    Ypool = Y_l if Y_u is None else np.vstack([Y_l, Y_u])
    Xn_pool, nx = normalize(Xpool, per_column=per_column_x, names=source_names)
    Yn_pool, ny = normalize(Ypool, per_column=per_column_y, names=target_names)
    return Xn_pool, Yn_pool, nx, ny
