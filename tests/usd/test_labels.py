"""Label authoring in a layer of its own: composition, validation, removal, CSV import; user files untouched."""

from __future__ import annotations

import hashlib

import pytest
from pxr import Sdf

from usdretarget.errors import InputError
from usdretarget.usd.labels import LabelEditor, labels_layer_path, list_labels, open_shot

from labels_shot import make_shot  # tests/usd helper (rootdir-relative import)


def _digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.glob("*.usda") if "_labels" not in p.name}


@pytest.fixture
def shot(tmp_path):
    path = make_shot(tmp_path / "shot")
    yield path
    # whatever a test did, the animator's layers are byte-identical to what make_shot wrote
    fresh = make_shot(tmp_path / "fresh")
    assert _digests(path.parent) == _digests(fresh.parent)


def test_labels_layer_path():
    assert labels_layer_path("/a/b/shot.usda").name == "shot_labels.usda"
    assert labels_layer_path("seq010.shot.usdc").name == "seq010_labels.usda"


def test_add_composes_over_the_shot_with_inferred_targets(shot):
    editor = LabelEditor(shot)
    assert [r.path for r in editor.labels()] == ["/Correspondences/Label_01", "/Correspondences/Label_02"]
    path = editor.add(42, 3)
    assert path == "/Correspondences/Label_03"
    assert not labels_layer_path(shot).exists()  # nothing on disk before save
    assert editor.save() == labels_layer_path(shot)
    stage = open_shot(shot)
    records = {r.path: r for r in list_labels(stage, labels_layer=Sdf.Layer.FindOrOpen(str(labels_layer_path(shot))))}
    new = records["/Correspondences/Label_03"]
    assert (new.source, new.source_time, new.pose_animation, new.pose_time) == ("/Actor/Markers", 42.0, "/Library/Poses", 3.0)
    assert new.in_labels_layer and not records["/Correspondences/Label_01"].in_labels_layer
    assert stage.GetPrimAtPath("/Correspondences").GetTypeName() == "Scope"
    layer = Sdf.Layer.OpenAsAnonymous(str(labels_layer_path(shot)))
    assert layer.timeCodesPerSecond == 24.0 and layer.customLayerData["usdretarget:labelsFor"] == "shot.usda"
    # without the labels layer the shot is unchanged
    assert len(list_labels(open_shot(shot, labels=False))) == 2


def test_second_editor_sees_saved_labels_and_numbering_continues(shot):
    e = LabelEditor(shot)
    e.add(30, 4)
    e.save()
    e2 = LabelEditor(shot)
    assert e2.add(31, 5) == "/Correspondences/Label_04"
    e2.save()
    assert len(LabelEditor(shot).labels()) == 4


def test_validation_errors(shot):
    e = LabelEditor(shot)
    with pytest.raises(InputError, match="no prim /Nope"):
        e.add(10, 1, source="/Nope")
    with pytest.raises(InputError, match="not a SkelAnimation"):
        e.add(10, 1, pose_animation="/Actor/Markers")
    with pytest.raises(InputError, match="outside /Actor/Markers's animation"):
        e.add(99, 1)
    with pytest.raises(InputError, match="outside /Library/Poses's animation"):
        e.add(10, 9)
    with pytest.raises(InputError, match="not an absolute prim path"):
        e.add(10, 1, source="Actor/Markers")
    with pytest.raises(InputError, match="already labels /Actor/Markers at time 5"):
        e.add(5, 3)
    with pytest.raises(InputError, match="already exists"):
        e.add(11, 1, name="Label_01")
    assert not e.changed


def test_replace_and_remove(shot):
    e = LabelEditor(shot)
    e.add(5, 4, replace=True)  # replaces the animator's Label_01 (deactivated, not edited)
    e.save()
    recs = LabelEditor(shot).labels()
    assert [(r.source_time, r.pose_time) for r in recs] == [(5.0, 4.0), (20.0, 2.0)]
    e = LabelEditor(shot)
    assert e.remove(["Label_03"]) == ["/Correspondences/Label_03"]
    assert e.remove(source_time=20) == ["/Correspondences/Label_02"]
    e.save()
    assert LabelEditor(shot).labels() == []
    text = labels_layer_path(shot).read_text()
    assert "Label_03" not in text and text.count("active = false") == 2
    e = LabelEditor(shot)
    with pytest.raises(InputError, match="no label named 'Label_09'"):
        e.remove(["Label_09"])
    with pytest.raises(InputError, match="no label at source time 7"):
        e.remove(source_time=7)
    with pytest.raises(InputError, match="name the label"):
        e.remove([])


def test_import_csv_all_or_nothing(shot, tmp_path):
    good = tmp_path / "pairs.csv"
    good.write_text("source_time,pose_time,name\n10,1,Smile\n12,2,\n")
    e = LabelEditor(shot)
    assert e.import_csv(good) == ["/Correspondences/Smile", "/Correspondences/Label_03"]
    e.save()
    bad = tmp_path / "bad.csv"
    bad.write_text("source_time,pose_time\n14,1\n15,x\n")
    e = LabelEditor(shot)
    with pytest.raises(InputError, match=r"bad.csv: line 3: source_time and pose_time must be numbers"):
        e.import_csv(bad)
    assert len(e.labels()) == 4  # the good first row was rolled back too
    for text, match in [
        ("", "empty file"),
        ("time,pose\n1,2\n", "missing source_time, pose_time"),
        ("source_time,pose_time\n", "no label rows"),
        ("source_time,pose_time\n1,2,3\n", "line 2: 3 fields"),
        ("source_time,pose_time,source\n16,1,/Nope\n", "line 2: .*no prim /Nope"),
    ]:
        bad.write_text(text)
        with pytest.raises(InputError, match=match):
            e.import_csv(bad)
    with pytest.raises(InputError, match="file not found"):
        e.import_csv(tmp_path / "missing.csv")


