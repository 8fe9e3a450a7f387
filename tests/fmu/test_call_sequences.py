"""Random FMI call sequences against the puma560 and the toy FMUs, under ASan and UBSan.

``harness/call_sequence.c`` makes 2 000 random call sequences per FMU and interface
(FMI 2 and 3, Co-Simulation and Model Exchange; the toy adds states with
``initial="exact"``, a calculated parameter and output): legal and illegal calls, wrong value
references, array sizes and NULL arguments. It checks every status against its own model
of the standard's state machine, written from the standards' text (FMI 2.0.5 sections
4.2.4 and 3.2.3, FMI 3.0.2 section 2.3 and the state sections of chapters 3 and 4), not
from the wrapper's tables: an illegal call or wrong argument must return Error, and the
model then moves as the standard says. The FMU's ``sources/`` are compiled with
``-fsanitize=address,undefined -fno-sanitize-recover=all``, so a memory error or
undefined behaviour aborts the run. A run with one table entry of the model inverted
must fail, so the check can fail.

One illegal call is tolerated on purpose, and counted apart: FMI 2 inputs set before
fmi2EnterInitializationMode (FMI 2.0.5 section 2.2.7 forbids it), which FMPy and the FMU
Compliance Checker make; the FMU takes the value and logs the call as non-conforming.

The sanitized builds are cached under ``build/call_sequence/`` by the hash of what goes
into them.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import xml.etree.ElementTree as ET
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from fmpy import extract, read_model_description

from armcosim.models import codegen
from armcosim.models.fmu_build import ensure_fmu
from armcosim.models.fmu_package import FmuRequest, SourceFile, build_fmu, fmi_headers_dir
from tests.fmu.toy.table import INDEX_HTML, INFO, MODEL_C, MODEL_DATA_H, TABLE

HARNESS = Path(__file__).parent / "harness" / "call_sequence.c"
SANITIZE = ("-fsanitize=address,undefined", "-fno-sanitize-recover=all",
            "-fno-omit-frame-pointer", "-g")
SEQUENCES = 2000
MAX_CALLS = 100  # per sequence, 1..MAX_CALLS
SEED = 20261225
# ASan's leak check on: an FMU state or instance not freed fails the run
ENV = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1",
       "PATH": "/usr/bin:/bin"}
FMUS = ("puma560", "toy")
CASES = [(f, v, i) for f in FMUS for v in (2, 3) for i in ("cs", "me")]
# FUNCTION:STATE:CAUSALITY of the non-conformance the FMU takes on purpose (see above)
TOLERATED = {2: ("fmi2SetReal:instantiated:i",), 3: ()}


@dataclass(frozen=True)
class Sanitized:
    """One FMU's binary built from its ``sources/`` with the sanitizers, and its facts."""

    version: int
    binary: Path
    token: str
    args: tuple[str, ...]  # the harness arguments that describe the FMU


def _digest(parts: list[bytes]) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return h.hexdigest()[:16]


def _compiler_version() -> bytes:
    return subprocess.run([codegen.CC, "--version"], check=True, capture_output=True).stdout


