"""SWEEP.toml: validation that names the key, the three samplers, run expansion and hashes."""

from __future__ import annotations

import copy
import math
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.campaign import Campaign, parse_campaign
from armcosim.gateway.campaign.sampling import parse_parameter, unit_points
from armcosim.gateway.errors import ConfigError
from armcosim.models.params import joint_index, robot_params
from armcosim.models.robot import load_robot_spec
from tests.gateway.cliutil import assert_refused, cli, toml_text

ZERO = [0.0] * 6
TARGET = [0.05, -0.05, 0.05, 0.1, -0.1, 0.1]


def short_sweep(**changes: Any) -> dict[str, Any]:
    """A campaign of short sim runs (0.3 s simulated at 500 Hz) on the demo's base."""
    data: dict[str, Any] = {
        "name": "short",
        "base": "demo_computed_torque",
        "unset": ["backend_options.fmi"],
        "override": {
            "backend": "sim", "settle": 0.1,
            "rates": {"servo_hz": 500.0, "path_hz": 100.0},
            "trajectory": {"points": [ZERO, TARGET], "durations": [0.2]},
        },
        "sampling": {"method": "monte_carlo", "n": 6, "seed": 11},
        "parameters": {
            "plant.m[6]": {"low": 0.0, "high": 3.0},
            "plant.B[2]": {"dist": "normal", "mean": 1.0, "std": 0.1, "low": 0.7,
                           "high": 1.3, "apply": "scale"},
            "controller.kd": {"low": 20.0, "high": 60.0},
        },
        "criteria": {"max_error": 3e-3, "settling_time": {"max": 0.1}},
    }
    for key, value in changes.items():
        if value is None:
            data.pop(key, None)
        else:
            data[key] = value
    return data


def make(data: dict[str, Any], tmp_path: Path | None = None, **kw: Any) -> Campaign:
    out = (tmp_path or Path("build/test_campaign")) / "out"
    return parse_campaign(copy.deepcopy(data), output_dir=out, **kw)


# ------------------------------------------------------------------ validation


