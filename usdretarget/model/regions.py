"""Region models: the face split into regions (upper / lower by default), one model per region, blended back.

The paper's discussion: with few labels an example-based model can learn a wrong correlation between parts of the
face (mouth open with eyebrows up); one remedy is to split the face and learn the retargeting per part.

    est = RegionRetargeter()                              # upper / lower by marker height, Retargeter() per region
    est = RegionRetargeter(markers="motion")              # marker regions from the markers' motion (spectral)
    est = RegionRetargeter(markers=[[0, 1, 2], [3, 4]], params=[["browInnerUp"], ["jawOpen", 1]])
    est = RegionRetargeter(config="sgplvm", latent_dim=6) # any family and its settings, as for Retargeter(...)
    est.fit(X_l, Y_l, X_unlabeled, Y_unlabeled)
    Y, std = est.predict(X, observed=None, times=None, return_std=True)

Regions.  A region is a set of markers (marker m is source columns [marker_dim·m, marker_dim·(m+1))) and a set of
target parameters.  Marker regions: "height" sorts the markers by their mean coordinate on ``up_axis`` over every
source frame given to fit and cuts them into ``n_regions`` bands of equal count, top first, each band widened by
``overlap`` · M markers into its neighbours; "motion" clusters the markers by the correlation of their motion over
those frames (spectral embedding + seeded k-means; the same widening, by embedding distance); or explicit groups of
marker indices.  Parameter regions: "correlation" gives each parameter to the region whose own (not shared) markers
its labelled values correlate with most (mean over the region's markers of the largest squared correlation with one
of the marker's coordinates), and also to every region scoring at least ``share`` of that; parameters constant on
the labelled pairs go to every region; or explicit groups of parameter indices / target names (every parameter in
at least one group).

Blend.  A parameter of one region is that region's prediction.  A parameter of several regions is their
precision-weighted mean (weights 1/σ²_r per frame, σ_r each region's predictive std), with the std of that mixture:
sqrt(Σ w_r (σ_r² + (μ_r − μ)²) / Σ w_r).  Rows are frames, columns parameters, times are seconds.

Measured (benchmarks/regions.py, the accuracy protocol): at 10 labels the default split is ~5% lower RMS than one
whole-face Retargeter() (~16% without the eye channels); at 20 and 40 labels and under occlusion it is not better
on all channels.  Optional, not the default.
"""

from __future__ import annotations

import json
from numbers import Integral, Real
from pathlib import Path

import numpy as np

from .estimator import FORMAT_VERSION, jsonable, load_npz, save_npz
from .retargeter import Retargeter, resolve_config
from .validation import check_frames, check_matrix, check_same_rows

__all__ = ["RegionRetargeter", "MARKER_MODES", "PARAM_MODES", "height_regions", "motion_regions",
           "correlation_params"]

#: Automatic marker regions.
MARKER_MODES = ("height", "motion")
#: Automatic parameter regions.
PARAM_MODES = ("correlation",)
_OWN = ("markers", "params", "n_regions", "overlap", "share", "up_axis", "marker_dim", "config", "random_state")
_TINY = 1e-24  # variance floor of the blend weights (constant channels have std 0)


# ----------------------------------------------------------------------------------------------- region finding
def _widen(order_rank: np.ndarray, labels: np.ndarray, n_regions: int, extra: int) -> list[np.ndarray]:
    """Each region plus the ``extra`` markers outside it with the smallest rank (rank (n_regions, M): distance of
    each marker to each region; smaller is nearer)."""
    out = []
    for r in range(n_regions):
        own = np.flatnonzero(labels == r)
        others = np.flatnonzero(labels != r)
        near = others[np.argsort(order_rank[r, others], kind="stable")[:extra]]
        out.append(np.sort(np.concatenate([own, near])))
    return out


