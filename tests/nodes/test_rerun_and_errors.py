"""Re-runs: a mapping-only edit does not retrain; a fresh process reuses the model layer; bad scene data names its prim."""

import filecmp
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
from usdretarget.graph.usd_graph import read_graph


def run(stage, cache=None):
    g = validate_graph(read_graph(stage), default_registry())
    return evaluate(g, EvalContext(stage=stage, cache={} if cache is None else cache))


@pytest.fixture(scope="module")
def shot(tmp_path_factory, sample_copier):
    return sample_copier(tmp_path_factory.mktemp("rerun"))


def test_mapping_edit_reuses_training_in_memory(shot):
    stage = Usd.Stage.Open(str(shot))
    cache = {}
    first = run(stage, cache)
    assert first.status["/Graph/Train"] in ("computed", "loaded")
    with Usd.EditContext(stage, stage.GetSessionLayer()):  # a per-run override; the files stay as they are
        stage.GetPrimAtPath("/Graph/SourceMap").GetAttribute("inputs:mode").Set("independent")
    second = run(stage, cache)
    assert second.status["/Graph/Train"] == "cached"
    assert second.status["/Graph/SourceMap"] == "computed"
    assert second.keys["/Graph/Train"] == first.keys["/Graph/Train"]
    assert second.keys["/Graph/TargetMap"] != first.keys["/Graph/TargetMap"]


def test_fresh_process_reuses_model_layer_until_training_inputs_change(shot):
    stage = Usd.Stage.Open(str(shot))
    first = run(stage)  # writes or reuses shot_model.usdc
    model = shot.parent / "shot_model.usdc"
    assert model.is_file()
    again = run(Usd.Stage.Open(str(shot)))
    assert again.status["/Graph/Train"] == "loaded"
    assert again.status["/Graph/Prior"] == "skipped" and again.status["/Graph/Align"] == "skipped"
    assert abs(again.value("/Graph/TargetMap", "animation").values
               - first.value("/Graph/TargetMap", "animation").values).max() < 1e-12
    edited = Usd.Stage.Open(str(shot))
    with Usd.EditContext(edited, edited.GetSessionLayer()):
        edited.GetPrimAtPath("/Graph/Train").GetAttribute("inputs:maxIter").Set(20)
    retrained = run(edited)
    assert retrained.status["/Graph/Train"] == "computed"
    from usdretarget.usd.model_io import read_model_layer

    assert read_model_layer(model)[1].input_hash == retrained.keys["/Graph/Train"]


def test_label_on_an_occluded_frame_names_the_label(shot):
    stage = Usd.Stage.Open(str(shot))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath("/Correspondences/Label_01").GetAttribute("sourceTime").Set(Sdf.TimeCode(104))
    with pytest.raises(InputError, match=r"/Correspondences/Label_01: labelled frame 104 .* occluded markers \['lowerLipC'\]"):
        run(stage)


def test_missing_scene_prim_is_input_error(shot):
    stage = Usd.Stage.Open(str(shot))
    with Usd.EditContext(stage, stage.GetSessionLayer()):
        stage.GetPrimAtPath("/Graph/ReadMarkers").GetRelationship("inputs:markers").SetTargets(["/Actor/Nope"])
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

    trained = run(Usd.Stage.Open(str(shot)))
    model = shot.parent / "shot_model.usdc"
    graph_file = tmp_path / "map_only.usda"
    gstage = Usd.Stage.CreateNew(str(graph_file))
    author_mapping_graph(gstage, "/MapOnly", markers="/Actor/Markers", character="/Character/Anim",
                         model_path=str(model), extra_parameters=("jawRotate",))
    gstage.GetRootLayer().Save()
    summary = run_shot(shot, graph=str(graph_file), out_dir=tmp_path / "out")
    assert summary.graph == "/MapOnly" and "Train" not in " ".join(summary.result.status)
    np.testing.assert_allclose(summary.result.value("/MapOnly/TargetMap", "animation").values,
                               trained.value("/Graph/TargetMap", "animation").values, rtol=0, atol=1e-10)
    with pytest.raises(InputError, match="/MapOnly/Model.inputs:modelPath"):
        model.unlink()
        run_shot(shot, graph=str(graph_file), out_dir=tmp_path / "out2")
