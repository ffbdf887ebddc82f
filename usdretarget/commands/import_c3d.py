"""``usdretarget import-c3d FILE.c3d|FILE.trc|FILE.csv --out FILE.usda [--start FRAME] [--rigid NAME ...] [--force]``.

Exit code 2, nothing written, for bad input: an unreadable capture, a NaN/inf ``--start``, a ``--rate`` that is
not finite and > 0, or an existing ``--out`` file that no usdretarget importer wrote (unless ``--force``) or that
is read-only.
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger("usdretarget.commands.import_c3d")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-c3d",
        help="import optical marker capture (C3D, TRC or marker CSV) as a USD marker set",
        description=(
            "Read a C3D file (needs the optional 'c3d' package: pip install usdretarget[c3d]), a TRC file, or a "
            "wide marker CSV (frame,time,<marker>.x,<marker>.y,<marker>.z,...; needs --units, and --rate when "
            "it has no time column) and "
            "write a USD layer holding one marker set: a UsdGeom.Points with MocapMarkersAPI (marker names, "
            "capture rate), time-sampled points in the file's units (metersPerUnit set from them) and per-frame "
            "validity from the gaps. timeCodesPerSecond is the capture rate; time codes are the file's frame "
            "numbers unless --start is given. An existing --out file is replaced only if a usdretarget importer "
            "wrote it (else --force); a read-only one never. Exit code 0 written, 2 bad input (nothing written)."
        ),
    )
    p.add_argument("capture", metavar="FILE.c3d|FILE.trc|FILE.csv", help="C3D, TRC or marker CSV file")
    p.add_argument("--out", "-o", required=True, metavar="FILE.usda", help="layer to write (.usda/.usdc/.usd)")
    p.add_argument("--start", type=float, default=None, metavar="FRAME", help="time code of the first frame")
    p.add_argument("--name", help="name of the root prim (default: the file name)")
    p.add_argument(
        "--rigid", nargs="+", default=(), metavar="NAME", help="markers moving rigidly with the skull (head stabilisation)"
    )
    p.add_argument("--up-axis", choices=("Y", "Z"), help="upAxis to author on the layer (default: not authored)")
    p.add_argument(
        "--keep-zeros", action="store_true", help="C3D: treat points at exactly (0,0,0) as data, not gaps"
    )
    p.add_argument("--units", help="CSV only: length units of the values (m, cm, mm, ...)")
    p.add_argument("--rate", type=float, help="CSV only: capture rate in Hz (default: from the time column)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing --out file even if no usdretarget importer wrote it")
    p.set_defaults(func=run)


def read_capture(path: Path, *, keep_zeros: bool = False, units: str | None = None, rate: float | None = None):
    """Read a capture file by its suffix (``.c3d``; ``.trc``/``.trc.gz``; ``.csv``/``.csv.gz`` with ``units``
    and optional ``rate``); other suffixes -> InputError."""
    from usdretarget.errors import InputError
    from usdretarget.usd.capture_layers import finite_number

    if rate is not None:
        rate = finite_number(rate, "--rate", positive=True)
    name = path.name.lower()
    if name.endswith((".csv", ".csv.gz")):
        from usdretarget.io.marker_csv import read_marker_csv

        if not units:
            raise InputError(f"{path}: a marker CSV carries no units: pass --units (m, cm, mm, ...)")
        return read_marker_csv(path, units=units, rate=rate)
    if units or rate:
        raise InputError(f"{path}: --units and --rate apply to marker CSV files only (C3D and TRC carry their own)")
    if name.endswith(".c3d"):
        from usdretarget.io.c3d_reader import read_c3d

        return read_c3d(path, zeros_are_gaps=not keep_zeros)
    if name.endswith((".trc", ".trc.gz")):
        from usdretarget.io.trc import read_trc

        return read_trc(path)
    raise InputError(f"{path}: unknown capture format (expected .c3d, .trc or .csv)")


def run(args) -> int:
    from usdretarget.usd.capture_layers import finite_number, write_marker_capture

    start = None if args.start is None else finite_number(args.start, "--start")
    capture = read_capture(Path(args.capture), keep_zeros=args.keep_zeros, units=args.units, rate=args.rate)
    out = write_marker_capture(
        capture, Path(args.out), start=start, name=args.name, rigid_names=tuple(args.rigid), up_axis=args.up_axis,
        force=args.force,
    )
    log.info(
        "%s: %d markers x %d frames at %g Hz (%s), %d gaps, from %s",
        out,
        len(capture.names),
        capture.n_frames,
        capture.rate,
        capture.units,
        int((~capture.valid).sum()),
        capture.source,
    )
    return 0
