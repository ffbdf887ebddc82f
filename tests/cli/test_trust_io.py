"""The promises of issue 9 on the sample shot, through the CLI: importers never replace a user's file, bad
numeric options exit 2, labels go only to a labels layer usdretarget owns, conflicting labels exit 2, check
reports an unreadable sublayer, a damaged model layer is refused before any training."""

from __future__ import annotations

import gzip
import hashlib
import logging
import stat
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf

from usdretarget.cli import main
from usdretarget.io.capture import MarkerCapture
from usdretarget.io.llf import EXPECTED_HEADER
from usdretarget.io.trc import write_trc

USER_LAYERS = ("shot.usda", "graph.usda", "correspondences.usda", "actor.usda", "character.usda")


def _sha(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture
def shot(tmp_path):
    from usdretarget.sample_stages.generate import generate

    return generate(tmp_path / "shot")


def _llf(folder: Path) -> Path:
    rng = np.random.default_rng(0)
    rows = [",".join([f"10:00:00:{2 * i:02d}.000", "61"] + [f"{v:.6f}" for v in rng.uniform(0, 1, 61)])
            for i in range(6)]
    path = folder / "take.csv.gz"
    path.write_bytes(gzip.compress(("\n".join([",".join(EXPECTED_HEADER)] + rows) + "\n").encode()))
    return path


def _trc(folder: Path) -> Path:
    T, M = 5, 2
    capture = MarkerCapture(("a", "b"), np.arange(T * M * 3, dtype=float).reshape(T, M, 3), np.ones((T, M), bool),
                            np.arange(1, T + 1), 100.0, "mm", 0.001, folder / "cap.trc")
    write_trc(folder / "cap.trc", capture)
    return folder / "cap.trc"


# ------------------------------------------------------------------------------------ 1: importers' --out
@pytest.mark.parametrize("importer", ["llf", "c3d"])
@pytest.mark.parametrize("victim", USER_LAYERS)
def test_import_refuses_to_replace_a_shot_layer(shot, tmp_path, capsys, importer, victim):
    source = _llf(tmp_path) if importer == "llf" else _trc(tmp_path)
    before = _sha(shot.parent)
    assert main(["-q", f"import-{importer}", str(source), "--out", str(shot.parent / victim)]) == 2
    err = capsys.readouterr().err
    assert f"{victim}: exists and is not a layer written by a usdretarget importer" in err and "--force" in err
    assert _sha(shot.parent) == before


@pytest.mark.parametrize("importer", ["llf", "c3d"])
def test_import_replaces_its_own_layer_and_force_replaces_any(tmp_path, importer):
    source = _llf(tmp_path) if importer == "llf" else _trc(tmp_path)
    out = tmp_path / "take.usda"
    cmd = ["-q", f"import-{importer}", str(source), "--out", str(out)]
    assert main(cmd) == 0
    assert main(cmd) == 0  # its own import: replaced without --force
    out.write_text("#usda 1.0\n")  # now a user's file
    assert main(cmd) == 2 and out.read_text() == "#usda 1.0\n"
    assert main(cmd + ["--force"]) == 0
    assert Sdf.Layer.OpenAsAnonymous(str(out)).customLayerData["usdretarget"]["generator"].endswith(importer
                                                                                                  if importer == "c3d" else "llf")
    out.chmod(stat.S_IRUSR)
    try:
        assert main(cmd + ["--force"]) == 2  # read-only: never
    finally:
        out.chmod(0o644)
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


# ------------------------------------------------------------------------------- 8: numeric options
@pytest.mark.parametrize("argv, message", [
    (["--fps", "inf"], "--fps must be a finite number > 0 (got inf)"),
    (["--fps", "nan"], "--fps must be a finite number > 0 (got nan)"),
    (["--fps", "0"], "--fps must be a finite number > 0 (got 0)"),
    (["--fps", "-24"], "--fps must be a finite number > 0 (got -24)"),
    (["--start", "nan"], "--start must be a finite number (got nan)"),
    (["--start", "inf"], "--start must be a finite number (got inf)"),
    (["--start=-inf"], "--start must be a finite number (got -inf)"),
])
def test_import_llf_bad_numbers_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "take.usda"
    assert main(["-q", "import-llf", str(_llf(tmp_path)), "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("argv, message", [
    (["--start", "nan"], "--start must be a finite number"),
    (["--start", "inf"], "--start must be a finite number"),
])
def test_import_c3d_bad_numbers_exit_2(tmp_path, capsys, argv, message):
    out = tmp_path / "cap.usda"
    assert main(["-q", "import-c3d", str(_trc(tmp_path)), "--out", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("rate", ["inf", "nan", "0", "-100"])
def test_import_marker_csv_bad_rate_exit_2(tmp_path, capsys, rate):
    csv = tmp_path / "m.csv"
    csv.write_text("a.x,a.y,a.z\n1,2,3\n4,5,6\n")
    out = tmp_path / "m.usda"
    assert main(["-q", "import-c3d", str(csv), "--units", "mm", "--rate", rate, "--out", str(out)]) == 2
    assert "--rate must be a finite number > 0" in capsys.readouterr().err
    assert not out.exists()


# ------------------------------------------------------------------------------------ 2: labels layer
@pytest.mark.parametrize("victim", USER_LAYERS[1:] + ("shot_model.usdc",))
def test_label_add_refuses_any_layer_but_an_owned_labels_layer(shot, capsys, victim):
    before = _sha(shot.parent)
    target = shot.parent / victim
    if victim == "shot_model.usdc":
        assert main(["-q", "run", str(shot), "--no-progress"]) == 0
        before = _sha(shot.parent)
    for action in (["add", "--source-time", "8", "--pose-time", "5"], ["remove", "Label_01"]):
        argv = ["-q", "label", action[0], str(shot), *action[1:], "--labels", str(target)]
        assert main(argv) == 2
        assert "not a labels layer written by usdretarget label" in capsys.readouterr().err or victim.endswith(".usdc")
    assert _sha(shot.parent) == before


def test_label_import_refuses_a_shot_layer(shot, tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("source_time,pose_time\n8,5\n")
    before = _sha(shot.parent)
    assert main(["-q", "label", "import", str(shot), str(pairs), "--labels", str(shot.parent / "character.usda")]) == 2
    assert "character.usda: exists and is not a labels layer" in capsys.readouterr().err
    assert _sha(shot.parent) == before


def test_label_add_on_a_generated_output_refused(shot, capsys):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    before = _sha(shot.parent)
    for name in ("shot_retargeted.usda", "shot_retarget.usdc", "shot_model.usdc"):
        assert main(["-q", "label", "add", str(shot.parent / name), "--source-time", "8", "--pose-time", "5"]) == 2
        assert "not a shot; label the shot it was made from" in capsys.readouterr().err
    assert _sha(shot.parent) == before


@pytest.mark.parametrize("scope", ["/Character/Anim", "/Character/Anim/Labels", "/Actor/Markers",
                                   "/Correspondences/Label_01"])
def test_label_add_refuses_a_scope_that_is_not_scope_like(shot, capsys, scope):
    before = _sha(shot.parent)
    assert main(["-q", "label", "add", str(shot), "--source-time", "8", "--pose-time", "5", "--scope", scope]) == 2
    assert f"--scope {scope}" in capsys.readouterr().err
    assert _sha(shot.parent) == before


def test_label_add_new_scope_is_a_scope(shot):
    assert main(["-q", "label", "add", str(shot), "--source-time", "8", "--pose-time", "5", "--scope", "/MyLabels"]) == 0
    layer = Sdf.Layer.OpenAsAnonymous(str(shot.parent / "shot_labels.usda"))
    assert layer.GetPrimAtPath("/MyLabels").typeName == "Scope"


def test_label_add_refuses_a_pose_animation_without_samples(shot, capsys):
    extra = shot.parent / "shot_labels.usda"
    assert main(["-q", "label", "add", str(shot), "--source-time", "8", "--pose-time", "5"]) == 0
    layer = Sdf.Layer.FindOrOpen(str(extra))
    spec = Sdf.CreatePrimInLayer(layer, "/Library/Empty")
    spec.specifier, spec.typeName = Sdf.SpecifierDef, "SkelAnimation"
    layer.Save()
    before = _sha(shot.parent)
    assert main(["-q", "label", "add", str(shot), "--source-time", "9", "--pose-time", "1",
                 "--pose-anim", "/Library/Empty"]) == 2
    assert "/Library/Empty has no time-sampled blendShapeWeights" in capsys.readouterr().err
    assert _sha(shot.parent) == before


# --------------------------------------------------------------------------------- 6: label conflicts
def test_label_add_conflict_names_both_and_duplicate_is_kept_once(shot, capsys, caplog):
    assert main(["-q", "label", "add", str(shot), "--source-time", "6", "--pose-time", "9"]) == 2
    err = capsys.readouterr().err
    assert "conflicting labels: /Correspondences/Label_01 already labels /Actor/Markers at time 6" in err
    assert "/Library/Poses @ 1" in err and "/Library/Poses @ 9" in err
    assert not (shot.parent / "shot_labels.usda").exists()
    with caplog.at_level(logging.WARNING, logger="usdretarget"):
        assert main(["label", "add", str(shot), "--source-time", "6", "--pose-time", "1"]) == 0
    assert "duplicate not added" in capsys.readouterr().err
    assert not (shot.parent / "shot_labels.usda").exists()


def test_label_import_conflict_within_the_file_names_both_lines(shot, tmp_path, capsys):
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("source_time,pose_time\n8,5\n10,6\n8,7\n")
    for extra in ([], ["--replace"]):
        assert main(["-q", "label", "import", str(shot), str(pairs), *extra]) == 2
        err = capsys.readouterr().err
        assert "conflicting labels: line 2" in err and "line 4" in err
        assert not (shot.parent / "shot_labels.usda").exists()
    pairs.write_text("source_time,pose_time\n8,5\n8,5\n6,1\n")
    assert main(["label", "import", str(shot), str(pairs)]) == 0
    assert "imported 1 label(s)" in capsys.readouterr().err


def test_run_refuses_conflicting_labels_and_counts_duplicates_once(shot, capsys):
    corr = Sdf.Layer.FindOrOpen(str(shot.parent / "correspondences.usda"))
    label = corr.GetPrimAtPath("/Correspondences/Label_01")
    # a second label of Label_01's frame, in another (user) layer: same pose -> once; other pose -> conflict
    extra = Sdf.Layer.CreateNew(str(shot.parent / "more.usda"))
    copy = Sdf.CreatePrimInLayer(extra, "/Correspondences/Again")
    Sdf.CopySpec(corr, label.path, extra, copy.path)
    extra.Save()
    layer = Sdf.Layer.FindOrOpen(str(shot))
    layer.subLayerPaths.append("./more.usda")
    layer.Save()
    assert main(["run", str(shot), "--no-progress"]) == 0
    out = capsys.readouterr()
    assert ("/Correspondences/Again duplicates /Correspondences/Label_01" in out.err
            or "/Correspondences/Label_01 duplicates /Correspondences/Again" in out.err) and "counted once" in out.err
    assert "16 labelled pairs" in out.out
    extra.GetAttributeAtPath("/Correspondences/Again.poseTime").default = Sdf.TimeCode(7)
    extra.Save()
    assert main(["-q", "run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "conflicting labels /Correspondences/Again and /Correspondences/Label_01" in err or \
        "conflicting labels /Correspondences/Label_01 and /Correspondences/Again" in err


# ---------------------------------------------------------------------------------- 8: check
@pytest.mark.parametrize("damage", ["truncate", "garbage", "delete"])
def test_check_reports_an_unreadable_sublayer_naming_it(shot, capsys, damage):
    actor = shot.parent / "actor.usda"
    if damage == "truncate":
        actor.write_bytes(actor.read_bytes()[:3000])
    elif damage == "garbage":
        actor.write_bytes(b"\x00\x01 garbage " * 40)
    else:
        actor.unlink()
    assert main(["check", str(shot)]) == 1
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert f"{actor}: " in out and "usdretarget:UnreadableLayer" in out and "named @./actor.usda@" in out
    assert {"truncate": "truncated or corrupt", "garbage": "corrupt or not a USD layer", "delete": "not found"}[
        damage] in out


def test_check_on_a_truncated_file_itself_exits_2(shot, capsys):
    bad = shot.parent / "cut.usda"
    bad.write_bytes(shot.read_bytes()[:100])
    assert main(["check", str(bad)]) == 2
    assert "cut.usda: not a readable USD file" in capsys.readouterr().err


# ------------------------------------------------------------------------- 14: damaged model layer
@pytest.mark.parametrize("damage", ["truncate", "garbage", "user"])
def test_damaged_model_layer_refused_before_training(shot, capsys, damage):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    model = shot.parent / "shot_model.usdc"
    if damage == "truncate":
        model.write_bytes(model.read_bytes()[:20000])
    elif damage == "garbage":
        model.write_bytes(b"\x00garbage" * 500)
    else:
        user = Sdf.Layer.CreateNew(str(model))
        user.Save()
    before = _sha(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "retraining" not in err and "trained shared GPLVM" not in err
    expected = {"truncate": "truncated or corrupt", "garbage": "cannot be read as a USD layer",
                "user": "is not a usdretarget model layer"}[damage]
    assert "shot_model.usdc" in err and expected in err and "--force" in err
    assert _sha(shot.parent) == before


# ------------------------------------------------------------------------- 13: read-only outputs
@pytest.mark.parametrize("name", ["shot_retargeted.usda", "shot_retarget.usdc"])
def test_run_refuses_read_only_outputs_before_running(shot, capsys, name):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    target = shot.parent / name
    target.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    try:
        before = _sha(shot.parent)
        assert main(["run", str(shot), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"{name}: is read-only; refusing to replace it" in err
        assert "training" not in err and "trained" not in err
        assert _sha(shot.parent) == before
    finally:
        target.chmod(0o644)
