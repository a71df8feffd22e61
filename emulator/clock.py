"""One virtual-time discrete-event scheduler shared by every model.

Time is an integer count of microseconds.  Events live in one binary heap
ordered by (time, sequence number), so two events due at the same time run
in the order they were scheduled: a run never depends on hash order, object
ids or the wall clock.  By default the clock runs as fast as the host can go;
:meth:`Clock.run_paced` ties it to the wall clock for peers (the python
``canopen`` package, a GUI) that measure timeouts in real seconds.

Nested runs are allowed: a callback may call :meth:`Clock.run_until` for a
later time (that is how ``hal.delay_us`` lets the emulated world move while
firmware code busy-waits).
"""

from __future__ import annotations

import heapq
import threading
from collections import deque
import time
from typing import Any, Callable, List, Optional

__all__ = ["Clock", "Periodic"]

_heappush = heapq.heappush
_heappop = heapq.heappop


class Periodic:
    """Handle of a :meth:`Clock.call_every` series; ``cancel()`` stops it.

    The next due time is computed from the previous *scheduled* time, not
    from when the callback ran, so a series never drifts.
    """

    __slots__ = ("_clock", "_period", "_fn", "_args", "_entry", "next_us", "active")

    def __init__(self, clock: "Clock", period_us: int, fn: Callable, args: tuple, first_us: int):
        self._clock = clock
        self._period = period_us
        self._fn = fn
        self._args = args
        self.next_us = first_us
        self.active = True
        self._entry = clock.call_at(first_us, self._fire)

    @property
    def period_us(self) -> int:
        return self._period

    def _fire(self) -> None:
        self.next_us += self._period
        self._entry = self._clock.call_at(self.next_us, self._fire)
        self._fn(*self._args)

    def cancel(self) -> None:
        if self.active:
            self.active = False
            self._clock.cancel(self._entry)


class Clock:
    """Discrete-event scheduler in integer microseconds.

    ``call_at`` returns an opaque entry that :meth:`cancel` accepts.
    Cancelling is O(1): the entry stays in the heap with its callback removed.
    """

    def __init__(self) -> None:
        # Virtual time now, µs: a plain attribute (read on every frame and pin, so no property),
        # read-only to everyone else: only this class advances it.
        self.now_us = 0
        self._queue: List[list] = []
        self._seq = 0
        self._horizon = -1          # end time of the innermost run_until
        self._inbox: deque = deque()
        self.events_run = 0

    # -- time ---------------------------------------------------------------
    def now(self) -> int:
        return self.now_us

    # -- scheduling ---------------------------------------------------------
    def call_at(self, t_us: int, fn: Callable, *args: Any) -> list:
        """Run ``fn(*args)`` at virtual time ``t_us`` (not before now)."""
        if t_us < self.now_us:
            raise ValueError(f"cannot schedule in the past: t={t_us} us < now={self.now_us} us")
        self._seq += 1
        entry = [t_us, self._seq, fn, args]
        _heappush(self._queue, entry)
        return entry

    def call_later(self, delay_us: int, fn: Callable, *args: Any) -> list:
        if delay_us < 0:
            raise ValueError(f"delay must be >= 0 us, got {delay_us}")
        return self.call_at(self.now_us + delay_us, fn, *args)

    def call_every(self, period_us: int, fn: Callable, *args: Any,
                   start_us: Optional[int] = None) -> Periodic:
        """Run ``fn(*args)`` every ``period_us``, first at ``start_us`` (default now + period)."""
        if period_us <= 0:
            raise ValueError(f"period must be > 0 us, got {period_us}")
        first = self.now_us + period_us if start_us is None else start_us
        return Periodic(self, int(period_us), fn, args, int(first))

    def call_threadsafe(self, fn: Callable, *args: Any) -> None:
        """From another thread: run ``fn(*args)`` at the start of the next paced slice.

        Only :meth:`run_paced` drains these; use it to touch a rig that runs
        in a background thread (``deque.append`` is atomic in CPython).
        """
        self._inbox.append((fn, args))

    def _drain_inbox(self) -> None:
        inbox = self._inbox
        while inbox:
            fn, args = inbox.popleft()
            self.call_at(self.now_us, fn, *args)

    @staticmethod
    def cancel(entry: Optional[list]) -> None:
        if entry is not None:
            entry[2] = None

    def next_event_us(self) -> Optional[int]:
        """Due time of the earliest live event, or None when the queue is empty."""
        q = self._queue
        while q and q[0][2] is None:
            _heappop(q)
        return q[0][0] if q else None

    def advance_inline(self, t_us: int) -> bool:
        """Move time forward to ``t_us`` from inside a callback, if nothing else is due first.

        Used by models that chain their own events (the CAN bus delivering
        back-to-back frames) to skip a heap push/pop.  Returns False, leaving
        time untouched, when another event is due at or before ``t_us`` or
        ``t_us`` lies beyond the current run's end; the caller then schedules
        normally.
        """
        if t_us > self._horizon:
            return False
        q = self._queue
        while q and q[0][2] is None:
            _heappop(q)
        if q and q[0][0] <= t_us:
            return False
        self.now_us = t_us
        return True

    # -- running ------------------------------------------------------------
    def run_until(self, t_end_us: int) -> None:
        """Run every event due at or before ``t_end_us``; then now = max(now, t_end_us)."""
        q = self._queue
        outer_horizon = self._horizon
        if t_end_us > self._horizon:
            self._horizon = t_end_us
        n = 0
        try:
            while q and q[0][0] <= t_end_us:
                entry = _heappop(q)
                fn = entry[2]
                if fn is None:
                    continue
                self.now_us = entry[0]
                n += 1
                fn(*entry[3])
        finally:
            self._horizon = outer_horizon
            self.events_run += n
        if self.now_us < t_end_us:
            self.now_us = t_end_us

    def run_for(self, duration_us: int) -> None:
        self.run_until(self.now_us + duration_us)

    def run_paced(self, t_end_us: Optional[int], factor: float = 1.0, slice_us: int = 1000,
                  stop: Optional[threading.Event] = None) -> None:
        """Run in slices, sleeping so that virtual time advances ``factor``x the wall clock.

        ``t_end_us=None`` runs until ``stop`` is set.  If the host cannot keep
        up, the clock simply runs behind; it never skips events.
        """
        if factor <= 0:
            raise ValueError(f"pacing factor must be > 0, got {factor}")
        wall0 = time.perf_counter()
        virt0 = self.now_us
        while (stop is None or not stop.is_set()) and (t_end_us is None or self.now_us < t_end_us):
            self._drain_inbox()
            target = self.now_us + slice_us
            if t_end_us is not None and target > t_end_us:
                target = t_end_us
            self.run_until(target)
            lag = (self.now_us - virt0) / (factor * 1e6) - (time.perf_counter() - wall0)
            if lag > 0:
                time.sleep(lag)
