"""Interpreter and scheduler settings for a paced CAN cycle, applied and undone as a pair.

A paced cycle in CPython has four sources of latency a frame handler cannot fix:

* the GIL: a thread that wants it waits up to ``sys.getswitchinterval()`` (5 ms by
  default) for the running thread to let go. :class:`RealtimeSession` sets a short
  interval (default 0.1 ms) while the cycle runs;
* the cyclic garbage collector: a full (generation 2) collection walks every
  object of the process, milliseconds once numpy, canopen's object dictionaries and
  the generated model are loaded. The session freezes what exists at the start
  (``gc.freeze()``: set-up objects are never scanned again), holds off full
  collections until it ends, and turns automatic collection off: the young
  generations are collected by :func:`collect_young`, which the cycle calls where it
  has time (the canopen backend before it sleeps to its next SYNC, the drive twin after
  its TPDOs are out). An automatic collection runs in whichever thread allocates the
  700th object, often between a SYNC and its feedback: 0.3–3 ms each in a 1 kHz run
  here, a missed cycle; run at that point of every cycle it finds a few dozen objects
  and takes microseconds;
* the OS scheduler: on a busy machine a waking thread of the default policy may
  wait behind other processes for milliseconds. :func:`set_scheduling` asks for a
  real-time policy (``SCHED_FIFO``) for the calling thread and the threads it starts
  later; it needs the privilege (root or ``CAP_SYS_NICE``), and reports the policy it
  got instead of failing;
* idle CPUs: a CPU with nothing to run sleeps in an idle state, and a frame for a
  thread waiting on it waits for the CPU to wake (on a virtual machine, for the host
  to run the halted virtual CPU again). Asked to (``cpu_latency``, e.g. 0: idle CPUs
  poll; off by default), the session holds ``/dev/cpu_dma_latency`` open with that
  wake-up latency (Linux PM QoS, what ``cyclictest`` does) and releases it at its end:
  :class:`CpuLatencyRequest`. Measured on this project's 2-CPU virtual machine, a 1 kHz
  process-layout cycle, two alternating pairs of 8 s runs: SYNC → all six TPDOs
  handled p50 186-196 → 109 µs, p99 623-742 → 323-390 µs. But there the host then
  sees two virtual CPUs that never idle and preempts them for about 7 ms at a time:
  the bare pacing loop's longest lateness rose from 1.6-2.5 ms to 7.5-7.8 ms and its
  late cycles from 4-5 to 19-60 per 30 s (five alternating ``bench.can_loop`` runs),
  and such a stall stops a run (its feedback watchdog). Hence off by default; on a
  machine of one's own it is the usual real-time setting. It needs root (the device
  is root's); refused, the session goes on without it and says so
  (:attr:`RealtimeSession.cpu_latency_status`).

Settings are process-wide: sessions nest (the first one in saves, the last one out
restores).

:func:`wait_until` is the one pacer of a cycle on absolute deadlines (the canopen
backend's SYNC and ``bench/can_loop.py``'s bare-loop floor use it, so the floor is
the same pacing with nothing to do): sleep until ``spin`` before the deadline (the
kernel's wake-up is late by tens of microseconds, more on a busy machine), then
busy-wait. The busy wait yields the GIL (``time.sleep(0)``) so the bus's receive
threads run meanwhile (keeping the GIL for the last 50 µs was tried: no better in
A/B runs here, worse in two of them). The session also sets the calling thread's
timer slack to 1 µs (Linux; the default, 50 µs, lets the kernel defer a sleeper's
wake-up to batch timers).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import gc
import math
import os
import struct
import sys
import threading
import time
from dataclasses import dataclass

from ..errors import ConfigError

#: gen-2 threshold that never triggers within a run (collections are counted per gen-1 run)
_NO_FULL_COLLECTION = 2**30
POLICIES = ("default", "fifo", "rr", "nice")
_PR_SET_TIMERSLACK, _PR_GET_TIMERSLACK = 29, 30
TIMER_SLACK_NS = 1000
#: Linux PM QoS: the CPU wake-up latency a process asks for while it holds this open
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"
CPU_LATENCY_MAX = 1.0  # s: a request above this asks for nothing a cycle would notice


def wait_until(deadline: float, spin: float) -> float:
    """Return at ``time.perf_counter() >= deadline`` (s): sleep to ``spin`` s before it,
    then busy-wait, yielding the GIL. Returns the time it returned at."""
    ahead = deadline - time.perf_counter() - spin
    if ahead > 0.0:
        time.sleep(ahead)
    while (now := time.perf_counter()) < deadline:
        time.sleep(0)  # let the receive threads have the GIL
    return now


def collect_young(spare: bool = True) -> int:
    """Collect generation 0 (and 1, when it is due) if the automatic collector would have
    by now; a no-op outside a :class:`RealtimeSession`. The generation collected, or -1.

    Called where the caller has time to spare (see the module docstring); what it costs
    is what an automatic collection would have cost, at that point instead of any.
    ``spare=False`` (a cycle with no time left): only once ten times the garbage is due,
    so that a cycle that is always late still bounds the young generation.
    """
    if not RealtimeSession.manual_gc:
        return -1
    n0, n1, _ = gc.get_count()
    t0, t1, _ = gc.get_threshold()
    if n0 < (t0 if spare else 10 * t0):
        return -1
    gen = 1 if n1 + 1 >= t1 else 0
    gc.collect(gen)
    return gen


@functools.cache
def libc() -> ctypes.CDLL | None:
    """The C library (Linux, with errno kept), or None elsewhere; looked up once."""
    # once per process: find_library runs ldconfig (tens of ms), and the session's stop
    # called it again at the end of every real-time run
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


def timer_slack(ns: int | None = None) -> int | None:
    """The calling thread's timer slack, ns (Linux ``prctl``); set it to ``ns`` first if
    given. None where there is no such setting."""
    c = libc()
    if c is None:
        return None
    if ns is not None:
        c.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0)
    got = int(c.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
    return got if got >= 0 else None


@dataclass(frozen=True)
class SchedulingResult:
    """What :func:`set_scheduling` got: ``policy`` as applied, and why not the asked one."""

    requested: str
    policy: str  # "default", "fifo", "rr", "nice"
    priority: int  # real-time priority (fifo, rr) or nice value (default, nice)
    note: str = ""

    def describe(self) -> str:
        """E.g. ``"SCHED_FIFO priority 50"`` or ``"default (SCHED_OTHER, nice 0); fifo
        refused: ..."``."""
        if self.policy in ("fifo", "rr"):
            text = f"SCHED_{self.policy.upper()} priority {self.priority}"
        else:
            text = f"{'default' if self.policy == 'default' else 'nice'} (SCHED_OTHER, " \
                   f"nice {self.priority})"
        return f"{text}; {self.note}" if self.note else text


