"""Ctrl-C ends a command with one line from the command, none from its helper processes.

A terminal's Ctrl-C sends SIGINT to every process of the foreground process group:
the command, and also the Dask workers and nannies of a sweep and the monitor's web
server process. Those helpers are ended by the command as it stops (the cluster is
closed, the server's socket is closed), so they ignore SIGINT rather than each print
a ``KeyboardInterrupt`` traceback. :func:`ignore_sigint` does that in a process;
:data:`DASK_PRELOAD` is the Dask setting that makes every worker a ``LocalCluster``
starts call it (through :func:`dask_setup`, Dask's preload hook).

Those workers' scheduler lives in the command's own process, so when the command
stops, a worker can find the scheduler gone before its own shutdown reaches it: its
next heartbeat then fails and Dask logs that at ERROR level, with a traceback. For
these workers that is always the command ending, never a fault, so the hook drops
that one record (:class:`_SchedulerGone`); every other message of theirs is kept.
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import Any

#: Dask configuration: workers started under it load this module, which ignores SIGINT
DASK_PRELOAD: dict[str, Any] = {"distributed.worker.preload": ["armcosim.gateway.interrupts"]}


def ignore_sigint() -> None:
    """Ignore SIGINT in this process (only the main thread may change a handler)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _SchedulerGone(logging.Filter):
    """Drops the worker's "Failed to communicate with scheduler during heartbeat"."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("Failed to communicate with scheduler during "
                                              "heartbeat")


def dask_setup(worker: Any) -> None:
    """Dask preload hook, run once in each worker process as it starts."""
    ignore_sigint()
    logging.getLogger("distributed.worker").addFilter(_SchedulerGone())
