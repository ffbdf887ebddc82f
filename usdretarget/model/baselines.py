"""Baselines behind the same ``fit(X_l, Y_l)`` / ``predict(X)`` interface as :class:`Retargeter`.

RidgeBaseline     linear ridge regression, penalty by efficient leave-one-out (scikit-learn ``RidgeCV``).
GPRBaseline       scikit-learn ``GaussianProcessRegressor``: constant × ARD RBF + white noise, optimiser restarts.
SVRBaseline       RBF support-vector regression, one per target column, (C, ε, γ) grid-searched by K-fold CV.
SupervisedSGPLVM  the shared GPLVM on the labelled pairs only: no unlabelled data, no LLE prior (train(prior=None)
                  from a PCA start); maps like the Retargeter.
X (T, dx) and Y (T, dy) in scene units, rows are frames/poses; complete X.  ``fit(X_l, Y_l, X_unlabeled=None,
Y_unlabeled=None)``: the baselines learn from the labelled pairs only; unlabelled frames, when given, are used for
the normalisation statistics and nothing else.

``normalization`` (every baseline):
  "paper"        (default) the paper's: centre each space and divide it by ONE scalar, sqrt of its largest column
                 variance, the statistics over every frame the space has (labelled and unlabelled), as
                 :func:`usdretarget.model.normalize.normalize` does for the Retargeter.  Columns constant over
                 those frames are set aside and predicted as their constant.
  "standardize"  the former form: each input column standardised on the labelled frames (scikit-learn
                 ``StandardScaler``; targets per column for GPR's ``normalize_y`` and the SVR); for the supervised
                 sGPLVM the labelled frames only, with its ``per_column_x`` / ``per_column_y`` settings.
With 10–20 labels per-column standardisation on the labels amplifies near-static coordinates; the paper's form is
the fair baseline.  scikit-learn is an optional dependency (extras ``bench`` / ``test``), imported only when a
baseline is fitted.
"""

from __future__ import annotations

import logging

import numpy as np

from .normalize import normalize
from .sgplvm.estimator import SGPLVMEstimator, child_seeds
from .sgplvm.init import pca_init
from .sgplvm.train import train
from .validation import check_matrix, check_positive_int, check_same_rows

__all__ = ["RidgeBaseline", "GPRBaseline", "SVRBaseline", "SupervisedSGPLVM", "NORMALIZATIONS"]

NORMALIZATIONS = ("paper", "standardize")

log = logging.getLogger("usdretarget.model.baselines")


def _sklearn():
    try:
        import sklearn  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "the scikit-learn baselines need scikit-learn: pip install 'usdretarget[bench]'"
        ) from exc


def _xy(X_l, Y_l):
    X_l = check_matrix(X_l, "X_l")
    Y_l = check_matrix(Y_l, "Y_l")
    check_same_rows(X_l, Y_l, "X_l", "Y_l")
    return X_l, Y_l


def _check_normalization(value) -> str:
    if value not in NORMALIZATIONS:
        raise ValueError(f"normalization must be one of {', '.join(NORMALIZATIONS)}, got {value!r}")
    return value


def _stats_rows(A_l, A_u, name):
    """The labelled rows stacked with the unlabelled ones (statistics only); A_u None -> A_l."""
    if A_u is None:
        return A_l
    A_u = check_matrix(A_u, name, n_cols=A_l.shape[1])
    return np.vstack([A_l, A_u])


