"""Model layers: exact codec round trip, metadata, unit checks, bad input, Retargeter round trip."""

from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.model_io import (
    MODEL_FORMAT_VERSION,
    ModelMetadata,
    check_units,
    input_hash_of,
    load_retargeter,
    match_names,
    read_model_layer,
    save_retargeter,
    write_model_layer,
)

RNG = np.random.default_rng(7)


def _sample_arrays() -> dict:
    x = RNG.standard_normal((13, 5))
    x[0, 0] = -0.0
    x[0, 1] = 5e-324
    x[0, 2] = 1.7976931348623157e308
    x[0, 3] = 1.0 / 3.0
    return {
        "format_version": 2,
        "model.Z": x,
        "model.theta_x": np.array([1.25, 0.5, 100.0]),
        "normalizer_x/mean": RNG.standard_normal(9).astype(np.float32),
        "half": RNG.standard_normal(4).astype(np.float16),
        "x_rows": np.arange(10, dtype=np.int64),
        "y_rows": np.arange(6, dtype=np.int32).reshape(2, 3),
        "small_ints": np.array([-3, 4], dtype=np.int8),
        "u16": np.array([1, 65535], dtype=np.uint16),
        "bytes": np.array([0, 255], dtype=np.uint8),
        "constant": np.array([True, False, True]),
        "empty": np.zeros((0, 3)),
        "scalar0d": np.array(2.5),
        "names_x": np.array(["eyeBlink_L", "jawOpen"]),
        "np_scalar": np.float64(0.125),
        "np_int": np.int64(-7),
        "mode": "online",
        "sigma_c": 0.05,
        "latent_dim": 8,
        "per_column_y": True,
        "config": None,
        "source_list": ["a", "b"],
        "target_tuple": ("c",),
        "1starts with digit": 1.0,
        "1starts_with_digit": 2.0,  # collides with the sanitised name of the previous key
    }


def _assert_same(a: dict, b: dict) -> None:
    assert list(a) == list(b)
    for key in a:
        va, vb = a[key], b[key]
        assert type(va) is type(vb), key
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and va.shape == vb.shape, key
            assert va.tobytes() == vb.tobytes(), key  # bit-exact, -0.0 included
        elif isinstance(va, np.generic):
            assert va.dtype == vb.dtype and va.tobytes() == vb.tobytes(), key
        else:
            assert va == vb, key


def _write(path, arrays=None, **kw):
    kw.setdefault("input_hash", "ab" * 32)
    kw.setdefault("source_names", ["m0", "m1", "m2"])
    kw.setdefault("target_names", ["jawOpen", "eyeBlink_L"])
    kw.setdefault("meters_per_unit", 0.01)
    return write_model_layer(path, _sample_arrays() if arrays is None else arrays, **kw)


@pytest.mark.parametrize("suffix", [".usdc", ".usda"])
def test_codec_round_trip_is_exact(tmp_path, suffix):
    arrays = _sample_arrays()
    path = _write(tmp_path / f"model{suffix}", arrays, extra={"graph": "/Graph/Train", "frames": [1, 2]})
    assert path == tmp_path / f"model{suffix}"
    back, meta = read_model_layer(path)
    _assert_same(arrays, back)
    assert isinstance(meta, ModelMetadata)
    assert meta.format_version == MODEL_FORMAT_VERSION
    assert meta.input_hash == "ab" * 32
    assert meta.source_names == ("m0", "m1", "m2")
    assert meta.target_names == ("jawOpen", "eyeBlink_L")
    assert meta.meters_per_unit == 0.01
    assert meta.prim_path == "/Model"
    assert meta.usdretarget_version == usdretarget.__version__
    assert meta.extra["usdretarget:graph"] == "/Graph/Train"
    assert not list(tmp_path.glob(".*tmp*")), "no temporary files left"


def test_file_is_plain_usd_with_model_prim(tmp_path):
    path = _write(tmp_path / "model.usda")
    stage = Usd.Stage.Open(str(path))
    prim = stage.GetDefaultPrim()
    assert prim.GetTypeName() == "RetargetModel"
    assert prim.GetAttribute("retarget:model:inputHash").Get() == "ab" * 32
    assert list(prim.GetAttribute("retarget:model:data:model_Z:shape").Get()) == [13, 5]
    assert prim.GetAttribute("retarget:model:data:model_Z").GetTypeName() == Sdf.ValueTypeNames.DoubleArray
    assert prim.GetAttribute("retarget:model:data:x_rows").GetTypeName() == Sdf.ValueTypeNames.Int64Array
    assert prim.GetAttribute("retarget:model:data:_1starts_with_digit_2")
    assert prim.GetAttribute("retarget:model:sourceNames").GetTypeName() == Sdf.ValueTypeNames.TokenArray
    assert Sdf.Layer.OpenAsAnonymous(str(path)).pseudoRoot.GetInfo("metersPerUnit") == 0.01


