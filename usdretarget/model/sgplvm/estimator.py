"""``SGPLVMEstimator``: the shared GPLVM family's public estimator (``Retargeter(config="sgplvm")`` / ``"paper"``).

fit:     normalize_pools → select_training_rows → build_lle_prior → align_init → train   (``fit_chain``);
         latent_dim / n_neighbors = "auto" choose them by K-fold cross-validation first (``auto_select``)
map:     source_frames → map_source → map_target (→ inverse normalisation)
Rows are frames/poses, columns parameters; markers flatten as X[t, 3m + c]; times are seconds.
"""

from __future__ import annotations

import logging

import numpy as np

from ..estimator import MappedSource, RetargetEstimator, check_finite_positive, names_of
from ..normalize import Normalizer
from ..validation import check_matrix, check_positive_int, check_random_state, check_same_rows
from .init import align_init
from .model import SharedGPLVM, latent_rows
from .normalize import normalize_pools
from .posing import complete_pose
from .prior import build_lle_prior, select_training_rows
from .source_map import map_source, resolve_noise, source_frames
from .target_map import map_target
from .train import MAX_ITER, train

__all__ = ["SGPLVMEstimator", "GPLVM_PARAMS", "fit_chain", "auto_select", "child_seeds", "AUTO_LATENT_DIMS",
           "AUTO_NEIGHBORS", "AUTO_FOLDS"]

log = logging.getLogger("usdretarget.model.sgplvm")

#: This family's own settings (the shared ones: mode, frame_rate, config, random_state).
GPLVM_PARAMS = ("latent_dim", "n_neighbors", "sigma_c", "sigma_t", "per_column_x", "per_column_y", "n_unlabeled",
                "max_iter", "theta3_max", "prior_weight")
AUTO_LATENT_DIMS = (2, 3, 4, 6, 8, 10, 12, 16, 20)  # [C] candidates of latent_dim="auto" (capped at l − 2)
AUTO_NEIGHBORS = (5, 8, 12)  # [C] candidates of n_neighbors="auto"
AUTO_FOLDS = 4


def child_seeds(random_state, n: int) -> list[int]:
    """``n`` integer seeds drawn from ``random_state`` (None / int / Generator): the seeds of fit's random steps
    (select_unlabeled X, select_unlabeled Y, align_init, cross-validation folds), in that order."""
    rng = check_random_state(random_state)
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


def fit_chain(X_l, Y_l, X_u, Y_u, *, latent_dim, n_neighbors, per_column_x, per_column_y, n_unlabeled, max_iter,
              theta3_max, seeds, prior_weight=1.0, source_names=None, target_names=None, labeled_index_x=None,
              labeled_index_y=None, callback=None) -> dict:
    """The fit chain on scene-unit arrays: normalize_pools → select_training_rows → build_lle_prior → align_init →
    train.  Returns the fitted attributes (normalizer_x_, normalizer_y_, unlabeled_index_x_ / _y_, prior_, Z0_,
    model_)."""
    l = X_l.shape[0]
    Xn_pool, Yn_pool, nx, ny = normalize_pools(X_l, Y_l, X_u, Y_u, per_column_x=per_column_x,
                                               per_column_y=per_column_y, source_names=source_names,
                                               target_names=target_names)
    Xn_all, Yn_all, ix, iy = select_training_rows(Xn_pool, Yn_pool, l, n_unlabeled=n_unlabeled,
                                                  labeled_index_x=labeled_index_x, labeled_index_y=labeled_index_y,
                                                  seeds=seeds[:2])
    prior = build_lle_prior(Xn_all, Yn_all, l, n_neighbors=n_neighbors)
    Z0 = align_init(prior, latent_dim, random_state=seeds[2])
    model = train(Xn_all, Yn_all, Z0, n_labeled=l, prior=prior, theta3_max=theta3_max, max_iter=max_iter,
                  callback=callback, prior_weight=prior_weight)
    return {"normalizer_x_": nx, "normalizer_y_": ny, "unlabeled_index_x_": ix, "unlabeled_index_y_": iy,
            "prior_": prior, "Z0_": Z0, "model_": model}


