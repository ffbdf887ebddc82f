"""Progress of the slow steps: the model's ``progress(done, total)`` callbacks (the generative fit's leave-one-out
loop, both families' source maps in every mode, the shared GPLVM's training) are called with increasing counts
that reach the total, leave every result bit-identical, and drive the nodes' bars (on a terminal, not under CI)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from usdretarget import Retargeter
from usdretarget.model.estimator import MODES
from usdretarget.progress import Progress, progress_enabled
from usdretarget.sample_stages import face
from usdretarget.sample_stages.generate import LABEL_FRAMES, performance


class Recorder:
    """A progress callback that keeps every (done, total) it is given."""

    def __init__(self):
        self.calls: list[tuple[int, int]] = []

    def __call__(self, done, total):
        self.calls.append((int(done), int(total)))

    def check(self, total: int | None = None) -> None:
        """At least one call; one total throughout; counts never decrease, stay within it and end on it."""
        assert self.calls, "the progress callback was never called"
        totals = {t for _, t in self.calls}
        assert len(totals) == 1, self.calls
        (t,) = totals
        if total is not None:
            assert t == total
        done = [d for d, _ in self.calls]
        assert all(b >= a for a, b in zip(done, done[1:])), done
        assert 0 <= done[0] and done[-1] == t, done


@pytest.fixture(scope="module")
def data():
    """The sample's take (200 frames, 26 markers, cm) with its occlusions as NaN, the labelled pairs and the
    character's true response (200, 13)."""
    take = performance()
    T = take["markers"].shape[0]
    X = take["markers"].reshape(T, -1).copy()
    observed = np.repeat(take["valid"], 3, axis=1)
    X[~observed] = np.nan
    Y = face.character_response(take["weights"])
    idx = list(LABEL_FRAMES)
    return X, observed, Y, idx


def _fit(family, data, progress=None):
    X, observed, Y, idx = data
    X_u = np.where(observed, X, 0.0)[observed.all(axis=1)]
    r = Retargeter() if family == "generative" else Retargeter(config="sgplvm", max_iter=20, random_state=0)
    return r.fit(X[idx], Y[idx], X_u, Y, progress=progress)


@pytest.fixture(scope="module")
def fitted(data):
    return {f: _fit(f, data) for f in ("generative", "sgplvm")}


# ------------------------------------------------------------------------------------------------ fitting
def test_generative_fit_reports_each_left_out_pair_and_is_bit_identical(data, fitted):
    rec = Recorder()
    with_cb = _fit("generative", data, rec)
    rec.check(total=len(LABEL_FRAMES))
    done = [d for d, _ in rec.calls]  # one call per batch of left-out pairs, ending with all of them
    assert len(done) > 1 and done == sorted(set(done)) and done[-1] == len(LABEL_FRAMES)
    plain = fitted["generative"].model_
    assert np.array_equal(with_cb.model_.loo_scores_, plain.loo_scores_)
    assert np.array_equal(with_cb.model_.map_.W, plain.map_.W) and np.array_equal(with_cb.model_.map_.b, plain.map_.b)
    assert (with_cb.model_.noise_, with_cb.model_.tau_) == (plain.noise_, plain.tau_)


def test_generative_fit_with_given_noise_and_tau_reports_done(data):
    from usdretarget.model.generative import fit_map

    fitted = _fit("generative", data).model_
    rec = Recorder()
    X, _observed, Y, idx = data
    Yn_l = fitted.standardizer_.transform(Y[idx])
    lmap, scores = fit_map(X[idx], Yn_l, fitted.pca_, fitted.prior_, fitted.lower_, fitted.upper_,
                           noise=fitted.noise_, tau=fitted.tau_, progress=rec)
    assert scores is None and rec.calls == [(1, 1)]
    assert np.array_equal(lmap.W, fit_map(X[idx], Yn_l, fitted.pca_, fitted.prior_, fitted.lower_, fitted.upper_,
                                          noise=fitted.noise_, tau=fitted.tau_)[0].W)


