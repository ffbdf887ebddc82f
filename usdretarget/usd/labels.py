"""Label authoring: RetargetLabel prims ("this source frame looks like that pose") in a layer of their own.

The mechanism (the animator's files are never edited):

* The labels of shot ``SHOT.usda`` live in ``SHOT_labels.usda`` beside it (:func:`labels_layer_path`). That
  layer holds ``def RetargetLabel`` prims under the labels scope (``/Correspondences`` by default, or the scope
  the shot's existing labels use), authored with the Sdf API and saved atomically, with the shot's
  ``timeCodesPerSecond`` so label times mean the same frames.
* :func:`open_shot` opens the shot with its labels layer, when present, sublayered into the stage's
  *session layer* (:func:`add_labels_layer` does the same for a stage already open): strongest, so label
  edits win; no user layer is touched.  Every ``label`` subcommand opens shots this way, and so should
  ``usdretarget run``.  A TD who prefers a file-only set-up adds
  ``@./SHOT_labels.usda@`` once as the FIRST (strongest) entry of the shot's ``subLayers``; open_shot then
  sees it in the layer stack and does not add it twice.
* Removing a label defined in the labels layer deletes its prim spec; removing a label the animator authored
  elsewhere writes ``over <label> (active = false)`` into the labels layer (it can be re-activated by deleting
  that over), so even then the animator's layer is unchanged.

Times are stage time codes of the composed shot (``sourceTime`` of the source prim, ``poseTime`` of the pose
library animation); both are timecode-valued, so layer offsets of references apply.
"""

from __future__ import annotations

import csv
import logging
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.labels")

LABELS_SUFFIX = "_labels.usda"
DEFAULT_SCOPE = "/Correspondences"
LABEL_TYPE = "RetargetLabel"
LABELS_KEY = "usdretarget:labelsFor"
NEW_SHOT_KEY = "usdretarget:newShot"  # label defaults a new-shot root records (usdretarget.usd.new_shot)
_LABEL_NAME = re.compile(r"^Label_(\d+)$")


def labels_layer_path(shot_path: str | Path) -> Path:
    """``dir/SHOT.usda`` -> ``dir/SHOT_labels.usda`` (the convention :func:`open_shot` follows)."""
    shot_path = Path(shot_path)
    return shot_path.with_name(shot_path.name.split(".")[0] + LABELS_SUFFIX)


def _layer_stack_paths(stage: Usd.Stage) -> set[Path]:
    out = set()
    for layer in stage.GetLayerStack(includeSessionLayers=True):
        if layer.realPath:
            out.add(Path(layer.realPath).resolve())
    return out


def add_labels_layer(stage: Usd.Stage, shot_path: str | Path | None = None, *, labels: str | Path | None = None) -> Path | None:
    """Compose the shot's labels layer into an open ``stage`` (appended to its session layer's subLayers).

    labels: the labels layer (default ``SHOT_labels.usda`` beside ``shot_path``, or beside the stage's root
    layer). Returns the path composed, or None when there is no labels layer or the stage already has it in
    its layer stack. A labels path given explicitly must exist (InputError).
    """
    from usdretarget.usd.output import open_layer

    if labels is None:
        shot_path = Path(shot_path) if shot_path is not None else Path(stage.GetRootLayer().realPath or "")
        if not shot_path.name:
            return None
        label_path = labels_layer_path(shot_path)
        if not label_path.is_file():
            return None
    else:
        label_path = Path(labels)
        if not label_path.is_file():
            raise InputError(f"{label_path}: labels layer not found")
    if label_path.resolve() in _layer_stack_paths(stage):
        return None  # the TD sublayered it into the shot already
    open_layer(label_path, what="labels layer", fresh=False)  # readable, or InputError naming it
    stage.GetSessionLayer().subLayerPaths.append(str(label_path.resolve()))
    log.info("%s: labels composed over the shot (session sublayer)", label_path)
    return label_path


def open_shot(shot_path: str | Path, *, labels: str | Path | bool | None = None) -> Usd.Stage:
    """Open the shot stage with its labels layer composed in (see the module docstring).

    labels: None -> ``SHOT_labels.usda`` when it exists; a path -> that labels layer (must exist); False -> the
    shot alone.  Missing or unreadable shot -> InputError naming the file.
    """
    from usdretarget.usd.output import open_stage

    stage = open_stage(Path(shot_path), what="shot")
    if labels is not False:
        add_labels_layer(stage, shot_path, labels=None if labels in (None, True) else labels)
    return stage


