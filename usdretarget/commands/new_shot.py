"""``usdretarget new-shot DIR --capture TAKE --character RIG.usd[:PRIM] [--poses POSES.usd[:PRIM]]
[--previous ANIM.usd[:PRIM] ...] [--fps F] [--start FRAME] [--family NAME] [--units U] [--rigid NAME ...] [--force]``.

Writes a shot ready for ``usdretarget label import DIR/shot.usda pairs.csv`` and ``usdretarget run DIR/shot.usda``
(see :mod:`usdretarget.usd.new_shot`). Exit code 2, nothing written, for bad input: a missing or unreadable
capture, rig or pose file, a PRIM that is not a SkelAnimation, an ambiguous rig, an unknown family, a bad
``--fps``/``--start``, or a DIR holding a shot (without ``--force``) or a user file new-shot would replace.
"""

from __future__ import annotations

import logging

log = logging.getLogger("usdretarget.commands.new_shot")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "new-shot",
        help="make a shot from a capture and a character (then label it and run it)",
        description=(
            "Import the capture (Live Link Face CSV(.gz) as ARKit curves; C3D, TRC or marker CSV as markers), "
            "reference the character (its SkelAnimation found when PRIM is omitted; a rig without one gets one "
            "in a layer of the shot), the pose library and previous animations, declare the unlabelled ranges "
            "(capture, previous animations, poses) and write the retarget graph of --family into DIR/shot.usda "
            "and its sublayers. The rig and pose files are never edited. Next: usdretarget label import "
            "DIR/shot.usda pairs.csv, then usdretarget run DIR/shot.usda. A DIR holding a shot is replaced only "
            "with --force, and a file new-shot did not write never. Exit code 0 written, 2 bad input (nothing "
            "written)."
        ),
    )
    p.add_argument("dir", metavar="DIR", help="folder of the new shot (created)")
    p.add_argument("--capture", required=True, metavar="TAKE",
                   help="Live Link Face CSV(.gz), C3D, TRC or marker CSV (markers or curves detected from the file)")
    p.add_argument("--character", required=True, metavar="RIG.usd[:PRIM]",
                   help="the character's rig; PRIM its SkelAnimation (default: found in the rig)")
    p.add_argument("--poses", metavar="POSES.usd[:PRIM]",
                   help="pose library: a SkelAnimation with time samples (labels point at its poses)")
    p.add_argument("--previous", nargs="+", default=(), metavar="ANIM.usd[:PRIM]",
                   help="previous animations of the character (unlabelled character poses)")
    p.add_argument("--fps", type=float, metavar="F",
                   help="frame rate of the capture (Live Link Face: default the take's; marker CSV: its rate)")
    p.add_argument("--start", type=float, metavar="FRAME",
                   help="time code of the capture's first frame (default: the take's timecode / the file's frames)")
    p.add_argument("--family", default="generative", metavar="NAME",
                   help="graph family: generative (default, Retargeter()'s), sgplvm or paper")
    p.add_argument("--units", help="marker CSV only: length units of the values (m, cm, mm, ...)")
    p.add_argument("--rigid", nargs="+", default=(), metavar="NAME",
                   help="markers moving rigidly with the skull (3 or more: the graph stabilises the head)")
    p.add_argument("--force", action="store_true", help="replace a shot new-shot wrote in DIR before")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.usd.new_shot import build_new_shot

    shot = build_new_shot(args.dir, capture=args.capture, character=args.character, poses=args.poses,
                          previous=args.previous, fps=args.fps, start=args.start, family=args.family,
                          units=args.units, rigid=args.rigid, force=args.force)
    log.info("%s written; next: usdretarget label import %s pairs.csv, then usdretarget run %s", shot, shot, shot)
    return 0
