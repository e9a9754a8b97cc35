// The live view of `cellc serve --http`: it polls the JSON API and draws with SVG.
// No library and no network beyond this server. Every robot is an element
// `[data-robot][data-phase]`, the header holds `[data-cycles]` and `[data-mean-cycle-s]`:
// the page says its state in the DOM, for tests and assistive tools.
"use strict";

const PHASES = ["idle", "moving", "working", "broken", "returning", "repairing"];
const NS = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
let cell = null;        // GET /api/cell
let robots = {};        // name -> <g>

function svg(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (parent) parent.appendChild(e);
  return e;
}

function clear(e) { while (e.firstChild) e.removeChild(e.firstChild); }

function fmt(x, digits = 2) { return x == null ? "–" : Number(x).toFixed(digits); }

// The token: from the URL's fragment (#token=…, never sent to a server in a
// request line) or typed into the box.
function token() {
  const m = /(?:^|[#&])token=([^&]*)/.exec(location.hash);
  if (m && !$("token").value) $("token").value = decodeURIComponent(m[1]);
  return $("token").value.trim();
}

async function api(path, options = {}) {
  const headers = {};
  const t = token();
  if (t) headers["Authorization"] = "Bearer " + t;
  const r = await fetch(path, { ...options, headers });
  const text = await r.text();
  let body = null;
  try { body = JSON.parse(text); } catch (_) { body = text; }
  return { ok: r.ok, status: r.status, body };
}

// Where a location is drawn on the map.
function place(robot, loc) {
  const m = cell && cell.map;
  if (!m) return null;
  return loc === "home" ? m.homes[robot] : m.tasks[loc];
}

async function init() {
  const r = await api("/api/cell");
  if (!r.ok) { $("answer").textContent = (r.body && r.body.error) || "cannot read the cell"; return false; }
  cell = r.body;
  $("cell").textContent = cell.cell;
  document.title = "cell " + cell.cell + " · cellc serve";
  $("bound").textContent = cell.bound_s == null ? "–" : "≥ " + fmt(cell.bound_s) + " s";
  const overlay = $("overlay");
  const w = cell.map ? cell.map.width : 120 * cell.robots.length + 60;
  const h = cell.map ? cell.map.height : 120;
  overlay.setAttribute("viewBox", `0 0 ${w} ${h}`);
  if (cell.map) {
    const m = await fetch("/map.svg", { headers: token() ? { Authorization: "Bearer " + token() } : {} });
    if (m.ok) $("map-svg").innerHTML = await m.text();
  } else {
    $("map").style.aspectRatio = `${w} / ${h}`;
  }
  clear(overlay);
  robots = {};
  cell.robots.forEach((name, i) => {
    const g = svg("g", { class: "robot", "data-robot": name, "data-phase": "idle", role: "img" }, overlay);
    svg("line", { x1: 0, y1: 0, x2: 0, y2: 0, visibility: "hidden" }, g);
    svg("circle", { r: 14, cx: 60 + 120 * i, cy: 60 }, g);
    const t = svg("text", { x: 78 + 120 * i, y: 52 }, g);
    t.textContent = name;
    robots[name] = g;
  });
  const legend = $("legend");
  clear(legend);
  for (const p of PHASES) {
    const li = document.createElement("li");
    li.style.setProperty("--c", `var(--${p})`);
    li.textContent = p;
    legend.appendChild(li);
  }
  return true;
}

function drawRobots(state) {
  for (const r of state.robots) {
    let g = robots[r.robot];
    if (!g) continue;
    g.setAttribute("data-phase", r.phase);
    g.setAttribute("aria-label", `${r.robot} ${r.phase} ${r.target ? "to " + r.target : "at " + r.at}`);
    const from = place(r.robot, r.at);
    if (!from) continue;
    const travelling = (r.phase === "moving" || r.phase === "returning") && r.target;
    const to = travelling ? place(r.robot, r.target) : null;
    let [x, y] = from;
    const line = g.querySelector("line");
    if (to) {
      x = (from[0] + to[0]) / 2; y = (from[1] + to[1]) / 2;
      line.setAttribute("x1", from[0]); line.setAttribute("y1", from[1]);
      line.setAttribute("x2", to[0]); line.setAttribute("y2", to[1]);
      line.setAttribute("visibility", "visible");
      line.setAttribute("class", r.phase);
    } else {
      line.setAttribute("visibility", "hidden");
    }
    g.querySelector("circle").setAttribute("cx", x);
    g.querySelector("circle").setAttribute("cy", y);
    g.querySelector("text").setAttribute("x", x + 18);
    g.querySelector("text").setAttribute("y", y - 10);
  }
}

function drawGantt(state) {
  const e = $("gantt");
  clear(e);
  const names = state.robots.map((r) => r.robot);
  const W = 800, left = 70, row = 22, top = 8, H = top + row * names.length + 24;
  e.setAttribute("viewBox", `0 0 ${W} ${H}`);
  const start = state.gantt.start == null ? state.time : state.gantt.start;
  const last = state.recent.length ? state.recent[state.recent.length - 1].time_s : 0;
  const span = Math.max(state.time - start, last, state.bound_s || 0, 1e-9);
  const x = (t) => left + (W - left - 10) * Math.min(1, Math.max(0, (t - start) / span));
  names.forEach((n, i) => {
    const t = svg("text", { x: 4, y: top + row * i + 15 }, e);
    t.textContent = n;
  });
  for (const s of state.gantt.segments) {
    const i = names.indexOf(s.robot);
    if (i < 0) continue;
    const end = s.end == null ? state.time : s.end;
    const r = svg("rect", { x: x(s.start), y: top + row * i + 3, width: Math.max(1, x(end) - x(s.start)),
      height: row - 6, class: s.phase, "data-segment": s.phase }, e);
    const tip = svg("title", {}, r);
    tip.textContent = `${s.robot} ${s.phase} ${s.place} ${fmt(s.start - start)}–${fmt(end - start)} s`;
  }
  const y0 = top + row * names.length;
  svg("line", { x1: left, y1: y0, x2: W - 10, y2: y0, class: "axis" }, e);
  for (let k = 0; k <= 4; k++) {
    const t = start + span * k / 4;
    const l = svg("text", { x: x(t) - 8, y: y0 + 15 }, e);
    l.textContent = fmt(t - start, 1) + " s";
  }
  if (state.bound_s) svg("line", { x1: x(start + state.bound_s), y1: top, x2: x(start + state.bound_s), y2: y0, class: "bound" }, e);
}

function drawCycles(state) {
  const times = state.recent.map((c) => c.time_s);
  const trend = $("trend"), hist = $("histogram");
  clear(trend); clear(hist);
  const W = 500, H = 160, left = 40, bottom = 20;
  trend.setAttribute("viewBox", `0 0 ${W} ${H}`);
  hist.setAttribute("viewBox", `0 0 ${W} ${H}`);
  if (!times.length) {
    svg("text", { x: left, y: H / 2 }, trend).textContent = "no cycle completed yet";
    return;
  }
  const bound = state.bound_s || 0;
  const hi = Math.max(...times, bound) * 1.1, lo = 0;
  const y = (v) => H - bottom - (H - bottom - 10) * (v - lo) / (hi - lo || 1);
  const x = (i) => left + (W - left - 10) * (times.length === 1 ? 0.5 : i / (times.length - 1));
  svg("line", { x1: left, y1: H - bottom, x2: W - 10, y2: H - bottom, class: "axis" }, trend);
  svg("line", { x1: left, y1: 10, x2: left, y2: H - bottom, class: "axis" }, trend);
  for (const v of [hi / 1.1, hi / 2.2]) svg("text", { x: 2, y: y(v) + 4 }, trend).textContent = fmt(v, 1);
  svg("polyline", { points: times.map((t, i) => `${x(i)},${y(t)}`).join(" "), class: "trend" }, trend);
  if (bound) {
    svg("line", { x1: left, y1: y(bound), x2: W - 10, y2: y(bound), class: "bound" }, trend);
    svg("text", { x: W - 90, y: y(bound) - 4 }, trend).textContent = "bound " + fmt(bound) + " s";
  }
  const mean = state.mean_cycle_s;
  if (mean != null) svg("line", { x1: left, y1: y(mean), x2: W - 10, y2: y(mean), class: "mean" }, trend);
  svg("text", { x: left + 4, y: H - 4 }, trend).textContent = `last ${times.length} cycles (s)`;
  // The histogram: 20 bins from the smallest time (or the bound) to the largest.
  const a = Math.min(...times, bound || Infinity), b = Math.max(...times);
  const bins = new Array(20).fill(0), width = (b - a) / 20 || 1;
  for (const t of times) bins[Math.min(19, Math.floor((t - a) / width))]++;
  const most = Math.max(...bins);
  const bx = (v) => left + (W - left - 10) * (v - a) / ((b - a) || 1);
  bins.forEach((n, i) => {
    const h = (H - bottom - 10) * n / most;
    const r = svg("rect", { x: left + (W - left - 10) * i / 20 + 1, y: H - bottom - h, width: (W - left - 10) / 20 - 2, height: h, class: "bar" }, hist);
    svg("title", {}, r).textContent = `${fmt(a + i * width)}–${fmt(a + (i + 1) * width)} s: ${n}`;
  });
  svg("line", { x1: left, y1: H - bottom, x2: W - 10, y2: H - bottom, class: "axis" }, hist);
  svg("text", { x: left, y: H - 4 }, hist).textContent = fmt(a) + " s";
  svg("text", { x: W - 50, y: H - 4 }, hist).textContent = fmt(b) + " s";
  if (bound) svg("line", { x1: bx(bound), y1: 10, x2: bx(bound), y2: H - bottom, class: "bound" }, hist);
}

function drawLinks(state) {
  const dl = $("links");
  clear(dl);
  const add = (k, v) => {
    const dt = document.createElement("dt"); dt.textContent = k; dl.appendChild(dt);
    const dd = document.createElement("dd"); dd.textContent = v; dl.appendChild(dd);
  };
  add("cell", state.connections.cell ? "connected" : "not connected");
  dl.setAttribute("data-cell", state.connections.cell ? "connected" : "disconnected");
  add("web view's feed", state.connected ? "connected" : "not connected");
  add("executor's connections", `${state.connections.executor} of ${state.connections.max} (this view's own among them)`);
  add("event streams", state.connections.event_streams);
  add("commands seen", state.commands);
  const b = $("bridge");
  if (state.bridge) {
    const { type, ...rest } = state.bridge;
    b.textContent = Object.entries(rest).map(([k, v]) => `${k}: ${typeof v === "object" ? JSON.stringify(v) : v}`).join(" · ");
    b.setAttribute("data-bridge", state.bridge.state || "reported");
  }
  const ul = $("notices");
  clear(ul);
  for (const n of state.notices.slice(-10).reverse()) {
    const li = document.createElement("li"); li.textContent = JSON.stringify(n); ul.appendChild(li);
  }
}

function drawLearned(l) {
  const params = l.parameters || [];
  $("learned-none").hidden = params.length > 0;
  const ul = $("alarms");
  clear(ul);
  for (const c of (l.changes || []).slice().reverse()) {
    const li = document.createElement("li");
    li.textContent = `${c.robot}: interruption probability ${c.direction} from ${fmt(100 * c.before)} % to ${fmt(100 * c.after)} % at ${fmt(c.time, 1)} s`;
    ul.appendChild(li);
  }
  const tb = $("learned").querySelector("tbody");
  clear(tb);
  const pct = (k, v) => v == null ? "–" : k === "interrupt" ? fmt(100 * v) + " %" : fmt(v) + " s";
  for (const p of params) {
    const tr = document.createElement("tr");
    if (p.flagged) tr.className = "flagged";
    const name = p.kind === "duration" ? `duration ${p.robot} ${p.task}` :
      p.kind === "move" ? `move ${p.robot} ${p.from} → ${p.to}` : `${p.kind} ${p.robot}`;
    const cells = [name + (p.significant ? " !!" : p.flagged ? " !" : ""), pct(p.kind, p.declared), pct(p.kind, p.estimate),
      p.low == null ? `needs ${p.needed}` : `${pct(p.kind, p.low)} – ${pct(p.kind, p.high)}`, p.count];
    for (const c of cells) { const td = document.createElement("td"); td.textContent = c; tr.appendChild(td); }
    tb.appendChild(tr);
  }
}

async function tick() {
  const r = await api("/api/state");
  if (!r.ok) {
    $("status").textContent = (r.body && r.body.error) || "no answer";
    $("status").setAttribute("data-status", "disconnected");
    return;
  }
  const s = r.body;
  const status = s.connected ? s.status : "disconnected";
  $("status").textContent = status;
  $("status").setAttribute("data-status", status);
  $("cycles").textContent = s.cycles;
  $("cycles").setAttribute("data-cycles", s.cycles);
  $("mean").textContent = s.mean_cycle_s == null ? "–" : fmt(s.mean_cycle_s) + " s";
  $("mean").setAttribute("data-mean-cycle-s", s.mean_cycle_s == null ? "" : s.mean_cycle_s);
  $("clock").textContent = fmt(s.time, 1) + " s";
  $("mode").textContent = s.mode;
  drawRobots(s);
  drawGantt(s);
  drawCycles(s);
  drawLinks(s);
}

async function learnedTick() {
  const r = await api("/api/learned");
  if (r.ok) drawLearned(r.body);
}

for (const b of document.querySelectorAll("button[data-action]")) {
  b.addEventListener("click", async () => {
    const what = b.getAttribute("data-action");
    const r = await api("/api/" + what, { method: "POST" });
    $("answer").textContent = r.ok ? `${what}: accepted` : `${what}: ${r.status} ${(r.body && r.body.error) || ""}`;
  });
}
$("token-form").addEventListener("submit", (e) => { e.preventDefault(); start(); });

let timers = [];
async function start() {
  for (const t of timers) clearInterval(t);
  timers = [];
  token();
  if (!(await init())) return;
  await tick();
  await learnedTick();
  timers.push(setInterval(tick, 500), setInterval(learnedTick, 2000));
}
start();