def test_rewrite_replaces_and_cached_layers_reload(tmp_path):
    path = _write(tmp_path / "model.usdc")
    cached = Sdf.Layer.FindOrOpen(str(path))
    _write(path, {"only": np.ones(2)}, input_hash="cd" * 32)
    back, meta = read_model_layer(path)
    assert list(back) == ["only"] and meta.input_hash == "cd" * 32
    assert not cached.GetAttributeAtPath("/Model.retarget:model:data:model_Z")


def test_write_refuses_user_file_and_bad_arguments(tmp_path):
    user = tmp_path / "user.usda"
    user.write_text('#usda 1.0\ndef "Mine" {\n}\n')
    digest = hashlib.sha256(user.read_bytes()).hexdigest()
    with pytest.raises(InputError, match="user.usda.*not a usdretarget model layer"):
        _write(user)
    assert hashlib.sha256(user.read_bytes()).hexdigest() == digest
    with pytest.raises(ValueError, match="meters_per_unit"):
        _write(tmp_path / "m.usdc", meters_per_unit=0)
    with pytest.raises(ValueError, match="input_hash"):
        _write(tmp_path / "m.usdc", input_hash="")
    with pytest.raises(ValueError, match=r"arrays\['c'\].*complex"):
        _write(tmp_path / "m.usdc", {"c": np.ones(2, dtype=complex)})
    with pytest.raises(ValueError, match=r"arrays\['d'\].*dict"):
        _write(tmp_path / "m.usdc", {"d": {"nested": 1}})
    with pytest.raises(ValueError, match="source_names"):
        _write(tmp_path / "m.usdc", source_names="abc")
    with pytest.raises(ValueError, match="path"):
        _write(tmp_path / "m.npz")
    with pytest.raises(InputError, match="user.usda/m.usdc: cannot write the model layer"):
        _write(user / "m.usdc")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["user.usda"]


@pytest.mark.parametrize("suffix", [".usda", ".usdc"])
def test_read_bad_files(tmp_path, suffix):
    garbage = tmp_path / f"garbage{suffix}"
    garbage.write_bytes(b"\x89garbage\x00\x01" * 40)
    with pytest.raises(InputError, match=f"garbage\\{suffix}: not a readable model layer"):
        read_model_layer(garbage)
    with pytest.raises(InputError, match="nope.usdc: model layer not found"):
        read_model_layer(tmp_path / "nope.usdc")


def _edit(path: Path, fn) -> Path:
    layer = Sdf.Layer.FindOrOpen(str(path))
    fn(layer)
    layer.Save()
    return path


def test_read_missing_prim_attribute_and_wrong_types(tmp_path):
    plain = tmp_path / "plain.usda"
    plain.write_text('#usda 1.0\ndef Xform "Model" {\n}\n')
    with pytest.raises(InputError, match="plain.usda.*no RetargetModel prim"):
        read_model_layer(plain)
    with pytest.raises(InputError, match="plain.usda:/Model: expected a RetargetModel prim"):
        read_model_layer(plain, prim_path="/Model")
    good = _write(tmp_path / "m.usda")
    with pytest.raises(InputError, match="model prim /Other not found"):
        read_model_layer(good, prim_path="/Other")

    def drop_hash(layer):
        layer.GetPrimAtPath("/Model").RemoveProperty(layer.GetAttributeAtPath("/Model.retarget:model:inputHash"))

    with pytest.raises(InputError, match=r"m1.usda:/Model.retarget:model:inputHash: attribute missing"):
        read_model_layer(_edit(_write(tmp_path / "m1.usda"), drop_hash))

    def retype_shape(layer):
        prim = layer.GetPrimAtPath("/Model")
        prim.RemoveProperty(layer.GetAttributeAtPath("/Model.retarget:model:data:model_Z:shape"))
        Sdf.AttributeSpec(prim, "retarget:model:data:model_Z:shape", Sdf.ValueTypeNames.String).default = "13,5"

    with pytest.raises(InputError, match=r"m2.usda:/Model.retarget:model:data:model_Z:shape: expected type int64\[\]"):
        read_model_layer(_edit(_write(tmp_path / "m2.usda"), retype_shape))

    def bad_shape(layer):
        layer.GetAttributeAtPath("/Model.retarget:model:data:model_Z:shape").default = [4, 4]

    with pytest.raises(InputError, match=r"model_Z: 65 values do not fill shape \(4, 4\)"):
        read_model_layer(_edit(_write(tmp_path / "m3.usda"), bad_shape))

    def newer(layer):
        layer.GetAttributeAtPath("/Model.retarget:model:formatVersion").default = MODEL_FORMAT_VERSION + 1
        
    with pytest.raises(InputError, match="format version .* not supported"):
        read_model_layer(_edit(_write(tmp_path / "m4.usda"), newer))


