"""The seeded nonlinear rig generator (benchmarks/rig_generator.py)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

import rig_generator as rg  # noqa: E402

NAMES = rg.ARKIT_NAMES


def _curves(T=400, seed=0):
    rng = np.random.default_rng(seed)
    C = rng.uniform(0, 1, (T, len(NAMES))) * (rng.random((T, len(NAMES))) < 0.4)
    return C


def test_same_seed_same_rig_other_seed_other_rig():
    C = _curves()
    a, b, c = rg.make_rig(3)(C), rg.make_rig(3)(C), rg.make_rig(4)(C)
    np.testing.assert_array_equal(a.Y, b.Y)
    assert a.names == b.names and a.units == b.units
    assert a.names != c.names or not np.allclose(a.Y, c.Y)
    # the same callable on two takes is the same function of the curves (row-wise)
    rig = rg.make_rig(3)
    np.testing.assert_allclose(rig(C[:50]).Y, rig(C).Y[:50])


def test_column_order_of_the_input_does_not_matter():
    C = _curves()
    perm = np.random.default_rng(1).permutation(len(NAMES))
    rig = rg.make_rig(5)
    np.testing.assert_allclose(rig(C[:, perm], [NAMES[i] for i in perm]).Y, rig(C).Y)


@pytest.mark.parametrize("seed", range(6))
def test_warps_are_monotone_maps_of_the_unit_interval(seed):
    rng = np.random.default_rng(seed)
    x = np.linspace(0, 1, 2001)
    shapes = set()
    for _ in range(40):
        w = rg.random_warp(rng)
        shapes.add(w.shape)
        g = w(x)
        assert np.all(np.diff(g) >= -1e-12), w
        assert g[0] == pytest.approx(0, abs=1e-12) and g[-1] == pytest.approx(1, abs=1e-12)
        assert np.max(np.abs(g - x)) > 1e-3  # actually nonlinear
        s = w(np.linspace(-1, 1, 2001), signed=True)
        assert np.all(np.diff(s) >= -1e-12)
        np.testing.assert_allclose(s, -s[::-1], atol=1e-12)
    assert shapes == set(rg.SHAPES)


@pytest.mark.parametrize("seed", range(5))
def test_single_channel_parameters_are_monotone_in_their_channel(seed):
    rig = rg.make_rig(seed)
    t = np.linspace(0, 1, 201)
    for p in rig.parameters:
        if p.kind != "single":
            continue
        C = np.zeros((t.size, len(NAMES)))
        C[:, NAMES.index(p.inputs[0])] = t
        v = rig(C).Y[:, rig.names.index(p.name)]
        assert np.all(np.diff(v) >= -1e-12), p.name
        assert v[-1] > v[0]


@pytest.mark.parametrize("seed", range(5))
def test_units_and_ranges_are_plausible(seed):
    rig = rg.make_rig(seed)
    out = rig(_curves(seed=seed))
    assert set(out.units) <= set(rg.UNITS)
    units = np.array(out.units)
    for u in ("deg", "cm", "weight", "slider", "ratio"):
        assert (units == u).any(), u
    lim = {"deg": (-36, 36), "cm": (0, 2.0), "weight": (0, 1), "slider": (0, 1), "ratio": (-1, 1),
           "percent": (0, 100)}
    for j, u in enumerate(out.units):
        lo, hi = lim[u]
        assert lo - 1e-9 <= out.Y[:, j].min() and out.Y[:, j].max() <= hi + 1e-9, (out.names[j], u)
    deg = units == "deg"
    assert out.Y[:, deg].max() > 5  # really degrees, not weights
    assert len(rig.dropped) == 2 and not set(rig.dropped) & {n for p in rig.parameters for n in p.inputs}
    assert len(set(out.names)) == len(out.names)
    assert 40 <= len(out.names) < 52
    assert any(p.kind == "mean" for p in rig.parameters) and any(p.kind == "ratio" for p in rig.parameters)
    np.testing.assert_allclose(out.spread, out.Y.std(axis=0))


@pytest.mark.parametrize("seed", range(5))
def test_eye_derived_mask_marks_exactly_the_parameters_moved_by_eyes_or_tongue(seed):
    rig = rg.make_rig(seed)
    C = _curves(seed=seed) * 0.8 + 0.1
    base = rig(C)
    eye_cols = np.array([n.startswith("eye") or n == "tongueOut" for n in NAMES])
    C_eye = C.copy()
    C_eye[:, eye_cols] = np.random.default_rng(9).uniform(0, 1, (C.shape[0], eye_cols.sum()))
    C_rest = C.copy()
    C_rest[:, ~eye_cols] = np.random.default_rng(8).uniform(0, 1, (C.shape[0], (~eye_cols).sum()))
    moved_by_eye = np.any(np.abs(rig(C_eye).Y - base.Y) > 1e-12, axis=0)
    moved_by_rest = np.any(np.abs(rig(C_rest).Y - base.Y) > 1e-12, axis=0)
    np.testing.assert_array_equal(moved_by_eye, base.eye_derived)
    np.testing.assert_array_equal(moved_by_rest, ~base.eye_derived)
    assert {"gazeYawL", "gazePitchR"} <= {n for n, e in zip(base.names, base.eye_derived) if e}


def test_bad_input_shape():
    with pytest.raises(ValueError, match="curves must be"):
        rg.make_rig(0)(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="lack ARKit"):
        rg.make_rig(0)(np.zeros((3, 2)), ["jawOpen", "x"])
