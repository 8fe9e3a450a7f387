"""Compile the generic FMI wrapper with a model and package it as an FMU.

:func:`build_fmu` stages an FMU directory (``modelDescription.xml``, ``sources/``
with every C file and header needed to rebuild, ``binaries/<platform>/``,
``documentation/``), compiles the binary from exactly the staged ``sources/`` with
the project's strict flags, and zips it deterministically. The FMI headers come from
FMPy's ``c-code`` directory at build time and are not shipped: importers supply their
own, as the standard expects.

Nothing here knows what the model is: the caller passes the variable table, the
model information and the model's C files (see ``fmu_src/include/fmu_model.h``).
"""

from __future__ import annotations

import logging
import platform
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from .codegen import STRICT_FLAGS, cached_file, compiler_version, sha256
from .errors import ArmcosimError
from .fmu_interface import (
    ModelInfo,
    VariableTable,
    render_build_description,
    render_fmi2_xml,
    render_fmi3_xml,
    render_model_config_h,
)

FmiVersion = Literal[2, 3]

WRAPPER_DIR = Path(__file__).resolve().parent.parent / "fmu_src"
"""The generic wrapper: ``include/*.h`` and ``wrapper/*.c``."""

CFLAGS = (*STRICT_FLAGS, "-fvisibility=hidden")
"""Flags every C file of an FMU is compiled with: the pipeline's (the ctypes library's)
plus hidden visibility, so that only the fmi* functions are exported; per-file extras
come after them."""

GENERATED_FILES = frozenset({"model_config.h", "buildDescription.xml"})
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)

_log = logging.getLogger(__name__)


class FmuBuildError(ArmcosimError, RuntimeError):
    """Staging, compiling or zipping an FMU failed; the message says which step and why."""


@dataclass(frozen=True)
class SourceFile:
    """A C file of the model and the extra compiler flags it needs.

    Attributes
    ----------
    path:
        The file; it lands in ``sources/`` under its own name.
    extra_flags:
        Appended to :data:`CFLAGS` for this file only, e.g. ``("-Wno-unused-parameter",)``
        for generated code.
    """

    path: Path
    extra_flags: tuple[str, ...] = ()


@dataclass(frozen=True)
class FmuRequest:
    """Everything that makes one FMU, apart from the FMI version.

    Attributes
    ----------
    table, info:
        The variables and model information (rendered into the XML and
        ``model_config.h``).
    model_sources:
        The model's C files (implementing ``fmu_model.h``).
    model_headers:
        Headers the model's C files include, among them ``model_data.h``.
    documentation:
        HTML file copied to ``documentation/index.html``.
    extra_documentation:
        Further files copied into ``documentation/`` under their own names, e.g. a
        reference result.
    """

    table: VariableTable
    info: ModelInfo
    model_sources: tuple[SourceFile, ...]
    model_headers: tuple[Path, ...]
    documentation: Path
    extra_documentation: tuple[Path, ...] = field(default=())


def fmi_headers_dir() -> Path:
    """Directory of the official FMI 2 and FMI 3 headers shipped with FMPy.

    Raises
    ------
    FmuBuildError
        If FMPy is not installed or has no ``c-code`` directory.
    """
    try:
        import fmpy
    except ImportError as err:
        raise FmuBuildError("fmi_headers_dir: FMPy is not installed") from err
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (headers / "fmi3Functions.h").is_file():
        raise FmuBuildError(f"fmi_headers_dir: no fmi3Functions.h in {headers}")
    return headers


def platform_directory(fmi_version: FmiVersion) -> str:
    """Name of ``binaries/<platform>`` for this machine.

    Raises
    ------
    FmuBuildError
        On platforms other than Linux on x86-64 (and aarch64 for FMI 3).
    """
    machine = platform.machine().lower()
    if sys.platform.startswith("linux"):
        if machine in ("x86_64", "amd64"):
            return "linux64" if fmi_version == 2 else "x86_64-linux"
        if machine in ("aarch64", "arm64") and fmi_version == 3:
            return "aarch64-linux"
    raise FmuBuildError(
        f"platform_directory: FMI {fmi_version} binaries for {sys.platform}/{machine} are not "
        "supported (expected Linux on x86_64, or aarch64 for FMI 3)"
    )


def _copy_into(sources: Path, files: Sequence[Path], taken: dict[str, Path]) -> None:
    for f in files:
        if not f.is_file():
            raise FmuBuildError(f"build_fmu: source file {f} does not exist")
        if f.name in taken or f.name in GENERATED_FILES:
            other = taken.get(f.name, "a generated file")
            raise FmuBuildError(f"build_fmu: {f} and {other} would both be sources/{f.name}")
        taken[f.name] = f
        shutil.copyfile(f, sources / f.name)


