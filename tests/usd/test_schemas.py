"""Schema registration, the generated files, and the behaviour USD gives the types."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom, UsdShade

import usdretarget  # noqa: F401  (registers the schemas)
from usdretarget.usd import schemas

REPO = Path(__file__).resolve().parents[2]


def _load_tool():
    spec = importlib.util.spec_from_file_location("regenerate_schemas", REPO / "tools" / "regenerate_schemas.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regenerating_changes_nothing():
    texts = _load_tool().generate()
    for name, text in texts.items():
        committed = (schemas.plugin_folder() / name).read_text(encoding="utf-8")
        assert committed == text, f"{name} is stale: run tools/regenerate_schemas.py"
    assert "@PLUG_INFO" not in texts["plugInfo.json"]


def test_register_is_idempotent_and_types_known():
    assert schemas.register_schemas() is True
    assert schemas.register_schemas() is True
    schemas.ensure_registered()
    reg = Usd.SchemaRegistry()
    for name in schemas.SCHEMA_TYPES:
        assert reg.FindConcretePrimDefinition(name) is not None, name
    api = reg.FindAppliedAPIPrimDefinition("MocapMarkersAPI")
    assert set(api.GetPropertyNames()) == {"mocap:markerNames", "mocap:captureRate", "mocap:rigidMarkers"}


def test_node_fallbacks_and_connectable_behaviour():
    stage = Usd.Stage.CreateInMemory()
    graph = stage.DefinePrim("/Graph", "RetargetGraph")
    node = stage.DefinePrim("/Graph/Train", "RetargetNode")
    assert node.GetAttribute("node:version").Get() == 1
    assert node.GetAttribute("node:type").GetMetadata("variability") == Sdf.VariabilityUniform
    assert UsdShade.ConnectableAPI(graph).IsContainer()
    conn = UsdShade.ConnectableAPI(node)
    assert conn and not conn.IsContainer()
    out = conn.CreateOutput("model", Sdf.ValueTypeNames.Token)
    other = UsdShade.ConnectableAPI(stage.DefinePrim("/Graph/Map", "RetargetNode"))
    inp = other.CreateInput("model", Sdf.ValueTypeNames.Token)
    assert inp.ConnectToSource(out)
    assert inp.GetConnectedSources()[0][0].source.GetPath() == node.GetPath()


def test_label_and_unlabeled_properties():
    stage = Usd.Stage.CreateInMemory()
    label = stage.DefinePrim("/L", "RetargetLabel")
    for name, type_name in [("sourceTime", Sdf.ValueTypeNames.TimeCode), ("poseTime", Sdf.ValueTypeNames.TimeCode)]:
        assert label.GetAttribute(name).GetTypeName() == type_name
    assert label.GetRelationship("source") and label.GetRelationship("poseAnimation")
    src = stage.DefinePrim("/U", "RetargetUnlabeledSource")
    assert src.GetAttribute("sampleCount").Get() == 0
    assert not src.GetAttribute("startTime").HasAuthoredValue()


def test_mocap_api_applies_to_points():
    stage = Usd.Stage.CreateInMemory()
    pts = UsdGeom.Points.Define(stage, "/M").GetPrim()
    assert pts.ApplyAPI("MocapMarkersAPI")
    assert pts.HasAPI("MocapMarkersAPI")
    assert pts.GetAttribute("mocap:captureRate").Get() == 0.0


def test_late_registration_names_the_environment_variable():
    code = (
        "from pxr import Usd\n"
        "Usd.Stage.CreateInMemory().DefinePrim('/a', 'Xform')\n"
        "import usdretarget\n"
        "from usdretarget.usd.schemas import ensure_registered\n"
        "from usdretarget.errors import SchemaRegistrationError\n"
        "try:\n"
        "    ensure_registered()\n"
        "except SchemaRegistrationError as e:\n"
        "    print('RAISED', e)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PXR_PLUGINPATH_NAME"}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert "RAISED" in proc.stdout, proc.stderr
    assert "PXR_PLUGINPATH_NAME" in proc.stdout


def test_plugin_path_env_var_works_when_pxr_is_used_first():
    code = (
        "from pxr import Usd\n"
        "Usd.Stage.CreateInMemory().DefinePrim('/a', 'Xform')\n"
        "import usdretarget\n"
        "from usdretarget.usd.schemas import ensure_registered\n"
        "ensure_registered()\n"
        "print('OK')\n"
    )
    env = dict(os.environ, PXR_PLUGINPATH_NAME=str(schemas.plugin_folder()))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert "OK" in proc.stdout, proc.stderr

