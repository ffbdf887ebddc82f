"""Optical marker capture as read from a file (pure numpy): the common result of the TRC and C3D readers."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError

METERS_PER_UNIT = {
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "dm": 0.1,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "inch": 0.0254,
    "inches": 0.0254,
    "ft": 0.3048,
}
"""Length units found in capture files (lower-case) and their size in meters."""


def meters_per_unit(units: str, *, source: Path | str = "") -> float:
    """Meters per unit of a capture file's units string (``mm``, ``cm``, ``m`` ...); unknown -> InputError."""
    key = units.strip().lower()
    if key not in METERS_PER_UNIT:
        raise InputError(f"{source}: unknown length units {units.strip()!r} (known: {', '.join(sorted(METERS_PER_UNIT))})")
    return METERS_PER_UNIT[key]


@dataclass
class MarkerCapture:
    """Marker trajectories of one capture file.

    names (M,) marker labels; points (T, M, 3) float64 in the file's units (entries where ``valid`` is False are
    0 and must not be used); valid (T, M) bool (False in gaps); frames (T,) int frame numbers of the file
    (consecutive at ``rate``); rate capture rate in Hz; units the file's length units and meters_per_unit their
    size; source the file read; up_axis "Y"/"Z" when the file says which axis is up (C3D POINT:Y_SCREEN),
    else None.
    """

    names: tuple[str, ...]
    points: np.ndarray
    valid: np.ndarray
    frames: np.ndarray
    rate: float
    units: str
    meters_per_unit: float
    source: Path
    up_axis: str | None = None

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[0])

    @property
    def times_s(self) -> np.ndarray:
        """(T,) seconds from the first frame."""
        return (self.frames - self.frames[0]) / float(self.rate)

    def points_m(self) -> np.ndarray:
        """(T, M, 3) points in meters (gaps 0)."""
        return self.points * self.meters_per_unit


def check_names(names, source) -> tuple[str, ...]:
    """Strip marker names; empty or duplicate names -> InputError naming the file."""
    out = tuple(str(n).strip() for n in names)
    for i, name in enumerate(out):
        if not name:
            raise InputError(f"{source}: marker {i + 1} has no name")
    seen: dict[str, int] = {}
    for i, name in enumerate(out):
        if name in seen:
            raise InputError(f"{source}: marker name {name!r} is used twice (markers {seen[name] + 1} and {i + 1})")
        seen[name] = i
    return out


def capture_from_points(names, points, frames, rate: float, units: str, source: Path, *, valid=None,
                        up_axis: str | None = None, where: str | None = None) -> MarkerCapture:
    """The MarkerCapture of points read by a reader (the part every reader shares).

    points (T, M, 3) in the file's units, NaN (or any non-finite value) in gaps; ``valid`` (T, M) bool, when
    given, marks further gaps (C3D residuals); gap entries are set to 0. frames (T,) int; rate in Hz (finite,
    > 0, else InputError naming ``where``, default the file); units a length unit of :data:`METERS_PER_UNIT`.
    """
    where = where or str(source)
    rate = float(rate)
    if not np.isfinite(rate) or rate <= 0:
        raise InputError(f"{where}: capture rate must be a finite number > 0 (got {rate:g})")
    mpu = meters_per_unit(units, source=where)
    points = np.array(points, dtype=np.float64)
    finite = np.all(np.isfinite(points), axis=2)
    valid = finite if valid is None else finite & np.asarray(valid, bool)
    points[~valid] = 0.0
    return MarkerCapture(
        names=tuple(names), points=points, valid=valid, frames=np.asarray(frames, dtype=np.int64), rate=rate,
        units=units.strip(), meters_per_unit=mpu, source=Path(source), up_axis=up_axis,
    )


__all__ = ["METERS_PER_UNIT", "MarkerCapture", "capture_from_points", "check_names", "meters_per_unit"]
