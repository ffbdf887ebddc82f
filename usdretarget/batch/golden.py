"""Compare each shot's generated layer (``SHOT_retarget.usdc``) with a golden copy, or refresh the golden copies.

The golden file of shot ``s010.usda`` is ``GOLDEN/s010_retarget.usdc``. Layers compare with
:func:`usdretarget.usd.diff.diff_layers` (float tolerances; the per-run provenance keys ignored by default).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from usdretarget.batch.report import ShotResult
from usdretarget.errors import InputError

GENERATED_SUFFIX = "_retarget.usdc"


@dataclass
class GoldenCheck:
    """One shot's regression result: ``status`` "pass" / "fail" / "updated" / "created", the differences as
    summary lines (``differences``: one per differing attribute, the first few; ``n_lines`` in all;
    ``n_differences`` the differences they summarise), and ``message`` (why it failed, or what changed)."""

    name: str
    stem: str
    status: str
    golden: str
    n_differences: int = 0
    differences: list[str] = field(default_factory=list)  # summary lines (one per differing attribute), first few
    n_lines: int = 0  # summary lines in all
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status != "fail"


def golden_path(golden_dir: str | os.PathLike, shot: str | os.PathLike) -> Path:
    """``golden_dir/<shot stem>_retarget.usdc``."""
    return Path(golden_dir) / f"{Path(shot).stem}{GENERATED_SUFFIX}"


def diff_options(rtol: float, atol: float, ignore_paths=None, tolerances=None) -> dict:
    """Keyword arguments for :func:`usdretarget.usd.diff.diff_layers`: float tolerances, prim-path globs left out
    (``ignore_paths``) and per-attribute tolerances (a ``usdretarget.usd.tolerances.Tolerances``)."""
    options: dict = {"rtol": rtol, "atol": atol}
    if ignore_paths:
        options["ignore_paths"] = list(ignore_paths)
    if tolerances is not None:
        options["tolerances"] = tolerances
    return options


def _copy_atomic(src: Path, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}.", suffix=dest.suffix, dir=dest.parent)
    os.close(fd)
    try:
        shutil.copyfile(src, tmp)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def check_shot(result: ShotResult, golden_dir: str | os.PathLike, *, update: bool = False, show: int = 5,
               **diff_kwargs) -> GoldenCheck:
    """Compare (or with ``update``: refresh) the golden layer of one batch result (``diff_kwargs``: see
    :func:`diff_options`)."""
    from usdretarget.usd.diff import diff_layers
    from usdretarget.usd.diff_summary import summarize

    stem = Path(result.path).stem
    golden = golden_path(golden_dir, result.path)
    check = GoldenCheck(result.name, stem, "fail", str(golden))
    if not result.ok:
        check.message = f"the run failed (exit {result.outcome.exit_code}): {result.outcome.message}"
        return check
    generated = Path(result.out_dir) / f"{stem}{GENERATED_SUFFIX}"
    if not golden.is_file():
        if update:
            _copy_atomic(generated, golden)
            check.status, check.message = "created", f"wrote {golden}"
        else:
            check.message = f"no golden layer {golden} (create it with --update)"
        return check
    diffs = diff_layers(golden, generated, **diff_kwargs)
    check.n_differences = len(diffs)
    lines = [str(r) for r in summarize(diffs)]
    check.differences, check.n_lines = lines[:show], len(lines)
    if not diffs:
        check.status = "pass"
    elif update:
        _copy_atomic(generated, golden)
        check.status, check.message = "updated", f"replaced {golden} ({len(diffs)} difference(s))"
    else:
        check.message = f"{len(diffs)} difference(s) from {golden}"
    return check


def check_names(shots: list[Path]) -> None:
    """InputError when two shots share a name (their golden files would collide)."""
    seen: dict[str, Path] = {}
    for path in shots:
        if path.stem in seen:
            raise InputError(f"shots {seen[path.stem]} and {path} have the same name {path.stem!r}: "
                             "their golden layers would collide")
        seen[path.stem] = path
