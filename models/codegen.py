"""Generate C for each arm type with CasADi and compile it, cached by content hash.

This is the one generated-unit pipeline: the ctypes library (here) and the FMU
(:mod:`.fmu_build`) both generate with :func:`generate_c` (CasADi, then
:func:`streamline`), compile with one flag set (:data:`STRICT_FLAGS` and
:func:`generated_flags`), ask the compiler's version through :func:`compiler_version`,
run tools through :func:`run`, hash with :func:`sha256`, and cache every step under a
file lock with :func:`cached_directory` or :func:`cached_file`.

Layout (all under ``build/``, git-ignored, reproducible)::

    build/gen/<T>/armcosim_gen.c, armcosim_gen.h   generated, byte-identical on rerun
    build/gen/<T>/HASH                               hash of everything that produced them
    build/lib/libarmcosim_<T>.so                     generated C + models/csrc/*.c
    build/lib/libarmcosim_<T>.so.hash

Generation and compilation are skipped when the recorded hash matches, so a warm
build of all eight arm types costs only the hashing. A file lock per arm type
makes concurrent builds (pytest workers, a CLI run) safe.

CasADi's C reads every input element as ``arg[i]? arg[i][j] : 0`` and writes every
output element under ``if (res[i]!=0)``: a NULL input reads as zeros, a NULL output
is not wanted. In a kernel of a thousand operations those hundreds of branches cut
the code into small blocks, which hampers the compiler's register allocation and
instruction scheduling (GCC even duplicated parts of the kernel along the paths).
:func:`streamline` takes them out of the SX kernels and keeps CasADi's convention
at the exported entry points instead: a call with every pointer set, the only
kind the product makes, goes straight to the kernel; one with a NULL pointer is
redirected to zeros and a scratch buffer first. Together with
:data:`GCC_KERNEL_FLAGS` this takes about 15 % off rne, inertia and accel
(puma560, ``bench/dynamics.py``). The arithmetic is untouched, so the results are
the same bit for bit.
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import ArmcosimError, CodegenError

if TYPE_CHECKING:
    import casadi

_log = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parent
REPO_DIR = MODELS_DIR.parent
CSRC_DIR = MODELS_DIR / "csrc"
GEN_NAME = "armcosim_gen"
GENERATOR_VERSION = "2"

CC = os.environ.get("CC", "gcc")
STRICT_FLAGS = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
"""Every C file of the library and of the FMU (which adds ``-fvisibility=hidden``)."""
# CasADi's generated code leaves the work-vector and memory arguments of small
# functions unused; nothing else is relaxed, and only on the generated file.
GENERATED_RELAXED = ("-Wno-unused-parameter",)
# Only on the generated file, only with GCC: instruction scheduling before register
# allocation, bounded by register pressure. A streamlined kernel is one long basic
# block of floating-point operations in CasADi's depth-first order, which this
# reorders for the processor's parallel units. Scheduling moves instructions, never
# changes an operation (no reassociation, no contraction), so the results stay the
# same bits.
GCC_KERNEL_FLAGS = ("-fschedule-insns", "-fsched-pressure")
# CasADi's helpers (casadi_sq, casadi_fabs, ...) have external linkage; under -fPIC
# every use is then a PLT call that cannot be inlined. Nothing interposes them.
# -O3 (after STRICT_FLAGS' -O2, so it wins) on the generated file only: it vectorises
# the 6-element loops and copies of CasADi's MX code (acs_rk4 around its four
# accel_sim calls) and allocates the kernel's registers with a few spills fewer. It
# enables no value-changing optimisation (no -ffast-math, contraction stays off under
# -std=c99), so the results are the same bits. Measured: acs_rk4 of the puma560
# 9-11 % faster (10th percentile of 60-80 interleaved rounds, bench/harness/rk4_direct.c)
# where -O2 -> -O3 of the whole FMU had looked like 3 % in noisier timings.
GENERATED_OPT = ("-O3", "-fno-semantic-interposition")


def build_dir() -> Path:
    """The output root: ``$ARMCOSIM_BUILD_DIR``, else ``<repo>/build`` in a checkout.

    An installed (non-editable) package has no checkout around it, and writing into
    site-packages would be wrong: it builds under ``$XDG_CACHE_HOME/armcosim``
    (default ``~/.cache/armcosim``) instead.
    """
    if "ARMCOSIM_BUILD_DIR" in os.environ:
        return Path(os.environ["ARMCOSIM_BUILD_DIR"])
    if (REPO_DIR / "pyproject.toml").is_file():
        return REPO_DIR / "build"
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "armcosim"


@dataclass(frozen=True)
class ArmBuild:
    """Where one arm type's generated C and shared library are."""

    arm_type: str
    gen_dir: Path
    library: Path

    @property
    def source(self) -> Path:
        """The generated C file."""
        return self.gen_dir / f"{GEN_NAME}.c"

    @property
    def header(self) -> Path:
        """The generated C header."""
        return self.gen_dir / f"{GEN_NAME}.h"


