"""Marker sets through the composed stage: offsets, scales, clips, units, ids, head space, errors."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.markers import VALID_PRIMVAR, MarkerSet, read_markers, write_markers

NAMES = ("browL", "browR", "nose", "jaw")


def _markers(t=6, m=4, seed=0, times=None):
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=0.05, size=(t, m, 3))
    valid = np.ones((t, m), bool)
    valid[2, 1] = False
    valid[3, 1] = False
    valid[0, 3] = False
    return MarkerSet(NAMES[:m], pts, valid, np.arange(t, dtype=float) if times is None else times,
                     30.0, "/Mocap/Markers", ("browL", "nose"), capture_rate=120.0)


def _layer(path, *, mpu, tcps, up="Z"):
    layer = Sdf.Layer.CreateNew(str(path))
    layer.pseudoRoot.SetInfo("metersPerUnit", mpu)
    layer.pseudoRoot.SetInfo("upAxis", up)
    layer.timeCodesPerSecond = tcps
    layer.framesPerSecond = tcps
    return layer


def test_roundtrip_meters_per_unit_0p1(tmp_path):
    ms = _markers()
    layer = _layer(tmp_path / "mocap.usda", mpu=0.1, tcps=30)
    write_markers(layer, "/Mocap/Markers", ms, meters_per_unit=0.1)
    layer.Save()
    stage = Usd.Stage.Open(str(tmp_path / "mocap.usda"))
    back = read_markers(stage, "/Mocap/Markers")
    assert back.names == ms.names and back.rigid_names == ("browL", "nose")
    assert back.capture_rate == 120.0 and back.time_codes_per_second == 30.0
    np.testing.assert_array_equal(back.valid, ms.valid)
    np.testing.assert_allclose(back.points[ms.valid], ms.points[ms.valid], atol=1e-7)
    assert np.all(back.points[~ms.valid] == 0)
    # In the file: scene units (decimetres), no NaN, invalid points hold the last valid value.
    raw = np.asarray(stage.GetAttributeAtPath("/Mocap/Markers.points").Get(3))
    np.testing.assert_allclose(raw[1], ms.points[1, 1] / 0.1, rtol=1e-5)
    assert np.asarray(stage.GetAttributeAtPath("/Mocap/Markers.points").Get(0))[3].tolist() == [0, 0, 0]
    assert "nan" not in (tmp_path / "mocap.usda").read_text().lower()
    prim = stage.GetPrimAtPath("/Mocap/Markers")
    assert prim.HasAPI("MocapMarkersAPI") and prim.IsA(UsdGeom.Points)
    assert prim in list(stage.Traverse())  # ancestors are defined, so default traversal finds it
    assert UsdGeom.PrimvarsAPI(prim).GetPrimvar("mocap:valid").GetInterpolation() == UsdGeom.Tokens.vertex


def test_flatten_layout_and_select():
    ms = _markers()
    x, obs = ms.flatten()
    assert x.shape == (6, 12)
    np.testing.assert_array_equal(x[4, 3:6], ms.points[4, 1])
    assert not obs[2, 3:6].any() and np.isnan(x[2, 3:6]).all() and obs[2, :3].all()
    sub = ms.select(["nose", "browL"])
    np.testing.assert_array_equal(sub.points[:, 0], ms.points[:, 2])
    with pytest.raises(InputError, match="chin"):
        ms.select(["chin"])


def test_120fps_mocap_under_24fps_shot_with_offset_and_units(tmp_path):
    t = np.arange(0, 24, dtype=float)  # 24 samples at 120 fps = 0.2 s
    ms = _markers(t=t.size, times=t)
    mocap = _layer(tmp_path / "mocap120.usda", mpu=0.001, tcps=120)  # millimetres
    mocap.defaultPrim = "Mocap"
    write_markers(mocap, "/Mocap/Markers", ms, meters_per_unit=0.001)
    mocap.Save()
    shot_layer = _layer(tmp_path / "shot.usda", mpu=0.1, tcps=24)
    shot_layer.Save()
    shot = Usd.Stage.Open(shot_layer)
    actor = shot.DefinePrim("/Actor")
    actor.GetReferences().AddReference(mocap.identifier, Sdf.Path("/Mocap"), Sdf.LayerOffset(offset=10, scale=2))
    back = read_markers(shot, "/Actor/Markers")
    # 120 -> 24 tcps rescales by 1/5, the offset's scale doubles it, then +10 frames.
    np.testing.assert_allclose(back.times, 10 + t * 2 / 5)
    np.testing.assert_allclose(back.seconds, 10 / 24 + (t / 120) * 2)
    # Units from the defining (mocap) layer, not the shot's 0.1.
    np.testing.assert_allclose(back.points[ms.valid], ms.points[ms.valid], atol=1e-6)
    explicit = read_markers(shot, "/Actor/Markers", scale=0.1)
    np.testing.assert_allclose(explicit.points[ms.valid], ms.points[ms.valid] / 0.001 * 0.1, atol=1e-6)
    # Resample on shot frames: linear interpolation of points between samples.
    frames = read_markers(shot, "/Actor/Markers", times=[10.0, 11.0])
    np.testing.assert_allclose(frames.points[1, 0], 0.5 * (ms.points[2, 0] + ms.points[3, 0]), atol=1e-6)


def test_value_clips_are_honoured(tmp_path):
    ms = _markers(t=8)
    clip = _layer(tmp_path / "clip.usda", mpu=0.01, tcps=30)
    write_markers(clip, "/Clip", ms, meters_per_unit=0.01)
    clip.Save()
    stage = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.1)
    prim = UsdGeom.Points.Define(stage, "/M").GetPrim()
    prim.CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray).Set(list(ms.names))
    prim.CreateAttribute(VALID_PRIMVAR, Sdf.ValueTypeNames.BoolArray)  # clips give values, not properties
    clips = Usd.ClipsAPI(prim)
    clips.SetClipAssetPaths([Sdf.AssetPath("./clip.usda")])
    clips.SetClipPrimPath("/Clip")
    clips.SetClipActive([(100.0, 0)])
    clips.SetClipTimes([(100.0, 0.0), (107.0, 7.0)])
    stage.Save()
    back = read_markers(stage, "/M")
    np.testing.assert_allclose(back.times, 100 + np.arange(8))
    np.testing.assert_allclose(back.points[ms.valid], ms.points[ms.valid], atol=1e-6)
    np.testing.assert_array_equal(back.valid, ms.valid)


def test_ids_map_a_point_cache_onto_fixed_markers(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    pts = UsdGeom.Points.Define(stage, "/P")
    pts.GetPrim().CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray).Set(list(NAMES))
    frames = {0: [3, 0, 1], 1: [1, 2], 2: [0, 1, 2, 3]}
    for t, ids in frames.items():
        pts.GetPointsAttr().Set(Vt.Vec3fArray([Gf.Vec3f(i, t, 0) for i in ids]), t)
        pts.GetIdsAttr().Set(Vt.Int64Array(ids), t)
    ms = read_markers(stage, "/P", scale=1.0)
    assert ms.valid.tolist() == [[True, True, False, True], [False, True, True, False], [True] * 4]
    np.testing.assert_allclose(ms.points[1, 2], [2, 1, 0])
    np.testing.assert_allclose(ms.points[0, 3], [3, 0, 0])


def test_relative_to_head_removes_head_motion(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    local = np.random.default_rng(2).normal(size=(5, 3))
    head = UsdGeom.Xform.Define(stage, "/Rig/Head")
    xf = head.AddTransformOp()
    pts = UsdGeom.Points.Define(stage, "/Rig/Head/Markers")
    for t in range(4):
        m = Gf.Matrix4d().SetRotate(Gf.Rotation(Gf.Vec3d(0, 0, 1), 20 * t)) * Gf.Matrix4d().SetTranslate(
            Gf.Vec3d(t, 2, 0))
        xf.Set(m, t)
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)), t)
    world = read_markers(stage, "/Rig/Head/Markers")
    assert not np.allclose(world.points[3], local, atol=1e-3)
    rel = read_markers(stage, "/Rig/Head/Markers", relative_to="/Rig/Head")
    np.testing.assert_allclose(rel.points, np.broadcast_to(local, (4, 5, 3)), atol=1e-5)
    loc = read_markers(stage, "/Rig/Head/Markers", world=False)
    np.testing.assert_allclose(loc.points[2], local, atol=1e-6)


def test_include_exclude_patterns(tmp_path):
    layer = Sdf.Layer.CreateAnonymous(".usda")
    write_markers(layer, "/M", _markers(), meters_per_unit=1.0)
    stage = Usd.Stage.Open(layer)
    ms = read_markers(stage, "/M", include="brow*", exclude="*R")
    assert ms.names == ("browL",) and ms.points.shape == (6, 1, 3) and ms.rigid_names == ("browL",)


def _points_stage(counts=(3, 3), nan=False):
    stage = Usd.Stage.CreateInMemory()
    pts = UsdGeom.Points.Define(stage, "/P")
    for t, n in enumerate(counts):
        value = np.zeros((n, 3), np.float32)
        if nan and t == 1:
            value[1, 0] = np.nan
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(value), t)
    return stage, pts


def test_bad_input_errors_name_the_prim():
    stage, pts = _points_stage()
    with pytest.raises(InputError, match="/Nope not found"):
        read_markers(stage, "/Nope")
    stage.DefinePrim("/X", "Xform")
    with pytest.raises(InputError, match="/X is a Xform"):
        read_markers(stage, "/X")
    still = UsdGeom.Points.Define(stage, "/Still")
    still.GetPointsAttr().Set(Vt.Vec3fArray(2))
    with pytest.raises(InputError, match="/Still.points has no time samples"):
        read_markers(stage, "/Still")
    stage2, _ = _points_stage(counts=(3, 4))
    with pytest.raises(InputError, match=r"/P\.points has 3 points at time 0 but 4 at time 1.*no ids"):
        read_markers(stage2, "/P")
    stage3, p3 = _points_stage(nan=True)
    with pytest.raises(InputError, match="NaN/inf for marker m1 at time 1"):
        read_markers(stage3, "/P")
    # The same NaN is fine when the marker is flagged invalid at that frame.
    valid = p3.GetPrim().CreateAttribute(VALID_PRIMVAR, Sdf.ValueTypeNames.BoolArray)
    valid.Set(Vt.BoolArray([True, True, True]), 0)
    valid.Set(Vt.BoolArray([True, False, True]), 1)
    assert read_markers(stage3, "/P").valid.tolist() == [[True] * 3, [True, False, True]]
    pts.GetPrim().CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.IntArray).Set([1, 2, 3])
    with pytest.raises(InputError, match="mocap:markerNames is int"):
        read_markers(stage, "/P")
    pts.GetPrim().RemoveProperty("mocap:markerNames")
    pts.GetPrim().CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray).Set(["a", "b"])
    with pytest.raises(InputError, match="3 points but 2 mocap:markerNames"):
        read_markers(stage, "/P")


def test_write_refuses_nan_and_mismatched_units():
    ms = _markers()
    bad = MarkerSet(ms.names, ms.points.copy(), ms.valid, ms.times)
    bad.points[1, 0, 0] = np.nan
    layer = Sdf.Layer.CreateAnonymous(".usda")
    with pytest.raises(InputError, match="browL is NaN/inf at time 1"):
        write_markers(layer, "/M", bad, meters_per_unit=1.0)
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    with pytest.raises(InputError, match="metersPerUnit is 0.01"):
        write_markers(layer, "/M", ms, meters_per_unit=0.1)
    assert not layer.GetPrimAtPath("/M")
