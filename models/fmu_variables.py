"""The arm FMU's variables: one table, built from the parameter layout and a robot.

:func:`arm_variable_table` lists every FMU variable once; ``fmu_interface`` renders
it into both ``modelDescription.xml`` versions and ``model_config.h``,
:mod:`armcosim.models.fmu_docs` into ``documentation/index.html``, and
:func:`render_layout_h` gives the model glue (``fmu_src/arm/model.c``) the matching
value-reference blocks and parameter indices.

Variables (``j`` = 1..6, units per joint type: rad for revolute, m for prismatic)

=====================  ===========  ==========  ============================================
name                   causality    variability meaning
=====================  ===========  ==========  ============================================
``time``               independent  continuous  s
``tau[j]``             input        continuous  joint torque (N.m) or force (N)
``q[j]``, ``qd[j]``    output       continuous  joint position and velocity: the states
``qdd[j]``             output       continuous  joint acceleration
``x_tool[1..3]``       output       continuous  tool position, world frame, m
``quat_tool[1..4]``    output       continuous  tool orientation, unit quaternion w, x, y, z
``rpy_tool[1..3]``     output       continuous  tool roll, pitch, yaw (rad, shown in deg)
``der(q[j])``          local        continuous  = qd[j] (Model Exchange derivative)
``der(qd[j])``         local        continuous  = qdd[j] (Model Exchange derivative)
``q0[j]``, ``qd0[j]``  parameter    fixed       initial state
``h_internal``         parameter    fixed       co-simulation RK4 step, s
``base_rotation_form`` parameter    tunable     0: base rotation from ``base_00 .. base_22``,
                                                1: from ``base_rpy[1..3]`` (default 0)
``base_rpy[1..3]``     parameter    tunable     base roll, pitch, yaw (rad, shown in deg)
``tool_rotation_form``, ``tool_rpy[1..3]``      the same for the tool
``robot_hash``         output       constant    identity of the robot file (:func:`robot_hash`)
every entry of ``p``   parameter    tunable     names of :func:`armcosim.models.params.param_table`
=====================  ===========  ==========  ============================================

The base and tool rotations can be typed as a matrix (re-orthonormalised, with a
warning, when it is off by up to 1e-2, as a hand-typed 0.866 for cos 30° is) or as
roll, pitch, yaw, ``R = Rz(yaw)·Ry(pitch)·Rx(roll)`` (the robot files' ``{xyz, rpy}``).
Which one counts is the explicit switch ``base_rotation_form`` (``tool_rotation_form``):
0 (the default) the matrix, 1 the angles; the set that does not count is ignored,
whatever its values, and the import dialog says so in each description. The start
values of the angles are those of the robot file's rotation, so switching to 1 alone
changes nothing. The position stays ``base_03, base_13, base_23`` in both forms.

Scalar structured names only (``q[1]``, ``der(q[1])``, ``I_xx[2]``), identical in
FMI 2 and FMI 3, so importers without FMI 3 arrays work.
"""

from __future__ import annotations

import importlib.metadata
import math
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError
from .fmu_interface import (
    DefaultExperiment,
    DisplayUnit,
    ModelInfo,
    Unit,
    Variable,
    VariableTable,
    render_vr_defines,
    vr_blocks,
)
from .params import (
    GLOBAL_PARAMS,
    JOINT_PARAMS,
    N_JOINT_PARAMS,
    N_K,
    N_P,
    ParamInfo,
    global_index,
    joint_index,
    param_table,
    robot_params,
)
from .robot import N_JOINTS, RobotSpec

