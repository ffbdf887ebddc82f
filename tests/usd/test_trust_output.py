"""Output pair under faults: SIGKILL at every commit step, read-only outputs, damaged files at the output names,
``force``, and stale temporary files of killed writers (issue 9 items 11, 13, 14)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from pxr import Sdf

import usdretarget  # noqa: F401  (registers schemas)
from usdretarget.errors import InputError
from usdretarget.usd.output import KILL_POINT_ENV, OutputLayers

KILL_POINTS = ("exported", "pending", "committed", "linked", "final")

WRITER = textwrap.dedent(
    """
    import sys
    from pxr import Sdf
    from usdretarget.usd.output import OutputLayers

    shot, run = sys.argv[1], sys.argv[2]
    with OutputLayers(shot) as out:
        prim = Sdf.CreatePrimInLayer(out.layer, "/World/Run" + run)
        prim.specifier = Sdf.SpecifierDef
        out.commit({"run": run})
    """
)


def _shot(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    layer = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    layer.timeCodesPerSecond = 24
    Sdf.CreatePrimInLayer(layer, "/World").specifier = Sdf.SpecifierDef
    layer.Save()
    return folder / "shot.usda"


def _write(shot: Path, run: str, kill_at: str | None = None) -> int:
    env = dict(os.environ)
    env.pop(KILL_POINT_ENV, None)
    if kill_at:
        env[KILL_POINT_ENV] = kill_at
    return subprocess.run([sys.executable, "-c", WRITER, str(shot), run], env=env, capture_output=True).returncode


def _pair_run(folder: Path) -> str:
    """The run id of the pair the root layer names; asserts root and generated layer agree."""
    root = Sdf.Layer.OpenAsAnonymous(str(folder / "shot_retargeted.usda"))
    generated_name = Path(root.subLayerPaths[0]).name
    generated = Sdf.Layer.OpenAsAnonymous(str(folder / generated_name))
    run = root.customLayerData["usdretarget:run"]
    assert generated.customLayerData["usdretarget:run"] == run, "root and generated layer of different runs"
    assert generated.GetPrimAtPath(f"/World/Run{run}")
    return run


def _ours(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()} - {"shot.usda"}


@pytest.mark.parametrize("kill_at", KILL_POINTS)
def test_sigkill_at_each_step_leaves_the_old_or_the_new_pair(tmp_path, kill_at):
    shot = _shot(tmp_path)
    assert _write(shot, "1") == 0
    assert _ours(tmp_path) == {"shot_retarget.usdc", "shot_retargeted.usda"}
    code = _write(shot, "2", kill_at)
    assert code == -signal.SIGKILL
    run = _pair_run(tmp_path)
    assert run == ("1" if kill_at in ("exported", "pending") else "2")
    # the fixed-name generated layer is never newer than the root that names it
    if kill_at in ("exported", "pending"):
        fixed = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "shot_retarget.usdc"))
        assert fixed.customLayerData["usdretarget:run"] == "1"
    # the next run cleans up what the killed one left and ends with exactly the pair
    assert _write(shot, "3") == 0
    assert _pair_run(tmp_path) == "3"
    assert _ours(tmp_path) == {"shot_retarget.usdc", "shot_retargeted.usda"}
    root = Sdf.Layer.OpenAsAnonymous(str(tmp_path / "shot_retargeted.usda"))
    assert list(root.subLayerPaths) == ["./shot_retarget.usdc", "./shot.usda"]


def test_repeated_kills_do_not_accumulate_files(tmp_path):
    shot = _shot(tmp_path)
    assert _write(shot, "1") == 0
    for i, step in enumerate(KILL_POINTS * 2):
        assert _write(shot, str(10 + i), step) == -signal.SIGKILL
        assert len(_ours(tmp_path)) <= 5  # the pair + at most one run's leftovers
    assert _write(shot, "99") == 0
    assert _ours(tmp_path) == {"shot_retarget.usdc", "shot_retargeted.usda"}


def test_temp_files_of_other_patterns_and_live_processes_are_kept(tmp_path):
    shot = _shot(tmp_path)
    mine_live = tmp_path / f".shot_retarget.usdc.tmp-{os.getpid()}-0123abcd.usdc"
    foreign = tmp_path / ".shot_retarget.usdc.backup"
    other_shot = tmp_path / ".other_retarget.usdc.tmp-999999-0123abcd.usdc"
    for p in (mine_live, foreign, other_shot):
        p.write_text("x")
    assert _write(shot, "1") == 0
    assert mine_live.exists() and foreign.exists() and other_shot.exists()


@pytest.mark.parametrize("name", ["shot_retargeted.usda", "shot_retarget.usdc"])
def test_read_only_output_refused_even_with_force(tmp_path, name):
    shot = _shot(tmp_path)
    assert _write(shot, "1") == 0
    target = tmp_path / name
    before = target.read_bytes()
    target.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    try:
        for force in (False, True):
            with pytest.raises(InputError, match=f"{name}: is read-only; refusing to replace it"):
                OutputLayers(shot, force=force)
        assert target.read_bytes() == before
    finally:
        target.chmod(0o644)


@pytest.mark.parametrize("content, reason", [
    (b"", "empty"),
    (b"#usda 1.0\n(\n  doc = \"cut", "truncated or corrupt"),
    (b"PXR-USDC" + b"\x00" * 40, "truncated or corrupt"),
    (b"\x89PNG garbage \x00\x01" * 50, "corrupt or not a USD layer"),
])
def test_damaged_file_at_output_name_says_what_is_wrong_and_force_replaces_it(tmp_path, content, reason):
    shot = _shot(tmp_path)
    target = tmp_path / "shot_retarget.usdc"
    target.write_bytes(content)
    with pytest.raises(InputError) as err:
        OutputLayers(shot)
    text = str(err.value)
    assert "shot_retarget.usdc: exists but cannot be read as a USD layer" in text
    assert reason in text and "--force" in text and "not generated by usdretarget" not in text
    assert target.read_bytes() == content
    with OutputLayers(shot, force=True) as out:
        Sdf.CreatePrimInLayer(out.layer, "/World/Runf").specifier = Sdf.SpecifierDef
        out.commit({"run": "f"})
    assert _pair_run(tmp_path) == "f"


def test_user_layer_at_output_name_needs_force(tmp_path):
    shot = _shot(tmp_path)
    user = Sdf.Layer.CreateNew(str(tmp_path / "shot_retargeted.usda"))
    user.Save()
    with pytest.raises(InputError, match="not generated by usdretarget .*--force"):
        OutputLayers(shot)
    with OutputLayers(shot, force=True) as out:
        Sdf.CreatePrimInLayer(out.layer, "/World/Runf").specifier = Sdf.SpecifierDef
        out.commit({"run": "f"})
    assert _pair_run(tmp_path) == "f"
