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
from usdretarget.io.textfile import read_text_file
from usdretarget.io.capture import MarkerCapture, check_names, meters_per_unit

_COLUMN = re.compile(r"^(?P<name>.+?)[._: ](?P<axis>[xyzXYZ])$")


def read_marker_csv(path: str | Path, *, units: str, rate: float | None = None) -> MarkerCapture:
    """Read a wide marker CSV (plain or gzipped) into a MarkerCapture; bad input -> InputError naming file/line."""
    path = Path(path)
    mpu = meters_per_unit(units, source=path)
    text = read_text_file(path, "a marker CSV")
    rows = [r for r in csv.reader(text.splitlines())]
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not numbered:
        raise InputError(f"{path}: empty file (expected a header frame,time,<marker>.x,<marker>.y,<marker>.z,...)")
    _, header = numbered[0]
    header = [h.strip() for h in header]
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
    names = check_names(markers, path)
    body = numbered[1:]
    if not body:
        raise InputError(f"{path}: no frames after the header")
    width = len(header)
    T, M = len(body), len(names)
    data = np.full((T, 3 * M), np.nan)
    frames = np.arange(1, T + 1, dtype=np.int64)
    times = np.full(T, np.nan)
    for r, (lineno, row) in enumerate(body):
        if len(row) != width:
            what = "truncated row" if len(row) < width else "too many fields"
            raise InputError(f"{path}: line {lineno}: {what}: {len(row)} fields, expected {width}")
        for k, j in enumerate(cols):
            f = row[j].strip()
            if f:
                try:
                    data[r, k] = float(f)
                except ValueError:
                    raise InputError(f"{path}: line {lineno}: column {header[j]!r}: {f!r} is not a number") from None
        try:
            if frame_col is not None:
                frames[r] = int(float(row[frame_col]))
            if time_col is not None:
                times[r] = float(row[time_col])
        except ValueError:
            raise InputError(f"{path}: line {lineno}: frame and time must be numbers") from None
    if frame_col is not None:
        bad = np.flatnonzero(np.diff(frames) != 1)
        if bad.size:
            lineno = body[int(bad[0]) + 1][0]
            raise InputError(f"{path}: line {lineno}: frame {frames[bad[0] + 1]} does not follow frame {frames[bad[0]]}")
    if rate is None:
        if time_col is None or T < 2:
            raise InputError(f"{path}: no time column to take the capture rate from; give the rate (--rate)")
        steps = np.diff(times)
        if not np.all(np.isfinite(steps)) or np.any(steps <= 0):
            lineno = body[int(np.argmax(~(np.isfinite(steps) & (steps > 0)))) + 1][0]
            raise InputError(f"{path}: line {lineno}: times must increase")
        rate = float(1.0 / np.median(steps))
    if not rate > 0:
        raise InputError(f"{path}: capture rate must be > 0 (got {rate})")
    pts = data.reshape(T, M, 3)
    valid = np.all(np.isfinite(pts), axis=2)
    pts[~valid] = 0.0
    return MarkerCapture(names, pts, valid, frames, float(rate), units.strip(), mpu, path)


__all__ = ["read_marker_csv"]
