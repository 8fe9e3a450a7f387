"""``armcosim check ROBOT``: validate a robot file, one line per problem.

Every problem is printed to stderr as ``FILE: error: FIELD = VALUE: expected ...``
(warnings likewise, with ``warning:``), so that each line names the field to fix.
Exit 0 if the file is valid (warnings do not fail it), 2 if it has any error or
cannot be read.
"""

from __future__ import annotations

import argparse
import sys

from armcosim.models.errors import RobotFileError
from armcosim.models.robot import load_robot_spec

HELP = "validate a robot file and print every problem (exit 2 if any)"

EXIT_OK, EXIT_INPUT = 0, 2  # as in armcosim.gateway.cli: 2 is a usage or input error


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add the ``robot`` argument: a shipped robot name or a path to a ``.toml`` file."""
    p.add_argument("robot", help="robot name from models/robots/ or a path to a .toml file")


def run(args: argparse.Namespace) -> int:
    """Validate ``args.robot``; print problems to stderr and a summary to stdout.

    Returns
    -------
    int
        0 if the file is valid, 2 if it is not.
    """
    try:
        spec = load_robot_spec(args.robot)
    except RobotFileError as err:
        for problem in err.problems:
            print(f"{err.source}: {problem}", file=sys.stderr)
        return EXIT_INPUT
    for warning in spec.warnings:
        print(f"{spec.path}: {warning}", file=sys.stderr)
    scope = ""
    if spec.kinematics_only:
        scope = ("kinematics-only (joints " + ", ".join(map(str, spec.immobile_joints))
                 + " immobile: no forward dynamics, FMU or simulation), ")
    print(f"{spec.path}: ok ({spec.name}, arm type {spec.arm_type}, {scope}"
          f"{len(spec.warnings)} warning(s))")
    return EXIT_OK
