"""The canopen backend's options: checked, completed from the cycle, grouped, frozen."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from armcosim.gateway.backends.canopen_config import CanopenConfig
from armcosim.gateway.errors import ConfigError
from armcosim.models.robot import load_robot_spec

SPEC = load_robot_spec("puma560")


def _config(period: float = 2e-3, **options: Any) -> CanopenConfig:
    return CanopenConfig.from_options(SPEC, period, {"interface": "virtual"} | options)


def test_defaults_derive_from_the_cycle() -> None:
    cfg = _config(2e-3)
    wd = cfg.watchdog
    # heartbeat: 10 periods, at least 10 ms, whole ms; 5 of them to time out
    assert wd.heartbeat_period == 0.02 and wd.heartbeat_timeout == pytest.approx(0.1)
    assert wd.master_heartbeat == 0.02 and wd.consumer_timeout == pytest.approx(0.1)
    assert _config(5e-4).watchdog.heartbeat_period == 0.01  # the 10 ms floor
    assert wd.feedback_timeout == pytest.approx(0.6 * 2e-3)  # paced by default
    assert _config(pace=False).watchdog.feedback_timeout == 0.02
    assert cfg.pacing.pace and cfg.pacing.realtime
    assert not _config(pace=False).pacing.realtime
    assert cfg.cia402.node_ids == (1, 2, 3, 4, 5, 6) and cfg.cia402.mode == "cst"
    # plausible speed: twice the robot file's qd_max per joint
    qd_max = [j.qd_max for j in SPEC.joints]
    assert all(v is not None for v in qd_max)
    assert wd.plausible_speed == tuple(2.0 * v for v in qd_max if v is not None)


def test_groups_are_frozen() -> None:
    cfg = _config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.watchdog.sdo_timeout = 5.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        cfg.bus.options["host"] = "x"  # type: ignore[index]


def test_an_unknown_key_names_the_nearest_known_one() -> None:
    with pytest.raises(ConfigError, match=r"backend_options\.heartbeat_perod \(did you mean "
                                          r"'heartbeat_period'\?\)"):
        _config(heartbeat_perod=0.02)


@pytest.mark.parametrize(("key", "value", "expected"), [
    ("mode", "pp", "expected one of cst, csv, csp"),
    ("node_ids", [1, 2, 3], "expected 6 distinct node ids in 1..127"),
    ("master_node_id", 1, "that no drive uses"),
    ("sync_counter", 1, "expected 0 or 2..240"),
    ("watchdog_cycles", 0, "expected an integer in 1..1000"),
    ("quick_stop_option", 40000, "expected an integer in -32768..32767"),
    ("heartbeat_timeout", 0.001, "expected more than heartbeat_period"),
    ("consumer_timeout", 0.001, "expected more than master_heartbeat"),
    ("heartbeat_period", 70.0, "at most 65.535 s"),
    ("sdo_timeout", float("inf"), "expected a finite number > 0"),
    ("plausible_speed", [1.0], "expected 6 speeds"),
    ("eds", "/nonexistent.eds", "no such file"),
    ("emcy", "maybe", "expected one of fault, stop"),
    ("bus_options", 3, "expected a table of can.Bus keywords"),
    ("bitrate", 0, "expected an integer in 1..10000000"),
])
def test_each_bad_value_names_key_value_and_range(key: str, value: object,
                                                  expected: str) -> None:
    with pytest.raises(ConfigError, match=rf"backend_options\.{key} = .*{expected}"):
        _config(2e-3, **{key: value})


def test_period_must_be_whole_microseconds() -> None:
    with pytest.raises(ConfigError, match=r"whole number of µs"):
        _config(1.0005e-3)