def test_labels_sublayered_by_the_td_are_not_added_twice(shot):
    e = LabelEditor(shot)
    e.add(30, 4)
    e.save()
    # a TD copy of the shot whose root sublayers the labels layer first
    td = shot.with_name("td_shot.usda")
    layer = Sdf.Layer.CreateNew(str(td))
    layer.timeCodesPerSecond = 24
    layer.subLayerPaths = ["./shot_labels.usda", "./correspondences.usda", "./data.usda"]
    layer.Save()
    stage = open_shot(td, labels=labels_layer_path(shot))
    assert stage.GetSessionLayer().subLayerPaths == [] or len(stage.GetSessionLayer().subLayerPaths) == 0
    assert len(list_labels(stage)) == 3
    td.unlink()


def test_new_labels_without_existing_ones_need_targets(tmp_path):
    from pxr import Usd

    shot = tmp_path / "empty.usda"
    stage = Usd.Stage.CreateNew(str(shot))
    stage.DefinePrim("/Actor/Markers", "Points")
    stage.GetRootLayer().Save()
    e = LabelEditor(shot)
    with pytest.raises(InputError, match="pass --source"):
        e.add(1, 1)
    with pytest.raises(InputError, match="pass --pose-anim"):
        e.add(1, 1, source="/Actor/Markers")
    with pytest.raises(InputError, match="not found"):
        LabelEditor(tmp_path / "missing.usda")


def test_add_labels_layer_to_an_open_stage(shot):
    from pxr import Usd

    from usdretarget.usd.labels import add_labels_layer

    stage = Usd.Stage.Open(str(shot))
    assert add_labels_layer(stage) is None  # no labels layer yet
    e = LabelEditor(shot)
    e.add(30, 4)
    e.save()
    assert add_labels_layer(stage) == labels_layer_path(shot)
    assert len(list_labels(stage)) == 3
    assert add_labels_layer(stage) is None  # not twice
    with pytest.raises(InputError, match="labels layer not found"):
        add_labels_layer(stage, labels=shot.with_name("nope.usda"))


def test_source_time_must_be_a_frame_with_every_marker_seen(tmp_path):
    shot = make_shot(tmp_path / "occ", hide_b_at=12)
    e = LabelEditor(shot)
    with pytest.raises(InputError, match="time 10.5 is not a frame of /Actor/Markers \\(nearest 10\\)"):
        e.add(10.5, 1)
    with pytest.raises(InputError, match="frame 12 of /Actor/Markers has occluded markers b"):
        e.add(12, 1)
    with pytest.raises(InputError, match="time 1.5 is not a frame of /Library/Poses"):
        e.add(13, 1.5)
    assert e.add(13, 1) == "/Correspondences/Label_03"


def test_label_on_an_imported_take_refuses_lost_tracking_rows(tmp_path):
    """ARKit curves as the source ("mocap"): a frame where Live Link lost tracking cannot be labelled."""
    from pxr import Usd

    from usdretarget.io.llf import EXPECTED_HEADER, read_live_link_face
    from usdretarget.usd.capture_layers import write_live_link_take

    rows = [",".join(EXPECTED_HEADER)]
    for i in range(6):
        tc = f"10:00:00:{2 * i:02d}.000"
        rows.append(f"{tc},0" if i == 3 else ",".join([tc, "61"] + ["0.5"] * 61))
    (tmp_path / "take.csv").write_text("\n".join(rows) + "\n")
    write_live_link_take(read_live_link_face(tmp_path / "take.csv"), tmp_path / "take.usda", start=1)
    shot = tmp_path / "shot.usda"
    stage = Usd.Stage.CreateNew(str(shot))
    stage.SetTimeCodesPerSecond(30)
    stage.GetRootLayer().subLayerPaths = ["./take.usda"]
    stage.GetRootLayer().Save()
    e = LabelEditor(shot)
    with pytest.raises(InputError, match="no data at frame 4 .*tracking was lost"):
        e.add(4, 1, source="/take/Skel/Anim", pose_animation="/take/Skel/Anim")
    assert e.add(5, 1, source="/take/Skel/Anim", pose_animation="/take/Skel/Anim") == "/Correspondences/Label_01"


def test_authored_labels_reach_the_correspondence_reader(shot):
    """What the graph reads (usd.correspondences) sees the labels layer's additions and removals."""
    from usdretarget.usd.correspondences import read_correspondences

    e = LabelEditor(shot)
    e.add(30, 4)
    e.remove(["Label_01"])
    e.save()
    corr = read_correspondences(open_shot(shot), "/Correspondences")
    got = sorted((lab.path, lab.source_path, lab.source_time, lab.pose_animation_path, lab.pose_time) for lab in corr.labels)
    assert got == [
        ("/Correspondences/Label_02", "/Actor/Markers", 20.0, "/Library/Poses", 2.0),
        ("/Correspondences/Label_03", "/Actor/Markers", 30.0, "/Library/Poses", 4.0),
    ]
