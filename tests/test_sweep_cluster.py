"""Campaigns on real Dask clusters: a LocalCluster and a `dask scheduler` + `dask worker`
pair started here on 127.0.0.1; identical rows on both, resumption, metadata."""

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from distributed import Client

from psp_opt.campaign.cluster import local_cluster
from psp_opt.campaign.config import config_from_dict
from psp_opt.campaign.results import read_metadata, read_trials, schema
from psp_opt.campaign.sweep import run_campaign, run_on_client, without_wall_times
from psp_opt.cli import main

SMALL = {
    "campaign": {"simulator": "reduced", "trials": 6, "seed": 11, "steps": 4},
    "terrain": {"kinds": ["flat", "convex"]},
    "push": {
        "step": 1,
        "directions": ["forward", "backward", "outward", "inward"],
        "delta_v_mps": [0.0, 1.4],
        "phase": [0.3, 0.7],
    },
    "model_error": {
        "mass_fraction": [-0.1, 0.1],
        "friction_coefficient": [0.3, 1.0],
        "terrain_height_noise_m": [0.0, 0.02],
        "latency_s": [0.0, 0.02],
    },
}
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 worker processes (psp_opt.campaign.cluster) and its client."""
    with local_cluster(2) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        with Client(cluster) as c:
            workers = c.scheduler_info()["workers"]
            assert len(workers) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in workers)
            yield c


@pytest.fixture(scope="module")
def reference(client, tmp_path_factory):
    """The rows of SMALL run in one go on the LocalCluster of 2 workers."""
    out = tmp_path_factory.mktemp("reference")
    run = run_on_client(client, config_from_dict(SMALL), out, progress=False)
    assert run.ran == 6 and run.workers == 2
    return read_trials(out)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


@pytest.fixture
def dask_processes(tmp_path):
    """A real `dask scheduler` and a `dask worker` (2 processes) on 127.0.0.1."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1]))
    log = open(tmp_path / "dask.log", "w")  # noqa: SIM115 - closed below
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port)]
                + ["--no-dashboard", "--dashboard-address", "127.0.0.1:0"],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                cwd=tmp_path,
            )
        )
        procs.append(
            subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nworkers", "2", "--nthreads", "1"]
                + ["--host", "127.0.0.1", "--no-dashboard"],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
                cwd=tmp_path,
            )
        )
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
            addrs = list(c.scheduler_info()["workers"])
        assert all(a.startswith("tcp://127.0.0.1:") for a in addrs)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        log.close()
    assert all(p.poll() is not None for p in procs)


def test_same_rows_on_a_local_cluster_and_on_dask_scheduler_and_workers(
    tmp_path, reference, dask_processes
):
    config = config_from_dict(SMALL)
    b = run_campaign(config, tmp_path / "remote", scheduler=dask_processes, progress=False)
    assert b.workers == 2 and b.ran == 6 and b.skipped == 0
    rows_a, meta_a = reference
    rows_b, _ = read_trials(tmp_path / "remote")
    assert [r["trial"] for r in rows_a] == list(range(6))
    assert without_wall_times(rows_a) == without_wall_times(rows_b)
    assert all(r["wall_s"] > 0 for r in rows_a + rows_b)
    # the rows are real runs: outcomes, metrics where walked
    assert {r["outcome"] for r in rows_a} <= {"walked", "fell", "infeasible"}
    walked = [r for r in rows_a if r["outcome"] == "walked"]
    assert walked, "no trial walked"
    for r in walked:
        assert r["steps_completed"] == 4 and r["constraint"] is None
        assert 0.0 <= r["min_leg_margin_m"] < 0.4 and 0.0 < r["max_friction_ratio"] < 1.0
    for r in rows_a:
        if r["outcome"] != "walked":
            assert r["constraint"] and r["message"]
    # metadata: config and versions
    assert meta_a["config"]["campaign"]["seed"] == 11
    assert meta_a["versions"]["pyarrow"] and meta_a["versions"]["distributed"]
    assert pq.read_schema(b.path).names == schema().names
    assert read_metadata(b.path)["format"] == "psp-sweep/1"


def test_resume_skips_done_trials_and_fills_in_the_rest(tmp_path, client, reference):
    config = config_from_dict(SMALL)
    out = tmp_path / "c"
    first = run_on_client(client, config, out, limit=2, progress=False)
    assert first.ran == 2
    rows1, _ = read_trials(out)
    assert [r["trial"] for r in rows1] == [0, 1]
    second = run_on_client(client, config, out, limit=1, progress=False)
    assert second.ran == 1 and second.skipped == 2
    third = run_on_client(client, config, out, progress=False)
    assert third.ran == 3 and third.skipped == 3
    rows, _ = read_trials(out)
    assert [r["trial"] for r in rows] == list(range(6))
    assert len(pq.read_table(out / "trials.parquet")) == 6
    assert not (out / "parts").exists()
    # the resumed rows are the ones of the campaign run in one go
    assert without_wall_times(rows) == without_wall_times(reference[0])
    # nothing left to do; more trials extend the same campaign
    assert run_campaign(config, out, progress=False).ran == 0
    more = config_from_dict(SMALL | {"campaign": SMALL["campaign"] | {"trials": 8}})
    assert run_on_client(client, more, out, progress=False).ran == 2
    rows8, _ = read_trials(out)
    assert [r["trial"] for r in rows8] == list(range(8))
    assert without_wall_times(rows8[:6]) == without_wall_times(rows)


def test_resume_after_a_killed_run_and_refuse_another_campaign(tmp_path, client, reference, capsys):
    """`psp sweep --limit` stops early; a part file left by a killed run is picked up."""
    config = config_from_dict(SMALL)
    out = tmp_path / "c"
    run_on_client(client, config, out, limit=3, progress=False)
    # simulate a run killed after its first batch: that batch is a part file
    (out / "parts").mkdir()
    shutil.move(out / "trials.parquet", out / "parts" / "part-000000.parquet")
    toml = tmp_path / "c.toml"
    toml.write_text(
        "\n".join(
            [
                "[campaign]",
                'simulator = "reduced"',
                "trials = 6",
                "seed = 11",
                "steps = 4",
                "[terrain]",
                'kinds = ["flat", "convex"]',
                "[push]",
                "step = 1",
                'directions = ["forward", "backward", "outward", "inward"]',
                "delta_v_mps = [0.0, 1.4]",
                "phase = [0.3, 0.7]",
                "[model_error]",
                "mass_fraction = [-0.1, 0.1]",
                "friction_coefficient = [0.3, 1.0]",
                "terrain_height_noise_m = [0.0, 0.02]",
                "latency_s = [0.0, 0.02]",
            ]
        )
    )
    rc = main(["sweep", str(toml), "--out", str(out), "--workers", "1", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    assert "ran 3 trials (3 already done) of 6" in capsys.readouterr().out
    rows, _ = read_trials(out)
    assert without_wall_times(rows) == without_wall_times(reference[0])
    # another campaign in the same directory is refused
    toml.write_text(toml.read_text().replace("seed = 11", "seed = 12"))
    assert main(["sweep", str(toml), "--out", str(out), "--no-progress"]) == 2
    assert "holds another campaign" in capsys.readouterr().err
    # --workers with --scheduler is a one-line error
    toml.write_text(toml.read_text().replace("seed = 12", "seed = 11"))
    argv = ["sweep", str(toml), "--out", str(out), "--workers", "2", "--scheduler", "tcp://x:1"]
    assert main(argv) == 2
    assert "--workers sets the size of the local cluster" in capsys.readouterr().err
