"""The paper's error metrics and the clinical kinematic metrics of a trial.

The paper's (§6, used by ``gard report``):

* :func:`distance_outside` — the paper's error (§6.2, Fig. 6, Table 3): for
  each recorded position, the distance to the permitted area if the position
  is outside it, else 0. Cells are squares of the map's resolution, so the
  distance is to the nearest permitted cell's square, not its centre.
* :func:`distance_to_implicit`, :func:`distance_to_polyline` — distance to the
  ideal curve, which does not hide errors inside the band.
* :func:`velocity_mae` — mean absolute error per axis (Table 2).

The clinical ones (what studies of planar rehabilitation robots report; the
definitions, their references and choices are in docs/metrics.md):

* :func:`sparc`, :func:`ldlj` — smoothness of a speed profile: spectral arc
  length and log dimensionless jerk, as the reference implementation of
  Balasubramanian et al. (2015) computes them;
* :func:`clinical` — every metric of one trial from its telemetry, after a
  10 Hz low-pass, inside the movement found by a speed threshold; a metric
  that does not apply (no movement, no target, no path) is NaN with a reason.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .core import MotionRestrictionMap
from .errors import GardInvalidArgument


def distance_outside(m: MotionRestrictionMap, pos_mm, max_search_mm: float = 20.0) -> np.ndarray:
    """Distance (mm) from each position to the permitted area; 0 inside.
    Positions farther than ``max_search_mm`` from any permitted cell get inf."""
    pos = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    mask = m.to_mask()
    res = m.res_mm
    ox, oy = m.origin_mm
    u = (pos[:, 0] - ox) / res
    v = (pos[:, 1] - oy) / res
    ci = np.floor(u).astype(np.int64)
    cj = np.floor(v).astype(np.int64)
    out = np.full(len(pos), np.inf)
    inside = (ci >= 0) & (ci < m.width) & (cj >= 0) & (cj < m.height)
    here = np.zeros(len(pos), dtype=bool)
    here[inside] = mask[cj[inside], ci[inside]]
    out[here] = 0.0
    todo = np.nonzero(~here)[0]
    k = int(np.ceil(max_search_mm / res))
    # Grow the search window until every point has found a permitted cell or
    # the search limit is reached; most points are resolved at small radii.
    radius = 2
    while len(todo) and radius <= k:
        offs = np.arange(-radius, radius + 1)
        dx, dy = np.meshgrid(offs, offs)
        dx, dy = dx.ravel(), dy.ravel()
        for chunk in np.array_split(todo, max(1, len(todo) // 4096 + 1)):
            cx = ci[chunk, None] + dx[None, :]
            cy = cj[chunk, None] + dy[None, :]
            ok = (cx >= 0) & (cx < m.width) & (cy >= 0) & (cy < m.height)
            perm = np.zeros_like(ok)
            perm[ok] = mask[cy[ok], cx[ok]]
            # distance from the point to the cell square [cx, cx+1) x [cy, cy+1)
            ddx = np.maximum(0.0, np.maximum(cx - u[chunk, None], u[chunk, None] - (cx + 1)))
            ddy = np.maximum(0.0, np.maximum(cy - v[chunk, None], v[chunk, None] - (cy + 1)))
            d = np.where(perm, np.hypot(ddx, ddy) * res, np.inf).min(axis=1)
            # Only trust a hit closer than the window's inner radius.
            good = d <= (radius - 1) * res
            out[chunk[good]] = d[good]
        todo = todo[~np.isfinite(out[todo])]
        radius *= 2
    return out


def mae_outside(m: MotionRestrictionMap, pos_mm) -> float:
    """The paper's MAE: mean of :func:`distance_outside` over all positions."""
    d = distance_outside(m, pos_mm)
    return float(np.mean(d))


