"""Evaluation of a validated graph: topological order, cache keys, in-memory and persistent caches.

Key of a node = sha256 of its type, installed version, canonical literal and relationship inputs and the keys
of the upstream outputs it is connected to; ``reads_scene`` nodes always run and add a digest of what they read.
A node whose key is in the cache (or whose :meth:`~usdretarget.graph.node.Node.lookup` answers, e.g. a model layer
with the same stored input hash) is not computed, nor is anything upstream that only it needed.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from usdretarget.errors import ExecutionError, InputError
from usdretarget.graph.hashing import digest, sha256_json
from usdretarget.progress import Progress

log = logging.getLogger("usdretarget.graph")


@dataclass
class EvalContext:
    """What nodes may use while running.

    ``stage``: the composed shot stage (read only); ``output``: the run's output writer (an
    :class:`usdretarget.usd.output.OutputLayers` or None for dry runs); ``out_dir``: folder for files a node
    writes (model layers default there); ``progress``: show progress bars; ``info``: summary values nodes report
    (frames, parameters, outputs ...); ``cache``: the in-memory result cache, share it between runs.
    """

    stage: Any = None
    output: Any = None
    out_dir: str | None = None
    progress: bool = False
    cache: dict[str, dict[str, Any]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    def bar(self, total: int | None, desc: str) -> Progress:
        """A progress bar (a no-op unless ``progress``)."""
        return Progress(total, desc, enabled=None if self.progress else False)

    def report(self, key: str, value: Any) -> None:
        """Record a summary value (lists under the same key are extended)."""
        if isinstance(value, list):
            self.info.setdefault(key, []).extend(value)
        else:
            self.info[key] = value


@dataclass
class EvalResult:
    """``outputs``: {prim path: {output: value}} of every node evaluated; ``keys``: cache keys;
    ``status``: {prim path: "computed" | "cached" | "loaded" | "skipped"}; ``seconds``: compute time per node."""

    outputs: dict[str, dict[str, Any]]
    keys: dict[str, str]
    status: dict[str, str]
    seconds: dict[str, float]

    def value(self, node_path: str, output: str) -> Any:
        return self.outputs[node_path][output]


def _base_key(graph: nx.DiGraph, path: str, keys: dict[str, str]) -> dict[str, Any]:
    data = graph.nodes[path]
    cls = data["cls"]
    upstream = {
        name: [keys[src], out] for name, [(src, out)] in sorted(data["connections"].items())
    }
    return {
        "type": cls.type_name,
        "version": cls.version,
        "inputs": {k: v[1] for k, v in sorted(data["literals"].items())},
        "rels": {k: list(v) for k, v in sorted(data["rels"].items())},
        "upstream": upstream,
    }


def _defaults(cls) -> dict[str, Any]:
    """Every input's default (None for optional inputs without one, e.g. an unconnected optional port)."""
    return {p.name: p.default for p in cls.inputs}


def evaluate(graph: nx.DiGraph, ctx: EvalContext, *, targets: list[str] | None = None) -> EvalResult:
    """Evaluate a validated graph (see :func:`~usdretarget.graph.build.validate_graph`).

    ``targets``: node paths whose results are wanted (default: every sink and every ``writes_output`` node).
    Node exceptions other than InputError are wrapped in ExecutionError naming the node prim.
    """
    order = list(nx.topological_sort(graph))
    keys: dict[str, str] = {}
    results: dict[str, dict[str, Any]] = {}
    status: dict[str, str] = {p: "skipped" for p in order}
    seconds: dict[str, float] = {}

    def inputs_of(path: str, with_upstream: bool) -> dict[str, Any]:
        data = graph.nodes[path]
        values = _defaults(data["cls"])
        values.update({k: v[0] for k, v in data["literals"].items()})
        values.update({k: list(v) for k, v in data["rels"].items()})
        if with_upstream:
            for name, [(src, out)] in data["connections"].items():
                values[name] = get(src)[out]
        return values

    def run(path: str) -> dict[str, Any]:
        node = graph.nodes[path]["node"]
        kwargs = inputs_of(path, True)
        log.debug("computing %s (%s)", path, node.type_name)
        start = time.perf_counter()
        try:
            out = node.compute(ctx, **kwargs)
        except InputError as exc:
            if path in str(exc):
                raise
            raise InputError(f"{path}: {exc}") from exc
        except Exception as exc:
            raise ExecutionError(f"{path} ({node.type_name}) failed: {exc}") from exc
        seconds[path] = seconds.get(path, 0.0) + time.perf_counter() - start
        missing = [p.name for p in node.outputs if p.name not in (out or {})]
        if missing:
            raise ExecutionError(f"{path} ({node.type_name}) did not produce outputs {missing}")
        status[path] = "computed"
        return out

    def get(path: str) -> dict[str, Any]:
        if path in results:
            return results[path]
        data = graph.nodes[path]
        node = data["node"]
        key = keys[path]
        out = ctx.cache.get(key)
        if out is not None:
            status[path] = "cached"
        else:
            out = node.lookup(ctx, key, **inputs_of(path, False))
            if out is not None:
                status[path] = "loaded"
                log.info("%s: reusing stored result (input hash %s)", path, key[:12])
            else:
                out = run(path)
            ctx.cache[key] = out
        results[path] = out
        return out

    # keys, in topological order (scene readers run now: their key includes what they read)
    for path in order:
        data = graph.nodes[path]
        base = _base_key(graph, path, keys)
        if data["cls"].reads_scene:
            out = run(path)
            results[path] = out
            base["content"] = digest(out)
        keys[path] = sha256_json(base)
        data["node"].key = keys[path]
        if data["cls"].reads_scene:
            ctx.cache[keys[path]] = results[path]

    wanted = targets or [p for p in order if graph.out_degree(p) == 0 or graph.nodes[p]["cls"].writes_output]
    for path in (p for p in order if p in set(wanted)):
        out = get(path)
        cls = graph.nodes[path]["cls"]
        if cls.writes_output and ctx.output is not None:
            node = graph.nodes[path]["node"]
            try:
                node.write(ctx, out, **inputs_of(path, True))
            except InputError:
                raise
            except Exception as exc:
                raise ExecutionError(f"{path} ({node.type_name}) failed writing its output: {exc}") from exc
    return EvalResult(outputs=results, keys=keys, status=status, seconds=seconds)
