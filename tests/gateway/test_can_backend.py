"""The ``canopen`` backend against the simulated CiA 402 drive on python-can's virtual bus.

Gateway and drive run in this process on one virtual channel, in lockstep: each
SYNC advances the drive's plant by one period, so simulated time is exact and the
runs are deterministic up to thread timing (which only matters where a test says
so, and then with generous bounds).
"""

from __future__ import annotations

import itertools
import math
import struct
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from armcosim.gateway.backends import ArmBackend, open_backend
from armcosim.gateway.backends.canopen_sim import CanopenSimBackend
from armcosim.gateway.can.faults import FaultConfig, FaultInjectingBus, junk_frames
from armcosim.gateway.can.trace import read_trace
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.drives.cia402 import State
from armcosim.gateway.errors import BackendInitError, ConfigError
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.record import read_run
from armcosim.gateway.supervisor import Limits, Supervisor
from armcosim.gateway.trajectory import MultiSegmentPath
from armcosim.models.arm import cached_arm  # built in the first test that needs it, once
from armcosim.models.robot import load_robot_spec

SPEC = load_robot_spec("puma560")
POINTS = np.array([[0, 0, 0, 0, 0, 0], [0.3, -0.3, 0.2, 0.4, -0.3, 0.5],
                   [0, 0, 0, 0, 0, 0]], float)
CT = Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6)
_CH = itertools.count()


def _backend(period: float = 5e-3, **options: Any) -> CanopenSimBackend:
    options.setdefault("faults", FaultConfig())  # a transparent wrapper, to inject into
    # generous: a late TPDO on a loaded machine must not look like a lost one
    options.setdefault("feedback_timeout", 0.05)
    be = open_backend("canopen-sim", spec=SPEC, period=period, q0=POINTS[0],
                      channel=f"can-test-{next(_CH)}", **options)
    assert isinstance(be, CanopenSimBackend)
    return be


def _loop(be: ArmBackend, *, durations: tuple[float, float] = (0.4, 0.4),
          **limit_overrides: Any) -> ControlLoop:
    path = MultiSegmentPath(POINTS, durations=list(durations), degree=5).sample(50.0)
    limits = Limits.from_robot(SPEC, **limit_overrides)
    servo = Servo(cached_arm(SPEC), ServoConfig(law="computed_torque", gains=CT, dt=be.period,
                                            tau_max=limits.tau_max))
    return ControlLoop(be, servo, path, Supervisor(limits), settle=0.1, stop_hold=0.05)


def _hook(be: CanopenSimBackend, at: dict[int, Callable[[], None]]) -> list[float]:
    """Run ``at[k]`` just before the advance of loop step k; returns wall times of advances."""
    original = be.advance
    walls: list[float] = []

    def advance() -> None:
        k = be.k
        if k in at:
            at[k]()
        original()
        walls.append(time.monotonic())

    be.advance = advance  # type: ignore[method-assign]
    return walls


def test_torque_mode_tracks_like_the_in_process_simulation() -> None:
    be = _backend()
    loop = _loop(be)
    r = loop.run()
    assert r.status == "completed", r.reason
    q_can = loop.recorder.arrays()["q"].copy()
    sim = open_backend("sim", spec=SPEC, period=5e-3, h_internal=1.25e-3, q0=POINTS[0])
    ref = _loop(sim)
    assert ref.run().status == "completed"
    q_sim = ref.recorder.arrays()["q"]
    # same plant, same RK4 steps; only counts and per mille quantisation differ
    assert np.abs(q_can - q_sim).max() < 2e-3
    assert max(r.rms_error) < 2e-3
    assert not [e for e in loop.supervisor.events if e.kind.startswith("can_")]
    assert be.stats["feedback_missed"] == 0 and be.stats["sync"] == r.steps


@pytest.mark.parametrize("mode", ["csp", "csv"])
def test_position_modes_track_with_the_drive_loop(mode: str) -> None:
    be = _backend(mode=mode)
    assert be.command_mode == "position"
    loop = _loop(be)
    r = loop.run()
    assert r.status == "completed", r.reason
    assert max(r.max_error) < 0.02  # the drive's own PID at 4 inner steps per SYNC
    assert np.all(loop.recorder.arrays()["tau"] == 0.0)  # the servo stays idle
    with pytest.raises(Exception, match="shut down"):
        be.write_position(POINTS[0], np.zeros(6))


