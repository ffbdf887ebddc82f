"""The shot's override layer: graph settings changed without editing the shot's own files.

``usdretarget graph set SHOT Node.input=VALUE`` authors ``over`` opinions on the graph's node prims into
``SHOT_overrides.usda`` beside the shot (:func:`overrides_layer_path`); ``usdretarget graph new SHOT --family NAME``
writes a graph of that family into ``SHOT_graph.usda`` (:func:`graph_layer_path`), which the override layer
sublayers, and deactivates the shot's own graph prims there. Both files are stamped as usdretarget's
(:data:`OVERRIDES_KEY`, :data:`GRAPH_LAYER_KEY`; a file of another origin at those names is never written) and
created with the shot root layer's time and unit metadata.

Runs compose the override layer like the labels layer (:mod:`usdretarget.usd.labels`): a sublayer of the stage's
session layer, inserted first, so it is the strongest opinion over the shot and its labels
(:func:`add_overrides_layer`, called by :func:`usdretarget.usd.shot.open_shot`).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pxr import Sdf, Usd

from usdretarget.errors import InputError

log = logging.getLogger("usdretarget.usd.overrides")

OVERRIDES_SUFFIX = "_overrides.usda"
GRAPH_SUFFIX = "_graph.usda"
#: customLayerData key stamping an override layer (value: the shot file name it was made for).
OVERRIDES_KEY = "usdretarget:overridesFor"
#: customLayerData key stamping a graph layer written by ``graph new`` (value: the shot file name).
GRAPH_LAYER_KEY = "usdretarget:graphFor"
#: customLayerData key holding the family of a graph layer written by ``graph new``.
FAMILY_KEY = "usdretarget:graphFamily"
#: Prim path of the graph ``graph new`` writes.
NEW_GRAPH_PATH = "/ShotGraph"
INPUTS = "inputs:"


def _stem(shot_path: str | os.PathLike) -> str:
    return Path(shot_path).name.split(".")[0]


def overrides_layer_path(shot_path: str | os.PathLike) -> Path:
    """``dir/SHOT.usda`` -> ``dir/SHOT_overrides.usda``."""
    return Path(shot_path).with_name(_stem(shot_path) + OVERRIDES_SUFFIX)


def graph_layer_path(shot_path: str | os.PathLike) -> Path:
    """``dir/SHOT.usda`` -> ``dir/SHOT_graph.usda`` (the graph ``graph new`` writes)."""
    return Path(shot_path).with_name(_stem(shot_path) + GRAPH_SUFFIX)


def is_overrides_layer(layer: Sdf.Layer) -> bool:
    """True when ``layer`` is stamped as an override layer written by ``usdretarget graph``."""
    return bool(layer.customLayerData.get(OVERRIDES_KEY))


def is_graph_layer(layer: Sdf.Layer) -> bool:
    """True when ``layer`` is stamped as a graph layer written by ``usdretarget graph new``."""
    return bool(layer.customLayerData.get(GRAPH_LAYER_KEY))


def _stack_paths(stage: Usd.Stage) -> set[Path]:
    return {Path(layer.realPath).resolve() for layer in stage.GetLayerStack(includeSessionLayers=True)
            if layer.realPath}


def add_overrides_layer(stage: Usd.Stage, shot_path: str | os.PathLike) -> Path | None:
    """Compose ``SHOT_overrides.usda`` (when it exists beside ``shot_path``) as the first, strongest sublayer of
    the stage's session layer. Returns its path, or None when there is none (or the stage has it already).

    A file at that name not stamped as usdretarget's is not composed (a warning names it): only layers that
    ``usdretarget graph`` wrote change a run's graph behind the shot's back."""
    from usdretarget.usd.output import open_layer

    path = overrides_layer_path(shot_path)
    if not path.is_file():
        return None
    if path.resolve() in _stack_paths(stage):
        return None
    layer = open_layer(path, what="override layer", fresh=False)
    if not is_overrides_layer(layer):
        log.warning("%s: not an override layer written by usdretarget graph; not composed", path)
        return None
    stage.GetSessionLayer().subLayerPaths.insert(0, str(path.resolve()))
    log.debug("%s: graph overrides composed over the shot (session sublayer)", path)
    return path


# ------------------------------------------------------------------------------------------------ values
_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _number(text: str, kind: type, where: str) -> float | int:
    try:
        value = kind(text.strip())
    except ValueError:
        raise InputError(f"{where}: {text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if kind is float and not math.isfinite(value):
        raise InputError(f"{where}: {text!r} is not a finite number")
    return value


def _items(text: str) -> list[str]:
    return [t.strip() for t in text.split(",")] if text.strip() else []


def parse_value(port, text: str, where: str) -> Any:
    """The Python value of ``text`` for a literal ``port`` (its declared type: int, double/float/timecode, bool,
    token/string (one of ``port.choices`` when declared), asset (a path; ``port.suffixes`` checked), and the array
    types as comma lists, e.g. ``jawOpen,mouthClose`` or ``0.5,1``); InputError naming ``where`` otherwise."""
    kind = port.type
    if kind == "int":
        return _number(text, int, where)
    if kind in ("double", "float", "timecode"):
        return _number(text, float, where)
    if kind == "bool":
        low = text.strip().lower()
        if low in _TRUE | _FALSE:
            return low in _TRUE
        raise InputError(f"{where}: {text!r} is not a bool (true/false, 1/0, yes/no, on/off)")
    if kind in ("token", "string"):
        if port.choices and text not in port.choices:
            raise InputError(f"{where}: {text!r} is not one of {', '.join(map(str, port.choices))}")
        return text
    if kind == "asset":
        if port.suffixes and text and Path(text).suffix not in port.suffixes:
            raise InputError(f"{where}: {text!r} must end in {', '.join(port.suffixes)}")
        return Sdf.AssetPath(text)
    if kind in ("token[]", "string[]"):
        return _items(text)
    if kind in ("double[]", "float[]", "timecode[]"):
        return [_number(t, float, where) for t in _items(text)]
    if kind == "int[]":
        return [_number(t, int, where) for t in _items(text)]
    raise InputError(f"{where}: a {kind} input cannot be set from the command line")


def shown(value: Any) -> str:
    """A value as the listings show it (asset paths as their authored path, arrays as comma lists)."""
    if isinstance(value, Sdf.AssetPath):
        return value.path
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if hasattr(value, "__len__"):
        return ",".join(shown(v) for v in value)
    return repr(value) if isinstance(value, float) else str(value)


# ------------------------------------------------------------------------------------------------ listing
@dataclass(frozen=True)
class Override:
    """One opinion of the override layer: ``what`` is "value" (``path`` an attribute path, ``value`` its text),
    "inactive" (``path`` a prim the layer deactivates) or "sublayer" (``path`` the graph layer it composes)."""

    what: str
    path: str
    value: str = ""

    def __str__(self) -> str:
        if self.what == "value":
            return f"{self.path} = {self.value}"
        if self.what == "inactive":
            return f"{self.path}  (deactivated)"
        return f"graph layer {self.path}"


def list_overrides(layer: Sdf.Layer) -> list[Override]:
    """Every opinion ``layer`` holds: composed graph layers, deactivated prims and attribute values."""
    found = [Override("sublayer", p) for p in layer.subLayerPaths]

    def visit(path: Sdf.Path) -> None:
        if path.IsPrimPath():
            spec = layer.GetPrimAtPath(path)
            if spec is not None and spec.HasInfo("active") and not spec.active:
                found.append(Override("inactive", str(path)))
        elif path.IsPropertyPath():
            spec = layer.GetAttributeAtPath(path)
            if spec is not None and spec.HasDefaultValue():
                found.append(Override("value", str(path), shown(spec.default)))

    layer.Traverse(Sdf.Path.absoluteRootPath, visit)
    order = {"sublayer": 0, "inactive": 1, "value": 2}
    return sorted(found, key=lambda o: (order[o.what], o.path))


# ------------------------------------------------------------------------------------------------ editing
def _new_owned_layer(shot_path: Path, key: str, doc: str, tag: str) -> Sdf.Layer:
    from usdretarget.usd.output import copy_stage_metadata, open_layer

    layer = Sdf.Layer.CreateAnonymous(tag)
    copy_stage_metadata(open_layer(shot_path, what="shot"), layer, include_default_prim=False, anchor=shot_path)
    layer.documentation = doc
    data = dict(layer.customLayerData)
    data[key] = shot_path.name
    layer.customLayerData = data
    return layer


def _copy_of(path: Path) -> Sdf.Layer:
    """An anonymous, editable copy of the layer at ``path`` (edits stay off the registry's layer until saved)."""
    from usdretarget.usd.output import open_layer

    source = open_layer(path, what="override layer", fresh=False)
    layer = Sdf.Layer.CreateAnonymous(path.name)
    layer.TransferContent(source)
    return layer


def _prune(layer: Sdf.Layer, path: Sdf.Path) -> None:
    """Remove ``over`` prim specs left empty from ``path`` up to the root."""
    while path != Sdf.Path.absoluteRootPath:
        spec = layer.GetPrimAtPath(path)
        if spec is None:
            return
        if spec.specifier != Sdf.SpecifierOver or spec.properties or spec.nameChildren or spec.HasInfo("active"):
            return
        parent = layer.GetPrimAtPath(path.GetParentPath()) if path.GetParentPath() != Sdf.Path.absoluteRootPath \
            else layer.pseudoRoot
        del parent.nameChildren[spec.name]
        path = path.GetParentPath()


class GraphOverrides:
    """The shot's override layer, opened for editing; :meth:`save` writes it (atomically, only when changed).

    ``GraphOverrides(shot)`` refuses a shot that usdretarget wrote and a file at ``SHOT_overrides.usda`` that is
    not stamped as usdretarget's (InputError, nothing written). Edits go to an in-memory copy."""

    def __init__(self, shot_path: str | os.PathLike) -> None:
        from usdretarget.usd.labels import check_shot_is_user_layer
        from usdretarget.usd.safe_files import check_replaceable

        self.shot_path = Path(shot_path)
        if not self.shot_path.is_file():
            raise InputError(f"{self.shot_path}: shot not found")
        check_shot_is_user_layer(self.shot_path)
        self.path = overrides_layer_path(self.shot_path)
        check_replaceable(self.path, owned=is_overrides_layer, what="an override layer written by usdretarget graph",
                          remedy="move it away (usdretarget graph writes only its own override layer there)")
        if self.path.is_file():
            self.layer = _copy_of(self.path)
        else:
            self.layer = _new_owned_layer(
                self.shot_path, OVERRIDES_KEY, tag="overrides.usda",
                doc=(f"Graph settings of {self.shot_path.name}, written by usdretarget graph set/new. Composed by "
                     "usdretarget over the shot (strongest session sublayer); the shot's files are not edited."))
        self.changed = False

    def overrides(self) -> list[Override]:
        return list_overrides(self.layer)

    def set_value(self, attr_path: str, usd_type: str, value: Any) -> None:
        """Author ``value`` (of USD type name ``usd_type``) at ``attr_path`` (``/Graph/Node.inputs:name``)."""
        path = Sdf.Path(attr_path)
        prim = Sdf.CreatePrimInLayer(self.layer, path.GetPrimPath())
        spec = self.layer.GetAttributeAtPath(path)
        value_type = Sdf.ValueTypeNames.Find(usd_type)
        if spec is not None and spec.typeName != value_type:
            del prim.properties[path.name]
            spec = None
        if spec is None:
            spec = Sdf.AttributeSpec(prim, path.name, value_type)
        spec.default = value
        self.changed = True

    def unset(self, attr_path: str) -> bool:
        """Remove the value at ``attr_path``; False when the layer holds none there."""
        path = Sdf.Path(attr_path)
        prim = self.layer.GetPrimAtPath(path.GetPrimPath())
        if prim is None or path.name not in prim.properties:
            return False
        del prim.properties[path.name]
        _prune(self.layer, path.GetPrimPath())
        self.changed = True
        return True

    def replace_graph(self, graph_layer_file: Path, deactivate: list[str]) -> list[str]:
        """Compose ``graph_layer_file`` (as a sublayer path relative to the override layer) and deactivate the
        prims ``deactivate``; the values this layer set under them are dropped (returned: their paths)."""
        rel = os.path.relpath(graph_layer_file.resolve(), self.path.resolve().parent).replace(os.sep, "/")
        rel = rel if rel.startswith(".") else f"./{rel}"
        if rel not in list(self.layer.subLayerPaths):
            self.layer.subLayerPaths.insert(0, rel)
        dropped = []
        for prim_path in deactivate:
            spec = self.layer.GetPrimAtPath(prim_path)
            if spec is not None:
                for o in list_overrides(self.layer):
                    if o.what == "value" and Sdf.Path(o.path).HasPrefix(Sdf.Path(prim_path)):
                        dropped.append(o.path)
                for name in list(spec.nameChildren.keys()):
                    del spec.nameChildren[name]
                for name in list(spec.properties.keys()):
                    del spec.properties[name]
            Sdf.CreatePrimInLayer(self.layer, prim_path).active = False
        self.changed = True
        return dropped

    def save(self, extra: list[tuple[Sdf.Layer, Path]] = ()) -> Path | None:
        """Write the layer (and ``extra`` layers with it) atomically; its path, or None when nothing changed."""
        from usdretarget.usd.output import atomic_export

        if not self.changed:
            return None
        atomic_export([*extra, (self.layer, self.path)])
        self.changed = False
        return self.path


def new_graph_layer(shot_path: Path, family: str) -> Sdf.Layer:
    """An empty, stamped graph layer for ``shot_path`` (the shot's metadata) to author a ``family`` graph into."""
    from usdretarget.usd.safe_files import check_replaceable

    check_replaceable(graph_layer_path(shot_path), owned=is_graph_layer,
                      what="a graph layer written by usdretarget graph new",
                      remedy="move it away (usdretarget graph new writes only its own graph layer there)")
    layer = _new_owned_layer(
        shot_path, GRAPH_LAYER_KEY, tag="graph.usda",
        doc=f"The {family} retarget graph of {shot_path.name}, written by usdretarget graph new; composed by "
            f"the shot's override layer {overrides_layer_path(shot_path).name}.")
    data = dict(layer.customLayerData)
    data[FAMILY_KEY] = family
    layer.customLayerData = data
    return layer


__all__ = [
    "FAMILY_KEY", "GRAPH_LAYER_KEY", "GRAPH_SUFFIX", "GraphOverrides", "NEW_GRAPH_PATH", "OVERRIDES_KEY",
    "OVERRIDES_SUFFIX", "Override", "add_overrides_layer", "graph_layer_path", "is_graph_layer",
    "is_overrides_layer", "list_overrides", "new_graph_layer", "overrides_layer_path", "parse_value", "shown",
]
