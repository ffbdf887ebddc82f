"""Graphs authored in USD: reading, composition (overrides), validation errors with prim paths, scene readers."""

import textwrap

import numpy as np
import pytest
from pxr import Sdf, Usd

from usdretarget.errors import InputError
from usdretarget.graph import EvalContext, evaluate, validate_graph
from usdretarget.graph.usd_graph import author_graph, author_node, find_graphs, read_graph
import graph_nodetypes as nodetypes
from graph_nodetypes import CALLS, registry

SHOT = textwrap.dedent('''\
    #usda 1.0
    def Points "Cloud"
    {
        point3f[] points = [(1, 2, 3), (4, 5, 6)]
    }

    def RetargetGraph "Graph"
    {
        def RetargetNode "Read"
        {
            uniform token node:type = "test.ReadPoints"
            uniform int node:version = 1
            rel inputs:prim = </Cloud>
            token outputs:points
        }

        def RetargetNode "Sum"
        {
            uniform token node:type = "test.SumPoints"
            token inputs:points.connect = </Graph/Read.outputs:points>
            token[] inputs:names = ["a", "b"]
            asset inputs:path = @./model.usda@
        }

        def RetargetNode "Out"
        {
            uniform token node:type = "test.Sink"
            double inputs:value.connect = </Graph/Sum.outputs:total>
        }
    }
    ''')


@pytest.fixture
def shot(tmp_path):
    path = tmp_path / "shot.usda"
    path.write_text(SHOT)
    CALLS.clear()
    nodetypes.Sink.WRITTEN.clear()
    return path


def test_read_graph_from_usd(shot):
    stage = Usd.Stage.Open(str(shot))
    assert find_graphs(stage) == ["/Graph"]
    g = read_graph(stage)
    assert set(g.nodes) == {"/Graph/Read", "/Graph/Sum", "/Graph/Out"}
    sum_node = g.nodes["/Graph/Sum"]
    assert sum_node["type_name"] == "test.SumPoints" and sum_node["authored_version"] is None
    assert sum_node["connections"] == {"points": [("/Graph/Read", "points")]}
    assert sum_node["literals"]["names"][0] == ("a", "b")
    value, canon, usd_type = sum_node["literals"]["path"]
    assert usd_type == "asset" and canon == "./model.usda" and value == str(shot.parent / "model.usda")
    assert g.nodes["/Graph/Read"]["rels"] == {"prim": ["/Cloud"]}
    validate_graph(g, registry())
    assert set(g.edges) == {("/Graph/Read", "/Graph/Sum"), ("/Graph/Sum", "/Graph/Out")}


def test_evaluate_usd_graph_and_scene_edits_invalidate(shot):
    stage = Usd.Stage.Open(str(shot))
    ctx = EvalContext(stage=stage, output=object())
    res = evaluate(validate_graph(read_graph(stage), registry()), ctx)
    assert res.value("/Graph/Sum", "total") == pytest.approx(21.0)
    assert nodetypes.Sink.WRITTEN == [21.0]
    again = evaluate(validate_graph(read_graph(stage), registry()), ctx)
    assert again.status["/Graph/Sum"] == "cached" and again.keys == res.keys
    # editing the scene data (not the graph) changes the reader's key and everything downstream
    stage.GetPrimAtPath("/Cloud").GetAttribute("points").Set([(1, 1, 1)])
    edited = evaluate(validate_graph(read_graph(stage), registry()), ctx)
    assert edited.value("/Graph/Sum", "total") == pytest.approx(3.0)
    assert edited.keys["/Graph/Sum"] != res.keys["/Graph/Sum"]


def test_per_shot_override_in_a_stronger_layer(shot, tmp_path):
    override = tmp_path / "override.usda"
    override.write_text(textwrap.dedent(f'''\
        #usda 1.0
        (
            subLayers = [@{shot.name}@]
        )
        over "Graph"
        {{
            over "Out"
            {{
                double inputs:value.connect = None
                double inputs:value = 5
            }}
        }}
        '''))
    stage = Usd.Stage.Open(str(override))
    g = validate_graph(read_graph(stage), registry())
    assert g.nodes["/Graph/Out"]["literals"]["value"][0] == 5.0
    assert not g.in_edges("/Graph/Out")


