"""The steps read_markers is made of, each on its own: validity masks, ids layout, fixed layout, finiteness."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd import markers as mk


def _points_prim():
    """(stage, Points prim /P): the caller keeps the stage, the prim expires with it."""
    stage = Usd.Stage.CreateInMemory()
    return stage, UsdGeom.Points.Define(stage, "/P").GetPrim()


def test_validity_absent_means_every_point_valid():
    _stage, prim = _points_prim()
    out = mk._read_validity("shot.usda", prim, np.array([1.0, 2.0]), np.array([3, 2]))
    assert [v.tolist() for v in out] == [[True] * 3, [True] * 2]


def test_validity_reads_held_samples_per_time():
    _stage, prim = _points_prim()
    attr = prim.CreateAttribute(mk.VALID_PRIMVAR, Sdf.ValueTypeNames.BoolArray)
    attr.Set(Vt.BoolArray([True, False, True]), 1.0)
    attr.Set(Vt.BoolArray([False, True, True]), 3.0)
    out = mk._read_validity("shot.usda", prim, np.array([0.0, 1.0, 2.0, 3.0]), np.array([3, 3, 3, 3]))
    # bool samples are held (no interpolation): before the first and between samples, the earlier value
    assert [v.tolist() for v in out] == [[True, False, True], [True, False, True], [True, False, True],
                                         [False, True, True]]
    assert all(v.dtype == bool for v in out)


def test_validity_errors_name_attribute_and_time():
    _stage, prim = _points_prim()
    attr = prim.CreateAttribute(mk.VALID_PRIMVAR, Sdf.ValueTypeNames.BoolArray)
    attr.Set(Vt.BoolArray([True, False]), 5.0)
    with pytest.raises(InputError, match=r"shot\.usda: /P\.primvars:mocap:valid has 2 entries at time 5 for 3 points"):
        mk._read_validity("shot.usda", prim, np.array([5.0]), np.array([3]))
    prim.RemoveProperty(mk.VALID_PRIMVAR)
    prim.CreateAttribute(mk.VALID_PRIMVAR, Sdf.ValueTypeNames.IntArray).Set([1, 0, 1])
    with pytest.raises(InputError, match="primvars:mocap:valid is int\\[\\], expected bool\\[\\]"):
        mk._read_validity("shot.usda", prim, np.array([0.0]), np.array([3]))


def test_ids_absent_is_none_and_wrong_size_is_an_error():
    _stage, prim = _points_prim()
    assert mk._read_ids("f", "/P", prim, np.array([0.0]), np.array([2])) is None
    ids = prim.GetAttribute("ids") or UsdGeom.Points(prim).CreateIdsAttr()
    ids.Set(Vt.Int64Array([4, 7]), 0.0)
    ids.Set(Vt.Int64Array([7]), 1.0)
    out = mk._read_ids("f", "/P", prim, np.array([0.0, 1.0]), np.array([2, 1]))
    assert [i.tolist() for i in out] == [[4, 7], [7]] and out[0].dtype == np.int64
    with pytest.raises(InputError, match=r"/P\.ids has 1 entries at time 1 for 2 points"):
        mk._read_ids("f", "/P", prim, np.array([1.0]), np.array([2]))


def test_place_by_ids_without_names_uses_the_ids_seen():
    pts = [np.array([[1.0, 0, 0], [2.0, 0, 0]]), np.array([[3.0, 0, 0]])]
    valid = [np.array([True, True]), np.array([False])]
    names, points, ok = mk._place_by_ids("f", "/P", None, np.array([0.0, 1.0]), pts, valid,
                                         [np.array([9, 4]), np.array([4])])
    assert names == ("id4", "id9")
    np.testing.assert_array_equal(points[:, :, 0], [[2.0, 1.0], [3.0, 0.0]])
    # a marker missing from a frame is invalid there; a sample's own validity is kept
    assert ok.tolist() == [[True, True], [False, False]]


def test_place_by_ids_with_names_checks_range_and_repeats():
    pts = [np.zeros((2, 3))]
    ok = [np.ones(2, bool)]
    names, points, valid = mk._place_by_ids("f", "/P", ("a", "b", "c"), np.array([0.0]), pts, ok, [np.array([2, 0])])
    assert names == ("a", "b", "c") and valid.tolist() == [[True, False, True]] and points.shape == (1, 3, 3)
    with pytest.raises(InputError, match=r"/P\.ids holds \[3\] outside mocap:markerNames \(3 names\)"):
        mk._place_by_ids("f", "/P", ("a", "b", "c"), np.array([0.0]), pts, ok, [np.array([3, 0])])
    with pytest.raises(InputError, match=r"/P\.ids repeats an id at time 7"):
        mk._place_by_ids("f", "/P", ("a", "b", "c"), np.array([7.0]), pts, ok, [np.array([1, 1])])


def test_stack_fixed_names_and_counts():
    pts = [np.full((2, 3), 1.0, np.float32), np.full((2, 3), 2.0, np.float32)]
    ok = [np.array([True, False]), np.array([True, True])]
    names, points, valid = mk._stack_fixed("f", "/P", None, np.array([0.0, 1.0]), pts, ok)
    assert names == ("m0", "m1") and points.dtype == np.float64 and points.shape == (2, 2, 3)
    assert valid.tolist() == [[True, False], [True, True]]
    with pytest.raises(InputError, match=r"/P has 2 points but 3 mocap:markerNames"):
        mk._stack_fixed("f", "/P", ("a", "b", "c"), np.array([0.0, 1.0]), pts, ok)
    with pytest.raises(InputError, match=r"2 points at time 0 but 1 at time 4"):
        mk._stack_fixed("f", "/P", None, np.array([0.0, 4.0]), [pts[0], pts[1][:1]], [ok[0], ok[1][:1]])


def test_check_finite_zeroes_invalid_and_rejects_nan_in_valid_points():
    points = np.ones((2, 2, 3))
    points[1, 0, 2] = np.nan
    valid = np.array([[True, False], [False, True]])
    mk._check_finite("f", "/P", ("a", "b"), np.array([0.0, 1.0]), points, valid)
    assert valid.tolist() == [[True, False], [False, True]]
    np.testing.assert_array_equal(points[:, :, 0], [[1.0, 0.0], [0.0, 1.0]])  # invalid -> 0, NaN gone
    assert np.isfinite(points).all()
    points[1, 1, 0] = np.inf
    with pytest.raises(InputError, match="NaN/inf for marker b at time 1"):
        mk._check_finite("f", "/P", ("a", "b"), np.array([0.0, 1.0]), points, valid)


def test_meters_per_unit_from_scale_or_layer():
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    attr = UsdGeom.Points.Define(stage, "/P").CreatePointsAttr(Vt.Vec3fArray(1))
    assert mk._meters_per_unit("f", "/P", attr, None) == pytest.approx(0.01)
    assert mk._meters_per_unit("f", "/P", attr, 0.5) == 0.5
    for bad in (0, -1.0, float("nan")):
        with pytest.raises(InputError, match="scale must be a positive number"):
            mk._meters_per_unit("f", "/P", attr, bad)
