"""Closed-loop steps per second: controller + FMU through FMPy, 10 s at 1 kHz.

Runs the demo's path (repeated to 10 s) on puma560 through the FMU backend for PID
(with gravity compensation) and computed torque, several times each, and reports
the median steps per second, by wall-clock time and by the loop thread's CPU time
(``time.thread_time``: on a shared machine the wall time also counts waiting for a
CPU). Then the FMU backend's per-step overhead: one servo step's set ``tau`` +
``doStep`` + get ``q, qd, qdd`` on the same FMU instance through the three paths
there are, rounds interleaved: FMPy's wrapper methods (``setFloat64``, ``doStep``,
``getFloat64``), FMPy's typed ctypes function objects (``argtypes`` convert every
argument), and the backend's raw calls with prebuilt arguments (what
``gateway/backends/fmu.py`` runs). ``--json`` prints one object with ``steps_per_s``
(the slower law, wall time), ``steps_per_s_cpu``, the per-law figures and ``calls``.
Target: >= 80 000 steps/s.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import time
import tomllib
from collections.abc import Callable
from importlib import resources
from typing import Any

from armcosim.gateway import jsonio
from armcosim.gateway.backends.fmu import FmuBackend
from armcosim.gateway.config import parse_run_config
from armcosim.gateway.control import Servo, ServoConfig
from armcosim.gateway.experiment import make_backend, make_path
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.supervisor import Supervisor
from armcosim.models.robot import load_robot_spec

LAWS = {"pid": "demo_pid.toml", "computed_torque": "demo_computed_torque.toml"}
TARGET = 80000


def one_run(config: str, seconds: float) -> tuple[float, float]:
    """(steps per wall second, steps per CPU second of the loop's thread)."""
    data = tomllib.loads(resources.files("armcosim.gateway.configs").joinpath(config)
                         .read_text())
    cfg = parse_run_config(data)
    backend = make_backend(cfg)
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits),
                       duration=seconds)
    c0 = time.thread_time()
    result = loop.run()
    cpu = time.thread_time() - c0
    if result.status != "completed":
        raise SystemExit(f"{config}: {result.status} ({result.reason})")
    return result.steps / result.wall_time, result.steps / cpu


def call_paths(rounds: int, steps: int) -> dict[str, dict[str, float]]:
    """µs per set + doStep + get through each path (medians over rounds; wall, CPU)."""
    be = FmuBackend(load_robot_spec("puma560"), period=1e-3, fmi=3, h_internal=1e-3)
    be.enable()
    fmu: Any = be._fmu
    n_in, n_out = len(be._vr_in), len(be._vr_out)
    vr_in, vr_out = list(be._vr_in), list(be._vr_out)
    tau = [0.0] * n_in
    fns = fmu._functions
    f_set, f_step, f_get = fns["fmi3SetFloat64"], fns["fmi3DoStep"], fns["fmi3GetFloat64"]
    buf_in = (ctypes.c_double * n_in)()
    flags = [ctypes.c_bool() for _ in range(3)]
    last = ctypes.c_double()
    period = be.period
    clock = [0]  # the FMU's time only moves forward, whichever path steps it

    def wrapper() -> None:
        t = clock[0] * period
        fmu.setFloat64(vr_in, tau)
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=period)
        fmu.getFloat64(vr_out)
        clock[0] += 1

    def typed() -> None:
        t = clock[0] * period
        f_set(be._c, be._vr_in, n_in, buf_in, n_in)
        f_step(be._c, t, period, True, ctypes.byref(flags[0]), ctypes.byref(flags[1]),
               ctypes.byref(flags[2]), ctypes.byref(last))
        f_get(be._c, be._vr_out, n_out, be._buf_out, n_out)
        clock[0] += 1

    def raw() -> None:
        be._t_c.value = clock[0] * period
        fn, args = be._set_call
        fn(*args)
        fn, args = be._step_call
        fn(*args)
        fn, args = be._get_call
        fn(*args)
        clock[0] += 1

    paths: dict[str, Callable[[], None]] = {"fmpy_wrapper": wrapper, "fmpy_typed": typed,
                                            "raw_prebuilt": raw}
    wall: dict[str, list[float]] = {k: [] for k in paths}
    cpu: dict[str, list[float]] = {k: [] for k in paths}
    for r in range(rounds + 1):
        for name, fn in paths.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            for _ in range(steps):
                fn()
            t1, c1 = time.perf_counter(), time.thread_time()
            if r > 0:  # round 0 warms up
                wall[name].append((t1 - t0) / steps * 1e6)
                cpu[name].append((c1 - c0) / steps * 1e6)
    be.shutdown()
    return {name: {"us": statistics.median(wall[name]), "cpu_us": statistics.median(cpu[name])}
            for name in paths}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated time per run")
    ap.add_argument("--call-rounds", type=int, default=9)
    ap.add_argument("--call-steps", type=int, default=3000)
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    figures: dict[str, dict[str, float]] = {}
    for law, config in LAWS.items():
        one_run(config, 0.2)  # warm-up: builds and caches the FMU
        runs = [one_run(config, args.seconds) for _ in range(args.repeats)]
        rates = [w for w, _ in runs]
        cpu_rates = [c for _, c in runs]
        figures[law] = {"median": statistics.median(rates), "min": min(rates),
                        "max": max(rates), "median_cpu": statistics.median(cpu_rates)}
    calls = call_paths(args.call_rounds, args.call_steps)
    load = [load0, os.getloadavg()[0]]
    slower = min(f["median"] for f in figures.values())
    slower_cpu = min(f["median_cpu"] for f in figures.values())
    if args.json:
        print(jsonio.dumps({"steps_per_s": slower, "steps_per_s_cpu": slower_cpu,
                            "steps_per_s_pid": figures["pid"]["median"],
                            "steps_per_s_computed_torque": figures["computed_torque"]["median"],
                            "laws": figures, "calls": calls,
                            "repeats": args.repeats, "seconds": args.seconds,
                            "load_average": load, "cpus": os.cpu_count(), "target": TARGET}))
        return
    print(f"{'law':18s} {'median':>10s} {'min':>10s} {'max':>10s} {'cpu':>10s}  steps/s "
          f"({args.repeats} x {args.seconds:g} s at 1 kHz, FMU via FMPy; cpu: per second "
          "of the loop thread's CPU time)")
    for law, f in figures.items():
        print(f"{law:18s} {f['median']:10.0f} {f['min']:10.0f} {f['max']:10.0f} "
              f"{f['median_cpu']:10.0f}")
    print(f"slower law: {slower:.0f} steps/s wall, {slower_cpu:.0f} per CPU second "
          f"(target >= {TARGET})")
    raw = calls["raw_prebuilt"]
    print(f"\n{'set + doStep + get':18s} {'wall µs':>10s} {'cpu µs':>10s} {'cpu / raw':>10s}  "
          f"(medians of {args.call_rounds} x {args.call_steps} steps, FMI 3)")
    for name, c in calls.items():
        print(f"{name:18s} {c['us']:10.2f} {c['cpu_us']:10.2f} "
              f"{c['cpu_us'] / raw['cpu_us']:10.2f}")
    print(f"load average {load[0]:.2f} -> {load[1]:.2f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
