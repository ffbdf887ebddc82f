"""Files a run writes (``output_file`` ports, e.g. ``TrainSGPLVM.inputs:modelPath``) placed in its output folder.

A file a node writes belongs to the run, not to the graph: the authored path is taken relative to the run's output
folder (the shot's folder, or ``--out``), whatever layer authored it, and its file name is prefixed with the
shot's name unless it already starts with it (``./model.usdc`` on ``s010.usda`` -> ``s010_model.usdc``;
``./shot_model.usdc`` on ``shot.usda`` stays). So shots that reference one shared graph file each keep (and
reuse) their own model. An absolute path, or one that leaves the folder (``../``), is refused: a model shared
between shots is read with a ``LoadModel`` node.
"""

from __future__ import annotations

import os
import posixpath
from pathlib import Path

import networkx as nx

from usdretarget.errors import InputError


def place_file(authored: str, out_dir: Path, shot_stem: str, where: str) -> tuple[Path, str]:
    """``(absolute path, path relative to out_dir)`` of a file authored as ``authored`` (see the module docstring)."""
    text = str(authored).replace("\\", "/")
    rel = posixpath.normpath(text)
    if os.path.isabs(authored) or text.startswith("/") or rel == ".." or rel.startswith("../") or ":" in text:
        raise InputError(
            f"{where} = {authored!r}: a file the run writes must stay in the run's output folder ({out_dir}); "
            "author a relative name such as ./model.usdc, or read a shared model layer with a LoadModel node"
        )
    folder, name = posixpath.split(rel)
    if not (name.startswith(f"{shot_stem}_") or name.startswith(f"{shot_stem}.")):
        name = f"{shot_stem}_{name}"
    rel = posixpath.join(folder, name) if folder else name
    return (out_dir / rel).resolve(), rel


def place_output_files(graph: nx.DiGraph, out_dir: str | os.PathLike, shot_stem: str) -> dict[str, Path]:
    """Rewrite the authored value of every ``output_file`` input of a validated graph to its place in ``out_dir``
    (the cache key then hashes the name relative to the folder); returns {``<node>.inputs:<port>``: path}."""
    out_dir = Path(out_dir)
    placed: dict[str, Path] = {}
    for path, data in graph.nodes(data=True):
        for port in data["cls"].inputs:
            if not port.output_file or port.name not in data["literals"]:
                continue
            _value, authored, usd_type = data["literals"][port.name]
            if not authored:
                continue
            where = f"{path}.inputs:{port.name}"
            final, rel = place_file(str(authored), out_dir, shot_stem, where)
            data["literals"][port.name] = (str(final), rel, usd_type)
            placed[where] = final
    return placed


def redirect_loaded_models(graph: nx.DiGraph, redirects: dict[str, str]) -> dict[str, str]:
    """Point every ``LoadModel`` ``modelPath`` whose resolved path is a key of ``redirects`` at its value (a batch
    with an output root writes a shot's model there, not beside the shot); returns {``<node>.inputs:modelPath``:
    new path}. The key of a ``LoadModel`` covers the model's content, so a redirected read caches correctly."""
    done: dict[str, str] = {}
    for path, data in graph.nodes(data=True):
        if data["cls"].type_name != "LoadModel" or "modelPath" not in data["literals"]:
            continue
        value, authored, usd_type = data["literals"]["modelPath"]
        target = redirects.get(str(Path(value).resolve()))
        if target is not None:
            data["literals"]["modelPath"] = (str(target), authored, usd_type)
            done[f"{path}.inputs:modelPath"] = str(target)
    return done
