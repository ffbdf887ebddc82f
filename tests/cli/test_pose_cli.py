"""``usdretarget pose``: completion written to the shot's posing layer, accumulate/clear, --from-keys, the shot's
current model only, exit 2 on bad input with nothing written, user layers untouched."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, Vt

from sample_shot import copy_sample_shot, run_sample_shot
from usdretarget.cli import main

ANIM = "/Character/Anim"


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.usda")
            if not p.name.endswith(("_posing.usda", "_retargeted.usda"))}


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """The sample shot after one `usdretarget run` (model layer and output pair written)."""
    return run_sample_shot(tmp_path_factory.mktemp("ran") / "shot")


@pytest.fixture
def shot(ran, tmp_path):
    dest = tmp_path / "shot"
    shutil.copytree(ran.parent, dest)
    path = dest / ran.name
    before = _hashes(dest)
    yield path
    assert _hashes(dest) == before, "a user layer was modified"


def _pose(shot, capsys, *argv) -> dict:
    capsys.readouterr()
    assert main(["pose", str(shot), *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _model(shot):
    from usdretarget.usd.model_io import load_retargeter

    return load_retargeter(shot.parent / "shot_model.usdc")


def _seen_range(model):
    st, gen = model.model_.standardizer_, model.model_
    lo, hi = (st.inverse_transform(b[None])[0] for b in (gen.lower_, gen.upper_))
    return dict(zip(model.target_names_, lo)), dict(zip(model.target_names_, hi))


def test_pose_set_keeps_given_completes_rest_and_accumulates(shot, capsys):
    out = _pose(shot, capsys, "--time", "12", "--set", "jawRotate=12", "--set", "smileL=0.4", "--no-capture")
    assert out["poses"][0]["capture"] is False
    (pose,) = out["poses"]
    assert pose["time"] == 12 and sorted(pose["given"]) == ["jawRotate", "smileL"]
    values = pose["values"]
    assert values["jawRotate"] == 12.0 and values["smileL"] == 0.4
    model = _model(shot)
    assert set(values) == set(model.target_names_)
    lo, hi = _seen_range(model)
    for n, v in values.items():
        if n not in pose["given"]:
            assert lo[n] - 1e-6 <= v <= hi[n] + 1e-6, n
    # the same completion as the model's own
    names = list(model.target_names_)
    y = np.zeros(len(names)); known = np.zeros(len(names), bool)
    for n, v in (("jawRotate", 12.0), ("smileL", 0.4)):
        y[names.index(n)], known[names.index(n)] = v, True
    expect = model.complete_pose(y, known)
    np.testing.assert_allclose([values[n] for n in names], expect, rtol=0, atol=1e-5)  # float32 weights

    _pose(shot, capsys, "--time", "40", "--set", "browsUp=0.8")
    listed = _pose(shot, capsys, "--list")
    assert [p["time"] for p in listed["poses"]] == [12.0, 40.0]
    assert listed["poses"][1]["values"]["browsUp"] == pytest.approx(0.8)
    assert listed["poses"][0]["values"]["jawRotate"] == 12.0

    cleared = _pose(shot, capsys, "--clear", "12")
    assert cleared["cleared"] == [12.0]
    assert [p["time"] for p in _pose(shot, capsys, "--list")["poses"]] == [40.0]


def test_text_output_names_each_parameter(shot, capsys):
    capsys.readouterr()
    assert main(["pose", str(shot), "--time", "5", "--set", "jawRotate=3"]) == 0
    text = capsys.readouterr().out
    assert text.splitlines()[0] == "time 5  (with the capture at 5)"
    assert "jawRotate" in text and "= 3  *" in text and "smileR" in text


def test_posing_layer_is_strongest_over_the_run_output(shot, capsys):
    """Composed over the retargeted output, the posed attributes show the pose: the run's output does not
    overwrite it; the output pair itself is not edited."""
    from usdretarget.usd.posing_layer import add_posing_layer

    root = shot.parent / "shot_retargeted.usda"
    generated = shot.parent / "shot_retarget.usdc"
    out_hashes = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (root, generated)}
    values = _pose(shot, capsys, "--time", "30", "--set", "jawRotate=14")["poses"][0]["values"]
    stage = Usd.Stage.Open(str(root))
    before = stage.GetPrimAtPath(ANIM).GetAttribute("jawRotate").Get(30)
    assert before != pytest.approx(14.0)
    assert add_posing_layer(stage, shot) == shot.parent / "shot_posing.usda"
    anim = stage.GetPrimAtPath(ANIM)
    assert anim.GetAttribute("jawRotate").Get(30) == pytest.approx(14.0)
    shapes = list(anim.GetAttribute("blendShapes").Get())
    w = anim.GetAttribute("blendShapeWeights").Get(30)
    np.testing.assert_allclose([w[shapes.index(n)] for n in shapes], [values[n] for n in shapes], atol=1e-6)
    assert stage.GetSessionLayer().subLayerPaths[0].endswith("shot_posing.usda")
    assert add_posing_layer(stage, shot) is None  # composed once
    assert {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (root, generated)} == out_hashes
    layer = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_posing.usda"))
    assert layer.customLayerData["usdretarget:posingFor"] == "shot.usda"


def test_from_keys_completes_every_keyed_frame(shot, capsys, tmp_path):
    keys = tmp_path / "keys.usda"
    layer = Sdf.Layer.CreateNew(str(keys))
    spec = Sdf.CreatePrimInLayer(layer, ANIM)
    jaw = Sdf.AttributeSpec(spec, "jawRotate", Sdf.ValueTypeNames.Float)
    layer.SetTimeSample(jaw.path, 8, 4.0)
    layer.SetTimeSample(jaw.path, 50, 10.0)
    shapes = Sdf.AttributeSpec(spec, "blendShapes", Sdf.ValueTypeNames.TokenArray)
    shapes.default = Vt.TokenArray(["smileL", "browsUp"])
    weights = Sdf.AttributeSpec(spec, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
    layer.SetTimeSample(weights.path, 50, Vt.FloatArray([0.5, 0.25]))
    layer.Save()
    digest = hashlib.sha256(keys.read_bytes()).hexdigest()
    out = _pose(shot, capsys, "--from-keys", str(keys))
    assert [p["time"] for p in out["poses"]] == [8.0, 50.0]
    first, second = out["poses"]
    assert first["given"] == ["jawRotate"] and first["values"]["jawRotate"] == 4.0
    assert sorted(second["given"]) == ["browsUp", "jawRotate", "smileL"]
    assert second["values"]["smileL"] == 0.5 and second["values"]["browsUp"] == 0.25
    assert hashlib.sha256(keys.read_bytes()).hexdigest() == digest, "the keys layer was modified"
    assert [p["time"] for p in _pose(shot, capsys, "--list")["poses"]] == [8.0, 50.0]


@pytest.mark.parametrize("argv, message", [
    (["--time", "10", "--set", "noSuchControl=1"], "'noSuchControl' is not a parameter"),
    (["--time", "10", "--set", "jawRotate=abc"], "value 'abc' of jawRotate is not a number"),
    (["--time", "10", "--set", "jawRotate"], "expected NAME=VALUE"),
    (["--time", "10", "--set", "jawRotate=nan"], "value of jawRotate is not finite"),
    (["--time", "999", "--set", "jawRotate=1"], "time 999 is outside the shot (time codes 1 .. 200)"),
    (["--time", "soon", "--set", "jawRotate=1"], "--time 'soon': not a time code"),
    (["--set", "jawRotate=1"], "--set needs --time"),
    (["--clear", "17"], "no pose at time 17"),
    (["--from-keys", "missing_keys.usda"], "keys layer not found"),
    ([], "give --time T with --set"),
])
def test_bad_input_exit_2_nothing_written(shot, capsys, argv, message):
    capsys.readouterr()
    assert main(["pose", str(shot), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (shot.parent / "shot_posing.usda").exists()


def test_keys_layer_without_keys_exit_2(shot, capsys, tmp_path):
    keys = tmp_path / "keys.usda"
    layer = Sdf.Layer.CreateNew(str(keys))
    Sdf.CreatePrimInLayer(layer, "/Elsewhere")
    layer.Save()
    assert main(["pose", str(shot), "--from-keys", str(keys)]) == 2
    assert f"no keys on the character's animation {ANIM}" in capsys.readouterr().err


def test_foreign_posing_file_refused(shot, capsys, tmp_path):
    foreign = tmp_path / "mine.usda"
    foreign.write_text("#usda 1.0\n")
    digest = hashlib.sha256(foreign.read_bytes()).hexdigest()
    assert main(["pose", str(shot), "--time", "3", "--set", "jawRotate=1", "--posing", str(foreign)]) == 2
    assert "is not a posing layer written by usdretarget pose" in capsys.readouterr().err
    assert hashlib.sha256(foreign.read_bytes()).hexdigest() == digest
    for name in ("shot.usda", "character.usda"):  # never the shot's own layers
        assert main(["pose", str(shot), "--time", "3", "--set", "jawRotate=1", "--posing",
                     str(shot.parent / name)]) == 2


def test_no_model_says_run_first(tmp_path, capsys):
    shot = copy_sample_shot(tmp_path / "fresh")
    assert main(["pose", str(shot), "--time", "3", "--set", "jawRotate=1"]) == 2
    err = capsys.readouterr().err
    assert "no current model for posing" in err and "run `usdretarget run shot.usda` first" in err
    assert not (shot.parent / "shot_posing.usda").exists()


def test_stale_model_says_run_first(shot, capsys):
    """New labels change the training inputs: the stored model no longer stands for the shot."""
    assert main(["label", "add", str(shot), "--source-time", "150", "--pose-time", "3"]) == 0
    capsys.readouterr()
    assert main(["pose", str(shot), "--time", "3", "--set", "jawRotate=1"]) == 2
    err = capsys.readouterr().err
    assert "trained on other inputs" in err and "run `usdretarget run shot.usda` first" in err
    (shot.parent / "shot_labels.usda").unlink()
    assert main(["pose", str(shot), "--time", "3", "--set", "jawRotate=1"]) == 0


def test_capture_completion_is_the_run_at_the_given_values(shot, capsys):
    """With the capture at T (the default) the completion is the frame's retargeting with the given channels
    fixed: given the run's own values of two channels at T, the rest comes back as the run's output at T; from
    the given values alone it does not."""
    stage = Usd.Stage.Open(str(shot.parent / "shot_retargeted.usda"))
    anim = stage.GetPrimAtPath(ANIM)
    shapes = [str(n) for n in anim.GetAttribute("blendShapes").Get()]
    run = {n: float(w) for n, w in zip(shapes, anim.GetAttribute("blendShapeWeights").Get(70))}
    run["jawRotate"] = float(anim.GetAttribute("jawRotate").Get(70))
    sets = [f"--set=jawRotate={run['jawRotate']!r}", f"--set=smileL={run['smileL']!r}"]
    pose = _pose(shot, capsys, "--time", "70", *sets)["poses"][0]
    assert pose["capture"] is True
    names = sorted(run)
    np.testing.assert_allclose([pose["values"][n] for n in names], [run[n] for n in names], atol=2e-4)
    alone = _pose(shot, capsys, "--time", "70", *sets, "--no-capture")["poses"][0]
    assert alone["capture"] is False
    assert max(abs(alone["values"][n] - run[n]) for n in names) > 10 * max(
        abs(pose["values"][n] - run[n]) for n in names)


def test_recomplete_from_the_recorded_given_values(shot, capsys):
    first = _pose(shot, capsys, "--time", "30", "--set", "jawRotate=12", "--no-capture")["poses"][0]
    again = _pose(shot, capsys, "--recomplete")["poses"]
    assert [p["time"] for p in again] == [30.0] and again[0]["given"] == ["jawRotate"] and again[0]["capture"]
    assert again[0]["values"]["jawRotate"] == 12.0 and again[0]["values"] != first["values"]


def test_no_capture_frame_falls_back_to_the_given_values(shot, capsys):
    pose = _pose(shot, capsys, "--time", "12.5", "--set", "jawRotate=12")["poses"][0]
    assert pose["capture"] is False  # no capture frame at 12.5: from the given values alone
    capsys.readouterr()
    assert main(["pose", str(shot), "--time", "12.5", "--set", "jawRotate=12"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "time 12.5  (from the given values alone)"
