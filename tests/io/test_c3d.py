"""C3D reader on small files written with the ``c3d`` package itself (skipped when it is not installed)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture
from usdretarget.io.c3d_reader import read_c3d, write_c3d

c3d = pytest.importorskip("c3d", reason="the optional 'c3d' package is not installed: C3D tests skipped")


def _write_with_library(path, frames, labels, *, rate=100.0, units="mm  ", start=1, scale=-1.0):
    writer = c3d.Writer(point_rate=rate, point_units=units, point_scale=scale)
    writer.set_point_labels(labels)
    writer.add_frames([(p.astype(np.float32), np.array([])) for p in frames])
    writer.set_start_frame(start)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open(path, "wb") as handle:
            writer.write(handle)


def _frames(T=5, M=3):
    out = []
    for t in range(T):
        p = np.zeros((M, 5))
        p[:, :3] = np.arange(3 * M).reshape(M, 3) + 10.0 * t + 1.0
        p[:, 4] = 3  # camera mask
        out.append(p)
    out[1][M - 1, 3] = -1  # residual -1: a gap
    out[3][0, :3] = 0.0  # exported as zeros: a gap
    return out


def test_library_written_file(tmp_path):
    path = tmp_path / "cap.c3d"
    frames = _frames()
    _write_with_library(path, frames, ["LBrow", "RBrow", "Chin"], rate=100.0, units="mm  ", start=7)
    cap = read_c3d(path)
    assert cap.names == ("LBrow", "RBrow", "Chin")
    assert cap.rate == 100.0 and cap.units == "mm" and cap.meters_per_unit == pytest.approx(1e-3)
    np.testing.assert_array_equal(cap.frames, np.arange(7, 12))
    expected_valid = np.ones((5, 3), bool)
    expected_valid[1, 2] = expected_valid[3, 0] = False
    np.testing.assert_array_equal(cap.valid, expected_valid)
    for t in range(5):
        for m in range(3):
            if expected_valid[t, m]:
                np.testing.assert_allclose(cap.points[t, m], frames[t][m, :3], rtol=1e-6)
    assert np.all(cap.points[~cap.valid] == 0)
    # zeros as data when asked
    assert read_c3d(path, zeros_are_gaps=False).valid[3, 0]


def test_integer_points_and_cm_units(tmp_path):
    path = tmp_path / "int.c3d"
    frames = _frames(T=4, M=2)
    _write_with_library(path, frames, ["A", "B"], units="cm  ", scale=0.5)
    cap = read_c3d(path)
    assert cap.units == "cm" and cap.meters_per_unit == pytest.approx(0.01)
    np.testing.assert_allclose(cap.points[0], frames[0][:, :3], atol=0.5)


def test_roundtrip_helper(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(6, 4, 3))
    valid = rng.uniform(size=(6, 4)) > 0.2
    pts[~valid] = 0
    cap = MarkerCapture(tuple("abcd"), pts, valid, np.arange(1, 7), 240.0, "m", 1.0, Path("x"), up_axis="Z")
    write_c3d(tmp_path / "r.c3d", cap)
    got = read_c3d(tmp_path / "r.c3d")
    assert got.up_axis == "Z"
    np.testing.assert_array_equal(got.valid, valid)
    np.testing.assert_allclose(got.points, pts, atol=1e-6)
    assert got.rate == 240.0 and got.units == "m"


def test_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="file not found"):
        read_c3d(tmp_path / "none.c3d")
    small = tmp_path / "small.c3d"
    small.write_bytes(b"not a c3d")
    with pytest.raises(InputError, match="not a C3D file"):
        read_c3d(small)
    junk = tmp_path / "junk.c3d"
    junk.write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)))
    with pytest.raises(InputError, match=str(junk).replace("\\", "\\\\")):
        read_c3d(junk)
    good = tmp_path / "good.c3d"
    _write_with_library(good, _frames(T=200, M=8), [f"m{i}" for i in range(8)])
    raw = good.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(raw[: len(raw) - 4096])
    with pytest.raises(InputError, match="truncated"):
        read_c3d(cut)
