"""Issue 9 on the engine: keys hash every resolved input (defaults included) and the node version; a model layer of
an older node version is retrained with a message; inputs are checked (port checks and ``Node.check``) after the
scene readers and before any compute; model layers are written only when the run succeeds; files a run writes are
placed in its output folder; the output-folder lock."""

import logging
import re
from pathlib import Path

import pytest
from pxr import Usd

from usdretarget.errors import InputError
from usdretarget.graph import EvalContext, Node, NodeRegistry, Port, evaluate, graph_from_spec, validate_graph
from usdretarget.graph.output_files import place_file
import graph_nodetypes as nodetypes
from graph_nodetypes import CALLS



def _registry(*extra):
    reg = NodeRegistry()
    for cls in nodetypes.ALL + extra:
        reg.register(cls, "tests")
    return reg


# ----------------------------------------------------------------------------------- item 10: keys
def test_key_hashes_port_defaults(monkeypatch):
    spec = {"C": {"type": "test.Const", "inputs": {}}, "A": {"type": "test.Add", "connect": {"a": "C.value"}}}
    first = evaluate(validate_graph(graph_from_spec(spec), _registry()), EvalContext())
    new_inputs = (Port("a", "double", required=True), Port("b", "double", 5.0))
    monkeypatch.setattr(nodetypes.Add, "inputs", new_inputs)
    second = evaluate(validate_graph(graph_from_spec(spec), _registry()), EvalContext())
    assert second.keys["/Graph/C"] == first.keys["/Graph/C"]
    assert second.keys["/Graph/A"] != first.keys["/Graph/A"]
    assert second.value("/Graph/A", "sum") == 6.0


def test_key_same_for_authored_default_and_default():
    a = graph_from_spec({"C": {"type": "test.Const", "inputs": {"value": 1.0}}})
    b = graph_from_spec({"C": {"type": "test.Const"}})
    ka = evaluate(validate_graph(a, _registry()), EvalContext()).keys["/Graph/C"]
    kb = evaluate(validate_graph(b, _registry()), EvalContext()).keys["/Graph/C"]
    assert ka == kb


def test_key_hashes_installed_version(monkeypatch):
    spec = {"C": {"type": "test.Const"}}
    k1 = evaluate(validate_graph(graph_from_spec(spec), _registry()), EvalContext()).keys["/Graph/C"]
    monkeypatch.setattr(nodetypes.Const, "version", 2)
    k2 = evaluate(validate_graph(graph_from_spec(spec), _registry()), EvalContext()).keys["/Graph/C"]
    assert k1 != k2




def test_model_of_an_older_node_version_is_retrained_with_a_message(shot, monkeypatch, caplog):
    monkeypatch.setattr(logging.getLogger("usdretarget"), "propagate", True)
    import usdretarget_nodes.learn as learn
    from usdretarget.graph.runner import run_shot
    from usdretarget.usd.model_store import NODE_VERSION_KEY
    from usdretarget.usd.output import open_layer

    graph = shot.parent / "paper_graph.usda"  # the sample's shared-GPLVM graph
    current = f'node:type = "TrainSGPLVM"\n        uniform int node:version = {learn.TrainSGPLVM.version}'
    assert current in graph.read_text()
    graph.write_text(graph.read_text().replace(current, current[:-len(str(learn.TrainSGPLVM.version))] + "1"))
    first = run_shot(shot, graph=str(graph))  # a graph written for version 1 runs on the installed node
    model = shot.parent / "shot_paper_model.usdc"
    assert first.result.status["/PaperGraph/Train"] == "computed"
    assert open_layer(model).customLayerData[NODE_VERSION_KEY] == learn.TrainSGPLVM.version
    assert run_shot(shot, graph=str(graph)).result.status["/PaperGraph/Train"] == "loaded"
    # a newer installed TrainSGPLVM: the graph authoring node:version = 1 still runs, the stored model is retrained
    monkeypatch.setattr(learn.TrainSGPLVM, "version", learn.TrainSGPLVM.version + 1)
    with caplog.at_level(logging.INFO, logger="usdretarget"):
        again = run_shot(shot, graph=str(graph))
    assert again.result.status["/PaperGraph/Train"] == "computed"
    assert f"made by TrainSGPLVM version {learn.TrainSGPLVM.version - 1}" in caplog.text
    assert f"installed: version {learn.TrainSGPLVM.version}" in caplog.text
    assert open_layer(model).customLayerData[NODE_VERSION_KEY] == learn.TrainSGPLVM.version