def test_unknown_type_in_usd_names_prim(shot):
    shot.write_text(SHOT.replace('"test.SumPoints"', '"test.Missing"'))
    with pytest.raises(InputError, match=r"/Graph/Sum: unknown node type 'test.Missing'"):
        validate_graph(read_graph(Usd.Stage.Open(str(shot))), registry())


def test_dangling_connection_outside_graph(shot):
    shot.write_text(SHOT.replace("</Graph/Sum.outputs:total>", "</Cloud.points>"))
    with pytest.raises(InputError, match=r"/Graph/Out.inputs:value: dangling connection to /Cloud"):
        validate_graph(read_graph(Usd.Stage.Open(str(shot))), registry())


def test_newer_version_in_usd(shot):
    shot.write_text(SHOT.replace("uniform int node:version = 1", "uniform int node:version = 9"))
    with pytest.raises(InputError, match=r"/Graph/Read: node:version 9 .* newer than the installed version 1"):
        validate_graph(read_graph(Usd.Stage.Open(str(shot))), registry())


def test_no_graph_and_several_graphs(tmp_path):
    stage = Usd.Stage.CreateInMemory()
    with pytest.raises(InputError, match="no RetargetGraph"):
        read_graph(stage)
    author_graph(stage, "/G1")
    author_graph(stage, "/G2")
    with pytest.raises(InputError, match="several RetargetGraph prims"):
        read_graph(stage)
    assert set(read_graph(stage, "/G2").nodes) == set()
    with pytest.raises(InputError, match="/Nope"):
        read_graph(stage, "/Nope")


def test_author_node_round_trips():
    stage = Usd.Stage.CreateInMemory()
    author_graph(stage, "/Graph")
    author_node(stage, "/Graph/C", nodetypes.Const, values={"value": 4.0})
    author_node(stage, "/Graph/A", nodetypes.Add, values={"b": 1.5}, connect={"a": "C.value"})
    attr = stage.GetPrimAtPath("/Graph/A").GetAttribute("inputs:a")
    assert [str(p) for p in attr.GetConnections()] == ["/Graph/C.outputs:value"]
    assert stage.GetPrimAtPath("/Graph/A").GetAttribute("node:version").Get() == 2
    res = evaluate(validate_graph(read_graph(stage), registry()), EvalContext(stage=stage))
    assert res.value("/Graph/A", "sum") == pytest.approx(5.5)


def test_graph_interface_inputs_feed_nodes(shot):
    text = SHOT.replace('def RetargetGraph "Graph"\n{\n', 'def RetargetGraph "Graph"\n{\n    double inputs:gain = 7\n')
    text = text.replace("double inputs:value.connect = </Graph/Sum.outputs:total>",
                        "double inputs:value.connect = </Graph.inputs:gain>")
    shot.write_text(text)
    stage = Usd.Stage.Open(str(shot))
    g = validate_graph(read_graph(stage), registry())
    assert g.nodes["/Graph/Out"]["literals"]["value"][0] == 7.0 and not g.in_edges("/Graph/Out")
    evaluate(g, EvalContext(stage=stage, output=object()))
    assert nodetypes.Sink.WRITTEN == [7.0]


def test_choices_are_checked_before_running():
    from usdretarget.graph import NodeRegistry, Node, Port, graph_from_spec

    class Mode(Node):
        type_name = "test.Mode"
        inputs = (Port("mode", "token", "a", choices=("a", "b")),)

    reg = NodeRegistry()
    reg.register(Mode)
    validate_graph(graph_from_spec({"M": {"type": "test.Mode", "inputs": {"mode": "b"}}}), reg)
    with pytest.raises(InputError, match=r"/Graph/M.inputs:mode: 'c' is not one of 'a', 'b'"):
        validate_graph(graph_from_spec({"M": {"type": "test.Mode", "inputs": {"mode": "c"}}}), reg)
