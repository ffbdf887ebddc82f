"""The node base class every built-in and third-party node type derives from."""

from __future__ import annotations

import logging
from typing import Any, ClassVar

from usdretarget.graph.ports import Port

log = logging.getLogger("usdretarget.graph")


class Node:
    """A node type: typed ports, an integer version and a ``compute`` method.

    Subclasses set the class attributes and implement :meth:`compute`:

    - ``type_name``: the ``node:type`` token that selects this class (unique in the registry).
    - ``version``: bump it whenever results change for the same inputs (it is part of the cache key); a graph
      authored for a newer version than the installed one is refused.
    - ``inputs`` / ``outputs``: tuples of :class:`Port`.
    - ``reads_scene``: the node reads data from the stage through ``rel`` inputs; it always runs and its cache key
      includes a digest of what it read, so edits of scene data invalidate everything downstream.
    - ``writes_output``: :meth:`write` is called on every run (also when ``compute`` came from the cache) to
      author results into the run's output layer.

    One instance is made per graph node; ``prim_path`` is the node prim, for error messages; ``key`` its cache key
    (sha256 hex) during evaluation.
    """

    type_name: ClassVar[str] = ""
    version: ClassVar[int] = 1
    doc: ClassVar[str] = ""
    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    reads_scene: ClassVar[bool] = False
    writes_output: ClassVar[bool] = False

    def __init__(self, prim_path: str = "") -> None:
        self.prim_path = prim_path
        self.key = ""  # the cache key, set by the engine before lookup/compute/write

    # -- ports -----------------------------------------------------------------------------------------------
    @classmethod
    def input_port(cls, name: str) -> Port | None:
        return next((p for p in cls.inputs if p.name == name), None)

    @classmethod
    def output_port(cls, name: str) -> Port | None:
        return next((p for p in cls.outputs if p.name == name), None)

    @classmethod
    def describe(cls) -> str:
        """A multi-line listing of the type, its version and ports (for ``usdretarget nodes``)."""
        lines = [f"{cls.type_name}  (version {cls.version})"]
        if cls.doc:
            lines.append(f"    {cls.doc}")
        for p in cls.inputs:
            lines.append(f"    in   {p.describe()}")
        for p in cls.outputs:
            lines.append(f"    out  {p.describe()}")
        return "\n".join(lines)

    # -- evaluation --------------------------------------------------------------------------------------------
    def compute(self, ctx: Any, **inputs: Any) -> dict[str, Any]:
        """Return a dict with one value per output port.  ``ctx`` is the :class:`~usdretarget.graph.EvalContext`."""
        raise NotImplementedError(f"{type(self).__name__}.compute")

    def check(self, ctx: Any, inputs: dict[str, Any]) -> None:
        """Refuse bad inputs before anything computes: raise InputError naming ``<prim>.inputs:<name>``.

        Called by the engine for every node after validation and after the scene readers ran, before any compute
        (the port declarations' own checks, e.g. an asset's suffixes, have run already). ``inputs``: every input's
        resolved value (defaults included); a connected input holds the upstream value when that node already
        ran (scene readers), else None. ``ctx.upstream(self.prim_path, "TrainingData", ...)`` gives the values of
        that type that already-run ancestors produced. The default accepts everything."""

    def lookup(self, ctx: Any, key: str, **literals: Any) -> dict[str, Any] | None:
        """A persistent cache hook: return outputs stored under ``key`` (for example a model layer whose stored
        input hash equals ``key``) to skip ``compute`` and everything upstream, or None.  ``literals`` holds only
        the authored (unconnected) inputs."""
        return None

    def write(self, ctx: Any, outputs: dict[str, Any], **inputs: Any) -> None:
        """Author results into the run's output (``writes_output`` nodes only)."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.type_name} v{self.version} at {self.prim_path or '?'}>"
