"""``armcosim import urdf|rtb FILE -o ROBOT.toml``: a robot file from a URDF or a toolbox table.

``urdf``: a serial chain of six 1-DOF joints with a spherical wrist, converted to
standard DH (``armcosim.models.urdf``). ``rtb``: a Robotics Toolbox DH table as JSON or
CSV with the toolbox's field names (``armcosim.models.rtb_table``). Either is validated
as a robot file before anything is written; an existing output file is kept unless
``--force``. Exit 0 when written, 2 when the input is refused (the message names the
joint or field and why).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from armcosim.models.errors import InputError
from armcosim.models.robot import (
    RobotSpec,
    document_to_toml,
    load_robot_spec,
    read_input_text,
)

HELP = "write a robot file from a URDF (import urdf) or a Robotics Toolbox DH table (import rtb)"
EPILOG = """examples:
  armcosim import urdf irb120.urdf -o irb120.toml
  armcosim import urdf arm.urdf --base base_link --tip tool0 -o arm.toml
  armcosim import rtb irb140.json -o irb140.toml
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Subcommands ``urdf`` and ``rtb``, each with FILE, ``-o`` and ``--force``."""
    sub = p.add_subparsers(dest="source", required=True, metavar="FORMAT")
    urdf = sub.add_parser("urdf", help="a URDF serial chain (6 joints, spherical wrist)",
                          formatter_class=p.formatter_class)
    urdf.add_argument("file", type=Path, help="the .urdf file")
    urdf.add_argument("--base", metavar="LINK", help="base link (default: the root link)")
    urdf.add_argument("--tip", metavar="LINK",
                      help="tip link, the tool frame (default: the end of the chain)")
    rtb = sub.add_parser("rtb", help="a Robotics Toolbox DH table (.json or .csv)",
                         formatter_class=p.formatter_class)
    rtb.add_argument("file", type=Path, help="the .json or .csv table")
    for q in (urdf, rtb):
        q.add_argument("-o", "--output", type=Path, required=True, metavar="ROBOT.toml",
                       help="the robot file to write")
        q.add_argument("--name", help="robot name (default: the input's, made valid)")
        q.add_argument("--force", action="store_true", help="overwrite an existing output")


def check_output(path: Path, force: bool) -> None:
    """Refuse an output that exists (without ``force``) or cannot be written, before work."""
    from armcosim.gateway.record import check_output_file

    if path.exists() and not force:
        raise InputError(f"-o {str(path)!r}: the file exists (give --force to replace it)")
    check_output_file(path, "-o")


def write_robot(path: Path, text: str, force: bool) -> None:
    """Write ``text`` to ``path`` atomically; an existing file only with ``force``."""
    if path.exists() and not force:
        raise InputError(f"-o {str(path)!r}: the file exists (give --force to replace it)")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise InputError(f"-o {str(path)!r}: cannot write it ({err.strerror})") from err


def run(args: argparse.Namespace) -> int:
    """Convert, validate, write; print warnings to stderr and one summary line."""
    check_output(args.output, args.force)
    text = read_input_text(args.file, "URDF" if args.source == "urdf" else "DH table")
    joints: tuple[str, ...]
    if args.source == "urdf":
        from armcosim.models.urdf import urdf_to_document

        imp = urdf_to_document(text, source=str(args.file), base=args.base, tip=args.tip,
                               name=args.name)
        doc: dict[str, Any] = imp.document
        spec: RobotSpec = imp.spec
        joints = imp.joint_names
    else:
        from armcosim.models.rtb_table import rtb_to_document

        doc, spec = rtb_to_document(text, source=str(args.file), name=args.name)
        joints = tuple(f"link {i}" for i in range(1, 7))
    header = (f"Written by armcosim import {args.source} from {args.file.name}; SI units.",
              "Edit freely: armcosim check validates it.")
    write_robot(args.output, document_to_toml(doc, header), args.force)
    written = load_robot_spec(args.output)  # what was written reads back as converted
    if written.joints != spec.joints or written.base != spec.base or written.tool != spec.tool:
        raise InputError(f"-o {str(args.output)!r}: the written file does not read back as "
                         "converted (a bug: please report it)")
    for warning in written.warnings:
        print(f"{args.output}: {warning}", file=sys.stderr)
    scope = ", kinematics-only" if written.kinematics_only else ""
    print(f"{args.output}: wrote {written.name} (arm type {written.arm_type}{scope}; joints "
          f"from {', '.join(joints)}; {len(written.warnings)} warning(s))")
    return 0
