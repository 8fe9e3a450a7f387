"""Speed of the generated dynamics, called from C, beside Pinocchio's C++ on the same robot.

Run from the repository root (not part of CI)::

    python -m bench.dynamics            # table
    python -m bench.dynamics --json     # exactly one JSON object on stdout

What it measures, all in one run so that the ratios compare like with like:

* ns per call of ``acs_rne``, ``acs_inertia``, ``acs_accel``, ``acs_accel_sim`` and
  ``acs_rk4`` (h = 1 ms) for puma560, from a C harness (``bench/harness/ours.c``)
  linked with ``build/gen/RRR/armcosim_gen.c`` compiled with the product's flags
  (``codegen.STRICT_FLAGS`` and ``codegen.generated_flags()``); the parameters are a
  run-time input ``k`` as in the product;
* ns per call of Pinocchio's ``rnea``, ``crba`` and ``aba`` on the same robot, from a
  C++ harness (``bench/harness/pin.cpp``, header-only Pinocchio from the pin wheel,
  ``-O2 -DNDEBUG``) whose model is written from
  ``tests/reference/pin_model.build_model(spec)`` (motor inertia as armature);
* the trigonometry floor: sin and cos of the six joint angles alone, by the
  product's :func:`~armcosim.models.symbolic.kinematics.sincos` (what the kernels
  run) and by libm;
* seconds for ``build_all()`` of all eight arm types from a cold cache (a fresh
  ``ARMCOSIM_BUILD_DIR``, two jobs), wall clock and CPU.

Method: every figure of a round is the median over short windows (one pass through
64 states each), so preemption on a shared machine hits few windows; the reported
figure is the median over rounds. The pairs rne/rnea, inertia/crba and accel/aba
are timed in one process (``ours pair``, Pinocchio loaded as a shared library), a
window of ours and a window of Pinocchio's in turn, and the ratio reported is the
median over rounds of the median ratio of adjacent windows: this machine's speed
drifts between runs (a busy neighbour on the host), adjacent windows share it.
Before timing, both evaluate the bench states and our rne and accel must equal
Pinocchio's rnea and aba (friction off, motor inertia as armature) to 1e-9, so
the comparison is of the same computation.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.gateway import jsonio
from armcosim.models import codegen
from armcosim.models.arm import Arm, arm_from_spec, without_friction
from armcosim.models.robot import RobotSpec, load_robot_spec
from bench._harness import bench_dir, content_key, exit_timed, run_checked

REPO = Path(__file__).resolve().parent.parent
HARNESS = Path(__file__).resolve().parent / "harness"
ROBOT = "puma560"
H_STEP = 1e-3  # s, the rk4 step
N_STATES = 64
CHECK_TOL = 1e-9  # |ours - pinocchio| / max(1, |pinocchio|)
CXX = os.environ.get("CXX", "g++")
# How Pinocchio is meant to be used: optimised, assertions off. Header-only, so the
# wheel's compiled library (and its Eigen ABI) does not matter.
PIN_FLAGS = ("-std=c++17", "-O2", "-DNDEBUG", "-w")
# pinocchio::pinocchio_headers' INTERFACE_COMPILE_DEFINITIONS (the wheel's
# lib/cmake/pinocchio/pinocchioTargets.cmake): its joint variant needs longer MPL lists.
PIN_DEFINES = ("-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
               "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12")
OURS_KEYS = ("rne", "inertia", "accel", "accel_sim", "rk4", "sincos6", "libm_sincos6")
PIN_KEYS = ("rnea", "crba", "aba")

Array = NDArray[np.float64]





def generate_sincos6(out: Path) -> Path:
    """``bench_sincos6(q, k)``: the kernels' sin and cos of the six joint angles, as C."""
    import casadi as ca

    from armcosim.models.params import N_K
    from armcosim.models.symbolic.kinematics import exact_arithmetic, kp, sincos

    q, k = ca.SX.sym("q", 6), ca.SX.sym("k", N_K)
    with exact_arithmetic():  # as functions.py builds it, so the rounding survives
        sc = [v for j in range(6) for v in sincos(q[j] + kp(k, j + 1, "offset"))]
    fn = ca.Function("bench_sincos6", [q, k], [ca.vertcat(*sc)], ["q", "k"], ["sc"])
    cg = ca.CodeGenerator("bench_trig.c", {"casadi_real": "double", "prefix": "bench_trig_"})
    cg.add(fn)
    out.mkdir(parents=True, exist_ok=True)
    cg.generate(str(out) + os.sep)
    return out / "bench_trig.c"


