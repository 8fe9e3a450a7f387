"""Global sensitivity analysis of campaigns (SALib) against analytic indices.

The Ishigami function ``f = sin x1 + 7 sin² x2 + 0.1 x3⁴ sin x1`` on [-π, π]³ is the
standard benchmark with known Sobol indices (Ishigami & Homma 1990; Saltelli et al.,
*Global Sensitivity Analysis: The Primer*, 2008, §4.6): with a = 7, b = 0.1,
V = a²/8 + b π⁴/5 + b² π⁸/18 + 1/2, V1 = (1 + b π⁴/5)²/2, V2 = a²/8,
V13 = b² π⁸ (1/18 − 1/50). The campaign machinery (SWEEP.toml parsing, the Saltelli
design, run expansion, the executor, the journal, the rows, the analysis and its files)
runs with a tiny built-in test model in place of the arm, so that the check does not
depend on our dynamics.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from armcosim.gateway.campaign import RunRecord, RunSpec, executor, run_campaign
from armcosim.gateway.campaign.runner import nan_metrics
from armcosim.gateway.errors import ConfigError
from tests.gateway.test_campaign_config import make, short_sweep

A, B = 7.0, 0.1
X = ("plant.a[1]", "plant.a[2]", "plant.d[4]")  # three inputs the test model reads


def _analytic() -> tuple[list[float], list[float]]:
    pi = math.pi
    v1 = 0.5 * (1 + B * pi**4 / 5) ** 2
    v2 = A**2 / 8
    v13 = B**2 * pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return [v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v]


def ishigami_model(spec: RunSpec, cache: Any = None) -> RunRecord:
    """The test model: no arm, metrics straight from the run's inputs."""
    x1, x2, x3 = (float(spec.inputs[k]) for k in X)
    metrics = nan_metrics()
    metrics["max_error"] = math.sin(x1) + A * math.sin(x2) ** 2 + B * x3**4 * math.sin(x1)
    metrics["rms_error"] = x2 * x2  # depends on x2 alone: S1 = ST = (1, 0 …)
    metrics["steps"] = 100.0  # the same in every run: not analysed
    return RunRecord(run_id=spec.run_id, index=spec.index, name=spec.name,
                     status="completed", reason="", metrics=metrics, duration=0.0,
                     worker="local", host="test", pid=0, started="")


def _sweep(method: str, n: int, **analysis: Any) -> dict[str, Any]:
    return short_sweep(
        sampling={"method": method, "n": n, "seed": 2024},
        parameters={k: {"low": -math.pi, "high": math.pi} for k in X},
        criteria={}, analysis={"sensitivity": "sobol" if method == "saltelli" else "morris",
                               **analysis},
        output={"junit": False, "html": False})


def test_sobol_indices_of_the_ishigami_function_match_the_analytic_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(executor, "execute", ishigami_model)
    campaign = make(_sweep("saltelli", 1024), tmp_path)
    assert len(campaign.runs) == 1024 * 5
    summary = run_campaign(campaign, serial=True, resume=False)
    assert summary.sensitivity == tmp_path / "out" / "sensitivity.json"
    text = summary.sensitivity.read_text()
    result = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in strict JSON"))
    assert result["method"] == "sobol" and result["parameters"] == list(X)
    s1, st = _analytic()
    got = result["metrics"]["max_error"]
    for i in range(3):
        assert abs(got["S1"][i] - s1[i]) <= got["S1_conf"][i], ("S1", i, got, s1)
        assert abs(got["ST"][i] - st[i]) <= got["ST_conf"][i], ("ST", i, got, st)
        assert 0 < got["S1_conf"][i] < 0.1 and 0 < got["ST_conf"][i] < 0.1  # informative
    # x2² depends on x2 alone; x1 and x3 are within their interval of zero
    only = result["metrics"]["rms_error"]
    assert abs(only["S1"][1] - 1.0) <= max(only["S1_conf"][1], 1e-9)
    for i in (0, 2):
        assert abs(only["S1"][i]) <= only["S1_conf"][i] + 1e-12
        assert abs(only["ST"][i]) <= only["ST_conf"][i] + 1e-12
    assert result["skipped"]["steps"] == "constant over the campaign"
    assert "not finite" in result["skipped"]["torque_ratio"]


