"""Bus traces: every frame a CAN user sends or receives, to ASC or BLF (python-can loggers).

:class:`TracingBus` wraps a bus. Each frame is stamped when it passes this interface,
from one clock (:class:`TraceClock`: wall time at the start plus a monotonic counter,
so a clock step never shows): a sent frame (marked ``is_rx = False``) once the bus
took it, a received frame (``is_rx = True``) when ``recv`` returned it, never with
the stamp another process gave it. Stamping and queueing happen under one lock, so
the queue, and so the file, is in time order; the writer checks that it stays so
(``out_of_order`` counts any frame that would not be, written at its predecessor's
time, and logs it). Each frame is put on a queue at the cost of one append; a writer thread drains
the queue into ``can.Logger(path)`` (the format follows the suffix: ``.asc``,
``.blf``, ``.log``, ``.csv``, ``.trc``), so file I/O never runs inside the control
cycle. :meth:`TracingBus.shutdown` writes what is left and closes the file; the
file then reads back with ``can.LogReader``.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from pathlib import Path
from typing import Any

import can

from ..errors import BackendInitError

log = logging.getLogger("armcosim.can.trace")

_STOP = object()


def read_trace(path: str | Path) -> list[can.Message]:
    """All frames of a trace file, in file order."""
    with can.LogReader(str(path)) as reader:
        return list(reader)


class TraceClock:
    """One clock for a trace: ``time.time()`` at creation plus ``perf_counter`` since, s."""

    def __init__(self) -> None:
        self._wall0 = time.time()
        self._perf0 = time.perf_counter()

    def now(self) -> float:
        """Seconds since the epoch, never decreasing."""
        return self._wall0 + (time.perf_counter() - self._perf0)


def _copy(msg: can.Message, timestamp: float, is_rx: bool) -> can.Message:
    # a copy: the sender may reuse and change its message object right away
    return can.Message(
        timestamp=timestamp, arbitration_id=msg.arbitration_id,
        is_extended_id=msg.is_extended_id, is_remote_frame=msg.is_remote_frame,
        is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=bytes(msg.data),
        is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
        error_state_indicator=msg.error_state_indicator, is_rx=is_rx,
        channel=msg.channel, check=False)


class TracingBus(can.BusABC):
    """Wrap ``inner`` and log every frame it sends or receives to ``path``.

    Parameters
    ----------
    inner:
        The bus to trace; it is shut down with this wrapper.
    path:
        Trace file; its suffix picks the format.

    Raises
    ------
    BackendInitError
        The file cannot be created or the format is unknown.
    """

    def __init__(self, inner: can.BusABC, path: str | Path, **kwargs: Any) -> None:
        self.inner = inner
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = can.Logger(str(self.path))
        except (OSError, ValueError) as err:
            raise BackendInitError(f"trace = {str(path)!r}: cannot write a CAN trace there "
                                   f"({err})") from err
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._clock = TraceClock()
        self._stamp_lock = threading.Lock()
        self.frames = 0
        self.write_errors = 0
        self.out_of_order = 0
        self._last = -math.inf
        self._thread = threading.Thread(target=self._drain, name=f"trace {self.path.name}",
                                        daemon=True)
        self._thread.start()
        self.channel_info = f"trace({inner.channel_info})"
        super().__init__(channel=inner.channel_info, **kwargs)

    def _drain(self) -> None:
        while True:
            msg = self._queue.get()
            if msg is _STOP:
                return
            if msg.timestamp < self._last:  # cannot happen (stamped under one lock)
                self.out_of_order += 1
                log.error("trace %s: frame 0x%X stamped %.6f s before its predecessor",
                          self.path, msg.arbitration_id, self._last - msg.timestamp)
                msg.timestamp = self._last
            self._last = msg.timestamp
            try:
                self._writer.on_message_received(msg)
            except Exception as err:  # a bad frame must not end the trace
                self.write_errors += 1
                log.error("trace %s: cannot write a frame: %s", self.path, err)

    def _log(self, msg: can.Message, is_rx: bool) -> None:
        with self._stamp_lock:  # the stamp and the place in the queue agree
            self._queue.put(_copy(msg, self._clock.now(), is_rx))
            self.frames += 1

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.inner.send(msg, timeout)
        self._log(msg, is_rx=False)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self.inner.recv(timeout)
        if msg is not None:
            self._log(msg, is_rx=True)
        return msg, False

    def shutdown(self) -> None:
        if self._is_shutdown:
            return
        super().shutdown()
        try:
            self.inner.shutdown()
        finally:
            self._queue.put(_STOP)
            self._thread.join(timeout=10.0)
            self._writer.stop()
