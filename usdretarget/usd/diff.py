"""Structural comparison of two USD layers, or of two composed stages (``composed=True``).

Compared: layer metadata (``customLayerData`` key by key, minus ignored provenance keys; sublayers with
their offsets; time/unit metadata; ...), prims (presence, specifier, type, applied API schemas, metadata),
properties (presence, attribute vs relationship, value type, metadata), attribute connections,
relationship targets, default values and time samples (per time). Floating-point values — scalars,
``Gf`` vectors/matrices/quaternions and float arrays — compare with ``numpy.isclose(a, b, rtol, atol)``;
everything else exactly. Composed stages are flattened (``UsdStage.Flatten``: composition arcs, layer
offsets and value clips resolved into one layer) and compared as layers; asset paths that Flatten made
absolute are compared relative to each stage's root layer folder, so two copies of a shot in different
folders compare equal.

The result is a list of :class:`Difference` in a stable order (by path, then time, then kind).
Kinds (``a`` is the first input, ``b`` the second): ``layer-metadata``, ``sublayers``, ``prim-removed``
(in a, not in b), ``prim-added``, ``specifier``, ``prim-type``, ``applied-schemas``, ``prim-metadata``,
``property-removed``, ``property-added``, ``property-type``, ``property-metadata``, ``connections``,
``targets``, ``default``, ``sample-removed``, ``sample-added``, ``sample-value``.

Numeric differences carry :attr:`Difference.stats` (max |a-b|, where, how many values, the channel name);
time-sample differences also carry the attribute's sample count, so a list of differences can be
summarised per attribute (:mod:`usdretarget.usd.diff_summary`). Float tolerances can differ per attribute
(:mod:`usdretarget.usd.tolerances`); prims can be left out by path glob (``ignore_paths``).
"""

from __future__ import annotations

import fnmatch
import logging
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from pxr import Gf, Sdf, Usd

from usdretarget.usd.output import VOLATILE_PROVENANCE_KEYS, open_layer, open_stage
from usdretarget.usd.tolerances import Tolerances

__all__ = ["DEFAULT_IGNORED", "KINDS", "SAMPLE_KINDS", "Difference", "diff_layers", "diff_stages",
           "path_ignored", "values_equal"]

_log = logging.getLogger("usdretarget.usd.diff")

#: customLayerData keys (fnmatch patterns) that change from run to run and are ignored by default:
#: usdretarget's version, creation time, and paths of the machine it ran on.
DEFAULT_IGNORED: tuple[str, ...] = tuple(VOLATILE_PROVENANCE_KEYS)

KINDS = (
    "layer-metadata",
    "sublayers",
    "prim-removed",
    "prim-added",
    "specifier",
    "prim-type",
    "applied-schemas",
    "prim-metadata",
    "property-removed",
    "property-added",
    "property-type",
    "property-metadata",
    "connections",
    "targets",
    "default",
    "sample-removed",
    "sample-added",
    "sample-value",
)
_KIND_ORDER = {k: i for i, k in enumerate(KINDS)}
#: the kinds that are about one time sample (``Difference.time`` is set)
SAMPLE_KINDS = ("sample-removed", "sample-added", "sample-value")

_LAYER_SPECIAL = {"customLayerData", "subLayers", "subLayerOffsets"}
_PRIM_SPECIAL = {"specifier", "typeName", "apiSchemas", "primChildren", "properties"}
_ATTR_SPECIAL = {"typeName", "default", "timeSamples", "connectionPaths"}
_REL_SPECIAL = {"targetPaths"}
_TIME_TOL = 1e-9


@dataclass(frozen=True)
class Difference:
    """One difference: ``path`` (prim/property path, ``/`` for the layer), ``time`` (time code, or None),
    ``kind`` (see :data:`KINDS`), ``a``/``b`` the values in each input (None when absent; not part of
    equality), ``message``.

    ``stats`` (not part of equality; None when not applicable) holds the numbers behind the message:
    for numeric values ``max_abs`` (largest |a-b| among the values outside tolerance, ``inf`` for NaN vs
    number), ``index`` (tuple: where in the value, ``()`` for scalars), ``values_differ``/``values_total``,
    ``channel`` (the name of the channel at ``index[0]``, or None); for time samples also
    ``samples_total`` (times in either input for this attribute) and ``sample_index`` (position of this
    time among them)."""

    path: str
    time: float | None
    kind: str
    a: object = field(repr=False, compare=False)
    b: object = field(repr=False, compare=False)
    message: str
    stats: Mapping | None = field(default=None, repr=False, compare=False)

    def sort_key(self):
        return (self.path, self.time is not None, self.time or 0.0, _KIND_ORDER.get(self.kind, 99), self.message)

    def __str__(self) -> str:
        when = f" @ {fmt_time(self.time)}" if self.time is not None else ""
        return f"{self.path}{when}: {self.kind}: {self.message}"


