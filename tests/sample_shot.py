"""The committed sample shot for tests: where it is and how to copy it (importable from any test folder,
since pytest puts ``tests/`` on ``sys.path`` for the root conftest)."""

from __future__ import annotations

import shutil
from pathlib import Path

#: The committed sample shot (top-level ``sample_stages/``; installed as the ``usdretarget.sample_stages`` package).
SAMPLE_SHOT = Path(__file__).resolve().parents[1] / "sample_stages" / "shot"


def copy_sample_shot(dest: Path, *, paper_graph: bool = False) -> Path:
    """Copy the sample shot's ``.usda`` layers into ``dest`` (created); returns ``dest/shot.usda``.

    ``paper_graph``: make the shot's own ``/Graph`` the paper's graph (the sample's ``paper_graph.usda`` renamed to
    ``/Graph``, model layer ``shot_model.usdc``), for tests about the shared GPLVM's nodes and settings."""
    dest.mkdir(parents=True, exist_ok=True)
    for f in SAMPLE_SHOT.glob("*.usda"):
        shutil.copyfile(f, dest / f.name)
    if paper_graph:
        text = (SAMPLE_SHOT / "paper_graph.usda").read_text(encoding="utf-8")
        text = text.replace("PaperGraph", "Graph").replace("shot_paper_model.usdc", "shot_model.usdc")
        (dest / "graph.usda").write_text(text, encoding="utf-8")
    return dest / "shot.usda"


def run_sample_shot(folder: Path) -> Path:
    """Copy the sample shot into ``folder`` and run it once (model layer and output pair written); returns the
    shot's root layer."""
    from usdretarget.cli import main

    shot = copy_sample_shot(folder)
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    return shot
