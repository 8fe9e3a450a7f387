"""The one python-can listener the gateway and the simulated drives use: it never raises.

A python-can ``Notifier`` runs its listeners in its own thread, and an exception out of
``on_message_received`` ends that thread: every later frame is lost without a word.
:class:`SafeListener` calls the owner's frame handler, and hands any exception (and
any receive error the Notifier reports) to the owner's error callback, which decides
how to report it (the gateway latches a fault, the drive simulator logs).
"""

from __future__ import annotations

from collections.abc import Callable

import can

__all__ = ["SafeListener"]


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
                 on_problem: Callable[[can.Message | None, Exception], None]) -> None:
        self._on_frame = on_frame
        self._on_problem = on_problem
        #: problems the error callback itself failed to report (it raised)
        self.unreported = 0

    def on_message_received(self, msg: can.Message) -> None:
        try:
            self._on_frame(msg)
        except Exception as err:  # report and keep receiving
            self._report(msg, err)

    def on_error(self, exc: Exception) -> None:
        self._report(None, exc)

    def _report(self, msg: can.Message | None, err: Exception) -> None:
        try:
            self._on_problem(msg, err)
        except Exception:  # the receive thread must outlive a broken reporter: count it
            self.unreported += 1

    def stop(self) -> None:
        return None
