"""``armcosim busload``: worst-case CAN bus load of the gateway's cyclic layout.

SYNC plus one RPDO and one TPDO per axis per cycle, with their real lengths for
the chosen CiA 402 mode, plus heartbeats; classic CAN or CAN FD. The last line
says in words whether the layout fits at ``--rate`` and the highest whole rate in
Hz that fits; exit 1 if it does not fit.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from armcosim.gateway import jsonio

if TYPE_CHECKING:
    from armcosim.gateway.can.busload import BusLoad

HELP = "worst-case CAN bus load of SYNC + one RPDO and one TPDO per axis at a cycle rate"

RPDO_BYTES = {"cst": 2, "csv": 6, "csp": 8}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rate", type=float, default=500.0, help="cycle rate in Hz (500)")
    p.add_argument("--axes", type=int, default=6, help="number of drives (6)")
    p.add_argument("--mode", choices=sorted(RPDO_BYTES), default="csp",
                   help="CiA 402 mode: sets the RPDO length (csp: 8 bytes)")
    p.add_argument("--tpdo-bytes", type=int, default=8, help="cyclic TPDO length (8)")
    p.add_argument("--bitrate", type=int, default=1_000_000, help="bit/s (1000000)")
    p.add_argument("--fd", action="store_true", help="CAN FD frames")
    p.add_argument("--data-bitrate", type=int, default=None, help="CAN FD data bit/s")
    p.add_argument("--no-sync-counter", action="store_true", help="SYNC without counter")
    p.add_argument("--heartbeat", type=float, default=0.02,
                   help="heartbeat producer time in s (0.02; 0: none)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from armcosim.gateway.can.busload import bus_load, cia402_layout

    layout = cia402_layout(args.axes, rpdo_bytes=RPDO_BYTES[args.mode],
                           tpdo_bytes=args.tpdo_bytes,
                           sync_bytes=0 if args.no_sync_counter else 1,
                           heartbeat_period=args.heartbeat or None)
    r = bus_load(layout, args.rate, bitrate=args.bitrate, data_bitrate=args.data_bitrate,
                 fd=args.fd)
    if args.json:
        print(jsonio.dumps({"rate_hz": r.rate_hz, "load": r.load, "fits": r.fits,
                          "max_rate_hz": r.max_rate_hz, "max_fitting_rate_hz": max_fitting_rate(r),
                          "cycle_time_s": r.cycle_time,
                          "frames": [{"name": n, "count": c, "time_s": t}
                                     for n, c, t in r.frames]}))
    else:
        for name, count, t in r.frames:
            print(f"{name:>14} x{count:<3} {1e6 * t:8.1f} µs each")
        print(f"{1e6 * r.cycle_time:.1f} µs of frames per cycle, background "
              f"{100 * r.background_load:.1f} % (heartbeats)")
        print(verdict(r, bitrate=args.bitrate, data_bitrate=args.data_bitrate, fd=args.fd))
    return 0 if r.fits else 1


def _bits(rate: float) -> str:
    """A bit rate for humans: 1 Mbit/s, 500 kbit/s, 2.5 Mbit/s."""
    for scale, unit in ((1e6, "Mbit/s"), (1e3, "kbit/s")):
        if rate >= scale:
            return f"{rate / scale:g} {unit}"
    return f"{rate:g} bit/s"


def max_fitting_rate(r: BusLoad) -> int | None:
    """The highest whole cycle rate in Hz at which the layout fits; None: any rate fits."""
    if math.isinf(r.max_rate_hz):
        return None
    n = math.floor(r.max_rate_hz)
    # max_rate_hz is where the load reaches 100 %: round down, never up past it
    while n > 0 and n * r.cycle_time + r.background_load > r.max_load:
        n -= 1
    return n


def _percent(r: BusLoad) -> str:
    """The load in %, with the digits it takes to agree with the verdict (582 Hz: 100.02 %)."""
    for digits in (1, 2, 3, 4):
        shown = f"{100 * r.load:.{digits}f}"
        if (float(shown) <= 100 * r.max_load) == r.fits:
            break
    return shown


def verdict(r: BusLoad, *, bitrate: float, data_bitrate: float | None = None,
            fd: bool = False) -> str:
    """One line in words: "fits" or "does not fit", the load, and the highest rate that fits."""
    bus = _bits(bitrate) + (" CAN FD" if fd else "")
    if fd and data_bitrate and data_bitrate != bitrate:
        bus += f" ({_bits(data_bitrate)} data phase)"
    head = f"{'fits' if r.fits else 'does not fit'}: {_percent(r)} % of {bus} at {r.rate_hz:g} Hz"
    n = max_fitting_rate(r)
    if n is None:
        return f"{head}; any rate fits"
    if n == 0 and r.background_load >= r.max_load:
        return (f"{head}; no rate fits: the background alone takes "
                f"{100 * r.background_load:.1f} %")
    if n == 0:
        return f"{head}; no whole rate in Hz fits (at most {r.max_rate_hz:.3g} Hz)"
    return f"{head}; at most {n} Hz fits"
