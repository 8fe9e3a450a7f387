"""Closed-form inverse kinematics of all 8 arm types, against an independent NumPy FK.

For every arm type: 100 random generic robots, random special-geometry robots
(a_i = 0, α_i ∈ {0, ±π/2, π}, d_i = 0, θ_i ∈ {0, π/2}, zero offsets, d4 = 0),
robots *near* special geometry, and the classic Puma 560 / Stanford arm; 1000
poses ``T = fkine(q)`` each (revolute q with 0, ±π/2, π mixed in). Every returned
solution must reproduce the pose (≤ 1e-9 m, ≤ 1e-9 rad); the original q must be
among the solutions within 1e-8 (revolute modulo 2π; up to θ4 ± θ6 when the wrist
is singular). Poses where the arm Jacobian J11 is singular are counted apart: there
the pose fixes q only to O(√eps) (it changes by O(δ²) along the null direction), so
their q is compared to ARM_SINGULAR_Q_TOL. Recovery must reach 99.99 % of all poses;
every miss is listed with its σ_min(J11) in the output.
"""

from __future__ import annotations

import ctypes
import sys
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from armcosim.models.clib import Library
from armcosim.models.codegen import ensure_library
from armcosim.models.errors import InputError
from armcosim.models.ik import IKBatchResult, IKResult, ikine, ikine_batch
from armcosim.models.robot import RobotSpec, load_robot_spec, resolve_robot_path
from tests.concurrency import run_together
from tests.models.ik_reference import (
    FloatArray,
    _joint,
    fkine,
    kernel_constants,
    pose_error,
    random_q,
    random_robot,
    random_transform,
    wrap,
    wrist_centre_jacobian,
)

ARM_TYPES = ("RRR", "PRR", "RPR", "PPR", "RRP", "PRP", "RPP", "PPP")
# arm solutions (degree of the stage-1 equation and its back-substitution) x 2 wrist branches
MAX_SOLUTIONS = {"RRR": 8, "PRR": 8, "RPR": 8, "RRP": 8, "PPR": 4, "PRP": 4, "RPP": 4, "PPP": 2}
N_GENERIC = 100
N_SPECIAL = 40
N_POSES = 1000  # per generic robot (and Puma / Stanford)
N_POSES_EXTRA = 300  # per special or near-special robot
POSE_TOL = 1e-9  # m and rad
Q_TOL = 1e-8
ARM_SINGULAR = 1e-6  # σ_min(J11) / L below this: arm-singular pose
ARM_SINGULAR_Q_TOL = 1e-5
NEAR_DEGENERATE = 1e-5  # median σ_min(J11) / L below this: robot (nearly) degenerate
WRIST_NEAR_SINGULAR = 1e-6  # |sin θ5| below this: compare θ4 ± θ6 only
DUPLICATE_TOL = 1e-9
MIN_RECOVERY = 0.9999
ANGLES = (0.0, np.pi / 2, -np.pi / 2, np.pi)


@pytest.fixture(scope="session")
def libs() -> dict[str, Library]:
    """The shipped libraries (generated C with models/csrc/ik.c), built if needed."""
    return {t: Library(ensure_library(t).library) for t in ARM_TYPES}


# -- robots ---------------------------------------------------------------------------
def puma560() -> RobotSpec:
    """Corke's classic Puma 560 DH table (standard DH), built in code."""
    a = (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0)
    d = (0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0)
    alpha = (np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0)
    return RobotSpec(name="puma560-code", source="Corke, Robotics Toolbox mdl_puma560",
                     joints=tuple(_joint("R", a=a[i], alpha=alpha[i], d=d[i]) for i in range(6)))


def stanford() -> RobotSpec:
    """Corke's Stanford arm (RRP), built in code."""
    d = (0.412, 0.154, 0.0, 0.0, 0.0, 0.263)
    alpha = (-np.pi / 2, np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, 0.0)
    joints = []
    for i in range(6):
        if i == 2:
            joints.append(_joint("P", a=0.0, alpha=0.0, theta=0.0, qlim=(0.3048, 1.2192)))
        else:
            joints.append(_joint("R", a=0.0, alpha=alpha[i], d=d[i]))
    return RobotSpec(name="stanford-code", source="Corke, Robotics Toolbox mdl_stanford",
                     joints=tuple(joints))


