"""Mapping steps of the shared GPLVM: source map (cleaned markers), target map (parameters, variance, std), posing
completion; and the animation writer both families share.  Scene access goes through ``usdretarget.usd``."""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from usdretarget.errors import InputError
from usdretarget.graph import REL, Node, Port
from usdretarget_nodes.types import (ANY_MODEL, GENERATIVE_MODEL, SGPLVM_MODEL, check_model, cleaned_markers, known_pose,
                                     model_input, source_columns)

log = logging.getLogger("usdretarget.nodes.mapping")


@dataclass
class FrameLatents:
    """Latent points of a shot: Z (T, dz); times (T,) stage time codes; seconds (T,)."""

    Z: np.ndarray
    times: np.ndarray
    seconds: np.ndarray


def stage_mpu(ctx, source=None) -> float:
    """metersPerUnit of the run's stage (1 without a stage, or for a source not in scene lengths)."""
    from usdretarget.usd.animation import stage_meters_per_unit
    from usdretarget_nodes.types import source_units_are_meters

    if ctx.stage is None or (source is not None and not source_units_are_meters(source)):
        return 1.0
    return stage_meters_per_unit(ctx.stage)


def write_cleaned(ctx, cleaned, transforms, path: str) -> None:
    """Write cleaned markers (head-fixed; ``transforms`` (T, 4, 4) put them back in capture space) at ``path``."""
    from usdretarget.usd.markers import write_markers

    if transforms is not None:
        H = transforms
        cleaned = replace(cleaned, points=np.einsum("tmi,tij->tmj", cleaned.points, H[:, :3, :3]) + H[:, None, 3, :3])
    write_markers(ctx.output.layer, path, cleaned, meters_per_unit=stage_mpu(ctx))
    ctx.report("written", [f"{path} (cleaned markers)"])


class SourceMap(Node):
    type_name = "SourceMap"
    version = 1
    doc = ("Map every frame of the shot to a latent point (online filter, offline smoother or independent frames) "
           "and write the cleaned markers (occlusions filled) beside the capture.")
    writes_output = True
    inputs = (
        model_input(SGPLVM_MODEL),
        Port("markers", "MarkerSet|ParameterSource", required=True, doc="the shot's source: the (stabilised) MarkerSet, or a "
             "ParameterSource (ReadSourceParameters; no cleaned markers then)"),
        Port("transforms", "HeadTransforms", doc="head transforms to put the cleaned markers back in capture space"),
        Port("mode", "token", "online", doc="'online' (causal, real time), 'offline' (smoother) or 'independent'",
             choices=("online", "offline", "independent")),
        Port("sigmaC", "double", -1.0, doc="marker noise std in stage units, or parameter units for a "
             "ParameterSource (negative: the model's own noise)"),
        Port("sigmaT", "double", -1.0, doc="temporal smoothness, stage units per second (negative: 3 normalised "
                                           "units per second; inf: none)"),
        Port("writeCleaned", "bool", True, doc="write the cleaned markers"),
        Port("cleanedPath", "token", "", doc="prim of the cleaned markers (default <markers>Cleaned)", generated_prim=True),
    )
    outputs = (
        Port("latents", "FrameLatents"),
        Port("cleaned", "MarkerSet", doc="cleaned markers, head-fixed, meters, all valid"),
    )

    def check(self, ctx, inputs):
        """The default cleaned-markers prim (``<markers>Cleaned``) may not be a prim the user's layers define (an
        authored cleanedPath is checked by its port)."""
        if inputs.get("cleanedPath") or not inputs.get("writeCleaned", True) or ctx.stage is None:
            return
        sources = [m for m in ctx.upstream(self.prim_path, "MarkerSet") if getattr(m, "prim_path", None)]
        if sources:
            from usdretarget.usd.shot import generated_prim_problem

            path = f"{sources[0].prim_path}Cleaned"
            problem = generated_prim_problem(ctx.stage, path)
            if problem:
                raise InputError(f"{self.prim_path}.inputs:cleanedPath (default {path!r}): a generated prim cannot "
                                 f"be authored there: {problem}; author another cleanedPath")

    def compute(self, ctx, model, markers, transforms, mode, sigmaC, sigmaT, writeCleaned, cleanedPath):
        from usdretarget.model.sgplvm import map_source, resolve_noise, source_frames

        model = check_model(model, "sgplvm", self.prim_path)
        X, O = source_columns(model, markers, self.prim_path)
        nx, mpu = model.normalizer_x_, stage_mpu(ctx, markers)
        with ctx.bar(markers.n_frames, "mapping") as bar:  # frames (offline: smoother iterations)
            try:
                sigma_c, sigma_t = resolve_noise(nx, model.model_, None if sigmaC < 0 else float(sigmaC) * mpu,
                                                 None if sigmaT < 0 else float(sigmaT) * mpu)
                res = map_source(model.model_, *source_frames(nx, X, O), times_s=markers.seconds, mode=str(mode),
                                 sigma_c=sigma_c, sigma_t=sigma_t, frame_rate=float(markers.time_codes_per_second),
                                 progress=bar)
            except ValueError as exc:
                raise InputError(f"{self.prim_path}: {exc}") from None
        cleaned = cleaned_markers(markers, nx.names, nx.inverse_transform(res.X))
        return {"latents": FrameLatents(res.Z, markers.times.copy(), markers.seconds.copy()), "cleaned": cleaned}

    def write(self, ctx, outputs, **inputs):
        if inputs.get("writeCleaned") and outputs["cleaned"] is not None:
            path = inputs.get("cleanedPath") or f"{inputs['markers'].prim_path}Cleaned"
            write_cleaned(ctx, outputs["cleaned"], inputs.get("transforms"), path)


