"""Head stabilisation: recovers known rigid head motion, robust to frames with few rigid markers."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom
from scipy.spatial.transform import Rotation

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.markers import MarkerSet
from usdretarget.usd.stabilize import kabsch, stabilize_head, write_head_transforms

RIGID = ("templeL", "templeR", "forehead", "noseBridge")


def _capture(T=40, seed=0):
    """Head-fixed face (4 rigid + 3 moving markers) under a known per-frame head motion."""
    rng = np.random.default_rng(seed)
    rigid = np.array([[-0.07, 0.0, 0.05], [0.07, 0.0, 0.05], [0.0, 0.06, 0.09], [0.0, 0.02, 0.1]])
    face = np.array([[-0.03, -0.05, 0.09], [0.03, -0.05, 0.09], [0.0, -0.08, 0.08]])
    local = np.repeat(np.vstack([rigid, face])[None], T, axis=0)
    local[:, 4:, 1] += 0.01 * np.sin(np.linspace(0, 6, T))[:, None]  # expression motion
    rot = Rotation.from_rotvec(rng.normal(scale=0.2, size=(T, 3)))
    trans = rng.normal(scale=0.05, size=(T, 3))
    world = np.einsum("tij,tmj->tmi", rot.as_matrix(), local) + trans[:, None]
    names = RIGID + ("mouthL", "mouthR", "chin")
    ms = MarkerSet(names, world, np.ones((T, 7), bool), np.arange(T, dtype=float), 30.0, "/M", RIGID)
    return ms, local, rot, trans


def _check_consistent(stab, H, original):
    back = np.einsum("tmi,tij->tmj", stab.points, H[:, :3, :3]) + H[:, None, 3, :3]
    np.testing.assert_allclose(back[stab.valid], original.points[stab.valid], atol=1e-9)


def test_recovers_head_motion_first_reference():
    ms, local, rot, trans = _capture()
    stab, H = stabilize_head(ms, reference="first")
    assert H.shape == (40, 4, 4)
    # Stabilised points equal the head-fixed points expressed in frame 0's pose: constant rigid markers.
    np.testing.assert_allclose(stab.points[:, :4], np.broadcast_to(ms.points[0, :4], (40, 4, 3)), atol=1e-9)
    # Expression motion survives relative to the rigid markers.
    d = np.linalg.norm(stab.points[:, 4] - stab.points[:, 0], axis=1)
    np.testing.assert_allclose(d, np.linalg.norm(local[:, 4] - local[:, 0], axis=1), atol=1e-9)
    _check_consistent(stab, H, ms)


def test_mean_reference_and_weights():
    ms, local, *_ = _capture()
    stab, H = stabilize_head(ms, weights=[1, 1, 2, 0.5])
    spread = stab.points[:, :4].std(axis=0).max()
    assert spread < 1e-9
    # The mean reference is congruent to the head-fixed layout.
    ref = stab.points[0, :4]
    for i in range(4):
        for j in range(4):
            assert np.linalg.norm(ref[i] - ref[j]) == pytest.approx(np.linalg.norm(local[0, i] - local[0, j]), abs=1e-9)
    _check_consistent(stab, H, ms)


@pytest.mark.parametrize("fill", ["hold", "interpolate"])
def test_frames_with_too_few_rigid_markers(fill):
    ms, *_ = _capture(T=12)
    valid = ms.valid.copy()
    valid[5, :2] = False  # only two rigid markers left at frame 5
    valid[0, [0, 1, 3]] = False  # frame 0 too: nothing before it to hold
    noisy = MarkerSet(ms.names, np.where(valid[..., None], ms.points, 0.0), valid, ms.times, 30.0, "/M", RIGID)
    stab, H = stabilize_head(noisy, reference="mean", fill=fill)
    assert np.all(np.isfinite(H)) and np.all(stab.points[~valid] == 0)
    if fill == "hold":
        np.testing.assert_allclose(H[5], H[4])
        np.testing.assert_allclose(H[0], H[1])
    else:
        r = Rotation.from_matrix(np.transpose(H[[4, 5, 6], :3, :3], (0, 2, 1)))
        mid = Rotation.from_matrix(np.transpose(H[[4, 6], :3, :3], (0, 2, 1)))
        assert (r[1] * mid[0].inv()).magnitude() == pytest.approx((mid[1] * r[1].inv()).magnitude(), rel=1e-6)
        np.testing.assert_allclose(H[5, 3, :3], 0.5 * (H[4, 3, :3] + H[6, 3, :3]), atol=1e-12)


def test_kabsch_flags_collinear_and_sparse_frames():
    P = np.zeros((2, 4, 3))
    P[:, :, 0] = np.arange(4)  # collinear markers
    P[1] = np.random.default_rng(0).normal(size=(4, 3))
    W = np.array([[1, 1, 1, 1], [1, 1, 0, 0]], dtype=float)
    _, _, ok = kabsch(P, P.copy(), W)
    assert ok.tolist() == [False, False]
    R, t, ok = kabsch(P[1:], P[1:] + 1.0, np.ones((1, 4)))
    assert ok[0]
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(t[0], 1.0)


def test_errors():
    ms, *_ = _capture(T=4)
    with pytest.raises(InputError, match="at least three rigid markers"):
        stabilize_head(ms, rigid_names=["templeL", "templeR"])
    with pytest.raises(InputError, match="no rigid markers"):
        stabilize_head(ms, rigid_names=["templeL", "templeR", "ear"])
    with pytest.raises(InputError, match="weights"):
        stabilize_head(ms, weights=[1, 1])
    bad = MarkerSet(ms.names, ms.points, np.zeros((4, 7), bool), ms.times, 30.0, "/M", RIGID)
    with pytest.raises(InputError, match="no frame with three valid rigid markers"):
        stabilize_head(bad)


def test_write_head_transforms_reproduces_capture():
    ms, *_ = _capture(T=5)
    stab, H = stabilize_head(ms)
    layer = Sdf.Layer.CreateAnonymous(".usda")
    write_head_transforms(layer, "/Head", ms.times, H)
    stage = Usd.Stage.Open(layer)
    xf = UsdGeom.Xformable(stage.GetPrimAtPath("/Head"))
    for i in range(5):
        np.testing.assert_allclose(np.array(xf.ComputeLocalToWorldTransform(float(i))), H[i], atol=1e-12)
