"""The run report: real runs on the sim backend, rendered, checked as HTML and in Chromium."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from armcosim.gateway.backends.sim import SimBackend
from armcosim.gateway.cli import main
from armcosim.gateway.control import Gains, Servo, ServoConfig
from armcosim.gateway.errors import GatewayError
from armcosim.gateway.loop import ControlLoop
from armcosim.gateway.record import Recorder, RunDirectoryError, read_run
from armcosim.gateway.report import (
    arm_points,
    load_run,
    render_report,
    settling_time,
)
from armcosim.gateway.supervisor import Event, Limits, Supervisor
from armcosim.gateway.trajectory import MultiSegmentPath
from armcosim.models.arm import load_robot
from armcosim.models.robot import load_robot_spec
from tests.gateway.browser import chromium_path, open_page
from tests.reference import numpy_ref

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts"
POINTS = np.array([[0, 0, 0, 0, 0, 0], [0.2, -0.2, 0.2, 0.4, -0.3, 0.5],
                   [0, 0, 0, 0, 0, 0]], float)
CT = Gains(kp=(400.0,) * 6, ki=(0.0,) * 6, kd=(40.0,) * 6)
PID = Gains(kp=(3000.0,) * 6, ki=(3000.0,) * 6, kd=(100.0,) * 6)
WRIST_WEAK = 0.3  # N·m: the PID run's wrist limit, low enough to clip


def _record(directory: Path, *, robot: str, law: str, gains: Gains, fmt: str,
            points: np.ndarray = POINTS, durations: tuple[float, ...] = (0.4, 0.4),
            settle: float = 0.2, **limit_overrides: Any) -> Path:
    """Run one short trajectory on the sim backend and write it like the experiment runner."""
    spec = load_robot_spec(robot)
    path = MultiSegmentPath(points, durations=list(durations), degree=5).sample(100.0)
    be = SimBackend(spec, period=1e-3, q0=points[0])
    limits = Limits.from_robot(spec, **limit_overrides)
    servo = Servo(be.arm, ServoConfig(law=law, gains=gains, dt=1e-3, tau_max=limits.tau_max))
    loop = ControlLoop(be, servo, path, Supervisor(limits), settle=settle)
    r = loop.run()
    meta = {
        "name": directory.name, "robot": spec.name, "robot_path": spec.path, "backend": "sim",
        "controller": law, "servo_hz": 1000.0, "path_hz": 100.0,
        "tau_max": list(limits.tau_max),
        "gains": {"kp": gains.kp, "ki": gains.ki, "kd": gains.kd, "kff": gains.kff},
        "backend_options": {}, "points": points.tolist(), "config": "test_report.py",
        "status": r.status, "reason": r.reason, "real_time_factor": r.real_time_factor,
        "missed_cycles": r.missed_cycles, "steps": r.steps,
    }
    loop.recorder.write(directory, fmt=fmt, events=loop.supervisor.events, meta=meta)
    return directory


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Computed torque (parquet) and PID + gravity with a weak wrist (csv), 1 s each."""
    root = tmp_path_factory.mktemp("runs")
    spec = load_robot_spec("puma560")
    weak = tuple(j.tau_max for j in spec.joints[:3]) + (WRIST_WEAK,) * 3
    return {
        "ct": _record(root / "computed_torque", robot="puma560", law="computed_torque",
                      gains=CT, fmt="parquet"),
        "pid": _record(root / "pid", robot="puma560", law="pid_gravity", gains=PID, fmt="csv",
                       tau_max=weak),
    }


