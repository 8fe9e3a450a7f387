"""The servo step: configuration, validation and the ctypes binding of ``acs_servo_step``."""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.arm import Arm
from armcosim.models.clib import pointer_arg

from ..checks import Checker
from ..errors import ConfigError, GatewayError

N = 6
SERVO_ABI = 1  # must equal ACS_SERVO_ABI in models/csrc/servo.h
LAWS = {"pid": 0, "pid_gravity": 1, "computed_torque": 2}
_RC = {1: "unknown control law", 2: "a generated model function failed",
       3: "work vectors too small for the generated code", 4: "the torque is not finite"}

_D6 = ctypes.c_double * N


class _ServoStruct(ctypes.Structure):
    _fields_ = [
        ("law", ctypes.c_int),
        ("d_on_measurement", ctypes.c_int),
        ("dt", ctypes.c_double),
        ("kp", _D6), ("ki", _D6), ("kd", _D6), ("kff", _D6),
        ("tau_max", _D6), ("i_max", _D6),
        ("integ", _D6),
        ("tau_raw", _D6),
        ("saturated", ctypes.c_int),
    ]


GAIN_KEYS = ("kp", "ki", "kd", "kff")


@dataclass(frozen=True)
class Gains:
    """Per-joint gains; units depend on the law (see ``models/csrc/servo.h``).

    PID: kp N·m/rad, ki N·m/(rad·s), kd N·m·s/rad, kff kg·m² (acceleration
    feed-forward). Computed torque: kp 1/s², ki 1/s³, kd 1/s (kff unused).
    """

    kp: tuple[float, ...]
    ki: tuple[float, ...]
    kd: tuple[float, ...]
    kff: tuple[float, ...] = (0.0,) * N

    @classmethod
    def from_config(cls, prefix: str, data: dict[str, object]) -> Gains:
        """Gains from a config table, e.g. ``{kp = [...], ki = 0, kd = [...]}``.

        Raises a ``ConfigError`` listing every problem (unknown or missing keys, wrong
        types, negative or non-finite gains), each naming ``prefix.key[joint]``.
        """
        c = Checker()
        c.known(prefix, data, GAIN_KEYS)
        gains = cls.check(c, prefix, data)
        c.done()
        assert gains is not None
        return gains

    @classmethod
    def check(cls, c: Checker, prefix: str, data: Mapping[str, object]) -> Gains | None:
        """The gains of ``data`` (other keys ignored), problems recorded in ``c``."""
        vals: dict[str, tuple[float, ...] | None] = {}
        for key in GAIN_KEYS:
            if key not in data:
                if key in ("kp", "kd"):
                    c.missing(f"{prefix}.{key}", "a gain >= 0 or a list of 6 (one per joint)")
                    vals[key] = None
                else:
                    vals[key] = (0.0,) * N
                continue
            vals[key] = c.six(f"{prefix}.{key}", data[key], minimum=0.0)
        kp, ki, kd, kff = (vals[k] for k in GAIN_KEYS)
        if kp is None or ki is None or kd is None or kff is None:
            return None
        return cls(kp=kp, ki=ki, kd=kd, kff=kff)


