"""The shipped robot files, the validator, and ``armcosim check`` on malformed files.

Run with ``python -m pytest tests/models/test_robot_files.py -q``.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg

from armcosim.models.errors import RobotFileError
from armcosim.models.robot import (
    ROBOTS_DIR,
    RobotSpec,
    load_robot_spec,
    parse_robot,
    resolve_robot_path,
    robot_names,
    rpy_to_matrix,
)
from tests.reference import numpy_ref

BAD_DIR = Path(__file__).resolve().parent.parent / "robots_bad"
ARM_TYPES = ("RRR", "RRP", "RPR", "PRR", "PPR", "PRP", "RPP", "PPP")
EXAMPLES = tuple(f"example_{t.lower()}" for t in ARM_TYPES)

# Robot name -> arm type.
ARM_TYPE_OF = {"puma560": "RRR", "stanford": "RRP"} | {
    f"example_{t.lower()}": t for t in ARM_TYPES
}

# Robot name -> paths that must warn (and nothing else may). The classic Puma 560
# tensors of links 1 and 3 and the Stanford arm's link 5 violate the triangle
# inequality; the examples are built from boxes and must be clean.
WARNINGS: dict[str, set[str]] = {"puma560": {"joint[1].I", "joint[3].I"},
                                 "stanford": {"joint[5].I"}} | {name: set() for name in EXAMPLES}

# Malformed file (tests/robots_bad/<name>.toml) -> every field path it must report.
BAD_FILES: dict[str, set[str]] = {
    "missing_joint": {"joint"},
    "seven_joints": {"joint"},
    "nan_value": {"joint[2].a"},
    "inf_value": {"joint[4].d"},
    "negative_mass": {"joint[3].m"},
    "non_psd_inertia": {"joint[2].I"},
    "negative_moment": {"joint[6].I"},
    "prismatic_wrist": {"joint[5].type"},
    "wrist_a4_nonzero": {"joint[4].a"},
    "wrist_d5_nonzero": {"joint[5].d"},
    "wrist_alpha4_zero": {"joint[4].alpha"},
    "wrist_alpha_same_sign": {"joint[5].alpha"},
    "wrist_a6_nonzero": {"joint[6].a"},
    "unknown_top_key": {"gravty"},
    "unknown_joint_key": {"joint[2].mass"},
    "string_for_number": {"joint[1].m"},
    "bool_for_number": {"joint[6].G"},
    "prismatic_without_qlim": {"joint[3].qlim"},
    "qlim_reversed": {"joint[2].qlim"},
    "qlim_wrong_length": {"joint[2].qlim"},
    "tc_wrong_signs": {"joint[1].Tc"},
    "zero_gear_ratio": {"joint[4].G"},
    "base_not_rotation": {"base"},
    "base_bad_last_row": {"base[3]"},
    "tool_bad_rpy": {"tool.rpy[1]"},
    "tool_unknown_key": {"tool.scale"},
    "invalid_toml": {"file"},
    "empty": {"name", "joint"},
    "missing_name": {"name"},
    "bad_name": {"name"},
    "revolute_theta_nonzero": {"joint[2].theta"},
    "prismatic_d_nonzero": {"joint[3].d"},
    "wrong_vector_length": {"joint[2].r"},
    "missing_required_key": {"joint[4].I"},
    "bad_joint_type": {"joint[1].type"},
    "gravity_nan": {"gravity[2]"},
    "negative_qd_max": {"joint[1].qd_max"},
    "negative_viscous": {"joint[2].B"},
    "negative_motor_inertia": {"joint[3].Jm"},
    "joint_not_array": {"joint"},
    "joint_not_tables": {"joint"},
    "huge_integer": {"joint[1].a"},
    "not_utf8": {"file"},
    # A wrist problem in a joint that has another error must still be found.
    "several_problems": {"colour", "joint[1].m", "joint[2].I", "joint[3].qlim", "joint[4].Jm",
                         "joint[4].a", "joint[6].Tc"},
}

# One stderr line per problem: "<file>: error: <path> = <value>: expected <what>".
PROBLEM_LINE = re.compile(
    r"^(?P<file>.+?): error: (?P<path>\S+) = (?P<value>.+): expected (?P<what>.+)$"
)


@dataclass(frozen=True)
class CheckRun:
    """What ``armcosim check`` did: exit code and output."""

    returncode: int
    stdout: str
    stderr: str


def run_check(target: str) -> CheckRun:
    """Run ``armcosim check TARGET`` as a separate process."""
    proc = subprocess.run(
        [sys.executable, "-m", "armcosim.gateway", "check", target],
        capture_output=True, text=True, timeout=60, check=False,
    )
    return CheckRun(proc.returncode, proc.stdout, proc.stderr)


@pytest.fixture(scope="module")
def bad_runs() -> dict[str, CheckRun]:
    """``armcosim check`` on every malformed file, run two at a time (2 shared cores)."""
    names = sorted(BAD_FILES)
    with ThreadPoolExecutor(max_workers=2) as pool:
        runs = pool.map(lambda n: run_check(str(BAD_DIR / f"{n}.toml")), names)
        return dict(zip(names, runs, strict=True))


def raw_doc(name: str) -> dict[str, Any]:
    """The TOML document of a shipped robot, unvalidated."""
    with (ROBOTS_DIR / f"{name}.toml").open("rb") as f:
        return tomllib.load(f)


# --- shipped robots ----------------------------------------------------------------


def test_shipped_robots_are_the_expected_ones() -> None:
    assert set(robot_names()) == set(ARM_TYPE_OF)


@pytest.mark.parametrize("name", sorted(ARM_TYPE_OF))
def test_shipped_robot_loads_with_right_arm_type(name: str) -> None:
    spec = load_robot_spec(name)
    assert spec.name == name
    assert spec.arm_type == ARM_TYPE_OF[name]
    assert spec.source.strip(), "every shipped robot cites where its numbers come from"
    assert Path(spec.path) == ROBOTS_DIR / f"{name}.toml"


@pytest.mark.parametrize("name", sorted(WARNINGS))
def test_warnings_fire_where_expected(name: str) -> None:
    spec = load_robot_spec(name)
    assert {w.path for w in spec.warnings} == WARNINGS[name]
    assert all(w.severity == "warning" for w in spec.warnings)


def test_check_command_accepts_a_shipped_robot_and_shows_its_warnings() -> None:
    run = run_check("puma560")
    assert run.returncode == 0, run.stderr
    assert "ok (puma560, arm type RRR" in run.stdout
    paths = {line.split(": warning: ")[1].split(" = ")[0] for line in run.stderr.splitlines()}
    assert paths == WARNINGS["puma560"]


# Published toolbox output for mdl_puma560 (Corke, "Robotics, Vision and Control",
# Springer 2011, sections 7.1 and 9.2), printed to 4 decimals.
QZ = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
QR = [0.0, math.pi / 2, -math.pi / 2, 0.0, 0.0, 0.0]
QS = [0.0, 0.0, -math.pi / 2, 0.0, 0.0, 0.0]
QN = [0.0, math.pi / 4, math.pi, 0.0, math.pi / 4, 0.0]
PUMA_GRAVLOAD = [
    (QN, [0.0, 31.6399, 6.0351, 0.0, 0.0283, 0.0]),
    (QS, [0.0, 46.0069, 8.7722, 0.0, 0.0283, 0.0]),
    (QR, [0.0, -0.7752, 0.2489, 0.0, 0.0, 0.0]),
]
PUMA_INERTIA_QN = [
    [3.6594, -0.4044, 0.1006, -0.0025, 0.0000, 0.0000],
    [-0.4044, 4.4137, 0.3509, 0.0000, 0.0024, 0.0000],
    [0.1006, 0.3509, 0.9378, 0.0000, 0.0015, 0.0000],
    [-0.0025, 0.0000, 0.0000, 0.1925, 0.0000, 0.0000],
    [0.0000, 0.0024, 0.0015, 0.0000, 0.1713, 0.0000],
    [0.0000, 0.0000, 0.0000, 0.0000, 0.0000, 0.1941],
]
PRINT_TOL = 0.6e-4  # half a unit of the 4th decimal, plus rounding slack


def test_puma560_reproduces_published_toolbox_output() -> None:
    """The transcribed numbers give Corke's published pose, gravity load and inertia."""
    spec = load_robot_spec("puma560")
    T = numpy_ref.fkine(spec, QZ)
    np.testing.assert_allclose(T[:3, 3], [0.4521, -0.1500, 0.4318], atol=PRINT_TOL)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    for q, published in PUMA_GRAVLOAD:
        np.testing.assert_allclose(numpy_ref.gravload(spec, q), published, atol=PRINT_TOL)
    np.testing.assert_allclose(numpy_ref.inertia(spec, QN), PUMA_INERTIA_QN, atol=PRINT_TOL)


