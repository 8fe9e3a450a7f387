"""The arm FMU end to end: puma560 and every example robot, in FMI 2 and FMI 3.

Each FMU is built once (``ensure_fmu``, content-hash cached under ``build/``) and
driven through FMPy: validation, exported symbols, Co-Simulation against Model
Exchange, against an independent SciPy integration of ``Arm.accel``, a rebuild from
its own ``sources/``; then, on puma560 (and a prismatic robot where joint types
matter), illegal use, parameter validation, directional derivatives, FMU state,
reset, several instances, tunable parameters, a long run with full friction, the
documentation and the cache.
"""

from __future__ import annotations

import csv
import ctypes
import math
import re
import shutil
import subprocess
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from fmpy import read_model_description, simulate_fmu
from fmpy.build import build_platform_binary
from fmpy.fmi3 import fmi3Float64, fmi3ValueReference
from fmpy.validation import validate_fmu
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from armcosim.models import codegen
from armcosim.models.arm import arm_from_spec, without_friction
from armcosim.models.fmu_build import (
    GLUE_DIR,
    UNIT_SOURCE,
    ensure_fmu,
    ensure_fmu_codegen,
    ensure_fmu_object,
    fmu_codegen_hash,
    fmu_path,
    reference_outputs,
    unit_flags,
)
from armcosim.models.fmu_variables import VR_P, arm_variable_table, matrix_to_rpy
from armcosim.models.params import N_P, param_table, robot_params
from armcosim.models.robot import N_JOINTS, load_robot_spec
from tests.fmu.arm_fmu_support import (
    DISCARD,
    QD,
    QDD,
    ROBOTS,
    TAU,
    VERSIONS,
    WARNING,
    ArmInstance,
    BuiltArm,
    FloatArray,
    Q,
    build_arm,
    compiler_launcher,
    exported_symbols,
    falling_start,
)
from tests.reference import numpy_ref

STOPS_OFF = {"k_stop": 0.0, "d_stop": 0.0}
PRISMATIC = "example_prp"  # joint 1 prismatic, for unit- and type-dependent checks


