"""Trained models as USD: a self-contained model layer holding one ``RetargetModel`` prim.

The prim (the layer's default prim, ``/Model`` unless told otherwise) carries plain attributes, so the file
reads without the usdretarget plugin:

==========================================  ==========  ===================================================
``retarget:model:formatVersion``            int         layout version of this codec (:data:`MODEL_FORMAT_VERSION`)
``retarget:model:inputHash``                string      sha256 (hex) of the training inputs
``retarget:model:metersPerUnit``            double      unit of the marker data the model was trained on
``retarget:model:sourceNames``              token[]     marker (source) names, in model column order
``retarget:model:targetNames``              token[]     parameter (target) names, in model column order
``retarget:model:keys``                     string[]    keys of the array dictionary, in order
``retarget:model:data:<key>``               typed       one entry of the dictionary (see below)
``retarget:model:data:<key>:shape``         int64[]     array shape (array entries only)
==========================================  ==========  ===================================================

Codec for the entries of ``Retargeter.to_arrays()`` (any flat ``dict[str, value]`` works): numeric and
bool ``np.ndarray`` -> flattened typed array (``double[]`` for float64, ``float[]``, ``half[]``, ``int64[]``,
``int[]``, ``uint[]``, ``uint64[]``, ``uchar[]``, ``bool[]``) plus a shape attribute; numpy string arrays ->
``string[]`` plus shape; ``str`` -> ``string``; ``float`` -> ``double``; ``int`` -> ``int64``; ``bool``
-> ``bool``; numpy scalars and lists/tuples of ``str`` and ``None`` too. Each data attribute's customData
(``usdretarget = {key, kind, dtype}``) records the original key, kind and numpy dtype, so reading gives back equal values of the same types
(float64 bit-exact, in ``.usdc`` and ``.usda`` alike). Attribute names are the key with characters
outside ``[A-Za-z0-9_]`` replaced by ``_``.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pxr import Sdf, Vt

from usdretarget.errors import InputError
from usdretarget.usd.output import _provenance_value as _plain
from usdretarget.usd.output import atomic_export, open_layer
from usdretarget.usd.safe_files import USD_SUFFIXES, check_replaceable

__all__ = [
    "MODEL_FORMAT_VERSION",
    "MODEL_TYPE",
    "MODEL_LAYER_KEY",
    "ModelMetadata",
    "write_model_layer",
    "read_model_layer",
    "retargeter_from_arrays",
    "check_model_layer_file",
    "load_retargeter",
    "save_retargeter",
    "check_units",
    "match_names",
    "input_hash_of",
    "is_model_layer",
]

_log = logging.getLogger("usdretarget.usd.model_io")

MODEL_FORMAT_VERSION = 1
MODEL_TYPE = "RetargetModel"
#: customLayerData key marking a model layer (a legitimate input, unlike generated output layers).
MODEL_LAYER_KEY = "usdretarget:model"

_NS = "retarget:model:"
_DATA = _NS + "data:"
_CD = "usdretarget"  # customData dictionary of each data attribute: {key, kind, dtype}

# numpy dtype -> (Sdf array type, Vt array class)
_ARRAY_TYPES = {
    np.dtype(np.float64): (Sdf.ValueTypeNames.DoubleArray, Vt.DoubleArray),
    np.dtype(np.float32): (Sdf.ValueTypeNames.FloatArray, Vt.FloatArray),
    np.dtype(np.float16): (Sdf.ValueTypeNames.HalfArray, Vt.HalfArray),
    np.dtype(np.int64): (Sdf.ValueTypeNames.Int64Array, Vt.Int64Array),
    np.dtype(np.int32): (Sdf.ValueTypeNames.IntArray, Vt.IntArray),
    np.dtype(np.int16): (Sdf.ValueTypeNames.IntArray, Vt.IntArray),
    np.dtype(np.int8): (Sdf.ValueTypeNames.IntArray, Vt.IntArray),
    np.dtype(np.uint64): (Sdf.ValueTypeNames.UInt64Array, Vt.UInt64Array),
    np.dtype(np.uint32): (Sdf.ValueTypeNames.UIntArray, Vt.UIntArray),
    np.dtype(np.uint16): (Sdf.ValueTypeNames.UIntArray, Vt.UIntArray),
    np.dtype(np.uint8): (Sdf.ValueTypeNames.UCharArray, Vt.UCharArray),
    np.dtype(np.bool_): (Sdf.ValueTypeNames.BoolArray, Vt.BoolArray),
}
_STORED = {Vt.IntArray: np.dtype(np.int32), Vt.UIntArray: np.dtype(np.uint32)}
_SCALAR_TYPES = {
    "float": Sdf.ValueTypeNames.Double,
    "int": Sdf.ValueTypeNames.Int64,
    "bool": Sdf.ValueTypeNames.Bool,
    "str": Sdf.ValueTypeNames.String,
    "none": Sdf.ValueTypeNames.String,
}


@dataclass(frozen=True)
class ModelMetadata:
    """What a model layer says about itself (everything but the arrays)."""

    path: str
    prim_path: str
    format_version: int
    input_hash: str
    source_names: tuple[str, ...]
    target_names: tuple[str, ...]
    meters_per_unit: float
    usdretarget_version: str = ""
    extra: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------- hash
def input_hash_of(*items) -> str:
    """sha256 (hex) of training inputs: arrays (dtype, shape, bytes), str/bytes, numbers, files (content),
    and lists/tuples/dicts of those (dicts in key order). Equal inputs give equal hashes across runs."""
    h = hashlib.sha256()

    def feed(obj) -> None:
        if isinstance(obj, np.ndarray):
            arr = np.ascontiguousarray(obj)
            h.update(f"nd:{arr.dtype.str}:{arr.shape}:".encode())
            h.update(arr.tobytes() if arr.dtype.kind != "O" else repr(arr.tolist()).encode())
        elif isinstance(obj, Path):
            h.update(b"file:")
            with open(obj, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    h.update(chunk)
        elif isinstance(obj, (bytes, bytearray)):
            h.update(b"b:" + bytes(obj))
        elif isinstance(obj, str):
            h.update(f"s:{len(obj)}:{obj}".encode())
        elif isinstance(obj, Mapping):
            h.update(b"{")
            for key in sorted(obj, key=str):
                feed(str(key))
                feed(obj[key])
            h.update(b"}")
        elif isinstance(obj, (list, tuple)):
            h.update(f"[{len(obj)}:".encode())
            for item in obj:
                feed(item)
            h.update(b"]")
        elif obj is None or isinstance(obj, (bool, int, float, np.generic)):
            h.update(f"v:{type(obj).__name__}:{obj!r}".encode())
        else:
            raise ValueError(f"input_hash_of: cannot hash a {type(obj).__name__}")

    for item in items:
        feed(item)
    return h.hexdigest()


# --------------------------------------------------------------------------------------------- codec
def _attr_name(key: str, used: set[str]) -> str:
    base = re.sub(r"[^A-Za-z0-9_]", "_", key) or "_"
    if base[0].isdigit():
        base = "_" + base
    name, n = base, 1
    while name in used:
        n += 1
        name = f"{base}_{n}"
    used.add(name)
    return name


def _encode(key: str, value):
    """-> (kind, dtype str, Sdf type, Vt value, shape or None)."""
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "US" or (value.dtype.kind == "O" and all(isinstance(v, str) for v in value.flat)):
            flat = [str(v) if not isinstance(v, bytes) else v.decode() for v in value.ravel().tolist()]
            return "string_array", value.dtype.str, Sdf.ValueTypeNames.StringArray, Vt.StringArray(flat), value.shape
        dtype = value.dtype.newbyteorder("=") if value.dtype.byteorder not in "=|" else value.dtype
        if dtype not in _ARRAY_TYPES:
            raise ValueError(f"arrays[{key!r}]: unsupported array dtype {value.dtype}")
        sdf_type, vt_type = _ARRAY_TYPES[dtype]
        target = _STORED.get(vt_type, dtype)  # int8/int16 widen to int32, uint16 to uint32
        flat = np.ascontiguousarray(value.ravel(), dtype=target)
        return "array", value.dtype.str, sdf_type, vt_type.FromNumpy(flat), value.shape
    if isinstance(value, np.generic):
        if value.dtype.kind in "US":
            return "npstr", value.dtype.str, Sdf.ValueTypeNames.String, str(value), None
        dtype = value.dtype
        if dtype not in _ARRAY_TYPES:
            raise ValueError(f"arrays[{key!r}]: unsupported numpy scalar type {dtype}")
        sdf_type, vt_type = _ARRAY_TYPES[dtype]
        target = _STORED.get(vt_type, dtype)
        return "npscalar", dtype.str, sdf_type, vt_type.FromNumpy(np.array([value], dtype=target)), None
    if value is None:
        return "none", "", _SCALAR_TYPES["none"], "", None
    if isinstance(value, bool):
        return "bool", "", _SCALAR_TYPES["bool"], value, None
    if isinstance(value, int):
        if not -(2**63) <= value < 2**63:
            raise ValueError(f"arrays[{key!r}]: integer {value} does not fit in int64")
        return "int", "", _SCALAR_TYPES["int"], value, None
    if isinstance(value, float):
        return "float", "", _SCALAR_TYPES["float"], value, None
    if isinstance(value, str):
        return "str", "", _SCALAR_TYPES["str"], value, None
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        kind = "str_list" if isinstance(value, list) else "str_tuple"
        return kind, "", Sdf.ValueTypeNames.StringArray, Vt.StringArray(list(value)), None
    raise ValueError(
        f"arrays[{key!r}]: unsupported value type {type(value).__name__} "
        "(expected np.ndarray, float, int, bool, str, None or a list of str)"
    )


def _decode(where: str, kind: str, dtype: str, value, shape):
    try:
        if kind == "array":
            arr = np.array(value)  # copy out of the Vt buffer
            return arr.astype(np.dtype(dtype), copy=False).reshape(shape)
        if kind == "string_array":
            return np.array(list(value), dtype=np.dtype(dtype)).reshape(shape)
        if kind == "npscalar":
            return np.array(value).astype(np.dtype(dtype))[0]
        if kind == "npstr":
            return np.array(value, dtype=np.dtype(dtype))[()]
        if kind == "none":
            return None
        if kind == "bool":
            return bool(value)
        if kind == "int":
            return int(value)
        if kind == "float":
            return float(value)
        if kind == "str":
            return str(value)
        if kind == "str_list":
            return [str(v) for v in value]
        if kind == "str_tuple":
            return tuple(str(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: cannot decode a {kind} value ({exc})") from None
    raise InputError(f"{where}: unknown value kind {kind!r}")


# --------------------------------------------------------------------------------------------- write
def _names(arg: str, names) -> list[str]:
    if names is None:
        return []
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{arg}: expected a sequence of str")
    return list(names)


def _uniform(prim: Sdf.PrimSpec, name: str, sdf_type, value, custom: dict | None = None) -> Sdf.AttributeSpec:
    attr = Sdf.AttributeSpec(prim, name, sdf_type, Sdf.VariabilityUniform)
    attr.default = value
    if custom:
        attr.customData = custom
    return attr


def is_model_layer(layer: Sdf.Layer) -> bool:
    """True when the layer is stamped as a usdretarget model layer."""
    return bool(layer.customLayerData.get(MODEL_LAYER_KEY, False))


def _check_write_args(dest: Path, arrays, input_hash, meters_per_unit, prim_name, up_axis) -> float:
    """ValueError for an argument of :func:`write_model_layer` that cannot be written; returns metersPerUnit."""
    if dest.suffix not in USD_SUFFIXES:
        raise ValueError(f"path: model layer must end in .usdc, .usda or .usd, got {dest.name!r}")
    if not isinstance(arrays, Mapping) or not arrays:
        raise ValueError("arrays: expected a non-empty dict of model arrays")
    if not isinstance(input_hash, str) or not input_hash:
        raise ValueError("input_hash: expected a non-empty str (sha256 hex of the training inputs)")
    mpu = float(meters_per_unit)
    if not math.isfinite(mpu) or mpu <= 0:
        raise ValueError(f"meters_per_unit: expected a positive finite number, got {meters_per_unit!r}")
    if not Sdf.Path.IsValidIdentifier(prim_name):
        raise ValueError(f"prim_name: {prim_name!r} is not a valid prim name")
    if up_axis not in ("Y", "Z"):
        raise ValueError(f"up_axis: expected 'Y' or 'Z', got {up_axis!r}")
    return mpu


def _model_layer(dest: Path, encoded, *, input_hash, src, tgt, mpu, prim_name, up_axis, extra) -> Sdf.Layer:
    """The anonymous model layer: metadata, stamp, the RetargetModel prim with header and encoded entries."""
    from usdretarget import __version__

    layer = Sdf.Layer.CreateAnonymous("model" + dest.suffix)
    with Sdf.ChangeBlock():
        layer.defaultPrim = prim_name
        layer.pseudoRoot.SetInfo("metersPerUnit", mpu)
        layer.pseudoRoot.SetInfo("upAxis", up_axis)
        custom = {MODEL_LAYER_KEY: True, "usdretarget:version": __version__}
        for k, v in (extra or {}).items():
            name = k if str(k).startswith("usdretarget:") else f"usdretarget:{k}"
            custom[name] = _plain(str(k), v, dest.parent)
        layer.customLayerData = custom
        layer.documentation = "usdretarget trained model (read with usdretarget.usd.model_io.read_model_layer)"
        prim = Sdf.PrimSpec(layer, prim_name, Sdf.SpecifierDef, MODEL_TYPE)
        _uniform(prim, _NS + "formatVersion", Sdf.ValueTypeNames.Int, MODEL_FORMAT_VERSION)
        _uniform(prim, _NS + "inputHash", Sdf.ValueTypeNames.String, input_hash)
        _uniform(prim, _NS + "metersPerUnit", Sdf.ValueTypeNames.Double, mpu)
        _uniform(prim, _NS + "sourceNames", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(src))
        _uniform(prim, _NS + "targetNames", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray(tgt))
        _uniform(prim, _NS + "keys", Sdf.ValueTypeNames.StringArray, Vt.StringArray([e[0] for e in encoded]))
        for key, name, kind, dtype, sdf_type, value, shape in encoded:
            _uniform(prim, _DATA + name, sdf_type, value, {_CD: {"key": key, "kind": kind, "dtype": dtype}})
            if shape is not None:
                _uniform(prim, _DATA + name + ":shape", Sdf.ValueTypeNames.Int64Array,
                         Vt.Int64Array([int(s) for s in shape]))
    return layer


def write_model_layer(
    path: str | os.PathLike,
    arrays: Mapping,
    *,
    input_hash: str,
    source_names: Sequence[str] | None,
    target_names: Sequence[str] | None,
    meters_per_unit: float,
    prim_name: str = "Model",
    up_axis: str = "Y",
    extra: Mapping | None = None,
    force: bool = False,
) -> Path:
    """Write a model layer (``.usdc`` compact, ``.usda`` readable) atomically; returns its path.

    ``arrays``: flat dict (``Retargeter.to_arrays()``); ``input_hash``: sha256 hex of the training inputs
    (:func:`input_hash_of`); ``source_names``/``target_names``: marker and parameter names in column order;
    ``meters_per_unit``: unit of the training markers; ``up_axis``: authored as layer metadata (Y is USD's
    fallback); ``extra``: plain values stored in ``customLayerData`` under ``usdretarget:<key>``.
    An existing file at ``path`` that is read-only, unreadable or not a usdretarget model layer is never
    overwritten (InputError, :func:`check_model_layer_file`); ``force`` lifts the last two.
    """
    dest = Path(path)
    mpu = _check_write_args(dest, arrays, input_hash, meters_per_unit, prim_name, up_axis)
    src = _names("source_names", source_names)
    tgt = _names("target_names", target_names)
    check_replaceable(dest, owned=is_model_layer, what="a usdretarget model layer", force=force,
                      remedy="rerun with --force to retrain and replace it")
    encoded = []
    used: set[str] = set()
    for key, value in arrays.items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"arrays: keys must be non-empty str, got {key!r}")
        encoded.append((key, _attr_name(key, used), *_encode(key, value)))
    layer = _model_layer(dest, encoded, input_hash=input_hash, src=src, tgt=tgt, mpu=mpu, prim_name=prim_name,
                         up_axis=up_axis, extra=extra)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        (written,) = atomic_export([(layer, dest)])
    except OSError as exc:
        raise InputError(f"{dest}: cannot write the model layer ({exc})") from None
    _log.debug("wrote model layer %s (%d entries)", written, len(encoded))  # a run logs the final name on publish
    return written


# ---------------------------------------------------------------------------------------------- read
def _get(prim: Sdf.PrimSpec, where: str, name: str, sdf_type=None):
    attr = prim.attributes.get(name)
    if attr is None:
        raise InputError(f"{where}.{name}: attribute missing")
    if sdf_type is not None and attr.typeName != sdf_type:
        raise InputError(f"{where}.{name}: expected type {sdf_type}, found {attr.typeName}")
    if not attr.HasDefaultValue():
        raise InputError(f"{where}.{name}: attribute has no value")
    return attr, attr.default


def _model_prim(layer: Sdf.Layer, path: str, prim_path: str | None) -> tuple[Sdf.PrimSpec, str]:
    """The RetargetModel prim spec (``prim_path``, else the default prim, else the first root model prim)."""
    if prim_path is None:
        if layer.defaultPrim:
            prim_path = "/" + layer.defaultPrim
        else:
            candidates = [p for p in layer.rootPrims if p.typeName == MODEL_TYPE]
            if not candidates:
                raise InputError(f"{path}: no {MODEL_TYPE} prim (no defaultPrim and no root {MODEL_TYPE} prim)")
            prim_path = str(candidates[0].path)
    prim = layer.GetPrimAtPath(prim_path)
    if prim is None:
        raise InputError(f"{path}: model prim {prim_path} not found")
    if prim.typeName != MODEL_TYPE:
        raise InputError(f"{path}:{prim_path}: expected a {MODEL_TYPE} prim, found type {prim.typeName or '(none)'!r}")
    return prim, prim_path


def _read_header(prim: Sdf.PrimSpec, where: str) -> dict:
    """formatVersion (checked), inputHash, metersPerUnit, sourceNames, targetNames, keys of a model prim."""
    _, version = _get(prim, where, _NS + "formatVersion", Sdf.ValueTypeNames.Int)
    if version > MODEL_FORMAT_VERSION or version < 1:
        raise InputError(
            f"{where}: model format version {version} is not supported (this usdretarget reads "
            f"1..{MODEL_FORMAT_VERSION}); upgrade usdretarget or retrain"
        )
    header = {"formatVersion": int(version)}
    for name, sdf_type in (("inputHash", Sdf.ValueTypeNames.String), ("metersPerUnit", Sdf.ValueTypeNames.Double),
                           ("sourceNames", Sdf.ValueTypeNames.TokenArray),
                           ("targetNames", Sdf.ValueTypeNames.TokenArray), ("keys", Sdf.ValueTypeNames.StringArray)):
        header[name] = _get(prim, where, _NS + name, sdf_type)[1]
    return header


def _data_attributes(prim: Sdf.PrimSpec) -> dict[str, Sdf.AttributeSpec]:
    """Data attributes of a model prim by the dictionary key their customData records."""
    by_key: dict[str, Sdf.AttributeSpec] = {}
    for attr in prim.attributes:
        if attr.name.startswith(_DATA) and not attr.name.endswith(":shape"):
            key = dict(attr.customData.get(_CD) or {}).get("key")
            if isinstance(key, str):
                by_key[key] = attr
    return by_key


def _expected_type(kind: str, dtype: str):
    """The Sdf value type a data attribute of that codec kind and numpy dtype must have (None: no valid type)."""
    if kind in ("array", "npscalar"):
        return _ARRAY_TYPES.get(np.dtype(dtype), (None,))[0] if dtype else None
    if kind in ("string_array", "str_list", "str_tuple"):
        return Sdf.ValueTypeNames.StringArray
    if kind == "npstr":
        return Sdf.ValueTypeNames.String
    return _SCALAR_TYPES.get(kind)


def _read_entry(prim: Sdf.PrimSpec, where: str, attr: Sdf.AttributeSpec):
    """One dictionary value from its data attribute (codec from customData, shape from ``<name>:shape``)."""
    codec = dict(attr.customData.get(_CD) or {})
    kind, dtype = codec.get("kind"), codec.get("dtype", "")
    if not isinstance(kind, str) or not isinstance(dtype, str):
        raise InputError(f"{where}.{attr.name}: customData {_CD}.kind/dtype missing")
    if dtype:
        try:
            np.dtype(dtype)
        except TypeError:
            raise InputError(f"{where}.{attr.name}: customData dtype {dtype!r} is not a numpy dtype") from None
    expected = _expected_type(kind, dtype)
    if expected is None or attr.typeName != expected:
        raise InputError(f"{where}.{attr.name}: type {attr.typeName} does not match kind {kind!r} dtype {dtype!r}")
    _, value = _get(prim, where, attr.name)
    shape = None
    if kind in ("array", "string_array"):
        _, shape_value = _get(prim, where, attr.name + ":shape", Sdf.ValueTypeNames.Int64Array)
        shape = tuple(int(s) for s in shape_value)
        if len(value) != int(np.prod(shape, dtype=np.int64)):
            raise InputError(f"{where}.{attr.name}: {len(value)} values do not fill shape {shape}")
    return _decode(f"{where}.{attr.name}", kind, dtype, value, shape)


def read_model_layer(path: str | os.PathLike, *, prim_path: str | None = None) -> tuple[dict, ModelMetadata]:
    """Read a model layer -> ``(arrays, metadata)``; arrays equal (same types, bit-exact) to what was written.

    ``prim_path``: the RetargetModel prim (default: the layer's default prim, else its first RetargetModel
    prim). Missing files, non-USD files, a missing prim, missing attributes or wrong value types raise
    InputError naming the file, prim and attribute. The file is read from disk (no stale cached layer).
    """
    path = os.fspath(path)
    layer = open_layer(path, what="model layer")
    prim, prim_path = _model_prim(layer, path, prim_path)
    where = f"{path}:{prim_path}"
    header = _read_header(prim, where)
    by_key = _data_attributes(prim)
    arrays: dict = {}
    for key in header["keys"]:
        attr = by_key.get(key)
        if attr is None:
            raise InputError(f"{where}: data attribute for key {key!r} missing")
        arrays[key] = _read_entry(prim, where, attr)
    custom = dict(layer.customLayerData)
    meta = ModelMetadata(
        path=path,
        prim_path=prim_path,
        format_version=header["formatVersion"],
        input_hash=str(header["inputHash"]),
        source_names=tuple(str(n) for n in header["sourceNames"]),
        target_names=tuple(str(n) for n in header["targetNames"]),
        meters_per_unit=float(header["metersPerUnit"]),
        usdretarget_version=str(custom.pop("usdretarget:version", "")),
        extra={k: v for k, v in custom.items() if k != MODEL_LAYER_KEY},
    )
    return arrays, meta


def check_model_layer_file(path: str | os.PathLike, *, force: bool = False) -> None:
    """Refuse, before any training, a file at a model path that training would have to replace.

    Nothing there, or a layer stamped as a usdretarget model layer: fine (reused when its inputs match, else
    retrained and replaced). A read-only file, an unreadable one (truncated, corrupt, not USD) or a layer that
    is not a usdretarget model layer: InputError saying which and how to regenerate it (``--force``, which
    lifts the last two). Call it before deciding to retrain, so nothing trains only to be refused.
    """
    check_replaceable(path, owned=is_model_layer, what="a usdretarget model layer", force=force,
                      remedy="rerun with --force to retrain and replace it")


# ------------------------------------------------------------------------------------ retargeter glue
def save_retargeter(path, retargeter, *, input_hash: str, meters_per_unit: float, **kwargs) -> Path:
    """``write_model_layer(path, retargeter.to_arrays(), ...)``; the names default to the column names the
    Retargeter was fitted with (``source_names_`` / ``target_names_``, empty when unnamed)."""
    arrays = retargeter.to_arrays()
    for arg, attr in (("source_names", "source_names_"), ("target_names", "target_names_")):
        if kwargs.get(arg) is None:
            kwargs[arg] = getattr(retargeter, attr, None)
    return write_model_layer(path, arrays, input_hash=input_hash, meters_per_unit=meters_per_unit, **kwargs)


def load_retargeter(path, *, meters_per_unit: float | None = None, prim_path: str | None = None,
                    return_metadata: bool = False):
    """A fitted ``Retargeter`` from a model layer (``Retargeter.from_arrays``), identical predictions.

    ``meters_per_unit``: the unit of the markers it will map; a mismatch raises InputError (:func:`check_units`).
    ``return_metadata=True`` returns ``(retargeter, ModelMetadata)``.
    """
    arrays, meta = read_model_layer(path, prim_path=prim_path)
    if meters_per_unit is not None:
        check_units(meta, meters_per_unit)
    retargeter = retargeter_from_arrays(arrays, meta)
    return (retargeter, meta) if return_metadata else retargeter


def retargeter_from_arrays(arrays: Mapping, meta: ModelMetadata):
    """``Retargeter.from_arrays`` of what :func:`read_model_layer` returned; InputError naming the layer when the
    arrays are not a valid model."""
    from usdretarget.model.retargeter import Retargeter

    try:
        return Retargeter.from_arrays(arrays)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{meta.path}:{meta.prim_path}: not a valid Retargeter model ({exc})") from None


def check_units(model_meta: ModelMetadata | Mapping | float, meters_per_unit: float, *, rtol: float = 1e-9,
                what: str = "shot markers") -> None:
    """InputError when the model's unit (metersPerUnit) differs from ``meters_per_unit`` of the data to map."""
    if isinstance(model_meta, ModelMetadata):
        model_mpu, where = model_meta.meters_per_unit, f"{model_meta.path}:{model_meta.prim_path}"
    elif isinstance(model_meta, Mapping):
        model_mpu, where = float(model_meta["meters_per_unit"]), str(model_meta.get("path", "model"))
    else:
        model_mpu, where = float(model_meta), "model"
    mpu = float(meters_per_unit)
    if not math.isfinite(mpu) or mpu <= 0:
        raise InputError(f"{what}: metersPerUnit must be positive and finite, got {meters_per_unit!r}")
    if not math.isclose(model_mpu, mpu, rel_tol=rtol):
        raise InputError(
            f"{where}: model was trained on markers in metersPerUnit={model_mpu:g} but the {what} are in "
            f"metersPerUnit={mpu:g}; convert the markers to the model's unit or retrain"
        )


def match_names(model_names: Sequence[str], available: Sequence[str], *, what: str = "marker",
                source: str = "input") -> np.ndarray:
    """Indices into ``available`` of each of ``model_names`` (markers/parameters matched by name).

    Missing names raise InputError listing them and naming ``source``; duplicates in ``available`` too.
    """
    index: dict[str, int] = {}
    for i, name in enumerate(available):
        if name in index:
            raise InputError(f"{source}: {what} name {name!r} appears more than once")
        index[name] = i
    missing = [n for n in model_names if n not in index]
    if missing:
        shown = ", ".join(repr(n) for n in missing[:10]) + (" ..." if len(missing) > 10 else "")
        raise InputError(f"{source}: {len(missing)} {what}(s) the model needs are missing: {shown}")
    return np.array([index[n] for n in model_names], dtype=np.int64)