@dataclass
class LabelRecord:
    """One composed RetargetLabel: prim path, source prim path, sourceTime, poseAnimation path, poseTime, and
    ``in_labels_layer`` True when the labels layer defines it (False: authored in the animator's layers)."""

    path: str
    source: str
    source_time: float
    pose_animation: str
    pose_time: float
    in_labels_layer: bool


def _target(prim: Usd.Prim, name: str) -> str:
    rel = prim.GetRelationship(name)
    targets = rel.GetForwardedTargets() if rel else []
    return str(targets[0]) if targets else ""


def _time(prim: Usd.Prim, name: str) -> float:
    attr = prim.GetAttribute(name)
    value = attr.Get() if attr else None
    return float(value) if value is not None else 0.0


def _defined_in(prim: Usd.Prim, layer: Sdf.Layer | None) -> bool:
    if layer is None:
        return False
    for spec in prim.GetPrimStack():
        if spec.layer == layer and spec.specifier == Sdf.SpecifierDef:
            return True
    return False


def list_labels(stage: Usd.Stage, *, labels_layer: Sdf.Layer | None = None) -> list[LabelRecord]:
    """Every active RetargetLabel prim of the composed stage, ordered by source then sourceTime."""
    out = []
    for prim in stage.Traverse():
        if prim.GetTypeName() != LABEL_TYPE:
            continue
        out.append(
            LabelRecord(
                path=str(prim.GetPath()),
                source=_target(prim, "source"),
                source_time=_time(prim, "sourceTime"),
                pose_animation=_target(prim, "poseAnimation"),
                pose_time=_time(prim, "poseTime"),
                in_labels_layer=_defined_in(prim, labels_layer),
            )
        )
    return sorted(out, key=lambda r: (r.source, r.source_time, r.path))


def _is_defined(stage: Usd.Stage, path) -> bool:
    prim = stage.GetPrimAtPath(path)
    return bool(prim) and prim.IsDefined()


def _sample_times(prim: Usd.Prim) -> np.ndarray:
    """Sorted time codes of the data a source or pose prim animates (empty when not time-sampled)."""
    attrs = []
    if prim.IsA(UsdSkel.Animation):
        attrs.append(UsdSkel.Animation(prim).GetBlendShapeWeightsAttr())
    elif prim.IsA(UsdGeom.PointBased):
        attrs.append(UsdGeom.PointBased(prim).GetPointsAttr())
    else:
        attrs += [a for a in prim.GetAttributes() if a.GetTypeName() in (Sdf.ValueTypeNames.Float, Sdf.ValueTypeNames.Double)]
    times = {t for a in attrs if a for t in (a.GetTimeSamples() or [])}
    return np.array(sorted(times), dtype=np.float64)


def _occluded_markers(prim: Usd.Prim, time: float) -> list[str]:
    """Names of the markers of a marker set flagged invalid (primvars:mocap:valid) at ``time``."""
    valid_attr = prim.GetAttribute("primvars:mocap:valid")
    names_attr = prim.GetAttribute("mocap:markerNames")
    if not valid_attr or not names_attr or not valid_attr.HasValue():
        return []
    valid = valid_attr.Get(time)
    names = list(names_attr.Get() or [])
    if valid is None or len(valid) != len(names):
        return []
    return [n for n, v in zip(names, valid) if not v]


def _exact_in_text(time: float) -> bool:
    """True when a ``timecode`` value survives USD's text format, which writes it with six significant digits."""
    return float(f"{float(time):g}") == float(time)


def is_labels_layer(layer: Sdf.Layer) -> bool:
    """True when the layer is stamped as a labels layer written by ``usdretarget label`` (:data:`LABELS_KEY`)."""
    return bool(layer.customLayerData.get(LABELS_KEY))


def check_shot_is_user_layer(shot_path: Path) -> None:
    """InputError when ``shot_path`` is a layer usdretarget wrote (an output root or generated layer, a model
    layer or a labels layer): labels belong to the shot itself, not to something derived from it."""
    from usdretarget.usd.model_io import is_model_layer
    from usdretarget.usd.output import is_generated_layer, open_layer

    layer = open_layer(shot_path, what="shot")
    for test, what in ((is_generated_layer, "an output layer generated by usdretarget"),
                       (is_model_layer, "a usdretarget model layer"), (is_labels_layer, "a labels layer")):
        if test(layer):
            raise InputError(f"{shot_path}: is {what}, not a shot; label the shot it was made from")