@dataclass(frozen=True)
class ServoConfig:
    """What one servo needs: law, gains, period (s), saturation and integrator bounds."""

    law: str
    gains: Gains
    dt: float
    tau_max: tuple[float, ...]
    i_max: tuple[float, ...] = field(default=(math.inf,) * N)
    d_on_measurement: bool = False

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ConfigError(f"controller.law = {self.law!r}: expected one of {sorted(LAWS)}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"servo period = {self.dt!r} s: expected a finite period > 0")
        for name in ("tau_max", "i_max"):
            vals = getattr(self, name)
            if len(vals) != N:
                raise ConfigError(f"{name}: expected {N} values, got {len(vals)}")
            for i, v in enumerate(vals):
                if not v > 0:
                    raise ConfigError(f"{name}[{i + 1}] = {v!r}: expected a bound > 0")
        if any(not math.isfinite(v) for v in self.tau_max):
            raise ConfigError(f"tau_max = {self.tau_max}: expected finite bounds")


class Servo:
    """One servo loop around an arm: call :meth:`step` once per servo period.

    ``step`` writes the saturated torque into ``self.tau`` (6,) and returns the bit
    mask of saturated joints (0 when none). Inputs are (6,) float64 arrays.
    """

    def __init__(self, arm: Arm, config: ServoConfig) -> None:
        lib = arm.lib
        if int(lib.function("acs_servo_abi")()) != SERVO_ABI:
            raise GatewayError(f"servo ABI of {arm.library} is not {SERVO_ABI}; rebuild it")
        self.arm = arm
        self.config = config
        self._s = _ServoStruct()
        self._s.law = LAWS[config.law]
        self._s.d_on_measurement = int(config.d_on_measurement)
        self._s.dt = config.dt
        g = config.gains
        for name, vals in (("kp", g.kp), ("ki", g.ki), ("kd", g.kd), ("kff", g.kff),
                           ("tau_max", config.tau_max),
                           ("i_max", tuple(min(v, 1e300) for v in config.i_max))):
            arr = getattr(self._s, name)
            for i, v in enumerate(vals):
                arr[i] = v
        self.tau = np.zeros(N)
        #: live view of the last unsaturated torque (no copy), N·m or N
        self.tau_raw_view: NDArray[np.float64] = np.ctypeslib.as_array(self._s.tau_raw)
        # unchecked: one call per servo period with prebuilt pointer arguments
        self._fn = lib.function("acs_servo_step", checked=False)
        self._reset = lib.function("acs_servo_reset")
        self._sp = ctypes.byref(self._s)
        self._k = arm.k
        self._ptau = pointer_arg(self.tau.ctypes.data)
        self._pk = pointer_arg(self._k.ctypes.data)
        self._ptrs: dict[int, tuple[NDArray[np.float64], Any]] = {}
        self._bound: tuple[Any, ...] = (None,) * 6  # step's last arrays and their call
        self.reset()

    def limits_checker(
        self, limits: NDArray[np.float64]
    ) -> Callable[[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]], int]:
        """A compiled limit check (``acs_servo_limits``) for :meth:`Supervisor.use_fast_check`.

        ``limits`` is (24,): q_lo, q_hi, qd_max, e_max per joint (inf disables one).
        """
        lim = np.ascontiguousarray(limits, dtype=np.float64)
        if lim.shape != (4 * N,):
            raise GatewayError(f"limits: expected {4 * N} values, got {lim.shape}")
        fn = self.arm.lib.function("acs_servo_limits", checked=False)  # per step
        plim = pointer_arg(lim.ctypes.data)
        ptr = self._ptr
        # the arguments of the last call, reused while the same arrays come back (the
        # loop passes the backend's state and its own error buffer every step)
        last: list[Any] = [None, None, None, None]

        def check(q: NDArray[np.float64], qd: NDArray[np.float64],
                  e: NDArray[np.float64]) -> int:
            if q is not last[0] or qd is not last[1] or e is not last[2]:
                last[:] = [q, qd, e, (ptr(q), ptr(qd), ptr(e), plim, lim)]
            args = last[3]
            return int(fn(args[0], args[1], args[2], args[3]))  # args[4]: keeps lim alive

        return check

    def reset(self) -> None:
        """Zero the integrators."""
        self._reset(self._sp)

    def set_gains(self, gains: Gains) -> None:
        """Change gains between two steps, bumplessly.

        The integral term ``ki·∫e`` is kept continuous across a change of ``ki`` by
        rescaling the stored ``∫e`` (when the new ``ki`` is 0 the integral is kept
        for later). kp and kd act on the current error only, so they need nothing.
        """
        for i, ki_new in enumerate(gains.ki):
            ki_old = self._s.ki[i]
            if ki_new > 0 and ki_old > 0:
                self._s.integ[i] *= ki_old / ki_new
        for name in ("kp", "ki", "kd", "kff"):
            arr = getattr(self._s, name)
            for i, v in enumerate(getattr(gains, name)):
                arr[i] = v
        self.config = replace(self.config, gains=gains)

    @property
    def integral(self) -> NDArray[np.float64]:
        """∫e dt per joint (rad·s or m·s), a copy."""
        return np.array(self._s.integ[:])

    @property
    def tau_raw(self) -> NDArray[np.float64]:
        """The last torque before saturation, N·m or N, a copy."""
        return np.array(self._s.tau_raw[:])

    def _ptr(self, x: NDArray[np.float64]) -> Any:
        # The loop passes the same few buffers every step (the backend's state, the
        # interpolator's outputs): their addresses are looked up, not rebuilt.
        entry = self._ptrs.get(id(x))
        if entry is None or entry[0] is not x:
            if x.dtype != np.float64 or x.shape != (N,) or not x.flags.c_contiguous:
                raise GatewayError(f"servo input: expected a contiguous float64 ({N},) array, "
                                   f"got {x.dtype} {x.shape}")
            if len(self._ptrs) > 64:
                self._ptrs.clear()
            entry = (x, pointer_arg(x.ctypes.data))  # x kept alive by the entry
            self._ptrs[id(x)] = entry
        return entry[1]

    def step(
        self,
        q: NDArray[np.float64],
        qd: NDArray[np.float64],
        q_ref: NDArray[np.float64],
        qd_ref: NDArray[np.float64],
        qdd_ref: NDArray[np.float64],
    ) -> int:
        """One servo period: updates ``self.tau``; returns the saturation bit mask.

        Inputs are contiguous float64 (6,) arrays.
        """
        # the loop passes the same five arrays step after step (the backend's state, the
        # interpolator's or the stop ramp's outputs): their call is built once per set
        b = self._bound
        if (q is not b[0] or qd is not b[1] or q_ref is not b[2] or qd_ref is not b[3]
                or qdd_ref is not b[4]):
            ptr = self._ptr
            b = self._bound = (q, qd, q_ref, qd_ref, qdd_ref,
                               (self._sp, self._pk, ptr(q), ptr(qd), ptr(q_ref), ptr(qd_ref),
                                ptr(qdd_ref), self._ptau))
        rc = self._fn(*b[5])
        if rc != 0:
            raise GatewayError(f"servo step failed: {_RC.get(rc, f'code {rc}')}")
        return int(self._s.saturated)
