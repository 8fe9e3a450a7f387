"""One run of a campaign, where it executes (a Dask worker or this process).

:func:`execute` is ``run_experiment``'s machinery (``make_path``, ``Servo``,
``Supervisor``, ``ControlLoop``) around a backend taken from a worker-local
:class:`WorkerCache`: a worker opens each base configuration's backend once (for
``fmu``: unzips and instantiates the FMU once) and resets it between runs
(``reset(q0=..., parameters=...)``), which also sets the run's model parameters.
The loop gets a :class:`Lease` of the backend, so its final ``shutdown`` ends
the lease and not the backend. A backend whose run failed is closed and opened
anew for the next run.

The controller's model is a second :class:`~armcosim.models.arm.Arm` of the
robot, with the robot file's parameters (``controller_model = "nominal"``) or
the run's (``"plant"``), as the ``fmu`` backend does in ``run_experiment``.

Nothing but ``KeyboardInterrupt`` raises out of :func:`execute`: a run that
cannot be set up is a record with status ``error`` and the exception's text; a
run that raises or diverges in the loop has status ``failed`` (``ControlLoop``
never raises). Ctrl-C during a run (which ``ControlLoop`` turns into a controlled
stop) raises ``KeyboardInterrupt``, so that the unfinished run is not journaled.
"""

from __future__ import annotations

import atexit
import contextlib
import datetime as _dt
import logging
import math
import os
import socket
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.params import param_table

from ..backends import backend_class
from ..backends.base import ArmBackend, JointState
from ..config import RunConfig
from ..control.servo import Servo, ServoConfig
from ..errors import BackendInitError, ConfigError, GatewayError
from ..experiment import make_path
from ..loop import ControlLoop
from ..supervisor import Supervisor
from .metrics import compute_metrics, metric_columns
from .spec import RunSpec

log = logging.getLogger("armcosim.campaign")

_PARAM_INDEX = {info.name: info.index for info in param_table()}


@dataclass
class RunRecord:
    """What one run produced (a row of the results, before the verdict).

    ``status``: ``completed``, ``stopped`` (controlled stop by the supervisor),
    ``failed`` (raised or diverged in the loop), ``timeout`` (took longer than its
    wall-clock limit, :func:`run_timeout`), ``error`` (could not be set up) or
    ``lost`` (the infrastructure lost it: its worker died repeatedly). ``duration``
    is the wall-clock time of the whole run on its worker, s.
    """

    run_id: str
    index: int
    name: str
    status: str
    reason: str
    metrics: dict[str, float]
    duration: float
    worker: str
    host: str
    pid: int
    started: str
    reused: bool = False
    error: str = ""
    timeseries: bytes | None = field(default=None, repr=False)

    def to_json(self) -> dict[str, Any]:
        """The record as JSON data, without the time series."""
        # field by field, not dataclasses.asdict: that deep-copies every metric, which
        # made this the client's largest cost per result (0.5 of 1.2 ms under cProfile)
        out = {name: getattr(self, name) for name in _RECORD_FIELDS}
        out["metrics"] = dict(self.metrics)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunRecord:
        """The inverse of :meth:`to_json`."""
        return cls(**{k: v for k, v in data.items() if k in cls.__dataclass_fields__})


_RECORD_FIELDS = tuple(f.name for f in fields(RunRecord) if f.name != "timeseries")


def nan_metrics() -> dict[str, float]:
    """Every metric NaN (a run that produced none)."""
    return dict.fromkeys(metric_columns(), math.nan)


#: the wall-clock limit of a run without ``execution.run_timeout``: this much plus
#: ``TIMEOUT_PER_SIM_S`` s per simulated s (generous: a loaded machine must not time out)
TIMEOUT_BASE_S = 60.0
TIMEOUT_PER_SIM_S = 20.0


def sim_time(cfg: RunConfig, path: Any = None) -> float:
    """The simulated time of a run, s, as ``ControlLoop`` computes it.

    ``path`` is the run's path if made already; without it, a path timed by
    ``durations`` is not made (its length is their sum), one timed by ``vmax`` is.
    """
    if cfg.duration is not None:
        return float(cfg.duration)
    if path is None and cfg.durations is not None:
        return float(sum(cfg.durations)) + cfg.settle
    path = make_path(cfg) if path is None else path
    return float(path.t_end - path.t0) + cfg.settle


def run_timeout(spec: RunSpec, sim_time: float) -> float:
    """The run's wall-clock limit, s: ``execution.run_timeout``, else derived from ``sim_time``."""
    if spec.run_timeout is not None:
        return spec.run_timeout
    return TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * sim_time


class RunTimeoutError(GatewayError, TimeoutError):
    """A run took longer than its wall-clock limit (it ends with status ``timeout``)."""


