"""Graph data as a networkx DiGraph, and its validation against the node registry (pxr-free).

A *raw* graph has one networkx node per graph node (keyed by its prim path) with attributes

- ``type_name`` (str or None), ``authored_version`` (int or None),
- ``literals``: {input name: (value, canonical value, usd type name)},
- ``rels``: {input name: [target prim paths]},
- ``connections``: {input name: [(source prim path, source output name)]},

as made by :func:`usdretarget.graph.usd_graph.read_graph` or :func:`graph_from_spec`.  :func:`validate_graph`
checks it and adds ``cls``/``node`` attributes and the edges; every problem is reported with the prim path at fault.
"""

from __future__ import annotations

from typing import Any, Mapping

import networkx as nx

from usdretarget.errors import InputError
from usdretarget.graph.hashing import canonical
from usdretarget.graph.ports import REL, accepts_usd_type, connectable, is_literal
from usdretarget.graph.registry import NodeRegistry


class GraphError(InputError):
    """A graph failed validation; ``problems`` lists one message per fault, each naming its prim path."""

    def __init__(self, problems: list[str], where: str = "") -> None:
        self.problems = list(problems)
        head = f"invalid retarget graph {where}".rstrip() + f" ({len(problems)} problem{'s' * (len(problems) > 1)})"
        super().__init__(head + ":\n  " + "\n  ".join(problems))


def new_graph(path: str = "/Graph", source: str = "") -> nx.DiGraph:
    """An empty raw graph; ``graph.graph`` holds ``path`` (the RetargetGraph prim) and ``source`` (file)."""
    return nx.DiGraph(path=path, source=source)


def add_raw_node(
    graph: nx.DiGraph,
    prim_path: str,
    type_name: str | None,
    *,
    version: int | None = None,
    literals: Mapping[str, Any] | None = None,
    rels: Mapping[str, list[str]] | None = None,
    connections: Mapping[str, list[tuple[str, str]]] | None = None,
) -> None:
    """Add one raw node; ``literals`` values are ``(value, canonical, usd_type)`` or a bare value (type guessed)."""
    lits = {}
    for name, v in (literals or {}).items():
        if isinstance(v, tuple) and len(v) == 3 and isinstance(v[2], str):
            lits[name] = v
        else:
            lits[name] = (v, canonical(v), _guess_usd_type(v))
    graph.add_node(
        prim_path,
        type_name=type_name,
        authored_version=version,
        literals=lits,
        rels={k: list(v) for k, v in (rels or {}).items()},
        connections={k: [tuple(c) for c in v] for k, v in (connections or {}).items()},
    )


def _guess_usd_type(v: Any) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, (list, tuple)):
        if all(isinstance(x, str) for x in v):
            return "token[]"
        if all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            return "int[]"
        return "double[]"
    return type(v).__name__


def graph_from_spec(spec: Mapping[str, Mapping[str, Any]], path: str = "/Graph") -> nx.DiGraph:
    """A raw graph from plain Python (tests, scripting)::

        {"Train": {"type": "TrainSGPLVM", "version": 1, "inputs": {"maxIter": 50},
                   "rels": {...}, "connect": {"prior": "LLE.prior"}}}

    Node names become prim paths ``<path>/<name>``; ``connect`` values are ``"Node.output"``.
    """
    g = new_graph(path)
    for name, entry in spec.items():
        conns = {}
        for port, src in (entry.get("connect") or {}).items():
            sources = [src] if isinstance(src, str) else list(src)
            conns[port] = [(f"{path}/{s.split('.')[0]}", s.split(".", 1)[1]) for s in sources]
        add_raw_node(
            g, f"{path}/{name}", entry.get("type"), version=entry.get("version"),
            literals=entry.get("inputs"), rels=entry.get("rels"), connections=conns,
        )
    return g


def validate_graph(graph: nx.DiGraph, registry: NodeRegistry) -> nx.DiGraph:
    """Check a raw graph against ``registry``; add edges and ``cls``/``node`` attributes; return it.

    Refused (one :class:`GraphError`, an InputError, listing every fault with its prim path): unknown or missing
    node types, a ``node:version`` newer than the installed node (an older one is fine), unknown inputs, literal
    values of the wrong type or on connection-only ports, relationships on non-``rel`` ports, dangling connections
    (no such node or output), type-mismatched connections, several connections into one input, missing required
    inputs, and cycles.
    """
    problems: list[str] = []
    graph.remove_edges_from(list(graph.edges))
    for path, data in graph.nodes(data=True):
        problems.extend(_bind_type(path, data, registry))
    for path, data in graph.nodes(data=True):
        cls = data.get("cls")
        if cls is None:
            continue  # reported as an unknown type
        problems.extend(_literal_problems(path, cls, data["literals"]))
        problems.extend(_rel_problems(path, cls, data["rels"]))
        problems.extend(_connect(graph, path, cls, data["connections"]))
        problems.extend(_missing_required(path, cls, data))
    if not problems:
        problems.extend(_cycle_problems(graph))
    if problems:
        raise GraphError(problems, where=f"{graph.graph.get('path', '')} {graph.graph.get('source', '')}".strip())
    return graph


