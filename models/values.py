"""What counts as a number in every file and message armcosim reads: one rule.

TOML and JSON give ``int``, ``float`` and ``bool`` (a ``bool`` is an ``int`` to
Python, never a number to us). Robot files, run and sweep files, the CAN options, the
monitor's requests and recorded runs all take numbers through :func:`as_number`; each
caller then states its own range and message.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["as_number", "finite_number"]


def as_number(value: Any) -> float | None:
    """``value`` as a float if it is an integer or a float (not a bool), else None.

    An integer beyond the float range (TOML integers are unbounded) becomes ±inf, so
    that the caller's finiteness check refuses it with the value shown.
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def finite_number(value: Any) -> float | None:
    """:func:`as_number` if the result is finite, else None."""
    x = as_number(value)
    return x if x is not None and math.isfinite(x) else None