def test_sgplvm_fit_reports_training_iterations_and_is_bit_identical(data, fitted):
    rec = Recorder()
    with_cb = _fit("sgplvm", data, rec)
    rec.check(total=20)
    assert len(rec.calls) > 2  # per iteration, not only at the end
    assert np.array_equal(with_cb.model_.Z, fitted["sgplvm"].model_.Z)
    assert np.array_equal(with_cb.model_.gp_x.theta, fitted["sgplvm"].model_.gp_x.theta)


# ------------------------------------------------------------------------------------------------ mapping
@pytest.mark.parametrize("family", ["generative", "sgplvm"])
@pytest.mark.parametrize("mode", MODES)
def test_map_source_reports_progress_and_is_bit_identical(data, fitted, family, mode):
    X, observed, _Y, _idx = data
    est = fitted[family]
    est.set_params(mode=mode)
    try:
        times = np.arange(X.shape[0]) / 24.0
        plain = est.map_source(X, observed, times)
        rec = Recorder()
        with_cb = est.map_source(X, observed, times, progress=rec)
    finally:
        est.set_params(mode="online")
    offline_total = 500  # both families' smoother iteration cap
    rec.check(total=offline_total if mode == "offline" else X.shape[0])
    assert np.array_equal(with_cb.Z, plain.Z) and np.array_equal(with_cb.X_clean, plain.X_clean)
    assert np.array_equal(with_cb.weights, plain.weights)


def test_online_mapping_reports_per_chunk_of_frames(data, fitted):
    """A long shot's bar moves while it maps: the shared GPLVM's online filter reports every 100 frames and the
    generative per-frame solve after each group of frames (256 frames where hidden markers are walked)."""
    from usdretarget.model.sgplvm.source_map import PROGRESS_FRAMES

    X, observed, _Y, _idx = data
    rec = Recorder()
    fitted["sgplvm"].map_source(X, observed, progress=rec)
    assert [d for d, _ in rec.calls] == [0] + list(range(PROGRESS_FRAMES, X.shape[0] + 1, PROGRESS_FRAMES))
    rec = Recorder()
    fitted["generative"].map_source(X, observed, progress=rec)
    assert len(rec.calls) > 1 and rec.calls[0][0] < X.shape[0]


# ------------------------------------------------------------------------------------------------ the bar
class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_the_callback_and_draws_done_of_total():
    out = Terminal()
    with Progress(None, "fitting", stream=out, enabled=True) as bar:
        for i in range(1, 5):
            bar(i, 4)
    assert bar.n == 4 and bar.total == 4
    assert "fitting [" in out.getvalue() and "4/4" in out.getvalue()


def test_bars_stay_off_off_a_terminal_and_under_ci(monkeypatch):
    monkeypatch.delenv("CI", raising=False)
    assert progress_enabled(Terminal()) and not progress_enabled(io.StringIO())
    monkeypatch.setenv("CI", "true")
    out = Terminal()
    with Progress(10, "mapping", stream=out) as bar:
        bar(10, 10)
    assert not progress_enabled(out) and out.getvalue() == ""


@pytest.mark.parametrize("graph, bars", [(None, ("fitting", "mapping")), ("paper_graph.usda", ("training", "mapping"))])
def test_run_shows_a_bar_for_the_fit_and_the_mapping_on_a_terminal(tmp_path, monkeypatch, graph, bars):
    import sys

    from sample_shot import copy_sample_shot
    from usdretarget.graph.runner import run_shot

    shot = copy_sample_shot(tmp_path / "shot")
    monkeypatch.delenv("CI", raising=False)
    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    run_shot(shot, graph=None if graph is None else str(shot.parent / graph), progress=True)
    text = err.getvalue()
    for desc in bars:
        assert f"{desc} [" in text, text
    assert "200/200" in text  # the mapping bar ends on every frame
    if graph is None:
        assert f"{len(LABEL_FRAMES)}/{len(LABEL_FRAMES)}" in text  # the leave-one-out fit, one step per label
