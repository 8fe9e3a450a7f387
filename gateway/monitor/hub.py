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

Data frame (JSON object, ``type = "data"``): ``run`` (number), ``reset`` (a new
run: drop what you have), ``samples`` (columns ``seq, k, t, q, q_ref, e, tau,
sat, stop, tool, tool_ref``; vectors per sample; SI units; ``tool`` and
``tool_ref`` are ``null`` for samples a fast run thinned out), ``pose``
(``points`` (14, 3), ``frames`` (8, 12): origin, x, y, z per frame; ``seq``,
``k``, ``t`` of its sample), ``events`` (new supervisor events, each with ``i``
its index in the run), ``status``, ``settings`` and ``backend`` (each when it
changed).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import RobotSpec

from .bridge import clean
from .kinematics import pose_message, tool_positions
from .tap import SampleBlock

#: updates (and frames to every tab) per second: twice the page's drawing rate (it
#: draws at most every 200 ms), so what it draws is at most 100 ms old; a frame that
#: is not drawn costs a tab little (measured: 5 instead of 10 Hz saved nothing there),
#: the web server and the loop's process (the bridge thread takes the GIL for it) less
FRAME_HZ = 10.0
MAX_TRAIL_PER_UPDATE = 12  # tool-path points computed per update
MAX_EVENTS = 1000  # kept per run for new tabs (the recording has them all)
SAMPLE_COLUMNS = ("seq", "k", "t", "q", "q_ref", "e", "tau", "sat", "stop", "tool",
                  "tool_ref")


@dataclass
class Cursor:
    """What one tab has seen: run number, next sample, next event, versions."""

    run: int = -1
    seq: int = 0
    event: int = 0
    status: int = -1
    settings: int = -1
    backend: int = -1


def _rows(a: NDArray[np.float64]) -> list[Any]:
    """``a.tolist()``, with non-finite values as None (rare: only a failing run has them)."""
    if np.isfinite(a).all():
        out: list[Any] = a.tolist()
        return out
    cleaned: list[Any] = clean(a.tolist())
    return cleaned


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
        self.samples: collections.deque[tuple[Any, ...]] = collections.deque(maxlen=history)
        self.events: list[dict[str, Any]] = []
        self.event_offset = 0  # run index of events[0]
        self.run_number = 0
        self.pose: dict[str, Any] | None = None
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
            self.samples.clear()
            self.events = []
            self.event_offset = 0
            self.pose = None
        block = update.get("block")
        if block is not None:
            self._take_samples(block)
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

    def _take_samples(self, block: SampleBlock) -> None:
        d = block.data
        n = block.n
        # tool positions for at most MAX_TRAIL_PER_UPDATE samples (the last one always):
        # all of them in a paced run, a thinned path when a run goes faster than real time
        pick = np.unique(np.linspace(n - 1, 0, min(n, MAX_TRAIL_PER_UPDATE)).round()
                         .astype(np.intp))
        both = np.concatenate([d["q"][pick], d["q_ref"][pick]])
        finite = np.isfinite(both).all(axis=1)
        tools = np.full((2 * pick.size, 3), np.nan)
        if finite.any():
            tools[finite] = tool_positions(self.spec, both[finite])
        tool: list[Any] = [None] * n
        tool_ref: list[Any] = [None] * n
        for i, j in enumerate(pick.tolist()):
            tool[j] = _rows(tools[i]) if finite[i] else None
            tool_ref[j] = _rows(tools[pick.size + i]) if finite[pick.size + i] else None
        cols = [block.seq.tolist(), block.k.tolist(), _rows(block.t), _rows(d["q"]),
                _rows(d["q_ref"]), _rows(d["e"]), _rows(d["tau"]), block.saturated.tolist(),
                block.stopping.tolist(), tool, tool_ref]
        self.samples.extend(zip(*cols, strict=True))
        q_last = d["q"][-1]
        if np.isfinite(q_last).all():
            pose: dict[str, Any] = dict(pose_message(self.spec, q_last))
            pose.update(seq=int(block.seq[-1]), k=int(block.k[-1]), t=float(block.t[-1]))
            self.pose = pose

    # ---- per tab
    def frame_for(self, cur: Cursor) -> dict[str, Any] | None:
        """What the tab with cursor ``cur`` has not seen (``None``: nothing); advances it."""
        msg: dict[str, Any] = {"type": "data", "run": self.run_number}
        if cur.run != self.run_number:
            msg["reset"] = True
            cur.run, cur.seq, cur.event, cur.backend = self.run_number, 0, 0, -1
        new: list[tuple[Any, ...]] = []
        for s in reversed(self.samples):
            if s[0] < cur.seq:
                break
            new.append(s)
        if new:
            new.reverse()
            msg["samples"] = {name: list(col) for name, col in
                              zip(SAMPLE_COLUMNS, zip(*new, strict=True), strict=True)}
            cur.seq = new[-1][0] + 1
            if self.pose is not None:
                msg["pose"] = self.pose
        start = max(cur.event, self.event_offset)
        total = self.event_offset + len(self.events)
        if start < total:
            msg["events"] = self.events[start - self.event_offset:]
            cur.event = total
        if cur.status != self.status_version:
            msg["status"] = self.status
            cur.status = self.status_version
        if cur.settings != self.settings_version and self.settings is not None:
            msg["settings"] = self.settings
            cur.settings = self.settings_version
        if cur.backend != self.backend_version:
            msg["backend"] = self.backend
            cur.backend = self.backend_version
        return msg if len(msg) > 2 else None
