"""Mapping steps: source map (cleaned markers), target map (parameters, variance, std), posing completion and the
animation writer."""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from usdretarget.errors import InputError
from usdretarget.graph import REL, Node, Port

log = logging.getLogger("usdretarget.nodes.mapping")

VARIANCE_ATTR = "retarget:variance"
STDDEV_ATTR = "retarget:stddev"


@dataclass
class FrameLatents:
    """Latent points of a shot: Z (T, dz); times (T,) stage time codes; seconds (T,)."""

    Z: np.ndarray
    times: np.ndarray
    seconds: np.ndarray


def _stage_mpu(stage) -> float:
    from pxr import UsdGeom

    return float(UsdGeom.GetStageMetersPerUnit(stage))


def _check_family(model, where: str) -> None:
    family = getattr(model, "family_", "sgplvm")
    if family != "sgplvm":
        raise InputError(f"{where}: the model is of the {family!r} family; map it with the Generative* nodes "
                         "(usdretarget_nodes.generative), these nodes map the shared GPLVM")


def _model_columns(model, markers, where: str):
    """(X (T, dx), observed (T, dx)) of the source ``markers`` (MarkerSet or ParameterSource) in the model's
    source column order (matched by name)."""
    from usdretarget.usd.model_io import match_names
    from usdretarget_nodes.types import check_source, source_column_names

    check_source(markers, where)
    X, O = markers.flatten()
    names = model.normalizer_x_.names
    if names is None:
        if X.shape[1] != model.normalizer_x_.n_features:
            raise InputError(f"{where}: the model expects {model.normalizer_x_.n_features} source columns, "
                             f"{markers.prim_path} has {X.shape[1]}")
        return X, O
    cols = match_names(names, source_column_names(markers), what="source column", source=markers.prim_path)
    return X[:, cols], O[:, cols]


