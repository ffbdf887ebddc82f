"""The shots of a batch: command-line arguments (``SHOT.usda``, ``FOLDER`` or ``@list.txt``) and each shot's
output folder.

A folder stands for the shot root layers under it (:func:`usdretarget.usd.shot_discovery.find_shots`: the USD
files no other file there composes, that usdretarget did not write, and that compose a RetargetGraph).

A list file holds one shot path per line, relative to the list file's folder; blank lines and lines starting with
``#`` are skipped. Output folders: beside each shot, or under ``out_root`` mirrored relative to the common parent
folder of all the shots (``shots/a/s010.usda`` and ``shots/b/s020.usda`` with ``--out-root out`` go to ``out/a/``
and ``out/b/``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from usdretarget.errors import InputError
from usdretarget.usd.safe_files import USD_SUFFIXES as SHOT_SUFFIXES



@dataclass(frozen=True)
class Shot:
    """One shot of a batch: ``path`` (absolute), ``name`` (as shown: relative to the current folder when inside
    it), ``out_dir`` (absolute output folder; None = beside the shot)."""

    path: Path
    name: str
    out_dir: Path | None = None

    @property
    def folder(self) -> Path:
        """The folder the run writes into."""
        return self.out_dir if self.out_dir is not None else self.path.parent


def _display(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _check_shot(path: Path, where: str) -> Path:
    if path.suffix.lower() not in SHOT_SUFFIXES:
        raise InputError(f"{where}: {path} is not a USD file (expected {', '.join(SHOT_SUFFIXES)})")
    if not path.is_file():
        raise InputError(f"{where}: shot {path} not found" if not path.exists() else f"{where}: {path} is not a file")
    return path.resolve()


def read_shot_list(list_file: str | os.PathLike) -> list[Path]:
    """Absolute shot paths listed in ``list_file`` (InputError naming the file and line of a bad entry)."""
    list_file = Path(list_file)
    if not list_file.is_file():
        raise InputError(f"@{list_file}: shot list not found")
    shots = []
    for number, line in enumerate(list_file.read_text(encoding="utf-8").splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        where = f"{list_file}:{number}"
        if text.startswith("@"):
            raise InputError(f"{where}: a shot list cannot include another list ({text})")
        path = Path(text)
        shots.append(_check_shot(path if path.is_absolute() else list_file.parent / path, where))
    return shots


def expand_shot_args(args: list[str], *, need_graph: bool = True) -> list[Path]:
    """Absolute shot paths from ``SHOT.usda``, ``FOLDER`` and ``@list.txt`` arguments, in order (InputError: a
    missing or non-USD shot, a bad list line, a folder with no shot, no shot at all, or a shot named twice).
    ``need_graph``: a folder's shots must compose a RetargetGraph (False when ``--graph`` supplies one)."""
    shots: list[Path] = []
    for arg in args:
        if arg.startswith("@"):
            shots += read_shot_list(arg[1:])
        elif Path(arg).is_dir():
            from usdretarget.usd.shot_discovery import find_shots

            shots += find_shots(arg, need_graph=need_graph)
        else:
            shots.append(_check_shot(Path(arg), "shot"))
    if not shots:
        raise InputError("no shots given (the arguments and @lists name none)")
    seen: set[Path] = set()
    for path in shots:
        if path in seen:
            raise InputError(f"shot {path} is named twice")
        seen.add(path)
    return shots


def assign_output_dirs(paths: list[Path], out_root: str | os.PathLike | None) -> list[Shot]:
    """:class:`Shot` records for absolute ``paths``: output beside each shot, or mirrored under ``out_root``."""
    if out_root is None:
        return [Shot(p, _display(p)) for p in paths]
    root = Path(out_root).resolve()
    common = Path(os.path.commonpath([str(p.parent) for p in paths]))
    return [Shot(p, _display(p), root / p.parent.relative_to(common)) for p in paths]
