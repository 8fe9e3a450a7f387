"""The live monitor without a browser: loop hook, tap, protocol, runs, server and CLI.

Runs use the ``sim`` backend and short paths. The browser end-to-end tests are in
``test_monitor_browser.py`` and reuse the helpers here (names without ``test_``).
"""

from __future__ import annotations

import http.client
import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import ClientConnection, connect

from armcosim.gateway.backends.sim import SimBackend
from armcosim.gateway.cli import main
from armcosim.gateway.config import RunConfig
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.errors import ConfigError, GatewayError
from armcosim.gateway.experiment import make_path
from armcosim.gateway.loop import ControlLoop, LoopCommand
from armcosim.gateway.monitor import LoopTap, MonitorError, RunManager, publish_every
from armcosim.gateway.monitor.bridge import Collector, severity
from armcosim.gateway.monitor.hub import Cursor, Hub
from armcosim.gateway.monitor.kinematics import arm_frames, pose_message
from armcosim.gateway.monitor.protocol import MAX_MESSAGE, ProtocolError, parse_request
from armcosim.gateway.monitor.server import MonitorServer, is_loopback
from armcosim.gateway.record import CHANNELS, Recorder, read_run
from armcosim.gateway.report import arm_points
from armcosim.gateway.supervisor import Supervisor
from armcosim.models.robot import load_robot_spec
from tests.gateway import frame_reader
from tests.gateway.cliutil import toml_text

REPO = Path(__file__).resolve().parents[2]
POINTS = [[0.0] * 6, [0.4, -0.3, 0.3, 0.5, -0.4, 0.6], [0.0] * 6]
PID = Gains(kp=(3000.0,) * 6, ki=(3000.0,) * 6, kd=(100.0,) * 6)
TIMEOUT = 30.0  # s, any wait in these tests


# ----------------------------------------------------------------------------- helpers
def sim_config(durations: Sequence[float] = (0.8, 0.8), *, law: str = "pid_gravity",
               settle: float = 0.3, name: str = "mon") -> dict[str, Any]:
    """A RUN.toml (as a dict) on the sim backend: puma560, 1 kHz, three points."""
    return {
        "name": name, "robot": "puma560", "backend": "sim", "settle": settle,
        "rates": {"servo_hz": 1000.0, "path_hz": 100.0},
        "trajectory": {"kind": "multipoint", "points": POINTS[: len(durations) + 1],
                       "durations": list(durations), "degree": 5},
        "controller": {"law": law, "kp": 3000.0, "ki": 3000.0, "kd": 100.0},
        "limits": {"torque_reaction": "clip", "tracking_error_max": 0.2},
        "output": {"format": "parquet"},
    }


def wait_for(cond: Any, timeout: float = TIMEOUT, what: str = "condition") -> None:
    """Poll ``cond()`` every 20 ms until it is true; fail after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


@contextmanager
def serving(tmp: Path, data: dict[str, Any] | None = None, *, pace: bool = True,
            **kw: Any) -> Iterator[MonitorServer]:
    """A monitor server on 127.0.0.1 (any port) for one test; closed (runs stopped) after."""
    manager = RunManager(data or sim_config(), out_dir=tmp / "runs", pace=pace, **kw)
    server = MonitorServer(manager).start()
    try:
        yield server
    finally:
        manager.shutdown(TIMEOUT)
        server.close()


def ws_connect(server: MonitorServer, *, token: str | None = None,
               origin: str | None = None) -> ClientConnection:
    """A WebSocket client (sync API); ``token`` goes into the URL like the page's."""
    url = f"ws://127.0.0.1:{server.port}/ws" + (f"?token={token}" if token else "")
    headers = {"Origin": origin} if origin else None
    return connect(url, open_timeout=5, close_timeout=2, additional_headers=headers,
                   max_size=None)


