"""Run configuration (``RUN.toml``): parse, validate, and build the run.

Every problem is collected (:class:`~armcosim.gateway.checks.Checker`) and reported
at once, each naming the key (``controller.kp[2]`` is joint 2's gain: indices count
from 1), the value and what was expected; unknown keys are errors with the nearest
known key. ``[backend_options]`` is checked against the options the chosen backend
declares in the registry. Non-finite values, runs too long to record, and files that
are binary, not UTF-8 or larger than 1 MiB are refused. Units are SI.

Example::

    robot = "puma560"
    backend = "fmu"
    [rates]
    servo_hz = 1000.0
    path_hz = 100.0
    [trajectory]
    kind = "multipoint"
    points = [[0, 0, 0, 0, 0, 0], [0.5, -0.4, 0.3, 0.6, -0.5, 0.8], [0, 0, 0, 0, 0, 0]]
    durations = [1.5, 1.5]
    degree = 5
    [controller]
    law = "computed_torque"
    kp = 400.0
    kd = 40.0
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armcosim.models.errors import RobotFileError
from armcosim.models.robot import N_JOINTS, RobotSpec, load_robot_spec

from .checks import Checker, did_you_mean, parse_toml, read_config_text
from .control.servo import LAWS, Gains
from .errors import ConfigError
from .supervisor import REACTIONS, Limits

TOP_KEYS = {"name", "robot", "backend", "duration", "settle", "rates", "trajectory",
            "controller", "limits", "backend_options", "output"}
RATE_KEYS = {"servo_hz", "path_hz"}
TRAJECTORY_KEYS = {"kind", "points", "durations", "vmax", "degree", "via_velocities"}
CONTROLLER_KEYS = {"law", "kp", "ki", "kd", "kff", "d_on_measurement", "i_max"}
LIMIT_KEYS = {"tau_max", "qd_max", "q_lo", "q_hi", "tracking_error_max", "torque_reaction",
              "stop_deceleration", "max_feedback_age"}
OUTPUT_KEYS = {"dir", "format"}


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration."""

    name: str
    robot: RobotSpec
    backend: str
    servo_hz: float
    path_hz: float
    points: tuple[tuple[float, ...], ...]
    durations: tuple[float, ...] | None
    vmax: tuple[float, ...] | None
    degree: int
    via_velocities: str
    law: str
    gains: Gains
    d_on_measurement: bool
    i_max: tuple[float, ...]
    limits: Limits
    backend_options: dict[str, Any] = field(default_factory=dict)
    duration: float | None = None
    settle: float = 0.5
    output_dir: Path = Path("build/runs/run")
    output_format: str = "parquet"
    source: str = ""

    @property
    def servo_period(self) -> float:
        """Servo period, s."""
        return 1.0 / self.servo_hz

    def meta(self) -> dict[str, Any]:
        """What a recording stores about its configuration."""
        return {
            "name": self.name, "robot": self.robot.name, "robot_path": self.robot.path,
            "backend": self.backend, "controller": self.law, "servo_hz": self.servo_hz,
            "path_hz": self.path_hz, "tau_max": list(self.limits.tau_max),
            "gains": {"kp": self.gains.kp, "ki": self.gains.ki, "kd": self.gains.kd,
                      "kff": self.gains.kff},
            "backend_options": self.backend_options, "points": self.points,
            "config": self.source,
        }


#: the most servo steps a run may have: the recording is kept in memory (about 450 bytes
#: a step), so a run of 2e6 steps (33 min at 1 kHz) needs about 1 GB
MAX_RUN_STEPS = 2_000_000
MAX_SERVO_HZ = 100_000.0  # Hz; a servo period below 10 µs is no arm's


def load_run_config(path: Path) -> RunConfig:
    """Read and validate a ``RUN.toml`` file (see :func:`parse_run_config`).

    Raises
    ------
    ConfigError
        If the file cannot be read, is oversized, binary, not UTF-8 or not TOML, or
        fails validation (then a :class:`~armcosim.gateway.checks.ConfigFileError`
        listing every problem).
    """
    text = read_config_text(path, "a run configuration")
    data = parse_toml(text, path)
    return parse_run_config(data, default_name=path.stem, source=str(path))


