"""``sim``: the arm's generated RK4 step called in-process, no FMU and no bus.

The reference backend for the contract suite and for controller tests: the same
arithmetic the FMU's co-simulation step runs (``acs_rk4``), with internal steps of
``h_internal`` (s) per servo period. A period is one C call (``acs_plant_period`` of
``models/csrc/plant.c``: the inner RK4 steps, then ``acs_accel_sim`` at the new state),
so Python touches the state once per period; the simulated drives' plant is this
backend too.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.clib import check
from armcosim.models.params import param_table
from armcosim.models.robot import N_JOINTS, RobotSpec, require_dynamics

from ..errors import ConfigError
from .base import ArmBackend, internal_steps

_PARAM_INDEX = {info.name: info.index for info in param_table()}


class _PlantArgs(ctypes.Structure):
    """``acs_plant`` of ``models/csrc/plant.h``: acs_plant_step's arguments."""

    _fields_ = [("k", ctypes.c_void_p), ("x", ctypes.c_void_p), ("tau", ctypes.c_void_p),
                ("h", ctypes.c_void_p), ("qdd", ctypes.c_void_p), ("n", ctypes.c_int)]


class SimBackend(ArmBackend):
    """In-process simulation with the generated RK4 (torque mode).

    Parameters
    ----------
    spec, period, t0:
        See :class:`ArmBackend`.
    h_internal:
        Integration step, s; ``period`` must be a whole multiple of it.
    q0, qd0:
        Initial state (6,); defaults: the middle of each joint's range, at rest.
    """

    name = "sim"

    def __init__(
        self,
        spec: RobotSpec,
        *,
        period: float,
        t0: float = 0.0,
        h_internal: float = 1e-3,
        q0: ArrayLike | None = None,
        qd0: ArrayLike | None = None,
    ) -> None:
        super().__init__(spec, period=period, t0=t0)
        self.n_sub = internal_steps(self.period, h_internal)
        self.h = self.period / self.n_sub
        self.arm: Arm = arm_from_spec(spec)
        q_init = spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        qd_init = np.zeros(N_JOINTS) if qd0 is None else np.asarray(qd0, dtype=float)
        for name, v in (("q0", q_init), ("qd0", qd_init)):
            if v.shape != (N_JOINTS,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{name} = {v!r}: expected {N_JOINTS} finite numbers")
        # without this M⁻¹ of a singular M gives nan or inf silently
        require_dynamics(spec, "the sim backend (forward dynamics)")
        # (q, qd, qdd): acs_plant_step advances x = (q, qd) in place and writes qdd
        # after it; the state's arrays are views of it, so a period costs one C call
        # and no copies (the state is the plant's: a value written into it, as a test
        # poisoning q with NaN does, is where the arm is).
        self._buf = np.zeros(3 * N_JOINTS)
        self._x = self._buf[:2 * N_JOINTS]
        self._x[:N_JOINTS] = q_init
        self._x[N_JOINTS:] = qd_init
        for name, view in (("q", self._buf[:N_JOINTS]), ("qd", self._buf[N_JOINTS:2 * N_JOINTS]),
                           ("qdd", self._buf[2 * N_JOINTS:])):
            setattr(self.state, name, view)
        self.state.stacked = self._buf.reshape(3, N_JOINTS)
        self._h_arr = np.array([self.h])
        self._p0 = self.arm.p.copy()
        # acs_plant_period's argument struct, filled once (the buffers live as long as the
        # backend, and arm.k is updated in place by set_params): a period is one unchecked
        # call with one prebuilt pointer, no conversion of six arguments (see plant.h)
        self._period = self.arm.lib.function("acs_plant_period", checked=False)
        self._period_s = self._plant_args(self.n_sub)
        self._qdd_s = self._plant_args(0)  # n = 0: only qdd at the current state
        self._period_p = ctypes.byref(self._period_s)
        self._qdd_p = ctypes.byref(self._qdd_s)
        self._periods_s: dict[int, _PlantArgs] = {}  # advance_periods(n): n·n_sub steps
        self._periods_p: dict[int, Any] = {}
        self._update_state()

    def reset(self, *, q0: ArrayLike | None = None, qd0: ArrayLike | None = None,
              parameters: Mapping[str, float] | None = None) -> None:
        """Start over at ``t0`` in (``q0``, ``qd0``) with fresh model parameters.

        The parameters are the robot file's, with ``parameters`` (FMU variable names,
        ``{"m[6]": 2.5}``) replacing entries; nothing of an earlier run is kept, so a
        reset backend runs exactly like a new one. Raises ``BackendIOError`` once shut down.
        """
        self._check_open("reset")
        p = self._p0.copy()
        for key, value in (parameters or {}).items():
            if key not in _PARAM_INDEX:
                raise ConfigError(f"parameters.{key}: not a model parameter (see param_table())")
            p[_PARAM_INDEX[key]] = float(value)
        q_init = self.spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        qd_init = np.zeros(N_JOINTS) if qd0 is None else np.asarray(qd0, dtype=float)
        for name, v in (("q0", q_init), ("qd0", qd_init)):
            if v.shape != (N_JOINTS,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{name} = {v!r}: expected {N_JOINTS} finite numbers")
        self.arm.set_params(p)
        self.k = 0
        self._enabled = False
        self._tau[:] = 0.0
        self._x[:N_JOINTS] = q_init
        self._x[N_JOINTS:] = qd_init
        self._update_state()

    def _plant_args(self, n: int) -> _PlantArgs:
        def ptr(a: NDArray[np.float64]) -> ctypes.c_void_p:
            return ctypes.c_void_p(a.ctypes.data)

        return _PlantArgs(k=ptr(self.arm.k), x=ptr(self._x), tau=ptr(self._tau),
                          h=ptr(self._h_arr), qdd=ptr(self._buf[2 * N_JOINTS:]), n=n)

    def _update_state(self) -> None:
        check(self._period(self._qdd_p), "acs_plant_period")
        self.state.t = self.t
        self.state.age = 0

    def _read_state_internal(self) -> None:
        return None

    def _write_torque_internal(self, tau: NDArray[np.float64]) -> None:
        return None

    def _advance_internal(self) -> None:
        rc = self._period(self._period_p)
        if rc:
            check(rc, "acs_plant_period")
        # t0 + (k + 1)·period: ArmBackend.advance increments k next
        self.state.t = self.t0 + (self.k + 1) * self.period

    def advance_periods(self, n: int) -> None:
        """Advance by ``n`` periods with the torque last written, in one C call: the same
        bits as ``n`` calls of :meth:`advance` (the same RK4 steps; the acceleration is
        evaluated once, at the end, instead of after every period)."""
        if self._is_shutdown:
            self._check_open("advance_periods")
        if n == 0:
            return
        if n < 1:
            raise ConfigError(f"advance_periods: n = {n!r}, expected >= 0")
        args = self._periods_p.get(n)
        if args is None:  # built once per count (the drives use one or two)
            struct_ = self._plant_args(n * self.n_sub)
            self._periods_s[n] = struct_
            args = self._periods_p[n] = ctypes.byref(struct_)
        rc = self._period(args)
        if rc:
            check(rc, "acs_plant_period")
        self.count_periods(n)

    def plant_args(self) -> _PlantArgs:
        """A new ``acs_plant`` struct on this backend's own buffers (k, x, tau, h, qdd)
        for a C caller that advances the plant itself (the drive twin's SYNC,
        ``models/csrc/drive.h``); it sets ``n``, and reports each advance with
        :meth:`count_periods`. Valid while the backend lives."""
        return self._plant_args(0)

    def torque_buffer(self) -> NDArray[np.float64]:
        """The (6,) array the plant integrates the torque from (N·m or N), itself: the
        torque a :meth:`plant_args` caller wrote shows here as :meth:`write_torque`'s."""
        return self._tau

    def count_periods(self, n: int) -> None:
        """Book ``n`` periods a :meth:`plant_args` caller advanced: ``k`` and ``t`` as
        after :meth:`advance_periods` (``t = t0 + k·period``)."""
        self.k += n
        self.state.t = self.t0 + self.k * self.period

    def _shutdown_internal(self) -> None:
        return None