def sha256(parts: Sequence[bytes | str]) -> str:
    """The cache key of a step: SHA-256 of ``parts``, each followed by a NUL byte."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part.encode() if isinstance(part, str) else part)
        h.update(b"\0")
    return h.hexdigest()


def _sha256_files(paths: Sequence[Path], extra: Sequence[str] = ()) -> str:
    parts: list[bytes | str] = list(extra)
    for path in paths:
        parts += [str(path.relative_to(REPO_DIR)) if path.is_relative_to(REPO_DIR)
                  else path.name, path.read_bytes()]
    return sha256(parts)


def generator_inputs() -> list[Path]:
    """Every file whose content determines the generated C."""
    files = sorted((MODELS_DIR / "symbolic").glob("*.py"))
    files += [MODELS_DIR / "params.py", MODELS_DIR / "robot.py", Path(__file__).resolve()]
    return files


def generation_hash(arm_type: str) -> str:
    """Content hash of the generator for one arm type."""
    import casadi

    extra = (GENERATOR_VERSION, casadi.CasadiMeta.version(), arm_type)
    return _sha256_files(generator_inputs(), extra)


PLANNER_SOURCE = CSRC_DIR / "planner.c"
"""The path planner (``planner.h``): arm-independent, so it is not in the arm libraries but
in its own ``libarmcosim_planner.so`` (:func:`ensure_planner_library`) and in the
controller FMU."""


def csrc_files() -> list[Path]:
    """Hand-written C compiled into every arm library (all of ``models/csrc`` but the
    planner's)."""
    return sorted(p for p in CSRC_DIR.glob("*.c") if p != PLANNER_SOURCE)


def csrc_headers() -> list[Path]:
    """The headers of :func:`csrc_files`."""
    return sorted(p for p in CSRC_DIR.glob("*.h") if p != PLANNER_SOURCE.with_suffix(".h"))


def generated_flags(cc: str | None = None) -> tuple[str, ...]:
    """The flags a generated file gets on top of :data:`STRICT_FLAGS` (hand-written C gets
    none of them), for the compiler ``cc`` (default :data:`CC`): the library's, the
    FMU's and the FMU's Windows unit alike."""
    return (*GENERATED_RELAXED, *GENERATED_OPT, *kernel_flags(cc))


def kernel_flags(cc: str | None = None) -> tuple[str, ...]:
    """Optimisation flags for the generated C: :data:`GCC_KERNEL_FLAGS` under GCC, else none.

    GCC is recognised by its ``--version`` text (its copyright line), whatever the
    name of the command (``gcc``, ``cc``, ``gcc-12``, ``x86_64-w64-mingw32-gcc``).
    """
    return GCC_KERNEL_FLAGS if "Free Software Foundation" in _compiler_info(cc or CC) else ()


def compiler_version(cc: str | None = None) -> str:
    """The first line of ``cc --version`` (default :data:`CC`): part of every cache key.

    Raises
    ------
    CodegenError
        If the compiler cannot be run.
    """
    info = _compiler_info(cc or CC)
    return info.splitlines()[0] if info else (cc or CC)


def _compiler_info(cc: str) -> str:
    """``cc --version`` (asked once per compiler and process)."""
    known = _COMPILER_INFO.get(cc)
    if known is not None:
        return known
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True,
                             timeout=60)
    except (OSError, subprocess.SubprocessError) as err:
        raise CodegenError(f"C compiler {cc!r} is not usable: {err}") from err
    _COMPILER_INFO[cc] = out.stdout
    return out.stdout