def parse_run_config(data: dict[str, Any], *, default_name: str = "run",
                     source: str = "") -> RunConfig:
    """Validate a parsed run configuration (see the module docstring).

    Every problem is collected before anything is raised: one
    :class:`~armcosim.gateway.checks.ConfigFileError` lists them all, each with the
    field path (indices from 1), the value and what was expected.
    """
    c = Checker(source)
    c.known("", data, TOP_KEYS)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "") \
            .isalnum():
        c.add("name", name, "letters, digits, '_' or '-'")
        name = "run"
    spec = _robot(c, data)
    from .backends import BACKENDS

    backend = c.choice("backend", data.get("backend", "fmu"), sorted(BACKENDS))

    rates = c.table(data, "rates")
    c.known("rates", rates, RATE_KEYS)
    servo_hz = c.number("rates.servo_hz", rates.get("servo_hz", 1000.0), positive=True,
                        maximum=MAX_SERVO_HZ, unit="Hz")
    path_hz = c.number("rates.path_hz", rates.get("path_hz", 100.0), positive=True,
                       maximum=MAX_SERVO_HZ, unit="Hz")
    if servo_hz is not None and path_hz is not None and path_hz > servo_hz:
        c.add("rates.path_hz", path_hz, f"<= rates.servo_hz = {servo_hz!r}")

    options = c.table(data, "backend_options", required=False)
    if backend is not None:
        check_backend_options(c, backend, options, spec, servo_hz)

    traj = c.table(data, "trajectory")
    c.known("trajectory", traj, TRAJECTORY_KEYS)
    c.choice("trajectory.kind", traj.get("kind", "multipoint"), ["multipoint"])
    has_traj = isinstance(data.get("trajectory"), dict)  # else already a problem
    points = _points(c, traj.get("points"), spec) if has_traj else None
    durations = vmax = None
    if "durations" in traj:
        raw = traj["durations"]
        if not isinstance(raw, list) or (points is not None and len(raw) != len(points) - 1):
            want = f"{len(points) - 1} segment times" if points is not None else "segment times"
            c.add("trajectory.durations", raw, f"a list of {want} in s")
        else:
            got = [c.number(f"trajectory.durations[{i + 1}]", v, minimum=0.0)
                   for i, v in enumerate(raw)]
            if all(v is not None for v in got):
                durations = tuple(v for v in got if v is not None)
                if not sum(durations) > 0:
                    c.add("trajectory.durations", raw, "a path longer than 0 s")
    elif "vmax" in traj:
        vmax = c.six("trajectory.vmax", traj["vmax"], positive=True)
    elif has_traj:
        c.missing("trajectory.durations", "durations (s per segment) or vmax (rad/s)")
    degree = c.choice("trajectory.degree", traj.get("degree", 5), [3, 5])
    via = c.choice("trajectory.via_velocities", traj.get("via_velocities", "spline"),
                   ["spline", "heuristic"])

    ctrl = c.table(data, "controller")
    c.known("controller", ctrl, CONTROLLER_KEYS)
    law = c.choice("controller.law", ctrl.get("law", "computed_torque"), sorted(LAWS))
    gains = Gains.check(c, "controller", ctrl) if isinstance(data.get("controller"), dict) \
        else None
    dom = c.boolean("controller.d_on_measurement", ctrl.get("d_on_measurement", False))
    i_max = c.six("controller.i_max", ctrl["i_max"], positive=True) if "i_max" in ctrl \
        else (math.inf,) * N_JOINTS

    limits = _limits(c, c.table(data, "limits", required=False), spec)
    out = c.table(data, "output", required=False)
    c.known("output", out, OUTPUT_KEYS)
    fmt = c.choice("output.format", out.get("format", "parquet"), ["parquet", "csv"])
    out_dir = c.string("output.dir", out.get("dir", f"build/runs/{name}"), "a directory path")
    duration = None if "duration" not in data else \
        c.number("duration", data["duration"], positive=True, unit="s")
    settle = c.number("settle", data.get("settle", 0.5), minimum=0.0, unit="s")
    if servo_hz is not None:
        _check_length(c, servo_hz, duration, settle, durations)
    c.done()
    assert spec is not None and backend is not None and servo_hz is not None
    assert path_hz is not None and points is not None and degree is not None
    assert via is not None and law is not None and gains is not None and dom is not None
    assert i_max is not None and limits is not None and fmt is not None
    assert out_dir is not None and settle is not None
    return RunConfig(
        name=name, robot=spec, backend=backend, servo_hz=servo_hz, path_hz=path_hz,
        points=points, durations=durations, vmax=vmax, degree=int(degree), via_velocities=via,
        law=law, gains=gains, d_on_measurement=dom, i_max=i_max, limits=limits,
        backend_options=dict(options), duration=duration, settle=settle,
        output_dir=Path(out_dir), output_format=fmt, source=source,
    )


