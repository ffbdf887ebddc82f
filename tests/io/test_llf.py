"""Live Link Face CSV reader: real takes, synthetic files and every kind of bad input."""

from __future__ import annotations

import gzip

import numpy as np
import pytest

from usdretarget.errors import InputError
from usdretarget.io.llf import (
    ANGLE_NAMES,
    ARKIT_NAMES,
    EXPECTED_HEADER,
    read_live_link_face,
    timecode_seconds,
)

# facts about the real takes (MANIFEST.md): frames and NaN rows
TAKES = {
    "alex_rom_3.csv.gz": (4030, 0),
    "alex_rom_4.csv.gz": (3809, 0),
    "S07-001.csv.gz": (2028, 0),
    "S88-001.csv.gz": (1939, 277),
    "facial.csv.gz": (1913, 0),
    "apfel.csv.gz": (1926, 35),
}


def _row(timecode: str, weights=None, angles=None, count: int = 61) -> str:
    weights = np.linspace(0.0, 1.0, 52) if weights is None else np.asarray(weights)
    angles = np.zeros(9) if angles is None else np.asarray(angles)
    return ",".join([timecode, str(count)] + [f"{v:.10f}" for v in weights] + [f"{v:.10f}" for v in angles])


def _write(path, lines, *, compress=False):
    text = "\n".join(lines) + "\n"
    if compress:
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)
    return path


HEADER = ",".join(EXPECTED_HEADER)


def test_header_has_63_columns_and_camel_names():
    assert len(EXPECTED_HEADER) == 63
    assert len(ARKIT_NAMES) == 52 and len(set(ARKIT_NAMES)) == 52
    assert ARKIT_NAMES[0] == "eyeBlinkLeft" and ARKIT_NAMES[-1] == "tongueOut"
    assert EXPECTED_HEADER[2] == "EyeBlinkLeft" and EXPECTED_HEADER[-1] == "RightEyeRoll"


def test_timecode_counts_frames_at_60fps():
    assert timecode_seconds("00:00:01:30.000") == pytest.approx(1.5)
    assert timecode_seconds("12:21:59:06.595") == pytest.approx(12 * 3600 + 21 * 60 + 59 + 6.595 / 60)
    for bad in ("12:21:59", "12:21:59:60.0", "1a:00:00:00", "12:61:00:00"):
        with pytest.raises(ValueError):
            timecode_seconds(bad)


@pytest.mark.parametrize("name", sorted(TAKES))
def test_real_takes(facedata, name):
    frames, nan_rows = TAKES[name]
    take = read_live_link_face(facedata / "performances" / name)
    assert take.n_frames == frames
    assert take.weights.shape == (frames, 52) and take.angles.shape == (frames, 9)
    assert take.curve_names == ARKIT_NAMES and take.angle_names == ANGLE_NAMES
    assert int((~take.valid).sum()) == nan_rows
    # invalid rows hold zeros, valid rows are real ARKit values
    assert np.all(take.weights[~take.valid] == 0) and np.all(take.angles[~take.valid] == 0)
    assert np.all(np.isfinite(take.weights)) and take.weights[take.valid].max() > 0.5
    assert take.weights.min() >= 0.0 and take.weights.max() < 1.2
    # times come from the timecodes: start at 0, increase, ~30 Hz with some dropped rows
    t = take.times_s
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    steps = np.round(np.diff(t) * 60).astype(int)
    assert set(np.unique(steps)) <= {2, 4, 6}
    assert np.count_nonzero(steps > 2) >= 1, "every real take drops a few rows"
    assert t[-1] > (frames - 1) / 30.0  # so index/30 would be wrong
    assert take.sample_rate == pytest.approx(30.0, rel=1e-6)
    assert len(take.start_timecode.split(":")) == 4


