"""Generate C for each arm type with CasADi and compile it, cached by content hash.

Layout (all under ``build/``, git-ignored, reproducible)::

    build/gen/<T>/armcosim_gen.c, armcosim_gen.h   generated, byte-identical on rerun
    build/gen/<T>/HASH                               hash of everything that produced them
    build/lib/libarmcosim_<T>.so                     generated C + models/csrc/*.c
    build/lib/libarmcosim_<T>.so.hash

Generation and compilation are skipped when the recorded hash matches, so a warm
build of all eight arm types costs only the hashing. A file lock per arm type
makes concurrent builds (pytest workers, a CLI run) safe.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .errors import CodegenError

MODELS_DIR = Path(__file__).resolve().parent
REPO_DIR = MODELS_DIR.parent
CSRC_DIR = MODELS_DIR / "csrc"
GEN_NAME = "armcosim_gen"
GENERATOR_VERSION = "1"

CC = os.environ.get("CC", "gcc")
STRICT_FLAGS = ("-std=c99", "-O2", "-fPIC", "-Wall", "-Wextra", "-Werror")
# CasADi's generated code leaves the work-vector and memory arguments of small
# functions unused; nothing else is relaxed, and only on the generated file.
GENERATED_RELAXED = ("-Wno-unused-parameter",)
# CasADi's helpers (casadi_sq, casadi_fabs, ...) have external linkage; under -fPIC
# every use is then a PLT call that cannot be inlined. Nothing interposes them.
GENERATED_OPT = ("-fno-semantic-interposition",)


def build_dir() -> Path:
    """The output root: ``$ARMCOSIM_BUILD_DIR`` or ``<repo>/build``."""
    return Path(os.environ.get("ARMCOSIM_BUILD_DIR", REPO_DIR / "build"))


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


def _compiler_version() -> str:
    try:
        out = subprocess.run([CC, "--version"], capture_output=True, text=True, check=True,
                             timeout=30)
    except (OSError, subprocess.SubprocessError) as err:
        raise CodegenError(f"C compiler {CC!r} is not usable: {err}") from err
    return out.stdout.splitlines()[0] if out.stdout else CC


@contextmanager
def _locked(path: Path) -> Iterator[None]:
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
    cg = ca.CodeGenerator(f"{GEN_NAME}.c", {"with_header": True, "casadi_real": "double"})
    for f in functions(arm_type):
        cg.add(f)
    cg.generate(str(out_dir) + os.sep)


def ensure_generated(arm_type: str) -> ArmBuild:
    """Generate the C of an arm type unless the cached copy has the same hash."""
    root = build_dir()
    gen_dir = root / "gen" / arm_type
    info = ArmBuild(arm_type, gen_dir, root / "lib" / f"libarmcosim_{arm_type}.so")
    want = generation_hash(arm_type)
    stamp = gen_dir / "HASH"
    with _locked(root / "locks" / f"gen_{arm_type}.lock"):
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
        (GENERATOR_VERSION, _compiler_version(), *STRICT_FLAGS, *GENERATED_RELAXED,
         *GENERATED_OPT),
    )


def ensure_library(arm_type: str) -> ArmBuild:
    """Generate (if needed) and compile ``libarmcosim_<T>.so`` (if needed)."""
    info = ensure_generated(arm_type)
    want = library_hash(info)
    stamp = info.library.with_name(info.library.name + ".hash")
    with _locked(build_dir() / "locks" / f"lib_{arm_type}.lock"):
        if stamp.exists() and stamp.read_text() == want and info.library.exists():
            return info
        info.library.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f"cc_{arm_type}_", dir=info.library.parent))
        try:
            objs = [tmp / f"{GEN_NAME}.o"]
            _run([CC, *STRICT_FLAGS, *GENERATED_RELAXED, *GENERATED_OPT, "-c", str(info.source),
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
