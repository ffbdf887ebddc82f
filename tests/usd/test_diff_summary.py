"""Diff numbers, channel names, prim-path ignores, per-attribute tolerances, per-attribute summary and
sample runs, JSON values."""

from __future__ import annotations

import json
import math

import pytest
from pxr import Gf, Sdf, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.diff import Difference, diff_layers, path_ignored
from usdretarget.usd.diff_summary import (SampleRun, SummaryRecord, difference_record, group_samples,
                                          json_value, summarize)
from usdretarget.usd.tolerances import AttributeTolerance, Tolerances, load_tolerances

SHAPES = ["browsUp", "jawOpen", "smileL"]


def _layer(weights: dict[float, list[float]], *, blend_shapes=SHAPES, stddev_names=("a", "b"),
           jaw: dict[float, float] | None = None) -> Sdf.Layer:
    """/Character/Anim (SkelAnimation) with time-sampled blendShapeWeights, a named stddev, a scalar."""
    layer = Sdf.Layer.CreateAnonymous("anim.usda")
    char = Sdf.PrimSpec(layer, "Character", Sdf.SpecifierDef, "SkelRoot")
    anim = Sdf.PrimSpec(char, "Anim", Sdf.SpecifierDef, "SkelAnimation")
    if blend_shapes is not None:
        Sdf.AttributeSpec(anim, "blendShapes", Sdf.ValueTypeNames.TokenArray,
                          Sdf.VariabilityUniform).default = Vt.TokenArray(list(blend_shapes))
    w = Sdf.AttributeSpec(anim, "blendShapeWeights", Sdf.ValueTypeNames.FloatArray)
    sd = Sdf.AttributeSpec(anim, "retarget:stddev", Sdf.ValueTypeNames.FloatArray)
    sd.customData = {"names": Vt.TokenArray(list(stddev_names))}
    jr = Sdf.AttributeSpec(anim, "jawRotate", Sdf.ValueTypeNames.Float)
    for t, v in weights.items():
        layer.SetTimeSample(w.path, t, Vt.FloatArray(v))
        layer.SetTimeSample(sd.path, t, Vt.FloatArray([0.1, 0.2]))
        layer.SetTimeSample(jr.path, t, (jaw or {}).get(t, 1.0))
    Sdf.PrimSpec(char, "Cleaned", Sdf.SpecifierDef, "Points")
    return layer


BASE = {float(t): [0.0, 0.5, 1.0] for t in range(1, 11)}


def _changed(changes: dict[float, list[float]], **kw) -> Sdf.Layer:
    return _layer({**BASE, **changes}, **kw)


# ------------------------------------------------------------------------------------- numbers, names
def test_sample_differences_carry_numbers_and_the_channel_name():
    a = _layer(BASE)
    b = _changed({3.0: [0.0, 0.75, 1.0], 4.0: [0.0, 0.5, 1.25]})
    diffs = diff_layers(a, b)
    assert [(d.path, d.time, d.kind) for d in diffs] == [
        ("/Character/Anim.blendShapeWeights", 3.0, "sample-value"),
        ("/Character/Anim.blendShapeWeights", 4.0, "sample-value")]
    first, second = diffs
    assert first.stats["max_abs"] == pytest.approx(0.25) and first.stats["index"] == (1,)
    assert (first.stats["channel"], second.stats["channel"]) == ("jawOpen", "smileL")
    assert (first.stats["values_differ"], first.stats["values_total"]) == (1, 3)
    assert (first.stats["samples_total"], first.stats["sample_index"], second.stats["sample_index"]) == (10, 2, 3)
    assert "max |a-b| = 0.25 at (1,) [jawOpen] (rtol=" in first.message


