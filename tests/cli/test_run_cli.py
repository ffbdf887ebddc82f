"""``usdretarget run / demo / nodes / graph``: exit codes, nothing written on bad input, options."""

import json
import shutil
from pathlib import Path


from usdretarget.cli import main





def outputs(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if "retarget" in p.name or p.suffix == ".usdc")


def test_validation_error_exit_2_nothing_written(shot, capsys):
    graph = shot.parent / "graph.usda"
    graph.write_text(graph.read_text().replace('node:type = "GenerativeTargetMap"', 'node:type = "NoSuchNode"'))
    assert main(["run", str(shot)]) == 2
    assert "/Graph/TargetMap: unknown node type 'NoSuchNode'" in capsys.readouterr().err
    assert outputs(shot.parent) == []


def test_type_mismatch_exit_2(shot, capsys):
    graph = shot.parent / "graph.usda"
    text = graph.read_text().replace("</Graph/Blend.outputs:model>", "</Graph/MarkerPCA.outputs:markerSpace>", 1)
    graph.write_text(text)
    assert main(["run", str(shot)]) == 2
    err = capsys.readouterr().err
    assert "/Graph/SourceMap.inputs:model: type mismatch" in err and "MarkerSpace" in err
    assert outputs(shot.parent) == []


def test_missing_shot_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.usda")]) == 2
    assert "nope.usda" in capsys.readouterr().err


def test_run_out_dir_and_summary(shot, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["-q", "run", str(shot), "--out", str(out), "--no-progress"]) == 0
    assert (out / "shot_retargeted.usda").is_file() and (out / "shot_retarget.usdc").is_file()
    text = capsys.readouterr().out
    for word in ("frames      200", "parameters  13", "time", "outputs", "/Character/Anim"):
        assert word in text, text
    # the output refers back to the shot from its own folder
    from pxr import Usd

    stage = Usd.Stage.Open(str(out / "shot_retargeted.usda"))
    assert len(stage.GetPrimAtPath("/Character/Anim").GetAttribute("blendShapeWeights").GetTimeSamples()) == 200


def test_graph_from_a_separate_file(shot, tmp_path):
    # move the graph out of the shot: --graph FILE adds it over the shot
    graph = shot.parent / "graph.usda"
    external = tmp_path / "pipeline_graph.usda"
    shutil.move(graph, external)
    (shot.parent / "shot.usda").write_text((shot.parent / "shot.usda").read_text().replace('@./graph.usda@,', ''))
    assert main(["-q", "run", str(shot), "--no-progress"]) == 2  # no graph on the stage
    assert main(["-q", "run", str(shot), "--graph", str(external), "--no-progress"]) == 0
    assert (shot.parent / "shot_retargeted.usda").is_file()


def test_graph_prim_path_option(shot, capsys):
    assert main(["-q", "graph", str(shot), "--graph", "/Nope"]) == 2
    assert "/Nope" in capsys.readouterr().err


