// hyd-rig control desk page. The desk sends SI units; this page converts for display only
// (m -> mm / µm, Pa -> bar). Every button is a request the desk passes to the node that owns it.
"use strict";

const M_TO_MM = 1e3, M_TO_UM = 1e6, PA_TO_BAR = 1e-5;
const $ = (id) => document.getElementById(id);
let ws = null, hello = null, safety = {}, paused = false, jogTimer = null, jogPage = false;
let pending = null, drawn = 0, drawnAt = performance.now(), lastFrame = null, frameBytes = 0;
let limitBar = null, drawMs = 0, framesIn = 0;

function send(obj) {
  if (ws && ws.readyState === 1) { ws.send(JSON.stringify(obj)); return true; }
  if (!["jog_release", "frame_ack"].includes(obj.op))   // a request must not vanish unseen
    reply(REPLY_EL[obj.op] || "safety-reply", false, `${obj.op}: not sent, the desk is not connected`);
  return false;
}
function reply(el, ok, text) { const e = $(el); e.textContent = text; e.classList.toggle("refused", !ok); }
const REPLY_EL = { all_stop: "safety-reply", reset: "safety-reply", return_to_start: "safety-reply",
  mode: "safety-reply", manual: "manual-reply", jog: "manual-reply", trajectory: "exp-reply",
  start: "exp-reply", stop: "exp-reply", ident_start: "ident-reply", ident_abort: "ident-reply",
  set_param: "tune-reply", params: "tune-reply", "?": "safety-reply" };

