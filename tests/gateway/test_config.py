"""Run configurations: good ones build, bad ones name the key and value (exit code 2)."""

from __future__ import annotations

import copy
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from armcosim.gateway.config import parse_run_config
from armcosim.gateway.errors import ConfigError


def _demo() -> dict[str, Any]:
    text = resources.files("armcosim.gateway.configs").joinpath("demo_computed_torque.toml")
    return tomllib.loads(text.read_text())


def test_demo_config_is_valid() -> None:
    cfg = parse_run_config(_demo())
    assert cfg.law == "computed_torque" and cfg.servo_hz == 1000.0 and cfg.path_hz == 100.0
    assert len(cfg.points) == 4


def _with(path: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(_demo())
    *head, last = path.split(".")
    node = data
    for key in head:
        node = node.setdefault(key, {})
    node[last] = value
    return data


BAD = [
    ("colour", "red", r"colour = \(unknown key\): expected one of .*robot"),
    ("controller.gain", 1.0, r"controller.gain = \(unknown key\)"),
    ("controller.kp", -5.0, r"controller.kp = -5.0: expected a finite number >= 0"),
    ("controller.kd", [1, 2, 3], "controller.kd = "),
    ("controller.law", "fuzzy", "controller.law = 'fuzzy'"),
    ("rates.servo_hz", 1500.0, "a whole multiple of the model step"),
    ("rates.servo_hz", -1.0, "rates.servo_hz = -1.0"),
    ("rates.path_hz", 5000.0, "rates.path_hz = 5000.0"),
    ("limits.tau_max", [1e4, 1, 1, 1, 1, 1],
     r"limits.tau_max\[1\] = 10000.0: expected <= the robot file's"),
    ("limits.q_hi", [10.0] * 6, r"limits.q_hi\[1\] = 10.0: expected within the robot file's qlim"),
    ("limits.torque_reaction", "pray", "limits.torque_reaction = 'pray'"),
    ("trajectory.points", [[0.0] * 6, [9.0] + [0.0] * 5],
     r"trajectory.points\[2\]\[1\] = 9.0: expected within joint 1's limits"),
    ("trajectory.durations", [1.0], "trajectory.durations = "),
    ("trajectory.degree", 4, "trajectory.degree = 4"),
    ("backend", "teleport", "backend = 'teleport'"),
    ("robot", "nosuchbot", "robot = 'nosuchbot'"),
    ("output.format", "xlsx", "output.format = 'xlsx'"),
]


@pytest.mark.parametrize(("path", "value", "fragment"), BAD)
def test_bad_config_names_the_key(path: str, value: Any, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        parse_run_config(_with(path, value))


def test_cli_exit_code_2_without_traceback(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "puma560"\n[rates]\nservo_hz = 1000.0\n[controller]\nkp = -1\n')
    res = subprocess.run([sys.executable, "-m", "armcosim.gateway", "run", "--config", str(bad)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert "trajectory" in res.stderr  # the first problem found, named
    missing = tmp_path / "none.toml"
    res = subprocess.run([sys.executable, "-m", "armcosim.gateway", "run", "--config",
                          str(missing)], capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 2 and "none.toml" in res.stderr and "Traceback" not in res.stderr
