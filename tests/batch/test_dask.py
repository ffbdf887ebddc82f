"""--scheduler: the same batch on a Dask cluster (a LocalCluster of 2 worker processes) writes the same layers as
the local pool, in the dependency order; without the distributed extra the command exits 2 naming it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from usdretarget.batch import run_batch
from usdretarget.cli import main
from usdretarget.sample_stages import shared_model
from usdretarget.usd.diff import diff_layers


def test_dask_cluster_matches_local_run(tmp_path):
    distributed = pytest.importorskip("distributed")
    # two copies of the train-once-map-many sample, run in place: s020 needs the model s010 trains
    local_shots = shared_model.generate(tmp_path / "local")
    dask_shots = shared_model.generate(tmp_path / "dask")
    local = run_batch(local_shots[::-1], workers=2)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        remote = run_batch(dask_shots[::-1], scheduler=cluster.scheduler_address)
    assert local.exit_code == 0 and remote.exit_code == 0, remote.table()
    assert remote.scheduler == cluster.scheduler_address and remote.workers is None
    assert remote.shots[0].after == [remote.shots[1].name]
    for stem in ("s010", "s020"):
        a = tmp_path / "local" / stem / f"{stem}_retarget.usdc"
        b = tmp_path / "dask" / stem / f"{stem}_retarget.usdc"
        assert diff_layers(a, b) == [], stem
    assert diff_layers(tmp_path / "local" / "s010" / "s010_model.usdc", tmp_path / "dask" / "s010" / "s010_model.usdc") == []


def test_missing_distributed_extra_exits_2(tmp_path, monkeypatch, capsys):
    shot = shared_model.generate(tmp_path / "shots")[0]
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError, as when absent
    assert main(["batch", str(shot), "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'usdretarget[distributed]'" in err
    assert not (Path(shot).parent / "s010_retarget.usdc").exists()
