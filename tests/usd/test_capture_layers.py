"""Live Link Face take -> USD layer: names, times from timecodes, gaps flagged invalid, metadata, atomic save."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

from usdretarget.errors import InputError
from usdretarget.io.llf import ARKIT_NAMES, EXPECTED_HEADER, read_live_link_face
from usdretarget.usd.capture_layers import VALID_ATTR, take_time_codes, write_live_link_take


def _take_file(tmp_path):
    rng = np.random.default_rng(0)
    w = rng.uniform(0, 1, (5, 52))
    ang = rng.uniform(-0.3, 0.3, (5, 9))
    def row(tc, i):
        return ",".join([tc, "61"] + [f"{v:.8f}" for v in w[i]] + [f"{v:.8f}" for v in ang[i]])
    lines = [
        ",".join(EXPECTED_HEADER),
        row("10:00:00:00.000", 0),
        row("10:00:00:02.000", 1),
        "10:00:00:04.000,0",
        row("10:00:00:08.000", 3),  # a dropped row before
        row("10:00:00:10.000", 4),
    ]
    path = tmp_path / "take.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, w, ang


def test_take_layer_contents(tmp_path):
    path, w, ang = _take_file(tmp_path)
    take = read_live_link_face(path)
    out = write_live_link_take(take, tmp_path / "take.usda", fps=24.0, start=101.0)
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 24.0
    root = stage.GetDefaultPrim()
    assert root.GetName() == "take" and root.IsA(UsdSkel.Root)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/take/Skel/Anim"))
    assert tuple(anim.GetBlendShapesAttr().Get()) == ARKIT_NAMES
    assert UsdSkel.BindingAPI(stage.GetPrimAtPath("/take/Skel")).GetAnimationSourceRel().GetTargets() == [anim.GetPath()]
    codes = 101.0 + np.array([0, 2, 4, 8, 10]) / 60.0 * 24.0
    weights = anim.GetBlendShapeWeightsAttr()
    np.testing.assert_allclose(weights.GetTimeSamples(), codes[[0, 1, 3, 4]])  # no sample in the gap
    for i in (0, 1, 3, 4):
        np.testing.assert_allclose(np.asarray(weights.Get(codes[i])), w[i], atol=1e-6)
    valid = anim.GetPrim().GetAttribute(VALID_ATTR)
    np.testing.assert_allclose(valid.GetTimeSamples(), codes)
    assert [valid.Get(c) for c in codes] == [True, True, False, True, True]
    yaw = anim.GetPrim().GetAttribute("liveLinkFace:leftEyeYaw")
    assert yaw.GetTypeName() == Sdf.ValueTypeNames.Float
    assert yaw.Get(codes[3]) == pytest.approx(ang[3, 3], abs=1e-6)
    data = stage.GetRootLayer().customLayerData
    assert data["startTimecode"] == "10:00:00:00.000"
    assert data["liveLinkFace"]["invalidRows"] == 1 and data["liveLinkFace"]["rows"] == 5
    # no temporary file left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["take.csv", "take.usda"]


def test_time_codes_snap_only_when_asked_and_safe(tmp_path):
    path, _, _ = _take_file(tmp_path)
    take = read_live_link_face(path)
    np.testing.assert_allclose(take_time_codes(take, 30.0), [0, 1, 2, 4, 5])
    take.times_s = take.times_s + np.array([0, 0.004, -0.003, 0.002, 0.0])
    assert not np.all(take_time_codes(take, 30.0) == np.round(take_time_codes(take, 30.0)))
    np.testing.assert_array_equal(take_time_codes(take, 30.0, 10.0, snap_tolerance=0.5), [10, 11, 12, 14, 15])
    with pytest.raises(InputError, match="fps"):
        take_time_codes(take, 0.0)


@pytest.mark.parametrize(
    "name", ["alex_rom_3", "alex_rom_4", "S07-001", "S88-001", "facial", "apfel"]
)
def test_every_real_take(facedata, tmp_path, name):
    take = read_live_link_face(facedata / "performances" / f"{name}.csv.gz")
    out = write_live_link_take(take, tmp_path / f"{name}.usdc")
    stage = Usd.Stage.Open(str(out))
    prim = stage.GetDefaultPrim()
    anim = UsdSkel.Animation(stage.GetPrimAtPath(prim.GetPath().AppendPath("Skel/Anim")))
    weights = anim.GetBlendShapeWeightsAttr()
    assert weights.GetNumTimeSamples() == int(take.valid.sum())
    valid = anim.GetPrim().GetAttribute(VALID_ATTR)
    codes = np.asarray(valid.GetTimeSamples())
    assert codes.size == take.n_frames
    np.testing.assert_allclose(codes, take.times_s * 30.0, atol=1e-9)
    np.testing.assert_array_equal([valid.Get(t) for t in codes], take.valid)
    k = int(np.flatnonzero(take.valid)[-1])
    np.testing.assert_allclose(np.asarray(weights.Get(codes[k])), take.weights[k], atol=1e-6)
    assert stage.GetRootLayer().customLayerData["startTimecode"] == take.start_timecode


def test_bad_output_path(tmp_path):
    path, _, _ = _take_file(tmp_path)
    take = read_live_link_face(path)
    with pytest.raises(InputError, match="must end in"):
        write_live_link_take(take, tmp_path / "take.txt")
    with pytest.raises(InputError, match="does not exist"):
        write_live_link_take(take, tmp_path / "nope" / "take.usda")
