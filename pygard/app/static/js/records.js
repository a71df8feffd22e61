// The console's records: the store's patients (pseudonymous ids, no names),
// the chosen patient's sessions, trials and their metrics, plans made and run
// here, the reports, the export and the erasure. Every one is a therapist's
// command, checked on the server (the patient screen can do none of them);
// this page only draws what the server answers.

const el = (tag, { dataset, ...props } = {}, ...children) => {
  const e = Object.assign(document.createElement(tag), props);
  Object.assign(e.dataset, dataset || {});
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
};

export function fmt(v, unit = "") {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  const a = Math.abs(v);
  const s = a >= 1000 ? v.toFixed(0) : a >= 0.01 || a === 0 ? String(Number(v.toPrecision(3))) : v.toExponential(2);
  return unit ? `${s} ${unit}` : s;
}
// "shape:lemniscate" -> "shape:", <wbr>, "lemniscate": a reference wraps after its kind first
const breakAfterColon = (ref) => ref.split(/(?<=:)/).flatMap((part, i) => (i ? [document.createElement("wbr"), part] : [part]));
const when = (iso) => (iso ? iso.slice(0, 16).replace("T", " ") : "—");

// "a=1, b=true, c=text" -> {a: 1, b: true, c: "text"}; the server checks names and values
export function parseParams(text) {
  const out = {};
  for (const part of text.split(/[,;]/).map((p) => p.trim()).filter(Boolean)) {
    const m = part.match(/^([a-z][a-z0-9_]*)\s*=\s*(.+)$/);
    if (!m) throw new Error(`parameter "${part}": write name=value (e.g. path_speed_mm_s=40)`);
    const v = m[2].trim();
    out[m[1]] = v === "true" ? true : v === "false" ? false : Number.isFinite(Number(v)) ? Number(v) : v;
  }
  return out;
}

export class Records {
  constructor({ link, token, act, button: plainButton, $ }) {
    Object.assign(this, { link, token, act, $ });
    // a button's own mistakes (a parameter typed wrong) are shown like the server's
    const button = (id, fn) => plainButton(id, (t0) => Promise.resolve().then(() => fn(t0)).catch((e) => {
      $("error").textContent = e.message || String(e);
      throw e;
    }));
    this.status = null;     // the last status message
    this.data = null;       // the last answer to "records"
    this.draft = [];        // the new plan's exercises
    this.pending = false;
    link.on("records", () => this.refresh());
    link.on("open", () => this.refresh());
    $("patient-select").addEventListener("change", () => {
      act("patient", { id: $("patient-select").value || null }).then(() => this.refresh()).catch(() => {});
    });
    button("session-start", (t0) => act("session_start", {}, t0));
    button("session-end", (t0) => act("session_end", {}, t0));
    button("patient-add", (t0) => act("patient_add", { side: $("new-side").value, limb: $("new-limb").value }, t0));
    button("erase-start", async () => {
      $("erase-typed").value = "";
      $("erase-confirm").hidden = false;
      $("erase-typed").focus();
    });
    button("erase-cancel", async () => { $("erase-confirm").hidden = true; });
    button("erase-do", async (t0) => {
      const id = this.data && this.data.patient && this.data.patient.patient.id;
      await act("patient_erase", { id, confirm: $("erase-typed").value.trim() }, t0);
      $("erase-confirm").hidden = true;
    });
    $("ex-activity").addEventListener("change", () => this.exerciseForm());
    button("ex-add", async () => {
      const ex = this.exercise();
      this.draft.push(ex);
      this.drawDraft();
    });
    button("plan-save", async (t0) => {
      if (!this.draft.length) throw new Error("add an exercise to the plan first");
      await act("prescription_add", { title: $("plan-title").value, exercises: this.draft }, t0);
      this.draft = [];
      $("plan-title").value = "";
      this.drawDraft();
    });
  }

  onStatus(s) {
    const first = this.status === null;
    const before = this.status && this.status.records;
    this.status = s;
    const r = s.records, $ = this.$;
    $("store-state").textContent = !r.available ? `NOT RECORDING: ${r.problem}` :
      r.patient ? `patient ${r.patient}: trials are kept` : "no patient chosen: nothing is recorded";
    $("store-state").classList.toggle("error", !r.available);
    $("session-state").textContent = r.session ? `session ${r.session}` : "no session open";
    $("recording").textContent = s.recording ? `recording trial ${s.recording.trial} (${s.recording.what})`
      : "not recording";
    if (first) this.fillForms();
    if (!before || before.patient !== r.patient || before.session !== r.session) this.refresh();
  }

