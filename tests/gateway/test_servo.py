"""The C servo laws against a NumPy statement of the same equations."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.errors import ConfigError
from armcosim.models.arm import Arm, load_robot
from armcosim.models.params import global_index
from armcosim.models.robot import RobotSpec
from tests.reference import numpy_ref


@pytest.fixture(scope="module")
def puma() -> Arm:
    return load_robot("puma560")


def _gains(rng: np.random.Generator) -> Gains:
    return Gains(kp=tuple(rng.uniform(10, 100, 6)), ki=tuple(rng.uniform(0, 5, 6)),
                 kd=tuple(rng.uniform(1, 10, 6)), kff=tuple(rng.uniform(0, 1, 6)))


def numpy_ref_rigid(arm: Arm) -> RobotSpec:
    return replace(arm.spec, joints=tuple(replace(j, B=0.0, Tc=(0.0, 0.0))
                                          for j in arm.spec.joints))


def _friction_sim(arm: Arm, qd: np.ndarray) -> np.ndarray:
    vs = arm.p[global_index("v_friction")]
    out = np.zeros(6)
    for i, j in enumerate(arm.spec.joints):
        coulomb = np.tanh(qd[i] / vs) * (j.Tc[0] if qd[i] >= 0 else -j.Tc[1])
        out[i] = j.G**2 * j.B * qd[i] + abs(j.G) * coulomb
    return out


def _ref_step(law: str, arm: Arm, g: Gains, dt: float, integ: np.ndarray, q: np.ndarray,
              qd: np.ndarray, qr: np.ndarray, qdr: np.ndarray,
              qddr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kp, ki, kd, kff = (np.array(x) for x in (g.kp, g.ki, g.kd, g.kff))
    e, de = qr - q, qdr - qd
    integ = integ + e * dt
    if law == "computed_torque":
        v = qddr + kd * de + kp * e + ki * integ
        # The law compensates the simulation's friction: Coulomb regularised by
        # tanh(qd / v_friction) (the exact law's sign jump replaced), viscous as is.
        tau = numpy_ref.rne(numpy_ref_rigid(arm), q, qd, v) + _friction_sim(arm, qd)
    else:
        tau = kff * qddr + kd * de + kp * e + ki * integ
        if law == "pid_gravity":
            tau = tau + numpy_ref.gravload(arm.spec, q)
    return tau, integ


@pytest.mark.parametrize("law", ["pid", "pid_gravity", "computed_torque"])
def test_laws_match_reference(puma: Arm, law: str, rng: np.random.Generator) -> None:
    g = _gains(rng)
    dt = 1e-3
    servo = Servo(puma, ServoConfig(law=law, gains=g, dt=dt, tau_max=(1e9,) * 6))
    integ = np.zeros(6)
    for _ in range(20):
        q, qd, qr, qdr, qddr = (rng.uniform(-1, 1, 6) for _ in range(5))
        sat = servo.step(q, qd, qr, qdr, qddr)
        want, integ = _ref_step(law, puma, g, dt, integ, q, qd, qr, qdr, qddr)
        assert sat == 0
        np.testing.assert_allclose(servo.tau, want, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(servo.integral, integ, rtol=1e-14, atol=1e-15)


def test_saturation_is_reported_and_antiwindup(puma: Arm) -> None:
    g = Gains(kp=(100.0,) * 6, ki=(50.0,) * 6, kd=(0.0,) * 6)
    servo = Servo(puma, ServoConfig(law="pid", gains=g, dt=1e-3, tau_max=(1.0,) * 6))
    z = np.zeros(6)
    qr = np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(100):
        sat = servo.step(z, z, qr, z, z)
        assert sat == 0b1
        assert servo.tau[0] == 1.0 and servo.tau_raw[0] > 1.0
    # Clipped with the error pushing further out: the integrator must not wind up.
    assert servo.integral[0] == 0.0
    # Still clipped high (a velocity reference drives it), but now the position error
    # is negative: integrating pulls the output back inside, so it is allowed.
    servo.set_gains(Gains(kp=(100.0,) * 6, ki=(50.0,) * 6, kd=(100.0,) * 6))
    q = np.array([0.01, 0, 0, 0, 0, 0])
    sat = servo.step(q, z, z, qr, z)
    assert sat == 0b1 and servo.tau_raw[0] > 1.0
    assert servo.integral[0] == pytest.approx(-1e-5, rel=1e-12)


def test_integrator_bound(puma: Arm) -> None:
    g = Gains(kp=(0.0,) * 6, ki=(10.0,) * 6, kd=(0.0,) * 6)
    servo = Servo(puma, ServoConfig(law="pid", gains=g, dt=0.1, tau_max=(1e6,) * 6,
                                    i_max=(2.0,) * 6))
    z, qr = np.zeros(6), np.full(6, 1.0)
    for _ in range(50):
        servo.step(z, z, qr, z, z)
    np.testing.assert_allclose(servo.tau, 2.0)


def test_derivative_on_measurement(puma: Arm) -> None:
    g = Gains(kp=(0.0,) * 6, ki=(0.0,) * 6, kd=(3.0,) * 6)
    servo = Servo(puma, ServoConfig(law="pid", gains=g, dt=1e-3, tau_max=(1e6,) * 6,
                                    d_on_measurement=True))
    z, v = np.zeros(6), np.full(6, 2.0)
    servo.step(z, z, z, v, z)  # a reference velocity step gives no derivative kick
    np.testing.assert_array_equal(servo.tau, 0.0)
    servo.step(z, v, z, z, z)
    np.testing.assert_allclose(servo.tau, -6.0)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"kp": 1, "kd": 1, "kx": 1}, r"ctrl.kx = \(unknown key\)"),
        ({"kd": 1}, r"ctrl.kp = \(missing\)"),
        ({"kp": [1, 2, 3], "kd": 1}, "ctrl.kp = "),
        ({"kp": -1, "kd": 1}, r"ctrl.kp = -1: expected a finite number >= 0"),
        ({"kp": 1, "kd": [1, 1, 1, 1, 1, "x"]}, r"ctrl.kd\[6\] = 'x'"),
        ({"kp": math.nan, "kd": 1}, "finite"),
    ],
)
def test_bad_gains(data: dict[str, object], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        Gains.from_config("ctrl", data)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"law": "lqr"}, "controller.law = 'lqr'"),
        ({"dt": 0.0}, "servo period = 0.0"),
        ({"tau_max": (1.0,) * 5}, "tau_max: expected 6"),
        ({"tau_max": (1.0, 1.0, 1.0, 1.0, 1.0, -1.0)}, r"tau_max\[6\] = -1.0"),
    ],
)
def test_bad_servo_config(kwargs: dict[str, object], fragment: str) -> None:
    base: dict[str, object] = {"law": "pid", "gains": Gains((1.0,) * 6, (0.0,) * 6, (1.0,) * 6),
                               "dt": 1e-3, "tau_max": (1.0,) * 6}
    base.update(kwargs)
    with pytest.raises(ConfigError, match=fragment):
        ServoConfig(**base)  # type: ignore[arg-type]


def test_gain_change_is_bumpless(puma: Arm) -> None:
    g1 = Gains(kp=(100.0,) * 6, ki=(40.0,) * 6, kd=(10.0,) * 6)
    servo = Servo(puma, ServoConfig(law="pid", gains=g1, dt=1e-3, tau_max=(1e6,) * 6))
    z, qr = np.zeros(6), np.full(6, 0.1)
    for _ in range(200):
        servo.step(z, z, qr, z, z)
    servo.step(z, z, qr, z, z)
    before = servo.tau.copy()
    # Same error, new ki: the output must not jump by more than one step's integration.
    g2 = Gains(kp=g1.kp, ki=(10.0,) * 6, kd=g1.kd)
    servo.set_gains(g2)
    servo.step(z, z, qr, z, z)
    step_increment = 10.0 * 0.1 * 1e-3
    np.testing.assert_allclose(servo.tau, before + step_increment, rtol=0, atol=1e-12)
    assert servo.config.gains == g2


def test_compiled_limit_check_matches_numpy(puma: Arm, rng: np.random.Generator) -> None:
    g = Gains(kp=(1.0,) * 6, ki=(0.0,) * 6, kd=(1.0,) * 6)
    servo = Servo(puma, ServoConfig(law="pid", gains=g, dt=1e-3, tau_max=(1.0,) * 6))
    lo, hi = -rng.uniform(0.5, 2, 6), rng.uniform(0.5, 2, 6)
    vmax, emax = rng.uniform(0.5, 2, 6), np.full(6, 0.3)
    check = servo.limits_checker(np.concatenate([lo, hi, vmax, emax]))
    for _ in range(500):
        q, qd, e = rng.uniform(-2.5, 2.5, 6), rng.uniform(-2.5, 2.5, 6), rng.uniform(-0.5, 0.5, 6)
        if rng.uniform() < 0.1:
            q[rng.integers(6)] = np.nan
        bad = [~((q >= lo) & (q <= hi)), ~(np.abs(qd) <= vmax), ~(np.abs(e) <= emax)]
        want = sum(int(b) << (6 * i + j) for i, arr in enumerate(bad) for j, b in enumerate(arr))
        assert check(q, qd, e) == want