def shipped(name: str) -> RobotSpec | None:
    """A robot file from models/robots/, when it exists."""
    if not resolve_robot_path(name).exists():
        return None
    return load_robot_spec(name)


def special_choices(arm_type: str) -> list[tuple[str, tuple[float, ...]]]:
    choices: list[tuple[str, tuple[float, ...]]] = []
    for j in (1, 2, 3):
        choices += [(f"a{j}", (0.0,)), (f"alpha{j}", ANGLES), (f"offset{j}", (0.0,))]
        if arm_type[j - 1] == "R":
            choices.append((f"d{j}", (0.0,)))
        else:
            choices.append((f"theta{j}", (0.0, np.pi / 2)))
    choices.append(("d4", (0.0,)))
    return choices


def near_special(arm_type: str) -> list[dict[str, float]]:
    """Geometries just off a special case (relative size 1e-9 … 1e-4)."""
    eps = (1e-9, 1e-7, 1e-6, 3e-6, 1e-5, 1e-4)
    out = [{"alpha1": e} for e in eps] + [{"alpha1": np.pi / 2 + e} for e in eps]
    out += [{"alpha2": e} for e in eps]
    if arm_type[0] == "R":
        out += [{"a1": e} for e in eps]
    return out


def length_scale(spec: RobotSpec) -> float:
    total = abs(spec.joints[3].d)
    for j in spec.joints[:3]:
        total += abs(j.a) + (abs(j.d) if j.type == "R" else abs(j.offset) + max(map(abs, j.qlim)))
    return max(total, 1e-6)


def robots_of(arm_type: str, rng: np.random.Generator) -> list[tuple[str, RobotSpec]]:
    robots = [(f"generic#{i}", random_robot(rng, arm_type)) for i in range(N_GENERIC)]
    choices = special_choices(arm_type)
    n_special = 0
    while n_special < N_SPECIAL:
        picks = rng.choice(len(choices), int(rng.integers(1, 6)), replace=False)
        special = {choices[i][0]: float(rng.choice(choices[i][1])) for i in picks}
        robots.append((f"special{special}", random_robot(rng, arm_type, special)))
        n_special += 1
    robots += [(f"near{sp}", random_robot(rng, arm_type, sp)) for sp in near_special(arm_type)]
    if arm_type == "RRR":
        robots.append(("puma560 (code)", puma560()))
    if arm_type == "RRP":
        robots.append(("stanford (code)", stanford()))
    for name in ("puma560", "stanford", f"example_{arm_type.lower()}"):
        spec = shipped(name)
        if spec is not None and spec.arm_type == arm_type:
            robots.append((f"{name} (file)", spec))
    return robots


# -- checks -----------------------------------------------------------------------------
def joint_distance(spec: RobotSpec, q1: FloatArray, q2: FloatArray) -> FloatArray:
    """Per-joint distance, revolute modulo 2π, broadcasting over leading axes."""
    revolute = np.array([j.type == "R" for j in spec.joints])
    diff = q1 - q2
    # NaN marks unused solution rows (masked by the callers); np.mod is slow on NaN
    diff = np.where(np.isnan(diff), np.inf, diff)
    wrapped = np.abs(diff - 2 * np.pi * np.round(np.where(np.isinf(diff), 0, diff) / (2 * np.pi)))
    return np.where(revolute, wrapped, np.abs(diff))


