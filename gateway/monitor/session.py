"""Runs the monitor starts: settings between runs, one run at a time in its own thread.

:class:`RunManager` holds the run configuration (a parsed ``RUN.toml``) and the
settings the PID window edits (controller, servo and path rates, gains per
controller). :meth:`RunManager.start` validates the settings by building a
:class:`~armcosim.gateway.config.RunConfig` from them, then runs
:class:`~armcosim.gateway.loop.ControlLoop` in a new thread with a
:class:`~armcosim.gateway.monitor.tap.LoopTap` as its observer and writes the
recording like ``armcosim run`` (``run.parquet``/``run.csv``, ``events.json``,
``run.json``) into ``<out>/run-NNN``. Every change the monitor made is in the
run's events: ``settings_changed`` at ``t0`` for what differs from the file,
``gains_changed`` for edits during the run, ``stop`` for the operator's stop.
"""

from __future__ import annotations

import copy
import itertools
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.errors import ArmcosimError

from ..backends.base import ArmBackend
from ..can.realtime import check_scheduling, set_scheduling
from ..config import RunConfig, parse_run_config
from ..control.servo import LAWS, Gains, Servo, ServoConfig
from ..errors import GatewayError
from ..experiment import make_backend, make_path
from ..loop import ControlLoop, LoopCommand, RunResult
from ..supervisor import Supervisor
from .tap import LoopTap, publish_every

log = logging.getLogger("armcosim.monitor")

#: gains a controller starts with when the configuration names another one
DEFAULT_GAINS: dict[str, Gains] = {
    "computed_torque": Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6),
    "pid": Gains(kp=(3000.0,) * 6, ki=(3000.0,) * 6, kd=(100.0,) * 6),
    "pid_gravity": Gains(kp=(3000.0,) * 6, ki=(3000.0,) * 6, kd=(100.0,) * 6),
}
FINISHED = frozenset({"completed", "stopped", "failed"})
JOIN_TIMEOUT = 30.0  # s a closing monitor waits for a stopping run


class MonitorError(GatewayError):
    """A monitor request cannot be carried out now (e.g. start while a run is active)."""