def _robot(c: Checker, data: dict[str, Any]) -> RobotSpec | None:
    robot_name = data.get("robot")
    if not isinstance(robot_name, str) or not robot_name:
        if "robot" in data:
            c.add("robot", robot_name, "a robot name or .toml path")
        else:
            c.missing("robot", "a robot name or .toml path")
        return None
    try:
        return load_robot_spec(robot_name)
    except RobotFileError as err:
        if err.problems:
            for p in err.problems:
                if p.path == "file":  # no such robot
                    c.add("robot", robot_name, f"{p.expected}; {p.value}")
                else:
                    c.note(f"robot {robot_name!r}: {p.path}", p.value, p.expected)
        else:
            c.add("robot", robot_name, f"a robot name or .toml path ({err})")
        return None


def check_backend_options(c: Checker, backend: str, options: dict[str, Any],
                          spec: RobotSpec | None, servo_hz: float | None, *,
                          where: str = "backend_options") -> None:
    """Check ``[backend_options]`` against the options ``backend`` declares.

    ``where``: the table's path in messages (a nested table's, for a plant backend's
    options inside another backend's).

    The keys come from the registry's table (``BACKEND_OPTIONS``), never from a
    constructor's signature; the values are checked here, or by the backend's own
    check (``OPTION_CHECKS``) for the CAN backends. A sweep's runs go through this too
    (each expanded run is parsed by :func:`parse_run_config`).
    """
    from .backends import BACKEND_OPTIONS, OPTION_CHECKS

    declared = BACKEND_OPTIONS.get(backend, {})  # a backend without a table takes none
    unknown = [k for k in options if k not in declared]
    for key in unknown:
        c.note(f"{where}.{key}", "(unknown option)",
               f"an option of the {backend} backend: {', '.join(sorted(declared))}"
               f"{did_you_mean(key, declared)}")
    h: float | None = 1e-3
    if "h_internal" in declared:
        h = c.number(f"{where}.h_internal", options.get("h_internal", 1e-3),
                     positive=True, unit="s")
        if h is not None and servo_hz is not None:
            ratio = (1.0 / servo_hz) / h
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                c.add("rates.servo_hz", servo_hz,
                      f"a servo period (here {1.0 / servo_hz!r} s) that is a whole multiple "
                      f"of the model step {where}.h_internal = {h!r} s")
    if "qd0" in options and "qd0" in declared:
        c.six(f"{where}.qd0", options["qd0"])
    if backend == "fmu":
        if "fmi" in options:
            c.choice(f"{where}.fmi", options["fmi"], [2, 3])
        if "fmu" in options:
            _fmu_file(c, options["fmu"], f"{where}.fmu")
        if "parameters" in options:
            params = options["parameters"]
            if not isinstance(params, dict):
                c.add(f"{where}.parameters", params, "a table name = value")
            else:
                for key, v in params.items():
                    c.number(f"{where}.parameters.{key}", v)
    check = OPTION_CHECKS.get(backend)
    if check is not None and not unknown and spec is not None and servo_hz is not None:
        module, function = check.split(":")
        try:
            getattr(importlib.import_module(module), function)(spec, 1.0 / servo_hz, options)
        except ConfigError as err:
            c.merge(err, where)


def _fmu_file(c: Checker, raw: Any, where: str) -> None:
    if not isinstance(raw, str) or not raw:
        c.add(where, raw, "the path of an .fmu file")
        return
    path = Path(raw)
    if not path.is_file():
        c.add(where, raw, "an existing .fmu file" +
              (" (it is a directory)" if path.is_dir() else " (no such file)"))
        return
    try:
        with path.open("rb") as fh:
            magic = fh.read(4)
    except OSError as err:
        c.add(where, raw, f"a readable .fmu file ({err.strerror})")
        return
    if magic != b"PK\x03\x04":
        c.add(where, raw, "an FMU (a zip archive); this file is not one")