def check_scheduling(policy: str, priority: int | None = None) -> None:
    """Raise :class:`ConfigError` unless :func:`set_scheduling` would take these values."""
    if policy not in POLICIES:
        raise ConfigError(f"sched = {policy!r}: expected one of {', '.join(POLICIES)}")
    if priority is None or policy == "default":
        return
    if policy in ("fifo", "rr"):
        if not (isinstance(priority, int) and 1 <= priority <= 99):
            raise ConfigError(f"sched priority = {priority!r}: expected 1..99 for {policy}")
    elif not (isinstance(priority, int) and -20 <= priority <= 19):
        raise ConfigError(f"sched priority = {priority!r}: expected a nice value -20..19")


def set_scheduling(policy: str = "default", priority: int | None = None) -> SchedulingResult:
    """Scheduling policy for the calling thread (Linux: threads started later inherit it).

    Parameters
    ----------
    policy:
        ``"default"`` (leave it), ``"fifo"`` / ``"rr"`` (``SCHED_FIFO`` / ``SCHED_RR``
        at real-time ``priority``, 1..99, default 50) or ``"nice"`` (``SCHED_OTHER`` at
        nice ``priority``, −20..19, default −10).

    Returns what was applied; a refused request (no privilege, no such policy on this
    OS) falls back to the current policy and says why in ``note``.
    """
    check_scheduling(policy, priority)
    if policy in ("fifo", "rr"):
        prio = 50 if priority is None else priority
        const = getattr(os, f"SCHED_{policy.upper()}", None)
        if const is None or not hasattr(os, "sched_setscheduler"):
            return SchedulingResult(policy, "default", _nice(), f"{policy}: not on this OS")
        try:
            os.sched_setscheduler(0, const, os.sched_param(prio))
        except OSError as err:
            return SchedulingResult(policy, "default", _nice(), f"{policy} refused: {err}")
        return SchedulingResult(policy, policy, prio)
    if policy == "nice":
        want = -10 if priority is None else priority
        try:
            os.nice(want - _nice())
        except OSError as err:
            return SchedulingResult(policy, "default", _nice(), f"nice {want} refused: {err}")
        return SchedulingResult(policy, "nice", _nice())
    return SchedulingResult(policy, "default", _nice())


def _nice() -> int:
    return os.nice(0) if hasattr(os, "nice") else 0


def check_cpu_latency(value: object, key: str = "cpu_latency") -> float | None:
    """``value`` as a CPU wake-up latency request, s (None: no request), or ConfigError."""
    if value is None or value is False:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or \
            not math.isfinite(value) or not 0.0 <= value <= CPU_LATENCY_MAX:
        raise ConfigError(f"{key} = {value!r}: expected a wake-up latency in "
                          f"0..{CPU_LATENCY_MAX:g} s (0: idle CPUs poll), or false (no request)")
    return float(value)


