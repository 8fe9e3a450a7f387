"""``canopen``: CiA 402 servo drives over any python-can interface, one node per joint.

Set-up uses the canopen library: SDO (device type, scaling check, cycle period,
SYNC counter, heartbeat producer time, mode of operation, an optional DCF's
values), PDO mapping through canopen's PDO maps, NMT start, and the CiA 402 power
sequence shutdown → switch on → enable operation over SDO, each transition with
a timeout. The cyclic path is lean and has no SDO in it:

* ``write_torque`` / ``write_position`` pack the setpoints with pre-built
  ``struct.Struct`` codecs into pre-built messages (RPDO 1 of each axis);
* ``advance`` sends SYNC (with a counter) and waits, with a timeout, for TPDO 1
  (position and velocity actual values) of every axis for that cycle. A receive
  callback fills a latest-value store; with ``pace`` the SYNC goes out on absolute
  deadlines ``t_wall0 + n·period`` (sleep, then an optional spin).

The cyclic frames are :class:`~armcosim.gateway.can.frames.FastCopyMessage` s (the
virtual bus deep-copies every frame it delivers). A paced backend runs from enable
to shutdown inside a :class:`~armcosim.gateway.can.realtime.RealtimeSession` (short
GIL switch interval, no full garbage collections).

PDO layout per axis (node ``n``):

========  =====  ===================================================  =========
PDO       COB    mapping                                              type
========  =====  ===================================================  =========
RPDO 1    200+n  cst: target torque (‰); csv: target velocity +        SYNC
                 torque offset; csp: target position + velocity offset
RPDO 2    300+n  controlword                                          event
TPDO 1    180+n  position actual + velocity actual (8 bytes)          SYNC
TPDO 2    280+n  statusword + modes of operation display              on change
========  =====  ===================================================  =========

Faults (feedback watchdog, heartbeat loss or an NMT state change, EMCY, a drive
in FAULT or out of OPERATION ENABLED, implausible feedback, unknown or malformed
frames, error frames, failed sends) latch the backend: it sends quick stop to all
axes at once, repeats it each cycle until every drive confirms, records an event
with the cause, and stops taking setpoints. Only :meth:`CanopenBackend.fault_reset`
clears it. Receive callbacks never raise: errors are counted and reported.
"""

from __future__ import annotations

import collections
import logging
import math
import struct
import threading
import time
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np
from canopen.emcy import EmcyError
from canopen.objectdictionary import ODVariable
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError
from numpy.typing import ArrayLike, NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from ..can.busload import BusLoad, check_bus_load, cia402_layout
from ..can.faults import FaultConfig, FaultInjectingBus
from ..can.frames import fast_message
from ..can.realtime import RealtimeSession
from ..can.trace import TracingBus
from ..can.units import DriveUnits, axis_scalings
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
from ..supervisor import Event
from .base import ArmBackend

log = logging.getLogger("armcosim.backends.canopen")

KEY = "backend_options"
UNKNOWN_REACTIONS = ("stop", "warn", "ignore")
NMT_OPERATIONAL = 5
NMT_NAMES = {0: "BOOT-UP", 4: "STOPPED", 5: "OPERATIONAL", 127: "PRE-OPERATIONAL"}

_TPDO1 = struct.Struct("<ii")  # position actual (counts), velocity actual (counts/s)
_TPDO2 = struct.Struct("<Hb")  # statusword, modes of operation display
_CONTROLWORD = struct.Struct("<H")
_RPDO1 = {"cst": struct.Struct("<h"), "csv": struct.Struct("<ih"), "csp": struct.Struct("<ii")}
_RPDO1_MAP = {
    "cst": ((c.TARGET_TORQUE, 16),),
    "csv": ((c.TARGET_VELOCITY, 32), (c.TORQUE_OFFSET, 16)),
    "csp": ((c.TARGET_POSITION, 32), (c.VELOCITY_OFFSET, 32)),
}
_CONFIRMED = frozenset({State.QUICK_STOP_ACTIVE, State.SWITCH_ON_DISABLED, State.FAULT,
                        State.FAULT_REACTION_ACTIVE})


