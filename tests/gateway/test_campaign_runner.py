"""One campaign run: backend reset, reuse, where the parameters go, metrics, failures."""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.backends.sim import SimBackend
from armcosim.gateway.campaign import WorkerCache, compute_metrics, execute
from armcosim.gateway.campaign.executor import GUIDED_FACTOR, MAX_CHUNK, chunk_sizes
from armcosim.gateway.campaign.metrics import Criterion, reproducible_columns, verdict
from armcosim.gateway.campaign.spec import RunSpec
from armcosim.gateway.errors import ConfigError
from armcosim.gateway.experiment import run_experiment
from armcosim.models.robot import RobotSpec, load_robot_spec
from tests.gateway.test_campaign_config import make, short_sweep

PERIOD = 2e-3


def _with_joint6(spec: RobotSpec, **values: Any) -> RobotSpec:
    joints = list(spec.joints)
    joints[5] = replace(joints[5], **values)
    return replace(spec, joints=tuple(joints))


def _drive(be: SimBackend, steps: int = 60) -> np.ndarray:
    out = []
    be.enable()
    for k in range(steps):
        be.write_torque(np.array([5.0, -20.0, 8.0, 0.5, -0.4, 0.3 * math.sin(0.1 * k)]))
        be.advance()
        s = be.read_state()
        out.append(np.concatenate([s.q, s.qd, s.qdd, [s.t]]))
    return np.array(out)


def test_sim_reset_runs_exactly_like_a_new_backend() -> None:
    spec = load_robot_spec("puma560")
    q0 = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
    be = SimBackend(spec, period=PERIOD, q0=q0)
    first = _drive(be)
    be.reset(q0=q0, parameters={"m[6]": 2.5, "I_zz[6]": 0.01})
    heavy = _drive(be)
    fresh = _drive(SimBackend(_with_joint6(spec, m=2.5, I=(*spec.joints[5].I[:2], 0.01,
                                                             *spec.joints[5].I[3:])),
                              period=PERIOD, q0=q0))
    assert np.array_equal(heavy, fresh)
    assert not np.allclose(heavy, first)  # the payload changed the motion
    be.reset(q0=q0)  # back to the robot file's values
    assert np.array_equal(_drive(be), first)
    with pytest.raises(ConfigError, match=r"parameters\.mass\[6\]"):
        be.reset(parameters={"mass[6]": 1.0})


def _spec(**changes: Any) -> RunSpec:
    data = short_sweep(sampling={"method": "grid"}, **changes)
    return make(data).runs[0]


def test_reused_backend_reproduces_fresh_runs_bit_for_bit() -> None:
    campaign = make(short_sweep(sampling={"method": "monte_carlo", "n": 5, "seed": 2}))
    cache = WorkerCache()
    try:
        reused = [execute(r, cache) for r in campaign.runs]
    finally:
        cache.close()
    fresh = [execute(r) for r in campaign.runs]
    assert cache.opened == 1 and [r.reused for r in reused] == [False] + [True] * 4
    assert all(r.status == "completed" for r in reused)
    for a, b in zip(reused, fresh, strict=True):
        assert {k: a.metrics[k] for k in reproducible_columns()} == \
            {k: b.metrics[k] for k in reproducible_columns()}
    assert len({r.metrics["max_error"] for r in reused}) == 5  # the inputs matter


def test_plant_parameters_reach_the_plant_and_the_controller_only_if_asked(
        tmp_path: Path) -> None:
    heavy = {"plant.m[6]": [3.0]}
    base = _spec(parameters={})
    nominal = _spec(parameters=heavy)
    informed = _spec(parameters=heavy, controller_model="plant")
    ours = {name: execute(s).metrics for name, s in
            (("base", base), ("nominal", nominal), ("informed", informed))}
    # run_experiment's sim backend gives the controller the plant's own model
    ref_base = run_experiment(base.config, progress=False, output_dir=tmp_path / "a").result
    cfg = replace(informed.config, robot=_with_joint6(informed.config.robot, m=3.0))
    ref_informed = run_experiment(cfg, progress=False, output_dir=tmp_path / "b").result
    for name, ref in (("base", ref_base), ("informed", ref_informed)):
        got = ours[name]
        assert [got[f"max_error[{j}]"] for j in range(1, 7)] == ref.max_error
        assert [got[f"rms_error[{j}]"] for j in range(1, 7)] == ref.rms_error
        assert [got[f"max_torque[{j}]"] for j in range(1, 7)] == ref.max_torque
        assert got["steps"] == ref.steps
    # an unmodelled payload is tracked worse than a modelled one
    assert ours["nominal"]["max_error"] > 2 * ours["informed"]["max_error"]
    assert ours["nominal"]["max_error"] > 2 * ours["base"]["max_error"]


