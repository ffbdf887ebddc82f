"""`usdretarget diff` for CI: the two sample graphs' outputs summarised in a handful of lines with channel
names, grouped default output, --all, --ignore-path, --tolerances, --json numbers, exit codes."""

from __future__ import annotations

import json

import pytest
from pxr import Sdf, Vt
from sample_shot import copy_sample_shot

from usdretarget.cli import main

META_KEYS = ["--ignore", "usdretarget:graph", "--ignore", "usdretarget:node*"]


@pytest.fixture(scope="module")
def two_graphs(tmp_path_factory):
    """The sample shot run with its graph and with its paper graph: two generated layers."""
    shot = copy_sample_shot(tmp_path_factory.mktemp("diffci") / "shot")
    assert main(["-q", "run", str(shot), "--no-progress"]) == 0
    other = shot.parent.parent / "other"
    assert main(["-q", "run", str(shot), "--graph", str(shot.parent / "paper_graph.usda"),
                 "--out", str(other), "--no-progress"]) == 0
    blend_shapes = list(Sdf.Layer.FindOrOpen(str(shot.parent / "character.usda"))
                        .GetAttributeAtPath("/Character/Anim.blendShapes").default)
    return str(shot.parent / "shot_retarget.usdc"), str(other / "shot_retarget.usdc"), blend_shapes


def _out(capsys) -> list[str]:
    return capsys.readouterr().out.strip().splitlines()


def test_summary_of_the_two_sample_graphs_is_a_handful_of_lines_with_channel_names(two_graphs, capsys):
    a, b, blend_shapes = two_graphs
    assert main(["diff", a, b, "--summary"]) == 1
    lines = _out(capsys)
    assert len(lines) <= 12, lines
    footer = lines[-1]
    total = int(footer.split()[0])
    assert total > 1000 and "time samples of 6 attribute(s) differ" in footer
    weights = [line for line in lines if line.startswith("/Character/Anim.blendShapeWeights: ")]
    assert len(weights) == 1 and "200 of 200 samples differ in [1, 200]; max |a-b| = " in weights[0]
    channel = weights[0].rsplit("[", 1)[1].rstrip("]")
    assert channel in blend_shapes  # a name, not an index like (4,)
    stddev = [line for line in lines if line.startswith("/Character/Anim.retarget:stddev: ")]
    assert stddev and stddev[0].endswith("]")  # named by its customData.names
    points = [line for line in lines if line.startswith("/Actor/MarkersCleaned.points: ")]
    assert points and "] " not in points[0] and points[0].endswith("]")

    # the default output groups the runs of samples too; --all lists every sample
    assert main(["diff", a, b]) == 1
    grouped = _out(capsys)
    assert len(grouped) <= 12 and grouped[-1] == f"{total} difference(s)"
    assert any(line.startswith("/Character/Anim.blendShapeWeights @ [1, 200]: sample-value: 200 of 200 "
                               "samples differ, max |a-b| = ") for line in grouped)
    assert main(["diff", a, b, "--all"]) == 1
    every = _out(capsys)
    assert len(every) == total + 1
    assert sum(line.startswith("/Character/Anim.blendShapeWeights @ ") for line in every) == 200


