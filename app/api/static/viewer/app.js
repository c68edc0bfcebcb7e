// The viewer page: choose or paste a request, plan it with the service, play the answer.
//
// Served by GET /viewer (config.mode "served": it calls the service's routes) or written by
// `citrus-planner plan FILE --view OUT.html` (mode "file": the request, the response, the
// forward kinematics and the clearance states are embedded; nothing is fetched).
//
// The arm is placed by the service's forward kinematics (POST /v1/fk, one batch of samples
// at 30 Hz, interpolated between them), the clearances and closest points come from its
// POST /v1/check; the page computes neither. The API key typed in lives in the input field
// only: it is read when a request is sent and never stored.

import { View, KIND_COLORS } from "viewer/scene3d.js";
import * as M from "viewer/motion.js";

const config = JSON.parse(document.getElementById("viewer-config").textContent);
const $ = (id) => document.getElementById(id);
const view = new View($("view"));

const state = {
  request: null, response: null, tl: null,
  frames: null,    // {t: [...], q: [[6]...], states: [fk state...], kinds: [...]}
  checks: null,    // the /v1/check states, one per frame, or null
  checkNote: "",
  margin: config.safety_margin,
  robotEnv: null,  // the robot's own surroundings (GET /viewer/environment or embedded)
  t: 0, playing: false, speed: 1, shownState: -1, shownMotion: -2,
  busy: false, error: null, ready: false,
};

// -- talking to the service -------------------------------------------------------------------

function keyTyped() {
  return $("api-key").value.trim() !== "";
}

// A call the service would refuse for want of a key is not made (the browser would log the 401).
function keyMissing() {
  return config.auth && !keyTyped();
}

function headers(json) {
  const h = {};
  if (json) h["Content-Type"] = "application/json";
  const key = $("api-key").value.trim();
  if (key) h.Authorization = `Bearer ${key}`;  // from the field, each time; never stored
  return h;
}

async function call(url, body) {
  const init = body === undefined ? { headers: headers(false) }
    : { method: "POST", headers: headers(true), body: JSON.stringify(body) };
  let r;
  try {
    r = await fetch(url, init);
  } catch (exc) {
    return { ok: false, status: 0, data: null, message: `the service did not answer (${exc.message})` };
  }
  let data = null;
  try { data = await r.json(); } catch { data = null; }
  return { ok: r.ok, status: r.status, data, message: describeError(r.status, data) };
}

function describeError(status, data) {
  if (status >= 200 && status < 300) return "";
  const reason = (data && data.reason) || `HTTP ${status}`;
  const item = data && Array.isArray(data.detail) ? data.detail[0] : null;
  if (!item) return `${reason} (HTTP ${status})`;
  const loc = Array.isArray(item.loc) ? item.loc.filter((x) => x !== "body").join(".") : "";
  return `${reason} (HTTP ${status})${loc ? ` at ${loc}` : ""}: ${item.msg}`;
}

// The per-configuration poses of a /v1/fk answer.
function fkStates(data) {
  return data && Array.isArray(data.poses) ? data.poses : null;
}

function toolOf(s) {
  return s.tool || null;
}

async function forwardKinematics(qs) {
  if (!config.routes.fk) return { states: null, note: "forward kinematics unavailable on this service" };
  if (keyMissing()) return { states: null, note: "type the API key to see the arm" };
  const r = await call(config.routes.fk, { configurations: qs });
  if (!r.ok) return { states: null, note: `forward kinematics: ${r.message}` };
  const states = fkStates(r.data);
  if (!states || states.length !== qs.length) return { states: null, note: "forward kinematics: unexpected answer" };
  return { states, note: "" };
}

function checkBody(request, qs, heldRadius) {
  const path = qs.length === 1 ? [qs[0], qs[0]] : qs;
  const body = { path, scene: (request && request.scene) || {}, safety_margin: state.margin };
  if (request && request.environment !== undefined) body.environment = request.environment;
  if (heldRadius != null) body.held_fruit_radius = heldRadius;
  return body;
}

