"""Values that travel between the built-in nodes (rows are frames/poses, markers in METERS)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class CharacterSpec:
    """The character's parameters: ``names`` = blend shapes then ``extras`` (float attributes on each
    SkelAnimation prim, e.g. a jaw rotation in degrees); ``anim_path`` the animation the output drives."""

    anim_path: str
    blend_shapes: tuple[str, ...]
    extras: tuple[str, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return self.blend_shapes + self.extras

    def specs(self, anim_path: str | None = None) -> dict[str, str]:
        """{extra parameter: "/Anim.attr"} on ``anim_path`` (default: the output animation)."""
        anim = anim_path or self.anim_path
        return {name: f"{anim}.{name}" for name in self.extras}

    def read(self, stage, anim_path: str, times=None):
        """A ParameterTrack (columns ``names``) of the SkelAnimation at ``anim_path`` at stage time codes
        ``times`` (default: its time samples)."""
        from usdretarget.usd.rigs import ParameterTrack, read_parameters

        shapes = read_parameters(stage, anim_path, times=times).select(self.blend_shapes)
        if not self.extras:
            return shapes
        extra = read_parameters(stage, self.specs(anim_path), times=shapes.times)
        return ParameterTrack(self.names, np.hstack([shapes.values, extra.values]), shapes.times,
                              (shapes.sources or ()) + (extra.sources or ()))


@dataclass
class TrainingData:
    """Training arrays (scene-independent units: markers in meters, parameters in their own units).

    X_l (l, dx), Y_l (l, dy) labelled pairs; X_u (m0, dx) candidate unlabelled source frames in temporal order;
    Y_u (n0, dy) candidate unlabelled poses; labeled_index_x: rows of X_u that are labelled frames (left out of the
    unlabelled draw with their neighbours); source_names (dx,) ``marker.x|y|z``; target_names (dy,).
    """

    X_l: np.ndarray
    Y_l: np.ndarray
    X_u: np.ndarray
    Y_u: np.ndarray
    source_names: tuple[str, ...]
    target_names: tuple[str, ...]
    marker_names: tuple[str, ...]
    labeled_index_x: np.ndarray | None = None
    labeled_index_y: np.ndarray | None = None
    label_paths: tuple[str, ...] = ()
    info: dict = field(default_factory=dict)


@dataclass
class NormalizedData:
    """Both spaces normalised over their pools ``[labelled; unlabelled candidates]`` (active columns only)."""

    Xn_pool: np.ndarray
    Yn_pool: np.ndarray
    n_labeled: int
    labeled_index_x: np.ndarray | None
    labeled_index_y: np.ndarray | None


@dataclass
class Selection:
    """The training rows chosen: Xn_all = [Xn_l; Xn_u[ix]], Yn_all = [Yn_l; Yn_u[iy]]; the settings that chose
    them (n_neighbors, n_unlabeled, random_state) travel along, to be recorded with the model."""

    Xn_all: np.ndarray
    Yn_all: np.ndarray
    n_labeled: int
    index_x: np.ndarray
    index_y: np.ndarray
    n_neighbors: int = 8
    n_unlabeled: int = 100
    random_state: int = 0


#: Port types of the trained models: one per family, and "RetargetModel" for a model of either family read from a
#: file (LoadModel: the family is only known once the file is read, so the mapping nodes check it then).
SGPLVM_MODEL = "SGPLVMModel"
GENERATIVE_MODEL = "GenerativeModel"
ANY_MODEL = "RetargetModel"


def model_input(family_type: str, doc: str = ""):
    """The ``model`` input port of a mapping node of one family: its own type or a model read by LoadModel."""
    from usdretarget.graph import Port

    return Port("model", f"{family_type}|{ANY_MODEL}", required=True, doc=doc)


def check_model(model, family: str, where: str):
    """InputError unless ``model`` is a fitted estimator of ``family`` ("sgplvm" / "generative")."""
    from usdretarget.errors import InputError

    got = getattr(model, "family_", None) if hasattr(model, "model_") else None
    if got != family:
        nodes = "SourceMap/TargetMap/CompletePose" if got == "sgplvm" else "the Generative* nodes"
        raise InputError(f"{where}.inputs:model: the model is of the {got!r} family, this node maps the {family!r} "
                         f"family; map it with {nodes}")
    return model


def source_columns(model, source, where: str):
    """(X (T, dx), observed (T, dx)) of the ``source`` (MarkerSet or ParameterSource) in the model's source column
    order (matched by name; positional when the model has no names)."""
    from usdretarget.errors import InputError
    from usdretarget.usd.model_io import match_names

    check_source(source, where)
    X, O = source.flatten()
    names = model.source_names_
    if names is None:
        if X.shape[1] != model.n_features_in_:
            raise InputError(f"{where}: the model expects {model.n_features_in_} source columns, "
                             f"{source.prim_path} has {X.shape[1]}")
        return X, O
    cols = match_names(names, source_column_names(source), what="source column", source=source.prim_path)
    return X[:, cols], O[:, cols]


def cleaned_markers(source, names, X_clean):
    """The cleaned markers as a MarkerSet (all valid), or None when the source is not markers or the model's columns
    are not whole markers (x, y, z).  X_clean (T, dx) scene units in the model's column order ``names``."""
    from dataclasses import replace

    if not source_units_are_meters(source):
        return None
    T = source.n_frames
    if names is None:
        return replace(source, points=X_clean.reshape(T, -1, 3), valid=np.ones_like(source.valid))
    model_markers = tuple(dict.fromkeys(n.rsplit(".", 1)[0] for n in names))
    if coordinate_names(model_markers) != tuple(names):
        return None
    sub = source.select(list(model_markers))
    return replace(sub, points=X_clean.reshape(T, -1, 3), valid=np.ones_like(sub.valid))