def test_json_summary_holds_numbers(two_graphs, capsys):
    a, b, blend_shapes = two_graphs
    assert main(["diff", a, b, "--summary", "--json"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["schema"] == 1 and data["equal"] is False and data["count"] > 1000
    assert (data["a"], data["b"], data["composed"], data["shown"]) == (a, b, False, len(data["summary"]))
    [weights] = [r for r in data["summary"] if r["path"] == "/Character/Anim.blendShapeWeights"]
    assert (weights["kind"], weights["prim"], weights["attribute"]) == ("samples", "/Character/Anim",
                                                                        "blendShapeWeights")
    assert (weights["samples_differ"], weights["samples_total"], weights["first_time"], weights["last_time"]) == \
        (200, 200, 1.0, 200.0)
    assert isinstance(weights["max_abs"], float) and weights["max_abs"] > 0
    assert isinstance(weights["max_time"], float) and isinstance(weights["max_index"], list)
    assert weights["channel"] == blend_shapes[weights["max_index"][0]]
    assert {r["kind"] for r in data["summary"]} == {"samples", "layer-metadata"}


def test_json_differences_hold_values_as_arrays(two_graphs, capsys):
    a, b, _ = two_graphs
    assert main(["diff", a, b, "--json", "--ignore-path", "/Actor", "--limit", "5"] + META_KEYS) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["shown"] == 5 and data["count"] == 800 and len(data["differences"]) == 5
    first = data["differences"][0]
    assert (first["path"], first["time"], first["kind"]) == ("/Character/Anim.blendShapeWeights", 1.0,
                                                             "sample-value")
    assert len(first["a"]) == len(first["b"]) == 12 and all(isinstance(x, float) for x in first["a"])
    assert max(abs(x - y) for x, y in zip(first["a"], first["b"])) == pytest.approx(first["max_abs"], rel=1e-6)
    assert isinstance(first["channel"], str) and first["samples_total"] == 200


def test_ignore_path_and_keys_leave_nothing(two_graphs, capsys):
    a, b, _ = two_graphs
    assert main(["diff", a, b, "--ignore-path", "/Actor/*Cleaned*", "--summary"]) == 1
    lines = _out(capsys)
    assert not any(line.startswith("/Actor") for line in lines)
    assert sum(line.startswith("/Character/Anim.") for line in lines) == 4
    assert main(["diff", a, b, "--ignore-path", "/Actor", "--ignore-path", "/Character"] + META_KEYS) == 0
    assert _out(capsys) == ["layers are equal"]


def test_tolerances_file_and_command_line_override(two_graphs, tmp_path, capsys):
    a, b, _ = two_graphs
    tol = tmp_path / "tol.toml"
    tol.write_text('[default]\natol = 1e3\n\n[[attribute]]\npath = "/Character/Anim.blendShapeWeights"\n'
                   'atol = 1e-6\n')
    assert main(["diff", a, b, "--tolerances", str(tol), "--summary"] + META_KEYS) == 1
    lines = _out(capsys)
    assert [line.split(":")[0] for line in lines[:-1]] == ["/Character/Anim.blendShapeWeights"]
    # an explicit --atol replaces the file's [default] (the rule stays)
    assert main(["diff", a, b, "--tolerances", str(tol), "--atol", "1e-9", "--summary"] + META_KEYS) == 1
    assert len(_out(capsys)) == 7
    tol.write_text('[default]\natol = 1e3\n[[attribute]]\npath = "*"\natol = 1e3\n')
    assert main(["diff", a, b, "--tolerances", str(tol)] + META_KEYS) == 0
    assert _out(capsys) == ["layers are equal"]


@pytest.mark.parametrize("text,message", [
    ("[default]\natol = 1e-9\nrtoll = 1\n", "line 3: unknown key 'default.rtoll'"),
    ("[[attribute]\n", "not valid TOML"),
    ('[[attribute]]\npath = "*"\natol = "loose"\n', "line 3: attribute #1 (*).atol: expected a number"),
])
def test_bad_tolerances_exit_2_naming_the_file(tmp_path, capsys, text, message):
    a = tmp_path / "a.usda"
    layer = Sdf.Layer.CreateNew(str(a))
    Sdf.PrimSpec(layer, "World", Sdf.SpecifierDef, "Xform")
    layer.Save()
    tol = tmp_path / "tolerances.toml"
    tol.write_text(text)
    assert main(["diff", str(a), str(a), "--tolerances", str(tol)]) == 2
    err = capsys.readouterr().err
    assert f"{tol}" in err and message in err
    assert main(["diff", str(a), str(a), "--tolerances", str(tmp_path / "none.toml")]) == 2
    assert "none.toml: tolerances file not found" in capsys.readouterr().err
    assert main(["diff", str(a), str(a), "--atol", "nan"]) == 2


def test_small_differences_print_one_line_each_and_equal_exits_0(tmp_path, capsys):
    paths = []
    for name, values in (("a", {1: 0.0, 2: 1.0, 3: 2.0, 4: 0.0, 5: 0.0}),
                         ("b", {1: 0.0, 2: 1.5, 3: 2.5, 4: 0.0, 5: 1.0})):
        layer = Sdf.Layer.CreateNew(str(tmp_path / f"{name}.usda"))
        prim = Sdf.PrimSpec(layer, "W", Sdf.SpecifierDef, "Xform")
        attr = Sdf.AttributeSpec(prim, "w", Sdf.ValueTypeNames.FloatArray)
        attr.customData = {"names": Vt.TokenArray(["jawOpen"])}
        for t, v in values.items():
            layer.SetTimeSample(attr.path, t, Vt.FloatArray([v]))
        layer.Save()
        paths.append(str(tmp_path / f"{name}.usda"))
    assert main(["diff", *paths]) == 1
    assert _out(capsys) == [
        "/W.w @ [2, 3]: sample-value: 2 of 5 samples differ, max |a-b| = 0.5 @ 2 at (0,) [jawOpen]",
        "/W.w @ 5: sample-value: max |a-b| = 1 at (0,) [jawOpen] (rtol=1e-06, atol=1e-09)",
        "3 difference(s)"]
    assert main(["diff", *paths, "--summary", "--limit", "1"]) == 1
    assert _out(capsys) == [
        "/W.w: 3 of 5 samples differ in [2, 5]; max |a-b| = 1 @ 5 at (0,) [jawOpen]",
        "3 difference(s): time samples of 1 attribute(s) differ, 0 other difference(s)"]
    assert main(["diff", paths[0], paths[0], "--summary", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert (data["equal"], data["count"], data["summary"]) == (True, 0, [])
