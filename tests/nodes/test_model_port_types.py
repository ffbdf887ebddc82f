"""Each family's trained model travels on its own port type: a generative model wired into the shared GPLVM's
mapping nodes (or the reverse) is refused when the graph is validated, before anything runs, naming the prim;
LoadModel's model (either family, known once the file is read) is accepted by both and checked at run time."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget.errors import InputError
from usdretarget.graph import default_registry, validate_graph
from usdretarget.graph.build import GraphError, graph_from_spec

TRAIN_GEN = {"training": "Corr.training", "targets": "Std.targets", "poseModel": "Prior.poseModel",
             "markerSpace": "PCA.markerSpace"}


def _spec(mapper: str, trainer: str = "FitLinearMap") -> dict:
    spec = {
        "Markers": {"type": "ReadMarkers", "rels": {"markers": ["/Actor/Markers"]}},
        "Char": {"type": "ReadCharacterParameters", "rels": {"animation": ["/Character/Anim"]}},
        "Corr": {"type": "ReadCorrespondences", "rels": {"correspondences": ["/Correspondences"]},
                 "connect": {"markers": "Markers.markers", "character": "Char.character"}},
        "Std": {"type": "StandardizeTargets", "connect": {"training": "Corr.training"}},
        "Prior": {"type": "FitPosePrior", "connect": {"targets": "Std.targets"}},
        "PCA": {"type": "MarkerPCA", "connect": {"training": "Corr.training"}},
        "Train": {"type": "FitLinearMap", "connect": TRAIN_GEN},
    }
    if trainer == "LoadModel":
        spec["Train"] = {"type": "LoadModel", "inputs": {"modelPath": "model.usda"}}
    spec["Map"] = {"type": mapper, "connect": {"model": "Train.model", "markers": "Markers.markers"}}
    return spec


@pytest.mark.parametrize("mapper", ["SourceMap"])
def test_generative_model_into_a_gplvm_node_fails_validation(mapper):
    with pytest.raises(GraphError) as err:
        validate_graph(graph_from_spec(_spec(mapper)), default_registry())
    text = str(err.value)
    assert "/Graph/Map.inputs:model" in text and "type mismatch" in text
    assert "GenerativeModel" in text and "SGPLVMModel" in text


def test_gplvm_model_into_a_generative_node_fails_validation():
    spec = {
        "Train": {"type": "TrainSGPLVM", "connect": {"selection": "Prior.selection", "prior": "Prior.prior",
                                                      "latents": "Align.latents", "normalizerX": "Norm.normalizerX",
                                                      "normalizerY": "Norm.normalizerY"}},
        "Norm": {"type": "Normalize", "connect": {"training": "Corr.training"}},
        "Prior": {"type": "BuildLLEPrior", "connect": {"normalized": "Norm.normalized"}},
        "Align": {"type": "AlignInit", "connect": {"prior": "Prior.prior"}},
        "Corr": {"type": "ReadCorrespondences", "rels": {"correspondences": ["/Correspondences"]},
                 "connect": {"markers": "Markers.markers", "character": "Char.character"}},
        "Markers": {"type": "ReadMarkers", "rels": {"markers": ["/Actor/Markers"]}},
        "Char": {"type": "ReadCharacterParameters", "rels": {"animation": ["/Character/Anim"]}},
        "Map": {"type": "GenerativeTargetMap", "connect": {"model": "Train.model", "latents": "GMap.latents"}},
        "GMap": {"type": "GenerativeSourceMap", "connect": {"model": "Train.model", "markers": "Markers.markers"}},
    }
    with pytest.raises(GraphError) as err:
        validate_graph(graph_from_spec(spec), default_registry())
    text = str(err.value)
    assert "/Graph/Map.inputs:model" in text and "/Graph/GMap.inputs:model" in text and "SGPLVMModel" in text


def test_matching_families_and_loaded_models_validate():
    reg = default_registry()
    validate_graph(graph_from_spec(_spec("GenerativeSourceMap")), reg)
    validate_graph(graph_from_spec(_spec("SourceMap", trainer="LoadModel")), reg)
    validate_graph(graph_from_spec(_spec("GenerativeSourceMap", trainer="LoadModel")), reg)


def test_a_loaded_model_of_the_other_family_is_refused_at_run_time():
    from usdretarget import Retargeter
    from usdretarget_nodes.mapping import SourceMap, TargetMap

    rng = np.random.default_rng(0)
    X, Y = rng.normal(size=(12, 6)), rng.uniform(size=(12, 3))
    gen = Retargeter().fit(X, Y)
    for cls in (SourceMap, TargetMap):
        node = cls.__new__(cls)
        node.prim_path = "/Graph/Map"
        with pytest.raises(InputError, match=r"/Graph/Map.inputs:model: the model is of the 'generative' family"):
            node.compute(None, gen, *([None] * (len(cls.inputs) - 1)))
