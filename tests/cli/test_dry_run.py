"""``run --dry-run`` (checks, plan, nothing written), ``run --json`` and per-node timings, ``check`` on graphs."""

import json
from pathlib import Path

import pytest
from sample_shot import copy_sample_shot

from usdretarget.cli import main


@pytest.fixture
def shot(tmp_path):
    """The sample shot with the paper's graph as its /Graph (these tests set and check GPLVM node inputs)."""
    return copy_sample_shot(tmp_path / "shot", paper_graph=True)


def files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def edit_graph(shot: Path, old: str, new: str) -> None:
    graph = shot.parent / "graph.usda"
    text = graph.read_text()
    assert old in text
    graph.write_text(text.replace(old, new, 1))


def test_dry_run_prints_the_plan_and_writes_nothing(shot, capsys):
    before = files(shot.parent)
    assert main(["run", str(shot), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert files(shot.parent) == before  # no output, no model layer, no lock file
    lines = {line.split()[0]: line.split()[2] for line in out.splitlines() if line.startswith("  /Graph/")}
    assert lines["/Graph/ReadMarkers"] == "read" and lines["/Graph/Correspondences"] == "read"
    assert lines["/Graph/Train"] == "compute" and lines["/Graph/WriteAnimation"] == "compute"
    assert list(lines) == ["/Graph/ReadMarkers", "/Graph/Character", "/Graph/Stabilize", "/Graph/Correspondences",
                           "/Graph/Normalize", "/Graph/Prior", "/Graph/Align", "/Graph/Train", "/Graph/SourceMap",
                           "/Graph/TargetMap", "/Graph/WriteAnimation"]
    assert "would write" in out
    for name in ("shot_retargeted.usda", "shot_retarget.usdc", "shot_model.usdc"):
        assert name in out
    assert "labels      16 labelled pairs" in out


def test_dry_run_after_a_run_reuses_the_model(shot, capsys):
    assert main(["-q", "run", str(shot)]) == 0
    capsys.readouterr()
    before = files(shot.parent)
    assert main(["run", str(shot), "--dry-run", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    assert files(shot.parent) == before
    status = {n["path"]: n["status"] for n in plan["nodes"]}
    assert status["/Graph/Train"] == "reuse"
    assert status["/Graph/Prior"] == "skip" and status["/Graph/Align"] == "skip"
    assert status["/Graph/SourceMap"] == "compute"
    assert plan["dryRun"] is True and isinstance(plan["seconds"], float)
    assert not any(p.endswith("shot_model.usdc") for p in plan["wouldWrite"])
    assert plan["info"]["frames"] == 200


@pytest.mark.parametrize("old, new, message", [
    ("custom rel inputs:markers = </Actor/Markers>", "custom rel inputs:markers = </Character/Anim>",
     "/Graph/ReadMarkers.inputs:markers: /Character/Anim is a SkelAnimation, not a Points prim"),
    ("custom rel inputs:animation = </Character/Anim>", "custom rel inputs:animation = </Actor/Markers>",
     "/Graph/Character.inputs:animation: /Actor/Markers is a Points, not a SkelAnimation"),
    ("custom rel inputs:correspondences = </Correspondences>", "custom rel inputs:correspondences = </Actor>",
     "/Graph/Correspondences.inputs:correspondences: no RetargetLabel prim under /Actor"),
    ("custom rel inputs:correspondences = </Correspondences>", "custom rel inputs:correspondences = </Nowhere>",
     "/Graph/Correspondences.inputs:correspondences: no prim at /Nowhere"),
])
def test_dry_run_and_run_check_relationship_targets(shot, capsys, old, new, message):
    edit_graph(shot, old, new)
    before = files(shot.parent)
    assert main(["run", str(shot), "--dry-run"]) == 2
    assert message in capsys.readouterr().err
    assert main(["run", str(shot)]) == 2
    assert message in capsys.readouterr().err
    assert files(shot.parent) == before


def test_dry_run_reports_graph_and_input_problems(shot, capsys):
    edit_graph(shot, 'node:type = "TargetMap"', 'node:type = "NoSuchNode"')
    assert main(["run", str(shot), "--dry-run"]) == 2
    assert "/Graph/TargetMap: unknown node type 'NoSuchNode'" in capsys.readouterr().err


def test_dry_run_reports_a_missing_layer(shot, capsys):
    (shot.parent / "actor.usda").unlink()
    before = files(shot.parent)
    assert main(["run", str(shot), "--dry-run"]) == 2
    assert "actor.usda: layer not found" in capsys.readouterr().err
    assert files(shot.parent) == before


def test_dry_run_refuses_a_foreign_file_in_the_way(shot, capsys):
    (shot.parent / "shot_retargeted.usda").write_text("not usd")
    before = files(shot.parent)
    assert main(["run", str(shot), "--dry-run"]) == 2
    assert "shot_retargeted.usda: exists but cannot be read" in capsys.readouterr().err
    assert files(shot.parent) == before


def test_run_json_summary_with_per_node_timings(shot, capsys):
    assert main(["-q", "run", str(shot), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["graph"] == "/Graph"
    assert isinstance(summary["seconds"], float) and summary["seconds"] > 0
    assert summary["status"] == {"computed": 11}
    assert summary["info"]["frames"] == 200
    nodes = {n["path"]: n for n in summary["nodes"]}
    assert len(nodes) == 11 and all(isinstance(n["seconds"], float) for n in nodes.values())
    assert nodes["/Graph/Train"]["seconds"] > 0
    assert Path(summary["root"]).name == "shot_retargeted.usda"


def test_text_summary_shows_the_slowest_nodes(shot, capsys):
    assert main(["-q", "run", str(shot)]) == 0
    out = capsys.readouterr().out
    slowest = [line for line in out.splitlines() if line.startswith("slowest")]
    assert len(slowest) == 1 and slowest[0].count(" s") == 3 and "Train" in slowest[0]


# --------------------------------------------------------------------------------------------------- check
def test_check_reports_the_graph_problems_a_run_refuses(shot, capsys):
    assert main(["check", str(shot), "--no-usd-validators"]) == 0
    assert "no issues" in capsys.readouterr().out
    edit_graph(shot, "int inputs:maxIter = 250", "int inputs:maxIter = 250\n        int inputs:maxIterations = 3")
    edit_graph(shot, "token inputs:model.connect = </Graph/Train.outputs:model>",
               "token inputs:model.connect = </Graph/Align.outputs:latents>")  # SourceMap: type mismatch
    edit_graph(shot, "token inputs:prior.connect = </Graph/Prior.outputs:prior>",
               "token inputs:prior.connect = </Graph/Nowhere.outputs:prior>")  # Align: dangling
    assert main(["check", str(shot), "--no-usd-validators", "--json"]) == 1
    issues = [i for i in json.loads(capsys.readouterr().out) if i["code"] == "usdretarget:InvalidGraph"]
    by_path = {i["path"]: i["message"] for i in issues}
    assert len(issues) == 3, issues
    assert "TrainSGPLVM has no input 'maxIterations'" in by_path["/Graph/Train.inputs:maxIterations"]
    assert "type mismatch" in by_path["/Graph/SourceMap.inputs:model"]
    assert "dangling connection to /Graph/Nowhere.outputs:prior" in by_path["/Graph/Align.inputs:prior"]
    assert all(i["severity"] == "error" for i in issues)


def test_check_composes_the_override_layer(shot, capsys):
    assert main(["graph", "set", str(shot), "SourceMap.mode=offline"]) == 0
    override = shot.parent / "shot_overrides.usda"
    override.write_text(override.read_text().replace('token inputs:mode = "offline"', 'double inputs:mode = 2'))
    assert main(["check", str(shot), "--no-usd-validators"]) == 1
    out = capsys.readouterr().out
    assert "/Graph/SourceMap.inputs:mode: type mismatch: authored double, the port takes token" in out


def test_check_scene_problems_of_a_shot(shot, capsys):
    edit_graph(shot, "custom rel inputs:markers = </Actor/Markers>", "custom rel inputs:markers = </Character/Anim>")
    assert main(["check", str(shot), "--no-usd-validators"]) == 1
    assert "/Graph/ReadMarkers.inputs:markers: /Character/Anim is a SkelAnimation" in capsys.readouterr().out
