"""A tiny stderr progress bar, shown only on a terminal (off when stderr is not a TTY or ``CI`` is set)."""

from __future__ import annotations

import os
import sys
import time
from typing import TextIO


def progress_enabled(stream: TextIO | None = None) -> bool:
    """True when ``stream`` (default stderr) is a TTY and the ``CI`` environment variable is unset or empty."""
    stream = stream or sys.stderr
    if os.environ.get("CI"):
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Progress:
    """``with Progress(total, "training") as bar: bar.update()`` — redraws at most 10 times a second.

    With ``enabled=False`` (the default off a terminal) every method is a no-op, so callers never branch.
    ``total`` may be None for open-ended work (a counter is shown).  A bar is also the ``progress(done, total)``
    callback the model's slow steps take: ``est.fit(..., progress=bar)``, ``est.map_source(X, progress=bar)``.
    """

    def __init__(self, total: int | None, desc: str = "", *, enabled: bool | None = None,
                 stream: TextIO | None = None, width: int = 30) -> None:
        self.stream = stream or sys.stderr
        self.enabled = progress_enabled(self.stream) if enabled is None else enabled
        self.total = total
        self.desc = desc
        self.width = width
        self.n = 0
        self._start = time.perf_counter()
        self._last = 0.0
        self._drawn = -1
        self.postfix = ""

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        self.n += n
        if postfix is not None:
            self.postfix = postfix
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._last >= 0.1 or (self.total is not None and self.n >= self.total):
            self._last = now
            self._draw(now)

    def __call__(self, done: int, total: int | None = None) -> None:
        """Set the count to ``done`` (and the total to ``total`` when given): the model's progress callback."""
        if total is not None:
            self.total = int(total)
        self.update(int(done) - self.n)

    def _draw(self, now: float) -> None:
        self._drawn = self.n
        elapsed = now - self._start
        if self.total:
            frac = min(self.n / self.total, 1.0)
            filled = int(round(frac * self.width))
            bar = "#" * filled + "-" * (self.width - filled)
            text = f"\r{self.desc} [{bar}] {self.n}/{self.total} {elapsed:5.1f}s"
        else:
            text = f"\r{self.desc} {self.n} {elapsed:5.1f}s"
        if self.postfix:
            text += f" {self.postfix}"
        self.stream.write(text + "\x1b[K")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            if self._drawn != self.n:
                self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()
            self.enabled = False

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
