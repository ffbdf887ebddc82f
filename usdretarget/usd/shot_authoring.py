"""Authoring the layers of a shot: the building blocks the shot builders share.

The sample shot (:mod:`usdretarget.sample_stages.generate`) and the real-data shot
(:func:`usdretarget.realdata.build_real_shot`) both write a root layer over a handful of sublayers (actor markers,
character, correspondences, graph). The USD authoring they need lives here, one job per function, so neither
builder imports ``pxr`` and nothing is written twice:

* layers: :func:`create_layer` (new file with the shot's unit and time metadata), :func:`set_time_range`,
  :func:`define_prim`, :func:`set_default_prim`, :func:`compose_root_layer`, :func:`save_layer`;
* characters: :func:`define_skel_animation`, :func:`add_float_control`, :func:`write_animation_samples`,
  :func:`add_reference`, and, for a character built from scratch, :func:`define_skel_root`,
  :func:`define_skeleton`, :func:`define_blend_shape_mesh`;
* captures: :func:`define_marker_points` (a small readable marker set through the Usd API; large captures
  go through :func:`usdretarget.usd.markers.write_markers`, the Sdf bulk writer);
* correspondences: :func:`define_label` (a ``RetargetLabel`` pair) and :func:`define_unlabeled_source`
  (a ``RetargetUnlabeledSource`` range);
* edits: :func:`remove_prim`, :func:`remove_property`.

Conventions: every time is a stage time code of the layer being written (no layer offset is applied);
lengths are in the layer's units (its ``metersPerUnit``); blend-shape weights are unitless. Calls that write the
same spec twice keep the last value; a layer file that exists is replaced by :func:`create_layer`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

LABEL_TYPE = "RetargetLabel"
UNLABELED_SOURCE_TYPE = "RetargetUnlabeledSource"


# ------------------------------------------------------------------------------------------------ layers
def create_layer(path: str | Path, *, documentation: str, meters_per_unit: float, time_codes_per_second: float,
                 frames_per_second: float | None = None, up_axis: str = "Y") -> Usd.Stage:
    """A new stage on a new layer file at ``path`` (an existing file is deleted first) with the shot metadata.

    Authors, in this order, ``metersPerUnit`` (meters per scene unit), ``upAxis`` (``"Y"`` or ``"Z"``),
    ``timeCodesPerSecond`` and ``framesPerSecond`` (default: ``time_codes_per_second``) and the layer's ``doc``.
    The format follows the suffix (``.usda`` text, ``.usdc`` crate). Nothing is saved until :func:`save_layer`.
    """
    path = Path(path)
    if path.exists():
        path.unlink()
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    UsdGeom.SetStageUpAxis(stage, up_axis)
    stage.SetTimeCodesPerSecond(float(time_codes_per_second))
    stage.SetFramesPerSecond(float(time_codes_per_second if frames_per_second is None else frames_per_second))
    stage.GetRootLayer().documentation = documentation
    return stage


def set_time_range(stage: Usd.Stage, start: float, end: float) -> None:
    """Author the root layer's ``startTimeCode`` / ``endTimeCode`` (stage time codes, inclusive)."""
    stage.SetStartTimeCode(float(start))
    stage.SetEndTimeCode(float(end))


def define_prim(stage: Usd.Stage, path: str, type_name: str = "", *, default_prim: bool = False) -> Usd.Prim:
    """``def`` a prim of ``type_name`` at ``path`` (ancestors as typeless defs); with ``default_prim`` it becomes
    the layer's ``defaultPrim`` (a root prim only)."""
    prim = stage.DefinePrim(path, type_name)
    if default_prim:
        stage.SetDefaultPrim(prim)
    return prim


def set_default_prim(stage: Usd.Stage, path: str) -> None:
    """Make the existing root prim at ``path`` the layer's ``defaultPrim``."""
    stage.SetDefaultPrim(stage.GetPrimAtPath(path))