def height_regions(P: np.ndarray, n_regions: int = 2, overlap: float = 0.15, up_axis: int = 1):
    """Marker regions by height: P (M, marker_dim) mean marker positions -> (groups, own): groups a list of
    n_regions sorted marker-index arrays, top band first, each widened by round(overlap·M) markers into its
    neighbours; own (M,) the band each marker belongs to without the widening."""
    M = P.shape[0]
    h = P[:, up_axis]
    order = np.argsort(-h, kind="stable")  # top first
    labels = np.empty(M, dtype=np.intp)
    for r, chunk in enumerate(np.array_split(order, n_regions)):
        labels[chunk] = r
    centre = np.array([np.median(h[labels == r]) for r in range(n_regions)])
    dist = np.abs(h[None, :] - centre[:, None])
    return _widen(dist, labels, n_regions, int(round(overlap * M))), labels


def motion_regions(X: np.ndarray, n_regions: int = 2, overlap: float = 0.15, marker_dim: int = 3, seed: int = 0):
    """Marker regions by motion: X (T, marker_dim·M) source frames -> (groups, own) as :func:`height_regions`.
    Affinity between markers: the largest |correlation| between a coordinate of one and a coordinate of the other
    over the frames; spectral embedding (the n_regions leading eigenvectors of the normalised affinity) and k-means
    seeded by ``seed``; the widening takes the markers nearest each cluster centre in the embedding."""
    from scipy.cluster.vq import kmeans2

    T, dx = X.shape
    M = dx // marker_dim
    Xc = X - X.mean(axis=0)
    sd = np.sqrt(np.mean(Xc**2, axis=0))
    Zs = Xc / np.where(sd > 1e-12, sd, 1.0)
    C = np.abs(Zs.T @ Zs) / max(T, 1)
    A = C.reshape(M, marker_dim, M, marker_dim).max(axis=(1, 3))
    d = A.sum(axis=1)
    L = A / np.sqrt(np.outer(d, d))
    _, vec = np.linalg.eigh(L)
    E = vec[:, ::-1][:, :n_regions]
    E = E / np.maximum(np.linalg.norm(E, axis=1, keepdims=True), 1e-12)
    centres, labels = kmeans2(E, n_regions, minit="++", seed=np.random.default_rng(seed))
    # empty clusters (possible with k-means): fall back to the embedding's leading split
    counts = np.bincount(labels, minlength=n_regions)
    if np.any(counts == 0):
        order = np.argsort(E[:, 1] if n_regions > 1 else E[:, 0], kind="stable")
        labels = np.empty(M, dtype=np.intp)
        for r, chunk in enumerate(np.array_split(order, n_regions)):
            labels[chunk] = r
        centres = np.stack([E[labels == r].mean(axis=0) for r in range(n_regions)])
    dist = np.linalg.norm(E[None, :, :] - centres[:, None, :], axis=2)
    return _widen(dist, np.asarray(labels, dtype=np.intp), n_regions, int(round(overlap * M))), labels


def correlation_params(X_l: np.ndarray, Y_l: np.ndarray, own_markers, marker_dim: int = 3, share: float = 0.7):
    """Parameter regions from the labelled pairs X_l (l, dx), Y_l (l, dy): own_markers a list of marker-index arrays
    (each region's markers without the shared ones) -> (groups, scores): groups a list of sorted parameter-index
    arrays, scores (n_regions, dy) the mean over a region's markers of the largest squared correlation between the
    parameter and one of the marker's coordinates.  Each parameter goes to its best region and every region scoring
    ≥ share · best; a parameter constant on the labels goes to every region."""
    Xc, Yc = X_l - X_l.mean(axis=0), Y_l - Y_l.mean(axis=0)
    sx, sy = np.sqrt(np.sum(Xc**2, axis=0)), np.sqrt(np.sum(Yc**2, axis=0))
    R = (Xc.T @ Yc) / np.outer(np.where(sx > 1e-12, sx, np.inf), np.where(sy > 1e-12, sy, np.inf))
    M = X_l.shape[1] // marker_dim
    per_marker = (R**2).reshape(M, marker_dim, -1).max(axis=1)  # (M, dy)
    scores = np.stack([per_marker[np.asarray(m, dtype=np.intp)].mean(axis=0) for m in own_markers])
    best = scores.max(axis=0)
    member = (scores >= share * best[None, :]) | (sy <= 1e-12)[None, :]
    return [np.flatnonzero(row) for row in member], scores


