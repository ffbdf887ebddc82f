"""Marker trajectories from a plain CSV table ("wide" layout), pure numpy.

Layout: one header row, one row per frame::

    frame,time,LBrow.x,LBrow.y,LBrow.z,RBrow.x,RBrow.y,RBrow.z
    1,0.0000,12.1,40.2,3.0,-12.0,40.1,3.1
    2,0.0083,12.2,,,-12.1,40.0,3.1          <- LBrow occluded in frame 2

* marker columns are ``<name><sep><axis>`` with sep one of ``. _ : space`` and axis x/y/z (any case), three
  per marker in x, y, z order;
* optional ``frame`` (integers, increasing by one) and ``time`` (seconds) columns, in any position;
* empty fields or NaN are gaps (the marker is invalid in that frame).

The file carries no units: ``units`` is required; the rate comes from ``rate`` or else from the ``time``
column (median step).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture, capture_from_points, check_names, meters_per_unit
from usdretarget.io.textfile import check_consecutive, field_count_error, parse_number, read_text_file

_COLUMN = re.compile(r"^(?P<name>.+?)[._: ](?P<axis>[xyzXYZ])$")


def _parse_header(path: Path, header: list[str]) -> tuple[int | None, int | None, list[str], list[int]]:
    """``(frame column, time column, marker names, marker value columns)`` of the header row (line 1)."""
    frame_col = time_col = None
    markers: list[str] = []
    cols: list[int] = []
    for j, h in enumerate(header):
        low = h.lower()
        if low in ("frame", "frame#", "frames"):
            frame_col = j
            continue
        if low in ("time", "time_s", "seconds", "t"):
            time_col = j
            continue
        m = _COLUMN.match(h)
        if not m:
            raise InputError(f"{path}: line 1: column {h!r} is not frame, time or <marker>.<x|y|z>")
        name, axis = m.group("name").strip(), m.group("axis").lower()
        expected = "xyz"[len(cols) % 3]
        if axis != expected or (expected != "x" and name != markers[-1]):
            raise InputError(f"{path}: line 1: column {h!r}: expected {markers[-1] if expected != 'x' else '<marker>'}"
                             f".{expected} (markers need x, y, z columns in that order)")
        if axis == "x":
            markers.append(name)
        cols.append(j)
    if not markers:
        raise InputError(f"{path}: line 1: no marker columns (<marker>.x, <marker>.y, <marker>.z)")
    if len(cols) % 3:
        raise InputError(f"{path}: line 1: marker {markers[-1]!r} lacks its y/z columns")
    return frame_col, time_col, markers, cols


def _parse_body(path: Path, header: list[str], body, cols: list[int], frame_col, time_col):
    """``(values (T, len(cols)) NaN in gaps, frames (T,) int, times (T,) seconds or NaN)`` of the data rows."""
    width, T = len(header), len(body)
    data = np.full((T, len(cols)), np.nan)
    frames = np.arange(1, T + 1, dtype=np.int64)
    times = np.full(T, np.nan)
    for r, (lineno, row) in enumerate(body):
        if len(row) != width:
            raise field_count_error(path, lineno, len(row), width)
        for k, j in enumerate(cols):
            f = row[j].strip()
            if f:
                data[r, k] = parse_number(f, path, lineno, f"column {header[j]!r}")
        try:
            if frame_col is not None:
                frames[r] = int(float(row[frame_col]))
            if time_col is not None:
                times[r] = float(row[time_col])
        except ValueError:
            raise InputError(f"{path}: line {lineno}: frame and time must be numbers") from None
    return data, frames, times


def _rate_from_times(path: Path, body, times: np.ndarray) -> float:
    """Capture rate (Hz) from the time column (times must increase): the median step; when every step is within
    1 % of it, the whole span over the frame count (so times printed with few decimals still give the rate), and a
    rate within 1e-5 of a whole number is that number (24, not 23.99999)."""
    steps = np.diff(times)
    if not np.all(np.isfinite(steps)) or np.any(steps <= 0):
        lineno = body[int(np.argmax(~(np.isfinite(steps) & (steps > 0)))) + 1][0]
        raise InputError(f"{path}: line {lineno}: times must increase")
    step = float(np.median(steps))
    if np.all(np.abs(steps - step) <= 0.01 * step):
        step = float(times[-1] - times[0]) / steps.size
    rate = 1.0 / step
    return float(round(rate)) if abs(rate - round(rate)) <= 1e-5 * rate else rate


def read_marker_csv(path: str | Path, *, units: str, rate: float | None = None) -> MarkerCapture:
    """Read a wide marker CSV (plain or gzipped) into a MarkerCapture; bad input -> InputError naming file/line."""
    path = Path(path)
    meters_per_unit(units, source=path)
    text = read_text_file(path, "a marker CSV")
    numbered = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines())) if any(c.strip() for c in r)]
    if not numbered:
        raise InputError(f"{path}: empty file (expected a header frame,time,<marker>.x,<marker>.y,<marker>.z,...)")
    header = [h.strip() for h in numbered[0][1]]
    frame_col, time_col, markers, cols = _parse_header(path, header)
    names = check_names(markers, path)
    body = numbered[1:]
    if not body:
        raise InputError(f"{path}: no frames after the header")
    data, frames, times = _parse_body(path, header, body, cols, frame_col, time_col)
    if frame_col is not None:
        check_consecutive(frames, [lineno for lineno, _ in body], path)
    if rate is None:
        if time_col is None or len(body) < 2:
            raise InputError(f"{path}: no time column to take the capture rate from; give the rate (--rate)")
        rate = _rate_from_times(path, body, times)
    return capture_from_points(names, data.reshape(len(body), len(names), 3), frames, rate, units, path)


__all__ = ["read_marker_csv"]