def _build(command: list[str], out: Path, cwd: Path | None = None) -> subprocess.Popen[bytes]:
    """Start compiling into ``out.part``; :func:`_finish` moves it to ``out``."""
    return subprocess.Popen([*command, "-o", str(out) + ".part"], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def _finish(job: subprocess.Popen[bytes], out: Path) -> None:
    log, _ = job.communicate(timeout=600)
    assert job.returncode == 0, log.decode(errors="replace")
    Path(str(out) + ".part").replace(out)


def _harness_args(unzipped: Path, version: int) -> tuple[str, tuple[str, ...]]:
    """The instantiation token and the ``var=`` ... arguments of the harness."""
    md = read_model_description(str(unzipped))
    token = md.guid if version == 2 else md.instantiationToken
    # capabilities from the XML itself: FMPy reads FMI 3's providesDirectionalDerivatives
    # under its FMI 2 name
    root = ET.parse(unzipped / "modelDescription.xml").getroot()
    dd = {tag: root.find(tag) for tag in ("ModelExchange", "CoSimulation")}
    flag = "providesDirectionalDerivative" + ("" if version == 2 else "s")
    provides = {tag: e is not None and e.get(flag) == "true" for tag, e in dd.items()}
    variables = md.modelVariables
    state_of = {d.variable.name: d.variable.derivative for d in md.derivatives}
    der = md.derivatives[-1].variable  # der(qd[6]): depends on states and inputs
    state = state_of[der.name]
    states = {v.name for v in state_of.values() if v is not None}
    initial_unknowns = {u.variable.name for u in md.initialUnknowns} if version == 2 else set()

    def first(test: Callable[[Any], bool]) -> list[Any]:
        found = [v for v in variables if test(v)]
        return found[:1]

    chosen = [
        *first(lambda v: v.causality == "independent"),
        *first(lambda v: v.causality == "input"),
        state,  # an output (puma560: initial="calculated", toy: "exact")
        der,  # a local with initial="calculated"
        *first(lambda v: v.causality == "parameter" and v.variability == "fixed"
               and v.max is None),
        *first(lambda v: v.causality == "parameter" and v.max is not None),
        *first(lambda v: v.causality == "parameter" and v.variability == "tunable"),
        *first(lambda v: v.variability == "constant"),
        *first(lambda v: v.causality == "calculatedParameter"),
        *first(lambda v: v.causality == "output" and v.initial == "calculated"
               and v.name not in states),
    ]
    assert len(chosen) >= 8, [v.name for v in chosen]
    codes = {"independent": "t", "input": "i", "output": "o", "parameter": "p",
             "calculatedParameter": "c", "local": "l"}
    var_args = []
    for v in chosen:
        causality = codes[v.causality]
        variability = {"constant": "C", "fixed": "F", "tunable": "T", "discrete": "D",
                       "continuous": "N"}[v.variability]
        # FMPy fills in a default initial for inputs, which have none
        initial = "-" if causality in "ti" else (v.initial or "-")[0]
        value = float(v.start) if v.start is not None else 0.1
        maximum = "-" if v.max is None else repr(float(v.max))
        var_args.append(f"var={v.valueReference}:{causality}:{variability}:{initial}:"
                        f"{int(v.start is not None)}:{int(v.name in states)}:"
                        f"{int(v.name in initial_unknowns)}:{value!r}:{maximum}")
    bad = max(v.valueReference for v in variables) + 1000
    args = (f"nx={len(md.derivatives)}", f"nz={md.numberOfEventIndicators}",
            f"der={der.valueReference}", f"state={state.valueReference}",
            f"category={md.logCategories[0].name}", *var_args, f"bad={bad}",
            f"dd_me={int(provides['ModelExchange'])}", f"dd_cs={int(provides['CoSimulation'])}")
    return token, args


@pytest.fixture(scope="module")
def harness() -> Path:
    """``call_sequence.c`` built with the sanitizers (cached)."""
    headers = fmi_headers_dir()
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", *SANITIZE, "-I", str(headers)]
    # the harness and the header it includes (fmi_functions.h)
    sources = [HARNESS, *sorted(HARNESS.parent.glob("*.h"))]
    key = _digest([*(p.read_bytes() for p in sources), " ".join(flags).encode(),
                   _compiler_version()])
    exe = codegen.build_dir() / "call_sequence" / f"harness-{key}"
    if not exe.exists():
        exe.parent.mkdir(parents=True, exist_ok=True)
        _finish(_build([codegen.CC, *flags, str(HARNESS), "-ldl", "-lm"], exe), exe)
    return exe


def _fmu(name: str, version: int, root: Path) -> Path:
    if name == "puma560":
        return ensure_fmu(name, fmi_version=version)
    request = FmuRequest(TABLE, INFO, (SourceFile(MODEL_C),), (MODEL_DATA_H,), INDEX_HTML)
    return build_fmu(request, fmi_version=2 if version == 2 else 3,
                     output=root / f"toy_fmi{version}.fmu", work_dir=root / "work")


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Sanitized]:
    """Every FMU compiled from its ``sources/`` with the sanitizers, two at a time."""
    root = tmp_path_factory.mktemp("call_sequence")
    headers = fmi_headers_dir()
    flags = ["-std=c99", "-O1", "-fPIC", "-shared", *SANITIZE, "-Wall", "-Wextra",
             "-Wno-unused-parameter", "-I", ".", "-I", str(headers)]
    jobs: list[tuple[subprocess.Popen[bytes], Path]] = []
    built: dict[tuple[str, int], Sanitized] = {}
    for name, version in ((f, v) for f in FMUS for v in (2, 3)):
        if len(jobs) == 2:  # two cores
            _finish(*jobs.pop(0))
        fmu = _fmu(name, version, root)
        unzipped = Path(extract(str(fmu), str(root / f"{name}_fmi{version}")))
        md = read_model_description(str(unzipped))
        sources = unzipped / "sources"
        files = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        key = _digest([*(p.read_bytes() for p in sorted(sources.iterdir())),
                       " ".join(flags).encode(), _compiler_version()])
        binary = codegen.build_dir() / "call_sequence" / f"{name}-fmi{version}-{key}.so"
        if not binary.exists():
            binary.parent.mkdir(parents=True, exist_ok=True)
            jobs.append((_build([codegen.CC, *flags, *files, "-lm"], binary, sources), binary))
        token, args = _harness_args(unzipped, version)
        built[name, version] = Sanitized(version, binary, token, args)
    for job, binary in jobs:
        _finish(job, binary)
    for s in built.values():  # the instrumentation is really in the FMU
        symbols = subprocess.run(["nm", "-D", "--undefined-only", str(s.binary)], check=True,
                                 capture_output=True, text=True).stdout
        assert "__asan_report" in symbols and "__ubsan_handle" in symbols
    return built


