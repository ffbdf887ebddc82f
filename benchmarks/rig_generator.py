"""Seeded generator of nonlinear, mixed-unit rigs driven by ARKit curves (issue 11: "one hand-made nonlinear rig
is not enough to tune against").

    rig = make_rig(seed)                 # one rig; the same callable applies to every take
    out = rig(curves, names)             # curves (T, 52) ARKit weights, columns named by ``names``
    out.Y                                # (T, k) rig parameters, rows = frames
    out.names, out.units                 # k parameter names / units ("deg", "cm", "weight", "slider", "ratio",
                                         # "percent")
    out.eye_derived                      # (k,) bool: the parameter reads an eye channel or tongueOut
    out.spread                           # (k,) std of each parameter over these rows (compute it on the
                                         # range-of-motion takes, never on the take being scored)

A rig is made of (all choices drawn from ``numpy.random.default_rng(seed)``):
  * a per-channel monotone warp g: [0, 1] → [0, 1] for every input it reads, of a random shape (power, saturating
    tanh, logistic, smoothstep, monotone piecewise-linear) blended with the identity by a random strength;
    signed inputs (left − right) get the odd extension sign(d)·g(|d|);
  * rotations in degrees: jaw pitch from jawOpen, jaw yaw from jawLeft − jawRight, gaze yaw / pitch per eye from
    the eyeLook curves; lengths in cm: jawForward and (randomly) some of the mouth's vertical channels;
  * combined and ratio sliders: a few left/right pairs become one combined slider g((L + R) / 2) and a balance
    (L − R) / (L + R + ε);
  * a few channels dropped, and one pair of unrelated channels merged into their mean;
  * every other channel kept as a warped weight (some as a 0–100 percent slider).
Inputs are clipped to [0, 1] before warping, so the units' ranges hold for any curves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdretarget.usd.channel_map import ARKIT_NAMES

__all__ = ["Warp", "RigParameter", "RigOutput", "Rig", "make_rig", "ARKIT_NAMES", "UNITS"]

#: The 52 ARKit blend-shape coefficients (Apple's order) are the default input names of a rig.
UNITS = ("deg", "cm", "weight", "slider", "ratio", "percent")
SHAPES = ("power", "tanh", "logistic", "smoothstep", "piecewise")

# pairs that may become combined + ratio sliders (never the eyes or jaw, which have their own parameters)
_PAIRABLE = ("mouthSmile", "mouthFrown", "mouthDimple", "mouthStretch", "mouthPress", "browDown", "browOuterUp",
             "cheekSquint", "noseSneer", "mouthUpperUp", "mouthLowerDown")
_LENGTH_CANDIDATES = ("mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight",
                      "mouthFunnel", "mouthPucker")


def _is_eye(name: str) -> bool:
    return name.startswith("eye") or name == "tongueOut"


# ----------------------------------------------------------------------------------------------- warps
@dataclass(frozen=True)
class Warp:
    """A monotone non-decreasing map [0, 1] → [0, 1] with g(0) = 0, g(1) = 1: (1 − strength)·x + strength·h(x),
    h of the given shape and parameter(s).  ``signed=True`` in :meth:`__call__` applies sign(x)·g(|x|) on
    [−1, 1]."""

    shape: str
    strength: float
    params: tuple[float, ...]

    def _h(self, x):
        p = self.params
        if self.shape == "power":
            return x ** p[0]
        if self.shape == "tanh":
            return np.tanh(p[0] * x) / np.tanh(p[0])
        if self.shape == "logistic":
            a, c = p
            lo, hi = 1.0 / (1.0 + np.exp(a * c)), 1.0 / (1.0 + np.exp(-a * (1.0 - c)))
            return (1.0 / (1.0 + np.exp(-a * (x - c))) - lo) / (hi - lo)
        if self.shape == "smoothstep":
            s = x * x * (3.0 - 2.0 * x)
            return s ** p[0]
        if self.shape == "piecewise":
            n = len(p) // 2
            return np.interp(x, np.r_[0.0, p[:n], 1.0], np.r_[0.0, p[n:], 1.0])
        raise ValueError(f"unknown warp shape {self.shape!r}")

    def __call__(self, x, signed: bool = False):
        x = np.asarray(x, dtype=np.float64)
        if signed:
            a = np.clip(np.abs(x), 0.0, 1.0)
            return np.sign(x) * ((1.0 - self.strength) * a + self.strength * self._h(a))
        x = np.clip(x, 0.0, 1.0)
        return (1.0 - self.strength) * x + self.strength * self._h(x)


def random_warp(rng: np.random.Generator) -> Warp:
    """One warp of a random shape and strength (strength in [0.4, 1])."""
    shape = SHAPES[int(rng.integers(len(SHAPES)))]
    strength = float(rng.uniform(0.4, 1.0))
    if shape == "power":
        g = float(np.exp(rng.uniform(np.log(0.4), np.log(2.5))))
        params = (g,)
    elif shape == "tanh":
        params = (float(rng.uniform(1.0, 4.0)),)
    elif shape == "logistic":
        params = (float(rng.uniform(4.0, 10.0)), float(rng.uniform(0.3, 0.7)))
    elif shape == "smoothstep":
        params = (float(rng.uniform(0.6, 1.6)),)
    else:
        n = int(rng.integers(2, 4))
        xs = np.sort(rng.uniform(0.1, 0.9, n))
        ys = np.sort(rng.uniform(0.05, 0.95, n))
        params = tuple(float(v) for v in np.r_[xs, ys])
    return Warp(shape, strength, params)


# ----------------------------------------------------------------------------------------------- rig
@dataclass(frozen=True)
class RigParameter:
    """One rig parameter: value = scale · f(inputs), ``kind`` in {"single", "signed", "combined", "ratio",
    "mean"}; ``inputs`` are ARKit names."""

    name: str
    unit: str
    kind: str
    inputs: tuple[str, ...]
    scale: float
    warp: Warp | None
    eps: float = 0.0

    @property
    def eye_derived(self) -> bool:
        return any(_is_eye(n) for n in self.inputs)

    def evaluate(self, c: dict) -> np.ndarray:
        x = [np.clip(c[n], 0.0, 1.0) for n in self.inputs]
        if self.kind == "single":
            v = self.warp(x[0])
        elif self.kind == "signed":
            v = self.warp(x[0] - x[1], signed=True)
        elif self.kind == "combined":
            v = self.warp(0.5 * (x[0] + x[1]))
        elif self.kind == "ratio":
            v = (x[0] - x[1]) / (x[0] + x[1] + self.eps)
        elif self.kind == "mean":
            v = self.warp(0.5 * (x[0] + x[1]))
        else:  # pragma: no cover - construction only makes the kinds above
            raise ValueError(self.kind)
        return self.scale * v


@dataclass(frozen=True)
class RigOutput:
    """Y (T, k) rig parameters; names, units (k,); eye_derived (k,) bool; spread (k,) std over Y's rows."""

    Y: np.ndarray
    names: tuple[str, ...]
    units: tuple[str, ...]
    eye_derived: np.ndarray
    spread: np.ndarray

    def __iter__(self):  # (Y, names, eye_derived, spread) unpacking
        return iter((self.Y, self.names, self.eye_derived, self.spread))