def test_channel_names_from_custom_data_and_only_when_the_count_matches():
    a = _layer(BASE)
    b = _layer(BASE)
    b.SetTimeSample("/Character/Anim.retarget:stddev", 5.0, Vt.FloatArray([0.1, 0.9]))
    [d] = diff_layers(a, b)
    assert d.stats["channel"] == "b" and "[b]" in d.message
    # two names for three weights: no naming at all
    a2, b2 = _layer(BASE, blend_shapes=["x", "y"]), _changed({2.0: [1.0, 0.5, 1.0]}, blend_shapes=["x", "y"])
    [d2] = diff_layers(a2, b2)
    assert d2.stats["channel"] is None and "[" not in d2.message.split("(rtol")[0]
    # names found in b when a lacks them
    a3, b3 = _layer(BASE, blend_shapes=None), _changed({2.0: [1.0, 0.5, 1.0]})
    [d3] = [d for d in diff_layers(a3, b3) if d.kind == "sample-value"]
    assert d3.stats["channel"] == "browsUp"


def test_points_are_named_by_their_markers_and_defaults_carry_numbers():
    layer = Sdf.Layer.CreateAnonymous("m.usda")
    pts = Sdf.PrimSpec(layer, "Markers", Sdf.SpecifierDef, "Points")
    Sdf.AttributeSpec(pts, "mocap:markerNames", Sdf.ValueTypeNames.TokenArray).default = Vt.TokenArray(["l", "r"])
    Sdf.AttributeSpec(pts, "points", Sdf.ValueTypeNames.Point3fArray).default = Vt.Vec3fArray([(0, 0, 0), (1, 1, 1)])
    other = Sdf.Layer.CreateAnonymous("n.usda")
    other.TransferContent(layer)
    other.GetAttributeAtPath("/Markers.points").default = Vt.Vec3fArray([(0, 0, 0), (1, 1.5, 1)])
    [d] = diff_layers(layer, other)
    assert d.kind == "default" and d.stats["index"] == (1, 1) and d.stats["channel"] == "r"
    assert d.stats["max_abs"] == pytest.approx(0.5) and "samples_total" not in d.stats


# ------------------------------------------------------------------------------------------- ignores
def test_path_ignored_matches_the_prim_part_and_ancestors():
    pats = ["/Character/*Clean*"]
    assert path_ignored("/Character/Cleaned", pats)
    assert path_ignored("/Character/Cleaned.points", pats)
    assert path_ignored("/Character/Cleaned/Child/Deeper.x", pats)
    assert not path_ignored("/Character/Anim.blendShapeWeights", pats)
    assert not path_ignored("/", ["*"])  # the layer's own metadata is never a prim
    assert not path_ignored("/Character/Cleaned", [])
    assert path_ignored("/Character/Anim.jawRotate", ["/Character/Anim"])  # a property's prim part counts
    assert not path_ignored("/Character/Anim.jawRotate", ["/Character/Anim.jawRotate"])  # globs are prim paths


def test_ignore_paths_leave_out_prims_properties_and_descendants():
    a = _layer(BASE)
    b = _changed({3.0: [0.0, 0.75, 1.0]})
    Sdf.PrimSpec(b.GetPrimAtPath("/Character/Cleaned"), "New", Sdf.SpecifierDef, "Scope")
    b.GetPrimAtPath("/Character").SetInfo("kind", "component")
    kinds = [(d.path, d.kind) for d in diff_layers(a, b)]
    assert kinds == [("/Character", "prim-metadata"), ("/Character/Anim.blendShapeWeights", "sample-value"),
                     ("/Character/Cleaned/New", "prim-added")]
    assert [(d.path, d.kind) for d in diff_layers(a, b, ignore_paths=["/Character/Clean*"])] == kinds[:2]
    assert [(d.path, d.kind) for d in diff_layers(a, b, ignore_paths=["*/Anim", "/Character/Cleaned"])] == \
        kinds[:1]
    assert diff_layers(a, b, ignore_paths="/Character") == []  # one string is one glob, and covers everything


