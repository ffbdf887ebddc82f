"""Papercuts: closed pipes, ``graph --png`` without matplotlib and its size, ``python -m usdretarget.realdata``."""

import subprocess
import sys
from pathlib import Path

import pytest

from usdretarget.cli import main


class ClosedPipe:
    """A stdout whose reader went away: every write raises BrokenPipeError (as a closed pipe does)."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


@pytest.mark.parametrize("argv", [["nodes"], ["graph", "SHOT"]])
def test_closed_pipe_exits_quietly(shot, monkeypatch, capsys, argv):
    argv = [str(shot) if a == "SHOT" else a for a in argv]
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "BrokenPipe" not in err


@pytest.mark.parametrize("argv", [["nodes"], ["graph", "SHOT"]])
def test_closed_pipe_in_a_real_process(shot, argv):
    argv = [str(shot) if a == "SHOT" else a for a in argv]
    proc = subprocess.Popen([sys.executable, "-m", "usdretarget.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the command prints anything (like `| head -0`)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert b"Traceback" not in err and b"BrokenPipeError" not in err, err.decode()


def test_closed_pipe_head_1(shot):
    """The shell pipeline of the issue: no traceback whatever the timing."""
    cmd = f"{sys.executable} -m usdretarget.cli graph {shot} | head -1"
    done = subprocess.run(["bash", "-c", cmd], capture_output=True, timeout=120)
    assert done.stdout.decode().startswith("/Graph  (12 nodes")
    assert b"Traceback" not in done.stderr


def test_png_without_matplotlib_exit_2(shot, tmp_path, monkeypatch, capsys):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    png = tmp_path / "g.png"
    assert main(["graph", str(shot), "--png", str(png)]) == 2
    assert "--png needs matplotlib" in capsys.readouterr().err
    assert not png.exists()


def test_png_size_follows_the_graph(shot, tmp_path):
    pytest.importorskip("matplotlib")
    from usdretarget.commands.graph import draw_png, figure_size
    from usdretarget.graph import default_registry, graph_from_spec, validate_graph
    from usdretarget.graph.runner import open_shot
    from usdretarget.graph.usd_graph import read_graph

    from sample_shot import copy_sample_shot

    stage, path = open_shot(copy_sample_shot(tmp_path / "paper", paper_graph=True))
    g = validate_graph(read_graph(stage, path), default_registry())
    width, height = figure_size(g)
    assert width == 16.0 and 3.0 < height < 4.0  # the paper's 10 layers: scaled to a landscape page, 2 rows at most
    small = validate_graph(graph_from_spec({"Model": {"type": "LoadModel", "inputs": {"modelPath": "m.usda"}}}),
                           default_registry())
    assert figure_size(small) == (6.0, 3.5)
    wide = {f"N{i}": {"type": "LoadModel", "inputs": {"modelPath": "m.usda"}} for i in range(6)}
    assert figure_size(validate_graph(graph_from_spec(wide), default_registry()))[1] > height  # 6 rows
    png = tmp_path / "g.png"
    draw_png(g, str(png))
    from PIL import Image

    with Image.open(png) as im:
        assert abs(im.size[0] - width * 120) <= 1 and abs(im.size[1] - height * 120) <= 1


def test_realdata_help_speaks_of_the_data(capsys):
    from usdretarget.realdata import main as realdata

    with pytest.raises(SystemExit):
        realdata(["--help"])
    text = capsys.readouterr().out
    assert "--facedata DIR" in text and "face data" in text
    assert "issue" not in text.lower()


def test_realdata_missing_facedata_exit_2(tmp_path, capsys):
    from usdretarget.realdata import main as realdata

    out = tmp_path / "out"
    assert realdata([str(out), "--facedata", str(tmp_path / "nope")]) == 2
    assert "nope: not a facedata folder" in capsys.readouterr().err
    assert not out.exists()


def test_realdata_facedata_option(facedata, tmp_path):
    from usdretarget.realdata import main as realdata

    out = tmp_path / "out"
    assert realdata([str(out), "--facedata", str(facedata), "--frames", "20", "--labels", "10"]) == 0
    assert (out / "shot.usda").is_file()
