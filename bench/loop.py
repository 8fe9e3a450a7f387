"""Closed-loop steps per second: controller + FMU through FMPy, 10 s at 1 kHz.

Runs the demo's path (repeated to 10 s) on puma560 for PID (with gravity
compensation) and computed torque, several times each, along three paths, and
reports the median steps per second of each:

* ``gateway``: the gateway's loop (Python) around the arm FMU (the ``fmu`` backend);
  target >= 80 000 steps/s; also per second of the loop thread's CPU time
  (``time.thread_time``: on a shared machine the wall time also counts waiting for a
  CPU);
* ``ssp``: the loop package of ``armcosim build --loop`` (controller FMU + arm FMU,
  FMI 2) in the gateway's order through FMPy's FMU classes
  (:func:`armcosim.gateway.fmu_loop.ssp.simulate_loop_ssp`);
* ``container``: the container FMU (FMI 3), one ``fmi3DoStep`` per servo step through
  FMPy's own ctypes function object, nothing recorded; target >= 50 000 steps/s.

Then the ``fmu`` backend's per-step overhead: one servo step's set ``tau`` + ``doStep``
+ get ``q, qd, qdd`` on one FMU instance through the three paths there are, rounds
interleaved: FMPy's wrapper methods (``setFloat64``, ``doStep``, ``getFloat64``), FMPy's
typed ctypes function objects (``argtypes`` convert every argument), and the backend's
raw calls with prebuilt arguments (what ``gateway/backends/fmu.py`` runs).

``--json`` prints one object: ``steps_per_s`` (the gateway's slower law, as before),
``steps_per_s_cpu`` (the same per CPU second), ``steps_per_s_<path>`` (the slower law
of each path), per-law figures, ``calls`` (µs per step of each call path, wall and
CPU), ``floor`` (the raw calls alone, the FMU's own cost per step: steps per second of
them, and the gateway's CPU µs per step above them, i.e. the loop's Python overhead;
same run) and the load average.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import statistics
import time
import tomllib
from collections.abc import Callable
from importlib import resources
from pathlib import Path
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


TARGETS = {"gateway": 80000, "ssp": None, "container": 50000}
CPU_RATES: list[float] = []  # the gateway runs' steps per CPU second, in order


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
    c0 = time.thread_time()
    result = loop.run()
    cpu = time.thread_time() - c0
    if result.status != "completed":
        raise SystemExit(f"{config}: {result.status} ({result.reason})")
    CPU_RATES.append(result.steps / cpu)
    return result.steps / result.wall_time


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
    ap.add_argument("--call-rounds", type=int, default=9)
    ap.add_argument("--call-steps", type=int, default=3000)
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    figures: dict[str, dict[str, dict[str, float]]] = {p: {} for p in TARGETS}
    for law, config in LAWS.items():
        one_run(config, 0.2)  # warm-up: builds and caches the FMU
        CPU_RATES.clear()
        figures["gateway"][law] = _stats([one_run(config, args.seconds)
                                          for _ in range(args.repeats)])
        figures["gateway"][law]["median_cpu"] = statistics.median(CPU_RATES)
        # the loop package of the same run, stretched to the bench's length
        pkg = build_loop(_config(config, args.seconds))
        assert pkg.container is not None  # build_loop's default: the FMI 3 container
        figures["ssp"][law] = _stats([ssp_run(pkg.ssp, args.seconds)
                                      for _ in range(args.repeats)])
        figures["container"][law] = _stats([container_run(pkg.container, args.seconds)
                                            for _ in range(args.repeats)])
    calls = call_paths(args.call_rounds, args.call_steps)
    load = [load0, os.getloadavg()[0]]
    slower = {p: min(f["median"] for f in laws.values()) for p, laws in figures.items()}
    slower_cpu = min(f["median_cpu"] for f in figures["gateway"].values())
    raw = calls["raw_prebuilt"]
    floor = {"steps_per_s": 1e6 / raw["us"], "steps_per_s_cpu": 1e6 / raw["cpu_us"],
             "gateway_overhead_cpu_us": 1e6 / slower_cpu - raw["cpu_us"]}
    if args.json:
        out: dict[str, Any] = {"steps_per_s": slower["gateway"], "floor": floor,
                               "steps_per_s_cpu": slower_cpu, "calls": calls,
                               "load_average": load, "cpus": os.cpu_count(),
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
    print("gateway per second of the loop thread's CPU time: " + ", ".join(
        f"{law} {f['median_cpu']:.0f}" for law, f in figures["gateway"].items()))
    print(f"\n{'set + doStep + get':18s} {'wall µs':>10s} {'cpu µs':>10s} {'cpu / raw':>10s}  "
          f"(medians of {args.call_rounds} x {args.call_steps} steps, FMI 3, fmu backend)")
    for name, c in calls.items():
        print(f"{name:18s} {c['us']:10.2f} {c['cpu_us']:10.2f} "
              f"{c['cpu_us'] / raw['cpu_us']:10.2f}")
    print(f"floor (the raw calls alone): {floor['steps_per_s']:.0f} steps/s, "
          f"{floor['steps_per_s_cpu']:.0f} per CPU second; the gateway's loop adds "
          f"{floor['gateway_overhead_cpu_us']:.2f} CPU µs per step")
    print(f"load average {load[0]:.2f} -> {load[1]:.2f} on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
