"""The accuracy protocol on ``../shared/facedata`` (the paper's Fig. 4/5 set-up, issue 6).

Source: the ICT face driven by a take's ARKit curves (ARKit → ICT names: …Left → …_L, …Right → …_R, browInnerUp and
cheekPuff to both sides, tongueOut dropped); markers are its 68 landmark vertices (mesh attribute
``facedata:landmarks68``) plus 40 more face vertices farthest-point sampled over vertices 0–9408, in METERS, with
0.5 mm Gaussian noise (seeded per take).  Target: the MakeHuman head's 52 ARKit weights; the ground truth is the
same curves.  Rows where tracking was lost are removed.

Everything here is data preparation and scoring; the models are the project's own (usdretarget.model) and the
rigs/takes are read with the project's readers (usdretarget.usd.rigs, usdretarget.io.llf).  Deformed marker
sequences are cached as npz under benchmarks/results/cache (gitignored).
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger("usdretarget.benchmarks.facedata")

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"
CACHE_DIR = RESULTS_DIR / "cache"

ICT_RIG = "rigs/ict_facekit_face.usdc"
MH_RIG = "rigs/makehuman_arkit_head.usdc"
LABEL_TAKE = "alex_rom_3"
UNLABELED_TARGET_TAKE = "alex_rom_4"
TUNE_TAKES = ("facial",)
REPORT_TAKES = ("S07-001", "S88-001")
NOISE_M = 0.0005  # marker noise, metres (0.5 mm)
N_EXTRA_MARKERS = 40
FACE_VERTEX_END = 9409  # vertices 0..9408 are the face region of the ICT mesh
CACHE_VERSION = 1


def facedata_root() -> Path | None:
    """``$USDRETARGET_FACEDATA`` or ``../shared/facedata`` beside the repository; None when absent."""
    env = os.environ.get("USDRETARGET_FACEDATA")
    candidate = Path(env) if env else REPO_ROOT / ".." / "shared" / "facedata"
    return candidate.resolve() if (candidate / "MANIFEST.md").is_file() else None


def arkit_to_ict(name: str, ict_names=()) -> tuple[str, ...]:
    """ICT blend-shape name(s) driven by one ARKit curve (camelCase); () for tongueOut.  A name the ICT rig has
    as is (jawLeft, mouthRight, ...) maps to itself."""
    try:  # H2a's map, when shipped, is the authority
        from usdretarget.usd.channel_map import arkit_to_ict_map  # type: ignore

        table = arkit_to_ict_map()
        value = table.get(name, ())
        return (value,) if isinstance(value, str) else tuple(value)
    except ImportError:
        pass
    if name == "tongueOut":
        return ()
    if name in ict_names:
        return (name,)
    if name in ("browInnerUp", "cheekPuff"):
        return (name + "_L", name + "_R")
    if name.endswith("Left"):
        return (name[:-4] + "_L",)
    if name.endswith("Right"):
        return (name[:-5] + "_R",)
    return (name,)


def ict_weight_matrix(arkit_names, ict_names) -> np.ndarray:
    """(52, S_ict) matrix A with ICT weights = ARKit curves @ A (ones where a curve drives a shape)."""
    A = np.zeros((len(arkit_names), len(ict_names)))
    index = {n: j for j, n in enumerate(ict_names)}
    for i, name in enumerate(arkit_names):
        for target in arkit_to_ict(name, tuple(ict_names)):
            if target not in index:
                raise KeyError(f"ICT rig has no blend shape {target!r} (driven by ARKit {name!r})")
            A[i, index[target]] = 1.0
    missing = [n for j, n in enumerate(ict_names) if not A[:, j].any()]
    if missing:
        log.warning("ICT shapes driven by no ARKit curve: %s", missing)
    return A


# ----------------------------------------------------------------------------------------------- takes
@dataclass
class Take:
    """One take with lost rows removed: times_s (T,), curves (T, 52) in target (MakeHuman) order, markers (T, 3M)
    metres with noise, marker_ids (M,) ICT vertex ids."""

    name: str
    times_s: np.ndarray
    curves: np.ndarray
    markers: np.ndarray
    marker_ids: np.ndarray
    target_names: tuple[str, ...]


def read_curves(root: Path, take: str):
    """(times_s (T,), curves (T, 52) in Live Link order, names) of the valid rows of ``take``."""
    from usdretarget.io.llf import read_live_link_face

    t = read_live_link_face(root / "performances" / f"{take}.csv.gz")
    keep = t.valid & np.all(np.isfinite(t.weights), axis=1)
    return t.times_s[keep], t.weights[keep], tuple(t.curve_names)


def _open(path: Path):
    from pxr import Usd

    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise FileNotFoundError(path)
    return stage


def target_names(root: Path) -> tuple[str, ...]:
    """The MakeHuman head's 52 ARKit channel names in its own blend-shape order (visemes excluded)."""
    from usdretarget.io.llf import ARKIT_NAMES
    from usdretarget.usd.rigs import read_blendshape_rig

    stage = _open(root / MH_RIG)
    rig = read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
    names = tuple(n for n in rig.names if n in ARKIT_NAMES)
    if len(names) != 52:
        raise ValueError(f"MakeHuman rig has {len(names)} ARKit channels, expected 52")
    return names


