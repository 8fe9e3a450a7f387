"""The controller FMU of one run configuration: variable table, generated headers, build.

The controller FMU is the gateway's controller of a ``RUN.toml`` (:mod:`armcosim.gateway.loop`)
as an FMI 2.0 / 3.0 co-simulation unit, built from the same sources:

* the path is the run file's ``trajectory.kind`` (structural, ``CTRL_KIND``):
  ``multipoint`` runs through the parameters ``points[i,j]`` with the segment times
  ``durations[i]``: the FMU plans it as
  :class:`~armcosim.gateway.trajectory.MultiSegmentPath` does (cubic or quintic, spline
  or heuristic via velocities; degree, method and the number of points are structural,
  compiled in); ``lspb`` is :class:`~armcosim.gateway.trajectory.TrapezoidalSegment`
  from ``points[1,j]`` to ``points[2,j]`` within ``vmax[j]``, ``amax[j]``, in
  ``durations[1]`` s (0: the minimum time), ``synchronise`` 1 or 0. Either is sampled at
  ``path_hz`` as ``Trajectory.sample`` and the samples interpolated at the servo rate as
  :class:`~armcosim.gateway.trajectory.PathInterpolator` (cubic Hermite for q and qd,
  linear for qdd, holds outside the path). All of it runs one C source,
  ``models/csrc/planner.c``: the gateway's trajectory classes call it through
  ``libarmcosim_planner.so``, the FMU compiles it in (``planner_unit.c``). A multipoint
  run timed by ``vmax`` gets the durations its path was planned to at build time (the
  timing loop is the gateway's, at build time): changing a point does not re-time it.
  ``cartesian`` is :class:`~armcosim.gateway.trajectory.CartesianLine` from the tool
  pose of ``points[1,j]`` to ``target_xyz[i]``, ``target_rpy[i]`` in ``durations[1]`` s:
  the FMU follows the IK branch along the line and evaluates its samples with
  ``models/csrc/cartesian.c`` and the closed-form IK ``models/csrc/ik.c`` on the arm
  type's generated FK, IK pieces and Jacobians (``cartesian_unit.c``), the C that
  ``CartesianLine`` calls in the arm type's library; a line that leaves the workspace,
  crosses a singularity or needs a branch switch is refused at initialisation;
* the servo laws are ``models/csrc/servo.c`` (PID, PID with gravity, computed torque),
  compiled into the FMU with the same CasADi functions (``acs_derive``, ``acs_rne_sim``,
  ``acs_gravload``) as the arm type's ctypes library;
* the supervisor's limits (position, velocity, tracking error: ``acs_servo_limits``;
  torque saturation with the reaction ``clip`` or ``stop``) and its controlled stop (a
  constant-deceleration ramp to rest, as :class:`armcosim.gateway.loop._StopRamp`).

Variables (``j`` = 1..6; one table, :func:`controller_variable_table`)

=======================  ===========  ==========  ==========================================
name                     causality    variability meaning
=======================  ===========  ==========  ==========================================
``q[j]``, ``qd[j]``      input        continuous  measured joint position, velocity
``arm_robot_hash``       input        discrete    the arm FMU's ``robot_hash`` (0: unchecked)
``tau[j]``               output       discrete    commanded torque (saturated), N.m or N
``q_ref[j]``, ``qd_ref`` output       discrete    the reference at the current time
``e[j]``                 output       discrete    tracking error q_ref - q
``status``               output       discrete    0 tracking, 1 torque clipped, 2 stopping
``stop``                 output       discrete    1 once a controlled stop was requested
``limit_mask``           output       discrete    violation bits at the stop (acs_servo_limits)
``kp[j]`` … ``kff[j]``   parameter    tunable     gains (units as in ``servo.h``)
``tau_max[j]`` …         parameter    fixed       limits, law, rates (see the table)
``points[i,j]``          parameter    fixed       via point i (1 = start) of joint j
``durations[i]``         parameter    fixed       time of segment i, s (lspb: 0 = minimum)
``vmax[j]``, ``amax[j]`` parameter    fixed       lspb only: the joint's limits
``synchronise``          parameter    fixed       lspb only: 1 all joints arrive together
``target_xyz[i]``, …rpy  parameter    fixed       cartesian only: the goal pose, m and rad
``path_hz``              parameter    fixed       path sampling rate, Hz
``robot_hash``           parameter    fixed       identity of the robot the FMU was built for
every entry of ``p``     parameter    tunable     the robot parameters, as in the arm FMU
=======================  ===========  ==========  ==========================================

Outputs depend directly on the inputs at the same communication point (the torque of
step k is computed from q, qd at t_k); ``fmi*DoStep`` commits the step (integrator,
stop ramp, step counter). A master that sets q, qd, reads tau, sets the arm's tau and
steps both therefore runs exactly the gateway's order of operations.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armcosim.models import codegen
from armcosim.models.fmu_interface import (
    DefaultExperiment,
    ModelInfo,
    Unit,
    Variable,
    VariableTable,
    render_vr_defines,
    vr_blocks,
)
from armcosim.models.fmu_package import (
    WRAPPER_DIR,
    FmuBuildError,
    FmuRequest,
    SourceFile,
    build_fmu,
)
from armcosim.models.fmu_variables import (
    EXTRA_UNITS,
    JointUnits,
    _package_version,
    joint_types,
    robot_hash,
)
from armcosim.models.params import N_K, N_P, param_table, robot_params
from armcosim.models.robot import N_JOINTS, load_robot_spec

from ..config import RunConfig
from ..control.servo import LAWS
from ..errors import ConfigError
from ..trajectory import CartesianLine, MultiSegmentPath, Samples, TrapezoidalSegment

GAIN_UNITS = (Unit("1/s", (("s", -1),)), Unit("1/s2", (("s", -2),)), Unit("1/s3", (("s", -3),)))
"""Units of the computed-torque gains (per s^n: kp 1/s2, ki 1/s3, kd 1/s)."""

GLUE_DIR = WRAPPER_DIR / "controller"
"""The controller's model glue: ``model.c``, ``model_data.h`` and the two unit files."""

