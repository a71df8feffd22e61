// Drawing in device millimetres (y up) on a canvas: the map, the handle,
// its trail, the force vector, the pointer's spring and the game. The page
// only draws what the telemetry and the game state say.
export class WorldView {
  constructor(canvas, { theme = "console" } = {}) {
    this.canvas = canvas;
    // opaque: every frame paints the whole background, and the compositor
    // need not blend the canvas with the page (software compositing costs
    // the browser most of its time per frame, docs/app.md)
    this.ctx = canvas.getContext("2d", { alpha: false });
    this.extent = [0, 650, 0, 550];   // x0, x1, y0, y1 mm
    this.focus = null;                // [x0, x1, y0, y1] to zoom on (the game's field)
    this.mapImage = null;
    this.trail = [];
    this.theme = theme;
    this.overlay = null;              // a shape being drawn: {kind, points | rect}
  }
  resize() {
    const r = this.canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(50, Math.round(r.width * dpr)), h = Math.max(50, Math.round(r.height * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) { this.canvas.width = w; this.canvas.height = h; }
    const [x0, x1, y0, y1] = this.focus || this.extent;
    const s = Math.min(w / (x1 - x0), h / (y1 - y0));
    this.s = s;
    this.ox = (w - (x1 - x0) * s) / 2 - x0 * s;
    this.oy = (h - (y1 - y0) * s) / 2 + y1 * s;
  }
  px(x, y) { return [this.ox + x * this.s, this.oy - y * this.s]; }
  get palette() { return THEMES[this.theme]; }
  // canvas client coordinates -> mm
  mm(clientX, clientY) {
    const r = this.canvas.getBoundingClientRect();
    const dpr = this.canvas.width / r.width;
    const cx = (clientX - r.left) * dpr, cy = (clientY - r.top) * dpr;
    return [(cx - this.ox) / this.s, (this.oy - cy) / this.s];
  }
  // mm -> the page's client coordinates (what a pointer event carries)
  client(x, y) {
    this.resize();
    const r = this.canvas.getBoundingClientRect(), k = r.width / this.canvas.width, [u, v] = this.px(x, y);
    return [r.left + u * k, r.top + v * k];
  }
  addTrail(p) {
    this.trail.push(p);
    if (this.trail.length > 300) this.trail.shift();
  }
  // Draws a frame; false (and nothing drawn) when it would be the frame on
  // screen again: the same telemetry set, map image, view and size, no
  // shape being drawn. An unchanged canvas is not rastered or composited
  // again, which on a software-rendered page is most of the browser's work.
  draw(t, game, gameView, gameName) {
    const r = this.canvas.getBoundingClientRect();
    const img = this.mapImage, f = this.focus || this.extent;
    const key = [t, img, img && img.complete, r.width, r.height, window.devicePixelRatio, f[0], f[1], f[2], f[3],
                 this.extent, gameName, gameView];
    if (!this.overlay && this.drawn && key.every((v, i) => v === this.drawn[i])) return false;
    this.drawn = key;
    this.resize();
    const c = this.ctx, th = THEMES[this.theme];
    c.fillStyle = th.background;
    c.fillRect(0, 0, this.canvas.width, this.canvas.height);
    // the patient sees the map only where it is the game (the maze's corridors)
    const showMap = this.theme === "console" || !game || gameName === "maze";
    if (showMap && this.mapImage && this.mapImage.complete && this.mapImage.naturalWidth) {
      const [x0, x1, y0, y1] = this.extent;
      const [ax, ay] = this.px(x0, y1), [bx, by] = this.px(x1, y0);
      c.save();
      c.globalAlpha = th.mapAlpha;
      c.imageSmoothingEnabled = false;
      c.drawImage(this.mapImage, ax, ay, bx - ax, by - ay);
      c.restore();
    }
    if (game && RENDER[gameName]) RENDER[gameName](this, game, gameView || {}, th);
    if (th.trail && this.trail.length > 1) {
      c.strokeStyle = th.trail; c.lineWidth = 2; c.beginPath();
      this.trail.forEach(([x, y], i) => { const [u, v] = this.px(x, y); i ? c.lineTo(u, v) : c.moveTo(u, v); });
      c.stroke();
    }
    if (this.overlay) this.drawOverlay(th);
    if (!t) return true;
    const [hx, hy] = this.px(t.pos_mm[0], t.pos_mm[1]);
    if (t.hand && t.hand.pointer) {   // the virtual spring from the pointer to the handle
      const [qx, qy] = this.px(t.hand.pointer[0], t.hand.pointer[1]);
      c.strokeStyle = th.spring; c.lineWidth = 2; c.setLineDash([6, 4]);
      c.beginPath(); c.moveTo(qx, qy); c.lineTo(hx, hy); c.stroke(); c.setLineDash([]);
      c.fillStyle = th.spring; c.beginPath(); c.arc(qx, qy, 5, 0, 2 * Math.PI); c.fill();
    }
    if (th.force) {   // the force the load cell measures, 2 mm per N
      const f = t.force_n, k = 2 * this.s;
      c.strokeStyle = th.force; c.lineWidth = 3;
      c.beginPath(); c.moveTo(hx, hy); c.lineTo(hx + f[0] * k, hy - f[1] * k); c.stroke();
    }
    c.fillStyle = th.handle; c.strokeStyle = th.handleEdge; c.lineWidth = 2;
    c.beginPath(); c.arc(hx, hy, Math.max(6, 5 * this.s), 0, 2 * Math.PI); c.fill(); c.stroke();
    return true;
  }
  drawOverlay(th) {
    const c = this.ctx, o = this.overlay;
    c.strokeStyle = o.erase ? th.erase : th.draw;
    c.lineWidth = Math.max(2, (o.width || 2) * this.s);
    c.lineCap = "round"; c.lineJoin = "round";
    if (o.points && o.points.length) {
      c.beginPath();
      o.points.forEach(([x, y], i) => { const [u, v] = this.px(x, y); i ? c.lineTo(u, v) : c.moveTo(u, v); });
      c.stroke();
    }
    if (o.rect) {
      const [a, b] = o.rect, [u0, v0] = this.px(a[0], a[1]), [u1, v1] = this.px(b[0], b[1]);
      c.lineWidth = 2; c.strokeRect(Math.min(u0, u1), Math.min(v0, v1), Math.abs(u1 - u0), Math.abs(v1 - v0));
    }
  }
  rect(x0, y0, x1, y1, fill) {
    const [a, b] = this.px(x0, y1), [c2, d] = this.px(x1, y0);
    this.ctx.fillStyle = fill; this.ctx.fillRect(a, b, c2 - a, d - b);
  }
  disc(x, y, r, fill, stroke) {
    const [u, v] = this.px(x, y), c = this.ctx;
    c.beginPath(); c.arc(u, v, Math.max(2, r * this.s), 0, 2 * Math.PI);
    if (fill) { c.fillStyle = fill; c.fill(); }
    if (stroke) { c.strokeStyle = stroke; c.lineWidth = 3; c.stroke(); }
  }
}

// The game's region of interest (for the patient's screen).
export function gameFocus(name, view, state) {
  const pad = 15;
  if (name === "breakout" && view.field) { const [x, y, w, h] = view.field; return [x - pad, x + w + pad, y - pad, y + h + pad]; }
  if (name === "maze" && state && state.origin) {
    const [x, y] = state.origin, w = state.cols * state.pitch_mm, h = state.rows * state.pitch_mm;
    return [x - pad - 10, x + w + pad, y - pad - 10, y + h + pad];
  }
  if (name === "reaching" && view.centre) {
    const r = view.radius_mm + 40; return [view.centre[0] - r, view.centre[0] + r, view.centre[1] - r, view.centre[1] + r];
  }
  if (name === "tracing" && view.path) {
    const xs = view.path.map(p => p[0]), ys = view.path.map(p => p[1]);
    return [Math.min(...xs) - 30, Math.max(...xs) + 30, Math.min(...ys) - 30, Math.max(...ys) + 30];
  }
  return null;
}

const THEMES = {
  console: { background: "#1d2127", mapAlpha: 1, trail: "#3fa7ff", spring: "#ffb300", force: "#ff5252",
             handle: "#ffffff", handleEdge: "#000", draw: "#00e676", erase: "#ff1744", ball: "#fff",
             paddle: "#4fc3f7", brick: "#ffca28", corridor: null, goal: "#00e676", target: "#ffca28",
             centre: "#90a4ae", path: "#4fc3f7", done: "#00e676" },
  // the patient's screen: large, high contrast
  patient: { background: "#000", mapAlpha: 1, trail: null, spring: "#ffb300", force: null,
             handle: "#ffff00", handleEdge: "#fff", draw: "#00e676", erase: "#ff1744", ball: "#fff",
             paddle: "#00e5ff", brick: "#ffd600", goal: "#00e676", target: "#ffd600", centre: "#fff",
             path: "#00e5ff", done: "#00e676" },
};

const RENDER = {
  breakout(v, g, view, th) {
    const [x, y, w, h] = g.field, c = v.ctx;
    c.strokeStyle = th.centre; c.lineWidth = 2;
    const [a, b] = v.px(x, y + h), [c2, d] = v.px(x + w, y); c.strokeRect(a, b, c2 - a, d - b);
    for (const [bx, by, bw, bh] of g.bricks) v.rect(bx + 0.6, by + 0.6, bx + bw - 0.6, by + bh - 0.6, th.brick);
    const [px, py, pw] = g.paddle;
    v.rect(px - pw / 2, py - 0.02 * h, px + pw / 2, py, th.paddle);
    if (g.ball) v.disc(g.ball[0], g.ball[1], g.ball[2], th.ball);
  },
  maze(v, g, view, th) {
    if (g.goal_mm) v.disc(g.goal_mm[0], g.goal_mm[1], (g.corridor_mm || 2 * (g.goal_radius_mm || 8)) / 2, th.goal);
  },
  reaching(v, g, view, th) {
    for (const p of g.targets) v.disc(p[0], p[1], g.target_r_mm, null, th.centre);
    v.disc(g.goal[0], g.goal[1], g.target_r_mm, g.holding ? th.done : th.target);
  },
  tracing(v, g, view, th) {
    const c = v.ctx, path = view.path || [];
    c.strokeStyle = th.path; c.lineWidth = Math.max(3, (view.band_mm || 3) * v.s); c.lineCap = "round";
    c.globalAlpha = 0.5; c.beginPath();
    path.forEach(([x, y], i) => { const [u, w] = v.px(x, y); i ? c.lineTo(u, w) : c.moveTo(u, w); });
    c.stroke(); c.globalAlpha = 1;
    if (g.at) v.disc(g.at[0], g.at[1], 4, th.done);
  },
};
