"""Generate the "train once, map many" sample: two shots of one actor and one character sharing a trained model.

``python -m usdretarget.sample_stages.shared_model DIR`` writes (deterministic: the same files every time)::

    DIR/character.usda         the sample shot's character "Mira" (with its pose library and previous shot)
    DIR/s010/s010.usda         trains: the sample shot's capture and labels, the generative graph
                               (FitLinearMap writes s010_model.usdc beside the shot)
    DIR/s020/s020.usda         maps: another take of the same actor (200 frames), a graph that reads
                               ../s010/s010_model.usdc with LoadModel (no labels, no training)

``usdretarget batch DIR/s010/s010.usda DIR/s020/s020.usda`` trains once (s010) and then maps s020 with that model.
The same pieces build long shots for the batch benchmark (:func:`performance`, :func:`write_actor`,
:func:`write_training_shot`).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
from usdretarget.usd import shot_authoring as A

from usdretarget.sample_stages import face

SAMPLE_SHOT = Path(__file__).resolve().parent / "shot"
FPS = 24.0
START = 1
BLOCK = 200  # frames of one scripted block of the performance
MARKERS_PATH = "/Actor/Markers"
CHARACTER_ANIM = "/Character/Anim"
GRAPH_PATH = "/Graph"
TRAIN_SHOT, MAP_SHOT = "s010", "s020"
MAP_SEED = 20
#: first frames (within a block) of the seeded 5-frame occlusions: clear of the sample's labelled frames
OCCLUSION_STARTS = (40, 75, 90, 130, 155, 170)


def performance(n_frames: int, seed: int, *, shift_first: bool = False) -> dict[str, np.ndarray]:
    """A take of the sample actor: world markers (T, M, 3) cm and valid (T, M), T = ``n_frames``.

    The take is blocks of :data:`BLOCK` frames of the sample's scripted performance, each shifted in time by a
    seeded amount (the first block unshifted unless ``shift_first``, so the sample's labelled frames still show
    the labelled expressions), under the sample's head motion, with seeded marker noise (0.01 cm) and two
    seeded 5-frame occlusions per block (never on the sample's labelled frames). Invalid points hold the last valid value (never NaN)."""
    rng = np.random.default_rng(seed)
    n_blocks = -(-n_frames // BLOCK)
    shifts = rng.uniform(0.0, BLOCK, n_blocks)
    if not shift_first:
        shifts[0] = 0.0
    weights = np.concatenate([face.scripted_weights(BLOCK, shift=float(s)) for s in shifts])[:n_frames]
    local = face.actor_markers(weights) + rng.uniform(-0.01, 0.01, (n_frames, len(face.MARKER_NAMES), 3))
    world = face.to_world(local, face.head_motion(n_frames))
    valid = np.ones(world.shape[:2], dtype=bool)
    movable = [i for i, n in enumerate(face.MARKER_NAMES) if n not in face.RIGID_MARKERS]
    for b in range(n_blocks):
        for m in rng.choice(movable, 2, replace=False):
            first = b * BLOCK + int(rng.choice(OCCLUSION_STARTS))
            valid[first:min(first + 5, n_frames), m] = False
    for t in range(1, n_frames):
        hidden = ~valid[t]
        world[t, hidden] = world[t - 1, hidden]
    return {"markers": np.round(world, 3) + 0.0, "valid": valid}


def _new_layer(path: Path, doc: str, n_frames: int | None = None):
    stage = A.create_layer(path, documentation=doc, meters_per_unit=0.01, time_codes_per_second=FPS)
    if n_frames is not None:
        A.set_time_range(stage, START, START + n_frames - 1)
    return stage


def write_actor(path: Path, take: dict[str, np.ndarray]) -> Path:
    """The actor layer at ``path`` (``.usda`` or ``.usdc``): ``/Actor/Markers`` (a MocapMarkersAPI Points prim,
    24 fps, cm) of ``take``."""
    markers, valid = take["markers"], take["valid"]
    n = markers.shape[0]
    stage = _new_layer(path, f"Actor facial capture: {len(face.MARKER_NAMES)} markers, {n} frames at 24 fps, cm.", n)
    A.define_prim(stage, "/Actor", "Xform")
    A.define_marker_points(stage, MARKERS_PATH, names=face.MARKER_NAMES, points=markers, valid=valid,
                           times=START + np.arange(n), capture_rate=FPS, rigid_names=face.RIGID_MARKERS, width=0.4)
    A.set_default_prim(stage, "/Actor")
    A.save_layer(stage)
    return path


def _write_shot(path: Path, sublayers: list[str], n_frames: int, doc: str) -> Path:
    stage = _new_layer(path, doc, n_frames)
    A.compose_root_layer(stage, sublayers, default_prim="Character")
    A.save_layer(stage)
    return path


def write_train_graph(path: Path, model_path: str = "./model.usdc") -> Path:
    """A generative-family graph that trains on the shot's labels and writes its model (``modelPath``)."""
    from usdretarget_nodes.generative import author_generative_graph

    stage = _new_layer(path, "Retarget graph: train the generative model on this shot's labels, then map it.")
    author_generative_graph(stage, GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences",
                            character=CHARACTER_ANIM, extra_parameters=(face.JAW_PARAMETER,), model_path=model_path)
    A.set_default_prim(stage, GRAPH_PATH)
    A.save_layer(stage)
    return path


def write_map_graph(path: Path, model_path: str) -> Path:
    """A graph that maps the shot with a model layer trained elsewhere (LoadModel, generative mapping nodes)."""
    from usdretarget.graph.usd_graph import author_graph, author_node
    from usdretarget_nodes import LoadModel
    from usdretarget_nodes.generative import GenerativeSourceMap, GenerativeTargetMap
    from usdretarget_nodes.graphs import author_inputs, author_outputs

    stage = _new_layer(path, f"Retarget graph: map this shot with the model layer {model_path} (no training).")
    author_graph(stage, GRAPH_PATH)
    p = f"{GRAPH_PATH}/"
    src = author_inputs(stage, p, character=CHARACTER_ANIM, extra_parameters=(face.JAW_PARAMETER,),
                        markers=MARKERS_PATH)
    author_node(stage, p + "Model", LoadModel, values={"modelPath": model_path})
    author_outputs(stage, p, model="Model.model", src=src, mode="online", source_map=GenerativeSourceMap,
                   target_map=GenerativeTargetMap)
    A.set_default_prim(stage, GRAPH_PATH)
    A.save_layer(stage)
    return path


def write_training_shot(folder: Path, name: str, take: dict[str, np.ndarray], character: str,
                        usdc_actor: bool = False) -> Path:
    """``folder/name.usda``: a shot that trains on the sample's labels (copied correspondences) over ``take``
    (its first :data:`BLOCK` frames must be the unshifted sample performance) and maps it; ``character``: the
    character layer's path relative to ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(SAMPLE_SHOT / "correspondences.usda", folder / "correspondences.usda")
    actor = write_actor(folder / ("actor.usdc" if usdc_actor else "actor.usda"), take)
    write_train_graph(folder / "graph.usda")
    n = take["markers"].shape[0]
    return _write_shot(folder / f"{name}.usda", ["./graph.usda", "./correspondences.usda", f"./{actor.name}",
                                                  character], n,
                       f"Shot {name}: trains the generative model on its labels and maps its {n} frames.")


def generate(folder: str | Path) -> tuple[Path, Path]:
    """Write the sample into ``folder`` (created); returns (the training shot, the mapping shot)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(SAMPLE_SHOT / "character.usda", folder / "character.usda")
    train = folder / TRAIN_SHOT
    train.mkdir(exist_ok=True)
    shutil.copyfile(SAMPLE_SHOT / "actor.usda", train / "actor.usda")
    shutil.copyfile(SAMPLE_SHOT / "correspondences.usda", train / "correspondences.usda")
    write_train_graph(train / "graph.usda")
    n = 200
    train_shot = _write_shot(train / f"{TRAIN_SHOT}.usda",
                             ["./graph.usda", "./correspondences.usda", "./actor.usda", "../character.usda"], n,
                             f"Shot {TRAIN_SHOT}: trains the model ({TRAIN_SHOT}_model.usdc) and maps this take.")
    mapped = folder / MAP_SHOT
    mapped.mkdir(exist_ok=True)
    write_actor(mapped / "actor.usda", performance(n, MAP_SEED, shift_first=True))
    write_map_graph(mapped / "graph.usda", f"../{TRAIN_SHOT}/{TRAIN_SHOT}_model.usdc")
    map_shot = _write_shot(mapped / f"{MAP_SHOT}.usda", ["./graph.usda", "./actor.usda", "../character.usda"], n,
                           f"Shot {MAP_SHOT}: maps this take with the model shot {TRAIN_SHOT} trains.")
    return train_shot, map_shot


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m usdretarget.sample_stages.shared_model DIR", file=sys.stderr)
        return 2
    for path in generate(argv[0]):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
