"""Canonical digests for cache keys: sha256 over a canonical JSON of literal values and array bytes."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import PurePath
from typing import Any

import numpy as np


def canonical(value: Any) -> Any:
    """A JSON-ready canonical form of a literal input value (floats by ``repr``, arrays as lists)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return repr(f) if math.isfinite(f) else str(f)
    if isinstance(value, str):
        return value
    if value is None:
        return None
    if isinstance(value, PurePath):
        return str(value)
    if isinstance(value, np.ndarray):
        return [canonical(v) for v in value.tolist()]
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    if hasattr(value, "__len__") and hasattr(value, "__getitem__"):  # Vt arrays
        return [canonical(v) for v in list(value)]
    return str(value)


def sha256_json(obj: Any) -> str:
    """sha256 hex digest of ``obj`` after :func:`canonical`, as sorted compact JSON."""
    text = json.dumps(canonical(obj), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _feed(h: "hashlib._Hash", value: Any, depth: int = 0) -> None:
    if depth > 50:
        raise ValueError("value nests too deeply to digest")
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        h.update(f"nd{arr.dtype.str}{arr.shape}".encode())
        if arr.dtype == object:
            for v in arr.ravel():
                _feed(h, v, depth + 1)
        else:
            h.update(arr.tobytes())
        return
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(f"dc{type(value).__qualname__}".encode())
        for f in dataclasses.fields(value):
            if not f.compare:  # e.g. the file a value was read from: not part of its content
                continue
            h.update(f.name.encode())
            _feed(h, getattr(value, f.name), depth + 1)
        return
    if isinstance(value, dict):
        h.update(b"{")
        for k in sorted(value, key=str):
            h.update(str(k).encode())
            _feed(h, value[k], depth + 1)
        h.update(b"}")
        return
    if isinstance(value, (list, tuple)):
        h.update(f"[{len(value)}".encode())
        for v in value:
            _feed(h, v, depth + 1)
        return
    if isinstance(value, (str, bool, int, float, type(None), np.generic, PurePath)):
        h.update(repr(canonical(value)).encode())
        return
    if hasattr(value, "__dict__"):
        h.update(f"ob{type(value).__qualname__}".encode())
        _feed(h, {k: v for k, v in vars(value).items() if not k.startswith("_")}, depth + 1)
        return
    h.update(repr(value).encode())


def digest(value: Any) -> str:
    """sha256 hex digest of any result value (arrays by bytes, dataclasses field by field)."""
    h = hashlib.sha256()
    _feed(h, value)
    return h.hexdigest()
