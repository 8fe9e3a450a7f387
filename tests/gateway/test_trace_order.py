"""CAN traces in time order: a 5 s run at 1 kHz on the virtual bus, read back with
python-can's own ASC and BLF readers, has timestamps that never go backwards.

Paced (SYNC on wall-clock deadlines), so that the gateway's sends and the drives'
answers interleave as on a real bus: before the frames were stamped at the
interface, such a run's ASC trace went back 35 times (up to 5.9 ms) and its BLF
trace 34 times (up to 18.7 ms) on the development machine."""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np
import pytest

from armcosim.gateway.config import parse_run_config
from armcosim.gateway.experiment import run_experiment

READERS = {".asc": can.ASCReader, ".blf": can.BLFReader}


@pytest.mark.parametrize("suffix", sorted(READERS))
def test_a_5_s_run_at_1_khz_has_a_monotonic_trace(tmp_path: Path, suffix: str) -> None:
    trace = tmp_path / f"run{suffix}"
    cfg = parse_run_config({
        "robot": "puma560", "backend": "canopen-sim", "duration": 5.0, "settle": 0.0,
        "rates": {"servo_hz": 1000.0, "path_hz": 100.0},
        "trajectory": {"points": [[0.0] * 6, [0.2, -0.2, 0.2, 0.2, -0.2, 0.2]],
                       "durations": [2.0]},
        "controller": {"law": "computed_torque", "kp": 400.0, "kd": 40.0},
        # generous watchdogs: the subject is the trace, and a loaded machine must not
        # end the run early (the drives' SYNC watchdog is armed, at its 0.25 s floor)
        "backend_options": {"trace": str(trace), "heartbeat_period": 0,
                            "master_heartbeat": 0, "pace": True, "watchdog_cycles": 1000,
                            "feedback_timeout": 0.05},
        "limits": {"max_feedback_age": 1000},
    })
    out = run_experiment(cfg, progress=False, output_dir=tmp_path / "run")
    # a loaded machine may miss deadlines and stop the run under control: the trace
    # must be in order whatever happened, so only its length is asked for
    assert out.result.steps > 1000, out.result.reason
    n = out.result.steps
    with READERS[suffix](str(trace)) as reader:
        frames = list(reader)
    t = np.array([m.timestamp for m in frames])
    steps_back = np.diff(t)
    assert (steps_back >= 0).all(), (
        f"{int((steps_back < 0).sum())} steps back, up to {-steps_back.min() * 1e3:.3f} ms")
    # both directions, every cycle: one SYNC (TX) and six TPDOs (RX) per servo step
    syncs = [m for m in frames if m.arbitration_id == 0x80]
    assert len(syncs) >= n - 1 and not any(m.is_rx for m in syncs)
    tpdo1 = [m for m in frames if 0x181 <= m.arbitration_id <= 0x186]
    assert len(tpdo1) >= 6 * (n - 10) and all(m.is_rx for m in tpdo1)
