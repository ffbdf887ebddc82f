"""``usdretarget graph SHOT.usda [--graph PATH] [--png FILE]``: show a shot's retarget graph (validated), and
change it without hand-written USD:

    usdretarget graph set SHOT.usda Train.maxIter=100 SourceMap.mode=offline
    usdretarget graph unset SHOT.usda Train.maxIter
    usdretarget graph show SHOT.usda
    usdretarget graph new SHOT.usda --family generative

``set``/``unset``/``new`` write only the shot's override layer ``SHOT_overrides.usda`` (and, for ``new``, the graph
layer ``SHOT_graph.usda``), see :mod:`usdretarget.usd.overrides` and :mod:`usdretarget.usd.graph_settings`.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger("usdretarget.commands.graph")

ACTIONS = ("set", "unset", "show", "new")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "graph",
        help="list (or draw) a shot's retarget graph; set, unset, show its overrides; replace it (new)",
        usage="usdretarget graph [set|unset|show|new] SHOT.usda [Node.input[=VALUE] ...] [--family NAME] "
              "[--graph PATH] [--png FILE]",
        description=(
            "usdretarget graph SHOT: read and validate the RetargetGraph of SHOT and list its nodes in evaluation "
            "order with their types, versions, authored values, relationships and connections (--png draws it, "
            "needs matplotlib). "
            "graph set SHOT Node.input=VALUE...: write settings into the shot's override layer SHOT_overrides.usda "
            "(beside the shot, composed over it by run, batch, graph and check); Node is the node prim's name under "
            "the graph or its full prim path; VALUE is parsed by the input's type (int, double, bool, token, asset; "
            "arrays as comma lists). graph unset SHOT Node.input...: remove settings. graph show SHOT: what the "
            "override layer overrides, then the graph. graph new SHOT --family NAME: replace the graph by one of "
            "that family (generative, sgplvm, paper) reading the same scene prims, written to SHOT_graph.usda and "
            "selected by the override layer. Bad input exits 2 with nothing written."
        ),
    )
    p.add_argument("shot", metavar="SHOT.usda")
    p.add_argument("settings", nargs="*", help=argparse.SUPPRESS)  # after set/unset: SHOT and the settings
    p.add_argument("--graph", metavar="PATH", help="RetargetGraph prim path or a .usda file holding the graph")
    p.add_argument("--png", metavar="FILE", help="also draw the graph into FILE (PNG, needs matplotlib)")
    p.add_argument("--family", metavar="NAME", help="graph new: the family of the new graph "
                                                    "(generative, sgplvm or paper)")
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


#: Layout of ``--png`` in inches: distance between evaluation layers (across) and between nodes of a layer (down),
#: the margin around the nodes, and the widest picture (a landscape page); a wider graph is scaled down to it.
_DX, _DY, _PAD, _PAGE_WIDTH = 1.7, 1.0, 1.0, 16.0


def _layout(g) -> tuple[dict, float]:
    """({node: (x, y)} in inches of the unscaled picture, scale <= 1 that fits it on the page)."""
    import networkx as nx

    pos = {}
    layers = list(nx.topological_generations(g))
    for i, layer in enumerate(layers):
        for j, n in enumerate(sorted(layer)):
            g.nodes[n]["layer"] = i
            pos[n] = (_PAD + i * _DX, -(j - (len(layer) - 1) / 2) * _DY)
    width = 2 * _PAD + (len(layers) - 1) * _DX
    return pos, min(1.0, _PAGE_WIDTH / width)


def figure_size(g) -> tuple[float, float]:
    """(width, height) in inches of the ``--png`` picture of ``g``: one column per layer of the evaluation order,
    one row per node of the widest layer, scaled down to fit a landscape page (at most 16 in wide)."""
    import networkx as nx

    layers = list(nx.topological_generations(g))
    widest = max((len(layer) for layer in layers), default=1)
    width = 2 * _PAD + (max(len(layers), 1) - 1) * _DX
    scale = min(1.0, _PAGE_WIDTH / width)
    return round(max(width, 6.0) * scale, 2), round(max((widest + 1.6) * _DY, 3.5) * scale, 2)


def draw_png(g, path: str) -> None:
    """Draw the graph with matplotlib (layered left to right in evaluation order, sized by
    :func:`figure_size`); InputError (exit 2) when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        from usdretarget.errors import InputError

        raise InputError("--png needs matplotlib, which is not installed: pip install 'usdretarget[bench]'") from None
    import networkx as nx

    pos, scale = _layout(g)
    width, height = figure_size(g)
    fig = plt.figure(figsize=(width, height))
    ax = fig.add_axes((0, 0, 1, 0.92))
    xs = [x for x, _ in pos.values()]
    cx = (min(xs) + max(xs)) / 2
    ax.set_xlim(cx - width / scale / 2, cx + width / scale / 2)
    ax.set_ylim(-0.92 * height / scale / 2, 0.92 * height / scale / 2)
    node_size = (0.62 * _DY * 72 * scale) ** 2  # points^2: circles 0.62 of the row distance across
    font = 7 * scale
    labels = {n: f"{n.rsplit('/', 1)[-1]}\n{g.nodes[n]['cls'].type_name}" for n in g}
    nx.draw_networkx_nodes(g, pos, ax=ax, node_color="#cfe3f7", node_size=node_size)
    nx.draw_networkx_labels(g, pos, labels=labels, ax=ax, font_size=font)
    by_style: dict[str, list] = {}
    for u, v in g.edges:
        span = g.nodes[v]["layer"] - g.nodes[u]["layer"]
        # a layer-skipping edge bows out by about 0.7 of a row, clear of the nodes between and inside the page
        rad = 0.15 if span <= 1 else round(1.5 * _DY / (span * _DX), 3)
        by_style.setdefault(f"arc3,rad={rad}", []).append((u, v))
    for style, edges in by_style.items():
        nx.draw_networkx_edges(g, pos, edgelist=edges, ax=ax, arrowsize=12 * scale, edge_color="#555555",
                               node_size=node_size, connectionstyle=style)
        edge_labels = {(u, v): ", ".join(a if a == b else f"{a}->{b}" for a, b in g.edges[u, v]["ports"])
                       for u, v in edges}
        nx.draw_networkx_edge_labels(g, pos, edge_labels=edge_labels, font_size=6 * scale, ax=ax,
                                     connectionstyle=style)
    fig.suptitle(g.graph.get("path", ""), fontsize=10 * scale)
    ax.axis("off")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _show_graph(args) -> int:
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
        draw_png(g, args.png)
        log.info("wrote %s", args.png)
    return 0


