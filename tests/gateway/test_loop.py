"""The supervised control loop on the in-process simulation."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from armcosim.gateway.backends.sim import SimBackend
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.errors import ConfigError
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.record import RunDirectoryError, read_run
from armcosim.gateway.supervisor import Limits, Supervisor
from armcosim.gateway.trajectory import MultiSegmentPath
from armcosim.models.robot import load_robot_spec

POINTS = np.array([[0, 0, 0, 0, 0, 0], [0.3, -0.3, 0.2, 0.4, -0.3, 0.5],
                   [0, 0, 0, 0, 0, 0]], float)


def _loop(law: str, gains: Gains, **limit_overrides: object) -> ControlLoop:
    spec = load_robot_spec("puma560")
    path = MultiSegmentPath(POINTS, durations=[0.6, 0.6], degree=5).sample(100.0)
    be = SimBackend(spec, period=1e-3, q0=POINTS[0])
    limits = Limits.from_robot(spec, **limit_overrides)
    servo = Servo(be.arm, ServoConfig(law=law, gains=gains, dt=1e-3, tau_max=limits.tau_max))
    return ControlLoop(be, servo, path, Supervisor(limits), settle=0.2)


CT = Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6)


def test_computed_torque_tracks_closely() -> None:
    loop = _loop("computed_torque", CT)
    r = loop.run()
    assert r.status == "completed", r.reason
    assert max(r.rms_error) < 1e-4
    assert r.steps == loop.n_steps and r.missed_cycles == 0
    assert not loop.supervisor.events


WRIST_WEAK = (100.0, 100.0, 100.0, 0.3, 0.3, 0.3)


def test_torque_limit_clip_is_logged() -> None:
    loop = _loop("computed_torque", CT, tau_max=WRIST_WEAK)
    r = loop.run()
    kinds = {e.kind for e in loop.supervisor.events}
    assert "torque_clipped" in kinds
    assert r.status == "completed"
    arrays = loop.recorder.arrays()
    assert np.all(np.abs(arrays["tau"]) <= np.array(WRIST_WEAK))
    assert np.abs(arrays["tau_raw"][:, 3:]).max() > 0.3  # the recording shows what was asked


def test_torque_limit_stop_reaction() -> None:
    loop = _loop("computed_torque", CT, tau_max=WRIST_WEAK, torque_reaction="stop")
    r = loop.run()
    assert r.status == "stopped" and "torque limit" in r.reason
    qd = loop.recorder.arrays()["qd"]
    assert np.abs(qd[-1]).max() < 0.05  # braked to (nearly) rest before the run ended


def test_divergence_watchdog_stops() -> None:
    weak = Gains(kp=(0.0,) * 6, ki=(0.0,) * 6, kd=(0.0,) * 6)
    loop = _loop("pid", weak, tracking_error_max=0.05)
    r = loop.run()
    assert r.status == "stopped" and "tracking error" in r.reason
    assert any(e.kind == "tracking_error" for e in loop.supervisor.events)


def test_failure_inside_loop_is_recorded_not_raised() -> None:
    loop = _loop("computed_torque", CT)
    calls = {"n": 0}
    original = loop.backend.advance

    def flaky() -> None:
        calls["n"] += 1
        if calls["n"] == 100:
            raise RuntimeError("bus fell off")
        original()

    loop.backend.advance = flaky  # type: ignore[method-assign]
    r = loop.run()
    assert r.status == "failed" and "bus fell off" in r.reason
    assert loop.recorder.n == 100  # everything up to the failure is kept
    assert loop.backend.is_shutdown


def test_recording_round_trip(tmp_path: Path) -> None:
    loop = _loop("computed_torque", CT, tau_max=WRIST_WEAK)
    loop.run()
    for fmt in ("parquet", "csv"):
        d = tmp_path / fmt
        loop.recorder.write(d, fmt=fmt, events=loop.supervisor.events, meta={"x": float("inf")})
        cols, events, meta = read_run(d)
        np.testing.assert_array_equal(cols["q_2"], loop.recorder.arrays()["q"][:, 1])
        assert len(events) == len(loop.supervisor.events)
        assert meta == {"x": None}  # the one NaN/inf policy: null
        json.dumps(events)


@pytest.mark.parametrize(
    ("damage", "fragment"),
    [(lambda d: (d / "run.json").write_text("{not json"), r"run\.json: not valid JSON"),
     (lambda d: (d / "events.json").unlink(), r"events\.json: missing"),
     (lambda d: (d / "events.json").write_text('{"a": 1}'), r"expected a list"),
     (lambda d: (d / "run.parquet").write_bytes(b"PAR1 truncated"), "recording cannot be read"),
     (lambda d: (d / "run.parquet").unlink(), "no run.parquet or run.csv")],
)
def test_read_run_damaged_directory_names_the_file(
        tmp_path: Path, damage: Callable[[Path], object], fragment: str) -> None:
    loop = _loop("computed_torque", CT)
    loop.run()
    loop.recorder.write(tmp_path, fmt="parquet", events=loop.supervisor.events, meta={})
    damage(tmp_path)
    with pytest.raises(RunDirectoryError, match=fragment):
        read_run(tmp_path)


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [({"torque_reaction": "panic"}, "torque_reaction"),
     ({"tau_max": (1.0,) * 5 + (-1.0,)}, r"tau_max\[6\]"),  # joints count from 1
     ({"q_lo": (1.0,) * 6, "q_hi": (0.0,) * 6}, r"limits.q\[1\]"),
     ({"tracking_error_max": 0.0}, "tracking_error_max")],
)
def test_bad_limits(overrides: dict[str, object], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        Limits.from_robot(load_robot_spec("puma560"), **overrides)


def test_non_finite_state_fails_the_run_cleanly() -> None:
    loop = _loop("computed_torque", CT)
    original = loop.backend.advance

    def poison() -> None:
        original()
        if loop.backend.k == 50:
            loop.backend.state.q[2] = float("nan")

    loop.backend.advance = poison  # type: ignore[method-assign]
    r = loop.run()
    assert r.status == "failed" and "non-finite state" in r.reason
    assert loop.backend.is_shutdown
    assert any(e.kind == "position_limit" for e in loop.supervisor.events)
