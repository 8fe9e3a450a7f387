"""The one python-can listener the gateway and the simulated drives use: it never raises.

A python-can ``Notifier`` runs its listeners in its own thread, and an exception out of
``on_message_received`` ends that thread: every later frame is lost without a word.
:class:`SafeListener` calls the owner's frame handler, and hands any exception (and
any receive error the Notifier reports) to the owner's error callback, which decides
how to report it (the gateway latches a fault, the drive simulator logs).

:class:`SharedReceive` lets a second thread (the gateway's cycle) take the frames that
are already waiting on a bus whose receive thread has not run yet; see there.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import can

from .udp_echo import DatagramReader

__all__ = ["SafeListener", "SharedReceive"]


class SafeListener(can.Listener):
    """A ``can.Listener`` that never raises out of its callbacks.

    Parameters
    ----------
    on_frame:
        Called with each received frame.
    on_problem:
        Called with ``(frame, exception)`` when ``on_frame`` raised (``frame`` is the
        frame it was handling), or ``(None, exception)`` for a receive error; it must
        not raise itself (what it raises is dropped, so the thread survives).
    """

    def __init__(self, on_frame: Callable[[can.Message], None],
                 on_problem: Callable[[can.Message | None, Exception], None],
                 after: Callable[[], None] | None = None) -> None:
        self._on_frame = on_frame
        self._on_problem = on_problem
        self._after = after  # called once a frame is handled (SharedReceive.done)
        #: problems the error callback itself failed to report (it raised)
        self.unreported = 0

    def on_message_received(self, msg: can.Message) -> None:
        try:
            self._on_frame(msg)
        except Exception as err:  # report and keep receiving
            self._report(msg, err)
        finally:
            if self._after is not None:
                self._after()

    def on_error(self, exc: Exception) -> None:
        self._report(None, exc)

    def _report(self, msg: can.Message | None, err: Exception) -> None:
        try:
            self._on_problem(msg, err)
        except Exception:  # the receive thread must outlive a broken reporter: count it
            self.unreported += 1

    def stop(self) -> None:
        return None


class SharedReceive:
    """The receive side of a bus with a file descriptor, for its Notifier *and* a cycle.

    A paced cycle waits for its feedback while the bus's receive thread takes the frames
    off the socket. On a busy machine that thread may not get a CPU for milliseconds
    although the frames are there (a 1 kHz run: 107 of 173 incomplete cycles had
    datagrams waiting in the gateway's socket when the cycle gave up). :meth:`collect`
    lets the cycle's own thread, which is running, take and handle them instead.

    Give this object to ``can.Notifier`` in place of the bus. A frame is read and
    handled by one thread at a time, in the order it was received: the receive thread
    holds a lock from reading a frame until its listener has handled it (the listener
    calls :meth:`done`: ``SafeListener(..., after=shared.done)``), and :meth:`collect`
    runs only while no frame is in the receive thread's hands. The receive thread waits
    for the descriptor (``select``) without the lock, so it never holds up a collect.
    """

    def __init__(self, bus: Any, fd: int | None = None) -> None:
        self.bus = bus
        self._fd = int(bus.fileno()) if fd is None else fd  # fd: the caller asked already
        if self._fd < 0:
            raise ValueError(f"{bus!r}: no file descriptor to wait on")
        self.channel_info = f"{bus.channel_info} (shared receive)"
        self._lock = threading.Lock()
        self._held = False  # a frame read by the receive thread, not yet handled
        # udp_multicast: its datagrams read directly (a third of bus.recv's cost)
        self.reader = DatagramReader.of(bus)
        self._read: Callable[[], can.Message | None] = \
            self.reader.read if self.reader is not None else partial(bus.recv, 0)

    @classmethod
    def of(cls, bus: Any) -> SharedReceive | None:
        """One for ``bus``, or None where it has no file descriptor (python-can's
        ``virtual`` bus, the fault and trace wrappers): those keep the plain Notifier."""
        try:
            fd = int(bus.fileno())
        except (NotImplementedError, AttributeError, OSError, ValueError):
            return None
        return cls(bus, fd) if fd >= 0 else None

    def fileno(self) -> int:
        """Not offered: the Notifier must read in a thread (it waits in :meth:`recv`)."""
        raise NotImplementedError

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """The next frame, with the lock held until :meth:`done` (receive thread only)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            self._lock.acquire()
            try:
                msg: can.Message | None = self._read()
            except BaseException:
                self._lock.release()
                raise
            if msg is not None:
                self._held = True
                return msg  # the listener handles it, then done() releases the lock
            self._lock.release()
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                return None
            select.select([self._fd], [], [], left)  # a frame is waiting, or the timeout

    def done(self) -> None:
        """The frame :meth:`recv` returned has been handled (by its listener)."""
        if self._held:
            self._held = False
            self._lock.release()

    def collect(self, handle: Callable[[can.Message], None], complete: Callable[[], bool],
                deadline: float, limit: int = 256) -> int:
        """Receive and handle frames in this thread until ``complete()`` or ``deadline``.

        The cycle's wait for its feedback: the frames are taken off the socket by the
        thread that needs them, so no receive thread has to wake, take the GIL and then
        wake the cycle (two hand-offs per cycle, each one a scheduler decision on a busy
        machine). The lock is held for the whole wait, so the receive thread, woken by
        the same frames, blocks outside the GIL until the window ends and then takes what
        is left (heartbeats, EMCYs, SDO answers, late TPDOs). ``deadline`` is on
        ``time.perf_counter()``'s clock; ``limit`` bounds the frames taken in one wait (a
        flooded bus cannot hold the cycle past its deadline by more than that many).
        Returns how many frames it handled.
        """
        left = deadline - time.perf_counter()
        if left <= 0 or not self._lock.acquire(timeout=left):
            return 0
        n = 0
        try:
            while n < limit and not complete():
                msg: can.Message | None = self._read()
                if msg is not None:
                    handle(msg)
                    n += 1
                    continue
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                select.select([self._fd], [], [], left)
        finally:
            self._lock.release()
        return n

    def close(self) -> None:
        """Close the direct reader's socket, if any (idempotent; the bus is the owner's)."""
        if self.reader is not None:
            self.reader.close()