class SourceMap(Node):
    type_name = "SourceMap"
    version = 1
    doc = ("Map every frame of the shot to a latent point (online filter, offline smoother or independent frames) "
           "and write the cleaned markers (occlusions filled) beside the capture.")
    writes_output = True
    inputs = (
        Port("model", "RetargetModel", required=True),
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
        from usdretarget.model.retargeter import DEFAULT_SIGMA_T_N
        from usdretarget.model.source_map import map_source

        _check_family(model, self.prim_path)
        nx = model.normalizer_x_
        X, O = _model_columns(model, markers, self.prim_path)
        Xn = nx.transform(np.where(O, X, nx.mean))
        Oa = O[:, nx.active]
        from usdretarget_nodes.types import source_units_are_meters

        mpu = _stage_mpu(ctx.stage) if ctx.stage is not None and source_units_are_meters(markers) else 1.0
        sigma_c = (np.full(nx.n_active, float(np.sqrt(1.0 / model.model_.theta_x[2]))) if sigmaC < 0
                   else nx.transform_noise(float(sigmaC) * mpu))
        sigma_t = (np.full(nx.n_active, DEFAULT_SIGMA_T_N) if sigmaT < 0 else nx.transform_noise(float(sigmaT) * mpu))
        with ctx.bar(markers.n_frames, "mapping") as bar:
            try:
                res = map_source(model.model_, Xn, Oa, times_s=markers.seconds, mode=str(mode), sigma_c=sigma_c,
                                 sigma_t=sigma_t, frame_rate=float(markers.time_codes_per_second))
            except ValueError as exc:
                raise InputError(f"{self.prim_path}: {exc}") from None
            bar.update(markers.n_frames)
        X_clean = nx.inverse_transform(res.X)
        cleaned = None  # only when the source is markers and the model's columns are whole markers (x, y, z)
        if not source_units_are_meters(markers):
            pass
        elif nx.names is None:
            cleaned = replace(markers, points=X_clean.reshape(markers.n_frames, -1, 3), valid=np.ones_like(markers.valid))
        else:
            from usdretarget_nodes.types import coordinate_names

            model_markers = tuple(dict.fromkeys(n.rsplit(".", 1)[0] for n in nx.names))
            if coordinate_names(model_markers) == tuple(nx.names):
                sub = markers.select(list(model_markers))
                cleaned = replace(sub, points=X_clean.reshape(markers.n_frames, -1, 3), valid=np.ones_like(sub.valid))
        return {"latents": FrameLatents(res.Z, markers.times.copy(), markers.seconds.copy()), "cleaned": cleaned}

    def write(self, ctx, outputs, **inputs):
        from usdretarget.usd.markers import write_markers

        cleaned = outputs["cleaned"]
        if not inputs.get("writeCleaned") or cleaned is None:
            return
        H = inputs.get("transforms")
        if H is not None:
            pts = np.einsum("tmi,tij->tmj", cleaned.points, H[:, :3, :3]) + H[:, None, 3, :3]
            cleaned = replace(cleaned, points=pts)
        path = inputs.get("cleanedPath") or f"{inputs['markers'].prim_path}Cleaned"
        write_markers(ctx.output.layer, path, cleaned, meters_per_unit=_stage_mpu(ctx.stage))
        ctx.report("written", [f"{path} (cleaned markers)"])


class TargetMap(Node):
    type_name = "TargetMap"
    version = 1
    doc = ("Character parameters at the shot's latents, with the normalised predictive variance per frame and the "
           "standard deviation per parameter (parameter units).")
    inputs = (Port("model", "RetargetModel", required=True), Port("latents", "FrameLatents", required=True))
    outputs = (
        Port("animation", "ParameterTrack", doc="values (T, P) in parameter units at the shot's time codes"),
        Port("variance", "FrameVariance", doc="(T,) normalised predictive variance"),
        Port("stddev", "ParameterStd", doc="(T, P) predictive std, parameter units"),
    )

    def compute(self, ctx, model, latents):
        from usdretarget.model.target_map import map_target
        from usdretarget.usd.rigs import ParameterTrack

        _check_family(model, self.prim_path)
        ny = model.normalizer_y_
        Yn, var = map_target(model.model_, latents.Z, return_var=True)
        Y = ny.inverse_transform(Yn)
        std = ny.inverse_transform_std(np.broadcast_to(np.sqrt(var)[:, None], (var.size, ny.n_active)))
        names = ny.names if ny.names is not None else tuple(f"p{k}" for k in range(Y.shape[1]))
        return {"animation": ParameterTrack(names, Y, latents.times), "variance": np.asarray(var),
                "stddev": np.asarray(std)}


class CompletePose(Node):
    type_name = "CompletePose"
    version = 1
    doc = "Posing completion: the animator fixes a few parameters, the model proposes the rest."
    inputs = (
        Port("model", "RetargetModel", required=True),
        Port("knownNames", "token[]", (), doc="parameters the animator fixed"),
        Port("knownValues", "double[]", (), doc="their values (parameter units), same order"),
        Port("logvarWeight", "double", 1.0, doc="weight of the predictive log-variance term"),
    )
    outputs = (Port("pose", "ParameterTrack", doc="one row: every parameter (known ones kept exactly)"),)

    def check(self, ctx, inputs):
        """knownNames/knownValues agree in length and name parameters of the model (or of the character it is
        trained on), before anything computes."""
        if inputs.get("knownNames") is None or inputs.get("knownValues") is None:
            return  # connected to a node that has not run yet: checked in compute
        names, values = list(inputs["knownNames"]), np.asarray(inputs["knownValues"], float).reshape(-1)
        if len(names) != values.size:
            raise InputError(f"{self.prim_path}: {len(names)} knownNames but {values.size} knownValues")
        known = ctx.upstream(self.prim_path, "RetargetModel", "TrainingData", "CharacterSpec")
        if not names or not known:
            return
        first = known[0]
        params = getattr(getattr(first, "normalizer_y_", None), "names", None) or getattr(
            first, "target_names", None) or getattr(first, "names", ())
        unknown = [n for n in names if n not in tuple(params)]
        if unknown:
            raise InputError(f"{self.prim_path}.inputs:knownNames: {unknown} are not parameters of the model "
                             f"(parameters: {', '.join(params)})")

    def compute(self, ctx, model, knownNames, knownValues, logvarWeight):
        from usdretarget.model.posing import complete_pose
        from usdretarget.usd.rigs import ParameterTrack

        _check_family(model, self.prim_path)
        ny = model.normalizer_y_
        names = tuple(ny.names or ())
        values_in = np.asarray(knownValues, dtype=np.float64).reshape(-1)
        if len(knownNames) != values_in.size:
            raise InputError(f"{self.prim_path}: {len(knownNames)} knownNames but {values_in.size} knownValues")
        unknown = [n for n in knownNames if n not in names]
        if unknown:
            raise InputError(f"{self.prim_path}.inputs:knownNames: the model has no parameters {unknown}")
        known = np.zeros(ny.n_features, dtype=bool)
        values = ny.mean.copy()
        for n, v in zip(knownNames, values_in):
            known[names.index(n)] = True
            values[names.index(n)] = v
        try:
            pc = complete_pose(model.model_, ny.transform(values[None])[0], known[ny.active],
                               logvar_weight=float(logvarWeight))
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        y = ny.inverse_transform(pc.y[None])[0]
        y[known] = values[known]
        t = ctx.stage.GetStartTimeCode() if ctx.stage is not None else 0.0
        return {"pose": ParameterTrack(names, y[None], [t])}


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
        from pxr import Sdf

        from usdretarget.usd.rigs import write_parameters

        anim_path = target[0] if target else character.anim_path
        track = animation.select(list(character.names))
        ranges = {n: (0.0, 1.0) for n in character.blend_shapes} if clampWeights else None
        specs = character.specs(anim_path)
        written = write_parameters(ctx.output.layer, ctx.stage, anim_path, track, specs=specs or None, ranges=ranges)
        anim_path = written or anim_path
        layer = ctx.output.layer
        with Sdf.ChangeBlock():
            prim = Sdf.CreatePrimInLayer(layer, anim_path)
            if variance is not None:
                attr = prim.attributes.get(VARIANCE_ATTR) or Sdf.AttributeSpec(
                    prim, VARIANCE_ATTR, Sdf.ValueTypeNames.Float, Sdf.VariabilityVarying, True)
                attr.documentation = "Normalised predictive variance of the retargeted pose (larger: less certain)."
                for t, v in zip(track.times, np.asarray(variance, dtype=float)):
                    layer.SetTimeSample(attr.path, float(t), float(v))
            if stddev is not None:
                std = np.asarray(stddev, dtype=float)
                cols = [animation.names.index(n) for n in character.names]
                attr = prim.attributes.get(STDDEV_ATTR) or Sdf.AttributeSpec(
                    prim, STDDEV_ATTR, Sdf.ValueTypeNames.FloatArray, Sdf.VariabilityVarying, True)
                attr.documentation = "Predictive standard deviation of each parameter (parameter units)."
                from pxr import Vt

                attr.customData = {"names": Vt.TokenArray(list(character.names))}

                for t, row in zip(track.times, std[:, cols]):
                    layer.SetTimeSample(attr.path, float(t), Vt.FloatArray(row.astype(np.float32).tolist()))
        ctx.report("written", [f"{anim_path} ({len(character.names)} parameters x {track.times.size} frames)"])
        ctx.report("frames", int(track.times.size))


NODE_TYPES = (SourceMap, TargetMap, CompletePose, WriteAnimation)
