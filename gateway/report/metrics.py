"""The report's numbers: path end, settling band and time, per-run summaries."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from armcosim.models.arm import cached_arm
from armcosim.models.robot import N_JOINTS

from .data import (
    JointSummary,
    RunData,
    RunSummary,
    _num,
)
from .style import (
    REST_TOL,
    SETTLING_FLOOR,
    SETTLING_FRACTION,
)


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
        arm = cached_arm(run.spec)
        T, T_ref = arm.fkine(run.q), arm.fkine(run.q_ref)
        tool_err = float(np.max(np.linalg.norm(T_ref[:, :3, 3] - T[:, :3, 3], axis=1)))
    duration = float(run.t[-1] - run.t[0] + (run.dt if math.isfinite(run.dt) else 0.0)) \
        if n else 0.0
    return RunSummary(joints=tuple(joints), path_end=path_end, duration=duration,
                      max_tool_error=tool_err)
