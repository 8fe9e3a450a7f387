"""``fmu``: the arm FMU stepped through FMPy's low-level API (FMI 2 or FMI 3 co-simulation).

FMPy loads, instantiates, initialises, resets and frees the FMU. The three calls of a
servo step (set ``tau[1..6]`` in :meth:`write_torque`, ``doStep`` and get ``q``, ``qd``,
``qdd`` in :meth:`advance`) take the raw ctypes path: function objects of the FMU's
library of our own (``dll[name]``: FMPy's, with its declared ``argtypes``, stay as FMPy
made them), called without ``argtypes`` on arguments built once: the pointers
(instance, value-reference arrays, buffers, doStep's flags) as ``byref`` objects, which
ctypes passes as they are, the ``size_t`` counts and the step's ``fmi3Float64`` time
(the one value updated per step) as ctypes values of the FMI types, and the values
passed where they already live: the torque from the backend's own buffer, the
outputs into a buffer whose views are ``state.q``, ``qd``, ``qdd``. Why: FMPy's wrapper
methods convert, check and log each call (``bench/loop.py`` measures the set + doStep +
get of the three paths side by side); its typed function objects still convert every
argument through ``argtypes``; this path converts nothing and copies nothing, with the
prototype fixed by the FMI standard's headers. Status codes above Warning raise
``BackendIOError`` naming the FMI function.
"""

from __future__ import annotations

import ctypes
import logging
import math
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armcosim.models.arm import Arm, arm_from_spec
from armcosim.models.clib import pointer_arg
from armcosim.models.robot import N_JOINTS, RobotSpec

from ..errors import BackendInitError, BackendIOError, ConfigError
from .base import ArmBackend, internal_steps

log = logging.getLogger("armcosim.backends.fmu")

_OUTPUTS = [f"{c}[{j}]" for c in ("q", "qd", "qdd") for j in range(1, N_JOINTS + 1)]
_INPUTS = [f"tau[{j}]" for j in range(1, N_JOINTS + 1)]
_Call = tuple[Any, tuple[Any, ...]]  # a raw FMI function object and its prebuilt arguments


def default_fmu_path(spec: RobotSpec, fmi: int) -> Path:
    """Where ``armcosim build`` puts a robot's FMU (built now if missing or stale)."""
    from armcosim.models.fmu_build import ensure_fmu

    return ensure_fmu(spec, fmi_version=fmi)


