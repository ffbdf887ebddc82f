"""A new shot from a capture and a character: the layers ``usdretarget new-shot`` writes.

``build_new_shot(DIR, capture=TAKE, character="RIG.usd[:PRIM]", ...)`` writes, into ``DIR``::

    shot.usda              root: capture's fps (timeCodesPerSecond/framesPerSecond), its start/end, the
                           character's metersPerUnit/upAxis; subLayers (strongest first) below
    graph.usda             /Graph: the chosen family's retarget graph (ReadSourceParameters for ARKit curves,
                           ReadMarkers (+ StabilizeHead with >= 3 rigid markers) for markers)
    correspondences.usda   /Correspondences: the unlabelled ranges (Capture, Previous[_N], Poses); labels come later
                           (``usdretarget label``, into shot_labels.usda)
    library.usda           /Library/Poses and /Library/Previous[_N]: the pose library and previous animations, by
                           reference (only when given), keeping their files' time codes (pose 3 at 3)
    character.usda         the rig's root prim by reference (its own path kept); a SkelAnimation for a rig without
                           one (the rig file is never edited)
    capture.usda           the capture as the importers write it (import-llf: whole frames at the take's rate, the
                           take's timecode as the first frame; import-c3d: the file's frame numbers)

Everything is checked and written into a temporary folder beside ``DIR`` first; the files are moved into ``DIR``
only when all of them were written (bad input: InputError, nothing in ``DIR`` changes). A file in ``DIR`` that
this module would replace is replaced only with ``force`` and only when new-shot (or an importer, for the capture)
wrote it: a user file is never replaced. Times are stage time codes of the shot (= the capture's).
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom, UsdSkel

from usdretarget.errors import InputError
from usdretarget.usd import shot_authoring as authoring
from usdretarget.usd.safe_files import check_replaceable

log = logging.getLogger("usdretarget.usd.new_shot")

FAMILIES = ("generative", "sgplvm", "paper")
"""Graph families: ``generative`` is ``Retargeter()``'s default; ``sgplvm`` and ``paper`` the shared GPLVM."""
GENERATOR = "new-shot"
from usdretarget.usd.labels import NEW_SHOT_KEY  # noqa: E402  (the label defaults key)
"""customLayerData key of the shot root: {"source", "poseAnimation", "character", "family"} (label defaults)."""
FILES = ("shot.usda", "graph.usda", "correspondences.usda", "library.usda", "character.usda", "capture.usda")
GRAPH_PATH = "/Graph"
CORRESPONDENCES = "/Correspondences"
LIBRARY = "/Library"
POSES_PATH = "/Library/Poses"


def _version() -> str:
    from usdretarget import __version__

    return __version__


def split_prim_spec(spec: str, option: str) -> tuple[Path, str | None]:
    """``FILE[:PRIM]`` -> (file, prim path or None). The prim part starts at the last ``:/`` (so drive letters
    and ``./`` paths stay whole); a PRIM that is not an absolute prim path -> InputError naming ``option``."""
    text = str(spec)
    cut = text.rfind(":/")
    if cut <= 0:
        return Path(text), None
    path, prim = Path(text[:cut]), text[cut + 1:]
    if not Sdf.Path.IsValidPathString(prim) or not Sdf.Path(prim).IsPrimPath():
        raise InputError(f"{option} {spec}: {prim!r} is not an absolute prim path")
    return path, prim


def is_new_shot_layer(layer: Sdf.Layer) -> bool:
    """True when ``usdretarget new-shot`` wrote the layer (its generator stamp)."""
    info = layer.customLayerData.get("usdretarget")
    generator = info.get("generator", "") if isinstance(info, dict) else ""
    return isinstance(generator, str) and generator.startswith("usdretarget ") and generator.endswith(f" {GENERATOR}")


def _stamp(layer: Sdf.Layer, extra: dict | None = None) -> None:
    data = dict(layer.customLayerData)
    data["usdretarget"] = {"generator": f"usdretarget {_version()} {GENERATOR}"}
    data.update(extra or {})
    layer.customLayerData = data


