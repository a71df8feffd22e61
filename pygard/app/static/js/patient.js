// The patient's screen: the game, large and high-contrast; nothing to press
// but Pause. On the emulated device, dragging on the screen is the hand.
import { Link, params } from "./link.js";
import { WorldView, gameFocus } from "./view.js";

const { token } = params();
const link = new Link("patient", token);
const view = new WorldView(document.getElementById("view"), { theme: "patient" });
const $ = (id) => document.getElementById(id);
let status = null, last = null, mapVersion = -1;
window.gard = { link, view, get status() { return status; }, get telemetry() { return last; } };

function paused() { const g = status && status.game; return !!(g && g.paused); }
$("pause").addEventListener("click", () => {
  link.cmd(paused() ? "resume" : "pause").catch((e) => { $("message").textContent = e.message; });
});

const canvas = $("view");
let down = false;
canvas.addEventListener("pointerdown", (ev) => {
  canvas.setPointerCapture(ev.pointerId); down = true;
  const [x, y] = view.mm(ev.clientX, ev.clientY); link.tell("hand", { x, y });
});
canvas.addEventListener("pointermove", (ev) => {
  if (!down) return;
  const [x, y] = view.mm(ev.clientX, ev.clientY); link.tell("hand", { x, y });
});
for (const e of ["pointerup", "pointercancel"]) canvas.addEventListener(e, () => { down = false; link.tell("hand_release"); });

function loadMap(version) {
  if (version === mapVersion) return;
  mapVersion = version;
  const img = new Image();
  img.onload = () => { view.mapImage = img; };
  img.src = `/api/map.png?token=${encodeURIComponent(token)}&v=${version}`;
}
link.on("status", (s) => {
  status = s;
  if (s.extent_mm) view.extent = s.extent_mm;
  loadMap(s.map.version);
  const g = s.game;
  $("pause").textContent = g && g.paused ? "Resume" : "Pause";
  $("message").textContent = !g ? "Waiting for the therapist" : g.result ? `Well done! Score ${g.result.score ?? ""}` :
    g.paused ? "Paused" : g.title;
});
link.on("map", (m) => loadMap(m.version));
link.on("close", () => { $("message").textContent = "Connecting…"; });
link.on("t", (t) => { last = t; });

// a text written only when it changes: writing the same text every frame
// would relayout and repaint the page each frame
function setText(el, v) { const s = String(v); if (el.textContent !== s) el.textContent = s; }

function frame() {
  const t0 = performance.now();
  const t = last, g = status && status.game;
  if (t && t.game) setText($("score"), t.game.score);
  view.focus = g ? gameFocus(g.name, g.view || {}, t && t.game) : null;
  view.draw(t, t && t.game, g && g.view, g && g.name);
  link.countFrame(performance.now() - t0);
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
