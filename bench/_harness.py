"""What the benchmarks share: running a build step, content keys, the output folder.

Each benchmark compiles its C/C++ harness once and caches the binary under
``<build>/bench/<name>-<key>/`` where the key hashes everything that went into it
(sources, flags, compiler), so a rerun with nothing changed compiles nothing.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from armcosim.models import codegen


def run_checked(cmd: list[str], what: str, env: dict[str, str] | None = None) -> str:
    """Run a build or harness command; exit with its output when it fails."""
    res = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if res.returncode != 0:
        raise SystemExit(f"{what} failed ({' '.join(cmd)}):\n{res.stdout}\n{res.stderr}")
    return res.stdout


def content_key(parts: list[bytes]) -> str:
    """A short hash of the parts (each terminated, so boundaries count)."""
    h = hashlib.sha256()
    for part in parts:
        h.update(part)
        h.update(b"\0")
    return h.hexdigest()[:16]


def bench_dir() -> Path:
    """Where the harness binaries and their inputs go: ``<build>/bench``."""
    return codegen.build_dir() / "bench"


def exit_timed(main: Callable[[], int]) -> None:
    """Run a benchmark's ``main``, say on stderr how long it took, exit with its code."""
    t_start = time.perf_counter()
    rc = main()
    print(f"(bench took {time.perf_counter() - t_start:.0f} s)", file=sys.stderr)
    raise SystemExit(rc)
