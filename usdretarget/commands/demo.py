"""``usdretarget demo [DIR]``: copy the sample shot into DIR and run its own graph, the generative default
(``DIR/shot_retargeted.usda``); the sample's ``paper_graph.usda`` is copied too."""

from __future__ import annotations

import logging
import shutil
from importlib import resources
from pathlib import Path

from usdretarget.commands.run import add_run_options, execute

log = logging.getLogger("usdretarget.commands.demo")

SAMPLE = "shot"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="copy the sample shot into a folder and retarget it",
        description=(
            "Copy the bundled sample shot (an actor's facial capture, the character 'Mira', 16 labelled poses, "
            "unlabelled ranges and two retarget graphs) into DIR and run its own graph /Graph, the generative "
            "family (Retargeter()'s default), leaving DIR/shot_retargeted.usda beside DIR/shot.usda. The paper's "
            "shared GPLVM runs on the same shot with: usdretarget run DIR/shot.usda --graph DIR/paper_graph.usda. "
            "DIR defaults to a new folder usdretarget_demo[_N] in the current directory; an existing DIR must be "
            "empty."
        ),
    )
    p.add_argument("dir", nargs="?", metavar="DIR", help="destination folder (new or empty)")
    add_run_options(p)
    p.set_defaults(func=run)


def sample_files() -> list:
    """The files of the bundled sample shot (importlib.resources traversables)."""
    folder = resources.files("usdretarget.sample_stages") / SAMPLE
    return sorted((f for f in folder.iterdir() if f.is_file() and f.name.endswith((".usda", ".usdc"))),
                  key=lambda f: f.name)


def _default_dir() -> Path:
    base = Path.cwd() / "usdretarget_demo"
    candidate, n = base, 1
    while candidate.exists():
        n += 1
        candidate = Path(f"{base}_{n}")
    return candidate


def copy_sample(dest: Path) -> Path:
    """Copy the sample shot into ``dest`` (new or empty); returns the path of its ``shot.usda``."""
    from usdretarget.errors import InputError

    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise InputError(f"{dest}: exists and is not an empty folder; choose a new DIR for the demo")
    files = sample_files()
    if not files:
        raise InputError("the bundled sample shot is missing from the installation (usdretarget.sample_stages)")
    dest.mkdir(parents=True, exist_ok=True)
    for f in files:
        with resources.as_file(f) as src:
            shutil.copyfile(src, dest / f.name)
    return dest / f"{SAMPLE}.usda"


def run(args) -> int:
    dest = Path(args.dir) if args.dir else _default_dir()
    shot = copy_sample(dest)
    log.info("sample shot copied to %s", dest)
    return execute(shot, args)
