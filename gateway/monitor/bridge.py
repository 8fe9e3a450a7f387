"""The loop process's side of the monitor: what changed since the last tick, packed small.

The web server runs in its own process (:mod:`.worker`) so that its work — poses,
tool paths, JSON for every tab, the event loop — never takes the control loop's
GIL. What stays here is :class:`Collector`: a few times per frame period the
bridge thread of :class:`~armcosim.gateway.monitor.server.MonitorServer` asks it
for the samples the loop published since the last call (gathered from the
recording's rows straight into one array of the data frame's sample records,
:meth:`~armcosim.gateway.monitor.tap.LoopTap.read_records`, bounded), the supervisor's new
events, and the status, settings and backend status when they changed. That is a
few array copies and comparisons: tens of microseconds per tick.
"""

from __future__ import annotations

from typing import Any

from armcosim.models.robot import RobotSpec

from ..events import Event
from ..jsonio import jsonable
from ..report import SEVERE_EVENTS
from .frames import VERSION as FRAME_VERSION
from .kinematics import reach
from .session import Run, RunManager

MAX_EVENTS_PER_TICK = 500
INFO_EVENTS = frozenset({"gains_changed", "settings_changed", "fault_reset", "torque_clip_end",
                         "can_fault_reset"})
WARN_EVENTS = frozenset({"torque_clipped", "command_rejected"})


def severity(kind: str) -> str:
    """``bad``, ``warn`` or ``info`` for an event kind (faults and stops are bad)."""
    if kind in INFO_EVENTS:
        return "info"
    if kind in SEVERE_EVENTS or "fault" in kind or "emcy" in kind or "quick_stop" in kind \
            or kind.endswith("_failed"):
        return "bad"
    if kind in WARN_EVENTS:
        return "warn"
    return "warn" if kind.startswith("can_") else "info"


def clean(x: Any) -> Any:
    """A JSON-safe copy: non-finite floats become ``None``, numpy values Python ones, and
    anything else JSON cannot hold its ``str()`` (a backend's status may hold any value)."""
    return jsonable(x, other=str)


def event_dict(i: int, ev: Event) -> dict[str, Any]:
    """One supervisor event for the page (``i``: its index in the run)."""
    return {"i": i, "t": clean(ev.t), "k": ev.k, "kind": ev.kind, "joint": ev.joint,
            "value": clean(ev.value), "limit": clean(ev.limit), "message": ev.message,
            "severity": severity(ev.kind)}


def hello_base(manager: RunManager) -> dict[str, Any]:
    """What every tab is told first: robot, limits, configuration, rates."""
    spec: RobotSpec = manager.base.robot
    cfg = manager.base
    joints = [{"type": j.type, "qlim": list(j.qlim), "tau_max": cfg.limits.tau_max[i],
               "qd_max": cfg.limits.qd_max[i]} for i, j in enumerate(spec.joints)]
    out: dict[str, Any] = clean({
        "type": "hello", "protocol": 1, "frame_version": FRAME_VERSION,
        "robot": {"name": spec.name, "arm_type": spec.arm_type, "joints": joints,
                  "reach": reach(spec), "source": spec.path},
        "config": {"name": cfg.name, "backend": cfg.backend, "source": cfg.source},
        "sample_hz": manager.sample_hz, "pace": manager.pace,
    })
    return out


class Collector:
    """Cuts what changed in the manager's current run into one update per tick.

    Parameters
    ----------
    manager:
        The runs.
    per_tick:
        Most samples per update (the newest; a fast run is thinned, never queued).
    """

    def __init__(self, manager: RunManager, *, per_tick: int = 32) -> None:
        self.manager = manager
        self.per_tick = per_tick
        self.run_number = 0
        self._next_seq = 0
        self._n_events = 0
        self._status_key: tuple[Any, ...] | None = None
        self._settings_version = -1
        self._backend_obj: object = None
        self.viewers = 0

    def _status_key_of(self, run: Run | None) -> tuple[Any, ...]:
        if run is None:
            return (0, "idle", self.viewers)
        return (run.number, run.state, run.stop_requested, run.loop is not None,
                run.result is not None, run.data_file, run.reason, self._n_events,
                self.viewers)

    def collect(self) -> dict[str, Any]:
        """The update for this tick: ``run``, maybe ``reset``, ``records``, ``events``,
        ``status``, ``settings``, ``backend``."""
        m = self.manager
        run = m.current
        update: dict[str, Any] = {"kind": "tick", "run": self.run_number}
        if run is not None and run.number != self.run_number:
            self.run_number = run.number
            self._next_seq = 0
            self._n_events = 0
            self._backend_obj = None
            update.update(run=run.number, reset=True, spec=run.config.robot, backend=None)
        if run is not None:
            records, _ = run.tap.read_records(self._next_seq, limit=self.per_tick)
            if records.shape[0]:
                self._next_seq = int(records[-1, 0]) + 1
                update["records"] = records  # one array: one buffer to pickle
            sup = run.supervisor
            if sup is not None and len(sup.events) > self._n_events:
                events = sup.events
                stop = min(len(events), self._n_events + MAX_EVENTS_PER_TICK)
                update["events"] = [event_dict(i, events[i]) for i in range(self._n_events, stop)]
                self._n_events = stop
            status = run.tap.backend_status
            if status is not self._backend_obj:
                self._backend_obj = status
                update["backend"] = clean(dict(status)) if status is not None else None
        key = self._status_key_of(run)
        if key != self._status_key:
            self._status_key = key
            st: dict[str, Any] = clean(m.status())
            st["viewers"] = self.viewers
            st["events"] = self._n_events
            update["status"] = st
        if m.settings_version != self._settings_version:
            self._settings_version = m.settings_version
            update["settings"] = m.settings.as_dict()
        return update