def compose_root_layer(stage: Usd.Stage, sublayers: Sequence[str], *, default_prim: str | None = None,
                       custom_layer_data: Mapping | None = None) -> None:
    """Make ``stage``'s layer a shot root: ``subLayerPaths`` (strongest first, as authored, usually ``./x.usda``),
    ``defaultPrim`` by name (the prim need not be in this layer; a leading ``/`` is dropped) and
    ``customLayerData`` (a dictionary of plain values)."""
    layer = stage.GetRootLayer()
    if default_prim is not None:
        layer.defaultPrim = default_prim.strip("/")
    layer.subLayerPaths = list(sublayers)
    if custom_layer_data is not None:
        layer.customLayerData = dict(custom_layer_data)


def save_layer(stage: Usd.Stage) -> Path:
    """Save the stage's root layer to its file; returns the file path."""
    layer = stage.GetRootLayer()
    layer.Save()
    return Path(layer.realPath)


# ------------------------------------------------------------------------------------------------ characters
def define_skel_animation(stage: Usd.Stage, path: str, blend_shapes: Sequence[str], *, joints: Sequence[str] = (),
                          default_weights: Sequence[float] | None = None,
                          documentation: str | None = None) -> UsdSkel.Animation:
    """Define a ``SkelAnimation`` at ``path`` with ``blendShapes`` = ``blend_shapes`` (B names, in order).

    ``joints`` (J names) also authors rest transforms for them: zero ``translations``, identity ``rotations``,
    unit ``scales`` (J entries each). ``default_weights`` (B,) is the weights' default value (none: no default,
    the attribute is created empty). Time samples come from :func:`write_animation_samples`.
    """
    anim = UsdSkel.Animation.Define(stage, path)
    if joints:
        n = len(joints)
        anim.CreateJointsAttr(Vt.TokenArray(list(joints)))
        anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0)] * n))
        anim.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)] * n))
        anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)] * n))
    anim.CreateBlendShapesAttr(Vt.TokenArray(list(blend_shapes)))
    if default_weights is None:
        anim.CreateBlendShapeWeightsAttr()
    else:
        anim.CreateBlendShapeWeightsAttr(Vt.FloatArray([float(w) for w in default_weights]))
    if documentation is not None:
        anim.GetPrim().SetDocumentation(documentation)
    return anim


def add_float_control(stage: Usd.Stage, prim_path: str, name: str, *, default: float = 0.0, units: str | None = None,
                      documentation: str | None = None) -> Usd.Attribute:
    """A custom ``float`` rig control ``name`` on the prim at ``prim_path`` (e.g. a jaw rotation), with a default
    value, its ``units`` in ``customData`` (e.g. ``"degrees"``) and documentation."""
    attr = stage.GetPrimAtPath(prim_path).CreateAttribute(name, Sdf.ValueTypeNames.Float)
    attr.Set(float(default))
    if units is not None:
        attr.SetCustomDataByKey("units", units)
    if documentation is not None:
        attr.SetDocumentation(documentation)
    return attr


def write_animation_samples(stage: Usd.Stage, anim_path: str, times, weights, *,
                            controls: Mapping[str, np.ndarray] | None = None) -> None:
    """Time samples on the SkelAnimation at ``anim_path``: ``blendShapeWeights`` = ``weights[i]`` at ``times[i]``.

    times (T,) stage time codes; weights (T, B) in the animation's ``blendShapes`` order, written as float32;
    ``controls`` maps a float attribute of the prim (see :func:`add_float_control`) to its (T,) values at the same
    times. Values are written as given (round them before if the file should stay short).
    """
    prim = stage.GetPrimAtPath(anim_path)
    weights_attr = UsdSkel.Animation(prim).GetBlendShapeWeightsAttr()
    rows = np.asarray(weights, dtype=np.float32)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    if rows.ndim != 2 or rows.shape[0] != times.size:
        raise ValueError(f"write_animation_samples: weights {rows.shape} do not match {times.size} times")
    for t, row in zip(times, rows):
        weights_attr.Set(Vt.FloatArray.FromNumpy(row), Usd.TimeCode(float(t)))
    for name, values in (controls or {}).items():
        attr = prim.GetAttribute(name)
        for t, v in zip(times, np.asarray(values, dtype=np.float64).reshape(-1)):
            attr.Set(float(v), Usd.TimeCode(float(t)))


