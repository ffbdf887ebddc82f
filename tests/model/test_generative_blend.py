"""The generative family's blend step (usdretarget.model.generative.blend): kernel ridge with closed-form
leave-one-out, per-channel stacking, hidden markers, variances and persistence, on a synthetic nonlinear rig."""

import numpy as np
import pytest

from usdretarget.model.generative import GenerativeRetargeter, marker_pca
from usdretarget.model.generative.blend import (
    _kernel,
    fit_kernel_ridge,
    generative_loo_poses,
    stacking_weights,
    variance_ratio,
)
from usdretarget.model.generative.fit import loo_predictions
from usdretarget.model.retargeter import Retargeter


def _nonlinear(seed=0, n=240, d=5, dx=30):
    """Poses Y (n, d) in [0, 1]², markers X (n, dx) a saturating (tanh) function of the pose plus noise."""
    rng = np.random.default_rng(seed)
    Z = rng.uniform(0.0, 1.0, (n, d))
    A = rng.normal(size=(d, dx))
    X = np.tanh(1.5 * Z @ A) + 0.01 * rng.normal(size=(n, dx))
    return X, Z**2


def test_kernel_ridge_loo_equals_refit_without_each_pair():
    X, Y = _nonlinear(1, n=30)
    pca = marker_pca(X)
    reg, loo, scores, conf = fit_kernel_ridge(X, Y, pca)
    assert scores.shape == (4, 11) and np.all(np.isfinite(scores))
    U = reg.coords(X)
    for i in (0, 7, 29):
        keep = np.delete(np.arange(30), i)
        K = _kernel(U[keep], U[keep], reg.length)
        A = np.linalg.solve(K + reg.penalty * np.eye(29), Y[keep])
        k = _kernel(U[i:i + 1], U[keep], reg.length)
        np.testing.assert_allclose(k @ A, loo[i:i + 1], atol=1e-8)
        # the left-out confidence: 1 − the GP posterior variance at pair i given the others
        s2 = 2.0 - (k @ np.linalg.solve(K + reg.penalty * np.eye(29), k.T))[0, 0]
        assert np.isclose(conf[i], np.clip(1.0 - s2, 0.0, 1.0), atol=1e-8)
    # the chosen setting is the grid's best score
    assert np.isclose(scores.min(), np.mean((loo - Y) ** 2))


def test_confidence_is_one_at_labels_and_zero_far_away():
    X, Y = _nonlinear(7, n=40)
    reg = fit_kernel_ridge(X, Y, marker_pca(X), penalties=(1e-6,))[0]
    assert np.all(reg.confidence(X) > 0.99)
    far = X + 50.0 * np.sqrt(np.mean(marker_pca(X).variances))
    assert np.all(reg.confidence(far) < 1e-6)


def test_stacking_weights_closed_form_and_shrinkage():
    rng = np.random.default_rng(2)
    Y = rng.normal(size=(20, 3))
    g = Y + rng.normal(scale=0.5, size=Y.shape)
    r = Y + rng.normal(scale=0.5, size=Y.shape)
    r[:, 0] = Y[:, 0]  # channel 0: the regressor is exact -> α = 1 before shrinkage
    g[:, 1] = Y[:, 1]  # channel 1: the generative pose is exact -> α = 0
    a = stacking_weights(Y, g, r, prior_pairs=0.0)
    assert np.isclose(a[0], 1.0) and np.isclose(a[1], 0.0) and 0.0 < a[2] < 1.0
    # channel 2: the minimiser of the squared error over α in [0, 1]
    grid = np.linspace(0, 1, 2001)
    err = [np.sum((Y[:, 2] - (1 - t) * g[:, 2] - t * r[:, 2]) ** 2) for t in grid]
    assert abs(grid[int(np.argmin(err))] - a[2]) < 1e-3
    np.testing.assert_allclose(stacking_weights(Y, g, r, prior_pairs=20.0), a * 0.5)
    # the variance ratio is 1 where the blend equals the generative pose, < 1 where it is better
    ratio = variance_ratio(Y, g, (1 - a) * g + a * r, prior_pairs=0.0)
    assert ratio[0] < 1e-1 and np.isclose(ratio[1], 1.0) and ratio[2] < 1.0


