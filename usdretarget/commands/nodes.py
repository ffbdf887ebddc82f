"""``usdretarget nodes [TYPE ...] [--json]``: the installed node types, their versions and ports."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "nodes",
        help="list the installed node types (built-in and plugins), versions and ports",
        description="List the node types found through the usdretarget.nodes entry points, with their ports.",
    )
    p.add_argument("types", nargs="*", metavar="TYPE", help="only these node types")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run)


def describe(cls, source: str) -> dict:
    def port(p):
        return {"name": p.name, "type": p.type, "default": _plain(p.default), "required": p.required, "doc": p.doc}

    return {"type": cls.type_name, "version": cls.version, "doc": cls.doc, "source": source,
            "inputs": [port(p) for p in cls.inputs], "outputs": [port(p) for p in cls.outputs]}


def _plain(v):
    if isinstance(v, tuple):
        return list(v)
    return v


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.graph import default_registry

    registry = default_registry()
    names = args.types or list(registry)
    unknown = [n for n in names if n not in registry]
    if unknown:
        raise InputError(f"unknown node type(s) {', '.join(unknown)} (installed: {', '.join(registry)})")
    if args.json:
        json.dump([describe(registry[n], registry.sources[n]) for n in names], sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    for n in names:
        print(registry[n].describe())
        print(f"    from {registry.sources[n]}")
        print()
    return 0
