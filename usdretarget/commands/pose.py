"""``usdretarget pose SHOT --time T --set NAME=VALUE ...``: posing completion written to the shot's posing layer.

The model is the shot's trained one: the model layer its graph writes (or reuses), read back only when it is
current (trained on the shot's present inputs); otherwise exit 2 asking for ``usdretarget run SHOT`` first. The
poses go to ``SHOT_posing.usda`` (:mod:`usdretarget.usd.posing_layer`); the shot's layers and the ``--from-keys``
layer are only read.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.commands.pose")

MODEL_TYPES = ("GenerativeModel", "SGPLVMModel", "RetargetModel")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "pose",
        help="complete a pose from a few given parameters and write it to the shot's posing layer",
        description=(
            "Complete every other parameter of the character at time code T from the shot's trained model "
            "(the model layer its graph writes; run `usdretarget run SHOT` first) and write the full pose at T "
            "to SHOT_posing.usda beside the shot (or --posing FILE), a layer usdretarget owns and composes over "
            "the shot strongest; the shot's own layers are never edited. Given values are kept exactly, the "
            "others stay inside the ranges seen in training. Poses at other times accumulate; --clear T removes "
            "one. Where the shot has capture at T the completion is that frame's retargeting with the given values "
            "fixed (generative family); --no-capture completes from the given values alone. The poses are merged "
            "into the retargeted curves: every other frame stays the run's output, and each run refreshes them. "
            "--from-keys LAYER completes every frame the animator keyed in LAYER (read only); --list prints the "
            "posed times. Prints the pose(s) as name = value (* marks a given value). A missing or stale model "
            "layer, an unknown parameter, a bad value or a time outside the shot: exit code 2, nothing written."
        ),
    )
    p.add_argument("shot", metavar="SHOT", help="the shot's root layer (.usda/.usd)")
    p.add_argument("--time", type=str, metavar="T", help="time code of the pose")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a given parameter value (parameter units); repeat for several")
    p.add_argument("--from-keys", metavar="LAYER",
                   help="a layer holding the animator's keys on the character's animation: complete every keyed "
                        "frame with its own keyed parameters")
    p.add_argument("--clear", action="append", default=[], metavar="T", help="remove the pose at time code T")
    p.add_argument("--graph", metavar="PATH", help="RetargetGraph prim path or graph file (as for run)")
    p.add_argument("--out", metavar="DIR", help="the output folder the run used (where its model layer is)")
    p.add_argument("--posing", metavar="FILE", help="posing layer (default SHOT_posing.usda beside the shot)")
    p.add_argument("--list", action="store_true",
                   help="print the poses of the posing layer as the composed shot shows them (nothing written)")
    p.add_argument("--no-capture", action="store_true",
                   help="complete from the given values alone (the pose prior), not from the shot's capture at T")
    p.add_argument("--recomplete", action="store_true",
                   help="complete every recorded pose again from its given values with the current model")
    p.add_argument("--json", action="store_true", help="print the written (or listed) poses as JSON")
    p.set_defaults(func=run)


# ------------------------------------------------------------------------------------------------ arguments
def parse_time(text: str, option: str) -> float:
    try:
        t = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{option} {text!r}: not a time code (a number)") from None
    if not math.isfinite(t):
        raise InputError(f"{option} {text!r}: not a finite time code")
    return t


def parse_sets(items, names) -> dict[str, float]:
    """{name: value} of ``--set NAME=VALUE`` items; InputError naming an unknown parameter or a bad value."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InputError(f"--set {item!r}: expected NAME=VALUE")
        if name not in names:
            raise InputError(f"--set {item!r}: {name!r} is not a parameter of the character "
                             f"(parameters: {', '.join(names)})")
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"--set {item!r}: value {text.strip()!r} of {name} is not a number") from None
        if not math.isfinite(value):
            raise InputError(f"--set {item!r}: value of {name} is not finite")
        if name in out and out[name] != value:
            raise InputError(f"--set: {name} given twice ({out[name]:g} and {value:g})")
        out[name] = value
    return out


