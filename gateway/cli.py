"""The ``armcosim`` command line: one program, one subcommand per task.

Each subcommand lives in its own module under ``armcosim.gateway.commands`` and
defines ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``; the list
``COMMANDS`` below names them in the order ``--help`` shows. A module is imported
only when its command runs or ``--help`` is built.

Exit codes: 0 success, 1 the run failed or problems were found, 2 usage or input
error (a missing or unreadable FMU, an output path that cannot be written), 130
interrupted (Ctrl-C). Only the CLI prints.

An option's value may be a negative number or vector: ``--q -0.5,0,0,0,0,0``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import sys
import textwrap
from collections.abc import Sequence
from types import ModuleType
from typing import Any

from armcosim.models.errors import ArmcosimError

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130

# command name -> module in armcosim.gateway.commands
COMMANDS: dict[str, str] = {
    "check": "check",
    "import": "import_robot",
    "export": "export_robot",
    "build": "build",
    "simulate": "simulate",
    "verify": "verify",
    "report": "report",
    "run": "run",
    "demo": "demo",
    "drive-sim": "drive_sim",
    "busload": "busload",
    "sweep": "sweep",
    "monitor": "monitor",
    "fk": "fk",
    "ik": "ik",
    "velocity": "velocity",
    "inverse-velocity": "inverse_velocity",
    "acceleration": "acceleration",
    "inverse-acceleration": "inverse_acceleration",
    "dynamics": "dynamics",
    "trajectory": "trajectory",
    "menu": "menu",
}


class ArgumentParser(argparse.ArgumentParser):
    """argparse with Python 3.14's rule for what looks like a negative number.

    A token that starts like a negative number (``-0.5``, ``-.5``, ``-1e-3``, hence also
    the vector ``-0.5,0,0,0,0,0``) is a value, not an option, as long as no option of
    the parser looks like a negative number (none does). Python 3.11 to 3.13 accept only
    ``-1`` and ``-0.5`` and read ``--q -0.5,0,0,0,0,0`` as ``--q`` missing its value.
    The subcommands' parsers are of this class too (``add_subparsers`` makes them of
    the type of the parser it belongs to).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"-\.?\d")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Help lines wrapped at spaces only: "comma-separated" and "-0.5,0" stay whole."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def _module(name: str) -> ModuleType:
    return importlib.import_module(f"armcosim.gateway.commands.{COMMANDS[name]}")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = ArgumentParser(
        prog="armcosim",
        description="Generic 6-DOF robot arm: models, FMU, gateway and monitor.",
        formatter_class=HelpFormatter,
        epilog="examples:\n  armcosim check puma560\n  armcosim demo\n",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        mod = _module(name)
        p = sub.add_parser(name, help=mod.HELP, description=mod.HELP,
                           epilog=getattr(mod, "EPILOG", None),
                           formatter_class=HelpFormatter)
        mod.add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armcosim`` script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        code: int = _module(args.command).run(args)
        return code
    except ArmcosimError as err:
        print(f"armcosim {args.command}: {err}", file=sys.stderr)
        return EXIT_USAGE if isinstance(err, ValueError) else EXIT_FAIL
    except KeyboardInterrupt:
        print(f"armcosim {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as err:  # a disk full, a device gone: one line, not a traceback
        print(f"armcosim {args.command}: {err}", file=sys.stderr)
        return EXIT_FAIL


if __name__ == "__main__":
    sys.exit(main())
