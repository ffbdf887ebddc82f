"""Head stabilisation: per-frame weighted rigid alignment (Kabsch) of the rigid markers to a reference.

Transforms follow USD's row-vector convention: a point ``p`` (row) maps as ``[p, 1] @ M``. The head
transform ``H[t]`` maps the stabilised (head-fixed) space into frame t, so ``stabilised @ H[t]`` gives back
the captured points; written as the ``xformOp:transform`` of a parent Xform it reproduces the capture.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Sequence

import numpy as np
from pxr import Gf, Sdf, Vt
from scipy.spatial.transform import Rotation, Slerp

from usdretarget.errors import InputError
from usdretarget.usd.markers import MarkerSet

__all__ = ["stabilize_head", "kabsch", "write_head_transforms"]

_log = logging.getLogger("usdretarget.usd.stabilize")


def kabsch(P: np.ndarray, Q: np.ndarray, W: np.ndarray):
    """Weighted rigid fits Q ~ R P + t for a batch: P, Q (T, R, 3), W (T, R) -> (R (T,3,3), t (T,3), ok (T,)).

    ok is False where fewer than three markers carry weight or they are (nearly) collinear.
    """
    W = np.asarray(W, dtype=np.float64)
    wsum = W.sum(axis=1)
    safe = np.where(wsum > 0, wsum, 1.0)
    pc = np.einsum("tr,tri->ti", W, P) / safe[:, None]
    qc = np.einsum("tr,tri->ti", W, Q) / safe[:, None]
    Pc, Qc = P - pc[:, None], Q - qc[:, None]
    cov = np.einsum("tr,tri,trj->tij", W, Pc, Qc)
    U, S, Vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(np.einsum("tji,tkj->tik", Vt, U)))
    d[d == 0] = 1.0
    D = np.zeros((len(W), 3, 3))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("tji,tjk,tlk->til", Vt, D, U)  # V D U^T
    t = qc - np.einsum("tij,tj->ti", R, pc)
    # Spread of the source points: the second singular value rules out collinear configurations.
    spread = np.linalg.svd(Pc * np.sqrt(W)[..., None], compute_uv=False)
    count = (W > 0).sum(axis=1)
    ok = (count >= 3) & (spread[:, 1] > 1e-6 * np.maximum(spread[:, 0], 1e-300)) & (spread[:, 0] > 0)
    return R, t, ok


def _row_matrix(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T,4,4) row-vector matrices of y = A x + b."""
    M = np.zeros((len(A), 4, 4))
    M[:, :3, :3] = np.transpose(A, (0, 2, 1))
    M[:, 3, :3] = b
    M[:, 3, 3] = 1.0
    return M


def _fill(R: np.ndarray, t: np.ndarray, ok: np.ndarray, times: np.ndarray, fill: str):
    good = np.flatnonzero(ok)
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return R, t
    R, t = R.copy(), t.copy()
    if fill == "interpolate" and good.size >= 2:
        inside = bad[(times[bad] > times[good[0]]) & (times[bad] < times[good[-1]])]
        if inside.size:
            slerp = Slerp(times[good], Rotation.from_matrix(R[good]))
            R[inside] = slerp(times[inside]).as_matrix()
            for c in range(3):
                t[inside, c] = np.interp(times[inside], times[good], t[good, c])
        rest = np.setdiff1d(bad, inside)
    else:
        rest = bad
    for i in rest:  # hold the last good transform (the first good one before it)
        prev = good[good < i]
        src = prev[-1] if prev.size else good[0]
        R[i], t[i] = R[src], t[src]
    return R, t


