"""Run a shot's retarget graph end to end: open, read, validate, evaluate, commit the output layers.

    from usdretarget.graph.runner import run_shot
    summary = run_shot("shot.usda")          # -> shot_retargeted.usda beside it
    print(summary.text())
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usdretarget.errors import InputError
from usdretarget.graph.build import validate_graph
from usdretarget.graph.evaluate import EvalContext, EvalResult, evaluate
from usdretarget.graph.registry import NodeRegistry, default_registry

log = logging.getLogger("usdretarget.graph")


@dataclass
class RunSummary:
    """What a run did: the shot, graph prim, output files, per-node status and the values nodes reported."""

    shot: Path
    graph: str
    generated: Path | None
    root: Path | None
    seconds: float
    result: EvalResult
    info: dict[str, Any] = field(default_factory=dict)

    def text(self) -> str:
        """A short human summary (frames, parameters, time, outputs)."""
        counts: dict[str, int] = {}
        for s in self.result.status.values():
            counts[s] = counts.get(s, 0) + 1
        lines = [f"shot        {self.shot}", f"graph       {self.graph}  ("
                 + ", ".join(f"{n} {s}" for s, n in sorted(counts.items())) + ")"]
        for key, label in (("frames", "frames"), ("markers", "markers"), ("parameters", "parameters"),
                           ("labels", "labels"), ("training", "training")):
            if key in self.info:
                lines.append(f"{label:<11} {self.info[key]}")
        lines.append(f"time        {self.seconds:.2f} s")
        outputs = [str(p) for p in (self.root, self.generated) if p is not None] + [
            str(p) for p in self.info.get("files", [])]
        if outputs:
            lines.append("outputs     " + "\n            ".join(outputs))
        if self.info.get("written"):
            lines.append("written     " + "\n            ".join(self.info["written"]))
        return "\n".join(lines)


def open_shot(shot: str | os.PathLike, graph: str | None = None, *, labels=None):
    """``(stage, graph_prim_path)`` for a shot and an optional ``graph`` (a prim path, or a .usd file that holds
    the graph; the file is added to the session layer so its relationships resolve against the shot).

    ``labels``: the shot's labels layer is composed in the session layer like ``usdretarget label`` does
    (None: ``SHOT_labels.usda`` beside the shot when it exists; a path: that layer; False: none).
    """
    from pxr import Sdf

    from usdretarget.graph.usd_graph import GRAPH_TYPE, resolve_graph_path
    from usdretarget.usd.labels import open_shot as open_with_labels
    from usdretarget.usd.output import open_layer

    stage = open_with_labels(Path(shot), labels=labels)
    if graph and (not graph.startswith("/") or Path(graph).suffix in (".usd", ".usda", ".usdc")
                  or Path(graph).is_file()):
        graph_file = Path(graph)
        layer = open_layer(graph_file, what="graph layer")
        stage.GetSessionLayer().subLayerPaths.append(str(graph_file.resolve()))
        found = []
        layer.Traverse(Sdf.Path.absoluteRootPath, lambda p: found.append(p) if (
            p.IsPrimPath() and layer.GetPrimAtPath(p) and layer.GetPrimAtPath(p).typeName == GRAPH_TYPE) else None)
        if not found:
            raise InputError(f"{graph_file}: defines no {GRAPH_TYPE} prim")
        if len(found) > 1:
            raise InputError(f"{graph_file}: defines several {GRAPH_TYPE} prims ({', '.join(map(str, found))}): "
                             "pass the prim path with --graph")
        return stage, str(sorted(found)[0])
    return stage, resolve_graph_path(stage, graph)


def run_shot(
    shot: str | os.PathLike,
    *,
    graph: str | None = None,
    out_dir: str | os.PathLike | None = None,
    registry: NodeRegistry | None = None,
    progress: bool = False,
    cache: dict | None = None,
    labels=None,
) -> RunSummary:
    """Evaluate the shot's graph and write ``<shot>_retargeted.usda`` (+ the generated ``.usdc``).

    Validation happens before anything runs (InputError, nothing written); a failing node raises
    ExecutionError (nothing written: the output layers are committed only after the whole graph ran).
    ``cache``: an in-memory result cache to share between runs in one process. ``labels``: see :func:`open_shot`.
    """
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.output import OutputLayers

    start = time.perf_counter()
    shot = Path(shot)
    stage, graph_path = open_shot(shot, graph, labels=labels)
    g = validate_graph(read_graph(stage, graph_path), registry or default_registry())
    with OutputLayers(shot, out_dir) as out:
        ctx = EvalContext(stage=stage, output=out, out_dir=str(out.out_dir), progress=progress,
                          cache=cache if cache is not None else {})
        ctx.info["shot_dir"] = str(shot.resolve().parent)
        result = evaluate(g, ctx)
        provenance = {
            "graph": graph_path,
            "nodeHashes": {p: k for p, k in sorted(result.keys.items())},
            "nodeTypes": {p: f"{g.nodes[p]['cls'].type_name}@{g.nodes[p]['cls'].version}" for p in sorted(g.nodes)},
        }
        generated, root = out.commit(provenance)
    seconds = time.perf_counter() - start
    log.info("ran %s over %s in %.2f s", graph_path, shot, seconds)
    return RunSummary(shot=shot, graph=graph_path, generated=Path(generated), root=Path(root), seconds=seconds,
                      result=result, info=dict(ctx.info))
