"""The mathematics of usdretarget: pure numpy/scipy, no ``pxr``, no files, no printing.

Step functions (the node graph's ports), in pipeline order:
    normalize → select_unlabeled → build_lle_prior → align_init → train        (training)
    map_source → map_target                                                    (retargeting)
    complete_pose                                                              (posing completion)
and :class:`Retargeter`, which chains exactly those steps (plus baselines with the same fit/predict interface in
:mod:`usdretarget.model.baselines`, imported on demand).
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
