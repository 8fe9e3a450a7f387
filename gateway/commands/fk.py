"""``armcosim fk ROBOT --q ...``: forward kinematics (paper Table III, task 1)."""

from __future__ import annotations

import argparse

import numpy as np

from armcosim.gateway.commands import _task

HELP = "forward kinematics: tool pose, rpy and wrist centre for a joint vector"
EPILOG = _task.epilog("armcosim fk puma560 --q 0.3,-0.5,0.2,0,0.4,0",
                      "armcosim fk puma560 --q -30,0,45,0,90,0 --deg --json")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values q1..q6 (rad or m)", "--q",
                                          "0.3,-0.5,0.2,0,0.4,0"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    q = _task.vector(args.q, "--q") * _task.joint_scale(arm, args.deg)
    T = arm.fkine(q)
    pc = arm.wrist_centre(q)
    angles = _task.rpy(T[:3, :3])
    shown = np.degrees(angles) if args.deg else angles
    unit = "deg" if args.deg else "rad"
    lines = [f"{arm.spec.name} ({arm.arm_type}) tool pose T (world <- tool):"]
    lines += ["  " + _task.fmt(row) for row in T]
    lines += [f"position  (m)   {_task.fmt(T[:3, 3])}",
              f"rpy       ({unit}) {_task.fmt(shown)}",
              f"wrist centre (m) {_task.fmt(pc)}"]
    return _task.emit(args, {"T": T, "position": T[:3, 3], "rpy": angles, "wrist_centre": pc},
                      lines)
