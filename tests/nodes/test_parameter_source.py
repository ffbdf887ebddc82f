"""A SkelAnimation of float curves (ARKit-style weights + a named float attribute, as import-llf writes them) as
the source space of a retarget graph, for both model families: labels and unlabelled ranges refer to the
SkelAnimation, rows with ``retarget:valid`` false are unobserved."""

import numpy as np
import pytest

from usdretarget.errors import InputError

SOURCE = ("jawOpen", "mouthSmileLeft", "mouthSmileRight", "browInnerUp")
TARGET = ("mouthOpen", "smile", "brows")
N_FRAMES, LOST = 120, (50, 51, 52)
LABEL_FRAMES = (0, 9, 18, 27, 36, 45, 60, 69, 78, 87, 96, 105, 114, 119)


def _curves():
    t = np.arange(N_FRAMES) / 30.0
    w = np.stack([0.5 + 0.45 * np.sin(2 * np.pi * 0.31 * t),
                  0.5 + 0.4 * np.sin(2 * np.pi * 0.23 * t + 1.0),
                  0.5 + 0.4 * np.sin(2 * np.pi * 0.23 * t + 1.3),
                  0.5 + 0.45 * np.cos(2 * np.pi * 0.17 * t)], axis=1)
    yaw = 0.2 * np.sin(2 * np.pi * 0.11 * t)  # radians; the character does not depend on it
    return w, yaw


def _truth(w):
    return np.stack([w[:, 0], 0.5 * (w[:, 1] + w[:, 2]), 0.2 + 0.6 * w[:, 3]], axis=1)


def _write_shot(directory, family):
    from pxr import Sdf, Usd, UsdSkel, Vt

    w, yaw = _curves()
    y = _truth(w)
    path = directory / "shot.usda"
    stage = Usd.Stage.CreateNew(str(path))
    stage.SetTimeCodesPerSecond(30)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(N_FRAMES - 1)
    src = UsdSkel.Animation.Define(stage, "/Actor/Curves")
    src.CreateBlendShapesAttr(Vt.TokenArray(list(SOURCE)))
    weights = src.CreateBlendShapeWeightsAttr()
    valid = src.GetPrim().CreateAttribute("retarget:valid", Sdf.ValueTypeNames.Bool)
    head = src.GetPrim().CreateAttribute("liveLinkFace:headYaw", Sdf.ValueTypeNames.Float)
    for f in range(N_FRAMES):
        valid.Set(f not in LOST, f)
        if f in LOST:  # like import-llf: no curve samples where tracking was lost
            continue
        weights.Set(Vt.FloatArray(w[f].tolist()), f)
        head.Set(float(yaw[f]), f)
    char = UsdSkel.Animation.Define(stage, "/Character/Anim")
    char.CreateBlendShapesAttr(Vt.TokenArray(list(TARGET)))
    char.CreateBlendShapeWeightsAttr(Vt.FloatArray([0.0] * len(TARGET)))
    lib = UsdSkel.Animation.Define(stage, "/Library/Poses")
    lib.CreateBlendShapesAttr(Vt.TokenArray(list(TARGET)))
    lib_w = lib.CreateBlendShapeWeightsAttr()
    for k, f in enumerate(LABEL_FRAMES):
        lib_w.Set(Vt.FloatArray(y[f].tolist()), k + 1)
    extra_poses = _truth(np.random.default_rng(3).uniform(0.1, 0.9, (30, len(SOURCE))))
    pool = UsdSkel.Animation.Define(stage, "/Library/Range")
    pool.CreateBlendShapesAttr(Vt.TokenArray(list(TARGET)))
    for k, row in enumerate(extra_poses):
        pool.CreateBlendShapeWeightsAttr().Set(Vt.FloatArray(row.tolist()), k)
    stage.DefinePrim("/Correspondences", "Scope")
    for k, f in enumerate(LABEL_FRAMES):
        lab = stage.DefinePrim(f"/Correspondences/Label_{k:02d}", "RetargetLabel")
        lab.CreateRelationship("source").SetTargets(["/Actor/Curves"])
        lab.CreateAttribute("sourceTime", Sdf.ValueTypeNames.TimeCode).Set(float(f))
        lab.CreateRelationship("poseAnimation").SetTargets(["/Library/Poses"])
        lab.CreateAttribute("poseTime", Sdf.ValueTypeNames.TimeCode).Set(float(k + 1))
    for name, target in (("Performance", "/Actor/Curves"), ("PoseRange", "/Library/Range")):
        u = stage.DefinePrim(f"/Correspondences/{name}", "RetargetUnlabeledSource")
        u.CreateRelationship("source").SetTargets([target])
    if family == "generative":
        from usdretarget_nodes.generative import author_generative_graph

        author_generative_graph(stage, "/Graph", source_animation="/Actor/Curves",
                                source_parameters=["liveLinkFace:headYaw"], correspondences="/Correspondences",
                                character="/Character/Anim")
    else:
        from usdretarget_nodes.graphs import author_default_graph

        author_default_graph(stage, "/Graph", source_animation="/Actor/Curves",
                             source_parameters=["liveLinkFace:headYaw"], correspondences="/Correspondences",
                             character="/Character/Anim", model_path="", latent_dim=3, n_neighbors=6,
                             n_unlabeled=40, max_iter=60)
    stage.GetRootLayer().Save()
    return path, y


