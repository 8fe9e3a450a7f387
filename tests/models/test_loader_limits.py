"""Robot files that used to crash the loader (issue 17, item 6): each is refused, exit 2.

Every case runs ``armcosim check`` as a separate process (or ``build`` through the
CLI's ``main``) and asserts exit 2, no traceback, and the field named in the message.
Run with ``python -m pytest tests/models/test_loader_limits.py -q``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from armcosim.gateway.cli import main
from armcosim.models import codegen
from armcosim.models.errors import RobotFileError
from armcosim.models.fmu_build import ensure_fmu, fmu_path
from armcosim.models.robot import (
    ABSURD,
    MAX_FILE_BYTES,
    MAX_NESTING,
    NAME_MAX,
    ROBOTS_DIR,
    load_robot_spec,
    nesting_depth,
)

PUMA = (ROBOTS_DIR / "puma560.toml").read_text(encoding="utf-8")


def check(target: Path | str) -> subprocess.CompletedProcess[str]:
    """``armcosim check TARGET`` in a separate process (a crash cannot hide in-process)."""
    return subprocess.run([sys.executable, "-m", "armcosim.gateway", "check", str(target)],
                          capture_output=True, text=True, timeout=120, check=False)


def assert_refused(run: subprocess.CompletedProcess[str], field: str, *words: str) -> str:
    """Exit 2, no traceback, and a problem line naming ``field``; returns stderr."""
    assert run.returncode == 2, (run.returncode, run.stderr[-2000:])
    assert "Traceback" not in run.stderr
    line = next((ln for ln in run.stderr.splitlines() if f"error: {field} = " in ln), None)
    assert line is not None, f"no problem names {field}: {run.stderr[-2000:]}"
    for word in words:
        assert word in line, (word, line)
    return run.stderr


def puma_with(tmp_path: Path, stem: str, *, name: str | None = None,
              swap: tuple[str, str] | None = None) -> Path:
    """puma560.toml with another name and/or the first ``swap[0]`` replaced by ``swap[1]``."""
    text = PUMA
    if name is not None:
        text = text.replace('name = "puma560"', f'name = "{name}"', 1)
    if swap is not None:
        assert swap[0] in text, swap[0]
        text = text.replace(swap[0], swap[1], 1)
    path = tmp_path / f"{stem}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_array_nested_50000_deep_is_refused_quickly(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text('name = "deep"\ngravity = ' + "[" * 50_000 + "]" * 50_000 + "\n")
    t0 = time.perf_counter()
    err = assert_refused(check(path), "file", "nested 50000 deep at line 2",
                         f"at most {MAX_NESTING} levels")
    assert "RecursionError" not in err
    assert time.perf_counter() - t0 < 60  # a subprocess, not a timing goal: no hang


def test_dotted_key_of_50000_parts_is_refused(tmp_path: Path) -> None:
    # tomllib takes minutes over such a key (quadratic); the loader refuses it first.
    path = tmp_path / "dotted.toml"
    path.write_text("x" + ".x" * 50_000 + " = 1\n")
    assert_refused(check(path), "file", "nested 50001 deep", "dotted key")


def test_dev_zero_is_refused_as_not_a_regular_file() -> None:
    assert Path("/dev/zero").exists()
    err = assert_refused(check("/dev/zero"), "file", "not a regular file")
    assert "MemoryError" not in err


def test_fifo_is_refused_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "robot.toml"
    os.mkfifo(fifo)
    assert_refused(check(fifo), "file", "not a regular file")


def test_file_over_one_megabyte_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    path.write_text(PUMA + "#" * MAX_FILE_BYTES + "\n")
    assert_refused(check(path), "file", f"more than {MAX_FILE_BYTES} bytes", "1 MB")


def test_integer_of_5000_digits_is_refused_as_toml(tmp_path: Path) -> None:
    # int() refuses more than 4300 digits with a plain ValueError, not a TOMLDecodeError.
    path = puma_with(tmp_path, "digits", swap=("m = 17.4", "m = " + "1" * 5000))
    assert_refused(check(path), "file", "not valid TOML", "digits")


def test_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PUMA.encode("utf-8"))
    run = check(path)
    assert run.returncode == 0, run.stderr
    assert "ok (puma560, arm type RRR" in run.stdout
    assert load_robot_spec(path).joints == load_robot_spec("puma560").joints


def test_name_of_248_characters_is_refused_by_check_and_build(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]
                                                              ) -> None:
    path = puma_with(tmp_path, "long_name", name="p" * 248)
    assert_refused(check(path), "name", f"1 to {NAME_MAX} letters")
    # build refuses it by the same rule, before any work (it used to fail with ENAMETOOLONG).
    assert main(["build", "--robot", str(path), "--fmi", "3"]) == 2
    err = capsys.readouterr().err
    assert re.search(rf"error: name = 'p{{70,}}\.\.\.: expected a name of 1 to {NAME_MAX} ", err)
    assert "Traceback" not in err and "Errno 36" not in err


def test_name_at_the_limit_loads(tmp_path: Path) -> None:
    assert load_robot_spec(puma_with(tmp_path, "n64", name="p" * NAME_MAX)).name == "p" * NAME_MAX


def test_spec_built_in_code_with_a_long_name_cannot_build() -> None:
    spec = replace(load_robot_spec("puma560"), name="p" * 248)
    with pytest.raises(RobotFileError) as info:
        ensure_fmu(spec, fmi_version=3)
    assert info.value.problems[0].path == "name"


@pytest.mark.parametrize(
    ("stem", "old", "new", "field", "words"),
    [
        ("mass_huge", "m = 17.4", "m = 1e300", "joint[2].m", ("up to 1e+06 kg",)),
        ("mass_tiny", "m = 17.4", "m = 1e-300", "joint[2].m", ("0 or from 1e-09",)),
        ("gravity_huge", "gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -1e308]",
         "gravity", ("up to 1e+05 m/s²",)),
        ("length_huge", "a = 0.4318", "a = 1e200", "joint[2].a", ("up to 1e+04 m",)),
        ("cog_huge", "r = [-0.3638, 0.006, 0.2275]", "r = [-0.3638, 1e9, 0.2275]",
         "joint[2].r", ("up to 1e+06 m",)),
        ("inertia_huge", "I = [0.13, 0.524, 0.539, 0.0, 0.0, 0.0]",
         "I = [0.13, 1e200, 1e200, 0.0, 0.0, 0.0]", "joint[2].I", ("kg·m²",)),
        ("viscous_huge", "B = 0.817e-3", "B = 1e50", "joint[2].B", ("N·m·s/rad",)),
        ("coulomb_huge", "Tc = [0.126, -0.071]", "Tc = [1e40, -0.071]", "joint[2].Tc",
         ("N·m",)),
        ("motor_tiny", "Jm = 200e-6\nG = 107.815", "Jm = 1e-300\nG = 107.815", "joint[2].Jm",
         ("from 1e-15",)),
        ("gear_tiny", "G = 107.815", "G = 1e-200", "joint[2].G", ("gear ratio",)),
    ],
)
def test_physically_absurd_value_is_an_error_naming_field_and_range(
        tmp_path: Path, stem: str, old: str, new: str, field: str, words: tuple[str, ...]
) -> None:
    path = puma_with(tmp_path, stem, swap=(old, new))
    err = assert_refused(check(path), field, "plausible", *words)
    assert len([ln for ln in err.splitlines() if ": error: " in ln]) == 1, err


def test_absurd_ranges_leave_the_unit_slip_warnings_reachable() -> None:
    # mm for m and mm/s² for m/s² must still warn, not fail: the error bounds lie beyond.
    assert ABSURD["length"][1] >= 1000 * 10 and ABSURD["gravity"][1] > 1000 * 9.81


def test_two_robot_files_of_one_name_do_not_share_an_fmu(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    text = (ROBOTS_DIR / "example_ppp.toml").read_text(encoding="utf-8")
    text = text.replace('name = "example_ppp"', 'name = "twin_probe"')
    first, second = tmp_path / "a" / "twin.toml", tmp_path / "b" / "twin.toml"
    for path, extra in ((first, ""), (second, "\n# a different file\n")):
        path.parent.mkdir()
        path.write_text(text + extra, encoding="utf-8")
    out = fmu_path(load_robot_spec(first), 3)
    try:
        assert main(["build", "--robot", str(first), "--robot", str(second), "--fmi", "3"]) == 2
        err = capsys.readouterr().err
        assert re.search(r"error: name = 'twin_probe': expected a name no other robot file "
                         rf"uses: .*twin_probe\.fmu was built from {re.escape(str(first))}", err)
        assert "Traceback" not in err
        # The first file still owns its FMU and rebuilds nothing.
        assert main(["build", "--robot", str(first), "--fmi", "3"]) == 0
        assert "up to date" in capsys.readouterr().out
    finally:
        for leftover in (out, out.with_name(out.name + ".hash"),
                         out.with_name(out.name + ".source")):
            leftover.unlink(missing_ok=True)
        shutil.rmtree(codegen.build_dir() / "fmu_work" / "twin_probe", ignore_errors=True)


def test_nesting_depth_skips_strings_and_comments() -> None:
    text = ('a = [[1.5, 2.0], [3.0e-2]]\nb = "x.y.z[[["\nc = \'\'\'\n[[[[\n\'\'\'\n'
            "[tool]\nxyz = [0.1, 0.2]\n[[joint]]\nc.d.e = 1  # [[[[[ a.b.c.d.e.f\n")
    assert nesting_depth(text) == (3, 9)
    assert nesting_depth("k = " + "{ a = " * 20 + "1" + " }" * 20)[0] == 20
