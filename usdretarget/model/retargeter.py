"""``Retargeter(config=...)``: the public entry, a small factory over the two model families.

    Retargeter(random_state=0)                          -> GenerativeEstimator (DEFAULT_CONFIG, measured best)
    Retargeter(config="sgplvm", latent_dim=12)          -> SGPLVMEstimator (our defaults)
    Retargeter(config="paper")                          -> SGPLVMEstimator with PAPER_CONFIG applied
    Retargeter(config={"base": "sgplvm", "latent_dim": 12})   a dict overrides settings of its "base" (default
                                                         DEFAULT_CONFIG)

Every keyword of either family is accepted; one of the other family's settings changed from its default is a
ValueError (it would be silently ignored).  ``Retargeter.load`` / ``from_arrays`` read files of either family, also
those written before the families were separate packages (format_version 1 and 2).  ``isinstance(est, Retargeter)``
holds for both estimators.
"""

from __future__ import annotations

import abc
import inspect
import json

import numpy as np

from .estimator import FORMAT_VERSION, load_npz
from .generative.estimator import DEFAULT_TEMPORAL_SIGMA, GENERATIVE_PARAMS, GenerativeEstimator
from .sgplvm.estimator import GPLVM_PARAMS, SGPLVMEstimator, child_seeds
from .sgplvm.source_map import DEFAULT_SIGMA_T_N

__all__ = ["Retargeter", "FORMAT_VERSION", "PAPER_CONFIG", "DEFAULT_CONFIG", "CONFIGS", "DEFAULT_SIGMA_T_N",
           "DEFAULT_TEMPORAL_SIGMA", "GPLVM_PARAMS", "GENERATIVE_PARAMS", "FAMILIES", "child_seeds"]

#: The configuration ``Retargeter()`` uses (config=None).  "generative" measured best on real data (issue 6:
#: ~0.87 / 0.79 of the best baseline's RMS at 10 / 20 labels against ~1.0 / 0.94 for the shared GPLVM).
DEFAULT_CONFIG = "generative"
#: Named configurations: the generative family, the shared GPLVM with our defaults, the paper-exact GPLVM.
CONFIGS = ("generative", "sgplvm", "paper")
#: The paper-exact configuration (config="paper"): one scale per space, k = 8, dz = 8, 100 unlabelled points per
#: space drawn at random, θ3 effectively unbounded, the causal online filter.
PAPER_CONFIG = {
    "latent_dim": 8,
    "n_neighbors": 8,
    "per_column_x": False,
    "per_column_y": False,
    "n_unlabeled": 100,
    "theta3_max": 1e8,
    "prior_weight": 1.0,
    "mode": "online",
}
#: family name -> its estimator class
FAMILIES = {"generative": GenerativeEstimator, "sgplvm": SGPLVMEstimator}


def _defaults(cls) -> dict:
    return {k: p.default for k, p in inspect.signature(cls.__init__).parameters.items()
            if p.default is not inspect.Parameter.empty}


def resolve_config(config=None, **params):
    """(family, estimator keywords) for ``Retargeter(config=config, **params)``; ValueError naming what is wrong."""
    overrides = {}
    if config is None:
        name = DEFAULT_CONFIG
    elif isinstance(config, str):
        name = config
    elif isinstance(config, dict):
        overrides = dict(config)
        name = overrides.pop("base", DEFAULT_CONFIG)
    else:
        raise ValueError(f"config must be None, one of {CONFIGS} or a dict, got {config!r}")
    if name not in CONFIGS:
        raise ValueError(f"config must be None, one of {CONFIGS} or a dict (its 'base' one of them), got {config!r}")
    family = "generative" if name == "generative" else "sgplvm"
    own, other = FAMILIES[family], FAMILIES["sgplvm" if family == "generative" else "generative"]
    known = set(own.PARAMS) | set(other.PARAMS)
    unknown = sorted(set(params) - known)
    if unknown:
        raise TypeError(f"Retargeter() got unexpected keyword argument(s) {unknown}")
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"config has unknown setting(s) {unknown}")
    s = {**params, **(PAPER_CONFIG if name == "paper" else {}), **overrides}
    other_defaults = _defaults(other)
    foreign = [k for k in other.PARAMS if k in s and k not in own.PARAMS and not _same(s[k], other_defaults[k])]
    if foreign:
        hint = "config='sgplvm' (or 'paper')" if family == "generative" else "config='generative'"
        raise ValueError(f"{', '.join(f'{k}={s[k]!r}' for k in foreign)}: setting(s) of the other model family, not "
                         f"used by config={name!r}; use {hint}, or a config dict with that 'base'")
    kw = {k: v for k, v in s.items() if k in own.PARAMS}
    kw["config"] = name if config is None else config
    return family, kw