@pytest.mark.parametrize(("change", "names"), [
    ({"parameters": {"plant.mass[6]": {"low": 0, "high": 1}}}, 'parameters."plant.mass[6]"'),
    ({"parameters": {"plant.m[7]": {"low": 0, "high": 1}}}, "joints count from 1"),
    ({"parameters": {"plant.m[0]": {"low": 0, "high": 1}}}, 'parameters."plant.m[0]"'),
    ({"parameters": {"controller.kpp": {"low": 0, "high": 1}}}, "controller.kpp"),
    ({"parameters": {"gains.kp": {"low": 0, "high": 1}}}, 'parameters."gains.kp"'),
    ({"parameters": {"output.dir": {"values": ["a"]}}}, 'parameters."output.dir"'),
    ({"parameters": {"plant.m[6]": {"low": 2.0, "high": 1.0}}}, "an empty range"),
    ({"parameters": {"plant.m[6]": {"low": -1.0, "high": 1.0}}}, "must be >= 0"),
    ({"parameters": {"plant.m[6]": {"dist": "normal", "mean": 1.0, "std": 0.5}}},
     "must be >= 0"),  # an unbounded normal can draw a negative mass
    ({"parameters": {"plant.Tc_neg[1]": {"low": -0.1, "high": 0.2}}}, "must be <= 0"),
    ({"parameters": {"controller.kp": {"dist": "normal", "mean": 0.0, "std": 1.0,
                                       "low": 50.0, "high": 60.0}}}, "impossible range"),
    ({"parameters": {"plant.m[6]": {"dist": "normal", "mean": 1.0, "std": -1.0, "low": 0.0}}},
     'parameters."plant.m[6]".std'),
    ({"parameters": {"plant.m[6]": {"dist": "gamma", "low": 0, "high": 1}}},
     'parameters."plant.m[6]".dist'),
    ({"parameters": {"plant.m[6]": {"low": 0, "high": 1, "mean": 0.5}}},
     'parameters."plant.m[6]".mean'),
    ({"parameters": {"plant.m[6]": {"values": []}}}, 'parameters."plant.m[6]".values'),
    ({"parameters": {"plant.m[6]": {"values": [1.0, 1.0]}}}, "listed twice"),
    ({"parameters": {"controller.kd": {"low": 10.0, "high": 20.0},
                     "controller.kd[2]": {"low": 10.0, "high": 20.0}}}, "overlaps"),
    ({"parameters": {"plant.B[2]": {"low": -2.0, "high": 2.0, "apply": "scale"}}},
     "must be >= 0"),
    ({"criteria": {"max_eror": 1e-3}}, "criteria.max_eror"),
    ({"criteria": {"max_error[7]": 1e-3}}, "joint 7"),
    ({"criteria": {"settling_time[2]": 1.0}}, "not a per-joint metric"),
    ({"criteria": {"max_error": {"below": 1.0}}}, "criteria.max_error.below"),
    ({"criteria": {"max_error": "small"}}, "criteria.max_error"),
    ({"sampling": {"method": "latin", "n": 4, "seed": 1}}, "sampling.method"),
    ({"sampling": {"method": "sobol", "n": 6, "seed": 1}}, "such as 4 or 8"),
    ({"sampling": {"method": "saltelli", "n": 12, "seed": 1}}, "needs a power of two"),
    ({"sampling": {"method": "monte_carlo", "n": 4, "seed": 1, "optimization": "random-cd"}},
     "sampling.optimization: method = 'monte_carlo'"),
    ({"sampling": {"method": "sobol", "n": 4, "seed": 1, "optimization": "random-cd"}},
     "only lhs does"),
    ({"sampling": {"method": "lhs", "n": 4, "seed": 1, "optimization": "lloyd!"}},
     "sampling.optimization = 'lloyd!'"),
    ({"sampling": {"method": "morris", "n": 4, "seed": 1, "levels": 3}}, "sampling.levels"),
    ({"sampling": {"method": "lhs", "n": 4, "seed": 1, "levels": 4}}, "sampling.levels"),
    ({"analysis": {"sensitivity": "sobol"}, "sampling": {"method": "grid"}},
     "analysis.sensitivity = 'sobol' with sampling.method = 'grid'"),
    ({"analysis": {"sensitivity": "morris"}}, "need sampling.method = 'morris'"),
    ({"analysis": {"sensitivity": "fast"}}, "analysis.sensitivity = 'fast'"),
    ({"analysis": {"sensitivity": "sobol"}, "sampling": {"method": "saltelli", "n": 4, "seed": 1},
      "parameters": {"backend": ["sim", "fmu"]}}, "takes values that are not numbers"),
    ({"analysis": {"sensitivity": "sobol", "conf_level": 1.5},
      "sampling": {"method": "saltelli", "n": 4, "seed": 1}}, "analysis.conf_level"),
    ({"parameters": {"plant.m[6]": {"dist": "lognormal", "median": 1.0}}},
     'parameters."plant.m[6]".sigma: missing'),
    ({"parameters": {"plant.m[6]": {"dist": "beta", "alpha": 0.0, "beta": 2.0, "low": 0.0,
                                    "high": 1.0}}}, 'parameters."plant.m[6]".alpha = 0.0'),
    ({"parameters": {"plant.Tc_neg[1]": {"dist": "lognormal", "median": 1.0, "sigma": 0.1}}},
     "must be <= 0"),
    ({"execution": {"run_timeout": 0}}, "execution.run_timeout = 0"),
    ({"sampling": {"method": "lhs", "n": 0, "seed": 1}}, "sampling.n"),
    ({"sampling": {"method": "lhs", "n": 4}}, "sampling.seed"),
    ({"sampling": {"method": "grid", "n": 4}}, "sampling.n"),
    ({"sampling": {"method": "monte_carlo", "n": 4, "seed": 1, "draws": 2}}, "sampling.draws"),
    ({"execution": {"workers": 0}}, "execution.workers"),
    ({"execution": {"scheduler": "10.0.0.1:8786"}}, "execution.scheduler"),
    ({"metrics": {"settling_band": 0.0}}, "metrics.settling_band"),
    ({"output": {"junit": "yes"}}, "output.junit"),
    ({"colour": "blue"}, "colour = (unknown key)"),
    ({"base": "no_such_config"}, "base = 'no_such_config'"),
    ({"unset": ["limits.nothing"]}, "unset[1]"),
    ({"parameters": {"backend": ["sim", "nonesuch"]}, "sampling": {"method": "grid"}},
     "backend = 'nonesuch'"),
])
def test_invalid_campaigns_name_the_key(change: dict[str, Any], names: str) -> None:
    with pytest.raises(ConfigError) as info:
        make(short_sweep(**change))
    assert names in str(info.value)