def add_reference(stage: Usd.Stage, prim_path: str, asset_path: str, target_prim: str | None = None) -> None:
    """Reference ``target_prim`` (default: the asset's defaultPrim) of the layer ``asset_path`` (as authored,
    relative to this layer's file) onto the prim at ``prim_path``."""
    ref = Sdf.Reference(asset_path, Sdf.Path(target_prim)) if target_prim else Sdf.Reference(asset_path)
    stage.GetPrimAtPath(prim_path).GetReferences().AddReference(ref)


def define_skel_root(stage: Usd.Stage, path: str, *, translate: Sequence[float] | None = None) -> Usd.Prim:
    """Define a ``SkelRoot`` at ``path``, placed at ``translate`` (x, y, z in layer units) if given."""
    root = UsdSkel.Root.Define(stage, path)
    if translate is not None:
        UsdGeom.XformCommonAPI(root.GetPrim()).SetTranslate(Gf.Vec3d(*map(float, translate)))
    return root.GetPrim()


def define_skeleton(stage: Usd.Stage, path: str, joints: Sequence[str], *,
                    animation_source: str | None = None) -> Usd.Prim:
    """Define a ``Skeleton`` at ``path`` with ``joints`` (J names), identity bind and rest transforms, and its
    ``skel:animationSource`` relationship to the SkelAnimation at ``animation_source`` if given."""
    skel = UsdSkel.Skeleton.Define(stage, path)
    n = len(joints)
    skel.CreateJointsAttr(Vt.TokenArray(list(joints)))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)] * n))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)] * n))
    if animation_source is not None:
        UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([Sdf.Path(animation_source)])
    return skel.GetPrim()


def define_blend_shape_mesh(stage: Usd.Stage, path: str, *, skeleton: str, points: np.ndarray,
                            face_vertex_counts: Sequence[int], face_vertex_indices: Sequence[int],
                            blend_shapes: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> Usd.Prim:
    """Define a polygon ``Mesh`` at ``path`` bound rigidly to the skeleton's first joint, with blend shapes.

    points (P, 3) in layer units (written as float32, no subdivision); ``blend_shapes`` maps each name, in order,
    to (point indices (K,), offsets (K, 3) in layer units), each a ``BlendShape`` child named after it, listed in
    ``skel:blendShapes`` and bound through ``skel:blendShapeTargets``.
    """
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray([int(c) for c in face_vertex_counts]))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([int(i) for i in face_vertex_indices]))
    mesh.CreateSubdivisionSchemeAttr("none")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([Sdf.Path(skeleton)])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))
    targets = []
    for name, (indices, offsets) in blend_shapes.items():
        shape = UsdSkel.BlendShape.Define(stage, f"{path}/{name}")
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(offsets, dtype=np.float32)))
        shape.CreatePointIndicesAttr(Vt.IntArray([int(i) for i in indices]))
        targets.append(shape.GetPath())
    binding.CreateBlendShapesAttr(Vt.TokenArray(list(blend_shapes)))
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    return mesh.GetPrim()


# ------------------------------------------------------------------------------------------------ captures
def define_marker_points(stage: Usd.Stage, path: str, *, names: Sequence[str], points: np.ndarray,
                         valid: np.ndarray, times, capture_rate: float, rigid_names: Sequence[str] = (),
                         width: float | None = None) -> Usd.Prim:
    """A marker set as a ``Points`` prim with ``MocapMarkersAPI``, written sample by sample with the Usd API.

    names (M,) the fixed marker order; points (T, M, 3) in layer units, finite everywhere (an invalid point holds
    a placeholder value, never NaN); valid (T, M) bool as the ``primvars:mocap:valid`` vertex primvar;
    times (T,) stage time codes; capture_rate in Hz; ``width`` a constant display width in layer units. No extent
    is authored: this is for small readable files. Large captures: :func:`usdretarget.usd.markers.write_markers`.
    """
    pts = np.asarray(points, dtype=np.float32)
    ok = np.asarray(valid, dtype=bool)
    if not np.isfinite(pts).all():
        raise ValueError("define_marker_points: points must be finite (no NaN/inf is written)")
    geom = UsdGeom.Points.Define(stage, path)
    prim = geom.GetPrim()
    prim.AddAppliedSchema("MocapMarkersAPI")
    uniform = Sdf.VariabilityUniform
    prim.CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray, variability=uniform).Set(
        Vt.TokenArray(list(names)))
    prim.CreateAttribute("mocap:captureRate", Sdf.ValueTypeNames.Double, variability=uniform).Set(float(capture_rate))
    prim.CreateAttribute("mocap:rigidMarkers", Sdf.ValueTypeNames.TokenArray, variability=uniform).Set(
        Vt.TokenArray(list(rigid_names)))
    if width is not None:
        geom.CreateWidthsAttr(Vt.FloatArray([float(width)])).SetMetadata("interpolation", "constant")
    pts_attr = geom.CreatePointsAttr()
    valid_attr = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(
        "mocap:valid", Sdf.ValueTypeNames.BoolArray, UsdGeom.Tokens.vertex).GetAttr()
    with Sdf.ChangeBlock():
        for i, t in enumerate(np.asarray(times, dtype=np.float64).reshape(-1)):
            tc = Usd.TimeCode(float(t))
            pts_attr.Set(Vt.Vec3fArray.FromNumpy(pts[i]), tc)
            valid_attr.Set(Vt.BoolArray(ok[i].tolist()), tc)
    return prim