def recovery_distance(spec: RobotSpec, q: FloatArray, res: IKBatchResult) -> FloatArray:
    """Distance from each original q (n, 6) to its nearest solution, (n,); inf if none.

    Where |sin θ5| is tiny only θ4 + θ6 (θ5 ≈ 0) or θ4 − θ6 (θ5 ≈ π) is determined,
    so joints 4 and 6 are compared through that combination.
    """
    sols = res.q
    valid = np.arange(sols.shape[1])[None, :] < res.n_solutions[:, None]
    d = joint_distance(spec, sols, q[:, None, :])
    theta5 = q[:, 4] + spec.joints[4].offset
    near = np.abs(np.sin(theta5)) < WRIST_NEAR_SINGULAR
    sign = np.where(np.cos(theta5) > 0, 1.0, -1.0)[:, None]
    sols = np.where(valid[:, :, None], sols, 0.0)
    combo = np.abs(wrap((sols[:, :, 3] + sign * sols[:, :, 5])
                        - (q[:, None, 3] + sign * q[:, None, 5])))
    theta5_sol = sols[:, :, 4] + spec.joints[4].offset
    d5 = np.abs(np.abs(wrap(theta5_sol)) - np.abs(wrap(theta5)[:, None]))
    d_sing = np.maximum(np.max(d[:, :, :3], axis=2), np.maximum(combo, d5))
    dist = np.where(near[:, None], d_sing, np.max(d, axis=2))
    dist = np.where(valid, dist, np.inf)
    return np.asarray(np.min(dist, axis=1))


@dataclass
class Sweep:
    arm_type: str
    poses: int = 0
    recovered: int = 0
    arm_singular: int = 0
    arm_singular_worst: float = 0.0
    degenerate_robots: int = 0
    worst_pose: float = 0.0
    worst_q: float = 0.0
    counts: dict[int, int] = field(default_factory=dict)
    failures: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def report(self) -> str:
        rate = self.recovered / max(self.poses, 1)
        lines = [f"{self.arm_type}: recovered {self.recovered} of {self.poses} poses "
                 f"({100 * rate:.4f} %), of which {self.arm_singular} arm-singular (worst "
                 f"recovered q distance {self.arm_singular_worst:.2g}); "
                 f"{self.degenerate_robots} (nearly) degenerate robots skipped; "
                 f"worst pose error {self.worst_pose:.2g}, worst recovered q distance "
                 f"{self.worst_q:.2g}; solution counts {dict(sorted(self.counts.items()))}"]
        lines += [f"  failure: {f}" for f in self.failures[:20]]
        lines += [f"  problem: {p}" for p in self.problems[:20]]
        return "\n".join(lines)