_COMPILER_INFO: dict[str, str] = {}


@contextmanager
def build_lock(name: str) -> Iterator[None]:
    """Hold the file lock ``<build>/locks/<name>.lock``: one builder of a thing at a time,
    across threads and processes (pytest workers, a CLI run, campaign workers)."""
    path = build_dir() / "locks" / f"{name}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


CODEGEN_OPTIONS: dict[str, bool | str] = {"with_header": True, "casadi_real": "double"}
"""CasADi's code generator options, the same for every generated unit."""


def generate_c(fns: Sequence[casadi.Function], out_dir: Path, name: str, what: str) -> None:
    """Write ``<name>.c`` and ``<name>.h`` of ``fns`` into ``out_dir`` and :func:`streamline`
    the C: the generation step of every generated unit (no caching)."""
    import casadi as ca

    out_dir.mkdir(parents=True, exist_ok=True)
    cg = ca.CodeGenerator(f"{name}.c", {**CODEGEN_OPTIONS})
    for f in fns:
        cg.add(f)
    cg.generate(str(out_dir) + os.sep)
    streamline_file(out_dir / f"{name}.c", fns, what)


def generate(arm_type: str, out_dir: Path) -> None:
    """Write ``armcosim_gen.c`` and ``.h`` of an arm type into ``out_dir`` (no caching)."""
    from .symbolic.functions import functions

    generate_c(functions(arm_type), out_dir, GEN_NAME, f"arm type {arm_type}")


def run(cmd: Sequence[str], what: str, *, cwd: Path | None = None,
        error: type[ArmcosimError] = CodegenError, timeout: float = 900.0) -> None:
    """Run a build tool; on failure raise ``error`` with ``what``, the command and its
    messages.

    Raises
    ------
    ArmcosimError
        ``error`` (default :class:`CodegenError`): the tool cannot be run, exceeds
        ``timeout`` s or exits non-zero.
    """
    _log.debug("%s%s: %s", what, f" (in {cwd})" if cwd else "", " ".join(cmd))
    try:
        res = subprocess.run(list(cmd), capture_output=True, text=True, timeout=timeout,
                             check=False, cwd=cwd)
    except (OSError, subprocess.SubprocessError) as err:
        raise error(f"{what}: cannot run {cmd[0]!r}: {err}") from err
    if res.returncode != 0:
        raise error(f"{what} failed (exit code {res.returncode}):\n{' '.join(cmd)}\n"
                    f"{res.stderr.strip()}")


def cached_directory(lock: str, directory: Path, digest: str, files: Sequence[str],
                     make: Callable[[Path], None]) -> bool:
    """Make ``directory`` with ``make(tmp)`` unless its ``HASH`` is ``digest`` and it holds
    ``files``; the new directory replaces the old one whole. Returns True if it was made.

    ``tmp`` is a fresh directory beside ``directory``; a failure leaves the old one.
    """
    stamp = directory / "HASH"
    with build_lock(lock):
        if stamp.is_file() and stamp.read_text() == digest \
                and all((directory / f).is_file() for f in files):
            return False
        directory.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"{directory.name}_", dir=directory.parent))
        try:
            make(tmp)
            (tmp / "HASH").write_text(digest)
            if directory.exists():
                shutil.rmtree(directory)
            tmp.rename(directory)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
    return True


