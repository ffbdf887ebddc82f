"""Reading a capture text file (plain or gzipped, detected from the content) with errors that name the file."""

from __future__ import annotations

import gzip
import zlib
from pathlib import Path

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
