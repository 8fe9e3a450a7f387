"""The loop's container FMU (FMI 3, and FMI 2 for FMI 2 only masters) in importers we did
not write: the Reference-FMUs ``fmusim`` (C, Modelica Association) and FMPy, compared with
``armcosim run`` of the same RUN.toml.

``fmusim`` is not a Python package: its tests run the binary named by the environment
variable ``ARMCOSIM_FMUSIM`` or found as ``fmusim`` on ``PATH``, and are skipped (saying
so) only when there is none. Its CSV is written with ``%.16g``, so the comparison is as
strict as the FMPy one (1e-9 rad). Likewise the Rust ``fmi-sim`` (crate ``fmi-sim``,
``ARMCOSIM_FMI_SIM`` or ``fmi-sim`` on ``PATH``) on the FMI 3 containers; its 0.7.0
parser refuses the FMI 2 container (FMPy writes ``canHandleMultipleSetPerTimeInstant``,
an FMI 2 attribute it does not know) and our controller FMU's FMI 3 ``unit`` attributes.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.fmu_loop.package import LoopPackage, build_loop

from .test_fmu_loop import _config, gateway_run

DEMOS = ("pid", "computed_torque")


def _fmusim() -> str | None:
    return os.environ.get("ARMCOSIM_FMUSIM") or shutil.which("fmusim")


FMUSIM = _fmusim()
needs_fmusim = pytest.mark.skipif(
    FMUSIM is None, reason="no fmusim binary (set ARMCOSIM_FMUSIM or put fmusim on PATH)")
FMI_SIM = os.environ.get("ARMCOSIM_FMI_SIM") or shutil.which("fmi-sim")


@pytest.fixture(scope="module")
def containers(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Path]:
    """The container FMUs of each demo's package, FMI 3 and FMI 2."""
    out = {}
    for name in DEMOS:
        cfg = _config(name)
        package: LoopPackage = build_loop(cfg, tmp_path_factory.mktemp(name),
                                          containers=(2, 3))
        assert package.container is not None and package.container_fmi2 is not None
        assert package.container_fmi2.name == f"{name}_loop_fmi2.fmu"
        out[name, 3], out[name, 2] = package.container, package.container_fmi2
    return out


def _run_fmusim(fmu: Path, out: Path, stop: float | None, *extra: str) -> list[dict[str, str]]:
    """fmusim's CSV rows; ``stop=None``: the FMU's default experiment (the run's end)."""
    assert FMUSIM is not None
    until = [] if stop is None else ["--stop-time", repr(stop)]
    done = subprocess.run([FMUSIM, "--interface-type", "cs", *until,
                           "--output-interval", "0.001", "--log-level", "warning",
                           "--logging-on", *extra, "--output-file", str(out), str(fmu)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    with out.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _q(rows: list[dict[str, str]]) -> np.ndarray[Any, Any]:
    return np.array([[float(r[f"q[{j}]"]) for j in range(1, 7)] for r in rows])


def test_fmi2_container_passes_fmpy_validation_and_equals_armcosim_run(
        containers: dict[tuple[str, int], Path]) -> None:
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    fmu = containers["computed_torque", 2]
    assert validate_fmu(str(fmu)) == []
    assert read_model_description(str(fmu)).fmiVersion == "2.0"
    r = simulate_fmu(str(fmu), stop_time=1.0, step_size=1e-3, output_interval=1e-3,
                     output=[f"q[{j}]" for j in range(1, 7)])
    q = np.stack([r[f"q[{j}]"] for j in range(1, 7)], axis=1)
    ref = gateway_run(_config("computed_torque", duration=1.0))["q"]
    assert q.shape == ref.shape
    assert np.abs(q - ref).max() <= 1e-9


@needs_fmusim
@pytest.mark.parametrize("fmi", [3, 2])
@pytest.mark.parametrize("name", DEMOS)
def test_container_in_fmusim_equals_armcosim_run(containers: dict[tuple[str, int], Path],
                                                 tmp_path: Path, name: str, fmi: int) -> None:
    cfg = _config(name)
    ref = gateway_run(cfg)
    rows = _run_fmusim(containers[name, fmi], tmp_path / "out.csv", None)
    q = _q(rows)
    assert q.shape == ref["q"].shape
    assert np.abs(q - ref["q"]).max() <= 1e-9
    assert np.abs(ref["q"]).max() > 0.1  # the run moved: an idle loop would match nothing
    assert not any(float(r["stop"]) for r in rows)


@needs_fmusim
def test_container_gain_start_value_in_fmusim_acts_like_run_toml(
        containers: dict[tuple[str, int], Path], tmp_path: Path) -> None:
    container = containers["computed_torque", 3]
    cfg = _config("computed_torque", duration=1.0,
                  controller={"law": "computed_torque", "kp": 100.0, "kd": 20.0})
    ref = gateway_run(cfg)
    starts = [a for j in range(1, 7) for a in ("--start-value", f"kp[{j}]", "100",
                                               "--start-value", f"kd[{j}]", "20")]
    q = _q(_run_fmusim(container, tmp_path / "out.csv", 1.0, *starts))
    assert np.abs(q - ref["q"]).max() <= 1e-9
    demo = _q(_run_fmusim(container, tmp_path / "demo.csv", 1.0))
    assert np.abs(q - demo).max() > 1e-4


@pytest.mark.skipif(FMI_SIM is None,
                    reason="no fmi-sim binary (set ARMCOSIM_FMI_SIM or put fmi-sim on PATH)")
@pytest.mark.parametrize("name", DEMOS)
def test_fmi3_container_in_rust_fmi_sim_equals_armcosim_run(
        containers: dict[tuple[str, int], Path], tmp_path: Path, name: str) -> None:
    from fmpy import read_model_description

    assert FMI_SIM is not None
    cfg = _config(name)
    ref = gateway_run(cfg)
    out = tmp_path / "out.csv"
    fmu = containers[name, 3]
    # the stop time given: fmi-sim 0.7.0 stops at 3 s without it, whatever the FMU says
    stop = read_model_description(str(fmu)).defaultExperiment.stopTime
    done = subprocess.run([FMI_SIM, "--model", str(fmu), "-o", str(out), "co-simulation",
                           "--step", "0.001", "-n", "0", "-f", str(stop)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    with out.open(encoding="utf-8") as fh:
        q = _q(list(csv.DictReader(fh)))
    assert q.shape == ref["q"].shape
    assert np.abs(q - ref["q"]).max() <= 1e-9
