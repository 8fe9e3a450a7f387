"""The loop as one FMU: FMPy's container FMU (``fmpy.container_fmu``) of the controller
and arm FMUs (FMI 3 co-simulation, FMI 3 components; or FMI 2 of FMI 2 components, for
FMI 2 only masters and the FMU Compliance Checker), for masters that know no SSP.

The container's own variables (value reference 0 is ``time``, then in this order):
the arm's ``q[j]``, ``qd[j]``, the controller's ``tau[j]``, ``q_ref[j]``, ``e[j]``,
``status``, ``stop`` (outputs), its gains ``kp[j]``, ``ki[j]``, ``kd[j]`` (tunable
parameters) and its trajectory ``path_hz``, ``durations[i]``, ``points[i,j]`` (fixed),
with the run's values as start values (the arm's ``q0`` stays the run's first point).
At every ``fmi*DoStep`` the container first applies its connections in order (arm.q,
qd -> controller; then controller.tau -> arm, which the controller computes from the q,
qd just set) and then steps the components: the gateway's order of operations.
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any

from armcosim.models.robot import N_JOINTS

from .. import jsonio
from .controller import ControllerPlan
from .ssp import ARM, CONTROLLER, loop_connections

_J = range(1, N_JOINTS + 1)
OUTPUTS = ([(ARM, f"{c}[{j}]") for c in ("q", "qd") for j in _J]
           + [(CONTROLLER, f"{c}[{j}]") for c in ("tau", "q_ref", "e") for j in _J]
           + [(CONTROLLER, "status"), (CONTROLLER, "stop")])
"""``(component, variable)`` of each container output; its name is the variable's."""
GAINS = [f"{g}[{j}]" for g in ("kp", "ki", "kd") for j in _J]
TRAJECTORY = ("points[", "durations[", "path_hz")
"""Prefixes of the controller's trajectory parameters the container passes on (fixed)."""


def container_fmu_path(directory: Path, name: str, fmi_version: int = 3) -> Path:
    """``<directory>/<name>_loop.fmu`` (FMI 3) or ``<name>_loop_fmi2.fmu`` (FMI 2)."""
    return directory / (f"{name}_loop.fmu" if fmi_version == 3 else f"{name}_loop_fmi2.fmu")


