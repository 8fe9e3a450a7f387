"""The run file's trajectory kinds besides ``multipoint``: ``lspb`` and ``cartesian``.

Parsing (each bad value named with its key, every problem collected), and the gateway's
loop (``armcosim run``) running them. Independent references: the LSPB's closed-form
minimum time (D / vmax + vmax / amax), and geometry for the Cartesian line (the tool's
positions at the path samples lie on the segment from the start pose to the target, the
last one at the target).
"""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.checks import ConfigFileError
from armcosim.gateway.config import RunConfig, parse_run_config
from armcosim.gateway.errors import ConfigError

START = [0.0, 0.4, -0.6, 0.0, 0.5, 0.0]
GOAL = [0.5, -0.4, 0.3, 0.6, -0.5, 0.8]
LSPB = {"kind": "lspb", "points": [[0.0] * 6, GOAL], "vmax": [1.0, 1.0, 1.0, 2.0, 2.0, 2.0],
        "amax": 2.0}
CARTESIAN = {"kind": "cartesian", "points": [START], "durations": [1.5],
             "target": {"xyz": [0.35, 0.1, 0.45], "rpy": [0.3, -0.2, 0.4]}}


def _demo(trajectory: dict[str, Any], **top: Any) -> dict[str, Any]:
    text = resources.files("armcosim.gateway.configs").joinpath("demo_computed_torque.toml")
    data = tomllib.loads(text.read_text())
    data["trajectory"] = copy.deepcopy(trajectory)
    data.update(top)
    return data


def _cfg(trajectory: dict[str, Any], **top: Any) -> RunConfig:
    return parse_run_config(_demo(trajectory, **top))


def _problems(trajectory: dict[str, Any]) -> dict[str, str]:
    with pytest.raises(ConfigFileError) as info:
        _cfg(trajectory)
    return {p.path: f"{p.value}: {p.expected}" for p in info.value.problems}


# --------------------------------------------------------------------------- parse ---


def test_lspb_run_file_is_parsed() -> None:
    cfg = _cfg(LSPB | {"synchronise": True, "durations": [4.0]})
    assert cfg.kind == "lspb" and cfg.points == ((0.0,) * 6, tuple(GOAL))
    assert cfg.vmax == (1.0, 1.0, 1.0, 2.0, 2.0, 2.0) and cfg.amax == (2.0,) * 6
    assert cfg.durations == (4.0,) and cfg.synchronise
    minimum = _cfg(LSPB)
    assert minimum.durations is None  # minimum time


def test_cartesian_run_file_is_parsed_from_xyz_rpy_or_a_matrix() -> None:
    from armcosim.models.robot import rpy_to_matrix

    cfg = _cfg(CARTESIAN)
    assert cfg.kind == "cartesian" and cfg.points == (tuple(START),)
    T = np.array(cfg.target)
    np.testing.assert_array_equal(T[:3, 3], [0.35, 0.1, 0.45])
    np.testing.assert_array_equal(T[:3, :3], rpy_to_matrix([0.3, -0.2, 0.4]))
    same = _cfg(CARTESIAN | {"target": T.tolist()})
    assert same.target == cfg.target


def test_lspb_bad_values_are_all_named_at_once() -> None:
    got = _problems({"kind": "lspb", "points": [[0.0] * 6, GOAL, GOAL],
                     "vmax": [1.0, 0.0, 1.0, 1.0, 1.0, 1.0], "degree": 5,
                     "synchronise": "yes"})
    assert "exactly 2 joint vectors (start and goal)" in got["trajectory.points"]
    assert got["trajectory.vmax[2]"].startswith("0.0: a finite number > 0")
    assert "(missing)" in got["trajectory.amax"]
    assert "degree is for kind 'multipoint'" in got["trajectory.degree"]
    assert "true or false" in got["trajectory.synchronise"]


def test_lspb_duration_shorter_than_the_minimum_time_names_the_joint() -> None:
    # joint 2 (index 1) of the demo goal: D = 0.4 at vmax 1 rad/s, amax 0.5 rad/s²:
    # D < vmax²/amax = 2, a triangle of 2 sqrt(D / amax) s; joint 1: D = 0.5, 2 sqrt(1) = 2 s
    traj = LSPB | {"vmax": 1.0, "amax": [2.0, 0.5, 2.0, 2.0, 2.0, 2.0], "durations": [1.5]}
    got = _problems(traj)
    t_min = 2.0 * math.sqrt(0.4 / 0.5)
    assert list(got) == ["trajectory.durations[1]"]
    assert got["trajectory.durations[1]"].startswith(
        f"1.5: >= {t_min!r} s, the minimum time of joint 2 (distance 0.4")
    assert _cfg(traj | {"durations": [t_min]}).durations == (t_min,)
    # a duration is for synchronised joints only; equal points do not move
    got = _problems(LSPB | {"durations": [3.0], "synchronise": False,
                            "points": [GOAL, GOAL]})
    assert "synchronise = false" in got["trajectory.durations"]
    assert "a goal other than the start" in got["trajectory.points[2]"]


