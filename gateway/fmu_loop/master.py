"""A minimal FMI master for the loop of two FMUs: the controller and the arm, via FMPy.

Order of operations at communication point ``t_k = t0 + k·h`` (``scheme="gauss-seidel"``,
the gateway's order, :mod:`armcosim.gateway.loop`)::

    q, qd  <- arm outputs at t_k
    controller.q, .qd <- q, qd;  tau <- controller.tau   (computed from the inputs at t_k)
    arm.tau <- tau
    controller.doStep(t_k, h);  arm.doStep(t_k, h)

``scheme="jacobi"`` is the order of FMPy's ``fmpy.ssp.simulation.simulate_ssp``: every
FMU gets the values its inputs were connected to at the end of the previous step (0 at
the start), steps, and only then are outputs passed on, so the arm applies the
controller's torque of the previous point: a one-step delay in the loop.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from armcosim.models.robot import N_JOINTS

from ..errors import BackendInitError, BackendIOError

log = logging.getLogger("armcosim.fmu_loop")

Scheme = Literal["gauss-seidel", "jacobi"]

_J = range(1, N_JOINTS + 1)
ARM_OUT = [f"{c}[{j}]" for c in ("q", "qd") for j in _J]
CTRL_IN = ARM_OUT
CTRL_OUT = [f"{c}[{j}]" for c in ("tau", "q_ref", "qd_ref", "e") for j in _J] + [
    "status", "stop", "limit_mask"]
ARM_IN = [f"tau[{j}]" for j in _J]


@dataclass
class LoopResult:
    """A loop run: arrays shaped (steps,) or (steps, joints), row k at ``t[k]``."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    tau: NDArray[np.float64]
    q_ref: NDArray[np.float64]
    qd_ref: NDArray[np.float64]
    e: NDArray[np.float64]
    status: NDArray[np.float64]
    stop: NDArray[np.float64]
    limit_mask: NDArray[np.float64]


class _Unit:
    """One FMU instance (FMI 2 or 3 co-simulation) with named Float64 access."""

    def __init__(self, path: Path, name: str, start: Mapping[str, float], t0: float) -> None:
        from fmpy import extract, read_model_description

        md = read_model_description(str(path))
        if md.coSimulation is None:
            raise BackendInitError(f"{path}: the FMU has no co-simulation interface")
        self.path = path
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        for key in start:
            if key not in self.vr:
                raise BackendInitError(f"{path}: {key!r} is not a variable of this FMU")
        self.fmi3 = md.fmiVersion.startswith("3")
        self.name = name
        #: the FMU's log messages above OK (warnings, errors), for error messages
        self.messages: list[str] = []
        self.unzipdir = extract(str(path))
        ident = md.coSimulation.modelIdentifier

        def log3(env: object, status: int, category: bytes, message: bytes) -> None:
            if status > 0:
                self.messages.append(message.decode(errors="replace"))

        def log2(env: object, instance: bytes, status: int, category: bytes,
                 message: bytes) -> None:
            # no FMPy logger proxy (it keeps one process-wide target): the wrapper sends
            # the message as a printf format with '%' doubled and no arguments
            log3(env, status, category, message.replace(b"%%", b"%"))

        try:
            if self.fmi3:
                from fmpy.fmi3 import FMU3Slave

                self.fmu: Any = FMU3Slave(guid=md.instantiationToken,
                                          unzipDirectory=self.unzipdir,
                                          modelIdentifier=ident, instanceName=name)
                self.fmu.instantiate(logMessage=log3)
                self.fmu.enterInitializationMode(startTime=t0)
            else:
                from fmpy.fmi2 import FMU2Slave

                from armcosim.models.fmpy_logging import fmi2_callbacks

                callbacks = fmi2_callbacks(log2)
                self._callbacks = callbacks  # kept alive as long as the instance
                self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipdir,
                                     modelIdentifier=ident, instanceName=name)
                self.fmu.instantiate(callbacks=callbacks)
                self.fmu.setupExperiment(startTime=t0)
                self.fmu.enterInitializationMode()
            if start:
                self.set(list(start), list(start.values()))
        except Exception as err:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
            raise BackendInitError(f"initialising {path} failed: {self.why(err)}") from err

    def why(self, err: Exception) -> str:
        """``err`` and the FMU's own messages."""
        said = "; ".join(self.messages)
        return f"{err}: {said}" if said else str(err)

    def exit_init(self) -> None:
        self.fmu.exitInitializationMode()

    def refs(self, names: list[str]) -> list[int]:
        return [self.vr[n] for n in names]

    def set(self, names: list[str], values: Any) -> None:
        vr = self.refs(names)
        vals = [float(x) for x in values]
        if self.fmi3:
            self.fmu.setFloat64(vr, vals)
        else:
            self.fmu.setReal(vr, vals)

    def get_vr(self, vr: list[int]) -> list[float]:
        return list(self.fmu.getFloat64(vr) if self.fmi3 else self.fmu.getReal(vr))

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self) -> None:
        try:
            try:
                self.fmu.terminate()
            except Exception as err:  # e.g. after a refusal; the instance is freed anyway
                log.debug("%s: fmiTerminate: %s", self.name, err)
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def run_loop(controller: Path, arm: Path, *, n_steps: int, step: float,
             arm_start: Mapping[str, float] | None = None,
             controller_start: Mapping[str, float] | None = None,
             scheme: Scheme = "gauss-seidel", t0: float = 0.0,
             connect_robot_hash: bool = True) -> LoopResult:
    """Run the controller FMU against the arm FMU for ``n_steps`` communication steps.

    Parameters
    ----------
    controller, arm:
        The two ``.fmu`` files (FMI 2 or 3 each).
    n_steps, step:
        Number of communication steps and their size, s (the servo period).
    arm_start, controller_start:
        Start values by variable name, set in initialisation mode.
    scheme:
        ``"gauss-seidel"`` (the gateway's order) or ``"jacobi"`` (FMPy's SSP master).
    connect_robot_hash:
        Pass the arm's constant ``robot_hash`` (where it has one) to the controller's
        ``arm_robot_hash`` in initialisation mode: the controller refuses an arm of
        another robot file when it leaves initialisation mode.

    Raises
    ------
    BackendInitError
        If an FMU cannot be opened or refuses its start values (e.g. another robot).
    BackendIOError
        If a step fails (the FMI status names the function).
    """
    ctrl_start = dict(controller_start or {})
    units: list[_Unit] = []
    try:
        a = _Unit(arm, "arm", dict(arm_start or {}), t0)
        units.append(a)
        if connect_robot_hash and "robot_hash" in a.vr:
            ctrl_start["arm_robot_hash"] = a.get_vr(a.refs(["robot_hash"]))[0]
        c = _Unit(controller, "controller", ctrl_start, t0)
        units.append(c)
        for u in (c, a):
            try:
                u.exit_init()
            except Exception as err:
                raise BackendInitError(f"the {u.name} FMU {u.path.name} refused to leave "
                                       f"initialisation mode: {u.why(err)}") from err
        return _loop(c, a, n_steps, step, scheme, t0)
    finally:
        for u in units:
            u.close()


