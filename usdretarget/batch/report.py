"""The result of a batch: one :class:`ShotResult` per shot, a table for people and a JSON document for tools."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from usdretarget.batch.worker import RunOutcome


@dataclass
class ShotResult:
    """A shot's line in the summary: the shot (``name`` as shown, ``path`` absolute), its output folder,
    the shots it waited for (``after``, by name) and its :class:`~usdretarget.batch.worker.RunOutcome` fields."""

    name: str
    path: str
    out_dir: str
    after: list[str] = field(default_factory=list)
    outcome: RunOutcome = field(default_factory=lambda: RunOutcome("pending", 1, "not run"))

    @property
    def ok(self) -> bool:
        return self.outcome.status == "ok"

    def to_dict(self) -> dict:
        return {"shot": self.name, "path": self.path, "out_dir": self.out_dir, "after": list(self.after),
                **asdict(self.outcome)}


@dataclass
class BatchReport:
    """All shots in the order given; ``workers`` (local processes, or None on a Dask cluster), ``scheduler``
    (the Dask address or None), ``seconds`` (wall time of the whole batch)."""

    shots: list[ShotResult]
    workers: int | None
    scheduler: str | None
    seconds: float

    @property
    def failed(self) -> list[ShotResult]:
        return [s for s in self.shots if not s.ok]

    @property
    def exit_code(self) -> int:
        """0 when every shot succeeded, 1 otherwise."""
        return 1 if self.failed else 0

    def to_dict(self) -> dict:
        return {"shots": [s.to_dict() for s in self.shots], "succeeded": len(self.shots) - len(self.failed),
                "failed": len(self.failed), "workers": self.workers, "scheduler": self.scheduler,
                "seconds": self.seconds}

    def write_json(self, path: str | os.PathLike) -> None:
        """The summary as JSON (numbers as numbers, null for a value a shot did not report)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")

    def table(self) -> str:
        """The summary table, then one line per failure with its message."""
        head = ("shot", "status", "frames", "labels", "fit s", "map s", "files written")
        rows = []
        for s in self.shots:
            o = s.outcome
            status = "ok" if s.ok else f"FAILED ({o.exit_code})"
            rows.append((s.name, status, "" if o.frames is None else str(o.frames),
                         "" if o.labels is None else str(o.labels),
                         f"{o.fit_seconds:.2f}" if s.ok else "", f"{o.map_seconds:.2f}" if s.ok else "",
                         ", ".join(os.path.basename(f) for f in o.files)))
        widths = [max(len(r[c]) for r in [head, *rows]) for c in range(len(head))]
        right = {2, 3, 4, 5}

        def line(r):
            return "  ".join(r[c].rjust(widths[c]) if c in right else r[c].ljust(widths[c])
                             for c in range(len(head))).rstrip()

        out = [line(head), line(tuple("-" * w for w in widths)), *map(line, rows)]
        where = f"on {self.scheduler}" if self.scheduler else f"with {self.workers} worker(s)"
        out.append(f"{len(self.shots) - len(self.failed)} of {len(self.shots)} shot(s) succeeded "
                   f"in {self.seconds:.1f} s {where}")
        for s in self.failed:
            out.append(f"{s.name}: {s.outcome.message}")
        return "\n".join(out)
