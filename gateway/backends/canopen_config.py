"""The ``canopen`` backend's options: checked, completed and grouped before anything opens.

A RUN.toml's ``[backend_options]`` is a flat table of keys, the way python-can's
``can.Bus(**kwargs)`` takes them. :meth:`CanopenConfig.from_options` checks every key
and value (an unknown key is an error naming the nearest known one), resolves the
defaults that derive from the cycle, and groups the result into four frozen parts: the
bus (:class:`BusConfig`), the CiA 402 drives (:class:`Cia402Config`), the watchdogs
(:class:`WatchdogConfig`) and the pacing (:class:`PacingConfig`). The backend reads
its options only from these.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import can

from armcosim.models.robot import N_JOINTS, RobotSpec
from armcosim.models.values import finite_number

from ..can.faults import FaultConfig
from ..can.realtime import check_cpu_latency
from ..can.units import DriveUnits, axis_scalings
from ..checks import did_you_mean
from ..errors import ConfigError

KEY = "backend_options"
MODES = ("cst", "csv", "csp")
UNKNOWN_REACTIONS = ("stop", "warn", "ignore")
PDO_MAPPINGS = ("auto", "write", "read")
#: EMCY policies: "fault": an EMCY is recorded, and the axes stop when a drive reports
#: FAULT in its statusword (a warning EMCY, the drive still enabled, stops nothing);
#: "stop": any EMCY with an error code stops every axis
EMCY_POLICIES = ("fault", "stop")


@dataclass(frozen=True)
class BusConfig:
    """The python-can bus: ``can.Bus(interface=..., channel=..., bitrate=..., **options)``.

    ``interface`` None uses python-can's configuration files and environment (checked:
    they must name one). ``bitrate`` (bit/s) is also the bus-load check's;
    ``data_bitrate`` (bit/s) and ``fd`` serve that check only. ``trace`` logs every
    frame to an ASC/BLF file; ``faults`` (with ``fault_seed``) injects faults between
    the backend and its bus.
    """

    interface: str | None
    channel: Any
    bitrate: int | None
    options: Mapping[str, Any]
    data_bitrate: int | None
    fd: bool
    trace: Path | None
    faults: FaultConfig | None
    fault_seed: int


@dataclass(frozen=True)
class Cia402Config:
    """The drives: one node per joint, joint 1 first, and how they are set up.

    ``mode``: ``cst``, ``csv`` or ``csp``. ``eds``/``dcf``: the drives' description (a
    DCF's values are downloaded at set-up). ``units``: counts, gear ratios and rated
    torques per axis (from ``axes`` and the robot file). ``pdo_mapping``: ``auto``,
    ``write`` or ``read``. ``sync_counter``: 0 (no counter, 0x1019 untouched) or 2..240.
    ``quick_stop_option``: 0x605A where the drive has it. ``csv_kp``: the outer position
    loop's gain in csv, 1/s. ``q0_tolerance``: largest start distance from ``q0``.
    """

    node_ids: tuple[int, ...]
    mode: str
    eds: Path | None
    dcf: Path | None
    units: DriveUnits
    pdo_mapping: str
    sync_counter: int
    quick_stop_option: int
    csv_kp: float
    q0_tolerance: float


@dataclass(frozen=True)
class WatchdogConfig:
    """What the gateway watches and how long it waits, in s.

    ``feedback_timeout``: wait for a cycle's TPDOs (one that comes later, before the
    next SYNC, is late: taken in the next cycle with its age); ``watchdog_cycles``:
    consecutive periods an axis may send no feedback at all.
    ``heartbeat_period``/``heartbeat_timeout``: the drives' producer time (0x1017; 0: no
    node monitoring) and the gateway's timeout.
    ``master_heartbeat`` (0: off), ``master_node_id``, ``consumer_timeout``: the
    gateway's own heartbeat and the consumer time written to each drive's 0x1016.
    ``sdo_timeout``, ``state_timeout``: SDO answers, CiA 402 / NMT transitions.
    ``emcy``, ``unknown_frames``: reactions. ``plausible_speed``: per joint, rad/s or m/s.
    """

    feedback_timeout: float
    watchdog_cycles: int
    heartbeat_period: float
    heartbeat_timeout: float
    master_heartbeat: float
    master_node_id: int
    consumer_timeout: float
    sdo_timeout: float
    state_timeout: float
    emcy: str
    unknown_frames: str
    plausible_speed: tuple[float, ...]


@dataclass(frozen=True)
class PacingConfig:
    """SYNC on wall-clock deadlines or as fast as the loop cycles.

    ``spin``: busy-wait this long (s) before each deadline. ``realtime``: a
    :class:`~armcosim.gateway.can.realtime.RealtimeSession` from enable to shutdown with
    ``switch_interval`` s and the CPU wake-up latency ``cpu_latency`` s asked of the
    kernel (None: not asked). ``timing_capacity``: cycles whose SYNC send times and
    feedback latencies are kept.
    """

    pace: bool
    spin: float
    realtime: bool
    switch_interval: float | None
    timing_capacity: int
    cpu_latency: float | None = None


@dataclass(frozen=True)
class CanopenConfig:
    """Every option of the ``canopen`` backend, checked (see the module docstring)."""

    bus: BusConfig
    cia402: Cia402Config
    watchdog: WatchdogConfig
    pacing: PacingConfig

    @classmethod
    def from_options(cls, spec: RobotSpec, period: float,
                     options: Mapping[str, Any]) -> CanopenConfig:
        """Check the flat options of ``[backend_options]`` and group them.

        ``period`` is the SYNC period, s. Every problem is a ``ConfigError`` naming
        the key, the value and what was expected.
        """
        from . import CANOPEN_OPTIONS

        unknown = [k for k in options if k not in CANOPEN_OPTIONS]
        if unknown:
            hints = [f"{KEY}.{k}{did_you_mean(k, CANOPEN_OPTIONS)}" for k in unknown]
            raise ConfigError(f"unknown option{'s' if len(unknown) > 1 else ''} "
                              f"{', '.join(hints)}: the canopen backend takes "
                              f"{', '.join(CANOPEN_OPTIONS)}")
        return _resolve(spec, period, **options)


def check_options(spec: RobotSpec, period: float, options: Mapping[str, Any]) -> None:
    """Check a run's ``[backend_options]`` for ``canopen`` when its file is parsed."""
    CanopenConfig.from_options(spec, period, options)


