"""The generative model family (``Retargeter()``'s default), one node per step.

Training:  StandardizeTargets -> FitPosePrior -> MarkerPCA -> FitLinearMap (batched leave-one-out over (σ², λ), the
           best settings' maps averaged, the variance calibration; the fitted model without the blend, as
           ``Retargeter(blend=False).fit``) -> FitBlend (the kernel ridge regressor stacked per channel with the
           generative poses; the fitted model, as ``Retargeter().fit`` on the same TrainingData)
Mapping:   GenerativeSourceMap (bounded MAP per frame / whole shot, cleaned markers) -> GenerativeTargetMap
           (parameters, calibrated variance and std); GenerativeCompletePose (posing completion).
Each node calls the step functions of ``usdretarget.model.generative`` (or the fitted estimator's public
methods); markers in meters.  The trained model travels as a ``GenerativeModel``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from usdretarget.errors import InputError
from usdretarget.graph import Node, Port
from usdretarget.usd.safe_files import USD_SUFFIXES
from usdretarget_nodes.mapping import CompletePose, FrameLatents, SourceMap
from usdretarget_nodes.types import (GENERATIVE_MODEL, check_model, cleaned_markers, known_pose, model_input,
                                     reuse_model_layer, source_columns)

log = logging.getLogger("usdretarget.nodes.generative")


def _gen_default(name):
    """The default of a generative-family setting (GenerativeEstimator's constructor)."""
    from usdretarget.model.generative import GenerativeEstimator

    return GenerativeEstimator().get_params()[name]


@dataclass
class StandardizedTargets:
    """Target space of the generative family: standardizer (a per-column Normalizer), Yn_l (l, d) labelled and Yn_all
    (l + n, d) all poses, standardised active channels; index_y: rows of TrainingData.Y_u used."""

    standardizer: object
    Yn_l: np.ndarray
    Yn_all: np.ndarray
    index_y: np.ndarray


@dataclass
class PoseModel:
    """The Gaussian pose prior (PosePrior) and the seen range lower/upper (d,) of each standardised channel."""

    prior: object
    lower: np.ndarray
    upper: np.ndarray
    shrinkage: float
    weight: float
    margin: float | None


@dataclass
class MarkerSpace:
    """PCA of all mocap frames (MarkerPCA), the marker variances (dx,), the labelled frames X_l (l, dx) and the
    rows of TrainingData.X_u used."""

    pca: object
    marker_var: np.ndarray
    X_l: np.ndarray
    index_x: np.ndarray


@dataclass
class GenerativeLatents(FrameLatents):
    """FrameLatents of the generative family (Z = standardised poses) plus the marker weights (T, dx) of the
    solve (1 observed, 0 unused, in between a hidden marker's pseudo-observation)."""

    weights: np.ndarray | None = None


def _kept_rows(n, index, where):
    """Rows of an n-row unlabelled block that are not labelled frames (``index``)."""
    from usdretarget.model.validation import drop_rows

    try:
        return drop_rows(np.zeros((n, 0)), index, where)[1]
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from None


class StandardizeTargets(Node):
    type_name = "StandardizeTargets"
    version = 1
    doc = ("Standardise each target channel over the labelled and unlabelled poses (constant channels set aside); "
           "the standardised pose is the generative family's latent.")
    inputs = (Port("training", "TrainingData", required=True),)
    outputs = (Port("targets", "StandardizedTargets"),)

    def compute(self, ctx, training):
        from usdretarget.model.generative import standardize_targets

        t = training
        iy = _kept_rows(t.Y_u.shape[0], t.labeled_index_y, f"{self.prim_path}: labeled_index_y")
        Y_all = np.vstack([t.Y_l, t.Y_u[iy]])
        try:
            std = standardize_targets(Y_all)
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"targets": StandardizedTargets(std, std.transform(t.Y_l), std.transform(Y_all), iy)}


