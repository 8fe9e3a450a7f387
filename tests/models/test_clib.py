"""models/clib.py, the one binding module: every declared prototype exists in every
generated library and agrees with the C headers it binds (parsed here, not taken from
the binding), and no other module of the package declares a ctypes prototype."""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import pytest

from armcosim.models import clib
from armcosim.models.codegen import CSRC_DIR, ensure_library
from armcosim.models.errors import ModelEvalError
from armcosim.models.symbolic.functions import ARM_TYPES, functions

REPO = Path(__file__).resolve().parents[2]
HELPERS = ("_n_in", "_n_out", "_sparsity_in", "_sparsity_out", "_work")
# A prototype in a C header: return type, name, parameter list (one declaration each).
_DECL = re.compile(r"^\s*(?:const\s+)?[\w\s\*]+?\b(acs_\w+)\s*\(([^;{]*?)\)\s*;", re.M | re.S)
_SIZES = {"int": 4, "long": 8, "long int": 8, "long long": 8, "long long int": 8}


def _header_arity(text: str) -> dict[str, int]:
    out = {}
    for name, params in _DECL.findall(text):
        params = " ".join(params.split())
        out[name] = 0 if params in ("", "void") else params.count(",") + 1
    return out


@pytest.fixture(scope="module", params=ARM_TYPES)
def built(request: pytest.FixtureRequest) -> tuple[str, clib.Library, Path]:
    info = ensure_library(request.param)
    return request.param, clib.Library(info.library), info.header


def test_every_declared_function_exists_with_the_headers_arity(
    built: tuple[str, clib.Library, Path]
) -> None:
    _, lib, _ = built
    arity = _header_arity("\n".join(p.read_text() for p in sorted(CSRC_DIR.glob("*.h"))))
    arity["acs_casadi_int_size"] = 0  # defined in acs_eval.c, which has no header
    # acs_eval_batch is declared in acs_eval.c itself
    source = (CSRC_DIR / "acs_eval.c").read_text()
    m = re.search(r"int acs_eval_batch\(([^)]*)\)", source)
    assert m is not None
    arity["acs_eval_batch"] = m.group(1).count(",") + 1
    declared = lib.declared()
    assert declared, "nothing declared"
    # the plant step (plant.h): k, x, tau, h, n, qdd
    assert "acs_plant_step" in declared and arity["acs_plant_step"] == 6
    # and its one-pointer form (a struct of the same six): the sim backend's per-period call
    assert "acs_plant_period" in declared and arity["acs_plant_period"] == 1
    for name in declared:
        fn = lib.function(name)
        assert name in arity, f"{name} is declared in clib but in no C header"
        assert len(fn.argtypes) == arity[name] == lib.arity(name), name
        assert lib.function(name, checked=False).argtypes is None


def test_generated_functions_and_their_helpers_are_bound(
    built: tuple[str, clib.Library, Path]
) -> None:
    arm_type, lib, header = built
    text = header.read_text()
    # CasADi's integer, as the generated header defines it, is what the library reports
    m = re.search(r"#define casadi_int ([\w ]+)", text)
    assert m is not None
    assert ctypes.sizeof(lib.casadi_int) == _SIZES[m.group(1).strip()]
    arity = _header_arity(text)
    for f in functions(arm_type):
        for helper in ("", *HELPERS):
            name = f.name() + helper
            assert len(lib.function(name).argtypes) == arity[name], name
        assert int(lib.function(f.name() + "_n_in")()) == f.n_in()


def test_unknown_or_missing_functions_and_failures_name_the_function(
    built: tuple[str, clib.Library, Path]
) -> None:
    _, lib, _ = built
    with pytest.raises(ModelEvalError, match="has no function acs_nonexistent"):
        lib.function("acs_nonexistent")
    with pytest.raises(ModelEvalError, match="printf is not a function of the generated"):
        lib.function("printf")
    with pytest.raises(ModelEvalError, match=r"^acs_rne returned 3, expected 0 \(at x\)$"):
        clib.check(3, "acs_rne", " (at x)")
    clib.check(0, "acs_rne")


def test_no_other_module_declares_a_ctypes_prototype() -> None:
    offenders = []
    for root in ("models", "gateway"):
        for path in sorted((REPO / root).rglob("*.py")):
            if path == REPO / "models" / "clib.py":
                continue
            text = path.read_text(encoding="utf-8")
            if re.search(r"\.(argtypes|restype)\s*=", text):
                offenders.append(str(path.relative_to(REPO)))
    assert offenders == []