# ------------------------------------------------------------------------------------------------ inputs
def _open_stage(path: Path, what: str) -> Usd.Stage:
    from usdretarget.usd.output import open_stage

    if not path.is_file():
        raise InputError(f"{path}: {what} not found")
    return open_stage(path, what=what)


def _has_samples(prim: Usd.Prim) -> bool:
    attr = UsdSkel.Animation(prim).GetBlendShapeWeightsAttr()
    return bool(attr) and attr.GetNumTimeSamples() > 0


def _skel_animations(stage: Usd.Stage) -> list[Usd.Prim]:
    return [p for p in stage.Traverse() if p.IsA(UsdSkel.Animation)]


@dataclass
class Character:
    """The rig to retarget onto: file, the root prim to reference (its path is kept in the shot), the
    SkelAnimation path (existing, or ``new_anim`` to author), and the rig's units/up axis."""

    file: Path
    root: str
    anim: str
    meters_per_unit: float
    up_axis: str
    new_anim: tuple[str, tuple[str, ...]] | None = None  # (skeleton path, blend-shape names) of an added animation


def _skeleton_blend_shapes(stage: Usd.Stage, skel: Usd.Prim) -> tuple[str, ...]:
    """Blend-shape names of the meshes bound to ``skel`` (first seen order, each once)."""
    names: list[str] = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        binding = UsdSkel.BindingAPI(prim)
        bound = binding.GetInheritedSkeleton()
        if not bound or bound.GetPrim().GetPath() != skel.GetPath():
            continue
        for name in binding.GetBlendShapesAttr().Get() or []:
            if name not in names:
                names.append(str(name))
    return tuple(names)


def _named_animation(stage: Usd.Stage, path: Path, prim_path: str, usage: str) -> Usd.Prim:
    """The SkelAnimation ``prim_path`` of ``stage`` (read from ``path``), or InputError naming what is there
    instead; ``usage`` (the option, or how to write it) ends the message."""
    prim = stage.GetPrimAtPath(prim_path)
    if not prim:
        raise InputError(f"{path}: no prim {prim_path} ({usage.split()[0]})")
    if not prim.IsA(UsdSkel.Animation):
        raise InputError(f"{path}: {prim_path} is a {prim.GetTypeName() or 'typeless prim'}, not a SkelAnimation "
                         f"({usage})")
    return prim


def resolve_character(spec: str) -> Character:
    """The character of ``RIG.usd[:PRIM]``: PRIM must be a SkelAnimation; without it the rig's only SkelAnimation,
    or the one its Skeleton's ``skel:animationSource`` names; several -> InputError listing them; none -> one is
    planned under the only Skeleton (named ``Anim``, ``RetargetAnim`` if taken) with the bound meshes' blend
    shapes."""
    path, prim_path = split_prim_spec(spec, "--character")
    stage = _open_stage(path, "character rig")
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    up = str(UsdGeom.GetStageUpAxis(stage))
    if prim_path is not None:
        _named_animation(stage, path, prim_path, "--character RIG.usd:/Path/To/SkelAnimation")
        return Character(path, str(Sdf.Path(prim_path).GetPrefixes()[0]), prim_path, mpu, up)
    anims = _skel_animations(stage)
    if len(anims) > 1:
        sources = {str(t) for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)
                   for t in UsdSkel.BindingAPI(p).GetAnimationSourceRel().GetTargets()}
        named = [a for a in anims if str(a.GetPath()) in sources]
        if len(named) != 1:
            listed = ", ".join(str(a.GetPath()) for a in anims)
            raise InputError(f"{path}: several SkelAnimations ({listed}); name the character's: "
                             f"--character {path}:{anims[0].GetPath()}")
        anims = named
    if anims:
        anim = str(anims[0].GetPath())
        return Character(path, str(Sdf.Path(anim).GetPrefixes()[0]), anim, mpu, up)
    skels = [p for p in stage.Traverse() if p.IsA(UsdSkel.Skeleton)]
    if len(skels) != 1:
        raise InputError(f"{path}: no SkelAnimation, and {len(skels)} Skeletons (need exactly one to add an "
                         "animation to); name the SkelAnimation with --character RIG.usd:/Path")
    skel = skels[0]
    names = _skeleton_blend_shapes(stage, skel)
    if not names:
        raise InputError(f"{path}: no SkelAnimation and no blend shapes bound to {skel.GetPath()}: nothing to "
                         "retarget onto")
    name = "Anim" if not stage.GetPrimAtPath(skel.GetPath().AppendChild("Anim")) else "RetargetAnim"
    anim = str(skel.GetPath().AppendChild(name))
    return Character(path, str(skel.GetPath().GetPrefixes()[0]), anim, mpu, up, (str(skel.GetPath()), names))


