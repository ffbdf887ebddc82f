"""Generate the sample shot: an actor's facial mocap, a different character, labels, unlabelled ranges,
existing animation and the retarget graph, as small readable ``.usda`` layers.

``python -m usdretarget.sample_stages.generate [DIR]`` writes them into DIR (default: the package's ``sample_stages/shot``).
Deterministic: the same code writes byte-identical files (a test checks the committed ones).

Layers (root first)::

    shot.usda             24 fps, cm, Y up; sublayers the four below
    graph.usda            /Graph  (RetargetGraph with one RetargetNode per step)
    correspondences.usda  /Correspondences  (16 RetargetLabel pairs, 2 RetargetUnlabeledSource ranges)
    actor.usda            /Actor/Markers  (26 markers, 200 frames, head motion, occlusions)
    character.usda        /Character (SkelRoot: mesh with 12 blend shapes, SkelAnimation with a jawRotate
                          control in degrees), /Library/Poses (pose library), /Library/PreviousShot (existing
                          animation)
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdretarget.sample_stages import face

N_FRAMES = 200
FPS = 24.0
START = 1  # first time code
LABEL_FRAMES = (5, 14, 24, 34, 48, 60, 70, 84, 100, 112, 124, 140, 150, 166, 180, 190)
#: (marker, first frame, last frame) hidden from the cameras
OCCLUSIONS = (("lowerLipC", 102, 110), ("mouthCornerL", 158, 163), ("cheekR", 143, 148), ("browOuterL", 56, 58))
PREVIOUS_FRAMES = 150
CHARACTER_OFFSET = (30.0, 150.0, 0.0)
SHOT_NAME = "shot"
GRAPH_PATH = "/Graph"
MARKERS_PATH = "/Actor/Markers"
CHARACTER_ANIM = "/Character/Anim"
MODEL_FILE = "shot_model.usdc"
GENERATIVE_GRAPH_FILE = "generative_graph.usda"
GENERATIVE_GRAPH_PATH = "/GenerativeGraph"
GENERATIVE_MODEL_FILE = "shot_generative_model.usdc"


def default_dir() -> Path:
    """The package folder holding the committed sample shot."""
    return Path(__file__).resolve().parent / SHOT_NAME


def _new_layer(path: Path, doc: str) -> Usd.Stage:
    if path.exists():
        path.unlink()
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetMetadata("metersPerUnit", 0.01)
    stage.SetMetadata("upAxis", "Y")
    stage.SetTimeCodesPerSecond(FPS)
    stage.SetFramesPerSecond(FPS)
    stage.GetRootLayer().documentation = doc
    return stage


def _round(a: np.ndarray, decimals: int) -> np.ndarray:
    return np.round(np.asarray(a, dtype=np.float64), decimals) + 0.0  # + 0.0 turns -0.0 into 0.0


def _noise(shape: tuple[int, ...], amplitude: float) -> np.ndarray:
    """Deterministic pseudo noise in [-amplitude, amplitude] (a hash of the index, no RNG state)."""
    i = np.arange(int(np.prod(shape)), dtype=np.float64).reshape(shape)
    frac = np.modf(np.abs(np.sin(i * 12.9898 + 78.233) * 43758.5453))[0]
    return amplitude * (2.0 * frac - 1.0)


def performance() -> dict[str, np.ndarray]:
    """The actor's take: expression weights (T, E), world markers (T, M, 3) cm, valid (T, M), head transforms."""
    weights = face.scripted_weights(N_FRAMES)
    head = face.head_motion(N_FRAMES)
    local = face.actor_markers(weights) + _noise((N_FRAMES, len(face.MARKER_NAMES), 3), 0.01)
    world = face.to_world(local, head)
    valid = np.ones(world.shape[:2], dtype=bool)
    for marker, first, last in OCCLUSIONS:
        valid[first:last + 1, face.MARKER_NAMES.index(marker)] = False
    # invalid points hold the last valid value (never NaN)
    for m in range(world.shape[1]):
        for t in range(1, N_FRAMES):
            if not valid[t, m]:
                world[t, m] = world[t - 1, m]
    return {"weights": weights, "markers": _round(world, 3), "valid": valid, "head": head}


def previous_weights() -> np.ndarray:
    """Expression weights of the character's previous shot (another scripted performance)."""
    script = tuple((n, (c * 0.7 + 11) % PREVIOUS_FRAMES, w, min(1.0, a * 0.9)) for n, c, w, a in face.PERFORMANCE_SCRIPT)
    jaw = ((10, 50, 3.0, 0.8), (70, 120, 5.0, 0.6), (125, 145, 1.0, 1.0))
    return face.scripted_weights(PREVIOUS_FRAMES, script=script, jaw=jaw)


