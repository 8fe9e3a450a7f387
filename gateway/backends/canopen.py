"""``canopen``: CiA 402 servo drives over any python-can interface, one node per joint.

The drives are configured from their description, not from assumptions about them.
Set-up (over SDO, each step with a timeout) reads and writes what the user's EDS/DCF
describes, and asks the drive where the EDS is silent:

* mandatory: device type 0x1000 (profile 402), controlword/statusword, 0x6060/0x6061,
  position actual value and the mode's target; absent ones are errors that name the
  node and the object (velocity actual 0x606C is used where the drive maps it, else
  the velocity is the position's difference over the SYNC period);
* optional, used when present and skipped (logged) when absent: unit checks (0x6076,
  0x608F, 0x6091, 0x607E), quick stop option 0x605A, the SYNC counter 0x1019 (only with
  ``sync_counter > 0``), interpolation time period 0x60C2, velocity/torque offsets
  0x60B1/0x60B2 (only where mappable), supported modes 0x6502 (checked), heartbeat
  consumer 0x1016 (the gateway's own heartbeat);
* PDOs (:mod:`armcosim.gateway.can.pdo`): written by the CiA 301 procedure and read
  back, or, where the mapping is static (read-only in the EDS, or refused as read-only
  by the drive), read from the drive; frames are decoded from what was read back, so
  COB-IDs and lengths never come from constants;
* before enabling: 0x6061 must show the mode written to 0x6060.

The cyclic path has no SDO in it: setpoints are packed with pre-built codecs into
pre-built RPDO frames; ``advance`` sends SYNC on absolute deadlines (a late cycle skips
the missed slots: SYNC intervals are never shorter than the period) and waits, with a
timeout, for every axis's synchronous TPDOs of that cycle.

Faults (feedback watchdog, heartbeat loss, a boot-up or any NMT state change, an EMCY by
the ``emcy`` policy, a drive in FAULT or out of OPERATION ENABLED, a mode display that
changed, implausible feedback, unknown or malformed frames, error frames, failed sends)
latch the backend: every axis is stopped by a path that works in its NMT state (the
controlword RPDO when OPERATIONAL, otherwise the controlword by SDO and, failing that,
NMT stop) and each stop is confirmed from that drive's statusword. Only
:meth:`CanopenBackend.fault_reset` clears the latch; it runs the whole set-up again
(NMT, configuration, PDOs) before re-enabling. Receive callbacks never raise.

The simulated drives are a backend of their own, ``canopen-sim``
(:mod:`armcosim.gateway.backends.canopen_sim`): ``canopen`` always needs a bus.
"""

from __future__ import annotations

import collections
import logging
import math
import struct
import threading
import time
from array import array
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path
from typing import Any, cast

import can
import canopen
import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from ..can.busload import BusLoad, check_bus_load, cia402_layout
from ..can.faults import FaultInjectingBus
from ..can.frames import fast_message
from ..can.listener import SafeListener, SharedReceive
from ..can.pdo import (
    ABORT_READ_ONLY,
    ObjectMissingError,
    Pdo,
    SdoPort,
    describe,
    disable_pdo,
    entry_for,
    find,
    mappable,
    obj,
    read_pdos,
    static_mapping,
    write_pdo,
)
from ..can.realtime import RealtimeSession, collect_young, wait_until
from ..can.trace import TracingBus
from ..can.udp_echo import DatagramBatch, drop_frames
from ..drives import cia402 as c
from ..drives.cia402 import State
from ..drives.eds import load_od
from ..errors import (
    BackendInitError,
    BackendIOError,
    BackendNotAvailableError,
    BackendTimeoutError,
    ConfigError,
)
from ..events import Event
from .base import ArmBackend
from .canopen_config import (
    KEY,
    CanopenConfig,
)

log = logging.getLogger("armcosim.backends.canopen")

INTERPOLATION_PERIOD = 0x60C2
HEARTBEAT_CONSUMER = 0x1016
COB_ID_EMCY = 0x1014
SYNC_COB = 0x80
NMT_OPERATIONAL = 5
NMT_NAMES = {0: "BOOT-UP", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}

#: a SYNC at most this many periods late goes out late, in its slot; later, the cycle
#: skips to the next slot (1.5 T between two SYNCs is where the drives count a miss)
LATE_SYNC_MAX = 0.5
#: the time before a SYNC's busy wait, in periods, that a young collection may use
GC_SLACK = 0.2
#: the target each mode needs, and the offset sent with it where the drive maps it
_TARGET = {"cst": c.TARGET_TORQUE, "csv": c.TARGET_VELOCITY, "csp": c.TARGET_POSITION}
_OFFSET = {"cst": None, "csv": c.TORQUE_OFFSET, "csp": c.VELOCITY_OFFSET}
_FEEDBACK = (c.POSITION_ACTUAL, c.VELOCITY_ACTUAL, c.STATUSWORD)
#: default frame sizes of the layout the gateway writes, for the bus-load check
_RPDO_BYTES = {"cst": 2, "csv": 6, "csp": 8}
_TPDO_BYTES, _STATUS_BYTES = 8, 3
#: states that confirm a stop: anything but OPERATION ENABLED (and an unknown pattern)
_CONFIRMED = frozenset({State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, State.FAULT,
                        State.FAULT_REACTION_ACTIVE, State.READY_TO_SWITCH_ON,
                        State.SWITCHED_ON})


