"""``usdretarget graph set / unset / show / new``: the shot's override layer and graph replacement."""

from pathlib import Path

import numpy as np
import pytest
from sample_shot import copy_sample_shot
from pxr import Sdf, Usd, UsdSkel

from usdretarget.cli import main
from usdretarget.graph.usd_graph import read_graph
from usdretarget.usd.overrides import (GRAPH_LAYER_KEY, OVERRIDES_KEY, graph_layer_path, overrides_layer_path)
from usdretarget.usd.shot import open_shot


@pytest.fixture
def shot(tmp_path):
    """The sample shot with the paper's graph as its /Graph (these tests set and check GPLVM node inputs)."""
    return copy_sample_shot(tmp_path / "shot", paper_graph=True)


def files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def composed_literals(shot: Path, node: str) -> dict:
    stage, graph_path = open_shot(shot)
    return {k: v[0] for k, v in read_graph(stage, graph_path).nodes[f"{graph_path}/{node}"]["literals"].items()}


def test_set_writes_typed_values_into_a_stamped_override_layer(shot, capsys):
    assert main(["graph", "set", str(shot), "Train.maxIter=40", "Prior.nNeighbors=6", "SourceMap.mode=offline",
                 "Normalize.perColumnY=false", "Character.extraParameters=jawRotate",
                 "/Graph/Train.theta3Max=50.5"]) == 0
    out = capsys.readouterr().out
    assert "set /Graph/Train.inputs:maxIter = 40" in out
    layer = Sdf.Layer.OpenAsAnonymous(str(overrides_layer_path(shot)))
    assert layer.customLayerData[OVERRIDES_KEY] == "shot.usda"
    root = Sdf.Layer.FindOrOpen(str(shot))
    for key in ("timeCodesPerSecond", "startTimeCode", "endTimeCode", "metersPerUnit", "upAxis"):
        assert layer.pseudoRoot.GetInfo(key) == root.pseudoRoot.GetInfo(key), key
    assert layer.GetAttributeAtPath("/Graph/Train.inputs:maxIter").typeName == Sdf.ValueTypeNames.Int
    assert composed_literals(shot, "Train")["maxIter"] == 40
    assert composed_literals(shot, "Train")["theta3Max"] == 50.5
    assert composed_literals(shot, "Prior")["nNeighbors"] == 6
    assert composed_literals(shot, "SourceMap")["mode"] == "offline"
    assert composed_literals(shot, "Normalize")["perColumnY"] is False
    assert composed_literals(shot, "Character")["extraParameters"] == ("jawRotate",)
    # the shot's own files are untouched
    assert 'int inputs:maxIter = 250' in (shot.parent / "graph.usda").read_text()


def test_set_again_replaces_and_show_lists(shot, capsys):
    assert main(["graph", "set", str(shot), "Train.maxIter=40"]) == 0
    assert main(["graph", "set", str(shot), "Train.maxIter=30"]) == 0
    assert composed_literals(shot, "Train")["maxIter"] == 30
    capsys.readouterr()
    assert main(["graph", "show", str(shot)]) == 0
    out = capsys.readouterr().out
    assert "shot_overrides.usda: 1 override\n    /Graph/Train.inputs:maxIter = 30" in out
    assert "/Graph/Train  TrainSGPLVM" in out and "maxIter = 30" in out


def test_show_without_override_layer(shot, capsys):
    assert main(["graph", "show", str(shot)]) == 0
    assert "no override layer" in capsys.readouterr().out
    assert not overrides_layer_path(shot).exists()


def test_unset_removes_one(shot, capsys):
    assert main(["graph", "set", str(shot), "Train.maxIter=40", "SourceMap.mode=offline"]) == 0
    assert main(["graph", "unset", str(shot), "Train.maxIter"]) == 0
    assert composed_literals(shot, "Train")["maxIter"] == 250
    assert composed_literals(shot, "SourceMap")["mode"] == "offline"
    text = overrides_layer_path(shot).read_text()
    assert "Train" not in text  # the emptied over is pruned
    before = files(shot.parent)
    assert main(["graph", "unset", str(shot), "Train.maxIter"]) == 2
    assert "sets no value there" in capsys.readouterr().err
    assert files(shot.parent) == before


