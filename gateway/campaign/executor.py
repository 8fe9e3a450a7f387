"""Carry out a campaign on Dask distributed (or serially in this process) and write its files.

By default a ``LocalCluster`` is started that listens on 127.0.0.1 only, with one
single-threaded worker process per core (``workers``); ``scheduler`` connects to
an existing Dask cluster instead (its workers need armcosim installed), and
``client`` uses a ``distributed.Client`` the caller owns.

Runs are sent in chunks of several runs per task (``chunk``; default: guided
chunks, large first and single runs last, at most 32 runs each,
:func:`chunk_sizes`), grouped by base configuration so that a worker reuses its
backend. A task's results come back together and are journaled in one write. If
a worker process dies, the scheduler gives its tasks to another worker; a chunk that kills workers
repeatedly (Dask's ``allowed-failures``) is split into single runs, and a single
run that still does is recorded as ``lost``; workers that died are counted
(:class:`ExecutionStats`, from the scheduler's events). A watchdog thread cancels a
task that executes far past its runs' wall-clock limits (hung in a call) and
restarts its worker; its runs go again one per task, and the one that hangs again
is recorded as ``timeout``. Each result is appended to the
journal as it comes back, so a campaign that is interrupted (Ctrl-C, a crash)
and started again skips every finished run. Nothing is retried that finished:
a run that raised or diverged is a result (status ``failed`` or ``error``).

Dask starts its worker processes with ``spawn``: a script that calls
:func:`run_campaign` must do so under ``if __name__ == "__main__":``.
"""

from __future__ import annotations

import importlib
import logging
import math
import os
import shutil
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import jsonio
from ..errors import GatewayError
from .report import write_html
from .results import Journal, build_rows, write_dataset, write_junit
from .runner import (
    RunRecord,
    WorkerCache,
    execute,
    nan_metrics,
    run_chunk,
    run_timeout,
    sim_time,
)
from .sensitivity import analyse
from .spec import Campaign, RunSpec

log = logging.getLogger("armcosim.campaign")

MAX_CHUNK = 32
#: Dask settings of the LocalCluster this module starts (see start_local_cluster)
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    # the nanny's and the worker's memory checks (terminate, pause, spill) once a second,
    # not ten times: at 100 ms they were half of an idle cluster's CPU
    "distributed.worker.memory.monitor-interval": "1s",
    # tasks are queued on the scheduler and handed out as threads free up, and the
    # last chunks are single runs (chunk_sizes): nothing for work stealing to balance
    "distributed.scheduler.work-stealing": False,
    # no data is replicated (a task's result goes to the client and is released)
    "distributed.scheduler.active-memory-manager.start": False,
}
#: guided chunks (chunk_sizes): each task takes 1 / (GUIDED_FACTOR · threads) of the runs left
GUIDED_FACTOR = 2


class CampaignExecutionError(GatewayError):
    """The campaign could not be carried out (no cluster, no scheduler)."""


@dataclass
class CampaignSummary:
    """The outcome of :func:`run_campaign`."""

    name: str
    total: int
    executed: int
    skipped: int
    passed: int
    failed: int
    errors: int
    wall_time: float  # s, this invocation
    workers: list[str]
    output_dir: Path
    dataset: Path
    junit: Path | None
    html: Path | None
    rows: list[dict[str, Any]] = field(repr=False, default_factory=list)
    sensitivity: Path | None = None  # sensitivity.json ([analysis])
    n_workers: int = 1  # configured (LocalCluster) or connected at the start (scheduler)
    lost_workers: list[str] = field(default_factory=list)  # died during this invocation
    retried_runs: int = 0  # runs Dask ran again because their worker died

    @property
    def timeouts(self) -> int:
        """Runs that ended with status ``timeout``."""
        return sum(r["status"] == "timeout" for r in self.rows)

    @property
    def runs_per_s(self) -> float:
        """Runs carried out per second of this invocation."""
        return self.executed / self.wall_time if self.wall_time > 0 else math.nan

    def to_json(self) -> dict[str, Any]:
        """The summary as JSON data (without the rows)."""
        return {"name": self.name, "total": self.total, "executed": self.executed,
                "skipped": self.skipped, "passed": self.passed, "failed": self.failed,
                "errors": self.errors, "wall_time": self.wall_time,
                "runs_per_s": self.runs_per_s, "workers": self.workers,
                "output_dir": str(self.output_dir), "dataset": str(self.dataset),
                "junit": str(self.junit) if self.junit else None,
                "html": str(self.html) if self.html else None,
                "sensitivity": str(self.sensitivity) if self.sensitivity else None,
                "n_workers": self.n_workers, "lost_workers": self.lost_workers,
                "retried_runs": self.retried_runs, "timeouts": self.timeouts}


