"""The loop as an SSP 1.0 package: ``SystemStructure.ssd``, both FMUs, two parameter sets.

Layout of ``<name>.ssp``::

    SystemStructure.ssd        the system "<name>_loop": components controller and arm,
                               arm.q/qd -> controller.q/qd, controller.tau -> arm.tau,
                               arm.robot_hash -> controller.arm_robot_hash (when the arm
                               FMU has that output)
    resources/controller.fmu   the controller FMU (FMI 2: FMPy's SSP master is FMI 2 only)
    resources/arm.fmu          the robot's arm FMU (FMI 2)
    resources/run.ssv          the run: gains, initial state, h_internal, the arm options
    resources/robot.ssv        the robot file: every robot parameter, for both FMUs

The communication step (the servo period) and the order of operations are in the
``DefaultExperiment``'s annotation ``org.armcosim.loop``; SSP 1.0 has no element for
them. Parameter names are relative to the system, ``controller.kp[1]``, ``arm.m[6]``:
changing a value in ``robot.ssv`` for both FMUs is running another robot file, for
``arm.`` only is ``backend_options.parameters`` of a RUN.toml.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from armcosim.models.params import param_table, robot_params
from armcosim.models.robot import N_JOINTS

from ..errors import ConfigError
from .controller import ControllerPlan, matrix_to_rpy
from .master import LoopResult, Scheme, run_loop

SSD = "SystemStructure.ssd"
RUN_SSV = "resources/run.ssv"
ROBOT_SSV = "resources/robot.ssv"
CONTROLLER = "controller"
ARM = "arm"
ANNOTATION = "org.armcosim.loop"
_NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
       'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
       'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')
_J = range(1, N_JOINTS + 1)


def loop_connections(with_hash: bool) -> list[tuple[str, str, str, str]]:
    """``(start element, start connector, end element, end connector)`` of the loop, in
    the order a master applies them: the arm's state first, then the torque."""
    out = [(ARM, f"{c}[{j}]", CONTROLLER, f"{c}[{j}]") for c in ("q", "qd") for j in _J]
    if with_hash:
        out.append((ARM, "robot_hash", CONTROLLER, "arm_robot_hash"))
    out += [(CONTROLLER, f"tau[{j}]", ARM, f"tau[{j}]") for j in _J]
    return out


def _number(x: float) -> str:
    return repr(float(x))


def run_parameters(plan: ControllerPlan) -> dict[str, float]:
    """``run.ssv``: the controller's gains and trajectory, the arm's initial state and
    options."""
    cfg = plan.config
    g = cfg.gains
    out: dict[str, float] = {}
    for name, values in (("kp", g.kp), ("ki", g.ki), ("kd", g.kd), ("kff", g.kff)):
        out |= {f"{CONTROLLER}.{name}[{j}]": float(values[j - 1]) for j in _J}
    # the trajectory (the arm's q0 below is points[1,j]: edit both together)
    out[f"{CONTROLLER}.path_hz"] = float(cfg.path_hz)
    out |= {f"{CONTROLLER}.durations[{i + 1}]": h for i, h in enumerate(plan.durations)}
    out |= {f"{CONTROLLER}.points[{i + 1},{j}]": float(point[j - 1])
            for i, point in enumerate(cfg.points) for j in _J}
    if cfg.kind == "lspb":
        assert cfg.vmax is not None and cfg.amax is not None
        out |= {f"{CONTROLLER}.vmax[{j}]": float(cfg.vmax[j - 1]) for j in _J}
        out |= {f"{CONTROLLER}.amax[{j}]": float(cfg.amax[j - 1]) for j in _J}
        out[f"{CONTROLLER}.synchronise"] = float(cfg.synchronise)
    if cfg.kind == "cartesian":
        assert cfg.target is not None
        rpy = matrix_to_rpy(cfg.target)
        out |= {f"{CONTROLLER}.target_xyz[{i + 1}]": float(cfg.target[i][3]) for i in range(3)}
        out |= {f"{CONTROLLER}.target_rpy[{i + 1}]": float(rpy[i]) for i in range(3)}
    out |= {f"{ARM}.q0[{j}]": float(cfg.points[0][j - 1]) for j in _J}
    out |= {f"{ARM}.qd0[{j}]": 0.0 for j in _J}
    out[f"{ARM}.h_internal"] = float(cfg.backend_options.get("h_internal", 1e-3))
    for key, value in cfg.backend_options.get("parameters", {}).items():
        out[f"{ARM}.{key}"] = float(value)
    return out


