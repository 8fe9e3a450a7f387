"""Build a robot's FMU (FMI 2 and FMI 3), cached by content hash.

A robot's FMU is its arm type's model with the robot's values as start values. The
expensive part, the CasADi-generated C of the arm type, does not depend on the
robot: it is generated once per arm type and compiled once into an object that every
robot of that type and both FMI versions link. Layout (under ``build/``)::

    gen_fmu/<T>/arm_casadi.inc, .h, arm_casadi_sizes.h, HASH  generated once per arm type
    fmu_obj/<T>/arm_casadi_unit.o, .hash                      compiled once per arm type
    fmu_obj/<T>/windows/arm_casadi_unit.o, .hash              the same, for Windows (MinGW)
    fmu_work/<robot>/fmi<v>/fmu/                              staged FMU (before zipping)
    fmu/<robot>.fmu, fmu/<robot>_fmi2.fmu, *.hash             the FMUs

With a MinGW cross compiler on the PATH (``x86_64-w64-mingw32-gcc``, Debian package
``gcc-mingw-w64-x86-64``) every FMU also carries ``binaries/x86_64-windows`` (FMI 3)
or ``binaries/win64`` (FMI 2), checked with ``objdump -p`` to export only fmi*
functions; without one it has the Linux binary only (:func:`windows_compiler`).

The generated unit goes through the one pipeline of :mod:`.codegen`, as the ctypes
library's does: CasADi and streamlining (:func:`codegen.generate_c`), one flag set
(:func:`unit_flags`), one runner, compiler probe, hash and cache
(:func:`codegen.cached_directory`, :func:`codegen.cached_file`). Each step is skipped
when the hash of everything that goes into it is unchanged, so a warm
:func:`ensure_fmu` costs a table build and some hashing; a file lock per step makes
concurrent builds (pytest, a CLI run) safe.
"""

from __future__ import annotations

import csv
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from . import codegen
from .errors import ArmcosimError, CodegenError, Problem, RobotFileError
from .fmu_docs import render_documentation
from .fmu_interface import VariableTable
from .fmu_package import (
    CFLAGS,
    WRAPPER_DIR,
    FmiVersion,
    FmuBuildError,
    FmuRequest,
    SourceFile,
    fmi_headers_dir,
    platform_directory,
    stage_fmu,
    zip_directory,
)
from .fmu_variables import TOOL_OUTPUTS, arm_model_info, arm_variable_table, render_layout_h
from .robot import N_JOINTS, RobotSpec, load_robot_spec, require_dynamics, require_valid_name

GLUE_DIR = WRAPPER_DIR / "arm"
"""The model glue: ``model.c``, ``model_data.h``, ``arm_casadi_unit.c``."""

CASADI_NAME = "arm_casadi"
UNIT_SOURCE = "arm_casadi_unit.c"
FMU_CODEGEN_VERSION = "3"  # 3: arm_casadi.inc, streamlined
"""Bump when the way the FMU's C is generated changes (inputs are hashed anyway)."""
REFERENCE_STOP_TIME = 1.0  # s of free motion in documentation/reference.csv
REFERENCE_INTERVAL = 0.01  # s

_log = logging.getLogger(__name__)


def _tree_hash(root: Path, extra: Sequence[str] = ()) -> str:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    parts: list[bytes | str] = list(extra)
    for f in files:
        parts += [f.relative_to(root).as_posix(), f.read_bytes()]
    return codegen.sha256(parts)


def _run(command: Sequence[str], what: str, cwd: Path) -> None:
    codegen.run(command, what, cwd=cwd, error=FmuBuildError)


def _compiler_version(cc: str | None = None) -> str:
    try:
        return codegen.compiler_version(cc)
    except CodegenError as err:
        raise FmuBuildError(str(err)) from err


# ---------------------------------------------------------------------------
# Per arm type: generated C and its object
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FmuCodegen:
    """The FMU's generated C of one arm type.

    Attributes
    ----------
    arm_type:
        ``"RRR"`` … ``"PPP"``.
    directory:
        ``build/gen_fmu/<T>``.
    digest:
        Content hash of everything that produced the files.
    """

    arm_type: str
    directory: Path
    digest: str

    @property
    def files(self) -> tuple[Path, ...]:
        """``arm_casadi.inc`` (included by ``arm_casadi_unit.c``), ``arm_casadi.h`` and
        ``arm_casadi_sizes.h``."""
        d = self.directory
        return (d / f"{CASADI_NAME}.inc", d / f"{CASADI_NAME}.h", d / f"{CASADI_NAME}_sizes.h")


