"""The mathematics of usdretarget: pure numpy/scipy, no ``pxr``, no files, no printing.

Two model families, each a chain of step functions (the node graph's ports):

- the paper's shared GPLVM (``Retargeter(config="sgplvm")`` / ``"paper"``):
    normalize → select_unlabeled → build_lle_prior → align_init → train        (training)
    map_source → map_target                                                    (retargeting)
    complete_pose                                                              (posing completion)
- the generative family, ``Retargeter()``'s measured default (:mod:`usdretarget.model.generative`, run-time steps in
  :mod:`usdretarget.model.generative_steps`): standardize_targets → fit_pose_prior → marker_pca → loo_select /
  fit_linear_map, then per-frame bounded MAP (solve_frames / smooth_frames).

:class:`Retargeter` chains exactly those steps; baselines with the same fit/predict interface are in
:mod:`usdretarget.model.baselines` (scikit-learn, imported on demand).
"""

from .align import align_init
from .gp import GPMap
from .kernel import rbf_kernel
from .lle import LLEPrior, build_lle_prior, lle_weights, select_unlabeled
from .normalize import Normalizer, normalize
from .posing import PoseCompletion, complete_pose
from .retargeter import Retargeter
from .sgplvm import SharedGPLVM, latent_rows
from .source_map import SourceMapResult, map_source
from .target_map import map_target
from .train import pca_init, train

__all__ = [
    "normalize",
    "Normalizer",
    "lle_weights",
    "select_unlabeled",
    "build_lle_prior",
    "LLEPrior",
    "align_init",
    "pca_init",
    "train",
    "SharedGPLVM",
    "latent_rows",
    "GPMap",
    "rbf_kernel",
    "map_source",
    "SourceMapResult",
    "map_target",
    "complete_pose",
    "PoseCompletion",
    "Retargeter",
    "RidgeBaseline",
    "GPRBaseline",
    "SVRBaseline",
    "SupervisedSGPLVM",
]

_BASELINES = ("RidgeBaseline", "GPRBaseline", "SVRBaseline", "SupervisedSGPLVM")


def __getattr__(name):
    if name in _BASELINES:
        from . import baselines

        return getattr(baselines, name)
    raise AttributeError(f"module 'usdretarget.model' has no attribute {name!r}")