def _check_length(c: Checker, servo_hz: float, duration: float | None, settle: float | None,
                  durations: tuple[float, ...] | None) -> None:
    """A run's recording must fit in memory: refuse absurd durations before allocating."""
    total = duration if duration is not None else \
        (sum(durations) + (settle or 0.0) if durations is not None else None)
    if total is None:
        return  # vmax: the path's length is known once it is planned (checked there)
    steps = total * servo_hz
    if steps > MAX_RUN_STEPS:
        where, value = ("duration", duration) if duration is not None else \
            ("trajectory.durations", list(durations or ()))
        c.add(where, value, f"a run of at most {MAX_RUN_STEPS:g} servo steps "
              f"({MAX_RUN_STEPS / servo_hz:g} s at {servo_hz:g} Hz, with settle): the "
              f"recording is kept in memory (this is {steps:.3g} steps)")


def _points(c: Checker, raw: Any, spec: RobotSpec | None) -> tuple[tuple[float, ...], ...] | None:
    if not isinstance(raw, list) or len(raw) < 2:
        if raw is None:
            c.missing("trajectory.points", ">= 2 joint vectors")
        else:
            c.add("trajectory.points", raw, ">= 2 joint vectors")
        return None
    pts: list[tuple[float, ...]] = []
    ok = True
    for i, row in enumerate(raw):
        where = f"trajectory.points[{i + 1}]"
        if not isinstance(row, list):
            c.add(where, row, f"a list of {N_JOINTS} joint positions (rad or m)")
            ok = False
            continue
        vals = c.six(where, row)
        if vals is None:
            ok = False
            continue
        if spec is not None:
            for j, v in enumerate(vals):
                lo, hi = spec.qlim[j]
                if not lo <= v <= hi:
                    c.add(f"{where}[{j + 1}]", v, f"within joint {j + 1}'s limits "
                          f"[{lo:.6g}, {hi:.6g}] in {spec.path}")
                    ok = False
        pts.append(vals)
    return tuple(pts) if ok else None


def _limits(c: Checker, raw: dict[str, Any], spec: RobotSpec | None) -> Limits | None:
    c.known("limits", raw, LIMIT_KEYS)
    over: dict[str, Any] = {}
    ok = True
    robot = Limits.from_robot(spec) if spec is not None else None
    for key in ("tau_max", "qd_max", "stop_deceleration"):
        if key not in raw:
            continue
        vals = c.six(f"limits.{key}", raw[key], positive=True)
        if vals is None:
            ok = False
            continue
        if key != "stop_deceleration" and robot is not None and spec is not None:
            for j, (v, b) in enumerate(zip(vals, getattr(robot, key), strict=True)):
                if v > b:
                    c.add(f"limits.{key}[{j + 1}]", v, f"<= the robot file's {key} = {b!r} "
                          f"for joint {j + 1} ({spec.path})")
                    ok = False
        over[key] = vals
    for key in ("q_lo", "q_hi"):
        if key not in raw:
            continue
        vals = c.six(f"limits.{key}", raw[key])
        if vals is None:
            ok = False
            continue
        if spec is not None:
            for j, v in enumerate(vals):
                lo, hi = spec.joints[j].qlim
                if not lo <= v <= hi:
                    c.add(f"limits.{key}[{j + 1}]", v, f"within the robot file's qlim "
                          f"[{lo!r}, {hi!r}] for joint {j + 1} ({spec.path})")
                    ok = False
        over[key] = vals
    if "tracking_error_max" in raw:
        over["tracking_error_max"] = c.number("limits.tracking_error_max",
                                              raw["tracking_error_max"], positive=True)
    if "torque_reaction" in raw:
        over["torque_reaction"] = c.choice("limits.torque_reaction", raw["torque_reaction"],
                                           REACTIONS)
    if "max_feedback_age" in raw:
        over["max_feedback_age"] = c.integer("limits.max_feedback_age",
                                             raw["max_feedback_age"], 1, 1_000_000)
    if robot is None or spec is None or not ok or any(v is None for v in over.values()):
        return None
    if not any(np.isfinite(over.get("tau_max", robot.tau_max))):
        c.missing("limits.tau_max", "a torque limit per joint (N·m): the robot file has none")
        return None
    return Limits.from_robot(spec, **over)