def test_puma560_limits_are_given_and_positive() -> None:
    spec = load_robot_spec("puma560")
    for j in spec.joints:
        assert j.qd_max is not None and j.qd_max > 0
        assert j.tau_max is not None and j.tau_max > 0
    # The torque limits must at least hold the arm against gravity in the worst
    # published pose (qs, arm stretched out).
    tau_max = np.array([j.tau_max for j in spec.joints], dtype=float)
    assert np.all(np.abs(numpy_ref.gravload(spec, QS)) < tau_max)


def test_stanford_centres_of_mass_are_inside_the_arm() -> None:
    """The fixed COGs lie within each link's extent; the toolbox's did not."""
    spec = load_robot_spec("stanford")
    boom = spec.joints[2]
    assert boom.type == "P" and boom.theta == pytest.approx(-math.pi / 2)
    assert boom.qlim == pytest.approx((12 * 0.0254, 50 * 0.0254))
    # The boom is at least its stroke long, so its centre lies within 0.5-1 stroke behind the tip.
    assert 0.5 * boom.qlim[1] <= -boom.r[2] <= boom.qlim[1]
    # Shoulder link and wrist links: within 0.2 m of their frames (they are < 0.4 m big).
    for i in (1, 3, 4, 5):
        assert math.hypot(*spec.joints[i].r) < 0.2, f"joint[{i + 1}].r"