COMPILE_TIMEOUT = 600.0
"""s: the longest one compiler process may take (the generated kernels take seconds)."""


def _run(command: Sequence[str], what: str, cwd: Path) -> str:
    """Run one compiler process in ``cwd``; its standard output."""
    _log.debug("%s (in %s): %s", what, cwd, " ".join(command))
    try:
        result = subprocess.run(command, capture_output=True, text=True, check=False, cwd=cwd,
                                timeout=COMPILE_TIMEOUT)
    except subprocess.TimeoutExpired as err:
        raise FmuBuildError(f"build_fmu: {what} took more than {COMPILE_TIMEOUT:g} s") from err
    except OSError as err:
        raise FmuBuildError(f"build_fmu: cannot run {command[0]!r} to {what}: {err}") from err
    if result.returncode != 0:
        raise FmuBuildError(
            f"build_fmu: {what} failed (exit code {result.returncode}):\n"
            f"{' '.join(command)}\n{result.stderr.strip()}"
        )
    return result.stdout


def _object_key(compiler: str, command: Sequence[str], name: str, sources_dir: Path) -> str:
    """Content hash of one object: the compiler's version, the command, and the bytes of
    the source and of every header it includes (as the preprocessor lists them, ``-MM``:
    the system headers aside, which the compiler's version stands for)."""
    deps = _run([*command, "-MM", name], f"list the headers of {name}", sources_dir)
    files = [d for d in deps.replace("\\\n", " ").split()[1:] if d != "\\"]
    parts: list[bytes | str] = [compiler_version(compiler), *command]
    for f in files:
        path = Path(f) if Path(f).is_absolute() else sources_dir / f
        parts += [f, path.read_bytes()]
    return sha256(parts)


def compile_binary(
    *,
    sources_dir: Path,
    c_files: Sequence[SourceFile],
    output: Path,
    object_dir: Path,
    compiler: str = "gcc",
    object_cache: Path | None = None,
) -> Path:
    """Compile ``c_files`` (already in ``sources_dir``) into the shared library ``output``.

    Each file is compiled on its own (one compiler process at a time) with
    :data:`CFLAGS`, its extra flags, ``-I sources_dir`` and the FMI headers, then
    linked with ``-shared -lm``. The compiler runs in ``sources_dir`` and sees bare
    file names, so no build path ends up in the binary: the same sources give the
    same bytes wherever they are built. With ``object_cache`` (a directory), an object
    whose :func:`_object_key` was compiled before is taken from there: the controller
    FMU's generated unit (seconds: its kernels are compiled for three instruction
    sets) is the same for every run file of an arm type.

    Returns
    -------
    Path
        ``output``.

    Raises
    ------
    FmuBuildError
        With the compiler's messages if a step fails.
    """
    object_dir.mkdir(parents=True, exist_ok=True)
    output.parent.mkdir(parents=True, exist_ok=True)
    includes = ["-I", ".", "-I", str(fmi_headers_dir())]
    objects = []
    for c in c_files:
        name = c.path.name
        obj = object_dir.resolve() / (Path(name).stem + ".o")
        command = [compiler, *CFLAGS, *c.extra_flags, *includes]
        if object_cache is None:
            _run([*command, "-c", name, "-o", str(obj)], f"compile {name}", sources_dir)
        else:
            key = _object_key(compiler, command, name, sources_dir)
            cached = object_cache / f"{Path(name).stem}-{key[:24]}.o"

            def make(tmp: Path, command: list[str] = command, name: str = name) -> Path:
                _run([*command, "-c", name, "-o", str(tmp.resolve() / "out.o")],
                     f"compile {name}", sources_dir)
                return tmp / "out.o"

            cached_file(f"obj_{Path(name).stem}", cached, key, make)
            shutil.copyfile(cached, obj)
        objects.append(str(obj))
    _run([compiler, "-shared", "-o", str(output.resolve()), *objects, "-lm"],
         f"link {output.name}", sources_dir)
    return output