@pytest.mark.parametrize("setting, message", [
    ("Nope.maxIter=3", "Nope: no node of /Graph is called so"),
    ("Train.maxIterations=3", "/Graph/Train.inputs:maxIterations: TrainSGPLVM has no input 'maxIterations'"),
    ("Train.maxIter=3.5", "'3.5' is not an integer"),
    ("Train.maxIter=", "'' is not an integer"),
    ("Train.theta3Max=abc", "'abc' is not a number"),
    ("Train.theta3Max=nan", "is not a finite number"),
    ("Normalize.perColumnY=maybe", "'maybe' is not a bool"),
    ("SourceMap.mode=sideways", "'sideways' is not one of online, offline, independent"),
    ("Train.modelPath=model.txt", "must end in .usda, .usdc, .usd"),
    ("ReadMarkers.markers=/Actor", "a relationship to scene prims"),
    ("SourceMap.model=x", "input is connected, not set"),
    ("Train.maxIter", "expected Node.input=VALUE"),
    ("maxIter=3", "expected Node.input=VALUE"),
])
def test_bad_setting_exit_2_nothing_written(shot, capsys, setting, message):
    before = files(shot.parent)
    assert main(["graph", "set", str(shot), "Train.maxIter=40", setting]) == 2
    assert message in capsys.readouterr().err
    assert files(shot.parent) == before


def test_bad_setting_leaves_existing_layer_unchanged(shot, capsys):
    assert main(["graph", "set", str(shot), "Train.maxIter=40"]) == 0
    before = files(shot.parent)
    assert main(["graph", "set", str(shot), "Train.maxIter=20", "Train.nope=1"]) == 2
    assert files(shot.parent) == before
    assert composed_literals(shot, "Train")["maxIter"] == 40


def test_foreign_file_at_override_name_refused(shot, capsys):
    foreign = overrides_layer_path(shot)
    foreign.write_text('#usda 1.0\n\nover "Graph"\n{\n}\n')
    before = files(shot.parent)
    assert main(["graph", "set", str(shot), "Train.maxIter=40"]) == 2
    assert "is not an override layer written by usdretarget graph" in capsys.readouterr().err
    assert files(shot.parent) == before
    # and a run does not compose it
    assert composed_literals(shot, "Train")["maxIter"] == 250


def test_missing_shot_and_bad_usage_exit_2(tmp_path, shot, capsys):
    assert main(["graph", "set", str(tmp_path / "nope.usda"), "Train.maxIter=4"]) == 2
    assert "nope.usda: shot not found" in capsys.readouterr().err
    assert main(["graph", "set"]) == 2
    assert main(["graph", "set", str(shot)]) == 2
    assert main(["graph", str(shot), "Train.maxIter=4"]) == 2
    assert main(["graph", "show", str(shot), "--family", "generative"]) == 2
    assert not overrides_layer_path(shot).exists()


def test_graph_interface_input_is_set_on_the_graph_prim(shot):
    graph = shot.parent / "graph.usda"
    text = graph.read_text().replace('custom token inputs:mode = "online"',
                                     'token inputs:mode.connect = </Graph.inputs:mode>')
    text = text.replace('def RetargetGraph "Graph"\n{', 'def RetargetGraph "Graph"\n{\n    token inputs:mode = "online"\n', 1)
    graph.write_text(text)
    assert composed_literals(shot, "SourceMap")["mode"] == "online"
    assert main(["graph", "set", str(shot), "SourceMap.mode=offline"]) == 0
    layer = Sdf.Layer.OpenAsAnonymous(str(overrides_layer_path(shot)))
    assert layer.GetAttributeAtPath("/Graph.inputs:mode").default == "offline"
    assert composed_literals(shot, "SourceMap")["mode"] == "offline"


def test_run_and_batch_compose_the_overrides(shot, capsys):
    assert main(["graph", "set", str(shot), "Train.modelPath=./other_model.usdc"]) == 0
    assert main(["-q", "run", str(shot)]) == 0
    assert (shot.parent / "shot_other_model.usdc").is_file()
    assert not (shot.parent / "shot_model.usdc").exists()
    from usdretarget.usd.shot_discovery import find_shots

    assert find_shots(shot.parent) == [shot.resolve()]  # the override layer is not a shot


def _weights(root: Path) -> np.ndarray:
    stage = Usd.Stage.Open(str(root))
    attr = UsdSkel.Animation(stage.GetPrimAtPath("/Character/Anim")).GetBlendShapeWeightsAttr()
    return np.array([attr.Get(t) for t in attr.GetTimeSamples()])


