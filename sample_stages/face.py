"""A compact procedural actor face (26 markers, 20 expressions), a scripted performance and the character's
ground-truth response to it.  Pure numpy, deterministic (no random numbers).

Units: centimetres in the head frame (x to the actor's left, y up, z out of the face); times are frames.
"""

from __future__ import annotations

import numpy as np

#: marker name -> neutral position (cm, head frame; origin between the ears).
MARKERS: dict[str, tuple[float, float, float]] = {
    "foreheadL": (3.0, 9.0, 8.6), "foreheadR": (-3.0, 9.0, 8.6),
    "templeL": (6.4, 6.0, 5.0), "templeR": (-6.4, 6.0, 5.0), "noseBridge": (0.0, 5.2, 9.8),
    "browInnerL": (1.5, 6.6, 9.1), "browInnerR": (-1.5, 6.6, 9.1),
    "browOuterL": (4.6, 6.8, 7.7), "browOuterR": (-4.6, 6.8, 7.7),
    "lidL": (3.1, 4.6, 8.6), "lidR": (-3.1, 4.6, 8.6),
    "cheekL": (4.3, 1.0, 8.4), "cheekR": (-4.3, 1.0, 8.4),
    "nostrilL": (1.3, 1.6, 9.9), "nostrilR": (-1.3, 1.6, 9.9),
    "mouthCornerL": (2.5, -1.8, 8.9), "mouthCornerR": (-2.5, -1.8, 8.9),
    "upperLipC": (0.0, -0.9, 10.0), "upperLipL": (1.3, -1.1, 9.7), "upperLipR": (-1.3, -1.1, 9.7),
    "lowerLipC": (0.0, -2.7, 9.8), "lowerLipL": (1.3, -2.5, 9.5), "lowerLipR": (-1.3, -2.5, 9.5),
    "chin": (0.0, -5.6, 9.2), "jawL": (5.2, -3.9, 6.2), "jawR": (-5.2, -3.9, 6.2),
}
MARKER_NAMES = tuple(MARKERS)
RIGID_MARKERS = ("foreheadL", "foreheadR", "templeL", "templeR", "noseBridge")
NEUTRAL = np.array([MARKERS[n] for n in MARKER_NAMES], dtype=np.float64)  # (M, 3)

#: jaw markers rotate about the jaw hinge (x axis through this point) by up to JAW_MAX_DEG.
JAW_PIVOT = np.array([0.0, 1.0, 1.0])
JAW_MAX_DEG = 22.0
JAW_WEIGHTS = {"chin": 1.0, "lowerLipC": 0.9, "lowerLipL": 0.85, "lowerLipR": 0.85, "jawL": 0.8, "jawR": 0.8,
               "mouthCornerL": 0.4, "mouthCornerR": 0.4}

#: expression -> {marker: displacement (cm) at weight 1}; "jawOpen" is the rotation above (plus this).
EXPRESSIONS: dict[str, dict[str, tuple[float, float, float]]] = {
    "jawOpen": {"upperLipC": (0.0, 0.1, 0.0)},
    "smileL": {"mouthCornerL": (0.8, 0.7, -0.4), "cheekL": (0.2, 0.5, 0.2), "upperLipL": (0.3, 0.2, -0.1),
               "lowerLipL": (0.3, 0.1, -0.1), "lidL": (0.0, 0.15, 0.0)},
    "smileR": {"mouthCornerR": (-0.8, 0.7, -0.4), "cheekR": (-0.2, 0.5, 0.2), "upperLipR": (-0.3, 0.2, -0.1),
               "lowerLipR": (-0.3, 0.1, -0.1), "lidR": (0.0, 0.15, 0.0)},
    "frownL": {"mouthCornerL": (0.1, -0.7, 0.0), "lowerLipL": (0.0, -0.3, 0.1), "chin": (0.05, 0.2, 0.2)},
    "frownR": {"mouthCornerR": (-0.1, -0.7, 0.0), "lowerLipR": (0.0, -0.3, 0.1), "chin": (-0.05, 0.2, 0.2)},
    "browUpL": {"browInnerL": (0.0, 0.9, 0.1), "browOuterL": (0.0, 0.7, 0.0), "lidL": (0.0, 0.2, 0.0)},
    "browUpR": {"browInnerR": (0.0, 0.9, 0.1), "browOuterR": (0.0, 0.7, 0.0), "lidR": (0.0, 0.2, 0.0)},
    "browDownL": {"browInnerL": (-0.4, -0.6, 0.2), "browOuterL": (0.0, -0.3, 0.0)},
    "browDownR": {"browInnerR": (0.4, -0.6, 0.2), "browOuterR": (0.0, -0.3, 0.0)},
    "blinkL": {"lidL": (0.0, -0.6, 0.2)},
    "blinkR": {"lidR": (0.0, -0.6, 0.2)},
    "pucker": {"upperLipC": (0.0, 0.0, 0.9), "lowerLipC": (0.0, 0.1, 0.9), "mouthCornerL": (-0.7, 0.0, 0.3),
               "mouthCornerR": (0.7, 0.0, 0.3), "upperLipL": (-0.3, 0.0, 0.6), "upperLipR": (0.3, 0.0, 0.6),
               "lowerLipL": (-0.3, 0.0, 0.6), "lowerLipR": (0.3, 0.0, 0.6)},
    "funnel": {"upperLipC": (0.0, 0.4, 0.6), "lowerLipC": (0.0, -0.4, 0.6), "upperLipL": (-0.1, 0.3, 0.4),
               "upperLipR": (0.1, 0.3, 0.4), "lowerLipL": (-0.1, -0.3, 0.4), "lowerLipR": (0.1, -0.3, 0.4)},
    "upperLipUp": {"upperLipC": (0.0, 0.5, -0.1), "upperLipL": (0.0, 0.5, -0.1), "upperLipR": (0.0, 0.5, -0.1)},
    "lowerLipDown": {"lowerLipC": (0.0, -0.5, -0.1), "lowerLipL": (0.0, -0.5, -0.1), "lowerLipR": (0.0, -0.5, -0.1)},
    "cheekPuffL": {"cheekL": (0.7, 0.0, 0.5), "mouthCornerL": (0.2, 0.0, 0.2)},
    "cheekPuffR": {"cheekR": (-0.7, 0.0, 0.5), "mouthCornerR": (-0.2, 0.0, 0.2)},
    "sneerL": {"nostrilL": (0.2, 0.5, 0.0), "upperLipL": (0.1, 0.3, 0.0), "cheekL": (0.0, 0.2, 0.0)},
    "sneerR": {"nostrilR": (-0.2, 0.5, 0.0), "upperLipR": (-0.1, 0.3, 0.0), "cheekR": (0.0, 0.2, 0.0)},
    "mouthLeft": {k: (0.6, 0.0, 0.0) for k in ("mouthCornerL", "mouthCornerR", "upperLipC", "upperLipL",
                                               "upperLipR", "lowerLipC", "lowerLipL", "lowerLipR")},
}
EXPRESSION_NAMES = tuple(EXPRESSIONS)