# Value-reference blocks; model.c checks them against model_config.h at compile time.
VR = vr_blocks(
    (0, (("TIME", 1),)), (1, (("TAU", N_JOINTS),)),
    (101, (("Q", N_JOINTS), ("QD", N_JOINTS), ("QDD", N_JOINTS), ("X_TOOL", 3),
           ("QUAT_TOOL", 4), ("RPY_TOOL", 3))),
    (201, (("DER_Q", N_JOINTS), ("DER_QD", N_JOINTS))),
    (301, (("Q0", N_JOINTS), ("QD0", N_JOINTS), ("H_INTERNAL", 1),
           ("BASE_ROTATION_FORM", 1), ("BASE_RPY", 3), ("TOOL_ROTATION_FORM", 1),
           ("TOOL_RPY", 3))),
    (400, (("ROBOT_HASH", 1),)), (1000, (("P", N_P),)))
"""First value reference of each block of the arm's variables (``arm_layout.h``)."""
VR_P = VR["P"]
"""``p[i]`` has value reference ``VR_P + i``."""

DEFAULT_H_INTERNAL = 1e-3  # s
H_INTERNAL_RANGE = (1e-6, 0.1)  # s
DEFAULT_EXPERIMENT = DefaultExperiment(start_time=0.0, stop_time=1.0, tolerance=1e-8,
                                       step_size=1e-3)

TOOL_OUTPUTS: tuple[tuple[str, str, str | None, str], ...] = (
    *((f"x_tool[{i + 1}]", "m", "mm", f"tool position, world {c}") for i, c in enumerate("xyz")),
    *((f"quat_tool[{i + 1}]", "1", None, f"tool orientation, unit quaternion {c} (w >= 0)")
      for i, c in enumerate("wxyz")),
    *((f"rpy_tool[{i + 1}]", "rad", "deg", f"tool {c}, R = Rz(yaw)·Ry(pitch)·Rx(roll)")
      for i, c in enumerate(("roll", "pitch", "yaw"))),
)
"""Name, unit, display unit and description of the ten tool outputs, in ``acs_tool`` order."""

EXTRA_UNITS = (
    Unit("N.m/rad", (("kg", 1), ("m", 2), ("s", -2), ("rad", -1))),
    Unit("N.m.s/rad2", (("kg", 1), ("m", 2), ("s", -1), ("rad", -2))),  # d_stop
    Unit("N/m", (("kg", 1), ("s", -2))),
    Unit("rad/m", (("rad", 1), ("m", -1))),
    Unit("m", (("m", 1),), display_units=(DisplayUnit("mm", 1e3),)),
    Unit("m/s", (("m", 1), ("s", -1)), display_units=(DisplayUnit("mm/s", 1e3),)),
    Unit("m/s2", (("m", 1), ("s", -2)), display_units=(DisplayUnit("mm/s2", 1e3),)),
)
"""Units the arm uses beyond :data:`armcosim.models.fmu_interface.STANDARD_UNITS`."""


@dataclass(frozen=True)
class JointUnits:
    """Units of one joint's variables: revolute (rad, N.m) or prismatic (m, N)."""

    position: str
    velocity: str
    acceleration: str
    effort: str
    position_display: str
    velocity_display: str | None
    acceleration_display: str | None

    @staticmethod
    def of(joint_type: str) -> JointUnits:
        """The units of a joint of type ``"R"`` or ``"P"``."""
        if joint_type == "R":
            return JointUnits("rad", "rad/s", "rad/s2", "N.m", "deg", "deg/s", "deg/s2")
        return JointUnits("m", "m/s", "m/s2", "N", "mm", "mm/s", "mm/s2")


def joint_types(arm_type: str) -> str:
    """The six joint types of an arm type, e.g. ``"RRPRRR"`` for ``"RRP"``."""
    if len(arm_type) != 3 or set(arm_type) - {"R", "P"}:
        raise InputError(f"arm_type = {arm_type!r}: expected three letters R or P, e.g. 'RRP'")
    return arm_type + "RRR"


