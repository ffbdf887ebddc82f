"""The trained model of the generative family: ``GenerativeRetargeter`` chains the family's step functions
(normalize → prior → init → fit) in scikit-learn style and holds what they learnt; it is the ``model_`` of the
family's public estimator (:class:`~usdretarget.model.generative.estimator.GenerativeEstimator`) and can be used
alone (``hidden`` / ``temporal_sigma`` choose the mapping).

Model, in the per-channel standardised target space yₙ = (y − mean) / std:
- pose prior:   yₙ ~ N(m, C), fitted to the unlabelled target poses together with the labelled ones
  (``fit_pose_prior``); every pose also lies inside the range of values seen for each channel (``seen_bounds``);
- markers:      x = W yₙ + b + ε, ε ~ N(0, σ² I) (scene units), the linear map learnt from the labelled pairs in
  the 30 principal axes V of all mocap frames (labelled + unlabelled, ``marker_pca``): W = V B, one ridge
  regression per axis j with penalty λ / v_j (v_j its normalised variance) and a free intercept
  (``fit_linear_map``): the map can only move markers the way the actor's face moves;
- every (σ², λ) of the grid is scored by a batched leave-one-out over the labelled pairs, each left-out pose solved
  by the same bounded MAP used at run time (``loo_select``); the maps of the 8 best settings are averaged and the
  variance is calibrated on the left-out errors (``fit_map``);
- each frame is retargeted as the bounded MAP pose inside the seen range under each map, averaged (``source_map``).

Conventions: rows are frames/poses; markers flatten as X[t, 3m + c] in scene units; times are seconds.
"""

from __future__ import annotations

import logging

import numpy as np

from ..normalize import Normalizer
from ..validation import check_mask, check_matrix, check_same_rows
from .blend import (BLEND_MIN_LABELS, blend_from_arrays, blend_poses, blend_to_arrays, blended_frames, fit_blend,
                    generative_loo_poses)
from .fit import DEFAULT_NOISE_GRID, DEFAULT_TAU_GRID, LinearMap, MapEnsemble, as_ensemble, fit_map
from .init import CHANNEL_WEIGHTINGS, MarkerPCA, channel_weights, marker_pca
from .normalize import standardize_targets
from .prior import PosePrior, fit_pose_prior, pose_bounds
from .source_map import solve_shot
from .target_map import reconstruct_markers

log = logging.getLogger("usdretarget.model.generative")

__all__ = ["GenerativeRetargeter", "assemble_generative"]


