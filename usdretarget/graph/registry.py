"""The registry of node types, filled from the ``usdretarget.nodes`` entry-point group.

Built-in nodes (package ``usdretarget_nodes``) and third-party plugins are discovered the same way: an entry point
names a :class:`~usdretarget.graph.node.Node` subclass, a module (its ``NODE_TYPES`` sequence, or else every Node
subclass defined in it), or a callable returning an iterable of Node subclasses.
"""

from __future__ import annotations

import importlib.metadata
import inspect
import logging
from collections.abc import Iterable
from types import ModuleType

from usdretarget.errors import InputError
from usdretarget.graph.node import Node

log = logging.getLogger("usdretarget.graph")

ENTRY_POINT_GROUP = "usdretarget.nodes"


class NodeRegistry:
    """Node types by ``type_name``; ``sources`` tells which entry point provided each."""

    def __init__(self) -> None:
        self._types: dict[str, type[Node]] = {}
        self.sources: dict[str, str] = {}

    def register(self, cls: type[Node], source: str = "") -> type[Node]:
        """Add one node type; a second type with the same name is refused (ValueError)."""
        if not (inspect.isclass(cls) and issubclass(cls, Node)) or not cls.type_name:
            raise ValueError(f"{cls!r} is not a Node subclass with a type_name")
        existing = self._types.get(cls.type_name)
        if existing is not None and existing is not cls:
            raise ValueError(
                f"node type {cls.type_name!r} from {source or cls.__module__} is already registered "
                f"by {self.sources.get(cls.type_name, existing.__module__)}"
            )
        self._types[cls.type_name] = cls
        self.sources[cls.type_name] = source or cls.__module__
        return cls

    def get(self, type_name: str) -> type[Node] | None:
        return self._types.get(type_name)

    def __getitem__(self, type_name: str) -> type[Node]:
        cls = self._types.get(type_name)
        if cls is None:
            raise InputError(f"unknown node type {type_name!r} (installed: {', '.join(sorted(self._types))})")
        return cls

    def __contains__(self, type_name: str) -> bool:
        return type_name in self._types

    def __iter__(self):
        return iter(sorted(self._types))

    def __len__(self) -> int:
        return len(self._types)

    def types(self) -> list[type[Node]]:
        """The registered classes sorted by type name."""
        return [self._types[k] for k in sorted(self._types)]


def node_classes(obj: object) -> list[type[Node]]:
    """The Node subclasses an entry-point object stands for (class, module or callable)."""
    if inspect.isclass(obj):
        if issubclass(obj, Node):
            return [obj]
        raise ValueError(f"{obj!r} is not a Node subclass")
    if isinstance(obj, ModuleType):
        listed = getattr(obj, "NODE_TYPES", None)
        if listed is not None:
            return list(listed)
        return [
            v for v in vars(obj).values()
            if inspect.isclass(v) and issubclass(v, Node) and v.type_name and v.__module__ == obj.__name__
        ]
    if callable(obj):
        result = obj()
        if not isinstance(result, Iterable):
            raise ValueError(f"{obj!r} did not return an iterable of node types")
        return list(result)
    raise ValueError(f"{obj!r} is neither a Node subclass, a module nor a callable")


def discover(group: str = ENTRY_POINT_GROUP) -> NodeRegistry:
    """A fresh registry of every node type found through the entry-point ``group``.

    A plugin that fails to load is logged (with its entry point) and skipped, so one broken plugin does not
    break the others; a duplicate type name is logged and the first one kept.
    """
    registry = NodeRegistry()
    eps = sorted(importlib.metadata.entry_points(group=group), key=lambda ep: (ep.name != "builtin", ep.name))
    for ep in eps:
        source = f"{ep.name} = {ep.value}"
        try:
            classes = node_classes(ep.load())
        except Exception as exc:  # a broken third-party plugin must not take the built-ins down
            log.error("node plugin %s failed to load: %s", source, exc)
            continue
        for cls in classes:
            try:
                registry.register(cls, source)
            except ValueError as exc:
                log.error("node plugin %s: %s", source, exc)
    log.debug("node registry: %d types from %d entry points", len(registry), len(eps))
    return registry


_default: NodeRegistry | None = None


def default_registry(refresh: bool = False) -> NodeRegistry:
    """The process-wide registry (discovered once; ``refresh=True`` rescans the entry points)."""
    global _default
    if _default is None or refresh:
        _default = discover()
    return _default
