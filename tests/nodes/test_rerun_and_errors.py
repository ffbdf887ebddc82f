"""Re-runs: a mapping-only edit does not retrain; a fresh process reuses the model layer; bad scene data names its prim.

These run the sample's paper graph (``paper_graph.usda``, /PaperGraph: the shared GPLVM and its model layer)."""

import filecmp
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
from usdretarget.graph.usd_graph import read_graph


PAPER = "/PaperGraph"


def open_stage(shot):
    """The shot's stage with the sample's paper graph composed in (as ``run --graph paper_graph.usda`` does)."""
    from usdretarget.usd.shot import open_shot

    return open_shot(shot, str(Path(shot).parent / "paper_graph.usda"))[0]


def run(stage, cache=None):
    g = validate_graph(read_graph(stage, PAPER), default_registry())
    return evaluate(g, EvalContext(stage=stage, cache={} if cache is None else cache))


@pytest.fixture(scope="module")
def shot(tmp_path_factory, sample_copier):
    return sample_copier(tmp_path_factory.mktemp("rerun"))


def test_mapping_edit_reuses_training_in_memory(shot):
    stage = open_stage(shot)
    cache = {}
    first = run(stage, cache)
    assert first.status["/PaperGraph/Train"] in ("computed", "loaded")
    with Usd.EditContext(stage, stage.GetSessionLayer()):  # a per-run override; the files stay as they are
        stage.GetPrimAtPath("/PaperGraph/SourceMap").GetAttribute("inputs:mode").Set("independent")
    second = run(stage, cache)
    assert second.status["/PaperGraph/Train"] == "cached"
    assert second.status["/PaperGraph/SourceMap"] == "computed"
    assert second.keys["/PaperGraph/Train"] == first.keys["/PaperGraph/Train"]
    assert second.keys["/PaperGraph/TargetMap"] != first.keys["/PaperGraph/TargetMap"]


def test_fresh_process_reuses_model_layer_until_training_inputs_change(shot):
    stage = open_stage(shot)
    first = run(stage)  # writes or reuses shot_paper_model.usdc
    model = shot.parent / "shot_paper_model.usdc"
    assert model.is_file()
    again = run(open_stage(shot))
    assert again.status["/PaperGraph/Train"] == "loaded"
    assert again.status["/PaperGraph/Prior"] == "skipped" and again.status["/PaperGraph/Align"] == "skipped"
    assert abs(again.value("/PaperGraph/TargetMap", "animation").values
               - first.value("/PaperGraph/TargetMap", "animation").values).max() < 1e-12
    edited = open_stage(shot)
    with Usd.EditContext(edited, edited.GetSessionLayer()):
        edited.GetPrimAtPath("/PaperGraph/Train").GetAttribute("inputs:maxIter").Set(20)
    retrained = run(edited)
    assert retrained.status["/PaperGraph/Train"] == "computed"
    from usdretarget.usd.model_io import read_model_layer

    assert read_model_layer(model)[1].input_hash == retrained.keys["/PaperGraph/Train"]


def test_label_on_an_occluded_frame_names_the_label(shot):
    stage = open_stage(shot)
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath("/Correspondences/Label_01").GetAttribute("sourceTime").Set(Sdf.TimeCode(104))
    with pytest.raises(InputError, match=r"/Correspondences/Label_01: labelled frame 104 .* occluded markers \['lowerLipC'\]"):
        run(stage)


def test_missing_scene_prim_is_input_error(shot):
    stage = open_stage(shot)
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath("/PaperGraph/ReadMarkers").GetRelationship("inputs:markers").SetTargets(["/Actor/Nope"])
    with pytest.raises(InputError, match="/Actor/Nope"):
        run(stage)


def test_sample_shot_regenerates_identically(tmp_path):
    from usdretarget.sample_stages.generate import default_dir, generate

    generate(tmp_path)
    committed = sorted(p.name for p in default_dir().glob("*.usda"))
    assert committed == sorted(p.name for p in tmp_path.glob("*.usda"))
    for name in committed:
        assert filecmp.cmp(default_dir() / name, tmp_path / name, shallow=False), f"{name} differs: regenerate " \
            "with `python -m usdretarget.sample_stages.generate` and commit"


def test_sample_shot_is_small():
    from usdretarget.sample_stages.generate import default_dir

    assert sum(p.stat().st_size for p in Path(default_dir()).iterdir()) < 1_000_000


def test_model_layer_maps_another_shot_without_training(shot, tmp_path):
    """Train once (the sample graph), then map with a LoadModel graph from a separate file: same animation."""
    from usdretarget.graph.runner import run_shot
    from usdretarget_nodes.graphs import author_mapping_graph

    trained = run(open_stage(shot))
    model = shot.parent / "shot_paper_model.usdc"
    graph_file = tmp_path / "map_only.usda"
    gstage = Usd.Stage.CreateNew(str(graph_file))
    author_mapping_graph(gstage, "/MapOnly", markers="/Actor/Markers", character="/Character/Anim",
                         model_path=str(model), extra_parameters=("jawRotate",))
    gstage.GetRootLayer().Save()
    summary = run_shot(shot, graph=str(graph_file), out_dir=tmp_path / "out")
    assert summary.graph == "/MapOnly" and "Train" not in " ".join(summary.result.status)
    np.testing.assert_allclose(summary.result.value("/MapOnly/TargetMap", "animation").values,
                               trained.value("/PaperGraph/TargetMap", "animation").values, rtol=0, atol=1e-10)
    with pytest.raises(InputError, match="/MapOnly/Model.inputs:modelPath"):
        model.unlink()
        run_shot(shot, graph=str(graph_file), out_dir=tmp_path / "out2")
