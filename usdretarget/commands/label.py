"""``usdretarget label add|list|remove|import SHOT ...``: author labelled pairs in the shot's labels layer.

``--snap`` (add, import) rounds off-frame times to the nearest frame; ``import`` checks every line and reports
all bad ones at once (nothing is kept then).

Labels go to ``SHOT_labels.usda`` beside the shot (never into the animator's files); ``usdretarget run`` and
these commands compose it over the shot (see :mod:`usdretarget.usd.labels`).
"""

from __future__ import annotations

import json
import logging
import sys

log = logging.getLogger("usdretarget.commands.label")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "label",
        help="add, list, remove or import labelled pairs (source frame <-> character pose)",
        description=(
            "Labels are RetargetLabel prims written to SHOT_labels.usda beside the shot (or --labels FILE); the "
            "shot's own layers are never edited. usdretarget composes that layer over the shot (strongest, as a "
            "session sublayer); to make it part of the shot for other tools, add it once as the first entry of "
            "the shot's subLayers. add/remove/import write only to a new file or to a labels layer usdretarget "
            "made (stamped customLayerData usdretarget:labelsFor); any other layer (one of the shot's, the "
            "graph, a user file, a read-only file) is refused, and so is a SHOT that usdretarget generated. "
            "A label for a source frame that is already labelled with another pose is a conflict (exit 2, "
            "naming both; --replace replaces the existing one); an identical label is kept once, with a warning. "
            "Exit code 0 done, 2 bad input (nothing written)."
        ),
    )
    sub = p.add_subparsers(dest="label_command", metavar="ACTION")
    sub.required = True

    def common(q):
        q.add_argument("shot", metavar="SHOT", help="the shot's root layer (.usda/.usd)")
        q.add_argument("--labels", metavar="FILE", help="labels layer (default SHOT_labels.usda beside the shot)")

    a = sub.add_parser("add", help="add one label")
    common(a)
    a.add_argument("--source-time", type=float, required=True, metavar="T", help="time code of the source frame")
    a.add_argument("--pose-time", type=float, required=True, metavar="P", help="time code of the pose in the pose library")
    a.add_argument("--source", metavar="PRIM", help="source prim (marker set or SkelAnimation); default: as the existing labels")
    a.add_argument("--pose-anim", metavar="PRIM", help="pose-library SkelAnimation; default: as the existing labels")
    a.add_argument("--name", help="label prim name (default Label_NN, the next free number)")
    a.add_argument("--scope", metavar="PRIM", help="parent prim of the labels (default: that of the existing labels, else /Correspondences)")
    a.add_argument("--replace", action="store_true", help="replace a label of the same source frame")
    a.add_argument("--snap", action="store_true", help="round the times to the nearest frame of their animations")
    a.set_defaults(func=run_add)

    ls = sub.add_parser("list", help="list the composed labels of the shot")
    common(ls)
    ls.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ls.set_defaults(func=run_list)

    rm = sub.add_parser("remove", help="remove labels by name/path or by source time")
    common(rm)
    rm.add_argument("names", nargs="*", metavar="LABEL", help="label prim names or paths")
    rm.add_argument("--source-time", type=float, metavar="T", help="remove the label(s) of this source frame")
    rm.add_argument("--source", metavar="PRIM", help="with --source-time: only labels of this source")
    rm.set_defaults(func=run_remove)

    im = sub.add_parser("import", help="add the pairs of a CSV file (source_time,pose_time[,source,pose_anim,name])")
    common(im)
    im.add_argument("csv", metavar="pairs.csv")
    im.add_argument("--scope", metavar="PRIM", help="parent prim of the labels")
    im.add_argument("--replace", action="store_true", help="replace labels of the same source frames")
    im.add_argument("--snap", action="store_true", help="round the times to the nearest frame of their animations")
    im.set_defaults(func=run_import)


def _editor(args, *, writable: bool = True):
    from usdretarget.usd.labels import LabelEditor

    return LabelEditor(args.shot, labels_path=args.labels, writable=writable)


def run_add(args) -> int:
    editor = _editor(args)
    path = editor.add(
        args.source_time, args.pose_time, source=args.source, pose_animation=args.pose_anim, name=args.name,
        scope=args.scope, replace=args.replace, snap=args.snap,
    )
    out = editor.save()
    log.info("%s: added %s", out, path)
    return 0


def run_list(args) -> int:
    editor = _editor(args, writable=False)
    records = editor.labels()
    if args.json:
        json.dump(
            [
                {"path": r.path, "source": r.source, "sourceTime": r.source_time, "poseAnimation": r.pose_animation,
                 "poseTime": r.pose_time, "layer": "labels" if r.in_labels_layer else "shot"}
                for r in records
            ],
            sys.stdout,
            indent=2,
        )
        sys.stdout.write("\n")
        return 0
    rows = [("label", "source", "time", "pose animation", "pose time", "layer")]
    rows += [
        (r.path, r.source, f"{r.source_time:g}", r.pose_animation, f"{r.pose_time:g}", "labels" if r.in_labels_layer else "shot")
        for r in records
    ]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    for row in rows:
        sys.stdout.write("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() + "\n")
    log.info("%d label(s) in %s", len(records), args.shot)
    return 0


def run_remove(args) -> int:
    editor = _editor(args)
    removed = editor.remove(args.names, source_time=args.source_time, source=args.source)
    out = editor.save()
    log.info("%s: removed %s", out, ", ".join(removed))
    return 0


def run_import(args) -> int:
    editor = _editor(args)
    added = editor.import_csv(args.csv, replace=args.replace, scope=args.scope, snap=args.snap)
    out = editor.save()
    log.info("%s: imported %d label(s) from %s", out, len(added), args.csv)
    return 0
