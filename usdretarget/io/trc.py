"""TRC (track row column) marker file reader, pure numpy.

Layout (tab separated)::

    PathFileType  4  (X/Y/Z)  name.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    120  120  500  3  mm  120  1  500
    Frame#  Time  LBrow  <tab>  <tab>  RBrow ...
            X1  Y1  Z1  X2  Y2  Z2 ...
    1  0.000  12.1  40.2  3.0 ...

Gaps are empty fields (or missing trailing fields, or NaN); a marker with any missing coordinate in a frame is
invalid in that frame.  Frame numbers come from the ``Frame#`` column and must increase by one.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture, capture_from_points, check_names, meters_per_unit
from usdretarget.io.textfile import check_consecutive, parse_number, read_text_file

log = logging.getLogger("usdretarget.io.trc")


def _split(line: str) -> list[str]:
    return line.rstrip("\r\n").split("\t") if "\t" in line else line.split()


def _read_header(path: Path, lines: list[str]) -> tuple[float, int, tuple[str, ...], str]:
    """``(DataRate, NumFrames, marker names, Units)`` from the header lines 1-4 (checked)."""
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise InputError(f"{path}: line 1: not a TRC file (expected 'PathFileType')")
    header = dict(zip((k.strip() for k in _split(lines[1])), (v.strip() for v in _split(lines[2]))))
    for key in ("DataRate", "NumFrames", "NumMarkers", "Units"):
        if key not in header:
            raise InputError(f"{path}: line 2: TRC header has no {key!r} column")
    try:
        rate = float(header["DataRate"])
        n_frames = int(float(header["NumFrames"]))
        n_markers = int(float(header["NumMarkers"]))
    except ValueError:
        raise InputError(f"{path}: line 3: DataRate, NumFrames and NumMarkers must be numbers") from None
    if not (np.isfinite(rate) and rate > 0) or n_markers <= 0:
        raise InputError(f"{path}: line 3: DataRate must be a finite number > 0 and NumMarkers > 0")
    units = header["Units"]
    meters_per_unit(units, source=f"{path}: line 3")
    name_fields = _split(lines[3])
    if not name_fields or name_fields[0].strip().lower() not in ("frame#", "frame"):
        raise InputError(f"{path}: line 4: expected the 'Frame#  Time  <marker names>' row")
    names = [f for f in (s.strip() for s in name_fields[2:]) if f]
    if len(names) != n_markers:
        raise InputError(f"{path}: line 4: {len(names)} marker names but NumMarkers is {n_markers}")
    return rate, n_frames, check_names(names, path), units


def _read_rows(path: Path, text: str, lines: list[str], names: tuple[str, ...]):
    """``(frames (T,) int, values (T, M, 3) NaN in gaps)`` of the data rows (from line 6)."""
    width = 2 + 3 * len(names)
    last = max(i for i, line in enumerate(lines) if line.strip())
    if last >= 5 and not text.endswith(("\n", "\r")) and len(_split(lines[last])) < width:
        raise InputError(f"{path}: line {last + 1}: truncated file (the last row ends mid-row)")
    frames: list[int] = []
    linenos: list[int] = []
    rows: list[np.ndarray] = []
    for i in range(5, len(lines)):
        if not lines[i].strip():
            continue
        fields = _split(lines[i])
        if len(fields) > width and any(f.strip() for f in fields[width:]):
            raise InputError(f"{path}: line {i + 1}: {len(fields)} fields, expected at most {width}")
        frame = int(parse_number(fields[0], path, i + 1, "frame number"))
        vals = np.full(3 * len(names), np.nan)
        for j, f in enumerate(fields[2:width]):
            if f.strip():
                vals[j] = parse_number(f, path, i + 1, f"marker {names[j // 3]!r} {'XYZ'[j % 3]}")
        frames.append(frame)
        linenos.append(i + 1)
        rows.append(vals)
        check_consecutive(frames[-2:], linenos[-2:], path)
    if not rows:
        raise InputError(f"{path}: no frames after the header")
    return np.asarray(frames, dtype=np.int64), np.asarray(rows).reshape(len(rows), len(names), 3)


def read_trc(path: str | Path) -> MarkerCapture:
    """Read a TRC file (plain or gzipped) into a MarkerCapture.

    Bad input raises InputError naming the file and line: empty file, not a TRC file, header values missing or
    not numbers, marker count mismatch, unknown units, unparsable values, frame numbers that do not increase by
    one, or fewer frames than the header's NumFrames (a truncated file).
    """
    path = Path(path)
    text = read_text_file(path, "a TRC file")
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise InputError(f"{path}: empty file (expected a TRC header)")
    rate, n_frames, names, units = _read_header(path, lines)
    frames, data = _read_rows(path, text, lines, names)
    if len(frames) < n_frames:
        raise InputError(f"{path}: truncated: {len(frames)} frames but NumFrames is {n_frames}")
    if len(frames) > n_frames:
        log.warning("%s: %d frames but NumFrames is %d; reading all", path, len(frames), n_frames)
    return capture_from_points(names, data, frames, rate, units, path)


def write_trc(path: str | Path, capture: MarkerCapture) -> None:
    """Write a MarkerCapture as a TRC file (gaps as empty fields); used by tests and to export virtual markers."""
    path = Path(path)
    T, M, _ = capture.points.shape
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{capture.rate:g}\t{capture.rate:g}\t{T}\t{M}\t{capture.units}\t{capture.rate:g}\t{int(capture.frames[0])}\t{T}",
        "Frame#\tTime\t" + "\t".join(f"{n}\t\t" for n in capture.names),
        "\t\t" + "\t".join(f"X{m + 1}\tY{m + 1}\tZ{m + 1}" for m in range(M)),
        "",
    ]
    times = capture.times_s
    for t in range(T):
        cells = []
        for m in range(M):
            if capture.valid[t, m]:
                cells.extend(f"{v:.6f}" for v in capture.points[t, m])
            else:
                cells.extend(["", "", ""])
        out.append(f"{int(capture.frames[t])}\t{times[t]:.6f}\t" + "\t".join(cells))
    path.write_text("\n".join(out) + "\n")


__all__ = ["read_trc", "write_trc"]
