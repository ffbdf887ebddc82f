"""Blend-shape rigs: reading, numpy deformation against UsdSkel, parameter read/write."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd import rigs

POINTS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0.5, 0.5, 1]], dtype=np.float64)


def _build_character(path, *, with_anim=True, anim_order=("b", "a", "c", "v"), inbetween=True, instance=False):
    """SkelRoot /Char > Skeleton Skel (> SkelAnimation Anim) + Mesh Face with shapes a (sparse), b (dense),
    c (sparse, in-betweens at 0.5 and -0.5), v (a 'viseme' the model never drives)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.1)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    stage.SetTimeCodesPerSecond(30)
    root = UsdSkel.Root.Define(stage, "/Char")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Char/Skel")
    skel.CreateJointsAttr(["root"])
    skel.CreateBindTransformsAttr([Gf.Matrix4d(1)])
    skel.CreateRestTransformsAttr([Gf.Matrix4d(1)])
    mesh = UsdGeom.Mesh.Define(stage, "/Char/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(POINTS.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 3, 2])
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set([0])
    binding.CreateJointWeightsPrimvar(True, 1).Set([1.0])
    names = ["a", "b", "c", "v"]
    binding.CreateBlendShapesAttr(names)
    binding.CreateBlendShapeTargetsRel().SetTargets([mesh.GetPath().AppendChild(n) for n in names])
    a = UsdSkel.BlendShape.Define(stage, "/Char/Face/a")
    a.CreateOffsetsAttr([Gf.Vec3f(0, 0, 1), Gf.Vec3f(0, 0, 2)])
    a.CreatePointIndicesAttr([1, 4])
    b = UsdSkel.BlendShape.Define(stage, "/Char/Face/b")
    b.CreateOffsetsAttr([Gf.Vec3f(0.1 * i, 0, 0) for i in range(5)])
    c = UsdSkel.BlendShape.Define(stage, "/Char/Face/c")
    c.CreateOffsetsAttr([Gf.Vec3f(0, 1, 0), Gf.Vec3f(0, 2, 0)])
    c.CreatePointIndicesAttr([0, 2])
    if inbetween:
        half = c.CreateInbetween("half")
        half.SetOffsets([Gf.Vec3f(0, 0.8, 0), Gf.Vec3f(0, 0.3, 0)])
        half.SetWeight(0.5)
        neg = c.CreateInbetween("neg")
        neg.SetOffsets([Gf.Vec3f(0, -0.5, 0.2), Gf.Vec3f(0, 0, 0)])
        neg.SetWeight(-0.5)
    v = UsdSkel.BlendShape.Define(stage, "/Char/Face/v")
    v.CreateOffsetsAttr([Gf.Vec3f(0, 0, -1)])
    v.CreatePointIndicesAttr([3])
    if with_anim:
        anim = UsdSkel.Animation.Define(stage, "/Char/Skel/Anim")
        anim.CreateBlendShapesAttr(list(anim_order))
        w = anim.CreateBlendShapeWeightsAttr()
        for t in range(1, 5):
            w.Set(Vt.FloatArray([0.1 * t, 0.2, 0.3, 0.05 * t]), t)
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    ctrl = stage.DefinePrim("/Char/Ctrl", "Xform")
    ctrl.CreateAttribute("jaw", Sdf.ValueTypeNames.Float).Set(0.25)
    arr = ctrl.CreateAttribute("sliders", Sdf.ValueTypeNames.FloatArray)
    for t in (1, 3):
        arr.Set(Vt.FloatArray([t, 10.0 + t, 20.0 + t]), t)
    stage.Save()
    return stage


def _usdskel_points(stage, rig, weights):
    mesh = stage.GetPrimAtPath(rig.mesh_path)
    q = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh))
    sub_w, shape_idx, sub_idx = q.ComputeSubShapeWeights(Vt.FloatArray([float(x) for x in weights]))
    pts = Vt.Vec3fArray.FromNumpy(rig.neutral.astype(np.float32))
    assert q.ComputeDeformedPoints(
        sub_w, shape_idx, sub_idx, q.ComputeBlendShapePointIndices(), q.ComputeSubShapePointOffsets(), pts
    )
    return np.asarray(pts, dtype=np.float64)


