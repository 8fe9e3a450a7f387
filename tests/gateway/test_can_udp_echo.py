"""The kernel-side drop of a udp_multicast bus's own echoed frames (loopback only)."""

from __future__ import annotations

import os
import sys
import threading
import time
from typing import Any

import can
import numpy as np
import pytest

from armcosim.gateway.backends.canopen import CanopenBackend
from armcosim.gateway.can.listener import SharedReceive
from armcosim.gateway.can.udp_echo import (
    DatagramBatch,
    DatagramReader,
    drop_frames,
    filter_program,
)
from armcosim.gateway.drives.sim_drive import SimulatedDrive
from armcosim.models.arm import cached_arm
from armcosim.models.robot import RobotSpec, load_robot_spec
from tests.gateway.udp_twin import twin_and_gateway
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


def _twin_and_gateway(monkeypatch: pytest.MonkeyPatch, spec: RobotSpec, group: str,
                      base_port: int, feedback_timeout: float
                      ) -> tuple[SimulatedDrive, CanopenBackend]:
    """The drive twin and the canopen backend (5 ms, lockstep) on one loopback group."""
    return twin_and_gateway(monkeypatch, spec, group, base_port + os.getpid() % 1000,
                            feedback_timeout)


def test_drive_twin_and_gateway_over_udp_get_none_of_their_own_frames(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # the bench's process layout, in one process: the drive twin and the canopen backend
    # on one loopback group; each one's socket drops its own frames, nothing else
    spec = load_robot_spec("puma560")
    arm = cached_arm(spec)
    seen: list[int] = []
    on_frame = SimulatedDrive._on_frame

    def counting(self: SimulatedDrive, msg: can.Message) -> None:
        seen.append(msg.arbitration_id)
        on_frame(self, msg)

    monkeypatch.setattr(SimulatedDrive, "_on_frame", counting)
    drive, be = _twin_and_gateway(monkeypatch, spec, "239.74.163.22", 45000, 0.1)
    try:
        with be:
            be.enable()
            echoed, n_seen = be.stats["echoed"], len(seen)
            for _ in range(50):
                be.write_torque(arm.gravload(be.state.q))
                be.advance()
            assert not be.fault, be.fault
            assert be.state.age == 0 and be.stats["cycles_incomplete"] == 0
            assert be.echo_filter and drive.echo_filter
            assert be.stats["echoed"] == echoed  # none of its 350 SYNCs and RPDOs came back
        cyclic = seen[n_seen:]
        assert cyclic.count(0x80) >= 50  # the master's frames reach the drive ...
        own = {0x180 + n for n in drive.node_ids} | {0x700 + n for n in drive.node_ids}
        assert not own & set(cyclic)  # ... its own TPDOs and heartbeats do not
    finally:
        drive.shutdown()
        drive.bus.shutdown()


def test_shared_receive_hands_waiting_frames_to_the_cycle_in_order() -> None:
    group, port = "239.74.163.23", 46000 + os.getpid() % 1000
    gw, other = open_bus("udp_multicast", group, port), open_bus("udp_multicast", group, port)
    try:
        shared = SharedReceive.of(gw)
        assert shared is not None and SharedReceive.of(can.Bus(
            interface="virtual", channel="shared-rx-test")) is None
        for i in range(10):
            other.send(can.Message(arbitration_id=0x181, data=bytes([i]), is_extended_id=False))
        # no receive thread ran: the first frame as the thread would take it ...
        first = None
        deadline = time.monotonic() + 5.0
        while first is None and time.monotonic() < deadline:
            first = shared.recv(0.05)
        assert first is not None and first.data[0] == 0
        got: list[int] = []

        def take(m: can.Message) -> None:
            got.append(m.data[0])

        # ... and while it holds that frame (not handled yet) the cycle takes none: it
        # waits for the lock until its deadline
        t0 = time.perf_counter()
        assert shared.collect(take, lambda: False, t0 + 0.05) == 0
        assert time.perf_counter() - t0 >= 0.05 and got == []
        shared.done()
        # then the rest, in order, until complete() (the ninth)
        assert shared.collect(take, lambda: len(got) == 9, time.perf_counter() + 5.0) == 9
        assert got == list(range(1, 10))
        # nothing waiting: only the deadline ends the wait
        assert shared.collect(take, lambda: False, time.perf_counter() + 0.02) == 0
    finally:
        gw.shutdown()
        other.shutdown()


def test_collect_takes_frames_until_complete_or_the_deadline() -> None:
    group, port = "239.74.163.27", 49000 + os.getpid() % 1000
    gw, other = open_bus("udp_multicast", group, port), open_bus("udp_multicast", group, port)
    try:
        shared = SharedReceive.of(gw)
        assert shared is not None
        got: list[int] = []
        # nothing comes: it returns at the deadline, not before and not much after
        t0 = time.perf_counter()
        assert shared.collect(lambda m: got.append(m.data[0]), lambda: False, t0 + 0.05) == 0
        assert 0.05 <= time.perf_counter() - t0 < 0.5
        # frames sent after the wait began are taken as they come, until complete()
        sender = threading.Timer(0.02, lambda: [other.send(can.Message(
            arbitration_id=0x181, data=bytes([i]), is_extended_id=False)) for i in range(5)])
        sender.start()
        n = shared.collect(lambda m: got.append(m.data[0]), lambda: len(got) >= 3,
                           time.perf_counter() + 5.0)
        sender.join()
        assert n == 3 and got == [0, 1, 2]
        # the rest wait for the next reader, in order
        first = None
        deadline = time.monotonic() + 5.0
        while first is None and time.monotonic() < deadline:
            first = shared.recv(0.05)
        assert first is not None and first.data[0] == 3
        # while the receive thread holds a frame, a collect waits for it (then goes on)
        release = threading.Timer(0.05, shared.done)
        release.start()
        t0 = time.perf_counter()
        assert shared.collect(lambda m: got.append(m.data[0]), lambda: len(got) >= 4,
                              t0 + 5.0) == 1
        release.join()
        assert got[-1] == 4 and time.perf_counter() - t0 >= 0.04
        # a deadline already past takes nothing
        assert shared.collect(lambda m: got.append(0), lambda: False, time.perf_counter()) == 0
    finally:
        gw.shutdown()
        other.shutdown()


def test_feedback_reaches_the_cycle_with_no_receive_thread_at_all(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # the worst case of a starved receive thread: after enabling it reads nothing (as if
    # it never got a CPU); every frame reaches the backend through the cycle's collect
    spec = load_robot_spec("puma560")
    arm = cached_arm(spec)
    drive, be = _twin_and_gateway(monkeypatch, spec, "239.74.163.24", 47000, 0.02)
    try:
        with be:
            be.enable()
            shared = be._shared_rx
            assert shared is not None
            read = shared.recv
            starved = True
            entered = threading.Event()

            def starving(timeout: float | None = None) -> can.Message | None:
                if starved:
                    entered.set()
                    time.sleep(0.005)
                    return None
                return read(timeout)

            shared.recv = starving  # type: ignore[method-assign]
            assert entered.wait(5.0)  # the thread's current wait has ended: it reads no more
            n = 20
            for _ in range(n):
                be.write_torque(arm.gravload(be.state.q))
                be.advance()
                assert not be.fault, be.fault
            # the cycle takes its feedback off the socket itself (SharedReceive.collect):
            # complete cycles, unless the drive answered later than the timeout (then
            # taken a cycle later, age 1)
            assert be.stats["drained"] >= 6 * (n - 2), be.stats
            assert be.stats["cycles_incomplete"] <= 2, be.stats
            assert be.state.age <= 1
            starved = False  # the shutdown's SDO answers come through the thread again
    finally:
        drive.shutdown()
        drive.bus.shutdown()


_FIELDS = ("arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame", "channel",
           "dlc", "is_fd", "bitrate_switch", "error_state_indicator", "is_rx")


def _frames_to_send() -> list[can.Message]:
    rng = np.random.default_rng(7)
    out = []
    for k in range(120):  # mostly the cyclic kind (the same layout again and again) ...
        cid = 0x181 + k % 6
        out.append(can.Message(arbitration_id=cid, data=rng.bytes(8), is_extended_id=False))
    out += [  # ... and every other kind python-can's encoding carries
        can.Message(arbitration_id=0x000, data=b"\x01\x00", is_extended_id=False),
        can.Message(arbitration_id=0x080, data=b"", is_extended_id=False),
        can.Message(arbitration_id=0x701, data=b"\x05", is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDE, data=b"\x11\x22\x33", is_extended_id=True),
        can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=4, is_extended_id=False),
        can.Message(arbitration_id=0x0, is_error_frame=True, is_extended_id=False),
        can.Message(arbitration_id=0x321, data=b"data", channel="x\xa4data\xc4", dlc=4,
                    is_extended_id=False),  # the key's bytes inside the channel name
        can.Message(timestamp=12.5, arbitration_id=0x181, data=bytes(8), is_extended_id=False),
        can.Message(timestamp=13, arbitration_id=0x182, data=bytes(7), is_extended_id=False),
        can.Message(arbitration_id=0x183, data=bytes(12), is_fd=True, is_extended_id=False),
        can.Message(arbitration_id=0x184, data=b"\xc4\x08" * 4, is_extended_id=False),
    ]
    for k in range(20):  # a sender whose timestamps vary: every datagram new
        out.append(can.Message(timestamp=1000.0 + k / 7, arbitration_id=0x185,
                               data=bytes([k] * 8), is_extended_id=False))
    return out


def test_the_direct_reader_returns_what_python_can_returns() -> None:
    group, port = "239.74.163.28", 50000 + os.getpid() % 1000
    sender, ref, mine = (open_bus("udp_multicast", group, port) for _ in range(3))
    try:
        reader = DatagramReader.of(mine)
        assert reader is not None
        assert DatagramReader.of(can.Bus(interface="virtual", channel="reader-test")) is None
        sent = _frames_to_send()
        for m in sent:
            sender.send(m, timeout=0.01)
        mine.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
                  timeout=0.5)  # python-can sets a 0.5 s timeout on the socket now ...
        expected: list[can.Message] = []
        while (m := ref.recv(0.3)) is not None:  # python-can's own decoding: the reference
            expected.append(m)
        got: list[can.Message] = []
        deadline = time.monotonic() + 5.0
        while len(got) < len(expected) and time.monotonic() < deadline:
            if (r := reader.read()) is not None:
                got.append(r)
        # empty now; and a read of an empty socket does not wait out the send timeout
        t1 = time.perf_counter()
        assert reader.read() is None and time.perf_counter() - t1 < 0.1
        assert len(expected) >= len(sent)  # and mine's own 0x7FF (its echo, to both)
        assert len(got) == len(expected)
        for a, b in zip(got, expected, strict=True):
            for f in _FIELDS:
                assert getattr(a, f) == getattr(b, f), (f, a, b)
            assert bytes(a.data) == bytes(b.data), (a, b)
            assert isinstance(a.data, bytearray)
            assert abs(a.timestamp - b.timestamp) < 1.0  # both the kernel's receive time
        # the cyclic frames came from memory, not from a full decode each
        assert reader.decoded < 60, reader.decoded
        reader.close()
        reader.close()  # idempotent
    finally:
        for bus in (sender, ref, mine):
            bus.shutdown()


