"""Characters as numpy: UsdSkel blend-shape rigs, reading and writing rig parameters.

Conventions: rows are frames, columns are parameters; times are stage time codes. Rig geometry
(``neutral``, ``offsets``) stays in the rig stage's units; ``meters_per_unit`` converts to meters.

* :func:`read_blendshape_rig` reads one skinned-with-blend-shapes mesh (names in the mesh's
  ``skel:blendShapes`` order, neutral points, sparse offsets made dense, in-betweens).
* :func:`deform` applies weights in numpy with UsdSkel's in-between interpolation, vectorised over frames.
* :func:`read_parameters` reads a SkelAnimation's ``blendShapes``/``blendShapeWeights`` or any named float
  attribute / array element through the composed stage.
* :func:`write_parameters` writes them into an Sdf layer inside ``Sdf.ChangeBlock``. USD arrays are atomic,
  so the channels the track does not drive are copied from the composed input at every written time.
"""

from __future__ import annotations

import fnmatch
import logging
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping, Sequence

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdretarget.errors import InputError

__all__ = [
    "BlendShapeRig",
    "ParameterTrack",
    "read_blendshape_rig",
    "deform",
    "read_parameters",
    "write_parameters",
    "filter_names",
    "parse_attribute_spec",
    "stage_label",
    "resolve_animation",
]

_log = logging.getLogger("usdretarget.usd.rigs")

#: Name of the SkelAnimation created under a Skeleton that has none.
CREATED_ANIMATION_NAME = "RetargetAnim"


def stage_label(stage: Usd.Stage) -> str:
    """The root layer identifier of ``stage``, for error messages."""
    return stage.GetRootLayer().identifier


@dataclass
class BlendShapeRig:
    """A blend-shape character in numpy (rig stage units; ``meters_per_unit`` converts to meters).

    names: channel names in the mesh's ``skel:blendShapes`` order (S,); neutral: (V, 3) rest points;
    offsets: (S, V, 3) dense primary offsets (weight 1); point_indices: per shape the sparse support
    (int array) or None when the shape was authored dense; inbetweens: {name: [(weight, (V, 3) dense
    offsets), ...]} sorted by weight.
    """

    skel_root: str
    mesh_path: str
    anim_path: str | None
    skeleton_path: str | None
    names: tuple[str, ...]
    neutral: np.ndarray
    offsets: np.ndarray
    inbetweens: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    point_indices: tuple[np.ndarray | None, ...] = ()
    meters_per_unit: float = 0.01

    @property
    def n_shapes(self) -> int:
        return len(self.names)

    @property
    def n_points(self) -> int:
        return int(self.neutral.shape[0])

    def weights_from(self, names: Sequence[str], values: np.ndarray) -> np.ndarray:
        """Reorder ``values`` (..., len(names)) given by channel name into rig order (..., S); absent -> 0."""
        values = np.asarray(values, dtype=np.float64)
        out = np.zeros(values.shape[:-1] + (self.n_shapes,))
        index = {n: i for i, n in enumerate(self.names)}
        for j, name in enumerate(names):
            if name in index:
                out[..., index[name]] = values[..., j]
        return out


