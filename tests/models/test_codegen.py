"""Generated C: deterministic, cached by content hash, equal to the symbolic functions."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from armcosim.models import codegen
from armcosim.models.errors import CodegenError
from armcosim.models.params import N_K, N_P
from armcosim.models.symbolic.functions import ARM_TYPES, functions


def test_generation_is_byte_identical(tmp_path: Path) -> None:
    codegen.generate("RPR", tmp_path / "a")
    codegen.generate("RPR", tmp_path / "b")
    for name in ("armcosim_gen.c", "armcosim_gen.h"):
        first = (tmp_path / "a" / name).read_bytes()
        assert first == (tmp_path / "b" / name).read_bytes()
        assert first == (codegen.ensure_generated("RPR").gen_dir / name).read_bytes()


def test_cached_build_is_not_redone(monkeypatch: pytest.MonkeyPatch) -> None:
    info = codegen.ensure_library("PRR")
    before = info.library.stat().st_mtime_ns

    def no_compiler(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"the cached library was rebuilt: {args}")

    monkeypatch.setattr(codegen, "run", no_compiler)
    assert codegen.ensure_library("PRR").library == info.library
    assert info.library.stat().st_mtime_ns == before


def test_hash_changes_with_generator_input(monkeypatch: pytest.MonkeyPatch) -> None:
    base = codegen.generation_hash("RRR")
    assert codegen.generation_hash("RRP") != base
    monkeypatch.setattr(codegen, "GENERATOR_VERSION", "test-other")
    assert codegen.generation_hash("RRR") != base


@pytest.mark.parametrize("arm_type", ARM_TYPES)
def test_compiled_library_matches_symbolic(arm_type: str) -> None:
    """casadi.external on the compiled library reproduces the symbolic function to 1e-12."""
    info = codegen.ensure_library(arm_type)
    rng = np.random.default_rng(7)
    # Any finite k exercises the arithmetic; masses and lengths need not be physical here
    # except that M must stay positive definite for accel: derive k from a plausible p.
    p = rng.uniform(0.05, 0.5, N_P)
    k = np.array(ca.external("acs_derive", str(info.library))(p)).ravel()
    assert k.shape == (N_K,)
    for fn in functions(arm_type):
        if fn.name() == "acs_derive":
            continue
        ext = ca.external(fn.name(), str(info.library))
        args = []
        for i in range(fn.n_in()):
            name = fn.name_in(i)
            args.append(k if name == "k" else rng.uniform(-1.0, 1.0, fn.size_in(i)))
        if fn.name() == "acs_rk4":
            args[3] = np.array([1e-3])
        raw_want, raw_got = fn(*args), ext(*args)
        want = raw_want if isinstance(raw_want, tuple) else (raw_want,)
        got = raw_got if isinstance(raw_got, tuple) else (raw_got,)
        for w, g in zip(want, got, strict=True):
            w_arr, g_arr = np.array(w), np.array(g)
            scale = max(1.0, float(np.abs(w_arr).max()))
            assert np.abs(w_arr - g_arr).max() <= 1e-12 * scale, fn.name()


def test_library_exports_the_generated_api() -> None:
    info = codegen.ensure_library("RRR")
    out = subprocess.run(["nm", "-D", "--defined-only", str(info.library)], capture_output=True,
                         text=True, check=True).stdout
    names = {line.split()[-1] for line in out.splitlines() if line.strip()}
    for fn in ("acs_rne", "acs_accel", "acs_rk4", "acs_eval_batch", "acs_rne_work",
               "acs_ikine", "acs_ikine_batch", "acs_servo_step"):
        assert fn in names


def _call(lib: ctypes.CDLL, name: str, args: Sequence[np.ndarray | None],
          outs: Sequence[np.ndarray | None]) -> int:
    """One call of a generated entry point; None passes a NULL pointer."""
    dp = ctypes.POINTER(ctypes.c_double)
    fn = getattr(lib, name)
    fn.restype = ctypes.c_int
    sz = [ctypes.c_longlong() for _ in range(4)]
    assert getattr(lib, f"{name}_work")(*(ctypes.byref(s) for s in sz)) == 0
    arg = (dp * max(1, sz[0].value))(*(dp() if a is None else a.ctypes.data_as(dp) for a in args))
    res = (dp * max(1, sz[1].value))(*(dp() if r is None else r.ctypes.data_as(dp) for r in outs))
    iw = (ctypes.c_longlong * max(1, sz[2].value))()
    w = (ctypes.c_double * max(1, sz[3].value))()
    return int(fn(arg, res, iw, w, 0))


def test_kernels_keep_casadis_null_convention() -> None:
    """The streamlined kernels read and write without checks; their entry points still
    take a NULL input as zeros and a NULL output as not wanted, as CasADi's C does."""
    info = codegen.ensure_library("RRR")
    source = info.source.read_text()
    assert "? arg[3][" not in source.split("acs_rne(")[0].rsplit("static int casadi_f", 1)[1]
    lib = ctypes.CDLL(str(info.library))
    rng = np.random.default_rng(3)
    p = rng.uniform(0.05, 0.5, N_P)
    k = np.zeros(N_K)
    assert _call(lib, "acs_derive", [p], [k]) == 0
    q, qd = rng.uniform(-1.0, 1.0, 6), rng.uniform(-1.0, 1.0, 6)
    want, got = np.full(6, np.nan), np.full(6, np.nan)
    assert _call(lib, "acs_rne", [q, qd, np.zeros(6), k], [want]) == 0
    assert _call(lib, "acs_rne", [q, qd, None, k], [got]) == 0
    assert np.isfinite(want).all()
    assert np.array_equal(want, got)
    assert _call(lib, "acs_rne", [q, qd, None, k], [None]) == 0
    # Two outputs, one of them not wanted.
    det = np.full(1, np.nan)
    both = [np.full(1, np.nan), np.full(1, np.nan)]
    assert _call(lib, "acs_singular", [q, k], both) == 0
    assert _call(lib, "acs_singular", [q, k], [None, det]) == 0
    assert det[0] == both[1][0]


