"""Reports a therapist reads: one session, and a patient's progress across
sessions, as a self-contained HTML page or a PDF (matplotlib's PdfPages).

* Session report: the trials' outcomes (score, success, the attempts of a
  game that succeeded, from the trial's events) and metrics, each trial's
  path over its map (with the prescribed path and target) and its speed
  profile (movement window, threshold, peak).
* Progress report: each metric's trend over the sessions (every trial a dot,
  each session's mean a line) with the first session as the baseline, a table
  of baseline, latest and change, the recorded ranges of motion over time,
  and the first and latest sessions' paths and speed profiles side by side.

Every axis has its unit. Figures are matplotlib ``Figure`` objects (no pyplot
state), so the app may build reports from several threads.
``scenario_metrics_markdown`` is ``gard report``'s table of the same metrics
for the paper's experiments.
"""
from __future__ import annotations

import base64
import datetime as dt
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from . import metrics as M
from .errors import GardError, GardInvalidArgument

PER_FIGURE = 6          # trials per figure of paths / speed profiles
TABLE_METRICS = [m.name for m in M.CLINICAL_METRICS]


# -- what a report shows ---------------------------------------------------------
@dataclass
class TrialView:
    trial: object
    metrics: dict
    kin: Optional[M.TrialKinematics] = None   # recomputed from the telemetry, for the plots
    geometry: object = None
    problem: Optional[str] = None              # e.g. the telemetry file is missing
    pos_mm: Optional[np.ndarray] = None        # the recorded positions (finite rows)
    events: list = field(default_factory=list)  # pygard.store.Event, in order (a game's outcomes ...)


@dataclass
class SessionView:
    session: object
    trials: list = field(default_factory=list)


def _trial_view(store, t) -> TrialView:
    from .store.store import Geometry

    v = TrialView(t, store.metrics(t.id), events=store.events(t.id))
    try:
        v.geometry = store.geometry(t.map_ref)
    except GardError as e:
        v.geometry, v.problem = Geometry(), str(e)
    try:
        rec = store.telemetry(t.id)
    except GardError as e:
        v.problem = str(e)
        return v
    mp = t.metrics_params or {}
    force = rec.force_n if np.any(np.isfinite(rec.force_n)) else None
    v.kin = M.clinical(rec.t_s, rec.pos_mm, force, target_mm=t.target_mm,
                       threshold_mm_s=mp.get("threshold_mm_s", M.ONSET_THRESHOLD_MM_S),
                       cutoff_hz=mp.get("cutoff_hz", M.LOWPASS_HZ))
    v.pos_mm = rec.pos_mm[np.all(np.isfinite(rec.pos_mm), axis=1)]
    return v


def session_view(store, session_id: str) -> SessionView:
    s = store.session(session_id)
    return SessionView(s, [_trial_view(store, t) for t in store.trials(s.id)])


# -- formatting ------------------------------------------------------------------
def _when(t: Optional[dt.datetime]) -> str:
    return "—" if t is None else t.strftime("%Y-%m-%d %H:%M UTC")


def fmt(v: Optional[float], unit: str = "") -> str:
    if v is None or not math.isfinite(v):
        return "—"
    a = abs(v)
    s = f"{v:.0f}" if a >= 1000 else f"{v:.3g}" if a >= 0.01 or a == 0 else f"{v:.2e}"
    return f"{s} {unit}".strip()


def _axis_label(name: str) -> str:
    info = M.METRIC_INFO[name]
    return f"{info.label} ({info.unit})" if info.unit else info.label


# -- figures ---------------------------------------------------------------------
def _fig(w, h):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


MAP_PIXELS = 500  # the map behind a path is drawn at most this many cells across


