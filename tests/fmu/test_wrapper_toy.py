"""The generic FMI wrapper (``fmu_src/``), proven on the toy pendulum in FMI 2 and FMI 3.

The toy FMU (``tests/fmu/toy``) is built once per module for each FMI version, then
driven through FMPy: validation, simulation against an independent SciPy solution,
rebuilding from ``sources/``, exported symbols, illegal call sequences and arguments,
FMU state, reset, several instances and log filtering.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.build import build_platform_binary
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2LastSuccessfulTime,
    fmi2Terminated,
)
from fmpy.fmi3 import FMU3Slave, fmi3Float64, fmi3ValueReference
from fmpy.validation import validate_fmu
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from armcosim.models.fmu_interface import (
    Variable,
    VariableTable,
    VariableTableError,
    instantiation_token,
    render_build_description,
    render_fmi2_xml,
    render_fmi3_xml,
    render_model_config_h,
)
from armcosim.models.fmu_package import (
    FmiVersion,
    FmuRequest,
    SourceFile,
    build_fmu,
    zip_directory,
)
from tests.fmu.fmpy_driver import DISCARD, FmpyInstance, Log, exported_symbols
from tests.fmu.toy.table import INDEX_HTML, INFO, MODEL_C, MODEL_DATA_H, TABLE

VR = {v.name: v.value_reference for v in TABLE.variables}
START = {v.name: v.start for v in TABLE.variables if v.start is not None}
FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------
# Building and driving the toy FMU
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BuiltFmu:
    version: int
    path: Path
    unzipped: Path
    guid: str

    @property
    def binary(self) -> Path:
        platform = "linux64" if self.version == 2 else "x86_64-linux"
        return self.unzipped / "binaries" / platform / "toy_pendulum.so"


def toy_request() -> FmuRequest:
    return FmuRequest(TABLE, INFO, (SourceFile(MODEL_C),), (MODEL_DATA_H,), INDEX_HTML)


@pytest.fixture(scope="module")
def toy_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[int, BuiltFmu]:
    root = tmp_path_factory.mktemp("toy_fmu")
    built: dict[int, BuiltFmu] = {}
    versions: tuple[FmiVersion, ...] = (2, 3)
    for version in versions:
        path = build_fmu(toy_request(), fmi_version=version,
                         output=root / f"toy_fmi{version}.fmu", work_dir=root / "work")
        unzipped = Path(extract(str(path), str(root / f"unzipped{version}")))
        built[version] = BuiltFmu(version, path, unzipped, read_model_description(str(path)).guid)
    return built


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def toy(request: pytest.FixtureRequest, toy_fmus: dict[int, BuiltFmu]) -> BuiltFmu:
    return toy_fmus[int(request.param)]


class Instance(FmpyInstance):
    """One toy instance through FMPy's low-level classes, with one API for FMI 2 and 3."""

    def __init__(self, fmu: BuiltFmu, *, model_exchange: bool = False, name: str = "toy",
                 logging_on: bool = False, guid: str | None = None) -> None:
        super().__init__(version=fmu.version, unzipped=fmu.unzipped,
                         token=guid or fmu.guid, identifier="toy_pendulum", vrs=VR,
                         model_exchange=model_exchange, name=name, logging_on=logging_on)

    def set(self, **values: float) -> None:
        self.set_values(values)

    def get(self, *names: str) -> list[float]:
        return self.get_values(names)

    def initialize(self, start_time: float = 0.0, stop_time: float | None = None,
                   **parameters: float) -> None:
        self.initialize_with(parameters, start_time, stop_time)