#: the character's parameters: 12 blend shapes (weights 0..1) and a jaw rotation in degrees.
CHARACTER_SHAPES = ("browsUp", "browsAngry", "eyesClosed", "smileL", "smileR", "frownL", "frownR",
                    "mouthO", "lipsPucker", "mouthShift", "cheekPuff", "sneer")
JAW_PARAMETER = "jawRotate"
JAW_RANGE_DEG = 30.0


def _offsets() -> np.ndarray:
    """(E, M, 3) linear displacement of every marker per expression (cm)."""
    index = {n: i for i, n in enumerate(MARKER_NAMES)}
    out = np.zeros((len(EXPRESSION_NAMES), len(MARKER_NAMES), 3))
    for e, name in enumerate(EXPRESSION_NAMES):
        for marker, d in EXPRESSIONS[name].items():
            out[e, index[marker]] = d
    return out


def actor_markers(weights: np.ndarray) -> np.ndarray:
    """Markers (T, M, 3) in the head frame (cm) for expression weights (T, E) in [0, 1]."""
    weights = np.atleast_2d(weights)
    pts = NEUTRAL[None] + np.einsum("te,emc->tmc", weights, _offsets())
    jaw = weights[:, EXPRESSION_NAMES.index("jawOpen")]
    angle = np.deg2rad(JAW_MAX_DEG) * jaw  # (T,)
    index = {n: i for i, n in enumerate(MARKER_NAMES)}
    for marker, share in JAW_WEIGHTS.items():
        m = index[marker]
        rel = pts[:, m] - JAW_PIVOT
        a = -angle * share  # opening rotates the chin down and back
        c, s = np.cos(a), np.sin(a)
        y = c * rel[:, 1] - s * rel[:, 2]
        z = s * rel[:, 1] + c * rel[:, 2]
        pts[:, m, 1] = JAW_PIVOT[1] + y
        pts[:, m, 2] = JAW_PIVOT[2] + z
    return pts


def character_response(weights: np.ndarray) -> np.ndarray:
    """The character's parameters (T, 13): the 12 CHARACTER_SHAPES weights then jawRotate in degrees, for actor
    expression weights (T, E).  Nonlinear in places (a max, a square root, a power), as an animator's choices are."""
    w = {n: np.atleast_2d(weights)[:, i] for i, n in enumerate(EXPRESSION_NAMES)}
    y = np.stack([
        0.5 * (w["browUpL"] + w["browUpR"]),
        0.5 * (w["browDownL"] + w["browDownR"]),
        0.5 * (w["blinkL"] + w["blinkR"]),
        np.clip(w["smileL"] * (1.0 + 0.2 * w["cheekPuffL"]), 0, 1),
        np.clip(w["smileR"] * (1.0 + 0.2 * w["cheekPuffR"]), 0, 1),
        w["frownL"],
        w["frownR"],
        np.clip(0.8 * w["funnel"] + 0.3 * np.sqrt(w["funnel"] * w["jawOpen"]), 0, 1),
        w["pucker"],
        w["mouthLeft"],
        np.maximum(w["cheekPuffL"], w["cheekPuffR"]),
        np.clip(0.6 * (w["sneerL"] + w["sneerR"]) + 0.2 * w["upperLipUp"], 0, 1),
        JAW_RANGE_DEG * w["jawOpen"] ** 0.9,
    ], axis=1)
    return y