def test_nodes_listing(capsys):
    assert main(["nodes"]) == 0
    text = capsys.readouterr().out
    for name in ("ReadMarkers", "StabilizeHead", "TrainSGPLVM", "SourceMap", "TargetMap", "CompletePose",
                 "WriteAnimation", "LoadModel", "(version 1)", "maxIter: int = "):
        assert name in text
    assert main(["nodes", "--json", "TrainSGPLVM"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data[0]["type"] == "TrainSGPLVM" and any(p["name"] == "modelPath" for p in data[0]["inputs"])
    assert main(["nodes", "Bogus"]) == 2


def test_graph_listing_and_png(shot, tmp_path, capsys):
    png = tmp_path / "graph.png"
    assert main(["graph", str(shot), "--png", str(png)]) == 0
    text = capsys.readouterr().out
    assert "/Graph/Train  FitLinearMap v2" in text
    assert "/Graph/Blend  FitBlend v1" in text
    assert "model <- /Graph/Blend.outputs:model" in text
    assert "markers -> /Actor/Markers" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_graph_png_without_matplotlib(shot, tmp_path, monkeypatch, capsys):
    import builtins

    real = builtins.__import__

    def no_mpl(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError("no matplotlib")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_mpl)
    assert main(["graph", str(shot), "--png", str(tmp_path / "g.png")]) == 2  # bad input: the option needs a missing extra
    assert "needs matplotlib" in capsys.readouterr().err


def test_demo_into_new_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["-q", "demo", "shot", "--no-progress"]) == 0
    assert (tmp_path / "shot" / "shot_retargeted.usda").is_file()
    assert (tmp_path / "shot" / "shot.usda").is_file()
    assert main(["-q", "demo", "shot"]) == 2  # not empty any more
    assert main(["-q", "demo", "--no-progress"]) == 0  # default: a new folder in the cwd
    assert (tmp_path / "usdretarget_demo" / "shot_retargeted.usda").is_file()


def test_progress_only_on_a_tty(monkeypatch):
    import io

    from usdretarget.progress import Progress, progress_enabled

    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delenv("CI", raising=False)
    assert progress_enabled(Tty()) and not progress_enabled(io.StringIO())
    monkeypatch.setenv("CI", "1")
    assert not progress_enabled(Tty())
    monkeypatch.delenv("CI")
    stream = Tty()
    with Progress(3, "training", stream=stream) as bar:
        for _ in range(3):
            bar.update()
    assert "training [" in stream.getvalue() and "3/3" in stream.getvalue()
    quiet = io.StringIO()
    with Progress(3, "training", stream=quiet) as bar:
        bar.update(3)
    assert quiet.getvalue() == ""


def test_labels_layer_beside_the_shot_is_composed(shot, capsys):
    # SHOT_labels.usda (written by `usdretarget label`) deactivates some labels: the run sees fewer pairs
    labels = shot.with_name("shot_labels.usda")
    labels.write_text('#usda 1.0\n(\n    timeCodesPerSecond = 24\n)\n\nover "Correspondences"\n{\n'
                      '    over "Label_01" (\n        active = false\n    )\n    {\n    }\n'
                      '    over "Label_02" (\n        active = false\n    )\n    {\n    }\n}\n')
    before = labels.read_bytes()
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    assert "14 labelled pairs" in capsys.readouterr().out
    assert labels.read_bytes() == before
    assert main(["-q", "run", str(shot), "--no-progress", "--no-labels"]) == 0
    assert "16 labelled pairs" in capsys.readouterr().out
    assert main(["-q", "run", str(shot), "--labels", str(shot.with_name("nope.usda"))]) == 2


def test_node_failure_exit_1_nothing_written(shot, monkeypatch, capsys):
    import usdretarget_nodes.generative as generative

    def boom(self, ctx, model, latents):
        raise RuntimeError("simulated failure")

    monkeypatch.setattr(generative.GenerativeTargetMap, "compute", boom)
    assert main(["run", str(shot), "--no-progress"]) == 1
    assert "/Graph/TargetMap (GenerativeTargetMap) failed: simulated failure" in capsys.readouterr().err
    assert not (shot.parent / "shot_retargeted.usda").exists()
    assert not (shot.parent / "shot_retarget.usdc").exists()


def test_source_input_of_the_wrong_kind_is_refused_before_running(shot, capsys):
    """The source map's markers input takes a MarkerSet or a ParameterSource, checked at validation time."""
    graph = shot.parent / "graph.usda"
    text = graph.read_text()
    wrong = text.replace("token inputs:markers.connect = </Graph/Stabilize.outputs:markers>",
                         "token inputs:markers.connect = </Graph/Stabilize.outputs:transforms>")
    assert wrong.count("outputs:transforms>") > text.count("outputs:transforms>")
    graph.write_text(wrong)
    assert main(["run", str(shot)]) == 2
    err = capsys.readouterr().err
    assert "inputs:markers: type mismatch" in err and "MarkerSet|ParameterSource" in err
    assert outputs(shot.parent) == []
