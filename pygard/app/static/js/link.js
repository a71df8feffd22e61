// The page's WebSocket to the app: telemetry in, commands out (with acks),
// presence answers, and the figures `gard bench` reads (window.gard.stats).
export function params() {
  const q = new URLSearchParams(location.search);
  return { token: q.get("token") || "" };
}

export function nowMs() { return performance.timeOrigin + performance.now(); }

export class Link {
  constructor(role, token) {
    this.role = role;
    this.token = token;
    this.handlers = {};
    this.pending = new Map();
    this.nextId = 1;
    this.open = false;
    this.received = 0;
    this.aliveEvery = 1;   // until the server's status says (alive_every: service.PAGE_ALIVE_EVERY)
    this.stats = { messages: 0, firstMs: null, lastMs: null, latencyMs: [], arrivals: [], rttMs: [], frames: 0, frameWorkMs: [],
                   framesSinceMs: nowMs() };
    this.connect();
  }
  on(type, fn) { (this.handlers[type] ||= []).push(fn); return this; }
  emit(type, msg) { for (const fn of this.handlers[type] || []) fn(msg); }
  connect() {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const ws = new WebSocket(`${proto}://${location.host}/ws?role=${this.role}&token=${encodeURIComponent(this.token)}`);
    this.ws = ws;
    ws.onopen = () => { this.open = true; this.received = 0; this.emit("open", {}); this.send({ cmd: "alive" }); };
    ws.onclose = () => {
      this.open = false;
      for (const [, p] of this.pending) p.reject(new Error("connection to gard app lost"));
      this.pending.clear();
      this.emit("close", {});
      setTimeout(() => this.connect(), 1000);
    };
    ws.onmessage = (ev) => this.receive(JSON.parse(ev.data));
  }
  receive(msg) {
    if (msg.type === "t") {
      const s = this.stats, t = nowMs();
      s.messages += 1;
      this.received += 1;
      if (s.firstMs === null) s.firstMs = t;
      s.lastMs = t;
      if (s.latencyMs.length < 60000) {
        s.latencyMs.push(t - msg.wall_s * 1000);
        s.arrivals.push([msg.seq, t]);   // joined with the server's stage times by gard bench (trace.py)
      }
      // presence: answered from the message handler, which a background tab
      // still runs (its timers are throttled)
      // (and tell how many arrived: the server keeps at most a few in flight)
      if (this.received % this.aliveEvery === 0) this.send({ cmd: "alive", args: { n: this.received } });
    } else if (msg.type === "status" && msg.alive_every) {
      this.aliveEvery = msg.alive_every;
    } else if (msg.type === "ack" && this.pending.has(msg.id)) {
      const p = this.pending.get(msg.id);
      this.pending.delete(msg.id);
      const rtt = nowMs() - p.t0;
      if (this.stats.rttMs.length < 10000) this.stats.rttMs.push(rtt);
      msg.ok ? p.resolve(msg.result) : p.reject(new Error(msg.error));
    }
    this.emit(msg.type, msg);
  }
  send(obj) { if (this.open) this.ws.send(JSON.stringify(obj)); }
  // A command acknowledged by the server once the device answered.
  cmd(cmd, args = {}, t0 = nowMs()) {
    return new Promise((resolve, reject) => {
      if (!this.open) { reject(new Error("not connected to gard app")); return; }
      const id = this.nextId++;
      this.pending.set(id, { resolve, reject, t0 });
      this.ws.send(JSON.stringify({ cmd, id, args }));
    });
  }
  // Fire and forget (pointer moves): no ack.
  tell(cmd, args = {}) { this.send({ cmd, args }); }
  // one animation frame drawn, and how long its work took (gard bench: the page's main thread)
  countFrame(workMs) {
    const s = this.stats;
    s.frames += 1;
    if (s.frameWorkMs.length < 60000) s.frameWorkMs.push(workMs);
  }
}