def recv_until(ws: ClientConnection, kind: str, timeout: float = TIMEOUT) -> dict[str, Any]:
    """The next message of ``type == kind`` (others are skipped)."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            pytest.fail(f"no {kind!r} message within {timeout} s")
        raw = ws.recv(timeout=left)
        msg: dict[str, Any] = json.loads(raw) if isinstance(raw, str) \
            else frame_reader.decode(raw) | {"type": "data"}
        if msg.get("type") == kind:
            return msg


def run_loop(cfg: RunConfig, observer: Any = None, *, be: SimBackend | None = None
             ) -> ControlLoop:
    """Run ``cfg`` on a fresh sim backend (as fast as possible) like the monitor does.

    The result is kept as ``loop.result``.
    """
    backend = be or SimBackend(cfg.robot, period=cfg.servo_period, q0=np.array(cfg.points[0]))
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max, i_max=cfg.i_max))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits),
                       duration=cfg.duration, settle=cfg.settle, observer=observer)
    loop.result = loop.run()  # type: ignore[attr-defined]
    return loop


class Scripted:
    """An observer that records what it is shown and sends commands at given steps."""

    def __init__(self, every: int, commands: dict[int, LoopCommand] | None = None,
                 fail_at: int | None = None) -> None:
        self.every = every
        self.status_every = 1
        self.commands = commands or {}
        self.fail_at = fail_at
        self.seen: list[tuple[int, float, np.ndarray, np.ndarray]] = []
        self._k = -1
        self.rec: Recorder | None = None

    def attach(self, recording: Recorder) -> None:
        self.rec = recording

    def publish(self, k: int, stopping: bool, backend_status: Mapping[str, Any] | None) -> None:
        if k == self.fail_at:
            raise RuntimeError("observer bug")
        self._k = k
        rec = self.rec
        assert rec is not None, "publish before attach"
        self.seen.append((k, float(rec.t[k]), rec.data["q"][k].copy(), rec.data["tau"][k].copy()))

    def poll(self) -> Sequence[LoopCommand]:
        cmd = self.commands.get(self._k)
        return [cmd] if cmd is not None else []


def _cfg(**kw: Any) -> RunConfig:
    return RunManager(sim_config(**kw)).base


# ----------------------------------------------------------------------------- loop hook
def test_observer_sees_every_nth_step_exactly_as_recorded() -> None:
    cfg = _cfg()
    obs = Scripted(every=7)
    loop = run_loop(cfg, obs)
    rec = loop.recorder.arrays()
    assert [s[0] for s in obs.seen] == list(range(0, loop.n_steps, 7))
    for k, t, q, tau in obs.seen:
        assert t == rec["t"][k]
        assert np.array_equal(q, rec["q"][k]) and np.array_equal(tau, rec["tau"][k])


def test_a_silent_observer_changes_nothing() -> None:
    cfg = _cfg()
    plain = run_loop(cfg).recorder.arrays()
    watched = run_loop(cfg, LoopTap(every=1, capacity=64)).recorder.arrays()
    assert plain.keys() == watched.keys()
    for name in plain:
        assert np.array_equal(plain[name], watched[name]), name


def test_gain_command_applies_from_the_next_step_and_is_an_event() -> None:
    cfg = _cfg()
    soft = Gains(kp=(3000.0, 300.0, 3000.0, 3000.0, 3000.0, 3000.0), ki=PID.ki, kd=PID.kd)
    obs = Scripted(every=10, commands={400: LoopCommand("gains", soft, "test")})
    loop = run_loop(cfg, obs)
    base = run_loop(cfg).recorder.arrays()
    rec = loop.recorder.arrays()
    ev = [e for e in loop.supervisor.events if e.kind == "gains_changed"]
    assert len(ev) == 1 and ev[0].k == 401 and ev[0].t == rec["t"][401]
    assert "300.0" in ev[0].message and "(test)" in ev[0].message
    assert np.array_equal(rec["tau"][:401], base["tau"][:401])  # nothing changes before
    assert not np.array_equal(rec["tau"][401], base["tau"][401])  # ... and at once after
    assert loop.servo.config.gains == soft
    # a softer joint 2 tracks worse from then on
    assert np.abs(rec["e"][401:, 1]).max() > 3 * np.abs(base["e"][401:, 1]).max()


def test_stop_command_is_a_controlled_stop() -> None:
    cfg = _cfg()
    obs = Scripted(every=10, commands={500: LoopCommand("stop", reason="operator")})
    loop = run_loop(cfg, obs)
    r = loop.result  # type: ignore[attr-defined]
    assert r.status == "stopped" and r.reason == "operator"
    rec = loop.recorder.arrays()
    stops = [e for e in loop.supervisor.events if e.kind == "stop"]
    assert len(stops) == 1 and stops[0].k == 501 and "operator" in stops[0].message
    assert loop.supervisor.stop_reason == "operator"
    assert r.steps < loop.n_steps
    assert np.abs(rec["qd_ref"][-50:]).max() == 0.0  # the ramp ends at rest, then holds
    assert np.abs(rec["qd"][-1]).max() < 0.05


class _FaultySim(SimBackend):
    """A sim backend with a fault reset and a drive status (like the CAN backend's)."""

    resets = 0
    fail_reset = False

    def fault_reset(self) -> None:
        type(self).resets += 1
        if self.fail_reset:
            raise GatewayError("drive 3 stays in FAULT")

    def backend_status(self) -> dict[str, Any]:
        return {"bus_load": 0.37, "sync_counter": self.k % 256,
                "drives": [{"node": j + 1, "state": "OPERATION ENABLED", "mode": "cst",
                            "last_emcy": "0x7305 encoder" if j == 2 else ""}
                           for j in range(6)]}


def test_reset_faults_reaches_the_backend_or_says_there_is_none() -> None:
    cfg = _cfg()
    cmds = {100: LoopCommand("reset_faults", reason="op")}
    loop = run_loop(cfg, Scripted(every=10, commands=dict(cmds)))
    ev = [e for e in loop.supervisor.events if e.kind == "fault_reset"]
    assert len(ev) == 1 and "no faults" in ev[0].message
    _FaultySim.resets = 0
    be = _FaultySim(cfg.robot, period=cfg.servo_period, q0=np.array(cfg.points[0]))
    loop = run_loop(cfg, Scripted(every=10, commands=dict(cmds)), be=be)
    assert _FaultySim.resets == 1
    assert [e.message for e in loop.supervisor.events if e.kind == "fault_reset"] == \
        ["faults reset (op)"]
    be = _FaultySim(cfg.robot, period=cfg.servo_period, q0=np.array(cfg.points[0]))
    be.fail_reset = True
    loop = run_loop(cfg, Scripted(every=10, commands=dict(cmds)), be=be)
    assert [e.kind for e in loop.supervisor.events] == ["fault_reset_failed"]


def test_backend_status_is_published_every_status_every_samples() -> None:
    cfg = _cfg()
    be = _FaultySim(cfg.robot, period=cfg.servo_period, q0=np.array(cfg.points[0]))
    tap = LoopTap(every=10, status_every=5)
    loop = run_loop(cfg, tap, be=be)
    status = tap.backend_status
    last = (loop.n_steps - 1) // 50 * 50  # the last step with a status call
    assert status is not None and status["sync_counter"] == last % 256
    assert len(status["drives"]) == 6


def test_a_failing_observer_is_detached_and_the_run_goes_on() -> None:
    cfg = _cfg()
    obs = Scripted(every=10, fail_at=200)
    loop = run_loop(cfg, obs)
    assert [e.kind for e in loop.supervisor.events] == ["observer_failed"]
    ev = loop.supervisor.events[0]
    assert ev.k == 200 and "observer bug" in ev.message
    assert obs.seen[-1][0] == 190
    assert loop.recorder.n == loop.n_steps


# ----------------------------------------------------------------------------- tap
def _recording(n: int) -> Recorder:
    """A recording whose step ``k`` holds ``k`` in every channel, and ``t = k``."""
    rec = Recorder(n)
    rec.t[:] = np.arange(n)
    for v in rec.data.values():
        v[:] = np.arange(n)[:, None]
    rec.saturated[:] = np.arange(n) % 64
    return rec


def test_tap_keeps_the_newest_samples_and_counts_the_gap() -> None:
    tap = LoopTap(every=1, capacity=8)
    assert tap.read_since(0).n == 0 and tap.latest().n == 0
    tap.attach(_recording(100))
    assert tap.read_since(0).n == 0
    for k in range(20):
        tap.publish(3 * k, k >= 18, None)
    block = tap.read_since(0)
    assert block.seq.tolist() == list(range(13, 20)) and block.gap == 13
    assert block.k.tolist() == [3 * k for k in range(13, 20)]
    assert block.t.tolist() == [3.0 * k for k in range(13, 20)]
    assert block.stopping.tolist() == [False] * 5 + [True] * 2
    assert block.saturated.tolist() == [3 * k % 64 for k in range(13, 20)]
    assert np.array_equal(block.data["q"][:, 0], block.t)
    assert np.array_equal(block.data["tau_raw"], np.repeat(block.t[:, None], 6, axis=1))
    assert tap.read_since(17).seq.tolist() == [17, 18, 19]
    assert tap.read_since(5, limit=2).seq.tolist() == [18, 19]
    assert tap.latest().seq.tolist() == [19]
    assert tap.read_since(20).n == 0
    with pytest.raises(GatewayError):
        LoopTap(every=0)
    with pytest.raises(GatewayError, match="new tap per run"):
        tap.attach(_recording(10))


def test_tap_records_are_the_recorders_rows_in_the_documented_layout() -> None:
    """read_records gathers the published steps' rows from the recorder's block (strided
    channel views); the frame, read by the independent reader, holds exactly those rows."""
    from armcosim.gateway.monitor import frames

    rng = np.random.default_rng(11)
    rec = Recorder(5000)
    rec.block[:] = rng.normal(size=rec.block.shape)
    rec.t[:] = np.arange(rec.capacity) * 1e-3
    rec.saturated[:] = rng.integers(0, 64, size=rec.capacity)
    rec.n = rec.capacity
    tap = LoopTap(every=7, capacity=16)
    tap.attach(rec)
    steps = [7 * i for i in range(40)]
    for i, step in enumerate(steps):
        tap.publish(step, i >= 38, None)
    records, gap = tap.read_records(20, limit=10)
    assert gap == 10  # 20..29 were passed over for the newest 10
    got = frame_reader.decode(frames.encode(1, records, 6))["samples"]
    k = np.array(steps[30:])
    assert got["seq"].tolist() == list(range(30, 40)) and got["k"].tolist() == k.tolist()
    assert np.array_equal(got["t"], rec.t[k])
    for name in ("q", "q_ref", "e", "tau"):
        assert np.array_equal(got[name], rec.block[k, CHANNELS.index(name), :]), name
    assert np.array_equal(got["sat"], rec.saturated[k])
    assert got["stop"].tolist() == [0.0] * 8 + [1.0] * 2
    assert np.isnan(got["tool"]).all() and np.isnan(got["tool_ref"]).all()


def test_tap_reader_never_sees_a_torn_sample() -> None:
    """A writer thread publishes as fast as it can; every row read is consistent."""
    tap = LoopTap(every=1, capacity=16)
    n = 100_000  # steps the writer records (then it stops: rows are written once)
    rec = Recorder(n)
    tap.attach(rec)
    done = threading.Event()

    def writer() -> None:  # as the loop does: record step k, then publish it
        k = 0
        while not done.is_set() and k < n:
            rec.t[k] = k
            for v in rec.rows:
                v[k] = k
            tap.publish(k, False, None)
            k += 1

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    seq, rows, t_end = 0, 0, time.monotonic() + 1.0
    try:
        while time.monotonic() < t_end:
            block = tap.read_since(seq)
            for c, v in block.data.items():
                assert np.array_equal(v, np.repeat(block.t[:, None], 6, axis=1)), c
            assert np.array_equal(block.k, block.t.astype(np.int64))
            assert np.array_equal(block.k, block.seq)
            rows += block.n
            if block.n:
                seq = int(block.seq[-1]) + 1
    finally:
        done.set()
        th.join(5)
    assert rows > 100


def test_tap_commands_are_fifo_and_poll_is_cheap_when_empty() -> None:
    tap = LoopTap(every=1)
    assert tap.poll() == ()
    a, b = LoopCommand("stop"), LoopCommand("reset_faults")
    tap.command(a)
    tap.command(b)
    assert tap.pending_commands == 2
    assert list(tap.poll()) == [a, b] and tap.poll() == ()
    assert publish_every(1000.0, 100.0) == 10 and publish_every(50.0, 100.0) == 1
    with pytest.raises(GatewayError):
        publish_every(0.0, 100.0)


# ----------------------------------------------------------------------------- kinematics
def test_frames_agree_with_the_report_stick_figure() -> None:
    spec = load_robot_spec("puma560")
    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, (4, 6))
    points, tool = arm_points(spec, q)
    frames = arm_frames(spec, q)
    assert frames.shape == (4, 8, 4, 4)
    assert np.allclose(frames[:, 1:7, :3, 3], points[:, 2:13:2], atol=1e-12)
    assert np.allclose(frames[:, -1], tool, atol=1e-12)
    rot = frames[:, :, :3, :3]
    assert np.allclose(rot @ np.swapaxes(rot, -1, -2), np.eye(3), atol=1e-12)
    msg = pose_message(spec, q[0])
    assert np.allclose(msg["points"], points[0]) and len(msg["frames"]) == 8


