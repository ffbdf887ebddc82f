"""Checks of every node's inputs after validation and after the scene readers ran, before anything computes.

Port-level checks come from the port declaration (:class:`~usdretarget.graph.ports.Port`): an ``asset`` input's
allowed ``suffixes`` and a ``generated_prim`` input's path (absolute, and not a prim the user's layers define).
Then each node's own :meth:`~usdretarget.graph.node.Node.check` runs. Every problem of every node is collected
and reported together (one InputError, nothing written).
"""

from __future__ import annotations

from pathlib import PurePath
from typing import Any

import networkx as nx

from usdretarget.errors import InputError


def port_problems(cls, path: str, values: dict[str, Any], stage: Any) -> list[str]:
    """Problems of ``values`` (resolved inputs of the node ``path`` of type ``cls``) against its port declarations."""
    problems = []
    for port in cls.inputs:
        value = values.get(port.name)
        where = f"{path}.inputs:{port.name}"
        if port.suffixes and value:
            suffix = PurePath(str(value)).suffix
            if suffix not in port.suffixes:
                problems.append(f"{where}: {value!r} must end in {', '.join(port.suffixes)} (got {suffix or 'no suffix'!r})")
        if port.generated_prim and value:
            problem = _generated_prim_problem(stage, str(value))
            if problem:
                problems.append(f"{where} = {value!r}: a generated prim cannot be authored there: {problem}")
    return problems


def _generated_prim_problem(stage: Any, prim_path: str) -> str | None:
    if stage is None:
        from usdretarget.usd.layer_stack import prim_path_problem

        return prim_path_problem(prim_path)
    from usdretarget.usd.shot import generated_prim_problem

    return generated_prim_problem(stage, prim_path)


def check_inputs(graph: nx.DiGraph, ctx: Any, inputs_of, order: list[str]) -> None:
    """Run the port checks and every node's ``check`` hook; one InputError listing every problem.

    ``inputs_of(path)``: the node's resolved inputs (defaults and literals; connected values where the upstream
    node already ran, i.e. scene readers; None otherwise)."""
    problems: list[str] = []
    for path in order:
        data = graph.nodes[path]
        values = inputs_of(path)
        problems.extend(port_problems(data["cls"], path, values, ctx.stage))
        try:
            data["node"].check(ctx, values)
        except InputError as exc:
            text = str(exc)
            problems.append(text if path in text else f"{path}: {text}")
    if problems:
        head = f"{len(problems)} input problem{'s' * (len(problems) > 1)} found before running (nothing written)"
        raise InputError(head + ":\n  " + "\n  ".join(problems))
