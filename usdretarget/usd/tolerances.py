"""Per-attribute float tolerances for :func:`usdretarget.usd.diff.diff_layers`, from a small TOML file.

File format (every key optional; unknown keys are errors)::

    [default]
    rtol = 1e-6
    atol = 1e-9

    [[attribute]]
    path = "/Character/Anim.blendShapeWeights"   # fnmatch glob on the property path
    atol = 1e-4

    [[attribute]]
    path = "*.retarget:stddev"
    atol = 1e-3

A property's tolerance comes from the FIRST ``[[attribute]]`` rule whose ``path`` glob matches its property
path (``/Prim/Path.attr``; case-sensitive fnmatch), in file order; a key the rule leaves out (``rtol`` or
``atol``) comes from ``[default]``. Everything that is not a property (layer and prim metadata) uses
``[default]``. Tolerances are the ``rtol``/``atol`` of ``numpy.isclose``: ``|a - b| <= atol + rtol * |b|``.
"""

from __future__ import annotations

import fnmatch
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass

from usdretarget.errors import InputError

__all__ = ["AttributeTolerance", "Tolerances", "load_tolerances"]

_DEFAULT_KEYS = {"rtol", "atol"}
_RULE_KEYS = {"path", "rtol", "atol"}
_TOP_KEYS = {"default", "attribute"}


@dataclass(frozen=True)
class AttributeTolerance:
    """One ``[[attribute]]`` rule: ``pattern`` (fnmatch glob on property paths), ``rtol``/``atol`` or None
    (then the default's)."""

    pattern: str
    rtol: float | None = None
    atol: float | None = None


@dataclass(frozen=True)
class Tolerances:
    """Default ``rtol``/``atol`` and the ordered per-attribute rules (first match wins)."""

    rtol: float = 1e-6
    atol: float = 1e-9
    rules: tuple[AttributeTolerance, ...] = ()

    def for_path(self, path: str) -> tuple[float, float]:
        """``(rtol, atol)`` for a property path (``/Prim.attr``) or any other path (the defaults)."""
        for rule in self.rules:
            if fnmatch.fnmatchcase(path, rule.pattern):
                return (self.rtol if rule.rtol is None else rule.rtol,
                        self.atol if rule.atol is None else rule.atol)
        return self.rtol, self.atol

    def with_defaults(self, rtol: float, atol: float) -> Tolerances:
        """A copy with other default tolerances, the same rules."""
        return Tolerances(float(rtol), float(atol), self.rules)

    @classmethod
    def from_mapping(cls, data: Mapping, *, source: str = "tolerances", rtol: float = 1e-6,
                     atol: float = 1e-9, text: str | None = None) -> Tolerances:
        """Tolerances from a parsed TOML mapping; ``rtol``/``atol`` are used where ``[default]`` leaves a
        key out. Raises InputError naming ``source``, the offending key and, given the file's ``text``,
        its line."""
        try:
            return cls._from_mapping(data, source, rtol, atol)
        except _KeyError as exc:
            line = _line_of(text, exc.table, exc.nth, exc.key) if text is not None else None
            where = f"{source}, line {line}" if line else source
            raise InputError(f"{where}: {exc.message}") from None

    @classmethod
    def _from_mapping(cls, data, source, rtol, atol) -> Tolerances:
        if not isinstance(data, Mapping):
            raise InputError(f"{source}: expected a table of tolerances, got {type(data).__name__}")
        for key in data:
            if key not in _TOP_KEYS:
                raise _KeyError(None, 0, key, f"unknown key {key!r} (expected [default] and [[attribute]] tables)")
        default = data.get("default", {})
        if not isinstance(default, Mapping):
            raise InputError(f"{source}: 'default' must be a table ([default])")
        for key in default:
            if key not in _DEFAULT_KEYS:
                raise _KeyError("default", 0, key, f"unknown key 'default.{key}' (expected rtol, atol)")
        rtol = _tolerance(default.get("rtol", rtol), ("default", 0, "rtol"), "default.rtol")
        atol = _tolerance(default.get("atol", atol), ("default", 0, "atol"), "default.atol")
        items = data.get("attribute", [])
        if not isinstance(items, list):
            raise InputError(f"{source}: 'attribute' must be an array of tables ([[attribute]])")
        rules = []
        for i, item in enumerate(items, start=1):
            where = f"attribute #{i}"
            if not isinstance(item, Mapping):
                raise _KeyError("attribute", i, None, f"{where}: expected a table ([[attribute]])")
            for key in item:
                if key not in _RULE_KEYS:
                    raise _KeyError("attribute", i, key, f"{where}: unknown key {key!r} (expected path, rtol, atol)")
            pattern = item.get("path")
            if not isinstance(pattern, str) or not pattern:
                raise _KeyError("attribute", i, "path" if "path" in item else None,
                                f"{where}: 'path' (a property path glob such as \"*.blendShapeWeights\") "
                                "is required")
            rules.append(AttributeTolerance(
                pattern,
                None if "rtol" not in item else _tolerance(item["rtol"], ("attribute", i, "rtol"),
                                                           f"{where} ({pattern}).rtol"),
                None if "atol" not in item else _tolerance(item["atol"], ("attribute", i, "atol"),
                                                           f"{where} ({pattern}).atol")))
        return cls(rtol, atol, tuple(rules))


