"""Kinematics-only robots (issue 17, item 1): the toolbox's IRB140 with m = I = Jm = 0 on 4-6.

It loads with one warning per immobile joint; fkine, ikine, jacobians, rne, inertia,
gravload and friction agree with Pinocchio and the NumPy reference (the toolbox
itself is not a dependency); accel, the sim backend's RK4, the FMU build and
``armcosim simulate`` refuse with one message naming joints 4, 5, 6.
Run with ``python -m pytest tests/models/test_kinematics_only.py -q``.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from armcosim.gateway.cli import main
from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.errors import KinematicsOnlyError
from armcosim.models.fmu_build import ensure_fmu, fmu_path
from armcosim.models.robot import RobotSpec, load_robot_spec, robot_names
from tests.reference import assert_close
from tests.reference import numpy_ref as ref
from tests.reference.pin_model import PinRobot

DATA = Path(__file__).resolve().parent.parent / "data" / "robots"
IRB140 = DATA / "irb140_rtb.toml"
JOINT6 = DATA / "immobile_joint6.toml"
TOL = 1e-9
N_STATES = 50
REFUSAL = re.escape("is kinematics-only: nothing resists the acceleration of joint(s) 4, 5, 6")


@pytest.fixture(scope="module")
def spec() -> RobotSpec:
    return load_robot_spec(IRB140)


@pytest.fixture(scope="module")
def arm(spec: RobotSpec) -> Arm:
    return arm_from_spec(spec)


@pytest.fixture(scope="module")
def states(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(17)
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    q = rng.uniform(lo, hi, size=(N_STATES, 6))
    return q, rng.normal(size=(N_STATES, 6)), rng.normal(size=(N_STATES, 6))


def test_irb140_loads_as_kinematics_only_with_a_warning_per_joint(spec: RobotSpec) -> None:
    assert spec.immobile_joints == (4, 5, 6) and spec.kinematics_only
    jm = [w for w in spec.warnings if w.path.endswith(".Jm")]
    assert [w.path for w in jm] == ["joint[4].Jm", "joint[5].Jm", "joint[6].Jm"]
    assert all("kinematics-only" in w.expected for w in jm)


def test_shipped_robots_are_not_kinematics_only() -> None:
    assert all(not load_robot_spec(n).kinematics_only for n in robot_names())


def test_check_reports_the_scope_as_warnings_and_exit_0() -> None:
    run = subprocess.run([sys.executable, "-m", "armcosim.gateway", "check", str(IRB140)],
                         capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 0, run.stderr
    assert "kinematics-only (joints 4, 5, 6 immobile" in run.stdout
    assert "error:" not in run.stderr
    assert run.stderr.count("warning: joint[") >= 3


def test_kinematics_agree_with_pinocchio_and_numpy(spec: RobotSpec, arm: Arm,
                                                   states: tuple[np.ndarray, ...]) -> None:
    q, qd, _ = states
    pin = PinRobot.from_spec(spec)
    assert_close(arm.fkine(q), pin.fkine(q), TOL, "fkine vs Pinocchio")
    assert_close(arm.fkine(q), ref.fkine(spec, q), TOL, "fkine vs NumPy")
    assert_close(arm.jacob0(q), pin.jacob0(q), TOL, "jacob0 vs Pinocchio")
    assert_close(arm.jacob0_dot(q, qd), pin.jacob0_dot(q, qd), TOL, "jacob0_dot vs Pinocchio")
    assert_close(arm.wrist_centre(q), ref.wrist_centre(spec, q), TOL, "wrist vs NumPy")


def close_to_scale(actual: np.ndarray, reference: np.ndarray, what: str) -> None:
    """Errors relative to the largest reference entry.

    The toolbox's 198 km centre of mass of link 2 makes gravity torques ~3e7 N·m, so
    joint 1's torque (0 in exact arithmetic) is a difference of such terms: its
    rounding noise (~1e-9 N·m) is relative to the scale, not to its own size.
    """
    scale = max(1.0, float(np.max(np.abs(reference))))
    assert_close(actual / scale, reference / scale, TOL, what)


def test_dynamics_that_need_no_inverse_agree(spec: RobotSpec, arm: Arm,
                                             states: tuple[np.ndarray, ...]) -> None:
    q, qd, qdd = states
    pin = PinRobot.from_spec(spec)
    close_to_scale(arm.rne(q, qd, qdd), pin.rne(q, qd, qdd), "rne vs Pinocchio")
    close_to_scale(arm.rne(q, qd, qdd), ref.rne(spec, q, qd, qdd), "rne vs NumPy")
    close_to_scale(arm.inertia(q), pin.inertia(q), "inertia vs Pinocchio")
    close_to_scale(arm.gravload(q), pin.gravload(q), "gravload vs Pinocchio")
    assert_close(arm.friction(qd), ref.friction(spec, qd), TOL, "friction vs NumPy")
    # The mass matrix is singular exactly where the loader said: rows 4-6 are zero.
    M = arm.inertia(q)
    assert np.all(M[:, 3:, :] == 0) and np.all(M[:, :, 3:] == 0)


def test_ikine_inverts_fkine(spec: RobotSpec, arm: Arm, states: tuple[np.ndarray, ...]) -> None:
    q = states[0]
    T = arm.fkine(q)
    for i in range(N_STATES):
        sols = arm.ikine_result(T[i])
        assert sols.q.shape[0] >= 1
        # Every solution reproduces the pose (NumPy's FK, not ours).
        assert_close(ref.fkine(spec, sols.q), np.broadcast_to(T[i], (len(sols.q), 4, 4)),
                     TOL, f"fkine(ikine(T)) at state {i}")


@pytest.mark.parametrize("method", ["accel", "accel_sim"])
def test_forward_dynamics_refuses_naming_the_joints(arm: Arm, method: str) -> None:
    with pytest.raises(KinematicsOnlyError, match=REFUSAL):
        getattr(arm, method)(np.zeros(6), np.zeros(6), np.zeros(6))


def test_rk4_and_the_sim_backend_refuse(arm: Arm, spec: RobotSpec) -> None:
    with pytest.raises(KinematicsOnlyError, match=REFUSAL):
        arm.rk4(np.zeros(6), np.zeros(6), np.zeros(6), 1e-3)
    from armcosim.gateway.backends import open_backend

    with pytest.raises(KinematicsOnlyError, match=REFUSAL):
        open_backend("sim", spec=spec, period=1e-3)


def test_fmu_build_refuses_before_any_work(spec: RobotSpec) -> None:
    with pytest.raises(KinematicsOnlyError, match=REFUSAL):
        ensure_fmu(spec, fmi_version=3)
    assert not fmu_path(spec, 3).exists()


@pytest.mark.parametrize("argv", [["build", "--robot", str(IRB140), "--fmi", "3"],
                                  ["simulate", str(IRB140)],
                                  ["dynamics", str(IRB140), "--q", "0,0,0,0,0,0",
                                   "--qd", "0,0,0,0,0,0", "--tau", "0,0,0,0,0,0"]])
def test_cli_refuses_with_exit_2_and_one_message(argv: list[str],
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert re.search(REFUSAL, err) and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


def test_cli_inverse_dynamics_works(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["dynamics", str(IRB140), "--q", "0,0.3,0,0,0,0", "--qd", "0,0,0,0,0,0",
                 "--qdd", "0,0,0,0,0,0", "--json"]) == 0
    assert '"tau"' in capsys.readouterr().out


def test_one_immobile_last_joint_is_named_alone() -> None:
    spec = load_robot_spec(JOINT6)
    assert spec.immobile_joints == (6,)
    with pytest.raises(KinematicsOnlyError, match=r"joint\(s\) 6 .*no mass or inertia on link 6"):
        arm_from_spec(spec).accel(np.zeros(6), np.zeros(6), np.zeros(6))