def test_cartesian_bad_values_are_all_named_at_once() -> None:
    skewed = np.eye(4)
    skewed[0, 1] = 1e-4  # a typed matrix a little off: not silently re-orthonormalised
    got = _problems({"kind": "cartesian", "points": [START, START], "target": skewed.tolist(),
                     "vmax": 1.0})
    assert "exactly 1 joint vector" in got["trajectory.points"]
    assert "orthonormal to 1e-09" in got["trajectory.target"]
    assert "(missing)" in got["trajectory.durations"]
    assert "vmax is for kind 'lspb' or 'multipoint'" in got["trajectory.vmax"]
    got = _problems(CARTESIAN | {"target": {"xyz": [0.3, 0.1], "rpy": [0.0, math.inf, 0.0],
                                            "frame": "world"}, "durations": [0.0]})
    assert "a list of 3 numbers in m" in got["trajectory.target.xyz"]
    assert "a finite number" in got["trajectory.target.rpy[2]"]
    assert "unknown key" in got["trajectory.target.frame"]
    assert "> 0" in got["trajectory.durations[1]"]
    last_row = np.eye(4)
    last_row[3, 0] = 1.0
    assert "[0, 0, 0, 1]" in _problems(CARTESIAN | {"target": last_row.tolist()})[
        "trajectory.target[4]"]


def test_unknown_kind_lists_the_kinds() -> None:
    got = _problems({"kind": "spline", "points": [[0.0] * 6, GOAL]})
    assert "'multipoint', 'lspb', 'cartesian'" in got["trajectory.kind"]


# --------------------------------------------------------------------- gateway run ---


def _run(cfg: RunConfig) -> dict[str, Any]:
    """``armcosim run`` of ``cfg``: its recording read back, as (samples, 6) arrays."""
    from armcosim.gateway.experiment import run_experiment
    from armcosim.gateway.record import read_run

    out = run_experiment(cfg, progress=False)
    assert out.result.status == "completed", out.result.reason
    cols, _, meta = read_run(out.directory)
    assert meta["trajectory_kind"] == cfg.kind
    return {name: np.stack([cols[f"{name}_{j}"] for j in range(1, 7)], axis=1)
            for name in ("q", "q_ref", "qd_ref", "e")}


def test_armcosim_run_of_an_lspb(tmp_path: Path) -> None:
    from armcosim.gateway.experiment import make_trajectory

    cfg = _cfg(LSPB | {"vmax": 0.5}, backend="sim", backend_options={},
               output={"dir": str(tmp_path), "format": "csv"})
    traj = make_trajectory(cfg)
    # the slowest joint, 6: D = 0.8 rad >= vmax²/amax = 0.125: D/vmax + vmax/amax
    assert traj.duration == pytest.approx(0.8 / 0.5 + 0.5 / 2.0, rel=1e-15)
    rec = _run(cfg)
    q, q_ref = np.asarray(rec["q"]), np.asarray(rec["q_ref"])
    np.testing.assert_allclose(q_ref[-1], GOAL, rtol=0, atol=1e-12)
    assert np.abs(q[-1] - np.array(GOAL)).max() < 1e-3
    assert np.abs(np.asarray(rec["qd_ref"])).max() <= 0.5 * (1 + 1e-9)


def test_armcosim_run_of_a_cartesian_line_follows_the_line(tmp_path: Path) -> None:
    from armcosim.gateway.experiment import make_path
    from armcosim.models.arm import arm_from_spec

    cfg = _cfg(CARTESIAN, backend="sim", backend_options={},
               output={"dir": str(tmp_path), "format": "csv"})
    arm = arm_from_spec(cfg.robot)
    path = make_path(cfg)
    p0 = arm.fkine(np.array(START))[:3, 3]
    target = np.array(cfg.target)
    p1 = target[:3, 3]
    tool = np.array([arm.fkine(q)[:3, 3] for q in path.q])
    # every path sample's tool position on the segment p0 -> p1, in order
    u = (tool - p0) @ (p1 - p0) / float((p1 - p0) @ (p1 - p0))
    off_line = tool - (p0 + u[:, None] * (p1 - p0))
    assert np.abs(off_line).max() <= 1e-9
    assert np.all(np.diff(u) >= -1e-12) and u[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(arm.fkine(path.q[-1]), target, rtol=0, atol=1e-9)
    np.testing.assert_allclose(path.q[0], START, rtol=0, atol=1e-9)
    rec = _run(cfg)
    assert np.abs(np.asarray(rec["e"])).max() < 0.01  # computed torque tracks it


def test_a_cartesian_line_out_of_reach_is_refused_before_the_run(tmp_path: Path) -> None:
    from armcosim.gateway.experiment import run_experiment

    far = CARTESIAN | {"target": {"xyz": [3.0, 0.0, 0.5], "rpy": [0.0, 0.0, 0.0]}}
    cfg = _cfg(far, backend="sim", backend_options={},
               output={"dir": str(tmp_path / "out"), "format": "csv"})
    with pytest.raises(ConfigError, match="leaves the workspace at s = "):
        run_experiment(cfg, progress=False)
    assert not (tmp_path / "out" / "run.csv").exists()


def test_the_readmes_trajectory_examples_are_valid_run_files() -> None:
    import re

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    blocks = [tomllib.loads(b)["trajectory"]
              for b in re.findall(r"```toml\n(.*?)```", readme, re.S) if "[trajectory]" in b]
    assert {b["kind"] for b in blocks} == {"lspb", "cartesian"}
    for block in blocks:
        assert _cfg(block).kind == block["kind"]