def cached_file(lock: str, target: Path, digest: str, make: Callable[[Path], Path]) -> bool:
    """Make ``target`` unless ``<target>.hash`` holds ``digest``: ``make(tmp)`` builds the
    file in the fresh directory ``tmp`` and returns its path, which then replaces
    ``target``. Returns True if it was made."""
    stamp = target.with_name(target.name + ".hash")
    with build_lock(lock):
        if stamp.is_file() and stamp.read_text() == digest and target.is_file():
            return False
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"cc_{target.stem}_", dir=target.parent))
        try:
            make(tmp).replace(target)
            stamp.write_text(digest)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return True


def streamline_file(source: Path, fns: Sequence[casadi.Function], what: str) -> None:
    """:func:`streamline` a generated file in place: the one step every generated unit
    (the ctypes library's and the FMU's) goes through.

    Another CasADi release may write its C differently: its own code is correct, only
    slower, so it is kept, with a warning, rather than failing the build.
    """
    original = source.read_text()
    try:
        text = streamline(original, fns)
    except CodegenError as err:
        _log.warning("%s: generated C kept as CasADi wrote it, without streamlining (%s); "
                     "results are the same, calls are slower", what, err)
        text = original
    source.write_text(text)


_SIGNATURE = (r"\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
              r"casadi_real\* w, int mem\)")
_BODY = re.compile(r"^static int (casadi_f\d+)" + _SIGNATURE + r" \{\n(.*?)^\}\n", re.M | re.S)
_ENTRY = re.compile(r"^CASADI_SYMBOL_EXPORT int (\w+)" + _SIGNATURE
                    + r"\{\n  return (casadi_f\d+)\(arg, res, iw, w, mem\);\n\}\n", re.M)
