"""Polynomial segments: the paper's cubic, and the quintic with acceleration boundaries.

Both are stored as physical-time coefficients ``a_i`` of
``q(t) = a0 + a1 t + a2 t^2 + ...`` (one column per joint), the form the paper writes
(Sobh et al. 2000, section 2.8), and evaluated with Horner's scheme. The coefficients
and the evaluation are the planner's C (``models/csrc/planner.c``: ``acs_plan_pieces``,
``acs_path_eval``), which the controller FMU runs too; this module checks the
arguments and keeps the results.
"""

from __future__ import annotations

import numpy as np

from . import _planner
from ._validate import (
    FloatArray,
    as_float_array,
    check_finite,
    config_error,
    joint_vector,
    nonneg_scalar,
)
from .base import Trajectory

_ZERO = np.zeros(1)  # the start of a single piece


def derivative_coefficients(coeffs: FloatArray) -> FloatArray:
    """Coefficients of d/dt of per-joint polynomials.

    Parameters
    ----------
    coeffs:
        Ascending coefficients, shape (degree+1, joints).

    Returns
    -------
    numpy.ndarray
        Shape (degree, joints); (0, joints) for a constant.
    """
    powers = np.arange(1, coeffs.shape[0], dtype=np.float64)[:, None]
    out: FloatArray = coeffs[1:] * powers
    return out


def _require_rest_if_instant(
    duration: float, pairs: list[tuple[str, FloatArray, str, FloatArray]]
) -> None:
    """A zero-duration segment is one instant: start and end values must coincide."""
    if duration > 0.0:
        return
    for name_end, end, name_start, start in pairs:
        differ = end != start
        if np.any(differ):
            joints = [int(j) for j in np.flatnonzero(differ)]
            raise config_error(
                "duration",
                duration,
                f"> 0 s, since {name_end} != {name_start} at joints {joints} "
                f"({name_end} = {end.tolist()}, {name_start} = {start.tolist()}); "
                "a zero-duration segment cannot move",
            )


class PolynomialSegment(Trajectory):
    """Per-joint polynomials ``q_j(t) = sum_i a[i, j] t^i`` on ``[0, duration]``.

    Parameters
    ----------
    coefficients:
        Ascending physical-time coefficients, shape (degree+1, joints); ``a[i]`` has
        units of position / s^i.
    duration:
        Segment duration (s), >= 0.

    Raises
    ------
    ConfigError
        If the coefficients are not a finite 2-D array with at least one row and one
        column, or the duration is negative or not finite.
    """

    def __init__(self, coefficients: object, duration: float) -> None:
        coeffs = as_float_array("coefficients", coefficients)
        if coeffs.ndim != 2 or coeffs.shape[0] == 0 or coeffs.shape[1] == 0:
            raise config_error(
                "coefficients.shape", coeffs.shape, "(degree+1, joints) with both >= 1"
            )
        check_finite("coefficients", coeffs)
        self._duration = nonneg_scalar("duration", duration, "s")
        self._a = coeffs
        self._a.setflags(write=False)
        self._ad = derivative_coefficients(coeffs)
        self._add = derivative_coefficients(self._ad)

    @property
    def duration(self) -> float:
        """Duration (s)."""
        return self._duration

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self._a.shape[1])

    @property
    def degree(self) -> int:
        """Polynomial degree (number of coefficient rows minus one)."""
        return int(self._a.shape[0] - 1)

    @property
    def coefficients(self) -> FloatArray:
        """Ascending physical-time coefficients, shape (degree+1, joints), read-only."""
        return self._a

    def _evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _planner.evaluate(_ZERO, self._a[None], t)

    def _peak_abs(self, coeffs: FloatArray) -> FloatArray:
        """max over [0, duration] of |p_j(t)| per joint, from the critical points."""
        if coeffs.shape[0] == 0:  # the derivative of a constant
            return np.zeros(coeffs.shape[1])
        ends = np.polynomial.polynomial.polyval(np.array([0.0, self._duration]), coeffs)
        peaks: FloatArray = np.abs(ends).max(axis=1)
        if self._duration == 0.0 or coeffs.shape[0] < 3:
            # constant or linear: the extremes are at the ends
            return peaks
        slope = derivative_coefficients(coeffs)
        for j in range(coeffs.shape[1]):
            c = np.trim_zeros(slope[:, j], "b")
            if c.size < 2:
                continue
            # every root's real part is a candidate: an extra point inside [0, T] can only
            # under-estimate, never over-estimate, and a double root may come out complex
            real = np.real(np.polynomial.polynomial.polyroots(c))
            inside = real[(real > 0.0) & (real < self._duration)]
            if inside.size:
                vals = np.polynomial.polynomial.polyval(inside, coeffs[:, j])
                peaks[j] = max(peaks[j], float(np.max(np.abs(vals))))
        return peaks

    def peak_velocity(self) -> FloatArray:
        """Largest |qd| over the segment per joint (rad/s or m/s), shape (joints,).

        Computed from the roots of qdd, so it is exact up to rounding, not sampled.
        """
        return self._peak_abs(self._ad)

    def peak_acceleration(self) -> FloatArray:
        """Largest |qdd| over the segment per joint (rad/s² or m/s²), shape (joints,)."""
        return self._peak_abs(self._add)