def fmt_time(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else repr(float(t))


# -------------------------------------------------------------------------------------------- values
def numeric(value) -> np.ndarray | None:
    """A numpy view of a numeric USD value (scalars, Gf types, Vt arrays), or None if not numeric."""
    if value is None or isinstance(value, (str, bytes, Sdf.AssetPath, Sdf.Path)):
        return None
    if isinstance(value, (bool, int, float, np.number, np.bool_)):
        return np.asarray(value)
    if isinstance(value, Sdf.TimeCode):
        return np.asarray(float(value))
    if isinstance(value, (Gf.Quatf, Gf.Quatd, Gf.Quath)):
        return np.array([value.GetReal(), *value.GetImaginary()], dtype=np.float64)
    module, name = type(value).__module__ or "", type(value).__name__
    if module.endswith("Gf") and name.startswith(("Vec", "Matrix")):
        return np.asarray(value, dtype=np.float64)
    if module.endswith("Vt") and name.endswith("Array"):
        if name.startswith("Quat"):
            return np.array([[q.GetReal(), *q.GetImaginary()] for q in value], dtype=np.float64).reshape(-1, 4)
        if name.startswith(("String", "Token", "Asset", "Path", "TimeCode")):
            return None if not name.startswith("TimeCode") else np.array([float(t) for t in value])
        arr = np.asarray(value)
        return arr if arr.dtype.kind in "biuf" else None
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf":
        return value
    return None


def _short(value, limit: int = 72) -> str:
    """A one-line description: long arrays by type and length, other values by a truncated repr."""
    if type(value).__name__.endswith("Array") and hasattr(value, "__len__") and len(value) > 6:
        return f"{type(value).__name__}[{len(value)}]"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def values_equal(a, b, *, rtol: float = 1e-6, atol: float = 1e-9) -> tuple[bool, str]:
    """``(equal, detail)`` for two USD values; floats within ``rtol``/``atol`` (NaN equals NaN)."""
    ok, detail, _ = _compare(a, b, rtol, atol)
    return ok, detail


def _compare(a, b, rtol: float, atol: float) -> tuple[bool, str, dict | None]:
    """``(equal, detail, stats)``: :func:`values_equal` plus, for differing numeric values of one shape,
    ``{"max_abs", "index", "values_differ", "values_total"}``."""
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        for key in sorted(set(a) | set(b), key=str):
            if key not in a or key not in b:
                return False, f"key {key!r} only in {'b' if key not in a else 'a'}", None
            ok, detail = values_equal(a[key], b[key], rtol=rtol, atol=atol)
            if not ok:
                return False, f"[{key!r}] {detail}", None
        return True, "", None
    na, nb = numeric(a), numeric(b)
    if na is not None and nb is not None:
        if na.shape != nb.shape:
            return False, f"shape {na.shape} != {nb.shape}", None
        if na.size == 0:
            return True, "", None
        if na.dtype.kind == "f" or nb.dtype.kind == "f":
            fa, fb = na.astype(np.float64), nb.astype(np.float64)
            close = np.isclose(fa, fb, rtol=rtol, atol=atol, equal_nan=True)
            if bool(close.all()):
                return True, "", None
            with np.errstate(invalid="ignore"):
                err = np.where(close, 0.0, np.abs(fa - fb))
            err = np.where(np.isnan(err), np.inf, err)
            n_bad = int((~close).sum())
            idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(err)), err.shape))
            stats = {"max_abs": float(err[idx]), "index": idx, "values_differ": n_bad, "values_total": int(close.size)}
            if err.ndim == 0:
                return False, (f"{float(fa)!r} != {float(fb)!r} (|a-b| = {float(err):.6g}, rtol={rtol:g}, "
                               f"atol={atol:g})"), stats
            count = f"{n_bad} of {close.size} values differ, " if close.size > 1 else ""
            return False, (f"{count}max |a-b| = {float(err[idx]):.6g} at {idx} (rtol={rtol:g}, "
                           f"atol={atol:g})"), stats
        if np.array_equal(na, nb):
            return True, "", None
        bad = na != nb
        with np.errstate(over="ignore"):
            err = np.where(bad, np.abs(na.astype(np.float64) - nb.astype(np.float64)), 0.0)
        idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(err)), err.shape))
        stats = {"max_abs": float(err[idx]), "index": idx, "values_differ": int(bad.sum()),
                 "values_total": int(bad.size)}
        if na.ndim == 0:
            return False, f"{_short(a)} != {_short(b)}", stats
        return False, f"{int(bad.sum())} of {na.size} values differ", stats
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return False, f"length {len(a)} != {len(b)}", None
        for i, (x, y) in enumerate(zip(a, b)):
            ok, detail = values_equal(x, y, rtol=rtol, atol=atol)
            if not ok:
                return False, f"[{i}] {detail}", None
        return True, "", None
    try:
        equal = bool(a == b)
    except Exception:  # noqa: BLE001 - unusual value types fall back to their text
        equal = repr(a) == repr(b)
    return (True, "", None) if equal else (False, f"{_short(a)} != {_short(b)}", None)


