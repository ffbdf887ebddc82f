"""The ``usdretarget`` command line: parses global options, dispatches to ``usdretarget.commands.*``.

Exit codes: 0 success, 1 failure or differences found (or the reader of stdout closed it early), 2 bad input (``InputError``: the message names the
file, prim, attribute or frame at fault).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget")


def _configure_logging(verbosity: int, log_file: str | None) -> None:
    level = {-1: logging.WARNING, 0: logging.INFO}.get(verbosity, logging.DEBUG if verbosity > 0 else logging.ERROR)
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file:
        handlers.append(logging.FileHandler(log_file, encoding="utf-8"))
    for handler in handlers:
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("usdretarget")
    root.handlers[:] = handlers
    root.setLevel(level)
    root.propagate = False


def build_parser() -> argparse.ArgumentParser:
    from usdretarget import __version__
    from usdretarget.commands import COMMAND_MODULES

    parser = argparse.ArgumentParser(
        prog="usdretarget",
        description="Semi-supervised facial animation retargeting on USD stages.",
    )
    parser.add_argument("--version", action="version", version=f"usdretarget {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    parser.add_argument("-q", "--quiet", action="count", default=0, help="less log output (-qq for errors only)")
    parser.add_argument("--log-file", metavar="FILE", help="also write the log to FILE")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"usdretarget.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"usdretarget.commands.{name}":
                continue  # a command not built in this version
            raise
        module.register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _configure_logging(args.verbose - args.quiet, args.log_file)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's final flush
        return code
    except InputError as exc:
        log.error("%s", exc)
        return 2
    except KeyboardInterrupt:
        log.error("interrupted")
        return 1
    except BrokenPipeError:
        _silence_stdout()
        return 1


def _silence_stdout() -> None:
    """The reader of stdout went away (``usdretarget nodes | head -1``): point stdout at the null device so the
    interpreter's final flush does not fail again, and exit quietly (status 1, as Python does on a closed pipe)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass  # stdout is not a file descriptor (e.g. captured): nothing left to flush there


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
