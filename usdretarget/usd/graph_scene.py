"""Checks of a validated graph's relationship inputs against the composed scene (before anything runs).

Each scene reader's relationship must target prims of the right kind:

============================  ===============  =====================================================
node type                     input            every target must be
============================  ===============  =====================================================
``ReadMarkers``               ``markers``      a ``UsdGeom.Points`` prim (the marker set), one target
``ReadCharacterParameters``   ``animation``    a SkelAnimation, or a Skeleton/SkelRoot bound to one
``ReadSourceParameters``      ``animation``    a SkelAnimation, or a Skeleton/SkelRoot bound to one
``ReadCorrespondences``       ``correspondences``  a prim; together they hold at least one ``RetargetLabel``
============================  ===============  =====================================================

Any other relationship input must target existing prims. Problems name the node input and the target.
"""

from __future__ import annotations

from pxr import Usd, UsdGeom

from usdretarget.errors import InputError
from usdretarget.graph.ports import REL

LABEL_TYPE = "RetargetLabel"


def _labels_under(prim: Usd.Prim) -> int:
    return sum(1 for p in Usd.PrimRange(prim) if p.GetTypeName() == LABEL_TYPE)


def _target_problems(stage: Usd.Stage, type_name: str, port: str, where: str, targets: list[str]) -> list[str]:
    from usdretarget.usd.animation import animation_path

    problems = []
    prims = []
    for target in targets:
        prim = stage.GetPrimAtPath(target)
        if not prim or not prim.IsActive():
            problems.append(f"{where}: no prim at {target}")
            continue
        prims.append(prim)
    if (type_name, port) == ("ReadMarkers", "markers"):
        if len(targets) != 1:
            problems.append(f"{where}: needs exactly one target (the marker set), has {len(targets)}")
        for prim in prims:
            if not prim.IsA(UsdGeom.Points):
                problems.append(f"{where}: {prim.GetPath()} is a {prim.GetTypeName() or 'typeless prim'}, not a "
                                "Points prim holding a marker set")
    elif port == "animation" and type_name in ("ReadCharacterParameters", "ReadSourceParameters"):
        if len(targets) != 1:
            problems.append(f"{where}: needs exactly one target (a SkelAnimation), has {len(targets)}")
        for prim in prims:
            try:
                animation_path(stage, str(prim.GetPath()), where)
            except InputError:
                problems.append(f"{where}: {prim.GetPath()} is a {prim.GetTypeName() or 'typeless prim'}, not a "
                                "SkelAnimation (nor a Skeleton, SkelRoot or skinned mesh bound to one)")
    elif (type_name, port) == ("ReadCorrespondences", "correspondences"):
        if prims and not sum(_labels_under(p) for p in prims):
            problems.append(f"{where}: no {LABEL_TYPE} prim under {', '.join(str(p.GetPath()) for p in prims)} "
                            "(label the shot first: usdretarget label)")
    return problems


def scene_problems(stage: Usd.Stage, graph) -> list[str]:
    """Problems of every relationship input of the validated ``graph`` (see the module docstring)."""
    problems = []
    for path, data in graph.nodes(data=True):
        cls = data.get("cls")
        if cls is None:
            continue
        for port in cls.inputs:
            if port.type != REL or port.name not in data["rels"]:
                continue
            where = f"{path}.inputs:{port.name}"
            targets = data["rels"][port.name]
            if not targets:
                if port.required:
                    problems.append(f"{where}: relationship has no targets")
                continue
            problems.extend(_target_problems(stage, cls.type_name, port.name, where, targets))
    return problems


def check_scene(stage: Usd.Stage, graph) -> None:
    """InputError listing every :func:`scene_problems` problem (nothing written)."""
    problems = scene_problems(stage, graph)
    if problems:
        head = f"{len(problems)} scene problem{'s' * (len(problems) > 1)} in the graph's relationships"
        raise InputError(head + ":\n  " + "\n  ".join(problems))
