"""Evaluation order, cache keys and the in-memory / persistent caches."""

import pytest

from usdretarget.errors import ExecutionError, InputError
from usdretarget.graph import EvalContext, evaluate, graph_from_spec, validate_graph
import graph_nodetypes as nodetypes
from graph_nodetypes import CALLS, Train, registry


def build(gain=1.0, iters=10, value=2.0):
    return validate_graph(graph_from_spec({
        "C": {"type": "test.Const", "inputs": {"value": value}},
        "T": {"type": "test.Train", "connect": {"x": "C.value"}, "inputs": {"iters": iters}},
        "P": {"type": "test.Apply", "connect": {"model": "T.model"}, "inputs": {"gain": gain}},
        "S": {"type": "test.Sink", "connect": {"value": "P.y"}},
    }), registry())


@pytest.fixture(autouse=True)
def clean():
    CALLS.clear()
    Train.STORE.clear()
    nodetypes.Sink.WRITTEN.clear()


def test_values_flow_in_topological_order():
    res = evaluate(build(gain=3.0), EvalContext(output=object()))
    assert res.value("/Graph/P", "y") == pytest.approx(60.0)
    assert nodetypes.Sink.WRITTEN == [60.0]
    assert set(res.status.values()) == {"computed"}


def test_changing_a_mapping_parameter_does_not_retrain():
    ctx = EvalContext(output=object())
    first = evaluate(build(gain=1.0), ctx)
    second = evaluate(build(gain=5.0), ctx)
    assert CALLS["/Graph/T"] == 1 and CALLS["/Graph/P"] == 2
    assert second.status["/Graph/T"] == "cached" and second.status["/Graph/P"] == "computed"
    assert first.keys["/Graph/T"] == second.keys["/Graph/T"]
    assert first.keys["/Graph/P"] != second.keys["/Graph/P"]
    assert second.value("/Graph/P", "y") == pytest.approx(100.0)
    assert nodetypes.Sink.WRITTEN == [20.0, 100.0]  # writers run every time


def test_changing_an_upstream_value_changes_downstream_keys():
    a = evaluate(build(value=2.0), EvalContext())
    b = evaluate(build(value=3.0), EvalContext())
    assert all(a.keys[p] != b.keys[p] for p in ("/Graph/C", "/Graph/T", "/Graph/P"))
    assert a.keys["/Graph/S"] != b.keys["/Graph/S"]


def test_keys_are_deterministic_sha256():
    a = evaluate(build(), EvalContext())
    b = evaluate(build(), EvalContext())
    assert a.keys == b.keys
    assert all(len(k) == 64 for k in a.keys.values())


def test_persistent_lookup_skips_node_and_its_upstream():
    key = evaluate(build(), EvalContext()).keys["/Graph/T"]
    CALLS.clear()
    Train.STORE[key] = {"model": {"w": 7.0}}
    res = evaluate(build(gain=2.0), EvalContext())
    assert res.status["/Graph/T"] == "loaded"
    assert "/Graph/T" not in CALLS and "/Graph/C" not in CALLS  # upstream not needed
    assert res.status["/Graph/C"] == "skipped"
    assert res.value("/Graph/P", "y") == pytest.approx(14.0)


def test_version_is_part_of_the_key(monkeypatch):
    a = evaluate(build(), EvalContext()).keys
    monkeypatch.setattr(Train, "version", 2)
    b = evaluate(build(), EvalContext()).keys
    assert a["/Graph/C"] == b["/Graph/C"] and a["/Graph/T"] != b["/Graph/T"]


def test_node_failure_is_execution_error_naming_the_prim(monkeypatch):
    def boom(self, ctx, model, gain):
        raise RuntimeError("singular")
    monkeypatch.setattr(nodetypes.Apply, "compute", boom)
    with pytest.raises(ExecutionError, match="/Graph/P .*singular"):
        evaluate(build(), EvalContext())


def test_node_input_error_names_the_prim(monkeypatch):
    def bad(self, ctx, model, gain):
        raise InputError("gain must be positive")
    monkeypatch.setattr(nodetypes.Apply, "compute", bad)
    with pytest.raises(InputError, match="/Graph/P: gain must be positive"):
        evaluate(build(), EvalContext())
