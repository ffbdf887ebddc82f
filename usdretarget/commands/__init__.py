"""CLI subcommands: one module per command, each exposing ``register(subparsers)``.

``register`` adds an ``argparse`` sub-parser and sets ``func=callable(args) -> int`` (the exit code) on it.
"""

COMMAND_MODULES = (
    "demo",
    "run",
    "batch",
    "test",
    "nodes",
    "graph",
    "diff",
    "check",
    "new_shot",
    "import_llf",
    "import_c3d",
    "label",
    "plot",
    "suggest",
    "pose",
)
