"""The steps write_parameters and read_parameters are made of, each on its own."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel, Vt

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd import rigs


def _stage():
    """/Anim (SkelAnimation, blendShapes a b c, weights at 1 and 3) and /Ctrl (float jaw, float[] sliders at 1)."""
    stage = Usd.Stage.CreateInMemory()
    anim = UsdSkel.Animation.Define(stage, "/Anim")
    anim.CreateBlendShapesAttr(["a", "b", "c"])
    w = anim.CreateBlendShapeWeightsAttr()
    w.Set(Vt.FloatArray([0.1, 0.2, 0.3]), 1.0)
    w.Set(Vt.FloatArray([0.5, 0.6, 0.7]), 3.0)
    ctrl = stage.DefinePrim("/Ctrl", "Xform")
    ctrl.CreateAttribute("jaw", Sdf.ValueTypeNames.Float).Set(0.25)
    ctrl.CreateAttribute("sliders", Sdf.ValueTypeNames.FloatArray).Set(Vt.FloatArray([1.0, 2.0, 3.0]), 1.0)
    ctrl.CreateAttribute("label", Sdf.ValueTypeNames.String).Set("x")
    return stage


def test_checked_values_clamps_a_copy_and_names_the_bad_value():
    track = rigs.ParameterTrack(("a", "b"), [[2.0, -1.0], [0.5, 0.5]], [1, 2])
    values = rigs._checked_values(track, {"a": (0.0, 1.0), "absent": (0.0, 0.1)})
    np.testing.assert_array_equal(values, [[1.0, -1.0], [0.5, 0.5]])
    assert track.values[0, 0] == 2.0  # the track is not modified
    bad = rigs.ParameterTrack(("a", "b"), [[0.0, 0.0], [0.0, np.inf]], [1, 2])
    with pytest.raises(InputError, match="value of b at time 2 is NaN or inf"):
        rigs._checked_values(bad, None)


def test_weights_write_maps_columns_to_blendshape_indices():
    stage = _stage()
    track = rigs.ParameterTrack(("c", "x", "a"), np.zeros((1, 3)), [1])
    write, created = rigs._weights_write(stage, "/Anim", track, ["c", "a"], [1.0])
    assert created is None and write.n_total == 3
    assert write.prop == Sdf.Path("/Anim.blendShapeWeights")
    assert write.entries == [(2, 0), (0, 2)]  # (blend-shape index, track column)
    with pytest.raises(InputError, match=r"parameters \['x'\] are neither blend shapes of /Anim nor given in specs"):
        rigs._weights_write(stage, "/Anim", track, ["c", "x"], [1.0])


def test_weights_samples_keep_the_undriven_channels_of_the_input():
    stage = _stage()
    track = rigs.ParameterTrack(("b",), [[9.0], [8.0]], [1, 2])
    write, _ = rigs._weights_write(stage, "/Anim", track, ["b"], [1.0, 2.0])
    out = rigs._samples("f", write, track.values, [1.0, 2.0])
    assert [t for t, _ in out] == [1.0, 2.0]
    np.testing.assert_allclose(np.array(out[0][1]), [0.1, 9.0, 0.3], rtol=1e-6)
    np.testing.assert_allclose(np.array(out[1][1]), [0.3, 8.0, 0.5], rtol=1e-6)  # input interpolated at 2


def test_spec_writes_group_elements_and_check_types():
    stage = _stage()
    track = rigs.ParameterTrack(("s0", "s2", "jaw", "unused"), np.zeros((1, 4)), [1])
    specs = {"s0": "/Ctrl.sliders[0]", "jaw": "/Ctrl.jaw", "s2": "/Ctrl.sliders[2]", "other": "/Ctrl.nope"}
    writes = rigs._spec_writes(stage, track, specs)  # "other" is not a track column: ignored
    got = [(str(w.prop), w.entries) for w in writes]
    assert got == [("/Ctrl.sliders", [(0, 0), (2, 1)]), ("/Ctrl.jaw", [(None, 2)])]
    with pytest.raises(InputError, match=r"/Ctrl\.sliders is named both whole and by element"):
        rigs._spec_writes(stage, track, {"s0": "/Ctrl.sliders[0]", "s2": "/Ctrl.sliders"})
    with pytest.raises(InputError, match=r"/Ctrl\.label is string, not a float parameter"):
        rigs._spec_writes(stage, track, {"jaw": "/Ctrl.label"})
    with pytest.raises(InputError, match=r"attribute /Ctrl\.nope not found"):
        rigs._spec_writes(stage, track, {"jaw": "/Ctrl.nope"})


def test_element_samples_copy_the_other_elements():
    stage = _stage()
    track = rigs.ParameterTrack(("s1", "jaw"), [[5.0, 0.5], [6.0, 0.75]], [1, 2])
    sliders, jaw = rigs._spec_writes(stage, track, {"s1": "/Ctrl.sliders[1]", "jaw": "/Ctrl.jaw"})
    out = rigs._samples("f", sliders, track.values, [1.0, 2.0])
    assert [list(v) for _, v in out] == [[1.0, 5.0, 3.0], [1.0, 6.0, 3.0]]
    assert isinstance(out[0][1], Vt.FloatArray)
    assert rigs._samples("f", jaw, track.values, [1.0, 2.0]) == [(1.0, 0.5), (2.0, 0.75)]
    far = rigs.ParameterTrack(("s7",), [[1.0]], [1])
    (w,) = rigs._spec_writes(stage, far, {"s7": "/Ctrl.sliders[7]"})
    with pytest.raises(InputError, match=r"/Ctrl\.sliders\[7\] out of range \(3 elements\)"):
        rigs._samples("f", w, far.values, [1.0])


def test_read_animation_weights_and_attribute_specs():
    stage = _stage()
    names, values, t, sources = rigs._read_animation_weights(stage, "/Anim", None)
    assert names == ("a", "b", "c") and t.tolist() == [1.0, 3.0]
    np.testing.assert_allclose(values, [[0.1, 0.2, 0.3], [0.5, 0.6, 0.7]], rtol=1e-6)
    assert sources == ("/Anim.blendShapeWeights[0]", "/Anim.blendShapeWeights[1]", "/Anim.blendShapeWeights[2]")
    names, values, t, sources = rigs._read_attribute_specs(stage, {"j": "/Ctrl.jaw", "s": "/Ctrl.sliders[2]"}, [1, 5])
    assert names == ("j", "s") and sources == ("/Ctrl.jaw", "/Ctrl.sliders[2]")
    np.testing.assert_allclose(values, [[0.25, 3.0], [0.25, 3.0]])
    with pytest.raises(InputError, match="no parameters given"):
        rigs._read_attribute_specs(stage, [], None)
