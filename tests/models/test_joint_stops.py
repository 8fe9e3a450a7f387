"""Joint stops: a Hunt–Crossley contact, continuous through impact.

The stop torque of the generated simulation law is recovered as
``tau_stop = rne(q, qd, accel_sim(q, qd, 0))`` on a friction-free arm (the law is
``M_total·qdd + c + g = tau + tau_stop``, and ``rne`` is its left side) and compared
with the contact law written out here in NumPy, independent of the CasADi code.
"""

from __future__ import annotations

import numpy as np
import pytest

from armcosim.models.arm import Arm, arm_from_spec, without_friction
from armcosim.models.params import global_index
from armcosim.models.robot import load_robot_spec

K, D = 1e5, 3e5  # the defaults: N·m/rad and N·m·s/rad² (N/m, N·s/m² prismatic)


@pytest.fixture(scope="module", params=["puma560", "stanford"])
def arm(request: pytest.FixtureRequest) -> Arm:
    a = arm_from_spec(without_friction(load_robot_spec(request.param)))
    p = a.p.copy()
    assert p[global_index("k_stop")] == K and p[global_index("d_stop")] == D
    return a


def tau_stop(arm: Arm, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    return arm.rne(q, qd, arm.accel_sim(q, qd, np.zeros_like(q)))


def hunt_crossley(q: np.ndarray, qd: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """δ·(k + d·δ'), pushing only; δ the penetration, δ' its rate."""
    up, down = np.clip(q - hi, 0, None), np.clip(lo - q, 0, None)
    out: np.ndarray = np.minimum(0.0, -up * (K + D * qd)) + np.maximum(0.0, down * (K - D * qd))
    return out


def test_the_stop_torque_is_the_hunt_crossley_law(arm: Arm) -> None:
    rng = np.random.default_rng(7)
    lo, hi = arm.spec.qlim[:, 0], arm.spec.qlim[:, 1]
    largest = 0.0
    for _ in range(20):
        q = np.where(rng.random(6) < 0.5, hi + rng.uniform(-2e-3, 5e-3, 6),
                     lo - rng.uniform(-2e-3, 5e-3, 6))
        qd = rng.uniform(-3.0, 3.0, 6)
        ref = hunt_crossley(q, qd, lo, hi)
        largest = max(largest, float(np.abs(ref).max()))
        np.testing.assert_allclose(tau_stop(arm, q, qd), ref, rtol=1e-8, atol=1e-9)
    assert largest > 100.0  # the samples were in contact, deep enough to matter


@pytest.mark.parametrize("speed", [0.1, 1.0, 5.0])
def test_the_contact_torque_is_continuous_through_impact(arm: Arm, speed: float) -> None:
    """On entering a stop at any speed, the torque starts at 0 and grows with depth."""
    lo, hi = arm.spec.qlim[:, 0], arm.spec.qlim[:, 1]
    mid = (lo + hi) / 2
    for j in range(6):
        for side, limit, v in ((+1, hi[j], speed), (-1, lo[j], -speed)):
            depths = np.array([-1e-6, -1e-9, 0.0, 1e-9, 1e-6, 1e-4])
            torques = []
            for dep in depths:
                q = mid.copy()
                q[j] = limit + side * dep
                qd = np.zeros(6)
                qd[j] = v
                torques.append(tau_stop(arm, q, qd)[j])
            t = np.array(torques)
            assert np.all(np.abs(t[depths <= 0]) < 1e-12)  # rounding of rne(accel_sim)
            # |tau| = δ·(k + d·|v|): no jump, linear in δ at contact (a linear
            # spring-damper would start at d·|v| = 1e5·speed, however small δ)
            grow = K + D * speed
            np.testing.assert_allclose(np.abs(t[depths > 0]), depths[depths > 0] * grow,
                                       rtol=1e-6)
            assert np.all(-side * t[depths > 0] > 0)  # it pushes out of the stop


def test_a_stop_only_pushes_when_the_joint_leaves_fast(arm: Arm) -> None:
    hi = arm.spec.qlim[:, 1]
    q = (arm.spec.qlim[:, 0] + hi) / 2
    q[1] = hi[1] + 1e-3
    qd = np.zeros(6)
    qd[1] = -(K / D) * 2  # leaving faster than k/d: k + d·qd < 0
    assert abs(tau_stop(arm, q, qd)[1]) < 1e-12


def test_an_impact_resolved_in_time_has_no_force_jump(arm: Arm) -> None:
    """RK4 through an impact at 10 µs: the contact torque rises from 0 without a step."""
    spec = arm.spec
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    j = 2
    q = (lo + hi) / 2
    q[j] = hi[j] - 2e-4
    qd = np.zeros(6)
    qd[j] = 1.0
    h = 1e-5
    g = arm.gravload(q)
    forces, depth = [], []
    for _ in range(3000):
        forces.append(tau_stop(arm, q, qd)[j])
        depth.append(q[j] - hi[j])
        q, qd = arm.rk4(q, qd, g, h)  # gravity held, so the joint coasts into its stop
    f, d = np.array(forces), np.array(depth)
    first = int(np.argmax(d > 0))
    assert first > 0 and abs(f[first - 1]) < 1e-12
    assert qd[j] < 0  # it came back out: the whole impact is in the record
    # the first step inside: penetration < |qd|·h, so |tau| <= |qd|·h·(k + d·|qd|) ≈ 4 N·m,
    # where a linear spring-damper (the law before, d = 1e3 N·m·s/rad) starts at 1e3 N·m
    assert abs(f[first]) <= 1.0 * h * (K + D * 1.0) * 1.01
    # and no step of the force is more than 2 % of its peak: a continuous rise and fall
    assert np.abs(np.diff(f)).max() < 0.02 * np.abs(f).max()