@dataclass
class ParameterTrack:
    """Rig parameters over time: values (T, P) float64, names (P,), times (T,) stage time codes.

    sources: per column where it was read from (``/Prim.attr`` or ``/Prim.attr[k]``), None when built in memory.
    """

    names: tuple[str, ...]
    values: np.ndarray
    times: np.ndarray
    sources: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.names = tuple(str(n) for n in self.names)
        self.values = np.asarray(self.values, dtype=np.float64)
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        if self.values.ndim != 2 or self.values.shape != (self.times.size, len(self.names)):
            raise InputError(
                f"ParameterTrack: values must be (T, P) = ({self.times.size}, {len(self.names)}), "
                f"got {self.values.shape}"
            )
        if len(set(self.names)) != len(self.names):
            raise InputError(f"ParameterTrack: duplicate parameter names {sorted(_duplicates(self.names))}")

    def select(self, names: Sequence[str]) -> "ParameterTrack":
        """The columns ``names`` (in that order)."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise InputError(f"ParameterTrack: unknown parameters {missing}")
        cols = [index[n] for n in names]
        src = None if self.sources is None else tuple(self.sources[c] for c in cols)
        return ParameterTrack(tuple(names), self.values[:, cols], self.times.copy(), src)


def _duplicates(names: Iterable[str]) -> set[str]:
    seen, dup = set(), set()
    for n in names:
        (dup if n in seen else seen).add(n)
    return dup


def filter_names(names: Sequence[str], include=None, exclude=None) -> list[int]:
    """Indices of ``names`` matching any ``include`` glob (all when None) and no ``exclude`` glob.

    Patterns are fnmatch globs (``"mouth*"``, ``"*_L"``); a single string is one pattern.
    """
    inc = [include] if isinstance(include, str) else list(include or [])
    exc = [exclude] if isinstance(exclude, str) else list(exclude or [])
    keep = []
    for i, name in enumerate(names):
        if inc and not any(fnmatch.fnmatchcase(name, p) for p in inc):
            continue
        if any(fnmatch.fnmatchcase(name, p) for p in exc):
            continue
        keep.append(i)
    return keep


# --------------------------------------------------------------------------------------------- reading rigs
def _prim(stage: Usd.Stage, path, what: str) -> Usd.Prim:
    prim = stage.GetPrimAtPath(Sdf.Path(str(path))) if str(path) else Usd.Prim()
    if not prim or not prim.IsValid():
        raise InputError(f"{stage_label(stage)}: {what} prim {path} not found")
    return prim


def _find_mesh(stage: Usd.Stage, prim: Usd.Prim) -> Usd.Prim:
    if prim.IsA(UsdGeom.Mesh):
        return prim
    meshes = [
        p
        for p in Usd.PrimRange(prim, Usd.TraverseInstanceProxies())
        if p.IsA(UsdGeom.Mesh) and UsdSkel.BindingAPI(p).GetBlendShapesAttr().HasAuthoredValue()
    ]
    if not meshes:
        raise InputError(f"{stage_label(stage)}: no Mesh with skel:blendShapes under {prim.GetPath()}")
    if len(meshes) > 1:
        raise InputError(
            f"{stage_label(stage)}: several blend-shape meshes under {prim.GetPath()} "
            f"({', '.join(str(m.GetPath()) for m in meshes)}); name the mesh"
        )
    return meshes[0]


def _skel_root_of(prim: Usd.Prim) -> str:
    p = prim
    while p and not p.IsPseudoRoot():
        if p.IsA(UsdSkel.Root):
            return str(p.GetPath())
        p = p.GetParent()
    return ""


def read_blendshape_rig(stage: Usd.Stage, path, *, time=Usd.TimeCode.Default()) -> BlendShapeRig:
    """Read the blend-shape mesh at ``path`` (a Mesh, or a SkelRoot/any prim holding exactly one).

    Errors (InputError naming the file and prim): missing prims, blendShapes and blendShapeTargets of
    different lengths, missing targets, offsets/pointIndices of wrong size or out of range.
    """
    where = stage_label(stage)
    mesh = _find_mesh(stage, _prim(stage, path, "rig"))
    binding = UsdSkel.BindingAPI(mesh)
    names = tuple(str(n) for n in (binding.GetBlendShapesAttr().Get() or []))
    targets = binding.GetBlendShapeTargetsRel().GetForwardedTargets()
    if len(names) != len(targets):
        raise InputError(
            f"{where}: {mesh.GetPath()} has {len(names)} skel:blendShapes but {len(targets)} "
            "skel:blendShapeTargets (they must agree one to one)"
        )
    points = UsdGeom.Mesh(mesh).GetPointsAttr().Get(time)
    if points is None or len(points) == 0:
        raise InputError(f"{where}: {mesh.GetPath()}.points has no value")
    neutral = np.asarray(points, dtype=np.float64)
    n_points = neutral.shape[0]
    offsets = np.zeros((len(names), n_points, 3))
    indices_all: list[np.ndarray | None] = []
    inbetweens: dict[str, list[tuple[float, np.ndarray]]] = {}
    for s, (name, target) in enumerate(zip(names, targets)):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        if not shape:
            raise InputError(f"{where}: blend shape target {target} of {mesh.GetPath()} ({name}) is not a BlendShape")
        idx_val = shape.GetPointIndicesAttr().Get()
        idx = None if idx_val is None or len(idx_val) == 0 else np.asarray(idx_val, dtype=np.int64)
        if idx is not None and (idx.min() < 0 or idx.max() >= n_points):
            raise InputError(f"{where}: {target}.pointIndices out of range for {n_points} points")
        indices_all.append(idx)
        offsets[s] = _dense(where, target, "offsets", shape.GetOffsetsAttr().Get(), idx, n_points)
        ibs = []
        for ib in shape.GetInbetweens():
            w = ib.GetWeight()
            if w is None:
                continue
            ibs.append((float(w), _dense(where, target, ib.GetAttr().GetName(), ib.GetOffsets(), idx, n_points)))
        if ibs:
            inbetweens[name] = sorted(ibs, key=lambda x: x[0])
    skel = binding.GetInheritedSkeleton()
    anim = binding.GetInheritedAnimationSource()
    if not anim and skel:
        anim = UsdSkel.BindingAPI(skel.GetPrim()).GetInheritedAnimationSource()
    return BlendShapeRig(
        skel_root=_skel_root_of(mesh),
        mesh_path=str(mesh.GetPath()),
        anim_path=str(anim.GetPath()) if anim else None,
        skeleton_path=str(skel.GetPath()) if skel else None,
        names=names,
        neutral=neutral,
        offsets=offsets,
        inbetweens=inbetweens,
        point_indices=tuple(indices_all),
        meters_per_unit=float(UsdGeom.GetStageMetersPerUnit(stage)),
    )


def _dense(where, target, attr, value, idx, n_points) -> np.ndarray:
    if value is None:
        raise InputError(f"{where}: {target}.{attr} has no value")
    off = np.asarray(value, dtype=np.float64).reshape(-1, 3)
    if idx is None:
        if off.shape[0] != n_points:
            raise InputError(f"{where}: {target}.{attr} has {off.shape[0]} offsets for {n_points} points (dense)")
        return off
    if off.shape[0] != idx.size:
        raise InputError(f"{where}: {target}.{attr} has {off.shape[0]} offsets for {idx.size} pointIndices")
    dense = np.zeros((n_points, 3))
    dense[idx] = off
    return dense


# ----------------------------------------------------------------------------------------------- deforming
def deform(rig: BlendShapeRig, weights, *, vertices=None) -> np.ndarray:
    """Deformed points: weights (S,) -> (V, 3) or (T, S) -> (T, V, 3), in rig order and rig units.

    vertices: optional vertex indices (K,); only those points are computed -> (K, 3) / (T, K, 3).
    In-betweens follow UsdSkel: a shape's sub-shapes (the implicit rest at weight 0, its in-betweens,
    the primary at 1) are interpolated piecewise linearly, and extrapolated linearly from the end segments.
    """
    w = np.asarray(weights, dtype=np.float64)
    single = w.ndim == 1
    w = np.atleast_2d(w)
    if w.ndim != 2 or w.shape[1] != rig.n_shapes:
        raise InputError(f"deform: weights have {w.shape[-1]} columns, rig {rig.mesh_path} has {rig.n_shapes} shapes")
    if not np.all(np.isfinite(w)):
        raise InputError("deform: weights contain NaN or inf")
    if vertices is None:
        idx = slice(None)
    else:
        idx = np.asarray(vertices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < -rig.n_points or idx.max() >= rig.n_points):
            raise InputError(f"deform: vertex indices out of range for {rig.n_points} points of {rig.mesh_path}")
    neutral = rig.neutral[idx]
    n = neutral.shape[0]
    out = np.broadcast_to(neutral.reshape(-1), (w.shape[0], 3 * n)).copy()
    plain = [s for s, name in enumerate(rig.names) if name not in rig.inbetweens]
    if len(plain) == rig.n_shapes:
        out += w @ rig.offsets[:, idx].reshape(rig.n_shapes, -1)
    elif plain:
        out += w[:, plain] @ rig.offsets[plain][:, idx].reshape(len(plain), -1)
    for s, name in enumerate(rig.names):
        if name not in rig.inbetweens:
            continue
        subs = [(0.0, np.zeros(3 * n))] + [(wt, o[idx].reshape(-1)) for wt, o in rig.inbetweens[name]]
        subs.append((1.0, rig.offsets[s][idx].reshape(-1)))
        subs.sort(key=lambda x: x[0])
        ws = np.array([wt for wt, _ in subs])
        offs = np.stack([o for _, o in subs])
        x = w[:, s]
        j = np.clip(np.searchsorted(ws, x, side="right") - 1, 0, ws.size - 2)
        a = (x - ws[j]) / (ws[j + 1] - ws[j])
        sub = np.zeros((x.size, ws.size))
        rows = np.arange(x.size)
        sub[rows, j] = 1.0 - a
        sub[rows, j + 1] += a
        out += sub @ offs
    out = out.reshape(w.shape[0], n, 3)
    return out[0] if single else out


# ----------------------------------------------------------------------------------------- parameter specs
_SPEC = re.compile(r"^(?P<prop>[^\[\]]+?)(?:\[(?P<index>\d+)\])?$")


def parse_attribute_spec(spec: str) -> tuple[Sdf.Path, int | None]:
    """``"/Prim.attr"`` or ``"/Prim.attr[3]"`` -> (property path, element index or None)."""
    m = _SPEC.match(str(spec).strip())
    path = Sdf.Path(m.group("prop")) if m else Sdf.Path()
    if not m or not path.IsPropertyPath():
        raise InputError(f"parameter spec {spec!r} is not '/Prim.attribute' or '/Prim.attribute[index]'")
    return path, (int(m.group("index")) if m.group("index") is not None else None)


def resolve_animation(stage: Usd.Stage, path) -> Usd.Prim | None:
    """The SkelAnimation at ``path`` or bound to it (Skeleton, SkelRoot or skinned mesh); None when unbound.

    InputError when the prim is missing or holds several Skeletons.
    """
    prim = _prim(stage, path, "animation")
    if prim.IsA(UsdSkel.Animation):
        return prim
    if prim.IsA(UsdSkel.Skeleton):
        anim = UsdSkel.BindingAPI(prim).GetInheritedAnimationSource()
        return anim if anim else None
    skel = _find_skeleton(stage, prim)
    anim = UsdSkel.BindingAPI(skel).GetInheritedAnimationSource()
    return anim if anim else None


def _find_skeleton(stage: Usd.Stage, prim: Usd.Prim) -> Usd.Prim:
    if prim.IsA(UsdSkel.Skeleton):
        return prim
    if prim.IsA(UsdGeom.Mesh):
        skel = UsdSkel.BindingAPI(prim).GetInheritedSkeleton()
        if skel:
            return skel.GetPrim()
    skels = [p for p in Usd.PrimRange(prim, Usd.TraverseInstanceProxies()) if p.IsA(UsdSkel.Skeleton)]
    if len(skels) != 1:
        raise InputError(
            f"{stage_label(stage)}: {prim.GetPath()} must hold exactly one Skeleton (found {len(skels)}); "
            "name the SkelAnimation or Skeleton"
        )
    return skels[0]


def _sample_times(attrs: Sequence[Usd.Attribute]) -> np.ndarray:
    times: set[float] = set()
    for a in attrs:
        times.update(a.GetTimeSamples())
    return np.array(sorted(times), dtype=np.float64)


def read_parameters(
    stage: Usd.Stage,
    source,
    *,
    times=None,
    include=None,
    exclude=None,
) -> ParameterTrack:
    """Rig parameters through the composed stage.

    source: a SkelAnimation path (or a Skeleton / SkelRoot / skinned mesh bound to one): columns are its
    ``blendShapes``, values its ``blendShapeWeights``; or a sequence of attribute specs
    (``"/Rig/Ctrl.jawOpen"``, ``"/Rig/Ctrl.values[3]"``) or a mapping {name: spec}.
    times: stage time codes to evaluate (default: the union of authored time samples; with none, one row
    at the stage start time code holding the default value). include/exclude: fnmatch globs on names.
    """
    if isinstance(source, (str, Sdf.Path)) and "." in str(source).rsplit("/", 1)[-1]:
        source = [str(source)]  # one attribute spec
    if isinstance(source, (str, Sdf.Path)):
        names, values, t, sources = _read_animation_weights(stage, source, times)
    else:
        names, values, t, sources = _read_attribute_specs(stage, source, times)
    keep = filter_names(names, include, exclude)
    return ParameterTrack(
        tuple(names[k] for k in keep), values[:, keep], t, tuple(sources[k] for k in keep)
    )


def _read_animation_weights(stage: Usd.Stage, source, times):
    """(names (P,), values (T, P), times (T,), sources (P,)) of the SkelAnimation at or bound to ``source``.

    Columns are its ``blendShapes``; a time without authored weights reads as the rest pose (zeros).
    InputError when nothing is bound, blendShapes is empty, or the weights' length differs at a time.
    """
    where = stage_label(stage)
    anim = resolve_animation(stage, source)
    if anim is None:
        raise InputError(f"{where}: {source} has no SkelAnimation bound (skel:animationSource)")
    skel_anim = UsdSkel.Animation(anim)
    names_attr, weights_attr = skel_anim.GetBlendShapesAttr(), skel_anim.GetBlendShapeWeightsAttr()
    names = tuple(str(n) for n in (names_attr.Get() or []))
    if not names:
        raise InputError(f"{where}: {anim.GetPath()}.blendShapes is empty or unauthored")
    t = _times(stage, [weights_attr], times)
    q = Usd.AttributeQuery(weights_attr)
    values = np.zeros((t.size, len(names)))
    for i, tc in enumerate(t):
        v = q.Get(Usd.TimeCode(tc))
        if v is None:
            v = [0.0] * len(names)  # unauthored weights: the rest pose
        if len(v) != len(names):
            raise InputError(
                f"{where}: {anim.GetPath()}.blendShapeWeights has {len(v)} values at time {tc:g} "
                f"but blendShapes has {len(names)} names"
            )
        values[i] = v
    sources = tuple(f"{anim.GetPath()}.blendShapeWeights[{k}]" for k in range(len(names)))
    return names, values, t, sources


def _read_attribute_specs(stage: Usd.Stage, source, times):
    """(names (P,), values (T, P), times (T,), sources (P,)) of attribute specs: a sequence of specs (each its
    own name) or a mapping {name: spec}. InputError for no specs, missing prims/attributes, non-float values."""
    where = stage_label(stage)
    items = list(source.items()) if isinstance(source, Mapping) else [(str(s), str(s)) for s in source]
    if not items:
        raise InputError("read_parameters: no parameters given")
    parsed = []
    for name, spec in items:
        prop, index = parse_attribute_spec(spec)
        prim = _prim(stage, prop.GetPrimPath(), "parameter")
        attr = prim.GetAttribute(prop.name)
        if not attr:
            raise InputError(f"{where}: attribute {prop} not found (parameter {name})")
        parsed.append((name, spec, attr, index))
    t = _times(stage, [p[2] for p in parsed], times)
    values = np.zeros((t.size, len(parsed)))
    for j, (name, spec, attr, index) in enumerate(parsed):
        q = Usd.AttributeQuery(attr)
        for i, tc in enumerate(t):
            values[i, j] = _scalar(where, attr, index, q.Get(Usd.TimeCode(tc)), tc)
    return tuple(p[0] for p in parsed), values, t, tuple(p[1] for p in parsed)


def _times(stage, attrs, times) -> np.ndarray:
    if times is not None:
        return np.asarray(times, dtype=np.float64).reshape(-1)
    t = _sample_times(attrs)
    return t if t.size else np.array([stage.GetStartTimeCode()], dtype=np.float64)


def _scalar(where, attr, index, value, tc) -> float:
    if value is None:
        raise InputError(f"{where}: {attr.GetPath()} has no value at time {tc:g}")
    if index is None:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise InputError(f"{where}: {attr.GetPath()} is {attr.GetTypeName()}, not a float scalar (use [index])")
    try:
        return float(value[index])
    except (TypeError, IndexError):
        raise InputError(
            f"{where}: {attr.GetPath()}[{index}] does not exist at time {tc:g} ({attr.GetTypeName()})"
        ) from None


# ---------------------------------------------------------------------------------------------- writing
def _check_not_instance_proxy(stage: Usd.Stage, prim: Usd.Prim) -> None:
    if prim.IsInstanceProxy() or prim.IsInPrototype():
        anc = prim
        while anc and not anc.IsInstance():
            anc = anc.GetParent()
        raise InputError(
            f"{stage_label(stage)}: {prim.GetPath()} is under an instance proxy"
            + (f" (instanceable prim {anc.GetPath()})" if anc else "")
            + "; instance proxies cannot be edited: make that prim non-instanceable (instanceable = false)"
            " in a layer of yours, or write to the character's own asset"
        )


@dataclass
class _Write:
    """One property to author: prop path, its value type, entries [(element index or None, track column)],
    n_total the blendShapes count for ``blendShapeWeights`` (None otherwise), attr the composed input
    attribute (None for a SkelAnimation still to be created)."""

    prop: Sdf.Path
    type_name: Sdf.ValueTypeName
    entries: list[tuple[int | None, int]]
    n_total: int | None
    attr: Usd.Attribute | None


def _checked_values(track: ParameterTrack, ranges) -> np.ndarray:
    """(T, P) copy of the track's values clamped to ``ranges``; InputError naming the first NaN/inf."""
    values = track.values.copy()
    if not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        raise InputError(
            f"write_parameters: value of {track.names[bad[1]]} at time {track.times[bad[0]]:g} is NaN or inf"
        )
    for name, (lo, hi) in (ranges or {}).items():
        if name in track.names:
            j = track.names.index(name)
            values[:, j] = np.clip(values[:, j], lo, hi)
    return values


