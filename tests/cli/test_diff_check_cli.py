"""`usdretarget diff` and `usdretarget check`: output lines and exit codes, in-process and as a subprocess."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from pxr import Sdf, Vt

from usdretarget.cli import main

HEADER = '#usda 1.0\n(\n    defaultPrim = "World"\n    metersPerUnit = 0.01\n    upAxis = "Y"\n)\n'


def _layer(path, values, provenance="2026-01-01T00:00:00"):
    layer = Sdf.Layer.CreateAnonymous("x.usda")
    layer.defaultPrim = "World"
    layer.pseudoRoot.SetInfo("metersPerUnit", 0.01)
    layer.pseudoRoot.SetInfo("upAxis", "Y")
    layer.customLayerData = {"usdretarget:createdUtc": provenance}
    prim = Sdf.PrimSpec(layer, "World", Sdf.SpecifierDef, "Xform")
    pts = Sdf.PrimSpec(prim, "Markers", Sdf.SpecifierDef, "Points")
    attr = Sdf.AttributeSpec(pts, "points", Sdf.ValueTypeNames.Point3fArray)
    for t, v in values.items():
        layer.SetTimeSample(attr.path, t, Vt.Vec3fArray([(v, 0, 0)]))
    layer.Export(str(path))
    return path


def test_diff_exit_codes_and_output(tmp_path, capsys):
    a = _layer(tmp_path / "a.usda", {1: 0.0, 2: 1.0})
    same = _layer(tmp_path / "same.usdc", {1: 0.0, 2: 1.0 + 1e-9}, provenance="2026-02-02T00:00:00")
    b = _layer(tmp_path / "b.usda", {1: 0.0, 2: 1.5, 3: 2.0})

    assert main(["diff", str(a), str(same)]) == 0
    assert capsys.readouterr().out.strip() == "layers are equal"
    assert main(["diff", str(a), str(same), "--no-default-ignores"]) == 1
    assert "customLayerData['usdretarget:createdUtc']" in capsys.readouterr().out
    assert main(["diff", str(a), str(same), "--no-default-ignores", "--ignore", "usdretarget:*"]) == 0
    capsys.readouterr()

    assert main(["diff", str(a), str(b)]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("/World/Markers.points @ 2: sample-value: ")
    assert lines[1] == "/World/Markers.points @ 3: sample-added: time sample only in b: Vt.Vec3fArray(1, (Gf.Vec3f(2.0, 0.0, 0.0),))"
    assert lines[-1] == "2 difference(s)"
    assert main(["diff", str(a), str(b), "--atol", "1"]) == 1  # the added sample remains
    assert capsys.readouterr().out.strip().splitlines()[-1] == "1 difference(s)"
    assert main(["diff", str(a), str(b), "--limit", "1"]) == 1
    assert capsys.readouterr().out.strip().splitlines()[-2:] == ["... 1 more", "2 difference(s)"]
    assert main(["diff", str(a), str(b), "--json", "--composed"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert (data["equal"], data["count"], data["composed"]) == (False, 2, True)
    assert [(d["path"], d["time"], d["kind"]) for d in data["differences"]] == [
        ("/World/Markers.points", 2.0, "sample-value"), ("/World/Markers.points", 3.0, "sample-added")]


def test_diff_bad_input_exit_2(tmp_path, capsys):
    a = _layer(tmp_path / "a.usda", {1: 0.0})
    garbage = tmp_path / "garbage.usdc"
    garbage.write_bytes(b"\x00not usd\xff" * 30)
    assert main(["diff", str(a), str(garbage)]) == 2
    assert "garbage.usdc: not a readable USD layer" in capsys.readouterr().err
    assert main(["diff", str(tmp_path / "missing.usda"), str(a), "--composed"]) == 2
    assert "missing.usda: USD stage not found" in capsys.readouterr().err
    assert main(["diff", str(a), str(a), "--rtol", "-1"]) == 2


def test_check_exit_codes_and_output(tmp_path, capsys):
    clean = tmp_path / "clean.usda"
    clean.write_text(HEADER + 'def Xform "World"\n{\n    double w = 1\n}\n')
    assert main(["check", str(clean)]) == 0
    assert capsys.readouterr().out.strip() == f"{clean}: no issues"

    bad = tmp_path / "bad.usda"
    bad.write_text('#usda 1.0\ndef Xform "World"\n{\n    double w = nan\n}\n')
    assert main(["check", str(bad)]) == 1
    out = capsys.readouterr().out
    assert "error: /World.w: NaN or inf in its default value [usdretarget:NonFinite]" in out
    assert "MissingUpAxisMetadata" in out
    assert out.strip().splitlines()[-1] == f"{bad}: 4 error(s), 0 warning(s), 0 info"
    assert main(["check", str(bad), "--no-usd-validators", "--json"]) == 1
    assert [i["code"] for i in json.loads(capsys.readouterr().out)] == ["usdretarget:NonFinite"]
    assert main(["check", "--list-validators"]) == 0
    assert "usdValidation:CompositionErrorTest" in capsys.readouterr().out.split()
    assert main(["check"]) == 2
    assert "a USD FILE to validate is required" in capsys.readouterr().err

    garbage = tmp_path / "garbage.usda"
    garbage.write_bytes(b"\x00\x01\x02 not usd" * 10)
    assert main(["check", str(garbage)]) == 2
    assert "garbage.usda: not a readable USD file" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "missing.usdc")]) == 2


def test_subprocess_round_trip(tmp_path):
    a = _layer(tmp_path / "a.usda", {1: 0.0})
    b = _layer(tmp_path / "b.usda", {1: 1.0})
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "usdretarget.cli"]
    equal = subprocess.run(cmd + ["diff", str(a), str(a)], capture_output=True, text=True, env=env, timeout=120)
    assert (equal.returncode, equal.stdout.strip()) == (0, "layers are equal"), equal.stderr
    differ = subprocess.run(cmd + ["diff", str(a), str(b)], capture_output=True, text=True, env=env, timeout=120)
    assert differ.returncode == 1 and "/World/Markers.points @ 1: sample-value" in differ.stdout
    missing = subprocess.run(cmd + ["check", str(tmp_path / "nope.usda")], capture_output=True, text=True,
                             env=env, timeout=120)
    assert missing.returncode == 2 and "nope.usda: USD file not found" in missing.stderr