@pytest.fixture(scope="module")
def report(runs: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "report.html"
    assert render_report([runs["ct"], runs["pid"]], out, title="CT vs PID") == out
    return out


class _Cells(HTMLParser):
    """Numeric cells of the report: (table class, run, key, joint) -> (data-value, text)."""

    def __init__(self) -> None:
        super().__init__()
        self.cells: dict[tuple[str, str, str, int], tuple[str | None, str]] = {}
        self.sections: list[str] = []
        self._table: tuple[str, str] = ("", "")
        self._section_run = ""
        self._cell: tuple[tuple[str, str, str, int], str | None] | None = None
        self._text: list[str] = []
        self.tags: list[tuple[str, dict[str, str | None]]] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "section":
            self.sections.append(a.get("id") or "")
            self._section_run = a.get("data-run") or ""
        elif tag == "table":
            self._table = (a.get("class") or "", a.get("data-run") or self._section_run)
        elif tag == "td" and a.get("data-key") and a.get("data-joint"):
            run = a.get("data-run") or self._table[1]
            key = (self._table[0], run, a["data-key"] or "", int(a["data-joint"] or 0))
            self._cell, self._text = (key, a.get("data-value")), []

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._text.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None:
            key, value = self._cell
            self.cells[key] = (value, "".join(self._text).strip())
            self._cell = None


def _parse(path: Path) -> _Cells:
    p = _Cells()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def _shown(text: str) -> float:
    """The number a cell shows (typographic minus sign allowed)."""
    m = re.match(r"[−-]?[0-9.]+(e[−-]?\d+)?", text)
    assert m, text
    return float(m.group(0).replace("−", "-"))


def _independent(directory: Path) -> dict[str, np.ndarray]:
    """The summary numbers recomputed from the recorded columns, without the renderer."""
    cols, _, meta = read_run(directory)
    t = np.asarray(cols["t"], float)
    e = np.column_stack([cols[f"e_{j}"] for j in range(1, 7)])
    tau = np.column_stack([cols[f"tau_{j}"] for j in range(1, 7)])
    q_ref = np.column_stack([cols[f"q_ref_{j}"] for j in range(1, 7)])
    qd_ref = np.column_stack([cols[f"qd_ref_{j}"] for j in range(1, 7)])
    sat = np.asarray(cols["saturated"]).astype(int)
    limit = np.array([float(x) for x in meta["tau_max"]])
    # path end: walk back from the last sample while the reference is at rest there
    k = len(t) - 1
    while k > 0 and np.all(np.abs(q_ref[k - 1] - q_ref[-1]) <= 1e-9) \
            and np.all(np.abs(qd_ref[k - 1]) <= 1e-9):
        k -= 1
    t_end = t[k]
    settle = np.full(6, np.nan)
    for j in range(6):
        band = max(0.02 * (q_ref[:, j].max() - q_ref[:, j].min()), 1e-3)
        last_out = None
        for i in range(len(t) - 1, -1, -1):
            if abs(e[i, j]) > band:
                last_out = i
                break
        if last_out == len(t) - 1:
            settle[j] = np.inf  # not settled
        elif last_out is None or t[last_out] < t_end:
            settle[j] = 0.0
        else:
            settle[j] = t[last_out + 1] - t_end
    return {
        "rms_error": np.sqrt(np.mean(e**2, axis=0)),
        "max_error": np.max(np.abs(e), axis=0),
        "max_tau": np.max(np.abs(tau), axis=0),
        "tau_max": limit,
        "tau_percent": 100 * np.max(np.abs(tau), axis=0) / limit,
        "clipped_time": np.array([np.count_nonzero(sat >> j & 1) * 1e-3 for j in range(6)]),
        "settling": settle,
    }


def test_runs_are_what_the_report_should_show(runs: dict[str, Path]) -> None:
    """Preconditions: both runs completed, only the PID run clipped its wrist."""
    _, ev_ct, meta_ct = read_run(runs["ct"])
    _, ev_pid, meta_pid = read_run(runs["pid"])
    assert meta_ct["status"] == meta_pid["status"] == "completed"
    assert not any(e["kind"] == "torque_clipped" for e in ev_ct)
    clipped = {e["joint"] for e in ev_pid if e["kind"] == "torque_clipped"}
    assert clipped and clipped <= {4, 5, 6}


def test_report_is_self_contained(report: Path) -> None:
    text = report.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert "http://" not in text and "https://" not in text
    assert "<link" not in text and "@import" not in text
    assert "<script src" not in text
    for url in re.findall(r"url\(([^)]*)\)", text):
        assert url.startswith("#"), url
    p = _parse(report)
    for tag, attrs in p.tags:
        for name in ("src", "href", "xlink:href"):
            value = attrs.get(name)
            if value is not None:
                assert value.startswith(("#", "data:")), (tag, name, value)
    # every id unique, so the inline SVGs cannot capture each other's clip paths or glyphs
    ids = [a["id"] for _, a in p.tags if a.get("id")]
    assert len(ids) == len(set(ids))


def test_report_has_every_section(report: Path, runs: dict[str, Path]) -> None:
    text = report.read_text(encoding="utf-8")
    p = _parse(report)
    assert p.sections == ["comparison", "run-1", "run-2"]
    assert "<title>CT vs PID</title>" in text
    for n in (1, 2):
        for part in ("summary", "run", "joints", "arm", "events"):
            assert f'id="run-{n}-{part}"' in text
    figures = [a for tag, a in p.tags if tag == "svg" and "fig" in (a.get("class") or "")]
    assert len(figures) == 1 + 2 * 2  # comparison; per run: joint grid and arm
    assert text.count('<table class="joints"') == 2
    # the PID run's events are all in its table, each row tagged with its kind
    _, events, _ = read_run(runs["pid"])
    pid_section = text[text.index('id="run-2"'):]
    rows = re.findall(r'<tr class="event" data-kind="([^"]+)"', pid_section)
    assert rows == [e["kind"] for e in events]
    assert "torque_clipped" in rows
    run_one = text[text.index('id="run-1"'):text.index('id="run-2"')]
    assert "No supervisor events" in run_one


@pytest.mark.parametrize("which", ["ct", "pid"])
def test_summary_numbers_match_the_recording(report: Path, runs: dict[str, Path],
                                             which: str) -> None:
    ref = _independent(runs[which])
    cells = _parse(report).cells
    name = runs[which].name
    scale = {"rms_error": 1e3, "max_error": 1e3, "max_tau": 1.0, "tau_max": 1.0,
             "tau_percent": 1.0, "clipped_time": 1.0}
    for key, factor in scale.items():
        for j in range(6):
            value, shown = cells[("joints", name, key, j + 1)]
            assert value is not None, (key, j)
            assert float(value) == pytest.approx(ref[key][j], rel=1e-12, abs=1e-15), (key, j)
            assert _shown(shown) == pytest.approx(ref[key][j] * factor, rel=6e-3, abs=1e-12)
            if key in ("rms_error", "max_error", "tau_percent"):
                # the comparison table shows the same numbers
                assert cells[("compare", name, key, j + 1)][0] == value
    for j in range(6):
        value, shown = cells.get(("joints", name, "settling", j + 1), (None, ""))
        if math.isinf(ref["settling"][j]):
            assert shown == "not settled"
        else:
            assert value is not None
            assert float(value) == pytest.approx(ref["settling"][j], abs=1e-9)
    if which == "pid":
        assert ref["clipped_time"][3:].max() > 0  # the weak wrist was at its limit


def test_comparison_marks_the_smaller_error(report: Path, runs: dict[str, Path]) -> None:
    text = report.read_text(encoding="utf-8")
    table = text[text.index('<table class="compare"'):]
    table = table[:table.index("</table>")]
    best = re.findall(r'class="num best" data-key="(\w+)" data-joint="(\d)" data-run="(\w+)"',
                      table)
    ct, pid = _independent(runs["ct"]), _independent(runs["pid"])
    expected = {(key, str(j + 1), runs["ct"].name if ct[key][j] < pid[key][j]
                 else runs["pid"].name) for key in ("rms_error", "max_error") for j in range(6)}
    assert set(best) == expected and len(best) == 12


def test_settling_time_definition() -> None:
    t: np.ndarray[Any, np.dtype[np.float64]] = np.linspace(0.0, 0.9, 10)
    e: np.ndarray[Any, np.dtype[np.float64]] = np.array(
        [0.0, 5, 5, 5, 0.5, 2, 0.5, 0.5, 0.5, 0.5]) * 1e-3
    assert settling_time(t, e, t_end=0.3, band=1e-3) == pytest.approx(0.6 - 0.3)
    assert settling_time(t, e, t_end=0.6, band=1e-3) == 0.0
    assert settling_time(t, e, t_end=0.3, band=1e-2) == 0.0
    assert settling_time(t, np.r_[e[:-1], 3e-3], t_end=0.3, band=1e-3) is None


@pytest.mark.parametrize("robot", ["puma560", "stanford", "example_ppp"])
def test_stick_figure_chain_ends_at_the_tool(robot: str, rng: np.random.Generator) -> None:
    arm = load_robot(robot)
    lo, hi = arm.spec.qlim[:, 0], arm.spec.qlim[:, 1]
    q = rng.uniform(lo, hi, (20, 6))
    points, tool = arm_points(arm.spec, q)
    T = arm.fkine(q)
    np.testing.assert_allclose(tool, T, atol=1e-12)
    np.testing.assert_allclose(points[:, -1], T[:, :3, 3], atol=1e-12)
    assert points.shape == (20, 14, 3)
    np.testing.assert_array_equal(points[:, 0], np.broadcast_to(arm.spec.base_matrix[:3, 3],
                                                                (20, 3)))
    # frames 4 and 5 sit at the wrist centre; frame 6 is the tool pose without the tool
    np.testing.assert_allclose(points[:, 8], arm.wrist_centre(q), atol=1e-12)
    np.testing.assert_allclose(points[:, 10], arm.wrist_centre(q), atol=1e-12)
    flange = T @ np.linalg.inv(arm.spec.tool_matrix)
    np.testing.assert_allclose(points[:, 12], flange[:, :3, 3], atol=1e-12)
    # every joint point is its frame's origin, and each foot of a common normal is
    # d_i along z_{i-1}, by the NumPy reference's own DH chain (not Arm.frames)
    F = numpy_ref.frames(arm.spec, q)
    np.testing.assert_allclose(points[:, 2:13:2], F[:, 1:7, :3, 3], atol=1e-12)
    for i, j in enumerate(arm.spec.joints):
        d = np.full(len(q), j.d) if j.type == "R" else j.d + q[:, i] + j.offset
        np.testing.assert_allclose(points[:, 1 + 2 * i],
                                   F[:, i, :3, 3] + d[..., None] * F[:, i, :3, 2], atol=1e-12)


def test_report_opens_cleanly_in_chromium(report: Path) -> None:
    with open_page(report.as_uri(), width=1280, height=900) as page:
        assert page.errors == []
        assert all(u == report.as_uri() or u.startswith("data:") for u in page.requests), \
            page.requests
        imgs = page.evaluate("() => [...document.images].map(i => [i.src.slice(0, 40), "
                             "i.complete, i.naturalWidth])")
        assert all(done and width > 0 for _, done, width in imgs), imgs
        boxes = page.evaluate(
            "() => [...document.querySelectorAll('svg')].map(s => { const r = "
            "s.getBoundingClientRect(); const b = s.getBBox(); return [r.width, r.height, "
            "b.width, b.height, s.querySelectorAll('path, use').length]; })")
        assert len(boxes) == 5
        for w, h, bw, bh, n_shapes in boxes:
            assert w > 500 and h > 200 and bw > 0 and bh > 0 and n_shapes > 50
        width = page.evaluate("document.documentElement.scrollWidth")
        assert width <= 1280  # nothing overflows sideways
        ARTIFACTS.mkdir(exist_ok=True)
        shot = page.screenshot(ARTIFACTS / "report.png")
    assert shot.stat().st_size > 50_000


def test_missing_chromium_fails_with_the_install_command(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ARMCOSIM_CHROMIUM", "/nonexistent/chromium")
    with pytest.raises(pytest.fail.Exception, match=r"apt-get install -y chromium"):
        chromium_path()


def test_run_without_samples(tmp_path: Path, runs: dict[str, Path]) -> None:
    """A run that failed before its first servo step still gets its section and events."""
    d = tmp_path / "failed_at_start"
    Recorder(10).write(d, fmt="parquet", events=[
        Event(0.0, 0, "failure", 0, math.nan, math.nan, "BackendInitError: no FMU")],
        meta={"robot": "puma560", "controller": "pid", "backend": "fmu", "status": "failed",
              "reason": "BackendInitError: no FMU", "steps": 0})
    out = render_report([d, runs["ct"]], tmp_path / "r.html")
    text = out.read_text(encoding="utf-8")
    section = text[text.index('id="run-1"'):text.index('id="run-2"')]
    assert "No servo steps were recorded" in section and 'class="pill bad"' in section
    assert 'data-kind="failure"' in section and "BackendInitError: no FMU" in section
    assert section.count("<svg") == 0
    assert text.count('class="fig"') == 1 + 2  # comparison, and the CT run's two figures


def test_stopped_prismatic_run(tmp_path: Path) -> None:
    """A controlled stop on the Stanford arm (prismatic joint 3): m, mm and N, a stop line."""
    d = _record(tmp_path / "stanford_stop", robot="stanford", law="pid", fmt="parquet",
                gains=Gains(kp=(0.0,) * 6, ki=(0.0,) * 6, kd=(0.0,) * 6),
                points=np.array([[0, 0, 0.5, 0, 0, 0], [0.3, 0.2, 0.65, 0.3, 0.2, 0.3]]),
                durations=(0.4,), settle=0.1, tracking_error_max=0.02,
                tau_max=(50.0, 50.0, 200.0, 5.0, 5.0, 5.0))
    run = load_run(d)
    assert run.meta["status"] == "stopped"
    out = render_report([d], tmp_path / "r.html")
    text = out.read_text(encoding="utf-8")
    p = _parse(out)
    assert p.sections == ["run-1"]  # one run: no comparison
    assert "stanford" in text.split("</title>")[0]
    value, shown = p.cells[("joints", "stanford_stop", "max_error", 3)]
    assert shown.endswith(" mm") and value is not None
    assert _shown(shown) == pytest.approx(float(value) * 1e3, rel=6e-3)
    assert p.cells[("joints", "stanford_stop", "max_tau", 3)][1].endswith(" N")
    assert p.cells[("joints", "stanford_stop", "max_tau", 1)][1].endswith(" N·m")
    assert 'data-kind="stop"' in text and 'class="pill warn"' in text


# ----------------------------------------------------------------------------- CLI


def test_cli_writes_the_report_and_prints_its_path(runs: dict[str, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "cmp.html"
    code = main(["report", str(runs["ct"]), str(runs["pid"]), "-o", str(out),
                 "--title", "bench 3"])
    assert code == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert "<title>bench 3</title>" in out.read_text(encoding="utf-8")


def test_cli_default_output_is_in_the_first_run(runs: dict[str, Path], tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "copy"
    shutil.copytree(runs["pid"], d)
    assert main(["report", str(d)]) == 0
    assert capsys.readouterr().out.strip() == str(d / "report.html")
    assert (d / "report.html").stat().st_size > 10_000


def _broken(src: Path, tmp_path: Path, how: str) -> tuple[Path, str]:
    d = tmp_path / how
    shutil.copytree(src, d)
    if how == "no_events":
        (d / "events.json").unlink()
        return d, "events.json"
    if how == "corrupt_run_json":
        (d / "run.json").write_text('{"robot": "puma560", "status": ')
        return d, "run.json"
    if how == "events_not_a_list":
        (d / "events.json").write_text('{"t": 0}')
        return d, "events.json"
    if how == "bad_event":
        (d / "events.json").write_text(json.dumps([{"t": "soon", "kind": "stop"}]))
        return d, "events.json"
    if how == "unknown_robot":
        meta = json.loads((d / "run.json").read_text())
        meta["robot"], meta["robot_path"] = "no_such_robot", "/nonexistent/robot.toml"
        (d / "run.json").write_text(json.dumps(meta))
        return d, "run.json"
    if how == "missing_column":
        lines = (d / "run.csv").read_text().splitlines()
        cut = [",".join(x.split(",")[:-1]) for x in lines]  # drop 'saturated'
        (d / "run.csv").write_text("\n".join(cut) + "\n")
        return d, "run.csv"
    if how == "garbage_table":
        (d / "run.csv").write_text("t,q_1\n0,1,2,3\nx\n")
        return d, "run.csv"
    if how == "no_table":
        (d / "run.csv").unlink()
        return d, "run.parquet or run.csv"
    raise AssertionError(how)


@pytest.mark.parametrize("how", ["no_events", "corrupt_run_json", "events_not_a_list",
                                 "bad_event", "unknown_robot", "missing_column",
                                 "garbage_table", "no_table"])
def test_cli_bad_run_directory_exits_2(runs: dict[str, Path], tmp_path: Path, how: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    d, fragment = _broken(runs["pid"], tmp_path, how)
    code = main(["report", str(d), "-o", str(tmp_path / "out.html")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert fragment in err and str(d) in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out.html").exists()


def test_cli_truncated_parquet_exits_2(runs: dict[str, Path], tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    d = tmp_path / "trunc"
    shutil.copytree(runs["ct"], d)
    data = (d / "run.parquet").read_bytes()
    (d / "run.parquet").write_bytes(data[: len(data) // 2])
    assert main(["report", str(d)]) == 2
    assert "run.parquet" in capsys.readouterr().err


def test_cli_missing_directory_in_a_real_process(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_run"
    proc = subprocess.run([sys.executable, "-m", "armcosim.gateway", "report", str(missing)],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    assert str(missing) in proc.stderr and "no such run directory" in proc.stderr
    assert "Traceback" not in proc.stderr
    with pytest.raises(RunDirectoryError, match="no such run directory"):
        load_run(missing)


def test_source_date_epoch_makes_the_report_reproducible(
        runs: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    a = render_report([runs["ct"]], tmp_path / "a.html").read_bytes()
    b = render_report([runs["ct"]], tmp_path / "b.html").read_bytes()
    assert a == b
    assert b"generated 2023-11-14 22:13 UTC" in a
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "yesterday")
    with pytest.raises(GatewayError, match="SOURCE_DATE_EPOCH = 'yesterday'"):
        render_report([runs["ct"]], tmp_path / "c.html")


def test_cli_format_svg_writes_every_figure_and_its_series_and_keeps_the_html(
        runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    import csv
    import xml.etree.ElementTree as ET

    import pyarrow.parquet as pq

    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1000000000")  # both renders alike
    plain, with_figs = tmp_path / "a" / "r.html", tmp_path / "b" / "r.html"
    assert main(["report", str(runs["ct"]), str(runs["pid"]), "-o", str(plain)]) == 0
    assert main(["report", str(runs["ct"]), str(runs["pid"]), "-o", str(with_figs),
                 "--format", "svg"]) == 0
    out = capsys.readouterr().out.split()
    figs = tmp_path / "b" / "r_figures"
    assert out[-2:] == [str(with_figs), str(figs)]
    assert plain.read_bytes() == with_figs.read_bytes()  # the HTML is unchanged
    svgs = sorted(p.name for p in figs.glob("*.svg"))
    assert svgs == ["comparison.svg", "run1_computed_torque_arm.svg",
                    "run1_computed_torque_joints.svg", "run2_pid_arm.svg",
                    "run2_pid_joints.svg"]
    for name in svgs:  # a standalone SVG document, by the standard library's XML parser
        assert ET.parse(figs / name).getroot().tag == "{http://www.w3.org/2000/svg}svg"
    # the joints' series are the recording itself, read back by Python's csv module and
    # compared with the run's Parquet file read by pyarrow (not through armcosim)
    with (figs / "run1_computed_torque_joints_series.csv").open(newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    table = pq.read_table(runs["ct"] / "run.parquet").to_pydict()
    col = {name: body[:, k] for k, name in enumerate(header)}
    np.testing.assert_array_equal(col["t"], table["t"])
    for j in range(1, 7):
        np.testing.assert_array_equal(col[f"q_{j}"], table[f"q_{j}"])
        np.testing.assert_array_equal(col[f"q_ref_{j}"], table[f"q_ref_{j}"])
        np.testing.assert_array_equal(col[f"abs_e_{j}"], np.abs(table[f"e_{j}"]))
        np.testing.assert_array_equal(col[f"tau_{j}"], table[f"tau_{j}"])
    tool = np.loadtxt(figs / "run1_computed_torque_arm_tool.csv", delimiter=",", skiprows=1)
    arm = load_robot("puma560")
    np.testing.assert_allclose(tool[:, 1:4], arm.fkine(np.column_stack(
        [table[f"q_{j}"] for j in range(1, 7)]))[:, :3, 3], rtol=0, atol=1e-12)
    assert {p.name for p in figs.glob("comparison_*.csv")} == {
        "comparison_run1_computed_torque.csv", "comparison_run2_pid.csv"}


@pytest.mark.parametrize(("fmt", "magic"), [("png", b"\x89PNG\r\n\x1a\n"), ("pdf", b"%PDF-")])
def test_figures_save_as_png_and_pdf_and_work_on_their_own(
        runs: dict[str, Path], tmp_path: Path, fmt: str, magic: bytes) -> None:
    from armcosim.gateway.report import joint_figure, load_run, summarize, write_figures

    run = load_run(runs["pid"])
    fig = joint_figure(run, summarize(run))  # a Matplotlib Figure of its own
    assert len(fig.figure.axes) == 18 and fig.name == "joints"
    paths = write_figures([run], [summarize(run)], tmp_path, fmt)
    pictures = [p for p in paths if p.suffix == f".{fmt}"]
    assert len(pictures) == 2
    for p in pictures:
        assert p.read_bytes().startswith(magic)


def test_an_unknown_figure_format_is_refused_before_anything_is_written(
        runs: dict[str, Path], tmp_path: Path) -> None:
    with pytest.raises(GatewayError, match=r"figures = 'bmp': expected one of png, svg, pdf"):
        render_report([runs["ct"]], tmp_path / "r.html", figures="bmp")
    assert not (tmp_path / "r.html").exists()
