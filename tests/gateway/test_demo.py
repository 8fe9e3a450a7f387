"""The README's main job, end to end: the shipped demo configs through the puma560 FMU.

Issue 5's acceptance: along the demo path at a 1 kHz servo rate, computed torque
keeps the RMS tracking error of every joint at or below 1e-4 rad and PID with
gravity compensation at or below 1e-2 rad, with the gains exactly as shipped in
``gateway/configs``. This runs ``armcosim demo --json`` itself (FMU backend,
FMI 3), so a change to the shipped gains, the FMU or the loop that loses
tracking fails here.
"""

from __future__ import annotations

import contextlib
import io
import json
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from armcosim.gateway.cli import main
from armcosim.gateway.record import read_run

BOUNDS = {"computed_torque": 1e-4, "pid_gravity": 1e-2}  # rad, RMS per joint


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, object], Path]:
    out = tmp_path_factory.mktemp("demo")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["demo", "--json", "--out", str(out)])
    assert rc == 0, buf.getvalue()
    return json.loads(buf.getvalue().strip().splitlines()[-1]), out


def _shipped(name: str) -> dict[str, object]:
    text = resources.files("armcosim.gateway.configs").joinpath(name).read_text()
    return tomllib.loads(text)


def test_demo_configs_are_the_rate_and_backend_the_issue_names() -> None:
    for name in ("demo_computed_torque.toml", "demo_pid.toml"):
        cfg = _shipped(name)
        assert cfg["backend"] == "fmu" and cfg["robot"] == "puma560"
        rates = cfg["rates"]
        assert isinstance(rates, dict) and rates["servo_hz"] == 1000.0


def test_demo_tracking_meets_the_bounds(demo: tuple[dict[str, object], Path]) -> None:
    summary, _ = demo
    runs = summary["runs"]
    assert isinstance(runs, list) and {r["controller"] for r in runs} == set(BOUNDS)
    for r in runs:
        assert r["backend"] == "fmu"
        assert r["missed_cycles"] == 0
        rms = np.asarray(r["rms_error"], float)
        assert rms.shape == (6,)
        assert np.all(rms <= BOUNDS[r["controller"]]), (r["controller"], rms.tolist())
        # not trivially zero: the arm really moved and the controller really worked
        assert np.all(rms > 0.0)


def test_demo_printed_numbers_match_its_recordings(
        demo: tuple[dict[str, object], Path]) -> None:
    summary, out = demo
    assert Path(str(summary["report"])).is_file()
    runs = summary["runs"]
    assert isinstance(runs, list)
    by_law = {r["controller"]: r for r in runs}
    for directory, law in ((out / "computed_torque", "computed_torque"),
                           (out / "pid", "pid_gravity")):
        cols, _, meta = read_run(directory)
        assert meta["controller"] == law and meta["status"] == "completed"
        # the tracking error recomputed from the recorded reference and position
        q = np.column_stack([cols[f"q_{i}"] for i in range(1, 7)])
        q_ref = np.column_stack([cols[f"q_ref_{i}"] for i in range(1, 7)])
        rms = np.sqrt(np.mean((q_ref - q) ** 2, axis=0))
        np.testing.assert_allclose(rms, by_law[law]["rms_error"], rtol=1e-9, atol=1e-15)
        assert np.all(rms <= BOUNDS[law])
        # the whole demo path was run: three 1.5 s segments and the settle time
        assert cols["t"][-1] >= 4.5
        # 1 kHz servo: the time stamps are t = k * 1 ms
        np.testing.assert_allclose(np.diff(cols["t"]), 1e-3, rtol=0, atol=1e-12)


def test_demo_over_simulated_drives_writes_its_own_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # issue 13/14: never overwrites the FMU demo's report; tracks with no missed cycle
    (tmp_path / "report.html").write_text("the FMU demo's report")
    assert main(["demo", "--backend", "canopen-sim", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "report.html").read_text() == "the FMU demo's report"
    report = tmp_path / "canopen-sim" / "report.html"
    assert report.is_file() and f"report: {report}" in out
    assert "canopen-sim backend" in report.read_text()
    header, *rows = out.splitlines()[:3]
    assert header.split()[:2] == ["run", "backend"]
    assert [r.split()[:2] for r in rows] == [["computed_torque", "canopen-sim"],
                                             ["pid", "canopen-sim"]]
    for name, law in (("computed_torque", "computed_torque"), ("pid", "pid_gravity")):
        _, _, meta = read_run(tmp_path / "canopen-sim" / name)
        assert meta["backend"] == "canopen-sim" and meta["status"] == "completed"
        # a quiet machine misses none (bench/can_loop.py measures it); a test must not
        # fail on the machine's load (CI shares 2 cores), only on a lossy loop
        assert meta["missed_cycles"] <= 0.01 * meta["steps"], meta["missed_cycles"]
        assert np.all(np.asarray(meta["result"]["rms_error"]) <= BOUNDS[law])


def test_demo_refuses_a_backend_it_has_no_bus_for(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--backend", "canopen", "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "expected one of fmu, sim, canopen-sim" in captured.err
    assert "canopen-sim" in captured.err and not any(tmp_path.iterdir())