def _written(shot):
    from pxr import Usd

    from usdretarget.usd.rigs import read_parameters

    out = sorted(shot.parent.glob("*_retargeted.usda"))
    assert out, f"no retargeted layer beside {shot}"
    stage = Usd.Stage.Open(str(out[0]))
    track = read_parameters(stage, "/Character/Anim").select(TARGET)
    var_attr = stage.GetPrimAtPath("/Character/Anim").GetAttribute("retarget:variance")
    var = np.array([var_attr.Get(t) for t in track.times])
    return track, var


@pytest.mark.parametrize("family", ["generative", "sgplvm"])
def test_animation_source_retargets_to_the_known_truth(tmp_path, family):
    from usdretarget.graph.runner import run_shot

    shot, y = _write_shot(tmp_path, family)
    run_shot(shot)
    track, var = _written(shot)
    np.testing.assert_array_equal(track.times, np.arange(N_FRAMES))
    seen = np.setdiff1d(np.arange(N_FRAMES), LOST)
    err = np.abs(track.values[seen] - y[seen])
    assert err.mean() < 0.02 and err.max() < 0.1, (family, err.mean(), err.max())
    lost = np.array(LOST)
    # lost tracking: a pose is still written, near the truth (the gap is short); the generative family's
    # posterior variance says it is less certain than its neighbours (the GPLVM's is the target GP's variance
    # at the latent, which does not see the missing source)
    assert np.isfinite(track.values[lost]).all() and np.isfinite(var).all()
    assert np.abs(track.values[lost] - y[lost]).max() < 0.15
    if family == "generative":
        assert var[lost].min() > var[[lost[0] - 1, lost[-1] + 1]].max()


def test_reader_marks_lost_rows_unobserved(tmp_path):
    from pxr import Usd

    from usdretarget_nodes.scene import read_source_parameters
    from usdretarget_nodes.types import source_column_names

    shot, _ = _write_shot(tmp_path, "generative")
    stage = Usd.Stage.Open(str(shot))
    src = read_source_parameters(stage, "/Actor/Curves", extra_parameters=["liveLinkFace:headYaw"])
    assert src.names == SOURCE + ("liveLinkFace:headYaw",) == source_column_names(src)
    np.testing.assert_array_equal(src.times, np.arange(N_FRAMES))
    X, O = src.flatten()
    assert not O[list(LOST)].any() and O[np.setdiff1d(np.arange(N_FRAMES), LOST)].all()
    assert np.isnan(X[list(LOST)]).all()
    w, yaw = _curves()
    np.testing.assert_allclose(X[:10], np.column_stack([w, yaw])[:10], atol=1e-6)
    no_flag = read_source_parameters(stage, "/Actor/Curves", valid_attribute="")
    assert no_flag.valid.all() and no_flag.names == SOURCE


def test_label_on_a_lost_tracking_row_is_refused(tmp_path):
    from pxr import Sdf, Usd

    from usdretarget.graph.runner import run_shot

    shot, _ = _write_shot(tmp_path, "generative")
    stage = Usd.Stage.Open(str(shot))
    stage.GetPrimAtPath("/Correspondences/Label_05").GetAttribute("sourceTime").Set(Sdf.TimeCode(51.0))
    stage.GetRootLayer().Save()
    with pytest.raises(InputError, match=r"Label_05: labelled frame 51 of /Actor/Curves has unobserved parameters"):
        try:
            run_shot(shot)
        except Exception as exc:  # the node's InputError may arrive wrapped in ExecutionError
            cause = exc if isinstance(exc, InputError) else exc.__cause__
            raise cause if isinstance(cause, InputError) else exc
    assert not list(shot.parent.glob("*_retargeted.usda"))


def test_source_inputs_refuse_other_values():
    from usdretarget_nodes.gather import gather_training
    from usdretarget_nodes.types import CharacterSpec

    with pytest.raises(InputError, match=r"/G/C.inputs:markers: expected a MarkerSet or a ParameterSource"):
        gather_training(None, [], np.zeros((3, 3)), CharacterSpec("/A", ("a",)), where="/G/C")