def test_grid_refuses_a_distribution() -> None:
    data = short_sweep(sampling={"method": "grid"})
    with pytest.raises(ConfigError, match=r'parameters."plant.m\[6\]".*without steps'):
        make(data)
    data["parameters"]["plant.m[6]"]["steps"] = 3
    with pytest.raises(ConfigError, match=r'parameters."plant.B\[2\]".*grid.*normal'):
        make(data)


def test_every_problem_of_a_sweep_file_is_reported_at_once(tmp_path: Path) -> None:
    data = short_sweep(name="bad name", controller_model="exact",
                       sampling={"method": "monte_carlo", "n": 0, "seed": 11},
                       metrics={"settling_band": -1.0},
                       execution={"workers": 0, "chunk": "big"},
                       output={"html": "yes"})
    data["parameters"]["controller.kpp"] = {"low": 0.0, "high": 1.0}
    data["parameters"]["plant.m[9]"] = {"low": 0.0, "high": 1.0}
    expected = ["name = 'bad name'", "controller_model = 'exact'", "sampling.n = 0",
                'parameters."controller.kpp"', 'parameters."plant.m[9]"',
                "metrics.settling_band = -1.0", "execution.workers = 0",
                "output.html = 'yes'"]
    with pytest.raises(ConfigError) as info:
        make(data)
    text = str(info.value)
    assert f"{len(expected)} problems" in text, text
    lines = text.splitlines()[1:]
    assert len(lines) == len(expected), text
    for fragment, line in zip(expected, lines, strict=True):
        assert fragment in line, (fragment, line)
    # the same through the command: exit 2, one block, no traceback
    path = tmp_path / "SWEEP.toml"
    path.write_text(toml_text(data))
    res = cli("sweep", "--config", str(path), "--serial")
    assert_refused(res, f"{len(expected)} problems", *expected)


@pytest.mark.parametrize(("key", "fragment"), [
    ("controller.kd[0]", "index [0] in 'controller.kd[0]': indices count from 1"),
    ("controller.kd[7]", "index [7] is outside the base value"),
    ("trajectory.points[3][1]", "index [3] is outside the base value"),
])
def test_sweep_keys_count_from_1_like_joints(key: str, fragment: str) -> None:
    data = short_sweep(sampling={"method": "grid"}, parameters={key: {"values": [1.0]}})
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        make(data)


def test_every_run_is_validated_before_anything_runs() -> None:
    # kd can only be >= 0, but a whole path that leaves the joint range is caught per run
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "trajectory.points[2][2]": {"values": [-0.5, -3.0]}})
    with pytest.raises(ConfigError) as info:
        make(data)
    text = str(info.value)
    assert "run short-0001" in text and "trajectory.points[2][2] = -3.0" in text
    assert "expected within joint 2's limits" in text


def test_base_errors_name_the_key_after_override() -> None:
    data = short_sweep(override={"controller": {"kp": -1.0}, "backend": "sim"})
    with pytest.raises(ConfigError, match=r"base \(after override and unset\).*controller\.kp"):
        make(data)


# ------------------------------------------------------------------ samplers


def test_grid_is_the_cartesian_product_in_order() -> None:
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "plant.m[6]": {"low": 0.0, "high": 2.0, "steps": 3},
        "controller.kp": [100.0, 400.0],
    })
    c = make(data)
    got = [(r.inputs["plant.m[6]"], r.inputs["controller.kp"]) for r in c.runs]
    assert got == [(0.0, 100.0), (0.0, 400.0), (1.0, 100.0), (1.0, 400.0), (2.0, 100.0),
                   (2.0, 400.0)]
    assert [r.plant["m[6]"] for r in c.runs] == [0.0, 0.0, 1.0, 1.0, 2.0, 2.0]
    assert [r.config.gains.kp for r in c.runs][1] == (400.0,) * 6