# ----------------------------------------------------------------------------------------------- estimator
class RegionRetargeter:
    """The face split into regions, one ``Retargeter(config, **settings)`` per region, blended back (module doc).

    markers="height"   "height", "motion" or a list of marker-index lists (one per region).
    params="correlation"  "correlation" or a list of lists of parameter indices / target names (one per region).
    n_regions=2        regions of "height" / "motion" (explicit groups give their own count).
    overlap=0.15       "height" / "motion": markers shared with the neighbouring regions, fraction of all markers.
    share=0.7          "correlation": a parameter also belongs to a region scoring ≥ share · its best score.
    up_axis=1          "height": the axis of a marker's coordinates that points up (0 x, 1 y, 2 z).
    marker_dim=3       source columns per marker.
    config=None, **settings   the per-region model, exactly as ``Retargeter(config=config, **settings)``.
    random_state=0     passed to every region's model and to the "motion" k-means: fixed -> deterministic.

    Fitted attributes: regions_ (list of dicts: "markers" (k,) marker indices, "columns" source columns, "params"
    parameter indices, "model" the fitted estimator), param_scores_ ((n_regions, dy) with params="correlation",
    else None), n_features_in_, n_targets_, source_names_, target_names_.
    """

    FAMILY = "regions"

    def __init__(self, config=None, *, markers="height", params="correlation", n_regions=2, overlap=0.15,
                 share=0.7, up_axis=1, marker_dim=3, random_state=0, **settings):
        resolve_config(config, **settings)  # unknown or foreign settings fail here, as for Retargeter(...)
        self.config = config
        self.markers = markers
        self.params = params
        self.n_regions = n_regions
        self.overlap = overlap
        self.share = share
        self.up_axis = up_axis
        self.marker_dim = marker_dim
        self.random_state = random_state
        self.settings = dict(settings)

    # ---- parameters --------------------------------------------------------------------------------------------
    def get_params(self, deep: bool = True) -> dict:
        """The constructor's arguments (the per-region settings flattened in)."""
        return {**{k: getattr(self, k) for k in _OWN}, **self.settings}

    def set_params(self, **params):
        own = {k: v for k, v in params.items() if k in _OWN}
        rest = {k: v for k, v in params.items() if k not in _OWN}
        resolve_config(own.get("config", self.config), **{**self.settings, **rest})
        for k, v in own.items():
            setattr(self, k, v)
        self.settings.update(rest)
        return self

    def __repr__(self):
        return f"RegionRetargeter({', '.join(f'{k}={v!r}' for k, v in self.get_params().items())})"

    def _check_settings(self):
        for name in ("n_regions", "marker_dim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Integral) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name, hi in (("overlap", 1.0), ("share", 1.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Real) or not 0.0 <= v <= hi:
                raise ValueError(f"{name} must be a number in [0, {hi:g}], got {v!r}")
        if isinstance(self.up_axis, bool) or not isinstance(self.up_axis, Integral) or \
                not 0 <= self.up_axis < self.marker_dim:
            raise ValueError(f"up_axis must be an integer in [0, {self.marker_dim}), got {self.up_axis!r}")
        if isinstance(self.markers, str) and self.markers not in MARKER_MODES:
            raise ValueError(f"markers must be one of {MARKER_MODES} or a list of marker-index lists, "
                             f"got {self.markers!r}")
        if isinstance(self.params, str) and self.params not in PARAM_MODES:
            raise ValueError(f"params must be one of {PARAM_MODES} or a list of parameter lists, got {self.params!r}")

    def _model(self):
        return Retargeter(config=self.config, random_state=self.random_state, **self.settings)

    # ---- regions -----------------------------------------------------------------------------------------------
    def _marker_groups(self, X_all: np.ndarray, M: int):
        """(groups, own): each region's markers, and each region's markers not shared with another region."""
        if isinstance(self.markers, str):
            if self.n_regions > M:
                raise ValueError(f"n_regions={self.n_regions} is more than the {M} marker(s)")
            if self.markers == "height":
                P = X_all.mean(axis=0).reshape(M, self.marker_dim)
                groups, labels = height_regions(P, self.n_regions, self.overlap, self.up_axis)
            else:
                seed = 0 if self.random_state is None else self.random_state
                groups, labels = motion_regions(X_all, self.n_regions, self.overlap, self.marker_dim, seed)
            own = [np.flatnonzero(labels == r) for r in range(len(groups))]
            return groups, own
        groups = _index_groups(self.markers, "markers", M, None, "marker")
        count = np.bincount(np.concatenate(groups), minlength=M)
        own = [g[count[g] == 1] for g in groups]
        own = [o if o.size else g for o, g in zip(own, groups)]
        return groups, own

    def _param_groups(self, X_l, Y_l, own, n_regions, target_names):
        dy = Y_l.shape[1]
        if isinstance(self.params, str):
            return correlation_params(X_l, Y_l, own, self.marker_dim, float(self.share))
        groups = _index_groups(self.params, "params", dy, target_names, "parameter")
        if len(groups) != n_regions:
            raise ValueError(f"params has {len(groups)} group(s) but there are {n_regions} marker region(s)")
        covered = np.zeros(dy, dtype=bool)
        for g in groups:
            covered[g] = True
        if not covered.all():
            j = int(np.argmin(covered))
            name = f" ({target_names[j]!r})" if target_names is not None else ""
            raise ValueError(f"params: parameter {j}{name} is in no group; every parameter needs a region")
        return groups, None

    # ---- fitting -----------------------------------------------------------------------------------------------
    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None, *, source_names=None, target_names=None):
        """Find the regions and train one model per region on labelled pairs X_l (l, dx), Y_l (l, dy) (scene units,
        complete) and the unlabelled source frames X_unlabeled (m, dx) / target poses Y_unlabeled (n, dy), each
        restricted to the region's markers and parameters.  Returns self."""
        self._check_settings()
        X_l = check_matrix(X_l, "X_l")
        Y_l = check_matrix(Y_l, "Y_l")
        check_same_rows(X_l, Y_l, "X_l", "Y_l")
        dx, dy = X_l.shape[1], Y_l.shape[1]
        X_u = None if X_unlabeled is None else check_matrix(X_unlabeled, "X_unlabeled", n_cols=dx, min_rows=0)
        Y_u = None if Y_unlabeled is None else check_matrix(Y_unlabeled, "Y_unlabeled", n_cols=dy, min_rows=0)
        if dx % self.marker_dim:
            raise ValueError(f"X_l has {dx} column(s), not a multiple of marker_dim={self.marker_dim}")
        src = _names(source_names, dx, "source_names")
        tgt = _names(target_names, dy, "target_names")
        M = dx // self.marker_dim
        X_all = X_l if X_u is None or not len(X_u) else np.vstack([X_l, X_u])
        mgroups, own = self._marker_groups(X_all, M)
        pgroups, scores = self._param_groups(X_l, Y_l, own, len(mgroups), tgt)
        regions = []
        for r, (mk, pj) in enumerate(zip(mgroups, pgroups)):
            if not pj.size:
                continue  # no parameter of its own: the region would predict nothing
            cols = (mk[:, None] * self.marker_dim + np.arange(self.marker_dim)).reshape(-1)
            model = self._model().fit(
                X_l[:, cols], Y_l[:, pj],
                None if X_u is None else X_u[:, cols], None if Y_u is None else Y_u[:, pj],
                source_names=None if src is None else [src[c] for c in cols],
                target_names=None if tgt is None else [tgt[j] for j in pj])
            regions.append({"markers": mk, "columns": cols, "params": pj, "model": model})
        self.regions_ = regions
        self.param_scores_ = scores
        self.n_features_in_, self.n_targets_ = dx, dy
        self.source_names_, self.target_names_ = src, tgt
        return self

    def _check_fitted(self):
        if not hasattr(self, "regions_"):
            raise ValueError("this RegionRetargeter is not fitted yet: call fit() or load() first")

    # ---- prediction --------------------------------------------------------------------------------------------
    def predict(self, X, observed=None, times=None, return_std: bool = False):
        """Retarget frames: X (T, dx) scene units in temporal order (NaN where unobserved) -> Y (T, dy) (and the
        per-parameter std (T, dy) with return_std); observed (T, dx) bool or None (= ~isnan(X)); times (T,) seconds
        or None.  Each region maps its own markers; shared parameters are blended (module doc).  A region none of
        whose markers is observed in the shot is left out; a parameter only such regions have -> ValueError."""
        self._check_fitted()
        X, O = check_frames(X, observed, self.n_features_in_)
        T = X.shape[0]
        num = np.zeros((T, self.n_targets_))
        wsum = np.zeros((T, self.n_targets_))
        parts = []
        for r, reg in enumerate(self.regions_):
            cols = reg["columns"]
            if not O[:, cols].any():
                continue
            mu, sd = reg["model"].predict(X[:, cols], O[:, cols], times, return_std=True)
            w = 1.0 / np.maximum(sd**2, _TINY)
            num[:, reg["params"]] += w * mu
            wsum[:, reg["params"]] += w
            parts.append((reg["params"], mu, sd, w))
        lost = ~np.all(wsum > 0, axis=0) if T else np.zeros(self.n_targets_, dtype=bool)
        if lost.any():
            j = int(np.argmax(lost))
            name = f" ({self.target_names_[j]!r})" if self.target_names_ is not None else ""
            raise ValueError(f"observed: parameter {j}{name} belongs only to regions none of whose markers is "
                             "observed in the shot")
        Y = num / np.where(wsum > 0, wsum, 1.0)
        if not return_std:
            return Y
        var = np.zeros_like(Y)
        for pj, mu, sd, w in parts:
            var[:, pj] += w * (sd**2 + (mu - Y[:, pj]) ** 2)
        return Y, np.sqrt(var / np.where(wsum > 0, wsum, 1.0))

    def predict_std(self, X, observed=None, times=None):
        """Per-parameter predictive standard deviation (T, dy), parameter units."""
        return self.predict(X, observed, times, return_std=True)[1]

    # ---- persistence -------------------------------------------------------------------------------------------
    def to_arrays(self) -> dict:
        """The fitted state as a flat dict of arrays / str: the header, each region's markers and parameters, and
        each region model's own ``to_arrays`` under "region<r>."."""
        self._check_fitted()
        d = {"format_version": FORMAT_VERSION, "class": "RegionRetargeter", "family": self.FAMILY,
             "params_json": json.dumps(jsonable(self.get_params())), "n_regions_fitted": len(self.regions_),
             "n_features_in": int(self.n_features_in_), "n_targets": int(self.n_targets_)}
        if self.param_scores_ is not None:
            d["param_scores"] = np.asarray(self.param_scores_)
        for tag, names in (("source_names", self.source_names_), ("target_names", self.target_names_)):
            if names is not None:
                d[tag] = np.array(names, dtype=str)
        for r, reg in enumerate(self.regions_):
            d[f"region{r}.markers"] = np.asarray(reg["markers"], dtype=np.int64)
            d[f"region{r}.params"] = np.asarray(reg["params"], dtype=np.int64)
            d.update({f"region{r}.{k}": v for k, v in reg["model"].to_arrays().items()})
        return d

    @classmethod
    def from_arrays(cls, d: dict) -> "RegionRetargeter":
        """Rebuild a fitted RegionRetargeter from ``to_arrays`` output: identical predictions."""
        if str(np.asarray(d.get("class", ""))) != "RegionRetargeter":
            raise ValueError("d is not a saved RegionRetargeter (its 'class' is not 'RegionRetargeter')")
        version = int(np.asarray(d["format_version"]))
        if version > FORMAT_VERSION:
            raise ValueError(f"format_version {version} is newer than this usdretarget understands ({FORMAT_VERSION})")
        params = json.loads(str(np.asarray(d["params_json"])))
        config = params.pop("config", None)
        est = cls(config, **params)
        est.n_features_in_, est.n_targets_ = int(np.asarray(d["n_features_in"])), int(np.asarray(d["n_targets"]))
        est.param_scores_ = np.asarray(d["param_scores"]) if "param_scores" in d else None
        est.source_names_ = tuple(str(n) for n in d["source_names"]) if "source_names" in d else None
        est.target_names_ = tuple(str(n) for n in d["target_names"]) if "target_names" in d else None
        regions = []
        for r in range(int(np.asarray(d["n_regions_fitted"]))):
            p = f"region{r}."
            mk = np.asarray(d[p + "markers"], dtype=np.intp)
            cols = (mk[:, None] * est.marker_dim + np.arange(est.marker_dim)).reshape(-1)
            sub = {k[len(p):]: v for k, v in d.items() if k.startswith(p) and k not in (p + "markers", p + "params")}
            regions.append({"markers": mk, "columns": cols, "params": np.asarray(d[p + "params"], dtype=np.intp),
                            "model": Retargeter.from_arrays(sub)})
        est.regions_ = regions
        return est

    def save(self, path) -> Path:
        """Write the fitted model to an .npz file (no pickles).  Returns the path written."""
        return save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path) -> "RegionRetargeter":
        """Read a model written by :meth:`save`."""
        return cls.from_arrays(load_npz(path))