def check_labels_layer_owned(labels_path: Path, shot_path: Path) -> None:
    """InputError unless ``labels_path`` is a new file or a layer stamped as usdretarget's labels layer (and
    writable): labels are never written into the shot's own layers, the graph or any other user file."""
    from usdretarget.usd.safe_files import check_replaceable

    state = check_replaceable(
        labels_path, owned=is_labels_layer, what="a labels layer written by usdretarget label", force=False,
        remedy="labels are written only to a new file or to a labels layer usdretarget made "
               f"(default {labels_layer_path(shot_path).name}); pass another --labels",
    )
    if state.kind == "layer":
        owner = state.layer.customLayerData.get(LABELS_KEY)
        if owner != shot_path.name:
            log.warning("%s: labels layer made for %s, used for %s", labels_path, owner, shot_path.name)


_SCOPE_TYPES = ("", "Scope")
_GROUP_TYPES = ("", "Scope", "Xform")


class LabelEditor:
    """Add/remove labels of one shot; the changes go to the shot's labels layer only.

    ``LabelEditor(shot_path)`` opens the composed shot (with the labels layer, if any); ``add``/``remove``
    validate against it and edit an in-memory copy of the labels layer; ``save()`` writes it atomically (the
    layer is created on first save with the shot's time metadata).
    """

    def __init__(self, shot_path: str | Path, *, labels_path: str | Path | None = None, writable: bool = True):
        from usdretarget.usd.output import copy_stage_metadata, open_layer, open_stage

        self.shot_path = Path(shot_path)
        self.labels_path = Path(labels_path) if labels_path else labels_layer_path(self.shot_path)
        self.writable = writable
        if self.labels_path.resolve() == self.shot_path.resolve():
            raise InputError(f"{self.labels_path}: the labels layer cannot be the shot itself")
        if self.labels_path.suffix != ".usda":
            raise InputError(f"{self.labels_path}: the labels layer must be a .usda file")
        check_shot_is_user_layer(self.shot_path)
        if writable:
            check_labels_layer_owned(self.labels_path, self.shot_path)
        if self.labels_path.is_file():
            # edit the registry's layer in place: the composed stage sees every edit live
            self.layer = open_layer(self.labels_path, what="labels layer", fresh=False)
            self.stage = open_shot(self.shot_path, labels=self.labels_path)
            root = self.stage.GetRootLayer()
        else:
            shot_stage = open_stage(self.shot_path, what="shot")
            root = shot_stage.GetRootLayer()
            self.layer = Sdf.Layer.CreateAnonymous("labels.usda")
            copy_stage_metadata(root, self.layer, include_default_prim=False)
            self.layer.documentation = (
                f"Labelled correspondences for {self.shot_path.name}, written by usdretarget label. "
                "Composed by usdretarget over the shot (session sublayer); the shot's files are not edited."
            )
            data = dict(self.layer.customLayerData)
            data[LABELS_KEY] = self.shot_path.name
            self.layer.customLayerData = data
            session = Sdf.Layer.CreateAnonymous("labels_session.usda")
            session.subLayerPaths.append(self.layer.identifier)
            self.stage = Usd.Stage.Open(root, session)
        tcps_shot, tcps_labels = float(root.timeCodesPerSecond), float(self.layer.timeCodesPerSecond)
        if tcps_shot != tcps_labels:
            log.warning(
                "%s: timeCodesPerSecond %g differs from the shot's %g; new label times are written in the shot's "
                "time and scaled on composition", self.labels_path, tcps_labels, tcps_shot,
            )
        self._scale = tcps_labels / tcps_shot
        self.changed = False

    # ---------------------------------------------------------------------------------------------- queries
    def labels(self) -> list[LabelRecord]:
        """The composed labels, with this editor's unsaved changes."""
        return list_labels(self.stage, labels_layer=self.layer)

    _composed_labels = labels

    def default_scope(self) -> str:
        """The parent of the existing labels when they share one, else ``/Correspondences``."""
        parents = Counter(str(Sdf.Path(r.path).GetParentPath()) for r in self._composed_labels())
        return parents.most_common(1)[0][0] if parents else DEFAULT_SCOPE

    def _default_target(self, attr: str) -> str:
        """The ``source`` / ``pose_animation`` the existing labels use (most of them, no tie); without labels,
        the one ``usdretarget new-shot`` recorded in the shot root's customLayerData ``usdretarget:newShot``."""
        values = Counter(getattr(r, attr) for r in self._composed_labels() if getattr(r, attr))
        if not values:
            info = self.stage.GetRootLayer().customLayerData.get(NEW_SHOT_KEY)
            key = {"source": "source", "pose_animation": "poseAnimation"}[attr]
            return str(info.get(key, "")) if isinstance(info, dict) else ""
        (best, n), *rest = values.most_common()
        if rest and rest[0][1] == n:
            return ""
        return best

    # ---------------------------------------------------------------------------------------------- editing
    def _check_prim(self, path: str, what: str, time: float, option: str, *, snap: bool = False) -> tuple[str, float]:
        """(prim path, time) of a label's source or pose: the prim checked, the time a frame of its data (with
        ``snap`` rounded to the nearest frame). Messages use the prim's own words: a marker set's markers, a
        SkelAnimation source's curves, a pose animation's poses."""
        where = self.shot_path
        if not path:
            raise InputError(f"{where}: no {what} given and none can be inferred from existing labels; pass {option}")
        sdf_path = Sdf.Path(path) if Sdf.Path.IsValidPathString(path) else Sdf.Path()
        if sdf_path.isEmpty or not sdf_path.IsAbsolutePath() or not sdf_path.IsPrimPath():
            raise InputError(f"{where}: {option} {path!r} is not an absolute prim path")
        prim = self.stage.GetPrimAtPath(sdf_path)
        if not prim or not prim.IsActive():
            raise InputError(f"{where}: no prim {path} in the shot ({what}, {option})")
        if what == "pose animation" and not prim.IsA(UsdSkel.Animation):
            raise InputError(f"{where}: {path} is a {prim.GetTypeName() or 'typeless prim'}, not a SkelAnimation ({option})")
        if what == "source" and not (
            prim.IsA(UsdSkel.Animation) or prim.IsA(UsdGeom.PointBased) or prim.HasAPI("MocapMarkersAPI")
        ):
            log.warning("%s: source %s is neither a marker set nor a SkelAnimation", where, path)
        words = "poses" if what == "pose animation" else ("curves" if prim.IsA(UsdSkel.Animation) else "markers")
        flag = prim.GetAttribute("retarget:valid")
        if what == "source" and flag and flag.HasAuthoredValue() and flag.Get(time) is False:
            raise InputError(f"{where}: {path} has no data at frame {time:g} (no {words}: retarget:valid is false, "
                             "tracking was lost); label another frame")
        samples = _sample_times(prim)
        if what == "pose animation" and not samples.size:
            raise InputError(f"{where}: {path} has no time-sampled blendShapeWeights: no poses to label ({option})")
        if samples.size:
            if not (samples[0] - 0.5 <= time <= samples[-1] + 0.5) or \
                    (not snap and not (samples[0] - 1e-6 <= time <= samples[-1] + 1e-6)):
                raise InputError(
                    f"{where}: {what} time {time:g} is outside {path}'s animation ({words} at time codes "
                    f"{samples[0]:g}..{samples[-1]:g})"
                )
            nearest = float(samples[np.argmin(np.abs(samples - time))])
            if abs(nearest - time) > 1e-6:
                if not snap:
                    raise InputError(f"{where}: {what} time {time:g} is not a frame of {path} (nearest "
                                     f"{nearest:g}); --snap rounds times to the nearest frame")
                log.info("%s: %s time %g snapped to frame %g of %s", where, what, time, nearest, path)
                time = nearest
        if not _exact_in_text(time):
            raise InputError(f"{where}: {what} time {time:g}: USD's text format keeps six significant digits of a "
                             "timecode, so this time would not survive a save; use time codes below 1,000,000")
        if what == "source":
            hidden = _occluded_markers(prim, time)
            if hidden:
                raise InputError(
                    f"{where}: frame {time:g} of {path} has occluded markers {', '.join(hidden[:10])}"
                    f"{' ...' if len(hidden) > 10 else ''}; label a frame where every marker is seen"
                )
        return str(sdf_path), float(time)

    def _check_scope(self, scope: str) -> None:
        """InputError unless ``scope`` is an absolute prim path whose prim (if any) is a Scope or typeless prim
        and whose existing ancestors are Scope, Xform or typeless prims (labels do not go inside a mesh,
        a skeleton, an animation or another label)."""
        if not Sdf.Path.IsValidPathString(scope) or not Sdf.Path(scope).IsAbsolutePath() \
                or not Sdf.Path(scope).IsPrimPath():
            raise InputError(f"{self.shot_path}: --scope {scope!r} is not an absolute prim path")
        for prefix in Sdf.Path(scope).GetPrefixes():
            prim = self.stage.GetPrimAtPath(prefix)
            if not prim:
                continue
            allowed = _SCOPE_TYPES if prefix == Sdf.Path(scope) else _GROUP_TYPES
            if str(prim.GetTypeName()) not in allowed:
                raise InputError(
                    f"{self.shot_path}: --scope {scope}: {prefix} is a {prim.GetTypeName()}; labels go under a "
                    "Scope (or a typeless prim) outside the scene's geometry and animation"
                )

    @staticmethod
    def _next_name(taken: Iterable[str]) -> str:
        used = {int(m.group(1)) for n in taken if (m := _LABEL_NAME.match(n))}
        k = max(used, default=0) + 1
        return f"Label_{k:02d}"

    def add(
        self,
        source_time: float,
        pose_time: float,
        *,
        source: str | None = None,
        pose_animation: str | None = None,
        name: str | None = None,
        scope: str | None = None,
        replace: bool = False,
        snap: bool = False,
    ) -> str:
        """Add one label; returns its prim path. Unknown prims, times outside the animation or (without ``snap``,
        which rounds them to the nearest frame) between its frames, a name in use or a second label of the same
        source frame (without ``replace``) -> InputError."""
        source, source_time = self._check_prim(source or self._default_target("source"), "source",
                                               float(source_time), "--source", snap=snap)
        pose, pose_time = self._check_prim(pose_animation or self._default_target("pose_animation"),
                                           "pose animation", float(pose_time), "--pose-anim", snap=snap)
        existing = self._composed_labels()
        clash = [r for r in existing if r.source == source and abs(r.source_time - float(source_time)) < 1e-6]
        same = [r for r in clash if r.pose_animation == pose and abs(r.pose_time - float(pose_time)) < 1e-6]
        if same and len(clash) == len(same):
            log.warning("%s: %s already pairs %s @ %g with %s @ %g; duplicate not added", self.shot_path,
                        same[0].path, source, float(source_time), pose, float(pose_time))
            return same[0].path
        if clash and not replace:
            other = clash[0]
            raise InputError(
                f"{self.shot_path}: conflicting labels: {other.path} already labels {source} at time "
                f"{float(source_time):g} with pose {other.pose_animation} @ {other.pose_time:g}; the new label "
                f"{name or '(unnamed)'} pairs it with {pose} @ {float(pose_time):g} (use --replace to replace it)"
            )
        scope = scope or self.default_scope()
        self._check_scope(scope)
        for r in clash:
            self._remove_record(r)
        siblings = {Sdf.Path(r.path).name for r in existing if str(Sdf.Path(r.path).GetParentPath()) == scope}
        scope_prim = self.stage.GetPrimAtPath(scope)
        if scope_prim:
            siblings |= {c.GetName() for c in scope_prim.GetAllChildren()}
        name = name or self._next_name(siblings)
        if not Sdf.Path.IsValidIdentifier(name):
            raise InputError(f"{self.shot_path}: label name {name!r} is not a valid prim name")
        if name in siblings - {Sdf.Path(r.path).name for r in clash}:
            raise InputError(f"{self.shot_path}: {scope}/{name} already exists")
        path = Sdf.Path(scope).AppendChild(name)
        self._author(path, source, pose, float(source_time), float(pose_time))
        self.changed = True
        log.info("%s: %s = %s @ %g  <->  %s @ %g", self.labels_path, path, source, source_time, pose, pose_time)
        return str(path)

    def _author(self, path: Sdf.Path, source: str, pose: str, source_time: float, pose_time: float) -> None:
        """Write the RetargetLabel spec (and the scope's undefined ancestors, a new scope as a Scope)."""
        undefined = [a for a in path.GetParentPath().GetPrefixes() if not _is_defined(self.stage, a)]
        scope = self.stage.GetPrimAtPath(path.GetParentPath())
        new_scope = path.GetParentPath() in undefined and not (scope and scope.GetTypeName())
        with Sdf.ChangeBlock():
            spec = Sdf.CreatePrimInLayer(self.layer, path)  # ancestors are created as overs
            for ancestor in undefined:
                self.layer.GetPrimAtPath(ancestor).specifier = Sdf.SpecifierDef
            if new_scope:
                self.layer.GetPrimAtPath(path.GetParentPath()).typeName = "Scope"
            spec.specifier = Sdf.SpecifierDef
            spec.typeName = LABEL_TYPE
            for rel_name, target in (("source", source), ("poseAnimation", pose)):
                rel = Sdf.RelationshipSpec(spec, rel_name, False)
                rel.targetPathList.explicitItems = [Sdf.Path(target)]
            for attr_name, value in (("sourceTime", source_time), ("poseTime", pose_time)):
                attr = Sdf.AttributeSpec(spec, attr_name, Sdf.ValueTypeNames.TimeCode)
                attr.default = Sdf.TimeCode(float(value) * self._scale)

    def _remove_record(self, record: LabelRecord) -> None:
        path = Sdf.Path(record.path)
        spec = self.layer.GetPrimAtPath(path)
        defined_elsewhere = any(
            s.layer != self.layer and s.specifier == Sdf.SpecifierDef
            for s in self.stage.GetPrimAtPath(path).GetPrimStack()
        ) if self.stage.GetPrimAtPath(path) else False
        with Sdf.ChangeBlock():
            if spec is not None:
                parent = self.layer.GetPrimAtPath(path.GetParentPath()) or self.layer.pseudoRoot
                del parent.nameChildren[path.name]
            if defined_elsewhere:
                over = Sdf.CreatePrimInLayer(self.layer, path)
                over.specifier = Sdf.SpecifierOver
                over.active = False
                log.info("%s: %s is the animator's label; deactivated in the labels layer", self.labels_path, path)
        self.changed = True

    def remove(self, names: Sequence[str] = (), *, source_time: float | None = None, source: str | None = None) -> list[str]:
        """Remove labels by name/path, or the label(s) of ``source_time`` (optionally of ``source`` only).
        Unknown names or no label at that time -> InputError. Returns the removed paths."""
        records = self._composed_labels()
        chosen: list[LabelRecord] = []
        for name in names:
            hits = [r for r in records if r.path == name or Sdf.Path(r.path).name == name]
            if not hits:
                raise InputError(f"{self.shot_path}: no label named {name!r} (see `usdretarget label list`)")
            if len(hits) > 1:
                raise InputError(f"{self.shot_path}: {name!r} names several labels ({', '.join(h.path for h in hits)}); give the path")
            chosen += hits
        if source_time is not None:
            hits = [
                r for r in records
                if abs(r.source_time - float(source_time)) < 1e-6 and (source is None or r.source == source)
            ]
            if not hits:
                raise InputError(f"{self.shot_path}: no label at source time {float(source_time):g}")
            chosen += hits
        if not chosen:
            raise InputError(f"{self.shot_path}: name the label(s) to remove or give --source-time")
        done = []
        for r in {r.path: r for r in chosen}.values():
            self._remove_record(r)
            done.append(r.path)
        return done

    def import_csv(self, csv_path: str | Path, *, replace: bool = False, scope: str | None = None,
                   snap: bool = False) -> list[str]:
        """Add every pair of a CSV file (header ``source_time,pose_time`` and optionally ``source``,
        ``pose_anim``, ``name``). All rows are checked before anything is kept; one InputError names every bad
        line (file and line each). ``snap`` rounds the times to the nearest frame."""
        csv_path = Path(csv_path)
        try:
            text = csv_path.read_text(encoding="utf-8-sig")
        except FileNotFoundError:
            raise InputError(f"{csv_path}: file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{csv_path}: cannot read as text ({exc})") from None
        rows = list(csv.reader(text.splitlines()))
        rows = [r for r in rows if any(c.strip() for c in r)]
        if not rows:
            raise InputError(f"{csv_path}: empty file (expected a header source_time,pose_time[,source,pose_anim,name])")
        header = [c.strip().lower().replace("-", "_") for c in rows[0]]
        aliases = {"pose_animation": "pose_anim", "sourcetime": "source_time", "posetime": "pose_time"}
        header = [aliases.get(h, h) for h in header]
        known = {"source_time", "pose_time", "source", "pose_anim", "name"}
        missing = [c for c in ("source_time", "pose_time") if c not in header]
        unknown = [c for c in header if c not in known]
        if missing or unknown:
            raise InputError(
                f"{csv_path}: line 1: header must name source_time and pose_time (optional source, pose_anim, name)"
                + (f"; missing {', '.join(missing)}" if missing else "")
                + (f"; unknown column(s) {', '.join(unknown)}" if unknown else "")
            )
        if len(rows) == 1:
            raise InputError(f"{csv_path}: no label rows after the header")
        snapshot = Sdf.Layer.CreateAnonymous("labels_backup.usda")
        snapshot.TransferContent(self.layer)
        added: list[str] = []
        seen: dict[tuple[str, float], tuple[int, str, float]] = {}
        before = {r.path for r in self._composed_labels()}
        errors: list[str] = []
        for lineno, row in enumerate(rows[1:], start=2):
            try:
                path = self._import_row(csv_path, lineno, header, row, seen, scope=scope, replace=replace, snap=snap)
            except InputError as exc:
                message = str(exc)
                errors.append(message if message.startswith(f"{csv_path}:") else f"{csv_path}: line {lineno}: {message}")
                continue
            if path is not None and path not in added and path not in before:
                added.append(path)
        if errors:
            self.layer.TransferContent(snapshot)
            self.changed = False
            count = f"{len(errors)} bad line(s), nothing imported:\n  " if len(errors) > 1 else ""
            raise InputError(count + "\n  ".join(errors))
        return added

    def _import_row(self, csv_path: Path, lineno: int, header: list[str], row: list[str], seen: dict, *,
                    scope, replace: bool, snap: bool) -> str | None:
        """Add the label of one CSV row (its prim path; None for a row repeating an earlier one)."""
        if len(row) != len(header):
            raise InputError(f"{len(row)} fields, expected {len(header)}")
        rec = {h: c.strip() for h, c in zip(header, row)}
        try:
            st, pt = float(rec["source_time"]), float(rec["pose_time"])
        except ValueError:
            raise InputError("source_time and pose_time must be numbers") from None
        if not (np.isfinite(st) and np.isfinite(pt)):
            raise InputError("times must be finite")
        if self._import_conflict(csv_path, lineno, rec, st, pt, seen):
            return None  # the same pair twice in the file: kept once
        try:
            return self.add(st, pt, source=rec.get("source") or None, pose_animation=rec.get("pose_anim") or None,
                            name=rec.get("name") or None, scope=scope, replace=replace, snap=snap)
        except InputError as exc:
            raise InputError(f"{csv_path}: line {lineno}: {exc}") from None

    def _import_conflict(self, csv_path: Path, lineno: int, rec: dict, st: float, pt: float, seen: dict) -> bool:
        """Two rows of one file labelling the same source frame with different poses -> InputError naming both
        lines (``--replace`` replaces labels already in the shot, never a row of the same file). Returns True
        for a row repeating an earlier row exactly (logged; the caller skips it)."""
        source = rec.get("source") or self._default_target("source")
        pose = rec.get("pose_anim") or self._default_target("pose_animation")
        key = (source, round(st, 6))
        if key not in seen:
            seen[key] = (lineno, pose, pt)
            return False
        first_line, first_pose, first_pt = seen[key]
        if first_pose == pose and abs(first_pt - pt) <= 1e-6:
            log.warning("%s: line %d repeats line %d (%s @ %g <-> %s @ %g); kept once", csv_path, lineno,
                        first_line, source, st, pose, pt)
            return True
        raise InputError(
            f"{csv_path}: conflicting labels: line {first_line} pairs {source} @ {st:g} with {first_pose} @ "
            f"{first_pt:g}, line {lineno} with {pose} @ {pt:g}"
        )

    def save(self) -> Path | None:
        """Write the labels layer atomically (only when something changed). Returns its path or None."""
        from usdretarget.usd.output import atomic_export

        if not self.changed:
            return None
        if not self.writable:
            raise InputError(f"{self.labels_path}: opened read-only; nothing saved")
        check_labels_layer_owned(self.labels_path, self.shot_path)
        atomic_export([(self.layer, self.labels_path)])
        self.changed = False
        return self.labels_path


__all__ = [
    "add_labels_layer",
    "check_labels_layer_owned",
    "check_shot_is_user_layer",
    "is_labels_layer",
    "DEFAULT_SCOPE",
    "LABELS_SUFFIX",
    "LabelEditor",
    "LabelRecord",
    "labels_layer_path",
    "list_labels",
    "open_shot",
]
