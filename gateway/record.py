"""Recording of a run: preallocated arrays filled per servo step, written once at the end.

Files: ``<dir>/run.parquet`` (or ``run.csv``) with one row per servo step and
columns ``t, q_1..q_6, qd_*, qdd_*, q_ref_*, qd_ref_*, qdd_ref_*, e_*, tau_*,
tau_raw_*, saturated``; ``<dir>/events.json`` with the supervisor's events;
``<dir>/run.json`` with the configuration and the summary. A run stopped early
(controlled stop, Ctrl-C) keeps every step recorded up to that point.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS

from . import jsonio
from .errors import GatewayError
from .events import Event


class RunDirectoryError(GatewayError, ValueError):
    """A run directory is missing, incomplete or malformed; the message names the file."""

class OutputError(GatewayError, ValueError):
    """An output path cannot be created or written; found before any work (exit 2)."""


def check_output_dir(directory: Path, what: str = "output directory") -> Path:
    """Create ``directory`` and write (then remove) a file in it, or raise ``OutputError``."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except FileExistsError as err:
        raise OutputError(f"{what} {str(directory)!r}: a file is in the way "
                          "(expected a directory)") from err
    except OSError as err:
        raise OutputError(f"{what} {str(directory)!r}: cannot be created "
                          f"({err.strerror or err})") from err
    probe = directory / f".armcosim-write-test-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise OutputError(f"{what} {str(directory)!r}: cannot be written "
                          f"({err.strerror or err})") from err
    return directory


def prepare_output_dir(directory: Path, what: str = "output directory") -> Path:
    """Make sure a run can be recorded in ``directory``, before the run starts.

    Creates it, tests that a file can be written there, and removes an earlier
    recording's ``run.json``: ``run.json`` is written last, so until the new run is
    recorded the directory does not look like a complete recording (its earlier
    files, if any, are overwritten by the new run).

    Raises
    ------
    OutputError
        Naming the path, if it cannot be created or written.
    """
    check_output_dir(directory, what)
    try:
        (directory / "run.json").unlink(missing_ok=True)
    except OSError as err:
        raise OutputError(f"{what} {str(directory)!r}: its earlier run.json cannot be "
                          f"replaced ({err.strerror or err})") from err
    return directory


def check_output_file(path: Path, what: str) -> Path:
    """Make sure ``path`` can be written (its folder created, writable; not a folder)."""
    if path.is_dir():
        raise OutputError(f"{what} {str(path)!r}: is a directory (expected a file)")
    check_output_dir(path.parent, what)
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"{what} {str(path)!r}: cannot be written (permission denied)")
    return path


CHANNELS = ("q", "qd", "qdd", "q_ref", "qd_ref", "qdd_ref", "e", "tau", "tau_raw")


class Recorder:
    """Fixed-capacity recording of ``capacity`` servo steps (no allocation per step).

    The channels live in one preallocated ``block`` (samples, channels, joints), in the
    order of :data:`CHANNELS`: a step's row is one contiguous piece of memory, so
    channels that are back to back in their source (the backend's q, qd, qdd; the
    reference's) are recorded in one copy. ``data[c]`` is channel ``c``'s (samples,
    joints) view of it.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise GatewayError(f"recorder capacity = {capacity}: expected >= 1")
        self.capacity = capacity
        self.n = 0
        self.t = np.zeros(capacity)
        self.block = np.zeros((capacity, len(CHANNELS), N_JOINTS))
        self.data: dict[str, NDArray[np.float64]] = {
            c: self.block[:, i] for i, c in enumerate(CHANNELS)
        }
        self.saturated = np.zeros(capacity, dtype=np.int32)
        self.rows = [self.data[c] for c in CHANNELS]

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        """The recorded part of every channel, (samples, joints) views."""
        out = {c: v[: self.n] for c, v in self.data.items()}
        out["t"] = self.t[: self.n]
        return out

    def columns(self) -> dict[str, NDArray[Any]]:
        """Flat columns for a table: ``t``, ``q_1`` … ``tau_raw_6``, ``saturated``."""
        cols: dict[str, NDArray[Any]] = {"t": self.t[: self.n]}
        for c in CHANNELS:
            for j in range(N_JOINTS):
                cols[f"{c}_{j + 1}"] = self.data[c][: self.n, j]
        cols["saturated"] = self.saturated[: self.n]
        return cols

    def write(self, directory: Path, *, fmt: str, events: Sequence[Event],
              meta: dict[str, Any]) -> Path:
        """Write the recording, events and metadata; returns the data file's path."""
        directory.mkdir(parents=True, exist_ok=True)
        cols = self.columns()
        if fmt == "parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.table(cols)
            table = table.replace_schema_metadata({"armcosim": jsonio.dumps(meta)})
            path = directory / "run.parquet"
            pq.write_table(table, path)
        elif fmt == "csv":
            path = directory / "run.csv"
            names = list(cols)
            stacked = np.column_stack([cols[n].astype(float) for n in names])
            header = ",".join(names)
            np.savetxt(path, stacked, delimiter=",", header=header, comments="", fmt="%.17g")
        else:
            raise GatewayError(f"output.format = {fmt!r}: expected 'parquet' or 'csv'")
        jsonio.write_file(directory / "events.json", [asdict(e) for e in events])
        # run.json last: a directory with a run.json holds a whole recording
        jsonio.write_file(directory / "run.json", meta)
        return path


def read_run(directory: Path) -> tuple[dict[str, NDArray[Any]], list[dict[str, Any]],
                                       dict[str, Any]]:
    """Read a run directory back: (columns, events, meta)."""
    parquet, csv = directory / "run.parquet", directory / "run.csv"
    try:
        if parquet.exists():
            import pyarrow.parquet as pq

            table = pq.read_table(parquet)
            cols = {name: table.column(name).to_numpy() for name in table.column_names}
        elif csv.exists():
            raw = np.genfromtxt(csv, delimiter=",", names=True)
            cols = {name: np.asarray(raw[name]) for name in raw.dtype.names or ()}
        else:
            raise RunDirectoryError(
                f"{directory}: no run.parquet or run.csv (is this a run directory?)")
    except (OSError, ValueError) as err:  # pyarrow's ArrowInvalid is a ValueError
        table_file = parquet if parquet.exists() else csv
        raise RunDirectoryError(f"{table_file}: the recording cannot be read: {err}") from err
    events = read_run_json(directory / "events.json", list)
    meta = read_run_json(directory / "run.json", dict)
    return cols, events, meta


def read_run_json(path: Path, kind: type) -> Any:
    """One of a run directory's JSON files (``run.json``: an object, ``events.json``: a list).

    Raises
    ------
    RunDirectoryError
        If the file is missing, unreadable, not JSON, or of the wrong top-level type.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise RunDirectoryError(f"{path}: missing (a run directory holds run.parquet or "
                                "run.csv, events.json and run.json)") from err
    except (OSError, UnicodeDecodeError) as err:
        raise RunDirectoryError(f"{path}: cannot be read: {err}") from err
    try:
        data = jsonio.loads(text)
    except jsonio.JsonError as err:
        raise RunDirectoryError(f"{path}: {err}") from err
    if not isinstance(data, kind):
        want = "an object" if kind is dict else "a list"
        raise RunDirectoryError(f"{path}: expected {want} at the top level, "
                                f"got {type(data).__name__}")
    return data
