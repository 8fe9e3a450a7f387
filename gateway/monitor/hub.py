"""What the browser tabs see (the web-server process): the run's history, cut per tab.

:meth:`Hub.ingest` takes one update of the loop process's
:class:`~armcosim.gateway.monitor.bridge.Collector` (:data:`FRAME_HZ` per
second while a tab is connected): new samples, to which it adds the tool positions
of the actual and the reference pose and the latest pose (stick figure and joint
frames, with the report's DH chain), new events, and the status, settings and
backend status when they changed. Each tab has a :class:`Cursor`;
:meth:`Hub.frame_for` returns what that tab has not seen yet, so a new tab gets
the history, a slow tab gets everything when it catches up (or the newest
``history`` samples if it fell further behind), and a closed tab costs nothing.

What a tab gets is one binary data frame per update (:mod:`.frames`, version 1):
the new sample records (``seq, k, t, q, q_ref, e, tau, tool, tool_ref, sat, stop``;
SI units; ``tool`` and ``tool_ref`` NaN for samples a fast run thinned out), the
latest pose (stick-figure points and joint frames, with ``seq``, ``k``, ``t`` of its
sample), ``reset`` for a new run, and a JSON section with the new supervisor events
and the status, settings and backend status when they changed. The history is a
ring of those records (numpy), so a frame is the ring's rows as they are: no
per-sample Python objects, no text.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS, RobotSpec

from . import frames
from .kinematics import pose_arrays, tool_positions

#: updates (and frames to every tab) per second: the page's drawing rate (it draws at
#: most every 200 ms), so what it draws is at most 200 ms old. Every message costs a tab
#: a fixed toll beyond its decoding (IPC from the network service, tasks on several of
#: the renderer's threads): measured with two tabs that drew nothing, 4 % of a core at
#: 10 Hz, half of the monitor's whole cost then; at 5 Hz no frame goes undrawn.
FRAME_HZ = 5.0
MAX_TRAIL_PER_UPDATE = 12  # tool-path points computed per update
MAX_EVENTS = 1000  # kept per run for new tabs (the recording has them all)
COLUMNS = frames.columns(N_JOINTS)


@dataclass
class Cursor:
    """What one tab has seen: run number, next sample, next event, versions."""

    run: int = -1
    seq: int = 0
    event: int = 0
    status: int = -1
    settings: int = -1
    backend: int = -1


class Hub:
    """The monitor's view of the current run, shared by every tab.

    Parameters
    ----------
    spec:
        The robot (for the pose and the tool path).
    history:
        Samples kept for tabs that connect mid-run (100 Hz × 12 s by default).
    """

    def __init__(self, spec: RobotSpec, *, history: int = 1200) -> None:
        self.spec = spec
        self.history = history
        self.width = frames.record_width(N_JOINTS)
        self.ring = np.full((history, self.width), np.nan)  # sample records, see .frames
        self.stored = 0  # records stored in this run; the newest is ring[(stored-1) % history]
        self.events: list[dict[str, Any]] = []
        self.event_offset = 0  # run index of events[0]
        self.run_number = 0
        self.pose: NDArray[np.float64] | None = None  # the frame's pose section
        self.pose_shape = (0, 0)
        self.status: dict[str, Any] = {}
        self.status_version = 0
        self.settings: dict[str, Any] | None = None
        self.settings_version = 0
        self.backend: dict[str, Any] | None = None
        self.backend_version = 0
        self.updates = 0

    # ---- from the loop process, at the frame rate
    def ingest(self, update: dict[str, Any]) -> None:
        """Take one :meth:`Collector.collect` update."""
        self.updates += 1
        if update.get("reset"):
            self.run_number = int(update["run"])
            self.spec = update.get("spec") or self.spec
            self.stored = 0
            self.events = []
            self.event_offset = 0
            self.pose = None
        records = update.get("records")
        if records is not None and records.shape[0]:
            self._take_samples(records)
        events = update.get("events")
        if events:
            self.events.extend(events)
            if len(self.events) > MAX_EVENTS:
                drop = len(self.events) - MAX_EVENTS
                del self.events[:drop]
                self.event_offset += drop
        if "status" in update:
            self.status = update["status"]
            self.status_version += 1
        if "settings" in update:
            self.settings = update["settings"]
            self.settings_version += 1
        if "backend" in update:
            self.backend = update["backend"]
            self.backend_version += 1

    def _take_samples(self, records: NDArray[np.float64]) -> None:
        """Add (n, W) sample records (tool points NaN) to the ring, with tool points."""
        records = records[-self.history:]
        n = records.shape[0]
        q, q_ref = records[:, COLUMNS["q"]], records[:, COLUMNS["q_ref"]]
        # tool positions for at most MAX_TRAIL_PER_UPDATE samples (the last one always):
        # all of them in a paced run, a thinned path when a run goes faster than real time
        pick = np.unique(np.linspace(n - 1, 0, min(n, MAX_TRAIL_PER_UPDATE)).round()
                         .astype(np.intp))
        both = np.concatenate([q[pick], q_ref[pick]])
        finite = np.isfinite(both).all(axis=1)
        tools = np.full((2 * pick.size, 3), np.nan)
        if finite.any():
            tools[finite] = tool_positions(self.spec, both[finite])
        records = records.copy()
        records[pick, COLUMNS["tool"]] = tools[:pick.size]
        records[pick, COLUMNS["tool_ref"]] = tools[pick.size:]
        at = self.stored % self.history
        first = min(n, self.history - at)
        self.ring[at:at + first] = records[:first]
        self.ring[:n - first] = records[first:]
        self.stored += n
        q_last = q[-1]
        if np.isfinite(q_last).all():
            points, rows = pose_arrays(self.spec, q_last)
            self.pose = np.concatenate([records[-1, :3], points.ravel(), rows.ravel()])
            self.pose_shape = (points.shape[0], rows.shape[0])

    def _records_since(self, seq: int) -> list[NDArray[np.float64]]:
        """The ring's records with sequence numbers >= ``seq``, oldest first (views)."""
        kept = min(self.stored, self.history)
        base = self.stored - kept
        ring, hist = self.ring, self.history
        first = bisect.bisect_left(range(kept), seq, key=lambda i: ring[(base + i) % hist, 0])
        if first >= kept:
            return []
        a, b = (base + first) % hist, (base + kept - 1) % hist + 1
        return [ring[a:b]] if a < b else [ring[a:], ring[:b]]

    # ---- per tab
    def frame_for(self, cur: Cursor) -> bytes | None:
        """The data frame (:mod:`.frames`) of what the tab with cursor ``cur`` has not
        seen (``None``: nothing); advances the cursor."""
        reset = cur.run != self.run_number
        if reset:
            cur.run, cur.seq, cur.event, cur.backend = self.run_number, 0, 0, -1
        blocks = self._records_since(cur.seq)
        extra: dict[str, Any] = {}
        if blocks:
            cur.seq = int(blocks[-1][-1, 0]) + 1
        start = max(cur.event, self.event_offset)
        total = self.event_offset + len(self.events)
        if start < total:
            extra["events"] = self.events[start - self.event_offset:]
            cur.event = total
        if cur.status != self.status_version:
            extra["status"] = self.status
            cur.status = self.status_version
        if cur.settings != self.settings_version and self.settings is not None:
            extra["settings"] = self.settings
            cur.settings = self.settings_version
        if cur.backend != self.backend_version:
            extra["backend"] = self.backend
            cur.backend = self.backend_version
        if not (reset or blocks or extra):
            return None
        pose = self.pose if blocks else None
        return frames.encode(self.run_number, blocks, N_JOINTS, reset=reset, pose=pose,
                             pose_shape=self.pose_shape, extra=extra)
