"""Shared parts of the paper's task commands (Table III): argument parsing and output.

Vectors are given as comma-separated numbers (``--q 0,-0.5,0.3,0,0,0``; a negative
first number is fine, and so are spaces inside quotes: ``--q "0 -0.5 0.3 0 0 0"``);
angles in rad unless ``--deg`` (revolute joints and rpy only). Output is
human-readable by default and one JSON object with ``--json``.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.gateway import jsonio
from armcosim.models.arm import Arm, load_robot
from armcosim.models.errors import InputError


def epilog(*examples: str, flag: str = "--q") -> str:
    """The end of a task command's ``--help``: how vectors are written, and examples."""
    lines = [f"vectors are comma-separated numbers, e.g. {flag} 0,-0.5,0.3,0,0,0; a negative",
             f"first number is fine ({flag} -0.5,0,0,0,0,0), and so are spaces inside quotes",
             f'({flag} "0 -0.5 0.3 0 0 0")', "", "examples:"]
    for example in examples:
        words: list[str] = []  # an option stays on one line with its value
        for token in example.split():
            if words and words[-1].startswith("--") and " " not in words[-1] \
                    and not token.startswith("--"):
                words[-1] += " " + token
            else:
                words.append(token)
        rows = [words[0]]
        for word in words[1:]:
            if len(rows[-1]) + 1 + len(word) > 74:
                rows.append(word)
            else:
                rows[-1] += " " + word
        lines.append("  " + " \\\n      ".join(rows))
    return "\n".join(lines) + "\n"


def vector_help(what: str, flag: str, example: str) -> str:
    """An option's help: what the vector is, that it is comma-separated, an example."""
    return f"{what}; comma-separated, e.g. {flag} {example}"


def add_robot(p: argparse.ArgumentParser) -> None:
    """The positional robot argument plus ``--json`` and ``--deg``."""
    p.add_argument("robot", help="robot name from models/robots/ or a path to a .toml file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--deg", action="store_true",
                   help="angles (revolute q, qd, qdd, rpy) in degrees instead of rad")


def vector(text: str | None, name: str, n: int = 6) -> NDArray[np.float64]:
    """Parse ``text`` into n floats; ``InputError`` naming the option otherwise."""
    if text is None:
        raise InputError(f"{name}: missing (give {n} numbers, e.g. {name} " +
                         ",".join(["0"] * n) + ")")
    parts = [s for s in text.replace(",", " ").split() if s]
    if len(parts) != n:
        raise InputError(f"{name} = {text!r}: expected {n} numbers, got {len(parts)}")
    try:
        vals = np.array([float(s) for s in parts])
    except ValueError as err:
        raise InputError(f"{name} = {text!r}: expected numbers ({err})") from err
    if not np.all(np.isfinite(vals)):
        raise InputError(f"{name} = {text!r}: expected finite numbers")
    return vals


def joint_scale(arm: Arm, deg: bool) -> NDArray[np.float64]:
    """Factor from the user's joint units to SI: π/180 on revolute joints with --deg."""
    return np.array([math.pi / 180 if deg and j.type == "R" else 1.0 for j in arm.spec.joints])


def open_arm(args: argparse.Namespace) -> Arm:
    """The robot named on the command line."""
    return load_robot(args.robot)


def rpy(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Roll, pitch, yaw (rad) with R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.array([roll, pitch, yaw])


def fmt(v: Any, digits: int = 9) -> str:
    """Numbers for humans: fixed width, enough digits."""
    arr = np.atleast_1d(np.asarray(v, dtype=float)) + 0.0  # + 0.0 turns -0 into 0
    return "  ".join(f"{x: .{digits}g}" for x in arr)


def emit(args: argparse.Namespace, data: dict[str, Any], lines: list[str]) -> int:
    """Print JSON or the human lines; returns exit code 0."""
    if args.json:
        print(jsonio.dumps(data))
    else:
        print("\n".join(lines))
    return 0
