"""The posing layer: full character poses completed by ``usdretarget pose``, in a layer usdretarget owns.

* The poses of shot ``SHOT.usda`` live in ``SHOT_posing.usda`` beside it (:func:`posing_layer_path`), stamped
  ``customLayerData usdretarget:posingFor = "SHOT.usda"`` (:data:`POSING_KEY`). Only a new file or a layer so
  stamped is ever written (never the shot's layers, the labels layer, an output or model layer, a user file);
  every save is atomic (a temporary file renamed into place), so a killed writer leaves the old layer whole.
* A pose at time code T is one time sample at T of every parameter of the character: ``blendShapeWeights`` of
  the character's SkelAnimation (every blend shape, in its ``blendShapes`` order) and each extra control
  attribute (e.g. ``jawRotate``) on that prim. The names the animator gave at T are recorded in the prim's
  ``customData["usdretargetPosed"]`` ({"T": [names]}), so a listing can tell given from completed values.
* It is composed strongest, like the labels layer (:func:`usdretarget.usd.layer_stack.add_posing_layer`: a
  session sublayer in front of every other one). USD takes an attribute's time samples whole from the strongest
  layer that has any, so where the posing layer is composed the posed attributes follow the posed keys
  (interpolated between them), and nothing a run writes in its output layers can overwrite them.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from pxr import Sdf, Vt

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.posing_layer")

POSING_SUFFIX = "_posing.usda"
POSING_KEY = "usdretarget:posingFor"
POSED_KEY = "usdretargetPosed"  # prim customData: {"time": [given names]}


def posing_layer_path(shot_path: str | Path) -> Path:
    """``dir/SHOT.usda`` -> ``dir/SHOT_posing.usda``."""
    shot_path = Path(shot_path)
    return shot_path.with_name(shot_path.name.split(".")[0] + POSING_SUFFIX)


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

    ``PosingLayer(shot_path, stage_layer, posing_path=None)``: ``stage_layer`` is the shot's root layer (its time
    metadata is copied into a new posing layer). ``posing_path`` must be a new ``.usda`` file or a posing layer
    usdretarget wrote (InputError otherwise, nothing written).
    """

    def __init__(self, shot_path: str | Path, shot_root: Sdf.Layer, *, posing_path: str | Path | None = None):
        from usdretarget.usd.output import copy_stage_metadata, open_layer
        from usdretarget.usd.safe_files import check_replaceable

        self.shot_path = Path(shot_path)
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
                f"Poses completed by usdretarget pose for {self.shot_path.name}. Composed by usdretarget over "
                "the shot, strongest (session sublayer); the shot's files are not edited."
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
                if POSED_KEY in child.customData:
                    out.append(child)
                walk(child)

        walk(self.layer.pseudoRoot)
        return out

    def poses(self) -> dict[str, dict[float, dict]]:
        """{animation path: {time: {"values": {name: value}, "given": [names]}}} of every posed time, sorted."""
        out: dict[str, dict[float, dict]] = {}
        for spec in self._anim_specs():
            posed = dict(spec.customData[POSED_KEY])
            shapes = list(spec.attributes["blendShapes"].default) if "blendShapes" in spec.attributes else []
            per: dict[float, dict] = {}
            for key in sorted(posed, key=float):
                t = float(key)
                values: dict[str, float] = {}
                for attr in spec.attributes:
                    if attr.name == "blendShapes":
                        continue
                    v = self.layer.QueryTimeSample(attr.path, t)
                    if v is None:
                        continue
                    if attr.name == "blendShapeWeights":
                        names = [str(n) for n in (spec.customData.get("usdretargetBlendShapes") or shapes)]
                        values.update({n: float(w) for n, w in zip(names, v)})
                    else:
                        values[attr.name] = float(v)
                per[t] = {"values": values, "given": [str(n) for n in posed[key]]}
            out[str(spec.path)] = per
        return out

    # ---------------------------------------------------------------------------------------------- editing
    def set_pose(self, anim_path: str, time: float, values: Mapping[str, float], *, blend_shapes: Sequence[str],
                 extras: Mapping[str, Sdf.ValueTypeName], given: Sequence[str]) -> None:
        """Author the full pose ``values`` ({parameter: value}, parameter units) at ``time`` on ``anim_path``:
        ``blend_shapes`` (the animation's blendShapes, in order; every one must have a value) into
        blendShapeWeights, each of ``extras`` ({name: value type of the shot's attribute}) as its own attribute.
        A pose already at ``time`` is replaced."""
        missing = [n for n in list(blend_shapes) + list(extras) if n not in values]
        if missing:
            raise InputError(f"{self.path}: no value for {', '.join(missing)} at time {time:g}")
        path = Sdf.Path(anim_path)
        with Sdf.ChangeBlock():
            spec = Sdf.CreatePrimInLayer(self.layer, path)  # an over: the animation is defined by the shot
            if blend_shapes:
                attr = spec.attributes.get("blendShapeWeights") or Sdf.AttributeSpec(
                    spec, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
                w = np.array([values[n] for n in blend_shapes], dtype=np.float32)
                self.layer.SetTimeSample(attr.path, float(time), Vt.FloatArray.FromNumpy(w))
                data = dict(spec.customData)
                data["usdretargetBlendShapes"] = Vt.StringArray([str(n) for n in blend_shapes])
                spec.customData = data
            for name, type_name in extras.items():
                attr = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, type_name)
                self.layer.SetTimeSample(attr.path, float(time), float(values[name]))
            data = dict(spec.customData)
            posed = dict(data.get(POSED_KEY, {}))
            posed[_time_key(time)] = Vt.StringArray([str(n) for n in given])
            data[POSED_KEY] = posed
            spec.customData = data
        self.changed = True

    def clear(self, time: float) -> list[str]:
        """Remove the pose at ``time`` from every animation of the layer; returns the animations changed.
        InputError when no pose is at that time."""
        done = []
        key = _time_key(time)
        for spec in self._anim_specs():
            posed = dict(spec.customData[POSED_KEY])
            if key not in posed:
                continue
            path = spec.path
            with Sdf.ChangeBlock():
                for attr in list(spec.attributes):
                    if attr.name != "blendShapes" and self.layer.QueryTimeSample(attr.path, float(time)) is not None:
                        self.layer.EraseTimeSample(attr.path, float(time))
                del posed[key]
                data = dict(spec.customData)
                data[POSED_KEY] = posed
                spec.customData = data
                if not posed:  # nothing posed left on this animation: drop its over entirely
                    parent = self.layer.GetPrimAtPath(path.GetParentPath()) or self.layer.pseudoRoot
                    del parent.nameChildren[path.name]
                    self._prune(path.GetParentPath())
            done.append(str(path))
        if not done:
            times = sorted({float(t) for s in self._anim_specs() for t in s.customData[POSED_KEY]})
            raise InputError(f"{self.path}: no pose at time {float(time):g} (posed times: "
                             f"{', '.join(f'{t:g}' for t in times) or 'none'})")
        self.changed = True
        return done

    def _prune(self, path: Sdf.Path) -> None:
        """Remove empty over ancestors left after clearing an animation's pose."""
        while path != Sdf.Path.absoluteRootPath:
            spec = self.layer.GetPrimAtPath(path)
            if spec is None or spec.nameChildren or spec.attributes or spec.specifier != Sdf.SpecifierOver:
                return
            parent = self.layer.GetPrimAtPath(path.GetParentPath()) or self.layer.pseudoRoot
            del parent.nameChildren[path.name]
            path = path.GetParentPath()

    def save(self) -> Path | None:
        """Write the posing layer atomically (only when something changed). Returns its path or None."""
        from usdretarget.usd.output import atomic_export

        if not self.changed:
            return None
        try:
            atomic_export([(self.layer, self.path)])
        except OSError as exc:
            raise InputError(f"{self.path}: cannot write the posing layer ({exc}); nothing written") from None
        self.changed = False
        log.info("wrote %s", self.path)
        return self.path
