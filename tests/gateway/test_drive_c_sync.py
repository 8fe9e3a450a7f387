"""The drive twin's SYNC in C (``acs_drive_sync``) against its Python path.

The Python path of :class:`SimulatedDrive` is the reference: with ``c_sync`` on and
off the same commands must give the same TPDO frames, byte for byte, and the same
plant bits. On ``udp_multicast`` the C sends the datagrams itself; they are read back
here by a plain python-can bus, whose own decoder is the judge of the encoding.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import can
import numpy as np
import pytest

from armcosim.gateway.backends import open_backend
from armcosim.gateway.backends.canopen_sim import CanopenSimBackend
from armcosim.gateway.can.udp_echo import datagram_of
from armcosim.gateway.drives.cia402 import MAX_TORQUE
from armcosim.models.arm import cached_arm
from armcosim.models.robot import load_robot_spec
from tests.gateway.udp_twin import twin_and_gateway
from tests.reference.cia402_drive import open_bus

SPEC = load_robot_spec("puma560")
CYCLIC = range(0x181, 0x187)  # TPDO 1 of nodes 1..6: position and velocity, every SYNC


def _torques(n: int) -> np.ndarray:
    """(n, 6): a seeded wobble in units of each joint's torque limit."""
    return np.random.default_rng(20261225).uniform(-1.0, 1.0, size=(n, 6))


def _command(be: Any, arm: Any, wobble: np.ndarray) -> np.ndarray:
    """Gravity plus the wobble, N·m, within the gateway's limits (every tenth sample at
    them; with 0x6072 lowered, the drive's own clip bites as well as its pass-through)."""
    tau = arm.gravload(be.state.q) + 0.3 * wobble * be.tau_limit
    return np.asarray(np.clip(tau, -be.tau_limit, be.tau_limit))


def _sim(channel: str, **drive: Any) -> CanopenSimBackend:
    be = open_backend("canopen-sim", spec=SPEC, period=2e-3, q0=np.zeros(6), channel=channel,
                      drive=drive)
    assert isinstance(be, CanopenSimBackend)
    return be


def _run_virtual(c_sync: bool, n: int) -> tuple[list[tuple[int, bytes]], np.ndarray,
                                                 dict[str, int]]:
    channel = f"c-sync-{c_sync}-{os.getpid()}"
    be = _sim(channel, c_sync=c_sync)
    spy = can.Bus(interface="virtual", channel=channel)
    arm = cached_arm(SPEC)
    taus = _torques(n)
    try:
        with be:
            be.enable()
            for sdo in be.ports[:3]:  # 0x6072 at 30 %: the drive's own clip bites
                sdo.write(MAX_TORQUE, 0, 300)
            while spy.recv(0) is not None:
                pass  # set-up frames: not compared
            for k in range(n):
                wobble = taus[k] * (4.0 if k % 10 == 0 else 1.0)
                be.write_torque(_command(be, arm, wobble))
                be.advance()
                assert not be.fault, be.fault
            drive = be.drive
            x = np.concatenate([drive.plant.state.q, drive.plant.state.qd])
            stats = dict(drive.stats)
    finally:
        frames = []
        while (m := spy.recv(0)) is not None:
            if m.arbitration_id in CYCLIC:
                frames.append((m.arbitration_id, bytes(m.data)))
        spy.shutdown()
    return frames, x, stats


def test_c_sync_gives_the_python_paths_frames_and_plant_bits() -> None:
    n = 120
    c_frames, c_x, c_stats = _run_virtual(True, n)
    py_frames, py_x, py_stats = _run_virtual(False, n)
    # the C ran the cyclic SYNCs (it is not a path that silently fell back) ...
    assert c_stats["c_syncs"] >= n and py_stats["c_syncs"] == 0
    # ... with the same frames, in the same order, and the same plant to the bit
    assert len(c_frames) >= 6 * n
    assert c_frames == py_frames
    assert np.array_equal(c_x, py_x)
    # (not "tpdo": the statusword TPDO's 100 ms event timer runs on wall-clock time)
    for key in ("syncs", "callback_errors", "sync_lost"):
        assert c_stats[key] == py_stats[key], key


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_a_value_that_does_not_fit_its_field_takes_the_python_paths_error() -> None:
    # a position beyond the 32-bit field: the C sends nothing and the Python path
    # raises what it always raised (struct.error, counted as a callback error)
    out = {}
    arm = cached_arm(SPEC)
    for c_sync in (True, False):
        be = _sim(f"c-sync-range-{c_sync}-{os.getpid()}", c_sync=c_sync)
        with be:
            be.enable()
            drive = be.drive
            be.write_torque(arm.gravload(be.state.q))
            be.advance()
            with drive._lock:
                before = dict(drive.stats)
                drive.plant.state.q[0] = 2.5e9 / drive.units.pos_scale[0]  # 2.5e9 counts
            be.write_torque(arm.gravload(np.zeros(6)))
            be.advance()  # the feedback does not come: the gateway counts a missed cycle
            deadline = time.monotonic() + 5.0
            while drive.stats["syncs"] == before["syncs"] and time.monotonic() < deadline:
                time.sleep(0.01)
            with drive._lock:  # held by the drive while it handles a SYNC
                after = dict(drive.stats)
            out[c_sync] = (after["callback_errors"] - before["callback_errors"],
                           after["tpdo"] - before["tpdo"], after["c_syncs"] - before["c_syncs"])
    assert out[True][0] == out[False][0] == 1
    assert out[True][1] == out[False][1]  # the same frames went out before the error
    assert out[True][2] == 1 and out[False][2] == 0