def test_position_commands_are_checked_before_sending() -> None:
    with _backend(mode="csp") as be:
        be.enable()
        with pytest.raises(Exception, match=r"q\[2\] = 9\.0 is outside"):
            be.write_position([0, 9.0, 0, 0, 0, 0], np.zeros(6))
        with pytest.raises(Exception, match="write_position"):
            be.write_torque(np.zeros(6))


def _inject_emcy(be: CanopenSimBackend) -> None:
    assert be.fault_bus is not None
    be.fault_bus.raise_emcy(3, 0x2310)


def _inject_drive_fault(be: CanopenSimBackend) -> None:
    be.drive.inject_fault(4, 0x4310)


def _silence_feedback(be: CanopenSimBackend) -> None:
    assert be.fault_bus is not None
    be.fault_bus.silence(0x182)


def _implausible(be: CanopenSimBackend) -> None:
    def jump(m: can.Message) -> can.Message:
        p, v = struct.unpack("<ii", m.data)
        m.data = bytearray(struct.pack("<ii", p + 50_000_000, v))  # ~5 rad in one cycle
        return m

    assert be.fault_bus is not None
    be.fault_bus.tamper(0x185, jump)


def _malformed(be: CanopenSimBackend) -> None:
    def cut(m: can.Message) -> can.Message:
        m.data, m.dlc = m.data[:3], 3
        return m

    assert be.fault_bus is not None
    be.fault_bus.tamper(0x186, cut)


def _unknown(be: CanopenSimBackend) -> None:
    assert be.fault_bus is not None
    be.fault_bus.inject(can.Message(arbitration_id=0x123, data=b"\x01\x02",
                                    is_extended_id=False))


def _error_frame(be: CanopenSimBackend) -> None:
    assert be.fault_bus is not None
    be.fault_bus.inject_error_frame()


def _nmt_state(be: CanopenSimBackend) -> None:
    assert be.fault_bus is not None
    be.fault_bus.inject(can.Message(arbitration_id=0x702, data=[0x7F], is_extended_id=False))


FAULTS = {
    "emcy": (_inject_emcy, "can_emcy", "EMCY 0x2310"),  # with emcy = "stop"
    "drive_fault": (_inject_drive_fault, "can_drive_fault", "FAULT"),
    "watchdog": (_silence_feedback, "can_feedback_timeout",
                 "no feedback (TPDO 1 (0x182)) for 3"),
    "implausible": (_implausible, "can_implausible_feedback", "node 5: implausible"),
    "malformed": (_malformed, "can_malformed_frame", "0x186 from node 6: 3 bytes"),
    "unknown": (_unknown, "can_unknown_frame", "unknown frame 0x123"),
    "bus_error": (_error_frame, "can_bus_error", "error frame"),
    "nmt_state": (_nmt_state, "can_nmt_state", "node 2 left OPERATIONAL"),
}
K_INJECT = 40


@pytest.mark.parametrize("name", sorted(FAULTS))
def test_fault_gives_quick_stop_within_three_cycles(name: str, tmp_path: Path) -> None:
    inject, kind, fragment = FAULTS[name]
    be = _backend(emcy="stop" if name == "emcy" else "fault")
    drive = be.drive
    loop = _loop(be)
    states: list[list[State]] = []

    def look() -> None:  # the drives' states a few cycles after the fault
        states.append([drive.state_of(n) for n in be.node_ids])

    _hook(be, {K_INJECT: lambda: inject(be), K_INJECT + 6: look})
    r = loop.run()  # never raises
    events = loop.supervisor.events
    assert r.status == "stopped", (r.status, r.reason)
    assert fragment in r.reason
    cause = [e for e in events if e.kind == kind]
    assert cause and fragment in cause[0].message
    qs = [e for e in events if e.kind == "can_quick_stop"]
    assert len(qs) == 1 and 1 <= qs[0].k - K_INJECT <= 3, [(e.kind, e.k) for e in events]
    assert any(e.kind == "can_quick_stop_confirmed" for e in events)
    # every axis is braking or holding; the faulted one may be in FAULT
    assert all(s in (State.QUICK_STOP_ACTIVE, State.FAULT, State.FAULT_REACTION_ACTIVE)
               for s in states[0]), states
    if name == "emcy":  # the cause is in the recording too
        loop.recorder.write(tmp_path, fmt="csv", events=events, meta={})
        _, recorded, _ = read_run(tmp_path)
        assert any(fragment in str(e["message"]) for e in recorded)


