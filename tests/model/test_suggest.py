"""``usdretarget.suggest_frames``: distinct ranked indices, deterministic, labels counted as chosen, clear errors,
and a design that beats random labels for a linear map on synthetic data."""

from __future__ import annotations

import numpy as np
import pytest

import usdretarget
from usdretarget.model import suggest_frames as model_suggest_frames
from usdretarget.model.suggest import suggest_frames


def _frames(n=300, dx=30, seed=0):
    """Frames driven by 3 latent factors of very different use (one rare), plus a little noise."""
    rng = np.random.default_rng(seed)
    Z = rng.normal(size=(n, 3)) * [1.0, 0.5, 0.2]
    Z[rng.random(n) < 0.9, 2] = 0.0  # the third factor is used in 10% of the frames
    A = rng.normal(size=(3, dx))
    return Z @ A + 0.01 * rng.normal(size=(n, dx)), Z


def test_exported_and_basic_contract():
    assert usdretarget.suggest_frames is suggest_frames is model_suggest_frames
    X, _ = _frames()
    idx = suggest_frames(X, 10)
    assert idx.dtype.kind == "i" and idx.shape == (10,) and len(set(idx.tolist())) == 10
    assert idx.min() >= 0 and idx.max() < X.shape[0]
    np.testing.assert_array_equal(idx, suggest_frames(X, 10, random_state=0))
    # nested: the first k of a longer ranking are the ranking of k
    np.testing.assert_array_equal(suggest_frames(X, 4), idx[:4])
    idx2, scores = suggest_frames(X, 10, return_scores=True)
    np.testing.assert_array_equal(idx2, idx)
    assert np.all(np.diff(scores) <= 1e-12) and scores[-1] > 0  # greedy gains never grow


def test_all_of_the_pool_and_ties_follow_random_state():
    X = np.repeat(np.eye(4), 3, axis=0) * 5.0  # 4 distinct frames, each 3 times: exact ties
    idx = suggest_frames(X, 12)
    assert sorted(idx.tolist()) == list(range(12))
    firsts = {tuple(suggest_frames(X, 4, random_state=s).tolist()) for s in range(8)}
    assert len(firsts) > 1  # ties broken by the seed
    for s in range(3):  # whatever the seed, the first four are four different frames (diversity)
        assert len({int(i) // 3 for i in suggest_frames(X, 4, random_state=s)}) == 4


def test_labelled_frames_count_as_chosen():
    X, Z = _frames()
    rare = np.flatnonzero(Z[:, 2] != 0)
    first = suggest_frames(X, 1)[0]
    # with many labels already on the rare factor's frames, the first suggestion moves elsewhere
    again = suggest_frames(X, 1, X_labeled=X[[first]])[0]
    assert again != first
    # labelling the rare frames makes them much less useful: their ranks fall
    without = suggest_frames(X, 20)
    with_labels = suggest_frames(X, 20, X_labeled=X[rare[:10]])
    assert np.isin(without, rare).sum() > np.isin(with_labels, rare).sum()


def test_hidden_markers_and_unlabelled_frames():
    X, _ = _frames()
    Xn = X.copy()
    Xn[5:40, :6] = np.nan
    idx = suggest_frames(Xn, 8, X_unlabeled=X[:50], Y_unlabeled=np.zeros((20, 4)))
    assert len(set(idx.tolist())) == 8


@pytest.mark.parametrize("seed", [0, 3])
def test_suggested_labels_beat_random_for_a_linear_map(seed):
    """Ridge from markers to poses (a linear map of 5 factors) fitted on 8 labels: the design's error over all
    frames is well below the mean of 30 random draws."""
    rng = np.random.default_rng(seed)
    n = 400
    Z = rng.normal(size=(n, 5)) * [1.0, 0.7, 0.5, 0.4, 0.3]
    X = Z @ rng.normal(size=(5, 30)) + 0.01 * rng.normal(size=(n, 30))
    Y = Z @ rng.normal(size=(5, 4)) + 0.05 * rng.normal(size=(n, 4))

    def err(li):
        A = np.c_[X[li], np.ones(len(li))]
        B = np.linalg.solve(A.T @ A + 1e-2 * np.eye(A.shape[1]), A.T @ Y[li])
        return np.sqrt(np.mean((np.c_[X, np.ones(n)] @ B - Y) ** 2))

    designed = err(suggest_frames(X, 8))
    random = np.mean([err(rng.choice(n, 8, replace=False)) for _ in range(30)])
    assert designed < 0.75 * random


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(X_pool=np.zeros((5, 3)), n=0), "n must be >= 1"),
        (dict(X_pool=np.ones((5, 3)), n=2.5), "n must be an integer"),
        (dict(X_pool=np.random.default_rng(0).normal(size=(5, 3)), n=6), "larger than the pool"),
        (dict(X_pool=np.zeros(5), n=1), "X_pool must be 2-D"),
        (dict(X_pool=np.full((4, 3), np.inf), n=1), "inf"),
        (dict(X_pool=np.r_[np.ones((3, 3)), np.full((1, 3), np.nan)], n=1), "frame 3 has no observed"),
        (dict(X_pool=np.ones((4, 3)), n=1, X_labeled=np.ones((2, 4))), "X_labeled must have 3 column"),
        (dict(X_pool=np.ones((4, 3)), n=1, X_labeled=np.ones((2, 3)), Y_labeled=np.ones((3, 2))),
         "one row per frame of X_labeled"),
        (dict(X_pool=np.ones((4, 3)), n=1, Y_labeled=np.ones((3, 2))), "Y_labeled given without X_labeled"),
        (dict(X_pool=np.ones((4, 3)), n=1, X_labeled=np.ones((2, 3)), Y_labeled=np.ones((2, 2)),
              Y_unlabeled=np.ones((3, 5))), "Y_unlabeled must have 2 column"),
        (dict(X_pool=np.ones((4, 3)), n=1), "do not move"),
        (dict(X_pool=np.eye(4), n=1, random_state="x"), "random_state"),
    ],
)
def test_bad_input_names_the_argument(kwargs, message):
    with pytest.raises(ValueError, match=message):
        suggest_frames(**kwargs)