def resolve_animation_file(spec: str, option: str) -> tuple[Path, str, float]:
    """(file, SkelAnimation path, the file's timeCodesPerSecond) of ``ANIM.usd[:PRIM]`` for ``--poses`` /
    ``--previous``: a SkelAnimation with time-sampled blendShapeWeights; without PRIM the file's only such
    animation (none or several -> InputError)."""
    path, prim_path = split_prim_spec(spec, option)
    stage = _open_stage(path, f"{option} file")
    if prim_path is not None:
        prim = _named_animation(stage, path, prim_path, option)
        if not _has_samples(prim):
            raise InputError(f"{path}: {prim_path} has no time-sampled blendShapeWeights ({option} needs poses)")
        return path, prim_path, float(stage.GetTimeCodesPerSecond())
    found = [p for p in _skel_animations(stage) if _has_samples(p)]
    if len(found) != 1:
        listed = ", ".join(str(p.GetPath()) for p in found) or "none"
        raise InputError(f"{path}: {len(found)} SkelAnimations with time-sampled blendShapeWeights ({listed}); "
                         f"name one: {option} {path}:/Path")
    return path, str(found[0].GetPath()), float(stage.GetTimeCodesPerSecond())


# ------------------------------------------------------------------------------------------------ capture
@dataclass
class Capture:
    """The imported capture: its layer (anonymous, not saved), kind "curves" (ARKit SkelAnimation) or
    "markers", the source prim path, time range (stage time codes), fps and rigid marker names."""

    layer: Sdf.Layer
    kind: str
    source: str
    start: float
    end: float
    fps: float
    rigid: tuple[str, ...] = ()
    file: Path = field(default_factory=Path)


def import_capture(path: Path, *, fps: float | None = None, start: float | None = None, name: str | None = None,
                   units: str | None = None, rigid: tuple[str, ...] = ()) -> Capture:
    """Read a capture with the existing importers: a Live Link Face CSV (detected by its header, plain or .gz)
    as ARKit curves; C3D, TRC or a marker CSV (by suffix) as markers. ``fps``: LLF the layer's rate (default the
    take's), marker CSV the capture rate, C3D/TRC must equal the file's; ``start`` the first frame."""
    from usdretarget.commands.import_c3d import read_capture
    from usdretarget.io.llf import looks_like_live_link_face, read_live_link_face
    from usdretarget.usd.capture_layers import (
        finite_number, frame_time_codes, live_link_take_layer, marker_capture_layer, take_frame_rate,
        take_start_frame,
    )

    if not path.is_file():
        raise InputError(f"{path}: capture not found (--capture)")
    if fps is not None:
        fps = finite_number(fps, "--fps", positive=True)
    if start is not None:
        start = finite_number(start, "--start")
    if looks_like_live_link_face(path):
        if units or rigid:
            raise InputError(f"{path}: a Live Link Face take holds ARKit curves; --units and --rigid apply to markers")
        take = read_live_link_face(path)
        rate = fps if fps is not None else take_frame_rate(take)
        first = start if start is not None else take_start_frame(take, rate)
        codes = frame_time_codes(take, rate, first)
        layer = live_link_take_layer(take, fps=rate, start=first, name=name, whole_frames=True)
        return Capture(layer, "curves", f"/{layer.defaultPrim}/Skel/Anim", float(codes[0]), float(codes[-1]), rate,
                       file=path)
    name_lower = path.name.lower()
    is_csv = name_lower.endswith((".csv", ".csv.gz"))
    capture = read_capture(path, units=units, rate=fps if is_csv else None)
    if fps is not None and not is_csv and abs(fps - capture.rate) > 1e-9:
        raise InputError(f"{path}: --fps {fps:g} differs from the file's capture rate {capture.rate:g} Hz (a C3D or "
                         "TRC file carries its own rate)")
    layer = marker_capture_layer(capture, start=start, name=name, rigid_names=tuple(rigid))
    return Capture(layer, "markers", f"/{layer.defaultPrim}/Markers", float(layer.startTimeCode),
                   float(layer.endTimeCode), float(capture.rate), tuple(rigid), path)