// The clearance states of the samples `qs`: one /v1/check path per run of samples with the
// same fruit held (`runs`, motion.js heldRuns; the held fruit is checked too), merged.
async function clearanceStates(request, qs, runs = [{ from: 0, to: qs.length, radius: null }]) {
  const unavailable = "clearance unavailable (no /v1/check on this service)";
  if (!config.routes.check) return { states: null, note: unavailable };
  if (keyMissing()) return { states: null, note: "clearance: type the API key" };
  const states = [];
  const summary = { valid: true, min_clearance_m: null, message: null };
  for (const run of runs) {
    const part = qs.slice(run.from, run.to);
    const r = await call(config.routes.check, checkBody(request, part, run.radius));
    if (r.status === 404) return { states: null, note: unavailable };
    if (!r.ok) return { states: null, note: `clearance unavailable: ${r.message}` };
    const got = r.data && Array.isArray(r.data.states) ? r.data.states : null;
    if (!got || got.length < part.length) return { states: null, note: "clearance unavailable: unexpected answer" };
    states.push(...got.slice(0, part.length));
    if (!r.data.valid && summary.valid) {
      summary.valid = false;
      summary.message = r.data.message;
    }
    const m = r.data.min_clearance_m;
    if (m != null && (summary.min_clearance_m == null || m < summary.min_clearance_m)) summary.min_clearance_m = m;
  }
  return { states, note: "", summary };
}

async function loadSurroundings() {
  if (config.mode === "file") return "";
  if (keyMissing()) return "type the API key to see the robot's surroundings";
  const r = await call(config.environment_url);
  if (r.ok && r.data && Array.isArray(r.data.environment)) {
    state.robotEnv = r.data.environment;
    return "";
  }
  state.robotEnv = null;
  return r.status === 401 ? "the robot's surroundings need the API key" : `surroundings: ${r.message}`;
}

// -- status and panels --------------------------------------------------------------------------

function setStatus(text, kind = "") {
  const el = $("status");
  el.textContent = text;
  el.className = kind;
}

function fmtMm(m) {
  return m == null ? "-" : `${(m * 1000).toFixed(1)} mm`;
}

function hex(c) {
  return `#${c.toString(16).padStart(6, "0")}`;
}

function listMotions(tl) {
  const ol = $("motions");
  ol.textContent = "";
  const items = [
    ...tl.motions.map((m, k) => ({ t: m.t0, order: 2 * k + 1, m, k })),
    ...tl.events.map((e, k) => ({ t: e.t, order: 0, e, k })),
  ].sort((a, b) => a.t - b.t || a.order - b.order);
  if (items.length === 0 && tl.message) {
    const li = document.createElement("li");
    li.className = "event";
    li.textContent = `no motion (${tl.message})`;
    ol.append(li);
  }
  for (const it of items) {
    const li = document.createElement("li");
    if (it.m) {
      const sw = document.createElement("span");
      sw.className = "k";
      sw.style.background = hex(KIND_COLORS[it.m.kind] ?? KIND_COLORS.picking);
      li.append(sw, `${it.m.label} (${(it.m.t1 - it.m.t0).toFixed(2)} s)`);
      li.dataset.motion = String(it.k);
      li.addEventListener("click", () => { pause(); seek(it.m.t0); });
    } else {
      li.className = "event";
      li.textContent = `${it.e.label} (fruit ${it.e.fruit}) at ${it.e.t.toFixed(2)} s`;
    }
    ol.append(li);
  }
}

function showClearance(k) {
  const el = $("clearance");
  if (!state.checks) {
    el.textContent = state.checkNote || "clearance unavailable";
    return;
  }
  const s = state.checks[k];
  const rows = [];
  const by = s.clearance_m || {};
  for (const kind of ["scene", "environment", "self"]) {
    const d = by[kind];
    rows.push(`<tr><td>${kind}</td><td class="${d != null && d < state.margin ? "bad" : ""}">${fmtMm(d)}</td></tr>`);
  }
  const c = s.closest;
  const closest = c ? `closest: <b>${c.link}</b> to <b>${c.body}</b> (${c.kind}), ${fmtMm(c.distance_m)}` : "nothing within 0.2 m";
  const held = s.links && s.links.held_fruit !== undefined ? `<div>held fruit: ${fmtMm(s.links.held_fruit)}</div>` : "";
  el.innerHTML = `<table>${rows.join("")}</table><div>${closest}</div>${held}`
    + `<div>safety margin ${fmtMm(state.margin)}: ${s.valid === false ? '<span class="bad">not kept</span>' : "kept"}</div>`;
}

