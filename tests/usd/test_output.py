"""Output layers: metadata copied, samples on the source times, atomic writes, user files untouched."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, Vt

import usdretarget  # noqa: F401  (registers schemas)
from usdretarget.errors import InputError
from usdretarget.usd import output as output_mod
from usdretarget.usd.output import (
    GENERATED_KEY,
    OutputLayers,
    assert_not_generated,
    generated_layers,
    is_generated_layer,
    open_layer,
    open_stage,
    output_paths,
)


def _hashes(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def _make_shot(folder: Path, name: str = "shot.usda") -> Path:
    """30 fps, Z-up, metersPerUnit 0.1 shot whose markers come from a 120 fps capture layer (offset 5)."""
    folder.mkdir(parents=True, exist_ok=True)
    capture = Sdf.Layer.CreateNew(str(folder / "capture.usda"))
    capture.timeCodesPerSecond = 120
    capture.framesPerSecond = 120
    prim = Sdf.CreatePrimInLayer(capture, "/World/Markers")
    prim.specifier = Sdf.SpecifierDef
    prim.typeName = "Points"
    Sdf.CreatePrimInLayer(capture, "/World").specifier = Sdf.SpecifierDef
    pts = Sdf.AttributeSpec(prim, "points", Sdf.ValueTypeNames.Point3fArray)
    for frame in range(0, 40, 4):  # every 4th 120 fps frame = every 30 fps frame
        capture.SetTimeSample(pts.path, frame, Vt.Vec3fArray([(frame, 0, 0), (0, frame, 0)]))
    capture.Save()

    shot = Sdf.Layer.CreateNew(str(folder / name))
    shot.timeCodesPerSecond = 30
    shot.framesPerSecond = 30
    shot.startTimeCode = 5
    shot.endTimeCode = 14
    shot.pseudoRoot.SetInfo("metersPerUnit", 0.1)
    shot.pseudoRoot.SetInfo("upAxis", "Z")
    shot.defaultPrim = "World"
    shot.subLayerPaths.append("./capture.usda")
    shot.subLayerOffsets[0] = Sdf.LayerOffset(5.0, 1.0)  # capture frame 0 at shot time 5
    world = Sdf.CreatePrimInLayer(shot, "/World")
    world.specifier = Sdf.SpecifierDef
    world.typeName = "Xform"
    shot.Save()
    return folder / name


def _write_weights(layer: Sdf.Layer, times, prim_path="/World/Character/Anim"):
    prim = Sdf.CreatePrimInLayer(layer, prim_path)
    prim.specifier = Sdf.SpecifierDef
    attr = Sdf.AttributeSpec(prim, "weight", Sdf.ValueTypeNames.Float)
    with Sdf.ChangeBlock():
        for i, t in enumerate(times):
            layer.SetTimeSample(attr.path, t, float(i))
    return attr.path


def test_metadata_copied_and_samples_land_on_source_times(tmp_path):
    shot = _make_shot(tmp_path / "shot")
    src_stage = Usd.Stage.Open(str(shot))
    src_times = src_stage.GetAttributeAtPath("/World/Markers.points").GetTimeSamples()
    assert src_times == [5.0 + f / 4.0 for f in range(0, 40, 4)]  # 120 fps capture scaled to 30 fps

    with OutputLayers(shot) as out:
        attr_path = _write_weights(out.layer, src_times)
        generated, root = out.commit({"graph": "/Graph"})

    assert generated == tmp_path / "shot" / "shot_retarget.usdc"
    assert root == tmp_path / "shot" / "shot_retargeted.usda"
    for path in (generated, root):
        layer = Sdf.Layer.OpenAsAnonymous(str(path))
        assert layer.timeCodesPerSecond == 30 and layer.HasTimeCodesPerSecond()
        assert layer.framesPerSecond == 30
        assert (layer.startTimeCode, layer.endTimeCode) == (5, 14)
        assert layer.pseudoRoot.GetInfo("metersPerUnit") == pytest.approx(0.1)
        assert layer.pseudoRoot.GetInfo("upAxis") == "Z"
        assert layer.defaultPrim == "World"
        assert layer.customLayerData[GENERATED_KEY] is True
        assert layer.customLayerData["usdretarget:graph"] == "/Graph"

    stage = Usd.Stage.Open(str(root))
    assert stage.GetTimeCodesPerSecond() == 30
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.1)
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (5, 14)
    # our samples and the shot's samples, through the composed output root, on the source times
    assert stage.GetAttributeAtPath(attr_path).GetTimeSamples() == src_times
    assert stage.GetAttributeAtPath("/World/Markers.points").GetTimeSamples() == src_times
    for i, t in enumerate(src_times):
        assert stage.GetAttributeAtPath(attr_path).Get(t) == float(i)
    layers = [lyr.realPath for lyr in stage.GetLayerStack(includeSessionLayers=False)]
    assert layers[:3] == [str(root), str(generated), str(shot)]


def test_premise_a_sublayer_without_matching_time_codes_is_rescaled(tmp_path):
    """Why the metadata is copied: a generated layer left at the 24 fps fallback would move every sample."""
    shot = _make_shot(tmp_path)
    bare = Sdf.Layer.CreateNew(str(tmp_path / "bare.usdc"))
    _write_weights(bare, [5.0, 6.0])
    bare.Save()
    root = Sdf.Layer.CreateNew(str(tmp_path / "root.usda"))
    root.timeCodesPerSecond = 30
    root.subLayerPaths.append("./bare.usdc")
    root.subLayerPaths.append("./shot.usda")
    root.Save()
    stage = Usd.Stage.Open(root)
    times = stage.GetAttributeAtPath("/World/Character/Anim.weight").GetTimeSamples()
    assert times == [5.0 * 30 / 24, 6.0 * 30 / 24]


def test_user_layers_never_modified(tmp_path):
    shot = _make_shot(tmp_path)
    before = _hashes(tmp_path)
    for _ in range(2):
        with OutputLayers(shot) as out:
            _write_weights(out.layer, [5.0])
            out.commit()
    after = _hashes(tmp_path)
    assert {k: after[k] for k in before} == before
    assert set(after) - set(before) == {"shot_retarget.usdc", "shot_retargeted.usda"}


def test_rerun_replaces_generated_layer_completely(tmp_path):
    shot = _make_shot(tmp_path)
    with OutputLayers(shot) as out:
        _write_weights(out.layer, [5.0], "/World/Old")
        _write_weights(out.layer, [5.0], "/World/Kept")
        generated, root = out.commit()
    cached = Sdf.Layer.FindOrOpen(str(generated))  # an in-process reader holding the old layer
    assert cached.GetPrimAtPath("/World/Old")
    with OutputLayers(shot) as out:
        _write_weights(out.layer, [6.0], "/World/Kept")
        out.commit()
    fresh = Sdf.Layer.OpenAsAnonymous(str(generated))
    assert not fresh.GetPrimAtPath("/World/Old")
    assert fresh.ListTimeSamplesForPath("/World/Kept.weight") == [6.0]
    assert not cached.GetPrimAtPath("/World/Old"), "cached layer reloaded after the rename"
    stage = Usd.Stage.Open(str(root))
    assert not stage.GetPrimAtPath("/World/Old")


def test_exception_in_block_writes_nothing(tmp_path):
    shot = _make_shot(tmp_path)
    before = _hashes(tmp_path)
    with pytest.raises(RuntimeError, match="boom"):
        with OutputLayers(shot) as out:
            _write_weights(out.layer, [5.0])
            raise RuntimeError("boom")
    assert _hashes(tmp_path) == before
    with pytest.raises(RuntimeError):
        out.commit()


def test_failed_export_leaves_previous_outputs_and_no_temp_files(tmp_path, monkeypatch):
    shot = _make_shot(tmp_path)
    with OutputLayers(shot) as out:
        _write_weights(out.layer, [5.0], "/World/First")
        out.commit()
    before = _hashes(tmp_path)

    real_export = output_mod._export
    calls = []

    def failing_export(layer, temp):
        calls.append(temp)
        if len(calls) == 2:
            raise OSError(f"{temp}: disk full")
        real_export(layer, temp)

    monkeypatch.setattr(output_mod, "_export", failing_export)
    with pytest.raises(InputError, match="cannot write the output layers .*disk full.*nothing written"):
        with OutputLayers(shot) as out:
            _write_weights(out.layer, [5.0], "/World/Second")
            out.commit()
    assert len(calls) == 2
    assert _hashes(tmp_path) == before, "first layer must not be renamed when the second export fails"
    assert not Sdf.Layer.OpenAsAnonymous(str(tmp_path / "shot_retarget.usdc")).GetPrimAtPath("/World/Second")


def test_refuses_to_overwrite_user_file(tmp_path):
    shot = _make_shot(tmp_path)
    user = Sdf.Layer.CreateNew(str(tmp_path / "shot_retarget.usdc"))
    Sdf.CreatePrimInLayer(user, "/Mine").specifier = Sdf.SpecifierDef
    user.Save()
    before = _hashes(tmp_path)
    with pytest.raises(InputError, match="shot_retarget.usdc.*not generated by usdretarget"):
        OutputLayers(shot)  # refused before anything runs
    assert _hashes(tmp_path) == before


def test_out_dir_and_relative_sublayers(tmp_path):
    shot = _make_shot(tmp_path / "shots")
    with OutputLayers(shot, out_dir=tmp_path / "out" / "s01") as out:
        attr_path = _write_weights(out.layer, [5.0, 6.0])
        generated, root = out.commit({"inputs": [shot]})
    assert generated.parent == root.parent == tmp_path / "out" / "s01"
    root_layer = Sdf.Layer.OpenAsAnonymous(str(root))
    assert list(root_layer.subLayerPaths) == ["./shot_retarget.usdc", "../../shots/shot.usda"]
    assert list(root_layer.customLayerData["usdretarget:inputs"]) == ["../../shots/shot.usda"]
    stage = Usd.Stage.Open(str(root))
    assert stage.GetAttributeAtPath(attr_path).GetTimeSamples() == [5.0, 6.0]
    assert stage.GetAttributeAtPath("/World/Markers.points").GetNumTimeSamples() == 10
    assert output_paths(shot, tmp_path) == (tmp_path / "shot_retarget.usdc", tmp_path / "shot_retargeted.usda")


def test_generated_layers_are_refused_as_inputs(tmp_path):
    shot = _make_shot(tmp_path)
    with OutputLayers(shot) as out:
        over = Sdf.CreatePrimInLayer(out.layer, "/World/Markers")
        over.specifier = Sdf.SpecifierOver
        Sdf.AttributeSpec(over, "extra", Sdf.ValueTypeNames.Float).default = 1.0
        generated, root = out.commit()
    assert is_generated_layer(generated) and is_generated_layer(root)
    assert not is_generated_layer(shot)
    stage = Usd.Stage.Open(str(root))
    with pytest.raises(InputError, match=r"/World/Markers.*shot_retarget.usdc"):
        assert_not_generated(stage, "/World/Markers")
    assert generated_layers(stage, "/World") == []
    assert_not_generated(Usd.Stage.Open(str(shot)), "/World/Markers", ["points"])
    with pytest.raises(InputError, match="/World/Nope"):
        assert_not_generated(stage, "/World/Nope")
    with pytest.raises(InputError, match=r"/World/Markers.nope"):
        assert_not_generated(stage, "/World/Markers", ["nope"])
    # the output root itself is not accepted as a shot
    with pytest.raises(InputError, match="generated by usdretarget"):
        OutputLayers(root)


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_bad_shot_files(tmp_path, suffix):
    garbage = tmp_path / f"garbage{suffix}"
    garbage.write_bytes(b"\x00\x13not usd at all\xff" * 20)
    with pytest.raises(InputError, match=f"garbage\\{suffix}"):
        OutputLayers(garbage)
    with pytest.raises(InputError, match="missing.usda: shot root layer not found"):
        OutputLayers(tmp_path / "missing.usda")
    with pytest.raises(InputError, match=f"garbage\\{suffix}"):
        open_stage(garbage)
    with pytest.raises(InputError, match="is a folder"):
        open_layer(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == [garbage.name]


def test_provenance_values(tmp_path):
    shot = _make_shot(tmp_path)
    with OutputLayers(shot) as out:
        with pytest.raises(ValueError, match="provenance\\['bad'\\]"):
            out.commit({"bad": object()})
    with OutputLayers(shot) as out:
        generated, _ = out.commit(
            {"nodeHashes": {"/G/Train": "ab12"}, "frames": [1, 2], "weights": [0.5, 1], "flag": False}
        )
    data = Sdf.Layer.OpenAsAnonymous(str(generated)).customLayerData
    assert data["usdretarget:nodeHashes"] == {"/G/Train": "ab12"}
    assert list(data["usdretarget:frames"]) == [1, 2]
    assert list(data["usdretarget:weights"]) == [0.5, 1.0]
    assert data["usdretarget:flag"] is False
    assert data["usdretarget:shot"] == "shot.usda"


def test_unwritable_out_dir_is_input_error(tmp_path):
    shot = _make_shot(tmp_path / "shot")
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with OutputLayers(shot, out_dir=blocker / "out") as out:
        with pytest.raises(InputError, match="file/out: cannot create the output folder"):
            out.commit()


def test_markers_written_through_output_layers_read_back_on_source_times(tmp_path):
    """With the marker reader/writer: a marker set read from the shot and written to the generated layer
    reads back through the output root on the same stage times with the same values (meters)."""
    from usdretarget.usd.markers import read_markers, write_markers

    shot = _make_shot(tmp_path)
    source = read_markers(Usd.Stage.Open(str(shot)), "/World/Markers")
    with OutputLayers(shot) as out:
        write_markers(out.layer, "/World/Cleaned", source, meters_per_unit=0.1)
        _, root = out.commit()
    back = read_markers(Usd.Stage.Open(str(root)), "/World/Cleaned")
    np.testing.assert_array_equal(back.times, source.times)
    np.testing.assert_allclose(back.points, source.points, rtol=1e-6, atol=1e-7)
    assert back.time_codes_per_second == 30