def fmu_codegen_hash(arm_type: str) -> str:
    """Content hash of the FMU's generated C of an arm type (symbolic model, options)."""
    return codegen.sha256([codegen.generation_hash(arm_type), FMU_CODEGEN_VERSION,
                           repr(sorted(codegen.CODEGEN_OPTIONS.items()))])


def _generate(arm_type: str, out_dir: Path) -> None:
    from .symbolic.fmu_terms import fmu_functions

    functions = fmu_functions(arm_type)
    codegen.generate_c(functions, out_dir, CASADI_NAME, f"the FMU C of arm type {arm_type}")
    # Shipped as an included fragment, not a .c: a tool that compiles every .c file in
    # sources/ (instead of following buildDescription.xml) would define it twice.
    (out_dir / f"{CASADI_NAME}.c").rename(out_dir / f"{CASADI_NAME}.inc")
    # Work-vector capacities of model.c's one call helper: the maximum over the functions.
    sizes = {
        "ARG": max(f.sz_arg() for f in functions),
        "RES": max(f.sz_res() for f in functions),
        "IW": max(1, *(f.sz_iw() for f in functions)),
        "W": max(1, *(f.sz_w() for f in functions)),
    }
    lines = [f"/* GENERATED by armcosim.models.fmu_build for arm type {arm_type}; do not edit. */",
             f"#ifndef {CASADI_NAME.upper()}_SIZES_H", f"#define {CASADI_NAME.upper()}_SIZES_H",
             "", f'#define ARM_TYPE "{arm_type}"',
             "/* Work vectors (elements) that fit every generated function. */"]
    lines += [f"#define ARM_SZ_{k} {v}" for k, v in sizes.items()]
    lines += ["", f"#endif /* {CASADI_NAME.upper()}_SIZES_H */", ""]
    (out_dir / f"{CASADI_NAME}_sizes.h").write_text("\n".join(lines), encoding="utf-8")


def ensure_fmu_codegen(arm_type: str) -> FmuCodegen:
    """Generate the FMU's C of an arm type unless the cached copy has the same hash.

    Raises
    ------
    FmuBuildError
        If CasADi fails.
    """
    directory = codegen.build_dir() / "gen_fmu" / arm_type
    info = FmuCodegen(arm_type, directory, fmu_codegen_hash(arm_type))

    def make(tmp: Path) -> None:
        t0 = time.perf_counter()
        try:
            _generate(arm_type, tmp)
        except Exception as err:
            if isinstance(err, ArmcosimError):
                raise
            raise FmuBuildError(f"generating the FMU C of arm type {arm_type} failed: "
                                f"{err}") from err
        _log.info("generated the FMU C of arm type %s in %.1f s", arm_type,
                  time.perf_counter() - t0)

    codegen.cached_directory(f"gen_fmu_{arm_type}", directory, info.digest,
                             [f.name for f in info.files], make)
    return info


def unit_flags(cc: str | None = None, *, windows: bool = False) -> tuple[str, ...]:
    """Flags of the generated unit: the FMU's flags for every file (:data:`CFLAGS`, or
    :data:`WINDOWS_FLAGS`) plus the pipeline's flags for generated C
    (:func:`codegen.generated_flags`), the ones the ctypes library's generated file gets."""
    return (*(WINDOWS_FLAGS if windows else CFLAGS), *codegen.generated_flags(cc))


def ensure_fmu_object(arm_type: str, *, windows: bool = False) -> Path:
    """Compile the arm type's generated C (via ``arm_casadi_unit.c``) once; return the object.

    The object does not depend on the robot or the FMI version. It is compiled with
    :func:`unit_flags`, in a directory holding exactly the files ``sources/`` will
    hold, under the same names; with ``windows``, by the MinGW cross compiler
    (:func:`windows_compiler`).

    Raises
    ------
    FmuBuildError
        With the compiler's messages if compiling fails.
    """
    gen = ensure_fmu_codegen(arm_type)
    unit = GLUE_DIR / UNIT_SOURCE
    directory = codegen.build_dir() / "fmu_obj" / arm_type
    cc = codegen.CC
    if windows:
        found = windows_compiler()
        if found is None:
            raise FmuBuildError(f"no {WINDOWS_CC} on the PATH")
        cc, directory = found, directory / "windows"
    flags = unit_flags(cc, windows=windows)
    obj = directory / "arm_casadi_unit.o"
    want = codegen.sha256([gen.digest, unit.read_bytes(), _compiler_version(cc), *flags])

    def make(tmp: Path) -> Path:
        for f in (*gen.files, unit):
            shutil.copyfile(f, tmp / f.name)
        t0 = time.perf_counter()
        _run([cc, *flags, "-I", ".", "-c", UNIT_SOURCE, "-o", "unit.o"],
             f"compiling the generated C of arm type {arm_type}"
             f"{' for Windows' if windows else ''}", tmp)
        _log.info("compiled the FMU C of arm type %s in %.1f s", arm_type,
                  time.perf_counter() - t0)
        return tmp / "unit.o"

    codegen.cached_file(f"fmu_obj_{arm_type}{'_windows' if windows else ''}", obj, want, make)
    return obj


