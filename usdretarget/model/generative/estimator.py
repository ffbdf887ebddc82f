"""``GenerativeEstimator``: the generative family's public estimator (what ``Retargeter()`` returns by default).

fit:     drop the labelled rows from the unlabelled data → ``GenerativeRetargeter.fit`` (standardize_targets →
         fit_pose_prior → marker_pca → channel_weights → fit_map)
map:     map_source (bounded MAP per frame / whole shot) → map_target (un-standardise; Laplace posterior variance
         from the marker weights of the solve)
The latent Z is the standardised target vector (dz = latent_dim_ = number of active target channels).
"""

from __future__ import annotations

import logging
from numbers import Real

import numpy as np

from ..estimator import MappedSource, RetargetEstimator, names_of
from ..normalize import Normalizer
from ..validation import check_frames, check_matrix, check_same_rows, drop_rows
from .blend import blended_frames
from .fit import DEFAULT_NOISE_GRID, DEFAULT_TAU_GRID
from .model import GenerativeRetargeter
from .posing import complete_pose, complete_pose_with_capture
from .source_map import GenerativeSourceMap, map_source
from .target_map import map_target, pose_variance, reconstruct_markers

__all__ = ["GenerativeEstimator", "DEFAULT_TEMPORAL_SIGMA", "GENERATIVE_PARAMS"]

log = logging.getLogger("usdretarget.model.generative")

#: [C] mode="offline": σ_t in standardised target units per second.  Measured on the tuning take `facial`
#: (l = 20, 3 draws, mean RMS; online 0.1111): σ_t = 3 → 0.1138, 10 → 0.1119, 30 → 0.1111, 100 → 0.1111.
#: With these clean markers the smoothing is neutral at best and small σ_t over-smooths; 30 is the smallest neutral.
DEFAULT_TEMPORAL_SIGMA = 30.0
#: This family's own settings -> the GenerativeRetargeter keyword they set (temporal_sigma is a mapping option).
GENERATIVE_PARAMS = {
    "pose_prior_weight": "prior_weight",
    "pose_prior_shrinkage": "prior_shrinkage",
    "range_margin": "range_margin",
    "noise_grid": "noise_grid",
    "tau_grid": "tau_grid",
    "noise": "noise",
    "tau": "tau",
    "channel_weighting": "channel_weighting",
    "blend": "blend",
    "blend_hidden": "blend_hidden",
    "temporal_sigma": None,
}