# -------------------------------------------------------------------------------------------- inputs
def _as_layer(item, composed: bool) -> tuple[Sdf.Layer, str | None]:
    """``(layer, anchor)``: the layer to compare and, for flattened stages, the root layer's folder (Flatten
    anchors asset paths to absolute paths; they are compared relative to it)."""
    if composed:
        if isinstance(item, Usd.Stage):
            stage = item
        elif isinstance(item, Sdf.Layer):
            stage = Usd.Stage.Open(item)
        else:
            stage = open_stage(item, what="USD stage")
        root = stage.GetRootLayer()
        anchor = os.path.dirname(root.realPath) if root.realPath else None
        return stage.Flatten(False), anchor
    if isinstance(item, Usd.Stage):
        return item.GetRootLayer(), None
    if isinstance(item, Sdf.Layer):
        return item, None
    return open_layer(item, what="USD layer"), None


def _relative_assets(value, anchor: str | None):
    """Asset paths under ``anchor`` rewritten relative to it (``./x.usd``); other values unchanged."""
    if anchor is None:
        return value
    if isinstance(value, Sdf.AssetPath):
        path = value.path
        if path and os.path.isabs(path):
            rel = os.path.relpath(path, anchor)
            if not rel.startswith(".."):
                return Sdf.AssetPath("./" + rel.replace(os.sep, "/"))
        return value
    if isinstance(value, Sdf.AssetPathArray):
        return [_relative_assets(v, anchor) for v in value]
    return value


def _prim_specs(layer: Sdf.Layer) -> dict[str, Sdf.PrimSpec]:
    found: dict[str, Sdf.PrimSpec] = {}

    def walk(spec: Sdf.PrimSpec) -> None:
        for child in spec.nameChildren:
            found[str(child.path)] = child
            walk(child)
        for vset in spec.variantSets.values():
            for variant in vset.variants.values():
                vprim = variant.primSpec
                found[str(vprim.path)] = vprim
                walk(vprim)

    walk(layer.pseudoRoot)
    return found


# --------------------------------------------------------------------------------------------- diff
def path_ignored(path: str, patterns: Iterable[str]) -> bool:
    """Whether ``path`` (a prim or property path) falls under a prim-path glob of ``patterns``: its prim
    part or any ancestor prim matches (fnmatch, case-sensitive). The layer itself (``/``) never does."""
    patterns = tuple(patterns)
    if not patterns or path in ("", "/"):
        return False
    prim = Sdf.Path(path).GetPrimPath()
    while prim != Sdf.Path.absoluteRootPath and not prim.isEmpty:
        text = str(prim)
        if any(fnmatch.fnmatchcase(text, pat) for pat in patterns):
            return True
        prim = prim.GetParentPath()
    return False


