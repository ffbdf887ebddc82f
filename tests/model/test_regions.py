"""RegionRetargeter: the face split into regions, one Retargeter per region, blended back."""

from __future__ import annotations

import numpy as np
import pytest

from usdretarget.model import RegionRetargeter, Retargeter
from usdretarget.model.regions import correlation_params, height_regions, motion_regions

M_UP, M_LO, N = 6, 6, 120
NAMES = ["browA", "browB", "jawA", "jawB", "mouthC"]  # 2 upper, 3 lower parameters


def _face(seed=0):
    """Markers 0-5 high (y ≈ 1) moved only by the two upper parameters, markers 6-11 low (y ≈ 0) moved only by
    the three lower ones; parameters smooth in [0, 1], independent; a little marker noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / 30.0
    freq = 0.3 + 0.23 * np.arange(5)
    Y = 0.5 + 0.45 * np.sin(2 * np.pi * freq * t[:, None] + rng.uniform(0, 2 * np.pi, 5))
    base = np.zeros((M_UP + M_LO, 3))
    base[:, 0] = np.linspace(-1, 1, M_UP + M_LO)
    base[:M_UP, 1] = 1.0 + 0.05 * rng.normal(size=M_UP)
    base[M_UP:, 1] = 0.05 * rng.normal(size=M_LO)
    A_up = rng.normal(scale=0.1, size=(2, M_UP * 3))
    A_lo = rng.normal(scale=0.1, size=(3, M_LO * 3))
    move = np.hstack([Y[:, :2] @ A_up, Y[:, 2:] @ A_lo])
    X = base.reshape(1, -1) + move + 0.001 * rng.normal(size=(N, 3 * (M_UP + M_LO)))
    return X, Y


@pytest.fixture(scope="module")
def face():
    return _face()


def _fit(face, **kw):
    X, Y = face
    return RegionRetargeter(**kw).fit(X[::10][:12], Y[::10][:12], X, Y[::2], target_names=NAMES)


@pytest.fixture(scope="module")
def default_fit(face):
    return _fit(face)


# ----------------------------------------------------------------------------------------------- regions
def test_upper_lower_split_by_height_and_parameters_by_correlation(default_fit):
    est = default_fit
    assert len(est.regions_) == 2
    upper, lower = est.regions_
    own_up = set(range(M_UP))
    # the top band holds every high marker (plus round(0.15·12) = 2 overlap markers from below), and vice versa
    assert own_up <= set(upper["markers"].tolist()) and len(upper["markers"]) == M_UP + 2
    assert set(range(M_UP, M_UP + M_LO)) <= set(lower["markers"].tolist())
    assert upper["params"].tolist() == [0, 1] and lower["params"].tolist() == [2, 3, 4]
    assert est.param_scores_.shape == (2, 5)
    np.testing.assert_array_equal(upper["columns"][:3], [3 * upper["markers"][0] + k for k in range(3)])


def test_height_regions_bands_and_overlap():
    P = np.zeros((10, 3))
    P[:, 1] = np.arange(10.0)  # marker 9 highest
    groups, own = height_regions(P, n_regions=2, overlap=0.2)
    assert own.tolist() == [1] * 5 + [0] * 5
    assert groups[0].tolist() == [3, 4, 5, 6, 7, 8, 9] and groups[1].tolist() == [0, 1, 2, 3, 4, 5, 6]
    groups, own = height_regions(P, n_regions=3, overlap=0.0, up_axis=1)
    assert [g.tolist() for g in groups] == [[6, 7, 8, 9], [3, 4, 5], [0, 1, 2]]


def test_motion_regions_find_the_markers_that_move_together(face):
    X, _ = face
    groups, own = motion_regions(X, n_regions=2, overlap=0.0, seed=0)
    parts = sorted(tuple(g.tolist()) for g in groups)
    assert parts == [tuple(range(M_UP)), tuple(range(M_UP, M_UP + M_LO))]


def test_correlation_params_shares_a_parameter_that_moves_both_regions():
    rng = np.random.default_rng(1)
    Y = rng.uniform(size=(30, 3))
    X = np.hstack([np.repeat(Y[:, [0, 2]], 3, axis=1) @ rng.normal(size=(6, 6)),
                   np.repeat(Y[:, [1, 2]], 3, axis=1) @ rng.normal(size=(6, 6))])  # 4 markers
    groups, scores = correlation_params(X, Y, [np.array([0, 1]), np.array([2, 3])], share=0.3)
    assert 0 in groups[0] and 0 not in groups[1] and 1 in groups[1] and 1 not in groups[0]
    assert 2 in groups[0] and 2 in groups[1]
    Yc = Y.copy()
    Yc[:, 1] = 0.5  # constant on the labels: every region
    groups, _ = correlation_params(X, Yc, [np.array([0, 1]), np.array([2, 3])], share=0.99)
    assert 1 in groups[0] and 1 in groups[1]


# ----------------------------------------------------------------------------------------------- prediction
def test_exclusive_parameters_are_the_region_models_predictions(face):
    X, Y = face
    est = _fit(face, markers=[list(range(M_UP)), list(range(M_UP, 12))], params=[["browA", 1], ["jawA", 3, 4]])
    Yp, sd = est.predict(X, return_std=True)
    Xl, Yl = X[::10][:12], Y[::10][:12]
    for mk, pj in ((range(M_UP), [0, 1]), (range(M_UP, 12), [2, 3, 4])):
        cols = np.concatenate([[3 * m, 3 * m + 1, 3 * m + 2] for m in mk])
        ref = Retargeter(random_state=0).fit(Xl[:, cols], Yl[:, pj], X[:, cols], Y[::2][:, pj])
        mu, s = ref.predict(X[:, cols], return_std=True)
        np.testing.assert_allclose(Yp[:, pj], mu, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sd[:, pj], s, rtol=0, atol=1e-12)
    assert np.sqrt(np.mean((Yp - Y) ** 2)) < 0.05


def test_shared_parameters_are_the_precision_weighted_blend(face):
    X, _ = face
    # mode="independent": hidden markers are dropped, so the hidden region's std grows and the blend leans away
    est = _fit(face, markers=[list(range(8)), list(range(4, 12))], params=[[0, 1, 2], [2, 3, 4]], mode="independent")
    obs = np.ones_like(X, dtype=bool)
    obs[40:60, 3 * 6:3 * 8] = False  # hide markers 6, 7 (region a's only low ones): region b should dominate there
    Yp, sd = est.predict(X, obs, return_std=True)
    (a, b) = est.regions_
    mu_a, s_a = a["model"].predict(X[:, a["columns"]], obs[:, a["columns"]], return_std=True)
    mu_b, s_b = b["model"].predict(X[:, b["columns"]], obs[:, b["columns"]], return_std=True)
    wa, wb = 1 / s_a[:, 2] ** 2, 1 / s_b[:, 0] ** 2
    mu = (wa * mu_a[:, 2] + wb * mu_b[:, 0]) / (wa + wb)
    np.testing.assert_allclose(Yp[:, 2], mu, rtol=1e-12, atol=1e-12)
    var = (wa * (s_a[:, 2] ** 2 + (mu_a[:, 2] - mu) ** 2) + wb * (s_b[:, 0] ** 2 + (mu_b[:, 0] - mu) ** 2)) / (wa + wb)
    np.testing.assert_allclose(sd[:, 2], np.sqrt(var), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Yp[:, [0, 1]], mu_a[:, [0, 1]], rtol=0, atol=1e-12)
    # hiding region a's markers cuts its share of the blend at least in half (relative to region b's)
    ratio = wa / wb
    assert np.max(ratio[40:60]) < 0.5 * np.min(ratio[:40])


def test_deterministic_and_nan_means_unobserved(face, default_fit):
    X, _ = face
    again = _fit(face)
    np.testing.assert_array_equal(again.predict(X), default_fit.predict(X))
    Xn = X.copy()
    Xn[10:20, :6] = np.nan
    obs = ~np.isnan(Xn)
    np.testing.assert_array_equal(default_fit.predict(Xn), default_fit.predict(np.where(obs, X, 0.0), obs))
    auto = _fit(face, markers="motion")
    np.testing.assert_array_equal(auto.predict(X), _fit(face, markers="motion").predict(X))


def test_region_without_observed_markers_is_left_out_or_named(face):
    X, _ = face
    shared = _fit(face, markers=[list(range(M_UP)), list(range(12))], params=[[0, 1], [0, 1, 2, 3, 4]])
    obs = np.ones_like(X, dtype=bool)
    obs[:, :3 * M_UP] = False
    Yp = shared.predict(X, obs)
    b = shared.regions_[1]
    np.testing.assert_allclose(Yp, b["model"].predict(X[:, b["columns"]], obs[:, b["columns"]]), atol=1e-12)
    only = _fit(face, markers=[list(range(M_UP)), list(range(M_UP, 12))], params=[[0, 1], [2, 3, 4]])
    with pytest.raises(ValueError, match=r"parameter 0 \('browA'\) belongs only to regions"):
        only.predict(X, obs)


def test_any_family_through_the_factory_settings(face):
    X, Y = face
    est = RegionRetargeter(config="sgplvm", latent_dim=2, max_iter=20, random_state=0)
    est.fit(X[::10][:12], Y[::10][:12], X, Y[::2])
    assert all(r["model"].family_ == "sgplvm" and r["model"].latent_dim == 2 for r in est.regions_)
    assert est.predict(X).shape == Y.shape
    gen = RegionRetargeter(pose_prior_weight=0.25)
    assert gen._model().pose_prior_weight == 0.25
    assert gen.get_params()["pose_prior_weight"] == 0.25
    gen.set_params(overlap=0.3, pose_prior_weight=1.0)
    assert gen.overlap == 0.3 and gen._model().pose_prior_weight == 1.0


# ----------------------------------------------------------------------------------------------- persistence
def test_to_arrays_from_arrays_and_save_load_give_identical_predictions(face, default_fit, tmp_path):
    X, _ = face
    Y1, s1 = default_fit.predict(X, return_std=True)
    again = RegionRetargeter.from_arrays(default_fit.to_arrays())
    Y2, s2 = again.predict(X, return_std=True)
    np.testing.assert_array_equal(Y1, Y2)
    np.testing.assert_array_equal(s1, s2)
    assert again.target_names_ == tuple(NAMES) and again.get_params() == default_fit.get_params()
    path = default_fit.save(tmp_path / "regions")
    assert path.suffix == ".npz"
    np.testing.assert_array_equal(RegionRetargeter.load(path).predict(X), Y1)
    with pytest.raises(ValueError, match="not a saved RegionRetargeter"):
        RegionRetargeter.from_arrays(default_fit.regions_[0]["model"].to_arrays())
    with pytest.raises(ValueError, match="does not exist"):
        RegionRetargeter.load(tmp_path / "missing.npz")


# ----------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, match", [
    ({"markers": "left"}, "markers must be one of"),
    ({"params": "names"}, "params must be one of"),
    ({"n_regions": 0}, "n_regions must be an integer >= 1"),
    ({"overlap": 1.5}, r"overlap must be a number in \[0, 1\]"),
    ({"share": -0.1}, "share must be"),
    ({"up_axis": 3}, r"up_axis must be an integer in \[0, 3\)"),
    ({"n_regions": 20}, "n_regions=20 is more than the 12 marker"),
    ({"markers": [[0, 1], [2, 99]]}, r"markers\[1\]: 99 is not a marker index in \[0, 12\)"),
    ({"markers": [[0, 1], []]}, r"markers\[1\] is empty"),
    ({"markers": [[0], [1]], "params": [[0, 1]]}, "params has 1 group"),
    ({"markers": [[0], [1]], "params": [[0, 1], [2, 3]]}, r"parameter 4 \('mouthC'\) is in no group"),
    ({"markers": [[0], [1]], "params": [["browA"], ["nose", 1]]}, r"params\[1\]: unknown parameter name 'nose'"),
    ({"markers": [[0], [1]], "params": [[0, 1, True], [2, 3, 4]]}, "True is not a parameter index"),
])
def test_bad_settings_are_named(face, kw, match):
    with pytest.raises(ValueError, match=match):
        _fit(face, **kw)


def test_bad_arrays_and_settings_are_named(face, default_fit):
    X, Y = face
    with pytest.raises(TypeError, match="unexpected keyword"):
        RegionRetargeter(latent_dimension=3)
    with pytest.raises(ValueError, match="other model family"):
        RegionRetargeter(latent_dim=3)
    with pytest.raises(ValueError, match="not a multiple of marker_dim=3"):
        RegionRetargeter().fit(X[:12, :35], Y[:12])
    with pytest.raises(ValueError, match="same number of rows"):
        RegionRetargeter().fit(X[:12], Y[:11])
    with pytest.raises(ValueError, match="X_unlabeled must have 36 column"):
        RegionRetargeter().fit(X[:12], Y[:12], X[:, :33])
    with pytest.raises(ValueError, match="target_names must have 5 entries"):
        RegionRetargeter().fit(X[:12], Y[:12], target_names=["a"])
    with pytest.raises(ValueError, match="not fitted yet"):
        RegionRetargeter().predict(X)
    with pytest.raises(ValueError, match="X must have 36 column"):
        default_fit.predict(X[:, :33])
    bad = X.copy()
    bad[3, 4] = np.inf
    with pytest.raises(ValueError, match="frame 3, column 4"):
        default_fit.predict(bad)
