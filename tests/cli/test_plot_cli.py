"""``usdretarget plot``: the default and explicit pictures, the printed path, and every bad input exiting 2 with
a message that names what is at fault."""

import shutil
import struct
import sys

import pytest
from sample_shot import copy_sample_shot, run_sample_shot

from usdretarget.cli import main


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    return run_sample_shot(tmp_path_factory.mktemp("plotcli") / "shot")


def _size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_default_picture_beside_the_shot(ran, capsys):
    assert main(["-q", "plot", str(ran)]) == 0
    out = ran.with_name("shot_plot.png")
    assert capsys.readouterr().out.strip() == str(out)
    assert _size(out) == (1200, 6 * 180 + 220)  # six busiest parameters by default


def test_params_and_out(ran, tmp_path, capsys):
    out = tmp_path / "two.png"
    assert main(["-q", "plot", str(ran), "--params", "smileL, jawRotate", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert _size(out) == (1200, 2 * 180 + 220)


def test_frame_picture(ran, capsys):
    assert main(["-q", "plot", str(ran), "--frame", "108"]) == 0
    out = ran.with_name("shot_frame108.png")
    assert capsys.readouterr().out.strip() == str(out)
    assert _size(out) == (1400, 700)


def test_the_retargeted_root_layer_is_accepted_as_shot(ran, tmp_path, capsys):
    out = tmp_path / "r.png"
    assert main(["-q", "plot", str(ran.with_name("shot_retargeted.usda")), "--count", "3", "--out", str(out)]) == 0
    assert _size(out) == (1200, 3 * 180 + 220)


def test_no_output_yet_says_to_run_first(tmp_path, capsys):
    shot = copy_sample_shot(tmp_path / "fresh")
    assert main(["plot", str(shot)]) == 2
    err = capsys.readouterr().err
    assert "no retargeted output yet" in err and "shot_retargeted.usda not found" in err
    assert f"run `usdretarget run {shot}` first" in err
    assert not list(shot.parent.glob("*.png"))


def test_frame_outside_the_shot(ran, capsys):
    assert main(["plot", str(ran), "--frame", "201"]) == 2
    assert "--frame 201: outside the shot (/Character/Anim has frames 1-200)" in capsys.readouterr().err
    assert main(["plot", str(ran), "--frame", "12.5"]) == 2
    assert "--frame 12.5: not a frame of /Character/Anim (nearest 12)" in capsys.readouterr().err


def test_unknown_parameters(ran, capsys, tmp_path):
    assert main(["plot", str(ran), "--params", "smileL,grin,wink", "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "--params: unknown parameters grin, wink of /Character/Anim" in err and "jawRotate" in err
    assert not (tmp_path / "x.png").exists()


def test_missing_output_folder_and_bad_count(ran, capsys, tmp_path):
    assert main(["plot", str(ran), "--out", str(tmp_path / "nope" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["plot", str(ran), "--count", "0"]) == 2
    assert "--count 0: must be at least 1" in capsys.readouterr().err


def test_matplotlib_not_installed(ran, capsys, monkeypatch):
    for name in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # what Python does for a package that is not there
    assert main(["plot", str(ran)]) == 2
    assert 'pip install "usdretarget[plot]"' in capsys.readouterr().err


def test_output_in_another_folder(ran, tmp_path, capsys):
    out_dir = tmp_path / "results"
    shot = copy_sample_shot(tmp_path / "s")
    assert main(["-q", "run", str(shot), "--out", str(out_dir), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["plot", str(shot)]) == 2
    assert "no retargeted output yet" in capsys.readouterr().err
    assert main(["-q", "plot", str(shot), "--results", str(out_dir)]) == 0
    assert shot.with_name("shot_plot.png").is_file()
    shutil.rmtree(out_dir)


@pytest.mark.realdata
def test_real_data_shot(facedata, tmp_path, capsys, monkeypatch):
    import time

    from usdretarget.realdata import build_real_shot

    shot = build_real_shot(tmp_path / "real", facedata=facedata, n_labels=20, performance=slice(0, 60))
    monkeypatch.chdir(shot.folder)
    assert main(["-q", "run", str(shot.shot), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["-q", "plot", str(shot.shot)]) == 0
    from usdretarget.usd.retargeted_shot import load_retargeted

    times = load_retargeted(shot.shot).times
    frame = float(times[-1])  # printed with 6 digits below (e.g. 3059.99 for 3059.9916...): still its frame
    start = time.perf_counter()
    assert main(["-q", "plot", str(shot.shot), "--frame", f"{frame:g}"]) == 0
    seconds = time.perf_counter() - start
    out = capsys.readouterr().out.split()
    assert _size(shot.shot.with_name("shot_plot.png")) == (1200, 6 * 180 + 220)
    assert _size(shot.shot.with_name(f"shot_frame{frame:g}.png")) == (1400, 700), out
    assert seconds < 20  # the head mesh renders quickly
