"""The posing benchmark: its given sets, baselines and scoring on synthetic data; a tiny real-data run (skipped
without facedata); a clean skip without the data."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import facedata_protocol as fp  # noqa: E402
import posing  # noqa: E402


def test_given_sets_largest_and_random_among_active():
    Y = np.array([[0.9, 0.0, 0.3, 0.6, 0.01], [0.0, 0.2, 0.0, 0.0, 0.7]])
    largest = posing.given_sets(Y, 2, "largest")
    np.testing.assert_array_equal(largest, [[1, 0, 0, 1, 0], [0, 1, 0, 0, 1]])
    rnd = posing.given_sets(Y, 2, "random", seed=1)
    assert rnd.sum(1).tolist() == [2, 2]
    assert not rnd[0, [1, 4]].any()  # only active weights (> 0.05) while there are enough
    np.testing.assert_array_equal(rnd[1], [0, 1, 0, 0, 1])
    np.testing.assert_array_equal(posing.given_sets(Y, 2, "random", seed=1), rnd)  # seeded
    assert posing.given_sets(Y, 3, "random").sum(1).tolist() == [3, 3]  # too few active: any weight


def test_ridge_cv_recovers_a_linear_map_and_scores_free_entries_only():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(200, 3))
    W = rng.normal(size=(3, 4))
    B = A @ W + 2.0
    pred = posing.ridge_cv(A, B)(A[:5])
    np.testing.assert_allclose(pred, B[:5], atol=1e-2)
    Y = np.zeros((2, 3))
    P = np.array([[5.0, 1.0, 0.0], [5.0, 0.0, 1.0]])
    known = np.array([[True, False, False], [True, False, False]])
    assert posing.score(Y, P, known) == pytest.approx(np.sqrt(0.5))


def test_kernel_regression_weights_near_poses():
    Yt = np.array([[0.0, 0.0], [1.0, 1.0], [1.0, 0.9]])
    out = posing.kernel_regression(Yt, np.array([1.0, np.nan]), np.array([True, False]), h=0.1)
    assert out[0] == 1.0 and out[1] == pytest.approx(0.95, abs=1e-6)


def test_skips_cleanly_without_facedata(tmp_path, capsys):
    assert posing.main(["--facedata", str(tmp_path / "none"), "--out", str(tmp_path / "p.json")]) == 0
    assert "skipped" in capsys.readouterr().out
    assert not (tmp_path / "p.json").exists()


@pytest.mark.skipif(fp.facedata_root() is None, reason="no facedata")
def test_tiny_real_run(tmp_path, capsys):
    out = tmp_path / "posing.json"
    assert posing.main(["--max-frames", "8", "--takes", "S07-001", "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    rows = res["takes"]["S07-001"]["rows"]
    assert [(r["k"], r["given"]) for r in rows] == [(3, "largest"), (3, "random"), (6, "largest"), (6, "random")]
    for r in rows:
        assert all(np.isfinite(r[m]) and r[m] > 0
                   for m in ("mean", "ridge", "ridge_cap", "ours", "ours_cap", "shrunk", "shrunk_set", "kernel"))
        assert 0 <= r["shrink_lambda"] <= 1
    text = capsys.readouterr().out
    assert "cap/ridge_cap" in text and "capture_vs_ridge" in text


def test_gaussian_conditional_and_loo_shrinkage():
    """A channel that is a linear function of the given one is recovered (λ near 1); channels independent of
    the given ones get λ near 0 (the mean pose)."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=300)
    Y = np.column_stack([a, 2 * a + 0.01 * rng.normal(size=300), rng.normal(size=300)])
    known = np.array([True, False, False])
    out = posing.gaussian_conditional(Y, np.array([1.0, 0.0, 0.0]), known, shrinkage=0.0)
    assert out[0] == 1.0 and out[1] == pytest.approx(2.0 + Y[:, 1].mean() - 2 * Y[:, 0].mean(), abs=0.05)
    assert posing.loo_shrinkage_for_set(Y[:, :2], known[:2]) == pytest.approx(1.0, abs=0.02)
    noise = np.random.default_rng(1).normal(size=(300, 4))
    assert posing.loo_shrinkage_for_set(noise, np.array([True, True, False, False])) < 0.1
