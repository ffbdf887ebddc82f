"""Generate the sample shot: an actor's facial mocap, a different character, labels, unlabelled ranges,
existing animation and the retarget graph, as small readable ``.usda`` layers.

``python -m usdretarget.sample_stages.generate [DIR]`` writes them into DIR (default: the package's ``sample_stages/shot``).
Deterministic: the same code writes byte-identical files (a test checks the committed ones).

Layers (root first)::

    shot.usda             24 fps, cm, Y up; sublayers the four below
    graph.usda            /Graph  (RetargetGraph of the generative family, Retargeter()'s default; one
                          RetargetNode per step)
    correspondences.usda  /Correspondences  (16 RetargetLabel pairs, 2 RetargetUnlabeledSource ranges)
    actor.usda            /Actor/Markers  (26 markers, 200 frames, head motion, occlusions)
    character.usda        /Character (SkelRoot: mesh with 12 blend shapes, SkelAnimation with a jawRotate
                          control in degrees), /Library/Poses (pose library), /Library/PreviousShot (existing
                          animation)

Not sublayered: ``paper_graph.usda`` (/PaperGraph, every step of the paper's shared GPLVM), run with
``usdretarget run shot.usda --graph paper_graph.usda``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from usdretarget.sample_stages import face
from usdretarget.usd import shot_authoring as authoring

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
PAPER_GRAPH_FILE = "paper_graph.usda"
PAPER_GRAPH_PATH = "/PaperGraph"
PAPER_MODEL_FILE = "shot_paper_model.usdc"


def default_dir() -> Path:
    """The package folder holding the committed sample shot."""
    return Path(__file__).resolve().parent / SHOT_NAME


def _new_layer(path: Path, doc: str):
    """A new layer of the shot: centimetres, Y up, FPS time codes and frames per second."""
    return authoring.create_layer(path, documentation=doc, meters_per_unit=0.01, time_codes_per_second=FPS)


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
    authoring.define_prim(stage, "/Actor", "Xform")
    authoring.define_marker_points(stage, MARKERS_PATH, names=face.MARKER_NAMES, points=take["markers"],
                                   valid=take["valid"], times=START + np.arange(N_FRAMES), capture_rate=FPS,
                                   rigid_names=face.RIGID_MARKERS, width=0.4)
    authoring.set_time_range(stage, START, START + N_FRAMES - 1)
    authoring.set_default_prim(stage, "/Actor")
    authoring.save_layer(stage)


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
    """Author blendShapeWeights and jawRotate samples (params (T, 13), rounded to 4 decimals) at time codes
    ``frames``."""
    values = _round(params, 4)
    authoring.write_animation_samples(stage, prim_path, frames, values[:, :-1],
                                      controls={face.JAW_PARAMETER: values[:, -1]})


def _define_anim(stage, path: str, doc: str) -> None:
    """A SkelAnimation of the character: the head joint at rest, its 12 blend shapes (default 0) and the
    jawRotate control (degrees, default 0)."""
    authoring.define_skel_animation(stage, path, face.CHARACTER_SHAPES, joints=("head",),
                                    default_weights=[0.0] * len(face.CHARACTER_SHAPES), documentation=doc)
    authoring.add_float_control(
        stage, path, face.JAW_PARAMETER, default=0.0, units="degrees",
        documentation=f"Jaw opening rotation in degrees (0 = closed, about {face.JAW_RANGE_DEG:g} = wide open).")


def write_character(folder: Path) -> None:
    stage = _new_layer(folder / "character.usda",
                       "Character 'Mira': 12 blend shapes and a jawRotate control (degrees); pose library and "
                       "the previous shot's animation under /Library.")
    authoring.define_skel_root(stage, "/Character", translate=CHARACTER_OFFSET)
    authoring.define_skeleton(stage, "/Character/Skel", ("head",), animation_source=CHARACTER_ANIM)
    _define_anim(stage, CHARACTER_ANIM, "The character's animation: the retarget output is written here.")

    pts, counts, indices, uv = _face_mesh()
    authoring.define_blend_shape_mesh(
        stage, "/Character/Face", skeleton="/Character/Skel", points=pts, face_vertex_counts=counts,
        face_vertex_indices=indices, blend_shapes={name: _shape_offsets(uv, name) for name in face.CHARACTER_SHAPES})

    authoring.define_prim(stage, "/Library", "Scope")
    _define_anim(stage, "/Library/Poses", "Pose library: the animator's poses for the labelled frames (pose i at time i).")
    take_weights = face.scripted_weights(N_FRAMES)
    poses = face.character_response(take_weights[list(LABEL_FRAMES)])
    _param_values(stage, "/Library/Poses", np.arange(1, len(LABEL_FRAMES) + 1), poses)
    _define_anim(stage, "/Library/PreviousShot", "Existing animation of the character (its previous shot).")
    _param_values(stage, "/Library/PreviousShot", np.arange(START, START + PREVIOUS_FRAMES),
                  face.character_response(previous_weights()))
    authoring.set_default_prim(stage, "/Character")
    authoring.save_layer(stage)


def write_correspondences(folder: Path) -> None:
    stage = _new_layer(folder / "correspondences.usda",
                       "Labelled pairs (mocap frame <-> pose-library pose) and unlabelled training ranges.")
    authoring.define_prim(stage, "/Correspondences", "Scope")
    for i, frame in enumerate(LABEL_FRAMES):
        authoring.define_label(stage, f"/Correspondences/Label_{i + 1:02d}", source=MARKERS_PATH,
                               source_time=START + frame, pose_animation="/Library/Poses", pose_time=i + 1)
    authoring.define_unlabeled_source(stage, "/Correspondences/Performance", source=MARKERS_PATH, start_time=START,
                                      end_time=START + N_FRAMES - 1)
    authoring.define_unlabeled_source(stage, "/Correspondences/PreviousShot", source="/Library/PreviousShot")
    authoring.set_default_prim(stage, "/Correspondences")
    authoring.save_layer(stage)


def write_graph(folder: Path) -> None:
    """``graph.usda`` (/Graph, sublayered into the shot): the generative family, ``Retargeter()``'s default."""
    from usdretarget_nodes.generative import author_generative_graph

    stage = _new_layer(folder / "graph.usda",
                       "The retarget graph of the shot (the generative family, Retargeter()'s default model): "
                       "one RetargetNode per step.")
    author_generative_graph(
        stage, GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences", character=CHARACTER_ANIM,
        extra_parameters=(face.JAW_PARAMETER,), model_path=f"./{MODEL_FILE}",
    )
    authoring.set_default_prim(stage, GRAPH_PATH)
    authoring.save_layer(stage)


