"""The monitor's data frame: one binary WebSocket message per update, format version 1.

A tab gets the samples, the latest pose and whatever else changed as one binary
message (the hello and the replies to requests stay JSON text messages). Samples
are fixed-size records of float64 copied as they are from the web server's
history (itself filled straight from the recorder's rows), so no number is turned
into text and back, and the page reads them through typed-array views of the
message without copying. Everything is little-endian.

Header, 32 bytes::

    offset  type      field
    0       4 bytes   magic  b"ACMF"
    4       uint16    version (1); a reader refuses any other
    6       uint16    flags: bit 0 reset (a new run: drop what you have),
                      bit 1 pose present; other bits 0
    8       uint32    run number
    12      uint32    n: samples in this frame
    16      uint32    J: joints per sample
    20      uint32    P: stick-figure points of the pose (0 without a pose)
    24      uint32    F: joint frames of the pose (0 without a pose)
    28      uint32    L: bytes of the JSON section (0: none)

then the JSON section: L bytes of UTF-8, one strict JSON object (RFC 8259) with the
keys that changed since the tab's last frame, each as in the monitor's text
messages before version 1: ``events`` (new supervisor events, each with ``i`` its
index in the run), ``status``, ``settings``, ``backend``; then zero bytes up to the
next multiple of 8 (so the float64 arrays after it are aligned for a reader's views).

Then ``n`` sample records of ``W = 3 + 4 J + 8`` float64 each (oldest first)::

    seq, k, t,                     sequence number, step, time (s)
    q[J], q_ref[J], e[J], tau[J],  joint positions, reference, error (rad or m), torque
                                   (N m or N)
    tool[3], tool_ref[3],          tool point of q and of q_ref (m, world); NaN for
                                   samples a fast run thinned out
    sat, stop                      bit j of sat: joint j+1's torque clipped; stop: 1 while
                                   the run brakes to a controlled stop, else 0

(integers are exact in float64 up to 2**53). With the pose flag, after the samples:
``seq, k, t`` of the pose's sample, ``points`` (P x 3, m) and ``frames`` (F x 12:
origin, x, y, z axis of each frame, m). The message ends there: its length is
exactly ``32 + pad8(L) + 8 (n W + [3 + 3 P + 12 F])``. Non-finite values are
IEEE NaN / inf (only a failing run has them).
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import jsonio

MAGIC = b"ACMF"
VERSION = 1
HEADER = struct.Struct("<4sHHIIIIII")  # 32 bytes
FLAG_RESET = 1
FLAG_POSE = 2


def record_width(joints: int) -> int:
    """float64 values per sample record (``3 + 4 J + 8``)."""
    return 3 + 4 * joints + 8


def columns(joints: int) -> dict[str, slice]:
    """Where each field lies in a sample record."""
    j = joints
    return {"seq": slice(0, 1), "k": slice(1, 2), "t": slice(2, 3),
            "q": slice(3, 3 + j), "q_ref": slice(3 + j, 3 + 2 * j),
            "e": slice(3 + 2 * j, 3 + 3 * j), "tau": slice(3 + 3 * j, 3 + 4 * j),
            "tool": slice(3 + 4 * j, 6 + 4 * j), "tool_ref": slice(6 + 4 * j, 9 + 4 * j),
            "sat": slice(9 + 4 * j, 10 + 4 * j), "stop": slice(10 + 4 * j, 11 + 4 * j)}


def encode(run: int, records: NDArray[np.float64] | list[NDArray[np.float64]], joints: int,
           *, reset: bool = False, pose: NDArray[np.float64] | None = None,
           pose_shape: tuple[int, int] = (0, 0), extra: dict[str, Any] | None = None) -> bytes:
    """One data frame (see the module docstring).

    ``records``: (n, W) float64 sample records, or several such blocks (a ring's two
    halves) written one after the other; ``pose``: the pose section's ``3 + 3 P + 12 F``
    values with ``pose_shape = (P, F)``; ``extra``: the JSON section's object.
    """
    blocks = records if isinstance(records, list) else [records]
    n = sum(int(b.shape[0]) for b in blocks)
    text = jsonio.dumps(extra, compact=True).encode() if extra else b""
    pad = -len(text) % 8
    points, nframes = pose_shape if pose is not None else (0, 0)
    flags = (FLAG_RESET if reset else 0) | (FLAG_POSE if pose is not None else 0)
    parts: list[bytes | memoryview] = [
        HEADER.pack(MAGIC, VERSION, flags, run, n, joints, points, nframes, len(text)),
        text, b"\0" * pad]
    parts += [np.ascontiguousarray(b, dtype="<f8").data.cast("B") for b in blocks
              if b.shape[0]]
    if pose is not None:
        parts.append(np.ascontiguousarray(pose, dtype="<f8").tobytes())
    return b"".join(parts)