# ----------------------------------------------------------------------------- protocol
TOKEN = "s3cret-token"


def test_protocol_accepts_the_documented_requests() -> None:
    r = parse_request(json.dumps({"type": "start", "token": TOKEN, "id": 3}), TOKEN)
    assert (r.type, r.id) == ("start", 3)
    r = parse_request(json.dumps({"type": "set_gains", "token": TOKEN,
                                  "gains": {"kp": [1, 2, 3, 4, 5, 6], "kd": 7}}), TOKEN)
    assert r.gains == {"kp": (1.0, 2.0, 3.0, 4.0, 5.0, 6.0), "kd": (7.0,) * 6}
    r = parse_request(json.dumps({"type": "configure", "token": TOKEN, "law": "pid",
                                  "servo_hz": 500, "path_hz": 50.5}), TOKEN)
    assert (r.law, r.servo_hz, r.path_hz) == ("pid", 500.0, 50.5)


@pytest.mark.parametrize("msg", [
    b'{"type": "start"}',
    "not json", "[1, 2]", "null", '"start"', "{}",
    '{"type": "start"}',
    '{"type": "start", "token": "wrong"}',
    '{"type": "start", "token": 12}',
    '{"type": "launch", "token": "s3cret-token"}',
    '{"type": "stop", "token": "s3cret-token", "extra": 1}',
    '{"type": "stop", "token": "s3cret-token", "id": [1]}',
    '{"type": "stop", "token": "s3cret-token", "id": true}',
    '{"type": "set_gains", "token": "s3cret-token"}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kp": NaN}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kp": 1e999}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kp": -1}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kp": [1, 2]}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kp": true}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {"kx": 1}}',
    '{"type": "set_gains", "token": "s3cret-token", "gains": {}}',
    '{"type": "configure", "token": "s3cret-token"}',
    '{"type": "configure", "token": "s3cret-token", "law": "bang_bang"}',
    '{"type": "configure", "token": "s3cret-token", "servo_hz": 0}',
    '{"type": "configure", "token": "s3cret-token", "path_hz": "100"}',
    "[" * 5000 + "]" * 5000,
    '{"type": "stop", "token": "s3cret-token", "id": "' + "x" * 80 + '"}',
    " " * (MAX_MESSAGE + 1),
])
def test_protocol_rejects_anything_else(msg: str | bytes) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_request(msg, TOKEN)
    assert TOKEN not in str(info.value)


