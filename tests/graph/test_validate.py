"""Graph validation: every fault is an InputError naming the prim path at fault."""

import pytest

from usdretarget.errors import InputError
from usdretarget.graph import GraphError, graph_from_spec, validate_graph
from graph_nodetypes import registry


def check(spec, *fragments):
    with pytest.raises(GraphError) as info:
        validate_graph(graph_from_spec(spec), registry())
    assert isinstance(info.value, InputError)
    text = str(info.value)
    for f in fragments:
        assert f in text, text
    return info.value


def test_valid_graph_gets_edges_and_instances():
    g = validate_graph(graph_from_spec({
        "A": {"type": "test.Const", "inputs": {"value": 2.0}},
        "B": {"type": "test.Add", "connect": {"a": "A.value"}, "inputs": {"b": 1}},
    }), registry())
    assert list(g.edges) == [("/Graph/A", "/Graph/B")]
    assert g.edges["/Graph/A", "/Graph/B"]["ports"] == [("value", "a")]
    assert g.nodes["/Graph/B"]["node"].prim_path == "/Graph/B"


def test_unknown_type():
    check({"A": {"type": "test.Nope"}}, "/Graph/A", "unknown node type 'test.Nope'", "test.Const")


def test_missing_type():
    check({"A": {}}, "/Graph/A", "no node:type")


def test_version_newer_than_installed():
    check({"A": {"type": "test.Add", "version": 3, "inputs": {"a": 1.0}}},
          "/Graph/A", "node:version 3", "installed version 2")


def test_older_version_is_accepted():
    validate_graph(graph_from_spec({"A": {"type": "test.Add", "version": 1, "inputs": {"a": 1.0}}}), registry())


def test_missing_required_input():
    check({"A": {"type": "test.Add"}}, "/Graph/A.inputs:a", "required double input missing")


def test_missing_required_relationship():
    check({"R": {"type": "test.ReadPoints"}}, "/Graph/R.inputs:prim", "author a relationship")


def test_unknown_input():
    check({"A": {"type": "test.Add", "inputs": {"a": 1.0, "sigma": 2.0}}}, "/Graph/A.inputs:sigma", "no input 'sigma'")


def test_literal_type_mismatch():
    check({"A": {"type": "test.Add", "inputs": {"a": "one"}}}, "/Graph/A.inputs:a", "type mismatch", "string")


def test_literal_on_connection_only_port():
    check({"P": {"type": "test.Apply", "inputs": {"model": 1.0}}}, "/Graph/P.inputs:model", "can only be connected")


def test_dangling_connection_to_missing_node():
    check({"B": {"type": "test.Add", "connect": {"a": "Ghost.value"}}}, "/Graph/B.inputs:a", "dangling", "/Graph/Ghost")


def test_dangling_connection_to_missing_output():
    check({"A": {"type": "test.Const"}, "B": {"type": "test.Add", "connect": {"a": "A.nothing"}}},
          "/Graph/B.inputs:a", "dangling", "no output 'nothing'")


def test_connection_type_mismatch():
    check({"A": {"type": "test.Const"}, "P": {"type": "test.Apply", "connect": {"model": "A.value"}}},
          "/Graph/P.inputs:model", "type mismatch", "double", "TestModel")


def test_connection_into_relationship_port():
    check({"A": {"type": "test.Const"}, "R": {"type": "test.ReadPoints", "connect": {"prim": "A.value"}}},
          "/Graph/R.inputs:prim", "relationship, not a connection")


def test_relationship_on_attribute_port():
    check({"A": {"type": "test.Add", "inputs": {"a": 1.0}, "rels": {"b": ["/X"]}}}, "/Graph/A.inputs:b", "not a relationship")


def test_two_connections_into_one_input():
    check({"A": {"type": "test.Const"}, "C": {"type": "test.Const"},
           "B": {"type": "test.Add", "connect": {"a": ["A.value", "C.value"]}}}, "/Graph/B.inputs:a", "2 connections")


def test_cycle():
    check({"A": {"type": "test.Add", "connect": {"a": "B.sum"}}, "B": {"type": "test.Add", "connect": {"a": "A.sum"}}},
          "cycle", "/Graph/A", "/Graph/B")


def test_all_problems_reported_at_once():
    err = check({"A": {"type": "test.Nope"}, "B": {"type": "test.Add"}}, "/Graph/A", "/Graph/B.inputs:a")
    assert len(err.problems) == 2
