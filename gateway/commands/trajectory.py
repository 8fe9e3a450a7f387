"""``armcosim trajectory --from Q --to Q --duration T``: the paper's cubic (and better) paths."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from armcosim.gateway import jsonio
from armcosim.gateway.commands import _task
from armcosim.models.errors import InputError

HELP = "sample a joint trajectory (cubic, quintic or trapezoidal) at the path rate"
EPILOG = _task.epilog("armcosim trajectory --from 0,0,0,0,0,0 --to -0.5,0.3,0,0,0,0 --duration 2",
                      "armcosim trajectory --from 0,0,0,0,0,0 --to -0.5,0.3,0,0,0,0 "
                      "--kind trapezoidal --vmax 1,1,1,1,1,1 --amax 2,2,2,2,2,2", flag="--from")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="q0", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("start joint values", "--from", "0,0,0,0,0,0"))
    p.add_argument("--to", dest="qf", required=True, metavar="Q1,...,Q6",
                   help=_task.vector_help("goal joint values", "--to", "-0.5,0.3,0,0,0,0"))
    p.add_argument("--duration", type=float, help="segment time, s (cubic/quintic)")
    p.add_argument("--kind", choices=("cubic", "quintic", "trapezoidal"), default="cubic")
    p.add_argument("--vmax", metavar="V1,...,V6",
                   help=_task.vector_help("velocity limits (trapezoidal)", "--vmax",
                                          "1,1,1,1,1,1"))
    p.add_argument("--amax", metavar="A1,...,A6",
                   help=_task.vector_help("acceleration limits (trapezoidal)", "--amax",
                                          "2,2,2,2,2,2"))
    p.add_argument("--rate", type=float, default=100.0, help="path update rate, Hz (100)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args: argparse.Namespace) -> int:
    from armcosim.gateway.trajectory import CubicSegment, QuinticSegment, TrapezoidalSegment

    q0, qf = _task.vector(args.q0, "--from"), _task.vector(args.qf, "--to")
    traj: CubicSegment | QuinticSegment | TrapezoidalSegment
    if args.kind == "trapezoidal":
        traj = TrapezoidalSegment(q0, qf, vmax=_task.vector(args.vmax, "--vmax"),
                                  amax=_task.vector(args.amax, "--amax"),
                                  duration=args.duration)
    else:
        if args.duration is None:
            raise InputError("--duration: missing (segment time in s)")
        cls = CubicSegment if args.kind == "cubic" else QuinticSegment
        traj = cls(q0, qf, args.duration) if cls is CubicSegment else \
            QuinticSegment(q0, qf, args.duration, qd0=np.zeros(6), qdf=np.zeros(6),
                           qdd0=np.zeros(6), qddf=np.zeros(6))
    s = traj.sample(args.rate)
    if args.json:
        print(jsonio.dumps({"t": s.t.tolist(), "q": s.q.tolist(), "qd": s.qd.tolist(),
                          "qdd": s.qdd.tolist()}))
        return 0
    head = ["t"] + [f"{c}{j}" for c in ("q", "qd", "qdd") for j in range(1, 7)]
    out = sys.stdout
    out.write(",".join(head) + "\n")
    for i in range(s.t.size):
        row = [s.t[i], *s.q[i], *s.qd[i], *s.qdd[i]]
        out.write(",".join(f"{x:.12g}" for x in row) + "\n")
    return 0
