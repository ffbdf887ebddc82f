"""A copy of the committed sample shot, evaluated once per module."""

from __future__ import annotations

import pytest

from sample_shot import copy_sample_shot as copy_shot


@pytest.fixture(scope="session")
def sample_copier():
    """A function copying the sample shot into a folder; returns its shot.usda."""
    return copy_shot


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """(shot path, stage, graph, result, ctx) of the sample's paper graph (``paper_graph.usda``, /PaperGraph)
    evaluated without an output layer."""
    from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget.usd.shot import open_shot

    shot = copy_shot(tmp_path_factory.mktemp("shot"))
    stage, graph_path = open_shot(shot, str(shot.parent / "paper_graph.usda"))
    g = validate_graph(read_graph(stage, graph_path), default_registry())
    ctx = EvalContext(stage=stage)
    return shot, stage, g, evaluate(g, ctx), ctx
