"""One closed-loop run from a :class:`RunConfig`: build, run, record."""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armcosim.models.arm import Arm, arm_from_spec

from .backends import backend_class
from .config import RunConfig
from .control.servo import Servo, ServoConfig
from .errors import BackendInitError, ConfigError
from .loop import ControlLoop, RunResult
from .record import check_output_file, prepare_output_dir
from .supervisor import Supervisor
from .trajectory import CartesianLine, MultiSegmentPath, Trajectory, TrapezoidalSegment


@dataclass(frozen=True)
class RunOutput:
    """A finished run: its result and where the recording is."""

    config: RunConfig
    result: RunResult
    directory: Path
    data_file: Path


def make_trajectory(cfg: RunConfig) -> Trajectory:
    """The reference trajectory of a run, by ``trajectory.kind``: ``multipoint``, the path
    through its points, timed by its durations or planned to its vmax; ``lspb``, the
    rest-to-rest LSPB from ``points[1]`` to ``points[2]`` within vmax and amax;
    ``cartesian``, the straight tool line from the pose of ``points[1]`` to ``target``
    through the closed-form IK (the branch of ``points[1]``).

    Raises
    ------
    ConfigError
        For a Cartesian line that leaves the workspace, crosses a singularity or needs
        an IK branch switch (where along the line).
    """
    pts = np.array(cfg.points)
    if cfg.kind == "lspb":
        assert cfg.vmax is not None and cfg.amax is not None  # parse_run_config's
        return TrapezoidalSegment(pts[0], pts[1], vmax=np.array(cfg.vmax),
                                  amax=np.array(cfg.amax),
                                  duration=cfg.durations[0] if cfg.durations else None,
                                  synchronise=cfg.synchronise)
    if cfg.kind == "cartesian":
        assert cfg.target is not None and cfg.durations is not None
        return CartesianLine(arm_from_spec(cfg.robot), np.array(cfg.target),
                             cfg.durations[0], q_start=pts[0])
    if cfg.durations is not None:
        return MultiSegmentPath(pts, durations=list(cfg.durations), degree=cfg.degree,
                                via_velocities=cfg.via_velocities)
    return MultiSegmentPath(pts, vmax=np.array(cfg.vmax), degree=cfg.degree,
                            via_velocities=cfg.via_velocities)


def make_path(cfg: RunConfig) -> Any:
    """The reference trajectory of a run, sampled at the path rate."""
    return make_trajectory(cfg).sample(cfg.path_hz)


def make_backend(cfg: RunConfig) -> Any:
    """Open the configured backend at the servo period, starting at the first point."""
    cls = backend_class(cfg.backend)
    options = dict(cfg.backend_options)
    try:
        return cls(cfg.robot, period=cfg.servo_period,  # type: ignore[call-arg]
                   q0=np.array(cfg.points[0]), **options)
    except TypeError as err:
        raise ConfigError(f"backend_options for {cfg.backend!r}: {err}") from err


def _progress_bar(total: int) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:  # progress is optional
        return None
    return tqdm(total=total, unit="step", file=sys.stderr, leave=False, mininterval=0.5,
                disable=not sys.stderr.isatty())


def run_experiment(cfg: RunConfig, *, progress: bool = True,
                   output_dir: Path | None = None) -> RunOutput:
    """Run one configuration to the end and write its recording.

    The output directory (and a CAN trace file) are checked for writing first: a
    refusal is an :class:`~armcosim.gateway.record.OutputError` before any step.
    """
    directory = prepare_output_dir(output_dir or cfg.output_dir)
    trace = cfg.backend_options.get("trace")
    if isinstance(trace, str) and trace:
        check_output_file(Path(trace), "backend_options.trace")
    path = make_path(cfg)
    backend = make_backend(cfg)
    try:
        arm: Arm = getattr(backend, "arm", None) or arm_from_spec(cfg.robot)
        servo = Servo(arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                       tau_max=_finite(cfg.limits.tau_max),
                                       i_max=cfg.i_max,
                                       d_on_measurement=cfg.d_on_measurement))
    except Exception:
        backend.shutdown()
        raise
    supervisor = Supervisor(cfg.limits)
    bar = _progress_bar(1) if progress else None
    last = [0]

    def tick(k: int, n: int) -> None:
        if bar is not None:
            bar.total = n
            bar.update(k - last[0])
            last[0] = k

    loop = ControlLoop(backend, servo, path, supervisor, duration=cfg.duration,
                       settle=cfg.settle, progress=tick if bar is not None else None)
    try:
        result = loop.run()
    finally:
        if bar is not None:
            bar.close()
    meta = cfg.meta() | {"status": result.status, "reason": result.reason,
                         "real_time_factor": result.real_time_factor,
                         "missed_cycles": result.missed_cycles, "steps": result.steps,
                         "result": asdict(result)}
    data_file = loop.recorder.write(directory, fmt=cfg.output_format,
                                    events=supervisor.events, meta=meta)
    return RunOutput(cfg, result, directory, data_file)


def _finite(values: tuple[float, ...]) -> tuple[float, ...]:
    if not all(math.isfinite(v) for v in values):
        raise BackendInitError(f"limits.tau_max = {values}: every joint needs a finite limit")
    return values