def check_robot(sweep: Sweep, name: str, spec: RobotSpec, lib: Library,
                rng: np.random.Generator, n_poses: int) -> None:
    k = kernel_constants(spec)
    q = random_q(rng, spec, n_poses)
    T = fkine(spec, q)
    res = ikine_batch(lib, k, T)
    L = length_scale(spec)
    smin = np.linalg.svd(wrist_centre_jacobian(spec, q), compute_uv=False)[:, 2] / L
    n = res.n_solutions
    reasons = {res.reason_names[c] for c in res.reasons}
    # J11 (nearly) singular everywhere: the arm cannot position the wrist centre in
    # 3-D, or only with joint values growing like 1 / σ_min
    near_degenerate = np.median(smin) < NEAR_DEGENERATE
    for c, m in zip(*np.unique(n, return_counts=True), strict=True):
        sweep.counts[int(c)] = sweep.counts.get(int(c), 0) + int(m)
    if n.max() > MAX_SOLUTIONS[sweep.arm_type]:
        sweep.problems.append(f"{name}: {n.max()} solutions > {MAX_SOLUTIONS[sweep.arm_type]}")

    valid = np.arange(res.q.shape[1])[None, :] < n[:, None]
    idx_pose, idx_sol = np.nonzero(valid)
    sols = res.q[idx_pose, idx_sol]
    dp, da = pose_error(fkine(spec, sols), T[idx_pose])
    err = np.maximum(dp, da)
    sweep.worst_pose = max(sweep.worst_pose, float(err.max(initial=0.0)))
    for i in np.flatnonzero(err > POSE_TOL)[:5]:
        sweep.problems.append(f"{name}: q={q[idx_pose[i]].round(6).tolist()} solution "
                              f"{sols[i].round(6).tolist()} pose error {dp[i]:.3g} m "
                              f"{da[i]:.3g} rad")
    lo, hi = spec.qlim[:, 0] - 1e-10, spec.qlim[:, 1] + 1e-10
    within = np.all((sols >= lo) & (sols <= hi), axis=1)
    if np.any(within != res.within_limits[idx_pose, idx_sol]):
        sweep.problems.append(f"{name}: within_limits flag disagrees with qlim")

    # pairwise distances of the solutions of each pose (n, 8, 8) and their order
    first_sol, second_sol = np.triu_indices(valid.shape[1], 1)
    d = np.max(joint_distance(spec, res.q[:, first_sol], res.q[:, second_sol]), axis=2)
    pair_valid = valid[:, first_sol] & valid[:, second_sol]
    for i in np.flatnonzero(np.any(pair_valid & (d <= DUPLICATE_TOL), axis=1))[:5]:
        sweep.problems.append(f"{name}: duplicate solutions for q={q[i].round(6).tolist()}")
    step = res.q[:, 1:] - res.q[:, :-1]
    first = np.argmax(step != 0, axis=2)
    ascending = np.take_along_axis(step, first[:, :, None], axis=2)[:, :, 0] > 0
    if np.any(valid[:, 1:] & ~ascending):
        sweep.problems.append(f"{name}: solutions not in lexicographic order")

    if near_degenerate:
        # solutions (if any) must be right (checked above), recovery is not required:
        # a degenerate arm has a continuum of solutions, a nearly degenerate one needs
        # joint values beyond the solver's far limit
        sweep.degenerate_robots += 1
        if not reasons <= {"degenerate", "unreachable", "ok"}:
            sweep.problems.append(f"{name}: nearly degenerate robot reported {reasons}")
        return
    dist = recovery_distance(spec, q, res)
    singular = smin < ARM_SINGULAR
    tol = np.where(singular, ARM_SINGULAR_Q_TOL, Q_TOL)
    ok = dist <= tol
    sweep.poses += len(q)
    sweep.arm_singular += int(singular.sum())
    sweep.recovered += int(ok.sum())
    sweep.worst_q = max(sweep.worst_q, float(dist[ok & ~singular].max(initial=0.0)))
    sweep.arm_singular_worst = max(sweep.arm_singular_worst,
                                   float(dist[ok & singular].max(initial=0.0)))
    for i in np.flatnonzero(~ok):
        kind = "arm-singular pose" if singular[i] else "regular pose"
        sweep.failures.append(f"{name}: {kind} q={q[i].round(6).tolist()} {n[i]} solutions "
                              f"({res.reason_names[res.reasons[i]]}), nearest {dist[i]:.3g}, "
                              f"σ_min(J11)/L {smin[i]:.3g}")


@pytest.mark.parametrize("arm_type", ARM_TYPES)
def test_sweep(arm_type: str, libs: dict[str, Library]) -> None:
    """Every pose of every robot: solutions reproduce it, the original q is recovered."""
    rng = np.random.default_rng(ARM_TYPES.index(arm_type) + 2026)
    sweep = Sweep(arm_type)
    for name, spec in robots_of(arm_type, rng):
        assert spec.arm_type == arm_type
        extra = name.startswith(("special", "near"))
        check_robot(sweep, name, spec, libs[arm_type], rng,
                    N_POSES_EXTRA if extra else N_POSES)
    sys.stdout.write(sweep.report() + "\n")
    assert not sweep.problems, sweep.report()
    assert sweep.arm_singular < 0.01 * sweep.poses
    assert sweep.recovered >= MIN_RECOVERY * sweep.poses, sweep.report()
    # the quartic types really reach their maximum
    assert max(sweep.counts) == MAX_SOLUTIONS[arm_type], sweep.report()


