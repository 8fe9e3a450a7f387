"""The simulated drive's own SYNC watchdog: a silent master makes every enabled axis
fault (EMCY 0x8700) and brake, as a real drive does; a SYNC stream keeps it quiet."""

from __future__ import annotations

import time

import pytest

from armcosim.gateway.drives.cia402 import State
from armcosim.gateway.drives.sim_drive import EMCY_SYNC_LOST, SYNC_WATCHDOG_FLOOR
from armcosim.gateway.errors import ConfigError
from tests.gateway.test_can_backend import _backend, _hook, _loop

K_PAUSE = 40


def test_a_silent_master_faults_every_enabled_axis() -> None:
    be = _backend(drive={"sync_watchdog": 5})
    drive = be.drive
    assert drive.sync_timeout == pytest.approx(max(5 * 5e-3, SYNC_WATCHDOG_FLOOR))
    loop = _loop(be)
    seen: list[list[State]] = []

    def pause() -> None:  # the master stops sending SYNC for 3 timeouts
        time.sleep(3 * drive.sync_timeout)
        seen.append([drive.state_of(n) for n in drive.node_ids])

    _hook(be, {K_PAUSE: pause})
    r = loop.run()
    assert drive.stats["sync_timeouts"] == 1
    # during the pause, before any SYNC came back, every axis had faulted on its own
    assert all(s in (State.FAULT_REACTION_ACTIVE, State.FAULT) for s in seen[0]), seen
    assert all(drive.error_code[j] == EMCY_SYNC_LOST for j in range(6))
    assert r.status == "stopped" and f"EMCY 0x{EMCY_SYNC_LOST:04X}" in r.reason, r.reason


def test_a_steady_sync_stream_never_trips_it() -> None:
    be = _backend(drive={"sync_watchdog": 5})
    drive = be.drive
    r = _loop(be).run()
    assert r.status == "completed", r.reason
    assert drive.stats["sync_timeouts"] == 0 and drive.stats["syncs"] > 150


def test_it_is_off_for_an_unpaced_master_by_default_and_checked() -> None:
    be = _backend()
    try:
        assert be.drive.sync_watchdog == 0 and be.drive.sync_timeout == float("inf")
    finally:
        be.shutdown()
    with pytest.raises(ConfigError, match=r"drive\.sync_watchdog = -1"):
        _backend(drive={"sync_watchdog": -1})