def number(key: str, value: Any, *, minimum: float = 0.0, allow_zero: bool = False) -> float:
    """A finite number > ``minimum`` (>= with ``allow_zero``), else a ``ConfigError``."""
    x = finite_number(value)
    if x is None or x < minimum or (x == minimum and not allow_zero):
        rel = ">=" if allow_zero else ">"
        raise ConfigError(f"{KEY}.{key} = {value!r}: expected a finite number {rel} {minimum}")
    return x


def _integer(key: str, value: Any, low: int, high: int) -> int:
    if not (isinstance(value, int) and not isinstance(value, bool) and low <= value <= high):
        raise ConfigError(f"{KEY}.{key} = {value!r}: expected an integer in {low}..{high}")
    return value


def check_node_ids(node_ids: Sequence[int]) -> list[int]:
    """The drives' node ids: one per joint, distinct, 1..127."""
    ids = list(node_ids)
    if len(ids) != N_JOINTS or len(set(ids)) != N_JOINTS or \
            not all(isinstance(n, int) and 1 <= n <= 127 for n in ids):
        raise ConfigError(f"{KEY}.node_ids = {node_ids!r}: expected {N_JOINTS} distinct "
                          "node ids in 1..127")
    return ids


def python_can_configured() -> bool:
    """True if python-can's configuration (files, environment) names an interface."""
    try:
        can.util.load_config()
    except (can.CanInterfaceNotImplementedError, ValueError, OSError):
        return False
    return True