def _param_variable(info: ParamInfo, arm_type: str, start: float) -> Variable:
    """The FMU parameter of one entry of ``p``, with units and bounds for the arm type."""
    types = joint_types(arm_type)
    all_revolute = "P" not in types
    unit: str | None = info.unit or None
    display: str | None = None
    lo: float | None = None
    hi: float | None = None
    text = info.description
    base = info.name.split("[")[0]
    if info.joint:
        jt = types[info.joint - 1]
        ju = JointUnits.of(jt)
        kind = "revolute" if jt == "R" else "prismatic"
        if base in ("offset", "qlim_lo", "qlim_hi"):
            unit, display = ju.position, ju.position_display
            text = text.replace(" (rad or m)", "")
        elif base in ("alpha", "theta"):
            display = "deg"
        elif base in ("a", "d", "r_x", "r_y", "r_z"):
            display = "mm"
        if base == "d" and jt == "P":
            lo = hi = 0.0
            text = f"unused: joint {info.joint} is prismatic, its d is q + offset (must be 0)"
        elif base == "theta" and jt == "R":
            lo = hi = 0.0
            text = f"unused: joint {info.joint} is revolute, its theta is q + offset (must be 0)"
        elif base == "d":
            text = "DH link offset (constant: the joint is revolute)"
        elif base == "theta":
            text = "DH joint angle (constant: the joint is prismatic)"
        if base == "G" and jt == "P":
            unit = "rad/m"
            text = "gear ratio, motor rad per joint m (prismatic joint)"
        if base in ("m", "I_xx", "I_yy", "I_zz", "Jm", "B", "Tc_pos"):
            lo = 0.0
        if base == "Tc_neg":
            hi = 0.0
        if not text.startswith("unused"):
            text = f"{text}; joint {info.joint} is {kind}"
    else:
        if base.startswith(("base_", "tool_")):
            column = int(base[-1])
            unit = "m" if column == 3 else "1"
            display = "mm" if column == 3 else None
            if column < 3:
                lo, hi = -1.0, 1.0
                which = base.split("_")[0]
                text = f"{text}; used when {which}_rotation_form = 0"
        if base in ("v_friction", "k_stop", "d_stop"):
            lo = 0.0
            if not all_revolute:
                mixed = {"v_friction": "rad/s for revolute, m/s for prismatic joints",
                         "k_stop": "N.m/rad for revolute, N/m for prismatic joints",
                         "d_stop": "N.m.s/rad2 for revolute, N.s/m2 for prismatic joints"}[base]
                unit = None
                text = f"{text}; the same number in {mixed}"
    if text.startswith("unused"):
        # a constant 0, not a parameter pinned to [0, 0]: import dialogs list parameters,
        # and these six are no choice (the value reference stays that of p's entry)
        return Variable(info.name, VR_P + info.index, "local", "constant", start=0.0,
                        unit=unit, display_unit=display, description=text)
    return Variable(
        info.name, VR_P + info.index, "parameter", "tunable", start=float(start), unit=unit,
        display_unit=display, min_value=lo, max_value=hi, description=text,
    )


def matrix_to_rpy(R: ArrayLike) -> NDArray[np.float64]:
    """Roll, pitch, yaw (rad, (3,)) of a rotation, ``R = Rz(yaw)·Ry(pitch)·Rx(roll)``;
    pitch in [-π/2, π/2] (at ±π/2 the yaw takes all of the turn about z)."""
    m = np.asarray(R, dtype=np.float64)
    pitch = math.atan2(-m[2, 0], math.hypot(m[0, 0], m[1, 0]))
    if math.hypot(m[2, 1], m[2, 2]) < 1e-12:  # gimbal lock: roll and yaw turn alike
        return np.array([0.0, pitch, math.atan2(-m[0, 1], m[1, 1])])
    return np.array([math.atan2(m[2, 1], m[2, 2]), pitch, math.atan2(m[1, 0], m[0, 0])])


