"""Check every layer a shot composes before anything runs, and read its metadata as the user meant it.

A stage opened over a missing or unparsable sublayer, reference or payload composes without it (USD only warns),
so a run would silently use other settings. :func:`check_layers` opens the root layer and, recursively, every
layer it depends on (sublayers, references, payloads); the first that is missing or fails to parse raises an
:class:`~usdretarget.errors.InputError` naming it, the layer that refers to it and, for a syntax error, the file
and line USD reports.

Stage metadata comes from the root layer only. A per-shot override root (``subLayers = [@./shot.usda@]`` plus an
``over``) that does not author the time metadata composes its sublayers at 24 time codes per second, retiming a
30 fps shot: :func:`check_time_metadata` refuses that, and :func:`stack_metadata` finds, for each key, the
strongest layer of the root's sublayer stack that authors it (what the output layers copy).
"""

from __future__ import annotations

import os
from pathlib import Path

from pxr import Sdf, Tf

from usdretarget.errors import InputError
from usdretarget.usd.layer_deps import open_current
from usdretarget.usd.safe_files import GENERATED_KEY
from usdretarget.usd.safe_files import pxr_message as _error_text

#: Metadata whose value is taken from the strongest layer of the root's sublayer stack that authors it (the
#: metadata the output layers copy: ``usdretarget.usd.output.COPIED_METADATA``).
STACK_METADATA = (
    "timeCodesPerSecond",
    "framesPerSecond",
    "startTimeCode",
    "endTimeCode",
    "metersPerUnit",
    "upAxis",
    "defaultPrim",
)


def open_checked(path: str, *, what: str, referrer: str | None, asset: str | None) -> Sdf.Layer:
    """The layer at ``path`` (registry open), or InputError naming it and who refers to it."""
    via = f" ({what} @{asset}@ of {referrer})" if referrer else ""
    try:
        layer = open_current(path)  # through the asset resolver; a cached layer is refreshed from disk
    except Tf.ErrorException as exc:
        raise InputError(f"{path}: cannot be parsed{via}: {_error_text(exc)}") from None
    if layer is None:
        if not os.path.exists(path):
            raise InputError(f"{path}: layer not found{via}; every layer of the shot must open before a run")
        raise InputError(f"{path}: not a readable USD layer{via}")
    return layer


def check_layers(path: str | os.PathLike, *, what: str = "shot") -> list[Sdf.Layer]:
    """Open ``path`` and check every layer it composes (sublayers, references, payloads, recursively; the walk
    of :func:`usdretarget.usd.layer_deps.broken_dependencies`, which ``usdretarget check`` reports from too).

    Returns ``[root layer]``. A missing or unparsable root or composed layer raises InputError naming every such
    layer, the layer that refers to it and USD's message (file:line:col for a syntax error).
    """
    from usdretarget.usd.layer_deps import broken_dependencies

    root = os.path.abspath(os.fspath(path))
    if not os.path.exists(root):
        raise InputError(f"{root}: {what} not found")
    if os.path.isdir(root):
        raise InputError(f"{root}: is a folder, expected a {what} file")
    layer = open_checked(root, what=what, referrer=None, asset=None)
    broken = broken_dependencies(root)
    if broken:
        raise InputError("; ".join(
            f"{b.path}: layer not found ({b.kind} @{b.asset}@ of {b.named_by})" if b.reason == "not found"
            else f"{b.path}: cannot be parsed ({b.kind} @{b.asset}@ of {b.named_by}): {b.reason}" for b in broken)
            + f"; every layer of the {what} must open before a run")
    return [layer]


def sublayer_stack(layer: Sdf.Layer, anchor: str | os.PathLike | None = None) -> list[Sdf.Layer]:
    """``layer`` and its sublayers, recursively, strongest first (missing sublayers skipped).

    ``anchor``: the file ``layer`` was read from, for an anonymous copy (whose relative sublayer paths cannot be
    resolved otherwise)."""
    base = os.fspath(anchor) if anchor is not None else (layer.realPath or "")
    out: list[Sdf.Layer] = [layer]
    seen = {os.path.realpath(base)} if base else set()

    def walk(current: Sdf.Layer, where: str) -> None:
        for sub in current.subLayerPaths:
            if os.path.isabs(sub) or not where:
                path = sub
            else:
                path = os.path.join(os.path.dirname(where), sub)
            real = os.path.realpath(path)
            if real in seen or not os.path.isfile(real):
                continue
            seen.add(real)
            try:
                child = Sdf.Layer.FindOrOpen(real)
            except Tf.ErrorException:
                continue
            if child is None:
                continue
            out.append(child)
            walk(child, real)

    walk(layer, base)
    return out


def stack_metadata(layer: Sdf.Layer, anchor: str | os.PathLike | None = None) -> dict:
    """{key: value} of :data:`STACK_METADATA`, each from the strongest layer of the sublayer stack authoring it."""
    found: dict = {}
    for member in sublayer_stack(layer, anchor):
        for key in STACK_METADATA:
            if key not in found and member.pseudoRoot.HasInfo(key):
                found[key] = member.pseudoRoot.GetInfo(key)
    return found


def check_time_metadata(layer: Sdf.Layer, anchor: str | os.PathLike | None = None) -> None:
    """Refuse a root layer whose missing time metadata would retime its sublayers.

    USD scales a sublayer whose time codes per second differ from the root's; a root that authors neither
    ``timeCodesPerSecond`` nor ``framesPerSecond`` counts as 24. When such a root sublayers a layer authoring a
    different rate (the shot under a per-shot override layer), the samples would move: InputError naming the
    missing metadata and the layer it should be copied from.
    """
    root = layer.pseudoRoot
    if root.HasInfo("timeCodesPerSecond") or root.HasInfo("framesPerSecond"):
        return
    effective = float(layer.timeCodesPerSecond)
    where = anchor or layer.realPath or layer.identifier
    for member in sublayer_stack(layer, anchor)[1:]:
        info = member.pseudoRoot
        if not (info.HasInfo("timeCodesPerSecond") or info.HasInfo("framesPerSecond")):
            continue
        rate = float(member.timeCodesPerSecond)
        if abs(rate - effective) > 1e-9:
            raise InputError(
                f"{where}: authors no timeCodesPerSecond/framesPerSecond, so USD composes its sublayer "
                f"{member.realPath or member.identifier} ({rate:g} time codes per second) at {effective:g} and "
                f"retimes every sample; author timeCodesPerSecond = {rate:g} and framesPerSecond = "
                f"{float(member.framesPerSecond):g} on {Path(where).name}"
            )
        return


def user_prim_layers(stage, prim_path: str) -> list[str]:
    """Identifiers of the user layers (not generated by usdretarget) that ``def`` a prim at ``prim_path``."""

    prim = stage.GetPrimAtPath(prim_path)
    if not prim:
        return []
    found = []
    for spec in prim.GetPrimStack():
        if spec.specifier != Sdf.SpecifierDef or spec.layer.customLayerData.get(GENERATED_KEY, False):
            continue
        ident = spec.layer.realPath or spec.layer.identifier
        if ident not in found:
            found.append(ident)
    return found


def prim_path_problem(text: str) -> str | None:
    """Why ``text`` is not an absolute prim path (None when it is one)."""
    if not Sdf.Path.IsValidPathString(text):
        return "not a valid prim path"
    path = Sdf.Path(text)
    if not path.IsAbsolutePath() or not path.IsPrimPath() or path == Sdf.Path.absoluteRootPath:
        return "not an absolute prim path (e.g. /Actor/MarkersCleaned)"
    return None
