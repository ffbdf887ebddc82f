"""``usdretarget graph set/unset/new``: change a shot's graph through its override layer (:mod:`.overrides`).

    set_inputs("shot.usda", ["Train.maxIter=100", "SourceMap.mode=offline"])
    unset_inputs("shot.usda", ["Train.maxIter"])
    new_graph("shot.usda", "generative")

A setting is ``Node.input=VALUE``: ``Node`` is the node prim's name under the graph (or its full prim path),
``input`` one of its literal inputs, VALUE parsed by the port's declared type
(:func:`~usdretarget.usd.overrides.parse_value`). An input connected to the graph prim's own interface input
(``inputs:mode.connect = </Graph.inputs:mode>``) is set on the graph prim, where its value comes from. Every
setting is checked before anything is written (InputError naming the first setting at fault; nothing written).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from pxr import Sdf, Usd

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.graph_settings")

#: ``graph new --family`` names (those of ``Retargeter(config=...)`` that have a graph).
FAMILIES = ("generative", "sgplvm", "paper")


def _open(shot: Path, graph: str | None = None):
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.shot import open_shot

    if not shot.is_file():
        raise InputError(f"{shot}: shot not found" if not shot.exists() else f"{shot}: not a shot file")
    stage, graph_path = open_shot(shot, graph, labels=False)
    return stage, graph_path, read_graph(stage, graph_path)


def _node_path(spec: str, graph_path: str, raw) -> str:
    """The prim path of the node ``spec`` names (its name under the graph, or its full prim path)."""
    if spec.startswith("/"):
        if spec in raw:
            return spec
    else:
        direct = f"{graph_path}/{spec}"
        if direct in raw:
            return direct
        named = [p for p in raw if p.rsplit("/", 1)[-1] == spec]
        if len(named) == 1:
            return named[0]
        if len(named) > 1:
            raise InputError(f"{spec}: several nodes of {graph_path} are named so ({', '.join(named)}): "
                             "give the full prim path")
    names = ", ".join(p[len(graph_path) + 1:] if p.startswith(graph_path + "/") else p for p in raw)
    raise InputError(f"{spec}: no node of {graph_path} is called so (nodes: {names or 'none'})")


def _split(setting: str, *, with_value: bool) -> tuple[str, str, str]:
    target, eq, value = setting.partition("=")
    if with_value and not eq:
        raise InputError(f"{setting!r}: expected Node.input=VALUE")
    if not with_value and eq:
        raise InputError(f"{setting!r}: expected Node.input (no value)")
    node, dot, name = target.strip().rpartition(".")
    if not dot or not node or not name:
        raise InputError(f"{setting!r}: expected Node.input{'=VALUE' if with_value else ''} (e.g. Train.maxIter"
                         f"{'=100' if with_value else ''})")
    if name.startswith("inputs:"):
        name = name[len("inputs:"):]
    return node, name, value


def _target(stage: Usd.Stage, graph_path: str, raw, registry, node_spec: str, name: str):
    """(attribute path to author, port) of ``node_spec.name``; InputError naming what is wrong."""
    from usdretarget.graph.ports import REL, is_literal

    path = _node_path(node_spec, graph_path, raw)
    type_name = raw.nodes[path].get("type_name")
    cls = registry.get(type_name) if type_name else None
    if cls is None:
        raise InputError(f"{path}: node type {type_name!r} is not installed; its inputs are unknown")
    port = cls.input_port(name)
    where = f"{path}.inputs:{name}"
    if port is None:
        raise InputError(f"{where}: {cls.type_name} has no input {name!r} "
                         f"(inputs: {', '.join(p.name for p in cls.inputs if is_literal(p.type))})")
    if port.type == REL:
        raise InputError(f"{where}: a relationship to scene prims; graph set sets values only")
    if not is_literal(port.type):
        raise InputError(f"{where}: a {port.type} input is connected, not set")
    attr = stage.GetPrimAtPath(path).GetAttribute(f"inputs:{name}")
    conns = attr.GetConnections() if attr else []
    if conns:
        src = conns[0]
        if src.GetPrimPath() == Sdf.Path(graph_path) and src.name.startswith("inputs:"):
            return str(src), port  # the value comes from the graph prim's interface input
        raise InputError(f"{where}: connected to {src}; graph set sets values only")
    return f"{path}.inputs:{name}", port


def set_inputs(shot: str | os.PathLike, settings: list[str], *, graph: str | None = None,
               registry=None) -> tuple[Path, list[str]]:
    """Author every ``Node.input=VALUE`` of ``settings`` into the shot's override layer; (its path, the lines
    ``path = value`` written). All are checked first (InputError: nothing written)."""
    from usdretarget.graph.registry import default_registry
    from usdretarget.usd.overrides import GraphOverrides, parse_value, shown

    shot = Path(shot)
    if not settings:
        raise InputError("graph set: give at least one Node.input=VALUE")
    editor = GraphOverrides(shot)
    stage, graph_path, raw = _open(shot, graph)
    registry = registry or default_registry()
    planned = []
    for setting in settings:
        node, name, text = _split(setting, with_value=True)
        attr_path, port = _target(stage, graph_path, raw, registry, node, name)
        planned.append((attr_path, port.type, parse_value(port, text, f"{attr_path} = {text!r}")))
    for attr_path, usd_type, value in planned:
        editor.set_value(attr_path, usd_type, value)
    editor.save()
    return editor.path, [f"{p} = {shown(v)}" for p, _t, v in planned]


def unset_inputs(shot: str | os.PathLike, targets: list[str], *, graph: str | None = None,
                 registry=None) -> tuple[Path, list[str]]:
    """Remove the override layer's value of every ``Node.input``; InputError (nothing written) when one names
    no node input or the layer sets no value there."""
    from usdretarget.graph.registry import default_registry
    from usdretarget.usd.overrides import GraphOverrides

    shot = Path(shot)
    if not targets:
        raise InputError("graph unset: give at least one Node.input")
    editor = GraphOverrides(shot)
    stage, graph_path, raw = _open(shot, graph)
    registry = registry or default_registry()
    paths = []
    for target in targets:
        node, name, _ = _split(target, with_value=False)
        attr_path, _port = _target(stage, graph_path, raw, registry, node, name)
        paths.append(attr_path)
    for attr_path in paths:
        if not editor.unset(attr_path):
            raise InputError(f"{attr_path}: {editor.path.name} sets no value there (nothing written)")
    editor.save()
    return editor.path, paths


# --------------------------------------------------------------------------------------------- graph new
def _one_target(raw, type_names: tuple[str, ...], port: str) -> tuple[str | None, dict]:
    for path, data in raw.nodes(data=True):
        if data.get("type_name") in type_names and data["rels"].get(port):
            return data["rels"][port][0], data
    return None, {}


def _literal(data: dict, name: str, default=()):
    value = data.get("literals", {}).get(name)
    return tuple(value[0]) if value is not None else default


def scene_bindings(raw, graph_path: str) -> dict:
    """The scene prims the graph reads, as keywords of the graph authoring functions: ``markers`` or
    ``source_animation`` (+ ``source_parameters``), ``character`` (+ ``extra_parameters``), ``correspondences``,
    ``mode``. InputError naming what the graph does not say."""
    markers, _ = _one_target(raw, ("ReadMarkers",), "markers")
    source, source_data = _one_target(raw, ("ReadSourceParameters",), "animation")
    character, char_data = _one_target(raw, ("ReadCharacterParameters",), "animation")
    correspondences, _ = _one_target(raw, ("ReadCorrespondences",), "correspondences")
    missing = [what for what, v in (("a source (ReadMarkers or ReadSourceParameters)", markers or source),
                                    ("the character (ReadCharacterParameters)", character),
                                    ("the labels (ReadCorrespondences)", correspondences)) if not v]
    if missing:
        raise InputError(f"{graph_path}: the graph does not name {' and '.join(missing)}; "
                         "graph new takes the scene prims from the current graph")
    kw = {"character": character, "extra_parameters": _literal(char_data, "extraParameters"),
          "correspondences": correspondences}
    if markers:
        kw["markers"] = markers
    else:
        kw["source_animation"] = source
        kw["source_parameters"] = _literal(source_data, "extraParameters")
    modes = [d["literals"]["mode"][0] for _p, d in raw.nodes(data=True)
             if str(d.get("type_name", "")).endswith("SourceMap") and "mode" in d.get("literals", {})]
    if modes:
        kw["mode"] = str(modes[0])
    return kw


def author_family_graph(stage: Usd.Stage, path: str, family: str, bindings: dict, model_path: str) -> None:
    """Author the graph of ``family`` at ``path`` (the node packages' own authoring functions)."""
    if family == "generative":
        from usdretarget_nodes.generative import author_generative_graph

        author_generative_graph(stage, path, model_path=model_path, **bindings)
    elif family == "sgplvm":
        from usdretarget_nodes.graphs import author_default_graph

        author_default_graph(stage, path, model_path=model_path, **bindings)
    elif family == "paper":
        from usdretarget_nodes.graphs import author_default_graph

        kw = dict(bindings, mode="online")
        author_default_graph(stage, path, model_path=model_path, per_column_y=False, latent_dim=8, n_neighbors=8,
                             n_unlabeled=100, **kw)
    else:
        raise InputError(f"--family {family!r}: not a graph family (families: {', '.join(FAMILIES)})")


def new_graph(shot: str | os.PathLike, family: str, *, graph: str | None = None) -> dict:
    """Replace the shot's graph by one of ``family`` reading the same scene prims.

    The graph is written to ``SHOT_graph.usda`` (stamped as usdretarget's) at
    :data:`~usdretarget.usd.overrides.NEW_GRAPH_PATH`; the override layer sublayers it and deactivates every
    other graph prim of the shot (their values set in the override layer are dropped). Both files are written
    together (nothing on error). Returns {"graph": path, "file": Path, "overrides": Path, "deactivated": [...],
    "dropped": [...]}."""
    from usdretarget.graph.usd_graph import find_graphs
    from usdretarget.usd.layer_stack import user_prim_layers
    from usdretarget.usd.overrides import NEW_GRAPH_PATH, GraphOverrides, graph_layer_path, new_graph_layer

    shot = Path(shot)
    if family not in FAMILIES:
        raise InputError(f"--family {family!r}: not a graph family (families: {', '.join(FAMILIES)})")
    editor = GraphOverrides(shot)
    stage, graph_path, raw = _open(shot, graph)
    bindings = scene_bindings(raw, graph_path)
    graph_file = graph_layer_path(shot)
    ours = {str(graph_file.resolve())}
    users = [p for p in user_prim_layers(stage, NEW_GRAPH_PATH)
             if str(Path(p).resolve()) not in ours]
    if users:
        raise InputError(f"{NEW_GRAPH_PATH}: the shot defines a prim there ({', '.join(users)}); graph new writes "
                         "its graph at that path")
    layer = new_graph_layer(shot, family)
    authoring = Usd.Stage.Open(layer)
    author_family_graph(authoring, NEW_GRAPH_PATH, family, bindings, model_path=f"./{family}_model.usdc")
    authoring.SetDefaultPrim(authoring.GetPrimAtPath(NEW_GRAPH_PATH))
    deactivate = [p for p in find_graphs(stage) if p != NEW_GRAPH_PATH]
    dropped = editor.replace_graph(graph_file, deactivate)
    editor.save(extra=[(layer, graph_file)])
    for p in dropped:
        log.warning("%s: override dropped (its graph was replaced)", p)
    return {"graph": NEW_GRAPH_PATH, "file": graph_file, "overrides": editor.path, "deactivated": deactivate,
            "dropped": dropped, "family": family}
