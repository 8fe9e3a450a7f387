"""The report's HTML: one self-contained file for one or several runs."""

from __future__ import annotations

import datetime as _dt
import html
import json
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armcosim.models.robot import N_JOINTS

from ..errors import GatewayError
from ..record import RunDirectoryError
from .data import (
    RunData,
    RunEvent,
    RunSummary,
    _num,
    load_run,
)
from .figures import (
    FIGURE_FORMATS,
    _SvgCounter,
    _units,
    arm_figure,
    compare_figure,
    inline_svg,
    joint_figure,
    write_figures,
)
from .metrics import (
    summarize,
)
from .style import (
    CONTROLLER_NAMES,
    ENVELOPE_WINDOW,
    EVENT_COLOURS,
    JOINT_COLOURS,
    KNOWN_META,
    MAX_EVENT_ROWS,
    N_POSES,
    RUN_COLOURS,
    SETTLING_FRACTION,
    _fmt,
)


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
        joints = inline_svg(joint_figure(run, summ), ids.next())
        parts.append(f'<figure class="wide">{joints}</figure>')
        parts.append(f'<h3 id="run-{index + 1}-arm">Arm and tool path</h3>')
        parts.append(f'<figure class="wide">{inline_svg(arm_figure(run, summ), ids.next())}'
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
        fig = (f'<figure class="wide">{inline_svg(compare_figure(runs), ids.next())}<figcaption>'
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


def render_report(run_dirs: list[Path], out: Path, *, title: str | None = None,
                  figures: str | None = None) -> Path:
    """Render one self-contained HTML report for one or several run directories.

    Parameters
    ----------
    run_dirs:
        Run directories (see :mod:`armcosim.gateway.record`); several are compared.
    out:
        The HTML file to write (its folder is created).
    title:
        The report's title (default: from the robot(s) and the controllers).
    figures:
        Also save every figure in this format (``"png"``, ``"svg"`` or ``"pdf"``) with a
        CSV of every plotted series, in :func:`figures_dir` (see
        :func:`~armcosim.gateway.report.figures.write_figures`).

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
    if figures is not None and figures not in FIGURE_FORMATS:
        raise GatewayError(f"figures = {figures!r}: expected one of "
                           f"{', '.join(FIGURE_FORMATS)}")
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
        if figures is not None:
            write_figures(runs, summs, figures_dir(out), figures)
    except OSError as err:
        raise GatewayError(f"{out}: cannot write the report: {err}") from err
    return out


def figures_dir(out: Path) -> Path:
    """Where ``render_report(..., figures=FMT)`` writes the figure files and CSVs:
    ``<out without .html>_figures/`` beside the HTML."""
    return out.with_name(f"{out.stem}_figures")


def _sections(runs: Sequence[RunData], summs: Sequence[RunSummary],
              ids: _SvgCounter) -> Iterator[str]:
    if len(runs) > 1:
        yield _comparison(runs, summs, ids)
    for i, (run, summ) in enumerate(zip(runs, summs, strict=True)):
        yield _run_section(i, run, summ, ids)
