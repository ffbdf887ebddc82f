"""Train once, map many: a shot loading a model another shot of the batch trains runs after it; a cycle, a model
nobody produces, or a failed producer are reported per shot."""

from __future__ import annotations

from pathlib import Path

import pytest

from usdretarget.batch import run_batch
from usdretarget.usd.diff import diff_layers
from usdretarget.graph.usd_graph import author_node
from usdretarget.sample_stages import shared_model
from usdretarget_nodes import LoadModel
from pxr import Usd


@pytest.fixture
def sample(tmp_path) -> tuple[Path, Path]:
    return shared_model.generate(tmp_path / "shared")


def _result(report, stem):
    return next(r for r in report.shots if Path(r.path).stem == stem)


def test_generation_is_deterministic(tmp_path):
    a = shared_model.generate(tmp_path / "a")[0].parents[1]
    b = shared_model.generate(tmp_path / "b")[0].parents[1]
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == 8
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert all((a / f).read_bytes() == (b / f).read_bytes() for f in files)


def test_trains_once_then_maps_the_dependent(sample):
    train, mapped = sample
    report = run_batch([mapped, train], workers=2)  # listed dependent first: the plan orders them
    assert report.exit_code == 0, report.table()
    assert _result(report, "s020").after == [_result(report, "s010").name]
    assert (train.parent / "s010_model.usdc").is_file()
    assert (mapped.parent / "s020_retarget.usdc").is_file()
    assert not list(mapped.parent.glob("*model*"))  # the mapping shot trains nothing
    assert _result(report, "s020").outcome.labels is None
    stage = Usd.Stage.Open(str(mapped.parent / "s020_retargeted.usda"))
    anim = stage.GetPrimAtPath("/Character/Anim")
    assert len(anim.GetAttribute("blendShapeWeights").GetTimeSamples()) == 200


def test_model_nobody_trains_fails_that_shot(sample):
    _train, mapped = sample
    report = run_batch([mapped], workers=1)
    r = _result(report, "s020")
    assert report.exit_code == 1 and r.outcome.exit_code == 2
    assert "/Graph/Model.inputs:modelPath" in r.outcome.message and "no shot of the batch trains it" in r.outcome.message


def test_out_root_reads_the_model_the_batch_wrote_there(sample, tmp_path):
    """With an output root the training shot writes its model under it; the dependent reads that one (its
    LoadModel path names the home beside the training shot, where nothing is written)."""
    train, mapped = sample
    out = tmp_path / "out"
    report = run_batch([train, mapped], workers=2, out_root=out)
    assert report.exit_code == 0, report.table()
    assert _result(report, "s020").after == [_result(report, "s010").name]
    assert (out / "s010" / "s010_model.usdc").is_file() and not (train.parent / "s010_model.usdc").exists()
    assert (out / "s020" / "s020_retarget.usdc").is_file()
    # the same animation as the run without an output root
    beside = run_batch([train, mapped], workers=1)
    assert beside.exit_code == 0
    assert diff_layers(out / "s020" / "s020_retarget.usdc", mapped.parent / "s020_retarget.usdc") == []


def test_usdretarget_test_on_a_shared_model_batch(sample, tmp_path, capsys):
    """`usdretarget test` runs into a temporary output root: the dependent still finds the model."""
    from usdretarget.cli import main

    train, mapped = sample
    golden = tmp_path / "golden"
    assert main(["-q", "test", str(train), str(mapped), "--golden", str(golden), "--update"]) == 0
    assert main(["-q", "test", str(train), str(mapped), "--golden", str(golden)]) == 0
    assert "2 of 2 shot(s) passed" in capsys.readouterr().out


def test_failed_producer_fails_its_dependents(sample):
    train, mapped = sample
    (train.parent / "s010_model.usdc").write_text("a user's file\n", encoding="utf-8")  # refused at run time
    report = run_batch([train, mapped], workers=2)
    assert _result(report, "s010").outcome.exit_code == 2
    r = _result(report, "s020")
    assert r.outcome.status == "failed" and r.outcome.exit_code == 1
    assert r.outcome.message == f"not run: it loads the model of {_result(report, 's010').name}, which failed"


def test_unreadable_producer_is_named(sample):
    train, mapped = sample
    (train.parent / "actor.usda").write_text("broken\n", encoding="utf-8")
    report = run_batch([train, mapped], workers=1)
    assert _result(report, "s010").outcome.exit_code == 2
    message = _result(report, "s020").outcome.message
    assert "no shot of the batch trains it" in message and "could not be read" in message


def test_cycle_fails_both_shots(sample):
    train, _mapped = sample
    # two training shots, each also loading the model the other trains
    other = shared_model.write_training_shot(train.parents[1] / "s030", "s030", shared_model.performance(200, 3),
                                             "../character.usda")
    for shot, model in ((train, "../s030/s030_model.usdc"), (other, "../s010/s010_model.usdc")):
        stage = Usd.Stage.Open(str(shot.parent / "graph.usda"))
        author_node(stage, "/Graph/Other", LoadModel, values={"modelPath": model})
        stage.GetRootLayer().Save()
    report = run_batch([train, other], workers=1)
    for stem in ("s010", "s030"):
        r = _result(report, stem)
        assert r.outcome.exit_code == 2 and "model dependency cycle" in r.outcome.message
    assert not (train.parent / "s010_model.usdc").exists()
