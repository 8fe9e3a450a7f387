"""SWEEP.toml: validation that names the key, the three samplers, run expansion and hashes."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.campaign import Campaign, parse_campaign
from armcosim.gateway.campaign.sampling import parse_parameter, unit_points
from armcosim.gateway.errors import ConfigError
from armcosim.models.params import joint_index, robot_params
from armcosim.models.robot import load_robot_spec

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
    ({"sampling": {"method": "sobol", "n": 4, "seed": 1}}, "sampling.method"),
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


def test_every_run_is_validated_before_anything_runs() -> None:
    # kd can only be >= 0, but a whole path that leaves the joint range is caught per run
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "trajectory.points[1][1]": {"values": [-0.5, -3.0]}})
    with pytest.raises(ConfigError) as info:
        make(data)
    text = str(info.value)
    assert "run short-0001" in text and "trajectory.points[1][1] = -3.0" in text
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


def test_latin_hypercube_has_one_point_per_stratum() -> None:
    u = unit_points("lhs", 50, 3, seed=5)
    for j in range(3):
        strata = np.floor(u[:, j] * 50).astype(int)
        assert sorted(strata) == list(range(50))
    assert not np.array_equal(u, unit_points("lhs", 50, 3, seed=6))
    assert np.array_equal(u, unit_points("lhs", 50, 3, seed=5))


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
    ({"values": [3, 7, 9]}, 3, 9),
])
def test_other_distributions_stay_in_their_support(raw: dict[str, Any], lo: float,
                                                   hi: float) -> None:
    p = parse_parameter("x", raw)
    x = np.array(p.from_unit(unit_points("lhs", 300, 1, seed=2)[:, 0]), dtype=float)
    assert x.min() >= lo and x.max() <= hi and len(set(x.tolist())) >= 3


# ------------------------------------------------------------------ expansion


def test_apply_add_and_scale_use_the_nominal_value() -> None:
    spec = load_robot_spec("puma560")
    p0 = robot_params(spec)
    data = short_sweep(sampling={"method": "grid"}, parameters={
        "plant.a[2]": {"values": [1e-4], "apply": "add"},
        "plant.B[1]": {"values": [2.0], "apply": "scale"},
        "controller.kd[2]": {"values": [0.5], "apply": "scale"},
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