def _weights_write(stage: Usd.Stage, target, track: ParameterTrack, driven, times):
    """(the ``blendShapeWeights`` write for the ``driven`` columns, (path, blendShapes) of a SkelAnimation
    to create or None). InputError for columns that are not blend shapes of the animation; warns when
    input samples between the written times would be hidden."""
    where = stage_label(stage)
    anim_prim, created = _animation_for_write(stage, target)
    if anim_prim is not None:
        _check_not_instance_proxy(stage, anim_prim)
        anim_path = anim_prim.GetPath()
        anim = UsdSkel.Animation(anim_prim)
        names = [str(n) for n in (anim.GetBlendShapesAttr().Get() or [])]
        weights_attr = anim.GetBlendShapeWeightsAttr()
    else:
        (anim_path, names), weights_attr = created, None
    index = {n: i for i, n in enumerate(names)}
    unknown = [n for n in driven if n not in index]
    if unknown:
        raise InputError(f"{where}: parameters {unknown} are neither blend shapes of {anim_path} nor given in specs")
    cols = [(index[n], track.names.index(n)) for n in driven]
    if weights_attr is not None and len(times):
        written = set(times)
        hidden = [s for s in weights_attr.GetTimeSamples() if times[0] <= s <= times[-1] and s not in written]
        if hidden:
            _log.warning(
                "%s: %s.blendShapeWeights has %d input samples between the written times (e.g. %g); the "
                "written samples hide them", where, anim_path, len(hidden), hidden[0],
            )
    write = _Write(anim_path.AppendProperty("blendShapeWeights"), Sdf.ValueTypeNames.FloatArray, cols, len(names),
                   weights_attr)
    return write, created


