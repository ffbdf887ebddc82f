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
        slowest = self.slowest()
        if slowest:
            lines.append("slowest     " + ", ".join(f"{p.rsplit('/', 1)[-1]} {t:.2f} s" for p, t in slowest))
        outputs = [_shown(p) for p in (self.root, self.generated) if p is not None] + [
            _shown(p) for p in self.info.get("files", [])]
        if outputs:
            lines.append("outputs     " + "\n            ".join(outputs))
        if self.info.get("written"):
            lines.append("written     " + "\n            ".join(self.info["written"]))
        return "\n".join(lines)


    def slowest(self, n: int = 3) -> list[tuple[str, float]]:
        """The ``n`` nodes that computed longest: [(prim path, seconds)], slowest first."""
        return sorted(self.result.seconds.items(), key=lambda kv: (-kv[1], kv[0]))[:n]

    def as_dict(self) -> dict:
        """The summary as plain JSON data (numbers as numbers, seconds per node in evaluation order)."""
        counts: dict[str, int] = {}
        for s in self.result.status.values():
            counts[s] = counts.get(s, 0) + 1
        nodes = [{"path": p, "status": st, "seconds": self.result.seconds.get(p, 0.0)}
                 for p, st in self.result.status.items()]
        info = {k: v for k, v in self.info.items() if k != "shot_dir"}
        return {"shot": str(self.shot), "graph": self.graph, "generated": str(self.generated) if self.generated else None,
                "root": str(self.root) if self.root else None, "seconds": self.seconds, "status": counts,
                "nodes": nodes, "info": info}


def _shown(path) -> str:
    """``path`` as the summary shows it: relative to the current folder when inside it, else absolute."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def open_shot(shot: str | os.PathLike, graph: str | None = None, *, labels=None):
    """``(stage, graph_prim_path)``: see :func:`usdretarget.usd.shot.open_shot` (every layer checked first; the
    labels layer and the shot's override layer composed)."""
    from usdretarget.usd.shot import open_shot as _open

    return _open(shot, graph, labels=labels)


def _provenance(g, graph_path: str, result: EvalResult) -> dict:
    return {
        "graph": graph_path,
        "nodeHashes": {p: k for p, k in sorted(result.keys.items())},
        "nodeTypes": {p: f"{g.nodes[p]['cls'].type_name}@{g.nodes[p]['cls'].version}" for p in sorted(g.nodes)},
    }


def _commit(out, ctx: EvalContext, provenance: dict) -> tuple[Path, Path]:
    """Write the model layers and the output layers together: models staged beside their destinations, output
    layers committed, then the models renamed into place (any failure before: nothing written)."""
    from usdretarget.usd.shot import check_generated_prims

    models = ctx.models
    try:
        check_generated_prims(ctx.stage, out.layer)
        if models is not None:
            models.stage()
        generated, root = out.commit(provenance)
        if models is not None:
            models.publish()
    except BaseException:
        if models is not None:
            models.discard()
        raise
    from usdretarget.usd.posing_layer import refresh_posing

    refresh_posing(out.shot_path, out.out_dir)  # poses merged into the new output's curves (one atomic save)
    return Path(generated), Path(root)


def run_shot(
    shot: str | os.PathLike,
    *,
    graph: str | None = None,
    out_dir: str | os.PathLike | None = None,
    registry: NodeRegistry | None = None,
    progress: bool = False,
    cache: dict | None = None,
    labels=None,
    wait: float = 0.0,
    force: bool = False,
    model_redirects: dict[str, str] | None = None,
) -> RunSummary:
    """Evaluate the shot's graph and write ``<shot>_retargeted.usda`` (+ the generated ``.usdc``).

    The run holds a lock on the output folder for the shot (:class:`usdretarget.lock.ShotLock`; ``wait``: seconds
    to wait for another run of it). Every layer of the shot is opened, the graph validated, files nodes write
    placed in the output folder (:mod:`usdretarget.graph.output_files`), relationship targets checked
    (:mod:`usdretarget.usd.graph_scene`) and every input checked before anything
    computes (InputError, nothing written); a failing node raises ExecutionError. Output layers and model layers
    are written only after the whole graph ran. ``cache``: an in-memory result cache to share between runs in
    one process. ``labels``: see :func:`open_shot`. ``force``: replace files at the names the run generates (the
    output pair, model layers) even when they are unreadable or not stamped as usdretarget's; never read-only
    files. ``model_redirects``: {model layer path a ``LoadModel`` names (absolute): the path to read instead}, e.g.
    where a batch with an output root wrote the model another of its shots trained.
    """
    from usdretarget.graph.output_files import place_output_files, redirect_loaded_models
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.lock import ShotLock
    from usdretarget.usd.graph_scene import check_scene
    from usdretarget.usd.model_io import check_model_layer_file
    from usdretarget.usd.output import OutputLayers

    start = time.perf_counter()
    shot = Path(shot)
    if not shot.is_file():
        raise InputError(f"{shot}: shot not found" if not shot.exists() else f"{shot}: not a shot file")
    folder = Path(out_dir) if out_dir is not None else shot.parent
    with ShotLock(folder, shot.stem, wait=wait, command=f"usdretarget run {shot.name}"):
        stage, graph_path = open_shot(shot, graph, labels=labels)
        g = validate_graph(read_graph(stage, graph_path), registry or default_registry())
        check_scene(stage, g)
        if model_redirects:
            redirect_loaded_models(g, model_redirects)
        for model_path in place_output_files(g, folder, shot.stem).values():
            check_model_layer_file(model_path, force=force)
        with OutputLayers(shot, out_dir, force=force) as out:
            ctx = EvalContext(stage=stage, output=out, out_dir=str(out.out_dir), progress=progress,
                              cache=cache if cache is not None else {}, commit_models=False)
            ctx.info["shot_dir"] = str(shot.resolve().parent)
            result = evaluate(g, ctx)
            generated, root = _commit(out, ctx, _provenance(g, graph_path, result))
    seconds = time.perf_counter() - start
    log.info("ran %s over %s in %.2f s", graph_path, shot, seconds)
    return RunSummary(shot=shot, graph=graph_path, generated=generated, root=root, seconds=seconds,
                      result=result, info=dict(ctx.info))
