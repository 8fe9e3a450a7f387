"""A workaround for FMPy's process-wide FMI 1/2 logger proxy (FMPy 0.3.x).

FMPy formats an FMI 2 FMU's variadic log messages in a small C library that keeps
*one* global target (``fmpy.logging.addLoggerProxy``). ``simulate_fmu(logger=f)``
points that global at a ctypes thunk of ``f`` which is freed when the call returns;
every FMI 2 FMU instantiated later with FMPy's default callbacks then logs through the
freed thunk, and the process dies with a segmentation fault at the first message (for
example a refused ``fmi2DoStep``). :func:`restore_logger_proxy`, called after every
such ``simulate_fmu``, points the global back at a permanent thunk of FMPy's own
``printLogMessage``, which is what the default callbacks had.

:func:`fmi2_callbacks` avoids the proxy altogether for an importer that wants an FMI 2
FMU's messages itself: its own logger, FMPy's ``calloc``/``free``.
"""

from __future__ import annotations

from collections.abc import Callable
from ctypes import byref
from typing import Any

__all__ = ["fmi2_callbacks", "restore_logger_proxy"]

_THUNK: list[Any] = []  # one ctypes thunk of printLogMessage, alive as long as the process


def restore_logger_proxy() -> None:
    """Make FMPy's FMI 1/2 logger proxy call FMPy's default logger again.

    The proxy takes a callbacks structure's logger as its target and puts itself in its
    place (once per structure), so each call hands it a fresh structure whose logger is
    the one permanent thunk.
    """
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage
    from fmpy.logging import addLoggerProxy

    if not _THUNK:
        _THUNK.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _THUNK[0]
    addLoggerProxy(byref(callbacks))


def fmi2_callbacks(logger: Callable[[object, bytes, int, bytes, bytes], None]) -> Any:
    """An ``fmi2CallbackFunctions`` with ``logger`` and FMPy's ``calloc`` and ``free``.

    ``logger(env, instance_name, status, category, message)`` receives the message as
    the FMU passed it (a printf format; the armcosim wrapper sends it with ``%`` doubled
    and no arguments). The caller keeps the returned structure alive as long as the
    instance: the FMU holds pointers to its members.
    """
    from fmpy.fmi2 import (
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks
