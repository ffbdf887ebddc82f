"""Model layers at their path: damaged or foreign files are explained and replaced only with ``force``;
read-only files never (issue 9 item 14)."""

from __future__ import annotations

import stat

import numpy as np
import pytest
from pxr import Sdf

import usdretarget  # noqa: F401
from usdretarget.errors import InputError
from usdretarget.usd.model_io import check_model_layer_file, read_model_layer, write_model_layer


def _write(path, **kwargs):
    return write_model_layer(path, {"w": np.arange(6.0).reshape(2, 3)}, input_hash="abc", source_names=["a"],
                             target_names=["b"], meters_per_unit=1.0, **kwargs)


@pytest.mark.parametrize("content, what", [
    (None, "truncated or corrupt"),
    (b"\x00garbage" * 100, "cannot be read as a USD layer"),
    (b"#usda 1.0\n", "is not a usdretarget model layer"),
])
def test_damaged_or_foreign_model_file_needs_force(tmp_path, content, what):
    path = tmp_path / ("model.usda" if content == b"#usda 1.0\n" else "model.usdc")
    _write(path)
    if content is None:
        content = path.read_bytes()[: path.stat().st_size // 2]
    path.write_bytes(content)
    for call in (lambda: check_model_layer_file(path), lambda: _write(path)):
        with pytest.raises(InputError) as err:
            call()
        assert what in str(err.value) and "--force" in str(err.value)
        assert path.read_bytes() == content
    check_model_layer_file(path, force=True)
    _write(path, force=True)
    arrays, meta = read_model_layer(path)
    assert meta.input_hash == "abc" and arrays["w"].shape == (2, 3)


def test_own_model_layer_is_replaced_and_missing_is_fine(tmp_path):
    path = tmp_path / "model.usdc"
    check_model_layer_file(path)
    _write(path)
    check_model_layer_file(path)
    _write(path)
    assert not [p for p in tmp_path.iterdir() if p.name != "model.usdc"]


def test_read_only_model_layer_refused_even_with_force(tmp_path):
    path = tmp_path / "model.usdc"
    _write(path)
    before = path.read_bytes()
    path.chmod(stat.S_IRUSR)
    try:
        for force in (False, True):
            with pytest.raises(InputError, match="model.usdc: is read-only"):
                _write(path, force=force)
        assert path.read_bytes() == before
        assert read_model_layer(path)[1].input_hash == "abc"  # reading is fine
    finally:
        path.chmod(0o644)


def test_stale_temp_of_a_dead_writer_removed_on_next_write(tmp_path):
    path = tmp_path / "model.usdc"
    stale = tmp_path / ".model.usdc.tmp-999999999-0123abcd.usdc"
    stale.write_bytes(b"half")
    _write(path)
    assert not stale.exists()
    assert Sdf.Layer.OpenAsAnonymous(str(path))