def graph_problems(graph: nx.DiGraph, registry: NodeRegistry) -> list[str]:
    """Every problem :func:`validate_graph` finds in ``graph`` (empty when it is valid), without raising; for
    ``usdretarget check``, which reports them among its other issues."""
    try:
        validate_graph(graph, registry)
    except GraphError as exc:
        return list(exc.problems)
    return []


def _bind_type(path: str, data: dict, registry: NodeRegistry) -> list[str]:
    """Set ``cls``/``node`` of a raw node from its ``node:type``; problems of the type and version."""
    type_name = data.get("type_name")
    if not type_name:
        return [f"{path}: no node:type authored"]
    cls = registry.get(type_name)
    if cls is None:
        return [f"{path}: unknown node type {type_name!r} (installed: {', '.join(registry) or 'none'}; "
                "is its plugin installed?)"]
    problems = []
    version = data.get("authored_version")
    if version is not None and int(version) > cls.version:
        problems.append(
            f"{path}: node:version {version} of {type_name} is newer than the installed version "
            f"{cls.version} ({registry.sources.get(type_name, cls.__module__)}); upgrade the plugin"
        )
    data["cls"] = cls
    data["node"] = cls(path)
    return problems


def _literal_problems(path: str, cls, literals: dict) -> list[str]:
    problems = []
    for name, (value, _canon, usd_type) in literals.items():
        port = cls.input_port(name)
        if port is None:
            problems.append(f"{path}.inputs:{name}: {cls.type_name} has no input {name!r} "
                            f"(inputs: {', '.join(p.name for p in cls.inputs)})")
        elif port.type == REL:
            problems.append(f"{path}.inputs:{name}: must be a relationship to scene prims, not a {usd_type} value")
        elif not is_literal(port.type):
            problems.append(f"{path}.inputs:{name}: a {port.type} input can only be connected, not authored "
                            f"as a {usd_type} value")
        elif not accepts_usd_type(port.type, usd_type):
            problems.append(f"{path}.inputs:{name}: type mismatch: authored {usd_type}, the port takes {port.type}")
        elif port.choices and value not in port.choices:
            problems.append(f"{path}.inputs:{name}: {value!r} is not one of {', '.join(map(repr, port.choices))}")
    return problems


def _rel_problems(path: str, cls, rels: dict) -> list[str]:
    problems = []
    for name in rels:
        port = cls.input_port(name)
        if port is None:
            problems.append(f"{path}.inputs:{name}: {cls.type_name} has no input {name!r}")
        elif port.type != REL:
            problems.append(f"{path}.inputs:{name}: a {port.type} input must be an attribute, not a relationship")
    return problems


def _connect(graph: nx.DiGraph, path: str, cls, connections: dict) -> list[str]:
    """Add the edges of a node's connections; problems of each connection that cannot be made."""
    problems = []
    for name, sources in connections.items():
        port = cls.input_port(name)
        where = f"{path}.inputs:{name}"
        if port is None:
            problems.append(f"{where}: {cls.type_name} has no input {name!r}")
            continue
        if port.type == REL:
            problems.append(f"{where}: scene data is referenced by a relationship, not a connection")
            continue
        if len(sources) > 1:
            problems.append(f"{where}: {len(sources)} connections into one input "
                            f"({', '.join(f'{s}.outputs:{o}' for s, o in sources)})")
            continue
        problem = _connection_problem(graph, where, port, *sources[0])
        if problem is not None:
            if problem:
                problems.append(problem)
            continue
        src, out = sources[0]
        if graph.has_edge(src, path):
            graph.edges[src, path]["ports"].append((out, name))
        else:
            graph.add_edge(src, path, ports=[(out, name)])
    return problems


def _connection_problem(graph: nx.DiGraph, where: str, port, src: str, out: str) -> str | None:
    """None when ``src.outputs:out`` may feed ``port``; "" when the source is already reported; else the problem."""
    if src not in graph:
        return f"{where}: dangling connection to {src}.outputs:{out} (no node of this graph)"
    src_cls = graph.nodes[src].get("cls")
    if src_cls is None:
        return ""  # already reported as unknown type
    out_port = src_cls.output_port(out)
    if out_port is None:
        return (f"{where}: dangling connection: {src} ({src_cls.type_name}) has no output {out!r} "
                f"(outputs: {', '.join(p.name for p in src_cls.outputs)})")
    if not connectable(out_port.type, port.type):
        return f"{where}: type mismatch: {src}.outputs:{out} is {out_port.type}, the input takes {port.type}"
    return None


def _missing_required(path: str, cls, data: dict) -> list[str]:
    problems = []
    for port in cls.inputs:
        if port.required and port.default is None and not (
            port.name in data["literals"] or data["rels"].get(port.name) or port.name in data["connections"]
        ):
            kind = "relationship" if port.type == REL else (
                "connection" if not is_literal(port.type) else "value or connection")
            problems.append(f"{path}.inputs:{port.name}: required {port.type} input missing (author a {kind})")
    return problems


def _cycle_problems(graph: nx.DiGraph) -> list[str]:
    try:
        cycle = nx.find_cycle(graph)
    except nx.NetworkXNoCycle:
        return []
    loop = " -> ".join([u for u, _v in cycle] + [cycle[0][0]])
    return [f"{cycle[0][0]}: cycle in the graph: {loop}"]
