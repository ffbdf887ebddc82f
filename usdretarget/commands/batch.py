"""``usdretarget batch SHOT.usda|FOLDER… [@list.txt] [--workers N] [--out-root DIR] [--scheduler ADDRESS] [--json FILE]``:
run many shots, each in its own worker process and output folder, with one summary."""

from __future__ import annotations

import sys


def add_batch_options(p) -> None:
    """Options shared by ``batch`` and ``test``: where and how the shots run."""
    p.add_argument("shots", nargs="+", metavar="SHOT.usda|FOLDER|@LIST",
                   help="shot root layers; a FOLDER: every shot root layer under it (USD files no other file there "
                        "composes, not written by usdretarget, composing a RetargetGraph); or @FILE: a list with one "
                        "shot path per line (relative to the list file; blank lines and # comments skipped)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes on this machine (default: the CPUs available)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on the Dask distributed scheduler at ADDRESS (tcp://host:8786) instead of local "
                        "processes; needs pip install 'usdretarget[distributed]'")
    p.add_argument("--graph", metavar="PATH",
                   help="RetargetGraph prim path in every shot, or a .usda file holding the graph")
    p.add_argument("--force", action="store_true",
                   help="replace damaged or foreign files at the names a run generates (never read-only ones)")
    p.add_argument("--wait", metavar="SECONDS", type=float, default=0.0,
                   help="wait this long for another run holding a shot's lock (default 0: that shot fails)")
    p.add_argument("--no-progress", action="store_true", help="never show the progress bar")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "batch",
        help="run many shots in parallel (local processes or a Dask cluster) with one summary",
        description=(
            "Run the retarget graph of every shot, each in its own worker process, writing into its own output "
            "folder (beside the shot, or mirrored under --out-root). A shot whose graph loads (LoadModel) a model "
            "another shot of the batch trains runs after that shot. A failing shot is reported with its message "
            "while the others finish. Prints a summary table (and --json FILE). Exit code 0 when every shot "
            "succeeded, 1 when any failed, 2 on bad arguments."
        ),
    )
    add_batch_options(p)
    p.add_argument("--out-root", metavar="DIR",
                   help="write each shot's outputs under DIR, mirroring the shots' folders relative to their "
                        "common parent (default: beside each shot)")
    p.add_argument("--json", metavar="FILE", help="also write the summary as JSON to FILE")
    p.set_defaults(func=run)


def run_from_args(args, out_root):
    """:func:`usdretarget.batch.run_batch` with the options of ``args``."""
    from usdretarget.batch import run_batch
    from usdretarget.errors import InputError
    from usdretarget.progress import progress_enabled

    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers must be at least 1 (got {args.workers})")
    if args.workers is not None and args.scheduler:
        raise InputError("--workers and --scheduler exclude each other (the cluster has its own workers)")
    return run_batch(args.shots, workers=args.workers, out_root=out_root, scheduler=args.scheduler,
                     graph=args.graph, force=args.force, wait=args.wait or 0.0,
                     progress=not args.no_progress and progress_enabled())


def run(args) -> int:
    report = run_from_args(args, args.out_root)
    print(report.table(), file=sys.stdout)
    if args.json:
        report.write_json(args.json)
    return report.exit_code
