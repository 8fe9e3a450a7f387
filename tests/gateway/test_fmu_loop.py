"""The closed loop as FMUs: the controller FMU, the loop master, and their equivalence
with the gateway's own loop (``armcosim run``) of the same RUN.toml.

Independent references: FMPy's model-description validation (its XML schema and
rules), ``nm`` for the exported symbols, and the gateway's Python loop for the
trajectories (its trajectory code, interpolator and servo binding are the sources the
FMU is generated from; the loop around them, the master's scheduling and the FMU's
state handling are written separately in C and Python).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.config import RunConfig, load_run_config
from armcosim.gateway.configs import __file__ as _configs_init
from armcosim.gateway.errors import ConfigError
from armcosim.gateway.fmu_loop.controller import (
    ControllerPlan,
    build_controller_fmu,
    plan_controller,
)

CONFIGS = Path(_configs_init).resolve().parent
DEMOS = ("pid", "computed_torque")


def _config(name: str, **top: Any) -> RunConfig:
    import tomllib

    from armcosim.gateway.config import parse_run_config

    data = tomllib.loads((CONFIGS / f"demo_{name}.toml").read_text(encoding="utf-8"))
    data.update(top)
    return parse_run_config(data, default_name=name)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Path]:
    """Controller FMUs of both demo runs, FMI 3 and FMI 2."""
    out = tmp_path_factory.mktemp("controllers")
    fmus = {}
    for name in DEMOS:
        plan = plan_controller(load_run_config(CONFIGS / f"demo_{name}.toml"))
        for v in (3, 2):
            fmus[name, v] = build_controller_fmu(plan, fmi_version=v,
                                                 output=out / f"{name}_fmi{v}.fmu")
    return fmus


# --------------------------------------------------------------------------
# (1) the controller FMU
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fmi", [3, 2])
@pytest.mark.parametrize("name", DEMOS)
def test_controller_fmu_passes_fmpy_validation(built: dict[tuple[str, int], Path], name: str,
                                               fmi: int) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = built[name, fmi]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion.startswith(str(fmi))
    assert md.coSimulation is not None and md.modelExchange is None
    names = {v.name: v for v in md.modelVariables}
    for n in ("q[1]", "qd[6]", "tau[3]", "q_ref[2]", "qd_ref[4]", "e[5]", "status", "stop",
              "kp[1]", "robot_hash", "m[6]", "servo_period"):
        assert n in names, n
    assert names["kp[1]"].variability == "tunable"
    assert names["q[1]"].causality == "input"
    assert names["tau[1]"].causality == "output"


@pytest.mark.parametrize("fmi", [3, 2])
def test_controller_fmu_exports_only_fmi_functions(built: dict[tuple[str, int], Path],
                                                   fmi: int, tmp_path: Path) -> None:
    if shutil.which("nm") is None:
        pytest.fail("nm (binutils) is needed to check the exported symbols")
    with zipfile.ZipFile(built["computed_torque", fmi]) as z:
        so = [n for n in z.namelist() if n.endswith(".so")]
        assert len(so) == 1
        z.extract(so[0], tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / so[0])],
                         capture_output=True, text=True, check=True, timeout=60).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert symbols
    assert [s for s in symbols if not s.startswith(f"fmi{fmi}")] == []


def test_plan_refuses_what_the_controller_cannot_represent() -> None:
    with pytest.raises(ConfigError, match=r"^backend = 'canopen-sim'"):
        plan_controller(_config("pid", backend="canopen-sim"))
    data_opts = {"fmi": 3, "h_internal": 1e-3, "fmu": "other.fmu"}
    with pytest.raises(ConfigError, match=r"^backend_options\.fmu: a loop package cannot"):
        plan_controller(_config("pid", backend_options=data_opts))
    with pytest.raises(ConfigError, match=r"^backend_options\.parameters\.nonsense: "):
        plan_controller(_config("pid", backend_options={"parameters": {"nonsense": 1.0}}))
    with pytest.raises(ConfigError, match=r"^rates\.path_hz = 1000\.0: the path would have"):
        plan_controller(_config("pid", rates={"servo_hz": 1000.0, "path_hz": 1000.0},
                                trajectory={"kind": "multipoint",
                                            "points": [[0.0] * 6, [0.1] * 6],
                                            "durations": [300.0]}))


def test_plan_samples_the_gateways_path() -> None:
    from armcosim.gateway.experiment import make_path

    cfg = load_run_config(CONFIGS / "demo_pid.toml")
    plan: ControllerPlan = plan_controller(cfg)
    path = make_path(cfg)
    np.testing.assert_array_equal(plan.path.t, path.t)
    np.testing.assert_array_equal(plan.path.q, path.q)
    # 4.5 s of path + 0.5 s settling at 1 kHz, both ends included
    assert plan.stop_time == pytest.approx(5001 * 1e-3, abs=1e-12)