def _cv_score(s, X_l, Y_l, X_u, Y_u, lix, liy, seeds, folds, dz, k) -> float:
    """RMS over the folds of the held-out targets, mapped in independent mode by a model trained on the rest."""
    l = X_l.shape[0]
    errs = []
    for f in folds:
        rows = np.setdiff1d(np.arange(l), f)
        try:
            st = fit_chain(X_l[rows], Y_l[rows], X_u, Y_u, latent_dim=dz, n_neighbors=k,
                           per_column_x=s["per_column_x"], per_column_y=s["per_column_y"],
                           n_unlabeled=s["n_unlabeled"], max_iter=s["max_iter"], theta3_max=s["theta3_max"],
                           prior_weight=s["prior_weight"], seeds=seeds, labeled_index_x=lix, labeled_index_y=liy)
        except ValueError as exc:  # e.g. too few rows for k neighbours
            log.info("auto: latent_dim=%d n_neighbors=%d skipped (%s)", dz, k, exc)
            return np.inf
        nx, ny, model = st["normalizer_x_"], st["normalizer_y_"], st["model_"]
        sc, _ = resolve_noise(nx, model)
        r = map_source(model, nx.transform(X_l[f]), None, mode="independent", sigma_c=sc, sigma_t=None)
        errs.append(np.mean((ny.inverse_transform(map_target(model, r.Z)) - Y_l[f]) ** 2))
    return float(np.sqrt(np.mean(errs)))


def auto_select(s: dict, X_l, Y_l, X_u, Y_u, labeled_index_x, labeled_index_y, seeds):
    """K-fold CV on the labelled pairs (independent mode): latent_dim first, then n_neighbors.  The folds' models
    see the same unlabelled data as the final one, labelled frames (all of them, held out or not) excluded from
    its draw.  Returns (latent_dim, n_neighbors, results {"latent_dim": {dz: RMS}, "n_neighbors": {k: RMS}})."""
    l = X_l.shape[0]
    n_folds = min(AUTO_FOLDS, l)
    if n_folds < 2:
        raise ValueError("latent_dim/n_neighbors='auto' needs at least 2 labelled pairs")
    folds = np.array_split(np.random.default_rng(seeds[3]).permutation(l), n_folds)

    def score(dz, k):
        return _cv_score(s, X_l, Y_l, X_u, Y_u, labeled_index_x, labeled_index_y, seeds, folds, dz, k)

    results = {"latent_dim": {}, "n_neighbors": {}}
    k0 = 8 if s["n_neighbors"] == "auto" else int(s["n_neighbors"])
    dz_best = int(s["latent_dim"]) if s["latent_dim"] != "auto" else None
    if dz_best is None:
        for dz in [d for d in AUTO_LATENT_DIMS if d <= max(2, l - 2)] or [AUTO_LATENT_DIMS[0]]:
            results["latent_dim"][dz] = score(dz, k0)
        dz_best = min(results["latent_dim"], key=results["latent_dim"].get)
    k_best = k0
    if s["n_neighbors"] == "auto":
        for k in AUTO_NEIGHBORS:
            known = k == k0 and dz_best in results["latent_dim"]
            results["n_neighbors"][k] = results["latent_dim"][dz_best] if known else score(dz_best, k)
        k_best = min(results["n_neighbors"], key=results["n_neighbors"].get)
    scores = list(results["latent_dim"].values()) + list(results["n_neighbors"].values())
    if scores and not np.isfinite(min(scores)):
        raise ValueError("latent_dim/n_neighbors='auto': no candidate could be trained on the folds")
    log.info("auto: latent_dim=%d n_neighbors=%d (CV RMS %s)", dz_best, k_best, results)
    return dz_best, k_best, results


