"""The closed loop as FMUs: the controller FMU, the loop master, and their equivalence
with the gateway's own loop (``armcosim run``) of the same RUN.toml.

Independent references: FMPy's model-description validation (its XML schema and
rules), ``nm`` for the exported symbols, and the gateway's Python loop for the
trajectories (its trajectory code, interpolator and servo binding are the sources the
FMU is generated from; the loop around them, the master's scheduling and the FMU's
state handling are written separately in C and Python).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.config import RunConfig, load_run_config
from armcosim.gateway.configs import __file__ as _configs_init
from armcosim.gateway.errors import BackendInitError, ConfigError
from armcosim.gateway.fmu_loop.controller import (
    ControllerPlan,
    build_controller_fmu,
    plan_controller,
)
from armcosim.gateway.fmu_loop.master import LoopResult, run_loop

CONFIGS = Path(_configs_init).resolve().parent
DEMOS = ("pid", "computed_torque")
CARTESIAN_RUN = """
name = "cartesian"
robot = "puma560"
[rates]
servo_hz = 1000.0
path_hz = 100.0
[trajectory]
kind = "cartesian"
points = [[0.0, 0.4, -0.6, 0.0, 0.5, 0.0]]
target = {xyz = [0.35, 0.1, 0.45], rpy = [0.3, -0.2, 0.4]}
durations = [1.5]
[controller]
law = "computed_torque"
kp = 400.0
kd = 40.0
"""


def _config(name: str, **top: Any) -> RunConfig:
    import tomllib

    from armcosim.gateway.config import parse_run_config

    data = tomllib.loads((CONFIGS / f"demo_{name}.toml").read_text(encoding="utf-8"))
    data.update(top)
    return parse_run_config(data, default_name=name)


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, int], Path]:
    """Controller FMUs of both demo runs, FMI 3 and FMI 2."""
    out = tmp_path_factory.mktemp("controllers")
    fmus = {}
    for name in DEMOS:
        plan = plan_controller(load_run_config(CONFIGS / f"demo_{name}.toml"))
        for v in (3, 2):
            fmus[name, v] = build_controller_fmu(plan, fmi_version=v,
                                                 output=out / f"{name}_fmi{v}.fmu")
    return fmus


def gateway_run(cfg: RunConfig, status: str = "completed") -> dict[str, np.ndarray[Any, Any]]:
    """The recording of ``armcosim run`` of ``cfg`` (the same objects run_experiment builds)."""
    from armcosim.gateway.control.servo import Servo, ServoConfig
    from armcosim.gateway.experiment import make_backend, make_path
    from armcosim.gateway.loop import ControlLoop
    from armcosim.gateway.supervisor import Supervisor

    backend = make_backend(cfg)
    servo = Servo(backend.arm, ServoConfig(law=cfg.law, gains=cfg.gains, dt=cfg.servo_period,
                                           tau_max=cfg.limits.tau_max, i_max=cfg.i_max,
                                           d_on_measurement=cfg.d_on_measurement))
    loop = ControlLoop(backend, servo, make_path(cfg), Supervisor(cfg.limits),
                       duration=cfg.duration, settle=cfg.settle)
    result = loop.run()
    assert result.status == status, result.reason
    return loop.recorder.arrays()


def arm_start(cfg: RunConfig) -> dict[str, float]:
    """The arm FMU's start values the fmu backend sets for ``cfg``."""
    start = {f"q0[{j + 1}]": float(cfg.points[0][j]) for j in range(6)}
    start["h_internal"] = float(cfg.backend_options.get("h_internal", 1e-3))
    start |= {k: float(v) for k, v in cfg.backend_options.get("parameters", {}).items()}
    return start


def master_run(cfg: RunConfig, controller: Path, fmi: int, n: int, **kw: Any) -> LoopResult:
    from armcosim.models.fmu_build import ensure_fmu

    return run_loop(controller, ensure_fmu(cfg.robot, fmi_version=fmi), n_steps=n,
                    step=cfg.servo_period, arm_start=arm_start(cfg), **kw)


# --------------------------------------------------------------------------
# (1) the controller FMU
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fmi", [3, 2])
@pytest.mark.parametrize("name", DEMOS)
def test_controller_fmu_passes_fmpy_validation(built: dict[tuple[str, int], Path], name: str,
                                               fmi: int) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = built[name, fmi]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.fmiVersion.startswith(str(fmi))
    assert md.coSimulation is not None and md.modelExchange is None
    names = {v.name: v for v in md.modelVariables}
    for n in ("q[1]", "qd[6]", "tau[3]", "q_ref[2]", "qd_ref[4]", "e[5]", "status", "stop",
              "kp[1]", "robot_hash", "m[6]", "servo_period"):
        assert n in names, n
    assert names["kp[1]"].variability == "tunable"
    assert names["q[1]"].causality == "input"
    assert names["tau[1]"].causality == "output"


@pytest.mark.parametrize("fmi", [3, 2])
def test_controller_fmu_exports_only_fmi_functions(built: dict[tuple[str, int], Path],
                                                   fmi: int, tmp_path: Path) -> None:
    if shutil.which("nm") is None:
        pytest.fail("nm (binutils) is needed to check the exported symbols")
    with zipfile.ZipFile(built["computed_torque", fmi]) as z:
        so = [n for n in z.namelist() if n.endswith(".so")]
        assert len(so) == 1
        z.extract(so[0], tmp_path)
    out = subprocess.run(["nm", "-D", "--defined-only", str(tmp_path / so[0])],
                         capture_output=True, text=True, check=True, timeout=60).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert symbols
    assert [s for s in symbols if not s.startswith(f"fmi{fmi}")] == []


