"""usdretarget test: pass, fail on a perturbed golden layer, --update, JUnit XML that parses."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from batch_shots import make_shots
from pxr import Sdf, Vt

from usdretarget.cli import main


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("regress")
    shots = make_shots(root / "shots", ["t010", "t020"])
    golden = root / "golden"
    assert main(["-q", "test", *map(str, shots), "--golden", str(golden), "--update", "--workers", "2"]) == 0
    return root, shots, golden


def test_update_creates_then_pass(setup, capsys):
    root, shots, golden = setup
    assert sorted(p.name for p in golden.iterdir()) == ["t010_retarget.usdc", "t020_retarget.usdc"]
    assert main(["-q", "test", *map(str, shots), "--golden", str(golden), "--junit", str(root / "ok.xml")]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "0 differences" in out and "2 of 2 shot(s) passed" in out
    suite = ET.parse(root / "ok.xml").getroot().find("testsuite")
    assert suite.get("tests") == "2" and suite.get("failures") == "0"
    assert [c.get("name") for c in suite.iter("testcase")] == [str(s) for s in shots]
    assert not list(suite.iter("failure"))
    assert not (shots[0].parent / "t010_retarget.usdc").exists()  # ran in a temporary output root


def test_perturbed_golden_fails_with_differences_and_junit(setup, capsys, tmp_path):
    root, shots, golden = setup
    perturbed = tmp_path / "golden"
    perturbed.mkdir()
    for f in golden.iterdir():
        perturbed.joinpath(f.name).write_bytes(f.read_bytes())
    layer = Sdf.Layer.FindOrOpen(str(perturbed / "t020_retarget.usdc"))
    attr = layer.GetAttributeAtPath("/Character/Anim.blendShapeWeights")
    t = sorted(layer.ListTimeSamplesForPath(attr.path))[10]
    values = np.array(layer.QueryTimeSample(attr.path, t), dtype=np.float32)
    values[3] += 0.05
    layer.SetTimeSample(attr.path, t, Vt.FloatArray(values.tolist()))
    layer.Save()
    junit = tmp_path / "results.xml"
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--junit", str(junit)]) == 1
    out = capsys.readouterr().out
    assert "PASS" in out and "FAIL" in out and "1 difference(s)" in out
    assert "/Character/Anim.blendShapeWeights" in out and "1 of 2 shot(s) passed, 1 failed" in out
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("failures") == "1"
    [failure] = list(suite.iter("failure"))
    assert "/Character/Anim.blendShapeWeights" in failure.get("message")
    # a per-attribute tolerance on another attribute does not excuse it; one on the weights does; so does leaving
    # the prim out
    tol = tmp_path / "tol.toml"
    tol.write_text('[[attribute]]\npath = "*.jawRotate"\natol = 1.0\n')
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--tolerances", str(tol)]) == 1
    assert "at (3,) [smileL]" in capsys.readouterr().out  # the summary line names the channel
    tol.write_text('[[attribute]]\npath = "/Character/Anim.blendShapeWeights"\natol = 0.1\n')
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--tolerances", str(tol)]) == 0
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--ignore-path", "/Character*"]) == 0
    capsys.readouterr()
    # a generous tolerance accepts the change; --update then restores the golden file
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--atol", "0.1"]) == 0
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed), "--update"]) == 0
    assert "UPDATED" in capsys.readouterr().out
    assert main(["-q", "test", *map(str, shots), "--golden", str(perturbed)]) == 0


def test_failed_run_and_missing_golden(setup, capsys, tmp_path):
    root, shots, golden = setup
    assert main(["-q", "test", str(shots[0]), "--golden", str(tmp_path / "empty")]) == 2  # no such folder
    (tmp_path / "empty").mkdir()
    junit = tmp_path / "j.xml"
    assert main(["-q", "test", str(shots[0]), "--golden", str(tmp_path / "empty"), "--junit", str(junit)]) == 1
    assert "create it with --update" in capsys.readouterr().out
    assert ET.parse(junit).getroot().find("testsuite").get("failures") == "1"
    assert main(["test", str(tmp_path / "nope.usda"), "--golden", str(golden)]) == 2
