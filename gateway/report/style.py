"""Constants, colours and the Matplotlib style of the run report, and its number format."""

from __future__ import annotations

import math
from typing import Any

SETTLING_FRACTION = 0.02  # of the joint's range of reference motion
SETTLING_FLOOR = 1e-3  # rad or m
REST_TOL = 1e-9  # rad or m (and rad/s or m/s): the reference counts as at rest
MAX_EVENT_ROWS = 300  # rows of the events table; the rest are counted
MAX_PLOT_POINTS = 4000  # per trace, min/max-envelope decimation beyond this
N_POSES = 5  # arm poses drawn along the path
ENVELOPE_WINDOW = 0.02  # s, running max of |e| in the comparison figure

# Okabe–Ito, colour-blind safe; one colour per joint everywhere in the report.
JOINT_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9")
RUN_COLOURS = ("#1d3557", "#e63946", "#2a9d8f", "#f4a261", "#6d597a", "#8d99ae")
EVENT_COLOURS = {
    "torque_clipped": "#b7791f",
    "torque_clip_end": "#b7791f",
    "position_limit": "#c53030",
    "velocity_limit": "#c53030",
    "tracking_error": "#c53030",
    "feedback_stale": "#805ad5",
    "stop": "#742a2a",
    "interrupt": "#4a5568",
    "failure": "#1a202c",
    "shutdown_failed": "#1a202c",
}
SEVERE_EVENTS = frozenset({"stop", "failure", "interrupt", "position_limit", "velocity_limit",
                           "tracking_error", "feedback_stale", "shutdown_failed"})
LIMIT_COLOUR = "#c53030"
REF_COLOUR = "#202124"
TOOL_COLOUR = "#c2185b"
CONTROLLER_NAMES = {"pid": "PID", "pid_gravity": "PID + gravity",
                    "computed_torque": "computed torque"}
KNOWN_META = ("robot", "robot_path", "controller", "backend", "servo_hz", "path_hz", "tau_max",
              "status", "reason", "real_time_factor", "missed_cycles", "steps", "path_end")

_MPL_STYLE: dict[str, Any] = {
    "font.family": "sans-serif",
    "font.sans-serif": ["Helvetica", "Arial", "Liberation Sans", "DejaVu Sans"],
    "font.size": 8.0,
    "axes.titlesize": 8.5,
    "axes.labelsize": 8.0,
    "xtick.labelsize": 7.5,
    "ytick.labelsize": 7.5,
    "legend.fontsize": 7.5,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.edgecolor": "#9aa0a6",
    "axes.linewidth": 0.6,
    "axes.grid": True,
    "axes.axisbelow": True,
    "grid.color": "#e8eaed",
    "grid.linewidth": 0.6,
    "xtick.color": "#5f6368",
    "ytick.color": "#5f6368",
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "axes.labelcolor": "#3c4043",
    "text.color": "#202124",
    "lines.linewidth": 1.25,
    "legend.frameon": False,
    "axes.formatter.useoffset": False,
    "svg.fonttype": "path",
    "svg.hashsalt": "armcosim-report",
    "figure.facecolor": "white",
}



def _fmt(x: float | None, sig: int = 3) -> str:
    """``sig`` significant digits, plain notation for 1e-3 <= |x| < 1e6."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0:
        return "0"
    mag = abs(x)
    if 1e-3 <= mag < 1e6:
        decimals = max(0, sig - 1 - math.floor(math.log10(mag)))
        return f"{x:.{decimals}f}".replace("-", "−")
    return f"{x:.{sig - 1}e}".replace("-", "−")
