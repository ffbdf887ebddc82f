"""The posing layer composed over the run's output: the animation is the retargeted curve except at the posed
frames, after `pose`, after a rerun that changes the output, after `--clear` and after `--from-keys`."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, Vt

from sample_shot import run_sample_shot
from usdretarget.cli import main
from usdretarget.usd.posing_layer import add_posing_layer

ANIM = "/Character/Anim"


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    return run_sample_shot(tmp_path_factory.mktemp("ran") / "shot")


@pytest.fixture
def shot(ran, tmp_path):
    dest = tmp_path / "shot"
    shutil.copytree(ran.parent, dest)
    return dest / ran.name


def _pose(shot, capsys, *argv) -> dict:
    capsys.readouterr()
    assert main(["pose", str(shot), *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _curves(shot: Path, posed: bool) -> tuple[list[str], dict[float, np.ndarray]]:
    """(parameter names, {time: values}) of the character's animation at every time sample of the run's output,
    read from the output root, with the posing layer composed strongest when ``posed``."""
    stage = Usd.Stage.Open(str(shot.parent / "shot_retargeted.usda"))
    if posed:
        add_posing_layer(stage, shot)
    anim = stage.GetPrimAtPath(ANIM)
    shapes = [str(n) for n in anim.GetAttribute("blendShapes").Get()]
    w, jaw = anim.GetAttribute("blendShapeWeights"), anim.GetAttribute("jawRotate")
    times = sorted(set(w.GetTimeSamples()) | set(jaw.GetTimeSamples()) | {10.5, 30.25})
    return shapes + ["jawRotate"], {t: np.append(np.asarray(w.Get(t), float), jaw.Get(t)) for t in times}


def _assert_equal_except(shot, posed_times):
    names, base = _curves(shot, posed=False)
    _, comp = _curves(shot, posed=True)
    assert sorted(comp) == sorted(base)
    for t in base:
        if t in posed_times or any(abs(t - p) < 1 for p in posed_times):
            continue  # a posed frame (and the interpolation on either side of it)
        np.testing.assert_array_equal(comp[t], base[t], err_msg=f"time {t}")
    return names, base, comp


def test_pose_changes_only_the_posed_frame(shot, capsys):
    pose = _pose(shot, capsys, "--time", "30", "--set", "jawRotate=12", "--set", "smileL=0.4")["poses"][0]
    names, base, comp = _assert_equal_except(shot, {30.0})
    expect = np.array([pose["values"][n] for n in names])
    np.testing.assert_allclose(comp[30.0], expect, atol=1e-6)
    assert comp[30.0][names.index("jawRotate")] == 12.0 and comp[30.0][names.index("smileL")] == np.float32(0.4)
    assert not np.allclose(base[30.0], comp[30.0])
    # the posing layer keeps the record: given values and the completed pose
    layer = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_posing.usda"))
    record = layer.GetPrimAtPath(ANIM).customData["usdretargetPoses"]["30"]
    assert dict(record["given"]) == {"jawRotate": 12.0, "smileL": 0.4}
    assert set(record["pose"]) == set(names)


def test_rerun_keeps_the_pose_and_updates_the_rest(shot, capsys):
    pose = _pose(shot, capsys, "--time", "30", "--set", "jawRotate=12")["poses"][0]
    _, before_base = _curves(shot, posed=False)
    graph = shot.parent / "graph.usda"  # another source-map mode: a different retargeted curve, same model
    graph.write_text(graph.read_text().replace('inputs:mode = "online"', 'inputs:mode = "independent"'))
    assert main(["run", str(shot), "--no-progress"]) == 0
    names, base, comp = _assert_equal_except(shot, {30.0})
    assert any(not np.allclose(base[t], before_base[t]) for t in base), "the rerun did not change the output"
    np.testing.assert_allclose(comp[30.0], [pose["values"][n] for n in names], atol=1e-6)  # the pose is kept


def test_clear_restores_the_retargeted_value(shot, capsys):
    _pose(shot, capsys, "--time", "30", "--set", "jawRotate=12")
    _pose(shot, capsys, "--time", "60", "--set", "smileL=0.9")
    _pose(shot, capsys, "--clear", "30")
    names, base, comp = _assert_equal_except(shot, {60.0})
    np.testing.assert_array_equal(comp[30.0], base[30.0])
    assert comp[60.0][names.index("smileL")] == np.float32(0.9)
    _pose(shot, capsys, "--clear", "60")
    _assert_equal_except(shot, set())
    layer = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_posing.usda"))
    assert layer.GetPrimAtPath("/Character") is None  # nothing posed: no overs, no curves


def test_from_keys_changes_only_the_keyed_frames(shot, capsys, tmp_path):
    keys = tmp_path / "keys.usda"
    layer = Sdf.Layer.CreateNew(str(keys))
    spec = Sdf.CreatePrimInLayer(layer, ANIM)
    jaw = Sdf.AttributeSpec(spec, "jawRotate", Sdf.ValueTypeNames.Float)
    layer.SetTimeSample(jaw.path, 8, 4.0)
    layer.SetTimeSample(jaw.path, 50, 10.0)
    shapes = Sdf.AttributeSpec(spec, "blendShapes", Sdf.ValueTypeNames.TokenArray)
    shapes.default = Vt.TokenArray(["smileL"])
    weights = Sdf.AttributeSpec(spec, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
    layer.SetTimeSample(weights.path, 50, Vt.FloatArray([0.5]))
    layer.Save()
    digest = hashlib.sha256(keys.read_bytes()).hexdigest()
    _pose(shot, capsys, "--from-keys", str(keys))
    names, base, comp = _assert_equal_except(shot, {8.0, 50.0})
    assert comp[8.0][names.index("jawRotate")] == 4.0 and comp[50.0][names.index("jawRotate")] == 10.0
    assert comp[50.0][names.index("smileL")] == 0.5
    assert hashlib.sha256(keys.read_bytes()).hexdigest() == digest


def test_refresh_after_run_is_one_atomic_save(shot, capsys, monkeypatch):
    """A run whose posing refresh cannot write leaves the previous posing layer whole (record and curves)."""
    _pose(shot, capsys, "--time", "30", "--set", "jawRotate=12")
    path = shot.parent / "shot_posing.usda"
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    import usdretarget.usd.posing_layer as posing_layer

    def broken(layers):
        if any(str(p).endswith("_posing.usda") for _, p in layers):
            raise OSError("disk full")
        return real(layers)

    import usdretarget.usd.output as output

    real = output.atomic_export
    monkeypatch.setattr(output, "atomic_export", broken)
    graph = shot.parent / "graph.usda"
    graph.write_text(graph.read_text().replace('inputs:mode = "online"', 'inputs:mode = "independent"'))
    assert main(["run", str(shot), "--no-progress"]) == 2
    assert "cannot write the posing layer" in capsys.readouterr().err
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    monkeypatch.setattr(output, "atomic_export", real)
    assert posing_layer.refresh_posing(shot) == path  # the next refresh (run or pose) brings it up to date
    _assert_equal_except(shot, {30.0})