class _KeyError(Exception):
    """A bad key or value at ``key`` of table ``table`` (its ``nth`` occurrence for arrays of tables)."""

    def __init__(self, table: str | None, nth: int, key: str | None, message: str):
        super().__init__(message)
        self.table, self.nth, self.key, self.message = table, nth, key, message


def _tolerance(value, at: tuple, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _KeyError(*at, f"{where}: expected a number, got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value >= 0):
        raise _KeyError(*at, f"{where}: expected a finite non-negative tolerance, got {value!r}")
    return value


def _line_of(text: str, table: str | None, nth: int, key: str | None) -> int | None:
    """1-based line of ``key`` in the ``nth`` ``[table]``/``[[table]]`` of a TOML ``text`` (the top level
    for ``table=None``), or of the table header itself when ``key`` is None; None if not found (a best
    effort for error messages: dotted keys and inline tables are not followed)."""
    header = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\"' -]+?)\s*\]\]?\s*(#.*)?$")
    key_re = re.compile(r"^\s*[\"']?" + re.escape(key) + r"[\"']?\s*=") if key else None
    current, seen = None, 0
    for number, line in enumerate(text.splitlines(), start=1):
        m = header.match(line)
        if m:
            current = m.group(1).strip("\"' ")
            if current == table:
                seen += 1
                if key_re is None and seen == max(nth, 1):
                    return number
            continue
        if key_re is not None and current == table and (table is None or seen == max(nth, 1)) \
                and key_re.match(line):
            return number
    return None


def load_tolerances(path, *, rtol: float = 1e-6, atol: float = 1e-9) -> Tolerances:
    """Read a tolerances TOML file (format in the module docstring). ``rtol``/``atol`` fill in what
    ``[default]`` leaves out. A missing file, bad TOML (with its line and column), an unknown key or a bad
    value raises InputError naming the file."""
    name = os.fspath(path)
    try:
        import tomllib
    except ImportError:  # Python 3.10: the same parser as the tomli package
        try:
            import tomli as tomllib
        except ImportError:
            raise InputError(f"{name}: reading tolerances needs Python 3.11+ or the tomli package") from None
    try:
        with open(name, "rb") as fh:
            raw = fh.read()
        text = raw.decode("utf-8")
        data = tomllib.loads(text)
    except FileNotFoundError:
        raise InputError(f"{name}: tolerances file not found") from None
    except OSError as exc:
        raise InputError(f"{name}: cannot read the tolerances file ({exc.strerror or exc})") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{name}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{name}: not valid TOML: {exc}") from None
    return Tolerances.from_mapping(data, source=name, rtol=rtol, atol=atol, text=text)
