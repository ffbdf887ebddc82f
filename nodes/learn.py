"""Training steps, one node each: normalise, unlabelled selection + LLE prior, alignment start, sGPLVM training.

Together they compute exactly what ``Retargeter.fit`` computes (same step functions, same child seeds of
``randomState``), so a graph and the Python API give the same model.
"""

from __future__ import annotations

import logging
from pathlib import Path

from usdretarget.errors import InputError
from usdretarget.graph import Node, Port
from usdretarget.usd.safe_files import USD_SUFFIXES
from usdretarget.model.sgplvm import MAX_ITER
from usdretarget_nodes.types import ANY_MODEL, SGPLVM_MODEL, NormalizedData, Selection, reuse_model_layer

log = logging.getLogger("usdretarget.nodes.learn")


def _seeds(random_state: int) -> list[int]:
    from usdretarget.model.sgplvm import child_seeds

    return child_seeds(int(random_state), 4)


class Normalize(Node):
    type_name = "Normalize"
    version = 1
    doc = "Centre and scale each space over [labelled; unlabelled candidates] (constant columns set aside)."
    inputs = (
        Port("training", "TrainingData", required=True),
        Port("perColumnX", "bool", False, doc="divide each marker coordinate by its std (default one shared scale)"),
        Port("perColumnY", "bool", False, doc="divide each parameter by its std (use it when the rig mixes units, "
                                             "e.g. degrees next to 0..1 weights)"),
    )
    outputs = (
        Port("normalized", "NormalizedData"),
        Port("normalizerX", "Normalizer"),
        Port("normalizerY", "Normalizer"),
    )

    def compute(self, ctx, training, perColumnX, perColumnY):
        from usdretarget.model.sgplvm import normalize_pools

        t = training
        Xn, Yn, nx, ny = normalize_pools(t.X_l, t.Y_l, t.X_u, t.Y_u, per_column_x=bool(perColumnX),
                                         per_column_y=bool(perColumnY), source_names=t.source_names,
                                         target_names=t.target_names)
        data = NormalizedData(Xn, Yn, t.X_l.shape[0], t.labeled_index_x, t.labeled_index_y)
        return {"normalized": data, "normalizerX": nx, "normalizerY": ny}


class BuildLLEPrior(Node):
    type_name = "BuildLLEPrior"
    version = 1
    doc = "Choose the unlabelled rows of each space and build the sparse LLE prior over the shared latents."
    inputs = (
        Port("normalized", "NormalizedData", required=True),
        Port("nNeighbors", "int", 8, doc="LLE neighbours k in each space [paper: 8]"),
        Port("nUnlabeled", "int", 100, doc="unlabelled points drawn per space [paper: 100]"),
        Port("randomState", "int", 0, doc="seed (same child seeds as Retargeter(random_state=...))"),
    )
    outputs = (Port("prior", "LLEPrior"), Port("selection", "Selection"))

    def compute(self, ctx, normalized, nNeighbors, nUnlabeled, randomState):
        from usdretarget.model.sgplvm import build_lle_prior, select_training_rows

        d, l = normalized, normalized.n_labeled
        Xn_all, Yn_all, ix, iy = select_training_rows(d.Xn_pool, d.Yn_pool, l, n_unlabeled=int(nUnlabeled),
                                                      labeled_index_x=d.labeled_index_x,
                                                      labeled_index_y=d.labeled_index_y, seeds=_seeds(randomState))
        sel = Selection(Xn_all, Yn_all, l, ix, iy, n_neighbors=int(nNeighbors), n_unlabeled=int(nUnlabeled),
                        random_state=int(randomState))
        try:
            prior = build_lle_prior(Xn_all, Yn_all, l, n_neighbors=int(nNeighbors))
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"prior": prior, "selection": sel}


class AlignInit(Node):
    type_name = "AlignInit"
    version = 1
    doc = "Initial latents by semi-supervised manifold alignment (smallest eigenvectors of the alignment matrix)."
    inputs = (
        Port("prior", "LLEPrior", required=True),
        Port("latentDim", "int", 8, doc="latent dimension dz [paper: 8]"),
        Port("randomState", "int", 0, doc="seed (same child seeds as Retargeter(random_state=...))"),
    )
    outputs = (Port("latents", "Latents", doc="Z0 (N, dz)"),)

    def compute(self, ctx, prior, latentDim, randomState):
        from usdretarget.model.sgplvm import align_init

        try:
            Z0 = align_init(prior, int(latentDim), random_state=_seeds(randomState)[2])
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"latents": Z0}


