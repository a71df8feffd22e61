import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gard_emulator.clock import Clock
from gard_emulator.seeding import NormalBlock, stream


@given(st.lists(st.integers(min_value=0, max_value=10_000), min_size=1, max_size=60))
@settings(max_examples=60, deadline=None)
def test_events_run_in_time_order_and_fifo_for_equal_times(times):
    c = Clock()
    ran = []
    for i, t in enumerate(times):
        c.call_at(t, lambda i=i, t=t: ran.append((c.now_us, i)))
    c.run_until(10_000)
    assert [i for _, i in ran] == sorted(range(len(times)), key=lambda i: (times[i], i))
    assert all(now == times[i] for now, i in ran)
    assert c.now_us == 10_000


def test_call_every_does_not_drift_and_cancel_stops_it():
    c = Clock()
    seen = []
    p = c.call_every(1000, lambda: seen.append(c.now_us))
    c.run_until(5_500)
    assert seen == [1000, 2000, 3000, 4000, 5000]
    p.cancel()
    c.run_until(10_000)
    assert seen == [1000, 2000, 3000, 4000, 5000]


def test_cancelled_event_does_not_run():
    c = Clock()
    hit = []
    e = c.call_at(10, hit.append, 1)
    c.cancel(e)
    c.run_until(100)
    assert hit == []


def test_nested_run_until_runs_events_inside_the_window():
    c = Clock()
    order = []
    c.call_at(100, lambda: order.append(("a", c.now_us)))
    c.call_at(300, lambda: order.append(("c", c.now_us)))

    def busy_wait():
        order.append(("busy-start", c.now_us))
        c.run_until(c.now_us + 150)          # what hal.delay_us does
        order.append(("busy-end", c.now_us))
    c.call_at(50, busy_wait)
    c.run_until(1000)
    assert order == [("busy-start", 50), ("a", 100), ("busy-end", 200), ("c", 300)]


def test_scheduling_in_the_past_is_refused():
    c = Clock()
    c.run_until(100)
    with pytest.raises(ValueError, match="past"):
        c.call_at(99, lambda: None)


def test_advance_inline_only_when_nothing_is_due_first():
    c = Clock()
    c.call_at(500, lambda: None)
    results = []

    def chain():
        results.append(c.advance_inline(400))     # nothing before 500: allowed
        results.append(c.now_us)
        results.append(c.advance_inline(500))     # the event at 500 must run first
        results.append(c.advance_inline(2000))    # beyond the run's end
    c.call_at(100, chain)
    c.run_until(1000)
    assert results == [True, 400, False, False]


def test_named_streams_are_reproducible_and_independent():
    a1 = stream(7, "adc.x").standard_normal(5)
    a2 = stream(7, "adc.x").standard_normal(5)
    b = stream(7, "adc.y").standard_normal(5)
    other_seed = stream(8, "adc.x").standard_normal(5)
    assert (a1 == a2).all()
    assert not (a1 == b).any()
    assert not (a1 == other_seed).any()


def test_normal_block_matches_blocked_numpy_draws():
    nb = NormalBlock(stream(3, "n"), size=16)
    got = [nb.next() for _ in range(40)]
    g = stream(3, "n")
    want = list(g.standard_normal(16)) + list(g.standard_normal(16)) + list(g.standard_normal(16))[:8]
    assert got == want


def test_negative_seed_is_refused():
    with pytest.raises(ValueError, match="seed"):
        stream(-1, "x")
