"""The control loop: path → servo → backend, at two rates, supervised and recorded.

The path is sampled at the *path update rate* and interpolated at the *servo
rate* (the paper's two update rates). Per servo step ``k`` (``t = t0 + k·dt``):
read the state, take the reference, check limits, compute the torque in C, write
it, record, advance the backend by one period. A controlled stop replaces the
reference by a deceleration ramp from the state at that moment to rest, holds,
and ends the run. No exception escapes :meth:`ControlLoop.run`: a failure ends
the run with its cause recorded, and Ctrl-C stops the arm the same way.

An optional *observer* (the live monitor) reads the recording: it is told of
every ``observer.every``-th step once that step is recorded, and hands back
:class:`LoopCommand` s (gain changes, a controlled stop, a fault reset), applied
from the next step on and recorded as events. The loop never waits for it and
copies nothing for it; without one, the hook costs one ``is None`` test per step.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from armcosim.models.errors import ArmcosimError
from armcosim.models.robot import N_JOINTS

from .backends.base import ArmBackend
from .control.servo import Gains, Servo
from .record import Recorder
from .supervisor import Supervisor
from .trajectory import PathInterpolator, Samples

log = logging.getLogger("armcosim.loop")


@dataclass
class RunResult:
    """What a run did. ``status``: ``completed``, ``stopped`` (controlled), ``failed``,
    ``interrupted`` (Ctrl-C: stopped, the recording kept up to then)."""

    status: str
    steps: int
    sim_time: float  # s
    wall_time: float  # s
    missed_cycles: int
    reason: str = ""
    rms_error: list[float] = field(default_factory=list)  # per joint
    max_error: list[float] = field(default_factory=list)
    max_torque: list[float] = field(default_factory=list)
    #: the backend's own cycle statistics (:meth:`ArmBackend.cycle_timing`), e.g. the
    #: SYNC intervals the drives saw; its ``missed_cycles`` are part of ``missed_cycles``
    backend_timing: dict[str, float] = field(default_factory=dict)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_time / self.wall_time if self.wall_time > 0 else math.inf


class _StopRamp:
    """Reference that brakes each joint from (q0, qd0) to rest at a constant deceleration."""

    def __init__(self, q0: NDArray[np.float64], qd0: NDArray[np.float64],
                 decel: NDArray[np.float64], t0: float) -> None:
        self.q0, self.qd0, self.t0 = q0.copy(), qd0.copy(), t0
        self.a = -np.sign(qd0) * decel
        self.T = np.abs(qd0) / decel
        self.q = np.zeros(N_JOINTS)
        self.qd = np.zeros(N_JOINTS)
        self.qdd = np.zeros(N_JOINTS)

    @property
    def duration(self) -> float:
        return float(self.T.max()) if self.T.size else 0.0

    def at(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                    NDArray[np.float64]]:
        tau = np.minimum(max(t - self.t0, 0.0), self.T)
        moving = (t - self.t0) < self.T
        self.q[:] = self.q0 + self.qd0 * tau + 0.5 * self.a * tau * tau
        self.qd[:] = np.where(moving, self.qd0 + self.a * tau, 0.0)
        self.qdd[:] = np.where(moving, self.a, 0.0)
        return self.q, self.qd, self.qdd


@dataclass(frozen=True)
class LoopCommand:
    """An operator's request to a running loop, applied from the next servo step.

    ``kind``: ``"gains"`` (``gains`` required; bumpless, :meth:`Servo.set_gains`),
    ``"stop"`` (controlled stop) or ``"reset_faults"`` (the backend's
    ``fault_reset()``, when it has one). ``reason`` goes into the event.
    """

    kind: str
    gains: Gains | None = None
    reason: str = ""


class LoopObserver(Protocol):
    """What :class:`ControlLoop` calls every ``every`` servo steps, in its own thread.

    The run's :class:`~armcosim.gateway.record.Recorder` is the data: ``attach``
    hands it over once, before the first step, and ``publish`` then only says which
    step is new (its rows are complete by then and never written again), so the
    loop's thread copies nothing for the observer. ``publish`` must not block;
    ``poll`` returns the commands queued since the last call (usually none) without
    waiting. ``backend_status`` is the backend's ``backend_status()`` (drive states,
    bus load; JSON-safe) on every ``status_every``-th published step of a backend
    that has one, else ``None``.
    """

    every: int
    status_every: int  # published steps per backend_status() call

    def attach(self, recording: Recorder) -> None:
        """The run's recording (once, before the first step)."""

    def publish(self, k: int, stopping: bool,
                backend_status: Mapping[str, Any] | None) -> None:
        """Step ``k`` is recorded (``stopping``: a controlled stop is under way)."""

    def poll(self) -> Sequence[LoopCommand]:
        """Commands to apply from the next step on."""