class GenerativeEstimator(RetargetEstimator):
    """The generative family (Gaussian pose prior, linear marker map, bounded MAP per frame).

    pose_prior_weight=0.5      multiplier of the pose prior's precision.
    pose_prior_shrinkage=0.05  shrinkage of the pose covariance towards I, in [0, 1].
    range_margin=0.0           widening of each channel's seen range (fraction of its width; None: unbounded).
    noise_grid, tau_grid       leave-one-out candidates of σ² (relative to the largest mocap principal variance)
                               and of the ridge penalty λ; the 8 best settings' maps are averaged.
    noise, tau                 fix σ² (scene units²) and λ instead of selecting them (both or neither).
    channel_weighting="range"  "range" or "none" (see ``GenerativeRetargeter``).
    blend=True                 stack a kernel ridge regressor from the markers with the generative poses, per
                               channel by leave-one-out (``generative.blend``; needs at least 3 labels); False:
                               the generative poses alone.
    blend_hidden="fill"        "fill": the regressor reads hidden markers from the generative reconstruction
                               (measured better on occluded frames); "off": such frames keep the generative pose.
    temporal_sigma=30.0        mode="offline": σ_t, standardised target units per second (inf: no temporal term).
    mode="online"              "online": per-frame MAP, hidden markers as their last seen value with a growing
                               variance (causal); "offline": plus the temporal term; "independent": frames alone,
                               hidden markers dropped.
    frame_rate=30.0            frames per second when ``times`` is not given.
    config="generative"        the configuration it was made from (recorded; see ``Retargeter``).
    random_state=None          accepted for a uniform API: the family is deterministic.
    The mapping options (mode, frame_rate, temporal_sigma) are read when mapping.

    Fitted attributes: model_ (GenerativeRetargeter), normalizer_y_ (the target standardisation, with names),
    latent_dim_, n_features_in_, n_targets_, unlabeled_index_x_ / _y_ (rows of the unlabelled data used),
    settings_, source_names_, target_names_, family_ = "generative".
    """

    FAMILY = "generative"
    PARAMS = tuple(GENERATIVE_PARAMS) + ("mode", "frame_rate", "config", "random_state")

    def __init__(self, pose_prior_weight=0.5, pose_prior_shrinkage=0.05, range_margin=0.0,
                 noise_grid=DEFAULT_NOISE_GRID, tau_grid=DEFAULT_TAU_GRID, noise=None, tau=None,
                 channel_weighting="range", blend=True, blend_hidden="fill",
                 temporal_sigma=DEFAULT_TEMPORAL_SIGMA, mode="online", frame_rate=30.0, config="generative",
                 random_state=None):
        self.pose_prior_weight = pose_prior_weight
        self.pose_prior_shrinkage = pose_prior_shrinkage
        self.range_margin = range_margin
        self.noise_grid = noise_grid
        self.tau_grid = tau_grid
        self.noise = noise
        self.tau = tau
        self.channel_weighting = channel_weighting
        self.blend = blend
        self.blend_hidden = blend_hidden
        self.temporal_sigma = temporal_sigma
        self.mode = mode
        self.frame_rate = frame_rate
        self.config = config
        self.random_state = random_state

    def _settings(self) -> dict:
        s = self.get_params()
        self._check_settings(s)
        v = s["temporal_sigma"]
        if isinstance(v, bool) or not isinstance(v, Real) or not v > 0:
            raise ValueError(f"temporal_sigma must be a number > 0 (inf: no temporal term), got {v!r}")
        return s

    # ---- fitting -----------------------------------------------------------------------------------------------
    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None, *, source_names=None, target_names=None,
            labeled_index_x=None, labeled_index_y=None, callback=None, progress=None):
        """Train on labelled pairs X_l (l, dx), Y_l (l, dy) (scene units, complete) and every unlabelled source
        frame (X_unlabeled (m0, dx)) and target pose (Y_unlabeled (n0, dy)) given; rows named by labeled_index_x /
        _y (the labelled frames inside the unlabelled data) are left out of them.  callback is a GPLVM training
        hook (not called).  progress: optional ``progress(done, total)``, called after each batch of left-out pairs
        of the (σ², λ) selection (e.g. a ``usdretarget.progress.Progress`` bar); it only observes."""
        s = self._settings()
        X_l = check_matrix(X_l, "X_l")
        Y_l = check_matrix(Y_l, "Y_l")
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        X_u = None if X_unlabeled is None else check_matrix(X_unlabeled, "X_unlabeled", n_cols=X_l.shape[1], min_rows=0)
        Y_u = None if Y_unlabeled is None else check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=Y_l.shape[1], min_rows=0)
        if callback is not None:
            log.debug("callback is a training hook of the shared GPLVM: the generative family does not call it")
        X_u, ix = drop_rows(X_u, labeled_index_x, "labeled_index_x")
        Y_u, iy = drop_rows(Y_u, labeled_index_y, "labeled_index_y")
        gen = GenerativeRetargeter(frame_rate=float(s["frame_rate"]),
                                   **{g: s[k] for k, g in GENERATIVE_PARAMS.items() if g is not None})
        return self._set_state(gen.fit(X_l, Y_l, X_u, Y_u, progress=progress), source_names, target_names, ix, iy)

    def _set_state(self, gen, source_names, target_names, ix, iy):
        st = gen.standardizer_
        self.model_ = gen
        self.normalizer_y_ = Normalizer(mean=st.mean, scale=st.scale, constant=st.constant, names=target_names)
        self._names = (None if source_names is None else tuple(str(n) for n in source_names), self.normalizer_y_.names)
        self.latent_dim_ = int(st.n_active)
        self.n_features_in_, self.n_targets_ = gen.n_features_in_, gen.n_targets_
        self.unlabeled_index_x_ = np.asarray([] if ix is None else ix, dtype=np.intp)
        self.unlabeled_index_y_ = np.asarray([] if iy is None else iy, dtype=np.intp)
        s = self._settings()
        self.settings_ = {k: v for k, v in s.items() if k != "random_state"}
        self.settings_.update(family="generative", config_name="generative", latent_dim=self.latent_dim_)
        return self

    @classmethod
    def from_model(cls, gen: GenerativeRetargeter, *, source_names=None, target_names=None, unlabeled_index_x=None,
                   unlabeled_index_y=None, **params) -> "GenerativeEstimator":
        """A fitted estimator around a fitted GenerativeRetargeter (e.g. assembled by graph nodes from the fit
        steps); ``params`` are constructor keywords."""
        if not isinstance(gen, GenerativeRetargeter) or not hasattr(gen, "map_"):
            raise ValueError("gen must be a fitted GenerativeRetargeter")
        return cls(**params)._set_state(gen, source_names, target_names, unlabeled_index_x, unlabeled_index_y)

    # ---- mapping -----------------------------------------------------------------------------------------------
    def map_source(self, X, observed=None, times=None, *, progress=None) -> MappedSource:
        """Bounded MAP poses of a shot: X (T, dx) scene units in temporal order (NaN where unobserved), observed
        (T, dx) bool or None (= ~isnan(X)), times (T,) seconds or None.  Returns a MappedSource: Z the
        standardised poses, X_clean = W Z + b (observed markers denoised, missing ones filled), weights the
        precision each marker coordinate had in the solve.  progress: optional ``progress(done, total)`` (see
        ``generative.map_source``; it only observes)."""
        self._check_fitted()
        s = self._settings()
        X, O = check_frames(X, observed, self.n_features_in_)
        if not O.any():
            raise ValueError("observed: nothing is observed in the shot (no active source column has a value)")
        t = self._check_times(times, X.shape[0], s["frame_rate"])
        r = map_source(self.model_, X, O, times_s=t, mode=s["mode"], temporal_sigma=float(s["temporal_sigma"]),
                       progress=progress)
        r = self.model_.blend_source(r, X, O)
        return MappedSource(Z=r.Z, X_clean=r.X, weights=r.weights)

    def map_target(self, Z, return_var: bool = False, return_std: bool = False, *, observed=None):
        """Parameters from standardised poses: Z (T, dz) or a MappedSource -> Y (T, dy) (and the posterior variance
        (T,), standardised units, with return_var; the per-parameter std (T, dy) with return_std).

        The variance is the averaged maps' Laplace posterior, calibrated per channel by leave-one-out; it depends
        only on which markers the poses were
        solved from: a MappedSource carries them (its weights), ``observed`` (T, dx) bool or relative precisions
        gives them for a bare Z (None: every marker)."""
        self._check_fitted()
        weights = observed
        if isinstance(Z, MappedSource):
            Z, weights = Z.Z, (Z.weights if observed is None else observed)
        step = getattr(self.model_, "blend_", None)
        if step is None or not (return_var or return_std):
            return map_target(self.model_, Z, weights, return_var=return_var, return_std=return_std)
        # blended frames: the generative variance scaled per channel by the blend's leave-one-out error ratio
        Y = map_target(self.model_, Z)
        T = Y.shape[0]
        var = pose_variance(self.model_, np.asarray(Z, dtype=np.float64), weights)
        rows = blended_frames(step, weights)
        ratio = np.broadcast_to(step.var_ratio, (T, step.var_ratio.size))
        diag = var * (ratio if rows is None else np.where(rows[:, None], ratio, 1.0))
        out = [Y] + ([diag.mean(axis=1)] if return_var else [])
        if return_std:
            out.append(self.model_.standardizer_.inverse_transform_std(np.sqrt(diag)))
        return tuple(out)

    def complete_pose(self, values, known, *, logvar_weight: float = 1.0, markers=None, marker_weights=None):
        """Posing completion: values (dy,) (read only where known), known (dy,) bool -> y_full (dy,), known values
        kept exactly: the Gaussian pose prior conditioned on the known channels inside the seen range
        (logvar_weight is a GPLVM option); with ``markers`` (dx,) scene units (the frame's capture; NaN or
        marker_weights (dx,) 0 where unused) the frame's bounded MAP with the known channels fixed, then the model's
        blend (if any) as for the run's frame (markers with weight < 1 count as hidden)."""
        self._check_fitted()
        values, known, v = self._pose_inputs(values, known)
        st = self.model_.standardizer_
        if markers is not None:
            x = np.asarray(markers, dtype=np.float64).reshape(-1)
            w = np.isfinite(x).astype(np.float64) if marker_weights is None else np.asarray(marker_weights, float)
            if x.shape != (self.n_features_in_,) or w.shape != x.shape:
                raise ValueError(f"markers must have shape ({self.n_features_in_},), got {x.shape}")
            vn, kn, xo = st.transform(v[None])[0], known[st.active], np.where(w > 0, x, 0.0)
            yn = complete_pose_with_capture(self.model_, vn, kn, xo, w)
            step = getattr(self.model_, "blend_", None)
            if step is not None:  # as the run's frame: the generative pose, then the blend (weights < 1: hidden)
                x_full = np.where(w >= 1.0, xo, reconstruct_markers(self.model_, yn[None])[0])[None]
                rows = blended_frames(step, w[None])
                a = step.alpha * step.regressor.confidence(x_full)[0] * (1.0 if rows is None else float(rows[0]))
                r = step.regressor.predict(x_full)[0]
                # the known channels' generative values that the blend turns into the given ones
                yn = complete_pose_with_capture(self.model_, np.where(kn, (vn - a * r) / (1.0 - a), vn), kn, xo, w)
                res = GenerativeSourceMap(Z=yn[None], X=reconstruct_markers(self.model_, yn[None]), weights=w[None])
                yn = self.model_.blend_source(res, xo[None], (w >= 1.0)[None]).Z[0]
        else:
            yn = complete_pose(self.model_, st.transform(v[None])[0], known[st.active])
        y = st.inverse_transform(yn[None])[0]
        y[known] = values[known]
        return y

    # ---- persistence -------------------------------------------------------------------------------------------
    def to_arrays(self) -> dict:
        """The fitted state as a flat dict of numpy arrays / float / int / str (JSON and USD friendly)."""
        self._check_fitted()
        d = self._header()
        d.update({
            "latent_dim": int(self.latent_dim_),
            "unlabeled_index_x": np.asarray(self.unlabeled_index_x_, dtype=np.int64),
            "unlabeled_index_y": np.asarray(self.unlabeled_index_y_, dtype=np.int64),
        })
        d.update({f"gen.{k}": v for k, v in self.model_.to_arrays().items()})
        for tag, names in (("x", self.source_names_), ("y", self.target_names_)):
            if names is not None:
                d[f"norm_{tag}.names"] = np.array(names, dtype=str)
        return d

    @classmethod
    def _from_arrays(cls, d: dict, params: dict) -> "GenerativeEstimator":
        gen = GenerativeRetargeter.from_arrays({k[4:]: v for k, v in d.items() if k.startswith("gen.")})
        return cls.from_model(gen, source_names=names_of(d, "x"), target_names=names_of(d, "y"),
                              unlabeled_index_x=d["unlabeled_index_x"], unlabeled_index_y=d["unlabeled_index_y"],
                              **params)
