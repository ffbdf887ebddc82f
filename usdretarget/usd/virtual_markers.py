"""Virtual motion-capture markers: drive a blend-shape rig with an animation and sample chosen vertices.

This is the paper's evaluation set-up (a tracked face mesh driven by recorded curves, some of its vertices taken
as markers) and what the benchmarks and demos use.  Pieces:

* :func:`marker_trajectories` — the pure-numpy core: rig (neutral, offsets[, in-betweens]) + weights (T, S) +
  vertex ids (M,) -> (T, M, 3) positions, computed only at the chosen vertices (fast on 10k-vertex faces).
* :func:`farthest_point_sample` — well-spread vertex ids from a vertex range or id list.
* :func:`head_motion` — smooth random rigid transforms (T, 4, 4) in meters; :func:`occlusion_mask` — random
  occlusion bursts as a (T, M) validity mask; :func:`simulate_markers` chains all of it with noise, seeded.
* :func:`virtual_marker_set` — the USD front end: a rig prim, an animation (weights or a SkelAnimation) and a
  vertex selection (ids or a named ``int[]`` set on the mesh, such as ICT's ``facedata:landmarks68``) ->
  :class:`usdretarget.usd.markers.MarkerSet` (points in meters), ready for ``write_markers``.

Units: rig geometry is in the rig stage's units; everything returned is in METERS (``meters_per_unit``
converts); noise and head translation are given in meters, head rotation in degrees.  Invalid marker entries
hold 0.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.virtual_markers")


# ------------------------------------------------------------------------------------------------ numpy core
def marker_trajectories(
    neutral: np.ndarray,
    offsets: np.ndarray,
    weights: np.ndarray,
    vertex_ids: Sequence[int],
    *,
    inbetweens: dict[int, list[tuple[float, np.ndarray]]] | None = None,
) -> np.ndarray:
    """Positions of chosen vertices of a linear blend-shape rig: (T, M, 3) in the rig's units.

    neutral (V, 3); offsets (S, V, 3) dense primary offsets (weight 1); weights (T, S) (or (S,) for one frame);
    vertex_ids (M,) int indices into V.  inbetweens: optional {shape index: [(weight, (V, 3) offsets), ...]}
    interpolated piecewise linearly as UsdSkel does (rest at 0, primary at 1, linear extrapolation).
    """
    neutral = np.asarray(neutral, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.float64)
    w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
    ids = np.asarray(vertex_ids, dtype=np.int64).reshape(-1)
    if neutral.ndim != 2 or neutral.shape[1] != 3:
        raise InputError(f"neutral must be (V, 3), got {neutral.shape}")
    if offsets.ndim != 3 or offsets.shape[1:] != neutral.shape:
        raise InputError(f"offsets must be (S, {neutral.shape[0]}, 3), got {offsets.shape}")
    if w.shape[1] != offsets.shape[0]:
        raise InputError(f"weights have {w.shape[1]} columns but the rig has {offsets.shape[0]} shapes")
    if not np.all(np.isfinite(w)):
        raise InputError("weights contain NaN or inf")
    if ids.size == 0:
        raise InputError("no marker vertices chosen")
    if ids.min() < 0 or ids.max() >= neutral.shape[0]:
        raise InputError(f"vertex ids must be in [0, {neutral.shape[0]}), got {ids.min()}..{ids.max()}")
    inbetweens = inbetweens or {}
    plain = np.array([s for s in range(offsets.shape[0]) if s not in inbetweens], dtype=np.int64)
    sub = offsets[:, ids, :].reshape(offsets.shape[0], -1)  # (S, 3M)
    out = np.broadcast_to(neutral[ids].reshape(-1), (w.shape[0], 3 * ids.size)).copy()
    if plain.size:
        out += w[:, plain] @ sub[plain]
    for s, subs in inbetweens.items():
        table = [(0.0, np.zeros(3 * ids.size))] + [(float(x), np.asarray(o)[ids].reshape(-1)) for x, o in subs]
        table.append((1.0, sub[s]))
        table.sort(key=lambda item: item[0])
        ws = np.array([x for x, _ in table])
        offs = np.stack([o for _, o in table])
        x = w[:, s]
        j = np.clip(np.searchsorted(ws, x, side="right") - 1, 0, ws.size - 2)
        a = (x - ws[j]) / (ws[j + 1] - ws[j])
        out += (1.0 - a)[:, None] * offs[j] + a[:, None] * offs[j + 1]
    return out.reshape(w.shape[0], ids.size, 3)


def farthest_point_sample(
    points: np.ndarray,
    n: int,
    *,
    candidates: Sequence[int] | slice | range | None = None,
    start: int | None = None,
    seed_ids: Sequence[int] | None = None,
    random_state=None,
) -> np.ndarray:
    """``n`` well-spread vertex ids (greedy farthest-point sampling, Euclidean) among ``candidates``.

    points (V, 3); candidates: ids, a range/slice of vertex indices, or None (all). seed_ids: vertices already
    chosen (e.g. a landmark set): every pick is farthest from them and from the earlier picks, and they are not
    returned. Without seeds, start is the first id (default: the candidate nearest the candidates' centroid, or
    a random one when random_state is given). Returns ids (n,) into points, in selection order.
    """
    points = np.asarray(points, dtype=np.float64)
    if isinstance(candidates, slice):
        cand = np.arange(points.shape[0])[candidates]
    elif candidates is None:
        cand = np.arange(points.shape[0])
    else:
        cand = np.unique(np.asarray(list(candidates), dtype=np.int64))
    if cand.size == 0:
        raise InputError("farthest_point_sample: no candidate vertices")
    if cand.min() < 0 or cand.max() >= points.shape[0]:
        raise InputError(f"farthest_point_sample: candidate ids outside [0, {points.shape[0]})")
    if not 0 < n <= cand.size:
        raise InputError(f"farthest_point_sample: n must be in [1, {cand.size}] (got {n})")
    P = points[cand]
    if seed_ids is not None and len(seed_ids):
        seeds = np.asarray(list(seed_ids), dtype=np.int64)
        keep = ~np.isin(cand, seeds)
        cand, P = cand[keep], P[keep]
        if not 0 < n <= cand.size:
            raise InputError(f"farthest_point_sample: n must be in [1, {cand.size}] (got {n})")
        dist = np.min(np.sum((P[:, None, :] - points[seeds][None, :, :]) ** 2, axis=2), axis=1)
        chosen = []
        for _ in range(n):
            nxt = int(np.argmax(dist))
            chosen.append(nxt)
            dist = np.minimum(dist, np.sum((P - P[nxt]) ** 2, axis=1))
        return cand[np.asarray(chosen)]
    if start is not None:
        where = np.flatnonzero(cand == start)
        if where.size == 0:
            raise InputError(f"farthest_point_sample: start vertex {start} is not a candidate")
        first = int(where[0])
    elif random_state is not None:
        first = int(np.random.default_rng(random_state).integers(cand.size))
    else:
        first = int(np.argmin(np.sum((P - P.mean(0)) ** 2, axis=1)))
    chosen = [first]
    dist = np.sum((P - P[first]) ** 2, axis=1)
    for _ in range(n - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.sum((P - P[nxt]) ** 2, axis=1))
    return cand[np.asarray(chosen)]


def _rotation(rx, ry, rz) -> np.ndarray:
    """(T, 3, 3) rotations from per-frame angles in radians (applied X, then Y, then Z)."""
    cx, sx, cy, sy, cz, sz = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry), np.cos(rz), np.sin(rz)
    one, zero = np.ones_like(rx), np.zeros_like(rx)
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cx, -sx], -1), np.stack([zero, sx, cx], -1)], -2)
    Ry = np.stack([np.stack([cy, zero, sy], -1), np.stack([zero, one, zero], -1), np.stack([-sy, zero, cy], -1)], -2)
    Rz = np.stack([np.stack([cz, -sz, zero], -1), np.stack([sz, cz, zero], -1), np.stack([zero, zero, one], -1)], -2)
    return Rz @ Ry @ Rx


def _smooth_noise(rng, times_s: np.ndarray, frequency_hz: float, n: int) -> np.ndarray:
    """(T, n) smooth random signals in [-1, 1]: sums of 3 sinusoids around ``frequency_hz`` per channel."""
    freqs = frequency_hz * rng.uniform(0.5, 1.5, (3, n))
    phases = rng.uniform(0, 2 * np.pi, (3, n))
    amps = rng.uniform(0.5, 1.0, (3, n))
    amps /= amps.sum(0, keepdims=True)
    return np.einsum("kn,tkn->tn", amps, np.sin(2 * np.pi * freqs[None] * times_s[:, None, None] + phases[None]))


def head_motion(
    times_s: np.ndarray,
    *,
    rotation_deg: float = 5.0,
    translation_m: float = 0.01,
    frequency_hz: float = 0.25,
    pivot_m: np.ndarray | None = None,
    random_state=None,
) -> np.ndarray:
    """(T, 4, 4) smooth random rigid transforms (row-vector convention as USD: p' = [p 1] @ M), in meters.

    Each rotation angle stays within ±rotation_deg and each translation within ±translation_m; the rotation
    is about ``pivot_m`` (3,) (default the origin).
    """
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    rng = np.random.default_rng(random_state)
    sig = _smooth_noise(rng, t, frequency_hz, 6)
    R = _rotation(*(np.deg2rad(rotation_deg) * sig[:, :3]).T)
    trans = translation_m * sig[:, 3:]
    pivot = np.zeros(3) if pivot_m is None else np.asarray(pivot_m, dtype=np.float64)
    M = np.tile(np.eye(4), (t.size, 1, 1))
    M[:, :3, :3] = np.transpose(R, (0, 2, 1))  # row-vector form
    M[:, 3, :3] = pivot - pivot @ M[:, :3, :3] + trans
    return M


def apply_transforms(points: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """points (T, M, 3) moved by transforms (T, 4, 4) in row-vector convention."""
    return points @ transforms[:, :3, :3] + transforms[:, None, 3, :3]


def occlusion_mask(
    n_frames: int,
    n_markers: int,
    *,
    rate_hz: float = 0.1,
    mean_duration_s: float = 0.5,
    frame_rate: float = 30.0,
    random_state=None,
) -> np.ndarray:
    """(T, M) validity mask with random occlusion bursts: per marker, bursts start as a Poisson process of
    ``rate_hz`` and last an exponential time of mean ``mean_duration_s`` (at least one frame)."""
    rng = np.random.default_rng(random_state)
    valid = np.ones((n_frames, n_markers), dtype=bool)
    if rate_hz <= 0 or n_frames == 0:
        return valid
    p_start = 1.0 - np.exp(-rate_hz / frame_rate)
    starts = rng.uniform(size=(n_frames, n_markers)) < p_start
    for t, m in zip(*np.nonzero(starts)):
        length = max(1, int(round(rng.exponential(mean_duration_s) * frame_rate)))
        valid[t : t + length, m] = False
    return valid


@dataclass
class SimulatedMarkers:
    """Result of :func:`simulate_markers`: points (T, M, 3) meters as a capture would see them (head motion,
    noise; 0 where invalid); clean (T, M, 3) meters, the exact rig vertices without motion or noise;
    valid (T, M); transforms (T, 4, 4) the head motion applied (identity when none)."""

    points: np.ndarray
    clean: np.ndarray
    valid: np.ndarray
    transforms: np.ndarray
    vertex_ids: np.ndarray

    def flatten(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (T, 3M), observed (T, 3M)) following X[t, 3m + c]."""
        T, M, _ = self.points.shape
        return self.points.reshape(T, 3 * M), np.repeat(self.valid, 3, axis=1)


def simulate_markers(
    neutral: np.ndarray,
    offsets: np.ndarray,
    weights: np.ndarray,
    vertex_ids: Sequence[int],
    *,
    meters_per_unit: float,
    inbetweens=None,
    times_s: np.ndarray | None = None,
    frame_rate: float = 30.0,
    noise_m: float = 0.0,
    head_rotation_deg: float = 0.0,
    head_translation_m: float = 0.0,
    head_frequency_hz: float = 0.25,
    occlusion_rate_hz: float = 0.0,
    occlusion_duration_s: float = 0.5,
    valid: np.ndarray | None = None,
    random_state=None,
) -> SimulatedMarkers:
    """Virtual markers in meters, pure numpy: rig + weights (T, S) + vertex ids -> SimulatedMarkers.

    times_s (T,) seconds (default consecutive frames at frame_rate); noise_m: std of i.i.d. Gaussian noise per
    coordinate; head_*: smooth rigid head motion about the markers' neutral centroid (0 = none);
    occlusion_*: random bursts (0 = none); valid (T,) or (T, M): frames/markers already invalid (e.g. lost
    tracking in the driving take) are kept invalid.  One seed (random_state) draws everything.
    """
    clean = marker_trajectories(neutral, offsets, weights, vertex_ids, inbetweens=inbetweens) * meters_per_unit
    T, M, _ = clean.shape
    t = np.arange(T) / frame_rate if times_s is None else np.asarray(times_s, dtype=np.float64).reshape(-1)
    if t.size != T:
        raise InputError(f"times_s has {t.size} entries for {T} frames")
    rng = np.random.default_rng(random_state)
    seeds = rng.integers(0, 2**32, size=3)
    points = clean.copy()
    transforms = np.tile(np.eye(4), (T, 1, 1))
    if head_rotation_deg > 0 or head_translation_m > 0:
        pivot = np.asarray(neutral, dtype=np.float64)[np.asarray(vertex_ids)].mean(0) * meters_per_unit
        transforms = head_motion(
            t,
            rotation_deg=head_rotation_deg,
            translation_m=head_translation_m,
            frequency_hz=head_frequency_hz,
            pivot_m=pivot,
            random_state=seeds[0],
        )
        points = apply_transforms(points, transforms)
    if noise_m > 0:
        points = points + np.random.default_rng(seeds[1]).normal(0.0, noise_m, points.shape)
    mask = occlusion_mask(
        T, M, rate_hz=occlusion_rate_hz, mean_duration_s=occlusion_duration_s, frame_rate=frame_rate,
        random_state=seeds[2],
    )
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        mask &= v[:, None] if v.ndim == 1 else v
    points[~mask] = 0.0
    return SimulatedMarkers(points, clean, mask, transforms, np.asarray(vertex_ids, dtype=np.int64))


# ------------------------------------------------------------------------------------------------- USD side
@dataclass
class VertexSelection:
    """Which vertices become markers: ``ids`` and a name per marker; ``rigid`` names move with the skull."""

    ids: np.ndarray
    names: tuple[str, ...]
    rigid: tuple[str, ...] = field(default_factory=tuple)


def vertex_set(stage, mesh_path: str, attribute: str) -> np.ndarray:
    """The int[] vertex set ``attribute`` (e.g. ``facedata:landmarks68``) on the mesh; missing -> InputError."""
    from pxr import Sdf

    prim = stage.GetPrimAtPath(Sdf.Path(mesh_path))
    where = stage.GetRootLayer().identifier
    attr = prim.GetAttribute(attribute) if prim else None
    if not attr or not attr.HasValue():
        raise InputError(f"{where}: {mesh_path} has no vertex set attribute {attribute!r}")
    return np.asarray(attr.Get(), dtype=np.int64)


def select_vertices(
    stage,
    rig,
    *,
    ids: Sequence[int] | None = None,
    vertex_set_name: str | None = None,
    n_farthest: int = 0,
    farthest_candidates: Sequence[int] | slice | None = None,
    rigid_set_name: str | None = None,
    n_rigid: int = 0,
) -> VertexSelection:
    """Marker vertices of ``rig`` (a BlendShapeRig): explicit ``ids``, and/or the named set on its mesh, and/or
    ``n_farthest`` farthest-point samples among ``farthest_candidates`` (farthest from the vertices chosen
    before them); plus ``n_rigid`` farthest-point
    samples of the rigid set (``rigid_set_name``, e.g. ``facedata:rigidVertices``) flagged as rigid markers.

    Names: ``v<id>`` for ids and samples, ``<set>_<k>`` for a named set (``landmarks68_07``), ``rigid_<k>``.
    """
    chosen: list[int] = []
    names: list[str] = []
    if ids is not None:
        arr = np.asarray(list(ids), dtype=np.int64)
        chosen += arr.tolist()
        names += [f"v{i}" for i in arr]
    if vertex_set_name:
        arr = vertex_set(stage, rig.mesh_path, vertex_set_name)
        short = vertex_set_name.split(":")[-1]
        chosen += arr.tolist()
        names += [f"{short}_{k:02d}" for k in range(arr.size)]
    if n_farthest:  # spread away from the markers chosen so far (never repeating one)
        arr = farthest_point_sample(rig.neutral, n_farthest, candidates=farthest_candidates, seed_ids=chosen or None)
        chosen += arr.tolist()
        names += [f"v{i}" for i in arr]
    rigid: list[str] = []
    if n_rigid:
        if not rigid_set_name:
            raise InputError("n_rigid > 0 needs rigid_set_name (e.g. 'facedata:rigidVertices')")
        rigid_ids = np.setdiff1d(vertex_set(stage, rig.mesh_path, rigid_set_name), np.asarray(chosen, dtype=np.int64))
        arr = farthest_point_sample(rig.neutral, n_rigid, candidates=rigid_ids)
        chosen += arr.tolist()
        rigid = [f"rigid_{k:02d}" for k in range(arr.size)]
        names += rigid
    if not chosen:
        raise InputError("no marker vertices chosen (give ids, a vertex set name or n_farthest)")
    ids_arr = np.asarray(chosen, dtype=np.int64)
    if ids_arr.min() < 0 or ids_arr.max() >= rig.n_points:
        raise InputError(f"{rig.mesh_path}: marker vertex ids outside [0, {rig.n_points})")
    _, first = np.unique(ids_arr, return_index=True)
    if first.size != ids_arr.size:
        dup = sorted(set(ids_arr[np.setdiff1d(np.arange(ids_arr.size), first)].tolist()))
        raise InputError(f"{rig.mesh_path}: vertex id(s) {dup[:10]} chosen twice as markers")
    return VertexSelection(ids_arr, tuple(names), tuple(rigid))


def rig_weights(rig, names: Sequence[str], values: np.ndarray, *, strict: bool = True) -> np.ndarray:
    """(T, S) weights in rig order from named columns; names the rig lacks -> InputError when strict."""
    missing = [n for n in names if n not in rig.names]
    if missing and strict:
        raise InputError(f"{rig.mesh_path}: no blend shape(s) named {', '.join(missing[:10])}")
    return rig.weights_from(list(names), np.asarray(values, dtype=np.float64))


def virtual_marker_set(
    stage,
    rig_path: str,
    *,
    weights: np.ndarray | None = None,
    weight_names: Sequence[str] | None = None,
    animation: str | None = None,
    anim_stage=None,
    times: np.ndarray | None = None,
    time_codes_per_second: float | None = None,
    selection: VertexSelection | None = None,
    prim_path: str = "/Markers",
    valid: np.ndarray | None = None,
    channel_map=None,
    strict: bool = True,
    **simulate_kwargs,
):
    """A MarkerSet (points in meters) of virtual markers on the rig at ``rig_path`` of ``stage``.

    The animation is either ``weights`` (T, S) in rig order (or (T, K) named by ``weight_names``) at stage time
    codes ``times`` (default 0..T-1), or the SkelAnimation ``animation`` (read with read_parameters from
    ``anim_stage``, default ``stage``; its ``retarget:valid`` flags, when authored, mark invalid frames).
    ``channel_map`` (a :class:`usdretarget.usd.channel_map.ChannelMap`, e.g. ``arkit_to_ict_map()``) renames,
    splits or merges the animation's channels into the rig's (e.g. an imported Live Link Face take driving the
    ICT face); without it channels are matched by name. strict: an animation channel the rig lacks is an
    InputError (False: it is ignored with a warning).
    ``selection`` defaults to the mesh's ``facedata:landmarks68``.  Further keywords go to
    :func:`simulate_markers` (noise_m, head_rotation_deg, head_translation_m, occlusion_rate_hz, random_state).
    Returns (MarkerSet, SimulatedMarkers).
    """
    from usdretarget.usd.markers import MarkerSet
    from usdretarget.usd.rigs import read_blendshape_rig, read_parameters

    rig = read_blendshape_rig(stage, rig_path)
    src_stage = anim_stage or stage
    if animation is not None:
        flag_times = _valid_times(src_stage, animation)
        track = read_parameters(src_stage, animation, times=flag_times)
        if channel_map is not None:
            track = channel_map.apply_track(track, strict=False)
        w = rig_weights(rig, track.names, track.values, strict=False)
        unknown = [n for n in track.names if n not in rig.names]
        if unknown and strict:
            raise InputError(
                f"{rig.mesh_path}: channel(s) {', '.join(unknown[:8])}{' ...' if len(unknown) > 8 else ''} of "
                f"{animation} are not blend shapes of the rig (pass a channel_map, or strict=False to ignore them)"
            )
        if unknown:
            log.warning("%s: animation channels not on the rig are ignored: %s", rig.mesh_path, ", ".join(unknown))
        times = track.times
        valid = _valid_flags(src_stage, animation, times) if valid is None else valid
    elif weights is not None:
        w = np.atleast_2d(np.asarray(weights, dtype=np.float64))
        if channel_map is not None:
            if weight_names is None:
                raise InputError("virtual_marker_set: channel_map needs weight_names")
            w, weight_names = channel_map.apply(w, list(weight_names), strict=False)
        if weight_names is not None:
            w = rig_weights(rig, weight_names, w)
        times = np.arange(w.shape[0], dtype=np.float64) if times is None else np.asarray(times, dtype=np.float64)
    else:
        raise InputError("virtual_marker_set: give weights or an animation prim path")
    tcps = float(time_codes_per_second or src_stage.GetTimeCodesPerSecond())
    selection = selection or select_vertices(stage, rig, vertex_set_name="facedata:landmarks68")
    inb = {rig.names.index(n): subs for n, subs in rig.inbetweens.items()}
    sim = simulate_markers(
        rig.neutral,
        rig.offsets,
        w,
        selection.ids,
        meters_per_unit=rig.meters_per_unit,
        inbetweens=inb,
        times_s=(times - times[0]) / tcps,
        frame_rate=tcps,
        valid=valid,
        **simulate_kwargs,
    )
    marker_set = MarkerSet(
        names=selection.names,
        points=sim.points,
        valid=sim.valid,
        times=np.asarray(times, dtype=np.float64),
        time_codes_per_second=tcps,
        prim_path=prim_path,
        rigid_names=selection.rigid,
        capture_rate=tcps,
        source=f"virtual markers on {rig.mesh_path}",
    )
    return marker_set, sim


def _valid_attr(stage, animation: str):
    from pxr import Sdf

    prim = stage.GetPrimAtPath(Sdf.Path(str(animation)))
    attr = prim.GetAttribute("retarget:valid") if prim else None
    return attr if attr and attr.HasAuthoredValue() else None


def _valid_times(stage, animation: str) -> np.ndarray | None:
    """Time samples of the animation's ``retarget:valid`` (every row of an imported take, gaps included)."""
    attr = _valid_attr(stage, animation)
    samples = attr.GetTimeSamples() if attr is not None else []
    return np.asarray(samples, dtype=np.float64) if len(samples) else None


def _valid_flags(stage, animation: str, times: np.ndarray) -> np.ndarray | None:
    from pxr import Sdf

    prim = stage.GetPrimAtPath(Sdf.Path(str(animation)))
    attr = prim.GetAttribute("retarget:valid") if prim else None
    if not attr or not attr.HasAuthoredValue():
        return None
    return np.array([bool(attr.Get(float(t))) for t in times], dtype=bool)


__all__ = [
    "SimulatedMarkers",
    "VertexSelection",
    "apply_transforms",
    "farthest_point_sample",
    "head_motion",
    "marker_trajectories",
    "occlusion_mask",
    "rig_weights",
    "select_vertices",
    "simulate_markers",
    "vertex_set",
    "virtual_marker_set",
]
