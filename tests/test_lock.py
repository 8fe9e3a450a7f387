"""The lock is the install: uv.lock agrees with pyproject.toml and the environment with both.

``./do`` and ``.ci/run`` install only from ``uv.lock`` (``uv sync --frozen``) and uv itself
from ``.ci/uv-requirements.txt`` (pip ``--require-hashes``). These tests fail when
pyproject.toml is edited without ``./do lock``, when the build backend in
``[build-system]`` drifts from the locked one, when uv's pin disagrees with
``[tool.uv] required-version``, or when the running environment holds a version the lock
does not name (something was installed around it).
"""

from __future__ import annotations

import re
import sysconfig
import tomllib
from importlib import metadata
from pathlib import Path
from typing import Any

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

REPO = Path(__file__).resolve().parents[1]


def _load(name: str) -> dict[str, Any]:
    return tomllib.loads((REPO / name).read_text())


def _req_key(r: Requirement, extra: str | None = None) -> tuple[str, str, str, str]:
    marker = f"extra == '{extra}'" if extra else (str(r.marker) if r.marker else "")
    return (canonicalize_name(r.name), ",".join(sorted(r.extras)),
            ",".join(sorted(str(s) for s in r.specifier)), marker)


def _lock_key(entry: dict[str, Any]) -> tuple[str, str, str, str]:
    spec = ",".join(sorted(s.strip() for s in entry.get("specifier", "").split(",") if s))
    return (canonicalize_name(entry["name"]), ",".join(sorted(entry.get("extras", []))),
            spec, entry.get("marker", ""))


def lock_problems(pyproject: dict[str, Any], lock: dict[str, Any]) -> list[str]:
    """Every way ``lock`` fails to be the resolution of ``pyproject`` (empty: they agree)."""
    problems: list[str] = []
    project = pyproject["project"]
    (me,) = [p for p in lock["package"] if p["name"] == project["name"]]
    want = {_req_key(Requirement(s)) for s in project["dependencies"]}
    for extra, reqs in project.get("optional-dependencies", {}).items():
        want |= {_req_key(Requirement(s), extra) for s in reqs}
    have = {_lock_key(e) for e in me["metadata"]["requires-dist"]}
    problems += [f"pyproject.toml has {k} but uv.lock does not" for k in sorted(want - have)]
    problems += [f"uv.lock has {k} but pyproject.toml does not" for k in sorted(have - want)]
    groups = pyproject.get("dependency-groups", {})
    locked_groups = me["metadata"].get("requires-dev", {})
    for group in sorted(set(groups) | set(locked_groups)):
        g_want = {_req_key(Requirement(s)) for s in groups.get(group, [])}
        g_have = {_lock_key(e) for e in locked_groups.get(group, [])}
        if g_want != g_have:
            problems.append(f"dependency group {group!r}: pyproject.toml {sorted(g_want)} "
                            f"!= uv.lock {sorted(g_have)}")
    versions: dict[str, list[Version]] = {}
    for p in lock["package"]:
        versions.setdefault(canonicalize_name(p["name"]), []).append(Version(p["version"]))
    every = [Requirement(s) for s in project["dependencies"]]
    every += [Requirement(s) for reqs in project.get("optional-dependencies", {}).values()
              for s in reqs]
    every += [Requirement(s) for reqs in groups.values() for s in reqs]
    for r in every:
        name = canonicalize_name(r.name)
        if name not in versions:
            problems.append(f"{r.name}: not in uv.lock")
            continue
        bad = [str(v) for v in versions[name] if not r.specifier.contains(v, prereleases=True)]
        if bad:
            problems.append(f"{r.name}: locked {bad} outside {r.specifier}")
    return problems


def test_lock_agrees_with_pyproject() -> None:
    assert lock_problems(_load("pyproject.toml"), _load("uv.lock")) == []


@pytest.mark.parametrize("edit", ["add", "narrow", "drop-group"])
def test_lock_check_sees_a_pyproject_edited_without_relocking(edit: str) -> None:
    pyproject, lock = _load("pyproject.toml"), _load("uv.lock")
    if edit == "add":
        pyproject["project"]["dependencies"].append("requests>=2")
    elif edit == "narrow":  # a range the locked numpy is outside of
        deps = pyproject["project"]["dependencies"]
        deps[:] = [d for d in deps if not d.startswith("numpy")] + ["numpy<1"]
    else:
        pyproject["dependency-groups"].pop("build")
    assert lock_problems(pyproject, lock)


def test_build_backend_is_the_locked_one() -> None:
    pyproject = _load("pyproject.toml")
    build = {_req_key(Requirement(s)) for s in pyproject["build-system"]["requires"]}
    group = {_req_key(Requirement(s)) for s in pyproject["dependency-groups"]["build"]}
    assert build == group, "[build-system] requires and the 'build' group must be the same"
    uv = pyproject["tool"]["uv"]
    assert "build" in uv["default-groups"]
    assert pyproject["project"]["name"] in uv["no-build-isolation-package"]


def test_uv_pin_has_hashes_and_matches_required_version() -> None:
    required = _load("pyproject.toml")["tool"]["uv"]["required-version"]
    text = (REPO / ".ci" / "uv-requirements.txt").read_text()
    pins = re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)", text, flags=re.M)
    assert pins == [("uv", required.removeprefix("=="))]
    assert len(re.findall(r"--hash=sha256:[0-9a-f]{64}", text)) >= 10  # every platform


def test_environment_is_what_the_lock_says() -> None:
    lock = _load("uv.lock")
    locked: dict[str, set[str]] = {}
    for p in lock["package"]:
        if "editable" not in p.get("source", {}):
            locked.setdefault(canonicalize_name(p["name"]), set()).add(p["version"])
    checked, wrong = 0, []
    # the environment's own site-packages: importing setuptools puts its vendored
    # copies (setuptools/_vendor/*.dist-info) on sys.path, which are not installs
    site = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    for dist in metadata.distributions(path=sorted(site)):
        name = canonicalize_name(dist.metadata["Name"])
        if name in locked:
            checked += 1
            if dist.version not in locked[name]:
                wrong.append(f"{name} {dist.version} (lock: {sorted(locked[name])})")
    assert not wrong, f"installed around the lock: {wrong}"
    assert checked >= 50, checked  # the environment really is the locked one