def _strata_filled(u: np.ndarray) -> bool:
    n = u.shape[0]
    return all(sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))
               for j in range(u.shape[1]))


@pytest.mark.parametrize("optimization", [None, "random-cd"])
def test_latin_hypercube_has_one_point_per_stratum(optimization: str | None) -> None:
    u = unit_points("lhs", 50, 3, seed=5, optimization=optimization)
    assert _strata_filled(u)
    assert not np.array_equal(u, unit_points("lhs", 50, 3, seed=6, optimization=optimization))
    assert np.array_equal(u, unit_points("lhs", 50, 3, seed=5, optimization=optimization))


def _centred_discrepancy(u: np.ndarray) -> float:
    """Hickernell's centred L2 discrepancy, squared (Fang et al. 2006, eq. 2.8), by hand."""
    n, d = u.shape
    z = np.abs(u - 0.5)
    one = np.prod(1 + 0.5 * z - 0.5 * z * z, axis=1).sum()
    pair = np.prod(1 + 0.5 * z[:, None, :] + 0.5 * z[None, :, :]
                   - 0.5 * np.abs(u[:, None, :] - u[None, :, :]), axis=2).sum()
    return float((13 / 12) ** d - 2 / n * one + pair / n**2)


def test_optimised_lhs_and_sobol_have_a_lower_discrepancy_than_monte_carlo() -> None:
    cd = {m: _centred_discrepancy(unit_points(m, 64, 4, seed=3))
          for m in ("monte_carlo", "lhs", "sobol", "halton")}
    cd["lhs-cd"] = _centred_discrepancy(unit_points("lhs", 64, 4, seed=3,
                                                    optimization="random-cd"))
    assert cd["lhs-cd"] < cd["lhs"] < cd["monte_carlo"]
    assert cd["sobol"] < cd["monte_carlo"] and cd["halton"] < cd["monte_carlo"]


def test_campaign_reports_the_centred_discrepancy_of_its_design() -> None:
    for sampling in ({"method": "lhs", "n": 16, "seed": 2, "optimization": "random-cd"},
                     {"method": "sobol", "n": 16, "seed": 2}):
        c = make(short_sweep(sampling=sampling))
        got = c.describe()["sampling"]
        assert got["discrepancy"] == pytest.approx(_centred_discrepancy(c.design.u), rel=1e-9)
        assert got["method"] == sampling["method"] and got["n"] == 16
    grid = make(short_sweep(sampling={"method": "grid"}, parameters={
        "plant.m[6]": {"low": 0.0, "high": 2.0, "steps": 3}, "controller.kp": [100.0, 400.0]}))
    # a grid's points are its cells' centres
    assert sorted(set(grid.design.u[:, 0].tolist())) == pytest.approx([1 / 6, 0.5, 5 / 6])
    assert grid.describe()["sampling"]["discrepancy"] == pytest.approx(
        _centred_discrepancy(grid.design.u), rel=1e-9)


def test_a_sobol_design_is_balanced_in_every_coordinate() -> None:
    u = unit_points("sobol", 32, 5, seed=8)
    assert _strata_filled(u)  # a (t, m, s)-net: each 1-D projection fills every 1/32
    assert not np.array_equal(u, unit_points("sobol", 32, 5, seed=9))  # scrambled by seed


@pytest.mark.parametrize("method", ["sobol", "halton", "monte_carlo"])
def test_extending_a_campaign_keeps_its_first_points(method: str) -> None:
    a = make(short_sweep(sampling={"method": method, "n": 8, "seed": 3}))
    b = make(short_sweep(sampling={"method": method, "n": 16, "seed": 3}))
    assert [r.inputs for r in a.runs] == [r.inputs for r in b.runs[:8]]
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs[:8]]


