"""What a campaign measures of each run, and the pass/fail criteria on it.

Notation: the run records servo samples ``k = 0 … n-1`` at ``t_k = k·dt``; the
tracking error is ``e_j(k) = q_ref_j(t_k) − q_j(t_k)`` (rad for a revolute joint,
m for a prismatic one), ``tau_j(k)`` the commanded (saturated) torque (N·m or N),
``qd_j(k)`` the measured joint velocity (rad/s or m/s), ``t_end`` the time the
reference path ends. A per-joint metric is named with the
joint number, ``max_error[6]`` (joints count from 1, as in the FMU); its name
without a joint is the maximum over the six joints.

=====================  ===========================================================
``max_error``          max_k |e_j(k)|, rad or m
``rms_error``          sqrt(mean_k e_j(k)²), rad or m
``final_error``        |e_j(n−1)|: the error at the last sample, rad or m
``max_torque``         max_k |tau_j(k)|, N·m or N
``torque_ratio``       max_k |tau_j(k)| / tau_max_j (``limits.tau_max``), 1
``energy``             mechanical work done by the drives, J: per joint
                       ∫ |tau_j·qd_j| dt, for the arm ∫ |tau·qd| dt (the absolute
                       value of the total power, not a maximum over the joints),
                       with the torque held over each servo step:
                       Σ_k |P(k)|·dt
``settling_time``      the shortest time after ``t_end`` from which on every joint
                       stays within ``settling_band`` (``[metrics]``, default
                       1e-3 rad or m) to the end of the run, s; 0 if it never left
                       the band after ``t_end``, inf if it is outside at the end,
                       NaN if the run did not complete or ended before ``t_end``
``saturation``         the fraction of samples with at least one torque clipped, 1
``steps``              the number of servo steps run
``sim_time``           simulated time, s
``wall_time``          wall-clock time of the control loop, s (not reproducible)
``real_time_factor``   sim_time / wall_time (not reproducible)
=====================  ===========================================================

A criterion is ``metric <= bound`` (``metric = bound`` or ``metric = {max = bound}``
in ``[criteria]``) or ``metric >= bound`` (``{min = bound}``). A NaN metric fails
every criterion on it.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS

from ..errors import ConfigError


@dataclass(frozen=True)
class MetricInfo:
    """A metric: unit, whether it exists per joint, whether it is reproducible."""

    unit: str
    per_joint: bool
    reproducible: bool
    text: str
    whole: str = "max"  # how the arm's value comes from the joints': "max", or its own


METRICS: dict[str, MetricInfo] = {
    "max_error": MetricInfo("rad or m", True, True, "largest |q_ref - q|"),
    "rms_error": MetricInfo("rad or m", True, True, "RMS of q_ref - q"),
    "final_error": MetricInfo("rad or m", True, True, "|q_ref - q| at the last sample"),
    "max_torque": MetricInfo("N·m or N", True, True, "largest commanded |tau|"),
    "torque_ratio": MetricInfo("1", True, True, "largest |tau| / limits.tau_max"),
    "energy": MetricInfo("J", True, True, "mechanical work of the drives, ∫ |tau·qd| dt",
                         whole="∫ |Σ_j tau_j·qd_j| dt"),
    "settling_time": MetricInfo("s", False, True,
                                "time after the path end until the error stays in the band"),
    "saturation": MetricInfo("1", False, True, "fraction of samples with a clipped torque"),
    "steps": MetricInfo("1", False, True, "servo steps run"),
    "sim_time": MetricInfo("s", False, True, "simulated time"),
    "wall_time": MetricInfo("s", False, False, "wall-clock time of the control loop"),
    "real_time_factor": MetricInfo("1", False, False, "simulated s per wall-clock s"),
}

DEFAULT_SETTLING_BAND = 1e-3  # rad or m

_NAME = re.compile(r"^([a-z_]+)(?:\[(\d+)\])?$")


def metric_columns() -> list[str]:
    """Every metric column of a results row, in order: ``max_error``, ``max_error[1]`` …"""
    out: list[str] = []
    for name, info in METRICS.items():
        out.append(name)
        if info.per_joint:
            out.extend(f"{name}[{j}]" for j in range(1, N_JOINTS + 1))
    return out


def reproducible_columns() -> list[str]:
    """The metric columns that a rerun of the same inputs reproduces bit for bit."""
    return [c for c in metric_columns() if METRICS[c.split("[")[0]].reproducible]


def check_metric_name(where: str, name: str) -> None:
    """Raise ``ConfigError`` (naming ``where``) unless ``name`` is a metric column."""
    m = _NAME.match(name)
    base = m.group(1) if m else name
    if m is None or base not in METRICS:
        raise ConfigError(f"{where}: unknown metric {name!r} (expected one of "
                          f"{', '.join(METRICS)}; per joint: max_error[1] … max_error[6])")
    if m.group(2) is not None:
        j = int(m.group(2))
        if not METRICS[base].per_joint:
            raise ConfigError(f"{where}: {base!r} is not a per-joint metric")
        if not 1 <= j <= N_JOINTS:
            raise ConfigError(f"{where}: joint {j} of {name!r} is outside 1..{N_JOINTS}")


def compute_metrics(
    *,
    t: NDArray[np.float64],
    e: NDArray[np.float64],
    tau: NDArray[np.float64],
    qd: NDArray[np.float64],
    saturated: NDArray[Any],
    tau_max: tuple[float, ...],
    t_end: float,
    completed: bool,
    dt: float,
    wall_time: float,
    settling_band: float,
) -> dict[str, float]:
    """The metrics of one recorded run (see the module docstring).

    ``t`` (samples,) s; ``e``, ``tau``, ``qd`` (samples, joints) in rad or m, N·m or N,
    rad/s or m/s; ``saturated`` (samples,); ``tau_max`` (joints,); ``dt`` s.
    """
    n = e.shape[0]
    out: dict[str, float] = {}
    nan6 = np.full(N_JOINTS, math.nan)
    if n:
        abs_e = np.abs(e)
        per = {
            "max_error": abs_e.max(axis=0),
            "rms_error": np.sqrt(np.mean(e * e, axis=0)),
            "final_error": abs_e[-1],
            "max_torque": np.abs(tau).max(axis=0),
        }
        per["torque_ratio"] = per["max_torque"] / np.asarray(tau_max, dtype=float)
    else:
        per = {k: nan6 for k in ("max_error", "rms_error", "final_error", "max_torque",
                                 "torque_ratio")}
    for name, values in per.items():
        out[name] = float(values.max()) if n else math.nan
        for j in range(N_JOINTS):
            out[f"{name}[{j + 1}]"] = float(values[j])
    power = tau * qd  # W per joint, the torque held over each step
    work = np.abs(power).sum(axis=0) * dt if n else nan6
    out["energy"] = float(np.abs(power.sum(axis=1)).sum() * dt) if n else math.nan
    for j in range(N_JOINTS):
        out[f"energy[{j + 1}]"] = float(work[j])
    out["settling_time"] = _settling_time(t, e, t_end, completed, dt, settling_band)
    out["saturation"] = float(np.count_nonzero(saturated) / n) if n else math.nan
    out["steps"] = float(n)
    out["sim_time"] = n * dt
    out["wall_time"] = wall_time
    out["real_time_factor"] = n * dt / wall_time if wall_time > 0 else math.inf
    return out


def _settling_time(t: NDArray[np.float64], e: NDArray[np.float64], t_end: float,
                   completed: bool, dt: float, band: float) -> float:
    n = e.shape[0]
    if not completed or n == 0 or t[-1] < t_end - 1e-9 * max(1.0, abs(t_end)):
        return math.nan
    outside = np.any(np.abs(e) > band, axis=1)
    if outside[-1]:
        return math.inf
    after = t >= t_end - 1e-9 * dt
    bad = np.flatnonzero(outside & after)
    if bad.size == 0:
        return 0.0
    return float(max(t[bad[-1] + 1] - t_end, 0.0))


@dataclass(frozen=True)
class Criterion:
    """``metric <= bound`` (``op = "<="``) or ``metric >= bound``."""

    metric: str
    op: str
    bound: float

    def __str__(self) -> str:
        return f"{self.metric} {self.op} {self.bound:.6g}"

    def holds(self, metrics: Mapping[str, float]) -> bool:
        """True if the metric satisfies the bound (NaN never does)."""
        v = metrics.get(self.metric, math.nan)
        return bool(v <= self.bound) if self.op == "<=" else bool(v >= self.bound)

    def violation(self, metrics: Mapping[str, float]) -> str:
        """The failure message: metric, value, bound."""
        v = metrics.get(self.metric, math.nan)
        unit = METRICS[self.metric.split("[")[0]].unit
        rel = ">" if self.op == "<=" else "<"
        if math.isnan(v):
            return f"{self.metric} = nan (undefined for this run), required {self}"
        return f"{self.metric} = {v:.6g} {rel} {self.bound:.6g} ({unit}; required {self})"

    def severity(self, metrics: Mapping[str, float]) -> float:
        """How far from passing: value/bound for ``<=`` (b/value for ``>=``); 1 at the bound."""
        v = metrics.get(self.metric, math.nan)
        if math.isnan(v):
            return math.inf
        if self.op == "<=":
            return v / self.bound if self.bound > 0 else (0.0 if v <= self.bound else math.inf)
        return self.bound / v if v > 0 else math.inf


def parse_criteria(raw: Any) -> tuple[Criterion, ...]:
    """Validate ``[criteria]``: ``metric = bound`` or ``metric = {max = b, min = b}``."""
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise ConfigError(f"criteria = {raw!r}: expected a table [criteria]")
    out: list[Criterion] = []
    for name, spec in raw.items():
        where = f'criteria."{name}"' if "[" in name else f"criteria.{name}"
        check_metric_name(where, name)
        table = {"max": spec} if not isinstance(spec, dict) else spec
        if not table:
            raise ConfigError(f"{where}: expected a bound (a number, or {{max = …}} / "
                              "{min = …})")
        for key, bound in table.items():
            if key not in ("max", "min"):
                raise ConfigError(f"{where}.{key}: unknown key (expected max or min)")
            if isinstance(bound, bool) or not isinstance(bound, int | float) \
                    or not math.isfinite(float(bound)):
                label = f"{where}.{key}" if isinstance(spec, dict) else where
                raise ConfigError(f"{label} = {bound!r}: expected a finite bound")
            out.append(Criterion(name, "<=" if key == "max" else ">=", float(bound)))
    return tuple(out)


def verdict(status: str, reason: str, metrics: Mapping[str, float],
            criteria: tuple[Criterion, ...]) -> tuple[str, list[str]]:
    """``("pass" | "fail" | "error", messages)`` of one run.

    ``error``: the run could not be carried out (status ``error`` or ``lost``);
    ``fail``: it was stopped, failed in the loop (raised or diverged), timed out or
    broke a criterion; each message names what (metric, value and bound).
    """
    if status in ("error", "lost"):
        return "error", [reason or status]
    messages: list[str] = []
    if status == "stopped":
        messages.append(f"run stopped by the supervisor: {reason}")
    elif status == "failed":
        messages.append(f"run failed: {reason}")
    elif status == "timeout":
        messages.append(f"run timed out: {reason}")
    elif status != "completed":
        messages.append(f"run ended with status {status!r}: {reason}")
    messages.extend(c.violation(metrics) for c in criteria if not c.holds(metrics))
    return ("fail" if messages else "pass"), messages
