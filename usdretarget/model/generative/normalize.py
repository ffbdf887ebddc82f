"""Step 1 of the generative family: per-channel standardisation of the target, yₙ = (y − mean) / std.

The standardised active channels are the family's latent space.  The result is the shared
:class:`~usdretarget.model.normalize.Normalizer` (per-column scale); constant channels are set aside and restored
as their value.
"""

from __future__ import annotations

import logging

import numpy as np

from ..normalize import Normalizer

__all__ = ["standardize_targets"]

log = logging.getLogger("usdretarget.model.generative")


def standardize_targets(Y_all: np.ndarray, *, constant_tol: float = 1e-10, names=None) -> Normalizer:
    """Fit the standardisation on all target poses Y_all (n, dy): a per-column ``Normalizer`` (the shared
    normaliser with ``per_column=True``, scale = each channel's std).  A channel is constant when its std ≤
    constant_tol × max(1, max |Y_all|) (one threshold for the whole space); ``names``: optional dy column names."""
    mean = Y_all.mean(axis=0)
    std = Y_all.std(axis=0)
    constant = std <= constant_tol * max(1.0, float(np.abs(Y_all).max(initial=0.0)))
    if constant.all():
        raise ValueError("Y: every target channel is constant over the labelled and unlabelled poses")
    if constant.any():
        idx = np.flatnonzero(constant).tolist()
        which = [str(names[i]) for i in idx] if names is not None and len(names) == Y_all.shape[1] else idx
        log.warning("target channel(s) %s are constant over the poses and are kept at their value", which)
    return Normalizer(mean=mean, scale=np.where(constant, 1.0, std), constant=constant, names=names)
