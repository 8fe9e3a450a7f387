"""The one interface every arm backend implements (after python-can's ``BusABC``).

A backend is one arm, simulated or real. Units: rad or m, rad/s or m/s, N·m or N;
joint arrays have shape (6,). Time is ``t = t0 + k·period`` and is kept here, never
accumulated. Use a backend inside ``with``: ``shutdown`` is idempotent and, for
hardware, disables the drives before the bus is released.

Where waiting happens: only in :meth:`ArmBackend.advance`. Lockstep backends (``sim``,
``fmu``) compute the next state there and never wait; bus backends send the SYNC and
wait for the drives' feedback at most their ``feedback_timeout``, and an axis whose
feedback did not come keeps its predicted state with ``state.age > 0``; after
``watchdog_cycles`` such periods the backend latches a fault (:attr:`fault`, an event
naming the node) and quick-stops every axis. :meth:`read_state` never blocks: it
returns the state :meth:`advance` measured.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from types import TracebackType
from typing import ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from ..errors import BackendIOError, BackendNotAvailableError, ConfigError, SafetyLimitError
from ..events import Event

# ndarray.all() goes through a Python-level helper of numpy's; the ufunc's reduce is the
# same test in one C call (write_torque runs it every servo step)
_all = np.logical_and.reduce


@dataclass
class JointState:
    """The latest measured state. Backends update the arrays in place (no allocation)."""

    t: float = 0.0  # s
    q: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_JOINTS))
    qd: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_JOINTS))
    qdd: NDArray[np.float64] = field(default_factory=lambda: np.zeros(N_JOINTS))
    age: int = 0  # servo periods since this feedback was fresh (0: fresh)
    #: (3, joints) view whose rows are q, qd, qdd, for a backend that keeps them back to
    #: back in one buffer (the recorder then copies the three in one go); else None
    stacked: NDArray[np.float64] | None = None


def internal_steps(period: float, h_internal: object, what: str = "h_internal") -> int:
    """The number of internal steps ``period / h_internal`` (a whole number >= 1), s/s.

    One check for every backend that integrates inside a servo period (``sim``, ``fmu``).

    Raises
    ------
    ConfigError
        Naming ``what`` if ``h_internal`` is not a finite step > 0 or the period is not
        a whole multiple of it (to 1e-9 relative).
    """
    if not (isinstance(h_internal, int | float) and not isinstance(h_internal, bool)
            and math.isfinite(h_internal) and h_internal > 0):
        raise ConfigError(f"{what} = {h_internal!r} s: expected a finite step > 0")
    ratio = period / h_internal
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        raise ConfigError(f"period = {period!r} s: expected a whole multiple of {what} = "
                          f"{h_internal!r} s")
    return round(ratio)


class ArmBackend(ABC):
    """Abstract arm: ``enable``, ``read_state``, ``write_torque``, ``advance``, ``shutdown``.

    Parameters
    ----------
    spec:
        The robot (limits come from it).
    period:
        Servo period in s: each :meth:`advance` moves time by exactly this.
    t0:
        Start time, s.
    """

    name: ClassVar[str] = ""
    #: command modes this backend accepts: "torque" (always) and possibly "position".
    modes: ClassVar[frozenset[str]] = frozenset({"torque"})

    #: True until the base constructor has finished (as python-can's ``BusABC``): a
    #: backend whose construction failed counts as shut down, and nothing is released twice
    _is_shutdown: bool = True

    def __init__(self, spec: RobotSpec, *, period: float, t0: float = 0.0) -> None:
        if not (isinstance(period, int | float) and math.isfinite(period) and period > 0):
            raise ConfigError(f"period = {period!r} s: expected a finite servo period > 0")
        self.spec = spec
        self.period = float(period)
        self.t0 = float(t0)
        self.k = 0
        self.state = JointState(t=self.t0)
        self.tau_limit = np.array(
            [j.tau_max if j.tau_max is not None else math.inf for j in spec.joints]
        )
        self._tau = np.zeros(N_JOINTS)
        self._tau_abs = np.zeros(N_JOINTS)
        self._tau_ok = np.zeros(N_JOINTS, dtype=bool)
        self._q_cmd = np.zeros(N_JOINTS)
        self._qd_cmd = np.zeros(N_JOINTS)
        self._enabled = False
        self._is_shutdown = False  # last: the backend is open from here on

    @property
    def t(self) -> float:
        """Current time, s: ``t0 + k·period``."""
        return self.t0 + self.k * self.period

    @property
    def is_shutdown(self) -> bool:
        """True once :meth:`shutdown` has run."""
        return self._is_shutdown

    def enable(self) -> None:
        """Make the arm ready to take commands (hardware: CiA 402 enable operation)."""
        self._check_open("enable")
        self._enable_internal()
        self._enabled = True

    def read_state(self) -> JointState:
        """The state at the current time, as the last :meth:`advance` measured it.

        Never blocks (waiting is :meth:`advance`'s): ``age`` says how many periods old
        the feedback is (0: fresh this period).
        """
        if self._is_shutdown:  # the test inline: a call per step costs more
            self._check_open("read_state")
        self._read_state_internal()
        return self.state

    @property
    def commanded(self) -> NDArray[np.float64]:
        """The torque (6,) the arm last received, N·m or N: read back from where it went
        (the FMU's inputs, the plant's), a copy. A refused :meth:`write_torque` leaves it."""
        return self._tau.copy()

    def write_torque(self, tau: ArrayLike) -> None:
        """Command joint torques (6,) for the next period.

        Raises ``SafetyLimitError`` before anything is written if a value is not
        finite or exceeds the joint's ``tau_max``.
        """
        if self._is_shutdown:  # the test inline: a call per step costs more
            self._check_open("write_torque")
        arr = np.asarray(tau, dtype=np.float64)
        if arr.shape != (N_JOINTS,):
            raise SafetyLimitError(f"tau: expected shape ({N_JOINTS},), got {arr.shape}")
        np.abs(arr, out=self._tau_abs)
        if not _all(np.less_equal(self._tau_abs, self.tau_limit, out=self._tau_ok)):
            over = ~self._tau_ok  # also true for NaN
            j = int(np.argmax(over))
            raise SafetyLimitError(
                f"tau[{j + 1}] = {float(arr[j])!r} N·m exceeds joint {j + 1}'s limit "
                f"±{self.tau_limit[j]:g} N·m; nothing was written"
            )
        self._tau[:] = arr
        self._write_torque_internal(self._tau)

    @property
    def command_mode(self) -> str:
        """What the control loop writes each period: ``"torque"`` or ``"position"``."""
        return "torque"

    def write_position(self, q: ArrayLike, qd: ArrayLike) -> None:
        """Command joint positions and velocities (6,) for the next period (position mode).

        The drive closes the position loop (CiA 402 cyclic synchronous position).
        Raises ``BackendNotAvailableError`` unless ``"position" in modes``, and
        ``SafetyLimitError`` before anything is written if a value is not finite,
        ``q`` leaves the joint range or ``|qd|`` exceeds ``qd_max``.
        """
        self._check_open("write_position")
        if "position" not in self.modes:
            raise BackendNotAvailableError(
                f"{self.name}.write_position: this backend takes torque commands only "
                f"(modes: {', '.join(sorted(self.modes))})")
        q_arr = np.asarray(q, dtype=np.float64)
        qd_arr = np.asarray(qd, dtype=np.float64)
        for what, arr in (("q", q_arr), ("qd", qd_arr)):
            if arr.shape != (N_JOINTS,):
                raise SafetyLimitError(f"{what}: expected shape ({N_JOINTS},), got {arr.shape}")
        qlim = self.spec.qlim
        out = ~((q_arr >= qlim[:, 0]) & (q_arr <= qlim[:, 1]))  # also true for NaN
        if out.any():
            j = int(np.argmax(out))
            raise SafetyLimitError(
                f"q[{j + 1}] = {float(q_arr[j])!r} is outside joint {j + 1}'s range "
                f"[{qlim[j, 0]:g}, {qlim[j, 1]:g}]; nothing was written")
        qd_max = np.array([jt.qd_max if jt.qd_max is not None else math.inf
                           for jt in self.spec.joints])
        over = ~(np.abs(qd_arr) <= qd_max)
        if over.any():
            j = int(np.argmax(over))
            raise SafetyLimitError(
                f"qd[{j + 1}] = {float(qd_arr[j])!r} exceeds joint {j + 1}'s limit ±{qd_max[j]:g}; "
                "nothing was written")
        self._q_cmd[:] = q_arr
        self._qd_cmd[:] = qd_arr
        self._write_position_internal(self._q_cmd, self._qd_cmd)

    @property
    def fault(self) -> str:
        """The latched fault that stopped the arm ("" if none); cleared only by a reset."""
        return ""

    def cycle_timing(self) -> dict[str, float]:
        """The backend's own cycle statistics (periods in ms, counts as floats).

        A backend whose cycle is paced by a clock of its own (a CAN bus's SYNC) reports
        there what the other side saw; ``missed_cycles`` in it counts into the run's.
        Empty for backends that step in lockstep with the loop.
        """
        return {}

    def take_events(self) -> list[Event]:
        """Events the backend found since the last call (faults, quick stops), oldest first."""
        return []

    def advance(self) -> None:
        """Advance by one servo period: the only call that waits.

        Simulation: integrate (no waiting). Hardware: SYNC, then wait for the feedback
        at most ``feedback_timeout`` s; missing feedback ages the state (see the
        module docstring), it does not raise.
        """
        if self._is_shutdown:  # the test inline: a call per step costs more
            self._check_open("advance")
        self._advance_internal()
        self.k += 1

    def advance_periods(self, n: int) -> None:
        """Advance by ``n`` servo periods with the torque last written: the same as ``n``
        calls of :meth:`advance` (a backend may do it in one call: ``sim`` does)."""
        for _ in range(n):
            self.advance()

    def shutdown(self) -> None:
        """Stop and release everything. Idempotent; hardware disables drives first."""
        if self._is_shutdown:
            return
        self._is_shutdown = True
        self._shutdown_internal()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()

    def _check_open(self, what: str) -> None:
        if self._is_shutdown:
            raise BackendIOError(f"{self.name}.{what}: the backend is shut down")

    # ---- what a backend implements
    def _enable_internal(self) -> None:
        """Hardware: switch on and enable; simulation: nothing."""
        return None

    @abstractmethod
    def _read_state_internal(self) -> None:
        """Fill ``self.state`` (t, q, qd, qdd, age) in place, without waiting."""

    @abstractmethod
    def _write_torque_internal(self, tau: NDArray[np.float64]) -> None:
        """Send the checked torques."""

    def _write_position_internal(self, q: NDArray[np.float64], qd: NDArray[np.float64]) -> None:
        """Send the checked position command (backends with ``"position"`` in ``modes``)."""
        raise BackendNotAvailableError(f"{self.name}: position commands are not implemented")

    @abstractmethod
    def _advance_internal(self) -> None:
        """Move the arm from t to t + period."""

    @abstractmethod
    def _shutdown_internal(self) -> None:
        """Release resources (called once)."""
