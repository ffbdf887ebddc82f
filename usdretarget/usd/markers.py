"""Motion-capture marker sets: ``UsdGeom.Points`` (+ ``MocapMarkersAPI``) <-> numpy.

One marker set is one Points prim: ``points`` time-sampled in a fixed marker order, names in
``mocap:markerNames``, per-frame validity in the time-sampled ``bool[]`` primvar ``primvars:mocap:valid``
(absent means every point is valid). A point cache whose point count varies carries ``ids`` (int64[]) per
frame, each the index into ``mocap:markerNames`` of the point (or, without names, an arbitrary marker id).

Reads go through the composed stage (layer offsets and scales, references and value clips are honoured)
and return stage time codes; points are converted to METERS with the metersPerUnit of the layer that
defines the ``points`` opinion (or an explicit ``scale``). Writes use the Sdf API in one ``Sdf.ChangeBlock``
and never write NaN.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from usdretarget.errors import InputError
from usdretarget.usd.rigs import filter_names, stage_label

__all__ = ["MarkerSet", "read_markers", "write_markers", "defining_meters_per_unit", "VALID_PRIMVAR"]

_log = logging.getLogger("usdretarget.usd.markers")

VALID_PRIMVAR = "primvars:mocap:valid"
NAMES_ATTR = "mocap:markerNames"
RATE_ATTR = "mocap:captureRate"
RIGID_ATTR = "mocap:rigidMarkers"


@dataclass
class MarkerSet:
    """Markers over time.

    names (M,); points (T, M, 3) float64 in meters, invalid entries 0; valid (T, M) bool; times (T,) stage
    time codes; time_codes_per_second of the stage; prim_path of the Points prim; rigid_names (markers moving
    with the skull); capture_rate in frames per second (0 unknown); source: the file it was read from.
    """

    names: tuple[str, ...]
    points: np.ndarray
    valid: np.ndarray
    times: np.ndarray
    time_codes_per_second: float = 24.0
    prim_path: str = ""
    rigid_names: tuple[str, ...] = ()
    capture_rate: float = 0.0
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        self.names = tuple(str(n) for n in self.names)
        self.rigid_names = tuple(str(n) for n in self.rigid_names)
        self.points = np.asarray(self.points, dtype=np.float64)
        self.valid = np.asarray(self.valid, dtype=bool)
        self.times = np.asarray(self.times, dtype=np.float64).reshape(-1)
        t, m = self.times.size, len(self.names)
        if self.points.shape != (t, m, 3) or self.valid.shape != (t, m):
            raise InputError(
                f"MarkerSet {self.prim_path}: points {self.points.shape} / valid {self.valid.shape} do not match "
                f"{t} times x {m} markers"
            )

    @property
    def n_frames(self) -> int:
        return int(self.times.size)

    @property
    def n_markers(self) -> int:
        return len(self.names)

    @property
    def seconds(self) -> np.ndarray:
        """Times in seconds (stage time codes / timeCodesPerSecond)."""
        return self.times / float(self.time_codes_per_second)

    def flatten(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (T, 3M), observed (T, 3M) bool) with X[t, 3m + c]; unobserved entries of X are NaN."""
        obs = np.repeat(self.valid, 3, axis=1)
        x = self.points.reshape(self.n_frames, -1).copy()
        x[~obs] = np.nan
        return x, obs

    def select(self, names: Sequence[str]) -> "MarkerSet":
        """The markers ``names`` in that order (InputError naming unknown ones)."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in index]
        if missing:
            raise InputError(f"{self.source or 'marker set'}: {self.prim_path} has no markers {missing}")
        cols = [index[n] for n in names]
        return replace(
            self,
            names=tuple(names),
            points=self.points[:, cols],
            valid=self.valid[:, cols],
            rigid_names=tuple(n for n in self.rigid_names if n in names),
        )

    def frames(self, rows) -> "MarkerSet":
        """The frames ``rows`` (index array or boolean mask)."""
        return replace(self, points=self.points[rows], valid=self.valid[rows], times=self.times[rows])


# --------------------------------------------------------------------------------------------------- units
def _layer_mpu(layer: Sdf.Layer) -> float | None:
    root = layer.pseudoRoot
    if root.HasInfo(UsdGeom.Tokens.metersPerUnit):
        return float(root.GetInfo(UsdGeom.Tokens.metersPerUnit))
    return None


def defining_meters_per_unit(attr: Usd.Attribute, time: Usd.TimeCode = Usd.TimeCode.EarliestTime()) -> tuple[float, str]:
    """(metersPerUnit, layer identifier) of the layer holding the strongest value opinion of ``attr``.

    Falls back to the layers of the prim's stack, then to the stage (root layer) value, when the defining
    layer authors no metersPerUnit.
    """
    for spec in attr.GetPropertyStack(time):
        if spec.HasDefaultValue() or spec.layer.GetNumTimeSamplesForPath(spec.path) > 0:
            mpu = _layer_mpu(spec.layer)
            if mpu is not None:
                return mpu, spec.layer.identifier
            break
    for spec in attr.GetPrim().GetPrimStack():
        mpu = _layer_mpu(spec.layer)
        if mpu is not None:
            return mpu, spec.layer.identifier
    stage = attr.GetStage()
    return float(UsdGeom.GetStageMetersPerUnit(stage)), stage.GetRootLayer().identifier


# -------------------------------------------------------------------------------------------------- reading
def _token_list(where, prim, name) -> tuple[str, ...] | None:
    attr = prim.GetAttribute(name)
    if not attr or not attr.HasAuthoredValue():
        return None
    value = attr.Get()
    if attr.GetTypeName() not in (Sdf.ValueTypeNames.TokenArray, Sdf.ValueTypeNames.StringArray):
        raise InputError(f"{where}: {attr.GetPath()} is {attr.GetTypeName()}, expected token[]")
    return tuple(str(v) for v in value)


def _world_matrices(stage, prim, times) -> np.ndarray:
    """(T, 4, 4) local-to-world matrices (row-vector convention, p' = [p, 1] @ M)."""
    xf = UsdGeom.Xformable(prim)
    varying = False
    p = prim
    while p and not p.IsPseudoRoot():
        x = UsdGeom.Xformable(p)
        if x and x.TransformMightBeTimeVarying():
            varying = True
            break
        p = p.GetParent()
    if not varying:
        m = np.array(xf.ComputeLocalToWorldTransform(Usd.TimeCode(float(times[0]) if len(times) else 0.0)))
        return np.broadcast_to(m, (len(times), 4, 4))
    cache = UsdGeom.XformCache()
    out = np.empty((len(times), 4, 4))
    for i, t in enumerate(times):
        cache.SetTime(Usd.TimeCode(float(t)))
        out[i] = np.array(cache.GetLocalToWorldTransform(prim))
    return out


def _as_points(value, empty: np.ndarray) -> np.ndarray:
    """A Vt vec3 array as an (n, 3) numpy array (no copy for float arrays)."""
    return empty if value is None else np.asarray(value).reshape(-1, 3)


def _apply(points: np.ndarray, mats: np.ndarray) -> np.ndarray:
    """points (T, M, 3) through matrices (T, 4, 4), row-vector convention."""
    return np.einsum("tmi,tij->tmj", points, mats[:, :3, :3]) + mats[:, None, 3, :3]


def _points_attribute(stage: Usd.Stage, prim_path) -> tuple[Usd.Prim, Usd.Attribute]:
    """(Points prim, its authored ``points`` attribute of a vec3 array type); InputError otherwise."""
    where = stage_label(stage)
    prim = stage.GetPrimAtPath(Sdf.Path(str(prim_path)))
    if not prim:
        raise InputError(f"{where}: marker prim {prim_path} not found")
    if not prim.IsA(UsdGeom.PointBased):
        raise InputError(f"{where}: marker prim {prim_path} is a {prim.GetTypeName() or 'typeless prim'}, expected Points")
    attr = prim.GetAttribute(UsdGeom.Tokens.points)
    if not attr or not attr.HasAuthoredValue():
        raise InputError(f"{where}: {prim_path}.points is missing")
    if attr.GetTypeName().cppTypeName not in ("VtArray<GfVec3f>", "VtArray<GfVec3d>", "VtArray<GfVec3h>"):
        raise InputError(f"{where}: {prim_path}.points is {attr.GetTypeName()}, expected point3f[]")
    return prim, attr


def _evaluation_times(where: str, prim_path, attr: Usd.Attribute, times) -> np.ndarray:
    """(T,) stage time codes to read: ``times`` as given, else the time samples of ``points`` (none: InputError)."""
    if times is None:
        sample_times = np.asarray(attr.GetTimeSamples(), dtype=np.float64)
        if sample_times.size == 0:
            raise InputError(f"{where}: {prim_path}.points has no time samples (a marker set is animated)")
        return sample_times
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size == 0:
        raise InputError(f"read_markers: no times given for {prim_path}")
    return t


def _read_validity(where: str, prim: Usd.Prim, times: np.ndarray, counts: np.ndarray) -> list[np.ndarray]:
    """Per time code ``times[i]`` the (counts[i],) bool validity of the points, from ``primvars:mocap:valid``.

    Unauthored primvar (or no sample at a time): every point valid. InputError when the primvar is not bool[]
    or its size differs from the point count at a time.
    """
    attr = prim.GetAttribute(VALID_PRIMVAR)
    if not attr or not attr.HasAuthoredValue():
        return [np.ones(n, bool) for n in counts]
    if attr.GetTypeName() != Sdf.ValueTypeNames.BoolArray:
        raise InputError(f"{where}: {attr.GetPath()} is {attr.GetTypeName()}, expected bool[]")
    query = Usd.AttributeQuery(attr)
    out = []
    for i, tc in enumerate(times):
        v = query.Get(Usd.TimeCode(float(tc)))
        v = np.ones(counts[i], bool) if v is None else np.asarray(v, dtype=bool)
        if v.size != counts[i]:
            raise InputError(f"{where}: {attr.GetPath()} has {v.size} entries at time {tc:g} for {counts[i]} points")
        out.append(v)
    return out


def _read_ids(where: str, prim_path, prim: Usd.Prim, times: np.ndarray, counts: np.ndarray) -> list[np.ndarray] | None:
    """Per time code the (counts[i],) int64 ``ids`` of the points; None when ``ids`` is unauthored.

    No sample at a time reads as no ids; InputError when the size differs from the point count at a time.
    """
    attr = prim.GetAttribute(UsdGeom.Tokens.ids)
    if not attr or not attr.HasAuthoredValue():
        return None
    query = Usd.AttributeQuery(attr)
    out = []
    for i, tc in enumerate(times):
        ids = query.Get(Usd.TimeCode(float(tc)))
        ids = np.zeros(0, np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
        if ids.size != counts[i]:
            raise InputError(
                f"{where}: {prim_path}.ids has {ids.size} entries at time {tc:g} for {counts[i]} points"
            )
        out.append(ids)
    return out


def _read_samples(where, prim_path, prim, attr, times):
    """Per time code the raw samples: ([points (n_i, 3)], [valid (n_i,) bool], [ids (n_i,) int64] or None).

    Points are in the values' own units and space (a frame without a sample has no points).
    """
    query = Usd.AttributeQuery(attr)
    empty = np.zeros((0, 3), np.float32)
    raw_points = [_as_points(query.Get(Usd.TimeCode(float(tc))), empty) for tc in times]
    counts = np.array([len(p) for p in raw_points])
    return raw_points, _read_validity(where, prim, times, counts), _read_ids(where, prim_path, prim, times, counts)


def _place_by_ids(where, prim_path, names, times, raw_points, raw_valid, raw_ids):
    """(names (M,), points (T, M, 3), valid (T, M)) from per-frame point lists keyed by ``ids``.

    With ``names`` each id indexes them (InputError outside); without, markers are the ids seen (``id<k>``).
    A marker absent at a frame is invalid there; an id repeated within a frame is an InputError.
    """
    all_ids = np.unique(np.concatenate(raw_ids)) if raw_ids else np.zeros(0, np.int64)
    if names is None:
        names = tuple(f"id{i}" for i in all_ids)
        slot = {int(i): k for k, i in enumerate(all_ids)}
    else:
        bad = all_ids[(all_ids < 0) | (all_ids >= len(names))]
        if bad.size:
            raise InputError(
                f"{where}: {prim_path}.ids holds {bad[:5].tolist()} outside mocap:markerNames ({len(names)} names)"
            )
        slot = {i: i for i in range(len(names))}
    m = len(names)
    points = np.zeros((times.size, m, 3))
    valid = np.zeros((times.size, m), bool)
    for i, (pts, v, ids) in enumerate(zip(raw_points, raw_valid, raw_ids)):
        cols = np.array([slot[int(k)] for k in ids], dtype=np.int64)
        if np.unique(cols).size != cols.size:
            raise InputError(f"{where}: {prim_path}.ids repeats an id at time {times[i]:g}")
        points[i, cols] = pts
        valid[i, cols] = v
    return names, points, valid


def _stack_fixed(where, prim_path, names, times, raw_points, raw_valid):
    """(names (M,), points (T, M, 3), valid (T, M)) from per-frame point lists in a fixed marker order.

    InputError when the point count changes over time or differs from the number of ``names``; without
    names, markers are named ``m0..``.
    """
    counts = np.array([len(p) for p in raw_points])
    if np.any(counts != counts[0]):
        first = int(np.argmax(counts != counts[0]))
        raise InputError(
            f"{where}: {prim_path}.points has {len(raw_points[0])} points at time {times[0]:g} but "
            f"{len(raw_points[first])} at time {times[first]:g}, and no ids to map them onto markers"
        )
    m = int(counts[0])
    if names is None:
        _log.warning("%s: %s has no %s; naming markers m0..m%d", where, prim_path, NAMES_ATTR, m - 1)
        names = tuple(f"m{i}" for i in range(m))
    elif len(names) != m:
        raise InputError(f"{where}: {prim_path} has {m} points but {len(names)} mocap:markerNames")
    return names, np.stack(raw_points).astype(np.float64), np.stack(raw_valid)


def _check_finite(where, prim_path, names, times, points, valid) -> None:
    """InputError naming the first valid point holding NaN/inf; then, in place, valid &= finite, invalid -> 0."""
    finite = np.isfinite(points).all(axis=2)
    bad = valid & ~finite
    if bad.any():
        f, k = np.argwhere(bad)[0]
        raise InputError(
            f"{where}: {prim_path}.points holds NaN/inf for marker {names[k]} at time {times[f]:g} "
            f"(mark it invalid in {VALID_PRIMVAR} instead)"
        )
    valid &= finite
    points[~valid] = 0.0


def _frame_matrices(stage, prim_path, prim, times, relative_to) -> np.ndarray:
    """(T, 4, 4) from the Points prim's local space to world space, or to ``relative_to``'s local space.

    Warns when the matrices scale (their units are taken to be the defining layer's).
    """
    where = stage_label(stage)
    mats = _world_matrices(stage, prim, times)
    if relative_to is not None:
        head = stage.GetPrimAtPath(Sdf.Path(str(relative_to)))
        if not head or not head.IsA(UsdGeom.Xformable):
            raise InputError(f"{where}: head prim {relative_to} not found or not transformable")
        inv = np.linalg.inv(_world_matrices(stage, head, times))
        mats = np.einsum("tij,tjk->tik", mats, inv)
    det = np.linalg.det(mats[:, :3, :3])
    if np.any(np.abs(np.abs(det) - 1.0) > 1e-4):
        _log.warning(
            "%s: the transforms above %s scale its points (by up to %g); points are taken in the units of "
            "the layer defining them: pass scale= if the transform already converts units",
            where, prim_path, float(np.cbrt(np.abs(det)).max()),
        )
    return mats


def _meters_per_unit(where, prim_path, attr, scale) -> float:
    """Meters per unit of the ``points`` values: ``scale`` (positive, else InputError) or the defining layer's."""
    if scale is None:
        mpu, layer_id = defining_meters_per_unit(attr)
        _log.debug("%s: %s.points in units of %g m (from %s)", where, prim_path, mpu, layer_id)
        return mpu
    mpu = float(scale)
    if not np.isfinite(mpu) or mpu <= 0:
        raise InputError(f"read_markers: scale must be a positive number of meters per unit, got {scale!r}")
    return mpu


def read_markers(
    stage: Usd.Stage,
    prim_path,
    *,
    relative_to=None,
    scale: float | None = None,
    times=None,
    include=None,
    exclude=None,
    world: bool = True,
) -> MarkerSet:
    """Read the marker set at ``prim_path`` through the composed stage.

    relative_to: path of a prim (the head); points are expressed in its local frame at every frame.
    Otherwise points are in world space (``world=False``: the Points prim's local space).
    scale: meters per unit of the points values; default: the defining layer's metersPerUnit.
    times: stage time codes to evaluate (default: the time samples of ``points``).
    include/exclude: fnmatch globs on marker names.
    Errors (InputError naming file, prim, attribute and frame): missing prim or points, wrong types, no time
    samples, point count changing without ``ids``, NaN/inf in valid points, validity of the wrong size.
    """
    where = stage_label(stage)
    prim, attr = _points_attribute(stage, prim_path)
    t = _evaluation_times(where, prim_path, attr, times)
    names = _token_list(where, prim, NAMES_ATTR)
    rigid = _token_list(where, prim, RIGID_ATTR) or ()

    raw_points, raw_valid, raw_ids = _read_samples(where, prim_path, prim, attr, t)
    if raw_ids is not None:
        names, points, valid = _place_by_ids(where, prim_path, names, t, raw_points, raw_valid, raw_ids)
    else:
        names, points, valid = _stack_fixed(where, prim_path, names, t, raw_points, raw_valid)
    _check_finite(where, prim_path, names, t, points, valid)

    if world or relative_to is not None:
        mats = _frame_matrices(stage, prim_path, prim, t, relative_to)
        if not np.allclose(mats, np.eye(4)):
            points = _apply(points, mats)
            points[~valid] = 0.0
    points *= _meters_per_unit(where, prim_path, attr, scale)

    rate_attr = prim.GetAttribute(RATE_ATTR)
    rate = float(rate_attr.Get()) if rate_attr and rate_attr.HasAuthoredValue() else 0.0
    ms = MarkerSet(
        names=names,
        points=points,
        valid=valid,
        times=t,
        time_codes_per_second=float(stage.GetTimeCodesPerSecond()),
        prim_path=str(prim.GetPath()),
        rigid_names=tuple(n for n in rigid if n in names),
        capture_rate=rate,
        source=where,
    )
    unknown_rigid = [n for n in rigid if n not in names]
    if unknown_rigid:
        raise InputError(f"{where}: {prim_path}.{RIGID_ATTR} names unknown markers {unknown_rigid}")
    if include is not None or exclude is not None:
        keep = filter_names(ms.names, include, exclude)
        ms = ms.select([ms.names[k] for k in keep])
    return ms


# -------------------------------------------------------------------------------------------------- writing
def _fill_invalid(points: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Invalid entries take the marker's last valid value (0 before its first valid frame)."""
    t, m = valid.shape
    idx = np.where(valid, np.arange(t)[:, None], -1)
    np.maximum.accumulate(idx, axis=0, out=idx)
    out = points[np.clip(idx, 0, None), np.arange(m)[None, :]]
    out[idx < 0] = 0.0
    return out


def write_markers(layer: Sdf.Layer, prim_path, marker_set: MarkerSet, *, meters_per_unit: float) -> None:
    """Author ``marker_set`` as a Points prim with MocapMarkersAPI in ``layer`` (Sdf API, one ChangeBlock).

    Points are written in units of ``meters_per_unit`` (InputError if the layer authors a different
    metersPerUnit). Invalid points are written as the marker's last valid value (or 0) with valid False;
    no NaN is written. Times are written as given (the layer must be composed without a layer offset).
    """
    mpu = float(meters_per_unit)
    if not np.isfinite(mpu) or mpu <= 0:
        raise InputError(f"write_markers: meters_per_unit must be positive, got {meters_per_unit!r}")
    authored = _layer_mpu(layer)
    if authored is not None and not np.isclose(authored, mpu):
        raise InputError(
            f"{layer.identifier}: layer metersPerUnit is {authored:g}, write_markers was asked for {mpu:g}"
        )
    ms = marker_set
    finite = np.isfinite(ms.points).all(axis=2)
    bad = ms.valid & ~finite
    if bad.any():
        f, k = np.argwhere(bad)[0]
        raise InputError(f"write_markers: marker {ms.names[k]} is NaN/inf at time {ms.times[f]:g} but valid")
    valid = ms.valid & finite
    pts = np.where(valid[..., None], ms.points, 0.0)
    pts = (_fill_invalid(pts, valid) / mpu).astype(np.float32)
    path = Sdf.Path(str(prim_path))
    new_ancestors = [p for p in path.GetParentPath().GetPrefixes() if not layer.GetPrimAtPath(p)]
    with Sdf.ChangeBlock():
        spec = Sdf.CreatePrimInLayer(layer, path)
        spec.specifier = Sdf.SpecifierDef
        spec.typeName = "Points"
        for ancestor in new_ancestors:  # typeless defs: defined (traversable) without imposing a type
            layer.GetPrimAtPath(ancestor).specifier = Sdf.SpecifierDef
        spec.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["MocapMarkersAPI"]))
        for name, type_name, value in (
            (NAMES_ATTR, Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(list(ms.names))),
            (RIGID_ATTR, Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(list(ms.rigid_names))),
            (RATE_ATTR, Sdf.ValueTypeNames.Double, float(ms.capture_rate)),
        ):
            a = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform)
            a.default = value
        p_attr = spec.attributes.get("points") or Sdf.AttributeSpec(spec, "points", Sdf.ValueTypeNames.Point3fArray)
        v_attr = spec.attributes.get(VALID_PRIMVAR) or Sdf.AttributeSpec(spec, VALID_PRIMVAR, Sdf.ValueTypeNames.BoolArray)
        v_attr.SetInfo(UsdGeom.Tokens.interpolation, UsdGeom.Tokens.vertex)
        e_attr = spec.attributes.get("extent") or Sdf.AttributeSpec(spec, "extent", Sdf.ValueTypeNames.Float3Array)
        for attr_spec in (p_attr, v_attr, e_attr):
            for old in layer.ListTimeSamplesForPath(attr_spec.path):
                layer.EraseTimeSample(attr_spec.path, old)
        for i, tc in enumerate(ms.times):
            tc = float(tc)
            layer.SetTimeSample(p_attr.path, tc, Vt.Vec3fArray.FromNumpy(pts[i]))
            layer.SetTimeSample(v_attr.path, tc, Vt.BoolArray(valid[i].tolist()))
            frame = pts[i][valid[i]] if valid[i].any() else pts[i]
            lo, hi = (frame.min(axis=0), frame.max(axis=0)) if frame.size else (np.zeros(3), np.zeros(3))
            layer.SetTimeSample(e_attr.path, tc, Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]))
