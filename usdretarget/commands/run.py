"""``usdretarget run SHOT.usda [--graph PATH] [--out DIR]``: evaluate the shot's retarget graph."""

from __future__ import annotations

import logging
import sys

log = logging.getLogger("usdretarget.commands.run")


def add_run_options(p) -> None:
    p.add_argument("--graph", metavar="PATH",
                   help="RetargetGraph prim path in the shot, or a .usda file holding the graph "
                        "(default: the shot's only RetargetGraph)")
    p.add_argument("--out", metavar="DIR", help="folder for the output layers (default: beside the shot)")
    p.add_argument("--labels", metavar="FILE",
                   help="labels layer composed over the shot (default: SHOT_labels.usda beside the shot, if any)")
    p.add_argument("--no-labels", action="store_true", help="do not compose the shot's labels layer")
    p.add_argument("--no-progress", action="store_true", help="never show progress bars")
    p.add_argument("--force", action="store_true",
                   help="replace files at the names a run generates (the output pair, model layers) even when they "
                        "are unreadable or not stamped as usdretarget's; read-only files are never replaced")
    p.add_argument("--wait", metavar="SECONDS", type=float, default=0.0,
                   help="when another run of the shot holds its output folder's lock, wait this long for it "
                        "(default 0: exit 2 at once, naming the holder)")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run",
        help="run a shot's retarget graph",
        description=(
            "Read the RetargetGraph of SHOT, validate it (types, connections, required inputs, cycles, versions: "
            "exit code 2 and nothing written on any problem), evaluate it and write <shot>_retargeted.usda (a root "
            "layer sublayering the generated <shot>_retarget.usdc over the shot). User layers are never modified."
        ),
    )
    p.add_argument("shot", metavar="SHOT.usda", help="the shot's root layer")
    add_run_options(p)
    p.set_defaults(func=run)


def execute(shot, args) -> int:
    """Run ``shot`` with the options of ``args``; print the summary on stdout. Shared with ``demo``."""
    from usdretarget.errors import ExecutionError
    from usdretarget.graph.runner import run_shot
    from usdretarget.progress import progress_enabled

    try:
        labels = False if getattr(args, "no_labels", False) else getattr(args, "labels", None)
        summary = run_shot(shot, graph=getattr(args, "graph", None), out_dir=getattr(args, "out", None),
                           progress=not getattr(args, "no_progress", False) and progress_enabled(), labels=labels,
                           wait=getattr(args, "wait", 0.0) or 0.0,
                           force=bool(getattr(args, "force", False)))
    except ExecutionError as exc:
        log.error("%s", exc)
        return 1
    print(summary.text(), file=sys.stdout)
    return 0


def run(args) -> int:
    return execute(args.shot, args)
