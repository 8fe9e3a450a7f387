"""Tests of the reference CiA 402 drive model against the ``canopen`` library as master.

Every test runs on its own python-can ``virtual`` channel with three bus instances: the
drives' network, the master's network (``canopen.RemoteNode``/``BaseNode402`` with the same
EDS) and a raw sniffer. Assertions are made on the drive's own state or on raw frames.
"""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import can
import canopen
import pytest

from tests.reference.cia402_drive import (
    FAULT,
    OE,
    QSA,
    RTSO,
    SO,
    SOD,
    Cia402Drive,
    DriveConfig,
    open_bus,
)

EDS_DIR = Path(__file__).parents[1] / "data" / "eds"
FULL, STATIC, MINIMAL = (EDS_DIR / f"{n}_drive.eds" for n in ("full", "static", "minimal"))
REPO = Path(__file__).parents[2]


def wait_until(pred: Callable[[], bool], timeout: float = 2.0) -> bool:
    """Poll ``pred`` every ms until true or ``timeout`` s elapsed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.001)
    return pred()


@dataclass
class Bench:
    """Drive network, master network and a raw sniffer on one virtual channel."""

    drive_net: Any
    master_net: Any
    sniffer: Any
    drives: dict[int, Cia402Drive]
    frames: list[can.Message]

    def add(self, node_id: int, eds: Path, **kw: Any) -> tuple[Cia402Drive, Any]:
        drive = Cia402Drive(self.drive_net, DriveConfig(node_id=node_id, eds=eds, **kw))
        self.drives[node_id] = drive
        node: Any = cast(Any, canopen.BaseNode402)(node_id, canopen.import_od(str(eds), node_id))
        node.sdo.RESPONSE_TIMEOUT = 2.0  # s; generous: a loaded 2-core machine is slow
        self.master_net.add_node(node)
        drive.start()
        return drive, node

    def sync(self, n: int = 1, drive: Cia402Drive | None = None, gap: float = 0.0) -> None:
        """Send ``n`` SYNCs; wait until ``drive`` (default: all) has seen each one."""
        targets = [drive] if drive else list(self.drives.values())
        for _ in range(n):
            seen = [len(d.sync_times) for d in targets]
            self.master_net.send_message(0x080, b"")

            def arrived(seen: list[int] = seen) -> bool:
                return all(len(d.sync_times) > s for d, s in zip(targets, seen, strict=True))

            assert wait_until(arrived)
            if gap:
                time.sleep(gap)

    def nmt(self, cmd: int, node_id: int = 0) -> None:
        self.master_net.send_message(0x000, bytes([cmd, node_id]))

    def seen(self, cob: int) -> list[bytes]:
        return [bytes(m.data) for m in list(self.frames) if m.arbitration_id == cob]


@pytest.fixture
def bench() -> Iterator[Bench]:
    channel = f"cia402-{uuid.uuid4().hex}"

    def bus() -> Any:
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)

    drive_net, master_net = canopen.Network(bus()), canopen.Network(bus())
    for net in (drive_net, master_net):
        net.NOTIFIER_CYCLE = 0.01  # fast teardown (the notifier thread polls at this period)
        net.connect()
    frames: list[can.Message] = []
    sniffer = bus()
    notifier = can.Notifier(sniffer, [frames.append], 0.01)
    b = Bench(drive_net, master_net, sniffer, {}, frames)
    try:
        yield b
    finally:
        for d in b.drives.values():
            d.stop()
        notifier.stop()
        sniffer.shutdown()
        master_net.disconnect()
        drive_net.disconnect()


def abort_code(fn: Callable[[], object]) -> int:
    with pytest.raises(canopen.SdoAbortedError) as exc:
        fn()
    return int(exc.value.code)


def enable(b: Bench, drive: Cia402Drive, node: Any, mode: int) -> None:
    """Master walk: set mode (checking 0x6061), Shutdown, Switch on, Enable operation."""
    node.sdo[0x6060].raw = mode
    assert node.sdo[0x6061].raw == mode
    for cw, state in ((0x06, RTSO), (0x07, SO), (0x0F, OE)):
        node.sdo[0x6040].raw = cw
        assert drive.state402 == state
    assert node.sdo[0x6041].raw & 0x6F == 0x27


# ---------------------------------------------------------------------- CiA 301
def test_bootup_and_identity(bench: Bench) -> None:
    drive, node = bench.add(3, FULL)
    assert wait_until(lambda: bench.seen(0x703) == [b"\x00"])
    assert drive.nmt_state == "PRE-OPERATIONAL"
    assert node.sdo[0x1000].raw == 0x00020192
    assert node.sdo[0x1018][1].raw == 0x0ACE
    assert node.sdo[0x1018][2].raw == 0x00402402
    assert node.sdo[0x1008].raw == "ArmcosimRefDrive"  # segmented upload
    assert node.sdo[0x6502].raw == (1 << 7) | (1 << 8) | (1 << 9)
    assert abort_code(lambda: node.sdo.upload(0x5FFF, 0)) == 0x06020000
    assert abort_code(lambda: node.sdo.download(0x6041, 0, b"\x00\x00")) == 0x06010002


def test_nmt_states_sdo_and_heartbeat(bench: Bench) -> None:
    drive, node = bench.add(4, MINIMAL)
    node.sdo.RESPONSE_TIMEOUT = 0.1
    node.sdo[0x1017].raw = 20
    assert wait_until(lambda: len(bench.seen(0x704)) >= 3)
    assert bench.seen(0x704)[-1] == b"\x7f"
    bench.nmt(0x01, 4)
    assert wait_until(lambda: drive.nmt_state == "OPERATIONAL")
    assert wait_until(lambda: bench.seen(0x704)[-1] == b"\x05")
    bench.nmt(0x02, 0)  # broadcast stop
    assert wait_until(lambda: drive.nmt_state == "STOPPED")
    assert wait_until(lambda: bench.seen(0x704)[-1] == b"\x04")
    with pytest.raises(canopen.SdoCommunicationError):
        node.sdo[0x1000].raw  # noqa: B018 - no SDO in STOPPED
    bench.frames.clear()
    bench.master_net.send_message(0x080, b"")
    time.sleep(0.03)
    assert not bench.seen(0x184) and not drive.sync_times  # no SYNC/PDO when STOPPED
    bench.nmt(0x80, 4)
    assert wait_until(lambda: drive.nmt_state == "PRE-OPERATIONAL")
    assert node.sdo[0x1000].raw == 0x00020192
    bench.nmt(0x82, 4)  # reset communication: boot-up, 0x1017 back to its default (0)
    assert wait_until(lambda: b"\x00" in bench.seen(0x704))
    assert node.sdo[0x1017].raw == 0
    bench.nmt(0x01, 5)  # another node: ignored
    time.sleep(0.02)
    assert drive.nmt_state == "PRE-OPERATIONAL"


def test_mapping_write_and_pdo_frames_follow_od(bench: Bench) -> None:
    drive, node = bench.add(2, FULL)
    node.tpdo.read()
    node.rpdo.read()
    tp = node.tpdo[3]  # disabled by default in the EDS
    tp.clear()
    tp.add_variable(0x6041)
    tp.add_variable(0x6061)
    tp.add_variable(0x606C)
    tp.trans_type = 2
    tp.enabled = True
    tp.save()
    assert [node.sdo[0x1A02][i].raw for i in range(4)] == [3, 0x60410010, 0x60610008,
                                                           0x606C0020]
    assert node.sdo[0x1802][1].raw & 0x800007FF == 0x382
    bench.nmt(0x01, 2)
    assert wait_until(lambda: drive.nmt_state == "OPERATIONAL")
    bench.frames.clear()
    bench.sync(4, drive)
    assert wait_until(lambda: len(bench.seen(0x382)) == 2)
    assert all(len(f) == 7 for f in bench.seen(0x382))  # every 2nd SYNC, 2+1+4 bytes
    assert [len(f) for f in bench.seen(0x182)] == [8] * 4  # 0x6041 + 0x6064 + 0x6077
    assert [len(f) for f in bench.seen(0x282)] == [6] * 4
    sw, mode, vel = struct.unpack("<HbI", bench.seen(0x382)[-1])
    assert sw == drive.statusword and mode == drive.mode_display and vel == 0
    # CiA 301 procedure is enforced: no remapping while the PDO exists or sub0 != 0
    assert abort_code(lambda: node.sdo.download(0x1A02, 1, b"\x10\x00\x41\x60")) == 0x08000022
    node.sdo[0x1802][1].raw = 0x80000382
    assert abort_code(lambda: node.sdo.download(0x1A02, 1, b"\x10\x00\x41\x60")) == 0x08000022
    # the COB-ID cannot change while the PDO is valid
    node.sdo[0x1802][1].raw = 0x382
    assert abort_code(lambda: setattr(node.sdo[0x1802][1], "raw", 0x392)) == 0x06090030


def test_rpdo_decoded_from_current_mapping(bench: Bench) -> None:
    drive, node = bench.add(6, FULL)
    node.rpdo.read()
    rp = node.rpdo[4]
    rp.clear()
    rp.add_variable(0x6040)
    rp.add_variable(0x60FF)
    rp.add_variable(0x6060)
    rp.cob_id = 0x222
    rp.trans_type = 1
    rp.enabled = True
    rp.save()
    bench.nmt(0x01, 6)
    assert wait_until(lambda: drive.nmt_state == "OPERATIONAL")
    node.sdo[0x6060].raw = 9
    for cw, state in ((0x06, RTSO), (0x0F, OE)):
        bench.master_net.send_message(0x222, struct.pack("<Hib", cw, 0, 9))
        bench.sync(1, drive)  # synchronous RPDO: actuated at the SYNC
        assert drive.state402 == state
    bench.master_net.send_message(0x222, struct.pack("<Hib", 0x0F, 65536, 9))
    time.sleep(0.01)
    assert node.sdo[0x60FF].raw == 0  # not before the SYNC
    bench.sync(200, drive)
    assert drive.velocity == pytest.approx(2 * 3.141592653589793, rel=1e-3)  # 1 rev/s
    bench.master_net.send_message(0x222, b"\x0f\x00")  # too short: EMCY 0x8210
    assert wait_until(lambda: any(c == 0x8210 for c, _ in drive.emcy_log))


def test_static_mapping_is_read_only(bench: Bench) -> None:
    drive, node = bench.add(7, STATIC)
    node.tpdo.read()
    assert node.tpdo[1].cob_id == 0x1A7 and node.tpdo[2].cob_id == 0x2A7
    node.tpdo[1].add_variable(0x6077)
    assert abort_code(node.tpdo[1].save) == 0x06010002
    assert abort_code(lambda: node.sdo.download(0x1A00, 0, b"\x00")) == 0x06010002
    assert abort_code(lambda: node.sdo.download(0x1600, 1, b"\x10\x00\x71\x60")) == 0x06010002
    assert abort_code(lambda: node.sdo.download(0x1400, 1, b"\x23\x02\x00\x80")) == 0x06010002
    assert node.sdo[0x1A00][0].raw == 2 and node.sdo[0x1400][1].raw == 0x227
    bench.nmt(0x01, 7)
    assert wait_until(lambda: drive.nmt_state == "OPERATIONAL")
    bench.sync(1, drive)
    assert wait_until(lambda: bool(bench.seen(0x2A7)))
    assert [len(f) for f in bench.seen(0x1A7)] == [6] and [len(f) for f in bench.seen(0x2A7)] == [7]
    bench.master_net.send_message(0x327, struct.pack("<hb", 0, 10))  # RPDO2: 0x6071, 0x6060
    bench.sync(1, drive)
    assert drive.mode_display == 10


def test_mapping_refusals(bench: Bench) -> None:
    _, node = bench.add(8, FULL)
    node.sdo[0x1A00][1].raw  # noqa: B018 - readable
    node.sdo[0x1800][1].raw = 0x80000188
    node.sdo[0x1A00][0].raw = 0
    assert abort_code(lambda: setattr(node.sdo[0x1A00][1], "raw", 0x10000020)) == 0x06040041
    assert abort_code(lambda: setattr(node.sdo[0x1A00][1], "raw", 0x30000020)) == 0x06020000
    node.sdo[0x1400][1].raw = 0x80000208
    node.sdo[0x1600][0].raw = 0
    # statusword is mappable, but not into an RPDO (read-only)
    assert abort_code(lambda: setattr(node.sdo[0x1600][1], "raw", 0x60410010)) == 0x06040041
    for sub, entry in enumerate((0x607A0020, 0x60FF0020, 0x60B10020), 1):
        node.sdo[0x1600][sub].raw = entry
    assert abort_code(lambda: setattr(node.sdo[0x1600][0], "raw", 3)) == 0x06040042  # 96 bits
    node.sdo[0x1600][0].raw = 2
    node.sdo[0x1400][1].raw = 0x208


# ---------------------------------------------------------------------- CiA 402
def test_state_machine_walk_and_quick_stop(bench: Bench) -> None:
    drive, node = bench.add(1, FULL)
    assert drive.state402 == SOD and node.sdo[0x6041].raw & 0x4F == 0x40
    node.sdo[0x6040].raw = 0x07  # switch on from SOD: not allowed
    assert drive.state402 == SOD
    bench.nmt(0x01, 1)
    enable(bench, drive, node, 9)
    node.sdo[0x60FF].raw = 65536 * 4
    bench.sync(300, drive)
    assert drive.velocity > 20.0
    node.sdo[0x6040].raw = 0x0B  # quick stop
    assert drive.state402 == QSA and node.sdo[0x6041].raw & 0x6F == 0x07
    bench.sync(300, drive)
    assert drive.velocity == 0.0 and drive.state402 == SOD  # option code 2
    # option code 6: stay in QUICK STOP ACTIVE, then back to OPERATION ENABLED (16)
    node.sdo[0x605A].raw = 6
    enable(bench, drive, node, 9)
    node.sdo[0x6040].raw = 0x02
    bench.sync(300, drive)
    assert drive.state402 == QSA and drive.statusword & 0x0400
    node.sdo[0x6040].raw = 0x0F
    assert drive.enabled
    node.sdo[0x6040].raw = 0x07  # disable operation (5)
    assert drive.state402 == SO and not drive.enabled
    node.sdo[0x6040].raw = 0x00  # disable voltage (10)
    assert drive.state402 == SOD


def test_base_node402_master_reaches_operation_enabled(bench: Bench) -> None:
    drive, node = bench.add(9, FULL)
    node.state = "READY TO SWITCH ON"
    node.state = "SWITCHED ON"
    node.state = "OPERATION ENABLED"
    assert drive.enabled and node.state == "OPERATION ENABLED"


def test_csp_and_cst_plant(bench: Bench) -> None:
    drive, node = bench.add(10, MINIMAL)
    bench.nmt(0x01, 10)
    enable(bench, drive, node, 8)
    node.sdo[0x607A].raw = 16384  # quarter revolution
    bench.sync(600, drive)
    assert abs(drive.position_counts - 16384) <= 100 and drive.statusword & 0x1400 == 0x1400
    node.sdo[0x6060].raw = 10
    node.sdo[0x6071].raw = 100  # 10 % of 1 N·m
    bench.sync(100, drive)  # 0.1 s at 1 ms (no 0x60C2/0x1006: default period)
    assert drive.torque == pytest.approx(0.1) and node.sdo[0x6077].raw == 100
    assert drive.velocity > 50.0
    assert abort_code(lambda: setattr(node.sdo[0x6060], "raw", 9)) == 0x06090030  # no CSV
    node.sdo[0x6040].raw = 0x07
    bench.sync(600, drive)
    assert drive.velocity == 0.0 and drive.torque == 0.0  # braked to rest, holds


def test_refused_mode_keeps_display(bench: Bench) -> None:
    drive, node = bench.add(11, FULL, refused_modes=frozenset({10}))
    node.sdo[0x6060].raw = 8
    node.sdo[0x6060].raw = 10  # accepted ...
    assert node.sdo[0x6060].raw == 10
    assert node.sdo[0x6061].raw == 8 and drive.mode_display == 8  # ... but not switched
    drive.refuse_mode(9)
    node.sdo[0x6060].raw = 9
    assert drive.mode_display == 8


def test_warning_and_fault_emcy(bench: Bench) -> None:
    drive, node = bench.add(12, FULL)
    bench.nmt(0x01, 12)
    enable(bench, drive, node, 9)
    drive.inject_warning(0x4210)
    assert wait_until(lambda: bool(bench.seen(0x8C)))
    code, reg, _ = struct.unpack("<HB5s", bench.seen(0x8C)[-1])
    assert (code, reg) == (0x4210, 0x09)  # generic + temperature
    assert drive.enabled and node.sdo[0x6041].raw & 0x80 and node.sdo[0x1001].raw == 0x09
    node.sdo[0x60FF].raw = 65536
    bench.sync(50, drive)
    drive.inject_fault(0x2310)
    assert wait_until(lambda: len(bench.seen(0x8C)) == 2)
    code, reg, _ = struct.unpack("<HB5s", bench.seen(0x8C)[-1])
    assert code == 0x2310 and reg & 0x03 == 0x03
    bench.sync(100, drive)
    assert drive.state402 == FAULT and not drive.enabled
    assert node.sdo[0x6041].raw & 0x4F == 0x08 and node.sdo[0x603F].raw == 0x2310
    assert node.sdo[0x1003][0].raw == 2 and node.sdo[0x1003][1].raw == 0x2310
    node.sdo[0x6040].raw = 0x00
    node.sdo[0x6040].raw = 0x80  # fault reset on the rising edge
    assert drive.state402 == SOD
    node.sdo[0x1003][0].raw = 0
    assert node.sdo[0x1003][0].raw == 0


def test_reboot_restores_power_on_defaults(bench: Bench) -> None:
    drive, node = bench.add(13, FULL)
    node.sdo[0x1800][1].raw = 0x8000018D
    node.sdo[0x1A00][0].raw = 1
    node.sdo[0x6060].raw = 9
    bench.nmt(0x01, 13)
    enable(bench, drive, node, 9)
    bench.frames.clear()
    drive.reboot()
    assert wait_until(lambda: bench.seen(0x70D) == [b"\x00"])
    assert drive.nmt_state == "PRE-OPERATIONAL" and drive.state402 == SOD
    assert node.sdo[0x1A00][0].raw == 3 and node.sdo[0x1800][1].raw == 0x18D
    assert node.sdo[0x6061].raw == 0 and drive.boot_count == 2


def test_silent_node(bench: Bench) -> None:
    drive, node = bench.add(14, FULL)
    node.sdo.RESPONSE_TIMEOUT = 0.1
    node.sdo[0x1017].raw = 10
    drive.set_silent(True)
    time.sleep(0.03)
    bench.frames.clear()
    time.sleep(0.05)
    assert not bench.seen(0x70E)
    with pytest.raises(canopen.SdoCommunicationError):
        node.sdo[0x1000].raw  # noqa: B018
    drive.set_silent(False)
    assert wait_until(lambda: bool(bench.seen(0x70E)))


def test_heartbeat_consumer_timeout_faults(bench: Bench) -> None:
    drive, node = bench.add(15, FULL)
    node.sdo[0x1016][1].raw = (0x7F << 16) | 50  # master node 127, 50 ms
    enable(bench, drive, node, 8)
    task = bench.master_net.send_periodic(0x77F, b"\x05", 0.01)
    time.sleep(0.15)
    assert drive.enabled and not drive.heartbeat_consumer_fault
    task.stop()
    assert wait_until(lambda: drive.heartbeat_consumer_fault, 1.0)
    assert wait_until(lambda: drive.state402 == FAULT, 1.0)
    assert wait_until(lambda: any(f[:3] == b"\x30\x81\x11" for f in bench.seen(0x8F)))


def test_sync_interval_statistics(bench: Bench) -> None:
    drive, node = bench.add(16, FULL)
    node.sdo[0x60C2][1].raw = 5  # 5 ms
    node.sdo[0x60C2][2].raw = -3
    assert drive.expected_sync_period == pytest.approx(0.005)
    bench.sync(5, drive, gap=0.005)
    time.sleep(0.03)
    bench.sync(3, drive, gap=0.005)
    assert len(drive.sync_intervals) == 7
    assert drive.sync_interval_min is not None and drive.sync_interval_min >= 0.004
    assert drive.sync_interval_max is not None and drive.sync_interval_max >= 0.03
    assert 1 <= drive.late_sync_count <= 7
    node.sdo[0x60C2][1].raw = 0
    node.sdo[0x1006].raw = 100_000  # falls back to the communication cycle period
    assert drive.expected_sync_period == pytest.approx(0.1) and drive.late_sync_count == 0


def test_sync_counter(bench: Bench) -> None:
    drive, node = bench.add(17, FULL)
    node.sdo[0x1019].raw = 4
    node.sdo[0x1801][6].raw = 3  # TPDO2 starts on SYNC counter 3
    bench.nmt(0x01, 17)
    assert wait_until(lambda: drive.nmt_state == "OPERATIONAL")
    bench.frames.clear()
    for c in (1, 2, 3, 4):
        bench.master_net.send_message(0x080, bytes([c]))
    assert wait_until(lambda: len(drive.sync_counters) == 4)
    assert wait_until(lambda: len(bench.seen(0x291)) == 2 and len(bench.seen(0x191)) == 4)
    bench.master_net.send_message(0x080, b"")
    assert wait_until(lambda: any(c == 0x8240 for c, _ in drive.emcy_log))


def test_several_drives_share_one_network(bench: Bench) -> None:
    drives = [bench.add(n, MINIMAL)[0] for n in (21, 22, 23)]
    bench.nmt(0x01)
    assert wait_until(lambda: all(d.nmt_state == "OPERATIONAL" for d in drives))
    bench.sync(1)
    assert wait_until(lambda: all(bench.seen(0x180 + n) for n in (21, 22, 23)))


# ---------------------------------------------------------------------- cross-process
def test_cross_process_udp_multicast() -> None:
    group, port = "239.74.163.9", 43200 + os.getpid() % 500
    try:
        bus = open_bus("udp_multicast", group, port)
    except (OSError, can.CanError) as exc:
        pytest.skip(f"udp_multicast cannot be opened here: {exc}")
    net: Any = canopen.Network(bus)
    net.connect()
    frames: list[can.Message] = []
    net.notifier.add_listener(frames.append)
    proc = subprocess.Popen(
        # run as a script: importing the tests.reference package would pull in scipy (~3 s)
        [sys.executable, str(Path(__file__).with_name("cia402_drive.py")),
         "--interface", "udp_multicast",
         "--channel", group, "--port", str(port), "--node-ids", "31", "--eds", str(FULL),
         "--duration", "30", "--heartbeat-ms", "50"], cwd=REPO)
    try:
        assert wait_until(lambda: any(m.arbitration_id == 0x71F and m.data == b"\x00"
                                      for m in frames), 15.0), "no boot-up from the other process"
        node = canopen.RemoteNode(31, canopen.import_od(str(FULL), 31))
        net.add_node(node)
        assert node.sdo[0x1000].raw == 0x00020192
        node.nmt.send_command(0x01)
        assert wait_until(lambda: any(m.arbitration_id == 0x71F and m.data == b"\x05"
                                      for m in frames), 2.0)
        net.send_message(0x080, b"")
        assert wait_until(lambda: any(m.arbitration_id == 0x19F for m in frames), 2.0)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(5.0) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        net.disconnect()
