"""Shared fixtures: where the real face data is, and a fresh copy of the sample shot."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from sample_shot import copy_sample_shot

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def shot(tmp_path) -> Path:
    """A fresh copy of the sample shot in ``tmp_path/shot``; returns its ``shot.usda``."""
    return copy_sample_shot(tmp_path / "shot")


def facedata_dir() -> Path | None:
    """``../shared/facedata`` beside the repository (or ``$USDRETARGET_FACEDATA``), or None when absent."""
    env = os.environ.get("USDRETARGET_FACEDATA")
    candidate = Path(env) if env else REPO_ROOT.parent / "shared" / "facedata"
    return candidate if (candidate / "MANIFEST.md").is_file() else None


@pytest.fixture(scope="session")
def facedata() -> Path:
    """Path of the real-data folder; the test is skipped with a clear message when it is absent."""
    path = facedata_dir()
    if path is None:
        pytest.skip("../shared/facedata not found (set USDRETARGET_FACEDATA): real-data test skipped")
    return path
