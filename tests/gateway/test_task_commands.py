"""The paper's task commands (Table III) through the real CLI entry point."""

from __future__ import annotations

import json
import re
import shlex

import numpy as np
import pytest

from armcosim.gateway.cli import main
from armcosim.models.arm import load_robot
from tests.gateway.cliutil import cli
from tests.reference import numpy_ref


def test_fk_json_matches_reference() -> None:
    q = [0.1, -0.4, 0.3, 0.2, 0.5, -0.6]
    res = cli("fk", "puma560", "--q", ",".join(map(str, q)), "--json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    spec = load_robot("puma560").spec
    np.testing.assert_allclose(out["T"], numpy_ref.fkine(spec, np.array(q)), atol=1e-12)
    np.testing.assert_allclose(out["wrist_centre"], numpy_ref.wrist_centre(spec, np.array(q)),
                               atol=1e-12)


def test_fk_degrees() -> None:
    a = json.loads(cli("fk", "puma560", "--q", "0 90 0 0 0 0", "--deg", "--json").stdout)
    b = json.loads(cli("fk", "puma560", "--q", f"0 {np.pi / 2} 0 0 0 0", "--json").stdout)
    np.testing.assert_allclose(a["T"], b["T"], atol=1e-12)


def test_velocity_and_inverse_round_trip() -> None:
    q, qd = "0.1 -0.4 0.3 0.2 0.5 -0.6", "0.3 0.2 -0.1 0.4 0.5 0.6"
    v = json.loads(cli("velocity", "puma560", "--q", q, "--qd", qd, "--json").stdout)
    xd = " ".join(str(x) for x in v["v"] + v["omega"])
    back = json.loads(cli("inverse-velocity", "puma560", "--q", q, "--xd", xd, "--json").stdout)
    np.testing.assert_allclose(back["qd"], [float(x) for x in qd.split()], atol=1e-9)
    assert back["damped"] is False


def test_dynamics_forward_and_inverse() -> None:
    q, qd, qdd = "0.1 -0.4 0.3 0.2 0.5 -0.6", "0.3 0.2 -0.1 0.4 0.5 0.6", "1 -1 2 0 0.5 1"
    inv = json.loads(cli("dynamics", "puma560", "--q", q, "--qd", qd, "--qdd", qdd,
                         "--json").stdout)
    tau = " ".join(str(x) for x in inv["tau"])
    fwd = json.loads(cli("dynamics", "puma560", "--q", q, "--qd", qd, "--tau", tau,
                         "--json").stdout)
    np.testing.assert_allclose(fwd["qdd"], [float(x) for x in qdd.split()], atol=1e-9)


def test_trajectory_csv_boundaries() -> None:
    res = cli("trajectory", "--from", "0 0 0 0 0 0", "--to", "1 2 3 4 5 6", "--duration", "2",
              "--rate", "10")
    rows = [r.split(",") for r in res.stdout.strip().splitlines()]
    assert rows[0][0] == "t" and len(rows) == 22
    assert [float(x) for x in rows[-1][1:7]] == [1, 2, 3, 4, 5, 6]


@pytest.mark.parametrize(
    ("args", "fragment"),
    [(["fk", "puma560", "--q", "0,0,0"], "--q = '0,0,0': expected 6 numbers"),
     (["fk", "puma560", "--q", "0,0,0,0,0,x"], "expected numbers"),
     (["fk", "puma560", "--q", "0,0,0,0,0,nan"], "finite"),
     (["fk", "nosuchbot", "--q", "0,0,0,0,0,0"], "nosuchbot"),
     (["velocity", "puma560", "--q", "0 0 0 0 0 0", "--qd", "1"], "--qd"),
     (["trajectory", "--from", "0 0 0 0 0 0", "--to", "1 1 1 1 1 1"], "--duration")],
)
def test_bad_input_exit_2(args: list[str], fragment: str) -> None:
    res = cli(*args)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert fragment in res.stderr and "Traceback" not in res.stderr


def test_ik_returns_the_original_configuration() -> None:
    q = [0.3, -0.5, 0.4, 0.7, 0.6, 0.2]
    fk = json.loads(cli("fk", "puma560", "--q", " ".join(map(str, q)), "--json").stdout)
    pose = " ".join(str(x) for row in fk["T"] for x in row)
    res = cli("ik", "puma560", "--T", pose, "--json")
    assert res.returncode == 0, res.stderr
    sols = np.array(json.loads(res.stdout)["q"])
    assert 1 <= sols.shape[0] <= 8
    assert np.min(np.abs(np.angle(np.exp(1j * (sols - q)))).max(axis=1)) < 1e-8


def test_ik_unreachable_says_why() -> None:
    res = cli("ik", "puma560", "--xyz", "5 0 0")
    assert res.returncode == 1 and "0 solution(s)" in res.stdout and "unreachable" in res.stdout


# ---- negative vectors and --help, in this process through armcosim.gateway.cli.main

TASKS = ("fk", "ik", "velocity", "inverse-velocity", "acceleration", "inverse-acceleration",
         "dynamics", "trajectory")


def _run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 0, (argv, captured.err)
    return captured.out


@pytest.mark.parametrize("argv", [
    ["fk", "puma560", "--q", "-0.5,0,0,0,0,0"],
    ["fk", "puma560", "--q", "-30,0,45,0,-90,0", "--deg"],
    ["velocity", "puma560", "--q", "-0.5,0.1,0,0,0,0", "--qd", "-1,0,0,0,0,-.5"],
    ["inverse-velocity", "puma560", "--q", "-0.5,0.1,0.2,0,0.4,0", "--xd", "-0.1,0,0,0,0,0"],
    ["acceleration", "puma560", "--q", "-0.5,0,0,0,0,0", "--qd", "-0.1,0,0,0,0,0",
     "--qdd", "-1e-1,0,0,0,0,0"],
    ["inverse-acceleration", "puma560", "--q", "-0.5,0.1,0.2,0,0.4,0", "--qd", "-0.1,0,0,0,0,0",
     "--xdd", "-0.1,0,0,0,0,0"],
    ["dynamics", "puma560", "--q", "-0.5,0,0,0,0,0", "--qd", "-0.1,0,0,0,0,0",
     "--tau", "-10,0,0,0,0,0"],
    ["ik", "puma560", "--xyz", "0.5,-0.1,0.2", "--rpy", "-0.1,0.2,0.3"],
    ["trajectory", "--from", "-1,0,0,0,0,0", "--to", "0,-0.5,0,0,0,0", "--duration", "1",
     "--rate", "4"],
])
def test_negative_comma_separated_vector_after_its_option(
        argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    # the same command with the vectors space-separated in one token (always parsed)
    spaced = [a.replace(",", " ") if a[:1] == "-" and "," in a else a for a in argv]
    assert _run(capsys, argv) == _run(capsys, spaced)


def test_negative_joint_vector_gives_the_reference_pose(
        capsys: pytest.CaptureFixture[str]) -> None:
    out = json.loads(_run(capsys, ["fk", "puma560", "--q", "-0.5,0,0,0,0,0", "--json"]))
    spec = load_robot("puma560").spec
    np.testing.assert_allclose(out["T"], numpy_ref.fkine(spec, np.array([-0.5, 0, 0, 0, 0, 0])),
                               atol=1e-12)


def _help(capsys: pytest.CaptureFixture[str], command: str) -> str:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("command", TASKS)
def test_help_says_how_vectors_are_written(command: str,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(capsys, command)
    flat = " ".join(text.split())
    assert "vectors are comma-separated numbers" in flat
    assert "-0.5,0,0,0,0,0" in flat  # a negative first number, shown to work
    vector_options = re.findall(r"(--\w+) [A-Z0-9]+,\.\.\.,[A-Z0-9]+|(--\w+) [A-Z]+,[A-Z]+,", text)
    assert vector_options, text
    for option in {a or b for a, b in vector_options}:
        assert re.search(rf"comma-separated, e\.g\. {option} -?[\d.]+,", flat), option


def test_ik_help_says_what_rpy_defaults_to(capsys: pytest.CaptureFixture[str]) -> None:
    flat = " ".join(_help(capsys, "ik").split())
    assert "default 0,0,0: the tool axes parallel to the world axes" in flat


@pytest.mark.parametrize("command", TASKS)
def test_help_examples_run(command: str, capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(capsys, command)
    examples = text.split("examples:\n", 1)[1].replace("\\\n", " ")
    lines = [line for line in examples.splitlines() if line.strip()]
    assert lines
    for line in lines:
        argv = shlex.split(line, comments=True)
        assert argv[:2] == ["armcosim", command]
        _run(capsys, argv[1:])
