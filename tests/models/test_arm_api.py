"""The Python API's contract: shapes, batches and clear errors for bad input."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from armcosim.models.arm import Arm, load_robot
from armcosim.models.errors import InputError, RobotFileError
from tests.concurrency import run_together


@pytest.fixture(scope="module")
def puma() -> Arm:
    return load_robot("puma560")


def test_shapes_single_and_batch(puma: Arm, rng: np.random.Generator) -> None:
    q = rng.uniform(-1, 1, (5, 6))
    assert puma.fkine(q[0]).shape == (4, 4)
    assert puma.fkine(q).shape == (5, 4, 4)
    assert puma.jacob0(q).shape == (5, 6, 6)
    assert puma.rne(q, q, q).shape == (5, 6)
    assert puma.inertia(q[0]).shape == (6, 6)
    assert puma.wrist_centre(q).shape == (5, 3)
    for i in range(5):
        np.testing.assert_array_equal(puma.fkine(q)[i], puma.fkine(q[i]))
        np.testing.assert_array_equal(puma.coriolis(q, q)[i], puma.coriolis(q[i], q[i]))


def test_batch_broadcasts_a_single_state(puma: Arm, rng: np.random.Generator) -> None:
    q = rng.uniform(-1, 1, (4, 6))
    qd = rng.uniform(-1, 1, 6)
    got = puma.rne(q, qd, np.zeros((4, 6)))
    for i in range(4):
        np.testing.assert_array_equal(got[i], puma.rne(q[i], qd, np.zeros(6)))


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        (np.zeros(5), "shape (6,) or (n, 6)"),
        (np.zeros((3, 7)), "shape (6,) or (n, 6)"),
        ([0, 0, float("nan"), 0, 0, 0], "q[2] = nan"),
        ([[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, float("inf"), 0]], "q[1, 4] = inf"),
        ("abc", "q: expected"),
    ],
)
def test_bad_joint_input_names_the_argument(puma: Arm, value: Any, fragment: str) -> None:
    with pytest.raises(InputError, match=fragment.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)")):
        puma.fkine(value)


def test_mismatched_batches(puma: Arm) -> None:
    with pytest.raises(InputError, match="disagree"):
        puma.rne(np.zeros((3, 6)), np.zeros((4, 6)), np.zeros(6))


@pytest.mark.parametrize("h", [0.0, -1e-3, float("nan"), True])
def test_bad_step(puma: Arm, h: float) -> None:
    with pytest.raises(InputError, match="h = "):
        puma.rk4(np.zeros(6), np.zeros(6), np.zeros(6), h)


def test_unknown_robot() -> None:
    with pytest.raises(RobotFileError, match="puma560"):
        load_robot("no_such_robot")


def test_set_params_updates_k_in_place(puma: Arm) -> None:
    from armcosim.models.params import joint_index

    k_buffer = puma.k
    q = np.zeros(6)
    g0 = puma.gravload(q).copy()
    p = puma.p.copy()
    p[joint_index(3, "m")] *= 2.0
    puma.set_params(p)
    try:
        assert puma.k is k_buffer  # pointers held elsewhere (the servo) stay valid
        assert not np.allclose(puma.gravload(q), g0)
    finally:
        p[joint_index(3, "m")] /= 2.0
        puma.set_params(p)
    np.testing.assert_allclose(puma.gravload(q), g0, rtol=1e-15)


def test_ikine_through_the_arm(puma: Arm) -> None:
    q = np.array([0.3, -0.5, 0.4, 0.7, 0.6, 0.2])
    sols = puma.ikine(puma.fkine(q))
    assert isinstance(sols, np.ndarray) and sols.shape[1] == 6 and 1 <= sols.shape[0] <= 8
    assert np.min(np.abs(np.angle(np.exp(1j * (sols - q)))).max(axis=1)) < 1e-8
    batch = puma.ikine(puma.fkine(np.stack([q, q])))
    assert isinstance(batch, list) and len(batch) == 2
    np.testing.assert_allclose(batch[0], sols)
    far = np.eye(4)
    far[:3, 3] = [10.0, 0.0, 0.0]
    res = puma.ikine_result(far)
    assert res.q.shape == (0, 6) and res.reason == "unreachable"


def test_calls_from_threads_do_not_mix() -> None:
    """ctypes releases the GIL during a call and the generated functions' buffers are
    shared: concurrent single and batch calls must still each get their own answer."""
    arm = load_robot("puma560")
    rng = np.random.default_rng(5)
    q, qd, qdd = (rng.uniform(-1.5, 1.5, (40, 6)) for _ in range(3))
    want_rne = arm.rne(q, qd, qdd)
    want_m = arm.inertia(q)

    def work(offset: int) -> str | None:
        for r in range(400):
            i = (offset + 3 * r) % len(q)
            if not np.array_equal(arm.rne(q[i], qd[i], qdd[i]), want_rne[i]):
                return f"thread {offset}: rne of sample {i} mixed up"
            if r % 50 == 0 and not np.array_equal(arm.inertia(q), want_m):
                return f"thread {offset}: batch inertia mixed up"
        return None

    run_together(work, (0, 13, 27))
