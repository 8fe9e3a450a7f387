"""Cartesian straight-line tool paths, through the closed-form inverse kinematics.

The tool moves on the straight line from ``T0`` to ``T1`` while its orientation
turns about one fixed axis (slerp), both along the same quintic time scaling
``s(t) = 10u³ − 15u⁴ + 6u⁵`` (u = t/T: at rest at both ends). Joint values come
from the closed-form IK — the branch nearest to the previous sample, starting at
``q_start`` — and joint rates from the inverse velocity and acceleration
kinematics (paper eqs. 16, 18). A path that leaves the workspace, crosses a
singularity or would need a branch switch is refused when it is built, with the
place along the path where it happens. The arithmetic is ``models/csrc/cartesian.c``
(in the arm type's library and in the controller FMU): one source.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import numpy.typing as npt

from armcosim.models.arm import Arm
from armcosim.models.clib import doubles as _p
from armcosim.models.errors import ModelEvalError

from ..errors import ConfigError
from .base import Trajectory

FloatArray = npt.NDArray[np.float64]

#: smallest singular value of J allowed along the path (J's mixed m / rad units;
#: cartesian.h ACS_CART_SIGMA_MIN)
SIGMA_MIN = 1e-3
#: points per path checked when the path is built, plus both ends (ACS_CART_CHECK_POINTS)
CHECK_POINTS = 400
#: joint jump (rad or m) between neighbouring check points taken as a branch switch
#: (ACS_CART_BRANCH_JUMP)
BRANCH_JUMP = 0.2
_UNREACHABLE, _SINGULAR, _BRANCH = 1, 2, 3  # cartesian.h ACS_CART_*


def _rigid(name: str, T: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(T, dtype=np.float64)
    if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: expected a finite 4x4 pose, got shape {arr.shape}")
    R = arr[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0 \
            or not np.allclose(arr[3], [0, 0, 0, 1]):
        raise ConfigError(f"{name}: not a rigid transform (orthonormal R, det +1, last row "
                          "0 0 0 1)")
    return arr


class CartesianLine(Trajectory):
    """Straight tool line with orientation slerp, sampled through the arm's IK.

    The planning (branch table, workspace, singularity and branch-switch checks) and the
    evaluation are ``models/csrc/cartesian.c`` (``acs_cart_plan``, ``acs_cart_eval``) in
    the arm type's library, the C the controller FMU compiles in; this class checks the
    arguments and words the refusals.

    Parameters
    ----------
    arm:
        The robot (its library's IK, FK and Jacobians, and its kernel constants).
    T1:
        Goal tool pose in the world frame, (4, 4).
    duration:
        Time for the motion, s (> 0).
    q_start:
        Joint values at the start (6,): they fix the IK branch; the start pose is
        ``arm.fkine(q_start)``.
    sigma_min:
        Refuse the path where the smallest singular value of J drops below this.
    """

    def __init__(self, arm: Arm, T1: npt.ArrayLike, duration: float, *,
                 q_start: npt.ArrayLike, sigma_min: float = SIGMA_MIN) -> None:
        if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
            raise ConfigError(f"duration = {duration!r}: expected a time > 0 s")
        q0 = np.asarray(q_start, dtype=np.float64)
        if q0.shape != (6,) or not np.all(np.isfinite(q0)):
            raise ConfigError(f"q_start: expected 6 finite joint values, got {q_start!r}")
        if not (isinstance(sigma_min, int | float) and math.isfinite(sigma_min)
                and sigma_min >= 0):
            raise ConfigError(f"sigma_min = {sigma_min!r}: expected a finite number >= 0")
        self.arm = arm
        self._T = float(duration)
        self.T1 = _rigid("T1", T1)
        self.q_start = q0
        self.sigma_min = float(sigma_min)
        lib = arm.lib
        self._fn = {name: lib.function(f"acs_cart_{name}")
                    for name in ("plan", "pose", "scaling", "eval")}
        size = int(lib.function("acs_cart_line_size")())
        self._line = np.zeros(size // 8)  # acs_cart_line: doubles only
        self._k = np.ascontiguousarray(arm.k, dtype=np.float64)
        revolute = np.array([1.0 if j.type == "R" else 0.0 for j in arm.spec.joints])
        s_fail, detail = ctypes.c_double(0.0), ctypes.c_double(0.0)
        T1c = np.ascontiguousarray(self.T1)
        rc = self._fn["plan"](self._line.ctypes.data, _p(self._k), _p(q0), _p(T1c),
                              self._T, self.sigma_min, _p(revolute), ctypes.byref(s_fail),
                              ctypes.byref(detail))
        if rc != 0:
            raise self._failure(rc, s_fail.value, detail.value)
        self.T0 = self.pose(0.0)

    def _failure(self, rc: int, s: float, detail: float) -> Exception:
        if rc == _UNREACHABLE:
            tool = self.pose(s)[:3, 3]
            return ConfigError(f"the Cartesian path leaves the workspace at s = {s:.4f} "
                               f"(tool at {np.round(tool, 6).tolist()} m)")
        if rc == _SINGULAR:
            return ConfigError(f"the Cartesian path crosses a singularity at s = {s:.4f} "
                               f"(smallest singular value of J {detail:.3g} < "
                               f"{self.sigma_min:g})")
        if rc == _BRANCH:
            return ConfigError(f"the Cartesian path needs an IK branch switch near s = {s:.4f}")
        return ModelEvalError(f"acs_cart_plan/acs_cart_eval returned {rc} at s = {s:.4f}: a "
                              "generated function failed or J is singular")

    @property
    def duration(self) -> float:
        """Motion time, s."""
        return self._T

    @property
    def n_joints(self) -> int:
        """Always 6."""
        return 6

    def _scaling(self, t: float) -> tuple[float, float, float]:
        """s, ds/dt (1/s), d²s/dt² (1/s²) of the quintic time scaling at local time t."""
        out = np.empty(3)
        self._fn["scaling"](self._line.ctypes.data, float(t), _p(out))
        return float(out[0]), float(out[1]), float(out[2])

    def pose(self, s: float) -> FloatArray:
        """Tool pose at path parameter s in [0, 1], (4, 4)."""
        T = np.empty((4, 4))
        self._fn["pose"](self._line.ctypes.data, float(s), _p(T))
        return T

    def _evaluate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        tc = np.ascontiguousarray(t, dtype=np.float64)
        q, qd, qdd = (np.empty((tc.size, 6)) for _ in range(3))
        s_fail = ctypes.c_double(0.0)
        rc = self._fn["eval"](self._line.ctypes.data, _p(self._k), tc.size, _p(tc), _p(q),
                              _p(qd), _p(qdd), ctypes.byref(s_fail))
        if rc != 0:
            raise self._failure(rc, s_fail.value, 0.0)
        return q, qd, qdd
