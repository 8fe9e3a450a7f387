"""A campaign's files (Parquet, JUnit XML, HTML) and the ``armcosim sweep`` command."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from armcosim.gateway.backends.sim import SimBackend
from armcosim.gateway.campaign import CampaignSummary, metric_columns, run_campaign
from armcosim.gateway.campaign.results import Journal
from armcosim.gateway.cli import main
from armcosim.gateway.errors import BackendInitError
from tests.gateway.cliutil import toml_text
from tests.gateway.test_campaign_config import make, short_sweep

SCHEMA = Path(__file__).resolve().parent.parent / "data" / "junit.xsd"
REPO = Path(__file__).resolve().parent.parent.parent

# 3 payloads x 2 option tables: half the runs cannot open their backend (an error),
# the others pass or break max_error
MIXED = {
    "plant.m[6]": [0.0, 1.5, 3.0],
    "backend_options": [{"h_internal": 1e-3}, {"h_internal": 1e-3, "bogus": True}],
}


class FailingSim(SimBackend):
    """The sim backend, which fails to open when asked to (an error no parse can foresee:
    a misspelt option is refused before the campaign starts)."""

    def __init__(self, spec: Any, *, bogus: bool = False, **options: Any) -> None:
        if bogus:
            raise BackendInitError("bogus: this backend cannot open (as asked)")
        super().__init__(spec, **options)


@pytest.fixture(scope="module")
def failing_sim() -> Iterator[None]:
    """``failing-sim`` registered (for this module's tests only)."""
    from armcosim.gateway import backends

    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(backends.BACKENDS, "failing-sim", (__name__, "FailingSim"))
        mp.setitem(backends.BACKEND_OPTIONS, "failing-sim",
                   backends.BACKEND_OPTIONS["sim"] | {"bogus": "true: fail to open"})
        yield


def mixed_sweep(**changes: Any) -> dict[str, Any]:
    data = short_sweep(sampling={"method": "grid"}, parameters=MIXED, **changes)
    data["override"]["backend"] = "failing-sim"
    return data


@pytest.fixture(scope="module")
def mixed(tmp_path_factory: pytest.TempPathFactory, failing_sim: None) -> CampaignSummary:
    out = tmp_path_factory.mktemp("mixed")
    campaign = make(mixed_sweep(output={"timeseries": True}), out)
    return run_campaign(campaign, serial=True, resume=False)


def test_dataset_has_one_row_per_run_with_inputs_metrics_and_verdict(
        mixed: CampaignSummary) -> None:
    table = pq.read_table(mixed.dataset)
    rows = table.to_pylist()
    assert [r["index"] for r in rows] == list(range(6)) and len({r["run_id"] for r in rows}) == 6
    for col in ("input.plant.m[6]", "input.backend_options", "status", "verdict", "message",
                "duration", "worker", "host", "pid", *metric_columns()):
        assert col in table.column_names
    assert [r["verdict"] for r in rows[1::2]] == ["error"] * 3
    assert all("bogus" in r["reason"] for r in rows[1::2])
    good = rows[0::2]
    assert [r["verdict"] for r in good] == ["pass", "fail", "fail"]
    assert good[0]["max_error"] < good[1]["max_error"] < good[2]["max_error"]  # payload
    assert "max_error = " in good[2]["message"] and "> 0.003" in good[2]["message"]
    assert json.loads(table.schema.metadata[b"armcosim"])["method"] == "grid"
    assert (mixed.passed, mixed.failed, mixed.errors) == (1, 2, 3)


def test_time_series_are_kept_per_run(mixed: CampaignSummary) -> None:
    rows = pq.read_table(mixed.dataset).to_pylist()
    for r in rows:
        if r["verdict"] == "error":
            assert r["timeseries"] is None
            continue
        ts = pq.read_table(mixed.output_dir / r["timeseries"])
        assert ts.num_rows == r["steps"] and "e_6" in ts.column_names
        assert max(abs(x) for x in ts.column("e_2").to_pylist()) == r["max_error[2]"]


def test_junit_passes_the_schema_and_names_metric_value_and_bound(
        mixed: CampaignSummary) -> None:
    import xmlschema

    assert mixed.junit is not None
    schema = xmlschema.XMLSchema(str(SCHEMA))
    schema.validate(str(mixed.junit))
    suite = ET.parse(mixed.junit).getroot().find("testsuite")
    assert suite is not None
    cases = suite.findall("testcase")
    assert len(cases) == 6 and len({c.get("name") for c in cases}) == 6
    assert suite.get("tests") == "6" and suite.get("failures") == "2" \
        and suite.get("errors") == "3"
    failures = [c.find("failure") for c in cases if c.find("failure") is not None]
    for f in failures:
        assert f is not None
        assert re.search(r"max_error = [0-9.e-]+ > 0\.003 \(rad or m; required max_error <= "
                         r"0\.003\)", f.get("message", ""))
    errors = [c.find("error") for c in cases if c.find("error") is not None]
    assert len(errors) == 3 and all(e is not None and "bogus" in (e.get("message") or "")
                                    for e in errors)
    assert "plant.m[6]=1.5" in (cases[2].get("name") or "")


def test_the_schema_check_is_not_vacuous(mixed: CampaignSummary, tmp_path: Path) -> None:
    import xmlschema

    assert mixed.junit is not None
    schema = xmlschema.XMLSchema(str(SCHEMA))
    text = mixed.junit.read_text()
    broken = [text.replace('<testcase name="', '<testcase label="', 1),
              text.replace('tests="6"', 'tests="six"', 1),
              text.replace("<properties>", "<property-list>", 1).replace(
                  "</properties>", "</property-list>", 1),
              re.sub(r'time="[0-9.]+"', 'time="-1"', text, count=1)]
    for i, bad in enumerate(broken):
        assert bad != text
        path = tmp_path / f"bad{i}.xml"
        path.write_text(bad)
        assert not schema.is_valid(str(path)), i


def test_html_summary_is_self_contained(mixed: CampaignSummary) -> None:
    assert mixed.html is not None
    page = mixed.html.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", page)
    assert "<script" not in page and "<link" not in page
    assert page.count('src="data:image/png;base64,') == 2  # max_error, settling_time
    assert re.search(r"<td class='l pass'>pass</td><td>1</td>", page)
    assert re.search(r"<td class='l error'>error</td><td>3</td>", page)
    worst = page[page.index("Worst runs"):]
    names = re.findall(r"<td class='l'>(short-\d+)</td>", worst)
    assert names[:3] == ["short-0001", "short-0003", "short-0005"]  # the errors first
    assert names[3:5] == ["short-0004", "short-0002"]  # then by how far they miss


def test_changed_criteria_give_new_verdicts_without_rerunning(mixed: CampaignSummary) -> None:
    campaign = make(mixed_sweep(criteria={"max_error": 1.0}), mixed.output_dir.parent)
    summary = run_campaign(campaign, serial=True)
    assert summary.executed == 0 and summary.skipped == 6
    assert (summary.passed, summary.failed, summary.errors) == (3, 0, 3)


# ------------------------------------------------------------------ the command


def _sweep_file(tmp_path: Path, *, reports: bool = True, **changes: Any) -> Path:
    data = short_sweep(**changes)
    data["output"] = {"dir": str(tmp_path / "out"), "html": reports, "junit": reports}
    text = toml_text(data)
    path = tmp_path / "SWEEP.toml"
    path.write_text(text)
    assert tomllib.loads(text)["sampling"] == data["sampling"]
    return path


def test_sweep_command_json_and_exit_codes(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = _sweep_file(tmp_path, sampling={"method": "monte_carlo", "n": 6, "seed": 11})
    assert main(["sweep", "--config", str(path), "--serial", "--json", "--no-progress"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["total"] == 6 and summary["executed"] == 6
    assert 0 < summary["passed"] < 6 and summary["workers"] == ["local"]
    assert summary["n_workers"] == 1 and summary["lost_workers"] == []
    assert summary["retried_runs"] == summary["timeouts"] == 0
    assert main(["sweep", "--config", str(path), "--serial", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["skipped"] == 6
    assert main(["sweep", "--config", str(path), "--serial", "--no-progress"]) == 1
    assert " on 1 worker(s)): " in capsys.readouterr().out
    sens = _sweep_file(tmp_path, sampling={"method": "saltelli", "n": 4, "seed": 2},
                       analysis={"sensitivity": "sobol"})
    assert main(["sweep", "--config", str(sens), "--serial", "--fresh", "--no-progress"]) == 1
    assert f"sensitivity: {tmp_path / 'out' / 'sensitivity.json'}" in capsys.readouterr().out
    bad = _sweep_file(tmp_path, criteria={"max_eror": 1.0})
    assert main(["sweep", "--config", str(bad), "--serial"]) == 2
    assert "criteria.max_eror: unknown metric" in capsys.readouterr().err
    assert main(["sweep", "--config", str(path), "--scheduler", "10.1.2.3"]) == 2
    assert "--scheduler" in capsys.readouterr().err


def test_ctrl_c_stops_the_command_and_the_rerun_finishes_the_rest(tmp_path: Path) -> None:
    n = 20
    path = _sweep_file(tmp_path, reports=False,
                       sampling={"method": "monte_carlo", "n": n, "seed": 5})
    journal = tmp_path / "out" / "journal.jsonl"
    cmd = [sys.executable, "-m", "armcosim.gateway.cli", "sweep", "--config", str(path),
           "--serial", "--json"]
    env = os.environ | {"PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len(journal.read_text().splitlines()) >= 5:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err.decode()
    assert b"run the same command to resume" in err
    first = [json.loads(line)["run_id"] for line in journal.read_text().splitlines()]
    assert 5 <= len(first) < n
    done = subprocess.run(cmd, capture_output=True, env=env, timeout=120, check=False)
    summary = json.loads(done.stdout)
    assert summary["skipped"] == len(first) and summary["executed"] == n - len(first)
    ids = [json.loads(line)["run_id"] for line in journal.read_text().splitlines()]
    assert len(ids) == len(set(ids)) == n  # nothing ran twice
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(n))
    assert all(r["status"] == "completed" for r in rows)  # the interrupted run was not kept


def test_journal_writes_a_batch_as_strict_json_lines_and_reads_it_back(tmp_path: Path) -> None:
    journal = Journal(tmp_path / "journal.jsonl")
    entries: list[dict[str, Any]] = [{"run_id": f"r{i}", "status": "completed",
                "metrics": {"max_error": 1e-3 * (i + 1), "settling_time": math.inf,
                            "energy": math.nan}} for i in range(3)]
    journal.append(*entries)
    journal.append({"run_id": "r3", "status": "error", "metrics": {"max_error": -math.inf}})
    journal.close()
    lines = (tmp_path / "journal.jsonl").read_text().splitlines()
    assert len(lines) == 4  # one line per entry

    def refuse(name: str) -> None:
        raise ValueError(name)

    parsed = [json.loads(line, parse_constant=refuse) for line in lines]  # strict JSON
    assert parsed[0]["metrics"] == {"max_error": 1e-3, "settling_time": None, "energy": None}
    assert parsed[3]["metrics"] == {"max_error": None}
    assert entries[0]["metrics"]["settling_time"] == math.inf  # the caller's data unchanged
    back = journal.load()
    assert list(back) == ["r0", "r1", "r2", "r3"]
    assert back["r2"]["metrics"]["max_error"] == 3e-3  # floats round-trip exactly
    assert math.isnan(back["r1"]["metrics"]["settling_time"])
