"""``usdretarget new-shot`` (issue 13 item 1): from a capture to a character in three commands
(new-shot, label import, run), on the sample data and on the real data; bad input exits 2 with nothing written."""

from __future__ import annotations

import gzip
import hashlib
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdSkel
from sample_shot import SAMPLE_SHOT

from usdretarget.cli import main
from usdretarget.io.llf import read_live_link_face
from usdretarget.usd import shot_authoring as authoring

#: The sample's labelled frames (time codes of its marker capture) and their poses in /Library/Poses (1..16).
LABEL_TIMES = (6, 15, 25, 35, 49, 61, 71, 85, 101, 113, 125, 141, 151, 167, 181, 191)
RIGID = ("foreheadL", "foreheadR", "templeL", "templeR", "noseBridge")


def _sample_marker_csv(path: Path) -> Path:
    """The sample shot's marker capture (/Actor/Markers, cm) as a marker CSV: frame,time,<name>.x,.y,.z; hidden
    markers as empty fields."""
    stage = Usd.Stage.Open(str(SAMPLE_SHOT / "actor.usda"))
    prim = stage.GetPrimAtPath("/Actor/Markers")
    names = list(prim.GetAttribute("mocap:markerNames").Get())
    pts_attr, valid_attr = UsdGeom.Points(prim).GetPointsAttr(), prim.GetAttribute("primvars:mocap:valid")
    rate = stage.GetTimeCodesPerSecond()
    lines = [",".join(["frame", "time"] + [f"{n}.{a}" for n in names for a in "xyz"])]
    for t in pts_attr.GetTimeSamples():
        pts, ok = np.asarray(pts_attr.Get(t)), np.asarray(valid_attr.Get(t))
        fields = [f"{int(t)}", f"{(t - 1) / rate:.6f}"]  # times as exports print them
        for p, v in zip(pts, ok):
            fields += [f"{c:.5f}" for c in p] if v else ["", "", ""]
        lines.append(",".join(fields))
    path.write_text("\n".join(lines) + "\n")
    return path


def _pairs(path: Path, source_times, pose_times) -> Path:
    path.write_text("source_time,pose_time\n" + "".join(f"{s:g},{p:g}\n" for s, p in zip(source_times, pose_times)))
    return path


def _digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())} if folder.exists() \
        else {}


def _no_temp_left(parent: Path) -> None:
    assert not [p for p in parent.iterdir() if ".new-shot-" in p.name]


@pytest.fixture
def sample(tmp_path):
    """A copy of the sample character and a marker CSV of its capture."""
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copyfile(SAMPLE_SHOT / "character.usda", folder / "character.usda")
    return {"character": folder / "character.usda", "markers": _sample_marker_csv(folder / "actor.csv")}


def _new_shot(out, capture, character, *extra):
    return main(["new-shot", str(out), "--capture", str(capture), "--character", str(character), *map(str, extra)])


# ------------------------------------------------------------------------------------------------ sample data
def test_sample_markers_three_commands(tmp_path, sample):
    char = sample["character"]
    before = char.read_bytes()
    out = tmp_path / "shot"
    assert _new_shot(out, sample["markers"], char, "--units", "cm", "--rigid", *RIGID,
                     "--poses", f"{char}:/Library/Poses", "--previous", f"{char}:/Library/PreviousShot") == 0
    assert char.read_bytes() == before  # the rig is never edited
    shot = out / "shot.usda"
    stage = Usd.Stage.Open(str(shot))
    assert stage.GetTimeCodesPerSecond() == 24 and stage.GetFramesPerSecond() == 24
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (1, 200)
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01 and UsdGeom.GetStageUpAxis(stage) == "Y"
    # the character's SkelAnimation is the one its Skeleton names (the rig file holds three SkelAnimations)
    assert stage.GetRootLayer().customLayerData["usdretarget:newShot"]["character"] == "/Character/Anim"
    types = {p.GetName(): p.GetAttribute("node:type").Get() for p in stage.GetPrimAtPath("/Graph").GetChildren()}
    assert types["ReadMarkers"] == "ReadMarkers" and types["Stabilize"] == "StabilizeHead"
    assert types["Train"] == "FitLinearMap"  # Retargeter()'s family
    ranges = {p.GetName(): str(p.GetRelationship("source").GetTargets()[0])
              for p in stage.GetPrimAtPath("/Correspondences").GetChildren()}
    assert ranges == {"Capture": "/actor/Markers", "Previous": "/Library/Previous", "Poses": "/Library/Poses"}
    assert stage.GetPrimAtPath("/Library/Poses").IsA(UsdSkel.Animation)

    assert main(["label", "import", str(shot), str(_pairs(tmp_path / "pairs.csv", LABEL_TIMES,
                                                           range(1, 17)))]) == 0
    assert main(["run", str(shot)]) == 0
    result = Usd.Stage.Open(str(out / "shot_retargeted.usda"))
    anim = UsdSkel.Animation(result.GetPrimAtPath("/Character/Anim"))
    times = anim.GetBlendShapeWeightsAttr().GetTimeSamples()
    assert times[0] == 1 and times[-1] == 200
    # the sample's own generative graph over the sample shot: the same model on the same data
    ref = tmp_path / "ref"
    shutil.copytree(SAMPLE_SHOT, ref)
    assert main(["run", str(ref / "shot.usda")]) == 0  # the sample's /Graph is the generative family
    ref_stage = Usd.Stage.Open(str(ref / "shot_retargeted.usda"))
    ref_anim = UsdSkel.Animation(ref_stage.GetPrimAtPath("/Character/Anim"))
    W = np.array([anim.GetBlendShapeWeightsAttr().Get(t) for t in times])
    R = np.array([ref_anim.GetBlendShapeWeightsAttr().Get(t) for t in times])
    moving = R.std(0) > 1e-3
    corr = [np.corrcoef(W[:, j], R[:, j])[0, 1] for j in np.flatnonzero(moving)]
    assert np.median(corr) > 0.9