def write_actor(folder: Path, take: dict) -> None:
    stage = _new_layer(folder / "actor.usda", "Actor facial capture: 26 markers, 200 frames at 24 fps, cm.")
    stage.DefinePrim("/Actor", "Xform")
    points = UsdGeom.Points.Define(stage, MARKERS_PATH)
    prim = points.GetPrim()
    prim.AddAppliedSchema("MocapMarkersAPI")
    prim.CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray, variability=Sdf.VariabilityUniform).Set(
        Vt.TokenArray(list(face.MARKER_NAMES)))
    prim.CreateAttribute("mocap:captureRate", Sdf.ValueTypeNames.Double, variability=Sdf.VariabilityUniform).Set(FPS)
    prim.CreateAttribute("mocap:rigidMarkers", Sdf.ValueTypeNames.TokenArray, variability=Sdf.VariabilityUniform).Set(
        Vt.TokenArray(list(face.RIGID_MARKERS)))
    points.CreateWidthsAttr(Vt.FloatArray([0.4])).SetMetadata("interpolation", "constant")
    pts_attr = points.CreatePointsAttr()
    valid_pv = UsdGeom.PrimvarsAPI(prim).CreatePrimvar("mocap:valid", Sdf.ValueTypeNames.BoolArray, UsdGeom.Tokens.vertex)
    valid_attr = valid_pv.GetAttr()
    with Sdf.ChangeBlock():
        for t in range(N_FRAMES):
            tc = Usd.TimeCode(START + t)
            pts_attr.Set(Vt.Vec3fArray.FromNumpy(take["markers"][t].astype(np.float32)), tc)
            valid_attr.Set(Vt.BoolArray(take["valid"][t].tolist()), tc)
    stage.SetStartTimeCode(START)
    stage.SetEndTimeCode(START + N_FRAMES - 1)
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Actor"))
    stage.GetRootLayer().Save()


def _face_mesh() -> tuple[np.ndarray, list[int], list[int], np.ndarray]:
    """The character's face: a 13 x 15 grid on an ellipsoid (cm, head frame). Returns points, counts, indices, uv."""
    nu, nv = 13, 15
    u, v = np.meshgrid(np.linspace(-1, 1, nu), np.linspace(-1, 1, nv))
    x = 8.0 * u
    y = 10.0 * v
    z = 9.0 * np.sqrt(np.clip(1.0 - 0.55 * u ** 2 - 0.35 * v ** 2, 0.05, None))
    pts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    counts, indices = [], []
    for j in range(nv - 1):
        for i in range(nu - 1):
            a = j * nu + i
            counts.append(4)
            indices += [a, a + 1, a + nu + 1, a + nu]
    uv = np.stack([u, v], axis=-1).reshape(-1, 2)
    return _round(pts, 4), counts, indices, uv


#: per blend shape: (centre u, centre v, radius, displacement cm) - mirrored pairs share a recipe
SHAPE_RECIPES = {
    "browsUp": [((0.35, 0.55), 0.3, (0.0, 1.2, 0.2)), ((-0.35, 0.55), 0.3, (0.0, 1.2, 0.2))],
    "browsAngry": [((0.2, 0.5), 0.25, (-0.5, -0.8, 0.3)), ((-0.2, 0.5), 0.25, (0.5, -0.8, 0.3))],
    "eyesClosed": [((0.38, 0.32), 0.14, (0.0, -0.9, 0.3)), ((-0.38, 0.32), 0.14, (0.0, -0.9, 0.3))],
    "smileL": [((0.35, -0.3), 0.28, (1.0, 0.9, -0.4))],
    "smileR": [((-0.35, -0.3), 0.28, (-1.0, 0.9, -0.4))],
    "frownL": [((0.35, -0.35), 0.25, (0.2, -0.9, 0.0))],
    "frownR": [((-0.35, -0.35), 0.25, (-0.2, -0.9, 0.0))],
    "mouthO": [((0.0, -0.2), 0.2, (0.0, 0.6, 0.7)), ((0.0, -0.45), 0.2, (0.0, -0.6, 0.7))],
    "lipsPucker": [((0.0, -0.32), 0.3, (0.0, 0.0, 1.4))],
    "mouthShift": [((0.0, -0.32), 0.35, (0.9, 0.0, 0.0))],
    "cheekPuff": [((0.55, -0.15), 0.3, (0.9, 0.0, 0.7)), ((-0.55, -0.15), 0.3, (-0.9, 0.0, 0.7))],
    "sneer": [((0.15, -0.05), 0.18, (0.2, 0.7, 0.0)), ((-0.15, -0.05), 0.18, (-0.2, 0.7, 0.0))],
}


