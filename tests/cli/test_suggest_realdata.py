"""``usdretarget suggest`` on a real-data shot (skipped without ../shared/facedata): the suggested frames are
unlabelled frames that ``label add`` accepts, also with head motion (stabilised) and occlusions."""

from __future__ import annotations

import json

import pytest

from usdretarget.cli import main


def _suggest(shot, capsys, count):
    capsys.readouterr()
    assert main(["suggest", str(shot), "--count", str(count), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("hard", [False, True])
def test_suggest_on_a_real_shot(facedata, tmp_path, monkeypatch, capsys, hard):
    from usdretarget.realdata import build_real_shot
    from usdretarget.usd.labels import list_labels, open_shot

    extra = dict(n_rigid=6, head_rotation_deg=4.0, head_translation_m=0.02, occlusion_rate_hz=0.3) if hard else {}
    shot = build_real_shot(tmp_path / "real", facedata=facedata, n_labels=10, performance=slice(0, 60), **extra)
    monkeypatch.chdir(shot.folder)
    out = _suggest(shot.shot, capsys, 10)
    times = [f["sourceTime"] for f in out["frames"]]
    labelled = {r.source_time for r in list_labels(open_shot(shot.shot))}
    assert out["labels"] == 10 and len(set(times)) == 10 and not set(times) & labelled
    # every suggestion can be labelled as printed: the first one becomes a label
    assert main(["label", "add", str(shot.shot), "--source-time", f"{times[0]:g}", "--pose-time", "1"]) == 0
    again = _suggest(shot.shot, capsys, 10)
    assert again["labels"] == 11 and times[0] not in [f["sourceTime"] for f in again["frames"]]
