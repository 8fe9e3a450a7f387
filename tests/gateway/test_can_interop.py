"""The ``canopen`` gateway against CiA 402 drives it was not written with.

The drives are ``tests/reference/cia402_drive.py``: a model written from CiA 301/402 and
the EDS files in ``tests/data/eds`` (a mandatory-objects-only EDS, a static read-only
mapping with non-default COB-IDs and lengths, a typical vendor EDS), sharing no code
with the gateway or its simulated drive. Every fault test asserts each drive's own
final statusword, never the gateway's bookkeeping.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np
import pytest

from armcosim.gateway.backends import open_backend
from armcosim.gateway.backends.canopen import CanopenBackend
from armcosim.gateway.errors import BackendInitError, BackendIOError
from armcosim.models.robot import load_robot_spec
from tests.reference.cia402_drive import OE, Cia402Drive, DriveConfig, open_bus

EDS = Path(__file__).resolve().parents[1] / "data" / "eds"
FULL, STATIC, MINIMAL = (EDS / f"{n}_drive.eds" for n in ("full", "static", "minimal"))
SPEC = load_robot_spec("puma560")
PERIOD = 4e-3
CPR = 1 << 16  # the reference drive's encoder counts per motor revolution
#: the reference drives move bare motors: one motor revolution per joint radian/2π
AXES = [{"gear_ratio": 1.0, "counts_per_rev": CPR, "rated_torque": 1.0}] * 6
_CH = itertools.count()


class Bench:
    """Reference drives on their own bus (a canopen network) on one virtual channel."""

    def __init__(self, eds: Path, node_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6),
                 **config: Any) -> None:
        self.channel = f"interop-{os.getpid()}-{next(_CH)}"
        self.eds, self.node_ids = eds, node_ids
        self.net: Any = canopen.Network(can.Bus(interface="virtual", channel=self.channel))
        self.net.NOTIFIER_CYCLE = 0.05
        self.net.connect()
        self.drives = [Cia402Drive(self.net, DriveConfig(node_id=n, eds=eds, **config))
                       for n in node_ids]
        for d in self.drives:
            d.start()

    def backend(self, **options: Any) -> CanopenBackend:
        options = {"interface": "virtual", "channel": self.channel, "eds": self.eds,
                   "node_ids": self.node_ids, "axes": AXES, "mode": "csp", "pace": False,
                   "q0": np.zeros(6), "feedback_timeout": 0.1, "sdo_timeout": 0.5,
                   "state_timeout": 2.0} | options
        q0 = options.pop("q0")
        be = open_backend("canopen", spec=SPEC, period=PERIOD, q0=q0, **options)
        assert isinstance(be, CanopenBackend)
        return be

    def close(self) -> None:
        for d in self.drives:
            d.stop()
        self.net.disconnect()

    def statuswords(self) -> list[int]:
        return [d.statusword for d in self.drives]

    def assert_none_enabled(self) -> None:
        """No drive reports OPERATION ENABLED in its own statusword (CiA 402 0x6F mask)."""
        sws = self.statuswords()
        assert all(sw & 0x6F != 0x27 for sw in sws), [hex(s) for s in sws]
        assert not any(d.state402 == OE for d in self.drives)


@pytest.fixture
def bench(request: pytest.FixtureRequest) -> Iterator[Bench]:
    eds, ids, config = getattr(request, "param", (FULL, (1, 2, 3, 4, 5, 6), {}))
    b = Bench(eds, ids, **config)
    try:
        yield b
    finally:
        b.close()


def _cycles(be: CanopenBackend, n: int, amplitude: float = 0.05) -> None:
    """``n`` cycles of a slow sine on every joint (csp: positions and velocities)."""
    for _ in range(n):
        t = be.t + be.period
        w = 2 * math.pi * 1.0
        q = np.full(6, amplitude * math.sin(w * t))
        qd = np.full(6, amplitude * w * math.cos(w * t))
        if be.fault:
            be.advance()
            continue
        be.write_position(q, qd)
        be.advance()


@pytest.mark.parametrize("bench", [(FULL, (1, 2, 3, 4, 5, 6), {}),
                                   (MINIMAL, (1, 2, 3, 4, 5, 6), {}),
                                   (STATIC, (11, 12, 13, 14, 15, 16), {})],
                         ids=["full", "minimal", "static-ids-11-16"], indirect=True)
def test_tracks_on_a_drive_configured_from_its_eds(bench: Bench) -> None:
    with bench.backend() as be:
        be.enable()
        assert all(d.enabled for d in bench.drives)
        _cycles(be, 150)
        assert not be.fault, be.fault
        q = np.array([d.position for d in bench.drives])  # rad at the motor = joint rad
        want = 0.05 * math.sin(2 * math.pi * be.t)
        assert np.allclose(q, want, atol=0.02), (q, want)
        assert np.allclose(be.state.q, q, atol=0.02)
        conf = be.configuration
        # what it read back is what the drive has: COB-IDs and lengths from the mapping
        for j, d in enumerate(bench.drives):
            for p in be._tpdos[j]:
                assert d.node.sdo[p.comm_index][1].raw & 0x7FF == p.cob_id
        assert all("pdo" in conf[n] for n in bench.node_ids)
    bench.assert_none_enabled()  # shutdown disables every drive


def test_minimal_eds_skips_optional_objects_and_says_so(bench: Bench) -> None:
    bench.close()
    b = Bench(MINIMAL)
    try:
        with b.backend() as be:
            skipped = " ".join(be.configuration[1]["skipped"])
            for index in ("0x6076", "0x1019", "0x60C2", "0x1016", "0x606C"):
                assert index in skipped, (index, skipped)
            be.enable()
            _cycles(be, 50)
            assert not be.fault
    finally:
        b.close()


@pytest.mark.parametrize("bench", [(STATIC, (11, 12, 13, 14, 15, 16), {})], indirect=True)
def test_static_mapping_is_read_not_written(bench: Bench) -> None:
    with bench.backend() as be:
        assert "read" in " ".join(be.configuration[11]["pdo"])
        cobs = {p.cob_id for p in be._tpdos[0] + be._rpdos[0]}
        assert not cobs & {0x180 + 11, 0x280 + 11, 0x200 + 11, 0x300 + 11}, cobs


@pytest.mark.parametrize("bench", [(FULL, (1, 2, 3, 4, 5, 6),
                                    {"refused_modes": frozenset({8})})], indirect=True)
def test_a_refused_mode_is_an_error_naming_the_node_and_0x6061(bench: Bench) -> None:
    with pytest.raises(BackendInitError, match=r"node 1: 0x6061:00 .*did not switch modes"):
        bench.backend(state_timeout=0.3)
    bench.assert_none_enabled()


def test_a_reboot_mid_run_stops_every_axis_and_reset_runs_the_setup(bench: Bench) -> None:
    with bench.backend() as be:
        be.enable()
        _cycles(be, 40)
        bench.drives[2].reboot()
        _cycles(be, 40)
        assert "node 3" in be.fault and ("boot" in be.fault or "OPERATIONAL" in be.fault)
        bench.assert_none_enabled()
        events = [e.kind for e in be.take_events()]
        assert "can_quick_stop_confirmed" in events, events
        be.fault_reset()
        assert all(d.nmt_state == "OPERATIONAL" for d in bench.drives)
        assert all(d.enabled for d in bench.drives)
        _cycles(be, 40)
        assert not be.fault, be.fault
    bench.assert_none_enabled()


def test_a_warning_emcy_stops_nothing_and_a_fault_stops_all(bench: Bench) -> None:
    with bench.backend() as be:
        be.enable()
        _cycles(be, 30)
        bench.drives[1].inject_warning(0x4210)
        _cycles(be, 30)
        assert not be.fault
        assert all(d.enabled for d in bench.drives)
        kinds = [e.kind for e in be.take_events()]
        assert "can_emcy_warning" in kinds, kinds
        bench.drives[0].inject_fault(0x2310)
        _cycles(be, 30)
        assert "node 1" in be.fault and "FAULT" in be.fault, be.fault
        assert "EMCY 0x2310" in be.fault
        bench.assert_none_enabled()


def test_a_drive_found_in_fault_is_refused_with_what_it_says_of_the_fault(
        bench: Bench) -> None:
    with bench.backend() as be:
        bench.drives[1].inject_fault(0x8130)  # e.g. it lost the gateway's heartbeat
        with pytest.raises(BackendIOError) as err:
            be.enable()
    msg = str(err.value)
    # 0x603F (read over SDO) and the EMCY it sent, named as CiA 301 names the code
    assert "node 2 is in FAULT" in msg and "call fault_reset() first" in msg, msg
    assert "error code 0x8130 (life guard or heartbeat error)" in msg, msg
    assert "last EMCY 0x8130" in msg, msg
    bench.assert_none_enabled()


def test_a_silent_node_stops_the_others_by_pdo(bench: Bench) -> None:
    with bench.backend(heartbeat_period=0.02, heartbeat_timeout=0.1) as be:
        be.enable()
        _cycles(be, 30)
        bench.drives[4].set_silent(True)
        deadline = time.monotonic() + 3.0
        while not be.fault and time.monotonic() < deadline:
            _cycles(be, 5)
        _cycles(be, 10)
        assert "node 5" in be.fault, be.fault
        others = [d for i, d in enumerate(bench.drives) if i != 4]
        assert not any(d.enabled for d in others), [hex(d.statusword) for d in others]
        # a dead node cannot confirm: the gateway says so (once) instead of claiming it
        unconfirmed = [e for e in be.take_events() if e.kind == "can_stop_unconfirmed"]
        assert [e.joint for e in unconfirmed] == [5], unconfirmed
        assert "node 5 did not confirm the stop" in unconfirmed[0].message
        bench.drives[4].set_silent(False)


def test_the_drives_watch_the_gateways_heartbeat(bench: Bench) -> None:
    with bench.backend(master_heartbeat=0.01, consumer_timeout=0.05) as be:
        assert any("0x1016:01" in w for w in be.configuration[1]["written"])
        be.enable()
        _cycles(be, 10)
        assert be._heartbeat is not None
        be._heartbeat.stop()  # the gateway's process hangs: its heartbeat ends
        time.sleep(0.3)
        assert all(d.heartbeat_consumer_fault for d in bench.drives)
        bench.assert_none_enabled()
        be._monitoring = False  # the drives stopped themselves; leave them be


def test_the_drives_see_the_sync_period_and_the_interpolation_period(bench: Bench) -> None:
    with bench.backend(pace=True, realtime=False, feedback_timeout=0.6 * PERIOD * 5) as be:
        be.enable()
        for d in bench.drives:
            d.clear_records()
        _cycles(be, 60)
        timing = be.cycle_timing()
    for d in bench.drives:
        assert d.expected_sync_period == pytest.approx(PERIOD)  # 0x60C2 (or 0x1006) written
        intervals = np.asarray(d.sync_intervals)
        assert len(intervals) >= 55
        # The drive's SYNC intervals (its own frame time stamps) are the gateway's sends:
        # what the gateway recorded, it put on the bus, one SYNC per cycle.
        sent_p50 = timing["interval_p50_ms"] * 1e-3
        assert np.median(intervals) == pytest.approx(sent_p50, abs=0.1 * PERIOD)
        # Pacing is never early: a late cycle lengthens an interval, none are shortened
        # to catch up; and where the OS let the gateway keep time, the drive sees the
        # period itself (on a loaded 2-core machine the gateway's late_cycles say why not).
        assert sent_p50 >= 0.9 * PERIOD, timing
        if timing["late_cycles"] <= 5:
            assert np.median(intervals) == pytest.approx(PERIOD, rel=0.1), timing
        # Catching up after a late cycle would send SYNCs back to back. One short interval
        # can still follow a send the OS delayed after its deadline check (a shared
        # 2-core machine), so a couple are tolerated; a burst would be one per late cycle.
        short = intervals[intervals < 0.5 * PERIOD]
        assert len(short) <= 2, (short, timing)
    assert timing["syncs"] == 60.0


def _wait_for_boot_ups(bus: Any, proc: subprocess.Popen[bytes], node_ids: set[int],
                       timeout: float) -> None:
    """Wait until each node has sent its boot-up (0x700 + id, one byte 0x00).

    Importing numpy and canopen in a fresh interpreter takes seconds on a busy machine,
    so a fixed sleep is either slow or flaky.
    """
    deadline = time.monotonic() + timeout
    booted: set[int] = set()
    while booted != node_ids:
        if proc.poll() is not None:
            _out, err = proc.communicate()
            pytest.fail(f"the drives' process exited {proc.returncode}: {err.decode()}")
        left = deadline - time.monotonic()
        if left <= 0:
            pytest.fail(f"no boot-up from nodes {sorted(node_ids - booted)} in {timeout} s")
        msg = bus.recv(min(left, 0.2))
        if msg is not None and 0x701 <= msg.arbitration_id <= 0x77F and \
                bytes(msg.data) == b"\x00":
            booted.add(msg.arbitration_id - 0x700)


_DRIVES_PROCESS = r"""
import sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from tests.reference.cia402_drive import main
sys.exit(main(["--interface", "udp_multicast", "--channel", sys.argv[2], "--port",
               sys.argv[3], "--node-ids", "1", "2", "3", "4", "5", "6", "--eds", sys.argv[4],
               "--duration", "20"]))