class _SklearnBaseline:
    normalization = "paper"

    def _check_X(self, X):
        if not hasattr(self, "estimator_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet: call fit() first")
        return check_matrix(X, "X", n_cols=self.n_features_in_)

    def predict(self, X) -> np.ndarray:
        """Y (T, dy) for complete frames X (T, dx)."""
        X = self._check_X(X)
        Y = self.estimator_.predict(self.x_scaler_.transform(X))
        Y = np.asarray(Y, dtype=np.float64).reshape(X.shape[0], -1)
        return self._unscale_y(Y)

    def _unscale_y(self, Y):
        if self.y_normalizer_ is None:
            return Y
        return self.y_normalizer_.inverse_transform(Y)

    def _prepare(self, X_l, Y_l, X_u, Y_u):
        """(Xs, Ys) in the model's units; sets x_scaler_ and y_normalizer_ (None: targets in scene units)."""
        _check_normalization(self.normalization)
        X_l, Y_l = _xy(X_l, Y_l)
        self.n_features_in_ = X_l.shape[1]
        if self.normalization == "standardize":
            from sklearn.preprocessing import StandardScaler

            self.x_scaler_ = StandardScaler().fit(X_l)
            self.y_normalizer_ = None
            return self.x_scaler_.transform(X_l), Y_l
        self.x_scaler_ = normalize(_stats_rows(X_l, X_u, "X_unlabeled"))[1]
        self.y_normalizer_ = normalize(_stats_rows(Y_l, Y_u, "Y_unlabeled"))[1]
        return self.x_scaler_.transform(X_l), self.y_normalizer_.transform(Y_l)


class RidgeBaseline(_SklearnBaseline):
    """Ridge regression on normalised inputs; alpha chosen from ``alphas`` by leave-one-out (RidgeCV)."""

    def __init__(self, alphas=tuple(np.logspace(-4, 4, 17)), normalization: str = "paper"):
        self.alphas = alphas
        self.normalization = normalization

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None):
        """Labelled pairs X_l (l, dx), Y_l (l, dy); unlabelled frames only for the paper normalisation."""
        _sklearn()
        from sklearn.linear_model import RidgeCV

        Xs, Ys = self._prepare(X_l, Y_l, X_unlabeled, Y_unlabeled)
        self.estimator_ = RidgeCV(alphas=np.asarray(self.alphas, dtype=np.float64)).fit(Xs, Ys)
        self.alpha_ = float(self.estimator_.alpha_)
        return self


class GPRBaseline(_SklearnBaseline):
    """Gaussian-process regression: ConstantKernel × RBF (one length scale per input column when ``ard``) +
    WhiteKernel, targets normalised (paper: one scalar over all target frames; standardize: per column on the
    labels), hyper-parameters by maximum likelihood with ``n_restarts`` restarts."""

    def __init__(self, ard: bool = True, n_restarts: int = 2, random_state=0, normalization: str = "paper"):
        self.ard = ard
        self.n_restarts = n_restarts
        self.random_state = random_state
        self.normalization = normalization

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None):
        """Labelled pairs X_l (l, dx), Y_l (l, dy); unlabelled frames only for the paper normalisation."""
        _sklearn()
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        Xs, Ys = self._prepare(X_l, Y_l, X_unlabeled, Y_unlabeled)
        dx = Xs.shape[1]
        ls = np.full(dx, np.sqrt(dx)) if self.ard else float(np.sqrt(dx))
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(length_scale=ls, length_scale_bounds=(1e-2, 1e5)) + WhiteKernel(
            1e-2, (1e-8, 1e1)
        )
        self.estimator_ = GaussianProcessRegressor(
            kernel=kernel, normalize_y=self.normalization == "standardize", n_restarts_optimizer=int(self.n_restarts),
            random_state=self.random_state,
        ).fit(Xs, Ys)
        self.kernel_ = self.estimator_.kernel_
        return self


