"""The common trajectory interface, sampled paths, and the sampling time grid.

A :class:`Trajectory` maps local time ``t`` (s, 0 at its start) to joint positions,
velocities and accelerations. Joint values are in SI units: rad for revolute joints and
m for prismatic ones (rad/s, m/s; rad/s², m/s²). Arrays are shaped (samples, joints).

The paper (Sobh et al. 2000, section 2.8) computes the path at the *path update rate*,
separately from the servo rate; :meth:`Trajectory.sample` produces those path samples and
:class:`~armcosim.gateway.trajectory.interpolator.PathInterpolator` reconstructs them at
the servo rate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from . import _planner
from ._validate import (
    FloatArray,
    as_float_array,
    check_finite,
    config_error,
    finite_scalar,
    nonneg_scalar,
    positive_scalar,
)

DEFAULT_MAX_SAMPLES = 10_000_000
"""Default cap on the number of samples one :meth:`Trajectory.sample` call may produce."""



def as_times(t: npt.ArrayLike) -> FloatArray:
    """Read query times as a 1-D float64 array, shape (samples,).

    A scalar becomes one sample.

    Raises
    ------
    ConfigError
        If ``t`` is not numeric, has more than one dimension, or holds NaN or inf.
    """
    arr = as_float_array("t", t)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise config_error("t", arr, f"a scalar or a 1-D array of times (s), got shape {arr.shape}")
    check_finite("t", arr)
    return arr


def local_grid(
    duration: float, rate_hz: float, *, max_samples: int = DEFAULT_MAX_SAMPLES
) -> FloatArray:
    """Local sample times ``k / rate_hz`` covering ``[0, duration]``, shape (N+1,).

    Each time is computed from its index, never accumulated, so there is no drift.
    If ``duration * rate_hz`` is an integer N (within 1e-9 of a period, or 1e-12
    relative), the grid is ``k / rate_hz`` for k = 0..N with the last entry replaced by
    exactly ``duration``. Otherwise it is ``k / rate_hz`` for k = 0..floor(duration*rate)
    followed by one extra sample at exactly ``duration``: the last interval is then
    shorter than the period. A zero duration gives the single sample 0.

    Parameters
    ----------
    duration:
        Trajectory duration (s), >= 0.
    rate_hz:
        Sampling rate (Hz), > 0.
    max_samples:
        Refuse grids with more samples than this (guards against a typo'd rate
        exhausting memory).

    Returns
    -------
    numpy.ndarray
        Local times (s), shape (N+1,), strictly increasing, first 0, last ``duration``.

    Raises
    ------
    ConfigError
        If ``duration`` < 0 or not finite, ``rate_hz`` <= 0 or not finite, or the grid
        would exceed ``max_samples``.
    """
    duration = nonneg_scalar("duration", duration, "s")
    rate_hz = positive_scalar("rate_hz", rate_hz, "Hz")
    # the grid rule is the planner's C (acs_path_grid), the controller FMU's too
    n_samples, _ = _planner.grid_size(duration, rate_hz)
    if n_samples > max_samples:
        raise config_error(
            "rate_hz",
            rate_hz,
            f"at most {max_samples} samples over duration {duration!r} s, "
            f"got {n_samples} (lower the rate or raise max_samples)",
        )
    return _planner.grid_times(n_samples, duration, rate_hz)


def sample_times(
    duration: float, rate_hz: float, t0: float = 0.0, *, max_samples: int = DEFAULT_MAX_SAMPLES
) -> FloatArray:
    """Absolute sample times ``t0 + k / rate_hz`` over a trajectory, shape (N+1,).

    The grid rules (exact end point, shorter last interval) are those of
    :func:`local_grid`.

    Parameters
    ----------
    duration:
        Trajectory duration (s), >= 0.
    rate_hz:
        Sampling (path update) rate (Hz), > 0.
    t0:
        Absolute time of the trajectory start (s).
    max_samples:
        Refuse grids with more samples than this.

    Returns
    -------
    numpy.ndarray
        Absolute times (s), shape (N+1,).

    Raises
    ------
    ConfigError
        As :func:`local_grid`, or if ``t0`` is not finite.
    """
    t0 = finite_scalar("t0", t0)
    return t0 + local_grid(duration, rate_hz, max_samples=max_samples)


def _readonly(arr: FloatArray) -> FloatArray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Samples:
    """A trajectory sampled at the path update rate.

    The arrays are copied on construction and made read-only, so a
    :class:`~armcosim.gateway.trajectory.interpolator.PathInterpolator` can keep
    references to them safely.

    Attributes
    ----------
    t:
        Absolute sample times (s), shape (samples,), strictly increasing.
    q:
        Joint positions (rad or m), shape (samples, joints).
    qd:
        Joint velocities (rad/s or m/s), shape (samples, joints).
    qdd:
        Joint accelerations (rad/s² or m/s²), shape (samples, joints).
    rate_hz:
        The nominal rate the samples were taken at (Hz), or ``None`` for an irregular
        grid. Informational only: the interpolator uses ``t``.

    Raises
    ------
    ConfigError
        On construction, if the shapes disagree, a value is not finite, ``t`` is not
        strictly increasing, or there are no samples or no joints.
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    rate_hz: float | None = None

    def __post_init__(self) -> None:
        t = as_times(self.t)
        if t.size == 0:
            raise config_error("t", t, "at least one sample time")
        if np.any(np.diff(t) <= 0.0):
            i = int(np.argmax(np.diff(t) <= 0.0))
            raise config_error(
                f"t[{i + 1}]", float(t[i + 1]), f"strictly increasing times, > t[{i}] = {t[i]!r}"
            )
        arrays: dict[str, FloatArray] = {}
        for name in ("q", "qd", "qdd"):
            arr = as_float_array(name, getattr(self, name))
            if arr.ndim != 2 or arr.shape[0] != t.size or arr.shape[1] == 0:
                raise config_error(
                    f"{name}.shape",
                    arr.shape,
                    f"(samples, joints) = ({t.size}, n) with n >= 1 to match t",
                )
            check_finite(name, arr)
            arrays[name] = arr
        if not arrays["q"].shape == arrays["qd"].shape == arrays["qdd"].shape:
            raise config_error(
                "qd.shape / qdd.shape",
                (arrays["qd"].shape, arrays["qdd"].shape),
                f"both equal to q.shape = {arrays['q'].shape}",
            )
        if self.rate_hz is not None:
            object.__setattr__(self, "rate_hz", positive_scalar("rate_hz", self.rate_hz, "Hz"))
        object.__setattr__(self, "t", _readonly(t))
        for name, arr in arrays.items():
            object.__setattr__(self, name, _readonly(arr))

    @property
    def t0(self) -> float:
        """Time of the first sample (s)."""
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        """Time of the last sample (s)."""
        return float(self.t[-1])

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.q.shape[1])