def _ict_rig(root: Path):
    from usdretarget.usd.rigs import read_blendshape_rig

    stage = _open(root / ICT_RIG)
    rig = read_blendshape_rig(stage, stage.GetDefaultPrim().GetPath())
    mesh = stage.GetPrimAtPath(rig.mesh_path)
    landmarks = np.asarray(mesh.GetAttribute("facedata:landmarks68").Get(), dtype=np.int64)
    return rig, landmarks


def farthest_points(P: np.ndarray, seed_ids: np.ndarray, n: int, candidates: np.ndarray) -> np.ndarray:
    """``n`` candidate ids picked greedily farthest from the seed set and the ones already picked."""
    d = np.min(np.linalg.norm(P[candidates, None, :] - P[None, seed_ids, :], axis=2), axis=1)
    picked = []
    for _ in range(n):
        j = int(np.argmax(d))
        picked.append(int(candidates[j]))
        d = np.minimum(d, np.linalg.norm(P[candidates] - P[candidates[j]], axis=1))
    return np.asarray(picked, dtype=np.int64)


def marker_ids(rig, landmarks: np.ndarray) -> np.ndarray:
    """68 landmarks + 40 farthest-point samples over the face vertices 0–9408 (rest pose)."""
    cand = np.setdiff1d(np.arange(min(FACE_VERTEX_END, rig.neutral.shape[0])), landmarks)
    extra = farthest_points(np.asarray(rig.neutral), landmarks, N_EXTRA_MARKERS, cand)
    return np.concatenate([landmarks, extra])


def _deform_markers(rig, ict_weights: np.ndarray, ids: np.ndarray, chunk: int = 256) -> np.ndarray:
    """(T, M, 3) positions of vertices ``ids`` in scene units, through the project's deformer."""
    from usdretarget.usd.rigs import deform

    out = np.empty((ict_weights.shape[0], ids.size, 3))
    for s in range(0, ict_weights.shape[0], chunk):
        out[s:s + chunk] = np.asarray(deform(rig, ict_weights[s:s + chunk]))[:, ids, :]
    return out


def load_take(root: Path, take: str, *, cache_dir: Path | None = None, noise_m: float = NOISE_M) -> Take:
    """Curves, noisy markers and times of ``take`` (cached npz keyed by take, noise and cache version, under
    ``cache_dir`` or the module's CACHE_DIR)."""
    cache_dir = Path(CACHE_DIR if cache_dir is None else cache_dir)
    key = hashlib.sha1(f"{take}|{noise_m}|{CACHE_VERSION}|{N_EXTRA_MARKERS}".encode()).hexdigest()[:10]
    path = cache_dir / f"markers_{take}_{key}.npz"
    if path.is_file():
        z = np.load(path, allow_pickle=False)
        return Take(take, z["times_s"], z["curves"], z["markers"], z["marker_ids"], tuple(z["target_names"]))
    times, curves, llf_names = read_curves(root, take)
    tnames = target_names(root)
    rig, landmarks = _ict_rig(root)
    ids = marker_ids(rig, landmarks)
    A = ict_weight_matrix(llf_names, tuple(rig.names))
    P = _deform_markers(rig, curves @ A, ids) * float(rig.meters_per_unit)
    rng = np.random.default_rng(int.from_bytes(hashlib.sha1(take.encode()).digest()[:4], "little"))
    X = P.reshape(P.shape[0], -1) + rng.normal(scale=noise_m, size=(P.shape[0], P.shape[1] * 3))
    order = [llf_names.index(n) for n in tnames]
    Y = curves[:, order]
    cache_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, times_s=times, curves=Y, markers=X, marker_ids=ids, target_names=np.array(tnames))
    return Take(take, times, Y, X, ids, tnames)


