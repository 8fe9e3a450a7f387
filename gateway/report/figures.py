"""The report's figures, each a Matplotlib ``Figure`` usable on its own: inline SVG in the
HTML, or PNG, SVG and PDF files with a CSV of every plotted series (:func:`write_figures`)."""

from __future__ import annotations

import html
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from armcosim.models.arm import cached_arm
from armcosim.models.robot import N_JOINTS, RobotSpec

from ..errors import GatewayError
from .data import (
    RunData,
    RunEvent,
    RunSummary,
)
from .style import (
    _MPL_STYLE,
    ENVELOPE_WINDOW,
    EVENT_COLOURS,
    JOINT_COLOURS,
    LIMIT_COLOUR,
    MAX_EVENT_ROWS,
    MAX_PLOT_POINTS,
    N_POSES,
    REF_COLOUR,
    RUN_COLOURS,
    SEVERE_EVENTS,
    TOOL_COLOUR,
    _fmt,
)


def arm_points(spec: RobotSpec, q: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                 NDArray[np.float64]]:
    """Stick-figure points of the arm from its generated frames (``Arm.frames``), world frame.

    Parameters
    ----------
    spec:
        The robot.
    q:
        Joint positions (n, 6), rad or m.

    Returns
    -------
    points:
        (n, 14, 3) m: the base frame origin, then per joint the foot of the common
        normal on axis z_{i-1} (the point Rz(θ)·Tz(d) reaches) and the origin of frame
        i, then the tool point.
    tool:
        (n, 4, 4) tool poses, ``Arm.fkine(q)``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if q.shape[0] == 0:
        return np.zeros((0, 14, 3)), np.zeros((0, 4, 4))
    return stick_figure(cached_arm(spec).frames(q).reshape(-1, 8, 4, 4))


def stick_figure(frames: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                       NDArray[np.float64]]:
    """:func:`arm_points` of frames (n, 8, 4, 4) (``Arm.frames``): geometry only.

    Frame i's origin seen from frame i-1 is (a cos θ, a sin θ, d): its component
    along z_{i-1} is d, so the foot of the common normal is found without the DH table.
    """
    origins = frames[:, :, :3, 3]
    z = frames[:, :7, :3, 2]
    along = np.einsum("nij,nij->ni", origins[:, 1:7] - origins[:, :6], z[:, :6])
    feet = origins[:, :6] + along[:, :, None] * z[:, :6]
    pts = [origins[:, 0]]
    for i in range(6):
        pts += [feet[:, i], origins[:, i + 1]]
    pts.append(origins[:, 7])
    return np.stack(pts, axis=1), frames[:, 7].copy()


_ID = re.compile(r'\bid="([^"]+)"')


class _SvgCounter:
    def __init__(self) -> None:
        self.n = 0

    def next(self) -> str:
        self.n += 1
        return f"f{self.n}"


@dataclass(frozen=True)
class ReportFigure:
    """One figure of the report.

    Attributes
    ----------
    name:
        File stem: ``"joints"``, ``"arm"`` or ``"comparison"``.
    label:
        What it shows (the SVG's accessible name in the HTML).
    figure:
        The Matplotlib ``Figure`` (no pyplot state; save it with :func:`save_figure`).
    tables:
        Every plotted series: table name → columns of equal length (units in the
        docstring of the function that made it).
    """

    name: str
    label: str
    figure: Any
    tables: dict[str, dict[str, NDArray[np.float64]]]


FIGURE_FORMATS = ("png", "svg", "pdf")
"""What :func:`write_figures` saves (``armcosim report --format``)."""


def _file_part(name: str) -> str:
    """A run name as a file-name part: letters, digits, ``-`` and ``_`` only."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "run"


def inline_svg(fig: ReportFigure, prefix: str) -> str:
    """The figure as inline SVG for the HTML (ids prefixed with ``prefix``)."""
    with _style():  # svg.* settings are read when saving
        return _svg(fig.figure, prefix, fig.label)


def save_figure(fig: ReportFigure, path: Path, fmt: str) -> Path:
    """Save ``fig`` as ``fmt`` (one of :data:`FIGURE_FORMATS`) at ``path``.

    Raises
    ------
    GatewayError
        For another format.
    """
    if fmt not in FIGURE_FORMATS:
        raise GatewayError(f"format = {fmt!r}: expected one of {', '.join(FIGURE_FORMATS)}")
    meta: dict[str, Any] = {"png": {"Software": None}, "svg": {"Date": None},
                            "pdf": {"CreationDate": None, "ModDate": None}}[fmt]
    with _style():
        fig.figure.savefig(path, format=fmt, metadata=meta, dpi=150 if fmt == "png" else None)
    return path


def write_table(columns: dict[str, NDArray[np.float64]], path: Path) -> Path:
    """One CSV: a header of column names, then rows of numbers with 17 significant
    digits (round-trip exact); NaN as an empty field."""
    names = list(columns)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    with path.open("w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(names) + "\n")
        for row in data:
            fh.write(",".join("" if math.isnan(x) else f"{x:.17g}" for x in row) + "\n")
    return path


def run_figures(run: RunData, summ: RunSummary) -> list[ReportFigure]:
    """The figures of one run's section, in the report's order."""
    if not run.n:
        return []
    return [joint_figure(run, summ), arm_figure(run, summ)]


def write_figures(runs: Sequence[RunData], summs: Sequence[RunSummary], out_dir: Path,
                  fmt: str) -> list[Path]:
    """Save every figure of the report as ``fmt`` and every plotted series as CSV.

    Files in ``out_dir`` (created): ``run<i>_<name>_<figure>.<fmt>`` and
    ``run<i>_<name>_<figure>_<table>.csv`` per run, and with several runs
    ``comparison.<fmt>`` with ``comparison_run<i>_<name>.csv``. Returns the paths.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def emit(fig: ReportFigure, stem: str) -> None:
        written.append(save_figure(fig, out_dir / f"{stem}.{fmt}", fmt))
        for table, columns in fig.tables.items():
            written.append(write_table(columns, out_dir / f"{stem}_{table}.csv"))

    if len(runs) > 1:
        emit(compare_figure(runs), "comparison")
    for i, (run, summ) in enumerate(zip(runs, summs, strict=True)):
        for fig in run_figures(run, summ):
            emit(fig, f"run{i + 1}_{_file_part(run.name)}_{fig.name}")
    return written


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


def joint_figure(run: RunData, summ: RunSummary) -> ReportFigure:
    """6 rows (joints) × 3 columns: position vs reference, |e| (log), torque vs limit.

    Its table ``series`` has every plotted trace at full resolution (the figure draws
    a min/max envelope of long ones): t (s), then per joint q, q_ref (rad or m),
    abs_e (rad or m), tau and tau_requested (N·m or N).
    """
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
    series: dict[str, NDArray[np.float64]] = {"t": run.t}
    for i in range(N_JOINTS):
        j = i + 1
        series |= {f"q_{j}": run.q[:, i], f"q_ref_{j}": run.q_ref[:, i],
                   f"abs_e_{j}": np.abs(run.e[:, i]), f"tau_{j}": run.tau[:, i],
                   f"tau_requested_{j}": run.tau_raw[:, i]}
    return ReportFigure("joints", f"{run.name}: joint positions, tracking errors and torques",
                        fig, {"series": series})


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


def arm_figure(run: RunData, summ: RunSummary) -> ReportFigure:
    """3-D stick figure at several instants with the tool path, plus top and side views.

    Tables: ``tool`` (t in s, the tool position and its reference in m, |Δp| in mm) and
    ``poses`` (per drawn instant, the 14 stick-figure points of :func:`arm_points`, m).
    """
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
    tool_table = {"t": run.t, "x": tool[:, 0], "y": tool[:, 1], "z": tool[:, 2],
                  "x_ref": tool_ref[:, 0], "y_ref": tool_ref[:, 1], "z_ref": tool_ref[:, 2],
                  "dp_mm": err * 1e3}
    n_points = pts.shape[1]
    poses = {"t": np.repeat(t[picks], n_points),
             "point": np.tile(np.arange(n_points, dtype=float), len(picks)),
             "x": pts[picks, :, 0].ravel(), "y": pts[picks, :, 1].ravel(),
             "z": pts[picks, :, 2].ravel()}
    return ReportFigure("arm", f"{run.name}: the arm at {len(picks)} instants with the tool path",
                        fig, {"tool": tool_table, "poses": poses})


def compare_figure(runs: Sequence[RunData]) -> ReportFigure:
    """|e| per joint, one line per run, log scale, 2 × 3 small multiples.

    One table per run (named after its position and name): t (s) and per joint the
    running maximum of |e| over ENVELOPE_WINDOW that is drawn (rad or m).
    """
    tables: dict[str, dict[str, NDArray[np.float64]]] = {}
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
                tables.setdefault(f"run{r_i + 1}_{_file_part(run.name)}",
                                  {"t": run.t})[f"abs_e_max_{i + 1}"] = env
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
    return ReportFigure("comparison", "tracking error of every run, per joint", fig, tables)