def robot_parameters(plan: ControllerPlan, arm_tunable: set[str]) -> dict[str, float]:
    """``robot.ssv``: every tunable robot parameter of the robot file, for both FMUs."""
    p = robot_params(plan.config.robot)
    out: dict[str, float] = {}
    for info in param_table():
        if info.name in arm_tunable:
            out[f"{ARM}.{info.name}"] = float(p[info.index])
            out[f"{CONTROLLER}.{info.name}"] = float(p[info.index])
    return out


def _ssv(name: str, values: Mapping[str, float]) -> str:
    rows = [f'    <ssv:Parameter name={quoteattr(k)}><ssv:Real value="{_number(v)}"/>'
            "</ssv:Parameter>" for k, v in values.items()]
    return "\n".join(['<?xml version="1.0" encoding="UTF-8"?>',
                      f'<ssv:ParameterSet {_NS} version="1.0" name={quoteattr(name)}>',
                      "  <ssv:Parameters>", *rows, "  </ssv:Parameters>",
                      "</ssv:ParameterSet>", ""])


def _connectors(kinds: Sequence[tuple[str, str]]) -> list[str]:
    return ["        <ssd:Connectors>",
            *(f'          <ssd:Connector name={quoteattr(n)} kind="{k}"><ssc:Real/>'
              "</ssd:Connector>" for n, k in kinds),
            "        </ssd:Connectors>"]


def render_ssd(plan: ControllerPlan, with_hash: bool) -> str:
    """``SystemStructure.ssd`` of the loop."""
    cfg = plan.config
    conns = loop_connections(with_hash)
    ctrl = [(c[3], "input") for c in conns if c[2] == CONTROLLER]
    ctrl += [(c[1], "output") for c in conns if c[0] == CONTROLLER]
    arm = [(c[1], "output") for c in conns if c[0] == ARM]
    arm += [(c[3], "input") for c in conns if c[2] == ARM]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {_NS} version="1.0" '
             f'name={quoteattr(plan.name + "_loop")} generationTool="armcosim">',
             f'  <ssd:System name={quoteattr(plan.name + "_loop")} '
             f'description={quoteattr(f"{cfg.law} control of {cfg.robot.name}")}>',
             "    <ssd:ParameterBindings>",
             f'      <ssd:ParameterBinding source="{ROBOT_SSV}"/>',
             f'      <ssd:ParameterBinding source="{RUN_SSV}"/>',
             "    </ssd:ParameterBindings>",
             "    <ssd:Elements>",
             f'      <ssd:Component name="{CONTROLLER}" type="application/x-fmu-sharedlibrary" '
             'source="resources/controller.fmu" implementation="CoSimulation">',
             *_connectors(ctrl),
             "      </ssd:Component>",
             f'      <ssd:Component name="{ARM}" type="application/x-fmu-sharedlibrary" '
             'source="resources/arm.fmu" implementation="CoSimulation">',
             *_connectors(arm),
             "      </ssd:Component>",
             "    </ssd:Elements>",
             "    <ssd:Connections>",
             *(f'      <ssd:Connection startElement="{a}" startConnector={quoteattr(b)} '
               f'endElement="{c}" endConnector={quoteattr(d)}/>' for a, b, c, d in conns),
             "    </ssd:Connections>",
             "  </ssd:System>",
             f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{_number(plan.stop_time)}">',
             "    <ssd:Annotations>",
             f'      <ssc:Annotation type="{ANNOTATION}">',
             f'        <Loop communicationStepSize="{_number(cfg.servo_period)}" '
             'order="gauss-seidel: set controller.q, qd from arm; get controller.tau; set '
             'arm.tau; doStep controller; doStep arm"/>',
             "      </ssc:Annotation>",
             "    </ssd:Annotations>",
             "  </ssd:DefaultExperiment>",
             "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