def test_saltelli_and_morris_designs_have_their_run_counts() -> None:
    d = 3  # short_sweep's parameters
    s = make(short_sweep(sampling={"method": "saltelli", "n": 8, "seed": 1}))
    assert len(s.runs) == 8 * (d + 2)
    # rows A, AB_1 … AB_d, B: AB_j is A with column j from B
    u = s.design.u.reshape(8, d + 2, d)
    for j in range(d):
        same = np.delete(np.arange(d), j)
        assert np.array_equal(u[:, 1 + j, same], u[:, 0, same])
        assert np.array_equal(u[:, 1 + j, j], u[:, d + 1, j])
    assert s.describe()["sampling"] | {"discrepancy": 0} == {
        "method": "saltelli", "n": 8, "runs": 40, "seed": 1, "discrepancy": 0,
        "discrepancy_kind": "centred L2 (scipy.stats.qmc)"}
    m = make(short_sweep(sampling={"method": "morris", "n": 5, "seed": 1, "levels": 4}))
    assert len(m.runs) == 5 * (d + 1)
    mu = m.design.u.reshape(5, d + 1, d)
    assert set(np.round(mu.ravel() * 8).astype(int).tolist()) <= {1, 3, 5, 7}  # centres
    steps = np.abs(np.diff(mu, axis=1))  # each step of a trajectory moves one input
    assert ((steps > 1e-12).sum(axis=2) == 1).all()


def test_monte_carlo_is_seeded_and_extends_without_changing_earlier_runs() -> None:
    a = make(short_sweep(sampling={"method": "monte_carlo", "n": 5, "seed": 3}))
    b = make(short_sweep(sampling={"method": "monte_carlo", "n": 8, "seed": 3}))
    c = make(short_sweep(sampling={"method": "monte_carlo", "n": 5, "seed": 4}))
    assert [r.inputs for r in a.runs] == [r.inputs for r in b.runs[:5]]
    assert [r.run_id for r in a.runs] == [r.run_id for r in b.runs[:5]]
    assert [r.inputs for r in a.runs] != [r.inputs for r in c.runs]


def test_truncated_normal_stays_in_bounds_with_the_right_spread() -> None:
    p = parse_parameter("x", {"dist": "normal", "mean": 0.0, "std": 1.0, "low": -1.0,
                              "high": 2.0})
    x = np.array(p.from_unit(unit_points("monte_carlo", 20000, 1, seed=1)[:, 0]))
    assert x.min() >= -1.0 and x.max() <= 2.0
    # mean of N(0,1) truncated to [-1, 2]: (φ(-1) - φ(2)) / (Φ(2) - Φ(-1))
    phi = [math.exp(-v * v / 2) / math.sqrt(2 * math.pi) for v in (-1.0, 2.0)]
    cdf = [0.5 * (1 + math.erf(v / math.sqrt(2))) for v in (-1.0, 2.0)]
    assert x.mean() == pytest.approx((phi[0] - phi[1]) / (cdf[1] - cdf[0]), abs=0.02)


@pytest.mark.parametrize(("raw", "lo", "hi"), [
    ({"dist": "triangular", "low": 1.0, "mode": 1.5, "high": 3.0}, 1.0, 3.0),
    ({"dist": "loguniform", "low": 1e-3, "high": 1.0}, 1e-3, 1.0),
    ({"dist": "beta", "alpha": 2.0, "beta": 5.0, "low": 1.0, "high": 3.0}, 1.0, 3.0),
    ({"dist": "lognormal", "median": 2.0, "sigma": 0.3}, 0.0, math.inf),
    ({"values": [3, 7, 9]}, 3, 9),
])
def test_other_distributions_stay_in_their_support(raw: dict[str, Any], lo: float,
                                                   hi: float) -> None:
    p = parse_parameter("x", raw)
    x = np.array(p.from_unit(unit_points("lhs", 300, 1, seed=2)[:, 0]), dtype=float)
    assert x.min() >= lo and x.max() <= hi and len(set(x.tolist())) >= 3
    assert p.support() == (lo, hi)