# ------------------------------------------------------------------------------------------------ layers
def _new_layer(path: Path, doc: str, shot: "ShotSettings") -> Usd.Stage:
    stage = authoring.create_layer(path, documentation=doc, meters_per_unit=shot.meters_per_unit,
                                   time_codes_per_second=shot.fps, up_axis=shot.up_axis)
    _stamp(stage.GetRootLayer())
    return stage


@dataclass
class ShotSettings:
    fps: float
    start: float
    end: float
    meters_per_unit: float
    up_axis: str


def _rel(target: Path, folder: Path) -> str:
    rel = os.path.relpath(os.path.abspath(target), os.path.abspath(folder))
    return rel if rel.startswith("..") else f"./{rel}"


def _write_character(tmp: Path, final: Path, char: Character, shot: ShotSettings) -> None:
    stage = _new_layer(tmp / "character.usda", f"The character: {char.file.name} by reference (not edited).", shot)
    stage.OverridePrim(char.root)
    stage.GetRootLayer().GetPrimAtPath(char.root).specifier = Sdf.SpecifierDef
    authoring.add_reference(stage, char.root, _rel(char.file, final), char.root)
    if char.new_anim is not None:
        skel_path, names = char.new_anim
        authoring.define_skel_animation(stage, char.anim, names, default_weights=[0.0] * len(names),
                                        documentation="Added by usdretarget new-shot: the rig had no SkelAnimation; "
                                                      "the retargeted weights go here.")
        skel = stage.OverridePrim(skel_path)
        UsdSkel.BindingAPI.Apply(skel).CreateAnimationSourceRel().SetTargets([Sdf.Path(char.anim)])
    authoring.set_default_prim(stage, char.root)
    authoring.save_layer(stage)


def _write_library(tmp: Path, final: Path, poses, previous, shot: ShotSettings) -> list[str]:
    """library.usda with /Library/Poses and /Library/Previous[_N]; returns the previous animations' paths."""
    stage = _new_layer(tmp / "library.usda", "Pose library and previous animations of the character, by reference.",
                       shot)
    authoring.define_prim(stage, LIBRARY, "Scope", default_prim=True)
    entries = ([(POSES_PATH, poses)] if poses else []) + [
        (f"{LIBRARY}/Previous" + ("" if len(previous) == 1 else f"_{k + 1}"), p) for k, p in enumerate(previous)
    ]
    for prim_path, (file, anim, tcps) in entries:
        # poses keep the time codes of their file (pose 3 at 3) whatever the shot's rate: the layer offset's scale
        # cancels the timeCodesPerSecond retiming USD applies to a reference
        authoring.define_prim(stage, prim_path, "SkelAnimation")
        stage.GetPrimAtPath(prim_path).GetReferences().AddReference(
            Sdf.Reference(_rel(file, final), Sdf.Path(anim), Sdf.LayerOffset(0.0, tcps / shot.fps)))
    authoring.save_layer(stage)
    return [p for p, _ in entries[1 if poses else 0:]]


