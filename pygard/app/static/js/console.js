// The therapist console: device state, commands, modes and parameters within
// the clinician limits, the map library and drawing tools, ROM, games.
import { Link, params, nowMs } from "./link.js";
import { Records } from "./records.js";
import { WorldView } from "./view.js";

const { token } = params();
const link = new Link("therapist", token);
const view = new WorldView(document.getElementById("view"), { theme: "console" });
const $ = (id) => document.getElementById(id);
let status = null, last = null, lastStroke = null, mapVersion = -1;
window.gard = { link, view, get status() { return status; }, get telemetry() { return last; } };

function showError(e) { $("error").textContent = e ? (e.message || String(e)) : ""; }
// Every button runs one command; its error is shown, never swallowed.
async function act(cmd, args, t0) {
  showError(null);
  try { return await link.cmd(cmd, args, t0); } catch (e) { showError(e); throw e; }
}
function button(id, fn) {
  $(id).addEventListener("click", (ev) => { const t0 = nowMs(); fn(t0).catch(() => {}); });
}

button("estop", (t0) => act("estop", {}, t0));
button("home", (t0) => act("home", {}, t0));
button("reset", (t0) => act("reset", {}, t0));
button("halt", (t0) => act("halt", {}, t0));

// -- modes and parameters ---------------------------------------------------------
function paramInputs() {
  const out = {};
  for (const inp of $("params").querySelectorAll("input")) out[inp.name] = Number(inp.value);
  return out;
}
// The forms are rebuilt when the mode changes, not on every status message:
// a value being typed is never overwritten under the therapist's hands.
function buildParams(ev) {
  if (!status) return;
  const mode = $("mode").value, form = status.param_form, cur = status.device.params || {};
  if (!ev && $("params").dataset.mode === mode && $("params").children.length) { limitsHint(); return; }
  $("params").dataset.mode = mode;
  const lim = status.device.limits || {};
  $("params").replaceChildren(...status.mode_params[mode].map((name) => {
    const [label, unit] = form[name];
    const l = document.createElement("label");
    l.textContent = `${label[0].toUpperCase()}${label.slice(1)}${unit ? ` (${unit})` : ""}`;
    const inp = document.createElement("input");
    inp.type = "number"; inp.name = name; inp.step = "any";
    inp.value = cur[name] !== undefined ? Number(cur[name]) : "";
    if (name.includes("speed") && lim.max_speed_mm_s) inp.title = `at most ${lim.max_speed_mm_s} mm/s (clinician limit)`;
    l.append(inp);
    return l;
  }));
  limitsHint();
}
function limitsHint() {
  const lim = status.device.limits || {};
  $("limits-hint").textContent = lim.max_speed_mm_s === undefined ? "" :
    `Clinician limits: speed ≤ ${lim.max_speed_mm_s} mm/s, hand force ≤ ${lim.max_force_n} N, workspace ` +
    `${lim.workspace_min_x_mm}–${lim.workspace_max_x_mm} × ${lim.workspace_min_y_mm}–${lim.workspace_max_y_mm} mm.`;
}
$("mode").addEventListener("change", buildParams);
button("run", (t0) => act("run", { mode: $("mode").value, params: paramInputs() }, t0));
button("apply-params", (t0) => act("params", { params: paramInputs() }, t0));

function buildLimits() {
  const lim = status.device.limits || {}, dev = status.device.device_limits || {};
  if ($("limits").children.length || lim.max_speed_mm_s === undefined) return;
  $("limits").replaceChildren(...Object.entries(status.limit_form).map(([name, [label, unit]]) => {
    const l = document.createElement("label");
    l.textContent = `${label[0].toUpperCase()}${label.slice(1)} (${unit})`;
    const inp = document.createElement("input");
    inp.type = "number"; inp.name = name; inp.step = "any"; inp.value = lim[name];
    inp.title = `device limit ${dev[name]} ${unit}`;
    l.append(inp);
    return l;
  }));
}
button("apply-limits", (t0) => {
  const limits = {};
  for (const inp of $("limits").querySelectorAll("input")) limits[inp.name] = Number(inp.value);
  return act("limits", { limits }, t0);
});

// -- map library ---------------------------------------------------------------------
button("load-bundled", (t0) => act("map_load", { source: "bundled", name: $("bundled").value,
                                                  width_mm: Number($("band").value) }, t0));
button("load-equation", (t0) => act("map_load", { source: "equation", text: $("equation").value,
                                                   kind: $("eq-kind").value, band_mm: Number($("band").value) }, t0));
