"""The mathematics of usdretarget: pure numpy/scipy, no ``pxr``, no files, no printing.

Two model families, sibling packages of the same shape (one file per step, one estimator each):

- :mod:`usdretarget.model.sgplvm` — the paper's shared GPLVM (``Retargeter(config="sgplvm")`` / ``"paper"``):
    normalize → prior (select_unlabeled, build_lle_prior) → init (align_init) → train        (training)
    source_map → target_map                                                                   (retargeting)
    posing (complete_pose)                                                                    (posing completion)
- :mod:`usdretarget.model.generative` — ``Retargeter()``'s measured default:
    normalize (standardize_targets) → prior (fit_pose_prior) → init (marker_pca) → fit (loo_select, fit_linear_map),
    source_map (bounded MAP per frame / whole shot) → target_map (Laplace posterior) → posing.

Shared numerics live once: :mod:`.linalg` (jittered Cholesky), :mod:`.kernel` (RBF), :mod:`.box_qp` (the bounded frame
solver), :mod:`.validation`, :mod:`.normalize` (``Normalizer``), :mod:`.estimator` (``MappedSource``, the base class).
:class:`Retargeter` is the factory over the families; :class:`RegionRetargeter` (:mod:`.regions`) splits the
face into regions with one such model each; baselines with the same fit/predict interface are in
:mod:`usdretarget.model.baselines` (scikit-learn, imported on demand).
"""

from .estimator import MappedSource
from .generative import GenerativeEstimator, GenerativeRetargeter
from .kernel import rbf_kernel
from .normalize import Normalizer, normalize
from .regions import RegionRetargeter
from .retargeter import Retargeter
from .suggest import suggest_frames
from .sgplvm import (
    GPMap,
    LLEPrior,
    PoseCompletion,
    SGPLVMEstimator,
    SharedGPLVM,
    SourceMapResult,
    align_init,
    build_lle_prior,
    complete_pose,
    latent_rows,
    lle_weights,
    map_source,
    map_target,
    pca_init,
    select_unlabeled,
    train,
)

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
    "MappedSource",
    "Retargeter",
    "RegionRetargeter",
    "suggest_frames",
    "SGPLVMEstimator",
    "GenerativeEstimator",
    "GenerativeRetargeter",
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