class SVRBaseline(_SklearnBaseline):
    """RBF ε-SVR per target column (MultiOutputRegressor) with (C, ε, γ) chosen by ``cv``-fold grid search on
    normalised inputs and targets (paper: one scalar per space; standardize: per column on the labels)."""

    def __init__(self, C=(0.1, 1.0, 10.0, 100.0), epsilon=(0.01, 0.1), gamma=("scale", 0.1, 1.0), cv: int = 3,
                 normalization: str = "paper"):
        self.C = C
        self.epsilon = epsilon
        self.gamma = gamma
        self.cv = cv
        self.normalization = normalization

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None):
        """Labelled pairs X_l (l, dx), Y_l (l, dy); unlabelled frames only for the paper normalisation."""
        _sklearn()
        from sklearn.model_selection import GridSearchCV
        from sklearn.multioutput import MultiOutputRegressor
        from sklearn.svm import SVR

        X_l, Y_l = _xy(X_l, Y_l)
        cv = check_positive_int(self.cv, "cv", minimum=2)
        if X_l.shape[0] < cv:
            raise ValueError(f"X_l has {X_l.shape[0]} row(s); cv={cv} needs at least {cv}")
        Xs, Ys = self._prepare(X_l, Y_l, X_unlabeled, Y_unlabeled)
        if self.normalization == "standardize":
            self.y_mean_ = Y_l.mean(axis=0)
            sd = Y_l.std(axis=0)
            self.y_scale_ = np.where(sd > 1e-12, sd, 1.0)
            Ys = (Y_l - self.y_mean_) / self.y_scale_
        grid = {"C": list(self.C), "epsilon": list(self.epsilon), "gamma": list(self.gamma)}
        search = GridSearchCV(SVR(kernel="rbf"), grid, cv=cv, scoring="neg_mean_squared_error")
        self.estimator_ = MultiOutputRegressor(search).fit(Xs, Ys)
        return self

    def _unscale_y(self, Y):
        if self.normalization == "standardize":
            return Y * self.y_scale_ + self.y_mean_
        return super()._unscale_y(Y)


class SupervisedSGPLVM(SGPLVMEstimator):
    """The supervised shared GPLVM (the paper's baseline): the labelled pairs only, latent prior ‖Z‖²/2 (no LLE
    prior), PCA start (``pca_init``), then ``train(prior=None)``.  Same constructor (plus ``normalization``),
    mapping and persistence as the shared GPLVM's estimator.  Unlabelled data passed to ``fit`` is never trained
    on; with ``normalization="paper"`` (default) it enters the normalisation statistics of its space (one scalar
    per space unless ``per_column_x`` / ``per_column_y``), with ``"standardize"`` it is ignored (the former
    behaviour: statistics on the labelled frames only)."""

    def __init__(self, *args, normalization: str = "paper", **kwargs):
        super().__init__(*args, **kwargs)
        self.normalization = normalization

    def fit(self, X_l, Y_l, X_unlabeled=None, Y_unlabeled=None, *, source_names=None, target_names=None,
            callback=None, **_ignored):
        s = self._settings()
        paper = _check_normalization(getattr(self, "normalization", "paper")) == "paper"
        if not paper and (X_unlabeled is not None or Y_unlabeled is not None):
            log.info("SupervisedSGPLVM ignores unlabelled data")
        X_l, Y_l = _xy(X_l, Y_l)
        if s["latent_dim"] == "auto" or s["n_neighbors"] == "auto":
            raise ValueError("SupervisedSGPLVM needs an integer latent_dim ('auto' is for Retargeter)")
        seeds = child_seeds(self.random_state, 4)
        X_st = _stats_rows(X_l, X_unlabeled, "X_unlabeled") if paper else X_l
        Y_st = _stats_rows(Y_l, Y_unlabeled, "Y_unlabeled") if paper else Y_l
        nx = normalize(X_st, per_column=s["per_column_x"], names=source_names)[1]
        ny = normalize(Y_st, per_column=s["per_column_y"], names=target_names)[1]
        Xn, Yn = nx.transform(X_l), ny.transform(Y_l)
        Z0 = pca_init(Xn, Yn, s["latent_dim"], random_state=seeds[2])
        model = train(Xn, Yn, Z0, n_labeled=X_l.shape[0], prior=None, theta3_max=s["theta3_max"],
                      max_iter=s["max_iter"], callback=callback, prior_weight=s["prior_weight"])
        state = {"normalizer_x_": nx, "normalizer_y_": ny, "model_": model, "prior_": None, "Z0_": Z0,
                 "unlabeled_index_x_": np.zeros(0, dtype=np.intp), "unlabeled_index_y_": np.zeros(0, dtype=np.intp)}
        return self._set_state(state, s["latent_dim"], s["n_neighbors"])