def test_distributions_have_their_analytic_moments() -> None:
    u = unit_points("sobol", 1 << 14, 1, seed=4)[:, 0]
    beta = np.array(parse_parameter("x", {"dist": "beta", "alpha": 2.0, "beta": 5.0,
                                          "low": 1.0, "high": 3.0}).from_unit(u))
    assert beta.mean() == pytest.approx(1.0 + 2.0 * 2 / 7, abs=1e-3)  # low + w·a/(a+b)
    var = 4.0 * (2 * 5) / (7**2 * 8)  # w²·ab/((a+b)²(a+b+1))
    assert beta.var() == pytest.approx(var, rel=1e-2)
    logn = np.array(parse_parameter("x", {"dist": "lognormal", "median": 2.0,
                                          "sigma": 0.3}).from_unit(u))
    assert np.median(logn) == pytest.approx(2.0, rel=1e-3)
    assert np.log(logn).std() == pytest.approx(0.3, rel=1e-2)
    assert logn.mean() == pytest.approx(2.0 * math.exp(0.3**2 / 2), rel=1e-3)
    logu = np.array(parse_parameter("x", {"dist": "loguniform", "low": 1e-3,
                                          "high": 1.0}).from_unit(u))
    assert logu.mean() == pytest.approx((1.0 - 1e-3) / math.log(1e3), rel=1e-3)
    norm = np.array(parse_parameter("x", {"dist": "normal", "mean": 1.0,
                                          "std": 0.2}).from_unit(u))
    assert norm.mean() == pytest.approx(1.0, abs=1e-3)
    assert norm.std() == pytest.approx(0.2, rel=1e-2)


def test_old_monte_carlo_sweeps_draw_the_same_values_to_round_off() -> None:
    """The inverse CDFs of before (written out here) and scipy's ppf agree."""
    from statistics import NormalDist

    u = np.random.Generator(np.random.PCG64(11)).random((100, 5))
    c = make(short_sweep(sampling={"method": "monte_carlo", "n": 100, "seed": 11},
                         parameters={
                             "plant.m[6]": {"low": 0.0, "high": 3.0},
                             "controller.kd": {"dist": "triangular", "low": 20.0, "mode": 30.0,
                                               "high": 60.0},
                             "controller.kp": {"dist": "loguniform", "low": 50.0,
                                               "high": 500.0},
                             "plant.B[3]": {"dist": "normal", "mean": 1.0, "std": 0.1,
                                            "low": 0.8, "high": 1.3},
                             "settle": [0.1, 0.2, 0.3]}))
    nd = NormalDist(1.0, 0.1)  # truncated normal: the inverse CDF between the bounds' CDFs
    pa, pb = nd.cdf(0.8), nd.cdf(1.3)
    trunc = [nd.inv_cdf(pa + v * (pb - pa)) for v in u[:, 3]]
    values = [[0.1, 0.2, 0.3][int(v * 3)] for v in u[:, 4]]
    uniform = 3.0 * u[:, 0]
    a, m, b = 20.0, 30.0, 60.0
    f = (m - a) / (b - a)
    tri = np.where(u[:, 1] < f, a + np.sqrt(u[:, 1] * (b - a) * (m - a)),
                   b - np.sqrt((1 - u[:, 1]) * (b - a) * (b - m)))
    logu = np.exp(math.log(50.0) + u[:, 2] * math.log(10.0))
    got = np.array([[r.inputs[k] for k in ("plant.m[6]", "controller.kd", "controller.kp",
                                            "plant.B[3]", "settle")] for r in c.runs])
    np.testing.assert_allclose(got, np.column_stack([uniform, tri, logu, trunc, values]),
                               rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ expansion


def test_apply_add_and_scale_use_the_nominal_value() -> None:
    spec = load_robot_spec("puma560")
    p0 = robot_params(spec)
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "plant.a[2]": {"values": [1e-4], "apply": "add"},
        "plant.B[1]": {"values": [2.0], "apply": "scale"},
        "controller.kd[3]": {"values": [0.5], "apply": "scale"},
    })
    (run,) = make(data).runs
    assert run.plant["a[2]"] == p0[joint_index(2, "a")] + 1e-4
    assert run.plant["B[1]"] == 2.0 * p0[joint_index(1, "B")]
    assert run.config.gains.kd == (40.0, 40.0, 20.0, 40.0, 40.0, 40.0)  # base kd = 40