def test_generative_loo_poses_are_the_averaged_maps_left_out_solves():
    X, Y = _nonlinear(3)
    gen = GenerativeRetargeter(blend=False).fit(X[:15], Y[:15], X, Y[15:])
    Yn = gen.standardizer_.transform(Y[:15])
    Z = generative_loo_poses(gen, X[:15], Yn)
    lm = gen.map_.maps[0]
    Z0 = loo_predictions(X[:15], Yn, gen.pca_, gen.prior_, gen.lower_, gen.upper_, np.array([lm.noise]),
                         np.array([lm.tau]), features=np.diag(gen.relevance_))[:, 0, 0]
    assert Z.shape == Yn.shape and len(gen.map_.maps) > 1
    assert not np.allclose(Z, Z0)  # a mixture over the maps, not only the best
    assert np.all(Z >= gen.lower_ - 1e-9) and np.all(Z <= gen.upper_ + 1e-9)
    # left-out errors are worse than the in-sample fit: they are genuinely left out
    assert np.mean((Z - Yn) ** 2) > np.mean((gen.standardizer_.transform(gen.predict(X[:15])) - Yn) ** 2)


def test_blend_is_on_by_default_and_helps_on_a_nonlinear_rig():
    X, Y = _nonlinear(0)
    gen = GenerativeRetargeter(blend=False).fit(X[:20], Y[:20], X, Y[20:])
    assert gen.blend_ is None
    assert GenerativeRetargeter().blend is True and Retargeter().blend is True
    bl = GenerativeRetargeter().fit(X[:20], Y[:20], X, Y[20:])
    step = bl.blend_
    assert step.alpha.shape == (5,) and np.all((step.alpha >= 0) & (step.alpha <= 20 / 40 + 1e-12))
    np.testing.assert_allclose(bl.standardizer_.mean, gen.standardizer_.mean)
    P, P0 = bl.predict(X[100:]), gen.predict(X[100:])
    rms, rms0 = np.sqrt(np.mean((P - Y[100:]) ** 2)), np.sqrt(np.mean((P0 - Y[100:]) ** 2))
    assert rms < rms0
    # inside the seen range
    Zn = bl.standardizer_.transform(P)
    assert np.all(Zn >= bl.lower_ - 1e-9) and np.all(Zn <= bl.upper_ + 1e-9)


def test_hidden_markers_off_keeps_generative_pose_fill_blends():
    X, Y = _nonlinear(4)
    Xh = X[100:160].copy()
    hid = np.zeros(60, bool)
    hid[10:25] = hid[40:50] = True  # bursts with a hidden marker
    Xh[hid, :3] = np.nan
    kw = dict(X_unlabeled=X, Y_unlabeled=Y[20:])
    gen = GenerativeRetargeter(blend=False).fit(X[:20], Y[:20], **kw)
    off = GenerativeRetargeter(blend=True, blend_hidden="off").fit(X[:20], Y[:20], **kw)
    fill = GenerativeRetargeter(blend=True).fit(X[:20], Y[:20], **kw)
    assert fill.blend_hidden == "fill" and fill.blend_.hidden == "fill"
    P0, Poff, Pfill = gen.predict(Xh), off.predict(Xh), fill.predict(Xh)
    np.testing.assert_allclose(Poff[hid], P0[hid], atol=1e-12)
    assert not np.allclose(Poff[~hid], P0[~hid])
    np.testing.assert_allclose(Pfill[~hid], Poff[~hid], atol=1e-12)
    assert not np.allclose(Pfill[hid], P0[hid])
    with pytest.raises(ValueError, match="blend_hidden"):
        GenerativeRetargeter(blend=True, blend_hidden="zero").fit(X[:20], Y[:20], **kw)


