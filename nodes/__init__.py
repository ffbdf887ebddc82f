"""The built-in node types of usdretarget (package ``usdretarget_nodes``), registered through the
``usdretarget.nodes`` entry point ``builtin = usdretarget_nodes`` exactly like a third-party plugin.

One node per step, each a thin adapter over ``usdretarget.model`` / ``usdretarget.usd``:
ReadMarkers -> StabilizeHead -> ReadCharacterParameters -> ReadCorrespondences -> Normalize -> BuildLLEPrior ->
AlignInit -> TrainSGPLVM -> SourceMap -> TargetMap -> WriteAnimation (and CompletePose; LoadModel in place of
the training nodes to map a shot with a model trained elsewhere; ReadSourceParameters in place of ReadMarkers
(and StabilizeHead) makes a SkelAnimation's curves the source space).  The generative family (``Retargeter()``'s
default) has its own nodes in :mod:`usdretarget_nodes.generative` (StandardizeTargets -> FitPosePrior -> MarkerPCA ->
FitLinearMap -> FitBlend -> GenerativeSourceMap -> GenerativeTargetMap; ``author_generative_graph``).
"""

from usdretarget_nodes import generative
from usdretarget_nodes.learn import AlignInit, BuildLLEPrior, LoadModel, Normalize, TrainSGPLVM
from usdretarget_nodes.mapping import CompletePose, SourceMap, TargetMap, WriteAnimation
from usdretarget_nodes.scene import (ReadCharacterParameters, ReadCorrespondences, ReadMarkers, ReadSourceParameters,
                                     StabilizeHead)

NODE_TYPES = (
    ReadMarkers, ReadSourceParameters, StabilizeHead, ReadCharacterParameters, ReadCorrespondences, Normalize, BuildLLEPrior, AlignInit,
    TrainSGPLVM, LoadModel, SourceMap, TargetMap, CompletePose, WriteAnimation,
) + tuple(generative.NODE_TYPES)

__all__ = [cls.__name__ for cls in NODE_TYPES] + ["NODE_TYPES"]
