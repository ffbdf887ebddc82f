"""``run --dry-run``: everything a run checks, then what it would do, writing nothing (no lock either).

    from usdretarget.graph.plan import plan_shot
    plan = plan_shot("shot.usda")       # InputError on any problem, as a run would raise before computing
    print(plan.text())

Checked, in order: every layer of the shot (and its labels, override and graph layers) opens; the graph
validates; every relationship input targets a prim of the right kind (:mod:`usdretarget.usd.graph_scene`); the
files the run writes may be written (output pair, model layers); the scene readers run (reading only) and every
node's input checks pass (labels included). Then each wanted node is classified the way the evaluation would:
``read`` (a scene reader, already run), ``reuse`` (a stored result answers, e.g. a model layer trained on the same
inputs), ``compute``, or ``skip`` (not needed: only a reused node needed it).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usdretarget.errors import InputError


@dataclass(frozen=True)
class PlanStep:
    """One node of the plan: prim path, node type, ``status`` (read / reuse / compute / skip) and a note."""

    path: str
    type_name: str
    status: str
    note: str = ""


@dataclass
class RunPlan:
    """What a run of ``shot`` would do: ``steps`` in evaluation order and the files it would ``write``."""

    shot: Path
    graph: str
    steps: list[PlanStep]
    writes: list[Path]
    seconds: float
    info: dict[str, Any] = field(default_factory=dict)

    def text(self) -> str:
        from usdretarget.graph.runner import _shown

        width = max((len(s.path) for s in self.steps), default=0)
        lines = [f"shot        {self.shot}", f"graph       {self.graph}  (dry run: checked, nothing written)"]
        for key in ("frames", "markers", "source", "parameters", "labels"):
            if key in self.info:
                lines.append(f"{key:<11} {self.info[key]}")
        lines.append("plan")
        for s in self.steps:
            lines.append(f"  {s.path:<{width}}  {s.type_name:<24} {s.status}" + (f"  ({s.note})" if s.note else ""))
        lines.append("would write " + "\n            ".join(_shown(p) for p in self.writes))
        return "\n".join(lines)

    def as_dict(self) -> dict:
        return {
            "shot": str(self.shot), "graph": self.graph, "dryRun": True, "seconds": self.seconds,
            "nodes": [{"path": s.path, "type": s.type_name, "status": s.status, "note": s.note} for s in self.steps],
            "wouldWrite": [str(p) for p in self.writes],
            "info": {k: v for k, v in self.info.items() if k not in ("shot_dir",)},
        }


def _classify(ev, graph, output_files: dict[str, Path]) -> dict[str, tuple[str, str]]:
    """{node path: (status, note)} for the nodes the evaluation would need (see the module docstring)."""
    from usdretarget.usd.model_io import is_model_layer
    from usdretarget.usd.safe_files import layer_file_state

    plan: dict[str, tuple[str, str]] = {}

    def files_of(path: str) -> list[Path]:
        return [p for k, p in output_files.items() if k.rsplit(".inputs:", 1)[0] == path]

    def visit(path: str) -> None:
        if path in plan:
            return
        data = graph.nodes[path]
        key = ev.keys[path]
        if key in ev.ctx.cache:
            plan[path] = ("reuse", "in-memory cache")
            return
        files = files_of(path)
        foreign = [f for f in files if f.is_file() and not (
            (state := layer_file_state(f)).layer is not None and is_model_layer(state.layer))]
        out = None if foreign else data["node"].lookup(ev.ctx, key, **ev.inputs_of(path, None))
        if out is not None:
            plan[path] = ("reuse", "stored result with the same inputs"
                          + (f": {', '.join(f.name for f in files)}" if files else ""))
            return
        note = ", ".join(f"writes {f.name}" + (" (replaced)" if f.exists() else "") for f in files)
        plan[path] = ("compute", note)
        for (src, _out), in data["connections"].values():
            visit(src)

    for path in ev.order:  # what ran already, for the scene readers (they and what feeds them)
        if path in ev.results:
            plan[path] = ("read", "scene reader") if graph.nodes[path]["cls"].reads_scene else (
                ("compute", "feeds a scene reader") if ev.status[path] == "computed" else ("reuse", ev.status[path]))
    wanted = [p for p in ev.order if graph.out_degree(p) == 0 or graph.nodes[p]["cls"].writes_output]
    for path in wanted:
        visit(path)
    return plan


def plan_shot(
    shot: str | os.PathLike,
    *,
    graph: str | None = None,
    out_dir: str | os.PathLike | None = None,
    registry=None,
    labels=None,
    force: bool = False,
    model_redirects: dict[str, str] | None = None,
) -> RunPlan:
    """Check ``shot`` as :func:`usdretarget.graph.runner.run_shot` would and return its plan (nothing written).
    Arguments as ``run_shot``'s; any problem raises InputError (one per stage, listing every fault)."""
    from usdretarget.graph.build import validate_graph
    from usdretarget.graph.evaluate import EvalContext, _Evaluation
    from usdretarget.graph.output_files import place_output_files, redirect_loaded_models
    from usdretarget.graph.registry import default_registry
    from usdretarget.graph.runner import open_shot
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.graph_scene import check_scene
    from usdretarget.usd.model_io import check_model_layer_file
    from usdretarget.usd.output import OutputLayers

    start = time.perf_counter()
    shot = Path(shot)
    if not shot.is_file():
        raise InputError(f"{shot}: shot not found" if not shot.exists() else f"{shot}: not a shot file")
    folder = Path(out_dir) if out_dir is not None else shot.parent
    stage, graph_path = open_shot(shot, graph, labels=labels)
    g = validate_graph(read_graph(stage, graph_path), registry or default_registry())
    check_scene(stage, g)
    if model_redirects:
        redirect_loaded_models(g, model_redirects)
    output_files = place_output_files(g, folder, shot.stem)
    for model_path in output_files.values():
        check_model_layer_file(model_path, force=force)
    out = OutputLayers(shot, out_dir, force=force)  # checks the output pair's destinations; writes nothing
    out.discard()
    ctx = EvalContext(stage=stage, output=None, out_dir=str(folder), progress=False, cache={}, commit_models=False)
    ctx.info["shot_dir"] = str(shot.resolve().parent)
    ev = _Evaluation(g, ctx)
    ev.compute_keys()
    ev.check()
    plan = _classify(ev, g, output_files)
    steps = [PlanStep(p, g.nodes[p]["cls"].type_name, *plan.get(p, ("skip", "not needed"))) for p in ev.order]
    writes = [out.root_path, out.generated_path] + sorted(
        {f for p, f in output_files.items() if plan.get(p.rsplit(".inputs:", 1)[0], ("",))[0] == "compute"})
    return RunPlan(shot=shot, graph=graph_path, steps=steps, writes=writes, seconds=time.perf_counter() - start,
                   info=dict(ctx.info))