def _write_correspondences(tmp: Path, capture: Capture, previous_paths, poses: bool, shot: ShotSettings) -> None:
    stage = _new_layer(tmp / "correspondences.usda", "Unlabelled ranges of the shot: the capture, the previous "
                       "animations and the poses. Labels: `usdretarget label add|import shot.usda`.", shot)
    authoring.define_prim(stage, CORRESPONDENCES, "Scope", default_prim=True)
    authoring.define_unlabeled_source(stage, f"{CORRESPONDENCES}/Capture", source=capture.source)  # all frames
    for path in previous_paths:
        authoring.define_unlabeled_source(stage, f"{CORRESPONDENCES}/{Sdf.Path(path).name}", source=path)
    if poses:
        authoring.define_unlabeled_source(stage, f"{CORRESPONDENCES}/Poses", source=POSES_PATH)
    authoring.save_layer(stage)


def author_shot_graph(stage: Usd.Stage, family: str, *, capture: Capture, character: str) -> None:
    """The graph of ``family`` at /Graph: ReadSourceParameters for curves; ReadMarkers for markers, through
    StabilizeHead only when the marker set has >= 3 rigid markers (else straight from ReadMarkers). The trained
    model is kept in ``shot_model.usdc`` (``modelPath = ./model.usdc``, named after the shot by the run) and
    reused while the training inputs match."""
    import usdretarget_nodes as N
    from usdretarget.graph.usd_graph import author_node
    from usdretarget_nodes.generative import GenerativeSourceMap, author_generative_graph
    from usdretarget_nodes.graphs import author_default_graph

    src = {"source_animation": capture.source} if capture.kind == "curves" else {"markers": capture.source}
    common = dict(correspondences=CORRESPONDENCES, character=character, model_path="./model.usdc", **src)
    if family == "generative":
        author_generative_graph(stage, GRAPH_PATH, **common)
        source_map = GenerativeSourceMap
    else:
        author_default_graph(stage, GRAPH_PATH, per_column_y=family != "paper", **common)
        source_map = N.SourceMap
    if capture.kind == "markers" and len(capture.rigid) < 3:
        p = f"{GRAPH_PATH}/"
        author_node(stage, p + "Correspondences", N.ReadCorrespondences, connect={"markers": "ReadMarkers.markers"})
        author_node(stage, p + "SourceMap", source_map, connect={"markers": "ReadMarkers.markers"})
        authoring.remove_property(stage, p + "SourceMap", "inputs:transforms")
        authoring.remove_prim(stage, p + "Stabilize")


def _write_graph(tmp: Path, family: str, capture: Capture, character: str, shot: ShotSettings) -> None:
    stage = _new_layer(tmp / "graph.usda", f"Retarget graph ({family} family) of the shot.", shot)
    author_shot_graph(stage, family, capture=capture, character=character)
    authoring.set_default_prim(stage, GRAPH_PATH)
    authoring.save_layer(stage)


def _write_root(tmp: Path, sublayers, char: Character, capture: Capture, family: str, shot: ShotSettings,
                poses: bool) -> None:
    stage = _new_layer(tmp / "shot.usda", f"Shot: {capture.file.name} retargeted onto {char.file.name}. Label it "
                       "(`usdretarget label import shot.usda pairs.csv`), then `usdretarget run shot.usda`.", shot)
    authoring.set_time_range(stage, shot.start, shot.end)
    info = {"source": capture.source, "poseAnimation": POSES_PATH if poses else "", "character": char.anim,
            "family": family, "capture": capture.kind}
    data = dict(stage.GetRootLayer().customLayerData)
    data[NEW_SHOT_KEY] = info
    authoring.compose_root_layer(stage, sublayers, default_prim=char.root, custom_layer_data=data)
    authoring.save_layer(stage)


# ------------------------------------------------------------------------------------------------ the shot
def _check_folder(out: Path, force: bool) -> None:
    """InputError when ``out`` is not a folder, or holds a file new-shot would write that new-shot did not write
    (never replaced), or (without ``force``) any file it would replace."""
    from usdretarget.usd.capture_layers import is_import_layer

    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    existing = [out / name for name in FILES if (out / name).exists()]
    for path in existing:
        check_replaceable(path, owned=lambda layer: is_new_shot_layer(layer) or is_import_layer(layer),
                          what="a layer written by usdretarget new-shot", force=False,
                          remedy="choose another DIR (new-shot never replaces a user file)")
    if existing and not force:
        raise InputError(f"{out}: already holds a shot ({', '.join(p.name for p in existing)}); pass --force to "
                         "replace it, or choose another DIR")


