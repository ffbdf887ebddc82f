"""``usdretarget batch FOLDER``: which USD files under a folder are shots."""

from pathlib import Path

import pytest
from sample_shot import copy_sample_shot

from usdretarget.errors import InputError
from usdretarget.graph.runner import run_shot
from usdretarget.sample_stages import shared_model
from usdretarget.usd.shot_discovery import find_shots


def test_sample_shot_folder_is_one_shot_before_and_after_a_run(tmp_path):
    shot = copy_sample_shot(tmp_path / "shot")
    # actor/character/correspondences/graph are composed by shot.usda; paper_graph.usda is a graph file
    assert find_shots(tmp_path) == [shot.resolve()]
    run_shot(shot)
    labels = shot.parent / "shot_labels.usda"
    from usdretarget.usd.labels import LabelEditor

    editor = LabelEditor(shot)
    editor.add(source_time=30.0, pose_time=2.0, replace=True)
    editor.save()
    assert labels.is_file()
    # the generated root (which sublayers the shot), the model and the labels layer are not shots
    assert find_shots(tmp_path) == [shot.resolve()]


def test_shared_model_sample_is_two_shots(tmp_path):
    train, mapped = shared_model.generate(tmp_path / "shared")
    assert find_shots(tmp_path / "shared") == sorted([train.resolve(), mapped.resolve()])


def test_unreadable_root_is_kept_so_its_run_reports_it(tmp_path):
    shot = copy_sample_shot(tmp_path / "a")
    broken = tmp_path / "b" / "b.usda"
    broken.parent.mkdir()
    broken.write_text("#usda 1.0\ndef Xform \"X\" {\n", encoding="utf-8")
    assert find_shots(tmp_path) == [shot.resolve(), broken.resolve()]


def test_roots_without_a_graph_need_graph_option(tmp_path):
    scene = tmp_path / "s" / "scene.usda"
    scene.parent.mkdir()
    scene.write_text('#usda 1.0\ndef Xform "World" {}\n', encoding="utf-8")
    with pytest.raises(InputError, match="holds no shot"):
        find_shots(tmp_path)
    assert find_shots(tmp_path, need_graph=False) == [scene.resolve()]


def test_not_a_folder(tmp_path):
    with pytest.raises(InputError, match="not a folder"):
        find_shots(tmp_path / "missing")


def test_batch_cli_takes_a_folder(tmp_path, capsys):
    from usdretarget.cli import main

    shared_model.generate(tmp_path / "shared")
    assert main(["batch", str(tmp_path / "shared"), "--workers", "1", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "s010.usda" in out and "s020.usda" in out and "2 of 2 shot(s) succeeded" in out
    assert (Path(tmp_path / "shared" / "s020" / "s020_retarget.usdc")).is_file()