class TargetMap(Node):
    type_name = "TargetMap"
    version = 1
    doc = ("Character parameters at the shot's latents, with the normalised predictive variance per frame and the "
           "standard deviation per parameter (parameter units).")
    inputs = (model_input(SGPLVM_MODEL), Port("latents", "FrameLatents", required=True))
    outputs = (
        Port("animation", "ParameterTrack", doc="values (T, P) in parameter units at the shot's time codes"),
        Port("variance", "FrameVariance", doc="(T,) normalised predictive variance"),
        Port("stddev", "ParameterStd", doc="(T, P) predictive std, parameter units"),
    )

    def compute(self, ctx, model, latents):
        from usdretarget.usd.rigs import ParameterTrack

        model = check_model(model, "sgplvm", self.prim_path)
        Y, var, std = model.map_target(latents.Z, return_var=True, return_std=True)
        names = model.target_names_ or tuple(f"p{k}" for k in range(Y.shape[1]))
        return {"animation": ParameterTrack(names, Y, latents.times), "variance": np.asarray(var),
                "stddev": np.asarray(std)}


class CompletePose(Node):
    type_name = "CompletePose"
    version = 1
    doc = ("Posing completion: the animator fixes a few parameters, the model proposes the rest; the pose is at "
           "time code ``time``, and with ``character`` connected it is written to the shot's posing layer "
           "(SHOT_posing.usda, strongest), never into the run's output where the main writer would overwrite it.")
    writes_output = True
    inputs = (
        model_input(SGPLVM_MODEL),
        Port("knownNames", "token[]", (), doc="parameters the animator fixed"),
        Port("knownValues", "double[]", (), doc="their values (parameter units), same order"),
        Port("logvarWeight", "double", 1.0, doc="weight of the predictive log-variance term"),
        Port("time", "double", None, doc="time code of the pose (default: the stage's start time code)"),
        Port("character", "CharacterSpec", doc="when connected: write the pose at ``time`` to the posing layer"),
    )
    outputs = (Port("pose", "ParameterTrack", doc="one row at ``time``: every parameter (known ones kept exactly)"),)

    def check(self, ctx, inputs):
        """knownNames/knownValues agree in length and name parameters of the model (or of the character it is
        trained on), and ``time`` lies in the shot, before anything computes."""
        time = inputs.get("time")
        if time is not None and ctx.stage is not None:
            from usdretarget.usd.posing_layer import check_pose_time

            check_pose_time(time, ctx.stage.GetStartTimeCode(), ctx.stage.GetEndTimeCode(),
                            f"{self.prim_path}.inputs:time")
        if inputs.get("knownNames") is None or inputs.get("knownValues") is None:
            return  # connected to a node that has not run yet: checked in compute
        names, values = list(inputs["knownNames"]), np.asarray(inputs["knownValues"], float).reshape(-1)
        if len(names) != values.size:
            raise InputError(f"{self.prim_path}: {len(names)} knownNames but {values.size} knownValues")
        known = ctx.upstream(self.prim_path, SGPLVM_MODEL, GENERATIVE_MODEL, ANY_MODEL, "TrainingData",
                             "CharacterSpec")
        if not names or not known:
            return
        first = known[0]
        params = getattr(first, "target_names_", None) or getattr(first, "target_names", None) or getattr(
            first, "names", ())
        unknown = [n for n in names if n not in tuple(params)]
        if unknown:
            raise InputError(f"{self.prim_path}.inputs:knownNames: {unknown} are not parameters of the model "
                             f"(parameters: {', '.join(params)})")

    @staticmethod
    def pose_time(ctx, time) -> float:
        """The pose's time code: ``time``, else the stage's start time code (0 without a stage)."""
        if time is not None:
            return float(time)
        return ctx.stage.GetStartTimeCode() if ctx.stage is not None else 0.0

    def compute(self, ctx, model, knownNames, knownValues, logvarWeight=1.0, time=None, character=None):
        from usdretarget.usd.rigs import ParameterTrack

        model = check_model(model, "sgplvm", self.prim_path)
        values, known = known_pose(model, knownNames, knownValues, self.prim_path)
        try:
            y = model.complete_pose(values, known, logvar_weight=float(logvarWeight))
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"pose": ParameterTrack(tuple(model.target_names_ or ()), y[None], [self.pose_time(ctx, time)])}

    def write(self, ctx, outputs, **inputs):
        """With ``character`` connected: the pose into the shot's posing layer (atomic; the shot's layers and
        the run's output layers are not touched)."""
        character = inputs.get("character")
        if character is None or ctx.stage is None or not ctx.stage.GetRootLayer().realPath:
            return
        from pathlib import Path

        from usdretarget.usd.posing_layer import PosingLayer, posed_channels
        from usdretarget.usd.rigs import resolve_animation

        pose = outputs["pose"]
        anim = resolve_animation(ctx.stage, character.anim_path)
        if anim is None:
            raise InputError(f"{self.prim_path}: {character.anim_path} is not a SkelAnimation of the shot; the "
                             "posing layer writes onto the character's own SkelAnimation")
        shapes, extras = posed_channels(anim, character)
        values = {n: float(v) for n, v in zip(pose.names, pose.values[0])}
        shot = Path(ctx.stage.GetRootLayer().realPath)
        layer = PosingLayer(shot, ctx.stage.GetRootLayer(), out_dir=ctx.out_dir)  # merged with the output on
        # disk now, and again into the new output when the run commits it (usdretarget.usd.posing_layer.refresh_posing)
        layer.set_pose(str(anim.GetPath()), float(pose.times[0]), values, blend_shapes=shapes, extras=extras,
                       given=list(inputs.get("knownNames") or ()))
        path = layer.save()
        ctx.report("written", [f"{anim.GetPath()} pose at {float(pose.times[0]):g} ({path.name}, posing layer)"])


