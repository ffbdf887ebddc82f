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
from usdretarget.io.textfile import read_text_file
from usdretarget.io.capture import MarkerCapture, check_names, meters_per_unit

log = logging.getLogger("usdretarget.io.trc")


def _split(line: str) -> list[str]:
    return line.rstrip("\r\n").split("\t") if "\t" in line else line.split()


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
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise InputError(f"{path}: line 1: not a TRC file (expected 'PathFileType')")

    keys = [k.strip() for k in _split(lines[1])]
    vals = [v.strip() for v in _split(lines[2])]
    header = dict(zip(keys, vals))
    for key in ("DataRate", "NumFrames", "NumMarkers", "Units"):
        if key not in header:
            raise InputError(f"{path}: line 2: TRC header has no {key!r} column")
    try:
        rate = float(header["DataRate"])
        n_frames = int(float(header["NumFrames"]))
        n_markers = int(float(header["NumMarkers"]))
    except ValueError:
        raise InputError(f"{path}: line 3: DataRate, NumFrames and NumMarkers must be numbers") from None
    if not rate > 0 or n_markers <= 0:
        raise InputError(f"{path}: line 3: DataRate must be > 0 and NumMarkers > 0")
    units = header["Units"]
    mpu = meters_per_unit(units, source=f"{path}: line 3")

    name_fields = _split(lines[3])
    if not name_fields or name_fields[0].strip().lower() not in ("frame#", "frame"):
        raise InputError(f"{path}: line 4: expected the 'Frame#  Time  <marker names>' row")
    names = [f for f in (s.strip() for s in name_fields[2:]) if f]
    if len(names) != n_markers:
        raise InputError(f"{path}: line 4: {len(names)} marker names but NumMarkers is {n_markers}")
    names = check_names(names, path)

    width = 2 + 3 * n_markers
    last = max(i for i, line in enumerate(lines) if line.strip())
    if last >= 5 and not text.endswith(("\n", "\r")) and len(_split(lines[last])) < width:
        raise InputError(f"{path}: line {last + 1}: truncated file (the last row ends mid-row)")
    frames: list[int] = []
    rows: list[np.ndarray] = []
    for i in range(5, len(lines)):
        line = lines[i]
        if not line.strip():
            continue
        fields = _split(line)
        if len(fields) > width and any(f.strip() for f in fields[width:]):
            raise InputError(f"{path}: line {i + 1}: {len(fields)} fields, expected at most {width}")
        try:
            frame = int(float(fields[0]))
        except ValueError:
            raise InputError(f"{path}: line {i + 1}: frame number {fields[0]!r} is not a number") from None
        vals = np.full(3 * n_markers, np.nan)
        for j, f in enumerate(fields[2:width]):
            f = f.strip()
            if f:
                try:
                    vals[j] = float(f)
                except ValueError:
                    raise InputError(
                        f"{path}: line {i + 1}: marker {names[j // 3]!r} {'XYZ'[j % 3]}: {f!r} is not a number"
                    ) from None
        if frames and frame != frames[-1] + 1:
            raise InputError(f"{path}: line {i + 1}: frame {frame} does not follow frame {frames[-1]}")
        frames.append(frame)
        rows.append(vals)
    if not rows:
        raise InputError(f"{path}: no frames after the header")
    if len(rows) < n_frames:
        raise InputError(f"{path}: truncated: {len(rows)} frames but NumFrames is {n_frames}")
    if len(rows) > n_frames:
        log.warning("%s: %d frames but NumFrames is %d; reading all", path, len(rows), n_frames)

    data = np.asarray(rows).reshape(len(rows), n_markers, 3)
    valid = np.all(np.isfinite(data), axis=2)
    data[~valid] = 0.0
    return MarkerCapture(
        names=names,
        points=data,
        valid=valid,
        frames=np.asarray(frames, dtype=np.int64),
        rate=rate,
        units=units,
        meters_per_unit=mpu,
        source=path,
    )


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
