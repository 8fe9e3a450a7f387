"""The run report: one self-contained HTML file for one or several recorded runs.

:func:`render_report` reads run directories (see :mod:`armcosim.gateway.record`)
and writes a single HTML file with inline CSS and inline SVG figures drawn by
Matplotlib's SVG backend (no GUI and no pyplot state; glyphs as paths): nothing is loaded from
anywhere, so the file can be mailed, archived or opened on a bench PC offline.

Content per run: a status line and key figures, a per-joint summary table, a
joint-by-joint figure (reference vs actual, tracking error |e| on a log scale,
torque vs limit with clipped intervals shaded, supervisor events as markers), a
3-D stick figure of the arm at several instants with the tool path traced, and
the supervisor events as a table. Several runs start with a comparison table
and an overlay of the tracking errors.

Definitions used in the tables
------------------------------
Tracking error
    ``e = q_ref - q`` as recorded (rad or m); RMS and max of |e| over the whole run.
Path end
    ``run.json``'s ``path_end`` (s) if present, else the first recorded instant from
    which the reference stays at rest (``q_ref`` constant within 1e-9 rad or m and
    ``|qd_ref| <= 1e-9``) until the end of the recording.
Settling time
    Per joint, with a band ``b = max(2 % of the joint's range of reference motion in
    the run, 1 mrad or 1 mm)``: the time from the path end until |e| is inside the
    band for good (the instant after the last sample with ``|e| > b``; 0 if |e| is
    inside the band from the path end on). ``None`` ("not settled") if the last
    sample is outside the band.

Parts: :mod:`.data` loads runs, :mod:`.metrics` computes the numbers, :mod:`.figures`
draws each figure as a Matplotlib ``Figure`` (usable on its own; :func:`write_figures`
saves them as PNG, SVG or PDF with a CSV of every plotted series), :mod:`.html` writes
the HTML; :mod:`.style` holds the colours and number format they share.
"""

from .data import JointSummary, RunData, RunEvent, RunSummary, load_run
from .figures import (
    FIGURE_FORMATS,
    arm_figure,
    arm_points,
    compare_figure,
    joint_figure,
    stick_figure,
    write_figures,
)
from .html import figures_dir, render_report
from .metrics import path_end_time, settling_band, settling_time, summarize
from .style import SEVERE_EVENTS

__all__ = [
    "FIGURE_FORMATS",
    "SEVERE_EVENTS",
    "JointSummary",
    "RunData",
    "RunEvent",
    "RunSummary",
    "arm_figure",
    "arm_points",
    "compare_figure",
    "figures_dir",
    "joint_figure",
    "load_run",
    "path_end_time",
    "render_report",
    "settling_band",
    "settling_time",
    "stick_figure",
    "summarize",
    "write_figures",
]
