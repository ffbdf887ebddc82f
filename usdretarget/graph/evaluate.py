"""Evaluation of a validated graph: topological order, cache keys, input checks, in-memory and persistent caches.

Key of a node = sha256 of its type, installed version, the resolved value of every literal and relationship input
(defaults included) and the keys of the upstream outputs it is connected to; ``reads_scene`` nodes always run and
add a digest of what they read. After the scene readers ran and before anything else computes, every node's
inputs are checked (:func:`usdretarget.graph.checks.check_inputs`). A node whose key is in the cache (or whose
:meth:`~usdretarget.graph.node.Node.lookup` answers, e.g. a model layer with the same stored input hash) is not
computed, nor is anything upstream that only it needed. Model layers nodes save are written only at the end.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any

import networkx as nx

from usdretarget.errors import ExecutionError, InputError
from usdretarget.graph.hashing import canonical, digest, sha256_json
from usdretarget.graph.ports import REL, is_literal
from usdretarget.progress import Progress

log = logging.getLogger("usdretarget.graph")


@dataclass
class EvalContext:
    """What nodes may use while running.

    ``stage``: the composed shot stage (read only); ``output``: the run's output writer (an
    :class:`usdretarget.usd.output.OutputLayers` or None for dry runs); ``out_dir``: folder for files a node
    writes (model layers default there); ``progress``: show progress bars; ``info``: summary values nodes report
    (frames, parameters, outputs ...); ``cache``: the in-memory result cache, share it between runs;
    ``commit_models``: :func:`evaluate` writes the model layers saved with :meth:`save_model` when it finishes
    (False: the caller commits ``models`` together with its output layers, as the runner does).
    """

    stage: Any = None
    output: Any = None
    out_dir: str | None = None
    progress: bool = False
    cache: dict[str, dict[str, Any]] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    commit_models: bool = True
    models: Any = None
    node: Any = None  # the node computing now (set by the engine)
    _graph: Any = field(default=None, repr=False)
    _results: dict = field(default_factory=dict, repr=False)

    def save_model(self, path, retargeter, *, input_hash: str, meters_per_unit: float, **kwargs):
        """Queue a model layer (``usdretarget.usd.model_io.save_retargeter`` arguments); it is written only when
        the whole run succeeds (with the output layers). The computing node's type and version are recorded."""
        if self.models is None:
            from usdretarget.usd.model_store import DeferredModels

            self.models = DeferredModels(force=bool(getattr(self.output, "force", False)))
        node = self.node
        return self.models.add(path, retargeter, input_hash=input_hash, meters_per_unit=meters_per_unit,
                               node_type=getattr(node, "type_name", ""), node_version=getattr(node, "version", None),
                               **kwargs)

    def upstream(self, path: str, *types: str) -> list[Any]:
        """Values of the given output port types produced by already-evaluated ancestors of node ``path``
        (nearest first), e.g. ``ctx.upstream(p, "TrainingData")`` in a :meth:`Node.check`."""
        if self._graph is None or path not in self._graph:
            return []
        ancestors = nx.ancestors(self._graph, path)
        order = [p for p in reversed(list(nx.topological_sort(self._graph))) if p in ancestors]
        found = []
        for src in order:
            out = self._results.get(src)
            if out is None:
                continue
            for port in self._graph.nodes[src]["cls"].outputs:
                if port.type in types and out.get(port.name) is not None:
                    found.append(out[port.name])
        return found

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


def resolved_literals(cls, data: dict) -> dict[str, Any]:
    """Canonical value of every literal input of a node: authored (or connected to the graph) or its default."""
    values = {}
    for port in cls.inputs:
        if port.name in data["literals"]:
            values[port.name] = data["literals"][port.name][1]
        elif is_literal(port.type) and port.name not in data["connections"]:
            values[port.name] = canonical(port.default)
    return values


def _base_key(graph: nx.DiGraph, path: str, keys: dict[str, str]) -> dict[str, Any]:
    data = graph.nodes[path]
    cls = data["cls"]
    upstream = {
        name: [keys[src], out] for name, [(src, out)] in sorted(data["connections"].items())
    }
    rels = {p.name: list(data["rels"].get(p.name, ())) for p in cls.inputs if p.type == REL}
    return {
        "type": cls.type_name,
        "version": cls.version,
        "inputs": dict(sorted(resolved_literals(cls, data).items())),
        "rels": dict(sorted(rels.items())),
        "upstream": upstream,
    }


def _defaults(cls) -> dict[str, Any]:
    """Every input's default (None for optional inputs without one, e.g. an unconnected optional port)."""
    return {p.name: p.default for p in cls.inputs}