def _number(key: str, value: Any, *, minimum: float = 0.0, allow_zero: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < minimum or (value == minimum and not allow_zero):
        rel = ">=" if allow_zero else ">"
        raise ConfigError(f"{KEY}.{key} = {value!r}: expected a finite number {rel} {minimum}")
    return float(value)


def _python_can_configured() -> bool:
    """True if python-can's configuration (files, environment) names an interface."""
    try:
        can.util.load_config()
    except (can.CanInterfaceNotImplementedError, ValueError, OSError):
        return False
    return True


class CanopenBackend(ArmBackend):
    """Six CiA 402 drives on a CAN bus (see the module docstring).

    Parameters
    ----------
    spec, period, t0:
        See :class:`ArmBackend`; ``period`` is the SYNC period, s.
    q0, qd0:
        Where the run expects the arm to start: the measured position must be
        within ``q0_tolerance`` of ``q0``. With ``drive_sim`` the simulated arm
        starts there.
    interface, channel, bitrate, bus_options:
        The python-can bus (``can.Bus(interface=..., channel=..., bitrate=...,
        **bus_options)``); ``interface`` None uses python-can's configuration
        files and environment, and if they name none, the virtual bus with
        simulated drives (a warning says so).
    data_bitrate, fd:
        CAN FD data-phase bit rate (bit/s), for the bus-load check only.
    node_ids:
        Node id of each joint's drive, joint 1 first.
    mode:
        CiA 402 mode of operation: ``"cst"`` (torque), ``"csv"`` or ``"csp"``
        (position commands; the drive closes the loop).
    eds, dcf:
        The drives' EDS (default: the shipped drive-sim EDS); a DCF whose values
        are downloaded to every drive at set-up.
    axes:
        Per-axis unit overrides: ``counts_per_rev``, ``counts_per_metre``,
        ``gear_ratio``, ``rated_torque`` (defaults from the robot file).
    pace:
        Send SYNC on absolute wall-clock deadlines (default: True for real
        drives, False with ``drive_sim``, which then runs as fast as it can).
    spin:
        With ``pace``: busy-wait this long (s) before each deadline instead of
        sleeping (less jitter, more CPU).
    feedback_timeout:
        How long ``advance`` waits for the cycle's TPDOs, s (default:
        0.6·period paced, 20 ms otherwise).
    watchdog_cycles:
        Consecutive cycles an axis may miss its feedback before quick stop.
    heartbeat_period, heartbeat_timeout:
        Drives' heartbeat producer time and the consumer timeout, s.
    sdo_timeout, state_timeout:
        SDO response timeout and CiA 402 / NMT transition timeout, s.
    q0_tolerance:
        Largest allowed distance of the measured start from ``q0`` (rad or m).
    sync_counter:
        SYNC counter overflow value (2..240), 0 for a SYNC without counter.
    quick_stop_option:
        0x605A written to the drives (6: brake on the quick stop ramp and hold).
    unknown_frames:
        Reaction to a frame no configured node should send: ``"stop"``,
        ``"warn"`` (one event per identifier) or ``"ignore"``.
    plausible_speed:
        Per-joint speed (rad/s or m/s) beyond which feedback is implausible
        (default: twice ``qd_max``, or 20 rad/s and 5 m/s).
    csv_kp:
        CSV only: gain of the gateway's outer position loop, 1/s.
    drive_sim:
        Start a :class:`~armcosim.gateway.drives.sim_drive.SimulatedDrive` on the
        same channel in this process (True, or a table of its options; default
        True on the ``virtual`` interface).
    plant, plant_options, inner_steps:
        The simulated drive's plant (a backend name: ``sim``, ``fmu``), its
        options, and its inner steps per SYNC.
    trace:
        Log every frame on the wire (as this backend sees it) to an ASC/BLF file.
    faults, fault_seed:
        Inject faults between this backend and its bus
        (:class:`~armcosim.gateway.can.faults.FaultConfig` or a table); the wrapper
        is :attr:`fault_bus`.
    timing_capacity:
        Cycles whose SYNC send time and feedback latency are kept for
        :meth:`timing` (0: none).
    realtime, switch_interval:
        From enable to shutdown, run the process with a GIL switch interval of
        ``switch_interval`` s and no full garbage collections (set-up objects frozen):
        a :class:`~armcosim.gateway.can.realtime.RealtimeSession`. Default: on when
        paced. The scheduling policy is the caller's
        (:func:`~armcosim.gateway.can.realtime.set_scheduling`).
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
        interface: str | None = None,
        channel: Any = None,
        bitrate: int | None = None,
        bus_options: Mapping[str, Any] | None = None,
        data_bitrate: int | None = None,
        fd: bool = False,
        node_ids: Sequence[int] = (1, 2, 3, 4, 5, 6),
        mode: str = "cst",
        eds: str | Path | None = None,
        dcf: str | Path | None = None,
        axes: Sequence[Mapping[str, Any]] | None = None,
        pace: bool | None = None,
        spin: float = 0.0,
        feedback_timeout: float | None = None,
        watchdog_cycles: int = 3,
        heartbeat_period: float = 0.02,
        heartbeat_timeout: float = 0.1,
        sdo_timeout: float = 0.3,
        state_timeout: float = 1.0,
        q0_tolerance: float = 0.05,
        sync_counter: int = 240,
        quick_stop_option: int = 6,
        unknown_frames: str = "stop",
        plausible_speed: Sequence[float] | None = None,
        csv_kp: float = 20.0,
        drive_sim: bool | Mapping[str, Any] | None = None,
        plant: str = "sim",
        plant_options: Mapping[str, Any] | None = None,
        inner_steps: int = 4,
        trace: str | Path | None = None,
        faults: FaultConfig | Mapping[str, Any] | None = None,
        fault_seed: int = 0,
        timing_capacity: int = 0,
        realtime: bool | None = None,
        switch_interval: float | None = 1e-4,
    ) -> None:
        super().__init__(spec, period=period, t0=t0)
        self._bus: can.BusABC | None = None
        self._drive: Any = None
        self._notifier: can.Notifier | None = None
        self._realtime: RealtimeSession | None = None
        # ---- options
        if mode not in _RPDO1:
            raise ConfigError(f"{KEY}.mode = {mode!r}: expected one of {', '.join(_RPDO1)}")
        ids = list(node_ids)
        if len(ids) != N_JOINTS or len(set(ids)) != N_JOINTS or \
                not all(isinstance(n, int) and 1 <= n <= 127 for n in ids):
            raise ConfigError(f"{KEY}.node_ids = {node_ids!r}: expected {N_JOINTS} distinct "
                              "node ids in 1..127")
        if unknown_frames not in UNKNOWN_REACTIONS:
            raise ConfigError(f"{KEY}.unknown_frames = {unknown_frames!r}: expected one of "
                              f"{UNKNOWN_REACTIONS}")
        if not (isinstance(watchdog_cycles, int) and 1 <= watchdog_cycles <= 1000):
            raise ConfigError(f"{KEY}.watchdog_cycles = {watchdog_cycles!r}: expected 1..1000")
        if not (isinstance(sync_counter, int) and (sync_counter == 0 or
                                                   2 <= sync_counter <= 240)):
            raise ConfigError(f"{KEY}.sync_counter = {sync_counter!r}: expected 0 or 2..240")
        self.heartbeat_period = (0.0 if heartbeat_period == 0 else
                                 _number("heartbeat_period", heartbeat_period, minimum=1e-3))
        self.heartbeat_timeout = _number("heartbeat_timeout", heartbeat_timeout)
        if self.heartbeat_timeout <= self.heartbeat_period:
            raise ConfigError(f"{KEY}.heartbeat_timeout = {heartbeat_timeout!r} s: expected "
                              f"more than heartbeat_period = {heartbeat_period!r} s")
        self.sdo_timeout = _number("sdo_timeout", sdo_timeout)
        self.state_timeout = _number("state_timeout", state_timeout)
        self.q0_tolerance = _number("q0_tolerance", q0_tolerance)
        self.spin = _number("spin", spin, allow_zero=True)
        self.csv_kp = _number("csv_kp", csv_kp, allow_zero=True)
        if round(self.period * 1e6) < 1 or abs(self.period * 1e6 - round(self.period * 1e6)) > \
                1e-6 * self.period * 1e6:
            raise ConfigError(f"period = {self.period!r} s: expected a whole number of µs "
                              "(CiA 301 object 0x1006)")
        self.mode = mode
        self.node_ids = tuple(ids)
        self.watchdog_cycles = watchdog_cycles
        self.sync_counter = sync_counter
        self.quick_stop_option = quick_stop_option
        self.unknown_frames = unknown_frames
        sim_options: dict[str, Any] = {}
        if interface is None and not _python_can_configured():
            log.warning("canopen: no CAN interface given or configured for python-can: "
                        "using six simulated drives on python-can's virtual bus")
            interface = "virtual"
        if drive_sim is None:
            drive_sim = interface == "virtual"
        elif isinstance(drive_sim, Mapping):
            sim_options, drive_sim = dict(drive_sim), True
        self.simulated = bool(drive_sim)
        self.pace = (not self.simulated) if pace is None else bool(pace)
        if feedback_timeout is None:
            feedback_timeout = 0.6 * self.period if self.pace else 0.02
        self.feedback_timeout = _number("feedback_timeout", feedback_timeout)
        self.units = DriveUnits(axis_scalings(spec, axes, key=f"{KEY}.axes"))
        if plausible_speed is None:
            speed = [2.0 * j.qd_max if j.qd_max is not None else (20.0 if j.type == "R" else 5.0)
                     for j in spec.joints]
        else:
            if len(plausible_speed) != N_JOINTS:
                raise ConfigError(f"{KEY}.plausible_speed = {plausible_speed!r}: expected "
                                  f"{N_JOINTS} speeds")
            speed = [_number(f"plausible_speed[{i}]", v) for i, v in enumerate(plausible_speed)]
        self._speed = np.array(speed)
        q_expect = spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        if q_expect.shape != (N_JOINTS,) or not np.all(np.isfinite(q_expect)):
            raise ConfigError(f"q0 = {q0!r}: expected {N_JOINTS} finite numbers")
        fault_cfg = (faults if isinstance(faults, FaultConfig) or faults is None
                     else FaultConfig.from_mapping(faults, key=f"{KEY}.faults"))
        # ---- bus load of the layout
        self.bus_load: BusLoad | None = None
        if bitrate is not None:
            layout = cia402_layout(
                N_JOINTS, rpdo_bytes=_RPDO1[mode].size, tpdo_bytes=_TPDO1.size,
                sync_bytes=1 if sync_counter else 0,
                heartbeat_period=self.heartbeat_period or None,
                event_pdos=[(_TPDO2.size, 10.0)])
            self.bus_load = check_bus_load(layout, 1.0 / self.period, bitrate=bitrate,
                                           data_bitrate=data_bitrate, fd=fd)
        # ---- state of the cyclic path
        n = N_JOINTS
        self._lock = threading.Lock()
        self._fresh = threading.Event()
        self._cycle = 0
        self._pending = 0
        self._pos_raw = [0] * n
        self._vel_raw = [0] * n
        self._stamp = [-1] * n
        self._sw = [c.STATUSWORD_OF[State.SWITCH_ON_DISABLED]] * n
        self._hb_time = [0.0] * n
        self._hb_state = [-1] * n
        self._hb_lost = [False] * n
        self._miss = [0] * n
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
        self._monitoring = False
        self._warned_ids: set[int] = set()
        self._wall0: float | None = None
        self._in_advance = False
        self._send_timeout = max(self.period, 1e-3)  # s: a full transmit queue is an error
        self._n_sync = 0
        self._counter = 0
        self.stats: dict[str, int] = dict.fromkeys(
            ("sync", "rx", "tpdo", "tpdo_extra", "feedback_missed", "cycles_incomplete",
             "missed_deadlines",
             "unknown", "malformed", "error_frames", "emcy", "send_errors", "callback_errors",
             "quick_stops"), 0)
        self._realtime = RealtimeSession(switch_interval=switch_interval) \
            if (self.pace if realtime is None else realtime) else None
        self._timing_cap = int(timing_capacity)
        self._sync_times = np.zeros(self._timing_cap)
        self._latency = np.zeros(self._timing_cap)
        self._n_timed = 0
        self.fault_bus: FaultInjectingBus | None = None
        # ---- open everything; undo on failure
        try:
            if self.simulated:
                from ..drives.sim_drive import SimulatedDrive

                sim: dict[str, Any] = {
                    "interface": interface or "virtual", "channel": channel or "armcosim",
                    "bitrate": bitrate, "bus_options": bus_options, "node_ids": self.node_ids,
                    "period": self.period, "inner_steps": inner_steps, "plant": plant,
                    "plant_options": plant_options, "q0": q_expect, "qd0": qd0, "axes": axes,
                    "eds": eds}
                try:
                    self._drive = SimulatedDrive(spec, **(sim | sim_options))
                except TypeError as err:
                    raise ConfigError(f"{KEY}.drive_sim: {err}") from err
                interface = interface or "virtual"
                channel = channel or "armcosim"
            self._bus = self._open_bus(interface, channel, bitrate, bus_options, trace)
            if fault_cfg is not None:
                self.fault_bus = FaultInjectingBus(self._bus, fault_cfg, seed=fault_seed)
                self._bus = self.fault_bus
            self.network = canopen.Network(self._bus)
            self.nodes: list[Any] = []  # canopen.RemoteNode (partly untyped)
            for nid in self.node_ids:
                node = canopen.RemoteNode(nid, load_od(dcf or eds, nid))
                node.sdo.RESPONSE_TIMEOUT = self.sdo_timeout
                self.network.add_node(node)
                self.nodes.append(node)
            self._build_tables()
            self._notifier = can.Notifier(self._bus, [_GatewayListener(self)], timeout=0.1)
            self.network.notifier = self._notifier
            self._configure(dcf is not None)
            self._check_start(q_expect)
        except Exception:
            self._release()
            raise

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

    def _build_tables(self) -> None:
        n = self.node_ids
        self._tpdo1_ids = {0x180 + nid: j for j, nid in enumerate(n)}
        self._tpdo2_ids = {0x280 + nid: j for j, nid in enumerate(n)}
        self._hb_ids = {0x700 + nid: j for j, nid in enumerate(n)}
        self._emcy_ids = {0x80 + nid: j for j, nid in enumerate(n)}
        self._sdo_ids = {0x580 + nid for nid in n}
        codec = _RPDO1[self.mode]
        self._rpdo1 = [fast_message(0x200 + nid, bytes(codec.size)) for nid in n]
        self._rpdo2 = [fast_message(0x300 + nid, bytes(2)) for nid in n]
        self._sync_msg = fast_message(0x80, bytes(1 if self.sync_counter else 0))
        self._rpdo1_codec = codec

    def _sdo_var(self, j: int, index: int, sub: int) -> Any:
        node = self.nodes[j]
        if isinstance(node.object_dictionary[index], ODVariable):
            return node.sdo[index]
        return node.sdo[index][sub]

    def _sdo_read(self, j: int, index: int, sub: int = 0) -> Any:
        node = self.nodes[j]
        try:
            return self._sdo_var(j, index, sub).raw
        except (SdoAbortedError, KeyError) as err:
            raise BackendInitError(f"node {node.id}: reading 0x{index:04X}:{sub:02X} was "
                                   f"aborted: {err}") from err
        except SdoCommunicationError as err:
            raise BackendTimeoutError(f"node {node.id}: no SDO answer for 0x{index:04X}:"
                                      f"{sub:02X} within {self.sdo_timeout} s ({err})") from err
        except can.CanError as err:
            raise BackendIOError(f"node {node.id}: SDO read of 0x{index:04X}: {err}") from err

    def _sdo_write(self, j: int, index: int, value: int, sub: int = 0) -> None:
        node = self.nodes[j]
        try:
            self._sdo_var(j, index, sub).raw = value
        except (SdoAbortedError, KeyError) as err:
            raise BackendInitError(f"node {node.id}: writing {value!r} to 0x{index:04X}:"
                                   f"{sub:02X} was aborted: {err}") from err
        except SdoCommunicationError as err:
            raise BackendTimeoutError(f"node {node.id}: no SDO answer writing 0x{index:04X}:"
                                      f"{sub:02X} within {self.sdo_timeout} s ({err})") from err
        except can.CanError as err:
            raise BackendIOError(f"node {node.id}: SDO write of 0x{index:04X}: {err}") from err

    def _nmt(self, j: int, command: int) -> None:
        try:
            self.nodes[j].nmt.send_command(command)
        except can.CanError as err:
            raise BackendIOError(f"node {self.node_ids[j]}: NMT command 0x{command:02X}: "
                                 f"{err}") from err

    def _configure(self, with_dcf: bool) -> None:
        period_us = round(self.period * 1e6)
        for j, node in enumerate(self.nodes):
            self._nmt(j, 0x80)  # PRE-OPERATIONAL: PDOs off while they are mapped
            try:
                device = int(self._sdo_read(j, c.DEVICE_TYPE))
            except BackendTimeoutError as err:
                raise BackendInitError(f"node {node.id} does not answer (SDO read of 0x1000 "
                                       f"timed out after {self.sdo_timeout} s): is it on this "
                                       "bus, with this node id?") from err
            if device & 0xFFFF != 402:
                raise BackendInitError(f"node {node.id}: device type 0x{device:08X} is not a "
                                       "CiA 402 drive (expected profile 402 in the low word)")
            if with_dcf:
                try:
                    node.load_configuration()
                except (SdoAbortedError, SdoCommunicationError, can.CanError) as err:
                    raise BackendInitError(f"node {node.id}: downloading the DCF failed: "
                                           f"{err}") from err
            self._verify_scaling(j)
            self._sdo_write(j, c.CYCLE_PERIOD, 0)
            self._sdo_write(j, c.SYNC_OVERFLOW, self.sync_counter)
            self._sdo_write(j, c.CYCLE_PERIOD, period_us)
            self._sdo_write(j, c.HEARTBEAT_TIME, round(self.heartbeat_period * 1000))
            self._sdo_write(j, c.QUICK_STOP_OPTION, self.quick_stop_option)
            self._sdo_write(j, c.MODES_OF_OPERATION, c.MODES[self.mode])
            self._map_pdos(j)
        for j in range(N_JOINTS):
            self._nmt(j, 0x01)  # OPERATIONAL
        if not self.heartbeat_period:
            log.info("canopen: heartbeat off: NMT states and node loss are not monitored")
            return
        deadline = time.monotonic() + max(self.state_timeout, 3 * self.heartbeat_period)
        while True:
            states = list(self._hb_state)
            if all(s == NMT_OPERATIONAL for s in states):
                break
            if time.monotonic() > deadline:
                bad = [f"node {self.node_ids[j]}: {NMT_NAMES.get(s, s)}"
                       for j, s in enumerate(states) if s != NMT_OPERATIONAL]
                raise BackendTimeoutError(
                    f"drives did not report OPERATIONAL by heartbeat within "
                    f"{self.state_timeout} s ({'; '.join(bad)}; -1 = no heartbeat)")
            time.sleep(1e-3)

    def _verify_scaling(self, j: int) -> None:
        """Check the drive's units against the configured ones (objects it does not have
        are skipped)."""
        s, nid = self.units.scalings[j], self.node_ids[j]
        checks: list[tuple[str, float, Any]] = [
            ("0x6076 motor rated torque (mN·m)", 1000.0 * s.rated_torque,
             lambda: self._sdo_read(j, c.RATED_TORQUE))]
        if s.counts_per_metre is None:
            checks.append(("0x608F encoder increments per motor revolution",
                           float(s.counts_per_rev or 0),
                           lambda: self._sdo_read(j, c.ENCODER_RESOLUTION, 1)
                           / self._sdo_read(j, c.ENCODER_RESOLUTION, 2)))
        else:
            checks.append(("0x2001 counts per metre", s.counts_per_metre,
                           lambda: self._sdo_read(j, c.COUNTS_PER_METRE)))
        g = Fraction(abs(s.gear_ratio)).limit_denominator(1_000_000)
        checks.append(("0x6091 gear ratio", float(g),
                       lambda: self._sdo_read(j, c.GEAR_RATIO, 1)
                       / self._sdo_read(j, c.GEAR_RATIO, 2)))
        checks.append(("0x607E polarity", 0xC0 if s.gear_ratio < 0 else 0,
                       lambda: self._sdo_read(j, c.POLARITY) & 0xC0))
        for what, want, read in checks:
            try:
                have = float(read())
            except BackendInitError as err:
                if "0x0602" in str(err) or "0x0609" in str(err):  # object does not exist
                    log.info("node %d: %s not verified (%s)", nid, what, err)
                    continue
                raise
            if abs(have - want) > max(0.5, 1e-6 * abs(want)):
                raise BackendInitError(
                    f"node {nid}: the drive has {what} = {have:g}, the configuration "
                    f"{KEY}.axes[{j}] gives {want:g}: correct the axis scaling")

    def _map_pdos(self, j: int) -> None:
        node, nid = self.nodes[j], self.node_ids[j]
        try:
            node.rpdo.read(from_od=True)
            node.tpdo.read(from_od=True)
            layout = (
                (node.rpdo, 1, 0x200 + nid, _RPDO1_MAP[self.mode], 1, None),
                (node.rpdo, 2, 0x300 + nid, ((c.CONTROLWORD, 16),), 255, None),
                (node.tpdo, 1, 0x180 + nid, ((c.POSITION_ACTUAL, 32),
                                             (c.VELOCITY_ACTUAL, 32)), 1, None),
                (node.tpdo, 2, 0x280 + nid, ((c.STATUSWORD, 16), (c.MODES_DISPLAY, 8)), 255,
                 100),
            )
            used = {(id(maps), number) for maps, number, *_ in layout}
            for maps in (node.rpdo, node.tpdo):
                for number, pdo_map in maps.items():
                    if (id(maps), number) not in used:
                        pdo_map.enabled = False
            for maps, number, cob, objects, trans, timer in layout:
                pdo_map = maps[number]
                pdo_map.clear()
                for index, bits in objects:
                    if pdo_map.add_variable(index, 0, bits) is None:
                        raise BackendInitError(f"node {nid}: object 0x{index:04X} is not in "
                                               "its object dictionary (EDS)")
                pdo_map.cob_id = cob
                pdo_map.trans_type = trans
                if timer is not None:
                    pdo_map.event_timer = timer
                    pdo_map.inhibit_time = 0
                pdo_map.enabled = True
            node.rpdo.save()
            node.tpdo.save()
        except (SdoAbortedError, SdoCommunicationError, can.CanError, KeyError) as err:
            raise BackendInitError(f"node {nid}: PDO mapping failed: {err}") from err
        # the cyclic path decodes these itself
        for cob in (0x180 + nid, 0x280 + nid):
            self.network.subscribers.pop(cob, None)

    def _check_start(self, q_expect: NDArray[np.float64]) -> None:
        for j in range(N_JOINTS):
            self._pos_raw[j] = int(self._sdo_read(j, c.POSITION_ACTUAL))
            self._vel_raw[j] = int(self._sdo_read(j, c.VELOCITY_ACTUAL))
            self._sw[j] = int(self._sdo_read(j, c.STATUSWORD))
        self.units.from_counts(self._pos_raw, self._q_meas)
        self.units.from_counts(self._vel_raw, self._qd_meas)
        self.state.q[:] = self._q_meas
        self.state.qd[:] = self._qd_meas
        self.state.t = self.t
        off = np.abs(self._q_meas - q_expect)
        if np.any(off > self.q0_tolerance):
            j = int(np.argmax(off))
            raise BackendInitError(
                f"the arm is at q[{j}] = {self._q_meas[j]:.6g}, the run starts at q0[{j}] = "
                f"{q_expect[j]:.6g} ({off[j]:.3g} apart, tolerance {KEY}.q0_tolerance = "
                f"{self.q0_tolerance:g}): move the arm there first (drive-sim: --q0)")

    # ---- the CiA 402 power sequence (outside the cycle, over SDO)
    def _wait_state(self, j: int, want: State, after: str) -> None:
        deadline = time.monotonic() + self.state_timeout
        while True:
            sw = int(self._sdo_read(j, c.STATUSWORD))
            self._sw[j] = sw
            state = c.decode_statusword(sw)
            if state is want:
                return
            if state is State.FAULT and want is not State.SWITCH_ON_DISABLED:
                raise BackendIOError(f"node {self.node_ids[j]}: FAULT after '{after}' "
                                     f"(statusword 0x{sw:04X}, error code 0x"
                                     f"{int(self._sdo_read(j, c.ERROR_CODE)):04X})")
            if time.monotonic() > deadline:
                raise BackendTimeoutError(
                    f"node {self.node_ids[j]}: no transition to {want.value} within "
                    f"{self.state_timeout} s after '{after}' (statusword 0x{sw:04X}: "
                    f"{state.value})")
            time.sleep(1e-3)

    def _command(self, j: int, cw: int, want: State) -> None:
        self._sdo_write(j, c.CONTROLWORD, cw)
        self._wait_state(j, want, c.command_name(cw))

    def _preset_targets(self, j: int) -> None:
        """Setpoints that do not move the arm when power comes on."""
        if self.mode == "cst":
            self._sdo_write(j, c.TARGET_TORQUE, 0)
            values: tuple[int, ...] = (0,)
        elif self.mode == "csv":
            self._sdo_write(j, c.TARGET_VELOCITY, 0)
            self._sdo_write(j, c.TORQUE_OFFSET, 0)
            values = (0, 0)
        else:
            pos = int(self._sdo_read(j, c.POSITION_ACTUAL))
            self._sdo_write(j, c.TARGET_POSITION, pos)
            self._sdo_write(j, c.VELOCITY_OFFSET, 0)
            values = (pos, 0)
        self._rpdo1_codec.pack_into(self._rpdo1[j].data, 0, *values)

    def _power_up(self, j: int) -> None:
        sw = int(self._sdo_read(j, c.STATUSWORD))
        state = c.decode_statusword(sw)
        if state is State.OPERATION_ENABLED:
            return
        if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            raise BackendIOError(f"node {self.node_ids[j]} is in {state.value} (statusword "
                                 f"0x{sw:04X}): call fault_reset() first")
        if state is State.QUICK_STOP_ACTIVE:
            self._command(j, c.CW_DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
        self._preset_targets(j)
        self._command(j, c.CW_SHUTDOWN, State.READY_TO_SWITCH_ON)
        self._command(j, c.CW_SWITCH_ON, State.SWITCHED_ON)
        self._command(j, c.CW_ENABLE_OPERATION, State.OPERATION_ENABLED)

    def _enable_internal(self) -> None:
        if self._fault:
            raise BackendIOError(f"canopen: latched fault ({self._fault}): call fault_reset()")
        for j in range(N_JOINTS):
            self._power_up(j)
        self._start_monitoring()
        if self._realtime is not None:
            self._realtime.start()

    def _start_monitoring(self) -> None:
        now = time.monotonic()
        with self._lock:
            for j in range(N_JOINTS):
                self._hb_time[j] = max(self._hb_time[j], now)
                self._hb_lost[j] = False
                self._miss[j] = 0
        self._faults_in.clear()
        self._monitoring = True

    def fault_reset(self) -> None:
        """Clear a latched fault: CiA 402 fault reset, then enable the drives again.

        The only way out of a quick stop. Raises ``BackendIOError`` or
        ``BackendTimeoutError`` if a drive does not come back (the cause persists).
        """
        self._check_open("fault_reset")
        self._monitoring = False
        for j in range(N_JOINTS):
            state = c.decode_statusword(int(self._sdo_read(j, c.STATUSWORD)))
            if state in (State.FAULT, State.FAULT_REACTION_ACTIVE):
                if state is State.FAULT_REACTION_ACTIVE:
                    self._wait_state(j, State.FAULT, "fault reaction")
                self._sdo_write(j, c.CONTROLWORD, c.CW_DISABLE_VOLTAGE)
                self._command(j, c.CW_FAULT_RESET, State.SWITCH_ON_DISABLED)
            elif state is not State.SWITCH_ON_DISABLED:
                self._command(j, c.CW_DISABLE_VOLTAGE, State.SWITCH_ON_DISABLED)
        cause = self._fault
        self._fault, self._fault_k, self._qs_confirmed = "", -1, True
        self._warned_ids.clear()
        with self._lock:
            for j in range(N_JOINTS):
                self._pos_raw[j] = int(self._sdo_read(j, c.POSITION_ACTUAL))
                self._vel_raw[j] = int(self._sdo_read(j, c.VELOCITY_ACTUAL))
        self.units.from_counts(self._pos_raw, self._q_meas)
        self.units.from_counts(self._vel_raw, self._qd_meas)
        self.state.q[:] = self._q_meas
        self.state.qd[:] = self._qd_meas
        self._event("can_fault_reset", 0, math.nan, math.nan,
                    f"fault reset after: {cause or 'no latched fault'}")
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
        pm = self.units.per_mille(tau)
        codec = self._rpdo1_codec
        for j in range(N_JOINTS):
            msg = self._rpdo1[j]
            codec.pack_into(msg.data, 0, pm[j])
            self._send(msg)

    def _write_position_internal(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        if self.mode == "cst":
            raise BackendNotAvailableError("canopen: the drives run mode cst; use write_torque")
        if self._fault:
            return
        codec = self._rpdo1_codec
        if self.mode == "csp":
            pos = self.units.counts(q, "q")
            vel = self.units.counts(qd, "qd")
            for j in range(N_JOINTS):
                msg = self._rpdo1[j]
                codec.pack_into(msg.data, 0, pos[j], vel[j])
                self._send(msg)
        else:
            v = self.units.counts(qd + self.csv_kp * (q - self.state.q), "qd")
            for j in range(N_JOINTS):
                msg = self._rpdo1[j]
                codec.pack_into(msg.data, 0, v[j], 0)
                self._send(msg)

    def _read_state_internal(self, timeout: float | None) -> None:
        return None

    def _wait_deadline(self) -> None:
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0 = now
            return
        deadline = self._wall0 + self._n_sync * self.period
        if now > deadline + 0.1 * self.period:
            self.stats["missed_deadlines"] += 1
            return
        if deadline - now > self.spin:
            time.sleep(deadline - now - self.spin)
        while time.perf_counter() < deadline:
            time.sleep(0)  # spin, but let the receive threads have the GIL

    def _advance_internal(self) -> None:
        self._in_advance = True
        try:
            self._cycle_once()
        finally:
            self._in_advance = False

    def _cycle_once(self) -> None:
        if self.pace:
            self._wait_deadline()
        with self._lock:
            self._cycle += 1
            self._pending = N_JOINTS
            self._fresh.clear()
        if self.sync_counter:
            self._counter = self._counter % self.sync_counter + 1
            self._sync_msg.data[0] = self._counter
        t_sync = time.perf_counter()
        self._send(self._sync_msg)
        self._n_sync += 1
        self.stats["sync"] += 1
        self._fresh.wait(self.feedback_timeout)
        if self._n_timed < self._timing_cap:
            self._sync_times[self._n_timed] = t_sync
            self._latency[self._n_timed] = time.perf_counter() - t_sync
            self._n_timed += 1
        self._update_feedback()
        self._supervise()

    def _update_feedback(self) -> None:
        h, cycle = self.period, self._cycle
        with self._lock:
            self._pos_buf[:] = self._pos_raw
            self._vel_buf[:] = self._vel_raw
            stamps = list(self._stamp)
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
                return
        qd_old = st.qd.copy()
        if not complete:
            self.stats["cycles_incomplete"] += 1
        for j in range(N_JOINTS):
            if stamps[j] == cycle:
                span = h * (self._miss[j] + 1)
                jump = abs(q_new[j] - self._q_meas[j])
                if self._monitoring and (jump > self._speed[j] * span + 1e-6 or
                                         abs(qd_new[j]) > self._speed[j]):
                    self._faults_in.append((
                        "can_implausible_feedback", j + 1, float(q_new[j]), float(self._speed[j]),
                        f"node {self.node_ids[j]}: implausible feedback q = {q_new[j]:.6g} "
                        f"(moved {jump:.3g} in {span:.3g} s), qd = {qd_new[j]:.6g} (limit "
                        f"{self._speed[j]:.3g})"))
                    continue
                self._q_meas[j], self._qd_meas[j] = q_new[j], qd_new[j]
                st.qdd[j] = (qd_new[j] - qd_old[j]) / span
                self._miss[j] = 0
            else:
                self._miss[j] += 1
                self.stats["feedback_missed"] += 1
                self._q_meas[j] += self._qd_meas[j] * h  # predict over the gap
                if self._monitoring and self._miss[j] == self.watchdog_cycles:
                    self._faults_in.append((
                        "can_feedback_timeout", j + 1, float(self._miss[j]),
                        float(self.watchdog_cycles),
                        f"node {self.node_ids[j]}: no feedback (TPDO 0x"
                        f"{0x180 + self.node_ids[j]:03X}) for {self._miss[j]} cycles"))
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
                if not self.heartbeat_period:
                    pass
                elif late > self.heartbeat_timeout and not self._hb_lost[j]:
                    self._hb_lost[j] = True  # report once
                    self._faults_in.append((
                        "can_heartbeat_lost", j + 1, late, self.heartbeat_timeout,
                        f"node {self.node_ids[j]}: no heartbeat for {late:.3f} s (consumer "
                        f"time {self.heartbeat_timeout:g} s)"))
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
                    self._faults_in.append((
                        kind, j + 1, float(self._sw[j]), math.nan,
                        f"node {self.node_ids[j]} reports {state.value} (statusword "
                        f"0x{self._sw[j]:04X})"))
        while self._faults_in:
            kind, joint, value, limit, message = self._faults_in.popleft()
            self._event(kind, joint, value, limit, message)
            if kind == "can_unknown_frame" and self.unknown_frames != "stop":
                continue
            if not self._fault:
                self._latch(message)
        if self._fault and not self._qs_confirmed:
            states = [c.decode_statusword(sw) for sw in self._sw]
            if all(s in _CONFIRMED for s in states):
                self._qs_confirmed = True
                self._event("can_quick_stop_confirmed", 0, float(self.k + 1 - self._fault_k),
                            math.nan, f"every drive confirmed the quick stop "
                            f"{self.k + 1 - self._fault_k} cycle(s) after it was sent")
            else:
                self._quick_stop_all()  # again: a lost frame must not leave an axis running

    def _latch(self, cause: str) -> None:
        self._fault = cause
        self._fault_k = self.k + 1
        self._qs_confirmed = False
        self.stats["quick_stops"] += 1
        self._quick_stop_all()
        self._event("can_quick_stop", 0, math.nan, math.nan,
                    f"quick stop of all axes: {cause}")
        log.error("canopen: quick stop of all axes: %s", cause)

    def _quick_stop_all(self) -> None:
        for j in range(N_JOINTS):
            msg = self._rpdo2[j]
            _CONTROLWORD.pack_into(msg.data, 0, c.CW_QUICK_STOP)
            self._send(msg)

    def _event(self, kind: str, joint: int, value: float, limit: float, message: str) -> None:
        # inside advance() the event belongs to the step being completed (k + 1)
        k = self.k + 1 if self._in_advance else self.k
        ev = Event(self.t0 + k * self.period, k, kind, joint, value, limit, message)
        self._events.append(ev)
        self.events_log.append(ev)
        if kind not in ("can_quick_stop",):
            log.warning("canopen: %s: %s", kind, message)

    # ---- the receive thread (never raises: see _GatewayListener)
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
        j = self._tpdo1_ids.get(cid)
        if j is not None:
            if len(data) != _TPDO1.size:
                self._malformed(msg, j, _TPDO1.size)
                return
            p, v = _TPDO1.unpack(data)
            with self._lock:
                self._pos_raw[j], self._vel_raw[j] = p, v
                if self._stamp[j] != self._cycle:
                    self._stamp[j] = self._cycle
                    self._pending -= 1
                    if self._pending <= 0:
                        self._fresh.set()
                else:
                    self.stats["tpdo_extra"] += 1
            self.stats["tpdo"] += 1
            return
        j = self._tpdo2_ids.get(cid)
        if j is not None:
            if len(data) != _TPDO2.size:
                self._malformed(msg, j, _TPDO2.size)
                return
            self._sw[j] = _TPDO2.unpack(data)[0]
            return
        j = self._hb_ids.get(cid)
        if j is not None:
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
        j = self._emcy_ids.get(cid)
        if j is not None:
            if len(data) != 8:
                self._malformed(msg, j, 8)
                return
            code, register = struct.unpack_from("<HB", data)
            self.stats["emcy"] += 1
            if code & 0xFF00:
                desc = EmcyError(code, register, bytes(data[3:]), 0.0).get_desc()
                self._faults_in.append((
                    "can_emcy", j + 1, float(code), math.nan,
                    f"EMCY 0x{code:04X} ({desc or 'unknown'}) from node {self.node_ids[j]}, "
                    f"error register 0x{register:02X}"))
            self.network.notify(cid, data, msg.timestamp)
            return
        if cid in self._sdo_ids:
            self.network.notify(cid, data, msg.timestamp)
            return
        self._unknown(msg, "no configured node sends it")

    def _unknown(self, msg: can.Message, why: str) -> None:
        self.stats["unknown"] += 1
        if self.unknown_frames == "ignore" or not self._monitoring:
            return
        cid = msg.arbitration_id
        if self.unknown_frames == "warn" and (cid in self._warned_ids or
                                              len(self._warned_ids) > 64):
            return
        if self.unknown_frames == "stop" and self._fault:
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

    # ---- timing (bench)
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

    @property
    def drive(self) -> Any:
        """The in-process :class:`SimulatedDrive` (None for real drives)."""
        return self._drive

    # ---- shutdown: drives off first, then the bus
    def _shutdown_internal(self) -> None:
        problems: list[str] = []
        self._monitoring = False
        if self._bus is not None and self._notifier is not None:
            for j in range(N_JOINTS):
                msg = self._rpdo2[j]
                _CONTROLWORD.pack_into(msg.data, 0, c.CW_DISABLE_VOLTAGE)
                self._send(msg)
            if self._enabled:
                for j in range(N_JOINTS):
                    try:
                        self._sdo_write(j, c.CONTROLWORD, c.CW_DISABLE_VOLTAGE)
                        state = c.decode_statusword(int(self._sdo_read(j, c.STATUSWORD)))
                        if state in c.POWERED:
                            problems.append(f"node {self.node_ids[j]} is still {state.value}")
                    except (BackendInitError, BackendIOError, BackendTimeoutError) as err:
                        problems.append(str(err))
            for j in range(N_JOINTS):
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
        if self._notifier is not None:
            self._notifier.stop(2.0)
            self._notifier = None
        if self._bus is not None:
            try:
                self._bus.shutdown()
            finally:
                self._bus = None
        if self._drive is not None:
            self._drive.shutdown()
            self._drive = None


class _GatewayListener(can.Listener):
    """The backend's only listener: never raises (an exception would end the thread)."""

    def __init__(self, backend: CanopenBackend) -> None:
        self.backend = backend

    def on_message_received(self, msg: can.Message) -> None:
        try:
            self.backend._on_frame(msg)
        except Exception as err:  # count, report, keep receiving
            b = self.backend
            b.stats["callback_errors"] += 1
            b._faults_in.append(("can_callback_error", 0, math.nan, math.nan,
                                 f"frame 0x{msg.arbitration_id:X} not handled: "
                                 f"{type(err).__name__}: {err}"))

    def on_error(self, exc: Exception) -> None:
        b = self.backend
        b.stats["callback_errors"] += 1
        b._faults_in.append(("can_bus_error", 0, math.nan, math.nan,
                             f"receiving failed: {type(exc).__name__}: {exc}"))

    def stop(self) -> None:
        return None
