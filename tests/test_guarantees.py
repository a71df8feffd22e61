"""The core's guarantees (gard_ievc.h, gard_guard.h, docs/algorithms.md) on
maps and patients drawn at random: mazes with dead ends, 1-3 mm bands along
free curves, spirals, Fourier closed curves, hairpins, crossings, star-shaped
areas (pygard.maps.gen), at 0.25-1 mm cells; adversarial patients of 0-60 N
and 1-30 kg (pygard.sim.guarantees). Each finding of the issue that asked for
them is also a regression test here."""
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from pygard.sim import guarantees as G
from pygard.maps import gen as mapgen
from pygard import metrics
from pygard.core import FLAGS, ControlParams, Controller, MotionRestrictionMap, Plant, RingCache, SpringForceMap
from pygard.errors import GardInvalidArgument

RES = st.sampled_from([0.25, 0.5, 1.0])
SEED = st.integers(0, 2**31 - 1)
AREAS = st.sampled_from(["maze", "star", "band", "spiral", "fourier", "hairpin", "crossing"])
BANDS = st.sampled_from(["band", "spiral", "fourier", "hairpin", "crossing"])

_scenes = {}


def scene(kind, seed, res):
    """Scenes are cached per (kind, seed % 8, res): drawing a whole-workspace
    map costs more than a run on it, and the run's own seed varies freely."""
    key = (kind, seed % 8, res)
    if key not in _scenes:
        _scenes[key] = mapgen.make(kind, seed % 8, res_mm=res)
    return _scenes[key]


@settings(max_examples=30)
@given(AREAS, SEED, RES, st.sampled_from(["transparent", "aan_hard", "aan_soft"]),
       st.sampled_from(G.PATTERNS), st.floats(1.0, 30.0))
def test_the_wall_holds_within_one_cell_for_any_map_and_patient(kind, seed, res, mode, pattern, mass):
    """Never farther than one cell outside the set the mode keeps (the map,
    or the soft zone's outer edge), at every tick; FREE (V passed unchanged)
    never while outside."""
    sc = scene(kind, seed, res)
    r = G.wall_run(sc, mode, seed, seconds=3.0, mass_kg=mass, pattern=pattern)
    assert r.breach_mm.max() <= res, (kind, mode, pattern, r.breach_mm.max())
    free = (r.flags & FLAGS["free"]) != 0
    assert not np.any(free & ((r.flags & FLAGS["outside"]) != 0))


@settings(max_examples=20)
@given(BANDS, SEED, RES, st.sampled_from([5.0, 30.0]))
def test_a_push_along_a_band_always_moves_the_handle(kind, seed, res, force):
    """A push of >= 5 N along a band >= 1 mm wide, from any permitted start,
    with the default parameters, moves the handle (1-1.4 % of pushes stuck
    on spirals and Fourier curves before)."""
    r = G.push_moves(scene(kind, seed, res), seed, pushes=8, force_n=force)
    assert r["stuck_fraction"] == 0.0, r["moves_mm"]


@settings(max_examples=12)
@given(st.sampled_from(["spiral", "fourier", "hairpin", "band"]), SEED, RES,
       st.sampled_from([20.0, 40.0, 100.0, 160.0]))
def test_powered_completes_the_path_without_turning_round_and_stays_in_the_band(kind, seed, res, speed):
    """Open paths to their end, closed ones round the loop, reversing only at
    an end, within one cell of the band (it shuttled at 20 mm/s on spirals
    and Fourier curves, left the band by 2.35 mm on spiral turns at 100 mm/s)."""
    r = G.powered_run(scene(kind, seed, res), speed)
    assert r["completed"], r
    assert r["reversals_away"] == 0, r
    assert r["max_breach_mm"] <= res, r


@settings(max_examples=16, deadline=None)
@given(st.floats(15.0, 45.0), SEED, RES, st.sampled_from([5.0, 20.0, 40.0, 100.0, 160.0]))
@example(15.0, 0, 1.0, 20.0)   # these took the other band before the towed heading
@example(15.0, 1, 0.25, 20.0)
@example(20.0, 1, 1.0, 100.0)
def test_powered_goes_straight_on_through_a_shallow_crossing(angle, seed, res, speed):
    """Through another band crossing the path at 15-45 degrees Powered keeps
    to its own band to the end (at 15-20 degrees 9 of 84 runs took the other
    band: on 1 mm cells the aim at a one-cell band swings by more than half
    the crossing's angle)."""
    sc = mapgen.make("crossing", seed % 8, res_mm=res, angle_deg=angle)
    r = G.powered_run(sc, speed)
    assert r["completed"] and r["reversals_away"] == 0 and r["max_breach_mm"] <= res, r


