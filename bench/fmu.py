"""Speed of the arm FMU: one Co-Simulation step from C, beside MuJoCo, and through FMPy.

Run from the repository root (not part of CI)::

    python -m bench.fmu                 # table
    python -m bench.fmu --json          # exactly one JSON object on stdout
    python -m bench.fmu --build-times   # also time building every shipped robot's FMUs

What it measures, in one run so that the ratios compare like with like on a noisy
machine (every figure is the median over ``--repeats`` rounds, harnesses alternating):

* ``dostep_c_ns``: one 1 ms ``fmi3DoStep`` of the puma560 FMU (h_internal = 1 ms, so
  one RK4 step), called from a C harness (``bench/harness/fmu_dostep.c``) that
  ``dlopen``\\ s the FMU's own binary;
* ``rk4_direct_ns``: the generated ``acs_rk4`` alone, linked with the arm type's cached
  object (``bench/harness/rk4_direct.c``): the floor under ``dostep_c_ns``;
* ``mujoco_rk4_step_ns``: ``mj_step`` of the same Puma in MuJoCo (RK4 integrator, 1 ms
  time step), timed from C (``bench/harness/mujoco_step.c`` linked with the wheel's
  ``libmujoco``), no Python in the loop. The MJCF is written here from the robot file:
  the same DH frames, masses, centres of mass, inertia tensors and joint axes, armature
  = G²·Jm, damping = G²·B, joint ranges; no Coulomb friction (MuJoCo's frictionloss is
  a constraint, not a law one can match). Two of the published Puma tensors violate the
  triangle inequality, which MuJoCo refuses: link 1 gets Ixx = Izz = Iyy/2 (without
  effect on the dynamics: joint 1 turns it about its y axis only) and link 3 gets
  Iyy = Ixx + Izz; link 1's zero mass becomes 1e-9 kg at its origin on the joint axis.
  Before timing, MuJoCo's qacc (``mj_forward``) is checked against ours (``Arm.accel``,
  same modified tensors, Tc = 0) at seeded states;
* ``fmpy_steps_per_s``: a 10 s simulation at 1 ms through FMPy's low-level API with
  prebuilt ctypes arrays (per step: set 6 inputs, ``fmi3DoStep``, get 12 outputs), as
  the ``fmu`` backend drives it.

Targets: MuJoCo / ours >= 4.5 (the median of the per-round ratios: each round times
both, so a slower spell of the shared machine cancels) and >= 50 000 FMPy steps per
second.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from armcosim.gateway import jsonio
from armcosim.models import codegen
from armcosim.models.arm import arm_from_spec
from armcosim.models.fmu_build import ensure_fmu, ensure_fmu_codegen, ensure_fmu_object
from armcosim.models.params import robot_params
from armcosim.models.robot import N_JOINTS, JointSpec, RobotSpec, load_robot_spec
from bench._harness import bench_dir, content_key, run_checked

HARNESS = Path(__file__).resolve().parent / "harness"
ROBOT = "puma560"
H = 1e-3  # s: communication step = internal RK4 step = MuJoCo time step
C_STEPS = 10_000  # per timing round of the C harnesses (10 s of simulated time)
FMPY_STEPS = 10_000
CHECK_TOL = 1e-9  # |mujoco qacc - ours| / max(1, |ours|)
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror")
VR_H_INTERNAL = 313  # models/fmu_variables.py
TARGET_RATIO = 4.5  # issue 16; 6 is the aim beyond (4 dynamics evaluations ~ 0.9 µs)
TARGET_FMPY = 50_000.0

Array = NDArray[np.float64]





def _compile(name: str, sources: list[Path], flags: list[str], libs: list[str]) -> Path:
    key = content_key([*(s.read_bytes() for s in sources), " ".join(flags + libs).encode(),
                       codegen.CC.encode()])
    exe = bench_dir() / f"{name}-{key}" / name
    if exe.exists():
        return exe
    exe.parent.mkdir(parents=True, exist_ok=True)
    run_checked([codegen.CC, *flags, *map(str, sources), "-o", str(exe) + ".tmp", *libs],
                f"compiling {name}")
    Path(str(exe) + ".tmp").replace(exe)
    return exe


# ---------------------------------------------------------------------------
# MuJoCo model of the robot
# ---------------------------------------------------------------------------


def mujoco_spec(spec: RobotSpec) -> RobotSpec:
    """The robot with the changes MuJoCo needs (see the module docstring); Tc = 0."""
    joints = []
    for i, j in enumerate(spec.joints):
        ixx, iyy, izz, ixy, iyz, ixz = j.I
        if i == 0 and ixx == 0.0 and izz == 0.0:
            ixx = izz = iyy / 2
        if iyy > ixx + izz:
            iyy = ixx + izz
        if ixx > iyy + izz or izz > ixx + iyy:
            raise SystemExit(f"{spec.name}: joint {i + 1}'s inertia needs another fix")
        joints.append(replace(j, I=(ixx, iyy, izz, ixy, iyz, ixz), Tc=(0.0, 0.0)))
    return replace(spec, joints=tuple(joints))


def _tz(d: float) -> Array:
    T = np.eye(4)
    T[2, 3] = d
    return T


def _tx(a: float) -> Array:
    T = np.eye(4)
    T[0, 3] = a
    return T


def _rz(t: float) -> Array:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _rx(t: float) -> Array:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _pose(T: Array) -> str:
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    p = T[:3, 3]
    return f'pos="{p[0]:.17g} {p[1]:.17g} {p[2]:.17g}" quat="{w:.17g} {x:.17g} {y:.17g} {z:.17g}"'


def _tail(j: JointSpec) -> Array:
    """The fixed part of A_i after the joint's own motion (frame of body i -> DH frame i)."""
    if j.type == "R":
        return _tz(j.d) @ _tx(j.a) @ _rx(j.alpha)
    return _tx(j.a) @ _rx(j.alpha)


