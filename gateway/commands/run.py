"""``armcosim run --config RUN.toml``: one closed-loop run, recorded."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from armcosim.gateway import jsonio

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a command ended by Ctrl-C
HELP = "run one closed-loop experiment from a RUN.toml and record it"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True, type=Path, help="the run configuration (TOML)")
    p.add_argument("--out", type=Path, help="output directory (default: [output] dir)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def run(args: argparse.Namespace) -> int:
    from armcosim.gateway.config import load_run_config
    from armcosim.gateway.experiment import run_experiment

    cfg = load_run_config(args.config)
    out = run_experiment(cfg, output_dir=args.out)
    r = out.result
    if r.status == "interrupted":
        print(f"armcosim run: interrupted at t = {r.sim_time:.3f} s; the recording up to then "
              f"is in {out.directory} (status interrupted)", file=sys.stderr)
        return EXIT_INTERRUPTED
    summary = {
        "name": cfg.name, "controller": cfg.law, "backend": cfg.backend, "status": r.status,
        "reason": r.reason, "rms_error": r.rms_error, "max_error": r.max_error,
        "max_torque": r.max_torque, "real_time_factor": r.real_time_factor,
        "missed_cycles": r.missed_cycles, "steps": r.steps, "recording": str(out.data_file),
    }
    if args.json:
        print(jsonio.dumps(summary))
    else:
        print(format_summary([summary]))
    return 0 if r.status == "completed" else 1


def format_summary(runs: list[dict[str, object]]) -> str:
    """A human table of runs: backend, RMS and max error per joint (mrad), RTF, status."""
    lines = []
    head = "run                 backend     " + "".join(
        f"   j{j} rms/max mrad " for j in range(1, 7))
    lines.append(head + "   RTF  status")
    for s in runs:
        rms = s["rms_error"]
        mx = s["max_error"]
        assert isinstance(rms, list) and isinstance(mx, list)
        cells = "".join(f"  {1e3 * a:7.4f}/{1e3 * b:8.4f}" for a, b in zip(rms, mx, strict=True))
        rtf = s["real_time_factor"]
        assert isinstance(rtf, float)
        lines.append(f"{str(s['name'])[:18]:18s}  {str(s['backend'])[:11]:11s} {cells}  "
                     f"{rtf:5.1f}  {s['status']}" + (f" ({s['reason']})" if s["reason"] else ""))
    return "\n".join(lines)
