"""Arm backends, chosen by name from one registry (like ``can.Bus(interface=...)``).

``open_backend("fmu", spec=..., period=...)`` imports the backend's module only
when it is asked for, so a missing optional dependency affects only that backend.
"""

from __future__ import annotations

import importlib
from typing import Any

from ..errors import BackendNotAvailableError
from .base import ArmBackend, JointState

#: name -> (module, class)
BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("armcosim.gateway.backends.sim", "SimBackend"),
    "fmu": ("armcosim.gateway.backends.fmu", "FmuBackend"),
    "canopen": ("armcosim.gateway.backends.canopen", "CanopenBackend"),
    "canopen-sim": ("armcosim.gateway.backends.canopen_sim", "CanopenSimBackend"),
}

#: The options each backend takes in ``[backend_options]``: name -> what it expects.
#: A RUN.toml's or sweep's options are checked against this table when the file is
#: parsed (``config.check_backend_options``), before any backend is opened; the
#: values themselves are checked there too, by the function in ``OPTION_CHECKS``.
#: (``q0`` is never an option: a run starts at its trajectory's first point.)
_QD0 = "6 initial joint velocities (rad/s or m/s)"
_H = "the model's integration step in s (> 0, the servo period a whole multiple of it)"
CANOPEN_OPTIONS: dict[str, str] = {
    "interface": "a python-can interface name (socketcan, virtual, pcan, ...)",
    "channel": "the interface's channel (vcan0, ...)",
    "bitrate": "the bus bit rate, bit/s",
    "bus_options": "a table of further can.Bus() arguments",
    "data_bitrate": "the CAN FD data bit rate, bit/s",
    "fd": "true for CAN FD",
    "node_ids": "6 distinct node ids in 1..127, joint 1 first",
    "mode": "cst, csv or csp",
    "eds": "the drives' EDS file",
    "dcf": "the drives' DCF file",
    "axes": "6 tables of per-axis units (counts, gear ratio, rated torque)",
    "pdo_mapping": "auto, write or read",
    "pace": "true: SYNC on wall-clock deadlines",
    "spin": "busy-wait before each deadline, s",
    "feedback_timeout": "the wait for a cycle's feedback, s",
    "watchdog_cycles": "cycles an axis may miss its feedback, 1..1000",
    "heartbeat_period": "the drives' heartbeat producer time, s (0: none)",
    "heartbeat_timeout": "the gateway's heartbeat timeout, s",
    "master_heartbeat": "the gateway's own heartbeat period, s (0: off)",
    "master_node_id": "the gateway's node id, 1..127",
    "consumer_timeout": "the drives' heartbeat consumer time for the gateway, s",
    "sdo_timeout": "the SDO answer timeout, s",
    "state_timeout": "the CiA 402 / NMT transition timeout, s",
    "q0_tolerance": "the largest start distance from the first point (rad or m)",
    "sync_counter": "0 or 2..240",
    "quick_stop_option": "the drives' quick stop option code (0x605A)",
    "emcy": "fault or stop",
    "unknown_frames": "stop, warn or ignore",
    "plausible_speed": "per joint, rad/s or m/s",
    "csv_kp": "the csv outer position loop's gain, 1/s",
    "trace": "an .asc or .blf file logging every frame",
    "faults": "a table of injected faults",
    "fault_seed": "the fault injection's seed, an integer >= 0",
    "timing_capacity": "cycles whose timing is kept, 0..1e8",
    "realtime": "true: a real-time session from enable to shutdown",
    "switch_interval": "the interpreter's switch interval during the run, s",
    "cpu_latency": "the CPU wake-up latency asked of the kernel during the run, s "
                   "(0: idle CPUs poll; false, the default: no request)",
}
BACKEND_OPTIONS: dict[str, dict[str, str]] = {
    "sim": {"h_internal": _H, "qd0": _QD0},
    "fmu": {"fmu": "the path of an armcosim .fmu (default: the robot's built FMU)",
            "fmi": "2 or 3", "h_internal": _H, "qd0": _QD0,
            "parameters": "a table of FMU parameter start values"},
    "canopen": CANOPEN_OPTIONS,
    "canopen-sim": CANOPEN_OPTIONS | {
        "plant": "the drives' plant backend (sim or fmu)",
        "plant_options": "a table of the plant's options",
        "inner_steps": "plant steps per SYNC, an integer >= 1",
        "drive": "a table of the simulated drives' options",
    },
}
#: The keys of canopen-sim's ``drive`` table: the simulated drives' own options where
#: they differ from the gateway's (the bus, node ids, period and plant come from the
#: backend's options). ``plant_options`` takes the plant backend's options above.
SIM_DRIVE_OPTIONS: dict[str, str] = {
    "q0": "6 initial joint positions of the simulated arm (rad or m)",
    "qd0": _QD0,
    "axes": "6 tables of the drives' per-axis units (counts, gear ratio, rated torque)",
    "eds": "the simulated drives' own EDS file",
    "bandwidth": "the drives' position loop bandwidth, Hz (> 0)",
    "trace": "an .asc or .blf file logging every frame the drives see",
    "sync_watchdog": "SYNC periods without a SYNC before an axis faults, 0..100000 (0: off)",
    "c_sync": "true (default): a SYNC with every axis in CST runs in C; false: in Python",
}
#: backend -> "module:function(spec, period, options) -> None" checking option values,
#: raising ConfigError (imported only when such a run is parsed)
OPTION_CHECKS: dict[str, str] = {
    "canopen": "armcosim.gateway.backends.canopen_config:check_options",
    "canopen-sim": "armcosim.gateway.backends.canopen_sim:check_options",
}

__all__ = ["BACKENDS", "BACKEND_OPTIONS", "OPTION_CHECKS", "SIM_DRIVE_OPTIONS", "ArmBackend",
           "JointState",
           "backend_class", "open_backend"]


def backend_class(name: str) -> type[ArmBackend]:
    """The class registered under ``name``; ``BackendNotAvailableError`` if none."""
    try:
        module_name, class_name = BACKENDS[name]
    except KeyError as err:
        raise BackendNotAvailableError(
            f"backend {name!r} is not registered (available: {', '.join(sorted(BACKENDS))})"
        ) from err
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise BackendNotAvailableError(f"backend {name!r} cannot be loaded: {err}") from err
    cls: type[ArmBackend] = getattr(module, class_name)
    return cls


def open_backend(name: str, **config: Any) -> ArmBackend:
    """Open the backend ``name`` with its keyword configuration."""
    return backend_class(name)(**config)
