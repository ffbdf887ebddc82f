"""The built-in graph computes exactly what ``Retargeter.fit`` + ``predict`` compute on the same data."""

import numpy as np
import pytest

from usdretarget import Retargeter


@pytest.fixture(scope="module")
def reference(evaluated):
    _shot, _stage, _g, res, _ctx = evaluated
    t = res.value("/PaperGraph/Correspondences", "training")
    markers = res.value("/PaperGraph/Stabilize", "markers")
    r = Retargeter(config="sgplvm", latent_dim=8, n_neighbors=8, per_column_x=False, per_column_y=True, n_unlabeled=100,
                   max_iter=250, theta3_max=1e4, prior_weight=1.0, random_state=0)
    r.fit(t.X_l, t.Y_l, t.X_u, t.Y_u, source_names=t.source_names, target_names=t.target_names,
          labeled_index_x=t.labeled_index_x)
    X, O = markers.flatten()
    return r, X, O, markers


def test_training_data_shapes(evaluated):
    res = evaluated[3]
    t = res.value("/PaperGraph/Correspondences", "training")
    assert t.X_l.shape == (16, 78) and t.Y_l.shape == (16, 13)
    assert t.X_u.shape[0] == 200 - 24 and t.Y_u.shape == (150, 13)
    assert t.target_names[-1] == "jawRotate"
    assert np.isfinite(t.X_u).all() and t.labeled_index_x is not None and t.labeled_index_x.size == 16


def test_model_equals_retargeter_fit(evaluated, reference):
    r, *_ = reference
    g = evaluated[3].value("/PaperGraph/Train", "model")
    np.testing.assert_array_equal(g.unlabeled_index_x_, r.unlabeled_index_x_)
    np.testing.assert_array_equal(g.unlabeled_index_y_, r.unlabeled_index_y_)
    np.testing.assert_allclose(g.model_.Z, r.model_.Z, rtol=0, atol=1e-10)
    np.testing.assert_allclose(g.model_.theta_x, r.model_.theta_x, rtol=1e-12)
    np.testing.assert_allclose(g.model_.theta_y, r.model_.theta_y, rtol=1e-12)


def test_animation_equals_retargeter_predict(evaluated, reference):
    r, X, O, markers = reference
    res = evaluated[3]
    Y_ref, std_ref = r.predict(X, O, times=markers.seconds, return_std=True)
    track = res.value("/PaperGraph/TargetMap", "animation")
    assert track.names == tuple(r.normalizer_y_.names)
    np.testing.assert_allclose(track.values, Y_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.value("/PaperGraph/TargetMap", "stddev"), std_ref, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(track.times, markers.times)


def test_cleaned_markers_equal_retargeter_map_source(evaluated, reference):
    r, X, O, markers = reference
    res = evaluated[3]
    Z_ref, X_clean = r.map_source(X, O, times=markers.seconds)
    np.testing.assert_allclose(res.value("/PaperGraph/SourceMap", "latents").Z, Z_ref, rtol=0, atol=1e-10)
    cleaned = res.value("/PaperGraph/SourceMap", "cleaned")
    np.testing.assert_allclose(cleaned.points.reshape(len(X), -1), X_clean, rtol=0, atol=1e-10)
    assert cleaned.valid.all()


def test_complete_pose_node_equals_retargeter(evaluated, reference):
    from usdretarget.graph import EvalContext, evaluate, graph_from_spec, validate_graph
    from usdretarget.graph import NodeRegistry, Node, Port
    import usdretarget_nodes as N

    r, *_ = reference
    model = evaluated[3].value("/PaperGraph/Train", "model")

    class Given(Node):
        type_name = "test.GivenModel"
        outputs = (Port("model", "RetargetModel"),)

        def compute(self, ctx):
            return {"model": model}

    reg = NodeRegistry()
    reg.register(Given)
    reg.register(N.CompletePose)
    g = validate_graph(graph_from_spec({
        "M": {"type": "test.GivenModel"},
        "P": {"type": "CompletePose", "connect": {"model": "M.model"},
              "inputs": {"knownNames": ["smileL", "jawRotate"], "knownValues": [0.8, 12.0]}},
    }), reg)
    pose = evaluate(g, EvalContext()).value("/Graph/P", "pose")
    names = list(r.normalizer_y_.names)
    values = np.zeros(len(names))
    known = np.zeros(len(names), dtype=bool)
    for n, v in (("smileL", 0.8), ("jawRotate", 12.0)):
        values[names.index(n)] = v
        known[names.index(n)] = True
    np.testing.assert_allclose(pose.values[0], r.complete_pose(values, known), rtol=0, atol=1e-10)
    assert pose.values[0, names.index("jawRotate")] == 12.0


def test_prior_weight_auto_equals_retargeter(evaluated):
    from pxr import Usd

    from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
    from usdretarget.graph.usd_graph import read_graph

    shot = evaluated[0]
    from pxr import Sdf

    from usdretarget.usd.shot import open_shot

    stage, graph_path = open_shot(shot, str(shot.parent / "paper_graph.usda"))
    with Usd.EditContext(stage, stage.GetSessionLayer()):  # priorWeight 0 means "auto"; keep the model in memory
        train = stage.GetPrimAtPath("/PaperGraph/Train")
        train.CreateAttribute("inputs:priorWeight", Sdf.ValueTypeNames.Double).Set(0.0)
        train.GetAttribute("inputs:modelPath").Set("")
    res = evaluate(validate_graph(read_graph(stage, graph_path), default_registry()), EvalContext(stage=stage),
                   targets=["/PaperGraph/TargetMap"])
    t = res.value("/PaperGraph/Correspondences", "training")
    markers = res.value("/PaperGraph/Stabilize", "markers")
    r = Retargeter(config="sgplvm", per_column_y=True, prior_weight="auto", max_iter=250, random_state=0).fit(
        t.X_l, t.Y_l, t.X_u, t.Y_u, source_names=t.source_names, target_names=t.target_names,
        labeled_index_x=t.labeled_index_x)
    X, O = markers.flatten()
    np.testing.assert_allclose(res.value("/PaperGraph/TargetMap", "animation").values,
                               r.predict(X, O, times=markers.seconds), rtol=0, atol=1e-10)