_SCALAR_TYPES = (Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Double, Sdf.ValueTypeNames.Half)
_ARRAY_TYPES = (Sdf.ValueTypeNames.FloatArray, Sdf.ValueTypeNames.DoubleArray, Sdf.ValueTypeNames.HalfArray)


def _spec_writes(stage: Usd.Stage, track: ParameterTrack, specs: Mapping[str, str]) -> list[_Write]:
    """One write per attribute named in ``specs`` (for the track's columns), its elements grouped.

    InputError for missing prims/attributes, instance proxies, an attribute named both whole and by element,
    and types other than float/double/half scalars (whole) or arrays (by element).
    """
    where = stage_label(stage)
    groups: dict[Sdf.Path, list[tuple[int | None, int]]] = {}
    for name, spec in specs.items():
        if name not in track.names:
            continue
        prop, idx = parse_attribute_spec(spec)
        groups.setdefault(prop, []).append((idx, track.names.index(name)))
    writes = []
    for prop, entries in groups.items():
        prim = _prim(stage, prop.GetPrimPath(), "parameter")
        _check_not_instance_proxy(stage, prim)
        attr = prim.GetAttribute(prop.name)
        if not attr:
            raise InputError(f"{where}: attribute {prop} not found (parameter spec)")
        if any(i is None for i, _ in entries) and len(entries) > 1:
            raise InputError(f"{where}: {prop} is named both whole and by element in specs")
        if attr.GetTypeName() not in (_SCALAR_TYPES if entries[0][0] is None else _ARRAY_TYPES):
            raise InputError(f"{where}: {prop} is {attr.GetTypeName()}, not a float parameter (or float array)")
        writes.append(_Write(prop, attr.GetTypeName(), entries, None, attr))
    return writes


