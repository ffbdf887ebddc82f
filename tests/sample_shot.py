"""The committed sample shot for tests: where it is and how to copy it (importable from any test folder,
since pytest puts ``tests/`` on ``sys.path`` for the root conftest)."""

from __future__ import annotations

import shutil
from pathlib import Path

#: The committed sample shot (top-level ``sample_stages/``; installed as the ``usdretarget.sample_stages`` package).
SAMPLE_SHOT = Path(__file__).resolve().parents[1] / "sample_stages" / "shot"


def copy_sample_shot(dest: Path) -> Path:
    """Copy the sample shot's ``.usda`` layers into ``dest`` (created); returns ``dest/shot.usda``."""
    dest.mkdir(parents=True, exist_ok=True)
    for f in SAMPLE_SHOT.glob("*.usda"):
        shutil.copyfile(f, dest / f.name)
    return dest / "shot.usda"
