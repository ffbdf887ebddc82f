"""The shot-authoring building blocks: what each writes, read back through pxr and through the project's readers."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdSkel

import usdretarget  # noqa: F401  (registers the schemas)
from usdretarget.usd import shot_authoring as sa
from usdretarget.usd.correspondences import read_correspondences
from usdretarget.usd.markers import read_markers
from usdretarget.usd.rigs import read_blendshape_rig, read_parameters

SHAPES = ("smile", "blink", "jawOpen")


def _layer(tmp_path, name="layer.usda", **kw):
    kw = {"documentation": "a test layer", "meters_per_unit": 0.01, "time_codes_per_second": 24.0, **kw}
    return sa.create_layer(tmp_path / name, **kw)


def test_create_layer_authors_the_shot_metadata_and_replaces_a_file(tmp_path):
    (tmp_path / "layer.usda").write_text("not usd")
    stage = _layer(tmp_path, meters_per_unit=0.1, time_codes_per_second=30.0, up_axis="Z")
    sa.set_time_range(stage, 1001, 1100)
    path = sa.save_layer(stage)
    assert path == (tmp_path / "layer.usda").resolve()
    layer = Sdf.Layer.OpenAsAnonymous(str(path))
    assert layer.documentation == "a test layer"
    assert layer.pseudoRoot.GetInfo("metersPerUnit") == pytest.approx(0.1)
    assert layer.pseudoRoot.GetInfo("upAxis") == "Z"
    assert layer.timeCodesPerSecond == 30.0 and layer.framesPerSecond == 30.0  # fps defaults to the time codes'
    assert (layer.startTimeCode, layer.endTimeCode) == (1001.0, 1100.0)


def test_frames_per_second_can_differ_from_time_codes(tmp_path):
    stage = _layer(tmp_path, time_codes_per_second=120.0, frames_per_second=24.0)
    assert stage.GetTimeCodesPerSecond() == 120.0 and stage.GetFramesPerSecond() == 24.0
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)


def test_compose_root_layer_and_default_prims(tmp_path):
    sub = _layer(tmp_path, "sub.usda")
    sa.define_prim(sub, "/Character", "Xform", default_prim=True)
    sa.save_layer(sub)
    root = _layer(tmp_path, "shot.usda")
    sa.compose_root_layer(root, ["./sub.usda"], default_prim="/Character", custom_layer_data={"k": {"n": 3}})
    sa.save_layer(root)
    layer = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "shot.usda"))
    assert list(layer.subLayerPaths) == ["./sub.usda"]
    assert layer.defaultPrim == "Character"
    assert layer.customLayerData == {"k": {"n": 3}}
    stage = Usd.Stage.Open(str(tmp_path / "shot.usda"))
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/Character")
    assert Sdf.Layer.OpenAsAnonymous(str(tmp_path / "sub.usda")).defaultPrim == "Character"


def test_animation_samples_at_the_given_time_codes(tmp_path):
    stage = _layer(tmp_path)
    sa.define_skel_animation(stage, "/Anim", SHAPES)
    times = np.array([1001.0, 1002.0, 1004.5])
    weights = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [1.0, 0.0, 0.25]])
    sa.write_animation_samples(stage, "/Anim", times, weights)
    anim = UsdSkel.Animation.Get(stage, "/Anim")
    attr = anim.GetBlendShapeWeightsAttr()
    assert attr.GetTimeSamples() == [1001.0, 1002.0, 1004.5]
    assert not attr.HasAuthoredValue() or attr.Get() is None  # no default without default_weights
    np.testing.assert_allclose(np.array(attr.Get(1004.5)), weights[2], rtol=1e-6)
    assert list(anim.GetBlendShapesAttr().Get()) == list(SHAPES)
    assert not anim.GetJointsAttr().HasAuthoredValue()
    track = read_parameters(stage, "/Anim")  # the project's reader sees the same rows at the same times
    np.testing.assert_allclose(track.times, times)
    np.testing.assert_allclose(track.values, weights, rtol=1e-6)
    assert track.names == SHAPES


def test_animation_with_joints_default_and_a_float_control(tmp_path):
    stage = _layer(tmp_path)
    sa.define_skel_animation(stage, "/Anim", SHAPES, joints=("head", "jaw"), default_weights=[0, 0, 0],
                             documentation="the anim")
    sa.add_float_control(stage, "/Anim", "jawRotate", default=2.5, units="degrees", documentation="jaw")
    sa.write_animation_samples(stage, "/Anim", [1, 5], np.zeros((2, 3)), controls={"jawRotate": [10.0, 20.0]})
    anim = UsdSkel.Animation.Get(stage, "/Anim")
    assert list(anim.GetJointsAttr().Get()) == ["head", "jaw"]
    assert [tuple(t) for t in anim.GetTranslationsAttr().Get()] == [(0, 0, 0), (0, 0, 0)]
    assert [r.GetReal() for r in anim.GetRotationsAttr().Get()] == [1.0, 1.0]  # identity quaternions
    assert [tuple(s) for s in anim.GetScalesAttr().Get()] == [(1, 1, 1), (1, 1, 1)]
    assert list(anim.GetBlendShapeWeightsAttr().Get()) == [0, 0, 0]
    assert anim.GetPrim().GetDocumentation() == "the anim"
    jaw = anim.GetPrim().GetAttribute("jawRotate")
    assert jaw.GetTypeName() == Sdf.ValueTypeNames.Float and jaw.GetCustomDataByKey("units") == "degrees"
    assert jaw.Get() == 2.5 and jaw.GetTimeSamples() == [1.0, 5.0]
    assert jaw.Get(5) == 20.0 and jaw.Get(3) == pytest.approx(15.0)  # linear between samples


def test_animation_samples_must_match_the_times(tmp_path):
    stage = _layer(tmp_path)
    sa.define_skel_animation(stage, "/Anim", SHAPES)
    with pytest.raises(ValueError, match="do not match 3 times"):
        sa.write_animation_samples(stage, "/Anim", [1, 2, 3], np.zeros((2, 3)))


def test_labels_and_unlabeled_sources_read_back_as_correspondences(tmp_path):
    stage = _layer(tmp_path)
    sa.define_prim(stage, "/Actor", "Xform")
    n, names = 10, ("a", "b", "c")
    pts = np.arange(n * 9, dtype=float).reshape(n, 3, 3)
    sa.define_marker_points(stage, "/Actor/Markers", names=names, points=pts, valid=np.ones((n, 3), bool),
                            times=101 + np.arange(n), capture_rate=24.0)
    sa.define_skel_animation(stage, "/Poses", SHAPES)
    sa.write_animation_samples(stage, "/Poses", [1, 2], np.eye(3)[:2])
    sa.define_prim(stage, "/Corr", "Scope")
    sa.define_label(stage, "/Corr/L1", source="/Actor/Markers", source_time=103, pose_animation="/Poses",
                    pose_time=2, custom_data={"facedata:row": 7})
    sa.define_unlabeled_source(stage, "/Corr/Range", source="/Actor/Markers", start_time=104, end_time=108,
                               sample_count=3)
    sa.define_unlabeled_source(stage, "/Corr/All", source="/Poses")

    label = stage.GetPrimAtPath("/Corr/L1")
    assert label.GetTypeName() == "RetargetLabel" and label.GetCustomDataByKey("facedata:row") == 7
    assert label.GetRelationship("source").GetTargets() == [Sdf.Path("/Actor/Markers")]
    assert label.GetAttribute("sourceTime").GetTypeName() == Sdf.ValueTypeNames.TimeCode
    everything = stage.GetPrimAtPath("/Corr/All")
    assert not everything.GetAttribute("startTime").HasAuthoredValue()
    assert not everything.GetAttribute("endTime").HasAuthoredValue()

    corr = read_correspondences(stage, "/Corr")
    (lab,) = corr.labels
    assert (lab.source_path, lab.source_time, lab.pose_animation_path, lab.pose_time) == (
        "/Actor/Markers", 103.0, "/Poses", 2.0)
    ranges = {u.path: u for u in corr.unlabeled}
    r = ranges["/Corr/Range"]
    assert (r.source_path, r.kind, r.start_time, r.end_time, r.sample_count) == (
        "/Actor/Markers", "markers", 104.0, 108.0, 3)
    a = ranges["/Corr/All"]
    assert (a.kind, a.start_time, a.end_time, a.sample_count) == ("animation", None, None, 0)


def test_marker_points_round_trip_and_refuse_nan(tmp_path):
    stage = _layer(tmp_path)
    n = 4
    pts = np.random.default_rng(0).normal(size=(n, 3, 3)).round(3)
    valid = np.ones((n, 3), bool)
    valid[2, 1] = False
    sa.define_marker_points(stage, "/M", names=("a", "b", "c"), points=pts, valid=valid, times=[5, 6, 7, 8],
                            capture_rate=60.0, rigid_names=("a",), width=0.4)
    ms = read_markers(stage, "/M")
    assert ms.names == ("a", "b", "c") and ms.rigid_names == ("a",) and ms.capture_rate == 60.0
    np.testing.assert_allclose(ms.times, [5, 6, 7, 8])
    np.testing.assert_array_equal(ms.valid, valid)
    np.testing.assert_allclose(ms.points[valid], pts[valid] * 0.01, rtol=1e-6)  # read in meters (cm layer)
    assert list(UsdGeom.Points(stage.GetPrimAtPath("/M")).GetWidthsAttr().Get()) == [pytest.approx(0.4)]
    bad = pts.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sa.define_marker_points(stage, "/N", names=("a", "b", "c"), points=bad, valid=valid, times=[5, 6, 7, 8],
                                capture_rate=60.0)


def test_character_from_scratch_reads_as_a_blend_shape_rig(tmp_path):
    stage = _layer(tmp_path, "character.usda")
    sa.define_skel_root(stage, "/Char", translate=(1.0, 2.0, 3.0))
    sa.define_skeleton(stage, "/Char/Skel", ("head",), animation_source="/Char/Anim")
    sa.define_skel_animation(stage, "/Char/Anim", SHAPES[:2], joints=("head",))
    pts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    shapes = {"smile": (np.array([1, 2]), np.array([[0, 0.5, 0], [0, 0.25, 0]])),
              "blink": (np.array([0]), np.array([[0, 0, 1.0]]))}
    sa.define_blend_shape_mesh(stage, "/Char/Face", skeleton="/Char/Skel", points=pts, face_vertex_counts=[4],
                               face_vertex_indices=[0, 1, 2, 3], blend_shapes=shapes)
    rig = read_blendshape_rig(stage, "/Char")
    assert rig.names == ("smile", "blink") and rig.anim_path == "/Char/Anim"
    np.testing.assert_allclose(rig.neutral, pts)
    np.testing.assert_allclose(rig.offsets[0, 2], [0, 0.25, 0])
    np.testing.assert_allclose(rig.offsets[1, 0], [0, 0, 1.0])
    assert rig.offsets[0, 0].tolist() == [0, 0, 0]
    m = UsdGeom.Xformable(stage.GetPrimAtPath("/Char")).ComputeLocalToWorldTransform(0)
    assert tuple(m.ExtractTranslation()) == (1.0, 2.0, 3.0)


def test_add_reference_composes_the_referenced_prim(tmp_path):
    rig = _layer(tmp_path, "rig.usda")
    sa.define_prim(rig, "/Head", "Xform", default_prim=True)
    sa.define_prim(rig, "/Head/Mesh", "Mesh")
    sa.save_layer(rig)
    char = _layer(tmp_path, "char.usda")
    sa.define_prim(char, "/Character", "SkelRoot", default_prim=True)
    sa.add_reference(char, "/Character", "./rig.usda", "/Head")
    sa.define_prim(char, "/Other", "Xform")
    sa.add_reference(char, "/Other", "./rig.usda")  # the asset's defaultPrim
    assert char.GetPrimAtPath("/Character/Mesh").GetTypeName() == "Mesh"
    assert char.GetPrimAtPath("/Other/Mesh").IsValid()


def test_remove_prim_and_property(tmp_path):
    stage = _layer(tmp_path)
    prim = sa.define_prim(stage, "/G/N", "Xform")
    prim.CreateAttribute("inputs:x", Sdf.ValueTypeNames.Float).Set(1.0)
    assert sa.remove_property(stage, "/G/N", "inputs:x") and not prim.HasAttribute("inputs:x")
    assert sa.remove_prim(stage, "/G/N") and not stage.GetPrimAtPath("/G/N")