def chunk_sizes(n_runs: int, n_threads: int, chunk: int | None = None) -> list[int]:
    """Runs per task, in submission order (they add up to ``n_runs``).

    ``chunk`` given: that many each (the last task takes the rest). Otherwise guided
    self-scheduling: each task takes the runs left over ``GUIDED_FACTOR`` times the
    threads, 1 … ``MAX_CHUNK``; large tasks first (few tasks, Dask's cost per task is
    several ms of scheduler, client and worker CPU, as much as a short run), small
    ones last, so that no thread waits at the end for another's long last task. The
    scheduler hands out tasks in the order they were submitted.
    """
    if chunk is not None:
        return [min(chunk, n_runs - i) for i in range(0, n_runs, chunk)]
    sizes: list[int] = []
    left = n_runs
    while left > 0:
        size = max(1, min(MAX_CHUNK, math.ceil(left / (GUIDED_FACTOR * max(1, n_threads)))))
        sizes.append(size)
        left -= size
    return sizes


def lost_record(spec: RunSpec, reason: str) -> RunRecord:
    """The record of a run the infrastructure lost (it is run again on restart)."""
    return RunRecord(run_id=spec.run_id, index=spec.index, name=spec.name, status="lost",
                     reason=reason, metrics=nan_metrics(), duration=0.0, worker="", host="",
                     pid=0, started=time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime()))


def run_campaign(
    campaign: Campaign,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    serial: bool = False,
    resume: bool = True,
    chunk: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_record: Callable[[RunRecord], None] | None = None,
) -> CampaignSummary:
    """Carry out every run not finished yet, then write the dataset, JUnit XML and HTML.

    Parameters
    ----------
    campaign:
        The validated campaign.
    workers:
        Worker processes of the LocalCluster (default: ``execution.workers``, else the
        number of cores).
    scheduler:
        ``tcp://HOST:PORT`` of an existing Dask scheduler (default: ``execution.scheduler``
        unless ``workers`` or ``client`` is given).
    client:
        A ``distributed.Client`` to use (the caller closes it).
    serial:
        Run everything in this process, one run after the other (no Dask).
    resume:
        Skip runs the journal holds; ``False`` deletes the previous results first.
    chunk:
        Runs per Dask task (default: ``execution.chunk``, else guided, :func:`chunk_sizes`).
    progress:
        Called as ``progress(done, total)`` (skipped runs count as done).
    on_record:
        Called with each run's record as it arrives (after it is journaled).
    """
    out = campaign.output_dir
    out.mkdir(parents=True, exist_ok=True)
    journal = Journal(out / "journal.jsonl")
    ts_dir = out / "timeseries"
    if not resume:
        for name in ("journal.jsonl", "results.parquet", "junit.xml", "report.html",
                     "sensitivity.json"):
            (out / name).unlink(missing_ok=True)
        shutil.rmtree(ts_dir, ignore_errors=True)
    wanted = {r.run_id for r in campaign.runs}
    entries = {rid: e for rid, e in journal.load().items()
               if rid in wanted and e.get("status") != "lost"}
    todo = [r for r in campaign.runs if r.run_id not in entries]
    skipped = len(entries)
    _write_description(out / "campaign.json", campaign)
    total = len(campaign.runs)
    state = {"done": skipped}
    if progress is not None:
        progress(skipped, total)

    def deliver(records: list[RunRecord]) -> None:
        # the records of one task together: one journal write and flush, one progress call
        batch = []
        for rec in records:
            entry = rec.to_json()
            if rec.timeseries is not None:
                ts_dir.mkdir(parents=True, exist_ok=True)
                f = ts_dir / f"{rec.run_id}.parquet"
                f.write_bytes(rec.timeseries)
                entry["timeseries_file"] = str(f.relative_to(out))
            batch.append(entry)
        journal.append(*batch)
        for rec, entry in zip(records, batch, strict=True):
            entries[rec.run_id] = entry
        state["done"] += len(records)
        if progress is not None:
            progress(state["done"], total)
        if on_record is not None:
            for rec in records:
                on_record(rec)

    t0 = time.perf_counter()
    stats = ExecutionStats(n_workers=1)
    try:
        if todo and serial:
            _serial(todo, deliver)
        elif todo:
            if scheduler is None and workers is None and client is None:
                scheduler = campaign.scheduler  # the file's choice, unless the caller's
            stats = _dask(todo, client=client, workers=workers or campaign.workers,
                          scheduler=scheduler, chunk=chunk or campaign.chunk, deliver=deliver)
    finally:
        journal.close()
    wall = time.perf_counter() - t0
    return _finish(campaign, entries, executed=len(todo), skipped=skipped, wall=wall,
                   stats=stats)