def write_ssp(plan: ControllerPlan, controller_fmu: Path, arm_fmu: Path, output: Path) -> Path:
    """Write the loop's ``.ssp`` (deterministic zip) with the two FMUs inside."""
    from fmpy import read_model_description

    from armcosim.models.fmu_package import zip_directory

    md = read_model_description(str(arm_fmu))
    names = {v.name: v for v in md.modelVariables}
    with_hash = "robot_hash" in names
    tunable = {n for n, v in names.items() if v.causality == "parameter"
               and v.variability == "tunable"}
    with tempfile.TemporaryDirectory(prefix="ssp_", dir=output.parent) as tmp:
        root = Path(tmp)
        (root / "resources").mkdir()
        shutil.copyfile(controller_fmu, root / "resources" / "controller.fmu")
        shutil.copyfile(arm_fmu, root / "resources" / "arm.fmu")
        (root / SSD).write_text(render_ssd(plan, with_hash), encoding="utf-8")
        (root / RUN_SSV).write_text(_ssv("run", run_parameters(plan)), encoding="utf-8")
        (root / ROBOT_SSV).write_text(_ssv(plan.config.robot.name,
                                           robot_parameters(plan, tunable)), encoding="utf-8")
        zip_directory(root, output)
    return output


# ---------------------------------------------------------------------------
# Reading and running an .ssp
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SspLoop:
    """An armcosim loop package as read back: FMUs, parameters, experiment."""

    controller: Path
    arm: Path
    controller_start: dict[str, float]
    arm_start: dict[str, float]
    step: float
    stop_time: float
    with_hash: bool


def read_loop(ssp: Path, directory: Path) -> SspLoop:
    """Read ``ssp`` (validated against the SSP 1.0 schemas by FMPy) and extract its FMUs
    into ``directory``.

    Raises
    ------
    ConfigError
        If the file is not an SSP of an armcosim loop (naming what differs).
    """
    from xml.etree import ElementTree

    from fmpy.ssp.ssd import read_ssd

    try:
        ssd = read_ssd(str(ssp))
    except Exception as err:
        raise ConfigError(f"{ssp}: not a valid SSP 1.0 package ({err})") from err
    system = ssd.system
    comps = {c.name: c for c in system.elements}
    if set(comps) != {CONTROLLER, ARM}:
        raise ConfigError(f"{ssp}: components {sorted(comps)}, expected an armcosim loop of "
                          f"{CONTROLLER!r} and {ARM!r} (armcosim build --loop)")
    have = [(c.startElement, c.startConnector, c.endElement, c.endConnector)
            for c in system.connections]
    with_hash = (ARM, "robot_hash", CONTROLLER, "arm_robot_hash") in have
    want = loop_connections(with_hash)
    if sorted(have) != sorted(want):
        extra = sorted(set(have) - set(want)) or sorted(set(want) - set(have))
        raise ConfigError(f"{ssp}: connection {extra[0]} differs from the armcosim loop's "
                          "(arm.q, qd -> controller; controller.tau -> arm)")
    values: dict[str, float] = {}
    for binding in system.parameterBindings:
        for pset in binding.parameterValues:
            for par in pset.parameters:
                try:
                    values[par.name] = float(par.value)
                except (TypeError, ValueError) as err:
                    raise ConfigError(f"{ssp}: parameter {par.name} = {par.value!r}: expected "
                                      "a number") from err
    with zipfile.ZipFile(ssp) as z:
        tree = ElementTree.fromstring(z.read(SSD))
        for comp in comps.values():
            z.extract(comp.source, directory)
    step = math.nan
    stop = math.nan
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon"}
    exp = tree.find("ssd:DefaultExperiment", ns)
    if exp is not None:
        stop = float(exp.get("stopTime", "nan"))
        for loop in exp.iter("Loop"):
            step = float(loop.get("communicationStepSize", "nan"))
    if not (step > 0 and stop > 0):
        raise ConfigError(f"{ssp}: DefaultExperiment has no stopTime or no {ANNOTATION} "
                          "communicationStepSize")
    prefix_c, prefix_a = CONTROLLER + ".", ARM + "."
    return SspLoop(
        controller=directory / comps[CONTROLLER].source, arm=directory / comps[ARM].source,
        controller_start={k[len(prefix_c):]: v for k, v in values.items()
                          if k.startswith(prefix_c)},
        arm_start={k[len(prefix_a):]: v for k, v in values.items() if k.startswith(prefix_a)},
        step=step, stop_time=stop, with_hash=with_hash)