GEN_NAME = "armcosim_gen"  # servo.c includes "armcosim_gen.h"
CONTROLLER_FUNCTIONS = ("acs_derive", "acs_rne_sim", "acs_gravload", "acs_fkine", "acs_jacob0",
                        "acs_jacob0_dot", "acs_ik_arm", "acs_ik_back0", "acs_ik_back1",
                        "acs_ik_back2", "acs_ik_eq0", "acs_ik_eq1", "acs_ik_eq2",
                        "acs_ik_info", "acs_ik_target", "acs_ik_wrist", "acs_ik_wrist_sing")
"""The arm type's generated functions the servo laws (the first three) and the Cartesian
line with its closed-form IK (``cartesian.c``, ``ik.c``) call (taken unchanged)."""
NO_LIMIT = 1e300
"""Stands for an infinite limit in a parameter (an FMU start value must be finite)."""

_N = N_JOINTS
_LAYOUT: tuple[tuple[int, tuple[tuple[str, int], ...]], ...] = (
    (0, (("TIME", 1),)), (1, (("Q", _N), ("QD", _N))), (20, (("ARM_HASH", 1),)),
    (101, (("TAU", _N), ("Q_REF", _N), ("QD_REF", _N), ("E", _N), ("STATUS", 1), ("STOP", 1),
           ("LIMIT_MASK", 1))),
    (201, (("KP", _N), ("KI", _N), ("KD", _N), ("KFF", _N), ("TAU_MAX", _N), ("I_MAX", _N),
           ("Q_LO", _N), ("Q_HI", _N), ("QD_MAX", _N), ("STOP_DECEL", _N), ("E_MAX", 1),
           ("REACTION", 1), ("LAW", 1), ("D_ON_MEASUREMENT", 1), ("SERVO_PERIOD", 1),
           ("ROBOT_HASH", 1))),
    (1000, (("P", N_P),)))
"""Value-reference blocks ``(first, ((NAME, size), ...))``: group 101 holds the outputs,
the others (but ``TIME``) what a master sets; model.c stores block ``NAME`` in the
``ModelData`` member ``name`` (lower case)."""
VR = vr_blocks(*_LAYOUT)
"""First value reference of each block (``controller_layout.h``: ``CTRL_VR_<NAME>``)."""
_OUTPUT_GROUP = 101
_PATH_GROUP = 10_000  # after p: its size grows with the number of points
_ARRAYS = frozenset({"DURATIONS", "POINTS"})  # arrays in ModelData even of one element


KINDS = {"multipoint": 0, "lspb": 1, "cartesian": 2}
"""The trajectory kinds a controller FMU plans (``CTRL_KIND``, structural)."""


