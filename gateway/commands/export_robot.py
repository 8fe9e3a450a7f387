"""``armcosim export urdf ROBOT -o robot.urdf``: a robot file as URDF (``armcosim.models.urdf``).

Links ``base_link``, ``link1`` … ``link6``, ``flange`` and ``tool0``; simple cylinders as
visuals (``--no-visuals`` leaves them out, ``--meshes DIR`` uses meshes named after the
links where present), so that the arm shows in RViz, MuJoCo,
Pinocchio or any URDF viewer. Motor data URDF cannot hold are kept in
``<armcosim:motor>`` elements, which other parsers ignore.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from armcosim.gateway.commands.import_robot import check_output, write_robot
from armcosim.models.errors import InputError
from armcosim.models.robot import load_robot_spec

HELP = "write a robot as URDF (export urdf ROBOT -o robot.urdf)"
EPILOG = """examples:
  armcosim export urdf puma560 -o puma560.urdf
  armcosim export urdf my_robot.toml --meshes meshes/ -o my_robot.urdf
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
    urdf.add_argument("--meshes", type=Path, metavar="DIR",
                      help="meshes named after the links (base_link.stl, link1.dae, ...; "
                           ".stl, .dae or .obj) to use as visuals where present")
    urdf.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args: argparse.Namespace) -> int:
    """Load the robot, write its URDF, print one line."""
    from armcosim.models.urdf import spec_to_urdf

    check_output(args.output, args.force)
    spec = load_robot_spec(args.robot)
    if args.meshes is not None and not args.meshes.is_dir():
        raise InputError(f"--meshes {str(args.meshes)!r}: not a directory")
    text = spec_to_urdf(spec, visuals=not args.no_visuals, meshes=args.meshes)
    write_robot(args.output, text, args.force)
    print(f"{args.output}: wrote {spec.name} as URDF (joints joint1..joint6, tool frame "
          "tool0)")
    return 0
