"""Shared helpers of the arm FMU tests: building the FMUs once, driving an instance.

The FMUs come from :func:`armcosim.models.fmu_build.ensure_fmu` (the product's own
content-hash cache under ``build/``), so a warm test session builds nothing.
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from numpy.typing import NDArray

from armcosim.models.fmu_build import ensure_fmu
from armcosim.models.robot import RobotSpec, load_robot_spec, robot_names
from tests.fmu.fmpy_driver import (
    DISCARD,
    ERROR,
    OK,
    WARNING,
    FmpyInstance,
    Log,
    exported_symbols,
)

ROBOTS = ("puma560", *sorted(n for n in robot_names() if n.startswith("example_")))
VERSIONS = (2, 3)
N = 6
Q = [f"q[{j}]" for j in range(1, N + 1)]
QD = [f"qd[{j}]" for j in range(1, N + 1)]
QDD = [f"qdd[{j}]" for j in range(1, N + 1)]
TAU = [f"tau[{j}]" for j in range(1, N + 1)]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BuiltArm:
    """One built arm FMU, unzipped once for the session."""

    robot: str
    version: int
    path: Path
    unzipped: Path
    token: str
    identifier: str
    vrs: dict[str, int]
    spec: RobotSpec

    @property
    def binary(self) -> Path:
        platform = "linux64" if self.version == 2 else "x86_64-linux"
        return self.unzipped / "binaries" / platform / f"{self.identifier}.so"

    @property
    def id(self) -> str:
        return f"{self.robot}-fmi{self.version}"


def build_arm(robot: str, version: int, root: Path) -> BuiltArm:
    """Build (or reuse) the FMU of ``robot`` and unzip it below ``root``."""
    path = ensure_fmu(robot, fmi_version=2 if version == 2 else 3)
    unzipped = Path(extract(str(path), str(root / f"{robot}_fmi{version}")))
    md = read_model_description(str(path))
    token = md.guid if version == 2 else md.instantiationToken
    identifier = md.coSimulation.modelIdentifier
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return BuiltArm(robot, version, path, unzipped, token, identifier, vrs,
                    load_robot_spec(robot))


_LAUNCHER = """\
#!{python}
# Compiler launcher for the rebuild tests (like ccache): a translation unit whose
# preprocessed text and code-generation flags were compiled before in this session
# reuses that object. Anything that is not a plain "-c SOURCE -o OBJECT" runs as is.
import hashlib, os, shutil, subprocess, sys
cache = {cache!r}
args = sys.argv[1:]
if "-c" not in args or "-o" not in args:
    os.execvp(args[0], args)
out = args[args.index("-o") + 1]
pre = list(args)
pre[pre.index("-c")] = "-E"
pre[pre.index("-o") + 1] = out + ".i"
pre.insert(1, "-P")  # no line markers: they name the directory
subprocess.run(pre, check=True)  # also writes the dependency file (-MD -MF)
flags, skip = [], False
for a in args:
    if skip:
        skip = False
    elif a in ("-o", "-MT", "-MF", "-c"):
        skip = True
    elif a != "-MD" and not a.startswith(("-D", "-I")):
        flags.append(a)
with open(out + ".i", "rb") as fh:
    key = hashlib.sha256(fh.read() + "\\0".join(flags).encode()).hexdigest()
os.remove(out + ".i")
cached = os.path.join(cache, key + ".o")
if not os.path.exists(cached):
    subprocess.run(args, check=True)
    shutil.copyfile(out, cached + ".part")
    os.replace(cached + ".part", cached)
else:
    shutil.copyfile(cached, out)
"""


def compiler_launcher(directory: Path) -> Path:
    """Write the caching compiler launcher (see ``_LAUNCHER``) into ``directory``."""
    cache = directory / "objects"
    cache.mkdir(parents=True, exist_ok=True)
    script = directory / "cc_launcher.py"
    script.write_text(_LAUNCHER.format(python=sys.executable, cache=str(cache)),
                      encoding="utf-8")
    script.chmod(0o755)
    return script


def falling_start(spec: RobotSpec) -> dict[str, float]:
    """A start state away from the middle of the ranges, so gravity moves the arm."""
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    q0 = lo + 0.3 * (hi - lo)
    return {f"q0[{j + 1}]": float(q0[j]) for j in range(N)}


class ArmInstance(FmpyInstance):
    """One arm FMU instance through FMPy's low-level classes, one API for FMI 2 and 3."""

    def __init__(self, fmu: BuiltArm, *, model_exchange: bool = False, name: str = "arm",
                 logging_on: bool = False) -> None:
        super().__init__(version=fmu.version, unzipped=fmu.unzipped, token=fmu.token,
                         identifier=fmu.identifier, vrs=fmu.vrs,
                         model_exchange=model_exchange, name=name, logging_on=logging_on)
        self.built = fmu

    def set(self, values: dict[str, float]) -> None:
        self.set_values(values)

    def get(self, names: Sequence[str]) -> list[float]:
        return self.get_values(names)

    def initialize(self, parameters: dict[str, float] | None = None,
                   start_time: float = 0.0) -> None:
        self.initialize_with(parameters, start_time)

    def trajectory(self, n: int, h: float, names: Sequence[str] = (*Q, *QD)) -> FloatArray:
        rows = []
        for _ in range(n):
            self.step(h)
            rows.append(self.get(names))
        return np.array(rows)

    def derivatives(self) -> FloatArray:
        dx = (ctypes.c_double * (2 * N))()
        get = (self.fmu.getContinuousStateDerivatives if self.version == 3
               else self.fmu.getDerivatives)
        get(dx, 2 * N)
        return np.array(dx)

    def set_states(self, x: FloatArray) -> None:
        buf = (ctypes.c_double * (2 * N))(*(float(v) for v in x))
        self.fmu.setContinuousStates(buf, 2 * N)


__all__ = ["DISCARD", "ERROR", "OK", "WARNING", "FMICallException", "Log", "exported_symbols"]
