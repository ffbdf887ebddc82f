"""Validate a USD file: USD's own validators (``pxr.UsdValidation``) plus usdretarget's checks.

usdretarget checks (codes ``usdretarget:*``):

- ``SchemaNotRegistered`` (error): a prim uses a usdretarget type or API schema USD does not know (the
  plugin was registered too late or is missing; see ``PXR_PLUGINPATH_NAME``).
- ``UnknownPrimType`` / ``UnknownAPISchema`` (warning): any other prim type or API schema USD cannot resolve.
- ``MarkersNotPoints`` (error): a marker set (``MocapMarkersAPI`` or ``mocap:markerNames``) that is not
  a ``UsdGeom.Points``.
- ``MarkersNoTimeSamples`` (error): a marker set whose ``points`` carry no time samples.
- ``MarkerCountMismatch`` (error): without ``ids``, a ``points`` sample whose length differs from the
  number of marker names.
- ``NonFinite`` (error): NaN or inf in a floating-point attribute value (default or any time sample).
- ``InvalidModel`` (error): a usdretarget model layer that does not read back.
- ``InvalidGraph`` (error): a ``RetargetGraph`` of the stage (with the shot's labels and override layers composed,
  as a run composes them) that a run would refuse: what graph validation reports (unknown node types or inputs,
  type mismatches, dangling connections, missing required inputs, cycles ...) and relationship targets of the
  wrong kind (:mod:`usdretarget.usd.graph_scene`); one issue per problem, at the prim or input at fault.
- ``UnreadableLayer`` (error): a sublayer, reference or payload (at any depth) that is missing, truncated or
  not USD; the message names the file and the layer naming it. The stage checks are then skipped (USD would
  compose the stage without that layer, so they would describe another scene).

Issues are returned in a stable order (USD validators first, then ours, each by path and time).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from pxr import Tf, Usd, UsdGeom, UsdValidation

from usdretarget.errors import InputError
from usdretarget.usd.diff import numeric
from usdretarget.usd.output import open_stage
from usdretarget.usd.schemas import API_SCHEMAS, SCHEMA_TYPES

__all__ = ["Issue", "SEVERITIES", "check_file", "check_stage", "usd_validator_names"]

_log = logging.getLogger("usdretarget.usd.check")

SEVERITIES = ("error", "warning", "info")
_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}
_OUR_TYPES = SCHEMA_TYPES
_OUR_APIS = API_SCHEMAS


@dataclass(frozen=True)
class Issue:
    """One finding: ``severity`` (error/warning/info), ``code`` (validator error identifier or
    ``usdretarget:<Name>``), ``path`` (prim or property path, ``/`` for the stage), ``message``,
    ``time`` (time code of the first offending sample, or None)."""

    severity: str
    code: str
    path: str
    message: str
    time: float | None = None

    def __str__(self) -> str:
        when = f" @ {self.time:g}" if self.time is not None else ""
        return f"{self.severity}: {self.path}{when}: {self.message} [{self.code}]"


def usd_validator_names() -> list[str]:
    """Names of every validator UsdValidation knows (plugins loaded on demand)."""
    return sorted(m.name for m in UsdValidation.ValidationRegistry().GetAllValidatorMetadata() if not m.isSuite)


def _usd_validation(stage: Usd.Stage, skip: Iterable[str]) -> list[Issue]:
    skip = set(skip)
    registry = UsdValidation.ValidationRegistry()
    validators = [v for v in registry.GetOrLoadAllValidators() if v.GetMetadata().name not in skip]
    if not validators:
        return []
    issues = []
    for error in UsdValidation.ValidationContext(validators).Validate(stage):
        if error.HasNoError():
            continue
        severity = _SEVERITY.get(error.GetType())
        if severity is None:
            continue
        path = "/"
        for site in error.GetSites():
            if site.IsProperty():
                path = str(site.GetProperty().GetPath())
                break
            if site.IsPrim():
                path = str(site.GetPrim().GetPath())
                break
        issues.append(Issue(severity, error.GetIdentifier(), path, error.GetMessage().strip()))
    written = _files_a_run_writes(stage)
    issues = [i for i in issues if not (i.code.endswith("UnresolvableDependency")
                                        and any(f in i.message for f in written))]
    return sorted(set(issues), key=lambda i: (i.path, i.code, i.message))


def _files_a_run_writes(stage: Usd.Stage) -> set[str]:
    """Resolved paths of the asset inputs of graph nodes that name files a run writes (``output_file`` ports, e.g.
    ``TrainSGPLVM.inputs:modelPath``): not there before the first run, so USD's missing-reference validator must
    not count them."""
    from usdretarget.graph.registry import default_registry

    registry, found = default_registry(), set()
    for prim in stage.Traverse():
        if prim.GetTypeName() != "RetargetNode":
            continue
        type_attr = prim.GetAttribute("node:type")
        cls = registry.get(type_attr.Get()) if type_attr and type_attr.Get() else None
        for port in getattr(cls, "inputs", ()):
            attr = prim.GetAttribute(f"inputs:{port.name}") if port.output_file else None
            value = attr.Get() if attr else None
            if value is not None and getattr(value, "path", ""):
                if value.resolvedPath:
                    found.add(value.resolvedPath)
                for spec in attr.GetPropertyStack(Usd.TimeCode.Default()):
                    found.add(os.path.normpath(spec.layer.ComputeAbsolutePath(str(value.path))))
    return {f"'{f}'" for f in found if f}


def _schema_checks(prim: Usd.Prim) -> list[Issue]:
    issues = []
    path = str(prim.GetPath())
    info = prim.GetPrimTypeInfo()
    type_name = str(prim.GetTypeName())
    if type_name and info.GetSchemaType().isUnknown:
        if type_name in _OUR_TYPES:
            issues.append(Issue("error", "usdretarget:SchemaNotRegistered", path,
                                f"type {type_name} is a usdretarget schema USD does not know: import usdretarget "
                                "before opening stages, or add usdretarget/schemas to PXR_PLUGINPATH_NAME"))
        else:
            issues.append(Issue("warning", "usdretarget:UnknownPrimType", path, f"unknown prim type {type_name!r}"))
    valid = set(prim.GetAppliedSchemas())
    for api in info.GetAppliedAPISchemas():
        if api in valid:
            continue
        base = Usd.SchemaRegistry.GetTypeNameAndInstance(api)[0]
        if base in _OUR_APIS:
            issues.append(Issue("error", "usdretarget:SchemaNotRegistered", path,
                                f"API schema {api} is a usdretarget schema USD does not know: import usdretarget "
                                "before opening stages, or add usdretarget/schemas to PXR_PLUGINPATH_NAME"))
        else:
            issues.append(Issue("warning", "usdretarget:UnknownAPISchema", path, f"unknown API schema {api!r}"))
    return issues


def _is_marker_set(prim: Usd.Prim) -> bool:
    return "MocapMarkersAPI" in prim.GetPrimTypeInfo().GetAppliedAPISchemas() or prim.HasAttribute(
        "mocap:markerNames")


def _marker_checks(prim: Usd.Prim) -> list[Issue]:
    path = str(prim.GetPath())
    if not prim.IsA(UsdGeom.Points):
        return [Issue("error", "usdretarget:MarkersNotPoints", path,
                      f"marker set must be a UsdGeom.Points, found type {prim.GetTypeName() or '(none)'!r}")]
    points = UsdGeom.Points(prim).GetPointsAttr()
    times = points.GetTimeSamples()
    if not times:
        return [Issue("error", "usdretarget:MarkersNoTimeSamples", f"{path}.points",
                      "marker set has no time samples on points")]
    names_attr = prim.GetAttribute("mocap:markerNames")
    names = names_attr.Get() if names_attr else None
    if names is None or UsdGeom.Points(prim).GetIdsAttr().HasAuthoredValue():
        return []
    n_names = len(names)
    bad = [(t, len(v)) for t in times if (v := points.Get(t)) is not None and len(v) != n_names]
    if bad:
        t, n = bad[0]
        return [Issue("error", "usdretarget:MarkerCountMismatch", f"{path}.points",
                      f"{len(bad)} of {len(times)} samples do not hold one point per marker name "
                      f"({n} points, {n_names} names) and no ids are authored", t)]
    return []


def _is_float(value) -> bool:
    arr = numeric(value)
    return arr is not None and arr.dtype.kind == "f"


def _finite_checks(prim: Usd.Prim) -> list[Issue]:
    issues = []
    for attr in prim.GetAttributes():
        if not attr.HasAuthoredValue():
            continue
        times = attr.GetTimeSamples()
        first = attr.Get(times[0]) if times else attr.Get(Usd.TimeCode.Default())
        if first is None or not _is_float(first):
            continue  # not floating point (the value type is the same at every time)
        candidates = [(t, attr.Get(t)) for t in times] if times else [(None, first)]
        bad_times = [t for t, value in candidates
                     if (arr := numeric(value)) is not None and not np.isfinite(arr).all()]
        if bad_times:
            where = "its default value" if bad_times[0] is None else f"{len(bad_times)} time sample(s)"
            issues.append(Issue("error", "usdretarget:NonFinite", str(attr.GetPath()),
                                f"NaN or inf in {where}", bad_times[0]))
    return issues


def _model_checks(path: str, stage: Usd.Stage) -> list[Issue]:
    from usdretarget.usd.model_io import MODEL_LAYER_KEY, MODEL_TYPE, read_model_layer

    layer = stage.GetRootLayer()
    if not layer.customLayerData.get(MODEL_LAYER_KEY, False):
        return []
    issues = []
    for prim in layer.rootPrims:
        if prim.typeName != MODEL_TYPE:
            continue
        try:
            read_model_layer(path, prim_path=str(prim.path))
        except InputError as exc:
            issues.append(Issue("error", "usdretarget:InvalidModel", str(prim.path), str(exc)))
    return issues


def _problem_issue(problem: str) -> Issue:
    """An InvalidGraph issue from a problem text ``"<prim or property path>: message"``."""
    where, sep, message = problem.partition(": ")
    if not sep or not where.startswith("/"):
        return Issue("error", "usdretarget:InvalidGraph", "/", problem)
    return Issue("error", "usdretarget:InvalidGraph", where, message)


def graph_issues(path: str | os.PathLike) -> list[Issue]:
    """``InvalidGraph`` issues of every RetargetGraph the file composes, with the shot's labels layer and override
    layer composed over it as a run does (the same validation as ``run``: graph, then relationship targets; a graph
    file, whose root prims are all graphs, is meant for ``--graph`` over a shot: its targets are not checked)."""
    from usdretarget.graph.build import graph_problems
    from usdretarget.graph.registry import default_registry
    from usdretarget.graph.usd_graph import find_graphs, read_graph
    from usdretarget.usd.graph_scene import scene_problems
    from usdretarget.usd.labels import add_labels_layer
    from usdretarget.usd.overrides import add_overrides_layer

    stage = open_stage(path, what="USD file")
    graphs = find_graphs(stage)
    if not graphs:
        return []
    add_labels_layer(stage, path)
    add_overrides_layer(stage, path)
    roots = list(stage.GetRootLayer().rootPrims)
    graph_file = bool(roots) and all(p.typeName == "RetargetGraph" for p in roots)  # for --graph: no scene
    registry = default_registry()
    issues = []
    for graph_path in find_graphs(stage):
        graph = read_graph(stage, graph_path)
        problems = graph_problems(graph, registry)
        if not problems and not graph_file:
            problems = scene_problems(stage, graph)
        issues.extend(_problem_issue(p) for p in problems)
    return sorted(set(issues), key=lambda i: (i.path, i.message))


def check_stage(stage: Usd.Stage, *, usd_validators: bool = True, skip: Iterable[str] = ()) -> list[Issue]:
    """Issues of a composed stage: UsdValidation (all registered validators but ``skip``) + our checks."""
    issues = _usd_validation(stage, skip) if usd_validators else []
    ours: list[Issue] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimAllPrimsPredicate)
    for prim in stage.Traverse(predicate):
        ours.extend(_schema_checks(prim))
        if _is_marker_set(prim):
            ours.extend(_marker_checks(prim))
        ours.extend(_finite_checks(prim))
    ours.sort(key=lambda i: (i.path, i.time is not None, i.time or 0.0, i.code))
    return issues + ours


def check_file(path: str | os.PathLike, *, usd_validators: bool = True, skip: Iterable[str] = ()) -> list[Issue]:
    """Validate a USD file (opened as a composed stage). A missing or unreadable FILE raises InputError (exit 2);
    an unreadable layer it composes is an ``UnreadableLayer`` issue (exit 1), with no traceback."""
    from usdretarget.usd.layer_deps import broken_dependencies
    from usdretarget.usd.output import open_layer

    path = os.fspath(path)
    open_layer(path, what="USD file")  # the FILE itself: InputError naming it
    broken = broken_dependencies(path)
    if broken:
        issues = [Issue("error", "usdretarget:UnreadableLayer", b.path, f"{b.reason} (named @{b.asset}@ in {b.named_by})")
                  for b in broken]
        _log.debug("%s: %d unreadable layer(s); stage checks skipped", path, len(issues))
        return issues
    try:
        stage = open_stage(path, what="USD file")
        issues = check_stage(stage, usd_validators=usd_validators, skip=skip)
        issues.extend(_model_checks(path, stage))
        issues.extend(graph_issues(path))
    except Tf.ErrorException as exc:
        from usdretarget.usd.output import pxr_error_text

        return [Issue("error", "usdretarget:UnreadableLayer", "/", f"{path}: {pxr_error_text(exc)}")]
    _log.debug("%s: %d issues", path, len(issues))
    return issues