class Retargeter(abc.ABC):
    """Semi-supervised facial animation retargeting: ``Retargeter(config=None, **settings)`` returns the estimator of
    the configuration's family (see the module doc; settings in :class:`GenerativeEstimator` and
    :class:`SGPLVMEstimator`).  Both have fit / predict / predict_std / map_source / map_target / complete_pose /
    get_params / set_params / to_arrays / save.  ``DEFAULT_CONFIG`` ("generative") is used when config is None.
    """

    def __new__(cls, config=None, **params):
        family, kw = resolve_config(config, **params)
        return FAMILIES[family](**kw)

    @staticmethod
    def from_arrays(d: dict, *, estimator_class=None):
        """Rebuild a fitted estimator (either family) from ``to_arrays`` output: identical predictions.
        ``estimator_class``: a subclass of the family's estimator to rebuild (e.g. a baseline), else the family's."""
        try:
            version = int(np.asarray(d["format_version"]))
        except KeyError:
            raise ValueError("d has no 'format_version': not a saved Retargeter") from None
        if version > FORMAT_VERSION:
            raise ValueError(f"format_version {version} is newer than this usdretarget understands ({FORMAT_VERSION})")
        family = str(np.asarray(d.get("family", "sgplvm")))
        if family not in FAMILIES:
            raise ValueError(f"d['family'] must be 'sgplvm' or 'generative', got {family!r}")
        params = json.loads(str(np.asarray(d["params_json"])))
        if params.get("config") is None:
            params["config"] = family  # files written before the family packages may record config=None
        # only this family's settings: older files also recorded the other family's (then) defaults, which never
        # applied to this model and may differ from today's defaults
        own = set(FAMILIES[family].PARAMS) if family in FAMILIES else _ALL_PARAMS
        resolved, kw = resolve_config(**{k: v for k, v in params.items() if k in own})
        if resolved != family:
            raise ValueError(f"d: config {params['config']!r} is not of the {family!r} family it was saved as")
        cls = FAMILIES[family]
        if estimator_class is not None and issubclass(estimator_class, cls):
            cls = estimator_class
        return cls._from_arrays(d, kw)

    @staticmethod
    def load(path):
        """Read a model written by ``save`` (an .npz, no pickles)."""
        return Retargeter.from_arrays(load_npz(path))

    @staticmethod
    def from_generative(gen, **kwargs) -> GenerativeEstimator:
        """``GenerativeEstimator.from_model``: a fitted estimator around a fitted GenerativeRetargeter."""
        return GenerativeEstimator.from_model(gen, **kwargs)


Retargeter.__doc__ += "\n" + GenerativeEstimator.__doc__ + "\n" + SGPLVMEstimator.__doc__
_ALL_PARAMS = set(GenerativeEstimator.PARAMS) | set(SGPLVMEstimator.PARAMS)
for _cls in FAMILIES.values():
    Retargeter.register(_cls)


def _same(a, b) -> bool:
    if a is None or b is None or isinstance(a, str) or isinstance(b, str):
        return a is b or (type(a) is type(b) and a == b)
    try:
        return bool(np.array_equal(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)))
    except (TypeError, ValueError):
        return a == b