def write_paper_graph(folder: Path) -> None:
    """``paper_graph.usda`` (/PaperGraph): every step of the paper (read, stabilise, normalise, LLE prior,
    manifold alignment, shared-GPLVM training, source map, target map, write).

    It is not sublayered into the shot; run it with ``usdretarget run shot.usda --graph paper_graph.usda``
    (the file is composed over the shot, so its relationships resolve against the shot's prims)."""
    from usdretarget_nodes.graphs import author_default_graph

    stage = _new_layer(folder / PAPER_GRAPH_FILE,
                       "The paper's retarget graph of the shot (shared GPLVM, every step of the paper): "
                       "usdretarget run shot.usda --graph paper_graph.usda")
    author_default_graph(
        stage, PAPER_GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences", character=CHARACTER_ANIM,
        extra_parameters=(face.JAW_PARAMETER,), model_path=f"./{PAPER_MODEL_FILE}",
    )
    authoring.set_default_prim(stage, PAPER_GRAPH_PATH)
    authoring.save_layer(stage)


def write_shot(folder: Path) -> Path:
    stage = _new_layer(folder / f"{SHOT_NAME}.usda",
                       "Sample shot: retarget the actor's facial capture onto the character 'Mira'. "
                       "Run `usdretarget run shot.usda`; results go to shot_retargeted.usda.")
    authoring.set_time_range(stage, START, START + N_FRAMES - 1)
    authoring.compose_root_layer(stage, ["./graph.usda", "./correspondences.usda", "./actor.usda", "./character.usda"],
                                 default_prim="Character")  # the deliverable: the animated character
    authoring.save_layer(stage)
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
    write_paper_graph(folder)
    return write_shot(folder)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    path = generate(argv[0] if argv else None)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
