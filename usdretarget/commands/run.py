"""``usdretarget run SHOT.usda [--graph PATH] [--out DIR] [--dry-run] [--json]``: evaluate the shot's retarget graph."""

from __future__ import annotations

import json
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
            "layer sublayering the generated <shot>_retarget.usdc over the shot). User layers are never modified. "
            "The shot's override layer (<shot>_overrides.usda, written by usdretarget graph set/new) is composed "
            "over it."
        ),
    )
    p.add_argument("shot", metavar="SHOT.usda", help="the shot's root layer")
    add_run_options(p)
    p.add_argument("--dry-run", action="store_true",
                   help="check everything a run checks (layers, relationships and their targets, graph, inputs, "
                        "labels, files in the way) and print the plan: each node read, reused or computed, and "
                        "the files a run would write; writes nothing")
    p.add_argument("--json", action="store_true", help="print the summary (or the plan) as JSON")
    p.set_defaults(func=run)


def execute(shot, args) -> int:
    """Run ``shot`` with the options of ``args``; print the summary on stdout. Shared with ``demo``."""
    from usdretarget.errors import ExecutionError
    from usdretarget.graph.runner import run_shot
    from usdretarget.progress import progress_enabled

    labels = False if getattr(args, "no_labels", False) else getattr(args, "labels", None)
    if getattr(args, "dry_run", False):
        from usdretarget.graph.plan import plan_shot

        plan = plan_shot(shot, graph=getattr(args, "graph", None), out_dir=getattr(args, "out", None),
                         labels=labels, force=bool(getattr(args, "force", False)))
        _print(plan, args)
        return 0
    try:
        summary = run_shot(shot, graph=getattr(args, "graph", None), out_dir=getattr(args, "out", None),
                           progress=not getattr(args, "no_progress", False) and progress_enabled(), labels=labels,
                           wait=getattr(args, "wait", 0.0) or 0.0,
                           force=bool(getattr(args, "force", False)))
    except ExecutionError as exc:
        log.error("%s", exc)
        return 1
    _print(summary, args, check=_check_these(summary))
    return 0


def _check_these(summary) -> list[tuple[str, list[float], str]]:
    """Per animation the run wrote a ``retarget:variance`` on: (prim path, the frames whose normalised variance
    is in the top 5%, the same as compact ranges). Empty when the run wrote no variance."""
    from usdretarget.errors import InputError
    from usdretarget.usd.check_frames import compact_ranges, top_variance_frames, variance_samples
    from usdretarget.usd.output import open_layer

    if summary.generated is None:
        return []
    try:
        found = variance_samples(open_layer(summary.generated, what="generated layer"))
    except InputError:
        return []
    out = []
    for path, (times, variance) in sorted(found.items()):
        frames = top_variance_frames(times, variance)
        out.append((path, [float(t) for t in frames], compact_ranges(frames, times)))
    return out


def _print(summary, args, check=()) -> None:
    if getattr(args, "json", False):
        data = summary.as_dict()
        if len(check) == 1:
            data["checkThese"] = check[0][1]
        elif check:
            data["checkThese"] = {path: frames for path, frames, _ in check}
        json.dump(data, sys.stdout, indent=2, default=str)
        sys.stdout.write("\n")
    else:
        print(summary.text(), file=sys.stdout)
        for path, _, text in check:
            where = f" ({path})" if len(check) > 1 else ""
            print(f"check these{where}: {text}  (top 5% normalised variance)", file=sys.stdout)


def run(args) -> int:
    return execute(args.shot, args)