class FitPosePrior(Node):
    type_name = "FitPosePrior"
    version = 1
    doc = "Gaussian prior over the standardised poses (covariance shrunk towards I) and each channel's seen range."
    inputs = (
        Port("targets", "StandardizedTargets", required=True),
        Port("shrinkage", "double", _gen_default("pose_prior_shrinkage"), doc="shrinkage of the covariance towards I"),
        Port("priorWeight", "double", _gen_default("pose_prior_weight"), doc="multiplier of the prior precision"),
        Port("rangeMargin", "double", -1.0 if _gen_default("range_margin") is None else _gen_default("range_margin"),
             doc="widening of each seen range, fraction of its width (negative: unbounded)"),
    )
    outputs = (Port("poseModel", "PoseModel"),)

    def compute(self, ctx, targets, shrinkage, priorWeight, rangeMargin):
        from usdretarget.model.generative import fit_pose_prior, pose_bounds

        Yn, margin = targets.Yn_all, (None if rangeMargin < 0 else float(rangeMargin))
        try:
            prior = fit_pose_prior(Yn, shrinkage=float(shrinkage), weight=float(priorWeight))
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        lo, hi = pose_bounds(Yn, margin)
        return {"poseModel": PoseModel(prior, lo, hi, float(shrinkage), float(priorWeight), margin)}


class MarkerPCA(Node):
    type_name = "MarkerPCA"
    version = 2
    doc = "The 30 principal axes of all mocap frames (labelled + unlabelled): the space the linear map works in."
    inputs = (Port("training", "TrainingData", required=True),)
    outputs = (Port("markerSpace", "MarkerSpace"),)

    def compute(self, ctx, training):
        from usdretarget.model.generative import marker_pca

        t = training
        ix = _kept_rows(t.X_u.shape[0], t.labeled_index_x, f"{self.prim_path}: labeled_index_x")
        X_all = np.vstack([t.X_l, t.X_u[ix]])
        try:
            pca = marker_pca(X_all)
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"markerSpace": MarkerSpace(pca, X_all.var(axis=0), t.X_l, ix)}


class FitLinearMap(Node):
    type_name = "FitLinearMap"
    version = 2
    doc = ("Markers as a linear function of the standardised pose (a ridge per marker principal component): every "
           "(σ², λ) scored by a batched leave-one-out over the labelled pairs (each by the bounded MAP solve), the "
           "8 best settings' maps averaged, the variance calibrated on the left-out errors; outputs the fitted model "
           "without the blend (FitBlend adds it).")
    inputs = (
        Port("training", "TrainingData", required=True),
        Port("targets", "StandardizedTargets", required=True),
        Port("poseModel", "PoseModel", required=True),
        Port("markerSpace", "MarkerSpace", required=True),
        Port("channelWeighting", "token", _gen_default("channel_weighting"), choices=("range", "none"),
             doc="'range': weight channels by their unit-free relevance; 'none': all alike"),
        Port("noise", "double", -1.0, doc="σ² in meters² (negative: leave-one-out, with tau)"),
        Port("tau", "double", -1.0, doc="ridge penalty λ of the map (negative: leave-one-out, with noise)"),
        Port("modelPath", "asset", "", doc="model layer to write (.usda/.usdc); empty: keep the model in memory", suffixes=USD_SUFFIXES, output_file=True),
    )
    outputs = (Port("model", GENERATIVE_MODEL, doc="a fitted generative-family estimator (GenerativeEstimator)"),)

    def lookup(self, ctx, key, **literals):
        return reuse_model_layer(self, ctx, key, literals.get("modelPath") or "")

    def compute(self, ctx, training, targets, poseModel, markerSpace, channelWeighting, noise, tau, modelPath):
        from usdretarget.model.generative import GenerativeEstimator, assemble_generative, channel_weights, fit_map

        if (noise < 0) != (tau < 0):
            raise InputError(f"{self.prim_path}: noise and tau must be given together (or both negative)")
        pm, ms, tg = poseModel, markerSpace, targets
        fixed = {} if noise < 0 else {"noise": float(noise), "tau": float(tau)}
        try:
            rel, F, cw = channel_weights(tg.Yn_all, str(channelWeighting))
            with ctx.bar(None if fixed else tg.Yn_l.shape[0], "fitting") as bar:  # leave-one-out over the labels
                lmap, scores = fit_map(ms.X_l, tg.Yn_l, ms.pca, pm.prior, pm.lower, pm.upper, features=F,
                                       channel_weights=cw, progress=bar, **fixed)
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        gen = assemble_generative(standardizer=tg.standardizer, prior=pm.prior, lower=pm.lower, upper=pm.upper,
                                  pca=ms.pca, marker_var=ms.marker_var, relevance=rel, linear_map=lmap,
                                  loo_scores=scores, prior_shrinkage=pm.shrinkage, prior_weight=pm.weight,
                                  range_margin=pm.margin, channel_weighting=str(channelWeighting), blend=False,
                                  **fixed)
        r = GenerativeEstimator.from_model(
            gen, source_names=training.source_names, target_names=training.target_names,
            unlabeled_index_x=ms.index_x, unlabeled_index_y=tg.index_y, pose_prior_shrinkage=pm.shrinkage,
            pose_prior_weight=pm.weight, range_margin=pm.margin, channel_weighting=str(channelWeighting), blend=False,
            **fixed)
        markers = bool(training.source_names) and all(n.rsplit(".", 1)[-1] in ("x", "y", "z")
                                                       for n in training.source_names)
        ctx.report("training", f"{tg.Yn_l.shape[0]} labels + {ms.index_x.size} / {tg.index_y.size} unlabelled, "
                   f"generative: noise {lmap.noise:.3g} {'m²' if markers else '(curve value)²'}, tau {lmap.tau:.3g}")
        if modelPath:
            ctx.save_model(modelPath, r, input_hash=self.key, meters_per_unit=1.0)
            ctx.report("files", [modelPath])
        return {"model": r}


