"""The accuracy benchmark's protocol: helpers on synthetic data, and a tiny real-data run (skipped without facedata)."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import accuracy  # noqa: E402
import facedata_protocol as fp  # noqa: E402


def test_arkit_to_ict_names():
    ict = ("jawLeft", "mouthRight", "eyeBlink_L", "browInnerUp_L", "browInnerUp_R", "cheekPuff_L", "cheekPuff_R")
    assert fp.arkit_to_ict("eyeBlinkLeft", ict) == ("eyeBlink_L",)
    assert fp.arkit_to_ict("mouthSmileRight", ict) == ("mouthSmile_R",)
    assert fp.arkit_to_ict("jawLeft", ict) == ("jawLeft",)
    assert fp.arkit_to_ict("mouthRight", ict) == ("mouthRight",)
    assert fp.arkit_to_ict("browInnerUp", ict) == ("browInnerUp_L", "browInnerUp_R")
    assert fp.arkit_to_ict("tongueOut", ict) == ()
    A = fp.ict_weight_matrix(("browInnerUp", "jawLeft", "tongueOut"), ("browInnerUp_L", "browInnerUp_R", "jawLeft"))
    np.testing.assert_array_equal(A, [[1, 1, 0], [0, 0, 1], [0, 0, 0]])


def test_occlusion_hides_the_most_moving_quarter_in_bursts():
    rng = np.random.default_rng(0)
    T, M = 1000, 20
    amp = np.linspace(0.1, 2.0, M)
    X = (rng.normal(size=(T, M, 3)) * amp[None, :, None]).reshape(T, -1)
    observed, frames, hidden = fp.occlusion(X, seed=1)
    np.testing.assert_array_equal(hidden, np.arange(15, 20))
    assert 0.30 <= frames.mean() < 0.40
    obs3 = observed.reshape(T, M, 3)
    assert not obs3[frames][:, hidden].any() and obs3[~frames].all() and obs3[:, :15].all()
    edges = np.flatnonzero(np.diff(frames.astype(int)) == 1)
    assert edges.size >= 3  # bursts, not one block


def test_last_observed_fill():
    X = np.arange(12, dtype=float).reshape(6, 2)
    obs = np.ones_like(X, dtype=bool)
    obs[0:2, 0] = False
    obs[3:5, 1] = False
    F = fp.last_observed_fill(X, obs)
    np.testing.assert_array_equal(F[:, 0], [4, 4, 4, 6, 8, 10])
    np.testing.assert_array_equal(F[:, 1], [1, 3, 5, 5, 5, 11])


def test_scores_and_channels():
    names = ("eyeBlinkLeft", "jawOpen", "tongueOut", "gazeYawL", "smile")
    np.testing.assert_array_equal(fp.scored_channels(names, True), [False, True, False, False, True])
    Y = np.zeros((4, 2))
    P = np.array([[1.0, 0.0]] * 4)
    assert fp.rms(P, Y) == pytest.approx(np.sqrt(0.5))
    assert fp.relative_rms(P, Y, np.array([2.0, 1.0])) == pytest.approx(np.sqrt(0.125))


def test_nonlinear_rig_is_nonlinear_and_mixed_unit():
    from usdretarget.io.llf import ARKIT_NAMES

    rng = np.random.default_rng(2)
    W = rng.uniform(0, 1, size=(200, 52))
    P, names, units = fp.nonlinear_rig(W, ARKIT_NAMES)
    assert P.shape[0] == 200 and len(names) == P.shape[1] == len(units)
    assert {"deg", "cm", "slider", "weight"} <= set(units)
    jaw = W[:, ARKIT_NAMES.index("jawOpen")]
    np.testing.assert_allclose(P[:, names.index("jawRotX")], 28 * np.sin(np.pi / 2 * jaw))
    # not an affine function of the curves
    A = np.column_stack([W, np.ones(200)])
    resid = P - A @ np.linalg.lstsq(A, P, rcond=None)[0]
    assert np.abs(resid).max() > 1e-3


def test_method_specs_and_paired_stats():
    assert accuracy.split_methods("ridge,generative(prior_weight=0.3, range_margin=None),mean") == [
        "ridge", "generative(prior_weight=0.3, range_margin=None)", "mean"]
    label, name, kw = accuracy.parse_method("generative(prior_weight=0.3, range_margin=None)")
    assert name == "generative" and kw == {"prior_weight": 0.3, "range_margin": None}
    with pytest.raises(ValueError):
        accuracy.parse_method("not a method!")
    st = accuracy.paired([1.0, 2.0, 3.0], [2.0, 3.0, 3.5])
    assert st["wins"] == 3 and st["ratio"] == pytest.approx(6 / 8.5) and st["p"] < 0.05


def test_tiny_real_data_run(facedata, tmp_path, monkeypatch):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(facedata))
    monkeypatch.setattr(fp, "CACHE_DIR", tmp_path / "cache")
    out = tmp_path / "acc.json"
    rc = accuracy.main(["--takes", "facial", "--draws", "1", "--labels", "5", "--methods", "mean,ridge,generative",
                        "--max-frames", "150", "--n-unlabeled", "30", "--experiments", "labels,occlusion,nonlinear",
                        "--occlusion-labels", "5", "--nonlinear-labels", "5", "--out", str(out), "--no-plots"])
    assert rc == 0
    d = json.loads(out.read_text())
    cell = d["labels"]["facial"]["generative"]["5"]
    assert len(cell["rms"]) == 1 and 0.0 < cell["rms"][0] < 0.5
    mean_rms = d["labels"]["facial"]["mean"]["5"]["rms"][0]
    assert 0.05 < mean_rms < 0.3  # weights units: the mean pose is off by about 0.15 on real takes
    for pattern in fp.OCCLUSION_PATTERNS:
        occ = d["occlusion"]["facial"]["ridge"]["5"][pattern]
        assert occ["complete"][0] > 0 and occ["occluded"][0] > 0
    assert "nonlinear" in d and d["nonlinear"]["facial"]["generative"]["5"]["rel"][0] > 0
    take = fp.load_take(facedata, "facial")
    assert take.markers.shape[1] == 3 * 108 and take.curves.shape[1] == 52
    assert np.isfinite(take.markers).all()
