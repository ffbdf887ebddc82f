"""Live Link Face CSV reader (pure numpy): Epic's iPhone app export of ARKit face tracking.

Format (63 columns): ``Timecode`` (``HH:MM:SS:FF.fff``, FF counted at 60 fps, ``.fff`` a fraction of a
frame), ``BlendShapeCount`` (61 when tracked), the 52 ARKit coefficients in PascalCase (``EyeBlinkLeft`` ...
``TongueOut``, each 0..1), then ``HeadYaw/Pitch/Roll`` and ``Left/RightEye Yaw/Pitch/Roll`` (radians, as
recorded).  Rows are sampled at about 30 Hz but the app drops rows, so each row's time is taken from its own
timecode, never from its index.  Rows where tracking was lost are written by the app as ``TIMECODE,0`` (two
fields) or carry NaN values; they are kept as rows with ``valid = False`` and their values set to 0 (never to
be used as data).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError
from usdretarget.io.textfile import field_count_error, read_text_file

log = logging.getLogger("usdretarget.io.llf")

TIMECODE_FPS = 60.0
"""Frames per second of the FF field of a Live Link Face timecode."""

ARKIT_NAMES: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft",
    "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight", "jawForward", "jawRight", "jawLeft", "jawOpen", "mouthClose",
    "mouthFunnel", "mouthPucker", "mouthRight", "mouthLeft", "mouthSmileLeft", "mouthSmileRight",
    "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft",
    "mouthStretchRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)
"""The 52 ARKit blend-shape names in camelCase, in Live Link Face column order."""

ANGLE_NAMES: tuple[str, ...] = (
    "headYaw", "headPitch", "headRoll",
    "leftEyeYaw", "leftEyePitch", "leftEyeRoll",
    "rightEyeYaw", "rightEyePitch", "rightEyeRoll",
)
"""The nine head and eye rotation columns in camelCase, in Live Link Face column order (radians)."""


def pascal(name: str) -> str:
    """camelCase -> PascalCase (``eyeBlinkLeft`` -> ``EyeBlinkLeft``), the spelling of the CSV header."""
    return name[:1].upper() + name[1:]


def camel(name: str) -> str:
    """PascalCase -> camelCase (``EyeBlinkLeft`` -> ``eyeBlinkLeft``)."""
    return name[:1].lower() + name[1:]


EXPECTED_HEADER: tuple[str, ...] = (
    ("Timecode", "BlendShapeCount") + tuple(pascal(n) for n in ARKIT_NAMES) + tuple(pascal(n) for n in ANGLE_NAMES)
)
N_COLUMNS = len(EXPECTED_HEADER)  # 63

_TIMECODE = re.compile(r"^(\d{1,2}):(\d{2}):(\d{2}):(\d{2})(\.\d+)?$")


@dataclass
class LiveLinkTake:
    """One Live Link Face take.

    times_s (T,) seconds from the first row's timecode (strictly increasing, gaps where the app dropped rows);
    start_timecode the first row's timecode string; start_seconds that timecode in seconds since midnight;
    curve_names the 52 camelCase ARKit names; weights (T, 52) float64; angle_names the 9 camelCase angle names;
    angles (T, 9) float64 radians; valid (T,) bool (False where tracking was lost: those rows hold 0 and must
    not be used); source the file read.
    """

    times_s: np.ndarray
    start_timecode: str
    start_seconds: float
    curve_names: tuple[str, ...]
    weights: np.ndarray
    angle_names: tuple[str, ...]
    angles: np.ndarray
    valid: np.ndarray
    source: Path

    @property
    def n_frames(self) -> int:
        return int(self.times_s.shape[0])

    @property
    def sample_rate(self) -> float:
        """Nominal row rate in Hz (median of the row spacing; the app records at about 30 Hz)."""
        if self.n_frames < 2:
            return 30.0
        return float(1.0 / np.median(np.diff(self.times_s)))

    def curve(self, name: str) -> np.ndarray:
        """One ARKit curve (T,) by camelCase (or PascalCase) name."""
        key = camel(name)
        if key not in self.curve_names:
            raise InputError(f"{self.source}: no ARKit curve named {name!r}")
        return self.weights[:, self.curve_names.index(key)]


def timecode_seconds(timecode: str, *, fps: float = TIMECODE_FPS) -> float:
    """``HH:MM:SS:FF[.fff]`` -> seconds since midnight (FF and its fraction counted at ``fps``).

    Raises ValueError naming the timecode when it is malformed.
    """
    match = _TIMECODE.match(timecode.strip())
    if not match:
        raise ValueError(f"timecode {timecode!r} is not HH:MM:SS:FF.fff")
    hours, minutes, seconds, frames = (int(g) for g in match.groups()[:4])
    fraction = float(match.group(5)) if match.group(5) else 0.0
    if hours > 23 or minutes > 59 or seconds > 59 or frames >= fps:
        raise ValueError(f"timecode {timecode!r} is out of range (frames counted at {fps:g} fps)")
    return hours * 3600.0 + minutes * 60.0 + seconds + (frames + fraction) / fps


def _check_header(path: Path, header: list[str]) -> list[int]:
    """Column index of every expected column; missing, renamed, duplicate or extra columns -> InputError."""
    names = [h.strip() for h in header]
    if not names or names[0] != "Timecode":
        raise InputError(
            f"{path}: line 1: not a Live Link Face CSV (first column is {names[0] if names else ''!r}, expected "
            "'Timecode')"
        )
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in seen:
            raise InputError(f"{path}: line 1: column {name!r} appears twice (columns {seen[name] + 1} and {i + 1})")
        seen[name] = i
    missing = [n for n in EXPECTED_HEADER if n not in seen]
    unknown = [n for n in names if n not in EXPECTED_HEADER]
    if missing or unknown:
        parts = []
        if missing:
            parts.append(f"missing column(s) {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown column(s) {', '.join(repr(n) for n in unknown)}")
        raise InputError(f"{path}: line 1: not the Live Link Face header: {'; '.join(parts)}")
    return [seen[n] for n in EXPECTED_HEADER]


def _parse_rows(path: Path, rows: list[str], order: list[int]):
    """``(values (T, 62) BlendShapeCount + 52 curves + 9 angles, valid (T,), stamps (T,) s since midnight,
    timecodes)`` of the data rows (line 2 on); rows without tracking are valid False with values 0."""
    n = len(rows)
    values = np.zeros((n, N_COLUMNS - 1), dtype=np.float64)
    valid = np.ones(n, dtype=bool)
    stamps = np.empty(n, dtype=np.float64)
    timecodes: list[str] = []
    value_cols = order[1:]
    for r, line in enumerate(rows):
        lineno = r + 2
        fields = line.split(",")
        try:
            stamps[r] = timecode_seconds(fields[0])
        except ValueError as exc:
            raise InputError(f"{path}: line {lineno}: {exc}") from None
        timecodes.append(fields[0].strip())
        if len(fields) == 2 and fields[1].strip() in ("0", "0.0"):
            valid[r] = False  # tracking lost: the app writes only the timecode and a zero count
            continue
        if len(fields) != N_COLUMNS:
            raise field_count_error(path, lineno, len(fields), N_COLUMNS)
        try:
            row = np.array([fields[c] for c in value_cols], dtype=np.float64)
        except ValueError:
            bad = next((c for c in value_cols if not _is_float(fields[c])), value_cols[0])
            raise InputError(
                f"{path}: line {lineno}: column {EXPECTED_HEADER[bad]!r}: {fields[bad].strip()!r} is not a number"
            ) from None
        if not np.all(np.isfinite(row)) or row[0] == 0:
            valid[r] = False
            continue
        values[r] = row
    return values, valid, stamps, timecodes


def _continuous_times(path: Path, stamps: np.ndarray, timecodes: list[str]) -> np.ndarray:
    """Timecode seconds continued across midnight; times that do not increase -> InputError naming the line."""
    stamps = stamps.copy()
    stamps[1:] += 86400.0 * np.cumsum(np.diff(stamps) < -43200.0)
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        raise InputError(
            f"{path}: line {r + 2}: timecode {timecodes[r]} does not follow {timecodes[r - 1]} (times must increase)"
        )
    return stamps


def looks_like_live_link_face(path: str | Path) -> bool:
    """True when the file (plain or gzipped) starts with the Live Link Face header's ``Timecode,BlendShapeCount``;
    False for anything else, also for an unreadable file (the reader then says what is wrong)."""
    try:
        text = read_text_file(Path(path), "a Live Link Face CSV")
    except InputError:
        return False
    first = text.split("\n", 1)[0].replace(" ", "")
    return first.startswith("Timecode,BlendShapeCount")


def read_live_link_face(path: str | Path) -> LiveLinkTake:
    """Read a Live Link Face CSV export (plain or gzipped, detected from the content) into a LiveLinkTake.

    Bad input raises InputError naming the file and line (1-based, the header is line 1): an empty file, a file
    that is not this format, missing/renamed/duplicate columns, a truncated row or file, an unparsable value or
    timecode, or a timecode that does not increase.  A timecode that wraps past midnight is continued.
    """
    path = Path(path)
    text = read_text_file(path, "a Live Link Face CSV")
    lines = text.splitlines()
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise InputError(f"{path}: empty file (expected a Live Link Face CSV header)")
    if lines[0].startswith("Timecode;") and "," not in lines[0]:
        raise InputError(f"{path}: line 1: semicolon-separated; the Live Link Face CSV uses commas")
    order = _check_header(path, lines[0].split(","))
    if len(lines) < 2:
        raise InputError(f"{path}: no data rows after the header")
    values, valid, stamps, timecodes = _parse_rows(path, lines[1:], order)
    stamps = _continuous_times(path, stamps, timecodes)
    n_invalid = int(valid.size - valid.sum())
    if n_invalid:
        log.info("%s: %d of %d rows have no tracking (flagged invalid)", path, n_invalid, valid.size)
    return LiveLinkTake(
        times_s=stamps - stamps[0],
        start_timecode=timecodes[0],
        start_seconds=float(stamps[0]),
        curve_names=ARKIT_NAMES,
        weights=values[:, 1 : 1 + len(ARKIT_NAMES)].copy(),
        angle_names=ANGLE_NAMES,
        angles=values[:, 1 + len(ARKIT_NAMES) :].copy(),
        valid=valid,
        source=path,
    )


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


__all__ = [
    "ANGLE_NAMES",
    "ARKIT_NAMES",
    "EXPECTED_HEADER",
    "LiveLinkTake",
    "TIMECODE_FPS",
    "camel",
    "looks_like_live_link_face",
    "pascal",
    "read_live_link_face",
    "timecode_seconds",
]