def test_ignore_is_an_alias_of_ignore_keys():
    a = _layer(BASE)
    b = _layer(BASE)
    b.customLayerData = {"studio:take": 3}
    assert len(diff_layers(a, b)) == 1
    assert diff_layers(a, b, ignore=["studio:*"]) == diff_layers(a, b, ignore_keys=["studio:*"]) == []
    with pytest.raises(TypeError, match="not both"):
        diff_layers(a, b, ignore=["x"], ignore_keys=["y"])


# ---------------------------------------------------------------------------------------- tolerances
def test_tolerances_first_matching_rule_wins_and_fills_in_from_default():
    tol = Tolerances(1e-6, 1e-9, (AttributeTolerance("*.blendShapeWeights", atol=1e-3),
                                  AttributeTolerance("/Character/*", rtol=0.5, atol=2.0)))
    assert tol.for_path("/Character/Anim.blendShapeWeights") == (1e-6, 1e-3)
    assert tol.for_path("/Character/Anim.jawRotate") == (0.5, 2.0)
    assert tol.for_path("/Other.x") == (1e-6, 1e-9)
    assert tol.for_path("/") == (1e-6, 1e-9)
    assert tol.with_defaults(0.0, 0.0).for_path("/Character/Anim.blendShapeWeights") == (0.0, 1e-3)


def test_per_attribute_tolerances_in_diff_layers():
    a = _layer(BASE)
    b = _changed({3.0: [0.0, 0.5001, 1.0]}, jaw={3.0: 1.0001})
    assert {d.path for d in diff_layers(a, b)} == {"/Character/Anim.blendShapeWeights", "/Character/Anim.jawRotate"}
    mapping = {"attribute": [{"path": "/Character/Anim.blendShapeWeights", "atol": 1e-3}]}
    assert [d.path for d in diff_layers(a, b, tolerances=mapping)] == ["/Character/Anim.jawRotate"]
    loose = {"default": {"atol": 1e-3}, "attribute": [{"path": "*.jawRotate", "atol": 0}]}
    diffs = diff_layers(a, b, tolerances=loose)
    assert [d.path for d in diffs] == ["/Character/Anim.jawRotate"]
    assert "atol=0" in diffs[0].message  # the message states the tolerance that applied
    # without [default], rtol/atol arguments are the defaults
    assert diff_layers(a, b, atol=1e-3, tolerances={"attribute": []}) == []
    with pytest.raises(InputError, match="unknown key 'atl'"):
        diff_layers(a, b, tolerances={"attribute": [{"path": "*", "atl": 1}]})