  async refresh() {
    if (!this.status || !this.status.records.available || !this.link.open) return;
    if (this.pending) { this.again = true; return; }
    this.pending = true;
    try {
      this.data = await this.link.cmd("records", {});
      this.draw();
    } catch (e) {
      this.$("error").textContent = e.message;
    } finally {
      this.pending = false;
      if (this.again) { this.again = false; this.refresh(); }
    }
  }

  // -- forms -----------------------------------------------------------------------------
  fillForms() {
    const s = this.status, $ = this.$;
    $("ex-activity").replaceChildren(
      ...Object.values(s.games).map((g) => new Option(`${g.title} (game)`, g.name)),
      ...Object.keys(s.mode_params).map((m) => new Option(`${m.replace("_", " ")} (mode)`, m)));
    this.exerciseForm();
  }
  exerciseForm() {
    const s = this.status, $ = this.$, act = $("ex-activity").value, g = s.games[act];
    const keep = { mode: $("ex-mode").value, map: $("ex-map").value };   // a redraw keeps the choice
    $("ex-mode").replaceChildren(...(g ? g.modes : [act]).map((m) => new Option(m.replace("_", " "), m)));
    $("ex-level").disabled = !g;
    const maps = g ? [new Option("the game's own, inside the ROM", "")] : [
      new Option("the whole workspace", ""),
      ...Object.entries(s.library).filter(([n]) => n !== "workspace").map(([n, t]) => new Option(t, `shape:${n}`)),
      ...((this.data && this.data.patient && this.data.patient.maps) || []).map(
        (m) => new Option(`${m.kind === "rom" ? "ROM" : "path"} ${m.id} (${when(m.created)})`, `map:${m.id}`))];
    $("ex-map").replaceChildren(...maps);
    for (const [id, v] of [["ex-mode", keep.mode], ["ex-map", keep.map]]) {
      if ([...$(id).options].some((o) => o.value === v)) $(id).value = v;
    }
  }
  exercise() {
    const $ = this.$, act = $("ex-activity").value, g = this.status.games[act];
    const params = parseParams($("ex-params").value);
    if (g) params.level = Number($("ex-level").value);
    const dur = $("ex-duration").value, reps = $("ex-reps").value;
    const ex = { activity: act, mode: $("ex-mode").value, map_ref: $("ex-map").value || null, params };
    if (dur !== "") ex.duration_s = Number(dur);
    if (reps !== "") ex.repetitions = Number(reps);
    return ex;
  }
  drawDraft() {
    this.$("plan-draft").replaceChildren(...this.draft.map((e, i) => el("li", {
      textContent: `${e.activity} (${e.mode}${e.map_ref ? ", " + e.map_ref : ""}) ${JSON.stringify(e.params)}, ` +
        (e.duration_s !== undefined ? `${e.duration_s} s` : "") + (e.repetitions !== undefined ? `${e.repetitions} ×` : ""),
    }, " ", el("button", { type: "button", textContent: "Remove", onclick: () => { this.draft.splice(i, 1); this.drawDraft(); } }))));
  }

  // -- what the store holds --------------------------------------------------------------------
  url(path) { return `/api/records/${path}?token=${encodeURIComponent(this.token)}`; }

  draw() {
    const d = this.data, $ = this.$, cur = d.status.patient;
    $("records-where").textContent = `kept in ${d.where}`;
    if (!$("new-side").options.length) {
      $("new-side").replaceChildren(...d.sides.map((v) => new Option(v, v)));
      $("new-limb").replaceChildren(...d.limbs.map((v) => new Option(v, v)));
    }
    $("patient-select").replaceChildren(new Option("no patient (nothing is recorded)", ""),
      ...d.patients.map((p) => new Option(`${p.id} (${p.side} ${p.limb})`, p.id)));
    $("patient-select").value = cur || "";
    $("patients").tBodies[0].replaceChildren(...d.patients.map((p) => el("tr", { className: p.id === cur ? "current" : "" },
      el("td", { textContent: p.id }), el("td", { textContent: p.added.slice(0, 10) }), el("td", { textContent: p.side }),
      el("td", { textContent: p.limb }), el("td", { textContent: String(p.sessions) }),
      el("td", { textContent: when(p.last_session) }),
      el("td", {}, p.id === cur ? "chosen" : el("button", {
        type: "button", textContent: "Open", ariaLabel: `Open ${p.id}`,
        onclick: () => this.act("patient", { id: p.id }).catch(() => {}),
      })))));
    const h = d.patient;
    $("patient-records").hidden = !h;
    if (!h) { $("plan").replaceChildren(); this.exerciseForm(); return; }
    const pid = h.patient.id;
    $("patient-title").textContent = `Patient ${pid} (${h.patient.side} ${h.patient.limb}, added ${when(h.patient.added)})`;
    $("progress-html").href = this.url(`progress/${pid}.html`);
    $("progress-pdf").href = this.url(`progress/${pid}.pdf`);
    $("export-zip").href = this.url(`export/${pid}.zip`);
    $("erase-id").textContent = pid;
    this.drawSessions(h);
    this.drawPlans(h);
    this.exerciseForm();
  }

