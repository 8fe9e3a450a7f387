"""A simulated multi-axis CiA 402 servo drive on a CAN bus: one CANopen node per joint.

Each axis is a canopen ``LocalNode`` built from the shipped EDS: its SDO server,
NMT slave, heartbeat producer and EMCY producer come from the canopen library;
the CiA 402 state machine, the PDOs (mapped by the master over SDO, compiled to
``struct.Struct`` codecs when the node starts) and the physics are here. All axes
share one arm plant (any registered backend: ``sim`` by default, ``fmu``), stepped
once per SYNC, so the drive is a co-simulation slave whose step is the SYNC period:

* SYNC ``k+1`` closes the period ``[t_k, t_{k+1}]``: the setpoints received since
  SYNC ``k`` act over it, the drive integrates it in ``inner_steps`` steps (its own
  position/velocity loop runs at that inner rate in CSP and CSV), then samples
  position and velocity at ``t_{k+1}`` and sends the synchronous TPDOs.
* A SYNC counter (0x1019 > 0) lets the drive see lost SYNCs (it integrates every
  missed period, so physical time is kept) and ignore duplicated or stale ones.
* CST applies the commanded torque; CSP tracks ``target + velocity_offset·τ`` with a
  PID whose three poles sit at the loop bandwidth; CSV a PI velocity loop.
* Quick stop and fault reaction brake every axis on the quick stop ramp (0x6085)
  and hold; an axis without power is held by its brake (a stiff PID hold).
* Faults (EMCY + FAULT state): an internal fault injected by a test, a following
  error beyond 0x6065, a PDO of the wrong length (EMCY 0x8210), leaving NMT
  OPERATIONAL while powered (0x8100), and the drive's own SYNC watchdog: an enabled
  axis that sees no SYNC for ``sync_watchdog`` periods (at least
  :data:`SYNC_WATCHDOG_FLOOR` s; armed by the first SYNC after enabling) faults
  (EMCY 0x8700, sync controller) and brakes, as a real drive does when its master
  goes silent.

Thread model: every frame is handled in the drive's one receive thread, under one
lock; its handler never raises (errors are counted and logged).

The SYNC of the steady state (every axis OPERATION ENABLED in CST, a ``sim`` plant)
is one C call (``c_sync``, :mod:`~armcosim.gateway.drives.fast_sync`): on a 1 kHz
bench its Python took 0.2 ms from the SYNC's arrival to the last TPDO, half the
master's wait. Every other SYNC runs here, and is what the C is tested against.
"""

from __future__ import annotations

import logging
import math
import os
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import can
import canopen
import numpy as np
from canopen.sdo.exceptions import SdoAbortedError
from numpy.typing import ArrayLike, NDArray

from armcosim.models.arm import arm_from_spec
from armcosim.models.errors import ModelEvalError
from armcosim.models.robot import N_JOINTS, RobotSpec

from ..backends.base import ArmBackend
from ..can.frames import fast_message
from ..can.listener import SafeListener, SharedReceive
from ..can.realtime import collect_young
from ..can.trace import TracingBus
from ..can.udp_echo import drop_frames
from ..can.units import DriveUnits, axis_scalings
from ..errors import BackendInitError, ConfigError
from . import cia402 as c
from . import fast_sync
from .cia402 import State
from .eds import load_od
from .fast_sync import FastSync

log = logging.getLogger("armcosim.drives.sim")

ABORT_VALUE_RANGE = 0x06090030
ABORT_CANNOT_MAP = 0x06040041
ABORT_PDO_LENGTH = 0x06040042
ABORT_DEVICE_STATE = 0x08000022
EMCY_PDO_LENGTH = 0x8210
EMCY_COMMUNICATION = 0x8100
EMCY_FOLLOWING_ERROR = 0x8611
NMT_OPERATIONAL, NMT_STOPPED, NMT_PREOP = 5, 4, 127
MAX_CATCH_UP = 8  # SYNC periods integrated at most for one SYNC after lost ones
EMCY_SYNC_LOST = 0x8700  # CiA 402 error code "sync controller": no SYNC in time
#: the SYNC watchdog never fires before this, s: a Python process's scheduling pauses
#: (a garbage collection, a loaded machine: 30 ms seen on a shared CI core) are not a
#: silent master
SYNC_WATCHDOG_FLOOR = 0.25

_SIGNED = {8: "b", 16: "h", 32: "i"}
_UNSIGNED = {8: "B", 16: "H", 32: "I"}


@dataclass
class _Pdo:
    """One compiled PDO of one axis."""

    axis: int
    cob_id: int
    trans_type: int
    event_timer: float  # s (0: none)
    codec: struct.Struct
    objects: tuple[int, ...]  # mapped object indices (sub-index 0)
    msg: can.Message
    #: per mapped object: its live getter (TPDO) or setter (RPDO; None: not live),
    #: resolved once when the PDO is compiled
    access: tuple[Any, ...] = ()
    last: bytes = b""
    last_time: float = -math.inf

    @property
    def cyclic(self) -> bool:
        """Synchronous (transmission type 1..240): sent every ``trans_type``-th SYNC."""
        return 1 <= self.trans_type <= 240


def _no_live_value(index: int) -> Callable[[], int]:
    def get() -> int:
        raise KeyError(f"object 0x{index:04X} mapped to a TPDO has no live value")
    return get


def _variable(od: Any, index: int, sub: int) -> Any:
    obj = od[index]
    return obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[sub]


