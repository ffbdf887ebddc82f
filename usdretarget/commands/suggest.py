"""``usdretarget suggest SHOT --count N``: the capture frames whose labels would help most, best first.

The ranking (:func:`usdretarget.suggest_frames`) is written as the suggestion prim ``/LabelSuggestions`` of the
shot's labels layer (see :mod:`usdretarget.usd.label_suggestions`) and printed, one frame per line.
"""

from __future__ import annotations

import json
import logging
import sys

log = logging.getLogger("usdretarget.commands.suggest")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "suggest",
        help="rank the capture frames whose labels would help most (frames to label next)",
        description=(
            "Ranks the frames of the shot's capture (the marker set or source SkelAnimation the labels use, or "
            "--source) that are not labelled yet by how much a label there would reduce the model's uncertainty "
            "over the whole capture (the labelled frames count as already chosen). Writes the ranking as the prim "
            "/LabelSuggestions (sourceTimes, ranks, scores) of SHOT_labels.usda beside the shot (or --labels "
            "FILE), replacing an older one; the shot's own layers are never edited. Prints the time codes, best "
            "first; label one with `usdretarget label add SHOT --source-time T --pose-time P`. "
            "Exit code 0 done, 2 bad input (nothing written)."
        ),
    )
    p.add_argument("shot", metavar="SHOT", help="the shot's root layer (.usda/.usd)")
    p.add_argument("--count", "-n", type=int, required=True, metavar="N", help="how many frames to suggest")
    p.add_argument("--source", metavar="PRIM", help="capture prim (marker set or SkelAnimation); default: as the "
                   "existing labels, else the one usdretarget new-shot recorded")
    p.add_argument("--labels", metavar="FILE", help="labels layer (default SHOT_labels.usda beside the shot)")
    p.add_argument("--seed", type=int, default=0, help="breaks ties between equally good frames (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args) -> int:
    from usdretarget.errors import InputError
    from usdretarget.usd.label_suggestions import suggest_for_shot

    if args.count < 1:
        raise InputError(f"{args.shot}: --count must be >= 1, got {args.count}")
    suggestion, out = suggest_for_shot(args.shot, args.count, labels_path=args.labels, source=args.source,
                                       random_state=args.seed)
    if args.json:
        json.dump({"source": suggestion.source, "labels": suggestion.label_count, "layer": str(out),
                   "frames": [{"rank": int(r), "sourceTime": float(t), "score": float(s)}
                              for r, t, s in zip(suggestion.ranks, suggestion.times, suggestion.scores)]},
                  sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        rows = [("rank", "time", "score")]
        rows += [(str(r), f"{t:g}", f"{s:.4g}") for r, t, s in zip(suggestion.ranks, suggestion.times,
                                                                     suggestion.scores)]
        widths = [max(len(row[i]) for row in rows) for i in range(3)]
        for row in rows:
            sys.stdout.write("  ".join(c.rjust(w) for c, w in zip(row, widths)) + "\n")
    log.info("%s: %d frame(s) of %s suggested (%d labelled)", out, args.count, suggestion.source,
             suggestion.label_count)
    return 0
