"""The posing layer: poses completed by ``usdretarget pose``, merged into the retargeted curves, in a layer
usdretarget owns.

* The poses of shot ``SHOT.usda`` live in ``SHOT_posing.usda`` beside it (:func:`posing_layer_path`), stamped
  ``customLayerData usdretarget:posingFor = "SHOT.usda"`` (:data:`POSING_KEY`). Only a new file or a layer so
  stamped is ever written (never the shot's layers, the labels layer, an output or model layer, a user file);
  every save is atomic (a temporary file renamed into place), so a killed writer leaves the old layer whole.
* The record: the character's SkelAnimation over carries ``customData["usdretargetPoses"]`` (:data:`RECORD_KEY`),
  ``{"T": {"given": {name: value}, "pose": {name: value}, "capture": bool}}``: per posed time code, the values the
  animator gave, the completed pose (every parameter, parameter units) and whether it was completed with the
  shot's capture at T.
* The merged curves: for each posed attribute (``blendShapeWeights``, each extra control such as ``jawRotate``)
  the layer holds the time samples of the *base* (the run's output composed over the shot, ``SHOT_retargeted.usda``
  in the output folder, or the shot itself before any run) with the posed times replaced (inserted where the base
  has no sample). USD takes an attribute's samples whole from the strongest layer that has any, so composed
  strongest (:func:`add_posing_layer`) the animation is the retargeted curve except
  at the posed times. Every save rebuilds the curves from the record and the base (:meth:`PosingLayer.save`);
  ``run`` calls :func:`refresh_posing` after committing its output, so the curves follow each new output.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from pxr import Sdf, Usd, Vt

from usdretarget.errors import InputError
from usdretarget.usd.layer_stack import open_checked

log = logging.getLogger("usdretarget.usd.posing_layer")

POSING_SUFFIX = "_posing.usda"
POSING_KEY = "usdretarget:posingFor"
RECORD_KEY = "usdretargetPoses"  # prim customData: {"T": {"given": {...}, "pose": {...}, "capture": bool}}


def posing_layer_path(shot_path: str | Path) -> Path:
    """``dir/SHOT.usda`` -> ``dir/SHOT_posing.usda``."""
    shot_path = Path(shot_path)
    return shot_path.with_name(shot_path.name.split(".")[0] + POSING_SUFFIX)


def add_posing_layer(stage, shot_path: str | os.PathLike, *, posing: str | os.PathLike | None = None) -> Path | None:
    """Compose the shot's posing layer (``SHOT_posing.usda``, written by ``usdretarget pose``) into an open
    ``stage`` as the first (strongest) session sublayer: in front of the labels and override layers, so its poses
    win over everything a run or the animator's layers author. Returns the path composed, or None when there is
    no posing layer or the stage's layer stack has it already. An unreadable one raises InputError naming it."""
    path = Path(posing) if posing is not None else posing_layer_path(shot_path)
    if not path.is_file():
        return None
    real = os.path.realpath(path)
    if any(layer.realPath and os.path.realpath(layer.realPath) == real
           for layer in stage.GetLayerStack(includeSessionLayers=True)):
        return None
    open_checked(real, what="posing layer", referrer=None, asset=None)
    stage.GetSessionLayer().subLayerPaths.insert(0, real)
    return path


def is_posing_layer(layer: Sdf.Layer) -> bool:
    """True when the layer is stamped as a posing layer written by ``usdretarget pose`` (:data:`POSING_KEY`)."""
    return bool(layer.customLayerData.get(POSING_KEY))


def _time_key(time: float) -> str:
    return f"{float(time):g}"


def check_pose_time(time: float, start: float, end: float, where: str) -> float:
    """``time`` as a float, or InputError naming it when it is not finite, outside [start, end] (the shot's
    time codes) or would not survive USD's text format (six significant digits)."""
    t = float(time)
    if not math.isfinite(t):
        raise InputError(f"{where}: time {time!r} is not a finite time code")
    if t < start - 1e-9 or t > end + 1e-9:
        raise InputError(f"{where}: time {t:g} is outside the shot (time codes {start:g} .. {end:g})")
    if float(_time_key(t)) != t:
        raise InputError(f"{where}: time {t!r}: USD's text format keeps six significant digits of a time code; "
                         "give a time that survives a save")
    return t