def test_retargeter_blend_variance_scaled_on_blended_frames_only():
    X, Y = _nonlinear(5)
    kw = dict(X_unlabeled=X, Y_unlabeled=Y[20:])
    r0 = Retargeter(blend=False).fit(X[:20], Y[:20], **kw)
    rb = Retargeter(blend=True, blend_hidden="off").fit(X[:20], Y[:20], **kw)
    rf = Retargeter(blend=True).fit(X[:20], Y[:20], **kw)
    Xh = X[100:140].copy()
    hid = np.zeros(40, bool)
    hid[5:15] = True
    Xh[hid, :3] = np.nan
    _, s0 = r0.predict(Xh, return_std=True)
    Pb, sb = rb.predict(Xh, return_std=True)
    ratio = rb.model_.blend_.var_ratio
    np.testing.assert_allclose(sb[hid], s0[hid], rtol=1e-10)  # hidden marker, "off": the generative std
    # blended frames: the generative model's calibrated variance at the blended pose, scaled by the ratio
    from usdretarget.model.generative.target_map import map_target
    mb = rb.map_source(Xh)
    _, s_at = map_target(rb.model_, mb.Z, mb.weights, return_std=True)
    np.testing.assert_allclose(sb[~hid], s_at[~hid] * np.sqrt(ratio), rtol=1e-10)
    assert np.all(ratio > 0) and not np.allclose(ratio, 1.0)
    _, sf = rf.predict(Xh, return_std=True)  # "fill": every frame blended, every frame scaled
    mf = rf.map_source(Xh)
    _, sf_at = map_target(rf.model_, mf.Z, mf.weights, return_std=True)
    np.testing.assert_allclose(sf, sf_at * np.sqrt(rf.model_.blend_.var_ratio), rtol=1e-10)
    np.testing.assert_allclose(rb.predict(Xh), Pb)
    ms = rb.map_source(Xh)
    _, var = rb.map_target(ms, return_var=True)
    assert var.shape == (40,) and np.all(var > 0)


def test_blend_persistence_roundtrip_and_older_dicts(tmp_path):
    X, Y = _nonlinear(6)
    rb = Retargeter(blend=True).fit(X[:20], Y[:20], X_unlabeled=X, Y_unlabeled=Y[20:])
    Xh = X[100:130].copy()
    Xh[3:9, :6] = np.nan
    P, S = rb.predict(Xh, return_std=True)
    r2 = Retargeter.load(rb.save(tmp_path / "m.npz"))
    P2, S2 = r2.predict(Xh, return_std=True)
    np.testing.assert_array_equal(P2, P)
    np.testing.assert_array_equal(S2, S)
    # a dictionary written before the blend existed loads as an unblended model
    gen = GenerativeRetargeter(blend=False).fit(X[:20], Y[:20], X, Y[20:])
    d = {k: v for k, v in gen.to_arrays().items() if "blend" not in k}
    old = GenerativeRetargeter.from_arrays(d)
    assert old.blend is False and old.blend_ is None
    np.testing.assert_array_equal(old.predict(Xh), gen.predict(Xh))


def test_blend_is_skipped_with_fewer_than_three_labels():
    """Two labelled pairs leave nothing to score the stacking on: the default fits the generative poses alone."""
    X, Y = _nonlinear(5)
    r = GenerativeRetargeter(noise=1e-4, tau=1.0).fit(X[:2], Y[:2], X_unlabeled=X, Y_unlabeled=Y[20:])
    assert r.blend and r.blend_ is None
    ref = GenerativeRetargeter(noise=1e-4, tau=1.0, blend=False).fit(X[:2], Y[:2], X_unlabeled=X, Y_unlabeled=Y[20:])
    np.testing.assert_allclose(r.predict(X[100:120]), ref.predict(X[100:120]), rtol=0, atol=1e-12)