# ------------------------------------------------------------------------------------------------ the model
def shot_model(shot: Path, *, graph: str | None = None, out_dir=None):
    """(stage, fitted estimator, CharacterSpec, capture) of the shot's graph, the model read from its model layer;
    ``capture()`` reads the capture its source mapping reads (:func:`shot_capture`; None when there is none).

    InputError (exit 2) when the model layer is missing or was trained on other inputs than the shot's present
    ones: ``usdretarget run SHOT`` trains it (posing never trains silently)."""
    from usdretarget.graph.build import validate_graph
    from usdretarget.graph.evaluate import EvalContext, _Evaluation
    from usdretarget.graph.output_files import place_output_files
    from usdretarget.graph.registry import default_registry
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.graph_scene import check_scene
    from usdretarget.usd.model_store import stale_reason
    from usdretarget.usd.shot import open_shot

    if not shot.is_file():
        raise InputError(f"{shot}: shot not found" if not shot.exists() else f"{shot}: not a shot file")
    folder = Path(out_dir) if out_dir is not None else shot.parent
    stage, graph_path = open_shot(shot, graph)
    g = validate_graph(read_graph(stage, graph_path), default_registry())
    check_scene(stage, g)
    output_files = place_output_files(g, folder, shot.stem)
    ctx = EvalContext(stage=stage, output=None, out_dir=str(folder), progress=False, cache={}, commit_models=False)
    ctx.info["shot_dir"] = str(shot.resolve().parent)
    ev = _Evaluation(g, ctx)
    ev.compute_keys()
    ev.check()
    character = next((out[p.name] for path in ev.order if path in ev.results
                      for p in g.nodes[path]["cls"].outputs if p.type == "CharacterSpec"
                      for out in [ev.results[path]]), None)
    if character is None:
        raise InputError(f"{shot}: graph {graph_path} reads no character (no CharacterSpec output)")
    writers = {k.rsplit(".inputs:", 1)[0] for k in output_files}  # e.g. FitBlend: refines a model, writes the layer
    trainers = [p for p in ev.order if any(o.type in MODEL_TYPES for o in g.nodes[p]["cls"].outputs)
                and (p in writers or not any(set(i.type.split("|")) & set(MODEL_TYPES)
                                             for i in g.nodes[p]["cls"].inputs))]
    if not trainers:
        raise InputError(f"{shot}: graph {graph_path} has no node that trains or loads a model")
    path = trainers[-1]
    cls = g.nodes[path]["cls"]
    files = [f for k, f in output_files.items() if k.rsplit(".inputs:", 1)[0] == path]
    if files:  # a training node: its model layer must be current
        out = g.nodes[path]["node"].lookup(ctx, ev.keys[path], **ev.inputs_of(path, None))
        if out is None:
            why = stale_reason(files[0], ev.keys[path], cls.type_name, cls.version) if files[0].is_file() else \
                f"{files[0]} does not exist"
            raise InputError(f"{shot}: no current model for posing ({why or f'{files[0]} is not a model layer'}); "
                             f"run `usdretarget run {shot.name}` first")
    else:  # a model loader (LoadModel), or a trainer keeping its model in memory: evaluated as a run would
        out = ev.get(path)
    model = next(v for o, v in out.items() if o in {p.name for p in cls.outputs
                                                     if p.type in MODEL_TYPES})
    names = tuple(model.target_names_ or ())
    missing = [n for n in character.names if n not in names]
    if missing:
        raise InputError(f"{shot}: the model ({path}) has no parameters {missing} of the character")
    return stage, model, character, (lambda: shot_capture(g, ev, model, path))


class Capture:
    """The shot's capture as the source mapping reads it: times (T,) time codes, X (T, dx) scene units in the
    model's source columns, weights (T, dx) the relative precision of each coordinate (1 observed, 0 unused, in
    between a hidden marker's last value in the 'online'/'offline' modes)."""

    def __init__(self, times, X, weights):
        self.times, self.X, self.weights = np.asarray(times, float), X, weights

    def at(self, t: float):
        """(x (dx,), weights (dx,)) of the frame at time code ``t``, or None when the shot has no capture there."""
        rows = np.flatnonzero(np.abs(self.times - float(t)) < 1e-9)
        if rows.size == 0 or not np.any(self.weights[rows[0]] > 0):
            return None
        return self.X[rows[0]], self.weights[rows[0]]