def _samples(where: str, write: _Write, values: np.ndarray, times: list[float]) -> list[tuple[float, object]]:
    """[(time code, value)] for ``write`` at every row of ``values``. Arrays start from the composed input at
    that time (blendShapeWeights: zeros where unauthored) so the elements the track does not drive are kept."""
    prop, cols, n_total = write.prop, write.entries, write.n_total
    if n_total is not None:  # blendShapeWeights: copy undriven channels from the composed input
        q = Usd.AttributeQuery(write.attr) if write.attr else None
        out = []
        for i, t in enumerate(times):
            base = q.Get(Usd.TimeCode(t)) if q is not None else None
            full = np.zeros(n_total, np.float32) if base is None else np.array(base, np.float32)
            if full.size != n_total:
                raise InputError(f"{where}: {prop} has {full.size} values at time {t:g}, blendShapes has {n_total}")
            for k, j in cols:
                full[k] = values[i, j]
            out.append((t, Vt.FloatArray.FromNumpy(full)))
        return out
    if cols[0][0] is None:
        j = cols[0][1]
        return [(t, float(values[i, j])) for i, t in enumerate(times)]
    q = Usd.AttributeQuery(write.attr)
    out = []
    for i, t in enumerate(times):
        base = q.Get(Usd.TimeCode(t))
        if base is None:
            raise InputError(f"{where}: {prop} has no value at time {t:g} to copy elements from")
        arr = np.array(base, dtype=np.float64)
        for k, j in cols:
            if k >= arr.size:
                raise InputError(f"{where}: {prop}[{k}] out of range ({arr.size} elements)")
            arr[k] = values[i, j]
        out.append((t, type(base)(arr.tolist())))
    return out