def test_new_replaces_the_graph(shot, tmp_path, capsys):
    assert main(["graph", "set", str(shot), "Train.maxIter=40"]) == 0
    assert main(["graph", "new", str(shot), "--family", "generative"]) == 0
    out = capsys.readouterr().out
    assert "new generative graph /ShotGraph in shot_graph.usda" in out and "deactivated: /Graph" in out
    layer = Sdf.Layer.OpenAsAnonymous(str(graph_layer_path(shot)))
    assert layer.customLayerData[GRAPH_LAYER_KEY] == "shot.usda"
    assert layer.timeCodesPerSecond == Sdf.Layer.FindOrOpen(str(shot)).timeCodesPerSecond
    stage, graph_path = open_shot(shot)
    assert graph_path == "/ShotGraph"
    assert not stage.GetPrimAtPath("/Graph").IsActive()
    raw = read_graph(stage, graph_path)
    assert raw.nodes["/ShotGraph/Train"]["type_name"] == "FitLinearMap"
    assert raw.nodes["/ShotGraph/Character"]["rels"]["animation"] == ["/Character/Anim"]
    assert raw.nodes["/ShotGraph/Character"]["literals"]["extraParameters"][0] == ("jawRotate",)
    assert "maxIter" not in overrides_layer_path(shot).read_text()  # overrides of the replaced graph dropped
    capsys.readouterr()
    assert main(["graph", "show", str(shot)]) == 0
    shown = capsys.readouterr().out
    assert "graph layer ./shot_graph.usda" in shown and "/Graph  (deactivated)" in shown
    assert "/ShotGraph/Train  FitLinearMap" in shown
    # settings now address the new graph
    assert main(["graph", "set", str(shot), "SourceMap.mode=offline"]) == 0
    assert composed_literals(shot, "SourceMap")["mode"] == "offline"
    assert main(["graph", "unset", str(shot), "SourceMap.mode"]) == 0
    # the run gives what the sample's own generative graph gives
    assert main(["-q", "run", str(shot), "--out", str(tmp_path / "new")]) == 0
    assert (tmp_path / "new" / "shot_generative_model.usdc").is_file()
    ref = copy_sample_shot(tmp_path / "ref").parent  # the sample as shipped: its /Graph is the generative family
    assert main(["-q", "run", str(ref / "shot.usda")]) == 0
    np.testing.assert_allclose(_weights(tmp_path / "new" / "shot_retargeted.usda"),
                               _weights(ref / "shot_retargeted.usda"), atol=1e-10)
    # again, another family: the graph layer is replaced, /Graph stays off
    assert main(["graph", "new", str(shot), "--family", "sgplvm"]) == 0
    stage, graph_path = open_shot(shot)
    assert graph_path == "/ShotGraph"
    assert read_graph(stage, graph_path).nodes["/ShotGraph/Train"]["type_name"] == "TrainSGPLVM"


def test_new_bad_input_exit_2_nothing_written(shot, capsys):
    before = files(shot.parent)
    assert main(["graph", "new", str(shot), "--family", "neural"]) == 2
    assert "--family 'neural': not a graph family (families: generative, sgplvm, paper)" in capsys.readouterr().err
    assert main(["graph", "new", str(shot)]) == 2
    assert "--family NAME is required" in capsys.readouterr().err
    assert main(["graph", str(shot), "--family", "generative"]) == 2
    assert files(shot.parent) == before
    graph_layer_path(shot).write_text('#usda 1.0\n\ndef "Mine"\n{\n}\n')
    before = files(shot.parent)
    assert main(["graph", "new", str(shot), "--family", "generative"]) == 2
    assert "is not a graph layer written by usdretarget graph new" in capsys.readouterr().err
    assert files(shot.parent) == before


def test_graph_deactivated_by_new_is_refused_by_name(shot, capsys):
    assert main(["graph", "new", str(shot), "--family", "generative"]) == 0
    before = files(shot.parent)
    assert main(["run", str(shot), "--graph", "/Graph"]) == 2
    assert "/Graph: the graph prim is deactivated" in capsys.readouterr().err
    assert main(["run", str(shot), "--graph", str(shot.parent / "graph.usda")]) == 2
    assert "by the shot's override layer" in capsys.readouterr().err
    assert files(shot.parent) == before


def test_batch_composes_the_overrides(shot, tmp_path):
    assert main(["graph", "set", str(shot), "Train.modelPath=./other_model.usdc"]) == 0
    assert main(["-q", "batch", str(shot.parent), "--workers", "1", "--no-progress",
                 "--out-root", str(tmp_path / "out")]) == 0
    written = sorted(p.name for p in (tmp_path / "out").rglob("*.usdc"))
    assert "shot_other_model.usdc" in written and "shot_model.usdc" not in written