class FitBlend(Node):
    type_name = "FitBlend"
    version = 1
    doc = ("Stack a kernel ridge regressor from the markers with the generative poses, per channel by leave-one-out "
           "over the labelled pairs (skipped with fewer than 3); outputs the fitted model with its blend and writes "
           "the model layer.  enable=false: the linear map's model unchanged.")
    inputs = (
        Port("training", "TrainingData", required=True),
        Port("targets", "StandardizedTargets", required=True),
        Port("model", GENERATIVE_MODEL, required=True, doc="the fitted model without the blend (FitLinearMap)"),
        Port("enable", "bool", bool(_gen_default("blend")), doc="fit the blend (false: pass the model through)"),
        Port("hidden", "token", _gen_default("blend_hidden"), choices=("fill", "off"),
             doc="'fill': the regressor reads hidden markers from the generative reconstruction; 'off': frames "
                 "with a hidden marker keep the generative pose"),
        Port("modelPath", "asset", "", doc="model layer to write (.usda/.usdc); empty: keep the model in memory",
             suffixes=USD_SUFFIXES, output_file=True),
    )
    outputs = (Port("model", GENERATIVE_MODEL, doc="the fitted generative-family estimator (GenerativeEstimator)"),)

    def lookup(self, ctx, key, **literals):
        return reuse_model_layer(self, ctx, key, literals.get("modelPath") or "")

    def compute(self, ctx, training, targets, model, enable, hidden, modelPath):
        import copy

        from usdretarget.model.generative import GenerativeEstimator, channel_weights
        from usdretarget.model.generative.blend import BLEND_MIN_LABELS, fit_blend, generative_loo_poses

        model = check_model(model, "generative", self.prim_path)
        base = model.model_
        if getattr(base, "blend_", None) is not None:
            raise InputError(f"{self.prim_path}: the model already has a blend (connect FitLinearMap's model)")
        gen = copy.copy(base)  # the upstream model is left as it is
        gen.blend, gen.blend_hidden, gen.blend_ = bool(enable), str(hidden), None
        X_l, Yn_l = np.asarray(training.X_l, dtype=np.float64), targets.Yn_l
        few = bool(enable) and X_l.shape[0] < BLEND_MIN_LABELS
        if few:  # as GenerativeRetargeter.fit: the generative poses alone
            ctx.report("training", f"blend skipped: it needs at least {BLEND_MIN_LABELS} labelled pairs, "
                                   f"got {X_l.shape[0]}")
        elif enable:
            try:
                cw = channel_weights(targets.Yn_all, base.channel_weighting)[2]
                gen.blend_ = fit_blend(X_l, Yn_l, base.pca_, generative_loo_poses(base, X_l, Yn_l), base.lower_,
                                       base.upper_, channel_weights=cw, hidden=str(hidden))
            except ValueError as exc:
                raise InputError(f"{self.prim_path}: {exc}") from None
        params = {**model.get_params(), "blend": bool(enable), "blend_hidden": str(hidden)}
        r = GenerativeEstimator.from_model(gen, source_names=model.source_names_, target_names=model.target_names_,
                                           unlabeled_index_x=model.unlabeled_index_x_,
                                           unlabeled_index_y=model.unlabeled_index_y_, **params)
        if gen.blend_ is not None:
            a = gen.blend_.alpha
            ctx.report("training", f"blend: regressor weight {a.mean():.2f} mean, {a.max():.2f} max over "
                       f"{a.size} channels")
        if modelPath:
            ctx.save_model(modelPath, r, input_hash=self.key, meters_per_unit=1.0)
            ctx.report("files", [modelPath])
        return {"model": r}