def test_a_diverging_run_fails_and_the_next_run_starts_clean() -> None:
    nothing = {"plant.m[6]": [0.0], "plant.Jm[6]": [0.0], "plant.I_xx[6]": [0.0],
               "plant.I_yy[6]": [0.0], "plant.I_zz[6]": [0.0]}  # joint 6 has no inertia
    bad, good = _spec(parameters=nothing), _spec(parameters={})
    cache = WorkerCache()
    try:
        r_bad = execute(bad, cache)
        r_good = execute(good, cache)
    finally:
        cache.close()
    assert r_bad.status == "failed" and r_bad.reason  # diverged: the loop names why
    assert r_bad.metrics["steps"] < 5 and math.isnan(r_bad.metrics["settling_time"])
    v, messages = verdict(r_bad.status, r_bad.reason, r_bad.metrics, ())
    assert v == "fail" and messages == [f"run failed: {r_bad.reason}"]
    assert cache.opened == 2 and not r_good.reused  # the failed backend was not reused
    assert r_good.metrics["max_error"] == execute(good).metrics["max_error"]


def test_a_run_that_cannot_be_set_up_is_an_error_record(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # What the sweep file can show is refused before any run (gateway.checks); what only
    # opening the backend finds (a drive that does not answer) ends that run as an error.
    from armcosim.gateway.campaign import runner
    from armcosim.gateway.errors import BackendInitError

    def unreachable(cfg: Any) -> Any:
        raise BackendInitError("node 3: no boot-up within 2 s (is the drive bogus?)")

    monkeypatch.setattr(runner, "open_backend", unreachable)
    rec = execute(_spec(parameters={}), WorkerCache())
    assert rec.status == "error" and "bogus" in rec.reason
    assert "Traceback" in rec.error and math.isnan(rec.metrics["max_error"])
    assert verdict(rec.status, rec.reason, rec.metrics, ())[0] == "error"


def test_the_loop_does_not_shut_the_cached_backend() -> None:
    cache = WorkerCache()
    execute(_spec(parameters={}), cache)
    (be,) = cache.backends.values()
    assert not be.is_shutdown
    cache.close()
    assert be.is_shutdown


# ------------------------------------------------------------------ metrics


def _metrics(e: np.ndarray, *, completed: bool = True, t_end: float = 0.4,
             tau: np.ndarray | None = None, sat: np.ndarray | None = None,
             qd: np.ndarray | None = None) -> dict[str, float]:
    n = e.shape[0]
    t = np.asarray(np.arange(n) * 0.1, dtype=np.float64)
    return compute_metrics(t=t, e=e, tau=np.zeros((n, 6)) if tau is None else tau,
                           qd=np.zeros((n, 6)) if qd is None else qd,
                           saturated=np.zeros(n, int) if sat is None else sat,
                           tau_max=(10.0,) * 6, t_end=t_end, completed=completed, dt=0.1,
                           wall_time=0.5, settling_band=1e-3)


def _errors(joint2: list[float]) -> np.ndarray:
    e = np.zeros((len(joint2), 6))
    e[:, 1] = joint2
    return e


def test_tracking_and_torque_metrics() -> None:
    e = _errors([0.0, 3e-3, -4e-3, 0.0, 0.0, 1e-4])
    tau = np.zeros((6, 6))
    tau[:, 4] = [1.0, -7.5, 2.0, 0.0, 0.0, 0.0]
    m = _metrics(e, tau=tau, sat=np.array([0, 16, 0, 0, 0, 0]))
    assert m["max_error"] == m["max_error[2]"] == 4e-3 and m["max_error[1]"] == 0.0
    assert m["rms_error[2]"] == pytest.approx(math.sqrt((9e-6 + 16e-6 + 1e-8) / 6))
    assert m["final_error"] == 1e-4
    assert m["max_torque"] == m["max_torque[5]"] == 7.5 and m["torque_ratio"] == 0.75
    assert m["saturation"] == pytest.approx(1 / 6)
    assert m["steps"] == 6 and m["sim_time"] == pytest.approx(0.6)
    assert m["real_time_factor"] == pytest.approx(1.2)


def test_energy_is_the_work_of_the_drives() -> None:
    tau, qd = np.zeros((6, 6)), np.zeros((6, 6))
    tau[:, 0] = [2.0, 2.0, 2.0, -2.0, -2.0, 0.0]  # N·m
    qd[:, 0] = [0.5, 0.5, -0.5, -0.5, 0.5, 9.0]   # rad/s: power 1, 1, -1, 1, -1, 0 W
    tau[:, 1] = [1.0] * 6
    qd[:, 1] = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]     # 1 W all along
    m = _metrics(_errors([0.0] * 6), tau=tau, qd=qd)
    assert m["energy[1]"] == pytest.approx(5 * 1.0 * 0.1)  # braking work counts too
    assert m["energy[2]"] == pytest.approx(6 * 0.1) and m["energy[3]"] == 0.0
    # the arm: |total power| 2, 2, 0, 2, 0, 1 W over 0.1 s steps
    assert m["energy"] == pytest.approx((2 + 2 + 0 + 2 + 0 + 1) * 0.1)