def _show_overrides(shot: str) -> None:
    from usdretarget.usd.output import open_layer
    from usdretarget.usd.overrides import is_overrides_layer, list_overrides, overrides_layer_path

    path = overrides_layer_path(shot)
    if not path.is_file():
        print(f"{path.name}: no override layer (usdretarget graph set writes one)")
        return
    layer = open_layer(path, what="override layer", fresh=False)
    if not is_overrides_layer(layer):
        print(f"{path.name}: not an override layer written by usdretarget graph; not composed")
        return
    found = list_overrides(layer)
    print(f"{path.name}: {len(found)} override{'s' * (len(found) != 1)}")
    for o in found:
        print(f"    {o}")


def run(args) -> int:
    from usdretarget.errors import InputError

    action = None
    if args.shot in ACTIONS and not Path(args.shot).is_file():
        action = args.shot
        if not args.settings:
            raise InputError(f"graph {action}: SHOT.usda is required")
        args.shot, args.settings = args.settings[0], args.settings[1:]
    elif args.settings:
        raise InputError(f"graph: unexpected arguments {' '.join(args.settings)} (did you mean graph set SHOT ...?)")
    if args.family and action != "new":
        raise InputError("--family is an option of graph new")
    if action in (None, "show"):
        if action == "show":
            if args.settings:
                raise InputError(f"graph show: unexpected arguments {' '.join(args.settings)}")
            _show_overrides(args.shot)
        return _show_graph(args)
    from usdretarget.usd import graph_settings

    if action == "set":
        path, lines = graph_settings.set_inputs(args.shot, args.settings, graph=args.graph)
        for line in lines:
            print(f"set {line}")
        log.info("wrote %s", path)
    elif action == "unset":
        path, paths = graph_settings.unset_inputs(args.shot, args.settings, graph=args.graph)
        for p in paths:
            print(f"unset {p}")
        log.info("wrote %s", path)
    else:
        if args.settings:
            raise InputError(f"graph new: unexpected arguments {' '.join(args.settings)}")
        if not args.family:
            raise InputError("graph new: --family NAME is required (generative, sgplvm or paper)")
        done = graph_settings.new_graph(args.shot, args.family, graph=args.graph)
        print(f"new {done['family']} graph {done['graph']} in {done['file'].name}, selected by {done['overrides'].name}"
              + (f" (deactivated: {', '.join(done['deactivated'])})" if done["deactivated"] else ""))
    return 0