class _Differ:
    def __init__(self, la: Sdf.Layer, lb: Sdf.Layer, tolerances: Tolerances, ignore: tuple[str, ...],
                 anchors: tuple[str | None, str | None] = (None, None), ignore_paths: tuple[str, ...] = (),
                 names: _ChannelNames | None = None):
        self.la, self.lb = la, lb
        self.anchors = anchors
        self.tolerances = tolerances
        self.ignore = ignore
        self.ignore_paths = ignore_paths
        self.names = names
        self.out: list[Difference] = []

    def add(self, path, kind, a, b, message, time=None, stats=None):
        self.out.append(Difference(str(path), time, kind, a, b, message, stats))

    def eq(self, a, b, path="/"):
        ok, detail, _ = self.compare(a, b, path)
        return ok, detail

    def compare(self, a, b, path="/"):
        """``(equal, detail, stats)`` with the tolerances of ``path``."""
        a, b = _relative_assets(a, self.anchors[0]), _relative_assets(b, self.anchors[1])
        rtol, atol = self.tolerances.for_path(str(path))
        return _compare(a, b, rtol, atol)

    def with_channel(self, path, value, stats, message):
        """``(stats, message)`` with the name of the channel at ``stats["index"][0]`` when the attribute's
        array elements are named (same count): ``stats["channel"]``, and ``at (4,) [jawOpen]`` in the text."""
        if stats is None:
            return None, message
        stats = dict(stats)
        stats["channel"] = None
        idx = stats.get("index") or ()
        if idx and self.names is not None:
            names = self.names.get(path)
            length = len(value) if hasattr(value, "__len__") else None
            if names and length == len(names) and 0 <= idx[0] < len(names):
                stats["channel"] = names[idx[0]]
                message = message.replace(f" at {idx} ", f" at {idx} [{names[idx[0]]}] ", 1)
        return stats, message

    def ignored(self, key: str) -> bool:
        return any(fnmatch.fnmatchcase(key, pat) for pat in self.ignore)

    # layer ------------------------------------------------------------------------------------------
    def layer_metadata(self):
        ra, rb = self.la.pseudoRoot, self.lb.pseudoRoot
        keys = (set(ra.ListInfoKeys()) | set(rb.ListInfoKeys())) - _LAYER_SPECIAL
        for key in sorted(keys):
            self.info(ra, rb, key, "/", "layer-metadata", f"layer metadata {key}")
        ca, cb = dict(self.la.customLayerData), dict(self.lb.customLayerData)
        for key in sorted(set(ca) | set(cb)):
            if self.ignored(key):
                continue
            if key not in cb:
                self.add("/", "layer-metadata", ca[key], None, f"customLayerData[{key!r}] only in a")
            elif key not in ca:
                self.add("/", "layer-metadata", None, cb[key], f"customLayerData[{key!r}] only in b")
            else:
                ok, detail = self.eq(ca[key], cb[key])
                if not ok:
                    self.add("/", "layer-metadata", ca[key], cb[key], f"customLayerData[{key!r}]: {detail}")
        sa = list(zip(self.la.subLayerPaths, self.la.subLayerOffsets))
        sb = list(zip(self.lb.subLayerPaths, self.lb.subLayerOffsets))
        fa = [(p, o.offset, o.scale) for p, o in sa]
        fb = [(p, o.offset, o.scale) for p, o in sb]
        if fa != fb:
            self.add("/", "sublayers", fa, fb, f"subLayers {_sublayers(fa)} != {_sublayers(fb)}")

    def info(self, sa, sb, key, path, kind, label):
        ha, hb = sa.HasInfo(key), sb.HasInfo(key)
        if not ha and not hb:
            return
        va = sa.GetInfo(key) if ha else None
        vb = sb.GetInfo(key) if hb else None
        if ha != hb:
            self.add(path, kind, va, vb, f"{label} only in {'a' if ha else 'b'}: {_short(va if ha else vb)}")
            return
        ok, detail, stats = self.compare(va, vb, path)
        if not ok:
            if key == "default":
                stats, detail = self.with_channel(path, va, stats, detail)
            self.add(path, kind, va, vb, f"{label}: {detail}", stats=stats)

    # prims ------------------------------------------------------------------------------------------
    def prims(self):
        pa, pb = _prim_specs(self.la), _prim_specs(self.lb)
        for path in sorted(set(pa) | set(pb)):
            if self.ignore_paths and path_ignored(path, self.ignore_paths):
                continue
            in_a, in_b = path in pa, path in pb
            if in_a and in_b:
                self.prim(path, pa[path], pb[path])
                continue
            spec = pa[path] if in_a else pb[path]
            parent = str(spec.path.GetParentPath())
            if parent != "/" and parent not in (pb if in_a else pa):
                continue  # an ancestor is already reported missing
            kind = "prim-removed" if in_a else "prim-added"
            what = f"{spec.specifier.displayName.lower()} {spec.typeName or '(untyped)'}"
            self.add(path, kind, what if in_a else None, None if in_a else what,
                     f"prim ({what}) only in {'a' if in_a else 'b'}")

    def prim(self, path, a: Sdf.PrimSpec, b: Sdf.PrimSpec):
        if a.specifier != b.specifier:
            self.add(path, "specifier", a.specifier, b.specifier,
                     f"specifier {a.specifier.displayName} != {b.specifier.displayName}")
        if a.typeName != b.typeName:
            self.add(path, "prim-type", a.typeName, b.typeName, f"type {a.typeName!r} != {b.typeName!r}")
        apis_a, apis_b = _api_items(a), _api_items(b)
        if apis_a != apis_b:
            self.add(path, "applied-schemas", apis_a, apis_b, f"apiSchemas {list(apis_a)} != {list(apis_b)}")
        keys = (set(a.ListInfoKeys()) | set(b.ListInfoKeys())) - _PRIM_SPECIAL
        for key in sorted(keys):
            self.info(a, b, key, path, "prim-metadata", f"metadata {key}")
        props_a = {p.name: p for p in a.properties}
        props_b = {p.name: p for p in b.properties}
        for name in sorted(set(props_a) | set(props_b)):
            ppath = f"{path}.{name}"
            if name not in props_b:
                self.add(ppath, "property-removed", _prop_desc(props_a[name]), None,
                         f"property ({_prop_desc(props_a[name])}) only in a")
            elif name not in props_a:
                self.add(ppath, "property-added", None, _prop_desc(props_b[name]),
                         f"property ({_prop_desc(props_b[name])}) only in b")
            else:
                self.prop(ppath, props_a[name], props_b[name])

    # properties -------------------------------------------------------------------------------------
    def prop(self, path, a: Sdf.PropertySpec, b: Sdf.PropertySpec):
        is_attr_a, is_attr_b = isinstance(a, Sdf.AttributeSpec), isinstance(b, Sdf.AttributeSpec)
        if is_attr_a != is_attr_b:
            self.add(path, "property-type", _prop_desc(a), _prop_desc(b), f"{_prop_desc(a)} != {_prop_desc(b)}")
            return
        special = _ATTR_SPECIAL if is_attr_a else _REL_SPECIAL
        keys = (set(a.ListInfoKeys()) | set(b.ListInfoKeys())) - special
        for key in sorted(keys):
            self.info(a, b, key, path, "property-metadata", f"metadata {key}")
        if not is_attr_a:
            ta, tb = _list_op(a, "targetPaths"), _list_op(b, "targetPaths")
            if ta != tb:
                self.add(path, "targets", ta, tb, f"targets {_fmt_op(ta)} != {_fmt_op(tb)}")
            return
        if a.typeName != b.typeName:
            self.add(path, "property-type", str(a.typeName), str(b.typeName),
                     f"value type {a.typeName} != {b.typeName}")
        ca, cb = _list_op(a, "connectionPaths"), _list_op(b, "connectionPaths")
        if ca != cb:
            self.add(path, "connections", ca, cb, f"connections {_fmt_op(ca)} != {_fmt_op(cb)}")
        self.info(a, b, "default", path, "default", "default value")
        self.samples(path)

    def samples(self, path):
        spath = Sdf.Path(path)
        ta = self.la.ListTimeSamplesForPath(spath)
        tb = self.lb.ListTimeSamplesForPath(spath)
        if not ta and not tb:
            return
        found = []  # (kind, a, b, message, time, stats, position among the times of a and b)
        i = j = n = 0
        while i < len(ta) or j < len(tb):
            if j >= len(tb) or (i < len(ta) and ta[i] < tb[j] - _tol(ta[i])):
                va = self.la.QueryTimeSample(spath, ta[i])
                found.append(("sample-removed", va, None, f"time sample only in a: {_short(va)}", ta[i], None, n))
                i += 1
            elif i >= len(ta) or tb[j] < ta[i] - _tol(tb[j]):
                vb = self.lb.QueryTimeSample(spath, tb[j])
                found.append(("sample-added", None, vb, f"time sample only in b: {_short(vb)}", tb[j], None, n))
                j += 1
            else:
                va = self.la.QueryTimeSample(spath, ta[i])
                vb = self.lb.QueryTimeSample(spath, tb[j])
                ok, detail, stats = self.compare(va, vb, path)
                if not ok:
                    stats, detail = self.with_channel(path, va, stats, detail)
                    found.append(("sample-value", va, vb, detail, ta[i], stats, n))
                i += 1
                j += 1
            n += 1
        for kind, va, vb, message, time, stats, position in found:
            stats = dict(stats or {}, samples_total=n, sample_index=position)
            self.add(path, kind, va, vb, message, time, stats)


