"""``armcosim sweep --config SWEEP.toml``: a campaign of closed-loop runs on Dask.

Every run of the campaign is validated before the first one starts. By default a
Dask ``LocalCluster`` on 127.0.0.1 with one worker per core carries them out;
``--scheduler tcp://HOST:PORT`` uses an existing cluster, ``--serial`` this process.
Finished runs are journaled as they come back: run the same command again after
an interruption and only the missing runs are carried out (``--fresh`` starts over).

Writes ``results.parquet`` (one row per run), ``junit.xml`` (one test case per
run), ``report.html``, ``campaign.json`` (the design and how it was executed: lost
workers, retried runs, timeouts), with ``[analysis]`` ``sensitivity.json`` and, with
``--timeseries``, each run's recording. Exit code 0 when every run passes, 1 when
one fails, 2 for an invalid campaign.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from pathlib import Path
from typing import Any

from armcosim.gateway import jsonio

HELP = ("run a campaign of closed-loop runs (grid, Latin hypercube, Sobol', Halton, Monte "
        "Carlo; Saltelli / Morris for sensitivity analysis) on Dask")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, type=Path, help="the campaign (SWEEP.toml)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of the local cluster on 127.0.0.1 "
                            f"(default: execution.workers, else the cores: {os.cpu_count()})")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="use the existing Dask cluster of this scheduler")
    where.add_argument("--serial", action="store_true",
                       help="run everything in this process, one run after the other")
    p.add_argument("--chunk", type=int, metavar="N", help="runs per Dask task (default: auto)")
    p.add_argument("--out", type=Path, help="output directory (default: [output] dir)")
    p.add_argument("--fresh", action="store_true",
                   help="delete earlier results of this campaign instead of resuming")
    p.add_argument("--timeseries", action="store_true", default=None,
                   help="also keep every run's recorded time series")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True,
                disable=not sys.stderr.isatty())


def run(args: argparse.Namespace) -> int:
    from armcosim.gateway.campaign import load_campaign, run_campaign
    from armcosim.gateway.campaign.spec import check_scheduler
    from armcosim.gateway.errors import ConfigError

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: expected at least 1")
    if args.chunk is not None and args.chunk < 1:
        raise ConfigError(f"--chunk {args.chunk}: expected at least 1")
    if args.scheduler is not None:
        check_scheduler("--scheduler", args.scheduler)
    campaign = load_campaign(args.config, output_dir=args.out, timeseries=args.timeseries)
    from armcosim.gateway.record import check_output_dir

    check_output_dir(campaign.output_dir, "--out" if args.out is not None else "output.dir")
    logging.getLogger("distributed").setLevel(logging.WARNING)  # no INFO chatter on stderr
    bar = _bar(len(campaign.runs), not args.no_progress)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.n = done
            bar.refresh()

    quiet: Any = contextlib.nullcontext()
    if not args.serial and args.scheduler is None:
        import dask

        from armcosim.gateway.interrupts import DASK_PRELOAD

        quiet = dask.config.set(DASK_PRELOAD)  # the local workers ignore Ctrl-C
    try:
        with quiet:
            summary = run_campaign(campaign, workers=args.workers, scheduler=args.scheduler,
                                   serial=args.serial, resume=not args.fresh,
                                   chunk=args.chunk, progress=progress)
    except KeyboardInterrupt:
        print(f"armcosim sweep: interrupted; the finished runs are kept in "
              f"{campaign.output_dir / 'journal.jsonl'}: run the same command to resume",
              file=sys.stderr)
        return 130
    finally:
        if bar is not None:
            bar.close()
    if args.json:
        print(jsonio.dumps(summary.to_json()))
    else:
        print(f"sweep {summary.name}: {summary.total} runs ({summary.skipped} finished before, "
              f"{summary.executed} run now in {summary.wall_time:.1f} s on "
              f"{summary.n_workers} worker(s)): {summary.passed} pass, "
              f"{summary.failed} fail, {summary.errors} error")
        if summary.lost_workers:
            print(f"  {len(summary.lost_workers)} worker(s) lost during the sweep "
                  f"({', '.join(summary.lost_workers)}); {summary.retried_runs} run(s) "
                  "retried on other workers")
        if summary.timeouts:
            print(f"  {summary.timeouts} run(s) timed out (execution.run_timeout)")
        from armcosim.gateway.campaign.report import severity

        bad = [r for r in summary.rows if r["verdict"] != "pass"]
        bad.sort(key=lambda r: severity(r, campaign.criteria), reverse=True)
        for r in bad[:10]:
            print(f"  {r['name']:24s} {r['verdict']:5s} {r['message'][:160]}")
        if len(bad) > 10:
            print(f"  … and {len(bad) - 10} more")
        print(f"results: {summary.dataset}")
        if summary.junit:
            print(f"junit:   {summary.junit}")
        if summary.html:
            print(f"report:  {summary.html}")
        if summary.sensitivity:
            print(f"sensitivity: {summary.sensitivity}")
    return 0 if summary.passed == summary.total else 1
