"""``armcosim busload``: the verdict in words, a highest rate that fits, the README quote."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from armcosim.gateway.cli import main

README = Path(__file__).resolve().parents[2] / "README.md"


def _busload(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["busload", *args])
    captured = capsys.readouterr()
    assert captured.err == ""
    return code, captured.out.strip().splitlines()[-1]


def test_a_layout_that_does_not_fit_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    code, last = _busload(capsys, "--rate", "1000", "--mode", "cst")
    assert code == 1
    assert last == "does not fit: 134.4 % of 1 Mbit/s at 1000 Hz; at most 740 Hz fits"


def test_a_layout_that_fits_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    code, last = _busload(capsys, "--rate", "500", "--mode", "csp", "--bitrate", "500000",
                          "--axes", "3")
    assert code == 0
    assert re.fullmatch(r"fits: \d+\.\d % of 500 kbit/s at 500 Hz; at most \d+ Hz fits", last)


@pytest.mark.parametrize("mode", ["cst", "csv", "csp"])
def test_the_highest_rate_named_fits_and_the_next_does_not(
        mode: str, capsys: pytest.CaptureFixture[str]) -> None:
    _, last = _busload(capsys, "--mode", mode)
    match = re.search(r"at most (\d+) Hz fits$", last)
    assert match, last
    n = int(match.group(1))
    code, at_n = _busload(capsys, "--mode", mode, "--rate", str(n))
    assert code == 0 and at_n.startswith("fits: ")
    code, above = _busload(capsys, "--mode", mode, "--rate", str(n + 1))
    assert code == 1 and above.startswith("does not fit: ")
    # the load shown agrees with the verdict: more than 100 % when it does not fit
    shown = float(above.split()[3])
    assert shown > 100.0, above
    assert main(["busload", "--mode", mode, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["max_fitting_rate_hz"] == n


def test_no_rate_fits_when_the_background_alone_is_too_much(
        capsys: pytest.CaptureFixture[str]) -> None:
    code, last = _busload(capsys, "--heartbeat", "0.0001")
    assert code == 1
    assert last.startswith("does not fit: ") and "no rate fits" in last


def test_readme_quotes_what_the_tool_prints(capsys: pytest.CaptureFixture[str]) -> None:
    quotes = re.findall(r"`armcosim (busload [^`]*)` prints `([^`]*)`", README.read_text())
    assert quotes, "the README quotes no busload output"
    for command, printed in quotes:
        args = shlex.split(command)[1:]
        _, last = _busload(capsys, *args)
        assert last == printed, command