def known_pose(model, knownNames, knownValues, where: str):
    """(values (dy,), known (dy,) bool) of the parameters an animator fixed (names matched to the model's)."""
    from usdretarget.errors import InputError

    names = tuple(model.target_names_ or ())
    values_in = np.asarray(knownValues, dtype=np.float64).reshape(-1)
    if len(knownNames) != values_in.size:
        raise InputError(f"{where}: {len(knownNames)} knownNames but {values_in.size} knownValues")
    unknown = [n for n in knownNames if n not in names]
    if unknown:
        raise InputError(f"{where}.inputs:knownNames: the model has no parameters {unknown}")
    known = np.zeros(model.n_targets_, dtype=bool)
    values = model.normalizer_y_.mean.copy()
    for n, v in zip(knownNames, values_in):
        known[names.index(n)] = True
        values[names.index(n)] = v
    return values, known


def coordinate_names(markers) -> tuple[str, ...]:
    """``name.x``, ``name.y``, ``name.z`` per marker (the X[t, 3m + c] column order)."""
    return tuple(f"{n}.{c}" for n in markers for c in "xyz")


@dataclass
class ParameterSource:
    """A source space of float curves (e.g. ARKit blend-shape weights of a SkelAnimation, plus named float
    attributes), used in place of a marker set: names (P,) = columns; values (T, P) in their own units
    (unobserved entries 0); valid (T, P) bool (False where tracking was lost); times (T,) stage time codes;
    prim_path: the SkelAnimation labels and unlabelled ranges refer to.
    """

    names: tuple[str, ...]
    values: np.ndarray
    valid: np.ndarray
    times: np.ndarray
    time_codes_per_second: float = 24.0
    prim_path: str = ""

    def __post_init__(self) -> None:
        self.names = tuple(str(n) for n in self.names)
        self.values = np.asarray(self.values, dtype=np.float64)
        self.valid = np.asarray(self.valid, dtype=bool)
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        shape = (self.times.size, len(self.names))
        if self.values.shape != shape or self.valid.shape != shape:
            raise ValueError(f"ParameterSource {self.prim_path}: values {self.values.shape} / valid "
                             f"{self.valid.shape} do not match {shape[0]} times x {shape[1]} parameters")

    @property
    def n_frames(self) -> int:
        return int(self.times.size)

    @property
    def seconds(self) -> np.ndarray:
        """Times in seconds (stage time codes / timeCodesPerSecond)."""
        return self.times / float(self.time_codes_per_second)

    @property
    def column_names(self) -> tuple[str, ...]:
        return self.names

    def flatten(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (T, P), observed (T, P) bool); unobserved entries of X are NaN."""
        x = self.values.copy()
        x[~self.valid] = np.nan
        return x, self.valid.copy()


def check_source(source, where: str) -> None:
    """InputError unless ``source`` is a MarkerSet or a ParameterSource (the source inputs are typed ``any``)."""
    from usdretarget.errors import InputError
    from usdretarget.usd.markers import MarkerSet

    if not isinstance(source, (MarkerSet, ParameterSource)):
        raise InputError(f"{where}.inputs:markers: expected a MarkerSet or a ParameterSource, got "
                         f"{type(source).__name__}")


def source_column_names(source) -> tuple[str, ...]:
    """The columns of ``source.flatten()``: a ParameterSource's names, or a MarkerSet's ``marker.x|y|z``."""
    cols = getattr(source, "column_names", None)
    return tuple(cols) if cols is not None else coordinate_names(source.names)


def source_units_are_meters(source) -> bool:
    """True for marker sets (scene lengths), False for parameter sources (their own units)."""
    return not isinstance(source, ParameterSource)


def reuse_model_layer(node, ctx, key: str, path: str):
    """``{"model": estimator}`` from the model layer at ``path`` when it was trained with cache key ``key`` (so the
    training node and what only it needed are skipped), else None (the engine logs why it retrains). A file there
    that training could not replace is refused now, before anything trains."""
    import logging
    from pathlib import Path

    from usdretarget.errors import InputError
    from usdretarget.usd.model_io import check_model_layer_file, read_model_layer, retargeter_from_arrays

    if not path or not Path(path).is_file():
        return None
    check_model_layer_file(path, force=getattr(ctx.output, "force", False))
    try:
        arrays, meta = read_model_layer(path)
    except InputError as exc:
        logging.getLogger("usdretarget.nodes").warning("%s: cannot reuse %s (%s); retraining", node.prim_path,
                                                       path, exc)
        return None
    if meta.input_hash != key:
        return None
    ctx.report("training", f"reused {path} (inputs unchanged)")
    return {"model": retargeter_from_arrays(arrays, meta)}  # the layer is read once