def test_heartbeat_loss_within_consumer_time_plus_one_cycle() -> None:
    be = _backend(heartbeat_period=0.02, heartbeat_timeout=0.1)
    loop = _loop(be, durations=(1.0, 1.0))
    silenced: list[float] = []
    stopped: list[float] = []
    original = be.advance

    def advance() -> None:
        if be.k == K_INJECT:
            assert be.fault_bus is not None
            be.fault_bus.silence(0x704)
            silenced.append(time.monotonic())
        if silenced:
            # the consumer time is wall time: pace the cycles after the loss, or a fast
            # machine runs the rest of this lockstep run (~0.3 s here) before it elapses
            time.sleep(be.period)
        original()
        if be.fault and not stopped:
            stopped.append(time.monotonic())

    be.advance = advance  # type: ignore[method-assign]
    r = loop.run()
    assert r.status == "stopped" and "node 4: no heartbeat" in r.reason
    late = stopped[0] - silenced[0]
    # at most the consumer time after the last heartbeat, plus one (lockstep: short) cycle;
    # at least the consumer time less one producer period. Wall-clock bounds: generous.
    assert 0.1 - 0.02 - 0.01 <= late <= 0.1 + 0.1, late


def test_drive_fault_names_the_emcy_that_came_with_it() -> None:
    be = _backend()
    loop = _loop(be)
    _hook(be, {K_INJECT: lambda: _inject_drive_fault(be)})
    r = loop.run()
    assert r.status == "stopped" and "node 4 reports FAULT" in r.reason
    assert "after EMCY 0x4310" in r.reason, r.reason


def test_a_warning_emcy_is_recorded_and_stops_nothing() -> None:
    be = _backend()  # emcy = "fault": only a drive that reports FAULT stops the axes
    loop = _loop(be)
    _hook(be, {K_INJECT: lambda: _inject_emcy(be)})
    r = loop.run()
    assert r.status == "completed", r.reason
    warned = [e for e in loop.supervisor.events if e.kind == "can_emcy_warning"]
    assert len(warned) == 1 and "EMCY 0x2310" in warned[0].message
    assert "node 1" in warned[0].message or "from node" in warned[0].message
    assert not any(e.kind == "can_quick_stop" for e in loop.supervisor.events)


def test_fault_reset_is_the_only_way_back() -> None:
    with _backend(emcy="stop") as be:
        be.enable()
        for _ in range(5):
            be.write_torque(np.zeros(6))
            be.advance()
        _inject_emcy(be)
        be.advance()
        assert "EMCY" in be.fault
        for _ in range(5):  # latched: nothing moves it out of quick stop
            be.write_torque(np.zeros(6))
            be.advance()
        assert be.fault and {be.drive.state_of(n) for n in be.node_ids} == \
            {State.QUICK_STOP_ACTIVE}
        be.fault_reset()
        assert not be.fault
        assert {be.drive.state_of(n) for n in be.node_ids} == {State.OPERATION_ENABLED}
        for _ in range(20):
            be.write_torque(np.zeros(6))
            be.advance()
        assert not be.fault
        kinds = [e.kind for e in be.take_events()]
        assert kinds.count("can_quick_stop") == 1 and "can_fault_reset" in kinds


def test_failed_sends_stop_the_arm_once_the_bus_is_back() -> None:
    be = _backend()
    loop = _loop(be)
    fb = be.fault_bus
    assert fb is not None
    _hook(be, {K_INJECT: lambda: fb.fail_sends("bus off"),
               K_INJECT + 1: lambda: fb.fail_sends(None)})
    r = loop.run()
    assert r.status == "stopped" and "bus off" in r.reason
    assert any(e.kind == "can_quick_stop_confirmed" for e in loop.supervisor.events)


