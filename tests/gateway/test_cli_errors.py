"""Every command's usage errors: exit 2, nothing on stdout, one message on stderr.

The message names the option (or key or file), the value and what was expected.
Each case fails before any build, run or server start, so the whole file is fast.
"""

from __future__ import annotations

import pytest

from armcosim.gateway.cli import main

CASES = [
    (["verify", "--samples", "0"], "--samples = 0: expected an integer >= 1"),
    (["busload", "--rate", "0"], "rate_hz = 0.0: expected a finite number > 0"),
    (["busload", "--tpdo-bytes", "99"], "data_bytes = 99: expected 0..8"),
    (["trajectory", "--from", "0,0,0,0,0,0", "--to", "1,1,1,1,1,1", "--duration", "1",
      "--rate", "0"], "rate_hz = 0.0: expected a finite value > 0"),
    (["fk", "puma560", "--q", "0,0,0"], "--q = '0,0,0': expected 6 numbers, got 3"),
    (["sweep", "--config", "nonexistent.toml", "--workers", "0"], "--workers 0: expected"),
    (["monitor", "--demo", "--priority", "5"], "--priority 5: needs --sched"),
    (["simulate", "puma560", "--step", "0"], "--step"),
    (["run", "--config", "nonexistent.toml"], "nonexistent.toml: cannot read"),
    (["report", "nonexistent-run"], "nonexistent-run: no such run directory"),
    (["demo", "--backend", "nope"], "'nope'"),
    (["check", "nosuchbot"], "nosuchbot"),
]


@pytest.mark.parametrize(("argv", "fragment"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_usage_error_goes_to_stderr(argv: list[str], fragment: str,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert fragment in captured.err, captured.err
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("value", ["-1", "2", "nan", "soon"])
def test_a_bad_cpu_latency_is_argparses_usage_error(value: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:  # argparse's own exit, before the bus opens
        main(["drive-sim", "--cpu-latency", value])
    assert stop.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert (f"argument --cpu-latency: {value!r}: expected a wake-up latency in s (0..1; 0: "
            "idle CPUs poll) or off") in captured.err, captured.err