def test_plan_refuses_what_the_controller_cannot_represent(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^backend = 'canopen-sim'"):
        plan_controller(_config("pid", backend="canopen-sim", backend_options={}))
    other = tmp_path / "other.fmu"  # exists (the run file's check), not the package's arm
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription/>")
    data_opts = {"fmi": 3, "h_internal": 1e-3, "fmu": str(other)}
    with pytest.raises(ConfigError, match=r"^backend_options\.fmu: a loop package cannot"):
        plan_controller(_config("pid", backend_options=data_opts))
    with pytest.raises(ConfigError, match=r"^backend_options\.parameters\.nonsense: "):
        plan_controller(_config("pid", backend_options={"parameters": {"nonsense": 1.0}}))


def test_plan_samples_the_gateways_path() -> None:
    from armcosim.gateway.experiment import make_path

    cfg = load_run_config(CONFIGS / "demo_pid.toml")
    plan: ControllerPlan = plan_controller(cfg)
    path = make_path(cfg)
    np.testing.assert_array_equal(plan.path.t, path.t)
    np.testing.assert_array_equal(plan.path.q, path.q)
    # 4.5 s of path + 0.5 s settling at 1 kHz, both ends included
    assert plan.stop_time == pytest.approx(5.0, abs=1e-12)


def test_layout_header_blocks_cover_exactly_the_variable_table() -> None:
    """model.c's generated value-reference look-ups (CTRL_SETTABLE_BLOCKS for what a master
    sets, CTRL_OUTPUT_BLOCKS for outputs) reach every variable of the table and no other
    value reference, read back from the rendered header text."""
    import re

    from armcosim.gateway.fmu_loop.controller import controller_variable_table, render_layout_h

    plan = plan_controller(load_run_config(CONFIGS / "demo_pid.toml"))
    header = render_layout_h(plan)
    first = {m[1]: int(m[2]) for m in re.finditer(r"#define CTRL_VR_(\w+) (\d+)", header)}

    def covered(macro: str) -> set[int]:
        line = re.search(rf"#define {macro}\(A, S\) (.*)", header)
        assert line is not None, macro
        out: set[int] = set()
        for name, size in re.findall(r"A\((\w+), \w+, (\d+)\)", line[1]):
            out |= set(range(first[name], first[name] + int(size)))
        out |= {first[name] for name in re.findall(r"S\((\w+), \w+\)", line[1])}
        return out

    table = controller_variable_table(plan).variables
    # the robot parameters of p that the arm type has not are local constants; their
    # storage is still p[i] (the wrapper refuses setting a constant before model.c)
    assert covered("CTRL_SETTABLE_BLOCKS") == {
        v.value_reference for v in table if v.causality in ("input", "parameter")
        or (v.causality == "local" and v.variability == "constant")}
    assert covered("CTRL_OUTPUT_BLOCKS") == {
        v.value_reference for v in table if v.causality == "output"}


def test_vr_blocks_refuses_overlapping_blocks() -> None:
    from armcosim.models.fmu_interface import VariableTableError, vr_blocks

    assert vr_blocks((1, (("Q", 6), ("QD", 6))), (20, (("H", 1),))) == {"Q": 1, "QD": 7,
                                                                       "H": 20}
    with pytest.raises(VariableTableError, match=r"'H' \(10\.\.10\) overlaps 'QD'"):
        vr_blocks((1, (("Q", 6), ("QD", 6))), (10, (("H", 1),)))


# --------------------------------------------------------------------------
# (2) equivalence with armcosim run
# --------------------------------------------------------------------------


@pytest.mark.parametrize("fmi", [3, 2])
@pytest.mark.parametrize("name", DEMOS)
def test_loop_of_two_fmus_equals_armcosim_run(built: dict[tuple[str, int], Path], name: str,
                                              fmi: int) -> None:
    cfg = _config(name, backend_options={"fmi": fmi, "h_internal": 1e-3})
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    res = master_run(cfg, built[name, fmi], fmi, n)
    np.testing.assert_allclose(res.t, ref["t"], rtol=0, atol=1e-12)
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(res.qd - ref["qd"]).max() <= 1e-8
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-12
    assert np.abs(res.e - ref["e"]).max() <= 1e-9
    np.testing.assert_allclose(res.tau, ref["tau"], rtol=1e-9, atol=1e-9)
    assert not res.stop.any()
    # the run moved: a loop that did nothing would match nothing
    assert np.abs(ref["q"]).max() > 0.5


def test_jacobi_order_delays_the_torque_by_one_step(built: dict[tuple[str, int], Path]) -> None:
    """FMPy's SSP master passes outputs on after every FMU stepped: the arm applies the
    torque of the previous communication point. Documented difference, measured here."""
    cfg = _config("computed_torque", backend_options={"fmi": 3, "h_internal": 1e-3})
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    jac = master_run(cfg, built["computed_torque", 3], 3, n, scheme="jacobi")
    gs = master_run(cfg, built["computed_torque", 3], 3, n)
    # the controller of step k saw the state of step k-1 ...
    assert np.abs(jac.q - ref["q"]).max() > 1e-5
    # ... and the Gauss-Seidel order of the same FMUs has no such delay
    assert np.abs(gs.q - ref["q"]).max() <= 1e-9
    # the delayed loop still tracks (within the demo's 0.2 rad watchdog)
    assert np.abs(jac.e).max() < 0.2


def test_gain_change_changes_the_loop_like_the_gateway(
        built: dict[tuple[str, int], Path]) -> None:
    """A start value of kp (tunable) reaches the servo: the loop equals armcosim run with
    the same gain in RUN.toml, and differs from the demo's."""
    data_gain = {"law": "computed_torque", "kp": 100.0, "ki": 0.0, "kd": 20.0}
    cfg = _config("computed_torque", controller=data_gain, duration=1.0)
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    start = {f"kp[{j}]": 100.0 for j in range(1, 7)} | {f"kd[{j}]": 20.0 for j in range(1, 7)}
    res = master_run(cfg, built["computed_torque", 3], 3, n, controller_start=start)
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    demo = master_run(cfg, built["computed_torque", 3], 3, n)
    assert np.abs(demo.q - ref["q"]).max() > 1e-4


def _edited_path(cfg: RunConfig) -> dict[str, Any]:
    """The demo's trajectory with via point 2 moved and segment 1 shortened."""
    points = [list(p) for p in cfg.points]
    points[1][0], points[1][2] = 0.7, 0.1
    return {"kind": "multipoint", "points": points, "durations": [1.2, 1.5, 1.5],
            "degree": cfg.degree, "via_velocities": cfg.via_velocities}


def test_trajectory_parameters_change_the_loop_like_the_gateway(
        built: dict[tuple[str, int], Path]) -> None:
    """Start values of points[i,j], durations[i] and path_hz (fixed parameters) replan the
    FMU's path: the loop equals armcosim run of the RUN.toml with that trajectory and
    rate, and differs from the demo's."""
    demo_cfg = _config("computed_torque")
    cfg = _config("computed_torque", trajectory=_edited_path(demo_cfg),
                  rates={"servo_hz": 1000.0, "path_hz": 200.0})
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    start = {"points[2,1]": 0.7, "points[2,3]": 0.1, "durations[1]": 1.2, "path_hz": 200.0}
    for fmi in (3, 2):
        res = master_run(cfg, built["computed_torque", fmi], fmi, n, controller_start=start)
        assert np.abs(res.q - ref["q"]).max() <= 1e-9
        assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    demo = master_run(cfg, built["computed_torque", 3], 3, n)
    assert np.abs(demo.q - ref["q"]).max() > 0.1


@pytest.mark.parametrize("via", ["spline", "heuristic"])
def test_cubic_paths_and_instants_equal_armcosim_run(tmp_path: Path, via: str) -> None:
    """Cubic pieces with either via-velocity rule and a zero-duration segment (two equal
    points, one knot), at a path rate that does not divide the segment times."""
    points = [[0.0] * 6, [0.4, -0.3, 0.2, 0.5, -0.4, 0.6], [0.4, -0.3, 0.2, 0.5, -0.4, 0.6],
              [-0.2, 0.2, -0.3, -0.4, 0.5, -0.5], [0.0] * 6]
    cfg = _config("pid", trajectory={"kind": "multipoint", "points": points,
                                     "durations": [1.0, 0.0, 1.25, 0.9], "degree": 3,
                                     "via_velocities": via},
                  rates={"servo_hz": 1000.0, "path_hz": 70.0})
    ref = gateway_run(cfg)
    fmu = build_controller_fmu(plan_controller(cfg), fmi_version=3, output=tmp_path / "c.fmu")
    res = master_run(cfg, fmu, 3, ref["q"].shape[0])
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    assert np.abs(res.q - ref["q"]).max() <= 1e-9


def test_bad_trajectory_parameters_are_refused_naming_them(
        built: dict[tuple[str, int], Path]) -> None:
    cfg = _config("pid")
    for start, message in (
            # the wrapper's range check (min 0 in the variable table), before model.c
            ({"durations[2]": -1.0}, r"durations\[2\] = -1 s is outside \[0, inf\] s"),
            ({"durations[1]": 0.0}, r"durations\[1\] = 0 s between points\[1,1\] = 0 and "
                                    r"points\[2,1\] = 0\.5"),
            ({"path_hz": 0.0}, r"path_hz = 0, expected a finite rate > 0 Hz")):
        with pytest.raises(BackendInitError, match=message):
            master_run(cfg, built["pid", 3], 3, 10, controller_start=start)


LSPB_GOAL = [0.5, -0.4, 0.3, 0.6, -0.5, 0.8]


def _lspb(**traj: Any) -> dict[str, Any]:
    return {"kind": "lspb", "points": [[0.0] * 6, LSPB_GOAL],
            "vmax": [1.0, 1.0, 1.0, 2.0, 2.0, 2.0], "amax": 2.0} | traj


@pytest.fixture(scope="module")
def lspb_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The controller FMU (FMI 3) of the PID demo with an LSPB in minimum time."""
    plan = plan_controller(_config("pid", trajectory=_lspb()))
    return build_controller_fmu(plan, fmi_version=3,
                                output=tmp_path_factory.mktemp("lspb") / "lspb.fmu")


@pytest.mark.parametrize(("traj", "path_hz"), [
    ({}, 100.0),                              # minimum time
    ({"durations": [2.37]}, 70.0),            # given, not a whole number of periods
    ({"synchronise": False, "vmax": 0.4}, 100.0),  # each joint its own time, holds
])
def test_lspb_loop_equals_armcosim_run(tmp_path: Path, traj: dict[str, Any],
                                       path_hz: float) -> None:
    """trajectory.kind = "lspb": the controller FMU plans, samples and interpolates the
    LSPB with the same C as TrapezoidalSegment and PathInterpolator in armcosim run."""
    cfg = _config("computed_torque", trajectory=_lspb(**traj),
                  rates={"servo_hz": 1000.0, "path_hz": path_hz})
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    for fmi in (3, 2):
        fmu = build_controller_fmu(plan_controller(cfg), fmi_version=fmi,
                                   output=tmp_path / f"lspb{fmi}.fmu")
        res = master_run(cfg, fmu, fmi, n)
        assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
        assert np.abs(res.qd_ref - ref["qd_ref"]).max() <= 1e-9
        assert np.abs(res.q - ref["q"]).max() <= 1e-9
        assert not res.stop.any()
    np.testing.assert_allclose(ref["q_ref"][-1], LSPB_GOAL, rtol=0, atol=1e-12)


def test_lspb_parameters_are_fmu_parameters_like_the_run_file(lspb_fmu: Path) -> None:
    """vmax[j], amax[j], durations[1] (0: minimum time) and synchronise replan the FMU's
    LSPB: the loop equals armcosim run of the RUN.toml with those values, and differs
    from the FMU's own."""
    from fmpy import read_model_description

    names = {v.name: v for v in read_model_description(str(lspb_fmu)).modelVariables}
    assert names["vmax[4]"].start == "2.0" and names["amax[6]"].start == "2.0"
    assert names["durations[1]"].start == "0.0" and names["synchronise"].start == "1.0"
    assert "points[3,1]" not in names and "points[2,6]" in names
    cfg = _config("pid", trajectory=_lspb(vmax=0.6, amax=[1.5] * 6, durations=[3.1]))
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    start = {f"vmax[{j}]": 0.6 for j in range(1, 7)} | {f"amax[{j}]": 1.5 for j in range(1, 7)}
    res = master_run(cfg, lspb_fmu, 3, n, controller_start=start | {"durations[1]": 3.1})
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    own = master_run(cfg, lspb_fmu, 3, n)
    assert np.abs(own.q_ref - ref["q_ref"]).max() > 0.05


def test_bad_lspb_parameters_are_refused_naming_them(lspb_fmu: Path) -> None:
    # the slowest joint, 6: D = 0.8 rad < vmax²/amax = 2 rad, a triangle of 2 sqrt(D/amax) s
    t_min = 2.0 * (0.8 / 2.0) ** 0.5
    for start, message in (
            ({"durations[1]": 1.0}, r"durations\[1\] = 1 s, expected >= "
                                    rf"{t_min:.6f}\d* s, the minimum time of joint 6"),
            ({"synchronise": 0.0, "durations[1]": 2.0},
             r"durations\[1\] = 2 s, expected 0 with synchronise = 0"),
            ({"vmax[3]": 0.0}, r"vmax\[3\] = 0 and amax\[3\] = 2, expected finite limits"),
            ({"synchronise": 0.5}, r"synchronise = 0\.5 is outside|synchronise = 0\.5, "
                                   "expected 0 or 1")):
        with pytest.raises(BackendInitError, match=message):
            master_run(_config("pid", trajectory=_lspb()), lspb_fmu, 3, 10,
                       controller_start=start)


def _cartesian(**traj: Any) -> dict[str, Any]:
    import tomllib

    base: dict[str, Any] = tomllib.loads(CARTESIAN_RUN)["trajectory"]
    return base | traj


@pytest.fixture(scope="module")
def cartesian_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The controller FMU (FMI 3) of the computed-torque demo along a Cartesian line."""
    plan = plan_controller(_config("computed_torque", trajectory=_cartesian()))
    return build_controller_fmu(plan, fmi_version=3,
                                output=tmp_path_factory.mktemp("cart") / "cartesian.fmu")


def test_lspb_and_cartesian_controllers_pass_fmpy_validation(lspb_fmu: Path,
                                                             cartesian_fmu: Path) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    for fmu, names in ((lspb_fmu, {"vmax[1]", "amax[6]", "synchronise", "durations[1]"}),
                       (cartesian_fmu, {"target_xyz[3]", "target_rpy[1]", "points[1,6]",
                                        "durations[1]"})):
        assert validate_fmu(str(fmu)) == []
        md = {v.name for v in read_model_description(str(fmu)).modelVariables}
        assert names <= md, names - md


def test_cartesian_loop_equals_armcosim_run(cartesian_fmu: Path, tmp_path: Path) -> None:
    """trajectory.kind = "cartesian": the controller FMU follows the IK branch along the
    line with the same C as CartesianLine (models/csrc/cartesian.c, ik.c, the arm type's
    generated FK and Jacobians), samples and interpolates it as armcosim run does."""
    cfg = _config("computed_torque", trajectory=_cartesian(), settle=0.2)
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    res = master_run(cfg, cartesian_fmu, 3, n)
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    assert np.abs(res.qd_ref - ref["qd_ref"]).max() <= 1e-9
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(ref["q"] - ref["q"][0]).max() > 0.5  # it moved
    # a target given as a 4x4 matrix, FMI 2, a path rate that does not divide the time
    T1 = np.array(cfg.target).tolist()
    cfg2 = _config("pid", trajectory=_cartesian(target=T1, durations=[2.13]),
                   rates={"servo_hz": 1000.0, "path_hz": 60.0})
    ref2 = gateway_run(cfg2)
    fmu2 = build_controller_fmu(plan_controller(cfg2), fmi_version=2,
                                output=tmp_path / "cart2.fmu")
    res2 = master_run(cfg2, fmu2, 2, ref2["q"].shape[0])
    assert np.abs(res2.q_ref - ref2["q_ref"]).max() <= 1e-9
    assert np.abs(res2.q - ref2["q"]).max() <= 1e-9


def test_cartesian_container_in_fmpy_equals_armcosim_run(cartesian_fmu: Path,
                                                         tmp_path: Path) -> None:
    """The whole loop of a Cartesian run as one container FMU, simulated by FMPy."""
    from armcosim.gateway.fmu_loop.container import build_container_fmu
    from armcosim.models.fmu_build import ensure_fmu

    cfg = _config("computed_torque", trajectory=_cartesian(), duration=1.7)
    ref = gateway_run(cfg)
    fmu = build_container_fmu(plan_controller(cfg), cartesian_fmu,
                              ensure_fmu(cfg.robot, fmi_version=3), tmp_path / "loop.fmu",
                              arm_start=arm_start(cfg))
    q = _simulate_container(fmu, 1.7)
    assert q.shape == ref["q"].shape
    assert np.abs(q - ref["q"]).max() <= 1e-9


def test_cartesian_target_parameters_act_like_the_run_file(cartesian_fmu: Path) -> None:
    """target_xyz[i], target_rpy[i] and durations[1] (fixed parameters) replan the line:
    the loop equals armcosim run of the RUN.toml with that target, and differs from the
    FMU's own; a target out of reach is refused at initialisation, naming the keys."""
    target = {"xyz": [0.33, 0.12, 0.47], "rpy": [0.3, -0.25, 0.35]}
    cfg = _config("computed_torque", trajectory=_cartesian(target=target, durations=[1.6]),
                  duration=1.5)
    ref = gateway_run(cfg)
    n = ref["q"].shape[0]
    start = {f"target_xyz[{i + 1}]": v for i, v in enumerate(target["xyz"])}
    start |= {f"target_rpy[{i + 1}]": v for i, v in enumerate(target["rpy"])}
    res = master_run(cfg, cartesian_fmu, 3, n, controller_start=start | {"durations[1]": 1.6})
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    own = master_run(cfg, cartesian_fmu, 3, n)
    assert np.abs(own.q_ref - ref["q_ref"]).max() > 0.01
    for bad, message in (({"target_xyz[1]": 3.0}, r"target_xyz, target_rpy, durations\[1\]"
                                                  r"\) leaves the workspace at s = "),
                         ({"durations[1]": 0.0}, r"durations\[1\] = 0 s, expected a time > 0")):
        with pytest.raises(BackendInitError, match=message):
            master_run(cfg, cartesian_fmu, 3, 10, controller_start=bad)


@pytest.mark.parametrize("kind", ["lspb", "cartesian"])
def test_run_ssv_carries_every_path_parameter_of_the_kind(kind: str) -> None:
    """run.ssv (and the container's start values) name controller variables only, and
    every path parameter of the kind, with the run file's values."""
    from armcosim.gateway.fmu_loop.controller import controller_variable_table
    from armcosim.gateway.fmu_loop.ssp import run_parameters

    cfg = _config("pid", trajectory=_lspb() if kind == "lspb" else _cartesian())
    plan = plan_controller(cfg)
    table = {v.name: v for v in controller_variable_table(plan).variables}
    values = {k.split(".", 1)[1]: v for k, v in run_parameters(plan).items()
              if k.startswith("controller.")}
    assert set(values) <= set(table)
    path = {n for n in table if n.split("[")[0] in (
        "points", "durations", "path_hz", "vmax", "amax", "synchronise", "target_xyz",
        "target_rpy")}
    assert path <= set(values), path - set(values)
    for name in path:
        assert float(table[name].start or 0.0) == values[name], name


@pytest.mark.parametrize(("limits", "bits"), [
    ({"tracking_error_max": 0.002, "torque_reaction": "clip"}, 0x3F000),  # e of joints 1-6
    ({"tau_max": [20.0, 40.0, 20.0, 5.0, 5.0, 5.0], "torque_reaction": "stop"}, 1 << 18),
])
def test_controlled_stop_equals_the_gateways(tmp_path: Path, limits: dict[str, Any],
                                             bits: int) -> None:
    """A supervisor stop (tracking error; saturated torque with reaction "stop") brakes
    along the same ramp as the gateway's loop, up to the step the gateway's run ends."""
    cfg = _config("pid", limits=limits, duration=2.0)
    ref = gateway_run(cfg, status="stopped")
    n = ref["q"].shape[0]
    fmu = build_controller_fmu(plan_controller(cfg), fmi_version=3,
                               output=tmp_path / "stop.fmu")
    res = master_run(cfg, fmu, 3, n)
    assert res.stop[-1] == 1.0 and res.status[-1] == 2.0
    k_stop = int(np.argmax(res.stop))
    mask = int(res.limit_mask[-1])
    assert mask and mask & ~bits == 0, hex(mask)
    assert 0 < k_stop < n - 10
    assert np.abs(res.q_ref - ref["q_ref"]).max() <= 1e-9
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    # the last reference is at rest (the ramp ended) and the arm follows it
    assert np.abs(res.qd_ref[-1]).max() == 0.0


# --------------------------------------------------------------------------
# (3) the SSP package
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ssp(built: dict[tuple[str, int], Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The computed-torque demo's loop package (FMI 2 FMUs, for FMPy's SSP master)."""
    from armcosim.gateway.fmu_loop.ssp import write_ssp
    from armcosim.models.fmu_build import ensure_fmu

    cfg = load_run_config(CONFIGS / "demo_computed_torque.toml")
    out = tmp_path_factory.mktemp("ssp") / "computed_torque.ssp"
    return write_ssp(plan_controller(cfg), built["computed_torque", 2],
                     ensure_fmu(cfg.robot, fmi_version=2), out)


def test_ssp_passes_fmpy_validation(ssp: Path, tmp_path: Path) -> None:
    from fmpy.ssp.ssd import read_ssd, read_ssv
    from fmpy.validation import validate_fmu

    ssd = read_ssd(str(ssp), validate=True)  # SSP 1.0 schema; .ssv files validated too
    assert {c.name for c in ssd.system.elements} == {"controller", "arm"}
    robot = read_ssv(str(ssp), resource="resources/robot.ssv", validate=True)
    names = {p.name for p in robot.parameters}
    assert {"arm.m[6]", "controller.m[6]", "arm.a[2]", "controller.a[2]"} <= names
    with zipfile.ZipFile(ssp) as z:
        z.extractall(tmp_path)
    for fmu in ("controller.fmu", "arm.fmu"):
        assert validate_fmu(str(tmp_path / "resources" / fmu)) == []


def test_ssp_in_order_equals_armcosim_run(ssp: Path) -> None:
    from armcosim.gateway.fmu_loop.ssp import simulate_loop_ssp

    cfg = _config("computed_torque", backend_options={"fmi": 2, "h_internal": 1e-3})
    ref = gateway_run(cfg)
    res = simulate_loop_ssp(ssp)
    assert res.q.shape == ref["q"].shape
    assert np.abs(res.q - ref["q"]).max() <= 1e-9


def test_fmpy_ssp_master_is_the_jacobi_order(ssp: Path) -> None:
    """fmpy.ssp.simulation.simulate_ssp runs the package; its result is the Jacobi
    order's (the torque one step late), step for step."""
    from armcosim.gateway.fmu_loop.ssp import (
        fmpy_result_q,
        simulate_loop_ssp,
        simulate_with_fmpy,
    )

    fm = fmpy_result_q(simulate_with_fmpy(ssp, stop_time=1.0))
    jac = simulate_loop_ssp(ssp, scheme="jacobi", stop_time=1.0)
    # FMPy records the connectors after each step: its row k is the state at t_(k+1)
    assert fm.shape[0] == jac.q.shape[0]
    assert np.abs(fm[:-1] - jac.q[1:]).max() <= 1e-12
    assert np.abs(fm[-1]).max() > 0.0


def _heavier_robot(tmp_path: Path, m3: float) -> Path:
    from armcosim.models.robot import ROBOTS_DIR

    text = (ROBOTS_DIR / "puma560.toml").read_text(encoding="utf-8")
    assert text.count("\nm = 4.8\n") == 1
    text = text.replace("\nm = 4.8\n", f"\nm = {m3!r}\n").replace(
        'name = "puma560"', 'name = "puma560_heavy"', 1)
    path = tmp_path / "puma560_heavy.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_ssv_trajectory_change_acts_like_armcosim_run(ssp: Path) -> None:
    """run.ssv carries the trajectory: a via point and a segment time edited there give
    the loop of the RUN.toml with that trajectory."""
    from fmpy.ssp.ssd import read_ssv

    from armcosim.gateway.fmu_loop.ssp import simulate_loop_ssp

    run = {p.name for p in read_ssv(str(ssp), resource="resources/run.ssv",
                                    validate=True).parameters}
    assert {"controller.points[4,6]", "controller.durations[3]", "controller.path_hz"} <= run
    cfg = _config("computed_torque", duration=2.0,
                  backend_options={"fmi": 2, "h_internal": 1e-3})
    edited = _config("computed_torque", duration=2.0, trajectory=_edited_path(cfg),
                     backend_options={"fmi": 2, "h_internal": 1e-3})
    ref = gateway_run(edited)
    res = simulate_loop_ssp(ssp, stop_time=2.0, parameters={
        "controller.points[2,1]": 0.7, "controller.points[2,3]": 0.1,
        "controller.durations[1]": 1.2})
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(res.q - gateway_run(cfg)["q"]).max() > 0.1


def test_ssv_gain_and_robot_parameter_changes_act_like_armcosim_run(
        ssp: Path, tmp_path: Path) -> None:
    from armcosim.gateway.fmu_loop.ssp import simulate_loop_ssp

    demo = simulate_loop_ssp(ssp, stop_time=1.0)
    # a gain: controller.kp/kd in the .ssv = the same gains in RUN.toml
    gains = {f"controller.kp[{j}]": 100.0 for j in range(1, 7)}
    gains |= {f"controller.kd[{j}]": 20.0 for j in range(1, 7)}
    ref = gateway_run(_config("computed_torque", duration=1.0,
                              backend_options={"fmi": 2, "h_internal": 1e-3},
                              controller={"law": "computed_torque", "kp": 100.0, "kd": 20.0}))
    res = simulate_loop_ssp(ssp, parameters=gains, stop_time=1.0)
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(res.q - demo.q).max() > 1e-4
    # a robot parameter of both FMUs (robot.ssv) = another robot file
    heavy = {"arm.m[3]": 6.0, "controller.m[3]": 6.0}
    ref = gateway_run(_config("computed_torque", duration=1.0, robot=str(
        _heavier_robot(tmp_path, 6.0)), backend_options={"fmi": 2, "h_internal": 1e-3}))
    res = simulate_loop_ssp(ssp, parameters=heavy, stop_time=1.0)
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(res.q - demo.q).max() > 1e-7
    # the arm's only (the plant differs from the controller's model) =
    # backend_options.parameters
    ref = gateway_run(_config("computed_torque", duration=1.0, backend_options={
        "fmi": 2, "h_internal": 1e-3, "parameters": {"m[3]": 6.0}}))
    res = simulate_loop_ssp(ssp, parameters={"arm.m[3]": 6.0}, stop_time=1.0)
    assert np.abs(res.q - ref["q"]).max() <= 1e-9
    assert np.abs(res.q - demo.q).max() > 1e-6


# --------------------------------------------------------------------------
# (4) the container FMU
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def container(built: dict[tuple[str, int], Path],
              tmp_path_factory: pytest.TempPathFactory) -> Path:
    from armcosim.gateway.fmu_loop.container import build_container_fmu
    from armcosim.models.fmu_build import ensure_fmu

    cfg = load_run_config(CONFIGS / "demo_computed_torque.toml")
    out = tmp_path_factory.mktemp("container") / "computed_torque_loop.fmu"
    return build_container_fmu(plan_controller(cfg), built["computed_torque", 3],
                               ensure_fmu(cfg.robot, fmi_version=3), out,
                               arm_start=arm_start(cfg))


def _simulate_container(fmu: Path, stop: float, **kw: Any) -> np.ndarray[Any, Any]:
    from fmpy import simulate_fmu

    r = simulate_fmu(str(fmu), stop_time=stop, step_size=1e-3, output_interval=1e-3,
                     output=[f"q[{j}]" for j in range(1, 7)] + ["stop"], **kw)
    assert not np.any(r["stop"])
    return np.stack([r[f"q[{j}]"] for j in range(1, 7)], axis=1)


def test_container_passes_fmpy_validation(container: Path) -> None:
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(container)) == []
    md = read_model_description(str(container))
    assert md.fmiVersion.startswith("3")
    names = [v.name for v in md.modelVariables]
    assert names[0] == "time" and "tau[6]" in names and "kp[1]" in names


def test_container_in_fmpy_equals_armcosim_run(container: Path) -> None:
    cfg = _config("computed_torque")
    ref = gateway_run(cfg)
    q = _simulate_container(container, 5.0)
    assert q.shape == ref["q"].shape
    assert np.abs(q - ref["q"]).max() <= 1e-9


def test_container_gain_parameter_acts_like_run_toml(container: Path) -> None:
    cfg = _config("computed_torque", duration=1.0,
                  controller={"law": "computed_torque", "kp": 100.0, "kd": 20.0})
    ref = gateway_run(cfg)
    start = {f"kp[{j}]": 100.0 for j in range(1, 7)} | {f"kd[{j}]": 20.0 for j in range(1, 7)}
    q = _simulate_container(container, 1.0, start_values=start)
    assert np.abs(q - ref["q"]).max() <= 1e-9
    assert np.abs(q - _simulate_container(container, 1.0)).max() > 1e-4


def test_container_trajectory_parameters_act_like_run_toml(container: Path) -> None:
    cfg = _config("computed_torque", duration=1.0)
    ref = gateway_run(_config("computed_torque", duration=1.0, trajectory=_edited_path(cfg)))
    start = {"points[2,1]": 0.7, "points[2,3]": 0.1, "durations[1]": 1.2}
    q = _simulate_container(container, 1.0, start_values=start)
    assert np.abs(q - ref["q"]).max() <= 1e-9
    assert np.abs(q - _simulate_container(container, 1.0)).max() > 0.01


# --------------------------------------------------------------------------
# (5) the commands
# --------------------------------------------------------------------------


def test_build_loop_and_simulate_commands(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    import csv
    import json

    from armcosim.gateway.cli import main

    assert main(["build", "--loop", str(CONFIGS / "demo_pid.toml"), "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    for key in ("controller", "controller_fmi2", "ssp", "container", "container_fmi2"):
        assert Path(files[key]).is_file(), key
    assert Path(files["ssp"]).name == "pid.ssp"
    assert Path(files["container"]).name == "pid_loop.fmu"
    assert Path(files["container_fmi2"]).name == "pid_loop_fmi2.fmu"
    ref = gateway_run(_config("pid", backend_options={"fmi": 2, "h_internal": 1e-3}))
    for target in (files["ssp"], files["container"], files["container_fmi2"]):
        out = tmp_path / f"{Path(target).stem}.csv"
        assert main(["simulate", target, "--stop-time", "0.5", "--output", str(out)]) == 0
        with out.open(encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        assert len(rows) == 501
        q = np.array([[float(r[f"q[{j}]"]) for j in range(1, 7)] for r in rows])
        assert np.abs(q - ref["q"][:501]).max() <= 1e-9, target
    out = tmp_path / "fmpy.csv"
    assert main(["simulate", files["ssp"], "--master", "fmpy", "--stop-time", "0.5",
                 "--param", "controller.kp[1]=2000", "--output", str(out)]) == 0
    with out.open(encoding="utf-8") as fh:
        header = next(csv.reader(fh))
    assert "arm.q[1]" in header and "controller.tau[1]" in header


def test_build_loop_fmi_option_selects_the_container_version(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from fmpy import read_model_description

    from armcosim.gateway.cli import main

    run_file = tmp_path / "fmi2only.toml"
    text = (CONFIGS / "demo_pid.toml").read_text(encoding="utf-8")
    run_file.write_text(text.replace('name = "pid"', 'name = "fmi2only"'), encoding="utf-8")
    assert 'name = "fmi2only"' in run_file.read_text(encoding="utf-8")
    assert main(["build", "--loop", str(run_file), "--fmi", "2", "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert "container" not in files
    assert not (Path(files["ssp"]).parent / "fmi2only_loop.fmu").exists()
    assert read_model_description(files["container_fmi2"]).fmiVersion == "2.0"
    assert main(["build", "--loop", str(run_file), "--robot", "puma560"]) == 2
    assert "--robot does not apply" in capsys.readouterr().err


def test_build_loop_refuses_by_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from armcosim.gateway.cli import main

    text = (CONFIGS / "demo_pid.toml").read_text(encoding="utf-8")
    bad = tmp_path / "bad.toml"
    # a valid run file (canopen-sim, its own options) that only the loop cannot represent
    bad.write_text(text.replace('backend = "fmu"', 'backend = "canopen-sim"')
                   .replace("fmi = 3\nh_internal = 1e-3\n", ""), encoding="utf-8")
    assert main(["build", "--loop", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "backend = 'canopen-sim'" in err and "loop package" in err
    assert main(["simulate", str(CONFIGS / "demo_pid.toml")[:-5] + ".ssp"]) == 2
    assert "no such .ssp file" in capsys.readouterr().err
    # a Cartesian line out of reach: refused before any build, where along the line
    other = tmp_path / "far.toml"
    other.write_text(CARTESIAN_RUN.replace("xyz = [0.35, 0.1, 0.45]", "xyz = [3.0, 0.1, 0.45]"),
                     encoding="utf-8")
    assert main(["build", "--loop", str(other)]) == 2
    err = capsys.readouterr().err
    assert "leaves the workspace at s = " in err, err


# --------------------------------------------------------------------------
# (6) refusals: an arm FMU of another robot
# --------------------------------------------------------------------------


def test_controller_refuses_the_arm_of_another_robot(built: dict[tuple[str, int], Path]
                                                     ) -> None:
    from fmpy import read_model_description

    from armcosim.gateway.errors import BackendInitError
    from armcosim.models.fmu_build import ensure_fmu
    from armcosim.models.fmu_variables import robot_hash
    from armcosim.models.robot import load_robot_spec

    other = load_robot_spec("example_rrr")  # the same arm type as puma560, another robot
    arm = ensure_fmu(other, fmi_version=3)
    hashes = {v.name: v.start for v in read_model_description(str(arm)).modelVariables}
    assert float(hashes["robot_hash"]) == float(robot_hash(other))
    assert robot_hash(other) != robot_hash(load_robot_spec("puma560"))
    cfg = load_run_config(CONFIGS / "demo_pid.toml")
    for fmi in (3, 2):
        with pytest.raises(BackendInitError) as info:
            run_loop(built["pid", fmi], ensure_fmu(other, fmi_version=fmi), n_steps=10,
                     step=1e-3, arm_start=arm_start(cfg))
        text = str(info.value)
        assert "built for robot 'puma560'" in text and "robot 'example_rrr'" in text, text
    # its own robot's arm is accepted (the check ran: the hash was connected)
    res = run_loop(built["pid", 3], ensure_fmu(cfg.robot, fmi_version=3), n_steps=10,
                   step=1e-3, arm_start=arm_start(cfg))
    assert res.q.shape == (10, 6)


def test_container_and_fmpy_ssp_refuse_the_arm_of_another_robot(
        built: dict[tuple[str, int], Path], tmp_path: Path) -> None:
    """The container refuses when it leaves initialisation mode; FMPy's SSP master, which
    passes values only after each step, at the first step that has the arm's hash."""
    from fmpy import simulate_fmu

    from armcosim.gateway.fmu_loop.container import build_container_fmu
    from armcosim.gateway.fmu_loop.ssp import simulate_with_fmpy, write_ssp
    from armcosim.models.fmu_build import ensure_fmu
    from armcosim.models.robot import load_robot_spec

    other = load_robot_spec("example_rrr")
    cfg = load_run_config(CONFIGS / "demo_pid.toml")
    plan = plan_controller(cfg)
    fmu = build_container_fmu(plan, built["pid", 3], ensure_fmu(other, fmi_version=3),
                              tmp_path / "wrong_loop.fmu", arm_start=arm_start(cfg))
    messages: list[str] = []

    def log(env: object, status: int, category: bytes, message: bytes) -> None:
        messages.append(message.decode())

    # the container exchanges its connections in initialisation mode too
    with pytest.raises(Exception, match="fmi3ExitInitializationMode"):
        simulate_fmu(str(fmu), stop_time=0.01, step_size=1e-3, logger=log)
    said = " ".join(messages)
    assert "built for robot 'puma560'" in said and "robot 'example_rrr'" in said, said
    ssp = write_ssp(plan, built["pid", 2], ensure_fmu(other, fmi_version=2),
                    tmp_path / "wrong.ssp")
    # FMPy's SSP master logs through its process-wide FMI 2 logger proxy, which any
    # earlier FMPy call with its own logger re-targets: only the refusal is checked here
    with pytest.raises(Exception, match="fmi2DoStep"):
        simulate_with_fmpy(ssp, stop_time=0.01)