@dataclass(frozen=True)
class RunSettings:
    """What the PID window edits: controller, rates (Hz) and gains per controller."""

    law: str
    servo_hz: float
    path_hz: float
    gains: Mapping[str, Gains]

    @property
    def current_gains(self) -> Gains:
        """The gains of the selected controller."""
        return self.gains[self.law]

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form for the page."""
        return {"law": self.law, "servo_hz": self.servo_hz, "path_hz": self.path_hz,
                "gains": {law: _gains_dict(g) for law, g in self.gains.items()},
                "laws": sorted(LAWS)}


def _gains_dict(g: Gains) -> dict[str, list[float]]:
    return {"kp": list(g.kp), "ki": list(g.ki), "kd": list(g.kd), "kff": list(g.kff)}


def patch_gains(base: Gains, patch: Mapping[str, tuple[float, ...]]) -> Gains:
    """``base`` with the gains named in ``patch`` replaced (values already checked)."""
    unknown = set(patch) - {"kp", "ki", "kd", "kff"}
    if unknown:
        raise MonitorError(f"gains.{sorted(unknown)[0]}: unknown gain")
    return replace(base, **{k: tuple(float(x) for x in v) for k, v in patch.items()})


@dataclass
class Run:
    """One run the monitor started; the run thread fills it in as it goes.

    ``state``: ``starting``, ``running``, ``stopping``, then ``completed``,
    ``stopped`` or ``failed``.
    """

    number: int
    config: RunConfig
    settings: RunSettings
    tap: LoopTap
    directory: Path
    state: str = "starting"
    reason: str = ""
    supervisor: Supervisor | None = None
    loop: ControlLoop | None = None
    result: RunResult | None = None
    data_file: Path | None = None
    backend_name: str = ""
    started: float = field(default_factory=time.time)
    done: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None

    @property
    def finished(self) -> bool:
        """True once the run has ended and its recording is written (or failed)."""
        return self.state in FINISHED

    @property
    def stop_requested(self) -> bool:
        """The supervisor (or the operator) asked for a controlled stop."""
        return self.supervisor is not None and self.supervisor.stop_requested

    def status(self) -> dict[str, Any]:
        """What the page shows about this run."""
        state = self.state
        if state == "running" and self.stop_requested:
            state = "stopping"
        out: dict[str, Any] = {
            "run": self.number, "state": state, "reason": self.reason,
            "law": self.settings.law, "servo_hz": self.settings.servo_hz,
            "path_hz": self.settings.path_hz, "backend": self.backend_name or
            self.config.backend, "name": self.config.name,
            "directory": str(self.directory),
        }
        if self.supervisor is not None and self.supervisor.stop_requested:
            out["stop_reason"] = self.supervisor.stop_reason
        if self.loop is not None:
            out["n_steps"] = self.loop.n_steps
            out["t_end"] = self.loop.n_steps * self.loop.dt
        r = self.result
        if r is not None:
            out.update(steps=r.steps, sim_time=r.sim_time, wall_time=r.wall_time,
                       missed_cycles=r.missed_cycles, rms_error=r.rms_error,
                       max_error=r.max_error, max_torque=r.max_torque,
                       real_time_factor=r.real_time_factor
                       if math.isfinite(r.real_time_factor) else None)
        if self.data_file is not None:
            out["recording"] = str(self.data_file)
        return out


BackendFactory = Callable[[RunConfig], ArmBackend]


class RunManager:
    """Start, steer and record runs of one configuration.

    Parameters
    ----------
    data:
        The parsed run configuration (a ``RUN.toml`` as a dict).
    default_name, source:
        As for :func:`~armcosim.gateway.config.parse_run_config`.
    out_dir:
        Where runs are written (``run-001`` …); default ``build/monitor/<name>``.
    pace:
        Run in real time (the monitor's normal case) or as fast as possible.
    sample_hz:
        Samples per simulated second the loop publishes to the monitor.
    backend_factory:
        Opens a run's backend (default: the configured backend, as ``armcosim run``).
    sched, sched_priority:
        Scheduling of each run's control-loop thread, as
        :func:`~armcosim.gateway.can.realtime.set_scheduling` (``"fifo"``: no thread of
        the default policy, a browser's included, can take the loop's core while it
        runs; needs root or ``CAP_SYS_NICE``, else the run goes on with the default
        policy and says so in an event). ``"default"`` leaves the thread alone.
    """

    def __init__(self, data: Mapping[str, Any], *, default_name: str = "run", source: str = "",
                 out_dir: Path | None = None, pace: bool = True, sample_hz: float = 100.0,
                 backend_factory: BackendFactory | None = None, sched: str = "default",
                 sched_priority: int | None = None) -> None:
        check_scheduling(sched, sched_priority)
        self._data = copy.deepcopy(dict(data))
        self._default_name = default_name
        self._source = source
        self.base = parse_run_config(self._data, default_name=default_name, source=source)
        self.out_root = out_dir if out_dir is not None else Path("build/monitor") / self.base.name
        self.pace = pace
        self.sample_hz = sample_hz
        self._factory: BackendFactory = backend_factory or make_backend
        gains = dict(DEFAULT_GAINS)
        gains[self.base.law] = self.base.gains
        self._file_settings = RunSettings(self.base.law, self.base.servo_hz, self.base.path_hz,
                                          gains)
        self._settings = self._file_settings
        self.settings_version = 0
        self._lock = threading.Lock()
        self._active: Run | None = None
        self._last: Run | None = None
        self._numbers = itertools.count(1)
        self._pending_reset = False
        self.sched, self.sched_priority = sched, sched_priority

    # ---- queries (any thread)
    @property
    def settings(self) -> RunSettings:
        """The settings the next run starts with."""
        return self._settings

    @property
    def active(self) -> Run | None:
        """The run in progress, if any."""
        return self._active

    @property
    def current(self) -> Run | None:
        """The run in progress, else the last one (None before the first)."""
        return self._active or self._last

    def status(self) -> dict[str, Any]:
        """The current run's status, or ``{"run": 0, "state": "idle"}``."""
        run = self.current
        if run is None:
            return {"run": 0, "state": "idle", "backend": self.base.backend,
                    "name": self.base.name}
        return run.status()

    def config_for(self, settings: RunSettings) -> RunConfig:
        """The run configuration with ``settings`` applied; ``ConfigError`` if invalid."""
        data = copy.deepcopy(self._data)
        rates = dict(data.get("rates") or {})
        rates.update(servo_hz=settings.servo_hz, path_hz=settings.path_hz)
        data["rates"] = rates
        ctrl = dict(data.get("controller") or {})
        g = settings.current_gains
        ctrl.update(law=settings.law, kp=list(g.kp), ki=list(g.ki), kd=list(g.kd),
                    kff=list(g.kff))
        data["controller"] = ctrl
        return parse_run_config(data, default_name=self._default_name, source=self._source)

    # ---- requests (the server's thread)
    def configure(self, *, law: str | None = None, servo_hz: float | None = None,
                  path_hz: float | None = None,
                  gains: Mapping[str, tuple[float, ...]] | None = None) -> RunSettings:
        """Change the next run's settings (between runs only); returns them."""
        with self._lock:
            if self._active is not None:
                raise MonitorError("the controller and the rates can change between runs only "
                                   "(gains can change during a run)")
            s = self._settings
            new_law = law or s.law
            table = dict(s.gains)
            if gains:
                table[new_law] = patch_gains(table[new_law], gains)
            new = RunSettings(new_law, servo_hz if servo_hz is not None else s.servo_hz,
                              path_hz if path_hz is not None else s.path_hz, table)
            self.config_for(new)  # validates (ConfigError names the key)
            self._settings = new
            self.settings_version += 1
            return new

    def set_gains(self, gains: Mapping[str, tuple[float, ...]],
                  law: str | None = None) -> str:
        """New gains: bumpless in the running run, else for the next run. Returns a note."""
        with self._lock:
            run = self._active
            if run is None:
                target = law or self._settings.law
                table = dict(self._settings.gains)
                table[target] = patch_gains(table[target], gains)
                new = replace(self._settings, gains=table)
                if target == new.law:
                    self.config_for(new)
                self._settings = new
                self.settings_version += 1
                return f"{target} gains set for the next run"
            if law is not None and law != run.settings.law:
                raise MonitorError(f"the running controller is {run.settings.law}; "
                                   f"{law} gains can be set between runs")
            if run.finished or run.stop_requested:
                raise MonitorError("the run is stopping; gains can no longer change")
            current = self._settings.gains[run.settings.law]
            new_gains = patch_gains(current, gains)
            run.tap.command(LoopCommand("gains", new_gains, "monitor"))
            table = dict(self._settings.gains)
            table[run.settings.law] = new_gains
            self._settings = replace(self._settings, gains=table)
            self.settings_version += 1
            return f"gains sent to run {run.number} (bumpless, from its next published step)"

    def start(self) -> Run:
        """Start a run with the current settings in a new thread."""
        with self._lock:
            if self._active is not None:
                raise MonitorError(f"run {self._active.number} is still {self._active.state}")
            settings = self._settings
            cfg = self.config_for(settings)
            number = next(self._numbers)
            directory = self._free_directory(number)
            every = publish_every(cfg.servo_hz, self.sample_hz)
            run = Run(number=number, config=cfg, settings=settings, directory=directory,
                      tap=LoopTap(every, status_every=max(1, round(self.sample_hz / 10))))
            reset, self._pending_reset = self._pending_reset, False
            run.thread = threading.Thread(target=self._work, args=(run, reset),
                                          name=f"armcosim-run-{number}", daemon=True)
            self._active = run
        run.thread.start()
        return run

    def stop(self, reason: str = "operator stop (monitor)") -> Run:
        """Ask the running run for a controlled stop."""
        run = self._active
        if run is None or run.finished:
            raise MonitorError("no run is in progress")
        run.tap.command(LoopCommand("stop", reason=reason))
        return run

    def reset_faults(self) -> str:
        """Pass a fault reset to the running backend, or to the next run's; returns a note."""
        run = self._active
        if run is not None and not run.finished:
            run.tap.command(LoopCommand("reset_faults", reason="monitor"))
            return f"fault reset sent to run {run.number}"
        self._pending_reset = True
        return "fault reset will be passed to the backend when the next run opens it"

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the active run to finish; True if none is active."""
        run = self._active
        return run is None or run.done.wait(timeout)

    def shutdown(self, timeout: float = JOIN_TIMEOUT) -> None:
        """Stop the active run under control and wait (bounded) for its recording."""
        run = self._active
        if run is None:
            return
        if not run.finished:
            run.tap.command(LoopCommand("stop", reason="monitor closing"))
        if not run.done.wait(timeout):
            log.error("run %d did not finish within %.0f s of the stop request", run.number,
                      timeout)

    # ---- the run's thread
    def _free_directory(self, number: int) -> Path:
        for n in itertools.count(number):
            d = self.out_root / f"run-{n:03d}"
            if not d.exists():
                return d
        raise AssertionError("unreachable")  # pragma: no cover

    def _changes(self, s: RunSettings) -> list[str]:
        f = self._file_settings
        out = []
        if s.law != f.law:
            out.append(f"controller {f.law} -> {s.law}")
        if s.servo_hz != f.servo_hz:
            out.append(f"servo rate {f.servo_hz:g} -> {s.servo_hz:g} Hz")
        if s.path_hz != f.path_hz:
            out.append(f"path rate {f.path_hz:g} -> {s.path_hz:g} Hz")
        g = s.current_gains
        base = f.gains[s.law]
        for key in ("kp", "ki", "kd", "kff"):
            if getattr(g, key) != getattr(base, key):
                out.append(f"{key} {list(getattr(base, key))} -> {list(getattr(g, key))}")
        return out

    def _work(self, run: Run, reset: bool) -> None:
        try:
            self._run(run, reset)
        except Exception as err:  # the thread must always end in a final state
            log.exception("run %d failed outside the control loop", run.number)
            run.reason = f"{type(err).__name__}: {err}"
            run.state = "failed"
        finally:
            run.done.set()
            with self._lock:
                if self._active is run:
                    self._active, self._last = None, run

    def _run(self, run: Run, reset: bool) -> None:
        cfg = run.config
        try:
            path = make_path(cfg)
            backend = self._factory(cfg)
        except (ArmcosimError, OSError) as err:
            run.reason = f"could not open the backend: {err}"
            run.state = "failed"
            return
        run.backend_name = backend.name
        try:
            arm: Arm = getattr(backend, "arm", None) or arm_from_spec(cfg.robot)
            if not all(math.isfinite(v) for v in cfg.limits.tau_max):
                raise MonitorError(f"limits.tau_max = {cfg.limits.tau_max}: every joint needs "
                                   "a finite limit")
            servo = Servo(arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max, i_max=cfg.i_max,
                                           d_on_measurement=cfg.d_on_measurement))
            sup = Supervisor(cfg.limits)
            loop = ControlLoop(backend, servo, path, sup, duration=cfg.duration,
                               settle=cfg.settle, pace=self.pace, observer=run.tap)
        except BaseException:
            backend.shutdown()
            raise
        t0 = backend.t
        for change in self._changes(run.settings):
            sup.event(t0, 0, "settings_changed", 0, math.nan, math.nan,
                      f"{change} (set in the monitor)")
        if reset:
            fn = getattr(backend, "fault_reset", None)
            if fn is None:
                sup.event(t0, 0, "fault_reset", 0, math.nan, math.nan,
                          f"fault reset requested: the {backend.name} backend has no faults "
                          "to reset")
            else:
                try:
                    fn()
                except ArmcosimError as err:
                    sup.event(t0, 0, "fault_reset_failed", 0, math.nan, math.nan, str(err))
                else:
                    sup.event(t0, 0, "fault_reset", 0, math.nan, math.nan,
                              "faults reset before the run (monitor)")
        run.supervisor, run.loop = sup, loop
        if self.sched != "default":  # this thread runs only this run: nothing to restore
            got = set_scheduling(self.sched, self.sched_priority)
            sup.event(t0, 0, "scheduling", 0, math.nan, math.nan,
                      f"control loop thread: {got.describe()}")
        run.state = "running"
        result = loop.run()
        run.result = result
        run.reason = result.reason
        meta = cfg.meta() | {
            "status": result.status, "reason": result.reason,
            "real_time_factor": result.real_time_factor, "missed_cycles": result.missed_cycles,
            "steps": result.steps, "result": asdict(result),
            "monitor": {"run": run.number, "pace": self.pace,
                        "publish_every": run.tap.every,
                        "final_gains": _gains_dict(servo.config.gains),
                        "changes": self._changes(run.settings)},
        }
        try:
            run.data_file = loop.recorder.write(run.directory, fmt=cfg.output_format,
                                                events=sup.events, meta=meta)
        except (ArmcosimError, OSError) as err:
            run.reason = (run.reason + "; " if run.reason else "") + \
                f"the recording was not written: {err}"
            run.state = "failed"
            return
        run.state = result.status

