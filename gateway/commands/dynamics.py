"""``armcosim dynamics ROBOT --q --qd (--qdd | --tau)``: inverse or forward dynamics (eq. 28/30)."""

from __future__ import annotations

import argparse

from armcosim.gateway.commands import _task
from armcosim.models import differential as dk
from armcosim.models.errors import InputError

HELP = "dynamics: tau = M qdd + C qd + g - friction, or qdd from tau (eqs. 28, 30)"
EPILOG = _task.epilog("armcosim dynamics puma560 --q 0.3,-0.5,0.2,0,0.4,0 --qd 0,0,0,0,0,0 "
                      "--qdd 1,-1,0,0,0,0",
                      "armcosim dynamics puma560 --q 0.3,-0.5,0.2,0,0.4,0 --qd 0,0,0,0,0,0 "
                      "--tau 0,-30,10,0,0,0")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values (rad or m)", "--q", "0.3,-0.5,0.2,0,0.4,0"))
    p.add_argument("--qd", required=True, metavar="QD1,...,QD6",
                   help=_task.vector_help("joint velocities", "--qd", "0,0,0,0,0,0"))
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--qdd", metavar="QDD1,...,QDD6",
                   help=_task.vector_help("joint accelerations: compute the torques (inverse "
                                          "dynamics)", "--qdd", "1,-1,0,0,0,0"))
    g.add_argument("--tau", metavar="TAU1,...,TAU6",
                   help=_task.vector_help("joint torques (N·m or N): compute qdd (forward "
                                          "dynamics)", "--tau", "0,-30,10,0,0,0"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    s = _task.joint_scale(arm, args.deg)
    q, qd = _task.vector(args.q, "--q") * s, _task.vector(args.qd, "--qd") * s
    M, C, g, f = arm.inertia(q), arm.coriolis(q, qd), arm.gravload(q), arm.friction(qd)
    data = {"M": M, "C_qd": C @ qd, "g": g, "friction": f,
            "singularity": dk.singularity(arm, q).kind}
    lines = ["M (inertia):"] + ["  " + _task.fmt(row, 6) for row in M]
    lines += [f"C qd        {_task.fmt(C @ qd)}", f"g           {_task.fmt(g)}",
              f"friction    {_task.fmt(f)}"]
    if args.qdd is not None:
        qdd = _task.vector(args.qdd, "--qdd") * s
        tau = arm.rne(q, qd, qdd)
        data["tau"] = tau
        lines.insert(0, f"tau         {_task.fmt(tau)}")
    else:
        tau = _task.vector(args.tau, "--tau")
        qdd = arm.accel(q, qd, tau)
        if not all(abs(x) < 1e12 for x in qdd):
            raise InputError(f"--tau = {args.tau!r}: the acceleration is not finite")
        data["qdd"] = qdd / s
        lines.insert(0, f"qdd         {_task.fmt(qdd / s)}")
    return _task.emit(args, data, lines)