button("load-rom", (t0) => act("map_load", { source: "rom" }, t0));
button("stroke-map", (t0) => {
  if (!lastStroke) { showError("draw a trajectory first (pointer: draw trajectory)"); return Promise.resolve(); }
  return act("map_load", { source: "trajectory", points: lastStroke, width_mm: Number($("stroke-width").value) }, t0);
});
button("load-png", async () => {
  showError(null);
  const f = $("png").files[0];
  if (!f) { showError("choose a PNG file first"); return; }
  let j;
  try {   // a lost connection or a proxy's page instead of the app's answer: said, not swallowed
    const r = await fetch(`/api/map/png?token=${encodeURIComponent(token)}&res_mm=${$("png-res").value}`,
                          { method: "POST", body: await f.arrayBuffer(), headers: { "Content-Type": "image/png" } });
    j = await r.json();
  } catch (e) { showError(`PNG upload failed: ${e.message}; the device keeps its map`); return; }
  if (!j.ok) showError(j.error);
});

// -- ROM -----------------------------------------------------------------------------------
button("rom-start", (t0) => act("rom_start", {}, t0));
button("rom-stop", async (t0) => {
  await act("rom_stop", {}, t0);
  const img = $("rom-preview");
  img.src = `/api/rom.png?token=${encodeURIComponent(token)}&t=${Date.now()}`;
  img.hidden = false;
});
button("rom-keep", (t0) => act("rom_keep", {}, t0));
button("rom-discard", (t0) => { $("rom-preview").hidden = true; return act("rom_discard", {}, t0); });

// -- games ---------------------------------------------------------------------------------
function buildGames() {
  const sel = $("game");
  if (!sel.options.length) {
    for (const [name, g] of Object.entries(status.games)) sel.add(new Option(g.title, name));
    sel.addEventListener("change", buildGameForm);
    buildGameForm();
  }
}
function buildGameForm() {
  const g = status.games[$("game").value];
  $("game-mode").replaceChildren(...g.modes.map((m) => new Option(m.replace("_", " "), m)));
  $("game-options").replaceChildren(...Object.entries(g.options).map(([name, o]) => {
    const l = document.createElement("label");
    l.textContent = o.help;
    const inp = document.createElement("input");
    inp.name = name; inp.dataset.kind = typeof o.default;
    inp.type = typeof o.default === "number" ? "number" : "text"; inp.step = "any"; inp.value = o.default;
    l.append(inp);
    return l;
  }));
}
function gameOptions() {
  const g = status.games[$("game").value], out = {};
  for (const inp of $("game-options").querySelectorAll("input")) {
    const d = g.options[inp.name].default;
    const v = inp.dataset.kind === "number" ? Number(inp.value) : inp.value;
    if (v !== d) out[inp.name] = v;
  }
  return out;
}
button("game-start", (t0) => act("game_start", { name: $("game").value, mode: $("game-mode").value,
  level: Number($("level").value), adapt: $("adapt").checked, options: gameOptions() }, t0));
button("game-stop", (t0) => act("game_stop", {}, t0));
button("pause", (t0) => act("pause", {}, t0));
button("resume", (t0) => act("resume", {}, t0));
const records = new Records({ link, token, act, button, $ });
window.gard.records = records;
button("apply-hand", (t0) => act("hand_spring", { k_n_per_mm: Number($("hand-k").value),
                                                  max_force_n: Number($("hand-cap").value) }, t0));

// -- the live view's pointer: the patient's hand or a drawing tool ---------------------------
const canvas = $("view");
let drag = null;
const tool = () => document.querySelector("input[name=tool]:checked").value;
canvas.addEventListener("pointerdown", (ev) => {
  canvas.setPointerCapture(ev.pointerId);
  const p = view.mm(ev.clientX, ev.clientY), t = tool();
  drag = { tool: t, points: [p], start: p };
  if (t === "hand") link.tell("hand", { x: p[0], y: p[1] });
  else view.overlay = t.startsWith("rect") ? { rect: [p, p], erase: t === "rect_erase" }
    : { points: [p], width: Number($("stroke-width").value), erase: t === "erase" };
});
canvas.addEventListener("pointermove", (ev) => {
  if (!drag) return;
  const p = view.mm(ev.clientX, ev.clientY);
  if (drag.tool === "hand") { link.tell("hand", { x: p[0], y: p[1] }); return; }
  if (drag.tool.startsWith("rect")) { view.overlay.rect = [drag.start, p]; return; }
  const q = drag.points[drag.points.length - 1];
  if (Math.hypot(p[0] - q[0], p[1] - q[1]) >= 1) { drag.points.push(p); view.overlay.points = drag.points; }
});
function endDrag(ev) {
  if (!drag) return;
  const d = drag, p = view.mm(ev.clientX, ev.clientY);
  drag = null;
  if (d.tool === "hand") { link.tell("hand_release"); return; }
  const width = Number($("stroke-width").value);
  let args;
  if (d.tool.startsWith("rect")) args = { tool: d.tool, rect: [d.start[0], d.start[1], p[0], p[1]] };
  else {
    if (d.points.length < 2) d.points.push(p);
    args = { tool: d.tool, points: d.points, width_mm: width };
    if (d.tool === "trajectory") lastStroke = d.points;
  }
  // the stroke stays drawn until the device took it; a stroke begun since then has its own overlay
  const shown = view.overlay;
  act("edit", args).catch(() => {}).finally(() => { if (view.overlay === shown) view.overlay = null; });
}
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);

