"""The kernel-side drop of a udp_multicast bus's own echoed frames (loopback only)."""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import can
import pytest

from armcosim.gateway.can.udp_echo import drop_frames, filter_program
from tests.reference.cia402_drive import open_bus

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="socket filters are Linux's")
OWN = [0x000, 0x080, 0x201, 0x202, 0x206, 0x601, 0x77F]
SENT = [0x000, 0x005, 0x07F, 0x080, 0x081, 0x0FF, 0x181, 0x201, 0x203, 0x206, 0x581, 0x601,
        0x701, 0x77F, 0x7FF]


def _drain(bus: Any, n: int) -> list[int]:
    """The ids received, waiting for ``n`` of them (at most 5 s), then for stragglers."""
    got: list[int] = []
    deadline = time.monotonic() + 5.0
    while len(got) < n and time.monotonic() < deadline:
        m = bus.recv(0.05)
        if m is not None:
            got.append(m.arbitration_id)
    while (m := bus.recv(0.1)) is not None:
        got.append(m.arbitration_id)
    return got


def test_own_ids_are_dropped_for_the_filtered_bus_only() -> None:
    group, port = "239.74.163.21", 44000 + os.getpid() % 1000
    gw, other = open_bus("udp_multicast", group, port), open_bus("udp_multicast", group, port)
    try:
        assert drop_frames(gw, OWN)
        for i in SENT:
            gw.send(can.Message(arbitration_id=i, data=b"\x01", is_extended_id=False))
        # the other member of the group gets every frame (what the drives must see) ...
        assert _drain(other, len(SENT)) == SENT
        # ... the filtered one only those that are not its own
        expected = [i for i in SENT if i not in OWN]
        assert _drain(gw, len(expected)) == expected
        # a frame in another layout (an int timestamp packs shorter) passes, own id or not
        gw.send(can.Message(timestamp=5, arbitration_id=0x080, data=b"", is_extended_id=False))
        assert _drain(gw, 1) == [0x080]
    finally:
        gw.shutdown()
        other.shutdown()


def test_other_buses_are_left_alone_and_bad_ids_refused() -> None:
    bus = can.Bus(interface="virtual", channel="udp-echo-test")
    try:
        assert not drop_frames(bus, OWN)
    finally:
        bus.shutdown()
    with pytest.raises(ValueError, match="11-bit"):
        filter_program([0x800])
    with pytest.raises(ValueError, match="11-bit"):
        filter_program([])