def test_a_batch_sends_python_cans_datagrams_in_one_call() -> None:
    group, port = "239.74.163.29", 51000 + os.getpid() % 1000
    gw, ref = open_bus("udp_multicast", group, port), open_bus("udp_multicast", group, port)
    try:
        msgs = [can.Message(arbitration_id=0x201 + j, data=bytes(2), is_extended_id=False)
                for j in range(6)]
        batch = DatagramBatch.of(gw, msgs)
        assert batch is not None
        assert DatagramBatch.of(can.Bus(interface="virtual", channel="batch-test"), msgs) is None
        assert DatagramBatch.of(gw, []) is None
        sent: list[tuple[int, bytes]] = []
        for k in range(5):
            for j in range(6):
                gram, at = batch.payload(j)
                data = bytes([k, j])
                gram[at:at + 2] = data
                sent.append((0x201 + j, data))
            assert batch.send() == 6
        got: list[tuple[int, bytes]] = []
        while (m := ref.recv(0.3)) is not None:  # python-can's own decoding
            got.append((m.arbitration_id, bytes(m.data)))
        assert got == sent
    finally:
        gw.shutdown()
        ref.shutdown()


def test_the_gateways_rpdos_go_out_as_one_batch_with_the_same_frames(
        monkeypatch: pytest.MonkeyPatch) -> None:
    spec = load_robot_spec("puma560")
    arm = cached_arm(spec)
    group, base = "239.74.163.30", 52000
    drive, be = _twin_and_gateway(monkeypatch, spec, group, base, 0.5)
    spy = open_bus("udp_multicast", group, base + os.getpid() % 1000)
    try:
        with be:
            be.enable()
            assert be._rpdo_batch is not None
            while spy.recv(0) is not None:
                pass
            packed: list[tuple[int, bytes]] = []
            for k in range(10):
                be.write_torque(arm.gravload(be.state.q) * (1.0 + 0.01 * k))
                packed += [(msg.arbitration_id, bytes(msg.data)) for msg, *_ in be._cyclic]
                be.advance()
            rpdos: list[tuple[int, bytes]] = []
            deadline = time.monotonic() + 5.0
            while len(rpdos) < len(packed) and time.monotonic() < deadline:
                m = spy.recv(0.05)
                if m is not None and 0x201 <= m.arbitration_id <= 0x206:
                    rpdos.append((m.arbitration_id, bytes(m.data)))
            assert rpdos == packed  # what the drives received is what the cycle packed
            assert be.stats["send_errors"] == 0
    finally:
        spy.shutdown()
        drive.shutdown()
        drive.bus.shutdown()
