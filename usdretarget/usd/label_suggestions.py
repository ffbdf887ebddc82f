"""Frames to label next, on the stage: the shot's capture frames read for ``suggest_frames`` and the ranking kept
as one suggestion prim in the shot's labels layer.

The suggestion prim (``/LabelSuggestions``, a Scope at the root of ``SHOT_labels.usda``, outside the labels
scope so no reader of labels sees it) holds:

    rel source = </Actor/Markers>             the capture whose frames are ranked
    uniform timecode[] sourceTimes = [...]    stage time codes, best first
    uniform int[] ranks = [1, 2, ...]         1 = the frame whose label would help most
    uniform double[] scores = [...]           expected reduction of the mean predictive variance (whitened units)
    uniform int labelCount                    labels of that capture counted as already chosen
    uniform string criterion = "variance"

A new suggestion replaces the old one (the prim spec is rewritten); the layer is saved atomically as
``usdretarget label`` saves it, and the shot's own layers are never edited.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.label_suggestions")

SUGGESTIONS_PATH = "/LabelSuggestions"
#: labelled frames within this many time codes of a capture frame exclude it from the pool
TIME_TOLERANCE = 1e-6

__all__ = ["SUGGESTIONS_PATH", "Capture", "Suggestion", "labelled_mask", "read_capture", "read_suggestion",
           "suggest_for_shot", "write_suggestion"]


@dataclass
class Capture:
    """The capture frames of a shot: X (T, D) rows = frames, columns = marker coordinates in metres (NaN where a
    marker is hidden) or source curve values; times (T,) stage time codes; source: the prim path."""

    source: str
    X: np.ndarray
    times: np.ndarray


@dataclass
class Suggestion:
    """A ranking as stored: source prim path, sourceTimes (n,) best first, ranks (n,), scores (n,), labelCount."""

    source: str
    times: np.ndarray
    ranks: np.ndarray
    scores: np.ndarray
    label_count: int
    criterion: str = "variance"


def read_capture(stage: Usd.Stage, source: str, where: str) -> Capture:
    """Frames of ``source``: a marker set (UsdGeom.Points; head motion removed when it has at least three rigid
    markers, as the shot graph does) or a SkelAnimation of source curves.  InputError naming ``where`` and the prim
    when it is missing, of another type, or has no time samples."""
    from usdretarget.usd.markers import read_markers
    from usdretarget.usd.rigs import read_parameters

    if not source:
        raise InputError(f"{where}: no capture to rank: none inferred from the labels or the shot; pass --source")
    try:
        path = Sdf.Path(source)
    except Exception:  # noqa: BLE001 - pxr raises its own error types for bad path syntax
        path = None
    if path is None or not path.IsAbsolutePath() or not path.IsPrimPath():
        raise InputError(f"{where}: --source {source!r} is not an absolute prim path")
    prim = stage.GetPrimAtPath(path)
    if not prim or not prim.IsDefined():
        raise InputError(f"{where}: capture {source} not found")
    if prim.IsA(UsdGeom.Points):
        if not UsdGeom.Points(prim).GetPointsAttr().GetTimeSamples():
            raise InputError(f"{where}: capture {source} has no time-sampled points")
        ms = read_markers(stage, source)
        if len(ms.rigid_names) >= 3:
            from usdretarget.usd.stabilize import stabilize_head

            ms, _ = stabilize_head(ms)
        X, _ = ms.flatten()
        return Capture(source, X, ms.times)
    if prim.IsA(UsdSkel.Animation):
        if not UsdSkel.Animation(prim).GetBlendShapeWeightsAttr().GetTimeSamples():
            raise InputError(f"{where}: capture {source} has no time-sampled blendShapeWeights")
        track = read_parameters(stage, source)
        return Capture(source, np.asarray(track.values, dtype=np.float64), np.asarray(track.times, dtype=np.float64))
    raise InputError(f"{where}: capture {source} is a {prim.GetTypeName() or 'typeless prim'}; expected a marker "
                     "set (Points) or a SkelAnimation of source curves")


def write_suggestion(layer: Sdf.Layer, suggestion: Suggestion) -> None:
    """Replace the suggestion prim of ``layer`` (an in-memory labels layer) with ``suggestion``."""
    path = Sdf.Path(SUGGESTIONS_PATH)
    old = layer.GetPrimAtPath(path)
    if old:
        del layer.rootPrims[old.name]
    spec = Sdf.PrimSpec(layer, path.name, Sdf.SpecifierDef, "Scope")
    spec.documentation = ("Frames to label next, written by usdretarget suggest (best first); turn one into a label "
                          "with `usdretarget label add SHOT --source-time T --pose-time P`.")
    rel = Sdf.RelationshipSpec(spec, "source", custom=False)
    rel.targetPathList.explicitItems = [Sdf.Path(suggestion.source)]

    def attr(name, type_name, value):
        a = Sdf.AttributeSpec(spec, name, type_name, variability=Sdf.VariabilityUniform)
        a.default = value

    attr("sourceTimes", Sdf.ValueTypeNames.TimeCodeArray, [Sdf.TimeCode(float(t)) for t in suggestion.times])
    attr("ranks", Sdf.ValueTypeNames.IntArray, [int(r) for r in suggestion.ranks])
    attr("scores", Sdf.ValueTypeNames.DoubleArray, [float(s) for s in suggestion.scores])
    attr("labelCount", Sdf.ValueTypeNames.Int, int(suggestion.label_count))
    attr("criterion", Sdf.ValueTypeNames.String, str(suggestion.criterion))


def read_suggestion(stage: Usd.Stage) -> Suggestion | None:
    """The suggestion prim of the composed stage (None when there is none)."""
    prim = stage.GetPrimAtPath(SUGGESTIONS_PATH)
    if not prim:
        return None
    rel = prim.GetRelationship("source")
    targets = rel.GetTargets() if rel else []

    def get(name, default):
        a = prim.GetAttribute(name)
        v = a.Get() if a else None
        return default if v is None else v

    return Suggestion(
        source=str(targets[0]) if targets else "",
        times=np.array([float(t) for t in get("sourceTimes", [])], dtype=np.float64),
        ranks=np.array(list(get("ranks", [])), dtype=np.int64),
        scores=np.array(list(get("scores", [])), dtype=np.float64),
        label_count=int(get("labelCount", 0)),
        criterion=str(get("criterion", "")),
    )


def labelled_mask(times: np.ndarray, label_times) -> np.ndarray:
    """(T,) True for capture frames within TIME_TOLERANCE of a label's sourceTime."""
    lt = np.asarray(sorted(float(t) for t in label_times), dtype=np.float64)
    if lt.size == 0:
        return np.zeros(times.shape, dtype=bool)
    pos = np.searchsorted(lt, times)
    below, above = lt[np.clip(pos - 1, 0, lt.size - 1)], lt[np.clip(pos, 0, lt.size - 1)]
    near = np.minimum(np.abs(times - below), np.abs(times - above))
    return near <= TIME_TOLERANCE