class GenerativeSourceMap(Node):
    type_name = "GenerativeSourceMap"
    version = 3
    doc = ("Bounded MAP pose of every frame, averaged over the model's maps ('online': per frame, hidden markers as "
           "their last seen value; 'independent': frames alone; 'offline': whole shot with a temporal term), "
           "blended with the model's regressor when it has one (FitBlend), and the "
           "cleaned markers (the model's markers: observed ones denoised, occlusions filled) written beside the "
           "capture.")
    writes_output = True
    inputs = (
        model_input(GENERATIVE_MODEL),
        Port("markers", "MarkerSet|ParameterSource", required=True, doc="the shot's source: the (stabilised) MarkerSet, or a "
             "ParameterSource (ReadSourceParameters; no cleaned markers then)"),
        Port("transforms", "HeadTransforms", doc="head transforms to put the cleaned markers back in capture space"),
        Port("mode", "token", "online", choices=("online", "offline", "independent"),
             doc="'online' (causal), 'offline' (whole shot, smoothed) or 'independent'"),
        Port("temporalSigma", "double", -1.0, doc="offline smoothness, standardised target units per second "
                                                  "(negative: the model's temporal_sigma)"),
        Port("writeCleaned", "bool", True, doc="write the cleaned markers"),
        Port("cleanedPath", "token", "", doc="prim of the cleaned markers (default <markers>Cleaned)", generated_prim=True),
    )
    outputs = (
        Port("latents", "GenerativeLatents"),
        Port("cleaned", "MarkerSet", doc="cleaned markers, head-fixed, meters, all valid"),
    )

    def compute(self, ctx, model, markers, transforms, mode, temporalSigma, writeCleaned, cleanedPath):
        from usdretarget.model.generative import map_source

        model = check_model(model, "generative", self.prim_path)
        X, O = source_columns(model, markers, self.prim_path)
        sigma = float(model.temporal_sigma) if temporalSigma < 0 else float(temporalSigma)
        with ctx.bar(markers.n_frames, "mapping") as bar:  # frames solved (offline: then smoother iterations)
            try:
                if not O.any():
                    raise ValueError("nothing is observed in the shot")
                res = map_source(model.model_, X, O, times_s=markers.seconds, mode=str(mode), temporal_sigma=sigma,
                                 progress=bar)
                res = model.model_.blend_source(res, X, O)  # as GenerativeEstimator.map_source
            except ValueError as exc:
                raise InputError(f"{self.prim_path}: {exc}") from None
        lat = GenerativeLatents(res.Z, markers.times.copy(), markers.seconds.copy(), res.weights)
        return {"latents": lat, "cleaned": cleaned_markers(markers, model.source_names_, res.X)}

    write = SourceMap.write
    check = SourceMap.check


