"""Labelled pairs and unlabelled sources: timecodes through offsets, several takes, refusal of generated input."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.correspondences import load_labeled, load_unlabeled, read_correspondences
from usdretarget.usd.markers import MarkerSet, write_markers

NAMES = ("a", "b", "c")


def _mocap(path, seed, n=60, tcps=120.0):
    """A 120 fps take with its own labels (authored in mocap time codes) under /Take."""
    rng = np.random.default_rng(seed)
    ms = MarkerSet(NAMES, rng.normal(size=(n, 3, 3)) * 0.01, np.ones((n, 3), bool), np.arange(n, dtype=float), tcps,
                   "/Take/Markers")
    layer = Sdf.Layer.CreateNew(str(path))
    layer.timeCodesPerSecond = tcps
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.001)
    layer.defaultPrim = "Take"
    write_markers(layer, "/Take/Markers", ms, meters_per_unit=0.001)
    layer.Save()
    stage = Usd.Stage.Open(layer)
    for i, (st, pt) in enumerate([(10, 1), (30, 2)]):
        lab = stage.DefinePrim(f"/Take/Labels/L{i}", "RetargetLabel")
        lab.GetRelationship("source").SetTargets(["/Take/Markers"])
        lab.GetAttribute("sourceTime").Set(Sdf.TimeCode(st))
        lab.GetRelationship("poseAnimation").SetTargets(["/Take/Poses"])
        lab.GetAttribute("poseTime").Set(Sdf.TimeCode(pt))
    # Placeholder so the relationship target resolves inside the take; the shot provides the real library.
    stage.OverridePrim("/Take/Poses")
    stage.Save()
    return ms


def _shot(tmp_path, *, generated_take=False):
    m1 = _mocap(tmp_path / "take1.usda", 1)
    m2 = _mocap(tmp_path / "take2.usda", 2)
    if generated_take:
        layer = Sdf.Layer.FindOrOpen(str(tmp_path / "take2.usda"))
        layer.customLayerData = {"usdretarget:generated": True}
        layer.Save()
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.SetTimeCodesPerSecond(24)
    for name, offset in (("Take1", 100.0), ("Take2", 500.0)):
        prim = shot.DefinePrim(f"/Actor/{name}")
        prim.GetReferences().AddReference(f"./{name.lower()}.usda", Sdf.LayerOffset(offset=offset))
    lib = UsdSkel.Animation.Define(shot, "/Library/Poses")
    lib.CreateBlendShapesAttr(["jawOpen", "smile"])
    for t in (1, 2, 3):
        lib.CreateBlendShapeWeightsAttr().Set(Vt.FloatArray([0.1 * t, 0.2 * t]), t)
    # The pose library lives in the shot: its label times are stage times, authored (overridden) here,
    # while the source times stay in the takes' own time codes and move with the reference offsets.
    for name in ("Take1", "Take2"):
        for i in range(2):
            over = shot.OverridePrim(f"/Actor/{name}/Labels/L{i}")
            over.GetRelationship("poseAnimation").SetTargets(["/Library/Poses"])
            over.GetAttribute("poseTime").Set(Sdf.TimeCode(i + 1))
    unl = shot.DefinePrim("/Actor/Unlabeled", "RetargetUnlabeledSource")
    unl.GetRelationship("source").SetTargets(["/Actor/Take1/Markers"])
    unl.GetAttribute("startTime").Set(Sdf.TimeCode(102))
    unl.GetAttribute("endTime").Set(Sdf.TimeCode(104))
    unl.GetAttribute("sampleCount").Set(5)
    old = shot.DefinePrim("/Actor/OldAnim", "RetargetUnlabeledSource")
    old.GetRelationship("source").SetTargets(["/Library/Poses"])
    shot.Save()
    return shot, m1, m2


def test_labels_from_several_takes_through_offsets(tmp_path):
    shot, m1, m2 = _shot(tmp_path)
    corr = read_correspondences(shot, "/Actor")
    assert corr.takes == ("/Actor/Take1/Markers", "/Actor/Take2/Markers")
    times = [(lab.source_path.split("/")[2], lab.source_time) for lab in corr.labels]
    # 120 -> 24 tcps scales mocap time codes by 1/5, then the reference offset applies.
    assert times == [("Take1", 102.0), ("Take1", 106.0), ("Take2", 502.0), ("Take2", 506.0)]
    assert [lab.pose_time for lab in corr.labels] == [1.0, 2.0, 1.0, 2.0]
    assert all(lab.pose_animation_path == "/Library/Poses" for lab in corr.labels)
    markers, poses = load_labeled(shot, corr)
    np.testing.assert_allclose(markers.points[0], m1.points[10], atol=1e-7)
    np.testing.assert_allclose(markers.points[3], m2.points[30], atol=1e-7)
    np.testing.assert_allclose(markers.times, [102, 106, 502, 506])
    assert poses.names == ("jawOpen", "smile")
    np.testing.assert_allclose(poses.values, [[0.1, 0.2], [0.2, 0.4], [0.1, 0.2], [0.2, 0.4]], rtol=1e-6)


def test_unlabeled_sources(tmp_path):
    shot, m1, _ = _shot(tmp_path)
    corr = read_correspondences(shot, "/Actor")
    by_path = {u.path: u for u in corr.unlabeled}
    perf = by_path["/Actor/Unlabeled"]
    assert (perf.kind, perf.start_time, perf.end_time, perf.sample_count) == ("markers", 102.0, 104.0, 5)
    old = by_path["/Actor/OldAnim"]
    assert (old.kind, old.start_time, old.end_time, old.sample_count) == ("animation", None, None, 0)
    frames = load_unlabeled(shot, perf)
    np.testing.assert_allclose(frames.times, 102 + np.arange(11) / 5)
    np.testing.assert_allclose(frames.points[0], m1.points[10], atol=1e-7)
    poses = load_unlabeled(shot, old)
    assert poses.values.shape == (3, 2)


def test_generated_inputs_are_refused(tmp_path):
    shot, *_ = _shot(tmp_path, generated_take=True)
    with pytest.raises(InputError, match=r"/Actor/Take2.*generated by usdretarget.*take2\.usda"):
        read_correspondences(shot, "/Actor")


def test_bad_labels(tmp_path):
    shot, *_ = _shot(tmp_path)
    lab = shot.GetPrimAtPath("/Actor/Take1/Labels/L0")
    lab.GetAttribute("sourceTime").Set(Sdf.TimeCode(10_000))
    with pytest.raises(InputError, match=r"/Actor/Take1/Labels/L0\.sourceTime = .* outside the samples"):
        read_correspondences(shot, "/Actor")
    lab.GetAttribute("sourceTime").Set(Sdf.TimeCode(10))
    lab.GetRelationship("poseAnimation").SetTargets(["/Actor/Take1/Markers"])
    with pytest.raises(InputError, match="expected a pose-library SkelAnimation"):
        read_correspondences(shot, "/Actor")
    lab.GetRelationship("poseAnimation").SetTargets(["/Library/Poses", "/Library/Other"])
    with pytest.raises(InputError, match=r"poseAnimation must target exactly one prim, has 2"):
        read_correspondences(shot, "/Actor")
    lab.GetRelationship("poseAnimation").SetTargets(["/Library/Poses"])
    lab.GetRelationship("source").SetTargets(["/Library"])
    with pytest.raises(InputError, match="expected a marker set"):
        read_correspondences(shot, "/Actor")
    with pytest.raises(InputError, match="/Nope not found"):
        read_correspondences(shot, "/Nope")


def test_bad_unlabeled_range(tmp_path):
    shot, *_ = _shot(tmp_path)
    shot.GetPrimAtPath("/Actor/Unlabeled").GetAttribute("endTime").Set(Sdf.TimeCode(50))
    with pytest.raises(InputError, match="startTime 102 after endTime 50"):
        read_correspondences(shot, "/Actor/Unlabeled")
