"""``armcosim verify``: build every arm type and print a verification table for a robot."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

HELP = "build the C models of all 8 arm types and print a verification table for a robot"


@dataclass(frozen=True)
class Check:
    """One row of the table: the worst value over the states must be ``<=`` or ``>`` bound."""

    name: str
    worst: float
    op: Literal["<=", ">"]  # "<=": an error that must stay small; ">": a value that must stay above
    bound: float

    @property
    def ok(self) -> bool:
        return bool(self.worst <= self.bound if self.op == "<=" else self.worst > self.bound)

    def row(self) -> str:
        required = f"{self.op} {self.bound:.1g}"
        return (f"{self.name:38s} {self.worst:10.3g} {required:>9s}  "
                f"{'yes' if self.ok else 'NO'}")


HEADER = f"{'check':38s} {'worst':>10s} {'required':>9s}  ok"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="puma560", help="robot name or .toml path (puma560)")
    p.add_argument("--samples", type=int, default=200, help="random states to check (200)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")


def run(args: argparse.Namespace) -> int:
    from armcosim.models.arm import arm_from_spec
    from armcosim.models.codegen import build_all
    from armcosim.models.errors import InputError
    from armcosim.models.robot import load_robot_spec

    if args.samples < 1:
        raise InputError(f"--samples = {args.samples}: expected an integer >= 1")
    spec = load_robot_spec(args.robot)  # a bad robot file fails now, not after the builds
    t0 = time.perf_counter()
    times = build_all()
    total = time.perf_counter() - t0
    print("arm type  build s")
    for arm_type, seconds in times.items():
        print(f"{arm_type:8s}  {seconds:7.2f}")
    print(f"all       {total:7.2f}\n")

    arm = arm_from_spec(spec)
    rng = np.random.default_rng(args.seed)
    lo, hi = arm.spec.qlim[:, 0], arm.spec.qlim[:, 1]
    n = args.samples
    q = rng.uniform(lo, hi, (n, 6))
    qd = rng.uniform(-1.0, 1.0, (n, 6))
    qdd = rng.uniform(-1.0, 1.0, (n, 6))
    M = arm.inertia(q)
    C = arm.coriolis(q, qd)
    g = arm.gravload(q)
    tau = arm.rne(q, qd, qdd)
    eps = 1e-6
    Mdot = (arm.inertia(q + eps * qd) - arm.inertia(q - eps * qd)) / (2 * eps)
    skew = Mdot - 2 * C
    checks = [
        Check("M symmetric", float(np.abs(M - M.transpose(0, 2, 1)).max()), "<=", 1e-12),
        # the smallest eigenvalue over all states: positive definite means > 0
        Check("M positive definite (min eig)", float(np.linalg.eigvalsh(M).min()), ">", 0.0),
        Check("rne = M qdd + C qd + g - friction",
              float(np.abs(np.einsum("nij,nj->ni", M, qdd) + np.einsum("nij,nj->ni", C, qd)
                           + g - arm.friction(qd) - tau).max()), "<=", 1e-9),
        Check("accel(rne(qdd)) = qdd", float(np.abs(arm.accel(q, qd, tau) - qdd).max()),
              "<=", 1e-9),
        Check("Mdot - 2C skew (finite diff.)",
              float(np.abs(skew + skew.transpose(0, 2, 1)).max()), "<=", 1e-6),
    ]
    print(f"{arm.spec.name} ({arm.arm_type}), {n} random states, seed {args.seed}")
    print(HEADER)
    for c in checks:
        print(c.row())
    return 0 if all(c.ok for c in checks) else 1