def _resolve(
    spec: RobotSpec,
    period: float,
    *,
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
    pdo_mapping: str = "auto",
    pace: bool | None = None,
    spin: float = 0.0,
    feedback_timeout: float | None = None,
    watchdog_cycles: int = 3,
    heartbeat_period: float | None = None,
    heartbeat_timeout: float | None = None,
    master_heartbeat: float | None = None,
    master_node_id: int = 127,
    consumer_timeout: float | None = None,
    sdo_timeout: float = 0.3,
    state_timeout: float = 1.0,
    q0_tolerance: float = 0.05,
    sync_counter: int = 240,
    quick_stop_option: int = 6,
    emcy: str = "fault",
    unknown_frames: str = "stop",
    plausible_speed: Sequence[float] | None = None,
    csv_kp: float = 20.0,
    trace: str | Path | None = None,
    faults: FaultConfig | Mapping[str, Any] | None = None,
    fault_seed: int = 0,
    timing_capacity: int = 0,
    realtime: bool | None = None,
    switch_interval: float | None = 1e-4,
    cpu_latency: float | bool | None = False,
) -> CanopenConfig:
    if mode not in MODES:
        raise ConfigError(f"{KEY}.mode = {mode!r}: expected one of {', '.join(MODES)}")
    ids = check_node_ids(node_ids)
    for key, value, allowed in (("unknown_frames", unknown_frames, UNKNOWN_REACTIONS),
                                ("pdo_mapping", pdo_mapping, PDO_MAPPINGS),
                                ("emcy", emcy, EMCY_POLICIES)):
        if value not in allowed:
            raise ConfigError(f"{KEY}.{key} = {value!r}: expected one of "
                              f"{', '.join(allowed)}")
    _integer("watchdog_cycles", watchdog_cycles, 1, 1000)
    if not (isinstance(sync_counter, int) and (sync_counter == 0 or
                                               2 <= sync_counter <= 240)):
        raise ConfigError(f"{KEY}.sync_counter = {sync_counter!r}: expected 0 or 2..240")
    if not (isinstance(master_node_id, int) and 1 <= master_node_id <= 127) or \
            master_node_id in ids:
        raise ConfigError(f"{KEY}.master_node_id = {master_node_id!r}: expected a node id "
                          f"in 1..127 that no drive uses (node_ids = {ids})")
    _integer("quick_stop_option", quick_stop_option, -32768, 32767)  # 0x605A is INT16
    _integer("fault_seed", fault_seed, 0, 2**63 - 1)
    _integer("timing_capacity", timing_capacity, 0, 10**8)
    us = period * 1e6
    if round(us) < 1 or abs(us - round(us)) > 1e-6 * us:
        raise ConfigError(f"period = {period!r} s: expected a whole number of µs "
                          "(CiA 301 object 0x1006)")
    # heartbeats derive from the cycle: 10 periods (at least 10 ms), 5 of them to time out
    derived_hb = max(10, round(10e3 * period)) / 1000.0  # s, whole ms
    hb = derived_hb if heartbeat_period is None else (
        0.0 if heartbeat_period == 0 else number("heartbeat_period", heartbeat_period,
                                                 minimum=1e-3))
    hb_timeout = (5.0 * (hb or derived_hb) if heartbeat_timeout is None else
                  number("heartbeat_timeout", heartbeat_timeout))
    if hb_timeout <= hb:
        raise ConfigError(f"{KEY}.heartbeat_timeout = {heartbeat_timeout!r} s: expected "
                          f"more than heartbeat_period = {hb!r} s")
    master = (hb or derived_hb) if master_heartbeat is None else (
        0.0 if master_heartbeat == 0 else number("master_heartbeat", master_heartbeat,
                                                 minimum=1e-3))
    consumer = 5.0 * master if consumer_timeout is None else \
        number("consumer_timeout", consumer_timeout)
    if master and consumer <= master:
        raise ConfigError(f"{KEY}.consumer_timeout = {consumer_timeout!r} s: expected "
                          f"more than master_heartbeat = {master!r} s")
    for name, seconds in (("heartbeat_period", hb), ("master_heartbeat", master),
                          ("consumer_timeout", consumer)):
        if seconds > 65.535:
            raise ConfigError(f"{KEY}.{name} = {seconds!r} s: expected at most 65.535 s "
                              "(a 16-bit count of ms)")
    if interface is None and not python_can_configured():
        raise ConfigError(
            f"{KEY}.interface is not set and python-can's configuration names no "
            "interface: backend 'canopen' drives real (or separately simulated) drives "
            "and needs a CAN bus (interface = 'socketcan', 'pcan', 'socketcand', "
            "'udp_multicast', ...); for simulated drives in this process use backend "
            "'canopen-sim'")
    paced = True if pace is None else bool(pace)
    if feedback_timeout is None:
        feedback_timeout = 0.6 * period if paced else 0.02
    if plausible_speed is None:
        speed = [2.0 * j.qd_max if j.qd_max is not None else (20.0 if j.type == "R" else 5.0)
                 for j in spec.joints]
    else:
        if isinstance(plausible_speed, str | bytes) or len(plausible_speed) != N_JOINTS:
            raise ConfigError(f"{KEY}.plausible_speed = {plausible_speed!r}: expected "
                              f"{N_JOINTS} speeds")
        speed = [number(f"plausible_speed[{i}]", v)
                 for i, v in enumerate(plausible_speed, start=1)]
    for key, path in (("eds", eds), ("dcf", dcf)):
        if path is not None and not Path(path).is_file():
            raise ConfigError(f"{KEY}.{key} = {str(path)!r}: no such file")
    if bus_options is not None and not isinstance(bus_options, Mapping):
        raise ConfigError(f"{KEY}.bus_options = {bus_options!r}: expected a table of "
                          "can.Bus keywords")
    if bitrate is not None:
        _integer("bitrate", bitrate, 1, 10**7)
    if data_bitrate is not None:
        _integer("data_bitrate", data_bitrate, 1, 10**8)
    fault_cfg = (faults if isinstance(faults, FaultConfig) or faults is None
                 else FaultConfig.from_mapping(faults, key=f"{KEY}.faults"))
    return CanopenConfig(
        bus=BusConfig(
            interface=interface, channel=channel, bitrate=bitrate,
            options=MappingProxyType(dict(bus_options or {})), data_bitrate=data_bitrate,
            fd=bool(fd), trace=Path(trace) if trace is not None else None, faults=fault_cfg,
            fault_seed=fault_seed),
        cia402=Cia402Config(
            node_ids=tuple(ids), mode=mode, eds=Path(eds) if eds is not None else None,
            dcf=Path(dcf) if dcf is not None else None,
            units=DriveUnits(axis_scalings(spec, axes, key=f"{KEY}.axes")),
            pdo_mapping=pdo_mapping, sync_counter=sync_counter,
            quick_stop_option=quick_stop_option,
            csv_kp=number("csv_kp", csv_kp, allow_zero=True),
            q0_tolerance=number("q0_tolerance", q0_tolerance)),
        watchdog=WatchdogConfig(
            feedback_timeout=number("feedback_timeout", feedback_timeout),
            watchdog_cycles=watchdog_cycles, heartbeat_period=hb, heartbeat_timeout=hb_timeout,
            master_heartbeat=master, master_node_id=master_node_id, consumer_timeout=consumer,
            sdo_timeout=number("sdo_timeout", sdo_timeout),
            state_timeout=number("state_timeout", state_timeout), emcy=emcy,
            unknown_frames=unknown_frames, plausible_speed=tuple(speed)),
        pacing=PacingConfig(
            pace=paced, spin=number("spin", spin, allow_zero=True),
            realtime=paced if realtime is None else bool(realtime),
            switch_interval=switch_interval, timing_capacity=timing_capacity,
            cpu_latency=check_cpu_latency(cpu_latency, f"{KEY}.cpu_latency")),
    )