@dataclass
class ExecutionStats:
    """What the cluster did during one invocation (for the summary and campaign.json)."""

    n_workers: int  # configured workers (LocalCluster) or those connected at the start
    lost_workers: list[str] = field(default_factory=list)  # addresses that died
    retried: set[str] = field(default_factory=set)  # run ids Dask ran again
    restarted_workers: list[str] = field(default_factory=list)  # restarted: a task hung

    def to_json(self) -> dict[str, Any]:
        """As stored in campaign.json's ``execution``."""
        return {"workers": self.n_workers, "lost_workers": len(self.lost_workers),
                "lost_worker_addresses": self.lost_workers,
                "retried_runs": len(self.retried),
                "restarted_workers": self.restarted_workers}


def _write_description(path: Path, campaign: Campaign,
                       execution: dict[str, Any] | None = None) -> None:
    data = campaign.describe() | {"execution": execution, "runs": [
        {"index": r.index, "name": r.name, "run_id": r.run_id, "inputs": r.inputs}
        for r in campaign.runs]}
    jsonio.write_file(path, data)


def _finish(campaign: Campaign, entries: dict[str, dict[str, Any]], *, executed: int,
            skipped: int, wall: float, stats: ExecutionStats) -> CampaignSummary:
    out = campaign.output_dir
    rows = build_rows(campaign, entries)
    execution = stats.to_json() | {
        "executed": executed, "skipped": skipped, "wall_time": wall,
        "timeouts": sum(r["status"] == "timeout" for r in rows)}
    _write_description(out / "campaign.json", campaign, execution)
    dataset = write_dataset(out / "results.parquet", campaign, rows)
    workers = sorted({r["worker"] for r in rows if r["worker"]})
    indices = analyse(campaign, rows)
    sens = None
    if indices is not None:
        sens = out / "sensitivity.json"
        jsonio.write_file(sens, indices)
    junit = write_junit(out / "junit.xml", campaign, rows, wall_time=wall) \
        if campaign.junit else None
    page = write_html(out / "report.html", campaign, rows, wall_time=wall,
                      execution=execution, sensitivity=indices) if campaign.html else None
    return CampaignSummary(
        name=campaign.name, total=len(campaign.runs), executed=executed, skipped=skipped,
        passed=sum(r["verdict"] == "pass" for r in rows),
        failed=sum(r["verdict"] == "fail" for r in rows),
        errors=sum(r["verdict"] == "error" for r in rows), wall_time=wall, workers=workers,
        output_dir=out, dataset=dataset, junit=junit, html=page, rows=rows, sensitivity=sens,
        n_workers=stats.n_workers, lost_workers=list(stats.lost_workers),
        retried_runs=len(stats.retried))


def _serial(todo: list[RunSpec], deliver: Callable[[list[RunRecord]], None]) -> None:
    cache = WorkerCache()
    try:
        for spec in todo:
            deliver([execute(spec, cache)])
    finally:
        cache.close()


def _distributed() -> Any:
    """The ``distributed`` module (typed loosely: its API is mostly unannotated)."""
    try:
        return importlib.import_module("distributed")
    except ImportError as err:
        raise CampaignExecutionError("Dask distributed is not installed: pip install "
                                     "'dask[distributed]' (or run with --serial)") from err


def start_local_cluster(workers: int | None) -> Any:
    """A ``LocalCluster`` of single-threaded worker processes on 127.0.0.1 only."""
    n = workers or os.cpu_count() or 1
    dist = _distributed()
    try:
        # No sampling profiler in the workers, slower event-loop ticks and system
        # monitors, which otherwise take cores from the runs: read by the scheduler and
        # the nannies when they are made, and given to each nanny as its workers' own
        # configuration (dotted keys, which every worker it starts or restarts sets).
        with importlib.import_module("dask").config.set(LOCAL_CLUSTER_CONFIG):
            # The scheduler serves HTTP (health, metrics) even without a dashboard: on
            # an explicit loopback address (":PORT" would be 0.0.0.0), any free port.
            return dist.LocalCluster(
                host="127.0.0.1", n_workers=n, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR,
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                config=dict(LOCAL_CLUSTER_CONFIG))
    except (OSError, RuntimeError) as err:
        raise CampaignExecutionError(f"starting a LocalCluster of {n} workers failed: "
                                     f"{err}") from err