@dataclass
class Run:
    returncode: int
    stdout: str
    stderr: str
    calls: int
    counts: dict[str, dict[str, tuple[int, int]]]  # function -> kind -> (accepted, refused)
    mismatches: list[str]
    refused: list[str]
    refused_legal: dict[tuple[str, str], int]  # (function, state) -> legal calls refused


def run_harness(harness: Path, fmu: Sanitized, interface: str, *extra: str,
                sequences: int = SEQUENCES) -> Run:
    args = [a for a in fmu.args if not a.startswith(("dd_me=", "dd_cs="))]
    dd = next(a for a in fmu.args if a.startswith(f"dd_{interface}=")).split("=")[1]
    command = [str(harness), f"fmi={fmu.version}", f"iface={interface}", f"lib={fmu.binary}",
               f"token={fmu.token}", f"sequences={sequences}", f"calls={MAX_CALLS}",
               f"seed={SEED}", f"dd={dd}", *args,
               *(f"tolerate={t}" for t in TOLERATED[fmu.version]), *extra]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=300, env=ENV,
                          check=False)
    counts: dict[str, dict[str, tuple[int, int]]] = defaultdict(dict)
    refused_legal: dict[tuple[str, str], int] = {}
    calls = -1
    for line in proc.stdout.splitlines():
        parts = line.split()
        if parts[0] == "count":
            counts[parts[1]][parts[2]] = (int(parts[3]), int(parts[4]))
        elif parts[0] == "refused_legal":
            refused_legal[parts[1], parts[2]] = int(parts[3])
        elif parts[0] == "calls":
            calls = int(parts[1])
    lines = proc.stdout.splitlines()
    return Run(proc.returncode, proc.stdout, proc.stderr, calls, counts,
               [ln for ln in lines if ln.startswith("mismatch ")],
               [ln for ln in lines if ln.startswith("refused ")], refused_legal)