  drawSessions(h) {
    const mets = h.shown_metrics;
    // [heading, tooltip]: a metric's short heading, its full label on hover
    const head = [...["#", "activity", "mode", "map", "duration", "score", "success", "attempts", "assistance", "end"]
      .map((c) => [c, ""]), ...mets.map((m) => [m.unit ? `${m.short} (${m.unit})` : m.short, m.label])];
    this.$("sessions").replaceChildren(...(h.sessions.length ? [...h.sessions].reverse().map((s) => {
      const cap = el("caption", {},
        `Session ${s.id} · ${when(s.started)} · ${s.device}` + (s.prescription ? ` · plan ${s.prescription}` : "") +
        ` · ${s.ended ? "ended " + when(s.ended) : "open"} · `,
        el("a", { href: this.url(`session/${s.id}.html`), target: "_blank", textContent: "Session report" }),
        el("a", { href: this.url(`session/${s.id}.pdf`), download: "", textContent: "PDF" }));
      // words wrap, a map's reference anywhere (class "ref"), numbers never (class "num")
      const rows = s.trials.map((t, i) => el("tr", { dataset: { trial: t.id } },
        ...[String(i + 1), t.activity.replace("_", " "), t.mode.replace("_", " ")].map((c) => el("td", { textContent: c })),
        el("td", { className: "ref" }, ...breakAfterColon(t.map_ref || "workspace")),
        ...[fmt(t.duration_s, "s"), fmt(t.score), t.success === null ? "—" : t.success ? "yes" : "no",
          t.attempts[1] ? `${t.attempts[0]}/${t.attempts[1]}` : "—", fmt(t.assistance_level)]
          .map((c) => el("td", { className: "num", textContent: c })),
        el("td", { textContent: t.end_reason || "recording" }),
        ...mets.map((m) => {
          const v = t.metrics[m.name];
          return el("td", { className: "num", textContent: v ? fmt(v.value) : "—", title: v && v.reason ? v.reason : "" });
        })));
      return el("table", { ariaLabel: `Session ${s.id}` }, cap,
        el("thead", {}, el("tr", {}, ...head.map(([c, full]) => el("th", { scope: "col", textContent: c, title: full })))),
        el("tbody", {}, ...(rows.length ? rows : [el("tr", {}, el("td", { colSpan: head.length, textContent: "no trial yet" }))])));
    }) : [el("p", { className: "hint", textContent: "no session yet" })]));
  }

  drawPlans(h) {
    const open = h.sessions.find((s) => s.id === h.open_session);
    const active = h.prescriptions.find((rx) => rx.active);
    this.$("plans").replaceChildren(...(h.prescriptions.length ? [...h.prescriptions].reverse().map((rx) => el("div", {},
      el("p", { textContent: `${rx.active ? "Active plan" : "Earlier plan"} ${rx.id}${rx.title ? " “" + rx.title + "”" : ""}, ${when(rx.created)}` }),
      el("ol", {}, ...rx.exercises.map((e) => el("li", { textContent: e.text })))))
      : [el("p", { className: "hint", textContent: "no plan yet" })]));
    // the aside: the active plan's exercises, each run from here
    this.$("plan").replaceChildren(...(active ? active.exercises.map((e) => {
      const done = open && open.prescription === active.id ? open.trials.filter((t) => t.exercise === e.position).length : 0;
      const of = e.repetitions ? ` (${done} of ${e.repetitions} done)` : done ? ` (${done} done)` : "";
      return el("li", {}, `${e.text}${of} `, el("button", {
        type: "button", textContent: "Run", ariaLabel: `Run exercise ${e.position + 1}`,
        onclick: () => this.act("exercise_run", { prescription: active.id, position: e.position }).catch(() => {}),
      }));
    }) : [el("li", { className: "hint", textContent: "no plan: make one under Records" })]));
  }
}
