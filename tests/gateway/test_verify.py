"""``armcosim verify``: the table says what it checks, errors go to stderr."""

from __future__ import annotations

import numpy as np
import pytest

from armcosim.gateway.cli import main
from armcosim.gateway.commands.verify import Check
from armcosim.models.arm import load_robot


@pytest.fixture
def no_builds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Skip building all 8 arm types (minutes on a fresh checkout): the table is the subject."""
    monkeypatch.setattr("armcosim.models.codegen.build_all", lambda: {})


def _row(out: str, name: str) -> list[str]:
    line = next(line for line in out.splitlines() if line.startswith(name))
    return line[len(name):].split()


def test_positive_definite_row_shows_the_minimum_eigenvalue(
        no_builds: None, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "--samples", "20", "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert ["check", "worst", "required", "ok"] in [line.split() for line in out.splitlines()]
    worst, op, bound, ok = _row(out, "M positive definite (min eig)")
    assert (op, bound, ok) == (">", "0", "yes")
    # the value is the real smallest eigenvalue over the states, not minus it
    arm = load_robot("puma560")
    rng = np.random.default_rng(3)
    q = rng.uniform(arm.spec.qlim[:, 0], arm.spec.qlim[:, 1], (20, 6))
    expected = np.linalg.eigvalsh(arm.inertia(q)).min()
    assert expected > 0 and float(worst) == pytest.approx(expected, rel=1e-2)
    # the error rows keep "<= bound"
    assert _row(out, "M symmetric")[1:] == ["<=", "1e-12", "yes"]


def test_check_rows_agree_with_their_verdict() -> None:
    assert Check("M positive definite (min eig)", 0.171, ">", 0.0).ok
    bad = Check("M positive definite (min eig)", -0.171, ">", 0.0)
    assert not bad.ok and bad.row().split()[-3:] == [">", "0", "NO"]
    assert Check("M symmetric", 0.0, "<=", 1e-12).ok
    assert not Check("M symmetric", 2e-12, "<=", 1e-12).ok


@pytest.mark.parametrize("samples", ["0", "-3"])
def test_bad_samples_is_a_usage_error_on_stderr(
        samples: str, no_builds: None, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["verify", "--samples", samples]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert f"--samples = {samples}: expected an integer >= 1" in captured.err


def test_bad_robot_fails_before_the_builds(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def build_all() -> dict[str, float]:
        raise AssertionError("built before the robot file was checked")

    monkeypatch.setattr("armcosim.models.codegen.build_all", build_all)
    assert main(["verify", "--robot", "nosuchbot", "--samples", "1"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "nosuchbot" in captured.err
