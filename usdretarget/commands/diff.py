"""``usdretarget diff A B [--composed] [--rtol R] [--atol A] [--ignore KEY ...]``: compare two USD files.

Prints one line per difference (``path [@ time]: kind: message``) and a summary line. Exit code 0 when
equal, 1 when different, 2 for bad input (a missing or non-USD file).
"""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "diff",
        help="structural comparison of two USD layers or composed stages (exit 1 if they differ)",
        description=(
            "Compare two USD files: prims, types, applied schemas, properties, connections, relationship "
            "targets, metadata and time samples (per time), floats within a tolerance. By default the layers "
            "are compared as authored; --composed compares the flattened composed stages instead. "
            "Provenance keys of customLayerData that change on every run (usdretarget version, creation "
            "time, input paths) are ignored. Exit code 0 equal, 1 different, 2 bad input."
        ),
    )
    p.add_argument("a", metavar="A", help="first USD file")
    p.add_argument("b", metavar="B", help="second USD file")
    p.add_argument("--composed", action="store_true", help="compare composed (flattened) stages, not layers")
    p.add_argument("--rtol", type=float, default=1e-6, metavar="R", help="relative float tolerance (1e-6)")
    p.add_argument("--atol", type=float, default=1e-9, metavar="A", help="absolute float tolerance (1e-9)")
    p.add_argument("--ignore", action="append", default=[], metavar="KEY",
                   help="also ignore this customLayerData key (fnmatch pattern; repeatable)")
    p.add_argument("--no-default-ignores", action="store_true",
                   help="compare the per-run provenance keys too (version, creation time, paths)")
    p.add_argument("--limit", type=int, default=0, metavar="N", help="print at most N differences (0: all)")
    p.add_argument("--json", action="store_true", help="print the differences as a JSON list")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.usd.diff import DEFAULT_IGNORED, diff_layers

    if args.rtol < 0 or args.atol < 0:
        raise InputError(f"--rtol/--atol must be non-negative (got {args.rtol}, {args.atol})")
    ignore = tuple(args.ignore) + (() if args.no_default_ignores else DEFAULT_IGNORED)
    diffs = diff_layers(args.a, args.b, rtol=args.rtol, atol=args.atol, composed=args.composed,
                        ignore_keys=ignore)
    shown = diffs if args.limit <= 0 else diffs[: args.limit]
    if args.json:
        json.dump([{"path": d.path, "time": d.time, "kind": d.kind, "message": d.message} for d in shown],
                  sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for d in shown:
            print(d)
        if len(shown) < len(diffs):
            print(f"... {len(diffs) - len(shown)} more")
        what = "composed stages" if args.composed else "layers"
        print(f"{len(diffs)} difference(s)" if diffs else f"{what} are equal")
    return 1 if diffs else 0
