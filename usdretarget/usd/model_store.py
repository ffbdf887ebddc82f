"""Model layers a run writes, deferred until the whole run succeeded, and why a stored one is not reused.

Nodes call ``ctx.save_model(path, retargeter, input_hash=..., meters_per_unit=...)``; nothing is written then.
The runner :meth:`~DeferredModels.stage` s every model layer to a hidden temporary file beside its destination
(before the output layers are committed), then :meth:`~DeferredModels.publish` es them by renaming once the output
layers are written; on any failure :meth:`~DeferredModels.discard` removes the temporary files. A model layer
records the type and version of the node that trained it (``usdretarget:nodeType`` / ``usdretarget:nodeVersion``).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from usdretarget.errors import InputError
from usdretarget.usd.safe_files import USD_SUFFIXES as MODEL_SUFFIXES

log = logging.getLogger("usdretarget.usd.model_store")

NODE_TYPE_KEY = "usdretarget:nodeType"
NODE_VERSION_KEY = "usdretarget:nodeVersion"


@dataclass
class _Pending:
    path: Path
    retargeter: Any
    kwargs: dict
    temp: Path | None = None


@dataclass
class DeferredModels:
    """Model layers to write when the run succeeds (see the module docstring)."""

    pending: list[_Pending] = field(default_factory=list)
    force: bool = False  # replace an unreadable / foreign file at a model path (``run --force``)

    def add(self, path, retargeter, *, input_hash: str, meters_per_unit: float, node_type: str = "",
            node_version: int | None = None, **kwargs) -> Path:
        """Queue a model layer for ``path``; a file there that may not be replaced (read-only, a user file, an
        unreadable one without ``force``: :func:`usdretarget.usd.model_io.check_model_layer_file`) is refused now,
        nothing written."""
        from usdretarget.usd.model_io import check_model_layer_file

        dest = Path(path)
        if dest.suffix not in MODEL_SUFFIXES:
            raise InputError(f"{dest}: a model layer must end in {', '.join(MODEL_SUFFIXES)}")
        check_model_layer_file(dest, force=self.force)
        extra = dict(kwargs.pop("extra", None) or {})
        if node_type:
            extra[NODE_TYPE_KEY] = node_type
        if node_version is not None:
            extra[NODE_VERSION_KEY] = int(node_version)
        kwargs.update(input_hash=input_hash, meters_per_unit=meters_per_unit, extra=extra)
        self.pending = [p for p in self.pending if p.path != dest] + [_Pending(dest, retargeter, kwargs)]
        return dest

    @property
    def paths(self) -> list[Path]:
        return [p.path for p in self.pending]

    def stage(self) -> None:
        """Write every queued layer to a hidden temporary name beside its destination."""
        from usdretarget.usd.model_io import save_retargeter
        from usdretarget.usd.safe_files import remove_stale_temps, temp_name

        try:
            for p in self.pending:
                remove_stale_temps(p.path)
                p.temp = temp_name(p.path)
                save_retargeter(p.temp, p.retargeter, **p.kwargs)
        except BaseException:
            self.discard()
            raise

    def publish(self) -> list[Path]:
        """Rename the staged layers to their destinations; returns them."""
        from usdretarget.usd.output import reload_cached

        done = []
        for p in self.pending:
            if p.temp is None:
                continue
            os.replace(p.temp, p.path)
            p.temp = None
            reload_cached(p.path)
            log.info("wrote model layer %s", p.path)
            done.append(p.path)
        self.pending = []
        return done

    def write_now(self) -> list[Path]:
        """Stage and publish at once (evaluation without an output commit)."""
        self.stage()
        return self.publish()

    def discard(self) -> None:
        """Remove staged temporary files and forget the queue."""
        for p in self.pending:
            if p.temp is not None:
                try:
                    p.temp.unlink()
                except FileNotFoundError:
                    pass
                p.temp = None
        self.pending = []


def stale_reason(path, key: str, node_type: str, node_version: int) -> str | None:
    """Why the model layer at ``path`` cannot stand for a node of ``node_type``/``node_version`` with cache key
    ``key`` (None when it can, or when there is no readable model layer there)."""
    from usdretarget.usd.model_io import is_model_layer
    from usdretarget.usd.output import open_layer

    path = Path(path)
    if not path.is_file():
        return None
    try:
        layer = open_layer(path, what="model layer")
    except InputError:
        return None
    if not is_model_layer(layer):
        return None
    custom = layer.customLayerData
    stored_type, stored_version = custom.get(NODE_TYPE_KEY), custom.get(NODE_VERSION_KEY)
    prim = layer.GetPrimAtPath(layer.defaultPrim) if layer.defaultPrim else None
    attr = prim.attributes.get("retarget:model:inputHash") if prim else None
    stored_hash = attr.default if attr is not None else None
    if stored_hash == key:
        return None
    if stored_version is None:
        return (f"{path} was made by usdretarget {custom.get('usdretarget:version', '?')}, which did not record "
                f"the node version (installed {node_type} version {node_version})")
    if stored_type and stored_type != node_type:
        return f"{path} was made by a {stored_type} node, not {node_type}"
    if int(stored_version) != int(node_version):
        return f"{path} was made by {node_type} version {stored_version} (installed: version {node_version})"
    return f"{path} was trained on other inputs (input hash {str(stored_hash)[:12]}, now {key[:12]})"
