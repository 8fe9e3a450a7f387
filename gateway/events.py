"""The event type every layer shares: a finding of the supervisor or of a backend.

It lives below both (backends report events, the supervisor makes them, the recorder
and the monitor write them), so no lower layer imports a higher one for it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Event"]


@dataclass(frozen=True)
class Event:
    """One finding. ``joint`` counts from 1 (0: not joint-specific).

    Attributes
    ----------
    t:
        When, s.
    k:
        The servo step.
    kind:
        What, e.g. ``"torque_clipped"``, ``"position_limit"``, ``"tracking_error"``,
        ``"stop"``, ``"can_feedback_timeout"``.
    value, limit:
        The value found and the bound it crossed (SI units of the quantity).
    message:
        One line naming the joint or node and the cause.
    """

    t: float
    k: int
    kind: str
    joint: int
    value: float
    limit: float
    message: str
