/* armcosim live monitor: one WebSocket, a 3-D stick figure, strip charts, the PID window.
 *
 * Everything here is drawn on <canvas> by this file; nothing is loaded from elsewhere.
 * State for tests and curious engineers: window.armcosim (latest sample, pose drawn,
 * counters, the last replies). Control messages carry the token from this page's URL.
 */
"use strict";
(function () {
  const JC = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9"];
  const AXIS = ["#e53935", "#43a047", "#1e88e5"];
  const TOOL = "#c2185b";
  const LIMIT = "#c5221f";
  const WINDOW = 6.0;            // s of simulated time across a strip chart
  const MAX_SAMPLES = 6000;      // per run in the charts (older ones are dropped)
  const MAX_TRAIL = 20000;       // tool-path points per run
  const MAX_EVENT_ROWS = 400;
  const N = 6;
  const LAW_NAMES = { pid: "PID", pid_gravity: "PID + gravity", computed_torque: "computed torque" };
  const PID_UNITS = ["N·m/rad", "N·m/(rad·s)", "N·m·s/rad", "kg·m²"];
  const GAIN_UNITS = { pid: PID_UNITS, pid_gravity: PID_UNITS, computed_torque: ["1/s²", "1/s³", "1/s", "unused"] };
  const GAIN_KEYS = ["kp", "ki", "kd", "kff"];
  const ACTIVE = new Set(["starting", "running", "stopping"]);
  const STATE_CLASS = { idle: "neutral", starting: "neutral", running: "live", stopping: "warn",
    completed: "ok", stopped: "warn", failed: "bad" };
  const token = new URLSearchParams(location.search).get("token") || "";
  const $ = (id) => document.getElementById(id);

  const M = window.armcosim = {
    hello: null, connected: false, control: false, run: 0, status: null, settings: null,
    latest: null, pose: null, drawnPose: null, backend: null, events: [], replies: [],
    frames: 0, samples: 0, drawn3d: 0, drawnPlots: 0, drawnText: 0, plotT: null, connects: 0,
    renders: 0, readout: "", badFrames: 0, lastFrameError: "", decode: decodeFrameForTests,
    ms3d: 0, msPlots: 0,  // time spent drawing, ms (script side)
    msFrames: 0, framesMeasured: 0,  // those frames, to their end (the budget's measure), ms
    drawMs: 200,          // the drawing budget's current interval between frames, ms
    request: null,
  };

  function decodeFrameForTests(bytes) {             // tests: decode a frame given as numbers
    const m = decodeFrame(new Uint8Array(bytes).buffer);
    if (m.samples) m.samples = { n: m.samples.n, W: m.samples.W, v: Array.from(m.samples.v) };
    return m;
  }

  // ------------------------------------------------------------------ small helpers
  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined && text !== null) e.textContent = String(text);
    return e;
  }
  function fmt(x, digits) {
    if (x === null || x === undefined || !Number.isFinite(x)) return "–";
    if (Number.isInteger(x) && Math.abs(x) < 1e9 && digits === undefined) return String(x);
    const a = Math.abs(x);
    if (a !== 0 && (a >= 1e5 || a < 1e-3)) return x.toExponential(2);
    return x.toFixed(digits === undefined ? 3 : digits);
  }
  function niceStep(span, target) {
    const raw = span / Math.max(1, target);
    const p = Math.pow(10, Math.floor(Math.log10(raw)));
    const m = raw / p;
    return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
  }
  function tickLabel(v, step) {
    const d = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
    return Math.abs(v) < step * 1e-6 ? "0" : v.toFixed(Math.min(d, 6));
  }
  function isPrismatic(j) { return M.hello && M.hello.robot.joints[j].type === "P"; }
  function qScale(j) { return isPrismatic(j) ? 1e3 : 180 / Math.PI; }   // mm or degrees
  function qUnit(j) { return isPrismatic(j) ? "mm" : "°"; }
  function eUnit(j) { return isPrismatic(j) ? "mm" : "mrad"; }
  function tauUnit(j) { return isPrismatic(j) ? "N" : "N·m"; }

  // ------------------------------------------------------------------ the run's data
  const D = { seq: [], k: [], t: [], q: [], qref: [], e: [], tau: [], sat: [], stop: [],
    trail: [], trailRef: [], marks: [], trailVersion: 0 };
  function resetRun(run) {
    const version = D.trailVersion + 1;
    for (const key of Object.keys(D)) D[key] = [];
    D.trailVersion = version;  // the 3-D view draws its tool paths afresh
    M.run = run; M.latest = null; M.pose = null; M.events = [];
    const body = $("events").tBodies[0];
    body.textContent = "";
    emptyEvents();
    hideBanner();
    dirty3d = dirtyPlots = true;
  }
  // One binary data frame (gateway/monitor/frames.py, version 1: header, JSON section,
  // float64 sample records, pose). The samples stay in the message's buffer: what the
  // charts keep per sample are typed-array views of it, never copies.
  const FRAME_MAGIC = 0x464d4341, FRAME_VERSION = 1;  // "ACMF", little-endian
  const utf8 = new TextDecoder("utf-8", { fatal: true });
  function rows(v, at, count, width) {
    const out = [];
    for (let i = 0; i < count; i++) out.push(Array.from(v.subarray(at + i * width, at + (i + 1) * width)));
    return out;
  }
  function decodeFrame(buf) {
    if (buf.byteLength < 32) throw new Error("data frame of " + buf.byteLength + " bytes");
    const dv = new DataView(buf);
    if (dv.getUint32(0, true) !== FRAME_MAGIC) throw new Error("not a data frame");
    const version = dv.getUint16(4, true);
    if (version !== FRAME_VERSION) throw new Error("data frame version " + version + ": this page reads " + FRAME_VERSION);
    const flags = dv.getUint16(6, true), run = dv.getUint32(8, true), n = dv.getUint32(12, true);
    const J = dv.getUint32(16, true), P = dv.getUint32(20, true), F = dv.getUint32(24, true);
    const L = dv.getUint32(28, true);
    const W = 3 + 4 * J + 8, off = 32 + L + (8 - L % 8) % 8;
    const poseLen = flags & 2 ? 3 + 3 * P + 12 * F : 0;
    if ((flags & ~3) || J !== N || buf.byteLength !== off + 8 * (n * W + poseLen)) {
      throw new Error("malformed data frame (" + buf.byteLength + " bytes, flags " + flags + ", " + J + " joints)");
    }
    const msg = L ? JSON.parse(utf8.decode(new Uint8Array(buf, 32, L))) : {};
    msg.type = "data"; msg.run = run;
    if (flags & 1) msg.reset = true;
    if (n) msg.samples = { n: n, W: W, v: new Float64Array(buf, off, n * W) };
    if (poseLen) {
      const p = new Float64Array(buf, off + 8 * n * W, poseLen);
      msg.pose = { seq: p[0], k: p[1], t: p[2], points: rows(p, 3, P, 3), frames: rows(p, 3 + 3 * P, F, 12) };
    }
    return msg;
  }
  function addSamples(s) {
    const n = s.n, W = s.W, v = s.v;
    const Q = 3, QR = 3 + N, E = 3 + 2 * N, TAU = 3 + 3 * N, TOOL = 3 + 4 * N, TREF = TOOL + 3, SAT = TREF + 3;
    for (let i = 0, b = 0; i < n; i++, b += W) {
      D.seq.push(v[b]); D.k.push(v[b + 1]); D.t.push(v[b + 2]);
      D.q.push(v.subarray(b + Q, b + Q + N)); D.qref.push(v.subarray(b + QR, b + QR + N));
      D.e.push(v.subarray(b + E, b + E + N)); D.tau.push(v.subarray(b + TAU, b + TAU + N));
      D.sat.push(v[b + SAT]); D.stop.push(v[b + SAT + 1]);
      if (!Number.isNaN(v[b + TOOL])) D.trail.push(v.subarray(b + TOOL, b + TOOL + 3));
      if (!Number.isNaN(v[b + TREF])) D.trailRef.push(v.subarray(b + TREF, b + TREF + 3));
    }
    if (D.t.length > MAX_SAMPLES + 500) {
      const drop = D.t.length - MAX_SAMPLES;
      for (const key of ["seq", "k", "t", "q", "qref", "e", "tau", "sat", "stop"]) D[key].splice(0, drop);
    }
    if (D.trail.length > MAX_TRAIL + 1000) {
      const drop = D.trail.length - MAX_TRAIL;
      D.trail.splice(0, drop); D.trailRef.splice(0, drop);
      D.trailVersion++;
    }
    const i = D.t.length - 1;
    M.samples += n;
    M.latest = { seq: D.seq[i], k: D.k[i], t: D.t[i], q: Array.from(D.q[i]), q_ref: Array.from(D.qref[i]),
      e: Array.from(D.e[i]), tau: Array.from(D.tau[i]), sat: D.sat[i] };
    dirtyPlots = dirtyText = true;                   // the DOM changes in drawing frames only
  }

  // ------------------------------------------------------------------ WebSocket
  let ws = null, nextId = 1, retry = 500;
  const pending = new Map();
  function connect() {
    const url = "ws://" + location.host + "/ws" + (token ? "?token=" + encodeURIComponent(token) : "");
    ws = new WebSocket(url);
    ws.onopen = () => { M.connected = true; M.connects++; retry = 500; setConn(); };
    ws.onclose = () => {
      M.connected = false; setConn();
      for (const [, p] of pending) p.reject(new Error("connection closed"));
      pending.clear();
      setTimeout(connect, retry);
      retry = Math.min(5000, retry * 2);
    };
    ws.onerror = () => { /* onclose follows and reconnects */ };
    ws.binaryType = "arraybuffer";
    ws.onmessage = (ev) => {
      let msg;
      try { msg = typeof ev.data === "string" ? JSON.parse(ev.data) : decodeFrame(ev.data); }
      catch (err) { M.badFrames++; M.lastFrameError = String(err.message || err); return; }
      if (msg.type === "hello") onHello(msg);
      else if (msg.type === "data") onData(msg);
      else if (msg.type === "reply") onReply(msg);
    };
  }
  function request(type, body) {
    return new Promise((resolve, reject) => {
      if (!ws || ws.readyState !== WebSocket.OPEN) { reject(new Error("not connected")); return; }
      const id = nextId++;
      const timer = setTimeout(() => { pending.delete(id); reject(new Error("no reply")); }, 8000);
      pending.set(id, {
        resolve: (r) => { clearTimeout(timer); resolve(r); },
        reject: (e) => { clearTimeout(timer); reject(e); },
      });
      ws.send(JSON.stringify(Object.assign({ type: type, id: id, token: token }, body || {})));
    });
  }
  M.request = request;
  function onReply(msg) {
    M.replies.push(msg);
    if (M.replies.length > 100) M.replies.shift();
    const p = pending.get(msg.id);
    if (p) { pending.delete(msg.id); p.resolve(msg); }
  }
  function setConn() {
    const c = $("conn");
    c.dataset.connected = String(M.connected);
    c.textContent = M.connected ? "live" : "offline";
    if (!M.connected && M.connects > 0) showBanner("Connection to the monitor lost; reconnecting…", "info", true);
    else if (bannerSticky) hideBanner();
    updateControls();
  }

  // ------------------------------------------------------------------ hello
  function onHello(msg) {
    M.hello = msg;
    M.control = !!msg.control;
    const r = msg.robot;
    $("subtitle").textContent = r.name + " (" + r.arm_type + ") · " + msg.config.backend +
      " backend · " + msg.config.name + (msg.pace ? " · real time" : " · as fast as possible");
    $("viewonly").hidden = M.control;
    if (!M.control && token) {
      $("viewonly").textContent = "View only: the token in this address is not this monitor's. " +
        "Use the address armcosim monitor printed to control runs.";
    }
    buildJoints();
    buildGains();
    arm.configure(r.reach);
    updateControls();
  }

  // ------------------------------------------------------------------ data frames
  function onData(msg) {
    onDataInner(msg);
    kick();
  }
  function onDataInner(msg) {
    M.frames++;
    if (msg.reset) resetRun(msg.run);
    if (msg.samples) addSamples(msg.samples);
    if (msg.pose) { M.pose = msg.pose; dirty3d = true; }
    if (msg.events) addEvents(msg.events);
    if (msg.status) setStatus(msg.status);
    if (msg.settings) setSettings(msg.settings);
    if ("backend" in msg) setBackend(msg.backend);
  }

  // ------------------------------------------------------------------ status and run card
  function setStatus(st) {
    M.status = st;
    const pill = $("state");
    pill.className = "pill " + (STATE_CLASS[st.state] || "neutral");
    pill.textContent = st.state;
    pill.dataset.state = st.state;
    $("runno").textContent = st.run ? "run " + st.run + " · " + (LAW_NAMES[st.law] || st.law) +
      " · " + st.servo_hz + " Hz servo / " + st.path_hz + " Hz path" : "no run yet";
    $("viewers").textContent = st.viewers + (st.viewers === 1 ? " tab" : " tabs") + " watching";
    if (st.state === "failed" && st.reason) showBanner("Run " + st.run + " failed: " + st.reason, "bad");
    updateProgress();
    runFacts(st);
    updateControls();
  }
  // A bar's fill is scaled, not sized: a changed transform on its own compositor layer
  // (monitor.css) is the compositor's alone, where a changed width costs the frame a
  // layout, a paint and a software raster of the page's tiles around it.
  function bar01(frac) { return "scaleX(" + Math.max(0, Math.min(1, frac)).toFixed(3) + ")"; }
  function updateProgress() {
    const st = M.status;
    const bar = $("progress-bar");
    if (!st || !st.t_end || !M.latest) { bar.style.transform = bar01(0); return; }
    const t0 = D.t.length ? D.t[0] : 0;
    const frac = Math.max(0, Math.min(1, (M.latest.t - t0) / Math.max(1e-9, st.t_end)));
    bar.style.transform = bar01(ACTIVE.has(st.state) ? frac : 1);
  }
  let factsKey = "";
  function runFacts(st) {
    // rebuilt only when what it shows changed: a rebuilt list costs the page a style,
    // layout and paint pass (and the viewer count or the event count changes it not)
    const key = JSON.stringify(Object.assign({}, st, { viewers: 0, events: 0 }));
    if (key === factsKey) return;
    factsKey = key;
    const dl = $("run-facts");
    dl.textContent = "";
    const add = (k, v) => { dl.append(el("dt", null, k), el("dd", null, v)); };
    if (!st.run) { add("state", "idle: press Start to run " + st.name + " on the " + st.backend + " backend"); }
    else {
      add("run", st.run + " (" + st.state + ")" + (st.stop_reason ? ": " + st.stop_reason : ""));
      add("controller", (LAW_NAMES[st.law] || st.law) + ", " + st.servo_hz + " Hz servo, " + st.path_hz + " Hz path");
      if (st.t_end) add("planned", fmt(st.t_end, 2) + " s (" + st.n_steps + " steps)");
      if (st.steps !== undefined) {
        add("done", st.steps + " steps, " + fmt(st.sim_time, 3) + " s in " + fmt(st.wall_time, 2) +
          " s wall" + (st.real_time_factor ? " (×" + fmt(st.real_time_factor, 2) + ")" : "") +
          ", " + st.missed_cycles + " missed cycles");
      }
      if (st.reason && st.state !== "running") add("reason", st.reason);
      add("recording", st.recording || st.directory);
    }
    const tbl = $("run-errors");
    if (st.rms_error && st.rms_error.length === N) {
      tbl.hidden = false;
      tbl.textContent = "";
      const head = el("tr");
      head.append(el("th", null, ""));
      for (let j = 0; j < N; j++) head.append(el("th", null, "J" + (j + 1)));
      const anyP = M.hello && M.hello.robot.joints.some((jt) => jt.type === "P");
      const rows = [["RMS |e| (" + (anyP ? "mrad, mm" : "mrad") + ")", st.rms_error, 1e3],
        ["max |e| (" + (anyP ? "mrad, mm" : "mrad") + ")", st.max_error, 1e3],
        ["max |τ| (" + (anyP ? "N·m, N" : "N·m") + ")", st.max_torque, 1]];
      tbl.append(head);
      for (const [name, vals, scale] of rows) {
        const tr = el("tr");
        tr.append(el("td", null, name));
        for (let j = 0; j < N; j++) tr.append(el("td", null, fmt(vals[j] * scale, 3)));
        tbl.append(tr);
      }
    } else tbl.hidden = true;
  }

  // ------------------------------------------------------------------ controls
  const ctl = {};
  function put(e, prop, value) { if (e[prop] !== value) e[prop] = value; }  // writes only changes
  function updateControls() {
    const st = M.status ? M.status.state : "idle";
    const active = ACTIVE.has(st);
    const can = M.control && M.connected;
    put($("btn-start"), "disabled", !can || active);
    put($("btn-stop"), "disabled", !can || !(st === "starting" || st === "running"));
    put($("btn-reset"), "disabled", !can);
    for (const id of ["law", "servo-hz", "path-hz"]) put($(id), "disabled", !M.control || active);
    for (const inp of gainInputs()) put(inp, "disabled", !M.control || st === "stopping");
    const dirty = anyDirty();
    put($("btn-apply"), "disabled", !can || st === "stopping" || !dirty || anyBad());
    put($("btn-apply"), "textContent", active ? "Apply gains" : "Apply");
    put($("btn-revert"), "disabled", !dirty);
    put($("pid-mode"), "textContent", active ? "during the run: gains only, bumpless" : "between runs: controller, rates and gains");
  }
  function note(text, kind) {
    const n = $("pid-note");
    n.textContent = text;
    n.className = "note" + (kind ? " " + kind : "");
    n.title = text;
  }
  async function send(type, body) {
    try {
      const r = await request(type, body);
      note(r.ok ? r.message : r.error, r.ok ? "ok" : "err");
      return r;
    } catch (err) {
      note(String(err.message || err), "err");
      return { ok: false, error: String(err) };
    }
  }
  function wireButtons() {
    $("btn-start").addEventListener("click", async () => {
      if (anyDirty()) {
        const r = await applySettings();
        if (!r.ok) return;
      }
      await send("start");
    });
    $("btn-stop").addEventListener("click", () => send("stop"));
    $("btn-reset").addEventListener("click", () => send("reset_faults"));
    $("btn-apply").addEventListener("click", () => applySettings());
    $("btn-revert").addEventListener("click", () => { clearDirty(); fillSettings(); updateControls(); });
    $("banner-close").addEventListener("click", hideBanner);
  }

  // ------------------------------------------------------------------ PID window
  function gainInputs() { return Array.from(document.querySelectorAll("#gains input")); }
  function anyDirty() { return document.querySelectorAll("#gains input.dirty, .pid-row .dirty").length > 0; }
  function anyBad() { return document.querySelectorAll("#gains input.bad, .pid-row input.bad").length > 0; }
  function clearDirty() {
    for (const e of document.querySelectorAll(".pid .dirty, .pid .bad")) e.classList.remove("dirty", "bad");
  }
  function buildGains() {
    const body = $("gains").tBodies[0];
    if (body.rows.length) return;
    for (let j = 0; j < N; j++) {
      const tr = el("tr");
      const td = el("td");
      const sw = el("i");
      sw.style.background = JC[j];
      td.append(sw, document.createTextNode("J" + (j + 1)));
      tr.append(td);
      for (const key of GAIN_KEYS) {
        const c = el("td");
        const inp = el("input");
        inp.type = "number"; inp.min = "0"; inp.step = "any"; inp.inputMode = "decimal";
        inp.dataset.key = key; inp.dataset.j = String(j);
        inp.id = "gain-" + key + "-" + (j + 1);
        inp.setAttribute("aria-label", key + " joint " + (j + 1));
        inp.addEventListener("input", () => { inp.classList.add("dirty"); validate(inp); updateControls(); });
        c.append(inp);
        tr.append(c);
      }
      body.append(tr);
    }
    for (const id of ["servo-hz", "path-hz"]) {
      const inp = $(id);
      inp.addEventListener("input", () => { inp.classList.add("dirty"); validate(inp, true); updateControls(); });
    }
    $("law").addEventListener("change", () => {
      $("law").classList.add("dirty");
      fillGains($("law").value);
      updateUnits($("law").value);
      updateControls();
    });
  }
  function validate(inp, positive) {
    const v = Number(inp.value);
    const ok = inp.value.trim() !== "" && Number.isFinite(v) && (positive ? v > 0 : v >= 0);
    inp.classList.toggle("bad", !ok);
  }
  function setSettings(s) {
    M.settings = s;
    const law = $("law");
    if (!law.options.length) {
      for (const name of s.laws) {
        const o = el("option", null, LAW_NAMES[name] || name);
        o.value = name;
        law.append(o);
      }
    }
    fillSettings(true);
    updateControls();
  }
  function fillSettings(keepDirty) {
    const s = M.settings;
    if (!s) return;
    const law = $("law");
    if (!(keepDirty && law.classList.contains("dirty"))) law.value = s.law;
    for (const [id, v] of [["servo-hz", s.servo_hz], ["path-hz", s.path_hz]]) {
      const inp = $(id);
      if (!(keepDirty && inp.classList.contains("dirty"))) inp.value = String(v);
    }
    fillGains(law.value, keepDirty);
    updateUnits(law.value);
  }
  function fillGains(law, keepDirty) {
    const g = M.settings && M.settings.gains[law];
    if (!g) return;
    for (const inp of gainInputs()) {
      if (keepDirty && inp.classList.contains("dirty")) continue;
      inp.value = String(g[inp.dataset.key][Number(inp.dataset.j)]);
      inp.classList.remove("dirty", "bad");
    }
  }
  function updateUnits(law) {
    const cells = $("gain-units").cells;
    const u = GAIN_UNITS[law] || PID_UNITS;
    for (let i = 0; i < 4; i++) cells[i + 1].textContent = u[i];
  }
  function readGains() {
    const g = { kp: [], ki: [], kd: [], kff: [] };
    for (const inp of gainInputs()) g[inp.dataset.key][Number(inp.dataset.j)] = Number(inp.value);
    return g;
  }
  async function applySettings() {
    const st = M.status ? M.status.state : "idle";
    let r;
    if (ACTIVE.has(st)) r = await send("set_gains", { gains: readGains() });
    else {
      r = await send("configure", { law: $("law").value, servo_hz: Number($("servo-hz").value),
        path_hz: Number($("path-hz").value), gains: readGains() });
    }
    if (r.ok) clearDirty();
    updateControls();
    return r;
  }

  // ------------------------------------------------------------------ events and banner
  let bannerSticky = false;
  function showBanner(text, severity, sticky) {
    const b = $("banner");
    $("banner-text").textContent = text;
    b.dataset.severity = severity || "bad";
    b.hidden = false;
    bannerSticky = !!sticky;
  }
  function hideBanner() { $("banner").hidden = true; bannerSticky = false; }
  function emptyEvents() {
    const body = $("events").tBodies[0];
    if (body.rows.length) return;
    const tr = el("tr", "empty");
    const td = el("td", null, "no events in this run");
    td.colSpan = 4;
    tr.append(td);
    body.append(tr);
    $("event-count").textContent = "none";
  }
  function addEvents(list) {
    const body = $("events").tBodies[0];
    const empty = body.querySelector("tr.empty");
    if (empty) empty.remove();
    for (const ev of list) {
      M.events.push(ev);
      const tr = el("tr", ev.severity);
      tr.dataset.kind = ev.kind;
      tr.append(el("td", "num", fmt(ev.t, 3)));
      const kind = el("td");
      kind.append(el("span", null, ev.kind));
      tr.append(kind, el("td", "num", ev.joint ? "J" + ev.joint : ""), el("td", null, ev.message));
      body.insertBefore(tr, body.firstChild);
      if (ev.severity === "bad") {
        const what = ev.kind === "stop" ? "Controlled stop" : ev.kind.replace(/_/g, " ");
        const why = ev.message.replace(/^controlled stop:\s*/, "");
        showBanner(what + " at t = " + fmt(ev.t, 3) + " s — " + why, "bad");
        D.marks.push({ t: ev.t, kind: ev.kind });
      } else if (ev.kind === "gains_changed") {
        D.marks.push({ t: ev.t, kind: ev.kind });
      }
    }
    while (body.rows.length > MAX_EVENT_ROWS) body.deleteRow(body.rows.length - 1);
    const n = M.status && M.status.events ? Math.max(M.status.events, M.events.length) : M.events.length;
    $("event-count").textContent = n + (n === 1 ? " event" : " events");
    dirtyPlots = true;
  }

  // ------------------------------------------------------------------ drives (backend status)
  function setBackend(b) {            // drawn in the next drawing frame (it may come often)
    M.backend = b;
    dirtyDrives = true;
  }
  function drawBackend() {
    const b = M.backend;
    const card = $("drives");
    if (!b || typeof b !== "object") { card.hidden = true; return; }
    card.hidden = false;
    const scalars = $("drives-scalars");
    scalars.textContent = "";
    for (const [key, value] of Object.entries(b)) {
      if (key === "drives" || (value !== null && typeof value === "object")) continue;
      const box = el("div", "scalar");
      box.append(el("b", null, key.replace(/_/g, " ")));
      if (/load/i.test(key) && typeof value === "number") {
        const pct = value <= 1 ? value * 100 : value;
        box.append(el("span", null, pct.toFixed(1) + " %"));
        const m = el("div", "meter" + (pct > 80 ? " hot" : ""));
        const fill = el("div");
        fill.style.transform = bar01(pct / 100);
        m.append(fill);
        box.append(m);
      } else box.append(el("span", null, typeof value === "number" ? fmt(value) : String(value)));
      scalars.append(box);
    }
    const tbl = $("drives-table");
    tbl.textContent = "";
    const drives = Array.isArray(b.drives) ? b.drives.filter((d) => d && typeof d === "object") : [];
    tbl.hidden = drives.length === 0;
    if (!drives.length) return;
    const keys = [];
    for (const d of drives) for (const k of Object.keys(d)) if (!keys.includes(k)) keys.push(k);
    const head = el("tr");
    for (const k of keys) head.append(el("th", null, k.replace(/_/g, " ")));
    tbl.append(head);
    for (const d of drives) {
      const tr = el("tr");
      for (const k of keys) {
        const v = d[k];
        const text = v === null || v === undefined || v === "" ? "–" : typeof v === "number" ? fmt(v) : String(v);
        const td = el("td", typeof v === "number" ? "num" : null, text);
        const s = String(v || "").toUpperCase();
        if (/FAULT/.test(s) && !/NO FAULT/.test(s)) td.className = "state-bad";
        else if (/OPERATION.ENABLED/.test(s)) td.className = "state-ok";
        else if (/emcy|error/i.test(k) && v) td.className = "state-warn";
        tr.append(td);
      }
      tbl.append(tr);
    }
  }

  // ------------------------------------------------------------------ 3-D view
  const arm = (function () {
    const canvas = $("arm3d");
    const ctx = canvas.getContext("2d", { alpha: false });
    let background = null;
    const views = { iso: [-52, 24], front: [-90, 4], side: [0, 4], top: [-90, 89] };
    const cam = { az: -52, el: 24, dist: 3, target: [0, 0, 0.3], fov: 34 * Math.PI / 180 };
    let reach = 1, zGround = 0, framed = false, W = 1, H = 1, dpr = 1;
    let pos = [0, 0, 0], right = [1, 0, 0], up = [0, 0, 1], fwd = [0, 1, 0], focal = 1;

    function configure(r) { reach = r || 1; framed = false; cam.dist = 1.8 * reach; }
    function frameTo(points) {
      let lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
      for (const p of points) for (let i = 0; i < 3; i++) { lo[i] = Math.min(lo[i], p[i]); hi[i] = Math.max(hi[i], p[i]); }
      cam.target = [0, 0, 0.5 * (lo[2] + hi[2])];
      zGround = Math.min(0, lo[2]);
      framed = true;
    }
    function setView(name) {
      const v = views[name] || views.iso;
      cam.az = v[0]; cam.el = v[1]; cam.dist = 1.8 * reach;
      for (const b of document.querySelectorAll(".seg button")) b.classList.toggle("on", b.dataset.view === name);
      interact();
    }
    function basis() {
      const a = cam.az * Math.PI / 180, e = cam.el * Math.PI / 180;
      const dir = [Math.cos(e) * Math.cos(a), Math.cos(e) * Math.sin(a), Math.sin(e)];
      pos = [cam.target[0] + cam.dist * dir[0], cam.target[1] + cam.dist * dir[1], cam.target[2] + cam.dist * dir[2]];
      fwd = [-dir[0], -dir[1], -dir[2]];
      let r = [fwd[1], -fwd[0], 0];                 // fwd × z
      const rn = Math.hypot(r[0], r[1]);
      r = rn < 1e-9 ? [Math.sin(a), -Math.cos(a), 0] : [r[0] / rn, r[1] / rn, 0];
      right = r;
      up = [r[1] * fwd[2] - r[2] * fwd[1], r[2] * fwd[0] - r[0] * fwd[2], r[0] * fwd[1] - r[1] * fwd[0]];
      focal = 0.5 * H / Math.tan(cam.fov / 2);
    }
    function P(p) {
      const v0 = p[0] - pos[0], v1 = p[1] - pos[1], v2 = p[2] - pos[2];
      const z = Math.max(1e-3, v0 * fwd[0] + v1 * fwd[1] + v2 * fwd[2]);
      const s = focal / z;
      return [W / 2 + (v0 * right[0] + v1 * right[1] + v2 * right[2]) * s,
        H / 2 - (v0 * up[0] + v1 * up[1] + v2 * up[2]) * s, z];
    }
    function resize() {
      dpr = window.devicePixelRatio || 1;
      W = Math.max(1, canvas.clientWidth); H = Math.max(1, canvas.clientHeight);
      canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
      background = ctx.createRadialGradient(W / 2, H * 0.35, 0, W / 2, H * 0.35, Math.max(W, H) * 0.75);
      background.addColorStop(0, "#ffffff");
      background.addColorStop(0.6, "#f3f5f8");
      background.addColorStop(1, "#e9edf2");
      resized();                                     // a resized canvas is blank: draw now
    }
    function line(a, b, colour, width, dash, c) {
      c = c || ctx;
      const p = P(a), q = P(b);
      c.strokeStyle = colour; c.lineWidth = width; c.setLineDash(dash || []);
      c.beginPath(); c.moveTo(p[0], p[1]); c.lineTo(q[0], q[1]); c.stroke();
    }
    function polyline(points, colour, width, dash, alpha) {
      if (points.length < 2) return;
      ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash || []);
      ctx.globalAlpha = alpha === undefined ? 1 : alpha;
      ctx.beginPath();
      let p = P(points[0]);
      ctx.moveTo(p[0], p[1]);
      for (let i = 1; i < points.length; i++) { p = P(points[i]); ctx.lineTo(p[0], p[1]); }
      ctx.stroke();
      ctx.globalAlpha = 1;
    }
    // The scene behind the arm (background, ground grid, world axes, both tool paths) is
    // kept in an offscreen canvas: redrawn whole only when the camera, the size or the
    // run changes, the tool paths extended by their new points otherwise. Each drawing
    // of the arm copies it and draws the stick figure on top: a copy costs far less
    // than filling the gradient and stroking thousands of path points again (Chromium
    // rasterises a 2-D canvas in software here, and shares the machine with the loop).
    const scene = document.createElement("canvas");
    const sctx = scene.getContext("2d", { alpha: false });
    const TRAILS = [  // [data key, colour, width, dash]: opaque, so extensions join cleanly
      ["trailRef", "#8a8f94", 1.4, [5, 4]],
      ["trail", TOOL, 2.2, []],
    ];
    let sceneKey = "";
    const drawnTo = { trail: 0, trailRef: 0 }, dashAt = { trail: 0, trailRef: 0 };
    function sceneBase() {
      if (scene.width !== canvas.width || scene.height !== canvas.height) {
        scene.width = canvas.width; scene.height = canvas.height;
      }
      sctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      sctx.fillStyle = background || "#f3f5f8";
      sctx.fillRect(0, 0, W, H);
      const ext = 1.15 * reach;
      const step = niceStep(2 * ext, 8);
      const n = Math.ceil(ext / step);
      sctx.lineCap = "butt";
      for (let i = -n; i <= n; i++) {
        const c = i * step;
        const major = i === 0;
        line([c, -n * step, zGround], [c, n * step, zGround], major ? "#c3c9d1" : "#dde1e6", 1, null, sctx);
        line([-n * step, c, zGround], [n * step, c, zGround], major ? "#c3c9d1" : "#dde1e6", 1, null, sctx);
      }
      // world axes at the base
      const L = 0.22 * reach;
      for (let a = 0; a < 3; a++) {
        const tip = [0, 0, zGround]; tip[a] += L;
        line([0, 0, zGround], tip, AXIS[a], 1.5, [4, 3], sctx);
      }
      sctx.setLineDash([]);
      sctx.fillStyle = "#9aa0a6"; sctx.font = "11px sans-serif";
      const lab = P([n * step, 0, zGround]);
      sctx.fillText(step.toFixed(step < 0.1 ? 2 : 1) + " m grid", lab[0] + 4, lab[1]);
      drawnTo.trail = drawnTo.trailRef = 0;
      dashAt.trail = dashAt.trailRef = 0;
    }
    function sceneTrails() {
      sctx.lineCap = "round"; sctx.lineJoin = "round";
      for (const [key, colour, width, dash] of TRAILS) {
        const pts = D[key];
        const from = Math.max(0, drawnTo[key] - 1);
        if (pts.length - from < 2) continue;
        // a full redraw of a long path thins it to about 4000 segments; extensions are short
        const step = from === 0 ? Math.max(1, Math.floor(pts.length / 4000)) : 1;
        sctx.strokeStyle = colour; sctx.lineWidth = width; sctx.setLineDash(dash);
        sctx.lineDashOffset = dashAt[key];
        sctx.beginPath();
        let p = P(pts[from]), len = 0;
        sctx.moveTo(p[0], p[1]);
        for (let i = from + step; i < pts.length + step - 1; i += step) {
          const q = P(pts[Math.min(i, pts.length - 1)]);
          len += Math.hypot(q[0] - p[0], q[1] - p[1]);
          sctx.lineTo(q[0], q[1]);
          p = q;
        }
        sctx.stroke();
        dashAt[key] += len;   // the dashes go on where the last extension ended
        drawnTo[key] = pts.length;
      }
      sctx.setLineDash([]);
    }
    function drawScene() {
      const key = [cam.az, cam.el, cam.dist, cam.target.join(), W, H, dpr, reach, zGround,
        String(background !== null), D.trailVersion].join();
      if (key !== sceneKey || D.trail.length < drawnTo.trail || D.trailRef.length < drawnTo.trailRef) {
        sceneKey = key;
        sceneBase();
      }
      sceneTrails();
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.drawImage(scene, 0, 0);
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    }
    function draw() {
      const pose = M.pose;
      if (pose && !framed) frameTo(pose.points);
      basis();
      drawScene();
      ctx.lineCap = "round"; ctx.lineJoin = "round";
      if (!pose) {
        ctx.fillStyle = "#80868b"; ctx.font = "14px sans-serif"; ctx.textAlign = "center";
        ctx.fillText("waiting for a run: press Start", W / 2, H / 2);
        ctx.textAlign = "left";
        M.drawn3d++;
        return;
      }
      const pts = pose.points;
      // shadow on the ground
      polyline(pts.map((p) => [p[0], p[1], zGround]), "#202124", 7, [], 0.12);
      // links: a dark tube with a light core
      polyline(pts, "#37474f", 8, []);
      polyline(pts, "#90a4ae", 3, []);
      // joint frames: x, y, z
      const frames = pose.frames;
      for (let f = 0; f < frames.length; f++) {
        const r = frames[f];
        const o = [r[0], r[1], r[2]];
        const L = (f === frames.length - 1 ? 0.14 : 0.085) * reach;
        for (let a = 0; a < 3; a++) {
          const d = [r[3 + 3 * a], r[4 + 3 * a], r[5 + 3 * a]];
          line(o, [o[0] + L * d[0], o[1] + L * d[1], o[2] + L * d[2]], AXIS[a], f === frames.length - 1 ? 2.4 : 1.6);
        }
      }
      // joints: frame i-1's origin carries joint i's axis
      ctx.setLineDash([]);
      const labels = [];
      for (let j = 0; j < N && j < frames.length; j++) {
        const p = P([frames[j][0], frames[j][1], frames[j][2]]);
        const same = labels.filter((l) => Math.hypot(l[0] - p[0], l[1] - p[1]) < 6).length;
        const r = 6.5 + 3 * same;                      // coincident joints (a spherical wrist): rings
        ctx.beginPath(); ctx.arc(p[0], p[1], r, 0, 2 * Math.PI);
        if (same) { ctx.lineWidth = 3; ctx.strokeStyle = JC[j]; ctx.stroke(); }
        else {
          ctx.fillStyle = JC[j]; ctx.fill();
          ctx.lineWidth = 2; ctx.strokeStyle = "#fff"; ctx.stroke();
        }
        ctx.fillStyle = "#3c4043"; ctx.font = "600 11px sans-serif";
        ctx.fillText("J" + (j + 1), p[0] + 11, p[1] - 6 + 12 * same);
        labels.push(p);
      }
      const tool = P(pts[pts.length - 1]);
      ctx.beginPath(); ctx.arc(tool[0], tool[1], 4.5, 0, 2 * Math.PI);
      ctx.fillStyle = TOOL; ctx.fill();
      M.drawnPose = { seq: pose.seq, k: pose.k, t: pose.t, points: pts };
      M.drawn3d++;
      readout(pose);
    }
    // drawn on the canvas, not in an element over it: it changes with every drawing, and
    // a changed element would cost the frame a style, layout and paint pass
    function readout(pose) {
      const tp = pose.points[pose.points.length - 1];
      let emax = 0, jmax = 0;
      if (M.latest) for (let j = 0; j < N; j++) if (Math.abs(M.latest.e[j]) > emax) { emax = Math.abs(M.latest.e[j]); jmax = j; }
      const lines = ["t = " + fmt(pose.t, 3) + " s",
        "tool  x " + fmt(tp[0], 3) + "  y " + fmt(tp[1], 3) + "  z " + fmt(tp[2], 3) + " m",
        "max |e| " + fmt(emax * 1e3, 3) + " " + eUnit(jmax) + " (J" + (jmax + 1) + ")"];
      M.readout = lines.join("\n");
      ctx.font = "11.5px sans-serif";
      const w = Math.max(...lines.map((l) => ctx.measureText(l).width)) + 18, lh = 17;
      const x = W - 10 - w, y = 8;
      ctx.fillStyle = "rgba(255,255,255,0.85)";
      ctx.beginPath();
      if (ctx.roundRect) ctx.roundRect(x, y, w, lines.length * lh + 10, 6); else ctx.rect(x, y, w, lines.length * lh + 10);
      ctx.fill();
      ctx.fillStyle = "#3c4043"; ctx.textAlign = "right"; ctx.textBaseline = "top";
      lines.forEach((l, i) => ctx.fillText(l, W - 19, y + 6 + i * lh));
      ctx.textAlign = "left"; ctx.textBaseline = "alphabetic";
    }
    // interaction
    let drag = null;
    canvas.addEventListener("pointerdown", (ev) => { drag = [ev.clientX, ev.clientY]; canvas.setPointerCapture(ev.pointerId); });
    canvas.addEventListener("pointermove", (ev) => {
      if (!drag) return;
      cam.az -= (ev.clientX - drag[0]) * 0.4;
      cam.el = Math.max(-5, Math.min(89, cam.el + (ev.clientY - drag[1]) * 0.3));
      drag = [ev.clientX, ev.clientY];
      interact();
    });
    canvas.addEventListener("pointerup", () => { drag = null; });
    canvas.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      cam.dist = Math.max(0.3 * reach, Math.min(8 * reach, cam.dist * Math.exp(ev.deltaY * 0.001)));
      interact();
    }, { passive: false });
    canvas.addEventListener("dblclick", () => setView("iso"));
    for (const b of document.querySelectorAll(".seg button")) b.addEventListener("click", () => setView(b.dataset.view));
    return { configure, draw, resize, setView, camera: cam };
  })();

  // ------------------------------------------------------------------ strip charts
  const joints = [];
  function buildJoints() {
    const grid = $("joint-grid");
    if (grid.children.length) return;
    for (let j = 0; j < N; j++) {
      const box = el("div", "joint");
      box.style.setProperty("--jc", JC[j]);
      const head = el("div", "joint-head");
      const type = M.hello.robot.joints[j].type;
      head.append(el("b", null, "J" + (j + 1)), el("span", "jt", type === "P" ? "prismatic" : "revolute"));
      const vals = el("span", "vals");
      const vq = el("span", null, "q –"), ve = el("span", null, "e –");
      vals.append(vq, ve);
      head.append(vals);
      const util = el("div", "util");
      const meter = el("div", "meter");
      const fill = el("div");
      meter.append(fill);
      const ut = el("span", null, "τ –");
      util.append(el("span", null, "torque"), meter, ut);
      const canvas = el("canvas");
      canvas.id = "plot-j" + (j + 1);
      box.append(head, util, canvas);
      grid.append(box);
      joints.push({ box, canvas, ctx: canvas.getContext("2d", { alpha: false }), vq, ve, fill, meter, ut,
        W: 1, H: 1, dpr: 1, text: "", visible: true });
      inView.observe(box);
    }
    resizePlots();
  }
  // Plots scrolled out of the window are not drawn (nobody sees them, and each costs the
  // machine as much as a visible one); they are drawn again as they come into view.
  const inView = new IntersectionObserver((entries) => {
    let back = false;
    for (const en of entries) {
      if (en.target === $("arm3d")) {
        if (en.isIntersecting && !armInView) back = true;
        armInView = en.isIntersecting;
        continue;
      }
      const p = joints.find((q) => q.box === en.target);
      if (!p) continue;
      if (en.isIntersecting && !p.visible) back = true;
      p.visible = en.isIntersecting;
    }
    if (back) resized();
  });
  let armInView = true;
  function resizePlots() {
    for (const p of joints) {
      p.dpr = window.devicePixelRatio || 1;
      p.W = Math.max(1, p.canvas.clientWidth); p.H = Math.max(1, p.canvas.clientHeight);
      const w = Math.round(p.W * p.dpr), h = Math.round(p.H * p.dpr);
      if (p.canvas.width !== w || p.canvas.height !== h) { p.canvas.width = w; p.canvas.height = h; }
      p.visible = true;  // until the observer says otherwise: the window may have grown
    }
    resized();
  }
  function lowerBound(arr, x) {
    let lo = 0, hi = arr.length;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (arr[mid] < x) lo = mid + 1; else hi = mid; }
    return lo;
  }
  function drawPlots() {
    if (!M.hello) return;
    const n = D.t.length;
    const t0 = n ? D.t[0] : 0, tl = n ? D.t[n - 1] : 0;
    const xa = tl - t0 < WINDOW ? t0 : tl - WINDOW, xb = xa + WINDOW;
    const i0 = Math.max(0, lowerBound(D.t, xa) - 1);
    let drawn = 0;
    for (let j = 0; j < N; j++) if (joints[j].visible) { drawJoint(j, i0, n, xa, xb); drawn++; }
    if (drawn) { M.plotT = n ? tl : null; M.drawnPlots++; }
  }
  // The numbers on the page (each joint's q, e and torque, the clock, the progress bar):
  // written once a second, in a drawing frame. Digits that change five times a second
  // cannot be read anyway, and every changed element costs the frame a style, layout
  // and paint pass (measured with two tabs: 14 -> 10 % of a core without them).
  function drawText() {
    if (!M.hello) return;
    const n = D.t.length;
    for (let j = 0; j < N; j++) if (joints[j].visible) jointText(j, n);
    if (M.latest) {
      const text = "t = " + M.latest.t.toFixed(3) + " s";
      const now = $("now");
      if (now.textContent !== text) now.textContent = text;
      // the sample the clock shows (for tests and scripts): written with it, not per frame
      // (a changed attribute would cost a frame of its own: style, paint, composite)
      now.dataset.t = String(M.latest.t);
      now.dataset.k = String(M.latest.k);
      now.dataset.q = JSON.stringify(M.latest.q);
      updateProgress();
    }
    M.drawnText++;
  }
  function drawJoint(j, i0, n, xa, xb) {
    const p = joints[j];
    const ctx = p.ctx;
    ctx.setTransform(p.dpr, 0, 0, p.dpr, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, p.W, p.H);
    const left = 46, rightPad = 6, top = 4, bottom = 16, gap = 8;
    const ph = (p.H - top - bottom - 2 * gap) / 3;
    const x = (t) => left + (t - xa) / (xb - xa) * (p.W - left - rightPad);
    const qs = qScale(j), tauMax = M.hello.robot.joints[j].tau_max;
    const panes = [
      { name: qUnit(j), series: [[D.qref, qs, "#202124", [4, 3], 1.1], [D.q, qs, JC[j], [], 1.6]] },
      { name: eUnit(j), series: [[D.e, 1e3, JC[j], [], 1.4]], zero: true },
      { name: tauUnit(j), series: [[D.tau, 1, JC[j], [], 1.4]], zero: true, limit: tauMax, sat: true },
    ];
    for (let k = 0; k < 3; k++) {
      const pane = panes[k];
      const y0 = top + k * (ph + gap);
      let lo = Infinity, hi = -Infinity;
      for (const [arr, sc] of pane.series) {
        for (let i = i0; i < n; i++) { const v = arr[i][j] * sc; if (v < lo) lo = v; if (v > hi) hi = v; }
      }
      if (pane.zero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
      if (!Number.isFinite(lo)) { lo = -1; hi = 1; }
      let showLimit = false;
      if (pane.limit && Number.isFinite(pane.limit)) {
        const span = Math.max(Math.abs(lo), Math.abs(hi));
        if (pane.limit <= 2.5 * Math.max(span, 1e-9)) { showLimit = true; lo = Math.min(lo, -pane.limit); hi = Math.max(hi, pane.limit); }
      }
      if (hi - lo < 1e-9) { const c = 0.5 * (hi + lo); const d = Math.max(1e-6, Math.abs(c) * 0.05 + 1e-3); lo = c - d; hi = c + d; }
      const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
      const y = (v) => y0 + ph - (v - lo) / (hi - lo) * ph;
      // frame and grid
      ctx.fillStyle = "#fbfbfc"; ctx.fillRect(left, y0, p.W - left - rightPad, ph);
      ctx.strokeStyle = "#e3e5e8"; ctx.lineWidth = 1; ctx.setLineDash([]);
      ctx.strokeRect(left + 0.5, y0 + 0.5, p.W - left - rightPad - 1, ph - 1);
      const step = niceStep(hi - lo, 3);
      ctx.font = "10px sans-serif"; ctx.fillStyle = "#80868b"; ctx.textAlign = "right"; ctx.textBaseline = "middle";
      for (let v = Math.ceil(lo / step) * step; v <= hi; v += step) {
        const yy = Math.round(y(v)) + 0.5;
        ctx.strokeStyle = "#eceef1"; ctx.beginPath(); ctx.moveTo(left, yy); ctx.lineTo(p.W - rightPad, yy); ctx.stroke();
        ctx.fillText(tickLabel(v, step), left - 4, yy);
      }
      ctx.save();
      ctx.translate(9, y0 + ph / 2); ctx.rotate(-Math.PI / 2);
      ctx.textAlign = "center"; ctx.fillStyle = "#5f6368"; ctx.font = "600 10px sans-serif";
      ctx.fillText(["q", "e", "τ"][k] + " (" + pane.name + ")", 0, 0);
      ctx.restore();
      ctx.save();
      ctx.beginPath(); ctx.rect(left, y0, p.W - left - rightPad, ph); ctx.clip();
      // time grid (every second)
      for (let tt = Math.ceil(xa); tt <= xb; tt += 1) {
        const xx = Math.round(x(tt)) + 0.5;
        ctx.strokeStyle = "#eceef1"; ctx.beginPath(); ctx.moveTo(xx, y0); ctx.lineTo(xx, y0 + ph); ctx.stroke();
      }
      if (pane.sat) {                                 // clipped intervals
        ctx.fillStyle = "rgba(197,34,31,0.16)";
        let s = -1;
        for (let i = i0; i <= n; i++) {
          const on = i < n && (D.sat[i] >> j) & 1;
          if (on && s < 0) s = i;
          if (!on && s >= 0) { ctx.fillRect(x(D.t[s]), y0, Math.max(1, x(D.t[i - 1]) - x(D.t[s])), ph); s = -1; }
        }
      }
      if (pane.zero) {
        ctx.strokeStyle = "#bdc1c6"; ctx.beginPath(); ctx.moveTo(left, y(0)); ctx.lineTo(p.W, y(0)); ctx.stroke();
      }
      if (showLimit) {
        ctx.strokeStyle = LIMIT; ctx.setLineDash([5, 3]); ctx.lineWidth = 1;
        for (const v of [pane.limit, -pane.limit]) { ctx.beginPath(); ctx.moveTo(left, y(v)); ctx.lineTo(p.W, y(v)); ctx.stroke(); }
        ctx.setLineDash([]);
      }
      for (const mark of D.marks) {                   // stops, faults, gain changes
        if (mark.t < xa || mark.t > xb) continue;
        ctx.strokeStyle = mark.kind === "gains_changed" ? "#1a73e8" : LIMIT;
        ctx.setLineDash([2, 2]);
        ctx.beginPath(); ctx.moveTo(x(mark.t), y0); ctx.lineTo(x(mark.t), y0 + ph); ctx.stroke();
        ctx.setLineDash([]);
      }
      for (const [arr, sc, colour, dash, width] of pane.series) {
        ctx.strokeStyle = colour; ctx.lineWidth = width; ctx.setLineDash(dash);
        ctx.beginPath();
        for (let i = i0; i < n; i++) {
          const xx = x(D.t[i]), yy = y(arr[i][j] * sc);
          if (i === i0) ctx.moveTo(xx, yy); else ctx.lineTo(xx, yy);
        }
        ctx.stroke();
      }
      ctx.setLineDash([]);
      ctx.restore();
      if (pane.limit && !showLimit && Number.isFinite(pane.limit)) {
        ctx.textAlign = "right"; ctx.textBaseline = "top"; ctx.fillStyle = LIMIT; ctx.font = "10px sans-serif";
        ctx.fillText("limit ±" + fmt(pane.limit, 1) + " " + pane.name + " (off scale)", p.W - rightPad - 4, y0 + 3);
      }
    }
    // time axis
    ctx.fillStyle = "#80868b"; ctx.font = "10px sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (let tt = Math.ceil(xa); tt <= xb; tt += 1) ctx.fillText(tt + " s", x(tt), p.H - bottom + 3);
  }
  function jointText(j, n) {
    const p = joints[j];
    if (n) {                                          // header values: write only changes
      const q = D.q[n - 1][j], e = D.e[n - 1][j], tau = D.tau[n - 1][j];
      const lim = M.hello.robot.joints[j].tau_max;
      const pct = Number.isFinite(lim) && lim > 0 ? 100 * Math.abs(tau) / lim : 0;
      const vq = "q " + fmt(q * qScale(j), 2) + " " + qUnit(j);
      const ve = "e " + fmt(e * 1e3, 3) + " " + eUnit(j);
      const ut = fmt(tau, 2) + " " + tauUnit(j) + " · " + pct.toFixed(0) + " % of ±" + fmt(lim, 1);
      const width = bar01(pct / 100);
      if (p.text !== vq + ve + ut + width) {
        p.text = vq + ve + ut + width;
        p.vq.textContent = vq; p.ve.textContent = ve; p.ut.textContent = ut;
        p.fill.style.transform = width;
        p.fill.style.background = JC[j];
      }
      p.meter.classList.toggle("hot", pct >= 99.9);
      p.box.classList.toggle("clipping", ((D.sat[n - 1] >> j) & 1) === 1);
    }
  }

  // ------------------------------------------------------------------ render loop
  // The browser shares the machine with the control loop, and in Chromium without a GPU
  // every animation frame that changes anything costs a fixed toll (style, paint, commit,
  // rasterising and compositing the page) that is larger than the drawing itself:
  // measured here, a frame that draws one plot costs nearly as much as one that draws all
  // six, and clipping the 3-D view to a corner saved a third of its cost. So the page
  // draws in frames at most DRAW_MS apart (the arm, when its pose changed) and draws the
  // plots (with the clock) in every other one of them, PLOT_MS apart: one frame per
  // DRAW_MS at most, never a frame of its own for the plots (measured with two tabs:
  // 26 % of a core before, when the arm and the plots had frames of their own at up to
  // 10 and 5 Hz, 12 % after). Nothing is drawn while nothing changed (no animation loop),
  // while the tab is hidden or where a part is scrolled away. Dragging the camera
  // redraws the arm at once: it is what the operator watches move under the mouse.
  //
  // The drawing budget: the frames that draw the arm or the plots may take at most
  // BUDGET of the tab's time. A frame's cost is measured from the start of its drawing to
  // a message posted at its end, which runs once the browser has finished the frame on
  // the page's thread (style, layout, paint and the commit to the compositor, which
  // waits for the canvases' bitmaps): what the frame costs the machine, not only the
  // drawing calls, which were a quarter of it here (two tabs, 1400 x 900, no GPU:
  // 13-25 % of a core while the script's drawing counted 2-4 ms a frame). When a frame
  // costs more than BUDGET of DRAW_MS (a slow or busy machine, a large window), the
  // frames move further apart, up to MAX_DRAW_MS, the plots staying at every other
  // frame; the page then draws less often, never more.
  const DRAW_MS = 200, PLOT_MS = 400, TEXT_MS = 1000, SLACK_MS = 20;  // SLACK: timer, frame
  // A part's cost is the median of its last COSTS drawings: a one-off (the first
  // drawing, a scene rebuilt after a resize or a camera move) does not stretch the
  // intervals for long.
  const BUDGET = 0.02, MAX_DRAW_MS = 500, COSTS = 5;
  let drawMs = DRAW_MS, plotMs = PLOT_MS;
  // whole frames (drawing to the frame's end): with the arm only, and with the plots
  const costs = { arm: [], plots: [] };
  function cost(key, ms) {
    const c = costs[key];
    c.push(ms);
    if (c.length > COSTS) c.shift();
  }
  function median(c) {
    if (!c.length) return 0;
    const s = c.slice().sort((a, b) => a - b);
    return s[(s.length - 1) >> 1];
  }
  function budget() {                                // after a frame: the next intervals
    // the plots are in every other frame: a frame costs on average half of each kind
    const a = median(costs.arm), p = median(costs.plots);
    const perFrame = costs.arm.length && costs.plots.length ? (a + p) / 2 : Math.max(a, p);
    drawMs = Math.min(MAX_DRAW_MS, Math.max(DRAW_MS, perFrame / BUDGET));
    plotMs = 2 * drawMs;
    M.drawMs = drawMs;
  }
  // The end of a frame: a message posted while drawing is handled in a task of its own,
  // after the browser's work on the frame that the drawing started.
  const frameEnd = new MessageChannel();
  let frameAt = 0, frameKind = "";
  frameEnd.port1.onmessage = () => {
    const ms = performance.now() - frameAt;
    M.msFrames += ms; M.framesMeasured++;
    cost(frameKind, ms);
    budget();
  };
  function measureFrame(t0, kind) { frameAt = t0; frameKind = kind; frameEnd.port2.postMessage(0); }
  let dirty3d = true, dirtyPlots = true, dirtyDrives = false, lastDraw = -1e9, lastPlot = -1e9;
  let dirtyText = true, urgentText = false, lastText = -1e9;
  let scheduled = false, timer = 0, timerAt = 0, urgent3d = false, urgentPlots = false;
  function schedule() {                              // draw in the next animation frame
    if (scheduled) return;
    scheduled = true;
    requestAnimationFrame(render);
  }
  function interact() { dirty3d = urgent3d = true; schedule(); }  // the camera moved: now
  function resized() {
    dirty3d = urgent3d = dirtyPlots = urgentPlots = dirtyText = urgentText = true;
    schedule();
  }
  function kick() {                                  // new data: draw when due
    if (scheduled) return;
    const frame = lastDraw + drawMs;
    let at = (dirty3d && armInView) || dirtyPlots || dirtyDrives ? frame : Infinity;
    if (dirtyText) at = Math.min(at, Math.max(frame, lastText + TEXT_MS - drawMs / 2));
    if (at === Infinity || (timer && timerAt <= at)) return;  // nothing new, or timed
    if (timer) clearTimeout(timer);                  // something is due sooner now
    timer = 0;
    const wait = at - SLACK_MS - performance.now();
    if (wait <= 0) { schedule(); return; }
    timerAt = at;
    timer = setTimeout(() => { timer = 0; schedule(); }, wait);
  }
  function render() {
    scheduled = false;
    if (document.hidden) return;                     // visibilitychange draws on return
    const now = performance.now();                   // the clock kick() waited on
    const due = now - lastDraw >= drawMs - SLACK_MS;
    const arm3d = dirty3d && armInView && (urgent3d || due);
    // plots: in a drawing frame once plotMs are nearly over (every other one), or at
    // once in a frame without the arm (scrolled away: it would not draw anyway)
    const plots = dirtyPlots && (urgentPlots || (due &&
      (now - lastPlot >= plotMs - drawMs / 2 || !(dirty3d && armInView))));
    const text = dirtyText &&
      (urgentText || (due && now - lastText >= TEXT_MS - drawMs / 2 - SLACK_MS));
    if (due && (arm3d || plots || dirtyDrives || text)) lastDraw = now;
    const f0 = performance.now();
    if (arm3d) {
      dirty3d = urgent3d = false;
      const t0 = performance.now(); arm.draw();
      M.ms3d += performance.now() - t0;
    }
    if (plots) {
      dirtyPlots = urgentPlots = false; lastPlot = now;
      const t0 = performance.now(); drawPlots();
      M.msPlots += performance.now() - t0;
    }
    if (arm3d || plots) measureFrame(f0, plots ? "plots" : "arm");
    if (dirtyDrives && due) { dirtyDrives = false; drawBackend(); }
    if (text) { dirtyText = urgentText = false; lastText = now; drawText(); }
    M.renders++;
    kick();
  }
  document.addEventListener("visibilitychange", () => {
    if (!document.hidden) { dirty3d = dirtyPlots = dirtyText = true; schedule(); }
  });
  function start() {
    wireButtons();
    emptyEvents();
    arm.resize();
    inView.observe($("arm3d"));
    window.addEventListener("resize", () => { armInView = true; arm.resize(); resizePlots(); });
    $("viewonly").hidden = !!token;
    setConn();
    hideBanner();
    connect();
    schedule();
  }
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", start);
  else start();
})();