class PosingLayer:
    """Read and edit the posing layer of one shot; changes reach the disk only at :meth:`save` (atomic).

    ``PosingLayer(shot_path, shot_root, posing_path=None, out_dir=None)``: ``shot_root`` is the shot's root layer
    (its time metadata is copied into a new posing layer). ``posing_path`` must be a new ``.usda`` file or a
    posing layer usdretarget wrote (InputError otherwise, nothing written). ``out_dir`` is the run's output
    folder (default the shot's): its ``SHOT_retargeted.usda`` is the base the curves are merged into.
    """

    def __init__(self, shot_path: str | Path, shot_root: Sdf.Layer, *, posing_path: str | Path | None = None,
                 out_dir: str | Path | None = None):
        from usdretarget.usd.output import copy_stage_metadata, open_layer
        from usdretarget.usd.safe_files import check_replaceable

        self.shot_path = Path(shot_path)
        self.out_dir = Path(out_dir) if out_dir is not None else self.shot_path.parent
        self.path = Path(posing_path) if posing_path else posing_layer_path(self.shot_path)
        if self.path.resolve() == self.shot_path.resolve():
            raise InputError(f"{self.path}: the posing layer cannot be the shot itself")
        if self.path.suffix != ".usda":
            raise InputError(f"{self.path}: the posing layer must be a .usda file")
        state = check_replaceable(
            self.path, owned=is_posing_layer, what="a posing layer written by usdretarget pose", force=False,
            remedy="poses are written only to a new file or to a posing layer usdretarget made "
                   f"(default {posing_layer_path(self.shot_path).name}); pass another --posing",
        )
        self.layer = Sdf.Layer.CreateAnonymous("posing.usda")
        if state.kind == "layer":
            self.layer.TransferContent(open_layer(self.path, what="posing layer"))
            owner = self.layer.customLayerData.get(POSING_KEY)
            if owner != self.shot_path.name:
                log.warning("%s: posing layer made for %s, used for %s", self.path, owner, self.shot_path.name)
            if float(self.layer.timeCodesPerSecond) != float(shot_root.timeCodesPerSecond):
                raise InputError(f"{self.path}: timeCodesPerSecond {self.layer.timeCodesPerSecond:g} differs from "
                                 f"the shot's {shot_root.timeCodesPerSecond:g}; its poses would be retimed")
        else:
            copy_stage_metadata(shot_root, self.layer, include_default_prim=False, anchor=self.shot_path)
            self.layer.documentation = (
                f"Poses completed by usdretarget pose for {self.shot_path.name}, merged into the retargeted "
                "curves. Composed by usdretarget over the shot, strongest (session sublayer); the shot's files "
                "are not edited."
            )
            data = dict(self.layer.customLayerData)
            data[POSING_KEY] = self.shot_path.name
            self.layer.customLayerData = data
        self.changed = False

    # ---------------------------------------------------------------------------------------------- queries
    def _anim_specs(self) -> list[Sdf.PrimSpec]:
        out = []

        def walk(spec):
            for child in spec.nameChildren:
                if RECORD_KEY in child.customData:
                    out.append(child)
                walk(child)

        walk(self.layer.pseudoRoot)
        return out

    @staticmethod
    def _record(spec) -> dict[str, dict]:
        return {k: {"given": dict(v.get("given", {})), "pose": dict(v.get("pose", {})),
                    "capture": bool(v.get("capture", False))}
                for k, v in dict(spec.customData[RECORD_KEY]).items()}

    def poses(self) -> dict[str, dict[float, dict]]:
        """{animation path: {time: {"values": {name: value}, "given": [names], "given_values": {name: value}}}}
        of every posed time (sorted), read from the record."""
        out: dict[str, dict[float, dict]] = {}
        for spec in self._anim_specs():
            record = self._record(spec)
            out[str(spec.path)] = {
                float(k): {"values": {n: float(v) for n, v in record[k]["pose"].items()},
                           "given": sorted(record[k]["given"]),
                           "given_values": {n: float(v) for n, v in record[k]["given"].items()},
                           "capture": record[k]["capture"]}
                for k in sorted(record, key=float)}
        return out

    # ---------------------------------------------------------------------------------------------- editing
    def set_pose(self, anim_path: str, time: float, values: Mapping[str, float], *, blend_shapes: Sequence[str],
                 extras: Mapping[str, Sdf.ValueTypeName], given: Sequence[str], capture: bool = False) -> None:
        """Record the full pose ``values`` ({parameter: value}, parameter units) at ``time`` on ``anim_path``:
        every one of ``blend_shapes`` and ``extras`` ({name: value type}) must have a value; ``given`` names the
        values the animator gave; ``capture``: completed with the shot's capture at ``time``. A pose already at ``time`` is replaced. The curves are rebuilt at :meth:`save`."""
        missing = [n for n in list(blend_shapes) + list(extras) if n not in values]
        if missing:
            raise InputError(f"{self.path}: no value for {', '.join(missing)} at time {time:g}")
        names = list(blend_shapes) + list(extras)
        with Sdf.ChangeBlock():
            spec = Sdf.CreatePrimInLayer(self.layer, Sdf.Path(anim_path))  # an over: the shot defines the prim
            data = dict(spec.customData)
            record = dict(data.get(RECORD_KEY, {}))
            record[_time_key(time)] = {"given": {str(n): float(values[n]) for n in given},
                                       "pose": {str(n): float(values[n]) for n in names}, "capture": bool(capture)}
            data[RECORD_KEY] = record
            spec.customData = data
        self.changed = True

    def clear(self, time: float) -> list[str]:
        """Remove the pose at ``time`` from the record of every animation (the curve there returns to the
        base's at :meth:`save`); returns the animations changed. InputError when no pose is at that time."""
        done = []
        key = _time_key(time)
        for spec in self._anim_specs():
            data = dict(spec.customData)
            record = dict(data[RECORD_KEY])
            if key not in record:
                continue
            del record[key]
            data[RECORD_KEY] = record
            spec.customData = data
            done.append(str(spec.path))
        if not done:
            times = sorted({float(t) for s in self._anim_specs() for t in s.customData[RECORD_KEY]})
            raise InputError(f"{self.path}: no pose at time {float(time):g} (posed times: "
                             f"{', '.join(f'{t:g}' for t in times) or 'none'})")
        self.changed = True
        return done

    # ---------------------------------------------------------------------------------------------- curves
    def base_path(self) -> Path:
        """The layer whose composed animation the poses are merged into: the run's output root
        (``SHOT_retargeted.usda`` in the output folder) when it exists, else the shot."""
        from usdretarget.usd.output import output_paths

        root = output_paths(self.shot_path, self.out_dir)[1]
        return root if root.is_file() else self.shot_path

    def merge(self, base: Usd.Stage | None = None) -> None:
        """Rebuild every posed attribute's time samples: the ``base`` stage's samples (default: opened from
        :meth:`base_path`) with the recorded poses at their times; an animation with no pose left loses its over."""
        from usdretarget.usd.output import open_stage

        if base is None:
            base = open_stage(self.base_path(), what="retargeted shot")
        with Sdf.ChangeBlock():
            for spec in self._anim_specs():
                path = spec.path
                record = self._record(spec)
                for attr in list(spec.attributes):  # the curves are derived: rebuilt from nothing
                    spec.RemoveProperty(attr)
                if not record:
                    parent = self.layer.GetPrimAtPath(path.GetParentPath()) or self.layer.pseudoRoot
                    del parent.nameChildren[path.name]
                    self._prune(path.GetParentPath())
                    continue
                self._merge_anim(spec, base.GetPrimAtPath(path), record)
        self.changed = True

    def _merge_anim(self, spec, prim, record) -> None:
        times = {float(k): rec["pose"] for k, rec in record.items()}
        posed_names = set().union(*(p.keys() for p in times.values()))
        shapes = [str(n) for n in (prim.GetAttribute("blendShapes").Get() or [])] if prim else []
        if any(n in posed_names for n in shapes):
            src = prim.GetAttribute("blendShapeWeights")
            samples = {float(t): np.asarray(src.Get(t), dtype=np.float32) for t in src.GetTimeSamples()}
            attr = Sdf.AttributeSpec(spec, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
            for t, pose in times.items():
                here = src.Get(t)
                w = np.zeros(len(shapes), np.float32) if here is None or len(here) != len(shapes) else \
                    np.array(here, dtype=np.float32)
                for k, n in enumerate(shapes):
                    if n in pose:
                        w[k] = pose[n]
                samples[t] = w
            for t, w in samples.items():
                self.layer.SetTimeSample(attr.path, t, Vt.FloatArray.FromNumpy(np.asarray(w, np.float32)))
        for name in sorted(posed_names - set(shapes)):
            src = prim.GetAttribute(name) if prim else None
            type_name = src.GetTypeName() if src else Sdf.ValueTypeNames.Float
            samples = {float(t): src.Get(t) for t in src.GetTimeSamples()} if src else {}
            for t, pose in times.items():
                if name in pose:
                    samples[t] = float(pose[name])
            attr = Sdf.AttributeSpec(spec, name, type_name)
            for t, v in samples.items():
                self.layer.SetTimeSample(attr.path, t, v)

    def _prune(self, path: Sdf.Path) -> None:
        """Remove empty over ancestors left after clearing an animation's last pose."""
        while path != Sdf.Path.absoluteRootPath:
            spec = self.layer.GetPrimAtPath(path)
            if spec is None or spec.nameChildren or spec.attributes or spec.specifier != Sdf.SpecifierOver:
                return
            parent = self.layer.GetPrimAtPath(path.GetParentPath()) or self.layer.pseudoRoot
            del parent.nameChildren[path.name]
            path = path.GetParentPath()

    def save(self, base: Usd.Stage | None = None) -> Path | None:
        """Rebuild the curves (:meth:`merge`, against ``base`` or :meth:`base_path`) and write the posing layer
        atomically, record and curves in one file (only when something changed). Returns its path or None."""
        from usdretarget.usd.output import atomic_export

        if not self.changed:
            return None
        self.merge(base)
        try:
            atomic_export([(self.layer, self.path)])
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write the posing layer ({exc}); nothing written") from None
        self.changed = False
        log.info("wrote %s", self.path)
        return self.path


def refresh_posing(shot_path: str | Path, out_dir: str | Path | None = None, *,
                   posing_path: str | Path | None = None) -> Path | None:
    """After a run committed its output: rebuild the merged curves of the shot's posing layer (when there is one)
    from its record and the new output, in one atomic save. Returns the path written or None (no posing layer).
    A posing layer usdretarget does not own, or one that cannot be read, raises InputError naming it."""
    from usdretarget.usd.output import open_layer

    shot_path = Path(shot_path)
    path = Path(posing_path) if posing_path else posing_layer_path(shot_path)
    if not path.is_file():
        return None
    layer = PosingLayer(shot_path, open_layer(shot_path, what="shot root layer"), posing_path=path, out_dir=out_dir)
    if not layer._anim_specs():
        return None
    layer.changed = True
    try:
        return layer.save()
    except InputError as exc:
        raise InputError(f"{exc}; the run's output is written, the poses are merged into it at the next run or "
                         "pose (the posing layer is unchanged)") from None


def posed_channels(anim: Usd.Prim, character) -> tuple[list[str], dict]:
    """What a pose writes on the character's SkelAnimation ``anim``: (the blend shapes of ``anim.blendShapes`` that
    are the character's, in that attribute's order; {extra control: its value type name}, Float where the control
    is not authored yet).  ``character``: the graph's Character (blend_shapes, extras)."""
    shapes = [str(n) for n in (anim.GetAttribute("blendShapes").Get() or []) if str(n) in character.blend_shapes]
    extras = {}
    for n in character.extras:
        attr = anim.GetAttribute(n)
        extras[n] = attr.GetTypeName() if attr else Sdf.ValueTypeNames.Float
    return shapes, extras


def read_keys(path: Path, anim_path: str, names, blend_shapes) -> dict[float, dict[str, float]]:
    """{time: {name: value}} of the animator's keys in the layer at ``path`` (read only) on ``anim_path``: time
    samples of attributes named after parameters, and ``blendShapeWeights`` samples (their elements named by
    that layer's ``blendShapes`` on the prim, else the character's). InputError when none is found."""
    from usdretarget.usd.output import open_layer

    layer = open_layer(path, what="keys layer")
    spec = layer.GetPrimAtPath(Sdf.Path(anim_path))
    if spec is None:
        raise InputError(f"{path}: no keys on the character's animation {anim_path} (no prim spec there)")
    keys: dict[float, dict[str, float]] = {}
    for attr in spec.attributes:
        if attr.name == "blendShapeWeights":
            shapes = spec.attributes.get("blendShapes")
            order = [str(n) for n in shapes.default] if shapes is not None and shapes.default else list(blend_shapes)
            for t in layer.ListTimeSamplesForPath(attr.path):
                v = np.asarray(layer.QueryTimeSample(attr.path, t), dtype=np.float64)
                if v.size != len(order):
                    raise InputError(f"{path}: {attr.path} has {v.size} values at time {t:g}, blendShapes "
                                     f"names {len(order)}")
                for n, w in zip(order, v):
                    if n not in names:
                        raise InputError(f"{path}: {attr.path} keys {n!r}, not a parameter of the character")
                    keys.setdefault(float(t), {})[n] = float(w)
        elif attr.name in names:
            for t in layer.ListTimeSamplesForPath(attr.path):
                v = layer.QueryTimeSample(attr.path, t)
                try:
                    value = float(v)
                except (TypeError, ValueError):
                    raise InputError(f"{path}: {attr.path} at time {t:g} is not a number") from None
                keys.setdefault(float(t), {})[attr.name] = value
    if not keys:
        raise InputError(f"{path}: no time-sampled keys of the character's parameters on {anim_path}")
    for t, vals in keys.items():
        bad = [n for n, v in vals.items() if not math.isfinite(v)]
        if bad:
            raise InputError(f"{path}: key of {bad[0]} at time {t:g} is not finite")
    return dict(sorted(keys.items()))