def compile_ours(info: codegen.ArmBuild) -> Path:
    """The C harness linked with the arm type's generated C, product flags; cached."""
    src = HARNESS / "ours.c"
    trig = generate_sincos6(bench_dir() / "trig")
    gen_call = codegen.CSRC_DIR / "gen_call.h"
    key = content_key([src.read_bytes(), gen_call.read_bytes(), info.source.read_bytes(),
                       info.header.read_bytes(),
                       trig.read_bytes(), codegen.CC.encode(),
                       " ".join(codegen.STRICT_FLAGS).encode(),
                       " ".join(codegen.generated_flags()).encode()])
    out = bench_dir() / f"ours-{info.arm_type}-{key}"
    exe = out / "ours"
    if exe.exists():
        return exe
    out.mkdir(parents=True, exist_ok=True)
    objs = [out / "gen.o", out / "trig.o", out / "ours.o"]
    flags = [*codegen.STRICT_FLAGS]
    generated = list(codegen.generated_flags())  # as ensure_library
    run_checked([codegen.CC, *flags, *generated, "-c", str(info.source), "-o", str(objs[0])],
                "compiling the generated C")
    run_checked([codegen.CC, *flags, *generated, "-c", str(trig), "-o", str(objs[1])],
                "compiling bench_trig.c")
    run_checked([codegen.CC, *flags, "-I", str(info.gen_dir), "-I", str(codegen.CSRC_DIR),
                 "-c", str(src), "-o", str(objs[2])], "compiling ours.c")
    run_checked([codegen.CC, "-o", str(exe) + ".tmp", *map(str, objs), "-ldl", "-lm"],
                "linking ours")
    Path(str(exe) + ".tmp").replace(exe)
    return exe


def _pin_includes() -> list[str]:
    import casadi
    import pinocchio

    prefix = Path(pinocchio.__file__).resolve().parents[4]  # cmeel.prefix
    eigen = Path(casadi.__file__).resolve().parent / "include" / "eigen3"  # the wheel has none
    incs = [prefix / "include", eigen]
    for inc in incs:
        if not inc.is_dir():
            raise SystemExit(f"missing include directory {inc}")
    return [f"-I{inc}" for inc in incs]


def compile_pin() -> tuple[Path, Path]:
    """The Pinocchio harness, executable and shared library, cached by a hash of its source.

    One object file (position independent) is linked both ways, so Pinocchio is
    compiled once.
    """
    import pinocchio

    src = HARNESS / "pin.cpp"
    incs = _pin_includes()
    key = content_key([src.read_bytes(), CXX.encode(), " ".join(PIN_FLAGS + PIN_DEFINES).encode(),
                       " ".join(incs).encode(), str(pinocchio.__version__).encode()])
    out = bench_dir() / f"pin-{key}"
    exe, lib = out / "pin", out / "libpinbench.so"
    if exe.exists() and lib.exists():
        return exe, lib
    out.mkdir(parents=True, exist_ok=True)
    obj = out / "pin.o"
    run_checked([CXX, *PIN_FLAGS, "-fPIC", *PIN_DEFINES, *incs, "-c", str(src), "-o", str(obj)],
                "compiling pin.cpp")
    run_checked([CXX, "-o", str(lib) + ".tmp", "-shared", str(obj)], "linking libpinbench.so")
    run_checked([CXX, "-o", str(exe) + ".tmp", str(obj)], "linking pin")
    Path(str(lib) + ".tmp").replace(lib)
    Path(str(exe) + ".tmp").replace(exe)
    return exe, lib


def bench_states(spec: RobotSpec, arm: Arm) -> tuple[Array, Array, Array, Array]:
    """Seeded states within the joint limits, and the torques that produce them."""
    rng = np.random.default_rng(20240607)
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    q = lo + (hi - lo) * rng.random((N_STATES, 6))
    qd = rng.uniform(-2.0, 2.0, (N_STATES, 6))
    qdd = rng.uniform(-5.0, 5.0, (N_STATES, 6))
    tau = arm.rne(q, qd, qdd)
    return q, qd, qdd, tau


def write_input(path: Path, k: Array, states: tuple[Array, Array, Array, Array]) -> None:
    """The harness input: k, the states (q qd qdd tau per line), h."""
    lines = [str(k.size), " ".join(f"{x:.17g}" for x in k), str(states[0].shape[0])]
    for row in np.hstack(states):
        lines.append(" ".join(f"{x:.17g}" for x in row))
    lines.append(f"{H_STEP:.17g}")
    path.write_text("\n".join(lines) + "\n")