def reference(t: FloatArray, *, L: float = 1.0, m: float = 1.0, damping: float = 0.1,
              g: float = 9.81, tau: float = 0.0, phi0: float = 0.5,
              omega0: float = 0.0) -> FloatArray:
    """The pendulum solved independently with SciPy (DOP853, tolerances 1e-12): (n, 2)."""
    J = m * L**2

    def f(_: float, x: FloatArray) -> list[float]:
        return [x[1], (tau - damping * x[1] - m * g * L * math.sin(x[0])) / J]

    sol = solve_ivp(f, (t[0], t[-1]), [phi0, omega0], t_eval=t, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    assert sol.success
    return np.asarray(sol.y.T, dtype=np.float64)


# ---------------------------------------------------------------------------
# The FMU as a black box
# ---------------------------------------------------------------------------


def test_validate_fmu_reports_no_problems(toy: BuiltFmu) -> None:
    assert validate_fmu(str(toy.path)) == []


def test_only_fmi_functions_are_exported(toy: BuiltFmu) -> None:
    symbols = exported_symbols(toy.binary)
    assert f"fmi{toy.version}DoStep" in symbols
    assert f"fmi{toy.version}GetDirectionalDerivative" in symbols
    assert [s for s in symbols if not s.startswith(f"fmi{toy.version}")] == []


PARAMETERS = {"L": 0.8, "damping": 0.2, "tau": 0.3}


@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_simulation_matches_scipy(toy: BuiltFmu, fmi_type: str) -> None:
    result = simulate_fmu(str(toy.path), fmi_type=fmi_type, stop_time=5.0, output_interval=0.01,
                          start_values=PARAMETERS, relative_tolerance=1e-10,
                          output=["phi", "omega", "E"])
    t = result["time"]
    assert t[-1] == 5.0 and len(t) == 501
    x_ref = reference(t, L=0.8, damping=0.2, tau=0.3)
    error = np.max(np.abs(np.column_stack([result["phi"], result["omega"]]) - x_ref))
    # RK4 with h = 1 ms is accurate to ~1e-12 here; CVode at rtol 1e-10 to ~1e-7.
    assert error < (1e-9 if fmi_type == "CoSimulation" else 1e-6)
    J = 1.0 * 0.8**2
    E = 0.5 * J * result["omega"] ** 2 + 9.81 * 0.8 * (1 - np.cos(result["phi"]))
    np.testing.assert_allclose(result["E"], E, rtol=0, atol=1e-12)


def test_co_simulation_and_model_exchange_agree(toy: BuiltFmu) -> None:
    runs = [simulate_fmu(str(toy.path), fmi_type=kind, stop_time=5.0, output_interval=0.05,
                         start_values=PARAMETERS, relative_tolerance=1e-10,
                         output=["phi", "omega"]) for kind in ("CoSimulation", "ModelExchange")]
    for name in ("phi", "omega"):
        np.testing.assert_allclose(runs[0][name], runs[1][name], rtol=0, atol=1e-6)


def test_fmpy_rebuilds_the_fmu_from_its_sources(toy: BuiltFmu, tmp_path: Path) -> None:
    rebuilt = tmp_path / "rebuilt"
    shutil.copytree(toy.unzipped, rebuilt)
    shutil.rmtree(rebuilt / "binaries")
    (tmp_path / "cmake").mkdir()
    build_platform_binary(str(rebuilt.resolve()), build_dir=str(tmp_path / "cmake"))
    binary = rebuilt / toy.binary.relative_to(toy.unzipped)
    assert [s for s in exported_symbols(binary) if not s.startswith(f"fmi{toy.version}")] == []
    original, again = (simulate_fmu(str(d), stop_time=2.0, output_interval=0.01,
                                    start_values=PARAMETERS, output=["phi", "omega"])
                       for d in (toy.unzipped, rebuilt))
    for name in ("phi", "omega"):
        np.testing.assert_allclose(again[name], original[name], rtol=0, atol=1e-12)


def test_outputs_are_byte_identical_when_generated_again(toy_fmus: dict[int, BuiltFmu],
                                                         tmp_path: Path) -> None:
    renders: list[Callable[[], str]] = [
        lambda: render_fmi2_xml(TABLE, INFO, source_files=("a.c", "b.c")),
        lambda: render_fmi3_xml(TABLE, INFO),
        lambda: render_model_config_h(TABLE, INFO),
        lambda: render_build_description(INFO, source_files=("a.c",)),
    ]
    for render in renders:
        assert render() == render()
    token = instantiation_token(TABLE, INFO)
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-5[0-9a-f]{3}-[0-9a-f]{4}-[0-9a-f]{12}\}", token)
    assert toy_fmus[3].guid == token
    changed = replace(TABLE, variables=tuple(
        replace(v, start=2.0) if v.name == "L" else v for v in TABLE.variables))
    assert instantiation_token(changed, INFO) != token
    # The whole FMU, rebuilt in another directory, is the same bytes.
    again = build_fmu(toy_request(), fmi_version=3, output=tmp_path / "again.fmu",
                      work_dir=tmp_path / "work")
    assert again.read_bytes() == toy_fmus[3].path.read_bytes()
    assert (zip_directory(toy_fmus[3].unzipped, tmp_path / "a.zip").read_bytes()
            == zip_directory(toy_fmus[3].unzipped, tmp_path / "b.zip").read_bytes())


# ---------------------------------------------------------------------------
# Illegal calls: Error (or Discard) with a message, never a crash
# ---------------------------------------------------------------------------