def test_protocol_error_keeps_a_well_formed_id() -> None:
    with pytest.raises(ProtocolError) as info:
        parse_request('{"type": "start", "id": 9}', TOKEN)
    assert info.value.request_id == 9


# ----------------------------------------------------------------------------- runs
def test_manager_runs_records_and_notes_settings_changes(tmp_path: Path) -> None:
    m = RunManager(sim_config(), out_dir=tmp_path / "runs", pace=False)
    assert m.status() == {"run": 0, "state": "idle", "backend": "sim", "name": "mon"}
    m.configure(law="computed_torque", servo_hz=500.0, path_hz=50.0)
    assert m.settings.current_gains.kp == (400.0,) * 6  # the default for computed torque
    m.set_gains({"kd": (30.0,) * 6})
    run = m.start()
    with pytest.raises(MonitorError):
        m.start()
    with pytest.raises(MonitorError):
        m.configure(law="pid")
    assert m.wait(TIMEOUT) and run.state == "completed", run.reason
    cols, events, meta = read_run(run.directory)
    assert meta["controller"] == "computed_torque" and meta["servo_hz"] == 500.0
    assert meta["path_hz"] == 50.0 and meta["gains"]["kd"] == [30.0] * 6
    changes = [e["message"] for e in events if e["kind"] == "settings_changed"]
    assert any("controller pid_gravity -> computed_torque" in c for c in changes)
    assert any("servo rate 1000 -> 500 Hz" in c for c in changes)
    assert any(c.startswith("kd [40.0") for c in changes)
    assert np.diff(cols["t"])[0] == pytest.approx(2e-3)
    run2 = m.start()
    assert m.wait(TIMEOUT) and run2.directory.name == "run-002"
    with pytest.raises(MonitorError):
        m.stop()


