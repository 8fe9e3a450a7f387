"""Generate C for each arm type with CasADi and compile it, cached by content hash.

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
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import CodegenError

if TYPE_CHECKING:
    import casadi

_log = logging.getLogger(__name__)

MODELS_DIR = Path(__file__).resolve().parent
REPO_DIR = MODELS_DIR.parent
CSRC_DIR = MODELS_DIR / "csrc"
GEN_NAME = "armcosim_gen"
GENERATOR_VERSION = "2"

CC = os.environ.get("CC", "gcc")
STRICT_FLAGS = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror")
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
GENERATED_OPT = ("-fno-semantic-interposition",)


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


def _sha256_files(paths: Sequence[Path], extra: Sequence[str] = ()) -> str:
    h = hashlib.sha256()
    for item in extra:
        h.update(item.encode())
        h.update(b"\0")
    for path in paths:
        h.update(str(path.relative_to(REPO_DIR)).encode() if path.is_relative_to(REPO_DIR)
                 else path.name.encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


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


def csrc_files() -> list[Path]:
    """Hand-written C compiled into every arm library."""
    return sorted(CSRC_DIR.glob("*.c"))


def generated_flags() -> tuple[str, ...]:
    """The flags the generated file gets on top of :data:`STRICT_FLAGS` (the C in
    ``models/csrc`` gets none of them)."""
    return (*GENERATED_RELAXED, *GENERATED_OPT, *kernel_flags())


def kernel_flags() -> tuple[str, ...]:
    """Optimisation flags for the generated C: :data:`GCC_KERNEL_FLAGS` under GCC, else none.

    GCC is recognised by its ``--version`` text (its copyright line), whatever the
    name of the command (``gcc``, ``cc``, ``gcc-12``).
    """
    return GCC_KERNEL_FLAGS if "Free Software Foundation" in _compiler_info() else ()


def _compiler_version() -> str:
    """The first line of ``$CC --version``."""
    info = _compiler_info()
    return info.splitlines()[0] if info else CC


def _compiler_info() -> str:
    """``$CC --version`` (asked once per compiler and process)."""
    known = _COMPILER_INFO.get(CC)
    if known is not None:
        return known
    try:
        out = subprocess.run([CC, "--version"], capture_output=True, text=True, check=True,
                             timeout=30)
    except (OSError, subprocess.SubprocessError) as err:
        raise CodegenError(f"C compiler {CC!r} is not usable: {err}") from err
    _COMPILER_INFO[CC] = out.stdout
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


def generate(arm_type: str, out_dir: Path) -> None:
    """Write ``armcosim_gen.c`` and ``.h`` of an arm type into ``out_dir`` (no caching)."""
    import casadi as ca

    from .symbolic.functions import functions

    out_dir.mkdir(parents=True, exist_ok=True)
    fns = functions(arm_type)
    cg = ca.CodeGenerator(f"{GEN_NAME}.c", {"with_header": True, "casadi_real": "double"})
    for f in fns:
        cg.add(f)
    cg.generate(str(out_dir) + os.sep)
    streamline_file(out_dir / f"{GEN_NAME}.c", fns, f"arm type {arm_type}")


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
    return out[: first.start()] + helpers + out[first.start():]


def ensure_generated(arm_type: str) -> ArmBuild:
    """Generate the C of an arm type unless the cached copy has the same hash."""
    root = build_dir()
    gen_dir = root / "gen" / arm_type
    info = ArmBuild(arm_type, gen_dir, root / "lib" / f"libarmcosim_{arm_type}.so")
    want = generation_hash(arm_type)
    stamp = gen_dir / "HASH"
    with build_lock(f"gen_{arm_type}"):
        if stamp.exists() and stamp.read_text() == want and info.source.exists() \
                and info.header.exists():
            return info
        tmp = Path(tempfile.mkdtemp(prefix=f"gen_{arm_type}_", dir=root))
        try:
            generate(arm_type, tmp)
            (tmp / "HASH").write_text(want)
            if gen_dir.exists():
                shutil.rmtree(gen_dir)
            gen_dir.parent.mkdir(parents=True, exist_ok=True)
            tmp.rename(gen_dir)
        finally:
            if tmp.exists():
                shutil.rmtree(tmp)
    return info


def _run(cmd: list[str], what: str) -> None:
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    except (OSError, subprocess.SubprocessError) as err:
        raise CodegenError(f"{what}: {err}") from err
    if res.returncode != 0:
        raise CodegenError(f"{what} failed ({' '.join(cmd)}):\n{res.stderr.strip()}")


def library_hash(info: ArmBuild) -> str:
    """Content hash of everything that goes into an arm library."""
    headers = sorted(CSRC_DIR.glob("*.h"))
    return _sha256_files(
        [info.source, info.header, *csrc_files(), *headers],
        (GENERATOR_VERSION, _compiler_version(), *STRICT_FLAGS, *generated_flags()),
    )


def ensure_library(arm_type: str) -> ArmBuild:
    """Generate (if needed) and compile ``libarmcosim_<T>.so`` (if needed)."""
    info = ensure_generated(arm_type)
    want = library_hash(info)
    stamp = info.library.with_name(info.library.name + ".hash")
    with build_lock(f"lib_{arm_type}"):
        if stamp.exists() and stamp.read_text() == want and info.library.exists():
            return info
        info.library.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"cc_{arm_type}_", dir=info.library.parent))
        try:
            objs = [tmp / f"{GEN_NAME}.o"]
            _run([CC, *STRICT_FLAGS, *generated_flags(), "-c", str(info.source),
                  "-o", str(objs[0])], f"compiling {info.source}")
            for src in csrc_files():
                obj = tmp / (src.stem + ".o")
                _run([CC, *STRICT_FLAGS, "-I", str(info.gen_dir), "-I", str(CSRC_DIR), "-c",
                      str(src), "-o", str(obj)], f"compiling {src}")
                objs.append(obj)
            out = tmp / info.library.name
            _run([CC, "-shared", "-o", str(out), *map(str, objs), "-lm"],
                 f"linking {info.library.name}")
            out.replace(info.library)
            stamp.write_text(want)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return info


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
