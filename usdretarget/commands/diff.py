"""``usdretarget diff A B [--composed] [--summary] [--all] [--ignore-path GLOB ...] [--tolerances FILE] ...``.

Compares two USD files. Default output: one line per difference, except that a run of consecutive
differing time samples of one attribute prints as one line (``path @ [t0, t1]: kind: n of N samples
differ, max |a-b| = x @ t at (i,) [channel]``); ``--all`` prints every sample. ``--summary``: one line per
differing attribute and per other difference. ``--json``: the same as JSON (schema in the README). Exit code
0 when equal, 1 when different, 2 for bad input (a missing or non-USD file, a bad tolerances file).
"""

from __future__ import annotations

import json
import sys

_SCHEMA = 1


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "diff",
        help="structural comparison of two USD layers or composed stages (exit 1 if they differ)",
        description=(
            "Compare two USD files: prims, types, applied schemas, properties, connections, relationship "
            "targets, metadata and time samples (per time), floats within a tolerance. By default the layers "
            "are compared as authored; --composed compares the flattened composed stages instead. "
            "Provenance keys of customLayerData that change on every run (usdretarget version, creation "
            "time, input paths) are ignored. Runs of consecutive differing time samples print as one line "
            "(--all: every sample); --summary prints one line per differing attribute. "
            "Exit code 0 equal, 1 different, 2 bad input."
        ),
    )
    p.add_argument("a", metavar="A", help="first USD file")
    p.add_argument("b", metavar="B", help="second USD file")
    p.add_argument("--composed", action="store_true", help="compare composed (flattened) stages, not layers")
    p.add_argument("--rtol", type=float, default=None, metavar="R",
                   help="relative float tolerance (default 1e-6, or the tolerances file's [default])")
    p.add_argument("--atol", type=float, default=None, metavar="A",
                   help="absolute float tolerance (default 1e-9, or the tolerances file's [default])")
    p.add_argument("--tolerances", metavar="FILE",
                   help="TOML file of per-attribute tolerances ([default] rtol/atol, [[attribute]] path/rtol/"
                        "atol; the first matching path glob wins); --rtol/--atol override its [default]")
    p.add_argument("--ignore", action="append", default=[], metavar="KEY",
                   help="also ignore this customLayerData key (fnmatch pattern; repeatable)")
    p.add_argument("--ignore-path", action="append", default=[], metavar="GLOB",
                   help="leave out prims whose path matches this fnmatch glob, with their properties and "
                        "descendants (e.g. '/Actor/*Cleaned*'; repeatable)")
    p.add_argument("--no-default-ignores", action="store_true",
                   help="compare the per-run provenance keys too (version, creation time, paths)")
    p.add_argument("--summary", action="store_true",
                   help="one line per differing attribute (samples differing n of N, max |a-b| with its "
                        "time and channel) and per other difference")
    p.add_argument("--all", "--verbose", dest="all", action="store_true",
                   help="one line per differing time sample (no grouping of consecutive samples)")
    p.add_argument("--limit", type=int, default=0, metavar="N", help="print at most N lines or records (0: all)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON object (the differences, or with --summary the summary records)")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.usd.diff import DEFAULT_IGNORED, diff_layers
    from usdretarget.usd.diff_summary import difference_record, group_samples, summarize
    from usdretarget.usd.tolerances import Tolerances, load_tolerances

    for name in ("rtol", "atol"):
        value = getattr(args, name)
        if value is not None and not (value >= 0 and value != float("inf")):
            raise InputError(f"--{name} must be a finite non-negative number (got {value})")
    tolerances = load_tolerances(args.tolerances) if args.tolerances else Tolerances()
    tolerances = tolerances.with_defaults(tolerances.rtol if args.rtol is None else args.rtol,
                                          tolerances.atol if args.atol is None else args.atol)
    ignore = tuple(args.ignore) + (() if args.no_default_ignores else DEFAULT_IGNORED)
    diffs = diff_layers(args.a, args.b, rtol=tolerances.rtol, atol=tolerances.atol, composed=args.composed,
                        ignore_keys=ignore, ignore_paths=args.ignore_path, tolerances=tolerances)
    if args.summary:
        items = summarize(diffs)
    elif args.all or args.json:
        items = list(diffs)
    else:
        items = group_samples(diffs)
    shown = items if args.limit <= 0 else items[: args.limit]
    if args.json:
        key = "summary" if args.summary else "differences"
        records = [r.to_json() for r in shown] if args.summary else [difference_record(d) for d in shown]
        out = {"schema": _SCHEMA, "a": str(args.a), "b": str(args.b), "composed": bool(args.composed),
               "equal": not diffs, "count": len(diffs), "shown": len(shown), key: records}
        json.dump(out, sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
    else:
        for item in shown:
            print(item)
        if len(shown) < len(items):
            print(f"... {len(items) - len(shown)} more")
        what = "composed stages" if args.composed else "layers"
        if not diffs:
            print(f"{what} are equal")
        elif args.summary:
            n_attr = sum(1 for r in items if r.kind == "samples")
            print(f"{len(diffs)} difference(s): time samples of {n_attr} attribute(s) differ, "
                  f"{len(items) - n_attr} other difference(s)")
        else:
            print(f"{len(diffs)} difference(s)")
    return 1 if diffs else 0
