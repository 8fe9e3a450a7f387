"""``armcosim inverse-acceleration ROBOT --q --qd --xdd``: q̈ = J⁻¹(ẍ − J̇ q̇) (eq. 18)."""

from __future__ import annotations

import argparse

from armcosim.gateway.commands import _task
from armcosim.models import differential as dk

HELP = "inverse acceleration kinematics: qdd from q, qd and the tool acceleration (eq. 18)"
EPILOG = _task.epilog("armcosim inverse-acceleration puma560 --q 0.3,-0.5,0.2,0,0.4,0 "
                      "--qd 0.1,0,0,0,0,0 --xdd -0.1,0,0,0,0,0")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values (rad or m)", "--q", "0.3,-0.5,0.2,0,0.4,0"))
    p.add_argument("--qd", required=True, metavar="QD1,...,QD6",
                   help=_task.vector_help("joint velocities", "--qd", "0.1,0,0,0,0,0"))
    p.add_argument("--xdd", required=True, metavar="AX,AY,AZ,DWX,DWY,DWZ",
                   help=_task.vector_help("tool acceleration a (m/s²) and ω̇ (rad/s²)", "--xdd",
                                          "-0.1,0,0,0,0,0"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    s = _task.joint_scale(arm, args.deg)
    q, qd = _task.vector(args.q, "--q") * s, _task.vector(args.qd, "--qd") * s
    r = dk.inverse_acceleration(arm, q, qd, _task.vector(args.xdd, "--xdd"))
    qdd = r.value / s
    lines = [f"qdd         {_task.fmt(qdd)}",
             f"sigma_min   {r.sigma_min:.6g}" + (f"  (damped least squares, λ = {r.damping:.4g})"
                                                 if r.damped else "")]
    return _task.emit(args, {"qdd": qdd, "damped": r.damped, "damping": r.damping,
                             "sigma_min": r.sigma_min}, lines)