class Lease(ArmBackend):
    """Lends a backend to one :class:`ControlLoop`; ``shutdown`` ends the lease only.

    With ``deadline`` (a ``time.perf_counter()`` value, s) every ``advance`` past it
    raises :class:`RunTimeoutError`, which ends the loop (``timed_out`` is then True).
    """

    def __init__(self, inner: ArmBackend, deadline: float = math.inf,
                 limit: float = math.inf) -> None:
        super().__init__(inner.spec, period=inner.period, t0=inner.t0)
        self.inner = inner
        self.deadline = deadline
        self.limit = limit
        self.timed_out = False

    @property
    def t(self) -> float:
        """The backend's time, s."""
        return self.inner.t

    def enable(self) -> None:
        """Enable the backend."""
        self._check_open("enable")
        self.inner.enable()

    def read_state(self) -> JointState:
        """The backend's state."""
        self._check_open("read_state")
        return self.inner.read_state()

    @property
    def commanded(self) -> NDArray[np.float64]:
        """The torque the backend last received."""
        return self.inner.commanded

    def write_torque(self, tau: ArrayLike) -> None:
        """Command the backend."""
        self._check_open("write_torque")
        self.inner.write_torque(tau)

    def advance(self) -> None:
        """Advance the backend by one period (unless the run is past its deadline)."""
        self._check_open("advance")
        if time.perf_counter() > self.deadline:
            self.timed_out = True
            raise RunTimeoutError(f"the run took more than {self.limit:.6g} s of wall-clock "
                                  "time (execution.run_timeout)")
        self.inner.advance()

    # what a control loop may also ask of a backend (position mode, drive faults)
    @property
    def command_mode(self) -> str:
        """The backend's command mode (``"torque"`` for the simulated backends)."""
        return str(getattr(self.inner, "command_mode", "torque"))

    def write_position(self, q: ArrayLike, qd: ArrayLike) -> None:
        """Command the backend's positions (position mode)."""
        self._check_open("write_position")
        self.inner.write_position(q, qd)

    @property
    def fault(self) -> str:
        """The backend's latched fault, "" if none."""
        return str(getattr(self.inner, "fault", ""))

    def take_events(self) -> list[Any]:
        """The backend's events since the last call."""
        take = getattr(self.inner, "take_events", None)
        return list(take()) if take is not None else []

    def _read_state_internal(self) -> None:
        return None

    def _write_torque_internal(self, tau: Any) -> None:
        return None

    def _advance_internal(self) -> None:
        return None

    def _shutdown_internal(self) -> None:
        return None


class WorkerCache:
    """Backends by base configuration and controller models by robot, of one worker.

    At most ``max_backends`` backends stay open (least recently used closed first).
    """

    def __init__(self, max_backends: int = 4) -> None:
        self.max_backends = max_backends
        self.backends: OrderedDict[str, ArmBackend] = OrderedDict()
        self.arms: dict[str, tuple[Arm, Any]] = {}
        self.opened = 0

    def backend(self, key: str, factory: Callable[[], ArmBackend]) -> tuple[ArmBackend, bool]:
        """The cached backend of ``key`` (True) or a new one from ``factory`` (False)."""
        be = self.backends.get(key)
        if be is not None:
            self.backends.move_to_end(key)
            return be, True
        be = factory()
        self.opened += 1
        self.backends[key] = be
        while len(self.backends) > self.max_backends:
            _, old = self.backends.popitem(last=False)
            _close(old)
        return be, False

    def evict(self, key: str) -> None:
        """Close and forget the backend of ``key``."""
        be = self.backends.pop(key, None)
        if be is not None:
            _close(be)

    def controller_arm(self, cfg: RunConfig) -> tuple[Arm, Any]:
        """The controller's model of ``cfg.robot`` and its nominal parameter vector."""
        key = cfg.robot.path or cfg.robot.name
        entry = self.arms.get(key)
        if entry is None:
            arm = arm_from_spec(cfg.robot)
            entry = self.arms[key] = (arm, arm.p.copy())
        return entry

    def close(self) -> None:
        """Close every backend."""
        while self.backends:
            _, be = self.backends.popitem()
            _close(be)


def _close(be: ArmBackend) -> None:
    try:
        be.shutdown()
    except Exception as err:  # a backend that cannot close must not stop the campaign
        log.warning("closing a %s backend failed: %s", be.name, err)


_LOCAL = threading.local()
_ALL_CACHES: list[WorkerCache] = []


def worker_cache() -> WorkerCache:
    """This thread's cache (a Dask worker thread keeps it between tasks)."""
    cache: WorkerCache | None = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = WorkerCache()
        _ALL_CACHES.append(cache)
    return cache


@atexit.register
def _close_all() -> None:
    for cache in _ALL_CACHES:
        cache.close()


def where() -> tuple[str, str, int]:
    """(worker address or ``"local"``, host name, process id) of this process."""
    address = "local"
    try:
        from distributed import get_worker

        address = str(get_worker().address)
    except (ImportError, ValueError):
        pass
    return address, socket.gethostname(), os.getpid()


