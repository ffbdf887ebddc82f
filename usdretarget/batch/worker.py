"""What runs in a worker process (a process-pool worker or a Dask worker): plan a shot, run a shot.

Results are plain picklable records; every error of a shot is caught and returned, so one shot's failure never
stops the batch. BLAS is held to one thread around each run: shots run in parallel processes, not threads.
"""

from __future__ import annotations

import logging
import re
import time
from dataclasses import dataclass, field

from usdretarget.batch.plan import ShotPlan, read_plan

_LEADING_INT = re.compile(r"\s*(\d+)")


@dataclass
class RunOutcome:
    """One shot's run: ``status`` "ok" / "failed" ("pending" before it ran), ``exit_code`` (0, 1 failure, 2 bad input), ``message``,
    ``frames`` (mapped frames), ``labels`` (labelled pairs read; None when the graph reads none), ``fit_seconds``
    (the nodes that fit or load the model and those upstream of them), ``map_seconds`` (every other node),
    ``seconds`` (the whole run, opening and writing included), ``files`` (absolute paths written)."""

    status: str
    exit_code: int
    message: str = ""
    frames: int | None = None
    labels: int | None = None
    fit_seconds: float = 0.0
    map_seconds: float = 0.0
    seconds: float = 0.0
    files: list[str] = field(default_factory=list)


_current = {"shot": ""}


class _ShotFilter(logging.Filter):
    """Puts the name of the shot the worker is on into each record (``%(shot)s``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        record.shot = _current["shot"]
        return True


def init_worker(log_level: int = logging.INFO) -> None:
    """Process-pool initializer: usdretarget's records go to stderr prefixed with the shot; a worker logs
    warnings and errors only, unless the parent logs debug records (``-v``)."""
    import sys

    handler = logging.StreamHandler(sys.stderr)
    handler.addFilter(_ShotFilter())
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s [%(shot)s]: %(message)s"))
    root = logging.getLogger("usdretarget")
    root.handlers[:] = [handler]
    root.setLevel(log_level if log_level <= logging.DEBUG else max(log_level, logging.WARNING))
    root.propagate = False


def plan_task(shot: str, out_dir: str | None, graph: str | None) -> ShotPlan:
    """:func:`usdretarget.batch.plan.read_plan` (a task of its own, so shots are opened in parallel)."""
    _current["shot"] = shot
    return read_plan(shot, out_dir, graph)


def _leading_int(value) -> int | None:
    if isinstance(value, int):
        return value
    match = _LEADING_INT.match(str(value)) if value is not None else None
    return int(match.group(1)) if match else None


def run_task(shot: str, out_dir: str | None, graph: str | None, force: bool, wait: float,
             fit_nodes: list[str], model_redirects: dict[str, str] | None = None) -> RunOutcome:
    """Run one shot with :func:`usdretarget.graph.runner.run_shot` (single-threaded BLAS; ``model_redirects``:
    LoadModel paths -> where the batch wrote those model layers); never raises."""
    from threadpoolctl import threadpool_limits

    from usdretarget.errors import InputError
    from usdretarget.graph.runner import run_shot

    _current["shot"] = shot
    start = time.perf_counter()
    try:
        with threadpool_limits(limits=1):
            summary = run_shot(shot, graph=graph, out_dir=out_dir, progress=False, wait=wait, force=force,
                               model_redirects=model_redirects)
    except InputError as exc:
        return RunOutcome("failed", 2, str(exc), seconds=time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - ExecutionError and anything else: this shot failed, exit 1
        message = str(exc) if type(exc).__name__ == "ExecutionError" else f"{type(exc).__name__}: {exc}"
        return RunOutcome("failed", 1, message, seconds=time.perf_counter() - start)
    fit = set(fit_nodes)
    seconds = summary.result.seconds
    files = [str(p) for p in (summary.root, summary.generated) if p is not None]
    files += [str(p) for p in summary.info.get("files", [])]
    return RunOutcome(
        "ok", 0,
        frames=_leading_int(summary.info.get("frames")),
        labels=_leading_int(summary.info.get("labels")),
        fit_seconds=float(sum(s for p, s in seconds.items() if p in fit)),
        map_seconds=float(sum(s for p, s in seconds.items() if p not in fit)),
        seconds=summary.seconds,
        files=files,
    )
