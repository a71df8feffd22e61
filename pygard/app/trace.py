"""Where a telemetry set's time goes on its way to the browser: a timestamp at
each stage, kept per set (``gard bench``'s latency stages; off unless asked).

A set's stages, all on this machine's ``time.time()`` clock:

=========  ==================================================================
``can``    the CAN timestamp of the set's last frame (``Sample.wall_s``)
``tap``    the TelemetryTap's callback on the canopen notifier thread
``loop``   the event loop took the set (``AppService._on_sample``)
``encoded`` after the game step and ``json.dumps``
``sent``   the WebSocket send to the first page returned
``page``   the page's message handler (``performance.timeOrigin + now()``)
=========  ==================================================================

The page's times come from the page (``Link.stats.arrivals``, ``[seq, ms]``);
:func:`stage_stats` joins them with the server's by ``seq``.
"""
from __future__ import annotations

import gc
import time
from typing import Optional

import numpy as np

STAGES = ("can", "tap", "loop", "encoded", "sent", "page")


class StageTrace:
    """Stage times of up to ``limit`` sets (seq -> [can, tap, loop, encoded, sent])."""

    def __init__(self, limit: int = 100_000):
        self.limit = int(limit)
        self.rows: dict = {}

    def tapped(self, seq: int, can_s: float) -> None:
        """On the notifier thread (a dict store: atomic under the GIL)."""
        if len(self.rows) < self.limit:
            self.rows[seq] = [can_s, time.time()]

    def row(self, seq: int) -> Optional[list]:
        """The set's row, for the loop's stamps (``loop`` first)."""
        r = self.rows.get(seq)
        if r is not None and len(r) == 2:
            r.append(time.time())
            return r
        return None

    def sent(self, seq: int) -> None:
        r = self.rows.get(seq)
        if r is not None and len(r) == 4:   # the first page's send only
            r.append(time.time())

    def clear(self) -> None:
        self.rows = {}


class GcPauses:
    """The collector's pauses in this process while it is on (``gc.callbacks``)."""

    def __init__(self):
        self.pauses_ms: list = []
        self._t0: Optional[float] = None

    def _cb(self, phase, info) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        elif self._t0 is not None:
            self.pauses_ms.append((time.perf_counter() - self._t0) * 1e3)
            self._t0 = None

    def __enter__(self):
        gc.callbacks.append(self._cb)
        return self

    def __exit__(self, *exc):
        gc.callbacks.remove(self._cb)


def distribution(v) -> dict:
    """Median, p99 and max (2 decimals) and the count of v; {'n': 0} when empty."""
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"median": round(float(np.median(a)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2), "n": int(a.size)}


def stage_stats(trace: StageTrace, arrivals, period_s: float) -> dict:
    """The distribution (ms) of each stage's share of the sample -> page
    latency over the sets the page received, and the device's own pacing:
    ``pacing`` is how late each set's CAN timestamp is against a clock that
    sends one set every ``period_s`` (its earliest set = 0), which the
    sample -> page latency does not see (it starts at the CAN timestamp)."""
    rows = []
    for seq, page_ms in arrivals:
        r = trace.rows.get(int(seq))
        if r is not None and len(r) == 5:
            rows.append((int(seq), *r, page_ms / 1e3))
    if not rows:
        return {"n": 0}
    a = np.asarray(rows, dtype=float)
    seq, t = a[:, 0], a[:, 1:]
    out = {f"{STAGES[i]}_to_{STAGES[i + 1]}_ms": distribution((t[:, i + 1] - t[:, i]) * 1e3) for i in range(len(STAGES) - 1)}
    out["can_to_page_ms"] = distribution((t[:, -1] - t[:, 0]) * 1e3)
    late = t[:, 0] - seq * period_s
    out["pacing_late_ms"] = distribution((late - late.min()) * 1e3)
    return out
