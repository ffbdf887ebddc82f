"""``usdretarget import-llf`` and ``import-c3d``: outputs, exit codes, no file on bad input."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdSkel

from usdretarget.cli import main
from usdretarget.io.capture import MarkerCapture
from usdretarget.io.llf import EXPECTED_HEADER
from usdretarget.io.trc import write_trc


def _llf(tmp_path, name="take.csv.gz", rows=None):
    rng = np.random.default_rng(0)
    if rows is None:
        rows = []
        for i in range(6):
            tc = f"10:00:00:{2 * i:02d}.000"
            rows.append(",".join([tc, "61"] + [f"{v:.6f}" for v in rng.uniform(0, 1, 61)]))
    path = tmp_path / name
    path.write_bytes(gzip.compress(("\n".join([",".join(EXPECTED_HEADER)] + rows) + "\n").encode()))
    return path


def test_import_llf(tmp_path):
    src = _llf(tmp_path)
    out = tmp_path / "take.usda"
    assert main(["import-llf", str(src), "--out", str(out), "--fps", "60", "--start", "1001"]) == 0
    stage = Usd.Stage.Open(str(out))
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/take/Skel/Anim"))
    np.testing.assert_allclose(anim.GetBlendShapeWeightsAttr().GetTimeSamples(), 1001 + 2 * np.arange(6))
    assert stage.GetTimeCodesPerSecond() == 60


def test_import_llf_real_take(facedata, tmp_path):
    out = tmp_path / "S88.usdc"
    assert main(["import-llf", str(facedata / "performances" / "S88-001.csv.gz"), "--out", str(out)]) == 0
    stage = Usd.Stage.Open(str(out))
    attr = stage.GetPrimAtPath("/S88_001/Skel/Anim").GetAttribute("retarget:valid")
    assert sum(not attr.Get(t) for t in attr.GetTimeSamples()) == 277


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty file"),
        (b"Timecode,Foo\n1,2\n", "missing column"),
        (b"hello world\n", "not a Live Link Face CSV"),
    ],
)
def test_import_llf_bad_input_exit_2_and_no_output(tmp_path, capsys, content, message):
    src = tmp_path / "bad.csv"
    src.write_bytes(content)
    out = tmp_path / "bad.usda"
    assert main(["import-llf", str(src), "--out", str(out)]) == 2
    assert not out.exists()
    err = capsys.readouterr().err
    assert message in err and str(src) in err


def test_import_llf_truncated_and_bad_fps(tmp_path, capsys):
    good = _llf(tmp_path, "t.csv.gz")
    text = gzip.decompress(good.read_bytes()).decode()
    cut = tmp_path / "cut.csv"
    cut.write_text(text[: len(text) - 100])
    out = tmp_path / "o.usda"
    assert main(["import-llf", str(cut), "--out", str(out)]) == 2
    assert "line 7: truncated row" in capsys.readouterr().err and not out.exists()
    assert main(["import-llf", str(good), "--out", str(out), "--fps", "0"]) == 2
    assert main(["import-llf", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert not out.exists()


def _capture(units="mm"):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(10, 4, 3)) * 30
    valid = np.ones((10, 4), bool)
    valid[3:6, 2] = False
    pts[~valid] = 0
    return MarkerCapture(("LBrow", "RBrow", "Nose", "Chin"), pts, valid, np.arange(1, 11), 120.0, units, 1e-3, Path("x"))


def _markers_available():
    try:
        from usdretarget.usd.markers import read_markers, write_markers  # noqa: F401
    except ImportError:
        return False
    return True


needs_markers = pytest.mark.skipif(not _markers_available(), reason="usdretarget.usd.markers not built yet")


@needs_markers
def test_import_trc(tmp_path):
    from usdretarget.usd.markers import read_markers

    cap = _capture()
    write_trc(tmp_path / "cap.trc", cap)
    out = tmp_path / "cap.usda"
    assert main(["import-c3d", str(tmp_path / "cap.trc"), "--out", str(out), "--rigid", "Nose"]) == 0
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 120.0
    ms = read_markers(stage, "/cap/Markers")
    assert ms.names == cap.names and ms.rigid_names == ("Nose",)
    np.testing.assert_array_equal(ms.valid, cap.valid)
    np.testing.assert_allclose(ms.points[cap.valid], cap.points[cap.valid] * 1e-3, atol=1e-6)
    np.testing.assert_allclose(ms.times, np.arange(1, 11))


@needs_markers
def test_import_c3d(tmp_path):
    pytest.importorskip("c3d", reason="optional 'c3d' package not installed")
    from usdretarget.io.c3d_reader import write_c3d
    from usdretarget.usd.markers import read_markers

    cap = _capture()
    write_c3d(tmp_path / "cap.c3d", cap)
    out = tmp_path / "cap.usdc"
    assert main(["import-c3d", str(tmp_path / "cap.c3d"), "--out", str(out), "--start", "0"]) == 0
    ms = read_markers(Usd.Stage.Open(str(out)), "/cap/Markers")
    np.testing.assert_array_equal(ms.valid, cap.valid)
    np.testing.assert_allclose(ms.times, np.arange(10))


def test_import_c3d_bad_input(tmp_path, capsys):
    out = tmp_path / "o.usda"
    (tmp_path / "x.fbx").write_text("nope")
    assert main(["import-c3d", str(tmp_path / "x.fbx"), "--out", str(out)]) == 2
    assert "unknown capture format" in capsys.readouterr().err
    (tmp_path / "x.trc").write_text("")
    assert main(["import-c3d", str(tmp_path / "x.trc"), "--out", str(out)]) == 2
    (tmp_path / "x.c3d").write_bytes(b"\x00" * 100)
    assert main(["import-c3d", str(tmp_path / "x.c3d"), "--out", str(out)]) == 2
    assert not out.exists()


def test_import_c3d_without_the_package(tmp_path, capsys, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "c3d":
            raise ModuleNotFoundError("No module named 'c3d'", name="c3d")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    (tmp_path / "x.c3d").write_bytes(b"\x00" * 1024)
    assert main(["import-c3d", str(tmp_path / "x.c3d"), "--out", str(tmp_path / "o.usda")]) == 2
    assert "pip install usdretarget[c3d]" in capsys.readouterr().err


@needs_markers
def test_import_marker_csv(tmp_path, capsys):
    from usdretarget.usd.markers import read_markers

    src = tmp_path / "cap.csv"
    src.write_text("time,a.x,a.y,a.z,b.x,b.y,b.z\n0,10,0,0,0,10,0\n0.5,,,,0,20,0\n")
    out = tmp_path / "cap.usda"
    assert main(["import-c3d", str(src), "--out", str(out)]) == 2
    assert "pass --units" in capsys.readouterr().err and not out.exists()
    assert main(["import-c3d", str(src), "--out", str(out), "--units", "cm"]) == 0
    stage = Usd.Stage.Open(str(out))
    assert stage.GetTimeCodesPerSecond() == 2.0
    ms = read_markers(stage, "/cap/Markers")
    np.testing.assert_array_equal(ms.valid, [[True, True], [False, True]])
    np.testing.assert_allclose(ms.points[1, 1], [0, 0.2, 0], atol=1e-7)
    trc = tmp_path / "x.trc"
    write_trc(trc, _capture())
    assert main(["import-c3d", str(trc), "--out", str(out), "--units", "cm"]) == 2


@needs_markers
def test_imported_layers_pass_check(tmp_path):
    pytest.importorskip("usdretarget.commands.check", reason="check command not built")
    llf = tmp_path / "take.usda"
    assert main(["import-llf", str(_llf(tmp_path)), "--out", str(llf)]) == 0
    assert main(["check", str(llf)]) == 0
    write_trc(tmp_path / "cap.trc", _capture())
    trc = tmp_path / "cap.usda"
    assert main(["import-c3d", str(tmp_path / "cap.trc"), "--out", str(trc)]) == 0
    assert main(["check", str(trc)]) == 0