@pytest.mark.parametrize("pattern", [1.0, -1.0])
def test_wrist_singular(pattern: float, libs: dict[str, Library]) -> None:
    """θ5 = 0 and θ5 = π: one flagged solution per arm solution, q up to θ4 ± θ6."""
    rng = np.random.default_rng(7)
    for arm_type in ARM_TYPES:
        spec = random_robot(rng, arm_type, {"alpha4": pattern * np.pi / 2})
        assert spec.joints[4].alpha == -pattern * np.pi / 2
        k = kernel_constants(spec)
        for theta5 in (0.0, np.pi):
            q = random_q(rng, spec, 200, p_special=0.0)
            q[:, 4] = wrap(np.full(200, theta5 - spec.joints[4].offset))
            res = ikine_batch(libs[arm_type], k, fkine(spec, q))
            assert np.all(res.n_solutions >= 1)
            dist = recovery_distance(spec, q, res)
            assert np.max(dist) <= Q_TOL, (arm_type, theta5, np.max(dist))
            for i in range(len(q)):
                sols = res[i]
                dp, da = pose_error(fkine(spec, sols.q), fkine(spec, q[i : i + 1]))
                assert np.all(dp <= POSE_TOL) and np.all(da <= POSE_TOL)
                # the original arm configuration has one wrist solution, flagged, with
                # the representative split q4 = 0 (0 is within the default limits)
                same_arm = np.max(joint_distance(spec, sols.q, q[i])[:, :3], axis=1) <= Q_TOL
                assert np.sum(same_arm) == 1, (arm_type, theta5, sols.q, q[i])
                assert sols.wrist_singular[same_arm].all()
                assert sols.q[same_arm, 3] == 0.0
                # the other arm configurations have a regular wrist: two branches
                assert not sols.wrist_singular[~same_arm].any()
                assert np.sum(~same_arm) % 2 == 0


@pytest.mark.parametrize("pattern", [1.0, -1.0])
def test_both_wrist_patterns_generic(pattern: float, libs: dict[str, Library]) -> None:
    """(α4, α5) = (+90°, −90°) and (−90°, +90°): two wrist branches, exact q."""
    rng = np.random.default_rng(11)
    spec = random_robot(rng, "RRR", {"alpha4": pattern * np.pi / 2})
    q = random_q(rng, spec, 500, p_special=0.0)
    res = ikine_batch(libs["RRR"], kernel_constants(spec), fkine(spec, q))
    assert np.max(recovery_distance(spec, q, res)) <= Q_TOL
    assert not np.any(res.wrist_singular)
    assert np.all(res.n_solutions % 2 == 0)


def test_puma560_solutions(libs: dict[str, Library]) -> None:
    """The classic Puma: 8 solutions for a generic pose, 4 of each wrist branch."""
    spec = shipped("puma560") or puma560()
    k = kernel_constants(spec)
    q = np.array([0.3, -0.7, 0.4, 0.5, 0.9, -1.1])
    result = ikine(libs["RRR"], k, fkine(spec, q)[0])
    assert len(result) == 8 and result.reason == "ok"
    assert np.min(np.max(joint_distance(spec, result.q, q), axis=1)) <= Q_TOL
    # arm solutions come in pairs sharing q1..q3 (the two wrist branches)
    assert len(np.unique(result.q[:, :3].round(9), axis=0)) == 4
    dp, da = pose_error(fkine(spec, result.q), fkine(spec, q))
    assert np.all(dp <= POSE_TOL) and np.all(da <= POSE_TOL)


def test_unreachable(libs: dict[str, Library]) -> None:
    """Far poses: no solution, reason 'unreachable' (RRR everywhere; PRR off its z0 line)."""
    rng = np.random.default_rng(3)
    for arm_type in ("RRR", "PRR"):
        spec = random_robot(rng, arm_type)
        T = np.repeat(fkine(spec, random_q(rng, spec, 1)), 50, axis=0)
        z0 = spec.base_matrix[:3, 2]
        for i in range(50):
            direction = rng.normal(size=3)
            direction -= (direction @ z0) * z0  # away from the z0 axis
            T[i, :3, 3] = 50 * length_scale(spec) * direction / np.linalg.norm(direction)
        res = ikine_batch(libs[arm_type], kernel_constants(spec), T)
        assert np.all(res.n_solutions == 0)
        assert {res.reason_names[c] for c in res.reasons} == {"unreachable"}
        assert ikine(libs[arm_type], kernel_constants(spec), T[0]).reason == "unreachable"