def _reports_events(backend: ArmBackend) -> bool:
    """Whether ``backend`` can have events or a fault (its class overrides the base's)."""
    cls = type(backend)
    return cls.take_events is not ArmBackend.take_events or cls.fault is not ArmBackend.fault


class ControlLoop:
    """Run one trajectory through one backend with one servo.

    Parameters
    ----------
    backend:
        An enabled-or-enableable :class:`ArmBackend` whose ``period`` is the servo period.
    servo:
        The control law (its ``dt`` must equal ``backend.period``).
    path:
        The reference sampled at the path update rate.
    supervisor:
        Limits and watchdogs.
    duration:
        Length of the run, s (default: the path's end plus ``settle`` s).
    settle:
        Time after the path ends that is still recorded (settling), s.
    stop_hold:
        Time a controlled stop holds at rest before the run ends, s.
    pace:
        Run in real time (sleep to absolute deadlines ``t0 + k·dt``) and count
        missed cycles; otherwise as fast as possible (missed cycles stay 0).
    progress:
        Called as ``progress(k, n)`` every ``progress_every`` steps (e.g. a bar).
    observer:
        Sees every ``observer.every``-th step (see :class:`LoopObserver`); its
        commands apply from the next step and are recorded as events. An observer
        that raises is detached (event ``observer_failed``); the run goes on.
    """

    def __init__(
        self,
        backend: ArmBackend,
        servo: Servo,
        path: Samples,
        supervisor: Supervisor,
        *,
        duration: float | None = None,
        settle: float = 0.5,
        stop_hold: float = 0.2,
        pace: bool = False,
        progress: Callable[[int, int], None] | None = None,
        progress_every: int = 1000,
        observer: LoopObserver | None = None,
    ) -> None:
        self.backend = backend
        self.servo = servo
        self.path = path
        self.interp = PathInterpolator(path)
        self.supervisor = supervisor
        self.dt = backend.period
        if abs(servo.config.dt - self.dt) > 1e-12 * self.dt:
            raise ArmcosimError(
                f"servo dt = {servo.config.dt} s differs from the backend period {self.dt} s"
            )
        total = (path.t_end - path.t0 + settle) if duration is None else duration
        self.n_steps = max(1, math.ceil(total / self.dt - 1e-9) + 1)
        self.stop_hold = stop_hold
        self.pace = pace
        self.progress = progress
        self.progress_every = max(1, progress_every)
        self.observer = observer
        self._status_fn: Callable[[], Mapping[str, Any]] | None = None
        extra = math.ceil(10.0 / self.dt)  # room for a controlled stop's ramp and hold
        self.recorder = Recorder(self.n_steps + extra)

    def run(self) -> RunResult:
        """Run to the end, to a controlled stop, or to a failure; never raises."""
        backend, servo, sup, rec = self.backend, self.servo, self.supervisor, self.recorder
        dt, t0 = self.dt, backend.t
        status, reason = "completed", ""
        missed = 0
        ramp: _StopRamp | None = None
        end_k = self.n_steps
        e = np.zeros(N_JOINTS)
        obs = self.observer
        obs_every = max(1, obs.every) if obs is not None else 0
        if obs is not None:
            try:
                obs.attach(rec)
            except Exception as err:
                self._detach(err, t0, 0)
                obs = None
        # looked up once: _observe runs in the loop's thread
        self._status_fn = getattr(backend, "backend_status", None) if obs is not None else None
        wall0 = time.perf_counter()
        k = 0
        # position mode: the drives close the loop on the reference; the servo is idle
        position_mode = backend.command_mode == "position"
        sup.use_fast_check(servo.limits_checker(sup.limit_vector()))
        # Looked up once, not per step: the bound methods, the servo's output buffers
        # (written in place by its C step), the recording's arrays. A backend that
        # keeps the base class's take_events and fault has neither to report.
        read_state, advance = backend.read_state, backend.advance
        write_torque, write_position = backend.write_torque, backend.write_position
        interp_at, ref_stacked = self.interp.at, self.interp.stacked
        check_state, check_torque, servo_step = sup.check_state, sup.check_torque, servo.step
        tau, tau_raw = servo.tau, servo.tau_raw_view
        block, rec_t, rec_sat = rec.block, rec.t, rec.saturated
        events = _reports_events(backend)
        pace, progress, progress_every = self.pace, self.progress, self.progress_every
        try:
            backend.enable()
            while k < end_k:
                t = t0 + k * dt
                state = read_state()
                if events:
                    self._take_backend_events(t, k)
                if ramp is None:
                    q_ref, qd_ref, qdd_ref = interp_at(t)
                else:
                    q_ref, qd_ref, qdd_ref = ramp.at(t)
                q, qd = state.q, state.qd
                np.subtract(q_ref, q, out=e)
                check_state(t, k, q, qd, e, state.age)
                if sup.stop_requested and ramp is None:
                    ramp = self._begin_stop(q, qd, t)
                    end_k = min(rec.capacity, k + math.ceil((ramp.duration + self.stop_hold) / dt)
                                + 1)
                    status, reason = "stopped", sup.stop_reason
                    q_ref, qd_ref, qdd_ref = ramp.at(t)
                    np.subtract(q_ref, q, out=e)
                if position_mode:
                    sat = 0
                else:
                    sat = servo_step(q, qd, q_ref, qd_ref, qdd_ref)
                    check_torque(t, k, sat, tau_raw)
                if sup.stop_requested and ramp is None:
                    ramp = self._begin_stop(q, qd, t)
                    end_k = min(rec.capacity, k + math.ceil((ramp.duration + self.stop_hold) / dt)
                                + 1)
                    status, reason = "stopped", sup.stop_reason
                if position_mode:
                    write_position(q_ref, qd_ref)
                else:
                    write_torque(tau)
                # record step k (channels in CHANNELS order): q, qd, qdd and the
                # reference's three in one copy each where their source keeps them in
                # one buffer (a stop ramp's reference does not)
                row = block[k]
                stacked = state.stacked
                if stacked is None:
                    row[0], row[1], row[2] = q, qd, state.qdd
                else:
                    row[0:3] = stacked
                if ramp is None:
                    row[3:6] = ref_stacked
                else:
                    row[3], row[4], row[5] = q_ref, qd_ref, qdd_ref
                row[6], row[7], row[8] = e, tau, tau_raw
                rec_t[k] = t
                rec_sat[k] = sat
                rec.n = k + 1
                if obs is not None and k % obs_every == 0:
                    obs = self._observe(obs, k, t, ramp is not None)
                advance()
                k += 1
                if pace:
                    missed += self._wait_deadline(wall0 + k * dt)
                if progress is not None and k % progress_every == 0:
                    progress(k, end_k)
        except KeyboardInterrupt:
            # the arm is shut down below and every step so far kept; the caller ends the
            # command (exit 130) rather than carry on as after a supervisor's stop
            status, reason = "interrupted", "interrupted (Ctrl-C)"
            sup.event(t0 + k * dt, k, "interrupt", 0, math.nan, math.nan, reason)
        except Exception as err:
            status, reason = "failed", f"{type(err).__name__}: {err}"
            sup.event(t0 + k * dt, k, "failure", 0, math.nan, math.nan, reason)
            log.error("control loop failed at step %d: %s", k, reason)
        finally:
            try:
                backend.shutdown()
            except Exception as err:
                sup.event(t0 + k * dt, k, "shutdown_failed", 0, math.nan, math.nan, str(err))
            self._take_backend_events(t0 + k * dt, k)
        wall = time.perf_counter() - wall0
        return self._result(status, reason, k, wall, missed)

    def _take_backend_events(self, t: float, k: int) -> None:
        """Record the backend's events (faults, quick stops); a latched fault stops the run."""
        for ev in self.backend.take_events():
            self.supervisor.event(ev.t, ev.k, ev.kind, ev.joint, ev.value, ev.limit, ev.message)
        fault = self.backend.fault
        if fault and not self.supervisor.stop_requested:
            self.supervisor.request_stop(t, k, fault)

    def _observe(self, obs: LoopObserver, k: int, t: float,
                 stopping: bool) -> LoopObserver | None:
        """Publish step ``k`` and apply the observer's commands; detach it if it fails."""
        try:
            status: Mapping[str, Any] | None = None
            status_fn = self._status_fn
            if status_fn is not None and k % (obs.every * max(1, obs.status_every)) == 0:
                status = status_fn()
            obs.publish(k, stopping, status)
            commands = obs.poll()
        except Exception as err:
            self._detach(err, t, k)
            return None
        for cmd in commands:
            self._command(cmd, t + self.dt, k + 1)
        return obs

    def _detach(self, err: Exception, t: float, k: int) -> None:
        """Record that the observer failed (the run goes on without it)."""
        self.supervisor.event(t, k, "observer_failed", 0, math.nan, math.nan,
                              f"observer detached: {type(err).__name__}: {err}")

    def _command(self, cmd: LoopCommand, t: float, k: int) -> None:
        """Apply one operator command at step ``k`` (time ``t``) and record it."""
        sup = self.supervisor
        why = f" ({cmd.reason})" if cmd.reason else ""
        if cmd.kind == "gains" and cmd.gains is not None:
            self.servo.set_gains(cmd.gains)
            g = cmd.gains
            sup.event(t, k, "gains_changed", 0, math.nan, math.nan,
                      f"gains changed{why}: kp={list(g.kp)} ki={list(g.ki)} kd={list(g.kd)} "
                      f"kff={list(g.kff)}")
        elif cmd.kind == "stop":
            sup.request_stop(t, k, cmd.reason or "operator stop")
        elif cmd.kind == "reset_faults":
            reset = getattr(self.backend, "fault_reset", None)
            if reset is None:
                sup.event(t, k, "fault_reset", 0, math.nan, math.nan,
                          f"fault reset requested{why}: the {self.backend.name} backend has "
                          "no faults to reset")
                return
            try:
                reset()
            except ArmcosimError as err:
                sup.event(t, k, "fault_reset_failed", 0, math.nan, math.nan, str(err))
            else:
                sup.event(t, k, "fault_reset", 0, math.nan, math.nan, f"faults reset{why}")
        else:
            sup.event(t, k, "command_rejected", 0, math.nan, math.nan,
                      f"unknown loop command {cmd.kind!r}")

    def _begin_stop(self, q: NDArray[np.float64], qd: NDArray[np.float64], t: float) -> _StopRamp:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            # No ramp can start from a state that is not a number: end the run as failed.
            raise ArmcosimError(f"non-finite state from the backend at t = {t!r} s "
                                f"(q = {q.tolist()}, qd = {qd.tolist()})")
        decel = np.array(self.supervisor.limits.stop_deceleration)
        return _StopRamp(q, qd, decel, t)

    @staticmethod
    def _wait_deadline(deadline: float) -> int:
        now = time.perf_counter()
        if now > deadline:
            return 1
        time.sleep(deadline - now)
        return 0

    def _result(self, status: str, reason: str, steps: int, wall: float,
                missed: int) -> RunResult:
        arrays = self.recorder.arrays()
        e, tau = arrays["e"], arrays["tau"]
        n = e.shape[0]
        try:
            timing = dict(self.backend.cycle_timing())
        except Exception as err:  # statistics must never cost the run its result
            log.error("backend cycle timing unavailable: %s", err)
            timing = {}
        missed += int(timing.get("missed_cycles", 0))
        return RunResult(
            status=status, steps=steps, sim_time=steps * self.dt, wall_time=wall,
            missed_cycles=missed, reason=reason, backend_timing=timing,
            rms_error=[float(x) for x in np.sqrt(np.mean(e**2, axis=0))] if n else [],
            max_error=[float(x) for x in np.abs(e).max(axis=0)] if n else [],
            max_torque=[float(x) for x in np.abs(tau).max(axis=0)] if n else [],
        )
