"""Closed-loop steps per second: controller + FMU through FMPy, 10 s at 1 kHz.

Runs the demo's path (repeated to 10 s) on puma560 for PID (with gravity
compensation) and computed torque, several times each, along three paths, and
reports the median steps per second of each:

* ``gateway``: the gateway's loop (Python) around the arm FMU (the ``fmu`` backend);
  target >= 20 000 steps/s;
* ``ssp``: the loop package of ``armcosim build --loop`` (controller FMU + arm FMU,
  FMI 2) in the gateway's order through FMPy's FMU classes
  (:func:`armcosim.gateway.fmu_loop.ssp.simulate_loop_ssp`);
* ``container``: the container FMU (FMI 3), one ``fmi3DoStep`` per servo step through
  FMPy's own ctypes function object, nothing recorded; target >= 50 000 steps/s.

``--json`` prints one object: ``steps_per_s`` (the gateway's slower law, as before),
``steps_per_s_<path>`` (the slower law of each path) and per-law figures.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import time
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from armcosim.gateway import jsonio
from armcosim.gateway.config import parse_run_config
from armcosim.gateway.control import Servo, ServoConfig
from armcosim.gateway.experiment import make_backend, make_path
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.supervisor import Supervisor

LAWS = {"pid": "demo_pid.toml", "computed_torque": "demo_computed_torque.toml"}


TARGETS = {"gateway": 20000, "ssp": None, "container": 50000}


def _config(config: str, seconds: float | None = None) -> Any:
    data = tomllib.loads(resources.files("armcosim.gateway.configs").joinpath(config)
                         .read_text())
    if seconds is not None:
        data["duration"] = seconds
    return parse_run_config(data, default_name=config.removesuffix(".toml"))


def one_run(config: str, seconds: float) -> float:
    cfg = _config(config)
    backend = make_backend(cfg)
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits),
                       duration=seconds)
    result = loop.run()
    if result.status != "completed":
        raise SystemExit(f"{config}: {result.status} ({result.reason})")
    return result.steps / result.wall_time


def ssp_run(ssp: Path, seconds: float) -> float:
    from armcosim.gateway.fmu_loop.ssp import simulate_loop_ssp

    t0 = time.perf_counter()
    res = simulate_loop_ssp(ssp, stop_time=seconds)
    wall = time.perf_counter() - t0  # includes unzipping and instantiating both FMUs
    if res.stop.any():
        raise SystemExit(f"{ssp}: the loop stopped")
    return float(res.t.shape[0] / wall)


def container_run(fmu: Path, seconds: float) -> float:
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

    md = read_model_description(str(fmu))
    unzipdir = extract(str(fmu))
    try:
        inst = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipdir,
                         modelIdentifier=md.coSimulation.modelIdentifier,
                         instanceName="bench")
        inst.instantiate()
        inst.enterInitializationMode(startTime=0.0)
        inst.exitInitializationMode()
        step = inst._functions["fmi3DoStep"]
        c = inst.component
        flags = [fmi3Boolean() for _ in range(3)]
        last = fmi3Float64()
        refs = [ctypes.byref(f) for f in flags] + [ctypes.byref(last)]
        h = 1e-3
        n = round(seconds / h)
        t0 = time.perf_counter()
        for k in range(n):
            if step(c, k * h, h, True, *refs) > 1:
                raise SystemExit(f"{fmu}: fmi3DoStep failed at step {k}")
        wall = time.perf_counter() - t0
        inst.terminate()
        inst.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return n / wall


def _stats(rates: list[float]) -> dict[str, float]:
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates)}


def main() -> None:
    from armcosim.gateway.fmu_loop.package import build_loop

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per run")
    args = ap.parse_args()
    figures: dict[str, dict[str, dict[str, float]]] = {p: {} for p in TARGETS}
    for law, config in LAWS.items():
        one_run(config, 0.2)  # warm-up: builds and caches the FMU
        figures["gateway"][law] = _stats([one_run(config, args.seconds)
                                          for _ in range(args.repeats)])
        # the loop package of the same run, stretched to the bench's length
        pkg = build_loop(_config(config, args.seconds))
        figures["ssp"][law] = _stats([ssp_run(pkg.ssp, args.seconds)
                                      for _ in range(args.repeats)])
        figures["container"][law] = _stats([container_run(pkg.container, args.seconds)
                                            for _ in range(args.repeats)])
    slower = {p: min(f["median"] for f in laws.values()) for p, laws in figures.items()}
    if args.json:
        out: dict[str, Any] = {"steps_per_s": slower["gateway"],
                               "steps_per_s_pid": figures["gateway"]["pid"]["median"],
                               "steps_per_s_computed_torque":
                                   figures["gateway"]["computed_torque"]["median"],
                               "repeats": args.repeats, "seconds": args.seconds,
                               "target": TARGETS["gateway"]}
        for p in TARGETS:
            out[f"steps_per_s_{p}"] = slower[p]
            out[f"target_{p}"] = TARGETS[p]
            out[p] = figures[p]
        print(jsonio.dumps(out))
        return
    print(f"{'path':10s} {'law':16s} {'median':>10s} {'min':>10s} {'max':>10s}  steps/s "
          f"({args.repeats} x {args.seconds:g} s at 1 kHz, via FMPy)")
    for p, laws in figures.items():
        for law, f in laws.items():
            print(f"{p:10s} {law:16s} {f['median']:10.0f} {f['min']:10.0f} {f['max']:10.0f}")
    for p, rate in slower.items():
        target = TARGETS[p]
        goal = f" (target >= {target})" if target else ""
        print(f"{p}: slower law {rate:.0f} steps/s{goal}")


if __name__ == "__main__":
    main()
