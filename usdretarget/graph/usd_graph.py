"""Read a ``RetargetGraph`` prim of a composed stage into a raw networkx graph, and author graphs.

The only module of the graph engine that imports ``pxr``.  A graph prim has ``RetargetNode`` descendants, each
with ``uniform token node:type``, ``uniform int node:version`` (optional), literal ``inputs:*`` attributes,
``inputs:*`` attribute connections to other nodes' ``outputs:*`` (``inputs:model.connect =
</Graph/Train.outputs:model>``) or to the graph's own interface inputs (``inputs:mode.connect =
</Graph.inputs:mode>``: the node takes the value authored on the graph prim, so a shot overrides one attribute),
and ``inputs:*`` relationships to scene prims.
"""

from __future__ import annotations

import os
from typing import Any, Mapping

import numpy as np
import networkx as nx
from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.graph.build import add_raw_node, new_graph
from usdretarget.graph.hashing import canonical
from usdretarget.graph.node import Node
from usdretarget.graph.ports import REL, is_literal

GRAPH_TYPE = "RetargetGraph"
NODE_TYPE = "RetargetNode"
INPUTS = "inputs:"
OUTPUTS = "outputs:"


def find_graphs(stage: Usd.Stage) -> list[str]:
    """Prim paths of every ``RetargetGraph`` prim on the stage (composed; inactive prims skipped)."""
    return [str(p.GetPath()) for p in stage.Traverse() if p.GetTypeName() == GRAPH_TYPE]


def resolve_graph_path(stage: Usd.Stage, graph_path: str | None = None) -> str:
    """``graph_path`` checked, or the single graph of the stage; InputError when none or several."""
    where = stage.GetRootLayer().identifier
    if graph_path:
        prim = stage.GetPrimAtPath(graph_path)
        if not prim or not prim.IsValid():
            raise InputError(f"{where}: no prim at {graph_path} (graphs on the stage: {find_graphs(stage) or 'none'})")
        if prim.GetTypeName() != GRAPH_TYPE:
            raise InputError(f"{where}: {graph_path} is a {prim.GetTypeName() or 'typeless prim'}, not a {GRAPH_TYPE}")
        return graph_path
    graphs = find_graphs(stage)
    if not graphs:
        raise InputError(f"{where}: no {GRAPH_TYPE} prim on the stage (add one, or pass --graph)")
    if len(graphs) > 1:
        raise InputError(f"{where}: several {GRAPH_TYPE} prims ({', '.join(graphs)}): choose one with --graph")
    return graphs[0]


def _python_value(attr: Usd.Attribute, value: Any) -> tuple[Any, Any]:
    """(value for the node, canonical value for the cache key) of an authored attribute value."""
    if isinstance(value, Sdf.AssetPath):
        authored = value.path
        resolved = value.resolvedPath
        if not resolved and authored:
            stack = attr.GetPropertyStack(Usd.TimeCode.Default())
            layer = stack[0].layer if stack else attr.GetStage().GetRootLayer()
            resolved = authored if os.path.isabs(authored) else (
                layer.ComputeAbsolutePath(authored) if not layer.anonymous else os.path.abspath(authored)
            )
        return resolved, authored
    type_name = attr.GetTypeName()
    if type_name.isArray:
        if type_name.scalarType in (Sdf.ValueTypeNames.Token, Sdf.ValueTypeNames.String):
            tup = tuple(str(v) for v in value)
            return tup, list(tup)
        arr = np.array(value)
        return arr, canonical(arr)
    if isinstance(value, Sdf.TimeCode):
        value = float(value.GetValue())
    return value, canonical(value)


