"""The live monitor end to end in headless Chromium, on real (paced) sim runs.

What the page shows is compared with what the run recorded at the same step: the
latest sample's ``t`` and ``q`` (``window.armcosim.latest``, ``#now[data-t]``) and
the pose the 3-D view drew. Screenshots go to ``test-artifacts/monitor*.png``.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np

from armcosim.gateway.config import RunConfig
from armcosim.gateway.control import Gains
from armcosim.gateway.loop import LoopCommand
from armcosim.gateway.record import read_run
from armcosim.gateway.report import arm_points
from tests.gateway.browser import PageSession, open_page
from tests.gateway.test_monitor import (
    TIMEOUT,
    Scripted,
    _FaultySim,
    run_loop,
    serving,
    sim_config,
    wait_for,
)

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "test-artifacts"
MS = TIMEOUT * 1e3
SNAPSHOT = """() => {
  const m = window.armcosim, now = document.getElementById("now");
  return {t: m.latest.t, k: m.latest.k, q: m.latest.q, seq: m.latest.seq,
          dom_t: now.dataset.t, dom_k: now.dataset.k, pose: m.drawnPose,
          drawn3d: m.drawn3d, plots: m.drawnPlots, plot_t: m.plotT, frames: m.frames,
          image: document.getElementById("arm3d").toDataURL().length,
          pixels: document.getElementById("arm3d").toDataURL()};
}"""


BUDGET = """() => ({ms: performance.now(), renders: window.armcosim.renders,
  arm: window.armcosim.drawn3d, plots: window.armcosim.drawnPlots,
  text: window.armcosim.drawnText})"""


def _wait(s: PageSession, expr: str) -> None:
    """Wait for a JavaScript condition (a function: the page's CSP forbids eval)."""
    s.page.wait_for_function(f"() => {expr}", timeout=MS)


def _columns(directory: Path) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    cols, events, meta = read_run(directory)
    q = np.column_stack([cols[f"q_{j}"] for j in range(1, 7)])
    return cols | {"q": q}, events, meta


def test_live_run_matches_the_recording_gains_edit_and_controlled_stop(tmp_path: Path) -> None:
    data = sim_config(durations=(2.5, 2.5), settle=0.3)  # the budget may space drawings
    with serving(tmp_path, data) as srv, open_page(srv.url, width=1400, height=900) as s:
        page = s.page
        _wait(s, "window.armcosim.hello !== null && window.armcosim.status !== null")
        assert page.is_visible("#viewonly") is False
        assert page.is_enabled("#btn-start") and page.is_disabled("#btn-stop")
        assert page.text_content("#state") == "idle"
        page.click("#btn-start")
        _wait(s, "window.armcosim.latest !== null && window.armcosim.latest.t > 0.3")
        assert page.is_enabled("#btn-stop") and page.is_disabled("#btn-start")
        # the plots draw every 400 ms: wait for their first drawing of this run's samples
        _wait(s, "window.armcosim.plotT !== null && window.armcosim.drawnPose !== null"
                 " && document.getElementById('now').dataset.k !== ''")  # the clock: 1 Hz
        seen = [s.evaluate(SNAPSHOT)]
        for _ in range(3):  # the next drawing of both views, a few frames later
            time.sleep(0.15)
            last = seen[-1]
            # frames come 5 times a second; a drawing may catch up on one already here
            _wait(s, f"window.armcosim.drawnPose.k > {last['pose']['k']}"
                     f" && window.armcosim.drawnPlots > {last['plots']}"
                     f" && window.armcosim.latest.k > {last['k']}")
            seen.append(s.evaluate(SNAPSHOT))
        # the page progresses with the run: time, 3-D drawings, plots, the canvas itself
        for a, b in itertools.pairwise(seen):
            assert b["t"] > a["t"] and b["k"] > a["k"]
            assert b["drawn3d"] > a["drawn3d"] and b["plots"] > a["plots"]
            assert b["plot_t"] > a["plot_t"] and b["pixels"] != a["pixels"]
        # a gain edit during the run
        page.fill("#gain-kp-2", "1500")
        assert page.is_enabled("#btn-apply")
        page.click("#btn-apply")
        _wait(s, "window.armcosim.events.some(e => e.kind === 'gains_changed')")
        page.wait_for_timeout(400)
        s.screenshot(ARTIFACTS / "monitor.png")
        _wait(s, "window.armcosim.status.state === 'completed'")
        run1 = srv.manager.current
        assert run1 is not None and run1.number == 1 and run1.state == "completed"

        # second run: start again, then a controlled stop from the page
        page.click("#btn-start")
        _wait(s, "window.armcosim.run === 2 && window.armcosim.latest !== null"
                 " && window.armcosim.latest.t > 0.8")
        page.click("#btn-stop")
        _wait(s, "window.armcosim.status.run === 2 && window.armcosim.status.state === 'stopped'")
        # the banner and the state line are drawn in a later drawing frame: wait for the DOM
        _wait(s, "!document.getElementById('banner').hidden"
              " && document.getElementById('banner-text').textContent.includes('Controlled stop')"
              " && document.getElementById('state').textContent === 'stopped'")
        assert page.is_visible("#banner")
        s.screenshot(ARTIFACTS / "monitor-stopped.png")
        run2 = srv.manager.current
        assert not s.errors, s.errors
        own = f"http://127.0.0.1:{srv.port}/"
        assert s.requests and all(u.startswith(own) for u in s.requests), s.requests

    # what the page showed is what was recorded, at the same steps
    spec = run1.config.robot
    rec, events, meta = _columns(run1.directory)
    for snap in seen:
        k = snap["k"]
        assert rec["t"][k] == snap["t"]
        # the clock's sample (written once a second, with the clock): the recording's too
        k_dom = int(snap["dom_k"])
        assert 0 <= k_dom <= k and rec["t"][k_dom] == float(snap["dom_t"])
        assert np.array_equal(rec["q"][k], snap["q"])
        pose = snap["pose"]
        points, _ = arm_points(spec, rec["q"][pose["k"]][None, :])
        assert pose["t"] == rec["t"][pose["k"]]
        assert np.allclose(pose["points"], points[0], rtol=0, atol=1e-12)
    # the gain edit is in the events and took effect: an offline run that switches the
    # gains at the same step reproduces the recording exactly (and differs without it)
    changed = [e for e in events if e["kind"] == "gains_changed"]
    assert len(changed) == 1 and "kp=[3000.0, 1500.0, 3000.0" in changed[0]["message"]
    k_c = changed[0]["k"]
    soft = Gains(kp=(3000.0, 1500.0, 3000.0, 3000.0, 3000.0, 3000.0), ki=(3000.0,) * 6,
                 kd=(100.0,) * 6)
    assert meta["monitor"]["final_gains"]["kp"] == list(soft.kp)
    replay = run_loop(run1.config, Scripted(every=1, commands={
        k_c - 1: LoopCommand("gains", soft)})).recorder.arrays()
    plain = run_loop(run1.config).recorder.arrays()
    assert np.array_equal(replay["q"], rec["q"]) and np.array_equal(replay["t"], rec["t"])
    assert np.array_equal(replay["tau"][:, 1], rec["tau_2"])
    assert not np.array_equal(plain["q"], rec["q"])
    assert meta["status"] == "completed"

    # the stop was controlled: brake to rest on the ramp, hold, end early
    assert run2 is not None
    rec2, events2, meta2 = _columns(run2.directory)
    assert meta2["status"] == "stopped" and meta2["reason"] == "operator stop (monitor)"
    stops = [e for e in events2 if e["kind"] == "stop"]
    assert len(stops) == 1 and 0.8 < stops[0]["t"] < 3.3
    assert run2.loop is not None
    assert len(rec2["t"]) == meta2["steps"] < run2.loop.n_steps  # it ended early
    qd_ref = np.column_stack([rec2[f"qd_ref_{j}"] for j in range(1, 7)])
    qd = np.column_stack([rec2[f"qd_{j}"] for j in range(1, 7)])
    assert np.abs(qd_ref[-100:]).max() == 0.0 and np.abs(qd[-1]).max() < 0.05
    # the second run started with the edited gains, and says so
    assert any(e["kind"] == "settings_changed" and "kp [3000.0, 3000.0" in e["message"]
               for e in events2)


def test_two_tabs_a_view_only_tab_and_a_tab_that_leaves(tmp_path: Path) -> None:
    # long enough that, with the page drawing as slowly as its budget lets it (0.5 s per
    # frame on a loaded machine), the budget is seen over several frames
    with serving(tmp_path, sim_config(durations=(2.0, 2.0))) as srv, \
            open_page(srv.url) as a:
        b = a.page.context.new_page()
        b_errors: list[str] = []
        b.on("console", lambda m: b_errors.append(m.text) if m.type == "error" else None)
        b.on("pageerror", lambda e: b_errors.append(str(e)))
        b.goto(srv.base_url + "/", wait_until="load", timeout=MS)
        for p in (a.page, b):
            p.wait_for_function(
                "() => window.armcosim.hello !== null && window.armcosim.status !== null",
                timeout=MS)
        wait_for(lambda: srv.clients == 2, what="two tabs")
        assert b.is_visible("#viewonly") and not a.page.is_visible("#viewonly")
        assert b.is_disabled("#btn-start") and b.is_disabled("#btn-reset")
        reply = b.evaluate("() => window.armcosim.request('start')")
        assert reply["ok"] is False and "token" in reply["error"]
        assert srv.manager.current is None
        a.page.click("#btn-start")
        for p in (a.page, b):
            p.wait_for_function("() => window.armcosim.latest && window.armcosim.latest.t > 0.3",
                                timeout=MS)
        assert b.text_content("#viewers") == "2 tabs watching"
        budget = a.evaluate(BUDGET)
        b.close()
        wait_for(lambda: srv.clients == 1, what="the second tab to leave")
        t1 = a.evaluate("() => window.armcosim.latest.t")
        a.page.wait_for_function(f"() => window.armcosim.latest.t > {t1} + 0.2", timeout=MS)
        _wait(a, "window.armcosim.status.state === 'completed'")
        # the page's drawing budget (what keeps two tabs from slowing the loop): one frame
        # per 200 ms at most, the plots in every other one, the numbers once a second,
        # and no frame that draws nothing
        end = a.evaluate(BUDGET)
        s = (end["ms"] - budget["ms"]) / 1e3
        frames, arm = end["renders"] - budget["renders"], end["arm"] - budget["arm"]
        plots, text = end["plots"] - budget["plots"], end["text"] - budget["text"]
        assert s > 0.5 and arm >= 2 and plots >= 1, (s, end, budget)
        assert frames <= s / 0.18 + 2 and plots <= s / 0.38 + 2 and text <= s / 0.88 + 2, \
            (s, end, budget)
        assert frames <= arm + plots + text, (s, end, budget)
        assert not a.errors and not b_errors, (a.errors, b_errors)
        run = srv.manager.current
        assert run is not None and run.result is not None and run.loop is not None
        assert run.result.steps == run.loop.n_steps


def _faulty(cfg: RunConfig) -> _FaultySim:
    return _FaultySim(cfg.robot, period=cfg.servo_period, q0=np.array(cfg.points[0]))


def test_settings_between_runs_drive_panel_and_fault_reset(tmp_path: Path) -> None:
    _FaultySim.resets = 0
    with serving(tmp_path, sim_config(durations=(1.2, 1.2)), backend_factory=_faulty) as srv, \
            open_page(srv.url, width=1400, height=900) as s:
        page = s.page
        _wait(s, "window.armcosim.settings !== null")
        assert page.is_hidden("#drives")
        page.select_option("#law", "computed_torque")
        assert page.input_value("#gain-kp-1") == "400"  # that controller's gains
        assert page.text_content("#gain-units") is not None
        assert "1/s²" in (page.text_content("#gain-units") or "")
        page.fill("#servo-hz", "500")
        page.fill("#path-hz", "50")
        page.click("#btn-apply")
        wait_for(lambda: srv.manager.settings.law == "computed_torque", what="the settings")
        assert srv.manager.settings.servo_hz == 500.0 and srv.manager.settings.path_hz == 50.0
        # Revert restores what the page last heard from the server, which broadcasts the new
        # settings after its reply: wait for the page to have them (CI once reverted to 1000).
        _wait(s, "window.armcosim.settings.servo_hz === 500"
              " && window.armcosim.settings.law === 'computed_torque'")
        page.fill("#servo-hz", "700")  # 1.43 ms: not a multiple of the 1 ms model step
        page.click("#btn-apply")
        _wait(s, "document.getElementById('pid-note').classList.contains('err')")
        assert "servo_hz" in (page.text_content("#pid-note") or "")
        assert srv.manager.settings.servo_hz == 500.0
        page.click("#btn-revert")
        assert page.input_value("#servo-hz") == "500"
        page.click("#btn-start")
        _wait(s, "window.armcosim.latest !== null && window.armcosim.latest.t > 0.4")
        # the settings lock with the run's status (not with its data frames): wait for it
        _wait(s, "document.getElementById('law').disabled"
              " && document.getElementById('servo-hz').disabled")
        # The drive panel is drawn in a drawing frame after the status arrives: wait for the DOM.
        _wait(s, "window.armcosim.backend !== null && !document.getElementById('drives').hidden"
              " && document.querySelectorAll('#drives-table td.state-ok').length === 6")
        assert page.is_visible("#drives")
        assert page.locator("#drives-table tr").count() == 7  # header + six drives
        assert "37.0 %" in (page.text_content("#drives-scalars") or "")
        assert page.locator("#drives-table td.state-ok").count() == 6
        page.click("#btn-reset")
        _wait(s, "window.armcosim.events.some(e => e.kind === 'fault_reset')")
        assert _FaultySim.resets == 1
        page.wait_for_timeout(300)
        s.screenshot(ARTIFACTS / "monitor-drives.png")
        _wait(s, "window.armcosim.status.state === 'completed'")
        assert not s.errors, s.errors
        run = srv.manager.current
    assert run is not None
    _, events, meta = read_run(run.directory)
    assert meta["controller"] == "computed_torque" and meta["servo_hz"] == 500.0
    assert meta["path_hz"] == 50.0
    kinds = [e["kind"] for e in events]
    assert kinds.count("settings_changed") >= 3 and "fault_reset" in kinds


def test_the_page_decodes_data_frames_as_documented_and_refuses_others(tmp_path: Path) -> None:
    from armcosim.gateway.monitor import frames
    from tests.gateway import frame_reader

    rng = np.random.default_rng(7)
    width = frames.record_width(6)
    rec = rng.normal(size=(5, width))
    rec[:, 0], rec[:, 1] = np.arange(5), 10 * np.arange(5)
    rec[1, 3] = np.nan  # a failing run's value travels as NaN
    pose = rng.normal(size=3 + 3 * 14 + 12 * 8)
    raw = frames.encode(3, rec, 6, reset=True, pose=pose, pose_shape=(14, 8),
                        extra={"status": {"state": "running", "x": None}})
    ref = frame_reader.decode(raw)  # the documented layout, read independently
    assert np.array_equal(ref["samples"]["q"], rec[:, 3:9], equal_nan=True)
    bad_version = raw[:4] + (2).to_bytes(2, "little") + raw[6:]
    with serving(tmp_path, sim_config()) as srv, open_page(srv.url) as s:
        _wait(s, "window.armcosim.hello !== null")
        got = s.page.evaluate("(b) => window.armcosim.decode(b)", list(raw))
        assert got["run"] == 3 and got["reset"] is True and got["status"] == ref["status"]
        v = np.array([np.nan if x is None else x for x in got["samples"]["v"]])
        assert got["samples"]["n"] == 5 and got["samples"]["W"] == width
        assert np.array_equal(v.reshape(5, width), rec, equal_nan=True)
        assert np.array_equal(got["pose"]["points"], ref["pose"]["points"])
        assert np.array_equal(got["pose"]["frames"], ref["pose"]["frames"])
        assert got["pose"]["k"] == pose[1]
        for broken in (bad_version, raw[:-8], raw + bytes(8), b"XXXX" + raw[4:]):
            err = s.page.evaluate("(b) => { try { window.armcosim.decode(b); return ''; }"
                                  " catch (e) { return String(e.message); } }", list(broken))
            assert err, broken[:8]
        assert not s.errors, s.errors
