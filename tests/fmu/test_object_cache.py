"""compile_binary's object cache: an object is reused exactly when its source, a header
it includes, the flags and the compiler are the same (checked by refusing the compiler)."""

from __future__ import annotations

import ctypes
from collections.abc import Sequence
from pathlib import Path

import pytest

from armcosim.models import fmu_package
from armcosim.models.fmu_package import FmuBuildError, SourceFile, compile_binary


def _sources(d: Path, value: int) -> list[SourceFile]:
    d.mkdir(parents=True, exist_ok=True)
    (d / "value.h").write_text(f"#define VALUE {value}\n", encoding="utf-8")
    (d / "unit.c").write_text('#include "value.h"\n'
                              '#define API __attribute__((visibility("default")))\n'
                              "API int unit_value(void);\n"
                              "API int unit_value(void) { return VALUE; }\n", encoding="utf-8")
    return [SourceFile(d / "unit.c")]


def _build(tmp: Path, src: Path, files: list[SourceFile], out: str) -> int:
    lib = compile_binary(sources_dir=src, c_files=files, output=tmp / out,
                         object_dir=tmp / f"obj_{out}", object_cache=tmp / "cache")
    return int(ctypes.CDLL(str(lib)).unit_value())


def test_an_object_is_compiled_once_and_again_when_a_header_changes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "src"
    assert _build(tmp_path, src, _sources(src, 7), "a.so") == 7
    run = fmu_package._run
    compiled: list[str] = []

    def refuse_compiling(command: Sequence[str], what: str, cwd: Path) -> str:
        if "-c" in command:
            compiled.append(what)
            if refuse:
                raise FmuBuildError(f"refused: {what}")
        return run(command, what, cwd)

    monkeypatch.setattr(fmu_package, "_run", refuse_compiling)
    refuse = True
    # the same source, header, flags and compiler, staged elsewhere: no compiler run
    other = tmp_path / "other"
    assert _build(tmp_path, other, _sources(other, 7), "b.so") == 7
    assert compiled == []
    refuse = False
    # a header the source includes changed: compiled again, and the new value is linked
    assert _build(tmp_path, src, _sources(src, 8), "c.so") == 8
    assert compiled == ["compile unit.c"]
