"""``armcosim build --loop RUN.toml``: every form of the loop of one run configuration.

Writes ``build/loop/<name>/``::

    controller.fmu         the controller FMU, FMI 3 co-simulation
    controller_fmi2.fmu    the same, FMI 2
    <name>.ssp             the SSP package (FMI 2 controller and arm FMUs, run.ssv, robot.ssv)
    <name>_loop.fmu        the container FMU of the loop (FMI 3)
    <name>_loop_fmi2.fmu   the same, FMI 2 (``armcosim build --loop`` builds both by
                           default; ``--fmi 2`` or ``--fmi 3`` only one)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from armcosim.models import codegen

from ..config import RunConfig
from ..errors import ConfigError
from .container import build_container_fmu, container_fmu_path
from .controller import ControllerPlan, build_controller_fmu, controller_fmu_path, plan_controller
from .ssp import run_parameters, write_ssp


@dataclass(frozen=True)
class LoopPackage:
    """The files of one loop package."""

    plan: ControllerPlan
    directory: Path
    controller: Path
    controller_fmi2: Path
    ssp: Path
    container: Path | None  # FMI 3, None if not asked for
    container_fmi2: Path | None = None


def loop_directory(name: str) -> Path:
    """``build/loop/<name>``."""
    return codegen.build_dir() / "loop" / name


def build_loop(cfg: RunConfig, directory: Path | None = None, *,
               containers: tuple[int, ...] = (3,)) -> LoopPackage:
    """Plan (refusing what cannot be represented, naming the key), build and package.

    ``containers`` are the FMI versions (2, 3) of the container FMUs to build; both
    controller FMUs and the ``.ssp`` (FMI 2) are always built.

    Raises
    ------
    ConfigError
        If the run configuration cannot be a loop package.
    FmuBuildError
        If an FMU cannot be built.
    """
    from armcosim.models.fmu_build import ensure_fmu

    for version in containers:
        if version not in (2, 3):
            raise ConfigError(f"containers: FMI version {version!r}, expected 2 or 3")
    plan = plan_controller(cfg)
    out = directory or loop_directory(plan.name)
    out.mkdir(parents=True, exist_ok=True)
    c3 = build_controller_fmu(plan, fmi_version=3, output=controller_fmu_path(plan, 3, out))
    c2 = build_controller_fmu(plan, fmi_version=2, output=controller_fmu_path(plan, 2, out))
    ssp = write_ssp(plan, c2, ensure_fmu(cfg.robot, fmi_version=2), out / f"{plan.name}.ssp")
    prefix = "arm."
    arm_start = {k[len(prefix):]: v for k, v in run_parameters(plan).items()
                 if k.startswith(prefix)}
    built = {version: build_container_fmu(plan, c3 if version == 3 else c2,
                                          ensure_fmu(cfg.robot, fmi_version=version),
                                          container_fmu_path(out, plan.name, version),
                                          arm_start=arm_start, fmi_version=version)
             for version in sorted(set(containers))}
    return LoopPackage(plan, out, c3, c2, ssp, built.get(3), built.get(2))