@pytest.mark.parametrize("family,train", [("sgplvm", "TrainSGPLVM"), ("paper", "TrainSGPLVM")])
def test_families(tmp_path, sample, family, train, capsys):
    out = tmp_path / family
    assert _new_shot(out, sample["markers"], sample["character"], "--units", "cm", "--family", family,
                     "--poses", f"{sample['character']}:/Library/Poses") == 0
    stage = Usd.Stage.Open(str(out / "shot.usda"))
    assert stage.GetPrimAtPath("/Graph/Train").GetAttribute("node:type").Get() == train
    assert stage.GetPrimAtPath("/Graph/Normalize").GetAttribute("inputs:perColumnY").Get() is (family == "sgplvm")
    # no rigid markers: no head stabilisation, the markers straight from ReadMarkers
    assert not stage.GetPrimAtPath("/Graph/Stabilize")
    conn = stage.GetPrimAtPath("/Graph/SourceMap").GetAttribute("inputs:markers").GetConnections()
    assert [str(c) for c in conn] == ["/Graph/ReadMarkers.outputs:markers"]
    # check validates the graph as a run would: a new shot has no labels yet, and says so; labelled, it is clean
    assert main(["check", str(out / "shot.usda")]) == 1
    assert "no RetargetLabel prim under /Correspondences" in capsys.readouterr().out
    assert main(["label", "import", str(out / "shot.usda"),
                 str(_pairs(tmp_path / "pairs.csv", LABEL_TIMES, range(1, len(LABEL_TIMES) + 1)))]) == 0
    assert main(["check", str(out / "shot.usda")]) == 0