def test_toolbox_stanford_cog_would_warn() -> None:
    """The validator flags a COG farther from its frame than the whole arm reaches."""
    doc = raw_doc("stanford")
    doc["joint"][2]["r"] = [0.0, 0.0, -6.447]  # the toolbox value
    spec, problems = parse_robot(doc)
    assert spec is not None
    assert {p.path for p in problems if p.severity == "warning"} == {"joint[3].r", "joint[5].I"}


# --- the eight examples --------------------------------------------------------------


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_has_rich_parameters(name: str) -> None:
    """Every joint exercises every term: offsets, full tensors, motors, asymmetric friction."""
    spec = load_robot_spec(name)
    doc = raw_doc(name)
    assert all("qlim" in j for j in doc["joint"]), "qlim stated for every joint"
    assert any(j.G < 0 for j in spec.joints)
    for i, j in enumerate(spec.joints, start=1):
        where = f"{name} joint[{i}]"
        assert j.offset != 0, where
        assert j.G not in (1.0, -1.0) and j.Jm > 0 and j.B > 0, where
        assert j.Tc[0] > 0 > j.Tc[1] and j.Tc[0] != -j.Tc[1], where
        assert 0.1 <= j.m <= 20.0, where
        assert all(0.0 <= abs(x) <= 1.0 for x in (j.a, j.d)), where
        assert j.qlim[0] < 0.0 < j.qlim[1], f"{where}: q = 0 (home) within qlim"
        tensor = j.inertia_matrix()
        assert np.any(tensor[~np.eye(3, dtype=bool)] != 0), f"{where}: full tensor"
        e = np.linalg.eigvalsh(tensor)
        assert e[0] > 0 and e[0] + e[1] > e[2], f"{where}: a rigid body's tensor"
        assert j.qd_max is not None and j.tau_max is not None, where


