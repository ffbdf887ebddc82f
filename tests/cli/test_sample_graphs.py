"""Both sample graphs run from the command line: the generative family (the shot's own /Graph, Retargeter()'s
default, what ``usdretarget demo`` runs) and the paper pipeline (paper_graph.usda), scored against the sample's
known ground truth."""

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

from usdretarget.cli import main
from usdretarget.sample_stages import face
from usdretarget.sample_stages.generate import CHARACTER_ANIM, PAPER_GRAPH_FILE, generate, performance
from usdretarget.usd.rigs import read_parameters

def _run(folder: Path, graph_file: str | None):
    shot = generate(folder)
    graph = ["--graph", str(folder / graph_file)] if graph_file else []
    assert main(["-q", "run", str(shot), "--no-progress", *graph]) == 0
    stage = Usd.Stage.Open(str(folder / "shot_retargeted.usda"))
    shapes = read_parameters(stage, CHARACTER_ANIM)
    jaw = read_parameters(stage, [f"{CHARACTER_ANIM}.{face.JAW_PARAMETER}"], times=shapes.times)
    order = [list(shapes.names).index(n) for n in face.CHARACTER_SHAPES]
    values = np.column_stack([np.asarray(shapes.values)[:, order], np.asarray(jaw.values)[:, 0]])
    frames = np.rint(np.asarray(shapes.times) - stage.GetStartTimeCode()).astype(int)
    return frames, values


@pytest.fixture(scope="module")
def scores(tmp_path_factory):
    truth = face.character_response(performance()["weights"])
    spread = truth.std(axis=0)
    result = {}
    for name, graph_file in (("paper", PAPER_GRAPH_FILE), ("generative", None)):
        folder = tmp_path_factory.mktemp(name) / "shot"
        frames, values = _run(folder, graph_file)
        err = (values - truth[frames]) / spread  # each channel relative to its spread (mixed units)
        result[name] = float(np.sqrt(np.mean(err ** 2)))
    return result


def test_both_sample_graphs_beat_predicting_the_mean(scores):
    assert scores["paper"] < 1.0 and scores["generative"] < 1.0


def test_generative_default_is_more_accurate_than_the_paper_graph(scores):
    assert scores["generative"] < 0.8 * scores["paper"], scores
