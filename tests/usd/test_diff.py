"""Stage diff: every kind of difference found, tolerances, ignored provenance keys, stable order, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.diff import DEFAULT_IGNORED, KINDS, Difference, diff_layers, diff_stages, values_equal
from usdretarget.usd.model_io import write_model_layer
from usdretarget.usd.output import OutputLayers


def _base() -> Sdf.Layer:
    layer = Sdf.Layer.CreateAnonymous("base.usda")
    layer.timeCodesPerSecond = 30
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.customLayerData = {"usdretarget:generated": True, "usdretarget:createdUtc": "2026-01-01T00:00:00",
                             "usdretarget:graph": "/Graph"}
    world = Sdf.PrimSpec(layer, "World", Sdf.SpecifierDef, "Xform")
    world.SetInfo("kind", "component")
    markers = Sdf.PrimSpec(world, "Markers", Sdf.SpecifierDef, "Points")
    markers.SetInfo("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["MocapMarkersAPI"]))
    pts = Sdf.AttributeSpec(markers, "points", Sdf.ValueTypeNames.Point3fArray)
    for t in (1.0, 2.0, 3.0):
        layer.SetTimeSample(pts.path, t, Vt.Vec3fArray([(t, 0, 0), (0, t, 0), (0, 0, t)]))
    names = Sdf.AttributeSpec(markers, "mocap:markerNames", Sdf.ValueTypeNames.TokenArray, Sdf.VariabilityUniform)
    names.default = Vt.TokenArray(["a", "b", "c"])
    ids = Sdf.AttributeSpec(markers, "ids", Sdf.ValueTypeNames.Int64Array)
    ids.default = Vt.Int64Array([0, 1, 2])
    node = Sdf.PrimSpec(world, "Node", Sdf.SpecifierDef, "RetargetNode")
    w = Sdf.AttributeSpec(node, "inputs:weight", Sdf.ValueTypeNames.Double)
    w.default = 0.5
    src = Sdf.AttributeSpec(node, "inputs:src", Sdf.ValueTypeNames.Float)
    src.connectionPathList.explicitItems = [Sdf.Path("/World/Other.outputs:x")]
    rel = Sdf.RelationshipSpec(node, "source")
    rel.targetPathList.explicitItems = [Sdf.Path("/World/Markers")]
    q = Sdf.AttributeSpec(node, "q", Sdf.ValueTypeNames.Quatf)
    q.default = Gf.Quatf(1, 0, 0, 0)
    m = Sdf.AttributeSpec(node, "m", Sdf.ValueTypeNames.Matrix4d)
    m.default = Gf.Matrix4d(1)
    child = Sdf.PrimSpec(node, "Child", Sdf.SpecifierDef, "Scope")
    Sdf.PrimSpec(child, "Grandchild", Sdf.SpecifierDef, "Scope")
    return layer


def _copy(layer: Sdf.Layer) -> Sdf.Layer:
    other = Sdf.Layer.CreateAnonymous("copy.usda")
    other.TransferContent(layer)
    return other


def _kinds(diffs):
    return [(d.path, d.time, d.kind) for d in diffs]


def test_identical_layers_have_no_differences():
    a = _base()
    assert diff_layers(a, _copy(a)) == []
    assert diff_layers(a, _copy(a), composed=True) == []


MUTATIONS = [
    ("prim removed", lambda l: l.GetPrimAtPath("/World").nameChildren.__delitem__("Node"),
     [("/World/Node", None, "prim-removed")]),
    ("prim added", lambda l: Sdf.PrimSpec(l.GetPrimAtPath("/World"), "New", Sdf.SpecifierDef, "Scope"),
     [("/World/New", None, "prim-added")]),
    ("type", lambda l: setattr(l.GetPrimAtPath("/World/Node/Child"), "typeName", "Xform"),
     [("/World/Node/Child", None, "prim-type")]),
    ("specifier", lambda l: setattr(l.GetPrimAtPath("/World/Node/Child"), "specifier", Sdf.SpecifierOver),
     [("/World/Node/Child", None, "specifier")]),
    ("api schemas", lambda l: l.GetPrimAtPath("/World/Markers").SetInfo(
        "apiSchemas", Sdf.TokenListOp.Create(prependedItems=["MocapMarkersAPI", "SkelBindingAPI"])),
     [("/World/Markers", None, "applied-schemas")]),
    ("prim metadata", lambda l: l.GetPrimAtPath("/World").SetInfo("kind", "assembly"),
     [("/World", None, "prim-metadata")]),
    ("property removed", lambda l: l.GetPrimAtPath("/World/Markers").RemoveProperty(
        l.GetAttributeAtPath("/World/Markers.ids")), [("/World/Markers.ids", None, "property-removed")]),
    ("property type", lambda l: (l.GetPrimAtPath("/World/Node").RemoveProperty(
        l.GetAttributeAtPath("/World/Node.inputs:weight")), Sdf.AttributeSpec(
        l.GetPrimAtPath("/World/Node"), "inputs:weight", Sdf.ValueTypeNames.Float).SetInfo("default", 0.5)),
     [("/World/Node.inputs:weight", None, "property-type")]),
    ("property metadata", lambda l: l.GetAttributeAtPath("/World/Markers.points").SetInfo(
        "interpolation", "vertex"), [("/World/Markers.points", None, "property-metadata")]),
    ("connections", lambda l: setattr(l.GetAttributeAtPath("/World/Node.inputs:src").connectionPathList,
                                      "explicitItems", [Sdf.Path("/World/Other.outputs:y")]),
     [("/World/Node.inputs:src", None, "connections")]),
    ("targets", lambda l: setattr(l.GetRelationshipAtPath("/World/Node.source").targetPathList,
                                  "explicitItems", [Sdf.Path("/World/Node")]),
     [("/World/Node.source", None, "targets")]),
    ("default", lambda l: setattr(l.GetAttributeAtPath("/World/Node.inputs:weight"), "default", 0.6),
     [("/World/Node.inputs:weight", None, "default")]),
    ("quat", lambda l: setattr(l.GetAttributeAtPath("/World/Node.q"), "default", Gf.Quatf(0, 1, 0, 0)),
     [("/World/Node.q", None, "default")]),
    ("matrix", lambda l: setattr(l.GetAttributeAtPath("/World/Node.m"), "default", Gf.Matrix4d(2)),
     [("/World/Node.m", None, "default")]),
    ("ints exact", lambda l: setattr(l.GetAttributeAtPath("/World/Markers.ids"), "default",
                                     Vt.Int64Array([0, 1, 3])), [("/World/Markers.ids", None, "default")]),
    ("tokens", lambda l: setattr(l.GetAttributeAtPath("/World/Markers.mocap:markerNames"), "default",
                                 Vt.TokenArray(["a", "b", "d"])),
     [("/World/Markers.mocap:markerNames", None, "default")]),
    ("samples", lambda l: (l.EraseTimeSample("/World/Markers.points", 1.0),
                           l.SetTimeSample("/World/Markers.points", 2.0, Vt.Vec3fArray([(2, 0, 0), (0, 2.1, 0),
                                                                                         (0, 0, 2)])),
                           l.SetTimeSample("/World/Markers.points", 4.0, Vt.Vec3fArray(3))),
     [("/World/Markers.points", 1.0, "sample-removed"), ("/World/Markers.points", 2.0, "sample-value"),
      ("/World/Markers.points", 4.0, "sample-added")]),
    ("layer metadata", lambda l: l.pseudoRoot.SetInfo("upAxis", "Y"), [("/", None, "layer-metadata")]),
    ("custom layer data", lambda l: setattr(l, "customLayerData", {**l.customLayerData,
                                                                   "usdretarget:graph": "/Other"}),
     [("/", None, "layer-metadata")]),
    ("sublayers", lambda l: l.subLayerPaths.append("./other.usda"), [("/", None, "sublayers")]),
]


@pytest.mark.parametrize("name,mutate,expected", MUTATIONS, ids=[m[0] for m in MUTATIONS])
def test_each_kind_of_difference_is_found(name, mutate, expected):
    a = _base()
    b = _copy(a)
    mutate(b)
    diffs = diff_layers(a, b)
    assert _kinds(diffs) == expected
    assert all(d.kind in KINDS and d.message for d in diffs)
    # and in the other direction the roles swap
    back = {"prim-removed": "prim-added", "prim-added": "prim-removed", "sample-removed": "sample-added",
            "sample-added": "sample-removed", "property-removed": "property-added"}
    assert sorted(_kinds(diff_layers(b, a))) == sorted((p, t, back.get(k, k)) for p, t, k in expected)


def test_property_added_and_attribute_vs_relationship():
    a = _base()
    b = _copy(a)
    Sdf.AttributeSpec(b.GetPrimAtPath("/World/Node"), "inputs:extra", Sdf.ValueTypeNames.Int)
    node = b.GetPrimAtPath("/World/Node")
    node.RemoveProperty(b.GetRelationshipAtPath("/World/Node.source"))
    Sdf.AttributeSpec(node, "source", Sdf.ValueTypeNames.String)
    assert _kinds(diff_layers(a, b)) == [("/World/Node.inputs:extra", None, "property-added"),
                                         ("/World/Node.source", None, "property-type")]


def test_float_tolerances():
    a = _base()
    b = _copy(a)
    b.SetTimeSample("/World/Markers.points", 3.0, Vt.Vec3fArray([(3.000001, 0, 0), (0, 3, 0), (0, 0, 3)]))
    b.GetAttributeAtPath("/World/Node.inputs:weight").default = 0.5 + 1e-12
    assert diff_layers(a, b, rtol=1e-6) == []
    diffs = diff_layers(a, b, rtol=0, atol=0)
    assert _kinds(diffs) == [("/World/Markers.points", 3.0, "sample-value"),
                             ("/World/Node.inputs:weight", None, "default")]
    assert "1 of 9 values differ" in diffs[0].message and "at (0, 0)" in diffs[0].message
    assert str(diffs[0]).startswith("/World/Markers.points @ 3: sample-value: ")
    # shape changes are differences whatever the tolerance
    b.SetTimeSample("/World/Markers.points", 3.0, Vt.Vec3fArray(2))
    assert "shape (3, 3) != (2, 3)" in diff_layers(a, b, atol=1e9)[0].message


def test_values_equal_helpers():
    assert values_equal(float("nan"), float("nan"))[0]
    assert not values_equal(1.0, 1.1)[0]
    assert values_equal({"x": [1.0, 2.0]}, {"x": [1.0, 2.0 + 1e-12]})[0]
    ok, detail = values_equal({"x": 1}, {"y": 1})
    assert not ok and "only in" in detail
    assert not values_equal("a", "b")[0]
    assert values_equal(Vt.QuatfArray([Gf.Quatf(1, 0, 0, 0)]), Vt.QuatfArray([Gf.Quatf(1, 0, 0, 1e-9)]))[0]


def test_ignored_provenance_keys():
    a = _base()
    b = _copy(a)
    b.customLayerData = {**a.customLayerData, "usdretarget:createdUtc": "2026-06-01T12:00:00",
                         "usdretarget:version": "9.9"}
    assert "usdretarget:createdUtc" in DEFAULT_IGNORED and "usdretarget:version" in DEFAULT_IGNORED
    assert diff_layers(a, b) == []
    messages = [d.message for d in diff_layers(a, b, ignore_keys=())]
    assert len(messages) == 2
    assert messages[0].startswith("customLayerData['usdretarget:createdUtc']")
    assert messages[1].startswith("customLayerData['usdretarget:version']")
    assert len(diff_layers(a, b, ignore_keys=("usdretarget:version",))) == 1
    assert diff_layers(a, b, ignore_keys=("usdretarget:*",)) == []


def test_order_is_stable_and_missing_subtrees_reported_once():
    a = _base()
    b = _copy(a)
    del b.GetPrimAtPath("/World").nameChildren["Node"]
    b.pseudoRoot.SetInfo("upAxis", "Y")
    for t in (1.0, 2.0, 3.0):
        b.SetTimeSample("/World/Markers.points", t, Vt.Vec3fArray(3))
    diffs = diff_layers(a, b)
    assert diffs == diff_layers(a, b)
    assert diffs == sorted(diffs, key=Difference.sort_key)
    assert _kinds(diffs) == [("/", None, "layer-metadata")] + [
        ("/World/Markers.points", t, "sample-value") for t in (1.0, 2.0, 3.0)] + [
        ("/World/Node", None, "prim-removed")]


def test_composed_comparison_resolves_offsets(tmp_path):
    """Two layer structures with the same composed result: equal composed, different as layers."""
    base = _base()
    base.Export(str(tmp_path / "flat.usda"))
    content = _copy(base)
    for t in (1.0, 2.0, 3.0):  # the same samples, 10 frames earlier, brought back by a sublayer offset
        value = content.QueryTimeSample("/World/Markers.points", t)
        content.EraseTimeSample("/World/Markers.points", t)
        content.SetTimeSample("/World/Markers.points", t - 10, value)
    content.customLayerData = {}
    content.Export(str(tmp_path / "content.usda"))
    root = Sdf.Layer.CreateNew(str(tmp_path / "root.usda"))
    root.timeCodesPerSecond = 30
    root.pseudoRoot.SetInfo("upAxis", "Z")
    root.customLayerData = dict(base.customLayerData)
    root.subLayerPaths.append("./content.usda")
    root.subLayerOffsets[0] = Sdf.LayerOffset(10)
    root.Save()
    assert diff_layers(tmp_path / "flat.usda", tmp_path / "root.usda", composed=True) == []
    assert diff_stages(Usd.Stage.Open(str(tmp_path / "flat.usda")), str(tmp_path / "root.usda")) == []
    layer_kinds = {d.kind for d in diff_layers(tmp_path / "flat.usda", tmp_path / "root.usda")}
    assert layer_kinds == {"sublayers", "prim-removed"}
    # a change in the sublayer shows up composed, at the composed time
    content.SetTimeSample("/World/Markers.points", -8.0, Vt.Vec3fArray(3))
    content.Export(str(tmp_path / "content.usda"))
    diffs = diff_layers(tmp_path / "flat.usda", tmp_path / "root.usda", composed=True)
    assert _kinds(diffs) == [("/World/Markers.points", 2.0, "sample-value")]


def test_rerun_outputs_and_model_layers_compare_equal(tmp_path):
    shot = tmp_path / "shot.usda"
    layer = Sdf.Layer.CreateNew(str(shot))
    layer.timeCodesPerSecond = 30
    Sdf.PrimSpec(layer, "World", Sdf.SpecifierDef, "Xform")
    layer.Save()
    outputs = []
    for run in range(2):
        with OutputLayers(shot, out_dir=tmp_path / f"run{run}") as out:
            prim = Sdf.CreatePrimInLayer(out.layer, "/World/Anim")
            attr = Sdf.AttributeSpec(prim, "w", Sdf.ValueTypeNames.Float)
            out.layer.SetTimeSample(attr.path, 1.0, 0.25 + run * 1e-9)
            outputs.append(out.commit({"graph": "/Graph"}))
    assert diff_layers(outputs[0][0], outputs[1][0]) == []
    assert diff_layers(outputs[0][1], outputs[1][1]) == []  # relative sublayer paths
    assert diff_layers(outputs[0][1], outputs[1][1], composed=True) == []

    kw = dict(input_hash="0" * 64, source_names=["m"], target_names=["p"], meters_per_unit=1.0)
    write_model_layer(tmp_path / "m1.usdc", {"w": np.array([1.0, 2.0])}, **kw)
    write_model_layer(tmp_path / "m2.usdc", {"w": np.array([1.0, 2.5])}, **kw)
    diffs = diff_layers(tmp_path / "m1.usdc", tmp_path / "m2.usdc")
    assert _kinds(diffs) == [("/Model.retarget:model:data:w", None, "default")]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_bad_input(tmp_path, suffix):
    good = tmp_path / "good.usda"
    _base().Export(str(good))
    bad = tmp_path / f"bad{suffix}"
    bad.write_bytes(b"PXR-USDC\x00garbage" * 10)
    for composed in (False, True):
        with pytest.raises(InputError, match=f"bad\\{suffix}"):
            diff_layers(good, bad, composed=composed)
        with pytest.raises(InputError, match="missing.usda.*not found"):
            diff_layers(tmp_path / "missing.usda", good, composed=composed)
    with pytest.raises(ValueError, match="rtol"):
        diff_layers(good, good, rtol=-1)


def test_composed_asset_paths_compare_relative_to_each_root(tmp_path):
    """Flatten anchors asset paths; copies of a shot in two folders still compare equal composed."""
    for folder, asset in (("one", "./model.usdc"), ("two", "./model.usdc"), ("three", "./other.usdc")):
        (tmp_path / folder).mkdir()
        sub = Sdf.Layer.CreateNew(str(tmp_path / folder / "graph.usda"))
        node = Sdf.PrimSpec(sub, "Graph", Sdf.SpecifierDef, "Scope")
        Sdf.AttributeSpec(node, "inputs:modelPath", Sdf.ValueTypeNames.Asset).default = Sdf.AssetPath(asset)
        sub.Save()
        root = Sdf.Layer.CreateNew(str(tmp_path / folder / "shot.usda"))
        root.subLayerPaths.append("./graph.usda")
        root.Save()
    one, two, three = (tmp_path / f / "shot.usda" for f in ("one", "two", "three"))
    assert diff_layers(one, two, composed=True) == []
    diffs = diff_layers(one, three, composed=True)
    assert _kinds(diffs) == [("/Graph.inputs:modelPath", None, "default")]
    assert "./model.usdc" in diffs[0].message and "./other.usdc" in diffs[0].message