def test_whole_values_and_nested_tables_are_parameters() -> None:
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "trajectory": {"points": {"values": [[ZERO, TARGET], [ZERO, ZERO]]}},
        "limits": {"torque_reaction": ["clip", "stop"]},
    })
    c = make(data)
    assert len(c.runs) == 4
    assert c.runs[2].config.points[1] == (0.0,) * 6
    assert c.runs[1].config.limits.torque_reaction == "stop"


def test_run_ids_hash_the_inputs() -> None:
    a = make(short_sweep())
    b = make(short_sweep(name="renamed"))
    c = make(short_sweep(criteria={"max_error": 1.0}))
    d = make(short_sweep(metrics={"settling_band": 2e-3}))
    ids = [r.run_id for r in a.runs]
    assert len(set(ids)) == len(ids)
    assert ids == [r.run_id for r in b.runs] == [r.run_id for r in c.runs]  # not inputs
    assert set(ids).isdisjoint(r.run_id for r in d.runs)  # the metric definition is


def test_runs_of_one_robot_share_its_spec_and_pickle_small() -> None:
    c = make(short_sweep())  # kd varies: each run's configuration is parsed on its own
    assert len({id(r.config) for r in c.runs}) == len(c.runs)
    assert all(r.config.robot is c.runs[0].config.robot for r in c.runs)
    assert c.runs[0].config.robot == load_robot_spec(c.runs[0].run["robot"])
    # a Dask task of several runs carries the robot once
    one, six = len(pickle.dumps(c.runs[:1])), len(pickle.dumps(c.runs))
    robot = len(pickle.dumps(c.runs[0].config.robot))
    assert six < 6 * one - 4 * robot
    back = pickle.loads(pickle.dumps(c.runs))
    assert [r.config for r in back] == [r.config for r in c.runs]


def test_repeated_discrete_draws_are_distinct_runs() -> None:
    data = short_sweep(sampling={"method": "monte_carlo", "n": 12, "seed": 1},
                       parameters={"controller.kp": [100.0, 400.0]})
    c = make(data)
    assert len({r.run_id for r in c.runs}) == 12
    assert len({r.inputs["controller.kp"] for r in c.runs}) == 2


def test_base_by_path_and_inline(tmp_path: Path) -> None:
    import tomllib

    from armcosim.gateway.campaign.spec import CONFIGS_DIR

    text = (CONFIGS_DIR / "demo_computed_torque.toml").read_text()
    (tmp_path / "base.toml").write_text(text)
    by_name = make(short_sweep())
    by_path = parse_campaign(copy.deepcopy(short_sweep(base="base.toml")), directory=tmp_path)
    inline = make(short_sweep(base=tomllib.loads(text)))
    assert [r.run_id for r in by_name.runs] == [r.run_id for r in by_path.runs] \
        == [r.run_id for r in inline.runs]


def test_a_backend_without_reset_is_refused_before_anything_runs(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from armcosim.gateway import backends

    monkeypatch.setitem(backends.BACKENDS, "noreset",
                        ("armcosim.gateway.backends.base", "ArmBackend"))
    monkeypatch.setitem(backends.BACKEND_OPTIONS, "noreset", {"h_internal": "a step, s"})
    data = short_sweep(sampling={"method": "grid"}, parameters={"backend": ["sim", "noreset"]})
    with pytest.raises(ConfigError, match="backend = 'noreset': it cannot be reset"):
        make(data)


def test_the_documented_example_is_a_valid_campaign() -> None:
    import textwrap
    import tomllib

    from armcosim.gateway.campaign import spec

    doc = spec.__doc__ or ""
    text = doc.split("Example::\n\n", 1)[1].split("\n\nVaried keys", 1)[0]
    data = tomllib.loads(textwrap.dedent(text))
    c = make(data)
    assert c.method == "lhs" and len(c.runs) == 200 and c.workers == 2
    assert {p.key for p in c.parameters} == {"plant.m[6]", "plant.a[2]", "controller.kp"}
    assert [str(x) for x in c.criteria] == ["max_error <= 0.001", "max_torque[2] <= 150",
                                            "settling_time <= 0.3"]
    a2 = [r.plant["a[2]"] for r in c.runs]
    nominal = load_robot_spec("puma560").joints[1].a
    assert max(abs(x - nominal) for x in a2) <= 3e-4 and len(set(a2)) == 200