def _sanitizer_silent(run: Run) -> None:
    for marker in ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:"):
        assert marker not in run.stderr, run.stderr[-4000:]


@pytest.mark.parametrize(("fmu", "version", "interface"), CASES,
                         ids=[f"{f}-fmi{v}-{i}" for f, v, i in CASES])
def test_random_call_sequences_find_no_accepted_illegal_call(
        harness: Path, sanitized: dict[tuple[str, int], Sanitized], fmu: str, version: int,
        interface: str) -> None:
    run = run_harness(harness, sanitized[fmu, version], interface)
    _sanitizer_silent(run)
    assert run.returncode == 0, "\n".join(run.mismatches[:20]) or run.stderr[-4000:]
    assert run.mismatches == []
    assert run.calls > SEQUENCES * 20  # about 50 per sequence
    # every function of the FMI version was called, and the checks had work to do:
    # illegal calls refused, legal ones accepted, in every function where either exists
    assert len(run.counts) >= (42 if version == 2 else 70)
    illegal = sum(k.get("illegal", (0, 0))[1] for k in run.counts.values())
    badarg = sum(k.get("badarg", (0, 0))[1] for k in run.counts.values())
    legal = sum(k.get("legal", (0, 0))[0] for k in run.counts.values())
    assert illegal > 5_000 and badarg > 5_000 and legal > 50_000
    fn = f"fmi{version}"
    key = {"cs": ["DoStep"], "me": ["EnterContinuousTimeMode", "SetContinuousStates",
                                    "CompletedIntegratorStep"]}[interface]
    for name in [f"{fn}ExitInitializationMode", f"{fn}Terminate", *(fn + k for k in key)]:
        accepted, _ = run.counts[name]["legal"]
        assert accepted >= 50, (name, run.counts[name])
    if interface == "cs":  # huge torques make some steps discard, and the run goes on
        assert run.counts[f"{fn}DoStep"]["legal"][1] > 0
    for t in TOLERATED[version]:  # made, and counted apart from the illegal calls
        assert sum(run.counts[t.split(":")[0]]["tolerated"]) > 0


@pytest.mark.parametrize(("version", "interface", "function", "state"), [
    (2, "cs", "fmi2DoStep", "step"),
    (2, "me", "fmi2EnterContinuousTimeMode", "event"),
    (3, "cs", "fmi3DoStep", "step"),
    (3, "me", "fmi3SetContinuousStates", "continuousTime"),
])
def test_a_wrong_oracle_entry_is_detected(harness: Path,
                                          sanitized: dict[tuple[str, int], Sanitized],
                                          version: int, interface: str, function: str,
                                          state: str) -> None:
    # The check is not vacuous: called "illegal" where the standard allows it, the
    # FMU's OK is reported as an accepted illegal call and the run fails.
    run = run_harness(harness, sanitized["puma560", version], interface,
                      f"flip={function}:{state}", sequences=300)
    _sanitizer_silent(run)
    assert run.returncode == 1
    assert any(f"{function} in {state}: illegal (illegal in this state) returned 0" in m
               for m in run.mismatches), run.mismatches[:5]


def test_a_call_wrongly_called_legal_shows_as_refused(
        harness: Path, sanitized: dict[tuple[str, int], Sanitized]) -> None:
    # The other direction: called "legal" where the standard forbids it, the FMU's
    # Error is reported as a refused legal call (not a failure: a legal call may fail).
    run = run_harness(harness, sanitized["puma560", 3], "cs",
                      "flip=fmi3ExitInitializationMode:step", sequences=300)
    assert run.returncode == 0
    assert any("fmi3ExitInitializationMode in step returned 3" in r for r in run.refused)


def test_harness_refuses_bad_usage(harness: Path) -> None:
    proc = subprocess.run([str(harness), "fmi=4"], capture_output=True, text=True, timeout=30,
                          env=ENV, check=False)
    assert proc.returncode == 2 and "missing or invalid arguments" in proc.stderr
    assert os.access(harness, os.X_OK)