def shot_capture(g, ev, model, trainer: str) -> Capture | None:
    """The capture the graph's source mapping of ``trainer``'s model reads (None when the graph has none or the
    model's family does not complete from capture)."""
    if (getattr(model, "settings_", None) or {}).get("family") != "generative":
        return None
    from usdretarget.model.generative.source_map import hidden_marker_weights
    from usdretarget_nodes.types import source_columns

    for path in ev.order:
        conns = g.nodes[path]["connections"]
        if "markers" not in conns or conns.get("model", [(None, None)])[0][0] != trainer:
            continue
        src, port = conns["markers"][0]
        source = ev.get(src)[port]
        X, O = source_columns(model, source, path)
        times = np.asarray(source.times, dtype=np.float64)
        mode = ev.inputs_of(path, None).get("mode", "online")
        Xf, weights = np.where(O, X, 0.0), O.astype(np.float64)
        if mode != "independent" and not O.all() and X.shape[0] > 1:
            Xf, weights = hidden_marker_weights(Xf, O, np.asarray(source.seconds, float), model.model_.map_.noise,
                                                model.model_.marker_var_)
        return Capture(times, Xf, weights)
    return None


def complete(model, character, given: dict[str, float], frame=None) -> dict[str, float]:
    """{parameter: value} of the whole character: ``given`` kept exactly, the rest completed by ``model``: from
    the capture ``frame`` ((x, weights) of :meth:`Capture.at`) when given, else from the given values alone."""
    names = tuple(model.target_names_)
    known = np.zeros(len(names), dtype=bool)
    values = np.zeros(len(names))
    for n, v in given.items():
        known[names.index(n)] = True
        values[names.index(n)] = v
    try:
        if frame is None:
            y = model.complete_pose(values, known)
        else:
            y = model.complete_pose(values, known, markers=frame[0], marker_weights=frame[1])
    except ValueError as exc:
        raise InputError(f"posing completion: {exc}") from None
    out = {n: float(y[names.index(n)]) for n in character.names}
    out.update(given)
    return out


# ------------------------------------------------------------------------------------------------ command
def run(args) -> int:
    from usdretarget.usd.posing_layer import PosingLayer, check_pose_time, posed_channels, read_keys
    from usdretarget.usd.rigs import resolve_animation

    shot = Path(args.shot)
    if args.list:
        if args.set or args.from_keys or args.clear or args.time is not None:
            raise InputError("--list only reads; it takes no --time, --set, --from-keys or --clear")
        return list_poses(shot, args)
    if not (args.set or args.from_keys or args.clear or args.recomplete):
        raise InputError("usdretarget pose: give --time T with --set NAME=VALUE, --from-keys LAYER, --clear T or "
                         "--recomplete")
    if args.set and args.time is None:
        raise InputError("--set needs --time T (the time code of the pose)")
    if args.time is not None and not args.set:
        raise InputError("--time needs at least one --set NAME=VALUE")
    clears = [parse_time(t, "--clear") for t in args.clear]
    stage, model, character, capture_of = shot_model(shot, graph=args.graph, out_dir=args.out)
    start, end = float(stage.GetStartTimeCode()), float(stage.GetEndTimeCode())
    names = character.names
    anim_prim = resolve_animation(stage, character.anim_path)
    if anim_prim is None:
        raise InputError(f"{shot}: the character's animation {character.anim_path} is not a SkelAnimation of the "
                         "shot; posing writes onto the character's own SkelAnimation")
    anim_path = str(anim_prim.GetPath())
    shapes, extras = posed_channels(anim_prim, character)
    if set(shapes) != set(character.blend_shapes):
        raise InputError(f"{shot}: {anim_path}.blendShapes does not name every blend shape of the character")

    requests: dict[float, dict[str, float]] = {}
    if args.set:
        t = check_pose_time(parse_time(args.time, "--time"), start, end, f"{shot}: --time")
        requests[t] = parse_sets(args.set, names)
    if args.from_keys:
        keys_path = Path(args.from_keys)
        if not keys_path.is_file():
            raise InputError(f"{keys_path}: keys layer not found")
        for t, given in read_keys(keys_path, anim_path, names, shapes).items():
            check_pose_time(t, start, end, f"{keys_path}: key")
            if t in requests:
                raise InputError(f"{keys_path}: time {t:g} is keyed and also given with --time/--set")
            requests[t] = given
    posing = PosingLayer(shot, stage.GetRootLayer(), posing_path=args.posing, out_dir=args.out)
    for t in clears:
        posing.clear(t)
    if args.recomplete:
        for t, rec in posing.poses().get(anim_path, {}).items():
            requests.setdefault(t, {n: v for n, v in rec["given_values"].items() if n in names})
    capture = None if args.no_capture or not requests else capture_of()
    if capture is None and requests and not args.no_capture:
        log.info("%s: the model's family or graph gives no capture to complete from: from the given values alone",
                 shot)
    written = {}
    for t, given in sorted(requests.items()):
        frame = capture.at(t) if capture is not None else None
        pose = complete(model, character, given, frame)
        posing.set_pose(anim_path, t, pose, blend_shapes=shapes, extras=extras, given=list(given),
                        capture=frame is not None)
        written[t] = (pose, list(given), frame is not None)
    out = posing.save()
    _print(written, clears, args)
    if out is not None:
        log.info("%s: %d pose(s) written, %d cleared (%s)", out, len(written), len(clears), anim_path)
    return 0


