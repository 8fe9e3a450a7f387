"""One checker for RUN.toml and SWEEP.toml: every problem at once, refused before any work.

Each case of issue 18's table that concerns an input file: the command exits 2, prints
no traceback and names the field (indices from 1) or the file.
"""

from __future__ import annotations

import copy
import inspect
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from armcosim.gateway.backends import BACKEND_OPTIONS, BACKENDS, CANOPEN_OPTIONS
from armcosim.gateway.checks import MAX_CONFIG_BYTES, ConfigFileError
from armcosim.gateway.config import load_run_config, parse_run_config
from armcosim.gateway.errors import ConfigError
from tests.gateway.cliutil import assert_refused, cli
from tests.gateway.cliutil import write_toml as _write


def _demo() -> dict[str, Any]:
    text = resources.files("armcosim.gateway.configs").joinpath("demo_computed_torque.toml")
    return tomllib.loads(text.read_text())


def _sim(**top: Any) -> dict[str, Any]:
    data = copy.deepcopy(_demo())
    data["backend"] = "sim"
    data.pop("backend_options")
    data["trajectory"]["durations"] = [0.05, 0.05, 0.05]
    data["settle"] = 0.0
    data.update(top)
    return data


@pytest.mark.parametrize("key", ["duration", "settle"])
def test_infinite_duration_or_settle_is_refused_with_exit_2(tmp_path: Path, key: str) -> None:
    path = _write(tmp_path / "run.toml", _sim(**{key: float("inf")}))
    assert_refused(cli("run", "--config", str(path)), f"{key} = inf: expected a finite number")


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("duration", 1e9, "duration = 1000000000.0: expected a run of at most 2e+06 servo steps"),
    ("duration", float("nan"), "duration = nan: expected a finite number > 0"),
    ("settle", -1.0, "settle = -1.0: expected a finite number >= 0"),
])
def test_absurd_and_non_finite_values_are_refused(key: str, value: float, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_run_config(_sim(**{key: value}))
    assert fragment in str(info.value)


def test_segment_times_that_add_to_a_day_are_refused_before_allocating() -> None:
    data = _sim()
    data["trajectory"]["durations"] = [3e4, 3e4, 3e4]
    with pytest.raises(ConfigError, match=r"trajectory.durations = .*at most 2e\+06 servo"):
        parse_run_config(data)


def test_binary_bytes_are_refused_naming_the_byte(tmp_path: Path) -> None:
    path = tmp_path / "run.toml"
    path.write_bytes(b'robot = "puma560"\n# ' + b"x" * 100 + b"\x80\n")
    assert_refused(cli("run", "--config", str(path)), "byte 0x80 at offset 120 is not UTF-8")
    path.write_bytes(b'robot = "puma560"\n\x00\x01\x02')
    assert_refused(cli("run", "--config", str(path)), "a NUL byte at offset 18")


def test_an_oversized_file_is_refused_without_being_parsed(tmp_path: Path) -> None:
    path = tmp_path / "run.toml"
    path.write_text("# padding\n" * (MAX_CONFIG_BYTES // 10 + 1))
    with pytest.raises(ConfigError, match=f"larger than {MAX_CONFIG_BYTES} bytes"):
        load_run_config(path)


def test_a_misspelt_backend_option_is_named_with_its_nearest_option(tmp_path: Path) -> None:
    data = copy.deepcopy(_demo())
    data["backend_options"] = {"fmii": 3}
    path = _write(tmp_path / "run.toml", data)
    res = cli("run", "--config", str(path))
    assert_refused(res, "backend_options.fmii", "did you mean 'fmi'?",
                   "fmi, fmu, h_internal, parameters, qd0")
    assert "__init__" not in res.stderr and "keyword argument" not in res.stderr


@pytest.mark.parametrize(("backend", "options", "fragment"), [
    ("sim", {"fmi": 3}, "backend_options.fmi = (unknown option): expected an option of the "
                        "sim backend: h_internal, qd0"),
    ("sim", {"qd0": [0, 0, 0, 0, 0, float("nan")]}, "backend_options.qd0[6] = nan"),
    ("fmu", {"fmi": 4}, "backend_options.fmi = 4: expected one of 2, 3"),
    ("fmu", {"fmu": "/nonexistent/arm.fmu"}, "expected an existing .fmu file (no such file)"),
    ("fmu", {"parameters": {"m[6]": float("inf")}}, "backend_options.parameters.m[6] = inf"),
    ("canopen-sim", {"mdoe": "cst"}, "(did you mean 'mode'?)"),
    ("canopen-sim", {"mode": "csx"}, "backend_options.mode = 'csx': expected one of cst"),
    ("canopen-sim", {"inner_steps": 0}, "backend_options.inner_steps = 0"),
    ("canopen-sim", {"drive": {"bandwidht": 20.0}},
     "backend_options.drive.bandwidht = (unknown key): expected one of axes, bandwidth"),
    ("canopen-sim", {"drive": {"sync_watchdog": -1}},
     "backend_options.drive.sync_watchdog = -1: expected an integer in 0..100000"),
    ("canopen-sim", {"drive": {"qd0": [0, 0, 0, 0, 0, "fast"]}}, "backend_options.drive.qd0[6]"),
    ("canopen-sim", {"drive": {"trace": "drives.txt"}},
     "backend_options.drive.trace = 'drives.txt': expected an .asc or .blf file name"),
    ("canopen-sim", {"plant": "fmu", "plant_options": {"fmii": 3}},
     "backend_options.plant_options.fmii = (unknown key)"),
    ("canopen-sim", {"plant": "fmu", "plant_options": {"fmi": 4}},
     "backend_options.plant_options.fmi = 4: expected one of 2, 3"),
    ("canopen-sim", {"plant_options": {"qd0": [0.0] * 6}},
     "backend_options.plant_options.qd0 = (unknown key): expected one of h_internal"),
])
def test_backend_options_are_checked_at_parse_time(backend: str, options: dict[str, Any],
                                                   fragment: str) -> None:
    data = _sim(backend=backend, backend_options=options)
    with pytest.raises(ConfigError) as info:
        parse_run_config(data)
    assert fragment in str(info.value)
    assert "__init__" not in str(info.value) and "argument" not in str(info.value)


def test_the_simulated_drives_declare_their_options() -> None:
    from armcosim.gateway.backends import SIM_DRIVE_OPTIONS
    from armcosim.gateway.drives.sim_drive import SimulatedDrive

    accepted = set(inspect.signature(SimulatedDrive.__init__).parameters)
    assert set(SIM_DRIVE_OPTIONS) <= accepted  # every declared key is taken


def test_every_registered_backend_declares_its_options() -> None:
    assert set(BACKEND_OPTIONS) == set(BACKENDS)
    # the canopen table is what its option resolver takes (the table, not the
    # signature, is what users and messages see)
    from armcosim.gateway.backends import canopen_config

    params = list(inspect.signature(canopen_config._resolve).parameters)[2:]
    assert set(CANOPEN_OPTIONS) == set(params)
    from armcosim.gateway.backends.fmu import FmuBackend
    from armcosim.gateway.backends.sim import SimBackend

    for name, cls in (("sim", SimBackend), ("fmu", FmuBackend)):
        accepted = set(inspect.signature(cls.__init__).parameters) - {
            "self", "spec", "period", "t0", "q0"}
        assert set(BACKEND_OPTIONS[name]) == accepted, name


def test_a_sweep_with_a_misspelt_option_is_refused_before_any_run(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        'name = "s"\nbase = "demo_computed_torque"\n'
        '[override]\nbackend_options = {fmii = 3}\n'
        '[sampling]\nmethod = "grid"\n'
        '[parameters]\n"controller.kp" = {values = [100.0, 200.0]}\n'
        f'[output]\ndir = "{tmp_path / "out"}"\n')
    res = cli("sweep", "--config", str(sweep), "--serial", "--no-progress")
    assert_refused(res, "backend_options.fmii", "did you mean")
    assert not (tmp_path / "out" / "journal.jsonl").exists()


def test_several_mistakes_are_all_reported_at_once(tmp_path: Path) -> None:
    data = _sim(duration=float("inf"), colour="red")
    data["rates"]["servo_hz"] = -5.0
    data["controller"]["kp"] = [1.0, 2.0, -3.0, 4.0, 5.0, 6.0]
    data["controller"]["lwa"] = "pid"
    data["trajectory"]["durations"] = [0.1, -0.1, 0.1]
    path = _write(tmp_path / "run.toml", data)
    res = cli("run", "--config", str(path))
    assert_refused(res, "6 problems", "colour = (unknown key)", "rates.servo_hz = -5.0",
                   "controller.kp[3] = -3.0", "controller.lwa = (unknown key)",
                   "(did you mean 'law'?)", "trajectory.durations[2] = -0.1",
                   "duration = inf")
    with pytest.raises(ConfigFileError) as info:
        load_run_config(path)
    assert len(info.value.problems) == 6


def test_indices_count_from_1_like_joints() -> None:
    data = _sim()
    data["controller"]["kp"] = [-1.0, 0, 0, 0, 0, 0]
    data["trajectory"]["points"][0] = [0, 0, 0, 0, 0, 9.0]
    data["trajectory"]["durations"] = [0.1, float("nan"), 0.1]
    with pytest.raises(ConfigFileError) as info:
        parse_run_config(data)
    paths = [p.path for p in info.value.problems]
    assert paths == ["trajectory.points[1][6]", "trajectory.durations[2]",
                     "controller.kp[1]"], paths


def test_the_missing_fmu_of_a_run_toml_is_an_input_error(tmp_path: Path) -> None:
    data = copy.deepcopy(_demo())
    data["backend_options"]["fmu"] = str(tmp_path / "none.fmu")
    path = _write(tmp_path / "run.toml", data)
    assert_refused(cli("run", "--config", str(path)), "backend_options.fmu", "none.fmu")
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    data["backend_options"]["fmu"] = str(bad)
    path = _write(tmp_path / "run.toml", data)
    assert_refused(cli("run", "--config", str(path)), "bad.fmu", "this file is not one")