def _shape_offsets(uv: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Sparse (indices, offsets) of one blend shape: smooth bumps, support where the falloff exceeds 2%."""
    total = np.zeros((uv.shape[0], 3))
    for (cu, cv), radius, d in SHAPE_RECIPES[name]:
        r2 = ((uv[:, 0] - cu) ** 2 + (uv[:, 1] - cv) ** 2) / radius ** 2
        total += np.exp(-r2)[:, None] * np.asarray(d)[None]
    idx = np.nonzero(np.linalg.norm(total, axis=1) > 0.02)[0]
    return idx.astype(np.int32), _round(total[idx], 4)


def _param_values(stage, prim_path: str, frames: np.ndarray, params: np.ndarray) -> None:
    """Author blendShapeWeights and jawRotate samples (params (T, 13)) at time codes ``frames``."""
    anim = UsdSkel.Animation.Get(stage, prim_path)
    weights = anim.GetBlendShapeWeightsAttr()
    jaw = anim.GetPrim().GetAttribute(face.JAW_PARAMETER)
    for tc, row in zip(frames, _round(params, 4)):
        weights.Set(Vt.FloatArray(row[:-1].astype(np.float32).tolist()), Usd.TimeCode(float(tc)))
        jaw.Set(float(row[-1]), Usd.TimeCode(float(tc)))


def _define_anim(stage, path: str, doc: str) -> UsdSkel.Animation:
    anim = UsdSkel.Animation.Define(stage, path)
    anim.CreateJointsAttr(Vt.TokenArray(["head"]))
    anim.CreateTranslationsAttr(Vt.Vec3fArray([Gf.Vec3f(0, 0, 0)]))
    anim.CreateRotationsAttr(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)]))
    anim.CreateScalesAttr(Vt.Vec3hArray([Gf.Vec3h(1, 1, 1)]))
    anim.CreateBlendShapesAttr(Vt.TokenArray(list(face.CHARACTER_SHAPES)))
    anim.CreateBlendShapeWeightsAttr(Vt.FloatArray([0.0] * len(face.CHARACTER_SHAPES)))
    jaw = anim.GetPrim().CreateAttribute(face.JAW_PARAMETER, Sdf.ValueTypeNames.Float)
    jaw.Set(0.0)
    jaw.SetCustomDataByKey("units", "degrees")
    jaw.SetDocumentation(f"Jaw opening rotation in degrees (0 = closed, about {face.JAW_RANGE_DEG:g} = wide open).")
    anim.GetPrim().SetDocumentation(doc)
    return anim


def write_character(folder: Path) -> None:
    stage = _new_layer(folder / "character.usda",
                       "Character 'Mira': 12 blend shapes and a jawRotate control (degrees); pose library and "
                       "the previous shot's animation under /Library.")
    root = UsdSkel.Root.Define(stage, "/Character")
    UsdGeom.XformCommonAPI(root.GetPrim()).SetTranslate(Gf.Vec3d(*CHARACTER_OFFSET))
    skel = UsdSkel.Skeleton.Define(stage, "/Character/Skel")
    skel.CreateJointsAttr(Vt.TokenArray(["head"]))
    skel.CreateBindTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    skel.CreateRestTransformsAttr(Vt.Matrix4dArray([Gf.Matrix4d(1)]))
    _define_anim(stage, CHARACTER_ANIM, "The character's animation: the retarget output is written here.")
    UsdSkel.BindingAPI.Apply(skel.GetPrim()).CreateAnimationSourceRel().SetTargets([Sdf.Path(CHARACTER_ANIM)])

    pts, counts, indices, uv = _face_mesh()
    mesh = UsdGeom.Mesh.Define(stage, "/Character/Face")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(indices))
    mesh.CreateSubdivisionSchemeAttr("none")
    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateJointIndicesPrimvar(True, 1).Set(Vt.IntArray([0]))
    binding.CreateJointWeightsPrimvar(True, 1).Set(Vt.FloatArray([1.0]))
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1))
    targets = []
    for name in face.CHARACTER_SHAPES:
        shape = UsdSkel.BlendShape.Define(stage, f"/Character/Face/{name}")
        idx, off = _shape_offsets(uv, name)
        shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(off.astype(np.float32)))
        shape.CreatePointIndicesAttr(Vt.IntArray(idx.tolist()))
        targets.append(shape.GetPath())
    binding.CreateBlendShapesAttr(Vt.TokenArray(list(face.CHARACTER_SHAPES)))
    binding.CreateBlendShapeTargetsRel().SetTargets(targets)

    stage.DefinePrim("/Library", "Scope")
    _define_anim(stage, "/Library/Poses", "Pose library: the animator's poses for the labelled frames (pose i at time i).")
    take_weights = face.scripted_weights(N_FRAMES)
    poses = face.character_response(take_weights[list(LABEL_FRAMES)])
    _param_values(stage, "/Library/Poses", np.arange(1, len(LABEL_FRAMES) + 1), poses)
    _define_anim(stage, "/Library/PreviousShot", "Existing animation of the character (its previous shot).")
    _param_values(stage, "/Library/PreviousShot", np.arange(START, START + PREVIOUS_FRAMES),
                  face.character_response(previous_weights()))
    stage.SetDefaultPrim(root.GetPrim())
    stage.GetRootLayer().Save()


def write_correspondences(folder: Path) -> None:
    stage = _new_layer(folder / "correspondences.usda",
                       "Labelled pairs (mocap frame <-> pose-library pose) and unlabelled training ranges.")
    stage.DefinePrim("/Correspondences", "Scope")
    for i, frame in enumerate(LABEL_FRAMES):
        prim = stage.DefinePrim(f"/Correspondences/Label_{i + 1:02d}", "RetargetLabel")
        prim.CreateRelationship("source").SetTargets([Sdf.Path(MARKERS_PATH)])
        prim.CreateAttribute("sourceTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(START + frame))
        prim.CreateRelationship("poseAnimation").SetTargets([Sdf.Path("/Library/Poses")])
        prim.CreateAttribute("poseTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(i + 1))
    perf = stage.DefinePrim("/Correspondences/Performance", "RetargetUnlabeledSource")
    perf.CreateRelationship("source").SetTargets([Sdf.Path(MARKERS_PATH)])
    perf.CreateAttribute("startTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(START))
    perf.CreateAttribute("endTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(START + N_FRAMES - 1))
    perf.CreateAttribute("sampleCount", Sdf.ValueTypeNames.Int).Set(0)
    prev = stage.DefinePrim("/Correspondences/PreviousShot", "RetargetUnlabeledSource")
    prev.CreateRelationship("source").SetTargets([Sdf.Path("/Library/PreviousShot")])
    prev.CreateAttribute("sampleCount", Sdf.ValueTypeNames.Int).Set(0)
    stage.SetDefaultPrim(stage.GetPrimAtPath("/Correspondences"))
    stage.GetRootLayer().Save()


def write_graph(folder: Path) -> None:
    from usdretarget_nodes.graphs import author_default_graph

    stage = _new_layer(folder / "graph.usda", "The retarget graph of the shot: one RetargetNode per step.")
    author_default_graph(
        stage, GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences", character=CHARACTER_ANIM,
        extra_parameters=(face.JAW_PARAMETER,), model_path=f"./{MODEL_FILE}",
    )
    stage.SetDefaultPrim(stage.GetPrimAtPath(GRAPH_PATH))
    stage.GetRootLayer().Save()


def write_generative_graph(folder: Path) -> None:
    """``generative_graph.usda``: the same shot through the generative family (``Retargeter()``'s default).

    It is not sublayered into the shot; run it with ``usdretarget run shot.usda --graph generative_graph.usda``
    (the file is composed over the shot, so its relationships resolve against the shot's prims)."""
    from usdretarget_nodes.generative import author_generative_graph

    stage = _new_layer(folder / GENERATIVE_GRAPH_FILE,
                       "The generative-family retarget graph of the shot (Retargeter()'s default model): "
                       "usdretarget run shot.usda --graph generative_graph.usda")
    author_generative_graph(
        stage, GENERATIVE_GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences",
        character=CHARACTER_ANIM, extra_parameters=(face.JAW_PARAMETER,), model_path=f"./{GENERATIVE_MODEL_FILE}",
    )
    stage.SetDefaultPrim(stage.GetPrimAtPath(GENERATIVE_GRAPH_PATH))
    stage.GetRootLayer().Save()


def write_shot(folder: Path) -> Path:
    stage = _new_layer(folder / f"{SHOT_NAME}.usda",
                       "Sample shot: retarget the actor's facial capture onto the character 'Mira'. "
                       "Run `usdretarget run shot.usda`; results go to shot_retargeted.usda.")
    stage.SetStartTimeCode(START)
    stage.SetEndTimeCode(START + N_FRAMES - 1)
    stage.GetRootLayer().subLayerPaths = ["./graph.usda", "./correspondences.usda", "./actor.usda", "./character.usda"]
    stage.GetRootLayer().defaultPrim = "Character"  # the deliverable: the animated character
    stage.GetRootLayer().Save()
    return folder / f"{SHOT_NAME}.usda"


def generate(folder: str | Path | None = None) -> Path:
    """Write the sample shot into ``folder`` (created; default :func:`default_dir`); returns the shot path."""
    folder = Path(folder) if folder is not None else default_dir()
    folder.mkdir(parents=True, exist_ok=True)
    take = performance()
    write_actor(folder, take)
    write_character(folder)
    write_correspondences(folder)
    write_graph(folder)
    write_generative_graph(folder)
    return write_shot(folder)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = generate(argv[0] if argv else None)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
