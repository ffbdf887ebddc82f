"""``usdretarget test SHOT… --golden DIR [--update] [--junit FILE] [--workers N] [--rtol R] [--atol A]``: run the
shots through ``batch`` and compare each generated layer with its golden copy (a regression test for CI)."""

from __future__ import annotations

import tempfile


def register(subparsers) -> None:
    from usdretarget.commands.batch import add_batch_options

    p = subparsers.add_parser(
        "test",
        help="regression test: run shots and compare their generated layers with golden ones (JUnit XML)",
        description=(
            "Run every shot as `usdretarget batch` does (into a temporary output root unless --out-root), then "
            "compare each shot's generated layer SHOT_retarget.usdc with GOLDEN/SHOT_retarget.usdc (floats within "
            "--rtol/--atol; the per-run provenance keys ignored). Prints PASS/FAIL per shot with the number of "
            "differences and the first few. --update writes or refreshes the golden files. Exit code 0 when every "
            "shot passes, 1 on any difference or failed run, 2 on bad input."
        ),
    )
    add_batch_options(p)
    p.add_argument("--golden", required=True, metavar="DIR", help="folder of the golden SHOT_retarget.usdc files")
    p.add_argument("--update", action="store_true", help="write or refresh the golden files from this run")
    p.add_argument("--junit", metavar="FILE", help="also write the results as JUnit XML (one testcase per shot)")
    p.add_argument("--out-root", metavar="DIR",
                   help="keep the outputs under DIR, mirroring the shots' folders (default: a temporary folder, "
                        "removed afterwards)")
    p.add_argument("--rtol", type=float, default=1e-6, metavar="R", help="relative float tolerance (1e-6)")
    p.add_argument("--atol", type=float, default=1e-9, metavar="A", help="absolute float tolerance (1e-9)")
    p.add_argument("--ignore-path", action="append", default=[], metavar="GLOB", dest="ignore_path",
                   help="leave out prims matching this path glob (repeatable; passed to the diff)")
    p.add_argument("--tolerances", metavar="FILE", help="per-attribute tolerances (TOML; passed to the diff)")
    p.add_argument("--show", type=int, default=5, metavar="N", help="differences printed per failing shot (5)")
    p.set_defaults(func=run)


def _load_tolerances(path: str | None, rtol: float, atol: float):
    """The ``--tolerances`` file (``usdretarget.usd.tolerances``; --rtol/--atol fill what its [default] omits)."""
    from usdretarget.usd.tolerances import load_tolerances

    return load_tolerances(path, rtol=rtol, atol=atol) if path else None


def _print(check) -> None:
    label = {"pass": "PASS", "fail": "FAIL", "updated": "UPDATED", "created": "CREATED"}[check.status]
    if check.status == "pass":
        print(f"{label} {check.name}: 0 differences")
    else:
        print(f"{label} {check.name}: {check.message}")
    if check.status in ("fail", "updated"):
        for line in check.differences:
            print(f"    {line}")
        more = check.n_lines - len(check.differences)
        if more > 0:
            print(f"    ... {more} more")


def run(args) -> int:
    from pathlib import Path

    from usdretarget.batch.golden import check_names, check_shot, diff_options
    from usdretarget.batch.junit import write_junit
    from usdretarget.batch.shots import expand_shot_args
    from usdretarget.commands.batch import run_from_args
    from usdretarget.errors import InputError

    if args.rtol < 0 or args.atol < 0:
        raise InputError(f"--rtol/--atol must be non-negative (got {args.rtol}, {args.atol})")
    golden = Path(args.golden)
    if golden.exists() and not golden.is_dir():
        raise InputError(f"--golden {golden}: not a folder")
    if not golden.is_dir() and not args.update:
        raise InputError(f"--golden {golden}: folder not found (create the golden files with --update)")
    options = diff_options(args.rtol, args.atol, args.ignore_path or None,
                           _load_tolerances(args.tolerances, args.rtol, args.atol))
    check_names(expand_shot_args(args.shots, need_graph=not getattr(args, "graph", None)))  # bad arguments exit 2 before anything runs
    with tempfile.TemporaryDirectory(prefix="usdretarget-test-") as tmp:
        report = run_from_args(args, args.out_root or tmp)
        checks = [check_shot(r, golden, update=args.update, show=max(args.show, 0), **options) for r in report.shots]
    for check in checks:
        _print(check)
    failed = sum(not c.ok for c in checks)
    print(f"{len(checks) - failed} of {len(checks)} shot(s) passed" + (f", {failed} failed" if failed else ""))
    if args.junit:
        write_junit(args.junit, checks, {r.name: r.outcome.seconds for r in report.shots})
    return 1 if failed else 0