class CanopenBackend(ArmBackend):
    """Six CiA 402 drives on a CAN bus (see the module docstring).

    Parameters
    ----------
    spec, period, t0:
        See :class:`ArmBackend`; ``period`` is the SYNC period, s.
    q0, qd0:
        Where the run expects the arm to start: the measured position must be
        within ``q0_tolerance`` of ``q0``.
    config:
        The options, checked and grouped: a
        :class:`~armcosim.gateway.backends.canopen_config.CanopenConfig`.
    **options:
        Or the same options flat, as a RUN.toml's ``[backend_options]`` gives them
        (``interface``, ``channel``, ``bitrate``, ``node_ids``, ``mode``, ``eds``,
        ``axes``, ``heartbeat_period``, ...): see
        :mod:`~armcosim.gateway.backends.canopen_config` for each group and its
        defaults. ``interface`` None uses python-can's configuration, and is an error
        if it names none (simulated drives are the ``canopen-sim`` backend).
    """

    name = "canopen"
    modes = frozenset({"torque", "position"})

    def __init__(
        self,
        spec: RobotSpec,
        *,
        period: float,
        t0: float = 0.0,
        q0: ArrayLike | None = None,
        qd0: ArrayLike | None = None,
        config: CanopenConfig | None = None,
        **options: Any,
    ) -> None:
        super().__init__(spec, period=period, t0=t0)
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._shared_rx: SharedReceive | None = None
        self._realtime: RealtimeSession | None = None
        self._heartbeat: _HeartbeatProducer | None = None
        # ---- options: every one checked before anything is opened
        if config is None:
            config = CanopenConfig.from_options(spec, self.period, options)
        elif options:
            raise ConfigError(f"{KEY}: give either config or the options "
                              f"({', '.join(options)}), not both")
        self.config = config
        self.bus_config, self.cia402 = config.bus, config.cia402
        self.watchdog, self.pacing = config.watchdog, config.pacing
        mode, bus, wd = self.mode, config.bus, config.watchdog
        self.units = self.cia402.units
        self._speed = np.array(wd.plausible_speed)
        q_expect = spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        if q_expect.shape != (N_JOINTS,) or not np.all(np.isfinite(q_expect)):
            raise ConfigError(f"q0 = {q0!r}: expected {N_JOINTS} finite numbers")
        # ---- bus load of the layout the gateway writes
        self.bus_load: BusLoad | None = None
        if bus.bitrate is not None:
            layout = cia402_layout(
                N_JOINTS, rpdo_bytes=_RPDO_BYTES[mode], tpdo_bytes=_TPDO_BYTES,
                sync_bytes=1 if self.cia402.sync_counter else 0,
                heartbeat_period=wd.heartbeat_period or None,
                event_pdos=[(_STATUS_BYTES, 10.0)])
            self.bus_load = check_bus_load(layout, 1.0 / self.period, bitrate=bus.bitrate,
                                           data_bitrate=bus.data_bitrate, fd=bus.fd)
        # ---- state of the cyclic path
        n = N_JOINTS
        self._lock = threading.Lock()
        self._fresh = threading.Event()
        self._cycle = 0
        self._pending = 0
        self._pos_raw = [0] * n
        self._vel_raw = [0] * n
        self._stamp = [-1] * n
        self._got = [0] * n
        self._sw = [c.STATUSWORD_OF[State.SWITCH_ON_DISABLED]] * n
        self._mode_disp = [c.MODES[mode]] * n
        self._hb_time = [0.0] * n
        self._hb_state = [-1] * n
        self._hb_lost = [False] * n
        self._last_emcy = [""] * n  # the latest EMCY of each node, named by its stop
        # per axis: the age, in periods, of the newest feedback taken (0: this cycle's),
        # and the cycle that feedback answered (its stamp when it was taken)
        self._miss = [0] * n
        self._taken = [0] * n
        self._q_meas = np.zeros(n)
        self._qd_meas = np.zeros(n)
        self._pos_buf = np.zeros(n)
        self._vel_buf = np.zeros(n)
        self._faults_in: collections.deque[tuple[str, int, float, float, str]] = \
            collections.deque()
        self._events: list[Event] = []
        self.events_log: list[Event] = []
        self._fault = ""
        self._fault_k = -1
        self._qs_confirmed = True
        self._stopped = [True] * n  # each axis's stop confirmed from its statusword
        self._stop_tries = [0] * n
        self._unconfirmed: set[int] = set()  # nodes reported as not confirming a stop
        self._monitoring = False
        self._warned_ids: set[int] = set()
        self._wall0: float | None = None
        self._in_advance = False
        self._send_timeout = max(self.period, 1e-3)  # s: a full transmit queue is an error
        self._n_sync = 0
        self._counter = 0
        self.stats: dict[str, int] = dict.fromkeys(
            ("sync", "rx", "tpdo", "tpdo_extra", "feedback_missed", "feedback_late",
             "cycles_incomplete", "drained",
             "missed_deadlines", "skipped_slots", "unknown", "echoed", "malformed",
             "error_frames", "emcy", "send_errors", "callback_errors",
             "quick_stops"), 0)
        self._realtime = RealtimeSession(switch_interval=self.pacing.switch_interval,
                                         cpu_latency=self.pacing.cpu_latency) \
            if self.pacing.realtime else None
        self._timing_cap = self.pacing.timing_capacity
        self._sync_times = np.zeros(self._timing_cap)
        self._latency = np.zeros(self._timing_cap)
        self._n_timed = 0
        self._sync_log = array("d")  # perf_counter of every SYNC sent while enabled
        self.fault_bus: FaultInjectingBus | None = None
        #: own frames dropped by the bus's socket (udp_multicast), not in Python
        self.echo_filter = False
        #: what set-up found per node: objects used, skipped, the PDO layout (for run.json)
        self.configuration: dict[int, dict[str, Any]] = {}
        self._rpdos: list[list[Pdo]] = [[] for _ in range(n)]
        self._tpdos: list[list[Pdo]] = [[] for _ in range(n)]
        self._eds, self._dcf = self.cia402.eds, self.cia402.dcf
        self._tpdo_decode: dict[int, tuple[int, struct.Struct, tuple[int, ...], bool]] = {}
        self._hb_ids = {0x700 + nid: j for j, nid in enumerate(self.node_ids)}
        self._emcy_ids = {0x80 + nid: j for j, nid in enumerate(self.node_ids)}
        self._sdo_ids = {0x580 + nid for nid in self.node_ids}
        # COB-IDs only the master sends (NMT, SYNC, its heartbeat, SDO requests, and the
        # RPDOs once mapped): a bus that echoes our own frames back (udp_multicast does,
        # python-can cannot turn it off) must not make them "unknown frames".
        self._own_ids = {0x000, SYNC_COB, 0x700 + self.watchdog.master_node_id,
                         *(0x600 + nid for nid in self.node_ids)}
        self._sync_msg = fast_message(SYNC_COB, bytes(1 if self.cia402.sync_counter else 0))
        self._cyclic: list[tuple[can.Message, struct.Struct, tuple[int, ...], int]] = []
        self._rpdo_batch: DatagramBatch | None = None
        self._cw_msgs: list[list[tuple[can.Message, struct.Struct, tuple[int, ...]]]] = \
            [[] for _ in range(n)]
        self._values: list[dict[int, int]] = [{} for _ in range(n)]
        self._target = _TARGET[mode]
        self._offset: int | None = None
        self._need = [0] * n  # synchronous feedback TPDOs per node and cycle
        self._vel_diff: list[int] = []  # nodes without velocity feedback: from positions
        self._pos_prev = [0.0] * n
        self._n_need = 0
        self.ports: list[SdoPort] = []
        # ---- open everything; undo on failure
        try:
            self._bus = self._open_bus(bus.interface, bus.channel, bus.bitrate, bus.options,
                                       bus.trace)
            if bus.faults is not None:
                self.fault_bus = FaultInjectingBus(self._bus, bus.faults, seed=bus.fault_seed)
                self._bus = self.fault_bus
            self.network = canopen.Network(self._bus)
            self.nodes: list[Any] = []  # canopen.RemoteNode (partly untyped)
            for nid in self.node_ids:
                node = canopen.RemoteNode(nid, load_od(self._dcf or self._eds, nid))
                self.network.add_node(node)
                self.nodes.append(node)
            self.ports = [SdoPort(node, self.watchdog.sdo_timeout) for node in self.nodes]
            # on a bus with a descriptor the cycle can take waiting frames itself (collect)
            self._shared_rx = SharedReceive.of(self._bus)
            rx = self._shared_rx
            self._listener = SafeListener(self._on_frame, self._on_receive_problem,
                                          after=rx.done if rx is not None else None)
            # (SharedReceive is not a BusABC: the Notifier only calls its recv)
            self._notifier = can.Notifier(cast(can.BusABC, rx) if rx is not None else self._bus,
                                          [self._listener], timeout=0.1)
            self.network.notifier = self._notifier
            if self.watchdog.master_heartbeat:
                self._heartbeat = _HeartbeatProducer(self, self.watchdog.master_heartbeat)
            self._setup()
            self._check_start(q_expect)
        except Exception:
            self._release()
            raise

    @property
    def mode(self) -> str:
        """The CiA 402 mode of operation: ``cst``, ``csv`` or ``csp``."""
        return self.cia402.mode

    @property
    def node_ids(self) -> tuple[int, ...]:
        """Node id of each joint's drive, joint 1 first."""
        return self.cia402.node_ids

    @property
    def pace(self) -> bool:
        """SYNC on wall-clock deadlines (else as fast as the loop cycles)."""
        return self.pacing.pace

    # ---- set-up
    def _open_bus(self, interface: str | None, channel: Any, bitrate: int | None,
                  bus_options: Mapping[str, Any] | None,
                  trace: str | Path | None) -> can.BusABC:
        kwargs = dict(bus_options or {})
        if bitrate is not None:
            kwargs["bitrate"] = bitrate
        try:
            bus = can.Bus(interface=interface, channel=channel, **kwargs)
        except (can.CanError, ValueError, OSError, ImportError, NotImplementedError) as err:
            raise BackendInitError(f"{KEY}.interface = {interface!r}, channel = {channel!r}: "
                                   f"cannot open the CAN bus: {err}") from err
        return TracingBus(bus, trace) if trace is not None else bus

    def _sdo_read(self, j: int, index: int, sub: int = 0) -> int:
        return self.ports[j].read(index, sub)

    def _sdo_write(self, j: int, index: int, value: int, sub: int = 0) -> None:
        self.ports[j].write(index, sub, value)

    def _fault_cause(self, j: int) -> str:
        """What node ``j`` says of its fault: 0x603F (optional in CiA 402, so a drive
        without it gives none) and the last EMCY it sent, for a refusal's message."""
        parts = []
        code = self.ports[j].try_read(c.ERROR_CODE)
        if code:
            parts.append(f"error code 0x{code:04X} ({c.emcy_text(code)})")
        if self._last_emcy[j]:
            parts.append(f"last {self._last_emcy[j]}")
        return ", " + ", ".join(parts) if parts else ""

    def _nmt(self, j: int, command: int) -> None:
        try:
            self.nodes[j].nmt.send_command(command)
        except can.CanError as err:
            raise BackendIOError(f"node {self.node_ids[j]}: NMT command 0x{command:02X}: "
                                 f"{err}") from err

    def _note(self, j: int, kind: str, text: str) -> None:
        """Record what set-up used or skipped on node ``j`` (run.json, the log)."""
        self.configuration.setdefault(self.node_ids[j], {}).setdefault(kind, []).append(text)
        log.info("canopen: node %d: %s: %s", self.node_ids[j], kind, text)

    def _setup(self) -> None:
        """The whole set-up: every node configured and mapped, NMT start, OPERATIONAL.

        Run at start and again by :meth:`fault_reset` (a drive that rebooted has lost
        its configuration and mapping).
        """
        self._monitoring = False
        with self._lock:
            self._tpdo_decode = {}
        self.configuration = {}
        for j in range(N_JOINTS):
            self._nmt(j, 0x80)  # PRE-OPERATIONAL: PDOs off while they are mapped
        for j in range(N_JOINTS):
            self._configure_node(j)
        self._build_cyclic()
        if self._heartbeat is not None:
            self._heartbeat.start()
        with self._lock:
            self._hb_state = [-1] * N_JOINTS
        for j in range(N_JOINTS):
            self._nmt(j, 0x01)  # OPERATIONAL
        self._wait_operational()

    def _wait_operational(self) -> None:
        if not self.watchdog.heartbeat_period:
            log.info("canopen: heartbeat off: NMT states and node loss are not monitored")
            return
        wd = self.watchdog
        deadline = time.monotonic() + max(wd.state_timeout, 3 * wd.heartbeat_period)
        while True:
            states = list(self._hb_state)
            if all(s == NMT_OPERATIONAL for s in states):
                return
            if time.monotonic() > deadline:
                bad = [f"node {self.node_ids[j]}: {NMT_NAMES.get(s, s)}"
                       for j, s in enumerate(states) if s != NMT_OPERATIONAL]
                raise BackendTimeoutError(
                    f"drives did not report OPERATIONAL by heartbeat within "
                    f"{self.watchdog.state_timeout} s ({'; '.join(bad)}; -1 = no heartbeat)")
            time.sleep(1e-3)

    def _required(self, j: int, index: int, why: str) -> None:
        port = self.ports[j]
        if port.in_eds(index) or port.try_read(index) is not None:
            return
        raise BackendInitError(f"node {self.node_ids[j]} has no {obj(index)}, which {why}")

    def _optional_write(self, j: int, index: int, sub: int, value: int, what: str) -> bool:
        """Write an object the profile marks optional; skip (noted) where the drive has none.

        Where the EDS describes the drive and is silent, the object is taken as absent;
        a drive-side "object does not exist" abort counts as absent too.
        """
        port = self.ports[j]
        if self._eds is not None and not port.in_eds(index, sub):
            self._note(j, "skipped", f"{obj(index, sub)}: not in the EDS ({what})")
            return False
        try:
            port.write(index, sub, value)
        except ObjectMissingError as err:
            self._note(j, "skipped", f"{obj(index, sub)}: the drive has none ({what}: {err})")
            return False
        self._note(j, "written", f"{obj(index, sub)} = {value}")
        return True

    def _configure_node(self, j: int) -> None:
        node, port, nid = self.nodes[j], self.ports[j], self.node_ids[j]
        try:
            device = port.read(c.DEVICE_TYPE)
        except BackendTimeoutError as err:
            raise BackendInitError(f"node {nid} does not answer (SDO read of 0x1000 timed out "
                                   f"after {self.watchdog.sdo_timeout} s): is it on this bus, "
                                   "with this node id?") from err
        if device & 0xFFFF != 402:
            raise BackendInitError(f"node {nid}: device type 0x{device:08X} is not a CiA 402 "
                                   "drive (expected profile 402 in the low word)")
        for index, why in ((c.CONTROLWORD, "the CiA 402 state machine needs"),
                           (c.STATUSWORD, "the CiA 402 state machine needs"),
                           (c.MODES_OF_OPERATION, f"selects mode {self.mode}"),
                           (c.MODES_DISPLAY, "confirms the mode"),
                           (c.POSITION_ACTUAL, "the feedback needs"),
                           (self._target, f"mode {self.mode} commands")):
            self._required(j, index, why)
        if self._dcf is not None:
            try:
                node.load_configuration()
            except Exception as err:  # canopen raises SDO and CAN errors here
                raise BackendInitError(f"node {nid}: downloading the DCF failed: {err}") from err
        self._verify_scaling(j)
        self._check_modes(j)
        period_us = round(self.period * 1e6)
        cycle = self._optional_write(j, c.CYCLE_PERIOD, 0, 0, "communication cycle period")
        if self.cia402.sync_counter:
            self._optional_write(j, c.SYNC_OVERFLOW, 0, self.cia402.sync_counter,
                                 "the drive then ignores the SYNC counter")
        if cycle:
            port.write(c.CYCLE_PERIOD, 0, period_us)
        self._interpolation_period(j)
        sync_cob = port.try_read(c.COB_ID_SYNC, size=4, signed=False)
        if sync_cob is not None and sync_cob & 0x7FF != SYNC_COB:
            port.write(c.COB_ID_SYNC, 0, SYNC_COB, size=4, signed=False)
            self._note(j, "written", f"{obj(c.COB_ID_SYNC)} = 0x{SYNC_COB:X}")
        emcy_cob = port.try_read(COB_ID_EMCY, size=4, signed=False)
        emcy_id = (emcy_cob & 0x7FF) if emcy_cob is not None and not emcy_cob >> 31 \
            else 0x80 + nid
        with self._lock:
            self._emcy_ids = {k: v for k, v in self._emcy_ids.items() if v != j}
            self._emcy_ids[emcy_id] = j
        if self.watchdog.heartbeat_period:
            if not self._optional_write(j, c.HEARTBEAT_TIME, 0,
                                        round(self.watchdog.heartbeat_period * 1000),
                                        "heartbeat producer"):
                raise BackendInitError(
                    f"node {nid} has no {obj(c.HEARTBEAT_TIME)}: the gateway cannot monitor it "
                    f"({KEY}.heartbeat_period = 0 runs without node monitoring)")
        else:
            self._optional_write(j, c.HEARTBEAT_TIME, 0, 0, "heartbeat producer off")
        self._heartbeat_consumer(j)
        self._optional_write(j, c.QUICK_STOP_OPTION, 0, self.cia402.quick_stop_option,
                             "quick stop option")
        port.write(c.MODES_OF_OPERATION, 0, c.MODES[self.mode])
        self._map_pdos(j)
        self._wait_mode(j)

    def _check_modes(self, j: int) -> None:
        port = self.ports[j]
        supported = port.try_read(c.SUPPORTED_MODES, size=4, signed=False)
        if supported is None:
            self._note(j, "skipped", f"{obj(c.SUPPORTED_MODES)}: the drive has none")
            return
        bit = c.MODES[self.mode] - 1
        if not supported >> bit & 1:
            have = [name for name, m in c.MODES.items() if supported >> (m - 1) & 1]
            raise BackendInitError(
                f"node {self.node_ids[j]}: {obj(c.SUPPORTED_MODES)} = 0x{supported:08X} does "
                f"not include mode {self.mode} (bit {bit}); the drive supports "
                f"{', '.join(have) or 'none of csp, csv, cst'}")

    def _wait_mode(self, j: int) -> None:
        """0x6061 must show the mode written to 0x6060 (a drive may refuse to switch)."""
        want = c.MODES[self.mode]
        deadline = time.monotonic() + self.watchdog.state_timeout
        while True:
            shown = self.ports[j].read(c.MODES_DISPLAY, size=1, signed=True)
            if shown == want:
                self._mode_disp[j] = shown
                return
            if time.monotonic() > deadline:
                name = c.MODE_NAMES.get(shown, "unknown")
                raise BackendInitError(
                    f"node {self.node_ids[j]}: {obj(c.MODES_DISPLAY)} = {shown} ({name}) "
                    f"{self.watchdog.state_timeout} s after {obj(c.MODES_OF_OPERATION)} = {want} "
                    f"({self.mode}) was written: the drive did not switch modes")
            time.sleep(2e-3)

    def _interpolation_period(self, j: int) -> None:
        """0x60C2: the interpolation time period, ``value · 10^index`` s, = the SYNC period."""
        us = round(self.period * 1e6)
        for exponent in (-6, -5, -4, -3, -2, -1, 0):
            scale = 10 ** (exponent + 6)  # µs per unit
            if us % scale == 0 and us // scale <= 255:
                value = us // scale
                break
        else:
            self._note(j, "skipped", f"{obj(INTERPOLATION_PERIOD, 1)}: {us} µs is not a "
                       "whole 8-bit multiple of a power of ten")
            return
        if self._optional_write(j, INTERPOLATION_PERIOD, 1, value, "interpolation period"):
            self.ports[j].write(INTERPOLATION_PERIOD, 2, exponent, size=1, signed=True)

    def _heartbeat_consumer(self, j: int) -> None:
        """Make the drive watch the gateway's heartbeat (0x1016 sub 1) where it can."""
        port = self.ports[j]
        if self._eds is not None and not port.in_eds(HEARTBEAT_CONSUMER, 1):
            self._note(j, "skipped", f"{obj(HEARTBEAT_CONSUMER, 1)}: not in the EDS (the drive "
                       "cannot tell that the gateway is gone)")
            return
        value = 0
        if self.watchdog.master_heartbeat:
            wd = self.watchdog
            value = (wd.master_node_id << 16) | round(wd.consumer_timeout * 1000)
        try:
            port.write(HEARTBEAT_CONSUMER, 1, value, size=4, signed=False)
        except ObjectMissingError:
            self._note(j, "skipped", f"{obj(HEARTBEAT_CONSUMER, 1)}: the drive has none")
            return
        self._note(j, "written", f"{obj(HEARTBEAT_CONSUMER, 1)} = 0x{value:08X}")

    def _verify_scaling(self, j: int) -> None:
        """Check the drive's units against the configured ones (absent objects: skipped)."""
        s, nid, port = self.units.scalings[j], self.node_ids[j], self.ports[j]

        def ratio(index: int) -> float:
            return port.read(index, 1, size=4) / port.read(index, 2, size=4)

        checks: list[tuple[int, str, float, Any]] = [
            (c.RATED_TORQUE, "0x6076 motor rated torque (mN·m)", 1000.0 * s.rated_torque,
             lambda: port.read(c.RATED_TORQUE, size=4))]
        if s.counts_per_metre is None:
            checks.append((c.ENCODER_RESOLUTION, "0x608F encoder increments per motor "
                           "revolution", float(s.counts_per_rev or 0),
                           lambda: ratio(c.ENCODER_RESOLUTION)))
        else:
            checks.append((c.COUNTS_PER_METRE, "0x2001 counts per metre", s.counts_per_metre,
                           lambda: port.read(c.COUNTS_PER_METRE, size=4)))
        g = Fraction(abs(s.gear_ratio)).limit_denominator(1_000_000)
        checks.append((c.GEAR_RATIO, "0x6091 gear ratio", float(g),
                       lambda: ratio(c.GEAR_RATIO)))
        checks.append((c.POLARITY, "0x607E polarity", 0xC0 if s.gear_ratio < 0 else 0,
                       lambda: port.read(c.POLARITY, size=1) & 0xC0))
        for index, what, want, read in checks:
            sub = 1 if index in (c.ENCODER_RESOLUTION, c.GEAR_RATIO) else 0
            if self._eds is not None and not port.in_eds(index, sub):
                self._note(j, "skipped", f"{what}: not in the EDS, not verified")
                continue
            try:
                have = float(read())
            except ObjectMissingError as err:
                self._note(j, "skipped", f"{what}: the drive has none, not verified ({err})")
                continue
            if abs(have - want) > max(0.5, 1e-6 * abs(want)):
                raise BackendInitError(
                    f"node {nid}: the drive has {what} = {have:g}, the configuration "
                    f"{KEY}.axes[{j + 1}] gives {want:g}: correct the axis scaling")
            self._note(j, "verified", f"{what} = {have:g}")

    def _pdo_numbers(self, j: int, tx: bool) -> list[int]:
        """The PDOs (1..4) the drive has in one direction: in its EDS, else by SDO."""
        port = self.ports[j]
        base = 0x1800 if tx else 0x1400
        found = []
        for n in range(1, 5):
            if port.in_eds(base + n - 1, 1) or (self._eds is None and port.try_read(
                    base + n - 1, 1, size=4) is not None):
                found.append(n)
        return found

    def _layout(self, j: int) -> tuple[list[Pdo], list[Pdo]]:
        """The mapping the gateway writes on a drive whose mapping is writable.

        With two PDOs or more each way: the setpoint (and offset) synchronous in the first
        RPDO, the controlword on change in the second; position and velocity synchronous
        in the first TPDO, statusword and mode display on change (event timer 100 ms) in
        the second. With one PDO each way everything the cycle needs shares it (the
        controlword goes with every setpoint, the statusword with every position; velocity
        then comes from position differences).
        """
        port = self.ports[j]
        nid = self.node_ids[j]
        rx_numbers, tx_numbers = self._pdo_numbers(j, False), self._pdo_numbers(j, True)
        if not rx_numbers or not tx_numbers:
            raise BackendInitError(f"node {nid} has no {'RPDO' if not rx_numbers else 'TPDO'} "
                                   "(0x1400/0x1800 communication parameters)")
        target = [entry_for(port, self._target)]
        offset = _OFFSET[self.mode]
        if offset is not None:
            if mappable(port, offset) and port.in_eds(offset):
                target.append(entry_for(port, offset))
            else:
                self._note(j, "skipped", f"{obj(offset)}: not mappable or not in the EDS")
        cw = entry_for(port, c.CONTROLWORD)
        pos, sw = entry_for(port, c.POSITION_ACTUAL), entry_for(port, c.STATUSWORD)
        has_vel = port.in_eds(c.VELOCITY_ACTUAL) or (
            self._eds is None and port.try_read(c.VELOCITY_ACTUAL) is not None)
        vel = [entry_for(port, c.VELOCITY_ACTUAL)] if has_vel else []
        md = [entry_for(port, c.MODES_DISPLAY)] if mappable(port, c.MODES_DISPLAY) else []

        def cob(tx: bool, number: int, default: int) -> int:
            have = port.try_read((0x1800 if tx else 0x1400) + number - 1, 1, size=4)
            return (have & 0x7FF) if have else default + 0x100 * (number - 1) + nid

        def fit(entries: list[Any]) -> tuple[Any, ...]:
            out: list[Any] = []
            for e in entries:
                if sum(x.bits for x in out) + e.bits <= 64:
                    out.append(e)
            return tuple(out)

        r1, t1 = rx_numbers[0], tx_numbers[0]
        if len(rx_numbers) >= 2:
            r2 = rx_numbers[1]
            rpdos = [Pdo(False, r1, cob(False, r1, 0x200), 1, tuple(target)),
                     Pdo(False, r2, cob(False, r2, 0x200), 255, (cw,))]
        else:
            rpdos = [Pdo(False, r1, cob(False, r1, 0x200), 1, fit([cw, *target]))]
        if len(tx_numbers) >= 2:
            t2 = tx_numbers[1]
            tpdos = [Pdo(True, t1, cob(True, t1, 0x180), 1, (pos, *vel)),
                     Pdo(True, t2, cob(True, t2, 0x180), 255, (sw, *md))]
        else:
            tpdos = [Pdo(True, t1, cob(True, t1, 0x180), 1, fit([sw, pos, *md, *vel]))]
        if not any(c.VELOCITY_ACTUAL in p.indices() for p in tpdos):
            self._note(j, "skipped", f"{obj(c.VELOCITY_ACTUAL)}: "
                       f"{'not mapped' if has_vel else 'the drive has none'}: velocity from "
                       "position differences")
        return rpdos, tpdos

    def _map_pdos(self, j: int) -> None:
        port, nid = self.ports[j], self.node_ids[j]
        numbers = [(tx, n) for tx in (False, True) for n in (1, 2)]
        how = self.cia402.pdo_mapping
        if how == "auto":
            how = "read" if static_mapping(port, numbers) else "write"
        if how == "write":
            rpdos, tpdos = self._layout(j)
            used = {(p.tx, p.number) for p in (*rpdos, *tpdos)}
            try:
                for tx in (False, True):
                    for number in self._pdo_numbers(j, tx):
                        if (tx, number) not in used:
                            disable_pdo(port, tx, number)
                for pdo in (*rpdos, *tpdos):
                    write_pdo(port, pdo, event_timer_ms=100 if pdo.tx and
                              pdo.trans_type == 255 else None)
            except BackendInitError as err:
                if self.cia402.pdo_mapping != "auto" or f"0x{ABORT_READ_ONLY:08X}" not in str(err):
                    raise BackendInitError(f"node {nid}: PDO mapping failed: {err}") from err
                self._note(j, "pdo", f"the drive refused a mapping write as read-only ({err}): "
                           "using the drive's mapping")
                how = "read"
        self._rpdos[j] = read_pdos(port, False)
        self._tpdos[j] = read_pdos(port, True)
        self._check_mapping(j)
        self._note(j, "pdo", f"mapping {'written and read back' if how == 'write' else 'read'}"
                   f": " + "; ".join(f"{p.name}: {describe(p)}"
                                     for p in (*self._rpdos[j], *self._tpdos[j])))

    def _check_mapping(self, j: int) -> None:
        nid, rp, tp = self.node_ids[j], self._rpdos[j], self._tpdos[j]
        problems = []
        for index in _FEEDBACK:
            found = find(tp, index)
            if not found and index == c.VELOCITY_ACTUAL:
                continue  # velocity from position differences (noted at mapping)
            if not found:
                problems.append(f"no TPDO maps {obj(index)}")
            elif index != c.STATUSWORD and not any(p.synchronous for p in found):
                problems.append(f"{obj(index)} is in {found[0].name} with transmission type "
                                f"{found[0].trans_type}: expected 1 (every SYNC)")
        for index in (c.CONTROLWORD, self._target):
            if not find(rp, index):
                problems.append(f"no RPDO maps {obj(index)}")
        for p in rp:
            if not p.synchronous and self._target in p.indices():
                problems.append(f"{p.name} carries {obj(self._target)} with transmission type "
                                f"{p.trans_type}: expected 0..240 (applied on SYNC)")
        cobs = [p.cob_id for other in range(N_JOINTS) if other != j
                for p in (*self._rpdos[other], *self._tpdos[other])]
        for p in (*rp, *tp):
            if p.cob_id in cobs or p.cob_id in (SYNC_COB, 0x700 + nid) or p.cob_id == 0:
                problems.append(f"{p.name}: COB-ID 0x{p.cob_id:03X} is used by another node "
                                "or by SYNC/heartbeat")
        if problems:
            raise BackendInitError(f"node {nid}: the PDO mapping does not serve mode "
                                   f"{self.mode}: " + "; ".join(problems))

    def _build_cyclic(self) -> None:
        """Codecs and frames from the mappings read back (never from constants)."""
        decode: dict[int, tuple[int, struct.Struct, tuple[int, ...], bool]] = {}
        cyclic: list[tuple[can.Message, struct.Struct, tuple[int, ...], int]] = []
        cw_msgs: list[list[tuple[can.Message, struct.Struct, tuple[int, ...]]]] = []
        self._need = [0] * N_JOINTS
        offset = _OFFSET[self.mode]
        self._offset = offset if offset is not None and all(
            find(rp, offset) for rp in self._rpdos) else None
        for j in range(N_JOINTS):
            values = self._values[j]
            values.clear()
            for p in self._rpdos[j]:
                for e in p.entries:
                    if e.index not in values and e.index not in (c.CONTROLWORD, self._target,
                                                                 offset):
                        # an object the gateway does not command: keep the drive's value
                        values[e.index] = self.ports[j].read(e.index, e.sub)
            values[c.CONTROLWORD] = c.CW_DISABLE_VOLTAGE
            values[self._target] = 0
            if offset is not None:
                values[offset] = 0
            mine: list[tuple[can.Message, struct.Struct, tuple[int, ...]]] = []
            for p in self._rpdos[j]:
                msg = fast_message(p.cob_id, bytes(p.size))
                item = (msg, p.codec(), p.decoded())
                if self._target in p.indices():
                    cyclic.append((*item, j))
                if c.CONTROLWORD in p.indices():
                    mine.append(item)
            cw_msgs.append(mine)
            for p in self._tpdos[j]:
                sync = p.synchronous and bool(set(p.indices()) & {c.POSITION_ACTUAL,
                                                                 c.VELOCITY_ACTUAL})
                decode[p.cob_id] = (j, p.codec(), p.decoded(), sync)
                self._need[j] += sync
        self._cyclic, self._cw_msgs = cyclic, cw_msgs
        # udp_multicast: the cycle's RPDOs in one sendmmsg (python-can's own datagrams)
        self._rpdo_batch = DatagramBatch.of(self._bus, [item[0] for item in cyclic])
        self._own_ids |= {p.cob_id for rp in self._rpdos for p in rp}
        # udp_multicast echoes every frame to its sender: drop ours in the kernel, so the
        # receive thread does not wake (and take the GIL) seven times a cycle for them
        self.echo_filter = drop_frames(self._bus, self._own_ids)
        self._vel_diff = [j for j in range(N_JOINTS)
                          if not find(self._tpdos[j], c.VELOCITY_ACTUAL)]
        with self._lock:
            self._tpdo_decode = decode
        self._n_need = sum(self._need)
        for j in range(N_JOINTS):  # the cyclic path decodes these itself
            for p in self._tpdos[j]:
                self.network.subscribers.pop(p.cob_id, None)

    def _pack(self, msg: can.Message, codec: struct.Struct, indices: tuple[int, ...],
              values: dict[int, int]) -> None:
        codec.pack_into(msg.data, 0, *[values[i] for i in indices])

    def _check_start(self, q_expect: NDArray[np.float64]) -> None:
        for j in range(N_JOINTS):
            self._pos_raw[j] = int(self._sdo_read(j, c.POSITION_ACTUAL))
            self._vel_raw[j] = int(self.ports[j].try_read(c.VELOCITY_ACTUAL) or 0)
            self._sw[j] = int(self._sdo_read(j, c.STATUSWORD))
        self.units.from_counts(self._pos_raw, self._q_meas)
        self.units.from_counts(self._vel_raw, self._qd_meas)
        self._pos_prev = [float(p) for p in self._pos_raw]
        self.state.q[:] = self._q_meas
        self.state.qd[:] = self._qd_meas
        self.state.t = self.t
        off = np.abs(self._q_meas - q_expect)
        if np.any(off > self.cia402.q0_tolerance):
            j = int(np.argmax(off))
            raise BackendInitError(
                f"the arm is at q[{j + 1}] = {self._q_meas[j]:.6g}, the run starts at "
                f"q0[{j + 1}] = "
                f"{q_expect[j]:.6g} ({off[j]:.3g} apart, tolerance {KEY}.q0_tolerance = "
                f"{self.cia402.q0_tolerance:g}): move the arm there first (drive-sim: --q0)")

    # ---- the CiA 402 power sequence (outside the cycle, over SDO)
    def _wait_state(self, j: int, want: State, after: str) -> None:
        deadline = time.monotonic() + self.watchdog.state_timeout
        while True:
            sw = int(self._sdo_read(j, c.STATUSWORD))
            self._sw[j] = sw
            state = c.decode_statusword(sw)
            if state is want:
                return
            if state is State.FAULT and want is not State.SWITCH_ON_DISABLED:
                raise BackendIOError(f"node {self.node_ids[j]}: FAULT after '{after}' "
                                     f"(statusword 0x{sw:04X}{self._fault_cause(j)})")
            if time.monotonic() > deadline:
                raise BackendTimeoutError(
                    f"node {self.node_ids[j]}: no transition to {want.value} within "
                    f"{self.watchdog.state_timeout} s after '{after}' (statusword 0x{sw:04X}: "
                    f"{state.value})")
            time.sleep(1e-3)

    def _command(self, j: int, cw: int, want: State) -> None:
        self._sdo_write(j, c.CONTROLWORD, cw)
        self._wait_state(j, want, c.command_name(cw))

    def _preset_targets(self, j: int) -> None:
        """Setpoints that do not move the arm when power comes on."""
        values = self._values[j]
        if self.mode == "csp":
            values[self._target] = int(self._sdo_read(j, c.POSITION_ACTUAL))
        else:
            values[self._target] = 0
        if self._offset is not None:
            values[self._offset] = 0
        self._sdo_write(j, self._target, values[self._target])
        for msg, codec, indices, k in self._cyclic:
            if k == j:
                self._pack(msg, codec, indices, values)

    def _set_controlword(self, j: int, cw: int) -> None:
        """The controlword every RPDO of node ``j`` that maps it carries from now on."""
        self._values[j][c.CONTROLWORD] = cw
        for msg, codec, indices in self._cw_msgs[j]:
            self._pack(msg, codec, indices, self._values[j])

    def _power_up(self, j: int) -> None:
        sw = int(self._sdo_read(j, c.STATUSWORD))
        state = c.decode_statusword(sw)
        if state is State.OPERATION_ENABLED:
            self._set_controlword(j, c.CW_ENABLE_OPERATION)
            return
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            raise BackendIOError(f"node {self.node_ids[j]} is in {state.value} (statusword "
                                 f"0x{sw:04X}{self._fault_cause(j)}): call fault_reset() first")
        if state is State.QUICK_STOP_ACTIVE:
            self._command(j, c.CW_DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
        self._preset_targets(j)
        self._command(j, c.CW_SHUTDOWN, State.READY_TO_SWITCH_ON)
        self._command(j, c.CW_SWITCH_ON, State.SWITCHED_ON)
        # RPDOs that carry the controlword must say "enable operation" before the SDO
        # does, or the next cyclic frame would switch the drive off again
        self._set_controlword(j, c.CW_ENABLE_OPERATION)
        self._command(j, c.CW_ENABLE_OPERATION, State.OPERATION_ENABLED)
        self._stopped[j] = False

    def _enable_internal(self) -> None:
        if self._fault:
            raise BackendIOError(f"canopen: latched fault ({self._fault}): call fault_reset()")
        for j in range(N_JOINTS):
            self._power_up(j)
        if self._realtime is not None:
            # before the watchdogs' clocks start: its set-up collection holds the GIL for
            # tens of ms (60 ms measured after a 1 kHz run's set-up), long enough for
            # every heartbeat timeout at 1 kHz (50 ms) to expire on the first cycle
            self._realtime.start()
            if self._realtime.cpu_latency_status.startswith("refused"):
                log.warning("canopen: CPU wake-up latency request %s (idle CPUs may sleep "
                            "through a frame: longer feedback latency)",
                            self._realtime.cpu_latency_status)
        self._start_monitoring()

    def _start_monitoring(self) -> None:
        now = time.monotonic()
        with self._lock:
            for j in range(N_JOINTS):
                self._hb_time[j] = max(self._hb_time[j], now)
                self._hb_lost[j] = False
                self._miss[j] = 0
                self._taken[j] = self._stamp[j]
        self._faults_in.clear()
        self._wall0 = None
        self._monitoring = True

    def fault_reset(self) -> None:
        """Clear a latched fault: the whole set-up again, CiA 402 fault reset, re-enable.

        The only way out of a quick stop. A drive may have rebooted (and lost its
        configuration and mapping) or left OPERATIONAL, so NMT, configuration and PDO
        mapping run again before any drive is enabled. Raises ``BackendInitError``,
        ``BackendIOError`` or ``BackendTimeoutError`` if a drive does not come back (the
        cause persists); the latch then stays.
        """
        self._check_open("fault_reset")
        self._monitoring = False
        cause = self._fault
        # power off every stopped axis while its node still takes commands: a drive
        # that leaves OPERATIONAL while powered faults (CiA 402 communication loss)
        for j in range(N_JOINTS):
            try:
                state = c.decode_statusword(int(self._sdo_read(j, c.STATUSWORD)))
                if state in (State.QUICK_STOP_ACTIVE, State.OPERATION_ENABLED,
                             State.SWITCHED_ON, State.READY_TO_SWITCH_ON):
                    self._set_controlword(j, c.CW_DISABLE_VOLTAGE)
                    self._command(j, c.CW_DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
            except (BackendInitError, BackendIOError, BackendTimeoutError) as err:
                log.info("canopen: node %d: not powered off before set-up: %s",
                         self.node_ids[j], err)
        self._setup()
        for j in range(N_JOINTS):
            state = c.decode_statusword(int(self._sdo_read(j, c.STATUSWORD)))
            if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if state is State.FAULT_REACTION_ACTIVE:
                    self._wait_state(j, State.FAULT, "fault reaction")
                self._sdo_write(j, c.CONTROLWORD, c.CW_DISABLE_VOLTAGE)
                self._command(j, c.CW_FAULT_RESET, State.SWITCH_ON_DISABLED)
            elif state is not State.SWITCH_ON_DISABLED:
                self._command(j, c.CW_DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
            self._set_controlword(j, c.CW_DISABLE_VOLTAGE)
        self._fault, self._fault_k, self._qs_confirmed = "", -1, True
        self._stopped = [True] * N_JOINTS
        self._last_emcy = [""] * N_JOINTS
        self._warned_ids.clear()
        with self._lock:
            for j in range(N_JOINTS):
                self._pos_raw[j] = int(self._sdo_read(j, c.POSITION_ACTUAL))
                self._vel_raw[j] = int(self.ports[j].try_read(c.VELOCITY_ACTUAL) or 0)
        self.units.from_counts(self._pos_raw, self._q_meas)
        self.units.from_counts(self._vel_raw, self._qd_meas)
        self._pos_prev = [float(p) for p in self._pos_raw]
        self.state.q[:] = self._q_meas
        self.state.qd[:] = self._qd_meas
        self._event("can_fault_reset", 0, math.nan, math.nan,
                    f"fault reset (set-up run again) after: {cause or 'no latched fault'}")
        if self._enabled:
            for j in range(N_JOINTS):
                self._power_up(j)
            self._start_monitoring()

    # ---- commands (the cyclic path)
    @property
    def command_mode(self) -> str:
        return "torque" if self.mode == "cst" else "position"

    @property
    def fault(self) -> str:
        return self._fault

    def take_events(self) -> list[Event]:
        if not self._events:
            return []
        out, self._events = self._events, []
        return out

    def _send(self, msg: can.Message) -> bool:
        bus = self._bus
        if bus is None:
            return False
        try:
            bus.send(msg, timeout=self._send_timeout)
            return True
        except can.CanError as err:
            self.stats["send_errors"] += 1
            self._faults_in.append(("can_bus_error", 0, math.nan, math.nan,
                                    f"sending 0x{msg.arbitration_id:03X} failed: {err}"))
            return False

    def _write_torque_internal(self, tau: NDArray[np.float64]) -> None:
        if self.mode != "cst":
            raise BackendNotAvailableError(f"canopen: the drives run mode {self.mode}; "
                                           "use write_position")
        if self._fault:
            return
        self._write_targets(self.units.per_mille(tau), None)

    def _write_targets(self, target: Any, offset: Any) -> None:
        values, tgt, off = self._values, self._target, self._offset
        batch = self._rpdo_batch
        for n, (msg, codec, indices, j) in enumerate(self._cyclic):
            v = values[j]
            v[tgt] = int(target[j])
            if off is not None and offset is not None:
                v[off] = int(offset[j])
            codec.pack_into(msg.data, 0, *[v[i] for i in indices])
            if batch is None:
                self._send(msg)
            else:
                gram, at = batch.payload(n)
                gram[at:at + len(msg.data)] = msg.data
        if batch is not None and self._bus is not None:
            try:
                sent = batch.send()
            except OSError as err:
                sent, why = 0, str(err)
            else:
                why = "the kernel took fewer frames"
            if sent < len(self._cyclic):
                self.stats["send_errors"] += 1
                self._faults_in.append(("can_bus_error", 0, math.nan, math.nan,
                                        f"sending the RPDOs: {sent} of {len(self._cyclic)} "
                                        f"sent ({why})"))

    def _write_position_internal(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        if self.mode == "cst":
            raise BackendNotAvailableError("canopen: the drives run mode cst; use write_torque")
        if self._fault:
            return
        if self.mode == "csp":
            self._write_targets(self.units.counts(q, "q"), self.units.counts(qd, "qd"))
        else:
            v = self.units.counts(qd + self.cia402.csv_kp * (q - self.state.q), "qd")
            self._write_targets(v, [0] * N_JOINTS)

    def _read_state_internal(self) -> None:
        return None

    def _wait_deadline(self) -> None:
        """Sleep to the next SYNC slot ``t_wall0 + n·period``.

        A cycle more than a tenth of a period past its slot counts as late
        (``missed_deadlines``). Up to half a period late, its SYNC goes out at once and
        the next one at its own slot: the drives see the intervals ``T + δ`` and
        ``T − δ``, jitter within their 1.5 T, not a lost SYNC. Later than that, it
        skips the slots it missed and waits for the next one: SYNCs never go out back
        to back to catch up, so no drive sees an interval shorter than half a period.
        """
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0 = now
            self._n_sync = 0
            return
        deadline = self._wall0 + self._n_sync * self.period
        if now > deadline + 0.1 * self.period:
            self.stats["missed_deadlines"] += 1
            if now <= deadline + LATE_SYNC_MAX * self.period:
                return  # late: now, in its own slot
            slots = math.ceil((now - self._wall0) / self.period - 1e-9)
            self.stats["skipped_slots"] += slots - self._n_sync
            self._n_sync = slots
            deadline = self._wall0 + slots * self.period
        # the young garbage now, while there is time (realtime.py)
        collect_young(spare=deadline - now > self.pacing.spin + GC_SLACK * self.period)
        wait_until(deadline, self.pacing.spin)

    def _advance_internal(self) -> None:
        self._in_advance = True
        try:
            self._cycle_once()
        finally:
            self._in_advance = False

    def _cycle_once(self) -> None:
        if self.pace:
            self._wait_deadline()
        else:
            collect_young()  # (lockstep: between two cycles is as good as any time)
        with self._lock:
            self._cycle += 1
            self._pending = self._n_need
            self._got = [0] * N_JOINTS
            self._fresh.clear()
        if self.cia402.sync_counter:
            self._counter = self._counter % self.cia402.sync_counter + 1
            self._sync_msg.data[0] = self._counter
        t_sync = time.perf_counter()
        self._send(self._sync_msg)
        if self._monitoring:
            self._sync_log.append(t_sync)
        self._n_sync += 1
        self.stats["sync"] += 1
        if self._shared_rx is None:
            self._fresh.wait(self.watchdog.feedback_timeout)  # the receive thread sets it
        else:
            # a bus with a descriptor: this thread, which is running, takes its feedback
            # off the socket itself (no hand-off from a receive thread that may not have a
            # CPU yet); the receive thread keeps what comes outside the window
            try:
                self.stats["drained"] += self._shared_rx.collect(
                    self._listener.on_message_received, self._fresh.is_set,
                    t_sync + self.watchdog.feedback_timeout)
            except (can.CanError, OSError) as err:
                self._on_receive_problem(None, err)
        if self._n_timed < self._timing_cap:
            self._sync_times[self._n_timed] = t_sync
            self._latency[self._n_timed] = time.perf_counter() - t_sync
            self._n_timed += 1
        self._update_feedback()
        self._supervise()

    def _update_feedback(self) -> None:
        """Take the cycle's feedback into the state (after the wait for it).

        An axis whose synchronous TPDO did not come within ``feedback_timeout`` makes the
        cycle incomplete (a missed cycle, as the drives see it). If its TPDO then comes
        before the next SYNC (late, but inside the SYNC period, the synchronous window of
        CiA 301), that measurement is taken in the next cycle as what it is, the position
        at its own SYNC, ``age`` periods old, predicted forward by its velocity: it is not
        thrown away. So ``_miss[j]`` is the age of the newest measurement taken, and the
        feedback watchdog (``watchdog_cycles``) fires when a drive sent nothing for that
        many periods, not when its answers were merely late for that many cycles (at
        1 kHz a Python drive twin's answer after 0.6 ms is late, not lost).
        """
        h, cycle = self.period, self._cycle
        with self._lock:
            self._pos_buf[:] = self._pos_raw
            self._vel_buf[:] = self._vel_raw
            stamps = list(self._stamp)
        taken = self._taken
        for j in self._vel_diff:  # counts/s from the position change over the span
            if stamps[j] != taken[j]:
                self._vel_buf[j] = (self._pos_buf[j] - self._pos_prev[j]) / (
                    h * max(1, self._miss[j] + 1 - (cycle - stamps[j])))
                self._pos_prev[j] = self._pos_buf[j]
        q_new = self._pos_buf * self.units.inv_pos_scale
        qd_new = self._vel_buf * self.units.inv_pos_scale
        st = self.state
        complete = all(s == cycle for s in stamps)
        if complete and not any(self._miss):
            # the usual cycle, vectorised: every axis answered and none is catching up
            # (span = h); anything implausible takes the per-axis path below
            speed = self._speed
            if not self._monitoring or not (
                    np.any(np.abs(q_new - self._q_meas) > speed * h + 1e-6) or
                    np.any(np.abs(qd_new) > speed)):
                np.subtract(qd_new, st.qd, out=st.qdd)
                st.qdd /= h
                self._q_meas[:] = q_new
                self._qd_meas[:] = qd_new
                st.q[:] = q_new
                st.qd[:] = qd_new
                st.t = self.t + h
                st.age = 0
                self._taken[:] = stamps
                return
        qd_old = st.qd.copy()
        if not complete:
            self.stats["cycles_incomplete"] += 1
        for j in range(N_JOINTS):
            s = stamps[j]
            if s != taken[j]:  # a measurement not taken yet: this cycle's, or a late one
                age = cycle - s  # periods since the SYNC it answered (0: this cycle's)
                # the span since the measurement taken before, and the jump allowed in it
                # (at least a period: the first one after monitoring starts may be late)
                span = h * max(1, self._miss[j] + 1 - age)
                jump = abs(q_new[j] - self._q_meas[j])
                if self._monitoring and (jump > self._speed[j] * (span + age * h) + 1e-6 or
                                         abs(qd_new[j]) > self._speed[j]):
                    self._faults_in.append((
                        "can_implausible_feedback", j + 1, float(q_new[j]), float(self._speed[j]),
                        f"node {self.node_ids[j]}: implausible feedback q = {q_new[j]:.6g} "
                        f"(moved {jump:.3g} in {span:.3g} s), qd = {qd_new[j]:.6g} (limit "
                        f"{self._speed[j]:.3g})"))
                    continue
                taken[j] = s
                # where a late measurement says the axis is now: its velocity over its age
                self._q_meas[j] = q_new[j] + qd_new[j] * (age * h)
                self._qd_meas[j] = qd_new[j]
                st.qdd[j] = (qd_new[j] - qd_old[j]) / span
                self._miss[j] = age
                if age:
                    self.stats["feedback_late"] += 1
                continue
            self._miss[j] += 1
            self.stats["feedback_missed"] += 1
            self._q_meas[j] += self._qd_meas[j] * h  # predict over the gap
            if self._monitoring and self._miss[j] == self.watchdog.watchdog_cycles:
                self._faults_in.append((
                    "can_feedback_timeout", j + 1, float(self._miss[j]),
                    float(self.watchdog.watchdog_cycles),
                    f"node {self.node_ids[j]}: no feedback ("
                    + ", ".join(p.name for p in self._tpdos[j] if p.synchronous)
                    + f") for {self._miss[j]} cycles"))
        st.q[:] = self._q_meas
        st.qd[:] = self._qd_meas
        st.t = self.t + h
        st.age = max(self._miss)

    def _supervise(self) -> None:
        """Per-cycle checks; latch the first fault and quick-stop every axis."""
        if self._monitoring:
            now = time.monotonic()
            for j in range(N_JOINTS):
                late = now - self._hb_time[j]
                if not self.watchdog.heartbeat_period:
                    pass
                elif late > self.watchdog.heartbeat_timeout and not self._hb_lost[j]:
                    self._hb_lost[j] = True  # report once
                    self._faults_in.append((
                        "can_heartbeat_lost", j + 1, late, self.watchdog.heartbeat_timeout,
                        f"node {self.node_ids[j]}: no heartbeat for {late:.3f} s (consumer "
                        f"time {self.watchdog.heartbeat_timeout:g} s)"))
                elif self._hb_state[j] not in (NMT_OPERATIONAL, -1) and not self._fault:
                    s = self._hb_state[j]
                    self._faults_in.append((
                        "can_nmt_state", j + 1, float(s), float(NMT_OPERATIONAL),
                        f"node {self.node_ids[j]} left OPERATIONAL: heartbeat reports "
                        f"{NMT_NAMES.get(s, s)}"))
                state = c.decode_statusword(self._sw[j])
                if not self._fault and state is not State.OPERATION_ENABLED:
                    kind = ("can_drive_fault" if state in (State.FAULT,
                                                           State.FAULT_REACTION_ACTIVE)
                            else "can_drive_state")
                    emcy = self._last_emcy[j]
                    self._faults_in.append((
                        kind, j + 1, float(self._sw[j]), math.nan,
                        f"node {self.node_ids[j]} reports {state.value} (statusword "
                        f"0x{self._sw[j]:04X})" + (f" after {emcy}" if emcy else "")))
                shown = self._mode_disp[j]
                if not self._fault and shown != c.MODES[self.mode]:
                    self._faults_in.append((
                        "can_mode_changed", j + 1, float(shown), float(c.MODES[self.mode]),
                        f"node {self.node_ids[j]}: {obj(c.MODES_DISPLAY)} = {shown} "
                        f"({c.MODE_NAMES.get(shown, 'unknown')}), expected "
                        f"{c.MODES[self.mode]} ({self.mode})"))
        while self._faults_in:
            kind, joint, value, limit, message = self._faults_in.popleft()
            self._event(kind, joint, value, limit, message)
            if kind == "can_unknown_frame" and self.watchdog.unknown_frames != "stop":
                continue
            if kind == "can_emcy_warning":
                continue  # recorded; the statusword says whether the drive faulted
            if not self._fault:
                self._latch(message)
        if self._fault and not self._qs_confirmed:
            self._confirm_stops()

    def _pdo_reachable(self, j: int) -> bool:
        """The node takes RPDOs: OPERATIONAL by its heartbeat (or heartbeats off)."""
        return self._hb_state[j] in (NMT_OPERATIONAL, -1) and not self._hb_lost[j]

    def _confirm_stops(self) -> None:
        """Each axis's stop confirmed from its own statusword; unconfirmed ones again."""
        for j in range(N_JOINTS):
            if self._stopped[j]:
                continue
            if self._pdo_reachable(j):
                sw: int | None = self._sw[j]
            elif self._stop_tries[j] >= 3:
                if j not in self._unconfirmed:
                    self._unconfirmed.add(j)
                    self._event("can_stop_unconfirmed", j + 1, float(self._stop_tries[j]),
                                3.0, f"node {self.node_ids[j]} did not confirm the stop: no "
                                "RPDO path, its SDO does not answer and NMT stop was sent "
                                f"{self._stop_tries[j]} times; check that axis by hand")
                continue  # a node that does not answer costs no more SDO timeouts
            else:
                try:
                    sw = self._sw[j] = self._sdo_read(j, c.STATUSWORD)
                except (BackendInitError, BackendIOError, BackendTimeoutError):
                    sw = None
            if sw is not None and c.decode_statusword(sw) in _CONFIRMED:
                self._stopped[j] = True
        if all(self._stopped):
            self._qs_confirmed = True
            n = self.k + 1 - self._fault_k
            self._event("can_quick_stop_confirmed", 0, float(n), math.nan,
                        f"every drive confirmed the stop by its statusword {n} cycle(s) "
                        "after it was sent")
        else:
            self._quick_stop_all()  # again: a lost frame must not leave an axis running

    def _latch(self, cause: str) -> None:
        self._fault = cause
        self._fault_k = self.k + 1
        self._qs_confirmed = False
        self._stopped = [False] * N_JOINTS
        self._stop_tries = [0] * N_JOINTS
        self._unconfirmed = set()
        self.stats["quick_stops"] += 1
        self._quick_stop_all()
        self._event("can_quick_stop", 0, math.nan, math.nan,
                    f"quick stop of all axes: {cause}")
        log.error("canopen: quick stop of all axes: %s", cause)

    def _quick_stop_all(self) -> None:
        """Quick stop to every axis not yet confirmed, by a path that works in its state."""
        for j in range(N_JOINTS):
            if self._stopped[j]:
                continue
            self._set_controlword(j, c.CW_QUICK_STOP)
            if self._pdo_reachable(j):
                for msg, _, _ in self._cw_msgs[j]:
                    self._send(msg)
            else:
                self._stop_by_sdo(j)

    def _stop_by_sdo(self, j: int) -> None:
        """A node that takes no RPDO (not OPERATIONAL): controlword by SDO, else NMT stop."""
        nid = self.node_ids[j]
        if self._stop_tries[j] >= 3:
            return
        self._stop_tries[j] += 1
        try:
            self._sdo_write(j, c.CONTROLWORD, c.CW_QUICK_STOP)
            self._sw[j] = self._sdo_read(j, c.STATUSWORD)
            return
        except (BackendInitError, BackendIOError, BackendTimeoutError) as err:
            why = str(err)
        try:
            self._nmt(j, 0x02)  # STOPPED: the last command a node without SDO may still take
        except BackendIOError as err:
            why += f"; NMT stop failed too: {err}"
        self._event("can_stop_by_nmt", j + 1, float(self._stop_tries[j]), 3.0,
                    f"node {nid} takes no RPDO and its controlword could not be written by "
                    f"SDO ({why}): NMT stop sent")

    def _event(self, kind: str, joint: int, value: float, limit: float, message: str) -> None:
        # inside advance() the event belongs to the step being completed (k + 1)
        k = self.k + 1 if self._in_advance else self.k
        ev = Event(self.t0 + k * self.period, k, kind, joint, value, limit, message)
        self._events.append(ev)
        self.events_log.append(ev)
        if kind not in ("can_quick_stop",):
            log.warning("canopen: %s: %s", kind, message)

    # ---- the receive thread (never raises: see SafeListener)
    def _on_receive_problem(self, msg: can.Message | None, err: Exception) -> None:
        """A frame this backend could not handle, or a receive error: counted and latched
        as a fault (the run stops with the reason), never raised into the thread."""
        self.stats["callback_errors"] += 1
        if msg is None:
            self._faults_in.append(("can_bus_error", 0, math.nan, math.nan,
                                    f"receiving failed: {type(err).__name__}: {err}"))
        else:
            self._faults_in.append(("can_callback_error", 0, math.nan, math.nan,
                                    f"frame 0x{msg.arbitration_id:X} not handled: "
                                    f"{type(err).__name__}: {err}"))

    def _on_frame(self, msg: can.Message) -> None:
        self.stats["rx"] += 1
        if msg.is_error_frame:
            self.stats["error_frames"] += 1
            self._faults_in.append(("can_bus_error", 0, math.nan, math.nan,
                                    "error frame on the bus"))
            return
        cid = msg.arbitration_id
        if msg.is_extended_id or msg.is_remote_frame or msg.is_fd:
            self._unknown(msg, "extended, remote or FD frame")
            return
        data = msg.data
        dec = self._tpdo_decode.get(cid)
        if dec is not None:
            j, codec, indices, sync = dec
            if len(data) != codec.size:
                self._malformed(msg, j, codec.size)
                return
            values = codec.unpack(data)
            with self._lock:
                for index, value in zip(indices, values, strict=True):
                    if index == c.POSITION_ACTUAL:
                        self._pos_raw[j] = value
                    elif index == c.VELOCITY_ACTUAL:
                        self._vel_raw[j] = value
                    elif index == c.STATUSWORD:
                        self._sw[j] = value
                    elif index == c.MODES_DISPLAY:
                        self._mode_disp[j] = value
                if sync:
                    if self._stamp[j] != self._cycle:
                        self._got[j] += 1
                        self._pending -= 1
                        if self._got[j] >= self._need[j]:
                            self._stamp[j] = self._cycle
                        if self._pending <= 0:
                            self._fresh.set()
                    else:
                        self.stats["tpdo_extra"] += 1
            self.stats["tpdo"] += 1
            return
        jh = self._hb_ids.get(cid)
        if jh is not None:
            j = jh
            if len(data) != 1:
                self._malformed(msg, j, 1)
                return
            state = data[0] & 0x7F
            self._hb_time[j] = time.monotonic()
            self._hb_state[j] = state
            if state != NMT_OPERATIONAL and self._monitoring and not self._fault:
                what = ("booted again (boot-up message)" if state == 0 else
                        f"left OPERATIONAL: heartbeat reports {NMT_NAMES.get(state, state)}")
                self._faults_in.append(("can_nmt_state", j + 1, float(state),
                                        float(NMT_OPERATIONAL),
                                        f"node {self.node_ids[j]} {what}"))
            self.network.notify(cid, data, msg.timestamp)
            return
        je = self._emcy_ids.get(cid)
        if je is not None:
            j = je
            if len(data) != 8:
                self._malformed(msg, j, 8)
                return
            code, register = struct.unpack_from("<HB", data)
            self.stats["emcy"] += 1
            if code & 0xFF00:
                desc = c.emcy_text(code)
                stop = self.watchdog.emcy == "stop"
                self._last_emcy[j] = f"EMCY 0x{code:04X} ({desc})"
                self._faults_in.append((
                    "can_emcy" if stop else "can_emcy_warning", j + 1, float(code), math.nan,
                    f"EMCY 0x{code:04X} ({desc}) from node {self.node_ids[j]}, "
                    f"error register 0x{register:02X}" + (
                        "" if stop else ": recorded (emcy = 'fault': the axes stop if the "
                        "drive reports FAULT)")))
            self.network.notify(cid, data, msg.timestamp)
            return
        if cid in self._sdo_ids:
            self.network.notify(cid, data, msg.timestamp)
            return
        if cid in self._own_ids:
            self.stats["echoed"] += 1
            return
        self._unknown(msg, "no configured node sends it")

    def _unknown(self, msg: can.Message, why: str) -> None:
        self.stats["unknown"] += 1
        if self.watchdog.unknown_frames == "ignore" or not self._monitoring:
            return
        cid = msg.arbitration_id
        if self.watchdog.unknown_frames == "warn" and (cid in self._warned_ids or
                                              len(self._warned_ids) > 64):
            return
        if self.watchdog.unknown_frames == "stop" and self._fault:
            return
        self._warned_ids.add(cid)
        self._faults_in.append(("can_unknown_frame", 0, float(cid), math.nan,
                                f"unknown frame 0x{cid:X} [{msg.dlc}] "
                                f"{bytes(msg.data).hex()} ({why})"))

    def _malformed(self, msg: can.Message, j: int, expected: int) -> None:
        self.stats["malformed"] += 1
        if not self._monitoring or self._fault:
            return
        self._faults_in.append(("can_malformed_frame", j + 1, float(msg.dlc), float(expected),
                                f"malformed frame 0x{msg.arbitration_id:03X} from node "
                                f"{self.node_ids[j]}: {len(msg.data)} bytes, expected "
                                f"{expected}"))

    # ---- timing
    @property
    def cpu_latency_status(self) -> str:
        """What became of the real-time session's CPU wake-up latency request
        (``"held: 0 µs"``, ``"refused: ..."``, ``"off"``; ``"no session"`` unpaced)."""
        return "no session" if self._realtime is None else self._realtime.cpu_latency_status

    def timing(self) -> dict[str, float]:
        """Cycle-period jitter and feedback latency of the recorded cycles, ms.

        Jitter is ``|T_n − period|`` over the intervals ``T_n`` between successive
        SYNC sends.
        """
        n = self._n_timed
        out: dict[str, float] = {"cycles": float(n)}
        if n >= 3:
            periods = np.diff(self._sync_times[:n])
            jitter = np.abs(periods - self.period) * 1e3
            lat = self._latency[:n] * 1e3
            out |= {"jitter_p50_ms": float(np.percentile(jitter, 50)),
                    "jitter_p99_ms": float(np.percentile(jitter, 99)),
                    "jitter_max_ms": float(jitter.max()),
                    "latency_p50_ms": float(np.percentile(lat, 50)),
                    "latency_p99_ms": float(np.percentile(lat, 99)),
                    "latency_max_ms": float(lat.max())}
        return out

    def cycle_timing(self) -> dict[str, float]:
        """The SYNC intervals as the drives saw them, over every enabled cycle.

        ``missed_cycles`` counts what a drive would call missed: an interval longer
        than 1.5 periods, or a cycle without every axis's feedback;
        ``intervals_under_0.5T`` the SYNCs sent less than half a period after the one
        before (a burst). Intervals in ms.
        """
        t = np.frombuffer(self._sync_log, dtype=float) if len(self._sync_log) else np.zeros(0)
        out: dict[str, float] = {
            "period_ms": self.period * 1e3, "syncs": float(len(t)),
            "late_cycles": float(self.stats["missed_deadlines"]),
            "skipped_slots": float(self.stats["skipped_slots"]),
            "cycles_incomplete": float(self.stats["cycles_incomplete"])}
        long = short = 0
        if len(t) >= 2:
            d = np.diff(t)
            long = int(np.count_nonzero(d > 1.5 * self.period))
            # catching up after a late cycle would send SYNCs back to back: one short
            # interval per skipped slot; one can also follow a send the OS delayed
            short = int(np.count_nonzero(d < 0.5 * self.period))
            out |= {"interval_min_ms": float(d.min() * 1e3),
                    "interval_p50_ms": float(np.percentile(d, 50) * 1e3),
                    "interval_p99_ms": float(np.percentile(d, 99) * 1e3),
                    "interval_max_ms": float(d.max() * 1e3)}
        out["intervals_over_1.5T"] = float(long)
        out["intervals_under_0.5T"] = float(short)
        out["missed_cycles"] = float(long + self.stats["cycles_incomplete"]) if self.pace \
            else float(self.stats["cycles_incomplete"])
        return out

    # ---- shutdown: drives off first, then the bus
    def _shutdown_internal(self) -> None:
        problems: list[str] = []
        self._monitoring = False
        if self._bus is not None and self._notifier is not None and self.ports:
            for j in range(N_JOINTS):
                if self._cw_msgs[j]:
                    self._set_controlword(j, c.CW_DISABLE_VOLTAGE)
                    if self._pdo_reachable(j):
                        for msg, _, _ in self._cw_msgs[j]:
                            self._send(msg)
            for j in range(N_JOINTS):
                try:
                    self._sdo_write(j, c.CONTROLWORD, c.CW_DISABLE_VOLTAGE)
                    state = c.decode_statusword(int(self._sdo_read(j, c.STATUSWORD)))
                    if state in c.POWERED:
                        problems.append(f"node {self.node_ids[j]} is still {state.value}")
                except (BackendInitError, BackendIOError, BackendTimeoutError) as err:
                    if self._enabled:
                        problems.append(str(err))
            for j in range(N_JOINTS):
                if self.watchdog.master_heartbeat and any(
                        "0x1016:01" in s for s in self.configuration.get(
                            self.node_ids[j], {}).get("written", [])):
                    try:  # the gateway's heartbeat ends now: the drive must not fault on it
                        self.ports[j].write(HEARTBEAT_CONSUMER, 1, 0, size=4, signed=False)
                    except (BackendInitError, BackendIOError, BackendTimeoutError) as err:
                        log.info("canopen: node %d: heartbeat consumer left on: %s",
                                 self.node_ids[j], err)
                try:
                    self._nmt(j, 0x80)
                except BackendIOError as err:
                    problems.append(str(err))
        self._faults_in.clear()
        self._release()
        if problems:
            text = "; ".join(problems)
            self._event("can_disable_unconfirmed", 0, math.nan, math.nan, text)
            raise BackendIOError(f"canopen shutdown: drives not confirmed off: {text}")

    def _release(self) -> None:
        if self._realtime is not None:
            self._realtime.stop()
        if self._heartbeat is not None:
            self._heartbeat.stop()
        if self._notifier is not None:
            self._notifier.stop(2.0)
            self._notifier = None
        if self._shared_rx is not None:
            self._shared_rx.close()
        if self._bus is not None:
            try:
                self._bus.shutdown()
            finally:
                self._bus = None


class _HeartbeatProducer:
    """The gateway's heartbeat (0x700 + master node id, state OPERATIONAL), in a thread.

    Sent at ``t0 + k·period`` (never accumulated); a drive whose 0x1016 consumer
    watches it stops by itself when the gateway is gone.
    """

    def __init__(self, backend: CanopenBackend, period: float) -> None:
        self.backend = backend
        self.period = period
        self.msg = fast_message(0x700 + backend.watchdog.master_node_id, bytes([NMT_OPERATIONAL]))
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="canopen-heartbeat",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        t0 = time.monotonic()
        k = 0
        while not self._stop.is_set():
            self.backend._send(self.msg)
            # after a stall the missed slots are skipped: a burst of heartbeats tells the
            # consumers nothing one heartbeat does not
            k = max(k + 1, math.floor((time.monotonic() - t0) / self.period) + 1)
            self._stop.wait(max(0.0, t0 + k * self.period - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