def distance_to_implicit(f, pos_mm, iterations: int = 4, h_mm: float = 1e-4) -> np.ndarray:
    """Distance from each position to the curve f(x, y) = 0: Newton projection
    p <- p - f grad f / |grad f|^2 from the position (exact for positions
    near the curve, where the recorded trajectories are)."""
    p0 = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    p = p0.copy()
    for _ in range(iterations):
        x, y = p[:, 0], p[:, 1]
        v = f(x, y)
        gx = (f(x + h_mm, y) - f(x - h_mm, y)) / (2 * h_mm)
        gy = (f(x, y + h_mm) - f(x, y - h_mm)) / (2 * h_mm)
        g2 = gx * gx + gy * gy
        ok = g2 > 1e-18
        step = np.where(ok, v / np.where(ok, g2, 1.0), 0.0)
        p = p - np.column_stack([step * gx, step * gy])
    return np.hypot(*(p - p0).T)


def distance_to_polyline(points_mm, pos_mm, closed: bool = False, chunk: int = 2048) -> np.ndarray:
    """Exact distance from each position to a polyline (point-to-segment)."""
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    a = pts[:-1]
    d = pts[1:] - a
    dd = np.maximum((d * d).sum(axis=1), 1e-30)
    p = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    out = np.empty(len(p))
    for i in range(0, len(p), chunk):
        q = p[i:i + chunk, None, :] - a[None, :, :]
        t = np.clip((q * d[None]).sum(axis=2) / dd[None], 0.0, 1.0)
        r = q - t[..., None] * d[None]
        out[i:i + chunk] = np.sqrt((r * r).sum(axis=2).min(axis=1))
    return out


def distance_to_path(points_mm, pos_mm, closed: bool = False, max_seg_mm: float = 1.0, k: int = 24) -> np.ndarray:
    """The same exact distance as :func:`distance_to_polyline`, for long
    recordings: the path is split into segments of at most ``max_seg_mm``, a
    KD-tree (scipy) gives each position its ``k`` nearest vertices, and the
    segments at those vertices are measured exactly. A segment not measured
    has both ends beyond the k-th vertex at r_k, so it is at least
    r_k - max_seg_mm / 2 away; positions whose answer is not below that bound
    (far from the path) are measured against every segment."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 2)
    p = np.asarray(pos_mm, dtype=np.float64).reshape(-1, 2)
    if closed:
        pts = np.vstack([pts, pts[:1]])
    if len(pts) < 2 or len(p) == 0:
        return distance_to_polyline(pts, p)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    parts = np.maximum(1, np.ceil(seg / max_seg_mm).astype(np.int64))
    # each segment i becomes parts[i] pieces: vertices a_i + j/parts (b_i - a_i)
    idx = np.repeat(np.arange(len(seg)), parts)
    frac = (np.arange(len(idx)) - np.repeat(np.cumsum(parts) - parts, parts)) / np.repeat(parts, parts)
    dense = np.vstack([pts[idx] + frac[:, None] * (pts[idx + 1] - pts[idx]), pts[-1:]])
    h = float(np.max(np.hypot(*np.diff(dense, axis=0).T)))
    kk = min(k, len(dense))
    tree = cKDTree(dense)
    out = np.empty(len(p))
    for i in range(0, len(p), 4096):
        pc = p[i:i + 4096]
        r, near = tree.query(pc, k=kk)
        r, near = r.reshape(len(pc), kk), near.reshape(len(pc), kk)
        a_i = np.clip(np.concatenate([near - 1, near], axis=1), 0, len(dense) - 2)  # segments at each vertex
        a, b = dense[a_i], dense[a_i + 1]
        d = b - a
        q = pc[:, None, :] - a
        t = np.clip((q * d).sum(axis=2) / np.maximum((d * d).sum(axis=2), 1e-30), 0.0, 1.0)
        oc = np.sqrt(((q - t[..., None] * d) ** 2).sum(axis=2)).min(axis=1)
        unsure = oc > r[:, -1] - h / 2 if kk < len(dense) else np.zeros(len(pc), dtype=bool)
        if np.any(unsure):
            oc[unsure] = distance_to_polyline(dense, pc[unsure])
        out[i:i + 4096] = oc
    return out


def velocity_mae(desired_mm_s, measured_mm_s) -> tuple[float, float]:
    """Per-axis mean absolute velocity error (mm/s), Table 2's metric."""
    d = np.asarray(desired_mm_s, dtype=np.float64).reshape(-1, 2)
    m = np.asarray(measured_mm_s, dtype=np.float64).reshape(-1, 2)
    e = np.abs(d - m).mean(axis=0)
    return float(e[0]), float(e[1])


