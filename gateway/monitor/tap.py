"""The loop's side of the monitor: a bounded, lock-free ring of step numbers and a command queue.

:class:`LoopTap` is a :class:`~armcosim.gateway.loop.LoopObserver`. It is handed the
run's :class:`~armcosim.gateway.record.Recorder` before the first step; every
``every`` steps the control loop's thread calls :meth:`LoopTap.publish`, which
writes the step's number into a ring (slot ``seq % capacity``) and then advances
the sequence number: two list stores, no copy, no allocation, no lock, no wait.
The rows themselves stay where the loop recorded them: a recorded row is complete
before it is published and never written again. The monitor's thread reads with
:meth:`LoopTap.read_since`, which gathers the rows of the published steps from
the recording and checks afterwards that the writer did not lap the ring slots it
read (a seqlock without the lock: the loop never waits for the reader, a slow
reader just loses old samples). Commands flow the other way through a ``deque``
(atomic ``append``/``popleft``); :meth:`LoopTap.poll` returns at once when it is
empty.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS

from ..errors import GatewayError
from ..loop import LoopCommand
from ..record import Recorder
from .frames import columns, record_width

#: per-joint channels the tap keeps, in this order
CHANNELS = ("q", "qd", "q_ref", "qd_ref", "e", "tau", "tau_raw")
_NO_COMMANDS: tuple[LoopCommand, ...] = ()
_COLUMNS = columns(N_JOINTS)


@dataclass(frozen=True)
class SampleBlock:
    """Consecutive published steps, oldest first (copies; safe to keep).

    ``seq`` numbers the samples of one tap from 0; ``gap`` counts samples the
    reader missed since the sequence number it asked for (overwritten before it
    read them).
    """

    seq: NDArray[np.int64]
    k: NDArray[np.int64]
    t: NDArray[np.float64]
    data: dict[str, NDArray[np.float64]]  # channel -> (n, 6)
    saturated: NDArray[np.int64]
    stopping: NDArray[np.bool_]
    gap: int

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.seq.shape[0])


class LoopTap:
    """Observer of one run: decimated samples out, operator commands in.

    Parameters
    ----------
    every:
        Publish every ``every``-th servo step (``>= 1``).
    capacity:
        Samples kept (``>= 2``); older ones are overwritten.
    status_every:
        Published steps between two calls of the backend's ``backend_status()``.
    """

    def __init__(self, every: int, *, capacity: int = 2048, status_every: int = 10) -> None:
        if every < 1 or capacity < 2 or status_every < 1:
            raise GatewayError(f"LoopTap(every={every}, capacity={capacity}, "
                               f"status_every={status_every}): expected every >= 1, "
                               "capacity >= 2, status_every >= 1")
        self.every = int(every)
        self.status_every = int(status_every)
        self.capacity = int(capacity)
        # Python lists: a store into one costs the loop's thread less than into numpy
        self._k: list[int] = [0] * capacity
        self._stopping: list[bool] = [False] * capacity
        self._rec: Recorder | None = None
        #: number of samples published so far (the next sample's sequence number)
        self.seq = 0
        #: the latest ``backend_status()`` (replaced whole, never mutated)
        self.backend_status: Mapping[str, Any] | None = None
        self._commands: collections.deque[LoopCommand] = collections.deque(maxlen=256)

    # ---- the loop's thread
    def attach(self, recording: Recorder) -> None:
        """Read the published steps from ``recording`` (before the loop's first step)."""
        if self.seq:
            raise GatewayError("LoopTap.attach: this tap already watched a run "
                               f"({self.seq} samples); use a new tap per run")
        self._rec = recording

    def publish(self, k: int, stopping: bool,
                backend_status: Mapping[str, Any] | None) -> None:
        """Step ``k`` is recorded; never blocks."""
        seq = self.seq
        i = seq % self.capacity
        self._k[i] = k
        self._stopping[i] = stopping
        if backend_status is not None:
            self.backend_status = backend_status
        self.seq = seq + 1  # publish the slot only once it is complete

    def poll(self) -> Sequence[LoopCommand]:
        """The commands queued since the last call, oldest first (usually none)."""
        if not self._commands:
            return _NO_COMMANDS
        out = []
        while True:
            try:
                out.append(self._commands.popleft())
            except IndexError:
                return out

    # ---- the monitor's thread
    def command(self, cmd: LoopCommand) -> None:
        """Queue a command for the loop (it applies it at its next published step)."""
        self._commands.append(cmd)

    @property
    def pending_commands(self) -> int:
        """Commands queued and not yet taken by the loop."""
        return len(self._commands)

    def _published(self, seq: int, limit: int | None
                   ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_], int]:
        """Sequence numbers, steps and stop flags of the samples ``>= seq`` still in the
        ring (at most the newest ``limit``), and the sequence number reading ended at."""
        end = self.seq
        start = max(seq, end - self.capacity + 1, 0)
        if limit is not None:
            start = max(start, end - max(0, limit))
        if self._rec is None or start >= end:
            z = np.zeros(0, dtype=np.int64)
            return z, z, np.zeros(0, dtype=np.bool_), end
        cap = self.capacity
        slots = [s % cap for s in range(start, end)]
        ks, stop = self._k, self._stopping
        k = np.array([ks[i] for i in slots], dtype=np.int64)
        stopping = np.array([stop[i] for i in slots], dtype=np.bool_)
        idx = np.arange(start, end, dtype=np.int64)
        # the writer may have lapped the oldest slots while they were read
        safe = max(start, self.seq - cap + 1)
        keep = idx >= safe
        if not keep.all():
            idx, k, stopping = idx[keep], k[keep], stopping[keep]
        return idx, k, stopping, end

    def read_since(self, seq: int, limit: int | None = None) -> SampleBlock:
        """Samples with sequence numbers ``>= seq`` (at most the newest ``limit``)."""
        idx, k, stopping, end = self._published(seq, limit)
        rec = self._rec
        if rec is None or not idx.size:
            return self._empty(end, seq)
        # rows of published steps are complete and never written again
        data = {c: rec.data[c][k] for c in CHANNELS}
        return SampleBlock(seq=idx, k=k, t=rec.t[k], data=data,
                           saturated=rec.saturated[k].astype(np.int64), stopping=stopping,
                           gap=max(0, int(idx[0]) - seq))

    def read_records(self, seq: int, limit: int | None = None
                     ) -> tuple[NDArray[np.float64], int]:
        """The samples ``>= seq`` (at most the newest ``limit``) as the data frame's
        sample records (:mod:`.frames`; tool points NaN), gathered from the recording's
        rows straight into one array; and the gap (samples missed since ``seq``)."""
        idx, k, stopping, end = self._published(seq, limit)
        rec = self._rec
        out = np.full((idx.size, record_width(N_JOINTS)), np.nan)
        if rec is None or not idx.size:
            return out, max(0, end - seq)
        col = _COLUMNS
        out[:, 0] = idx
        out[:, 1] = k
        # Fancy indexing, not np.take(..., out=...): the channels are strided views of the
        # recorder's block, and take copies a non-contiguous source whole before it picks
        # the rows (3.6 ms per channel for a 600 000-step run, with the loop's GIL held).
        out[:, 2] = rec.t[k]
        for name in ("q", "q_ref", "e", "tau"):
            out[:, col[name]] = rec.data[name][k]
        out[:, col["sat"].start] = rec.saturated[k]
        out[:, col["stop"].start] = stopping
        return out, max(0, int(idx[0]) - seq)

    @staticmethod
    def _empty(end: int, seq: int) -> SampleBlock:
        z = np.zeros(0, dtype=np.int64)
        return SampleBlock(seq=z, k=z, t=np.zeros(0),
                           data={c: np.zeros((0, N_JOINTS)) for c in CHANNELS},
                           saturated=z, stopping=np.zeros(0, dtype=np.bool_),
                           gap=max(0, end - seq))

    def latest(self) -> SampleBlock:
        """The newest sample (an empty block before the first one)."""
        return self.read_since(max(0, self.seq - 1))


def publish_every(servo_hz: float, sample_hz: float) -> int:
    """Servo steps between published samples for about ``sample_hz`` samples per second."""
    if not (math.isfinite(servo_hz) and servo_hz > 0 and math.isfinite(sample_hz)
            and sample_hz > 0):
        raise GatewayError(f"publish_every({servo_hz!r}, {sample_hz!r}): expected rates > 0")
    return max(1, round(servo_hz / sample_hz))
