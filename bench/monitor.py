"""The control loop's step rate with the live monitor attached (two tabs open) and without.

Run from the repository root (not part of CI)::

    python -m bench.monitor               # a table
    python -m bench.monitor --json        # exactly one JSON object on stdout
    python -m bench.monitor --duration 10 --repeats 5 --tabs ws
    python -m bench.monitor --pool run1.json run2.json …   # the paired rounds of several
                                                            # --json outputs, pooled

Both sides run the same configuration (puma560, ``sim`` backend, PID + gravity at
1 kHz along a back-and-forth path of ``--duration`` simulated seconds) as fast as
possible (no pacing), so the step rate shows every cost the monitor adds to the
loop's thread: the observer hook (a step number into the tap every 10 steps), the GIL
taken by the bridge thread (:data:`~armcosim.gateway.monitor.hub.FRAME_HZ` updates
a second to the web-server process) and the CPU the web server and the tabs use.
*Without*: a bare :class:`~armcosim.gateway.loop.ControlLoop`. *With*: the
monitor's own :class:`~armcosim.gateway.monitor.session.RunManager` and
:class:`~armcosim.gateway.monitor.server.MonitorServer`, and two tabs watching the
run: headless Chromium pages of the real page, a window each (``--tabs chromium``,
the default), or two WebSocket clients in their own processes that read every
frame (``--tabs ws``). By default one browser session serves every round
(:func:`session_rounds`): its two tabs stay connected, idle in the bare rounds (their
CPU then is ``idle_cpu_pct``) and watching in the monitored ones, as an operator's
tabs would; each round starts once the browser is quiet (:func:`settle_tabs`,
``settle_s`` in the JSON). ``--fresh`` starts a new browser for every monitored
round instead, so the bare rounds run with no browser at all; a freshly started
Chromium keeps both cores busy for about a second whatever it shows (about:blank
too), so those rounds too wait until it is quiet (``--no-settle``: at once), and
several seconds of browser start-up lie between a monitored round and its bare
neighbours. Rounds alternate (without, with, without, …); the medians (and the best
rounds, which other load on the machine disturbs least) are reported, and
``paired_slowdown_pct``: the median over the monitored rounds of each one's rate
against the bare rounds either side of it (the machine's speed drifts over seconds;
a pair sees nearly the same drift). Target:
``steps_per_s_with`` within 2 % of ``steps_per_s_without`` (:data:`TARGET_PCT`; issue 20,
the medians). ``watch_cpu_pct``: the CPU the web server and the tabs used during the
monitored rounds (% of one core, median): what a quiet machine's other core must absorb;
``in_loop_cpu_pct``: the same while a loop ran (bare and monitored rounds).

Where the loop's time goes: ``loop_runqueue_pct`` and ``loop_blocked_pct`` split the
loop thread's wall time (``/proc/thread-self/schedstat``) into runnable-but-waiting for
a CPU and blocked (off the CPU without being runnable: the GIL, which the bridge thread
takes five times a second, or I/O). Measured on this 2-CPU machine shared with other
work (13 runs): blocked 0.1-0.8 % in both kinds of round (the monitor's process costs
the loop nothing measurable at the GIL), waiting for a CPU 2-48 % bare (the other work)
and 6-16 points more in the monitored rounds of the same run: the slowdown is the CPU
that Chromium's renderers, raster workers and compositor take on the loop's cores.

Round length: ``--duration`` 100 simulated s by default, about 1 s of the loop's wall
time at today's 80-120k steps/s. The default was 30 s when the loop ran about 30k
steps/s (about 1 s then, chosen over 10 s = 0.3 s as "too short for a steady rate");
since the loop's per-step overhead was cut (issue 20 item 5) 30 s lasted 0.3 s again,
and a round that short is mostly the start of a run on the page (status, run card,
reset, the first frames): the tabs used 18-20 % of a core during a 30 s round's loop
and 11-13 % during a 100 s round's (21-25 and 17 % before the page's budget counted
whole frames). An operator's run is paced (1 kHz: a 30 s run
lasts 30 s), so its start is a far smaller share of it than even 1 s makes it;
``--duration 30`` still measures the old rounds.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np

from armcosim.gateway import jsonio
from armcosim.gateway.can.realtime import POLICIES, set_scheduling
from armcosim.gateway.config import RunConfig
from armcosim.gateway.control import Servo, ServoConfig
from armcosim.gateway.experiment import make_backend, make_path
from armcosim.gateway.loop import ControlLoop, RunResult
from armcosim.gateway.monitor.server import MonitorServer
from armcosim.gateway.monitor.session import Run, RunManager
from armcosim.gateway.supervisor import Supervisor

A = [0.0] * 6
B = [0.4, -0.3, 0.3, 0.5, -0.4, 0.6]
CHROMIUM = "/usr/bin/chromium"
CPU_RATES: dict[str, list[float]] = {"without": [], "with": [], "neighbour": [], "warm-up": []}
TIMEOUT = 120.0  # s for one round
SETTLE_WINDOW = 0.25  # s over which the tabs' CPU use is measured while they settle
SETTLE_BELOW = 0.10  # CPU seconds per second (all the browser's processes): settled
SETTLE_TIMEOUT = 15.0  # s
SETTLED: list[float] = []  # s each round waited for the tabs to settle
TARGET_PCT = 2.0  # slowdown of the medians with two tabs, %


def config(duration: float) -> dict[str, Any]:
    """The run: back and forth between A and B in 1.5 s segments."""
    n = max(1, math.ceil(duration / 1.5))
    return {
        "name": "bench_monitor", "robot": "puma560", "backend": "sim", "settle": 0.0,
        "rates": {"servo_hz": 1000.0, "path_hz": 100.0},
        "trajectory": {"kind": "multipoint", "points": [A if i % 2 == 0 else B
                                                        for i in range(n + 1)],
                       "durations": [duration / n] * n, "degree": 5},
        "controller": {"law": "pid_gravity", "kp": 3000.0, "ki": 3000.0, "kd": 100.0},
        "output": {"format": "csv"},
    }


_THREAD_CPU: dict[int, float] = {}  # id(loop) -> CPU seconds of the thread that ran it
_THREAD_WAIT: dict[int, tuple[float, float]] = {}  # id(loop) -> (runqueue, blocked) / wall
WAITS: dict[str, list[tuple[float, float]]] = {"without": [], "with": []}
_CHILD_CPU: dict[int, float] = {}  # id(loop) -> % of a core the tabs and web server used
IN_LOOP_CPU: dict[str, list[float]] = {"without": [], "with": []}  # ... while it ran
_RUN = ControlLoop.run


def _schedstat() -> tuple[float, float] | None:
    """(s on a CPU, s runnable but waiting for one) of the calling thread so far (Linux
    ``/proc/thread-self/schedstat``; None elsewhere)."""
    try:
        on_cpu, waiting = Path("/proc/thread-self/schedstat").read_text().split()[:2]
    except (OSError, ValueError):
        return None
    return int(on_cpu) * 1e-9, int(waiting) * 1e-9


def _timed_run(self: ControlLoop) -> RunResult:
    """``ControlLoop.run`` that also notes the CPU time of its thread and where its wall
    time went: the share spent runnable but waiting for a CPU (the machine's other load,
    the tabs included) and the share blocked (off the CPU without being runnable: waiting
    for the GIL, which the monitor's bridge thread takes, or for I/O)."""
    c0 = _children_cpu()
    t0, s0, w0 = time.thread_time(), _schedstat(), time.perf_counter()
    try:
        return _RUN(self)
    finally:
        wall, s1 = time.perf_counter() - w0, _schedstat()
        _THREAD_CPU[id(self)] = time.thread_time() - t0
        c1 = _children_cpu()
        if c0 is not None and c1 is not None and wall > 0:
            _CHILD_CPU[id(self)] = 100.0 * (c1 - c0) / wall
        if s0 is not None and s1 is not None and wall > 0:
            on_cpu, queued = s1[0] - s0[0], s1[1] - s0[1]
            _THREAD_WAIT[id(self)] = (queued / wall, max(0.0, wall - on_cpu - queued) / wall)


def hook_cost_us(every: int = 10, n: int = 20_000) -> float:
    """µs per servo step that the observer hook costs the loop's thread (best of 3).

    As :meth:`ControlLoop._observe` does every ``every`` steps: ``publish`` (the
    step's number into the tap's ring) and ``poll``. The figure is the time of one
    such call divided by ``every``.
    """
    from armcosim.gateway.monitor.tap import LoopTap
    from armcosim.gateway.record import Recorder

    best = math.inf
    for _ in range(3):
        tap = LoopTap(every=every)
        tap.attach(Recorder(n))
        t0 = time.perf_counter()
        for k in range(n):
            tap.publish(k, False, None)
            tap.poll()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6 / every


def tick_cost_us(steps: int = 600_000, n: int = 200) -> tuple[float, float]:
    """µs one bridge tick spends gathering its samples, and the floor (median of ``n``).

    Ours: :meth:`~armcosim.gateway.monitor.tap.LoopTap.read_records` of the newest 32
    published samples (the :class:`~armcosim.gateway.monitor.bridge.Collector`'s
    ``per_tick``) from a recording of ``steps`` servo steps (600 000: ten minutes at
    1 kHz), under the loop's GIL. The floor: the same rows copied from one contiguous
    (samples, record width) array by one fancy index. Until issue 20 the channels were
    read with ``np.take(..., out=...)``, which copies a strided source whole first:
    about 3.6 ms per channel at this length, 11 % of a core in the bridge thread.
    """
    from armcosim.gateway.monitor.frames import record_width
    from armcosim.gateway.monitor.tap import LoopTap
    from armcosim.gateway.record import Recorder

    rec = Recorder(steps)
    rec.n = steps
    tap = LoopTap(every=10, capacity=2048)
    tap.attach(rec)
    for k in range(0, steps, 10)[-2048:]:
        tap.publish(k, False, None)
    flat = np.zeros((steps, record_width(6)))
    rows = np.arange(steps - 320, steps, 10)
    ours: list[float] = []
    floor: list[float] = []
    for _ in range(n):
        t0 = time.perf_counter()
        tap.read_records(tap.seq - 32, limit=32)
        t1 = time.perf_counter()
        flat[rows].copy()
        t2 = time.perf_counter()
        ours.append(t1 - t0)
        floor.append(t2 - t1)
    return statistics.median(ours) * 1e6, statistics.median(floor) * 1e6


SCHED: dict[str, Any] = {"sched": "default", "sched_priority": None}  # --sched, --priority
SCHED_GOT: list[str] = []  # what the bare rounds' threads got


def bare_rate(cfg: RunConfig, key: str = "without") -> float:
    """Steps per second of a loop without an observer (CPU-time rate into ``CPU_RATES[key]``).

    With ``--sched`` the loop runs in a thread of its own with that scheduling, as the
    monitor runs each run's loop (nothing to undo afterwards).
    """
    if SCHED["sched"] == "default":
        return _bare_rate(cfg, key)
    out: list[float] = []
    errors: list[BaseException] = []

    def work() -> None:
        try:
            SCHED_GOT.append(set_scheduling(SCHED["sched"], SCHED["sched_priority"]).describe())
            out.append(_bare_rate(cfg, key))
        except BaseException as err:  # re-raised in the caller
            errors.append(err)

    th = threading.Thread(target=work, name="bench-bare-loop")
    th.start()
    th.join(TIMEOUT)
    if errors:
        raise errors[0]
    if not out:
        raise SystemExit("the bare round did not finish")
    return out[0]


def _bare_rate(cfg: RunConfig, key: str) -> float:
    backend = make_backend(cfg)
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits), settle=0.0)
    r = loop.run()
    if r.status != "completed":
        raise SystemExit(f"bench run failed: {r.reason}")
    _note_loop(loop, r.steps, key)
    return r.steps / r.wall_time