// ------------------------------------------------------------------ connection
function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}/ws`);
  ws.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "good";
                      send({ op: "window", s: Number($("window").value) }); };
  ws.onclose = () => { $("conn").textContent = "disconnected: reconnecting"; $("conn").className = "bad";
                       stopJog(); setTimeout(connect, 1000); };
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "frame") {
      frameBytes = ev.data.length;   // what a frame costs on the wire
      framesIn += 1;
      // the desk sends the next frame only after this (one in flight): acknowledged as it
      // comes, not once drawn -- the page keeps the newest undrawn one only, so none piles up,
      // and the next frame is not a tick late for every animation frame the page waited for
      send({ op: "frame_ack" });
    }
    handle(m);
  };
}

const DRAW_LATE_MS = 150;
function handle(m) {
  // drawn at the browser's next animation frame, the newest frame only: a browser that cannot
  // paint every frame (software rendering, a busy CPU) paints fewer instead of falling behind
  // (drawing each as it came saturated a headless page's main thread: clicks waited seconds)
  // -- or after DRAW_LATE_MS if no animation frame came by then: a headless page once had
  // none for over 10 s while its frames kept coming, and its numbers stood still meanwhile
  if (m.type === "frame") {
    const idle = pending === null; pending = m;
    if (idle) { requestAnimationFrame(draw); setTimeout(draw, DRAW_LATE_MS); }
  }
  else if (m.type === "state") showState(m);
  else if (m.type === "hello") setUp(m);
  else if (m.type === "reply") {
    reply(REPLY_EL[m.op] || "safety-reply", m.ok, `${m.op}: ${m.message}`);
    if (m.op === "set_param" && m.ok) reply("tune-reply", true, `${m.name}: set`);
  }
  else if (m.type === "reference") showReference(m.status);
  else if (m.type === "ident") showIdent(m);
  else if (m.type === "params") showParams(m);
}

// ------------------------------------------------------------------ set-up
function setUp(m) {
  hello = m;
  makeCharts();   // the error chart's band lines carry the requirement's value
  const modes = $("modes"); modes.innerHTML = "";
  for (const md of m.modes) {
    const b = document.createElement("button");
    b.id = `mode-${md.n}`; b.textContent = `${md.n} ${md.name}`;
    b.onclick = () => send({ op: "mode", n: md.n });
    modes.appendChild(b);
  }
  const sel = $("trajectory"); sel.innerHTML = "";
  for (const t of m.trajectories) { const o = document.createElement("option"); o.textContent = t; sel.appendChild(o); }
  const tn = $("tune-node"); tn.innerHTML = "";
  for (const n of m.tunable) { const o = document.createElement("option"); o.textContent = n; tn.appendChild(o); }
  send({ op: "params", node: tn.value });
  showState({ safety: {} });
}

// ------------------------------------------------------------------ safety
const stateLog = [];   // the last states shown, with when (for a look into a page that shows one)
function showState(m) {
  safety = m.safety || {};
  stateLog.push([Date.now(), safety.heard ? `${safety.mode}/${safety.stopped}/${safety.cause_code}` : "-"]);
  if (stateLog.length > 20) stateLog.shift();
  if (m.pressure_limit) { limitBar = m.pressure_limit * PA_TO_BAR; $("p-limit").textContent = limitBar.toFixed(0); }
  const heard = safety.heard, stopped = safety.stopped === "True";
  document.body.classList.toggle("latched", stopped);
  $("safety-state").textContent = !heard ? "no state from the selector"
    : stopped ? "ALL-STOP LATCHED" : `mode ${safety.mode}` + (safety.returning === "True" ? " (returning)" : "");
  $("cause").textContent = stopped ? `${safety.cause} [${safety.cause_code}]` : "–";
  for (const b of document.querySelectorAll("#modes button")) {
    const n = Number(b.id.slice(5));
    b.classList.toggle("active", heard && !stopped && String(n) === safety.mode);
    b.disabled = !heard || (stopped && n !== 2);    // latched: only mode 2 until a reset
  }
  $("reset").disabled = !stopped;
  const manual = safety.manual === "True";
  $("manual-state").textContent = !heard ? "–" : manual ? "ON: the manual command drives the pump" : "off (automatic)";
  $("take-manual").disabled = !heard || manual;
  $("give-back").disabled = !heard || !manual;
  for (const b of document.querySelectorAll(".jog")) b.disabled = !manual;
  if (!manual) stopJog();
}

$("all-stop").onclick = () => send({ op: "all_stop" });
document.addEventListener("keydown", (ev) => {
  if ((ev.code === "Space" || ev.code === "Escape") && !(ev.target instanceof HTMLInputElement)) {
    ev.preventDefault(); send({ op: "all_stop" });
  }
});
$("reset").onclick = () => send({ op: "reset" });
$("return").onclick = () => send({ op: "return_to_start" });

// ------------------------------------------------------------------ manual (dead-man)
$("take-manual").onclick = () => send({ op: "manual", on: true });
$("give-back").onclick = () => send({ op: "manual", on: false });
$("jog-volts").oninput = () => { $("jog-volts-text").textContent = `${Number($("jog-volts").value).toFixed(1)} V`; };
function startJog(sign, button) {
  stopJog();
  const repeat = () => send({ op: "jog", u: sign * Number($("jog-volts").value) });
  repeat(); jogTimer = setInterval(repeat, (hello ? hello.jog_repeat_s : 0.05) * 1000);
  button.classList.add("held");
}
function stopJog() {
  if (jogTimer !== null) { clearInterval(jogTimer); jogTimer = null; send({ op: "jog_release" }); }
  for (const b of document.querySelectorAll(".jog")) b.classList.remove("held");
}
for (const [id, sign] of [["jog-minus", -1], ["jog-plus", 1]]) {
  const b = $(id);
  b.addEventListener("pointerdown", (ev) => { ev.preventDefault(); startJog(sign, b); });
  for (const e of ["pointerup", "pointerleave", "pointercancel"]) b.addEventListener(e, stopJog);
}
window.addEventListener("blur", stopJog);
document.addEventListener("visibilitychange", () => { if (document.hidden) stopJog(); });

// ------------------------------------------------------------------ experiments
$("trajectory").onchange = () => send({ op: "trajectory", name: $("trajectory").value });
$("traj-start").onclick = () => send({ op: "start" });
$("traj-stop").onclick = () => send({ op: "stop" });
$("ident-start").onclick = () => send({ op: "ident_start" });
$("ident-abort").onclick = () => send({ op: "ident_abort" });
function showReference(status) {
  $("traj-status").textContent = status || "–";
  const name = (status || "").split(":")[0];
  if (name && $("trajectory").value !== name) $("trajectory").value = name;
}
function showIdent(m) {
  if (m.progress !== undefined) $("ident-progress").textContent = m.progress || "–";
  if (m.positions) {
    const t = $("ident-table");
    t.innerHTML = "<tr><th>x mm</th><th>T_crit ms</th><th>A_osc µm</th><th>R_crit V/m</th><th>ξ</th><th>ω_crit rad/s</th></tr>";
    for (const p of m.positions) {
      const r = t.insertRow();
      for (const v of [p.x * M_TO_MM, p.t_crit * 1e3, p.a_osc * M_TO_UM, p.r_crit, p.xi, p.omega_crit])
        r.insertCell().textContent = Number(v).toPrecision(4);
    }
  }
}

// ------------------------------------------------------------------ tuning
$("tune-node").onchange = () => send({ op: "params", node: $("tune-node").value });
$("tune-refresh").onclick = () => send({ op: "params", node: $("tune-node").value });
function showParams(m) {
  if (m.node !== $("tune-node").value) return;
  const t = $("tune-table");
  t.innerHTML = "<tr><th>parameter</th><th>value</th><th>unit</th><th>range</th><th></th></tr>";
  for (const p of m.rows) {
    const r = t.insertRow(); r.title = p.description;
    r.insertCell().textContent = p.name;
    const inp = document.createElement("input"); inp.value = JSON.stringify(p.value); inp.id = `param-${p.name}`;
    inp.disabled = p.read_only; r.insertCell().appendChild(inp);
    r.insertCell().textContent = p.unit;
    const rc = r.insertCell(); rc.className = "range";
    rc.textContent = p.read_only ? "read-only" : (p.low !== null ? `${p.low} … ${p.high}` : "");
    const b = document.createElement("button"); b.textContent = "Set"; b.disabled = p.read_only; b.id = `set-${p.name}`;
    b.onclick = () => {
      let v = inp.value;
      try { v = JSON.parse(inp.value); } catch (e) { /* text as typed: the node judges it */ }
      send({ op: "set_param", node: m.node, name: p.name, value: v });
    };
    r.insertCell().appendChild(b);
  }
}

// ------------------------------------------------------------------ plots (uPlot, canvas)
// One time axis for all traces (the desk reduces every trace onto the same buckets); five charts
// with a shared cursor. Drag selects a time span (zoom), a double click goes back to following.
const CHARTS = [
  { label: "x, x_d [mm]", series: [["x", M_TO_MM, "#1565c0"], ["x_d", M_TO_MM, "#ef6c00"]], flat: 0.05 },
  { label: "e [µm]", series: [["e", M_TO_UM, "#2e7d32"]], band: true, flat: 120 },   // ±hello.band_m
  { label: "u [V]", series: [["u", 1, "#6a1b9a"]], flat: 0.5 },
  { label: "p [bar]", series: [["p_a", PA_TO_BAR, "#c62828"], ["p_b", PA_TO_BAR, "#00838f"], ["p_l", PA_TO_BAR, "#5d4037"]], flat: 5 },
  { label: "α [mm]", series: [["alpha", M_TO_MM, "#455a64"]], flat: 0.05 },
];
const NAMES = { x: "x", x_d: "x_d", e: "e", u: "u", p_a: "p_A", p_b: "p_B", p_l: "p_L", alpha: "α" };
let charts = [], zoomed = false;
// the tracking requirement [m] the desk's hello names (its one home: hyd_msgs_util); 0 before it
function bandM() { return hello ? hello.band_m : 0; }
function makeCharts() {
  const el = $("plot"); el.innerHTML = "";
  const width = el.clientWidth - 10, height = Math.max(120, Math.floor((el.clientHeight - 20) / CHARTS.length) - 40);
  charts = CHARTS.map((c) => {
    const series = [{ label: "t [s]" }, ...c.series.map(([k, , color]) => ({ label: NAMES[k], stroke: color, width: 1 }))];
    if (c.band) for (const sgn of [1, -1])
      series.push({ label: `${sgn > 0 ? "+" : "-"}${bandM() * M_TO_MM} mm`, stroke: "#e53935", dash: [6, 4], width: 1 });
    // a flat trace gets +-`flat` around it (uPlot's own pads by its magnitude: 250 mm -> 0..500)
    const yRange = (u, lo, hi) => (lo === null ? [-c.flat, c.flat]
      : hi - lo < c.flat / 10 ? [lo - c.flat, hi + c.flat] : uPlot.rangeNum(lo, hi, 0.1, true));
    const u = new uPlot({ width, height, series, scales: { x: { time: false }, y: { range: yRange } },
      axes: [{}, { label: c.label, size: 60 }], cursor: { sync: { key: "desk" } },
      hooks: { setSelect: [(u) => { if (u.select.width > 0) zoomed = true; }] } },
      [[], ...series.slice(1).map(() => [])], el);
    u.over.addEventListener("dblclick", () => { zoomed = false; });
    return u;
  });
}
function chartData(f, c) {
  const cols = [f.t, ...c.series.map(([k, scale]) => f.traces[k].map((v) => (v === null ? null : v * scale)))];
  if (c.band) for (const sgn of [1, -1]) cols.push(f.t.map(() => sgn * bandM() * M_TO_UM));
  return cols;
}
makeCharts();
window.addEventListener("resize", () => { makeCharts(); if (lastFrame) drawCharts(lastFrame); });

function drawCharts(f) { charts.forEach((u, i) => u.setData(chartData(f, CHARTS[i]), !zoomed)); }
function draw() {
  const f = pending; pending = null;
  if (!f) return;
  lastFrame = f;
  showValues(f);
  if (paused) return;
  const t0 = performance.now();
  drawCharts(f);
  drawMs += performance.now() - t0;
  drawn += 1;
}
const STATE_SILENT_S = 3;   // the selector sends its state at least once a second
// The numbers are written 10 times a second, each only when its text changed: every change of a
// text is a style, layout and paint pass of the page, and in a browser without a GPU those
// passes, not the charts, were most of the page's CPU (measured: values at every frame 16 % of a
// core, the five charts 10 %). Ten a second is as fast as anyone reads a number.
const VALUES_PERIOD_MS = 100;
let valuesAt = -Infinity;
const shownText = new Map();
function setText(id, text) {
  if (shownText.get(id) === text) return;
  shownText.set(id, text); $(id).textContent = text;
}
function showValues(f) {
  const now = performance.now();
  if (now - valuesAt < VALUES_PERIOD_MS) return;
  valuesAt = now;
  setText("rig-time", f.t_end.toFixed(2));
  // a selector gone silent: what the page shows of it is old (the desk says how old)
  const silent = f.state_age_s !== null && f.state_age_s > STATE_SILENT_S;
  setText("state-age", silent ? `no state from the selector for ${f.state_age_s.toFixed(0)} s` : "");
  const v = f.last; if (!v) return;
  setText("val-x", (v.x * M_TO_MM).toFixed(3));
  setText("val-alpha", (v.alpha * M_TO_MM).toFixed(3));
  for (const k of ["p_a", "p_b", "p_l"]) {
    const bar = v[k] === null ? null : v[k] * PA_TO_BAR;
    setText(`val-${k}`, bar === null ? "–" : bar.toFixed(1));
    const frac = bar === null || !limitBar ? 0 : Math.min(1, bar / limitBar);
    // a transform, not a width: the compositor moves it, no layout
    $(`bar-${k}`).style.transform = `scaleX(${frac.toFixed(3)})`;
    $(`bar-${k}`).classList.toggle("high", frac > 0.9);
  }
  $("end-left").classList.toggle("on", v.end_left > 0.5);
  $("end-right").classList.toggle("on", v.end_right > 0.5);
  setText("max-e", f.run.samples ? (f.run.max_abs_e * M_TO_UM).toFixed(1) : "–");
}
function savePng() {
  const gap = 6, w = charts[0].ctx.canvas.width;
  const out = document.createElement("canvas");
  out.width = w; out.height = charts.reduce((h, u) => h + u.ctx.canvas.height + gap, 0);
  const g = out.getContext("2d"); g.fillStyle = "#fff"; g.fillRect(0, 0, out.width, out.height);
  let y = 0;
  for (const u of charts) { g.drawImage(u.ctx.canvas, 0, y); y += u.ctx.canvas.height + gap; }
  const a = document.createElement("a"); a.download = "hyd_desk_window.png"; a.href = out.toDataURL("image/png"); a.click();
}
setInterval(() => {
  const now = performance.now(), fps = drawn * 1000 / (now - drawnAt);
  $("fps").textContent = fps.toFixed(1);
  $("fps").title = `${drawn ? (drawMs / drawn).toFixed(1) : "–"} ms per frame drawn`;
  window.deskStats = { fps, drawMs: drawn ? drawMs / drawn : null, frameBytes,
                      framesIn: framesIn * 1000 / (now - drawnAt) };
  drawn = 0; drawMs = 0; drawnAt = now; framesIn = 0;
}, 2000);

$("window").onchange = () => send({ op: "window", s: Number($("window").value) });
$("pause").onclick = () => { paused = !paused; $("pause").textContent = paused ? "Resume" : "Pause"; };
$("save-png").onclick = savePng;
$("save-csv").onclick = () => { location.href = `window.csv?window=${$("window").value}`; };

connect();
