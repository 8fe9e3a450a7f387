"""``armcosim acceleration ROBOT --q --qd --qdd``: ẍ = J q̈ + J̇ q̇ (eq. 17)."""

from __future__ import annotations

import argparse

from armcosim.gateway.commands import _task
from armcosim.models import differential as dk

HELP = "acceleration kinematics: tool (a, ω̇) from q, qd, qdd (eq. 17)"
EPILOG = _task.epilog("armcosim acceleration puma560 --q 0.3,-0.5,0.2,0,0.4,0 "
                      "--qd 0.1,0,0,0,0,0 --qdd -1,0,0,0,0,0")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values (rad or m)", "--q", "0.3,-0.5,0.2,0,0.4,0"))
    p.add_argument("--qd", required=True, metavar="QD1,...,QD6",
                   help=_task.vector_help("joint velocities", "--qd", "0.1,0,0,0,0,0"))
    p.add_argument("--qdd", required=True, metavar="QDD1,...,QDD6",
                   help=_task.vector_help("joint accelerations", "--qdd", "-1,0,0,0,0,0"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    s = _task.joint_scale(arm, args.deg)
    q, qd = _task.vector(args.q, "--q") * s, _task.vector(args.qd, "--qd") * s
    xdd = dk.acceleration(arm, q, qd, _task.vector(args.qdd, "--qdd") * s)
    return _task.emit(args, {"a": xdd[:3], "omega_dot": xdd[3:]},
                      [f"a (m/s²)     {_task.fmt(xdd[:3])}",
                       f"ω̇ (rad/s²)   {_task.fmt(xdd[3:])}"])
