"""The cyclic path's speed-ups keep behaviour: cheap frame copies, the drive's CST fast
path, and the real-time session's settings (applied, then restored)."""

from __future__ import annotations

import contextlib
import copy
import gc
import itertools
import os
import struct
import sys
import threading
import time
import weakref
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import can
import numpy as np
import pytest

from armcosim.gateway.backends import open_backend
from armcosim.gateway.backends.canopen_sim import CanopenSimBackend
from armcosim.gateway.can import realtime
from armcosim.gateway.can.frames import FastCopyMessage, fast_message
from armcosim.gateway.can.realtime import (
    CpuLatencyRequest,
    RealtimeSession,
    SchedulingResult,
    check_cpu_latency,
    collect_young,
    set_scheduling,
)
from armcosim.gateway.errors import ConfigError
from armcosim.models.arm import cached_arm  # built in the first test that needs it, once
from armcosim.models.robot import load_robot_spec

SPEC = load_robot_spec("puma560")
_CH = itertools.count()
T = TypeVar("T")


def test_fast_copy_is_an_independent_equal_frame() -> None:
    m = fast_message(0x181, bytes(range(8)))
    m.timestamp, m.channel, m.is_rx = 12.5, "a", True
    for c in (copy.deepcopy(m), copy.copy(m)):
        assert type(c) is FastCopyMessage and c is not m
        assert c.equals(m) and c.channel == "a" and c.is_rx
    deep = copy.deepcopy(m)
    deep.data[0] = 0xFF  # a deep copy owns its data
    assert m.data[0] == 0
    odd = FastCopyMessage(arbitration_id=0x12345, is_extended_id=True, is_remote_frame=True,
                          dlc=3, channel=[1, 2])
    c = copy.deepcopy(odd)
    assert c.equals(odd) and c.channel == [1, 2] and c.channel is not odd.channel


def test_fast_copy_through_the_virtual_bus() -> None:
    ch = f"rt-test-{next(_CH)}"
    with can.Bus(interface="virtual", channel=ch) as a, \
            can.Bus(interface="virtual", channel=ch) as b:
        m = fast_message(0x80, b"\x07")
        a.send(m)
        m.data[0] = 9  # the sender may reuse its frame at once
        got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x80 and bytes(got.data) == b"\x07"
    assert isinstance(got, FastCopyMessage) and got.is_rx


def _cst_backend(fast: bool) -> CanopenSimBackend:
    be = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                      channel=f"rt-cst-{next(_CH)}", feedback_timeout=0.05)
    assert isinstance(be, CanopenSimBackend)
    if not fast:
        be.drive._cst_only = lambda: False  # type: ignore[method-assign]  # the general loop
    return be


def test_cst_fast_path_matches_the_general_inner_loop() -> None:
    rng = np.random.default_rng(3)
    tau_max = np.array([j.tau_max for j in SPEC.joints])
    kicks = rng.uniform(-0.1, 0.1, (60, 6)) * tau_max
    states = []
    for fast in (True, False):
        be = _cst_backend(fast)
        try:
            be.enable()
            assert type(be.drive)._cst_only(be.drive)  # every axis in CST
            for kick in kicks:  # gravity held, plus a random push: the arm moves
                state = be.read_state()
                qd_before = state.qd.copy()
                g = cached_arm(SPEC).gravload(state.q)
                be.write_torque(np.clip(g + kick, -tau_max, tau_max))
                be.advance()
                # the gateway's view (vectorised feedback path): the measurement is the
                # state, and qdd its finite difference over the period
                assert np.array_equal(be._q_meas, state.q)
                assert np.array_equal(be._qd_meas, state.qd)
                np.testing.assert_allclose(state.qdd, (state.qd - qd_before) / be.period,
                                           rtol=1e-12, atol=1e-9)
            assert be.stats["cycles_incomplete"] == 0 and not be.fault
            plant = be.drive.plant.state
            states.append((plant.q.copy(), plant.qd.copy(), be.drive.torque_pm))
        finally:
            be.shutdown()
    (q1, qd1, pm1), (q2, qd2, pm2) = states
    assert np.abs(q1).max() > 1e-4  # the arm moved
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd1, qd2, rtol=0, atol=1e-10)
    assert pm1 == pm2


