"""The campaign's HTML summary: one self-contained file (inline CSS, PNG plots as data URIs).

Contents: pass / fail / error counts, each criterion with how many runs broke it,
one figure per criterion metric (or, without criteria, the main tracking and
torque metrics) plotted against every numeric varied input with passing runs
green and failing ones red and the bound as a dashed line, with ``[analysis]`` the
sensitivity indices (a table and a bar chart per metric), and the worst runs
(errors first, then by how far they are from passing).
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path
from typing import Any

from .metrics import Criterion
from .spec import Campaign

MAX_PLOT_PARAMS = 6
MAX_SENSITIVITY_PLOTS = 6
WORST = 15


def severity(row: dict[str, Any],
             criteria: tuple[Criterion, ...]) -> tuple[int, int, float]:
    """Sort key of "worst first" (descending): errors, then failures, each by how far off.

    Within a verdict: the number of broken criteria, then the largest finite ratio of
    a metric to its bound (``Criterion.severity``); ``max_error`` without criteria.
    """
    rank = {"error": 2, "fail": 1}.get(row["verdict"], 0)
    if rank == 2:
        return rank, 0, math.inf
    if not criteria:
        s = row.get("max_error", math.nan)
        return rank, 0, (math.inf if math.isnan(s) else s)
    ratios = [c.severity(row) for c in criteria]
    broken = sum(not c.holds(row) for c in criteria)
    finite = [r for r in ratios if math.isfinite(r)]
    return rank, broken, max(finite) if finite else math.inf


def _figure(campaign: Campaign, rows: list[dict[str, Any]], metric: str,
            bound: Criterion | None) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    params = [p for p in campaign.parameters
              if all(isinstance(r[f"input.{p.key}"], float) for r in rows)][:MAX_PLOT_PARAMS]
    if not params:
        return ""
    fig, axes = plt.subplots(1, len(params), figsize=(3.2 * len(params), 2.8), squeeze=False,
                             sharey=True)
    ys = [r[metric] for r in rows]
    finite = [y for y in ys if math.isfinite(y)]
    log = bool(finite) and min(finite) > 0 and max(finite) / min(finite) > 100
    for ax, p in zip(axes[0], params, strict=True):
        for verdict, colour in (("pass", "#2e7d32"), ("fail", "#c62828")):
            xs = [r[f"input.{p.key}"] for r in rows if r["verdict"] == verdict]
            yv = [r[metric] for r in rows if r["verdict"] == verdict]
            ax.scatter(xs, yv, s=12, c=colour, label=verdict, alpha=0.8, linewidths=0)
        if bound is not None and finite:
            lo, hi = min(finite), max(finite)
            span = max(hi - lo, abs(hi), 1e-300)
            if lo - 0.5 * span <= bound.bound <= hi + 0.5 * span:
                ax.axhline(bound.bound, color="#555555", linestyle="--", linewidth=1)
            else:  # a line far off would squash the points: name the bound instead
                ax.set_title(f"bound {bound}: off scale", fontsize=7, color="#555555")
        ax.set_xlabel(p.key, fontsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
        ax.tick_params(labelsize=7)
        if log:
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(metric, fontsize=8)
    axes[0][-1].legend(fontsize=7, loc="best")
    return _png_img(fig, f"{metric} against the inputs")


def _png_img(fig: Any, alt: str) -> str:
    """``fig`` laid out, closed and inlined as an ``<img>`` (PNG, 90 dpi) with ``alt``."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _sensitivity_figure(result: dict[str, Any], metrics: list[str]) -> str:
    """Bars per input and metric: S1 and ST (sobol) or mu_star (morris), with intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = result["parameters"]
    shown = metrics[:MAX_SENSITIVITY_PLOTS]
    fig, axes = plt.subplots(1, len(shown), figsize=(3.0 * len(shown), 0.45 * len(names) + 1.4),
                             squeeze=False, sharey=True)
    y = np.arange(len(names))
    for ax, metric in zip(axes[0], shown, strict=True):
        entry = result["metrics"][metric]
        if result["method"] == "sobol":
            h = 0.38
            ax.barh(y - h / 2, entry["S1"], h, xerr=entry["S1_conf"], color="#1565c0",
                    label="first order S1", capsize=2)
            ax.barh(y + h / 2, entry["ST"], h, xerr=entry["ST_conf"], color="#ef6c00",
                    label="total ST", capsize=2)
            ax.axvline(0.0, color="#555555", linewidth=0.8)
        else:
            ax.barh(y, entry["mu_star"], 0.6, xerr=entry["mu_star_conf"], color="#1565c0",
                    label="mu* (mean |EE|)", capsize=2)
        ax.set_title(metric, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, axis="x", alpha=0.3)
    axes[0][0].set_yticks(y, names, fontsize=7)
    axes[0][0].invert_yaxis()
    axes[0][-1].legend(fontsize=6, loc="lower right")
    return _png_img(fig, "sensitivity indices per input")


def _sensitivity_section(result: dict[str, Any], campaign: Campaign) -> list[str]:
    from .sensitivity import main_metrics

    e = html.escape
    sobol = result["method"] == "sobol"
    level = f"{100 * result['conf_level']:g} %"
    parts = [f"<h2>Sensitivity ({'Sobol indices' if sobol else 'Morris elementary effects'})"
             "</h2>"]
    if "incomplete" in result:
        return [*parts, f"<p>Not analysed: {e(result['incomplete'])}.</p>"]
    metrics = main_metrics(result, [c.metric for c in campaign.criteria])
    parts.append(f"<p>{result['runs']} runs ({e(result['design'])} design), ± the "
                 f"{level} bootstrap interval ({result['resamples']} resamples); every "
                 "metric's indices are in <code>sensitivity.json</code>."
                 + (" An input whose indices are within their interval of zero does not "
                    "matter to the metric." if sobol else
                    " mu* is the mean |change of the metric| per unit of the input's "
                    "probability scale.") + "</p>")
    if metrics:
        parts.append(_sensitivity_figure(result, metrics))
        cols = ("S1", "ST") if sobol else ("mu*", "mu", "sigma")
        parts.append("<table><tr><th class='l'>metric</th><th class='l'>input</th>"
                     + "".join(f"<th>{c}</th>" for c in cols) + "</tr>")
        for metric in metrics:
            entry = result["metrics"][metric]
            for i, name in enumerate(result["parameters"]):
                if sobol:
                    cells = [f"{entry['S1'][i]:.3f} ± {entry['S1_conf'][i]:.3f}",
                             f"{entry['ST'][i]:.3f} ± {entry['ST_conf'][i]:.3f}"]
                else:
                    cells = [f"{entry['mu_star'][i]:.4g} ± {entry['mu_star_conf'][i]:.2g}",
                             f"{entry['mu'][i]:.4g}", f"{entry['sigma'][i]:.4g}"]
                first = f"<td class='l' rowspan='{len(result['parameters'])}'><code>" \
                    f"{e(metric)}</code></td>" if i == 0 else ""
                parts.append(f"<tr>{first}<td class='l'>{e(name)}</td>"
                             + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        parts.append("</table>")
    skipped = {m: why for m, why in result["skipped"].items() if "[" not in m}
    if skipped:
        parts.append("<p>Not analysed: " + "; ".join(
            f"<code>{e(m)}</code> ({e(why)})" for m, why in skipped.items()) + ".</p>")
    return parts


def _cluster_note(ex: dict[str, Any]) -> str:
    """``" (1 worker lost, 4 runs retried; 2 runs timed out)"``, or ``""``."""
    notes = []
    if ex.get("lost_workers"):
        notes.append(f"{ex['lost_workers']} worker(s) lost, {ex.get('retried_runs', 0)} "
                     "run(s) retried")
    if ex.get("timeouts"):
        notes.append(f"{ex['timeouts']} run(s) timed out")
    return f" ({'; '.join(notes)})" if notes else ""


def write_html(path: Path, campaign: Campaign, rows: list[dict[str, Any]], *,
               wall_time: float, execution: dict[str, Any] | None = None,
               sensitivity: dict[str, Any] | None = None) -> Path:
    """Write the summary page; returns its path."""
    e = html.escape
    ex = execution or {}
    counts = {v: sum(r["verdict"] == v for r in rows) for v in ("pass", "fail", "error")}
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>armcosim sweep {e(campaign.name)}</title><style>",
        "body{font-family:system-ui,sans-serif;margin:2em;color:#222}"
        "table{border-collapse:collapse;margin:1em 0;font-size:13px}"
        "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}"
        "th{background:#f3f3f3}td.l,th.l{text-align:left}"
        ".pass{color:#2e7d32;font-weight:bold}.fail{color:#c62828;font-weight:bold}"
        ".error{color:#6a1b9a;font-weight:bold}img{max-width:100%;margin:0.5em 0}"
        "</style></head><body>",
        f"<h1>Sweep <code>{e(campaign.name)}</code></h1>",
        f"<p>{len(rows)} runs ({e(campaign.method)}"
        + (f", seed {campaign.seed}" if campaign.method != "grid" else "")
        + (f", centred discrepancy {campaign.discrepancy:.3g}"
           if campaign.discrepancy is not None else "")
        + f"), {sum(r['duration'] for r in rows):.1f} s of run time on "
        f"{ex.get('workers', 1)} worker(s)" + _cluster_note(ex)
        + f", {wall_time:.1f} s for this invocation; controller model: "
        f"{e(campaign.controller_model)}"
        + (f"; source: <code>{e(campaign.source)}</code>" if campaign.source else "") + "</p>",
        "<table><tr><th class='l'>verdict</th><th>runs</th></tr>",
        *(f"<tr><td class='l {v}'>{v}</td><td>{n}</td></tr>" for v, n in counts.items()),
        "</table>",
    ]
    if campaign.criteria:
        parts.append("<h2>Criteria</h2><table><tr><th class='l'>criterion</th>"
                     "<th>runs breaking it</th><th>worst value</th></tr>")
        for c in campaign.criteria:
            broken = [r for r in rows if r["verdict"] != "error" and not c.holds(r)]
            vals = [r[c.metric] for r in rows if r["verdict"] != "error"]
            worst = (max(vals) if c.op == "<=" else min(vals)) if vals else math.nan
            parts.append(f"<tr><td class='l'><code>{e(str(c))}</code></td><td>{len(broken)}</td>"
                         f"<td>{_cell(worst)}</td></tr>")
        parts.append("</table>")
    parts.append("<h2>Metrics against the inputs</h2>")
    plotted: list[tuple[str, Criterion | None]] = [(c.metric, c) for c in campaign.criteria]
    plotted = plotted or [(m, None) for m in ("max_error", "rms_error", "max_torque")]
    ok_rows = [r for r in rows if r["verdict"] != "error"]
    done: set[str] = set()
    for metric, crit in plotted:
        if metric in done:
            continue
        done.add(metric)
        img = _figure(campaign, ok_rows, metric, crit) if ok_rows else ""
        if img:
            parts.append(f"<h3><code>{e(metric)}</code></h3>{img}")
    if not campaign.parameters:
        parts.append("<p>No varied inputs.</p>")
    if sensitivity is not None:
        parts.extend(_sensitivity_section(sensitivity, campaign))
    worst = sorted(rows, key=lambda r: severity(r, campaign.criteria), reverse=True)[:WORST]
    metric_cols = list(dict.fromkeys([c.metric for c in campaign.criteria]
                                     or ["max_error", "rms_error", "max_torque"]))
    parts.append("<h2>Worst runs</h2><table><tr><th class='l'>run</th><th class='l'>verdict"
                 "</th>" + "".join(f"<th>{e(p.key)}</th>" for p in campaign.parameters)
                 + "".join(f"<th>{e(m)}</th>" for m in metric_cols)
                 + "<th class='l'>why</th></tr>")
    for r in worst:
        parts.append(
            f"<tr><td class='l'>{e(r['name'])}</td><td class='l {r['verdict']}'>{r['verdict']}"
            "</td>" + "".join(f"<td>{_cell(r[f'input.{p.key}'])}</td>"
                              for p in campaign.parameters)
            + "".join(f"<td>{_cell(r[m])}</td>" for m in metric_cols)
            + f"<td class='l'>{e(r['message'])}</td></tr>")
    parts.append("</table></body></html>")
    tmp = path.with_suffix(".html.tmp")
    tmp.write_text("\n".join(parts), encoding="utf-8")
    tmp.replace(path)
    return path
