"""Wide marker CSV reader: layout, gaps, rate from the time column, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget.errors import InputError
from usdretarget.io.marker_csv import read_marker_csv

GOOD = (
    "frame,time,LBrow.x,LBrow.y,LBrow.z,Chin_X,Chin_Y,Chin_Z\n"
    "10,0.00,1,2,3,4,5,6\n"
    "11,0.01,1.5,,3,4,5,6\n"
    "12,0.02,1,2,3,nan,5,6\n"
)


def test_read(tmp_path):
    (tmp_path / "m.csv").write_text(GOOD)
    cap = read_marker_csv(tmp_path / "m.csv", units="mm")
    assert cap.names == ("LBrow", "Chin") and cap.rate == pytest.approx(100.0) and cap.meters_per_unit == 1e-3
    np.testing.assert_array_equal(cap.frames, [10, 11, 12])
    np.testing.assert_array_equal(cap.valid, [[True, True], [False, True], [True, False]])
    np.testing.assert_allclose(cap.points[0], [[1, 2, 3], [4, 5, 6]])
    assert np.all(cap.points[~cap.valid] == 0)
    assert read_marker_csv(tmp_path / "m.csv", units="m", rate=120).rate == 120.0


@pytest.mark.parametrize(
    "text, kwargs, match",
    [
        ("", {}, "empty file"),
        ("a.x,a.y\n1,2\n", {}, "lacks its y/z"),
        ("a.x,a.z,a.y\n1,2,3\n", {}, "expected a.y"),
        ("frame,foo\n1,2\n", {}, "column 'foo'"),
        ("a.x,a.y,a.z\n", {}, "no frames"),
        ("a.x,a.y,a.z\n1,2,3\n", {}, "--rate"),
        ("frame,time,a.x,a.y,a.z\n1,0,1,2,3\n3,0.1,1,2,3\n", {}, "line 3: frame 3 does not follow frame 1"),
        ("time,a.x,a.y,a.z\n0,1,2,3\n0,1,2,3\n", {}, "line 3: times must increase"),
        ("time,a.x,a.y,a.z\n0,1,2,3\n0.1,1,2\n", {}, "line 3: truncated row"),
        ("time,a.x,a.y,a.z\n0,1,2,3\n0.1,1,x,3\n", {}, "line 3: column 'a.y'"),
        ("time,a.x,a.y,a.z,a.x,a.y,a.z\n0,1,2,3,1,2,3\n", {}, "used twice"),
        (GOOD, {"units": "furlongs"}, "unknown length units"),
    ],
)
def test_bad_input(tmp_path, text, kwargs, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        read_marker_csv(path, **{"units": "mm", **kwargs})
    assert str(path) in str(info.value)
