"""The accuracy benchmark's issue-11/14 parts: paper-normalised baselines and their *_std rows, generated rigs,
the per-marker dropout pattern, coverage, the targets, and running without matplotlib."""

import builtins
import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import accuracy  # noqa: E402
import facedata_protocol as fp  # noqa: E402


def test_marker_dropouts_hide_each_marker_independently_in_bursts():
    rng = np.random.default_rng(0)
    T, M = 2000, 12
    X = rng.normal(size=(T, 3 * M))
    observed, frames, hidden = fp.marker_dropouts(X, seed=3)
    assert observed.shape == X.shape and hidden.shape == (T, M)
    np.testing.assert_array_equal(observed, np.repeat(~hidden, 3, axis=1))
    share = hidden.mean(axis=0)
    assert np.all(share >= 0.15) and np.all(share < 0.15 + 30 / T + 1e-9)
    np.testing.assert_array_equal(frames, hidden.any(axis=1))
    for m in range(M):  # runs of hidden frames: at least 5 long (bursts of 5-30, possibly merged)
        h = np.r_[False, hidden[:, m], False].astype(int)
        starts, ends = np.flatnonzero(np.diff(h) == 1), np.flatnonzero(np.diff(h) == -1)
        assert np.all(ends - starts >= 5) and starts.size >= 3
    # independent: markers are not hidden together
    assert not np.all(hidden == hidden[:, :1])
    o2 = fp.marker_dropouts(X, seed=3)[0]
    np.testing.assert_array_equal(observed, o2)
    with pytest.raises(ValueError, match="pattern"):
        fp.occlusion_pattern(X, "everything")


def test_coverage_counts_values_inside_the_interval():
    Y = np.zeros((4, 2))
    P = np.array([[0.5, 0.0], [1.5, 0.0], [2.5, 3.0], [0.0, 0.0]])
    S = np.ones((4, 2))
    assert fp.coverage(P, S, Y, 1) == pytest.approx(5 / 8)
    assert fp.coverage(P, S, Y, 2) == pytest.approx(6 / 8)
    S[:, 1] = 0.0  # no interval on a constant channel
    assert fp.coverage(P, S, Y, 1) == pytest.approx(2 / 4)
    rng = np.random.default_rng(0)
    Yt = rng.normal(size=(20000, 3))
    assert fp.coverage(np.zeros_like(Yt), np.ones_like(Yt), Yt, 1) == pytest.approx(0.683, abs=0.01)
    assert fp.coverage(np.zeros_like(Yt), np.ones_like(Yt), Yt, 2) == pytest.approx(0.954, abs=0.01)


def test_std_rows_are_the_standardised_baselines_and_fit_sees_unlabelled_frames_for_statistics():
    rng = np.random.default_rng(1)
    X, Y = rng.normal(size=(60, 6)), rng.normal(size=(60, 2))
    m = accuracy.Method("ridge_std", {}, 0).fit(X[:10], Y[:10], X[10:], Y[10:])
    assert m.model.normalization == "standardize"
    p = accuracy.Method("ridge", {}, 0).fit(X[:10], Y[:10], X[10:], Y[10:])
    assert p.model.normalization == "paper"
    np.testing.assert_allclose(p.model.x_scaler_.mean, X.mean(axis=0))
    assert not p.gives_std and p.predict(X).shape == (60, 2)
    with pytest.raises(ValueError, match="no std"):
        p.predict(X, return_std=True)
    assert set(accuracy.STD_BASELINES) == {"ridge_std", "gpr_std", "svr_std", "sgplvm_std"}


def _summary_with(best_base=0.10, semi=0.07, p_small=True):
    """A hand-made raw result: 4 draws; the paired test sees the semi-supervised method always lower."""
    d = np.array([0.0, 0.001, -0.001, 0.0005])
    base = list(best_base + d)
    s = list(semi + d * 0.5) if p_small else list(semi + np.array([0.05, -0.04, 0.06, -0.05]))
    res = {"labels": {"T": {"ridge": {"10": {"rms": base, "rms_noeye": base}},
                            "ridge_std": {"10": {"rms": [x * 0.5 for x in base], "rms_noeye": base}},
                            "retargeter": {"10": {"rms": s, "rms_noeye": s, "cov1": [0.70] * 4, "cov2": [0.80] * 4,
                                                  "cov1_noeye": [0.7] * 4, "cov2_noeye": [0.9] * 4}}}},
           "occlusion": {"T": {"retargeter": {"20": {"region": {"complete": [1.0], "occluded": [1.05],
                                                              "complete_noeye": [1.0], "occluded_noeye": [1.0]},
                                                   "dropout": {"complete": [1.0], "occluded": [1.2],
                                                               "complete_noeye": [1.0], "occluded_noeye": [1.0]}}}}},
           "nonlinear": {}, "unlabeled": {}}
    return accuracy.summarise(res)[0]