class FmuBackend(ArmBackend):
    """The arm FMU in co-simulation, in torque mode.

    Parameters
    ----------
    spec, period, t0:
        See :class:`ArmBackend`; ``period`` is the communication step, s.
    fmu:
        Path of the ``.fmu`` (default: the robot's FMU under ``build/fmu``, built if needed).
    fmi:
        FMI version of the default FMU, 2 or 3.
    h_internal:
        The FMU's internal RK4 step, s (``period`` must be a whole multiple of it).
    q0, qd0:
        Initial state (6,); default: the middle of each joint's range, at rest.
    parameters:
        Extra start values by FMU variable name, e.g. ``{"m[6]": 2.5}``.
    """

    name = "fmu"

    def __init__(
        self,
        spec: RobotSpec,
        *,
        period: float,
        t0: float = 0.0,
        fmu: str | Path | None = None,
        fmi: int = 3,
        h_internal: float = 1e-3,
        q0: ArrayLike | None = None,
        qd0: ArrayLike | None = None,
        parameters: dict[str, float] | None = None,
    ) -> None:
        super().__init__(spec, period=period, t0=t0)
        if fmi not in (2, 3):
            raise ConfigError(f"backend_options.fmi = {fmi!r}: expected 2 or 3")
        internal_steps(self.period, h_internal, "backend_options.h_internal")
        from fmpy import extract, read_model_description

        path = Path(fmu) if fmu is not None else default_fmu_path(spec, fmi)
        if not path.exists():
            raise ConfigError(f"backend_options.fmu = {str(path)!r}: no such file (build it with "
                              "armcosim build, or name an existing .fmu)")
        try:
            md = read_model_description(str(path))
        except Exception as err:
            raise ConfigError(f"backend_options.fmu = {str(path)!r}: not a readable FMU "
                              f"({err})") from err
        self.fmi = 3 if md.fmiVersion.startswith("3") else 2
        if md.coSimulation is None:
            raise BackendInitError(f"{path}: the FMU has no co-simulation interface")
        self.model_description = md
        self.vrs = {v.name: v.valueReference for v in md.modelVariables}
        missing = [n for n in _INPUTS + _OUTPUTS if n not in self.vrs]
        if missing:
            raise ConfigError(f"backend_options.fmu = {str(path)!r}: not an armcosim arm FMU "
                              f"(missing {missing[:3]})")
        _check_same_robot(md, spec, path, set(parameters or {}))
        self.arm: Arm = arm_from_spec(spec)  # the same model, for model-based control
        q_init = spec.qlim.mean(axis=1) if q0 is None else np.asarray(q0, dtype=float)
        qd_init = np.zeros(N_JOINTS) if qd0 is None else np.asarray(qd0, dtype=float)
        for label, v in (("q0", q_init), ("qd0", qd_init)):
            if v.shape != (N_JOINTS,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{label} = {v!r}: expected {N_JOINTS} finite numbers")
        start = {f"q0[{j + 1}]": float(q_init[j]) for j in range(N_JOINTS)}
        start |= {f"qd0[{j + 1}]": float(qd_init[j]) for j in range(N_JOINTS)}
        start["h_internal"] = float(h_internal)
        for key, value in (parameters or {}).items():
            if key not in self.vrs:
                raise ConfigError(f"backend_options.parameters.{key}: not a variable of {path}")
            start[key] = float(value)
        self._start = start
        self._path = path
        self._unzipdir = extract(str(path))
        try:
            self._open(md, start)
        except Exception:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise
        self._read_outputs()

    def _open(self, md: Any, start: dict[str, float]) -> None:
        ident = md.coSimulation.modelIdentifier
        uint = ctypes.c_uint32
        self._vr_in = (uint * N_JOINTS)(*(self.vrs[n] for n in _INPUTS))
        self._vr_out = (uint * len(_OUTPUTS))(*(self.vrs[n] for n in _OUTPUTS))
        self._buf_out = (ctypes.c_double * len(_OUTPUTS))()
        self._out = np.ctypeslib.as_array(self._buf_out)
        # the state's arrays are views of the output buffer: a get is the whole update
        for i, name in enumerate(("q", "qd", "qdd")):
            setattr(self.state, name, self._out[i * N_JOINTS:(i + 1) * N_JOINTS])
        self.state.stacked = self._out.reshape(3, N_JOINTS)
        names = list(start)
        vr_start = (uint * len(names))(*(self.vrs[n] for n in names))
        val_start = (ctypes.c_double * len(names))(*(start[n] for n in names))
        try:
            if self.fmi == 3:
                from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

                fmu3 = FMU3Slave(guid=md.instantiationToken, unzipDirectory=self._unzipdir,
                                 modelIdentifier=ident, instanceName="armcosim")
                fmu3.instantiate()
                fmu3.enterInitializationMode(startTime=self.t0)
                fmu3.fmi3SetFloat64(fmu3.component, vr_start, len(names), val_start, len(names))
                fmu3.exitInitializationMode()
                self._fmu: Any = fmu3
                self._flags = [fmi3Boolean() for _ in range(3)]
                self._last = fmi3Float64()
                # FMPy's typed function object: for the read-back of `commanded` only
                self._get = fmu3._functions["fmi3GetFloat64"]
            else:
                from fmpy.fmi2 import FMU2Slave

                fmu2 = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                                 modelIdentifier=ident, instanceName="armcosim")
                fmu2.instantiate()
                fmu2.setupExperiment(startTime=self.t0)
                fmu2.enterInitializationMode()
                fmu2.fmi2SetReal(fmu2.component, vr_start, len(names), val_start)
                fmu2.exitInitializationMode()
                self._fmu = fmu2
                self._get = fmu2._functions["fmi2GetReal"]
        except Exception as err:
            raise BackendInitError(f"opening the FMU failed: {err}") from err
        self._c = self._fmu.component
        self._raw_calls()

    def _raw_calls(self) -> None:
        """The per-step calls: raw function objects and their prebuilt arguments."""
        dll = self._fmu.dll
        prefix = "fmi3" if self.fmi == 3 else "fmi2"
        names = ("SetFloat64", "DoStep", "GetFloat64") if self.fmi == 3 else \
            ("SetReal", "DoStep", "GetReal")
        try:
            # dll[...] is a new function object each time (getattr would be FMPy's)
            raw_set, raw_step, raw_get = (dll[prefix + n] for n in names)
        except AttributeError as err:
            raise BackendInitError(f"{self._path}: {err}") from err
        # pointers as byref objects (clib.pointer_arg), which ctypes passes as they are:
        # the instance, the value-reference arrays, the buffers, the doStep flags
        inst = pointer_arg(ctypes.c_void_p(self._c).value or 0)
        vr_in, vr_out = ctypes.byref(self._vr_in), ctypes.byref(self._vr_out)
        buf_out = ctypes.byref(self._buf_out)
        n_in, n_out = ctypes.c_size_t(N_JOINTS), ctypes.c_size_t(len(_OUTPUTS))
        tau_p = pointer_arg(self._tau.ctypes.data)  # ArmBackend's checked torque
        self._t_c = ctypes.c_double(self.t0)  # fmi3Float64 / fmi2Real, set per step
        h = ctypes.c_double(self.period)
        self._set_call: _Call
        self._get_call: _Call
        self._step_call: _Call
        if self.fmi == 3:
            self._set_call = (raw_set, (inst, vr_in, n_in, tau_p, n_in))
            self._get_call = (raw_get, (inst, vr_out, n_out, buf_out, n_out))
            flags = [ctypes.byref(f) for f in self._flags]
            self._step_call = (raw_step, (inst, self._t_c, h, ctypes.c_bool(True), *flags,
                                          ctypes.byref(self._last)))
        else:
            self._set_call = (raw_set, (inst, vr_in, n_in, tau_p))
            self._get_call = (raw_get, (inst, vr_out, n_out, buf_out))
            self._step_call = (raw_step, (inst, self._t_c, h, ctypes.c_int(1)))
        self._names = tuple(prefix + n for n in names)

    def reset(self, *, q0: ArrayLike | None = None, qd0: ArrayLike | None = None,
              parameters: Mapping[str, float] | None = None) -> None:
        """Start over at ``t0`` without unzipping or instantiating again (``fmiReset``).

        Every variable goes back to its start value; then the initial state (``q0``,
        ``qd0``, default: as when opened), ``h_internal``, the parameters given when
        opened and ``parameters`` (by FMU variable name) are set in initialisation mode.
        Raises ``BackendIOError`` once shut down or if the FMU refuses.
        """
        self._check_open("reset")
        start = dict(self._start)
        for label, value in (("q0", q0), ("qd0", qd0)):
            if value is None:
                continue
            v = np.asarray(value, dtype=float)
            if v.shape != (N_JOINTS,) or not np.all(np.isfinite(v)):
                raise ConfigError(f"{label} = {v!r}: expected {N_JOINTS} finite numbers")
            start |= {f"{label}[{j + 1}]": float(v[j]) for j in range(N_JOINTS)}
        for key, value in (parameters or {}).items():
            if key not in self.vrs:
                raise ConfigError(f"parameters.{key}: not a variable of {self._path}")
            start[key] = float(value)
        uint = ctypes.c_uint32
        names = list(start)
        vr = (uint * len(names))(*(self.vrs[n] for n in names))
        val = (ctypes.c_double * len(names))(*(start[n] for n in names))
        fmu = self._fmu
        try:
            fmu.reset()
            if self.fmi == 3:
                fmu.enterInitializationMode(startTime=self.t0)
                fmu.fmi3SetFloat64(fmu.component, vr, len(names), val, len(names))
            else:
                fmu.setupExperiment(startTime=self.t0)
                fmu.enterInitializationMode()
                fmu.fmi2SetReal(fmu.component, vr, len(names), val)
            fmu.exitInitializationMode()
        except Exception as err:
            raise BackendIOError(f"resetting the FMU {self._path} failed: {err}") from err
        self.k = 0
        self._enabled = False
        self._tau[:] = 0.0
        self._read_outputs()
        self.state.t = self.t

    def _check(self, status: int, what: str) -> None:
        if status > 1:  # above Warning
            raise BackendIOError(f"{what} returned status {status} at t = {self.t!r} s")

    def _read_outputs(self) -> None:
        """q, qd, qdd from the FMU into the state's buffer: fresh feedback."""
        fn, args = self._get_call
        status = fn(*args)
        if status > 1:
            self._check(status, self._names[2])
        self.state.age = 0

    def _read_state_internal(self) -> None:
        # nothing to read: the state is the output buffer, and its time is set where the
        # time moves (opening, reset, advance)
        return None

    @property
    def commanded(self) -> NDArray[np.float64]:
        """The FMU's tau inputs, read back from the FMU (fmi3GetFloat64 / fmi2GetReal)."""
        buf = (ctypes.c_double * N_JOINTS)()
        if self.fmi == 3:
            self._check(self._get(self._c, self._vr_in, N_JOINTS, buf, N_JOINTS),
                        "fmi3GetFloat64")
        else:
            self._check(self._get(self._c, self._vr_in, N_JOINTS, buf), "fmi2GetReal")
        return np.array(buf)

    def _write_torque_internal(self, tau: NDArray[np.float64]) -> None:
        # tau is ArmBackend's own buffer, which the prebuilt call points at
        fn, args = self._set_call
        status = fn(*args)
        if status > 1:
            self._check(status, self._names[0])

    def _advance_internal(self) -> None:
        k = self.k
        self._t_c.value = self.t0 + k * self.period  # self.t, without the property's call
        fn, args = self._step_call
        status = fn(*args)
        if status > 1:
            self._check(status, self._names[1])
        self._read_outputs()
        self.state.t = self.t0 + (k + 1) * self.period  # ArmBackend.advance increments k next

    def _shutdown_internal(self) -> None:
        try:
            self._fmu.terminate()
        except Exception as err:
            log.warning("fmiTerminate failed during shutdown: %s", err)
        try:
            self._fmu.freeInstance()
        finally:
            shutil.rmtree(self._unzipdir, ignore_errors=True)