class Rig:
    """A generated rig: ``rig(curves, names=ARKIT_NAMES) -> RigOutput``.  Deterministic: the parameters are fixed
    at construction."""

    def __init__(self, seed: int, parameters: tuple[RigParameter, ...], dropped: tuple[str, ...]):
        self.seed = seed
        self.parameters = parameters
        self.dropped = dropped

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(p.unit for p in self.parameters)

    @property
    def eye_derived(self) -> np.ndarray:
        return np.array([p.eye_derived for p in self.parameters], dtype=bool)

    def __call__(self, curves, names=ARKIT_NAMES) -> RigOutput:
        curves = np.asarray(curves, dtype=np.float64)
        names = tuple(names)
        if curves.ndim != 2 or curves.shape[1] != len(names):
            raise ValueError(f"curves must be (T, {len(names)}) for {len(names)} names, got {curves.shape}")
        c = {n: curves[:, i] for i, n in enumerate(names)}
        missing = sorted({n for p in self.parameters for n in p.inputs} - set(c))
        if missing:
            raise ValueError(f"curves lack ARKit channel(s) {', '.join(missing)}")
        Y = np.column_stack([p.evaluate(c) for p in self.parameters]) if curves.shape[0] else \
            np.zeros((0, len(self.parameters)))
        spread = Y.std(axis=0) if Y.shape[0] else np.zeros(Y.shape[1])
        return RigOutput(Y, self.names, self.units, self.eye_derived, spread)

    def __repr__(self):
        return f"Rig(seed={self.seed}, k={len(self.parameters)}, dropped={self.dropped})"