def test_best_baseline_is_paper_normalised_and_targets_are_judged():
    summ = _summary_with()
    vb = summ["labels"]["T"]["rms"]["10"]["retargeter"]["vs_best_baseline"]
    assert vb["baseline"] == "ridge"  # ridge_std is shown but never the reference
    t = {(x["target"], x["method"]): x for x in summ["targets"]}
    assert t[("ARKit RMS l=10 <= 0.80 of best baseline, p < 0.05", "retargeter")]["met"] is True
    assert t[("occlusion (region) l=20: occluded / complete <= 1.08", "retargeter")]["met"] is True
    assert t[("occlusion (dropout) l=20: occluded / complete <= 1.08", "retargeter")]["met"] is False
    assert t[("coverage ±1σ l=10 within 5 points of 68%", "retargeter")]["met"] is True
    assert t[("coverage ±2σ l=10 within 5 points of 95%", "retargeter")]["met"] is False
    weak = _summary_with(p_small=False)
    t = {(x["target"], x["method"]): x for x in weak["targets"]}
    assert t[("ARKit RMS l=10 <= 0.80 of best baseline, p < 0.05", "retargeter")]["met"] is False  # not significant
    md = accuracy.markdown_tables(summ)
    assert "**targets" in md and "MISSED" in md and "| met |" in md and "dropout" in md and "±2σ" in md


def test_runs_without_matplotlib(tmp_path, monkeypatch, capsys):
    raw = tmp_path / "raw.json"
    raw.write_text(json.dumps({"labels": {"T": {"ridge": {"10": {"rms": [0.1, 0.2], "rms_noeye": [0.1, 0.2]}}}}}))
    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("No module named 'matplotlib'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "matplotlib", raising=False)
    monkeypatch.delitem(sys.modules, "matplotlib.pyplot", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    out = tmp_path / "merged.json"
    assert accuracy.main(["--merge", str(raw), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "matplotlib is not installed: PNGs skipped" in text and "PNG:" not in text
    assert "labels · T · RMS (weights), all channels" in text
    assert out.is_file() and out.with_suffix(".md").is_file()
    assert not list(tmp_path.glob("*.png"))


def test_quick_preset_and_explicit_values():
    full = accuracy.parse_args([])
    assert full.draws == 20 and full.labels == [5, 10, 20, 40] and full.rigs == 5
    assert full.nonlinear_labels == [10, 20, 40] and full.occlusion_labels == [20]
    assert full.takes == "S07-001,S88-001" and set(full.experiments) == set(accuracy.EXPERIMENTS)
    q = accuracy.parse_args(["--quick"])
    assert q.draws == 3 and q.labels == [10, 20, 40]
    q = accuracy.parse_args(["--quick", "--draws", "5", "--labels=20"])
    assert q.draws == 5 and q.labels == [20]
    with pytest.raises(SystemExit):
        accuracy.parse_args(["--rigs", "0"])


def test_tiny_real_data_run_with_rigs_patterns_and_coverage(facedata, tmp_path, monkeypatch):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(facedata))
    monkeypatch.setattr(fp, "CACHE_DIR", tmp_path / "cache")
    out = tmp_path / "acc.json"
    rc = accuracy.main(["--takes", "facial", "--draws", "2", "--labels", "5", "--methods",
                        "ridge,ridge_std,retargeter", "--max-frames", "120", "--n-unlabeled", "30", "--rigs", "2",
                        "--nonlinear-labels", "5",
                        "--experiments", "labels,occlusion,nonlinear,coverage", "--occlusion-labels", "5",
                        "--out", str(out), "--no-plots"])
    assert rc == 0
    d = json.loads(out.read_text())
    assert len(d["nonlinear"]["facial"]["ridge"]["5"]["rel"]) == 4  # 2 rigs x 2 draws
    assert d["nonlinear"]["facial"]["ridge"]["5"]["rel_noeye"][0] < d["nonlinear"]["facial"]["ridge"]["5"]["rel"][0] * 3
    cov = d["summary"]["coverage"]["facial"]["retargeter"]["5"]
    assert 0.0 < cov["cov1"]["mean"] < cov["cov2"]["mean"] <= 1.0
    assert "ridge" not in d["summary"].get("coverage", {}).get("facial", {})
    occ = d["summary"]["occlusion"]["facial"]
    assert set(occ) == set(fp.OCCLUSION_PATTERNS)
    assert occ["dropout"]["ridge"]["5"]["occluded"]["mean"] > 0
    assert d["protocol"]["rigs"] == 2
    assert any(t["target"].startswith("coverage") for t in d["summary"]["targets"])
