"""One contract, every registered backend: shapes, time, limits, shutdown.

Each backend in ``BACKENDS`` gets a factory below; a backend registered without
one fails ``test_every_backend_has_a_factory``, so none can silently drop out.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from pathlib import Path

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
                        channel=f"contract-{next(_CHANNELS)}", faults={"drop": 0.0})


#: what a factory started beside its backend, stopped after the backend
_PEERS: list[Callable[[], None]] = []
#: the drives a hardware backend talks to, by backend (the receiving side)
_DRIVES: dict[int, SimulatedDrive] = {}


def _canopen(spec: RobotSpec) -> ArmBackend:
    # the hardware backend, against drives that are not part of it: a drive simulator
    # started separately on the same virtual bus, as a bench would have real drives
    channel = f"contract-hw-{next(_CHANNELS)}"
    drive = SimulatedDrive(spec, interface="virtual", channel=channel, period=PERIOD)
    _PEERS.append(drive.shutdown)
    be = open_backend("canopen", spec=spec, period=PERIOD, interface="virtual",
                      channel=channel, pace=False, faults={"drop": 0.0})
    _DRIVES[id(be)] = drive
    return be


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
    s = backend.read_state()
    assert s.q.shape == s.qd.shape == s.qdd.shape == (6,)
    assert s.t == pytest.approx(backend.t0)
    for k in range(1, 6):
        backend.write_torque(np.zeros(6))
        backend.advance()
        s = backend.read_state()
        assert backend.t == backend.t0 + k * PERIOD  # exact: t0 + k·h, never accumulated
        assert s.t == pytest.approx(backend.t, abs=1e-12)
        assert np.all(np.isfinite(s.q)) and np.all(np.isfinite(s.qd))


def test_falls_under_gravity_with_zero_torque(backend: ArmBackend) -> None:
    backend.enable()
    q0 = backend.read_state().q.copy()
    for _ in range(250):
        backend.write_torque(np.zeros(6))
        backend.advance()
    moved = np.abs(backend.read_state().q - q0)
    assert moved.max() > 1e-4  # within 0.5 s the unpowered arm moves under gravity


def _received(be: ArmBackend) -> np.ndarray:
    """The torque the arm last received, N·m, read on the receiving side: the drives'
    target torque (0x6071, decoded by the drive) for the CAN backends, the FMU's own
    inputs for ``fmu``, the plant's input for ``sim``."""
    if be.name == "canopen-sim":
        drive: SimulatedDrive = be.drive  # type: ignore[attr-defined]
        return np.array(drive._target_torque, dtype=np.float64)
    if be.name == "canopen":
        return np.array(_DRIVES[id(be)]._target_torque, dtype=np.float64)
    return be.commanded


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.array([0, 1e6, 0, 0, 0, 0.0]),
                                 np.zeros(5)])
def test_torque_over_limit_raises_before_writing(backend: ArmBackend, bad: np.ndarray) -> None:
    backend.enable()
    good = 0.2 * backend.tau_limit * np.array([1.0, -0.5, 0.25, -1.0, 0.5, -0.25])
    backend.write_torque(good)
    backend.advance()
    before = _received(backend)
    # what the arm got is the command, to the bus's resolution (per mille of rated torque)
    np.testing.assert_allclose(before, good, rtol=2e-3, atol=1e-9)
    with pytest.raises(SafetyLimitError, match="tau"):
        backend.write_torque(bad)
    backend.advance()
    # Nothing was written: the arm still receives the last good command, not a part of
    # the refused one, nor zeros.
    np.testing.assert_array_equal(_received(backend), before)


def _silence_feedback(be: ArmBackend) -> bool:
    """Drop every TPDO of every drive on the way in (CAN backends); False if the
    backend has no feedback to lose (lockstep simulation)."""
    fault_bus = getattr(be, "fault_bus", None)
    if fault_bus is None:
        return False
    ids = [base + n for base in (0x180, 0x280, 0x380, 0x480) for n in be.node_ids]  # type: ignore[attr-defined]
    fault_bus.silence(*ids, direction="rx")
    return True


def test_only_advance_waits_and_its_wait_is_bounded(backend: ArmBackend) -> None:
    backend.enable()
    for _ in range(3):
        backend.write_torque(np.zeros(6))
        backend.advance()
    assert backend.read_state().age == 0
    silenced = _silence_feedback(backend)
    wait = float(getattr(getattr(backend, "watchdog", None), "feedback_timeout", 0.0))
    cycles = int(getattr(getattr(backend, "watchdog", None), "watchdog_cycles", 3))
    for k in range(1, cycles + 2):
        backend.write_torque(np.zeros(6))
        t0 = time.perf_counter()
        backend.advance()  # waits at most feedback_timeout for what does not come
        took = time.perf_counter() - t0
        assert took < wait + 1.0, (k, took, wait)
        t0 = time.perf_counter()
        state = backend.read_state()  # never waits, fed or not
        assert time.perf_counter() - t0 < 0.5
        if not silenced:
            assert state.age == 0 and backend.fault == ""
        elif k < cycles:
            assert state.age == k and backend.fault == ""  # predicted, not refused
    if silenced:  # watchdog_cycles without feedback: a fault that names the node
        assert "no feedback" in backend.fault and "node " in backend.fault, backend.fault


def test_backends_import_nothing_from_the_layers_above() -> None:
    root = Path(__file__).resolve().parents[2] / "gateway" / "backends"
    for path in sorted(root.glob("*.py")):
        text = path.read_text(encoding="utf-8")
        for above in ("supervisor", "loop", "experiment", "record", "report", "monitor"):
            assert f"from ..{above} import" not in text, (path.name, above)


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