# ------------------------------------------------------------------------------------------------ correspondences
def define_label(stage: Usd.Stage, path: str, *, source: str, source_time: float, pose_animation: str,
                 pose_time: float, custom_data: Mapping | None = None) -> Usd.Prim:
    """A ``RetargetLabel`` pair: the ``source`` prim (a marker set) at ``source_time`` corresponds to the
    ``pose_animation`` SkelAnimation at ``pose_time``; both times are ``timecode`` values (stage time codes of the
    layer they are read through, so reference offsets apply). ``custom_data`` goes in the prim's customData."""
    prim = stage.DefinePrim(path, LABEL_TYPE)
    prim.CreateRelationship("source").SetTargets([Sdf.Path(source)])
    prim.CreateAttribute("sourceTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(float(source_time)))
    prim.CreateRelationship("poseAnimation").SetTargets([Sdf.Path(pose_animation)])
    prim.CreateAttribute("poseTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(float(pose_time)))
    for key, value in (custom_data or {}).items():
        prim.SetCustomDataByKey(key, value)
    return prim


def define_unlabeled_source(stage: Usd.Stage, path: str, *, source: str, start_time: float | None = None,
                            end_time: float | None = None, sample_count: int = 0) -> Usd.Prim:
    """A ``RetargetUnlabeledSource``: the ``source`` prim (markers or character animation) over
    [``start_time``, ``end_time``] (stage time codes, inclusive; unset: all its samples), ``sample_count`` frames
    drawn from it (0: all)."""
    prim = stage.DefinePrim(path, UNLABELED_SOURCE_TYPE)
    prim.CreateRelationship("source").SetTargets([Sdf.Path(source)])
    if start_time is not None:
        prim.CreateAttribute("startTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(float(start_time)))
    if end_time is not None:
        prim.CreateAttribute("endTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(float(end_time)))
    prim.CreateAttribute("sampleCount", Sdf.ValueTypeNames.Int).Set(int(sample_count))
    return prim


# ------------------------------------------------------------------------------------------------ edits
def remove_prim(stage: Usd.Stage, path: str) -> bool:
    """Remove the prim spec at ``path`` (and its children) from the stage's edit target; True if it was there."""
    return bool(stage.RemovePrim(path))


def remove_property(stage: Usd.Stage, prim_path: str, name: str) -> bool:
    """Remove the property spec ``name`` of the prim at ``prim_path`` from the edit target; True if removed."""
    return bool(stage.GetPrimAtPath(prim_path).RemoveProperty(name))


__all__ = [
    "LABEL_TYPE", "UNLABELED_SOURCE_TYPE", "add_float_control", "add_reference", "compose_root_layer",
    "create_layer", "define_blend_shape_mesh", "define_label", "define_marker_points", "define_prim",
    "define_skel_animation", "define_skel_root", "define_skeleton", "define_unlabeled_source", "remove_prim",
    "remove_property", "save_layer", "set_default_prim", "set_time_range", "write_animation_samples",
]
