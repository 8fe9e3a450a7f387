"""The installed package (a wheel, not the editable checkout) builds and runs an FMU.

The product compiles C at run time: the CasADi-generated code with ``models/csrc``,
and the FMU's wrapper and glue from ``fmu_src/``. A wheel must carry all of those,
and an installed package has no checkout to write ``build/`` into, so it builds
under the user's cache directory. This builds the wheel offline (no build
isolation, no index), installs it into a scratch directory and, in a fresh
interpreter that cannot see the checkout, builds and simulates an FMU.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from fnmatch import fnmatch
from pathlib import Path

import pytest

from armcosim.models import codegen

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())


def _package_data(package: str) -> list[str]:
    data: dict[str, list[str]] = PYPROJECT["tool"]["setuptools"]["package-data"]
    return data.get(package, [])


@pytest.mark.parametrize(("package", "folder"), [("armcosim.fmu_src", "fmu_src"),
                                                 ("armcosim.models.csrc", "models/csrc")])
def test_every_c_source_is_package_data(package: str, folder: str) -> None:
    files = [p.relative_to(REPO / folder) for p in (REPO / folder).rglob("*")
             if p.suffix in (".c", ".h")]
    assert files
    packages = PYPROJECT["tool"]["setuptools"]["packages"]
    missing = []
    for f in files:
        owner = ".".join([package, *f.parent.parts])  # each folder is its own package
        if owner not in packages or not any(fnmatch(f.name, g) for g in _package_data(owner)):
            missing.append(f.as_posix())
    assert not missing, f"{package}: not shipped in a wheel: {missing}"


def test_build_dir_outside_a_checkout_is_the_user_cache(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("ARMCOSIM_BUILD_DIR", raising=False)
    assert codegen.build_dir() == REPO / "build"
    monkeypatch.setattr(codegen, "REPO_DIR", tmp_path / "site-packages" / "armcosim")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert codegen.build_dir() == tmp_path / "cache" / "armcosim"
    monkeypatch.setenv("ARMCOSIM_BUILD_DIR", str(tmp_path / "explicit"))
    assert codegen.build_dir() == tmp_path / "explicit"


_CHILD = r"""
import sys
# Hide the editable checkout (its import finder sits on sys.meta_path) and use the wheel.
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__]
sys.path.insert(0, sys.argv[1])
import armcosim.models, armcosim.gateway.cli as cli
assert armcosim.models.__file__.startswith(sys.argv[1]), armcosim.models.__file__
sys.exit(cli.main(["build", "--robot", "example_ppp", "--fmi", "3"]))
"""


@pytest.mark.timeout(300)
def test_installed_wheel_builds_and_simulates_an_fmu(tmp_path: Path) -> None:
    pytest.importorskip("setuptools", minversion="77")  # the test extra installs it
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, src / name)
    for folder in ("models", "gateway", "fmu_src"):
        shutil.copytree(REPO / folder, src / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "-w", str(wheels), str(src)], check=True, capture_output=True, timeout=240)
    (wheel,) = wheels.glob("armcosim-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("armcosim/fmu_src/wrapper/fmu_core.c", "armcosim/fmu_src/include/fmu_model.h",
              "armcosim/fmu_src/arm/model.c", "armcosim/models/csrc/ik.c",
              "armcosim/models/robots/puma560.toml", "armcosim/gateway/configs/demo_pid.toml"):
        assert f in names, f
    site = tmp_path / "site"
    subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", str(site),
                    str(wheel)], check=True, capture_output=True, timeout=120)
    cache = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items() if k != "ARMCOSIM_BUILD_DIR"}
    env |= {"XDG_CACHE_HOME": str(cache)}
    run = subprocess.run([sys.executable, "-c", _CHILD, str(site)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    fmus = list((cache / "armcosim" / "fmu").glob("example_ppp*.fmu"))
    assert fmus, run.stdout + run.stderr
    assert not (site / "armcosim" / "build").exists()  # nothing written into the install

    from fmpy import simulate_fmu

    result = simulate_fmu(str(fmus[0]), stop_time=0.1, output_interval=0.01)
    assert result["time"][-1] == pytest.approx(0.1)
    q = [result[f"q[{j}]"] for j in range(1, 7)]
    assert all(abs(float(x)) < 10.0 for col in q for x in col)
