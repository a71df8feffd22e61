"""The telemetry stream to a page, without a browser: the flow control a page
relies on (at most IN_FLIGHT sets unanswered, the newest set first, control
messages before telemetry and none lost) driven by hypothesis over arbitrary
interleavings of sets, control messages and the page's answers; and the
stage statistics the bench reports, against the stamps they came from."""
import asyncio

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pygard.app.service import IN_FLIGHT, Client
from pygard.app.trace import STAGES, StageTrace, stage_stats

EVENTS = st.lists(st.one_of(st.tuples(st.just("set")), st.tuples(st.just("control")),
                            st.tuples(st.just("answer")), st.tuples(st.just("yield"))), max_size=120)


@settings(max_examples=200, deadline=None)
@given(EVENTS)
def test_a_page_gets_the_newest_sets_never_more_than_the_window(events):
    async def run():
        out = []

        async def send(text):
            out.append(text)
            await asyncio.sleep(0)   # a send lets the loop run (as a socket write does)

        c = Client("patient", send)
        pump = asyncio.create_task(c.pump())
        pushed = controls = 0
        page_has = 0     # telemetry messages the page received
        for (kind,) in events:
            if kind == "set":
                c.push(f"t{pushed}", telemetry=pushed)
                pushed += 1
            elif kind == "control":
                c.push(f"c{controls}")
                controls += 1
            elif kind == "answer":
                page_has = sum(1 for m in out if m[0] == "t")
                c.alive(page_has)
            for _ in range(3):
                await asyncio.sleep(0)
            assert c.sent - c.received <= IN_FLIGHT
        for _ in range(10):
            await asyncio.sleep(0)
        pump.cancel()
        return out, c, pushed, controls

    out, c, pushed, controls = asyncio.run(run())
    sets = [int(m[1:]) for m in out if m[0] == "t"]
    assert sets == sorted(set(sets))                        # never an older set after a newer one
    assert [m for m in out if m[0] == "c"] == [f"c{i}" for i in range(controls)]   # every control message, in order
    assert len(sets) == c.sent <= c.received + IN_FLIGHT
    pending = 1 if c.telemetry is not None else 0
    assert len(sets) + c.superseded + pending == pushed     # each set sent, replaced by a newer one, or the one waiting
    if pending:
        assert c.telemetry[0] == pushed - 1                 # what waits is the newest
        assert c.sent - c.received == IN_FLIGHT             # and it waits only for the window


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 0.5), min_size=5, max_size=5), min_size=1, max_size=40),
       st.floats(0.0, 0.2))
def test_the_stage_statistics_are_the_stamps_differences(steps, late):
    period = 0.01
    tr = StageTrace()
    arrivals = []
    expect = {f"{a}_to_{b}_ms": [] for a, b in zip(STAGES, STAGES[1:])}
    for seq, d in enumerate(steps):
        t = [1000.0 + seq * period + (late if seq == len(steps) - 1 else 0.0)]
        for x in d:
            t.append(t[-1] + x)
        tr.rows[seq] = t[:5]
        arrivals.append([seq, t[5] * 1e3])
        for i, (a, b) in enumerate(zip(STAGES, STAGES[1:])):
            expect[f"{a}_to_{b}_ms"].append(d[i] * 1e3)
    arrivals.append([len(steps) + 5, 1e15])   # a set the server did not trace is left out
    got = stage_stats(tr, arrivals, period)
    for k, v in expect.items():
        assert got[k]["n"] == len(steps)
        assert np.isclose(got[k]["median"], round(float(np.median(v)), 2), atol=0.011)
        assert np.isclose(got[k]["max"], round(max(v), 2), atol=0.011)
    assert np.isclose(got["can_to_page_ms"]["max"], round(max(sum(d) * 1e3 for d in steps), 2), atol=0.011)
    # the last set came late against the others (alone, it is its own reference)
    assert np.isclose(got["pacing_late_ms"]["max"], round(late * 1e3, 2) if len(steps) > 1 else 0.0, atol=0.011)