def _zero(j: JointSpec) -> Array:
    """Body i in the frame before the joint, at q = 0 (the joint moves along/about its z)."""
    if j.type == "R":
        return _rz(j.offset)
    return _rz(j.theta) @ _tz(j.offset)


def write_mjcf(spec: RobotSpec, path: Path) -> None:
    """MJCF of ``spec``: a chain of bodies in DH frames, RK4 at 1 ms, no contacts."""
    g = " ".join(f"{x:.17g}" for x in spec.gravity)
    lines = ['<mujoco model="armcosim_bench">', '  <compiler angle="radian" autolimits="true"/>',
             f'  <option timestep="{H}" integrator="RK4" gravity="{g}"/>', "  <worldbody>"]
    parent = spec.base_matrix
    indent = "    "
    for i, j in enumerate(spec.joints, start=1):
        lines.append(f'{indent}<body name="link{i}" {_pose(parent @ _zero(j))}>')
        indent += "  "
        kind = "hinge" if j.type == "R" else "slide"
        lines.append(f'{indent}<joint name="j{i}" type="{kind}" axis="0 0 1" '
                     f'armature="{j.G**2 * j.Jm:.17g}" damping="{j.G**2 * j.B:.17g}" '
                     f'range="{j.qlim[0]:.17g} {j.qlim[1]:.17g}"/>')
        F = _tail(j)
        com = F[:3, :3] @ np.array(j.r) + F[:3, 3]
        inertia = F[:3, :3] @ j.inertia_matrix() @ F[:3, :3].T
        full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
                inertia[1, 2]]
        mass = max(j.m, 1e-9)
        lines.append(f'{indent}<inertial pos="{com[0]:.17g} {com[1]:.17g} {com[2]:.17g}" '
                     f'mass="{mass:.17g}" fullinertia="' + " ".join(f"{x:.17g}" for x in full)
                     + '"/>')
        parent = F
    for i in range(N_JOINTS, 0, -1):
        lines.append("    " + "  " * (i - 1) + "</body>")
    lines += ["  </worldbody>", "</mujoco>", ""]
    path.write_text("\n".join(lines), encoding="utf-8")


