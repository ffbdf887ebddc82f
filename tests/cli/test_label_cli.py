"""``usdretarget label``: add/list/remove/import through the CLI, exit code 2 on bad input, user files untouched."""

from __future__ import annotations

import hashlib
import importlib.util
import json
from pathlib import Path

import pytest

from usdretarget.cli import main

_spec = importlib.util.spec_from_file_location("labels_shot", Path(__file__).resolve().parents[1] / "usd" / "labels_shot.py")
_helper = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_helper)


@pytest.fixture
def shot(tmp_path):
    path = _helper.make_shot(tmp_path / "shot")
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in path.parent.glob("*.usda")}
    yield path
    after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in path.parent.glob("*.usda") if p.name in before}
    assert after == before, "a user layer was modified"


def _list(shot, capsys):
    capsys.readouterr()
    assert main(["label", "list", str(shot), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_add_list_remove(shot, capsys):
    assert main(["label", "add", str(shot), "--source-time", "33", "--pose-time", "4"]) == 0
    labels = _list(shot, capsys)
    assert [(d["path"], d["layer"]) for d in labels][-1] == ("/Correspondences/Label_03", "labels")
    assert labels[-1]["source"] == "/Actor/Markers" and labels[-1]["poseTime"] == 4.0
    assert main(["label", "remove", str(shot), "Label_01", "Label_03"]) == 0
    assert [d["path"] for d in _list(shot, capsys)] == ["/Correspondences/Label_02"]
    capsys.readouterr()
    assert main(["label", "list", str(shot)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0].split()[:2] == ["label", "source"] and "Label_02" in table[1]


def test_import_and_explicit_targets(shot, tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("source_time,pose_time,source,pose_anim\n7,1,/Actor/Markers,/Library/Poses\n8,2,,\n")
    assert main(["label", "import", str(shot), str(pairs)]) == 0
    assert len(_list(shot, capsys)) == 4
    assert main(["label", "add", str(shot), "--source-time", "3", "--pose-time", "2",
                 "--source", "/Character/Anim", "--pose-anim", "/Library/Poses", "--name", "FromAnim"]) == 0
    assert "/Correspondences/FromAnim" in [d["path"] for d in _list(shot, capsys)]


def test_custom_labels_file(shot, tmp_path, capsys):
    other = tmp_path / "mine.usda"
    assert main(["label", "add", str(shot), "--labels", str(other), "--source-time", "9", "--pose-time", "1"]) == 0
    assert other.is_file() and not (shot.parent / "shot_labels.usda").exists()
    capsys.readouterr()
    assert main(["label", "list", str(shot), "--labels", str(other), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 3


@pytest.mark.parametrize(
    "argv, message",
    [
        (["add", "{shot}", "--source-time", "9", "--pose-time", "1", "--source", "/Actor/Nope"], "no prim /Actor/Nope"),
        (["add", "{shot}", "--source-time", "9", "--pose-time", "1", "--pose-anim", "/Missing"], "no prim /Missing"),
        (["add", "{shot}", "--source-time", "500", "--pose-time", "1"], "outside"),
        (["add", "{shot}", "--source-time", "5", "--pose-time", "3"], "conflicting labels: /Correspondences/Label_01 already labels"),
        (["remove", "{shot}", "Label_77"], "no label named 'Label_77'"),
        (["import", "{shot}", "{missing}"], "file not found"),
        (["list", "{missing}"], "not found"),
    ],
)
def test_bad_input_exit_2_no_labels_file(shot, tmp_path, capsys, argv, message):
    argv = [a.format(shot=shot, missing=tmp_path / "missing.csv") for a in argv]
    assert main(["label", *argv]) == 2
    assert message in capsys.readouterr().err
    assert not (shot.parent / "shot_labels.usda").exists()