def _bump(t: np.ndarray, centre: float, width: float) -> np.ndarray:
    """A raised-cosine bump of height 1 around ``centre`` (frames), zero beyond ``width``."""
    x = np.clip((t - centre) / width, -1.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


#: the scripted performance: (expression, centre frame, half width in frames, amplitude)
PERFORMANCE_SCRIPT = (
    ("browUpL", 14, 10, 0.9), ("browUpR", 14, 10, 0.85), ("smileL", 34, 14, 1.0), ("smileR", 36, 14, 0.95),
    ("cheekPuffL", 36, 10, 0.4), ("blinkL", 24, 3, 1.0), ("blinkR", 24, 3, 1.0), ("frownL", 60, 10, 0.8),
    ("frownR", 60, 10, 0.8), ("browDownL", 62, 12, 0.9), ("browDownR", 62, 12, 0.9), ("pucker", 84, 10, 1.0),
    ("funnel", 100, 9, 0.9), ("mouthLeft", 112, 8, 0.8), ("sneerL", 124, 8, 0.9), ("sneerR", 124, 8, 0.7),
    ("upperLipUp", 126, 9, 0.6), ("cheekPuffL", 140, 9, 1.0), ("cheekPuffR", 140, 9, 1.0),
    ("blinkL", 150, 3, 1.0), ("blinkR", 151, 3, 1.0), ("smileL", 166, 12, 0.7), ("smileR", 164, 12, 0.75),
    ("browUpL", 168, 9, 0.6), ("browUpR", 168, 9, 0.6), ("lowerLipDown", 180, 8, 0.7), ("funnel", 186, 6, 0.5),
    ("pucker", 190, 6, 0.6),
)
#: speech-like jaw: (start, end, cycles, peak)
JAW_SCRIPT = ((40, 76, 3.0, 0.55), (92, 132, 4.0, 0.75), (170, 196, 2.0, 0.9))


def scripted_weights(n_frames: int, script=PERFORMANCE_SCRIPT, jaw=JAW_SCRIPT, shift: float = 0.0) -> np.ndarray:
    """Expression weights (T, E) of a scripted performance (deterministic); ``shift`` moves events in time."""
    t = np.arange(n_frames, dtype=np.float64)
    w = np.zeros((n_frames, len(EXPRESSION_NAMES)))
    for name, centre, width, amp in script:
        col = EXPRESSION_NAMES.index(name)
        w[:, col] = np.maximum(w[:, col], amp * _bump(t, (centre + shift) % n_frames, width))
    col = EXPRESSION_NAMES.index("jawOpen")
    for start, end, cycles, peak in jaw:
        inside = (t >= start + shift) & (t <= end + shift)
        phase = (t - start - shift) / (end - start)
        w[inside, col] = np.maximum(w[inside, col], peak * np.sin(np.pi * cycles * phase[inside]) ** 2)
    return np.clip(w, 0.0, 1.0)


def head_motion(n_frames: int) -> np.ndarray:
    """Rigid head transforms (T, 4, 4) (row-vector convention, p_world = p_head @ R + t), cm."""
    t = np.arange(n_frames, dtype=np.float64)
    yaw = np.deg2rad(9.0 * np.sin(2 * np.pi * t / 160.0))
    pitch = np.deg2rad(5.0 * np.sin(2 * np.pi * t / 97.0 + 0.5))
    roll = np.deg2rad(3.0 * np.sin(2 * np.pi * t / 131.0 + 1.0))
    out = np.zeros((n_frames, 4, 4))
    for i in range(n_frames):
        cy, sy, cp, sp, cr, sr = np.cos(yaw[i]), np.sin(yaw[i]), np.cos(pitch[i]), np.sin(pitch[i]), np.cos(roll[i]), np.sin(roll[i])
        ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]])
        rx = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])
        rz = np.array([[cr, sr, 0], [-sr, cr, 0], [0, 0, 1]])
        out[i, :3, :3] = rz @ rx @ ry
        out[i, 3, :3] = (2.0 * np.sin(2 * np.pi * t[i] / 120.0), 165.0 + 0.8 * np.sin(2 * np.pi * t[i] / 75.0),
                         1.5 * np.sin(2 * np.pi * t[i] / 140.0 + 0.3))
        out[i, 3, 3] = 1.0
    return out


def to_world(points_head: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """(T, M, 3) head-frame points moved by (T, 4, 4) row-vector transforms."""
    return np.einsum("tmc,tcd->tmd", points_head, transforms[:, :3, :3]) + transforms[:, None, 3, :3]