def make_rig(seed: int, names=ARKIT_NAMES, *, n_pairs: int = 3, n_dropped: int = 2) -> Rig:
    """A nonlinear mixed-unit rig over the ARKit channels ``names``, every random choice from ``seed``."""
    rng = np.random.default_rng(seed)
    names = tuple(names)
    have = set(names)
    params: list[RigParameter] = []
    used: set[str] = set()

    def add(name, unit, kind, inputs, scale, warp=True, eps=0.0):
        params.append(RigParameter(name, unit, kind, tuple(inputs), float(scale),
                                   random_warp(rng) if warp else None, float(eps)))
        used.update(inputs)

    # rotations (degrees) and lengths (cm) of the jaw
    if "jawOpen" in have:
        add("jawPitch", "deg", "single", ["jawOpen"], rng.uniform(20.0, 35.0))
    if {"jawLeft", "jawRight"} <= have:
        add("jawYaw", "deg", "signed", ["jawLeft", "jawRight"], rng.uniform(8.0, 15.0))
    if "jawForward" in have:
        add("jawFwd", "cm", "single", ["jawForward"], rng.uniform(0.5, 1.2))
    # the eyes: gaze rotations (degrees), warped lids
    for side, S in (("L", "Left"), ("R", "Right")):
        look = [f"eyeLook{d}{S}" for d in ("Out", "In", "Up", "Down")]
        if set(look) <= have:
            add(f"gazeYaw{side}", "deg", "signed", look[:2], rng.uniform(25.0, 35.0))
            add(f"gazePitch{side}", "deg", "signed", look[2:], rng.uniform(20.0, 30.0))
    # combined + ratio sliders for a few left/right pairs
    pairable = [b for b in _PAIRABLE if {f"{b}Left", f"{b}Right"} <= have]
    for b in rng.permutation(pairable)[: min(n_pairs, len(pairable))]:
        b = str(b)
        add(f"{b}", "slider", "combined", [f"{b}Left", f"{b}Right"], 1.0)
        add(f"{b}Bias", "ratio", "ratio", [f"{b}Left", f"{b}Right"], 1.0, warp=False, eps=rng.uniform(0.1, 0.3))
    # channels dropped, and one pair of unrelated channels merged into their mean
    free = [n for n in names if n not in used and not _is_eye(n) and not n.startswith("jaw")]
    order = [str(n) for n in rng.permutation(free)]
    dropped = tuple(sorted(order[:n_dropped]))
    if len(order) >= n_dropped + 2:
        a, b = sorted(order[n_dropped:n_dropped + 2])
        add(f"{a}+{b}", "slider", "mean", [a, b], 1.0)
    used.update(dropped)
    # everything else: a warped weight, a length in cm, or a percent slider
    for n in names:
        if n in used:
            continue
        if n in _LENGTH_CANDIDATES and rng.random() < 0.5:
            add(f"{n}_cm", "cm", "single", [n], rng.uniform(0.5, 2.0))
        elif not _is_eye(n) and rng.random() < 0.15:
            add(f"{n}_pct", "percent", "single", [n], 100.0)
        else:
            add(n, "weight", "single", [n], 1.0)
    return Rig(int(seed), tuple(params), dropped)
