"""Issue 9 on the sample shot, through the CLI: bad input exits 2 before anything runs and writes nothing; every
layer of the shot must open; per-shot override layers keep the shot's metadata; generated files live in the
output folder; a lock per shot output folder."""

import hashlib
import logging
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdretarget.cli import main





def snapshot(folder: Path) -> dict[str, str]:
    """{file name: sha256} of every file in ``folder`` (hidden ones included)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


def add_input(shot: Path, node: str, line: str) -> None:
    """Author ``line`` (an input attribute) on ``/Graph/<node>`` of the sample graph."""
    edit(shot.parent / "graph.usda", f'def RetargetNode "{node}"\n    {{\n', f'def RetargetNode "{node}"\n    {{\n        {line}\n')


def weights_samples(root: Path) -> tuple[list[float], np.ndarray]:
    stage = Usd.Stage.Open(str(root))
    attr = stage.GetPrimAtPath("/Character/Anim").GetAttribute("blendShapeWeights")
    times = attr.GetTimeSamples()
    return times, np.array([np.array(attr.Get(t)) for t in times])


# ------------------------------------------------------------------------------- item 3: generated prims
def test_cleaned_path_on_a_user_prim_exit_2_naming_both(shot, capsys):
    add_input(shot, "SourceMap", 'custom token inputs:cleanedPath = "/Character/Anim"')
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/SourceMap.inputs:cleanedPath" in err and "/Character/Anim" in err
    assert "character.usda" in err and "SkelAnimation" in err
    assert "trained shared GPLVM" not in err  # refused before any compute
    assert snapshot(shot.parent) == before


def test_cleaned_path_not_absolute_exit_2(shot, capsys):
    add_input(shot, "SourceMap", 'custom token inputs:cleanedPath = "MarkersCleaned"')
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    assert "/Graph/SourceMap.inputs:cleanedPath" in capsys.readouterr().err
    assert snapshot(shot.parent) == before


def test_default_cleaned_path_on_a_user_prim_exit_2(shot, capsys):
    (shot.parent / "extra.usda").write_text('#usda 1.0\nover "Actor"\n{\n    def Xform "MarkersCleaned"\n    {\n    }\n}\n')
    edit(shot, "@./character.usda@", "@./character.usda@,\n        @./extra.usda@")
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/SourceMap.inputs:cleanedPath (default '/Actor/MarkersCleaned')" in err and "extra.usda" in err
    assert snapshot(shot.parent) == before


def test_generated_prim_over_a_user_prim_refused_at_commit(shot, monkeypatch, capsys):
    # a writer that bypasses the input checks still cannot replace a user prim: the commit refuses it
    import usdretarget_nodes.generative as generative
    from pxr import Sdf

    def write(self, ctx, outputs, **inputs):
        Sdf.CreatePrimInLayer(ctx.output.layer, "/Character/Anim").specifier = Sdf.SpecifierDef
        ctx.output.layer.GetPrimAtPath("/Character/Anim").typeName = "Points"

    monkeypatch.setattr(generative.GenerativeSourceMap, "write", write)
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Character/Anim (Points) would replace the user's prim defined in" in err and "character.usda" in err
    assert snapshot(shot.parent) == before


def test_cleaned_path_free_prim_is_written(shot):
    add_input(shot, "SourceMap", 'custom token inputs:cleanedPath = "/Actor/Clean"')
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    stage = Usd.Stage.Open(str(shot.parent / "shot_retargeted.usda"))
    assert stage.GetPrimAtPath("/Actor/Clean").GetTypeName() == "Points"
    assert stage.GetPrimAtPath("/Character/Anim").GetTypeName() == "SkelAnimation"


# ------------------------------------------------------------------------------- item 4: layers of the stack
def test_missing_sublayer_exit_2_naming_it(shot, capsys):
    (shot.parent / "correspondences.usda").unlink()
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "correspondences.usda: layer not found" in err and "shot.usda" in err
    assert "prim" not in err.split("layer not found")[0]
    assert snapshot(shot.parent) == before


def test_sublayer_syntax_error_names_file_and_line(shot, capsys):
    edit(shot.parent / "graph.usda", 'def RetargetNode "Standardize"', 'def RetargetNode "Standardize" {{')
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "graph.usda: cannot be parsed" in err
    assert "graph.usda:" in err.split("cannot be parsed", 1)[1]  # USD's file:line
    assert "no RetargetGraph" not in err
    assert snapshot(shot.parent) == before


def test_missing_reference_and_payload_exit_2(shot, capsys):
    (shot.parent / "extra.usda").write_text('#usda 1.0\ndef "Extra" (\n    references = @./gone.usda@</X>\n)\n{\n}\n')
    edit(shot, "@./character.usda@", "@./character.usda@,\n        @./extra.usda@")
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "gone.usda: layer not found" in err and "extra.usda" in err
    (shot.parent / "extra.usda").write_text('#usda 1.0\ndef "Extra" (\n    payload = @./gone2.usda@</X>\n)\n{\n}\n')
    assert main(["run", str(shot), "--no-progress"]) == 2
    assert "gone2.usda: layer not found" in capsys.readouterr().err


def test_unparsable_graph_file_and_labels_layer_exit_2(shot, tmp_path, capsys):
    bad = tmp_path / "other_graph.usda"
    bad.write_text("#usda 1.0\ndef RetargetGraph \"G\" {{\n")
    assert main(["run", str(shot), "--graph", str(bad), "--no-progress"]) == 2
    assert "other_graph.usda: cannot be parsed" in capsys.readouterr().err
    labels = shot.parent / "shot_labels.usda"
    labels.write_text("#usda 1.0\nover \"Correspondences\" {{\n")
    assert main(["run", str(shot), "--no-progress"]) == 2
    assert "shot_labels.usda: cannot be parsed" in capsys.readouterr().err


# ------------------------------------------------------------------------------- item 5: override root layer
OVERRIDE = textwrap.dedent("""\
    #usda 1.0
    (
        framesPerSecond = 24
        timeCodesPerSecond = 24
        subLayers = [@./shot.usda@]
    )

    over "Graph"
    {
        over "SourceMap"
        {
            token inputs:mode = "offline"    # the smoother instead of the online filter
        }

        over "Train"
        {
            token inputs:channelWeighting = "none"    # every channel alike
        }
    }
    """)  # the README's per-shot override example, exactly


def test_override_root_takes_the_shot_metadata_and_time_codes(shot):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    override = shot.parent / "shot_offline.usda"
    override.write_text(OVERRIDE)
    assert main(["-q", "run", str(override), "--no-progress"]) == 0
    root = shot.parent / "shot_offline_retargeted.usda"
    stage = Usd.Stage.Open(str(root))
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1.0, 200.0)
    assert stage.GetDefaultPrim().GetPath() == "/Character"
    assert stage.GetMetadata("metersPerUnit") == 0.01 and stage.GetMetadata("upAxis") == "Y"
    times, values = weights_samples(root)
    ref_times, ref_values = weights_samples(shot.parent / "shot_retargeted.usda")
    assert times == ref_times and len(times) == 200
    assert not np.allclose(values, ref_values)  # the override (offline) did apply
    from pxr import Sdf

    generated = Sdf.Layer.FindOrOpen(str(shot.parent / "shot_offline_retarget.usdc"))
    assert generated.defaultPrim == "Character" and generated.startTimeCode == 1 and generated.endTimeCode == 200


def test_override_root_without_time_metadata_over_a_30fps_shot_exit_2(shot, capsys):
    edit(shot, "framesPerSecond = 24", "framesPerSecond = 30")
    edit(shot, "timeCodesPerSecond = 24", "timeCodesPerSecond = 30")
    override = shot.parent / "shot_offline.usda"
    override.write_text(OVERRIDE.replace("    framesPerSecond = 24\n", "").replace("    timeCodesPerSecond = 24\n", ""))
    before = snapshot(shot.parent)
    assert main(["run", str(override), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "shot_offline.usda: authors no timeCodesPerSecond/framesPerSecond" in err and "30" in err
    assert snapshot(shot.parent) == before


# ------------------------------------------------------------------------------- item 7: inputs checked first
def test_bad_model_path_suffix_exit_2_no_model_written(shot, capsys):
    edit(shot.parent / "graph.usda", "@./shot_model.usdc@", "@./shot_model.txt@")
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/Blend.inputs:modelPath" in err and ".usdc" in err
    assert "trained shared GPLVM" not in err
    assert snapshot(shot.parent) == before


COMPLETE_POSE = """
    def RetargetNode "Pose"
    {{
        custom token inputs:model
        token inputs:model.connect = </Graph/Train.outputs:model>
        custom token[] inputs:knownNames = [{names}]
        custom double[] inputs:knownValues = [{values}]
        uniform token node:type = "GenerativeCompletePose"
        uniform int node:version = 1
        custom token outputs:pose
    }}
}}
"""


def _add_pose_node(shot: Path, names: str, values: str) -> None:
    graph = shot.parent / "graph.usda"
    text = graph.read_text().rstrip()
    assert text.endswith("}")
    graph.write_text(text[:-1] + COMPLETE_POSE.format(names=names, values=values))


def test_unknown_known_names_exit_2_before_training(shot, capsys):
    _add_pose_node(shot, '"smileL", "noSuchControl"', "0.5, 1")
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/Pose.inputs:knownNames" in err and "noSuchControl" in err
    assert "trained shared GPLVM" not in err
    assert snapshot(shot.parent) == before


def test_known_names_of_the_character_run(shot):
    _add_pose_node(shot, '"smileL", "jawRotate"', "0.5, 10")
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0


def test_failure_after_training_leaves_no_model_layer(shot, monkeypatch, capsys):
    import usdretarget_nodes.generative as generative

    def boom(self, ctx, model, latents):
        raise RuntimeError("injected")

    monkeypatch.setattr(generative.GenerativeTargetMap, "compute", boom)
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 1
    assert snapshot(shot.parent) == before  # no model layer, no output, no temporary file


# ------------------------------------------------------------------------------- item 9: where files go
def test_model_layer_goes_to_the_output_folder(shot, tmp_path):
    out = tmp_path / "out"
    before = snapshot(shot.parent)
    assert main(["-q", "run", str(shot), "--out", str(out), "--no-progress"]) == 0
    assert snapshot(shot.parent) == before
    assert sorted(p.name for p in out.iterdir()) == ["shot_model.usdc", "shot_retarget.usdc", "shot_retargeted.usda"]


@pytest.mark.parametrize("path", ["../escaped.usdc", "/tmp/usdretarget_abs_model.usdc", "./sub/../../x.usdc"])
def test_model_path_escaping_the_output_folder_exit_2(shot, capsys, path):
    edit(shot.parent / "graph.usda", "@./shot_model.usdc@", f"@{path}@")
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "/Graph/Blend.inputs:modelPath" in err and "LoadModel" in err
    assert snapshot(shot.parent) == before
    assert not Path("/tmp/usdretarget_abs_model.usdc").exists()


def test_load_model_may_read_a_shared_model_outside(shot, tmp_path):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    shared = tmp_path / "shared_models"
    shared.mkdir()
    shutil.copyfile(shot.parent / "shot_model.usdc", shared / "face.usdc")
    graph = shot.parent / "graph.usda"
    text = graph.read_text()
    start = text.index('    def RetargetNode "Standardize"')
    end = text.index('    def RetargetNode "SourceMap"')
    load = ('    def RetargetNode "Blend"\n    {\n        custom asset inputs:modelPath = @../shared_models/face.usdc@\n'
            '        uniform token node:type = "LoadModel"\n        uniform int node:version = 1\n'
            '        custom token outputs:model\n    }\n\n')
    graph.write_text(text[:start] + load + text[end:])
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0


def test_two_shots_sharing_one_graph_file_keep_their_own_models(shot, tmp_path, caplog):
    import logging

    shared = tmp_path / "pipeline"
    shared.mkdir()
    shutil.move(shot.parent / "paper_graph.usda", shared / "graph.usda")  # the paper graph: the GPLVM's model layer
    edit(shared / "graph.usda", "@./shot_paper_model.usdc@", "@./model.usdc@")
    shots = []
    for name in ("s010", "s020"):
        folder = tmp_path / name
        folder.mkdir()
        for f in shot.parent.glob("*.usda"):
            shutil.copyfile(f, folder / f.name)
        edit(folder / "shot.usda", "@./graph.usda@", "@../pipeline/graph.usda@")
        (folder / "shot.usda").rename(folder / f"{name}.usda")
        shots.append(folder / f"{name}.usda")
    # a third shot in the same folder as s010, on the same graph
    shutil.copyfile(shots[0], shots[0].parent / "s011.usda")
    shots.append(shots[0].parent / "s011.usda")
    from usdretarget.graph.runner import run_shot

    first = [run_shot(s) for s in shots]
    assert [r.result.status["/PaperGraph/Train"] for r in first] == ["computed"] * 3
    models = [s.parent / f"{s.stem}_model.usdc" for s in shots]
    assert all(m.is_file() for m in models) and not (shared / "model.usdc").exists()
    stamps = [m.stat().st_mtime_ns for m in models]
    with caplog.at_level(logging.INFO, logger="usdretarget"):
        second = [run_shot(s) for s in shots]
    assert [r.result.status["/PaperGraph/Train"] for r in second] == ["loaded"] * 3
    assert [m.stat().st_mtime_ns for m in models] == stamps
    assert "retraining" not in caplog.text


RUN_CLI = "import sys; from usdretarget.cli import main; raise SystemExit(main(sys.argv[1:]))"


def _run_in_read_only_folder(folder: Path, args: list[str]) -> subprocess.CompletedProcess:
    """Run the CLI with ``folder`` really read-only: chmod for an ordinary user; for root (whom permissions do not
    stop) a read-only bind mount in a private mount namespace.  Skips when neither can be had."""
    cli = [sys.executable, "-c", RUN_CLI, *args]
    if os.geteuid() != 0:
        os.chmod(folder, 0o555)
        try:
            return subprocess.run(cli, capture_output=True, text=True)
        finally:
            os.chmod(folder, 0o755)
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        pytest.skip("root without unshare/mount: cannot make a folder read-only for root")
    script = 'mount --bind "$0" "$0" && mount -o remount,bind,ro "$0" && touch "$0/.probe" 2>/dev/null && exit 97; exec "$@"'
    proc = subprocess.run(["unshare", "-m", "sh", "-c", script, str(folder), *cli], capture_output=True, text=True)
    if proc.returncode == 97 or "unshare:" in proc.stderr or "mount:" in proc.stderr:
        pytest.skip(f"cannot make a read-only mount here: {proc.stderr.strip()[:200]}")
    return proc


def test_read_only_shot_folder_with_writable_out(shot, tmp_path):
    out = tmp_path / "out"
    before = snapshot(shot.parent)
    proc = _run_in_read_only_folder(shot.parent, ["-q", "run", str(shot), "--out", str(out), "--no-progress"])
    assert proc.returncode == 0, proc.stderr
    assert snapshot(shot.parent) == before
    assert (out / "shot_model.usdc").is_file() and (out / "shot_retargeted.usda").is_file()


def test_read_only_shot_folder_without_out_exit_2_nothing_written(shot):
    """The control: the same read-only folder without --out cannot take the outputs (so the test above proves
    that --out keeps every write out of the shot folder)."""
    before = snapshot(shot.parent)
    proc = _run_in_read_only_folder(shot.parent, ["-q", "run", str(shot), "--no-progress"])
    assert proc.returncode == 2, proc.stderr
    assert str(shot.parent) in proc.stderr
    assert snapshot(shot.parent) == before


# ------------------------------------------------------------------------------- item 12: the lock
HOLDER = textwrap.dedent("""\
    import sys, time
    from usdretarget.lock import ShotLock
    with ShotLock(sys.argv[1], "shot", command="holder test"):
        print("locked", flush=True)
        time.sleep(float(sys.argv[2]))
    """)


def _hold(folder: Path, seconds: float) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder), str(seconds)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_second_run_of_a_locked_shot_exit_2_naming_the_holder(shot, capsys):
    proc = _hold(shot.parent, 30)
    try:
        before = snapshot(shot.parent)
        assert main(["run", str(shot), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert f"pid {proc.pid}" in err and "host" in err and "started" in err
        assert snapshot(shot.parent) == before
    finally:
        proc.kill()
        proc.wait()


def test_second_run_waits_for_the_holder(shot):
    proc = _hold(shot.parent, 1.0)
    try:
        assert main(["-q", "run", str(shot), "--no-progress", "--wait", "60"]) == 0
    finally:
        proc.wait()
    assert not (shot.parent / ".shot_retarget.lock").exists()


def test_stale_lock_of_a_killed_run_is_taken_over(shot, capsys):
    proc = _hold(shot.parent, 60)
    proc.kill()
    proc.wait()
    assert (shot.parent / ".shot_retarget.lock").is_file()  # left behind by the killed run
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert "stale lock" in err and f"pid {proc.pid}" in err
    assert not (shot.parent / ".shot_retarget.lock").exists()


# ------------------------------------------------------------------------------- item 14: run --force
@pytest.mark.parametrize("name", ["shot_model.usdc", "shot_retarget.usdc", "shot_retargeted.usda"])
def test_damaged_file_at_a_generated_name_refused_then_replaced_with_force(shot, capsys, caplog, name):
    damaged = shot.parent / name
    damaged.write_bytes(b"PXR-USDC\x00\x00garbage")
    with caplog.at_level(logging.INFO, logger="usdretarget"):
        assert main(["run", str(shot), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert name in err and "--force" in err
    assert "retraining" not in caplog.text and "training" not in err
    assert damaged.read_bytes() == b"PXR-USDC\x00\x00garbage"
    assert main(["-q", "run", str(shot), "--no-progress", "--force"]) == 0
    assert Usd.Stage.Open(str(shot.parent / "shot_retargeted.usda")).GetPrimAtPath("/Character/Anim")
    assert Sdf.Layer.OpenAsAnonymous(str(damaged)) is not None


def test_read_only_model_layer_refused_even_with_force(shot, capsys):
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    model = shot.parent / "shot_model.usdc"
    add_input(shot, "Train", 'token inputs:channelWeighting = "none"')  # new inputs: the model must be retrained and replaced
    os.chmod(model, 0o444)
    before = snapshot(shot.parent)
    assert main(["run", str(shot), "--no-progress", "--force"]) == 2
    assert "read-only" in capsys.readouterr().err
    assert snapshot(shot.parent) == before


def test_stale_model_temp_of_a_dead_run_removed(shot):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = shot.parent / f".shot_model.usdc.tmp-{int(dead.stdout)}-0123abcd.usdc"
    stale.write_bytes(b"partial")
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    assert not stale.exists()
    assert not [p for p in shot.parent.iterdir() if ".tmp-" in p.name]


def test_default_graph_reuses_its_model_layer_while_inputs_match(shot, caplog):
    """The sample's /Graph (generative): the second run loads shot_model.usdc (the fit and what only it needed are
    skipped) with the same animation; a changed fit input retrains it, saying why."""
    from usdretarget.graph.runner import run_shot

    first = run_shot(shot)
    model = shot.parent / "shot_model.usdc"
    assert first.result.status["/Graph/Train"] == first.result.status["/Graph/Blend"] == "computed"
    times, w1 = weights_samples(shot.parent / "shot_retargeted.usda")
    stamp = model.stat().st_mtime_ns
    second = run_shot(shot)
    assert second.result.status["/Graph/Blend"] == "loaded" and model.stat().st_mtime_ns == stamp
    assert second.result.status["/Graph/Train"] == second.result.status["/Graph/MarkerPCA"] == "skipped"
    times2, w2 = weights_samples(shot.parent / "shot_retargeted.usda")
    assert times2 == times and np.array_equal(w1, w2)
    add_input(shot, "Train", 'token inputs:channelWeighting = "none"')
    with caplog.at_level(logging.INFO, logger="usdretarget"):
        third = run_shot(shot)
    assert third.result.status["/Graph/Train"] == third.result.status["/Graph/Blend"] == "computed"
    assert "retraining" in caplog.text and "trained on other inputs" in caplog.text
