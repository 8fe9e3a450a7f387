"""Loading recorded runs for the report: :func:`load_run` → :class:`RunData`."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.errors import RobotFileError
from armcosim.models.robot import N_JOINTS, RobotSpec, load_robot_spec
from armcosim.models.values import as_number

from ..errors import GatewayError
from ..events import Event
from ..record import CHANNELS, RunDirectoryError, read_run, read_run_json

RunEvent = Event
"""One event as read back from ``events.json``: the same type the run wrote."""


@dataclass
class RunData:
    """One run directory, read and validated. Arrays are (samples, joints), SI units."""

    name: str
    directory: Path
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    q_ref: NDArray[np.float64]
    qd_ref: NDArray[np.float64]
    e: NDArray[np.float64]
    tau: NDArray[np.float64]
    tau_raw: NDArray[np.float64]
    saturated: NDArray[np.int64]
    events: list[RunEvent]
    meta: dict[str, Any]
    spec: RobotSpec
    tau_max: NDArray[np.float64]  # (6,), inf where unlimited
    dt: float  # s, servo period

    @property
    def n(self) -> int:
        """Number of recorded servo steps."""
        return int(self.t.shape[0])

    @property
    def prismatic(self) -> NDArray[np.bool_]:
        """(6,) True for prismatic joints."""
        return np.array([j.type == "P" for j in self.spec.joints])


@dataclass(frozen=True)
class JointSummary:
    """Per-joint figures of one run (SI: rad or m, N·m or N, s)."""

    rms_error: float
    max_error: float
    band: float  # settling band
    settling_time: float | None  # s after the path end; None: not settled (or no path end)
    max_tau: float  # applied
    max_tau_raw: float  # requested by the controller
    tau_max: float  # limit (inf: none)
    tau_percent: float | None  # max_tau / tau_max · 100, None without a limit
    clipped_time: float  # s with the torque clipped


@dataclass(frozen=True)
class RunSummary:
    """Run-wide figures."""

    joints: tuple[JointSummary, ...]
    path_end: float | None  # s
    duration: float  # s
    max_tool_error: float | None  # m, |p_tool(q_ref) - p_tool(q)|


def _num(x: Any) -> float | None:
    """A JSON number, or a numeric string such as ``"inf"``/``"nan"``; else None."""
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            return None
    return as_number(x)




def _parse_events(path: Path, raw: list[Any]) -> list[RunEvent]:
    events = []
    for i, item in enumerate(raw):
        where = f"{path}: event [{i}]"
        if not isinstance(item, dict):
            raise RunDirectoryError(f"{where}: expected an object, got {type(item).__name__}")
        t = _num(item.get("t"))
        if t is None or not math.isfinite(t):
            raise RunDirectoryError(f"{where}: t = {item.get('t')!r}: expected a time in s")
        kind = item.get("kind")
        if not isinstance(kind, str) or not kind:
            raise RunDirectoryError(f"{where}: kind = {kind!r}: expected a name")
        joint = item.get("joint", 0)
        if isinstance(joint, bool) or not isinstance(joint, int) or not 0 <= joint <= N_JOINTS:
            raise RunDirectoryError(f"{where}: joint = {joint!r}: expected 0 … {N_JOINTS}")
        k = item.get("k", -1)
        k = k if isinstance(k, int) and not isinstance(k, bool) else -1
        value, limit = _num(item.get("value")), _num(item.get("limit"))
        events.append(RunEvent(t=t, k=k, kind=kind, joint=joint,
                               value=math.nan if value is None else value,
                               limit=math.nan if limit is None else limit,
                               message=str(item.get("message", ""))))
    return events


def _robot(directory: Path, meta: dict[str, Any]) -> RobotSpec:
    where = directory / "run.json"
    name, path = meta.get("robot"), meta.get("robot_path")
    if path is not None and not isinstance(path, str):
        raise RunDirectoryError(f"{where}: robot_path = {path!r}: expected a path")
    if name is not None and not isinstance(name, str):
        raise RunDirectoryError(f"{where}: robot = {name!r}: expected a robot name")
    if path and Path(path).is_file():
        source = path
    elif name:
        source = name
    else:
        raise RunDirectoryError(
            f"{where}: no robot: expected 'robot' (a shipped robot name) or 'robot_path' "
            "(a .toml file); the report needs the robot for units and the arm figure"
        )
    try:
        return load_robot_spec(source)
    except RobotFileError as err:
        raise RunDirectoryError(f"{where}: robot = {source!r} cannot be loaded: "
                                f"{err.problems[0] if err.problems else err}") from err


def _tau_max(where: Path, meta: dict[str, Any], spec: RobotSpec) -> NDArray[np.float64]:
    raw = meta.get("tau_max")
    if raw is None:
        return np.array([j.tau_max if j.tau_max is not None else math.inf
                         for j in spec.joints])
    values = raw if isinstance(raw, list) else [raw] * N_JOINTS
    # null: no limit (the JSON writer writes inf as null)
    nums = [math.inf if v is None else _num(v) for v in values]
    if len(nums) != N_JOINTS or any(v is None or math.isnan(v) or v <= 0 for v in nums):
        raise RunDirectoryError(f"{where}: tau_max = {raw!r}: expected {N_JOINTS} limits > 0 "
                                "(numbers or \"inf\")")
    return np.array(nums, dtype=float)


REQUIRED_COLUMNS = ("t", *(f"{c}_{j + 1}" for c in CHANNELS for j in range(N_JOINTS)),
                    "saturated")


def load_run(directory: Path) -> RunData:
    """Read and validate a run directory.

    Parameters
    ----------
    directory:
        Holds ``run.parquet`` or ``run.csv``, ``events.json`` and ``run.json``.

    Returns
    -------
    RunData
        The recording as (samples, joints) arrays, the events, the metadata and the robot.

    Raises
    ------
    RunDirectoryError
        If the directory or a file is missing, or a file is malformed; the message
        names the file and what is wrong.
    """
    d = Path(directory)
    if not d.exists():
        raise RunDirectoryError(f"{d}: no such run directory")
    if not d.is_dir():
        raise RunDirectoryError(f"{d}: not a directory (expected a run directory)")
    table = d / "run.parquet" if (d / "run.parquet").exists() else d / "run.csv"
    if not table.exists():
        raise RunDirectoryError(f"{d}: no run.parquet or run.csv (is this a run directory?)")
    meta = read_run_json(d / "run.json", dict)
    events = _parse_events(d / "events.json", read_run_json(d / "events.json", list))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cols, _, _ = read_run(d)
    except GatewayError as err:
        raise RunDirectoryError(str(err)) from err
    except (OSError, ValueError, KeyError, TypeError, IndexError) as err:
        raise RunDirectoryError(f"{table}: cannot be read as a table: {err}") from err
    missing = [c for c in REQUIRED_COLUMNS if c not in cols]
    if missing:
        shown = ", ".join(missing[:6]) + (" …" if len(missing) > 6 else "")
        raise RunDirectoryError(f"{table}: malformed table: {len(missing)} missing column(s): "
                                f"{shown} (expected t, q_1 … tau_raw_6, saturated)")
    arrays: dict[str, NDArray[np.float64]] = {}
    for name in REQUIRED_COLUMNS:
        try:
            arrays[name] = np.atleast_1d(np.asarray(cols[name], dtype=np.float64))
        except (TypeError, ValueError) as err:
            raise RunDirectoryError(f"{table}: column {name} is not numeric") from err
    n = arrays["t"].shape[0]
    for name, col in arrays.items():
        if col.ndim != 1 or col.shape[0] != n:
            raise RunDirectoryError(f"{table}: column {name} has {col.shape[0]} rows, "
                                    f"t has {n}")
    t = arrays["t"]
    if not np.all(np.isfinite(t)):
        raise RunDirectoryError(f"{table}: column t has a non-finite time at row "
                                f"{int(np.flatnonzero(~np.isfinite(t))[0])}")
    if n > 1 and not np.all(np.diff(t) > 0):
        row = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise RunDirectoryError(f"{table}: column t is not strictly increasing at row {row}")
    sat = arrays["saturated"]
    if not np.all(np.isfinite(sat)) or np.any(sat < 0) or np.any(sat != np.round(sat)):
        raise RunDirectoryError(f"{table}: column saturated: expected joint bit masks >= 0")

    def block(channel: str) -> NDArray[np.float64]:
        return np.column_stack([arrays[f"{channel}_{j + 1}"] for j in range(N_JOINTS)]) \
            if n else np.zeros((0, N_JOINTS))

    spec = _robot(d, meta)
    hz = _num(meta.get("servo_hz"))
    if hz is not None and math.isfinite(hz) and hz > 0:
        dt = 1.0 / hz
    elif n > 1:
        dt = float(np.median(np.diff(t)))
    else:
        dt = math.nan
    return RunData(
        name=str(meta["name"]) if isinstance(meta.get("name"), str) and meta["name"]
        else d.resolve().name, directory=d, t=t, q=block("q"), qd=block("qd"),
        q_ref=block("q_ref"), qd_ref=block("qd_ref"), e=block("e"), tau=block("tau"),
        tau_raw=block("tau_raw"), saturated=sat.astype(np.int64), events=events, meta=meta,
        spec=spec, tau_max=_tau_max(d / "run.json", meta, spec), dt=dt,
    )
