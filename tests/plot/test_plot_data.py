"""What the pictures show, read from a run's output: curves, stddev, variance, labels, and the deformed character
checked against UsdSkel's own blend-shape evaluation."""

import numpy as np
import pytest
from sample_shot import run_sample_shot
from pxr import Usd, UsdGeom, UsdSkel, Vt

from usdretarget.errors import InputError
from usdretarget.usd.retargeted_shot import (busiest, capture_at, check_frame, frame_pose, load_retargeted,
                                             select_parameters)


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    return run_sample_shot(tmp_path_factory.mktemp("plotdata") / "shot")


@pytest.fixture(scope="module")
def shot(ran):
    return load_retargeted(ran)


def test_reads_curves_stddev_variance_and_labels(shot, ran):
    stage = Usd.Stage.Open(str(ran.with_name("shot_retargeted.usda")))
    anim = stage.GetPrimAtPath("/Character/Anim")
    assert shot.anim_path == "/Character/Anim" and shot.graph == "/Graph"
    assert shot.values.shape == (200, 13) and shot.times[0] == 1 and shot.times[-1] == 200
    assert shot.names[-1] == "jawRotate"
    np.testing.assert_allclose(shot.values[49, :12], np.asarray(anim.GetAttribute("blendShapeWeights").Get(50)))
    assert shot.values[49, 12] == pytest.approx(anim.GetAttribute("jawRotate").Get(50))
    std = np.asarray(anim.GetAttribute("retarget:stddev").Get(50))
    np.testing.assert_allclose(shot.stddev[49], std)  # the sample writes stddev in the same order as the names
    assert shot.variance[49] == pytest.approx(anim.GetAttribute("retarget:variance").Get(50))
    assert shot.label_times.size == 16 and 6.0 in shot.label_times


def test_busiest_ranks_by_variance_over_the_shot():
    values = np.column_stack([np.zeros(10), np.arange(10.0), 3 * np.arange(10.0), np.ones(10)])
    assert busiest(values, 2) == [2, 1]
    assert busiest(values, 10) == [2, 1, 0, 3]


def test_unknown_parameter_and_frame_are_named(shot):
    with pytest.raises(InputError, match=r"unknown parameters nope of /Character/Anim \(known: browsUp"):
        select_parameters(shot, ["smileL", "nope"])
    with pytest.raises(InputError, match=r"--frame 500: outside the shot \(/Character/Anim has frames 1-200\)"):
        check_frame(shot, 500)
    with pytest.raises(InputError, match=r"--frame 7.5: not a frame of /Character/Anim \(nearest 7\)"):
        check_frame(shot, 7.5)


def _usdskel_points(stage, mesh_path, anim_path, time):
    """World-space points of the mesh at ``time`` deformed by UsdSkel's BlendShapeQuery."""
    mesh = stage.GetPrimAtPath(mesh_path)
    binding = UsdSkel.BindingAPI(mesh)
    query = UsdSkel.BlendShapeQuery(binding)
    anim = UsdSkel.Animation(stage.GetPrimAtPath(anim_path))
    anim_names = list(anim.GetBlendShapesAttr().Get())
    anim_weights = list(anim.GetBlendShapeWeightsAttr().Get(time))
    by_name = dict(zip(anim_names, anim_weights))
    mesh_weights = Vt.FloatArray([by_name.get(n, 0.0) for n in binding.GetBlendShapesAttr().Get()])
    sub_weights, shape_index, sub_index = query.ComputeSubShapeWeights(mesh_weights)
    points = UsdGeom.Mesh(mesh).GetPointsAttr().Get()
    ok = query.ComputeDeformedPoints(sub_weights, shape_index, sub_index, query.ComputeBlendShapePointIndices(),
                                     query.ComputeSubShapePointOffsets(), points)
    assert ok
    m = np.array(UsdGeom.Xformable(mesh).ComputeLocalToWorldTransform(time))
    p = np.asarray(points, dtype=np.float64)
    return p @ m[:3, :3] + m[3, :3]


@pytest.mark.parametrize("time", [36.0, 108.0, 141.0])
def test_render_uses_the_points_usdskel_deforms(shot, time):
    pose = frame_pose(shot, time)
    assert pose.mesh_path == "/Character/Face"
    expected = _usdskel_points(shot.stage, "/Character/Face", "/Character/Anim", time)
    assert np.abs(expected - pose.neutral).max() > 0.05  # the frame is not the rest pose: the check can fail
    np.testing.assert_allclose(pose.points, expected, atol=1e-4)
    assert set(pose.controls) == {"jawRotate"} and len(pose.weights) == 12
    assert pose.triangles.shape[1] == 3 and pose.triangles.max() < len(pose.points)


def test_capture_is_the_graphs_markers_at_the_frame(shot):
    from usdretarget.usd.markers import read_markers

    capture = capture_at(shot, 108.0)
    assert capture.kind == "markers" and capture.prim_path == "/Actor/Markers"
    ms = read_markers(shot.stage, "/Actor/Markers", times=[108.0])
    np.testing.assert_array_equal(capture.points, ms.points[0])
    assert not capture.valid.all()  # the sample occludes a marker at 108


def test_fan_triangulation_of_mixed_faces():
    from usdretarget.usd.retargeted_shot import _triangles

    stage = Usd.Stage.CreateInMemory()
    mesh = UsdGeom.Mesh.Define(stage, "/M")
    mesh.CreateFaceVertexCountsAttr([3, 4, 5])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11])
    tris = _triangles(mesh, Usd.TimeCode.Default())
    assert tris.tolist() == [[0, 1, 2], [3, 4, 5], [3, 5, 6], [7, 8, 9], [7, 9, 10], [7, 10, 11]]
