"""Motion Restriction Map: construction, edits, files, map tools, errors."""
import numpy as np
import pytest
from hypothesis import given, strategies as st

from pygard import maps
from pygard.core import MotionRestrictionMap
from pygard.errors import GardInvalidArgument, GardOutOfMemory, GardOutOfRange


masks = st.integers(1, 90).flatmap(
    lambda w: st.integers(1, 90).flatmap(
        lambda h: st.lists(st.booleans(), min_size=w * h, max_size=w * h).map(
            lambda v: np.array(v, dtype=bool).reshape(h, w))))


@given(masks)
def test_mask_round_trip(mask):
    m = MotionRestrictionMap.from_mask(mask, 0.5)
    assert np.array_equal(m.to_mask(), mask)


@given(masks)
def test_uniform_tiles_take_no_memory(mask):
    m = MotionRestrictionMap.from_mask(mask, 0.5)
    full = MotionRestrictionMap.from_mask(np.ones_like(mask), 0.5)
    assert full.slots_used == 0
    assert m.slots_used <= m.slots


shapes = st.one_of(
    st.tuples(st.just("disc"), st.floats(-5, 60), st.floats(-5, 60), st.floats(0, 30)),
    st.tuples(st.just("rect"), st.floats(-5, 60), st.floats(-5, 60), st.floats(-5, 60), st.floats(-5, 60)),
    st.tuples(st.just("polyline"), st.lists(st.tuples(st.floats(-5, 60), st.floats(-5, 60)), min_size=1, max_size=6),
              st.floats(0.1, 10)),
)


def apply(m, shape, value):
    kind = shape[0]
    if kind == "disc":
        return m.disc(shape[1], shape[2], shape[3], value)
    if kind == "rect":
        return m.rect(*shape[1:5], permitted=value)
    return m.polyline(shape[1], shape[2], value)


@given(st.lists(st.tuples(shapes, st.booleans()), min_size=1, max_size=6), st.integers(0, 6))
def test_edits_are_atomic_under_a_small_pool(edits, pool):
    """With a tiny tile pool an edit either applies completely or, with
    GardOutOfMemory, changes nothing at all."""
    m = MotionRestrictionMap(200, 160, 0.25, pool_tiles=pool)
    ref = MotionRestrictionMap(200, 160, 0.25)
    for shape, value in edits:
        before = m.to_mask()
        try:
            apply(m, shape, value)
        except GardOutOfMemory:
            assert np.array_equal(m.to_mask(), before)
            continue
        apply(ref, shape, value)
        assert np.array_equal(m.to_mask(), ref.to_mask())
        assert m.slots_used <= pool


def test_disc_area_and_touched_rect():
    m = MotionRestrictionMap(400, 400, 0.25)
    r = m.disc(50, 50, 20)
    assert abs(m.to_mask().sum() * 0.25 ** 2 - np.pi * 400) < 0.01 * np.pi * 400
    assert (r.x0, r.y0, r.x1, r.y1) == (120, 120, 280, 280)
    assert m.permitted_at(50, 50) and not m.permitted_at(50, 70.5)


def test_rom_fan_fills_the_recorded_area():
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    path = np.column_stack([50 + 30 * np.cos(t), 50 + 20 * np.sin(t)])
    m = maps.from_rom(path, (0, 100, 0, 100), 0.5)
    area = m.to_mask().sum() * 0.25
    assert abs(area - np.pi * 30 * 20) < 0.02 * np.pi * 600
    assert m.permitted_at(50, 50) and not m.permitted_at(50, 71)


def test_implicit_band_is_a_width_in_mm():
    """|f| < band in f-units would make the band of x^2 + y^2 - r^2 grow with r;
    ours is the same real width for any radius."""
    for r in (20.0, 80.0):
        m = maps.from_implicit(maps.circle(r, (100, 100)), 1.0, (0, 200, 0, 200), 0.1)
        ring_area = m.to_mask().sum() * 0.01
        assert abs(ring_area / (2 * np.pi * r) - 1.0) < 0.03


def test_image_round_trip(tmp_path):
    m = maps.from_implicit(maps.lemniscate(30, (50, 40)), 1.0, (0, 100, 0, 80), 0.5)
    png = tmp_path / "m.png"
    maps.to_image(m, png)
    back = maps.from_image(png, 0.5)
    assert np.array_equal(back.to_mask(), m.to_mask())


def test_save_load(tmp_path):
    m = MotionRestrictionMap(123, 77, 0.3, origin_mm=(10, 20))
    m.disc(30, 30, 5)
    m.save(tmp_path / "m.npz")
    b = MotionRestrictionMap.load(tmp_path / "m.npz")
    assert b.origin_mm == pytest.approx((10, 20)) and b.res_mm == pytest.approx(0.3)
    assert np.array_equal(b.to_mask(), m.to_mask())


def test_bad_input_is_rejected_with_a_message_and_changes_nothing():
    m = MotionRestrictionMap(100, 100, 0.5)
    m.disc(25, 25, 5)
    before = m.to_mask()
    with pytest.raises(GardInvalidArgument, match="invalid argument"):
        m.disc(float("nan"), 1, 1)
    with pytest.raises(GardOutOfRange):
        m.disc(1, 1, -2)
    with pytest.raises(GardInvalidArgument, match="finite"):
        m.polyline([[0, 0], [np.inf, 1]], 1.0)
    with pytest.raises(GardInvalidArgument, match=r"\(n, 2\)"):
        m.polyline([1, 2, 3], 1.0)
    with pytest.raises(GardOutOfRange):
        m.rom_fan([[0, 0], [1, 1]])
    with pytest.raises(GardInvalidArgument, match="out of range"):
        MotionRestrictionMap(0, 10, 1.0)
    with pytest.raises(GardOutOfRange):
        MotionRestrictionMap(10, 10, -1.0)
    with pytest.raises(GardInvalidArgument, match="does not match"):
        m.load_mask(np.zeros((3, 3), dtype=bool))
    assert np.array_equal(m.to_mask(), before)


def test_load_rejects_a_file_that_is_not_a_map(tmp_path):
    p = tmp_path / "x.npz"
    np.savez(p, foo=np.zeros(3))
    with pytest.raises(GardInvalidArgument, match="not a GARD map"):
        MotionRestrictionMap.load(p)