def simulate_loop_ssp(ssp: Path, *, scheme: Scheme = "gauss-seidel",
                      parameters: Mapping[str, float] | None = None,
                      stop_time: float | None = None) -> LoopResult:
    """Run an armcosim loop ``.ssp`` with :func:`.master.run_loop` (FMPy's FMU classes).

    ``parameters`` override the package's parameter sets (names as in the ``.ssv``,
    e.g. ``controller.kp[1]``). The result has a row per communication point from 0 to
    ``stop_time`` (default: the package's), as ``armcosim run`` records them.
    """
    with tempfile.TemporaryDirectory(prefix="ssp_run_") as tmp:
        loop = read_loop(ssp, Path(tmp))
        c, a = dict(loop.controller_start), dict(loop.arm_start)
        for key, value in (parameters or {}).items():
            head, _, name = key.partition(".")
            if head == CONTROLLER:
                c[name] = float(value)
            elif head == ARM:
                a[name] = float(value)
            else:
                raise ConfigError(f"{key}: expected controller.<name> or arm.<name>")
        stop = loop.stop_time if stop_time is None else stop_time
        n = max(1, round(stop / loop.step) + 1)
        return run_loop(loop.controller, loop.arm, n_steps=n, step=loop.step, arm_start=a,
                        controller_start=c, scheme=scheme,
                        connect_robot_hash=loop.with_hash)


def simulate_with_fmpy(ssp: Path, *, stop_time: float | None = None,
                       parameters: Mapping[str, float] | None = None) -> Any:
    """FMPy's own SSP master (``fmpy.ssp.simulation.simulate_ssp``, Jacobi order) with the
    package's parameter sets; returns its structured array (time and every connector)."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    with tempfile.TemporaryDirectory(prefix="ssp_meta_") as tmp:
        loop = read_loop(ssp, Path(tmp))
    ssd = read_ssd(str(ssp))
    merged: dict[str, Any] = {}
    for binding in ssd.system.parameterBindings:
        for pset in binding.parameterValues:
            for par in pset.parameters:
                merged[par.name] = par.value
    for key, value in (parameters or {}).items():
        merged[key] = repr(float(value))
    pset = ParameterSet(name="merged", parameters=[
        Parameter(name=k, type="Real", value=v) for k, v in merged.items()])
    stop = loop.stop_time if stop_time is None else stop_time
    # as simulate_loop_ssp: n communication points (simulate_ssp steps while time < stop)
    n = max(1, round(stop / loop.step) + 1)
    return simulate_ssp(str(ssp), stop_time=(n - 0.5) * loop.step, step_size=loop.step,
                        parameter_set=pset)


def fmpy_result_q(result: Any) -> np.ndarray[Any, np.dtype[np.float64]]:
    """q (steps, joints) from a :func:`simulate_with_fmpy` result: the arm's q after each
    step (row k is q at t_(k+1))."""
    return np.stack([result[f"{ARM}.q[{j}]"] for j in _J], axis=1)
