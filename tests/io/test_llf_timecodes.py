"""Live Link Face time codes (issue 13 item 6): whole frames at the take's rate, the take's own timecode as the
first frame by default; ``--fps``/``--start`` override, ``--exact`` keeps the rows' exact codes."""

from __future__ import annotations

import gzip

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from usdretarget.cli import main
from usdretarget.errors import InputError
from usdretarget.io.llf import EXPECTED_HEADER, read_live_link_face
from usdretarget.usd.capture_layers import frame_time_codes, take_frame_rate, take_start_frame


def _write_take(path, frames_60, *, hour=10, minute=2, second=3):
    """A take whose rows are at ``frames_60`` (FF counted at 60 fps, fractions allowed) after HH:MM:SS:00."""
    rows = []
    for f in frames_60:
        s, ff = divmod(float(f), 60.0)
        tc = f"{hour:02d}:{minute:02d}:{second + int(s):02d}:{int(ff):02d}.{int(round((ff % 1) * 1000)):03d}"
        rows.append(",".join([tc, "61"] + ["0.25"] * 61))
    text = "\n".join([",".join(EXPECTED_HEADER)] + rows) + "\n"
    path.write_bytes(gzip.compress(text.encode()) if path.name.endswith(".gz") else text.encode())
    return path


def _codes(layer_path):
    stage = Usd.Stage.Open(str(layer_path))
    anim = UsdSkel.Animation(next(p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)))
    return stage, np.array(anim.GetBlendShapeWeightsAttr().GetTimeSamples())


def test_whole_frames_absorb_clock_drift_and_keep_dropped_rows(tmp_path):
    # 30 Hz rows (2 timecode frames apart), one dropped (no row at 10), and a drifting clock: rows at 15 and 16
    # (7.5 and 8 frames) both round to frame 8; the second moves to the free frame 9, within a frame of its time
    frames_60 = [0, 2, 4, 6, 8, 12, 14, 15.0, 16.0, 18]
    take = read_live_link_face(_write_take(tmp_path / "drift.csv", frames_60))
    codes = frame_time_codes(take, 30.0, 100.0)
    exact = take.times_s * 30.0
    assert np.all(codes == np.round(codes)) and np.all(np.diff(codes) >= 1)
    np.testing.assert_array_equal(codes, 100 + np.array([0, 1, 2, 3, 4, 6, 7, 8, 9, 10]))  # gap at 5 stays
    assert np.all(np.abs(codes - 100 - exact) < 1.0)


def test_rows_too_close_for_the_fps_name_the_line(tmp_path):
    take = read_live_link_face(_write_take(tmp_path / "dense.csv", [0, 2, 4, 6, 8, 10]))
    with pytest.raises(InputError, match=r"line 4: rows are too close for whole frames at 10 fps.*--exact"):
        frame_time_codes(take, 10.0, 0.0)


def test_rate_and_start_from_the_take(tmp_path):
    take = read_live_link_face(_write_take(tmp_path / "t.csv", [0, 2, 4, 6, 8.5, 10], hour=13, minute=27,
                                           second=47))
    assert take_frame_rate(take) == 30.0
    # 13:27:47:00 -> the hour left out: (27 * 60 + 47) s at 30 fps
    assert take_start_frame(take, 30.0) == (27 * 60 + 47) * 30
    assert take_start_frame(take, 24.0) == (27 * 60 + 47) * 24


def test_import_llf_default_whole_frames_from_the_takes_timecode(tmp_path):
    src = _write_take(tmp_path / "take.csv.gz", [2, 4, 6, 8.9, 10, 14], minute=5, second=6)
    out = tmp_path / "take.usda"
    assert main(["import-llf", str(src), "--out", str(out)]) == 0
    stage, codes = _codes(out)
    first = (5 * 60 + 6) * 30 + 1  # 10:05:06:02 (FF at 60 fps) in 30 fps frames, the hour left out
    assert stage.GetTimeCodesPerSecond() == 30.0
    np.testing.assert_array_equal(codes, first + np.array([0, 1, 2, 3, 4, 6]))
    assert stage.GetStartTimeCode() == codes[0] and stage.GetEndTimeCode() == codes[-1]


def test_import_llf_overrides_and_exact(tmp_path):
    src = _write_take(tmp_path / "take.csv", [0, 2, 4, 6.5, 8])
    out = tmp_path / "a.usda"
    assert main(["import-llf", str(src), "--out", str(out), "--start", "1001"]) == 0
    np.testing.assert_array_equal(_codes(out)[1], 1001 + np.arange(5))
    assert main(["import-llf", str(src), "--out", str(out), "--start", "0", "--fps", "60"]) == 0
    stage, codes = _codes(out)
    assert stage.GetTimeCodesPerSecond() == 60.0
    np.testing.assert_array_equal(codes, [0, 2, 4, 6, 8])  # 6.5 -> 6 (nearest, .5 rounds to even)
    assert main(["import-llf", str(src), "--out", str(out), "--start", "0", "--exact"]) == 0
    np.testing.assert_allclose(_codes(out)[1], [0, 1, 2, 3.25, 4])


def test_import_llf_too_low_fps_exits_2_nothing_written(tmp_path):
    src = _write_take(tmp_path / "take.csv", [0, 2, 4, 6, 8])
    out = tmp_path / "low.usda"
    assert main(["import-llf", str(src), "--out", str(out), "--fps", "10"]) == 2
    assert not out.exists()


@pytest.mark.parametrize("take", ["S07-001", "alex_rom_3"])
def test_real_takes_get_one_whole_frame_per_row(facedata, tmp_path, take):
    # alex_rom_3's clock puts two rows exactly half a frame from one frame: rounding alone would collide
    src = facedata / "performances" / f"{take}.csv.gz"
    out = tmp_path / f"{take}.usdc"
    assert main(["import-llf", str(src), "--out", str(out)]) == 0
    parsed = read_live_link_face(src)
    stage, codes = _codes(out)
    valid = stage.GetPrimAtPath(f"/{take.replace('-', '_')}/Skel/Anim").GetAttribute("retarget:valid")
    all_codes = np.array(valid.GetTimeSamples())
    assert all_codes.size == parsed.n_frames and np.all(np.diff(all_codes) >= 1)
    assert np.all(all_codes == np.round(all_codes))
    assert all_codes[0] == take_start_frame(parsed, 30.0)
    assert np.all(np.abs(all_codes - all_codes[0] - parsed.times_s * 30) < 1.0)