def test_model_without_a_recorded_node_version_is_retrained_with_a_message(shot, monkeypatch, caplog):
    monkeypatch.setattr(logging.getLogger("usdretarget"), "propagate", True)
    from usdretarget.graph.runner import run_shot
    from usdretarget.usd.model_io import load_retargeter, save_retargeter

    graph = shot.parent / "paper_graph.usda"  # the sample's shared-GPLVM graph
    run_shot(shot, graph=str(graph))
    model = shot.parent / "shot_paper_model.usdc"
    r = load_retargeter(model)
    save_retargeter(model, r, input_hash="0" * 64, meters_per_unit=1.0)  # as an older usdretarget wrote it
    with caplog.at_level(logging.INFO, logger="usdretarget"):
        again = run_shot(shot, graph=str(graph))
    assert again.result.status["/PaperGraph/Train"] == "computed"
    assert "did not record the node version" in caplog.text


def test_authored_version_newer_than_installed_is_refused(shot):
    from usdretarget.graph.runner import run_shot

    graph = shot.parent / "paper_graph.usda"  # the sample's shared-GPLVM graph
    text, n = re.subn(r'(node:type = "TrainSGPLVM"\n        uniform int node:version = )\d+', r"\g<1>99",
                      graph.read_text())
    assert n == 1
    graph.write_text(text)
    with pytest.raises(InputError, match="/PaperGraph/Train: node:version 99 of TrainSGPLVM is newer"):
        run_shot(shot, graph=str(graph))


# ----------------------------------------------------------------------------------- item 7: checks
class Checked(Node):
    type_name = "test.Checked"
    inputs = (Port("points", "Points", required=True), Port("limit", "double", 100.0),
              Port("path", "asset", "", suffixes=(".usda", ".usdc")), Port("model", "TestModel"))
    outputs = (Port("y", "double"),)
    SEEN: list = []

    def check(self, ctx, inputs):
        self.SEEN.append((inputs["points"] is not None, inputs["model"], dict(CALLS)))
        if inputs["points"].sum() > inputs["limit"]:
            raise InputError(f"{self.prim_path}.inputs:limit: the points sum over {inputs['limit']}")

    def compute(self, ctx, points, limit, path, model):
        return {"y": float(points.sum())}


STAGE = """#usda 1.0
def Points "Cloud"
{
    point3f[] points = [(1, 2, 3), (4, 5, 6)]
}
"""


def _checked_graph(tmp_path, **inputs):
    path = tmp_path / "s.usda"
    path.write_text(STAGE)
    stage = Usd.Stage.Open(str(path))
    spec = {
        "Read": {"type": "test.ReadPoints", "rels": {"prim": ["/Cloud"]}},
        "T": {"type": "test.Train", "inputs": {"x": 1.0}},
        "Chk": {"type": "test.Checked", "inputs": inputs, "connect": {"points": "Read.points", "model": "T.model"}},
    }
    return stage, validate_graph(graph_from_spec(spec), _registry(Checked))


def test_check_hook_sees_scene_readers_before_any_compute(tmp_path):
    CALLS.clear()
    Checked.SEEN.clear()
    stage, g = _checked_graph(tmp_path)
    evaluate(g, EvalContext(stage=stage))
    has_points, model, calls = Checked.SEEN[0]
    assert has_points and model is None  # the scene reader ran, the trainer not yet
    assert calls == {"/Graph/Read": 1}


def test_check_hook_refuses_before_any_compute(tmp_path):
    CALLS.clear()
    stage, g = _checked_graph(tmp_path, limit=1.0)
    with pytest.raises(InputError, match=r"/Graph/Chk.inputs:limit: the points sum over 1"):
        evaluate(g, EvalContext(stage=stage))
    assert "/Graph/T" not in CALLS


def test_asset_suffix_checked_before_any_compute(tmp_path):
    CALLS.clear()
    stage, g = _checked_graph(tmp_path, path="model.txt")
    with pytest.raises(InputError, match=r"/Graph/Chk.inputs:path: 'model.txt' must end in .usda, .usdc"):
        evaluate(g, EvalContext(stage=stage))
    assert "/Graph/T" not in CALLS


def test_every_problem_reported_together(tmp_path):
    stage, g = _checked_graph(tmp_path, limit=1.0, path="m.txt")
    with pytest.raises(InputError, match="2 input problems") as err:
        evaluate(g, EvalContext(stage=stage))
    assert "inputs:limit" in str(err.value) and "inputs:path" in str(err.value)


# ----------------------------------------------------------------------------------- item 7: deferred model
class SavesModel(Node):
    type_name = "test.SavesModel"
    inputs = (Port("x", "double", 1.0), Port("modelPath", "asset", "", output_file=True))
    outputs = (Port("model", "TestModel"),)

    def compute(self, ctx, x, modelPath):
        from usdretarget import Retargeter
        import numpy as np

        rng = np.random.default_rng(0)
        X, Y = rng.normal(size=(12, 3)), rng.normal(size=(12, 2))
        r = Retargeter(random_state=0).fit(X, Y)
        ctx.save_model(modelPath, r, input_hash=self.key, meters_per_unit=1.0)
        assert not Path(modelPath).exists()  # deferred
        return {"model": {"w": x}}


