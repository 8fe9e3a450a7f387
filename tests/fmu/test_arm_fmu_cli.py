"""``armcosim build`` and ``armcosim simulate``: outputs, caching, and every usage error.

The puma560 FMUs come from the product's cache (``build/fmu``), so after the first
build these tests cost a few short simulations.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from armcosim.gateway.cli import main
from armcosim.models.fmu_build import ensure_fmu, fmu_path
from armcosim.models.fmu_package import FmuBuildError
from armcosim.models.robot import load_robot_spec

Q = [f"q[{j}]" for j in range(1, 7)]


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with path.open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


@pytest.fixture(scope="module")
def puma_fmus() -> dict[int, Path]:
    return {v: ensure_fmu("puma560", fmi_version=v) for v in (2, 3)}


def test_build_writes_both_versions_and_then_reuses_them(
    puma_fmus: dict[int, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["build", "--robot", "puma560", "--fmi", "both", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [(r["fmi"], r["built"]) for r in report["fmus"]] == [(2, False), (3, False)]
    assert {r["path"] for r in report["fmus"]} == {str(p) for p in puma_fmus.values()}
    assert report["seconds"] < 10.0  # cached: hashing only
    assert main(["build", "--robot", "puma560", "--fmi", "3"]) == 0
    out = capsys.readouterr().out
    assert f"{puma_fmus[3]}  (puma560, RRR, FMI 3: up to date" in out
    assert "1 FMU(s), 0 built" in out


def test_build_of_an_unknown_robot_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["build", "--robot", "no_such_robot"]) == 2
    assert "no_such_robot" in capsys.readouterr().err


def test_simulate_co_simulation_to_csv(puma_fmus: dict[int, Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cs.csv"
    assert main(["simulate", "puma560", "--stop-time", "0.2", "--step", "0.01",
                 "--param", "B[1]=0", "--param", "q0[2]=0.3", "--output", str(out)]) == 0
    assert f"-> {out}" in capsys.readouterr().out
    data = read_csv(out)
    assert len(data["time"]) == 21 and data["time"][-1] == pytest.approx(0.2)
    assert {*Q, "qdd[1]", "x_tool[1]", "quat_tool[4]", "rpy_tool[3]"} <= set(data)
    direct = simulate_fmu(str(puma_fmus[3]), stop_time=0.2, output_interval=0.01,
                          start_values={"B[1]": 0.0, "q0[2]": 0.3}, output=Q)
    for name in Q:
        np.testing.assert_array_equal(data[name], direct[name])
    assert data["q[2]"][0] == 0.3


def test_simulate_model_exchange_to_parquet_agrees(puma_fmus: dict[int, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    import pyarrow.parquet as pq

    cs, me = tmp_path / "cs.csv", tmp_path / "me.parquet"
    common = ["--stop-time", "0.3", "--step", "0.01", "--param", "q0[2]=0.3"]
    assert main(["simulate", str(puma_fmus[2]), *common, "--output", str(cs),
                 "--param", "h_internal=1e-4"]) == 0
    assert main(["simulate", "puma560", "--fmi", "2", "--interface", "me", "--tolerance",
                 "1e-10", *common, "--output", str(me)]) == 0
    assert "ModelExchange, FMI 2.0" in capsys.readouterr().out
    a, b = read_csv(cs), pq.read_table(me).to_pydict()
    assert np.abs(np.asarray(b["q[2]"]) - 0.3).max() > 1e-3  # it moved
    for name in Q:
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=1e-7)


def test_simulate_with_an_input_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    signals = tmp_path / "tau.csv"
    signals.write_text("time,tau[2],tau[3]\n0,0,0\n0.1,0,0\n0.1,40,-5\n0.3,40,-5\n",
                       encoding="utf-8")
    free, driven = tmp_path / "free.csv", tmp_path / "driven.csv"
    assert main(["simulate", "puma560", "--stop-time", "0.3", "--step", "0.01",
                 "--output", str(free)]) == 0
    assert main(["simulate", "puma560", "--stop-time", "0.3", "--step", "0.01",
                 "--input", str(signals), "--output", str(driven)]) == 0
    a, b = read_csv(free), read_csv(driven)
    before = a["time"] <= 0.1 + 1e-12
    np.testing.assert_array_equal(a["q[2]"][before], b["q[2]"][before])
    assert b["q[2]"][-1] - a["q[2]"][-1] > 1e-3  # the torque step on joint 2 moved it


@pytest.mark.parametrize(("argv", "expected"), [
    (["--param", "nonsense=1"], "--param 'nonsense=1': the FMU has no variable 'nonsense'"),
    (["--param", "m[2]=abc"], "--param 'm[2]=abc': 'abc' is not a number"),
    (["--param", "m[2]"], "--param 'm[2]': expected NAME=VALUE"),
    (["--param", "q[1]=0"], "--param 'q[1]=0': q[1] is output, not a parameter or input"),
    (["--param", "m[2]=inf"], "--param 'm[2]=inf': expected a finite number"),
    (["--param", "m[2]=-1"], "--param 'm[2]=-1': m[2] must be in [0, inf] kg"),
    (["--param", "theta[1]=0.1"], "--param 'theta[1]=0.1': theta[1] is local, not a "
                                   "parameter or input"),
    (["--stop-time", "-1"], "--stop-time -1.0: expected a finite number > 0"),
    (["--step", "0"], "--step 0.0: expected a finite number > 0"),
    (["--step", "5"], "--step 5.0: longer than the simulation (1.0 s)"),
    (["--output", "out.txt"], "--output 'out.txt': expected a .csv or .parquet file"),
    (["--input", "missing.csv"], "--input 'missing.csv': cannot read it"),
])
def test_simulate_usage_errors_name_the_option(
    puma_fmus: dict[int, Path], argv: list[str], expected: str,
    capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "puma560", *argv]) == 2
    assert expected in capsys.readouterr().err


@pytest.mark.parametrize(("content", "expected"), [
    ("t,tau[1]\n0,1\n", "no 'time' column"),
    ("time,tau[9]\n0,1\n", "column 'tau[9]' is not an input of the FMU"),
    ("time,m[1]\n0,1\n", "column 'm[1]' is not an input of the FMU"),
    ("time,tau[1]\n0,1\n0.1\n", "line 3 has 1 values, expected 2"),
    ("time,tau[1]\n0.2,1\n0.1,1\n", "the time column must not decrease"),
    ("time,tau[1]\n0,x\n", "line 2: could not convert"),
])
def test_simulate_rejects_bad_input_files(puma_fmus: dict[int, Path], tmp_path: Path,
                                          content: str, expected: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "in.csv"
    path.write_text(content, encoding="utf-8")
    assert main(["simulate", "puma560", "--input", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"--input {str(path)!r}" in err and expected in err


def test_simulate_missing_fmu_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "nowhere/arm.fmu"]) == 2
    assert "ROBOT|FMU = 'nowhere/arm.fmu': no such FMU" in capsys.readouterr().err


def test_simulate_reports_the_fmus_refusal(puma_fmus: dict[int, Path],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "puma560", "--param", "qlim_lo[2]=10"]) == 1
    err = capsys.readouterr().err
    assert "[Error] fmu_model_parameters_changed: qlim_lo[2] = 10 rad must be less than " \
           "qlim_hi[2]" in err
    assert "puma560.fmu failed" in err


@pytest.mark.parametrize("version", [2, 3])
def test_a_run_that_stops_early_fails_in_both_fmi_versions(
        puma_fmus: dict[int, Path], version: int, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    # The first RK4 step overflows and is discarded. FMPy ends an FMI 2 run there without
    # an exception; the run still did not reach its stop time, so it must fail.
    out = tmp_path / "x.csv"
    code = main(["simulate", "puma560", "--fmi", str(version), "--stop-time", "0.5",
                 "--param", "tau[2]=1e300", "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "(not finite); the step is not taken" in err
    if version == 2:
        assert "stopped at t = 0 s, before the stop time 0.5 s: [Discard] " \
               "fmu_model_do_step: the RK4 step from t = 0" in err
        assert f"the result up to then is in {out}" in err and out.is_file()
    else:
        assert "fmi3DoStep failed with status 2 (discard)" in err


def test_an_fmu_that_cannot_run_its_reference_is_not_built(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # puma560 with every mass and motor inertia 1e-300: finite, but free motion blows up
    # within 0.1 s. The robot file is refused by the loader since issue 17 (absurd mass,
    # exit 2); a spec built in code skips that check, and the FMU's reference run must
    # still stop it, in both FMI versions.
    text = (Path(__file__).parents[2] / "models" / "robots" / "puma560.toml").read_text()
    lines = [("m = 1e-300" if ln.startswith("m = ") else
              "Jm = 1e-300" if ln.startswith("Jm = ") else
              'name = "puma_tiny_masses"' if ln.startswith("name = ") else ln)
             for ln in text.splitlines()]
    robot = tmp_path / "puma_tiny_masses.toml"
    robot.write_text("\n".join(lines) + "\n")
    assert main(["build", "--robot", str(robot), "--fmi", "3"]) == 2
    assert "error: joint[2].m = 1e-300: expected a link mass of 0 or from" in \
        capsys.readouterr().err
    spec = replace(load_robot_spec("puma560"), name="puma_tiny_masses", path="")
    spec = replace(spec, joints=tuple(replace(j, m=1e-300, Jm=1e-300) for j in spec.joints))
    for version in (2, 3):
        with pytest.raises(FmuBuildError) as info:
            ensure_fmu(spec, fmi_version=version)
        err = str(info.value)
        assert "(not finite); the step is not taken" in err, err
        if version == 2:
            assert "the FMU of puma_tiny_masses (fmi2) stopped at t = " in err
        assert not fmu_path(spec, version).exists()


def test_an_fmu_of_another_robot_is_refused_before_the_run(puma_fmus: dict[int, Path]) -> None:
    from armcosim.gateway.backends import open_backend
    from armcosim.gateway.errors import BackendInitError

    other = ensure_fmu("example_prp", fmi_version=3)  # a PRP arm
    spec = load_robot_spec("puma560")
    with pytest.raises(BackendInitError) as info:
        open_backend("fmu", spec=spec, period=1e-3, fmu=other)
    message = str(info.value)
    assert f"backend_options.fmu = {str(other)!r} was built for robot 'example_prp', the " \
           "run's robot is 'puma560' (RRR)" in message
    assert "armcosim build --robot puma560" in message
    # its own FMU, and its own FMU with a parameter changed on purpose, are accepted
    open_backend("fmu", spec=spec, period=1e-3, fmu=puma_fmus[3]).shutdown()
    open_backend("fmu", spec=spec, period=1e-3, fmu=puma_fmus[3],
                 parameters={"m[6]": 2.5}).shutdown()


def test_an_fmi2_fmu_opened_after_a_simulation_can_still_log(tmp_path: Path) -> None:
    # FMPy keeps one process-wide FMI 2 logger proxy: after simulate_fmu(logger=...) it
    # pointed at a freed callback, and the next FMI 2 FMU crashed the process (SIGSEGV)
    # at its first message. armcosim simulate and build restore FMPy's default logger.
    script = tmp_path / "after.py"
    script.write_text(textwrap.dedent(f"""
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from armcosim.gateway.cli import main
        from armcosim.models.fmu_build import ensure_fmu

        path = str(ensure_fmu("puma560", fmi_version=2))
        assert main(["simulate", path, "--stop-time", "0.01",
                     "--output", {str(tmp_path / "r.csv")!r}]) == 0
        md = read_model_description(path)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                        modelIdentifier=md.coSimulation.modelIdentifier)
        fmu.instantiate(loggingOn=True)  # FMPy's default callbacks
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        try:
            fmu.doStep(currentCommunicationPoint=-1.0, communicationStepSize=1e-3)
        except Exception as err:  # the FMU refuses, and says why through the logger
            print("refused:", type(err).__name__)
        print("alive")
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert "refused: FMICallException" in out.stdout and "alive" in out.stdout
    assert "currentCommunicationPoint = -1, expected 0" in out.stdout
