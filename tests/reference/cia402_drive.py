"""Independent CiA 301 / CiA 402 servo-drive model (one axis = one CANopen node).

Written from the CiA 301 (communication) and CiA 402 (drive profile) standards and the EDS
files in ``tests/data/eds``; it shares no code with the project's own simulated drive. The
object dictionary, its SDO server and the EDS import come from ``canopen.LocalNode``; NMT,
heartbeat producer/consumer, SYNC, PDO, EMCY and the CiA 402 state machine are implemented
here over raw python-can frames (``network.subscribe``).

Units: position in encoder counts on the bus (``counts_per_rev`` per motor revolution), rad
in the observation API; velocity counts/s on the bus, rad/s in the API; torque per mille of
the rated torque (0x6076, mN·m) on the bus, N·m in the API; times in s unless named ``_ms``.

Plant: motor inertia J [kg·m²] with viscous damping b [N·m·s/rad], integrated with a fixed
sub-step over each SYNC period. CSP/CSV close a PD loop on the motor side inside the drive,
CST applies the torque directly. Torque acts only in OPERATION ENABLED; otherwise the axis
brakes to rest with the quick-stop deceleration (0x6085) and holds.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import math
import signal
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import can
import canopen
from canopen import SdoAbortedError

NMT_CODES = {"STOPPED": 0x04, "OPERATIONAL": 0x05, "PRE-OPERATIONAL": 0x7F}
ABORT_READ_ONLY = 0x06010002
ABORT_NO_OBJECT = 0x06020000
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_MAP_LENGTH = 0x06040042
ABORT_INCOMPATIBLE = 0x06040043
ABORT_VALUE = 0x06090030
ABORT_DEVICE_STATE = 0x08000022
EMCY_HEARTBEAT = 0x8130
EMCY_PDO_LENGTH = 0x8210
EMCY_SYNC_LENGTH = 0x8240

NRTSO, SOD, RTSO = "NOT READY TO SWITCH ON", "SWITCH ON DISABLED", "READY TO SWITCH ON"
SO, OE, QSA = "SWITCHED ON", "OPERATION ENABLED", "QUICK STOP ACTIVE"
FRA, FAULT = "FAULT REACTION ACTIVE", "FAULT"
#: statusword bits 0-6 per CiA 402 state (bit 4 voltage enabled, bit 5 quick stop = 1 inactive)
STATE_BITS = {NRTSO: 0x00, SOD: 0x40, RTSO: 0x31, SO: 0x33, OE: 0x37, QSA: 0x17,
              FRA: 0x1F, FAULT: 0x08}
MODE_TARGETS = {8: 0x607A, 9: 0x60FF, 10: 0x6071}  # the object each cyclic mode needs
DEFAULT_UDP_GROUP = "239.74.163.2"
DEFAULT_UDP_PORT = 43113


@dataclass(frozen=True)
class DriveConfig:
    """Static configuration of one drive (fallbacks are used where the EDS lacks an object)."""

    node_id: int
    eds: Path
    supported_modes: frozenset[int] = frozenset({8, 9, 10})  # intersected with the EDS objects
    refused_modes: frozenset[int] = frozenset()  # accepted by SDO, 0x6061 keeps the old mode
    rated_torque_mNm: int = 1000  # if 0x6076 is absent, mN·m
    max_torque_permille: int = 3000  # if 0x6072 is absent, per mille of rated torque
    inertia: float = 1e-4  # kg·m² at the motor
    damping: float = 1e-3  # N·m·s/rad
    counts_per_rev: int = 1 << 16  # encoder counts per motor revolution
    quick_stop_decel: int = 2_000_000  # counts/s², if 0x6085 is absent
    bandwidth_hz: float = 30.0  # position-loop bandwidth of the internal PD, Hz
    default_period_s: float = 0.001  # plant step when neither 0x60C2 nor 0x1006 is set, s
    substep_s: float = 0.0002  # integration sub-step, s
    position_window: int = 100  # counts, if 0x6067 is absent (statusword bit 10)
    following_error_window: int = 10_000  # counts, if 0x6065 is absent (statusword bit 13)
    velocity_window: int = 1000  # counts/s (statusword bit 10 in CSV)


@dataclass
class _Pdo:
    """One PDO's communication and mapping parameters as read from the OD."""

    num: int
    cob_id: int
    valid: bool
    trans_type: int
    entries: list[tuple[int, int, int]]  # (index, subindex, bits)
    start_value: int = 0
    count: int = 0
    started: bool = False
    last: bytes | None = None

    @property
    def nbytes(self) -> int:
        return sum(bits for _, _, bits in self.entries) // 8