def _note_loop(loop: ControlLoop, steps: int, key: str) -> None:
    """File what :func:`_timed_run` noted of ``loop`` under ``key``: its CPU-time rate
    (``CPU_RATES``), where its wall time went (``WAITS``) and the child processes' CPU
    meanwhile (``IN_LOOP_CPU``); the last two only for the keys they keep."""
    CPU_RATES[key].append(steps / _THREAD_CPU.pop(id(loop), math.nan))
    if key in WAITS and id(loop) in _THREAD_WAIT:
        WAITS[key].append(_THREAD_WAIT.pop(id(loop)))
    if key in IN_LOOP_CPU and id(loop) in _CHILD_CPU:
        IN_LOOP_CPU[key].append(_CHILD_CPU.pop(id(loop)))


@contextmanager
def chromium_tabs(url: str, n: int) -> Iterator[list[Any]]:
    """``n`` headless Chromium pages of the monitor."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox", "--disable-gpu",
                                           "--disable-dev-shm-usage"])
        try:
            pages = []
            for _ in range(n):  # a window each: both tabs visible and drawing
                page = browser.new_context(viewport={"width": 1400, "height": 900}).new_page()
                page.goto(url, wait_until="load", timeout=30_000)
                page.wait_for_function("() => window.armcosim.hello !== null", timeout=30_000)
                pages.append(page)
            yield pages
        finally:
            browser.close()


WS_TAB = """
import json, struct, sys
import numpy as np
from websockets.sync.client import connect
frames = samples = 0
with connect(sys.argv[1], open_timeout=5, close_timeout=2, max_size=None) as ws:
    try:
        while True:
            msg = ws.recv()
            if isinstance(msg, str):  # hello, replies
                json.loads(msg)
                continue
            # a data frame (gateway/monitor/frames.py): read it all, as a tab does
            _, _, flags, run, n, j, p, f, size = struct.unpack_from("<4sHHIIIIII", msg)
            if size:
                json.loads(msg[32:32 + size])
            np.frombuffer(msg, "<f8", offset=32 + size + -size % 8)
            frames += 1
            samples += n
            print(frames, samples, flush=True)
    except Exception:
        pass
