"""Which shots of a batch wait for which: a shot whose graph loads (``LoadModel``) a model layer another shot of
the batch trains runs after that shot (train once, map many).

:func:`read_plan` runs in a worker (it opens the shot); :func:`dependencies` matches the plans in the caller.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import networkx as nx

LOAD_MODEL = "LoadModel"


@dataclass
class ShotPlan:
    """What one shot's validated graph writes and reads: ``produces`` (absolute paths of the files its
    ``output_file`` ports write, model layers), ``homes`` (where each would be written beside the shot, as a run
    without an output root writes it, -> where it is produced), ``loads`` ({LoadModel ``<node>.inputs:modelPath``: absolute path}),
    ``fit_nodes`` (node paths counted as fitting: nodes that write or load a model, and everything upstream of
    them). ``error``/``exit_code`` when the shot could not be read or its graph is invalid."""

    produces: list[str] = field(default_factory=list)
    homes: dict[str, str] = field(default_factory=dict)  # {path beside the shot: path produced in the output folder}
    loads: dict[str, str] = field(default_factory=dict)
    fit_nodes: list[str] = field(default_factory=list)
    error: str | None = None
    exit_code: int = 0


def read_plan(shot: str, out_dir: str | None, graph: str | None) -> ShotPlan:
    """The :class:`ShotPlan` of ``shot`` written into ``out_dir`` (None: beside it). Errors are returned, not
    raised (``exit_code`` 2 for bad input, 1 otherwise)."""
    from usdretarget.errors import InputError
    from usdretarget.graph.build import validate_graph
    from usdretarget.graph.output_files import place_output_files
    from usdretarget.graph.registry import default_registry
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.shot import open_shot

    try:
        stage, graph_path = open_shot(shot, graph)
        g = validate_graph(read_graph(stage, graph_path), default_registry())
        folder = Path(out_dir) if out_dir is not None else Path(shot).parent
        produces = [str(p) for p in place_output_files(g, folder, Path(shot).stem).values()]
        home_folder = Path(shot).parent.resolve()
        homes = {str(home_folder / Path(p).relative_to(folder.resolve())): p for p in produces}
        loads, roots = {}, set()
        for path, data in g.nodes(data=True):
            cls = data["cls"]
            if any(port.output_file for port in cls.inputs):
                roots.add(path)
            if cls.type_name == LOAD_MODEL:
                roots.add(path)
                if "modelPath" in data["literals"]:
                    loads[f"{path}.inputs:modelPath"] = str(Path(data["literals"]["modelPath"][0]).resolve())
        fit = set(roots)
        for path in roots:
            fit |= nx.ancestors(g, path)
        return ShotPlan(produces=produces, homes=homes, loads=loads, fit_nodes=sorted(fit))
    except InputError as exc:
        return ShotPlan(error=str(exc), exit_code=2)
    except Exception as exc:  # noqa: BLE001 - reported as this shot's failure, the batch goes on
        return ShotPlan(error=f"{type(exc).__name__}: {exc}", exit_code=1)


@dataclass
class Dependencies:
    """``after[i]``: indices of the shots shot i waits for; ``refused[i]``: (exit code, message) of shots that
    cannot run (a cycle, or a model layer nobody produces and no file holds); ``redirects[i]``: {model layer path
    shot i's LoadModel names: where the batch's producing shot actually writes it} (with an output root, the
    producer writes under it, not beside its shot)."""

    after: dict[int, set[int]]
    refused: dict[int, tuple[int, str]]
    redirects: dict[int, dict[str, str]] = field(default_factory=dict)


def dependencies(names: list[str], plans: list[ShotPlan]) -> Dependencies:
    """Match every LoadModel path of each plan to the model layers the other plans produce."""
    producer: dict[str, int] = {}
    moved: dict[str, str] = {}  # home path -> produced path, for files an output root moves
    for i, plan in enumerate(plans):
        for path in plan.produces:
            producer.setdefault(path, i)
        for home, path in plan.homes.items():
            if home != path and home not in producer:
                producer[home] = i
                moved[home] = path
    redirects: dict[int, dict[str, str]] = {}
    by_name: dict[str, list[str]] = {}
    for path in producer:
        by_name.setdefault(os.path.basename(path), []).append(path)
    after: dict[int, set[int]] = {i: set() for i in range(len(plans))}
    refused: dict[int, tuple[int, str]] = {}
    unread = [names[i] for i, plan in enumerate(plans) if plan.error is not None]
    for i, plan in enumerate(plans):
        if plan.error is not None:
            continue
        for where, path in sorted(plan.loads.items()):
            j = producer.get(path)
            if j is not None:
                if j != i:
                    after[i].add(j)
                if path in moved:
                    redirects.setdefault(i, {})[path] = moved[path]
                continue
            if not Path(path).is_file():
                hint = ""
                near = [p for p in by_name.get(os.path.basename(path), [])]
                if near:
                    hint = f"; a shot of the batch writes a model of that name at {near[0]}"
                elif unread:
                    hint = f" (what {', '.join(unread)} would train is unknown: they could not be read)"
                refused[i] = (2, f"{where}: model layer {path} not found, and no shot of the batch trains it{hint}")
                break
    graph = nx.DiGraph()
    graph.add_nodes_from(after)
    graph.add_edges_from((j, i) for i, deps in after.items() for j in deps)
    for cycle in nx.simple_cycles(graph):
        text = " -> ".join(names[k] for k in cycle + cycle[:1])
        for k in cycle:
            refused.setdefault(k, (2, f"model dependency cycle: {text} (each shot trains a model the next one loads)"))
    return Dependencies(after=after, refused=refused, redirects=redirects)
