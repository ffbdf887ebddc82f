"""The accuracy protocol on ``../shared/facedata`` (the paper's Fig. 4/5 set-up, issue 6).

Source: the ICT face driven by a take's ARKit curves (ARKit → ICT names: …Left → …_L, …Right → …_R, browInnerUp and
cheekPuff to both sides, tongueOut dropped); markers are its 68 landmark vertices (mesh attribute
``facedata:landmarks68``) plus 40 more face vertices farthest-point sampled over vertices 0–9408, in METERS, with
0.5 mm Gaussian noise (seeded per take).  Target: the MakeHuman head's 52 ARKit weights; the ground truth is the
same curves.  Rows where tracking was lost are removed.

Everything here is data preparation and scoring; the models are the project's own (usdretarget.model) and the
takes are prepared by usdretarget.realdata, the same code that builds the real-data shot stage.  Deformed marker
sequences are cached as npz under benchmarks/results/cache (gitignored).
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdretarget import realdata
from usdretarget.usd.channel_map import arkit_to_ict_map

log = logging.getLogger("usdretarget.benchmarks.facedata")

REPO_ROOT = Path(__file__).resolve().parents[1]
RESULTS_DIR = REPO_ROOT / "benchmarks" / "results"
CACHE_DIR = RESULTS_DIR / "cache"

LABEL_TAKE = realdata.LABEL_TAKE
UNLABELED_TARGET_TAKE = realdata.POSE_TAKE
TUNE_TAKES = ("facial",)
REPORT_TAKES = ("S07-001", "S88-001")
NOISE_M = realdata.NOISE_M  # marker noise, metres (0.5 mm)
CACHE_VERSION = 2  # 2: takes prepared by usdretarget.realdata (the real-data shot's own code)


def facedata_root() -> Path | None:
    """``$USDRETARGET_FACEDATA`` or ``../shared/facedata`` beside the repository; None when absent."""
    env = os.environ.get("USDRETARGET_FACEDATA")
    candidate = Path(env) if env else REPO_ROOT / ".." / "shared" / "facedata"
    return candidate.resolve() if (candidate / "MANIFEST.md").is_file() else None


def arkit_to_ict(name: str, ict_names=()) -> tuple[str, ...]:
    """ICT blend-shape name(s) driven by one ARKit curve (camelCase); () for tongueOut (the shipped ARKit → ICT
    channel map, :func:`usdretarget.usd.channel_map.arkit_to_ict_map`)."""
    return tuple(arkit_to_ict_map().get(name, ()))


def ict_weight_matrix(arkit_names, ict_names) -> np.ndarray:
    """(52, S_ict) matrix A with ICT weights = ARKit curves @ A (ones where a curve drives a shape)."""
    return arkit_to_ict_map().matrix(arkit_names, ict_names)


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


def load_take(root: Path, take: str, *, cache_dir: Path | None = None, noise_m: float = NOISE_M) -> Take:
    """Curves, noisy markers and times of ``take``, prepared by :func:`usdretarget.realdata.load_take` (so the
    real-data shot and the benchmark see the same frames), cached as npz keyed by take, noise and cache version
    under ``cache_dir`` or the module's CACHE_DIR."""
    cache_dir = Path(CACHE_DIR if cache_dir is None else cache_dir)
    key = hashlib.sha1(f"{take}|{noise_m}|{CACHE_VERSION}|{realdata.N_EXTRA_MARKERS}".encode()).hexdigest()[:10]
    path = cache_dir / f"markers_{take}_{key}.npz"
    if path.is_file():
        z = np.load(path, allow_pickle=False)
        return Take(take, z["times_s"], z["curves"], z["markers"], z["marker_ids"], tuple(z["target_names"]))
    tnames = realdata.target_names(root)
    rig, ids = realdata.ict_markers(root)
    data = realdata.load_take(root, take, rig, ids, tnames, noise_m=noise_m)
    cache_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, times_s=data.times_s, curves=data.curves, markers=data.markers, marker_ids=ids,
                        target_names=np.array(tnames))
    return Take(take, data.times_s, data.curves, data.markers, ids, tnames)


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


def marker_dropouts(X: np.ndarray, *, fraction: float = 0.15, burst=(5, 30), seed: int = 0):
    """Per-marker dropouts as optical capture produces them: each marker hidden independently in bursts of
    burst[0]–burst[1] frames until about ``fraction`` of its frames are hidden.  X (T, 3M).  Returns (observed
    (T, 3M) bool, hidden_frames (T,) bool = frames with at least one marker hidden, hidden (T, M) bool)."""
    T, dx = X.shape
    M = dx // 3
    rng = np.random.default_rng(seed)
    hidden = np.zeros((T, M), dtype=bool)
    target = fraction * T
    for m in range(M):
        col = hidden[:, m]
        while col.sum() < target:
            length = int(rng.integers(burst[0], burst[1] + 1))
            start = int(rng.integers(0, max(1, T - length)))
            col[start:start + length] = True
    observed = np.repeat(~hidden, 3, axis=1)
    return observed, hidden.any(axis=1), hidden


OCCLUSION_PATTERNS = ("region", "dropout")


def occlusion_pattern(X: np.ndarray, pattern: str, seed: int = 0):
    """(observed (T, 3M) bool, hidden_frames (T,) bool) of one named pattern: "region" (:func:`occlusion`, the
    quarter of markers that move most hidden together in bursts) or "dropout" (:func:`marker_dropouts`)."""
    if pattern == "region":
        return occlusion(X, seed=seed)[:2]
    if pattern == "dropout":
        return marker_dropouts(X, seed=seed)[:2]
    raise ValueError(f"unknown occlusion pattern {pattern!r} (known: {', '.join(OCCLUSION_PATTERNS)})")


def coverage(Y_pred: np.ndarray, Y_std: np.ndarray, Y_true: np.ndarray, k: float) -> float:
    """Share of true values inside Y_pred ± k·Y_std, pooled over all frames × channels whose std is > 0
    (channels a model predicts as constant have no interval)."""
    ok = np.broadcast_to(Y_std > 0, Y_true.shape)
    inside = np.abs(Y_true - Y_pred) <= k * Y_std
    return float(inside[ok].mean()) if ok.any() else float("nan")