class Trajectory(ABC):
    """A joint-space trajectory over local time ``[0, duration]``.

    Subclasses implement :attr:`duration`, :attr:`n_joints` and :meth:`_evaluate`
    (which only ever sees times inside ``[0, duration]``); this base class validates
    the query times, holds the start before 0 and the goal after ``duration`` (with
    zero velocity and acceleration), and samples. A Cartesian straight-line path fits
    the same interface: its ``_evaluate`` interpolates the pose and calls inverse
    kinematics.
    """

    @property
    @abstractmethod
    def duration(self) -> float:
        """Duration (s), >= 0."""

    @property
    @abstractmethod
    def n_joints(self) -> int:
        """Number of joints, >= 1."""

    @abstractmethod
    def _evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities, accelerations at local times inside [0, duration].

        Parameters
        ----------
        t:
            Local times (s), shape (samples,), each in ``[0, duration]``.

        Returns
        -------
        tuple of numpy.ndarray
            ``(q, qd, qdd)``, each a new writable array of shape (samples, joints).
        """

    def evaluate(self, t: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate the trajectory at local times.

        Before 0 the start position is held and after :attr:`duration` the goal
        position, both with zero velocity and acceleration. At exactly 0 and
        ``duration`` the trajectory's own boundary values are returned (which may be
        non-zero velocities, e.g. for a cubic with given end velocities).

        Parameters
        ----------
        t:
            Local time (s): a scalar, or a 1-D array of any length and order.

        Returns
        -------
        tuple of numpy.ndarray
            ``(q, qd, qdd)`` in rad or m, rad/s or m/s, rad/s² or m/s²; each shaped
            (samples, joints), with samples = 1 for a scalar ``t``.

        Raises
        ------
        ConfigError
            If ``t`` is non-numeric, more than 1-D, NaN or infinite.
        """
        times = as_times(t)
        duration = self.duration
        q, qd, qdd = self._evaluate(np.clip(times, 0.0, duration))
        outside = (times < 0.0) | (times > duration)
        if np.any(outside):
            qd[outside] = 0.0
            qdd[outside] = 0.0
        return q, qd, qdd

    def sample(
        self, rate_hz: float, t0: float = 0.0, *, max_samples: int = DEFAULT_MAX_SAMPLES
    ) -> Samples:
        """Sample the trajectory at the path update rate.

        The sample k is taken at local time ``k / rate_hz`` and stamped with absolute
        time ``t0 + k / rate_hz`` (computed from k, never accumulated), for
        k = 0..N. Both end points are included: the last sample is always at exactly
        ``t0 + duration``; if the duration is not a whole number of periods, that last
        interval is shorter than ``1 / rate_hz`` (see :func:`local_grid`).

        Parameters
        ----------
        rate_hz:
            Path update rate (Hz), > 0.
        t0:
            Absolute time at which the trajectory starts (s).
        max_samples:
            Refuse to produce more samples than this.

        Returns
        -------
        Samples
            Times shape (N+1,), and q, qd, qdd shaped (N+1, joints).

        Raises
        ------
        ConfigError
            If ``rate_hz`` <= 0 or not finite, ``t0`` is not finite, or the grid would
            exceed ``max_samples``.
        """
        t0 = finite_scalar("t0", t0)
        tau = local_grid(self.duration, rate_hz, max_samples=max_samples)
        q, qd, qdd = self.evaluate(tau)
        return Samples(t=t0 + tau, q=q, qd=qd, qdd=qdd, rate_hz=float(rate_hz))
