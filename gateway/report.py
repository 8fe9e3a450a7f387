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
"""

from __future__ import annotations

import datetime as _dt
import html
import io
import json
import math
import os
import re
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from armcosim.models.errors import RobotFileError
from armcosim.models.robot import N_JOINTS, RobotSpec, load_robot_spec

from .errors import GatewayError
from .record import CHANNELS, RunDirectoryError, read_run, read_run_json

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


# ----------------------------------------------------------------------------- data


@dataclass(frozen=True)
class RunEvent:
    """One supervisor event as read from ``events.json`` (``joint`` 0: not joint-specific)."""

    t: float  # s
    k: int
    kind: str
    joint: int
    value: float
    limit: float
    message: str


@dataclass
class RunData:
    """One run directory, read and validated. Arrays are (samples, joints), SI units."""

    name: str
    directory: Path
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    q_ref: NDArray[np.float64]
    qd_ref: NDArray[np.float64]
    e: NDArray[np.float64]
    tau: NDArray[np.float64]
    tau_raw: NDArray[np.float64]
    saturated: NDArray[np.int64]
    events: list[RunEvent]
    meta: dict[str, Any]
    spec: RobotSpec
    tau_max: NDArray[np.float64]  # (6,), inf where unlimited
    dt: float  # s, servo period

    @property
    def n(self) -> int:
        """Number of recorded servo steps."""
        return int(self.t.shape[0])

    @property
    def prismatic(self) -> NDArray[np.bool_]:
        """(6,) True for prismatic joints."""
        return np.array([j.type == "P" for j in self.spec.joints])


@dataclass(frozen=True)
class JointSummary:
    """Per-joint figures of one run (SI: rad or m, N·m or N, s)."""

    rms_error: float
    max_error: float
    band: float  # settling band
    settling_time: float | None  # s after the path end; None: not settled (or no path end)
    max_tau: float  # applied
    max_tau_raw: float  # requested by the controller
    tau_max: float  # limit (inf: none)
    tau_percent: float | None  # max_tau / tau_max · 100, None without a limit
    clipped_time: float  # s with the torque clipped


@dataclass(frozen=True)
class RunSummary:
    """Run-wide figures."""

    joints: tuple[JointSummary, ...]
    path_end: float | None  # s
    duration: float  # s
    max_tool_error: float | None  # m, |p_tool(q_ref) - p_tool(q)|


def _num(x: Any) -> float | None:
    """A JSON number, or a numeric string such as ``"inf"``/``"nan"``; else None."""
    if isinstance(x, bool):
        return None
    if isinstance(x, int | float):
        return float(x)
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            return None
    return None




def _parse_events(path: Path, raw: list[Any]) -> list[RunEvent]:
    events = []
    for i, item in enumerate(raw):
        where = f"{path}: event [{i}]"
        if not isinstance(item, dict):
            raise RunDirectoryError(f"{where}: expected an object, got {type(item).__name__}")
        t = _num(item.get("t"))
        if t is None or not math.isfinite(t):
            raise RunDirectoryError(f"{where}: t = {item.get('t')!r}: expected a time in s")
        kind = item.get("kind")
        if not isinstance(kind, str) or not kind:
            raise RunDirectoryError(f"{where}: kind = {kind!r}: expected a name")
        joint = item.get("joint", 0)
        if isinstance(joint, bool) or not isinstance(joint, int) or not 0 <= joint <= N_JOINTS:
            raise RunDirectoryError(f"{where}: joint = {joint!r}: expected 0 … {N_JOINTS}")
        k = item.get("k", -1)
        k = k if isinstance(k, int) and not isinstance(k, bool) else -1
        value, limit = _num(item.get("value")), _num(item.get("limit"))
        events.append(RunEvent(t=t, k=k, kind=kind, joint=joint,
                               value=math.nan if value is None else value,
                               limit=math.nan if limit is None else limit,
                               message=str(item.get("message", ""))))
    return events


def _robot(directory: Path, meta: dict[str, Any]) -> RobotSpec:
    where = directory / "run.json"
    name, path = meta.get("robot"), meta.get("robot_path")
    if path is not None and not isinstance(path, str):
        raise RunDirectoryError(f"{where}: robot_path = {path!r}: expected a path")
    if name is not None and not isinstance(name, str):
        raise RunDirectoryError(f"{where}: robot = {name!r}: expected a robot name")
    if path and Path(path).is_file():
        source = path
    elif name:
        source = name
    else:
        raise RunDirectoryError(
            f"{where}: no robot: expected 'robot' (a shipped robot name) or 'robot_path' "
            "(a .toml file); the report needs the robot for units and the arm figure"
        )
    try:
        return load_robot_spec(source)
    except RobotFileError as err:
        raise RunDirectoryError(f"{where}: robot = {source!r} cannot be loaded: "
                                f"{err.problems[0] if err.problems else err}") from err


def _tau_max(where: Path, meta: dict[str, Any], spec: RobotSpec) -> NDArray[np.float64]:
    raw = meta.get("tau_max")
    if raw is None:
        return np.array([j.tau_max if j.tau_max is not None else math.inf
                         for j in spec.joints])
    values = raw if isinstance(raw, list) else [raw] * N_JOINTS
    # null: no limit (the JSON writer writes inf as null)
    nums = [math.inf if v is None else _num(v) for v in values]
    if len(nums) != N_JOINTS or any(v is None or math.isnan(v) or v <= 0 for v in nums):
        raise RunDirectoryError(f"{where}: tau_max = {raw!r}: expected {N_JOINTS} limits > 0 "
                                "(numbers or \"inf\")")
    return np.array(nums, dtype=float)


REQUIRED_COLUMNS = ("t", *(f"{c}_{j + 1}" for c in CHANNELS for j in range(N_JOINTS)),
                    "saturated")


def load_run(directory: Path) -> RunData:
    """Read and validate a run directory.

    Parameters
    ----------
    directory:
        Holds ``run.parquet`` or ``run.csv``, ``events.json`` and ``run.json``.

    Returns
    -------
    RunData
        The recording as (samples, joints) arrays, the events, the metadata and the robot.

    Raises
    ------
    RunDirectoryError
        If the directory or a file is missing, or a file is malformed; the message
        names the file and what is wrong.
    """
    d = Path(directory)
    if not d.exists():
        raise RunDirectoryError(f"{d}: no such run directory")
    if not d.is_dir():
        raise RunDirectoryError(f"{d}: not a directory (expected a run directory)")
    table = d / "run.parquet" if (d / "run.parquet").exists() else d / "run.csv"
    if not table.exists():
        raise RunDirectoryError(f"{d}: no run.parquet or run.csv (is this a run directory?)")
    meta = read_run_json(d / "run.json", dict)
    events = _parse_events(d / "events.json", read_run_json(d / "events.json", list))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cols, _, _ = read_run(d)
    except GatewayError as err:
        raise RunDirectoryError(str(err)) from err
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        raise RunDirectoryError(f"{table}: cannot be read as a table: {err}") from err
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        shown = ", ".join(missing[:6]) + (" …" if len(missing) > 6 else "")
        raise RunDirectoryError(f"{table}: malformed table: {len(missing)} missing column(s): "
                                f"{shown} (expected t, q_1 … tau_raw_6, saturated)")
    arrays: dict[str, NDArray[np.float64]] = {}
    for name in REQUIRED_COLUMNS:
        try:
            arrays[name] = np.atleast_1d(np.asarray(cols[name], dtype=np.float64))
        except (TypeError, ValueError) as err:
            raise RunDirectoryError(f"{table}: column {name} is not numeric") from err
    n = arrays["t"].shape[0]
    for name, col in arrays.items():
        if col.ndim != 1 or col.shape[0] != n:
            raise RunDirectoryError(f"{table}: column {name} has {col.shape[0]} rows, "
                                    f"t has {n}")
    t = arrays["t"]
    if not np.all(np.isfinite(t)):
        raise RunDirectoryError(f"{table}: column t has a non-finite time at row "
                                f"{int(np.flatnonzero(~np.isfinite(t))[0])}")
    if n > 1 and not np.all(np.diff(t) > 0):
        row = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise RunDirectoryError(f"{table}: column t is not strictly increasing at row {row}")
    sat = arrays["saturated"]
    if not np.all(np.isfinite(sat)) or np.any(sat < 0) or np.any(sat != np.round(sat)):
        raise RunDirectoryError(f"{table}: column saturated: expected joint bit masks >= 0")

    def block(channel: str) -> NDArray[np.float64]:
        return np.column_stack([arrays[f"{channel}_{j + 1}"] for j in range(N_JOINTS)]) \
            if n else np.zeros((0, N_JOINTS))

    spec = _robot(d, meta)
    hz = _num(meta.get("servo_hz"))
    if hz is not None and math.isfinite(hz) and hz > 0:
        dt = 1.0 / hz
    elif n > 1:
        dt = float(np.median(np.diff(t)))
    else:
        dt = math.nan
    return RunData(
        name=str(meta["name"]) if isinstance(meta.get("name"), str) and meta["name"]
        else d.resolve().name, directory=d, t=t, q=block("q"), qd=block("qd"),
        q_ref=block("q_ref"), qd_ref=block("qd_ref"), e=block("e"), tau=block("tau"),
        tau_raw=block("tau_raw"), saturated=sat.astype(np.int64), events=events, meta=meta,
        spec=spec, tau_max=_tau_max(d / "run.json", meta, spec), dt=dt,
    )


# ----------------------------------------------------------------------------- figures


def _dh(theta: NDArray[np.float64], d: NDArray[np.float64], a: float,
        alpha: float) -> NDArray[np.float64]:
    """Standard DH transforms Rz(θ)·Tz(d)·Tx(a)·Rx(α), (n, 4, 4)."""
    n = theta.shape[0]
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    A = np.zeros((n, 4, 4))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, a * ct
    A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, a * st
    A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, d
    A[:, 3, 3] = 1.0
    return A


def arm_points(spec: RobotSpec, q: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                 NDArray[np.float64]]:
    """Stick-figure points of the arm from its DH chain, world frame.

    Parameters
    ----------
    spec:
        The robot.
    q:
        Joint positions (n, 6), rad or m.

    Returns
    -------
    points:
        (n, 14, 3) m: the base frame origin, then per joint the point reached after
        Rz(θ)·Tz(d) and the origin of frame i, then the tool point.
    tool:
        (n, 4, 4) tool poses (base · A1 … A6 · tool), equal to ``Arm.fkine(q)``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[0]
    T = np.broadcast_to(spec.base_matrix, (n, 4, 4)).copy()
    pts = [T[:, :3, 3].copy()]
    for i, j in enumerate(spec.joints):
        if j.type == "R":
            theta, d = j.theta + q[:, i] + j.offset, np.full(n, j.d)
        else:
            theta, d = np.full(n, j.theta), j.d + q[:, i] + j.offset
        pts.append(T[:, :3, 3] + d[:, None] * T[:, :3, 2])
        T = T @ _dh(theta, d, j.a, j.alpha)
        pts.append(T[:, :3, 3].copy())
    tool = T @ spec.tool_matrix
    pts.append(tool[:, :3, 3].copy())
    return np.stack(pts, axis=1), tool