def _tol(t: float) -> float:
    return _TIME_TOL * max(1.0, abs(t))


def _sublayers(items) -> str:
    return "[" + ", ".join(p + (f" (offset={o:g}, scale={s:g})" if (o, s) != (0.0, 1.0) else "")
                           for p, o, s in items) + "]"


def _api_items(spec: Sdf.PrimSpec) -> tuple:
    if not spec.HasInfo("apiSchemas"):
        return ()
    op = spec.GetInfo("apiSchemas")
    if op.isExplicit:
        return ("explicit", tuple(op.explicitItems))
    return tuple((name, tuple(getattr(op, name))) for name in
                 ("prependedItems", "appendedItems", "deletedItems") if getattr(op, name))


def _list_op(spec: Sdf.PropertySpec, key: str) -> tuple:
    if not spec.HasInfo(key):
        return ()
    op = spec.GetInfo(key)
    if op.isExplicit:
        return ("explicit", tuple(str(p) for p in op.explicitItems))
    return tuple((name, tuple(str(p) for p in getattr(op, name))) for name in
                 ("prependedItems", "appendedItems", "deletedItems", "addedItems", "orderedItems")
                 if getattr(op, name))


def _fmt_op(op: tuple) -> str:
    if not op:
        return "(none)"
    if op[0] == "explicit":
        return "[" + ", ".join(op[1]) + "]"
    return "; ".join(f"{name.replace('Items', '')} [{', '.join(items)}]" for name, items in op)


