"""The product (generated C through ``armcosim.models.arm``) against independent references.

For every shipped robot and for a seeded random robot of each arm type, on 240
seeded states that include qd = 0 rows and joints at exactly 0, ±pi/2 and pi:

* Pinocchio (``tests/reference/pin_model.py``) for fkine, jacob0, jacob0_dot, rne,
  gravload, inertia and accel; it has no friction, so those comparisons use a copy
  of the spec with B = Tc = 0 and motor inertia either off or as armature;
* the NumPy reference (``tests/reference/numpy_ref.py``) for everything, friction
  and motor inertia included;
* central finite differences of the product itself for jacob0 (from fkine),
  jacob0_dot (from jacob0) and coriolis (Christoffel symbols of FD of M);
* physics: M symmetric positive definite, Mdot - 2C skew-symmetric, rne equal to
  M qdd + C qd + g - friction, accel inverting rne; and batch calls equal to
  row-by-row calls.

Errors are ``|x - ref| / max(1, |ref|)`` (see ``tests.reference.rel_err``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import pytest

from armcosim.models.arm import Arm, arm_from_spec, load_robot
from armcosim.models.robot import RobotSpec, load_robot_spec, robot_names
from tests.reference import (
    assert_close,
    fd_dinertia,
    fd_jacob0,
    fd_time_derivative,
)
from tests.reference import numpy_ref as ref
from tests.reference.pin_model import PinRobot
from tests.reference.random_robots import ARM_TYPES, rigid_copy, seeded_spec, seeded_states

Array = np.ndarray[Any, np.dtype[np.float64]]
TOL = 1e-9  # product vs an exact reference
FD_TOL = 1e-6  # product vs central finite differences
N_STATES = 240
N_ROWS = 30  # rows compared one by one against the batch call

SHIPPED = [f"shipped:{name}" for name in robot_names()]
RANDOM = [f"random:{arm_type}" for arm_type in ARM_TYPES]


@dataclass
class Case:
    """One robot under test, its states and (lazily) its reference models."""

    spec: RobotSpec
    arm: Arm
    q: Array
    qd: Array
    qdd: Array

    @cached_property
    def rigid_arm(self) -> Arm:
        """The product for the spec without friction and motor inertia."""
        return arm_from_spec(rigid_copy(self.spec))

    @cached_property
    def motor_arm(self) -> Arm:
        """The product for the spec without friction, with motor inertia."""
        return arm_from_spec(rigid_copy(self.spec, keep_motor=True))

    @cached_property
    def pin(self) -> PinRobot:
        """Pinocchio with motor inertia as armature (no friction)."""
        return PinRobot.from_spec(self.spec, with_motor=True)

    @cached_property
    def pin_rigid(self) -> PinRobot:
        """Pinocchio without motor inertia."""
        return PinRobot.from_spec(self.spec, with_motor=False)

    @cached_property
    def tau(self) -> Array:
        """Joint torques of the states by the NumPy reference (friction included)."""
        return ref.rne(self.spec, self.q, self.qd, self.qdd)


@pytest.fixture(scope="module", params=SHIPPED + RANDOM)
def case(request: pytest.FixtureRequest) -> Case:
    kind, name = str(request.param).split(":")
    if kind == "shipped":
        spec = load_robot_spec(name)
        arm = load_robot(name)
        assert arm.spec == spec
    else:
        spec = seeded_spec(name)
        arm = arm_from_spec(spec)
    q, qd, qdd = seeded_states(spec, N_STATES)
    return Case(spec, arm, q, qd, qdd)


def _mv(M: Array, x: Array) -> Array:
    """Batched matrix-vector product, (n, 6, 6) x (n, 6) -> (n, 6)."""
    return np.asarray(np.einsum("bij,bj->bi", M, x))


def test_every_arm_type_is_shipped() -> None:
    names = set(robot_names())
    expected = {"puma560", "stanford"} | {f"example_{t.lower()}" for t in ARM_TYPES}
    assert expected <= names, f"missing robot files: {sorted(expected - names)}"
    types = {load_robot_spec(f"example_{t.lower()}").arm_type for t in ARM_TYPES}
    assert types == set(ARM_TYPES)


# --- Kinematics --------------------------------------------------------------------


def test_fkine(case: Case) -> None:
    T = case.arm.fkine(case.q)
    assert_close(T, ref.fkine(case.spec, case.q), TOL, "fkine vs numpy_ref")
    assert_close(T, case.pin.fkine(case.q), TOL, "fkine vs Pinocchio")


def test_frames(case: Case) -> None:
    F = case.arm.frames(case.q)
    assert F.shape == (case.q.shape[0], 8, 4, 4)
    assert_close(F[:, :7], ref.frames(case.spec, case.q), TOL, "frames vs numpy_ref")
    assert_close(F[:, 7], case.arm.fkine(case.q), 0.0, "last frame vs fkine")
    assert case.arm.frames(case.q[0]).shape == (8, 4, 4)


def test_wrist_centre(case: Case) -> None:
    assert_close(case.arm.wrist_centre(case.q), ref.wrist_centre(case.spec, case.q), TOL,
                 "wrist_centre vs numpy_ref")


def test_jacob0(case: Case) -> None:
    J = case.arm.jacob0(case.q)
    assert_close(J, ref.jacob0(case.spec, case.q), TOL, "jacob0 vs numpy_ref")
    assert_close(J, case.pin.jacob0(case.q), TOL, "jacob0 vs Pinocchio")
    assert_close(J, fd_jacob0(case.arm.fkine, case.q), FD_TOL, "jacob0 vs FD of fkine")


def test_jacob0_dot(case: Case) -> None:
    Jd = case.arm.jacob0_dot(case.q, case.qd)
    assert_close(Jd, ref.jacob0_dot(case.spec, case.q, case.qd), TOL, "jacob0_dot vs numpy_ref")
    assert_close(Jd, case.pin.jacob0_dot(case.q, case.qd), TOL, "jacob0_dot vs Pinocchio")
    assert_close(Jd, fd_time_derivative(case.arm.jacob0, case.q, case.qd), FD_TOL,
                 "jacob0_dot vs FD of jacob0")


# --- Dynamics ----------------------------------------------------------------------


def test_rne_vs_numpy_ref(case: Case) -> None:
    assert_close(case.arm.rne(case.q, case.qd, case.qdd), case.tau, TOL,
                 "rne (motor inertia, friction) vs numpy_ref")


def test_rne_vs_pinocchio(case: Case) -> None:
    q, qd, qdd = case.q, case.qd, case.qdd
    assert_close(case.rigid_arm.rne(q, qd, qdd), case.pin_rigid.rne(q, qd, qdd), TOL,
                 "rne (Jm = B = Tc = 0) vs Pinocchio rnea")
    assert_close(case.motor_arm.rne(q, qd, qdd), case.pin.rne(q, qd, qdd), TOL,
                 "rne (B = Tc = 0, Jm as armature) vs Pinocchio rnea")


def test_gravload(case: Case) -> None:
    g = case.arm.gravload(case.q)
    zero = np.zeros_like(case.q)
    assert_close(g, ref.gravload(case.spec, case.q), TOL, "gravload vs numpy_ref")
    assert_close(g, case.pin.gravload(case.q), TOL, "gravload vs Pinocchio")
    assert_close(g, case.arm.rne(case.q, zero, zero), TOL, "gravload vs rne(q, 0, 0)")


def test_friction(case: Case) -> None:
    F = case.arm.friction(case.qd)
    assert_close(F, ref.friction(case.spec, case.qd), TOL, "friction vs numpy_ref")
    assert np.all(F[case.qd == 0.0] == 0.0), "friction at qd = 0 must be 0 (Corke's law)"
    assert np.all(case.rigid_arm.friction(case.qd) == 0.0)


def test_inertia(case: Case) -> None:
    M = case.arm.inertia(case.q)
    assert_close(M, ref.inertia(case.spec, case.q), TOL, "inertia vs numpy_ref")
    assert_close(M, case.pin.inertia(case.q), TOL, "inertia vs Pinocchio crba (armature)")
    assert_close(case.rigid_arm.inertia(case.q), case.pin_rigid.inertia(case.q), TOL,
                 "inertia (Jm = 0) vs Pinocchio crba")
    assert_close(M, np.swapaxes(M, 1, 2), 1e-12, "inertia symmetric")
    eig_min = np.linalg.eigvalsh(M)[:, 0]
    assert np.all(eig_min > 0.0), f"inertia not positive definite: min eigenvalue {eig_min.min()}"


def test_coriolis(case: Case) -> None:
    q, qd = case.q, case.qd
    C = case.arm.coriolis(q, qd)
    assert_close(C, ref.coriolis(case.spec, q, qd), TOL, "coriolis vs numpy_ref")
    dM = fd_dinertia(case.arm.inertia, q)
    assert_close(C, ref.christoffel(dM, qd), FD_TOL, "coriolis vs Christoffel of FD of M")
    assert_close(_mv(C, qd), case.pin.velocity_torque(q, qd), TOL, "C qd vs Pinocchio")


def test_passivity(case: Case) -> None:
    q, qd = case.q, case.qd
    Mdot = fd_time_derivative(case.arm.inertia, q, qd)
    N = Mdot - 2.0 * case.arm.coriolis(q, qd)
    assert_close(N + np.swapaxes(N, 1, 2), np.zeros_like(N), FD_TOL, "Mdot - 2C skew-symmetric")


def test_rne_equals_lagrange_form(case: Case) -> None:
    q, qd, qdd = case.q, case.qd, case.qdd
    arm = case.arm
    lagrange = (_mv(arm.inertia(q), qdd) + _mv(arm.coriolis(q, qd), qd) + arm.gravload(q)
                - arm.friction(qd))
    assert_close(arm.rne(q, qd, qdd), lagrange, TOL, "rne vs M qdd + C qd + g - friction")


def test_accel(case: Case) -> None:
    q, qd, qdd = case.q, case.qd, case.qdd
    arm = case.arm
    tau_rand = np.random.default_rng(11).normal(0.0, 20.0, size=q.shape)
    assert_close(arm.accel(q, qd, case.tau), qdd, TOL, "accel(q, qd, rne_ref(q, qd, qdd))")
    assert_close(arm.accel(q, qd, arm.rne(q, qd, qdd)), qdd, TOL, "accel(q, qd, rne(q, qd, qdd))")
    assert_close(arm.accel(q, qd, tau_rand), ref.accel(case.spec, q, qd, tau_rand), TOL,
                 "accel vs numpy_ref")
    assert_close(case.rigid_arm.accel(q, qd, tau_rand), case.pin_rigid.accel(q, qd, tau_rand),
                 TOL, "accel (Jm = B = Tc = 0) vs Pinocchio aba")
    assert_close(case.motor_arm.accel(q, qd, tau_rand), case.pin.accel(q, qd, tau_rand), TOL,
                 "accel (B = Tc = 0, Jm as armature) vs Pinocchio aba")


# --- API shapes: a batch equals its rows -------------------------------------------


def _methods(arm: Arm, q: Array, qd: Array, qdd: Array) -> dict[str, tuple[Any, tuple[Array, ...],
                                                                         tuple[int, ...]]]:
    return {
        "fkine": (arm.fkine, (q,), (4, 4)),
        "wrist_centre": (arm.wrist_centre, (q,), (3,)),
        "jacob0": (arm.jacob0, (q,), (6, 6)),
        "jacob0_dot": (arm.jacob0_dot, (q, qd), (6, 6)),
        "rne": (arm.rne, (q, qd, qdd), (6,)),
        "inertia": (arm.inertia, (q,), (6, 6)),
        "coriolis": (arm.coriolis, (q, qd), (6, 6)),
        "gravload": (arm.gravload, (q,), (6,)),
        "friction": (arm.friction, (qd,), (6,)),
        "accel": (arm.accel, (q, qd, qdd), (6,)),
    }


def test_batch_equals_rows(case: Case) -> None:
    q, qd, qdd = case.q[:N_ROWS], case.qd[:N_ROWS], case.qdd[:N_ROWS]
    for name, (fn, args, shape) in _methods(case.arm, q, qd, qdd).items():
        batch = np.asarray(fn(*args))
        assert batch.shape == (N_ROWS, *shape), f"{name}: batch shape {batch.shape}"
        rows = [np.asarray(fn(*(a[i] for a in args))) for i in range(N_ROWS)]
        assert rows[0].shape == shape, f"{name}: single-row shape {rows[0].shape}"
        assert_close(batch, np.array(rows), 1e-15, f"{name}: batch vs row by row")