"""


class WsTab:
    """A WebSocket client in its own process that reads and parses every frame, like a tab."""

    def __init__(self, url: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-c", WS_TAB, url],
                                     stdout=subprocess.PIPE, text=True)
        self.last = ""
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.last = line

    def seen(self) -> dict[str, int]:
        """Frames and samples received so far."""
        parts = self.last.split()
        return {"frames": int(parts[0]), "samples": int(parts[1])} if len(parts) == 2 else {}

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)
        self._thread.join(5)


def _children_cpu() -> float | None:
    """CPU seconds (user + system) used so far by this process's descendants (Linux
    ``/proc``; None elsewhere)."""
    proc = Path("/proc")
    if not (proc / "self" / "stat").is_file():
        return None
    tick = os.sysconf("SC_CLK_TCK")
    stats: dict[int, tuple[int, int]] = {}  # pid -> (parent pid, CPU ticks)
    for entry in proc.iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue  # gone meanwhile
            stats[int(entry.name)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    tree, grew = {os.getpid()}, True
    while grew:
        new = {pid for pid, (ppid, _) in stats.items() if ppid in tree} - tree
        tree |= new
        grew = bool(new)
    tree.discard(os.getpid())
    return sum(stats[pid][1] for pid in tree) / tick


def settle_tabs() -> float:
    """Wait until the freshly opened browser has finished starting (s waited).

    A headless Chromium that has just opened its pages keeps both cores busy for
    about a second whatever the page is (about:blank too): its own start-up, not the
    monitor's drawing. A run started at once would measure that burst, so the run
    starts once the browser and worker together use less than ``SETTLE_BELOW`` of a
    core over ``SETTLE_WINDOW`` (the tabs are open, connected and idle, as when an
    operator presses Start), or after ``SETTLE_TIMEOUT``.
    """
    t0 = time.monotonic()
    before = _children_cpu()
    if before is None:  # no /proc: a fixed wait as long as the burst lasts here
        time.sleep(2.0)
        return time.monotonic() - t0
    while time.monotonic() - t0 < SETTLE_TIMEOUT:
        time.sleep(SETTLE_WINDOW)
        now = _children_cpu()
        assert now is not None
        if now - before < SETTLE_BELOW * SETTLE_WINDOW:
            break
        before = now
    return time.monotonic() - t0


def pin(cpus: set[int] | None) -> None:
    """Run the calling thread (and what it starts from now on) on ``cpus`` (None: all)."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, cpus if cpus is not None else set(range(os.cpu_count() or 1)))


