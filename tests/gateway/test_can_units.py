"""SI ↔ drive units, worst-case bus load, the shipped EDS."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from armcosim.gateway.can.busload import bus_load, check_bus_load, cia402_layout, frame_bits
from armcosim.gateway.can.units import DriveUnits, axis_scalings
from armcosim.gateway.drives import cia402 as c
from armcosim.gateway.drives.eds import eds_path, render_eds
from armcosim.gateway.errors import ConfigError, SafetyLimitError
from armcosim.models.robot import load_robot_spec


@pytest.fixture(scope="module")
def units() -> DriveUnits:
    return DriveUnits(axis_scalings(load_robot_spec("puma560")))


def test_round_trip_and_sign(units: DriveUnits, rng: np.random.Generator) -> None:
    spec = load_robot_spec("puma560")
    q = rng.uniform(spec.qlim[:, 0], spec.qlim[:, 1])
    counts = units.counts(q)
    back = units.from_counts(counts, np.zeros(6))
    np.testing.assert_allclose(back, q, atol=1e-6)  # one count is ~1e-7 rad
    # joint 1 has G < 0: the motor (and so the encoder) turns the other way
    assert np.sign(counts[0]) == -np.sign(q[0]) and np.sign(counts[1]) == np.sign(q[1])
    assert abs(units.counts([1, 0, 0, 0, 0, 0])[0]) == round(2**20 * 62.6111 / (2 * math.pi))


def test_per_mille_is_rated_torque(units: DriveUnits) -> None:
    spec = load_robot_spec("puma560")
    tau_max = np.array([j.tau_max for j in spec.joints])
    pm = units.per_mille(tau_max)
    assert [abs(x) for x in pm] == [1000] * 6  # 1000 ‰ is the joint's tau_max by default
    assert pm[0] < 0 < pm[1]
    back = units.from_per_mille(units.per_mille([1.234] * 6), np.zeros(6))
    assert np.all(np.abs(back - 1.234) <= tau_max / 2000 + 1e-12)  # half a ‰ at most


def test_out_of_range_values_raise(units: DriveUnits) -> None:
    with pytest.raises(SafetyLimitError, match=r"q\[1\].*INT32"):
        units.counts([1e5, 0, 0, 0, 0, 0])
    with pytest.raises(SafetyLimitError, match="INT16"):
        units.per_mille([1e6, 0, 0, 0, 0, 0])


@pytest.mark.parametrize(("axes", "fragment"), [
    ([{"cpr": 4096}] + [{}] * 5, r"axes\[1\]\.cpr: unknown key"),
    ([{"gear_ratio": 0}] + [{}] * 5, r"axes\[1\]\.gear_ratio = 0"),
    ([{}] * 2 + [{"rated_torque": -1.0}] + [{}] * 3, r"axes\[3\]\.rated_torque = -1\.0"),
    ([{"counts_per_metre": 1e6}] + [{}] * 5, "only for a prismatic joint"),
    ([{"counts_per_rev": 2.0**40}] + [{}] * 5, "does not fit INT32"),
    ([{}] * 5, "expected 6 tables"),
])
def test_bad_axis_configuration(axes: list[dict[str, float]], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        axis_scalings(load_robot_spec("puma560"), axes)


def test_worst_case_frame_lengths() -> None:
    # Davis et al. 2007: 8 data bytes = 135 bit times (11-bit id), 160 (29-bit); SYNC = 55
    assert frame_bits(8) == (135, 0)
    assert frame_bits(8, extended=True) == (160, 0)
    assert frame_bits(0) == (55, 0)
    nominal, data = frame_bits(64, fd=True)
    assert nominal < 40 and data > 8 * 64  # only arbitration and the tail are nominal


def test_six_axes_at_one_megabit_top_out_near_600_hz(caplog: pytest.LogCaptureFixture) -> None:
    layout = cia402_layout(6, rpdo_bytes=8, tpdo_bytes=8)
    r = bus_load(layout, 500.0, bitrate=1_000_000)
    assert r.cycle_time == pytest.approx((13 * 135 - 80) * 1e-6)  # SYNC 55 + 12 x 135 bits
    assert 590 < r.max_rate_hz < 600 and r.fits
    with caplog.at_level(logging.WARNING, logger="armcosim.can.busload"):
        too_fast = check_bus_load(layout, 1000.0, bitrate=1_000_000)
    assert not too_fast.fits and "cannot run at 1000 Hz" in caplog.text
    # CAN FD with a 5 Mbit/s data phase carries the same layout well beyond 1 kHz
    assert bus_load(layout, 1000.0, bitrate=1_000_000, data_bitrate=5_000_000, fd=True).fits
    # a heartbeat of every node at 100 Hz costs 6 x 65 bits x 100 /s = 3.9 %
    hb = bus_load(cia402_layout(6, heartbeat_period=0.01), 100.0, bitrate=1_000_000)
    assert hb.background_load == pytest.approx(0.039)


def test_bus_load_rejects_nonsense() -> None:
    with pytest.raises(ConfigError, match="bitrate"):
        bus_load(cia402_layout(), 100.0, bitrate=0)
    with pytest.raises(ConfigError, match="data_bytes"):
        frame_bits(9)


def test_shipped_eds_is_the_rendered_table() -> None:
    assert eds_path().read_text() == render_eds()


def test_statusword_decoding_round_trips() -> None:
    for state, sw in c.STATUSWORD_OF.items():
        assert c.decode_statusword(sw) is state
    S = c.State
    assert c.next_state(S.SWITCH_ON_DISABLED, c.CW_SHUTDOWN, 0, 6) is S.READY_TO_SWITCH_ON
    assert c.next_state(S.OPERATION_ENABLED, c.CW_QUICK_STOP, 0xF, 6) is S.QUICK_STOP_ACTIVE
    assert c.next_state(S.FAULT, c.CW_FAULT_RESET, 0x80, 6) is S.FAULT  # needs a rising edge
    assert c.next_state(S.FAULT, c.CW_FAULT_RESET, 0, 6) is S.SWITCH_ON_DISABLED