def layout(n_points: int, kind: str = "multipoint") -> tuple[tuple[int, tuple[tuple[str, int],
                                                                           ...]], ...]:
    """The value-reference groups of a controller with ``n_points`` points of a path of
    ``kind``: the fixed blocks and the path's (``path_hz``, ``durations``, ``points``; an
    LSPB's ``vmax``, ``amax`` and ``synchronise`` too)."""
    n_segments = 1 if kind == "cartesian" else n_points - 1  # a line: one point, one time
    blocks: tuple[tuple[str, int], ...] = (("PATH_HZ", 1), ("DURATIONS", n_segments),
                                           ("POINTS", n_points * N_JOINTS))
    if kind == "lspb":
        blocks += (("VMAX", N_JOINTS), ("AMAX", N_JOINTS), ("SYNCHRONISE", 1))
    if kind == "cartesian":
        blocks += (("TARGET_XYZ", 3), ("TARGET_RPY", 3))
    return (*_LAYOUT, (_PATH_GROUP, blocks))


def matrix_to_rpy(R: Any) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of a rotation R (3, 3) = Rz(yaw) Ry(pitch) Rx(roll), the
    inverse of :func:`armcosim.models.robot.rpy_to_matrix` (yaw 0 at pitch ±pi/2)."""
    pitch = math.atan2(-R[2][0], math.hypot(R[0][0], R[1][0]))
    if math.hypot(R[0][0], R[1][0]) < 1e-12:
        return math.atan2(-R[1][2], R[1][1]), pitch, 0.0
    return math.atan2(R[2][1], R[2][2]), pitch, math.atan2(R[1][0], R[0][0])

BACKEND_OPTIONS = frozenset({"fmi", "h_internal", "parameters"})
"""``backend_options`` a loop package represents (the arm FMU's own options)."""


@dataclass(frozen=True)
class ControllerPlan:
    """What the controller FMU of a run configuration is made of (validated)."""

    config: RunConfig
    path: Samples
    stop_time: float  # s: time of the run's last recorded step, the experiment's stop time
    durations: tuple[float, ...]  # s per segment: the run's, or those planned to its vmax;
    # an LSPB's (T,), or (0,) for its minimum time

    @property
    def name(self) -> str:
        """The run's name; the FMU's model identifier is ``<name>_controller``."""
        return self.config.name

    @property
    def model_identifier(self) -> str:
        """A C identifier: the run name with ``-`` as ``_``, then ``_controller``."""
        return self.config.name.replace("-", "_") + "_controller"


def plan_controller(cfg: RunConfig) -> ControllerPlan:
    """Check that a run configuration can be a controller FMU; sample its path.

    Raises
    ------
    ConfigError
        Naming the key, for what the controller FMU and the loop package cannot
        represent: another backend than ``fmu`` or ``sim`` (the loop's plant is the arm
        FMU), or arm FMU options other than ``fmi``, ``h_internal`` and ``parameters``.
    """
    from ..experiment import make_trajectory

    if cfg.backend not in ("fmu", "sim"):
        raise ConfigError(f"backend = {cfg.backend!r}: a loop package's plant is the arm FMU; "
                          "expected 'fmu' (or 'sim', the same model)")
    for key in sorted(set(cfg.backend_options) - BACKEND_OPTIONS):
        raise ConfigError(f"backend_options.{key}: a loop package cannot represent it "
                          f"(expected only {', '.join(sorted(BACKEND_OPTIONS))})")
    params = cfg.backend_options.get("parameters", {})
    if not isinstance(params, dict):
        raise ConfigError(f"backend_options.parameters = {params!r}: expected a table of arm "
                          "FMU parameter values")
    names = {info.name for info in param_table()}
    for key, value in params.items():
        if key not in names:
            raise ConfigError(f"backend_options.parameters.{key}: not a robot parameter the "
                              "controller FMU shares with the arm (expected a name of "
                              "armcosim.models.params.param_table)")
        if isinstance(value, bool) or not isinstance(value, int | float) or \
                not math.isfinite(value):
            raise ConfigError(f"backend_options.parameters.{key} = {value!r}: expected a "
                              "finite number")
    trajectory = make_trajectory(cfg)
    path = trajectory.sample(cfg.path_hz)
    total = (path.t_end - path.t0 + cfg.settle) if cfg.duration is None else cfg.duration
    n_steps = max(1, math.ceil(total / cfg.servo_period - 1e-9) + 1)
    if isinstance(trajectory, TrapezoidalSegment):
        durations: tuple[float, ...] = (cfg.durations[0] if cfg.durations else 0.0,)
    elif isinstance(trajectory, CartesianLine):
        durations = (trajectory.duration,)
    else:
        assert isinstance(trajectory, MultiSegmentPath)
        durations = tuple(float(h) for h in trajectory.durations)
    return ControllerPlan(cfg, path, (n_steps - 1) * cfg.servo_period, durations)


def _robot_p(cfg: RunConfig) -> np.ndarray[Any, np.dtype[np.float64]]:
    """The robot parameters of the controller's model: the robot file's.

    As in the gateway, whose servo runs ``arm_from_spec(cfg.robot)``:
    ``backend_options.parameters`` change the plant (the arm FMU) only.
    """
    return robot_params(cfg.robot)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else NO_LIMIT


def controller_variable_table(plan: ControllerPlan) -> VariableTable:
    """The controller FMU's variables, the run configuration's values as start values."""
    from armcosim.models.fmu_variables import _param_variable

    cfg = plan.config
    spec = cfg.robot
    units = [JointUnits.of(t) for t in joint_types(spec.arm_type)]
    lim = cfg.limits
    law = cfg.law
    pid = law != "computed_torque"
    v: list[Variable] = [Variable("time", VR["TIME"], "independent", unit="s",
                                  description="simulation time")]

    def joints(fmt: str, vr: int, causality: Any, variability: Any, unit: Sequence[str | None],
               text: str, start: tuple[float, ...] | None = None,
               lo: float | None = None) -> None:
        for j in range(N_JOINTS):
            v.append(Variable(fmt.format(j + 1), vr + j, causality, variability,
                              start=None if start is None else float(start[j]), unit=unit[j],
                              min_value=lo, description=text.format(j + 1)))

    pos = [u.position for u in units]
    vel = [u.velocity for u in units]
    eff = [u.effort for u in units]
    joints("q[{}]", VR["Q"], "input", "continuous", pos, "measured position of joint {}",
           (0.0,) * N_JOINTS)
    joints("qd[{}]", VR["QD"], "input", "continuous", vel, "measured velocity of joint {}",
           (0.0,) * N_JOINTS)
    v.append(Variable("arm_robot_hash", VR["ARM_HASH"], "input", "discrete", start=0.0,
                      description="the arm FMU's robot_hash; 0: not connected, no check"))
    for j in range(N_JOINTS):
        v.append(Variable(f"tau[{j + 1}]", VR["TAU"] + j, "output", "discrete", unit=eff[j],
                          description=f"commanded effort of joint {j + 1} (saturated)",
                          dependencies=(f"q[{j + 1}]", f"qd[{j + 1}]") if pid else None))
    for j in range(N_JOINTS):
        v.append(Variable(f"q_ref[{j + 1}]", VR["Q_REF"] + j, "output", "discrete", unit=pos[j],
                          description=f"reference position of joint {j + 1}",
                          dependencies=()))
    for j in range(N_JOINTS):
        v.append(Variable(f"qd_ref[{j + 1}]", VR["QD_REF"] + j, "output", "discrete",
                          unit=vel[j], description=f"reference velocity of joint {j + 1}",
                          dependencies=()))
    for j in range(N_JOINTS):
        v.append(Variable(f"e[{j + 1}]", VR["E"] + j, "output", "discrete", unit=pos[j],
                          description=f"tracking error q_ref - q of joint {j + 1}",
                          dependencies=(f"q[{j + 1}]",)))
    v.append(Variable("status", VR["STATUS"], "output", "discrete",
                      description="0 tracking, 1 a torque is clipped, 2 controlled stop"))
    v.append(Variable("stop", VR["STOP"], "output", "discrete",
                      description="1 once a controlled stop was requested (latched)"))
    v.append(Variable("limit_mask", VR["LIMIT_MASK"], "output", "discrete",
                      description="what stopped the run: bit j-1 position, 5+j velocity, "
                                  "11+j tracking error of joint j, bit 18 torque"))
    g = cfg.gains
    if law == "computed_torque":
        gain_units: tuple[Sequence[str | None], ...] = (
            ["1/s2"] * N_JOINTS, ["1/s3"] * N_JOINTS, ["1/s"] * N_JOINTS, [None] * N_JOINTS)
    else:
        gain_units = ([None] * N_JOINTS,) * 4
    joints("kp[{}]", VR["KP"], "parameter", "tunable", gain_units[0],
           "proportional gain of joint {}", g.kp, 0.0)
    joints("ki[{}]", VR["KI"], "parameter", "tunable", gain_units[1], "integral gain of joint {}",
           g.ki, 0.0)
    joints("kd[{}]", VR["KD"], "parameter", "tunable", gain_units[2],
           "derivative gain of joint {}", g.kd, 0.0)
    joints("kff[{}]", VR["KFF"], "parameter", "tunable", gain_units[3],
           "PID acceleration feed-forward of joint {} (kg.m2 or kg)", g.kff, 0.0)
    joints("tau_max[{}]", VR["TAU_MAX"], "parameter", "fixed", eff,
           "torque saturation of joint {}", lim.tau_max)
    joints("i_max[{}]", VR["I_MAX"], "parameter", "fixed", [None] * N_JOINTS,
           "bound of |ki * integral(e)| of joint {} (1e300: none)",
           tuple(_finite(x) for x in cfg.i_max))
    joints("q_lo[{}]", VR["Q_LO"], "parameter", "fixed", pos, "lower position limit of joint {}",
           lim.q_lo)
    joints("q_hi[{}]", VR["Q_HI"], "parameter", "fixed", pos, "upper position limit of joint {}",
           lim.q_hi)
    joints("qd_max[{}]", VR["QD_MAX"], "parameter", "fixed", vel,
           "velocity limit of joint {} (1e300: none)", tuple(_finite(x) for x in lim.qd_max))
    joints("stop_deceleration[{}]", VR["STOP_DECEL"], "parameter", "fixed",
           [u.acceleration for u in units], "deceleration of a controlled stop, joint {}",
           lim.stop_deceleration)
    v.append(Variable("tracking_error_max", VR["E_MAX"], "parameter", "fixed",
                      start=_finite(lim.tracking_error_max),
                      description="tracking error (rad or m, any joint) that stops the run "
                                  "(1e300: none)"))
    v.append(Variable("torque_reaction", VR["REACTION"], "parameter", "fixed",
                      start=float(lim.torque_reaction == "stop"), min_value=0.0, max_value=1.0,
                      description="0: clip a saturated torque (and report it), 1: stop"))
    v.append(Variable("law", VR["LAW"], "parameter", "fixed", start=float(LAWS[law]),
                      min_value=0.0, max_value=2.0,
                      description="0 PID, 1 PID with gravity compensation, 2 computed torque"))
    v.append(Variable("d_on_measurement", VR["D_ON_MEASUREMENT"], "parameter", "fixed",
                      start=float(cfg.d_on_measurement), min_value=0.0, max_value=1.0,
                      description="1: the derivative acts on -qd only"))
    v.append(Variable("servo_period", VR["SERVO_PERIOD"], "parameter", "fixed",
                      start=cfg.servo_period, unit="s", min_value=1e-6, max_value=1.0,
                      description="the servo period: the communication step and the "
                                  "controller's internal step"))
    lspb = cfg.kind == "lspb"
    path_vr = vr_blocks(*layout(len(cfg.points), cfg.kind))
    v.append(Variable("path_hz", path_vr["PATH_HZ"], "parameter", "fixed",
                      start=float(cfg.path_hz), min_value=0.0,
                      description="rate (Hz) the path is sampled at (rates.path_hz)"))
    for i, h in enumerate(plan.durations):
        v.append(Variable(f"durations[{i + 1}]", path_vr["DURATIONS"] + i, "parameter",
                          "fixed", start=h, unit="s", min_value=0.0,
                          description="common duration of the LSPB (0: the minimum time of "
                                      "the slowest joint)" if lspb else
                                      "time of the Cartesian line (> 0)"
                                      if cfg.kind == "cartesian" else
                                      f"time of path segment {i + 1} (0 only between equal "
                                      "points)"))
    for i, point in enumerate(cfg.points):
        for j in range(N_JOINTS):
            what = ("goal" if i else "start (the arm's q0 must equal it)") if lspb else \
                "start (its tool pose starts the line; the arm's q0 must equal it)" \
                if cfg.kind == "cartesian" else \
                f"via point {i + 1} (1: the start; the arm's q0 must equal it)"
            v.append(Variable(f"points[{i + 1},{j + 1}]",
                              path_vr["POINTS"] + i * N_JOINTS + j, "parameter", "fixed",
                              start=float(point[j]), unit=pos[j],
                              description=f"{what} of joint {j + 1}"))
    if lspb:
        assert cfg.vmax is not None and cfg.amax is not None
        joints("vmax[{}]", path_vr["VMAX"], "parameter", "fixed", vel,
               "LSPB velocity limit of joint {} (> 0)", cfg.vmax, 0.0)
        joints("amax[{}]", path_vr["AMAX"], "parameter", "fixed",
               [u.acceleration for u in units], "LSPB acceleration of joint {} (> 0)",
               cfg.amax, 0.0)
        v.append(Variable("synchronise", path_vr["SYNCHRONISE"], "parameter", "fixed",
                          start=float(cfg.synchronise), min_value=0.0, max_value=1.0,
                          description="1: every joint arrives at the same time; 0: each "
                                      "in its minimum time (then durations[1] must be 0)"))
    if cfg.kind == "cartesian":
        assert cfg.target is not None
        xyz = [row[3] for row in cfg.target[:3]]
        rpy = matrix_to_rpy(cfg.target)
        for i, axis in enumerate("xyz"):
            v.append(Variable(f"target_xyz[{i + 1}]", path_vr["TARGET_XYZ"] + i, "parameter",
                              "fixed", start=float(xyz[i]), unit="m",
                              description=f"{axis} of the line's goal tool position (world)"))
        for i, name in enumerate(("roll", "pitch", "yaw")):
            v.append(Variable(f"target_rpy[{i + 1}]", path_vr["TARGET_RPY"] + i, "parameter",
                              "fixed", start=float(rpy[i]), unit="rad",
                              description=f"{name} of the goal tool orientation, "
                                          "R = Rz(yaw) Ry(pitch) Rx(roll)"))
    p = _robot_p(cfg)
    v.append(Variable("robot_hash", VR["ROBOT_HASH"], "parameter", "fixed",
                      start=float(robot_hash(spec)),
                      description=f"identity of the robot file the FMU was built for "
                                  f"({spec.name}); an arm_robot_hash other than 0 must equal "
                                  "it"))
    for info in param_table():
        var = _param_variable(info, spec.arm_type, float(p[info.index]))
        v.append(Variable(var.name, VR["P"] + info.index, var.causality, var.variability,
                          start=var.start, unit=var.unit, display_unit=var.display_unit,
                          min_value=var.min_value, max_value=var.max_value,
                          description=var.description))
    return VariableTable(f"armcosim controller {plan.name} ({spec.name}, {law})", tuple(v),
                         (*EXTRA_UNITS, *GAIN_UNITS))


def controller_model_info(plan: ControllerPlan) -> ModelInfo:
    """Model information: co-simulation only, the servo period as internal step."""
    cfg = plan.config
    return ModelInfo(
        model_name=f"armcosim.{plan.model_identifier}",
        model_identifier=plan.model_identifier,
        internal_step_size=cfg.servo_period,
        description=(f"the armcosim gateway's {cfg.law} controller of run {cfg.name!r} for "
                     f"{cfg.robot.name}: path sampled at {cfg.path_hz:g} Hz, interpolated at "
                     f"the servo rate {cfg.servo_hz:g} Hz, supervisor limits and stop"),
        author="armcosim",
        version=_package_version(),
        license_name="MIT",
        default_experiment=DefaultExperiment(start_time=0.0, stop_time=plan.stop_time,
                                             step_size=cfg.servo_period),
        model_exchange=False,
        co_simulation=True,
    )


def render_layout_h(plan: ControllerPlan) -> str:
    """``controller_layout.h``: sizes, value-reference blocks and the path's structure."""
    cfg = plan.config
    groups = layout(len(cfg.points), cfg.kind)
    lines = ["/* GENERATED by armcosim.gateway.fmu_loop.controller; do not edit. */",
             "#ifndef CONTROLLER_LAYOUT_H", "#define CONTROLLER_LAYOUT_H", "",
             f"#define CTRL_N_JOINTS {N_JOINTS}", f"#define CTRL_N_P {N_P}",
             f"#define CTRL_N_K {N_K}",
             "#define CTRL_KIND_MULTIPOINT 0", "#define CTRL_KIND_LSPB 1",
             "#define CTRL_KIND_CARTESIAN 2",
             f"#define CTRL_KIND {KINDS[cfg.kind]} /* trajectory.kind = {cfg.kind!r} */",
             "#define CTRL_REVOLUTE {" + ", ".join(
                 "1.0" if t == "R" else "0.0" for t in joint_types(cfg.robot.arm_type))
             + "} /* joint kinds (1 revolute), for the Cartesian line */",
             f"#define CTRL_N_POINTS {len(cfg.points)} /* via points, start and goal "
             "included */", f"#define CTRL_N_SEGMENTS {len(plan.durations)}",
             f"#define CTRL_DEGREE {cfg.degree} /* 3 cubic, 5 quintic pieces */",
             f"#define CTRL_VIA_SPLINE {int(cfg.via_velocities == 'spline')} /* else Craig's "
             "heuristic */",
             f'#define CTRL_ROBOT_NAME "{cfg.robot.name}"', ""]
    lines += render_vr_defines("CTRL", {k: vr for k, vr in vr_blocks(*groups).items()
                                        if k != "TIME"})

    def x_list(outputs: bool) -> str:
        """Each block as A(NAME, member, size) (arrays) or S(NAME, member) (scalars)."""
        return " ".join(f"A({name}, {name.lower()}, {size})"
                        if size > 1 or name in _ARRAYS else f"S({name}, {name.lower()})"
                        for first, blocks in groups if (first == _OUTPUT_GROUP) == outputs
                        for name, size in blocks if name != "TIME")

    lines += ["", "/* The blocks a master sets (inputs, parameters) and the outputs, for "
              "model.c's value-reference look-ups. */",
              f"#define CTRL_SETTABLE_BLOCKS(A, S) {x_list(False)}",
              f"#define CTRL_OUTPUT_BLOCKS(A, S) {x_list(True)}"]
    lines += ["", "#endif /* CONTROLLER_LAYOUT_H */", ""]
    return "\n".join(lines)


def render_robots_h() -> str:
    """``controller_robots.h``: the robot hash of every shipped robot file, so that a
    refusal can name the robot an arm FMU was built for."""
    from armcosim.models.robot import ROBOTS_DIR

    entries = []
    for path in sorted(ROBOTS_DIR.glob("*.toml")):
        spec = load_robot_spec(path)
        entries.append(f'    {{{robot_hash(spec)}.0, "{spec.name}"}}')
    return "\n".join([
        "/* GENERATED by armcosim.gateway.fmu_loop.controller: robot_hash of the shipped "
        "robot files (models/robots/NAME.toml); do not edit. */",
        "#ifndef CONTROLLER_ROBOTS_H", "#define CONTROLLER_ROBOTS_H", "",
        "typedef struct { double hash; const char *name; } CtrlKnownRobot;",
        f"#define CTRL_N_KNOWN_ROBOTS {len(entries)}",
        "static const CtrlKnownRobot ctrl_known_robots[CTRL_N_KNOWN_ROBOTS] = {",
        ",\n".join(entries), "};", "", "#endif /* CONTROLLER_ROBOTS_H */", ""])


# ---------------------------------------------------------------------------
# Generated C of the arm type (the servo's model terms) and the FMU
# ---------------------------------------------------------------------------


def controller_codegen_hash(arm_type: str) -> str:
    """Content hash of the controller's generated C of an arm type."""
    return codegen.sha256([codegen.generation_hash(arm_type), "controller 1",
                           *CONTROLLER_FUNCTIONS, repr(sorted(codegen.CODEGEN_OPTIONS.items()))])


def ensure_controller_codegen(arm_type: str) -> Path:
    """``build/gen_ctrl/<T>/armcosim_gen.inc`` and ``.h``: the servo's model functions,
    generated by the library's pipeline (:func:`codegen.generate_c`) unless cached."""
    from armcosim.models.symbolic.functions import functions

    directory = codegen.build_dir() / "gen_ctrl" / arm_type

    def make(tmp: Path) -> None:
        by_name = {f.name(): f for f in functions(arm_type)}
        codegen.generate_c([by_name[n] for n in CONTROLLER_FUNCTIONS], tmp, GEN_NAME,
                           f"the controller C of arm type {arm_type}")
        # an included fragment, not a .c: see fmu_src/controller/controller_casadi_unit.c
        (tmp / f"{GEN_NAME}.c").rename(tmp / f"{GEN_NAME}.inc")

    codegen.cached_directory(f"gen_ctrl_{arm_type}", directory,
                             controller_codegen_hash(arm_type),
                             [f"{GEN_NAME}.inc", f"{GEN_NAME}.h"], make)
    return directory


def controller_fmu_path(plan: ControllerPlan, fmi_version: int, directory: Path) -> Path:
    """``<directory>/controller.fmu`` (FMI 3) or ``controller_fmi2.fmu``."""
    return directory / ("controller.fmu" if fmi_version == 3 else "controller_fmi2.fmu")


def build_controller_fmu(plan: ControllerPlan, *, fmi_version: int, output: Path) -> Path:
    """Build the controller FMU of a plan (FMI 2 or 3, co-simulation) at ``output``.

    Raises
    ------
    FmuBuildError
        If generating, compiling or zipping fails.
    """
    if fmi_version not in (2, 3):
        raise FmuBuildError(f"fmi_version = {fmi_version!r}: expected 2 or 3")
    arm_type = plan.config.robot.arm_type
    gen = ensure_controller_codegen(arm_type)
    work = codegen.build_dir() / "ctrl_work" / plan.name / f"fmi{fmi_version}"
    inputs = work / "input"
    if inputs.exists():
        shutil.rmtree(inputs)
    inputs.mkdir(parents=True)
    (inputs / "controller_layout.h").write_text(render_layout_h(plan), encoding="utf-8")
    (inputs / "controller_robots.h").write_text(render_robots_h(), encoding="utf-8")
    # servo.c and planner.c as included fragments (see servo_unit.c, planner_unit.c):
    # compiled once, hidden
    shutil.copyfile(codegen.CSRC_DIR / "servo.c", inputs / "servo.inc")
    shutil.copyfile(codegen.PLANNER_SOURCE, inputs / "planner.inc")
    # the Cartesian line and its IK (cartesian_unit.c), as the arm libraries compile them
    shutil.copyfile(codegen.CSRC_DIR / "ik.c", inputs / "ik.inc")
    shutil.copyfile(codegen.CSRC_DIR / "cartesian.c", inputs / "cartesian.inc")
    table = controller_variable_table(plan)
    info = controller_model_info(plan)
    doc = inputs / "index.html"
    doc.write_text(_documentation(plan, table), encoding="utf-8")
    request = FmuRequest(
        table=table, info=info,
        model_sources=(SourceFile(GLUE_DIR / "model.c"),
                       SourceFile(GLUE_DIR / "servo_unit.c"),
                       SourceFile(GLUE_DIR / "planner_unit.c"),
                       SourceFile(GLUE_DIR / "cartesian_unit.c"),
                       SourceFile(GLUE_DIR / "controller_casadi_unit.c",
                                  (*codegen.generated_flags(),))),
        model_headers=(GLUE_DIR / "model_data.h", inputs / "controller_layout.h",
                       inputs / "controller_robots.h",
                       inputs / "servo.inc", codegen.CSRC_DIR / "servo.h",
                       inputs / "planner.inc", codegen.CSRC_DIR / "planner.h",
                       inputs / "ik.inc", codegen.CSRC_DIR / "ik.h",
                       codegen.CSRC_DIR / "gen_call.h",
                       inputs / "cartesian.inc", codegen.CSRC_DIR / "cartesian.h",
                       gen / f"{GEN_NAME}.inc", gen / f"{GEN_NAME}.h"),
        documentation=doc,
    )
    with codegen.build_lock(f"ctrl_{plan.name}_fmi{fmi_version}"):
        build_fmu(request, fmi_version=2 if fmi_version == 2 else 3, output=output,
                  work_dir=work / "build", compiler=codegen.CC,
                  object_cache=codegen.build_dir() / "obj_cache")
    return output


def _documentation(plan: ControllerPlan, table: VariableTable) -> str:
    import html

    cfg = plan.config
    rows = "\n".join(
        f"<tr><td>{html.escape(v.name)}</td><td>{v.causality}</td><td>{v.variability}</td>"
        f"<td>{'' if v.start is None else repr(v.start)}</td><td>{html.escape(v.unit or '')}"
        f"</td><td>{html.escape(v.description)}</td></tr>" for v in table.variables)
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{plan.model_identifier}"
            f"</title></head><body><h1>{html.escape(table.name)}</h1>"
            f"<p>Generated by armcosim from <code>{html.escape(cfg.source or cfg.name)}</code>: "
            f"{cfg.law} at {cfg.servo_hz:g} Hz, path at {cfg.path_hz:g} Hz "
            f"({plan.path.t.shape[0]} samples, {plan.path.t_end:g} s). Inputs q, qd are set, "
            "outputs read, then the step is taken: the torque of a communication point is "
            "computed from that point's inputs.</p><table><tr><th>name</th><th>causality</th>"
            "<th>variability</th><th>start</th><th>unit</th><th>description</th></tr>"
            f"{rows}</table></body></html>\n")


def load_plan(path: Path) -> ControllerPlan:
    """Read a ``RUN.toml`` and plan its controller FMU (``ConfigError`` naming the key)."""
    from ..config import load_run_config

    return plan_controller(load_run_config(path))