@pytest.mark.parametrize(("change", "key"), [
    ({"servo_hz": 1500.0}, "rates.servo_hz"),   # not a multiple of the 1 ms model step
    ({"path_hz": 2000.0}, "rates.path_hz"),     # faster than the servo
])
def test_manager_rejects_invalid_settings_naming_the_key(change: dict[str, float],
                                                         key: str) -> None:
    m = RunManager(sim_config())
    before = m.settings
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        m.configure(**change)  # type: ignore[arg-type]
    assert m.settings == before and m.settings_version == 0


def test_manager_schedules_the_loop_thread_of_each_run_only(tmp_path: Path) -> None:
    """A raised nice value needs no privilege: the run's loop thread gets it, and says so;
    the thread that made the manager keeps its own."""
    before = os.nice(0)
    m = RunManager(sim_config(), out_dir=tmp_path, pace=False, sched="nice",
                   sched_priority=min(19, before + 3))
    run = m.start()
    assert m.wait(TIMEOUT) and run.state == "completed", run.reason
    _, events, _ = read_run(run.directory)
    sched = [e["message"] for e in events if e["kind"] == "scheduling"]
    assert sched == [f"control loop thread: nice (SCHED_OTHER, nice {min(19, before + 3)})"]
    assert os.nice(0) == before


@pytest.mark.parametrize(("sched", "prio", "match"), [
    ("realtime", None, "sched = 'realtime': expected one of default, fifo, rr, nice"),
    ("fifo", 0, "sched priority = 0: expected 1..99 for fifo"),
    ("nice", -21, "sched priority = -21: expected a nice value -20..19"),
])
def test_manager_rejects_bad_scheduling_naming_the_value(sched: str, prio: int | None,
                                                         match: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(match)):
        RunManager(sim_config(), sched=sched, sched_priority=prio)


def test_a_run_that_cannot_open_its_backend_fails_cleanly(tmp_path: Path) -> None:
    def broken(cfg: RunConfig) -> SimBackend:
        raise ConfigError("backend_options.interface: no such CAN interface")

    m = RunManager(sim_config(), out_dir=tmp_path, backend_factory=broken)
    run = m.start()
    assert m.wait(TIMEOUT)
    assert run.state == "failed" and "no such CAN interface" in run.reason
    assert m.active is None and m.current is run


