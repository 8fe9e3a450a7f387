"""URDF export and import (issue 17, items 2, 3 and 5), checked against Pinocchio's parser.

* the round trip robot file → URDF → robot file reproduces FK (and rne, inertia) of every
  shipped robot to 1e-12 (NumPy reference on both specs);
* Pinocchio's own URDF parser on our exported URDF agrees with our model;
* three URDFs written by hand (``tests/data/urdf/``, not by our exporter) import, and
  FK, jacobian, rne, gravload and inertia of the imported robot agree with
  ``pinocchio.buildModelFromUrdf`` on the same file to 1e-10 on 50 random states;
* what is not one of our arm types is refused naming the joint.

Run with ``python -m pytest tests/models/test_urdf.py -q``.
"""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from armcosim.gateway.cli import main
from armcosim.models.arm import arm_from_spec, without_friction
from armcosim.models.errors import RobotFileError
from armcosim.models.robot import (
    RobotSpec,
    document_to_toml,
    load_robot_spec,
    parse_robot,
    robot_names,
)
from armcosim.models.urdf import spec_to_urdf, urdf_to_document
from tests.reference import assert_close
from tests.reference import numpy_ref as ref

DATA = Path(__file__).resolve().parent.parent / "data" / "urdf"
HAND_WRITTEN = {"irb120_like": ("RRR", "tool0"), "puma_like": ("RRR", "flange"),
                "stanford_like": ("RRP", "tool0")}
N_STATES = 50
PIN_TOL = 1e-10
ROUND_TRIP_TOL = 1e-12