def test_streamline_refuses_unexpected_c_and_generate_keeps_casadis(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    """C of another form is never half-rewritten: streamline raises, generate keeps CasADi's."""
    fns = functions("PPP")
    info = codegen.ensure_generated("PPP")
    source = info.source.read_text()
    # an entry point that no longer calls its kernel in the expected way
    entry = "CASADI_SYMBOL_EXPORT int acs_rne("
    broken = source.replace(entry, entry.replace("acs_rne", "acs_rne_"))
    assert broken != source
    with pytest.raises(CodegenError, match="entry point"):
        codegen.streamline(broken, fns)

    def refuse(text: str, _: object) -> str:
        raise CodegenError("unexpected form (test)")

    monkeypatch.setattr(codegen, "streamline", refuse)
    out = tmp_path / "gen"
    with caplog.at_level("WARNING", logger="armcosim.models.codegen"):
        codegen.generate("PPP", out)
    text = (out / f"{codegen.GEN_NAME}.c").read_text()
    assert "unexpected form (test)" in caplog.text
    assert "arg[0]? arg[0][0] : 0" in text  # CasADi's own NULL-checked reads
    assert "acs_null_safe" not in text


def test_one_pipeline_compiles_both_generated_units_alike(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The ctypes library's generated file and the FMU's generated unit go through the
    same steps: the same runner, one flag set (-Wpedantic included) and the same cache."""
    from armcosim.models import fmu_build

    real = codegen.build_dir()
    lib_gen, fmu_gen = codegen.ensure_generated("RRR"), fmu_build.ensure_fmu_codegen("RRR")
    monkeypatch.setenv("ARMCOSIM_BUILD_DIR", str(tmp_path))
    (tmp_path / "gen").mkdir()
    (tmp_path / "gen_fmu").mkdir()
    # the generated C is reused (same hash); only the compile steps run, recorded
    shutil.copytree(lib_gen.gen_dir, tmp_path / "gen" / "RRR")
    shutil.copytree(fmu_gen.directory, tmp_path / "gen_fmu" / "RRR")
    assert real != tmp_path
    commands: list[list[str]] = []

    def record(cmd: Sequence[str], what: str, **kwargs: object) -> None:
        commands.append(list(cmd))
        out = Path(cmd[cmd.index("-o") + 1])
        cwd = kwargs.get("cwd")
        (out if out.is_absolute() or cwd is None else Path(str(cwd)) / out).write_bytes(b"")

    monkeypatch.setattr(codegen, "run", record)
    codegen.ensure_library("RRR")
    fmu_build.ensure_fmu_object("RRR")
    generated = [c for c in commands
                 if any(a.endswith(("armcosim_gen.c", fmu_build.UNIT_SOURCE)) for a in c)]
    assert len(generated) == 2, commands
    wanted = {*codegen.STRICT_FLAGS, *codegen.generated_flags()}
    assert "-Wpedantic" in wanted and "-fno-semantic-interposition" in wanted
    for cmd in generated:
        assert wanted <= set(cmd), sorted(wanted - set(cmd))
    # the FMU's unit differs only in hiding its symbols (an FMU exports fmi* only)
    flags_of = [{a for a in c if a.startswith("-") and a not in ("-c", "-o", "-I")}
                for c in generated]
    assert flags_of[1] - flags_of[0] == {"-fvisibility=hidden"}
    # and a second call is served from the cache, as the library is
    commands.clear()
    codegen.ensure_library("RRR")
    fmu_build.ensure_fmu_object("RRR")
    assert commands == []


def test_tanh_of_the_kernels_is_within_3_ulp_of_libm() -> None:
    """kinematics.tanh_expm1 (the generated kernels' tanh) against NumPy's tanh (libm),
    on a dense grid, tiny and huge arguments, and the special values."""
    from armcosim.models.symbolic import kinematics as kin

    x = ca.SX.sym("x")
    with kin.exact_arithmetic():
        f = ca.Function("t", [x], [kin.tanh_expm1(x)])
    rng = np.random.default_rng(11)
    xs = np.concatenate([np.linspace(-25.0, 25.0, 20001), rng.uniform(-1e-3, 1e-3, 2000),
                         10.0 ** rng.uniform(-300.0, 3.0, 2000),
                         -(10.0 ** rng.uniform(-300.0, 3.0, 2000))])
    got = np.array(f.map(xs.size)(xs)).ravel()
    want = np.tanh(xs)
    ulp = np.abs(got - want) / np.spacing(np.abs(want))
    assert ulp.max() <= 3.0
    assert float(np.mean(got == want)) > 0.5  # mostly the same bits
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan])
    out = np.array(f.map(special.size)(special)).ravel()
    assert out[0] == 0.0 and not np.signbit(out[0])
    assert out[1] == 0.0 and np.signbit(out[1])
    assert out[2] == 1.0 and out[3] == -1.0 and np.isnan(out[4])