_ID = re.compile(r'\bid="([^"]+)"')


class _SvgCounter:
    def __init__(self) -> None:
        self.n = 0

    def next(self) -> str:
        self.n += 1
        return f"f{self.n}"


def _svg(fig: Any, prefix: str, label: str) -> str:
    """Inline SVG of a figure: no XML prolog, no metadata or namespaces, ids prefixed."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    s = buf.getvalue()
    s = s[s.index("<svg"):]
    s = re.sub(r"<metadata>.*?</metadata>\s*", "", s, flags=re.S)
    s = re.sub(r"<!--.*?-->\s*", "", s, flags=re.S)
    ids = set(_ID.findall(s))
    s = _ID.sub(lambda m: f'id="{prefix}-{m.group(1)}"', s)
    s = re.sub(r'(href=")#([^"]+)"',
               lambda m: f'{m.group(1)}#{prefix}-{m.group(2)}"' if m.group(2) in ids
               else m.group(0), s)
    s = re.sub(r"url\(#([^)]+)\)",
               lambda m: f"url(#{prefix}-{m.group(1)})" if m.group(1) in ids else m.group(0), s)
    head_end = s.index(">")
    head = s[:head_end]
    head = re.sub(r'\s+xmlns(:\w+)?="[^"]*"', "", head)
    head = re.sub(r'\s+(width|height|version)="[^"]*"', "", head)
    head += f' class="fig" role="img" aria-label="{html.escape(label)}"'
    return head + s[head_end:]


def _envelope(y: NDArray[np.float64], max_points: int = MAX_PLOT_POINTS) -> NDArray[np.intp]:
    """Sample indices that keep the min/max envelope of y with at most ~max_points points."""
    n = y.shape[0]
    if n <= max_points:
        return np.arange(n)
    size = -(-n // (max_points // 2))  # samples per bucket
    yy = np.where(np.isfinite(y), y, 0.0)
    m = n // size * size
    blocks = yy[:m].reshape(-1, size)
    base = np.arange(blocks.shape[0]) * size
    parts = [np.array([0, n - 1]), base + blocks.argmin(axis=1), base + blocks.argmax(axis=1)]
    if m < n:
        parts.append(np.array([m + int(np.argmin(yy[m:])), m + int(np.argmax(yy[m:]))]))
    return np.unique(np.concatenate(parts)).astype(np.intp)


def _plot(ax: Any, t: NDArray[np.float64], y: NDArray[np.float64], *args: Any,
          **kwargs: Any) -> None:
    idx = _envelope(y)
    ax.plot(t[idx], y[idx], *args, **kwargs)


def _intervals(mask: NDArray[np.bool_], t: NDArray[np.float64],
               dt: float) -> list[tuple[float, float]]:
    """[start, end) time intervals where mask is True (each sample covers dt)."""
    if not mask.any():
        return []
    m = mask.astype(np.int8)
    starts = np.flatnonzero(np.diff(np.concatenate(([0], m))) == 1)
    ends = np.flatnonzero(np.diff(np.concatenate((m, [0]))) == -1)
    step = dt if math.isfinite(dt) else 0.0
    return [(float(t[a]), float(t[b]) + step) for a, b in zip(starts, ends, strict=True)]


def _units(prismatic: bool) -> tuple[str, str, str]:
    """(position, milli-position, force) unit names."""
    return ("m", "mm", "N") if prismatic else ("rad", "mrad", "N·m")


def _event_markers(ax: Any, events: Sequence[RunEvent], joint: int, *,
                   lines: bool) -> None:
    """Events of one joint (and run-wide ones) as triangles on the top edge of ax."""
    shown = [e for e in events if e.joint in (0, joint) and e.kind != "torque_clip_end"]
    trans = ax.get_xaxis_transform()
    by_colour: dict[str, list[float]] = {}
    for ev in shown[:MAX_EVENT_ROWS]:
        colour = EVENT_COLOURS.get(ev.kind, "#718096")
        by_colour.setdefault(colour, []).append(ev.t)
        if lines and ev.kind in SEVERE_EVENTS:
            ax.axvline(ev.t, color=colour, lw=0.8, ls="-", alpha=0.7, zorder=1)
    for colour, times in by_colour.items():
        ax.plot(times, [1.0] * len(times), ls="none", marker="v", ms=4.5, color=colour,
                transform=trans, clip_on=False, zorder=5, mec="white", mew=0.4)


def _style() -> Any:
    import matplotlib as mpl

    return mpl.rc_context(cast(Any, _MPL_STYLE))


def _figure(w: float, h: float) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h))


def _joint_grid(run: RunData, summ: RunSummary, prefix: str) -> str:
    """6 rows (joints) × 3 columns: position vs reference, |e| (log), torque vs limit."""
    with _style():
        fig = _figure(10.5, 9.4)
        gs = fig.add_gridspec(N_JOINTS, 3, left=0.075, right=0.985, top=0.935, bottom=0.055,
                              wspace=0.26, hspace=0.32)
        t = run.t
        axes = [[fig.add_subplot(gs[i, c]) for c in range(3)] for i in range(N_JOINTS)]
        for c in range(3):
            for i in range(1, N_JOINTS):
                axes[i][c].sharex(axes[0][c])
        pris = run.prismatic
        same_units = bool(pris.all() or not pris.any())
        emax = float(np.nanmax(np.abs(run.e))) if run.n else 1.0
        top = max(emax, max(js.band for js in summ.joints)) * 2.0
        floor = _log_floor(top)
        titles = ("Position q: actual (solid), reference (dashed)",
                  "Tracking error |e|, log scale; settling band dotted",
                  "Torque τ: applied, requested (grey), limit ± (red)")
        for c, title in enumerate(titles):
            x0 = axes[0][c].get_position().x0
            fig.text(x0, 0.975, title, fontsize=8.5, fontweight="bold", color="#3c4043",
                     ha="left", va="bottom")
        for i in range(N_JOINTS):
            js = summ.joints[i]
            col = JOINT_COLOURS[i]
            pu, _, fu = _units(bool(pris[i]))
            ax_q, ax_e, ax_t = axes[i]
            # position
            _plot(ax_q, t, run.q_ref[:, i], color=REF_COLOUR, lw=0.9, ls=(0, (4, 2.5)),
                  zorder=3)
            _plot(ax_q, t, run.q[:, i], color=col, lw=1.5, zorder=2)
            ax_q.set_ylabel(f"q{i + 1} ({pu})")
            ax_q.text(-0.2, 0.5, f"J{i + 1}", transform=ax_q.transAxes, fontsize=11,
                      fontweight="bold", color=col, ha="right", va="center")
            # error
            ae = np.maximum(np.abs(run.e[:, i]), floor)
            _plot(ax_e, t, ae, color=col, lw=1.0)
            _log_axis(ax_e)
            ax_e.axhline(js.band, color="#80868b", lw=0.8, ls=(0, (1, 1.5)), zorder=1)
            ax_e.set_ylabel(f"|e{i + 1}| ({pu})")
            if same_units:
                ax_e.set_ylim(floor, top)
            else:
                ax_e.set_ylim(bottom=floor)
            if summ.path_end is not None:
                if js.settling_time is None:
                    note, ncol = "not settled", LIMIT_COLOUR
                else:
                    note, ncol = f"settled {_fmt(js.settling_time)} s", "#3c4043"
                    ts = summ.path_end + js.settling_time
                    ax_e.plot([ts], [js.band], marker="o", ms=3.5, color=col, mec="white",
                              mew=0.5, zorder=6)
                ax_e.set_title(note, loc="right", fontsize=7, color=ncol, pad=3)
            # torque
            lim = js.tau_max
            clipped = (run.saturated >> i & 1).astype(bool)
            for a, b in _intervals(clipped, t, run.dt):
                for ax in (ax_t, ax_e):
                    ax.axvspan(a, b, color=LIMIT_COLOUR, alpha=0.10 if ax is ax_t else 0.06,
                               lw=0, zorder=0)
            if clipped.any():
                _plot(ax_t, t, run.tau_raw[:, i], color="#9aa0a6", lw=0.8, zorder=2)
            _plot(ax_t, t, run.tau[:, i], color=col, lw=1.3, zorder=3)
            ax_t.set_ylabel(f"τ{i + 1} ({fu})")
            if math.isfinite(lim):
                if js.max_tau >= 0.25 * lim:
                    # scaled to the limit: a requested torque far beyond it runs off the axes
                    for s in (1.0, -1.0):
                        ax_t.axhline(s * lim, color=LIMIT_COLOUR, lw=0.9, ls=(0, (5, 2)),
                                     zorder=1)
                    span = max(lim, js.max_tau) * 1.3
                    ax_t.set_ylim(-span, span)
                note = f"peak {_fmt(js.tau_percent or 0.0, 2)} % of ±{_fmt(lim)} {fu}"
                if clipped.any() and js.max_tau_raw > lim:
                    note += f" · requested up to {_fmt(js.max_tau_raw, 2)} {fu}"
                warn = js.tau_percent is not None and js.tau_percent >= 99.999
            else:
                note, warn = f"peak {_fmt(js.max_tau)} {fu} (no limit)", False
            ax_t.set_title(note, loc="right", fontsize=7, pad=3,
                           color=LIMIT_COLOUR if warn else "#3c4043")
            for ax in axes[i]:
                if summ.path_end is not None:
                    ax.axvline(summ.path_end, color="#5f6368", lw=0.7, ls=(0, (1, 2)),
                               zorder=1)
                _event_markers(ax, run.events, i + 1, lines=True)
                if i < N_JOINTS - 1:
                    ax.tick_params(labelbottom=False)
                else:
                    ax.set_xlabel("t (s)")
                ax.margins(x=0)
        if run.n:
            axes[0][0].set_xlim(float(t[0]), float(t[-1]))
        svg = _svg(fig, prefix, f"{run.name}: joint positions, tracking errors and torques")
    return svg


def _log_floor(top: float) -> float:
    """Bottom of a log |e| axis: five decades below ``top``."""
    if not (math.isfinite(top) and top > 0):
        return 1e-9
    return float(10.0 ** (math.floor(math.log10(top)) - 5))


def _log_axis(ax: Any) -> None:
    from matplotlib.ticker import LogLocator, NullLocator

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=4))
    ax.yaxis.set_minor_locator(NullLocator())


def _running_max(y: NDArray[np.float64], width: int) -> NDArray[np.float64]:
    """Centred running maximum over ``width`` samples (edges padded with the end values)."""
    if width <= 1 or y.shape[0] < 2:
        return y
    padded = np.pad(y, (width // 2, width - 1 - width // 2), mode="edge")
    out: NDArray[np.float64] = np.lib.stride_tricks.sliding_window_view(padded, width).max(
        axis=1)
    return out


def _arm_figure(run: RunData, summ: RunSummary, prefix: str) -> str:
    """3-D stick figure at several instants with the tool path, plus top and side views."""
    t = run.t
    pts, _ = arm_points(run.spec, run.q)
    ref_pts, _ = arm_points(run.spec, run.q_ref)
    tool, tool_ref = pts[:, -1, :], ref_pts[:, -1, :]
    t_stop = summ.path_end if summ.path_end is not None else float(t[-1])
    k_stop = int(np.searchsorted(t, t_stop, side="right")) - 1
    k_stop = max(0, min(k_stop, run.n - 1))
    picks = np.unique(np.round(np.linspace(0, k_stop, N_POSES)).astype(int))
    allp = np.concatenate([pts[picks].reshape(-1, 3), tool, tool_ref])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.05) * 1.08
    from matplotlib.colors import to_rgb

    light, dark = np.array(to_rgb("#c3ccd3")), np.array(to_rgb("#263238"))
    shades = [tuple(light + (dark - light) * s) for s in np.linspace(0, 1, len(picks))]
    with _style():
        fig = _figure(10.5, 4.6)
        ax3 = fig.add_axes((0.0, 0.02, 0.52, 0.96), projection="3d")
        ax3.set_proj_type("ortho")
        ax3.view_init(elev=22, azim=-58)
        for k, shade in zip(picks, shades, strict=True):
            p = pts[k]
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=shade, lw=2.6, solid_capstyle="round",
                     label=f"t = {_fmt(float(t[k]))} s")
        joints = pts[picks[-1], 0:-2:2]  # joint i+1 turns about z_i at the origin of frame i
        ax3.scatter(joints[:, 0], joints[:, 1], joints[:, 2], s=22, c=list(JOINT_COLOURS),
                    edgecolors="white", linewidths=0.6, depthshade=False, zorder=10)
        ax3.plot(tool_ref[:, 0], tool_ref[:, 1], tool_ref[:, 2], color=REF_COLOUR, lw=0.9,
                 ls=(0, (4, 2.5)), label="tool path, reference")
        ax3.plot(tool[:, 0], tool[:, 1], tool[:, 2], color=TOOL_COLOUR, lw=1.6,
                 label="tool path, actual")
        base = pts[0, 0]
        ax3.scatter([base[0]], [base[1]], [base[2]], s=30, marker="s", color="#3c4043")
        for axis, colour in zip(np.eye(3), ("#d93025", "#188038", "#1a73e8"), strict=True):
            v = axis * half * 0.25
            ax3.plot([base[0], base[0] + v[0]], [base[1], base[1] + v[1]],
                     [base[2], base[2] + v[2]], color=colour, lw=1.2)
        for setlim, c in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), centre, strict=True):
            setlim(c - half, c + half)
        ax3.set_box_aspect((1, 1, 1), zoom=1.12)
        ax3.set_xlabel("x (m)", labelpad=-2)
        ax3.set_ylabel("y (m)", labelpad=-2)
        ax3.set_zlabel("z (m)", labelpad=-2)
        ax3.tick_params(pad=-1)
        for pane in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            pane.set_pane_color((0.97, 0.97, 0.98, 1.0))
        ax3.legend(loc="upper left", bbox_to_anchor=(0.02, 1.0), fontsize=7, handlelength=1.8)
        # projections
        views = (("Top view (x–y)", 0, 1, "x (m)", "y (m)"),
                 ("Side view (x–z)", 0, 2, "x (m)", "z (m)"))
        for n, (title, a, b, xl, yl) in enumerate(views):
            ax = fig.add_axes((0.585 + n * 0.235, 0.50, 0.165, 0.40))
            for k, shade in zip(picks, shades, strict=True):
                p = pts[k]
                ax.plot(p[:, a], p[:, b], color=shade, lw=1.8, solid_capstyle="round")
            ax.plot(tool_ref[:, a], tool_ref[:, b], color=REF_COLOUR, lw=0.8, ls=(0, (4, 2.5)))
            ax.plot(tool[:, a], tool[:, b], color=TOOL_COLOUR, lw=1.3)
            ax.scatter(joints[:, a], joints[:, b], s=12, c=list(JOINT_COLOURS), zorder=5,
                       edgecolors="white", linewidths=0.5)
            ax.set_xlim(centre[a] - half, centre[a] + half)
            ax.set_ylim(centre[b] - half, centre[b] + half)
            ax.set_aspect("equal", adjustable="box", anchor="NW")
            ax.set_title(title, loc="left", fontsize=8, color="#3c4043")
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
        # Cartesian tool error over time
        err = np.linalg.norm(tool_ref - tool, axis=1)
        ax = fig.add_axes((0.585, 0.10, 0.40, 0.25))
        _plot(ax, t, err * 1e3, color=TOOL_COLOUR, lw=1.2)
        if summ.path_end is not None:
            ax.axvline(summ.path_end, color="#5f6368", lw=0.7, ls=(0, (1, 2)))
        ax.set_title("Tool position error |p_ref − p|", loc="left", fontsize=8, color="#3c4043")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("|Δp| (mm)")
        ax.margins(x=0)
        ax.set_ylim(bottom=0)
        svg = _svg(fig, prefix, f"{run.name}: the arm at {len(picks)} instants with the tool path")
    return svg


def _compare_figure(runs: Sequence[RunData], prefix: str) -> str:
    """|e| per joint, one line per run, log scale, 2 × 3 small multiples."""
    with _style():
        fig = _figure(10.5, 4.6)
        gs = fig.add_gridspec(2, 3, left=0.07, right=0.985, top=0.86, bottom=0.11,
                              wspace=0.22, hspace=0.42)
        emax = max((float(np.nanmax(np.abs(r.e))) for r in runs if r.n), default=1.0)
        top = emax * 2.0
        floor = _log_floor(top)
        axes = [fig.add_subplot(gs[i // 3, i % 3]) for i in range(N_JOINTS)]
        for i, ax in enumerate(axes):
            for r_i, run in enumerate(runs):
                if not run.n:
                    continue
                width = round(ENVELOPE_WINDOW / run.dt) if math.isfinite(run.dt) else 1
                env = _running_max(np.abs(run.e[:, i]), max(1, width))
                _plot(ax, run.t, np.maximum(env, floor),
                      color=RUN_COLOURS[r_i % len(RUN_COLOURS)], lw=1.3,
                      label=run.name if i == 0 else None)
            _log_axis(ax)
            ax.set_ylim(floor, top)
            unit = _units(bool(runs[0].prismatic[i]))[0]
            ax.set_title(f"J{i + 1}", loc="left", fontsize=9, fontweight="bold",
                         color=JOINT_COLOURS[i])
            ax.set_ylabel(f"|e{i + 1}| ({unit})")
            if i >= 3:
                ax.set_xlabel("t (s)")
            ax.margins(x=0)
        fig.legend(loc="upper left", bbox_to_anchor=(0.07, 0.995), ncol=len(runs),
                   fontsize=8, handlelength=2.2)
        svg = _svg(fig, prefix, "tracking error of every run, per joint")
    return svg


# ----------------------------------------------------------------------------- numbers


def path_end_time(t: NDArray[np.float64], q_ref: NDArray[np.float64],
                  qd_ref: NDArray[np.float64], tol: float = REST_TOL) -> float | None:
    """First recorded instant from which the reference stays at rest to the end.

    Returns None if the reference is still moving at the last sample (or no samples).
    """
    if t.shape[0] == 0:
        return None
    rest = np.all(np.abs(q_ref - q_ref[-1]) <= tol, axis=1) & np.all(np.abs(qd_ref) <= tol,
                                                                     axis=1)
    if not rest[-1]:
        return None
    moving = np.flatnonzero(~rest)
    return float(t[0] if moving.size == 0 else t[moving[-1] + 1])


def settling_band(q_ref: NDArray[np.float64]) -> NDArray[np.float64]:
    """Per-joint settling band, (joints,): max(2 % of the range of reference motion, 1e-3).

    The floor is 1e-3 in the joint's own unit: 1 mrad (revolute) or 1 mm (prismatic).
    """
    if q_ref.shape[0] == 0:
        return np.full(q_ref.shape[1], SETTLING_FLOOR)
    span = q_ref.max(axis=0) - q_ref.min(axis=0)
    band: NDArray[np.float64] = np.maximum(SETTLING_FRACTION * span, SETTLING_FLOOR)
    return band


def settling_time(t: NDArray[np.float64], e: NDArray[np.float64], t_end: float,
                  band: float) -> float | None:
    """Time after ``t_end`` until |e| stays within ``band``; None if the last sample is outside.

    Parameters
    ----------
    t:
        (samples,) s.
    e:
        (samples,) tracking error of one joint, rad or m.
    t_end:
        The path end, s.
    band:
        Half-width of the band, rad or m.
    """
    out = np.abs(e) > band
    if out.size == 0 or out[-1]:
        return None
    after = np.flatnonzero(out & (t >= t_end))
    if after.size == 0:
        return 0.0
    return float(t[after[-1] + 1] - t_end)


def summarize(run: RunData) -> RunSummary:
    """The numbers of the summary tables (see the module docstring for the definitions)."""
    n = run.n
    pe = _num(run.meta.get("path_end"))
    path_end = pe if pe is not None and math.isfinite(pe) else path_end_time(
        run.t, run.q_ref, run.qd_ref)
    band = settling_band(run.q_ref)
    joints = []
    for j in range(N_JOINTS):
        e = run.e[:, j]
        lim = float(run.tau_max[j])
        max_tau = float(np.max(np.abs(run.tau[:, j]))) if n else math.nan
        clipped = int(np.count_nonzero(run.saturated >> j & 1))
        joints.append(JointSummary(
            rms_error=float(np.sqrt(np.mean(e**2))) if n else math.nan,
            max_error=float(np.max(np.abs(e))) if n else math.nan,
            band=float(band[j]),
            settling_time=(settling_time(run.t, e, path_end, float(band[j]))
                           if path_end is not None else None),
            max_tau=max_tau,
            max_tau_raw=float(np.max(np.abs(run.tau_raw[:, j]))) if n else math.nan,
            tau_max=lim,
            tau_percent=100.0 * max_tau / lim if math.isfinite(lim) and n else None,
            clipped_time=clipped * run.dt if clipped else 0.0,
        ))
    tool_err = None
    if n:
        _, T = arm_points(run.spec, run.q)
        _, T_ref = arm_points(run.spec, run.q_ref)
        tool_err = float(np.max(np.linalg.norm(T_ref[:, :3, 3] - T[:, :3, 3], axis=1)))
    duration = float(run.t[-1] - run.t[0] + (run.dt if math.isfinite(run.dt) else 0.0)) \
        if n else 0.0
    return RunSummary(joints=tuple(joints), path_end=path_end, duration=duration,
                      max_tool_error=tool_err)


# ----------------------------------------------------------------------------- HTML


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


def _esc(x: object) -> str:
    return html.escape(str(x), quote=True)


def _td(value: float | None, scale: float = 1.0, *, key: str, joint: int | None = None,
        cls: str = "num", extra: str = "", sig: int = 3, run: str | None = None) -> str:
    """A numeric cell; ``data-value`` holds the exact SI value for tools and tests."""
    shown = _fmt(None if value is None else value * scale, sig)
    data = "" if value is None or not math.isfinite(value) else f' data-value="{value!r}"'
    j = "" if joint is None else f' data-joint="{joint}"'
    r = "" if run is None else f' data-run="{_esc(run)}"'
    return f'<td class="{cls}" data-key="{key}"{j}{r}{data}>{shown}{extra}</td>'


def _meta_text(x: Any) -> str:
    n = _num(x)
    if n is not None and not isinstance(x, str):
        return _plain(n)
    if isinstance(x, str):
        return x
    text = json.dumps(x, separators=(", ", ": "))
    return text if len(text) <= 160 else text[:157] + "…"


def _status_pill(status: str) -> str:
    cls = {"completed": "ok", "stopped": "warn", "failed": "bad"}.get(status, "neutral")
    return f'<span class="pill {cls}" data-key="status">{_esc(status or "unknown")}</span>'


def _controller(meta: dict[str, Any]) -> str:
    law = str(meta.get("controller", "—"))
    return CONTROLLER_NAMES.get(law, law)


def _event_unit(ev: RunEvent, run: RunData) -> str:
    pris = ev.joint > 0 and bool(run.prismatic[ev.joint - 1])
    pu, _, fu = _units(pris)
    return {"torque_clipped": fu, "torque_clip_end": fu, "position_limit": pu,
            "velocity_limit": f"{pu}/s", "tracking_error": pu,
            "feedback_stale": "periods"}.get(ev.kind, "")


def _pct_bar(pct: float | None) -> str:
    if pct is None:
        return ""
    level = "bad" if pct >= 99.999 else "warn" if pct >= 80 else "ok"
    width = min(max(pct, 0.0), 100.0)
    return (f'<span class="bar"><span class="fill {level}" style="width:{width:.1f}%">'
            f"</span></span>")


def _cards(run: RunData, summ: RunSummary) -> str:
    js = summ.joints
    if not run.n:
        return ""
    rms = [x.rms_error for x in js]
    mx = [x.max_error for x in js]
    i_rms, i_max = int(np.nanargmax(rms)), int(np.nanargmax(mx))
    pcts = [(x.tau_percent, i) for i, x in enumerate(js) if x.tau_percent is not None]
    settle = [x.settling_time for x in js]

    def unit(i: int) -> str:
        return _units(bool(run.prismatic[i]))[1]

    cards = [
        ("Worst RMS error", f"{_fmt(rms[i_rms] * 1e3)} {unit(i_rms)}", f"joint {i_rms + 1}",
         i_rms),
        ("Worst max error", f"{_fmt(mx[i_max] * 1e3)} {unit(i_max)}", f"joint {i_max + 1}",
         i_max),
    ]
    if pcts:
        p, i = max(pcts)
        cards.append(("Peak torque", f"{_fmt(p, 3)} %", f"of limit, joint {i + 1}", i))
    if summ.path_end is not None:
        if any(s is None for s in settle):
            n_bad = sum(s is None for s in settle)
            cards.append(("Settling", "not settled", f"{n_bad} joint(s)", -1))
        else:
            worst = max(s for s in settle if s is not None)
            cards.append(("Settled", f"{_fmt(worst)} s" if worst > 0 else "at path end",
                          "after the path end, slowest joint" if worst > 0
                          else "every joint within its band", -1))
    if summ.max_tool_error is not None:
        cards.append(("Tool error", f"{_fmt(summ.max_tool_error * 1e3)} mm", "max |Δp|", -1))
    cards.append(("Events", str(len(run.events)), _kind_counts(run.events) or "none", -1))
    out = []
    for label, value, sub, j in cards:
        accent = f' style="border-top-color:{JOINT_COLOURS[j]}"' if j >= 0 else ""
        out.append(f'<div class="card"{accent}><div class="label">{_esc(label)}</div>'
                   f'<div class="value">{_esc(value)}</div><div class="sub">{_esc(sub)}</div>'
                   "</div>")
    return '<div class="cards">' + "".join(out) + "</div>"


def _kind_counts(events: Sequence[RunEvent]) -> str:
    counts: dict[str, int] = {}
    for ev in events:
        counts[ev.kind] = counts.get(ev.kind, 0) + 1
    return ", ".join(f"{k} × {v}" for k, v in counts.items())


def _joint_table(run: RunData, summ: RunSummary) -> str:
    rows = []
    for i, js in enumerate(summ.joints):
        pris = bool(run.prismatic[i])
        _, mu, fu = _units(pris)
        if summ.path_end is None:
            settle = f'<td class="num dim" data-key="settling" data-joint="{i + 1}">—</td>'
        elif js.settling_time is None:
            settle = (f'<td class="num bad" data-key="settling" data-joint="{i + 1}">'
                      "not settled</td>")
        else:
            settle = _td(js.settling_time, key="settling", joint=i + 1, extra=" s")
        lim = js.tau_max
        rows.append(
            f'<tr><th scope="row"><span class="sw" style="background:{JOINT_COLOURS[i]}"></span>'
            f'J{i + 1} <span class="dim">{"P" if pris else "R"}</span></th>'
            + _td(js.rms_error, 1e3, key="rms_error", joint=i + 1, extra=f" {mu}")
            + _td(js.max_error, 1e3, key="max_error", joint=i + 1, extra=f" {mu}")
            + _td(js.band, 1e3, key="band", joint=i + 1, extra=f" {mu}", cls="num dim")
            + settle
            + _td(js.max_tau, key="max_tau", joint=i + 1, extra=f" {fu}")
            + (_td(lim, key="tau_max", joint=i + 1, extra=f" {fu}") if math.isfinite(lim)
               else '<td class="num dim" data-key="tau_max">none</td>')
            + _td(js.tau_percent, key="tau_percent", joint=i + 1,
                  cls="num pct" + (" bad" if (js.tau_percent or 0) >= 99.999 else ""),
                  extra=" %" + _pct_bar(js.tau_percent) if js.tau_percent is not None else "")
            + (_td(js.clipped_time, key="clipped_time", joint=i + 1, extra=" s",
                   cls="num bad" if js.clipped_time > 0 else "num dim"))
            + "</tr>"
        )
    head = ("<tr><th>Joint</th><th>RMS |e|</th><th>max |e|</th><th>settling band</th>"
            "<th>settling time</th><th>max |τ|</th><th>τ limit</th><th>% of limit</th>"
            "<th>clipped for</th></tr>")
    return (f'<table class="joints" data-run="{_esc(run.name)}"><thead>{head}</thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')


GAIN_UNITS = {
    "pid": {"kp": "N·m/rad", "ki": "N·m/(rad·s)", "kd": "N·m·s/rad", "kff": "kg·m²"},
    "computed_torque": {"kp": "1/s²", "ki": "1/s³", "kd": "1/s", "kff": ""},
}
GAIN_UNITS["pid_gravity"] = GAIN_UNITS["pid"]


def _short(x: float) -> str:
    """Four significant digits, trailing zeros dropped; a dash for NaN."""
    return "—" if math.isnan(x) else _fmt(x) if math.isinf(x) else \
        f"{x:.4g}".replace("-", "−")


def _plain(x: float) -> str:
    """Up to 6 significant digits, trailing zeros dropped (configuration values)."""
    return "∞" if x == math.inf else f"{x:.6g}".replace("-", "−")


def _six_text(values: Any) -> str:
    nums = [_num(v) for v in values] if isinstance(values, list) else [_num(values)]
    if any(v is None for v in nums):
        return _esc(_meta_text(values))
    if len(set(nums)) == 1:
        return _plain(nums[0])  # type: ignore[arg-type]
    return "[" + ", ".join(_plain(v) for v in nums if v is not None) + "]"


def _extra_rows(run: RunData) -> list[tuple[str, str, str]]:
    """Rows for metadata beyond the standard keys: gains, via points, options, the rest."""
    m = run.meta
    rows: list[tuple[str, str, str]] = []
    gains = m.get("gains")
    if isinstance(gains, dict):
        units = GAIN_UNITS.get(str(m.get("controller")), {})
        parts = [f'{_esc(k)} <b>{_six_text(v)}</b> <span class="dim">{_esc(units.get(k, ""))}'
                 "</span>" for k, v in gains.items()]
        rows.append(("gains", "Gains", " · ".join(parts)))
    points = m.get("points")
    if isinstance(points, list) and points and all(isinstance(p, list) for p in points):
        head = "".join(f"<th>J{j + 1}</th>" for j in range(len(points[0])))
        body = "".join(
            f'<tr><th scope="row">{i}</th>'
            + "".join(f'<td class="num">{_six_text(v)}</td>' for v in p) + "</tr>"
            for i, p in enumerate(points))
        rows.append(("points", "Via points (rad or m)",
                     f'<table class="mini"><thead><tr><th>#</th>{head}</tr></thead>'
                     f"<tbody>{body}</tbody></table>"))
    result = m.get("result")
    if isinstance(result, dict) and _num(result.get("wall_time")) is not None:
        rows.append(("wall_time", "Wall-clock time", f"{_fmt(_num(result['wall_time']), 3)} s"))
    skip = {*KNOWN_META, "name", "gains", "points", "result"}
    for key in sorted(k for k in m if k not in skip):
        value = m[key]
        if value in ({}, [], "", None):
            text = '<span class="dim">none</span>'
        elif isinstance(value, str) and ("\n" in value or len(value) > 160):
            text = (f"<details><summary>{_esc(value.splitlines()[0][:80])} …</summary>"
                    f"<pre>{_esc(value)}</pre></details>")
        elif isinstance(value, dict) and all(not isinstance(v, dict | list)
                                             for v in value.values()):
            text = " · ".join(f"{_esc(k)} = {_esc(_meta_text(v))}" for k, v in value.items())
        else:
            text = _esc(_meta_text(value))
        rows.append((key, key.replace("_", " ").capitalize(), text))
    return rows


def _run_table(run: RunData, summ: RunSummary) -> str:
    m = run.meta
    servo_hz, path_hz = _num(m.get("servo_hz")), _num(m.get("path_hz"))
    rtf = _num(m.get("real_time_factor"))
    rows: list[tuple[str, str, str]] = [
        ("status", "Status", _status_pill(str(m.get("status", ""))) +
         (f' <span class="reason">{_esc(m["reason"])}</span>' if m.get("reason") else "")),
        ("robot", "Robot", f"{_esc(run.spec.name)} <span class=\"dim\">arm type "
         f"{_esc(run.spec.arm_type)} · {_esc(m.get('robot_path', run.spec.path))}</span>"),
        ("controller", "Controller", f"{_esc(_controller(m))} "
         f"<span class=\"dim mono\">{_esc(m.get('controller', ''))}</span>"),
        ("backend", "Backend", _esc(m.get("backend", "—"))),
        ("servo_hz", "Servo rate",
         f"{_plain(servo_hz)} Hz <span class=\"dim\">(period {_plain(1e3 / servo_hz)} ms)"
         "</span>" if servo_hz else "—"),
        ("path_hz", "Path update rate", f"{_plain(path_hz)} Hz" if path_hz else "—"),
        ("real_time_factor", "Real-time factor",
         f"{_fmt(rtf, 3)} ×" if rtf is not None else "—"),
        ("missed_cycles", "Missed cycles", _esc(m.get("missed_cycles", "—"))),
        ("steps", "Steps", f"{_esc(m.get('steps', '—'))} <span class=\"dim\">"
         f"({run.n} recorded)</span>"),
        ("duration", "Duration", f"{_plain(summ.duration)} s"),
        ("path_end", "Path end", f"{_plain(summ.path_end)} s" if summ.path_end is not None
         else "the reference was still moving at the end"),
        ("tool_error", "Max tool position error",
         f"{_fmt(summ.max_tool_error * 1e3)} mm" if summ.max_tool_error is not None else "—"),
    ]
    rows += _extra_rows(run)
    body = "".join(f'<tr data-key="{_esc(k)}"><th scope="row">{_esc(label)}</th><td>{v}</td>'
                   "</tr>" for k, label, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def _events_table(run: RunData) -> str:
    if not run.events:
        return '<p class="none">No supervisor events: nothing was clipped, limited or stopped.</p>'
    rows = []
    decimals = max(3, math.ceil(-math.log10(run.dt))) if math.isfinite(run.dt) else 6
    for ev in run.events[:MAX_EVENT_ROWS]:
        colour = EVENT_COLOURS.get(ev.kind, "#718096")
        unit = _event_unit(ev, run)
        joint = (f'<span class="sw" style="background:{JOINT_COLOURS[ev.joint - 1]}"></span>'
                 f"J{ev.joint}" if ev.joint else '<span class="dim">—</span>')
        rows.append(
            f'<tr class="event" data-kind="{_esc(ev.kind)}">'
            f'<td class="num">{ev.t:.{decimals}f}</td><td class="num dim">{ev.k}</td>'
            f'<td><span class="kind" style="--c:{colour}">{_esc(ev.kind)}</span></td>'
            f"<td>{joint}</td>"
            f'<td class="num">{_short(ev.value)} <span class="dim">{unit}</span></td>'
            f'<td class="num">{_short(ev.limit)} <span class="dim">{unit}</span></td>'
            f'<td class="msg">{_esc(ev.message)}</td></tr>'
        )
    more = len(run.events) - MAX_EVENT_ROWS
    foot = (f'<p class="dim">… and {more} more events (all in events.json).</p>'
            if more > 0 else "")
    head = ("<tr><th>t (s)</th><th>step</th><th>kind</th><th>joint</th><th>value</th>"
            "<th>limit</th><th>message</th></tr>")
    return (f'<p class="counts">{_esc(_kind_counts(run.events))}</p>'
            f'<table class="events"><thead>{head}</thead><tbody>{"".join(rows)}</tbody>'
            f"</table>{foot}")


def _legend_html() -> str:
    items = [("torque clipped", EVENT_COLOURS["torque_clipped"]),
             ("limit or watchdog", EVENT_COLOURS["position_limit"]),
             ("controlled stop", EVENT_COLOURS["stop"]),
             ("failure", EVENT_COLOURS["failure"])]
    marks = "".join(f'<span><i style="color:{c}">▼</i> {_esc(n)}</span>' for n, c in items)
    return (f'<div class="legend">{marks}<span><i class="shade"></i> torque clipped '
            '(shaded)</span><span><i class="dots"></i> path end</span>'
            '<span><i class="band"></i> settling band</span></div>')


def _run_section(index: int, run: RunData, summ: RunSummary, ids: _SvgCounter) -> str:
    m = run.meta
    colour = RUN_COLOURS[index % len(RUN_COLOURS)]
    sub = " · ".join(x for x in (run.spec.name, _controller(m), str(m.get("backend", "")))
                     if x and x != "—")
    parts = [
        f'<section class="run" id="run-{index + 1}" data-run="{_esc(run.name)}" '
        f'style="--run:{colour}">',
        f'<h2><span class="runmark"></span>{_esc(run.name)} '
        f'{_status_pill(str(m.get("status", "")))}</h2><p class="subtitle">{_esc(sub)}</p>',
    ]
    if m.get("reason"):
        parts.append(f'<p class="reason-line">{_esc(m["reason"])}</p>')
    parts.append(_cards(run, summ))
    parts.append(f'<h3 id="run-{index + 1}-summary">Summary per joint</h3>')
    if run.n:
        parts.append(_joint_table(run, summ))
        parts.append(
            '<p class="note">Tracking error e = q<sub>ref</sub> − q over the whole run. '
            "Settling time: from the path end until |e| stays within the settling band "
            f"± max({SETTLING_FRACTION * 100:g} % of the joint's range of reference motion, "
            "1 mrad or 1 mm); “not settled”: outside the band at the last sample. "
            "max |τ| is the applied torque; clipped for: time at the limit.</p>")
    else:
        parts.append('<p class="none">No servo steps were recorded.</p>')
    if run.n:
        parts.append(f'<h3 id="run-{index + 1}-joints">Joint by joint</h3>')
        parts.append(_legend_html())
        parts.append(f'<figure class="wide">{_joint_grid(run, summ, ids.next())}</figure>')
        parts.append(f'<h3 id="run-{index + 1}-arm">Arm and tool path</h3>')
        parts.append(f'<figure class="wide">{_arm_figure(run, summ, ids.next())}'
                     f"<figcaption>Stick figure from the DH frames at {N_POSES} instants "
                     "between the start and the path end (light to dark); joint axes at the last "
                     "pose as dots in the joint colours; base frame axes x red, y green, z "
                     "blue; tool path actual (solid) and reference (dashed).</figcaption></figure>")
    parts.append(f'<h3 id="run-{index + 1}-events">Supervisor events</h3>')
    parts.append(_events_table(run))
    parts.append(f'<h3 id="run-{index + 1}-run">Run details</h3>')
    parts.append(_run_table(run, summ))
    parts.append("</section>")
    return "\n".join(parts)


def _comparison(runs: Sequence[RunData], summs: Sequence[RunSummary], ids: _SvgCounter) -> str:
    heads = "".join(
        f'<th class="runhead" style="--run:{RUN_COLOURS[i % len(RUN_COLOURS)]}" colspan="4">'
        f'<span class="runmark"></span>{_esc(r.name)}<br><span class="dim">'
        f"{_esc(_controller(r.meta))}</span></th>" for i, r in enumerate(runs))
    sub = "".join("<th>RMS |e|</th><th>max |e|</th><th>settling</th><th>peak τ</th>"
                  for _ in runs)
    rows = []
    for j in range(N_JOINTS):
        units = {_units(bool(r.prismatic[j]))[1] for r in runs}
        mixed = len(units) > 1
        unit0 = _units(bool(runs[0].prismatic[j]))[1]
        rms = [s.joints[j].rms_error for s in summs]
        mx = [s.joints[j].max_error for s in summs]
        best_rms = np.nanmin(rms) if not mixed and any(math.isfinite(x) for x in rms) else None
        best_max = np.nanmin(mx) if not mixed and any(math.isfinite(x) for x in mx) else None
        cells = []
        for r, s in zip(runs, summs, strict=True):
            js = s.joints[j]
            mu = _units(bool(r.prismatic[j]))[1]
            ex = f" {mu}" if mixed else ""
            cells.append(_td(js.rms_error, 1e3, key="rms_error", joint=j + 1, extra=ex,
                             run=r.name, cls="num best" if js.rms_error == best_rms else "num"))
            cells.append(_td(js.max_error, 1e3, key="max_error", joint=j + 1, extra=ex,
                             run=r.name, cls="num best" if js.max_error == best_max else "num"))
            cell = f'data-key="settling" data-joint="{j + 1}" data-run="{_esc(r.name)}"'
            if s.path_end is None:
                cells.append(f'<td class="num dim" {cell}>—</td>')
            elif js.settling_time is None:
                cells.append(f'<td class="num bad" {cell}>not settled</td>')
            else:
                cells.append(_td(js.settling_time, key="settling", joint=j + 1, extra=" s",
                                 run=r.name))
            cells.append(_td(js.tau_percent, key="tau_percent", joint=j + 1, extra=" %",
                             run=r.name, cls="num bad" if js.tau_percent >= 99.999 else "num")
                         if js.tau_percent is not None else
                         '<td class="num dim" data-key="tau_percent">—</td>')
        rows.append(f'<tr><th scope="row"><span class="sw" style="background:'
                    f'{JOINT_COLOURS[j]}"></span>J{j + 1} '
                    f'<span class="dim">{"" if mixed else f"({unit0})"}</span></th>'
                    + "".join(cells) + "</tr>")
    tool = "".join(
        f'<td class="num" colspan="4" data-key="tool_error">'
        f"{_fmt((s.max_tool_error or math.nan) * 1e3)} mm max tool error · "
        f"{_esc(r.meta.get('status', '—'))}</td>" for r, s in zip(runs, summs, strict=True))
    table = (f'<table class="compare"><thead><tr><th rowspan="2">Joint</th>{heads}</tr>'
             f'<tr>{sub}</tr></thead><tbody>{"".join(rows)}</tbody>'
             f'<tfoot><tr><th scope="row">Run</th>{tool}</tr></tfoot></table>')
    fig = ""
    if any(r.n for r in runs):
        fig = (f'<figure class="wide">{_compare_figure(runs, ids.next())}<figcaption>'
               f"Tracking error |e| of every run, per joint: running maximum over "
               f"{ENVELOPE_WINDOW * 1e3:g} ms, log scale.</figcaption></figure>")
    return (f'<section class="comparison" id="comparison"><h2>Comparison</h2>'
            '<p class="subtitle">Tracking error in mrad (revolute) or mm (prismatic); '
            "settling time after the path end; peak applied torque as % of the limit. "
            "Bold: the smallest error per joint.</p>"
            f"{table}{fig}</section>")


CSS = """
:root{--ink:#202124;--muted:#5f6368;--line:#e3e5e8;--bg:#f4f5f7;--card:#fff;
--ok:#188038;--warn:#b06000;--bad:#c5221f}
*{box-sizing:border-box}
html{-webkit-text-size-adjust:100%}
body{margin:0;background:var(--bg);color:var(--ink);
font:14px/1.45 "Helvetica Neue",Helvetica,Arial,"Liberation Sans",system-ui,sans-serif;
font-variant-numeric:tabular-nums}
header.top{background:#1d2330;color:#fff;padding:28px 0 22px}
.wrap{max-width:1180px;margin:0 auto;padding:0 24px}
header.top h1{margin:0;font-size:26px;font-weight:600;letter-spacing:-.01em}
header.top p{margin:6px 0 0;color:#c3c8d2;font-size:13px}
nav.toc{position:sticky;top:0;z-index:5;background:rgba(255,255,255,.94);
backdrop-filter:blur(6px);border-bottom:1px solid var(--line)}
nav.toc .wrap{display:flex;gap:4px;flex-wrap:wrap;padding-top:6px;padding-bottom:6px}
nav.toc a{color:var(--ink);text-decoration:none;padding:4px 10px;border-radius:999px;
font-size:13px}
nav.toc a:hover{background:#eef0f3}
nav.toc a .runmark{margin-right:6px}
main{padding:18px 0 40px}
section{background:var(--card);border-radius:10px;box-shadow:0 1px 2px rgba(0,0,0,.06),
0 2px 10px rgba(0,0,0,.04);padding:22px 26px 26px;margin:0 0 22px}
section.run{border-top:4px solid var(--run)}
h2{margin:0;font-size:21px;font-weight:600;display:flex;align-items:center;gap:10px}
h3{margin:26px 0 10px;font-size:15px;font-weight:600;color:#3c4043;
padding-bottom:4px;border-bottom:1px solid var(--line)}
.subtitle{margin:4px 0 0;color:var(--muted)}
.reason-line{margin:10px 0 0;padding:8px 12px;border-left:3px solid var(--warn);
background:#fef7e0;border-radius:4px;font-size:13px}
.runmark{display:inline-block;width:12px;height:12px;border-radius:3px;background:var(--run)}
.pill{display:inline-block;font-size:12px;font-weight:600;padding:2px 10px;border-radius:999px;
text-transform:uppercase;letter-spacing:.04em;vertical-align:middle}
.pill.ok{background:#e6f4ea;color:var(--ok)}.pill.warn{background:#fef7e0;color:var(--warn)}
.pill.bad{background:#fce8e6;color:var(--bad)}.pill.neutral{background:#eee;color:#555}
.cards{display:grid;grid-template-columns:repeat(auto-fit,minmax(150px,1fr));gap:12px;
margin:18px 0 4px}
.card{border:1px solid var(--line);border-top:3px solid #9aa0a6;border-radius:8px;
padding:10px 14px}
.card .label{font-size:11.5px;color:var(--muted);text-transform:uppercase;letter-spacing:.05em}
.card .value{font-size:22px;font-weight:600;margin-top:2px;white-space:nowrap}
.card .sub{font-size:12px;color:var(--muted)}
table{border-collapse:collapse;width:100%;font-size:13px}
th,td{padding:5px 10px;border-bottom:1px solid var(--line);text-align:left;
vertical-align:baseline}
thead th{font-size:12px;color:var(--muted);
font-weight:600;border-bottom:1.5px solid #c9ccd1;white-space:nowrap}
tbody tr:hover{background:#f8f9fa}
td.num{text-align:right;white-space:nowrap}
thead th:not(:first-child){text-align:right}
table.kv>tbody>tr>th{width:220px;font-weight:500;color:var(--muted)}
table.kv td,table.events td.msg{text-align:left}
table.mini{width:auto;font-size:12px;margin:2px 0}
table.mini th,table.mini td{padding:1px 10px;border-bottom:1px solid #f0f1f3}
table.mini thead th{font-weight:500}
details pre{font-size:11.5px;background:#f6f7f9;padding:8px;border-radius:4px;overflow:auto;
max-height:320px}
table.events thead th:nth-child(n+3){text-align:left}
table.events thead th:first-child{text-align:right}
table.events thead th:nth-child(5),table.events thead th:nth-child(6){text-align:right}
.dim{color:#80868b}.mono{font-family:ui-monospace,"DejaVu Sans Mono",monospace;font-size:12px}
td.bad,.bad{color:var(--bad)}
td.best{font-weight:700}
.sw{display:inline-block;width:10px;height:10px;border-radius:50%;margin-right:6px;
vertical-align:-1px}
.bar{display:inline-block;width:60px;height:7px;background:#eceef1;border-radius:4px;
margin-left:8px;vertical-align:1px;overflow:hidden}
.bar .fill{display:block;height:100%;border-radius:4px}
.fill.ok{background:#34a853}.fill.warn{background:#f9ab00}.fill.bad{background:#d93025}
.kind{display:inline-block;padding:1px 8px;border-radius:4px;font-size:12px;
color:var(--c);background:color-mix(in srgb,var(--c) 12%,white);font-weight:600}
.note{font-size:12px;color:var(--muted);margin:8px 0 0;max-width:900px}
.none{color:var(--muted);font-style:italic}
.counts{color:var(--muted);font-size:13px;margin:0 0 6px}
.reason{color:var(--muted)}
figure{margin:6px 0 0}
figure.wide svg.fig{display:block;width:100%;height:auto}
figcaption{font-size:12px;color:var(--muted);margin-top:4px}
.legend{display:flex;flex-wrap:wrap;gap:16px;font-size:12px;color:var(--muted);margin:0 0 2px}
.legend i{font-style:normal;display:inline-block;margin-right:4px}
.legend i.shade{width:14px;height:10px;background:rgba(197,48,48,.16);vertical-align:-1px}
.legend i.dots{width:0;height:12px;border-left:1.5px dotted #5f6368;vertical-align:-2px}
.legend i.band{width:16px;height:0;border-top:1.5px dotted #80868b;vertical-align:3px}
table.compare th.runhead{text-align:center;border-bottom:2px solid var(--run);
text-transform:none;font-size:13px;color:var(--ink);letter-spacing:0}
table.compare th.runhead .runmark{margin-right:6px;vertical-align:-1px}
table.compare tbody td:nth-child(4n+1){border-right:1px solid var(--line)}
table.compare tfoot td{color:var(--muted);text-align:center}
footer{color:var(--muted);font-size:12px;text-align:center;padding:0 0 30px}
@media print{nav.toc{display:none}body{background:#fff}section{box-shadow:none;
break-inside:auto}figure{break-inside:avoid}}
"""


def _generated_stamp() -> str:
    """When the report was made: now, or ``$SOURCE_DATE_EPOCH`` (UTC) when set, the
    reproducible-builds convention, so that the same runs render byte for byte alike."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH", "").strip()
    if epoch:
        try:
            when = _dt.datetime.fromtimestamp(int(epoch), tz=_dt.UTC)
        except (ValueError, OverflowError, OSError) as err:
            raise GatewayError(f"SOURCE_DATE_EPOCH = {epoch!r}: expected whole seconds since "
                               "1970-01-01 UTC") from err
        return when.strftime("%Y-%m-%d %H:%M UTC")
    return _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")


def render_report(run_dirs: list[Path], out: Path, *, title: str | None = None) -> Path:
    """Render one self-contained HTML report for one or several run directories.

    Parameters
    ----------
    run_dirs:
        Run directories (see :mod:`armcosim.gateway.record`); several are compared.
    out:
        The HTML file to write (its folder is created).
    title:
        The report's title (default: from the robot(s) and the controllers).

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    RunDirectoryError
        If a run directory is missing, incomplete or malformed (the message names
        the file); nothing is written then.
    GatewayError
        If the report cannot be written.
    """
    if not run_dirs:
        raise RunDirectoryError("no run directory given")
    runs = [load_run(Path(d)) for d in run_dirs]
    summs = [summarize(r) for r in runs]
    robots = sorted({r.spec.name for r in runs})
    if title is None:
        if len(runs) == 1:
            title = f"{runs[0].name}: {robots[0]}, {_controller(runs[0].meta)}"
        else:
            title = f"{', '.join(robots)}: " + " vs ".join(_controller(r.meta) for r in runs)
    ids = _SvgCounter()
    body = "\n".join(_sections(runs, summs, ids))
    nav_items = ['<a href="#comparison">Comparison</a>'] if len(runs) > 1 else []
    nav_items += [f'<a href="#run-{i + 1}" style="--run:{RUN_COLOURS[i % len(RUN_COLOURS)]}">'
                  f'<span class="runmark"></span>{_esc(r.name)}</a>' for i, r in enumerate(runs)]
    stamp = _generated_stamp()
    subtitle = (f"{len(runs)} run{'s' if len(runs) > 1 else ''} · "
                + " · ".join(f"{_esc(r.name)} ({_esc(r.meta.get('status', '—'))})"
                             for r in runs))
    doc = (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<meta name=\"generator\" content=\"armcosim report\"><title>{_esc(title)}</title>"
        f"<style>{CSS}</style></head><body>"
        f'<header class="top"><div class="wrap"><h1>{_esc(title)}</h1><p>{subtitle}</p>'
        "</div></header>"
        f'<nav class="toc"><div class="wrap">{"".join(nav_items)}</div></nav>'
        f'<main><div class="wrap">{body}</div></main>'
        f"<footer>armcosim report · generated {_esc(stamp)} · SI units throughout</footer>"
        "</body></html>\n"
    )
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(doc, encoding="utf-8")
    except OSError as err:
        raise GatewayError(f"{out}: cannot write the report: {err}") from err
    return out


def _sections(runs: Sequence[RunData], summs: Sequence[RunSummary],
              ids: _SvgCounter) -> Iterator[str]:
    if len(runs) > 1:
        yield _comparison(runs, summs, ids)
    for i, (run, summ) in enumerate(zip(runs, summs, strict=True)):
        yield _run_section(i, run, summ, ids)