def build_container_fmu(plan: ControllerPlan, controller_fmu: Path, arm_fmu: Path,
                        output: Path, *, arm_start: dict[str, float],
                        fmi_version: int = 3) -> Path:
    """Build the container FMU of the loop at ``output``.

    Parameters
    ----------
    plan:
        The run's controller plan (name, servo period, stop time, gains).
    controller_fmu, arm_fmu:
        Co-simulation FMUs of the container's FMI version.
    arm_start:
        Start values of the arm (``q0[j]``, ``h_internal``, robot parameters), set
        through hidden container mappings at instantiation.
    """
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
        Unknown,
    )

    cfg = plan.config
    with tempfile.TemporaryDirectory(prefix="container_", dir=output.parent) as tmp:
        work = Path(tmp)
        # the container finds a component under resources/<file stem>: name them apart
        files = {CONTROLLER: work / f"{plan.model_identifier}.fmu", ARM: work / "arm.fmu"}
        shutil.copyfile(controller_fmu, files[CONTROLLER])
        shutil.copyfile(arm_fmu, files[ARM])
        comps: dict[str, Any] = {}
        variables: dict[str, dict[str, Any]] = {}
        for name, path in files.items():
            md = read_model_description(str(path))
            comps[name] = Component(name=name, filename=path, modelDescription=md)
            variables[name] = {v.name: v for v in md.modelVariables}
        token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL,
                                     f"urn:armcosim:loop:{plan.name}:{cfg.source}")) + "}"
        md = ModelDescription(fmiVersion=f"{fmi_version}.0",
                              modelName=f"armcosim.{plan.name}_loop", generationTool="armcosim "
                              "(fmpy container_fmu)",
                              description=f"{cfg.law} control of {cfg.robot.name}: the "
                                          "controller and arm FMUs in one")
        if fmi_version == 2:
            md.guid = token
        else:
            md.instantiationToken = token
        real = "Real" if fmi_version == 2 else "Float64"
        md.coSimulation = CoSimulation(modelIdentifier="container_fmu",
                                       fixedInternalStepSize=cfg.servo_period,
                                       canHandleVariableCommunicationStepSize=True)
        md.defaultExperiment = DefaultExperiment(startTime="0.0",
                                                 stopTime=repr(plan.stop_time),
                                                 stepSize=repr(cfg.servo_period))
        # value reference 0: time, mapped to nothing (the container keeps it)
        md.modelVariables.append(ModelVariable(name="time", type=real,
                                               causality="independent",
                                               variability="continuous"))
        mappings: dict[Any, list[tuple[Any, Any]]] = {}
        for comp, var in OUTPUTS:
            mv = ModelVariable(name=var, type=real, causality="output",
                               variability="discrete" if comp == CONTROLLER else "continuous",
                               initial="calculated",
                               description=variables[comp][var].description)
            md.modelVariables.append(mv)
            md.outputs.append(Unknown(variable=mv))
            md.initialUnknowns.append(Unknown(variable=mv))
            mappings[mv] = [(comps[comp], variables[comp][var])]
        g = cfg.gains
        gains = {"kp": g.kp, "ki": g.ki, "kd": g.kd}
        for var in GAINS:
            base, j = var.split("[")[0], int(var.split("[")[1][:-1])
            mv = ModelVariable(name=var, type=real, causality="parameter",
                               variability="tunable", start=repr(float(gains[base][j - 1])),
                               description=variables[CONTROLLER][var].description)
            md.modelVariables.append(mv)
            mappings[mv] = [(comps[CONTROLLER], variables[CONTROLLER][var])]
        for var in variables[CONTROLLER].values():  # the trajectory, as the controller has it
            if var.name.startswith(TRAJECTORY):
                mv = ModelVariable(name=var.name, type=real, causality="parameter",
                                   variability=var.variability, start=var.start,
                                   description=var.description)
                md.modelVariables.append(mv)
                mappings[mv] = [(comps[CONTROLLER], var)]
        for var, value in arm_start.items():
            mv = ModelVariable(name=f"arm.{var}", type=real, causality="parameter",
                               variability=variables[ARM][var].variability,
                               start=repr(float(value)),
                               description=variables[ARM][var].description)
            md.modelVariables.append(mv)
            mappings[mv] = [(comps[ARM], variables[ARM][var])]
        arm_names = set(variables[ARM])
        # one connection per pair of components and direction, with every variable: one
        # get and one set per step each (the container formats every value it passes
        # for its call log, so each call costs more than our FMUs' work)
        connections: list[Any] = []
        for a, b, c, d in loop_connections("robot_hash" in arm_names):
            last = connections[-1] if connections else None
            if last is not None and last.startElement is comps[a] and \
                    last.endElement is comps[c]:
                last.startConnectors.append(variables[a][b])
                last.endConnectors.append(variables[c][d])
            else:
                connections.append(Connection(
                    startElement=comps[a], startConnectors=[variables[a][b]],
                    endElement=comps[c], endConnectors=[variables[c][d]]))
        config = Configuration(parallelDoStep=False, modelDescription=md,
                               components=[comps[CONTROLLER], comps[ARM]],
                               connections=connections, variableMappings=mappings)
        unzip = work / "unzipped"
        unzip.mkdir()
        partial = work / output.name
        create_container_fmu(config, unzip, partial)
        _normalise(partial, output)
    return output


def _normalise(source: Path, output: Path) -> None:
    """Rewrite the container deterministically (sorted entries, fixed dates), fixing the
    one thing FMPy 0.3.32 writes that its container binary reads differently: a
    connection's ``variableType`` ``Real`` (an FMI 2 component's) must be ``Float64``."""
    from armcosim.models.fmu_package import zip_directory

    with tempfile.TemporaryDirectory(prefix="container_zip_", dir=output.parent) as tmp:
        root = Path(tmp)
        with zipfile.ZipFile(source) as z:
            z.extractall(root)
        conf = root / "resources" / "container.json"
        data = jsonio.loads(conf.read_text(encoding="utf-8"))
        for conn in data["connections"]:
            if conn["variableType"] == "Real":
                conn["variableType"] = "Float64"
        jsonio.write_file(conf, data, indent=2)
        zip_directory(root, output)