TAB_COUNTS = ("() => ({frames: window.armcosim.frames, samples: window.armcosim.samples,"
              " drawn: window.armcosim.drawnPlots, arm: window.armcosim.drawn3d,"
              " draw_ms: window.armcosim.drawMs,"
              " frame_ms: window.armcosim.msFrames / Math.max(1, window.armcosim.framesMeasured)})")
# what a Chromium tab saw: frames received, samples, plots and arm drawings, the drawing
# budget's interval (ms) and the mean cost of a frame to its end (ms)


def run_watched(manager: RunManager) -> tuple[Run, float]:
    """Start the manager's next run and wait for it to complete: the run and its step
    rate (its loop thread's CPU-time rate goes into ``CPU_RATES["with"]``)."""
    run = manager.start()
    if not run.done.wait(TIMEOUT):
        raise SystemExit("the monitored run did not finish")
    r = run.result
    if r is None or r.status != "completed" or run.loop is None:
        raise SystemExit(f"the monitored run failed: {run.reason}")
    _note_loop(run.loop, r.steps, "with")
    return run, r.steps / r.wall_time


def monitored_rate(data: dict[str, Any], tabs: str, out: Path, *,
                   pinned: bool = False, settle: bool = True) -> tuple[float, dict[str, Any]]:
    """Steps per second of the monitor's own run with two tabs watching; and what they saw.

    ``pinned``: the web server and the tabs on CPU 1, the control loop on CPU 0.
    ``settle``: start the run once the tabs have settled (:func:`settle_tabs`), not
    as soon as they are connected.
    """
    manager = RunManager(data, out_dir=out, pace=False, **SCHED)
    if pinned:
        pin({1})
    server = MonitorServer(manager).start()

    def watched_run(wait_settled: bool) -> tuple[Run, float]:
        """Once both tabs are connected (and settled): run, and let the last frames in."""
        _wait(lambda: server.clients == 2)
        if wait_settled:
            SETTLED.append(settle_tabs())
        if pinned:
            pin({0})
        done = run_watched(manager)
        time.sleep(0.3)
        return done

    try:
        if tabs == "chromium":
            with chromium_tabs(server.url, 2) as pages:
                run, rate = watched_run(settle)
                seen = [p.evaluate(TAB_COUNTS) for p in pages]
        else:
            clients = [WsTab(f"ws://127.0.0.1:{server.port}/ws") for _ in range(2)]
            try:
                run, rate = watched_run(False)  # no browser start-up to wait out
                seen = [c.seen() for c in clients]
            finally:
                for c in clients:
                    c.close()
    finally:
        manager.shutdown()
        server.close()
    return rate, {"tabs": seen, "published": run.tap.seq}