def _check_same_robot(md: Any, spec: RobotSpec, path: Path, overridden: set[str]) -> None:
    """Refuse an FMU built for another robot: its parameters' start values are that
    robot's (every robot parameter is an FMU parameter with the robot file's value)."""
    from armcosim.models.params import param_table, robot_params

    starts = {v.name: v.start for v in md.modelVariables}
    p = robot_params(spec)
    differ: list[str] = []
    for info in param_table():
        if info.name in overridden:
            continue
        have = starts.get(info.name)
        want = float(p[info.index])
        if have is None:
            differ.append(f"{info.name} missing")
        elif not math.isclose(float(have), want, rel_tol=1e-12, abs_tol=1e-15):
            differ.append(f"{info.name} = {float(have):.6g} in the FMU, {want:.6g} in "
                          f"{spec.name}")
    if differ:
        built_for = str(md.modelName).removeprefix("armcosim.")
        raise BackendInitError(
            f"backend_options.fmu = {str(path)!r} was built for robot {built_for!r}, the run's "
            f"robot is {spec.name!r} ({spec.arm_type}): {len(differ)} robot parameter(s) "
            f"differ ({'; '.join(differ[:3])}{', ...' if len(differ) > 3 else ''}); build "
            f"this robot's FMU (armcosim build --robot {spec.name}) or leave "
            "backend_options.fmu unset")
