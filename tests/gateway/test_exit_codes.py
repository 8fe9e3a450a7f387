"""Exit codes as the README says, for every subcommand; outputs checked before any work.

2: usage or input error (a missing or unreadable FMU, an unwritable output included),
1: a failed run, 130: an interrupt (a real SIGINT sent to the command's process).
None of them prints a traceback.
"""

from __future__ import annotations

import copy
import os
import signal
import subprocess
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import pytest

from armcosim.gateway.cli import COMMANDS, main
from tests.gateway.cliutil import assert_refused, cli
from tests.gateway.cliutil import write_toml as _write

NOT_A_DIR = "/proc/armcosim-x"  # nothing, not even root, creates a directory there

#: every subcommand with an input error (exit 2)
INPUT_ERRORS: dict[str, list[str]] = {
    "check": ["check", "nosuchbot"],
    "import": ["import", "urdf", "/nonexistent/robot.urdf", "-o", "/nonexistent/robot.toml"],
    "export": ["export", "urdf", "nosuchbot", "-o", "/nonexistent/robot.urdf"],
    "build": ["build", "--robot", "nosuchbot"],
    "simulate": ["simulate", "nosuchbot"],
    "verify": ["verify", "--robot", "nosuchbot"],
    "report": ["report", "/nonexistent/run"],
    "run": ["run", "--config", "/nonexistent/run.toml"],
    "demo": ["demo", "--backend", "teleport"],
    "drive-sim": ["drive-sim", "nosuchbot"],
    "busload": ["busload", "--rate", "-5"],
    "sweep": ["sweep", "--config", "/nonexistent/sweep.toml"],
    "monitor": ["monitor", "--config", "/nonexistent/run.toml"],
    "fk": ["fk", "puma560", "--q", "0,0,0"],
    "ik": ["ik", "puma560", "--xyz", "0,0"],
    "velocity": ["velocity", "puma560", "--q", "nan,0,0,0,0,0", "--qd", "0,0,0,0,0,0"],
    "inverse-velocity": ["inverse-velocity", "puma560", "--q", "0,0,0,0,0,0", "--xd", "1,2"],
    "acceleration": ["acceleration", "puma560", "--q", "0,0,0,0,0,0", "--qd", "0,0,0,0,0,0",
                     "--qdd", "inf,0,0,0,0,0"],
    "inverse-acceleration": ["inverse-acceleration", "puma560", "--q", "0,0,0,0,0,0",
                             "--qd", "0,0,0,0,0,0", "--xdd", "0"],
    "dynamics": ["dynamics", "puma560", "--q", "0,0,0,0,0,0", "--qd", "0,0,0,0,0,0",
                 "--tau", "0,0"],
    "trajectory": ["trajectory", "--from", "0,0,0,0,0,0", "--to", "0,0,0,0,0,0",
                   "--duration", "-1"],
    "menu": ["menu", "--robot", "nosuchbot"],
}


def _refused_once(res: subprocess.CompletedProcess[str], *fragments: str) -> None:
    assert_refused(res, *fragments, one_line=True)


def test_every_subcommand_is_walked() -> None:
    assert set(INPUT_ERRORS) == set(COMMANDS)


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exit_:  # argparse's usage errors
        assert isinstance(exit_.code, int)
        return exit_.code