def _draw_map(ax, geometry, bounds):
    (lo, hi) = bounds
    pad = max(10.0, 0.08 * float(np.max(hi - lo)))
    lo, hi = lo - pad, hi + pad
    m = getattr(geometry, "mrm", None)
    if m is not None:
        # Only the cells in view, decimated: a whole-workspace map at 0.25 mm
        # is 5.7 M cells, which a PDF would carry as one image.
        ox, oy = m.origin_mm
        r = m.res_mm
        i0, i1 = (int(np.clip(np.floor((v - ox) / r), 0, m.width)) for v in (lo[0], hi[0] + r))
        j0, j1 = (int(np.clip(np.floor((v - oy) / r), 0, m.height)) for v in (lo[1], hi[1] + r))
        if i1 > i0 and j1 > j0:
            k = max(1, int(np.ceil(max(i1 - i0, j1 - j0) / MAP_PIXELS)))
            sub = m.to_mask()[j0:j1:k, i0:i1:k]
            ax.imshow(sub, origin="lower", extent=(ox + i0 * r, ox + (i0 + sub.shape[1] * k) * r,
                                                    oy + j0 * r, oy + (j0 + sub.shape[0] * k) * r),
                      cmap="Greys", alpha=0.3, interpolation="nearest", vmin=0, vmax=1.6)
    path = getattr(geometry, "path_mm", None)
    if path is not None:
        p = np.asarray(path)
        if geometry.path_closed:
            p = np.vstack([p, p[:1]])
        ax.plot(p[:, 0], p[:, 1], ls="--", lw=0.8, color="0.35", label="prescribed path")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")


def _trial_title(i: int, v: TrialView) -> str:
    t = v.trial
    out = f"{i}. {t.activity}" + (f" ({t.mode})" if t.activity != t.mode else "")
    if t.map_ref:
        out += f", {t.map_ref}"
    return out


def path_figures(views: list, title: str) -> list:
    """Each trial's path over its map, PER_FIGURE to a figure."""
    figs = []
    for k in range(0, len(views), PER_FIGURE):
        chunk = views[k:k + PER_FIGURE]
        cols = min(3, len(chunk))
        rows = math.ceil(len(chunk) / cols)
        fig = _fig(4.0 * cols, 3.6 * rows)
        fig.suptitle(f"{title}: paths over the map" + (f" ({k + 1}–{k + len(chunk)})" if len(views) > PER_FIGURE
                                                        else ""))
        for j, v in enumerate(chunk):
            ax = fig.add_subplot(rows, cols, j + 1)
            ax.set_title(_trial_title(k + j + 1, v), fontsize=8)
            if v.pos_mm is None or len(v.pos_mm) == 0:
                ax.text(0.5, 0.5, v.problem or "no telemetry", ha="center", va="center", wrap=True, fontsize=7,
                        transform=ax.transAxes)
                ax.set_xlabel("x (mm)")
                ax.set_ylabel("y (mm)")
                continue
            pos = v.pos_mm
            pts = [pos] + ([np.asarray(v.trial.target_mm)[None]] if v.trial.target_mm else [])
            allp = np.vstack(pts)
            _draw_map(ax, v.geometry, (allp.min(axis=0), allp.max(axis=0)))
            ax.plot(pos[:, 0], pos[:, 1], lw=1.0, color="tab:blue", label="patient's path")
            ax.plot(pos[0, 0], pos[0, 1], "o", ms=4, color="tab:green", label="start")
            if v.trial.target_mm:
                ax.plot(*v.trial.target_mm, "x", ms=8, mew=2, color="tab:red", label="target")
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.legend(fontsize=6, loc="best")
        figs.append(fig)
    return figs