def test_the_report_shows_a_table_and_a_bar_chart_of_the_indices(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(executor, "execute", ishigami_model)
    data = _sweep("saltelli", 32)
    data["output"]["html"] = True
    summary = run_campaign(make(data, tmp_path), serial=True, resume=False)
    assert summary.sensitivity is not None and summary.html is not None
    got = json.loads(summary.sensitivity.read_text())["metrics"]["max_error"]
    page = summary.html.read_text()
    assert "Sensitivity (Sobol indices)" in page and "sensitivity indices per input" in page
    for i in range(3):
        assert f"{got['S1'][i]:.3f} ± {got['S1_conf'][i]:.3f}" in page
        assert f"{got['ST'][i]:.3f} ± {got['ST_conf'][i]:.3f}" in page
    assert "<code>steps</code> (constant over the campaign)" in page
    campaign = make(data, tmp_path)
    assert campaign.discrepancy is not None
    assert f"centred discrepancy {campaign.discrepancy:.3g}" in page


def linear_model(spec: RunSpec, cache: Any = None) -> RunRecord:
    """A second test model: 3 x1 + x3 (x2 does not matter) and x2² (x2 alone does)."""
    rec = ishigami_model(spec)
    x1, x2, x3 = (float(spec.inputs[k]) for k in X)
    rec.metrics["max_error"] = 3.0 * x1 + x3
    rec.metrics["rms_error"] = x2 * x2
    return rec


def test_morris_elementary_effects_match_the_analytic_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # (Ishigami itself is a known trap for Morris: its standard step moves x by π,
    # and sin²(x + π) = sin² x, so x2 shows no effect at all.)
    monkeypatch.setattr(executor, "execute", linear_model)
    data = _sweep("morris", 40, resamples=200)
    data["output"]["html"] = True
    summary = run_campaign(make(data, tmp_path), serial=True, resume=False)
    assert summary.sensitivity is not None
    result = json.loads(summary.sensitivity.read_text())
    # x = 2π u − π, u = (g (L − 1) + 0.5) / L on the grid g = 0 … 1: dx/dg = 2π (L − 1) / L
    dx = 2 * math.pi * 3 / 4
    lin = result["metrics"]["max_error"]
    assert lin["mu_star"] == pytest.approx([3 * dx, 0.0, dx], abs=1e-9)
    assert lin["sigma"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)  # linear: no spread
    assert [abs(m) for m in lin["mu"]] == pytest.approx(lin["mu_star"], abs=1e-9)
    sq = result["metrics"]["rms_error"]
    assert sq["mu_star"][0] == sq["mu_star"][2] == 0.0
    # x2² on the centres ±3π/4, ±π/4, a step of two levels (Δ = L / (2 (L − 1))):
    # |(π/4)² − (3π/4)²| / (2/3) from either side
    assert sq["mu_star"][1] == pytest.approx(abs((math.pi / 4) ** 2 - (3 * math.pi / 4) ** 2)
                                             / (2 / 3), rel=1e-9)
    assert "Morris elementary effects" in (tmp_path / "out" / "report.html").read_text()


def test_an_analysis_must_match_its_design() -> None:
    with pytest.raises(ConfigError) as info:
        make(_sweep("saltelli", 8) | {"sampling": {"method": "lhs", "n": 8, "seed": 1}})
    text = str(info.value)
    assert "analysis.sensitivity = 'sobol'" in text and "sampling.method = 'lhs'" in text
    assert "need sampling.method = 'saltelli'" in text


def test_the_sweep_command_refuses_a_mismatch_with_exit_2(tmp_path: Path) -> None:
    import subprocess
    import sys

    cfg = tmp_path / "bad.toml"
    cfg.write_text('base = "demo_computed_torque"\n[sampling]\nmethod = "grid"\n'
                   '[parameters]\n"controller.kp" = [100.0, 200.0]\n'
                   '[analysis]\nsensitivity = "sobol"\n')
    proc = subprocess.run([sys.executable, "-m", "armcosim.gateway", "sweep", "--config",
                           str(cfg), "--serial"], capture_output=True, text=True, timeout=120,
                          check=False)
    assert proc.returncode == 2, proc.stderr
    assert "analysis.sensitivity = 'sobol' with sampling.method = 'grid'" in proc.stderr
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("base", ["demo_computed_torque", "demo_pid"])
def test_payload_and_friction_indices_on_puma560(base: str, tmp_path: Path) -> None:
    """A small Saltelli campaign on the arm (sim backend): payload, friction, a dummy.

    ``limits.tracking_error_max`` only arms the supervisor, far above any error these
    runs reach: no metric can depend on it, so its indices must be zero within their
    intervals; the payload must matter to the torque of the joints that carry it.
    """
    data = short_sweep(
        base=base, sampling={"method": "saltelli", "n": 16, "seed": 3},
        parameters={
            "plant.m[6]": {"low": 0.0, "high": 3.0},                   # payload, kg
            "plant.B[2]": {"low": 0.5, "high": 1.5, "apply": "scale"},  # viscous friction
            "plant.Tc_pos[3]": {"low": 0.5, "high": 1.5, "apply": "scale"},  # Coulomb
            "limits.tracking_error_max": {"low": 0.5, "high": 1.0},    # rad, never reached
        },
        criteria={"max_error": 1.0}, analysis={"sensitivity": "sobol"},
        output={"junit": False, "html": True})
    summary = run_campaign(make(data, tmp_path), serial=True, resume=False)
    assert [r["status"] for r in summary.rows] == ["completed"] * 16 * 6
    assert summary.sensitivity is not None and summary.html is not None
    result = json.loads(summary.sensitivity.read_text())
    shown = ("max_error", "rms_error", "max_torque", "energy")
    for metric in shown:
        entry = result["metrics"][metric]
        dummy = result["parameters"].index("limits.tracking_error_max")
        assert abs(entry["S1"][dummy]) <= entry["S1_conf"][dummy] + 1e-12, metric
        assert abs(entry["ST"][dummy]) <= entry["ST_conf"][dummy] + 1e-12, metric
    payload = result["metrics"]["max_torque[2]"]  # the shoulder lifts the payload
    assert payload["ST"][0] > payload["ST_conf"][0] and payload["S1"][0] > payload["S1_conf"][0]
    page = summary.html.read_text()
    for metric in shown:
        assert f"<code>{metric}</code></td><td class='l'>plant.m[6]</td>" in page