def build_new_shot(out_dir: str | Path, *, capture: str | Path, character: str, poses: str | None = None,
                   previous=(), fps: float | None = None, start: float | None = None, family: str = "generative",
                   units: str | None = None, rigid=(), force: bool = False) -> Path:
    """Write the shot (see the module docstring) into ``out_dir``; returns ``out_dir/shot.usda``.
    Bad input -> InputError with nothing written."""
    out = Path(out_dir)
    if family not in FAMILIES:
        raise InputError(f"--family {family!r}: unknown graph family (choose {', '.join(FAMILIES)})")
    _check_folder(out, force)
    char = resolve_character(character)
    pose_anim = resolve_animation_file(poses, "--poses") if poses else None
    prev = [resolve_animation_file(p, "--previous") for p in previous]
    cap_name = None
    cap = import_capture(Path(capture), fps=fps, start=start, units=units, rigid=tuple(rigid))
    if Sdf.Path(cap.source).GetPrefixes()[0] == Sdf.Path(char.root) or cap.layer.defaultPrim in ("Library",
                                                                                               "Correspondences",
                                                                                               "Graph"):
        cap_name = f"{cap.layer.defaultPrim}_Capture"
        cap = import_capture(Path(capture), fps=fps, start=start, units=units, rigid=tuple(rigid), name=cap_name)
    shot = ShotSettings(cap.fps, cap.start, cap.end, char.meters_per_unit, char.up_axis)
    parent = out.resolve().parent
    if not parent.is_dir():
        raise InputError(f"{out}: parent folder {parent} does not exist")
    tmp = parent / f".{out.name}.new-shot-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        cap_layer = cap.layer
        cap_layer.Export(str(tmp / "capture.usda"))
        _write_character(tmp, out, char, shot)
        sublayers = ["./graph.usda", "./correspondences.usda"]
        previous_paths = []
        if pose_anim or prev:
            previous_paths = _write_library(tmp, out, pose_anim, prev, shot)
            sublayers.append("./library.usda")
        sublayers += ["./character.usda", "./capture.usda"]
        _write_correspondences(tmp, cap, previous_paths, bool(pose_anim), shot)
        _write_graph(tmp, family, cap, char.anim, shot)
        _write_root(tmp, sublayers, char, cap, family, shot, bool(pose_anim))
        out.mkdir(exist_ok=True)
        _check_folder(out, force)  # again, just before the move
        written = [tmp / name for name in FILES if (tmp / name).exists()]
        for path in written:  # the root last: a shot appears only once its parts are in place
            if path.name != "shot.usda":
                os.replace(path, out / path.name)
        if not any(p.name == "library.usda" for p in written) and (out / "library.usda").exists():
            (out / "library.usda").unlink()  # an older shot's library is no longer composed
        os.replace(tmp / "shot.usda", out / "shot.usda")
        if (out / "shot_labels.usda").exists():
            log.warning("%s: labels of the shot that was replaced are kept; remove the file if they no longer "
                        "apply", out / "shot_labels.usda")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    from usdretarget.usd.output import reload_cached

    for name in FILES:
        if (out / name).exists():
            reload_cached(out / name)
    log.info("%s: %s capture %s (%g..%g at %g fps) onto %s (%s), %s graph", out / "shot.usda", cap.kind,
             cap.source, cap.start, cap.end, cap.fps, char.anim, char.file, family)
    return out / "shot.usda"


__all__ = ["FAMILIES", "NEW_SHOT_KEY", "author_shot_graph", "build_new_shot", "import_capture", "is_new_shot_layer",
           "resolve_animation_file", "resolve_character", "split_prim_spec"]
