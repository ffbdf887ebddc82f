"""A sample shot that has been run once (shared by the plot tests; importable because pytest puts each test
folder on ``sys.path``)."""

from __future__ import annotations

from pathlib import Path

from sample_shot import copy_sample_shot


def run_sample_shot(folder: Path) -> Path:
    """Copy the sample shot into ``folder``, run it; returns the shot's root layer."""
    from usdretarget.cli import main

    shot = copy_sample_shot(folder)
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    return shot
