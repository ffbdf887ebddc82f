"""benchmarks/suggest.py: its summary and table on known numbers, the clean skip without data, a tiny real run."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
sys.path.insert(0, str(BENCH))

import suggest as bench  # noqa: E402


def test_summary_compares_with_random_at_n_and_2n():
    rms = {"T": {"random": {"5": [0.3, 0.32], "10": [0.2, 0.22], "20": [0.15, 0.17]},
                 "variance": {"5": [0.25, 0.28], "10": [0.14, 0.17], "20": [0.12, 0.13]}}}
    summ = bench.summarise(rms)
    v10 = summ["T"]["variance"]["10"]
    assert v10["mean"] == pytest.approx(0.155)
    assert v10["vs_random"]["ratio"] == pytest.approx(0.155 / 0.21) and v10["vs_random"]["wins"] == 2
    assert v10["vs_random_2n"]["ratio"] == pytest.approx(0.155 / 0.16)
    assert "vs_random_2n" not in summ["T"]["variance"]["20"]  # no random 40
    md = bench.markdown(summ)
    assert "| N | random | variance |" in md and "| 10 | 0.2100 ± 0.0100 | 0.1550 ± 0.0150 (×0.74, 2/2) |" in md
    assert "suggested 10 0.1550 vs random 20 0.1600 — target met" in md


def test_skips_cleanly_without_the_data(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(tmp_path))  # no MANIFEST.md there
    assert bench.main(["--out", str(tmp_path / "s.json")]) == 0
    assert "skipped" in capsys.readouterr().out and not (tmp_path / "s.json").exists()


def test_bad_options_are_refused(tmp_path):
    with pytest.raises(SystemExit):
        bench.main(["--methods", "oracle", "--out", str(tmp_path / "s.json")])
    with pytest.raises(SystemExit):
        bench.main(["--labels", "2", "--out", str(tmp_path / "s.json")])


def test_tiny_real_run(facedata, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("USDRETARGET_FACEDATA", str(facedata))
    out = tmp_path / "suggest.json"
    assert bench.main(["--draws", "1", "--takes", "S07-001", "--labels", "5", "--max-frames", "300",
                       "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    cells = d["rms"]["S07-001"]
    assert set(cells) == {"random", "variance"} and all(np.isfinite(cells[m]["5"][0]) for m in cells)
    assert d["protocol"]["pool"] == "alex_rom_3" and out.with_suffix(".md").is_file()
