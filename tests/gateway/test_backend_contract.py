"""One contract, every registered backend: shapes, time, limits, shutdown.

Each backend in ``BACKENDS`` gets a factory below; a backend registered without
one fails ``test_every_backend_has_a_factory``, so none can silently drop out.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from armcosim.gateway.backends import BACKENDS, ArmBackend, backend_class, open_backend
from armcosim.gateway.drives.sim_drive import SimulatedDrive
from armcosim.gateway.errors import BackendIOError, BackendNotAvailableError, SafetyLimitError
from armcosim.models.robot import RobotSpec, load_robot_spec

PERIOD = 2e-3


def _sim(spec: RobotSpec) -> ArmBackend:
    return open_backend("sim", spec=spec, period=PERIOD, h_internal=1e-3)


_CHANNELS = itertools.count()


def _canopen_sim(spec: RobotSpec) -> ArmBackend:
    # six simulated CiA 402 drives on python-can's virtual bus, in lockstep with SYNC
    return open_backend("canopen-sim", spec=spec, period=PERIOD,
                        channel=f"contract-{next(_CHANNELS)}")


#: what a factory started beside its backend, stopped after the backend
_PEERS: list[Callable[[], None]] = []


def _canopen(spec: RobotSpec) -> ArmBackend:
    # the hardware backend, against drives that are not part of it: a drive simulator
    # started separately on the same virtual bus, as a bench would have real drives
    channel = f"contract-hw-{next(_CHANNELS)}"
    drive = SimulatedDrive(spec, interface="virtual", channel=channel, period=PERIOD)
    _PEERS.append(drive.shutdown)
    return open_backend("canopen", spec=spec, period=PERIOD, interface="virtual",
                        channel=channel, pace=False)


def _fmu(spec: RobotSpec) -> ArmBackend:
    # the robot's FMI 3 FMU (built once, cached by content hash) through FMPy
    return open_backend("fmu", spec=spec, period=PERIOD, h_internal=1e-3)


FACTORIES: dict[str, Callable[[RobotSpec], ArmBackend]] = {
    "sim": _sim, "fmu": _fmu, "canopen": _canopen, "canopen-sim": _canopen_sim}


def test_every_backend_has_a_factory() -> None:
    assert set(FACTORIES) == set(BACKENDS)


@pytest.fixture(params=sorted(BACKENDS))
def backend(request: pytest.FixtureRequest) -> Iterator[ArmBackend]:
    spec = load_robot_spec("puma560")
    try:
        be = FACTORIES[request.param](spec)
        try:
            yield be
        finally:
            be.shutdown()
    finally:
        while _PEERS:
            _PEERS.pop()()


def test_state_shapes_and_time(backend: ArmBackend) -> None:
    backend.enable()
    s = backend.read_state(timeout=1.0)
    assert s.q.shape == s.qd.shape == s.qdd.shape == (6,)
    assert s.t == pytest.approx(backend.t0)
    for k in range(1, 6):
        backend.write_torque(np.zeros(6))
        backend.advance()
        s = backend.read_state(timeout=1.0)
        assert backend.t == backend.t0 + k * PERIOD  # exact: t0 + k·h, never accumulated
        assert s.t == pytest.approx(backend.t, abs=1e-12)
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.qd))


def test_falls_under_gravity_with_zero_torque(backend: ArmBackend) -> None:
    backend.enable()
    q0 = backend.read_state(timeout=1.0).q.copy()
    for _ in range(250):
        backend.write_torque(np.zeros(6))
        backend.advance()
    moved = np.abs(backend.read_state(timeout=1.0).q - q0)
    assert moved.max() > 1e-4  # within 0.5 s the unpowered arm moves under gravity


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.array([0, 1e6, 0, 0, 0, 0.0]),
                                 np.zeros(5)])
def test_torque_over_limit_raises_before_writing(backend: ArmBackend, bad: np.ndarray) -> None:
    backend.enable()
    backend.write_torque(np.zeros(6))
    with pytest.raises(SafetyLimitError, match="tau"):
        backend.write_torque(bad)
    # Nothing was written: the arm still receives the last good command.
    q_before = backend.read_state(timeout=1.0).q.copy()
    backend.advance()
    assert np.all(np.isfinite(backend.read_state(timeout=1.0).q - q_before))


def test_shutdown_is_idempotent_and_final(backend: ArmBackend) -> None:
    backend.shutdown()
    backend.shutdown()
    assert backend.is_shutdown
    with pytest.raises(BackendIOError, match="shut down"):
        backend.advance()
    with pytest.raises(BackendIOError):
        backend.write_torque(np.zeros(6))


def test_context_manager_shuts_down() -> None:
    spec = load_robot_spec("puma560")
    for name, make in FACTORIES.items():
        with make(spec) as be:
            be.enable()
        assert be.is_shutdown, name


def test_unknown_backend() -> None:
    with pytest.raises(BackendNotAvailableError, match="available"):
        backend_class("nope")


def test_cycle_timing_is_numbers_the_run_can_record(backend: ArmBackend) -> None:
    backend.enable()
    for _ in range(20):
        backend.write_torque(np.zeros(6))
        backend.advance()
    timing = backend.cycle_timing()
    assert all(isinstance(v, float) and np.isfinite(v) for v in timing.values()), timing
    if timing:  # a backend with a clock of its own says what the other side saw
        assert timing["syncs"] == 20.0 and timing["missed_cycles"] >= 0.0
        assert timing["interval_min_ms"] > 0.0
