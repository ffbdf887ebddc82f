"""Small shots for the batch tests: takes of the sample actor (seeded variations), each trained on the sample's
labels with the generative graph, in a folder of its own under one root with a shared character layer."""

from __future__ import annotations

import shutil
from pathlib import Path

from usdretarget.sample_stages import shared_model


def make_shots(root: Path, names: list[str], n_frames: int = 200) -> list[Path]:
    """``root/<name>/<name>.usda`` for each name (seed = its index), sharing ``root/character.usda``."""
    root.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(shared_model.SAMPLE_SHOT / "character.usda", root / "character.usda")
    return [shared_model.write_training_shot(root / name, name, shared_model.performance(n_frames, seed),
                                             "../character.usda")
            for seed, name in enumerate(names)]


def break_shot(shot: Path) -> None:
    """Make the shot's actor layer unreadable (the run exits 2 naming it)."""
    (shot.parent / "actor.usda").write_text("not a usd layer\n", encoding="utf-8")