class CubicSegment(PolynomialSegment):
    """The paper's cubic: ``q(t) = a0 + a1 t + a2 t^2 + a3 t^3`` per joint.

    Meets the given positions and velocities at both ends:
    ``a0 = q0``, ``a1 = qd0``,
    ``a2 = 3 (qf - q0) / T^2 - (2 qd0 + qdf) / T``,
    ``a3 = -2 (qf - q0) / T^3 + (qd0 + qdf) / T^2``.

    Parameters
    ----------
    q0, qf:
        Start and end positions (rad or m), shape (joints,); a scalar means one joint.
    duration:
        Segment duration T (s), >= 0. T = 0 is allowed only for a segment that does not
        move (``qf == q0`` and ``qdf == qd0``), which then is a single instant.
    qd0, qdf:
        Start and end velocities (rad/s or m/s), shape (joints,) or a scalar for all;
        default 0 (rest to rest).

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs, a negative duration, or a zero duration
        with ``qf != q0`` or ``qdf != qd0``.
    """

    def __init__(
        self,
        q0: object,
        qf: object,
        duration: float,
        *,
        qd0: object = None,
        qdf: object = None,
    ) -> None:
        q0v = joint_vector("q0", q0)
        n = q0v.size
        qfv = joint_vector("qf", qf, n)
        v0 = np.zeros(n) if qd0 is None else joint_vector("qd0", qd0, n, allow_scalar=True)
        v1 = np.zeros(n) if qdf is None else joint_vector("qdf", qdf, n, allow_scalar=True)
        T = nonneg_scalar("duration", duration, "s")
        _require_rest_if_instant(T, [("qf", qfv, "q0", q0v), ("qdf", v1, "qd0", v0)])
        a = _planner.pieces(3, np.stack([q0v, qfv]), np.array([T]), np.stack([v0, v1]), None)
        super().__init__(a[0], T)
        self.q0, self.qf, self.qd0, self.qdf = q0v, qfv, v0, v1
        for arr in (self.q0, self.qf, self.qd0, self.qdf):
            arr.setflags(write=False)


class QuinticSegment(PolynomialSegment):
    """Quintic per joint meeting positions, velocities and accelerations at both ends.

    With ``h = qf - q0`` and duration T::

        a0 = q0,  a1 = qd0,  a2 = qdd0 / 2
        a3 = (20 h - (8 qdf + 12 qd0) T - (3 qdd0 - qddf) T^2) / (2 T^3)
        a4 = (-30 h + (14 qdf + 16 qd0) T + (3 qdd0 - 2 qddf) T^2) / (2 T^4)
        a5 = (12 h - 6 (qdf + qd0) T + (qddf - qdd0) T^2) / (2 T^5)

    Parameters
    ----------
    q0, qf:
        Start and end positions (rad or m), shape (joints,); a scalar means one joint.
    duration:
        Segment duration T (s), >= 0; T = 0 only for a segment whose end values equal
        its start values (position, velocity and acceleration).
    qd0, qdf:
        Start and end velocities (rad/s or m/s), shape (joints,) or scalar; default 0.
    qdd0, qddf:
        Start and end accelerations (rad/s² or m/s²), shape (joints,) or scalar;
        default 0.

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs, a negative duration, or a zero duration
        with differing start and end values.
    """

    def __init__(
        self,
        q0: object,
        qf: object,
        duration: float,
        *,
        qd0: object = None,
        qdf: object = None,
        qdd0: object = None,
        qddf: object = None,
    ) -> None:
        q0v = joint_vector("q0", q0)
        n = q0v.size
        qfv = joint_vector("qf", qf, n)

        def opt(name: str, value: object) -> FloatArray:
            return np.zeros(n) if value is None else joint_vector(name, value, n, allow_scalar=True)

        v0, v1 = opt("qd0", qd0), opt("qdf", qdf)
        acc0, acc1 = opt("qdd0", qdd0), opt("qddf", qddf)
        T = nonneg_scalar("duration", duration, "s")
        _require_rest_if_instant(
            T, [("qf", qfv, "q0", q0v), ("qdf", v1, "qd0", v0), ("qddf", acc1, "qdd0", acc0)]
        )
        a = _planner.pieces(5, np.stack([q0v, qfv]), np.array([T]), np.stack([v0, v1]),
                            np.stack([acc0, acc1]))
        super().__init__(a[0], T)
        self.q0, self.qf, self.qd0, self.qdf = q0v, qfv, v0, v1
        self.qdd0, self.qddf = acc0, acc1
        for arr in (self.q0, self.qf, self.qd0, self.qdf, self.qdd0, self.qddf):
            arr.setflags(write=False)
