"""Global sensitivity analysis of a campaign's metrics (SALib): which inputs matter, how much.

``[analysis] sensitivity = "sobol"`` (design ``saltelli``): for every metric ``Y``
and input ``X_i``, the first-order index ``S1_i = V(E[Y | X_i]) / V(Y)`` (the share
of the variance ``X_i`` explains alone) and the total index ``ST_i = E[V(Y | X_~i)] /
V(Y)`` (with every interaction it takes part in), by Saltelli's and Jansen's
estimators (``SALib.analyze.sobol``), each with a bootstrap confidence interval of
level ``conf_level`` (``*_conf``: the half-width). An input the metric cannot
depend on has both indices within their interval of zero.

``[analysis] sensitivity = "morris"`` (design ``morris``): elementary effects
``EE_i = (Y(u + Δ e_i) − Y(u)) / Δ`` along each trajectory (``SALib.analyze.morris``)
on the probability scale of each input (``u`` from 0 at the lowest level to 1 at
the highest, so inputs of different units compare): ``mu_star`` (mean of |EE|, the
importance, with ``mu_star_conf``), ``mu`` (mean, its sign) and ``sigma`` (spread:
nonlinearity or interactions).

Every reproducible metric is analysed (``metrics.reproducible_columns()``); one that is
constant over the campaign, or not finite in every run (a failed run, a settling time
that never came), is listed with the reason instead. The analysis needs every run of
the design: an incomplete campaign (interrupted) has none.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from .metrics import reproducible_columns
from .spec import Campaign


def _problem(campaign: Campaign) -> dict[str, Any]:
    d = len(campaign.parameters)
    return {"num_vars": d, "names": [p.key for p in campaign.parameters],
            "bounds": [[0.0, 1.0]] * d}


def analyse(campaign: Campaign, rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The indices of every metric as JSON data (``sensitivity.json``); None without analysis.

    ``rows`` are the results in run order (``results.build_rows``).
    """
    a = campaign.analysis
    if a is None:
        return None
    out: dict[str, Any] = {
        "method": a.method, "design": campaign.method, "conf_level": a.conf_level,
        "resamples": a.resamples, "seed": campaign.seed, "runs": len(campaign.runs),
        "parameters": [p.key for p in campaign.parameters], "metrics": {}, "skipped": {},
    }
    if len(rows) != len(campaign.runs):
        out["incomplete"] = f"{len(rows)} of {len(campaign.runs)} runs have results"
        return out
    problem = _problem(campaign)
    for metric in reproducible_columns():
        y = np.array([float(r[metric]) for r in rows])
        bad = int(np.count_nonzero(~np.isfinite(y)))
        if bad:
            out["skipped"][metric] = f"not finite in {bad} of {y.size} runs"
            continue
        if float(np.ptp(y)) <= 1e-12 * max(1.0, float(np.max(np.abs(y)))):
            out["skipped"][metric] = "constant over the campaign"
            continue
        out["metrics"][metric] = _indices(campaign, problem, y)
    return out


def _indices(campaign: Campaign, problem: dict[str, Any], y: np.ndarray) -> dict[str, list[float]]:
    a = campaign.analysis
    assert a is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # SALib's notes on sample sizes go to the log
        if a.method == "sobol":
            from SALib.analyze import sobol

            res = sobol.analyze(problem, y, calc_second_order=False,
                                num_resamples=a.resamples, conf_level=a.conf_level,
                                seed=campaign.seed)
            keys = ("S1", "S1_conf", "ST", "ST_conf")
        else:
            from SALib.analyze import morris

            levels = campaign.levels
            # back from the strata centres to the grid 0 … 1 SALib's effects are taken on
            x = (campaign.design.u * levels - 0.5) / (levels - 1)
            res = morris.analyze(problem, x, y, num_resamples=a.resamples,
                                 conf_level=a.conf_level, num_levels=levels,
                                 seed=campaign.seed)
            keys = ("mu", "mu_star", "sigma", "mu_star_conf")
    return {k: [float(v) for v in np.asarray(res[k], dtype=float)] for k in keys}


def main_metrics(result: dict[str, Any], criteria: list[str]) -> list[str]:
    """The metrics the report shows: the criteria's, then the whole-arm ones analysed."""
    shown = [m for m in criteria if m in result["metrics"]]
    shown += [m for m in result["metrics"] if "[" not in m and m not in shown]
    return shown


def importance(result: dict[str, Any], metric: str) -> list[float]:
    """Per input, the index the bar chart shows: ``ST`` (sobol) or ``mu_star`` (morris)."""
    entry = result["metrics"][metric]
    values = entry["ST"] if result["method"] == "sobol" else entry["mu_star"]
    return [v if math.isfinite(v) else 0.0 for v in values]
