"""The steps build_real_shot is made of that need no facedata: the marker blocks, occlusion, head-motion checks."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget import realdata as rd
from usdretarget.errors import InputError


def _take(name, n, m, offset):
    rows = np.arange(n, dtype=float)[:, None]
    markers = offset + rows + np.arange(3 * m)[None, :] / 1000.0
    return rd.TakeData(name, np.arange(n) / 60.0, np.zeros((n, 52)), markers, markers, np.zeros((n, 4)))


def _inputs(m=70):
    lab, pose, test = _take("L", 10, m, 100.0), _take("P", 8, m, 200.0), _take("T", 12, m, 300.0)
    return rd._Inputs(names=tuple(f"c{k}" for k in range(52)), rig=None, ids=np.arange(m), lab=lab, pose=pose,
                      test=test, label_rows=np.array([4, 1, 7]), unl_src=np.array([0, 5]),
                      unl_tgt=np.array([2, 3]), perf_rows=np.array([3, 4, 6]))


def test_virtual_capture_blocks_times_and_names():
    d = _inputs()
    cap = rd._virtual_capture(d)
    # labelled at 1001.., unlabelled at 2001.., the performance at 3001.. with the take's timing in 30 fps codes
    np.testing.assert_allclose(cap.times, [1001, 1002, 1003, 2001, 2002, 3001, 3001.5, 3002.5])
    assert cap.points.shape == (8, 70, 3) and cap.valid.all() and cap.rigid_names == ()
    # rows in block order: labels of the label take, unlabelled test rows, performance rows
    np.testing.assert_allclose(cap.points[:, 0, 0], [104, 101, 107, 300, 305, 303, 304, 306])
    np.testing.assert_allclose(cap.points[0, 1], [104.003, 104.004, 104.005])  # marker m at columns 3m..3m+2
    assert cap.marker_names[:2] == ["landmark00", "landmark01"] and cap.marker_names[68:] == ["face00", "face01"]


def test_occlusion_only_in_the_performance_block():
    d = _inputs()
    cap = rd._virtual_capture(d)
    rng = np.random.default_rng(3)
    rd._add_occlusion(cap, 3, rate_hz=50.0, duration_s=0.05, rng=rng)
    assert cap.valid[:-3].all() and not cap.valid[-3:].all()
    assert np.all(cap.points[~cap.valid] == 0.0)
    assert np.all(cap.points[cap.valid] != 0.0)


def test_head_motion_needs_three_rigid_markers():
    cap = rd._virtual_capture(_inputs())
    with pytest.raises(InputError, match="n_rigid >= 3"):
        rd._add_head_motion(cap, _inputs(), 4.0, 0.0, np.random.default_rng(0))
