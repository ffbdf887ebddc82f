"""``Retargeter``: the public estimator, chaining exactly the model's step functions, for two model families.

"generative" (the default, ``DEFAULT_CONFIG``; ``usdretarget.model.generative`` + ``generative_steps``):
  fit:     standardize_targets → fit_pose_prior → seen_bounds → marker_pca → channel_relevance → loo_select →
           fit_linear_map   (``GenerativeRetargeter.fit``)
  predict: generative_map_source (bounded MAP per frame / whole shot) → un-standardise; std from
           posterior_covariance
"sgplvm" / "paper" (the shared GPLVM of Bouaziz & Pauly 2014):
  fit:     normalize (each space) → select_unlabeled (each space) → build_lle_prior → align_init → train
  predict: map_source → map_target (→ inverse normalisation)
Rows are frames/poses, columns parameters; markers flatten as X[t, 3*m + c]; times are seconds.
"""

from __future__ import annotations

import inspect
import json
import logging
from numbers import Integral, Real
from pathlib import Path

import numpy as np

from ._validation import check_array, check_mask, check_matrix, check_positive_int, check_random_state, check_same_rows
from .align import align_init
from .generative import GenerativeRetargeter
from .generative_steps import complete_pose_generative, generative_map_source, posterior_covariance
from .lle import build_lle_prior, select_unlabeled
from .normalize import Normalizer, normalize
from .posing import complete_pose as _complete_pose
from .sgplvm import SharedGPLVM, latent_rows
from .source_map import MODES
from .source_map import map_source as _map_source
from .target_map import map_target as _map_target
from .train import MAX_ITER, train

__all__ = ["Retargeter", "FORMAT_VERSION", "PAPER_CONFIG", "DEFAULT_CONFIG", "CONFIGS", "DEFAULT_SIGMA_T_N",
           "DEFAULT_TEMPORAL_SIGMA", "GPLVM_PARAMS", "GENERATIVE_PARAMS", "child_seeds"]

log = logging.getLogger("usdretarget.model.retargeter")

FORMAT_VERSION = 2  # 2 adds "family" ("sgplvm" | "generative"); 1 (no family: the shared GPLVM) still loads
#: The configuration ``Retargeter()`` uses (config=None).  "generative" measured best on real data (issue 6:
#: ~0.87 / 0.79 of the best baseline's RMS at 10 / 20 labels against ~1.0 / 0.94 for the shared GPLVM).
DEFAULT_CONFIG = "generative"
#: Named configurations: the generative family, the shared GPLVM with our defaults, the paper-exact GPLVM.
CONFIGS = ("generative", "sgplvm", "paper")
#: [C] generative mode="offline": σ_t in standardised target units per second.  Measured on the tuning take
#: `facial` (l = 20, 3 draws, mean RMS; online 0.1111): σ_t = 3 → 0.1138, 10 → 0.1119, 30 → 0.1111, 100 → 0.1111.
#: With these clean markers the smoothing is neutral at best and small σ_t over-smooths; 30 is the smallest neutral.
DEFAULT_TEMPORAL_SIGMA = 30.0
DEFAULT_SIGMA_T_N = 3.0  # [C] temporal smoothness when sigma_t=None: normalised units per second
AUTO_LATENT_DIMS = (2, 3, 4, 6, 8, 10, 12, 16, 20)  # [C] candidates of latent_dim="auto" (capped at l − 2)
AUTO_NEIGHBORS = (5, 8, 12)  # [C] candidates of n_neighbors="auto"
AUTO_FOLDS = 4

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

#: Settings of the shared GPLVM only (an error under the generative family when changed from their default).
GPLVM_PARAMS = ("latent_dim", "n_neighbors", "sigma_c", "sigma_t", "per_column_x", "per_column_y", "n_unlabeled",
                "max_iter", "theta3_max", "prior_weight")
#: Settings of the generative family only -> the GenerativeRetargeter keyword they set (temporal_sigma is ours:
#: it is passed at mapping time, mode="offline").
GENERATIVE_PARAMS = {
    "pose_prior_weight": "prior_weight",
    "pose_prior_shrinkage": "prior_shrinkage",
    "range_margin": "range_margin",
    "noise_grid": "noise_grid",
    "tau_grid": "tau_grid",
    "noise": "noise",
    "tau": "tau",
    "channel_weighting": "channel_weighting",
    "temporal_sigma": None,
}
_GEN_DEFAULTS = {k: p.default for k, p in inspect.signature(GenerativeRetargeter.__init__).parameters.items()
                 if p.default is not inspect.Parameter.empty}

_PARAMS = (
    "latent_dim",
    "n_neighbors",
    "mode",
    "sigma_c",
    "sigma_t",
    "per_column_x",
    "per_column_y",
    "n_unlabeled",
    "max_iter",
    "theta3_max",
    "prior_weight",
    "frame_rate",
    "config",
    "random_state",
) + tuple(GENERATIVE_PARAMS)


def child_seeds(random_state, n: int) -> list[int]:
    """``n`` integer seeds drawn from ``random_state`` (None / int / Generator): the seeds of fit's random steps
    (select_unlabeled X, select_unlabeled Y, align_init, cross-validation folds), in that order."""
    rng = check_random_state(random_state)
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


