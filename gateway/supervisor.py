"""Limits and watchdogs around the control loop; nothing is ever clipped silently.

The supervisor looks at every servo step: joint position and velocity limits,
torque saturation (the configured reaction: ``clip`` with a logged event, or a
controlled ``stop``), a divergence watchdog on the tracking error, and the
feedback age reported by the backend. Each finding is an :class:`Event`, logged
and recorded; a stop request makes the loop brake to rest along a deceleration
ramp and end the run.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from .errors import ConfigError
from .events import Event

log = logging.getLogger("armcosim.supervisor")

__all__ = ["REACTIONS", "Event", "Limits", "Supervisor"]

REACTIONS = ("clip", "stop")


@dataclass(frozen=True)
class Limits:
    """Supervisor limits (SI). ``inf`` disables a bound."""

    q_lo: tuple[float, ...]
    q_hi: tuple[float, ...]
    qd_max: tuple[float, ...]
    tau_max: tuple[float, ...]
    tracking_error_max: float = math.inf  # rad or m, any joint
    torque_reaction: str = "clip"
    stop_deceleration: tuple[float, ...] = (5.0,) * N_JOINTS  # rad/s² or m/s²
    max_feedback_age: int = 3  # servo periods

    def __post_init__(self) -> None:
        if self.torque_reaction not in REACTIONS:
            raise ConfigError(
                f"limits.torque_reaction = {self.torque_reaction!r}: expected one of {REACTIONS}"
            )
        for name in ("q_lo", "q_hi", "qd_max", "tau_max", "stop_deceleration"):
            vals = getattr(self, name)
            if len(vals) != N_JOINTS or any(math.isnan(v) for v in vals):
                raise ConfigError(f"limits.{name} = {vals!r}: expected {N_JOINTS} numbers")
        for name in ("qd_max", "tau_max", "stop_deceleration"):
            for i, v in enumerate(getattr(self, name)):
                if not v > 0:
                    raise ConfigError(f"limits.{name}[{i + 1}] = {v!r}: expected a limit > 0")
        for i, (lo, hi) in enumerate(zip(self.q_lo, self.q_hi, strict=True)):
            if not lo < hi:
                raise ConfigError(f"limits.q[{i + 1}] = [{lo!r}, {hi!r}]: expected lower "
                                  "< upper")
        if not self.tracking_error_max > 0:
            raise ConfigError(
                f"limits.tracking_error_max = {self.tracking_error_max!r}: expected > 0"
            )
        if self.max_feedback_age < 1:
            raise ConfigError(
                f"limits.max_feedback_age = {self.max_feedback_age!r}: expected >= 1 periods"
            )

    @classmethod
    def from_robot(cls, spec: RobotSpec, **overrides: object) -> Limits:
        """Limits from the robot file (qlim, qd_max, tau_max), with keyword overrides."""
        base: dict[str, object] = {
            "q_lo": tuple(j.qlim[0] for j in spec.joints),
            "q_hi": tuple(j.qlim[1] for j in spec.joints),
            "qd_max": tuple(j.qd_max if j.qd_max is not None else math.inf for j in spec.joints),
            "tau_max": tuple(
                j.tau_max if j.tau_max is not None else math.inf for j in spec.joints
            ),
        }
        base.update(overrides)
        return cls(**base)  # type: ignore[arg-type]


def _bits(flags: NDArray[np.bool_]) -> int:
    return int(sum(1 << int(j) for j in np.flatnonzero(flags)))


def _unbits(mask: int) -> NDArray[np.bool_]:
    return np.array([bool(mask >> j & 1) for j in range(N_JOINTS)])


class Supervisor:
    """Checks one servo step at a time; collects events; decides when to stop."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self.events: list[Event] = []
        self.stop_requested = False
        self.stop_reason = ""
        self._q_lo = np.array(limits.q_lo)
        self._q_hi = np.array(limits.q_hi)
        self._qd_max = np.array(limits.qd_max)
        self._tau_max = np.array(limits.tau_max)
        self._clip_reported = 0  # bit mask: joints whose clipping is in progress
        self._state_reported = 0  # bit mask of state excursions already reported
        self._fast: Callable[[NDArray[np.float64], NDArray[np.float64],
                              NDArray[np.float64]], int] | None = None

    def limit_vector(self) -> NDArray[np.float64]:
        """Limits packed for a compiled check: q_lo, q_hi, qd_max, e_max (4 × 6,)."""
        return np.concatenate([self._q_lo, self._q_hi, self._qd_max,
                               np.full(N_JOINTS, self.limits.tracking_error_max)])

    def use_fast_check(
        self,
        fn: Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], int],
    ) -> None:
        """Pre-filter :meth:`check_state` with a compiled check returning a violation mask.

        The mask only decides whether anything is wrong; what is wrong, and the
        events, still come from the checks here.
        """
        self._fast = fn

    def event(self, t: float, k: int, kind: str, joint: int, value: float, limit: float,
              message: str) -> None:
        """Record and log one event."""
        ev = Event(t, k, kind, joint, value, limit, message)
        self.events.append(ev)
        # an interrupt is the command's to report (one line); the rest are warnings
        log.log(logging.INFO if kind == "interrupt" else logging.WARNING,
                "t=%.6f s k=%d %s: %s", t, k, kind, message)

    def request_stop(self, t: float, k: int, reason: str) -> None:
        """Ask for a controlled stop (first reason wins)."""
        if not self.stop_requested:
            self.stop_requested = True
            self.stop_reason = reason
            self.event(t, k, "stop", 0, math.nan, math.nan, f"controlled stop: {reason}")

    def check_state(self, t: float, k: int, q: NDArray[np.float64], qd: NDArray[np.float64],
                    e: NDArray[np.float64], age: int) -> None:
        """Position, velocity, tracking-error and feedback-age checks (before control)."""
        lim = self.limits
        stale = age > lim.max_feedback_age
        if self._fast is not None and not stale and self._fast(q, qd, e) == 0:
            self._state_reported = 0
            return
        bad_q = ~((q >= self._q_lo) & (q <= self._q_hi))  # NaN counts as outside
        bad_qd = ~(np.abs(qd) <= self._qd_max)
        bad_e = ~(np.abs(e) <= lim.tracking_error_max)
        if not (bad_q.any() or bad_qd.any() or bad_e.any() or stale):
            self._state_reported = 0
            return
        # Report each excursion once, when it begins (bits: 6 joints x q, qd, e; stale).
        mask = (_bits(bad_q) | _bits(bad_qd) << 6 | _bits(bad_e) << 12 | int(stale) << 18)
        new = mask & ~self._state_reported
        self._state_reported = mask
        if not new:
            return
        bad_q = bad_q & _unbits(new)
        bad_qd = bad_qd & _unbits(new >> 6)
        bad_e = bad_e & _unbits(new >> 12)
        stale = bool(new >> 18 & 1)
        for j in np.flatnonzero(bad_q):
            self.event(t, k, "position_limit", int(j) + 1, float(q[j]),
                       float(self._q_hi[j] if q[j] > self._q_hi[j] else self._q_lo[j]),
                       f"q[{j + 1}] = {q[j]:.6g} is outside [{self._q_lo[j]:.6g}, "
                       f"{self._q_hi[j]:.6g}]")
        for j in np.flatnonzero(bad_qd):
            self.event(t, k, "velocity_limit", int(j) + 1, float(qd[j]), float(self._qd_max[j]),
                       f"|qd[{j + 1}]| = {abs(qd[j]):.6g} exceeds {self._qd_max[j]:.6g}")
        for j in np.flatnonzero(bad_e):
            self.event(t, k, "tracking_error", int(j) + 1, float(e[j]), lim.tracking_error_max,
                       f"|e[{j + 1}]| = {abs(e[j]):.6g} exceeds {lim.tracking_error_max:.6g}")
        if stale:
            self.event(t, k, "feedback_stale", 0, float(age), float(lim.max_feedback_age),
                       f"feedback is {age} periods old (limit {lim.max_feedback_age})")
        kinds = [n for n, b in (("position limit", bad_q.any()), ("velocity limit", bad_qd.any()),
                                ("tracking error", bad_e.any()),
                                ("stale feedback", stale)) if b]
        self.request_stop(t, k, " and ".join(kinds))

    def check_torque(self, t: float, k: int, saturated: int, tau_raw: NDArray[np.float64]) -> None:
        """React to torque saturation reported by the servo (bit j: joint j+1 clipped)."""
        if saturated == self._clip_reported:
            return
        started = saturated & ~self._clip_reported
        for j in range(N_JOINTS):
            if started >> j & 1:
                self.event(t, k, "torque_clipped", j + 1, float(tau_raw[j]),
                           float(self._tau_max[j]),
                           f"tau[{j + 1}] = {tau_raw[j]:.6g} clipped to ±{self._tau_max[j]:.6g}")
        ended = self._clip_reported & ~saturated
        for j in range(N_JOINTS):
            if ended >> j & 1:
                self.event(t, k, "torque_clip_end", j + 1, float(tau_raw[j]),
                           float(self._tau_max[j]), f"tau[{j + 1}] back within its limit")
        self._clip_reported = saturated
        if started and self.limits.torque_reaction == "stop":
            self.request_stop(t, k, "torque limit")
