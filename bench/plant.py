"""Per-period cost of the arm plant: the C step (``acs_plant_step``) vs the Python loop.

Run from the repository root (not part of CI)::

    python -m bench.plant            # table
    python -m bench.plant --json     # one JSON object

The ``sim`` backend (and, through it, every simulated drive, whose plant is a ``sim``
backend stepped once per inner step) advances one servo period in one C call: the
inner RK4 steps of ``acs_rk4``, then ``acs_accel_sim`` at the new state
(``models/csrc/plant.c``). The Python path is the loop it replaced, kept here as a
subclass: ``acs_rk4`` called from Python once per inner step through
:class:`~armcosim.models.arm.GeneratedFunction`, then ``acs_accel_sim``. Both are
timed as ``SimBackend.advance()`` (what a caller pays per period) on puma560, the
rounds of the two paths interleaved so that a shared machine's load falls on both;
medians over rounds of the wall time and of the thread's CPU time, the ratios
C / Python from the same run (``holds`` judges the wall-time ratio). Acceptance: C <= 1/4
of the Python path for the drives' configuration (1 inner step per call, 4 calls per
4 ms SYNC) and for the 4-inner-step period.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any

from armcosim.gateway import jsonio
from armcosim.gateway.backends.sim import SimBackend
from armcosim.models.robot import load_robot_spec

# (label, servo period s, h_internal s)
CASES = (("drive inner step (1 ms, 1 RK4 step)", 1e-3, 1e-3),
         ("servo period 4 ms, 4 RK4 steps", 4e-3, 1e-3),
         ("servo period 1 ms, 4 RK4 steps", 1e-3, 2.5e-4))
TARGET = 0.25


class PythonLoopSim(SimBackend):
    """The sim backend's advance before the C step (for comparison only): the same
    Python work per period as then (two input copies and three state copies per
    period, a GeneratedFunction call per inner step), into the same buffers."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._fn = self.arm.function("rk4")
        self._accel = self.arm.function("accel_sim")

    def _advance_internal(self) -> None:
        n = 6
        q, qd = self._x[:n].copy(), self._x[n:].copy()
        for _ in range(self.n_sub):
            q1, qd1 = self._fn([q, qd, self._tau, self._h_arr, self.arm.k], 1)
            q, qd = q1[0], qd1[0]
        self._x[:n] = q  # the state's arrays are views of this buffer
        self._x[n:] = qd
        self.state.t = self.t + self.period
        (qdd,) = self._accel([q, qd, self._tau, self.arm.k], 1)
        self._buf[2 * n:] = qdd[0]


def time_round(be: SimBackend, periods: int) -> tuple[float, float]:
    """(wall, CPU) µs per ``advance()`` over ``periods`` periods from a fresh reset.

    The CPU time is this thread's (``time.thread_time``): on a shared machine the wall
    time also counts the time the thread waited for a CPU."""
    be.reset()
    be.enable()
    adv = be.advance
    c0, t0 = time.thread_time(), time.perf_counter()
    for _ in range(periods):
        adv()
    t1, c1 = time.perf_counter(), time.thread_time()
    return (t1 - t0) / periods * 1e6, (c1 - c0) / periods * 1e6


def run_case(period: float, h: float, rounds: int, periods: int) -> dict[str, Any]:
    spec = load_robot_spec("puma560")
    c_be = SimBackend(spec, period=period, h_internal=h)
    py_be = PythonLoopSim(spec, period=period, h_internal=h)
    time_round(c_be, 100)  # warm-up
    time_round(py_be, 100)
    c_us, py_us, c_cpu, py_cpu = [], [], [], []
    for _ in range(rounds):
        wall, cpu = time_round(c_be, periods)
        c_us.append(wall)
        c_cpu.append(cpu)
        wall, cpu = time_round(py_be, periods)
        py_us.append(wall)
        py_cpu.append(cpu)
    # the two paths ran the same periods from the same state: the same bits
    same = bool((c_be.state.q == py_be.state.q).all() and (c_be.state.qd == py_be.state.qd).all())
    c_be.shutdown()
    py_be.shutdown()
    c_med, py_med = statistics.median(c_us), statistics.median(py_us)
    c_cpu_med, py_cpu_med = statistics.median(c_cpu), statistics.median(py_cpu)
    return {"period_s": period, "h_internal_s": h, "inner_steps": c_be.n_sub,
            "c_us_per_period": c_med, "python_us_per_period": py_med,
            "c_us_min": min(c_us), "python_us_min": min(py_us),
            "ratio": c_med / py_med,
            "c_cpu_us_per_period": c_cpu_med, "python_cpu_us_per_period": py_cpu_med,
            "ratio_cpu": c_cpu_med / py_cpu_med,
            "same_state": same, "holds": c_med / py_med <= TARGET and same}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--periods", type=int, default=2000, help="periods per round")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.periods < 1:
        raise SystemExit(f"--rounds {args.rounds} --periods {args.periods}: expected >= 1")
    load0 = os.getloadavg()[0]
    cases = {label: run_case(period, h, args.rounds, args.periods)
             for label, period, h in CASES}
    load = [load0, os.getloadavg()[0]]
    out = {"cases": cases, "rounds": args.rounds, "periods_per_round": args.periods,
           "target_ratio": TARGET, "load_average": load, "cpus": os.cpu_count(),
           "holds": all(c["holds"] for c in cases.values())}
    if args.json:
        print(jsonio.dumps(out))
        return 0
    print(f"{'case':38s} {'C µs':>7s} {'Py µs':>7s} {'C/Py':>6s} {'C cpu':>7s} {'Py cpu':>7s} "
          f"{'C/Py':>6s}  same bits  (medians of {args.rounds} x {args.periods} periods of "
          "SimBackend.advance, puma560; wall, then thread CPU time)")
    for label, c in cases.items():
        print(f"{label:38s} {c['c_us_per_period']:7.2f} {c['python_us_per_period']:7.2f} "
              f"{c['ratio']:6.3f} {c['c_cpu_us_per_period']:7.2f} "
              f"{c['python_cpu_us_per_period']:7.2f} {c['ratio_cpu']:6.3f}  {c['same_state']}")
    print(f"target: C/Python <= {TARGET}; load average {load[0]:.2f} -> {load[1]:.2f} on "
          f"{os.cpu_count()} CPUs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
