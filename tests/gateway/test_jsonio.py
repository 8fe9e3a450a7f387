"""One JSON writer, one NaN policy (null), checked by strict parsers.

The strict parsers are independent of the writer: Python's ``json`` with every
non-standard constant refused, and, where Node.js is installed, JavaScript's own
``JSON.parse`` (the parser the issue names).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway import jsonio
from armcosim.gateway.campaign.results import Journal
from armcosim.gateway.monitor.worker import _json as monitor_json


def _refuse(name: str) -> Any:
    raise ValueError(f"{name} is not JSON")


def strict(text: str) -> Any:
    """Parse with Python's json, refusing NaN/Infinity; and with JSON.parse where Node is."""
    data = json.loads(text, parse_constant=_refuse)
    node = shutil.which("node")
    if node is not None:
        out = subprocess.run([node, "-e", "let s='';process.stdin.on('data',d=>s+=d);"
                              "process.stdin.on('end',()=>{JSON.parse(s);})"],
                             input=text, capture_output=True, text=True, timeout=30, check=False)
        assert out.returncode == 0, out.stderr
    return data


def test_the_strict_parser_refuses_what_json_dumps_writes_by_default() -> None:
    with pytest.raises(ValueError, match="NaN is not JSON"):
        strict(json.dumps({"x": math.nan}))


def test_non_finite_numbers_become_null_everywhere_in_the_tree() -> None:
    data = {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": np.array([[np.nan, 2.0]]),
            "d": np.float32("nan"), "e": (np.int64(3), np.bool_(True)), "f": Path("x/y")}
    assert strict(jsonio.dumps(data)) == {"a": None, "b": [1.0, None, None],
                                          "c": [[None, 2.0]], "d": None, "e": [3, True],
                                          "f": "x/y"}
    assert strict(jsonio.dumps(data, compact=True)) == strict(jsonio.dumps(data, indent=2))


def test_values_json_cannot_hold_are_refused_not_stringified() -> None:
    with pytest.raises(jsonio.JsonError, match="set value"):
        jsonio.dumps({"x": {1, 2}})
    with pytest.raises(jsonio.JsonError, match="keys are strings"):
        jsonio.dumps({(1, 2): 0})


def test_the_monitor_shows_what_json_cannot_hold_as_text() -> None:
    # a backend's status may hold any value: the monitor's display names it, the writer
    # (without ``other``) refuses it
    status = {"state": {1, 2}, "load": np.float32(0.5), "bad": math.nan, 3: [np.int64(4)]}
    shown = jsonio.jsonable(status, other=str)
    assert json.loads(json.dumps(shown, allow_nan=False)) == {
        "state": "{1, 2}", "load": 0.5, "bad": None, "3": [4]}
    with pytest.raises(jsonio.JsonError, match="set value"):
        jsonio.jsonable(status)


def test_the_reader_refuses_nan_and_names_line_and_column() -> None:
    with pytest.raises(jsonio.JsonError, match="NaN is not JSON"):
        jsonio.loads('{"x": NaN}')
    with pytest.raises(jsonio.JsonError, match="line 2, column 1"):
        jsonio.loads('{"x":\n}')


def test_write_file_is_atomic_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = jsonio.write_file(tmp_path / "a.json", {"x": math.nan})
    assert strict(path.read_text()) == {"x": None}
    with pytest.raises(jsonio.JsonError):
        jsonio.write_file(path, {"x": object()})
    assert strict(path.read_text()) == {"x": None}  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_run_json_and_events_json_of_a_recording_are_strict(tmp_path: Path) -> None:
    from armcosim.gateway.config import parse_run_config
    from armcosim.gateway.experiment import run_experiment

    cfg = parse_run_config({
        "robot": "puma560", "backend": "sim", "settle": 0.0, "rates": {},
        "trajectory": {"points": [[0] * 6, [0.1] * 6], "durations": [0.05]},
        "controller": {"law": "pid_gravity", "kp": 100.0, "kd": 10.0},
    })
    out = run_experiment(cfg, progress=False, output_dir=tmp_path / "r")
    meta = strict((out.directory / "run.json").read_text())
    assert meta["status"] == "completed"
    events = strict((out.directory / "events.json").read_text())
    assert isinstance(events, list)
    import pyarrow.parquet as pq

    schema_meta = pq.read_schema(out.data_file).metadata[b"armcosim"].decode()
    assert strict(schema_meta)["name"] == cfg.name


def test_journal_lines_are_strict_and_read_back_as_nan(tmp_path: Path) -> None:
    journal = Journal(tmp_path / "journal.jsonl")
    journal.append({"run_id": "r1", "metrics": {"rms": math.nan, "max": 1.5}})
    journal.close()
    line = (tmp_path / "journal.jsonl").read_text().splitlines()[0]
    assert strict(line) == {"run_id": "r1", "metrics": {"rms": None, "max": 1.5}}
    back = Journal(tmp_path / "journal.jsonl").load()["r1"]["metrics"]
    assert math.isnan(back["rms"]) and back["max"] == 1.5


def test_monitor_messages_write_nan_as_null() -> None:
    assert strict(monitor_json({"q": [math.nan, 1.0]})) == {"q": [None, 1.0]}


def test_cli_json_output_is_strict() -> None:
    out = subprocess.run([sys.executable, "-m", "armcosim.gateway", "fk", "puma560",
                          "--q", "0,0,0,0,0,0", "--json"],
                         capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr
    data = strict(out.stdout)
    assert data["position"] == pytest.approx([0.4521, -0.15005, 0.4318])  # Corke's puma560