def stabilize_head(
    marker_set: MarkerSet,
    rigid_names: Sequence[str] | None = None,
    weights=None,
    *,
    reference: str = "mean",
    fill: str = "hold",
    iterations: int = 3,
) -> tuple[MarkerSet, np.ndarray]:
    """Remove head motion: align the rigid markers of every frame to a reference.

    rigid_names: default ``marker_set.rigid_names`` (at least three). weights (R,): per rigid marker.
    reference: "mean" (generalised Procrustes: mean of the aligned rigid markers, anchored on the frame with
    most valid rigid markers) or "first" (the first frame where every rigid marker is valid).
    fill: frames with fewer than three valid (non-collinear) rigid markers "hold" the last good transform or
    "interpolate" between good neighbours (slerp), holding at the ends.
    Returns (stabilised MarkerSet, head transforms H (T, 4, 4), row-vector convention, points @ H = capture).
    """
    ms = marker_set
    rigid = tuple(rigid_names) if rigid_names is not None else ms.rigid_names
    if len(rigid) < 3:
        raise InputError(f"stabilize_head: {ms.prim_path} needs at least three rigid markers, got {list(rigid)}")
    if reference not in ("mean", "first"):
        raise InputError(f"stabilize_head: reference must be 'mean' or 'first', got {reference!r}")
    if fill not in ("hold", "interpolate"):
        raise InputError(f"stabilize_head: fill must be 'hold' or 'interpolate', got {fill!r}")
    index = {n: i for i, n in enumerate(ms.names)}
    missing = [n for n in rigid if n not in index]
    if missing:
        raise InputError(f"stabilize_head: {ms.prim_path} has no rigid markers {missing}")
    cols = [index[n] for n in rigid]
    w = np.ones(len(rigid)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (len(rigid),) or np.any(w < 0) or not np.all(np.isfinite(w)):
        raise InputError(f"stabilize_head: weights must be {len(rigid)} finite non-negative values")
    P = ms.points[:, cols]
    V = ms.valid[:, cols] & (w > 0)[None, :]
    W = V * w[None, :]
    counts = V.sum(axis=1)
    if counts.max(initial=0) < 3:
        raise InputError(f"stabilize_head: {ms.prim_path} has no frame with three valid rigid markers")

    if reference == "first":
        full = np.flatnonzero(V.all(axis=1))
        if full.size == 0:
            raise InputError(f"stabilize_head: {ms.prim_path} has no frame where every rigid marker is valid")
        ref, ref_w, n_iter = P[full[0]], np.ones(len(rigid)), 1
    else:
        f0 = int(np.argmax(counts))
        ref, ref_w, n_iter = P[f0], V[f0].astype(float), max(1, iterations)
    for _ in range(n_iter):
        Wi = W * ref_w[None, :]
        R, t, ok = kabsch(P, np.broadcast_to(ref, P.shape), Wi)
        if reference == "mean":
            aligned = np.einsum("tij,trj->tri", R, P) + t[:, None]
            use = V & ok[:, None]
            denom = use.sum(axis=0)
            if np.any(denom == 0):
                never = [rigid[k] for k in np.flatnonzero(denom == 0)]
                raise InputError(f"stabilize_head: rigid markers {never} are never valid in an alignable frame")
            ref = (aligned * use[..., None]).sum(axis=0) / denom[:, None]
            ref_w = np.ones(len(rigid))
    R, t, ok = kabsch(P, np.broadcast_to(ref, P.shape), W)
    if not ok.all():
        _log.info("%s: %d of %d frames lack three valid rigid markers (%s)", ms.prim_path, (~ok).sum(), ok.size, fill)
    # Head pose (stabilised -> capture): x = Rh x_s + th; missing frames are filled in pose space.
    Rh = np.transpose(R, (0, 2, 1))
    th = -np.einsum("tij,tj->ti", Rh, t)
    Rh, th = _fill(Rh, th, ok, ms.times, fill)
    R = np.transpose(Rh, (0, 2, 1))
    t = -np.einsum("tij,tj->ti", R, th)
    S = _row_matrix(R, t)  # capture -> stabilised
    H = _row_matrix(Rh, th)  # stabilised -> capture
    pts = np.einsum("tmi,tij->tmj", ms.points, S[:, :3, :3]) + S[:, None, 3, :3]
    pts[~ms.valid] = 0.0
    return replace(ms, points=pts, valid=ms.valid.copy()), H


def write_head_transforms(layer: Sdf.Layer, prim_path, times, transforms) -> None:
    """Author ``transforms`` (T, 4, 4) as the time-sampled ``xformOp:transform`` of an Xform in ``layer``."""
    transforms = np.asarray(transforms, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    if transforms.shape != (times.size, 4, 4) or not np.all(np.isfinite(transforms)):
        raise InputError(f"write_head_transforms: need finite (T, 4, 4) transforms for {times.size} times")
    path = Sdf.Path(str(prim_path))
    with Sdf.ChangeBlock():
        spec = Sdf.CreatePrimInLayer(layer, path)
        if spec.specifier != Sdf.SpecifierDef:
            spec.specifier = Sdf.SpecifierDef
            spec.typeName = spec.typeName or "Xform"
        op = spec.attributes.get("xformOp:transform") or Sdf.AttributeSpec(
            spec, "xformOp:transform", Sdf.ValueTypeNames.Matrix4d
        )
        order = spec.attributes.get("xformOpOrder") or Sdf.AttributeSpec(
            spec, "xformOpOrder", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform
        )
        order.default = Vt.TokenArray(["xformOp:transform"])
        for tc, m in zip(times, transforms):
            layer.SetTimeSample(op.path, float(tc), Gf.Matrix4d(m.tolist()))
