"""Capture files into USD layers: a Live Link Face take as a SkelAnimation, a marker capture as a marker set.

Every layer is built with the Sdf API inside an ``Sdf.ChangeBlock`` and saved atomically (export to a temporary
file beside the output, then rename), so a failed or killed import never leaves a partial file. An existing
file at the output path is replaced only when an importer of usdretarget wrote it (:func:`is_import_layer`: the
stamp ``customLayerData["usdretarget"]["generator"] = "usdretarget <version> import-llf|import-c3d"``), or with
``force``; a read-only file never. The parsing itself lives in :mod:`usdretarget.io` (no USD there).

Live Link Face take layer (defaultPrim = the SkelRoot)::

    def SkelRoot "<name>"
        def Skeleton "Skel"            joints ["root"], skel:animationSource -> Anim
        def SkelAnimation "Anim"
            uniform token[] blendShapes            52 camelCase ARKit names
            float[] blendShapeWeights.timeSamples  valid rows only (no samples in tracking gaps)
            bool retarget:valid.timeSamples         every row (False where tracking was lost)
            float liveLinkFace:headYaw ... rightEyeRoll .timeSamples   radians, valid rows only

Time code of a row = start + times_s * fps, exactly (the app's clock drifts by a fraction of a frame over a
take, so codes are not whole numbers); with ``snap_tolerance`` > 0 codes are rounded to whole frames when every
row lands within that many frames of one and no two rows share a frame.  With ``whole_frames`` (the CLI's
default) every row gets its own integer frame (:func:`frame_time_codes`), and the take's defaults come from the
take itself: fps its nominal row rate (:func:`take_frame_rate`), start its own timecode as a frame count
(:func:`take_start_frame`).  Invalid rows carry no weight samples: readers must consult ``retarget:valid``
(interpolation across a gap is not data).
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Tf, Vt

from usdretarget.errors import InputError
from usdretarget.io.capture import MarkerCapture
from usdretarget.io.llf import TIMECODE_FPS, LiveLinkTake
from usdretarget.usd.safe_files import USD_SUFFIXES, check_replaceable

log = logging.getLogger("usdretarget.usd.capture_layers")

VALID_ATTR = "retarget:valid"
ANGLE_NAMESPACE = "liveLinkFace"
#: The commands whose generator stamp marks a layer an import may replace.
IMPORTERS = ("import-llf", "import-c3d")


def _version() -> str:
    from usdretarget import __version__

    return __version__


def finite_number(value, option: str, *, positive: bool = False) -> float:
    """``value`` as a float; InputError naming ``option`` when it is NaN, infinite (or, with ``positive``, <= 0)."""
    number = float(value)
    if not math.isfinite(number) or (positive and number <= 0):
        need = "a finite number > 0" if positive else "a finite number"
        raise InputError(f"{option} must be {need} (got {value:g})")
    return number


def take_time_codes(take: LiveLinkTake, fps: float = 30.0, start: float = 0.0, *, snap_tolerance: float = 0.0):
    """(T,) stage time codes of a take's rows: start + times_s * fps; with snap_tolerance > 0 rounded to
    whole frames when every row is within snap_tolerance frames of one and no two rows share a frame (else exact,
    with a log message). A NaN/inf ``start`` or an ``fps`` that is not finite and > 0 -> InputError."""
    fps = finite_number(fps, "--fps", positive=True)
    start = finite_number(start, "--start")
    codes = start + take.times_s * fps
    rounded = np.round(codes)
    if (
        snap_tolerance > 0
        and np.all(np.abs(codes - rounded) <= snap_tolerance)
        and (codes.size < 2 or np.all(np.diff(rounded) > 0))
    ):
        return rounded
    if snap_tolerance > 0:
        log.warning("%s: rows do not fall on whole frames at %g fps; time codes kept exact", take.source, fps)
    return codes


def take_frame_rate(take: LiveLinkTake) -> float:
    """The take's frame rate in Hz: its median row rate, rounded to a whole number when within 1 % of one (the app
    records at 30 Hz; its clock makes the measured rate 29.99..30.01)."""
    rate = float(take.sample_rate)
    nominal = float(round(rate))
    return nominal if nominal > 0 and abs(rate - nominal) <= 0.01 * nominal else rate


def take_start_frame(take: LiveLinkTake, fps: float) -> float:
    """The take's own start timecode within its hour (MM:SS:FF of HH:MM:SS:FF, FF at 60 per second) as a whole
    frame count at ``fps``.

    The hours are left out because USD's text format writes ``timecode`` values (label and range times) with six
    significant digits: a frame count of the full time of day (over a million frames at 30 fps after 9 am) would
    not survive a save, while minutes, seconds and frames stay below 216,000 at 60 fps.
    """
    return float(np.round((take.start_seconds % 3600.0) * finite_number(fps, "--fps", positive=True)))


def frame_time_codes(take: LiveLinkTake, fps: float = 30.0, start: float = 0.0) -> np.ndarray:
    """(T,) integer stage time codes of a take's rows: start + the nearest free frame of times_s * fps.

    Rows are rounded to whole frames; a row whose frame the previous row already holds (the app's clock drift puts
    two rows within half a frame of one) moves to the next frame, which stays within one frame of its exact time.
    Rows that would land more than a frame away (``fps`` much lower than the take's row rate) -> InputError naming
    the line, suggesting ``--fps`` or ``--exact``.
    """
    fps = finite_number(fps, "--fps", positive=True)
    start = finite_number(start, "--start")
    exact = take.times_s * fps
    index = np.arange(exact.size)
    frames = np.maximum.accumulate(np.round(exact) - index) + index  # each row at least one frame after the last
    off = np.flatnonzero(frames - exact >= 1.0)
    if off.size:
        r = int(off[0])
        raise InputError(
            f"{take.source}: line {r + 2}: rows are too close for whole frames at {fps:g} fps (row {r + 1} at "
            f"{exact[r]:.2f} frames would move to {frames[r]:g}); the take's rows come at {take.sample_rate:.3g} Hz: "
            "pass --fps at least that, or --exact to keep fractional time codes"
        )
    return start + frames


def is_import_layer(layer: Sdf.Layer) -> bool:
    """True when one of usdretarget's importers wrote the layer (its generator stamp, see the module docstring)."""
    info = layer.customLayerData.get("usdretarget")
    generator = info.get("generator", "") if isinstance(info, dict) else ""
    return isinstance(generator, str) and generator.startswith("usdretarget ") and \
        generator.rsplit(" ", 1)[-1] in IMPORTERS


def save_layer_atomic(layer: Sdf.Layer, out: str | Path, *, force: bool = False) -> Path:
    """Export ``layer`` to a temporary file beside ``out`` and rename it over ``out`` (format by suffix), through
    :func:`usdretarget.usd.output.atomic_export`. A bad suffix, a missing folder, a read-only file at ``out``,
    or (unless ``force``) a file there that no usdretarget importer wrote -> InputError, nothing written."""
    from usdretarget.usd.output import atomic_export

    out = Path(out)
    if out.suffix not in USD_SUFFIXES:
        raise InputError(f"{out}: output must end in .usda, .usdc or .usd")
    if not out.parent.is_dir():
        raise InputError(f"{out}: output folder {out.parent} does not exist")
    check_replaceable(out, owned=is_import_layer, what="a layer written by a usdretarget importer", force=force,
                      remedy="choose another --out, or pass --force to replace it")
    try:
        return atomic_export([(layer, out)])[0]
    except OSError as exc:
        raise InputError(f"{out}: could not write the layer ({exc})") from None


def _prim_name(name: str) -> str:
    return Tf.MakeValidIdentifier(name) or "Take"


def _spec(layer: Sdf.Layer, path: str, type_name: str) -> Sdf.PrimSpec:
    spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
    spec.specifier = Sdf.SpecifierDef
    spec.typeName = type_name
    return spec


def _attr(prim: Sdf.PrimSpec, name: str, type_name, *, uniform=False, custom=False, default=None):
    attr = Sdf.AttributeSpec(
        prim, name, type_name, Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying, custom
    )
    if default is not None:
        attr.default = default
    return attr


def _take_metadata(layer: Sdf.Layer, take: LiveLinkTake, root_name: str, codes: np.ndarray, fps: float,
                   n_invalid: int) -> None:
    """Layer metadata of a take layer: time range and rate, units, documentation, provenance stamp."""
    layer.defaultPrim = root_name
    layer.timeCodesPerSecond = fps
    layer.framesPerSecond = fps
    layer.startTimeCode = float(codes[0])
    layer.endTimeCode = float(codes[-1])
    layer.documentation = f"Live Link Face take {take.source.name} imported by usdretarget {_version()}"
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)  # no geometry: USD's fallback units, authored explicitly
    layer.pseudoRoot.SetInfo("upAxis", "Y")
    layer.customLayerData = {
        "startTimecode": take.start_timecode,
        "liveLinkFace": {
            "sourceFile": take.source.name,
            "startTimecode": take.start_timecode,
            "startTimecodeSeconds": float(take.start_seconds),
            "timecodeRate": float(TIMECODE_FPS),
            "rows": int(take.n_frames),
            "invalidRows": n_invalid,
            "sampleRate": float(take.sample_rate),
        },
        "usdretarget": {"generator": f"usdretarget {_version()} import-llf", "validAttribute": VALID_ATTR},
    }