@pytest.mark.parametrize("command", sorted(INPUT_ERRORS))
def test_an_input_error_exits_2(command: str, capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", open(os.devnull))  # noqa: SIM115 (the menu reads it)
    assert _code(INPUT_ERRORS[command]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip(), err


def _demo_run(**changes: Any) -> dict[str, Any]:
    text = resources.files("armcosim.gateway.configs").joinpath("demo_pid.toml").read_text()
    data = tomllib.loads(text)
    data.pop("backend_options")
    data.pop("output", None)
    data["backend"] = "sim"
    data["trajectory"]["durations"] = [0.1] * (len(data["trajectory"]["points"]) - 1)
    data["settle"] = 0.0
    data.update(copy.deepcopy(changes))
    return data


# ---------------------------------------------------------------- FMUs


def test_a_missing_or_unreadable_fmu_exits_2_in_run_and_simulate(tmp_path: Path) -> None:
    _refused_once(cli("simulate", str(tmp_path / "none.fmu")), "none.fmu")
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"PK\x03\x04 but not a zip archive")
    _refused_once(cli("simulate", str(bad)), "bad.fmu")
    data = _demo_run(backend="fmu", backend_options={"fmu": str(bad)})
    _refused_once(cli("run", "--config", str(_write(tmp_path / "run.toml", data))), "bad.fmu")


# ---------------------------------------------------------------- outputs


@pytest.mark.parametrize("where", ["file", "proc"])
def test_unwritable_outputs_are_refused_before_any_work(tmp_path: Path, where: str) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    bad = str(blocker / "out") if where == "file" else NOT_A_DIR
    run_toml = _write(tmp_path / "run.toml", _demo_run(duration=600.0))  # 10 min if it ran
    t0 = time.monotonic()
    _refused_once(cli("run", "--config", str(run_toml), "--out", bad), bad)
    data = _demo_run(output={"dir": bad})
    _refused_once(cli("run", "--config", str(_write(tmp_path / "run2.toml", data))),
             "output directory", bad)
    _refused_once(cli("demo", "--backend", "sim", "--out", bad), "--out", bad)
    _refused_once(cli("simulate", "puma560", "--stop-time", "1000", "--output", f"{bad}/r.csv"),
             "--output", bad)
    _refused_once(cli("report", str(tmp_path), "--output", f"{bad}/r.html"), "--output", bad)
    assert time.monotonic() - t0 < 120  # nothing ran


def test_a_sweep_with_an_unwritable_output_is_refused_before_any_run(tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('name = "s"\nbase = "demo_pid"\nunset = ["backend_options"]\n'
                     '[override]\nbackend = "sim"\n[sampling]\nmethod = "grid"\n'
                     '[parameters]\n"controller.kp" = {values = [100.0, 200.0]}\n')
    _refused_once(cli("sweep", "--config", str(sweep), "--serial", "--out", NOT_A_DIR), NOT_A_DIR)


def test_a_failed_run_exits_1(tmp_path: Path) -> None:
    data = _demo_run(limits={"tracking_error_max": 1e-9})  # stopped under control at once
    res = cli("run", "--config", str(_write(tmp_path / "run.toml", data)),
              "--out", str(tmp_path / "out"))
    assert res.returncode == 1, res.stderr
    assert "stopped" in res.stdout and "Traceback" not in res.stderr


# ---------------------------------------------------------------- interrupts

#: runs the CLI in a child that sends itself a real SIGINT at servo step 300 of its first
#: run (deterministic: in the middle of the loop, whatever the machine's speed)
SELF_SIGINT = """
import os, signal, sys
from armcosim.gateway.backends.sim import SimBackend
advance = SimBackend.advance
def advance_and_interrupt(self):
    advance(self)
    if self.k == 300:
        os.kill(os.getpid(), signal.SIGINT)
SimBackend.advance = advance_and_interrupt
from armcosim.gateway.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _interrupted(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", SELF_SIGINT, *args], capture_output=True,
                          text=True, timeout=300, check=False)


def test_ctrl_c_in_run_keeps_the_recording_marked_interrupted(tmp_path: Path) -> None:
    from armcosim.gateway.record import read_run

    data = _demo_run(duration=60.0)
    data["trajectory"]["durations"] = [1.0] * len(data["trajectory"]["durations"])
    res = _interrupted("run", "--config", str(_write(tmp_path / "run.toml", data)),
                       "--out", str(tmp_path / "out"))
    assert res.returncode == 130, res.stderr
    assert "Traceback" not in res.stderr
    # one line about it (the others are the run's own torque-clip warnings)
    lines = [ln for ln in res.stderr.splitlines() if "interrupt" in ln]
    assert len(lines) == 1 and "interrupted at t = 0.299 s" in lines[0], res.stderr
    cols, events, meta = read_run(tmp_path / "out")
    # steps 0..299 recorded; the interrupt came in step 299's advance
    assert meta["status"] == "interrupted" and len(cols["t"]) == 300
    assert meta["reason"] == "interrupted (Ctrl-C)"
    assert [e["kind"] for e in events][-1] == "interrupt"


def test_ctrl_c_in_the_demo_stops_the_whole_command(tmp_path: Path) -> None:
    res = _interrupted("demo", "--backend", "sim", "--out", str(tmp_path))
    assert res.returncode == 130, res.stderr
    assert "Traceback" not in res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "interrupt" in ln]
    assert len(lines) == 1 and "during the computed_torque run" in lines[0], res.stderr
    root = tmp_path / "sim"
    assert (root / "computed_torque" / "run.json").is_file()  # kept, marked interrupted
    assert not (root / "pid" / "run.json").exists()  # the second run never started
    assert not (root / "report.html").exists()  # no report that looks complete
    assert res.stdout == ""


def test_ctrl_c_in_a_dask_sweep_prints_one_line_and_no_worker_traceback(
        tmp_path: Path) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        'name = "s"\nbase = "demo_pid"\nunset = ["backend_options"]\n'
        '[override]\nbackend = "sim"\nrates = {servo_hz = 500.0, path_hz = 100.0}\n'
        'trajectory = {points = [[0,0,0,0,0,0],[0.3,-0.2,0.2,0.3,-0.2,0.3]], '
        'durations = [1.0]}\n'
        '[sampling]\nmethod = "monte_carlo"\nn = 60\nseed = 3\n'
        '[parameters]\n"plant.m[6]" = {low = 0.0, high = 3.0}\n'
        f'[output]\ndir = "{tmp_path / "out"}"\n')
    journal = tmp_path / "out" / "journal.jsonl"
    # a new session: SIGINT goes to the whole process group, as a terminal's Ctrl-C does
    proc = subprocess.Popen([sys.executable, "-m", "armcosim.gateway", "sweep", "--config",
                             str(sweep), "--workers", "2", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate(timeout=10)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [
        f"armcosim sweep: interrupted; the finished runs are kept in {journal}: run the same "
        "command to resume"], err


def test_ctrl_c_ends_drive_sim_with_its_summary_and_130() -> None:
    proc = subprocess.Popen([sys.executable, "-m", "armcosim.gateway", "drive-sim", "puma560",
                             "-i", "virtual", "-c", "armcosim-exit-codes"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        assert "Ctrl-C stops" in line, line
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    assert proc.returncode == 130, err
    assert "SYNCs" in out and "Traceback" not in err


def test_local_workers_drop_only_the_heartbeat_failure_of_a_gone_scheduler() -> None:
    import inspect
    import logging

    import distributed.worker

    from armcosim.gateway.interrupts import _SchedulerGone

    text = "Failed to communicate with scheduler during heartbeat."
    assert f'logger.exception("{text}")' in inspect.getsource(distributed.worker)  # Dask's own
    gone = _SchedulerGone()

    def record(msg: str) -> logging.LogRecord:
        return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg, None,
                                 None)

    assert not gone.filter(record(text))
    assert gone.filter(record("Compute Failed"))
    assert gone.filter(record("Worker stream died during communication"))