def suggest_for_shot(shot_path: str | Path, count: int, *, labels_path=None, source: str | None = None,
                     random_state=0) -> tuple[Suggestion, Path]:
    """Rank the capture frames of the shot (labelled frames excluded, and counted as chosen) and write the
    suggestion prim to its labels layer.  Returns (the suggestion, the labels layer written)."""
    from usdretarget.model.suggest import suggest_frames
    from usdretarget.usd.labels import LabelEditor, _exact_in_text

    editor = LabelEditor(shot_path, labels_path=labels_path)
    where = str(editor.shot_path)
    source = source or editor._default_target("source")
    capture = read_capture(editor.stage, source, where)
    labels = [r for r in editor.labels() if r.source == capture.source]
    done = labelled_mask(capture.times, [r.source_time for r in labels])
    seen = ~np.isnan(capture.X).any(axis=1)
    exact = np.array([_exact_in_text(t) for t in capture.times], dtype=bool)
    pool = np.flatnonzero(~done & seen & exact)  # frames `label add` accepts: every marker seen, a savable time
    other = np.flatnonzero(~done & ~(seen & exact) & ~np.isnan(capture.X).all(axis=1))
    if pool.size == 0:
        raise InputError(f"{where}: {capture.source} has no unlabelled frame that can be labelled (every marker "
                         "seen, a time code below 1,000,000); nothing to suggest")
    if count > pool.size:
        raise InputError(f"{where}: --count {count} is larger than the {pool.size} unlabelled frame(s) of "
                         f"{capture.source} that can be labelled")
    X_lab = capture.X[done]
    X_lab = X_lab[~np.isnan(X_lab).all(axis=1)]
    X_other = capture.X[other] if other.size else None
    try:  # the targets: every unlabelled frame of the capture alike (frames that cannot be labelled included)
        idx, scores = suggest_frames(capture.X[pool], count, X_labeled=X_lab, X_unlabeled=X_other,
                                     random_state=random_state, return_scores=True,
                                     unlabeled_weight=other.size / (pool.size + other.size))
    except ValueError as exc:
        raise InputError(f"{where}: {capture.source}: {exc}") from None
    suggestion = Suggestion(capture.source, capture.times[pool[idx]], np.arange(1, count + 1), scores,
                            int(done.sum()), "variance")
    write_suggestion(editor.layer, suggestion)
    editor.changed = True
    out = editor.save()
    return suggestion, out