# ---------------------------------------------------------------------------
# Per robot and FMI version
# ---------------------------------------------------------------------------


# ---------------------------------------------------------------------------
# Windows binaries, cross-compiled with MinGW where it is installed
# ---------------------------------------------------------------------------

WINDOWS_CC = os.environ.get("ARMCOSIM_WINDOWS_CC", "x86_64-w64-mingw32-gcc")
WINDOWS_DIRECTORY = {2: "win64", 3: "x86_64-windows"}
WINDOWS_FLAGS = tuple(f for f in CFLAGS if f not in ("-fPIC", "-fvisibility=hidden"))
""":data:`CFLAGS` without the ELF-only two: a DLL is relocatable anyway and exports only
what is marked dllexport (the fmi* functions, by the FMI headers)."""
WINDOWS_DLLS = frozenset({"kernel32.dll", "msvcrt.dll"})
"""What a Windows binary may import: the system, nothing of MinGW's own."""


def windows_compiler() -> str | None:
    """The MinGW cross compiler's path, or None when it is not installed."""
    return shutil.which(WINDOWS_CC)


def _windows_objdump(cc: str) -> str:
    tool = cc[: -len("gcc")] + "objdump" if cc.endswith("gcc") else "x86_64-w64-mingw32-objdump"
    found = shutil.which(tool)
    if found is None:
        raise FmuBuildError(f"{cc} is installed but {tool} (binutils) is not: it checks the "
                            "Windows binary's exports")
    return found


def check_windows_binary(dll: Path, fmi_version: int, cc: str) -> None:
    """``objdump -p``: exports only ``fmi<v>*`` and imports only system DLLs."""
    out = subprocess.run([_windows_objdump(cc), "-p", str(dll)], capture_output=True,
                         text=True, timeout=60, check=False)
    if out.returncode != 0:
        raise FmuBuildError(f"objdump -p {dll.name} failed: {out.stderr.strip()}")
    exports, imports, in_names = [], [], False
    for line in out.stdout.splitlines():
        if "[Ordinal/Name Pointer] Table" in line:
            in_names = True
            continue
        if in_names:
            parts = line.split()
            if len(parts) >= 2 and parts[0].startswith("["):
                exports.append(parts[-1])
            elif not line.strip():
                in_names = False
        if line.strip().startswith("DLL Name:"):
            imports.append(line.split(":", 1)[1].strip().lower())
    wrong = [e for e in exports if not e.startswith(f"fmi{fmi_version}")]
    if not exports or wrong:
        raise FmuBuildError(f"{dll.name}: exports {wrong[:5] or 'nothing'}, expected only "
                            f"fmi{fmi_version}* functions")
    foreign = sorted(set(imports) - WINDOWS_DLLS)
    if foreign:
        raise FmuBuildError(f"{dll.name}: imports {foreign}, expected only "
                            f"{sorted(WINDOWS_DLLS)}")


def fmu_path(spec: RobotSpec, fmi_version: int) -> Path:
    """``build/fmu/<robot>.fmu`` (FMI 3) or ``build/fmu/<robot>_fmi2.fmu`` (FMI 2)."""
    suffix = "" if fmi_version == 3 else "_fmi2"
    return codegen.build_dir() / "fmu" / f"{spec.name}{suffix}.fmu"


def _check_version(fmi_version: object) -> FmiVersion:
    if fmi_version == 2:
        return 2
    if fmi_version == 3:
        return 3
    raise FmuBuildError(f"fmi_version = {fmi_version!r}: expected 2 or 3")


