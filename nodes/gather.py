"""Training arrays from correspondences: labels and unlabelled ranges, against an upstream source (a marker set or
a ParameterSource read from a SkelAnimation)."""

from __future__ import annotations

import logging

import numpy as np

from usdretarget.errors import InputError
from usdretarget_nodes.types import CharacterSpec, ParameterSource, TrainingData, source_column_names

log = logging.getLogger("usdretarget.nodes.gather")


def _rows_at(times: np.ndarray, wanted, where: str, what: str) -> np.ndarray:
    idx = np.searchsorted(times, wanted)
    idx = np.clip(idx, 0, times.size - 1)
    lower = np.clip(idx - 1, 0, times.size - 1)
    idx = np.where(np.abs(times[lower] - wanted) < np.abs(times[idx] - wanted), lower, idx)
    off = np.abs(times[idx] - np.asarray(wanted, dtype=float)) > 1e-6
    if off.any():
        k = int(np.argmax(off))
        raise InputError(f"{where}: {what} time {np.asarray(wanted)[k]:g} is not a frame of the source "
                         f"(nearest {times[idx[k]]:g})")
    return idx


def _subsample(rows: np.ndarray, count: int) -> np.ndarray:
    if count <= 0 or count >= rows.size:
        return rows
    return rows[np.unique(np.round(np.linspace(0, rows.size - 1, count)).astype(int))]


def gather_training(stage, correspondence_paths, markers, character: CharacterSpec, *, where: str) -> TrainingData:
    """Labelled pairs and unlabelled candidates for one source (``markers``: a MarkerSet, e.g. stabilised, or a
    ParameterSource) and character.

    Labels must refer to the source's prim (others are skipped with a warning) and have every marker (column)
    valid at their source time (InputError naming the label, time and markers otherwise). Unlabelled source
    frames with occluded markers (lost tracking) are left out; an unlabelled range on a SkelAnimation is source
    data when it is the source's prim, character animation otherwise; ``sampleCount`` > 0 keeps that many
    evenly spaced frames of a range.
    """
    from usdretarget.usd.correspondences import read_correspondences
    from usdretarget_nodes.types import check_source

    check_source(markers, where)

    labels, unlabeled = [], []
    for path in correspondence_paths:
        corr = read_correspondences(stage, path)
        labels += list(corr.labels)
        unlabeled += list(corr.unlabeled)
    mine = [lab for lab in labels if lab.source_path == markers.prim_path]
    skipped = [lab.path for lab in labels if lab.source_path != markers.prim_path]
    if skipped:
        log.warning("%s: %d labels refer to other sources than %s and are skipped: %s", where, len(skipped),
                    markers.prim_path, ", ".join(skipped[:5]))
    if not mine:
        raise InputError(f"{where}.inputs:correspondences: no RetargetLabel refers to the marker set "
                         f"{markers.prim_path} (found {len(labels)} labels)")
    X_all, O_all = markers.flatten()
    rows_l = _rows_at(markers.times, [lab.source_time for lab in mine], where, "label sourceTime")
    for lab, r in zip(mine, rows_l):
        if not markers.valid[r].all():
            hidden = [markers.names[k] for k in np.flatnonzero(~markers.valid[r])]
            what = "unobserved parameters" if isinstance(markers, ParameterSource) else "occluded markers"
            raise InputError(f"{lab.path}: labelled frame {markers.times[r]:g} of {markers.prim_path} has {what} "
                             f"{hidden}; label another frame")
    X_l = X_all[rows_l]
    Y_l = np.zeros((len(mine), len(character.names)))
    for lib in dict.fromkeys(lab.pose_animation_path for lab in mine):
        idx = [i for i, lab in enumerate(mine) if lab.pose_animation_path == lib]
        Y_l[idx] = character.read(stage, lib, times=[mine[i].pose_time for i in idx]).values

    xr, Y_u = _unlabelled(stage, unlabeled, markers, character, where)
    X_u = X_all[xr] if xr.size else np.zeros((0, X_all.shape[1]))
    label_set = {int(r) for r in rows_l}
    lix = np.array([i for i, r in enumerate(xr) if int(r) in label_set], dtype=np.intp)
    return TrainingData(
        X_l=X_l, Y_l=Y_l, X_u=X_u, Y_u=Y_u,
        source_names=source_column_names(markers), target_names=character.names, marker_names=markers.names,
        labeled_index_x=lix if lix.size else None, labeled_index_y=None,
        label_paths=tuple(lab.path for lab in mine),
        info={"unlabeled_rows": xr},
    )


def _range_rows(times: np.ndarray, src) -> np.ndarray:
    """Boolean (T,): the times inside the unlabelled range ``src`` (start/end time codes, inclusive)."""
    inside = np.ones(times.size, dtype=bool)
    if src.start_time is not None:
        inside &= times >= src.start_time - 1e-6
    if src.end_time is not None:
        inside &= times <= src.end_time + 1e-6
    return inside


def _unlabelled(stage, unlabeled, markers, character: CharacterSpec, where: str):
    """(rows of the source that are unlabelled frames (k,), unlabelled character poses (n0, dy)) of the ranges."""
    x_rows, y_blocks = [], []
    for src in unlabeled:
        if src.kind == "markers" or src.source_path == markers.prim_path:
            if src.source_path != markers.prim_path:
                log.warning("%s: unlabelled source %s refers to %s, not %s: skipped", where, src.path,
                            src.source_path, markers.prim_path)
                continue
            inside = _range_rows(markers.times, src)
            complete = markers.valid.all(axis=1)
            dropped = int((inside & ~complete).sum())
            if dropped:
                log.info("%s: %d frames of %s with occluded markers left out of the unlabelled data", where,
                         dropped, src.path)
            x_rows.append(_subsample(np.flatnonzero(inside & complete), src.sample_count))
        else:
            track = character.read(stage, src.source_path)
            y_blocks.append(track.values[_subsample(np.flatnonzero(_range_rows(track.times, src)), src.sample_count)])
    xr = np.concatenate(x_rows) if x_rows else np.zeros(0, dtype=int)
    return xr, (np.vstack(y_blocks) if y_blocks else np.zeros((0, len(character.names))))
