"""``usdretarget plot SHOT.usda [--out FILE.png] [--params a,b | --count N] [--frame T]``: pictures of a run."""

from __future__ import annotations

import sys
from pathlib import Path

DEFAULT_COUNT = 6


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "plot",
        help="draw a retargeted shot: curves with confidence, or the character at one frame",
        description=(
            "Read the output of `usdretarget run SHOT` (SHOT_retargeted.usda) and write a PNG. Without --frame: "
            "the retargeted curves of the busiest parameters (largest variance over the shot) with their ±2σ band "
            "(retarget:stddev), the label times, and a strip of the per-frame normalised retarget:variance with "
            "the 'check these' frames. With --frame T: the character's mesh deformed by the blend shapes at T "
            "(other controls as values) beside the capture at T (markers, or the source curves). Needs "
            "matplotlib: pip install \"usdretarget[plot]\"."
        ),
    )
    p.add_argument("shot", metavar="SHOT.usda", help="the shot's root layer (or its SHOT_retargeted.usda)")
    p.add_argument("--out", metavar="FILE.png",
                   help="picture to write (default beside the shot: SHOT_plot.png, or SHOT_frame<T>.png)")
    p.add_argument("--params", metavar="A,B,...", help="parameters to draw, comma-separated (default: the busiest)")
    p.add_argument("--count", metavar="N", type=int, default=DEFAULT_COUNT,
                   help=f"how many of the busiest parameters to draw (default {DEFAULT_COUNT})")
    p.add_argument("--frame", metavar="T", type=float, help="draw the character and the capture at time code T")
    p.add_argument("--results", metavar="DIR", help="the run's output folder (its --out; default: beside the shot)")
    p.add_argument("--animation", metavar="PATH", help="the retargeted SkelAnimation, when the run wrote several")
    p.add_argument("--labels", metavar="FILE",
                   help="labels layer composed over the shot (default: SHOT_labels.usda beside the shot, if any)")
    p.add_argument("--no-labels", action="store_true", help="do not compose the shot's labels layer")
    p.set_defaults(func=run)


def default_picture(shot: Path, frame: float | None) -> Path:
    """``SHOT_plot.png`` (or ``SHOT_frame<T>.png``) beside the shot's root layer."""
    stem = shot.name.split(".")[0]
    stem = stem[: -len("_retargeted")] if stem.endswith("_retargeted") else stem
    return shot.with_name(f"{stem}_plot.png" if frame is None else f"{stem}_frame{frame:g}.png")


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.plot import require_matplotlib
    from usdretarget.usd.retargeted_shot import (busiest, capture_at, check_frame, frame_pose, load_retargeted,
                                                 select_parameters)

    require_matplotlib()
    if args.count < 1:
        raise InputError(f"--count {args.count}: must be at least 1")
    labels = False if args.no_labels else args.labels
    shot = load_retargeted(args.shot, results=args.results, animation=args.animation, labels=labels)
    out = Path(args.out) if args.out else default_picture(Path(args.shot), args.frame)
    if not out.parent.is_dir():
        raise InputError(f"--out {out}: folder {out.parent} does not exist")
    try:
        if args.frame is None:
            from usdretarget.plot.curves import save_curves

            if args.params:
                columns = select_parameters(shot, [n.strip() for n in args.params.split(",") if n.strip()])
            else:
                columns = busiest(shot.values, args.count)
            save_curves(shot, columns, out)
        else:
            from usdretarget.plot.mesh import save_frame

            time = check_frame(shot, args.frame)
            save_frame(frame_pose(shot, time), capture_at(shot, time), out)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot write the picture ({exc})") from None
    print(out, file=sys.stdout)
    return 0
