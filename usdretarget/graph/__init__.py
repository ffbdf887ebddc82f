"""The node-graph engine: node base class, registry, graph reading/validation and evaluation.

Plain functions over a networkx DiGraph keyed by node prim path::

    from usdretarget.graph import default_registry, read_graph, validate_graph, evaluate, EvalContext
    g = validate_graph(read_graph(stage), default_registry())
    result = evaluate(g, EvalContext(stage=stage, output=out))
"""

from usdretarget.graph.build import GraphError, add_raw_node, graph_from_spec, new_graph, validate_graph
from usdretarget.graph.evaluate import EvalContext, EvalResult, evaluate
from usdretarget.graph.hashing import canonical, digest, sha256_json
from usdretarget.graph.node import Node
from usdretarget.graph.ports import REL, Port
from usdretarget.graph.registry import ENTRY_POINT_GROUP, NodeRegistry, default_registry, discover

__all__ = [
    "ENTRY_POINT_GROUP", "REL", "EvalContext", "EvalResult", "GraphError", "Node", "NodeRegistry", "Port",
    "add_raw_node", "canonical", "default_registry", "digest", "discover", "evaluate", "graph_from_spec",
    "new_graph", "sha256_json", "validate_graph",
]
