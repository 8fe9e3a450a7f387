"""``armcosim drive-sim``: a simulated six-axis CiA 402 drive on a CAN bus.

One CANopen node per joint (ids 1–6 by default) with SDO server, NMT, heartbeat,
EMCY, PDOs and the CiA 402 state machine; the arm's physics is stepped once per
SYNC. The bus options are python-can's own (``-i socketcan -c vcan0``). Run the
gateway in another process against the same channel::

    armcosim drive-sim -i socketcan -c vcan0 --q0 0,0,0,0,0,0
    armcosim run my_run.toml      # backend = "canopen", interface "socketcan", channel "vcan0"

Stops on Ctrl-C or after ``--duration`` seconds and prints what it did.
"""

from __future__ import annotations

import argparse
import sys
import time

from armcosim.gateway import jsonio
from armcosim.gateway.can.realtime import check_cpu_latency
from armcosim.gateway.errors import ConfigError

HELP = "run a simulated 6-axis CiA 402 drive (one CANopen node per joint) on a CAN bus"


def _floats(text: str) -> list[float]:
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 6 numbers, comma separated") \
            from err
    if len(values) != 6:
        raise argparse.ArgumentTypeError(f"{text!r}: expected 6 numbers, got {len(values)}")
    return values


def _ids(text: str) -> list[int]:
    try:
        if "-" in text and "," not in text:
            lo, hi = (int(x) for x in text.split("-"))
            ids = list(range(lo, hi + 1))
        else:
            ids = [int(x) for x in text.split(",")]
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r}: expected e.g. 1-6 or 11,12,13,14,15,16") \
            from err
    return ids


def cpu_latency_arg(text: str) -> float | None:
    """``--cpu-latency`` (here and in ``bench/can_loop.py``): seconds, or off (None)."""
    if text == "off":
        return None
    try:
        return check_cpu_latency(float(text), "--cpu-latency")
    except (ValueError, ConfigError) as err:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected a wake-up latency in s (0..1; 0: idle CPUs poll) or off") \
            from err


def add_arguments(p: argparse.ArgumentParser) -> None:
    from can.cli import add_bus_arguments

    p.add_argument("robot", nargs="?", default="puma560", help="robot name or .toml (puma560)")
    p.add_argument("--nodes", type=_ids, default=[1, 2, 3, 4, 5, 6],
                   help="node ids of joints 1..6, e.g. 1-6 (default) or 11,12,13,14,15,16")
    p.add_argument("--period", type=float, default=1e-3,
                   help="initial SYNC period in s (the gateway sets 0x1006), default 0.001")
    p.add_argument("--inner-steps", type=int, default=4,
                   help="inner control/integration steps per SYNC (default 4)")
    p.add_argument("--plant", default="sim", help="arm plant backend: sim (default) or fmu")
    p.add_argument("--q0", type=_floats, default=None,
                   help="initial joint positions, 6 comma-separated values (rad or m); "
                        "default: the middle of each joint's range")
    p.add_argument("--trace", default=None, help="log every frame to this .asc or .blf file")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--cpu-latency", type=cpu_latency_arg, default=None,
                   help="the CPU wake-up latency asked of the kernel while the drives run, s "
                        "(Linux PM QoS, /dev/cpu_dma_latency, needs root; 0: idle CPUs poll; "
                        "default off: no request)")
    p.add_argument("--python-sync", action="store_true",
                   help="run every SYNC in Python (default: in C while every axis is in CST)")
    p.add_argument("--json", action="store_true", help="print the final summary as JSON")
    add_bus_arguments(p)


def run(args: argparse.Namespace) -> int:
    from can.cli import create_bus_from_namespace

    from armcosim.gateway.can.realtime import RealtimeSession, collect_young
    from armcosim.gateway.drives.sim_drive import SimulatedDrive
    from armcosim.models.robot import load_robot_spec

    spec = load_robot_spec(args.robot)
    bus = create_bus_from_namespace(args)
    try:
        drive = SimulatedDrive(spec, bus=bus, node_ids=args.nodes, period=args.period,
                               inner_steps=args.inner_steps, plant=args.plant, q0=args.q0,
                               trace=args.trace, c_sync=not args.python_sync)
        # the gateway's real-time settings in this process too: a short GIL switch
        # interval and no full GC collection (tens of ms over six object dictionaries,
        # a stall of as many SYNCs) while the drives run
        session = RealtimeSession(switch_interval=1e-4, cpu_latency=args.cpu_latency)
        with drive:
            session.start()
            t0 = time.monotonic()
            interrupted = False
            try:  # from before the line that tells the user Ctrl-C stops
                print(f"drive-sim: {spec.name}, nodes {', '.join(map(str, drive.node_ids))} "
                      f"on {bus.channel_info}, plant {args.plant}, CPU latency request "
                      f"{session.cpu_latency_status}; Ctrl-C stops",
                      file=sys.stderr, flush=True)
                while args.duration is None or time.monotonic() - t0 < args.duration:
                    time.sleep(0.1)
                    collect_young()  # while no SYNC comes (each SYNC collects after it)
            except KeyboardInterrupt:
                interrupted = True  # the usual end: the summary still follows
            finally:
                session.stop()
            q = [float(x) for x in drive.q]
            summary = {"syncs": drive.stats["syncs"], "stats": drive.stats, "q": q,
                       "states": [drive.state_of(n).value for n in drive.node_ids]}
    finally:
        bus.shutdown()
    if args.json:
        print(jsonio.dumps(summary))
    else:
        print(f"drive-sim: {summary['syncs']} SYNCs, final q = "
              f"{', '.join(f'{x:.4f}' for x in q)}")
    return 130 if interrupted else 0
