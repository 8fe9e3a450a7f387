"""Campaigns on a Dask LocalCluster (127.0.0.1, 2 worker processes).

Acceptance: 200 runs on 2 workers give exactly the serial results; a worker killed
mid-campaign loses nothing and duplicates nothing; an interrupted campaign resumes
without redoing finished runs.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pyarrow.parquet as pq
import pytest
from distributed.diagnostics.plugin import WorkerPlugin

from armcosim.gateway.campaign import (
    RunRecord,
    reproducible_columns,
    run_campaign,
    start_local_cluster,
)
from tests.gateway.test_campaign_config import make, short_sweep


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    dist: Any = importlib.import_module("distributed")  # its API is mostly unannotated
    cluster = start_local_cluster(2)
    c = dist.Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


def test_the_cluster_listens_on_loopback_only(client: Any) -> None:
    info = client.scheduler_info()
    assert info["address"].startswith("tcp://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(addr.startswith("tcp://127.0.0.1:") for addr in info["workers"])
    pids = [os.getpid(), *client.run(os.getpid).values()]  # scheduler + nannies, workers
    listening = [c.laddr for pid in pids for c in psutil.Process(pid).net_connections("inet")
                 if c.status == psutil.CONN_LISTEN]
    assert len(listening) >= 5  # scheduler, 2 nannies, 2 workers
    assert {addr.ip for addr in listening} == {"127.0.0.1"}


def test_200_runs_on_two_workers_equal_the_serial_runs(client: Any, tmp_path: Path) -> None:
    data = short_sweep(sampling={"method": "monte_carlo", "n": 200, "seed": 2024},
                       output={"html": False})
    dist = run_campaign(make(data, tmp_path / "dask"), client=client, resume=False)
    serial = run_campaign(make(data, tmp_path / "serial"), serial=True, resume=False)
    assert dist.total == serial.total == dist.executed == 200
    assert dist.lost_workers == [] and dist.retried_runs == 0 and dist.n_workers == 2
    assert len(dist.workers) == 2 and serial.workers == ["local"]
    per_worker = [sum(r["worker"] == w for r in dist.rows) for w in dist.workers]
    # Both workers took part. How the 29 tasks split between them is up to Dask's
    # scheduler and the machine's load (28/172 was seen in CI), so no share is asserted.
    assert min(per_worker) >= 1, per_worker
    assert sum(r["reused"] for r in dist.rows) >= 190  # one backend per worker, reset
    columns = reproducible_columns()
    for a, b in zip(dist.rows, serial.rows, strict=True):
        assert a["run_id"] == b["run_id"] and a["index"] == b["index"]
        assert a["verdict"] == b["verdict"] and a["status"] == b["status"]
        diff = [c for c in columns if not _same(a[c], b[c])]
        assert not diff, (a["name"], diff[:5])
    verdicts = [r["verdict"] for r in dist.rows]
    assert 20 < verdicts.count("pass") < 180  # a campaign with both outcomes
    rows = pq.read_table(dist.dataset).to_pylist()
    assert [r["run_id"] for r in rows] == [r["run_id"] for r in serial.rows]


def test_a_killed_worker_loses_nothing_and_duplicates_nothing(client: Any,
                                                              tmp_path: Path) -> None:
    n = 40
    campaign = make(short_sweep(sampling={"method": "lhs", "n": n, "seed": 9},
                                output={"html": False}), tmp_path)
    by_index = {r.index: r.run_id for r in campaign.runs}
    pids = client.run(os.getpid)  # worker address -> pid
    killed: dict[str, Any] = {}
    count = [0]

    def kill_one(rec: RunRecord) -> None:
        count[0] += 1
        if killed or count[0] < 4:
            return
        processing = client.processing()
        victim = max(processing, key=lambda w: len(processing[w]))
        keys = list(processing[victim])
        if not keys:
            return  # nothing in flight right now; try at the next result
        killed["worker"], killed["keys"] = victim, keys
        os.kill(pids[victim], signal.SIGKILL)

    summary = run_campaign(campaign, client=client, resume=False, chunk=2, on_record=kill_one)
    assert killed, "no worker had a task in flight"
    # the lost worker and the runs Dask gave to another worker are reported
    assert summary.lost_workers == [killed["worker"]]
    assert summary.n_workers == 2  # configured; the restarted worker has a new address
    execution = json.loads((tmp_path / "out" / "campaign.json").read_text())["execution"]
    assert execution["lost_workers"] == 1 and execution["workers"] == 2
    assert execution["lost_worker_addresses"] == [killed["worker"]]
    assert execution["retried_runs"] == summary.retried_runs
    rows = pq.read_table(summary.dataset).to_pylist()
    assert [r["index"] for r in rows] == list(range(n))  # every run exactly once
    assert len({r["run_id"] for r in rows}) == n
    assert all(r["status"] == "completed" for r in rows)
    journal = [json.loads(line)["run_id"]
               for line in (tmp_path / "out" / "journal.jsonl").read_text().splitlines()]
    assert sorted(journal) == sorted(by_index.values())  # no run delivered twice
    # the runs in flight on the killed worker were carried out by another worker
    offsets = [int(k.rsplit("-", 1)[1]) for k in killed["keys"]]
    lost = {by_index[i] for off in offsets for i in range(off, min(off + 2, n))}
    assert lost
    redone = [r for r in rows if r["run_id"] in lost]
    assert len(redone) == len(lost)
    assert len(lost) <= summary.retried_runs <= len(lost) + 2  # + a chunk assigned meanwhile
    assert all(r["worker"] != killed["worker"] for r in redone)
    # results unchanged: the same metrics as the campaign run serially
    ref = run_campaign(make(short_sweep(sampling={"method": "lhs", "n": n, "seed": 9},
                                        output={"html": False}), tmp_path / "serial"),
                       serial=True, resume=False)
    for a, b in zip(summary.rows, ref.rows, strict=True):
        assert a["run_id"] == b["run_id"]
        assert all(_same(a[c], b[c]) for c in reproducible_columns()), a["name"]
    client.wait_for_workers(2, timeout=60)  # the nanny restarted the killed worker
    profiling = client.run(lambda: importlib.import_module("dask").config.get(
        "distributed.worker.profile.enabled"))
    assert len(profiling) == 2 and not any(profiling.values())  # our settings survived


def test_an_interrupted_campaign_resumes_without_redoing_finished_runs(
        client: Any, tmp_path: Path) -> None:
    n, stop_after = 24, 10
    data = short_sweep(sampling={"method": "monte_carlo", "n": n, "seed": 77},
                       output={"html": False})
    seen: list[str] = []

    def interrupt(rec: RunRecord) -> None:
        seen.append(rec.run_id)
        if len(seen) == stop_after:
            raise KeyboardInterrupt  # as Ctrl-C would, while results come in

    with pytest.raises(KeyboardInterrupt):
        run_campaign(make(data, tmp_path), client=client, resume=False, chunk=1,
                     on_record=interrupt)
    journal = tmp_path / "out" / "journal.jsonl"
    first = [json.loads(line)["run_id"] for line in journal.read_text().splitlines()]
    assert first == seen
    assert not (tmp_path / "out" / "results.parquet").exists()

    again: list[str] = []
    summary = run_campaign(make(data, tmp_path), client=client,
                           on_record=lambda rec: again.append(rec.run_id))
    assert summary.skipped == stop_after and summary.executed == n - stop_after
    assert set(again).isdisjoint(first) and len(again) == n - stop_after
    ids = [json.loads(line)["run_id"] for line in journal.read_text().splitlines()]
    assert len(ids) == len(set(ids)) == n
    rows = pq.read_table(summary.dataset).to_pylist()
    assert [r["index"] for r in rows] == list(range(n))
    # a truncated last line (a crash while writing) is ignored, the rest still counts
    with journal.open("a") as fh:
        fh.write('{"run_id": "abc", "sta')
    summary = run_campaign(make(data, tmp_path), client=client)
    assert summary.skipped == n and summary.executed == 0


def test_fmu_campaign_opens_one_fmu_per_worker(client: Any, tmp_path: Path) -> None:
    from armcosim.models.fmu_build import ensure_fmu
    from armcosim.models.robot import load_robot_spec

    fmu = ensure_fmu(load_robot_spec("puma560"), fmi_version=3)  # built once, here
    data = short_sweep(sampling={"method": "lhs", "n": 12, "seed": 4}, output={"html": False})
    data["override"]["backend"] = "fmu"
    data["override"]["backend_options"] = {"fmi": 3, "h_internal": 1e-3, "fmu": str(fmu)}
    data["unset"] = []
    summary = run_campaign(make(data, tmp_path / "fmu"), client=client, resume=False)
    assert [r["status"] for r in summary.rows] == ["completed"] * 12
    opened = [r for r in summary.rows if not r["reused"]]
    assert 1 <= len(opened) <= len(summary.workers) == 2  # unzipped and instantiated once
    sim = short_sweep(sampling={"method": "lhs", "n": 12, "seed": 4}, output={"html": False})
    ref = run_campaign(make(sim, tmp_path / "sim"), serial=True, resume=False)
    for a, b in zip(summary.rows, ref.rows, strict=True):  # the same RK4 arithmetic
        assert all(_same(a[c], b[c]) for c in reproducible_columns()), a["name"]


def test_an_existing_scheduler_by_address(client: Any, tmp_path: Path) -> None:
    address = client.scheduler_info()["address"]
    assert address.startswith("tcp://127.0.0.1:")  # the test's own loopback cluster
    data = short_sweep(sampling={"method": "monte_carlo", "n": 6, "seed": 3},
                       output={"html": False})
    summary = run_campaign(make(data, tmp_path), scheduler=address, resume=False)
    assert summary.executed == 6
    assert set(summary.workers) <= set(client.scheduler_info()["workers"])


def _stop(procs: list[subprocess.Popen[bytes]]) -> None:
    """End the processes this test started (SIGTERM, then SIGKILL), each waited for."""
    for proc in reversed(procs):
        if proc.poll() is None:
            proc.terminate()
    for proc in reversed(procs):
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def test_a_campaign_on_a_hand_started_scheduler_and_workers(tmp_path: Path) -> None:
    """The README's multi-machine recipe on loopback: `dask scheduler`, `dask worker`."""
    dist: Any = importlib.import_module("distributed")
    dask_cli = [sys.executable, "-m", "dask"]
    info = tmp_path / "scheduler.json"
    env = os.environ | {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}
    procs: list[subprocess.Popen[bytes]] = []
    logs = [(tmp_path / f"{n}.log").open("wb") for n in ("scheduler", "worker")]
    try:
        procs.append(subprocess.Popen(
            [*dask_cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info)],
            stdout=logs[0], stderr=subprocess.STDOUT, env=env))
        # started together: the worker waits for the scheduler's file (at most 60 s)
        procs.append(subprocess.Popen(
            [*dask_cli, "worker", "--scheduler-file", str(info), "--nworkers", "2",
             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
             "--dashboard-address", "127.0.0.1:0", "--death-timeout", "60"],
            stdout=logs[1], stderr=subprocess.STDOUT, env=env))
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline, (tmp_path / "scheduler.log").read_text()
            assert procs[0].poll() is None, (tmp_path / "scheduler.log").read_text()
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        with dist.Client(address, timeout="20s") as c:
            c.wait_for_workers(2, timeout=120)
            workers = c.scheduler_info()["workers"]
            assert all(w.startswith("tcp://127.0.0.1:") for w in workers)
            pids = [p.pid for p in procs] + list(c.run(os.getpid).values())
        listening = [conn.laddr for pid in pids for proc in
                     [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
                     for conn in proc.net_connections("inet")
                     if conn.status == psutil.CONN_LISTEN]
        assert listening and {a.ip for a in listening} == {"127.0.0.1"}
        data = short_sweep(sampling={"method": "sobol", "n": 16, "seed": 5},
                           execution={"scheduler": address}, output={"html": False})
        summary = run_campaign(make(data, tmp_path / "remote"), resume=False)
        assert summary.executed == 16 and summary.n_workers == 2
        assert set(summary.workers) <= set(workers) and len(summary.workers) == 2
        assert summary.lost_workers == []
        ref = run_campaign(make(data, tmp_path / "serial"), serial=True, resume=False)
        for a, b in zip(summary.rows, ref.rows, strict=True):
            assert a["run_id"] == b["run_id"] and a["status"] == b["status"]
            assert all(_same(a[k], b[k]) for k in reproducible_columns()), a["name"]
    finally:
        _stop(procs)
        for fh in logs:
            fh.close()


class HangOn(WorkerPlugin):
    """A worker plugin: the run of ``index`` never returns (a call that hangs)."""

    name = "armcosim-test-hang"

    def __init__(self, index: int) -> None:
        self.index = index

    def setup(self, worker: Any) -> None:
        from armcosim.gateway.campaign import runner

        original = runner.execute
        index = self.index

        def execute(spec: Any, cache: Any = None) -> Any:
            if spec.index == index:
                time.sleep(3600)
            return original(spec, cache)

        runner.execute = execute


def test_a_run_hung_in_a_call_is_ended_by_restarting_its_worker(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from armcosim.gateway.campaign import executor

    dist: Any = importlib.import_module("distributed")
    monkeypatch.setattr(executor, "HANG_POLL_S", 1.0)
    monkeypatch.setattr(executor, "HANG_FACTOR", 1.0)
    monkeypatch.setattr(executor, "HANG_GRACE_S", 6.0)  # a budget of 8 s per run
    data = short_sweep(sampling={"method": "monte_carlo", "n": 6, "seed": 8},
                       execution={"run_timeout": 2.0}, output={"html": False})
    cluster = start_local_cluster(2)  # its own: the plugin patches its workers for good
    try:
        with dist.Client(cluster) as c:
            c.register_plugin(HangOn(3))
            t0 = time.monotonic()
            summary = run_campaign(make(data, tmp_path), client=c, resume=False, chunk=1)
            took = time.monotonic() - t0
    finally:
        cluster.close()
    statuses = [r["status"] for r in summary.rows]
    assert statuses == ["completed"] * 3 + ["timeout"] + ["completed"] * 2
    hung = summary.rows[3]
    assert "no result within 8 s: a call that did not return" in hung["reason"]
    assert hung["verdict"] == "fail" and took < 90
    execution = json.loads((tmp_path / "out" / "campaign.json").read_text())["execution"]
    assert execution["restarted_workers"] == [hung["worker"]]
    assert execution["lost_workers"] == 0  # restarted on purpose, not lost