def hooke_r2(distance_mm, force_n) -> tuple[float, float, float]:
    """Least-squares line force = k d + b; returns (R^2, k, b)."""
    d = np.asarray(distance_mm, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    A = np.column_stack([d, np.ones_like(d)])
    (k, b), *_ = np.linalg.lstsq(A, f, rcond=None)
    pred = k * d + b
    ss_res = float(np.sum((f - pred) ** 2))
    ss_tot = float(np.sum((f - f.mean()) ** 2))
    return (1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0), float(k), float(b)


# ---------------------------------------------------------------------------
# Clinical kinematic metrics (docs/metrics.md)
# ---------------------------------------------------------------------------

ONSET_THRESHOLD_MM_S = 5.0   # movement = filtered speed at or above this
LOWPASS_HZ = 10.0            # Butterworth cut-off before any derivative
LOWPASS_ORDER = 2            # run forward and backward: zero phase, 4th-order roll-off
INITIAL_DIRECTION_S = 0.1    # the initial direction: onset -> position this long after onset
ROM_RES_MM = 0.5             # cell of the fan-filled ROM map of a trial's path
MIN_SAMPLES = 10             # fewer cannot be low-passed forward and backward
MAX_POS_MM = 1e6             # positions beyond are broken samples
MAX_FORCE_N = 1e5            # so are forces beyond (the load cell's range is ~100 N)
MAX_ROM_SPAN_MM = 5000.0     # a path wider is no arm's range (and its ROM map would not fit memory)


@dataclass(frozen=True)
class MetricInfo:
    """What a clinical metric is: its unit, a label for people, and which way is
    better (``"lower"``, ``"higher"`` or None where neither is)."""

    name: str
    unit: str
    label: str
    better: Optional[str]


CLINICAL_METRICS = (
    MetricInfo("movement_time_s", "s", "movement time", "lower"),
    MetricInfo("reaction_time_s", "s", "reaction time", "lower"),
    MetricInfo("peak_speed_mm_s", "mm/s", "peak speed", "higher"),
    MetricInfo("time_to_peak_s", "s", "time to peak speed", None),
    MetricInfo("n_speed_peaks", "", "speed peaks", "lower"),
    MetricInfo("path_length_ratio", "", "path length ratio", "lower"),
    MetricInfo("initial_direction_error_deg", "deg", "initial direction error", "lower"),
    MetricInfo("endpoint_error_mm", "mm", "endpoint error", "lower"),
    MetricInfo("straight_line_rmse_mm", "mm", "straight-line RMSE", "lower"),
    MetricInfo("tracking_error_mm", "mm", "mean tracking error to the path", "lower"),
    MetricInfo("paper_mae_mm", "mm", "MAE outside the map (paper)", "lower"),
    MetricInfo("sparc", "", "SPARC (smoothness)", "higher"),
    MetricInfo("ldlj", "", "log dimensionless jerk", "higher"),
    MetricInfo("rom_map_area_mm2", "mm²", "ROM area (fan-filled map)", "higher"),
    MetricInfo("rom_hull_area_mm2", "mm²", "ROM area (convex hull)", "higher"),
    MetricInfo("mean_force_n", "N", "mean interaction force", None),
    MetricInfo("peak_force_n", "N", "peak interaction force", None),
)
METRIC_INFO = {m.name: m for m in CLINICAL_METRICS}


@dataclass(frozen=True)
class Metric:
    """One metric's value; NaN exactly when ``reason`` says why it has none."""

    value: float
    reason: Optional[str] = None

    @property
    def ok(self) -> bool:
        return self.reason is None


def _speed_1d(speed, fs, what):
    v = np.asarray(speed, dtype=np.float64)
    if v.ndim != 1:
        raise GardInvalidArgument(f"{what}: speed must be one-dimensional, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise GardInvalidArgument(f"{what}: speed has NaN or infinite samples")
    if not (isinstance(fs, (int, float, np.floating, np.integer)) and math.isfinite(fs) and fs > 0):
        raise GardInvalidArgument(f"{what}: fs must be a positive sampling rate in Hz, got {fs!r}")
    return v


def sparc(speed, fs: float, padlevel: int = 4, fc_hz: float = 10.0, amp_th: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al. 2015,
    J NeuroEng Rehabil 12:112), with the reference implementation's defaults:
    the profile zero-padded to 2^(ceil(log2 n) + padlevel) points, the
    magnitude spectrum normalised to its peak, kept up to ``fc_hz`` and then
    only between the first and last frequency where it is >= ``amp_th``; the
    arc length of that curve with frequency normalised to its span, negated.
    Smoother is closer to 0 (one Gaussian bell: -1.414). NaN for a profile
    that never moves (all zero) or has fewer than 2 samples."""
    v = _speed_1d(speed, fs, "sparc")
    if not (isinstance(padlevel, (int, np.integer)) and 0 <= padlevel <= 8):
        raise GardInvalidArgument(f"sparc: padlevel must be an integer 0..8, got {padlevel!r}")
    if not (0 < fc_hz and 0 < amp_th < 1):
        raise GardInvalidArgument(f"sparc: need fc_hz > 0 and 0 < amp_th < 1, got {fc_hz!r}, {amp_th!r}")
    if len(v) < 2 or not np.any(v):
        return float("nan")
    nfft = int(2 ** (math.ceil(math.log2(len(v))) + padlevel))
    f = np.arange(nfft) * (fs / nfft)
    mag = np.abs(np.fft.fft(v, nfft))
    mag = mag / mag.max()
    keep = f <= fc_hz
    f, mag = f[keep], mag[keep]
    above = np.nonzero(mag >= amp_th)[0]
    f, mag = f[above[0]:above[-1] + 1], mag[above[0]:above[-1] + 1]
    if len(f) < 2:  # the whole spectrum inside one bin: a perfectly smooth arc of length 1
        return -1.0
    return float(-np.sum(np.sqrt((np.diff(f) / (f[-1] - f[0])) ** 2 + np.diff(mag) ** 2)))


def ldlj(speed, fs: float) -> float:
    """Log dimensionless jerk of a speed profile (Balasubramanian et al. 2015;
    the reference implementation's ``log_dimensionless_jerk``):
    -ln(T^3 / v_peak^2 * integral of (d^2 v / dt^2)^2 dt), T = n / fs, the
    derivative by second differences. Smoother is higher (one Gaussian bell:
    -5.816). NaN for fewer than 3 samples or a profile that never moves."""
    v = _speed_1d(speed, fs, "ldlj")
    if len(v) < 3 or not np.any(v):
        return float("nan")
    dt = 1.0 / fs
    # v / v_peak first (the same quantity): no overflow or underflow for any speed scale
    jerk = np.diff(v / np.max(np.abs(v)), 2) / dt ** 2
    dj = (len(v) * dt) ** 3 * np.sum(jerk ** 2) * dt
    if dj == 0:  # a linear ramp has no jerk: infinitely smooth by this measure
        return float("inf")
    return float(-np.log(dj))


def lowpass(x, fs: float, cutoff_hz: float = LOWPASS_HZ) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (order LOWPASS_ORDER, run
    forward and backward, so no lag shifts the onset)."""
    from scipy.signal import butter, sosfiltfilt

    a = np.asarray(x, dtype=np.float64)
    if not (0 < cutoff_hz < fs / 2):
        raise GardInvalidArgument(f"lowpass: cut-off {cutoff_hz} Hz must be below half the rate {fs} Hz")
    if len(a) < MIN_SAMPLES:
        raise GardInvalidArgument(f"lowpass: needs at least {MIN_SAMPLES} samples, got {len(a)}")
    sos = butter(LOWPASS_ORDER, cutoff_hz, fs=fs, output="sos")
    # Odd padding of half a second (scipy's default is 9 samples): the filter's
    # start-up transient then dies in the padding, not in the first samples.
    return sosfiltfilt(sos, a, axis=0, padlen=min(len(a) - 1, max(9, int(0.5 * fs))))


@dataclass
class TrialKinematics:
    """:func:`clinical`'s answer: every metric of CLINICAL_METRICS, the
    parameters they were computed with, and the series a report plots."""

    values: dict
    params: dict
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))          # uniform, from the first sample
    pos_mm: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # low-passed
    speed_mm_s: np.ndarray = field(default_factory=lambda: np.zeros(0))   # of the low-passed path
    onset_s: Optional[float] = None
    offset_s: Optional[float] = None

    def value(self, name: str) -> float:
        return self.values[name].value


def _none(reason: str, names=None) -> dict:
    return {n: Metric(float("nan"), reason) for n in (names or METRIC_INFO)}


def _xy(a, n, what):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] < 2:
        raise GardInvalidArgument(f"clinical: {what} must be (n, 2) with n = {n} rows like t_s, got {a.shape}")
    return a[:, :2]