def open_backend(cfg: RunConfig) -> ArmBackend:
    """Open the run's backend at its first path point (``parameters`` are set by reset)."""
    cls = backend_class(cfg.backend)
    options = {k: v for k, v in cfg.backend_options.items() if k != "parameters"}
    if not hasattr(cls, "reset"):
        raise BackendInitError(f"backend {cfg.backend!r} has no reset(); a campaign needs one")
    try:
        return cls(cfg.robot, period=cfg.servo_period,  # type: ignore[call-arg]
                   q0=np.array(cfg.points[0]), **options)
    except TypeError as err:
        raise ConfigError(f"backend_options for {cfg.backend!r}: {err}") from err


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Supervisor events and loop failures go into the record, not the worker's log."""
    logger = logging.getLogger("armcosim")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)


def execute(spec: RunSpec, cache: WorkerCache | None = None) -> RunRecord:
    """Carry out one run; raises only ``KeyboardInterrupt`` (see the module docstring).

    With ``cache=None`` the backend and the controller model are opened for this run
    alone and closed after it (the reference a reused backend must reproduce).
    """
    wall0 = time.perf_counter()
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds")
    address, host, pid = where()

    def record(status: str, reason: str, metrics: dict[str, float], reused: bool,
               error: str = "", ts: bytes | None = None) -> RunRecord:
        return RunRecord(run_id=spec.run_id, index=spec.index, name=spec.name, status=status,
                         reason=reason, metrics=metrics,
                         duration=time.perf_counter() - wall0, worker=address, host=host,
                         pid=pid, started=started, reused=reused, error=error, timeseries=ts)

    reused = False
    try:
        cfg = spec.config
        path = make_path(cfg)
        if cache is not None:
            backend, reused = cache.backend(spec.backend_key, lambda: open_backend(cfg))
            arm, p0 = cache.controller_arm(cfg)
        else:
            backend = open_backend(cfg)
            arm = arm_from_spec(cfg.robot)
            p0 = arm.p.copy()
        try:
            backend.reset(q0=np.array(cfg.points[0]),  # type: ignore[attr-defined]
                          parameters=spec.plant)
            p = p0.copy()
            if spec.controller_model == "plant":
                for key, value in spec.plant.items():
                    p[_PARAM_INDEX[key]] = value
            arm.set_params(p)
            servo = Servo(arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max, i_max=cfg.i_max,
                                           d_on_measurement=cfg.d_on_measurement))
        except Exception:
            if cache is not None:
                cache.evict(spec.backend_key)
            else:
                _close(backend)
            raise
        supervisor = Supervisor(cfg.limits)
        simulated = sim_time(cfg, path)
        limit = run_timeout(spec, simulated)
        lease = Lease(backend, deadline=wall0 + limit, limit=limit)
        loop = ControlLoop(lease, servo, path, supervisor,
                           duration=cfg.duration, settle=cfg.settle)
        with _quiet():
            result = loop.run()
        # Ctrl-C: the loop stopped the arm, but the run is not finished: the campaign ends
        interrupted = any(ev.kind == "interrupt" for ev in supervisor.events)
        if cache is None:
            _close(backend)
        elif result.status == "failed" or interrupted:
            cache.evict(spec.backend_key)  # whatever broke, the next run starts clean
        if interrupted:
            raise KeyboardInterrupt
        arrays = loop.recorder.arrays()
        metrics = compute_metrics(
            t=arrays["t"], e=arrays["e"], tau=arrays["tau"], qd=arrays["qd"],
            saturated=loop.recorder.saturated[: loop.recorder.n],
            tau_max=cfg.limits.tau_max, t_end=path.t_end,
            completed=result.status == "completed", dt=cfg.servo_period,
            wall_time=result.wall_time, settling_band=spec.settling_band)
        ts = _timeseries(loop, spec) if spec.timeseries else None
        if lease.timed_out:  # the metrics are those of the part that ran
            return record("timeout", f"the run took more than {limit:.6g} s of wall-clock "
                          f"time, stopped at t = {result.sim_time:.6g} s of {simulated:.6g} s",
                          metrics, reused, ts=ts)
        return record(result.status, result.reason, metrics, reused, ts=ts)
    except Exception as err:  # recorded, and the campaign goes on
        return record("error", f"{type(err).__name__}: {err}", nan_metrics(), reused,
                      error=traceback.format_exc(limit=20))


def _timeseries(loop: ControlLoop, spec: RunSpec) -> bytes:
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(loop.recorder.columns())
    meta = {"run_id": spec.run_id, "name": spec.name, "inputs": spec.inputs}
    table = table.replace_schema_metadata({"armcosim": json.dumps(meta, default=str)})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    data: bytes = sink.getvalue().to_pybytes()
    return data


def run_chunk(specs: list[RunSpec]) -> list[RunRecord]:
    """The Dask task: several runs one after the other on this worker's cache."""
    cache = worker_cache()
    return [execute(s, cache) for s in specs]