def session_rounds(data: dict[str, Any], cfg: RunConfig, repeats: int, out: Path, *,
                   pinned: bool = False) -> tuple[list[float], list[float], dict[str, Any]]:
    """Bare and monitored rounds alternating within one browser session (the default).

    Two Chromium tabs stay connected to one monitor throughout. Before every round
    the browser is let settle (:func:`settle_tabs`), so the bare rounds run beside
    idle tabs (their CPU then is reported as ``idle_cpu_pct``) and a monitored round
    follows its bare neighbours within about a second, which the host's drift over
    seconds hardly changes; a fresh browser per round (``--fresh``) puts several
    seconds of start-up between them. Returns the bare rates (one more than the
    monitored ones: a bare round either side of each), the monitored rates and facts.
    ``pinned``: the web server, the bridge thread and the tabs on CPU 1, both loops on
    CPU 0.
    """
    manager = RunManager(data, out_dir=out, pace=False, **SCHED)
    if pinned:
        pin({1})
    server = MonitorServer(manager).start()
    without: list[float] = []
    with_: list[float] = []
    idle: list[float] = []
    watch: list[float] = []  # CPU of the web server and the tabs while a run is watched
    try:
        with chromium_tabs(server.url, 2) as pages:
            _wait(lambda: server.clients == 2)
            if pinned:
                pin({0})  # this thread runs the bare loops and starts the monitored ones

            def bare() -> None:
                SETTLED.append(settle_tabs())
                c0, t0 = _children_cpu(), time.monotonic()
                without.append(bare_rate(cfg))
                c1 = _children_cpu()
                if c0 is not None and c1 is not None:
                    idle.append(100.0 * (c1 - c0) / (time.monotonic() - t0))

            for _ in range(repeats):
                bare()
                SETTLED.append(settle_tabs())
                c0, t0 = _children_cpu(), time.monotonic()
                with_.append(run_watched(manager)[1])
                c1 = _children_cpu()
                if c0 is not None and c1 is not None:
                    watch.append(100.0 * (c1 - c0) / (time.monotonic() - t0))
            bare()
            seen = [p.evaluate(TAB_COUNTS) for p in pages]
    finally:
        manager.shutdown()
        server.close()
    return without, with_, {"tabs": seen, "idle_cpu_pct": statistics.median(idle)
                            if idle else None,
                            "watch_cpu_pct": statistics.median(watch) if watch else None}


def burner_rate(cfg: RunConfig, *, pinned: bool) -> float:
    """Steps per second of a bare loop while one busy-looping process runs beside it.

    The reference for what *any* CPU-bound neighbour costs the loop on this machine
    (a browser drawing is one): on a small, shared machine it is not nothing.
    """
    cmd = [sys.executable, "-c", "while True: pass"]
    if pinned:
        pin({1})
    proc = subprocess.Popen(cmd)
    try:
        if pinned:
            pin({0})
        time.sleep(0.2)
        return bare_rate(cfg, "neighbour")
    finally:
        proc.kill()
        proc.wait(10)