def test_collector_and_hub_cut_deltas_per_tab(tmp_path: Path) -> None:
    m = RunManager(sim_config(), out_dir=tmp_path, pace=False)
    col = Collector(m, per_tick=64)
    hub = Hub(m.base.robot)
    a, b = Cursor(), Cursor()
    hub.ingest(col.collect())
    raw = hub.frame_for(a)
    assert raw is not None
    first = frame_reader.decode(raw)  # the documented layout, read independently
    assert first["reset"] and first["status"]["state"] == "idle"
    assert "settings" in first and hub.frame_for(a) is None
    assert "pose" not in first and first["samples"]["t"].shape == (0,)
    quiet = col.collect()
    assert set(quiet) == {"kind", "run"}  # nothing changed: nothing to send
    run = m.start()
    assert m.wait(TIMEOUT)
    hub.ingest(col.collect())
    raw = hub.frame_for(a)
    assert raw is not None
    msg = frame_reader.decode(raw)
    assert msg["reset"] and msg["run"] == run.number
    assert msg["status"]["state"] == "completed"
    s = msg["samples"]
    n = len(s["t"])
    assert n == 64
    assert s["seq"].tolist() == list(range(run.tap.seq - n, run.tap.seq))
    rec = read_run(run.directory)[0]
    k = s["k"].astype(int)
    # every field of every sample is the recording's row, bit for bit
    assert np.array_equal(s["t"], rec["t"][k])
    for name, col_name in (("q", "q"), ("q_ref", "q_ref"), ("e", "e"), ("tau", "tau")):
        want = np.column_stack([rec[f"{col_name}_{j}"][k] for j in range(1, 7)])
        assert np.array_equal(s[name], want), name
    assert np.array_equal(s["sat"], rec["saturated"][k]) and set(s["stop"]) <= {0.0, 1.0}
    assert np.array_equal(k, np.arange(k[0], k[0] + n * run.tap.every, run.tap.every))
    # tool points: the report's stick figure's last point, for the thinned samples
    has = np.isfinite(s["tool"]).all(axis=1)
    assert has[-1] and 1 <= has.sum() <= 12 and np.isnan(s["tool"][~has]).all()
    spec = run.config.robot
    points, _ = arm_points(spec, s["q"][has])
    assert np.allclose(s["tool"][has], points[:, -1], rtol=0, atol=1e-12)
    pose = msg["pose"]
    assert pose["k"] == k[-1] and pose["t"] == s["t"][-1]
    assert np.allclose(pose["points"], arm_points(spec, s["q"][-1:])[0][0], rtol=0, atol=1e-12)
    assert pose["frames"].shape == (8, 12)
    assert hub.frame_for(a) is None  # nothing new
    late = hub.frame_for(b)
    assert late is not None
    assert np.array_equal(frame_reader.decode(late)["samples"]["seq"], s["seq"])


def test_the_hub_history_wraps_and_a_slow_tab_gets_the_newest(tmp_path: Path) -> None:
    spec = load_robot_spec("puma560")
    hub = Hub(spec, history=50)
    width = 3 + 4 * 6 + 8
    cur = Cursor()
    for block in range(7):  # 7 x 20 records through a ring of 50
        rec = np.full((20, width), np.nan)
        seq = np.arange(20 * block, 20 * block + 20)
        rec[:, 0], rec[:, 1], rec[:, 2] = seq, 10 * seq, 0.01 * seq
        rec[:, 3:27] = np.sin(seq)[:, None] * np.arange(1, 25)
        rec[:, 33], rec[:, 34] = seq % 3, 0.0
        hub.ingest({"kind": "tick", "run": 1, "reset": block == 0, "records": rec})
        if block == 2:
            got = frame_reader.decode(hub.frame_for(cur) or b"")
            assert got["samples"]["seq"].tolist() == list(range(10, 60))
    got = frame_reader.decode(hub.frame_for(cur) or b"")
    seq = got["samples"]["seq"]
    assert seq.tolist() == list(range(90, 140))  # the newest 50, across the ring's end
    assert np.array_equal(got["samples"]["q"], np.sin(seq)[:, None] * np.arange(1, 7))
    assert np.array_equal(got["samples"]["sat"], seq % 3)


def test_event_severity() -> None:
    assert severity("stop") == "bad" and severity("can_emcy") == "bad"
    assert severity("torque_clipped") == "warn" and severity("gains_changed") == "info"
    assert severity("fault_reset") == "info" and severity("fault_reset_failed") == "bad"


# ----------------------------------------------------------------------------- server
def _http(server: MonitorServer, path: str, *, method: str = "GET",
          host: str | None = None) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
    try:
        conn.putrequest(method, path, skip_host=host is not None)
        if host is not None:
            conn.putheader("Host", host)
        conn.endheaders()
        resp = conn.getresponse()
        return resp.status, dict(resp.getheaders()), resp.read()
    finally:
        conn.close()


def test_server_serves_its_own_assets_only(tmp_path: Path) -> None:
    with serving(tmp_path) as srv:
        status, headers, body = _http(srv, "/")
        assert status == 200 and b"armcosim monitor" in body
        assert headers["Content-Type"].startswith("text/html")
        assert "default-src 'none'" in headers["Content-Security-Policy"]
        for asset in ("/monitor.js", "/monitor.css"):
            assert _http(srv, asset)[0] == 200
        page = body.decode() + _http(srv, "/monitor.js")[2].decode()
        assert "http://" not in page.replace("http://127", "") and "https://" not in page
        assert _http(srv, "/nope")[0] == 404
        for method in ("POST", "PUT", "DELETE"):  # the monitor answers GET only
            assert _http(srv, "/api/status", method=method)[0] == 405
        assert srv.alive and srv.manager.current is None
        assert _http(srv, "/", host="evil.example:80")[0] == 403  # DNS rebinding
        wait_for(lambda: json.loads(_http(srv, "/api/status")[2]).get("state") == "idle",
                 what="the first update")
        with pytest.raises(InvalidStatus):
            ws_connect(srv, token=srv.token, origin="http://evil.example")
        assert srv.url.startswith("http://127.0.0.1:") and srv.url.endswith(srv.token)