class Fails(Node):
    type_name = "test.Fails"
    inputs = (Port("model", "TestModel", required=True),)
    outputs = (Port("y", "double"),)

    def compute(self, ctx, model):
        raise RuntimeError("injected failure after training")


def test_model_layer_written_only_when_the_run_succeeds(tmp_path):
    from usdretarget.errors import ExecutionError
    from usdretarget.usd.model_store import NODE_TYPE_KEY
    from usdretarget.usd.output import open_layer

    path = tmp_path / "m.usdc"
    reg = _registry(SavesModel, Fails)
    bad = {"S": {"type": "test.SavesModel", "inputs": {"modelPath": str(path)}},
           "F": {"type": "test.Fails", "connect": {"model": "S.model"}}}
    with pytest.raises(ExecutionError, match="injected"):
        evaluate(validate_graph(graph_from_spec(bad), reg), EvalContext())
    assert sorted(tmp_path.iterdir()) == []
    good = {"S": {"type": "test.SavesModel", "inputs": {"modelPath": str(path)}},
            "A": {"type": "test.Apply", "connect": {"model": "S.model"}}}
    evaluate(validate_graph(graph_from_spec(good), reg), EvalContext())
    assert [p.name for p in tmp_path.iterdir()] == ["m.usdc"]
    assert open_layer(path).customLayerData[NODE_TYPE_KEY] == "test.SavesModel"


def test_deferred_model_refuses_a_user_file_at_once(tmp_path):
    user = tmp_path / "m.usda"
    user.write_text("#usda 1.0\ndef \"Mine\" {}\n")
    spec = {"S": {"type": "test.SavesModel", "inputs": {"modelPath": str(user)}}}
    with pytest.raises(InputError, match="not a usdretarget model layer"):
        evaluate(validate_graph(graph_from_spec(spec), _registry(SavesModel)), EvalContext())
    assert user.read_text().startswith("#usda 1.0\ndef \"Mine\"")


# ----------------------------------------------------------------------------------- item 9: placement
@pytest.mark.parametrize("authored,expected", [
    ("./model.usdc", "s010_model.usdc"), ("model.usda", "s010_model.usda"), ("./s010_model.usdc", "s010_model.usdc"),
    ("models/m.usdc", "models/s010_m.usdc"), ("./a/../m.usdc", "s010_m.usdc"),
])
def test_place_file_in_the_output_folder_named_after_the_shot(tmp_path, authored, expected):
    final, rel = place_file(authored, tmp_path, "s010", "/G/T.inputs:modelPath")
    assert rel == expected and final == (tmp_path / expected).resolve()


@pytest.mark.parametrize("authored", ["../m.usdc", "/abs/m.usdc", "a/../../m.usdc", "..", "C:/m.usdc"])
def test_place_file_refuses_paths_leaving_the_folder(tmp_path, authored):
    with pytest.raises(InputError, match=r"/G/T.inputs:modelPath = .*LoadModel"):
        place_file(authored, tmp_path, "s010", "/G/T.inputs:modelPath")


# ----------------------------------------------------------------------------------- item 12: the lock
def test_lock_file_records_the_holder_and_is_removed(tmp_path):
    import json
    import os

    from usdretarget.lock import ShotLock, lock_path

    with ShotLock(tmp_path, "s010", command="test"):
        info = json.loads(lock_path(tmp_path, "s010").read_text())
        assert info["pid"] == os.getpid() and info["host"] and info["started"]
        with pytest.raises(InputError, match=f"pid {os.getpid()} on host"):
            ShotLock(tmp_path, "s010", wait=0.3).acquire()
        with ShotLock(tmp_path, "s020"):  # another shot in the same folder is independent
            pass
    assert not lock_path(tmp_path, "s010").exists()


def test_lock_creates_and_removes_an_empty_output_folder(tmp_path):
    from usdretarget.lock import ShotLock

    out = tmp_path / "new" / "out"
    with ShotLock(out, "s"):
        assert out.is_dir()
    assert not out.exists()


def test_graph_runner_does_not_import_pxr():
    import usdretarget.graph.runner as runner

    source = Path(runner.__file__).read_text()
    assert "pxr" not in source
    for name in ("build", "evaluate", "checks", "output_files", "node", "ports", "registry", "hashing"):
        assert "from pxr" not in (Path(runner.__file__).parent / f"{name}.py").read_text(), name