def paired_ratios(without: list[float], with_: list[float]) -> list[float]:
    """Each monitored round's rate over the geometric mean of the bare rounds either side."""
    return [w / math.sqrt(without[i] * without[i + 1]) for i, w in enumerate(with_)]


def median_ci95(values: list[float], *, seed: int = 1, n: int = 4000) -> tuple[float, float]:
    """Bootstrap 95 % interval of the median (seeded: the same figures on every call)."""
    rng = np.random.default_rng(seed)
    v = np.asarray(values)
    meds = np.sort(np.median(rng.choice(v, size=(n, v.size)), axis=1))
    return float(meds[int(0.025 * n)]), float(meds[int(0.975 * n) - 1])


def pool(paths: list[Path]) -> dict[str, Any]:
    """The paired estimate over several runs' ``--json`` outputs, with its A/A control.

    Every monitored round of every run against its two bare neighbours; and, as a
    control that the estimator itself has no bias, every inner bare round against its
    two bare neighbours (the same arithmetic on rounds that all ran without the
    monitor: its median should be about 0).
    """
    ratios: list[float] = []
    control: list[float] = []
    modes = set()
    for path in paths:
        d = json.loads(path.read_text())
        w, m = d["rounds_without"], d["rounds_with"]
        if len(w) != len(m) + 1:
            raise SystemExit(f"{path}: expected one bare round more than monitored ones")
        ratios += paired_ratios(w, m)
        control += [w[i] / math.sqrt(w[i - 1] * w[i + 1]) for i in range(1, len(w) - 1)]
        modes.add((d.get("mode"), d.get("sched"), d.get("tabs")))
    lo, hi = median_ci95(ratios)
    clo, chi = median_ci95(control)
    return {"runs": len(paths), "pairs": len(ratios),
            "paired_slowdown_pct": 100.0 * (1.0 - statistics.median(ratios)),
            "paired_slowdown_ci95_pct": [100.0 * (1.0 - hi), 100.0 * (1.0 - lo)],
            "control_slowdown_pct": 100.0 * (1.0 - statistics.median(control)),
            "control_slowdown_ci95_pct": [100.0 * (1.0 - chi), 100.0 * (1.0 - clo)],
            "target_pct": TARGET_PCT, "conditions": sorted(str(x) for x in modes)}


