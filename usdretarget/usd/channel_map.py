"""Channel maps: rename, split (one -> many) and merge (many -> one) parameter channels.

A :class:`ChannelMap` is a list of entries (source, target, weight): target += weight * source. In numpy it
is the matrix ``A`` (n_sources, n_targets) with ``Y = X @ A`` (rows are frames); in USD it is a
``RetargetChannelMap`` prim (``sourceChannels``, ``targetChannels``, ``weights``). :func:`arkit_to_ict_map`
ships the ARKit -> ICT-FaceKit map of the face-data manifest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np
from pxr import Sdf, Usd, Vt

from usdretarget.errors import InputError
from usdretarget.usd.rigs import ParameterTrack

__all__ = ["ChannelMap", "read_channel_map", "write_channel_map", "arkit_to_ict_map", "ARKIT_NAMES"]

#: The 52 ARKit blend-shape coefficients (camelCase, Apple's order).
ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft",
    "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose",
    "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight",
    "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft",
    "mouthStretchRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
    "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)


@dataclass(frozen=True)
class ChannelMap:
    """Entries (source, target, weight): each target channel is the weighted sum of its sources."""

    entries: tuple[tuple[str, str, float], ...]

    def __post_init__(self) -> None:
        clean = tuple((str(s), str(t), float(w)) for s, t, w in self.entries)
        pairs = [(s, t) for s, t, _ in clean]
        if len(set(pairs)) != len(pairs):
            raise InputError("ChannelMap: a (source, target) pair is listed twice")
        if not all(np.isfinite(w) for *_, w in clean):
            raise InputError("ChannelMap: weights must be finite")
        object.__setattr__(self, "entries", clean)

    # ---------------------------------------------------------------------------------------- building
    @classmethod
    def from_mapping(cls, mapping: Mapping[str, str | Sequence[str] | Mapping[str, float]]) -> "ChannelMap":
        """{source: target | [targets] | {target: weight}}; an empty list drops the source."""
        entries = []
        for src, dst in mapping.items():
            if isinstance(dst, str):
                entries.append((src, dst, 1.0))
            elif isinstance(dst, Mapping):
                entries.extend((src, t, float(w)) for t, w in dst.items())
            else:
                entries.extend((src, t, 1.0) for t in dst)
        return cls(tuple(entries))

    @classmethod
    def identity(cls, names: Iterable[str]) -> "ChannelMap":
        return cls(tuple((n, n, 1.0) for n in names))

    # ------------------------------------------------------------------------------------------ queries
    @property
    def sources(self) -> tuple[str, ...]:
        """Source channels in first-listed order."""
        return tuple(dict.fromkeys(s for s, _, _ in self.entries))

    @property
    def targets(self) -> tuple[str, ...]:
        """Target channels in first-listed order."""
        return tuple(dict.fromkeys(t for _, t, _ in self.entries))

    def get(self, source: str, default=()) -> tuple[str, ...]:
        """Targets driven by ``source`` (``default`` when it is not mapped, i.e. dropped)."""
        found = tuple(t for s, t, _ in self.entries if s == source)
        return found if found else default

    def __len__(self) -> int:
        return len(self.entries)

    def matrix(self, source_names: Sequence[str] | None = None, target_names: Sequence[str] | None = None):
        """A (len(source_names), len(target_names)) with Y = X @ A. Names default to sources / targets.

        Entries whose source or target is not among the given names are left out.
        """
        src = list(self.sources if source_names is None else source_names)
        dst = list(self.targets if target_names is None else target_names)
        si, ti = {n: i for i, n in enumerate(src)}, {n: i for i, n in enumerate(dst)}
        A = np.zeros((len(src), len(dst)))
        for s, t, w in self.entries:
            if s in si and t in ti:
                A[si[s], ti[t]] += w
        return A

    def apply(self, values, source_names: Sequence[str], target_names: Sequence[str] | None = None,
              *, strict: bool = True):
        """Map values (T, len(source_names)) -> (Y (T, len(targets)), target names).

        strict: every source the map uses must be present (InputError naming the missing ones); otherwise
        they count as 0.
        """
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 2 or values.shape[1] != len(source_names):
            raise InputError(
                f"ChannelMap.apply: values {values.shape} do not match {len(source_names)} source names"
            )
        if strict:
            missing = [s for s in self.sources if s not in set(source_names)]
            if missing:
                raise InputError(f"ChannelMap.apply: source channels {missing} are missing from the input")
        dst = tuple(self.targets if target_names is None else target_names)
        return values @ self.matrix(source_names, dst), dst

    def apply_track(self, track: ParameterTrack, *, strict: bool = True) -> ParameterTrack:
        """The mapped :class:`ParameterTrack` (same times; sources None)."""
        y, names = self.apply(track.values, track.names, strict=strict)
        return ParameterTrack(names, y, track.times.copy())

    def inverse(self, tol: float = 1e-12) -> "ChannelMap":
        """Least-squares inverse (pseudo-inverse of the matrix): renames invert, splits average back,
        merges split evenly; dropped channels stay dropped."""
        A = self.matrix()
        B = np.linalg.pinv(A)  # (targets, sources)
        src, dst = self.sources, self.targets
        return ChannelMap(tuple(
            (dst[i], src[j], float(B[i, j])) for i in range(len(dst)) for j in range(len(src)) if abs(B[i, j]) > tol
        ))


# ------------------------------------------------------------------------------------------------- USD
def write_channel_map(layer: Sdf.Layer, prim_path, cmap: ChannelMap) -> None:
    """Author ``cmap`` as a ``RetargetChannelMap`` prim in ``layer`` (Sdf API, one ChangeBlock)."""
    with Sdf.ChangeBlock():
        spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(str(prim_path)))
        spec.specifier = Sdf.SpecifierDef
        spec.typeName = "RetargetChannelMap"
        for name, type_name, value in (
            ("sourceChannels", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray([s for s, _, _ in cmap.entries])),
            ("targetChannels", Sdf.ValueTypeNames.TokenArray, Vt.TokenArray([t for _, t, _ in cmap.entries])),
            ("weights", Sdf.ValueTypeNames.FloatArray, Vt.FloatArray([w for *_, w in cmap.entries])),
        ):
            a = spec.attributes.get(name) or Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform)
            a.default = value


def read_channel_map(stage: Usd.Stage, prim_path) -> ChannelMap:
    """Read a ``RetargetChannelMap`` prim (InputError naming file and prim on bad input)."""
    where = stage.GetRootLayer().identifier
    prim = stage.GetPrimAtPath(Sdf.Path(str(prim_path)))
    if not prim:
        raise InputError(f"{where}: channel map prim {prim_path} not found")
    if prim.GetTypeName() != "RetargetChannelMap":
        raise InputError(f"{where}: {prim_path} is a {prim.GetTypeName() or 'typeless prim'}, expected RetargetChannelMap")
    src_attr, dst_attr, w_attr = (prim.GetAttribute(n) for n in ("sourceChannels", "targetChannels", "weights"))
    src = list(src_attr.Get() or []) if src_attr else []
    dst = list(dst_attr.Get() or []) if dst_attr else []
    if len(src) != len(dst):
        raise InputError(f"{where}: {prim_path} has {len(src)} sourceChannels but {len(dst)} targetChannels")
    if w_attr and w_attr.HasAuthoredValue():
        w = [float(x) for x in w_attr.Get()]
        if len(w) != len(src):
            raise InputError(f"{where}: {prim_path}.weights has {len(w)} values for {len(src)} entries")
    else:
        w = [1.0] * len(src)
    try:
        return ChannelMap(tuple(zip(src, dst, w)))
    except InputError as exc:
        raise InputError(f"{where}: {prim_path}: {exc}") from None


# ------------------------------------------------------------------------------------------ shipped map
_DIRECTIONAL = {"jawLeft", "jawRight", "mouthLeft", "mouthRight"}  # directions, not sides: same name in ICT
_BOTH_SIDES = {"browInnerUp", "cheekPuff"}
_DROPPED = {"tongueOut"}


def arkit_to_ict_map() -> ChannelMap:
    """ARKit (camelCase) -> ICT-FaceKit blend shapes: ...Left -> ..._L, ...Right -> ..._R (jaw/mouth
    Left/Right are directions and keep their names), browInnerUp and cheekPuff drive both sides, tongueOut
    is dropped. 51 sources, 53 targets. ``.inverse()`` gives ICT -> ARKit (sides of the split pair averaged)."""
    entries = []
    for name in ARKIT_NAMES:
        if name in _DROPPED:
            continue
        if name in _BOTH_SIDES:
            entries += [(name, name + "_L", 1.0), (name, name + "_R", 1.0)]
        elif name in _DIRECTIONAL:
            entries.append((name, name, 1.0))
        elif name.endswith("Left"):
            entries.append((name, name[: -len("Left")] + "_L", 1.0))
        elif name.endswith("Right"):
            entries.append((name, name[: -len("Right")] + "_R", 1.0))
        else:
            entries.append((name, name, 1.0))
    return ChannelMap(tuple(entries))