class _Evaluation:
    """The state of one :func:`evaluate` call (keys, results, status, timings) and its steps."""

    def __init__(self, graph: nx.DiGraph, ctx: EvalContext) -> None:
        self.graph, self.ctx = graph, ctx
        self.order = list(nx.topological_sort(graph))
        self.keys: dict[str, str] = {}
        self.results: dict[str, dict[str, Any]] = {}
        self.status: dict[str, str] = {p: "skipped" for p in self.order}
        self.seconds: dict[str, float] = {}
        ctx._graph, ctx._results = graph, self.results

    def inputs_of(self, path: str, upstream: str | None) -> dict[str, Any]:
        """Resolved inputs; ``upstream``: "compute" evaluates connected inputs, "known" takes them when already
        evaluated (None otherwise), None leaves them out."""
        data = self.graph.nodes[path]
        values = _defaults(data["cls"])
        values.update({k: v[0] for k, v in data["literals"].items()})
        values.update({k: list(v) for k, v in data["rels"].items()})
        for name, [(src, out)] in data["connections"].items():
            if upstream == "compute":
                values[name] = self.get(src)[out]
            elif upstream == "known":
                values[name] = self.results[src].get(out) if src in self.results else None
        return values

    def run(self, path: str) -> dict[str, Any]:
        node = self.graph.nodes[path]["node"]
        kwargs = self.inputs_of(path, "compute")
        log.debug("computing %s (%s)", path, node.type_name)
        start = time.perf_counter()
        self.ctx.node = node
        try:
            out = node.compute(self.ctx, **kwargs)
        except InputError as exc:
            if path in str(exc):
                raise
            raise InputError(f"{path}: {exc}") from exc
        except Exception as exc:
            raise ExecutionError(f"{path} ({node.type_name}) failed: {exc}") from exc
        finally:
            self.ctx.node = None
        self.seconds[path] = self.seconds.get(path, 0.0) + time.perf_counter() - start
        missing = [p.name for p in node.outputs if p.name not in (out or {})]
        if missing:
            raise ExecutionError(f"{path} ({node.type_name}) did not produce outputs {missing}")
        self.status[path] = "computed"
        return out

    def _explain_stale(self, path: str, literals: dict[str, Any]) -> None:
        """Log why a stored file of this node (an ``output_file`` port) is not reused, when it exists."""
        cls = self.graph.nodes[path]["cls"]
        for port in cls.inputs:
            if port.output_file and literals.get(port.name):
                from usdretarget.usd.model_store import stale_reason

                reason = stale_reason(literals[port.name], self.keys[path], cls.type_name, cls.version)
                if reason:
                    log.info("%s: retraining: %s", path, reason)

    def get(self, path: str) -> dict[str, Any]:
        if path in self.results:
            return self.results[path]
        node = self.graph.nodes[path]["node"]
        key = self.keys[path]
        out = self.ctx.cache.get(key)
        if out is not None:
            self.status[path] = "cached"
        else:
            literals = self.inputs_of(path, None)
            out = node.lookup(self.ctx, key, **literals)
            if out is not None:
                self.status[path] = "loaded"
                log.info("%s: reusing stored result (input hash %s)", path, key[:12])
            else:
                self._explain_stale(path, literals)
                out = self.run(path)
            self.ctx.cache[key] = out
        self.results[path] = out
        return out

    def compute_keys(self) -> None:
        """Keys in topological order; scene readers run now (their key includes what they read)."""
        for path in self.order:
            data = self.graph.nodes[path]
            base = _base_key(self.graph, path, self.keys)
            if data["cls"].reads_scene:
                out = self.run(path)
                self.results[path] = out
                base["content"] = digest(out)
            self.keys[path] = sha256_json(base)
            data["node"].key = self.keys[path]
            if data["cls"].reads_scene:
                self.ctx.cache[self.keys[path]] = self.results[path]

    def check(self) -> None:
        from usdretarget.graph.checks import check_inputs

        check_inputs(self.graph, self.ctx, lambda p: self.inputs_of(p, "known"), self.order)

    def write(self, path: str, out: dict[str, Any]) -> None:
        node = self.graph.nodes[path]["node"]
        try:
            node.write(self.ctx, out, **self.inputs_of(path, "compute"))
        except InputError:
            raise
        except Exception as exc:
            raise ExecutionError(f"{path} ({node.type_name}) failed writing its output: {exc}") from exc

    def result(self) -> EvalResult:
        return EvalResult(outputs=self.results, keys=self.keys, status=self.status, seconds=self.seconds)


def evaluate(graph: nx.DiGraph, ctx: EvalContext, *, targets: list[str] | None = None) -> EvalResult:
    """Evaluate a validated graph (see :func:`~usdretarget.graph.build.validate_graph`).

    ``targets``: node paths whose results are wanted (default: every sink and every ``writes_output`` node).
    Every node's inputs are checked once the scene readers ran, before anything else computes (one InputError
    listing every problem). Node exceptions other than InputError are wrapped in ExecutionError naming the node
    prim. Model layers saved by nodes are written at the end when ``ctx.commit_models`` (else left in
    ``ctx.models`` for the caller to commit).
    """
    ev = _Evaluation(graph, ctx)
    try:
        ev.compute_keys()
        ev.check()
        wanted = set(targets or [p for p in ev.order
                                 if graph.out_degree(p) == 0 or graph.nodes[p]["cls"].writes_output])
        for path in (p for p in ev.order if p in wanted):
            out = ev.get(path)
            if graph.nodes[path]["cls"].writes_output and ctx.output is not None:
                ev.write(path, out)
    except BaseException:
        if ctx.models is not None:
            ctx.models.discard()
        raise
    if ctx.commit_models and ctx.models is not None:
        ctx.models.write_now()
    return ev.result()
