"""Linear segments with parabolic blends (LSPB, "trapezoidal velocity profile").

Each joint accelerates at exactly its ``amax``, cruises at a constant speed ``v``
(<= ``vmax``) and decelerates at ``amax`` to rest. If the joint cannot reach a cruise
phase the profile is triangular. Rest to rest only.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import _planner
from ._validate import FloatArray, config_error, joint_vector, nonneg_scalar, positive_vector
from .base import Trajectory


class TrapezoidalSegment(Trajectory):
    """Rest-to-rest LSPB per joint, within per-joint velocity and acceleration limits.

    For joint j with distance ``D = |qf - q0|``, the minimum time is
    ``D / vmax + vmax / amax`` if ``D >= vmax^2 / amax`` (trapezoid), else
    ``2 sqrt(D / amax)`` (triangle: the cruise speed is never reached).

    Synchronised (the default), every joint takes the same duration T: the minimum
    time of the slowest joint, or the given ``duration`` (which must be at least
    that). A joint with slack keeps the acceleration ``amax`` and cruises at the lower
    speed ``v = 2 D / (T + sqrt(T^2 - 4 D / amax))``, the root of
    ``v^2 / amax - v T + D = 0``. Unsynchronised, each joint runs its own minimum-time
    profile and then holds its goal; :attr:`duration` is the longest of them.

    The deceleration phase is written relative to the goal, so ``q(T) == qf`` exactly.
    Velocities never exceed ``vmax`` and accelerations are exactly ``amax``, ``-amax``
    or 0 (up to rounding). At a phase switch, where qdd jumps, the value of the later
    phase is returned.

    The arithmetic (plan and evaluation) is ``models/csrc/planner.c`` (``acs_lspb_plan``,
    ``acs_lspb_eval``), the C the controller FMU compiles in; this class checks the
    arguments and holds the plan.

    Parameters
    ----------
    q0, qf:
        Start and goal positions (rad or m), shape (joints,); a scalar means one joint.
    vmax:
        Velocity limits (rad/s or m/s), shape (joints,) or a scalar for all, each > 0.
    amax:
        Acceleration limits (rad/s² or m/s²), shape (joints,) or a scalar, each > 0.
    duration:
        Common duration (s), or ``None`` for minimum time. Only with
        ``synchronise=True``.
    synchronise:
        Make all joints finish together (True) or each as fast as it can (False).

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs, limits <= 0, a ``duration`` shorter than the
        minimum time (naming the limiting joint), or a ``duration`` with
        ``synchronise=False``.
    """

    def __init__(
        self,
        q0: object,
        qf: object,
        *,
        vmax: object,
        amax: object,
        duration: float | None = None,
        synchronise: bool = True,
    ) -> None:
        q0v = joint_vector("q0", q0)
        n = q0v.size
        qfv = joint_vector("qf", qf, n)
        vlim = positive_vector("vmax", vmax, n, "rad/s or m/s")
        alim = positive_vector("amax", amax, n, "rad/s² or m/s²")
        if not synchronise and duration is not None:
            raise config_error(
                "duration", duration, "None when synchronise=False (joints run minimum time)"
            )
        total_in = None if duration is None else nonneg_scalar("duration", duration, "s")
        # the arithmetic is the planner's C (acs_lspb_plan), the controller FMU's too
        plan = _planner.lspb_plan(q0v, qfv, vlim, alim, total_in, synchronise)
        if plan.too_short:
            slowest = plan.slowest
            raise config_error(
                "duration",
                total_in,
                f">= {float(plan.t_min[slowest])!r} s, the minimum time of joint {slowest} "
                f"(distance {abs(float(qfv[slowest] - q0v[slowest]))!r}, vmax "
                f"{float(vlim[slowest])!r}, amax {float(alim[slowest])!r})",
            )
        self._plan = plan  # its v, tb, tj are the profile's (cruise, blend, arrival)
        self._n = n
        self._q0, self._qf = q0v, qfv
        self._vmax = vlim
        self._amax = alim
        for arr in (self._q0, self._qf, plan.v, plan.tb, plan.tj, self._vmax, self._amax):
            arr.setflags(write=False)

    @property
    def duration(self) -> float:
        """Duration (s): the common time, or the longest joint time if unsynchronised."""
        return self._plan.total

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._n

    @property
    def q0(self) -> FloatArray:
        """Start positions (rad or m), shape (joints,)."""
        return self._q0

    @property
    def qf(self) -> FloatArray:
        """Goal positions (rad or m), shape (joints,)."""
        return self._qf

    @property
    def vmax(self) -> FloatArray:
        """Velocity limits (rad/s or m/s), shape (joints,)."""
        return self._vmax

    @property
    def amax(self) -> FloatArray:
        """Acceleration limits (rad/s² or m/s²), shape (joints,)."""
        return self._amax

    @property
    def cruise_velocity(self) -> FloatArray:
        """Peak speed |qd| per joint (rad/s or m/s), shape (joints,), <= vmax."""
        return self._plan.v

    @property
    def blend_time(self) -> FloatArray:
        """Duration of each acceleration (= deceleration) phase (s), shape (joints,)."""
        return self._plan.tb

    @property
    def joint_durations(self) -> FloatArray:
        """Time at which each joint arrives (s), shape (joints,)."""
        return self._plan.tj

    @property
    def triangular(self) -> npt.NDArray[np.bool_]:
        """Per joint: moves but has no cruise phase, shape (joints,)."""
        out: npt.NDArray[np.bool_] = (self._plan.v > 0.0) & (2.0 * self._plan.tb >= self._plan.tj)
        return out

    def _evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _planner.lspb_eval(self._q0, self._qf, self._amax, self._plan, t)
