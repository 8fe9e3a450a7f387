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

``trajectory.kind`` picks the path and its keys (another kind's keys are refused):

* ``"multipoint"``: ``points`` (>= 2 joint vectors), ``durations`` (s per segment) or
  ``vmax`` (rad/s, planned), ``degree`` (3 or 5), ``via_velocities``;
* ``"lspb"``: ``points = [start, goal]``, ``vmax`` and ``amax`` (per joint, > 0),
  ``durations = [T]`` (optional: the slowest joint's minimum time), ``synchronise``
  (default true; false: each joint its own minimum time, no ``durations``);
* ``"cartesian"``: ``points = [start]`` (its tool pose is the line's start),
  ``target = {xyz = [x, y, z], rpy = [roll, pitch, yaw]}`` (m, rad; or a 4x4 list
  with an orthonormal rotation to 1e-9), ``durations = [T]``.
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
KIND_KEYS = {
    "multipoint": frozenset({"durations", "vmax", "degree", "via_velocities"}),
    "lspb": frozenset({"durations", "vmax", "amax", "synchronise"}),
    "cartesian": frozenset({"durations", "target"}),
}
"""The keys of ``[trajectory]`` each ``kind`` takes, besides ``kind`` and ``points``."""
TRAJECTORY_KEYS = {"kind", "points"}.union(*KIND_KEYS.values())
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
    points: tuple[tuple[float, ...], ...]  # multipoint: the via points; lspb: start and
    # goal; cartesian: the start (its FK is the start pose)
    durations: tuple[float, ...] | None  # s per segment (lspb: None for minimum time)
    vmax: tuple[float, ...] | None  # multipoint: the planning speeds; lspb: the limits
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
    kind: str = "multipoint"  # trajectory.kind
    amax: tuple[float, ...] | None = None  # lspb: acceleration limits, rad/s² or m/s²
    synchronise: bool = True  # lspb: every joint arrives at the same time
    target: tuple[tuple[float, ...], ...] | None = None  # cartesian: goal tool pose (4, 4)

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
            "backend_options": self.backend_options, "trajectory_kind": self.kind,
            "points": self.points,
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
    has_traj = isinstance(data.get("trajectory"), dict)  # else already a problem
    path = _trajectory(c, traj, spec) if has_traj else None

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
        _check_length(c, servo_hz, duration, settle, path.time if path is not None else None,
                      path.durations if path is not None else None)
    c.done()
    assert spec is not None and backend is not None and servo_hz is not None
    assert path_hz is not None and path is not None and path.points is not None
    assert law is not None and gains is not None and dom is not None
    assert i_max is not None and limits is not None and fmt is not None
    assert out_dir is not None and settle is not None
    return RunConfig(
        name=name, robot=spec, backend=backend, servo_hz=servo_hz, path_hz=path_hz,
        points=path.points, durations=path.durations, vmax=path.vmax, degree=path.degree,
        via_velocities=path.via_velocities, law=law, gains=gains, d_on_measurement=dom,
        i_max=i_max, limits=limits,
        backend_options=dict(options), duration=duration, settle=settle,
        output_dir=Path(out_dir), output_format=fmt, source=source, kind=path.kind,
        amax=path.amax, synchronise=path.synchronise, target=path.target,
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
                  path_time: float | None, durations: tuple[float, ...] | None) -> None:
    """A run's recording must fit in memory: refuse absurd durations before allocating.
    ``path_time``: the path's length (s), ``None`` while it is unknown (a multipoint path
    timed by vmax: checked once it is planned)."""
    total = duration if duration is not None else \
        (path_time + (settle or 0.0) if path_time is not None else None)
    if total is None:
        return
    steps = total * servo_hz
    if steps > MAX_RUN_STEPS:
        where, value = ("duration", duration) if duration is not None else \
            ("trajectory.durations", list(durations or ()))
        c.add(where, value, f"a run of at most {MAX_RUN_STEPS:g} servo steps "
              f"({MAX_RUN_STEPS / servo_hz:g} s at {servo_hz:g} Hz, with settle): the "
              f"recording is kept in memory (this is {steps:.3g} steps)")


@dataclass(frozen=True)
class _Path:
    """The checked ``[trajectory]`` (``points`` None when they had a problem)."""

    kind: str
    points: tuple[tuple[float, ...], ...] | None
    durations: tuple[float, ...] | None = None
    vmax: tuple[float, ...] | None = None
    degree: int = 5
    via_velocities: str = "spline"
    amax: tuple[float, ...] | None = None
    synchronise: bool = True
    target: tuple[tuple[float, ...], ...] | None = None
    time: float | None = None  # s, the path's length when known before planning


def _trajectory(c: Checker, traj: dict[str, Any], spec: RobotSpec | None) -> _Path | None:
    """``[trajectory]`` of each kind: its own keys (another kind's are refused)."""
    kind = c.choice("trajectory.kind", traj.get("kind", "multipoint"), list(KIND_KEYS))
    if kind is None:
        return None
    for key in sorted(set(traj) - {"kind", "points"} - KIND_KEYS[kind]):
        takes = sorted(k for k, keys in KIND_KEYS.items() if key in keys)
        c.note(f"trajectory.{key}", "(not for this kind)",
               f"a key of kind = {kind!r} ({', '.join(['points', *sorted(KIND_KEYS[kind])])}); "
               f"{key} is for kind {' or '.join(repr(k) for k in takes)}")
    if kind == "lspb":
        return _lspb(c, traj, spec)
    if kind == "cartesian":
        return _cartesian(c, traj, spec)
    points = _points(c, traj.get("points"), spec)
    durations = vmax = None
    if "durations" in traj:
        durations = _durations(c, traj["durations"],
                               None if points is None else len(points) - 1)
    elif "vmax" in traj:
        vmax = c.six("trajectory.vmax", traj["vmax"], positive=True)
    else:
        c.missing("trajectory.durations", "durations (s per segment) or vmax (rad/s)")
    degree = c.choice("trajectory.degree", traj.get("degree", 5), [3, 5])
    via = c.choice("trajectory.via_velocities", traj.get("via_velocities", "spline"),
                   ["spline", "heuristic"])
    if degree is None or via is None:
        return None
    return _Path(kind, points, durations, vmax, int(degree), via,
                 time=None if durations is None else sum(durations))


def _durations(c: Checker, raw: Any, n_segments: int | None, *,
               positive: bool = False) -> tuple[float, ...] | None:
    """``trajectory.durations``: ``n_segments`` times in s (>= 0, or > 0 with
    ``positive``), adding up to more than 0 s."""
    if not isinstance(raw, list) or (n_segments is not None and len(raw) != n_segments):
        want = f"{n_segments} segment time{'s' * (n_segments != 1)}" \
            if n_segments is not None else "segment times"
        c.add("trajectory.durations", raw, f"a list of {want} in s")
        return None
    got = [c.number(f"trajectory.durations[{i + 1}]", v, positive=positive, minimum=0.0)
           for i, v in enumerate(raw)]
    if not all(v is not None for v in got):
        return None
    durations = tuple(v for v in got if v is not None)
    if not sum(durations) > 0:
        c.add("trajectory.durations", raw, "a path longer than 0 s")
        return None
    return durations


def _lspb(c: Checker, traj: dict[str, Any], spec: RobotSpec | None) -> _Path:
    """kind = "lspb": points = [start, goal], vmax and amax per joint, durations = [T]
    (optional: minimum time), synchronise (default true)."""
    points = _points(c, traj.get("points"), spec, count=2)
    limits = {}
    for key, unit in (("vmax", "rad/s or m/s"), ("amax", "rad/s² or m/s²")):
        if key in traj:
            limits[key] = c.six(f"trajectory.{key}", traj[key], positive=True)
        else:
            limits[key] = None
            c.missing(f"trajectory.{key}", f"a limit > 0 per joint ({unit}): a number or a "
                      f"list of {N_JOINTS}")
    sync = c.boolean("trajectory.synchronise", traj.get("synchronise", True))
    durations = None
    if "durations" in traj:
        if sync is False:
            c.add("trajectory.durations", traj["durations"], "no durations with "
                  "trajectory.synchronise = false (each joint runs its minimum time)")
        else:
            durations = _durations(c, traj["durations"], 1, positive=True)
    if points is not None and points[0] == points[1]:
        c.add("trajectory.points[2]", list(points[1]), "a goal other than the start "
              "trajectory.points[1]: an LSPB between equal points does not move")
        points = None
    vmax, amax = limits["vmax"], limits["amax"]
    time = None
    if points is not None and vmax is not None and amax is not None and sync is not None \
            and ("durations" not in traj or durations is not None):
        from .trajectory import _planner

        plan = _planner.lspb_plan(np.array(points[0]), np.array(points[1]), np.array(vmax),
                                  np.array(amax), durations[0] if durations else None, sync)
        j = plan.slowest
        if plan.too_short:
            assert durations is not None
            c.add("trajectory.durations[1]", durations[0],
                  f">= {float(plan.t_min[j])!r} s, the minimum time of joint {j + 1} "
                  f"(distance {abs(points[1][j] - points[0][j])!r}, trajectory.vmax[{j + 1}] "
                  f"= {vmax[j]!r}, trajectory.amax[{j + 1}] = {amax[j]!r})")
        else:
            time = plan.total
    return _Path("lspb", points, durations, vmax, amax=amax, synchronise=bool(sync),
                 time=time)


def _cartesian(c: Checker, traj: dict[str, Any], spec: RobotSpec | None) -> _Path:
    """kind = "cartesian": points = [start], target = the goal tool pose ({xyz, rpy} in m
    and rad, or a 4x4 list), durations = [T]."""
    points = _points(c, traj.get("points"), spec, count=1)
    if "durations" in traj:
        durations = _durations(c, traj["durations"], 1, positive=True)
    else:
        durations = None
        c.missing("trajectory.durations", "[T]: the time of the line in s")
    if "target" in traj:
        target = _target(c, traj["target"])
    else:
        target = None
        c.missing("trajectory.target", "the goal tool pose: {xyz = [x, y, z], rpy = [roll, "
                  "pitch, yaw]} in m and rad, or a 4x4 list")
    return _Path("cartesian", points, durations, target=target,
                 time=durations[0] if durations else None)


TARGET_KEYS = {"xyz", "rpy"}
RIGID_TOLERANCE = 1e-9
"""max |R^T R - I| of a typed target rotation (as a robot file's base and tool, used as
given only within this; CartesianLine checks the same)."""


def _target(c: Checker, raw: Any) -> tuple[tuple[float, ...], ...] | None:
    """A tool pose: {xyz, rpy} (Rz(yaw) Ry(pitch) Rx(roll), as a robot file's base and
    tool) or a 4x4 list whose rotation is orthonormal with det +1 to 1e-9."""
    from armcosim.models.robot import pose_xyz_rpy

    where = "trajectory.target"
    if isinstance(raw, dict):
        c.known(where, raw, TARGET_KEYS)
        vecs: dict[str, list[float] | None] = {}
        for key, unit in (("xyz", "m"), ("rpy", "rad")):
            v = raw.get(key)
            if not isinstance(v, list) or len(v) != 3:
                if key in raw:
                    c.add(f"{where}.{key}", v, f"a list of 3 numbers in {unit}")
                else:
                    c.missing(f"{where}.{key}", f"a list of 3 numbers in {unit}")
                vecs[key] = None
                continue
            got = [c.number(f"{where}.{key}[{i + 1}]", x) for i, x in enumerate(v)]
            vecs[key] = None if any(x is None for x in got) else [float(x or 0.0) for x in got]
        xyz, rpy = vecs["xyz"], vecs["rpy"]
        if xyz is None or rpy is None:
            return None
        return pose_xyz_rpy(xyz, rpy)
    if not isinstance(raw, list) or len(raw) != 4 or \
            not all(isinstance(r, list) and len(r) == 4 for r in raw):
        c.add(where, raw, "{xyz = [x, y, z], rpy = [roll, pitch, yaw]} in m and rad, or a "
              "4x4 list of numbers")
        return None
    rows: list[list[float | None]] = [
        [c.number(f"{where}[{i + 1}][{k + 1}]", x) for k, x in enumerate(row)]
        for i, row in enumerate(raw)]
    if any(x is None for row in rows for x in row):
        return None
    T = np.array(rows, dtype=np.float64)
    if not np.array_equal(T[3], [0.0, 0.0, 0.0, 1.0]):
        c.add(f"{where}[4]", T[3].tolist(), "[0, 0, 0, 1]")
        return None
    R = T[:3, :3]
    defect = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if not (defect <= RIGID_TOLERANCE and det > 0.0):
        c.add(where, R.tolist(), f"a rotation in rows 1-3, columns 1-3: orthonormal to "
              f"{RIGID_TOLERANCE:g} with det = +1 (this one has max |R^T R - I| = "
              f"{defect:.3g}, det = {det:.6g}), or the table {{xyz = [x, y, z], rpy = [roll, "
              "pitch, yaw]}} in m and rad to give it exactly")
        return None
    return tuple(tuple(float(x) for x in row) for row in T)


def _points(c: Checker, raw: Any, spec: RobotSpec | None, *,
            count: int | None = None) -> tuple[tuple[float, ...], ...] | None:
    """``trajectory.points``: at least 2 joint vectors, or exactly ``count``."""
    want = ">= 2 joint vectors" if count is None else \
        f"a list of exactly {count} joint vector{'s' * (count != 1)} ({_POINTS_MEANING[count]})"
    if not isinstance(raw, list) or (len(raw) < 2 if count is None else len(raw) != count):
        if raw is None:
            c.missing("trajectory.points", want)
        else:
            c.add("trajectory.points", raw, want)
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


_POINTS_MEANING = {1: "the start; the line starts at its tool pose", 2: "start and goal"}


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
