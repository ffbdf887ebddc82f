"""Open a shot for a run: every layer checked first, the labels layer and an optional graph file composed in.

    stage, graph_path = open_shot("shot.usda", "shared_graph.usda")

The scene access of the graph runner lives here so the engine itself stays free of ``pxr``.
"""

from __future__ import annotations

import os
from pathlib import Path

from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.usd.layer_stack import check_layers, check_time_metadata, prim_path_problem, user_prim_layers
from usdretarget.usd.safe_files import USD_SUFFIXES



def is_graph_file(graph: str | None) -> bool:
    """True when ``--graph`` names a file holding the graph rather than a prim path of the shot."""
    return bool(graph) and (not graph.startswith("/") or Path(graph).suffix in USD_SUFFIXES
                            or Path(graph).is_file())


def _graph_prim_of_file(layer: Sdf.Layer, graph_file: Path) -> str:
    from usdretarget.graph.usd_graph import GRAPH_TYPE

    found = []
    layer.Traverse(Sdf.Path.absoluteRootPath, lambda p: found.append(p) if (
        p.IsPrimPath() and layer.GetPrimAtPath(p) and layer.GetPrimAtPath(p).typeName == GRAPH_TYPE) else None)
    if not found:
        raise InputError(f"{graph_file}: defines no {GRAPH_TYPE} prim")
    if len(found) > 1:
        raise InputError(f"{graph_file}: defines several {GRAPH_TYPE} prims ({', '.join(map(str, found))}): "
                         "pass the prim path with --graph")
    return str(sorted(found)[0])


def _labels_file(shot: Path, labels) -> Path | None:
    from usdretarget.usd.labels import labels_layer_path

    if labels is False:
        return None
    if labels in (None, True):
        path = labels_layer_path(shot)
        return path if path.is_file() else None
    return Path(labels)


def open_shot(shot: str | os.PathLike, graph: str | None = None, *, labels=None,
              overrides: bool = True) -> tuple[Usd.Stage, str]:
    """``(stage, graph_prim_path)`` for a shot and an optional ``graph`` (a prim path, or a .usd file that holds
    the graph; the file is added to the session layer so its relationships resolve against the shot).

    Before the stage is opened, the shot root layer and every layer it composes, the labels layer and the graph
    file are opened (InputError naming a missing or unparsable one), and a root layer whose missing time
    metadata would retime its sublayers is refused (:func:`~usdretarget.usd.layer_stack.check_time_metadata`).

    ``labels``: the shot's labels layer is composed in the session layer like ``usdretarget label`` does
    (None: ``SHOT_labels.usda`` beside the shot when it exists; a path: that layer; False: none).
    ``overrides``: compose the shot's override layer ``SHOT_overrides.usda`` (written by ``usdretarget graph
    set/new``) as the strongest session sublayer (:func:`usdretarget.usd.overrides.add_overrides_layer`).
    """
    from usdretarget.graph.usd_graph import resolve_graph_path
    from usdretarget.usd.labels import open_shot as open_with_labels
    from usdretarget.usd.overrides import add_overrides_layer, overrides_layer_path

    shot = Path(shot)
    root = check_layers(shot, what="shot")[0]
    check_time_metadata(root, shot)
    label_file = _labels_file(shot, labels)
    if label_file is not None and label_file.is_file():
        check_layers(label_file, what="labels layer")
    graph_file = Path(graph) if is_graph_file(graph) else None
    if graph_file is not None:
        check_layers(graph_file, what="graph layer")
    override_file = overrides_layer_path(shot) if overrides else None
    if override_file is not None and override_file.is_file():
        check_layers(override_file, what="override layer")
    stage = open_with_labels(shot, labels=labels)
    if override_file is not None:
        add_overrides_layer(stage, shot)
    if graph_file is None:
        return stage, _active(stage, resolve_graph_path(stage, graph))
    layer = Sdf.Layer.FindOrOpen(str(graph_file.resolve()))
    stage.GetSessionLayer().subLayerPaths.append(str(graph_file.resolve()))
    return stage, _active(stage, _graph_prim_of_file(layer, graph_file))


def _active(stage: Usd.Stage, graph_path: str) -> str:
    """``graph_path``, or InputError when the prim is deactivated (e.g. by ``usdretarget graph new``)."""
    prim = stage.GetPrimAtPath(graph_path)
    if prim and not prim.IsActive():
        raise InputError(f"{graph_path}: the graph prim is deactivated (active = false"
                         + (", by the shot's override layer, see usdretarget graph show" if any(
                             spec.layer.customLayerData.get("usdretarget:overridesFor") for spec in prim.GetPrimStack()
                             if spec.HasInfo("active")) else "") + ")")
    return graph_path


def generated_prim_problem(stage: Usd.Stage, prim_path: str) -> str | None:
    """Why a run may not author a generated prim at ``prim_path`` (None when it may).

    It must be an absolute prim path that no user layer of the shot defines (a generated prim there would
    replace the user's, e.g. turn the character's SkelAnimation into Points)."""
    problem = prim_path_problem(prim_path)
    if problem:
        return problem
    layers = user_prim_layers(stage, prim_path)
    if layers:
        prim = stage.GetPrimAtPath(prim_path)
        kind = prim.GetTypeName() or "prim"
        return f"the user's {kind} {prim_path} is defined there (in {', '.join(layers)})"
    return None


def check_generated_prims(stage: Usd.Stage, layer: Sdf.Layer) -> None:
    """InputError when the generated ``layer`` defines a prim (``def`` with a type or properties) where a user
    layer of ``stage`` defines one: generated prims never replace the user's (an ``over`` is how results are
    authored onto user prims)."""
    problems = []

    def visit(path: Sdf.Path) -> None:
        if not path.IsPrimPath():
            return
        spec = layer.GetPrimAtPath(path)
        if spec is None or spec.specifier != Sdf.SpecifierDef or not (spec.typeName or spec.properties):
            return
        users = user_prim_layers(stage, str(path))
        if users:
            problems.append(f"{path} ({spec.typeName or 'prim'}) would replace the user's prim defined in "
                            f"{', '.join(users)}")

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    if problems:
        raise InputError("generated prims at paths the user's layers define (nothing written): "
                         + "; ".join(problems))
