"""The path planner's C (``models/csrc/planner.c``), the one implementation of the
trajectory arithmetic that the controller FMU compiles in too.

Thin NumPy wrappers over ``libarmcosim_planner.so`` (bound in :mod:`armcosim.models.clib`,
built by :func:`armcosim.models.codegen.planner_library`): they take checked, finite
float64 arrays, allocate the outputs, and call the C once per array (a whole path's
pieces, a whole sample grid). Every check of the user's input is the caller's.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from armcosim.models import clib, codegen
from armcosim.models.clib import doubles as _p

from ._validate import FloatArray

_VIA_METHODS = {"spline": 0, "heuristic": 1}  # planner.h ACS_VIA_*


@functools.cache
def library() -> clib.Library:
    """The loaded planner library (compiled on first use, cached by content hash)."""
    return clib.Library(codegen.planner_library(), planner=True)


@functools.cache
def function(name: str) -> Any:
    """The planner's C function ``name``, typed as ``clib`` declares it."""
    return library().function(name)


def _c(a: object) -> FloatArray:
    out: FloatArray = np.ascontiguousarray(a, dtype=np.float64)
    return out


def via_velocities(method: str, pr: FloatArray, h: FloatArray, v0: FloatArray,
                   vf: FloatArray) -> FloatArray:
    """Velocities (p+1, n) at the knots ``pr`` (p+1, n), p >= 1 segment times ``h`` > 0
    (s), end velocities ``v0``, ``vf`` (n,), by ``"spline"`` or ``"heuristic"``."""
    pr, h = _c(pr), _c(h)
    p = h.size
    vel = np.empty_like(pr)
    vel[0], vel[-1] = v0, vf
    work = np.empty(max(p, 1))
    rc = function("acs_plan_via_velocities")(_VIA_METHODS[method], p, pr.shape[1], _p(pr),
                                             _p(h), _p(vel), _p(work))
    clib.check(rc, "acs_plan_via_velocities")
    return vel


def via_accelerations(vel: FloatArray, h: FloatArray, a0: FloatArray,
                      af: FloatArray) -> FloatArray:
    """Heuristic accelerations (p+1, n) at the knots, from the via velocities ``vel``
    (p+1, n), segment times ``h`` (p,) and end accelerations ``a0``, ``af`` (n,)."""
    vel, h = _c(vel), _c(h)
    acc = np.empty_like(vel)
    acc[0], acc[-1] = a0, af
    function("acs_plan_via_accelerations")(h.size, vel.shape[1], _p(vel), _p(h), _p(acc))
    return acc


def pieces(degree: int, pr: FloatArray, h: FloatArray, vel: FloatArray,
           acc: FloatArray | None) -> FloatArray:
    """Ascending coefficients (p, degree+1, n) of the cubic (3) or quintic (5) pieces
    between the knots ``pr`` (p+1, n) with durations ``h`` (p,) >= 0, meeting ``vel`` and
    (quintic) ``acc`` (p+1, n) at their ends."""
    pr, h, vel = _c(pr), _c(h), _c(vel)
    acc_c = _c(acc) if acc is not None else np.zeros_like(vel)
    c = np.empty((h.size, degree + 1, pr.shape[1]))
    rc = function("acs_plan_pieces")(degree, h.size, pr.shape[1], _p(pr), _p(h), _p(vel),
                                     _p(acc_c), _p(c))
    clib.check(rc, "acs_plan_pieces")
    return c


def evaluate(starts: FloatArray, c: FloatArray,
             t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """q, qd, qdd (samples, n) of the piecewise polynomial with pieces starting at
    ``starts`` (pieces,) and coefficients ``c`` (pieces, n_coef, n) at local times ``t``
    (samples,), in one call."""
    starts, c, t = _c(starts), _c(c), _c(t)
    n = c.shape[2]
    q, qd, qdd = (np.empty((t.size, n)) for _ in range(3))
    function("acs_path_eval")(c.shape[0], c.shape[1], n, _p(starts), _p(c), t.size, _p(t),
                              _p(q), _p(qd), _p(qdd))
    return q, qd, qdd


def grid_size(duration: float, rate_hz: float) -> tuple[int, bool]:
    """Number of samples of the path-rate grid over ``[0, duration]`` and whether
    ``duration * rate_hz`` is a whole number of periods (``acs_path_grid``)."""
    exact = ctypes.c_int(0)
    n = function("acs_path_grid")(duration, rate_hz, ctypes.byref(exact))
    return int(n), bool(exact.value)


def grid_times(n_samples: int, duration: float, rate_hz: float) -> FloatArray:
    """The grid's times (n_samples,): ``k / rate_hz``, the last at exactly ``duration``
    (``acs_path_grid_times``)."""
    tau: FloatArray = np.empty(n_samples)
    function("acs_path_grid_times")(n_samples, rate_hz, duration, _p(tau))
    return tau


LSPB_TOO_SHORT = 1  # planner.h ACS_LSPB_TOO_SHORT


@dataclass(frozen=True)
class LspbPlan:
    """An LSPB plan (``acs_lspb_plan``): per joint (n,) the minimum time ``t_min`` (s),
    the peak speed ``v``, the blend time ``tb`` (s) and the arrival time ``tj`` (s); the
    path's duration ``total`` (s) and ``slowest``, the joint of the longest minimum time;
    ``too_short``: the given duration is below ``t_min[slowest]`` (``v``, ``tb``, ``tj``
    then unset)."""

    t_min: FloatArray
    v: FloatArray
    tb: FloatArray
    tj: FloatArray
    total: float
    slowest: int
    too_short: bool


def lspb_plan(q0: FloatArray, qf: FloatArray, vmax: FloatArray, amax: FloatArray,
              duration: float | None, synchronise: bool) -> LspbPlan:
    """Plan the rest-to-rest LSPB from ``q0`` to ``qf`` (n,) within ``vmax``, ``amax``
    (n,, > 0), in ``duration`` s (synchronised; ``None``: minimum time)."""
    q0, qf, vmax, amax = _c(q0), _c(qf), _c(vmax), _c(amax)
    n = q0.size
    t_min, v, tb, tj = (np.zeros(n) for _ in range(4))
    total = ctypes.c_double(0.0)
    slowest = ctypes.c_int(0)
    rc = function("acs_lspb_plan")(n, _p(q0), _p(qf), _p(vmax), _p(amax),
                                   -1.0 if duration is None else float(duration),
                                   int(synchronise), _p(t_min), _p(v), _p(tb), _p(tj),
                                   ctypes.byref(total), ctypes.byref(slowest))
    if rc not in (0, LSPB_TOO_SHORT):
        clib.check(rc, "acs_lspb_plan")
    return LspbPlan(t_min, v, tb, tj, float(total.value), int(slowest.value),
                    rc == LSPB_TOO_SHORT)


def lspb_eval(q0: FloatArray, qf: FloatArray, amax: FloatArray, plan: LspbPlan,
              t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """q, qd, qdd (samples, n) of an LSPB plan at local times ``t`` (samples,) in
    ``[0, plan.total]``, in one call (``acs_lspb_eval``)."""
    q0, qf, amax, t = _c(q0), _c(qf), _c(amax), _c(t)
    n = q0.size
    q, qd, qdd = (np.empty((t.size, n)) for _ in range(3))
    function("acs_lspb_eval")(n, _p(q0), _p(qf), _p(amax), _p(_c(plan.v)), _p(_c(plan.tb)),
                              _p(_c(plan.tj)), t.size, _p(t), _p(q), _p(qd), _p(qdd))
    return q, qd, qdd