def check_mujoco(spec: RobotSpec, mjcf: Path, n: int = 16) -> float:
    """Largest relative difference of MuJoCo's qacc from ``Arm.accel`` at seeded states."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(mjcf))
    data = mujoco.MjData(model)
    arm = arm_from_spec(spec)
    rng = np.random.default_rng(20240611)
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    worst = 0.0
    for _ in range(n):
        q = lo + (hi - lo) * rng.uniform(0.05, 0.95, N_JOINTS)
        qd = rng.uniform(-1.0, 1.0, N_JOINTS)
        tau = rng.uniform(-10.0, 10.0, N_JOINTS)
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, qd, tau
        mujoco.mj_forward(model, data)
        ours = arm.accel(q, qd, tau)
        worst = max(worst, float(np.max(np.abs(data.qacc - ours) / np.maximum(1.0,
                                                                              np.abs(ours)))))
    return worst


# ---------------------------------------------------------------------------
# Harnesses
# ---------------------------------------------------------------------------


def _median_round(exe: list[str], label: str) -> float:
    """Run a harness with 2 rounds; return the second (the first warms caches up)."""
    out = run_checked(exe, label)
    rounds = [float(line.split()[1]) for line in out.splitlines() if not
              line.startswith("checksum")]
    return rounds[-1]


def fmpy_loop(fmu_path: Path, repeats: int) -> list[float]:
    """Steps per second of 10 s at 1 ms through FMPy's low-level API, one per repeat."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

    md = read_model_description(str(fmu_path))
    unzipdir = extract(str(fmu_path))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    u32 = ctypes.c_uint32
    vr_in = (u32 * 6)(*(vrs[f"tau[{j}]"] for j in range(1, 7)))
    vr_out = (u32 * 12)(*(vrs[f"{c}[{j}]"] for c in ("q", "qd") for j in range(1, 7)))
    buf_in = (ctypes.c_double * 6)()
    buf_out = (ctypes.c_double * 12)()
    flags = [fmi3Boolean() for _ in range(3)]
    last = fmi3Float64()
    refs = (ctypes.byref(flags[0]), ctypes.byref(flags[1]), ctypes.byref(flags[2]),
            ctypes.byref(last))
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzipdir,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    rates = []
    try:
        fmu.instantiate()
        set_ = fmu._functions["fmi3SetFloat64"]
        get = fmu._functions["fmi3GetFloat64"]
        step = fmu._functions["fmi3DoStep"]
        for _ in range(repeats):
            fmu.reset()
            fmu.enterInitializationMode(startTime=0.0)
            fmu.exitInitializationMode()
            c = fmu.component
            t0 = time.perf_counter()
            for k in range(FMPY_STEPS):
                set_(c, vr_in, 6, buf_in, 6)
                if step(c, k * H, H, True, *refs) != 0:
                    raise SystemExit(f"fmi3DoStep failed at step {k}")
                get(c, vr_out, 12, buf_out, 12)
            rates.append(FMPY_STEPS / (time.perf_counter() - t0))
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzipdir, ignore_errors=True)
    return rates