def states(spec: RobotSpec, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.uniform(spec.qlim[:, 0], spec.qlim[:, 1], size=(n, 6))
    return q, rng.normal(size=(n, 6)), rng.normal(size=(n, 6))


def scaled(actual: np.ndarray, reference: np.ndarray, tol: float, what: str) -> None:
    """Error relative to the largest reference entry (torques of 100 N·m: 1e-12 relative)."""
    scale = max(1.0, float(np.max(np.abs(reference))))
    assert_close(actual / scale, reference / scale, tol, what)


# --- round trip ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", robot_names())
def test_round_trip_reproduces_every_shipped_robot(name: str) -> None:
    spec = load_robot_spec(name)
    imp = urdf_to_document(spec_to_urdf(spec), source=f"{name}.urdf")
    # Through the TOML text, as `armcosim import urdf` writes it.
    text = document_to_toml(imp.document)
    back, problems = parse_robot(tomllib.loads(text))
    assert back is not None, problems
    assert back.arm_type == spec.arm_type and back.gravity == spec.gravity
    q, qd, qdd = states(spec, 200, seed=3)
    assert_close(ref.fkine(back, q), ref.fkine(spec, q), ROUND_TRIP_TOL, f"{name} fkine")
    scaled(ref.rne(back, q, qd, qdd), ref.rne(spec, q, qd, qdd), ROUND_TRIP_TOL, f"{name} rne")
    scaled(ref.inertia(back, q), ref.inertia(spec, q), ROUND_TRIP_TOL, f"{name} inertia")
    for mine, theirs in zip(back.joints, spec.joints, strict=True):
        assert (mine.type, mine.qlim, mine.Jm, mine.G, mine.B, mine.Tc, mine.qd_max,
                mine.tau_max) == (theirs.type, theirs.qlim, theirs.Jm, theirs.G, theirs.B,
                                  theirs.Tc, theirs.qd_max, theirs.tau_max)
        assert abs(mine.m - theirs.m) <= 1e-12 * max(1.0, theirs.m)


@pytest.mark.parametrize("name", robot_names())
def test_pinocchio_reads_our_export_as_our_model(name: str) -> None:
    spec = load_robot_spec(name)
    model = pin.buildModelFromXML(spec_to_urdf(spec))
    data = model.createData()
    tool = model.getFrameId("tool0")
    # URDF has no motor inertia or friction: compare with the rigid body part.
    arm = arm_from_spec(without_friction(spec, motor=False))
    q, qd, qdd = states(spec, 20, seed=4)
    for a, b, c in zip(q, qd, qdd, strict=True):
        pin.framesForwardKinematics(model, data, a)
        assert_close(data.oMf[tool].homogeneous, arm.fkine(a), PIN_TOL, f"{name} fkine")
        scaled(pin.rnea(model, data, a, b, c), arm.rne(a, b, c), PIN_TOL, f"{name} rne")


# --- hand-written URDFs against Pinocchio's parser -----------------------------------------


@pytest.mark.parametrize("stem", sorted(HAND_WRITTEN))
def test_hand_written_urdf_agrees_with_pinocchio(stem: str) -> None:
    path = DATA / f"{stem}.urdf"
    arm_type, tip = HAND_WRITTEN[stem]
    imp = urdf_to_document(path.read_text(encoding="utf-8"), source=str(path))
    spec = imp.spec
    assert spec.arm_type == arm_type and f"tip link {tip!r}" in spec.source
    assert not spec.kinematics_only
    arm = arm_from_spec(spec)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    frame = model.getFrameId(tip)
    assert model.nq == 6 and list(model.names)[1:] == list(imp.joint_names)
    q, qd, qdd = states(spec, N_STATES, seed=5)
    for a, b, c in zip(q, qd, qdd, strict=True):
        pin.framesForwardKinematics(model, data, a)
        assert_close(arm.fkine(a), data.oMf[frame].homogeneous, PIN_TOL, f"{stem} fkine")
        J = pin.computeFrameJacobian(model, data, a, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        assert_close(arm.jacob0(a), J, PIN_TOL, f"{stem} jacob0")
        scaled(arm.rne(a, b, c), pin.rnea(model, data, a, b, c), PIN_TOL, f"{stem} rne")
        scaled(arm.gravload(a), pin.computeGeneralizedGravity(model, data, a), PIN_TOL,
               f"{stem} gravload")
        M = np.array(pin.crba(model, data, a))
        scaled(arm.inertia(a), np.triu(M) + np.triu(M, 1).T, PIN_TOL, f"{stem} inertia")


def test_imported_limits_are_the_urdfs() -> None:
    spec = urdf_to_document((DATA / "stanford_like.urdf").read_text(), source="s").spec
    boom = spec.joints[2]
    assert boom.type == "P" and boom.qlim == (0.0, 0.6)
    assert (boom.qd_max, boom.tau_max) == (0.5, 500.0)
    assert spec.joints[0].qlim == (-3.0, 3.0)


# --- refusals -------------------------------------------------------------------------------


def refusal(text: str, **kwargs: Any) -> list[str]:
    with pytest.raises(RobotFileError) as info:
        urdf_to_document(text, source="x.urdf", **kwargs)
    return [str(p) for p in info.value.problems]


def test_ur5_is_refused_naming_the_wrist_and_its_offset() -> None:
    (line,) = refusal((DATA / "ur5_like.urdf").read_text())
    assert line.startswith("error: joint[wrist_3_joint] = axes do not meet in a point: "
                           "offset 0.09465 m")
    assert "wrist_1_joint, wrist_2_joint, wrist_3_joint" in line


def puma_text() -> str:
    return (DATA / "puma_like.urdf").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("old", "new", "field", "words"),
    [
        ('name="wrist_pitch" type="revolute"', 'name="wrist_pitch" type="floating"',
         "joint[wrist_pitch].type", ("no DH equivalent",)),
        ('name="wrist_pitch" type="revolute"', 'name="wrist_pitch" type="prismatic"',
         "joint[wrist_pitch].type", ("spherical wrist",)),
        ('<axis xyz="0 1 0"/>\n    <limit lower="-1.7453"',
         '<axis xyz="0 0.8 0.6"/>\n    <limit lower="-1.7453"', "joint[wrist_pitch].axis",
         ("perpendicular",)),
        ('name="elbow" type="revolute"', 'name="elbow" type="fixed"', "joint",
         ("5 movable joints", "exactly 6")),
        ('<parent link="wrist_1"/>', '<parent link="wrist_1"/><mimic joint="wrist_roll"/>',
         "joint[wrist_pitch].mimic", ()),
        ("</robot>", '<link name="cam"/><joint name="pan" type="revolute"><parent link="column"/>'
         '<child link="cam"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" '
         'velocity="1"/></joint></robot>', "link[column]", ("pan", "--tip")),
    ],
)
def test_outside_our_arm_types_is_refused_naming_the_joint(old: str, new: str, field: str,
                                                          words: tuple[str, ...]) -> None:
    text = puma_text()
    assert old in text
    lines = refusal(text.replace(old, new, 1))
    line = next((ln for ln in lines if ln.startswith(f"error: {field} = ")), None)
    assert line is not None, lines
    assert all(w in line for w in words), line


def test_a_moving_side_branch_is_refused_even_with_a_tip() -> None:
    text = puma_text().replace("</robot>", '<link name="cam"/><joint name="pan" type="revolute">'
                               '<parent link="column"/><child link="cam"/><axis xyz="0 0 1"/>'
                               '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
                               "</robot>")
    # With a tip the branch is off the chain, but it moves: no DH table holds a tree.
    lines = refusal(text, tip="flange")
    assert any(ln.startswith("error: joint[pan] = ") and "serial chain" in ln for ln in lines)


def test_bad_xml_and_unknown_links_are_refused() -> None:
    assert refusal("<robot><link")[0].startswith("error: file = not valid XML")
    assert refusal(puma_text(), tip="no_such_link")[0].startswith("error: --tip = 'no_such_link'")


# --- the commands ----------------------------------------------------------------------------


def test_cli_export_then_import_round_trip(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                           ) -> None:
    urdf, toml = tmp_path / "p.urdf", tmp_path / "p.toml"
    assert main(["export", "urdf", "puma560", "-o", str(urdf)]) == 0
    assert pin.buildModelFromUrdf(str(urdf)).nq == 6
    assert main(["import", "urdf", str(urdf), "--name", "puma_back", "-o", str(toml)]) == 0
    out = capsys.readouterr().out
    assert "wrote puma_back (arm type RRR" in out
    back, shipped = load_robot_spec(toml), load_robot_spec("puma560")
    q = states(shipped, 50, seed=6)[0]
    assert_close(ref.fkine(back, q), ref.fkine(shipped, q), ROUND_TRIP_TOL, "CLI round trip")
    # An existing output is kept unless --force.
    assert main(["import", "urdf", str(urdf), "-o", str(toml)]) == 2
    assert "the file exists (give --force" in capsys.readouterr().err
    assert main(["import", "urdf", str(urdf), "-o", str(toml), "--force"]) == 0


def test_cli_refusal_is_exit_2_without_traceback(tmp_path: Path) -> None:
    out = tmp_path / "ur5.toml"
    run = subprocess.run([sys.executable, "-m", "armcosim.gateway", "import", "urdf",
                          str(DATA / "ur5_like.urdf"), "-o", str(out)],
                         capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "error: joint[wrist_3_joint] = axes do not meet in a point" in run.stderr
    assert not out.exists()


def test_trees_that_could_hang_or_recurse_are_refused_quickly() -> None:
    # 5000 fixed links in a row: no recursion limit is hit, and 0 movable joints is refused.
    chain = "".join(f'<link name="l{i}"/><joint name="f{i}" type="fixed"><parent link="l{i}"/>'
                    f'<child link="l{i + 1}"/></joint>' for i in range(5000))
    lines = refusal(f'<robot name="r">{chain}<link name="l5000"/></robot>')
    assert lines[0].startswith("error: joint = 0 movable joints")
    # A closed loop of joints.
    loop = ('<robot name="r"><link name="a"/><link name="b"/>'
            '<joint name="ab" type="fixed"><parent link="a"/><child link="b"/></joint>'
            '<joint name="ba" type="fixed"><parent link="b"/><child link="a"/></joint></robot>')
    assert refusal(loop)[0].startswith("error: link[a] = on a loop of joints")
    two_parents = puma_text().replace("</robot>", '<joint name="again" type="fixed">'
                                      '<parent link="base_link"/><child link="hand"/></joint>'
                                      "</robot>")
    assert refusal(two_parents)[0].startswith("error: joint[")
    assert refusal(puma_text().replace('<child link="column"/>', '<child link="nowhere"/>')
                   )[0].startswith("error: joint[waist].child = 'nowhere'")


def test_export_uses_meshes_named_after_the_links(tmp_path: Path) -> None:
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    # A one-triangle ASCII STL, enough for a parser to open.
    (meshes / "link2.stl").write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                                      "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
                                      "endsolid t\n")
    out = tmp_path / "p.urdf"
    assert main(["export", "urdf", "puma560", "--meshes", str(meshes), "-o", str(out)]) == 0
    import xml.etree.ElementTree as ET

    root = ET.parse(out).getroot()
    uris = {ln.get("name"): [m.get("filename") for m in ln.iter("mesh")]
            for ln in root.iter("link")}
    assert uris["link2"] == [(meshes / "link2.stl").resolve().as_uri()]
    assert all(not v for k, v in uris.items() if k != "link2")
    assert not list(next(ln for ln in root.iter("link") if ln.get("name") == "link2")
                    .iter("cylinder"))
    assert pin.buildModelFromUrdf(str(out)).nq == 6
    assert main(["export", "urdf", "puma560", "--meshes", str(tmp_path / "none"),
                 "-o", str(tmp_path / "q.urdf")]) == 2


def test_unwritable_output_is_refused_before_any_work(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for argv in (["export", "urdf", "puma560", "-o", str(blocker / "x.urdf")],
                 ["import", "urdf", str(DATA / "puma_like.urdf"), "-o", str(blocker / "x.toml")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert str(blocker) in err and "Traceback" not in err


def test_gravity_survives_the_round_trip() -> None:
    from dataclasses import replace

    spec = replace(load_robot_spec("stanford"), gravity=(0.5, -1.0, -3.7))
    text = spec_to_urdf(spec)
    assert urdf_to_document(text).spec.gravity == (0.5, -1.0, -3.7)
    # Pinocchio's parser ignores the element; a URDF without it gets Earth's gravity.
    assert pin.buildModelFromXML(text).nq == 6
    plain = (DATA / "puma_like.urdf").read_text()
    assert urdf_to_document(plain).spec.gravity == (0.0, 0.0, -9.81)