def test_realtime_session_applies_and_restores() -> None:
    before = (sys.getswitchinterval(), gc.get_threshold(), gc.get_freeze_count())
    outer = RealtimeSession(switch_interval=2e-4)
    inner = RealtimeSession(switch_interval=1e-4)
    outer.start()
    try:
        assert sys.getswitchinterval() == pytest.approx(2e-4)
        assert gc.get_threshold()[2] >= 2**30 and gc.get_freeze_count() > 0
        assert gc.get_threshold()[:2] == before[1][:2]  # the young generations' thresholds
        assert not gc.isenabled() and RealtimeSession.manual_gc  # ... for collect_young
        inner.start()
        assert sys.getswitchinterval() == pytest.approx(1e-4)
        inner.stop()
        assert gc.get_threshold()[2] >= 2**30  # the outer session still holds
    finally:
        outer.stop()
        outer.stop()  # idempotent
    assert (sys.getswitchinterval(), gc.get_threshold(), gc.get_freeze_count()) == before
    assert gc.isenabled() and not RealtimeSession.manual_gc


def test_collect_young_collects_what_the_automatic_collector_would_have() -> None:
    assert collect_young() == -1  # outside a session: the automatic collector's job
    session = RealtimeSession()
    session.start()
    try:
        t0, t1, _ = gc.get_threshold()
        keep: list[list[object]] = []
        while gc.get_count()[0] < t0 - 50:
            keep.append([])  # tracked objects, alive
        assert collect_young() == -1  # not due yet: nothing collected
        cycles = []
        for _ in range(100):  # garbage only the cyclic collector frees
            a: list[object] = []
            a.append(a)
            cycles.append(weakref.ref(_Cell(a)))
        del a
        gens = [collect_young()]
        assert gens[0] in (0, 1) and gc.get_count()[0] < 50
        assert all(r() is None for r in cycles)  # the cycles were collected
        for _ in range(3 * t1):  # gen 1 every t1-th young collection, as automatic GC
            while gc.get_count()[0] < t0:
                keep.append([])
            gens.append(collect_young())
        assert 1 in gens and gens.count(1) <= 3 * t1 // (t1 - 1) + 1
        # a cycle with no time to spare: only once ten times the garbage is due
        while gc.get_count()[0] < 2 * t0:
            keep.append([])
        assert collect_young(spare=False) == -1
        while gc.get_count()[0] < 10 * t0:
            keep.append([])
        assert collect_young(spare=False) in (0, 1) and gc.get_count()[0] < 50
    finally:
        session.stop()
    assert collect_young() == -1


class _Cell:
    """A weak-referenceable object kept alive only by a reference cycle."""

    def __init__(self, cycle: list[object]) -> None:
        self.cycle = cycle
        cycle.append(self)


@pytest.mark.parametrize("value", [0.0, -1e-4, 1.0])
def test_realtime_session_rejects_bad_interval(value: float) -> None:
    with pytest.raises(ConfigError, match="switch_interval"):
        RealtimeSession(switch_interval=value)


def test_paced_backend_runs_in_a_session_and_restores_it() -> None:
    before = (sys.getswitchinterval(), gc.get_threshold())
    be = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                      channel=f"rt-paced-{next(_CH)}", pace=True,
                      switch_interval=3e-4)
    try:
        be.enable()
        assert sys.getswitchinterval() == pytest.approx(3e-4)
        for _ in range(5):
            be.read_state()
            be.write_torque(np.zeros(6))
            be.advance()
    finally:
        be.shutdown()
    assert (sys.getswitchinterval(), gc.get_threshold()) == before