def write_parameters(
    layer: Sdf.Layer,
    stage: Usd.Stage,
    target,
    track: ParameterTrack,
    *,
    specs: Mapping[str, str] | None = None,
    ranges: Mapping[str, tuple[float, float]] | None = None,
) -> str | None:
    """Write ``track`` as time samples into ``layer`` (Sdf API, one ``Sdf.ChangeBlock``).

    target: a SkelAnimation, or a Skeleton / SkelRoot / skinned mesh; when the character has no
    SkelAnimation, one named ``RetargetAnim`` is defined under its Skeleton (blendShapes = the bound meshes'
    skel:blendShapes) and bound with ``skel:animationSource`` in ``layer``. None writes only ``specs``.
    Columns named in the animation's ``blendShapes`` go into ``blendShapeWeights``; the other entries of the
    array (channels the track does not drive) are copied from the composed ``stage`` at every written time.
    specs: {parameter name: "/Prim.attr" or "/Prim.attr[k]"} for parameters that are not blend shapes.
    ranges: {name: (low, high)} clamps those columns. Times are stage time codes; ``layer`` must be composed
    into the shot without a layer offset. Returns the SkelAnimation path written (or None).
    """
    where = stage_label(stage)
    specs = dict(specs or {})
    values = _checked_values(track, ranges)
    times = [float(t) for t in track.times]

    anim_path, created, writes = None, None, []
    driven = [n for n in track.names if n not in specs]
    if target is not None and driven:
        weights, created = _weights_write(stage, target, track, driven, times)
        anim_path = weights.prop.GetPrimPath()
        writes.append(weights)
    elif driven:
        raise InputError(f"write_parameters: no target given for parameters {driven} and no specs for them")
    writes += _spec_writes(stage, track, specs)

    # Compute every sample from the composed input first, then author them all in one change block.
    samples = [(w.prop, w.type_name, _samples(where, w, values, times)) for w in writes]
    with Sdf.ChangeBlock():
        if created is not None:
            _define_animation(layer, stage, *created)
        for prop, type_name, out in samples:
            prim_spec = Sdf.CreatePrimInLayer(layer, prop.GetPrimPath())
            if not layer.GetAttributeAtPath(prop):
                Sdf.AttributeSpec(prim_spec, prop.name, type_name)
            for t, v in out:
                layer.SetTimeSample(prop, t, v)
    return str(anim_path) if anim_path is not None else None


