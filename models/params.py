"""The run-time parameter vector: its one layout, and how a robot fills it.

Every generated function takes the robot's parameters as an input vector instead
of baking them in. Two vectors exist:

``p`` (raw parameters, ``N_P`` values)
    What a user sets: DH and dynamic values per joint, gravity, base and tool
    transforms, and the simulation-law parameters (friction regularisation,
    joint-stop stiffness and damping). FMU parameters map one to one onto it.
``k`` (kernel constants, ``N_K`` values)
    ``p`` followed by constants derived from it once, so that no kernel spends
    time per call on arithmetic of parameters alone: first cos and sin of every
    ``alpha`` and of every constant ``theta`` (``N_K_BASE`` values in all, fixed
    layout, see :func:`derived_index`), then the arm type's *hoisted* constants:
    every subexpression of a generated kernel that depends on the parameters only
    (``d·sin α``, ``G²·Jm``, link inertias moved into the joint frames, …),
    found by :mod:`armcosim.models.symbolic.functions` when it builds the
    kernels, and zero padding up to ``N_K``. Their order is an implementation
    detail of the arm type's generated code. The generated ``acs_derive``
    function maps ``p`` to ``k``; nothing else may compute it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .robot import N_JOINTS, RobotSpec

# name, unit, description. Per-joint entries repeat for joints 1..6.
JOINT_PARAMS: tuple[tuple[str, str, str], ...] = (
    ("a", "m", "DH link length"),
    ("alpha", "rad", "DH link twist"),
    ("d", "m", "DH link offset (revolute joint)"),
    ("theta", "rad", "DH joint angle (prismatic joint)"),
    ("offset", "", "joint offset added to q (rad or m)"),
    ("qlim_lo", "", "lower joint limit (rad or m)"),
    ("qlim_hi", "", "upper joint limit (rad or m)"),
    ("m", "kg", "link mass"),
    ("r_x", "m", "centre of mass, x, link frame"),
    ("r_y", "m", "centre of mass, y, link frame"),
    ("r_z", "m", "centre of mass, z, link frame"),
    ("I_xx", "kg.m2", "inertia about the centre of mass, xx"),
    ("I_yy", "kg.m2", "inertia about the centre of mass, yy"),
    ("I_zz", "kg.m2", "inertia about the centre of mass, zz"),
    ("I_xy", "kg.m2", "inertia about the centre of mass, xy"),
    ("I_yz", "kg.m2", "inertia about the centre of mass, yz"),
    ("I_xz", "kg.m2", "inertia about the centre of mass, xz"),
    ("Jm", "kg.m2", "motor inertia (motor side)"),
    ("G", "1", "gear ratio"),
    ("B", "N.m.s/rad", "viscous friction (motor side)"),
    ("Tc_pos", "N.m", "Coulomb friction for positive velocity (motor side)"),
    ("Tc_neg", "N.m", "Coulomb friction for negative velocity (motor side)"),
)
N_JOINT_PARAMS = len(JOINT_PARAMS)

GLOBAL_PARAMS: tuple[tuple[str, str, str], ...] = (
    ("gravity_x", "m/s2", "gravity, world x"),
    ("gravity_y", "m/s2", "gravity, world y"),
    ("gravity_z", "m/s2", "gravity, world z"),
    *((f"base_{r}{c}", "", f"base transform, row {r}, column {c}") for r in range(3)
      for c in range(4)),
    *((f"tool_{r}{c}", "", f"tool transform, row {r}, column {c}") for r in range(3)
      for c in range(4)),
    ("v_friction", "rad/s", "Coulomb friction regularisation velocity (0: exact law)"),
    ("k_stop", "N.m/rad", "joint-stop stiffness (0: no stops)"),
    ("d_stop", "N.m.s/rad2", "joint-stop damping per unit penetration (Hunt-Crossley)"),
)

N_P = N_JOINTS * N_JOINT_PARAMS + len(GLOBAL_PARAMS)
# k = [p, cos(alpha_i), sin(alpha_i), cos(theta_i), sin(theta_i), hoisted…, 0…]
N_DERIVED_PER_JOINT = 4
N_K_BASE = N_P + N_JOINTS * N_DERIVED_PER_JOINT
# Room for the hoisted constants of any arm type (96 to 118 are used); the rest of k
# is zeros. Fixed so that k has one length for every arm type.
N_HOISTED = 256
N_K = N_K_BASE + N_HOISTED

# Simulation-law defaults for a robot file (which does not state them).
DEFAULT_V_FRICTION = 1e-2  # rad/s: wide enough for a 1 ms RK4 step to resolve the band
DEFAULT_K_STOP = 1e5  # N·m/rad
# N·m·s/rad²: Hunt–Crossley damping, d_stop/k_stop = 3 s/rad, so an impact at 0.1 rad/s
# rebounds with a restitution of about 1 - (2/3)·3·0.1 = 0.8 and a faster one far less
# (a falling puma560 settles on its stops as with the linear law before: no chatter)
DEFAULT_D_STOP = 3e5


def joint_index(joint: int, name: str) -> int:
    """Index in ``p`` of a per-joint parameter; ``joint`` counts from 1."""
    if not 1 <= joint <= N_JOINTS:
        raise IndexError(f"joint {joint} is outside 1..{N_JOINTS}")
    names = [n for n, _, _ in JOINT_PARAMS]
    return (joint - 1) * N_JOINT_PARAMS + names.index(name)


def global_index(name: str) -> int:
    """Index in ``p`` of a global parameter."""
    names = [n for n, _, _ in GLOBAL_PARAMS]
    return N_JOINTS * N_JOINT_PARAMS + names.index(name)


def derived_index(joint: int, which: str) -> int:
    """Index in ``k`` of a derived constant (``ca``, ``sa``, ``ct``, ``st``) of a joint."""
    order = ("ca", "sa", "ct", "st")
    return N_P + (joint - 1) * N_DERIVED_PER_JOINT + order.index(which)


@dataclass(frozen=True)
class ParamInfo:
    """One entry of ``p``: index, structured name (``a[1]``, ``gravity_z``), unit, text."""

    index: int
    name: str
    unit: str
    description: str
    joint: int  # 1..6, or 0 for a global parameter


def param_table() -> list[ParamInfo]:
    """Every entry of ``p`` in order. The FMU variable table is built from this."""
    out: list[ParamInfo] = []
    for j in range(1, N_JOINTS + 1):
        for name, unit, text in JOINT_PARAMS:
            out.append(ParamInfo(joint_index(j, name), f"{name}[{j}]", unit, text, j))
    for name, unit, text in GLOBAL_PARAMS:
        out.append(ParamInfo(global_index(name), name, unit, text, 0))
    return out


def robot_params(
    spec: RobotSpec,
    *,
    v_friction: float = DEFAULT_V_FRICTION,
    k_stop: float = DEFAULT_K_STOP,
    d_stop: float = DEFAULT_D_STOP,
) -> NDArray[np.float64]:
    """The raw parameter vector ``p`` of a robot, shape (N_P,)."""
    p = np.zeros(N_P)
    for j, js in enumerate(spec.joints, start=1):
        values = {
            "a": js.a, "alpha": js.alpha, "d": js.d, "theta": js.theta, "offset": js.offset,
            "qlim_lo": js.qlim[0], "qlim_hi": js.qlim[1], "m": js.m,
            "r_x": js.r[0], "r_y": js.r[1], "r_z": js.r[2],
            "I_xx": js.I[0], "I_yy": js.I[1], "I_zz": js.I[2],
            "I_xy": js.I[3], "I_yz": js.I[4], "I_xz": js.I[5],
            "Jm": js.Jm, "G": js.G, "B": js.B, "Tc_pos": js.Tc[0], "Tc_neg": js.Tc[1],
        }
        for name, value in values.items():
            p[joint_index(j, name)] = value
    for i, g in enumerate("xyz"):
        p[global_index(f"gravity_{g}")] = spec.gravity[i]
    base, tool = spec.base_matrix, spec.tool_matrix
    for r in range(3):
        for c in range(4):
            p[global_index(f"base_{r}{c}")] = base[r, c]
            p[global_index(f"tool_{r}{c}")] = tool[r, c]
    p[global_index("v_friction")] = v_friction
    p[global_index("k_stop")] = k_stop
    p[global_index("d_stop")] = d_stop
    return p
