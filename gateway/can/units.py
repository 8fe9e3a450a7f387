"""SI ↔ CiA 402 drive units, per axis.

A drive speaks integers: position in encoder counts (INT32), velocity in counts/s
(INT32), torque in per mille of the motor's rated torque (INT16). The encoder sits
on the motor, behind the gear: a joint angle ``q`` (rad) is ``G·q`` motor radians,
so ``counts = q · G · counts_per_rev / 2π``. A prismatic joint either uses the same
rule (``G`` in motor rad per metre, as in the robot file) or a linear scale on the
load (``counts_per_metre``). The joint torque is ``G`` times the motor torque, so
``per_mille = 1000 · τ / (G · rated_torque)``. A negative ``G`` (the motor turns the
other way) flips both signs consistently.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from ..errors import ConfigError, SafetyLimitError

INT16_MAX = 2**15 - 1
INT32_MAX = 2**31 - 1
#: default motor encoder resolution, counts per motor revolution (a 20-bit encoder)
DEFAULT_COUNTS_PER_REV = 2**20
AXIS_KEYS = frozenset({"counts_per_rev", "counts_per_metre", "gear_ratio", "rated_torque"})


@dataclass(frozen=True)
class AxisScaling:
    """How one axis converts between SI and drive units.

    Parameters
    ----------
    joint_type:
        ``"R"`` (revolute: rad, N·m) or ``"P"`` (prismatic: m, N).
    gear_ratio:
        ``G``: motor rad per joint rad (R) or per metre (P); the sign is the
        motor's direction.
    rated_torque:
        Motor rated torque, N·m (CiA 402 object 0x6076 holds it in mN·m):
        1000 ‰ of target torque is ``|G| · rated_torque`` at the joint.
    counts_per_rev:
        Motor encoder counts per motor revolution (0x608F).
    counts_per_metre:
        Prismatic joints only: a linear scale on the load, counts per metre of
        travel; replaces ``counts_per_rev · G / 2π``.
    """

    joint_type: str
    gear_ratio: float
    rated_torque: float
    counts_per_rev: float | None = DEFAULT_COUNTS_PER_REV
    counts_per_metre: float | None = None

    @property
    def position_scale(self) -> float:
        """Counts per rad (R) or per m (P); also counts/s per rad/s or m/s."""
        if self.counts_per_metre is not None:
            return float(self.counts_per_metre)
        assert self.counts_per_rev is not None
        return self.counts_per_rev * self.gear_ratio / (2.0 * math.pi)

    @property
    def torque_scale(self) -> float:
        """Per mille of rated motor torque per joint N·m (R) or N (P)."""
        return 1000.0 / (self.gear_ratio * self.rated_torque)


def _positive(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value <= 0:
        raise ConfigError(f"{key} = {value!r}: expected a finite number > 0")
    return float(value)


def axis_scalings(spec: RobotSpec, axes: Sequence[Mapping[str, Any]] | None = None, *,
                  key: str = "backend_options.axes") -> tuple[AxisScaling, ...]:
    """Scaling of the six axes from the robot file, with per-axis overrides.

    Defaults: ``gear_ratio = G`` of the joint (1 if G is 0), ``counts_per_rev = 2²⁰``,
    ``rated_torque = tau_max / |G|`` (so that 1000 ‰ is the joint's ``tau_max``).

    Parameters
    ----------
    spec:
        The robot.
    axes:
        Six tables (or none) with any of ``counts_per_rev``, ``counts_per_metre``
        (prismatic only), ``gear_ratio``, ``rated_torque``.
    key:
        Configuration path used in error messages.

    Raises
    ------
    ConfigError
        An unknown key, a value out of range, a joint without ``tau_max`` and no
        ``rated_torque``, or a joint range that does not fit INT32 counts.
    """
    if axes is not None and (not isinstance(axes, Sequence) or len(axes) != N_JOINTS):
        raise ConfigError(f"{key} = {axes!r}: expected {N_JOINTS} tables, one per axis")
    out = []
    for i, joint in enumerate(spec.joints):
        at = f"{key}[{i + 1}]"  # axes count from 1, as joints do
        over = dict(axes[i]) if axes is not None else {}
        unknown = set(over) - AXIS_KEYS
        if unknown:
            raise ConfigError(f"{at}.{sorted(unknown)[0]}: unknown key (expected one of "
                              f"{', '.join(sorted(AXIS_KEYS))})")
        g_default = joint.G if joint.G != 0 else 1.0
        g = over.get("gear_ratio", g_default)
        if isinstance(g, bool) or not isinstance(g, int | float) or not math.isfinite(g) or g == 0:
            raise ConfigError(f"{at}.gear_ratio = {g!r}: expected a finite non-zero number")
        if "rated_torque" in over:
            rated = _positive(f"{at}.rated_torque", over["rated_torque"])
        elif joint.tau_max is not None:
            rated = joint.tau_max / abs(g)
        else:
            raise ConfigError(f"{at}.rated_torque: required (joint {i + 1} has no tau_max "
                              "to derive it from), motor N·m > 0")
        cpm = over.get("counts_per_metre")
        if cpm is not None:
            if joint.type != "P":
                raise ConfigError(f"{at}.counts_per_metre = {cpm!r}: only for a prismatic "
                                  f"joint (joint {i + 1} is revolute); use counts_per_rev")
            cpm = _positive(f"{at}.counts_per_metre", cpm)
        cpr = _positive(f"{at}.counts_per_rev",
                        over.get("counts_per_rev", DEFAULT_COUNTS_PER_REV))
        s = AxisScaling(joint.type, float(g), rated, cpr, cpm)
        reach = max(abs(joint.qlim[0]), abs(joint.qlim[1])) * abs(s.position_scale)
        if reach > INT32_MAX:
            raise ConfigError(f"{at}: joint range ±{reach:.4g} counts does not fit INT32 "
                              f"(±{INT32_MAX}); lower counts_per_rev")
        out.append(s)
    return tuple(out)


class DriveUnits:
    """Vectorised conversions for all axes (no allocation where ``out`` is given).

    Parameters
    ----------
    scalings:
        One :class:`AxisScaling` per axis.
    """

    def __init__(self, scalings: Sequence[AxisScaling]) -> None:
        self.scalings = tuple(scalings)
        self.pos_scale = np.array([s.position_scale for s in self.scalings])
        self.inv_pos_scale = 1.0 / self.pos_scale
        self.torque_scale = np.array([s.torque_scale for s in self.scalings])
        self.inv_torque_scale = 1.0 / self.torque_scale

    def counts(self, q: ArrayLike, what: str = "q") -> list[int]:
        """Joint positions (rad or m) or velocities (rad/s or m/s) → INT32 counts.

        Raises ``SafetyLimitError`` if a value does not fit INT32.
        """
        c = np.rint(np.asarray(q, dtype=np.float64) * self.pos_scale)
        if not np.all(np.abs(c) <= INT32_MAX):
            j = int(np.argmax(~(np.abs(c) <= INT32_MAX)))
            raise SafetyLimitError(f"{what}[{j + 1}] = {np.asarray(q)[j]!r} is {c[j]!r} counts, "
                                   f"outside INT32")
        return c.astype(np.int64).tolist()  # type: ignore[no-any-return]

    def per_mille(self, tau: ArrayLike, what: str = "tau") -> list[int]:
        """Joint torques (N·m or N) → INT16 per mille of rated motor torque."""
        c = np.rint(np.asarray(tau, dtype=np.float64) * self.torque_scale)
        if not np.all(np.abs(c) <= INT16_MAX):
            j = int(np.argmax(~(np.abs(c) <= INT16_MAX)))
            raise SafetyLimitError(f"{what}[{j + 1}] = {np.asarray(tau)[j]!r} is {c[j]!r} ‰, "
                                   f"outside INT16")
        return c.astype(np.int64).tolist()  # type: ignore[no-any-return]

    def from_counts(self, counts: Sequence[int], out: NDArray[np.float64]) -> NDArray[np.float64]:
        """Counts (or counts/s) → rad or m (rad/s or m/s), into ``out``."""
        out[:] = counts
        out *= self.inv_pos_scale
        return out

    def from_per_mille(self, pm: Sequence[int],
                       out: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per mille of rated motor torque → joint N·m or N, into ``out``."""
        out[:] = pm
        out *= self.inv_torque_scale
        return out
