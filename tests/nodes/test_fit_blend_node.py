"""FitBlend, the default graph's blend step: it changes the poses, it writes the model layer with the blend (a rerun
reuses it and skips the fit), enable=false is the linear map's model unchanged, and fewer than 3 labels are refused.

These run the sample shot's own graph (/Graph)."""

import dataclasses

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.errors import InputError
from usdretarget.graph import EvalContext, default_registry, evaluate, validate_graph
from usdretarget.graph.usd_graph import read_graph


def _run(shot):
    from usdretarget.usd.shot import open_shot

    stage = open_shot(shot)[0]
    g = validate_graph(read_graph(stage, "/Graph"), default_registry())
    return evaluate(g, EvalContext(stage=stage, cache={}))


@pytest.fixture(scope="module")
def runs(tmp_path_factory, sample_copier):
    shot = sample_copier(tmp_path_factory.mktemp("blendshot"))
    return shot, _run(shot), _run(shot)


class _Ctx:
    stage = None

    def __init__(self):
        self.reports = []

    def report(self, *args):
        self.reports.append(args)


def test_blend_changes_the_poses(runs):
    _, first, _ = runs
    lin = first.value("/Graph/Train", "model")
    blended = first.value("/Graph/Blend", "model")
    assert blended.model_.blend_.alpha.max() > 0.05
    markers = first.value("/Graph/Stabilize", "markers")
    X, O = markers.flatten()
    plain = lin.map_source(X, O, times=markers.seconds).Z  # the linear map's model: no blend
    Z = first.value("/Graph/SourceMap", "latents").Z
    assert np.abs(Z - plain).max() > 1e-3


def test_rerun_loads_the_model_layer_with_its_blend(runs):
    shot, first, again = runs
    assert again.status["/Graph/Blend"] == "loaded"
    assert again.status["/Graph/Train"] == "skipped"
    loaded = again.value("/Graph/Blend", "model")
    assert loaded.blend and loaded.model_.blend_ is not None
    np.testing.assert_allclose(loaded.model_.blend_.alpha, first.value("/Graph/Blend", "model").model_.blend_.alpha,
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.value("/Graph/TargetMap", "animation").values,
                               first.value("/Graph/TargetMap", "animation").values, rtol=0, atol=1e-10)


def test_disabled_blend_is_the_retargeter_without_blend(runs):
    from usdretarget_nodes.generative import FitBlend

    _, first, _ = runs
    t = first.value("/Graph/Correspondences", "training")
    lin = first.value("/Graph/Train", "model")
    out = FitBlend("/G/B").compute(_Ctx(), t, first.value("/Graph/Standardize", "targets"), lin, False, "fill",
                                   "")["model"]
    assert not out.blend and out.model_.blend_ is None and lin.model_.blend_ is None
    r0 = Retargeter(blend=False).fit(t.X_l, t.Y_l, t.X_u, t.Y_u, labeled_index_x=t.labeled_index_x,
                                     labeled_index_y=t.labeled_index_y)
    X, O = first.value("/Graph/Stabilize", "markers").flatten()
    np.testing.assert_allclose(out.predict(X, O), r0.predict(X, O), rtol=0, atol=1e-10)


def test_blend_is_skipped_below_three_labels(runs):
    from usdretarget_nodes.generative import FitBlend

    _, first, _ = runs
    t = first.value("/Graph/Correspondences", "training")
    tg = first.value("/Graph/Standardize", "targets")
    t2 = dataclasses.replace(t, X_l=t.X_l[:2], Y_l=t.Y_l[:2])
    tg2 = dataclasses.replace(tg, Yn_l=tg.Yn_l[:2])
    # as GenerativeRetargeter.fit: too few pairs to score the stacking by leave-one-out, so no blend (reported)
    ctx = _Ctx()
    out = FitBlend("/G/B").compute(ctx, t2, tg2, first.value("/Graph/Train", "model"), True, "fill", "")["model"]
    assert out.model_.blend_ is None
    assert any("blend skipped" in str(m) for m in ctx.reports)


def test_blend_refuses_a_model_that_has_one(runs):
    from usdretarget_nodes.generative import FitBlend

    _, first, _ = runs
    with pytest.raises(InputError, match="already has a blend"):
        FitBlend("/G/B").compute(_Ctx(), first.value("/Graph/Correspondences", "training"),
                                 first.value("/Graph/Standardize", "targets"), first.value("/Graph/Blend", "model"),
                                 True, "fill", "")
