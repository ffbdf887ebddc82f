"""A small shot for the label tests: animator layers that must never change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt


def make_shot(folder: Path, *, fps: float = 24.0, hide_b_at: int | None = None) -> Path:
    """shot.usda (24 fps) sublayering correspondences.usda (2 labels under /Correspondences) and data.usda
    (/Actor/Markers points at 1..50, /Library/Poses SkelAnimation at 1..5, /Character/Anim)."""
    folder.mkdir(parents=True, exist_ok=True)
    data = Usd.Stage.CreateNew(str(folder / "data.usda"))
    data.SetTimeCodesPerSecond(fps)
    pts = UsdGeom.Points.Define(data, "/Actor/Markers")
    pts.GetPrim().AddAppliedSchema("MocapMarkersAPI")
    pts.GetPrim().CreateAttribute("mocap:markerNames", Sdf.ValueTypeNames.TokenArray).Set(["a", "b"])
    valid = pts.GetPrim().CreateAttribute("primvars:mocap:valid", Sdf.ValueTypeNames.BoolArray) if hide_b_at else None
    for t in range(1, 51):
        pts.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.full((2, 3), t, np.float32)), t)
        if valid is not None:
            valid.Set(Vt.BoolArray([True, t != hide_b_at]), t)
    for path in ("/Library/Poses", "/Character/Anim"):
        anim = UsdSkel.Animation.Define(data, path)
        anim.CreateBlendShapesAttr(["jawOpen", "smile"])
        for t in range(1, 6):
            anim.GetBlendShapeWeightsAttr().Set(Vt.FloatArray([0.1 * t, 0.2]), t)
    data.GetRootLayer().Save()
    corr = Usd.Stage.CreateNew(str(folder / "correspondences.usda"))
    corr.SetTimeCodesPerSecond(fps)
    corr.DefinePrim("/Correspondences", "Scope")
    for i, (st, pt) in enumerate([(5, 1), (20, 2)]):
        prim = corr.DefinePrim(f"/Correspondences/Label_{i + 1:02d}", "RetargetLabel")
        prim.CreateRelationship("source").SetTargets([Sdf.Path("/Actor/Markers")])
        prim.CreateAttribute("sourceTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(st))
        prim.CreateRelationship("poseAnimation").SetTargets([Sdf.Path("/Library/Poses")])
        prim.CreateAttribute("poseTime", Sdf.ValueTypeNames.TimeCode).Set(Sdf.TimeCode(pt))
    corr.GetRootLayer().Save()
    shot = Usd.Stage.CreateNew(str(folder / "shot.usda"))
    shot.SetTimeCodesPerSecond(fps)
    shot.GetRootLayer().subLayerPaths = ["./correspondences.usda", "./data.usda"]
    shot.GetRootLayer().Save()
    return folder / "shot.usda"