def test_a_torque_that_is_not_finite_is_refused_before_anything_moves() -> None:
    be = _sim(f"c-sync-nan-{os.getpid()}")
    with be:
        be.enable()
        drive = be.drive
        be.write_torque(cached_arm(SPEC).gravload(be.state.q))
        be.advance()
        q = drive.plant.state.q.copy()
        fast = drive._fast
        assert fast is not None
        drive._target_torque[2] = np.nan
        rc, _ = fast.sync(drive.sync_count + 1, 1)
        assert rc == 5  # ACS_DRIVE_NOT_FINITE
        assert np.array_equal(drive.plant.state.q, q)  # the plant has not moved


# ---- udp_multicast: the C sends python-can's datagrams itself

def _run_udp(monkeypatch: pytest.MonkeyPatch, c_sync: bool, group: str, port: int,
             n: int) -> tuple[list[tuple[int, bytes]], dict[str, int], bool]:
    spy: Any = open_bus("udp_multicast", group, port)
    frames: list[tuple[int, bytes]] = []
    taking = False

    def take(m: can.Message) -> None:  # a loopback socket's buffer holds ~200 datagrams:
        if taking and m.arbitration_id in CYCLIC:  # read them as they come
            frames.append((m.arbitration_id, bytes(m.data)))

    notifier = can.Notifier(spy, [take], timeout=0.05)
    drive, be = twin_and_gateway(monkeypatch, SPEC, group, port, 0.5, c_sync=c_sync,
                                 sync_watchdog=0)  # lockstep: no wall-clock SYNC
    arm = cached_arm(SPEC)
    taus = _torques(n)
    try:
        with be:
            be.enable()
            for sdo in be.ports[:3]:
                sdo.write(MAX_TORQUE, 0, 300)
            taking = True
            for k in range(n):
                wobble = taus[k] * (4.0 if k % 10 == 0 else 1.0)
                be.write_torque(_command(be, arm, wobble))
                be.advance()
                assert not be.fault, be.fault
            sends = drive._fast is not None and drive._fast.sends
            deadline = time.monotonic() + 5.0
            while len(frames) < 6 * n and time.monotonic() < deadline:
                time.sleep(0.01)
            taking = False
        stats = dict(drive.stats)
    finally:
        notifier.stop(2.0)
        drive.shutdown()
        drive.bus.shutdown()
        spy.shutdown()
    return frames, stats, sends


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="sendmmsg is Linux's")
def test_c_sent_datagrams_are_python_cans_own_and_the_python_paths_frames(
        monkeypatch: pytest.MonkeyPatch) -> None:
    n = 60
    base = 48000 + os.getpid() % 1000
    c_frames, c_stats, c_sends = _run_udp(monkeypatch, True, "239.74.163.25", base, n)
    py_frames, py_stats, _ = _run_udp(monkeypatch, False, "239.74.163.26", base + 1, n)
    assert c_sends  # the C sent them (sendmmsg), not bus.send
    assert c_stats["c_syncs"] >= n and py_stats["c_syncs"] == 0
    assert len(c_frames) == 6 * n, (len(c_frames), c_stats)
    assert c_frames == py_frames  # decoded by python-can's own udp_multicast receiver


def test_the_datagram_template_is_python_cans_encoding() -> None:
    from can.interfaces.udp_multicast.utils import pack_message, unpack_message

    msg = can.Message(arbitration_id=0x183, data=bytes(8), is_extended_id=False)
    found = datagram_of(msg)
    assert found is not None
    gram, at = found
    payload = bytes(range(0xA0, 0xA8))
    gram[at:at + 8] = payload
    msg.data = bytearray(payload)
    assert bytes(gram) == pack_message(msg)
    back = unpack_message(bytes(gram))
    assert back.arbitration_id == 0x183 and bytes(back.data) == payload
    assert datagram_of(can.Message(arbitration_id=1, data=b"", is_extended_id=False)) is None


def test_the_c_sync_is_built_while_the_axes_are_enabled_not_at_the_first_sync(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Building it takes 1-4 ms, longer than a 1 kHz cycle's wait for its feedback: at
    the first SYNC it cost the first cycles their feedback (and three such cycles trip
    the master's feedback watchdog)."""
    from armcosim.gateway.drives.fast_sync import FastSync

    built_at: list[int] = []  # the drive's SYNC count at each build
    holder: dict[str, Any] = {}
    real_build = FastSync.build.__func__  # type: ignore[attr-defined]

    def build(cls: type[FastSync], *args: Any, **kwargs: Any) -> FastSync | None:
        drive = holder.get("drive")
        built_at.append(-1 if drive is None else int(drive.stats["syncs"]))
        return real_build(cls, *args, **kwargs)  # type: ignore[no-any-return]

    monkeypatch.setattr(FastSync, "build", classmethod(build))  # the class sim_drive uses
    be = _sim(f"c-sync-early-{os.getpid()}")
    try:
        with be:
            holder["drive"] = be.drive
            be.enable()
            assert built_at and built_at[-1] == 0  # built, and before any SYNC
            n_built = len(built_at)
            for _ in range(5):
                be.write_torque(np.zeros(6))
                be.advance()
                assert not be.fault, be.fault
            assert len(built_at) == n_built  # not rebuilt at the SYNCs
            assert be.drive.stats["c_syncs"] == 5
    finally:
        holder.clear()
