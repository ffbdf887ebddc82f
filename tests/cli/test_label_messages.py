"""Label messages (issue 13 item 6): off-frame times suggest ``--snap`` (which rounds them), ``label import``
reports every bad line at once, messages speak of curves for an animation source and of markers for a marker set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pxr import Usd

from usdretarget.cli import main
from usdretarget.io.llf import EXPECTED_HEADER
from usdretarget.usd.labels import LabelEditor, labels_layer_path


def _csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_off_frame_time_suggests_snap_and_snap_rounds(shot, capsys):
    assert main(["label", "add", str(shot), "--source-time", "16.4", "--pose-time", "1"]) == 2
    err = capsys.readouterr().err
    assert "source time 16.4 is not a frame of /Actor/Markers (nearest 16); --snap rounds" in err
    assert not labels_layer_path(shot).exists()
    assert main(["label", "add", str(shot), "--source-time", "16.4", "--pose-time", "1.3", "--snap"]) == 0
    rec = [r for r in LabelEditor(shot, writable=False).labels() if r.in_labels_layer]
    assert [(r.source_time, r.pose_time) for r in rec] == [(16.0, 1.0)]


def test_import_reports_every_bad_line_at_once(shot, tmp_path, capsys):
    pairs = _csv(tmp_path / "pairs.csv", "source_time,pose_time\n"
                 "16,1\n"          # fine
                 "x,2\n"           # line 3: not a number
                 "17.5,2\n"        # line 4: off-frame
                 "999,3\n"         # line 5: outside the capture
                 "18,4,5\n")       # line 6: field count
    assert main(["label", "import", str(shot), str(pairs)]) == 2
    err = capsys.readouterr().err
    assert "4 bad line(s), nothing imported" in err
    for line, what in ((3, "must be numbers"), (4, "not a frame of /Actor/Markers"), (5, "outside /Actor/Markers"),
                       (6, "3 fields, expected 2")):
        assert f"pairs.csv: line {line}: " in err and what in err
    assert "line 2:" not in err
    assert not labels_layer_path(shot).exists()  # all or nothing
    fixed = _csv(tmp_path / "fixed.csv", "source_time,pose_time\n16,1\n17.5,2\n")
    assert main(["label", "import", str(shot), str(fixed)]) == 2
    assert "--snap" in capsys.readouterr().err
    assert main(["label", "import", str(shot), str(fixed), "--snap"]) == 0
    times = sorted(r.source_time for r in LabelEditor(shot, writable=False).labels() if r.in_labels_layer)
    assert times == [16.0, 17.0]  # 17.5 -> the nearest frame (a tie goes to the earlier one)


def _take_shot(tmp_path: Path, *extra: str) -> Path:
    from sample_shot import SAMPLE_SHOT

    rows = [",".join([f"00:00:00:{2 * i:02d}.000", "61"] + [f"{0.3 + 0.2 * np.sin(i + k):.4f}" for k in range(61)])
            for i in range(10)]
    rows[4] = "00:00:00:08.000,0"  # tracking lost at the fifth row
    take = tmp_path / "take.csv"
    take.write_text("\n".join([",".join(EXPECTED_HEADER)] + rows) + "\n")
    out = tmp_path / "shot"
    assert main(["new-shot", str(out), "--capture", str(take), "--character",
                 str(SAMPLE_SHOT / "character.usda"), "--poses", f"{SAMPLE_SHOT / 'character.usda'}:/Library/Poses",
                 *extra]) == 0
    return out / "shot.usda"


def test_messages_speak_of_curves_for_an_animation_source(tmp_path, capsys):
    shot = _take_shot(tmp_path)
    # no --source / --pose-anim: the defaults the new shot recorded (its capture's curves, its pose library)
    assert main(["label", "add", str(shot), "--source-time", "40", "--pose-time", "1"]) == 2
    err = capsys.readouterr().err
    assert "outside /take/Skel/Anim's animation (curves at time codes 0..9)" in err and "marker" not in err
    assert main(["label", "add", str(shot), "--source-time", "4", "--pose-time", "1"]) == 2
    err = capsys.readouterr().err
    assert "no data at frame 4 (no curves: retarget:valid is false" in err and "marker" not in err
    assert main(["label", "add", str(shot), "--source-time", "3", "--pose-time", "99"]) == 2
    # the 24 fps pose library keeps its own time codes in the 30 fps shot (poses 1..16 at 1..16)
    assert "outside /Library/Poses's animation (poses at time codes 1..16)" in capsys.readouterr().err
    assert main(["label", "add", str(shot), "--source-time", "3", "--pose-time", "1"]) == 0
    [rec] = LabelEditor(shot, writable=False).labels()
    assert (rec.source, rec.pose_animation) == ("/take/Skel/Anim", "/Library/Poses")


def test_times_usda_cannot_hold_are_refused(tmp_path, capsys):
    # USD's text format writes timecode values with six significant digits: 1000003 would be saved as 1e+06
    shot = _take_shot(tmp_path, "--start", "1000000")
    assert Usd.Stage.Open(str(shot)).GetStartTimeCode() == 1000000
    assert main(["label", "add", str(shot), "--source-time", "1000003", "--pose-time", "1"]) == 2
    assert "six significant digits" in capsys.readouterr().err
    assert not labels_layer_path(shot).exists()
