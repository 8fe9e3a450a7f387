"""Cartesian straight-line paths through the closed-form IK."""

from __future__ import annotations

import numpy as np
import pytest

from armcosim.gateway.errors import ConfigError
from armcosim.gateway.trajectory import CartesianLine
from armcosim.models.arm import Arm, load_robot
from tests.reference import numpy_ref

Q0 = np.array([0.2, -0.6, 0.3, 0.4, 0.7, -0.3])


@pytest.fixture(scope="module")
def puma() -> Arm:
    return load_robot("puma560")


def _goal(puma: Arm, dp: list[float], rot_z: float) -> np.ndarray:
    T = puma.fkine(Q0).copy()
    T[:3, 3] += dp
    c, s = np.cos(rot_z), np.sin(rot_z)
    T[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return T


def test_samples_lie_on_the_line_with_slerp(puma: Arm) -> None:
    T1 = _goal(puma, [0.1, -0.08, 0.05], 0.4)
    path = CartesianLine(puma, T1, 1.0, q_start=Q0)
    samples = path.sample(100.0)
    p0, p1 = path.T0[:3, 3], T1[:3, 3]
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    for q in samples.q:
        T = numpy_ref.fkine(puma.spec, q)  # independent forward kinematics
        off = (T[:3, 3] - p0) - ((T[:3, 3] - p0) @ u) * u
        assert np.linalg.norm(off) <= 1e-9
    np.testing.assert_allclose(samples.q[0], Q0, atol=1e-9)
    np.testing.assert_allclose(numpy_ref.fkine(puma.spec, samples.q[-1]), T1, atol=1e-9)
    # Orientation follows the slerp: compare with the path's own pose at each s.
    for t, q in zip(samples.t[::10], samples.q[::10], strict=True):
        s = path._scaling(float(t))[0]
        np.testing.assert_allclose(numpy_ref.fkine(puma.spec, q)[:3, :3],
                                   path.pose(s)[:3, :3], atol=1e-9)


def test_joint_rates_match_finite_differences(puma: Arm) -> None:
    path = CartesianLine(puma, _goal(puma, [0.05, 0.05, -0.05], -0.3), 0.8, q_start=Q0)
    t = np.linspace(0.05, 0.75, 15)
    h = 1e-5
    _, qd, qdd = path.evaluate(t)
    qp, qdp, _ = path.evaluate(t + h)
    qm, qdm, _ = path.evaluate(t - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-4)
    _, qd_ends, _ = path.evaluate(np.array([0.0, 0.8]))
    np.testing.assert_allclose(qd_ends, 0.0, atol=1e-12)  # at rest at both ends


def test_path_leaving_the_workspace_is_refused(puma: Arm) -> None:
    with pytest.raises(ConfigError, match="leaves the workspace at s = "):
        CartesianLine(puma, _goal(puma, [1.5, 0.0, 0.0], 0.0), 1.0, q_start=Q0)


def test_path_through_a_wrist_singularity_is_refused(puma: Arm) -> None:
    # Same tool position, wrist at theta5 = -0.7 instead of +0.7: the slerp between
    # the two orientations passes theta5 = 0.
    T1 = puma.fkine(np.array([0.2, -0.6, 0.3, 0.4, -0.7, -0.3]))
    T1[:3, 3] = puma.fkine(Q0)[:3, 3]
    with pytest.raises(ConfigError, match=r"singularity|branch switch"):
        CartesianLine(puma, T1, 1.0, q_start=Q0)


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan")])
def test_bad_duration(puma: Arm, duration: float) -> None:
    with pytest.raises(ConfigError, match="duration"):
        CartesianLine(puma, puma.fkine(Q0), duration, q_start=Q0)


def test_one_source_for_the_gateway_and_the_controller_fmu() -> None:
    """CartesianLine calls models/csrc/cartesian.c in the arm library; the controller
    FMU compiles the same file (and ik.c) in, and its glue calls it."""
    from pathlib import Path

    from armcosim.models import codegen

    repo = Path(__file__).resolve().parents[2]
    assert codegen.CSRC_DIR / "cartesian.c" in codegen.csrc_files()
    unit = (repo / "fmu_src" / "controller" / "cartesian_unit.c").read_text()
    assert '#include "ik.inc"' in unit and '#include "cartesian.inc"' in unit
    build = (repo / "gateway" / "fmu_loop" / "controller.py").read_text()
    assert 'copyfile(codegen.CSRC_DIR / "cartesian.c", inputs / "cartesian.inc")' in build
    model = (repo / "fmu_src" / "controller" / "model.c").read_text()
    assert "acs_cart_plan(" in model and "acs_cart_eval(" in model
    assert "acs_ikine" not in model  # the IK is called by cartesian.c, not re-done
    py = (repo / "gateway" / "trajectory" / "cartesian.py").read_text()
    for formula in ("np.linalg.solve", "np.linalg.svd", "np.angle", "ikine", "jacob0(",
                    "acos", "searchsorted"):
        assert formula not in py, formula


def test_matrix_to_rpy_inverts_rpy_to_matrix(puma: Arm) -> None:
    from armcosim.gateway.fmu_loop.controller import matrix_to_rpy
    from armcosim.models.robot import rpy_to_matrix

    rng = np.random.default_rng(5)
    for rpy in [*rng.uniform(-3.0, 3.0, (50, 3)), [0.3, np.pi / 2, 0.2], [0.3, -np.pi / 2, 0]]:
        R = rpy_to_matrix(rpy)
        np.testing.assert_allclose(rpy_to_matrix(matrix_to_rpy(R)), R, rtol=0, atol=1e-15)
