"""TRC reader: round trip, gaps, units, and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture, meters_per_unit
from usdretarget.io.trc import read_trc, write_trc


def _capture(T=8, M=3, units="mm", rate=120.0, first=1):
    rng = np.random.default_rng(0)
    points = rng.normal(size=(T, M, 3)) * 50.0
    valid = np.ones((T, M), bool)
    valid[2, 1] = valid[3, 1] = valid[5, 0] = False
    points[~valid] = 0.0
    names = tuple(f"M{m}" for m in range(M))
    return MarkerCapture(names, points, valid, np.arange(first, first + T), rate, units, meters_per_unit(units), Path("x"))


def test_roundtrip_with_gaps(tmp_path):
    cap = _capture(first=5)
    write_trc(tmp_path / "a.trc", cap)
    got = read_trc(tmp_path / "a.trc")
    assert got.names == cap.names and got.rate == 120.0 and got.units == "mm"
    assert got.meters_per_unit == pytest.approx(0.001)
    np.testing.assert_array_equal(got.frames, np.arange(5, 13))
    np.testing.assert_array_equal(got.valid, cap.valid)
    np.testing.assert_allclose(got.points, cap.points, atol=1e-5)
    np.testing.assert_allclose(got.times_s, np.arange(8) / 120.0)
    np.testing.assert_allclose(got.points_m(), cap.points * 1e-3, atol=1e-8)


def test_hand_written_file_with_trailing_gap_and_spaces(tmp_path):
    text = (
        "PathFileType\t4\t(X/Y/Z)\thand.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n"
        "60.00\t60.00\t3\t2\tm\t60.00\t1\t3\n"
        "Frame#\tTime\tNose\t\t\tChin\t\t\n"
        "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
        "\n"
        "1\t0.0\t0.1\t0.2\t0.3\t1\t2\t3\n"
        "2\t0.0167\t0.1\t0.2\t0.3\n"  # Chin missing (trailing fields dropped)
        "3\t0.0333\tNaN\t0.2\t0.3\t1\t2\t3\n"  # Nose NaN
    )
    (tmp_path / "hand.trc").write_text(text)
    got = read_trc(tmp_path / "hand.trc")
    assert got.names == ("Nose", "Chin") and got.meters_per_unit == 1.0 and got.rate == 60.0
    np.testing.assert_array_equal(got.valid, [[True, True], [True, False], [False, True]])
    assert np.all(got.points[~got.valid] == 0)


def _bad(tmp_path, text, match, name="bad.trc"):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_trc(path)
    assert str(path) in str(info.value)


def test_bad_inputs(tmp_path):
    write_trc(tmp_path / "good.trc", _capture())
    good = (tmp_path / "good.trc").read_text()
    lines = good.splitlines()
    _bad(tmp_path, "", "empty file")
    _bad(tmp_path, "Timecode,BlendShapeCount\n1,2\n3\n4\n5\n", "line 1: not a TRC file")
    _bad(tmp_path, "\n".join(lines[:2] + [lines[2].replace("mm", "parsecs")] + lines[3:]) + "\n", "unknown length units")
    _bad(tmp_path, "\n".join(lines[:2] + [lines[2].replace("\t3\t", "\t4\t", 1)] + lines[3:]) + "\n", "line 4: 3 marker names but NumMarkers is 4")
    _bad(tmp_path, "\n".join(lines[:-2]) + "\n", "truncated: 6 frames but NumFrames is 8")
    _bad(tmp_path, good[:-30], "truncated file")
    _bad(tmp_path, "\n".join(lines[:-1] + [lines[-1].replace("\t", "\tx", 3)]) + "\n", "line 14: marker 'M0' X")
    swapped = lines[:-2] + [lines[-1], lines[-2]]
    _bad(tmp_path, "\n".join(swapped) + "\n", "line 13: frame 8 does not follow frame 6")
    _bad(tmp_path, "\n".join(lines[:3] + [lines[3].replace("M1", "M0")] + lines[4:]) + "\n", "used twice")
    with pytest.raises(InputError, match="file not found"):
        read_trc(tmp_path / "missing.trc")