def composed_poses(shot: Path, posing_path=None, out_dir=None) -> dict[float, tuple[dict[str, float], list[str]]]:
    """{time: ({parameter: value}, given names)} of every posed time, read from the run's output (else the shot)
    with the posing layer composed strongest (:func:`usdretarget.usd.posing_layer.add_posing_layer`): what the
    composed stage shows."""
    from usdretarget.usd.posing_layer import add_posing_layer
    from usdretarget.usd.output import open_layer, open_stage
    from usdretarget.usd.posing_layer import PosingLayer, posing_layer_path

    path = Path(posing_path) if posing_path else posing_layer_path(shot)
    if not path.is_file():
        raise InputError(f"{path}: no posing layer (nothing posed yet; see usdretarget pose --help)")
    record = PosingLayer(shot, open_layer(shot, what="shot"), posing_path=path, out_dir=out_dir)
    stage = open_stage(record.base_path(), what="retargeted shot")
    add_posing_layer(stage, shot, posing=path)
    out = {}
    for anim_path, per in record.poses().items():
        prim = stage.GetPrimAtPath(anim_path)
        shapes = [str(n) for n in (prim.GetAttribute("blendShapes").Get() or [])] if prim else []
        for t, rec in per.items():
            values = {}
            weights = prim.GetAttribute("blendShapeWeights").Get(t) if prim else None
            if weights is not None:
                values.update({n: float(w) for n, w in zip(shapes, weights) if n in rec["values"]})
            for n in rec["values"]:
                if n not in values and prim and prim.GetAttribute(n):
                    values[n] = float(prim.GetAttribute(n).Get(t))
            out[t] = ({n: values[n] for n in rec["values"] if n in values}, rec["given"], rec["capture"])
    return dict(sorted(out.items()))


def list_poses(shot: Path, args) -> int:
    _print(composed_poses(shot, args.posing, args.out), [], args)
    return 0


def _print(written, clears, args) -> None:
    if args.json:
        json.dump({"poses": [{"time": t, "values": pose, "given": given, "capture": capture}
                             for t, (pose, given, capture) in written.items()],
                   "cleared": clears}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return
    for t in clears:
        print(f"cleared time {t:g}")
    for t, (pose, given, capture) in written.items():
        print(f"time {t:g}  ({f'with the capture at {t:g}' if capture else 'from the given values alone'})")
        width = max(len(n) for n in pose)
        for n, v in pose.items():
            shown = 0.0 if abs(v) < 1e-12 else v  # a channel on its seen bound of 0 prints as 0, not 3e-17
            print(f"  {n:<{width}} = {shown:.6g}{'  *' if n in given else ''}")