def test_five_percent_loss_and_two_percent_duplicates_do_not_stop_the_arm() -> None:
    # 10 s of simulated time at 50 Hz (500 cycles). With 5 % loss each way an axis misses
    # its feedback in ~10 % of the cycles (the SYNC or its TPDO lost), so 3 misses in a row
    # happen about once per 1000 axis-cycles: the watchdog here tolerates 6.
    # The heartbeat consumer time must outlast a stall of this process that is not the
    # fault under test (0.51 s was seen late in a full test session, at load 1.3); losing
    # 1 s of heartbeats to 5 % loss alone would take ten in a row.
    be = _backend(period=0.02, watchdog_cycles=6, fault_seed=11, feedback_timeout=0.02,
                  heartbeat_timeout=1.0)
    drive = be.drive
    fb = be.fault_bus
    assert fb is not None
    loop = _loop(be, durations=(5.0, 5.0), max_feedback_age=6)
    loss = FaultConfig(drop=0.05, duplicate=0.02, direction="both")
    _hook(be, {0: lambda: fb.set_config(loss), loop.n_steps - 2: lambda: fb.set_config(
        FaultConfig())})
    r = loop.run()
    assert r.status == "completed", r.reason
    assert r.sim_time >= 10.0 - 1e-9
    assert fb.counts["dropped_rx"] > 100 and fb.counts["dropped_tx"] > 100
    assert fb.counts["duplicated_rx"] > 40 and fb.counts["duplicated_tx"] > 40
    assert be.stats["feedback_missed"] > 100
    assert drive.stats["sync_lost"] > 10 and drive.stats["sync_duplicate"] > 5
    assert not [e for e in loop.supervisor.events if e.kind == "can_quick_stop"]
    assert max(r.max_error) < 0.05


def test_a_thousand_junk_frames_crash_nothing() -> None:
    be = _backend()
    drive = be.drive
    loop = _loop(be)
    ch = be.drive.bus.channel_id  # type: ignore[attr-defined]
    junk_bus = can.Bus(interface="virtual", channel=ch)
    answers: list[int] = []

    def junk() -> None:
        for m in junk_frames(1000, seed=2026):
            junk_bus.send(m)

    def still_alive() -> None:
        answers.append(int(be.nodes[0].sdo[0x1000].raw))

    _hook(be, {K_INJECT: junk, K_INJECT + 5: still_alive})
    try:
        r = loop.run()
    finally:
        junk_bus.shutdown()
    assert r.status == "stopped"  # unknown frames stop the arm; nothing raised
    assert answers == [0x00020192]  # the drive still serves SDO after the junk
    assert be.stats["unknown"] + be.stats["malformed"] + be.stats["error_frames"] > 500
    assert be.stats["callback_errors"] == 0
    assert drive.stats["syncs"] > K_INJECT + 5  # the drive's receive thread kept going


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_trace_holds_every_frame_of_the_run(tmp_path: Path, suffix: str) -> None:
    ch = f"can-trace-{next(_CH)}"
    witness = can.Bus(interface="virtual", channel=ch)  # sees every frame on the channel
    path = tmp_path / f"run{suffix}"
    try:
        be = open_backend("canopen-sim", spec=SPEC, period=5e-3, q0=POINTS[0],
                          channel=ch, trace=path, heartbeat_period=0, master_heartbeat=0)
        with be:
            be.enable()
            for _ in range(30):
                be.write_torque(np.zeros(6))
                be.advance()
        seen = []
        while (m := witness.recv(0.05)) is not None:
            seen.append(m)
    finally:
        witness.shutdown()
    traced = read_trace(path)
    key: Callable[[can.Message], tuple[int, bytes]] = \
        lambda m: (m.arbitration_id, bytes(m.data))  # noqa: E731
    on_bus, in_trace = Counter(map(key, seen)), Counter(map(key, traced))
    assert not in_trace - on_bus  # the trace holds nothing that was not on the bus
    # and everything that was, except what the drive sent before the gateway opened its
    # bus: boot-up messages and heartbeats, all before the gateway's first frame
    first = [key(m) for m in seen].index((0x000, b"\x80\x01"))
    before = Counter(map(key, seen[:first]))
    missing = on_bus - in_trace
    assert not missing - before and all(cob & 0x780 == 0x700 for cob, _ in missing)
    assert len(traced) > 30 * 13  # SYNC + 6 RPDO + 6 TPDO a cycle, and the set-up
    assert sum(1 for m in traced if m.arbitration_id == 0x80) == 30


def test_configuration_errors_name_the_key() -> None:
    with pytest.raises(ConfigError, match=r"backend_options\.mode = 'pp'"):
        _backend(mode="pp")
    with pytest.raises(ConfigError, match=r"backend_options\.node_ids"):
        _backend(node_ids=(1, 2, 3, 4, 5, 5))
    with pytest.raises(ConfigError, match=r"backend_options\.axes\[2\]\.gear: unknown key"):
        _backend(axes=[{}, {"gear": 2}, {}, {}, {}, {}])
    with pytest.raises(ConfigError, match="whole number of µs"):
        _backend(period=1.5e-7 + 1e-3)


