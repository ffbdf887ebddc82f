"""The shots in a folder: which USD files under it are shot root layers (for ``usdretarget batch FOLDER``).

A shot root is a USD file under the folder that

* no other file under the folder composes (as a sublayer, reference or payload): ``actor.usda``,
  ``character.usda``, ``graph.usda`` of a shot are parts of it, not shots (what usdretarget wrote does not count:
  ``SHOT_retargeted.usda`` sublayers its shot, which stays a shot);
* is not a layer usdretarget wrote (generated outputs, model layers, labels and override layers, imported takes);
* is not a graph file (a layer whose root prims are all ``RetargetGraph`` prims, meant for ``--graph``);
* composes a ``RetargetGraph`` (unless the batch gives ``--graph``, which supplies one).

A file that cannot be read is kept as a shot, so its run reports what is wrong with it instead of it being passed
over in silence. Hidden files and folders (a leading ``.``) are skipped.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.usd.safe_files import USD_SUFFIXES, layer_file_state

__all__ = ["find_shots"]

_log = logging.getLogger("usdretarget.usd.shot_discovery")

GRAPH_TYPE = "RetargetGraph"


def _usd_files(folder: Path) -> list[Path]:
    found = []
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        found += [Path(dirpath, f).resolve() for f in sorted(filenames)
                  if not f.startswith(".") and Path(f).suffix.lower() in USD_SUFFIXES]
    return found


def _ours(layer: Sdf.Layer) -> bool:
    """A layer usdretarget wrote: generated output, model, labels, override or imported capture layer."""
    from usdretarget.usd.capture_layers import is_import_layer
    from usdretarget.usd.labels import is_labels_layer
    from usdretarget.usd.model_io import is_model_layer
    from usdretarget.usd.output import is_generated_layer
    from usdretarget.usd.overrides import is_overrides_layer

    return (is_generated_layer(layer) or is_model_layer(layer) or is_labels_layer(layer) or is_import_layer(layer)
            or is_overrides_layer(layer))


def _is_graph_file(layer: Sdf.Layer) -> bool:
    roots = list(layer.rootPrims)
    return bool(roots) and all(p.typeName == GRAPH_TYPE for p in roots)


def _composes_a_graph(path: Path) -> bool:
    stage = Usd.Stage.Open(str(path), Usd.Stage.LoadNone)
    return any(p.GetTypeName() == GRAPH_TYPE for p in stage.Traverse())


def find_shots(folder: str | os.PathLike, *, need_graph: bool = True) -> list[Path]:
    """Absolute paths of the shot root layers under ``folder`` (see the module docstring), sorted.

    ``need_graph``: keep only roots that compose a RetargetGraph (False when the batch supplies ``--graph``).
    InputError when the folder does not exist or holds no shot.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    files = _usd_files(folder)
    layers: dict[Path, Sdf.Layer | None] = {}
    composed: set[Path] = set()
    for path in files:
        state = layer_file_state(path)
        layers[path] = state.layer
        if state.layer is None or _ours(state.layer):  # a generated root sublayers its shot: still a shot
            continue
        for asset in state.layer.GetCompositionAssetDependencies():
            if asset and not Sdf.Layer.IsAnonymousLayerIdentifier(asset):
                composed.add(Path(path.parent, asset).resolve() if not os.path.isabs(asset) else Path(asset))
    shots = []
    for path, layer in layers.items():
        if path in composed:
            continue
        if layer is not None and (_ours(layer) or _is_graph_file(layer)):
            continue
        if layer is not None and need_graph and not _composes_a_graph(path):
            _log.info("%s: composes no %s: not a shot", path, GRAPH_TYPE)
            continue
        shots.append(path)
    if not shots:
        raise InputError(f"{folder}: holds no shot (no USD root layer that composes a {GRAPH_TYPE})")
    return shots