def test_a_web_server_that_dies_is_noticed_and_the_run_goes_on(tmp_path: Path) -> None:
    with serving(tmp_path, sim_config(durations=(1.0, 1.0))) as srv:
        run = srv.manager.start()
        assert srv.alive and srv._proc is not None
        srv._proc.kill()
        wait_for(lambda: not srv.alive, what="the bridge to notice")
        assert srv.manager.wait(TIMEOUT) and run.state == "completed"


def test_server_refuses_a_network_address_without_allow_remote() -> None:
    m = RunManager(sim_config())
    with pytest.raises(ConfigError, match="allow-remote"):
        MonitorServer(m, host="0.0.0.0")
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("192.168.1.2") and not is_loopback("example.org")


def test_without_the_token_nothing_changes(tmp_path: Path) -> None:
    with serving(tmp_path) as srv, ws_connect(srv) as ws, ws_connect(srv, token="x" * 24) as bad:
        assert recv_until(ws, "hello")["control"] is False
        assert recv_until(bad, "hello")["control"] is False
        attempts: list[dict[str, Any]] = [{"type": "start"}, {"type": "start", "token": "x" * 24},
                    {"type": "configure", "law": "pid"},
                    {"type": "set_gains", "gains": {"kp": 1.0}}, {"type": "reset_faults"},
                    {"type": "stop", "token": ""}]
        for i, body in enumerate(attempts):
            (ws if i % 2 == 0 else bad).send(json.dumps(body | {"id": i}))
            reply = recv_until(ws if i % 2 == 0 else bad, "reply")
            assert reply["ok"] is False and reply["id"] == i and "token" in reply["error"]
        wait_for(lambda: srv.rejected == len(attempts), what="the rejection count")
        m = srv.manager
        assert m.current is None and m.settings_version == 0 and srv.accepted == 0
        # with the token, the same connection may act: the token is in the message
        ws.send(json.dumps({"type": "configure", "law": "pid", "token": srv.token, "id": 99}))
        assert recv_until(ws, "reply")["ok"] is True and m.settings.law == "pid"


def _fuzz_payloads(rng: random.Random, token: str, n: int) -> list[str | bytes]:
    """Seeded payloads that must all be rejected (none is a valid request with the token)."""

    def junk(depth: int = 0) -> Any:
        r = rng.random()
        if depth > 3 or r < 0.3:
            return rng.choice([None, True, False, rng.randint(-10**6, 10**6),
                               rng.uniform(-1e9, 1e9), "".join(chr(rng.randint(32, 0x2FF))
                                                               for _ in range(rng.randint(0, 12)))])
        if r < 0.65:
            return [junk(depth + 1) for _ in range(rng.randint(0, 5))]
        return {rng.choice(["type", "token", "gains", "kp", "law", "x", "id"]): junk(depth + 1)
                for _ in range(rng.randint(0, 4))}

    bad_values = [-1, "1", None, [], {}, True, [1.0] * 5, [1.0] * 7, [0, 0, 0, 0, 0, "x"],
                  1e309, [-0.5] * 6]
    out: list[str | bytes] = []
    for i in range(n):
        kind = i % 10
        if kind == 0:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 64))))
        elif kind == 1:
            out.append("".join(chr(rng.randint(1, 0xD7FF)) for _ in range(rng.randint(1, 80))))
        elif kind == 2:
            out.append(json.dumps(junk()))
        elif kind == 3:  # well-formed but no or a wrong token
            t = rng.choice(["start", "stop", "reset_faults", "set_gains", "configure"])
            body: dict[str, Any] = {"type": t, "gains": {"kp": 10.0}, "law": "pid"}
            if rng.random() < 0.5:
                body["token"] = token[:-1] + ("A" if token[-1] != "A" else "B")
            out.append(json.dumps(body))
        elif kind == 4:  # the right token, a bad gain
            key = rng.choice(["kp", "ki", "kd", "kff"])
            out.append(json.dumps({"type": "set_gains", "token": token,
                                   "gains": {key: rng.choice(bad_values)}}))
        elif kind == 5:  # the right token, an unknown key or type
            out.append(json.dumps({"type": rng.choice(["stop", "start", "halt", "", "STOP"]),
                                   "token": token, rng.choice(["force", "kp", "q"]): 1}))
        elif kind == 6:  # the right token, bad settings
            out.append(json.dumps({"type": "configure", "token": token,
                                   rng.choice(["servo_hz", "path_hz"]):
                                   rng.choice([0, -5, "fast", 1e6, None, [100]])}))
        elif kind == 7:  # truncated valid JSON
            text = json.dumps({"type": "stop", "token": token, "id": i})
            out.append(text[: rng.randint(1, len(text) - 1)])
        elif kind == 8:  # non-finite numbers JSON does not have
            number = rng.choice(["NaN", "Infinity", "-Infinity", "1e400"])
            out.append(f'{{"type": "set_gains", "token": "{token}", "gains": {{"kp": {number}}}}}')
        else:  # deep nesting or oversize
            depth = rng.randint(2000, 8000)
            out.append("[" * depth + "]" * depth if rng.random() < 0.5
                       else json.dumps({"type": "stop", "token": token,
                                        "pad": "x" * (MAX_MESSAGE + 10)}))
    return out


