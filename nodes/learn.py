"""Training steps, one node each: normalise, unlabelled selection + LLE prior, alignment start, sGPLVM training.

Together they compute exactly what ``Retargeter.fit`` computes (same step functions, same child seeds of
``randomState``), so a graph and the Python API give the same model.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from usdretarget.errors import InputError
from usdretarget.graph import Node, Port
from usdretarget.model.train import MAX_ITER
from usdretarget_nodes.types import NormalizedData, Selection

log = logging.getLogger("usdretarget.nodes.learn")


def _seeds(random_state: int) -> list[int]:
    from usdretarget.model.retargeter import child_seeds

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
        from usdretarget.model.normalize import normalize

        t = training
        Xn, nx = normalize(np.vstack([t.X_l, t.X_u]), per_column=bool(perColumnX), names=t.source_names)
        Yn, ny = normalize(np.vstack([t.Y_l, t.Y_u]), per_column=bool(perColumnY), names=t.target_names)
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
        from usdretarget.model.lle import build_lle_prior, select_unlabeled

        d = normalized
        l = d.n_labeled
        seeds = _seeds(randomState)
        Xn_l, Yn_l = d.Xn_pool[:l], d.Yn_pool[:l]
        if d.Xn_pool.shape[0] > l:
            ix = select_unlabeled(d.Xn_pool[l:], n_samples=int(nUnlabeled), exclude=d.labeled_index_x,
                                  reference=Xn_l, random_state=seeds[0])
        else:
            ix = np.zeros(0, dtype=np.intp)
        if d.Yn_pool.shape[0] > l:
            iy = select_unlabeled(d.Yn_pool[l:], n_samples=int(nUnlabeled), exclude=d.labeled_index_y,
                                  reference=Yn_l, random_state=seeds[1])
        else:
            iy = np.zeros(0, dtype=np.intp)
        sel = Selection(np.vstack([Xn_l, d.Xn_pool[l:][ix]]), np.vstack([Yn_l, d.Yn_pool[l:][iy]]), l, ix, iy,
                        n_neighbors=int(nNeighbors), n_unlabeled=int(nUnlabeled), random_state=int(randomState))
        try:
            prior = build_lle_prior(sel.Xn_all, sel.Yn_all, l, n_neighbors=int(nNeighbors))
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
        from usdretarget.model.align import align_init

        try:
            Z0 = align_init(prior, int(latentDim), random_state=_seeds(randomState)[2])
        except ValueError as exc:
            raise InputError(f"{self.prim_path}: {exc}") from None
        return {"latents": Z0}


class TrainSGPLVM(Node):
    type_name = "TrainSGPLVM"
    version = 1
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
        Port("modelPath", "asset", "", doc="model layer to write (.usda/.usdc); empty: keep the model in memory", suffixes=(".usda", ".usdc", ".usd"), output_file=True),
    )
    outputs = (Port("model", "RetargetModel", doc="a fitted usdretarget.Retargeter"),)

    def lookup(self, ctx, key, **literals):
        path = literals.get("modelPath") or ""
        if not path or not Path(path).is_file():
            return None
        from usdretarget.usd.model_io import check_model_layer_file, load_retargeter, read_model_layer

        check_model_layer_file(path, force=getattr(ctx.output, "force", False))  # refuse before "retraining"
        try:
            _arrays, meta = read_model_layer(path)
        except InputError as exc:
            log.warning("%s: cannot reuse %s (%s); retraining", self.prim_path, path, exc)
            return None
        if meta.input_hash != key:
            log.info("%s: %s was trained on other inputs; retraining", self.prim_path, path)
            return None
        ctx.report("training", f"reused {path} (inputs unchanged)")
        return {"model": load_retargeter(path)}

    def compute(self, ctx, selection, prior, latents, normalizerX, normalizerY, maxIter, theta3Max, priorWeight,
                modelPath):
        import time

        from usdretarget.model.train import train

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
        r = assemble_retargeter(
            normalizerX, normalizerY, sel, prior, latents, model, latent_dim=latents.shape[1],
            n_neighbors=sel.n_neighbors, n_unlabeled=sel.n_unlabeled, max_iter=int(maxIter),
            theta3_max=float(theta3Max), random_state=sel.random_state, prior_weight=prior_weight,
        )
        ctx.report("training", f"{sel.n_labeled} labels + {sel.index_x.size} / {sel.index_y.size} unlabelled, "
                   f"{model.n_iter} iterations in {seconds:.1f} s")
        if modelPath:
            ctx.save_model(modelPath, r, input_hash=self.key, meters_per_unit=1.0,
                           source_names=r.normalizer_x_.names, target_names=r.normalizer_y_.names)
            ctx.report("files", [modelPath])
        return {"model": r}


class LoadModel(Node):
    type_name = "LoadModel"
    version = 1
    doc = "A trained model from a model layer (train once, map many shots)."
    reads_scene = True  # its key covers the model's content
    inputs = (Port("modelPath", "asset", required=True, doc="model layer written by TrainSGPLVM", suffixes=(".usda", ".usdc", ".usd")),)
    outputs = (Port("model", "RetargetModel", doc="a fitted usdretarget.Retargeter"),)

    def compute(self, ctx, modelPath):
        from usdretarget.usd.model_io import load_retargeter

        if not modelPath or not Path(modelPath).is_file():
            raise InputError(f"{self.prim_path}.inputs:modelPath: model layer {modelPath or '(empty)'} not found")
        r = load_retargeter(modelPath, meters_per_unit=1.0)  # the built-in nodes train on markers in meters
        ctx.report("training", f"model loaded from {modelPath}")
        return {"model": r}


def assemble_retargeter(nx, ny, selection, prior, Z0, model, *, latent_dim, n_neighbors, n_unlabeled, max_iter,
                        theta3_max, random_state, prior_weight=1.0):
    """A fitted ``Retargeter`` from the step results (the attributes ``Retargeter.fit`` would set)."""
    from usdretarget.model.retargeter import Retargeter

    def per_column(nz) -> bool:
        active = nz.scale[nz.active]
        return bool(active.size and not np.allclose(active, active[0]))

    r = Retargeter(config="sgplvm", latent_dim=latent_dim, n_neighbors=n_neighbors, per_column_x=per_column(nx),
                   per_column_y=per_column(ny), n_unlabeled=n_unlabeled, max_iter=max_iter, theta3_max=theta3_max,
                   random_state=random_state, prior_weight=prior_weight)
    state = {
        "normalizer_x_": nx, "normalizer_y_": ny, "unlabeled_index_x_": selection.index_x,
        "unlabeled_index_y_": selection.index_y, "prior_": prior, "Z0_": Z0, "model_": model,
        "n_features_in_": nx.n_features, "n_targets_": ny.n_features,
    }
    for k, v in state.items():
        setattr(r, k, v)
    r.family_ = "sgplvm"
    r.cv_results_ = None
    r.latent_dim_ = int(latent_dim)
    r.n_neighbors_ = int(n_neighbors)
    s = r._settings()
    r.settings_ = {k: v for k, v in s.items() if k != "random_state"}
    r._resolve_noise(s)
    return r


NODE_TYPES = (Normalize, BuildLLEPrior, AlignInit, TrainSGPLVM, LoadModel)
