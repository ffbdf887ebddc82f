"""Which existing files a writer may replace, and the temporary files writers leave behind.

Every file usdretarget writes goes through one rule (:func:`check_replaceable`):

* a missing destination is written;
* a destination whose permission bits allow nobody to write (``chmod a-w``) is refused, ``--force`` or not:
  the user protected it on purpose;
* a destination that is a layer stamped by usdretarget as the kind being written (``owned``) is replaced;
* anything else -- a user's layer, a file that is not USD, a truncated or corrupt layer -- is refused with a
  message saying what is wrong with it, unless ``force`` is given (the CLI's ``--force``), which a caller
  passes only for files at names usdretarget itself chose (generated names) or named explicitly as output.

Temporary files are ``.<name>.tmp-<pid>-<random><suffix>`` beside the destination (hidden, the suffix picks
the USD file format). :func:`remove_stale_temps` deletes the ones of a destination whose process is gone (a
writer killed with SIGKILL cannot clean up after itself); files of a live process and files of any other
naming pattern are left alone.
"""

from __future__ import annotations

import logging
import os
import re
import stat
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pxr import Sdf, Tf

from usdretarget.errors import InputError

__all__ = [
    "GENERATED_KEY",
    "USD_SUFFIXES",
    "LayerFileState",
    "check_replaceable",
    "is_read_only",
    "layer_file_state",
    "pid_alive",
    "pxr_message",
    "remove_files_of_dead_writers",
    "remove_stale_temps",
    "temp_name",
]

_log = logging.getLogger("usdretarget.usd.safe_files")

#: File suffixes of USD layers (the format follows the suffix; ``.usd`` may be either).
USD_SUFFIXES = (".usda", ".usdc", ".usd")
#: customLayerData key stamped (True) on every layer a usdretarget run generates.
GENERATED_KEY = "usdretarget:generated"

_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)-[0-9a-f]{8}(?P<suffix>\.[A-Za-z0-9]+)$")


@dataclass(frozen=True)
class LayerFileState:
    """What is at a path: ``kind`` is "missing", "unreadable" (not USD, truncated or corrupt: ``reason`` says
    how) or "layer" (``layer`` is the layer, opened anonymously from the bytes on disk)."""

    path: Path
    kind: str
    reason: str = ""
    layer: Sdf.Layer | None = None


def pxr_message(exc: BaseException) -> str:
    """The human part of a ``Tf.ErrorException``: the quoted messages without C++ function names, and a text
    parser's "parse error matching <grammar rule> at ..." shortened to "parse error" (file:line:col kept)."""
    text = str(exc).strip()
    found = re.findall(r" : '(.*?)'\s*(?=\n|$)", text, flags=re.S)
    text = "; ".join(m.strip() for m in found) if found else text
    return re.sub(r"parse error matching .*? at '[^']*'", "parse error", text, flags=re.S)


def layer_file_state(path: str | os.PathLike) -> LayerFileState:
    """Open ``path`` as a layer (anonymously, no cache) and say what it is; never raises for a bad file."""
    path = Path(path)
    if not path.exists():
        return LayerFileState(path, "missing")
    if path.is_dir():
        return LayerFileState(path, "unreadable", "it is a folder")
    if path.stat().st_size == 0:
        return LayerFileState(path, "unreadable", "the file is empty (truncated)")
    try:
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
    except Tf.ErrorException as exc:
        text = pxr_message(exc)
        hint = "truncated or corrupt" if re.search(r"truncat|too small|parse error", text, re.I) else \
            "corrupt or not a USD layer"
        return LayerFileState(path, "unreadable", f"{hint}: {text}")
    if layer is None:
        return LayerFileState(path, "unreadable", "not a USD layer")
    return LayerFileState(path, "layer", layer=layer)


def is_read_only(path: str | os.PathLike) -> bool:
    """True when no write permission bit is set on ``path`` (``chmod a-w``); checked on the mode bits, so it
    holds for a superuser too, who could write anyway."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return False
    return not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH)


def check_replaceable(
    dest: str | os.PathLike,
    *,
    owned: Callable[[Sdf.Layer], bool],
    what: str,
    force: bool = False,
    remedy: str = "rerun with --force to replace it",
) -> LayerFileState:
    """Raise InputError unless ``dest`` may be written (the rules of the module docstring).

    ``owned(layer)``: True for a layer usdretarget may replace without ``force``; ``what`` completes "is not
    ..." (e.g. "a usdretarget model layer");
    ``remedy``: what the user can do, appended to the refusals ``force`` would lift. Returns the state found.
    """
    state = layer_file_state(dest)
    if state.kind == "missing":
        return state
    if is_read_only(dest):
        raise InputError(
            f"{dest}: is read-only; refusing to replace it (make it writable, e.g. chmod u+w, or write elsewhere)"
        )
    if state.kind == "unreadable":
        if force:
            _log.warning("%s: unreadable (%s); replaced (--force)", dest, state.reason)
            return state
        raise InputError(f"{dest}: exists but cannot be read as a USD layer ({state.reason}); {remedy}")
    if not owned(state.layer):
        if force:
            _log.warning("%s: not %s; replaced (--force)", dest, what)
            return state
        raise InputError(f"{dest}: exists and is not {what} (a user file?); refusing to replace it; {remedy}")
    return state


# ------------------------------------------------------------------------------------------- temp files
def temp_name(final: Path) -> Path:
    """A hidden temporary name beside ``final`` (same suffix, so the same file format), unique to this process."""
    return final.with_name(f".{final.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}{final.suffix}")


def pid_alive(pid: int) -> bool:
    """True when a process with that id exists (this process included)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def remove_files_of_dead_writers(folder: Path, writer_of: Callable[[str], int | None], left_by: str) -> list[Path]:
    """Delete the files in ``folder`` whose name ``writer_of`` maps to the pid of a process that is gone (None: not
    such a file, or one to keep); ``left_by`` completes the log line "left by ..."; returns what was removed."""
    removed = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    for entry in entries:
        pid = writer_of(entry.name)
        if pid is None or pid_alive(pid):
            continue
        try:
            entry.unlink()
        except OSError:
            continue
        removed.append(entry)
        _log.info("removed %s, left by %s", entry, left_by)
    return removed


def remove_stale_temps(final: str | os.PathLike) -> list[Path]:
    """Delete the temporary files of ``final`` (:func:`temp_name` pattern) left by processes that are gone;
    returns what was removed."""
    final = Path(final)

    def writer_of(name: str) -> int | None:
        m = _TEMP_RE.match(name)
        return int(m.group("pid")) if m and m.group("name") == final.name else None

    return remove_files_of_dead_writers(final.parent, writer_of, "an interrupted write")