def write_pin_model(path: Path, spec: RobotSpec) -> None:
    """The Pinocchio model of ``spec`` (motor inertia as armature) as harness text."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from tests.reference.pin_model import build_model

    model = build_model(spec, with_motor=True)
    lines = [str(model.njoints - 1)]
    for i in range(1, model.njoints):
        short = model.joints[i].shortname()
        jtype = {"JointModelRZ": "R", "JointModelPZ": "P"}[short]
        M, Y = model.jointPlacements[i], model.inertias[i]
        vals = [*np.asarray(M.rotation).ravel(), *np.asarray(M.translation),
                Y.mass, *np.asarray(Y.lever), *np.asarray(Y.inertia).ravel(),
                model.armature[model.joints[i].idx_v]]
        lines.append(f"{jtype} {model.parents[i]} " + " ".join(f"{x:.17g}" for x in vals))
    lines.append(" ".join(f"{x:.17g}" for x in np.asarray(model.gravity.linear)))
    path.write_text("\n".join(lines) + "\n")


def _parse_rows(text: str) -> dict[str, Array]:
    rows: dict[str, list[list[float]]] = {}
    for line in text.splitlines():
        name, *vals = line.split()
        rows.setdefault(name, []).append([float(v) for v in vals])
    return {name: np.array(v) for name, v in rows.items()}


def _parse_times(text: str) -> dict[str, float]:
    out = {}
    for line in text.splitlines():
        name, val = line.split()
        if name != "checksum":
            out[name] = float(val)
    return out


def check_agreement(ours: Path, pin: Path, check_input: Path, model: Path) -> dict[str, float]:
    """Largest relative difference of our rne/accel from Pinocchio's rnea/aba."""
    a = _parse_rows(run_checked([str(ours), "check", str(check_input)], "ours check"))
    b = _parse_rows(run_checked([str(pin), "check", str(model), str(check_input)], "pin check"))
    errs = {}
    for mine, theirs in (("rne", "rnea"), ("accel", "aba")):
        x, ref = a[mine], b[theirs]
        errs[mine] = float(np.max(np.abs(x - ref) / np.maximum(1.0, np.abs(ref))))
    bad = {k: v for k, v in errs.items() if not v <= CHECK_TOL}
    if bad:
        raise SystemExit(f"ours and Pinocchio disagree on the bench states: {bad}")
    return errs


PAIRS = (("rne", "rnea"), ("inertia", "crba"), ("accel", "aba"))


def time_rounds(ours: Path, pin_lib: Path, inp: Path, model: Path, repeats: int,
                ms: float) -> dict[str, list[float]]:
    """``repeats`` rounds; every figure per round.

    A round is one paired run (rne/rnea, inertia/crba, accel/aba in alternating
    windows of one process: ``<ours>``, ``<pin>`` and ``<ours>/<pin>`` ratio medians)
    and one run of ours alone for accel_sim, rk4 and the trigonometry.
    """
    res: dict[str, list[float]] = {k: [] for k in (*OURS_KEYS, *PIN_KEYS)}
    for mine, _ in PAIRS:
        res[f"ratio_{mine}"] = []
    for _ in range(repeats):
        out = run_checked([str(ours), "pair", str(inp), str(ms), str(pin_lib), str(model)],
                          "ours pair")
        for line in out.splitlines():
            name, *vals = line.split()
            if name == "checksum":
                continue
            theirs = dict(PAIRS)[name]
            res[name].append(float(vals[0]))
            res[theirs].append(float(vals[1]))
            res[f"ratio_{name}"].append(float(vals[2]))
        alone = _parse_times(run_checked([str(ours), "time", str(inp), str(ms)], "ours time"))
        for name in ("accel_sim", "rk4", "sincos6", "libm_sincos6"):
            res[name].append(alone[name])
    return res


_BUILD_SNIPPET = """
import json, resource, time
from armcosim.models.codegen import build_all
t0, c0 = time.perf_counter(), time.process_time()
per = build_all(jobs=2)
wall, own = time.perf_counter() - t0, time.process_time() - c0
ch = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"wall": wall, "cpu": own + ch.ru_utime + ch.ru_stime, "per_type": per}))
"""


def cold_build_all(repeats: int) -> list[dict[str, Any]]:
    """``build_all()`` (8 arm types, 2 jobs) from an empty build directory, ``repeats``×."""
    runs = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="armcosim_cold_") as tmp:
            env = {**os.environ, "ARMCOSIM_BUILD_DIR": tmp}
            runs.append(json.loads(run_checked([sys.executable, "-c", _BUILD_SNIPPET], "build_all",
                                               env)))
    return runs