class SGPLVMEstimator(RetargetEstimator):
    """The shared GPLVM with an LLE prior (Bouaziz & Pauly 2014).

    latent_dim=8          latent dimension dz; "auto" chooses it by K-fold cross-validation on the labelled pairs
                          (independent-mode mapping, RMS of the held-out targets) from AUTO_LATENT_DIMS (capped
                          at l − 2).
    n_neighbors=8         LLE neighbours k in each space; "auto" chooses it from AUTO_NEIGHBORS the same way.
    sigma_c=None          marker noise std in scene units (scalar or (dx,)); None: the X-GP's own noise sqrt(1/θ3_X).
    sigma_t=None          temporal smoothness in scene units per second (scalar or (dx,)); None: 3 normalised units
                          per second; inf disables the temporal term.
    per_column_x=False    one shared scale for the source (keeps the marker geometry) [P].
    per_column_y=False    one shared scale for the target [P]; True divides each parameter by its std.
    n_unlabeled=100       unlabelled points drawn per space [P] (all when fewer are given).
    max_iter=200          training L-BFGS-B iterations (MAX_ITER).
    theta3_max=1e4        bound of each GP's noise precision, normalised units [C].
    prior_weight=1.0      weight λ of the LLE prior in the training energy (1 = the paper; "auto" = dx + dy).
    mode="online"         "online" causal filter, "offline" whole-shot smoother, "independent" frames alone.
    frame_rate=30.0       frames per second when ``times`` is not given.
    config="sgplvm"       the configuration it was made from ("sgplvm", "paper" or a dict; recorded).
    random_state=None     seed of the unlabelled draws, the alignment and the CV folds (``child_seeds``).
    The mapping options (mode, frame_rate, sigma_c, sigma_t) are read when mapping.

    Fitted attributes: model_ (SharedGPLVM), normalizer_x_, normalizer_y_, latent_dim_, n_neighbors_,
    unlabeled_index_x_ / _y_, prior_ (LLEPrior), Z0_, sigma_c_ / sigma_t_ (normalised, per active source column,
    from the settings at fit), cv_results_ ("auto"), n_features_in_, n_targets_, settings_, family_ = "sgplvm".
    """

    FAMILY = "sgplvm"
    PARAMS = GPLVM_PARAMS + ("mode", "frame_rate", "config", "random_state")

    def __init__(self, latent_dim=8, n_neighbors=8, sigma_c=None, sigma_t=None, per_column_x=False,
                 per_column_y=False, n_unlabeled=100, max_iter=MAX_ITER, theta3_max=1e4, prior_weight=1.0,
                 mode="online", frame_rate=30.0, config="sgplvm", random_state=None):
        self.latent_dim = latent_dim
        self.n_neighbors = n_neighbors
        self.sigma_c = sigma_c
        self.sigma_t = sigma_t
        self.per_column_x = per_column_x
        self.per_column_y = per_column_y
        self.n_unlabeled = n_unlabeled
        self.max_iter = max_iter
        self.theta3_max = theta3_max
        self.prior_weight = prior_weight
        self.mode = mode
        self.frame_rate = frame_rate
        self.config = config
        self.random_state = random_state

    def _settings(self) -> dict:
        s = self.get_params()
        self._check_settings(s)
        for name in ("latent_dim", "n_neighbors"):
            if s[name] != "auto":
                check_positive_int(s[name], name)
        check_positive_int(s["n_unlabeled"], "n_unlabeled")
        check_positive_int(s["max_iter"], "max_iter")
        check_finite_positive(s["theta3_max"], "theta3_max")
        return s

    @property
    def _names(self):
        return self.normalizer_x_.names, self.normalizer_y_.names

    # ---- fitting -----------------------------------------------------------------------------------------------
    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None, *, source_names=None, target_names=None,
            labeled_index_x=None, labeled_index_y=None, callback=None, progress=None):
        """Train on labelled pairs and unlabelled data of each space.

        X_l (l, dx), Y_l (l, dy)      labelled pairs, scene units, complete (NaN/inf -> ValueError).
        X_unlabeled (m0, dx) or None  candidate unlabelled source frames (e.g. the performance), in temporal order.
        Y_unlabeled (n0, dy) or None  candidate unlabelled target poses (existing character animation).
        source_names / target_names   optional column names (kept with the model).
        labeled_index_x / _y          optional row indices of X_unlabeled / Y_unlabeled that ARE the labelled
                                      frames: they and ± 2 neighbours are left out of the unlabelled draw.
        callback                      optional ``callback(iteration, energy)`` passed to ``train``.
        progress                      optional ``progress(done, total)``: training iterations of the model
                                      (total ``max_iter``; the last call is (total, total)), e.g. a
                                      ``usdretarget.progress.Progress`` bar.  It only observes.
        """
        s = self._settings()
        X_l = check_matrix(X_l, "X_l")
        Y_l = check_matrix(Y_l, "Y_l")
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        X_u = None if X_unlabeled is None else check_matrix(X_unlabeled, "X_unlabeled", n_cols=X_l.shape[1], min_rows=0)
        Y_u = None if Y_unlabeled is None else check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=Y_l.shape[1], min_rows=0)
        seeds = child_seeds(self.random_state, 4)
        latent_dim, n_neighbors, cv = s["latent_dim"], s["n_neighbors"], None
        if latent_dim == "auto" or n_neighbors == "auto":
            latent_dim, n_neighbors, cv = auto_select(s, X_l, Y_l, X_u, Y_u, labeled_index_x, labeled_index_y, seeds)
        state = fit_chain(
            X_l, Y_l, X_u, Y_u, latent_dim=latent_dim, n_neighbors=n_neighbors, per_column_x=s["per_column_x"],
            per_column_y=s["per_column_y"], n_unlabeled=s["n_unlabeled"], max_iter=s["max_iter"],
            theta3_max=s["theta3_max"], prior_weight=s["prior_weight"], seeds=seeds, source_names=source_names,
            target_names=target_names, labeled_index_x=labeled_index_x, labeled_index_y=labeled_index_y,
            callback=callback if progress is None else _with_progress(callback, progress, int(s["max_iter"])),
        )
        if progress is not None:
            progress(int(s["max_iter"]), int(s["max_iter"]))
        return self._set_state(state, latent_dim, n_neighbors, cv)

    def _set_state(self, state: dict, latent_dim, n_neighbors, cv_results=None):
        for k, v in state.items():
            setattr(self, k, v)
        self.n_features_in_ = self.normalizer_x_.n_features
        self.n_targets_ = self.normalizer_y_.n_features
        self.latent_dim_, self.n_neighbors_, self.cv_results_ = int(latent_dim), int(n_neighbors), cv_results
        s = self._settings()
        self.settings_ = {k: v for k, v in s.items() if k != "random_state"}
        self.settings_.update(family="sgplvm", config_name=_config_name(self.config), latent_dim=self.latent_dim_,
                              n_neighbors=self.n_neighbors_)
        self.sigma_c_, self.sigma_t_ = resolve_noise(self.normalizer_x_, self.model_, s["sigma_c"], s["sigma_t"])
        return self

    @classmethod
    def from_steps(cls, normalizer_x, normalizer_y, prior, Z0, model, *, unlabeled_index_x, unlabeled_index_y,
                   **params) -> "SGPLVMEstimator":
        """A fitted estimator from the results of the fit steps (e.g. one graph node each); ``params`` are
        constructor keywords (latent_dim must be Z0's width).  per_column_x / _y are read off the normalisers."""
        def per_column(nz) -> bool:
            active = nz.scale[nz.active]
            return bool(active.size and not np.allclose(active, active[0]))

        params = {"per_column_x": per_column(normalizer_x), "per_column_y": per_column(normalizer_y), **params}
        r = cls(latent_dim=int(np.shape(Z0)[1]), **params)
        state = {"normalizer_x_": normalizer_x, "normalizer_y_": normalizer_y, "prior_": prior, "Z0_": Z0,
                 "model_": model, "unlabeled_index_x_": unlabeled_index_x, "unlabeled_index_y_": unlabeled_index_y}
        return r._set_state(state, r.latent_dim, r.n_neighbors)

    # ---- mapping -----------------------------------------------------------------------------------------------
    def mapping_noise(self):
        """(sigma_c, sigma_t) normalised per active source column from the current settings (``resolve_noise``)."""
        s = self._settings()
        return resolve_noise(self.normalizer_x_, self.model_, s["sigma_c"], s["sigma_t"])

    def map_source(self, X, observed=None, times=None, *, progress=None) -> MappedSource:
        """Latents and cleaned markers.  X (T, dx) scene units, frames in temporal order; observed (T, dx) bool or
        None (= ~isnan(X)); times (T,) seconds or None; progress: optional ``progress(done, total)`` (see
        ``sgplvm.map_source``).  Returns a MappedSource (Z (T, dz), X_clean (T, dx) scene units, missing
        coordinates filled, constant columns as their constant; weights = the observed mask)."""
        self._check_fitted()
        s = self._settings()  # mapping options are read at call time (they do not change the trained model)
        sigma_c, sigma_t = self.mapping_noise()
        nx = self.normalizer_x_
        Xn, Oa = source_frames(nx, X, observed)
        times = self._check_times(times, Xn.shape[0], None)
        r = map_source(self.model_, Xn, Oa, times_s=times, mode=s["mode"], sigma_c=sigma_c, sigma_t=sigma_t,
                       frame_rate=s["frame_rate"], progress=progress)
        weights = np.zeros((Xn.shape[0], nx.n_features))
        weights[:, nx.active] = Oa
        return MappedSource(Z=r.Z, X_clean=nx.inverse_transform(r.X), weights=weights, var=r.var)

    def map_target(self, Z, return_var: bool = False, return_std: bool = False, *, observed=None):
        """Target parameters at latents Z (T, dz) or a MappedSource: Y (T, dy) parameter units.  return_var adds
        the normalised predictive variance (T,); return_std the per-parameter standard deviation (T, dy) in
        parameter units (0 on constant columns).  The variance depends on Z only (``observed`` is ignored)."""
        self._check_fitted()
        if isinstance(Z, MappedSource):
            Z = Z.Z
        Yn, var = map_target(self.model_, Z, return_var=True)
        ny = self.normalizer_y_
        out = [ny.inverse_transform(Yn)]
        if return_var:
            out.append(var)
        if return_std:
            std_n = np.broadcast_to(np.sqrt(var)[..., None], np.shape(var) + (ny.n_active,))
            out.append(ny.inverse_transform_std(std_n))
        return out[0] if len(out) == 1 else tuple(out)

    def complete_pose(self, values, known, *, logvar_weight: float = 1.0):
        """Posing completion: values (dy,) scene units (read only where known), known (dy,) bool -> y_full (dy,)
        with the known values kept exactly."""
        self._check_fitted()
        values, known, v = self._pose_inputs(values, known)
        ny = self.normalizer_y_
        pc = complete_pose(self.model_, ny.transform(v), known[ny.active], logvar_weight=logvar_weight)
        y = ny.inverse_transform(pc.y)
        y[known] = values[known]
        return y

    # ---- persistence -------------------------------------------------------------------------------------------
    def to_arrays(self) -> dict:
        """The fitted state as a flat dict of numpy arrays / float / int / str (JSON and USD friendly)."""
        self._check_fitted()
        m = self.model_
        d = self._header()
        d.update({
            "latent_dim": int(self.latent_dim_), "n_neighbors": int(self.n_neighbors_),
            "sigma_c": np.asarray(self.sigma_c_, dtype=np.float64), "sigma_t": np.asarray(self.sigma_t_, dtype=np.float64),
            "model.Z": m.Z, "model.X": m.X, "model.Y": m.Y, "model.theta_x": m.theta_x, "model.theta_y": m.theta_y,
            "model.n_labeled": int(m.n_labeled), "model.n_x": int(m.n_x), "model.n_y": int(m.n_y),
            "model.energy": float(m.energy), "model.n_iter": int(m.n_iter),
            "unlabeled_index_x": np.asarray(self.unlabeled_index_x_, dtype=np.int64),
            "unlabeled_index_y": np.asarray(self.unlabeled_index_y_, dtype=np.int64),
        })
        for tag, nz in (("x", self.normalizer_x_), ("y", self.normalizer_y_)):
            d[f"norm_{tag}.mean"], d[f"norm_{tag}.scale"], d[f"norm_{tag}.constant"] = nz.mean, nz.scale, nz.constant
            if nz.names is not None:
                d[f"norm_{tag}.names"] = np.array(nz.names, dtype=str)
        return d

    @classmethod
    def _from_arrays(cls, d: dict, params: dict) -> "SGPLVMEstimator":
        r = cls(**params)
        norms = {}
        for tag in ("x", "y"):
            norms[tag] = Normalizer(mean=np.asarray(d[f"norm_{tag}.mean"], dtype=np.float64),
                                    scale=np.asarray(d[f"norm_{tag}.scale"], dtype=np.float64),
                                    constant=np.asarray(d[f"norm_{tag}.constant"], dtype=bool), names=names_of(d, tag))
        l, m, n = (int(np.asarray(d[f"model.{k}"])) for k in ("n_labeled", "n_x", "n_y"))
        x_rows, y_rows = latent_rows(l, m, n)
        model = SharedGPLVM(
            Z=np.asarray(d["model.Z"]), n_labeled=l, n_x=m, n_y=n, x_rows=x_rows, y_rows=y_rows,
            X=np.asarray(d["model.X"]), Y=np.asarray(d["model.Y"]), theta_x=np.asarray(d["model.theta_x"]),
            theta_y=np.asarray(d["model.theta_y"]), energy=float(np.asarray(d["model.energy"])),
            n_iter=int(np.asarray(d["model.n_iter"])),
        )
        state = {"normalizer_x_": norms["x"], "normalizer_y_": norms["y"], "model_": model, "prior_": None,
                 "Z0_": None, "unlabeled_index_x_": np.asarray(d["unlabeled_index_x"], dtype=np.intp),
                 "unlabeled_index_y_": np.asarray(d["unlabeled_index_y"], dtype=np.intp)}
        r._set_state(state, int(np.asarray(d["latent_dim"])), int(np.asarray(d["n_neighbors"])))
        r.sigma_c_ = np.asarray(d["sigma_c"], dtype=np.float64)  # as saved (the settings at fit)
        r.sigma_t_ = np.asarray(d["sigma_t"], dtype=np.float64)
        return r


def _config_name(config) -> str:
    if isinstance(config, dict):
        return str(config.get("base", "sgplvm"))
    return "sgplvm" if config is None else str(config)


def _with_progress(callback, progress, total: int):
    """A training ``callback(iteration, energy)`` that also reports ``progress(min(iteration, total), total)`` and
    returns what ``callback`` (or None) returns."""
    def both(iteration, energy):
        progress(min(int(iteration), total), total)
        return None if callback is None else callback(iteration, energy)

    return both