def _in_thread(fn: Callable[[], T]) -> T:
    """Run ``fn`` in a new thread (scheduling policy is per thread: the test's stays)."""
    out: list[T] = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


def test_set_scheduling_reports_what_it_got() -> None:
    def fifo() -> tuple[SchedulingResult, int]:
        return set_scheduling("fifo", 10), os.sched_getscheduler(0)

    res, policy = _in_thread(fifo)
    if res.policy == "fifo":
        assert policy == os.SCHED_FIFO and "SCHED_FIFO priority 10" in res.describe()
    else:  # no privilege: the default policy, and why
        assert policy == os.SCHED_OTHER and "refused" in res.note
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this thread's policy is untouched
    assert set_scheduling("default").policy == "default"
    with pytest.raises(ConfigError, match="sched"):
        set_scheduling("deadline")
    with pytest.raises(ConfigError, match=r"1\.\.99"):
        set_scheduling("fifo", 0)


def test_the_watchdog_clocks_start_after_the_sessions_set_up(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The session's set-up collection holds the GIL for tens of ms (60 ms measured after
    a 1 kHz run's set-up), as long as a 1 kHz heartbeat timeout (50 ms): the heartbeat
    and feedback watchdogs must start counting after it, or they expire on the first
    cycle. (Heartbeats off, so no frame moves the clocks and the order alone decides.)"""
    ended: list[float] = []
    start = RealtimeSession.start

    def slow_start(self: RealtimeSession) -> None:
        start(self)
        time.sleep(0.08)  # a long set-up collection
        ended.append(time.monotonic())

    monkeypatch.setattr(RealtimeSession, "start", slow_start)
    be = open_backend("canopen-sim", spec=SPEC, period=1e-3, q0=np.zeros(6),
                      channel=f"rt-order-{next(_CH)}", pace=True, heartbeat_period=0,
                      master_heartbeat=0)
    try:
        be.enable()
        assert len(ended) == 1
        # the heartbeat clocks (private: no frame sets them with heartbeats off)
        assert min(be._hb_time) >= ended[0]  # type: ignore[attr-defined]
    finally:
        be.shutdown()


def _fds_on(path: Path) -> int:
    """How many of this process's descriptors are open on ``path``."""
    n = 0
    for fd in Path("/proc/self/fd").iterdir():
        with contextlib.suppress(OSError):  # the directory's own descriptor, gone by now
            n += fd.readlink() == path
    return n


def test_cpu_latency_request_is_written_and_held_until_closed(tmp_path: Path) -> None:
    device = tmp_path / "cpu_dma_latency"  # a plain file stands in for the device
    device.touch()
    req = CpuLatencyRequest(25e-6, device=str(device))
    assert (req.status, req.held) == ("off", False)
    assert req.open() and req.held and req.open()  # idempotent: one request
    assert device.read_bytes() == struct.pack("=i", 25)  # µs, a native 32-bit integer
    assert req.status == "held: 25 µs" and _fds_on(device) == 1  # held while open
    req.close()
    req.close()  # idempotent
    assert not req.held and _fds_on(device) == 0
    assert req.status == "held: 25 µs, released"


def test_cpu_latency_request_refused_or_off_says_so(tmp_path: Path) -> None:
    absent = tmp_path / "no" / "cpu_dma_latency"
    req = CpuLatencyRequest(0.0, device=str(absent))
    assert not req.open() and not req.held
    assert req.status.startswith("refused: ") and "No such file" in req.status
    off = CpuLatencyRequest(None, device=str(absent))
    assert not off.open() and off.status == "off"
    assert not absent.parent.exists()


@pytest.mark.parametrize("value", [0, 0.0, 2e-6, 1.0, None, False])
def test_cpu_latency_accepts(value: object) -> None:
    got = check_cpu_latency(value)
    assert got == (None if value is None or value is False else float(value))  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [-1e-6, 1.5, float("nan"), float("inf"), True, "0"])