function showJoints(q, qd) {
  const t = $("joints");
  const names = (state.tl && state.tl.motions[0] && state.tl.motions[0].traj.joint_names) || [];
  t.innerHTML = q.map((v, j) => `<tr><td>${names[j] || `joint${j + 1}`}</td><td>${(v * 180 / Math.PI).toFixed(2)}&deg;</td>`
    + `<td>${qd ? `${(qd[j] * 180 / Math.PI).toFixed(1)}&deg;/s` : ""}</td></tr>`).join("");
}

// -- the time line ------------------------------------------------------------------------------

function interpolatedState(t) {
  const f = state.frames;
  const { i, w } = M.bracket(f.t, t);
  const a = f.states[i];
  const b = f.states[Math.min(i + 1, f.states.length - 1)];
  const capsules = a.capsules.map((c, k) => {
    const d = b.capsules[k] || c;
    return { name: c.name, radius: c.radius, a: M.lerp3(c.a, d.a, w), b: M.lerp3(c.b, d.b, w) };
  });
  const ta = toolOf(a);
  const tb = toolOf(b) || ta;
  let tool = null;
  if (ta) {
    const qa = ta.quaternion;
    let qb = tb.quaternion;
    const dot = qa.reduce((s, x, k) => s + x * qb[k], 0);
    if (dot < 0) qb = qb.map((x) => -x);
    const qq = qa.map((x, k) => x + (qb[k] - x) * w);
    const n = Math.hypot(...qq) || 1;
    tool = { position: M.lerp3(ta.position, tb.position, w), quaternion: qq.map((x) => x / n) };
  }
  return { capsules, tool, nearest: w < 0.5 ? i : Math.min(i + 1, f.states.length - 1) };
}

// Show time `t`: the arm, its clearances, the panels. `panels` false (while playing, between
// the panels' own updates at 10 Hz) leaves the text alone: redrawing it every frame costs the
// software renderer as much as the 3-D view.
function seek(t, panels = true) {
  const tl = state.tl;
  if (!tl) return;
  state.t = Math.min(Math.max(t, 0), tl.duration);
  const c = M.configurationAt(tl, state.t);
  if (panels) {
    showJoints(c.q, tl.motions.length ? c.qd : null);
    $("now").textContent = tl.motions.length
      ? `${tl.motions[c.motion].label}` : (tl.message || "start configuration");
    $("time").textContent = `${state.t.toFixed(3)} / ${tl.duration.toFixed(3)} s`;
    $("scrub").value = String(state.t);
  }
  if (c.motion !== state.shownMotion) {
    for (const li of $("motions").children) li.classList.toggle("current", li.dataset.motion === String(c.motion));
    state.shownMotion = c.motion;
  }
  let tool = null;
  if (state.frames && state.frames.states) {
    const s = interpolatedState(state.t);
    view.placeArm(s.capsules, s.tool);
    tool = s.tool;
    if (s.nearest !== state.shownState && panels) {
      state.shownState = s.nearest;
      const chk = state.checks ? state.checks[s.nearest] : null;
      view.colorLinks(chk ? chk.links : null, state.margin);
      const held = M.heldAt(tl, state.t);
      view.colorFruits(held ? held.index : null, chk && chk.links ? chk.links.held_fruit : null, state.margin);
      view.markClosest(chk ? chk.closest : null);
      showClearance(s.nearest);
    }
  }
  for (const f of tl.fruits) {
    if (f.heldFrom == null) continue;
    const held = state.t >= f.heldFrom && (f.heldUntil == null || state.t < f.heldUntil);
    if (held && tool) view.placeFruit(f.index, tool.position, true);
    else if (f.heldUntil != null && state.t >= f.heldUntil) view.placeFruit(f.index, null, false);
    else view.placeFruit(f.index, f.position, true);
  }
}

function play() {
  if (!state.tl || !(state.tl.duration > 0)) return;
  if (state.t >= state.tl.duration) seek(0);
  state.playing = true;
  $("play").textContent = "Pause";
}

function pause() {
  state.playing = false;
  $("play").textContent = "Play";
}

// -- drawing a request and its answer -----------------------------------------------------------

function drawWorld(request, fruits) {
  const key = JSON.stringify([request.scene, request.fruit, request.fruits]);
  if (key !== state.framed) {  // a new scene: point the camera at it (else keep the user's)
    view.frame(M.sceneOf(request), fruits);
    state.framed = key;
  }
  view.setObstacles(M.sceneOf(request));
  view.setSurroundings(M.mergeEnvironment(state.robotEnv, request.environment));
  view.setFruits(fruits);
}

