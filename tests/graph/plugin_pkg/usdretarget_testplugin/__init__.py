"""A third-party node plugin: one node type that scales an array, registered through a callable entry point."""

import numpy as np

from usdretarget.graph import Node, Port


class ScaleArray(Node):
    """Multiply an array by a factor."""

    type_name = "testplugin.ScaleArray"
    version = 3
    doc = "Multiply an array by a factor."
    inputs = (Port("values", "double[]", required=True, doc="numbers"), Port("factor", "double", 2.0))
    outputs = (Port("values", "double[]"),)

    def compute(self, ctx, values, factor):
        return {"values": np.asarray(values, dtype=float) * factor}


def node_types():
    return [ScaleArray]