def _take_prims(layer: Sdf.Layer, root: str, take: LiveLinkTake):
    """SkelRoot/Skeleton/SkelAnimation specs of a take; returns the (weights, valid flag, angle) attribute paths."""
    _spec(layer, root, "SkelRoot")
    skel = _spec(layer, f"{root}/Skel", "Skeleton")
    anim_path = f"{root}/Skel/Anim"
    _attr(skel, "joints", Sdf.ValueTypeNames.TokenArray, uniform=True, default=Vt.TokenArray(["root"]))
    ident = Vt.Matrix4dArray([Gf.Matrix4d(1.0)])
    _attr(skel, "bindTransforms", Sdf.ValueTypeNames.Matrix4dArray, uniform=True, default=ident)
    _attr(skel, "restTransforms", Sdf.ValueTypeNames.Matrix4dArray, uniform=True, default=ident)
    rel = Sdf.RelationshipSpec(skel, "skel:animationSource", False)
    rel.targetPathList.explicitItems = [Sdf.Path(anim_path)]
    skel.SetInfo("apiSchemas", Sdf.TokenListOp.CreateExplicit(["SkelBindingAPI"]))

    anim = _spec(layer, anim_path, "SkelAnimation")
    _attr(anim, "joints", Sdf.ValueTypeNames.TokenArray, uniform=True, default=Vt.TokenArray(["root"]))
    _attr(anim, "translations", Sdf.ValueTypeNames.Float3Array, default=Vt.Vec3fArray([Gf.Vec3f(0)]))
    _attr(anim, "rotations", Sdf.ValueTypeNames.QuatfArray, default=Vt.QuatfArray([Gf.Quatf(1)]))
    _attr(anim, "scales", Sdf.ValueTypeNames.Half3Array, default=Vt.Vec3hArray([Gf.Vec3h(1)]))
    _attr(anim, "blendShapes", Sdf.ValueTypeNames.TokenArray, uniform=True, default=Vt.TokenArray(take.curve_names))
    weights = _attr(anim, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
    flag = _attr(anim, VALID_ATTR, Sdf.ValueTypeNames.Bool, custom=True)
    flag.SetInfo("documentation", "False where Live Link Face lost tracking: no data at that time code")
    angle_attrs = []
    for aname in take.angle_names:
        a = _attr(anim, f"{ANGLE_NAMESPACE}:{aname}", Sdf.ValueTypeNames.Float, custom=True)
        a.SetInfo("documentation", f"Live Link Face {aname} in radians")
        angle_attrs.append(a.path)
    return weights.path, flag.path, angle_attrs


def live_link_take_layer(
    take: LiveLinkTake,
    *,
    fps: float = 30.0,
    start: float = 0.0,
    name: str | None = None,
    snap_tolerance: float = 0.0,
    whole_frames: bool = False,
) -> Sdf.Layer:
    """An anonymous Sdf layer holding ``take`` as SkelRoot/Skeleton/SkelAnimation (see the module docstring).

    fps is the layer's timeCodesPerSecond (and framesPerSecond); start the time code of the first row;
    ``whole_frames``: integer time codes (:func:`frame_time_codes`) instead of exact ones.
    """
    if whole_frames:
        codes = frame_time_codes(take, fps, start)
    else:
        codes = take_time_codes(take, fps, start, snap_tolerance=snap_tolerance)
    fps = float(fps)
    root_name = _prim_name(name or take.source.name.split(".")[0])
    layer = Sdf.Layer.CreateAnonymous(f"{root_name}.usda")
    valid = np.asarray(take.valid, bool)
    n_invalid = int((~valid).sum())
    with Sdf.ChangeBlock():
        _take_metadata(layer, take, root_name, codes, fps, n_invalid)
        wpath, fpath, angle_attrs = _take_prims(layer, f"/{root_name}", take)
        w32 = take.weights.astype(np.float32)
        for r, code in enumerate(codes.tolist()):
            layer.SetTimeSample(fpath, code, bool(valid[r]))
            if not valid[r]:
                continue
            layer.SetTimeSample(wpath, code, Vt.FloatArray.FromNumpy(w32[r]))
            for j, apath in enumerate(angle_attrs):
                layer.SetTimeSample(apath, code, float(take.angles[r, j]))
    if n_invalid:
        log.info("%s: %d rows without tracking written as gaps (retarget:valid = false)", take.source, n_invalid)
    return layer


def write_live_link_take(
    take: LiveLinkTake,
    out: str | Path,
    *,
    fps: float = 30.0,
    start: float = 0.0,
    name: str | None = None,
    snap_tolerance: float = 0.0,
    whole_frames: bool = False,
    force: bool = False,
) -> Path:
    """Write ``take`` as a USD layer at ``out`` (.usda/.usdc/.usd), atomically (``force``: see
    :func:`save_layer_atomic`). Returns the path written."""
    layer = live_link_take_layer(take, fps=fps, start=start, name=name, snap_tolerance=snap_tolerance,
                                 whole_frames=whole_frames)
    return save_layer_atomic(layer, out, force=force)


def marker_capture_layer(
    capture: MarkerCapture,
    *,
    start: float | None = None,
    name: str | None = None,
    rigid_names: tuple[str, ...] = (),
    up_axis: str | None = None,
) -> Sdf.Layer:
    """An anonymous layer holding ``capture`` as one marker set (UsdGeom.Points with MocapMarkersAPI).

    timeCodesPerSecond = the capture rate; time codes are the file's frame numbers, or start + frame index when
    ``start`` is given.  upAxis: ``up_axis``, else the file's (C3D screen axis), else Y.  metersPerUnit = the file's units (points are stored in those units), written through
    :func:`usdretarget.usd.markers.write_markers`.
    """
    from usdretarget.usd.markers import MarkerSet, write_markers

    unknown = [n for n in rigid_names if n not in capture.names]
    if unknown:
        raise InputError(f"{capture.source}: rigid marker(s) {', '.join(unknown)} not in the file's markers")
    finite_number(capture.rate, f"{capture.source}: capture rate", positive=True)  # refuse a NaN/inf/<= 0 rate
    frames = capture.frames.astype(np.float64)
    times = frames if start is None else finite_number(start, "--start") + (frames - frames[0])
    root_name = _prim_name(name or capture.source.name.split(".")[0])
    layer = Sdf.Layer.CreateAnonymous(f"{root_name}.usda")
    with Sdf.ChangeBlock():
        layer.defaultPrim = root_name
        layer.timeCodesPerSecond = float(capture.rate)
        layer.framesPerSecond = float(capture.rate)
        layer.startTimeCode = float(times[0])
        layer.endTimeCode = float(times[-1])
        axis = up_axis or capture.up_axis
        if not axis:
            log.info("%s: the file does not say which axis is up; upAxis Y written (use --up-axis)", capture.source)
        layer.pseudoRoot.SetInfo("upAxis", axis or "Y")
        layer.pseudoRoot.SetInfo("metersPerUnit", float(capture.meters_per_unit))
        layer.customLayerData = {
            "capture": {
                "sourceFile": capture.source.name,
                "units": capture.units,
                "captureRate": float(capture.rate),
                "firstFrame": int(capture.frames[0]),
                "frames": int(capture.n_frames),
                "markers": len(capture.names),
                "gaps": int((~capture.valid).sum()),
            },
            "usdretarget": {"generator": f"usdretarget {_version()} import-c3d"},
        }
        _spec(layer, f"/{root_name}", "Xform")
    marker_set = MarkerSet(
        names=tuple(capture.names),
        points=capture.points_m(),
        valid=np.asarray(capture.valid, bool),
        times=times,
        time_codes_per_second=float(capture.rate),
        prim_path=f"/{root_name}/Markers",
        rigid_names=tuple(rigid_names),
        capture_rate=float(capture.rate),
        source=str(capture.source),
    )
    write_markers(layer, marker_set.prim_path, marker_set, meters_per_unit=float(capture.meters_per_unit))
    return layer


def write_marker_capture(capture: MarkerCapture, out: str | Path, *, force: bool = False, **kwargs) -> Path:
    """Write ``capture`` as a USD layer at ``out`` atomically (keywords as :func:`marker_capture_layer`;
    ``force``: see :func:`save_layer_atomic`)."""
    return save_layer_atomic(marker_capture_layer(capture, **kwargs), out, force=force)


__all__ = [
    "ANGLE_NAMESPACE",
    "IMPORTERS",
    "VALID_ATTR",
    "finite_number",
    "frame_time_codes",
    "is_import_layer",
    "live_link_take_layer",
    "marker_capture_layer",
    "save_layer_atomic",
    "take_frame_rate",
    "take_start_frame",
    "take_time_codes",
    "write_live_link_take",
    "write_marker_capture",
]