def speed_figures(views: list, title: str) -> list:
    """Each trial's speed profile: the movement window shaded, the onset
    threshold and the peak marked."""
    figs = []
    for k in range(0, len(views), PER_FIGURE):
        chunk = views[k:k + PER_FIGURE]
        cols = min(3, len(chunk))
        rows = math.ceil(len(chunk) / cols)
        fig = _fig(4.0 * cols, 2.6 * rows)
        fig.suptitle(f"{title}: speed profiles" + (f" ({k + 1}–{k + len(chunk)})" if len(views) > PER_FIGURE else ""))
        for j, v in enumerate(chunk):
            ax = fig.add_subplot(rows, cols, j + 1)
            ax.set_title(_trial_title(k + j + 1, v), fontsize=8)
            ax.set_xlabel("time (s)")
            ax.set_ylabel("speed (mm/s)")
            ax.tick_params(labelsize=7)
            if v.kin is None or len(v.kin.speed_mm_s) == 0:
                ax.text(0.5, 0.5, v.problem or "no telemetry", ha="center", va="center", fontsize=7,
                        transform=ax.transAxes)
                continue
            ax.plot(v.kin.t_s, v.kin.speed_mm_s, lw=1.0, color="tab:blue")
            thr = v.kin.params["threshold_mm_s"]
            ax.axhline(thr, ls=":", lw=0.8, color="0.4", label=f"onset threshold {thr:g} mm/s")
            if v.kin.onset_s is not None:
                ax.axvspan(v.kin.onset_s, v.kin.offset_s, color="tab:orange", alpha=0.12, label="movement")
                pk = v.kin.values["peak_speed_mm_s"]
                if pk.ok:
                    ax.plot(v.kin.onset_s + v.kin.values["time_to_peak_s"].value, pk.value, "v", color="tab:red",
                            ms=5, label=f"peak {pk.value:.0f} mm/s")
            if j == 0:
                ax.legend(fontsize=6, loc="upper right")
        figs.append(fig)
    return figs


def _session_means(sessions: list) -> dict:
    """metric -> (per-session mean or NaN, [(session index, trial value)])."""
    out = {}
    for name in TABLE_METRICS:
        means, dots = [], []
        for i, sv in enumerate(sessions):
            vals = [v.metrics[name].value for v in sv.trials
                    if name in v.metrics and v.metrics[name].ok and math.isfinite(v.metrics[name].value)]
            dots += [(i, x) for x in vals]
            means.append(float(np.mean(vals)) if vals else float("nan"))
        out[name] = (means, dots)
    return out


def trend_figures(sessions: list, means: dict) -> list:
    names = [n for n in TABLE_METRICS if means[n][1]]
    figs = []
    labels = [f"{i + 1}\n{s.session.started_at:%m-%d}" for i, s in enumerate(sessions)]
    for k in range(0, len(names), 6):
        chunk = names[k:k + 6]
        cols = min(3, len(chunk))
        rows = math.ceil(len(chunk) / cols)
        fig = _fig(4.2 * cols, 3.0 * rows)
        fig.suptitle("Metrics over the sessions (dashed: the first session, the baseline)")
        for j, name in enumerate(chunk):
            info = M.METRIC_INFO[name]
            ax = fig.add_subplot(rows, cols, j + 1)
            sm, dots = means[name]
            x = np.arange(len(sessions))
            if dots:
                dx, dy = zip(*dots)
                ax.plot(dx, dy, ".", color="tab:blue", alpha=0.35, ms=5, label="trials")
            ax.plot(x, sm, "o-", color="tab:blue", lw=1.5, ms=4, label="session mean")
            if math.isfinite(sm[0]):
                ax.axhline(sm[0], ls="--", lw=1, color="tab:gray", label="baseline")
            better = {"lower": " (lower is better)", "higher": " (higher is better)"}.get(info.better, "")
            ax.set_title(info.label + better, fontsize=8)
            ax.set_xlabel("session (number, date)")
            ax.set_ylabel(_axis_label(name))
            ax.set_xticks(x, labels if len(sessions) <= 12 else [str(i + 1) for i in x], fontsize=6)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.legend(fontsize=6)
        figs.append(fig)
    return figs