@settings(max_examples=25)
@given(st.floats(0.0, 2 * np.pi), st.floats(-1.2, 1.2), RES)
@example(0.0, 0.0, 0.25)  # the default path direction at the circle's rightmost point
def test_powered_asked_across_its_band_starts_along_it_the_nearer_way(at, across, res):
    """Started with the path direction at any angle to the band (the default
    (1, 0) points across a circle at its rightmost point), Powered goes along
    the band the way nearer that direction, with no REVERSED at the start
    (before: nothing ahead, a reversal reported, and two failed searches in
    the first tick)."""
    m = MotionRestrictionMap(int(260 / res), int(260 / res), res, origin_mm=(195.0, 145.0))
    a = np.linspace(0.0, 2 * np.pi, 721)
    m.polyline(np.column_stack([325 + 100 * np.cos(a), 275 + 100 * np.sin(a)]), 1.0)
    tangent = np.array([-np.sin(at), np.cos(at)])  # counter-clockwise
    normal = np.array([np.cos(at), np.sin(at)])
    path_dir = normal + across * tangent  # |across| <= 1.2: within 50 degrees of the normal
    start = (325 + 100 * np.cos(at), 275 + 100 * np.sin(at))
    c = Controller(m, ControlParams(path_dir=tuple(path_dir), path_speed_mm_s=20.0))
    c.set_mode("powered", start)
    tr = c.run(300, 0.001, start, Plant())
    assert not np.any(tr.flags & FLAGS["reversed"]), "reversed at the start"
    went = tr.pos_mm[-1] - np.asarray(start)
    assert np.linalg.norm(went) > 1.0
    if abs(across) > 0.05:  # the nearer way is the side of the tangent path_dir leans to
        assert np.sign(went @ tangent) == np.sign(across), (went, across)


@settings(max_examples=12)
@given(st.floats(2.0, 8.0), st.sampled_from([0.25, 0.5, 1.0]), st.floats(10.0, 60.0),
       st.floats(-1.0, 1.0), st.floats(1.0, 30.0))
def test_a_soft_zone_does_not_pull_the_handle_through_a_thin_wall(wall_mm, res, push_n, along, mass):
    """Two corridors apart by a wall thinner than two zones (12 mm zone): the
    zones of its two faces meet at its middle, where the spring's direction
    flips. Pushed across the wall at up to 60 N, with any slide along it, the
    handle stays on its side (before: over the ridge the other corridor's
    spring pulled it through, 206 crossings in 18 runs of a 5 mm-wall maze)."""
    m = MotionRestrictionMap(int(240 / res), int(120 / res), res)
    y_wall = 60.0  # the corridors run the map's whole width: the wall has no end to go round
    m.rect(0, y_wall - 30, 240, y_wall)
    m.rect(0, y_wall + wall_mm, 240, y_wall + wall_mm + 30)
    spring = SpringForceMap(m, 12.0)
    c = Controller(m, ControlParams(mass_kg=mass), spring=spring)
    start = (120.0, y_wall - 10.0)
    c.set_mode("aan_soft", start)
    n = 2000
    f = np.tile([push_n * along, push_n], (n, 1))
    tr = c.run(n, 0.001, start, Plant(), extra_force_n=f, hand_f_max_n=60.0)
    assert tr.pos_mm[:, 1].max() < y_wall + wall_mm, tr.pos_mm[:, 1].max()


@pytest.mark.parametrize("seed,pattern,res", [(0, "push", 0.5), (2, "spike", 0.5), (0, "push", 0.25),
                                               (0, "reversal", 0.25), (2, "seek", 0.25)])
def test_a_soft_zone_holds_up_to_its_outer_edge_beyond_a_wall_end(seed, pattern, res):
    """The runs of `gard bench` in which AAN soft let the handle through a
    maze's 5 mm wall where the zones of two corridors' ends meet beyond a
    wall's end: the ridge's last three cells before the zone's outer edge were
    not marked while the field's window had a margin of the zone only."""
    sc = scene("maze", seed, res)
    i = G.PATTERNS.index(pattern)
    r = G.wall_run(sc, "aan_soft", 1000 * seed + i, seconds=4.0, pattern=pattern)
    assert G.wall_crossings(sc.map, r.pos_mm) == 0