class GenerativeRetargeter:
    """Generative linear retargeting with a Gaussian pose prior and bounded MAP per frame (see module doc).

    Hyper-parameters:
      prior_shrinkage  shrinkage of the pose covariance towards I (standardised units), in [0, 1]
      prior_weight     multiplier of the prior precision
      range_margin     widening of each channel's seen range, as a fraction of its width (None: unbounded)
      noise_grid       σ² candidates relative to the largest mocap principal variance (leave-one-out)
      tau_grid         ridge penalty λ candidates of the map (leave-one-out)
      noise, tau       fix σ² (scene units²) and λ instead of selecting (both or neither): one map
      temporal_sigma   None (per-frame, default) or σ_t in standardised target units per second: whole-shot
                       smoothing in predict
      frame_rate       frames per second when predict gets times=None
      hidden           "walk" (default) or "drop": how predict treats hidden markers (see predict)
      channel_weighting "range" (default): the map's prior and the leave-one-out score weight each channel by its
                       unit-free relevance (channel_relevance); "none": every standardised channel alike
      blend            True (default): stack a kernel ridge regressor with the generative poses per channel by
                       leave-one-out (``blend.fit_blend``; skipped with fewer than 3 labels); False: the generative poses alone
      blend_hidden     "fill" (default): the regressor reads hidden markers from the generative reconstruction;
                       "off": frames with a hidden marker keep the generative pose
    Fitted attributes: standardizer_, prior_, lower_, upper_, pca_, map_ (MapEnsemble: the averaged maps and the variance calibration), noise_, tau_ (the best
    setting), loo_scores_, blend_ (BlendStep or None),
    n_features_in_ (dx), n_targets_ (dy).
    """

    def __init__(self, *, prior_shrinkage: float = 0.05, prior_weight: float = 0.5, range_margin: float | None = 0.0,
                 noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, noise: float | None = None,
                 tau: float | None = None, temporal_sigma: float | None = None, frame_rate: float = 30.0,
                 channel_weighting: str = "range", hidden: str = "walk", blend: bool = True,
                 blend_hidden: str = "fill"):
        self.prior_shrinkage = prior_shrinkage
        self.prior_weight = prior_weight
        self.range_margin = range_margin
        self.noise_grid = noise_grid
        self.tau_grid = tau_grid
        self.noise = noise
        self.tau = tau
        self.temporal_sigma = temporal_sigma
        self.frame_rate = frame_rate
        self.channel_weighting = channel_weighting
        self.hidden = hidden
        self.blend = blend
        self.blend_hidden = blend_hidden

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None, *, progress=None) -> "GenerativeRetargeter":
        """X_l (l, dx) labelled mocap frames, Y_l (l, dy) their poses; X_unlabeled (m, dx) more mocap frames
        (shape the map's prior); Y_unlabeled (n, dy) more character poses (shape the pose prior and ranges).
        Chains the steps: standardize_targets → fit_pose_prior / pose_bounds → marker_pca → channel_weights →
        fit_map (loo_select → fit_linear_map).  progress: optional ``progress(done, total)`` over the
        leave-one-out pairs (observes only; see ``fit_map``)."""
        X_l = check_matrix(X_l, "X_l", min_rows=2)
        Y_l = check_matrix(Y_l, "Y_l", min_rows=2)
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        X_all, Y_all = X_l, Y_l
        if X_unlabeled is not None:
            X_all = np.vstack([X_l, check_matrix(X_unlabeled, "X_unlabeled", n_cols=X_l.shape[1])])
        if Y_unlabeled is not None:
            Y_all = np.vstack([Y_l, check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=Y_l.shape[1])])
        if (self.noise is None) != (self.tau is None):
            raise ValueError("noise and tau must be given together (or both left None to select them)")
        if self.channel_weighting not in CHANNEL_WEIGHTINGS:
            raise ValueError(f"channel_weighting must be 'range' or 'none', got {self.channel_weighting!r}")
        self.n_features_in_, self.n_targets_ = X_l.shape[1], Y_l.shape[1]
        self.standardizer_ = std = standardize_targets(Y_all)
        Yn_all, Yn_l = std.transform(Y_all), std.transform(Y_l)
        self.prior_ = fit_pose_prior(Yn_all, shrinkage=self.prior_shrinkage, weight=self.prior_weight)
        self.lower_, self.upper_ = pose_bounds(Yn_all, self.range_margin)
        self.pca_ = marker_pca(X_all)
        self.marker_var_ = X_all.var(axis=0)
        self.relevance_, F, cw = channel_weights(Yn_all, self.channel_weighting)
        self.map_, self.loo_scores_ = fit_map(X_l, Yn_l, self.pca_, self.prior_, self.lower_, self.upper_,
                                              features=F, channel_weights=cw, noise=self.noise, tau=self.tau,
                                              noise_grid=self.noise_grid, tau_grid=self.tau_grid,
                                              progress=progress)
        self.noise_, self.tau_ = self.map_.noise, self.map_.tau
        self.blend_ = None
        if self.blend and X_l.shape[0] < BLEND_MIN_LABELS:
            log.info("blend skipped: it needs at least %d labelled pairs, got %d (generative poses alone)",
                     BLEND_MIN_LABELS, X_l.shape[0])
        elif self.blend:
            self.blend_ = fit_blend(X_l, Yn_l, self.pca_, generative_loo_poses(self, X_l, Yn_l), self.lower_,
                                    self.upper_, channel_weights=cw, hidden=self.blend_hidden)
        return self

    def blend_source(self, res, X, observed):
        """The blend step on a solved shot: res the ``solve_shot`` result (its X the generative reconstruction),
        X (T, dx) the shot's markers (scene units, read where observed), observed (T, dx) bool.  Returns a
        ``GenerativeSourceMap`` with the blended Z (res itself without a blend)."""
        step = getattr(self, "blend_", None)
        if step is None:
            return res
        observed = np.asarray(observed, dtype=bool)
        X_full = np.where(observed, X, res.X)
        rows = blended_frames(step, res.weights)  # a hidden coordinate still trusted fully counts as seen
        Z = blend_poses(step, res.Z, X_full, self.lower_, self.upper_, rows)
        return type(res)(Z=Z, X=res.X, weights=res.weights)

    def _check_X(self, X, observed):
        if not hasattr(self, "map_"):
            raise ValueError("GenerativeRetargeter is not fitted: call fit first")
        X = check_matrix(X, "X", finite=False, n_cols=self.n_features_in_)
        obs = ~np.isnan(X) if observed is None else check_mask(observed, "observed", X.shape)
        if np.any(obs & ~np.isfinite(X)):
            raise ValueError("X holds NaN/inf where observed is True")
        return np.where(obs, X, 0.0), (None if obs.all() else obs)

    def predict(self, X, observed=None, times=None) -> np.ndarray:
        """Target poses (T, dy) for mocap frames X (T, dx) scene units.

        observed (T, dx) bool: coordinates to use (None: ~isnan(X)); masked values are never read.  With
        hidden="walk" (default) a hidden coordinate still counts as its last observed value, with a variance
        growing with the time since (hidden_marker_weights); hidden="drop" ignores it.
        times (T,) seconds (None: consecutive frames at frame_rate): the hidden-marker walk and the temporal term.
        """
        if self.hidden not in ("walk", "drop"):
            raise ValueError(f"hidden must be 'walk' or 'drop', got {self.hidden!r}")
        Xf, obs = self._check_X(X, observed)
        T = Xf.shape[0]
        t = np.arange(T) / self.frame_rate if times is None else np.asarray(times, dtype=np.float64)
        if t.shape != (T,):
            raise ValueError(f"times must have shape ({T},), got {t.shape}")
        if obs is not None and self.hidden == "walk" and T > 1 and np.any(np.diff(t) <= 0):
            raise ValueError("times must be strictly increasing")
        O = np.ones_like(Xf, dtype=bool) if obs is None else obs
        res = solve_shot(self, Xf, O, t, walk=self.hidden == "walk", temporal_sigma=self.temporal_sigma)
        res = self.blend_source(res, Xf, O)
        return self.standardizer_.inverse_transform(res.Z)

    def reconstruct_markers(self, Y) -> np.ndarray:
        """Markers the model expects for poses Y (T, dy): (T, dx) scene units (fills missing markers)."""
        return reconstruct_markers(self, self.standardizer_.transform(np.atleast_2d(np.asarray(Y, dtype=np.float64))))

    # ---- persistence (flat arrays, JSON/USD/npz friendly) -------------------------------------------------------
    _HYPER = ("prior_shrinkage", "prior_weight", "range_margin", "noise_grid", "tau_grid", "noise", "tau",
              "temporal_sigma", "frame_rate", "channel_weighting", "hidden", "blend", "blend_hidden")
    _HYPER_DEFAULTS = {"blend": False, "blend_hidden": "fill"}  # added keys: older dicts load without them

    def to_arrays(self) -> dict:
        """Fitted state as a flat dict of numpy arrays / scalars / strings (``format_version`` included);
        ``GenerativeRetargeter.from_arrays`` rebuilds a model with identical predictions."""
        if not hasattr(self, "map_"):
            raise ValueError("GenerativeRetargeter is not fitted: call fit first")
        d = {"format_version": 1, "model": "generative"}  # ens_* / calib_scale: added keys (older dicts load)
        for k in self._HYPER:
            v = getattr(self, k)
            v = int(v) if k == "blend" else v
            d[f"param_{k}"] = "none" if v is None else (np.asarray(v, dtype=np.float64) if k.endswith("grid") else v)
        std, pr, lm = self.standardizer_, self.prior_, self.map_
        d.update({
            "std_mean": std.mean, "std_scale": std.scale, "std_constant": std.constant,
            "prior_mean": pr.mean, "prior_cov": pr.cov, "prior_precision": pr.precision,
            "lower": self.lower_, "upper": self.upper_,
            "pca_mean": self.pca_.mean, "pca_components": self.pca_.components, "pca_variances": self.pca_.variances,
            "marker_var": self.marker_var_, "relevance": self.relevance_,
            "map_W": lm.W, "map_b": lm.b, "map_noise": lm.noise, "map_tau": lm.tau,
            "ens_W": np.stack([m.W for m in lm.maps]), "ens_b": np.stack([m.b for m in lm.maps]),
            "ens_noise": np.array([m.noise for m in lm.maps]), "ens_tau": np.array([m.tau for m in lm.maps]),
            "ens_weight": np.asarray(lm.weights, dtype=np.float64), "calib_scale": np.asarray(lm.scale),
            "calib_map_weight": float(lm.map_weight),
            "n_features_in": self.n_features_in_, "n_targets": self.n_targets_,
        })
        if lm.design is not None:  # the map's own variance (added keys; older dicts load without it)
            d.update({"calib_design": lm.design, "calib_penalties": lm.penalties})
            if lm.features is not None:
                d["calib_features"] = lm.features
        if getattr(self, "blend_", None) is not None:
            d.update({f"blend_{k}": v for k, v in blend_to_arrays(self.blend_).items()})
        return d

    @classmethod
    def from_arrays(cls, d: dict) -> "GenerativeRetargeter":
        """Inverse of to_arrays."""
        if int(d.get("format_version", 0)) != 1 or str(d.get("model", "")) != "generative":
            raise ValueError("from_arrays: not a generative model (format_version 1) dictionary")

        def param(k):
            if f"param_{k}" not in d:
                return cls._HYPER_DEFAULTS[k]
            v = d[f"param_{k}"]
            if isinstance(v, str) and v == "none" or (isinstance(v, np.ndarray) and v.dtype.kind == "U"
                                                      and str(v) == "none"):
                return None
            if k.endswith("grid"):
                return tuple(np.asarray(v, dtype=np.float64))
            if k in ("channel_weighting", "hidden", "blend_hidden"):
                return str(v)
            if k == "blend":
                return bool(v)
            return float(v)

        m = cls(**{k: param(k) for k in cls._HYPER})
        m.standardizer_ = Normalizer(mean=np.asarray(d["std_mean"]), scale=np.asarray(d["std_scale"]),
                                     constant=np.asarray(d["std_constant"], dtype=bool))
        m.prior_ = PosePrior(mean=np.asarray(d["prior_mean"]), cov=np.asarray(d["prior_cov"]),
                             precision=np.asarray(d["prior_precision"]))
        m.lower_, m.upper_ = np.asarray(d["lower"]), np.asarray(d["upper"])
        m.pca_ = MarkerPCA(mean=np.asarray(d["pca_mean"]), components=np.asarray(d["pca_components"]),
                           variances=np.asarray(d["pca_variances"]))
        m.marker_var_, m.relevance_ = np.asarray(d["marker_var"]), np.asarray(d["relevance"])
        if "ens_W" in d:
            maps = [LinearMap(W=np.asarray(W), b=np.asarray(b), noise=float(nz), tau=float(t))
                    for W, b, nz, t in zip(d["ens_W"], d["ens_b"], d["ens_noise"], d["ens_tau"])]
            m.map_ = MapEnsemble(maps=maps, weights=np.asarray(d["ens_weight"], dtype=np.float64),
                                 scale=np.asarray(d["calib_scale"], dtype=np.float64))
            if "calib_design" in d:
                m.map_.design = np.asarray(d["calib_design"], dtype=np.float64)
                m.map_.penalties = np.asarray(d["calib_penalties"], dtype=np.float64)
                m.map_.map_weight = float(d.get("calib_map_weight", 0.0))
                if "calib_features" in d:
                    m.map_.features = np.asarray(d["calib_features"], dtype=np.float64)
        else:  # written before model averaging: one map, uncalibrated variance
            m.map_ = as_ensemble(LinearMap(W=np.asarray(d["map_W"]), b=np.asarray(d["map_b"]),
                                           noise=float(d["map_noise"]), tau=float(d["map_tau"])))
        m.noise_, m.tau_, m.loo_scores_ = m.map_.noise, m.map_.tau, None
        m.n_features_in_, m.n_targets_ = int(d["n_features_in"]), int(d["n_targets"])
        m.blend_ = blend_from_arrays({k[6:]: v for k, v in d.items() if k.startswith("blend_")}) \
            if "blend_alpha" in d else None
        return m


def assemble_generative(*, standardizer, prior, lower, upper, pca, marker_var, relevance, linear_map,
                        loo_scores=None, **hyper) -> GenerativeRetargeter:
    """A fitted GenerativeRetargeter from the results of its fit steps (the attributes ``fit`` sets), for graphs
    that run the steps one node each; linear_map a MapEnsemble (``fit_map``) or one LinearMap.  ``hyper``: its constructor keywords (prior_shrinkage, prior_weight, ...)."""
    gen = GenerativeRetargeter(**hyper)
    gen.standardizer_, gen.prior_ = standardizer, prior
    gen.lower_, gen.upper_ = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
    gen.pca_, gen.marker_var_, gen.relevance_ = pca, np.asarray(marker_var, dtype=np.float64), relevance
    ens = as_ensemble(linear_map)
    gen.map_, gen.noise_, gen.tau_, gen.loo_scores_ = ens, ens.noise, ens.tau, loo_scores
    gen.n_features_in_, gen.n_targets_ = int(ens.maps[0].W.shape[0]), int(standardizer.mean.shape[0])
    gen.blend_ = None
    return gen
