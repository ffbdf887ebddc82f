"""Reading capture text files (plain or gzipped, detected from the content) and the row checks the text readers
(Live Link Face, TRC, marker CSV) share, with errors that name the file and line."""

from __future__ import annotations

import gzip
import zlib
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError


def read_text_file(path: Path, kind: str) -> str:
    """The decoded text of ``path``; ``kind`` names the expected format in errors ("a TRC file", ...).

    InputError for a missing or unreadable file, truncated gzip data, binary content or text that is not UTF-8.
    """
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: file not found") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (EOFError, OSError, zlib.error) as exc:
            raise InputError(f"{path}: truncated or corrupt gzip data ({exc})") from None
    if b"\x00" in raw[:4096]:
        raise InputError(f"{path}: not {kind} (binary data)")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not {kind} (not UTF-8 text at byte {exc.start})") from None


def field_count_error(path: Path, lineno: int, got: int, expected: int) -> InputError:
    """The error for a row with the wrong number of fields ("truncated row" when short)."""
    what = "truncated row" if got < expected else "too many fields"
    return InputError(f"{path}: line {lineno}: {what}: {got} fields, expected {expected}")


def parse_number(text: str, path: Path, lineno: int, what: str) -> float:
    """``float(text)``, or InputError "<path>: line <lineno>: <what>: '<text>' is not a number"."""
    try:
        return float(text)
    except ValueError:
        raise InputError(f"{path}: line {lineno}: {what}: {text.strip()!r} is not a number") from None


def check_consecutive(frames, linenos, path: Path) -> None:
    """InputError naming the line of the first frame number that is not the previous one plus one.

    frames (T,) int frame numbers; linenos (T,) the 1-based file line of each.
    """
    frames = np.asarray(frames)
    bad = np.flatnonzero(np.diff(frames) != 1)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(f"{path}: line {linenos[i]}: frame {frames[i]} does not follow frame {frames[i - 1]}")