def test_llf_capture_onto_a_rig_without_animation(tmp_path):
    """A Live Link Face take (curves) onto a rig with no SkelAnimation: one is added in the shot's character
    layer (the rig file unchanged), the graph reads the curves with ReadSourceParameters."""
    rig = tmp_path / "rig.usda"
    st = authoring.create_layer(rig, documentation="rig", meters_per_unit=0.01, time_codes_per_second=24)
    authoring.define_skel_root(st, "/Rig")
    authoring.set_default_prim(st, "/Rig")
    authoring.define_skeleton(st, "/Rig/Skel", ("head",))
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    authoring.define_blend_shape_mesh(st, "/Rig/Face", skeleton="/Rig/Skel", points=tri, face_vertex_counts=[3],
                                      face_vertex_indices=[0, 1, 2],
                                      blend_shapes={"smile": ([0], [[0, 1, 0]]), "blink": ([1], [[0, 0, 1]])})
    authoring.save_layer(st)
    before = rig.read_bytes()
    take = tmp_path / "take.csv"
    from usdretarget.io.llf import EXPECTED_HEADER

    rows = [",".join([f"10:00:01:{2 * i:02d}.000", "61"] + [f"{0.5 + 0.4 * np.sin(i + k):.4f}" for k in range(61)])
            for i in range(20)]
    take.write_text("\n".join([",".join(EXPECTED_HEADER)] + rows) + "\n")
    out = tmp_path / "shot"
    assert _new_shot(out, take, rig) == 0
    assert rig.read_bytes() == before
    stage = Usd.Stage.Open(str(out / "shot.usda"))
    anim = stage.GetPrimAtPath("/Rig/Skel/Anim")
    assert anim.IsA(UsdSkel.Animation)
    assert list(UsdSkel.Animation(anim).GetBlendShapesAttr().Get()) == ["smile", "blink"]
    skel = UsdSkel.BindingAPI(stage.GetPrimAtPath("/Rig/Skel"))
    assert [str(t) for t in skel.GetAnimationSourceRel().GetTargets()] == ["/Rig/Skel/Anim"]
    assert stage.GetTimeCodesPerSecond() == 30  # the take's rate
    assert stage.GetStartTimeCode() == 30 and stage.GetEndTimeCode() == 49  # 00:00:01:00 -> frame 30
    assert stage.GetPrimAtPath("/Graph/ReadSource").GetAttribute("node:type").Get() == "ReadSourceParameters"
    assert not stage.GetPrimAtPath("/Library")  # no poses given: no library layer
    # labels can point at poses later: the source defaults to the capture's curves
    from usdretarget.usd.labels import LabelEditor

    assert LabelEditor(out / "shot.usda")._default_target("source") == "/take/Skel/Anim"


# ------------------------------------------------------------------------------------------------ real data
def test_real_take_onto_the_ict_face_three_commands(facedata, tmp_path):
    """S07-001's ARKit curves (300 rows) onto the ICT face, whose 53 shapes are named differently: 20 labels
    pair frames of the take with ICT poses made from the known ARKit -> ICT map; the run's ICT weights follow
    the truth."""
    from usdretarget.usd.channel_map import arkit_to_ict_map

    lines = gzip.decompress((facedata / "performances" / "S07-001.csv.gz").read_bytes()).decode().splitlines()
    take_path = tmp_path / "S07-001.csv"
    take_path.write_text("\n".join(lines[:301]) + "\n")
    take = read_live_link_face(take_path)
    rig_path = facedata / "rigs" / "ict_facekit_face.usdc"
    rig = Usd.Stage.Open(str(rig_path))
    ict = list(UsdSkel.Animation(rig.GetPrimAtPath("/ICTFace/Skel/Anim")).GetBlendShapesAttr().Get())
    assert not set(ict) & set(take.curve_names) - {"jawOpen", "jawForward", "jawLeft", "jawRight", "mouthClose",
                                                    "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
                                                    "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
                                                    "mouthShrugUpper"}
    truth, _ = arkit_to_ict_map().apply(take.weights, take.curve_names, ict)
    rows = np.linspace(0, 299, 20).round().astype(int)
    poses = tmp_path / "ict_poses.usda"
    st = authoring.create_layer(poses, documentation="ICT poses", meters_per_unit=0.01, time_codes_per_second=30)
    authoring.define_skel_animation(st, "/Poses", ict)
    authoring.set_default_prim(st, "/Poses")
    authoring.write_animation_samples(st, "/Poses", 1.0 + np.arange(20), truth[rows])
    authoring.save_layer(st)

    out = tmp_path / "shot"
    assert _new_shot(out, take_path, rig_path, "--poses", poses) == 0
    shot = out / "shot.usda"
    start = Usd.Stage.Open(str(shot)).GetStartTimeCode()
    assert start == (27 * 60 + 47) * 30 + 24  # 12:27:47:47.169 (FF at 60 fps), the hour left out
    assert main(["label", "import", str(shot), str(_pairs(tmp_path / "pairs.csv", start + rows,
                                                           1 + np.arange(20)))]) == 0
    assert main(["run", str(shot)]) == 0
    result = Usd.Stage.Open(str(out / "shot_retargeted.usda"))
    attr = UsdSkel.Animation(result.GetPrimAtPath("/ICTFace/Skel/Anim")).GetBlendShapeWeightsAttr()
    W = np.array([attr.Get(start + i) for i in range(300)])
    moving = truth.std(0) > 0.02
    corr = np.array([np.corrcoef(W[:, j], truth[:, j])[0, 1] for j in np.flatnonzero(moving)])
    assert moving.sum() >= 10 and np.median(corr) > 0.95 and corr.min() > 0.8
    assert np.sqrt(np.mean((W - truth) ** 2)) < 0.5 * np.sqrt(np.mean((truth - truth.mean(0)) ** 2))


