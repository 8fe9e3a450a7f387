"""``armcosim import rtb``: Robotics Toolbox DH tables (JSON, CSV) in (issue 17, item 4).

The tables in ``tests/data/rtb/`` were exported by roboticstoolbox-python 1.5.0 with the
README's snippet. Each import is checked against FK computed here directly from the
table with the toolbox's own semantics (revolute theta = q + offset, prismatic
d = q + offset), against the shipped Puma 560 (the toolbox's Python Puma has the
pedestal as d1), and against the hand conversion of the IRB140 in
``tests/data/robots/irb140_rtb.toml``.
Run with ``python -m pytest tests/models/test_rtb_import.py -q``.
"""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.cli import main
from armcosim.models.errors import RobotFileError
from armcosim.models.robot import RobotSpec, load_robot_spec
from armcosim.models.rtb_table import rtb_to_document
from tests.reference import assert_close
from tests.reference import numpy_ref as ref

DATA = Path(__file__).resolve().parent.parent / "data"
RTB = DATA / "rtb"
TOL = 1e-12


def table_fkine(links: list[dict[str, Any]], q: np.ndarray) -> np.ndarray:
    """FK straight from a toolbox table, the toolbox's way; shape (n, 4, 4)."""
    out = []
    for row in q:
        T = np.eye(4)
        for L, qi in zip(links, row, strict=True):
            prismatic = float(L.get("sigma", 0)) == 1
            theta = float(L.get("theta", 0)) if prismatic else qi + float(L.get("offset", 0))
            d = qi + float(L.get("offset", 0)) if prismatic else float(L.get("d", 0))
            a, alpha = float(L.get("a", 0)), float(L.get("alpha", 0))
            ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
            T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                              [0, sa, ca, d], [0, 0, 0, 1]])
        out.append(T)
    return np.array(out)


def random_q(spec: RobotSpec, n: int = 100, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(spec.qlim[:, 0], spec.qlim[:, 1], size=(n, 6))


@pytest.mark.parametrize("stem", ["irb140.json", "stanford.json"])
def test_json_table_imports_with_the_toolboxs_fk(stem: str) -> None:
    text = (RTB / stem).read_text(encoding="utf-8")
    _, spec = rtb_to_document(text, source=stem)
    q = random_q(spec)
    assert_close(ref.fkine(spec, q), table_fkine(json.loads(text)["links"], q), TOL, stem)


def test_stanford_keeps_its_prismatic_joint() -> None:
    _, spec = rtb_to_document((RTB / "stanford.json").read_text(), source="stanford.json")
    assert spec.arm_type == "RRP" and spec.joints[2].type == "P"
    assert spec.joints[2].qlim == pytest.approx((0.3048, 1.27), abs=1e-15)


def test_irb140_json_equals_the_hand_converted_file() -> None:
    _, spec = rtb_to_document((RTB / "irb140.json").read_text(), source="irb140.json")
    hand = load_robot_spec(DATA / "robots" / "irb140_rtb.toml")
    assert spec.kinematics_only and spec.immobile_joints == (4, 5, 6)
    rng = np.random.default_rng(8)
    q, qd, qdd = random_q(spec), rng.normal(size=(100, 6)), rng.normal(size=(100, 6))
    assert_close(ref.fkine(spec, q), ref.fkine(hand, q), TOL, "fkine")
    tau, tau_hand = ref.rne(spec, q, qd, qdd), ref.rne(hand, q, qd, qdd)
    scale = float(np.max(np.abs(tau_hand)))  # ~3e7 N·m from the toolbox's 198 km COG
    assert_close(tau / scale, tau_hand / scale, TOL, "rne")


def test_puma_csv_equals_the_shipped_puma_on_its_pedestal() -> None:
    text = (RTB / "puma560.csv").read_text(encoding="utf-8")
    _, spec = rtb_to_document(text, source="puma560.csv")
    shipped = load_robot_spec("puma560")
    pedestal = np.eye(4)
    pedestal[2, 3] = spec.joints[0].d  # the toolbox's d1 = 0.67183 m (26.45 in)
    on_pedestal = replace(shipped, base=tuple(tuple(float(x) for x in r) for r in pedestal))
    rng = np.random.default_rng(9)
    q, qd, qdd = random_q(spec), rng.normal(size=(100, 6)), rng.normal(size=(100, 6))
    assert_close(ref.fkine(spec, q), ref.fkine(on_pedestal, q), TOL, "fkine")
    assert_close(ref.rne(spec, q, qd, qdd) / 100, ref.rne(on_pedestal, q, qd, qdd) / 100, TOL,
                 "rne (motor inertia and friction included)")
    rows = list(csv.DictReader(io.StringIO(text)))
    assert_close(ref.fkine(spec, q), table_fkine(rows, q), TOL, "fkine vs the table")


def refused(text: str) -> set[str]:
    with pytest.raises(RobotFileError) as info:
        rtb_to_document(text, source="t.json")
    return {p.path for p in info.value.problems}


def irb140() -> dict[str, Any]:
    data: dict[str, Any] = json.loads((RTB / "irb140.json").read_text())
    return data


def test_bad_tables_are_refused_naming_the_field() -> None:
    d = irb140()
    d["mdh"] = 1
    assert refused(json.dumps(d)) == {"mdh"}
    d = irb140()
    d["links"] = d["links"][:5]
    assert refused(json.dumps(d)) == {"links"}
    d = irb140()
    d["links"][1]["mass"] = 3.0
    d["links"][2]["a"] = "abc"
    d["links"][3]["I"] = [1.0, 2.0]
    assert refused(json.dumps(d)) == {"links[2].mass", "links[3].a", "links[4].I"}
    d = irb140()
    d["links"][0]["m"] = 1e300  # the robot file's plausible ranges apply too
    assert refused(json.dumps(d)) == {"joint[1].m"}
    d = irb140()
    d["links"][1]["theta"] = 0.3  # the toolbox ignores theta of a revolute link
    assert refused(json.dumps(d)) == {"links[2].theta"}
    assert refused("{not json") == {"file"}
    assert refused("a,b\n1,2,3\n") == {"file"}


def test_cli_import_rtb(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "irb140.toml"
    assert main(["import", "rtb", str(RTB / "irb140.json"), "-o", str(out)]) == 0
    assert "wrote IRB_140 (arm type RRR, kinematics-only" in capsys.readouterr().out
    assert load_robot_spec(out).immobile_joints == (4, 5, 6)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**irb140(), "mdh": 1}))
    run = subprocess.run([sys.executable, "-m", "armcosim.gateway", "import", "rtb", str(bad),
                          "-o", str(tmp_path / "bad.toml")],
                         capture_output=True, text=True, timeout=60, check=False)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "error: mdh = 1: expected 0: standard DH" in run.stderr
