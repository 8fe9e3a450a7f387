"""Closed-loop steps per second: controller + FMU through FMPy, 10 s at 1 kHz.

Runs the demo's path (repeated to 10 s) on puma560 through the FMU backend for PID
(with gravity compensation) and computed torque, several times each, and reports
the median steps per second. ``--json`` prints one object with ``steps_per_s``
(the slower law) and the per-law figures. Target: >= 20 000 steps/s.
"""

from __future__ import annotations

import argparse
import statistics
import tomllib
from importlib import resources

from armcosim.gateway import jsonio
from armcosim.gateway.config import parse_run_config
from armcosim.gateway.control import Servo, ServoConfig
from armcosim.gateway.experiment import make_backend, make_path
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.supervisor import Supervisor

LAWS = {"pid": "demo_pid.toml", "computed_torque": "demo_computed_torque.toml"}


def one_run(config: str, seconds: float) -> float:
    data = tomllib.loads(resources.files("armcosim.gateway.configs").joinpath(config)
                         .read_text())
    cfg = parse_run_config(data)
    backend = make_backend(cfg)
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits),
                       duration=seconds)
    result = loop.run()
    if result.status != "completed":
        raise SystemExit(f"{config}: {result.status} ({result.reason})")
    return result.steps / result.wall_time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per run")
    args = ap.parse_args()
    figures = {}
    for law, config in LAWS.items():
        one_run(config, 0.2)  # warm-up: builds and caches the FMU
        rates = [one_run(config, args.seconds) for _ in range(args.repeats)]
        figures[law] = {"median": statistics.median(rates), "min": min(rates),
                        "max": max(rates)}
    slower = min(f["median"] for f in figures.values())
    if args.json:
        print(jsonio.dumps({"steps_per_s": slower,
                          "steps_per_s_pid": figures["pid"]["median"],
                          "steps_per_s_computed_torque": figures["computed_torque"]["median"],
                          "repeats": args.repeats, "seconds": args.seconds,
                          "target": 20000}))
        return
    print(f"{'law':18s} {'median':>10s} {'min':>10s} {'max':>10s}  steps/s "
          f"({args.repeats} x {args.seconds:g} s at 1 kHz, FMU via FMPy)")
    for law, f in figures.items():
        print(f"{law:18s} {f['median']:10.0f} {f['min']:10.0f} {f['max']:10.0f}")
    print(f"slower law: {slower:.0f} steps/s (target >= 20000)")


if __name__ == "__main__":
    main()
