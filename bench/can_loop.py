"""The control loop over CAN in real time, in two layouts, against the machine's floor.

Run from the repository root (not part of CI)::

    python -m bench.can_loop                 # both layouts: 60 s at 500 Hz, 20 s at 1 kHz
    python -m bench.can_loop --json          # exactly one JSON object on stdout
    python -m bench.can_loop --layout process --duration 10 --fast-duration 5
    python -m bench.can_loop --sched fifo --cpu 1   # real-time policy, one CPU (root)

Six CiA 402 axes (:class:`~armcosim.gateway.drives.sim_drive.SimulatedDrive`, one
node per joint, 4 inner steps per SYNC) and the ``canopen`` backend, either

* ``in-process``: in the gateway's process, on one python-can ``virtual`` channel
  (the ``canopen-sim`` backend), or
* ``process``: ``armcosim drive-sim`` in a process of its own, over python-can's
  ``udp_multicast`` on loopback (the group is joined on 127.0.0.1 in both processes,
  so no frame leaves the machine; the gateway ignores its own echoed frames).

The backend paces SYNC on absolute wall-clock deadlines (sleep, then ``--spin`` s of
busy wait) and waits up to 0.6 periods for the six TPDOs; computed torque tracks a
back-and-forth path for the whole run.

Reported per layout and rate: missed cycles as the drives see them (a SYNC interval
longer than 1.5 periods, or a cycle in which some axis's feedback did not arrive
within the timeout: the backend's ``cycle_timing()``), the SYNCs sent more than 0.1
period late, the cycle-period jitter ``|T_n − T|`` of the SYNC send instants (p50,
p99, max, ms), the SYNC → all-feedback latency, and how the run ended; also
``feedback_late`` (axis-cycles whose answer came after the wait, before the next SYNC:
taken a cycle later), ``feedback_missed`` (axis-cycles with no new answer), ``drained``
(frames the cycle's thread took off the socket itself while it waited for its feedback,
``SharedReceive.collect``) and ``echo_filter`` (own echoed frames dropped by the
socket). In the same run, the floor: a bare loop paced the same way with no work
(at ``--rate`` and ``--spin``, for the 1 kHz runs too: one yardstick), half of
``--floor`` right before each run and half right after it. The machine's load drifts
over minutes, and a floor taken once at the start described the runs a minute or two
later poorly. Each run carries its own (``floor`` in the run: ``late_cycles``,
``duration_s``, its two ``segments``) and is judged against it; the top level pools
them (``floor.late_cycles``, ``floor.intervals_over_1.5T``, ``floor.duration_s``).
Acceptance: at 500 Hz missed ≤ 2 × the floor's rate + 2 and p99 ≤ 0.1 ms; at 1 kHz
p99 ≤ 0.2 ms and missed ≤ 3 × the floor's rate + 5 (``holds`` per run).
``missed_cycles`` and ``jitter_p99_ms`` at the top of the JSON object are the first
layout's 500 Hz run.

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
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np

from armcosim.gateway import jsonio
from armcosim.gateway.backends import open_backend
from armcosim.gateway.backends.canopen import CanopenBackend
from armcosim.gateway.can.realtime import (
    POLICIES,
    RealtimeSession,
    collect_young,
    set_scheduling,
    wait_until,
)
from armcosim.gateway.commands.drive_sim import cpu_latency_arg
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.supervisor import Limits, Supervisor
from armcosim.gateway.trajectory import MultiSegmentPath
from armcosim.models.arm import arm_from_spec
from armcosim.models.robot import load_robot_spec

A = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
B = np.array([0.4, -0.3, 0.3, 0.5, -0.4, 0.6])


LAYOUTS = ("in-process", "process")
GROUP = "239.74.163.20"  # an administratively scoped IPv4 group, joined on loopback only
REPO = Path(__file__).resolve().parents[1]
# `armcosim drive-sim` itself, in its own interpreter; only the bus it opens is pinned
# to loopback (python-can joins a group on the default-route interface).
_DRIVE_SIM = """
import sys
sys.path.insert(0, sys.argv[1])
import can.cli
from bench.can_loop import pin_to_loopback
_open = can.cli.create_bus_from_namespace
can.cli.create_bus_from_namespace = lambda ns: pin_to_loopback(_open(ns), ns.channel)
from armcosim.gateway.cli import main
sys.exit(main(sys.argv[2:]))
"""


def pin_to_loopback(bus: Any, group: str) -> Any:
    """Move an IPv4 ``udp_multicast`` bus's group membership and sends to 127.0.0.1.

    python-can has no option for it: this sets IP_MULTICAST_IF and the membership on
    its (private) socket, as the reference drive model's bus does (its helper, shared:
    the bench may use the test model, never the other way). Every participant must be
    pinned the same way.
    """
    from can.interfaces.udp_multicast import UdpMulticastBus

    from tests.reference.cia402_drive import pin_group_to_loopback

    if not isinstance(bus, UdpMulticastBus):
        return bus
    pin_group_to_loopback(bus._multicast._socket, group)
    return bus


class _LoopbackCanopen(CanopenBackend):
    """The canopen backend with its udp_multicast bus pinned to loopback (bench only)."""

    def _open_bus(self, interface: str | None, channel: Any, *args: Any,
                  **kwargs: Any) -> can.BusABC:
        bus = super()._open_bus(interface, channel, *args, **kwargs)
        return pin_to_loopback(bus, str(channel))  # type: ignore[no-any-return]


def start_drive_sim(period: float, port: int, seconds: float, cpu_latency: float | None = None
                    ) -> tuple[subprocess.Popen[str], str]:
    """``armcosim drive-sim`` on the loopback group; returns once its nodes are up, with
    what became of its CPU latency request."""
    argv = ["drive-sim", "puma560", "-i", "udp_multicast", "-c", GROUP, "--bus-kwargs",
            f"port={port}", "--period", repr(period), "--q0", ",".join(map(str, A)),
            "--duration", repr(seconds),
            "--cpu-latency", "off" if cpu_latency is None else repr(cpu_latency)]
    proc = subprocess.Popen([sys.executable, "-c", _DRIVE_SIM, str(REPO), *argv],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # "drive-sim: ... Ctrl-C stops" once the drive runs
    if "Ctrl-C stops" not in line:
        proc.kill()
        _, err = proc.communicate(timeout=10)
        raise SystemExit(f"armcosim drive-sim did not start: {line}{err}")
    # "..., CPU latency request held: 0 µs; Ctrl-C stops"
    status = line.partition("CPU latency request ")[2].partition("; Ctrl-C stops")[0]
    return proc, status


def run_rate(rate: float, duration: float, spin: float, channel: str,
             switch_interval: float = 1e-4, layout: str = "in-process",
             port: int = 43120, cpu_latency: float | None = None) -> dict[str, Any]:
    """One paced run at ``rate`` Hz for ``duration`` s; the figures as a dict."""
    spec = load_robot_spec("puma560")
    period = 1.0 / rate
    n_seg = max(1, math.ceil(duration / 1.5))
    points = np.array([A if i % 2 == 0 else B for i in range(n_seg + 1)])
    path = MultiSegmentPath(points, durations=[duration / n_seg] * n_seg, degree=5).sample(100.0)
    n_cycles = math.ceil(duration / period) + 10
    proc: subprocess.Popen[str] | None = None
    drive_latency = ""
    if layout == "in-process":
        be = open_backend("canopen-sim", spec=spec, period=period, q0=A,
                          channel=channel, pace=True, spin=spin,
                          timing_capacity=n_cycles + 1000, switch_interval=switch_interval,
                          cpu_latency=cpu_latency)
    else:
        proc, drive_latency = start_drive_sim(period, port, duration + 60.0, cpu_latency)
        try:
            be = _LoopbackCanopen(spec, period=period, q0=A, interface="udp_multicast",
                                  channel=GROUP, bus_options={"port": port}, pace=True,
                                  spin=spin, timing_capacity=n_cycles + 1000,
                                  switch_interval=switch_interval, cpu_latency=cpu_latency)
        except BaseException:
            proc.kill()
            proc.wait(timeout=10)
            raise
    try:
        run = _closed_loop(be, spec, period, path, duration, spin, switch_interval, layout,
                           proc)
        run["drive_cpu_latency"] = drive_latency or None
        return run
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def _closed_loop(be: Any, spec: Any, period: float, path: Any, duration: float, spin: float,
                 switch_interval: float, layout: str,
                 proc: subprocess.Popen[str] | None) -> dict[str, Any]:
    limits = Limits.from_robot(spec)
    gains = Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6)
    servo = Servo(arm_from_spec(spec), ServoConfig(law="computed_torque", gains=gains,
                                                   dt=period, tau_max=limits.tau_max))
    loop = ControlLoop(be, servo, path, Supervisor(limits), duration=duration)
    drive = be.drive if proc is None else None  # in-process: the drives' own counts
    r = loop.run()
    timing = be.timing()
    seen = be.cycle_timing()  # the SYNC intervals as the drives saw them
    stats = dict(be.stats)
    missed = int(seen["missed_cycles"])
    drive_stats = dict(drive.stats) if drive is not None else {}
    return {
        "layout": layout, "rate_hz": 1.0 / period, "duration_s": duration,
        "cycles": int(timing["cycles"]),
        "missed_cycles": missed, "intervals_over_1.5T": int(seen["intervals_over_1.5T"]),
        "missed_deadlines": stats["missed_deadlines"],
        "cycles_incomplete": stats["cycles_incomplete"],
        "jitter_p50_ms": timing.get("jitter_p50_ms", math.nan),
        "jitter_p99_ms": timing.get("jitter_p99_ms", math.nan),
        "jitter_max_ms": timing.get("jitter_max_ms", math.nan),
        "latency_p50_ms": timing.get("latency_p50_ms", math.nan),
        "latency_p99_ms": timing.get("latency_p99_ms", math.nan),
        "latency_max_ms": timing.get("latency_max_ms", math.nan),
        "status": r.status, "reason": r.reason,
        "rms_error_rad": [float(x) for x in r.rms_error],
        "drive_syncs": drive_stats.get("syncs"), "drive_sync_lost": drive_stats.get("sync_lost"),
        "echoed": stats.get("echoed", 0), "unknown": stats.get("unknown", 0),
        "echo_filter": bool(getattr(be, "echo_filter", False)),
        "feedback_late": stats.get("feedback_late", 0),
        "feedback_missed": stats.get("feedback_missed", 0),
        "drained": stats.get("drained", 0),
        "spin_s": spin, "switch_interval_s": switch_interval,
        "cpu_latency": be.cpu_latency_status,
        "load_average": list(os.getloadavg()),
    }


def judge(run: dict[str, Any], floor: dict[str, Any], fast: bool) -> None:
    """Add the issue's acceptance to a run, against the floor measured in the same run."""
    if not floor:
        return
    rate = floor["late_cycles"] / floor["duration_s"]  # per second
    k, c, p99 = (3.0, 5.0, 0.2) if fast else (2.0, 2.0, 0.1)
    allowed = k * rate * run["duration_s"] + c
    run["missed_allowed"] = allowed
    run["jitter_p99_allowed_ms"] = p99
    run["holds"] = bool(run["missed_cycles"] <= allowed and run["jitter_p99_ms"] <= p99
                        and run["status"] == "completed")