def _prop_desc(spec: Sdf.PropertySpec) -> str:
    if isinstance(spec, Sdf.AttributeSpec):
        return f"attribute {spec.typeName}"
    return "relationship"


def diff_layers(a, b, *, rtol: float = 1e-6, atol: float = 1e-9, composed: bool = False,
                ignore_keys: Iterable[str] | None = None, ignore: Iterable[str] | None = None,
                ignore_paths: Iterable[str] = (), tolerances: Tolerances | Mapping | None = None,
                ) -> list[Difference]:
    """Differences between ``a`` and ``b`` (file paths, ``Sdf.Layer`` or ``Usd.Stage``), stably ordered.

    ``composed=False`` compares the layers as authored (a stage means its root layer); ``composed=True``
    compares the flattened composed stages. ``ignore_keys`` (or its alias ``ignore``): customLayerData keys
    (fnmatch patterns) left out, by default :data:`DEFAULT_IGNORED`. ``ignore_paths``: prim-path globs
    (fnmatch, e.g. ``"/Actor/*Cleaned*"``); a matching prim, its properties and its descendants are left out
    (:func:`path_ignored`). ``tolerances``: per-attribute tolerances, a :class:`Tolerances` or a mapping in
    the TOML file's shape (``{"default": {...}, "attribute": [{"path": ..., "atol": ...}]}``); ``rtol`` and
    ``atol`` are the defaults where it gives none. Missing or non-USD files raise InputError naming the file.
    """
    if not (math.isfinite(rtol) and rtol >= 0 and math.isfinite(atol) and atol >= 0):
        raise ValueError(f"rtol/atol: expected finite non-negative tolerances, got rtol={rtol}, atol={atol}")
    if ignore_keys is not None and ignore is not None:
        raise TypeError("diff_layers: pass ignore_keys or its alias ignore, not both")
    keys = tuple(DEFAULT_IGNORED if ignore_keys is None and ignore is None else
                 (ignore_keys if ignore_keys is not None else ignore))
    if isinstance(ignore_paths, str):
        ignore_paths = (ignore_paths,)
    if tolerances is None:
        tols = Tolerances(float(rtol), float(atol))
    elif isinstance(tolerances, Tolerances):
        tols = tolerances
    elif isinstance(tolerances, Mapping):
        tols = Tolerances.from_mapping(tolerances, rtol=float(rtol), atol=float(atol))
    else:
        raise TypeError(f"tolerances: expected Tolerances or a mapping, got {type(tolerances).__name__}")
    la, anchor_a = _as_layer(a, composed)
    lb, anchor_b = _as_layer(b, composed)
    differ = _Differ(la, lb, tols, keys, (anchor_a, anchor_b), tuple(ignore_paths),
                     _ChannelNames(la, lb, (_folder(a), _folder(b))))
    differ.layer_metadata()
    differ.prims()
    result = sorted(differ.out, key=Difference.sort_key)
    _log.debug("%d differences between %s and %s", len(result), _name(a), _name(b))
    return result


