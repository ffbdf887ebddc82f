"""Scene readers: markers, head stabilisation, character parameters, correspondences."""

from __future__ import annotations

import logging

import numpy as np

from usdretarget.errors import InputError
from usdretarget.graph import REL, Node, Port
from usdretarget_nodes.types import CharacterSpec, TrainingData, coordinate_names

log = logging.getLogger("usdretarget.nodes.scene")


def _one(targets, what: str, where: str) -> str:
    if len(targets) != 1:
        raise InputError(f"{where}.inputs:{what}: needs exactly one target, has {len(targets)}")
    return targets[0]


class ReadMarkers(Node):
    type_name = "ReadMarkers"
    version = 1
    doc = "Read a marker set (UsdGeom.Points with MocapMarkersAPI) through the composed stage, in meters."
    reads_scene = True
    inputs = (
        Port("markers", REL, required=True, doc="the Points prim of the marker set"),
        Port("include", "token[]", (), doc="fnmatch globs of markers to keep (empty: all)"),
        Port("exclude", "token[]", (), doc="fnmatch globs of markers to drop"),
    )
    outputs = (Port("markers", "MarkerSet", doc="points (T, M, 3) meters, valid (T, M), stage time codes"),)

    def compute(self, ctx, markers, include, exclude):
        from usdretarget.usd.markers import read_markers

        path = _one(markers, "markers", self.prim_path)
        ms = read_markers(ctx.stage, path, include=list(include) or None, exclude=list(exclude) or None)
        ctx.report("markers", f"{ms.n_markers} on {path} ({int((~ms.valid).sum())} occluded samples)")
        ctx.report("frames", ms.n_frames)
        return {"markers": ms}


class StabilizeHead(Node):
    type_name = "StabilizeHead"
    version = 1
    doc = "Remove head motion by rigid alignment of the rigid markers (mocap:rigidMarkers by default)."
    inputs = (
        Port("markers", "MarkerSet", required=True),
        Port("rigidMarkers", "token[]", (), doc="rigid marker names (empty: the prim's mocap:rigidMarkers)"),
        Port("reference", "token", "mean", doc="'mean' (Procrustes mean) or 'first' frame", choices=("mean", "first")),
        Port("fill", "token", "hold", doc="frames without 3 rigid markers: 'hold' or 'interpolate'",
             choices=("hold", "interpolate")),
    )
    outputs = (
        Port("markers", "MarkerSet", doc="head-fixed markers"),
        Port("transforms", "HeadTransforms", doc="(T, 4, 4) stabilised -> capture, row vectors"),
    )

    def compute(self, ctx, markers, rigidMarkers, reference, fill):
        from usdretarget.usd.stabilize import stabilize_head

        ms, H = stabilize_head(markers, list(rigidMarkers) or None, reference=str(reference), fill=str(fill))
        return {"markers": ms, "transforms": H}


class ReadCharacterParameters(Node):
    type_name = "ReadCharacterParameters"
    version = 1
    doc = ("The character's parameters: the blend shapes of its SkelAnimation plus extra float controls authored "
           "on each animation prim (any units, e.g. a jaw rotation in degrees).")
    reads_scene = True
    inputs = (
        Port("animation", REL, required=True, doc="the character's SkelAnimation (or Skeleton/SkelRoot bound to one)"),
        Port("extraParameters", "token[]", (), doc="float attributes on the animation prims that are parameters too"),
        Port("include", "token[]", (), doc="fnmatch globs of blend shapes to drive (empty: all)"),
        Port("exclude", "token[]", (), doc="fnmatch globs of blend shapes not to drive"),
    )
    outputs = (Port("character", "CharacterSpec"),)

    def compute(self, ctx, animation, extraParameters, include, exclude):
        from pxr import UsdSkel

        from usdretarget.usd.rigs import filter_names, read_parameters

        target = _one(animation, "animation", self.prim_path)
        prim = ctx.stage.GetPrimAtPath(target)
        if not prim:
            raise InputError(f"{self.prim_path}.inputs:animation: no prim at {target}")
        if prim.IsA(UsdSkel.Animation):
            anim_path = target
        else:
            from usdretarget.usd.rigs import resolve_animation

            anim = resolve_animation(ctx.stage, target)
            if anim is None:
                raise InputError(f"{self.prim_path}.inputs:animation: {target} has no SkelAnimation bound")
            anim_path = str(anim.GetPath())
        track = read_parameters(ctx.stage, anim_path, times=[ctx.stage.GetStartTimeCode()])
        keep = filter_names(track.names, list(include) or None, list(exclude) or None)
        shapes = tuple(track.names[k] for k in keep)
        for name in extraParameters:
            if not ctx.stage.GetPrimAtPath(anim_path).GetAttribute(name):
                raise InputError(f"{self.prim_path}.inputs:extraParameters: {anim_path} has no attribute {name!r}")
        spec = CharacterSpec(anim_path=anim_path, blend_shapes=shapes, extras=tuple(extraParameters))
        ctx.report("parameters", f"{len(spec.names)} on {anim_path} ({len(shapes)} blend shapes"
                   + (f", {', '.join(spec.extras)}" if spec.extras else "") + ")")
        return {"character": spec}


class ReadCorrespondences(Node):
    type_name = "ReadCorrespondences"
    version = 1
    doc = ("Training data from RetargetLabel pairs (mocap frame <-> pose-library pose) and RetargetUnlabeledSource "
           "ranges (performance frames, existing character animation).")
    reads_scene = True
    inputs = (
        Port("correspondences", REL, required=True, doc="prims holding RetargetLabel / RetargetUnlabeledSource prims"),
        Port("markers", "MarkerSet", required=True, doc="the (stabilised) marker set the labels refer to"),
        Port("character", "CharacterSpec", required=True),
    )
    outputs = (Port("training", "TrainingData"),)

    def compute(self, ctx, correspondences, markers, character):
        from usdretarget_nodes.gather import gather_training

        data = gather_training(ctx.stage, correspondences, markers, character, where=self.prim_path)
        ctx.report("labels", f"{data.X_l.shape[0]} labelled pairs, {data.X_u.shape[0]} unlabelled frames, "
                   f"{data.Y_u.shape[0]} unlabelled poses")
        return {"training": data}


NODE_TYPES = (ReadMarkers, StabilizeHead, ReadCharacterParameters, ReadCorrespondences)
__all__ = [c.__name__ for c in NODE_TYPES] + ["coordinate_names", "TrainingData"]