def _wait(cond: Any, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise SystemExit("the tabs did not connect")
        time.sleep(0.02)


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code (1 if the target is missed)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    # 100 s simulated is about 1 s of the loop's wall time per round at today's rate
    # (30 s had become 0.3 s, mostly the page's start of a run: see the docstring), and
    # 20 rounds keep the medians steadier on a shared machine
    p.add_argument("--duration", type=float, default=100.0, help="simulated s per run (100)")
    p.add_argument("--repeats", type=int, default=20, help="rounds of each (20)")
    p.add_argument("--tabs", choices=("chromium", "ws"), default="chromium",
                   help="what watches: headless Chromium pages or WebSocket clients")
    p.add_argument("--reference", action="store_true",
                   help="also run the bare loop beside a busy-looping process: what any "
                        "CPU-bound neighbour (a browser drawing, a compiler) costs it here")
    p.add_argument("--no-settle", action="store_true",
                   help="start each monitored run as soon as the tabs are connected, while "
                        "the freshly started browser is still busy starting up")
    p.add_argument("--fresh", action="store_true",
                   help="a fresh browser for every monitored round (bare rounds without any "
                        "browser), not one session whose tabs idle in the bare rounds")
    p.add_argument("--sched", choices=POLICIES, default="default",
                   help="scheduling of the control loop's thread in both kinds of round, as "
                        "armcosim monitor --sched (fifo: no default-policy thread, a "
                        "browser's included, takes its core; needs root or CAP_SYS_NICE)")
    p.add_argument("--priority", type=int, help="with --sched: as armcosim monitor --priority")
    p.add_argument("--pool", type=Path, nargs="+", metavar="JSON",
                   help="no measuring: pool the paired rounds of earlier --json outputs "
                        "(one per file) into one estimate with its 95 %% interval")
    p.add_argument("--pin", action="store_true",
                   help="control loop on CPU 0, web server and tabs on CPU 1 (as on a bench "
                        "PC that keeps a core for the loop)")
    args = p.parse_args(argv)
    if args.pool:
        pooled = pool(args.pool)
        if args.json:
            print(jsonio.dumps(pooled))
        else:
            lo, hi = pooled["paired_slowdown_ci95_pct"]
            clo, chi = pooled["control_slowdown_ci95_pct"]
            print(f"{pooled['runs']} runs, {pooled['pairs']} monitored rounds, each against "
                  f"its bare neighbours: slowdown {pooled['paired_slowdown_pct']:.2f} % "
                  f"(95 % interval {lo:.2f} … {hi:.2f} %; target <= {TARGET_PCT:g} %)")
            print(f"  control, bare rounds against theirs: {pooled['control_slowdown_pct']:.2f} "
                  f"% ({clo:.2f} … {chi:.2f} %)")
            print("  conditions: " + "; ".join(pooled["conditions"]))
        return 0 if pooled["paired_slowdown_ci95_pct"][1] <= TARGET_PCT else 1
    args.session = args.tabs == "chromium" and not args.fresh
    if args.session and (args.reference or args.no_settle):
        p.error("--reference and --no-settle apply to rounds with a fresh browser or "
                "WebSocket tabs: add --fresh")
    SCHED.update(sched=args.sched, sched_priority=args.priority)
    logging.basicConfig(level=logging.ERROR)
    ControlLoop.run = _timed_run  # type: ignore[method-assign]
    data = config(args.duration)
    cfg = RunManager(data).base
    pinned = args.pin and (os.cpu_count() or 1) >= 2
    if pinned:
        pin({0})
    bare_rate(cfg, "warm-up")  # builds and loads the model library
    without: list[float] = []
    with_: list[float] = []
    burner: list[float] = []
    extra: dict[str, Any] = {}
    with TemporaryDirectory(prefix="armcosim-bench-monitor-") as tmp:
        if args.session:
            without, with_, extra = session_rounds(data, cfg, args.repeats, Path(tmp),
                                                   pinned=pinned)
        else:
            for i in range(args.repeats):
                without.append(bare_rate(cfg))
                rate, extra = monitored_rate(data, args.tabs, Path(tmp) / f"r{i}",
                                             pinned=pinned, settle=not args.no_settle)
                with_.append(rate)
                if args.reference:
                    burner.append(burner_rate(cfg, pinned=pinned))
            without.append(bare_rate(cfg))
    burner_cpu = CPU_RATES["neighbour"]
    w0, w1 = statistics.median(without), statistics.median(with_)
    hook_us = hook_cost_us()
    tick_us, tick_floor_us = tick_cost_us()
    c0, c1 = statistics.median(CPU_RATES["without"]), statistics.median(CPU_RATES["with"])
    b0, b1 = max(without), max(with_)
    # each monitored round against the bare rounds either side of it: the machine's
    # speed drifts over seconds (other tenants), and a pair sees nearly the same drift
    paired = paired_ratios(without, with_)
    pq = statistics.quantiles(paired, n=4) if len(paired) >= 2 else [paired[0]] * 3
    plo, phi = median_ci95(paired)
    result = {
        "steps_per_s_without": w0, "steps_per_s_with": w1, "ratio": w1 / w0,
        "slowdown_pct": 100.0 * (1.0 - w1 / w0), "target_pct": TARGET_PCT,
        "best_without": b0, "best_with": b1, "best_slowdown_pct": 100.0 * (1.0 - b1 / b0),
        "paired_slowdown_pct": 100.0 * (1.0 - statistics.median(paired)),
        "paired_slowdown_iqr_pct": [100.0 * (1.0 - pq[2]), 100.0 * (1.0 - pq[0])],
        "paired_slowdown_ci95_pct": [100.0 * (1.0 - phi), 100.0 * (1.0 - plo)],
        "cpu_steps_per_s_without": c0, "cpu_steps_per_s_with": c1,
        "cpu_slowdown_pct": 100.0 * (1.0 - c1 / c0),
        "cpu_steps_per_s_cpu_neighbour": statistics.median(burner_cpu) if burner_cpu else None,
        # where the loop thread's wall time went (median share, %): runnable but waiting
        # for a CPU, and blocked (the GIL, I/O); null without /proc/thread-self/schedstat
        "loop_runqueue_pct": {k: 100.0 * statistics.median(w[0] for w in v) if v else None
                              for k, v in WAITS.items()},
        "loop_blocked_pct": {k: 100.0 * statistics.median(w[1] for w in v) if v else None
                             for k, v in WAITS.items()},
        # the CPU the child processes (web server, tabs) used while a loop ran, % of a
        # core (median): the share of the machine the loop competed with them for
        "in_loop_cpu_pct": {k: statistics.median(v) if v else None
                            for k, v in IN_LOOP_CPU.items()},
        "hook_us_per_step": hook_us, "hook_pct_of_step": 100.0 * hook_us * 1e-6 * w0,
        # one bridge tick's gathering of its samples (a 600 000-step recording) and the
        # floor (the same rows from one contiguous array), µs, median
        "tick_gather_us": tick_us, "tick_gather_floor_us": tick_floor_us,
        "rounds_without": without, "rounds_with": with_, "tabs": args.tabs, "pinned": pinned,
        "mode": "session" if args.session else "fresh per round",
        "sched": SCHED_GOT[-1] if SCHED_GOT else "default (as started)",
        "idle_cpu_pct": extra.get("idle_cpu_pct"),
        "watch_cpu_pct": extra.get("watch_cpu_pct"),
        "settle_s": statistics.median(SETTLED) if SETTLED else None,
        "cpus": os.cpu_count(),
        "steps_per_s_cpu_neighbour": statistics.median(burner) if burner else None,
        "rounds_cpu_neighbour": burner,
        "servo_hz": 1000.0, "sim_seconds_per_run": args.duration,
        "last_round": extra, "python": sys.version.split()[0],
        "numpy": np.__version__,
    }
    if args.json:
        print(jsonio.dumps(result))
    else:
        print(f"control loop, sim backend, 1 kHz, {args.duration:g} s per run, "
              f"{args.repeats} rounds (medians), {result['mode']}, loop: {result['sched']}")
        print(f"  without the monitor      {w0:10.0f} steps/s   rounds: "
              + ", ".join(f"{x:.0f}" for x in without))
        print(f"  with monitor + 2 {args.tabs:8s}{w1:10.0f} steps/s   rounds: "
              + ", ".join(f"{x:.0f}" for x in with_))
        print(f"  slowdown {result['slowdown_pct']:.1f} % of the medians, "
              f"{result['best_slowdown_pct']:.1f} % of the best rounds "
              f"(target <= {TARGET_PCT:g} %)")
        print(f"  paired (each monitored round against the bare rounds either side): "
              f"{result['paired_slowdown_pct']:.1f} % (quartiles "
              + ", ".join(f"{x:.1f}" for x in result["paired_slowdown_iqr_pct"])
              + " %; 95 % interval of the median "
              + " … ".join(f"{x:.1f}" for x in result["paired_slowdown_ci95_pct"]) + " %)")
        print(f"  observer hook alone: {hook_us:.2f} µs per step "
              f"({result['hook_pct_of_step']:.1f} % of a bare step)")
        print(f"  one bridge tick gathers its 32 samples of a 600 000-step run in "
              f"{tick_us:.1f} µs (floor, one contiguous copy: {tick_floor_us:.1f} µs)")
        print(f"  per CPU second of the loop's thread: {c0:.0f} vs {c1:.0f} steps "
              f"({result['cpu_slowdown_pct']:.1f} % slower; other load on the machine "
              "does not enter)")
        rq, bl = result["loop_runqueue_pct"], result["loop_blocked_pct"]
        if rq["without"] is not None and rq["with"] is not None:
            print(f"  the loop thread's wall time, waiting for a CPU: {rq['without']:.1f} % "
                  f"without, {rq['with']:.1f} % with the monitor; blocked (GIL, I/O): "
                  f"{bl['without']:.2f} % / {bl['with']:.2f} %")
        if SETTLED:
            print(f"  each monitored run started once the browser had settled "
                  f"({statistics.median(SETTLED):.1f} s after the tabs connected)")
        if result["watch_cpu_pct"] is not None:
            print(f"  the web server and both tabs while a run is watched: "
                  f"{result['watch_cpu_pct']:.1f} % of a core")
        if result["idle_cpu_pct"] is not None:
            print(f"  the idle tabs and web server during the bare rounds: "
                  f"{result['idle_cpu_pct']:.1f} % of a core")
        if burner:
            nb = statistics.median(burner)
            print(f"  reference: one busy process beside the bare loop {nb:10.0f} steps/s "
                  f"({100 * (1 - nb / w0):.1f} % slower)")
        print("  tabs saw "
              + "; ".join(json.dumps(t) for t in extra.get("tabs", [])))
    return 0 if result["slowdown_pct"] <= TARGET_PCT else 1


if __name__ == "__main__":
    sys.exit(main())
