"""``usdretarget suggest SHOT --count N``: ranks unlabelled capture frames, writes /LabelSuggestions into the labels
layer (replacing an older one, user layers unchanged, kill-safe), prints them; exit 2 naming bad input."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf

from usdretarget.cli import main
from usdretarget.usd.label_suggestions import SUGGESTIONS_PATH, labelled_mask, read_suggestion
from usdretarget.usd.labels import labels_layer_path, open_shot


def _hashes(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()
            if p.suffix in (".usda", ".usd", ".usdc") and not p.name.endswith("_labels.usda")}


def _suggest(shot, capsys, *extra) -> dict:
    capsys.readouterr()
    assert main(["suggest", str(shot), *extra, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _label_times(shot) -> set[float]:
    from usdretarget.usd.labels import list_labels

    return {r.source_time for r in list_labels(open_shot(shot))}


def test_suggest_writes_the_prim_and_prints_the_frames(shot, capsys):
    before = _hashes(shot.parent)
    out = _suggest(shot, capsys, "--count", "6")
    frames = out["frames"]
    assert [f["rank"] for f in frames] == [1, 2, 3, 4, 5, 6]
    times = [f["sourceTime"] for f in frames]
    assert len(set(times)) == 6 and not set(times) & _label_times(shot)
    assert out["source"] == "/Actor/Markers" and out["labels"] == len(_label_times(shot))
    assert _hashes(shot.parent) == before, "a user layer was modified"
    layer = Sdf.Layer.FindOrOpen(str(labels_layer_path(shot)))
    assert layer.GetPrimAtPath(SUGGESTIONS_PATH).typeName == "Scope"
    stored = read_suggestion(open_shot(shot))
    np.testing.assert_array_equal(stored.times, times)
    np.testing.assert_array_equal(stored.ranks, [1, 2, 3, 4, 5, 6])
    np.testing.assert_allclose(stored.scores, [f["score"] for f in frames])
    assert stored.source == "/Actor/Markers"
    # the table: a header, then one line per frame, best first
    capsys.readouterr()
    assert main(["suggest", str(shot), "--count", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["rank", "time", "score"] and len(lines) == 4
    assert [float(line.split()[1]) for line in lines[1:]] == times[:3]  # nested ranking


def test_a_new_suggestion_replaces_the_old_and_labels_are_kept(shot, capsys):
    assert main(["label", "add", str(shot), "--source-time", "100", "--pose-time", "3", "--replace"]) == 0
    _suggest(shot, capsys, "--count", "8")
    out = _suggest(shot, capsys, "--count", "2")
    layer = Sdf.Layer.FindOrOpen(str(labels_layer_path(shot)))
    layer.Reload()
    assert [p.name for p in layer.rootPrims].count("LabelSuggestions") == 1
    assert len(read_suggestion(open_shot(shot)).times) == 2
    assert 100.0 in _label_times(shot) and 100.0 not in [f["sourceTime"] for f in out["frames"]]
    # the animator turns the best suggestion into a label; the next ranking no longer offers it
    best = out["frames"][0]["sourceTime"]
    assert main(["label", "add", str(shot), "--source-time", f"{best:g}", "--pose-time", "2"]) == 0
    again = _suggest(shot, capsys, "--count", "2")
    assert best not in [f["sourceTime"] for f in again["frames"]]
    assert again["labels"] == out["labels"] + 1


def test_the_shot_still_runs_with_a_suggestion(shot, capsys):
    _suggest(shot, capsys, "--count", "3")
    assert main(["run", str(shot)]) == 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["--count", "0"], "--count must be >= 1"),
        (["--count", "-3"], "--count must be >= 1"),
        (["--count", "100000"], "larger than the"),
        (["--count", "3", "--source", "/Nope"], "capture /Nope not found"),
        (["--count", "3", "--source", "/Library/Poses/Missing"], "not found"),
        (["--count", "3", "--source", "Actor"], "not an absolute prim path"),
        (["--count", "3", "--source", "/Character"], "expected a marker set"),
    ],
)
def test_bad_input_exits_2_naming_it(shot, capsys, args, message):
    before = {p.name for p in shot.parent.iterdir()}
    assert main(["suggest", str(shot), *args]) == 2
    assert message in capsys.readouterr().err
    assert {p.name for p in shot.parent.iterdir()} == before  # nothing written


def test_missing_shot_exits_2(tmp_path, capsys):
    assert main(["suggest", str(tmp_path / "nope.usda"), "--count", "2"]) == 2
    assert "nope.usda" in capsys.readouterr().err


def test_labelled_mask():
    t = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(labelled_mask(t, [4.0, 1.0 + 1e-9]), [True, False, False, True, False])
    np.testing.assert_array_equal(labelled_mask(t, []), [False] * 5)


def test_a_killed_write_leaves_the_old_or_the_new_suggestion(shot, capsys):
    """SIGKILL the command at different moments: the labels layer is always whole (old or new ranking)."""
    _suggest(shot, capsys, "--count", "2")
    path = labels_layer_path(shot)
    valid = {path.read_text()}
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    code = "import sys; from usdretarget.cli import main; sys.exit(main(sys.argv[1:]))"
    for delay in (0.3, 0.8, 1.3, 1.8, 2.5):
        proc = subprocess.Popen([sys.executable, "-c", code, "suggest", str(shot), "--count", "5"], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
        proc.wait()
        text = path.read_text()
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
        assert layer is not None and layer.GetPrimAtPath(SUGGESTIONS_PATH), text
        times = list(layer.GetPrimAtPath(SUGGESTIONS_PATH).attributes["sourceTimes"].default)
        assert len(times) in (2, 5)
        valid.add(text)
    # the next write removes what killed writers left behind
    assert main(["suggest", str(shot), "--count", "4"]) == 0
    assert not [p for p in shot.parent.iterdir() if ".tmp-" in p.name]


def test_only_a_labels_layer_usdretarget_owns_is_written(shot, capsys):
    actor = shot.parent / "actor.usda"
    before = actor.read_bytes()
    assert main(["suggest", str(shot), "--count", "2", "--labels", str(actor)]) == 2
    assert "actor.usda" in capsys.readouterr().err and actor.read_bytes() == before
    other = shot.parent / "mine_labels.usda"
    assert main(["suggest", str(shot), "--count", "2", "--labels", str(other)]) == 0
    assert other.is_file() and not labels_layer_path(shot).exists()
    assert main(["suggest", str(other), "--count", "2"]) == 2  # a labels layer is not a shot
    assert "is a labels layer" in capsys.readouterr().err