def test_init_errors_are_clear() -> None:
    with pytest.raises(BackendInitError, match="does not answer"):  # nobody on the channel
        open_backend("canopen", spec=SPEC, period=5e-3, interface="virtual",
                     channel=f"can-empty-{next(_CH)}", sdo_timeout=0.05)
    with pytest.raises(BackendInitError, match=r"q0\[2\]"):  # the arm is elsewhere
        open_backend("canopen-sim", spec=SPEC, period=5e-3, q0=[0, 0.5, 0, 0, 0, 0],
                     channel=f"can-q0-{next(_CH)}", drive={"q0": [0.0] * 6})
    with pytest.raises(BackendInitError, match="0x6076 motor rated torque"):
        open_backend("canopen-sim", spec=SPEC, period=5e-3, q0=POINTS[0],
                     channel=f"can-axes-{next(_CH)}",
                     drive={"axes": [{"rated_torque": 1.0}] + [{}] * 5})


def test_canopen_without_a_bus_is_an_error_not_a_simulator(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("armcosim.gateway.backends.canopen_config.python_can_configured",
                        lambda: False)
    with pytest.raises(ConfigError, match=r"interface is not set.*'canopen-sim'"):
        open_backend("canopen", spec=SPEC, period=5e-3)


def test_bus_load_is_checked_for_the_configured_rate(caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level("WARNING", logger="armcosim.can.busload"), \
            _backend(period=1e-3, mode="csp", bitrate=1_000_000) as be:
        assert be.bus_load is not None and not be.bus_load.fits
    assert "cannot run at 1000 Hz" in caplog.text
    with _backend(period=2e-3, bitrate=1_000_000) as be:
        assert be.bus_load is not None and be.bus_load.fits
        assert math.isclose(be.bus_load.rate_hz, 500.0)


def test_unused_fault_bus_is_transparent() -> None:
    with _backend() as be:
        assert isinstance(be.fault_bus, FaultInjectingBus)
        be.enable()
        for _ in range(10):
            be.write_torque(np.zeros(6))
            be.advance()
        assert be.state.age == 0 and not be.fault


class _PacingClock:
    """The backend's pacing clock, advanced by the test alone: ``perf_counter`` reads it,
    ``wait_until`` moves it to the deadline (no real sleep), and ``stall`` is the gateway's
    process losing its CPU. Every other ``time`` function is the real one."""

    def __init__(self) -> None:
        self.now = 1000.0

    def perf_counter(self) -> float:
        return self.now

    def wait_until(self, deadline: float, spin: float) -> float:
        self.now = max(self.now, deadline)
        return self.now

    def stall(self, seconds: float) -> None:
        self.now += seconds

    def __getattr__(self, name: str) -> Any:
        return getattr(time, name)

    @classmethod
    def installed(cls, monkeypatch: pytest.MonkeyPatch) -> _PacingClock:
        """A clock that the canopen backend's module paces on, for this test only."""
        from armcosim.gateway.backends import canopen as backend_module

        clock = cls()
        monkeypatch.setattr(backend_module, "time", clock)
        monkeypatch.setattr(backend_module, "wait_until", clock.wait_until)
        return clock


def test_a_late_cycle_skips_slots_and_never_bursts(monkeypatch: pytest.MonkeyPatch) -> None:
    # On the pacing clock alone (deterministic, whatever the machine's load): SYNC n goes
    # out at slot n; a stall of 3.4 periods after SYNC 19 makes slot 20 late, and the
    # backend skips slots 20-22 (the 3 it missed) and sends at slot 23, never back to back
    clock = _PacingClock.installed(monkeypatch)
    period = 5e-3
    with _backend(period=period, pace=True, realtime=False) as be:
        be.enable()
        t0 = clock.now
        for k in range(40):
            be.write_torque(np.zeros(6))
            if k == 20:
                clock.stall(3.4 * period)  # the gateway's process stalls
            be.advance()
        timing = be.cycle_timing()
        sent = np.frombuffer(be._sync_log, dtype=float)
    slots = np.rint((sent[-40:] - sent[-40]) / period)
    assert slots.tolist() == list(range(20)) + list(range(23, 43)), slots
    assert clock.now - t0 >= 42 * period
    assert timing["syncs"] == 40.0
    assert timing["intervals_under_0.5T"] == 0.0, timing
    assert timing["skipped_slots"] == 3.0 and timing["late_cycles"] == 1.0, timing
    assert timing["intervals_over_1.5T"] == 1.0 and timing["missed_cycles"] >= 1.0, timing


def test_a_cycle_late_by_less_than_half_a_period_sends_its_sync_late_in_its_slot(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # 0.3 periods late: no slot is skipped (a skipped slot is an interval of 2 T, a lost
    # SYNC to the drives); SYNC 20 goes out 0.3 T late and SYNC 21 at its own slot
    clock = _PacingClock.installed(monkeypatch)
    period = 5e-3
    with _backend(period=period, pace=True, realtime=False) as be:
        be.enable()
        for k in range(40):
            be.write_torque(np.zeros(6))
            if k == 20:
                clock.stall(1.3 * period)  # slot 20 is 0.3 T behind when the cycle gets there
            be.advance()
        timing = be.cycle_timing()
        sent = np.frombuffer(be._sync_log, dtype=float)
    at = (sent[-40:] - sent[-40]) / period
    assert np.allclose(at[:20], np.arange(20), atol=0.02)
    assert abs(at[20] - 20.3) < 0.02  # late, in its slot
    assert np.allclose(at[21:], np.arange(21, 40), atol=0.02)  # the grid kept
    assert timing["skipped_slots"] == 0.0 and timing["late_cycles"] == 1.0, timing
    assert timing["intervals_over_1.5T"] == 0.0 and timing["intervals_under_0.5T"] == 0.0


def _until(done: Callable[[], bool], what: str) -> None:
    """Wait for the receive thread to get there (a condition, not a time measured)."""
    deadline = time.monotonic() + 10.0
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"not within 10 s: {what}")
        time.sleep(1e-3)


def test_feedback_late_in_every_cycle_is_taken_with_its_age_and_trips_no_watchdog() -> None:
    # Node 2 answers every SYNC, but only after the gateway's feedback timeout and before
    # the next SYNC (inside the SYNC period: CiA 301's synchronous window). Each cycle is
    # incomplete (a missed cycle, as the acceptance counts it), yet the drive is not
    # silent: the late measurement is taken one cycle later, one period old, and the
    # 3-cycle feedback watchdog must not fire. When the node really goes silent, the
    # watchdog fires after 3 periods without any frame, as before.
    held: list[can.Message] = []
    with _backend(feedback_timeout=0.005) as be:  # not paced: SYNC when the test says
        fb = be.fault_bus
        assert fb is not None
        be.enable()
        hold = np.zeros(6)
        for _ in range(3):
            be.write_torque(hold)
            be.advance()
        assert be.state.age == 0
        fb.tamper(0x182, lambda m: held.append(m))
        inv = be.units.inv_pos_scale[1]
        n_late = 12
        for k in range(n_late):
            be.write_torque(hold)
            be.advance()  # times out waiting for node 2
            assert not be.fault, be.fault
            assert be.state.age == 1, (k, be.state.age)
            if k:  # the measurement taken now: the last late frame, predicted a period on
                p, v = struct.unpack("<ii", bytes(held[k - 1].data))
                assert be.state.q[1] == pytest.approx((p + v * be.period) * inv, abs=1e-12)
                assert be.state.qd[1] == pytest.approx(v * inv, abs=1e-12)
            n_held, cycle = k + 1, be._cycle
            _until(lambda: len(held) == n_held, "the drive's answer to this SYNC")  # noqa: B023
            fb.inject(held[k])  # delivered after the cycle, before the next SYNC
            _until(lambda: be._stamp[1] == cycle, "the late frame handled")  # noqa: B023
        assert be.stats["cycles_incomplete"] == n_late
        assert be.stats["feedback_late"] == n_late - 1
        assert be.stats["feedback_missed"] == 1  # the first: nothing had come yet
        assert not [e for e in be.take_events() if e.kind == "can_feedback_timeout"]
        ages = []
        for _ in range(3):  # now silent: the last late frame is taken, then nothing comes
            be.write_torque(hold)
            be.advance()
            ages.append(be.state.age)
        assert ages == [1, 2, 3], ages
        assert "node 2: no feedback (TPDO 1 (0x182)) for 3 cycles" in be.fault
