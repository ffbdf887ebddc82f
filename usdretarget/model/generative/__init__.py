"""The generative family (``Retargeter()``'s default), one file per step:

normalize.py   standardize_targets        per-channel standardisation of the target (a per-column Normalizer)
prior.py       fit_pose_prior, seen_bounds, pose_bounds   Gaussian pose prior and the seen range
init.py        marker_pca, channel_relevance, channel_weights   what shapes the linear map's prior
fit.py         loo_select, fit_linear_map, fit_map   the linear marker map and its (σ², τ)
source_map.py  map_source, solve_frames, smooth_frames, hidden_marker_weights   frames -> bounded MAP poses
target_map.py  map_target, posterior_covariance, reconstruct_markers   poses -> parameters, Laplace variance
posing.py      complete_pose              posing completion
model.py       GenerativeRetargeter (the trained model, usable alone), assemble_generative
estimator.py   GenerativeEstimator        the family's estimator (what Retargeter() returns)
"""

from .estimator import DEFAULT_TEMPORAL_SIGMA, GenerativeEstimator
from .fit import (DEFAULT_NOISE_GRID, DEFAULT_TAU_GRID, LinearMap, MapEnsemble, fit_linear_map, fit_map, loo_predictions,
                  loo_select)
from .init import MarkerPCA, channel_relevance, channel_weights, marker_pca
from .model import GenerativeRetargeter, assemble_generative
from .normalize import standardize_targets
from .posing import complete_pose
from .prior import PosePrior, fit_pose_prior, pose_bounds, seen_bounds
from .source_map import (GENERATIVE_MODES, GenerativeSourceMap, hidden_marker_weights, map_source, smooth_frames,
                         solve_frames, solve_shot)
from .target_map import map_target, posterior_covariance, reconstruct_markers

__all__ = ["DEFAULT_TEMPORAL_SIGMA", "GenerativeEstimator", "DEFAULT_NOISE_GRID", "DEFAULT_TAU_GRID", "LinearMap", "MapEnsemble", "loo_predictions",
           "fit_linear_map", "fit_map", "loo_select", "MarkerPCA", "channel_relevance", "channel_weights",
           "marker_pca", "GenerativeRetargeter", "assemble_generative", "standardize_targets", "complete_pose",
           "PosePrior", "fit_pose_prior", "pose_bounds", "seen_bounds", "GENERATIVE_MODES", "GenerativeSourceMap",
           "hidden_marker_weights", "map_source", "smooth_frames", "solve_frames", "solve_shot", "map_target",
           "posterior_covariance", "reconstruct_markers"]