class WriteAnimation(Node):
    type_name = "WriteAnimation"
    version = 1
    doc = ("Write the parameters as time samples on the character's SkelAnimation (blend shapes into "
           "blendShapeWeights, other controls into their attributes) with retarget:variance and retarget:stddev.")
    writes_output = True
    inputs = (
        Port("animation", "ParameterTrack", required=True),
        Port("character", "CharacterSpec", required=True),
        Port("variance", "FrameVariance", doc="written as float retarget:variance"),
        Port("stddev", "ParameterStd", doc="written as float[] retarget:stddev (order: customData names)"),
        Port("clampWeights", "bool", True, doc="clamp blend-shape weights to [0, 1]"),
        Port("target", REL, doc="SkelAnimation to write (default: the character's)"),
    )
    outputs = ()

    def compute(self, ctx, **inputs):
        return {}

    def write(self, ctx, outputs, animation, character, variance, stddev, clampWeights, target):
        from usdretarget.usd.animation import write_confidence
        from usdretarget.usd.rigs import write_parameters

        anim_path = target[0] if target else character.anim_path
        track = animation.select(list(character.names))
        ranges = {n: (0.0, 1.0) for n in character.blend_shapes} if clampWeights else None
        specs = character.specs(anim_path)
        written = write_parameters(ctx.output.layer, ctx.stage, anim_path, track, specs=specs or None, ranges=ranges)
        anim_path = written or anim_path
        if stddev is not None:
            stddev = np.asarray(stddev, dtype=float)[:, [animation.names.index(n) for n in character.names]]
        write_confidence(ctx.output.layer, anim_path, track.times, variance, stddev, character.names)
        ctx.report("written", [f"{anim_path} ({len(character.names)} parameters x {track.times.size} frames)"])
        ctx.report("frames", int(track.times.size))


NODE_TYPES = (SourceMap, TargetMap, CompletePose, WriteAnimation)