class TrainSGPLVM(Node):
    type_name = "TrainSGPLVM"
    version = 2  # two defaults changed after version 1
    doc = ("Train the shared GPLVM and write the model layer; skipped when the model layer's stored input hash "
           "equals this node's cache key (inputs unchanged).")
    inputs = (
        Port("selection", "Selection", required=True),
        Port("prior", "LLEPrior", required=True),
        Port("latents", "Latents", required=True),
        Port("normalizerX", "Normalizer", required=True),
        Port("normalizerY", "Normalizer", required=True),
        Port("maxIter", "int", MAX_ITER, doc="L-BFGS-B iterations (default: the model's, as Retargeter)"),
        Port("theta3Max", "double", 1e4, doc="bound of each GP's noise precision (normalised units)"),
        Port("priorWeight", "double", 1.0, doc="weight of the LLE prior in the energy (1 = the paper; 0 = 'auto', "
                                               "dx + dy)"),
        Port("modelPath", "asset", "", doc="model layer to write (.usda/.usdc); empty: keep the model in memory", suffixes=USD_SUFFIXES, output_file=True),
    )
    outputs = (Port("model", SGPLVM_MODEL, doc="a fitted shared-GPLVM estimator (SGPLVMEstimator)"),)

    def lookup(self, ctx, key, **literals):
        return reuse_model_layer(self, ctx, key, literals.get("modelPath") or "")

    def compute(self, ctx, selection, prior, latents, normalizerX, normalizerY, maxIter, theta3Max, priorWeight,
                modelPath):
        import time

        from usdretarget.model.sgplvm import SGPLVMEstimator, train

        sel = selection
        if priorWeight < 0:
            raise InputError(f"{self.prim_path}.inputs:priorWeight: must be > 0 (or 0 for 'auto'), got {priorWeight:g}")
        prior_weight = "auto" if priorWeight == 0 else float(priorWeight)
        bar = ctx.bar(int(maxIter), "training")
        energy = []

        def callback(iteration, e):
            energy.append(e)
            bar.update(1, postfix=f"E={e:.4g}")
            return False

        start = time.perf_counter()
        try:
            with bar:
                model = train(sel.Xn_all, sel.Yn_all, latents, n_labeled=sel.n_labeled, prior=prior,
                              theta3_max=float(theta3Max), max_iter=int(maxIter), callback=callback,
                              prior_weight=prior_weight)
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        seconds = time.perf_counter() - start
        r = SGPLVMEstimator.from_steps(
            normalizerX, normalizerY, prior, latents, model, unlabeled_index_x=sel.index_x,
            unlabeled_index_y=sel.index_y, n_neighbors=sel.n_neighbors, n_unlabeled=sel.n_unlabeled,
            max_iter=int(maxIter), theta3_max=float(theta3Max), random_state=sel.random_state,
            prior_weight=prior_weight,
        )
        ctx.report("training", f"{sel.n_labeled} labels + {sel.index_x.size} / {sel.index_y.size} unlabelled, "
                   f"{model.n_iter} iterations in {seconds:.1f} s")
        if modelPath:
            ctx.save_model(modelPath, r, input_hash=self.key, meters_per_unit=1.0,
                           source_names=r.source_names_, target_names=r.target_names_)
            ctx.report("files", [modelPath])
        return {"model": r}


class LoadModel(Node):
    type_name = "LoadModel"
    version = 1
    doc = "A trained model from a model layer (train once, map many shots)."
    reads_scene = True  # its key covers the model's content
    inputs = (Port("modelPath", "asset", required=True, doc="model layer written by TrainSGPLVM or FitLinearMap",
                   suffixes=USD_SUFFIXES),)
    outputs = (Port("model", ANY_MODEL, doc="a fitted estimator of either family (checked by the mapping nodes)"),)

    def compute(self, ctx, modelPath):
        from usdretarget.usd.model_io import load_retargeter

        if not modelPath or not Path(modelPath).is_file():
            raise InputError(f"{self.prim_path}.inputs:modelPath: model layer {modelPath or '(empty)'} not found")
        r = load_retargeter(modelPath, meters_per_unit=1.0)  # the built-in nodes train on markers in meters
        ctx.report("training", f"model loaded from {modelPath}")
        return {"model": r}


NODE_TYPES = (Normalize, BuildLLEPrior, AlignInit, TrainSGPLVM, LoadModel)
