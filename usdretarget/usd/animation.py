"""Scene access of the built-in graph nodes that is not markers, rigs or correspondences: the SkelAnimation an input
names, a SkelAnimation's curves as a source space, the per-frame confidence written beside the animation, and the
stage's unit.  (The nodes themselves never import ``pxr``.)

Times are stage time codes; values are in the parameters' own units; rows are frames.
"""

from __future__ import annotations

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdretarget.errors import InputError

__all__ = ["stage_meters_per_unit", "animation_path", "read_animation_curves", "write_confidence",
           "VARIANCE_ATTR", "STDDEV_ATTR"]

VARIANCE_ATTR = "retarget:variance"
STDDEV_ATTR = "retarget:stddev"


def stage_meters_per_unit(stage: Usd.Stage) -> float:
    """The stage's metersPerUnit (root layer metadata)."""
    return float(UsdGeom.GetStageMetersPerUnit(stage))


def animation_path(stage: Usd.Stage, target: str, where: str) -> str:
    """The SkelAnimation at ``target`` or bound to it (Skeleton, SkelRoot, skinned mesh); ``where`` (e.g.
    ``"/Graph/Read.inputs:animation"``) names the input in the InputError when there is none."""
    from usdretarget.usd.rigs import resolve_animation

    prim = stage.GetPrimAtPath(target)
    if not prim:
        raise InputError(f"{where}: no prim at {target}")
    if prim.IsA(UsdSkel.Animation):
        return target
    anim = resolve_animation(stage, target)
    if anim is None:
        raise InputError(f"{where}: {target} has no SkelAnimation bound")
    return str(anim.GetPath())


def read_animation_curves(stage: Usd.Stage, anim_path: str, *, extra_parameters=(), include=None, exclude=None,
                          valid_attribute: str = "retarget:valid", where: str = ""):
    """A SkelAnimation's blendShapeWeights (+ named float attributes on it) as source curves.

    Frames: the union of the time samples of the weights, the extra attributes and ``valid_attribute``; rows where
    ``valid_attribute`` (a time-sampled bool, as written by ``import-llf``) is False, and NaN values, are unobserved.
    Without that attribute every row is observed.  Returns (names (P,), values (T, P) with 0 where unobserved,
    valid (T, P) bool, times (T,) time codes, timeCodesPerSecond).
    """
    from usdretarget.usd.rigs import read_parameters

    prim = stage.GetPrimAtPath(anim_path)
    attrs = [UsdSkel.Animation(prim).GetBlendShapeWeightsAttr()]
    for name in extra_parameters:
        attr = prim.GetAttribute(name)
        if not attr:
            raise InputError(f"{where}.inputs:extraParameters: {anim_path} has no attribute {name!r}")
        attrs.append(attr)
    valid_attr = prim.GetAttribute(valid_attribute) if valid_attribute else None
    if valid_attr:
        attrs.append(valid_attr)
    times = sorted({float(t) for a in attrs for t in a.GetTimeSamples()})
    if not times:
        raise InputError(f"{where}: {anim_path} has no time samples to use as a source")
    track = read_parameters(stage, anim_path, times=times, include=include, exclude=exclude)
    values, names = track.values, track.names
    if extra_parameters:
        extra = read_parameters(stage, {n: f"{anim_path}.{n}" for n in extra_parameters}, times=times)
        values, names = np.hstack([values, extra.values]), names + extra.names
    rows = np.ones(len(times), dtype=bool)
    if valid_attr:
        q = Usd.AttributeQuery(valid_attr)
        rows = np.array([bool(q.Get(Usd.TimeCode(t))) if q.Get(Usd.TimeCode(t)) is not None else True
                         for t in times])
    valid = rows[:, None] & np.isfinite(values)
    return names, np.where(valid, values, 0.0), valid, np.asarray(times), float(stage.GetTimeCodesPerSecond())


def write_confidence(layer: Sdf.Layer, anim_path: str, times, variance=None, stddev=None, names=()) -> None:
    """Time samples of the mapping's confidence on ``anim_path`` in ``layer``: float ``retarget:variance`` (T,)
    (normalised predictive variance) and float[] ``retarget:stddev`` (T, P) in parameter units, its column order
    recorded as customData names.  Either may be None (not written)."""
    with Sdf.ChangeBlock():
        prim = Sdf.CreatePrimInLayer(layer, anim_path)
        if variance is not None:
            attr = prim.attributes.get(VARIANCE_ATTR) or Sdf.AttributeSpec(
                prim, VARIANCE_ATTR, Sdf.ValueTypeNames.Float, Sdf.VariabilityVarying, True)
            attr.documentation = "Normalised predictive variance of the retargeted pose (larger: less certain)."
            for t, v in zip(times, np.asarray(variance, dtype=float)):
                layer.SetTimeSample(attr.path, float(t), float(v))
        if stddev is not None:
            attr = prim.attributes.get(STDDEV_ATTR) or Sdf.AttributeSpec(
                prim, STDDEV_ATTR, Sdf.ValueTypeNames.FloatArray, Sdf.VariabilityVarying, True)
            attr.documentation = "Predictive standard deviation of each parameter (parameter units)."
            attr.customData = {"names": Vt.TokenArray(list(names))}
            for t, row in zip(times, np.asarray(stddev, dtype=float)):
                layer.SetTimeSample(attr.path, float(t), Vt.FloatArray(row.astype(np.float32).tolist()))
