"""End to end: build the sample shot, run its graph (the generative default, what ``usdretarget demo`` runs)
through the CLI, compare with the golden layer, check the user layers are untouched, and deform the character
with UsdSkel and with numpy at three times. The paper graph (``paper_graph.usda``) keeps its own golden layer."""

import hashlib
import os
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdSkel, Vt

from usdretarget.cli import main

GOLDEN_DIR = Path(__file__).resolve().parents[1] / "golden"
GOLDEN = GOLDEN_DIR / "demo" / "shot_retarget.usda"
PAPER_GOLDEN = GOLDEN_DIR / "paper" / "shot_retarget.usda"
USER_LAYERS = ("shot.usda", "graph.usda", "paper_graph.usda", "correspondences.usda", "actor.usda",
               "character.usda")


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    from usdretarget.sample_stages.generate import generate

    folder = tmp_path_factory.mktemp("e2e") / "shot"
    shot = generate(folder)
    before = {n: sha(folder / n) for n in USER_LAYERS}
    code = main(["-q", "run", str(shot), "--no-progress"])
    return folder, shot, before, code


@pytest.fixture(scope="module")
def ran_paper(tmp_path_factory):
    """The sample shot through its paper graph: ``run shot.usda --graph paper_graph.usda``."""
    from usdretarget.sample_stages.generate import PAPER_GRAPH_FILE, generate

    folder = tmp_path_factory.mktemp("e2e_paper") / "shot"
    shot = generate(folder)
    code = main(["-q", "run", str(shot), "--no-progress", "--graph", str(folder / PAPER_GRAPH_FILE)])
    assert code == 0
    return folder


def test_cli_exit_code_and_outputs(ran):
    folder, shot, _before, code = ran
    assert code == 0
    assert (folder / "shot_retargeted.usda").is_file() and (folder / "shot_retarget.usdc").is_file()
    root = Sdf.Layer.FindOrOpen(str(folder / "shot_retargeted.usda"))
    assert list(root.subLayerPaths) == ["./shot_retarget.usdc", "./shot.usda"]
    assert root.customLayerData["usdretarget:graph"] == "/Graph"
    # the shot's own graph is the generative family, Retargeter()'s default
    model = Sdf.Layer.FindOrOpen(str(folder / "shot_model.usdc"))
    assert model is not None and "FitBlend" in model.ExportToString()  # the model layer holds the blend


def test_user_layers_byte_identical(ran):
    folder, _shot, before, _code = ran
    assert {n: sha(folder / n) for n in USER_LAYERS} == before


def _check_golden(generated_path: Path, golden: Path) -> None:
    from usdretarget.usd.diff import diff_layers

    generated = Sdf.Layer.OpenAsAnonymous(str(generated_path))
    if os.environ.get("UPDATE_BASELINES"):
        golden.parent.mkdir(parents=True, exist_ok=True)
        text = generated.ExportToString()
        golden.write_text(text)
        pytest.skip(f"UPDATE_BASELINES set: wrote {golden}")
    assert golden.is_file(), f"{golden} missing: run with UPDATE_BASELINES=1 and commit it"
    # tolerances: 1e-3 in weights (0..1), degrees (0..30) and cm, plus 1e-6 relative: runs here reproduce the
    # golden to 1e-9; the margin absorbs BLAS rounding on other CPUs, and any change of behaviour exceeds it
    # (regenerate with UPDATE_BASELINES=1 after a deliberate change, and say so in the commit)
    diffs = diff_layers(generated, Sdf.Layer.FindOrOpen(str(golden)), rtol=1e-6, atol=1e-3,
                        ignore_keys=("usdretarget:*",))
    assert not diffs, "\n".join(str(d) for d in diffs[:20])


def test_generated_layer_matches_golden(ran):
    _check_golden(ran[0] / "shot_retarget.usdc", GOLDEN)


def test_demo_command_runs_the_generative_default_and_matches_the_golden(tmp_path):
    """``usdretarget demo`` copies the committed sample (both graph files) and runs its /Graph: the golden layer."""
    dest = tmp_path / "demo"
    assert main(["-q", "demo", str(dest), "--no-progress"]) == 0
    assert (dest / "paper_graph.usda").is_file() and not (dest / "shot_paper_model.usdc").exists()
    root = Sdf.Layer.FindOrOpen(str(dest / "shot_retargeted.usda"))
    assert root.customLayerData["usdretarget:graph"] == "/Graph"
    assert "FitBlend" in Sdf.Layer.FindOrOpen(str(dest / "shot_model.usdc")).ExportToString()
    _check_golden(dest / "shot_retarget.usdc", GOLDEN)


