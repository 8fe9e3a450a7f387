"""The drive twin and the canopen backend on one loopback ``udp_multicast`` group.

The bench's process layout in one process (5 ms, lockstep), for the tests of the
``udp_multicast`` paths; every bus is pinned to 127.0.0.1 (no frame leaves the machine).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from armcosim.gateway.backends import open_backend
from armcosim.gateway.backends.canopen import CanopenBackend
from armcosim.gateway.drives.sim_drive import SimulatedDrive
from armcosim.models.robot import RobotSpec
from tests.reference.cia402_drive import open_bus


def twin_and_gateway(monkeypatch: pytest.MonkeyPatch, spec: RobotSpec, group: str, port: int,
                     feedback_timeout: float, **drive: Any
                     ) -> tuple[SimulatedDrive, CanopenBackend]:
    """The twin (``drive``: more SimulatedDrive options) and the backend, not enabled;
    the caller shuts both down (the twin's bus too)."""
    monkeypatch.setattr(CanopenBackend, "_open_bus",
                        lambda self, *a, **k: open_bus("udp_multicast", group, port))
    twin = SimulatedDrive(spec, bus=open_bus("udp_multicast", group, port), period=5e-3,
                          q0=np.zeros(6), **drive)
    try:
        be = open_backend("canopen", spec=spec, period=5e-3, q0=np.zeros(6),
                          interface="udp_multicast", channel=group, pace=False,
                          feedback_timeout=feedback_timeout)
    except BaseException:
        twin.shutdown()
        twin.bus.shutdown()
        raise
    assert isinstance(be, CanopenBackend)
    return twin, be