def build_times() -> dict[str, float]:
    """Seconds for ``armcosim build`` of every shipped robot, FMI 2 and 3, in a fresh
    build directory: cold (nothing cached), FMUs only (arm-type objects cached), cached."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="armcosim_build_") as tmp:
        env = dict(os.environ, ARMCOSIM_BUILD_DIR=tmp)
        cmd = [sys.executable, "-m", "armcosim.gateway.cli", "build", "--json"]
        for label in ("cold", "fmus_only", "cached"):
            if label == "fmus_only":
                shutil.rmtree(Path(tmp) / "fmu")
            t0 = time.perf_counter()
            run_checked(cmd, f"armcosim build ({label})", env)
            out[f"build_all_{label}_s"] = round(time.perf_counter() - t0, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print a table or one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--repeats", type=int, default=7, help="rounds per figure (>= 5)")
    parser.add_argument("--build-times", action="store_true",
                        help="also time building all shipped robots' FMUs (minutes)")
    args = parser.parse_args(argv)
    if args.repeats < 5:
        parser.error("--repeats must be >= 5")
    import fmpy
    import mujoco

    spec = load_robot_spec(ROBOT)
    fmu_path = ensure_fmu(spec, fmi_version=3)
    from fmpy import extract, read_model_description

    md = read_model_description(str(fmu_path))
    unzipped = Path(extract(str(fmu_path)))
    binary = unzipped / "binaries" / "x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"
    fmi_headers = Path(fmpy.__file__).resolve().parent / "c-code"
    dostep = _compile("fmu_dostep", [HARNESS / "fmu_dostep.c"],
                      [*CFLAGS, "-I", str(fmi_headers)], ["-ldl"])
    gen = ensure_fmu_codegen(spec.arm_type)
    obj = ensure_fmu_object(spec.arm_type)
    rk4 = _compile(f"rk4_direct_{spec.arm_type}", [HARNESS / "rk4_direct.c", obj],
                   [*CFLAGS, "-I", str(gen.directory)], ["-lm"])
    mj_dir = Path(mujoco.__file__).resolve().parent
    mj_lib = next(mj_dir.glob("libmujoco.so*"))
    mj = _compile("mujoco_step", [HARNESS / "mujoco_step.c"],
                  ["-std=c11", *CFLAGS[1:], "-isystem", str(mj_dir / "include")],
                  [str(mj_lib), f"-Wl,-rpath,{mj_dir}"])
    work = bench_dir() / "inputs"
    work.mkdir(parents=True, exist_ok=True)
    q0 = spec.qlim.mean(axis=1)
    p_file = work / f"{ROBOT}_p.txt"
    p_file.write_text("\n".join(f"{x:.17g}" for x in [*robot_params(spec), *q0]) + "\n")
    mj_spec = mujoco_spec(spec)
    mjcf = work / f"{ROBOT}.xml"
    write_mjcf(mj_spec, mjcf)
    mismatch = check_mujoco(mj_spec, mjcf)
    if mismatch > CHECK_TOL:
        raise SystemExit(f"MuJoCo's qacc differs from ours by {mismatch:.3g} (relative), more "
                         f"than {CHECK_TOL}: the models are not the same")

    q_args = [f"{x:.17g}" for x in q0]
    samples: dict[str, list[float]] = {"dostep": [], "rk4": [], "mujoco": []}
    for _ in range(args.repeats):
        samples["dostep"].append(_median_round(
            [str(dostep), str(binary), md.instantiationToken, str(C_STEPS), "2", str(H),
             f"{VR_H_INTERNAL}={H}"], "fmu_dostep"))
        samples["rk4"].append(_median_round(
            [str(rk4), str(p_file), str(C_STEPS), "2", str(H)], "rk4_direct"))
        samples["mujoco"].append(_median_round(
            [str(mj), str(mjcf), str(C_STEPS), "2", *q_args], "mujoco_step"))
    rates = fmpy_loop(fmu_path, args.repeats)
    shutil.rmtree(unzipped, ignore_errors=True)
    dostep_ns = statistics.median(samples["dostep"])
    rk4_ns = statistics.median(samples["rk4"])
    mj_ns = statistics.median(samples["mujoco"])
    fmpy_rate = statistics.median(rates)
    # each round ran both back to back: their ratio cancels a slower spell of the machine
    paired = statistics.median(m / d for m, d in zip(samples["mujoco"], samples["dostep"],
                                                     strict=True))
    result: dict[str, Any] = {
        "robot": ROBOT,
        "repeats": args.repeats,
        "dostep_c_ns": round(dostep_ns, 1),
        "rk4_direct_ns": round(rk4_ns, 1),
        "wrapper_overhead_ns": round(dostep_ns - rk4_ns, 1),
        "mujoco_rk4_step_ns": round(mj_ns, 1),
        "mujoco_over_ours": round(mj_ns / dostep_ns, 3),
        "mujoco_over_ours_paired": round(paired, 3),
        "fmpy_steps_per_s": round(fmpy_rate),
        "mujoco_check_max_rel_diff": mismatch,
        "mujoco_version": mujoco.__version__,
        "target_mujoco_over_ours": TARGET_RATIO,
        "target_fmpy_steps_per_s": TARGET_FMPY,
        "meets_ratio_target": paired >= TARGET_RATIO,
        "meets_fmpy_target": fmpy_rate >= TARGET_FMPY,
        "samples": {k: [round(x, 1) for x in v] for k, v in samples.items()}
        | {"fmpy_steps_per_s": [round(x) for x in rates]},
        "load_average": os.getloadavg()[0],
    }
    if args.build_times:
        result |= build_times()
    if args.json:
        print(jsonio.dumps(result))
        return 0
    print(f"{ROBOT}, 1 ms steps, medians of {args.repeats} rounds "
          f"(load average {result['load_average']:.1f})")
    print(f"  fmi3DoStep from C (RK4, h_internal 1 ms)   {dostep_ns:10.0f} ns")
    print(f"  acs_rk4 alone (floor of the above)          {rk4_ns:10.0f} ns")
    print(f"  MuJoCo {mujoco.__version__} mj_step (RK4, 1 ms), from C   {mj_ns:10.0f} ns")
    print(f"  MuJoCo / ours (ratio of the medians)        {mj_ns / dostep_ns:10.2f}")
    print(f"  MuJoCo / ours (median of paired rounds)     {paired:10.2f}   "
          f"(target >= {TARGET_RATIO:g})")
    print(f"  FMPy low-level loop, 10 s at 1 ms           {fmpy_rate:10.0f} steps/s "
          f"(target >= {TARGET_FMPY:g})")
    print(f"  MuJoCo qacc vs ours: max relative difference {mismatch:.2e}")
    for key in ("build_all_cold_s", "build_all_fmus_only_s", "build_all_cached_s"):
        if key in result:
            print(f"  {key:40s} {result[key]:10.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
