"""Co-simulation campaigns: many closed-loop runs of one base configuration on Dask.

``armcosim sweep --config SWEEP.toml`` in Python::

    from armcosim.gateway.campaign import load_campaign, run_campaign
    campaign = load_campaign(Path("SWEEP.toml"))   # validated, every run expanded
    summary = run_campaign(campaign, workers=2)    # LocalCluster on 127.0.0.1
    summary.dataset                                # results.parquet, one row per run

``spec`` (the SWEEP.toml format), ``sampling`` (designs from scipy.stats.qmc and
SALib, distributions from scipy.stats), ``metrics`` (what is measured, criteria),
``runner`` (one run on a worker, with a reused backend and a wall-clock limit),
``executor`` (Dask, resumption, lost workers), ``sensitivity`` (Sobol indices and
Morris effects with SALib), ``results`` and ``report`` (Parquet, JUnit XML, HTML).
"""

from __future__ import annotations

from .executor import CampaignExecutionError, CampaignSummary, run_campaign, start_local_cluster
from .metrics import METRICS, Criterion, compute_metrics, metric_columns, reproducible_columns
from .runner import RunRecord, WorkerCache, execute, run_chunk
from .sampling import Parameter
from .spec import Campaign, RunSpec, load_campaign, parse_campaign

__all__ = [
    "METRICS", "Campaign", "CampaignExecutionError", "CampaignSummary", "Criterion",
    "Parameter", "RunRecord", "RunSpec", "WorkerCache", "compute_metrics", "execute",
    "load_campaign", "metric_columns", "parse_campaign", "reproducible_columns", "run_campaign",
    "run_chunk", "start_local_cluster",
]
