"""The generative graph (one node per step of Retargeter()'s default family) computes exactly what
``Retargeter().fit`` + ``predict`` compute on the same data."""

import numpy as np
import pytest

from usdretarget import Retargeter


@pytest.fixture(scope="module")
def gen_graph(tmp_path_factory, sample_copier):
    from pxr import Usd

    from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
    from usdretarget.graph.usd_graph import read_graph
    from usdretarget_nodes.generative import author_generative_graph

    shot = sample_copier(tmp_path_factory.mktemp("genshot"))
    stage = Usd.Stage.Open(str(shot))
    stage.SetEditTarget(stage.GetSessionLayer())
    author_generative_graph(stage, "/GenerativeGraph", markers="/Actor/Markers", correspondences="/Correspondences",
                            character="/Character/Anim", extra_parameters=["jawRotate"])
    g = validate_graph(read_graph(stage, "/GenerativeGraph"), default_registry())
    res = evaluate(g, EvalContext(stage=stage))
    t = res.value("/GenerativeGraph/Correspondences", "training")
    markers = res.value("/GenerativeGraph/Stabilize", "markers")
    r = Retargeter().fit(t.X_l, t.Y_l, t.X_u, t.Y_u, source_names=t.source_names, target_names=t.target_names,
                         labeled_index_x=t.labeled_index_x, labeled_index_y=t.labeled_index_y)
    X, O = markers.flatten()
    return res, r, X, O, markers


def test_generative_nodes_are_builtins():
    from usdretarget.graph import default_registry
    from usdretarget_nodes import generative

    reg = default_registry()
    for cls in generative.NODE_TYPES:
        assert reg.get(cls.type_name) is cls and cls.doc and cls.version >= 1


def test_model_equals_default_retargeter_fit(gen_graph):
    res, r, *_ = gen_graph
    g = res.value("/GenerativeGraph/Blend", "model")
    assert g.family_ == r.family_ == "generative"
    a, b = g.model_, r.model_
    assert (a.noise_, a.tau_) == (b.noise_, b.tau_)
    for name in ("lower_", "upper_", "marker_var_", "relevance_"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.map_.W, b.map_.W, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.prior_.precision, b.prior_.precision, rtol=1e-12, atol=1e-10)
    np.testing.assert_array_equal(g.unlabeled_index_x_, r.unlabeled_index_x_)
    np.testing.assert_array_equal(g.unlabeled_index_y_, r.unlabeled_index_y_)
    assert r.blend and g.blend and a.blend_ is not None and b.blend_ is not None  # the blend is the default
    assert (a.blend_.hidden, a.blend_.regressor.length, a.blend_.regressor.penalty) == \
        (b.blend_.hidden, b.blend_.regressor.length, b.blend_.regressor.penalty)
    for name in ("alpha", "var_ratio"):
        np.testing.assert_allclose(getattr(a.blend_, name), getattr(b.blend_, name), rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.blend_.regressor.A, b.blend_.regressor.A, rtol=0, atol=1e-10)


def test_linear_map_node_equals_retargeter_without_blend(gen_graph):
    res, r, *_ = gen_graph
    lin = res.value("/GenerativeGraph/Train", "model")
    assert not lin.blend and lin.model_.blend_ is None
    t = res.value("/GenerativeGraph/Correspondences", "training")
    r0 = Retargeter(blend=False).fit(t.X_l, t.Y_l, t.X_u, t.Y_u, labeled_index_x=t.labeled_index_x,
                                     labeled_index_y=t.labeled_index_y)
    np.testing.assert_allclose(lin.model_.map_.W, r0.model_.map_.W, rtol=0, atol=1e-10)
    np.testing.assert_allclose(lin.model_.map_.W, r.model_.map_.W, rtol=0, atol=1e-10)  # the blend is added after


def test_animation_equals_default_retargeter_predict(gen_graph):
    res, r, X, O, markers = gen_graph
    assert not O.all(), "the sample shot has occlusions: the hidden-marker handling is exercised"
    Y_ref, std_ref = r.predict(X, O, times=markers.seconds, return_std=True)
    track = res.value("/GenerativeGraph/TargetMap", "animation")
    assert track.names == tuple(r.normalizer_y_.names)
    np.testing.assert_allclose(track.values, Y_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.value("/GenerativeGraph/TargetMap", "stddev"), std_ref, rtol=0, atol=1e-10)
    Z_ref, X_clean = r.map_source(X, O, times=markers.seconds)
    np.testing.assert_allclose(res.value("/GenerativeGraph/SourceMap", "latents").Z, Z_ref, rtol=0, atol=1e-10)
    cleaned = res.value("/GenerativeGraph/SourceMap", "cleaned")
    np.testing.assert_allclose(cleaned.points.reshape(len(X), -1), X_clean, rtol=0, atol=1e-10)


def test_generative_nodes_refuse_a_gplvm_model(gen_graph):
    from usdretarget.errors import InputError
    from usdretarget_nodes.generative import GenerativeTargetMap

    res, *_ = gen_graph
    lat = res.value("/GenerativeGraph/SourceMap", "latents")
    gplvm = Retargeter(config="sgplvm", max_iter=5, random_state=0)
    gplvm.model_ = object()
    with pytest.raises(InputError, match="generative"):
        GenerativeTargetMap("/G/T").compute(None, gplvm, lat)


def test_complete_pose_node_equals_retargeter(gen_graph):
    from usdretarget_nodes.generative import GenerativeCompletePose

    res, r, *_ = gen_graph
    g = res.value("/GenerativeGraph/Blend", "model")
    names = r.normalizer_y_.names
    values = np.array([0.7, 0.2])
    out = GenerativeCompletePose("/G/C").compute(type("Ctx", (), {"stage": None})(), g, [names[0], names[3]], values)
    known = np.zeros(len(names), bool)
    known[[0, 3]] = True
    full = r.normalizer_y_.mean.copy()
    full[[0, 3]] = values
    np.testing.assert_allclose(out["pose"].values[0], r.complete_pose(full, known), rtol=0, atol=1e-10)