@pytest.mark.parametrize("speed", [1.0, 5.0])
@pytest.mark.parametrize("res", [0.25, 1.0])
def test_powered_completes_slowly_too(speed, res):
    """The slowest path speeds, on paths short enough to finish: a meander of
    10 mm turns and a spiral's tight inner turn."""
    rng = np.random.default_rng(3)
    for sc in (mapgen.hairpin(rng, res_mm=res, leg_mm=20.0, legs=3),
               mapgen.spiral(rng, res_mm=res, turns=1.0, r0_mm=10.0)):
        r = G.powered_run(sc, speed)
        assert r["completed"] and r["reversals_away"] == 0 and r["max_breach_mm"] <= res, (sc.kind, r)


@settings(max_examples=12)
@given(st.sampled_from(["maze", "band", "star", "spiral"]), SEED, RES, st.floats(0.05, 1.0))
def test_a_handle_outside_is_back_inside_within_200_ms_without_help(kind, seed, res, depth_cells):
    """Put outside (an edit, a fault, power-up) by up to a cell, at rest and
    with no force, the handle is back inside within 200 ms (it rested 0.48 mm
    outside indefinitely before)."""
    ms = G.recovery_ms(scene(kind, seed, res), seed, depth_cells * res)
    assert ms <= 200.0


def test_never_blocked_outside_while_pushing_along_and_into_the_wall():
    """0.5 cell outside a straight wall, pushing along it and into it: the
    handle moves along and back in, and is never BLOCKED."""
    m = MotionRestrictionMap(800, 400, 0.25)
    m.rect(10, 10, 190, 50)
    c = Controller(m, ControlParams(mass_kg=3.0))
    start = (100.0, 50.125)  # half a cell above the top edge
    c.set_mode("transparent", start)
    n = 400
    f = np.tile([40.0, 20.0], (n, 1))  # along +x, into the wall (+y)
    tr = c.run(n, 0.001, start, Plant(), extra_force_n=f)
    assert not np.any(tr.flags & FLAGS["blocked"])
    assert tr.pos_mm[-1, 0] - start[0] > 10.0
    assert metrics.distance_outside(m, tr.pos_mm[-50:]).max() <= 0.25
    assert metrics.distance_outside(m, tr.pos_mm[100:]).max() < metrics.distance_outside(m, np.array([start]))[0]


def test_repeated_bad_input_brakes_at_a_max_and_the_next_step_keeps_the_limit():
    """The safe output decelerates tick by tick (it stayed at 158.4 mm/s
    forever), and the first valid step after it respects the acceleration
    limit."""
    m = MotionRestrictionMap(2600, 2200, 0.25)
    m.rect(5, 5, 645, 545)
    p = ControlParams()
    c = Controller(m, p)
    pos = np.array([100.0, 275.0])
    c.set_mode("transparent", pos)
    for _ in range(300):
        v, _ = c.step(pos, (0, 0), (60.0, 0.0), 0.001)
    v0 = v[0]
    assert v0 > 100
    a_dt = p.a_max_mm_s2 * 0.001
    prev = v0
    for i in range(200):
        with pytest.raises(GardInvalidArgument):
            c.step(pos, (0, 0), (np.nan, 0.0), 0.001)
        out = c.last_output["v_mm_s"][0]
        assert out == pytest.approx(max(0.0, prev - a_dt), abs=1e-3)
        prev = out
    assert prev == 0.0
    v, _ = c.step(pos, (0, 0), (60.0, 0.0), 0.001)
    assert abs(v[0]) <= a_dt * 1.0001


def test_a_spring_field_of_another_map_is_refused_everywhere():
    """Controller(map, spring=<field of another map>) ran AAN soft to
    x = 640 mm outside the permitted disc that ends at 365 mm."""
    a = MotionRestrictionMap(400, 400, 1.0)
    a.disc(200, 200, 165)
    b = MotionRestrictionMap(400, 400, 1.0)
    b.rect(0, 0, 400, 400)
    field_b = SpringForceMap(b, 12.0)
    with pytest.raises(GardInvalidArgument):
        Controller(a, spring=field_b)
    c = Controller(a)
    with pytest.raises(GardInvalidArgument):
        c.set_spring(field_b)
    c.set_spring(SpringForceMap(a, 12.0))  # its own is fine


def test_the_maze_of_the_issue_holds_at_0_25_mm():
    """The issue's case: a 0.25 mm maze of 30 mm corridors over the whole
    workspace, slides into dead ends and corners at up to 60 N, 1 and 30 kg:
    1.7-2.2 mm beyond the walls before, 6-13 % of ticks more than a cell out."""
    sc = mapgen.make("maze", 11, res_mm=0.25)
    worst = 0.0
    for mass, pattern in ((1.0, "seek"), (30.0, "slide"), (1.0, "reversal"), (3.0, "spike")):
        for mode in ("transparent", "aan_hard"):
            r = G.wall_run(sc, mode, 5, seconds=5.0, mass_kg=mass, pattern=pattern)
            worst = max(worst, float(r.breach_mm.max()))
    assert worst <= 0.25


