"""One backend run as the loop makes it, recorded for comparison with a reference."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from armcosim.gateway.backends.base import ArmBackend


def record(be: ArmBackend, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """Enable ``be``, apply ``tau`` (periods, 6) one period at a time, shut it down.

    Returns (periods, 3, 6): q, qd, qdd read after each period. Each command is checked
    against what the backend reports it applied (``commanded``).
    """
    be.enable()
    out = np.zeros((len(tau), 3, 6))
    try:
        for i, row in enumerate(tau):
            be.write_torque(row)
            assert np.array_equal(be.commanded, row), (i, be.commanded, row)
            be.advance()
            st = be.read_state()
            out[i] = st.q, st.qd, st.qdd
    finally:
        be.shutdown()
    return out
