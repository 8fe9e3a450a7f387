"""``sim``: the arm's generated RK4 step called in-process, no FMU and no bus.

The reference backend for the contract suite and for controller tests: the same
arithmetic the FMU's co-simulation step runs (``acs_rk4``), with internal steps of
``h_internal`` (s) per servo period.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.params import param_table
from armcosim.models.robot import N_JOINTS, RobotSpec

from ..errors import ConfigError
from .base import ArmBackend, internal_steps

_PARAM_INDEX = {info.name: info.index for info in param_table()}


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
        self._x = np.zeros(2 * N_JOINTS)  # (q, qd), updated in place by acs_rk4
        self._x[:N_JOINTS] = q_init
        self._x[N_JOINTS:] = qd_init
        self._h_arr = np.array([self.h])
        self._fn = self.arm.function("rk4")
        self._accel = self.arm.function("accel_sim")
        self._p0 = self.arm.p.copy()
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

    def _update_state(self) -> None:
        q, qd = self._x[:N_JOINTS], self._x[N_JOINTS:]
        self.state.t = self.t
        self.state.q[:] = q
        self.state.qd[:] = qd
        (qdd,) = self._accel([q.copy(), qd.copy(), self._tau, self.arm.k], 1)
        self.state.qdd[:] = qdd[0]
        self.state.age = 0

    def _read_state_internal(self) -> None:
        return None

    def _write_torque_internal(self, tau: NDArray[np.float64]) -> None:
        return None

    def _advance_internal(self) -> None:
        q, qd = self._x[:N_JOINTS].copy(), self._x[N_JOINTS:].copy()
        for _ in range(self.n_sub):
            q1, qd1 = self._fn([q, qd, self._tau, self._h_arr, self.arm.k], 1)
            q, qd = q1[0], qd1[0]
        self._x[:N_JOINTS] = q
        self._x[N_JOINTS:] = qd
        self.state.t = self.t + self.period  # ArmBackend.advance increments k next
        self.state.q[:] = q
        self.state.qd[:] = qd
        (qdd,) = self._accel([q, qd, self._tau, self.arm.k], 1)
        self.state.qdd[:] = qdd[0]

    def _shutdown_internal(self) -> None:
        return None

