"""C3D marker file reader, through the pure-python PyPI package ``c3d`` (optional extra: ``pip install
usdretarget[c3d]``).

Points come with a residual word per sample; a negative residual (or a non-finite coordinate) marks a gap.
Some exporters also write gaps as exact (0, 0, 0): with ``zeros_are_gaps=True`` (the default) those count as gaps
too.  Units come from ``POINT:UNITS`` (``mm`` when absent, the C3D default), the rate from ``POINT:RATE``, the up
axis from ``POINT:Y_SCREEN`` (the axis pointing up on screen) when present.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture, capture_from_points, check_names

log = logging.getLogger("usdretarget.io.c3d_reader")

INSTALL_HINT = "reading C3D files needs the optional 'c3d' package: pip install usdretarget[c3d]"


def _c3d_module():
    try:
        import c3d  # noqa: PLC0415 - optional dependency
    except ModuleNotFoundError:
        raise InputError(INSTALL_HINT) from None
    return c3d


def c3d_available() -> bool:
    """True when the optional ``c3d`` package can be imported."""
    try:
        _c3d_module()
    except InputError:
        return False
    return True


def _read_header(path: Path, reader) -> dict:
    """What the C3D header and POINT group say: points, first frame, frame count, rate, labels, units, screen."""
    try:
        point_group = reader.get("POINT")
        units_param = point_group.get("UNITS") if point_group is not None else None
        n_points = int(reader.point_used)
        info = {
            "points": n_points,
            "first": int(reader.first_frame),
            "expected": int(reader.frame_count),
            "rate": float(reader.point_rate),
            "labels": list(reader.point_labels) if n_points else [],
            "units": units_param.string_value.strip() if units_param is not None else "",
            "screen": reader.get_screen_axis(),
        }
    except Exception as exc:  # the library raises assorted errors on foreign bytes
        raise InputError(f"{path}: not a C3D file ({type(exc).__name__}: {exc})") from None
    if info["points"] <= 0:
        raise InputError(f"{path}: the C3D file holds no 3D points (POINT:USED is {info['points']})")
    if not (np.isfinite(info["rate"]) and info["rate"] > 0):
        raise InputError(f"{path}: POINT:RATE is {info['rate']:g}; expected a finite capture rate > 0")
    return info


def _read_frames(path: Path, reader, first: int) -> tuple[list[int], list[np.ndarray]]:
    """Frame numbers and (M, 5) point rows (x y z residual cameras) of every frame the file holds."""
    frames: list[int] = []
    points: list[np.ndarray] = []
    try:
        for frame_no, pts, _analog in reader.read_frames(copy=True):
            frames.append(int(frame_no))
            points.append(np.asarray(pts, dtype=np.float64))
    except Exception as exc:
        frame = frames[-1] + 1 if frames else first
        raise InputError(f"{path}: frame {frame}: cannot read point data ({type(exc).__name__}: {exc})") from None
    return frames, points


def _check_complete(path: Path, caught, got: int, first: int, expected: int) -> None:
    """A data section that ends early (the library warns "end of file") -> InputError; other warnings logged."""
    for warning in caught:
        text = str(warning.message)
        if "end of file" in text.lower():
            raise InputError(f"{path}: truncated: data ends at frame {first + got} ({got} of {expected} frames read)")
        if "no analog data" not in text.lower():
            log.debug("%s: c3d: %s", path, " ".join(text.split()))
    if got < expected:
        raise InputError(f"{path}: truncated: {got} of {expected} frames read")


def _marker_names(path: Path, labels: list, n_points: int) -> tuple[str, ...]:
    """Point labels, unnamed points named ``marker<N>`` (with a warning), checked for duplicates."""
    names = [str(label).strip() for label in labels[:n_points]]
    names += [""] * (n_points - len(names))
    unnamed = [i for i, n in enumerate(names) if not n]
    for i in unnamed:
        names[i] = f"marker{i + 1}"
    if unnamed:
        log.warning("%s: %d point(s) have no label; named marker<N>", path, len(unnamed))
    return check_names(names, path)


def read_c3d(path: str | Path, *, zeros_are_gaps: bool = True) -> MarkerCapture:
    """Read the 3D points of a C3D file into a MarkerCapture (analog channels are ignored).

    Bad input raises InputError naming the file (and frame): missing file, not a C3D file, no points, a
    truncated data section, unknown units; a missing ``c3d`` package raises InputError with the install hint.
    """
    c3d = _c3d_module()
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    if path.stat().st_size < 512:
        raise InputError(f"{path}: not a C3D file ({path.stat().st_size} bytes, shorter than its header block)")
    with path.open("rb") as handle, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            reader = c3d.Reader(handle)
        except Exception as exc:  # the library raises assorted errors on foreign bytes
            raise InputError(f"{path}: not a C3D file ({type(exc).__name__}: {exc})") from None
        info = _read_header(path, reader)
        frames, points = _read_frames(path, reader, info["first"])
    _check_complete(path, caught, len(frames), info["first"], info["expected"])
    units = info["units"]
    if not units:
        log.warning("%s: no POINT:UNITS; assuming mm (the C3D default)", path)
        units = "mm"
    names = _marker_names(path, info["labels"], info["points"])
    up_axis = None
    if info["screen"]:
        vertical = str(info["screen"][1]).strip().upper().lstrip("+-")
        up_axis = vertical if vertical in ("Y", "Z") else None
    data = np.stack(points)  # (T, M, 5): x y z residual cameras
    xyz = data[:, :, :3]
    valid = data[:, :, 3] >= 0
    if zeros_are_gaps:
        valid &= np.any(xyz != 0.0, axis=2)
    return capture_from_points(names, xyz, frames, info["rate"], units, path, valid=valid, up_axis=up_axis)


def write_c3d(path: str | Path, capture: MarkerCapture) -> None:
    """Write a MarkerCapture as a C3D file (float points, gaps with residual -1); used by tests and exports."""
    c3d = _c3d_module()
    path = Path(path)
    writer = c3d.Writer(point_rate=float(capture.rate), point_units=f"{capture.units:<4}")
    writer.set_point_labels(list(capture.names))
    frames = []
    for t in range(capture.n_frames):
        pts = np.zeros((len(capture.names), 5), dtype=np.float32)
        pts[:, :3] = capture.points[t]
        pts[:, 3] = np.where(capture.valid[t], 0.0, -1.0)
        frames.append((pts, np.array([])))
    writer.add_frames(frames)
    writer.set_start_frame(int(capture.frames[0]))
    if capture.up_axis in ("Y", "Z"):
        writer.set_screen_axis(X="+X", Y=f"+{capture.up_axis}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with path.open("wb") as handle:
            writer.write(handle)


__all__ = ["INSTALL_HINT", "c3d_available", "read_c3d", "write_c3d"]