def _loop(c: _Unit, a: _Unit, n: int, h: float, scheme: Scheme, t0: float) -> LoopResult:
    nj = N_JOINTS
    out = np.zeros((n, 2 * nj))
    ctrl = np.zeros((n, 4 * nj + 3))
    times = t0 + np.arange(n) * h
    vr_arm_out, vr_ctrl_out = a.refs(ARM_OUT), c.refs(CTRL_OUT)
    vr_ctrl_in, vr_arm_in = c.refs(CTRL_IN), a.refs(ARM_IN)
    set_c = c.fmu.setFloat64 if c.fmi3 else c.fmu.setReal
    set_a = a.fmu.setFloat64 if a.fmi3 else a.fmu.setReal
    get_c = c.fmu.getFloat64 if c.fmi3 else c.fmu.getReal
    get_a = a.fmu.getFloat64 if a.fmi3 else a.fmu.getReal
    state = list(get_a(vr_arm_out))
    held_state = [0.0] * (2 * nj)  # jacobi: the connectors start at 0, as in simulate_ssp
    held_tau = [0.0] * nj
    try:
        for k in range(n):
            t = float(times[k])
            out[k] = state
            if scheme == "gauss-seidel":
                set_c(vr_ctrl_in, state)
                values = list(get_c(vr_ctrl_out))
                set_a(vr_arm_in, values[:nj])
                ctrl[k] = values
                c.step(t, h)
                a.step(t, h)
                state = list(get_a(vr_arm_out))
            else:
                set_c(vr_ctrl_in, held_state)
                set_a(vr_arm_in, held_tau)
                c.step(t, h)
                a.step(t, h)
                values = list(get_c(vr_ctrl_out))
                ctrl[k] = values
                state = list(get_a(vr_arm_out))
                held_state, held_tau = state, values[:nj]
    except Exception as err:
        said = "; ".join(c.messages + a.messages)
        raise BackendIOError(f"the loop failed at step {k} (t = {t0 + k * h!r} s): "
                             f"{err}{': ' + said if said else ''}") from err
    return LoopResult(t=times, q=out[:, :nj], qd=out[:, nj:], tau=ctrl[:, :nj],
                      q_ref=ctrl[:, nj:2 * nj], qd_ref=ctrl[:, 2 * nj:3 * nj],
                      e=ctrl[:, 3 * nj:4 * nj], status=ctrl[:, -3], stop=ctrl[:, -2],
                      limit_mask=ctrl[:, -1])