def test_examples_cover_the_design_space() -> None:
    specs = [load_robot_spec(n) for n in EXAMPLES]
    assert [s.arm_type for s in specs] == list(ARM_TYPES)
    eye = np.eye(4)
    assert any(not np.allclose(s.base_matrix, eye) for s in specs), "a base transform"
    assert any(not np.allclose(s.tool_matrix, eye) for s in specs), "a tool transform"
    assert any(np.allclose(s.tool_matrix, eye) for s in specs), "and robots without one"
    patterns = {(round(s.joints[3].alpha / (math.pi / 2)), round(s.joints[4].alpha / (math.pi / 2)))
                for s in specs}
    assert patterns == {(1, -1), (-1, 1)}, "both wrist sign patterns"
    # Generic first link: not the special case a1 = 0 and sin(alpha1) = 0.
    assert sum(s.joints[0].a != 0 or abs(math.sin(s.joints[0].alpha)) > 1e-9 for s in specs) >= 4
    assert sum(s.joints[3].d != 0 for s in specs) >= 6, "d4 non-zero in most"
    assert sum(s.joints[5].d != 0 for s in specs) >= 6, "d6 non-zero in most"


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_is_well_conditioned_at_home(name: str) -> None:
    """At q = 0 the mass matrix is modestly conditioned and the arm is not singular."""
    spec = load_robot_spec(name)
    q0 = np.zeros(6)
    assert np.linalg.cond(numpy_ref.inertia(spec, q0)) < 500
    assert np.linalg.cond(numpy_ref.jacob0(spec, q0)) < 100


# --- validator details -------------------------------------------------------------


def test_rpy_is_z_y_x_and_orthonormal() -> None:
    r, p, y = 0.3, -0.7, 1.9
    R = rpy_to_matrix([r, p, y])

    def rz(t: float) -> np.ndarray:
        return np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])

    def ry(t: float) -> np.ndarray:
        return np.array([[math.cos(t), 0, math.sin(t)], [0, 1, 0], [-math.sin(t), 0, math.cos(t)]])

    def rx(t: float) -> np.ndarray:
        return np.array([[1, 0, 0], [0, math.cos(t), -math.sin(t)], [0, math.sin(t), math.cos(t)]])

    np.testing.assert_allclose(R, rz(y) @ ry(p) @ rx(r), atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-15)


def test_xyz_rpy_and_matrix_forms_agree() -> None:
    doc = raw_doc("example_rrp")
    spec_a, _ = parse_robot(doc)
    assert spec_a is not None
    doc["base"] = [list(row) for row in spec_a.base]
    spec_b, problems = parse_robot(doc)
    assert spec_b is not None and not [p for p in problems if p.severity == "error"]
    np.testing.assert_array_equal(spec_a.base_matrix, spec_b.base_matrix)
    assert spec_a.base_matrix[0, 3] == 0.3 and spec_a.base_matrix[2, 3] == 0.05


