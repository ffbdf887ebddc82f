"""Every layer file a USD file composes (sublayers, references, payloads, recursively), and which cannot be read.

USD skips a sublayer or reference it cannot open with a warning and composes the rest, so a stage with a
missing or truncated layer opens "fine" with other contents. :func:`broken_dependencies` finds those layers
before anything composes them, with the Sdf API only (no stage is opened).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from pxr import Sdf, Tf

from usdretarget.usd.safe_files import layer_file_state

__all__ = ["BrokenLayer", "broken_dependencies", "open_current"]


@dataclass(frozen=True)
class BrokenLayer:
    """A layer file that a composed layer names but that cannot be read: ``path`` (as resolved), ``reason``
    ("not found", "truncated or corrupt: ...", ...) and ``named_by`` (the layer whose sublayer, reference or
    payload names it) with the asset path as written there (``asset``)."""

    path: str
    reason: str
    named_by: str
    asset: str
    kind: str = "reference or payload"  # or "sublayer"

    def __str__(self) -> str:
        return f"{self.path}: {self.reason} ({self.kind} @{self.asset}@ of {self.named_by})"


def open_current(path: str) -> Sdf.Layer | None:
    """``Sdf.Layer.FindOrOpen(path)`` as the file is now: a layer already in USD's registry (kept alive by an
    earlier run in this process, or a DCC session) is reloaded when its file changed on disk since it was read
    (``Reload()`` without force compares the file's modification time), unless it has unsaved edits, which are
    never discarded. Raises ``Tf.ErrorException`` for a file that does not parse."""
    layer = Sdf.Layer.FindOrOpen(path)
    if layer is not None and not layer.anonymous and not layer.dirty:
        layer.Reload()
    return layer


def _open(path: str) -> Sdf.Layer | None:
    try:
        return open_current(path)
    except Tf.ErrorException:
        return None


def broken_dependencies(root: str | os.PathLike) -> list[BrokenLayer]:
    """Layers composed by the file ``root`` (recursively) that are missing or unreadable, in discovery order.

    ``root`` itself must be readable (the caller opens it first). Asset paths that are not files (anonymous
    layers, resolver URIs that do not name an existing file) are reported as not found only when they look like
    file paths.
    """
    root_layer = _open(os.fspath(root))
    if root_layer is None:
        return []
    seen = {root_layer.identifier}
    queue = [root_layer]
    broken: list[BrokenLayer] = []
    while queue:
        layer = queue.pop(0)
        subs = set(layer.subLayerPaths)
        for asset in layer.GetCompositionAssetDependencies():
            if not asset or Sdf.Layer.IsAnonymousLayerIdentifier(asset):
                continue
            resolved = layer.ComputeAbsolutePath(asset)
            if resolved in seen:
                continue
            seen.add(resolved)
            named_by = layer.realPath or layer.identifier
            kind = "sublayer" if asset in subs else "reference or payload"
            if not Path(resolved).exists():
                broken.append(BrokenLayer(resolved, "not found", named_by, asset, kind))
                continue
            dep = _open(resolved)
            if dep is None:
                state = layer_file_state(resolved)
                broken.append(BrokenLayer(resolved, state.reason or "unreadable", named_by, asset, kind))
                continue
            queue.append(dep)
    return broken