def _dask(todo: list[RunSpec], *, client: Any, workers: int | None, scheduler: str | None,
          chunk: int | None, deliver: Callable[[list[RunRecord]], None]) -> ExecutionStats:
    dist = _distributed()
    Client, KilledWorker, as_completed = dist.Client, dist.KilledWorker, dist.as_completed
    cluster = None
    own = client is None
    if own:
        if scheduler:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as err:
                raise CampaignExecutionError(f"scheduler {scheduler}: cannot connect "
                                             f"({err})") from err
        else:
            cluster = start_local_cluster(workers)
            client = Client(cluster)
    pending: dict[str, tuple[Any, list[RunSpec]]] = {}
    submitted: dict[str, list[RunSpec]] = {}  # every task's runs, by key
    watchdog: _Watchdog | None = None
    try:
        # the scheduler stamps its events with its own clock: only later ones count
        started = _last_event(client)
        connected = client.nthreads()
        stats = ExecutionStats(n_workers=(workers or os.cpu_count() or 1)
                               if cluster is not None else len(connected))
        n_threads = sum(connected.values())
        ordered = sorted(todo, key=lambda r: (r.backend_key, r.index))
        token = uuid.uuid4().hex[:8]
        watchdog = _Watchdog(client)

        def submit(specs: list[RunSpec], key: str) -> Any:
            fut = client.submit(run_chunk, specs, key=key, pure=False)
            pending[fut.key] = (fut, specs)
            submitted[fut.key] = specs
            watchdog.watch(fut, hang_budget(specs))
            return fut

        futures, i = [], 0
        for size in chunk_sizes(len(ordered), n_threads, chunk):
            futures.append(submit(ordered[i:i + size], f"armcosim-sweep-{token}-{i}"))
            i += size
        watchdog.start()
        queue = as_completed(futures)
        for fut in queue:
            _, specs = pending.pop(fut.key)
            hung = watchdog.hung.get(fut.key)
            try:
                if hung is not None and fut.status == "cancelled":
                    worker, budget = hung
                    if len(specs) > 1:  # which run hangs? one run per task
                        log.warning("a chunk of %d runs gave no result within %.0f s; "
                                    "splitting it", len(specs), budget)
                        for spec in specs:
                            stats.retried.add(spec.run_id)
                            queue.add(submit([spec], f"armcosim-sweep-{token}-{spec.run_id}"))
                        continue
                    stats.restarted_workers.append(worker)
                    records = [hung_record(specs[0], budget, worker)]
                else:
                    records = fut.result()
            except KilledWorker as err:
                if len(specs) > 1:  # find the run that kills workers: one run per task
                    log.warning("a chunk of %d runs killed its workers; splitting it", len(specs))
                    for spec in specs:
                        stats.retried.add(spec.run_id)
                        queue.add(submit([spec], f"armcosim-sweep-{token}-{spec.run_id}"))
                    continue
                records = [lost_record(specs[0], f"its worker died each time it ran ({err})")]
            except Exception as err:  # the task itself could not be run
                records = [lost_record(s, f"{type(err).__name__}: {err}") for s in specs]
            finally:
                fut.release()
            deliver(records)
        watchdog.stop()
        stats.restarted_workers = sorted(set(stats.restarted_workers) |
                                         {w for w, _ in watchdog.hung.values()})
        _lost_workers(client, started, submitted, stats)
        # a worker restarted because of a hung task was not lost
        stats.lost_workers = [w for w in stats.lost_workers
                              if w not in stats.restarted_workers]
        return stats
    finally:
        if watchdog is not None:
            watchdog.stop()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()
        elif pending:
            client.cancel([f for f, _ in pending.values()])


