"""Path tracing along a drawn trajectory, in Assist-As-Needed (hard: a rail;
soft: a spring zone pulls back to the path) or robot-guided mode (the
device's virtual leading point marches ahead and pulls).

The path is the therapist's trajectory (drawn with the mouse, or a bundled
one); without one, a circle inside the patient's ROM. Progress is the arc
length of the nearest point of the path, searched only a little behind and
ahead of the progress so far, so a path that crosses itself is followed in
order; the score is the share of the path done, less the mean deviation.
"""
from __future__ import annotations

import math

import numpy as np

from ...core import G_M_S2
from ...errors import GardInvalidArgument
from ..game import Game, Setup, Step, lerp_level, outcome
from ..library import trajectory
from ..placement import Placement
from ..telemetry import Sample

BEHIND_MM, AHEAD_MM = 10.0, 30.0
END_MM = 2.0  # this near the end of the path is its end


class Tracing(Game):
    name = "tracing"
    title = "Path tracing"
    modes = ("aan_hard", "aan_soft", "guided")
    options = {"laps": (1, "times round a closed path"), "time_s": (120.0, "device seconds before it counts as failed")}

    def band_mm(self) -> float:
        return lerp_level(self.level, 12.0, 3.0) if self.mode == "aan_hard" else 2.0

    def setup(self) -> Setup:
        ctx = self.ctx
        path = ctx.path
        band = self.band_mm()
        if path is None or path.path_mm is None:
            centre, clearance = Placement(ctx.rom.mrm).inscribed_circle()
            r = min(100.0, clearance - 20.0)
            if r < 20:
                raise GardInvalidArgument("tracing: draw a trajectory first (the ROM holds no 40 mm circle)")
            a = np.linspace(0, 2 * np.pi, 361)
            pts = np.column_stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)])
            lm = trajectory(ctx.grid, pts, band, closed=True, name="circle in the ROM")
        else:
            lm = trajectory(ctx.grid, path.path_mm, band, closed=path.closed, name=path.name)
        pts = np.asarray(lm.path_mm, dtype=np.float64)
        if lm.closed:
            pts = np.vstack([pts, pts[:1]])
        keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])
        self.pts = pts[keep]
        if len(self.pts) < 2:
            raise GardInvalidArgument("tracing: the path has no length")
        seg = np.hypot(*np.diff(self.pts, axis=0).T)
        self.cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(self.cum[-1])
        self.closed = lm.closed
        self.laps_goal = int(self.opts["laps"]) if self.closed else 1
        if not 1 <= self.laps_goal <= 20:
            raise GardInvalidArgument("tracing: laps 1..20")
        self.progress = 0.0     # arc length along the path, this lap
        self.laps = 0
        self.err_sum = 0.0
        self.err_n = 0
        self.max_err = 0.0
        self.t0 = None
        d = self.pts[1] - self.pts[0]
        d = d / np.hypot(*d)
        params = {"path_dir_x": float(d[0]), "path_dir_y": float(d[1]), "mass_kg": 4.0, "friction_mu": 0.02,
                  "damping_n_s_per_m": 20.0}
        if self.mode == "aan_soft":
            params.update(k_n_per_mm=lerp_level(self.level, 2.0, 0.3), c_n_s_per_mm=0.02)
        # the end of the path counts from END_MM before it; guided, from the
        # guide's lag too: the handle trails the leading point by the spring's
        # stretch that pulls it against the virtual friction and damping at
        # the path speed, and the point turns back at an open path's end
        # (a level-6 guided trace stopped 2.5 mm short of a 2 mm tolerance)
        self.end_mm = END_MM
        if self.mode == "guided":
            params.update(path_speed_mm_s=lerp_level(self.level, 15.0, 50.0),
                          guide_k_n_per_mm=lerp_level(self.level, 0.8, 0.2), guide_lead_mm=20.0)
            resist_n = (params["friction_mu"] * params["mass_kg"] * G_M_S2  # the admittance's friction, mu m g
                        + params["damping_n_s_per_m"] * params["path_speed_mm_s"] / 1000.0)
            self.end_mm += resist_n / params["guide_k_n_per_mm"]
        return Setup(self.mode, params, lm, (float(self.pts[0][0]), float(self.pts[0][1])),
                     view={"path": self.pts[:: max(1, len(self.pts) // 400)].round(2).tolist(), "band_mm": band,
                           "closed": self.closed},
                     zone_mm=12.0 if self.mode in ("aan_soft", "guided") else None)

    def nearest(self, x: float, y: float) -> tuple:
        """(arc length, distance) of the nearest path point within the window around the progress."""
        lo, hi = self.progress - BEHIND_MM, self.progress + AHEAD_MM
        i0 = max(0, int(np.searchsorted(self.cum, lo)) - 1)
        i1 = min(len(self.pts) - 1, int(np.searchsorted(self.cum, hi)) + 1)
        a = self.pts[i0:i1]
        b = self.pts[i0 + 1:i1 + 1]
        if len(a) == 0:
            return self.progress, float(np.hypot(x - self.pts[-1][0], y - self.pts[-1][1]))
        ab = b - a
        L2 = np.maximum((ab ** 2).sum(axis=1), 1e-12)
        u = np.clip(((np.array([x, y]) - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
        proj = a + ab * u[:, None]
        d = np.hypot(*(proj - np.array([x, y])).T)
        j = int(np.argmin(d))
        s = self.cum[i0 + j] + u[j] * math.sqrt(L2[j])
        return float(s), float(d[j])

    def step(self, s: Sample) -> Step:
        if self.final is not None:
            return self.final
        if self.t0 is None:
            self.t0 = s.t_s
        t = s.t_s - self.t0
        x, y = s.pos_mm
        arc, err = self.nearest(x, y)
        events = []
        if arc > self.progress:
            self.progress = arc
        self.err_sum += err
        self.err_n += 1
        self.max_err = max(self.max_err, err)
        done = False
        if self.progress >= self.length - self.end_mm:
            self.laps += 1
            events.append({"kind": "lap", "lap": self.laps, "t_s": t})
            self.progress = 0.0
            if self.laps >= self.laps_goal:
                done = True
        if not done and t > self.opts["time_s"]:
            done = True
        total = (self.laps * self.length + self.progress) / (self.laps_goal * self.length)
        mean_err = self.err_sum / self.err_n
        score = round(100 * min(total, 1.0) * max(0.0, 1.0 - mean_err / 20.0), 1)
        if done:
            ok = self.laps >= self.laps_goal
            events.append(outcome(ok, what="path", mean_error_mm=mean_err, max_error_mm=self.max_err))
            events.append({"kind": "done", "t_s": t, "score": score, "done_fraction": total,
                           "mean_error_mm": mean_err, "max_error_mm": self.max_err})
        state = {"t_s": round(t, 3), "progress_mm": round(self.progress, 1), "length_mm": round(self.length, 1),
                 "done_fraction": round(min(total, 1.0), 4), "laps": self.laps, "laps_goal": self.laps_goal,
                 "error_mm": round(err, 2), "mean_error_mm": round(mean_err, 2), "score": score,
                 "level": self.level, "hand": [round(x, 2), round(y, 2)],
                 "at": [round(float(v), 2) for v in self._point_at(self.progress)]}
        return self.finish(Step(state, score, events, done=done))

    def _point_at(self, arc: float):
        i = int(np.clip(np.searchsorted(self.cum, arc) - 1, 0, len(self.pts) - 2))
        seg = self.cum[i + 1] - self.cum[i]
        u = 0.0 if seg <= 0 else (arc - self.cum[i]) / seg
        return self.pts[i] + (self.pts[i + 1] - self.pts[i]) * min(max(u, 0.0), 1.0)
