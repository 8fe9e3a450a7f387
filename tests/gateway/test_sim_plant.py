"""The sim backend's plant step in C (``acs_plant_step``, models/csrc/plant.c): a servo
period is one C call. Its trajectories are those of the per-inner-step Python loop it
replaced (``Arm.rk4`` then ``Arm.accel_sim``, the generated functions called from
Python) bit for bit, and agree with an independent classical RK4 written here in NumPy
over ``Arm.accel_sim``, through friction and into the joint stops."""

from __future__ import annotations

import ctypes

import numpy as np
import pytest
from numpy.typing import NDArray

from armcosim.gateway.backends.sim import SimBackend, _PlantArgs
from armcosim.gateway.errors import ConfigError
from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.clib import check
from armcosim.models.errors import ModelEvalError
from armcosim.models.params import param_table
from armcosim.models.robot import RobotSpec, load_robot_spec
from tests.gateway.backend_runs import record

PERIOD, H = 4e-3, 1e-3
N_PERIODS = 150


@pytest.fixture(scope="module", params=["puma560", "example_prr"])
def spec(request: pytest.FixtureRequest) -> RobotSpec:
    return load_robot_spec(request.param)


def _torques(spec: RobotSpec, seed: int) -> NDArray[np.float64]:
    """Seeded torques (periods, 6), a quarter of each joint's limit, so the arm is
    pushed into its stops within the run (5 N·m or N where a joint has no limit)."""
    be = SimBackend(spec, period=PERIOD, h_internal=H)
    limit = np.where(np.isfinite(be.tau_limit), be.tau_limit, 5.0)
    be.shutdown()
    rng = np.random.default_rng(seed)
    tau = rng.uniform(-0.25, 0.25, (N_PERIODS, 6)) * limit
    return np.asarray(tau.cumsum(axis=0).clip(-limit, limit) / 4.0)