def test_paper_graph_layer_matches_its_golden(ran_paper):
    root = Sdf.Layer.FindOrOpen(str(ran_paper / "shot_retargeted.usda"))
    assert root.customLayerData["usdretarget:graph"] == "/PaperGraph"
    model = Sdf.Layer.FindOrOpen(str(ran_paper / "shot_paper_model.usdc"))
    assert model is not None and "TrainSGPLVM" in model.ExportToString()
    _check_golden(ran_paper / "shot_retarget.usdc", PAPER_GOLDEN)


def test_output_has_animation_variance_stddev_and_cleaned_markers(ran):
    stage = Usd.Stage.Open(str(ran[0] / "shot_retargeted.usda"))
    anim = stage.GetPrimAtPath("/Character/Anim")
    w = anim.GetAttribute("blendShapeWeights")
    assert len(w.GetTimeSamples()) == 200
    assert len(anim.GetAttribute("jawRotate").GetTimeSamples()) == 200
    var = anim.GetAttribute("retarget:variance")
    std = anim.GetAttribute("retarget:stddev")
    assert len(var.GetTimeSamples()) == 200 and all(var.Get(t) > 0 for t in (1, 100, 200))
    assert len(std.Get(50)) == 13 and list(std.GetCustomDataByKey("names"))[-1] == "jawRotate"
    cleaned = stage.GetPrimAtPath("/Actor/MarkersCleaned")
    assert cleaned and len(cleaned.GetAttribute("points").Get(105)) == 26
    # the jaw (degrees) follows the actor's jaw: compare with the ground truth of the sample generator
    from usdretarget.sample_stages import face

    truth = face.character_response(face.scripted_weights(200))[:, -1]
    jaw = np.array([anim.GetAttribute("jawRotate").Get(t) for t in range(1, 201)])
    assert np.sqrt(np.mean((jaw - truth) ** 2)) < 5.0  # degrees, over a 0..27 degree range


def _usdskel_points(stage, time):
    """Deformed points of /Character/Face by UsdSkel at ``time`` (weights through the skel cache and mapper)."""
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    cache.Populate(root, Usd.TraverseInstanceProxies())
    mesh = stage.GetPrimAtPath("/Character/Face")
    skinning = cache.GetSkinningQuery(mesh)
    skel_query = cache.GetSkelQuery(UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skel")))
    anim_weights = skel_query.GetAnimQuery().ComputeBlendShapeWeights(Usd.TimeCode(time))
    weights = skinning.GetBlendShapeMapper().Remap(anim_weights)  # anim order -> the mesh's skel:blendShapes
    assert len(weights) == len(skinning.GetBlendShapeOrder())
    query = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(mesh))
    sub_w, shape_idx, sub_idx = query.ComputeSubShapeWeights(weights)
    pts = mesh.GetAttribute("points").Get(Usd.TimeCode(time))
    assert query.ComputeDeformedPoints(sub_w, shape_idx, sub_idx, query.ComputeBlendShapePointIndices(),
                                       query.ComputeSubShapePointOffsets(), pts)
    return np.asarray(pts, dtype=np.float64), np.asarray(anim_weights, dtype=np.float64)


@pytest.mark.parametrize("time", [30.0, 101.0, 185.0])
def test_usdskel_deformation_matches_numpy_deformer(ran, time):
    from usdretarget.usd.rigs import deform, read_blendshape_rig

    stage = Usd.Stage.Open(str(ran[0] / "shot_retargeted.usda"))
    usd_points, anim_weights = _usdskel_points(stage, time)
    rig = read_blendshape_rig(stage, "/Character")
    names = stage.GetPrimAtPath("/Character/Anim").GetAttribute("blendShapes").Get()
    ours = deform(rig, rig.weights_from(list(names), anim_weights))
    np.testing.assert_allclose(ours, usd_points, rtol=0, atol=1e-4)
    assert np.abs(ours - rig.neutral).max() > 0.05  # the face really moves at these times


def test_sample_and_output_pass_usdretarget_check(ran, capsys):
    folder = ran[0]
    own = [n for n in USER_LAYERS if n != "paper_graph.usda"]  # its model layer is written by its own run
    for name in own + ["shot_retargeted.usda", "shot_retarget.usdc", "shot_model.usdc"]:
        assert main(["-q", "check", str(folder / name)]) == 0, capsys.readouterr()


def test_paper_graph_and_its_output_pass_usdretarget_check(ran_paper, capsys):
    # (not shot_retargeted.usda: it composes the shot's own /Graph, whose model layer this run did not write)
    for name in ("paper_graph.usda", "shot_retarget.usdc", "shot_paper_model.usdc"):
        assert main(["-q", "check", str(ran_paper / name)]) == 0, capsys.readouterr()