# ------------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("case", ["missing capture", "missing rig", "prim not a SkelAnimation", "no such prim",
                                  "unknown family", "fps zero", "fps nan", "ambiguous rig", "poses not sampled",
                                  "csv without units", "c3d-like fps"])
def test_bad_input_exits_2_nothing_written(tmp_path, sample, case, capsys):
    char, markers = sample["character"], sample["markers"]
    out = tmp_path / "shot"
    args = {"capture": markers, "character": char, "extra": ["--units", "cm"]}
    expect = {
        "missing capture": "capture not found", "missing rig": "character rig not found",
        "prim not a SkelAnimation": "not a SkelAnimation", "no such prim": "no prim /Nope",
        "unknown family": "unknown graph family", "fps zero": "--fps must be", "fps nan": "--fps must be",
        "ambiguous rig": "several SkelAnimations", "poses not sampled": "no time-sampled blendShapeWeights",
        "csv without units": "pass --units", "c3d-like fps": "differs from the file's capture rate",
    }[case]
    if case == "missing capture":
        args["capture"] = tmp_path / "nope.csv"
    elif case == "missing rig":
        args["character"] = tmp_path / "nope.usda"
    elif case == "prim not a SkelAnimation":
        args["character"] = f"{char}:/Character/Face"
    elif case == "no such prim":
        args["character"] = f"{char}:/Nope"
    elif case == "unknown family":
        args["extra"] += ["--family", "magic"]
    elif case == "fps zero":
        args["extra"] += ["--fps", "0"]
    elif case == "fps nan":
        args["extra"] += ["--fps", "nan"]
    elif case == "ambiguous rig":
        from pxr import Sdf

        layer = Sdf.Layer.OpenAsAnonymous(str(char))
        skel = layer.GetPrimAtPath(Sdf.Path("/Character/Skel"))
        skel.RemoveProperty(skel.properties["skel:animationSource"])
        layer.Export(str(tmp_path / "ambiguous.usda"))
        args["character"] = tmp_path / "ambiguous.usda"
    elif case == "poses not sampled":
        args["extra"] += ["--poses", f"{char}:/Character/Anim"]
    elif case == "csv without units":
        args["extra"] = []
    elif case == "c3d-like fps":
        from usdretarget.io.trc import write_trc
        from usdretarget.io.capture import MarkerCapture

        cap = MarkerCapture(names=("a", "b"), points=np.ones((4, 2, 3)), valid=np.ones((4, 2), bool),
                            frames=np.arange(1, 5), rate=120.0, units="mm", meters_per_unit=0.001,
                            source=tmp_path / "c.trc")
        write_trc(tmp_path / "c.trc", cap)
        args["capture"], args["extra"] = tmp_path / "c.trc", ["--fps", "24"]
    assert _new_shot(out, args["capture"], args["character"], *args["extra"]) == 2
    assert expect in capsys.readouterr().err
    assert not out.exists()
    _no_temp_left(tmp_path)


def test_existing_shot_needs_force_and_user_files_are_never_replaced(tmp_path, sample):
    char, markers = sample["character"], sample["markers"]
    out = tmp_path / "shot"
    assert _new_shot(out, markers, char, "--units", "cm") == 0
    (out / "notes.txt").write_text("mine")
    first = _digest(out)
    assert _new_shot(out, markers, char, "--units", "cm", "--family", "paper") == 2  # holds a shot
    assert _digest(out) == first
    assert _new_shot(out, markers, char, "--units", "cm", "--family", "paper", "--force") == 0
    stage = Usd.Stage.Open(str(out / "shot.usda"))
    assert stage.GetPrimAtPath("/Graph/Train").GetAttribute("node:type").Get() == "TrainSGPLVM"
    assert (out / "notes.txt").read_text() == "mine"
    # a file of the same name that new-shot did not write is never replaced, --force or not
    user = tmp_path / "user"
    user.mkdir()
    st = Usd.Stage.CreateNew(str(user / "graph.usda"))
    st.GetRootLayer().Save()
    mine = _digest(user)
    for extra in ([], ["--force"]):
        assert _new_shot(user, markers, char, "--units", "cm", *extra) == 2
        assert _digest(user) == mine
    os.chmod(out / "graph.usda", 0o444)
    try:
        assert _new_shot(out, markers, char, "--units", "cm", "--force") == 2  # read-only: refused
    finally:
        os.chmod(out / "graph.usda", 0o644)
    _no_temp_left(tmp_path)