#: a task still executing HANG_FACTOR · (its runs' wall-clock limits) + HANG_GRACE_S
#: after it started on its worker is hung in a call that does not return (the limit
#: itself is checked between steps, runner.Lease): it is cancelled and its worker
#: restarted. (A call that hangs holding the GIL also stops the worker's heartbeat:
#: the scheduler removes that worker after its worker-ttl, and Dask's retries apply.)
HANG_FACTOR = 1.5
HANG_GRACE_S = 30.0
HANG_POLL_S = 5.0  # s between asking the workers what they execute


def hang_budget(specs: list[RunSpec]) -> float:
    """The wall-clock time, s, after which a task of ``specs`` counts as hung."""
    return HANG_FACTOR * sum(run_timeout(s, sim_time(s.config)) for s in specs) + HANG_GRACE_S


def hung_record(spec: RunSpec, budget: float, worker: str) -> RunRecord:
    """The record of a run whose task gave no result in time: status ``timeout``."""
    return RunRecord(run_id=spec.run_id, index=spec.index, name=spec.name, status="timeout",
                     reason=f"no result within {budget:.6g} s: a call that did not return "
                     f"(its worker {worker} was restarted)", metrics=nan_metrics(),
                     duration=budget, worker=worker, host="", pid=0,
                     started=time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime()))


def _executing(dask_worker: Any) -> list[str]:
    """On a worker (``Client.run``): the keys of the tasks its threads execute now."""
    return [str(ts.key) for ts in dask_worker.state.executing]


class _Watchdog:
    """Cancels tasks that run past their budget and restarts their workers (a thread)."""

    def __init__(self, client: Any) -> None:
        self.client = client
        self.budgets: dict[str, tuple[Any, float]] = {}  # key -> (future, s)
        self.seen: dict[tuple[str, str], float] = {}  # (worker, key) -> seen executing first
        self.hung: dict[str, tuple[str, float]] = {}  # key -> (worker, budget)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="armcosim-watchdog",
                                        daemon=True)

    def watch(self, fut: Any, budget: float) -> None:
        """Watch one task."""
        self.budgets[fut.key] = (fut, budget)

    def start(self) -> None:
        """Start polling the scheduler."""
        self._thread.start()

    def stop(self) -> None:
        """Stop polling (waits for the thread, at most a few seconds)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5 * HANG_POLL_S + 10)

    def _run(self) -> None:
        while not self._stop.wait(HANG_POLL_S):
            try:
                self.check()
            except (OSError, TimeoutError, RuntimeError) as err:  # closing, or unreachable
                log.debug("watchdog: %s", err)

    def check(self) -> None:
        """One poll: cancel what runs past its budget, restart its worker."""
        executing = self.client.run(_executing, on_error="return")
        now = time.monotonic()
        for worker, keys in executing.items():
            if not isinstance(keys, list):  # the worker could not answer (closing)
                continue
            for key in keys:
                entry = self.budgets.get(key)
                if entry is None or key in self.hung:
                    continue
                first = self.seen.setdefault((worker, key), now)
                fut, budget = entry
                if now - first <= budget:
                    continue
                log.warning("task %s gave no result within %.0f s on %s: cancelled, "
                            "worker restarted", key, budget, worker)
                self.hung[key] = (worker, budget)
                self.client.cancel([fut], force=True)
                self.client.restart_workers([worker], raise_for_error=False)


def _events(client: Any) -> list[tuple[float, Any]]:
    try:
        return list(client.get_events("all"))
    except (OSError, TimeoutError) as err:  # the counts are a report, not the results
        log.warning("could not read the scheduler's events: %s", err)
        return []


def _last_event(client: Any) -> float:
    """The scheduler's time stamp of its latest event (-inf if none)."""
    return max((float(stamp) for stamp, _ in _events(client)), default=-math.inf)


def _lost_workers(client: Any, since: float, submitted: dict[str, list[RunSpec]],
                  stats: ExecutionStats) -> None:
    """Workers the scheduler removed unexpectedly after ``since``, and the runs they held.

    Read from the scheduler's ``remove-worker`` events (topic ``all``): a worker that
    died had its tasks (``processing-tasks``) given to another worker by Dask.
    ``since`` is a time stamp of the scheduler's clock (:func:`_last_event`).
    """
    for stamp, msg in _events(client):
        if not isinstance(msg, dict) or msg.get("action") != "remove-worker" or \
                msg.get("expected") or float(stamp) <= since:
            continue
        stats.lost_workers.append(str(msg.get("worker", "?")))
        for key in msg.get("processing-tasks") or ():
            for spec in submitted.get(str(key), ()):
                stats.retried.add(spec.run_id)