def _rotation_variables(which: str, R: NDArray[np.float64]) -> list[Variable]:
    """``<which>_rotation_form`` and ``<which>_rpy[1..3]`` for the base or the tool."""
    form_vr, rpy_vr = VR[f"{which.upper()}_ROTATION_FORM"], VR[f"{which.upper()}_RPY"]
    out = [Variable(f"{which}_rotation_form", form_vr, "parameter", "tunable", start=0.0,
                    min_value=0.0, max_value=1.0,
                    description=f"{which} rotation from: 0 = the matrix {which}_00 .. "
                                f"{which}_22, 1 = roll, pitch, yaw {which}_rpy[1..3] (the "
                                "other set is ignored)")]
    names = ("roll", "pitch", "yaw")
    for i, angle in enumerate(matrix_to_rpy(R)):
        out.append(Variable(f"{which}_rpy[{i + 1}]", rpy_vr + i, "parameter", "tunable",
                            start=float(angle) + 0.0, unit="rad", display_unit="deg",  # no -0
                            description=f"{which} {names[i]}, R = Rz(yaw)·Ry(pitch)·Rx(roll); "
                                        f"used when {which}_rotation_form = 1"))
    return out


def robot_hash(spec: RobotSpec) -> int:
    """Identity of a robot file: FNV-1a (64 bit) over the little-endian bytes of its
    parameter vector ``p`` (:func:`armcosim.models.params.robot_params`), low 52 bits, so
    that it is exact as a Float64.

    The arm FMU outputs it as the constant ``robot_hash``; a controller FMU built for the
    same robot file carries the same number and refuses an arm whose hash differs.
    """
    h = 0xCBF29CE484222325
    for byte in struct.pack(f"<{N_P}d", *(float(x) for x in robot_params(spec))):
        h = ((h ^ byte) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h & ((1 << 52) - 1)


def default_initial_state(spec: RobotSpec) -> NDArray[np.float64]:
    """Default ``q0``: the middle of each joint's range (rad or m), shape (6,)."""
    return np.asarray(spec.qlim.mean(axis=1), dtype=np.float64)


def _vector(name: str, value: ArrayLike | None, default: NDArray[np.float64]
            ) -> NDArray[np.float64]:
    if value is None:
        return default
    x = np.asarray(value, dtype=np.float64)
    if x.shape != (N_JOINTS,) or not np.all(np.isfinite(x)):
        raise InputError(f"{name} = {value!r}: expected {N_JOINTS} finite numbers")
    return x


def arm_variable_table(
    spec: RobotSpec,
    *,
    q0: ArrayLike | None = None,
    qd0: ArrayLike | None = None,
    h_internal: float = DEFAULT_H_INTERNAL,
) -> VariableTable:
    """The variable table of a robot's FMU: its arm type's variables, its values as starts.

    Parameters
    ----------
    spec:
        The robot; its values (via :func:`armcosim.models.params.robot_params`) become
        the start values of the parameters.
    q0, qd0:
        Start values of the initial state (6,), rad or m and rad/s or m/s; default:
        the middle of each joint's range, at rest.
    h_internal:
        Start value of the co-simulation RK4 step, s.

    Returns
    -------
    VariableTable
        Validated; the dependencies come from the structural sparsity of the
        arm type's symbolic model.

    Raises
    ------
    InputError
        If ``q0``, ``qd0`` or ``h_internal`` is malformed.
    """
    from .symbolic.fmu_terms import dependencies

    lo_h, hi_h = H_INTERNAL_RANGE
    if not (math.isfinite(h_internal) and lo_h <= h_internal <= hi_h):
        raise InputError(f"h_internal = {h_internal!r} s: expected a number in [{lo_h}, {hi_h}]")
    types = joint_types(spec.arm_type)
    units = [JointUnits.of(t) for t in types]
    q_start = _vector("q0", q0, default_initial_state(spec))
    qd_start = _vector("qd0", qd0, np.zeros(N_JOINTS))
    p_start = robot_params(spec)
    deps = dependencies(spec.arm_type)
    params = param_table()
    q_names = [f"q[{j}]" for j in range(1, N_JOINTS + 1)]
    qd_names = [f"qd[{j}]" for j in range(1, N_JOINTS + 1)]
    tau_names = [f"tau[{j}]" for j in range(1, N_JOINTS + 1)]
    q0_names = [f"q0[{j}]" for j in range(1, N_JOINTS + 1)]
    qd0_names = [f"qd0[{j}]" for j in range(1, N_JOINTS + 1)]

    def qdd_deps(i: int) -> tuple[str, ...]:
        state = [*q_names, *qd_names, *tau_names]
        return tuple(n for n, on in zip(state, deps.qdd_state[i], strict=True) if on)

    def qdd_initial(i: int) -> tuple[str, ...]:
        state = [*q0_names, *qd0_names, *tau_names]
        names = [n for n, on in zip(state, deps.qdd_state[i], strict=True) if on]
        return (*names, *(params[c].name for c in np.flatnonzero(deps.qdd_param[i])))

    def tool_deps(i: int, initial: bool) -> tuple[str, ...]:
        names = q0_names if initial else q_names
        state = [n for n, on in zip(names, deps.tool_q[i], strict=True) if on]
        if not initial:
            return tuple(state)
        return (*state, *(params[c].name for c in np.flatnonzero(deps.tool_param[i])))

    v: list[Variable] = [Variable("time", VR["TIME"], "independent", unit="s",
                                  description="simulation time")]
    for j, u in enumerate(units):
        v.append(Variable(tau_names[j], VR["TAU"] + j, "input", "continuous", start=0.0,
                          unit=u.effort,
                          description=f"joint {j + 1} {'torque' if u.effort == 'N.m' else 'force'}"
                                      " (before friction)"))
    for j, u in enumerate(units):
        v.append(Variable(q_names[j], VR["Q"] + j, "output", "continuous", unit=u.position,
                          display_unit=u.position_display,
                          description=f"joint {j + 1} position (state)",
                          dependencies=(q_names[j],), initial_dependencies=(q0_names[j],)))
    for j, u in enumerate(units):
        v.append(Variable(qd_names[j], VR["QD"] + j, "output", "continuous", unit=u.velocity,
                          display_unit=u.velocity_display,
                          description=f"joint {j + 1} velocity (state)",
                          dependencies=(qd_names[j],), initial_dependencies=(qd0_names[j],)))
    for j, u in enumerate(units):
        v.append(Variable(f"qdd[{j + 1}]", VR["QDD"] + j, "output", "continuous",
                          unit=u.acceleration, display_unit=u.acceleration_display,
                          description=f"joint {j + 1} acceleration", dependencies=qdd_deps(j),
                          initial_dependencies=qdd_initial(j)))
    for i, (name, unit, display, text) in enumerate(TOOL_OUTPUTS):
        v.append(Variable(name, VR["X_TOOL"] + i, "output", "continuous", unit=unit,
                          display_unit=display, description=text,
                          dependencies=tool_deps(i, False),
                          initial_dependencies=tool_deps(i, True)))
    for j, u in enumerate(units):
        v.append(Variable(f"der({q_names[j]})", VR["DER_Q"] + j, "local", "continuous",
                          unit=u.velocity, derivative_of=q_names[j],
                          description=f"derivative of q[{j + 1}] (= qd[{j + 1}])",
                          dependencies=(qd_names[j],), initial_dependencies=(qd0_names[j],)))
    for j, u in enumerate(units):
        v.append(Variable(f"der({qd_names[j]})", VR["DER_QD"] + j, "local", "continuous",
                          unit=u.acceleration, derivative_of=qd_names[j],
                          description=f"derivative of qd[{j + 1}] (= qdd[{j + 1}])",
                          dependencies=qdd_deps(j), initial_dependencies=qdd_initial(j)))
    for j, u in enumerate(units):
        v.append(Variable(q0_names[j], VR["Q0"] + j, "parameter", "fixed", start=float(q_start[j]),
                          unit=u.position, display_unit=u.position_display,
                          description=f"initial position of joint {j + 1}"))
    for j, u in enumerate(units):
        v.append(Variable(qd0_names[j], VR["QD0"] + j, "parameter", "fixed",
                          start=float(qd_start[j]), unit=u.velocity,
                          display_unit=u.velocity_display,
                          description=f"initial velocity of joint {j + 1}"))
    v.append(Variable("h_internal", VR["H_INTERNAL"], "parameter", "fixed", start=float(h_internal),
                      unit="s", display_unit="ms", min_value=lo_h, max_value=hi_h,
                      description="co-simulation: fixed RK4 step; a communication step is "
                                  "whole steps plus one shorter remainder step"))
    v += _rotation_variables("base", spec.base_matrix[:3, :3])
    v += _rotation_variables("tool", spec.tool_matrix[:3, :3])
    v.append(Variable("robot_hash", VR["ROBOT_HASH"], "output", "constant",
                      start=float(robot_hash(spec)),
                      description=f"identity of the robot file the FMU was built for "
                                  f"({spec.name}); wire it to a controller's arm_robot_hash"))
    for info in params:
        v.append(_param_variable(info, spec.arm_type, float(p_start[info.index])))
    return VariableTable(f"armcosim arm {spec.name} ({spec.arm_type})", tuple(v), EXTRA_UNITS)


def _package_version() -> str:
    try:
        return importlib.metadata.version("armcosim")
    except importlib.metadata.PackageNotFoundError:
        return "0+unknown"


def arm_model_info(spec: RobotSpec, *, h_internal: float = DEFAULT_H_INTERNAL) -> ModelInfo:
    """Model information of a robot's FMU (identifier = robot name, both interfaces).

    Parameters
    ----------
    spec:
        The robot; ``spec.name`` is the model identifier (a C identifier).
    h_internal:
        Default co-simulation RK4 step, s (the start value of ``h_internal``).
    """
    return ModelInfo(
        model_name=f"armcosim.{spec.name}",
        model_identifier=spec.name,
        internal_step_size=h_internal,
        description=(f"6-DOF {spec.arm_type} arm with a spherical wrist ({spec.name}): standard "
                     "DH kinematics, Newton-Euler dynamics with motor inertia, regularised "
                     "Coulomb and viscous friction, joint-limit stops"),
        author="armcosim",
        version=_package_version(),
        license_name="MIT",
        default_experiment=DEFAULT_EXPERIMENT,
        provides_directional_derivatives=True,
    )


def _c_macro(name: str) -> str:
    return "ARM_P_" + name.upper()


def render_layout_h() -> str:
    """``arm_layout.h``: sizes, value-reference blocks and parameter indices for model.c.

    Rendered from the same constants as the variable table and the parameter layout
    (:mod:`armcosim.models.params`), so the glue never restates them.
    """
    lines = [
        "/* GENERATED by armcosim.models.fmu_variables; do not edit. */",
        "#ifndef ARM_LAYOUT_H",
        "#define ARM_LAYOUT_H",
        "",
        f"#define ARM_N_JOINTS {N_JOINTS}",
        f"#define ARM_N_P {N_P} /* raw parameters p */",
        f"#define ARM_N_K {N_K} /* kernel constants k = acs_derive(p) */",
        f"#define ARM_N_TOOL {len(TOOL_OUTPUTS)} /* x_tool (3), quat_tool (4), rpy_tool (3) */",
        "",
        "/* Value-reference blocks (value reference of element 1). */",
    ]
    lines += render_vr_defines("ARM", {k: v for k, v in VR.items() if k != "TIME"})
    lines += ["", "/* Index in p of a parameter of joint j (0-based): "
              "ARM_P_<NAME> + j * ARM_P_JOINT_STRIDE. */",
              f"#define ARM_P_JOINT_STRIDE {N_JOINT_PARAMS}"]
    lines += [f"#define {_c_macro(n)} {joint_index(1, n)}" for n, _, _ in JOINT_PARAMS]
    lines += ["", "/* Index in p of a global parameter. */"]
    lines += [f"#define {_c_macro(n)} {global_index(n)}" for n, _, _ in GLOBAL_PARAMS]
    lines += ["", "#endif /* ARM_LAYOUT_H */", ""]
    return "\n".join(lines)
