// hyd-rig control desk page. The desk sends SI units; this page converts for display only
// (m -> mm / µm, Pa -> bar). Every button is a request the desk passes to the node that owns it.
"use strict";

const M_TO_MM = 1e3, M_TO_UM = 1e6, PA_TO_BAR = 1e-5, BAND_UM = 100;   // ±0.1 mm requirement
const $ = (id) => document.getElementById(id);
let ws = null, hello = null, safety = {}, paused = false, jogTimer = null, jogPage = false;
let pending = null, drawing = false, drawn = 0, drawnAt = performance.now(), lastFrame = null;
let limitBar = null;

function send(obj) { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); }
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
  ws.onmessage = (ev) => handle(JSON.parse(ev.data));
}

function handle(m) {
  if (m.type === "frame") { pending = m; if (!drawing) requestAnimationFrame(draw); }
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
function showState(m) {
  safety = m.safety || {};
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

// ------------------------------------------------------------------ plots
const AXES = [["x / x_d [mm]", 0.80, 1.0], ["e [µm]", 0.60, 0.78], ["u [V]", 0.40, 0.58],
              ["p [bar]", 0.20, 0.38], ["α [mm]", 0.0, 0.18]];
function layout() {
  const l = { margin: { l: 60, r: 10, t: 10, b: 30 }, showlegend: true, uirevision: "keep",
              legend: { orientation: "h", y: 1.04 }, xaxis: { title: "t [s]", anchor: "y5" } };
  AXES.forEach(([title, lo, hi], i) => {
    l[`yaxis${i ? i + 1 : ""}`] = { title, domain: [lo, hi] };
  });
  l.shapes = [BAND_UM, -BAND_UM].map((v) => ({ type: "line", xref: "paper", x0: 0, x1: 1, yref: "y2",
                                               y0: v, y1: v, line: { color: "#e53935", dash: "dash", width: 1 } }));
  return l;
}
function traces(f) {
  const tr = f.traces, sc = (k, s) => [tr[k][0], tr[k][1].map((v) => v * s)];
  const line = (k, s, name, axis) => { const [x, y] = sc(k, s); return { x, y, name, yaxis: axis, type: "scatter", mode: "lines", line: { width: 1 } }; };
  return [line("x", M_TO_MM, "x", "y"), line("x_d", M_TO_MM, "x_d", "y"), line("e", M_TO_UM, "e", "y2"),
          line("u", 1, "u", "y3"), line("p_a", PA_TO_BAR, "p_A", "y4"), line("p_b", PA_TO_BAR, "p_B", "y4"),
          line("p_l", PA_TO_BAR, "p_L", "y4"), line("alpha", M_TO_MM, "α", "y5")];
}
Plotly.newPlot("plot", [], layout(), { responsive: true, displaylogo: false });

function draw() {
  const f = pending; pending = null;
  if (!f) return;
  lastFrame = f;
  showValues(f);
  if (paused) return;
  drawing = true;
  Plotly.react("plot", traces(f), layout()).then(() => {
    drawing = false; drawn += 1;
    if (pending) requestAnimationFrame(draw);
  });
}
function showValues(f) {
  $("rig-time").textContent = f.t_end.toFixed(2);
  const v = f.last; if (!v) return;
  $("val-x").textContent = (v.x * M_TO_MM).toFixed(3);
  $("val-alpha").textContent = (v.alpha * M_TO_MM).toFixed(3);
  for (const k of ["p_a", "p_b", "p_l"]) {
    const bar = v[k] === null ? null : v[k] * PA_TO_BAR;
    $(`val-${k}`).textContent = bar === null ? "–" : bar.toFixed(1);
    const frac = bar === null || !limitBar ? 0 : Math.min(1, bar / limitBar);
    $(`bar-${k}`).style.width = `${(frac * 100).toFixed(1)}%`;
    $(`bar-${k}`).classList.toggle("high", frac > 0.9);
  }
  $("end-left").classList.toggle("on", v.end_left > 0.5);
  $("end-right").classList.toggle("on", v.end_right > 0.5);
  $("max-e").textContent = f.run.samples ? (f.run.max_abs_e * M_TO_UM).toFixed(1) : "–";
}
setInterval(() => {
  const now = performance.now(), fps = drawn * 1000 / (now - drawnAt);
  drawn = 0; drawnAt = now;
  $("fps").textContent = fps.toFixed(1);
  send({ op: "stats", fps });
}, 2000);

$("window").onchange = () => send({ op: "window", s: Number($("window").value) });
$("pause").onclick = () => { paused = !paused; $("pause").textContent = paused ? "Resume" : "Pause"; };
$("save-png").onclick = () => Plotly.downloadImage("plot", { format: "png", filename: "hyd_desk_window" });
$("save-csv").onclick = () => { location.href = `window.csv?window=${$("window").value}`; };

connect();