def test_check_units_and_match_names(tmp_path):
    _, meta = read_model_layer(_write(tmp_path / "m.usdc", meters_per_unit=0.01))
    check_units(meta, 0.01)
    check_units({"meters_per_unit": 1.0}, 1.0)
    with pytest.raises(InputError, match=r"m.usdc:/Model: model was trained on markers in metersPerUnit=0.01 "
                                         r"but the shot markers are in metersPerUnit=1"):
        check_units(meta, 1.0)
    with pytest.raises(InputError, match="metersPerUnit must be positive"):
        check_units(meta, float("nan"))
    idx = match_names(meta.source_names, ["m2", "x", "m0", "m1"], source="shot.usda:/Markers")
    assert idx.tolist() == [2, 3, 0]
    with pytest.raises(InputError, match=r"shot.usda:/Markers: 1 marker\(s\) the model needs are missing: 'm2'"):
        match_names(meta.source_names, ["m0", "m1"], source="shot.usda:/Markers")
    with pytest.raises(InputError, match="'m0' appears more than once"):
        match_names(["m0"], ["m0", "m0"])


def test_input_hash_is_stable_and_sensitive(tmp_path):
    f = tmp_path / "take.csv"
    f.write_text("1,2,3\n")
    a = np.arange(6.0).reshape(2, 3)
    h = input_hash_of(a, {"k": 1, "j": "x"}, [f], 0.5)
    assert h == input_hash_of(a.copy(), {"j": "x", "k": 1}, [f], 0.5)
    assert len(h) == 64
    assert h != input_hash_of(a.reshape(3, 2), {"k": 1, "j": "x"}, [f], 0.5)
    assert h != input_hash_of(a.astype(np.float32), {"k": 1, "j": "x"}, [f], 0.5)
    f.write_text("1,2,4\n")
    assert h != input_hash_of(a, {"k": 1, "j": "x"}, [f], 0.5)
    with pytest.raises(ValueError, match="cannot hash"):
        input_hash_of(object())


_HAS_RETARGETER = importlib.util.find_spec("usdretarget.model.retargeter") is not None


@pytest.mark.skipif(not _HAS_RETARGETER, reason="usdretarget.model.retargeter (H1b) not built yet")
def test_retargeter_round_trip_gives_identical_predictions(tmp_path):
    from usdretarget import Retargeter

    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 60)
    latent = np.stack([np.sin(2 * np.pi * t), np.cos(2 * np.pi * t)], 1)
    X = latent @ rng.standard_normal((2, 9)) + 0.01 * rng.standard_normal((60, 9))
    Y = np.tanh(latent @ rng.standard_normal((2, 4)))
    lab = np.arange(0, 60, 6)
    r = Retargeter(config="sgplvm", latent_dim=2, n_neighbors=4, n_unlabeled=20, max_iter=30, random_state=0)
    r.fit(X[lab], Y[lab], X_unlabeled=X, Y_unlabeled=None, target_names=list("abcd"))
    path = save_retargeter(tmp_path / "model.usdc", r, input_hash=input_hash_of(X, Y), meters_per_unit=0.01)
    loaded, meta = load_retargeter(path, meters_per_unit=0.01, return_metadata=True)
    X_test = X + 0.001
    np.testing.assert_array_equal(loaded.predict(X_test), r.predict(X_test))
    assert meta.target_names == ("a", "b", "c", "d") and meta.source_names == ()
    np.testing.assert_array_equal(loaded.map_target(loaded.map_source(X_test)[0]), r.map_target(r.map_source(X_test)[0]))
    with pytest.raises(InputError, match="metersPerUnit"):
        load_retargeter(path, meters_per_unit=1.0)