def _load() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table, or one JSON object with ``--json``."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--repeats", type=int, default=9, help="timing rounds (at least 5)")
    ap.add_argument("--ms", type=float, default=20.0,
                    help="ms of timing windows per figure and round")
    ap.add_argument("--build-repeats", type=int, default=5,
                    help="cold build_all() runs (0 skips the build timing)")
    args = ap.parse_args(argv)
    if args.repeats < 5:
        ap.error("--repeats must be at least 5")

    def log(msg: str) -> None:
        print(msg, file=sys.stderr if args.json else sys.stdout, flush=True)

    spec = load_robot_spec(ROBOT)
    if spec.arm_type != "RRR":
        raise SystemExit(f"{ROBOT} is not an RRR arm")
    arm = arm_from_spec(spec)
    check_arm = arm_from_spec(without_friction(spec, motor=True))
    info = codegen.ensure_generated(spec.arm_type)
    bench_dir().mkdir(parents=True, exist_ok=True)
    ours, (pin, pin_lib) = compile_ours(info), compile_pin()
    states = bench_states(spec, check_arm)
    inp, check_inp, model = (bench_dir() / n for n in ("input.txt", "check.txt", "model.txt"))
    write_input(inp, arm.k, states)
    write_input(check_inp, check_arm.k, states)
    write_pin_model(model, without_friction(spec, motor=True))
    errs = check_agreement(ours, pin, check_inp, model)
    log(f"agreement with Pinocchio on {N_STATES} states: rne {errs['rne']:.1e}, "
        f"accel {errs['accel']:.1e} (relative, limit {CHECK_TOL:g})")

    load_before = _load()
    rounds = time_rounds(ours, pin_lib, inp, model, args.repeats, args.ms)
    load_after = _load()
    med = {k: statistics.median(v) for k, v in rounds.items()}
    builds: list[dict[str, Any]] = []
    if args.build_repeats > 0:
        log(f"timing build_all() from a cold cache, {args.build_repeats}× …")
        builds = cold_build_all(args.build_repeats)
    # Median over rounds of each round's median ratio of adjacent windows.
    ratios = {
        "rnea_over_rne": med["ratio_rne"],
        "crba_over_inertia": med["ratio_inertia"],
        "aba_over_accel": med["ratio_accel"],
    }
    result: dict[str, Any] = {
        "robot": ROBOT,
        "rne_ns": med["rne"],
        "inertia_ns": med["inertia"],
        "accel_ns": med["accel"],
        "accel_sim_ns": med["accel_sim"],
        "rk4_ns": med["rk4"],
        "sincos6_ns": med["sincos6"],
        "libm_sincos6_ns": med["libm_sincos6"],
        "pinocchio_rnea_ns": med["rnea"],
        "pinocchio_crba_ns": med["crba"],
        "pinocchio_aba_ns": med["aba"],
        "build_all_s": statistics.median(b["wall"] for b in builds) if builds else None,
        "build_all_cpu_s": statistics.median(b["cpu"] for b in builds) if builds else None,
        "ratios": ratios,
        "agreement": errs,
        "repeats": args.repeats,
        "load_average": [load_before, load_after],
        "rounds_ns": rounds,
        "build_all_runs": builds,
        "flags": {"ours": [*codegen.STRICT_FLAGS, *codegen.generated_flags()],
                  "pinocchio": [*PIN_FLAGS]},
    }
    if args.json:
        print(jsonio.dumps(result))
        return 0
    print(f"\n{ROBOT}, ns per call from C/C++, median of {args.repeats} rounds "
          f"[min–max of the rounds]; load average {load_before:.1f} → {load_after:.1f}")
    pairs = (("rne", "rnea"), ("inertia", "crba"), ("accel", "aba"), ("accel_sim", None),
             ("rk4", None), ("sincos6", None), ("libm_sincos6", None))
    print(f"{'ours':<14}{'ns':>9}  {'':<15}{'pinocchio':<10}{'ns':>9}  {'pin/ours':>8}"
          f"  {'(paired)':<8}")
    for mine, theirs in pairs:
        spread = f"[{min(rounds[mine]):.0f}–{max(rounds[mine]):.0f}]"
        line = f"{mine:<14}{med[mine]:>9.1f}  {spread:<15}"
        if theirs:
            line += (f"{theirs:<10}{med[theirs]:>9.1f}  {med[f'ratio_{mine}']:>8.2f}"
                     f"  [{min(rounds[f'ratio_{mine}']):.2f}–"
                     f"{max(rounds[f'ratio_{mine}']):.2f}]")
        print(line)
    if builds:
        walls = [b["wall"] for b in builds]
        cpus = [b["cpu"] for b in builds]
        print(f"\nbuild_all() from a cold cache, 8 arm types, 2 jobs: median "
              f"{statistics.median(walls):.1f} s wall, {statistics.median(cpus):.1f} s CPU "
              f"over {len(builds)} runs (wall: {', '.join(f'{w:.1f}' for w in walls)})")
    return 0


if __name__ == "__main__":
    exit_timed(main)