class GenerativeTargetMap(Node):
    type_name = "GenerativeTargetMap"
    version = 2
    doc = ("Character parameters from the standardised poses, with the calibrated posterior variance (mean over "
           "channels, standardised) and the std of each parameter (parameter units).")
    inputs = (model_input(GENERATIVE_MODEL), Port("latents", "GenerativeLatents", required=True))
    outputs = (
        Port("animation", "ParameterTrack", doc="values (T, P) in parameter units at the shot's time codes"),
        Port("variance", "FrameVariance", doc="(T,) posterior variance, standardised units (mean over channels)"),
        Port("stddev", "ParameterStd", doc="(T, P) posterior std, parameter units"),
    )

    def compute(self, ctx, model, latents):
        from usdretarget.usd.rigs import ParameterTrack

        model = check_model(model, "generative", self.prim_path)
        Y, var, std = model.map_target(latents.Z, return_var=True, return_std=True, observed=latents.weights)
        names = model.target_names_ or tuple(f"p{k}" for k in range(Y.shape[1]))
        return {"animation": ParameterTrack(names, Y, latents.times), "variance": var, "stddev": std}


class GenerativeCompletePose(Node):
    type_name = "GenerativeCompletePose"
    version = 2
    doc = ("Posing completion: the pose prior conditioned on the parameters the animator fixed, inside the seen "
           "range; at time code ``time``, written to the shot's posing layer when ``character`` is connected.")
    writes_output = True
    inputs = (
        model_input(GENERATIVE_MODEL),
        Port("knownNames", "token[]", (), doc="parameters the animator fixed"),
        Port("knownValues", "double[]", (), doc="their values (parameter units), same order"),
        Port("time", "double", None, doc="time code of the pose (default: the stage's start time code)"),
        Port("character", "CharacterSpec", doc="when connected: write the pose at ``time`` to the posing layer"),
    )
    outputs = (Port("pose", "ParameterTrack", doc="one row at ``time``: every parameter (known ones kept exactly)"),)

    check = CompletePose.check
    write = CompletePose.write

    def compute(self, ctx, model, knownNames, knownValues, time=None, character=None):
        from usdretarget.usd.rigs import ParameterTrack

        model = check_model(model, "generative", self.prim_path)
        values, known = known_pose(model, knownNames, knownValues, self.prim_path)
        y = model.complete_pose(values, known)
        t = CompletePose.pose_time(ctx, time)
        return {"pose": ParameterTrack(tuple(model.target_names_ or ()), y[None], [t])}


NODE_TYPES = (StandardizeTargets, FitPosePrior, MarkerPCA, FitLinearMap, FitBlend, GenerativeSourceMap,
              GenerativeTargetMap, GenerativeCompletePose)


def author_generative_graph(stage, path: str = "/GenerativeGraph", *, markers: str | None = None,
                            correspondences: str, character: str, extra_parameters=(), model_path: str = "",
                            mode: str = "online", source_animation: str | None = None, source_parameters=()):
    """Define ``path`` as a RetargetGraph running the generative family (``Retargeter()``'s default) from markers
    (or the curves of ``source_animation``, see ``graphs.author_source``) to the character's animation, one node
    per step (the model layer ``model_path`` is written by the Blend node); returns the graph prim."""
    from usdretarget.graph.usd_graph import author_graph, author_node
    from usdretarget_nodes.graphs import author_inputs, author_outputs

    graph = author_graph(stage, path)
    p = f"{path}/"
    src = author_inputs(stage, p, character=character, extra_parameters=extra_parameters,
                        correspondences=correspondences, markers=markers, source_animation=source_animation,
                        source_parameters=source_parameters)
    author_node(stage, p + "Standardize", StandardizeTargets, connect={"training": "Correspondences.training"})
    author_node(stage, p + "PosePrior", FitPosePrior, connect={"targets": "Standardize.targets"})
    author_node(stage, p + "MarkerPCA", MarkerPCA, connect={"training": "Correspondences.training"})
    author_node(stage, p + "Train", FitLinearMap,
                connect={"training": "Correspondences.training", "targets": "Standardize.targets",
                         "poseModel": "PosePrior.poseModel", "markerSpace": "MarkerPCA.markerSpace"})
    author_node(stage, p + "Blend", FitBlend,
                connect={"training": "Correspondences.training", "targets": "Standardize.targets",
                         "model": "Train.model"},
                values={"modelPath": model_path})
    author_outputs(stage, p, model="Blend.model", src=src, mode=mode, source_map=GenerativeSourceMap,
                   target_map=GenerativeTargetMap)
    return graph
