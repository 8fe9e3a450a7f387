"""``armcosim velocity ROBOT --q --qd``: tool velocity ẋ = J q̇ (eq. 15)."""

from __future__ import annotations

import argparse

from armcosim.gateway.commands import _task
from armcosim.models import differential as dk

HELP = "velocity kinematics: tool (v, ω) from q and qd (eq. 15)"
EPILOG = _task.epilog("armcosim velocity puma560 --q 0.3,-0.5,0.2,0,0.4,0 --qd -0.1,0,0,0,0,0.2")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values (rad or m)", "--q", "0.3,-0.5,0.2,0,0.4,0"))
    p.add_argument("--qd", required=True, metavar="QD1,...,QD6",
                   help=_task.vector_help("joint velocities (rad/s or m/s)", "--qd",
                                          "-0.1,0,0,0,0,0.2"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    s = _task.joint_scale(arm, args.deg)
    q, qd = _task.vector(args.q, "--q") * s, _task.vector(args.qd, "--qd") * s
    xd = dk.velocity(arm, q, qd)
    return _task.emit(args, {"v": xd[:3], "omega": xd[3:]},
                      [f"v (m/s)     {_task.fmt(xd[:3])}", f"ω (rad/s)   {_task.fmt(xd[3:])}"])
