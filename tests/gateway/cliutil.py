"""The CLI in a subprocess, and the TOML files it reads.

The files are written by tomli-w (a TOML writer we did not write), so a test's input is
valid TOML whatever it holds (nested tables, inline tables, ``nan``, ``inf``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import tomli_w


def cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess[str]:
    """``python -m armcosim.gateway ARGS`` with its output captured; never raises on exit codes."""
    return subprocess.run([sys.executable, "-m", "armcosim.gateway", *args],
                          capture_output=True, text=True, timeout=timeout, check=False)


def toml_text(data: dict[str, Any]) -> str:
    """``data`` as TOML text (sub-dicts become tables)."""
    return tomli_w.dumps(data)


def write_toml(path: Path, data: dict[str, Any]) -> Path:
    """Write ``data`` to ``path`` as TOML; returns ``path``."""
    path.write_text(toml_text(data))
    return path


def assert_refused(res: subprocess.CompletedProcess[str], *fragments: str,
                   one_line: bool = False) -> None:
    """A refusal: exit 2, no traceback, every fragment in stderr (in one line if asked)."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    if one_line:
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
    for f in fragments:
        assert f in res.stderr, (f, res.stderr)