def _animation_for_write(stage: Usd.Stage, target):
    """(existing SkelAnimation prim, None) or (None, (path to create, blendShapes names))."""
    anim = resolve_animation(stage, target)
    if anim is not None:
        return anim, None
    prim = _prim(stage, target, "character")
    skel = _find_skeleton(stage, prim)
    _check_not_instance_proxy(stage, skel)
    names: list[str] = []
    root = stage.GetPrimAtPath(_skel_root_of(skel) or skel.GetPath())
    for p in Usd.PrimRange(root):
        if p.IsA(UsdGeom.Mesh):
            binding = UsdSkel.BindingAPI(p)
            bound = binding.GetInheritedSkeleton()
            if bound and bound.GetPath() == skel.GetPath():
                for n in binding.GetBlendShapesAttr().Get() or []:
                    if str(n) not in names:
                        names.append(str(n))
    if not names:
        raise InputError(f"{stage_label(stage)}: no mesh bound to {skel.GetPath()} has skel:blendShapes")
    return None, (skel.GetPath().AppendChild(CREATED_ANIMATION_NAME), names)


def _define_animation(layer: Sdf.Layer, stage: Usd.Stage, anim_path: Sdf.Path, names) -> None:
    skel_path = anim_path.GetParentPath()
    anim_spec = Sdf.CreatePrimInLayer(layer, anim_path)
    anim_spec.specifier = Sdf.SpecifierDef
    anim_spec.typeName = "SkelAnimation"
    shapes = Sdf.AttributeSpec(anim_spec, "blendShapes", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
    shapes.default = Vt.TokenArray(list(names))
    skel_spec = Sdf.CreatePrimInLayer(layer, skel_path)
    skel_prim = stage.GetPrimAtPath(skel_path)
    if not skel_prim.HasAPI(UsdSkel.BindingAPI):
        skel_spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["SkelBindingAPI"]))
    rel = skel_spec.relationships.get("skel:animationSource") or Sdf.RelationshipSpec(
        skel_spec, "skel:animationSource", custom=False
    )
    rel.targetPathList.explicitItems = [anim_path]
    _log.info("created SkelAnimation %s bound to %s", anim_path, skel_path)