function requestFruits(request) {
  const list = Array.isArray(request.fruits) ? request.fruits : request.fruit ? [request.fruit] : [];
  return list.filter((f) => f && Array.isArray(f.position))
    .map((f, i) => ({ index: i, position: f.position, radius: f.radius ?? 0.04, status: "", approach: null }));
}

function marginOf(request) {
  const m = request && request.planner && request.planner.safety_margin;
  return typeof m === "number" ? m : config.safety_margin;
}

// The request alone: its scene and fruit, and the arm at its start.
async function preview(request) {
  pause();
  state.request = request;
  state.response = null;
  state.margin = marginOf(request);
  const start = Array.isArray(request.start) ? request.start : null;
  state.tl = { cycle: false, status: null, message: "start configuration", start: start || [0, 0, 0, 0, 0, 0],
               motions: [], events: [], fruits: requestFruits(request), duration: 0 };
  drawWorld(request, state.tl.fruits);
  view.setToolPath([], []);
  listMotions(state.tl);
  enableScrubber(false);
  state.frames = null;
  state.checks = null;
  state.shownState = -1;
  view.clearArm();
  let note = "";
  if (start && start.length === 6) {
    const fk = await forwardKinematics([start]);
    if (fk.states) state.frames = { t: [0], q: [start], states: fk.states, kinds: ["picking"] };
    const chk = await clearanceStates(request, [start]);
    state.checks = chk.states;
    state.checkNote = chk.note;
    note = fk.note;
  }
  seek(0);
  return note;
}

function enableScrubber(on) {
  $("scrub").disabled = !on;
  $("play").disabled = !on;
  $("scrub").max = String(state.tl ? state.tl.duration : 0);
}

// A response: its timeline, the samples' forward kinematics and clearances, then play.
async function show(request, response, embedded = null) {
  pause();
  state.request = request;
  state.response = response;
  state.margin = marginOf(request);
  const tl = M.timeline(request, response);
  state.tl = tl;
  drawWorld(request, tl.fruits);
  listMotions(tl);
  const ts = embedded ? embedded.t : M.sampleTimes(tl.duration);
  const qs = embedded ? embedded.q : ts.map((t) => M.configurationAt(tl, t).q);
  const kinds = ts.map((t) => { const c = M.configurationAt(tl, t); return c.motion >= 0 ? tl.motions[c.motion].kind : "picking"; });
  let fk;
  let chk;
  if (embedded) {
    fk = { states: embedded.fk ? fkStates(embedded.fk) : null, note: embedded.fk_note || "" };
    const states = embedded.check && Array.isArray(embedded.check.states) ? embedded.check.states : null;
    chk = { states, note: states ? "" : (embedded.check_note || "clearance unavailable"), summary: embedded.check };
  } else {
    setStatus(`placing the arm: ${qs.length} configurations to ${config.routes.fk} ...`);
    fk = await forwardKinematics(qs);
    chk = await clearanceStates(request, qs, M.heldRuns(tl, ts));
  }
  view.clearArm();
  state.frames = fk.states ? { t: ts, q: qs, states: fk.states, kinds } : null;
  state.checks = chk.states;
  state.checkNote = chk.note;
  state.shownState = -1;
  state.shownMotion = -2;
  view.setToolPath(fk.states ? fk.states.map((s) => (toolOf(s) || {}).position).filter(Boolean) : [], kinds);
  enableScrubber(tl.duration > 0);
  const parts = [];
  if (tl.cycle) parts.push(`cycle: ${tl.message}`);
  else parts.push(`${response.status}${response.reason ? ` (${response.reason})` : ""}`
    + `${response.planner ? `, ${response.planner}` : ""}`);
  if (tl.duration > 0) parts.push(`${tl.motions.length} motions, ${tl.duration.toFixed(2)} s`);
  if (fk.note) parts.push(fk.note);
  if (chk.summary && typeof chk.summary.min_clearance_m === "number") {
    parts.push(`least clearance ${fmtMm(chk.summary.min_clearance_m)} (/v1/check of the samples)`);
    if (chk.summary.valid === false && chk.summary.message) parts.push(`/v1/check of the samples: ${chk.summary.message}`);
  } else if (chk.note) parts.push(chk.note);
  setStatus(parts.join("\n"), tl.cycle || response.status === "reached" ? "ok" : "error");
  seek(0);
}

// -- the controls -------------------------------------------------------------------------------

