"""``usdretarget import-llf TAKE.csv[.gz] --out TAKE.usda [--fps F] [--start FRAME] [--exact] [--force]``.

Time codes are whole frames by default: fps from the take (its 30 Hz rows), the first row at the take's own
timecode counted in frames; ``--fps`` and ``--start`` override, ``--exact`` keeps each row's exact (fractional)
time code.

Exit code 2, nothing written, for bad input: an unreadable take, a NaN/inf/non-positive ``--fps``, a NaN/inf
``--start``, or an existing ``--out`` file that no usdretarget importer wrote (unless ``--force``) or that is
read-only.
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger("usdretarget.commands.import_llf")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-llf",
        help="import a Live Link Face CSV take as a USD SkelAnimation",
        description=(
            "Read a Live Link Face CSV export (plain or .gz) and write a USD layer holding a SkelRoot/Skeleton/"
            "SkelAnimation with time-sampled blendShapeWeights under camelCase ARKit names, the head and eye "
            "angles as liveLinkFace:* float attributes, and a time-sampled bool retarget:valid that is false "
            "where tracking was lost (those rows carry no weight samples). Each row's time comes from its own "
            "timecode: by default rounded to a whole frame at the take's own rate, the first row at the take's "
            "start timecode counted in frames (--fps, --start override; --exact keeps fractional codes); the "
            "original start timecode is kept in customLayerData. An existing --out file is "
            "replaced only if a usdretarget importer wrote it (else --force); a read-only one never. "
            "Exit code 0 written, 2 bad input (nothing written)."
        ),
    )
    p.add_argument("take", metavar="TAKE.csv", help="Live Link Face CSV export (.csv or .csv.gz)")
    p.add_argument("--out", "-o", required=True, metavar="TAKE.usda", help="layer to write (.usda/.usdc/.usd)")
    p.add_argument("--fps", type=float, default=None,
                   help="timeCodesPerSecond of the layer (finite, > 0; default: the take's row rate, 30)")
    p.add_argument("--start", type=float, default=None, metavar="FRAME",
                   help="time code of the first row (default: the take's start timecode as a frame count)")
    p.add_argument("--name", help="name of the SkelRoot prim (default: the file name)")
    times = p.add_mutually_exclusive_group()
    times.add_argument("--exact", action="store_true",
                       help="keep each row's exact time code (fractional frames) instead of whole frames")
    times.add_argument("--snap", action="store_true",
                       help="whole frames only when every row is within half a frame of one (else exact codes)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out file even if no usdretarget importer wrote it")
    p.set_defaults(func=run)


def write_take(take, out: Path, *, fps=None, start=None, name=None, exact=False, snap=False, force=False) -> Path:
    """Write a read take as the command does: fps None -> the take's rate, start None -> its timecode in frames;
    whole frames unless ``exact`` (or ``snap``: whole frames only when every row is within half a frame)."""
    from usdretarget.usd.capture_layers import (
        finite_number, take_frame_rate, take_start_frame, write_live_link_take,
    )

    fps = take_frame_rate(take) if fps is None else finite_number(fps, "--fps", positive=True)
    start = take_start_frame(take, fps) if start is None else finite_number(start, "--start")
    return write_live_link_take(take, out, fps=fps, start=start, name=name, snap_tolerance=0.5 if snap else 0.0,
                                whole_frames=not (exact or snap), force=force)


def run(args) -> int:
    from usdretarget.io.llf import read_live_link_face

    take = read_live_link_face(args.take)
    out = write_take(take, Path(args.out), fps=args.fps, start=args.start, name=args.name, exact=args.exact,
                     snap=args.snap, force=args.force)
    log.info(
        "%s: %d rows (%d without tracking) from %s, %.1f s, start timecode %s",
        out,
        take.n_frames,
        int((~take.valid).sum()),
        take.source,
        float(take.times_s[-1]),
        take.start_timecode,
    )
    return 0