def _request(spec: RobotSpec, table: VariableTable, gen: FmuCodegen, work: Path) -> FmuRequest:
    info = arm_model_info(spec)
    work.mkdir(parents=True, exist_ok=True)
    layout = work / "arm_layout.h"
    layout.write_text(render_layout_h(), encoding="utf-8")
    doc = work / "index.html"
    doc.write_text(render_documentation(spec, table, info), encoding="utf-8")
    return FmuRequest(
        table=table,
        info=info,
        model_sources=(SourceFile(GLUE_DIR / "model.c"),
                       SourceFile(GLUE_DIR / UNIT_SOURCE, codegen.GENERATED_RELAXED)),
        model_headers=(GLUE_DIR / "model_data.h", layout, *gen.files),
        documentation=doc,
    )


def _toolchain() -> list[str]:
    import fmpy

    headers = fmi_headers_dir()
    cross = windows_compiler()
    parts = [_compiler_version(), *CFLAGS, f"fmpy {fmpy.__version__}",
             f"windows: {_compiler_version(cross) if cross else 'none'}"]
    parts += [h.read_text(encoding="utf-8") for h in sorted(headers.glob("fmi[23]*.h"))]
    parts += [Path(__file__).read_text(encoding="utf-8")]
    return parts


def _compile(stage: Path, c_files: Sequence[SourceFile], unit_object: Path, binary: Path,
             *, windows: str | None = None) -> None:
    """Compile every staged C file except the generated unit, link with its cached object.

    With ``windows`` (the MinGW cross compiler's path) the Windows DLL, from the same
    staged sources, with :data:`WINDOWS_FLAGS` and libgcc linked in (the DLL needs
    nothing of MinGW's at run time).
    """
    sources = stage / "sources"
    objects = stage.parent / ("obj_windows" if windows else "obj")
    if objects.exists():
        shutil.rmtree(objects)
    objects.mkdir(parents=True)
    cc, flags = (windows, WINDOWS_FLAGS) if windows else (codegen.CC, CFLAGS)
    includes = ["-I", ".", "-I", str(fmi_headers_dir())]
    linked = [str(unit_object.resolve())]
    for c in c_files:
        name = c.path.name
        if name == UNIT_SOURCE:
            continue
        obj = objects.resolve() / (Path(name).stem + ".o")
        _run([cc, *flags, *c.extra_flags, *includes, "-c", name, "-o", str(obj)],
             f"compiling {name}{' for Windows' if windows else ''}", sources)
        linked.append(str(obj))
    binary.parent.mkdir(parents=True, exist_ok=True)
    link = ["-static-libgcc"] if windows else []
    libs = [] if windows else ["-lm"]
    _run([cc, "-shared", *link, "-o", str(binary.resolve()), *linked, *libs],
         f"linking {binary.name}", sources)


def reference_outputs() -> list[str]:
    """Variables recorded in ``documentation/reference.csv`` (after ``time``)."""
    names = [f"{c}[{j}]" for c in ("q", "qd", "qdd") for j in range(1, N_JOINTS + 1)]
    return names + [name for name, _, _, _ in TOOL_OUTPUTS[:3]]


def _write_reference(stage: Path) -> None:
    """Simulate the staged FMU (co-simulation, free motion) into documentation/reference.csv."""
    from fmpy import simulate_fmu

    names = reference_outputs()
    messages: list[str] = []

    def log3(env: object, status: int, category: bytes, message: bytes) -> None:
        messages.append(message.decode(errors="replace"))
        _log.warning("reference simulation of %s: %s", stage, messages[-1])

    def log2(env: object, name: bytes, status: int, category: bytes, message: bytes) -> None:
        log3(env, status, category, message)

    fmi2 = (stage / "binaries" / platform_directory(2)).is_dir()
    # Simulate a copy at a fresh path: a binary once loaded from a path may stay mapped in
    # this process, and a rebuilt one at the same path would not be loaded again.
    with tempfile.TemporaryDirectory(prefix="reference_", dir=stage.parent) as tmp:
        copy = Path(tmp) / "fmu"
        shutil.copytree(stage, copy, ignore=shutil.ignore_patterns("sources"))
        try:
            result = simulate_fmu(str(copy), fmi_type="CoSimulation",
                                  stop_time=REFERENCE_STOP_TIME,
                                  output_interval=REFERENCE_INTERVAL, output=names,
                                  logger=log2 if fmi2 else log3)
        except Exception as err:
            detail = "; ".join(messages)
            raise FmuBuildError(f"simulating the staged FMU {stage} for its reference result "
                                f"failed: {err}{': ' + detail if detail else ''}") from err
    t_end = float(result["time"][-1]) if len(result) else 0.0
    if t_end < REFERENCE_STOP_TIME - 0.5 * REFERENCE_INTERVAL:
        # an FMI 2 run ends quietly at a discarded step: an FMU that cannot simulate its
        # own reference is not shipped
        causes = [m for m in messages if m] or ["the FMU said why not"]
        raise FmuBuildError(f"the FMU of {stage.parent.parent.name} ({stage.parent.name}) "
                            f"stopped at t = {t_end:g} s "
                            f"of its {REFERENCE_STOP_TIME:g} s reference run (free motion "
                            f"from the default start): {causes[0]}")
    path = stage / "documentation" / "reference.csv"
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, quoting=csv.QUOTE_MINIMAL, lineterminator="\n")
        writer.writerow(["time", *names])
        for row in result:
            writer.writerow([repr(float(x)) for x in row])


