"""``armcosim demo``: the README's main job.

Builds the puma560 FMU if needed, runs computed torque and PID (with gravity
compensation) along a four-point path through the FMU at a 1 kHz servo rate,
writes ``build/demo/report.html`` and prints the summary. With another backend
(``--backend sim`` or ``canopen-sim``) the runs and their report go to
``build/demo/<backend>/``, so they never overwrite the FMU demo's.
"""

from __future__ import annotations

import argparse
import sys
from importlib import resources
from pathlib import Path

from armcosim.gateway import jsonio

HELP = "build the puma560 FMU, run computed torque and PID through it, write the report"
EXIT_INTERRUPTED = 130  # 128 + SIGINT
CONFIGS = ("demo_computed_torque.toml", "demo_pid.toml")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, default=Path("build/demo"), help="output directory")
    p.add_argument("--backend", default="fmu",
                   help="backend for both runs: fmu (default), sim or canopen-sim (six "
                        "simulated CiA 402 drives on python-can's virtual bus); other "
                        "backends than fmu write to OUT/<backend>/")


def run(args: argparse.Namespace) -> int:
    import tomllib

    from armcosim.gateway.backends import BACKENDS
    from armcosim.gateway.commands.run import format_summary
    from armcosim.gateway.config import parse_run_config
    from armcosim.gateway.experiment import run_experiment
    from armcosim.gateway.record import check_output_file, prepare_output_dir
    from armcosim.models.errors import InputError

    # a real bus needs a RUN.toml naming it (armcosim run), not the demo's defaults
    choices = ("fmu", "sim", "canopen-sim")
    if args.backend not in choices:
        hint = (": the demo has no CAN bus to name; use canopen-sim, or armcosim run "
                "--config RUN.toml with [backend_options] interface/channel"
                if args.backend in BACKENDS else "")
        raise InputError(f"demo --backend {args.backend!r}: expected one of "
                         f"{', '.join(choices)}{hint}")
    root = args.out if args.backend == "fmu" else args.out / args.backend
    cfgs = []
    for name in CONFIGS:  # both runs checked before either starts
        text = resources.files("armcosim.gateway.configs").joinpath(name).read_text()
        data = tomllib.loads(text)
        data["backend"] = args.backend
        if args.backend != "fmu":
            data.pop("backend_options", None)
        cfgs.append(parse_run_config(data, default_name=name, source=name))
    # every output before the first step; an earlier report goes, so that an
    # interrupted demo never leaves a report that looks like this one's
    report = check_output_file(root / "report.html", "--out")
    for cfg in cfgs:
        prepare_output_dir(root / cfg.name, "--out")
    report.unlink(missing_ok=True)
    summaries, dirs = [], []
    for cfg in cfgs:
        out = run_experiment(cfg, output_dir=root / cfg.name)
        r = out.result
        dirs.append(out.directory)
        if r.status == "interrupted":
            print(f"armcosim demo: interrupted during the {cfg.name} run at t = "
                  f"{r.sim_time:.3f} s; its recording up to then is in {out.directory} "
                  "(status interrupted); no report written", file=sys.stderr)
            return EXIT_INTERRUPTED
        summaries.append({
            "name": cfg.name, "controller": cfg.law, "backend": cfg.backend,
            "rms_error": r.rms_error, "max_error": r.max_error,
            "real_time_factor": r.real_time_factor, "missed_cycles": r.missed_cycles,
            "status": r.status, "reason": r.reason,
        })
    try:
        from armcosim.gateway.report import render_report
    except ImportError:
        report_path = ""
    else:
        report_path = str(render_report(
            dirs, report, title=f"armcosim demo: puma560, {args.backend} backend"))
    if args.json:
        runs = [{k: s[k] for k in ("controller", "backend", "rms_error", "max_error",
                                   "real_time_factor", "missed_cycles")} for s in summaries]
        print(jsonio.dumps({"runs": runs, "report": report_path}))
    else:
        print(format_summary(summaries))
        print(f"report: {report_path or '(renderer not installed)'}")
    return 0 if all(s["status"] == "completed" for s in summaries) else 1