def test_cpu_latency_refuses_with_the_key_and_value(value: object) -> None:
    with pytest.raises(ConfigError, match=r"backend_options\.cpu_latency = .*: expected a "
                                          r"wake-up latency in 0\.\.1 s"):
        check_cpu_latency(value, "backend_options.cpu_latency")
    with pytest.raises(ConfigError, match=r"backend_options\.cpu_latency"):
        open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                     channel=f"rt-bad-latency-{next(_CH)}", cpu_latency=value)


@pytest.fixture
def stand_in_device(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A plain file in place of /dev/cpu_dma_latency for every request the test makes."""
    device = tmp_path / "cpu_dma_latency"
    device.touch()
    monkeypatch.setattr(realtime, "CPU_LATENCY_DEVICE", str(device))
    return device


def test_the_session_holds_its_cpu_latency_request_while_it_runs(
        stand_in_device: Path) -> None:
    device = stand_in_device
    assert RealtimeSession().cpu_latency_status == "off"  # the default: no request
    session = RealtimeSession(cpu_latency=0.0)  # idle CPUs poll
    session.start()
    try:
        assert session.cpu_latency_status == "held: 0 µs" and _fds_on(device) == 1
        assert device.read_bytes() == struct.pack("=i", 0)
    finally:
        session.stop()
    assert _fds_on(device) == 0 and session.cpu_latency_status == "held: 0 µs, released"
    off = RealtimeSession(cpu_latency=None)
    off.start()
    off.stop()
    assert off.cpu_latency_status == "off"


def test_a_paced_backend_asks_for_its_configured_latency(stand_in_device: Path) -> None:
    device = stand_in_device
    be = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                      channel=f"rt-latency-{next(_CH)}", pace=True, cpu_latency=5e-5)
    assert isinstance(be, CanopenSimBackend)
    try:
        be.enable()
        assert be.cpu_latency_status == "held: 50 µs"
        assert device.read_bytes() == struct.pack("=i", 50)
    finally:
        be.shutdown()
    assert _fds_on(device) == 0
    device.write_bytes(b"")
    plain = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                         channel=f"rt-latency-default-{next(_CH)}", pace=True)
    assert isinstance(plain, CanopenSimBackend)
    try:
        plain.enable()  # the default asks for nothing: the machine's idle states stay
        assert plain.cpu_latency_status == "off" and device.read_bytes() == b""
    finally:
        plain.shutdown()


@pytest.mark.skipif(not os.access(realtime.CPU_LATENCY_DEVICE, os.R_OK | os.W_OK),
                    reason="no writable /dev/cpu_dma_latency (Linux PM QoS, root only)")
def test_the_kernel_applies_the_request_while_the_session_holds_it() -> None:
    def effective() -> int:  # the device reads back the value in force, µs
        fd = os.open(realtime.CPU_LATENCY_DEVICE, os.O_RDONLY)
        try:
            return int(struct.unpack("=i", os.read(fd, 4))[0])
        finally:
            os.close(fd)

    before = effective()
    if before == 0:
        pytest.skip("another process holds a 0 µs request: ours cannot be told apart")
    session = RealtimeSession(cpu_latency=0.0)
    session.start()
    try:
        assert session.cpu_latency_status == "held: 0 µs"
        assert effective() == 0
    finally:
        session.stop()
    assert effective() == before


def test_a_refused_latency_request_is_logged_and_the_run_goes_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr(realtime, "CPU_LATENCY_DEVICE", str(tmp_path / "absent"))
    be = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6),
                      channel=f"rt-latency-refused-{next(_CH)}", pace=True, cpu_latency=0)
    assert isinstance(be, CanopenSimBackend)
    try:
        with caplog.at_level("WARNING", logger="armcosim.backends.canopen"):
            be.enable()
        assert be.cpu_latency_status.startswith("refused: ")
        assert any("CPU wake-up latency request refused" in r.getMessage()
                   for r in caplog.records)
        for _ in range(3):
            be.write_torque(np.zeros(6))
            be.advance()
        assert not be.fault
    finally:
        be.shutdown()
