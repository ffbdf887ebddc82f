"""Run many shots: plan each (in parallel), then run every shot once the shots whose models it loads have
succeeded, on a local process pool or a Dask cluster; one progress bar over the shots.

    from usdretarget.batch import run_batch
    report = run_batch(["s010/s010.usda", "s020/s020.usda"], workers=2, out_root="out")
    print(report.table())
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait

from usdretarget.batch.executors import dask_executor, default_workers, local_executor
from usdretarget.batch.plan import ShotPlan, dependencies
from usdretarget.batch.report import BatchReport, ShotResult
from usdretarget.batch.shots import Shot, assign_output_dirs, expand_shot_args
from usdretarget.batch.worker import RunOutcome, plan_task, run_task
from usdretarget.progress import Progress

log = logging.getLogger("usdretarget.batch")


def _plans(executor: Executor, shots: list[Shot], graph: str | None) -> list[ShotPlan]:
    futures = [executor.submit(plan_task, str(s.path), None if s.out_dir is None else str(s.out_dir), graph)
               for s in shots]
    plans = []
    for f in futures:
        try:
            plans.append(f.result())
        except Exception as exc:  # noqa: BLE001 - the worker died or the cluster failed: this shot fails
            plans.append(ShotPlan(error=f"{type(exc).__name__}: {exc}", exit_code=1))
    return plans


def _execute(executor: Executor, shots: list[Shot], plans: list[ShotPlan], results: list[ShotResult],
             after: dict[int, set[int]], bar: Progress, graph: str | None, force: bool, wait_s: float,
             redirects: dict[int, dict[str, str]]) -> None:
    """Submit every shot whose dependencies succeeded, as they succeed; fail the dependents of a failed shot."""
    pending = {i for i, r in enumerate(results) if r.outcome.status == "pending"}
    running: dict[Future, int] = {}

    def finish(i: int, outcome: RunOutcome) -> None:
        results[i].outcome = outcome
        bar.update(postfix=shots[i].name)
        if outcome.status != "ok":
            log.error("%s: %s", shots[i].name, outcome.message)

    while pending or running:
        before = len(pending)
        for i in sorted(pending):
            deps = after[i]
            bad = [j for j in deps if j not in pending and not results[j].ok and j not in running.values()]
            if bad:
                pending.discard(i)
                finish(i, RunOutcome("failed", 1, "not run: it loads the model of "
                                     + ", ".join(shots[j].name for j in sorted(bad)) + ", which failed"))
            elif all(results[j].ok for j in deps):
                pending.discard(i)
                s = shots[i]
                try:
                    fut = executor.submit(run_task, str(s.path), None if s.out_dir is None else str(s.out_dir),
                                          graph, force, wait_s, plans[i].fit_nodes, redirects.get(i))
                except Exception as exc:  # noqa: BLE001 - a broken pool: this shot fails, the loop goes on
                    finish(i, RunOutcome("failed", 1, f"could not start: {type(exc).__name__}: {exc}"))
                    continue
                running[fut] = i
        if not running:
            if pending and len(pending) == before:  # nothing can start: never expected (cycles are refused)
                for i in sorted(pending):
                    finish(i, RunOutcome("failed", 1, "not run: the shots it waits for never finished"))
                pending.clear()
            continue
        done, _ = wait(list(running), return_when=FIRST_COMPLETED)
        for fut in done:
            i = running.pop(fut)
            try:
                outcome = fut.result()
            except Exception as exc:  # noqa: BLE001 - the worker process died
                outcome = RunOutcome("failed", 1, f"worker failed: {type(exc).__name__}: {exc}")
            finish(i, outcome)


def run_batch(shots: list[str | os.PathLike], *, workers: int | None = None, out_root: str | os.PathLike | None = None,
              scheduler: str | None = None, graph: str | None = None, force: bool = False, wait: float = 0.0,
              progress: bool = False) -> BatchReport:
    """Run every shot (paths, or ``@list.txt`` entries) with :func:`usdretarget.graph.runner.run_shot`, each in
    its own worker process and output folder (beside the shot, or mirrored under ``out_root``).

    ``workers``: local worker processes (default: the CPUs available); ``scheduler``: the address of a Dask
    scheduler to run on instead. A shot whose graph loads a model layer another shot of the batch trains runs
    after it; a failing shot does not stop the others. Bad arguments (a missing shot, an empty or bad list) raise
    InputError before anything runs; everything else is reported per shot in the returned :class:`BatchReport`.
    """
    from usdretarget.usd.shot import is_graph_file

    start = time.perf_counter()
    paths = expand_shot_args([str(s) for s in shots], need_graph=not graph)
    if graph and is_graph_file(graph):
        graph = str(Path(graph).resolve())  # workers (a Dask cluster's too) may not share this process's folder
    records = assign_output_dirs(paths, out_root)
    if scheduler:
        context, n_workers = dask_executor(scheduler), None
    else:
        n_workers = min(workers or default_workers(), len(records))
        context = local_executor(n_workers)
    results = [ShotResult(s.name, str(s.path), str(s.folder)) for s in records]
    with context as executor, Progress(len(records), "shots", enabled=progress) as bar:
        plans = _plans(executor, records, graph)
        deps = dependencies([s.name for s in records], plans)
        for i, plan in enumerate(plans):
            results[i].after = [records[j].name for j in sorted(deps.after[i])]
            if plan.error is not None:
                results[i].outcome = RunOutcome("failed", plan.exit_code, plan.error)
            elif i in deps.refused:
                code, message = deps.refused[i]
                results[i].outcome = RunOutcome("failed", code, message)
            if results[i].outcome.status != "pending":
                bar.update(postfix=records[i].name)
                log.error("%s: %s", records[i].name, results[i].outcome.message)
        _execute(executor, records, plans, results, deps.after, bar, graph, force, wait, deps.redirects)
    return BatchReport(shots=results, workers=n_workers, scheduler=scheduler,
                       seconds=time.perf_counter() - start)