"""


def test_drives_in_another_process_over_udp_multicast_on_loopback(
        monkeypatch: pytest.MonkeyPatch) -> None:
    group, port = "239.74.163.9", 43000 + os.getpid() % 1000
    repo = Path(__file__).resolve().parents[2]
    listener = open_bus("udp_multicast", group, port)  # before the drives boot
    proc = subprocess.Popen([sys.executable, "-c", _DRIVES_PROCESS, str(repo), group,
                             str(port), str(FULL)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    # the gateway's bus joins the group on 127.0.0.1 only, like the drives'
    monkeypatch.setattr(CanopenBackend, "_open_bus",
                        lambda self, *a, **k: open_bus("udp_multicast", group, port))
    try:
        _wait_for_boot_ups(listener, proc, set(range(1, 7)), timeout=30.0)
        be = open_backend("canopen", spec=SPEC, period=PERIOD, q0=np.zeros(6),
                          interface="udp_multicast", channel=group, eds=FULL, axes=AXES,
                          mode="csp", pace=True, realtime=False, sdo_timeout=1.0,
                          state_timeout=3.0, feedback_timeout=0.5 * PERIOD * 5)
        assert isinstance(be, CanopenBackend)
        with be:
            be.enable()
            echoed = be.stats["echoed"]  # set-up frames sent before the filter was on
            for _ in range(100):
                t = be.t + be.period
                be.write_position(np.full(6, 0.02 * math.sin(2 * math.pi * t)),
                                  np.full(6, 0.04 * math.pi * math.cos(2 * math.pi * t)))
                be.advance()
            assert not be.fault, be.fault
            assert np.allclose(be.state.q, 0.02 * math.sin(2 * math.pi * be.t), atol=0.02)
            # the bus echoes the gateway's own SYNCs and RPDOs: its socket drops them
            # (none of the 100 cycles' 700 reaches Python), and none is "unknown"
            assert be.echo_filter
            assert be.stats["echoed"] == echoed and be.stats["unknown"] == 0, be.stats
    finally:
        listener.shutdown()
        proc.terminate()
        proc.wait(timeout=10)


def test_a_recorded_run_names_node_and_cause_in_summary_events_and_log(
        bench: Bench, tmp_path: Path, caplog: pytest.LogCaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``run_experiment`` (what ``armcosim run`` does) with node 3 rebooting mid-run."""
    import tomllib
    from importlib import resources

    from armcosim.gateway.config import parse_run_config
    from armcosim.gateway.experiment import run_experiment
    from armcosim.gateway.record import read_run

    data = tomllib.loads(resources.files("armcosim.gateway.configs")
                         .joinpath("demo_pid.toml").read_text())
    data["backend"] = "canopen"
    data["rates"] = {"servo_hz": 1 / PERIOD, "path_hz": 50.0}
    data["backend_options"] = {
        "interface": "virtual", "channel": bench.channel, "eds": str(FULL), "mode": "csp",
        "axes": AXES, "pace": False, "sdo_timeout": 0.5, "state_timeout": 2.0,
        "feedback_timeout": 0.1, "q0_tolerance": 0.05,
        # not what this test is about: a loaded machine can starve the gateway's heartbeat
        # thread for the default 5 heartbeats (0.2 s) and the drives then fault (0x8130)
        "consumer_timeout": 2.0}
    data["trajectory"]["points"] = [[0.0] * 6, [0.02] * 6, [0.0] * 6, [0.0] * 6]
    cfg = parse_run_config(data, default_name="interop", source="test")
    advance = CanopenBackend.advance

    def advance_and_reboot(self: CanopenBackend) -> None:  # node 3 reboots at step 100
        if self.k == 100:
            bench.drives[2].reboot()
        advance(self)

    monkeypatch.setattr(CanopenBackend, "advance", advance_and_reboot)
    with caplog.at_level("WARNING", logger="armcosim.backends.canopen"):
        out = run_experiment(cfg, progress=False, output_dir=tmp_path / "run")
    r = out.result
    assert r.status == "stopped" and "node 3" in r.reason, (r.status, r.reason)
    _, events, meta = read_run(tmp_path / "run")
    assert "node 3" in str(meta["reason"])
    cause = [e for e in events if e["kind"] == "can_nmt_state"]
    assert cause and "node 3" in str(cause[0]["message"]), events
    assert any(e["kind"] == "can_quick_stop_confirmed" for e in events)
    assert "node 3" in caplog.text and "quick stop of all axes" in caplog.text
    # the backend's own timing and set-up are in run.json
    timing = meta["result"]["backend_timing"]
    assert isinstance(timing, dict) and timing["syncs"] > 0
    bench.assert_none_enabled()