def test_degenerate_geometry(libs: dict[str, Library]) -> None:
    """Coincident axes 1 and 2 (a1 = 0, α1 = 0) and parallel prismatic joints."""
    rng = np.random.default_rng(5)
    cases = [("RRR", {"a1": 0.0, "alpha1": 0.0}), ("RRP", {"a1": 0.0, "alpha1": 0.0}),
             ("PPP", {"alpha1": 0.0, "alpha2": 0.0, "theta2": 0.0}),
             ("PPR", {"alpha1": 0.0})]
    for arm_type, special in cases:
        spec = random_robot(rng, arm_type, special)
        q = random_q(rng, spec, 20)
        res = ikine_batch(libs[arm_type], kernel_constants(spec), fkine(spec, q))
        assert np.all(res.n_solutions == 0), arm_type
        assert {res.reason_names[c] for c in res.reasons} == {"degenerate"}, arm_type


def test_deterministic_order(libs: dict[str, Library]) -> None:
    rng = np.random.default_rng(9)
    spec = random_robot(rng, "RRR")
    k = kernel_constants(spec)
    T = fkine(spec, random_q(rng, spec, 100))
    a, b = ikine_batch(libs["RRR"], k, T), ikine_batch(libs["RRR"], k, T)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.n_solutions, b.n_solutions)
    one = ikine(libs["RRR"], k, T[17])
    np.testing.assert_array_equal(one.q, a.q[17, : a.n_solutions[17]])
    assert np.all(np.isnan(a.q[17, a.n_solutions[17]:]))


@pytest.mark.parametrize("arm_type", ARM_TYPES)
def test_single_pose_path_matches_batch(arm_type: str, libs: dict[str, Library]) -> None:
    """ikine (one pose, its own C entry point and buffers) returns what ikine_batch does:
    q, both flags and the reason, also for wrist-singular and unreachable poses, as
    fresh arrays that the next call does not overwrite."""
    rng = np.random.default_rng(31 + ARM_TYPES.index(arm_type))
    spec = random_robot(rng, arm_type)
    lo, hi = spec.joints[0].qlim  # narrowed, so that some solutions are outside it
    narrow = replace(spec.joints[0], qlim=(lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)))
    spec = replace(spec, joints=(narrow, *spec.joints[1:]))
    k = kernel_constants(spec)
    q = random_q(rng, spec, 150)
    q[:20, 4] = wrap(-np.full(20, spec.joints[4].offset))  # θ5 = 0: wrist singular
    T = fkine(spec, q)
    T[-10:, :3, 3] += 1e3 * length_scale(spec)  # far: outside the workspace of an RRR arm
    batch = ikine_batch(libs[arm_type], k, T)
    assert np.any(batch.wrist_singular)
    assert arm_type != "RRR" or np.all(batch.n_solutions[-10:] == 0)
    assert np.any(batch.within_limits) and np.any(~batch.within_limits[batch.n_solutions > 0])
    kept = []
    for i in range(len(T)):
        one = ikine(libs[arm_type], k, T[i])
        ref = batch[i]
        np.testing.assert_array_equal(one.q, ref.q)
        np.testing.assert_array_equal(one.within_limits, ref.within_limits)
        np.testing.assert_array_equal(one.wrist_singular, ref.wrist_singular)
        assert one.reason == ref.reason
        assert one.within_limits.dtype == np.bool_ and one.wrist_singular.dtype == np.bool_
        # the fast constructor gives what the dataclass's own __init__ gives
        assert vars(one).keys() == vars(IKResult(one.q, one.within_limits, one.wrist_singular,
                                                 one.reason)).keys()
        kept.append(one)
    with pytest.raises(AttributeError):  # still a frozen dataclass
        kept[0].reason = "changed"  # type: ignore[misc]
    for i, one in enumerate(kept):  # not views of a buffer that later calls reuse
        np.testing.assert_array_equal(one.q, batch[i].q)
        np.testing.assert_array_equal(one.within_limits, batch[i].within_limits)