_READ = re.compile(r"arg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_WRITE = re.compile(r"if \(res\[(\d+)\]!=0\) res\[\1\]\[(\d+)\]=")
# How CasADi's MX code passes arguments to the kernels it calls: its work vectors, or
# an input that it has replaced by zeros when NULL. Anything else might be NULL.
_CALL_ARG = re.compile(r"\b(arg1|res1)\[\d+\]=([^;]*);")
_REF_INPUT = re.compile(r"\b(wr\d+) = ([^;]*);")


def streamline(source: str, fns: Sequence[casadi.Function]) -> str:
    """CasADi's generated C without the per-element NULL checks of the SX kernels.

    Each SX kernel reads ``arg[i][j]`` and writes ``res[i][j]`` directly. Its exported
    entry point first checks that the caller set every input and output pointer; if
    not, :c:func:`acs_null_safe` calls the kernel with zeros for the missing inputs
    and a scratch buffer for the unwanted outputs, as CasADi's C would behave. The
    kernels are also called from CasADi's MX code (``acs_rk4``), which must pass
    them only pointers into its work vectors: that is checked here.

    Raises
    ------
    CodegenError
        If CasADi's output does not have the expected form.
    """
    by_name = {f.name(): f for f in fns}
    streamlined: set[str] = set()

    def kernel(m: re.Match[str]) -> str:
        body = m.group(2)
        if not _READ.search(body) and not _WRITE.search(body):
            return m.group(0)
        streamlined.add(m.group(1))
        body = _WRITE.sub(r"res[\1][\2]=", _READ.sub(r"arg[\1][\2]", body))
        return m.group(0)[: m.start(2) - m.start(0)] + body + "}\n"

    out = _BODY.sub(kernel, source)
    left = "".join(m.group(2) for m in _BODY.finditer(out) if m.group(1) in streamlined)
    if "? arg[" in left or "if (res[" in left:
        raise CodegenError("generated C: a NULL check of an unexpected form is left in a kernel")
    for which, value in _CALL_ARG.findall(out):
        if not re.fullmatch(r"wr?\d+", value):
            raise CodegenError(f"generated C passes {which}[]={value} to a kernel")
    for name, value in _REF_INPUT.findall(out):
        if not re.fullmatch(r"arg\[(\d+)\] \? arg\[\1\] : casadi_zeros", value):
            raise CodegenError(f"generated C sets {name} = {value}")

    entries = {m.group(1): m.group(2) for m in _ENTRY.finditer(out)}
    if set(by_name) - set(entries):
        raise CodegenError(f"generated C: no entry point of the expected form for "
                           f"{sorted(set(by_name) - set(entries))}")
    guarded: list[casadi.Function] = []

    def entry(m: re.Match[str]) -> str:
        name, body = m.group(1), m.group(2)
        if body not in streamlined:
            return m.group(0)
        f = by_name[name]
        if f.sz_arg() != f.n_in() or f.sz_res() != f.n_out():
            raise CodegenError(f"{name}: an SX kernel with extra argument slots")
        guarded.append(f)
        sig = m.group(0)[: m.group(0).index("{")]
        return (f"{sig}{{\n"
                f"  if (acs_any_null(arg, {f.n_in()}, res, {f.n_out()}))\n"
                f"    return acs_null_safe({body}, arg, {f.n_in()}, res, {f.n_out()}, iw, w, "
                "mem);\n"
                f"  return {body}(arg, res, iw, w, mem);\n}}\n")

    out = _ENTRY.sub(entry, out)
    if len(guarded) != sum(body in streamlined for body in entries.values()):
        raise CodegenError("generated C: a streamlined kernel has an unguarded entry point")
    if not guarded:
        return out
    n_io = max(1, *(max(f.n_in(), f.n_out()) for f in guarded))
    nnz_in = max(1, *(f.nnz_in(i) for f in guarded for i in range(f.n_in())))
    nnz_out = max(1, *(f.nnz_out(i) for f in guarded for i in range(f.n_out())))
    helpers = f"""/* armcosim: CasADi's NULL convention at the entry points (codegen.streamline). */
typedef int (*acs_kernel)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
static const casadi_real acs_null_input[{nnz_in}];

static int acs_any_null(const casadi_real** arg, int n_in, casadi_real** res, int n_out) {{
  int i;
  for (i = 0; i < n_in; ++i) if (arg[i] == 0) return 1;
  for (i = 0; i < n_out; ++i) if (res[i] == 0) return 1;
  return 0;
}}

static int acs_null_safe(acs_kernel f, const casadi_real** arg, int n_in, casadi_real** res,
                         int n_out, casadi_int* iw, casadi_real* w, int mem) {{
  const casadi_real* a[{n_io}];
  casadi_real* r[{n_io}];
  casadi_real sink[{nnz_out}];
  int i;
  for (i = 0; i < n_in; ++i) a[i] = arg[i] ? arg[i] : acs_null_input;
  for (i = 0; i < n_out; ++i) r[i] = res[i] ? res[i] : sink;
  return f(a, r, iw, w, mem);
}}

"""
    first = _BODY.search(out)
    assert first is not None  # guarded is not empty
    out = out[: first.start()] + _CLONES + helpers + out[first.start():]
    return _KERNEL_DEF.sub(lambda m: ("ACS_KERNEL\n" if m.group(1) in streamlined else "")
                           + m.group(0), out)


_KERNEL_DEF = re.compile(r"^static int (casadi_f\d+)\(", re.M)
# An SX kernel is one long block of scalar floating-point operations. Under the SSE2
# baseline of x86-64 every operation overwrites one of its operands, so the compiler
# adds a register copy for about every third one (687 movapd in the puma560's
# accel_sim), and 16 registers are too few for it (1074 stack references). AVX's
# three-operand forms need no copies; AVX-512 also has 32 registers (800 stack
# references). GCC and Clang compile an ACS_KERNEL three times, for AVX-512, AVX and
# the baseline, and the dynamic loader picks one once, from what the processor and the
# operating system support (a GNU indirect function: x86-64 ELF with glibc only;
# elsewhere the kernels are compiled once, as before). All three do the same IEEE
# operations in the same order: scalar instructions and no fused multiply-add (GCC
# does not contract under -std=c99; Clang, which would, is told not to), hence the
# same bits. Measured: one fmi3DoStep of the puma560 FMU 11-15 % faster with the AVX
# clone and 5-12 % more with the AVX-512 one (minimum and median of 1500 blocks of 100
# steps, the FMUs timed in turn in one process), the same q to the last bit.
_CLONES = """/* armcosim: the kernels for AVX-512, AVX and baseline x86-64, chosen at load time;
   the same operations, the same results (codegen.streamline). */
#ifndef ACS_KERNEL
#if defined(__has_attribute) && defined(__x86_64__) && defined(__ELF__) && defined(__GLIBC__)
#if __has_attribute(target_clones)
#define ACS_KERNEL __attribute__((target_clones("avx512f", "avx", "default")))
#endif
#endif
#endif
#ifndef ACS_KERNEL
#define ACS_KERNEL
#endif
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

"""


def ensure_generated(arm_type: str) -> ArmBuild:
    """Generate the C of an arm type unless the cached copy has the same hash."""
    root = build_dir()
    info = ArmBuild(arm_type, root / "gen" / arm_type, root / "lib" / f"libarmcosim_{arm_type}.so")
    cached_directory(f"gen_{arm_type}", info.gen_dir, generation_hash(arm_type),
                     [info.source.name, info.header.name], lambda tmp: generate(arm_type, tmp))
    return info


def library_hash(info: ArmBuild) -> str:
    """Content hash of everything that goes into an arm library."""
    return _sha256_files(
        [info.source, info.header, *csrc_files(), *csrc_headers()],
        (GENERATOR_VERSION, compiler_version(), *STRICT_FLAGS, *generated_flags()),
    )


def ensure_library(arm_type: str) -> ArmBuild:
    """Generate (if needed) and compile ``libarmcosim_<T>.so`` (if needed)."""
    info = ensure_generated(arm_type)

    def make(tmp: Path) -> Path:
        objs = [tmp / f"{GEN_NAME}.o"]
        run([CC, *STRICT_FLAGS, *generated_flags(), "-c", str(info.source), "-o", str(objs[0])],
            f"compiling {info.source}")
        for src in csrc_files():
            obj = tmp / (src.stem + ".o")
            run([CC, *STRICT_FLAGS, "-I", str(info.gen_dir), "-I", str(CSRC_DIR), "-c",
                 str(src), "-o", str(obj)], f"compiling {src}")
            objs.append(obj)
        out = tmp / info.library.name
        run([CC, "-shared", "-o", str(out), *map(str, objs), "-lm"],
            f"linking {info.library.name}")
        return out

    cached_file(f"lib_{arm_type}", info.library, library_hash(info), make)
    return info


def planner_library() -> Path:
    """Compile ``libarmcosim_planner.so`` from ``models/csrc/planner.c`` (if needed): the
    path planner the gateway's trajectories call (armcosim.gateway.trajectory), with the
    flags of the arm libraries and the same content-hash cache. Returns its path."""
    header = PLANNER_SOURCE.with_suffix(".h")
    target = build_dir() / "lib" / "libarmcosim_planner.so"
    digest = _sha256_files([PLANNER_SOURCE, header],
                           (GENERATOR_VERSION, compiler_version(), *STRICT_FLAGS))

    def make(tmp: Path) -> Path:
        obj = tmp / "planner.o"
        run([CC, *STRICT_FLAGS, "-I", str(CSRC_DIR), "-c", str(PLANNER_SOURCE), "-o", str(obj)],
            f"compiling {PLANNER_SOURCE}")
        out = tmp / target.name
        run([CC, "-shared", "-o", str(out), str(obj), "-lm"], f"linking {target.name}")
        return out

    cached_file("lib_planner", target, digest, make)
    return target


def build_all(arm_types: Sequence[str] | None = None, jobs: int = 2) -> dict[str, float]:
    """Build every arm type (two at a time by default); returns seconds per type."""
    from .symbolic.functions import ARM_TYPES

    types = list(arm_types or ARM_TYPES)

    def one(t: str) -> float:
        t0 = time.perf_counter()
        ensure_library(t)
        return time.perf_counter() - t0

    # Generation holds the GIL, but compilation runs in gcc subprocesses: threads
    # overlap one type's compile with the next type's generation.
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return dict(zip(types, pool.map(one, types), strict=True))
