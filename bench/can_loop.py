"""The control loop over CAN in real time: gateway and simulated drives in one process.

Run from the repository root (not part of CI)::

    python -m bench.can_loop                 # 60 s at 500 Hz, then 20 s at 1 kHz
    python -m bench.can_loop --json          # exactly one JSON object on stdout
    python -m bench.can_loop --duration 10 --fast-duration 5 --spin 0
    python -m bench.can_loop --sched fifo --cpu 1   # real-time policy, one CPU (root)

Six CiA 402 axes (:class:`~armcosim.gateway.drives.sim_drive.SimulatedDrive`, one
node per joint, 4 inner steps per SYNC) and the ``canopen`` backend share one
python-can ``virtual`` channel. The backend paces SYNC on absolute wall-clock
deadlines (sleep, then ``--spin`` s of busy wait) and waits up to 0.6 periods for
the six TPDOs; computed torque tracks a back-and-forth path for the whole run.

Reported per rate: missed cycles (a SYNC sent more than 0.1 period late, or a
cycle in which some axis's feedback did not arrive within the timeout), the
cycle-period jitter ``|T_n − T|`` of the SYNC send instants (p50, p99, max, ms),
the SYNC → all-feedback latency, and how the run ended. ``missed_cycles`` and
``jitter_p99_ms`` at the top of the JSON object are the 500 Hz run's; the 1 kHz
run is under ``"fast"``. Target at 500 Hz: 0 missed cycles, p99 ≤ 0.2 ms.

While it cycles the backend shortens the GIL switch interval (``--switch-interval``)
and holds off full garbage collections (set-up objects frozen); see
:mod:`armcosim.gateway.can.realtime`. The scheduling policy is the default one
unless ``--sched`` asks for another (``fifo`` needs root or ``CAP_SYS_NICE``; if it
is refused the run goes on with the default policy and says so); every output
names the policy and the CPUs it ran with (``sched_policy``, ``cpu_affinity``). On
a shared machine the default policy's tail is set by the other processes: a waking
thread can wait milliseconds for a CPU.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from typing import Any

import numpy as np

from armcosim.gateway import jsonio
from armcosim.gateway.backends import open_backend
from armcosim.gateway.can.realtime import POLICIES, set_scheduling
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.supervisor import Limits, Supervisor
from armcosim.gateway.trajectory import MultiSegmentPath
from armcosim.models.arm import arm_from_spec
from armcosim.models.robot import load_robot_spec

A = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
B = np.array([0.4, -0.3, 0.3, 0.5, -0.4, 0.6])


def run_rate(rate: float, duration: float, spin: float, channel: str,
             switch_interval: float = 1e-4) -> dict[str, Any]:
    """One paced run at ``rate`` Hz for ``duration`` s; the figures as a dict."""
    spec = load_robot_spec("puma560")
    period = 1.0 / rate
    n_seg = max(1, math.ceil(duration / 1.5))
    points = np.array([A if i % 2 == 0 else B for i in range(n_seg + 1)])
    path = MultiSegmentPath(points, durations=[duration / n_seg] * n_seg, degree=5).sample(100.0)
    n_cycles = math.ceil(duration / period) + 10
    be = open_backend("canopen-sim", spec=spec, period=period, q0=A,
                      channel=channel, pace=True, spin=spin,
                      timing_capacity=n_cycles + 1000, switch_interval=switch_interval)
    limits = Limits.from_robot(spec)
    gains = Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6)
    servo = Servo(arm_from_spec(spec), ServoConfig(law="computed_torque", gains=gains,
                                                   dt=period, tau_max=limits.tau_max))
    loop = ControlLoop(be, servo, path, Supervisor(limits), duration=duration)
    drive = be.drive  # type: ignore[attr-defined]
    r = loop.run()
    timing = be.timing()  # type: ignore[attr-defined]
    stats = dict(be.stats)  # type: ignore[attr-defined]
    missed = stats["missed_deadlines"] + stats["cycles_incomplete"]
    return {
        "rate_hz": rate, "duration_s": duration, "cycles": int(timing["cycles"]),
        "missed_cycles": missed, "missed_deadlines": stats["missed_deadlines"],
        "cycles_incomplete": stats["cycles_incomplete"],
        "jitter_p50_ms": timing.get("jitter_p50_ms", math.nan),
        "jitter_p99_ms": timing.get("jitter_p99_ms", math.nan),
        "jitter_max_ms": timing.get("jitter_max_ms", math.nan),
        "latency_p50_ms": timing.get("latency_p50_ms", math.nan),
        "latency_p99_ms": timing.get("latency_p99_ms", math.nan),
        "latency_max_ms": timing.get("latency_max_ms", math.nan),
        "status": r.status, "reason": r.reason,
        "rms_error_rad": [float(x) for x in r.rms_error],
        "drive_syncs": drive.stats["syncs"], "drive_sync_lost": drive.stats["sync_lost"],
        "spin_s": spin, "switch_interval_s": switch_interval,
        "load_average": list(os.getloadavg()),
        "holds": missed == 0 and r.status == "completed",
    }


def pacing_floor(rate: float, duration: float, spin: float) -> dict[str, Any]:
    """The same pacing with nothing to do: how late a bare loop leaves its deadlines here.

    One thread, no CAN, no threads beside it: sleep until ``spin`` s before each
    deadline ``t0 + k/rate``, busy-wait the rest, note how late it got away. A cycle is
    late as in :func:`run_rate` (more than 0.1 period). Whatever this loop misses, no
    cycle with work in it can hold: it is the machine's floor under this policy.
    """
    h = 1.0 / rate
    n = max(1, round(duration * rate))
    lateness = np.empty(n)
    t0 = time.perf_counter() + h
    for k in range(n):
        deadline = t0 + k * h
        ahead = deadline - time.perf_counter() - spin
        if ahead > 0.0:
            time.sleep(ahead)
        while (now := time.perf_counter()) < deadline:
            pass
        lateness[k] = now - deadline
    ms = lateness * 1e3
    return {"rate_hz": rate, "duration_s": duration, "cycles": n,
            "late_cycles": int(np.sum(lateness > 0.1 * h)),
            "lateness_p50_ms": float(np.percentile(ms, 50)),
            "lateness_p99_ms": float(np.percentile(ms, 99)),
            "lateness_max_ms": float(ms.max())}


def pin_cpu(cpu: int | None) -> list[int]:
    """Restrict this process to ``cpu`` (None: leave it); the CPUs it may run on."""
    if not hasattr(os, "sched_setaffinity"):
        return []
    if cpu is not None:
        allowed = os.sched_getaffinity(0)
        if cpu not in allowed:
            raise SystemExit(f"--cpu {cpu}: expected one of {sorted(allowed)}")
        os.sched_setaffinity(0, {cpu})
    return sorted(os.sched_getaffinity(0))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="500 Hz run, s (60)")
    p.add_argument("--rate", type=float, default=500.0, help="main rate, Hz (500)")
    p.add_argument("--fast-rate", type=float, default=1000.0, help="second rate, Hz (1000)")
    p.add_argument("--fast-duration", type=float, default=20.0, help="its length, s (20)")
    p.add_argument("--spin", type=float, default=3e-4, help="busy wait before SYNC, s")
    p.add_argument("--fast-spin", type=float, default=1.5e-4,
                   help="busy wait before SYNC in the second run, s (0.15 ms: pinned to one "
                        "CPU at 1 kHz, 0.3 ms of spin per 1 ms cycle would leave a real-time "
                        "policy too little CPU and trip the kernel's RT throttling)")
    p.add_argument("--switch-interval", type=float, default=1e-4,
                   help="sys.setswitchinterval while the cycle runs, s: how soon a waiting "
                        "thread gets the GIL (Python's default 0.005 s lets one busy thread "
                        "hold up the other)")
    p.add_argument("--sched", choices=POLICIES, default="default",
                   help="scheduling policy of the process: default (leave it), fifo / rr "
                        "(real time, needs root or CAP_SYS_NICE; falls back and says so), nice")
    p.add_argument("--priority", type=int, default=None,
                   help="real-time priority (fifo, rr: 1..99, 50) or nice value (nice: -10)")
    p.add_argument("--cpu", type=int, default=None,
                   help="pin the process to this CPU (the GIL serialises its threads anyway; "
                        "with fifo, hand-overs then stay on one CPU instead of waking another)")
    p.add_argument("--floor", type=float, default=30.0,
                   help="also pace a bare loop (no CAN) this long at --rate, s (30; 0: off): "
                        "the deadlines this machine misses with nothing to do")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    # before any thread starts: the bus and drive threads inherit policy and affinity
    affinity = pin_cpu(args.cpu)
    sched = set_scheduling(args.sched, args.priority)
    t = time.strftime("%H%M%S")
    main_run = run_rate(args.rate, args.duration, args.spin, f"bench-{t}-a",
                        args.switch_interval)
    fast = run_rate(args.fast_rate, args.fast_duration, args.fast_spin, f"bench-{t}-b",
                    args.switch_interval) if args.fast_duration > 0 else {}
    floor = pacing_floor(args.rate, args.floor, args.spin) if args.floor > 0 else {}
    out = {"missed_cycles": main_run["missed_cycles"],
           "jitter_p99_ms": main_run["jitter_p99_ms"], "sched_policy": sched.describe(),
           "cpu_affinity": affinity, **main_run, "fast": fast, "floor": floor}
    if args.json:
        print(jsonio.dumps(out))
        return 0
    print(f"scheduling: {sched.describe()}; CPUs {affinity}; GIL switch interval "
          f"{args.switch_interval:g} s while cycling; full GC collections held off",
          file=sys.stdout)
    for run in (main_run, fast):
        if not run:
            continue
        print(f"{run['rate_hz']:.0f} Hz for {run['duration_s']:g} s: {run['cycles']} cycles, "
              f"missed {run['missed_cycles']} (late SYNC {run['missed_deadlines']}, "
              f"incomplete feedback {run['cycles_incomplete']}), jitter p50/p99/max "
              f"{run['jitter_p50_ms']:.3f}/{run['jitter_p99_ms']:.3f}/"
              f"{run['jitter_max_ms']:.3f} ms, SYNC->feedback p50/p99/max "
              f"{run['latency_p50_ms']:.3f}/{run['latency_p99_ms']:.3f}/"
              f"{run['latency_max_ms']:.3f} ms, {run['status']}"
              f"{': ' + run['reason'] if run['reason'] else ''}", file=sys.stdout)
    if floor:
        print(f"floor: a bare loop paced the same way, no CAN, {floor['rate_hz']:.0f} Hz for "
              f"{floor['duration_s']:g} s: {floor['late_cycles']} of {floor['cycles']} cycles "
              f"late by > 0.1 period; lateness p50/p99/max {floor['lateness_p50_ms']:.3f}/"
              f"{floor['lateness_p99_ms']:.3f}/{floor['lateness_max_ms']:.3f} ms",
              file=sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
