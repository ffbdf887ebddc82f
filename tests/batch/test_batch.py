"""usdretarget batch: identical outputs for any --workers, a broken shot reported while the others finish, the
summary JSON, and bad arguments (exit 2 naming the file and line)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from batch_shots import break_shot, make_shots

from usdretarget.batch import run_batch
from usdretarget.cli import main
from usdretarget.errors import InputError
from usdretarget.usd.diff import diff_layers

NAMES = ["s010", "s020", "s030", "s040"]


@pytest.fixture(scope="module")
def shots(tmp_path_factory) -> list[Path]:
    shots = make_shots(tmp_path_factory.mktemp("batch") / "shots", NAMES)
    break_shot(shots[1])
    return shots


@pytest.fixture(scope="module")
def runs(shots, tmp_path_factory):
    """One run with 1 worker (Python API) and one with 2 (command line, --json)."""
    base = tmp_path_factory.mktemp("runs")
    one = run_batch(shots, workers=1, out_root=base / "w1")
    code = main(["-q", "batch", *map(str, shots), "--workers", "2", "--out-root", str(base / "w2"),
                 "--json", str(base / "w2.json"), "--no-progress"])
    return one, code, json.loads((base / "w2.json").read_text()), base


def test_outputs_identical_for_one_and_two_workers(runs):
    one, code, summary, base = runs
    ok = [n for n in NAMES if n != "s020"]
    for name in ok:
        a, b = base / "w1" / name / f"{name}_retarget.usdc", base / "w2" / name / f"{name}_retarget.usdc"
        assert a.is_file() and b.is_file()
        assert diff_layers(a, b) == [], name
    # the takes differ, so equal layers are not a property of the shots themselves
    assert diff_layers(base / "w1" / "s010" / "s010_retarget.usdc", base / "w1" / "s030" / "s030_retarget.usdc")


def test_broken_shot_reported_while_others_finish(runs, shots):
    one, code, summary, base = runs
    assert one.exit_code == 1 and code == 1
    status = {Path(r.path).stem: r for r in one.shots}
    assert [status[n].outcome.status for n in NAMES] == ["ok", "failed", "ok", "ok"]
    assert status["s020"].outcome.exit_code == 2
    assert str(shots[1].parent / "actor.usda") in status["s020"].outcome.message
    assert not (base / "w1" / "s020").exists() or not list((base / "w1" / "s020").glob("*_retarget*"))
    table = one.table()
    assert "FAILED (2)" in table and "3 of 4 shot(s) succeeded" in table


def test_summary_json(runs, shots):
    _one, _code, summary, base = runs
    assert summary["succeeded"] == 3 and summary["failed"] == 1 and summary["workers"] == 2
    assert summary["scheduler"] is None
    rows = {Path(r["path"]).stem: r for r in summary["shots"]}
    assert [Path(r["path"]).stem for r in summary["shots"]] == NAMES  # the order given
    good = rows["s010"]
    assert good["status"] == "ok" and good["exit_code"] == 0 and good["frames"] == 200 and good["labels"] == 16
    assert isinstance(good["fit_seconds"], float) and good["fit_seconds"] > 0
    assert isinstance(good["map_seconds"], float) and good["map_seconds"] > 0
    assert sorted(Path(f).name for f in good["files"]) == ["s010_model.usdc", "s010_retarget.usdc",
                                                          "s010_retargeted.usda"]
    assert all(Path(f).is_file() and Path(f).parent == base / "w2" / "s010" for f in good["files"])
    bad = rows["s020"]
    assert bad["status"] == "failed" and bad["exit_code"] == 2 and bad["frames"] is None and bad["files"] == []
    assert "actor.usda" in bad["message"]


def test_outputs_beside_the_shots_by_default(tmp_path):
    [shot] = make_shots(tmp_path, ["s100"])
    report = run_batch([shot], workers=1)
    assert report.exit_code == 0
    assert (shot.parent / "s100_retargeted.usda").is_file() and (shot.parent / "s100_model.usdc").is_file()


def test_list_file(tmp_path, capsys):
    shots = make_shots(tmp_path / "shots", ["a1", "a2"])
    listing = tmp_path / "shots.txt"
    listing.write_text("# shots of the day\n\nshots/a1/a1.usda\n  shots/a2/a2.usda  \n", encoding="utf-8")
    assert main(["-q", "batch", f"@{listing}", "--workers", "2", "--out-root", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "2 of 2 shot(s) succeeded" in out
    assert (tmp_path / "out" / "a1" / "a1_retarget.usdc").is_file()
    assert (tmp_path / "out" / "a2" / "a2_retarget.usdc").is_file()
    assert all(not (s.parent / f"{s.stem}_retarget.usdc").exists() for s in shots)


@pytest.mark.parametrize("lines, where", [
    ("", "no shots given"),
    ("# only a comment\n", "no shots given"),
    ("missing/shot.usda\n", "shots.txt:1: shot"),
    ("# c\nshot.usda\nnotes.txt\n", "shots.txt:3: "),
    ("@other.txt\n", "shots.txt:1: a shot list cannot include another list"),
])
def test_bad_list_exits_2_naming_file_and_line(tmp_path, capsys, lines, where):
    (tmp_path / "shot.usda").write_text("#usda 1.0\n", encoding="utf-8")
    (tmp_path / "notes.txt").write_text("x", encoding="utf-8")
    listing = tmp_path / "shots.txt"
    listing.write_text(lines, encoding="utf-8")
    assert main(["batch", f"@{listing}"]) == 2
    assert where in capsys.readouterr().err


def test_bad_arguments_exit_2(tmp_path, capsys):
    shot = tmp_path / "s.usda"
    shot.write_text("#usda 1.0\n", encoding="utf-8")
    assert main(["batch", str(tmp_path / "nope.usda")]) == 2
    assert "nope.usda not found" in capsys.readouterr().err
    assert main(["batch", str(shot), str(shot)]) == 2
    assert "named twice" in capsys.readouterr().err
    assert main(["batch", str(shot), "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert main(["batch", "@" + str(tmp_path / "missing.txt")]) == 2
    assert "missing.txt: shot list not found" in capsys.readouterr().err
    with pytest.raises(InputError, match="no shots given"):
        run_batch([])


def test_graph_file_relative_to_the_current_folder(shot, monkeypatch):
    """--graph FILE is resolved where batch runs (workers, a cluster's too, need not share that folder)."""
    monkeypatch.chdir(shot.parent)
    report = run_batch(["shot.usda"], workers=1, graph="paper_graph.usda")
    assert report.exit_code == 0, report.table()
    assert report.shots[0].name == "shot.usda"  # shown relative to the current folder
    assert (shot.parent / "shot_paper_model.usdc").is_file() and not (shot.parent / "shot_model.usdc").exists()
