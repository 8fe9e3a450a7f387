"""Paths through via points: cubic (C1 or C2) and quintic (C2) piecewise polynomials.

Via velocities come from one of:

* ``"spline"``: the clamped cubic spline, i.e. the velocities that make the
  acceleration continuous too (a tridiagonal solve);
* ``"heuristic"``: Craig's rule, the average of the two adjacent straight-line slopes,
  or zero where the slope changes sign (or is zero on either side), which avoids
  overshooting a via point;
* an explicit array.

The quintic variant also needs via accelerations: ``"heuristic"`` takes the central
difference of the via velocities, ``(v[j+1] - v[j-1]) / (T[j-1] + T[j])``, or an
explicit array. Since neighbouring segments share the boundary values, position and
velocity are continuous (cubic) and so is acceleration (quintic, and the cubic
``"spline"``).

Segment times are either given or derived from velocity limits: first each segment
gets the time its slowest joint needs to cover it in a straight line at ``vmax``, then
all times are scaled by the same factor until the peak velocity of every joint (found
from the roots of qdd, not by sampling) is <= ``vmax``. With zero end velocities and
``"spline"`` or ``"heuristic"`` velocities the path shape is invariant under such
scaling, so one step suffices and every joint stays within ``vmax``; the slowest one
touches it.

A zero-duration segment is allowed only between two equal points; it is dropped from
the piecewise polynomial (the two points become one knot), so nothing divides by it.

The arithmetic (via velocities and accelerations, the pieces' coefficients, the
evaluation) is the planner's C, ``models/csrc/planner.c``, which the controller FMU
compiles in too: this module checks the arguments, times the path (``vmax``), and keeps
the results.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import _planner
from ._validate import (
    FloatArray,
    as_float_array,
    check_finite,
    config_error,
    joint_vector,
    positive_vector,
)
from .base import Trajectory
from .polynomial import PolynomialSegment

_SCALE_ITERATIONS = 60
# scale a hair beyond the measured ratio, so rounding in the peak cannot leave a joint
# 1 ulp above its limit
_SCALE_MARGIN = 1.0 + 1e-12


def _points(points: object) -> FloatArray:
    pts = as_float_array("points", points)
    if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] < 1:
        raise config_error(
            "points.shape", pts.shape, "(via points, joints) with at least 2 points and 1 joint"
        )
    check_finite("points", pts)
    return pts


def _positive_durations(durations: object, m: int) -> FloatArray:
    h = as_float_array("durations", durations)
    if h.ndim != 1 or h.size != m:
        raise config_error("durations.shape", h.shape, f"({m},), one per segment")
    check_finite("durations", h)
    if np.any(h <= 0.0):
        i = int(np.argmax(h <= 0.0))
        raise config_error(f"durations[{i}]", float(h[i]), "a segment time > 0 (s)")
    return h


def _ends(
    name0: str, value0: object, name1: str, value1: object, n: int
) -> tuple[FloatArray, FloatArray]:
    def one(name: str, value: object) -> FloatArray:
        return np.zeros(n) if value is None else joint_vector(name, value, n, allow_scalar=True)

    return one(name0, value0), one(name1, value1)


def spline_via_velocities(
    points: object, durations: object, qd_start: object = None, qd_end: object = None
) -> FloatArray:
    """Via velocities of the clamped cubic spline through ``points``.

    Parameters
    ----------
    points:
        Via points including start and goal (rad or m), shape (m+1, joints).
    durations:
        Segment times (s), shape (m,), each > 0.
    qd_start, qd_end:
        End velocities (rad/s or m/s), shape (joints,) or scalar; default 0.

    Returns
    -------
    numpy.ndarray
        Velocities at every point (rad/s or m/s), shape (m+1, joints), such that cubic
        segments with these end velocities have continuous acceleration.

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs or a segment time <= 0.
    """
    pts = _points(points)
    h = _positive_durations(durations, pts.shape[0] - 1)
    v0, vf = _ends("qd_start", qd_start, "qd_end", qd_end, pts.shape[1])
    return _planner.via_velocities("spline", pts, h, v0, vf)


def heuristic_via_velocities(
    points: object, durations: object, qd_start: object = None, qd_end: object = None
) -> FloatArray:
    """Craig's via velocities: mean of adjacent slopes, or 0 where the slope changes sign.

    Parameters
    ----------
    points:
        Via points including start and goal (rad or m), shape (m+1, joints).
    durations:
        Segment times (s), shape (m,), each > 0.
    qd_start, qd_end:
        End velocities (rad/s or m/s), shape (joints,) or scalar; default 0.

    Returns
    -------
    numpy.ndarray
        Velocities at every point (rad/s or m/s), shape (m+1, joints).

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs or a segment time <= 0.
    """
    pts = _points(points)
    h = _positive_durations(durations, pts.shape[0] - 1)
    v0, vf = _ends("qd_start", qd_start, "qd_end", qd_end, pts.shape[1])
    return _planner.via_velocities("heuristic", pts, h, v0, vf)


class MultiSegmentPath(Trajectory):
    """A piecewise cubic or quintic path through via points.

    Parameters
    ----------
    points:
        Via points including start and goal (rad or m), shape (m+1, joints), m >= 1.
    durations:
        Segment times (s), shape (m,), each >= 0; 0 only between equal points. Give
        exactly one of ``durations`` and ``vmax``.
    vmax:
        Velocity limits (rad/s or m/s), shape (joints,) or scalar, each > 0: derive the
        segment times from them (see the module docstring).
    degree:
        3 (cubic segments) or 5 (quintic segments).
    via_velocities:
        ``"spline"``, ``"heuristic"`` or an array (rad/s or m/s) of shape (m+1, joints)
        including both ends. Default ``"spline"`` for degree 3, ``"heuristic"`` for 5.
    via_accelerations:
        Degree 5 only: ``"heuristic"`` (default) or an array (rad/s² or m/s²) of shape
        (m+1, joints) including both ends.
    qd_start, qd_end:
        End velocities (rad/s or m/s), shape (joints,) or scalar; default 0. Not with
        an explicit ``via_velocities`` array (which already holds them).
    qdd_start, qdd_end:
        Degree 5 only: end accelerations (rad/s² or m/s²); default 0. Not with an
        explicit ``via_accelerations`` array.

    Raises
    ------
    ConfigError
        On non-finite or mismatched inputs; both or neither of ``durations`` and
        ``vmax``; a zero-duration segment between different points, or with different
        explicit velocities or accelerations at its ends; end or via velocities above
        ``vmax``; limits that scaling the times cannot meet; an unknown method name; or
        degree-5 options given with degree 3.
    """

    def __init__(
        self,
        points: object,
        *,
        durations: object = None,
        vmax: object = None,
        degree: int = 3,
        via_velocities: object = None,
        via_accelerations: object = None,
        qd_start: object = None,
        qd_end: object = None,
        qdd_start: object = None,
        qdd_end: object = None,
    ) -> None:
        pts = _points(points)
        m, n = int(pts.shape[0]) - 1, int(pts.shape[1])
        if degree not in (3, 5):
            raise config_error("degree", degree, "3 (cubic) or 5 (quintic)")
        if degree == 3:
            for name, value in (
                ("via_accelerations", via_accelerations),
                ("qdd_start", qdd_start),
                ("qdd_end", qdd_end),
            ):
                if value is not None:
                    raise config_error(name, value, "None with degree=3 (only quintics take it)")
        if (durations is None) == (vmax is None):
            raise config_error(
                "durations / vmax", (durations, vmax), "exactly one of them (the other None)"
            )

        vel_method, vel_given = self._method(
            "via_velocities",
            via_velocities,
            default="spline" if degree == 3 else "heuristic",
            names=("spline", "heuristic"),
            shape=(m + 1, n),
            ends=(("qd_start", qd_start), ("qd_end", qd_end)),
        )
        acc_method, acc_given = ("", None)
        if degree == 5:
            acc_method, acc_given = self._method(
                "via_accelerations",
                via_accelerations,
                default="heuristic",
                names=("heuristic",),
                shape=(m + 1, n),
                ends=(("qdd_start", qdd_start), ("qdd_end", qdd_end)),
            )
        v0, vf = _ends("qd_start", qd_start, "qd_end", qd_end, n)
        a0, af = _ends("qdd_start", qdd_start, "qdd_end", qdd_end, n)
        if vel_given is not None:
            v0, vf = vel_given[0], vel_given[-1]
        if acc_given is not None:
            a0, af = acc_given[0], acc_given[-1]

        self._n = n
        self._degree = degree
        self._points = pts
        self._vel_method, self._vel_given = vel_method, vel_given
        self._acc_method, self._acc_given = acc_method, acc_given
        self._v0, self._vf, self._a0, self._af = v0, vf, a0, af

        if durations is not None:
            h = as_float_array("durations", durations)
            if h.ndim != 1 or h.size != m:
                raise config_error("durations.shape", h.shape, f"({m},), one per segment")
            check_finite("durations", h)
            if np.any(h < 0.0):
                i = int(np.argmax(h < 0.0))
                raise config_error(f"durations[{i}]", float(h[i]), "a segment time >= 0 (s)")
            self._check_instants(h)
            self._build(h)
        else:
            limit = positive_vector("vmax", vmax, n, "rad/s or m/s")
            self._fit_to_vmax(limit)

    # -- construction helpers ---------------------------------------------------------

    @staticmethod
    def _method(
        field: str,
        value: object,
        *,
        default: str,
        names: tuple[str, ...],
        shape: tuple[int, int],
        ends: tuple[tuple[str, object], tuple[str, object]],
    ) -> tuple[str, FloatArray | None]:
        """Resolve a method name or an explicit per-point array."""
        if value is None:
            return default, None
        if isinstance(value, str):
            if value not in names:
                expected = " or ".join(repr(x) for x in names) + " or an array"
                raise config_error(field, value, expected)
            return value, None
        arr = as_float_array(field, value)
        if arr.shape != shape:
            raise config_error(f"{field}.shape", arr.shape, f"{shape} (points, joints)")
        check_finite(field, arr)
        for name, end in ends:
            if end is not None:
                raise config_error(
                    name, end, f"None when {field} is an array (it holds the end values)"
                )
        return "given", arr

    def _check_instants(self, h: FloatArray) -> None:
        """Zero-duration segments must join equal points and equal explicit values."""
        for i in np.flatnonzero(h == 0.0):
            pairs: list[tuple[str, FloatArray]] = [("points", self._points)]
            if self._vel_given is not None:
                pairs.append(("via_velocities", self._vel_given))
            if self._acc_given is not None:
                pairs.append(("via_accelerations", self._acc_given))
            for name, arr in pairs:
                if np.any(arr[i] != arr[i + 1]):
                    raise config_error(
                        f"durations[{i}]",
                        0.0,
                        f"> 0 s, since {name}[{i}] = {arr[i].tolist()} != "
                        f"{name}[{i + 1}] = {arr[i + 1].tolist()}; "
                        "a zero-duration segment cannot move",
                    )

    def _build(self, h: FloatArray) -> None:
        """Build the pieces for segment times ``h`` (shape (m,), checked)."""
        # knot group of every point: points joined by zero-duration segments share one
        group = np.concatenate([[0], np.cumsum(h > 0.0)])
        keep = np.concatenate([[0], np.flatnonzero(h > 0.0) + 1])
        hr = h[h > 0.0]
        pr = self._points[keep]
        p = hr.size
        n = self._n

        if p == 0:
            for name, value in (("qd_start", self._v0), ("qd_end", self._vf)):
                if np.any(value != 0.0):
                    raise config_error(
                        name, value, "0 for a path of zero total duration (it cannot move)"
                    )
            vel_r = np.zeros((1, n))
            acc_r = np.zeros((1, n))
        else:
            if self._vel_given is not None:
                vel_r = self._vel_given[keep]
            else:
                vel_r = _planner.via_velocities(self._vel_method, pr, hr, self._v0, self._vf)
            if self._degree == 5:
                if self._acc_given is not None:
                    acc_r = self._acc_given[keep]
                else:
                    acc_r = _planner.via_accelerations(vel_r, hr, self._a0, self._af)
            else:
                acc_r = np.zeros_like(vel_r)

        # every piece in one call of the planner's C (the controller FMU's too)
        coeffs = _planner.pieces(self._degree, pr, hr, vel_r, acc_r) if p else None
        pieces = [PolynomialSegment(coeffs[k], float(hr[k]))
                  for k in range(p)] if coeffs is not None else []

        self._durations = h.copy()
        self._knots = np.concatenate([[0.0], np.cumsum(h)])
        starts = np.concatenate([[0.0], np.cumsum(hr)])
        self._duration = float(starts[-1])
        self._pieces = tuple(pieces)
        self._vel: FloatArray = vel_r[group]
        self._acc: FloatArray | None = acc_r[group] if self._degree == 5 else None
        if coeffs is not None:
            self._starts = np.ascontiguousarray(starts[:-1])
            self._c = coeffs
        else:  # one constant "piece": the only knot
            self._starts = np.zeros(1)
            self._c = np.ascontiguousarray(self._points[:1][None, :, :])
        for arr in (self._durations, self._knots, self._vel, self._points):
            arr.setflags(write=False)
        if self._acc is not None:
            self._acc.setflags(write=False)

    def _fit_to_vmax(self, vmax: FloatArray) -> None:
        """Derive segment times from ``vmax`` and scale them until the path obeys it."""
        for name, arr in (
            ("qd_start", self._v0),
            ("qd_end", self._vf),
            ("via_velocities", self._vel_given),
        ):
            if arr is None:
                continue
            over = np.abs(arr) > vmax
            if np.any(over):
                idx = tuple(int(i) for i in np.argwhere(over)[0])
                j = idx[-1]
                where = "[" + ", ".join(str(i) for i in idx) + "]"
                raise config_error(
                    name + where,
                    float(arr[idx]),
                    f"|value| <= vmax[{j}] = {float(vmax[j])!r}: the limit is unreachable",
                )
        h = np.max(np.abs(np.diff(self._points, axis=0)) / vmax, axis=1)
        self._check_instants(h)
        self._build(h)
        for _ in range(_SCALE_ITERATIONS):
            ratio = float(np.max(self.peak_velocity() / vmax))
            if ratio <= 1.0:
                return
            h = h * (ratio * _SCALE_MARGIN)
            self._build(h)
        raise config_error(
            "vmax",
            vmax,
            f"limits the path can meet by slowing down; after {_SCALE_ITERATIONS} scalings "
            f"a joint still exceeds them by a factor {ratio!r} (check the end and via velocities)",
        )

    # -- interface --------------------------------------------------------------------

    @property
    def duration(self) -> float:
        """Total duration (s), the sum of the segment times."""
        return self._duration

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._n

    @property
    def degree(self) -> int:
        """3 or 5."""
        return self._degree

    @property
    def points(self) -> FloatArray:
        """Via points including start and goal (rad or m), shape (m+1, joints)."""
        return self._points

    @property
    def durations(self) -> FloatArray:
        """Segment times (s), shape (m,), as given or derived (zeros kept)."""
        return self._durations

    @property
    def knot_times(self) -> FloatArray:
        """Time of each via point (s), shape (m+1,), from 0 to :attr:`duration`."""
        return self._knots

    @property
    def via_velocities(self) -> FloatArray:
        """Velocity at each via point (rad/s or m/s), shape (m+1, joints)."""
        return self._vel

    @property
    def via_accelerations(self) -> FloatArray | None:
        """Degree 5: acceleration at each via point, shape (m+1, joints); else None.

        (A C1 cubic has no single acceleration at a via point.)
        """
        return self._acc

    @property
    def segments(self) -> Sequence[PolynomialSegment]:
        """The polynomial pieces of positive duration, in order, each in local time."""
        return self._pieces

    def peak_velocity(self) -> FloatArray:
        """Largest |qd| over the path per joint (rad/s or m/s), shape (joints,).

        Exact up to rounding (from the roots of qdd on every piece).
        """
        if not self._pieces:
            return np.zeros(self._n)
        out: FloatArray = np.max([s.peak_velocity() for s in self._pieces], axis=0)
        return out

    def _evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        return _planner.evaluate(self._starts, self._c, t)