def pacing_floor(rate: float, duration: float, spin: float, switch_interval: float = 1e-4,
                 cpu_latency: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The same pacing with nothing to do: how late a bare loop leaves its deadlines here.

    One thread, no CAN, no threads beside it, in the backend's real-time session and with
    its pacer (:func:`~armcosim.gateway.can.realtime.wait_until`: sleep until ``spin`` s
    before each deadline ``t0 + k/rate``, busy-wait the rest). Returns each cycle's
    lateness past its deadline and the instant it woke (s, ``perf_counter``). Whatever
    this loop misses, no cycle with work in it can hold: it is the machine's floor
    under this policy (:func:`floor_figures`).
    """
    h = 1.0 / rate
    n = max(1, round(duration * rate))
    lateness = np.empty(n)
    woke = np.empty(n)
    # as the backend's cycle
    session = RealtimeSession(switch_interval=switch_interval, cpu_latency=cpu_latency)
    session.start()
    try:
        t0 = time.perf_counter() + h
        for k in range(n):
            deadline = t0 + k * h
            if deadline - time.perf_counter() > spin + 0.2 * h:
                collect_young()  # as the backend does before it waits (nothing to find)
            now = wait_until(deadline, spin)  # the backend's pacer
            lateness[k] = now - deadline
            woke[k] = now
    finally:
        session.stop()
    return lateness, woke


def floor_figures(rate: float, segments: list[tuple[str, np.ndarray, np.ndarray]]
                  ) -> dict[str, Any]:
    """The floor's figures, pooled over its segments ``(when, lateness, woke)``.

    A cycle is late as in :func:`run_rate` (more than 0.1 period); an interval is
    counted within a segment only (none spans the run between two segments).
    ``duration_s`` and ``late_cycles`` are the totals: the floor's rate is their ratio.
    """
    h = 1.0 / rate
    lateness = np.concatenate([seg[1] for seg in segments])
    ms = lateness * 1e3
    per = [{"when": when, "duration_s": len(late) * h,
            "late_cycles": int(np.sum(late > 0.1 * h)),
            "intervals_over_1.5T": int(np.sum(np.diff(woke) > 1.5 * h))}
           for when, late, woke in segments]
    return {"rate_hz": rate, "duration_s": sum(p["duration_s"] for p in per),
            "cycles": int(lateness.size),
            "late_cycles": sum(p["late_cycles"] for p in per),
            "intervals_over_1.5T": sum(p["intervals_over_1.5T"] for p in per),
            "lateness_p50_ms": float(np.percentile(ms, 50)),
            "lateness_p99_ms": float(np.percentile(ms, 99)),
            "lateness_max_ms": float(ms.max()), "segments": per}


def bracketed(rate: float, spin: float, floor_s: float, switch_interval: float,
              cpu_latency: float | None, run: Callable[[], dict[str, Any]]
              ) -> tuple[dict[str, Any], list[tuple[str, np.ndarray, np.ndarray]]]:
    """``run()`` between two halves of ``floor_s`` s of bare pacing at ``rate`` and
    ``spin``: the floor as that run found the machine (its load drifts over minutes: a
    floor measured a minute or two before says little about it)."""
    if floor_s <= 0:
        return run(), []
    before = pacing_floor(rate, floor_s / 2, spin, switch_interval, cpu_latency)
    result = run()
    after = pacing_floor(rate, floor_s / 2, spin, switch_interval, cpu_latency)
    return result, [("before", *before), ("after", *after)]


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
                   help="also pace a bare loop (no CAN) at --rate this long around each run, "
                        "half right before it and half right after, s "
                        "(30; 0: off): the deadlines this machine misses with nothing to do")
    p.add_argument("--cpu-latency", type=cpu_latency_arg, default=None,
                   help="the CPU wake-up latency every real-time session (floor, gateway, "
                        "drive twin) asks of the kernel, s (0: idle CPUs poll; default off: "
                        "no request, the machine's own idle states, as the product's default)")
    p.add_argument("--layout", choices=(*LAYOUTS, "both"), default="both",
                   help="drives in the gateway's process (virtual bus), `armcosim drive-sim` "
                        "in its own process (udp_multicast on loopback), or both (default)")
    p.add_argument("--port", type=int, default=43120, help="udp_multicast port (43120)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    # before any thread starts: the bus and drive threads inherit policy and affinity
    affinity = pin_cpu(args.cpu)
    sched = set_scheduling(args.sched, args.priority)
    t = time.strftime("%H%M%S")
    layouts = LAYOUTS if args.layout == "both" else (args.layout,)
    runs: dict[str, dict[str, Any]] = {}
    segments: list[tuple[str, np.ndarray, np.ndarray]] = []

    def measured(fast: bool, layout: str, tag: str) -> dict[str, Any]:
        rate, duration, spin = ((args.fast_rate, args.fast_duration, args.fast_spin) if fast
                                else (args.rate, args.duration, args.spin))
        # the floor always at --rate and --spin, for the 1 kHz runs too: one yardstick
        # (at 1 kHz "late" would mean 0.1 ms, which a bare loop with 0.15 ms of spin
        # passes hundreds of times a minute here: a far looser bound)
        run, segs = bracketed(args.rate, args.spin, args.floor, args.switch_interval,
                              args.cpu_latency,
                              lambda: run_rate(rate, duration, spin, tag,
                                               args.switch_interval, layout, args.port,
                                               args.cpu_latency))
        if segs:
            run["floor"] = floor_figures(args.rate, segs)
            judge(run, run["floor"], fast=fast)
            segments.extend(segs)
        return run

    for n, layout in enumerate(layouts):
        main_run = measured(False, layout, f"bench-{t}-{n}a")
        fast = measured(True, layout, f"bench-{t}-{n}b") if args.fast_duration > 0 else {}
        runs[layout] = {**main_run, "fast": fast}
    first = runs[layouts[0]]
    floor = floor_figures(args.rate, segments) if segments else {}
    out = {"missed_cycles": first["missed_cycles"], "jitter_p99_ms": first["jitter_p99_ms"],
           "sched_policy": sched.describe(), "cpu_affinity": affinity,
           "cpu_latency_s": args.cpu_latency,
           "layouts": runs, "floor": floor,
           "load_average": list(os.getloadavg()), "cpus": os.cpu_count()}
    if args.json:
        print(jsonio.dumps(out))
        return 0
    statuses = sorted({str(r.get(k)) for m in runs.values() for r in (m, m["fast"]) if r
                       for k in ("cpu_latency", "drive_cpu_latency") if r.get(k)})
    print(f"scheduling: {sched.describe()}; CPUs {affinity}; GIL switch interval "
          f"{args.switch_interval:g} s while cycling; full GC collections held off; CPU "
          f"wake-up latency asked: "
          f"{'none' if args.cpu_latency is None else f'{args.cpu_latency:g} s'} "
          f"({'; '.join(statuses) or 'no run'})", file=sys.stdout)
    if floor:
        print(f"floor: a bare loop paced the same way, no CAN, {floor['rate_hz']:.0f} Hz, "
              f"half of --floor before and half after each run, "
              f"{floor['duration_s']:g} s in all: {floor['late_cycles']} of {floor['cycles']} "
              f"cycles late by > 0.1 period, {floor['intervals_over_1.5T']} intervals > "
              f"1.5 T; lateness p50/p99/max {floor['lateness_p50_ms']:.3f}/"
              f"{floor['lateness_p99_ms']:.3f}/{floor['lateness_max_ms']:.3f} ms",
              file=sys.stdout)
    print(f"{'layout':11s} {'Hz':>5s} {'s':>4s} {'cycles':>7s} {'missed':>7s} {'allowed':>8s} "
          f"{'lateSYNC':>8s} {'incompl':>7s} {'p50 ms':>7s} {'p99 ms':>7s} {'max ms':>7s} "
          f"{'lat p99':>7s} {'floor':>5s}  holds  status", file=sys.stdout)
    for layout, main_run in runs.items():
        for run in (main_run, main_run["fast"]):
            if not run:
                continue
            floor_late = run.get("floor", {}).get("late_cycles", "-")
            print(f"{layout:11s} {run['rate_hz']:5.0f} {run['duration_s']:4.0f} "
                  f"{run['cycles']:7d} {run['missed_cycles']:7d} "
                  f"{run.get('missed_allowed', math.nan):8.1f} {run['missed_deadlines']:8d} "
                  f"{run['cycles_incomplete']:7d} {run['jitter_p50_ms']:7.3f} "
                  f"{run['jitter_p99_ms']:7.3f} {run['jitter_max_ms']:7.3f} "
                  f"{run['latency_p99_ms']:7.3f} {floor_late!s:>5s}  "
                  f"{run.get('holds', '-')!s:5s}  "
                  f"{run['status']}{': ' + run['reason'] if run['reason'] else ''}",
                  file=sys.stdout)
    load = os.getloadavg()
    print(f"missed: as the drives see it (SYNC interval > 1.5 T, or a cycle without all "
          f"feedback); allowed: the issue's bound from the floor's rate; load average "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs",
          file=sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
