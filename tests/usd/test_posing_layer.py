"""usdretarget.usd.posing_layer and its add_posing_layer: the owned posing layer on a small shot."""

from __future__ import annotations

import hashlib

import pytest
from pxr import Sdf, Usd, UsdSkel

from usdretarget.errors import InputError
from usdretarget.usd.posing_layer import add_posing_layer
from usdretarget.usd.posing_layer import PosingLayer, check_pose_time, is_posing_layer, posing_layer_path

ANIM = "/Char/Skel/Anim"
SHAPES = ["a", "b", "c"]


@pytest.fixture
def shot(tmp_path):
    path = tmp_path / "take.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetTimeCodesPerSecond(30)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(100)
    anim = UsdSkel.Animation.Define(stage, ANIM)
    anim.CreateBlendShapesAttr(SHAPES)
    w = anim.CreateBlendShapeWeightsAttr()
    for t in (1, 50, 100):
        w.Set([0.1, 0.2, 0.3], t)
    anim.GetPrim().CreateAttribute("jaw", Sdf.ValueTypeNames.Float).Set(1.0, 1)
    stage.GetRootLayer().Save()
    return path


def _root(shot):
    return Sdf.Layer.FindOrOpen(str(shot))


def _edit(shot, **kw):
    return PosingLayer(shot, _root(shot), **kw)


def _set(layer, t, a=0.5, jaw=3.0, given=("a",)):
    layer.set_pose(ANIM, t, {"a": a, "b": 0.25, "c": 0.0, "jaw": jaw}, blend_shapes=SHAPES,
                   extras={"jaw": Sdf.ValueTypeNames.Float}, given=list(given))


def test_new_layer_stamped_with_the_shot_time(shot):
    layer = _edit(shot)
    _set(layer, 10)
    assert layer.save() == posing_layer_path(shot) == shot.with_name("take_posing.usda")
    saved = Sdf.Layer.FindOrOpen(str(posing_layer_path(shot)))
    assert is_posing_layer(saved) and saved.customLayerData["usdretarget:posingFor"] == "take.usda"
    assert saved.timeCodesPerSecond == 30 and saved.startTimeCode == 1 and saved.endTimeCode == 100
    assert _edit(shot).poses() == {ANIM: {10.0: {"values": {"a": 0.5, "b": 0.25, "c": 0.0, "jaw": 3.0},
                                                 "given": ["a"], "given_values": {"a": 0.5}, "capture": False}}}
    assert layer.save() is None  # nothing changed since


def test_accumulate_replace_and_clear(shot):
    layer = _edit(shot)
    _set(layer, 10)
    _set(layer, 20, a=0.75, given=("a", "jaw"))
    _set(layer, 10, a=0.125)  # the same time again: replaced
    layer.save()
    layer = _edit(shot)
    poses = layer.poses()[ANIM]
    assert sorted(poses) == [10.0, 20.0] and poses[10.0]["values"]["a"] == 0.125
    assert poses[20.0]["given"] == ["a", "jaw"]
    assert layer.clear(10) == [ANIM]
    with pytest.raises(InputError, match=r"no pose at time 10 \(posed times: 20\)"):
        layer.clear(10)
    layer.clear(20)
    layer.save()
    saved = Sdf.Layer.FindOrOpen(str(posing_layer_path(shot)))
    assert saved.GetPrimAtPath("/Char") is None  # nothing posed: no overs left behind
    assert _edit(shot).poses() == {}


def test_strongest_session_sublayer(shot, tmp_path):
    layer = _edit(shot)
    _set(layer, 50, a=0.9)
    layer.save()
    stage = Usd.Stage.Open(str(shot))
    stage.GetSessionLayer().subLayerPaths.append(str(tmp_path / "other.usda"))  # e.g. the labels layer
    Sdf.Layer.CreateNew(str(tmp_path / "other.usda")).Save()
    assert stage.GetPrimAtPath(ANIM).GetAttribute("blendShapeWeights").Get(50)[0] == pytest.approx(0.1)
    assert add_posing_layer(stage, shot) == posing_layer_path(shot)
    assert stage.GetSessionLayer().subLayerPaths[0].endswith("take_posing.usda")
    w = stage.GetPrimAtPath(ANIM).GetAttribute("blendShapeWeights")
    assert w.Get(50)[0] == pytest.approx(0.9)
    # merged: the shot's samples kept elsewhere, the pose inserted/replaced at its time
    assert w.GetTimeSamples() == [1.0, 50.0, 100.0]
    assert list(w.Get(1)) == pytest.approx([0.1, 0.2, 0.3]) and list(w.Get(100)) == pytest.approx([0.1, 0.2, 0.3])
    jaw = stage.GetPrimAtPath(ANIM).GetAttribute("jaw")
    assert jaw.GetTimeSamples() == [1.0, 50.0] and jaw.Get(1) == 1.0 and jaw.Get(50) == 3.0
    assert add_posing_layer(stage, shot) is None
    assert add_posing_layer(Usd.Stage.Open(str(shot)), tmp_path / "none.usda") is None  # no posing layer


def test_refuses_what_it_does_not_own(shot, tmp_path):
    foreign = tmp_path / "notes.usda"
    Sdf.Layer.CreateNew(str(foreign)).Save()
    with pytest.raises(InputError, match="is not a posing layer written by usdretarget pose"):
        _edit(shot, posing_path=foreign)
    with pytest.raises(InputError, match="cannot be the shot itself"):
        _edit(shot, posing_path=shot)
    with pytest.raises(InputError, match="must be a .usda file"):
        _edit(shot, posing_path=tmp_path / "p.usdc")
    other = Sdf.Layer.CreateNew(str(tmp_path / "other_posing.usda"))
    other.customLayerData = {"usdretarget:posingFor": "take.usda"}
    other.timeCodesPerSecond = 24
    other.Save()
    with pytest.raises(InputError, match="timeCodesPerSecond 24 differs from the shot's 30"):
        _edit(shot, posing_path=tmp_path / "other_posing.usda")


def test_failed_save_leaves_the_old_layer_whole(shot, monkeypatch):
    layer = _edit(shot)
    _set(layer, 10)
    layer.save()
    path = posing_layer_path(shot)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    import usdretarget.usd.output as output

    def broken(layer, temp):
        temp.write_text("partial")
        raise OSError("disk full")

    monkeypatch.setattr(output, "_export", broken)
    layer = _edit(shot)
    _set(layer, 20)
    with pytest.raises(InputError, match="cannot write the posing layer"):
        layer.save()
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest
    assert [p.name for p in path.parent.iterdir() if ".tmp-" in p.name] == []


@pytest.mark.parametrize("time, message", [
    (float("nan"), "not a finite time code"), (0.5, "outside the shot"), (101, "outside the shot"),
    (1.0000001, "six significant digits"),
])
def test_pose_time_checks(time, message):
    with pytest.raises(InputError, match=message):
        check_pose_time(time, 1, 100, "take.usda")
    assert check_pose_time(1, 1, 100, "x") == 1.0 and check_pose_time(100, 1, 100, "x") == 100.0


def test_missing_values_refused(shot):
    with pytest.raises(InputError, match="no value for c, jaw at time 5"):
        _edit(shot).set_pose(ANIM, 5, {"a": 1, "b": 1}, blend_shapes=SHAPES,
                             extras={"jaw": Sdf.ValueTypeNames.Float}, given=["a"])
