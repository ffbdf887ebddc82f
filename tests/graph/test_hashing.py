"""Cache-key digests: canonical literals, arrays by bytes, dataclasses without their compare=False fields."""

from dataclasses import dataclass, field

import numpy as np

from usdretarget.graph import canonical, digest, sha256_json


@dataclass
class Thing:
    values: np.ndarray
    name: str
    source: str = field(default="", compare=False)


def test_canonical_values():
    assert canonical(1.0) == "1.0" and canonical(np.float32(0.5)) == "0.5" and canonical(True) is True
    assert canonical((1, 2.5, "a")) == [1, "2.5", "a"]
    assert canonical(float("nan")) == "nan"
    assert sha256_json({"b": 1, "a": 2}) == sha256_json({"a": 2, "b": 1})
    assert sha256_json({"a": 1}) != sha256_json({"a": 1.0})  # int and double inputs differ


def test_digest_of_arrays_and_dataclasses():
    a = Thing(np.arange(4.0), "m", source="/here/file.usda")
    b = Thing(np.arange(4.0), "m", source="/elsewhere/file.usda")
    assert digest(a) == digest(b)  # where a value was read from is not part of its content
    c = Thing(np.arange(4.0) + 1e-12, "m")
    assert digest(a) != digest(c)
    assert digest(np.zeros(3, dtype=np.float32)) != digest(np.zeros(3, dtype=np.float64))
    assert digest(np.zeros((2, 3))) != digest(np.zeros((3, 2)))
    assert digest({"x": [1, 2]}) == digest({"x": (1, 2)})