def _point(p, what):
    a = np.asarray(p, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise GardInvalidArgument(f"clinical: {what} must be a finite (x, y) point in mm, got {p!r}")
    return a


def clinical(t_s, pos_mm, force_n=None, *, threshold_mm_s: float = ONSET_THRESHOLD_MM_S,
             cutoff_hz: float = LOWPASS_HZ, go_s: Optional[float] = None, target_mm=None,
             path_mm=None, path_closed: bool = False, mrm: Optional[MotionRestrictionMap] = None,
             initial_s: float = INITIAL_DIRECTION_S) -> TrialKinematics:
    """The clinical kinematic metrics of one trial (docs/metrics.md).

    ``t_s`` (n,) telemetry time, ``pos_mm`` (n, 2), ``force_n`` (n, 2) in-plane
    hand force or None. Rows with a non-finite time or position are dropped
    and the rest is interpolated onto a uniform grid at the median sample
    rate, then low-passed at ``cutoff_hz``; speed is the derivative of the
    low-passed path. The movement runs from the first to the last sample at
    or above ``threshold_mm_s``. ``go_s`` (telemetry time of the go cue,
    default the first sample) gives the reaction time; ``target_mm`` the
    reaching metrics (path length ratio, initial direction, endpoint,
    straight-line RMSE); ``path_mm`` the prescribed path (tracking error);
    ``mrm`` the map (the paper's MAE). Whatever does not apply is NaN with a
    reason; bad arguments (shapes, a non-positive threshold) raise
    GardInvalidArgument; telemetry never does."""
    if not (isinstance(threshold_mm_s, (int, float)) and math.isfinite(threshold_mm_s) and threshold_mm_s > 0):
        raise GardInvalidArgument(f"clinical: threshold_mm_s must be a positive speed in mm/s, got {threshold_mm_s!r}")
    if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise GardInvalidArgument(f"clinical: cutoff_hz must be positive, got {cutoff_hz!r}")
    if not (math.isfinite(initial_s) and initial_s > 0):
        raise GardInvalidArgument(f"clinical: initial_s must be positive, got {initial_s!r}")
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    p = _xy(pos_mm, len(t), "pos_mm")
    fo = None if force_n is None else _xy(force_n, len(t), "force_n")
    target = None if target_mm is None else _point(target_mm, "target_mm")
    path = None
    if path_mm is not None:
        path = np.asarray(path_mm, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2 or not np.all(np.isfinite(path)):
            raise GardInvalidArgument(f"clinical: path_mm must be (m >= 2, 2) finite points, got {path.shape}")
    params = {"threshold_mm_s": float(threshold_mm_s), "cutoff_hz": float(cutoff_hz),
              "lowpass_order": LOWPASS_ORDER, "initial_s": float(initial_s), "rom_res_mm": ROM_RES_MM}
    # A position beyond a kilometre is a broken sample, not a reach: dropped like NaN.
    ok = np.isfinite(t) & np.all(np.abs(p) <= MAX_POS_MM, axis=1)
    t, p = t[ok], p[ok]
    if fo is not None:
        fo = fo[ok]
    if len(t) >= 2 and np.any(np.diff(t) <= 0):
        order = np.argsort(t, kind="stable")
        keep = np.concatenate([[True], np.diff(t[order]) > 0])
        t, p = t[order][keep], p[order][keep]
        fo = None if fo is None else fo[order][keep]
    if len(t) < MIN_SAMPLES:
        return TrialKinematics(_none(f"no movement: {len(t)} valid samples, {MIN_SAMPLES} needed"), params)
    fs = 1.0 / float(np.median(np.diff(t)))
    params["fs_hz"] = fs
    if not cutoff_hz < fs / 2:
        return TrialKinematics(_none(f"telemetry at {fs:.3g} Hz: the {cutoff_hz:g} Hz low-pass needs more than "
                                     f"{2 * cutoff_hz:g} Hz"), params)
    # One uniform grid: dropped telemetry rows become interpolated, not skipped time.
    n = int(math.floor((t[-1] - t[0]) * fs + 1e-9)) + 1
    tu = t[0] + np.arange(n) / fs
    raw = np.column_stack([np.interp(tu, t, p[:, 0]), np.interp(tu, t, p[:, 1])])
    pf = lowpass(raw, fs, cutoff_hz)
    speed = np.hypot(*np.gradient(pf, 1.0 / fs, axis=0).T)
    tk = TrialKinematics({}, params, tu - tu[0], pf, speed)
    v = tk.values
    go = tu[0] if go_s is None else float(go_s)

    # Force and the paper's / tracking errors need no movement.
    fok = None if fo is None else np.all(np.abs(fo) <= MAX_FORCE_N, axis=1)
    if fo is None or fok.sum() < 2:
        v["mean_force_n"] = v["peak_force_n"] = Metric(float("nan"), "no force recorded")
    else:
        ft, ff = t[fok], fo[fok]
        fu = np.column_stack([np.interp(tu, ft, ff[:, 0]), np.interp(tu, ft, ff[:, 1])])
        fmag = np.hypot(*lowpass(fu, fs, cutoff_hz).T)
        v["mean_force_n"] = Metric(float(np.mean(fmag)))
        v["peak_force_n"] = Metric(float(np.max(fmag)))
    if path is None:
        v["tracking_error_mm"] = Metric(float("nan"), "no prescribed path")
    else:  # recorded positions, as the paper's error: the filter is for derivatives
        v["tracking_error_mm"] = Metric(float(np.mean(distance_to_path(path, raw, closed=path_closed))))
    if mrm is None:
        v["paper_mae_mm"] = Metric(float("nan"), "no map")
    else:
        d = distance_outside(mrm, raw)
        v["paper_mae_mm"] = (Metric(float(np.mean(d))) if np.all(np.isfinite(d)) else
                             Metric(float("nan"), "positions farther than 20 mm from the map's permitted area"))
    v.update(_rom(pf))

    moving = np.nonzero(speed >= threshold_mm_s)[0]
    if len(moving) == 0:
        reason = f"no movement: speed never reached {threshold_mm_s:g} mm/s"
        v.update(_none(reason, [k for k in METRIC_INFO if k not in v]))
        return _in_order(tk)
    on, off = int(moving[0]), int(moving[-1])
    tk.onset_s, tk.offset_s = float(tk.t_s[on]), float(tk.t_s[off])
    if off - on + 1 < 3:
        reason = "no movement: above the threshold for fewer than 3 samples"
        v.update(_none(reason, [k for k in METRIC_INFO if k not in v]))
        return _in_order(tk)
    seg_v, seg_p = speed[on:off + 1], pf[on:off + 1]
    v["movement_time_s"] = Metric(float(tu[off] - tu[on]))
    if on == 0:
        v["reaction_time_s"] = Metric(float("nan"), "already moving when the recording started")
    elif tu[on] < go:
        v["reaction_time_s"] = Metric(float("nan"), "moved before the go cue")
    else:
        v["reaction_time_s"] = Metric(float(tu[on] - go))
    k = int(np.argmax(seg_v))
    v["peak_speed_mm_s"] = Metric(float(seg_v[k]))
    v["time_to_peak_s"] = Metric(float(k / fs))
    from scipy.signal import find_peaks

    peaks, _ = find_peaks(seg_v, height=threshold_mm_s, prominence=threshold_mm_s)
    v["n_speed_peaks"] = Metric(float(max(1, len(peaks))))
    v["sparc"] = Metric(sparc(seg_v, fs))
    v["ldlj"] = Metric(ldlj(seg_v, fs))
    v.update(_reach(seg_p, target, fs, initial_s))
    return _in_order(tk)


def _in_order(tk: TrialKinematics) -> TrialKinematics:
    tk.values = {name: tk.values[name] for name in METRIC_INFO}
    return tk


def _reach(seg_p, target, fs, initial_s) -> dict:
    names = ("path_length_ratio", "initial_direction_error_deg", "endpoint_error_mm", "straight_line_rmse_mm")
    if target is None:
        return _none("no target: a reaching metric", names)
    start, end = seg_p[0], seg_p[-1]
    to_target = target - start
    dist = float(np.hypot(*to_target))
    out = {"endpoint_error_mm": Metric(float(np.hypot(*(end - target))))}
    if dist < 1.0:
        out.update(_none("the movement started at the target (< 1 mm away)", names[:2] + names[3:]))
        return out
    length = float(np.sum(np.hypot(*np.diff(seg_p, axis=0).T)))
    out["path_length_ratio"] = Metric(length / dist)
    early = seg_p[min(len(seg_p) - 1, int(round(initial_s * fs)))] - start
    if np.hypot(*early) < 1e-9:
        out["initial_direction_error_deg"] = Metric(float("nan"), "no displacement in the initial interval")
    else:
        ang = math.atan2(to_target[0] * early[1] - to_target[1] * early[0], float(np.dot(to_target, early)))
        out["initial_direction_error_deg"] = Metric(abs(math.degrees(ang)))
    d = distance_to_polyline(np.vstack([start, target]), seg_p)
    out["straight_line_rmse_mm"] = Metric(float(np.sqrt(np.mean(d * d))))
    return out


def _rom(pf) -> dict:
    """Range of motion of a path: the paper's fan of triangles from the first
    point (§6.3, as a ROM map is made) and the convex hull, in mm²."""
    from scipy.spatial import ConvexHull, QhullError

    from . import maps

    out = {}
    try:
        out["rom_hull_area_mm2"] = Metric(float(ConvexHull(pf).volume))  # 2-D "volume" is the area
    except (QhullError, ValueError):
        out["rom_hull_area_mm2"] = Metric(float("nan"), "the positions lie on a line or a point")
    if np.any(np.ptp(pf, axis=0) > MAX_ROM_SPAN_MM):
        out["rom_map_area_mm2"] = Metric(float("nan"), f"the path spans more than {MAX_ROM_SPAN_MM:g} mm")
        return out
    if not out["rom_hull_area_mm2"].ok:
        out["rom_map_area_mm2"] = Metric(float("nan"), "the positions lie on a line or a point")
        return out
    lo = np.floor(pf.min(axis=0) / ROM_RES_MM) * ROM_RES_MM - 2 * ROM_RES_MM
    hi = np.ceil(pf.max(axis=0) / ROM_RES_MM) * ROM_RES_MM + 2 * ROM_RES_MM
    # the paper's fan, not from_rom's default (a band along an open path has
    # the path's length for an area, and a rotation moves its cell edges); a
    # fan thinner than a cell is an area of 0 here, not a warning to the user
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", maps.GardMapWarning)
        m = maps.from_rom(pf, (lo[0], hi[0], lo[1], hi[1]), ROM_RES_MM, method="fan")
    out["rom_map_area_mm2"] = Metric(float(m.to_mask().sum()) * ROM_RES_MM ** 2)
    return out