class SimulatedDrive:
    """A multi-axis CiA 402 drive simulated on a python-can bus.

    Parameters
    ----------
    spec:
        The robot whose joints the axes move.
    bus:
        A python-can bus to use (not shut down by the drive); otherwise one is
        opened from ``interface``, ``channel``, ``bitrate`` and ``bus_options``.
    node_ids:
        Node id of each axis, joint 1 first (1..127, distinct).
    period:
        Initial SYNC period, s (the master sets 0x1006; the plant follows it).
    inner_steps:
        Inner control/integration steps per SYNC period.
    plant, plant_options:
        The arm plant: a registered backend name and its extra options.
    q0, qd0:
        Initial joint state; default: the middle of each joint's range, at rest.
    axes:
        Per-axis unit overrides (see :func:`armcosim.gateway.can.units.axis_scalings`).
    eds:
        EDS or DCF of an axis (default: the shipped one).
    bandwidth:
        Position loop bandwidth, Hz (default: the smaller of 30 Hz and 1/20 of
        the inner rate).
    trace:
        Log every frame the drive sends and receives to this ASC/BLF file.
    sync_watchdog:
        SYNC periods an enabled axis waits for a SYNC before it faults (EMCY 0x8700)
        and brakes; the timeout is at least :data:`SYNC_WATCHDOG_FLOOR` s. 0: off (for
        a co-simulation whose master is not paced in wall-clock time).
    c_sync:
        True (default): a SYNC with every axis OPERATION ENABLED in CST runs in one C
        call (:mod:`~armcosim.gateway.drives.fast_sync`; on ``udp_multicast`` the C also
        sends the TPDOs); the same frames and plant bits as False, the Python path.
    """

    def __init__(
        self,
        spec: RobotSpec,
        *,
        bus: can.BusABC | None = None,
        interface: str | None = "virtual",
        channel: Any = "armcosim",
        bitrate: int | None = None,
        bus_options: Mapping[str, Any] | None = None,
        node_ids: Sequence[int] = (1, 2, 3, 4, 5, 6),
        period: float = 1e-3,
        inner_steps: int = 4,
        plant: str = "sim",
        plant_options: Mapping[str, Any] | None = None,
        q0: ArrayLike | None = None,
        qd0: ArrayLike | None = None,
        axes: Sequence[Mapping[str, Any]] | None = None,
        eds: str | Path | None = None,
        bandwidth: float | None = None,
        trace: str | Path | None = None,
        sync_watchdog: int = 10,
        c_sync: bool = True,
    ) -> None:
        self._is_shutdown = True
        if isinstance(sync_watchdog, bool) or not isinstance(sync_watchdog, int) or \
                not 0 <= sync_watchdog <= 100_000:
            raise ConfigError(f"drive.sync_watchdog = {sync_watchdog!r}: expected SYNC "
                              "periods, an integer in 0..100000 (0: off)")
        self.sync_watchdog = sync_watchdog
        ids = list(node_ids)
        if len(ids) != N_JOINTS or len(set(ids)) != N_JOINTS or \
                not all(isinstance(n, int) and 1 <= n <= 127 for n in ids):
            raise ConfigError(f"drive.node_ids = {node_ids!r}: expected {N_JOINTS} distinct "
                              "node ids in 1..127")
        if not (isinstance(inner_steps, int) and 1 <= inner_steps <= 100):
            raise ConfigError(f"drive.inner_steps = {inner_steps!r}: expected 1..100")
        if not (math.isfinite(period) and 1e-5 <= period <= 1.0):
            raise ConfigError(f"drive.period = {period!r} s: expected 1e-5..1 s")
        if plant == "canopen":
            raise ConfigError("drive.plant = 'canopen': expected a simulated plant (sim, fmu)")
        if bandwidth is not None and not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ConfigError(f"drive.bandwidth = {bandwidth!r} Hz: expected > 0")
        self.spec = spec
        self.node_ids = tuple(ids)
        self.inner_steps = inner_steps
        self.units = DriveUnits(axis_scalings(spec, axes, key="drive.axes"))
        self._plant_name = plant
        self._plant_options = dict(plant_options or {})
        self._bandwidth = bandwidth
        self.arm = arm_from_spec(spec)
        q_init = spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        qd_init = np.zeros(N_JOINTS) if qd0 is None else np.asarray(qd0, dtype=float)
        for name, v in (("q0", q_init), ("qd0", qd_init)):
            if v.shape != (N_JOINTS,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"drive.{name} = {v!r}: expected {N_JOINTS} finite numbers")
        self._lock = threading.RLock()
        self.stats: dict[str, int] = dict.fromkeys(
            ("syncs", "sync_lost", "sync_duplicate", "sync_stale", "sync_malformed",
             "rpdo", "rpdo_malformed", "tpdo", "emcy", "nmt", "error_frames", "ignored",
             "callback_errors", "sync_timeouts", "c_syncs"), 0)
        # ---- per-axis drive state
        n = N_JOINTS
        self.state402 = [State.SWITCH_ON_DISABLED] * n
        self.mode = [c.MODES["cst"]] * n
        self.error_code = [0] * n
        self._cw = [0] * n
        self._target_torque = np.zeros(n)  # N·m at the joint
        self._torque_offset = np.zeros(n)
        self._target_position = q_init.copy()
        self._velocity_offset = np.zeros(n)
        self._target_velocity = np.zeros(n)
        self._max_torque = np.zeros(n)  # joint N·m, from 0x6072
        self._decel = np.full(n, 5.0)  # rad/s² or m/s², from 0x6085
        self._following_window = np.full(n, math.inf)
        self._q_hold = q_init.copy()  # brake / ramp reference
        self._v_ref = np.zeros(n)
        self._integral = np.zeros(n)
        self._tau = np.zeros(n)
        self._tau_sum = np.zeros(n)
        self.pos_counts = [0] * n
        self.vel_counts = [0] * n
        self.torque_pm = [0] * n
        self._last_counter: int | None = None
        self._sync_overflow: int | None = None  # cache of 0x1019 (None: read it again)
        self.sync_count = 0
        self._tpdos: list[list[_Pdo]] = [[] for _ in range(n)]
        self._rpdos: list[list[_Pdo]] = [[] for _ in range(n)]
        self._rx: dict[int, _Pdo] = {}
        # the SYNC in C (fast_sync.py) when every axis is in CST; rebuilt after a change
        # of the TPDOs or of the plant (stale), never with c_sync=False
        if not isinstance(c_sync, bool):
            raise ConfigError(f"drive.c_sync = {c_sync!r}: expected true or false")
        self._c_sync = c_sync
        self._fast: FastSync | None = None
        self._fast_stale = True
        self._fault_pending: list[tuple[int, int]] = []
        self._set = [self._setters(j) for j in range(n)]
        self._get = [self._getters(j) for j in range(n)]
        # ---- plant; the brakes hold the arm against gravity to begin with
        self.period = float(period)
        self._plant: ArmBackend = self._make_plant(self.period, q_init, qd_init)
        self._tau[:] = self.arm.gravload(q_init)
        self._integral[:] = self._tau / self._ki
        self._sample()
        # ---- bus and nodes
        self._own_bus = bus is None
        try:
            if bus is None:
                bus = can.Bus(interface=interface, channel=channel, bitrate=bitrate,
                              **dict(bus_options or {}))
        except (can.CanError, ValueError, OSError, ImportError) as err:
            self._plant.shutdown()
            raise BackendInitError(f"drive-sim: cannot open CAN interface {interface!r} "
                                   f"channel {channel!r}: {err}") from err
        if trace is not None:
            bus = TracingBus(bus, trace)
            self._own_bus = True  # the wrapper is ours; it closes the inner bus too
        self.bus: can.BusABC = bus
        self.network = canopen.Network(bus)
        self.nodes: list[Any] = []  # canopen.LocalNode (partly untyped)
        for j, nid in enumerate(self.node_ids):
            node: Any = canopen.LocalNode(nid, load_od(eds, nid))
            self.network.add_node(node)
            self.nodes.append(node)
            self._init_objects(j)
            node.add_read_callback(self._reader(j))
            node.add_write_callback(self._writer(j))
        self._sync_id = 0x80
        self._own_ids: set[int] = set()
        #: the drive's own echoed frames dropped by the bus's socket (udp_multicast)
        self.echo_filter = False
        self._drop_own_echoes()
        # udp_multicast: the frames read off the socket directly (SharedReceive's reader,
        # a third of bus.recv's cost); the Notifier only calls recv on it
        self._shared_rx = SharedReceive.of(bus)
        rx = self._shared_rx
        self.network.notifier = can.Notifier(
            cast(can.BusABC, rx) if rx is not None else bus,
            [SafeListener(self._on_frame, self._on_receive_problem,
                          after=rx.done if rx is not None else None)], timeout=0.1)
        self._last_sync = time.monotonic()  # of the last SYNC
        # armed by the first SYNC after an axis is enabled (as drives do): the set-up
        # between enabling and the first cycle is no lost SYNC
        self._sync_armed = False
        self._watchdog_stop = threading.Event()
        self._watchdog: threading.Thread | None = None
        if sync_watchdog:
            self._watchdog = threading.Thread(target=self._watch_sync, daemon=True,
                                              name="drive-sim sync watchdog")
        self._is_shutdown = False
        if self._watchdog is not None:
            self._watchdog.start()
        for node in self.nodes:  # boot-up, then PRE-OPERATIONAL with heartbeat
            node.nmt.send_command(0x81)
            node.nmt.send_command(0x80)

    # ---- set-up
    def _make_plant(self, period: float, q: NDArray[np.float64],
                    qd: NDArray[np.float64]) -> ArmBackend:
        from ..backends import open_backend

        h = period / self.inner_steps
        opts = {"h_internal": h} | self._plant_options
        try:
            plant = open_backend(self._plant_name, spec=self.spec, period=h, q0=q, qd0=qd,
                                 **opts)
        except TypeError as err:
            raise ConfigError(f"drive.plant_options for {self._plant_name!r}: {err}") from err
        plant.enable()
        self.h = h
        M = np.diag(self.arm.inertia(q)).copy()
        inner_rate = 1.0 / h
        f = self._bandwidth if self._bandwidth is not None else min(30.0, inner_rate / 20.0)
        w = 2.0 * math.pi * f
        self._kp, self._kd, self._ki = 3.0 * M * w * w, 3.0 * M * w, M * w ** 3
        wv = 2.0 * w
        self._kv, self._kiv = 2.0 * M * wv, M * wv * wv
        self._tau_limit = plant.tau_limit.copy()
        return plant

    def _init_objects(self, j: int) -> None:
        node, s = self.nodes[j], self.units.scalings[j]

        def put(index: int, sub: int, value: int) -> None:
            var = _variable(node.object_dictionary, index, sub)
            node.data_store.setdefault(index, {})[sub] = var.encode_raw(value)

        put(c.RATED_TORQUE, 0, round(1000.0 * s.rated_torque))
        put(c.POLARITY, 0, 0xC0 if s.gear_ratio < 0 else 0)
        if s.counts_per_metre is not None:
            put(c.COUNTS_PER_METRE, 0, round(s.counts_per_metre))
        else:
            put(c.ENCODER_RESOLUTION, 1, round(s.counts_per_rev or 0))
        from fractions import Fraction

        g = Fraction(abs(s.gear_ratio)).limit_denominator(1_000_000)
        put(c.GEAR_RATIO, 1, g.numerator)
        put(c.GEAR_RATIO, 2, g.denominator)
        put(c.INNER_STEPS, 0, self.inner_steps)
        put(c.CYCLE_PERIOD, 0, round(self.period * 1e6))
        put(c.QUICK_STOP_DECELERATION, 0, round(self._decel[j] * abs(self.units.pos_scale[j])))
        self._max_torque[j] = self._pm_to_torque(j, 1000)

    def _pm_to_torque(self, j: int, pm: float) -> float:
        return abs(pm * float(self.units.inv_torque_scale[j]))

    def _od_int(self, j: int, index: int, sub: int = 0) -> int:
        node = self.nodes[j]
        var = _variable(node.object_dictionary, index, sub)
        value: int = var.decode_raw(node.get_data(index, sub))
        return value

    # ---- live values for SDO reads, setpoints from SDO writes
    def _getters(self, j: int) -> dict[int, Callable[[], int]]:
        return {
            c.STATUSWORD: lambda: self.statusword(j),
            c.MODES_DISPLAY: lambda: self.mode[j],
            c.POSITION_ACTUAL: lambda: self.pos_counts[j],
            c.VELOCITY_ACTUAL: lambda: self.vel_counts[j],
            c.TORQUE_ACTUAL: lambda: self.torque_pm[j],
            c.ERROR_CODE: lambda: self.error_code[j],
            c.ERROR_REGISTER: lambda: 1 if self.error_code[j] else 0,
            c.CONTROLWORD: lambda: self._cw[j],
        }

    def _reader(self, j: int) -> Callable[..., int | None]:
        getters = self._get[j]

        def read(*, index: int, subindex: int, od: Any) -> int | None:
            get = getters.get(index)
            return get() if get is not None and subindex == 0 else None

        return read

    def _setters(self, j: int) -> dict[int, Callable[[int], None]]:
        u = self.units

        def target(arr: NDArray[np.float64], scale: float) -> Callable[[int], None]:
            def put(v: int) -> None:
                arr[j] = v * scale
            return put

        return {
            c.CONTROLWORD: lambda v: self._controlword(j, v),
            c.TARGET_TORQUE: target(self._target_torque, float(u.inv_torque_scale[j])),
            c.TORQUE_OFFSET: target(self._torque_offset, float(u.inv_torque_scale[j])),
            c.TARGET_POSITION: target(self._target_position, float(u.inv_pos_scale[j])),
            c.VELOCITY_OFFSET: target(self._velocity_offset, float(u.inv_pos_scale[j])),
            c.TARGET_VELOCITY: target(self._target_velocity, float(u.inv_pos_scale[j])),
            c.MODES_OF_OPERATION: lambda v: self._set_mode(j, v),
        }

    def _writer(self, j: int) -> Callable[..., None]:
        setters = self._set[j]

        def write(*, index: int, subindex: int, od: Any, data: bytes) -> None:
            with self._lock:
                if index == c.SYNC_OVERFLOW:
                    self._sync_overflow = None  # canopen stores the value after this call
                self._on_sdo_write(j, setters, index, subindex, od, data)

        return write

    def _on_sdo_write(self, j: int, setters: dict[int, Callable[[int], None]], index: int,
                      sub: int, od: Any, data: bytes) -> None:
        value = od.decode_raw(data)
        if index in setters and sub == 0:
            setters[index](value)
        elif index == c.MAX_TORQUE:
            self._max_torque[j] = self._pm_to_torque(j, value)
        elif index == c.QUICK_STOP_DECELERATION:
            if value <= 0:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self._decel[j] = value / abs(self.units.pos_scale[j])
        elif index == c.FOLLOWING_ERROR_WINDOW:
            self._following_window[j] = (math.inf if value == 0xFFFFFFFF
                                         else value * abs(self.units.inv_pos_scale[j]))
        elif (index == c.QUICK_STOP_OPTION and not -32768 <= value <= 8) or \
                (index == c.SYNC_OVERFLOW and value not in (0, *range(2, 241))):
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        elif index == c.CYCLE_PERIOD:
            self._set_period(value)
        elif index in (c.RPDO_MAP, c.RPDO_MAP + 1, c.TPDO_MAP, c.TPDO_MAP + 1):
            self._check_mapping(j, index, sub, value)

    def _set_mode(self, j: int, value: int) -> None:
        if value not in c.MODE_NAMES:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        if value != self.mode[j]:
            self.mode[j] = value
            self._integral[j] = self._tau[j] / self._ki[j]  # bumpless
            q = self._plant.state.q
            self._target_position[j] = q[j]
            self._q_hold[j] = q[j]

    def _set_period(self, us: int) -> None:
        if us == 0:  # CiA 301: not used; the plant keeps its step
            return
        if not 10 <= us <= 1_000_000:
            raise SdoAbortedError(ABORT_VALUE_RANGE)
        period = us / 1e6
        if period == self.period:
            return
        if any(s in c.POWERED for s in self.state402):
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        st = self._plant.state
        q, qd = st.q.copy(), st.qd.copy()
        old = self._plant
        self._plant = self._make_plant(period, q, qd)
        self._fast_stale = True
        old.shutdown()
        self.period = period
        for j in range(N_JOINTS):
            node = self.nodes[j]
            var = _variable(node.object_dictionary, c.CYCLE_PERIOD, 0)
            node.data_store.setdefault(c.CYCLE_PERIOD, {})[0] = var.encode_raw(us)
        log.info("drive-sim: SYNC period %g s, plant step %g s", period, self.h)

    def _check_mapping(self, j: int, index: int, sub: int, value: int) -> None:
        od = self.nodes[j].object_dictionary
        receive = index < c.TPDO_MAP
        if sub == 0:
            if value > 8:
                raise SdoAbortedError(ABORT_PDO_LENGTH)
            bits = sum(self._od_int(j, index, s) & 0xFF for s in range(1, value + 1))
            if bits > 64:
                raise SdoAbortedError(ABORT_PDO_LENGTH)
            return
        if value == 0:
            return
        obj, osub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        try:
            var = _variable(od, obj, osub)
        except KeyError as err:
            raise SdoAbortedError(ABORT_CANNOT_MAP) from err
        if not var.pdo_mappable or len(var) != bits or \
                (receive and not var.writable) or (not receive and not var.readable):
            raise SdoAbortedError(ABORT_CANNOT_MAP)

    # ---- CiA 402
    def statusword(self, j: int) -> int:
        """The statusword of axis ``j`` (0-based)."""
        return c.STATUSWORD_OF[self.state402[j]]

    def _enter(self, j: int, new: State) -> None:
        old = self.state402[j]
        if new is old:
            return
        st = self._plant.state
        if new in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE) or \
                (new not in c.POWERED and old in c.POWERED) or \
                (new is State.OPERATION_ENABLED and old is not State.QUICK_STOP_ACTIVE):
            self._q_hold[j] = st.q[j]
            self._v_ref[j] = st.qd[j] if new in (State.QUICK_STOP_ACTIVE,
                                                  State.FAULT_REACTION_ACTIVE) else 0.0
            self._integral[j] = self._tau[j] / self._ki[j]  # bumpless
        if new is State.OPERATION_ENABLED:
            self._sync_armed = False  # until its first SYNC
            if self._c_sync:
                # built now, while the master enables the axes, not at the first SYNC:
                # building takes 1-4 ms here, longer than a 1 kHz cycle's wait for its
                # feedback, and three such cycles trip the master's feedback watchdog
                self._fast_sync()
        self.state402[j] = new
        log.debug("drive-sim node %d: %s -> %s", self.node_ids[j], old.value, new.value)

    @property
    def sync_timeout(self) -> float:
        """The SYNC watchdog's timeout, s (inf: off)."""
        if not self.sync_watchdog:
            return math.inf
        return max(self.sync_watchdog * self.period, SYNC_WATCHDOG_FLOOR)

    def _watch_sync(self) -> None:
        """Fault every enabled axis when no SYNC came for :attr:`sync_timeout`."""
        while not self._watchdog_stop.wait(min(self.sync_timeout / 4, 0.05)):
            with self._lock:
                late = time.monotonic() - self._last_sync
                timeout = self.sync_timeout
                if not self._sync_armed or late <= timeout:
                    continue
                enabled = [j for j, st in enumerate(self.state402)
                           if st is State.OPERATION_ENABLED]
                if not enabled:
                    continue
                self.stats["sync_timeouts"] += 1
                log.warning("drive-sim: no SYNC for %.3f s (watchdog %.3f s): axes %s fault",
                            late, timeout, ", ".join(str(self.node_ids[j]) for j in enabled))
                for j in enabled:
                    self._fault(j, EMCY_SYNC_LOST)

    def _controlword(self, j: int, cw: int) -> None:
        qs_option = self._od_int(j, c.QUICK_STOP_OPTION)
        new = c.next_state(self.state402[j], cw, self._cw[j], qs_option)
        if self.state402[j] is State.FAULT and new is not State.FAULT:
            self.error_code[j] = 0
            self.nodes[j].emcy.reset(0)
            self.stats["emcy"] += 1
        self._cw[j] = cw
        self._enter(j, new)
        self._transmit(sync=False)

    def inject_fault(self, node_id: int, code: int = 0x5530) -> None:
        """Raise an internal fault on ``node_id``: EMCY ``code``, then the fault reaction."""
        with self._lock:
            self._fault(self.node_ids.index(node_id), code)

    def _fault(self, j: int, code: int) -> None:
        if self.state402[j] in (State.FAULT, State.FAULT_REACTION_ACTIVE):
            return
        self.error_code[j] = code
        node = self.nodes[j]
        history = node.data_store.setdefault(c.ERROR_FIELD, {})
        count = min(8, int.from_bytes(history.get(0, b"\0"), "little") + 1)
        for s in range(count, 1, -1):
            history[s] = history.get(s - 1, bytes(4))
        history[1] = struct.pack("<I", code)
        history[0] = bytes([count])
        powered = self.state402[j] in c.POWERED
        self._enter(j, State.FAULT_REACTION_ACTIVE if powered else State.FAULT)
        try:
            node.emcy.send(code, 0x01)
            self.stats["emcy"] += 1
        except can.CanError as err:
            log.error("drive-sim node %d: cannot send EMCY 0x%04X: %s", node.id, code, err)
        self._transmit(sync=False)

    # ---- NMT
    def _on_nmt(self, data: bytes | bytearray) -> None:
        if len(data) != 2:
            self.stats["ignored"] += 1
            return
        cmd, target = data[0], data[1]
        if cmd not in (0x01, 0x02, 0x80, 0x81, 0x82):
            self.stats["ignored"] += 1
            return
        self.stats["nmt"] += 1
        for j, node in enumerate(self.nodes):
            if target not in (0, node.id):
                continue
            was = node.nmt._state
            if cmd in (0x81, 0x82):
                if self.state402[j] in c.POWERED:
                    self._enter(j, State.SWITCH_ON_DISABLED)
                if cmd == 0x81:
                    node.data_store.clear()
                    self._sync_overflow = None
                    self._init_objects(j)
                    self.state402[j] = State.SWITCH_ON_DISABLED
                    self.error_code[j] = 0
                self._tpdos[j] = []
                self._fast_stale = True
                node.nmt.send_command(0x81)
                node.nmt.send_command(0x80)
            else:
                node.nmt.send_command(cmd)
                now = node.nmt._state
                if now == NMT_OPERATIONAL and was != NMT_OPERATIONAL:
                    self._compile(j)
                elif now != NMT_OPERATIONAL and was == NMT_OPERATIONAL:
                    self._tpdos[j] = []
                    self._fast_stale = True
                    if self.state402[j] in c.POWERED:
                        self._fault(j, EMCY_COMMUNICATION)
        self._rx = {p.cob_id: p for j, node in enumerate(self.nodes)
                    if node.nmt._state == NMT_OPERATIONAL for p in self._rpdos[j]}
        self._drop_own_echoes()

    def _drop_own_echoes(self) -> None:
        """On ``udp_multicast`` the drive's own frames come back to it: the bus's socket
        drops them (its TPDOs, heartbeats, SDO answers, EMCYs: ids only its nodes send),
        so the receive thread wakes for the master's frames only."""
        own = {p.cob_id for tx in self._tpdos for p in tx} | {
            base + nid for nid in self.node_ids for base in (0x80, 0x580, 0x700)}
        if own != self._own_ids:
            self._own_ids = own
            self.echo_filter = drop_frames(self.bus, own)

    def _compile_map(self, j: int, comm: int, mapping: int, receive: bool) -> _Pdo | None:
        cob = self._od_int(j, comm, 1)
        if cob & 0x80000000:
            return None
        od = self.nodes[j].object_dictionary
        fmt, objects = "<", []
        for s in range(1, self._od_int(j, mapping, 0) + 1):
            entry = self._od_int(j, mapping, s)
            index, sub, bits = entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF
            var = _variable(od, index, sub)
            signed = var.data_type in (canopen.objectdictionary.INTEGER8,
                                       canopen.objectdictionary.INTEGER16,
                                       canopen.objectdictionary.INTEGER32)
            fmt += (_SIGNED if signed else _UNSIGNED)[bits]
            objects.append(index)
        codec = struct.Struct(fmt)
        timer = self._od_int(j, comm, 5) / 1000.0
        msg = fast_message(cob & 0x7FF, bytes(codec.size))
        if receive:
            access: tuple[Any, ...] = tuple(self._set[j].get(i) for i in objects)
        else:
            access = tuple(self._get[j].get(i) or _no_live_value(i) for i in objects)
        return _Pdo(j, cob & 0x7FF, self._od_int(j, comm, 2), timer, codec, tuple(objects), msg,
                    access)

    def _compile(self, j: int) -> None:
        rx = [p for i in range(2) if (p := self._compile_map(j, c.RPDO_COMM + i,
                                                            c.RPDO_MAP + i, True))]
        tx = [p for i in range(2) if (p := self._compile_map(j, c.TPDO_COMM + i,
                                                            c.TPDO_MAP + i, False))]
        self._rpdos[j] = rx
        self._tpdos[j] = tx
        self._fast_stale = True
        self._sync_id = self._od_int(j, c.COB_ID_SYNC) & 0x7FF

    # ---- the cyclic path
    def _on_rpdo(self, pdo: _Pdo, data: bytes | bytearray) -> None:
        j = pdo.axis
        if len(data) != pdo.codec.size:
            self.stats["rpdo_malformed"] += 1
            self._fault(j, EMCY_PDO_LENGTH)
            return
        self.stats["rpdo"] += 1
        for set_value, value in zip(pdo.access, pdo.codec.unpack(data), strict=True):
            if set_value is not None:
                set_value(value)

    def _on_sync(self, data: bytes | bytearray) -> None:
        if len(data) > 1:
            self.stats["sync_malformed"] += 1
            return
        n = 1
        if len(data) == 1:
            counter = data[0]
            overflow = self._sync_overflow
            if overflow is None:  # read once per change of 0x1019 (not per SYNC)
                overflow = self._sync_overflow = self._od_int(0, c.SYNC_OVERFLOW) or 240
            if self._last_counter is not None:
                d = (counter - self._last_counter) % overflow
                if d == 0:
                    self.stats["sync_duplicate"] += 1
                    return
                if d > overflow // 2:
                    self.stats["sync_stale"] += 1
                    return
                n = d
            self._last_counter = counter
        if n > 1:
            self.stats["sync_lost"] += n - 1
        self._last_sync = time.monotonic()
        self._sync_armed = True
        self.stats["syncs"] += 1
        self.sync_count += n
        periods = min(n, MAX_CATCH_UP)
        if not (self._c_sync and self._cst_only() and self._sync_in_c(periods)):
            self._step(periods)
            self._transmit(sync=True)
        collect_young()  # the TPDOs are out: the young garbage now (realtime.py)

    def _fast_sync(self) -> FastSync | None:
        """The C SYNC for the PDOs as mapped now (rebuilt once after any change)."""
        if self._fast_stale:
            self._fast_stale = False
            self._fast = FastSync.build(
                self._plant, self._tpdos, self.bus, inner_steps=self.inner_steps,
                target_torque=self._target_torque, torque_offset=self._torque_offset,
                max_torque=self._max_torque, tau_limit=self._tau_limit, tau=self._tau,
                pos_scale=self.units.pos_scale, torque_scale=self.units.torque_scale)
        return self._fast

    def _sync_in_c(self, periods: int) -> bool:
        """The CST SYNC (``_step``'s fast path and the synchronous TPDOs) in one C call;
        False (nothing done) where the C does not serve this drive or refused before
        writing anything: the Python path then runs it, and raises what it raises."""
        fast = self._fast_sync()
        if fast is None or self._is_shutdown:
            return False
        rc, sent = fast.sync(self.sync_count, periods)
        if rc in (fast_sync.NOT_FINITE, fast_sync.BAD_ARGS):
            return False
        if rc == fast_sync.PLANT_FAILED:
            raise ModelEvalError("acs_drive_sync: the plant's period failed (acs_plant_period)")
        fast.plant.count_periods(periods * self.inner_steps)
        self.stats["c_syncs"] += 1
        self._tau_sum[:] = self._tau
        self.pos_counts = fast.pos.tolist()
        self.vel_counts = fast.vel.tolist()
        self.torque_pm = fast.torque.tolist()
        if rc == fast_sync.RANGE:  # the plant has advanced; the Python path says why
            self._transmit(sync=True)
            return True
        if fast.sends:
            self.stats["tpdo"] += sent
            if rc == fast_sync.SEND_FAILED:
                err = fast.send_errno
                log.error("drive-sim: sent %d of %d TPDOs of SYNC %d: %s", sent,
                          len(fast.due), self.sync_count, os.strerror(err) if err else "short")
        else:
            for p in fast.due:
                self._send_tpdo(p)
        self._transmit(sync=True, acyclic_only=True)
        return True

    def _step(self, periods: int) -> None:
        plant, h = self._plant, self.h
        n_inner = periods * self.inner_steps
        if self._cst_only():
            # Every axis in CST: the torque is the setpoint, constant over the period
            # (no integrator), so the general loop below reduces to this; same steps.
            tau = self._tau
            np.add(self._target_torque, self._torque_offset, out=tau)
            limit = np.minimum(self._max_torque, self._tau_limit)
            np.clip(tau, -limit, limit, out=tau)
            plant.write_torque(tau)
            plant.advance_periods(n_inner)  # sim: one C call for the whole SYNC period
            self._tau_sum[:] = tau
            self._sample()
            return
        st = plant.state
        q, qd = st.q, st.qd
        oe = [s is State.OPERATION_ENABLED for s in self.state402]
        ramp = np.array([s in (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)
                         for s in self.state402])
        cst = np.array([o and m == 10 for o, m in zip(oe, self.mode, strict=True)])
        csv = np.array([o and m == 9 for o, m in zip(oe, self.mode, strict=True)])
        csp = np.array([o and m == 8 for o, m in zip(oe, self.mode, strict=True)])
        hold = ~(cst | csv | csp | ramp)
        pos = csp | ramp | hold
        inc = np.zeros(N_JOINTS)
        limit = np.where(hold, self._tau_limit, np.minimum(self._max_torque, self._tau_limit))
        tau = self._tau
        self._tau_sum[:] = 0.0
        for i in range(n_inner):
            tau[:] = 0.0
            inc[:] = 0.0
            if cst.any():
                tau[cst] = (self._target_torque + self._torque_offset)[cst]
            if csv.any():
                ev = self._target_velocity - qd
                inc[csv] = ev[csv] * h
                self._integral[csv] += inc[csv]
                tau[csv] = (self._kv * ev + self._kiv * self._integral + self._torque_offset)[csv]
            if ramp.any():
                dv = np.minimum(np.abs(self._v_ref), self._decel * h)
                self._v_ref[ramp] -= (np.sign(self._v_ref) * dv)[ramp]
                self._q_hold[ramp] += self._v_ref[ramp] * h
            if pos.any():
                q_r = np.where(csp, self._target_position + self._velocity_offset * (i + 1) * h,
                               self._q_hold)
                v_r = np.where(csp, self._velocity_offset, np.where(ramp, self._v_ref, 0.0))
                e = q_r - q
                inc[pos] = e[pos] * h
                self._integral[pos] += inc[pos]
                tau[pos] = (self._kp * e + self._kd * (v_r - qd) + self._ki * self._integral)[pos]
                if csp.any() and np.any(np.abs(e[csp]) > self._following_window[csp]):
                    for a in np.flatnonzero(csp & (np.abs(e) > self._following_window)):
                        self._fault_pending.append((int(a), EMCY_FOLLOWING_ERROR))
            np.clip(tau, -limit, limit, out=tau)
            # anti-windup: an integrator does not grow while its axis saturates
            sat = np.abs(tau) >= limit
            if sat.any():
                self._integral[sat] -= inc[sat]
            plant.write_torque(tau)
            plant.advance()
            q, qd = st.q, st.qd
            self._tau_sum += tau
        self._tau_sum /= n_inner
        for a in np.flatnonzero(ramp):
            axis = int(a)
            if self._v_ref[axis] == 0.0:
                if self.state402[axis] is State.FAULT_REACTION_ACTIVE:
                    self._enter(axis, State.FAULT)
                elif self._od_int(axis, c.QUICK_STOP_OPTION) not in c.QUICK_STOP_STAYS:
                    self._enter(axis, State.SWITCH_ON_DISABLED)
        while self._fault_pending:
            j, code = self._fault_pending.pop()
            self._fault(j, code)
        self._sample()

    def _cst_only(self) -> bool:
        """Every axis enabled in cyclic synchronous torque (the fast path of ``_step``)."""
        return all(s is State.OPERATION_ENABLED for s in self.state402) and \
            all(m == c.MODES["cst"] for m in self.mode)

    def _sample(self) -> None:
        st = self._plant.state
        u = self.units
        self.pos_counts = np.rint(st.q * u.pos_scale).astype(np.int64).tolist()
        self.vel_counts = np.rint(st.qd * u.pos_scale).astype(np.int64).tolist()
        pm = np.clip(np.rint(self._tau_sum * u.torque_scale), -32767, 32767)
        self.torque_pm = pm.astype(np.int64).tolist()

    def _transmit(self, *, sync: bool, acyclic_only: bool = False) -> None:
        if self._is_shutdown:
            return
        now = time.monotonic()
        for j in range(N_JOINTS):
            pdos = self._tpdos[j]
            if not pdos:
                continue
            for p in pdos:
                if p.cyclic:
                    if acyclic_only or not (sync and self.sync_count % p.trans_type == 0):
                        continue
                    # packed in place: every bus copies (or writes out) a frame in send()
                    p.codec.pack_into(p.msg.data, 0, *[get() for get in p.access])
                    p.last_time = now
                else:
                    data = p.codec.pack(*[get() for get in p.access])
                    if data == p.last and not (
                            p.event_timer and now - p.last_time >= p.event_timer):
                        continue
                    p.msg.data[:] = data
                    p.last, p.last_time = data, now
                self._send_tpdo(p)

    def _send_tpdo(self, p: _Pdo) -> None:
        try:
            self.bus.send(p.msg, timeout=max(self.period, 1e-3))
            self.stats["tpdo"] += 1
        except can.CanError as err:
            log.error("drive-sim node %d: cannot send TPDO 0x%03X: %s",
                      self.node_ids[p.axis], p.cob_id, err)

    # ---- frame entry point (receive thread)
    def _on_receive_problem(self, msg: can.Message | None, err: Exception) -> None:
        """A frame the drive could not handle, or a receive error: counted and logged,
        never raised into the receive thread (see SafeListener)."""
        self.stats["callback_errors"] += 1
        if msg is None:
            log.error("drive-sim: bus receive error: %s", err)
        else:
            log.warning("drive-sim: frame 0x%03X %s not handled: %s: %s", msg.arbitration_id,
                        bytes(msg.data).hex(), type(err).__name__, err)

    def _on_frame(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.stats["error_frames"] += 1
            return
        if msg.is_extended_id or msg.is_remote_frame or msg.is_fd:
            self.stats["ignored"] += 1
            return
        cid = msg.arbitration_id
        with self._lock:
            if cid == self._sync_id:
                self._on_sync(msg.data)
            elif cid == 0:
                self._on_nmt(msg.data)
            elif (pdo := self._rx.get(cid)) is not None:
                self._on_rpdo(pdo, msg.data)
            else:
                self.network.notify(cid, msg.data, msg.timestamp)

    # ---- public
    @property
    def plant(self) -> ArmBackend:
        """The arm plant all axes share."""
        return self._plant

    @property
    def q(self) -> NDArray[np.float64]:
        """Joint positions of the plant now (a copy), rad or m."""
        with self._lock:
            return self._plant.state.q.copy()

    def nmt_state(self, node_id: int) -> str:
        """The NMT state of ``node_id`` (canopen's names)."""
        return str(self.nodes[self.node_ids.index(node_id)].nmt.state)

    def state_of(self, node_id: int) -> State:
        """The CiA 402 state of ``node_id``."""
        return self.state402[self.node_ids.index(node_id)]

    @property
    def is_shutdown(self) -> bool:
        """True once :meth:`shutdown` has run."""
        return self._is_shutdown

    def shutdown(self) -> None:
        """Stop heartbeats and the receive thread, release the bus (if ours) and the plant.

        Idempotent.
        """
        if self._is_shutdown:
            return
        self._is_shutdown = True
        self._watchdog_stop.set()
        if self._watchdog is not None:
            self._watchdog.join(timeout=2.0)
        for node in self.nodes:
            node.nmt.stop_heartbeat()
        if self.network.notifier is not None:
            self.network.notifier.stop(2.0)
        if self._shared_rx is not None:
            self._shared_rx.close()
        if self._own_bus:
            self.bus.shutdown()
        self._plant.shutdown()

    def __enter__(self) -> SimulatedDrive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()
