"""The fmu backend's per-step calls (raw ctypes, prebuilt arguments) against FMPy's own
wrapper methods on the same FMU: FMI 3 and FMI 2, the same trajectory bit for bit (and
the torque read back from the FMU's inputs), and a failing doStep still raises naming
the FMI function."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from numpy.typing import NDArray

from armcosim.gateway.backends.fmu import FmuBackend, default_fmu_path
from armcosim.gateway.errors import BackendIOError
from armcosim.models.robot import RobotSpec, load_robot_spec
from tests.gateway.backend_runs import record

PERIOD = 2e-3
N = 60


@pytest.fixture(scope="module")
def spec() -> RobotSpec:
    return load_robot_spec("puma560")


def _torques() -> NDArray[np.float64]:
    rng = np.random.default_rng(7)
    return np.asarray(rng.uniform(-20.0, 20.0, (N, 6)))


def _backend(spec: RobotSpec, fmi: int, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    return record(FmuBackend(spec, period=PERIOD, fmi=fmi, h_internal=1e-3), tau)


def _fmpy(spec: RobotSpec, fmi: int, tau: NDArray[np.float64]) -> NDArray[np.float64]:
    """The same run through FMPy's documented wrapper methods."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    path = default_fmu_path(spec, fmi)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vr_in = [vr[f"tau[{j}]"] for j in range(1, 7)]
    vr_out = [vr[f"{c}[{j}]"] for c in ("q", "qd", "qdd") for j in range(1, 7)]
    q0 = spec.qlim.mean(axis=1)
    start = {f"q0[{j + 1}]": float(q0[j]) for j in range(6)} | {"h_internal": 1e-3}
    start |= {f"qd0[{j + 1}]": 0.0 for j in range(6)}
    unzip = extract(str(path))
    ident = md.coSimulation.modelIdentifier
    out = np.zeros((N, 3, 6))
    try:
        # FMPy names the two versions' calls differently; the sequence is the same
        slave: FMU2Slave | FMU3Slave
        if fmi == 3:
            slave = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzip,
                              modelIdentifier=ident, instanceName="ref")
            slave.instantiate()
            slave.enterInitializationMode(startTime=0.0)
            set_real, get_real = slave.setFloat64, slave.getFloat64
        else:
            slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                              instanceName="ref")
            slave.instantiate()
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            set_real, get_real = slave.setReal, slave.getReal
        set_real([vr[n] for n in start], list(start.values()))
        slave.exitInitializationMode()
        for i in range(N):
            set_real(vr_in, list(tau[i]))
            slave.doStep(currentCommunicationPoint=i * PERIOD, communicationStepSize=PERIOD)
            out[i] = np.reshape(get_real(vr_out), (3, 6))
        slave.terminate()
        slave.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    return out


@pytest.mark.parametrize("fmi", [3, 2])
def test_raw_calls_run_the_fmpy_wrapper_trajectory(spec: RobotSpec, fmi: int) -> None:
    tau = _torques()
    ours = _backend(spec, fmi, tau)
    ref = _fmpy(spec, fmi, tau)
    np.testing.assert_array_equal(ours, ref)
    assert np.ptp(ours[:, 0], axis=0).min() > 0.0  # every joint moved


# FMI 3 only: the FMI 2 FMU's refusal of a step in the past crashed the process
# (SIGSEGV/SIGABRT inside fmi2DoStep, before and after this backend's change) in a
# process that had just built that FMU; reported, not covered here.
def test_a_refused_step_names_the_fmi_function(spec: RobotSpec) -> None:
    fmi = 3
    be = FmuBackend(spec, period=PERIOD, fmi=fmi, h_internal=1e-3)
    be.enable()
    be.advance()
    be.k -= 1  # the next doStep would start at a time the FMU has left behind
    with pytest.raises(BackendIOError, match=f"fmi{fmi}DoStep returned status"):
        be.advance()
    be.shutdown()