def test_bad_input(libs: dict[str, Library]) -> None:
    spec = puma560()
    k = kernel_constants(spec)
    lib = libs["RRR"]
    T = fkine(spec, np.zeros((1, 6)))[0]
    bad_nan = T.copy()
    bad_nan[0, 3] = np.nan
    scaled = T.copy()
    scaled[:3, :3] *= 1.01
    reflected = T.copy()
    reflected[:3, 0] *= -1
    last_row = T.copy()
    last_row[3, 0] = 0.5
    for bad in (bad_nan, scaled, reflected, last_row, T[:3], np.zeros((4, 4, 1))):
        with pytest.raises(InputError, match=r"^T:"):
            ikine(lib, k, bad)
    with pytest.raises(InputError, match=r"^T:"):
        ikine_batch(lib, k, T)  # (4, 4) is not a batch
    with pytest.raises(InputError, match=r"^k:"):
        ikine(lib, k[:-1], T)
    k_nan = k.copy()
    k_nan[0] = np.inf
    with pytest.raises(InputError, match=r"^k:"):
        ikine(lib, k_nan, T)
    # the C kernel refuses them on its own too
    fn = lib.function("acs_ikine")
    dp = ctypes.POINTER(ctypes.c_double)
    ip = ctypes.POINTER(ctypes.c_int)
    q_out = np.zeros(48)
    flags = np.zeros(8, dtype=np.int32)
    reason = ctypes.c_int(-1)
    good = np.ascontiguousarray(T.T)
    for bad_T, bad_k in ((bad_nan, k), (scaled, k), (reflected, k), (T, k_nan)):
        cols = np.ascontiguousarray(bad_T.T)
        n = fn(cols.ctypes.data_as(dp), bad_k.ctypes.data_as(dp), q_out.ctypes.data_as(dp),
               flags.ctypes.data_as(ip), ctypes.byref(reason))
        assert n == 0 and reason.value == 2  # ACS_IK_BAD_INPUT
    n = fn(good.ctypes.data_as(dp), k.ctypes.data_as(dp), q_out.ctypes.data_as(dp),
           flags.ctypes.data_as(ip), ctypes.byref(reason))
    assert n > 0 and reason.value == 0


def test_base_and_tool(libs: dict[str, Library]) -> None:
    """Base and tool transforms are removed before decoupling (Puma with both)."""
    rng = np.random.default_rng(13)
    spec = replace(puma560(), base=tuple(map(tuple, random_transform(rng))),
                   tool=tuple(map(tuple, random_transform(rng, 0.1))))
    q = random_q(rng, spec, 300, p_special=0.0)
    res = ikine_batch(libs["RRR"], kernel_constants(spec), fkine(spec, q))
    assert np.max(recovery_distance(spec, q, res)) <= Q_TOL
    assert np.all(res.n_solutions == 8)


def test_one_pose_calls_from_threads_do_not_mix(libs: dict[str, Library]) -> None:
    """ctypes releases the GIL during the C call: threads solving at the same time (a
    monitor thread beside a controller, say) each get their own pose's solutions."""
    rng = np.random.default_rng(77)
    spec = load_robot_spec("puma560")
    k = kernel_constants(spec)
    T = fkine(spec, random_q(rng, spec, 64))
    lib = libs["RRR"]
    want = [ikine_batch(lib, k, T)[i].q for i in range(len(T))]

    def solve(offset: int) -> str | None:
        for r in range(300):
            i = (offset + 7 * r) % len(T)
            got = ikine(lib, k, T[i]).q
            if got.shape != want[i].shape or not np.array_equal(got, want[i]):
                return f"thread {offset}: pose {i} got another pose's solutions"
        return None

    run_together(solve, (0, 21, 42))
