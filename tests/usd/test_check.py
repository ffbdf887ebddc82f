"""usdretarget check: UsdValidation findings plus our schema, marker, NaN and model checks."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from pxr import Sdf, Usd

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.check import Issue, check_file, check_stage, usd_validator_names
from usdretarget.usd.model_io import write_model_layer
from usdretarget.usd.output import OutputLayers

HEADER = '#usda 1.0\n(\n    defaultPrim = "World"\n    metersPerUnit = 0.01\n    upAxis = "Y"\n)\n'


def _write(tmp_path, body: str, name: str = "s.usda", header: str = HEADER):
    path = tmp_path / name
    path.write_text(header + textwrap.dedent(body))
    return path


MARKERS_OK = '''
def Xform "World"
{
    def Points "Markers" (
        prepend apiSchemas = ["MocapMarkersAPI"]
    )
    {
        uniform token[] mocap:markerNames = ["a", "b"]
        point3f[] points.timeSamples = {
            1: [(0, 0, 0), (1, 1, 1)],
            2: [(0, 0, 1), (1, 1, 2)],
        }
    }
    def RetargetNode "Node"
    {
        uniform token node:type = "Train"
    }
}
'''


def _codes(issues):
    return [(i.code.split(".")[-1].replace("usdretarget:", ""), i.path, i.time) for i in issues]


def test_clean_file_has_no_issues(tmp_path):
    assert check_file(_write(tmp_path, MARKERS_OK)) == []


def test_usd_validation_findings_and_skip(tmp_path):
    path = _write(tmp_path, MARKERS_OK, header="#usda 1.0\n")
    codes = {i.code for i in check_file(path)}
    assert {"usdGeomValidators:StageMetadataChecker.MissingUpAxisMetadata",
            "usdGeomValidators:StageMetadataChecker.MissingMetersPerUnitMetadata",
            "usdValidation:StageMetadataChecker.MissingDefaultPrim"} <= codes
    assert all(i.severity == "error" and i.path == "/" for i in check_file(path))
    skipped = check_file(path, skip=["usdGeomValidators:StageMetadataChecker"])
    assert {i.code for i in skipped} == {"usdValidation:StageMetadataChecker.MissingDefaultPrim"}
    assert check_file(path, usd_validators=False) == []
    assert "usdGeomValidators:StageMetadataChecker" in usd_validator_names()


def test_nan_marker_problems_and_unknown_types(tmp_path):
    path = _write(tmp_path, '''
    def Xform "World"
    {
        def Points "Nan" (
            prepend apiSchemas = ["MocapMarkersAPI"]
        )
        {
            uniform token[] mocap:markerNames = ["a"]
            point3f[] points.timeSamples = {
                1: [(0, 0, 0)],
                2: [(0, nan, 0)],
                3: [(inf, 0, 0)],
            }
        }
        def Points "Static" (
            prepend apiSchemas = ["MocapMarkersAPI"]
        )
        {
            uniform token[] mocap:markerNames = ["a"]
            point3f[] points = [(0, 0, 0)]
        }
        def Xform "NotPoints" (
            prepend apiSchemas = ["MocapMarkersAPI"]
        )
        {
        }
        def Points "Count"
        {
            uniform token[] mocap:markerNames = ["a", "b"]
            point3f[] points.timeSamples = {
                1: [(0, 0, 0), (1, 1, 1)],
                4: [(0, 0, 0)],
            }
        }
        def Points "CountWithIds"
        {
            uniform token[] mocap:markerNames = ["a", "b"]
            int64[] ids.timeSamples = {
                1: [0, 1],
                4: [1],
            }
            point3f[] points.timeSamples = {
                1: [(0, 0, 0), (1, 1, 1)],
                4: [(0, 0, 0)],
            }
        }
        def Bogus "Unknown" (
            prepend apiSchemas = ["NoSuchAPI"]
        )
        {
            double weight = nan
            int count = 3
        }
    }
    ''')
    issues = check_file(path)
    assert _codes(issues) == [
        ("MarkerCountMismatch", "/World/Count.points", 4.0),
        ("NonFinite", "/World/Nan.points", 2.0),
        ("MarkersNotPoints", "/World/NotPoints", None),
        ("MarkersNoTimeSamples", "/World/Static.points", None),
        ("UnknownAPISchema", "/World/Unknown", None),
        ("UnknownPrimType", "/World/Unknown", None),
        ("NonFinite", "/World/Unknown.weight", None),
    ]
    nan = next(i for i in issues if i.path == "/World/Nan.points")
    assert nan.message == "NaN or inf in 2 time sample(s)" and nan.severity == "error"
    assert str(nan) == "error: /World/Nan.points @ 2: NaN or inf in 2 time sample(s) [usdretarget:NonFinite]"
    severities = {i.code.split(":")[-1]: i.severity for i in issues}
    assert severities["UnknownPrimType"] == "warning" and severities["MarkersNotPoints"] == "error"


def test_outputs_and_model_layers_check_clean(tmp_path):
    shot = _write(tmp_path, MARKERS_OK, name="shot.usda")
    with OutputLayers(shot) as out:
        prim = Sdf.CreatePrimInLayer(out.layer, "/World/Anim")
        prim.specifier = Sdf.SpecifierDef
        attr = Sdf.AttributeSpec(prim, "w", Sdf.ValueTypeNames.Float)
        out.layer.SetTimeSample(attr.path, 1.0, 0.5)
        generated, root = out.commit()
    assert check_file(root) == []
    assert check_file(generated) == []
    model = write_model_layer(tmp_path / "model.usdc", {"w": np.ones((2, 2)), "n": 3}, input_hash="0" * 64,
                              source_names=["a"], target_names=["b"], meters_per_unit=0.01)
    assert check_file(model) == []
    layer = Sdf.Layer.FindOrOpen(str(model))
    layer.GetAttributeAtPath("/Model.retarget:model:data:w:shape").default = [3, 3]
    layer.Save()
    issues = check_file(model)
    assert _codes(issues) == [("InvalidModel", "/Model", None)]
    assert "model.usdc:/Model.retarget:model:data:w: 4 values do not fill shape (3, 3)" in issues[0].message


def test_check_stage_in_memory():
    stage = Usd.Stage.CreateInMemory()
    stage.DefinePrim("/X", "Bogus")
    assert [i.code for i in check_stage(stage, usd_validators=False)] == ["usdretarget:UnknownPrimType"]
    assert isinstance(check_stage(stage)[0], Issue)


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_bad_input(tmp_path, suffix):
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(os.urandom(64) + b"\x00" * 64)
    with pytest.raises(InputError, match=f"bad\\{suffix}: not a readable USD file"):
        check_file(bad)
    with pytest.raises(InputError, match="missing.usda: USD file not found"):
        check_file(tmp_path / "missing.usda")


def test_late_registration_is_reported(tmp_path):
    """pxr used before `import usdretarget` (as inside a DCC): our types are flagged, PXR_PLUGINPATH_NAME named."""
    path = _write(tmp_path, MARKERS_OK)
    script = textwrap.dedent(f'''
        from pxr import Usd
        Usd.Stage.CreateInMemory().DefinePrim("/P", "Xform")  # builds the schema registry
        import usdretarget
        from usdretarget.usd.check import check_file
        for issue in check_file({str(path)!r}, usd_validators=False):
            print(issue)
    ''')
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert any("/World/Markers" in line and "SchemaNotRegistered" in line and "MocapMarkersAPI" in line
               for line in lines), out.stdout
    assert any("/World/Node" in line and "SchemaNotRegistered" in line and "PXR_PLUGINPATH_NAME" in line
               for line in lines), out.stdout
