"""One FMU instance through FMPy's low-level classes, one API for FMI 2 and FMI 3.

Shared by the toy-wrapper tests and the arm FMU tests: instantiation with a log
callback that captures every message, value access by name, initialisation in
both versions and interfaces, stepping with the importer's own time bookkeeping,
and :meth:`FmpyInstance.fails` for the "illegal call returns Error and logs why"
checks.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from armcosim.models.fmpy_logging import fmi2_callbacks

OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3


@dataclass
class Log:
    """Captures the FMU's log callback: (status, category, message) per call."""

    records: list[tuple[int, str, str]] = field(default_factory=list)

    def fmi3(self, env: object, status: int, category: bytes, message: bytes) -> None:
        self.records.append((status, category.decode(), message.decode()))

    def fmi2(self, env: object, name: bytes, status: int, category: bytes,
             message: bytes) -> None:
        self.records.append((status, category.decode(), message.decode()))

    def since(self, mark: int) -> str:
        return "\n".join(m for _, _, m in self.records[mark:])

    def categories(self, mark: int = 0) -> set[str]:
        return {c for _, c, _ in self.records[mark:]}


def exported_symbols(binary: Path) -> list[str]:
    """Dynamic symbols the binary defines (``nm -D --defined-only``)."""
    out = subprocess.run(["nm", "-D", "--defined-only", str(binary)], capture_output=True,
                         text=True, check=True).stdout
    return [line.split()[-1] for line in out.splitlines() if line.strip()]


class FmpyInstance:
    """An instantiated FMU (Co-Simulation or Model Exchange) in FMI 2 or FMI 3.

    Parameters
    ----------
    version:
        2 or 3.
    unzipped, token, identifier:
        The extracted FMU, its GUID / instantiation token and model identifier.
    vrs:
        Value reference by variable name.
    """

    def __init__(self, *, version: int, unzipped: Path, token: str, identifier: str,
                 vrs: Mapping[str, int], model_exchange: bool = False, name: str = "fmu",
                 logging_on: bool = False) -> None:
        self.version = version
        self.fn = f"fmi{version}"
        self.model_exchange = model_exchange
        self.vrs = vrs
        self.log = Log()
        kwargs = {"guid": token, "unzipDirectory": str(unzipped),
                  "modelIdentifier": identifier, "instanceName": name}
        self.fmu: Any
        if version == 3:
            self.fmu = (FMU3Model if model_exchange else FMU3Slave)(**kwargs)
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self.log.fmi3)
        else:
            self.fmu = (FMU2Model if model_exchange else FMU2Slave)(**kwargs)
            # kept on the instance: the FMU holds pointers to these for its lifetime
            self.callbacks = fmi2_callbacks(self.log.fmi2)
            self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        self.t = 0.0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.fmu.freeInstance()

    def set_values(self, values: Mapping[str, float]) -> None:
        vrs, vals = [self.vrs[k] for k in values], [float(x) for x in values.values()]
        if self.version == 3:
            self.fmu.setFloat64(vrs, vals)
        else:
            self.fmu.setReal(vrs, vals)

    def get_values(self, names: Sequence[str]) -> list[float]:
        vrs = [self.vrs[n] for n in names]
        values = self.fmu.getFloat64(vrs) if self.version == 3 else self.fmu.getReal(vrs)
        return [float(v) for v in values]

    def enter_initialization(self, start_time: float = 0.0,
                             stop_time: float | None = None) -> None:
        if self.version == 3:
            self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        else:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.fmu.enterInitializationMode()
        self.t = start_time

    def initialize_with(self, parameters: Mapping[str, float] | None = None,
                        start_time: float = 0.0, stop_time: float | None = None) -> None:
        """Set ``parameters``, run initialisation, and (ME) enter continuous-time mode."""
        if parameters:
            self.set_values(parameters)
        self.enter_initialization(start_time, stop_time)
        self.fmu.exitInitializationMode()
        if self.model_exchange:
            if self.version == 3:
                self.fmu.updateDiscreteStates()
            else:
                self.fmu.newDiscreteStates()
            self.fmu.enterContinuousTimeMode()

    def step(self, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h  # an importer's own bookkeeping; the FMU checks it against its time

    def fails(self, call: Callable[[], object], status: int = ERROR) -> str:
        """Run ``call``, expect FMPy to raise with ``status``; return what the FMU logged."""
        mark = len(self.log.records)
        with pytest.raises(FMICallException) as info:
            call()
        assert info.value.status == status, self.log.since(mark)
        message = self.log.since(mark)
        assert message, "the FMU failed without a message"
        return message