def test_read_rig_sparse_dense_inbetweens(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    rig = rigs.read_blendshape_rig(stage, "/Char")
    assert rig.names == ("a", "b", "c", "v")
    assert rig.mesh_path == "/Char/Face" and rig.anim_path == "/Char/Skel/Anim"
    assert rig.meters_per_unit == pytest.approx(0.1)
    assert rig.offsets.shape == (4, 5, 3)
    np.testing.assert_allclose(rig.offsets[0, 4], [0, 0, 2])
    np.testing.assert_allclose(rig.offsets[0, 0], 0)
    assert rig.point_indices[1] is None and list(rig.point_indices[0]) == [1, 4]
    assert [w for w, _ in rig.inbetweens["c"]] == [-0.5, 0.5]


@pytest.mark.parametrize("w", [[0.3, 0.7, 0.25, 0.0], [1.0, -0.3, 0.75, 1.0], [0.0, 0.0, 1.4, 0.0],
                               [0.0, 0.0, -0.25, 0.0], [0.0, 0.0, -0.9, 0.5], [0.2, 0.2, 0.5, 0.2]])
def test_deform_matches_blendshape_query_with_inbetweens(tmp_path, w):
    stage = _build_character(tmp_path / "char.usda")
    rig = rigs.read_blendshape_rig(stage, "/Char/Face")
    np.testing.assert_allclose(rigs.deform(rig, w), _usdskel_points(stage, rig, w), atol=1e-6)


def test_deform_vectorised_over_frames(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    rig = rigs.read_blendshape_rig(stage, "/Char")
    W = np.random.default_rng(0).uniform(-1, 1.5, (7, 4))
    out = rigs.deform(rig, W)
    assert out.shape == (7, 5, 3)
    for t in range(7):
        np.testing.assert_allclose(out[t], rigs.deform(rig, W[t]))
    np.testing.assert_allclose(rigs.deform(rig, W, vertices=[4, 0]), out[:, [4, 0]])
    with pytest.raises(InputError, match="columns"):
        rigs.deform(rig, W[:, :3])
    with pytest.raises(InputError, match="out of range"):
        rigs.deform(rig, W, vertices=[5])


@pytest.mark.realdata
def test_real_rigs_against_usdskel(facedata):
    for name in ("ict_facekit_face.usdc", "makehuman_arkit_head.usdc"):
        stage = Usd.Stage.Open(str(facedata / "rigs" / name))
        rig = rigs.read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
        w = np.random.default_rng(3).uniform(0, 1, rig.n_shapes)
        ref = _usdskel_points(stage, rig, w)
        np.testing.assert_allclose(rigs.deform(rig, w), ref, atol=2e-5 * max(1.0, np.abs(ref).max()))
    assert rig.meters_per_unit == pytest.approx(0.1)


def test_blendshape_targets_disagree(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    UsdSkel.BindingAPI(stage.GetPrimAtPath("/Char/Face")).GetBlendShapeTargetsRel().SetTargets(
        [Sdf.Path("/Char/Face/a")]
    )
    with pytest.raises(InputError, match=r"char\.usda.*/Char/Face.*4 skel:blendShapes but 1"):
        rigs.read_blendshape_rig(stage, "/Char")
    with pytest.raises(InputError, match="/Nope"):
        rigs.read_blendshape_rig(stage, "/Nope")


def test_read_parameters_animation_and_patterns(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    track = rigs.read_parameters(stage, "/Char")
    assert track.names == ("b", "a", "c", "v")
    np.testing.assert_allclose(track.times, [1, 2, 3, 4])
    np.testing.assert_allclose(track.values[:, 0], [0.1, 0.2, 0.3, 0.4], rtol=1e-6)
    np.testing.assert_allclose(track.values[:, 1], 0.2, rtol=1e-6)
    sub = rigs.read_parameters(stage, "/Char/Skel/Anim", include=["a", "b", "v"], exclude="v", times=[2.5])
    assert sub.names == ("b", "a")
    np.testing.assert_allclose(sub.values, [[0.25, 0.2]], rtol=1e-6)


def test_read_parameters_named_attributes(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    track = rigs.read_parameters(stage, {"jaw": "/Char/Ctrl.jaw", "s1": "/Char/Ctrl.sliders[1]"})
    np.testing.assert_allclose(track.times, [1, 3])
    np.testing.assert_allclose(track.values, [[0.25, 11.0], [0.25, 13.0]])
    single = rigs.read_parameters(stage, "/Char/Ctrl.sliders[2]", times=[3])
    assert single.names == ("/Char/Ctrl.sliders[2]",) and single.values[0, 0] == 23.0
    with pytest.raises(InputError, match=r"/Char/Ctrl\.sliders\[7\]"):
        rigs.read_parameters(stage, ["/Char/Ctrl.sliders[7]"])
    with pytest.raises(InputError, match="/Char/Ctrl.nothing"):
        rigs.read_parameters(stage, ["/Char/Ctrl.nothing"])
    with pytest.raises(InputError, match="not a float scalar"):
        rigs.read_parameters(stage, ["/Char/Ctrl.sliders"])


def _compose(tmp_path, shot_stage, layer):
    root = Sdf.Layer.CreateNew(str(tmp_path / "root.usda"))
    root.subLayerPaths.append(layer.identifier)
    root.subLayerPaths.append(shot_stage.GetRootLayer().identifier)
    return Usd.Stage.Open(root)


def test_write_copies_undriven_channels_and_clamps(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    before = (tmp_path / "char.usda").read_bytes()
    layer = Sdf.Layer.CreateNew(str(tmp_path / "out.usda"))
    track = rigs.ParameterTrack(("a", "c"), [[0.9, 1.5], [0.1, -0.2]], [2, 3])
    written = rigs.write_parameters(layer, stage, "/Char", track, ranges={"c": (0.0, 1.0)})
    layer.Save()
    assert written == "/Char/Skel/Anim"
    assert (tmp_path / "char.usda").read_bytes() == before
    composed = _compose(tmp_path, stage, layer)
    w = composed.GetAttributeAtPath("/Char/Skel/Anim.blendShapeWeights")
    assert set(w.GetTimeSamples()) == {2.0, 3.0}
    # anim order is (b, a, c, v): b and v come from the input at each time.
    np.testing.assert_allclose(w.Get(2), [0.2, 0.9, 1.0, 0.1], rtol=1e-6)
    np.testing.assert_allclose(w.Get(3), [0.3, 0.1, 0.0, 0.15], rtol=1e-6)


def test_write_creates_and_binds_animation(tmp_path):
    stage = _build_character(tmp_path / "char.usda", with_anim=False)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    track = rigs.ParameterTrack(("c", "a"), [[0.5, 1.0]], [4])
    path = rigs.write_parameters(layer, stage, "/Char", track)
    assert path == "/Char/Skel/RetargetAnim"
    composed = _compose(tmp_path, stage, layer)
    rig = rigs.read_blendshape_rig(composed, "/Char")
    assert rig.anim_path == path
    back = rigs.read_parameters(composed, "/Char")
    assert back.names == ("a", "b", "c", "v")
    np.testing.assert_allclose(back.values, [[1.0, 0.0, 0.5, 0.0]])
    # UsdSkel itself sees the weights through the binding.
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(composed.GetPrimAtPath("/Char"))
    cache.Populate(root, Usd.PrimDefaultPredicate)
    skel_query = cache.GetSkelQuery(UsdSkel.Skeleton(composed.GetPrimAtPath("/Char/Skel")))
    assert skel_query.GetAnimQuery().GetPrim().GetPath() == Sdf.Path(path)


def test_write_named_attribute_specs(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    layer = Sdf.Layer.CreateAnonymous(".usda")
    track = rigs.ParameterTrack(("jaw", "s2"), [[0.5, 7.0], [0.75, 8.0]], [1, 3])
    rigs.write_parameters(layer, stage, None, track, specs={"jaw": "/Char/Ctrl.jaw", "s2": "/Char/Ctrl.sliders[2]"})
    composed = _compose(tmp_path, stage, layer)
    np.testing.assert_allclose(composed.GetAttributeAtPath("/Char/Ctrl.jaw").Get(3), 0.75)
    np.testing.assert_allclose(composed.GetAttributeAtPath("/Char/Ctrl.sliders").Get(3), [3, 13, 8])


def test_write_errors(tmp_path):
    stage = _build_character(tmp_path / "char.usda")
    layer = Sdf.Layer.CreateAnonymous(".usda")
    with pytest.raises(InputError, match="zzz"):
        rigs.write_parameters(layer, stage, "/Char", rigs.ParameterTrack(("zzz",), [[1.0]], [1]))
    with pytest.raises(InputError, match="NaN"):
        rigs.write_parameters(layer, stage, "/Char", rigs.ParameterTrack(("a",), [[np.nan]], [1]))
    with pytest.raises(InputError, match="not a float parameter"):
        rigs.write_parameters(layer, stage, None, rigs.ParameterTrack(("j",), [[1.0]], [1]),
                              specs={"j": "/Char/Ctrl.sliders"})
    assert not layer.GetPrimAtPath("/Char")


def test_instance_proxy_target_is_refused(tmp_path):
    _build_character(tmp_path / "char.usda")
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    hero = shot.DefinePrim("/Hero")
    hero.GetReferences().AddReference(str(tmp_path / "char.usda"))
    hero.SetInstanceable(True)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    track = rigs.ParameterTrack(("a",), [[1.0]], [1])
    with pytest.raises(InputError, match=r"/Hero/Skel/Anim is under an instance proxy.*/Hero"):
        rigs.write_parameters(layer, shot, "/Hero/Skel/Anim", track)