def test_synthetic_roundtrip_with_dropped_and_lost_rows(tmp_path):
    w = np.random.default_rng(0).uniform(0, 1, (4, 52))
    ang = np.random.default_rng(1).uniform(-0.5, 0.5, (4, 9))
    lines = [
        HEADER,
        _row("10:00:00:00.500", w[0], ang[0]),
        _row("10:00:00:02.500", w[1], ang[1]),
        "10:00:00:04.500,0",  # tracking lost
        _row("10:00:00:08.500", w[2], ang[2]),  # a dropped row before this one
        _row("10:00:00:10.500", np.r_[w[3][:51], np.nan], ang[3]),  # a NaN value
    ]
    take = read_live_link_face(_write(tmp_path / "take.csv.gz", lines, compress=True))
    assert take.start_timecode == "10:00:00:00.500"
    np.testing.assert_allclose(take.times_s, np.array([0, 2, 4, 8, 10]) / 60.0, atol=1e-9)
    np.testing.assert_array_equal(take.valid, [True, True, False, True, False])
    np.testing.assert_allclose(take.weights[[0, 1, 3]], w[:3], atol=1e-9)
    np.testing.assert_allclose(take.angles[[0, 1, 3]], ang[:3], atol=1e-9)
    assert np.all(take.weights[[2, 4]] == 0)
    np.testing.assert_allclose(take.curve("EyeBlinkLeft"), take.weights[:, 0])


def test_columns_in_another_order_are_read_by_name(tmp_path):
    names = list(EXPECTED_HEADER)
    perm = [0, 1] + list(np.random.default_rng(2).permutation(np.arange(2, 63)))
    w = np.arange(52) / 100.0
    ang = np.arange(9) / 10.0 - 0.4
    row = _row("01:02:03:04.000", w, ang).split(",")
    lines = [",".join(names[i] for i in perm), ",".join(row[i] for i in perm)]
    take = read_live_link_face(_write(tmp_path / "p.csv", lines))
    np.testing.assert_allclose(take.weights[0], w)
    np.testing.assert_allclose(take.angles[0], ang)


def test_midnight_wrap(tmp_path):
    lines = [HEADER, _row("23:59:59:58.000"), _row("00:00:00:00.000")]
    take = read_live_link_face(_write(tmp_path / "m.csv", lines))
    np.testing.assert_allclose(take.times_s, [0, 2 / 60])


def _bad(tmp_path, lines, match, *, raw: bytes | None = None, name="bad.csv"):
    path = tmp_path / name
    if raw is not None:
        path.write_bytes(raw)
    else:
        _write(path, lines)
    with pytest.raises(InputError, match=match) as info:
        read_live_link_face(path)
    assert str(path) in str(info.value)
    return str(info.value)


def test_bad_inputs(tmp_path):
    good = [HEADER, _row("10:00:00:00.000"), _row("10:00:00:02.000")]
    _bad(tmp_path, None, "empty file", raw=b"")
    _bad(tmp_path, None, "empty file", raw=b"\n\n")
    _bad(tmp_path, [HEADER], "no data rows")
    _bad(tmp_path, ["a,b,c", "1,2,3"], "line 1: not a Live Link Face CSV")
    _bad(tmp_path, None, "binary", raw=b"\x00\x01\x02PK\x03")
    _bad(tmp_path, [HEADER.replace(",", ";")], "semicolon-separated")
    _bad(tmp_path, None, "not UTF-8", raw=b"Timecode,\xff\xfe\n")
    renamed = HEADER.replace("JawOpen", "JawOpened")
    msg = _bad(tmp_path, [renamed] + good[1:], "missing column\\(s\\) JawOpen")
    assert "JawOpened" in msg
    missing = ",".join(n for n in EXPECTED_HEADER if n != "HeadRoll")
    _bad(tmp_path, [missing] + good[1:], "missing column\\(s\\) HeadRoll")
    _bad(tmp_path, [HEADER + ",JawOpen"] + good[1:], "appears twice")
    truncated = good + [_row("10:00:00:04.000")[:200]]
    _bad(tmp_path, truncated, "line 4: truncated row")
    _bad(tmp_path, good + [_row("10:00:00:04.000") + ",1"], "line 4: too many fields")
    _bad(tmp_path, good + [_row("10:00:00:04.000").replace("0.0000000000", "abc", 1)], "line 4: column 'EyeBlinkLeft'")
    _bad(tmp_path, good + ["10:00:00:xx.000,0"], "line 4: timecode")
    _bad(tmp_path, good + [_row("10:00:00:02.000")], "line 4: timecode .* does not follow")
    gz = gzip.compress(("\n".join(good) + "\n").encode())
    _bad(tmp_path, None, "truncated or corrupt gzip", raw=gz[: len(gz) // 2], name="cut.csv.gz")
    with pytest.raises(InputError, match="file not found"):
        read_live_link_face(tmp_path / "nope.csv")