@pytest.mark.parametrize(("joint2", "kwargs", "expected"), [
    ([5e-3, 5e-3, 0.0, 0.0, 0.0, 0.0, 0.0], {}, 0.0),            # in the band at t_end
    ([0.0] * 5 + [2e-3, 0.0, 0.0, 0.0], {}, 0.2),                 # leaves at 0.5, back at 0.6
    ([0.0] * 7 + [2e-3], {}, math.inf),                           # outside at the end
    ([0.0] * 8, {"completed": False}, math.nan),                  # stopped run
    ([0.0] * 3, {}, math.nan),                                    # ended before the path
])
def test_settling_time(joint2: list[float], kwargs: dict[str, Any], expected: float) -> None:
    got = _metrics(_errors(joint2), **kwargs)["settling_time"]
    if math.isnan(expected):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(expected)


def test_criteria_messages_name_metric_value_and_bound() -> None:
    m = {"max_error": 2e-3, "settling_time": math.nan, "real_time_factor": 3.0}
    crit = (Criterion("max_error", "<=", 1e-3), Criterion("settling_time", "<=", 0.2),
            Criterion("real_time_factor", ">=", 5.0))
    v, messages = verdict("completed", "", m, crit)
    assert v == "fail" and len(messages) == 3
    assert messages[0].startswith("max_error = 0.002 > 0.001")
    assert "settling_time = nan" in messages[1]
    assert messages[2].startswith("real_time_factor = 3 < 5")
    assert verdict("completed", "", {"max_error": 1e-3}, crit[:1]) == ("pass", [])
    v, messages = verdict("stopped", "tracking error", {"max_error": 0.0}, crit[:1])
    assert v == "fail" and "stopped by the supervisor: tracking error" in messages[0]


# ------------------------------------------------------------------ fmu


def test_fmu_reset_runs_exactly_like_a_new_instance() -> None:
    from armcosim.gateway.backends.fmu import FmuBackend

    spec = load_robot_spec("puma560")
    q0 = np.array([0.1, -0.2, 0.3, 0.0, 0.2, -0.1])
    with FmuBackend(spec, period=PERIOD, q0=q0) as be:
        first = _drive(be)  # type: ignore[arg-type]
        be.reset(q0=q0, parameters={"m[6]": 2.5})
        heavy = _drive(be)  # type: ignore[arg-type]
        be.reset(q0=q0)
        again = _drive(be)  # type: ignore[arg-type]
    with FmuBackend(spec, period=PERIOD, q0=q0, parameters={"m[6]": 2.5}) as fresh:
        assert np.array_equal(heavy, _drive(fresh))  # type: ignore[arg-type]
    assert np.array_equal(again, first) and not np.allclose(heavy, first)


def test_fmu_campaign_runs_match_the_sim_backend_within_integration_noise() -> None:
    data = short_sweep(sampling={"method": "grid"},
                       parameters={"plant.m[6]": [0.5, 2.0]})
    sim = [execute(r, WorkerCache()) for r in make(data).runs]
    data = copy.deepcopy(data)
    data["override"]["backend"] = "fmu"
    data["unset"] = []
    cache = WorkerCache()
    try:
        fmu = [execute(r, cache) for r in make(data).runs]
    finally:
        cache.close()
    assert [r.status for r in fmu] == ["completed"] * 2, [r.reason for r in fmu]
    assert fmu[1].reused
    for a, b in zip(sim, fmu, strict=True):
        assert b.metrics["max_error"] == pytest.approx(a.metrics["max_error"], rel=1e-6)


