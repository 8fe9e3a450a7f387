"""An independent reader of the monitor's binary data frame, from its documented layout.

Written from the format description in ``gateway/monitor/frames.py`` (header fields,
JSON section, float64 sample records, pose), with ``struct`` and numpy only: it
imports nothing of the monitor, so a test that decodes our encoder's frames with it
checks the encoder against the document, not against itself. Any deviation from
the layout (magic, version, flags, length) is an ``AssertionError``.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

FIELDS = ("seq", "k", "t", "q", "q_ref", "e", "tau", "tool", "tool_ref", "sat", "stop")


def decode(frame: bytes) -> dict[str, Any]:
    """The frame as a dict: ``run``, ``reset``, ``samples`` (field -> array, (n,) or
    (n, width)), ``pose`` (``seq``, ``k``, ``t``, ``points`` (P, 3), ``frames`` (F, 12)),
    and the JSON section's keys."""
    assert len(frame) >= 32, len(frame)
    magic, version, flags, run, n, j, p, f, size = struct.unpack("<4sHHIIIIII", frame[:32])
    assert magic == b"ACMF" and version == 1, (magic, version)
    assert flags & ~3 == 0, flags
    text = frame[32:32 + size]
    body = 32 + size + (8 - size % 8) % 8
    assert frame[32 + size:body] == b"\0" * (body - 32 - size)  # zero padding
    width = 3 + 4 * j + 8
    pose_len = 3 + 3 * p + 12 * f if flags & 2 else 0
    assert len(frame) == body + 8 * (n * width + pose_len), (len(frame), n, j, p, f, size)
    out: dict[str, Any] = json.loads(text.decode("utf-8")) if size else {}
    assert isinstance(out, dict)
    out.update(run=run, reset=bool(flags & 1))
    values = np.frombuffer(frame, dtype="<f8", offset=body)
    rec = values[:n * width].reshape(n, width)
    widths = (1, 1, 1, j, j, j, j, 3, 3, 1, 1)
    cols, at = {}, 0
    for name, w in zip(FIELDS, widths, strict=True):
        cols[name] = rec[:, at] if w == 1 else rec[:, at:at + w]
        at += w
    out["samples"] = cols
    if pose_len:
        v = values[n * width:]
        out["pose"] = {"seq": v[0], "k": v[1], "t": v[2],
                       "points": v[3:3 + 3 * p].reshape(p, 3),
                       "frames": v[3 + 3 * p:].reshape(f, 12)}
    return out
