"""The arm's pose for the live 3-D view: the generated frames (``Arm.frames``), drawn as
the report draws them."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from armcosim.models.arm import cached_arm
from armcosim.models.robot import RobotSpec

from ..report import stick_figure


def arm_frames(spec: RobotSpec, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Frames 0 … 6 and the tool frame, world coordinates, (n, 8, 4, 4): ``Arm.frames``.

    Frame ``i`` is ``base · A1 … Ai``; the last one is ``… · A6 · tool``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return cached_arm(spec).frames(q).reshape(-1, 8, 4, 4)


def pose_arrays(spec: RobotSpec, q: NDArray[np.float64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One pose for the page: stick-figure ``points`` (14, 3) and ``frames`` (8, 12).

    Each frame row is ``origin, x axis, y axis, z axis`` (unit vectors), m.
    """
    frames = arm_frames(spec, q)
    points, _ = stick_figure(frames)
    f = frames[0]
    rows = np.concatenate([f[:, :3, 3], f[:, :3, 0], f[:, :3, 1], f[:, :3, 2]], axis=1)
    return np.asarray(points[0], dtype=float), rows


def pose_message(spec: RobotSpec, q: NDArray[np.float64]) -> dict[str, list[list[float]]]:
    """:func:`pose_arrays` as lists: ``points`` (14, 3) and ``frames`` (8, 12)."""
    points, rows = pose_arrays(spec, q)
    return {"points": points.tolist(), "frames": rows.tolist()}


def tool_positions(spec: RobotSpec, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Tool-point positions (n, 3), m, for joint positions (n, 6)."""
    if q.shape[0] == 0:
        return np.zeros((0, 3))
    return arm_frames(spec, q)[:, 7, :3, 3].copy()


def reach(spec: RobotSpec) -> float:
    """A length that bounds the arm (sum of |a|, |d|, prismatic travel and tool offset), m."""
    total = 0.0
    for j in spec.joints:
        total += abs(j.a) + abs(j.d)
        if j.type == "P":
            total += max(abs(j.qlim[0]), abs(j.qlim[1])) + abs(j.offset)
    total += float(np.linalg.norm(spec.tool_matrix[:3, 3]))
    total += float(np.linalg.norm(spec.base_matrix[:3, 3]))
    return max(total, 0.1)