def test_varying_the_robot_takes_each_robots_nominal_and_backend() -> None:
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "robot": ["puma560", "example_rrr"], "plant.m[6]": {"values": [2.0], "apply": "scale"}})
    runs = make(data).runs
    for run in runs:
        assert run.plant["m[6]"] == 2.0 * load_robot_spec(run.inputs["robot"]).joints[5].m
    assert runs[0].backend_key != runs[1].backend_key
    cache = WorkerCache()
    try:
        recs = [execute(r, cache) for r in runs]
    finally:
        cache.close()
    assert [r.status for r in recs] == ["completed"] * 2 and cache.opened == 2
    assert len(cache.arms) == 2  # one controller model per robot


def test_a_run_that_does_not_end_in_time_ends_as_timeout(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json
    import time

    from armcosim.gateway.campaign import run_campaign
    from armcosim.gateway.campaign.runner import (
        TIMEOUT_BASE_S,
        TIMEOUT_PER_SIM_S,
        run_timeout,
        sim_time,
    )
    from armcosim.gateway.experiment import make_path

    # a plant that takes at least 1 ms per step: 20 s simulated at 500 Hz need >= 10 s
    advance = SimBackend.advance

    def slow(self: SimBackend) -> None:
        time.sleep(1e-3)
        advance(self)

    monkeypatch.setattr(SimBackend, "advance", slow)
    data = short_sweep(sampling={"method": "grid"}, parameters={"duration": [20.0, 0.3]},
                       execution={"run_timeout": 1.5}, output={"html": True, "junit": True})
    campaign = make(data, tmp_path)
    summary = run_campaign(campaign, serial=True, resume=False)
    slow_run, quick = summary.rows
    assert slow_run["status"] == "timeout" and slow_run["verdict"] == "fail"
    assert "run timed out: the run took more than 1.5 s of wall-clock time" in \
        slow_run["message"]
    assert 1.5 <= slow_run["duration"] < 5.0 and slow_run["steps"] <= 1500
    assert quick["status"] == "completed"  # the next run starts clean
    assert summary.timeouts == 1
    assert json.loads((tmp_path / "out" / "campaign.json").read_text())["execution"][
        "timeouts"] == 1
    junit = (tmp_path / "out" / "junit.xml").read_text()
    assert 'type="timeout"' in junit
    assert "1 run(s) timed out" in (tmp_path / "out" / "report.html").read_text()
    # a resumed campaign keeps the result: a timeout is a finished run
    again = run_campaign(make(data, tmp_path), serial=True)
    assert again.executed == 0 and again.timeouts == 1
    # without execution.run_timeout the limit follows the simulated time
    auto = make(short_sweep(), tmp_path).runs[0]
    assert auto.run_timeout is None
    assert run_timeout(auto, 0.3) == TIMEOUT_BASE_S + TIMEOUT_PER_SIM_S * 0.3
    # the simulated time without making the path is the path's (0.2 s + 0.1 s settle)
    assert sim_time(auto.config) == pytest.approx(sim_time(auto.config, make_path(auto.config)))
    assert sim_time(auto.config) == pytest.approx(0.3)
    assert sim_time(campaign.runs[0].config) == 20.0  # a fixed duration


@pytest.mark.parametrize(("n", "threads"), [(1, 1), (3, 2), (40, 2), (100, 1), (100, 2),
                                            (1000, 8), (5000, 4)])
def test_guided_chunks_cover_every_run_large_first_single_runs_last(n: int,
                                                                     threads: int) -> None:
    sizes = chunk_sizes(n, threads)
    assert sum(sizes) == n and all(1 <= s <= MAX_CHUNK for s in sizes)
    assert sizes == sorted(sizes, reverse=True)  # the scheduler hands them out in order
    # each takes its share of what is left: no thread waits at the end for a long task
    left = n
    for s in sizes:
        assert s == min(MAX_CHUNK, max(1, math.ceil(left / (GUIDED_FACTOR * threads))))
        left -= s
    assert sizes[-1] == 1


def test_guided_chunks_make_fewer_tasks_for_a_small_campaign() -> None:
    # bench.sweep's 100 runs: 25 tasks of 4 under the former 16 tasks per thread
    assert chunk_sizes(100, 2) == [25, 19, 14, 11, 8, 6, 5, 3, 3, 2, 1, 1, 1, 1]


def test_a_fixed_chunk_size_is_kept() -> None:
    assert chunk_sizes(10, 2, chunk=4) == [4, 4, 2]
    assert chunk_sizes(3, 2, chunk=8) == [3]
    assert chunk_sizes(5, 2, chunk=1) == [1] * 5
