"""The region-model benchmark: its pieces on small inputs, a clean skip without data, a tiny real-data run."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import facedata_protocol as fp  # noqa: E402
import regions as bench  # noqa: E402


def test_upper_lower_by_name():
    names = ("eyeBlinkLeft", "jawOpen", "browInnerUp", "mouthClose", "tongueOut", "cheekPuff")
    assert bench.upper_lower_by_name(names) == [["eyeBlinkLeft", "browInnerUp"],
                                                ["jawOpen", "mouthClose", "tongueOut", "cheekPuff"]]


def test_summary_pairs_each_region_method_with_whole():
    cells = {"whole": {m: [0.2, 0.3, 0.4] for m in bench.METRICS},
             "upper_lower": {m: [0.1, 0.3, 0.5] for m in bench.METRICS}}
    summ = bench.summarise({"T": {"10": cells}})
    row = summ["T"]["10"]
    assert "vs_whole" not in row["whole"]["rms"]
    vw = row["upper_lower"]["rms"]["vs_whole"]
    assert vw["ratio"] == pytest.approx(0.9 / 0.9) and vw["wins"] == 1 and vw["n"] == 3
    md = bench.markdown(summ)
    assert "| 10 | upper_lower | 0.3000 ± 0.1155 (×1.000 1/3" in md and "| 10 | whole | 0.3000 ± 0.0577 |" in md


def test_skips_cleanly_without_the_data(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(tmp_path / "nothing"))
    out = tmp_path / "r.json"
    assert bench.main(["--out", str(out)]) == 0
    assert "regions benchmark skipped" in capsys.readouterr().out and not out.exists()


def test_bad_arguments_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        bench.main(["--methods", "whole,halves"])
    assert e.value.code == 2 and "unknown method 'halves'" in capsys.readouterr().err


def test_tiny_real_data_run(facedata, tmp_path, monkeypatch):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(facedata))
    monkeypatch.setattr(fp, "CACHE_DIR", tmp_path / "cache")
    out = tmp_path / "regions.json"
    rc = bench.main(["--takes", "facial", "--draws", "2", "--labels", "8", "--max-frames", "150",
                     "--n-unlabeled", "30", "--out", str(out)])
    assert rc == 0
    d = json.loads(out.read_text())
    for m in bench.METHODS:
        cell = d["raw"]["facial"]["8"][m]
        assert all(len(cell[k]) == 2 and all(0.0 < v < 0.5 for v in cell[k]) for k in bench.METRICS)
    s = d["summary"]["facial"]["8"]["upper_lower"]["occluded"]["vs_whole"]
    assert s["n"] == 2 and np.isfinite(s["ratio"])
    named = d["regions"]["facial"]["upper_lower_names"]["8"]
    assert len(named) == 2 and "browInnerUp" in named[0]["params"] and "jawOpen" in named[1]["params"]
    assert sum(r["n_markers"] for r in named) > 108  # the two bands overlap
    assert out.with_suffix(".md").read_text().count("| 8 |") == 4


def test_merge_joins_runs_of_different_takes(tmp_path):
    cells = {m: {k: [0.1, 0.2] for k in bench.METRICS} for m in ("whole", "auto")}
    for take in ("A", "B"):
        (tmp_path / f"{take}.json").write_text(json.dumps(
            {"protocol": {"takes": take}, "raw": {take: {"10": cells}}, "regions": {take: {"auto": {"10": []}}},
             "timing": {"auto": {"fit_s": 1.0, "predict_s": 0.5}}}))
    out = tmp_path / "all.json"
    assert bench.main(["--merge", str(tmp_path / "A.json"), str(tmp_path / "B.json"), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert sorted(d["summary"]) == ["A", "B"] and sorted(d["regions"]) == ["A", "B"]
    assert d["summary"]["B"]["10"]["auto"]["rms"]["vs_whole"]["ratio"] == pytest.approx(1.0)
    assert out.with_suffix(".md").read_text().count("**regions ·") == 2
