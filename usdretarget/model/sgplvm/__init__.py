"""The shared GPLVM family (Bouaziz & Pauly 2014), one file per step:

normalize.py   normalize_pools            each space centred and scaled over [labelled; unlabelled]
prior.py       select_training_rows, select_unlabeled, build_lle_prior   the unlabelled rows and the LLE prior
init.py        align_init, pca_init       the initial latents
train.py       train                      the exact-GP shared GPLVM (L-BFGS-B)
source_map.py  source_frames, resolve_noise, map_source   frames -> latents and cleaned markers
target_map.py  map_target                 latents -> parameters and variance
posing.py      complete_pose              posing completion
model.py       SharedGPLVM (the trained model), gp.py GPMap (one conditioned GP)
estimator.py   SGPLVMEstimator            the family's estimator (what Retargeter(config="sgplvm") returns)
"""

from .estimator import SGPLVMEstimator, auto_select, child_seeds, fit_chain
from .gp import GPMap
from .init import align_init, pca_init
from .model import SharedGPLVM, latent_rows
from .normalize import normalize_pools
from .posing import PoseCompletion, complete_pose
from .prior import LLEPrior, build_lle_prior, lle_weights, select_training_rows, select_unlabeled
from .source_map import SourceMapResult, map_source, resolve_noise, source_frames
from .target_map import map_target
from .train import MAX_ITER, train

__all__ = ["SGPLVMEstimator", "auto_select", "child_seeds", "fit_chain", "GPMap", "align_init", "pca_init",
           "SharedGPLVM", "latent_rows", "normalize_pools", "PoseCompletion", "complete_pose", "LLEPrior",
           "build_lle_prior", "lle_weights", "select_training_rows", "select_unlabeled", "SourceMapResult",
           "map_source", "resolve_noise", "source_frames", "map_target", "MAX_ITER", "train"]
