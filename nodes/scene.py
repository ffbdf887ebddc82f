"""Scene readers: markers, head stabilisation, character parameters, correspondences."""

from __future__ import annotations

import logging

from usdretarget.errors import InputError
from usdretarget.graph import REL, Node, Port
from usdretarget_nodes.types import CharacterSpec, ParameterSource, TrainingData, coordinate_names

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


def _animation_path(ctx, targets, what: str, where: str) -> str:
    """The SkelAnimation at (or bound to) the single target of ``inputs:<what>``."""
    from usdretarget.usd.animation import animation_path

    return animation_path(ctx.stage, _one(targets, what, where), f"{where}.inputs:{what}")


def read_source_parameters(stage, anim_path: str, *, extra_parameters=(), include=None, exclude=None,
                           valid_attribute: str = "retarget:valid", where: str = "") -> ParameterSource:
    """A SkelAnimation's blendShapeWeights (+ named float attributes on it) as a ParameterSource
    (``usdretarget.usd.animation.read_animation_curves``: rows where ``valid_attribute`` is False, and NaN values,
    are unobserved)."""
    from usdretarget.usd.animation import read_animation_curves

    names, values, valid, times, tcps = read_animation_curves(
        stage, anim_path, extra_parameters=extra_parameters, include=include, exclude=exclude,
        valid_attribute=valid_attribute, where=where)
    return ParameterSource(names, values, valid, times, tcps, anim_path)


class ReadSourceParameters(Node):
    type_name = "ReadSourceParameters"
    version = 1
    doc = ("Use a SkelAnimation as the source space in place of markers (e.g. ARKit curves from import-llf): its "
           "blend-shape weights plus named float attributes; rows with retarget:valid false are unobserved.")
    reads_scene = True
    inputs = (
        Port("animation", REL, required=True, doc="the source SkelAnimation (or Skeleton/SkelRoot bound to one)"),
        Port("extraParameters", "token[]", (), doc="float attributes on the animation prim that are source columns too"),
        Port("include", "token[]", (), doc="fnmatch globs of blend shapes to keep (empty: all)"),
        Port("exclude", "token[]", (), doc="fnmatch globs of blend shapes to drop"),
        Port("validAttribute", "token", "retarget:valid", doc="time-sampled bool marking tracked rows ('' : none)"),
    )
    outputs = (Port("source", "ParameterSource", doc="values (T, P) in their own units, valid (T, P), time codes"),)

    def compute(self, ctx, animation, extraParameters, include, exclude, validAttribute):
        anim_path = _animation_path(ctx, animation, "animation", self.prim_path)
        src = read_source_parameters(ctx.stage, anim_path, extra_parameters=tuple(extraParameters),
                                     include=list(include) or None, exclude=list(exclude) or None,
                                     valid_attribute=str(validAttribute), where=self.prim_path)
        lost = int((~src.valid.all(axis=1)).sum())
        ctx.report("source", f"{len(src.names)} curves on {anim_path} ({lost} rows without tracking)")
        ctx.report("frames", src.n_frames)
        return {"source": src}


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
        from usdretarget.usd.rigs import filter_names, read_parameters

        anim_path = _animation_path(ctx, animation, "animation", self.prim_path)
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
        Port("markers", "MarkerSet|ParameterSource", required=True, doc="the source the labels refer to: the (stabilised) MarkerSet, or "
             "a ParameterSource (ReadSourceParameters)"),
        Port("character", "CharacterSpec", required=True),
    )
    outputs = (Port("training", "TrainingData"),)

    def compute(self, ctx, correspondences, markers, character):
        from usdretarget_nodes.gather import gather_training

        data = gather_training(ctx.stage, correspondences, markers, character, where=self.prim_path)
        ctx.report("labels", f"{data.X_l.shape[0]} labelled pairs, {data.X_u.shape[0]} unlabelled frames, "
                   f"{data.Y_u.shape[0]} unlabelled poses")
        return {"training": data}


NODE_TYPES = (ReadMarkers, ReadSourceParameters, StabilizeHead, ReadCharacterParameters, ReadCorrespondences)
__all__ = [c.__name__ for c in NODE_TYPES] + ["coordinate_names", "TrainingData"]