def _start(spec: RobotSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    q0 = lo + 0.02 * (hi - lo)  # next to the lower stops, moving into them
    qd0 = -0.5 * np.ones(6)
    return q0, qd0


def _backend_run(spec: RobotSpec, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    q0, qd0 = _start(spec)
    return record(SimBackend(spec, period=PERIOD, h_internal=H, q0=q0, qd0=qd0), tau)


def _python_loop(arm: Arm, spec: RobotSpec, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The sim backend's advance before the C step: acs_rk4 per inner step, called
    from Python, then acs_accel_sim for the reported acceleration."""
    q, qd = _start(spec)
    out = np.zeros((N_PERIODS, 3, 6))
    for i in range(N_PERIODS):
        for _ in range(round(PERIOD / H)):
            q, qd = arm.rk4(q, qd, tau[i], PERIOD / round(PERIOD / H))
        out[i] = q, qd, arm.accel_sim(q, qd, tau[i])
    return out


def _numpy_rk4(arm: Arm, spec: RobotSpec, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Classical RK4 (Butcher tableau 1/2, 1/2, 1; weights 1/6, 1/3, 1/3, 1/6) written
    out here over the generated accel_sim only: an independent check of acs_rk4."""
    q, qd = _start(spec)
    h = PERIOD / round(PERIOD / H)
    out = np.zeros((N_PERIODS, 3, 6))
    for i in range(N_PERIODS):
        for _ in range(round(PERIOD / H)):
            def f(x: NDArray[np.float64], v: NDArray[np.float64],
                  t: NDArray[np.float64] = tau[i]) -> NDArray[np.float64]:
                return arm.accel_sim(x, v, t)
            a1 = f(q, qd)
            a2 = f(q + h / 2 * qd, qd + h / 2 * a1)
            v2 = qd + h / 2 * a1
            a3 = f(q + h / 2 * v2, qd + h / 2 * a2)
            v3 = qd + h / 2 * a2
            a4 = f(q + h * v3, qd + h * a3)
            v4 = qd + h * a3
            q = q + h / 6 * (qd + 2 * v2 + 2 * v3 + v4)
            qd = qd + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        out[i] = q, qd, f(q, qd)
    return out


def test_c_step_equals_the_python_loop_and_an_independent_rk4(spec: RobotSpec) -> None:
    tau = _torques(spec, seed=20)
    arm = arm_from_spec(spec)
    c = _backend_run(spec, tau)
    py = _python_loop(arm, spec, tau)
    # the same generated functions with the same arguments: the same bits
    np.testing.assert_array_equal(c, py)
    ref = _numpy_rk4(arm, spec, tau)
    scale = np.abs(ref).max(axis=0) + 1.0
    assert np.all(np.abs(c - ref) <= 1e-9 * scale)
    # the run went through the stops (else the stop law would be untested here)
    q = c[:, 0]
    beyond = (q < spec.qlim[:, 0]) | (q > spec.qlim[:, 1])
    assert beyond.any()


def test_reset_parameters_reach_the_c_step(spec: RobotSpec) -> None:
    """set_params updates the constants in place: the C step sees a new payload."""
    tau = _torques(spec, seed=3)[:20]
    be = SimBackend(spec, period=PERIOD, h_internal=H)
    be.enable()
    runs = []
    for mass in (None, 5.0):
        be.reset(parameters=None if mass is None else {"m[6]": mass})
        be.enable()
        for t in tau:
            be.write_torque(t)
            be.advance()
        runs.append(be.read_state().q.copy())
    arm = arm_from_spec(spec)
    p = arm.p.copy()
    p[{i.name: i.index for i in param_table()}["m[6]"]] = 5.0
    arm.set_params(p)
    q, qd = spec.qlim.mean(axis=1), np.zeros(6)
    for t in tau:
        for _ in range(4):
            q, qd = arm.rk4(q, qd, t, H)
    np.testing.assert_array_equal(runs[1], q)
    assert not np.array_equal(runs[0], runs[1])
    be.shutdown()


def test_a_negative_step_count_is_refused_by_name() -> None:
    arm = arm_from_spec(load_robot_spec("puma560"))
    fn = arm.lib.function("acs_plant_step")
    x, tau, h, qdd = np.zeros(12), np.zeros(6), np.array([1e-3]), np.zeros(6)
    rc = fn(arm.k.ctypes.data, x.ctypes.data, tau.ctypes.data, h.ctypes.data, -1,
            qdd.ctypes.data)
    assert rc == 1  # ACS_PLANT_BAD_STEPS of plant.h
    with pytest.raises(ModelEvalError, match="acs_plant_step returned 1"):
        check(rc, "acs_plant_step")


def test_the_one_pointer_form_is_the_six_argument_step() -> None:
    """acs_plant_period (the sim backend's call) reads acs_plant_step's six arguments from
    its struct: the same state bits from the same inputs, and the same refusal of n < 0."""
    arm = arm_from_spec(load_robot_spec("puma560"))
    step, period = arm.lib.function("acs_plant_step"), arm.lib.function("acs_plant_period")
    rng = np.random.default_rng(7)
    x0 = np.concatenate([load_robot_spec("puma560").qlim.mean(axis=1), rng.normal(0, 0.5, 6)])
    tau, h = rng.normal(0, 5.0, 6), np.array([1e-3])
    x_a, x_b, qdd_a, qdd_b = x0.copy(), x0.copy(), np.zeros(6), np.zeros(6)
    assert step(arm.k.ctypes.data, x_a.ctypes.data, tau.ctypes.data, h.ctypes.data, 3,
                qdd_a.ctypes.data) == 0
    args = _PlantArgs(k=arm.k.ctypes.data, x=x_b.ctypes.data, tau=tau.ctypes.data,
                      h=h.ctypes.data, qdd=qdd_b.ctypes.data, n=3)
    assert period(ctypes.byref(args)) == 0
    np.testing.assert_array_equal(x_b, x_a)
    np.testing.assert_array_equal(qdd_b, qdd_a)
    assert not np.array_equal(x_b, x0)
    args.n = -1
    assert period(ctypes.byref(args)) == 1  # ACS_PLANT_BAD_STEPS
    np.testing.assert_array_equal(x_b, x_a)


def test_advance_periods_is_that_many_advances_to_the_bit(spec: RobotSpec) -> None:
    # the drive twin's CST path: a SYNC period of n plant periods in one C call
    tau = _torques(spec, seed=21)[:40]
    q0, qd0 = _start(spec)
    one = SimBackend(spec, period=PERIOD, h_internal=H, q0=q0, qd0=qd0)
    many = SimBackend(spec, period=PERIOD, h_internal=H, q0=q0, qd0=qd0)
    for be in (one, many):
        be.enable()
    for i, n in enumerate([1, 4, 3, 4, 0, 2] * 5):
        for be in (one, many):
            be.write_torque(tau[i])
        for _ in range(n):
            one.advance()
        many.advance_periods(n)
        assert many.k == one.k and many.t == one.t and many.state.t == one.state.t
        np.testing.assert_array_equal(many.state.stacked, one.state.stacked)
    with pytest.raises(ConfigError, match="advance_periods: n = -1"):
        many.advance_periods(-1)
    for be in (one, many):
        be.shutdown()
