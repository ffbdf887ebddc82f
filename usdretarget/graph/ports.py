"""Typed node ports.

A port type is a string.  *Literal* types are USD value type names (``double``, ``int``, ``bool``, ``token``,
``string``, ``asset``, ``double[]``, ``token[]`` ...): such an input may be authored as a plain attribute value
on the node prim or connected.  ``rel`` is a relationship input (scene data by prim path, never a connection).
Every other type name (``MarkerSet``, ``Model`` ...) is *opaque*: it only travels along connections.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

REL = "rel"

#: USD value type names accepted as authored literal inputs, and the USD types each accepts.
LITERAL_TYPES: dict[str, frozenset[str]] = {
    "bool": frozenset({"bool"}),
    "int": frozenset({"int", "uint", "int64", "uint64", "uchar"}),
    "double": frozenset({"double", "float", "half", "int", "uint", "int64", "uint64"}),
    "float": frozenset({"double", "float", "half", "int"}),
    "token": frozenset({"token", "string"}),
    "string": frozenset({"string", "token"}),
    "asset": frozenset({"asset", "string"}),
    "timecode": frozenset({"timecode", "double", "float", "int"}),
    "int[]": frozenset({"int[]", "uint[]", "int64[]"}),
    "double[]": frozenset({"double[]", "float[]", "half[]", "int[]", "timecode[]"}),
    "float[]": frozenset({"double[]", "float[]", "half[]", "int[]"}),
    "token[]": frozenset({"token[]", "string[]"}),
    "string[]": frozenset({"string[]", "token[]"}),
    "timecode[]": frozenset({"timecode[]", "double[]", "float[]", "int[]"}),
}


def is_literal(port_type: str) -> bool:
    """True when ``port_type`` can be authored as a plain attribute value."""
    return port_type in LITERAL_TYPES


def accepts_usd_type(port_type: str, usd_type: str) -> bool:
    """True when an attribute of USD type ``usd_type`` may feed a literal port of ``port_type``."""
    return usd_type in LITERAL_TYPES.get(port_type, frozenset())


def connectable(out_type: str, in_type: str) -> bool:
    """True when an output of ``out_type`` may be connected to an input of ``in_type``.

    ``any`` takes all; an opaque input type may name alternatives separated by ``|`` (``"MarkerSet|ParameterSource"``),
    so an input that accepts several kinds of value is still checked before anything runs."""
    return in_type == "any" or out_type == in_type or out_type in in_type.split("|") or (
        is_literal(in_type) and is_literal(out_type) and out_type in LITERAL_TYPES[in_type]
    )


@dataclass(frozen=True)
class Port:
    """One input or output of a node type.

    ``name`` is the attribute name without the ``inputs:``/``outputs:`` prefix; ``default`` is used when nothing is
    authored (``None`` for no default); a ``required`` input must be authored or connected; ``choices``: the
    allowed values of a token/string input (checked before anything runs).

    Checks of authored values made before anything runs (see :mod:`usdretarget.graph.checks`):
    ``suffixes``: an ``asset`` input's allowed file suffixes (e.g. ``(".usda", ".usdc")``; empty value allowed);
    ``output_file``: an ``asset`` input naming a file the run writes: it resolves against the run's output folder,
    is named after the shot and may not leave that folder; ``generated_prim``: a ``token`` input naming a prim
    the run generates: an absolute prim path that no user layer of the shot defines (empty: the node's default).
    """

    name: str
    type: str
    default: Any = None
    doc: str = ""
    required: bool = False
    choices: tuple = ()
    suffixes: tuple = ()
    output_file: bool = False
    generated_prim: bool = False

    def describe(self) -> str:
        """One line for listings: ``name: type = default  (required) - doc``."""
        text = f"{self.name}: {self.type}"
        if self.default is not None:
            text += f" = {self.default!r}"
        if self.choices:
            text += f"  one of {', '.join(map(str, self.choices))}"
        if self.suffixes:
            text += f"  ({'/'.join(self.suffixes)})"
        if self.output_file:
            text += "  (written in the output folder)"
        if self.required:
            text += "  (required)"
        if self.doc:
            text += f"  - {self.doc}"
        return text
