"""The docstring examples of the package run (as ``--doctest-modules`` would; the
package is imported under its installed name, armcosim.*, not by file path)."""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import armcosim

PACKAGES = ("armcosim.models", "armcosim.gateway")


def _modules() -> list[str]:
    names = []
    for package in PACKAGES:
        pkg = importlib.import_module(package)
        for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
            if not info.name.endswith(".__main__"):  # running it is the CLI
                names.append(info.name)
    return sorted(names)


def _examples(name: str) -> int:
    """``>>>`` lines in the module's source: what the doctest run must attempt."""
    module = importlib.import_module(name)
    source = Path(module.__file__ or "").read_text(encoding="utf-8")
    return len(re.findall(r"^\s*>>> ", source, re.M))


WITH_EXAMPLES = [n for n in _modules() if _examples(n)]


def test_the_package_has_examples_to_run() -> None:
    assert armcosim.__name__ == "armcosim"
    assert {"armcosim.models.fmu_interface", "armcosim.models.ik"} <= set(WITH_EXAMPLES)


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_docstring_examples_run(name: str) -> None:
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS, report=True)
    assert result.failed == 0
    # every example is run: none is skipped and none hides outside a docstring
    assert result.attempted == _examples(name)
