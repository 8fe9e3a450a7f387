"""``armcosim export urdf ROBOT -o robot.urdf``: a robot file as URDF (``armcosim.models.urdf``).

Links ``base_link``, ``link1`` … ``link6``, ``flange`` and ``tool0``; simple cylinders as
visuals (``--no-visuals`` leaves them out), so that the arm shows in RViz, MuJoCo,
Pinocchio or any URDF viewer. Motor data URDF cannot hold are kept in
``<armcosim:motor>`` elements, which other parsers ignore.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from armcosim.gateway.commands.import_robot import write_robot
from armcosim.models.robot import load_robot_spec

HELP = "write a robot as URDF (export urdf ROBOT -o robot.urdf)"
EPILOG = """examples:
  armcosim export urdf puma560 -o puma560.urdf
  armcosim export urdf my_robot.toml --no-visuals -o my_robot.urdf
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Subcommand ``urdf`` with ROBOT, ``-o``, ``--no-visuals`` and ``--force``."""
    sub = p.add_subparsers(dest="format", required=True, metavar="FORMAT")
    urdf = sub.add_parser("urdf", help="URDF (links, joints, inertias, limits, visuals)",
                          formatter_class=p.formatter_class)
    urdf.add_argument("robot", help="robot name from models/robots/ or a path to a .toml file")
    urdf.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.urdf",
                      help="the URDF file to write")
    urdf.add_argument("--no-visuals", action="store_true", help="no cylinders as visuals")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    """Load the robot, write its URDF, print one line."""
    from armcosim.models.urdf import spec_to_urdf

    spec = load_robot_spec(args.robot)
    write_robot(args.output, spec_to_urdf(spec, visuals=not args.no_visuals), args.force)
    print(f"{args.output}: wrote {spec.name} as URDF (joints joint1..joint6, tool frame "
          "tool0)")
    return 0
