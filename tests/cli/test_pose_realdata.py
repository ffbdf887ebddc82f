"""``usdretarget pose`` on a real-data shot (python -m usdretarget.realdata; skipped without the face data)."""

from __future__ import annotations

import json

from usdretarget import realdata
from usdretarget.cli import main


def test_pose_on_a_real_data_shot(facedata, tmp_path, capsys):
    out = tmp_path / "S07"
    assert realdata.main([str(out), "--facedata", str(facedata), "--frames", "60", "--labels", "12"]) == 0
    shot = tmp_path / "S07" / "shot.usda"
    capsys.readouterr()
    assert main(["pose", str(shot), "--time", "1010", "--set", "jawOpen=0.6", "--set", "mouthSmileLeft=0.3",
                 "--json"]) == 0
    (pose,) = json.loads(capsys.readouterr().out)["poses"]
    assert pose["values"]["jawOpen"] == 0.6 and pose["values"]["mouthSmileLeft"] == 0.3
    assert len(pose["values"]) == 52
    assert all(-1e-6 <= v <= 1 + 1e-6 for v in pose["values"].values())
    assert pose["capture"] is False  # its graph trains the shared GPLVM: completed from the given values alone
    assert (tmp_path / "S07" / "shot_posing.usda").is_file()
    assert main(["pose", str(shot), "--time", "1010", "--set", "mouthSmile_L=1"]) == 2
    assert "'mouthSmile_L' is not a parameter of the character" in capsys.readouterr().err
