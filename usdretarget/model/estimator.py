"""What both model families' estimators share: the source-mapping result and the scikit-learn style base class.

A family estimator (``SGPLVMEstimator``, ``GenerativeEstimator``) takes its own hyper-parameters in its
constructor, learns in ``fit`` (trailing-underscore attributes, no I/O) and maps in two steps:

    m = est.map_source(X, observed=None, times=None)     # MappedSource: latents, cleaned markers, weights
    Y, var = est.map_target(m, return_var=True)           # the same means and variances as predict(X)

``predict`` is exactly those two steps.  Rows are frames, columns parameters, times are seconds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from numbers import Integral, Real
from pathlib import Path

import numpy as np

from .validation import check_array, check_mask

__all__ = ["MappedSource", "RetargetEstimator", "MODES", "FORMAT_VERSION", "jsonable", "names_of",
           "check_finite_positive"]

#: The mapping modes of both families (see their source_map modules).
MODES = ("online", "offline", "independent")
#: Saved-model format: 2 adds "family" ("sgplvm" | "generative"); 1 (no family: the shared GPLVM) still loads.
FORMAT_VERSION = 2


@dataclass
class MappedSource:
    """Result of ``map_source``: what ``map_target`` needs to give ``predict``'s means and variances.

    Z        (T, dz) latents (GPLVM: latent points; generative: standardised poses of the active channels).
    X_clean  (T, dx) cleaned source frames, scene units (observed values denoised, missing ones filled).
    weights  (T, dx) relative precision each source coordinate had in the solve (1 observed, 0 unused, in between
             a hidden coordinate's pseudo-observation of the generative family).
    var      (T,) or None: the GPLVM's X-GP predictive variance at Z (normalised units²).
    Unpacks as ``Z, X_clean = est.map_source(X)``.
    """

    Z: np.ndarray
    X_clean: np.ndarray
    weights: np.ndarray
    var: np.ndarray | None = None

    def __iter__(self):
        return iter((self.Z, self.X_clean))

    def __len__(self) -> int:
        return 2

    def __getitem__(self, i):
        return (self.Z, self.X_clean)[i]


class RetargetEstimator:
    """Base of the family estimators: parameter access, fitted checks, predict = map_source → map_target,
    persistence to a flat dict / npz.  Subclasses set ``FAMILY`` and ``PARAMS`` (constructor names, in order) and
    implement fit, map_source, map_target, complete_pose, to_arrays and ``_from_arrays``."""

    FAMILY = ""
    PARAMS: tuple = ()

    # ---- scikit-learn style parameter access -------------------------------------------------------------------
    def get_params(self, deep: bool = True) -> dict:
        return {p: getattr(self, p) for p in self.PARAMS}

    def set_params(self, **params):
        for k, v in params.items():
            if k not in self.PARAMS:
                raise ValueError(f"unknown parameter {k!r} for {type(self).__name__}")
            setattr(self, k, v)
        return self

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    # ---- fitted state ------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "model_"):
            raise ValueError(f"this {type(self).__name__} is not fitted yet: call fit() or load() first")

    @property
    def family_(self) -> str:
        """"generative" or "sgplvm": the family of the fitted model."""
        if not hasattr(self, "model_"):
            raise AttributeError("family_: this estimator is not fitted yet")
        return self.FAMILY

    @property
    def source_names_(self):
        """Column names of the source (tuple) or None."""
        return self._names[0]

    @property
    def target_names_(self):
        """Column names of the target parameters (tuple) or None."""
        return self._names[1]

    @staticmethod
    def _check_times(times, T, frame_rate):
        """times (T,) strictly increasing seconds, or consecutive frames at frame_rate (None: None)."""
        if times is None:
            return None if frame_rate is None else np.arange(T) / float(frame_rate)
        times = check_array(times, "times", ndim=1)
        if times.shape[0] != T:
            raise ValueError(f"times must have one entry per frame of X ({T}), got {times.shape[0]}")
        if np.any(np.diff(times) <= 0):
            raise ValueError("times must be strictly increasing (seconds)")
        return times

    # ---- prediction --------------------------------------------------------------------------------------------
    def predict(self, X, observed=None, times=None, return_std: bool = False):
        """Retarget frames: X (T, dx) scene units in temporal order -> Y (T, dy) target parameters
        (and the per-parameter std (T, dy) with return_std).  observed (T, dx) bool or None (= ~isnan(X));
        times (T,) seconds or None (consecutive frames at frame_rate).  Exactly map_source then map_target."""
        return self.map_target(self.map_source(X, observed, times), return_std=return_std)

    def predict_std(self, X, observed=None, times=None):
        """Per-parameter predictive standard deviation (T, dy), parameter units."""
        return self.predict(X, observed, times, return_std=True)[1]

    def _pose_inputs(self, values, known):
        """Checked posing inputs: (values (dy,), known (dy,) bool, values with the unknown entries at the mean)."""
        ny = self.normalizer_y_
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (ny.n_features,):
            raise ValueError(f"values must have shape ({ny.n_features},), got {values.shape}")
        known = check_mask(known, "known", (ny.n_features,))
        v = np.where(known, values, ny.mean)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"values is not finite at known entry {int(np.argmax(~np.isfinite(v)))}")
        return values, known, v

    @staticmethod
    def _check_settings(s: dict) -> None:
        """The shared mapping settings: mode one of MODES, frame_rate finite > 0."""
        if s["mode"] not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {s['mode']!r}")
        check_finite_positive(s["frame_rate"], "frame_rate")

    # ---- persistence -------------------------------------------------------------------------------------------
    def _header(self) -> dict:
        return {
            "format_version": FORMAT_VERSION,
            "class": "Retargeter",
            "family": self.FAMILY,
            "params_json": json.dumps(jsonable(self.get_params())),
            "settings_json": json.dumps(jsonable(self.settings_)),
        }

    def save(self, path) -> Path:
        """Write the fitted model to an .npz file (no pickles).  Returns the path written."""
        return save_npz(path, self.to_arrays())

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save` (either family; see ``Retargeter.load``)."""
        from .retargeter import Retargeter

        return Retargeter.from_arrays(load_npz(path), estimator_class=cls)

    @classmethod
    def from_arrays(cls, d: dict):
        """Rebuild a fitted estimator from ``to_arrays`` output (either family; see ``Retargeter.from_arrays``)."""
        from .retargeter import Retargeter

        return Retargeter.from_arrays(d, estimator_class=cls)


def save_npz(path, arrays: dict) -> Path:
    """Write a model's flat ``to_arrays`` dict to an .npz file (no pickles; ``.npz`` added when missing)."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    np.savez(path, **{k: np.asarray(v) for k, v in arrays.items()})
    return path


def load_npz(path) -> dict:
    """The flat dict an .npz written by :func:`save_npz` holds (no pickles); ValueError when the file is missing."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"path {str(path)!r} does not exist")
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def check_finite_positive(v, name: str) -> float:
    """A finite real number > 0 (bools refused)."""
    if isinstance(v, bool) or not isinstance(v, Real) or not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


def names_of(d: dict, tag: str):
    """Column names stored under ``norm_<tag>.names`` in a saved model's dict, or None."""
    v = d.get(f"norm_{tag}.names")
    return None if v is None else tuple(str(n) for n in np.asarray(v).tolist())


def jsonable(obj):
    """``obj`` with numpy values turned into JSON types (a Generator, which cannot be saved, becomes None)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, (str, bool, Integral, Real)) or obj is None:
        return obj
    if isinstance(obj, np.random.Generator):
        return None  # the fitted state does not need it
    return str(obj)