def read_graph(stage: Usd.Stage, graph_path: str | None = None) -> nx.DiGraph:
    """The raw graph of ``graph_path`` (or the stage's only ``RetargetGraph``), not yet validated.

    Connections are recorded as authored (targets outside the graph or to missing properties are kept, so
    :func:`~usdretarget.graph.build.validate_graph` can report them as dangling with their prim path).
    """
    path = resolve_graph_path(stage, graph_path)
    graph = new_graph(path, stage.GetRootLayer().identifier)
    root = stage.GetPrimAtPath(path)
    for prim in Usd.PrimRange(root):
        if prim == root or prim.GetTypeName() != NODE_TYPE:
            continue
        prim_path = str(prim.GetPath())
        type_attr = prim.GetAttribute("node:type")
        type_name = type_attr.Get() if type_attr and type_attr.HasAuthoredValue() else None
        version_attr = prim.GetAttribute("node:version")
        version = int(version_attr.Get()) if version_attr and version_attr.HasAuthoredValue() else None
        literals: dict[str, tuple] = {}
        connections: dict[str, list[tuple[str, str]]] = {}
        rels: dict[str, list[str]] = {}
        for prop in prim.GetAuthoredPropertiesInNamespace(INPUTS[:-1]):
            name = prop.GetName()[len(INPUTS):]
            if isinstance(prop, Usd.Relationship):
                rels[name] = [str(t) for t in prop.GetTargets()]
                continue
            conns = prop.GetConnections()
            if len(conns) == 1 and conns[0].GetPrimPath() == root.GetPath() and conns[0].name.startswith(INPUTS):
                # a graph interface input (as on a UsdShade NodeGraph): the node takes the graph's value
                gattr = root.GetAttribute(conns[0].name)
                if gattr and gattr.HasAuthoredValue() and not gattr.GetConnections():
                    value, canon = _python_value(gattr, gattr.Get())
                    literals[name] = (value, canon, str(gattr.GetTypeName()))
                    continue
            if conns:
                connections[name] = [
                    (str(c.GetPrimPath()), c.name[len(OUTPUTS):] if c.name.startswith(OUTPUTS) else c.name)
                    for c in conns
                ]
                continue
            if prop.HasAuthoredValue():
                raw = prop.Get()
                if raw is None:
                    continue
                value, canon = _python_value(prop, raw)
                literals[name] = (value, canon, str(prop.GetTypeName()))
        add_raw_node(graph, prim_path, type_name, version=version, literals=literals, rels=rels,
                     connections=connections)
    return graph


def _usd_type(port_type: str):
    value_type = Sdf.ValueTypeNames.Find(port_type)
    if not value_type:
        raise ValueError(f"{port_type!r} is not a USD value type")
    return value_type


def author_graph(stage: Usd.Stage, path: str = "/Graph") -> Usd.Prim:
    """Define a ``RetargetGraph`` prim at ``path``."""
    return stage.DefinePrim(path, GRAPH_TYPE)


def author_node(
    stage: Usd.Stage,
    path: str,
    cls: type[Node],
    *,
    values: Mapping[str, Any] | None = None,
    connect: Mapping[str, str] | None = None,
    rels: Mapping[str, str | list[str]] | None = None,
    outputs: bool = True,
) -> Usd.Prim:
    """Define a ``RetargetNode`` of type ``cls`` at ``path``.

    ``values``: literal inputs; ``connect``: {input: "/Graph/Other.outputs:name" or "Other.name" (a sibling)};
    ``rels``: {input: prim path(s)}.  ``outputs=True`` declares every output as a ``token outputs:<name>``
    attribute so connection targets exist in the file.
    """
    prim = stage.DefinePrim(path, NODE_TYPE)
    prim.CreateAttribute("node:type", Sdf.ValueTypeNames.Token, custom=False, variability=Sdf.VariabilityUniform).Set(cls.type_name)
    prim.CreateAttribute("node:version", Sdf.ValueTypeNames.Int, custom=False, variability=Sdf.VariabilityUniform).Set(cls.version)
    for name, value in (values or {}).items():
        port = cls.input_port(name)
        if port is None or not is_literal(port.type):
            raise ValueError(f"{cls.type_name} has no literal input {name!r}")
        attr = prim.CreateAttribute(INPUTS + name, _usd_type(port.type))
        attr.Set(Sdf.AssetPath(value) if port.type == "asset" else value)
    for name, src in (connect or {}).items():
        port = cls.input_port(name)
        if port is None or port.type == REL:
            raise ValueError(f"{cls.type_name} has no connectable input {name!r}")
        if not src.startswith("/"):
            node, out = src.split(".", 1)
            src = f"{prim.GetPath().GetParentPath()}/{node}.{OUTPUTS}{out}"
        value_type = _usd_type(port.type) if is_literal(port.type) else Sdf.ValueTypeNames.Token
        prim.CreateAttribute(INPUTS + name, value_type).SetConnections([Sdf.Path(src)])
    for name, targets in (rels or {}).items():
        port = cls.input_port(name)
        if port is None or port.type != REL:
            raise ValueError(f"{cls.type_name} has no relationship input {name!r}")
        targets = [targets] if isinstance(targets, str) else list(targets)
        prim.CreateRelationship(INPUTS + name).SetTargets([Sdf.Path(t) for t in targets])
    if outputs:
        for port in cls.outputs:
            value_type = _usd_type(port.type) if is_literal(port.type) else Sdf.ValueTypeNames.Token
            prim.CreateAttribute(OUTPUTS + port.name, value_type)
    return prim