class Cia402Drive:
    """One CiA 402 servo axis on a shared ``canopen.Network`` (the caller owns the bus)."""

    def __init__(self, network: Any, config: DriveConfig) -> None:
        self.network = network
        self.config = config
        self.node_id = config.node_id
        self.od = canopen.import_od(str(config.eds), config.node_id)
        self.node: Any = cast(Any, canopen.LocalNode(config.node_id, self.od))
        # canopen's own NmtSlave/heartbeat is not used: drop its 0x1017 write hook.
        self.node._write_callbacks.clear()
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        for part in (self.node, self.node.sdo, self.node.emcy):
            part.network = network
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._subs: list[tuple[int, Any]] = []
        self._rpdos: dict[int, _Pdo] = {}
        self._tpdos: list[_Pdo] = []
        self._pending: dict[int, bytes] = {}
        self._dirty = False
        self._silent = False
        self._refused = set(config.refused_modes)
        # observation records (kept across reboot(); see clear_records())
        self.sync_times: list[float] = []
        self.sync_counters: list[int] = []
        self.emcy_log: list[tuple[int, int]] = []
        self.heartbeat_consumer_fault = False
        self.boot_count = 0
        self.tpdo_count = 0
        self.rpdo_count = 0
        # mechanical state (survives resets: the axis does not teleport)
        self.position = 0.0  # rad at the motor
        self.velocity = 0.0  # rad/s at the motor
        self.torque = 0.0  # N·m applied
        self._power_on_state()

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Power on: subscribe, send boot-up, enter PRE-OPERATIONAL, start the timer thread."""
        with self._lock:
            self._subscribe(0x000, self._on_nmt)
            self._subscribe(0x600 + self.node_id, self._on_sdo)
            self._boot()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"drive{self.node_id}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Power off: stop the timer thread and leave the network."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)
        with self._lock:
            for cob, cb in self._subs:
                self._unsubscribe(cob, cb)
            self._subs.clear()

    def reboot(self) -> None:
        """Power cycle: OD power-on defaults, boot-up, PRE-OP, CiA 402 SWITCH ON DISABLED."""
        with self._lock:
            self._silent = False
            self.node.data_store.clear()
            self._power_on_state()
            self._boot()

    def set_silent(self, silent: bool = True) -> None:
        """A dead node: neither answers nor sends anything while silent."""
        with self._lock:
            self._silent = silent

    def refuse_mode(self, mode: int) -> None:
        """Accept later writes of ``mode`` to 0x6060 without switching 0x6061."""
        with self._lock:
            self._refused.add(mode)

    def clear_records(self) -> None:
        """Forget the observation records (SYNC times, EMCY log, heartbeat fault flag)."""
        with self._lock:
            self.sync_times.clear()
            self.sync_counters.clear()
            self.emcy_log.clear()
            self.heartbeat_consumer_fault = False

    def _power_on_state(self) -> None:
        self.nmt_state = "INITIALISING"
        self.state402 = SOD  # NRTSO -> SOD happens automatically (transitions 0 and 1)
        self._mode_display = self._od_default(0x6060, 0, 0)
        self._controlword = 0
        self._fault_code = 0
        self._warning_code = 0
        self._errors: list[int] = []
        self._targets_prev: int | None = None
        self._hb_next = 0.0
        self._hb_seen: dict[int, float] = {}
        self._last_step = time.monotonic()

    def _boot(self) -> None:
        """Send the boot-up message and enter PRE-OPERATIONAL (after any reset)."""
        self.boot_count += 1
        self._send(0x700 + self.node_id, b"\x00")
        self.nmt_state = "PRE-OPERATIONAL"
        self._hb_next = time.monotonic()
        self._hb_seen.clear()
        self._pending.clear()
        self._refresh()

    # ------------------------------------------------------------------ OD helpers
    def _has(self, index: int, sub: int = 0) -> bool:
        if index not in self.od:
            return False
        obj = self.od[index]
        return isinstance(obj, canopen.objectdictionary.ODVariable) or sub in obj

    def _var(self, index: int, sub: int = 0) -> Any:
        obj = self.od[index]
        return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]

    def _od_default(self, index: int, sub: int, fallback: int) -> int:
        return int(self._var(index, sub).default) if self._has(index, sub) else fallback

    def _get(self, index: int, sub: int = 0, fallback: int = 0) -> int:
        """Current OD value (stored value, else EDS default), or ``fallback`` if absent."""
        if not self._has(index, sub):
            return fallback
        var = self._var(index, sub)
        raw = self.node.data_store.get(index, {}).get(sub)  # no read callbacks: no recursion
        if raw is not None:
            return int(var.decode_raw(raw))
        return int(var.value if var.value is not None else var.default or 0)

    def _put(self, index: int, sub: int, value: int) -> None:
        """Store a value without access checks or callbacks (the drive's own writes)."""
        self.node.data_store.setdefault(index, {})[sub] = self._var(index, sub).encode_raw(value)

    # ------------------------------------------------------------------ bus helpers
    def _subscribe(self, cob: int, cb: Any) -> None:
        self.network.subscribe(cob, cb)
        self._subs.append((cob, cb))

    def _unsubscribe(self, cob: int, cb: Any) -> None:
        if cb in self.network.subscribers.get(cob, []):
            self.network.unsubscribe(cob, cb)

    def _send(self, cob: int, data: bytes) -> None:
        if not self._silent:
            self.network.send_message(cob, data)

    # ------------------------------------------------------------------ NMT / SDO
    def _on_nmt(self, can_id: int, data: bytes, timestamp: float) -> None:
        if len(data) < 2 or data[1] not in (0, self.node_id):
            return
        with self._lock:
            if self._silent:
                return
            cmd = data[0]
            if cmd == 0x01:
                self.nmt_state = "OPERATIONAL"
            elif cmd == 0x02:
                self.nmt_state = "STOPPED"
            elif cmd == 0x80:
                self.nmt_state = "PRE-OPERATIONAL"
            elif cmd == 0x81:  # reset node: whole OD to power-on values, application reset
                self.node.data_store.clear()
                self._power_on_state()
                self._boot()
            elif cmd == 0x82:  # reset communication: 0x1000-0x1FFF only
                for index in [i for i in self.node.data_store if 0x1000 <= i <= 0x1FFF]:
                    del self.node.data_store[index]
                self._boot()

    def _on_sdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        with self._lock:
            if self._silent or self.nmt_state not in ("PRE-OPERATIONAL", "OPERATIONAL"):
                return
            self.node.sdo.on_request(can_id, data, timestamp)
            if self._dirty:
                self._refresh()

    def _on_read(self, index: int, subindex: int, od: Any) -> int | None:
        """Live values served to the SDO server and to TPDOs."""
        live: dict[int, Callable[[], int]] = {
            0x6041: lambda: self.statusword, 0x6061: lambda: self._mode_display,
            0x6064: lambda: self.position_counts, 0x606C: lambda: self.velocity_counts,
            0x6077: lambda: self.torque_permille, 0x1001: lambda: self.error_register,
            0x603F: lambda: self._fault_code, 0x6502: lambda: self.supported_modes_mask,
            0x60F4: lambda: self._get(0x607A) - self.position_counts,
        }
        if index == 0x1003:
            if subindex == 0:
                return len(self._errors)
            return self._errors[subindex - 1] if subindex <= len(self._errors) else 0
        get = live.get(index)
        return None if get is None else get()

    def _on_write(self, index: int, subindex: int, od: Any, data: bytes) -> None:
        """Checks and side effects of every OD write (SDO or RPDO); raise to abort."""
        raw = od.decode_raw(bytes(data))
        value = int(raw) if isinstance(raw, int) else 0
        if index == 0x6040:
            self._controlword_written(value)
        elif index == 0x6060:
            if value not in self.supported_modes:
                raise SdoAbortedError(ABORT_VALUE)
            if value not in self._refused:
                self._mode_display = value
                self._targets_prev = None
        elif index == 0x1003 and subindex == 0:
            if value != 0:
                raise SdoAbortedError(ABORT_VALUE)
            self._errors.clear()
        elif 0x1400 <= index <= 0x15FF or 0x1800 <= index <= 0x19FF:
            self._check_comm_write(index, subindex, value)
        elif 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
            self._check_map_write(index, subindex, value)
        elif index in (0x1005, 0x1016):
            self._dirty = True

    def _check_comm_write(self, index: int, subindex: int, value: int) -> None:
        if subindex != 1:
            self._dirty = True
            return
        old = self._get(index, 1)
        if value & 0x20000000:  # 29-bit identifiers are not supported
            raise SdoAbortedError(ABORT_VALUE)
        if not old & 0x80000000 and not value & 0x80000000 and (old ^ value) & 0x7FF:
            raise SdoAbortedError(ABORT_VALUE)  # CAN-ID changed while the PDO exists
        mapping = index + 0x200
        if not value & 0x80000000 and mapping in self.od:
            entries = self._entries(mapping, self._get(mapping, 0))
            if sum(b for _, _, b in entries) > 64:
                raise SdoAbortedError(ABORT_MAP_LENGTH)
        self._dirty = True

    def _check_map_write(self, index: int, subindex: int, value: int) -> None:
        if self._get(index - 0x200, 1) & 0x80000000 == 0:
            raise SdoAbortedError(ABORT_DEVICE_STATE)  # PDO exists: destroy it first
        if subindex == 0:
            if value > 0:
                if not self._has(index, value):
                    raise SdoAbortedError(ABORT_MAP_LENGTH)
                entries = [self._get(index, s) for s in range(1, value + 1)]
                if any(e == 0 for e in entries):
                    raise SdoAbortedError(ABORT_NO_OBJECT)
                if sum(e & 0xFF for e in entries) > 64:
                    raise SdoAbortedError(ABORT_MAP_LENGTH)
            self._dirty = True
            return
        if self._get(index, 0) != 0:
            raise SdoAbortedError(ABORT_DEVICE_STATE)  # sub0 must be 0 while remapping
        if value == 0:
            return
        target, tsub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        if not self._has(target, tsub):
            raise SdoAbortedError(ABORT_NO_OBJECT)
        var = self._var(target, tsub)
        is_rpdo = index < 0x1A00
        if not var.pdo_mappable or (var.writable if is_rpdo else var.readable) is False:
            raise SdoAbortedError(ABORT_NOT_MAPPABLE)
        if bits != len(var) or bits % 8:
            raise SdoAbortedError(ABORT_INCOMPATIBLE)

    # ------------------------------------------------------------------ PDO engine
    def _entries(self, mapping: int, n: int) -> list[tuple[int, int, int]]:
        out = []
        for sub in range(1, n + 1):
            e = self._get(mapping, sub)
            out.append((e >> 16, (e >> 8) & 0xFF, e & 0xFF))
        return out

    def _read_pdo(self, comm: int, num: int) -> _Pdo:
        cob = self._get(comm, 1)
        mapping = comm + 0x200
        entries = self._entries(mapping, self._get(mapping, 0)) if mapping in self.od else []
        return _Pdo(num, cob & 0x7FF, not cob & 0x80000000, self._get(comm, 2, 255), entries,
                    self._get(comm, 6) if self._has(comm, 6) else 0)

    def _refresh(self) -> None:
        """Re-read the PDO/SYNC/heartbeat configuration from the OD and resubscribe."""
        self._dirty = False
        keep = {0x000, 0x600 + self.node_id}
        for cob, cb in [s for s in self._subs if s[0] not in keep]:
            self._unsubscribe(cob, cb)
        self._subs = [s for s in self._subs if s[0] in keep]
        old = {p.num: p for p in self._tpdos}
        self._rpdos = {}
        for i in range(512):
            if 0x1400 + i in self.od:
                pdo = self._read_pdo(0x1400 + i, i + 1)
                if pdo.valid and pdo.entries:
                    self._rpdos[pdo.cob_id] = pdo
                    self._subscribe(pdo.cob_id, self._on_rpdo)
        self._tpdos = [self._read_pdo(0x1800 + i, i + 1) for i in range(512)
                       if 0x1800 + i in self.od]
        for pdo in self._tpdos:  # keep the transmit counters of unchanged PDOs
            prev = old.get(pdo.num)
            if prev is not None and (prev.cob_id, prev.entries) == (pdo.cob_id, pdo.entries):
                pdo.count, pdo.started, pdo.last = prev.count, prev.started, prev.last
        self._subscribe(self._get(0x1005, 0, 0x80) & 0x7FF, self._on_sync)
        for producer in self._consumers():
            self._subscribe(0x700 + producer, self._on_heartbeat)

    def _consumers(self) -> dict[int, float]:
        """Heartbeat consumer entries of 0x1016: producer node-id -> timeout [s]."""
        out: dict[int, float] = {}
        if 0x1016 in self.od:
            for sub in range(1, self._get(0x1016, 0) + 1):
                e = self._get(0x1016, sub)
                if e & 0xFFFF and 0 < (e >> 16) & 0xFF < 128:
                    out[(e >> 16) & 0xFF] = (e & 0xFFFF) / 1000.0
        return out

    def _on_rpdo(self, can_id: int, data: bytes, timestamp: float) -> None:
        with self._lock:
            pdo = self._rpdos.get(can_id)
            if self._silent or self.nmt_state != "OPERATIONAL" or pdo is None:
                return
            if len(data) < pdo.nbytes:
                self._emcy(EMCY_PDO_LENGTH)
                return
            self.rpdo_count += 1
            if pdo.trans_type <= 240:
                self._pending[can_id] = bytes(data)  # synchronous: actuate at the next SYNC
            else:
                self._apply_rpdo(pdo, bytes(data))

    def _apply_rpdo(self, pdo: _Pdo, data: bytes) -> None:
        offset = 0
        for index, sub, bits in pdo.entries:
            chunk = data[offset:offset + bits // 8]
            offset += bits // 8
            with contextlib.suppress(SdoAbortedError):  # e.g. an unsupported mode: not taken
                self.node.set_data(index, sub, chunk)

    def _tpdo_data(self, pdo: _Pdo) -> bytes:
        return b"".join(self.node.get_data(i, s)[:bits // 8] for i, s, bits in pdo.entries)

    def _transmit(self, sync: bool, counter: int | None) -> None:
        for pdo in self._tpdos:
            if not pdo.valid or not pdo.entries:
                continue
            data = self._tpdo_data(pdo)
            if sync and 1 <= pdo.trans_type <= 240:
                if not pdo.started:
                    pdo.started = not pdo.start_value or counter is None \
                        or counter == pdo.start_value
                    pdo.count = pdo.trans_type - 1 if pdo.started else 0
                if not pdo.started:
                    continue
                pdo.count += 1
                if pdo.count < pdo.trans_type:
                    continue
                pdo.count = 0
            elif not ((sync and pdo.trans_type == 0) or pdo.trans_type >= 254) \
                    or data == pdo.last:
                continue  # acyclic and event-driven PDOs only go out on change
            pdo.last = data
            self.tpdo_count += 1
            self._send(pdo.cob_id, data)

    # ------------------------------------------------------------------ SYNC
    @property
    def expected_sync_period(self) -> float | None:
        """0x60C2 (value·10^index s) if set, else 0x1006 (µs) if set, else None; s."""
        if self._has(0x60C2, 1) and self._get(0x60C2, 1) > 0:
            return self._get(0x60C2, 1) * 10.0 ** self._get(0x60C2, 2, -3)
        if self._get(0x1006) > 0:
            return self._get(0x1006) * 1e-6
        return None

    def _on_sync(self, can_id: int, data: bytes, timestamp: float) -> None:
        # The frame's own time stamp (python-can's: the kernel's receive time on
        # SocketCAN, the send time on virtual and udp_multicast), as a drive's CAN
        # controller stamps a frame; when this callback runs depends on this process's
        # threads, which a real drive does not have.
        now = timestamp if timestamp else time.time()
        with self._lock:
            if self._silent or self.nmt_state not in ("PRE-OPERATIONAL", "OPERATIONAL"):
                return
            self.sync_times.append(now)
            counter: int | None = None
            if self._get(0x1019) > 1:
                if len(data) != 1:
                    self._emcy(EMCY_SYNC_LENGTH)
                else:
                    counter = data[0]
                    self.sync_counters.append(counter)
            self._step(self.expected_sync_period or self.config.default_period_s)
            if self.nmt_state == "OPERATIONAL":
                self._transmit(True, counter)
                pending, self._pending = self._pending, {}
                for cob, payload in pending.items():
                    if cob in self._rpdos:
                        self._apply_rpdo(self._rpdos[cob], payload)

    @property
    def sync_intervals(self) -> list[float]:
        """Intervals between consecutive SYNC frames by their time stamps, s."""
        t = self.sync_times
        return [b - a for a, b in itertools.pairwise(t)]

    @property
    def sync_interval_min(self) -> float | None:
        return min(self.sync_intervals, default=None)

    @property
    def sync_interval_max(self) -> float | None:
        return max(self.sync_intervals, default=None)

    @property
    def late_sync_count(self) -> int:
        """SYNC intervals longer than 1.5 × the expected period (0 if none is configured)."""
        period = self.expected_sync_period
        return 0 if period is None else sum(1 for d in self.sync_intervals if d > 1.5 * period)

    # ------------------------------------------------------------------ CiA 402
    @property
    def supported_modes(self) -> frozenset[int]:
        return frozenset(m for m in self.config.supported_modes
                         if m not in MODE_TARGETS or MODE_TARGETS[m] in self.od)

    @property
    def supported_modes_mask(self) -> int:
        """0x6502: bit m-1 for mode m (bit 7 CSP, bit 8 CSV, bit 9 CST)."""
        return sum(1 << (m - 1) for m in self.supported_modes if m > 0)

    @property
    def quick_stop_option(self) -> int:
        return self._get(0x605A, 0, 2)

    def _controlword_written(self, cw: int) -> None:
        prev, self._controlword = self._controlword, cw
        s = self.state402
        if s == FAULT:
            if cw & 0x80 and not prev & 0x80:  # transition 15 on the 0->1 edge of bit 7
                self._fault_code = 0
                self._put_if(0x603F, 0)
                self.state402 = SOD
                self._emcy(0x0000)
            return
        if not cw & 0x02:
            cmd = "disable voltage"
        elif not cw & 0x04:
            cmd = "quick stop"
        elif not cw & 0x01:
            cmd = "shutdown"
        else:
            cmd = "enable operation" if cw & 0x08 else "switch on"
        new = {
            (SOD, "shutdown"): RTSO,  # 2
            (RTSO, "switch on"): SO,  # 3
            (RTSO, "enable operation"): OE,  # 3 + 4
            (RTSO, "disable voltage"): SOD, (RTSO, "quick stop"): SOD,  # 7
            (SO, "enable operation"): OE,  # 4
            (SO, "shutdown"): RTSO,  # 6
            (SO, "disable voltage"): SOD, (SO, "quick stop"): SOD,  # 10
            (OE, "switch on"): SO,  # 5
            (OE, "shutdown"): RTSO,  # 8
            (OE, "disable voltage"): SOD,  # 9
            (OE, "quick stop"): QSA,  # 11
            (QSA, "disable voltage"): SOD,  # 12
        }.get((s, cmd))
        if s == QSA and cmd == "enable operation" and 5 <= self.quick_stop_option <= 8:
            new = OE  # 16
        if new == QSA and self.quick_stop_option == 0:
            new = SOD  # option 0: disable drive function immediately
        if new is not None:
            if new == OE:
                self._targets_prev = None
            self.state402 = new
            self._transmit(False, None)

    def _put_if(self, index: int, value: int) -> None:
        if self._has(index):
            self._put(index, 0, value)

    @property
    def statusword(self) -> int:
        """0x6041 built from the state and the axis (bit 9 remote always set)."""
        sw = STATE_BITS[self.state402] | 0x0200
        if self._warning_code:
            sw |= 0x0080
        mode = self._mode_display
        if self.state402 == OE and mode in MODE_TARGETS:
            sw |= 0x1000  # drive follows the command value
            err = abs(self._get(0x607A) - self.position_counts)
            if mode == 8:
                if err <= self._get(0x6067, 0, self.config.position_window):
                    sw |= 0x0400
                if err > self._get(0x6065, 0, self.config.following_error_window):
                    sw |= 0x2000
            elif mode == 9:
                if abs(self._get(0x60FF) - self.velocity_counts) <= self.config.velocity_window:
                    sw |= 0x0400
            else:
                sw |= 0x0400
            if abs(self.torque) >= self._torque_limit * 0.999:
                sw |= 0x0800  # internal limit active
        elif self.state402 == QSA and self.velocity == 0.0:
            sw |= 0x0400
        return sw

    @property
    def enabled(self) -> bool:
        return self.state402 == OE

    @property
    def mode_display(self) -> int:
        return self._mode_display

    @property
    def faulted(self) -> bool:
        return self.state402 in (FRA, FAULT)

    # ------------------------------------------------------------------ faults / EMCY
    @property
    def error_register(self) -> int:
        """0x1001: bit 0 generic plus the class bit of each active error code."""
        reg = 0
        for code in (self._fault_code, self._warning_code):
            if code:
                reg |= 0x01 | {0x2: 0x02, 0x3: 0x04, 0x4: 0x08, 0x8: 0x10}.get(code >> 12, 0x80)
        return reg

    def _emcy(self, code: int, vendor: bytes = b"\x00" * 5) -> None:
        if code:
            limit = len(self.od[0x1003]) - 1 if 0x1003 in self.od else 0
            self._errors = [code, *self._errors][:limit]
        cob = self._get(0x1014, 0, 0x80 + self.node_id)
        self.emcy_log.append((code, self.error_register))
        if not cob & 0x80000000:
            self._send(cob & 0x7FF, struct.pack("<HB5s", code, self.error_register, vendor))

    def _fault(self, code: int) -> None:
        self._fault_code = code
        self._put_if(0x603F, code)
        if self.state402 not in (FRA, FAULT):
            self.state402 = FRA if self.velocity else FAULT  # 13 (and 14 when at rest)
        self._emcy(code)
        self._transmit(False, None)

    def inject_fault(self, code: int = 0x2310) -> None:
        """Trip the drive: FAULT REACTION ACTIVE -> FAULT, EMCY with ``code``."""
        with self._lock:
            self._fault(code)

    def inject_warning(self, code: int = 0x4210) -> None:
        """EMCY with the warning's error-register bits, statusword bit 7; stays enabled."""
        with self._lock:
            self._warning_code = code
            self._emcy(code)

    def clear_warning(self) -> None:
        """Warning gone: EMCY 0x0000 (error reset) with the remaining error register."""
        with self._lock:
            self._warning_code = 0
            self._emcy(0x0000)

    # ------------------------------------------------------------------ plant
    @property
    def _rated(self) -> float:
        """Rated torque, N·m."""
        return self._get(0x6076, 0, self.config.rated_torque_mNm) / 1000.0

    @property
    def _torque_limit(self) -> float:
        return self._get(0x6072, 0, self.config.max_torque_permille) / 1000.0 * self._rated

    @property
    def _rad_per_count(self) -> float:
        return 2.0 * math.pi / self.config.counts_per_rev

    @property
    def position_counts(self) -> int:
        c = round(self.position / self._rad_per_count)
        return (c + 2**31) % 2**32 - 2**31

    @property
    def velocity_counts(self) -> int:
        return max(-(2**31), min(2**31 - 1, round(self.velocity / self._rad_per_count)))

    @property
    def torque_permille(self) -> int:
        return max(-32768, min(32767, round(self.torque / self._rated * 1000.0)))

    def _step(self, period: float) -> None:
        """Advance the axis by one SYNC period [s] with a fixed sub-step."""
        cfg, k = self.config, self._rad_per_count
        self._last_step = time.monotonic()
        n = max(1, math.ceil(period / cfg.substep_s))
        h = period / n
        wn = 2.0 * math.pi * cfg.bandwidth_hz
        kp, kd = cfg.inertia * wn * wn, 2.0 * cfg.inertia * wn
        mode, tlim = self._mode_display, self._torque_limit
        target = self._get(0x607A)
        prev = self._targets_prev if self._targets_prev is not None else target
        self._targets_prev = target
        v_off = self._get(0x60B1) * k
        t_off = self._get(0x60B2) / 1000.0 * self._rated
        decel = self._get(0x6085, 0, cfg.quick_stop_decel) * k
        drive = self.state402 == OE and mode in MODE_TARGETS
        for i in range(n):
            if drive:
                if mode == 8:
                    ref = (prev + (target - prev) * (i + 1) / n) * k
                    v_ref = (target - prev) * k / period + v_off
                    tau = kp * (ref - self.position) + kd * (v_ref - self.velocity)
                    tau += cfg.damping * v_ref
                elif mode == 9:
                    v_ref = self._get(0x60FF) * k + v_off
                    tau = 4.0 * kd * (v_ref - self.velocity) + cfg.damping * v_ref
                else:
                    tau = self._get(0x6071) / 1000.0 * self._rated
                tau = max(-tlim, min(tlim, tau + t_off))
                self.torque = tau
                self.velocity += (tau - cfg.damping * self.velocity) / cfg.inertia * h
            else:  # brake to rest with the quick-stop deceleration, then hold
                dv = min(abs(self.velocity), decel * h)
                self.torque = -math.copysign(dv / h * cfg.inertia, self.velocity) if dv else 0.0
                self.velocity -= math.copysign(dv, self.velocity)
            self.position += self.velocity * h
        if not drive:
            self._after_stop()

    def _after_stop(self) -> None:
        """Automatic transitions once the axis has come to rest (14, 12)."""
        if self.velocity != 0.0:
            return
        self.torque = 0.0
        if self.state402 == FRA:
            self.state402 = FAULT
        elif self.state402 == QSA and self.quick_stop_option <= 4:
            self.state402 = SOD

    # ------------------------------------------------------------------ heartbeat / timer
    def _on_heartbeat(self, can_id: int, data: bytes, timestamp: float) -> None:
        with self._lock:
            if not self._silent:
                self._hb_seen[can_id - 0x700] = time.monotonic()

    def _run(self) -> None:
        while not self._stop.wait(0.002):
            with self._lock:
                if self._silent or self.nmt_state == "INITIALISING":
                    continue
                now = time.monotonic()
                period_ms = self._get(0x1017, 0, 0)
                if period_ms and now >= self._hb_next:
                    self._send(0x700 + self.node_id, bytes([NMT_CODES[self.nmt_state]]))
                    self._hb_next = max(self._hb_next + period_ms / 1000.0, now)
                for producer, timeout in self._consumers().items():
                    seen = self._hb_seen.get(producer)
                    if seen is not None and now - seen > timeout:
                        del self._hb_seen[producer]  # re-armed by the next heartbeat
                        self.heartbeat_consumer_fault = True
                        self._fault(EMCY_HEARTBEAT)
                if self.state402 != OE and now - self._last_step > 0.05:
                    self._step(min(now - self._last_step, 0.05))  # no SYNC: keep braking


# ---------------------------------------------------------------------- cross-process
def open_bus(interface: str, channel: str, port: int = DEFAULT_UDP_PORT,
             loopback: bool = True) -> Any:
    """Open a python-can bus; an IPv4 ``udp_multicast`` group is pinned to 127.0.0.1.

    python-can joins the group on the default-route interface, so without pinning the
    frames would leave the machine (TTL 1, onto the LAN). Pinning sets IP_MULTICAST_IF and
    the membership to the loopback address on python-can's (private) socket; every
    participant must be pinned the same way.
    """
    if interface != "udp_multicast":
        return can.Bus(interface=interface, channel=channel)
    bus: Any = can.Bus(interface="udp_multicast", channel=channel, port=port)
    if loopback and ":" not in channel:
        pin_group_to_loopback(bus._multicast._socket, channel)
    return bus


def pin_group_to_loopback(sock: socket.socket, group: str) -> None:
    """Move an IPv4 multicast socket's membership of ``group`` and its sends to 127.0.0.1."""
    membership = socket.inet_aton(group)
    any_if = struct.pack("@I", socket.INADDR_ANY)
    lo = socket.inet_aton("127.0.0.1")
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_DROP_MEMBERSHIP, membership + any_if)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership + lo)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, lo)


def serve(interface: str, channel: str, node_ids: Iterable[int], eds: Path,
          duration_s: float, port: int = DEFAULT_UDP_PORT, heartbeat_ms: int = 0,
          refused_modes: frozenset[int] = frozenset()) -> list[Cia402Drive]:
    """Run drives for ``duration_s`` s (or until SIGTERM/SIGINT) and return them stopped."""
    bus = open_bus(interface, channel, port)
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = 0.05  # s; bounds the shutdown time of the receive thread
    network.connect()
    drives = [Cia402Drive(network, DriveConfig(node_id=n, eds=eds, refused_modes=refused_modes))
              for n in node_ids]
    done = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: done.set())
    try:
        for d in drives:
            if heartbeat_ms:
                d._put(0x1017, 0, heartbeat_ms)
            d.start()
        done.wait(duration_s)
    finally:
        for d in drives:
            d.stop()
        network.disconnect()
    return drives


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run reference CiA 402 drives on a CAN bus.")
    parser.add_argument("--interface", default="udp_multicast")
    parser.add_argument("--channel", default=DEFAULT_UDP_GROUP)
    parser.add_argument("--port", type=int, default=DEFAULT_UDP_PORT)
    parser.add_argument("--node-ids", type=int, nargs="+", default=[1])
    parser.add_argument("--eds", type=Path,
                        default=Path(__file__).parents[1] / "data" / "eds" / "full_drive.eds")
    parser.add_argument("--duration", type=float, default=10.0, help="s")
    parser.add_argument("--heartbeat-ms", type=int, default=0)
    args = parser.parse_args(argv)
    serve(args.interface, args.channel, args.node_ids, args.eds, args.duration, args.port,
          args.heartbeat_ms)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