# ----------------------------------------------------------------------------------------------- draws
@dataclass
class Draw:
    """One paired random draw: labelled rows of the label take (nested: the first l for l labels), unlabelled
    source rows of the test take, unlabelled target rows of the pose take."""

    labels: np.ndarray
    unlabeled_source: np.ndarray
    unlabeled_target: np.ndarray


def make_draws(n_draws: int, n_label_frames: int, n_test_frames: int, n_pose_frames: int, *, max_labels: int = 40,
               n_unlabeled: int = 100, seed: int = 0) -> list[Draw]:
    """``n_draws`` draws from one seed (the same for every method and every l)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_draws):
        out.append(Draw(labels=rng.choice(n_label_frames, max_labels, replace=False),
                        unlabeled_source=rng.choice(n_test_frames, n_unlabeled, replace=False),
                        unlabeled_target=rng.choice(n_pose_frames, n_unlabeled, replace=False)))
    return out


# ----------------------------------------------------------------------------------------------- channels & scores
def eye_channels(names) -> np.ndarray:
    """Mask of the 14 eye channels (eyeBlink/LookDown/In/Out/Up/Squint/Wide, both sides)."""
    return np.array([n.startswith("eye") for n in names])


def scored_channels(names, exclude_eyes_tongue: bool) -> np.ndarray:
    """All channels, or all but the 14 eye channels and tongueOut (for the nonlinear rig also its gaze*/blink*
    parameters, which are made of eye channels)."""
    if not exclude_eyes_tongue:
        return np.ones(len(names), dtype=bool)
    eye = np.array([n.startswith(("eye", "gaze", "blink")) for n in names])
    return ~(eye | (np.asarray(names) == "tongueOut"))


def channel_spread(*Ys: np.ndarray) -> np.ndarray:
    """Per-channel spread for relative scores: the std over the range-of-motion takes' poses (a property of the
    rig's use, independent of the test take)."""
    return np.vstack(Ys).std(axis=0)


def rms(Y_pred: np.ndarray, Y_true: np.ndarray, channels: np.ndarray | None = None) -> float:
    """RMS over all frames × the chosen channels, in the units of Y (weights)."""
    if channels is not None:
        Y_pred, Y_true = Y_pred[:, channels], Y_true[:, channels]
    return float(np.sqrt(np.mean((Y_pred - Y_true) ** 2)))


def relative_rms(Y_pred: np.ndarray, Y_true: np.ndarray, spread: np.ndarray) -> float:
    """sqrt(mean_c (RMSE_c / spread_c)²) over channels with spread > 0 (per-channel relative error)."""
    ok = spread > 1e-12
    e = np.sqrt(np.mean((Y_pred[:, ok] - Y_true[:, ok]) ** 2, axis=0)) / spread[ok]
    return float(np.sqrt(np.mean(e**2)))


