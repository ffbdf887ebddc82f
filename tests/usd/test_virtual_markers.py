"""Virtual markers: numpy core vs the rig deformer, samplers, head motion, occlusion, and the USD front end."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdretarget.errors import InputError
from usdretarget.usd.rigs import BlendShapeRig, deform, read_blendshape_rig
from usdretarget.usd.virtual_markers import (
    apply_transforms,
    farthest_point_sample,
    head_motion,
    marker_trajectories,
    occlusion_mask,
    select_vertices,
    simulate_markers,
    virtual_marker_set,
)


def _rig(V=40, S=4, seed=0, inbetween=True):
    rng = np.random.default_rng(seed)
    neutral = rng.normal(size=(V, 3))
    offsets = rng.normal(size=(S, V, 3)) * 0.3
    names = tuple(f"s{i}" for i in range(S))
    inb = {names[1]: [(0.5, rng.normal(size=(V, 3)) * 0.3)]} if inbetween else {}
    return BlendShapeRig("/R", "/R/Face", None, None, names, neutral, offsets, inb, (), 0.01)


def test_core_matches_rig_deform_with_inbetweens():
    rig = _rig()
    w = np.random.default_rng(1).uniform(-0.2, 1.3, (7, 4))
    ids = [3, 0, 17, 39]
    inb = {rig.names.index(n): subs for n, subs in rig.inbetweens.items()}
    got = marker_trajectories(rig.neutral, rig.offsets, w, ids, inbetweens=inb)
    np.testing.assert_allclose(got, deform(rig, w)[:, ids], atol=1e-12)
    # one frame, no in-betweens: plain linear blend
    one = marker_trajectories(rig.neutral, rig.offsets, w[0], ids)
    np.testing.assert_allclose(one[0], rig.neutral[ids] + np.einsum("s,svc->vc", w[0], rig.offsets[:, ids]))


def test_core_rejects_bad_input():
    rig = _rig()
    with pytest.raises(InputError, match="columns"):
        marker_trajectories(rig.neutral, rig.offsets, np.zeros((2, 3)), [0])
    with pytest.raises(InputError, match="vertex ids"):
        marker_trajectories(rig.neutral, rig.offsets, np.zeros((2, 4)), [40])
    with pytest.raises(InputError, match="NaN"):
        marker_trajectories(rig.neutral, rig.offsets, np.full((2, 4), np.nan), [0])


def test_farthest_point_sample_spreads_and_respects_candidates():
    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0), [0.0]), -1).reshape(-1, 3)
    ids = farthest_point_sample(g, 4)
    corners = {0, 9, 90, 99}
    assert len(set(ids.tolist()) & corners) >= 3  # the far corners are picked first after the centre
    d = np.linalg.norm(g[ids][:, None] - g[ids][None], axis=2) + np.eye(4) * 1e9
    assert d.min() >= 6.0  # centre first, then the corners
    sub = farthest_point_sample(g, 5, candidates=range(50, 100))
    assert np.all(sub >= 50) and len(set(sub.tolist())) == 5
    np.testing.assert_array_equal(farthest_point_sample(g, 5, random_state=3), farthest_point_sample(g, 5, random_state=3))
    assert farthest_point_sample(g, 3, start=42)[0] == 42
    with pytest.raises(InputError):
        farthest_point_sample(g, 101)
    with pytest.raises(InputError):
        farthest_point_sample(g, 2, start=3, candidates=[1, 2])


def test_head_motion_is_rigid_bounded_and_seeded():
    t = np.arange(300) / 30.0
    M = head_motion(t, rotation_deg=4.0, translation_m=0.02, pivot_m=np.array([0.1, 0.2, 0.3]), random_state=0)
    R = M[:, :3, :3]
    np.testing.assert_allclose(R @ np.transpose(R, (0, 2, 1)), np.tile(np.eye(3), (300, 1, 1)), atol=1e-12)
    angle = np.degrees(np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert 1.0 < angle.max() <= 4.0 * np.sqrt(3) + 1e-9
    pts = np.random.default_rng(0).normal(size=(300, 6, 3))
    moved = apply_transforms(pts, M)
    dist = lambda p: np.linalg.norm(p[:, :, None] - p[:, None], axis=3)  # noqa: E731
    np.testing.assert_allclose(dist(moved), dist(pts), atol=1e-10)
    pivot_moved = apply_transforms(np.tile([0.1, 0.2, 0.3], (300, 1, 1)), M)[:, 0]
    assert np.abs(pivot_moved - [0.1, 0.2, 0.3]).max() <= 0.02 + 1e-12  # the pivot only translates
    np.testing.assert_array_equal(M, head_motion(t, rotation_deg=4.0, translation_m=0.02, pivot_m=np.array([0.1, 0.2, 0.3]), random_state=0))
    assert np.max(np.abs(np.diff(M[:, 3, :3], axis=0))) < 0.005  # smooth


def test_occlusion_mask_rate():
    v = occlusion_mask(30000, 10, rate_hz=0.2, mean_duration_s=0.5, frame_rate=30.0, random_state=0)
    frac = 1.0 - v.mean()
    assert 0.05 < frac < 0.15  # about rate * duration = 0.1 (bursts overlap a little)
    starts = np.sum(v[:-1] & ~v[1:], axis=0)
    assert np.all(np.abs(starts / 1000.0 - 0.2) < 0.05)
    assert occlusion_mask(10, 3, rate_hz=0.0).all()


def test_simulate_markers_noise_occlusion_and_input_validity():
    rig = _rig(inbetween=False)
    w = np.random.default_rng(2).uniform(0, 1, (4000, 4))
    ids = np.arange(10)
    take_valid = np.ones(4000, bool)
    take_valid[100:110] = False
    sim = simulate_markers(rig.neutral, rig.offsets, w, ids, meters_per_unit=0.01, noise_m=0.001,
                           occlusion_rate_hz=0.1, valid=take_valid, random_state=7)
    assert sim.points.shape == (4000, 10, 3)
    assert not sim.valid[100:110].any() and np.all(sim.points[~sim.valid] == 0)
    resid = (sim.points - sim.clean)[sim.valid]
    assert resid.std() == pytest.approx(0.001, rel=0.05)
    np.testing.assert_allclose(sim.clean, marker_trajectories(rig.neutral, rig.offsets, w, ids) * 0.01)
    again = simulate_markers(rig.neutral, rig.offsets, w, ids, meters_per_unit=0.01, noise_m=0.001,
                             occlusion_rate_hz=0.1, valid=take_valid, random_state=7)
    np.testing.assert_array_equal(sim.points, again.points)
    X, obs = sim.flatten()
    assert X.shape == (4000, 30) and np.array_equal(obs[:, 3], sim.valid[:, 1])
    clean = simulate_markers(rig.neutral, rig.offsets, w[:5], ids, meters_per_unit=0.01)
    np.testing.assert_array_equal(clean.points, clean.clean)
    assert clean.valid.all()


def _rig_stage(path, rig: BlendShapeRig):
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, rig.meters_per_unit)
    root = UsdSkel.Root.Define(stage, "/Rig")
    stage.SetDefaultPrim(root.GetPrim())
    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skel")
    skel.CreateJointsAttr(["root"])
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    anim = UsdSkel.Animation.Define(stage, "/Rig/Skel/Anim")
    anim.CreateBlendShapesAttr(list(rig.names))
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([anim.GetPath()])
    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(rig.neutral.astype(np.float32)))
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateBlendShapesAttr(list(rig.names))
    targets = []
    for s, name in enumerate(rig.names):
        bs = UsdSkel.BlendShape.Define(stage, f"/Rig/Face/{name}")
        bs.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(rig.offsets[s].astype(np.float32)))
        targets.append(bs.GetPath())
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    mesh.GetPrim().CreateAttribute("facedata:landmarks68", Sdf.ValueTypeNames.IntArray).Set(Vt.IntArray([5, 1, 9]))
    mesh.GetPrim().CreateAttribute("facedata:rigidVertices", Sdf.ValueTypeNames.IntArray).Set(Vt.IntArray(list(range(20, 40))))
    stage.GetRootLayer().Save()
    return stage


def test_usd_front_end_with_named_set_and_weights(tmp_path):
    rig0 = _rig(inbetween=False)
    stage = _rig_stage(tmp_path / "rig.usda", rig0)
    rig = read_blendshape_rig(stage, "/Rig")
    sel = select_vertices(stage, rig, vertex_set_name="facedata:landmarks68", rigid_set_name="facedata:rigidVertices", n_rigid=3)
    assert sel.names[:3] == ("landmarks68_00", "landmarks68_01", "landmarks68_02")
    assert sel.rigid == ("rigid_00", "rigid_01", "rigid_02") and np.all(sel.ids[3:] >= 20)
    w = np.random.default_rng(0).uniform(0, 1, (6, 2))
    ms, sim = virtual_marker_set(stage, "/Rig", weights=w, weight_names=["s2", "s0"], selection=sel,
                                 times=np.arange(6) + 100.0)
    full = np.zeros((6, 4))
    full[:, 2], full[:, 0] = w[:, 0], w[:, 1]
    np.testing.assert_allclose(ms.points, deform(rig, full)[:, sel.ids] * 0.01, atol=1e-6)
    np.testing.assert_allclose(ms.times, np.arange(6) + 100.0)
    assert ms.rigid_names == sel.rigid and ms.names == sel.names
    with pytest.raises(InputError, match="no blend shape"):
        virtual_marker_set(stage, "/Rig", weights=w, weight_names=["s2", "nope"], selection=sel)
    with pytest.raises(InputError, match="no vertex set attribute"):
        select_vertices(stage, rig, vertex_set_name="facedata:missing")
    with pytest.raises(InputError, match="chosen twice"):
        select_vertices(stage, rig, ids=[5], vertex_set_name="facedata:landmarks68")


def test_usd_front_end_from_an_imported_take_keeps_gaps(tmp_path):
    """Animation read from a SkelAnimation with retarget:valid: invalid rows stay invalid markers."""
    rig0 = _rig(inbetween=False)
    stage = _rig_stage(tmp_path / "rig.usda", rig0)
    anim_layer = Sdf.Layer.CreateNew(str(tmp_path / "take.usda"))
    take = Usd.Stage.Open(anim_layer)
    anim = UsdSkel.Animation.Define(take, "/Take/Anim")
    anim.CreateBlendShapesAttr(["s1", "s3", "extra"])
    flags = anim.GetPrim().CreateAttribute("retarget:valid", Sdf.ValueTypeNames.Bool, custom=True)
    w = anim.CreateBlendShapeWeightsAttr()
    for t in range(5):
        flags.Set(t != 2, t)
        if t != 2:
            w.Set(Vt.FloatArray([0.1 * t, 0.5, 0.9]), t)
    take.Save()
    with pytest.raises(InputError, match="channel\\(s\\) extra of /Take/Anim"):
        virtual_marker_set(stage, "/Rig", animation="/Take/Anim", anim_stage=take)
    ms, _ = virtual_marker_set(stage, "/Rig", animation="/Take/Anim", anim_stage=take, strict=False)
    np.testing.assert_allclose(ms.times, np.arange(5))
    np.testing.assert_array_equal(ms.valid[:, 0], [True, True, False, True, True])
    rig = read_blendshape_rig(stage, "/Rig")
    expect = deform(rig, np.array([[0, 0.3, 0, 0.5], [0, 0.4, 0, 0.5]]))[:, [5, 1, 9]] * 0.01
    np.testing.assert_allclose(ms.points[[3, 4]], expect, atol=1e-6)


def test_ict_landmarks_from_a_real_take(facedata):
    from usdretarget.io.llf import read_live_link_face

    stage = Usd.Stage.Open(str(facedata / "rigs" / "ict_facekit_face.usdc"))
    rig = read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
    take = read_live_link_face(facedata / "performances" / "facial.csv.gz")
    # ARKit -> ICT names (MANIFEST): side suffix Left/Right -> _L/_R, browInnerUp/cheekPuff to both sides
    names, cols = [], []
    for j, n in enumerate(take.curve_names):
        if n in rig.names:  # jawLeft, mouthRight ... are directions, not sides
            names.append(n); cols.append(j)
        elif n in ("browInnerUp", "cheekPuff"):
            names += [n + "_L", n + "_R"]
            cols += [j, j]
        elif n.endswith("Left"):
            names.append(n[:-4] + "_L"); cols.append(j)
        elif n.endswith("Right"):
            names.append(n[:-5] + "_R"); cols.append(j)
        elif n != "tongueOut":
            names.append(n); cols.append(j)
    assert set(names) <= set(rig.names)
    sel = select_vertices(stage, rig, vertex_set_name="facedata:landmarks68")
    ms, sim = virtual_marker_set(stage, rig.skel_root, weights=take.weights[:300, cols], weight_names=names,
                                 selection=sel, noise_m=0.0005, random_state=0)
    assert ms.points.shape == (300, 68, 3)
    motion = np.ptp(sim.clean, axis=0).max(axis=1)  # meters per marker over the clip
    assert 0.0005 < np.median(motion) < 0.03 and 0.005 < motion.max() < 0.05  # mm to cm of real facial motion


def test_farthest_point_sample_from_seed_set():
    g = np.stack(np.meshgrid(np.arange(10.0), np.arange(10.0), [0.0]), -1).reshape(-1, 3)
    picks = farthest_point_sample(g, 3, seed_ids=[0, 99])
    assert 0 not in picks and 99 not in picks
    assert set(picks[:2].tolist()) == {9, 90}  # the corners farthest from the two seeds


def test_imported_live_link_take_drives_the_ict_face(facedata, tmp_path):
    """import-llf output -> SkelAnimation with ARKit names -> ICT face through the ARKit->ICT channel map."""
    from usdretarget.io.llf import read_live_link_face
    from usdretarget.usd.capture_layers import write_live_link_take
    from usdretarget.usd.channel_map import arkit_to_ict_map

    take = read_live_link_face(facedata / "performances" / "apfel.csv.gz")
    take.times_s, take.weights, take.angles, take.valid = (a[200:260] for a in (take.times_s, take.weights, take.angles, take.valid))
    assert not take.valid.all()  # this window holds lost-tracking rows
    out = write_live_link_take(take, tmp_path / "apfel.usdc", start=1)
    rig_stage = Usd.Stage.Open(str(facedata / "rigs" / "ict_facekit_face.usdc"))
    ms, sim = virtual_marker_set(rig_stage, "/ICTFace", animation="/apfel/Skel/Anim",
                                 anim_stage=Usd.Stage.Open(str(out)), channel_map=arkit_to_ict_map())
    assert ms.points.shape == (60, 68, 3) and ms.time_codes_per_second == 30.0
    np.testing.assert_array_equal(ms.valid.all(axis=1), take.valid)
    rig = read_blendshape_rig(rig_stage, "/ICTFace")
    A = arkit_to_ict_map().matrix(take.curve_names, rig.names)
    k = int(np.flatnonzero(take.valid)[5])
    expect = deform(rig, take.weights[k] @ A)[select_vertices(rig_stage, rig, vertex_set_name="facedata:landmarks68").ids]
    np.testing.assert_allclose(ms.points[k], expect * 0.01, atol=1e-6)
    with pytest.raises(InputError, match="pass a channel_map"):
        from pxr import Usd as _Usd

        virtual_marker_set(rig_stage, "/ICTFace", animation="/apfel/Skel/Anim", anim_stage=_Usd.Stage.Open(str(out)))


def test_select_landmarks_plus_farthest_matches_the_benchmark_markers(facedata):
    """68 landmarks + 40 farthest face vertices: the benchmark protocol's marker set."""
    from usdretarget.realdata import ict_markers

    stage = Usd.Stage.Open(str(facedata / "rigs" / "ict_facekit_face.usdc"))
    rig = read_blendshape_rig(stage, "/ICTFace")
    sel = select_vertices(stage, rig, vertex_set_name="facedata:landmarks68", n_farthest=40,
                          farthest_candidates=range(9409), rigid_set_name="facedata:rigidVertices", n_rigid=4)
    np.testing.assert_array_equal(sel.ids[:108], ict_markers(facedata)[1])
    assert len(sel.names) == 112 and sel.rigid == ("rigid_00", "rigid_01", "rigid_02", "rigid_03")