class CpuLatencyRequest:
    """A Linux PM QoS request for the CPUs' wake-up latency, held while it is open.

    :meth:`open` writes the latency (µs, a 32-bit integer) to :data:`CPU_LATENCY_DEVICE`
    and keeps the file open: the kernel keeps every CPU's idle states within it (0: the
    idle loop polls) until :meth:`close` or the process ends. Each open request counts;
    the kernel applies the smallest. ``status`` says what happened (``"held: 0 µs"``,
    ``"held: 0 µs, released"``, ``"refused: ..."``, ``"off"``).
    """

    def __init__(self, latency: float | None, device: str | None = None) -> None:
        self.latency = check_cpu_latency(latency)
        self.device = CPU_LATENCY_DEVICE if device is None else device
        self.status = "off"
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """The request is in force."""
        return self._fd is not None

    def open(self) -> bool:
        """Make the request (idempotent); whether it is held."""
        if self._fd is not None or self.latency is None:
            return self._fd is not None
        us = round(self.latency * 1e6)
        try:
            fd = os.open(self.device, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as err:
            self.status = f"refused: {err}"
            return False
        try:
            os.write(fd, struct.pack("=i", us))
        except OSError as err:
            os.close(fd)
            self.status = f"refused: {err}"
            return False
        self._fd = fd
        self.status = f"held: {us} µs"
        return True

    def close(self) -> None:
        """Withdraw the request (idempotent)."""
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)
            self.status += ", released"  # what it was stays readable after the run


class RealtimeSession:
    """Short GIL switch interval and no full GC collections between :meth:`start` and
    :meth:`stop` (see the module docstring).

    Parameters
    ----------
    switch_interval:
        ``sys.setswitchinterval`` during the session, s (None: leave it).
    freeze_gc:
        ``gc.freeze()`` at the start, no generation-2 collection until the end, and the
        young generations collected only by :func:`collect_young`.
    cpu_latency:
        the CPU wake-up latency asked of the kernel during the session, s (0: idle CPUs
        poll; None, the default: no request): a :class:`CpuLatencyRequest`, reported by
        :attr:`cpu_latency_status`.
    """

    _lock = threading.Lock()
    _depth = 0
    #: automatic collection is off: :func:`collect_young` does its work
    manual_gc = False
    _saved: tuple[float, tuple[int, ...], bool, bool] | None = None

    def __init__(self, *, switch_interval: float | None = 1e-4, freeze_gc: bool = True,
                 cpu_latency: float | None = None) -> None:
        if switch_interval is not None and not (
                isinstance(switch_interval, int | float) and 1e-6 <= switch_interval <= 0.1):
            raise ConfigError(f"switch_interval = {switch_interval!r} s: expected 1e-6..0.1 s")
        self.switch_interval = switch_interval
        self.freeze_gc = freeze_gc
        self.active = False
        self._slack: int | None = None
        self._latency = CpuLatencyRequest(cpu_latency)

    @property
    def cpu_latency_status(self) -> str:
        """What became of the CPU latency request (``"held: 0 µs"``, then ``"held: 0 µs,
        released"``; ``"refused: ..."``, ``"off"``)."""
        return self._latency.status

    def start(self) -> None:
        """Apply the settings (idempotent per session)."""
        if self.active:
            return
        cls = RealtimeSession
        with cls._lock:
            if cls._depth == 0:
                cls._saved = (sys.getswitchinterval(), gc.get_threshold(), gc.isenabled(),
                              gc.get_freeze_count() > 0)
            cls._depth += 1
            if self.switch_interval is not None:
                sys.setswitchinterval(self.switch_interval)
            if self.freeze_gc:
                gc.collect()  # the set-up's garbage goes now, not during the cycle
                gc.freeze()
                t0, t1, *_ = gc.get_threshold()
                gc.set_threshold(t0, t1, _NO_FULL_COLLECTION)
                gc.disable()  # collect_young() runs the young generations instead
                cls.manual_gc = True
        self._slack = timer_slack()  # this thread's, restored by stop() in the same thread
        timer_slack(TIMER_SLACK_NS)
        self._latency.open()  # after the set-up collection: it is the cycle's, not its
        self.active = True

    def stop(self) -> None:
        """Undo :meth:`start` (the last session out restores the saved values)."""
        if not self.active:
            return
        self.active = False
        self._latency.close()
        if self._slack is not None:
            timer_slack(self._slack)
        cls = RealtimeSession
        with cls._lock:
            cls._depth -= 1
            if cls._depth > 0 or cls._saved is None:
                return
            interval, threshold, enabled, frozen_before = cls._saved
            cls._saved = None
            cls.manual_gc = False
            sys.setswitchinterval(interval)
            gc.set_threshold(*threshold)
            if not frozen_before:  # unfreeze() is all or nothing: leave someone else's
                gc.unfreeze()
            if enabled:
                gc.enable()