@pytest.mark.parametrize("where", ["base", "tool"])
def test_hand_typed_rotation_is_re_orthonormalised_with_a_warning(where: str) -> None:
    # A 30 deg turn about z typed with three digits is off by 4.4e-5 in R^T R: the
    # loader uses the nearest rotation, which is SciPy's polar factor (an SVD elsewhere).
    typed = [[0.866, -0.5, 0.0, 0.1], [0.5, 0.866, 0.0, 0.0], [0.0, 0.0, 1.0, 0.2],
             [0.0, 0.0, 0.0, 1.0]]
    doc = raw_doc("example_rrr")
    doc[where] = typed
    spec, problems = parse_robot(doc)
    assert spec is not None
    (warning,) = [p for p in problems if p.path == where]
    assert warning.severity == "warning"
    assert "max |R^T R - I| = 4.4e-05, so the nearest rotation is used" in warning.expected
    T = spec.base_matrix if where == "base" else spec.tool_matrix
    expected = scipy.linalg.polar(np.array(typed)[:3, :3])[0]
    np.testing.assert_allclose(T[:3, :3], expected, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(T[:3, 3], [0.1, 0.0, 0.2])


def test_rotation_beyond_what_a_person_mistypes_is_an_error_naming_the_rpy_form() -> None:
    doc = raw_doc("example_rrr")
    doc["base"] = [[0.9, -0.5, 0.0, 0.0], [0.5, 0.9, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                   [0.0, 0.0, 0.0, 1.0]]
    spec, problems = parse_robot(doc)
    assert spec is None
    (error,) = [p for p in problems if p.severity == "error"]
    assert error.path == "base"
    assert "max |R^T R - I| = 0.06" in error.expected
    assert "{xyz = [x, y, z], rpy = [roll, pitch, yaw]}" in error.expected


@pytest.mark.parametrize(
    ("joint", "key", "value", "path"),
    [
        (2, "qlim", [-160.0, 160.0], "joint[2].qlim"),  # degrees for a revolute joint
        (1, "d", 450.0, "joint[1].d"),  # mm for m
        (2, "alpha", 90.0, "joint[2].alpha"),  # degrees
    ],
)
def test_unit_slips_warn_but_load(joint: int, key: str, value: Any, path: str) -> None:
    doc = raw_doc("puma560")
    doc["joint"][joint - 1][key] = value
    spec, problems = parse_robot(doc)
    assert spec is not None
    assert path in {p.path for p in problems if p.severity == "warning"}


def test_gravity_in_mm_warns() -> None:
    doc = raw_doc("puma560")
    doc["gravity"] = [0.0, 0.0, -9810.0]
    spec, problems = parse_robot(doc)
    assert spec is not None and "gravity" in {p.path for p in spec.warnings}
    assert len([p for p in problems if p.severity == "error"]) == 0


def test_all_problems_in_one_exception() -> None:
    with pytest.raises(RobotFileError) as info:
        load_robot_spec(BAD_DIR / "several_problems.toml")
    assert {p.path for p in info.value.problems} == BAD_FILES["several_problems"]
    assert all(p.severity == "error" for p in info.value.problems)


def test_missing_file_error_chains_the_os_error() -> None:
    with pytest.raises(RobotFileError) as info:
        load_robot_spec("no_such_robot")
    assert isinstance(info.value.__cause__, OSError)
    assert "puma560" in info.value.problems[0].expected  # lists the shipped robots


def test_resolve_robot_path() -> None:
    assert resolve_robot_path("puma560") == ROBOTS_DIR / "puma560.toml"
    assert resolve_robot_path("some/dir/r.toml") == Path("some/dir/r.toml")
    assert resolve_robot_path("r.toml") == Path("r.toml")
    assert resolve_robot_path(Path("puma560")) == Path("puma560")


def test_spec_is_frozen() -> None:
    spec: RobotSpec = load_robot_spec("example_ppp")
    with pytest.raises(AttributeError):
        spec.name = "other"  # type: ignore[misc]


# --- armcosim check on malformed files -----------------------------------------------


def test_every_bad_file_has_an_expectation() -> None:
    assert {p.stem for p in BAD_DIR.glob("*.toml")} == set(BAD_FILES)
    assert len(BAD_FILES) >= 24


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_check_reports_bad_file(name: str, bad_runs: dict[str, CheckRun]) -> None:
    run = bad_runs[name]
    assert run.returncode == 2, run.stderr
    assert "Traceback" not in run.stderr
    assert run.stdout == ""
    lines = run.stderr.splitlines()
    matches = [PROBLEM_LINE.match(line) for line in lines]
    assert all(matches), f"every line is one problem: {lines}"
    paths = [m["path"] for m in matches if m is not None]
    assert len(paths) == len(set(paths)), f"each problem once: {paths}"
    assert set(paths) == BAD_FILES[name]
    assert all(m["file"].endswith(f"{name}.toml") for m in matches if m is not None)


def test_check_on_missing_path_is_a_clear_input_error(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere" / "robot.toml"
    run = run_check(str(missing))
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert str(missing) in run.stderr and "No such file" in run.stderr
    assert len(run.stderr.splitlines()) == 1