def rom_figure(maps: list):
    roms = [m for m in maps if m.kind == "rom"]
    if not roms:
        return None
    import matplotlib

    fig = _fig(5.5, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    cmap = matplotlib.colormaps["viridis"]
    allp = np.vstack([np.asarray(m.points_mm) for m in roms])
    for i, m in enumerate(roms):
        p = np.asarray(m.points_mm)
        p = np.vstack([p, p[:1]])
        area = float(m.build().to_mask().sum()) * m.res_mm ** 2
        ax.plot(p[:, 0], p[:, 1], lw=1.5, color=cmap(i / max(1, len(roms) - 1)),
                label=f"{m.created_at:%Y-%m-%d} {m.label}: {area / 100:.0f} cm²")
    pad = 15.0
    ax.set_xlim(allp[:, 0].min() - pad, allp[:, 0].max() + pad)
    ax.set_ylim(allp[:, 1].min() - pad, allp[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title("Recorded ranges of motion (area of the ROM map)", fontsize=9)
    ax.legend(fontsize=7)
    return fig


def compare_figure(first: SessionView, latest: SessionView):
    """Paths and speed profiles of the first and the latest session."""
    fig = _fig(10, 7.5)
    fig.suptitle("First session and latest session")
    for col, sv in enumerate((first, latest)):
        views = [v for v in sv.trials if v.pos_mm is not None and len(v.pos_mm)]
        ax = fig.add_subplot(2, 2, 1 + col)
        ax.set_title(f"{'first' if col == 0 else 'latest'}: {_when(sv.session.started_at)}, paths", fontsize=8)
        ax2 = fig.add_subplot(2, 2, 3 + col)
        ax2.set_title("speed from movement onset", fontsize=8)
        ax2.set_xlabel("time from onset (s)")
        ax2.set_ylabel("speed (mm/s)")
        if not views:
            ax.text(0.5, 0.5, "no telemetry", ha="center", va="center", transform=ax.transAxes)
            ax.set_xlabel("x (mm)")
            ax.set_ylabel("y (mm)")
            continue
        allp = np.vstack([v.pos_mm for v in views])
        # one map behind them only if they all had it
        same = len({v.trial.map_ref for v in views}) == 1
        _draw_map(ax, views[0].geometry if same else None, (allp.min(axis=0), allp.max(axis=0)))
        for i, v in enumerate(views, 1):
            ax.plot(v.pos_mm[:, 0], v.pos_mm[:, 1], lw=0.8, alpha=0.8, label=f"{i}. {v.trial.activity}")
            t0 = v.kin.onset_s if v.kin.onset_s is not None else 0.0
            ax2.plot(v.kin.t_s - t0, v.kin.speed_mm_s, lw=0.8, alpha=0.8)
        if len(views) <= 8:
            ax.legend(fontsize=6)
        ax.tick_params(labelsize=7)
        ax2.tick_params(labelsize=7)
    return fig


# -- tables ------------------------------------------------------------------------
def session_table(sv: SessionView) -> tuple:
    """(header, rows) — one row per trial's outcome."""
    header = ["#", "activity", "mode", "map", "duration", "score", "success", "attempts", "assistance", "end"]
    rows = []
    for i, v in enumerate(sv.trials, 1):
        t = v.trial
        rows.append([str(i), t.activity, t.mode, t.map_ref or "workspace", fmt(t.duration_s, "s"),
                     fmt(t.score), "—" if t.success is None else ("yes" if t.success else "no"),
                     _rate([e.data.get("success") for e in v.events if e.kind == "outcome"]),
                     fmt(t.assistance_level), t.end_reason or "recording"])
    return header, rows


def metric_table(views: list) -> tuple:
    """(header, rows, reasons): metrics down, trials across; a missing
    value's reason is footnoted."""
    header = ["metric", "unit"] + [str(i) for i in range(1, len(views) + 1)]
    reasons: dict = {}
    rows = []
    for name in TABLE_METRICS:
        info = M.METRIC_INFO[name]
        row = [info.label, info.unit]
        for v in views:
            m = v.metrics.get(name)
            if m is None:
                row.append("—")
            elif m.ok:
                row.append(fmt(m.value))
            else:
                key = m.reason or "not computed"
                reasons.setdefault(key, len(reasons) + 1)
                row.append(f"— [{reasons[key]}]")
        rows.append(row)
    return header, rows, {n: r for r, n in reasons.items()}


def progress_table(sessions: list, means: dict) -> list:
    rows = []
    for name in TABLE_METRICS:
        sm, dots = means[name]
        if not dots:
            continue
        info = M.METRIC_INFO[name]
        base = sm[0]
        last = next((x for x in reversed(sm) if math.isfinite(x)), float("nan"))
        change = "—"
        verdict = ""
        if math.isfinite(base) and math.isfinite(last):
            d = last - base
            change = f"{d:+.3g}" + (f" ({100 * d / abs(base):+.0f} %)" if base != 0 else "")
            if info.better and d != 0:
                verdict = "better" if (d < 0) == (info.better == "lower") else "worse"
        rows.append([info.label, info.unit, fmt(base), fmt(last), change, verdict])
    return rows


# -- output ------------------------------------------------------------------------
_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>
 body { font-family: system-ui, sans-serif; margin: 2em; color: #222; max-width: 1280px; }
 table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
 th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
 th:first-child, td:first-child { text-align: left; }
 caption { text-align: left; font-weight: bold; padding: 0.3em 0; }
 img { max-width: 100%; display: block; margin: 0.5em 0 1.5em; }
 .meta { color: #555; } .better { color: #11772a; } .worse { color: #a3261b; }
 .problem { color: #a3261b; }
</style></head><body>
<h1>{{ title }}</h1>
<p class="meta">{% for k, v in meta %}<b>{{ k }}</b>: {{ v }}{% if not loop.last %} · {% endif %}{% endfor %}</p>
{% for p in problems %}<p class="problem">{{ p }}</p>{% endfor %}
{% for t in tables %}
<table><caption>{{ t.caption }}</caption>
<thead><tr>{% for h in t.header %}<th scope="col">{{ h }}</th>{% endfor %}</tr></thead>
<tbody>{% for r in t.rows %}<tr>{% for c in r %}<td{% if c in ("better", "worse") %} class="{{ c }}"{% endif %}>{{ c }}</td>{% endfor %}</tr>{% endfor %}</tbody>
</table>
{% if t.notes %}<ol class="meta">{% for n, r in t.notes.items() %}<li value="{{ n }}">{{ r }}</li>{% endfor %}</ol>{% endif %}
{% endfor %}
{% for f in figures %}<figure><img src="data:image/png;base64,{{ f.png }}" alt="{{ f.alt }}"><figcaption class="meta">{{ f.alt }}</figcaption></figure>
{% endfor %}
<p class="meta">GARD store {{ where }} · generated {{ now }} · metric definitions: docs/metrics.md</p>
</body></html>
"""


@dataclass
class Report:
    title: str
    meta: list
    tables: list          # dicts: caption, header, rows, notes
    figures: list         # (alt text, Figure)
    problems: list
    where: str

    def html(self) -> str:
        import jinja2

        figs = []
        for alt, fig in self.figures:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=100)
            figs.append({"alt": alt, "png": base64.b64encode(buf.getvalue()).decode()})
        env = jinja2.Environment(autoescape=True)
        return env.from_string(_HTML).render(
            title=self.title, meta=self.meta, tables=self.tables, figures=figs, problems=self.problems,
            where=self.where, now=_when(dt.datetime.now(dt.timezone.utc)))

    def pdf(self, path) -> None:
        import matplotlib
        from matplotlib.backends.backend_pdf import PdfPages

        with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(path) as pdf:
            for page in self._table_pages():
                pdf.savefig(page)
            for _alt, fig in self.figures:
                pdf.savefig(fig)
            info = pdf.infodict()
            info["Title"] = self.title
            info["Creator"] = "pygard.progress"

    def _table_pages(self) -> list:
        """The title, the facts and the tables on A4 portrait pages."""
        pages, lines = [], []
        lines.append(("title", self.title))
        lines.append(("meta", "  ·  ".join(f"{k}: {v}" for k, v in self.meta)))
        for p in self.problems:
            lines.append(("problem", p))
        for t in self.tables:
            lines.append(("table", t))
        fig, y = None, 0.0
        for kind, item in lines:
            need = 0.045 if kind != "table" else 0.06 + 0.022 * (len(item["rows"]) + 1) + 0.018 * len(item.get("notes")
                                                                                                       or {})
            if fig is None or y - need < 0.04:
                fig = _fig(8.27, 11.69)
                fig.set_layout_engine(None)
                pages.append(fig)
                y = 0.96
            if kind == "title":
                fig.text(0.06, y, item, fontsize=15, weight="bold", va="top")
            elif kind == "meta":
                fig.text(0.06, y, item, fontsize=8, va="top", wrap=True, color="0.3")
            elif kind == "problem":
                fig.text(0.06, y, item, fontsize=8, va="top", wrap=True, color="tab:red")
            else:
                fig.text(0.06, y, item["caption"], fontsize=10, weight="bold", va="top")
                h = 0.022 * (len(item["rows"]) + 1)
                ax = fig.add_axes((0.06, y - 0.03 - h, 0.88, h))
                ax.axis("off")
                width = [max(len(str(r[i])) for r in [item["header"]] + item["rows"]) + 2
                         for i in range(len(item["header"]))]
                tab = ax.table(cellText=item["rows"], colLabels=item["header"], loc="upper left", cellLoc="right",
                               colLoc="right", colWidths=[w / sum(width) for w in width])
                tab.auto_set_font_size(False)
                tab.set_fontsize(7 if len(item["header"]) <= 10 else 6)
                tab.scale(1.0, 1.0)
                ny = y - 0.04 - h
                for n, r in (item.get("notes") or {}).items():
                    fig.text(0.08, ny, f"[{n}] {r}", fontsize=7, va="top", color="0.3")
                    ny -= 0.018
            y -= need
        return pages

    def save(self, path) -> Path:
        """Write ``.html`` or ``.pdf`` (by the suffix)."""
        path = Path(path)
        if path.suffix.lower() == ".html":
            text = self.html()
            path.write_text(text, encoding="utf-8")
        elif path.suffix.lower() == ".pdf":
            self.pdf(path)
        else:
            raise GardInvalidArgument(f"{path.name}: a report is .html or .pdf")
        return path


def _metric_tables(views: list, caption: str) -> list:
    out = []
    for k in range(0, max(1, len(views)), 8):
        chunk = views[k:k + 8]
        header, rows, notes = metric_table(chunk)
        header = header[:2] + [str(k + i) for i in range(1, len(chunk) + 1)]
        out.append({"caption": caption + (f" (trials {k + 1}–{k + len(chunk)})" if len(views) > 8 else ""),
                    "header": header, "rows": rows, "notes": notes})
    return out


def session_report(store, session_id: str) -> Report:
    sv = session_view(store, session_id)
    s = sv.session
    rx = store.prescription(s.prescription_id).title if s.prescription_id else "none"
    dur = (s.ended_at - s.started_at).total_seconds() if s.ended_at else None
    meta = [("patient", s.patient_id), ("session", s.id), ("started", _when(s.started_at)),
            ("duration", fmt(dur, "s") if dur is not None else "not ended"), ("device", s.device or "—"),
            ("prescription", rx or "untitled"), ("trials", str(len(sv.trials)))]
    header, rows = session_table(sv)
    tables = [{"caption": "Trials", "header": header, "rows": rows, "notes": {}}]
    tables += _metric_tables(sv.trials, "Metrics per trial")
    title = f"Session report, patient {s.patient_id}"
    figs = [(f"Paths of the trials of session {s.id} over their maps", f)
            for f in path_figures(sv.trials, "Session")]
    figs += [(f"Speed profiles of the trials of session {s.id}", f) for f in speed_figures(sv.trials, "Session")]
    problems = [f"trial {i}: {v.problem}" for i, v in enumerate(sv.trials, 1) if v.problem]
    return Report(title, meta, tables, figs, problems, store.where)


def progress_report(store, patient_id: str) -> Report:
    p = store.patient(patient_id)
    sessions = [session_view(store, s.id) for s in store.sessions(p.id)]
    sessions = [sv for sv in sessions if sv.trials]
    if not sessions:
        raise GardInvalidArgument(f"patient {p.id} has no session with a trial yet: no progress to report")
    means = _session_means(sessions)
    rx = store.active_prescription(p.id)
    meta = [("patient", p.id), ("affected", f"{p.affected_side} {p.affected_limb}"),
            ("sessions", str(len(sessions))), ("first", _when(sessions[0].session.started_at)),
            ("latest", _when(sessions[-1].session.started_at)),
            ("trials", str(sum(len(s.trials) for s in sessions))),
            ("active prescription", (rx.title or rx.id) if rx else "none")]
    tables = [{"caption": "Baseline (first session) and latest session, means of their trials",
               "header": ["metric", "unit", "baseline", "latest", "change", ""],
               "rows": progress_table(sessions, means), "notes": {}},
              {"caption": "Sessions", "header": ["#", "started", "device", "trials", "success", "mean score"],
               "rows": [[str(i), _when(sv.session.started_at), sv.session.device or "—", str(len(sv.trials)),
                         _rate([v.trial.success for v in sv.trials]),
                         fmt(_mean([v.trial.score for v in sv.trials]))] for i, sv in enumerate(sessions, 1)],
               "notes": {}}]
    figs = [("Each metric over the sessions; the first session is the baseline", f)
            for f in trend_figures(sessions, means)]
    rom = rom_figure(store.maps(p.id))
    if rom is not None:
        figs.append(("The patient's recorded ranges of motion over time", rom))
    figs.append(("Paths and speed profiles of the first and the latest session",
                 compare_figure(sessions[0], sessions[-1])))
    problems = [f"session {i}, trial {j}: {v.problem}" for i, sv in enumerate(sessions, 1)
                for j, v in enumerate(sv.trials, 1) if v.problem]
    return Report(f"Progress report, patient {p.id}", meta, tables, figs, problems, store.where)


def _rate(flags) -> str:
    known = [f for f in flags if f is not None]
    return "—" if not known else f"{sum(known)}/{len(known)}"


def _mean(xs) -> Optional[float]:
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


# -- gard report: the paper's experiments ----------------------------------------------
REPORT_METRICS = ("movement_time_s", "peak_speed_mm_s", "n_speed_peaks", "tracking_error_mm", "paper_mae_mm",
                  "sparc", "ldlj", "rom_hull_area_mm2", "mean_force_n", "peak_force_n")


def scenario_metrics(res: dict) -> dict:
    """The clinical metrics of one ``gard report`` scenario result (its
    telemetry at the store's 100 Hz, its map and ideal path)."""
    from .store.telemetry import RATE_HZ

    tel = res["_telemetry"]
    built = res["_built"]
    t = np.asarray(tel.t_s, dtype=np.float64)
    step = max(1, int(round((1.0 / RATE_HZ) / float(np.median(np.diff(t)))))) if len(t) > 1 else 1
    shape = built.shape
    kin = M.clinical(t[::step], tel.true_pos_mm[::step], tel.force_n[::step],
                     path_mm=None if shape is None else shape.ideal_pts,
                     path_closed=shape is not None and shape.name != "hand_line", mrm=built.mrm)
    return kin.values


def scenario_metrics_markdown(results: dict) -> str:
    """A Markdown table: one row per scenario, the clinical metrics of its run."""
    return metrics_markdown({name: scenario_metrics(res) for name, res in results.items()})


def metrics_markdown(values: dict) -> str:
    """The same table from metrics already computed ({row name: scenario_metrics(...)}), e.g. in
    ``gard report``'s worker processes, which keep no telemetry."""
    head = "| scenario | " + " | ".join(_axis_label(n) for n in REPORT_METRICS) + " |"
    lines = [head, "|" + "---|" * (len(REPORT_METRICS) + 1)]
    for name in sorted(values):
        vals = values[name]
        lines.append(f"| {name} | " + " | ".join(fmt(vals[n].value) if vals[n].ok else "—"
                                                  for n in REPORT_METRICS) + " |")
    return "\n".join(lines)