def _claim_name(spec: RobotSpec, output: Path) -> None:
    """Refuse to overwrite an FMU that a different robot file of the same name built.

    ``<fmu>.source`` records the robot file an FMU was built from. Specs built in code
    (no path) claim nothing and are not checked.
    """
    if not spec.path:
        return
    mine = str(Path(spec.path).resolve())
    record = output.with_name(output.name + ".source")
    try:
        theirs = record.read_text(encoding="utf-8").strip()
    except OSError:
        theirs = ""
    if theirs and theirs != mine and Path(theirs).is_file():
        raise RobotFileError(spec.path, [Problem(
            "name", repr(spec.name),
            f"a name no other robot file uses: {output} was built from {theirs}; rename one "
            "robot, or delete that FMU to rebuild it from this file")])
    output.parent.mkdir(parents=True, exist_ok=True)
    record.write_text(mine + "\n", encoding="utf-8")


def ensure_fmu(spec: RobotSpec | str | Path, *, fmi_version: int = 3) -> Path:
    """Build a robot's FMU unless the cached one has the same content hash; return its path.

    Parameters
    ----------
    spec:
        The robot, or a shipped robot name / path of a robot file.
    fmi_version:
        2 (``build/fmu/<robot>_fmi2.fmu``) or 3 (``build/fmu/<robot>.fmu``).

    Returns
    -------
    Path
        The ``.fmu`` file (binary for this platform, ``sources/``, documentation and a
        reference result).

    Raises
    ------
    FmuBuildError
        If generating, compiling, simulating the reference or zipping fails.
    RobotFileError
        If ``spec`` names a robot file that is missing or invalid.
    """
    version = _check_version(fmi_version)
    if not isinstance(spec, RobotSpec):
        spec = load_robot_spec(spec)
    require_valid_name(spec)
    require_dynamics(spec, f"FMU of {spec.name!r}")
    output = fmu_path(spec, version)
    work = codegen.build_dir() / "fmu_work" / spec.name / f"fmi{version}"
    with codegen.build_lock(f"fmu_{spec.name}_fmi{version}"):
        _claim_name(spec, output)
        gen = ensure_fmu_codegen(spec.arm_type)
        table = arm_variable_table(spec)
        request = _request(spec, table, gen, work / "input")
        stage = work / "fmu"
        c_files = stage_fmu(request, fmi_version=version, stage_dir=stage)
        want = _tree_hash(stage, _toolchain())
        stamp = output.with_name(output.name + ".hash")
        if stamp.is_file() and stamp.read_text() == want and output.is_file():
            return output
        t0 = time.perf_counter()
        unit_object = ensure_fmu_object(spec.arm_type)
        binary = (stage / "binaries" / platform_directory(version)
                  / f"{request.info.model_identifier}.so")
        _compile(stage, c_files, unit_object, binary)
        cross = windows_compiler()
        if cross is not None:
            dll = (stage / "binaries" / WINDOWS_DIRECTORY[version]
                   / f"{request.info.model_identifier}.dll")
            _compile(stage, c_files, ensure_fmu_object(spec.arm_type, windows=True), dll,
                     windows=cross)
            check_windows_binary(dll, version, cross)
        _write_reference(stage)
        zip_directory(stage, output)
        stamp.write_text(want)
        _log.info("built %s in %.1f s", output, time.perf_counter() - t0)
    return output