class Arms:
    """Builds (or reuses) and unzips each FMU on first use, once per session."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.built: dict[tuple[str, int], BuiltArm] = {}

    def __call__(self, robot: str, version: int) -> BuiltArm:
        key = (robot, version)
        if key not in self.built:
            self.built[key] = build_arm(robot, version, self.root)
        return self.built[key]


@pytest.fixture(scope="session")
def arms(tmp_path_factory: pytest.TempPathFactory) -> Arms:
    return Arms(tmp_path_factory.mktemp("arm_fmus"))


@pytest.fixture(scope="session")
def launcher(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return compiler_launcher(tmp_path_factory.mktemp("cc_cache"))


EVERY_FMU = [pytest.param(r, v, id=f"{r}-fmi{v}") for r in ROBOTS for v in VERSIONS]
BOTH = pytest.mark.parametrize("version", VERSIONS, ids=[f"fmi{v}" for v in VERSIONS])


@pytest.fixture
def puma(arms: Arms, request: pytest.FixtureRequest) -> BuiltArm:
    return arms("puma560", int(request.param))


PUMA = pytest.mark.parametrize("puma", VERSIONS, ids=[f"fmi{v}" for v in VERSIONS],
                               indirect=True)


def no_friction() -> dict[str, float]:
    return {f"{name}[{j}]": 0.0 for j in range(1, N_JOINTS + 1)
            for name in ("B", "Tc_pos", "Tc_neg")}


def columns(result: Any, names: list[str]) -> FloatArray:
    return np.column_stack([np.asarray(result[n], dtype=float) for n in names])


# ---------------------------------------------------------------------------
# Every FMU
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("robot", "version"), EVERY_FMU)
def test_validate_fmu_reports_no_problems(arms: Arms, robot: str, version: int) -> None:
    arm = arms(robot, version)
    assert validate_fmu(str(arm.path)) == []


@pytest.mark.parametrize(("robot", "version"), EVERY_FMU)
def test_only_fmi_functions_are_exported(arms: Arms, robot: str, version: int) -> None:
    arm = arms(robot, version)
    symbols = exported_symbols(arm.binary)
    assert {f"fmi{version}DoStep", f"fmi{version}GetDirectionalDerivative"} <= set(symbols)
    assert [s for s in symbols if not s.startswith(f"fmi{version}")] == []


# RK4 with h = 0.1 ms against CVode at rtol 1e-10. The friction band makes the
# dynamics stiff near qd = 0: d(tau_f)/d(qd) = |G|·Tc/v_friction reaches ~2.5e3 N·m·s/rad
# for the Puma's joint 1, i.e. eigenvalues of ~1e3 1/s. With h = 0.1 ms, h·λ ≈ 0.1 and
# RK4's local error (h·λ)^5/120 stays far below 1e-9; 1 ms (h·λ ≈ 1) is stable but
# only ~1e-7 accurate there. The joint stops are off: the Hunt-Crossley stop force is
# continuous but its slope jumps when a joint enters its stop, and neither integrator
# locates that event, so no two integrators agree to 1e-6 across a contact (the
# prismatic joints fall for metres in 2 s and would hit their stops).
H_AGREE = 1e-4
ME_RTOL = 1e-10


@pytest.mark.parametrize(("robot", "version"), EVERY_FMU)
def test_co_simulation_and_model_exchange_agree(arms: Arms, robot: str, version: int) -> None:
    arm = arms(robot, version)
    start = falling_start(arm.spec) | STOPS_OFF
    cs = simulate_fmu(str(arm.unzipped), fmi_type="CoSimulation", stop_time=2.0,
                      output_interval=0.01, start_values=start | {"h_internal": H_AGREE},
                      output=Q)
    me = simulate_fmu(str(arm.unzipped), fmi_type="ModelExchange", solver="CVode",
                      stop_time=2.0, output_interval=0.01, relative_tolerance=ME_RTOL,
                      start_values=start, output=Q)
    assert cs["time"][-1] == 2.0 and me["time"][-1] == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(me["time"], cs["time"], rtol=0, atol=1e-12)
    q_cs, q_me = columns(cs, Q), columns(me, Q)
    assert np.abs(q_cs - q_cs[0]).max() > 5e-3  # gravity really moved the arm
    scale = np.abs(q_cs).max(axis=0)
    relative = np.abs(q_cs - q_me).max(axis=0) / scale
    assert relative.max() <= 1e-6, relative


@cache
def scipy_frictionless(robot: str, t_end: float, n: int) -> tuple[FloatArray, FloatArray]:
    """Arm.accel (friction off) integrated by SciPy DOP853 from the falling start."""
    spec = load_robot_spec(robot)
    arm = arm_from_spec(without_friction(spec))
    q0 = np.array(list(falling_start(spec).values()))
    zero = np.zeros(N_JOINTS)

    def f(_: float, x: FloatArray) -> FloatArray:
        return np.concatenate([x[N_JOINTS:], arm.accel(x[:N_JOINTS], x[N_JOINTS:], zero)])

    t = np.linspace(0.0, t_end, n)
    sol = solve_ivp(f, (0.0, t_end), np.concatenate([q0, zero]), method="DOP853", t_eval=t,
                    rtol=1e-12, atol=1e-12)
    assert sol.success, sol.message
    return t, np.asarray(sol.y[:N_JOINTS].T, dtype=float)


@pytest.mark.parametrize(("robot", "version"), EVERY_FMU)
def test_frictionless_trajectory_matches_scipy(arms: Arms, robot: str, version: int) -> None:
    arm = arms(robot, version)
    t_ref, q_ref = scipy_frictionless(robot, 2.0, 101)
    start = falling_start(arm.spec) | no_friction() | STOPS_OFF
    result = simulate_fmu(str(arm.unzipped), fmi_type="CoSimulation", stop_time=2.0,
                          output_interval=0.02, start_values=start, output=Q)  # h_internal 1 ms
    np.testing.assert_array_equal(result["time"], t_ref)
    q = columns(result, Q)
    assert np.abs(q - q[0]).max() > 0.1
    # Required: 1e-6 rad (or m). RK4 at the default 1 ms is ~1e-11 off on this smooth law.
    assert np.abs(q - q_ref).max() <= 1e-9


@pytest.mark.parametrize(("robot", "version"), EVERY_FMU)
def test_fmpy_rebuilds_the_fmu_from_its_sources(arms: Arms, robot: str, version: int,
                                                tmp_path: Path, launcher: Path) -> None:
    """FMPy's CMake build of sources/ (its own flags: Release, -O3) gives the same results.

    The arm type's generated C is the same translation unit in every FMU of that type
    and both FMI versions: a ccache-like launcher compiles each distinct preprocessed
    unit once per session, so the session compiles each arm type's model once (FMI 2
    and 3 alike, both as C99), and every other file of every FMU from its own sources.
    """
    arm = arms(robot, version)
    rebuilt = tmp_path / "rebuilt"
    shutil.copytree(arm.unzipped, rebuilt)
    shutil.rmtree(rebuilt / "binaries")
    (tmp_path / "cmake").mkdir()
    # C99 as documented; FMI 3 says so in buildDescription.xml, FMI 2 cannot say it.
    options = {"CMAKE_C_COMPILER_LAUNCHER:FILEPATH": str(launcher), "CMAKE_C_STANDARD": "99"}
    build_platform_binary(str(rebuilt.resolve()), build_dir=str(tmp_path / "cmake"),
                          cmake_options=options)
    binary = rebuilt / arm.binary.relative_to(arm.unzipped)
    assert [s for s in exported_symbols(binary) if not s.startswith(f"fmi{version}")] == []
    start = falling_start(arm.spec)
    original, again = (simulate_fmu(str(d), stop_time=0.5, output_interval=0.01,
                                    start_values=start, output=[*Q, *QD, "x_tool[3]"])
                       for d in (arm.unzipped, rebuilt))
    for name in (*Q, *QD, "x_tool[3]"):
        np.testing.assert_allclose(again[name], original[name], rtol=1e-13, atol=1e-13)


@PUMA
def test_every_c_file_of_sources_compiles_on_its_own(puma: BuiltArm, tmp_path: Path) -> None:
    """A tool that compiles every .c of sources/ (Simulink, Dymola: not following
    buildDescription.xml) gets one definition of everything: the generated C is an
    included ``.inc``, never a second ``.c``."""
    from armcosim.models.fmu_package import fmi_headers_dir

    sources = puma.unzipped / "sources"
    c_files = sorted(p.name for p in sources.glob("*.c"))
    assert c_files == sorted(["arm_casadi_unit.c", f"fmi{puma.version}.c", "fmu_core.c",
                              "model.c"])
    assert (sources / "arm_casadi.inc").is_file()
    objects = []
    for name in c_files:  # each file on its own, with no flag the FMU's build adds
        obj = tmp_path / f"{name}.o"
        subprocess.run(["gcc", "-std=c99", "-O0", "-fPIC", "-I", str(sources), "-I",
                        str(fmi_headers_dir()), "-c", str(sources / name), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objects.append(str(obj))
    binary = tmp_path / "all.so"
    link = subprocess.run(["gcc", "-shared", "-o", str(binary), *objects, "-lm"],
                          capture_output=True, text=True)
    assert link.returncode == 0, link.stderr  # e.g. "multiple definition of arm_casadi_sq"
    assert [s for s in exported_symbols(binary) if not s.startswith(f"fmi{puma.version}")] \
        == []


def test_the_fmus_generated_c_is_streamlined_like_the_librarys(arms: Arms) -> None:
    # one generated-unit step for both: the SX kernels read arg[i][j] and write
    # res[i][j] directly, with CasADi's NULL convention kept at the entry points only
    # (was: about 630 guarded reads and 474 guarded writes in the FMU's C)
    text = (arms("puma560", 3).unzipped / "sources" / "arm_casadi.inc").read_text()
    assert "acs_null_safe" in text
    assert text.count("? arg[") <= 5 and text.count("if (res[") <= 5


@PUMA
def test_windows_binaries_export_only_fmi_functions(puma: BuiltArm) -> None:
    """Cross-compiled with MinGW where it is installed (CI installs it); read back with
    binutils' objdump, not with the build's own check."""
    from armcosim.models.fmu_build import WINDOWS_DIRECTORY, windows_compiler

    dll = puma.unzipped / "binaries" / WINDOWS_DIRECTORY[puma.version] / "puma560.dll"
    if windows_compiler() is None:
        assert not dll.exists()
        pytest.skip("no x86_64-w64-mingw32-gcc here: the FMU has no Windows binary "
                    "(CI installs it and runs this)")
    out = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True,
                         text=True, check=True).stdout
    assert "file format pei-x86-64" in subprocess.run(
        ["x86_64-w64-mingw32-objdump", "-f", str(dll)], capture_output=True, text=True,
        check=True).stdout
    table = out.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    exports = re.findall(r"\]\s+(\S+)", table)
    assert f"fmi{puma.version}DoStep" in exports and len(exports) > 40
    assert [e for e in exports if not e.startswith(f"fmi{puma.version}")] == []
    imports = {m.lower() for m in re.findall(r"DLL Name: (\S+)", out)}
    assert imports == {"kernel32.dll", "msvcrt.dll"}, imports


# ---------------------------------------------------------------------------
# The model against independent computations
# ---------------------------------------------------------------------------


@PUMA
def test_one_step_is_exactly_acs_rk4(puma: BuiltArm) -> None:
    arm = arm_from_spec(puma.spec)
    q0 = np.array(list(falling_start(puma.spec).values()))
    tau = np.array([1.0, -20.0, 5.0, 0.5, -0.2, 0.1])
    with ArmInstance(puma) as inst:
        inst.initialize(falling_start(puma.spec))
        inst.set(dict(zip(TAU, tau, strict=True)))
        inst.step(1e-3)  # h_internal = 1 ms: exactly one acs_rk4 call
        x = np.array(inst.get([*Q, *QD]))
    q1, qd1 = arm.rk4(q0, np.zeros(N_JOINTS), tau, 1e-3)
    np.testing.assert_array_equal(x, np.concatenate([q1, qd1]))


@pytest.mark.parametrize("robot", ["puma560", PRISMATIC])
def test_outputs_match_the_numpy_reference(arms: Arms, robot: str,
                                           rng: np.random.Generator) -> None:
    built = arms(robot, 3)
    spec = built.spec
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    with ArmInstance(built, model_exchange=True) as inst:
        inst.initialize(no_friction())
        for _ in range(5):
            q = lo + (hi - lo) * rng.random(N_JOINTS)
            qd = rng.uniform(-1.0, 1.0, N_JOINTS)
            tau = rng.uniform(-5.0, 5.0, N_JOINTS)
            inst.set_states(np.concatenate([q, qd]))
            inst.set(dict(zip(TAU, tau, strict=True)))  # continuous input: settable in CT mode
            T = numpy_ref.fkine(spec, q)
            qdd_ref = numpy_ref.accel(without_friction(spec), q, qd, tau)
            qdd = np.array(inst.get(QDD))
            np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(inst.derivatives(), np.concatenate([qd, qdd]), rtol=0,
                                       atol=0)
            np.testing.assert_allclose(inst.get([f"x_tool[{i}]" for i in (1, 2, 3)]),
                                       T[:3, 3], rtol=0, atol=1e-12)
            x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
            ref = np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
            quat = np.array(inst.get([f"quat_tool[{i}]" for i in (1, 2, 3, 4)]))
            np.testing.assert_allclose(quat, ref, rtol=0, atol=1e-12)
            yaw, pitch, roll = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX")
            rpy = inst.get([f"rpy_tool[{i}]" for i in (1, 2, 3)])
            np.testing.assert_allclose(rpy, [roll, pitch, yaw], rtol=0, atol=1e-10)


@pytest.mark.parametrize("robot", ["puma560", PRISMATIC])
@BOTH
def test_directional_derivatives_match_finite_differences(
    arms: Arms, robot: str, version: int, rng: np.random.Generator
) -> None:
    built = arms(robot, version)
    spec = built.spec
    vr = built.vrs
    tool = [f"x_tool[{i}]" for i in (1, 2, 3)] + [f"quat_tool[{i}]" for i in (1, 2, 3, 4)] + [
        f"rpy_tool[{i}]" for i in (1, 2, 3)]
    derivatives = [f"der({n})" for n in (*Q, *QD)]
    unknowns = [*derivatives, *Q, *QD, *QDD, *tool]
    knowns = [*Q, *QD, *TAU]
    lo, hi = spec.qlim[:, 0], spec.qlim[:, 1]
    x0 = np.concatenate([lo + (hi - lo) * rng.uniform(0.2, 0.8, N_JOINTS),
                         rng.uniform(-0.5, 0.5, N_JOINTS)])  # |qd| >> v_friction
    tau0 = rng.uniform(-5.0, 5.0, N_JOINTS)
    with ArmInstance(built, model_exchange=True) as inst:
        inst.initialize()

        def evaluate(x: FloatArray, tau: FloatArray) -> FloatArray:
            inst.set(dict(zip(TAU, tau, strict=True)))
            inst.set_states(x)
            return np.array(inst.get(unknowns))

        evaluate(x0, tau0)
        jac = np.array([inst.fmu.getDirectionalDerivative([vr[u] for u in unknowns],
                                                          [vr[k] for k in knowns], list(seed))
                        for seed in np.eye(len(knowns))]).T
        # A combined seed is the same linear combination of the columns.
        seed = rng.standard_normal(len(knowns))
        combined = inst.fmu.getDirectionalDerivative([vr[u] for u in unknowns],
                                                     [vr[k] for k in knowns], list(seed))
        np.testing.assert_allclose(combined, jac @ seed, rtol=1e-12, atol=1e-12)
        fd = np.empty_like(jac)
        step = 1e-6
        for c in range(len(knowns)):
            dx, dtau = np.zeros(2 * N_JOINTS), np.zeros(N_JOINTS)
            if c < 2 * N_JOINTS:
                dx[c] = step
            else:
                dtau[c - 2 * N_JOINTS] = step
            fd[:, c] = (evaluate(x0 + dx, tau0 + dtau) - evaluate(x0 - dx, tau0 - dtau)) / (
                2 * step)
        evaluate(x0, tau0)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-5 * max(1.0, np.abs(fd).max()))
    assert np.abs(jac[len(derivatives):len(derivatives) + 12, :12] - np.eye(12)).max() == 0.0
    with ArmInstance(built, model_exchange=True) as inst:
        inst.initialize()
        message = inst.fails(lambda: inst.fmu.getDirectionalDerivative(
            [vr["qdd[1]"]], [vr["m[2]"]], [1.0]))
        assert "knowns[0] = m[2] (value reference" in message
        assert "expected a state (q[i], qd[i]) or an input (tau[i])" in message


# ---------------------------------------------------------------------------
# Long runs, time, tunable parameters
# ---------------------------------------------------------------------------


def sign_flips(qd: FloatArray) -> NDArray[np.int_]:
    """Per joint: how often the velocity changes sign from one sample to the next."""
    return np.asarray(np.sum(np.diff(np.sign(qd), axis=0) != 0, axis=0))


def test_puma_with_full_coulomb_friction_runs_10_s_smoothly(arms: Arms) -> None:
    """10 s at 1 ms communication steps (= h_internal), full friction, stops on.

    From the falling start, the upper arm (joint 2) swings down, hits its lower stop
    at 2.4 rad/s after 0.83 s, bounces once and rests on it; the other joints settle
    under Coulomb friction (or creep at a speed of the order of v_friction).
    """
    built = arms("puma560", 3)
    h, n = 1e-3, 10_000
    lo, hi = built.spec.qlim[:, 0], built.spec.qlim[:, 1]

    def run(extra: dict[str, float]) -> FloatArray:
        with ArmInstance(built) as inst:
            inst.initialize(falling_start(built.spec) | extra)
            data = inst.trajectory(n, h, [*Q, *QD, *QDD])
            assert inst.get(["time"]) == [pytest.approx(10.0, abs=1e-12)]
        assert np.all(np.isfinite(data))
        return data

    data = run({})
    q, qd, qdd = data[:, :6], data[:, 6:12], data[:, 12:]
    assert np.abs(q - q[0]).max() > 1.0  # it really fell
    # No chatter: a velocity reverses only a few times (swing, bounce), never every step.
    assert sign_flips(qd).max() <= 10, sign_flips(qd)
    # The same check catches chatter: the exact Coulomb law (v_friction = 0) at 1 ms
    # flips the sign of some joint velocity in more than a tenth of the steps.
    exact = run({"v_friction": 0.0})
    assert sign_flips(exact[:, 6:12]).max() > n // 10
    # Bounded: the largest acceleration is a stop impact.
    assert np.abs(qdd).max() < 1e3
    # Smooth: the second difference of q is h²·qdd to O(h³) except at the few steps where a
    # joint enters or leaves its stop (the stop force has a jump there: see the agreement test).
    in_stop = np.any((q < lo) | (q > hi), axis=1)
    events = np.flatnonzero(np.diff(in_stop.astype(int))) + 1
    assert 1 <= len(events) <= 5, events
    near = np.zeros(n, dtype=bool)
    for k in events:
        near[max(0, k - 3):k + 3] = True
    residual = np.abs((q[2:] - 2 * q[1:-1] + q[:-2]) / h**2 - qdd[1:-1])[~near[1:-1]]
    assert residual.max() < 0.01 * np.abs(qdd).max()


@PUMA
def test_variable_communication_steps_land_exactly(puma: BuiltArm) -> None:
    steps = [0.0105, 0.0001, 0.25, 0.003, 0.0005, 0.2349, 1e-3]  # 0.5 s in all
    with ArmInstance(puma) as inst, ArmInstance(puma, name="fine") as fine:
        inst.initialize(falling_start(puma.spec) | {"h_internal": 1e-4})
        fine.initialize(falling_start(puma.spec) | {"h_internal": 1e-4})
        t = 0.0
        for h in steps:
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t = t + h
            assert inst.get(["time"])[0] == t  # exactly the end of the step
        fine.trajectory(5000, 1e-4, ["time"])
        np.testing.assert_allclose(inst.get(Q), fine.get(Q), rtol=0, atol=1e-9)


@PUMA
def test_tunable_parameters_take_effect_in_step_mode(puma: BuiltArm) -> None:
    start = falling_start(puma.spec)
    with ArmInstance(puma) as inst:
        inst.initialize(start)
        assert np.abs(inst.get(QDD)).max() > 1.0  # at rest, gravity accelerates the arm
        inst.set({"gravity_z": 0.0})
        # At rest without gravity: no velocity, friction or stop torque, so qdd = 0.
        assert inst.get(QDD) == [0.0] * N_JOINTS
        inst.step(0.1)
        assert inst.get(Q) == [start[f"q0[{j}]"] for j in range(1, N_JOINTS + 1)]
        inst.set({"qlim_lo[2]": 10.0})  # now above qlim_hi[2]: refused at the next evaluation
        message = inst.fails(lambda: inst.step(0.01))
        assert "qlim_lo[2] = 10 rad must be less than qlim_hi[2] = 3.92699" in message


@PUMA
def test_initial_state_outside_the_limits_is_a_warning(puma: BuiltArm) -> None:
    with ArmInstance(puma) as inst:
        inst.set({"q0[2]": 4.5})
        inst.enter_initialization()
        status = inst.fmu.fmi3ExitInitializationMode(inst.fmu.component) if inst.version == 3 \
            else inst.fmu.fmi2ExitInitializationMode(inst.fmu.component)
        assert status == 1  # Warning
        message = inst.log.since(0)
        assert "q0[2] = 4.5 rad is outside [qlim_lo[2], qlim_hi[2]] = [-0.78539" in message
        inst.step(0.01)  # the stop pushes the joint back
        assert inst.get(["qd[2]"])[0] < 0.0


# ---------------------------------------------------------------------------
# Illegal use: Error or Discard with a message, never a crash
# ---------------------------------------------------------------------------


@PUMA
def test_do_step_before_initialization(puma: BuiltArm) -> None:
    with ArmInstance(puma) as inst:
        message = inst.fails(lambda: inst.step(0.01))
        assert "DoStep: illegal call in instantiated" in message.replace("Instantiated",
                                                                          "instantiated")


@PUMA
@pytest.mark.parametrize("name", ["q0[1]", "qd0[3]", "h_internal"])
def test_fixed_parameter_after_initialization_is_refused(puma: BuiltArm, name: str) -> None:
    set_fn = "SetFloat64" if puma.version == 3 else "SetReal"
    with ArmInstance(puma) as inst:
        inst.initialize()
        inst.set({"m[6]": 1.5})  # tunable: fine in Step Mode
        inst.step(0.01)
        message = inst.fails(lambda: inst.set({name: 0.5}))
        assert f"{inst.fn}{set_fn}: cannot set {name} (value reference {puma.vrs[name]}) in" \
            in message
        assert "fixed parameter" in message


@PUMA
@pytest.mark.parametrize(("name", "value", "expected"), [
    ("tau[2]", math.nan, "tau[2] = nan is not a finite number (value reference 2)"),
    ("tau[1]", math.inf, "tau[1] = inf is not a finite number"),
    ("tau[6]", -math.inf, "tau[6] = -inf is not a finite number"),
    ("m[3]", -1.0, "m[3] = -1 kg is outside [0, inf] kg"),
    ("Jm[1]", -1e-6, "Jm[1] = -1e-06 kg.m2 is outside [0, inf] kg.m2"),
    ("B[4]", -1.0, "B[4] = -1 N.m.s/rad is outside [0, inf] N.m.s/rad"),
    ("Tc_neg[2]", 0.5, "Tc_neg[2] = 0.5 N.m is outside [-inf, 0] N.m"),
    ("v_friction", -0.01, "v_friction = -0.01 rad/s is outside [0, inf] rad/s"),
    ("k_stop", -5.0, "k_stop = -5 N.m/rad is outside [0, inf] N.m/rad"),
    # dimensionless: no unit "1" after the numbers
    ("base_00", 2.0, "base_00 = 2 is outside [-1, 1] (value reference"),
    ("h_internal", 0.0, "h_internal = 0 s is outside [1e-06, 0.1] s"),
])
def test_non_finite_and_out_of_range_values_are_refused(
    puma: BuiltArm, name: str, value: float, expected: str
) -> None:
    with ArmInstance(puma) as inst:
        message = inst.fails(lambda: inst.set({name: value}))
        assert expected in message
        assert "the value is not clamped" in message or "not a finite number" in message
        if name.startswith("tau"):  # inputs are checked in Step Mode too
            inst.fmu.reset()
            inst.initialize()
            assert expected in inst.fails(lambda: inst.set({name: value}))


@PUMA
@pytest.mark.parametrize("h", [0.0, -0.001, math.nan, math.inf])
def test_zero_negative_and_non_finite_steps(puma: BuiltArm, h: float) -> None:
    with ArmInstance(puma) as inst:
        inst.initialize()
        message = inst.fails(lambda: inst.step(h))
        assert f"communicationStepSize = {h:.16g}, expected a finite number > 0" in message


@PUMA
def test_unknown_value_reference(puma: BuiltArm) -> None:
    with ArmInstance(puma) as inst:
        inst.initialize()
        get = inst.fmu.getFloat64 if puma.version == 3 else inst.fmu.getReal
        bad = VR_P + N_P  # one past the last parameter
        assert f"unknown value reference {bad} (valueReferences[1])" in inst.fails(
            lambda: get([puma.vrs["q[1]"], bad]))


@PUMA
def test_wrong_array_sizes(puma: BuiltArm) -> None:
    with ArmInstance(puma, model_exchange=True) as inst:
        inst.initialize()
        x = (ctypes.c_double * 11)()
        assert "nContinuousStates = 11, expected 12" in inst.fails(
            lambda: inst.fmu.setContinuousStates(x, 11))
    if puma.version == 3:
        with ArmInstance(puma) as inst:
            inst.initialize()
            vrs = (fmi3ValueReference * 2)(puma.vrs["q[1]"], puma.vrs["q[2]"])
            values = (fmi3Float64 * 3)()
            message = inst.fails(lambda: inst.fmu.fmi3GetFloat64(inst.fmu.component, vrs, 2,
                                                                 values, 3))
            assert "fmi3GetFloat64: nValues = 3, expected 2" in message


@PUMA
def test_dh_entries_the_joint_type_fixes_are_constants(puma: BuiltArm) -> None:
    # a revolute joint's theta (a prismatic joint's d) is q + offset: a constant 0, not a
    # tunable parameter pinned to [0, 0] that every import dialog would list
    md = read_model_description(str(puma.path))
    theta = {v.name: v for v in md.modelVariables if v.name.startswith("theta[")}
    assert {(v.causality, v.variability, float(v.start)) for v in theta.values()} == \
        {("local", "constant", 0.0)}  # puma560: every joint revolute
    assert not [v for v in md.modelVariables if v.causality == "parameter"
                and v.min is not None and v.max is not None and float(v.min) == float(v.max)]
    with ArmInstance(puma) as inst:
        message = inst.fails(lambda: inst.set({"theta[2]": 0.1}))
        assert "cannot set theta[2] (value reference" in message
        assert "it is a constant" in message
    if puma.version == 3:  # the internal step is a parameter, not declared fixed
        assert md.coSimulation.fixedInternalStepSize is None


@PUMA
def test_calls_after_terminate(puma: BuiltArm) -> None:
    with ArmInstance(puma) as inst:
        inst.initialize()
        inst.step(0.1)
        inst.fmu.terminate()
        assert inst.get(["time"]) == [pytest.approx(0.1)]  # results stay readable
        assert "illegal call in terminated" in inst.fails(lambda: inst.step(0.1)).lower()
        # that Error moved an FMI 2 instance on to the error state (FMI 3: Terminated)
        state = "error" if puma.version == 2 else "terminated"
        assert f"illegal call in {state}" in inst.fails(
            lambda: inst.set({"tau[1]": 1.0})).lower()
        assert f"illegal call in {state}" in inst.fails(inst.fmu.terminate).lower()


@PUMA
@pytest.mark.parametrize(("values", "expected"), [
    ({"qlim_lo[3]": 1.0, "qlim_hi[3]": 0.5},
     "qlim_lo[3] = 1 rad must be less than qlim_hi[3] = 0.5 rad"),
    ({"G[4]": 0.0}, "G[4] = 0, expected a non-zero gear ratio"),
    ({"I_xy[2]": 0.6},
     "the inertia tensor of link 2 is not positive semi-definite: Ixx*Iyy - Ixy^2 ="),
    ({"base_00": 0.0, "base_01": 1.0},
     "the base transform is not rigid: its rotation base_00 .. base_22 = [0 1 0; 0 1 0; 0 0 1]"),
    ({"tool_22": -1.0},
     "the tool transform is not rigid: its rotation tool_00 .. tool_22 = [1 0 0; 0 1 0; 0 0 -1]"
     " has max |R^T R - I| = 0 (expected <= 1e-09, and up to 0.01 is re-orthonormalised) and"
     " det = -1 (expected +1)"),
    ({"base_rotation_form": 0.5},
     "base_rotation_form = 0.5, expected 0 (the rotation is base_00 .. base_22) or 1 (it is "
     "roll, pitch, yaw base_rpy[1..3])"),
    ({"base_00": 0.87, "base_01": -0.45, "base_10": 0.45, "base_11": 0.87},
     "the base transform is not rigid: its rotation base_00 .. base_22 = [0.87 -0.45 0; 0.45 0.87"
     " 0; 0 0 1] has max |R^T R - I| = 0.0406"),
])
def test_inconsistent_parameter_combinations_are_refused(
    puma: BuiltArm, values: dict[str, float], expected: str
) -> None:
    with ArmInstance(puma) as inst:
        inst.set(values)  # each value is legal on its own
        inst.enter_initialization()
        message = inst.fails(inst.fmu.exitInitializationMode)
        assert f"fmu_model_parameters_changed: {expected}" in message


@PUMA
def test_a_hand_typed_rotation_is_used_as_the_nearest_rotation(puma: BuiltArm) -> None:
    # cos 30 deg typed as 0.866: off by 4.4e-5 in R^T R. The FMU uses the nearest rotation
    # (Bjorck iteration in C), which is SciPy's polar factor (by SVD), with a warning; the
    # values set stay readable as set, and the run equals one with the exact rotation.
    typed = np.array([[0.866, -0.5, 0.0], [0.5, 0.866, 0.0], [0.0, 0.0, 1.0]])
    nearest = scipy.linalg.polar(typed)[0]
    exact = np.array([[math.cos(math.pi / 6), -0.5, 0.0], [0.5, math.cos(math.pi / 6), 0.0],
                      [0.0, 0.0, 1.0]])
    names = [f"base_{r}{c}" for r in range(3) for c in range(3)]
    start = falling_start(puma.spec)
    runs = []
    for R in (typed, nearest):
        with ArmInstance(puma, logging_on=True) as inst:
            inst.set(start | dict(zip(names, R.ravel().tolist(), strict=True)))
            mark = len(inst.log.records)
            inst.enter_initialization()
            inst.fmu.exitInitializationMode()
            warnings = [m for st, _, m in inst.log.records[mark:] if st == WARNING]
            assert inst.get(names) == R.ravel().tolist()
            runs.append(inst.trajectory(50, 2e-3, (*Q, *QD, "x_tool[1]", "x_tool[2]")))
        if R is typed:
            (message,) = [m for m in warnings if "base rotation" in m]
            assert "has max |R^T R - I| = 4.4e-05 (> 1e-09): the nearest rotation [" in message
            used = np.array([float(x) for x in
                             message.split("nearest rotation [")[1].split("]")[0]
                             .replace(";", " ").split()]).reshape(3, 3)
            np.testing.assert_allclose(used, nearest, rtol=0, atol=1e-15)  # a few ulps
            assert np.max(np.abs(used.T @ used - np.eye(3))) < 1e-15
        else:
            assert not [m for m in warnings if "rotation" in m]  # within 1e-9: used as given
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-15)
    assert np.max(np.abs(nearest - exact)) < 3e-5  # what was meant, to the digits typed


@PUMA
@pytest.mark.parametrize("which", ["base", "tool"])
def test_roll_pitch_yaw_parameters_give_the_rotation(puma: BuiltArm, which: str) -> None:
    # With <which>_rotation_form = 1 the angles count and the matrix is ignored (even one
    # that is not a rotation at all); the run equals one with SciPy's matrix of the same
    # angles (extrinsic x-y-z = Rz(yaw)·Ry(pitch)·Rx(roll)) typed into the matrix.
    rpy = [math.radians(30.0), math.radians(-20.0), math.radians(75.0)]
    R = Rotation.from_euler("xyz", rpy).as_matrix()
    names = [f"{which}_{r}{c}" for r in range(3) for c in range(3)]
    angles = {f"{which}_rpy[{i + 1}]": a for i, a in enumerate(rpy)}
    start = falling_start(puma.spec)
    outputs = (*Q, *QD, *(f"x_tool[{i}]" for i in range(1, 4)),
               *(f"quat_tool[{i}]" for i in range(1, 5)))
    runs = []
    for values in ({f"{which}_rotation_form": 1.0, **angles, names[0]: 0.0, names[1]: 1.0},
                   dict(zip(names, R.ravel().tolist(), strict=True))):
        with ArmInstance(puma, logging_on=True) as inst:
            inst.set(start | values)
            mark = len(inst.log.records)
            inst.initialize()
            assert not [m for st, _, m in inst.log.records[mark:] if st == WARNING]
            runs.append(inst.trajectory(50, 2e-3, outputs))
    # libm's sin/cos (C) and SciPy's quaternion route round differently: a few ulps
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-14)


def test_matrix_to_rpy_inverts_scipys_rotation() -> None:
    rng = np.random.default_rng(5)
    rots = [*Rotation.random(200, random_state=rng).as_matrix(),
            Rotation.from_euler("xyz", [0.3, math.pi / 2, -1.1]).as_matrix(),  # gimbal lock
            Rotation.from_euler("xyz", [0.0, -math.pi / 2, 2.0]).as_matrix(), np.eye(3)]
    for R in rots:
        rpy = matrix_to_rpy(R)
        assert abs(rpy[1]) <= math.pi / 2
        np.testing.assert_allclose(Rotation.from_euler("xyz", rpy).as_matrix(), R, rtol=0,
                                   atol=1e-14)


@PUMA
def test_roll_pitch_yaw_start_values_are_the_robot_files_rotation(puma: BuiltArm) -> None:
    # The angles start at the robot file's rotation, so switching to them alone changes
    # nothing; checked against SciPy's rotation of the declared start values.
    md = read_model_description(str(puma.path))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    for which, T in (("base", puma.spec.base_matrix), ("tool", puma.spec.tool_matrix)):
        assert starts[f"{which}_rotation_form"] == 0.0
        rpy = [starts[f"{which}_rpy[{i}]"] for i in range(1, 4)]
        np.testing.assert_allclose(Rotation.from_euler("xyz", rpy).as_matrix(), T[:3, :3],
                                   rtol=0, atol=1e-15)
    start = falling_start(puma.spec)
    runs = []
    for values in ({}, {"base_rotation_form": 1.0, "tool_rotation_form": 1.0}):
        with ArmInstance(puma) as inst:
            inst.set(start | values)
            inst.initialize()
            runs.append(inst.trajectory(20, 2e-3, (*Q, *QD, "x_tool[3]")))
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-15)


@PUMA
def test_non_finite_step_is_discarded_and_the_state_kept(puma: BuiltArm) -> None:
    with ArmInstance(puma) as inst:
        inst.initialize()
        inst.step(0.01)
        x = inst.get([*Q, *QD])
        inst.set({"tau[2]": 1e308})
        message = inst.fails(lambda: inst.step(0.01), status=DISCARD)
        assert "fmu_model_do_step: the RK4 step from t = 0.01 with h = 0.001 s would give" \
            in message
        assert "(not finite); the step is not taken" in message
        assert inst.get([*Q, *QD]) == x


# ---------------------------------------------------------------------------
# Instances, FMU state, reset
# ---------------------------------------------------------------------------


@PUMA
def test_interleaved_instances_equal_each_alone(puma: BuiltArm) -> None:
    start = falling_start(puma.spec)
    params = [start, start | {"m[6]": 2.5, "gravity_x": 3.0, "tau[2]": 5.0}]
    alone = []
    for p in params:
        with ArmInstance(puma) as inst:
            inst.initialize(p)
            alone.append(inst.trajectory(100, 2e-3))
    with ArmInstance(puma, name="a") as a, ArmInstance(puma, name="b") as b:
        a.initialize(params[0])
        b.initialize(params[1])
        together: list[list[FloatArray]] = [[], []]
        for _ in range(100):
            for k, inst in enumerate((a, b)):
                together[k].append(inst.trajectory(1, 2e-3)[0])
    for k in (0, 1):
        np.testing.assert_array_equal(np.array(together[k]), alone[k])
    assert not np.array_equal(alone[0], alone[1])


@PUMA
def test_fmu_state_rollback_and_serialization_are_exact(puma: BuiltArm) -> None:
    start = falling_start(puma.spec)
    with ArmInstance(puma) as inst, ArmInstance(puma, name="other") as other:
        inst.initialize(start | {"tau[1]": 2.0})
        inst.trajectory(50, 2e-3)
        state = inst.fmu.getFMUState()
        t_saved = inst.t
        first = inst.trajectory(80, 2e-3)
        inst.fmu.setFMUState(state)
        inst.t = t_saved
        np.testing.assert_array_equal(inst.trajectory(80, 2e-3), first)
        data = inst.fmu.serializeFMUState(state)
        inst.fmu.freeFMUState(state)
        restored = other.fmu.deserializeFMUState(data)
        other.fmu.setFMUState(restored)
        other.t = t_saved
        np.testing.assert_array_equal(other.trajectory(80, 2e-3), first)
        other.fmu.freeFMUState(restored)


@PUMA
def test_reset_then_initialize_reproduces_the_first_run(puma: BuiltArm) -> None:
    p = falling_start(puma.spec) | {"m[3]": 5.0, "tau[4]": 0.3}
    with ArmInstance(puma) as inst:
        inst.initialize(p)
        first = inst.trajectory(100, 2e-3)
        inst.fmu.terminate()
        inst.fmu.reset()
        inst.enter_initialization()
        table = arm_variable_table(puma.spec)
        assert inst.get(["m[3]", "tau[4]", "q0[2]", "q[2]"]) == [
            table.by_name(n).start for n in ("m[3]", "tau[4]", "q0[2]", "q0[2]")]
        inst.fmu.reset()
        inst.initialize(p)
        np.testing.assert_array_equal(inst.trajectory(100, 2e-3), first)


# ---------------------------------------------------------------------------
# Variables, documentation, reference result, cache
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("robot", ["puma560", PRISMATIC])
def test_both_versions_declare_the_same_scalar_variables(arms: Arms, robot: str) -> None:
    fmi2, fmi3 = arms(robot, 2), arms(robot, 3)
    assert fmi2.vrs == fmi3.vrs
    names = set(fmi3.vrs)
    assert {p.name for p in param_table()} <= names
    # Scalars with structured names, no FMI 3 arrays: importers without arrays work.
    assert all(re.fullmatch(r"(der\()?[A-Za-z_]\w*(\[[1-9]\])?\)?", n) for n in names)
    assert all(not v.dimensions for v in read_model_description(str(fmi3.path)).modelVariables)
    table = arm_variable_table(fmi3.spec)
    units = {v.name: v.unit for v in table.variables}
    revolute = fmi3.spec.joints[0].type == "R"
    assert units["tau[1]"] == ("N.m" if revolute else "N")
    assert units["q[1]"] == ("rad" if revolute else "m")
    assert units["q[4]"] == "rad" and units["qdd[4]"] == "rad/s2"
    assert units["G[1]"] == ("1" if revolute else "rad/m")


@pytest.mark.parametrize("robot", ["puma560", PRISMATIC])
def test_documentation_lists_every_variable_and_the_laws(arms: Arms, robot: str) -> None:
    built = arms(robot, 3)
    html = (built.unzipped / "documentation" / "index.html").read_text(encoding="utf-8")
    table = arm_variable_table(built.spec)
    for v in table.variables:
        assert f"<code>{v.name}</code>" in html
    assert "v_friction = 0.01</b>" in html
    assert "k_stop = 100000</b>" in html and "d_stop = 300000</b>" in html
    assert "tanh(qd_i / v_friction)" in html


@PUMA
def test_reference_result_is_the_fmus_free_motion(puma: BuiltArm) -> None:
    """documentation/reference.csv equals an independent acs_rk4 loop from Python."""
    with (puma.unzipped / "documentation" / "reference.csv").open(encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    assert header == ["time", *reference_outputs()]
    assert values.shape == (101, len(header))
    arm = arm_from_spec(puma.spec)
    q = puma.spec.qlim.mean(axis=1)
    qd = np.zeros(N_JOINTS)
    for k in range(1, 1001):
        q, qd = arm.rk4(q, qd, np.zeros(N_JOINTS), 1e-3)
        if k % 10 == 0:
            np.testing.assert_array_equal(values[k // 10, 1:13], np.concatenate([q, qd]))
    np.testing.assert_allclose(values[:, 0], np.linspace(0.0, 1.0, 101), rtol=0, atol=1e-12)


def test_builds_are_cached_by_content_hash(arms: Arms, tmp_path: Path) -> None:
    arms("puma560", 3)
    path = fmu_path(load_robot_spec("puma560"), 3)
    mtime = path.stat().st_mtime_ns
    assert ensure_fmu("puma560", fmi_version=3) == path
    assert path.stat().st_mtime_ns == mtime  # nothing rebuilt
    # The generated C and its object depend on the arm type only: one robot file with
    # other values (a new robot of arm type RRR) reuses them and builds in seconds.
    source = (codegen.MODELS_DIR / "robots" / "example_rrr.toml").read_text(encoding="utf-8")
    probe = tmp_path / "cache_probe.toml"
    probe.write_text(source.replace('name = "example_rrr"', 'name = "cache_probe"'),
                     encoding="utf-8")
    spec = load_robot_spec(probe)
    assert spec.arm_type == "RRR" and fmu_codegen_hash("RRR") == fmu_codegen_hash("RRR")
    obj = ensure_fmu_object("RRR")
    obj_mtime = obj.stat().st_mtime_ns
    built: Path | None = None
    try:
        built = ensure_fmu(spec, fmi_version=2)
        assert obj.stat().st_mtime_ns == obj_mtime  # the arm type's model was not compiled
        assert validate_fmu(str(built)) == []
    finally:
        for leftover in (built, built.with_name(built.name + ".hash") if built else None,
                         built.with_name(built.name + ".source") if built else None):
            if leftover is not None and leftover.exists():
                leftover.unlink()
        shutil.rmtree(codegen.build_dir() / "fmu_work" / "cache_probe", ignore_errors=True)



def test_the_kernel_clones_give_the_baseline_bits(tmp_path: Path) -> None:
    """The FMU's kernels are compiled for AVX-512, AVX and baseline x86-64 and one is
    picked at load time (codegen.streamline): the one this processor gets computes what
    the same C compiled for the baseline alone computes, to the last bit (%a), along a
    2 000-step RK4 trajectory with friction, stops and a changing torque, and for
    accel_sim, tool and their directional derivatives."""
    import platform

    spec = load_robot_spec("puma560")
    gen = ensure_fmu_codegen(spec.arm_type)
    cloned = ensure_fmu_object(spec.arm_type)
    symbols = subprocess.run(["nm", str(cloned)], capture_output=True, text=True,
                             check=True).stdout
    if platform.machine() == "x86_64" and platform.libc_ver()[0] == "glibc":
        assert {"arm_casadi_f1.avx512f", "arm_casadi_f1.avx", "arm_casadi_f1.default"} <= {
            line.split()[-1] for line in symbols.splitlines() if line.strip()}
    for f in (*gen.files, GLUE_DIR / UNIT_SOURCE):
        shutil.copyfile(f, tmp_path / f.name)
    baseline = tmp_path / "baseline.o"
    subprocess.run([codegen.CC, *unit_flags(), "-DACS_KERNEL=", "-I", str(tmp_path), "-c",
                    str(tmp_path / UNIT_SOURCE), "-o", str(baseline)], check=True,
                   capture_output=True, text=True)
    assert ".avx" not in subprocess.run(["nm", str(baseline)], capture_output=True, text=True,
                                        check=True).stdout
    q0 = spec.qlim.mean(axis=1)
    p_file = tmp_path / "p.txt"
    p_file.write_text("\n".join(f"{x:.17g}" for x in [*robot_params(spec), *q0]) + "\n")
    driver = Path(__file__).resolve().parent / "harness" / "kernel_bits.c"
    outputs = []
    for name, obj in (("cloned", cloned), ("baseline", baseline)):
        exe = tmp_path / name
        subprocess.run([codegen.CC, *codegen.STRICT_FLAGS, "-I", str(tmp_path), str(driver),
                        str(obj), "-o", str(exe), "-lm"], check=True, capture_output=True,
                       text=True)
        outputs.append(subprocess.run([str(exe), str(p_file), "2000"], capture_output=True,
                                      text=True, check=True).stdout)
    assert outputs[0].count("\n") == 2000 * 2 + 50 * 4
    assert "nan" not in outputs[0] and "inf" not in outputs[0]
    assert outputs[0] == outputs[1]
