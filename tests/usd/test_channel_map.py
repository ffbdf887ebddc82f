"""Channel maps: numpy semantics, USD prim round trip, and the shipped ARKit -> ICT map."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.channel_map import (
    ARKIT_NAMES,
    ChannelMap,
    arkit_to_ict_map,
    read_channel_map,
    write_channel_map,
)
from usdretarget.usd.rigs import ParameterTrack


def _map():
    # rename a->A, split s->(sL, sR), merge (m1, m2)->M averaged; 'gone' is dropped.
    return ChannelMap.from_mapping({"a": "A", "s": ["sL", "sR"], "m1": {"M": 0.5}, "m2": {"M": 0.5}, "gone": []})


def test_rename_split_merge_in_numpy():
    cmap = _map()
    assert cmap.targets == ("A", "sL", "sR", "M")
    x = np.array([[1.0, 2.0, 3.0, 5.0, 9.0], [0.0, 1.0, 0.0, 1.0, 0.0]])
    y, names = cmap.apply(x, ["a", "s", "m1", "m2", "gone"])
    assert names == ("A", "sL", "sR", "M")
    np.testing.assert_allclose(y, [[1, 2, 2, 4], [0, 1, 1, 0.5]])
    assert cmap.get("s") == ("sL", "sR") and cmap.get("gone") == ()
    with pytest.raises(InputError, match=r"\['m2'\]"):
        cmap.apply(x[:, :3], ["a", "s", "m1"])
    y2, _ = cmap.apply(x[:, :3], ["a", "s", "m1"], strict=False)
    np.testing.assert_allclose(y2[:, 3], [1.5, 0])


def test_inverse_undoes_rename_and_split():
    cmap = _map()
    inv = cmap.inverse()
    y, names = cmap.apply([[1.0, 2.0, 3.0, 3.0]], ["a", "s", "m1", "m2"])
    back, src = inv.apply(y, names)
    np.testing.assert_allclose(back, [[1.0, 2.0, 3.0, 3.0]])
    assert src == ("a", "s", "m1", "m2")


def test_track_mapping_keeps_times():
    track = ParameterTrack(("a", "s", "m1", "m2"), np.ones((3, 4)), [5, 6, 7])
    out = _map().apply_track(track)
    assert out.names == ("A", "sL", "sR", "M")
    np.testing.assert_array_equal(out.times, [5, 6, 7])


def test_usd_round_trip_and_errors(tmp_path):
    layer = Sdf.Layer.CreateNew(str(tmp_path / "map.usda"))
    write_channel_map(layer, "/Maps/ArkitToIct", arkit_to_ict_map())
    write_channel_map(layer, "/Maps/Small", _map())
    layer.Save()
    stage = Usd.Stage.Open(str(tmp_path / "map.usda"))
    assert stage.GetPrimAtPath("/Maps/Small").IsA(Usd.Typed)
    assert read_channel_map(stage, "/Maps/ArkitToIct") == arkit_to_ict_map()
    assert read_channel_map(stage, "/Maps/Small") == _map()
    prim = stage.GetPrimAtPath("/Maps/Small")
    prim.GetAttribute("weights").Set([1.0])
    with pytest.raises(InputError, match=r"map\.usda.*/Maps/Small\.weights has 1 values for 5 entries"):
        read_channel_map(stage, "/Maps/Small")
    with pytest.raises(InputError, match="/Maps is a typeless prim"):
        read_channel_map(stage, "/Maps")


def test_arkit_to_ict_map_shape():
    cmap = arkit_to_ict_map()
    assert len(ARKIT_NAMES) == 52
    assert "tongueOut" not in cmap.sources and len(cmap.sources) == 51
    assert len(cmap.targets) == 53
    assert cmap.get("eyeBlinkLeft") == ("eyeBlink_L",)
    assert cmap.get("mouthSmileRight") == ("mouthSmile_R",)
    assert cmap.get("browInnerUp") == ("browInnerUp_L", "browInnerUp_R")
    assert cmap.get("jawLeft") == ("jawLeft",)


@pytest.mark.realdata
def test_arkit_to_ict_map_matches_real_rigs(facedata):
    def names(file):
        stage = Usd.Stage.Open(str(facedata / "rigs" / file))
        anim = UsdSkel.Animation(stage.GetPrimAtPath(stage.GetDefaultPrim().GetPath().AppendPath("Skel/Anim")))
        return [str(n) for n in anim.GetBlendShapesAttr().Get()]

    ict, makehuman = names("ict_facekit_face.usdc"), names("makehuman_arkit_head.usdc")
    cmap = arkit_to_ict_map()
    assert sorted(cmap.targets) == sorted(ict)
    assert set(ARKIT_NAMES) <= set(makehuman)
    A = cmap.matrix(ARKIT_NAMES, ict)
    assert A.sum() == 53 and np.all(A.sum(axis=0) == 1)