# ----------------------------------------------------------------------------------------------- helpers
def _names(names, n: int, what: str):
    if names is None:
        return None
    names = tuple(str(v) for v in names)
    if len(names) != n:
        raise ValueError(f"{what} must have {n} entries (one per column), got {len(names)}")
    return names


def _index_groups(groups, what: str, n: int, names, kind: str) -> list[np.ndarray]:
    """Explicit groups -> sorted unique index arrays; entries are indices in [0, n) or (with names) names."""
    if isinstance(groups, (str, bytes)) or not hasattr(groups, "__iter__"):
        raise ValueError(f"{what} must be a list of {kind} lists, got {groups!r}")
    lookup = {} if names is None else {v: i for i, v in enumerate(names)}
    out = []
    for r, g in enumerate(groups):
        if isinstance(g, (str, bytes)) or not hasattr(g, "__iter__"):
            raise ValueError(f"{what}[{r}] must be a list of {kind} indices{' or names' if kind == 'parameter' else ''}"
                             f", got {g!r}")
        idx = []
        for v in g:
            if isinstance(v, str):
                if v not in lookup:
                    hint = "" if names is not None or kind != "parameter" else " (pass target_names to fit)"
                    raise ValueError(f"{what}[{r}]: unknown {kind} name {v!r}{hint}")
                idx.append(lookup[v])
            elif isinstance(v, (Integral, np.integer)) and not isinstance(v, bool) and 0 <= v < n:
                idx.append(int(v))
            else:
                raise ValueError(f"{what}[{r}]: {v!r} is not a {kind} index in [0, {n})")
        if not idx:
            raise ValueError(f"{what}[{r}] is empty")
        out.append(np.unique(np.asarray(idx, dtype=np.intp)))
    if not out:
        raise ValueError(f"{what} must hold at least one group")
    return out