def test_head_motion_is_undone_by_head_stabilisation():
    """Virtual head motion and usd.stabilize agree on conventions: stabilised markers equal the clean ones up to
    one fixed rigid transform."""
    from usdretarget.usd.markers import MarkerSet
    from usdretarget.usd.stabilize import stabilize_head

    rig = _rig(V=40, S=4, inbetween=False)
    rig.offsets[:, 30:] = 0.0  # vertices 30..39 move only with the head
    ids = np.r_[0:10, 30:36]
    w = np.random.default_rng(4).uniform(0, 1, (120, 4))
    sim = simulate_markers(rig.neutral, rig.offsets, w, ids, meters_per_unit=0.1, head_rotation_deg=8.0,
                           head_translation_m=0.05, random_state=1)
    assert np.abs(sim.points - sim.clean).max() > 0.01  # the head really moved
    names = tuple(f"m{i}" for i in ids)
    ms = MarkerSet(names=names, points=sim.points, valid=sim.valid, times=np.arange(120.0),
                   time_codes_per_second=30.0, prim_path="/M", rigid_names=names[10:])
    stab, _ = stabilize_head(ms)
    A, B = stab.points[0], sim.clean[0]
    ca, cb = A.mean(0), B.mean(0)
    U, _, Vt_ = np.linalg.svd((A - ca).T @ (B - cb))
    R = U @ np.diag([1, 1, np.sign(np.linalg.det(U @ Vt_))]) @ Vt_
    aligned = (stab.points - ca) @ R + cb
    np.testing.assert_allclose(aligned, sim.clean, atol=1e-8)
