"""Small node types for the engine tests (not installed anywhere)."""

from __future__ import annotations

import numpy as np

from usdretarget.graph import REL, Node, Port

CALLS: dict[str, int] = {}


def _count(name: str) -> None:
    CALLS[name] = CALLS.get(name, 0) + 1


class Const(Node):
    type_name = "test.Const"
    inputs = (Port("value", "double", 1.0),)
    outputs = (Port("value", "double"),)

    def compute(self, ctx, value):
        _count(self.prim_path)
        return {"value": float(value)}


class Add(Node):
    type_name = "test.Add"
    version = 2
    inputs = (Port("a", "double", required=True), Port("b", "double", 0.0))
    outputs = (Port("sum", "double"),)

    def compute(self, ctx, a, b):
        _count(self.prim_path)
        return {"sum": a + b}


class Train(Node):
    """Expensive step with a persistent store (like the model layer): ``store`` maps key -> outputs."""

    type_name = "test.Train"
    inputs = (Port("x", "double", required=True), Port("iters", "int", 10))
    outputs = (Port("model", "TestModel"),)
    STORE: dict[str, dict] = {}

    def compute(self, ctx, x, iters):
        _count(self.prim_path)
        out = {"model": {"w": x * iters}}
        return out

    def lookup(self, ctx, key, **literals):
        return self.STORE.get(key)


class Apply(Node):
    type_name = "test.Apply"
    inputs = (Port("model", "TestModel", required=True), Port("gain", "double", 1.0))
    outputs = (Port("y", "double"),)

    def compute(self, ctx, model, gain):
        _count(self.prim_path)
        return {"y": model["w"] * gain}


class ReadPoints(Node):
    """Reads a points prim of the stage (a scene reader)."""

    type_name = "test.ReadPoints"
    reads_scene = True
    inputs = (Port("prim", REL, required=True),)
    outputs = (Port("points", "Points"),)

    def compute(self, ctx, prim):
        _count(self.prim_path)
        attr = ctx.stage.GetPrimAtPath(prim[0]).GetAttribute("points")
        return {"points": np.array(attr.Get(), dtype=float)}


class SumPoints(Node):
    type_name = "test.SumPoints"
    inputs = (Port("points", "Points", required=True), Port("names", "token[]", ()), Port("path", "asset", ""))
    outputs = (Port("total", "double"),)

    def compute(self, ctx, points, names, path):
        _count(self.prim_path)
        return {"total": float(points.sum())}


class Sink(Node):
    type_name = "test.Sink"
    writes_output = True
    inputs = (Port("value", "double", required=True),)
    outputs = ()
    WRITTEN: list = []

    def compute(self, ctx, value):
        return {}

    def write(self, ctx, outputs, value):
        self.WRITTEN.append(value)


ALL = (Const, Add, Train, Apply, ReadPoints, SumPoints, Sink)


def registry():
    from usdretarget.graph import NodeRegistry

    reg = NodeRegistry()
    for cls in ALL:
        reg.register(cls, "tests")
    return reg