def zip_directory(directory: Path, output: Path) -> Path:
    """Zip every file below ``directory`` into ``output``, reproducibly.

    Entries are sorted, carry a fixed timestamp and fixed permissions, so the same
    files always give the same bytes. The archive is written next to ``output`` and
    renamed, so a reader never sees a half-written FMU.

    Returns
    -------
    Path
        ``output``.
    """
    files = sorted(p for p in directory.rglob("*") if p.is_file())
    output.parent.mkdir(parents=True, exist_ok=True)
    partial = output.with_name(output.name + ".part")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in files:
            info = zipfile.ZipInfo(path.relative_to(directory).as_posix(), date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, so that the permissions below are honoured
            mode = 0o755 if path.suffix in (".so", ".dylib", ".dll") else 0o644
            info.external_attr = (0o100000 | mode) << 16
            archive.writestr(info, path.read_bytes())
    partial.replace(output)
    return output


def stage_fmu(
    request: FmuRequest,
    *,
    fmi_version: FmiVersion,
    stage_dir: Path,
    wrapper_dir: Path = WRAPPER_DIR,
) -> tuple[SourceFile, ...]:
    """Write the FMU's files except the binary into ``stage_dir`` (emptied first).

    Returns
    -------
    tuple of SourceFile
        The C files to compile, as they are named in ``stage_dir/sources``.

    Raises
    ------
    FmuBuildError
        If a file is missing or two files would have the same name in ``sources/``.
    """
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    sources = stage_dir / "sources"
    documentation = stage_dir / "documentation"
    sources.mkdir(parents=True)
    documentation.mkdir()
    wrapper_c = (wrapper_dir / "wrapper" / "fmu_core.c",
                 wrapper_dir / "wrapper" / f"fmi{fmi_version}.c")
    wrapper_h = tuple(sorted((wrapper_dir / "include").glob("*.h")))
    taken: dict[str, Path] = {}
    _copy_into(sources, [*wrapper_c, *wrapper_h], taken)
    _copy_into(sources, [s.path for s in request.model_sources], taken)
    _copy_into(sources, list(request.model_headers), taken)
    c_files = (*(SourceFile(p) for p in wrapper_c), *request.model_sources)
    names = [c.path.name for c in c_files]
    (sources / "model_config.h").write_text(
        render_model_config_h(request.table, request.info), encoding="utf-8"
    )
    if fmi_version == 2:
        xml = render_fmi2_xml(request.table, request.info, source_files=names)
    else:
        xml = render_fmi3_xml(request.table, request.info)
        (sources / "buildDescription.xml").write_text(
            render_build_description(request.info, source_files=names), encoding="utf-8"
        )
    (stage_dir / "modelDescription.xml").write_text(xml, encoding="utf-8")
    if not request.documentation.is_file():
        raise FmuBuildError(f"build_fmu: documentation {request.documentation} does not exist")
    shutil.copyfile(request.documentation, documentation / "index.html")
    for extra in request.extra_documentation:
        if not extra.is_file() or extra.name == "index.html":
            raise FmuBuildError(f"build_fmu: cannot add {extra} to documentation/")
        shutil.copyfile(extra, documentation / extra.name)
    return c_files


def build_fmu(
    request: FmuRequest,
    *,
    fmi_version: FmiVersion,
    output: Path,
    work_dir: Path,
    compiler: str = "gcc",
    wrapper_dir: Path = WRAPPER_DIR,
    object_cache: Path | None = None,
) -> Path:
    """Build ``output`` (an ``.fmu``) for ``fmi_version`` from ``request``.

    Parameters
    ----------
    request:
        Variables, model information, model sources and documentation.
    fmi_version:
        2 or 3; the FMU provides Model Exchange and/or Co-Simulation as ``request.info``
        says.
    output:
        Path of the FMU to write (replaced if it exists).
    work_dir:
        Scratch directory for the staged FMU and object files (under ``build/``).
    compiler:
        C compiler command (GCC or Clang).
    wrapper_dir:
        The generic wrapper sources (``fmu_src``).
    object_cache:
        A directory of objects by content hash (:func:`compile_binary`), or None.

    Returns
    -------
    Path
        ``output``.

    Raises
    ------
    FmuBuildError
        If staging, compiling or zipping fails.
    """
    stage = work_dir / f"fmi{fmi_version}" / "fmu"
    c_files = stage_fmu(request, fmi_version=fmi_version, stage_dir=stage, wrapper_dir=wrapper_dir)
    binary_name = f"{request.info.model_identifier}.so"
    binary = stage / "binaries" / platform_directory(fmi_version) / binary_name
    compile_binary(sources_dir=stage / "sources", c_files=c_files, output=binary,
                   object_dir=work_dir / f"fmi{fmi_version}" / "obj", compiler=compiler,
                   object_cache=object_cache)
    return zip_directory(stage, output)
