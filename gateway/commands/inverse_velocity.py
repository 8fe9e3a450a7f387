"""``armcosim inverse-velocity ROBOT --q --xd``: q̇ = J⁻¹ ẋ (eq. 16), damped near singularities."""

from __future__ import annotations

import argparse

from armcosim.gateway.commands import _task
from armcosim.models import differential as dk

HELP = "inverse velocity kinematics: qd from q and the tool (v, ω) (eq. 16)"
EPILOG = _task.epilog(
    "armcosim inverse-velocity puma560 --q 0.3,-0.5,0.2,0,0.4,0 --xd 0.1,0,-0.05,0,0,0.2")


def add_arguments(p: argparse.ArgumentParser) -> None:
    _task.add_robot(p)
    p.add_argument("--q", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("joint values (rad or m)", "--q", "0.3,-0.5,0.2,0,0.4,0"))
    p.add_argument("--xd", required=True, metavar="VX,VY,VZ,WX,WY,WZ",
                   help=_task.vector_help("tool velocity v (m/s) and ω (rad/s)", "--xd",
                                          "0.1,0,-0.05,0,0,0.2"))


def run(args: argparse.Namespace) -> int:
    arm = _task.open_arm(args)
    s = _task.joint_scale(arm, args.deg)
    q = _task.vector(args.q, "--q") * s
    r = dk.inverse_velocity(arm, q, _task.vector(args.xd, "--xd"))
    qd = r.value / s
    lines = [f"qd          {_task.fmt(qd)}",
             f"sigma_min   {r.sigma_min:.6g}" + (f"  (damped least squares, λ = {r.damping:.4g})"
                                                 if r.damped else "")]
    return _task.emit(args, {"qd": qd, "damped": r.damped, "damping": r.damping,
                             "sigma_min": r.sigma_min}, lines)
