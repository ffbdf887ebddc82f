"""Batch throughput: N shots x F frames through ``usdretarget batch`` with 1 and 2 local workers and through a
2-worker Dask ``LocalCluster``; shots per minute and the peak memory of each worker process.

    python benchmarks/batch.py                       # 20 shots x 2000 frames (the issue's size)
    python benchmarks/batch.py --shots 4 --frames 400   # a quick run

Shots are built from the sample shot's scene (:mod:`usdretarget.sample_stages.shared_model`): each is a seeded
take of the sample actor (the first 200 frames the sample's scripted performance, so its labels hold, then seeded
time-shifted blocks), trained on the sample's 16 labels with the generative graph and mapped over all its frames.
Each mode writes into its own output root, so no mode reuses another's trained models. The Dask cluster is
started before timing (a production cluster is long-lived); the local pools are started inside the timing.
Memory: the peak resident set size of every worker process, sampled every 0.1 s (psutil). Writes
``benchmarks/results/batch.json`` (or ``--json FILE``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

from usdretarget.batch import run_batch
from usdretarget.sample_stages import shared_model

RESULTS = Path(__file__).resolve().parent / "results"


def make_shots(root: Path, n_shots: int, n_frames: int, usdc: bool) -> list[Path]:
    """``root/b###/b###.usda``: ``n_shots`` seeded takes of ``n_frames`` frames sharing one character layer."""
    root.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(shared_model.SAMPLE_SHOT / "character.usda", root / "character.usda")
    return [shared_model.write_training_shot(root / f"b{i:03d}", f"b{i:03d}", shared_model.performance(n_frames, i),
                                             "../character.usda", usdc_actor=usdc)
            for i in range(n_shots)]


class PeakMemory:
    """Samples the RSS of every descendant process of this one; ``peaks``: {pid: peak bytes}."""

    def __init__(self, interval: float = 0.1) -> None:
        self.interval, self.peaks, self._stop = interval, {}, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        me = psutil.Process()
        while not self._stop.is_set():
            for child in me.children(recursive=True):
                try:
                    rss = child.memory_info().rss
                except psutil.Error:
                    continue
                self.peaks[child.pid] = max(self.peaks.get(child.pid, 0), rss)
            self._stop.wait(self.interval)

    def __enter__(self) -> "PeakMemory":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def measure(label: str, shots: list[Path], out_root: Path, n_workers: int, **kwargs) -> dict:
    with PeakMemory() as mem:
        start = time.perf_counter()
        report = run_batch(shots, out_root=out_root, **kwargs)
        seconds = time.perf_counter() - start
    ok = [s for s in report.shots if s.ok]
    if len(ok) != len(shots):
        raise SystemExit(f"{label}: {len(shots) - len(ok)} shot(s) failed:\n{report.table()}")
    # worker processes: the n largest descendants (the Dask nannies and the pool's resource tracker are small)
    workers = sorted(mem.peaks.values(), reverse=True)[:n_workers]
    return {"mode": label, "seconds": seconds, "shots_per_minute": 60.0 * len(shots) / seconds,
            "peak_rss_mb_per_worker": [round(b / 2**20, 1) for b in workers],
            "fit_seconds": sum(s.outcome.fit_seconds for s in ok), "map_seconds": sum(s.outcome.map_seconds for s in ok),
            "run_seconds": sum(s.outcome.seconds for s in ok)}


def _burn(n: int) -> float:
    start = time.perf_counter()
    total = 0
    for i in range(n):
        total += i * i
    return time.perf_counter() - start


def machine_parallelism(n: int = 10_000_000) -> float:
    """How much faster two CPU-bound pure-Python processes finish two units of work than one process finishes
    one, relative to the ideal (2.0 on two free cores; about 1.0 when the machine gives one core's worth)."""
    import multiprocessing

    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [1000, 1000])  # started
        one = pool.apply(_burn, (n,))
        start = time.perf_counter()
        pool.map(_burn, [n, n])
        two = time.perf_counter() - start
    return 2.0 * one / two


def table(rows: list[dict], base: float) -> str:
    head = f"{'mode':<24} {'s':>7} {'shots/min':>10} {'speed-up':>9} {'peak RSS/worker MB':>19} {'fit s':>7} {'map s':>7} {'run s':>7}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['mode']:<24} {r['seconds']:>7.1f} {r['shots_per_minute']:>10.1f} "
                     f"{r['shots_per_minute'] / base:>8.2f}x {max(r['peak_rss_mb_per_worker'] or [0]):>19.0f} "
                     f"{r['fit_seconds']:>7.1f} {r['map_seconds']:>7.1f} {r['run_seconds']:>7.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--shots", type=int, default=20, help="number of shots (20)")
    p.add_argument("--frames", type=int, default=2000, help="frames per shot (2000)")
    p.add_argument("--usdc", action="store_true", help="write the actor layers as usdc (default usda)")
    p.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster mode")
    p.add_argument("--json", type=Path, default=RESULTS / "batch.json", help="where to write the results")
    args = p.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="usdretarget-batch-bench-"))
    try:
        t0 = time.perf_counter()
        shots = make_shots(work / "shots", args.shots, args.frames, args.usdc)
        print(f"{args.shots} shots x {args.frames} frames written in {time.perf_counter() - t0:.1f} s", flush=True)
        rows = [measure("local, 1 worker", shots, work / "w1", 1, workers=1),
                measure("local, 2 workers", shots, work / "w2", 2, workers=2)]
        if not args.no_dask:
            from distributed import LocalCluster

            with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
                rows.append(measure("Dask LocalCluster, 2", shots, work / "dask", 2, scheduler=cluster.scheduler_address))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    control = machine_parallelism()
    print(table(rows, rows[0]["shots_per_minute"]))
    print(f"control: two CPU-bound pure-Python processes run {control:.2f}x one on this machine")
    speedup = rows[1]["shots_per_minute"] / rows[0]["shots_per_minute"]
    print(f"2 workers / 1 worker: {speedup:.2f}x (target >= 1.7x: {'met' if speedup >= 1.7 else 'NOT met'})")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"shots": args.shots, "frames": args.frames, "cpus": psutil.cpu_count(),
                                     "usdc_actor": args.usdc, "rows": rows, "speedup_2_vs_1": speedup,
                                     "control_parallelism": control}, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
