"""A lock on a shot's output folder for the whole of a run: ``.<shot>_retarget.lock`` beside the outputs.

    with ShotLock(out_dir, "shot", wait=10.0):
        ...  # read, evaluate, commit

The lock is an advisory ``flock`` on the lock file (released by the system when the holder dies), and the file
records who holds it (pid, host, start time). A second run of the same shot waits up to ``wait`` seconds, then
raises InputError saying who holds the lock. A lock file left behind by a run that died (no process holds the
``flock``) is taken over with a warning naming the dead run.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
import socket
import time
from pathlib import Path

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.lock")

LOCK_SUFFIX = "_retarget.lock"

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None


def lock_path(out_dir: str | os.PathLike, shot_stem: str) -> Path:
    """``<out_dir>/.<shot_stem>_retarget.lock``."""
    return Path(out_dir) / f".{shot_stem}{LOCK_SUFFIX}"


def _holder_text(info: dict) -> str:
    return (f"pid {info.get('pid', '?')} on host {info.get('host', '?')}, started {info.get('started', '?')}"
            + (f" ({info['command']})" if info.get("command") else ""))


def _read_info(fd: int) -> dict:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        data = os.read(fd, 65536).decode("utf-8", "replace").strip()
        return json.loads(data) if data else {}
    except (OSError, ValueError):
        return {}


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError):
        return False
    except PermissionError:
        return True
    return True


class ShotLock:
    """Exclusive lock of ``out_dir`` for the shot ``shot_stem`` (a context manager; see the module docstring).

    ``wait``: seconds to wait for another run to finish (0: fail at once); ``command``: what is recorded as the
    holder's activity (shown to a waiting run)."""

    def __init__(self, out_dir: str | os.PathLike, shot_stem: str, *, wait: float = 0.0, command: str = "") -> None:
        self.out_dir = Path(out_dir)
        self.path = lock_path(out_dir, shot_stem)
        self.wait = max(0.0, float(wait))
        self.command = command
        self._fd: int | None = None
        self._made_dir = False

    # ------------------------------------------------------------------------------------------- acquire
    def _try_once(self) -> tuple[bool, dict]:
        """(acquired, holder info). The lock file is re-checked after locking: a file removed and recreated by a
        releasing holder meanwhile is retried."""
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    info = _read_info(fd)
                    os.close(fd)
                    return False, info
            else:  # pragma: no cover - no flock: a lock file of a live pid counts as held
                info = _read_info(fd)
                if info and info.get("pid") != os.getpid() and _pid_alive(info.get("pid")):
                    os.close(fd)
                    return False, info
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                return self._try_once()
        except BaseException:
            try:
                os.close(fd)
            except OSError:
                pass
            raise
        previous = _read_info(fd)
        if previous:
            log.warning("%s: taking over the stale lock of a run that died without releasing it (%s)",
                        self.path, _holder_text(previous))
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"), "command": self.command}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(info).encode())
        os.fsync(fd)
        self._fd = fd
        return True, info

    def acquire(self) -> ShotLock:
        """Take the lock, waiting up to ``wait`` seconds; InputError naming the holder when it stays taken."""
        if not self.out_dir.exists():
            try:
                self.out_dir.mkdir(parents=True)
                self._made_dir = True
            except OSError as exc:
                raise InputError(f"{self.out_dir}: cannot create the output folder ({exc})") from None
        deadline = time.monotonic() + self.wait
        announced = False
        while True:
            try:
                ok, info = self._try_once()
            except OSError as exc:
                raise InputError(f"{self.path}: cannot take the lock of the output folder ({exc})") from None
            if ok:
                return self
            if time.monotonic() >= deadline:
                raise InputError(
                    f"{self.out_dir}: another run of this shot holds the lock {self.path.name} "
                    f"({_holder_text(info)}); wait for it to finish, or run again with a longer --wait"
                )
            if not announced:
                log.info("%s: waiting up to %.0f s for the run holding it (%s)", self.path, self.wait,
                         _holder_text(info))
                announced = True
            time.sleep(min(0.2, max(0.0, deadline - time.monotonic())))

    # ------------------------------------------------------------------------------------------- release
    def release(self) -> None:
        """Remove the lock file and release the lock (and remove an output folder the lock created, if empty)."""
        if self._fd is None:
            return
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        os.close(self._fd)
        self._fd = None
        if self._made_dir:
            try:
                self.out_dir.rmdir()
            except OSError:
                pass  # outputs were written into it

    def __enter__(self) -> ShotLock:
        return self.acquire()

    def __exit__(self, *exc) -> bool:
        self.release()
        return False
