"""Campaign throughput on Dask: runs per second with 1 and 2 workers, same 100-run campaign.

Run from the repository root (not part of CI)::

    python -m bench.sweep                  # table
    python -m bench.sweep --json           # exactly one JSON object on stdout
    python -m bench.sweep --runs 100 --repeats 5 --sim-time 0.5

The campaign: the demo's computed-torque base on the ``sim`` backend at 1 kHz, one
path segment plus 0.2 s of settling (``--sim-time`` s simulated per run), Monte
Carlo (seed 1) over the payload mass and inertia of link 6, joint 2's viscous
friction and the derivative gain. Two LocalClusters (127.0.0.1) are started
first, with 1 and with 2 single-threaded worker processes, the same settings
(``start_local_cluster``); each runs a small campaign untimed first (one run per
task, every worker takes part), so that the workers of both have opened their
backends (warm, as in a long campaign). The timed rounds alternate between them,
so that a change of the machine's load hits both alike, and each round is a
fresh campaign (no resumption). ``runs_per_s`` is runs over the wall-clock time
from submitting the first task to receiving the last result (without expanding
the campaign and writing its files); every figure is the median over the rounds.

Other processes may share the cores: the CPU time the workers got per wall-clock
second is reported beside the rates (ideal: 1.0 and 2.0), and so is the CPU of
this process (scheduler, nannies and client), which shares the cores; the
CPU-milliseconds per run of this process, of the workers and of both (the figure
a busy machine disturbs least; the whole campaign call); the runs per CPU-second
of the workers, and, separately, the median over the rounds in which the workers
had their cores (>= 0.9 CPU-s per second each). The same campaign in this
process without Dask (``serial``) gives the overhead of the distribution. The
script checks that every configuration gives the same per-run metrics.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from armcosim.gateway import jsonio
from armcosim.gateway.campaign import (
    Campaign,
    parse_campaign,
    reproducible_columns,
    run_campaign,
    start_local_cluster,
)

ZERO = [0.0] * 6
TARGET = [0.3, -0.3, 0.3, 0.4, -0.4, 0.5]
SETTLE = 0.2  # s


def campaign(out: Path, *, runs: int, sim_time: float) -> Campaign:
    """The benchmark campaign, writing into ``out``."""
    data: dict[str, Any] = {
        "name": "bench",
        "base": "demo_computed_torque",
        "unset": ["backend_options.fmi"],
        "override": {"backend": "sim", "settle": SETTLE,
                     "rates": {"servo_hz": 1000.0, "path_hz": 100.0},
                     "trajectory": {"points": [ZERO, TARGET],
                                    "durations": [max(sim_time - SETTLE, 0.05)]}},
        "sampling": {"method": "monte_carlo", "n": runs, "seed": 1},
        "parameters": {
            "plant.m[6]": {"low": 0.0, "high": 2.0},
            "plant.I_zz[6]": {"dist": "loguniform", "low": 1e-5, "high": 1e-2},
            "plant.B[2]": {"dist": "normal", "mean": 1.0, "std": 0.1, "low": 0.7, "high": 1.3,
                           "apply": "scale"},
            "controller.kd": {"low": 30.0, "high": 50.0},
        },
        "criteria": {"max_error": 5e-3},
        "output": {"html": False, "junit": False},
    }
    return parse_campaign(data, output_dir=out)


def _metrics(rows: list[dict[str, Any]]) -> list[list[float]]:
    cols = reproducible_columns()
    return [[r[c] for c in cols] for r in rows]


def _same(a: list[list[float]], b: list[list[float]]) -> bool:
    return all(x == y or (x != x and y != y) for ra, rb in zip(a, b, strict=True)
               for x, y in zip(ra, rb, strict=True))


def measure(runs: int, repeats: int, sim_time: float) -> dict[str, Any]:
    """Run the benchmark; returns the figures (see the module docstring)."""
    dist: Any = importlib.import_module("distributed")
    tmp = Path(tempfile.mkdtemp(prefix="armcosim-bench-sweep-"))
    t0 = time.perf_counter()
    clusters = {n: start_local_cluster(n) for n in (1, 2)}
    clients = {n: dist.Client(c) for n, c in clusters.items()}
    startup = time.perf_counter() - t0
    import psutil

    procs = {n: [psutil.Process(pid) for pid in clients[n].run(os.getpid).values()]
             for n in clients}
    procs_serial = [psutil.Process()]
    # Warm both clusters alike before timing: each worker opens its backend and
    # controller model once (kept between campaigns); one run per task, so that
    # every worker gets some.
    for n, client in clients.items():
        warm = run_campaign(campaign(tmp / f"warm-{n}", runs=4 * n, sim_time=sim_time),
                            client=client, resume=False, chunk=1)
        if len(warm.workers) != n:
            raise RuntimeError(f"warm-up: {len(warm.workers)} of {n} workers took part")
    rates: dict[str, list[float]] = {"1": [], "2": [], "serial": []}
    cpu_share: dict[str, list[float]] = {"1": [], "2": [], "serial": []}
    client_share: dict[str, list[float]] = {"1": [], "2": []}
    # CPU-seconds per run, ms: this process (client, scheduler and nannies; serial: the
    # runs) and the workers, summed over the whole campaign call
    cpu_ms: dict[str, dict[str, list[float]]] = {
        k: {"client_process": [], "workers": [], "total": []} for k in ("1", "2", "serial")}
    me = psutil.Process()
    reference: list[list[float]] | None = None
    identical = True
    try:
        for r in range(repeats):
            for label in ("1", "2", "serial"):
                c = campaign(tmp / f"{label}-{r}", runs=runs, sim_time=sim_time)
                ps = procs_serial if label == "serial" else procs[int(label)]
                cpu0 = sum(sum(p.cpu_times()[:2]) for p in ps)
                mine0 = sum(me.cpu_times()[:2])
                if label == "serial":
                    s = run_campaign(c, serial=True, resume=False)
                else:
                    s = run_campaign(c, client=clients[int(label)], resume=False)
                cpu = sum(sum(p.cpu_times()[:2]) for p in ps) - cpu0
                mine = sum(me.cpu_times()[:2]) - mine0
                work = 0.0 if label == "serial" else cpu
                for part, value in (("client_process", mine), ("workers", work),
                                    ("total", mine + work)):
                    cpu_ms[label][part].append(1e3 * value / runs)
                # serial: this process also expanded the campaign and wrote its files
                cpu_share[label].append(cpu / s.wall_time)
                if label != "serial":  # the scheduler and the client: this process
                    client_share[label].append((sum(me.cpu_times()[:2]) - mine0) / s.wall_time)
                if s.executed != runs:
                    raise RuntimeError(f"{label}: {s.executed} of {runs} runs were carried out")
                rates[label].append(s.runs_per_s)
                got = _metrics(s.rows)
                if reference is None:
                    reference = got
                identical = identical and _same(reference, got)
                steps = s.rows[0]["steps"]
    finally:
        for client in clients.values():
            client.close()
        for cluster in clusters.values():
            cluster.close()
    med = {k: statistics.median(v) for k, v in rates.items()}
    # Diagnostics for a shared machine (the figures above are the plain medians):
    # runs per CPU-second of the workers, and the rounds in which the workers had
    # (nearly) their cores, >= 90 % of one core per worker.
    per_cpu = {k: statistics.median(r / c for r, c in zip(rates[k], cpu_share[k], strict=True))
               for k in rates}
    free = {k: [r for r, c in zip(rates[k], cpu_share[k], strict=True) if c >= 0.9 * int(k)]
            for k in ("1", "2")}
    return {
        "runs": runs, "repeats": repeats, "sim_time_per_run": sim_time,
        "servo_steps_per_run": steps, "cores": os.cpu_count(),
        "load_average": os.getloadavg()[0],
        "runs_per_s_1": med["1"], "runs_per_s_2": med["2"],
        "runs_per_s_serial": med["serial"], "speedup_2_over_1": med["2"] / med["1"],
        "dask_overhead_1": 1.0 - med["1"] / med["serial"],
        "rounds_runs_per_s": rates, "cluster_startup_s": startup,
        "worker_cpu_per_wall_s": {k: statistics.median(v) for k, v in cpu_share.items()},
        "rounds_worker_cpu_per_wall_s": cpu_share,
        "runs_per_worker_cpu_s": per_cpu,
        "uncontended_rounds": {k: len(v) for k, v in free.items()},
        "uncontended_runs_per_s": {k: statistics.median(v) if v else None
                                   for k, v in free.items()},
        "scheduler_client_cpu_per_wall_s": {k: statistics.median(v)
                                            for k, v in client_share.items()},
        "cpu_ms_per_run": {k: {part: statistics.median(v) for part, v in d.items()}
                           for k, d in cpu_ms.items()},
        "rounds_cpu_ms_per_run": cpu_ms,
        "identical_metrics": identical,
    }


def main(argv: list[str] | None = None) -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=100, help="runs per campaign (default 100)")
    p.add_argument("--repeats", type=int, default=3, help="timed rounds (default 3, >= 3)")
    p.add_argument("--sim-time", type=float, default=0.5,
                   help="simulated seconds per run (default 0.5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    logging.getLogger("distributed").setLevel(logging.WARNING)
    if args.repeats < 3 or args.runs < 1 or not args.sim_time > SETTLE:
        p.error(f"--repeats >= 3, --runs >= 1 and --sim-time > {SETTLE} s")
    res = measure(args.runs, args.repeats, args.sim_time)
    if args.json:
        print(jsonio.dumps(res))
        return 0 if res["identical_metrics"] else 1
    print(f"campaign: {res['runs']} runs of {res['sim_time_per_run']} s simulated "
          f"({res['servo_steps_per_run']} servo steps), {res['repeats']} rounds, "
          f"{res['cores']} cores, load average {res['load_average']:.2f}")
    print(f"{'':24s}{'runs/s (median)':>16s}   rounds")
    for label, key in (("serial, this process", "serial"), ("Dask, 1 worker", "1"),
                       ("Dask, 2 workers", "2")):
        rounds = " ".join(f"{v:6.2f}" for v in res["rounds_runs_per_s"][key])
        value = res["runs_per_s_serial"] if key == "serial" else res[f"runs_per_s_{key}"]
        print(f"{label:24s}{value:16.2f}   {rounds}")
    print(f"speed-up 2 workers / 1 worker: {res['speedup_2_over_1']:.2f} "
          f"(Dask overhead with 1 worker: {100 * res['dask_overhead_1']:.1f} %)")
    share = res["worker_cpu_per_wall_s"]
    sched = res["scheduler_client_cpu_per_wall_s"]
    print(f"CPU the workers got per wall-clock second (ideal: 1 and 2): 1 worker "
          f"{share['1']:.2f}, 2 workers {share['2']:.2f}; scheduler + client: "
          f"{sched['1']:.2f}, {sched['2']:.2f}")
    per_cpu, free = res["runs_per_worker_cpu_s"], res["uncontended_runs_per_s"]
    print(f"runs per CPU-second of the workers: serial {per_cpu['serial']:.2f}, "
          f"1 worker {per_cpu['1']:.2f}, 2 workers {per_cpu['2']:.2f}")
    counts = res["uncontended_rounds"]
    if free["1"] and free["2"]:
        print(f"rounds where the workers had their cores (>= 0.9 CPU-s/s each): 1 worker "
              f"{counts['1']}, median {free['1']:.2f} runs/s; 2 workers {counts['2']}, median "
              f"{free['2']:.2f} runs/s; ratio {free['2'] / free['1']:.2f}")
    else:
        print(f"rounds where the workers had their cores: 1 worker {counts['1']}, "
              f"2 workers {counts['2']} (the machine was busy)")
    ms = res["cpu_ms_per_run"]
    print("CPU ms per run (this process: client, scheduler, nannies / workers / total): "
          + "; ".join(f"{k} {ms[k]['client_process']:.2f} / {ms[k]['workers']:.2f} / "
                      f"{ms[k]['total']:.2f}" for k in ("serial", "1", "2")))
    print(f"cluster start-up (both clusters): {res['cluster_startup_s']:.1f} s; "
          f"identical per-run metrics: {res['identical_metrics']}")
    return 0 if res["identical_metrics"] else 1


if __name__ == "__main__":
    sys.exit(main())
