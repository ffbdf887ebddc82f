"""``usdretarget graph SHOT.usda [--graph PATH] [--png FILE]``: show a shot's retarget graph (validated)."""

from __future__ import annotations

import logging

log = logging.getLogger("usdretarget.commands.graph")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "graph",
        help="list (or draw) a shot's retarget graph after validating it",
        description=(
            "Read and validate the RetargetGraph of SHOT and list its nodes in evaluation order with their "
            "types, versions, authored values, relationships and connections. --png draws it (needs matplotlib)."
        ),
    )
    p.add_argument("shot", metavar="SHOT.usda")
    p.add_argument("--graph", metavar="PATH", help="RetargetGraph prim path or a .usda file holding the graph")
    p.add_argument("--png", metavar="FILE", help="also draw the graph into FILE (PNG, needs matplotlib)")
    p.set_defaults(func=run)


def listing(g) -> str:
    """Text listing of a validated graph, nodes in topological order."""
    import networkx as nx

    lines = [f"{g.graph.get('path', '')}  ({g.number_of_nodes()} nodes, {g.number_of_edges()} edges)"]
    for path in nx.topological_sort(g):
        data = g.nodes[path]
        cls = data["cls"]
        lines.append(f"{path}  {cls.type_name} v{cls.version}")
        for port in cls.inputs:
            if port.name in data["connections"]:
                (src, out), = data["connections"][port.name]
                lines.append(f"    {port.name} <- {src}.outputs:{out}")
            elif port.name in data["rels"]:
                lines.append(f"    {port.name} -> {', '.join(data['rels'][port.name]) or '(no targets)'}")
            elif port.name in data["literals"]:
                lines.append(f"    {port.name} = {data['literals'][port.name][1]!r}")
            elif port.default is not None:
                lines.append(f"    {port.name} = {port.default!r}  (default)")
    return "\n".join(lines)


def draw_png(g, path: str) -> None:
    """Draw the graph with matplotlib (layered left to right in evaluation order)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        from usdretarget.errors import ExecutionError

        raise ExecutionError("--png needs matplotlib, which is not installed: pip install 'usdretarget[bench]'") from None
    import networkx as nx

    for layer, nodes in enumerate(nx.topological_generations(g)):
        for n in nodes:
            g.nodes[n]["layer"] = layer
    pos = nx.multipartite_layout(g, subset_key="layer")
    labels = {n: f"{n.rsplit('/', 1)[-1]}\n{g.nodes[n]['cls'].type_name}" for n in g}
    fig, ax = plt.subplots(figsize=(max(6, 2.2 * (1 + max(g.nodes[n]['layer'] for n in g))), 4.5))
    style = "arc3,rad=0.18"  # curved edges keep layer-skipping connections visible
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color="#cfe3f7", node_size=2600)
    nx.draw_networkx_labels(g, pos, labels=labels, ax=ax, font_size=7)
    nx.draw_networkx_edges(g, pos, ax=ax, arrowsize=14, edge_color="#555555", node_size=2600,
                           connectionstyle=style)
    edge_labels = {(u, v): ", ".join(a if a == b else f"{a}->{b}" for a, b in d["ports"])
                   for u, v, d in g.edges(data=True)}
    nx.draw_networkx_edge_labels(g, pos, edge_labels=edge_labels, font_size=6, ax=ax, connectionstyle=style)
    ax.set_title(g.graph.get("path", ""))
    ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run(args) -> int:
    from usdretarget.errors import ExecutionError
    from usdretarget.graph import default_registry, validate_graph
    from usdretarget.graph.runner import open_shot
    from usdretarget.graph.usd_graph import read_graph

    stage, graph_path = open_shot(args.shot, args.graph)
    g = validate_graph(read_graph(stage, graph_path), default_registry())
    print(listing(g))
    if args.png:
        if g.number_of_nodes() == 0:
            log.warning("the graph has no nodes; nothing drawn")
            return 0
        try:
            draw_png(g, args.png)
        except ExecutionError as exc:
            log.error("%s", exc)
            return 1
        log.info("wrote %s", args.png)
    return 0