def _toml(tmp_path, text, name="tol.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_tolerances_reads_the_documented_format(tmp_path):
    path = _toml(tmp_path, '[default]\nrtol = 1e-5\natol = 1e-8\n\n[[attribute]]\n'
                           'path = "/Character/Anim.blendShapeWeights"   # weights\natol = 1e-4\n\n'
                           '[[attribute]]\npath = "*.retarget:stddev"\natol = 1e-3\nrtol = 0\n')
    tol = load_tolerances(path)
    assert (tol.rtol, tol.atol) == (1e-5, 1e-8)
    assert tol.rules == (AttributeTolerance("/Character/Anim.blendShapeWeights", None, 1e-4),
                         AttributeTolerance("*.retarget:stddev", 0.0, 1e-3))
    assert load_tolerances(_toml(tmp_path, "", "empty.toml"), rtol=0.1, atol=0.2) == Tolerances(0.1, 0.2)


@pytest.mark.parametrize("text,expected", [
    ("[default]\nrtol = = 1\n", r"bad\.toml: not valid TOML: .*line 2"),
    ("[default]\nrtol = 1e-6\natl = 3\n", r"bad\.toml, line 3: unknown key 'default\.atl'"),
    ("tolerance = 1\n", r"bad\.toml, line 1: unknown key 'tolerance'"),
    ('[[attribute]]\npath = "*"\n\n[[attribute]]\npath = "*.x"\nrtol = "big"\n',
     r"bad\.toml, line 6: attribute #2 \(\*\.x\)\.rtol: expected a number, got 'big'"),
    ('[[attribute]]\natol = 1\n', r"bad\.toml, line 1: attribute #1: 'path' .* is required"),
    ('[default]\natol = -1\n', r"bad\.toml, line 2: default\.atol: expected a finite non-negative"),
    ('[default]\natol = nan\n', r"bad\.toml, line 2: default\.atol: expected a finite non-negative"),
    ('[[attribute]]\npath = "*"\nscale = 2\n', r"bad\.toml, line 3: attribute #1: unknown key 'scale'"),
    ('default = 3\n', r"bad\.toml: 'default' must be a table"),
    ('attribute = {path = "*"}\n', r"bad\.toml: 'attribute' must be an array of tables"),
])
def test_bad_tolerance_files_name_the_file_line_and_key(tmp_path, text, expected):
    with pytest.raises(InputError, match=expected):
        load_tolerances(_toml(tmp_path, text, "bad.toml"))


def test_missing_or_binary_tolerance_file(tmp_path):
    with pytest.raises(InputError, match="nope.toml: tolerances file not found"):
        load_tolerances(tmp_path / "nope.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="bin.toml: not UTF-8"):
        load_tolerances(tmp_path / "bin.toml")


# ------------------------------------------------------------------------------------- summary, runs
def _summary_case():
    a = _layer(BASE)
    b = _changed({2.0: [0.0, 0.5, 1.1], 3.0: [0.3, 0.5, 1.0], 7.0: [0.0, 0.5, 0.2]})
    b.SetTimeSample("/Character/Anim.blendShapeWeights", 11.0, Vt.FloatArray([0, 0, 0]))
    b.EraseTimeSample("/Character/Anim.blendShapeWeights", 1.0)
    anim = b.GetPrimAtPath("/Character/Anim")
    for name in ("extraA", "extraB"):
        Sdf.AttributeSpec(anim, name, Sdf.ValueTypeNames.Float)
    del b.GetPrimAtPath("/Character").nameChildren["Cleaned"]
    return diff_layers(a, b)


def test_summarize_gives_one_record_per_attribute():
    diffs = _summary_case()
    assert len(diffs) == 8
    records = summarize(diffs)
    assert [(r.path, r.kind, r.count) for r in records] == [
        ("/Character/Anim.blendShapeWeights", "samples", 5),
        ("/Character/Anim", "property-added", 2),
        ("/Character/Cleaned", "prim-removed", 1)]
    weights = records[0]
    assert (weights.samples_differ, weights.samples_total) == (5, 11)
    assert (weights.samples_value, weights.samples_added, weights.samples_removed) == (3, 1, 1)
    assert (weights.first_time, weights.last_time) == (1.0, 11.0)
    assert weights.max_abs == pytest.approx(0.8) and weights.max_time == 7.0
    assert (weights.max_index, weights.channel) == ((2,), "smileL")
    assert (weights.prim, weights.attribute) == ("/Character/Anim", "blendShapeWeights")
    assert str(weights) == ("/Character/Anim.blendShapeWeights: 5 of 11 samples differ in [1, 11] "
                            "(3 by value, 1 only in b, 1 only in a); max |a-b| = 0.8 @ 7 at (2,) [smileL]")
    assert str(records[1]) == "/Character/Anim: property-added: 2 properties only in b: extraA, extraB"
    assert str(records[2]).startswith("/Character/Cleaned: prim-removed: prim (def Points) only in a")
    assert summarize([]) == []


def test_summary_json_records_hold_numbers():
    records = [r.to_json() for r in summarize(_summary_case())]
    text = json.dumps(records, allow_nan=False)  # valid JSON, no NaN
    weights = json.loads(text)[0]
    assert weights == {
        "path": "/Character/Anim.blendShapeWeights", "prim": "/Character/Anim", "attribute": "blendShapeWeights",
        "kind": "samples", "count": 5, "samples_differ": 5, "samples_total": 11, "samples_value": 3,
        "samples_added": 1, "samples_removed": 1, "first_time": 1.0, "last_time": 11.0,
        "max_abs": pytest.approx(0.8), "max_time": 7.0, "max_index": [2], "channel": "smileL"}
    assert json.loads(text)[1]["message"].startswith("2 properties only in b")


def test_group_samples_folds_consecutive_runs_of_one_kind():
    diffs = _summary_case()
    items = group_samples(diffs)
    # samples 2 and 3 differ by value: one run; 1 (removed) is another kind, 7 and 11 stand alone
    assert [(type(i).__name__, i.kind) for i in items] == [
        ("Difference", "sample-removed"), ("SampleRun", "sample-value"), ("Difference", "sample-value"),
        ("Difference", "sample-added"), ("Difference", "property-added"), ("Difference", "property-added"),
        ("Difference", "prim-removed")]
    run = items[1]
    assert isinstance(run, SampleRun)
    assert (run.count, run.first_time, run.last_time, run.samples_total) == (2, 2.0, 3.0, 11)
    assert (run.max_abs, run.max_time, run.max_index, run.channel) == (pytest.approx(0.3), 3.0, (0,), "browsUp")
    assert str(run) == ("/Character/Anim.blendShapeWeights @ [2, 3]: sample-value: 2 of 11 samples differ, "
                        "max |a-b| = 0.3 @ 3 at (0,) [browsUp]")
    assert [items[0], *items[2:]] == [diffs[0], *diffs[3:]]
    assert group_samples(diffs, min_run=10**6) == diffs
    # a long run of added samples
    b = _layer({**BASE, **{float(t): [0, 0, 0] for t in range(11, 31)}})
    grouped = group_samples(diff_layers(_layer(BASE), b))
    assert [str(g) for g in grouped] == [
        f"/Character/Anim.{name} @ [11, 30]: sample-added: 20 of 30 time samples only in b"
        for name in ("blendShapeWeights", "jawRotate", "retarget:stddev")]


def test_json_values_are_numbers_and_arrays():
    assert json_value(Vt.Vec3fArray([(1, 2, 3)])) == [[1.0, 2.0, 3.0]]
    assert json_value(Vt.FloatArray([0.5, float("nan")])) == [0.5, "nan"]
    assert json_value(Vt.TokenArray(["a", "b"])) == ["a", "b"]
    assert json_value(Gf.Matrix2d(1)) == [[1.0, 0.0], [0.0, 1.0]]
    assert json_value(Gf.Quatf(1, 0, 0, 0)) == [1.0, 0.0, 0.0, 0.0]
    assert json_value(Vt.Int64Array([1, 2])) == [1, 2]
    assert json_value(3) == 3 and json_value(float("inf")) == "inf" and json_value(True) is True
    assert json_value({"k": Vt.IntArray([1])}) == {"k": [1]}
    assert json_value(Sdf.AssetPath("./m.usdc")) == "./m.usdc"
    assert json_value(None) is None and json_value("x") == "x"
    a = _layer(BASE)
    b = _changed({3.0: [0.0, float("nan"), 1.0]})
    [d] = diff_layers(a, b)
    record = json.loads(json.dumps(difference_record(d), allow_nan=False))
    assert record["max_abs"] == "inf" and record["channel"] == "jawOpen" and record["b"] == [0.0, "nan", 1.0]
    assert (record["time"], record["samples_total"], record["max_index"]) == (3.0, 10, [1])
    assert math.isclose(record["a"][1], 0.5)


def test_summary_record_defaults():
    r = SummaryRecord("/", "layer-metadata", 1, "upAxis: 'Y' != 'Z'")
    assert str(r) == "/: layer-metadata: upAxis: 'Y' != 'Z'" and r.prim == "/" and r.attribute is None
    assert r.to_json() == {"path": "/", "prim": "/", "attribute": None, "kind": "layer-metadata", "count": 1,
                           "message": "upAxis: 'Y' != 'Z'"}
