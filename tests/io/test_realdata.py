"""End to end on real data: build the facedata shot, `usdretarget run` it, score the written weights, and check
they agree with the accuracy benchmark's protocol on the same draw (skipped without ../shared/facedata)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]


def _protocol():
    path = REPO / "benchmarks" / "facedata_protocol.py"
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("facedata_protocol", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("facedata_protocol", mod)  # its dataclasses look their module up
    spec.loader.exec_module(sys.modules["facedata_protocol"])
    return sys.modules["facedata_protocol"]
    return mod


def test_real_shot_runs_and_matches_the_benchmark(facedata, tmp_path, monkeypatch):
    from usdretarget import Retargeter
    from usdretarget.cli import main
    from usdretarget.realdata import build_real_shot, ict_markers, read_retargeted

    shot = build_real_shot(tmp_path / "shot", facedata=facedata, n_labels=20, performance=slice(0, 100))
    monkeypatch.chdir(shot.folder)
    assert main(["-q", "run", str(shot.shot)]) == 0
    Y_run = read_retargeted(shot)
    assert Y_run.shape == (100, 52) and np.all(np.isfinite(Y_run))

    truth, scored = shot.truth, shot.scored
    rms = lambda a, b: float(np.sqrt(np.mean((a[scored] - b[scored]) ** 2)))  # noqa: E731
    fp = _protocol()
    if fp is None:
        pytest.skip("benchmarks/facedata_protocol.py not found: agreement with the benchmark not checked")
    # the benchmark's data on the same draw: identical markers, curves and frames
    root = Path(facedata)
    L, P, T = (fp.load_take(root, t, cache_dir=tmp_path / "cache") for t in ("alex_rom_3", "alex_rom_4", shot.test_take))
    d = fp.make_draws(1, len(L.curves), len(T.curves), len(P.curves), max_labels=40, n_unlabeled=100, seed=0)[0]
    np.testing.assert_array_equal(shot.label_rows, d.labels[:20])
    np.testing.assert_array_equal(shot.unlabeled_source_rows, d.unlabeled_source)
    np.testing.assert_array_equal(shot.unlabeled_target_rows, d.unlabeled_target)
    np.testing.assert_array_equal(ict_markers(root)[1], T.marker_ids)
    np.testing.assert_array_equal(shot.truth, T.curves[:100])
    assert tuple(T.target_names) == shot.target_names
    # a real retargeting: clearly better than the benchmark's "mean" method (mean of the training poses)
    mean_pose = np.vstack([L.curves[d.labels[:20]], P.curves[d.unlabeled_target]]).mean(0)
    assert rms(Y_run, truth) < 0.85 * rms(np.tile(mean_pose, (truth.shape[0], 1)), truth)
    model = Retargeter(config="sgplvm", random_state=0).fit(L.markers[d.labels[:20]], L.curves[d.labels[:20]],
                                           T.markers[d.unlabeled_source], P.curves[d.unlabeled_target])
    Y_bench = np.clip(model.predict(T.markers[:100], times=T.times_s[:100]), 0.0, 1.0)  # the run clamps weights
    assert abs(rms(Y_run, truth) - rms(Y_bench, truth)) < 0.02 * rms(Y_bench, truth)
    assert np.abs(Y_run - Y_bench).max() < 0.05


def test_real_shot_with_head_motion_and_occlusions(facedata, tmp_path, monkeypatch):
    """The harder capture: rigid markers, head motion (stabilised by the graph) and occlusion bursts."""
    from usdretarget.cli import main
    from usdretarget.realdata import build_real_shot, read_retargeted

    shot = build_real_shot(tmp_path / "hard", facedata=facedata, performance=slice(0, 100), n_rigid=6,
                           head_rotation_deg=4.0, head_translation_m=0.02, occlusion_rate_hz=0.3)
    assert len(shot.marker_names) == 114 and not shot.valid.all()
    monkeypatch.chdir(shot.folder)
    assert main(["-q", "run", str(shot.shot)]) == 0
    Y = read_retargeted(shot)
    sc = shot.scored
    rms = float(np.sqrt(np.mean((Y[sc] - shot.truth[sc]) ** 2)))
    rms_mean = float(np.sqrt(np.mean((shot.mean_pose - shot.truth[sc]) ** 2)))
    assert rms < 0.85 * rms_mean
