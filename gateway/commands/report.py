"""``armcosim report RUN [RUN ...]``: render recorded runs as one self-contained HTML file.

Several runs are compared side by side (a comparison table first, then one
section per run). The output defaults to ``<first RUN>/report.html``; its path is
printed. With ``--format png|svg|pdf`` every figure is also saved as a file of its own,
with a CSV of every plotted series, in ``<OUT without .html>_figures/`` (for pasting
into reviews). Exit 0 on success, 2 if a run directory is missing, incomplete or
malformed (the message names the file).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "render one or several recorded runs as a self-contained HTML report"

EXIT_OK, EXIT_INPUT, EXIT_FAIL = 0, 2, 1  # as in armcosim.gateway.cli


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``runs``, ``-o/--output``, ``--title`` and ``--format``."""
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="run directory (run.parquet or run.csv, events.json, run.json)")
    p.add_argument("-o", "--output", type=Path, metavar="OUT.html",
                   help="output file (default: <first RUN>/report.html)")
    p.add_argument("--title", help="report title (default: from the robot and controllers)")
    p.add_argument("--format", choices=("png", "svg", "pdf"), default=None,
                   help="also save each figure in this format, with a CSV of every plotted "
                        "series, in <OUT without .html>_figures/")


def run(args: argparse.Namespace) -> int:
    """Render the report and print its path.

    Returns
    -------
    int
        0 on success, 2 for a bad run directory, 1 if the report cannot be written.
    """
    from armcosim.gateway.errors import GatewayError
    from armcosim.gateway.record import OutputError, RunDirectoryError, check_output_file
    from armcosim.gateway.report import render_report

    out = args.output if args.output is not None else args.runs[0] / "report.html"
    try:
        if args.output is not None:  # the default is inside the first run, checked on reading
            check_output_file(out, "--output")
        path = render_report(list(args.runs), out, title=args.title, figures=args.format)
    except (RunDirectoryError, OutputError) as err:
        print(f"armcosim report: {err}", file=sys.stderr)
        return EXIT_INPUT
    except GatewayError as err:
        print(f"armcosim report: {err}", file=sys.stderr)
        return EXIT_FAIL
    print(path)
    if args.format is not None:
        from armcosim.gateway.report import figures_dir

        print(figures_dir(path))
    return EXIT_OK