class Retargeter:
    """Semi-supervised facial animation retargeting, two model families behind one API.

    The default (``DEFAULT_CONFIG`` = "generative", i.e. config=None) is the generative family
    (:mod:`usdretarget.model.generative`): a Gaussian pose prior over per-channel standardised targets fitted to
    the unlabelled poses with the labelled ones, markers as a linear function of the pose with a PCA-shaped prior
    and (σ², τ) chosen by leave-one-out, each frame solved as the bounded MAP inside each channel's seen range.  It
    measured best on real data (issue 6).  config="sgplvm" is the paper's shared GPLVM with an LLE prior (Bouaziz &
    Pauly 2014) with our defaults below, config="paper" its paper-exact settings (``PAPER_CONFIG``); a dict
    overrides individual settings of the configuration named by its optional "base" key (default
    ``DEFAULT_CONFIG``), e.g. ``config={"base": "sgplvm", "latent_dim": 12}``.

    The API means the same for both families.  For the generative family the latent Z of map_source/map_target
    is the standardised target vector (dz = latent_dim_ = number of active target channels, z = (y − mean) /
    std); X_clean is the model's markers W z + b (observed markers denoised, missing ones filled); the variance
    is the Laplace posterior of the per-frame MAP (``generative_steps.posterior_covariance``); complete_pose
    conditions the Gaussian pose prior on the known channels inside the seen range.

    Shared settings:
      mode="online"         "online": causal (GPLVM: causal filter; generative: per-frame MAP, hidden markers
                            as their last seen value with a growing variance), "offline": whole shot (GPLVM
                            smoother; generative: per-frame MAP plus the temporal term of temporal_sigma),
                            "independent": frames alone (generative: hidden markers dropped).
      frame_rate=30.0       frames per second when ``times`` is not given.
      config=None           see above.
      random_state=None     seed of the GPLVM's unlabelled draws, alignment and CV folds (the generative family
                            is deterministic).
    Shared GPLVM settings (``GPLVM_PARAMS``; changing one under the generative family raises at fit):
      latent_dim=8          latent dimension dz; "auto" chooses it by K-fold cross-validation on the labelled
                            pairs (independent-mode mapping, RMS of the held-out targets) from (2, 3, 4, 6, 8,
                            10, 12, 16, 20) (capped at l − 2).
      n_neighbors=8         LLE neighbours k in each space; "auto" chooses it from (5, 8, 12) the same way.
      sigma_c=None          marker noise std in scene units (scalar or (dx,)); None uses the X-GP's own fitted
                            noise std, sqrt(1/θ3_X).
      sigma_t=None          temporal smoothness in scene units per second (scalar or (dx,)); None means 3
                            normalised units per second; inf disables the temporal term.
      per_column_x=False    one shared scale for the source (keeps the marker geometry) [P].
      per_column_y=False    one shared scale for the target [P]; True divides each parameter by its std.
      n_unlabeled=100       unlabelled points drawn per space [P] (all when fewer are given).
      max_iter=200          training L-BFGS-B iterations (MAX_ITER).
      theta3_max=1e4        bound of each GP's noise precision, normalised units [C].
      prior_weight=1.0      weight λ of the LLE prior in the training energy (1 = the paper; "auto" = dx + dy).
    Generative settings (``GENERATIVE_PARAMS``; defaults are ``GenerativeRetargeter``'s; changing one under the
    GPLVM raises at fit):
      pose_prior_weight     multiplier of the pose prior's precision.
      pose_prior_shrinkage  shrinkage of the pose covariance towards I, in [0, 1].
      range_margin          widening of each channel's seen range (fraction of its width; None: unbounded).
      noise_grid, tau_grid  leave-one-out candidates of σ² (relative to the largest mocap variance) and τ.
      noise, tau            fix σ² (scene units²) and τ instead of selecting them (both or neither).
      channel_weighting     "range" or "none" (see ``GenerativeRetargeter``).
      temporal_sigma=30.0   mode="offline": σ_t, standardised target units per second (inf: no temporal term).
    The generative family uses every unlabelled frame/pose given (n_unlabeled is a GPLVM setting); rows named by
    labeled_index_x/_y are left out of them.

    The mapping options (mode, frame_rate, sigma_c, sigma_t, temporal_sigma) are read when mapping, so they can be
    changed on a fitted model (``r.set_params(mode="offline")``); the others take effect at the next ``fit``.

    Fitted attributes: family_ ("generative" or "sgplvm"), model_ (GenerativeRetargeter or SharedGPLVM),
    normalizer_x_, normalizer_y_ (for the generative family: identity on the markers, names only; the target
    standardisation), latent_dim_, n_features_in_, n_targets_, settings_; the GPLVM also unlabeled_index_x_ / _y_,
    prior_ (LLEPrior), Z0_, n_neighbors_, sigma_c_ / sigma_t_ (normalised, per active source column),
    cv_results_ (when "auto" was used).
    """

    def __init__(
        self,
        latent_dim=8,
        n_neighbors=8,
        mode: str = "online",
        sigma_c=None,
        sigma_t=None,
        per_column_x: bool = False,
        per_column_y: bool = False,
        n_unlabeled: int = 100,
        max_iter: int = MAX_ITER,
        theta3_max: float = 1e4,
        prior_weight=1.0,
        frame_rate: float = 30.0,
        config=None,
        random_state=None,
        pose_prior_weight=_GEN_DEFAULTS["prior_weight"],
        pose_prior_shrinkage=_GEN_DEFAULTS["prior_shrinkage"],
        range_margin=_GEN_DEFAULTS["range_margin"],
        noise_grid=_GEN_DEFAULTS["noise_grid"],
        tau_grid=_GEN_DEFAULTS["tau_grid"],
        noise=_GEN_DEFAULTS["noise"],
        tau=_GEN_DEFAULTS["tau"],
        channel_weighting=_GEN_DEFAULTS["channel_weighting"],
        temporal_sigma=DEFAULT_TEMPORAL_SIGMA,
    ):
        self.latent_dim = latent_dim
        self.n_neighbors = n_neighbors
        self.mode = mode
        self.sigma_c = sigma_c
        self.sigma_t = sigma_t
        self.per_column_x = per_column_x
        self.per_column_y = per_column_y
        self.n_unlabeled = n_unlabeled
        self.max_iter = max_iter
        self.theta3_max = theta3_max
        self.prior_weight = prior_weight
        self.frame_rate = frame_rate
        self.config = config
        self.random_state = random_state
        self.pose_prior_weight = pose_prior_weight
        self.pose_prior_shrinkage = pose_prior_shrinkage
        self.range_margin = range_margin
        self.noise_grid = noise_grid
        self.tau_grid = tau_grid
        self.noise = noise
        self.tau = tau
        self.channel_weighting = channel_weighting
        self.temporal_sigma = temporal_sigma

    # ---- scikit-learn style parameter access -------------------------------------------------------------------
    def get_params(self, deep: bool = True) -> dict:
        return {p: getattr(self, p) for p in _PARAMS}

    def set_params(self, **params):
        for k, v in params.items():
            if k not in _PARAMS:
                raise ValueError(f"unknown parameter {k!r} for Retargeter")
            setattr(self, k, v)
        return self

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def _settings(self) -> dict:
        """Constructor values with ``config`` applied, validated; "family" ("generative"/"sgplvm") and "config_name"
        (the named base configuration) added."""
        s = {p: getattr(self, p) for p in _PARAMS if p not in ("config",)}
        cfg, overrides = self.config, {}
        if cfg is None:
            name = DEFAULT_CONFIG
        elif isinstance(cfg, str):
            name = cfg
        elif isinstance(cfg, dict):
            overrides = dict(cfg)
            name = overrides.pop("base", DEFAULT_CONFIG)
        else:
            raise ValueError(f"config must be None, one of {CONFIGS} or a dict, got {cfg!r}")
        if name not in CONFIGS:
            raise ValueError(f"config must be None, one of {CONFIGS} or a dict (its 'base' one of them), got {cfg!r}")
        if name == "paper":
            s.update(PAPER_CONFIG)
        unknown = set(overrides) - set(s)
        if unknown:
            raise ValueError(f"config has unknown setting(s) {sorted(unknown)}")
        s.update(overrides)
        s["family"] = "generative" if name == "generative" else "sgplvm"
        s["config_name"] = name
        if s["mode"] not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {s['mode']!r}")
        if s["latent_dim"] != "auto":
            check_positive_int(s["latent_dim"], "latent_dim")
        if s["n_neighbors"] != "auto":
            check_positive_int(s["n_neighbors"], "n_neighbors")
        check_positive_int(s["n_unlabeled"], "n_unlabeled")
        check_positive_int(s["max_iter"], "max_iter")
        for name in ("theta3_max", "frame_rate"):
            v = s[name]
            if isinstance(v, bool) or not isinstance(v, Real) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        v = s["temporal_sigma"]
        if isinstance(v, bool) or not isinstance(v, Real) or not v > 0:
            raise ValueError(f"temporal_sigma must be a number > 0 (inf: no temporal term), got {v!r}")
        return s

    def _check_family_settings(self, s: dict) -> None:
        """A setting of the other family changed from its default is an error (it would be silently ignored)."""
        defaults = {k: p.default for k, p in inspect.signature(Retargeter.__init__).parameters.items()}
        if s["config_name"] == "paper":
            defaults.update(PAPER_CONFIG)
        foreign = GPLVM_PARAMS if s["family"] == "generative" else tuple(GENERATIVE_PARAMS)
        changed = [k for k in foreign if not _same_value(s[k], defaults[k])]
        if changed:
            other = "config='sgplvm' (or 'paper')" if s["family"] == "generative" else "config='generative'"
            raise ValueError(
                f"{', '.join(f'{k}={s[k]!r}' for k in changed)}: setting(s) of the other model family, not used by "
                f"config={s['config_name']!r}; use {other}, or a config dict with that 'base'"
            )

    # ---- fitting -----------------------------------------------------------------------------------------------
    def fit(
        self,
        X_l,
        Y_l,
        X_unlabeled=None,
        Y_unlabeled=None,
        *,
        source_names=None,
        target_names=None,
        labeled_index_x=None,
        labeled_index_y=None,
        callback=None,
    ):
        """Train on labelled pairs and unlabelled data of each space.

        X_l (l, dx), Y_l (l, dy)      labelled pairs, scene units, complete (NaN/inf -> ValueError).
        X_unlabeled (m0, dx) or None  candidate unlabelled source frames (e.g. the performance), in temporal order.
        Y_unlabeled (n0, dy) or None  candidate unlabelled target poses (existing character animation).
        source_names / target_names   optional column names (kept with the model).
        labeled_index_x / _y          optional row indices of X_unlabeled / Y_unlabeled that ARE the labelled
                                      frames: they and ± 2 neighbours are left out of the unlabelled draw.
        callback                      optional ``callback(iteration, energy)`` passed to ``train``.
        """
        s = self._settings()
        self._check_family_settings(s)
        X_l = check_matrix(X_l, "X_l")
        Y_l = check_matrix(Y_l, "Y_l")
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        X_u = None if X_unlabeled is None else check_matrix(X_unlabeled, "X_unlabeled", n_cols=X_l.shape[1], min_rows=0)
        Y_u = None if Y_unlabeled is None else check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=Y_l.shape[1], min_rows=0)
        if s["family"] == "generative":
            if callback is not None:
                log.debug("callback is a training hook of the shared GPLVM: the generative family does not call it")
            return self._fit_generative(s, X_l, Y_l, X_u, Y_u, source_names, target_names,
                                        labeled_index_x, labeled_index_y)
        seeds = child_seeds(self.random_state, 4)
        latent_dim, n_neighbors = s["latent_dim"], s["n_neighbors"]
        self.cv_results_ = None
        if latent_dim == "auto" or n_neighbors == "auto":
            latent_dim, n_neighbors, self.cv_results_ = self._auto_select(
                s, X_l, Y_l, X_u, Y_u, labeled_index_x, labeled_index_y, seeds
            )
        state = _fit_steps(
            X_l, Y_l, X_u, Y_u,
            latent_dim=latent_dim, n_neighbors=n_neighbors, per_column_x=s["per_column_x"],
            per_column_y=s["per_column_y"], n_unlabeled=s["n_unlabeled"], max_iter=s["max_iter"],
            theta3_max=s["theta3_max"], prior_weight=s["prior_weight"], seeds=seeds, source_names=source_names,
            target_names=target_names, labeled_index_x=labeled_index_x, labeled_index_y=labeled_index_y, callback=callback,
        )
        for k, v in state.items():
            setattr(self, k, v)
        self.latent_dim_ = int(latent_dim)
        self.n_neighbors_ = int(n_neighbors)
        self.settings_ = {k: v for k, v in s.items() if k not in ("random_state",)}
        self.settings_["latent_dim"] = self.latent_dim_
        self.settings_["n_neighbors"] = self.n_neighbors_
        self._resolve_noise(s)
        return self

    def _fit_generative(self, s, X_l, Y_l, X_u, Y_u, source_names, target_names, lix, liy):
        """The generative family's fit (``GenerativeRetargeter.fit``: standardize_targets → fit_pose_prior →
        seen_bounds → marker_pca → channel_relevance → loo_select → fit_linear_map)."""
        X_u, ix = _drop_rows(X_u, lix, "labeled_index_x")
        Y_u, iy = _drop_rows(Y_u, liy, "labeled_index_y")
        gen = GenerativeRetargeter(frame_rate=float(s["frame_rate"]),
                                   **{g: s[k] for k, g in GENERATIVE_PARAMS.items() if g is not None})
        gen.fit(X_l, Y_l, X_u, Y_u)
        self._set_generative_state(gen, source_names, target_names)
        self.unlabeled_index_x_, self.unlabeled_index_y_ = ix, iy
        self.settings_ = {k: v for k, v in s.items() if k != "random_state"}
        self.settings_["latent_dim"] = self.latent_dim_
        return self

    @classmethod
    def from_generative(cls, gen: GenerativeRetargeter, *, source_names=None, target_names=None,
                        unlabeled_index_x=None, unlabeled_index_y=None, **params) -> "Retargeter":
        """A fitted generative-family Retargeter around a fitted GenerativeRetargeter (e.g. assembled by graph
        nodes from the fit steps); ``params`` are Retargeter constructor keywords (mapping options)."""
        if not isinstance(gen, GenerativeRetargeter) or not hasattr(gen, "map_"):
            raise ValueError("gen must be a fitted GenerativeRetargeter")
        r = cls(**params)
        r._set_generative_state(gen, source_names, target_names)
        r.unlabeled_index_x_ = np.asarray([] if unlabeled_index_x is None else unlabeled_index_x, dtype=np.intp)
        r.unlabeled_index_y_ = np.asarray([] if unlabeled_index_y is None else unlabeled_index_y, dtype=np.intp)
        s = r._settings()
        r.settings_ = {k: v for k, v in s.items() if k != "random_state"}
        r.settings_["latent_dim"] = r.latent_dim_
        return r

    def _set_generative_state(self, gen, source_names, target_names):
        dx = gen.n_features_in_
        st = gen.standardizer_
        self.model_ = gen
        self.normalizer_x_ = Normalizer(mean=np.zeros(dx), scale=np.ones(dx), constant=np.zeros(dx, dtype=bool),
                                        names=source_names)
        self.normalizer_y_ = Normalizer(mean=st.mean, scale=st.scale, constant=st.constant, names=target_names)
        self.latent_dim_ = int(np.count_nonzero(st.active))
        self.n_features_in_, self.n_targets_ = dx, gen.n_targets_
        self.prior_ = None
        self.Z0_ = None
        self.cv_results_ = None

    def _resolve_noise(self, s):
        nx = self.normalizer_x_
        if s["sigma_c"] is None:
            self.sigma_c_ = np.full(nx.n_active, float(np.sqrt(1.0 / self.model_.theta_x[2])))
        else:
            self.sigma_c_ = nx.transform_noise(s["sigma_c"])
        if s["sigma_t"] is None:
            self.sigma_t_ = np.full(nx.n_active, DEFAULT_SIGMA_T_N)
        else:
            self.sigma_t_ = nx.transform_noise(s["sigma_t"])  # inf stays inf (no temporal term)
        if np.any(~(self.sigma_c_ > 0)) or np.any(~np.isfinite(self.sigma_c_)):
            raise ValueError("sigma_c must be finite and > 0")
        if np.any(~(self.sigma_t_ > 0)):
            raise ValueError("sigma_t must be > 0 (inf: no temporal term)")

    def _auto_select(self, s, X_l, Y_l, X_u, Y_u, lix, liy, seeds):
        """K-fold CV on the labelled pairs (independent mode): latent_dim first, then n_neighbors."""
        l = X_l.shape[0]
        n_folds = min(AUTO_FOLDS, l)
        if n_folds < 2:
            raise ValueError("latent_dim/n_neighbors='auto' needs at least 2 labelled pairs")
        folds = np.array_split(np.random.default_rng(seeds[3]).permutation(l), n_folds)
        results = {"latent_dim": {}, "n_neighbors": {}}

        def score(dz, k):
            errs = []
            for f in folds:
                train_rows = np.setdiff1d(np.arange(l), f)
                try:
                    st = _fit_steps(
                        X_l[train_rows], Y_l[train_rows], X_u, Y_u, latent_dim=dz, n_neighbors=k,
                        per_column_x=s["per_column_x"], per_column_y=s["per_column_y"],
                        n_unlabeled=s["n_unlabeled"], max_iter=s["max_iter"], theta3_max=s["theta3_max"],
                        prior_weight=s["prior_weight"], seeds=seeds, labeled_index_x=None, labeled_index_y=None,
                    )
                except ValueError as exc:  # e.g. too few rows for k neighbours
                    log.info("auto: latent_dim=%d n_neighbors=%d skipped (%s)", dz, k, exc)
                    return np.inf
                nx, ny = st["normalizer_x_"], st["normalizer_y_"]
                Xn = nx.transform(X_l[f])
                sc = np.full(nx.n_active, float(np.sqrt(1.0 / st["model_"].theta_x[2])))
                r = _map_source(st["model_"], Xn, None, mode="independent", sigma_c=sc, sigma_t=None)
                Yp = ny.inverse_transform(_map_target(st["model_"], r.Z))
                errs.append(np.mean((Yp - Y_l[f]) ** 2))
            return float(np.sqrt(np.mean(errs)))

        k0 = 8 if s["n_neighbors"] == "auto" else int(s["n_neighbors"])
        if s["latent_dim"] == "auto":
            cands = [d for d in AUTO_LATENT_DIMS if d <= max(2, l - 2)] or [AUTO_LATENT_DIMS[0]]
            for dz in cands:
                results["latent_dim"][dz] = score(dz, k0)
            dz_best = min(results["latent_dim"], key=results["latent_dim"].get)
        else:
            dz_best = int(s["latent_dim"])
        if s["n_neighbors"] == "auto":
            for k in AUTO_NEIGHBORS:
                known = k == k0 and dz_best in results["latent_dim"]
                results["n_neighbors"][k] = results["latent_dim"][dz_best] if known else score(dz_best, k)
            k_best = min(results["n_neighbors"], key=results["n_neighbors"].get)
        else:
            k_best = k0
        scores = list(results["latent_dim"].values()) + list(results["n_neighbors"].values())
        if scores and not np.isfinite(min(scores)):
            raise ValueError("latent_dim/n_neighbors='auto': no candidate could be trained on the folds")
        log.info("auto: latent_dim=%d n_neighbors=%d (CV RMS %s)", dz_best, k_best, results)
        return dz_best, k_best, results

    # ---- prediction --------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "model_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet: call fit() or load() first")

    @property
    def family_(self) -> str:
        """"generative" or "sgplvm": the family of the fitted model (decided by ``model_``, so a Retargeter
        assembled from step results or loaded from a file always knows it)."""
        if not hasattr(self, "model_"):
            raise AttributeError("family_: this Retargeter is not fitted yet")
        return "generative" if isinstance(self.model_, GenerativeRetargeter) else "sgplvm"

    @family_.setter
    def family_(self, value) -> None:
        """Accepted for code that assembles a fitted Retargeter attribute by attribute; it must agree with
        ``model_`` when that is set (the family is always derived from it)."""
        if value not in ("generative", "sgplvm"):
            raise ValueError(f"family_ must be 'generative' or 'sgplvm', got {value!r}")
        if hasattr(self, "model_") and value != self.family_:
            raise ValueError(f"family_={value!r} contradicts the fitted model ({type(self.model_).__name__})")

    @property
    def _generative(self) -> bool:
        """True when the fitted model is the generative family (decided by the fitted model, not by config)."""
        self._check_fitted()
        return isinstance(self.model_, GenerativeRetargeter)

    def _source_frames(self, X, observed):
        """Scene-unit frames -> (normalised active frames with NaN where unobserved, active observed mask)."""
        nx = self.normalizer_x_
        X = check_matrix(X, "X", finite=False)
        if X.shape[1] != nx.n_features:
            raise ValueError(f"X must have {nx.n_features} column(s) (the training source width), got shape {X.shape}")
        O = ~np.isnan(X) if observed is None else check_mask(observed, "observed", X.shape)
        Xo = np.where(O, X, nx.mean)  # masked values never read
        bad = O & ~np.isfinite(Xo)
        if bad.any():
            t, c = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"X contains {int(bad.sum())} non-finite value(s) where observed (first at frame {t}, column {c})"
            )
        Oa = O[:, nx.active]
        if not Oa.any():
            raise ValueError("observed: nothing is observed in the shot (no active source column has a value)")
        Xn = nx.transform(Xo)
        return Xn, Oa

    def _check_times(self, times, T, frame_rate):
        if times is None:
            return None if frame_rate is None else np.arange(T) / float(frame_rate)
        times = check_array(times, "times", ndim=1)
        if times.shape[0] != T:
            raise ValueError(f"times must have one entry per frame of X ({T}), got {times.shape[0]}")
        if np.any(np.diff(times) <= 0):
            raise ValueError("times must be strictly increasing (seconds)")
        return times

    def _map_source_result(self, X, observed=None, times=None):
        """GPLVM: SourceMapResult (normalised); generative: GenerativeSourceMap (scene units, standardised Z)."""
        self._check_fitted()
        s = self._settings()  # mapping options are read at call time (they do not change the trained model)
        if self._generative:
            Xn, Oa = self._source_frames(X, observed)  # identity normaliser: scene units, all columns active
            t = self._check_times(times, Xn.shape[0], s["frame_rate"])
            return generative_map_source(self.model_, Xn, Oa, times_s=t, mode=s["mode"],
                                         temporal_sigma=float(s["temporal_sigma"]))
        self._resolve_noise(s)
        Xn, Oa = self._source_frames(X, observed)
        times = self._check_times(times, Xn.shape[0], None)
        return _map_source(
            self.model_, Xn, Oa, times_s=times, mode=s["mode"], sigma_c=self.sigma_c_, sigma_t=self.sigma_t_,
            frame_rate=s["frame_rate"],
        )

    def map_source(self, X, observed=None, times=None):
        """Latents and cleaned markers.  X (T, dx) scene units, frames in temporal order; observed (T, dx) bool or
        None (= ~isnan(X)); times (T,) seconds or None.  Returns (Z (T, dz), X_clean (T, dx) scene units, missing
        coordinates filled, constant columns as their constant).  Generative family: Z = the standardised bounded
        MAP poses (dz = latent_dim_ active target channels), X_clean = W Z + b."""
        r = self._map_source_result(X, observed, times)
        if self._generative:
            return r.Z, r.X
        return r.Z, self.normalizer_x_.inverse_transform(r.X)

    def map_target(self, Z, return_var: bool = False, return_std: bool = False, *, observed=None):
        """Target parameters at latents Z (T, dz): Y (T, dy) scene/parameter units.  return_var adds the
        normalised predictive variance (T,); return_std adds the per-parameter standard deviation (T, dy) in
        parameter units (0 on constant columns).  Returns Y, or a tuple (Y[, var][, std]).

        Generative family: Y un-standardises Z; the variance is the Laplace posterior covariance of the per-frame
        MAP (``posterior_covariance``: exact Hessian of the quadratic objective, bounds and the offline temporal
        term ignored), var = its mean diagonal (standardised units), std = sqrt of its diagonal × each channel's
        scale.  It does not depend on Z, only on which markers were seen: ``observed`` (T, dx) bool, or relative
        precisions, of the markers Z was solved from (None: every marker; ``predict`` passes the frames' own).
        The GPLVM ignores ``observed`` (its variance depends on Z)."""
        self._check_fitted()
        if self._generative:
            return self._map_target_generative(Z, return_var, return_std, observed)
        Yn, var = _map_target(self.model_, Z, return_var=True)
        Y = self.normalizer_y_.inverse_transform(Yn)
        out = [Y]
        if return_var:
            out.append(var)
        if return_std:
            ny = self.normalizer_y_
            std_n = np.broadcast_to(np.sqrt(var)[..., None], np.shape(var) + (ny.n_active,))
            out.append(ny.inverse_transform_std(std_n))
        return out[0] if len(out) == 1 else tuple(out)

    def _map_target_generative(self, Z, return_var, return_std, observed):
        gen = self.model_
        Z = check_matrix(Z, "Z", n_cols=self.latent_dim_, min_rows=0)
        Y = gen.standardizer_.inverse_transform(Z)
        out = [Y]
        if return_var or return_std:
            T = Z.shape[0]
            if observed is None:
                cov = np.broadcast_to(posterior_covariance(gen), (T, self.latent_dim_, self.latent_dim_))
            else:
                w = np.asarray(observed, dtype=np.float64)
                if w.shape != (T, self.n_features_in_):
                    raise ValueError(f"observed must have shape {(T, self.n_features_in_)}, got {w.shape}")
                cov = posterior_covariance(gen, w)
            diag = np.diagonal(cov, axis1=1, axis2=2)
            if return_var:
                out.append(diag.mean(axis=1))
            if return_std:
                out.append(self.normalizer_y_.inverse_transform_std(np.sqrt(diag)))
        return out[0] if len(out) == 1 else tuple(out)

    def predict(self, X, observed=None, times=None, return_std: bool = False):
        """Retarget frames: X (T, dx) scene units in temporal order -> Y (T, dy) target parameters
        (and the per-parameter std (T, dy) with return_std).  observed (T, dx) bool or None (= ~isnan(X));
        times (T,) seconds or None (consecutive frames at frame_rate)."""
        r = self._map_source_result(X, observed, times)
        if self._generative:
            return self.map_target(r.Z, return_std=return_std, observed=r.weights)
        return self.map_target(r.Z, return_std=return_std)

    def predict_std(self, X, observed=None, times=None):
        """Per-parameter predictive standard deviation (T, dy), parameter units."""
        return self.predict(X, observed, times, return_std=True)[1]

    def complete_pose(self, values, known, *, logvar_weight: float = 1.0):
        """Posing completion: values (dy,) scene units (read only where known), known (dy,) bool -> y_full (dy,)
        with the known values kept exactly.  Generative family: the Gaussian pose prior conditioned on the known
        channels, inside each channel's seen range (``complete_pose_generative``; logvar_weight is a GPLVM
        option)."""
        self._check_fitted()
        ny = self.normalizer_y_
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (ny.n_features,):
            raise ValueError(f"values must have shape ({ny.n_features},), got {values.shape}")
        known = check_mask(known, "known", (ny.n_features,))
        v = np.where(known, values, ny.mean)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"values is not finite at known entry {int(np.argmax(~np.isfinite(v)))}")
        if self._generative:
            st = self.model_.standardizer_
            yn = complete_pose_generative(self.model_, st.transform(v[None])[0], known[st.active])
            y = st.inverse_transform(yn[None])[0]
        else:
            pc = _complete_pose(self.model_, ny.transform(v), known[ny.active], logvar_weight=logvar_weight)
            y = ny.inverse_transform(pc.y)
        y[known] = values[known]
        return y

    # ---- persistence -------------------------------------------------------------------------------------------
    def to_arrays(self) -> dict:
        """The fitted state as a flat dict of numpy arrays / float / int / str (JSON and USD friendly)."""
        self._check_fitted()
        if self._generative:
            return self._to_arrays_generative()
        m = self.model_
        d = {
            "format_version": FORMAT_VERSION,
            "class": type(self).__name__,
            "family": "sgplvm",
            "params_json": json.dumps(_jsonable(self.get_params())),
            "settings_json": json.dumps(_jsonable(self.settings_)),
            "latent_dim": int(self.latent_dim_),
            "n_neighbors": int(self.n_neighbors_),
            "sigma_c": np.asarray(self.sigma_c_, dtype=np.float64),
            "sigma_t": np.asarray(self.sigma_t_, dtype=np.float64),
            "model.Z": m.Z,
            "model.X": m.X,
            "model.Y": m.Y,
            "model.theta_x": m.theta_x,
            "model.theta_y": m.theta_y,
            "model.n_labeled": int(m.n_labeled),
            "model.n_x": int(m.n_x),
            "model.n_y": int(m.n_y),
            "model.energy": float(m.energy),
            "model.n_iter": int(m.n_iter),
            "unlabeled_index_x": np.asarray(self.unlabeled_index_x_, dtype=np.int64),
            "unlabeled_index_y": np.asarray(self.unlabeled_index_y_, dtype=np.int64),
        }
        for tag, nz in (("x", self.normalizer_x_), ("y", self.normalizer_y_)):
            d[f"norm_{tag}.mean"] = nz.mean
            d[f"norm_{tag}.scale"] = nz.scale
            d[f"norm_{tag}.constant"] = nz.constant
            if nz.names is not None:
                d[f"norm_{tag}.names"] = np.array(nz.names, dtype=str)
        return d

    @classmethod
    def from_arrays(cls, d: dict) -> "Retargeter":
        """Rebuild a fitted Retargeter from :meth:`to_arrays` output (identical predictions)."""
        try:
            version = int(np.asarray(d["format_version"]))
        except KeyError:
            raise ValueError("d has no 'format_version': not a saved Retargeter") from None
        if version > FORMAT_VERSION:
            raise ValueError(f"format_version {version} is newer than this usdretarget understands ({FORMAT_VERSION})")
        family = str(np.asarray(d.get("family", "sgplvm")))
        if family not in ("sgplvm", "generative"):
            raise ValueError(f"d['family'] must be 'sgplvm' or 'generative', got {family!r}")
        params = json.loads(str(np.asarray(d["params_json"])))
        r = cls(**{k: v for k, v in params.items() if k in _PARAMS})
        r.settings_ = json.loads(str(np.asarray(d["settings_json"])))
        if family == "generative":
            return r._from_arrays_generative(d)
        r.latent_dim_ = int(np.asarray(d["latent_dim"]))
        r.n_neighbors_ = int(np.asarray(d["n_neighbors"]))
        r.sigma_c_ = np.asarray(d["sigma_c"], dtype=np.float64)
        r.sigma_t_ = np.asarray(d["sigma_t"], dtype=np.float64)
        for tag in ("x", "y"):
            names = d.get(f"norm_{tag}.names")
            nz = Normalizer(
                mean=np.asarray(d[f"norm_{tag}.mean"], dtype=np.float64),
                scale=np.asarray(d[f"norm_{tag}.scale"], dtype=np.float64),
                constant=np.asarray(d[f"norm_{tag}.constant"], dtype=bool),
                names=None if names is None else tuple(str(n) for n in np.asarray(names).tolist()),
            )
            setattr(r, f"normalizer_{tag}_", nz)
        l, m, n = (int(np.asarray(d[f"model.{k}"])) for k in ("n_labeled", "n_x", "n_y"))
        x_rows, y_rows = latent_rows(l, m, n)
        r.model_ = SharedGPLVM(
            Z=np.asarray(d["model.Z"]), n_labeled=l, n_x=m, n_y=n, x_rows=x_rows, y_rows=y_rows,
            X=np.asarray(d["model.X"]), Y=np.asarray(d["model.Y"]), theta_x=np.asarray(d["model.theta_x"]),
            theta_y=np.asarray(d["model.theta_y"]), energy=float(np.asarray(d["model.energy"])),
            n_iter=int(np.asarray(d["model.n_iter"])),
        )
        r.unlabeled_index_x_ = np.asarray(d["unlabeled_index_x"], dtype=np.intp)
        r.unlabeled_index_y_ = np.asarray(d["unlabeled_index_y"], dtype=np.intp)
        r.prior_ = None
        r.Z0_ = None
        r.cv_results_ = None
        r.n_features_in_ = r.normalizer_x_.n_features
        r.n_targets_ = r.normalizer_y_.n_features
        return r

    def _to_arrays_generative(self) -> dict:
        d = {
            "format_version": FORMAT_VERSION,
            "class": type(self).__name__,
            "family": "generative",
            "params_json": json.dumps(_jsonable(self.get_params())),
            "settings_json": json.dumps(_jsonable(self.settings_)),
            "latent_dim": int(self.latent_dim_),
            "unlabeled_index_x": np.asarray(self.unlabeled_index_x_, dtype=np.int64),
            "unlabeled_index_y": np.asarray(self.unlabeled_index_y_, dtype=np.int64),
        }
        d.update({f"gen.{k}": v for k, v in self.model_.to_arrays().items()})
        for tag, nz in (("x", self.normalizer_x_), ("y", self.normalizer_y_)):
            if nz.names is not None:
                d[f"norm_{tag}.names"] = np.array(nz.names, dtype=str)
        return d

    def _from_arrays_generative(self, d: dict) -> "Retargeter":
        gen = GenerativeRetargeter.from_arrays({k[4:]: v for k, v in d.items() if k.startswith("gen.")})

        def names(tag):
            v = d.get(f"norm_{tag}.names")
            return None if v is None else tuple(str(n) for n in np.asarray(v).tolist())

        self._set_generative_state(gen, names("x"), names("y"))
        self.unlabeled_index_x_ = np.asarray(d["unlabeled_index_x"], dtype=np.intp)
        self.unlabeled_index_y_ = np.asarray(d["unlabeled_index_y"], dtype=np.intp)
        return self

    def save(self, path) -> Path:
        """Write the fitted model to an .npz file (no pickles).  Returns the path written."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        arrays = {k: np.asarray(v) for k, v in self.to_arrays().items()}
        np.savez(path, **arrays)
        return path

    @classmethod
    def load(cls, path) -> "Retargeter":
        """Read a model written by :meth:`save`."""
        path = Path(path)
        if not path.exists():
            raise ValueError(f"path {str(path)!r} does not exist")
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        return cls.from_arrays(d)


# ------------------------------------------------------------------------------------------------------------------
def _fit_steps(
    X_l, Y_l, X_u, Y_u, *, latent_dim, n_neighbors, per_column_x, per_column_y, n_unlabeled, max_iter,
    theta3_max, seeds, prior_weight=1.0, source_names=None, target_names=None, labeled_index_x=None,
    labeled_index_y=None, callback=None,
) -> dict:
    """The fit chain: normalize → select_unlabeled → build_lle_prior → align_init → train."""
    l = X_l.shape[0]
    Xpool = X_l if X_u is None else np.vstack([X_l, X_u])
    Ypool = Y_l if Y_u is None else np.vstack([Y_l, Y_u])
    Xn_pool, nx = normalize(Xpool, per_column=per_column_x, names=source_names)
    Yn_pool, ny = normalize(Ypool, per_column=per_column_y, names=target_names)
    Xn_l, Yn_l = Xn_pool[:l], Yn_pool[:l]
    if X_u is not None and X_u.shape[0] > 0:
        ix = select_unlabeled(Xn_pool[l:], n_samples=n_unlabeled, exclude=labeled_index_x, reference=Xn_l,
                              random_state=seeds[0])
    else:
        ix = np.zeros(0, dtype=np.intp)
    if Y_u is not None and Y_u.shape[0] > 0:
        iy = select_unlabeled(Yn_pool[l:], n_samples=n_unlabeled, exclude=labeled_index_y, reference=Yn_l,
                              random_state=seeds[1])
    else:
        iy = np.zeros(0, dtype=np.intp)
    Xn_all = np.vstack([Xn_l, Xn_pool[l:][ix]])
    Yn_all = np.vstack([Yn_l, Yn_pool[l:][iy]])
    prior = build_lle_prior(Xn_all, Yn_all, l, n_neighbors=n_neighbors)
    Z0 = align_init(prior, latent_dim, random_state=seeds[2])
    model = train(Xn_all, Yn_all, Z0, n_labeled=l, prior=prior, theta3_max=theta3_max, max_iter=max_iter,
                  callback=callback, prior_weight=prior_weight)
    return {
        "normalizer_x_": nx,
        "normalizer_y_": ny,
        "unlabeled_index_x_": ix,
        "unlabeled_index_y_": iy,
        "prior_": prior,
        "Z0_": Z0,
        "model_": model,
        "n_features_in_": nx.n_features,
        "n_targets_": ny.n_features,
    }


def _drop_rows(U, index, name):
    """U without the rows ``index`` (None when nothing is left) and the kept row indices."""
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


def _same_value(a, b) -> bool:
    if a is None or b is None or isinstance(a, str) or isinstance(b, str):
        return a is b or (type(a) is type(b) and a == b)
    try:
        return bool(np.array_equal(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)))
    except (TypeError, ValueError):
        return a == b


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, (str, bool, Integral, Real)) or obj is None:
        return obj
    if isinstance(obj, np.random.Generator):
        return None  # a Generator cannot be saved; the fitted state does not need it
    return str(obj)