def test_do_step_before_initialization(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        message = inst.fails(lambda: inst.step(0.01))
        expected = f"{inst.fn}DoStep: illegal call in instantiated (allowed in: step"
        assert expected.lower() in message.lower()


def test_fixed_parameter_after_initialization_is_refused(toy: BuiltFmu) -> None:
    set_fn = "SetFloat64" if toy.version == 3 else "SetReal"
    with Instance(toy) as inst:
        inst.initialize()
        inst.set(damping=0.3)  # tunable: fine in Step Mode
        inst.step(0.01)
        message = inst.fails(lambda: inst.set(L=2.0))
        assert f"{inst.fn}{set_fn}: cannot set L (value reference 1) in" in message
        assert "fixed parameter" in message
        # Error moved the instance to FMI 2's error state, FMI 3's Terminated.
        state = "error" if toy.version == 2 else "terminated"
        assert f"illegal call in {state}" in inst.fails(lambda: inst.step(0.01)).lower()


@pytest.mark.parametrize(("name", "value", "expected"), [
    ("tau", math.nan, "tau = nan is not a finite number (value reference 6)"),
    ("tau", math.inf, "tau = inf is not a finite number"),
    ("tau", -math.inf, "tau = -inf is not a finite number"),
    ("L", -1.0, "L = -1 m is outside [0.001, 100] m (value reference 1); the value is not clamped"),
    ("damping", 2e3, "damping = 2000 N.m.s/rad is outside [0, 1000] N.m.s/rad"),
])
def test_non_finite_and_out_of_range_values_are_refused(
    toy: BuiltFmu, name: str, value: float, expected: str
) -> None:
    with Instance(toy) as inst:
        assert expected in inst.fails(lambda: inst.set(**{name: value}))
        inst.fmu.reset()
        inst.initialize()
        if name == "tau":  # inputs are checked in Step Mode too
            assert expected in inst.fails(lambda: inst.set(**{name: value}))


@pytest.mark.parametrize("h", [0.0, -0.01, math.nan, math.inf])
def test_bad_communication_step_sizes(toy: BuiltFmu, h: float) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        message = inst.fails(lambda: inst.step(h))
        assert f"communicationStepSize = {h:.16g}, expected a finite number > 0" in message


def test_communication_point_must_match_the_instance_time(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        inst.step(0.1)
        message = inst.fails(
            lambda: inst.fmu.doStep(currentCommunicationPoint=0.25, communicationStepSize=0.1))
        assert "currentCommunicationPoint = 0.25, expected 0.1 (the end of the previous step)" \
            in message


def test_steps_end_at_the_stop_time(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize(start_time=1.0, stop_time=2.0)
        inst.step(0.75)
        message = inst.fails(lambda: inst.step(0.5))
        assert "the step would end at 2.25, after stopTime = 2" in message


def test_unknown_value_reference(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        get = inst.fmu.getFloat64 if toy.version == 3 else inst.fmu.getReal
        assert "unknown value reference 99 (valueReferences[1])" in inst.fails(lambda: get([1, 99]))


def test_fmi3_array_sizes_must_match(toy_fmus: dict[int, BuiltFmu]) -> None:
    with Instance(toy_fmus[3]) as inst:
        inst.initialize()
        vrs = (fmi3ValueReference * 2)(VR["phi"], VR["omega"])
        values = (fmi3Float64 * 3)()
        message = inst.fails(lambda: inst.fmu.fmi3GetFloat64(inst.fmu.component, vrs, 2, values, 3))
        assert "fmi3GetFloat64: nValues = 3, expected 2" in message


def test_calls_after_terminate(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        inst.step(0.1)
        inst.fmu.terminate()
        assert inst.get("time") == [0.1]  # results stay readable
        assert "illegal call in terminated" in inst.fails(lambda: inst.step(0.1)).lower()
        inst.fmu.reset()
        inst.initialize()
        inst.fmu.terminate()
        assert "illegal call in terminated" in inst.fails(lambda: inst.set(tau=1.0)).lower()
        # that Error moved an FMI 2 instance on to the error state (FMI 3: Terminated)
        state = "error" if toy.version == 2 else "terminated"
        assert f"illegal call in {state}" in inst.fails(inst.fmu.terminate).lower()


def test_fmi2_error_is_a_state_of_its_own(toy_fmus: dict[int, BuiltFmu]) -> None:
    # FMI 2.0.5 section 4.2.4 (Co-Simulation state table): fmi2GetXXXStatus is allowed
    # in terminated, not in error; values stay readable in both (for debugging).
    with Instance(toy_fmus[2]) as inst:
        inst.initialize()
        inst.step(0.1)
        derivatives = (ctypes.c_double * 2)()
        mark = len(inst.log.records)  # FMPy's Co-Simulation class has no GetDerivatives
        get_derivatives = inst.fmu.dll.fmi2GetDerivatives
        get_derivatives.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
        assert get_derivatives(inst.fmu.component, derivatives, 2) == 3  # fmi2Error
        assert "fmi2GetDerivatives: only available in Model Exchange" in inst.log.since(mark)
        flag, real = ctypes.c_int(), ctypes.c_double()
        for call in (lambda: inst.fmu.fmi2GetBooleanStatus(inst.fmu.component, fmi2Terminated,
                                                           ctypes.byref(flag)),
                     lambda: inst.fmu.fmi2GetRealStatus(inst.fmu.component,
                                                        fmi2LastSuccessfulTime,
                                                        ctypes.byref(real))):
            message = inst.fails(call)
            assert "illegal call in error (allowed in: stepComplete, stepFailed, " \
                   "terminated)" in message
        assert inst.get("time") == [pytest.approx(0.1)]  # allowed in error
        assert "illegal call in error" in inst.fails(inst.fmu.terminate)
        inst.fmu.reset()  # and reset leaves it
        inst.initialize()
        inst.step(0.1)
        inst.fmu.terminate()
        status = inst.fmu.fmi2GetRealStatus(inst.fmu.component, fmi2LastSuccessfulTime,
                                            ctypes.byref(real))
        assert status == 0 and real.value == pytest.approx(0.1)  # terminated: allowed


def test_fmi3_get_in_instantiated_gives_start_values(toy_fmus: dict[int, BuiltFmu]) -> None:
    # FMI 3.0 allows fmi3Get{VariableType} in Instantiated (FMI 2 does not): a
    # parameter's start value, then what was set; calculated values come later.
    with Instance(toy_fmus[3]) as inst:
        assert inst.get("L", "phi") == [START["L"], START["phi"]]
        inst.set(L=0.8)
        assert inst.get("L") == [0.8]
        # J is a calculated parameter, E an output with initial="calculated"
        assert "J (value reference 11) has no value in Instantiated: it is calculated by " \
               "the FMU" in inst.fails(lambda: inst.get("J"))
    with Instance(toy_fmus[3]) as inst:
        assert "E (value reference 12) has no value in Instantiated" in inst.fails(
            lambda: inst.get("E"))
    with Instance(toy_fmus[2]) as inst:
        assert "fmi2GetReal: illegal call in instantiated" in inst.fails(lambda: inst.get("L"))


def test_fmi2_input_before_initialization_is_taken_with_a_warning(
        toy_fmus: dict[int, BuiltFmu]) -> None:
    # FMI 2.0.5 section 2.2.7 allows no input to be set before fmi2EnterInitializationMode
    # ("this prevents any changes to the input"), but FMPy (start values) and the FMU
    # Compliance Checker (input files) do it: taken, and with logging on logged as
    # non-conforming. FMI 3.0 lists inputs in Instantiated.
    with Instance(toy_fmus[2], logging_on=True) as inst:
        mark = len(inst.log.records)
        inst.set(tau=0.5)
        assert "fmi2SetReal: non-conforming call: FMI 2 allows no input to be set before " \
               "fmi2EnterInitializationMode (FMI 2.0.5 section 2.2.7); tau = 0.5 is taken " \
               "as its start value" in inst.log.since(mark)
        inst.enter_initialization()
        assert inst.get("tau") == [0.5]
        mark = len(inst.log.records)
        inst.set(tau=0.7)  # Initialization Mode: conforming, no message
        assert "non-conforming" not in inst.log.since(mark)
    with Instance(toy_fmus[3], logging_on=True) as inst:
        mark = len(inst.log.records)
        inst.set(tau=0.5)
        assert inst.get("tau") == [0.5] and "non-conforming" not in inst.log.since(mark)
    with Instance(toy_fmus[2]) as inst:  # logging off: no message
        inst.set(tau=0.5)
        assert inst.log.records == []


def test_set_time_only_in_continuous_time_mode(toy: BuiltFmu) -> None:
    # FMI 2.0.5 section 3.2.3: fmi2SetTime in Event Mode only for a pure discrete-time
    # FMU (condition 8); FMI 3.0.2 section 2.3.5: Event Mode does not list fmi3SetTime.
    event_mode = "eventMode" if toy.version == 2 else "Event Mode"
    with Instance(toy, model_exchange=True) as inst:
        inst.enter_initialization()
        inst.fmu.exitInitializationMode()  # to Event Mode
        assert f"SetTime: illegal call in {event_mode}" in inst.fails(
            lambda: inst.fmu.setTime(0.1))
    with Instance(toy, model_exchange=True) as inst:
        inst.initialize()  # to Continuous-Time Mode
        inst.fmu.setTime(0.1)
        assert inst.get("time") == [0.1]


def test_fmi3_model_exchange_inquiries_in_the_listed_states(
        toy_fmus: dict[int, BuiltFmu]) -> None:
    # FMI 3.0.2 section 2.3: fmi3GetNumberOfContinuousStates and
    # fmi3GetNumberOfEventIndicators are listed in Instantiated and Event Mode only;
    # fmi3GetNominalsOfContinuousStates in Initialization Mode, super state Initialized
    # and Terminated, not in Instantiated.
    nominals = (ctypes.c_double * 2)()
    with Instance(toy_fmus[3], model_exchange=True) as inst:
        assert inst.fmu.getNumberOfContinuousStates() == 2
        assert inst.fmu.getNumberOfEventIndicators() == 0
        assert "fmi3GetNominalsOfContinuousStates: illegal call in Instantiated" in inst.fails(
            lambda: inst.fmu.getNominalsOfContinuousStates(nominals, 2))
    for number_of in ("getNumberOfContinuousStates", "getNumberOfEventIndicators"):
        with Instance(toy_fmus[3], model_exchange=True) as inst:
            inst.enter_initialization()
            inst.fmu.getNominalsOfContinuousStates(nominals, 2)
            assert list(nominals) == [1.0, 1.0]
            assert "illegal call in Initialization Mode (allowed in: Instantiated, Event " \
                   "Mode)" in inst.fails(getattr(inst.fmu, number_of))


def test_free_instance_accepts_null(toy: BuiltFmu) -> None:
    library = ctypes.CDLL(str(toy.binary))
    free_instance = getattr(library, f"fmi{toy.version}FreeInstance")
    free_instance.argtypes = [ctypes.c_void_p]
    free_instance.restype = None
    free_instance(None)


def test_other_variable_types_are_refused_with_a_message(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        if toy.version == 3:
            assert inst.fmu.getInt32([]) == []
            message = inst.fails(lambda: inst.fmu.getInt32([VR["L"]]))
            assert "fmi3GetInt32: value reference 1 (L) is a Float64 variable, not Int32" in message
        else:
            assert inst.fmu.getInteger([]) == []
            message = inst.fails(lambda: inst.fmu.getInteger([VR["L"]]))
            assert "fmi2GetInteger: value reference 1 (L) is a Float64 variable, not Integer" \
                in message


def instantiation_failure(fmu: BuiltFmu, *, guid: str, **options: bool) -> str:
    """Instantiate expecting failure (FMPy raises a bare Exception); return the log."""
    log = Log()
    kwargs = {"guid": guid, "unzipDirectory": str(fmu.unzipped),
              "modelIdentifier": "toy_pendulum", "instanceName": "toy"}
    slave: Any
    if fmu.version == 3:
        slave = FMU3Slave(**kwargs)
        with pytest.raises(Exception, match="Failed to instantiate"):
            slave.instantiate(logMessage=log.fmi3, **options)
    else:
        slave = FMU2Slave(**kwargs)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(log.fmi2)
        with pytest.raises(Exception, match="Failed to instantiate"):
            slave.instantiate(callbacks=callbacks, **options)
    slave.freeLibrary()
    return log.since(0)


def test_wrong_instantiation_token_is_refused(toy: BuiltFmu) -> None:
    message = instantiation_failure(toy, guid="{wrong}")
    assert f"the instantiation token is {{wrong}}, expected {toy.guid}" in message


def test_step_is_discarded_when_the_state_overflows(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:  # Discard explains itself without debug logging
        inst.initialize()
        inst.step(0.01)
        inst.set(tau=1e308)  # the first RK4 stage sum overflows
        if toy.version == 3:
            flags = [ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()]
            last = ctypes.c_double()
            message = inst.fails(lambda: inst.fmu.fmi3DoStep(
                inst.fmu.component, inst.t, 1.0, True, *(ctypes.byref(f) for f in flags),
                ctypes.byref(last)), status=DISCARD)
            assert flags[1].value  # terminateSimulation
            assert last.value == pytest.approx(inst.t, abs=1e-15)
        else:
            message = inst.fails(lambda: inst.step(1.0), status=DISCARD)
            terminated, last = ctypes.c_int(), ctypes.c_double()
            inst.fmu.fmi2GetBooleanStatus(inst.fmu.component, fmi2Terminated,
                                          ctypes.byref(terminated))
            inst.fmu.fmi2GetRealStatus(inst.fmu.component, fmi2LastSuccessfulTime,
                                       ctypes.byref(last))
            assert terminated.value == 1
            assert last.value == pytest.approx(0.01, abs=1e-15)
        assert "(not finite); the step is not taken" in message
        assert math.isfinite(inst.get("omega")[0])  # the last good state is kept
        assert "illegal call" in inst.fails(lambda: inst.fmu.doStep(
            currentCommunicationPoint=inst.t, communicationStepSize=0.01))


@pytest.mark.parametrize(("call", "expected"), [
    (lambda f: f.enterStepMode(), "fmi3EnterStepMode: illegal call in Step Mode"),
    (lambda f: f.getOutputDerivatives([7], [1]), "maxOutputDerivativeOrder = 0"),
    (lambda f: f.getClock([7]), "fmi3GetClock: illegal call in Step Mode"),
    (lambda f: f.enterConfigurationMode(), "the FMU has no structural parameters"),
    (lambda f: f.fmi3GetNumberOfContinuousStates(f.component, ctypes.byref(ctypes.c_size_t())),
     "fmi3GetNumberOfContinuousStates: only available in Model Exchange; this instance is "
     "Co-Simulation"),
    (lambda f: f.setDebugLogging(True, ["logNonsense"]),
     'unknown log category "logNonsense" (categories[0]); expected one of logEvents'),
    (lambda f: f.fmi3GetNumberOfVariableDependencies(f.component, 7,
                                                     ctypes.byref(ctypes.c_size_t())),
     "providesPerElementDependencies = false"),
])
def test_fmi3_functions_the_fmu_does_not_provide(
    toy_fmus: dict[int, BuiltFmu], call: Callable[[Any], object], expected: str
) -> None:
    with Instance(toy_fmus[3]) as inst:
        inst.initialize()
        assert expected in inst.fails(lambda: call(inst.fmu))


def test_fmi3_event_mode_in_co_simulation_is_refused(toy_fmus: dict[int, BuiltFmu]) -> None:
    message = instantiation_failure(toy_fmus[3], guid=toy_fmus[3].guid, eventModeUsed=True)
    assert "eventModeUsed = true, but the FMU declares hasEventMode = false" in message


# ---------------------------------------------------------------------------
# Instances, FMU state, reset, logging
# ---------------------------------------------------------------------------


def trajectory(inst: Instance, n: int, h: float = 0.01) -> list[list[float]]:
    rows = []
    for _ in range(n):
        inst.step(h)
        rows.append(inst.get("time", "phi", "omega", "E"))
    return rows


def test_interleaved_instances_equal_each_alone(toy: BuiltFmu) -> None:
    params = [{"L": 1.0, "damping": 0.1}, {"L": 2.0, "damping": 0.5, "tau": 0.2}]
    alone = []
    for p in params:
        with Instance(toy) as inst:
            inst.initialize(**p)
            alone.append(trajectory(inst, 60))
    with Instance(toy, name="a") as a, Instance(toy, name="b") as b:
        a.initialize(**params[0])
        b.initialize(**params[1])
        together: list[list[list[float]]] = [[], []]
        for _ in range(60):
            for k, inst in enumerate((a, b)):
                together[k] += trajectory(inst, 1)
    assert together == alone
    assert alone[0] != alone[1]


def test_fmu_state_rollback_and_serialization_are_exact(toy: BuiltFmu) -> None:
    # FMPy's FMU2 classes alias the FMI 3 spellings (getFMUState for fmi2GetFMUstate).
    with Instance(toy) as inst, Instance(toy, name="other") as other:
        inst.initialize(tau=0.4)
        trajectory(inst, 20)
        state = inst.fmu.getFMUState()
        t_saved = inst.t
        first = trajectory(inst, 30)
        inst.fmu.setFMUState(state)
        inst.t = t_saved
        assert trajectory(inst, 30) == first
        data = inst.fmu.serializeFMUState(state)
        inst.fmu.freeFMUState(state)
        # A fresh instance picks up the serialized state, mode and time included.
        restored = other.fmu.deserializeFMUState(data)
        other.fmu.setFMUState(restored)
        other.t = t_saved
        assert trajectory(other, 30) == first
        other.fmu.freeFMUState(restored)
        deserialize = other.fmu.deserializeFMUState
        corrupt = b"X" + data[1:]
        assert "wrong magic number" in other.fails(lambda: deserialize(corrupt))
        other.fmu.reset()
        message = other.fails(lambda: deserialize(data[:-8]))
        assert f"size = {len(data) - 8}, expected {len(data)}" in message


HARNESS = Path(__file__).parent / "harness" / "free_state_itself.c"


@pytest.fixture(scope="module")
def free_state_harness(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The C importer of ``harness/free_state_itself.c``, built with ASan and UBSan."""
    from armcosim.models.fmu_package import fmi_headers_dir

    exe = tmp_path_factory.mktemp("harness") / "free_state_itself"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-g",
                    "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
                    "-I", str(fmi_headers_dir()), str(HARNESS), "-o", str(exe), "-ldl"],
                   check=True, capture_output=True, text=True)
    return exe


def test_freeing_the_state_itself_as_fmusim_does_is_recognised(
        toy: BuiltFmu, free_state_harness: Path) -> None:
    # fmusim 0.0.39 passes the FMU state where the standard asks for its address; the
    # FMU recognises its own state there, frees it (once: ASan would see a double free
    # or a leak), returns OK and says the call was non-conforming.
    run = subprocess.run([str(free_state_harness), str(toy.version), str(toy.binary),
                          toy.guid], capture_output=True, text=True, timeout=60,
                         env={"ASAN_OPTIONS": "detect_leaks=1", "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stdout + run.stderr
    lines = run.stdout.splitlines()
    free_itself = [ln for ln in lines if "(state itself)" in ln]
    assert len(free_itself) == 3 and all(ln.endswith(" 0") for ln in free_itself), lines
    warnings = [ln for ln in lines if "non-conforming call" in ln]
    assert len(warnings) == 3 and all("[1 logStatusWarning]" in ln for ln in warnings)
    assert "state after free: NULL" in lines
    assert "ERROR: AddressSanitizer" not in run.stderr and "runtime error" not in run.stderr


def test_reset_then_initialize_reproduces_the_first_run(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize(L=0.7, damping=0.3, tau=0.1)
        first = trajectory(inst, 40)
        inst.fmu.terminate()
        inst.fmu.reset()
        inst.enter_initialization()
        assert inst.get("L", "damping", "tau", "phi") == [START["L"], START["damping"],
                                                          START["tau"], START["phi"]]
        inst.fmu.reset()
        inst.initialize(L=0.7, damping=0.3, tau=0.1)
        assert trajectory(inst, 40) == first


def test_debug_logging_categories_filter_messages(toy: BuiltFmu) -> None:
    with Instance(toy) as inst:
        inst.initialize()
        inst.step(0.01)
        assert inst.log.records == []  # loggingOn = false: nothing but errors
        inst.fmu.setDebugLogging(True, ["logEvents"])
        mark = len(inst.log.records)
        inst.fmu.setDebugLogging(True, ["logAll"])
        inst.step(0.01)
        assert inst.log.categories(mark) == {"logAll"}
        assert f"{inst.fn}DoStep: t = 0.01, h = 0.01: 10 internal steps of 0.001 s" \
            in inst.log.since(mark)
        inst.fmu.setDebugLogging(False, [])
        inst.fmu.setDebugLogging(True, ["logEvents"])
        mark = len(inst.log.records)
        inst.step(0.01)
        inst.fmu.terminate()
        assert inst.log.categories(mark) == {"logEvents"}
        assert "Terminate: " in inst.log.since(mark)
        inst.fmu.setDebugLogging(False, ["logStatusError", "logEvents"])
        mark = len(inst.log.records)
        with pytest.raises(FMICallException):
            inst.step(0.01)
        assert inst.log.since(mark) == ""  # errors switched off too
    with Instance(toy, logging_on=True) as inst:
        assert "instantiated toy for Co-Simulation" in inst.log.since(0)


def test_fmi2_messages_are_safe_for_printf_style_loggers(toy: BuiltFmu) -> None:
    # FMI 2 declares the logger's message a printf format: a '%' from the importer's own
    # input must reach it doubled. FMI 3 passes messages verbatim.
    with Instance(toy) as inst:
        message = inst.fails(lambda: inst.fmu.setDebugLogging(True, ["50%s"]))
        assert ('"50%%s"' if toy.version == 2 else '"50%s"') in message


def test_variable_communication_steps_land_exactly(toy: BuiltFmu) -> None:
    steps = [0.0105, 0.0001, 0.25, 0.003, 0.0005, 0.7359, 1e-3, 0.5]
    with Instance(toy) as inst:
        inst.initialize(tau=0.3)
        t = 0.0
        for h in steps:
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = t + h
            assert inst.get("time")[0] == t  # exactly the end of the step
        x = inst.get("phi", "omega")
    x_ref = reference(np.array([0.0, t]), tau=0.3)[-1]
    assert np.max(np.abs(np.array(x) - x_ref)) < 1e-9


# ---------------------------------------------------------------------------
# Model exchange
# ---------------------------------------------------------------------------


def test_model_exchange_states_derivatives_and_jacobian(toy: BuiltFmu) -> None:
    with Instance(toy, model_exchange=True) as inst:
        inst.initialize(tau=0.2)
        fmu = inst.fmu
        x = (ctypes.c_double * 2)(0.3, -0.2)
        dx = (ctypes.c_double * 2)()
        nominals = (ctypes.c_double * 2)()
        fmu.setTime(0.5)
        fmu.setContinuousStates(x, 2)
        (fmu.getContinuousStateDerivatives if toy.version == 3 else fmu.getDerivatives)(dx, 2)
        fmu.getNominalsOfContinuousStates(nominals, 2)
        assert list(nominals) == [1.0, 1.0]
        assert inst.get("phi", "omega", "time") == [0.3, -0.2, 0.5]  # state order of the XML
        accel = (0.2 - 0.1 * -0.2 - 9.81 * math.sin(0.3)) / 1.0
        assert list(dx) == pytest.approx([-0.2, accel], abs=1e-15)
        assert inst.get("der(phi)", "der(omega)") == pytest.approx(list(dx), abs=1e-15)
        if toy.version == 3:  # listed in Instantiated and Event Mode only
            fmu.enterEventMode()
            assert fmu.getNumberOfContinuousStates() == 2
            assert fmu.getNumberOfEventIndicators() == 0
            fmu.enterContinuousTimeMode()
        knowns = [VR["phi"], VR["omega"], VR["tau"]]
        unknowns = [VR["der(phi)"], VR["der(omega)"], VR["E"]]
        jacobian = np.array([
            fmu.getDirectionalDerivative(unknowns, knowns, list(seed))
            for seed in np.eye(3)
        ]).T
        expected = np.array([[0.0, 1.0, 0.0],
                             [-9.81 * math.cos(0.3), -0.1, 1.0],
                             [9.81 * math.sin(0.3), -0.2, 0.0]])
        np.testing.assert_allclose(jacobian, expected, rtol=0, atol=1e-14)
        wrong = inst.fails(lambda: fmu.getDirectionalDerivative([VR["E"]], [VR["L"]], [1.0]))
        assert "knowns[0] = L (value reference 1), expected a state" in wrong


def test_fmu_without_directional_derivatives(tmp_path: Path) -> None:
    info = replace(INFO, provides_directional_derivatives=False)
    request = replace(toy_request(), info=info)
    path = build_fmu(request, fmi_version=3, output=tmp_path / "plain.fmu", work_dir=tmp_path)
    assert validate_fmu(str(path)) == []
    assert "providesDirectionalDerivatives" not in render_fmi3_xml(TABLE, info)
    assert "providesDirectionalDerivative" not in render_fmi2_xml(TABLE, info)
    unzipped = Path(extract(str(path), str(tmp_path / "unzipped")))
    fmu = BuiltFmu(3, path, unzipped, read_model_description(str(path)).guid)
    with Instance(fmu, model_exchange=True) as inst:
        inst.initialize()
        message = inst.fails(
            lambda: inst.fmu.getDirectionalDerivative([VR["E"]], [VR["phi"]], [1.0]))
        assert "the FMU does not provide directional derivatives" in message


def test_wrong_number_of_states_is_refused(toy: BuiltFmu) -> None:
    with Instance(toy, model_exchange=True) as inst:
        inst.initialize()
        x = (ctypes.c_double * 3)()
        assert "nContinuousStates = 3, expected 2" in inst.fails(
            lambda: inst.fmu.setContinuousStates(x, 3))


# ---------------------------------------------------------------------------
# The variable table itself
# ---------------------------------------------------------------------------


def test_inconsistent_tables_list_every_problem() -> None:
    with pytest.raises(VariableTableError) as info:
        VariableTable("bad", (
            Variable("time", 0, "independent"),
            Variable("k", 1, "parameter", "fixed"),
            Variable("x", 1, "output", "continuous", initial="exact", start=5.0, max_value=1.0),
            Variable("y", 2, "output", "continuous", unit="furlong"),
            Variable("der(z)", 3, "local", "continuous", derivative_of="z"),
            Variable("2bad", 4, "local", "continuous"),
        ))
    problems = "\n".join(info.value.problems)
    for expected in ("'k': a start value is required",
                     "'x': value reference 1 is also 'k'",
                     "'x': start 5.0 outside [-inf, 1.0]",
                     "'y': unit 'furlong' is not defined",
                     "'der(z)': derivative_of 'z' is unknown",
                     "'2bad': not a structured FMI name"):
        assert expected in problems

