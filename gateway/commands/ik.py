"""``armcosim ik ROBOT --xyz --rpy | --T``: every closed-form IK solution (Table III, task 2)."""

from __future__ import annotations

import argparse

import numpy as np

from armcosim.gateway.commands import _task
from armcosim.models.errors import InputError
from armcosim.models.robot import rpy_to_matrix

HELP = "inverse kinematics: every closed-form solution for a tool pose"
EPILOG = _task.epilog("armcosim ik puma560 --xyz 0.5468,0.0121,0.1995 --rpy 0,-0.1,0.3",
                      "armcosim ik puma560 --xyz 0.5,-0.1,0.2      # rpy 0,0,0",
                      "armcosim ik puma560 --T 1,0,0,0.5,0,1,0,-0.1,0,0,1,0.2,0,0,0,1")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--xyz", metavar="X,Y,Z",
                   help=_task.vector_help("tool position (m)", "--xyz", "0.5,-0.1,0.2"))
    p.add_argument("--rpy", metavar="ROLL,PITCH,YAW",
                   help=_task.vector_help("tool orientation, R = Rz(yaw)·Ry(pitch)·Rx(roll) "
                                          "(rad, or deg with --deg)", "--rpy", "0,-0.1,0.3")
                   + "; default 0,0,0: the tool axes parallel to the world axes")
    p.add_argument("--T", dest="pose", metavar="T11,...,T44",
                   help=_task.vector_help("instead of --xyz/--rpy: the 4x4 pose, 16 numbers "
                                          "row by row", "--T",
                                          "1,0,0,0.5,0,1,0,-0.1,0,0,1,0.2,0,0,0,1"))


def _pose(args: argparse.Namespace) -> np.ndarray:
    if args.pose is not None:
        if args.xyz is not None or args.rpy is not None:
            raise InputError("--T: give either --T or --xyz/--rpy, not both")
        return _task.vector(args.pose, "--T", 16).reshape(4, 4)
    T = np.eye(4)
    T[:3, 3] = _task.vector(args.xyz, "--xyz", 3)
    angles = _task.vector(args.rpy, "--rpy", 3) if args.rpy is not None else np.zeros(3)
    T[:3, :3] = rpy_to_matrix([float(a) for a in (np.radians(angles) if args.deg else angles)])
    return T


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    res = arm.ikine_result(_pose(args))
    scale = _task.joint_scale(arm, args.deg)
    q = res.q / scale
    lines = [f"{arm.spec.name} ({arm.arm_type}): {q.shape[0]} solution(s)"
             + (f" — {res.reason}" if q.shape[0] == 0 else "")]
    for i in range(q.shape[0]):
        flags = [] if res.within_limits[i] else ["outside joint limits"]
        if res.wrist_singular[i]:
            flags.append("wrist singular (one θ4/θ6 split shown)")
        lines.append(f"  [{i + 1}] {_task.fmt(q[i])}" + (f"   ({'; '.join(flags)})"
                                                          if flags else ""))
    data = {"q": q, "within_limits": res.within_limits.tolist(),
            "wrist_singular": res.wrist_singular.tolist(), "reason": res.reason}
    _task.emit(args, data, lines)
    return 0 if q.shape[0] else 1