def test_fuzzed_messages_are_rejected_and_the_run_goes_on(tmp_path: Path) -> None:
    with serving(tmp_path, sim_config(durations=(1.5, 1.5))) as srv:
        run = srv.manager.start()
        payloads = _fuzz_payloads(random.Random(20000601), srv.token, 300)
        replies = 0
        with ws_connect(srv) as ws:
            recv_until(ws, "hello")
            for p in payloads:
                ws.send(p)
                reply = recv_until(ws, "reply")
                assert reply["ok"] is False, (p, reply)
                replies += 1
            assert recv_until(ws, "data")["run"] == run.number  # frames keep coming
        assert replies == len(payloads)
        wait_for(lambda: srv.rejected == len(payloads), what="the rejection count")
        assert srv.accepted == 0 and srv.requests == 0  # none reached the loop's process
        # a frame bigger than the WebSocket limit closes that connection, nothing else
        with ws_connect(srv) as big:
            recv_until(big, "hello")
            big.send("x" * (70 * 1024))
            with pytest.raises(ConnectionClosed):
                recv_until(big, "reply", timeout=5)
        assert srv.manager.wait(TIMEOUT)
        assert run.state == "completed", run.reason
        assert run.result is not None and run.loop is not None
        assert run.result.steps == run.loop.n_steps
        kinds = {e["kind"] for e in read_run(run.directory)[1]}
        assert not kinds & {"gains_changed", "stop", "settings_changed", "fault_reset"}


# ----------------------------------------------------------------------------- CLI
def test_cli_refuses_a_network_address_without_the_flag(capsys: pytest.CaptureFixture[str],
                                                         tmp_path: Path) -> None:
    cfg = _run_toml(tmp_path, sim_config())
    assert main(["monitor", "--config", str(cfg), "--host", "0.0.0.0"]) == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_cli_refuses_a_priority_without_a_policy(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    cfg = _run_toml(tmp_path, sim_config())
    assert main(["monitor", "--config", str(cfg), "--priority", "60"]) == 2
    assert "--priority 60: needs --sched fifo, rr or nice" in capsys.readouterr().err
    assert main(["monitor", "--config", str(cfg), "--sched", "fifo", "--priority", "0"]) == 2
    assert "sched priority = 0: expected 1..99 for fifo" in capsys.readouterr().err


def _run_toml(tmp_path: Path, data: dict[str, Any]) -> Path:
    """``data`` written as ``tmp_path/RUN.toml`` (its path)."""
    cfg = tmp_path / "RUN.toml"
    cfg.write_text(toml_text(data))
    return cfg


def test_cli_prints_the_url_serves_and_stops_under_control_on_ctrl_c(tmp_path: Path) -> None:
    cfg = _run_toml(tmp_path, sim_config(durations=(3.0, 3.0)))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "armcosim.gateway", "monitor", "--config", str(cfg),
         "--out", str(tmp_path / "runs"), "--start"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.startswith("armcosim monitor: http://127.0.0.1:"), first
        url = first.split(": ", 1)[1].strip()
        token = url.rsplit("token=", 1)[1]
        assert f"control token: {token}" in proc.stdout.readline()
        port = int(url.split(":")[2].split("/")[0])
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        deadline = time.monotonic() + TIMEOUT
        while True:
            conn.request("GET", "/api/status")
            state = json.loads(conn.getresponse().read())
            if state["state"] == "running" or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        conn.close()
        assert state["state"] == "running"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 130, err  # an interrupt, as everywhere
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    _, events, meta = read_run(tmp_path / "runs" / "run-001")
    assert meta["status"] == "stopped" and meta["reason"] == "monitor closing"
    assert [e["kind"] for e in events] == ["stop"]


def test_cli_once_runs_one_run_and_exits(tmp_path: Path) -> None:
    cfg = _run_toml(tmp_path, sim_config())
    proc = subprocess.run(
        [sys.executable, "-m", "armcosim.gateway", "monitor", "--config", str(cfg),
         "--out", str(tmp_path / "runs"), "--once", "--fast"],
        capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    assert "run 1: completed, recorded in" in proc.stdout
    assert (tmp_path / "runs" / "run-001" / "run.parquet").is_file()