# ----------------------------------------------------------------------------------------------- nonlinear target
def nonlinear_rig(curves: np.ndarray, names) -> tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]:
    """A known nonlinear, mixed-unit reparameterisation of the ARKit curves (a "real rig" stand-in).

    Returns (P (T, p), parameter names, units).  Channels:
      jawRotX (deg)   = 28 · sin(π/2 · jawOpen)           saturating rotation
      jawRotY (deg)   = 12 · (jawLeft − jawRight)          signed, combined
      jawFwd (cm)     = 0.8 · jawForward
      smile (slider)  = tanh(1.5 · (smileL + smileR))       saturating combined slider
      smileBias       = (smileL − smileR) / (smileL + smileR + 0.2)   ratio (left/right balance)
      gazeYawL/R (deg), gazePitchL/R (deg) from the eyeLook curves (30° / 25° full scale)
      blinkL/R        = blink²                              (curved slider)
      browUp          = (browOuterUpL + browOuterUpR + 2·browInnerUp) / 4 ; browTilt = browOuterUpL − browOuterUpR
      mouthOpen (cm)  = 1.5 · (mouthLowerDownL + mouthLowerDownR) / 2 + 2.0 · jawOpen
      every other curve kept as is (weights).
    """
    names = list(names)
    c = {n: curves[:, i] for i, n in enumerate(names)}
    used = set()

    def g(n):
        used.add(n)
        return c[n]

    P, pn, units = [], [], []

    def add(name, value, unit):
        P.append(value)
        pn.append(name)
        units.append(unit)

    add("jawRotX", 28.0 * np.sin(0.5 * np.pi * np.clip(g("jawOpen"), 0, 1)), "deg")
    add("jawRotY", 12.0 * (g("jawLeft") - g("jawRight")), "deg")
    add("jawFwd", 0.8 * g("jawForward"), "cm")
    sl, sr = g("mouthSmileLeft"), g("mouthSmileRight")
    add("smile", np.tanh(1.5 * (sl + sr)), "slider")
    add("smileBias", (sl - sr) / (sl + sr + 0.2), "ratio")
    for side, S in (("L", "Left"), ("R", "Right")):
        add(f"gazeYaw{side}", 30.0 * (g(f"eyeLookOut{S}") - g(f"eyeLookIn{S}")), "deg")
        add(f"gazePitch{side}", 25.0 * (g(f"eyeLookUp{S}") - g(f"eyeLookDown{S}")), "deg")
        add(f"blink{side}", g(f"eyeBlink{S}") ** 2, "slider")
    bl, br = g("browOuterUpLeft"), g("browOuterUpRight")
    add("browUp", (bl + br + 2.0 * g("browInnerUp")) / 4.0, "slider")
    add("browTilt", bl - br, "slider")
    add("mouthOpen", 1.5 * 0.5 * (g("mouthLowerDownLeft") + g("mouthLowerDownRight")) + 2.0 * c["jawOpen"], "cm")
    for n in names:
        if n not in used:
            add(n, c[n], "weight")
    return np.column_stack(P), tuple(pn), tuple(units)


# ----------------------------------------------------------------------------------------------- occlusion
def occlusion(X: np.ndarray, *, fraction: float = 0.25, coverage: float = 0.30, burst=(10, 60), seed: int = 0):
    """Hide the ``fraction`` of markers that move most, together, in bursts of burst[0]–burst[1] frames until about
    ``coverage`` of the frames are hidden.  X (T, 3M).  Returns (observed (T, 3M) bool, hidden_frames (T,) bool,
    hidden_markers (k,) ids)."""
    T, dx = X.shape
    M = dx // 3
    P = X.reshape(T, M, 3)
    motion = np.sqrt(np.sum(P.var(axis=0), axis=1))
    k = max(1, int(round(fraction * M)))
    hidden_markers = np.sort(np.argsort(motion)[::-1][:k])
    rng = np.random.default_rng(seed)
    frames = np.zeros(T, dtype=bool)
    while frames.mean() < coverage:
        length = int(rng.integers(burst[0], burst[1] + 1))
        start = int(rng.integers(0, max(1, T - length)))
        frames[start:start + length] = True
    observed = np.ones((T, M, 3), dtype=bool)
    observed[np.ix_(frames, hidden_markers)] = False
    return observed.reshape(T, dx), frames, hidden_markers


def last_observed_fill(X: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """Each hidden coordinate takes its last observed value (the next observed one before the first)."""
    T = X.shape[0]
    idx = np.where(observed, np.arange(T)[:, None], -1)
    np.maximum.accumulate(idx, axis=0, out=idx)
    first = np.argmax(observed, axis=0)
    idx = np.where(idx < 0, first[None, :], idx)
    return np.take_along_axis(X, idx, axis=0)