// -- what the server says ----------------------------------------------------------------------
function loadMap(version) {
  if (version === mapVersion) return;
  mapVersion = version;
  const img = new Image();
  img.onload = () => { view.mapImage = img; };
  img.src = `/api/map.png?token=${encodeURIComponent(token)}&v=${version}`;
}
link.on("status", (s) => {
  const first = status === null;
  status = s;
  $("state").textContent = s.words;
  document.body.dataset.state = s.device.state || "";
  $("map-name").textContent = s.map.name || "–";
  if (s.extent_mm) view.extent = s.extent_mm;
  loadMap(s.map.version);
  if (first) {
    $("bundled").replaceChildren(...Object.entries(s.library).map(([n, t]) => new Option(t, n)));
    $("patient-link").href = "/patient?token=" + encodeURIComponent(token);
    $("hand-panel").hidden = !s.hand;
  }
  buildParams(); buildLimits(); buildGames(); records.onStatus(s);
  if (s.device.params && !$("params").dataset.filled) {   // the device's values, once known
    $("params").dataset.filled = "1"; buildParams(true);
  }
  const r = s.rom;
  $("rom-state").textContent = r.recording ? `recording… ${r.points} points` :
    r.preview ? "preview ready: keep or discard" : r.kept ? "ROM kept" : "no ROM yet (the workspace is used)";
  const g = s.game;
  $("game-state").textContent = !g ? "no game" :
    `${g.title}, ${g.mode.replace("_", " ")}, level ${g.level}${g.adapt ? " (adapting)" : ""}: ` +
    (g.result ? `finished, score ${g.result.score ?? "–"}` : g.paused ? "paused" : g.started ? "playing" : "starting");
  $("log").replaceChildren(...s.log.map((e) => Object.assign(document.createElement("li"),
    { textContent: `${e.t} ${e.text}` })));
});
link.on("log", (e) => {
  const li = Object.assign(document.createElement("li"), { textContent: `${e.t} ${e.text}` });
  $("log").append(li);
  while ($("log").children.length > 40) $("log").firstChild.remove();
  li.scrollIntoView({ block: "nearest" });
});
link.on("map", (m) => loadMap(m.version));
link.on("close", () => { $("state").textContent = "no connection to gard app"; });
let rateN = 0, rateT = nowMs();
link.on("t", (t) => {
  last = t;
  view.addTrail(t.pos_mm);
  rateN += 1;
  if (nowMs() - rateT > 1000) { $("rate").textContent = rateN; rateN = 0; rateT = nowMs(); }
});

// The readouts: a text written only when it changed, and at most 10 times a
// second (a text write is a relayout and a repaint of the page; at every frame
// they were most of the console's main-thread work besides the canvas)
function setText(el, v) { const s = String(v); if (el.textContent !== s) el.textContent = s; }
const READOUT_EVERY_MS = 100;
let readoutMs = 0;
function frame() {
  const t0 = performance.now();
  const t = last, g = status && status.game;
  if (t && t0 - readoutMs >= READOUT_EVERY_MS) {
    readoutMs = t0;
    setText($("rx"), t.pos_mm[0].toFixed(1)); setText($("ry"), t.pos_mm[1].toFixed(1));
    setText($("rv"), Math.hypot(...t.vel_mm_s).toFixed(1)); setText($("rf"), Math.hypot(...t.force_n).toFixed(1));
    if (t.game) setText($("score"), t.game.score);
  }
  view.draw(t, t && t.game, g && g.view, g && g.name);
  link.countFrame(performance.now() - t0);
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