@pytest.mark.parametrize("off_mm", [9.0, 11.5])
def test_a_guided_point_started_beyond_reach_of_the_path_holds_lost_without_turning(off_mm):
    """Guided started with the handle in the spring zone farther than the ring
    cache's reach (the MCU's: 32 cells, 8 mm) from the band: the guided point is LOST and holds,
    the handle stays near where it was; no reversal flip-flop (it reversed on
    every LOST step and searched twice a tick before)."""
    m = MotionRestrictionMap(2600, 2200, 0.25)
    a = 2 * np.pi * np.arange(721) / 720
    m.polyline(np.column_stack([325 + 100 * np.cos(a), 275 + 100 * np.sin(a)]), 0.5)
    spring = SpringForceMap(m, 12.0, shift=2)
    start = (325.0, 375.0 + off_mm)
    c = Controller(m, ControlParams(), spring=spring, rings=RingCache(2, 32))
    c.set_mode("guided", start)
    tr = c.run(2000, 0.001, start, Plant())
    assert np.all(tr.flags[10:] & FLAGS["lost"])
    assert not np.any(tr.flags & FLAGS["reversed"])
    assert np.hypot(*(tr.pos_mm[-1] - np.asarray(start))) < 5.0



def _corner_run(turn_deg, band_mm, heading_rad, mode, res=0.25):
    """Two 60 mm strokes meeting at a corner (the second turned by turn_deg),
    as a therapist draws them, in a band_mm band; Powered or guided with a
    passive hand (pygard.sim.guarantees.powered_run)."""
    a, p = heading_rad, np.array([325.0, 275.0])
    pts = [p]
    for turn in (0.0, turn_deg):
        a -= np.radians(turn)
        p = p + 60.0 * np.array([np.cos(a), np.sin(a)])
        pts.append(p)
    pts = np.asarray(pts) - np.mean(pts, axis=0) + (325.0, 275.0)
    dense = np.vstack([np.linspace(u, v, 120, endpoint=False) for u, v in zip(pts, pts[1:])] + [pts[-1:]])
    m = MotionRestrictionMap(int(650 / res), int(550 / res), res)
    m.polyline(dense, band_mm)
    sc = type("Scene", (), {"path_mm": dense, "map": m, "closed": False})
    p = ControlParams(mass_kg=4.0, friction_mu=0.02, damping_n_s_per_m=20.0, guide_k_n_per_mm=0.8, guide_lead_mm=20.0)
    return G.powered_run(sc, 15.0, p, mode=mode)


@pytest.mark.parametrize("turn_deg, band_mm, heading_rad", [
    (90.0, 2.0, 0.0),      # the drawn L of the app's tracing test: stopped 2 mm before its corner
    (120.0, 3.0, 0.0),     # stopped at its corner too
    (30.0, 2.0, 0.0), (60.0, 2.0, 0.0), (90.0, 3.0, 0.0), (135.0, 3.0, 0.0)])
def test_guided_takes_the_handle_round_the_corner_of_a_drawn_polyline(turn_deg, band_mm, heading_rad):
    """Guided with a passive hand round a corner of a drawn polyline: the
    handle reaches the far end and never leaves the band. The virtual leading
    point cut the inner corner of a narrow band and stayed there (IEVC's
    step off the map, its recovery back, for ever); it now slides."""
    r = _corner_run(turn_deg, band_mm, heading_rad, "guided")
    assert r["completed"], r
    assert r["max_breach_mm"] <= 0.25, r


@pytest.mark.xfail(strict=True, reason="corners of a narrow band at an angle to the grid: Powered and guided "
                                       "stop at the corner (docs/algorithms.md, 'Corners'); found by the app's tests")
@pytest.mark.parametrize("turn_deg, band_mm, heading_rad, mode", [
    (63.0, 2.0, 1.0, "guided"), (90.0, 2.0, 0.625, "guided"), (90.0, 2.0, 1.0, "powered"),
    (90.0, 3.0, 0.625, "powered"), (30.0, 4.0, 0.3, "guided")])
def test_known_short_a_corner_at_an_angle_to_the_grid(turn_deg, band_mm, heading_rad, mode):
    assert _corner_run(turn_deg, band_mm, heading_rad, mode)["completed"]