class _ChannelNames:
    """Channel names of an attribute's array elements, looked up once per property path: the attribute's
    ``customData.names``; for ``blendShapeWeights`` the prim's ``blendShapes``; for ``points`` the prim's
    ``mocap:markerNames`` -- in layer a, then layer b. A generated layer (``usdretarget:generated``) that does
    not hold them itself -- an ``over`` of the character's animation -- is looked up in the composed shot it
    was generated from (``customLayerData["usdretarget:shot"]``, relative to the layer), when that opens."""

    _BY_NAME = {"blendShapeWeights": "blendShapes", "points": "mocap:markerNames"}

    def __init__(self, la: Sdf.Layer, lb: Sdf.Layer, folders: tuple[str | None, str | None] = (None, None)):
        self.layers = (la, lb)
        self.folders = folders
        self.cache: dict[str, list[str] | None] = {}
        self.stages: list | None = None

    def get(self, path: str) -> list[str] | None:
        if path not in self.cache:
            self.cache[path] = self._lookup(path)
        return self.cache[path]

    def _lookup(self, path: str) -> list[str] | None:
        spath = Sdf.Path(path)
        if not spath.IsPropertyPath():
            return None
        sibling = self._BY_NAME.get(spath.name)
        for layer in self.layers:
            names = _names_in_layer(layer, spath, sibling)
            if names:
                return names
        for stage in self._shot_stages():
            prim = stage.GetPrimAtPath(spath.GetPrimPath())
            if not prim:
                continue
            attr = prim.GetAttribute(spath.name)
            names = attr.GetCustomDataByKey("names") if attr else None
            if not names and sibling and prim.GetAttribute(sibling):
                names = prim.GetAttribute(sibling).Get()
            if names:
                return [str(n) for n in names]
        return None

    def _shot_stages(self) -> list:
        if self.stages is None:
            self.stages = []
            seen = set()
            for layer, folder in zip(self.layers, self.folders):
                data = layer.customLayerData
                shot = data.get("usdretarget:shot")
                if not data.get("usdretarget:generated") or not isinstance(shot, str) or folder is None:
                    continue
                where = os.path.normpath(os.path.join(folder, shot))
                if where in seen or not os.path.isfile(where):
                    continue
                seen.add(where)
                try:
                    self.stages.append(Usd.Stage.Open(where, Usd.Stage.LoadAll))
                except Exception:  # noqa: BLE001 - names are a convenience; a broken shot only loses them
                    _log.debug("channel names: cannot open %s", where)
        return self.stages


def _names_in_layer(layer: Sdf.Layer, spath: Sdf.Path, sibling: str | None) -> list[str] | None:
    attr = layer.GetAttributeAtPath(spath)
    if attr is not None and attr.customData and "names" in attr.customData:
        names = attr.customData["names"]
        if names:
            return [str(n) for n in names]
    if sibling:
        other = layer.GetAttributeAtPath(spath.GetPrimPath().AppendProperty(sibling))
        if other is not None and other.HasInfo("default") and other.default:
            return [str(n) for n in other.default]
    return None


def diff_stages(a, b, **kwargs) -> list[Difference]:
    """``diff_layers(a, b, composed=True, ...)``: compare composed stages (paths or ``Usd.Stage``)."""
    return diff_layers(a, b, composed=True, **kwargs)


def _folder(item) -> str | None:
    """The folder of an input's file (None for an in-memory layer or stage)."""
    if isinstance(item, Usd.Stage):
        item = item.GetRootLayer()
    if isinstance(item, Sdf.Layer):
        return os.path.dirname(item.realPath) if item.realPath else None
    return os.path.dirname(os.path.abspath(os.fspath(item)))


def _name(item) -> str:
    if isinstance(item, Usd.Stage):
        return item.GetRootLayer().identifier
    if isinstance(item, Sdf.Layer):
        return item.identifier
    return os.fspath(item)