function parseRequest() {
  const text = $("request").value.trim();
  if (!text) throw new Error("the request is empty");
  let value;
  try { value = JSON.parse(text); } catch (exc) { throw new Error(`the request is not JSON: ${exc.message}`); }
  if (!value || typeof value !== "object" || Array.isArray(value)) throw new Error("a request is a JSON object");
  return value;
}

async function guarded(fn) {
  if (state.busy) return;
  state.busy = true;
  $("plan").disabled = true;
  try {
    await fn();
    state.error = null;
  } catch (exc) {
    state.error = exc.message;
    setStatus(exc.message, "error");
  } finally {
    state.busy = false;
    $("plan").disabled = config.mode === "file";
  }
}

async function planNow() {
  const request = parseRequest();
  const cycle = Array.isArray(request.fruits);
  const route = cycle ? config.routes.cycle : config.routes.plan;
  if (!route) throw new Error(`this service has no ${cycle ? "cycle" : "plan"} route`);
  if (keyMissing()) throw new Error("this service needs its API key: type it above");
  if (!state.robotEnv) await loadSurroundings();
  setStatus(`planning with ${route} ...`);
  const r = await call(route, request);
  if (!r.ok) {
    await preview(request);
    throw new Error(r.message);
  }
  await show(request, r.data);
}

async function useText(text) {
  $("request").value = text;
  try {
    const request = parseRequest();
    const note = await preview(request);
    setStatus(`Ready: press Plan.${note ? ` (${note})` : ""}`);
  } catch (exc) {
    setStatus(exc.message, "error");
  }
}

function wireControls() {
  for (const name of config.examples || []) {
    const opt = document.createElement("option");
    opt.value = name;
    opt.textContent = name;
    $("example").append(opt);
  }
  $("example").addEventListener("change", () => guarded(async () => {
    const name = $("example").value;
    if (!name) return;
    const r = await call(`${config.examples_url}${encodeURIComponent(name)}`);
    if (!r.ok) throw new Error(`example ${name}: ${r.message}`);
    await useText(JSON.stringify(r.data, null, 1));
  }));
  $("upload").addEventListener("change", () => guarded(async () => {
    const file = $("upload").files[0];
    if (file) await useText(await file.text());
  }));
  $("plan").addEventListener("click", () => guarded(planNow));
  $("play").addEventListener("click", () => (state.playing ? pause() : play()));
  $("scrub").addEventListener("input", () => { pause(); seek(Number($("scrub").value)); });
  $("speed").addEventListener("change", () => { state.speed = Number($("speed").value); });
}

// -- the frame loop: renders only when something changed, always while playing ----------------

const counter = { renders: 0, windowStart: performance.now(), windowRenders: 0, fps: 0 };
let last = performance.now();
let lastPanels = 0;

function tick(now) {
  const dt = Math.min(0.25, (now - last) / 1000);
  last = now;
  if (state.playing && state.tl) {
    const t = state.t + dt * state.speed;
    const end = t >= state.tl.duration;
    const panels = end || now - lastPanels >= 100;
    if (panels) lastPanels = now;
    seek(Math.min(t, state.tl.duration), panels);
    if (end) pause();
  }
  if (view.dirty || state.playing) {
    view.render();
    counter.renders += 1;
    counter.windowRenders += 1;
  }
  if (now - counter.windowStart >= 1000) {
    counter.fps = (counter.windowRenders * 1000) / (now - counter.windowStart);
    counter.windowStart = now;
    counter.windowRenders = 0;
    $("fps").textContent = state.playing ? `${counter.fps.toFixed(0)} fps` : "";
  }
  requestAnimationFrame(tick);
}

// What the tests and the benchmark read (nothing here can change a plan).
window.__viewer = {
  config: { mode: config.mode, routes: config.routes },
  counter,
  state,
  motion: M,
  seek, play, pause,
  get view() { return view; },
};

async function main() {
  wireControls();
  requestAnimationFrame(tick);
  if (config.mode === "file") {
    $("request-panel").hidden = true;
    $("file-panel").hidden = false;
    $("file-note").textContent = config.data.note || "";
    state.robotEnv = config.data.environment || [];
    await guarded(() => show(config.data.request, config.data.response, config.data.frames));
  } else {
    const note = await loadSurroundings();
    if (note) setStatus(`Pick an example or paste a request (${note}).`);
  }
  state.ready = true;
}

main();
