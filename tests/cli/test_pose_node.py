"""The posing nodes' ``time`` input and their write to the posing layer (not into the run's output, where the
main writer would overwrite the pose)."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd

from sample_shot import copy_sample_shot
from usdretarget.cli import main

POSE_NODE = """
    def RetargetNode "Pose"
    {{
        custom token inputs:model
        token inputs:model.connect = </Graph/Train.outputs:model>
        custom token inputs:character
        token inputs:character.connect = </Graph/Character.outputs:character>
        custom token[] inputs:knownNames = ["jawRotate", "smileL"]
        custom double[] inputs:knownValues = [13, 0.6]
        {time}
        uniform token node:type = "GenerativeCompletePose"
        uniform int node:version = 1
        custom token outputs:pose
    }}
}}
"""


def _add_node(shot, time_line: str) -> None:
    graph = shot.parent / "graph.usda"
    text = graph.read_text().rstrip()
    assert text.endswith("}")
    graph.write_text(text[:-1] + POSE_NODE.format(time=time_line))


def test_pose_node_writes_its_time_to_the_posing_layer(tmp_path, capsys):
    shot = copy_sample_shot(tmp_path / "shot")
    _add_node(shot, "custom double inputs:time = 30")
    assert main(["run", str(shot), "--no-progress"]) == 0
    assert "pose at 30 (shot_posing.usda, posing layer)" in capsys.readouterr().out
    posing = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_posing.usda"))
    assert posing.customLayerData["usdretarget:posingFor"] == "shot.usda"
    jaw = Sdf.Path("/Character/Anim.jawRotate")
    # the run's own output keeps the retargeted value at 30 (the pose is not in it) ...
    generated = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_retarget.usdc"))
    assert generated.QueryTimeSample(jaw, 30) != pytest.approx(13.0)
    # ... the posing layer holds the output's curve (committed after the node wrote) with 30 replaced ...
    times = generated.ListTimeSamplesForPath(jaw)
    assert posing.ListTimeSamplesForPath(jaw) == times and posing.QueryTimeSample(jaw, 30) == 13.0
    assert all(posing.QueryTimeSample(jaw, t) == generated.QueryTimeSample(jaw, t) for t in times if t != 30)
    # ... and with the posing layer composed over it the pose wins
    from usdretarget.usd.posing_layer import add_posing_layer

    stage = Usd.Stage.Open(str(shot.parent / "shot_retargeted.usda"))
    add_posing_layer(stage, shot)
    anim = stage.GetPrimAtPath("/Character/Anim")
    assert anim.GetAttribute("jawRotate").Get(30) == pytest.approx(13.0)
    shapes = list(anim.GetAttribute("blendShapes").Get())
    assert anim.GetAttribute("blendShapeWeights").Get(30)[shapes.index("smileL")] == pytest.approx(0.6)
    capsys.readouterr()
    assert main(["pose", str(shot), "--list", "--json"]) == 0
    assert '"time": 30.0' in capsys.readouterr().out


def test_pose_node_time_outside_the_shot_exit_2(tmp_path, capsys):
    shot = copy_sample_shot(tmp_path / "shot")
    _add_node(shot, "custom double inputs:time = 5000")
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/Pose.inputs:time" in err and "outside the shot" in err
    assert not (shot.parent / "shot_posing.usda").exists()


def test_pose_node_default_time_is_start_and_no_write_without_character(tmp_path):
    from usdretarget_nodes.generative import GenerativeCompletePose
    from usdretarget_nodes.mapping import CompletePose

    stage = Usd.Stage.CreateInMemory()
    stage.SetStartTimeCode(7)
    ctx = type("Ctx", (), {"stage": stage})()
    assert CompletePose.pose_time(ctx, None) == 7.0 and CompletePose.pose_time(ctx, 12) == 12.0
    node = GenerativeCompletePose("/G/P")
    node.write(ctx, {"pose": None}, character=None)  # nothing to write to: returns without touching anything
    assert np.isfinite(CompletePose.pose_time(type("Ctx", (), {"stage": None})(), None))
