"""``usdretarget import-llf TAKE.csv[.gz] --out TAKE.usda [--fps 30] [--start FRAME] [--snap] [--force]``.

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
            "timecode; the original start timecode is kept in customLayerData. An existing --out file is "
            "replaced only if a usdretarget importer wrote it (else --force); a read-only one never. "
            "Exit code 0 written, 2 bad input (nothing written)."
        ),
    )
    p.add_argument("take", metavar="TAKE.csv", help="Live Link Face CSV export (.csv or .csv.gz)")
    p.add_argument("--out", "-o", required=True, metavar="TAKE.usda", help="layer to write (.usda/.usdc/.usd)")
    p.add_argument("--fps", type=float, default=30.0, help="timeCodesPerSecond of the layer (finite, > 0; default 30)")
    p.add_argument("--start", type=float, default=0.0, metavar="FRAME", help="time code of the first row (default 0)")
    p.add_argument("--name", help="name of the SkelRoot prim (default: the file name)")
    p.add_argument(
        "--snap", action="store_true", help="round time codes to whole frames (when no two rows share a frame)"
    )
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out file even if no usdretarget importer wrote it")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.io.llf import read_live_link_face
    from usdretarget.usd.capture_layers import finite_number, write_live_link_take

    fps = finite_number(args.fps, "--fps", positive=True)
    start = finite_number(args.start, "--start")
    take = read_live_link_face(args.take)
    out = write_live_link_take(
        take, Path(args.out), fps=fps, start=start, name=args.name, snap_tolerance=0.5 if args.snap else 0.0,
        force=args.force,
    )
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
