"""A real-data shot from ``../shared/facedata`` that ``usdretarget run`` retargets (issue 4, item 6).

The paper's evaluation set-up on real recordings, as a complete USD shot:

* source: the ICT-FaceKit face driven by a take's ARKit curves (ARKit -> ICT through
  :func:`usdretarget.usd.channel_map.arkit_to_ict_map`), its 68 landmark vertices (``facedata:landmarks68``) plus
  40 face vertices farthest-point sampled over vertices 0..9408 as markers, in meters, with 0.5 mm Gaussian noise
  seeded per take — the same draw of markers and noise as ``benchmarks/facedata_protocol.py``;
* target: the MakeHuman head (referenced from the facedata file, decimetres: the shot takes its
  ``metersPerUnit`` 0.1), its 52 ARKit blend shapes (visemes excluded); the recorded curves are the ground truth;
* labelled pairs: frames of ``alex_rom_3`` (markers) with their curves as poses of a pose library;
* unlabelled data: frames of the test take (markers) and poses of ``alex_rom_4`` (existing character animation);
  the random draw is the benchmark's ``make_draws`` (same seed -> same frames);
* the graph: the standard retarget nodes, without head stabilisation unless rigid markers are added (by default
  the virtual markers have no head motion).

Everything lives in one marker set ``/Actor/Markers`` (30 fps time codes), in three blocks: the labelled frames
at 1001.., the unlabelled test frames at 2001.., and the performance window (real timing from the take's
timecodes) at 3001..  Layers written into ``out_dir``: shot.usda (root) sublayering graph.usda,
correspondences.usda, actor.usdc (centimetres) and character.usdc.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from usdretarget.errors import InputError
from usdretarget.usd import shot_authoring as authoring

if TYPE_CHECKING:
    from usdretarget.usd.rigs import BlendShapeRig

log = logging.getLogger("usdretarget.realdata")

ICT_RIG = "rigs/ict_facekit_face.usdc"
MH_RIG = "rigs/makehuman_arkit_head.usdc"
LABEL_TAKE = "alex_rom_3"
POSE_TAKE = "alex_rom_4"
NOISE_M = 0.0005
N_EXTRA_MARKERS = 40
FACE_VERTEX_END = 9409  # vertices 0..9408 are the face region of the ICT mesh
FPS = 30.0
LABEL_START, UNLABELED_START, PERFORMANCE_START = 1001.0, 2001.0, 3001.0
MARKERS_PATH = "/Actor/Markers"
CHARACTER_PATH = "/Character"
POSES_PATH = "/Library/Poses"
PREVIOUS_PATH = "/Library/PreviousShot"
GRAPH_PATH = "/Graph"


def facedata_root(path: str | Path | None = None) -> Path:
    """The facedata folder: ``path``, ``$USDRETARGET_FACEDATA`` or ``../shared/facedata`` beside the repository."""
    if path is None:
        env = os.environ.get("USDRETARGET_FACEDATA")
        path = Path(env) if env else Path(__file__).resolve().parents[1] / ".." / "shared" / "facedata"
    path = Path(path)
    if not (path / "MANIFEST.md").is_file():
        raise InputError(f"{path}: not a facedata folder (no MANIFEST.md)")
    return path.resolve()


@dataclass
class TakeData:
    """One take prepared like the benchmark: valid rows only. times_s (T,), curves (T, 52) in target order,
    markers (T, 3M) meters with noise, clean (T, 3M) meters without, ict_weights (T, S_ict) driving the face."""

    name: str
    times_s: np.ndarray
    curves: np.ndarray
    markers: np.ndarray
    clean: np.ndarray
    ict_weights: np.ndarray


@dataclass
class RealShot:
    """What :func:`build_real_shot` wrote: file paths, the draw, and the ground truth of the performance window.

    performance_times (N,) stage time codes of the window's frames; performance_rows (N,) their rows in the
    test take; truth (N, 52) the recorded curves there (target order); scored (N,) False for rows also used as
    unlabelled data; marker_names and valid (N, M) the performance's marker validity; mean_pose (52,) the mean
    of the training poses (the benchmark's "mean" baseline); label_rows / unlabeled_source_rows / unlabeled_target_rows the draw.
    """

    folder: Path
    shot: Path
    test_take: str
    target_names: tuple[str, ...]
    marker_ids: np.ndarray
    performance_times: np.ndarray
    performance_rows: np.ndarray
    truth: np.ndarray
    scored: np.ndarray
    label_rows: np.ndarray
    unlabeled_source_rows: np.ndarray
    unlabeled_target_rows: np.ndarray
    character_anim: str
    marker_names: tuple[str, ...] = ()
    valid: np.ndarray | None = None
    mean_pose: np.ndarray | None = None
    settings: dict = field(default_factory=dict)


# ------------------------------------------------------------------------------------------------ data
def _open(path: Path):
    from usdretarget.usd.output import open_stage

    return open_stage(path, what="facedata rig")


def target_names(root: Path) -> tuple[str, ...]:
    """The MakeHuman head's 52 ARKit names in its own blend-shape order."""
    from usdretarget.io.llf import ARKIT_NAMES
    from usdretarget.usd.rigs import read_blendshape_rig

    stage = _open(root / MH_RIG)
    rig = read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
    names = tuple(n for n in rig.names if n in ARKIT_NAMES)
    if len(names) != 52:
        raise InputError(f"{root / MH_RIG}: {len(names)} ARKit blend shapes, expected 52")
    return names


def ict_markers(root: Path):
    """(ICT rig, marker vertex ids (108,)): the 68 landmarks + 40 farthest-point face vertices."""
    from usdretarget.usd.rigs import read_blendshape_rig
    from usdretarget.usd.virtual_markers import farthest_point_sample, vertex_set

    stage = _open(root / ICT_RIG)
    rig = read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
    landmarks = vertex_set(stage, rig.mesh_path, "facedata:landmarks68")
    extra = farthest_point_sample(
        rig.neutral, N_EXTRA_MARKERS, candidates=range(min(FACE_VERTEX_END, rig.n_points)), seed_ids=landmarks
    )
    return rig, np.concatenate([landmarks, extra])


def _take_seed(take: str) -> int:
    return int.from_bytes(hashlib.sha1(take.encode()).digest()[:4], "little")


def load_take(root: Path, take: str, rig, ids: np.ndarray, names: tuple[str, ...], *, noise_m: float = NOISE_M) -> TakeData:
    """A take's valid rows: curves in target order and its virtual markers (noise seeded by the take name)."""
    from usdretarget.io.llf import read_live_link_face
    from usdretarget.usd.channel_map import arkit_to_ict_map
    from usdretarget.usd.virtual_markers import marker_trajectories

    t = read_live_link_face(root / "performances" / f"{take}.csv.gz")
    keep = t.valid
    times, curves = t.times_s[keep], t.weights[keep]
    A = arkit_to_ict_map().matrix(t.curve_names, rig.names)
    inb = {rig.names.index(n): subs for n, subs in rig.inbetweens.items()}
    W = curves @ A
    P = marker_trajectories(rig.neutral, rig.offsets, W, ids, inbetweens=inb) * float(rig.meters_per_unit)
    clean = P.reshape(P.shape[0], -1)
    rng = np.random.default_rng(_take_seed(take))
    X = clean + rng.normal(scale=noise_m, size=clean.shape)
    order = [t.curve_names.index(n) for n in names]
    return TakeData(take, times, curves[:, order], X, clean, W)


def make_draw(n_label: int, n_test: int, n_pose: int, *, draw: int = 0, max_labels: int = 40,
              n_unlabeled: int = 100, seed: int = 0):
    """Draw number ``draw`` of the benchmark's ``make_draws`` (same seed, same frames):
    (label rows (max_labels,), unlabelled source rows (n_unlabeled,), unlabelled target rows (n_unlabeled,))."""
    rng = np.random.default_rng(seed)
    for _ in range(draw + 1):
        out = (rng.choice(n_label, max_labels, replace=False), rng.choice(n_test, n_unlabeled, replace=False),
               rng.choice(n_pose, n_unlabeled, replace=False))
    return out


# ------------------------------------------------------------------------------------------------ layers
def _new_stage(path: Path, doc: str, meters_per_unit: float):
    """A new layer file at ``path`` with the shot's metadata (Y up, FPS time codes and frames per second)."""
    return authoring.create_layer(path, documentation=doc, meters_per_unit=meters_per_unit,
                                  time_codes_per_second=FPS)


def _write_anim(stage, path: str, names, times, values) -> None:
    """A SkelAnimation at ``path``: blend shapes ``names`` (B,), weights ``values`` (T, B) at time codes ``times``."""
    authoring.define_skel_animation(stage, path, names)
    authoring.write_animation_samples(stage, path, times, values)


@dataclass
class _Inputs:
    """The prepared takes and the draw: target names (52,), the ICT rig and marker vertex ids (M,), the label,
    pose and test takes, and rows of them: label_rows (n_labels,), unl_src / unl_tgt (n_unlabeled,) and
    perf_rows (N,) the performance window's rows of the test take."""

    names: tuple[str, ...]
    rig: BlendShapeRig
    ids: np.ndarray
    lab: TakeData
    pose: TakeData
    test: TakeData
    label_rows: np.ndarray
    unl_src: np.ndarray
    unl_tgt: np.ndarray
    perf_rows: np.ndarray


def _prepare(root: Path, test_take: str, *, n_labels, max_labels, n_unlabeled, draw, seed, performance,
             noise_m) -> _Inputs:
    """Load the three takes like the benchmark and draw the labelled, unlabelled and performance rows."""
    names = target_names(root)
    rig, ids = ict_markers(root)
    lab = load_take(root, LABEL_TAKE, rig, ids, names, noise_m=noise_m)
    pose = load_take(root, POSE_TAKE, rig, ids, names, noise_m=noise_m)
    test = load_take(root, test_take, rig, ids, names, noise_m=noise_m)
    if not 0 < n_labels <= max_labels:
        raise InputError(f"n_labels must be in [1, {max_labels}] (got {n_labels})")
    label_rows, unl_src, unl_tgt = make_draw(
        lab.curves.shape[0], test.curves.shape[0], pose.curves.shape[0], draw=draw, max_labels=max_labels,
        n_unlabeled=n_unlabeled, seed=seed,
    )
    perf_rows = np.arange(test.curves.shape[0])[performance]
    if perf_rows.size < 2:
        raise InputError(f"performance {performance} selects {perf_rows.size} frames of {test_take}")
    return _Inputs(names, rig, ids, lab, pose, test, label_rows[:n_labels], unl_src, unl_tgt, perf_rows)


@dataclass
class _Capture:
    """The actor's marker set: times (T,) stage time codes of the three blocks, points (T, M, 3) meters,
    valid (T, M), marker_names (M,) and the rigid ones."""

    times: np.ndarray
    points: np.ndarray
    valid: np.ndarray
    marker_names: list[str]
    rigid_names: tuple[str, ...] = ()


def _virtual_capture(d: _Inputs) -> _Capture:
    """The benchmark's markers in three blocks: labelled frames at LABEL_START.., unlabelled test frames at
    UNLABELED_START.., the performance at PERFORMANCE_START.. with the take's real timing (FPS time codes)."""
    times = np.concatenate([
        LABEL_START + np.arange(d.label_rows.size),
        UNLABELED_START + np.arange(d.unl_src.size),
        PERFORMANCE_START + (d.test.times_s[d.perf_rows] - d.test.times_s[d.perf_rows[0]]) * FPS,
    ])
    X = np.vstack([d.lab.markers[d.label_rows], d.test.markers[d.unl_src], d.test.markers[d.perf_rows]])
    M = d.ids.size
    points = X.reshape(-1, M, 3)
    marker_names = [f"landmark{k:02d}" for k in range(68)] + [f"face{k:02d}" for k in range(M - 68)]
    return _Capture(times, points, np.ones(points.shape[:2], dtype=bool), marker_names)


def _add_rigid_markers(cap: _Capture, d: _Inputs, root: Path, n_rigid: int, noise_m: float, rng) -> None:
    """Append ``n_rigid`` markers on ICT's ``facedata:rigidVertices`` (farthest-point sampled, noisy, flagged
    rigid) to every frame of ``cap``."""
    from usdretarget.usd.virtual_markers import farthest_point_sample, marker_trajectories, vertex_set

    rig = d.rig
    ict_stage = _open(root / ICT_RIG)
    rigid_ids = np.setdiff1d(vertex_set(ict_stage, rig.mesh_path, "facedata:rigidVertices"), d.ids)
    rigid_ids = farthest_point_sample(rig.neutral, n_rigid, candidates=rigid_ids)
    W = np.vstack([d.lab.ict_weights[d.label_rows], d.test.ict_weights[d.unl_src], d.test.ict_weights[d.perf_rows]])
    R = marker_trajectories(rig.neutral, rig.offsets, W, rigid_ids) * float(rig.meters_per_unit)
    R = R + rng.normal(scale=noise_m, size=R.shape)
    cap.points = np.concatenate([cap.points, R], axis=1)
    cap.valid = np.ones(cap.points.shape[:2], dtype=bool)
    cap.rigid_names = tuple(f"rigid{k:02d}" for k in range(n_rigid))
    cap.marker_names += list(cap.rigid_names)


def _add_head_motion(cap: _Capture, d: _Inputs, rotation_deg: float, translation_m: float, rng) -> None:
    """Move every marker of ``cap`` rigidly with a smooth head motion about the markers' centroid."""
    from usdretarget.usd.virtual_markers import apply_transforms, head_motion

    if len(cap.rigid_names) < 3:
        raise InputError("head motion needs n_rigid >= 3 rigid markers for the graph to stabilise the head")
    pivot = d.rig.neutral[d.ids].mean(0) * float(d.rig.meters_per_unit)
    H = head_motion(cap.times / FPS, rotation_deg=rotation_deg, translation_m=translation_m,
                    pivot_m=pivot, random_state=rng.integers(2**32))
    cap.points = apply_transforms(cap.points, H)


def _add_occlusion(cap: _Capture, n_perf: int, rate_hz: float, duration_s: float, rng) -> None:
    """Occlusion bursts in the last ``n_perf`` frames (the performance): invalid there, points 0."""
    from usdretarget.usd.virtual_markers import occlusion_mask

    cap.valid[-n_perf:] = occlusion_mask(n_perf, cap.points.shape[1], rate_hz=rate_hz, mean_duration_s=duration_s,
                                         frame_rate=FPS, random_state=rng.integers(2**32))
    cap.points = np.where(cap.valid[:, :, None], cap.points, 0.0)


def _write_actor(out: Path, cap: _Capture, test_take: str) -> None:
    """actor.usdc (centimetres): ``cap`` as the marker set MARKERS_PATH."""
    from usdretarget.usd.markers import MarkerSet, write_markers

    actor = _new_stage(out / "actor.usdc", f"Virtual markers on the ICT face: labelled frames of {LABEL_TAKE} at "
                       f"{LABEL_START:g}.., unlabelled frames of {test_take} at {UNLABELED_START:g}.., the "
                       f"performance ({test_take}) at {PERFORMANCE_START:g}..", 0.01)
    authoring.define_prim(actor, "/Actor", "Xform", default_prim=True)
    authoring.set_time_range(actor, cap.times[0], cap.times[-1])
    ms = MarkerSet(names=tuple(cap.marker_names), points=cap.points, valid=cap.valid, times=cap.times,
                   time_codes_per_second=FPS, prim_path=MARKERS_PATH, rigid_names=cap.rigid_names, capture_rate=FPS,
                   source=f"virtual markers, facedata {test_take}")
    write_markers(actor.GetRootLayer(), MARKERS_PATH, ms, meters_per_unit=0.01)
    authoring.save_layer(actor)


def _write_character(out: Path, root: Path, d: _Inputs) -> str:
    """character.usdc: the MakeHuman head by reference, the pose library (label poses at 1..) and the existing
    animation (pose-take poses at 1..). Returns the character's SkelAnimation path."""
    char = _new_stage(out / "character.usdc", "The MakeHuman head (referenced from facedata), its pose library "
                      f"(label poses of {LABEL_TAKE}) and existing animation ({POSE_TAKE} poses).", 0.1)
    authoring.define_prim(char, CHARACTER_PATH, "SkelRoot", default_prim=True)
    authoring.add_reference(char, CHARACTER_PATH, os.path.relpath(root / MH_RIG, out), "/MakeHumanHead")
    authoring.define_prim(char, "/Library", "Scope")
    _write_anim(char, POSES_PATH, d.names, 1.0 + np.arange(d.label_rows.size), d.lab.curves[d.label_rows])
    _write_anim(char, PREVIOUS_PATH, d.names, 1.0 + np.arange(d.unl_tgt.size), d.pose.curves[d.unl_tgt])
    authoring.save_layer(char)
    return f"{CHARACTER_PATH}/Skel/Anim"


def _write_correspondences(out: Path, d: _Inputs) -> None:
    """correspondences.usda: one RetargetLabel per labelled pair and the two unlabelled sources of the draw."""
    label_rows = d.label_rows
    corr = _new_stage(out / "correspondences.usda", f"{label_rows.size} labelled pairs ({LABEL_TAKE} frames <-> "
                      "pose-library poses) and the unlabelled sources of the draw.", 0.1)
    authoring.define_prim(corr, "/Correspondences", "Scope", default_prim=True)
    for i in range(label_rows.size):
        authoring.define_label(corr, f"/Correspondences/Label_{i + 1:02d}", source=MARKERS_PATH,
                               source_time=LABEL_START + i, pose_animation=POSES_PATH, pose_time=1.0 + i,
                               custom_data={"facedata:row": int(label_rows[i])})
    for name, src, start, count in (("Performance", MARKERS_PATH, UNLABELED_START, d.unl_src.size),
                                    ("PreviousShot", PREVIOUS_PATH, 1.0, d.unl_tgt.size)):
        authoring.define_unlabeled_source(corr, f"/Correspondences/{name}", source=src, start_time=start,
                                          end_time=start + count - 1)
    authoring.save_layer(corr)


def _write_graph(out: Path, anim_path: str, settings: dict, *, stabilize: bool) -> None:
    """graph.usda: the standard retarget graph (see :func:`_author_graph`) with the model ``settings``."""
    graph = _new_stage(out / "graph.usda", "Retarget graph of the real-data shot.", 0.1)
    _author_graph(graph, anim_path=anim_path, stabilize=stabilize, **settings)
    authoring.set_default_prim(graph, GRAPH_PATH)
    authoring.save_layer(graph)


def _write_shot(out: Path, times: np.ndarray, test_take: str, facedata_info: dict) -> None:
    """shot.usda: the root layer sublayering the graph, correspondences, actor and character layers; the
    build settings in its customLayerData ``facedata``."""
    shot = _new_stage(out / "shot.usda", f"Real-data shot: {test_take} virtual markers on the ICT face retargeted "
                      "onto the MakeHuman head. Run `usdretarget run shot.usda`.", 0.1)
    authoring.set_time_range(shot, times[0], times[-1])
    authoring.compose_root_layer(shot, ["./graph.usda", "./correspondences.usda", "./actor.usdc", "./character.usdc"],
                                 default_prim=CHARACTER_PATH, custom_layer_data={"facedata": facedata_info})
    authoring.save_layer(shot)


def build_real_shot(
    out_dir: str | Path,
    *,
    facedata: str | Path | None = None,
    test_take: str = "S07-001",
    n_labels: int = 20,
    max_labels: int = 40,
    n_unlabeled: int = 100,
    draw: int = 0,
    seed: int = 0,
    performance: slice = slice(0, 300),
    noise_m: float = NOISE_M,
    max_iter: int = 250,
    latent_dim: int = 8,
    n_neighbors: int = 8,
    mode: str = "online",
    n_rigid: int = 0,
    head_rotation_deg: float = 0.0,
    head_translation_m: float = 0.0,
    occlusion_rate_hz: float = 0.0,
    occlusion_duration_s: float = 0.5,
) -> RealShot:
    """Write the real-data shot into ``out_dir`` (created) and return what it holds (see the module docstring).

    The draw equals the benchmark's ``make_draws(n_draws > draw, ..., max_labels, n_unlabeled, seed)[draw]``;
    the graph's random state is ``seed + draw`` as the benchmark's models'.  ``performance`` selects the rows of
    the test take's valid frames that form the performance to retarget.

    A harder capture (off by default, which keeps the benchmark's exact markers): ``n_rigid`` extra markers on
    ICT's ``facedata:rigidVertices`` (flagged rigid, so the graph stabilises the head), smooth rigid head motion
    (``head_rotation_deg`` / ``head_translation_m``) over the whole marker set, and occlusion bursts in the
    performance block (``occlusion_rate_hz`` per marker, mean ``occlusion_duration_s``; labelled and unlabelled
    frames stay complete because training needs every marker). One seed (``seed + draw``) draws them all.
    """
    root = facedata_root(facedata)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    d = _prepare(root, test_take, n_labels=n_labels, max_labels=max_labels, n_unlabeled=n_unlabeled, draw=draw,
                 seed=seed, performance=performance, noise_m=noise_m)
    perf_rows, n_perf = d.perf_rows, d.perf_rows.size

    cap = _virtual_capture(d)
    rng = np.random.default_rng([seed + draw, 4])  # one stream, drawn in this order: rigid, head, occlusion
    if n_rigid:
        _add_rigid_markers(cap, d, root, n_rigid, noise_m, rng)
    if head_rotation_deg > 0 or head_translation_m > 0:
        _add_head_motion(cap, d, head_rotation_deg, head_translation_m, rng)
    if occlusion_rate_hz > 0:
        _add_occlusion(cap, n_perf, occlusion_rate_hz, occlusion_duration_s, rng)
    _write_actor(out, cap, test_take)
    anim_path = _write_character(out, root, d)
    _write_correspondences(out, d)

    settings = {"max_iter": max_iter, "latent_dim": latent_dim, "n_neighbors": n_neighbors, "mode": mode,
                "random_state": seed + draw, "n_unlabeled": n_unlabeled}
    _write_graph(out, anim_path, settings, stabilize=bool(cap.rigid_names))
    _write_shot(out, cap.times, test_take, {
        "testTake": test_take, "labelTake": LABEL_TAKE, "poseTake": POSE_TAKE, "nLabels": int(d.label_rows.size),
        "nUnlabeled": int(n_unlabeled), "draw": int(draw), "seed": int(seed), "noiseM": float(noise_m),
        "performanceFirstRow": int(perf_rows[0]), "performanceFrames": int(n_perf), "rigidMarkers": int(n_rigid),
        "headRotationDeg": float(head_rotation_deg), "headTranslationM": float(head_translation_m),
        "occlusionRateHz": float(occlusion_rate_hz)})

    return _real_shot(out, test_take, d, cap, anim_path, settings)


def _real_shot(out: Path, test_take: str, d: _Inputs, cap: _Capture, anim_path: str, settings: dict) -> RealShot:
    """What the shot holds; the performance is the last N = len(perf_rows) frames of the marker set."""
    perf_rows, n_perf = d.perf_rows, d.perf_rows.size
    return RealShot(
        folder=out, shot=out / "shot.usda", test_take=test_take, target_names=d.names, marker_ids=d.ids,
        performance_times=cap.times[-n_perf:], performance_rows=perf_rows, truth=d.test.curves[perf_rows],
        scored=~np.isin(perf_rows, d.unl_src), label_rows=d.label_rows, unlabeled_source_rows=d.unl_src,
        unlabeled_target_rows=d.unl_tgt, character_anim=anim_path,
        marker_names=tuple(cap.marker_names), valid=cap.valid[-n_perf:],
        mean_pose=np.vstack([d.lab.curves[d.label_rows], d.pose.curves[d.unl_tgt]]).mean(axis=0),
        settings=settings,
    )


def _author_graph(stage, *, anim_path, random_state, latent_dim, n_neighbors, n_unlabeled, max_iter, mode,
                  stabilize) -> None:
    """The project's standard graph (usdretarget_nodes.graphs.author_default_graph) with the MakeHuman visemes
    excluded, one scale for the target (as the benchmark), and, without rigid markers, no head stabilisation
    (markers wired straight from ReadMarkers)."""
    import usdretarget_nodes as N
    from usdretarget.graph.usd_graph import author_node
    from usdretarget_nodes.graphs import author_default_graph

    author_default_graph(stage, GRAPH_PATH, markers=MARKERS_PATH, correspondences="/Correspondences",
                         character=anim_path, model_path="", random_state=random_state, latent_dim=latent_dim,
                         n_neighbors=n_neighbors, n_unlabeled=n_unlabeled, max_iter=max_iter, mode=mode,
                         per_column_y=False)
    p = f"{GRAPH_PATH}/"
    author_node(stage, p + "Character", N.ReadCharacterParameters, values={"exclude": ["viseme_*"]})
    if stabilize:
        return
    author_node(stage, p + "Correspondences", N.ReadCorrespondences, connect={"markers": "ReadMarkers.markers"})
    author_node(stage, p + "SourceMap", N.SourceMap, connect={"markers": "ReadMarkers.markers"})
    authoring.remove_property(stage, p + "SourceMap", "inputs:transforms")
    authoring.remove_prim(stage, p + "Stabilize")


def read_retargeted(shot: RealShot, output: str | Path | None = None) -> np.ndarray:
    """(N, 52) weights the run wrote on the character at the performance frames (target order)."""
    from usdretarget.usd.output import open_stage
    from usdretarget.usd.rigs import read_parameters

    path = Path(output) if output else shot.folder / "shot_retargeted.usda"
    stage = open_stage(path, what="retargeted shot")
    track = read_parameters(stage, shot.character_anim, times=shot.performance_times)
    return track.select(shot.target_names).values


def main(argv: list[str] | None = None) -> int:
    """``python -m usdretarget.realdata OUT_DIR [--facedata DIR] [--take S07-001] [--labels 20] [--frames 300]
    [--hard]``; exit 2 (no traceback) when the facedata folder or a take is missing."""
    import argparse

    from usdretarget.errors import InputError

    parser = argparse.ArgumentParser(
        prog="python -m usdretarget.realdata",
        description=(
            "Write a complete USD shot from the recorded face data (Live Link Face takes with their ARKit curves): "
            "virtual markers on the ICT face driven by a take's curves, the MakeHuman head as the character with "
            "its ARKit shapes, labelled pairs from a range-of-motion take and the graph. Run it with "
            "`usdretarget run OUT_DIR/shot.usda`."
        ),
    )
    parser.add_argument("out_dir", metavar="OUT_DIR", help="folder for the shot's layers (created)")
    parser.add_argument("--facedata", metavar="DIR",
                        help="the face data folder (the one holding MANIFEST.md; default: $USDRETARGET_FACEDATA, "
                             "else ../shared/facedata beside the source tree)")
    parser.add_argument("--take", default="S07-001", help="take to retarget (default S07-001)")
    parser.add_argument("--labels", type=int, default=20, help="labelled pairs (default 20)")
    parser.add_argument("--frames", type=int, default=300, help="performance frames (default 300; 0: the whole take)")
    parser.add_argument("--draw", type=int, default=0, help="random draw of labelled frames (default 0)")
    parser.add_argument("--hard", action="store_true", help="6 rigid markers, head motion and occlusion bursts")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    hard = dict(n_rigid=6, head_rotation_deg=4.0, head_translation_m=0.02, occlusion_rate_hz=0.3) if args.hard else {}
    try:
        shot = build_real_shot(args.out_dir, facedata=args.facedata, test_take=args.take, n_labels=args.labels,
                               draw=args.draw, performance=slice(0, args.frames or None), **hard)
    except InputError as exc:
        log.error("%s", exc)
        return 2
    log.info("wrote %s: run it with `usdretarget run %s`", shot.shot, shot.shot)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())


__all__ = ["RealShot", "TakeData", "build_real_shot", "load_take", "make_draw", "read_retargeted", "target_names"]
