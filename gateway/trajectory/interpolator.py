"""Servo-rate reconstruction of a path sampled at the path update rate.

The paper (Sobh et al. 2000, section 2.8, figure 5) runs two loops: the trajectory
generator updates the set-point at the *path update rate*, the controller runs at the
(faster) servo rate. :class:`PathInterpolator` fills the gap between path samples.

Interpolation on the interval ``[t_i, t_i+1]``, with ``h = t_i+1 - t_i`` and
``s = (t - t_i) / h``:

* ``q``: cubic Hermite through ``q_i, q_i+1`` with slopes ``qd_i, qd_i+1``, so it uses
  the path's own velocities and is exact for any cubic (the paper's segments);
  error <= h^4 / 384 * max|q''''|.
* ``qd``: the time derivative of that Hermite cubic, so the commanded velocity is
  exactly the derivative of the commanded position and matches ``qd_i`` at the samples;
  error <= sqrt(3) / 216 * h^3 * max|q''''|.
* ``qdd``: linear between ``qdd_i`` and ``qdd_i+1``. The Hermite's own second
  derivative would not reproduce the sampled accelerations (it jumps at every sample);
  linear interpolation does, and keeps the feed-forward continuous;
  error <= h^2 / 8 * max|q''''|.

Before the first sample the first position is held and after the last the last
position, with zero velocity and acceleration (as :meth:`Trajectory.evaluate` does).

The interpolation is the planner's C (``models/csrc/planner.c``: ``acs_interp_coeffs``
once per path interval, ``acs_interp_eval`` per call), which the controller FMU runs
too; this class finds the interval and holds the ends.
"""

from __future__ import annotations

import ctypes
import math
from bisect import bisect_right

import numpy as np

from armcosim.models import clib

from . import _planner
from ._validate import FloatArray, config_error
from .base import Samples


class PathInterpolator:
    """Evaluate sampled path set-points at arbitrary (servo) times, without allocating.

    The returned arrays are pre-allocated, read-only views that every call overwrites:
    copy them if they must outlive the next call. Per call, the only work is one C call
    (``acs_interp_eval``) into the output buffer; the interval's coefficients are
    rebuilt (``acs_interp_coeffs``) only when the time moves to another path interval,
    i.e. at the path rate.

    Parameters
    ----------
    samples:
        The path samples (e.g. from :meth:`Trajectory.sample`); any strictly
        increasing time grid.
    """

    def __init__(self, samples: Samples) -> None:
        if not isinstance(samples, Samples):
            raise config_error("samples", type(samples).__name__, "a Samples instance")
        n = samples.n_joints
        self._samples = samples
        self._n = n
        self._t: list[float] = samples.t.tolist()
        self._t0 = float(self._t[0])
        self._t_last = float(self._t[-1])
        self._n_intervals = len(self._t) - 1
        # rows (q_k, qd_k, qdd_k) per sample, so two consecutive samples are one (6, n) view
        self._data = np.ascontiguousarray(
            np.stack([samples.q, samples.qd, samples.qdd], axis=1)
        )  # (samples, 3, n)
        self._buf = np.zeros(3 * n)
        self._out = self._buf.reshape(3, n)
        views = []
        for r in range(3):
            v = self._out[r]
            v.flags.writeable = False
            views.append(v)
        self._result = (views[0], views[1], views[2])
        stacked = self._out.view()
        stacked.flags.writeable = False
        #: (3, joints) read-only view whose rows are the arrays :meth:`at` returns
        #: (q, qd, qdd), for a caller that copies the three at once
        self.stacked = stacked
        # (power p of s, output r, joint) per row 3 p + r: acs_interp_coeffs' layout
        self._coef = np.zeros((12, n))
        lib = _planner.library()
        self._coeffs_fn = lib.function("acs_interp_coeffs")
        # per call: prebuilt arguments, no argtypes conversion (clib.Library.function)
        self._eval_fn = lib.function("acs_interp_eval", checked=False)
        self._eval_n = ctypes.c_int(n)
        self._coef_addr = self._coef.ctypes.data
        self._eval_coef = clib.pointer_arg(self._coef_addr)
        self._eval_out = clib.pointer_arg(self._buf.ctypes.data)
        self._data_addr = self._data.ctypes.data
        self._node_bytes = 3 * n * self._data.itemsize
        self._h = 1.0
        self._i = -1
        self._t_lo = math.inf
        self._t_hi = -math.inf
        self._hold_first = np.concatenate([samples.q[0], np.zeros(2 * n)])
        self._hold_last = np.concatenate([samples.q[-1], np.zeros(2 * n)])
        self._exact_last = self._data[-1].reshape(-1).copy()

    @property
    def samples(self) -> Samples:
        """The path samples being interpolated."""
        return self._samples

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._n

    @property
    def t_start(self) -> float:
        """Time of the first path sample (s)."""
        return self._t0

    @property
    def t_end(self) -> float:
        """Time of the last path sample (s)."""
        return self._t_last

    def _enter(self, i: int) -> None:
        """Make interval i current: coefficients of (q, qd, qdd) as polynomials in s."""
        lo, hi = self._t[i], self._t[i + 1]
        h = hi - lo
        self._coeffs_fn(self._n, h, self._data_addr + i * self._node_bytes, self._coef_addr)
        self._i, self._t_lo, self._t_hi, self._h = i, lo, hi, h

    def at(
        self, t_or_k: float, servo_period: float | None = None, /
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Set-point at time ``t``, or at servo step ``k``: ``t = t_start + k * servo_period``.

        Parameters
        ----------
        t_or_k:
            Absolute time (s) if ``servo_period`` is omitted, else the servo step index k
            (computed as ``t_start + k * servo_period``, never accumulated).
        servo_period:
            Servo period (s), > 0.

        Returns
        -------
        tuple of numpy.ndarray
            ``(q, qd, qdd)``, each shape (joints,), in rad or m, rad/s or m/s,
            rad/s² or m/s². Read-only views overwritten by the next call.

        Raises
        ------
        ConfigError
            If the time is NaN or infinite, or ``servo_period`` is not a finite value > 0.
        """
        if servo_period is None:
            t = float(t_or_k)
        else:
            if not 0.0 < servo_period < math.inf:
                raise config_error("servo_period", servo_period, "a finite value > 0 (s)")
            t = self._t0 + t_or_k * servo_period
        if not self._t_lo <= t < self._t_hi:
            if not math.isfinite(t):
                raise config_error("t", t, "a finite time (s)")
            if t < self._t0:
                self._buf[:] = self._hold_first
                return self._result
            if t >= self._t_last:
                self._buf[:] = self._exact_last if t == self._t_last else self._hold_last
                return self._result
            self._enter(bisect_right(self._t, t) - 1)
        self._eval_fn(self._eval_n, self._eval_coef, ctypes.c_double((t - self._t_lo) / self._h),
                      self._eval_out)
        return self._result
